"""Benchmark of the 3D packing generator: wall and CPU time, peak memory, against the budget.

Budget: 50,000 spheres in at most 2 minutes; 10^6 spheres in at most an hour within 8 GB.

    python benchmarks/bench_packing3d.py                    # 5,000 (baseline) and 50,000
    python benchmarks/bench_packing3d.py 50000 200000 --gamma 6

Every size runs in a fresh process, so its peak resident memory (``ru_maxrss``, which counts
the numba kernels' arrays too, unlike tracemalloc) is its own.  The first size is the
baseline: later ones print their time per sphere relative to it (1.0 = linear cost), and the
two largest give the exponent ``t ~ N^b`` used to extrapolate to 10^6.  CPU time is printed
beside wall time because the machine may be shared; the ratios use CPU time.

Measured under load (2-core machine shared by 8 jobs, load average 8-15, so wall time is
5-7x the CPU time; 2026-12-16, Gamma = 6, seed 0):

    N        CPU      wall     peak RSS  FIRE steps  Gamma_J  anisotropy (jammed)
    5,000    5.2 s    47 s     0.18 GB    7,604      6.100    0.0325 (0.0271)
    50,000   106 s    604 s    0.26 GB   11,391      6.077    0.0150 (0.0149)
    200,000  378 s    711 s    0.52 GB    9,381      6.099    0.0078 (0.0087)

CPU per sphere and FIRE step: 186 ns at 50,000, 201 ns at 200,000.  Not run at 10^6: the
fitted N^0.92 gives 1,650 s CPU, but the step count fluctuates (7,600-11,400 here), so with
15,000 steps at 210 ns: ~3,200 s CPU, within the hour; peak RSS ~2.6 GB (linear).

At 50,000 the same jammed packing bonded to Gamma = 4, 4.5, 5, 5.5, 6, 8, 10 has fabric
anisotropy 0.0052, 0.0074, 0.0074, 0.0088, 0.0142, 0.0084, 0.0027; at 200,000 Gamma = 4, 5,
8, 10 give 0.0039, 0.0041, 0.0046, 0.0019 (largest bonded gap 0.061 at 8, 0.197 at 10).
"""

from __future__ import annotations

import argparse
import multiprocessing as mp
import resource
import time


def budget_seconds(n):
    """120 s at 50,000 spheres, 3600 s at 10^6, linear in between and beyond."""
    if n <= 50_000:
        return 120.0
    return 120.0 + (n - 50_000) * (3600.0 - 120.0) / (1_000_000 - 50_000)


def _one(n, gamma, seed, others, queue):
    from granbounds.spatial.packing3d import bond_to_gamma, jammed_network, packing3d_arrays

    packing3d_arrays(50, gamma, seed=1)  # numba compile or cache load
    t0, c0 = time.perf_counter(), time.process_time()
    jammed = jammed_network(n, seed=seed)
    fields = bond_to_gamma(jammed, gamma)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    m = fields["meta"]
    # the same jammed packing bonded to other targets: Gamma, anisotropy, largest gap
    table = []
    for g in others:
        c1 = time.process_time()
        mg = bond_to_gamma(jammed, g)["meta"]
        table.append(
            (
                g,
                mg["coordination_number"],
                mg["fabric_anisotropy"],
                mg["bond_gap_range"][1],
                mg["min_degree"],
                time.process_time() - c1,
            )
        )
    queue.put(
        {
            "table": table,
            "final_converged": m["protocol"]["final_stage_converged"],
            "n": n,
            "wall": wall,
            "cpu": cpu,
            "rss_gb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024**2,
            "steps": m["protocol"]["fire_steps"],
            "stages": len(m["protocol"]["stages"]),
            "n_particles": m["n_particles"],
            "gamma": m["coordination_number"],
            "gamma_jammed": m["jammed"]["coordination_number"],
            "rattlers": m["rattlers_removed"],
            "anisotropy": m["fabric_anisotropy"],
            "anisotropy_jammed": m["jammed"]["fabric_anisotropy"],
            "pressure": m["pressure"],
            "eta": m["eta_packing"],
            "max_gap": m["added_gap"]["max"],
        }
    )


def run(n, gamma, seed, others):
    ctx = mp.get_context("spawn")
    queue = ctx.Queue()
    proc = ctx.Process(target=_one, args=(n, gamma, seed, others, queue))
    proc.start()
    out = queue.get()
    proc.join()
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("n", nargs="*", type=int, default=[5_000, 50_000])
    ap.add_argument("--gamma", type=float, default=6.0)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument(
        "--others",
        type=float,
        nargs="*",
        default=[4.0, 5.0, 8.0, 10.0],
        help="further targets bonded from the same jammed packing (not timed in the total)",
    )
    args = ap.parse_args()

    rows = []
    for n in args.n:
        r = run(n, args.gamma, args.seed, args.others)
        rows.append(r)
        base = rows[0]
        per = (r["cpu"] / r["n"]) / (base["cpu"] / base["n"])
        budget = budget_seconds(n)
        print(
            f"N {n:>8}: wall {r['wall']:8.1f} s  CPU {r['cpu']:8.1f} s  peak RSS "
            f"{r['rss_gb']:.2f} GB  FIRE steps {r['steps']} ({r['stages']} stages)  "
            f"CPU/budget {r['cpu'] / budget:.2f}  CPU per sphere / baseline {per:.2f}"
        )
        print(
            f"           {r['n_particles']} spheres after {r['rattlers']} rattlers, Gamma "
            f"{r['gamma']:.4f} (jammed {r['gamma_jammed']:.4f}), fabric anisotropy "
            f"{r['anisotropy']:.4f} (jammed {r['anisotropy_jammed']:.4f}), p "
            f"{r['pressure']:.2e}, eta {r['eta']:.4f}, largest bonded gap {r['max_gap']:.3f}, "
            f"final stage converged: {r['final_converged']}"
        )
        for g, got, aniso, gap, mindeg, sec in r["table"]:
            print(
                f"           same packing at Gamma {g:5.2f}: {got:.4f}, anisotropy {aniso:.4f}, "
                f"largest bond gap {gap:+.3f}, min degree {mindeg}, {sec:.1f} s CPU"
            )
    if len(rows) >= 2:
        a, b = sorted(rows, key=lambda r: r["n"])[-2:]
        import math

        expo = math.log(b["cpu"] / a["cpu"]) / math.log(b["n"] / a["n"])
        mem = math.log(b["rss_gb"] / a["rss_gb"]) / math.log(b["n"] / a["n"])
        t6 = b["cpu"] * (1e6 / b["n"]) ** expo
        m6 = b["rss_gb"] * (1e6 / b["n"]) ** max(mem, 1.0)
        print(
            f"CPU ~ N^{expo:.2f} between N = {a['n']} and {b['n']}: extrapolated 10^6 spheres "
            f"{t6:.0f} s CPU (budget 3600 s), peak RSS ~{m6:.1f} GB (linear or worse; budget 8)"
        )


if __name__ == "__main__":
    main()
