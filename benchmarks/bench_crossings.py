"""Benchmark of the crossing test: the untiled cell-list kernel against the tiled one it
replaced (the old code, kept below as the baseline), on the same assemblies in one run.

The old kernel tiled the cell until it was 4 times the longest contact, so one contact as
long as the cell multiplied the work and memory by 16; the new one walks the buckets
unwrapped with image offsets and never tiles.  Printed: seconds of each and the ratio.

    python benchmarks/bench_crossings.py             # 20,000 and 200,000 particles
    python benchmarks/bench_crossings.py --n 1000000

"New" is :func:`granbounds.core.crossings.check_no_crossings` as it is: the NumPy grid up to
300,000 contacts (unless long contacts would fill it), the compiled untiled walk above.

Measured (2-core machine, load average ~11 from other jobs, 2026-12-16; rerun idle).  The
compiled walk alone, before the NumPy grid was merged: N = 20,000 planar 0.17 s new / 0.24 s
old (ratio 1.4), with one long bond 0.04 s / 1.15 s (28); N = 200,000 planar 1.9 s / 5.9 s
(3.1), one long bond 1.1 s / 20.1 s (18); most of the planar gain is from walking the
segments in bucket order.  With the NumPy grid at N = 20,000 (test suite running beside):
planar 0.48 s / 0.44 s (0.92), one long bond 0.56 s / 2.35 s (4.2).
"""

from __future__ import annotations

import argparse
import time

import numba
import numpy as np

from granbounds import Assembly, random_network
from granbounds.core.cell import wrap
from granbounds.core.crossings import check_no_crossings


def old_check(assembly):
    """The tiled crossing test as it was (granbounds before issue 12)."""
    l = assembly.branch_vectors
    m = len(l)
    box = assembly.box
    length = np.hypot(l[:, 0], l[:, 1])
    mid, _ = wrap(assembly.x[assembly.contacts[:, 0]] + 0.5 * l, box)
    half = 0.5 * l
    reps = np.maximum(1, np.ceil(4.0 * length.max() / box).astype(np.int64))
    if (reps > 1).any():
        ix, iy = np.meshgrid(np.arange(reps[0]), np.arange(reps[1]), indexing="ij")
        offsets = np.stack([ix.ravel(), iy.ravel()], axis=1) * box
        mid = (mid[None] + offsets[:, None]).reshape(-1, 2)
        half = np.tile(half, (len(offsets), 1))
        length = np.tile(length, len(offsets))
        box = box * reps
    target = max(float(np.median(length)), 1e-300)
    ncx = max(1, int(box[0] / target))
    ncy = max(1, int(box[1] / target))
    csx, csy = box[0] / ncx, box[1] / ncy
    cell = np.minimum((mid[:, 0] / csx).astype(np.int64), ncx - 1) * ncy + np.minimum(
        (mid[:, 1] / csy).astype(np.int64), ncy - 1
    )
    items = np.argsort(cell, kind="stable")
    start = np.searchsorted(cell[items], np.arange(ncx * ncy + 1))
    return _old_first_crossing(mid, half, length, box, start, items, ncx, ncy, csx, csy), m


@numba.njit(cache=True)
def _old_first_crossing(mid, half, length, box, cell_start, cell_items, ncx, ncy, csx, csy):
    """First pair of crossing segments, or (-1, -1).

    Segment ``i`` is compared with every segment ``j`` no longer than itself whose midpoint
    lies within ``length[i]`` of its own (periodic): any crossing pair is closer than half
    the sum of its lengths, so every such pair is seen from its longer segment.
    """
    m = mid.shape[0]
    for i in range(m):
        li = length[i]
        rx = min(int(np.ceil(li / csx)), (ncx - 1) // 2)
        ry = min(int(np.ceil(li / csy)), (ncy - 1) // 2)
        cx = min(int(mid[i, 0] / csx), ncx - 1)
        cy = min(int(mid[i, 1] / csy), ncy - 1)
        ax, ay = -half[i, 0], -half[i, 1]
        bx, by = half[i, 0], half[i, 1]
        for dx in range(-rx, rx + 1):
            for dy in range(-ry, ry + 1):
                cell = ((cx + dx) % ncx) * ncy + (cy + dy) % ncy
                for k in range(cell_start[cell], cell_start[cell + 1]):
                    j = cell_items[k]
                    lj = length[j]
                    if lj > li or (lj == li and j <= i):
                        continue
                    ox = mid[j, 0] - mid[i, 0]
                    oy = mid[j, 1] - mid[i, 1]
                    ox -= box[0] * np.round(ox / box[0])
                    oy -= box[1] * np.round(oy / box[1])
                    if ox * ox + oy * oy > (0.5 * (li + lj)) ** 2:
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


def with_long_contact(a):
    """``a`` plus one particle bonded to its own image one cell along x (it crosses)."""
    n = a.n_particles
    return Assembly(
        box=a.box,
        x=np.vstack([a.x, [[0.5 * a.box[0], 0.5 * a.box[1]]]]),
        r=np.concatenate([a.r, [0.1]]),
        contacts=np.vstack([a.contacts, [[n, n]]]),
        shift=np.vstack([a.shift, [[1, 0]]]),
    )


def timed(f, a, repeat=3):
    best = np.inf
    for _ in range(repeat):
        t = time.perf_counter()
        try:
            f(a)
        except Exception:  # noqa: BLE001 - a crossing found is a result here
            pass
        best = min(best, time.perf_counter() - t)
    return best


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, nargs="+", default=[20_000, 200_000])
    args = ap.parse_args()
    warm = random_network(100, 4.5, seed=0)
    check_no_crossings(warm)
    old_check(warm)
    print(f"numba {numba.__version__}; best of 3; ratio = old / new (> 1: new faster)")
    for n in args.n:
        a = random_network(n, 4.5, seed=1)
        new_s, old_s = timed(check_no_crossings, a), timed(old_check, a)
        print(f"N={n:>9,} planar:        new {new_s:8.3f} s  old {old_s:8.3f} s  "
              f"ratio {old_s / new_s:5.2f}")  # fmt: skip
        b = with_long_contact(a)
        new_s, old_s = timed(check_no_crossings, b, 1), timed(old_check, b, 1)
        print(f"N={n:>9,} one long bond: new {new_s:8.3f} s  old {old_s:8.3f} s  "
              f"ratio {old_s / new_s:5.2f}")  # fmt: skip


if __name__ == "__main__":
    main()
