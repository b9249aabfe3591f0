"""Benchmark: certified bounds (block CG on both networks) to a relative gap, time and memory.

Each size runs in its own subprocess so that its peak memory is its own.  Generation of the
random network (:func:`granbounds.random_network`) is timed separately and is not part of the
measurement; the peak resident memory of the certification is sampled from /proc every 20 ms
(``peak_rss``, absolute, includes the assembly itself) and its growth over the resident size
just before the call (``rss_growth``).  With ``--direct`` the exact solve of
:func:`granbounds.analyze` runs too, for the time ratio and to check that the certified interval
brackets the exact moduli.

Usage::

    OPENBLAS_NUM_THREADS=1 python benchmarks/bench_certified.py --sizes 1e5 1e6 --direct 1e5
    python benchmarks/bench_certified.py --sizes 1e7 --rings    # only with > 16 GB free

Measured (2 cores, 2026-12-12, random_network gamma 4.5, gap 1e-3, rings=(), local
preconditioner; CPU seconds of the certification, memory growth over the assembly):

    n = 1e5:  3.5 s,  34 iterations, +0.17 GB   (direct analyze: 1.9 s, +0.33 GB)
    n = 1e6:  54 s,   36 iterations, +1.46 GB   (direct analyze: 34 s, +2.68 GB)
    n = 1e7:  626 s,  35 iterations, +13.8 GB, peak RSS 15.3 GB (generation 253 s, 8.6 GB)
              topology 162 s, operators 117 s, CG 291 s, final evaluation 30 s;
              K in [0.5276419, 0.5281594], G in [0.4369333, 0.4372734]

(the script sets ``OPENBLAS_NUM_THREADS=1`` itself for its subprocesses: on a shared machine a
threaded BLAS makes the tall-skinny products of block CG erratic.)
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import threading
import time

import numpy as np


def _rss():
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) * 1024
    return 0


class _PeakSampler(threading.Thread):
    def __init__(self, period=0.02):
        super().__init__(daemon=True)
        self.period, self.peak, self._halt = period, _rss(), threading.Event()

    def run(self):
        while not self._halt.is_set():
            self.peak = max(self.peak, _rss())
            time.sleep(self.period)

    def stop(self):
        self._halt.set()
        self.join()
        self.peak = max(self.peak, _rss())
        return self.peak


def child(n, gap, rings, direct, seed, precondition, check_planar=True):
    import granbounds as gb
    from granbounds.analysis.bounds import certified_bounds

    t = time.perf_counter()
    a = gb.random_network(n, 4.5, seed=seed)
    gen = time.perf_counter() - t
    gen_peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024  # Linux: kB
    base = _rss()
    sampler = _PeakSampler()
    sampler.start()
    t, cpu = time.perf_counter(), time.process_time()

    def progress(i, rec):
        # progress on stderr, so that a run stopped early still tells its rate and memory
        print(
            f"iteration {i}: gap K {rec['K']['gap']:.3e} G {rec['G']['gap']:.3e}, "
            f"{time.perf_counter() - t:.1f} s wall, {time.process_time() - cpu:.1f} s CPU, "
            f"RSS {_rss() / 2**30:.2f} GB (peak {sampler.peak / 2**30:.2f})",
            file=sys.stderr,
            flush=True,
        )

    print(f"n = {n}: generated in {gen:.1f} s", file=sys.stderr, flush=True)
    cb = certified_bounds(a, gap=gap, rings=rings, precondition=precondition, callback=progress)
    wall, cpu = time.perf_counter() - t, time.process_time() - cpu
    peak = sampler.stop()
    out = {
        "n": n,
        "generation_seconds": gen,
        "peak_rss_generation": gen_peak,
        "certify_seconds": wall,
        "certify_cpu_seconds": cpu,
        "peak_rss": peak,
        "rss_growth": peak - base,
        "iterations": cb.iterations,
        "converged": cb.converged,
        "seconds": cb.diagnostics["seconds"],
        "moduli": cb.moduli,
        "energy_recurrence_error": cb.diagnostics["energy_recurrence_error"],
        "gap_history_K": [h["K"]["gap"] for h in cb.history],
    }
    if direct:
        del cb
        base = _rss()
        sampler = _PeakSampler()
        sampler.start()
        t, cpu = time.perf_counter(), time.process_time()
        an = gb.analyze(a)
        out["direct_seconds"] = time.perf_counter() - t
        out["direct_cpu_seconds"] = time.process_time() - cpu
        out["direct_rss_growth"] = sampler.stop() - base
        out["exact"] = {k: [v.exact_stress, v.exact_strain] for k, v in an.moduli.items()}
    print(json.dumps(out))


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--sizes", nargs="+", type=float, default=[1e5, 1e6])
    p.add_argument("--gap", type=float, default=1e-3)
    p.add_argument("--rings", nargs="*", type=int, default=None, help="default: 2 3")
    p.add_argument("--direct", nargs="*", type=float, default=[1e5], help="sizes to also solve")
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--precondition", default="local", choices=("local", "amg", "none"))
    p.add_argument(
        "--no-check-planar",
        action="store_true",
        help="skip the geometric crossing test (a Delaunay-derived network is planar)",
    )
    p.add_argument("--child", type=int, help=argparse.SUPPRESS)
    args = p.parse_args()
    rings = (2, 3) if args.rings is None else tuple(args.rings)
    if args.child:
        direct = args.child in {int(d) for d in args.direct}
        check = not args.no_check_planar
        child(args.child, args.gap, rings, direct, args.seed, args.precondition, check)
        return 0
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1")
    results = []
    for n in (int(s) for s in args.sizes):
        cmd = [sys.executable, __file__, "--child", str(n), "--gap", str(args.gap)]
        cmd += ["--seed", str(args.seed), "--rings", *map(str, rings)]
        cmd += ["--precondition", args.precondition]
        cmd += ["--no-check-planar"] if args.no_check_planar else []
        cmd += ["--direct", *map(str, args.direct)] if args.direct else []
        proc = subprocess.run(cmd, env=env, capture_output=True, text=True)
        if proc.returncode:
            print(f"n = {n}: failed (exit {proc.returncode}): {proc.stderr.strip()[-500:]}")
            continue
        r = json.loads(proc.stdout.strip().splitlines()[-1])
        results.append(r)
        s = r["seconds"]
        print(
            f"n = {n:>9,d}: generation {r['generation_seconds']:7.1f} s, peak "
            f"{r['peak_rss_generation'] / 2**30:.2f} GB | certify "
            f"{r['certify_seconds']:7.1f} s wall, {r['certify_cpu_seconds']:7.1f} s CPU "
            f"(topology {s['topology']:.1f}, rings "
            f"{s['upper_rings'] + s['lower_rings']:.1f}, CG {s['cg']:.1f} s, "
            f"{r['iterations']} iterations, converged {r['converged']}) | peak RSS "
            f"{r['peak_rss'] / 2**30:5.2f} GB "
            f"(+{r['rss_growth'] / 2**30:.2f} GB over the assembly)"
        )
        for name in ("K", "G"):
            m = r["moduli"][name]
            line = (
                f"    {name:2s} certified [{m['certified_lower']:.7f}, {m['certified_upper']:.7f}]"
                f" gap {m['gap']:.2e}; local k1 [{m['local_lower_k1']:.5f}, "
                f"{m['local_upper_k1']:.5f}]"
            )
            for k in rings:
                line += f" k{k} [{m[f'local_lower_k{k}']:.5f}, {m[f'local_upper_k{k}']:.5f}]"
            line += f" scaled [{m['local_lower_scaled']:.5f}, {m['local_upper_scaled']:.5f}]"
            print(line)
            if "exact" in r:
                lo, hi = m["certified_lower"], m["certified_upper"]
                ex = r["exact"][name][1]
                print(
                    f"       exact_strain {ex:.7f} bracketed: {lo <= ex <= hi}; direct solve "
                    f"{r['direct_seconds']:.1f} s wall {r['direct_cpu_seconds']:.1f} s CPU "
                    f"+{r['direct_rss_growth'] / 2**30:.2f} GB, "
                    "certify/direct CPU time ratio "
                    f"{r['certify_cpu_seconds'] / r['direct_cpu_seconds']:.2f}"
                )
    if len(results) >= 2:
        n = np.array([r["n"] for r in results], float)
        for key, f in (
            ("certify time", lambda r: r["certify_seconds"]),
            ("certify CPU time", lambda r: r["certify_cpu_seconds"]),
            ("CG time", lambda r: r["seconds"]["cg"]),
            ("peak RSS", lambda r: r["peak_rss"]),
            ("iterations", lambda r: max(r["iterations"], 1)),
        ):
            y = np.array([f(r) for r in results], float)
            slope = np.polyfit(np.log(n), np.log(y), 1)[0]
            print(f"growth exponent of {key}: {slope:.2f}  (value ~ n^{slope:.2f})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
