"""Benchmark of the 3D ``analyze`` pipeline against scipy SuperLU on the same systems.

Full 3D analyze = rattler removal, the particle network (9 unit loadings, one
factorisation), the uniform and local-adjustment upper bounds, the equilibrium projection
(one scalar graph-Laplacian factorisation) for the uniform-stress and local lower bounds.
Every size runs in a fresh subprocess (the peak memory belongs to that run); inside it the
default back end (cvxopt CHOLMOD with METIS nested dissection) and SuperLU are timed on the
same assembly, SuperLU only up to ``--superlu-max`` particles (its fill grows much faster),
and AMG-preconditioned CG to a 1e-12 relative residual (``solver="amg"``, no factor) up to
``--amg-max`` and wherever the Cholesky run is skipped.
Assemblies come from :func:`granbounds.core.lattice.random_network_3d` (jittered cubic lattice with
random near-neighbour bonds, Gamma 8) unless a sphere packing generator is asked for.

    python benchmarks/bench_analyze3d.py                     # 3,000 to 100,000
    python benchmarks/bench_analyze3d.py --n 100000 --superlu-max 0 --no-direct-above 30000

Measured on the idle 2-core machine, Gamma 8: N = 2,744: 0.58 s (factor 0.17 s), SuperLU
3.83 s (6.6x), AMG-CG 0.80 s, 0.3 GB; N = 10,648: 3.4 s (factor 1.5 s), 0.4 GB; N = 29,791:
15.5 s (factor 9.1 s), 1.3 GB; N = 97,336: AMG-CG 36 s, 1.4 GB.
"""

from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
import time


def make_assembly(n, gamma, seed):
    from granbounds.core.lattice import random_network_3d

    return random_network_3d(n, gamma, seed=seed)


def one_size(n, gamma, seed, solvers):
    from granbounds.analysis.moduli import analyze_3d

    analyze_3d(make_assembly(200, gamma, 1))  # warm-up: imports
    t = time.perf_counter()
    assembly = make_assembly(n, gamma, seed)
    out = {"n": assembly.n_particles, "generation_seconds": time.perf_counter() - t, "runs": {}}
    for solver in solvers:
        t = time.perf_counter()
        res = analyze_3d(assembly, solver=solver)
        wall = time.perf_counter() - t
        sec = res.diagnostics["seconds"]
        out["runs"][solver] = {
            "wall": wall,
            "backend": res.diagnostics["primal"]["solver"],
            "primal_factor": sec.get("primal_factor", 0.0),
            "statics": sec.get("statics", 0.0),
            "K_exact": res.moduli["K"].exact_strain,
            "G_exact": res.moduli["G"].exact_strain,
            "G_lower": res.moduli["G"].local_lower,
            "residual": res.diagnostics["primal"]["residual"],
            "equilibrium_residual": res.diagnostics["statics"]["equilibrium_residual"],
        }
    out["peak_rss_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, nargs="+", default=[3_000, 10_000, 30_000, 100_000])
    ap.add_argument("--gamma", type=float, default=8.0)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--superlu-max", type=int, default=3_000)
    ap.add_argument("--amg-max", type=int, default=3_000, help="AMG-CG runs up to this N")
    ap.add_argument(
        "--no-direct-above", type=int, default=30_000, help="skip the Cholesky run above this N"
    )
    ap.add_argument("--one", type=int, help=argparse.SUPPRESS)
    ap.add_argument("--solvers", nargs="+", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.one:
        print(json.dumps(one_size(args.one, args.gamma, args.seed, args.solvers)))
        return
    print(f"{'N':>9} {'auto s':>9} {'factor':>8} {'statics':>8} {'superlu s':>10} "
          f"{'ratio':>7} {'amg s':>8} {'RSS MB':>8}  K, G exact, G lower")  # fmt: skip
    for n in args.n:
        solvers = (["auto"] if n <= args.no_direct_above else []) + (
            ["amg"] if n <= args.amg_max or n > args.no_direct_above else []
        )
        solvers += ["superlu"] if n <= args.superlu_max else []
        cmd = [sys.executable, __file__, "--one", str(n), "--gamma", str(args.gamma),
               "--seed", str(args.seed), "--solvers", *solvers]  # fmt: skip
        r = json.loads(subprocess.run(cmd, check=True, capture_output=True, text=True).stdout)
        a = r["runs"].get("auto")
        g = r["runs"].get("amg")
        s = r["runs"].get("superlu")
        su = (
            f"{s['wall']:10.2f} {s['wall'] / a['wall']:7.2f}" if s and a else f"{'-':>10} {'-':>7}"
        )
        au = (f"{a['wall']:9.2f} {a['primal_factor']:8.2f} {a['statics']:8.2f}" if a
              else f"{'-':>9} {'-':>8} {'-':>8}")  # fmt: skip
        v = a or g
        gw = f"{g['wall']:8.2f}" if g else f"{'-':>8}"
        print(f"{r['n']:9d} {au} {su} {gw} {r['peak_rss_mb']:8.0f}  "
              f"{v['K_exact']:.6f} {v['G_exact']:.6f} {v['G_lower']:.6f}", flush=True)  # fmt: skip


if __name__ == "__main__":
    main()
