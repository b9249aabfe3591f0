"""Certified bounds with rotation (2D): the projected lower side against the polygon side alone.

``certified_bounds_rotating(..., project=True)`` (the default) adds to the polygon network's
block CG the particle side's contact wrenches projected onto the admissible ones
(:mod:`granbounds.network.wrenches`, one factorisation); ``project=False`` is the polygon
side alone, the baseline, run in this same process on the same assembly, alternating with
the default run by run (best of ``--repeat``).  Printed per couple stiffness
``k_omega / (kn R_avg^2)``: iterations, whether the gap was reached, seconds, and the ratio
baseline / projected.

    python benchmarks/bench_certified_rotating.py                       # 20,000 disks
    python benchmarks/bench_certified_rotating.py --file packing.npz --scaled 1e-3,1
"""

from __future__ import annotations

import argparse
import time


def run(assembly, k_omega, gap, project, max_iter):
    from granbounds.analysis.bounds import certified_bounds_rotating

    t = time.perf_counter()
    cert = certified_bounds_rotating(
        assembly, k_omega, gap=gap, project=project, max_iter=max_iter
    )
    return time.perf_counter() - t, cert


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--file", help="a 2D packing (default: generate one)")
    ap.add_argument("--n", type=int, default=20_000, help="disks of the generated packing")
    ap.add_argument("--gamma", type=float, default=4.5)
    ap.add_argument("--scaled", default="1e-3,1e-2,1e-1,1,1e2", help="k_omega / (kn R_avg^2)")
    ap.add_argument("--gap", type=float, default=1e-3)
    ap.add_argument("--repeat", type=int, default=1)
    ap.add_argument(
        "--max-iter", type=int, default=None, help="CG iteration cap (default: the library's)"
    )
    args = ap.parse_args()

    import granbounds as gb
    from granbounds.analysis.rotation import couple_stiffness_scale

    if args.file:
        assembly = gb.Assembly.load(args.file)
    else:
        assembly = gb.generate_packing(args.n, args.gamma, seed=1)
    pruned = assembly.without_rattlers()[0]
    scale = couple_stiffness_scale(pruned)
    print(
        f"{pruned.n_particles} disks, {pruned.n_contacts} bonds, gap {args.gap:g}; "
        f"k_omega scale kn R_avg^2 = {scale:.4g}"
    )
    run(gb.random_network(200, 4.5, seed=1), 1.0, 1e-2, True, None)  # warm-up
    print(
        f"{'k_omega/(kn R^2)':>17} {'side':>10} {'iterations':>11} {'reached':>8} "
        f"{'seconds':>9} {'gap K':>9} {'gap G':>9}"
    )
    for s in (float(v) for v in args.scaled.split(",")):
        best = {}
        for _ in range(args.repeat):
            for project in (True, False):
                seconds, cert = run(assembly, s * scale, args.gap, project, args.max_iter)
                if project not in best or seconds < best[project][0]:
                    best[project] = (seconds, cert)
        for project in (True, False):
            seconds, cert = best[project]
            print(
                f"{s:17g} {'projected' if project else 'polygon':>10} {cert.iterations:11d} "
                f"{'yes' if cert.converged else 'NO':>8} {seconds:9.2f} "
                f"{cert.moduli['K']['gap']:9.2e} {cert.moduli['G']['gap']:9.2e}"
            )
        ratio = best[False][0] / best[True][0]
        print(f"{'':17} polygon / projected seconds: {ratio:.2f}")


if __name__ == "__main__":
    main()
