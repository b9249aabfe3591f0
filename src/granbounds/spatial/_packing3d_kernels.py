"""Sphere-packing specifics: the FIRE and cell-list settings in 3D, and the bond removal.

Disks and spheres jam with the same numba kernels (:mod:`granbounds.core._jamming_kernels`).
"""

from __future__ import annotations

import numba as nb

__all__ = ["CELLS_PER_CUTOFF", "RMS_FRACTION", "greedy_unbond"]

#: FIRE also stops when the rms residual is this fraction of the max-residual threshold
#: (0.1 in 2D: the slow modes of 3D packings near jamming make the last halving of the rms
#: residual cost as much as the whole decompression).
RMS_FRACTION = 0.2
#: Cell-list cells half the neighbour cut-off wide, each sphere searching the cells within
#: its own reach (about half the volume of cut-off-wide cells in a polydisperse packing).
CELLS_PER_CUTOFF = 2


@nb.njit(cache=True, no_cfunc_wrapper=True)
def greedy_unbond(order, p, q, degree, removed, keep, n_remove, min_degree):
    """Unbond contacts in ``order`` while both particles keep more than ``min_degree`` bonds.

    ``keep`` marks bonds that must stay (they reconnect the network); ``degree`` and
    ``removed`` are updated in place, so a second pass with a smaller ``min_degree``
    continues the first.

    Returns
    -------
    int, the number of bonds removed in this pass
    """
    count = 0
    for t in range(len(order)):
        if count >= n_remove:
            break
        c = order[t]
        if removed[c] or keep[c] or degree[p[c]] <= min_degree or degree[q[c]] <= min_degree:
            continue
        removed[c] = True
        degree[p[c]] -= 1
        degree[q[c]] -= 1
        count += 1
    return count
