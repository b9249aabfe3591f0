"""Sphere-packing specifics: the bond removal (numba).

Disks and spheres jam with the same kernels (:mod:`granbounds.core._jamming_kernels`), with
the settings of each dimension in :mod:`granbounds.core.jamming`.
"""

from __future__ import annotations

import numba as nb

__all__ = ["greedy_unbond"]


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
