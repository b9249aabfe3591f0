"""The periodic cell: all image arithmetic lives here.

A cell is given either by its side lengths ``box`` (d,) (a rectangle, or a rectangular box in
3D), or by a (d, d) matrix ``H`` whose **columns** are the cell vectors ``a, b[, c]`` (a
sheared, triclinic cell: LAMMPS ``xy xz yz`` tilts, YADE's ``O.cell.hSize``).  Every function
here takes either form as ``box``; a rectangular cell is ``H = diag(box)``.  The dimension
``d`` (2 or 3) is ``len(box)`` (only :func:`rot90` is planar).

A contact joins particle ``p`` to the image of particle ``q`` displaced by ``H s`` for its
integer shift ``s``; nothing is ever guessed by minimum image, except in statistics over pairs
of points (:func:`minimum_image`), where it is what is meant.  Fractional coordinates
``xi = H^-1 x`` map the cell onto the unit square or cube: an orientation-preserving linear
map keeps which segments cross, the cyclic order of the contacts around a particle and the
windings of cycles, so the topology of a network is computed there
(:func:`fractional`).
"""

import numpy as np


def is_matrix(box):
    """True if ``box`` is a (d, d) cell matrix rather than (d,) side lengths."""
    return np.ndim(box) == 2


def cell_matrix(box):
    """(d, d) matrix ``H`` of cell vectors (columns) of ``box`` (side lengths or a matrix)."""
    box = np.asarray(box, dtype=float)
    return box if box.ndim == 2 else np.diag(box)


def cell_volume(box):
    """Area (2D) or volume (3D) of the cell: ``prod(box)`` or ``|det H|``."""
    if is_matrix(box):
        return float(abs(np.linalg.det(box)))
    return float(np.prod(box))


def cell_lengths(box):
    """(d,) lengths of the cell vectors (the side lengths of a rectangular cell)."""
    if is_matrix(box):
        return np.sqrt(np.einsum("ij,ij->j", box, box))
    return np.asarray(box, dtype=float)


def images(shift, box):
    """(M, d) displacements ``H s`` of the integer (or real) image shifts ``s`` (M, d)."""
    if is_matrix(box):
        return shift @ np.asarray(box).T
    return shift * box


def fractional(x, box):
    """Coordinates ``H^-1 x`` of positions or vectors ``x`` (..., d): the cell becomes the
    unit square or cube."""
    if is_matrix(box):
        return np.linalg.solve(np.asarray(box), np.asarray(x).reshape(-1, len(box)).T).T.reshape(
            np.shape(x)
        )
    return x / box


def branch_vectors(x, box, contacts, shift):
    """Branch vectors ``l_c = x[q] + H s_c - x[p]`` (section 2 of the paper).

    Parameters
    ----------
    x : (N, d) float array
        Particle centres.
    box : (d,) or (d, d) float array
        Cell side lengths ``(Lx, Ly[, Lz])``, or the cell matrix ``H`` (columns the cell
        vectors).
    contacts : (M, 2) int array
        Particle indices ``(p, q)`` of each contact.
    shift : (M, d) int array
        Image shift of ``q`` seen from ``p``.

    Returns
    -------
    (M, d) float array
    """
    return x[contacts[:, 1]] + images(shift, box) - x[contacts[:, 0]]


def wrap(x, box):
    """Positions brought into the cell (fractional coordinates in ``[0, 1)``) and the integer
    images removed.

    Returns
    -------
    wrapped : (N, d) float array
    image : (N, d) int array
        ``x = wrapped + H image``.
    """
    if not is_matrix(box):
        image = np.floor(x / box).astype(np.int64)
        wrapped = x - image * box
        # floor can leave a value equal to L by round-off
        over = wrapped >= box
        wrapped = np.where(over, wrapped - box, wrapped)
        return wrapped, image + over
    xi = fractional(x, box)
    image = np.floor(xi).astype(np.int64)
    wrapped = x - images(image, box)
    # round-off can leave a fractional coordinate at 1 (or just below 0)
    rest = np.floor(fractional(wrapped, box)).astype(np.int64)
    return wrapped - images(rest, box), image + rest


def minimum_image(d, box):
    """Separation vectors brought to their nearest periodic image (nearest in fractional
    coordinates: the nearest in distance for a rectangular cell)."""
    return d - images(np.round(fractional(d, box)), box)


def cell_widths(box):
    """(d,) distances between the opposite faces of the cell (its side lengths if
    rectangular): a vector shorter than half the smallest is its own nearest image."""
    if not is_matrix(box):
        return np.asarray(box, dtype=float)
    H = np.asarray(box, dtype=float)
    # the rows of H^-1 are normal to the faces, of length 1 / width
    return 1.0 / np.sqrt(np.einsum("ij,ij->i", np.linalg.inv(H), np.linalg.inv(H)))


