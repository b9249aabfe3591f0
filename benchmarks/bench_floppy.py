"""Refusing a floppy network: pebble-game count against the shift-invert Lanczos it replaced.

    python benchmarks/bench_floppy.py --n 2000 --gamma 3 --baseline
    python benchmarks/bench_floppy.py --n 100000 --gamma 3.5

Times ``analyze(assembly, kt=0)`` end to end (it raises FloppyNetworkError with the count)
and, with ``--baseline``, the old count (``count_zero_modes``: shift-invert Lanczos, widening
until a non-zero eigenvalue) on the same pinned operator, in the same run.
"""

import argparse
import time

from granbounds.analysis.moduli import analyze, particle_network
from granbounds.errors import FloppyNetworkError
from granbounds.network.solve import count_zero_modes
from granbounds.planar.packing import generate_packing


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=2000)
    ap.add_argument("--gamma", type=float, default=3.0)
    ap.add_argument("--seed", type=int, default=3)
    ap.add_argument("--baseline", action="store_true", help="also time the Lanczos count")
    args = ap.parse_args()
    t = time.perf_counter()
    a = generate_packing(args.n, args.gamma, seed=args.seed)
    print(f"packing: {a.n_particles} particles, {time.perf_counter() - t:.1f} s")
    analyze(a, kt=1e-3)  # warm: numba kernels compiled or loaded from cache
    t = time.perf_counter()
    try:
        analyze(a, kt=0.0)
        raise SystemExit("not floppy: choose a lower --gamma")
    except FloppyNetworkError as exc:
        new, count = time.perf_counter() - t, exc.n_floppy
    t = time.perf_counter()
    analyze(a, kt=1e-3)
    ref = time.perf_counter() - t
    print(f"refusal at kt = 0: {new:.2f} s ({count} floppy modes, at least)")
    print(f"full analyze at kt = 1e-3: {ref:.2f} s; refusal / analyze = {new / ref:.2f}")
    if args.baseline:
        pruned = a.without_rattlers()[0].with_stiffness(kt=0.0)
        K = particle_network(pruned).operator[2:, 2:]
        t = time.perf_counter()
        old, _ = count_zero_modes(K, max_modes=4 * count)
        base = time.perf_counter() - t
        print(f"Lanczos count: {base:.1f} s ({old} modes); Lanczos / pebble = {base / new:.0f}x")


if __name__ == "__main__":
    main()
