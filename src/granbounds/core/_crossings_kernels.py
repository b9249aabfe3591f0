"""Compiled kernel of :mod:`granbounds.core.crossings`: the crossing test over a periodic cell
list.

Kept apart so that importing :mod:`granbounds.core.crossings` does not import numba; the kernel is
compiled once and cached (``cache=True``) on its first use.
"""

import numba
import numpy as np


@numba.njit(cache=True, no_cfunc_wrapper=True)
def first_crossing(mid, half, length, cell_start, cell_items, ncx, ncy):
    """First pair of crossing segments, or (-1, -1); coordinates in units of the cell.

    Segment ``i`` is compared with every segment ``j`` no longer than itself whose midpoint
    lies within ``length[i]`` of its own: any crossing pair is closer than half the sum of
    its lengths, so every such pair is seen from its longer segment.  The buckets around
    ``i`` are walked unwrapped, each visit carrying its whole-cell image offset, so every
    image of ``j`` in reach is tested once and a segment longer than the cell needs no
    tiling.
    """
    m = mid.shape[0]
    for i in range(m):
        li = length[i]
        # ceilings and cells by casts and tests (li, mid >= 0): no int/min/np.ceil to compile
        qx = li * ncx
        rx = np.int64(qx)
        if rx < qx:
            rx += 1
        qy = li * ncy
        ry = np.int64(qy)
        if ry < qy:
            ry += 1
        cx = np.int64(mid[i, 0] * ncx)
        if cx > ncx - 1:
            cx = ncx - 1
        cy = np.int64(mid[i, 1] * ncy)
        if cy > ncy - 1:
            cy = ncy - 1
        ax, ay = -half[i, 0], -half[i, 1]
        bx, by = half[i, 0], half[i, 1]
        for ux in range(cx - rx, cx + rx + 1):
            wx = ux % ncx
            imx = (ux - wx) // ncx
            for uy in range(cy - ry, cy + ry + 1):
                wy = uy % ncy
                imy = (uy - wy) // ncy
                cell = wx * ncy + wy
                for k in range(cell_start[cell], cell_start[cell + 1]):
                    j = cell_items[k]
                    lj = length[j]
                    if lj > li or (lj == li and j <= i):
                        continue
                    ox = mid[j, 0] + imx - mid[i, 0]
                    oy = mid[j, 1] + imy - mid[i, 1]
                    reach = 0.5 * (li + lj)
                    if ox * ox + oy * oy > reach * reach:
                        continue
                    px, py = ox - half[j, 0], oy - half[j, 1]
                    qx, qy = ox + half[j, 0], oy + half[j, 1]
                    tol = 1e-9 * li * lj
                    o1 = (bx - ax) * (py - ay) - (by - ay) * (px - ax)
                    o2 = (bx - ax) * (qy - ay) - (by - ay) * (qx - ax)
                    o3 = (qx - px) * (ay - py) - (qy - py) * (ax - px)
                    o4 = (qx - px) * (by - py) - (qy - py) * (bx - px)
                    if ((o1 > tol and o2 < -tol) or (o1 < -tol and o2 > tol)) and (
                        (o3 > tol and o4 < -tol) or (o3 < -tol and o4 > tol)
                    ):
                        return i, j
    return -1, -1