def close_pairs(x, box, reach):
    """Pairs of points closer than ``reach`` in the periodic cell, by their nearest images.

    Parameters
    ----------
    x : (N, d) array
        Positions in the cell (:func:`wrap`).
    box : (d,) or (d, d) array
    reach : float
        Less than half the smallest :func:`cell_widths` (so each pair has one image).

    Returns
    -------
    i, j : (K,) int arrays
        ``i < j``.
    distance : (K,) array
    """
    from scipy.spatial import cKDTree

    if not is_matrix(box):
        x = np.minimum(x, np.nextafter(box, 0.0))  # the tree wants [0, L) to the last bit
        found = cKDTree(x, boxsize=box).sparse_distance_matrix(
            cKDTree(x, boxsize=box), reach, output_type="ndarray"
        )
        keep = found["i"] < found["j"]
        return found["i"][keep], found["j"][keep], found["v"][keep]
    # a sheared cell: the images of the points within reach of a face, added explicitly
    d = len(box)
    xi = fractional(x, box)
    margin = reach / cell_widths(box)
    offsets = np.array(np.meshgrid(*[[-1, 0, 1]] * d, indexing="ij")).reshape(d, -1).T
    points, owner = [x], [np.arange(len(x))]
    for o in offsets[(offsets != 0).any(axis=1)]:
        shifted = xi + o
        near = ((shifted > -margin) & (shifted < 1 + margin)).all(axis=1)
        points.append(x[near] + images(o[None, :], box))
        owner.append(np.flatnonzero(near))
    points, owner = np.concatenate(points), np.concatenate(owner)
    found = cKDTree(x).sparse_distance_matrix(cKDTree(points), reach, output_type="ndarray")
    i, j = found["i"], owner[found["j"]]
    keep = i < j
    return i[keep], j[keep], found["v"][keep]


def rot90(v):
    """Counter-clockwise rotation by 90 degrees of the last axis: ``(a, b) -> (-b, a)``."""
    return np.stack([-v[..., 1], v[..., 0]], axis=-1)


def cluster_windings(n, contacts, shift, return_winds=False):
    """Connected clusters of a periodic network and whether each spans the cell.

    A cluster spans the cell in every direction when the image windings of its cycles have
    rank ``d`` (2 or 3, the number of columns of ``shift``).  A spanning forest is grown by
    one breadth-first search from a virtual root joined to every particle; each particle's
    image offset from its tree root comes from pointer jumping along the parents; every
    contact then closes a cycle of winding ``offset[p] + shift - offset[q]``.

    Parameters
    ----------
    n : int
        Number of particles.
    contacts : (M, 2) int array
    shift : (M, d) int array

    return_winds : bool
        Also return which clusters have any cycle that winds around the cell.

    Returns
    -------
    labels : (N,) int array
        Cluster of every particle.
    spans : (n_clusters,) bool array
    winds : (n_clusters,) bool array
        Only with ``return_winds``.
    """
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import breadth_first_order, connected_components

    p, q = contacts[:, 0], contacts[:, 1]
    d = shift.shape[1]
    graph = coo_matrix((np.ones(len(p)), (p, q)), shape=(n, n))
    n_clusters, labels = connected_components(graph, directed=False)
    # virtual root n joined to the first particle of each cluster
    first = np.unique(labels, return_index=True)[1]
    rows = np.concatenate([p, np.full(n_clusters, n)])
    cols = np.concatenate([q, first])
    big = coo_matrix((np.ones(len(rows)), (rows, cols)), shape=(n + 1, n + 1)).tocsr()
    _, parent = breadth_first_order(big, n, directed=False, return_predecessors=True)
    # image shift of each particle seen from its parent, through one contact joining them
    key = np.concatenate([p * (n + 1) + q, q * (n + 1) + p])
    val = np.concatenate([shift, -shift])
    order = np.argsort(key, kind="stable")
    key, val = key[order], val[order]
    child = np.arange(n)
    par = parent[:n]
    tree = par != n  # children of the virtual root start a cluster
    step = np.zeros((n, d), np.int64)
    idx = np.searchsorted(key, par[tree] * (n + 1) + child[tree])
    step[tree] = val[idx]
    # offset of each particle from its cluster's root: sum of steps up the tree
    succ = np.where(tree, par, n)
    offset = step.copy()
    succ = np.append(succ, n)
    offset = np.vstack([offset, np.zeros((1, d), np.int64)])
    while (succ[:n] != n).any():
        offset[:n] += offset[succ[:n]]
        succ[:n] = succ[succ[:n]]
    offset = offset[:n]
    winding = offset[p] + shift - offset[q]
    comp = labels[p]
    rank = _winding_rank(comp, winding, n_clusters)
    spans = rank == d
    if return_winds:
        return labels, spans, rank > 0
    return labels, spans


def _winding_rank(comp, winding, n_clusters):
    """Rank (0 to d) of the integer windings (K, d) of each cluster, in exact integers.

    The first non-zero winding of a cluster is its first reference; the first winding not
    parallel to it the second; in 3D any winding off their plane makes the rank 3.
    """
    d = winding.shape[1]
    rank = np.zeros(n_clusters, np.int64)
    nonzero = winding.any(axis=1)
    if not nonzero.any():
        return rank
    c, w = comp[nonzero], winding[nonzero]
    firsts, at = np.unique(c, return_index=True)
    rank[firsts] = 1
    ref = np.zeros((n_clusters, d), np.int64)
    ref[firsts] = w[at]
    if d == 2:
        cross = ref[c, 0] * w[:, 1] - ref[c, 1] * w[:, 0]
        rank[np.unique(c[cross != 0])] = 2
        return rank
    cross = np.cross(ref[c], w)
    off = cross.any(axis=1)
    if not off.any():
        return rank
    firsts2, at2 = np.unique(c[off], return_index=True)
    rank[firsts2] = 2
    normal = np.zeros((n_clusters, d), np.int64)
    normal[firsts2] = cross[off][at2]
    out = np.einsum("ij,ij->i", normal[c], w) != 0
    rank[np.unique(c[out])] = 3
    return rank
