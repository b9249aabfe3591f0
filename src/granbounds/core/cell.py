"""Periodic rectangular cell (2D) or box (3D): all image arithmetic lives here.

Every function works in ``d = 2`` or ``3`` dimensions, the dimension being the length of
``box`` (only :func:`rot90` is planar).

A contact joins particle ``p`` to the image of particle ``q`` displaced by ``shift * box``;
nothing is ever guessed by minimum image, except in statistics over pairs of points
(:func:`minimum_image`), where it is what is meant.
"""

import numpy as np


def branch_vectors(x, box, contacts, shift):
    """Branch vectors ``l_c = x[q] + s_c * box - x[p]`` (section 2 of the paper).

    Parameters
    ----------
    x : (N, d) float array
        Particle centres.
    box : (d,) float array
        Cell side lengths ``(Lx, Ly[, Lz])``.
    contacts : (M, 2) int array
        Particle indices ``(p, q)`` of each contact.
    shift : (M, d) int array
        Image shift of ``q`` seen from ``p``.

    Returns
    -------
    (M, d) float array
    """
    return x[contacts[:, 1]] + shift * box - x[contacts[:, 0]]


def wrap(x, box):
    """Positions brought into ``[0, Lx) x [0, Ly) [x [0, Lz)]`` and the integer images removed.

    Returns
    -------
    wrapped : (N, d) float array
    image : (N, d) int array
        ``x = wrapped + image * box``.
    """
    image = np.floor(x / box).astype(np.int64)
    wrapped = x - image * box
    # floor can leave a value equal to L by round-off
    over = wrapped >= box
    wrapped = np.where(over, wrapped - box, wrapped)
    image = image + over
    return wrapped, image


def minimum_image(d, box):
    """Separation vectors brought to their nearest periodic image."""
    return d - box * np.round(d / box)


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
