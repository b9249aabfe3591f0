"""How long does the paper's full sweep (9 Gamma x 9 lambda, N = 50,000) take here?

The target is 10 minutes on this 2-core machine.  The full sweep is too long to run inside a
benchmark on a shared machine, so this script measures its parts and EXTRAPOLATES:

1. packing generation (granbounds.planar.packing.generate_packing, else random_network) at a few
   N, up to one packing of N = 50,000 itself (or, with --quick, fitted to ``t = a N^b`` and
   extrapolated);
2. one analysis point (granbounds.analysis.moduli.analyze) at N = 50,000 on a network of the same
   size, split into topology (rattlers, polygons, planarity), assembly, factorisation and
   solve (``diagnostics["seconds"]``); "bounds" is the rest (local adjustment, energies);
3. a reduced end-to-end sweep (run_sweep, local processes) for the parallel efficiency.

Timings on a machine shared with other engineers are noisy: the load average is printed
before and after; rerun on an idle machine for numbers to quote.

    python benchmarks/bench_sweep.py            # 10-30 minutes: one real 50,000-disk packing
    python benchmarks/bench_sweep.py --quick    # about 1-2 minutes, all extrapolated
"""

from __future__ import annotations

import argparse
import os
import resource
import tempfile
import time

import numpy as np

from granbounds import analyze, random_network
from granbounds.study import sweep as sw

FULL_GAMMAS = len(sw.PAPER_GAMMAS)
FULL_LAMBDAS = len(sw.PAPER_LAMBDAS)
FULL_N = sw.PAPER_N
TARGET = 600.0


def load():
    return "load average {:.2f} {:.2f} {:.2f}".format(*os.getloadavg())


def time_generation(sizes, gamma, generator):
    out, last = [], None
    for n in sizes:
        t = time.perf_counter()
        try:
            a = sw.make_assembly(n, gamma, seed=0, generator=generator)
        except Exception as exc:  # noqa: BLE001 - report and go on
            print(f"  generate N = {n:>6} Gamma = {gamma:g}: FAILED ({exc})")
            continue
        dt = time.perf_counter() - t
        out.append((n, dt))
        last = a
        print(f"  generate N = {n:>6} Gamma = {gamma:g}: {dt:7.2f} s ({a.n_particles} kept)")
    return out, last


def fit_power(pairs):
    n = np.log([p[0] for p in pairs])
    t = np.log([p[1] for p in pairs])
    b, loga = np.polyfit(n, t, 1)
    return float(np.exp(loga)), float(b)


