"""Polygons of the contact network on the torus (DESIGN.md section 3).

The contact network is read as a map on the torus: half-edges ``p -> q`` (vector ``l``) and
``q -> p`` (vector ``-l``), sorted by angle around each particle.  Walking a face with the face
on the left, the half-edge after ``h`` is the one just clockwise of the twin of ``h`` around
its origin.  Faces (the paper's polygons) are the cycles of that permutation.  Everything is
vectorised: cycles are labelled as connected components, and positions along a face are
unwrapped by pointer jumping (``log2`` of the longest face steps, each over all half-edges).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from .cell import rot90, wrap
from .errors import TopologyError


@dataclass(frozen=True, eq=False)
class Polygons:
    """The polygons (faces) of a contact network and the polygon vectors of its contacts.

    Attributes
    ----------
    n_polygons : int
        Number of faces F; on the torus ``N - M + F = 0``.
    left, right : (M,) int arrays
        Polygon on the left (R) and on the right (S) of each contact ``p -> q``; the dual edge
        goes ``R -> S``.  A dangling contact has ``R == S``.
    rotated_polygon_vectors : (M, 2) array
        ``g_c``, from the centre of R to the centre of S (right-handed with ``l_c``).
    polygon_vectors : (M, 2) array
        ``h_c = rot90(g_c)`` (eq. 10; roughly parallel to ``l_c``).
    centres : (F, 2) array
        Polygon centres ``X_R`` (mean of the unwrapped vertices of the face walk), in the cell.
    sizes : (F,) int array
        Number of half-edges of each face walk.
    """

    n_polygons: int
    left: np.ndarray
    right: np.ndarray
    rotated_polygon_vectors: np.ndarray
    polygon_vectors: np.ndarray
    centres: np.ndarray
    sizes: np.ndarray


def _next_half_edge(origin, vectors, n_nodes):
    """The face permutation ``next[h] = clockwise neighbour of twin(h) around its origin``."""
    n_half = len(origin)
    angle = np.arctan2(vectors[:, 1], vectors[:, 0])
    order = np.lexsort((angle, origin))
    sorted_origin = origin[order]
    start = np.searchsorted(sorted_origin, np.arange(n_nodes), side="left")
    count = np.bincount(origin, minlength=n_nodes)
    pos = np.empty(n_half, np.int64)
    pos[order] = np.arange(n_half)
    # degenerate: two half-edges leaving one particle in the same direction
    sa = angle[order]
    same_node = sorted_origin[1:] == sorted_origin[:-1]
    coincide = same_node & (np.abs(sa[1:] - sa[:-1]) < 1e-12)
    if coincide.any():
        i = int(np.argmax(coincide))
        a, b = order[i] // 2, order[i + 1] // 2
        raise TopologyError(
            f"contacts {a} and {b} leave particle {sorted_origin[i]} in the same direction "
            "(they overlap, the network is not planar)"
        )
    g = sorted_origin[pos]  # origin of each half-edge
    prev_pos = np.where(pos > start[g], pos - 1, start[g] + count[g] - 1)
    clockwise = order[prev_pos]
    return clockwise[np.arange(n_half) ^ 1]


def _suffix_sums(succ, values, sentinel):
    """Pointer jumping: ``S[h] = values[h] + values[succ[h]] + ...`` up to the sentinel."""
    succ = np.append(succ, sentinel)
    s = np.concatenate([values, np.zeros((1,) + values.shape[1:])])
    count = np.ones(len(succ), np.int64)
    count[-1] = 0
    while True:
        active = succ != sentinel
        if not active.any():
            break
        nxt = succ[active]
        s[active] += s[nxt]
        count[active] += count[nxt]
        succ[active] = succ[nxt]
    return s[:-1], count[:-1]


def polygons(assembly, check_planar=True):
    """Faces of the contact network on the torus, with polygon vectors and centres.

    Parameters
    ----------
    assembly : Assembly
        A connected network (use :meth:`Assembly.without_rattlers` first).
    check_planar : bool
        Test every pair of nearby contacts for a crossing (the geometric check; the Euler
        characteristic alone does not see every crossing).

    Returns
    -------
    Polygons

    Raises
    ------
    TopologyError
        Contacts cross, the network does not span the cell in both directions, or its
        faces do not tile the torus (``N - M + F != 0``).
    """
    n, m = assembly.n_particles, assembly.n_contacts
    if m == 0:
        raise TopologyError("the network has no contacts")
    l = assembly.branch_vectors
    if check_planar:
        check_no_crossings(assembly)
    origin = np.empty(2 * m, np.int64)
    origin[0::2] = assembly.contacts[:, 0]
    origin[1::2] = assembly.contacts[:, 1]
    vec = np.empty((2 * m, 2))
    vec[0::2] = l
    vec[1::2] = -l
    nxt = _next_half_edge(origin, vec, n)

    graph = sp.coo_matrix((np.ones(2 * m), (np.arange(2 * m), nxt)), shape=(2 * m, 2 * m))
    n_faces, face = connected_components(graph, directed=True, connection="weak")
    # root of each face: its smallest half-edge; cut the cycle just before it
    root = np.full(n_faces, 2 * m, np.int64)
    np.minimum.at(root, face, np.arange(2 * m))
    prev = np.empty(2 * m, np.int64)
    prev[nxt] = np.arange(2 * m)
    succ = nxt.copy()
    succ[prev[root]] = 2 * m
    suffix, _ = _suffix_sums(succ, vec, 2 * m)
    sizes = np.bincount(face, minlength=n_faces)
    # P[h]: unwrapped origin of h relative to the origin of the root half-edge
    total = suffix[root]
    prefix = total[face] - suffix

    winding = np.round(total / assembly.box).astype(np.int64)
    wraps = (winding != 0).any(axis=1)
    if wraps.any():
        f = int(np.argmax(wraps))
        raise TopologyError(
            "the network does not span the cell in both directions: polygon "
            f"{f} winds around the cell {winding[f].tolist()} times"
        )
    chi = n - m + n_faces
    if chi != 0:
        raise TopologyError(
            f"the contact network does not tile the torus: N - M + F = {n} - {m} + "
            f"{n_faces} = {chi}, expected 0 (contacts cross or the network is not planar)"
        )
    mean_prefix = np.stack(
        [np.bincount(face, weights=prefix[:, k], minlength=n_faces) for k in range(2)], axis=1
    ) / sizes[:, None]
    a = mean_prefix[face] - prefix  # a_h = X_face - unwrapped origin of h
    left = face[0::2]
    right = face[1::2]
    g = l + a[1::2] - a[0::2]
    g[left == right] = 0.0  # dangling contact: exact zero, not round-off
    centres, _ = wrap(assembly.x[origin[root]] + mean_prefix, assembly.box)
    return Polygons(
        n_polygons=int(n_faces),
        left=left,
        right=right,
        rotated_polygon_vectors=g,
        polygon_vectors=rot90(g),
        centres=centres,
        sizes=sizes,
    )


def _orient(ax, ay, bx, by, cx, cy):
    return (bx - ax) * (cy - ay) - (by - ay) * (cx - ax)


def check_no_crossings(assembly):
    """Raise :class:`TopologyError` if two contact segments cross.

    Candidate pairs come from a periodic k-d tree of contact midpoints: two segments can
    only cross when their midpoints are closer than the sum of their half-lengths.
    """
    l = assembly.branch_vectors
    m = len(l)
    if m < 2:
        return
    box = assembly.box
    length = np.hypot(l[:, 0], l[:, 1])
    if (length >= 0.5 * box.min()).any():
        # segments this long cannot be paired by minimum image; skip the geometric test,
        # the Euler characteristic still guards the topology
        return
    start = assembly.x[assembly.contacts[:, 0]]
    mid, _ = wrap(start + 0.5 * l, box)
    tree = cKDTree(mid, boxsize=box)
    reach = 2.0 * np.median(length)
    pairs = tree.query_pairs(reach, output_type="ndarray")
    long_ = np.flatnonzero(length > reach)
    if len(long_):
        extra = tree.query_ball_point(mid[long_], 0.5 * (length[long_] + length.max()))
        counts = np.fromiter((len(e) for e in extra), np.int64, len(extra))
        if counts.sum():
            first = np.repeat(long_, counts)
            second = np.concatenate([np.asarray(e, np.int64) for e in extra])
            pairs = np.concatenate([pairs, np.stack([first, second], axis=1)])
    if len(pairs) == 0:
        return
    i, j = pairs[:, 0], pairs[:, 1]
    keep = i != j
    i, j = i[keep], j[keep]
    # segment j placed next to segment i by the minimum image of their midpoints
    d = mid[j] - mid[i]
    d -= box * np.round(d / box)
    near = np.hypot(d[:, 0], d[:, 1]) <= 0.5 * (length[i] + length[j])
    i, j, d = i[near], j[near], d[near]
    a0 = -0.5 * l[i]
    a1 = 0.5 * l[i]
    b0 = d - 0.5 * l[j]
    b1 = d + 0.5 * l[j]
    scale = (length[i] * length[j])[:, None]
    o1 = _orient(*a0.T, *a1.T, *b0.T)
    o2 = _orient(*a0.T, *a1.T, *b1.T)
    o3 = _orient(*b0.T, *b1.T, *a0.T)
    o4 = _orient(*b0.T, *b1.T, *a1.T)
    tol = 1e-9 * scale[:, 0]
    cross = (o1 * o2 < -tol**2) & (o3 * o4 < -tol**2)
    cross &= (np.abs(o1) > tol) & (np.abs(o2) > tol) & (np.abs(o3) > tol) & (np.abs(o4) > tol)
    if cross.any():
        k = int(np.argmax(cross))
        a, b = sorted((int(i[k]), int(j[k])))
        raise TopologyError(
            f"contacts {a} {assembly.contacts[a].tolist()} and {b} "
            f"{assembly.contacts[b].tolist()} cross: the network is not planar"
        )
