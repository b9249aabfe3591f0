"""Benchmark of the 3D ``analyze`` pipeline against scipy SuperLU on the same systems.

Full 3D analyze = rattler removal, the particle network (9 unit loadings, one
factorisation), the uniform and local-adjustment upper bounds, the equilibrium projection
(one scalar graph-Laplacian factorisation) for the uniform-stress and local lower bounds.
Every size runs in a fresh subprocess (the peak memory belongs to that run); inside it the
default back end (cvxopt CHOLMOD with METIS nested dissection) and SuperLU are timed on the
same assembly, SuperLU only up to ``--superlu-max`` particles (its fill grows much faster).
Assemblies come from :func:`granbounds.lattice.random_network_3d` (jittered cubic lattice with
random near-neighbour bonds, Gamma 8) unless a sphere packing generator is asked for.

    python benchmarks/bench_analyze3d.py                     # 10,000, 30,000 and 100,000
    python benchmarks/bench_analyze3d.py --n 100000 --superlu-max 30000
"""

from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
import time


def make_assembly(n, gamma, seed):
    from granbounds.lattice import random_network_3d

    return random_network_3d(n, gamma, seed=seed)


def one_size(n, gamma, seed, solvers):
    from granbounds.moduli3d import analyze_3d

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
    ap.add_argument("--n", type=int, nargs="+", default=[10_000, 30_000, 100_000])
    ap.add_argument("--gamma", type=float, default=8.0)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--superlu-max", type=int, default=30_000)
    ap.add_argument("--one", type=int, help=argparse.SUPPRESS)
    ap.add_argument("--solvers", nargs="+", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.one:
        print(json.dumps(one_size(args.one, args.gamma, args.seed, args.solvers)))
        return
    print(f"{'N':>9} {'auto s':>9} {'factor':>8} {'statics':>8} {'superlu s':>10} "
          f"{'ratio':>7} {'RSS MB':>8}  K, G exact, G lower")  # fmt: skip
    for n in args.n:
        solvers = ["auto"] + (["superlu"] if n <= args.superlu_max else [])
        cmd = [sys.executable, __file__, "--one", str(n), "--gamma", str(args.gamma),
               "--seed", str(args.seed), "--solvers", *solvers]  # fmt: skip
        r = json.loads(subprocess.run(cmd, check=True, capture_output=True, text=True).stdout)
        a = r["runs"]["auto"]
        s = r["runs"].get("superlu")
        su = f"{s['wall']:10.2f} {s['wall'] / a['wall']:7.2f}" if s else f"{'-':>10} {'-':>7}"
        print(f"{r['n']:9d} {a['wall']:9.2f} {a['primal_factor']:8.2f} {a['statics']:8.2f} "
              f"{su} {r['peak_rss_mb']:8.0f}  {a['K_exact']:.6f} {a['G_exact']:.6f} "
              f"{a['G_lower']:.6f}", flush=True)  # fmt: skip


if __name__ == "__main__":
    main()
