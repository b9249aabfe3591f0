"""Polygons of the contact network on the torus (docs/theory/cell.rst).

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

from ..core.cell import fractional, images, rot90, wrap
from ..errors import TopologyError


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
    left_offsets : (M, 2) array or None
        ``X_R - x_p``: from particle p of each contact ``p -> q`` to the centre of the
        polygon R on its left, unwrapped (the image of R that contains the contact); the
        centre of S is then ``x_p + left_offsets + g_c``.  Used by the moment potentials of
        rotating particles (:mod:`granbounds.planar.potentials`).
    """

    n_polygons: int
    left: np.ndarray
    right: np.ndarray
    rotated_polygon_vectors: np.ndarray
    polygon_vectors: np.ndarray
    centres: np.ndarray
    sizes: np.ndarray
    left_offsets: np.ndarray | None = None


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


@dataclass(frozen=True, eq=False)
class _Walk:
    origin: np.ndarray  # (2M,) particle each half-edge leaves (2c: p -> q, 2c + 1: q -> p)
    vectors: np.ndarray  # (2M, 2) half-edge vectors (l, -l)
    face: np.ndarray  # (2M,) face on the left of each half-edge
    root: np.ndarray  # (F,) smallest half-edge of each face, where its walk starts
    prefix: np.ndarray  # (2M, 2) unwrapped origin relative to the origin of the root
    position: np.ndarray  # (2M,) place along the walk, 0 at the root
    total: np.ndarray  # (F, 2) sum of the face's half-edge vectors (0 unless it winds)
    sizes: np.ndarray  # (F,) half-edges of each face


def _face_walk(assembly):
    """The faces as cycles of the next-half-edge permutation, unwrapped by pointer jumping."""
    n, m = assembly.n_particles, assembly.n_contacts
    l = assembly.branch_vectors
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
    suffix, steps = _suffix_sums(succ, vec, 2 * m)
    sizes = np.bincount(face, minlength=n_faces)
    total = suffix[root]
    return _Walk(
        origin=origin,
        vectors=vec,
        face=face,
        root=root,
        prefix=total[face] - suffix,
        position=sizes[face] - steps,
        total=total,
        sizes=sizes,
    )


def face_walks(assembly):
    """Ordered, unwrapped vertices of every polygon, labelled as by :func:`polygons`.

    Returns
    -------
    order : (2M,) int array
        Half-edges sorted by face, then by position along the walk.
    face : (2M,) int array
        Face of each entry of ``order``.
    vertices : (2M, 2) array
        Unwrapped origin of each entry of ``order``, every face shifted by whole cells so
        that its centre (vertex mean) lies in the cell.
    particle : (2M,) int array
        Particle at each vertex.
    sizes : (F,) int array
    """
    w = _face_walk(assembly)
    n_faces = len(w.sizes)
    order = np.lexsort((w.position, w.face))
    vertices = assembly.x[w.origin[w.root]][w.face] + w.prefix
    centre = (
        np.stack(
            [np.bincount(w.face, weights=vertices[:, k], minlength=n_faces) for k in range(2)],
            axis=1,
        )
        / w.sizes[:, None]
    )
    box = assembly.box
    vertices -= images(np.floor(fractional(centre, box)), box)[w.face]
    return order, w.face[order], vertices[order], w.origin[order], w.sizes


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
        assembly.check_planar()  # check_no_crossings, once per assembly
    walk = _face_walk(assembly)
    origin, vec, face, root, sizes = walk.origin, walk.vectors, walk.face, walk.root, walk.sizes
    n_faces, prefix = len(sizes), walk.prefix
    total = walk.total
    winding = np.round(fractional(total, assembly.box)).astype(np.int64)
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
    # the faces must tile the cell once: signed areas (shoelace on the unwrapped walks) add
    # up to the cell area, none negative.  This also refuses non-planar drawings whose
    # angular order happens to have N - M + F = 0 but cover the torus zero or many times.
    # in fractional coordinates (scale-free: a cell of size 1e-160 has areas below the
    # normal floating-point range, one of size 1e155 overflows; a sheared cell becomes the
    # unit square, and every area keeps its ratio to the cell's)
    pu, vu = fractional(prefix, assembly.box), fractional(vec, assembly.box)
    twice_area = np.bincount(
        face, weights=pu[:, 0] * vu[:, 1] - pu[:, 1] * vu[:, 0], minlength=n_faces
    )
    scale = np.abs(twice_area).sum() + 2.0
    if abs(twice_area.sum() - 2.0) > 1e-9 * scale or twice_area.min() < -1e-9 * scale:
        raise TopologyError(
            "the polygons do not tile the cell: their areas add up to "
            f"{0.5 * twice_area.sum():.6g} times the cell area, the smallest is "
            f"{0.5 * twice_area.min():.6g} times it (contacts cross, or the network does not "
            "span the cell in both directions)"
        )
    mean_prefix = (
        np.stack(
            [np.bincount(face, weights=prefix[:, k], minlength=n_faces) for k in range(2)], axis=1
        )
        / sizes[:, None]
    )
    a = mean_prefix[face] - prefix  # a_h = X_face - unwrapped origin of h
    left = face[0::2]
    right = face[1::2]
    g = l + a[1::2] - a[0::2]
    # a dangling contact (same face on both sides, same image) carries no force: make its
    # g exactly zero.  In a thin cell a face can lie on both sides of a load-bearing contact
    # in different images; there g is a lattice vector and is kept.
    dangling = (left == right) & (np.hypot(g[:, 0], g[:, 1]) <= 1e-9 * np.hypot(l[:, 0], l[:, 1]))
    g[dangling] = 0.0
    centres, _ = wrap(assembly.x[origin[root]] + mean_prefix, assembly.box)
    return Polygons(
        n_polygons=int(n_faces),
        left=left,
        right=right,
        rotated_polygon_vectors=g,
        polygon_vectors=rot90(g),
        centres=centres,
        sizes=sizes,
        left_offsets=a[0::2],
    )
