"""The bond removal that keeps a 2D network planar (numba).

The jamming kernels (cell lists, harmonic forces, FIRE) and their 2D settings are those of
both dimensions, :mod:`granbounds.core._jamming_kernels` and :mod:`granbounds.core.jamming`.
"""

from __future__ import annotations

import numba as nb

__all__ = ["greedy_removal"]


@nb.njit(cache=True, no_cfunc_wrapper=True)
def greedy_removal(order, p, q, left, right, degree, parent, removed, n_remove, min_degree):
    """Remove bonds in ``order`` keeping the removed set a forest of the dual network.

    A bond may go when its two particles keep at least ``min_degree`` bonds and its two
    faces are not yet merged (union-find ``parent`` over the polygons): the removed bonds
    then form a forest of the dual network, so every merged face is still a disk, the
    network stays connected and spans the cell.  ``degree``, ``parent`` and ``removed``
    are updated in place, so a second pass with a smaller ``min_degree`` continues the first.

    Returns
    -------
    int, the number of bonds removed in this pass
    """
    count = 0
    for t in range(len(order)):
        if count >= n_remove:
            break
        c = order[t]
        if removed[c] or degree[p[c]] <= min_degree or degree[q[c]] <= min_degree:
            continue
        a = left[c]
        while parent[a] != a:
            parent[a] = parent[parent[a]]
            a = parent[a]
        b = right[c]
        while parent[b] != b:
            parent[b] = parent[parent[b]]
            b = parent[b]
        if a == b:
            continue
        if a < b:  # the larger root joins the smaller (no min/max overloads to compile)
            parent[b] = a
        else:
            parent[a] = b
        removed[c] = True
        degree[p[c]] -= 1
        degree[q[c]] -= 1
        count += 1
    return count
