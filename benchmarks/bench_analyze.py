"""Benchmark of the full ``analyze`` pipeline against scipy SuperLU on the same systems.

Full analyze = rattler removal, polygons on the torus (with the crossing test), both
networks, four unit loadings each, all six estimates of K, G_pure, G_simple, G.  Every size
runs in a fresh subprocess, so the peak memory (max RSS) belongs to that run alone; inside it
the default back end and SuperLU (factor once, solve the four loadings) are timed side by
side on the same assembly, after one small warm-up call (numba's cached kernels load then).

    python benchmarks/bench_analyze.py                 # 50,000 and 200,000 particles
    python benchmarks/bench_analyze.py --n 20000 --dual-exact
"""

from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
import time


def make_assembly(n, gamma, seed, source):
    if source == "packing":
        from granbounds.planar.packing import generate_packing

        return generate_packing(n, gamma, seed=seed)
    from granbounds import random_network

    return random_network(n, gamma, seed=seed)


def one_size(n, gamma, seed, dual_exact, solvers, source):
    from granbounds import analyze, random_network

    analyze(random_network(200, gamma, seed=1))  # warm-up: numba cache, imports
    t = time.perf_counter()
    assembly = make_assembly(n, gamma, seed, source)
    gen = time.perf_counter() - t
    out = {"n": n, "source": source, "generation_seconds": gen, "runs": {}}
    for solver in solvers:
        t = time.perf_counter()
        res = analyze(assembly, solver=solver, dual_exact=dual_exact)
        wall = time.perf_counter() - t
        sec = res.diagnostics["seconds"]
        out["runs"][solver] = {
            "wall": wall,
            "backend": res.diagnostics["primal"]["solver"],
            "factor": sec.get("primal_factor", 0.0) + sec.get("dual_factor", 0.0),
            "topology": sec["topology"],
            "K_exact": res.moduli["K"].exact_strain,
            "G_exact": res.moduli["G"].exact_strain,
            "gamma": res.coordination_number,
        }
    out["peak_rss_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, nargs="+", default=[50_000, 200_000])
    ap.add_argument("--gamma", type=float, default=5.0)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--dual-exact", action="store_true", help="solve the polygon network too")
    ap.add_argument(
        "--solvers",
        default="auto,cholespy,superlu",
        help="comma-separated back ends; the last one is the baseline of the ratios",
    )
    ap.add_argument(
        "--source",
        choices=["packing", "random"],
        default="packing",
        help="jammed disk packing (granbounds.planar.packing) or random Delaunay network",
    )
    ap.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args()
    solvers = args.solvers.split(",")
    if args.child:
        out = one_size(
            args.n[0], args.gamma, args.seed, args.dual_exact or None, solvers, args.source
        )
        print(json.dumps(out))
        return
    print(
        f"{'N':>8} {'source':>8} {'solver':>9} {'backend':>9} {'analyze s':>9} {'factor s':>8} "
        f"{'x faster':>8} {'factor x':>8} {'peak MB':>8} {'K exact':>14} {'G exact':>14}"
    )
    for n in args.n:
        cmd = [
            sys.executable,
            __file__,
            "--child",
            "--n",
            str(n),
            "--gamma",
            str(args.gamma),
            "--seed",
            str(args.seed),
            "--source",
            args.source,
            "--solvers",
            args.solvers,
        ]
        if args.dual_exact:
            cmd.append("--dual-exact")
        proc = subprocess.run(cmd, capture_output=True, text=True)
        if proc.returncode:
            sys.exit(f"N = {n} failed:\n{proc.stderr}")
        r = json.loads(proc.stdout)
        base = r["runs"][solvers[-1]]
        for solver in solvers:
            a = r["runs"][solver]
            print(
                f"{n:>8} {r['source'][:8]:>8} {solver:>9} {a['backend']:>9} {a['wall']:>9.2f} "
                f"{a['factor']:>8.2f} {base['wall'] / a['wall']:>8.2f} "
                f"{base['factor'] / a['factor']:>8.2f} {r['peak_rss_mb']:>8.0f} "
                f"{a['K_exact']:>14.10f} {a['G_exact']:>14.10f}"
            )
        print(f"{'':>8} generation {r['generation_seconds']:.1f} s, Gamma {a['gamma']:.3f}")


if __name__ == "__main__":
    main()
