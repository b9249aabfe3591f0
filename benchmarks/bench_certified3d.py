"""Certified bounds on 3D networks at scale: block CG above, projected CG forces below.

Every size runs in a fresh subprocess (peak memory = max RSS of that run).  The lower side's
projection uses Jacobi-CG on the scalar contact Laplacian plus the exact tree correction above
``PROJECTION_DIRECT_MAX`` particles (no factorisation at all), a Cholesky factor below.  As a
baseline in the same run, the exact solve by SuperLU is timed on the smallest size only (its
fill makes it hopeless beyond a few thousand spheres in 3D, see bench_analyze3d.py).
Assemblies: :func:`granbounds.core.lattice.random_network_3d` (Gamma 8, lambda 0.5).

    python benchmarks/bench_certified3d.py                     # 10^4, 10^5
    python benchmarks/bench_certified3d.py --n 1000000 --gap 1e-3

Measured on the idle 2-core machine, gap 1e-3, Gamma 8, lambda 0.5 (projection by multigrid
CG from 20,000 spheres): N = 2,744: 0.4 s (SuperLU exact 3.1 s in the same run, 8.2x),
97,336: 17.3 s, 10^6: 277 s, 7 CG iterations, gap 5.2e-4 (K), 4.3e-4 (G), 9.1 GB peak, of which
the projection set-up 83 s and the lower-side evaluations 74 s; the equilibrium residual stayed
at 1e-13.  (Before the multigrid projection and the block-energy products, under load: 10^6 in
1930 s.)
"""

from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
import time


def one_size(n, gamma, gap, seed, superlu):
    from granbounds.analysis.bounds import certified_bounds_3d
    from granbounds.core.lattice import random_network_3d

    t = time.perf_counter()
    a = random_network_3d(n, gamma, seed=seed)
    gen = time.perf_counter() - t
    t = time.perf_counter()
    c = certified_bounds_3d(a, gap=gap, rings=())
    wall = time.perf_counter() - t
    out = {
        "n": a.n_particles,
        "contacts": a.n_contacts,
        "generation_seconds": gen,
        "wall": wall,
        "iterations": c.iterations,
        "converged": c.converged,
        "gap_K": c.moduli["K"]["gap"],
        "gap_G": c.moduli["G"]["gap"],
        "K": [c.moduli["K"]["certified_lower"], c.moduli["K"]["certified_upper"]],
        "G": [c.moduli["G"]["certified_lower"], c.moduli["G"]["certified_upper"]],
        "equilibrium_residual": c.diagnostics["equilibrium_residual"],
        "projection": c.diagnostics["projection_solver"],
        "seconds": c.diagnostics["seconds"],
    }
    if superlu:
        from granbounds.analysis.moduli import analyze_3d

        t = time.perf_counter()
        r = analyze_3d(a, solver="superlu")
        out["superlu_exact_wall"] = time.perf_counter() - t
        out["K_exact"] = r.moduli["K"].exact_strain
    out["peak_rss_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, nargs="+", default=[10_000, 100_000])
    ap.add_argument("--gamma", type=float, default=8.0)
    ap.add_argument("--gap", type=float, default=1e-3)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--superlu-n", type=int, default=3_000, help="size of the SuperLU baseline")
    ap.add_argument("--one", type=int, help=argparse.SUPPRESS)
    ap.add_argument("--superlu", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.one:
        print(json.dumps(one_size(args.one, args.gamma, args.gap, args.seed, args.superlu)))
        return
    print(f"{'N':>9} {'gen s':>7} {'cert s':>8} {'iters':>6} {'gap K':>9} {'gap G':>9} "
          f"{'RSS MB':>8} {'eq.res':>8} {'proj.':>6} {'setup s':>8} {'lower s':>8}  "
          "baseline")  # fmt: skip
    for n in [args.superlu_n, *args.n]:
        base = n == args.superlu_n
        cmd = [sys.executable, __file__, "--one", str(n), "--gamma", str(args.gamma),
               "--gap", str(args.gap), "--seed", str(args.seed)]  # fmt: skip
        cmd += ["--superlu"] if base else []
        r = json.loads(subprocess.run(cmd, check=True, capture_output=True, text=True).stdout)
        extra = (
            f"SuperLU exact {r['superlu_exact_wall']:.1f} s (ratio "
            f"{r['superlu_exact_wall'] / r['wall']:.1f}); K exact {r['K_exact']:.6f} in "
            f"[{r['K'][0]:.6f}, {r['K'][1]:.6f}]"
            if base
            else ""
        )
        print(f"{r['n']:9d} {r['generation_seconds']:7.1f} {r['wall']:8.1f} {r['iterations']:6d} "
              f"{r['gap_K']:9.2e} {r['gap_G']:9.2e} {r['peak_rss_mb']:8.0f} "
              f"{r['equilibrium_residual']:8.1e} {r['projection']:>6} "
              f"{r['seconds']['projection_setup']:8.1f} {r['seconds']['lower_evaluations']:8.1f}  "
              f"{extra}", flush=True)  # fmt: skip


if __name__ == "__main__":
    main()
