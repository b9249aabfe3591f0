"""Benchmark of the packing generator: wall and CPU time, peak memory, against the budget.

Budget: 50,000 disks in at most 30 s; 1,000,000 disks in at most 20 minutes within 8 GB.

    python benchmarks/bench_packing.py            # 50,000 disks, Gamma = 5
    python benchmarks/bench_packing.py 1000000 --gamma 4.5

The numba kernels are compiled (or loaded from the cache) by a small warm-up run first, timed
separately.  CPU time is printed beside wall time because the machine may be shared.

Measured (2-core machine shared with other jobs, 2026-12-12): 50,000 disks Gamma = 5 in
25.6 s wall / 20.9 s CPU (10,011 FIRE steps), Gamma = 4 seed 1 in 22.5 s CPU; 10^6 disks
Gamma = 5 in 851 s wall / 801 s CPU (16,752 FIRE steps), peak RSS 1.74 GB.
"""

from __future__ import annotations

import argparse
import resource
import time

import numpy as np

from granbounds.planar.packing import generate_packing
from granbounds.planar.triangulation import periodic_triangulation


def budget_seconds(n):
    """30 s at 50,000 disks, 1200 s at 10^6, linear in between and beyond."""
    return 30.0 + (n - 50_000) * (1200.0 - 30.0) / (1_000_000 - 50_000) if n > 50_000 else 30.0


def peak_rss_gb():
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024**2


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("n", nargs="?", type=int, default=50_000)
    ap.add_argument("--gamma", type=float, default=5.0)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()

    t0, c0 = time.perf_counter(), time.process_time()
    generate_packing(200, args.gamma, seed=1)
    print(
        f"warm-up (numba compile or cache load, 200 disks): {time.perf_counter() - t0:.1f} s "
        f"wall, {time.process_time() - c0:.1f} s CPU"
    )

    t0, c0 = time.perf_counter(), time.process_time()
    a = generate_packing(args.n, args.gamma, seed=args.seed)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    m = a.meta

    t1 = time.perf_counter()
    periodic_triangulation(a.x, a.box, radii=a.r)
    t_tri = time.perf_counter() - t1

    budget = budget_seconds(args.n)
    print(f"generate_packing({args.n}, {args.gamma}):")
    print(f"  wall {wall:.1f} s, CPU {cpu:.1f} s, peak RSS {peak_rss_gb():.2f} GB")
    print(
        f"  budget {budget:.0f} s: wall / budget = {wall / budget:.2f}, CPU / budget = "
        f"{cpu / budget:.2f}"
    )
    print(f"  of which one power triangulation of the result: {t_tri:.1f} s")
    stages = m["protocol"]["stages"]
    print(
        f"  FIRE steps {m['protocol']['fire_steps']} in {len(stages)} stages, "
        f"{m['protocol']['neighbour_rebuilds']} neighbour-list rebuilds"
    )
    for s in stages:
        print(f"    phi {s['phi']:.5f}  p {s['pressure']:.3e}  cumulative steps {s['steps']}")
    print(
        f"  {m['n_particles']} disks after {m['rattlers_removed']} rattlers, Gamma "
        f"{m['coordination_number']:.4f} (jammed {m['jammed']['coordination_number']:.4f}), "
        f"eta {m['eta']:.4f} (packing {m['eta_packing']:.4f}, relation "
        f"{m['eta_relation']:.4f})"
    )
    print(
        f"  fabric anisotropy {m['fabric_anisotropy']:.4f} (jammed contacts "
        f"{m['jammed']['fabric_anisotropy']:.4f}), pressure {m['pressure']:.2e}, mean overlap "
        f"{m['overlap']['mean']:.2e}, max overlap {m['overlap']['max']:.2e}"
    )
    mean_r = float(np.mean(a.r))
    print(
        f"  cell {a.box[0] / mean_r:.1f} x {a.box[1] / mean_r:.1f} mean radii "
        f"(paper: L_box ~ 425 R_avg at N = 50,000)"
    )


if __name__ == "__main__":
    main()