def time_point(assembly, lam):
    rss0 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    t = time.perf_counter()
    r = analyze(assembly, kn=1.0, kt=lam)
    wall = time.perf_counter() - t
    s = r.diagnostics["seconds"]
    parts = {
        "topology": s.get("topology", 0.0),
        "assembly": s.get("primal_assembly", 0.0) + s.get("dual_assembly", 0.0),
        "factorisation": s.get("primal_factor", 0.0) + s.get("dual_factor", 0.0),
        "solve": s.get("primal_solve", 0.0) + s.get("dual_solve", 0.0),
    }
    parts["bounds and the rest"] = max(s["total"] - sum(parts.values()), 0.0)
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return wall, parts, (rss - rss0) / 1024


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--generator", default="auto", choices=sw.GENERATORS)
    ap.add_argument("--workers", type=int, default=os.cpu_count())
    ap.add_argument(
        "--sizes",
        help="packing sizes to time, comma-separated (default 1000,2000 with --quick, else "
        "3000,12000,50000: the last is the real size, so no extrapolation in N)",
    )
    args = ap.parse_args()
    gen = sw.packing_generator(args.generator)
    if args.sizes:
        sizes = tuple(int(v) for v in args.sizes.split(","))
    else:
        sizes = (1000, 2000) if args.quick else (3000, 12_000, FULL_N)
    n_sweep = 1000 if args.quick else 3000
    n_point = 20_000 if args.quick else FULL_N
    print(f"bench_sweep: generator {gen}, {args.workers} workers, {os.cpu_count()} cores")
    print(f"  before: {load()}  (shared machine: timings are noisy)")

    # 1. generation
    print("1. packing generation")
    try:  # compile the generator's kernels outside the timings
        sw.make_assembly(1000, 5.0, seed=1, generator=gen)
    except Exception as exc:  # noqa: BLE001 - a warm-up only
        print(f"  (warm-up failed: {exc})")
    gen_times, big = time_generation(sizes, 5.0, gen)
    measured = dict(gen_times)
    if FULL_N in measured:
        t_gen_full = measured[FULL_N]
        print(f"  N = {FULL_N:,}: {t_gen_full:.0f} s per packing (MEASURED, one packing)")
    else:
        a, b = fit_power(gen_times)
        t_gen_full = a * FULL_N**b
        print(
            f"  fit t = {a:.3g} N^{b:.2f}  ->  N = {FULL_N:,}: {t_gen_full:.0f} s per packing "
            "(EXTRAPOLATED)"
        )

    # 2. one analysis point at n_point particles
    print(f"2. one analysis point at N = {n_point:,}")
    point_times = []
    if big is not None and big.meta["sweep"]["n"] == n_point:
        wall, parts, mem = time_point(big, 0.5)
        split = ", ".join(f"{k} {v:.2f}" for k, v in parts.items())
        print(
            f"  the generated packing (Gamma = 5, {big.n_particles} disks): {wall:6.2f} s  "
            f"({split});  peak RSS +{mem:.0f} MB"
        )
        point_times.append(wall)
    for gamma in (4.0, 5.0, 6.0):
        net = random_network(n_point, gamma, seed=0)
        analyze(random_network(500, gamma, seed=1), kt=0.5)  # compile kernels first
        wall, parts, mem = time_point(net, 0.5)
        point_times.append(wall)
        split = ", ".join(f"{k} {v:.2f}" for k, v in parts.items())
        print(
            f"  random_network Gamma = {gamma:g}: {wall:6.2f} s  ({split});  "
            f"peak RSS +{mem:.0f} MB"
        )
    t_point = float(np.mean(point_times))
    t_point_full = t_point * (FULL_N / n_point) ** 1.2 if n_point != FULL_N else t_point
    if n_point != FULL_N:
        print(f"  -> N = {FULL_N:,}: {t_point_full:.1f} s per point (EXTRAPOLATED as N^1.2)")

    # 3. a reduced end-to-end sweep for the parallel efficiency
    grid = sw.Grid(gammas=(4.0, 5.0), lambdas=(0.05, 0.5, 1.0), n=n_sweep)
    print(f"3. reduced sweep: 2 Gamma x 3 lambda at N = {n_sweep:,}, {args.workers} workers")
    with tempfile.TemporaryDirectory() as d:
        res = sw.run_sweep(grid, d, workers=args.workers, generator=gen)
        rows = res.rows
    serial = sum(r["seconds"] for r in rows) + sum(
        {r["gamma_target"]: r["seconds_generation"] or 0.0 for r in rows}.values()
    )
    eff = serial / (res.seconds * args.workers)
    print(
        f"  wall {res.seconds:.1f} s; work {serial:.1f} s (generation + points); "
        f"parallel efficiency {eff:.2f} on {args.workers} workers (incl. worker start-up)"
    )
    gen_share = sum({r["gamma_target"]: r["seconds_generation"] or 0 for r in rows}.values())
    print(f"  share: generation {gen_share / serial:.0%}, analysis {1 - gen_share / serial:.0%}")

    # extrapolation
    work = FULL_GAMMAS * t_gen_full + FULL_GAMMAS * FULL_LAMBDAS * t_point_full
    wall = work / (args.workers * min(eff, 1.0))
    print("EXTRAPOLATION (not a measurement) of the full sweep, 81 points at N = 50,000:")
    print(
        f"  generation {FULL_GAMMAS} x {t_gen_full:.0f} s = {FULL_GAMMAS * t_gen_full:.0f} s; "
        f"analysis 81 x {t_point_full:.1f} s = {81 * t_point_full:.0f} s; work {work:.0f} s"
    )
    print(
        f"  wall on {args.workers} workers at efficiency {min(eff, 1.0):.2f}: {wall:.0f} s "
        f"= {wall / 60:.1f} min (target {TARGET / 60:.0f} min: ratio {wall / TARGET:.2f})"
    )
    ideal = work / args.workers
    print(
        f"  wall at perfect parallel efficiency (long tasks amortise worker start-up): "
        f"{ideal:.0f} s = {ideal / 60:.1f} min (ratio to target {ideal / TARGET:.2f})"
    )
    no_gen = FULL_GAMMAS * FULL_LAMBDAS * t_point_full / (args.workers * min(eff, 1.0))
    print(f"  with the 9 packings already cached: {no_gen:.0f} s = {no_gen / 60:.1f} min")
    print(f"  after: {load()}")


if __name__ == "__main__":
    main()
