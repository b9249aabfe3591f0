"""Rotating ``analyze`` (both rotating networks, both exact solves) against the non-rotating one.

The issue's target: ``analyze --k-omega KW`` of 50,000 particles at most 3x the non-rotating
``analyze`` of the same assembly.  Both run in this one process on the same assembly, after a
small warm-up (numba caches, imports), each timed ``--repeat`` times (best kept), so the ratio
holds on a loaded machine as well as an idle one.

Rotating analyze = rattler removal, polygons, the rotating particle network (3N unknowns:
exact solve, uniform and local upper bounds) and the rotating polygon network (3F unknowns:
uniform moment potentials, local lower bound, exact solve, duality check).

    python benchmarks/bench_rotation.py                     # 50,000 particles, k_omega = 1
    python benchmarks/bench_rotation.py --n 20000 --k-omega 0.01 --source packing

Measured at 50,000 particles, random_network, k_omega = kn R^2, on 2 cores shared with 7 other
jobs (load average ~9, both times inflated; rerun idle): rotating 12.48 s, non-rotating
5.37 s, ratio 2.33 (best of 3, interleaved); duality error 1.2e-14.
"""

from __future__ import annotations

import argparse
import json
import time


def make_assembly(n, gamma, seed, source):
    if source == "packing":
        from granbounds.planar.packing import generate_packing

        return generate_packing(n, gamma, seed=seed)
    from granbounds import random_network

    return random_network(n, gamma, seed=seed)


def best_of(repeat, fn):
    best, out = float("inf"), None
    for _ in range(repeat):
        t = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t)
    return best, out


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=50_000)
    ap.add_argument("--gamma", type=float, default=4.4)
    ap.add_argument("--seed", type=int, default=3)
    ap.add_argument("--k-omega", type=float, default=1.0, help="couple stiffness, units of kn R^2")
    ap.add_argument("--source", choices=("random_network", "packing"), default="random_network")
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()

    from granbounds import analyze, random_network
    from granbounds.analysis.rotation import analyze_rotating, couple_stiffness_scale

    warm = random_network(300, args.gamma, seed=1)
    analyze(warm)
    analyze_rotating(warm, 1.0)
    assembly = make_assembly(args.n, args.gamma, args.seed, args.source)
    k_omega = args.k_omega * couple_stiffness_scale(assembly)
    # interleaved, best of each: a load that comes and goes hits both alike
    t_plain = t_rot = float("inf")
    for _ in range(args.repeat):
        t, plain = best_of(1, lambda: analyze(assembly, dual_exact=True))
        t_plain = min(t_plain, t)
        t, rot = best_of(1, lambda: analyze_rotating(assembly, k_omega))
        t_rot = min(t_rot, t)
    out = {
        "n_particles": rot.n_particles,
        "n_polygons": rot.n_polygons,
        "source": args.source,
        "k_omega_scaled": args.k_omega,
        "analyze_seconds": t_plain,
        "analyze_rotating_seconds": t_rot,
        "ratio": t_rot / t_plain,
        "target_ratio": 3.0,
        "rotating_seconds": rot.diagnostics["seconds"],
        "plain_seconds": plain.diagnostics["seconds"],
        "duality_error": rot.diagnostics["duality_error"],
        "solvers": [rot.diagnostics["rotating"]["solver"], rot.diagnostics["polygons"]["solver"]],
    }
    print(json.dumps(out, indent=2))
    print(
        f"rotating analyze / analyze = {t_rot:.2f} s / {t_plain:.2f} s = {t_rot / t_plain:.2f} "
        f"(target <= 3) at N = {rot.n_particles:,}"
    )


if __name__ == "__main__":
    main()
