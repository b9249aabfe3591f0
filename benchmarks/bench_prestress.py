"""The cost of the prestress: an analysis with contact forces against the same without them.

The geometric stiffness enters as the tangential springs ``kt - fn/|l|`` of the same network
(docs/theory/prestress.rst), so a prestressed analysis should cost what an unstressed one
does (issue target: at most 1.1x).  On one assembly with forces, ``analyze`` (2D and 3D) and
``certified_bounds`` (3D) run with ``prestress=True`` and ``prestress=False`` alternately in
one process, best of ``--repeats``; every size in a fresh subprocess.

The forces are compressive, of random size ``f ~ U(0.5, 1.5) * 1e-3 kn <|l|>``, with ``kt =
0.5 kn``, so every contact block stays positive definite (``kt > fn/|l|``) and every estimate
is computed with and without prestress: the same work on both sides.  They are not balanced
(``allow_unbalanced``): the balance changes no step of the numerics, and the benchmark then
needs no packing generator.

    python benchmarks/bench_prestress.py                         # 50k disks, 10k and 1e5 spheres
    python benchmarks/bench_prestress.py --certified-n 1000000 --repeats 1

Run it on an idle machine: timings under load are not figures.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time

import numpy as np


def loaded(a, seed=0):
    """``a`` with random compressive forces well inside ``kt > fn/|l|``."""
    import granbounds as gb

    rng = np.random.default_rng(seed)
    length = np.sqrt(np.einsum("md,md->m", a.branch_vectors, a.branch_vectors))
    fn = 1e-3 * rng.uniform(0.5, 1.5, a.n_contacts) * length.mean()
    return gb.Assembly(
        box=a.box,
        x=a.x,
        r=a.r,
        contacts=a.contacts,
        shift=a.shift,
        kn=1.0,
        kt=0.5,
        fn=fn,
        meta=a.meta,  # random_network_3d says its long bonds are meant
    )


def case(name, n, repeats):
    import granbounds as gb

    if name == "analyze_2d":
        a = loaded(gb.random_network(n, 5.0, seed=1))

        def run(prestress):
            return gb.analyze(a, prestress=prestress, allow_unbalanced=True)
    elif name == "analyze_3d":
        a = loaded(gb.random_network_3d(n, 8.0, seed=1))

        def run(prestress):
            return gb.analyze_3d(a, prestress=prestress, allow_unbalanced=True)
    else:
        a = loaded(gb.random_network_3d(n, 8.0, seed=1))

        def run(prestress):
            return gb.certified_bounds(
                a, gap=1e-3, rings=(), prestress=prestress, allow_unbalanced=True
            )

    best = {True: np.inf, False: np.inf}
    out = {}
    for _ in range(repeats):
        for prestress in (False, True):
            t = time.perf_counter()
            r = run(prestress)
            best[prestress] = min(best[prestress], time.perf_counter() - t)
            m = r.moduli["G"]
            out[prestress] = float(
                m["certified_upper"] if name == "certified_3d" else m.exact_strain
            )
    return {
        "case": name,
        "n": a.n_particles,
        "plain": best[False],
        "prestress": best[True],
        "G_plain": out[False],
        "G_prestress": out[True],
    }


CASES = {"analyze_2d": 50_000, "analyze_3d": 10_000, "certified_3d": 100_000}


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", nargs="+", default=list(CASES), choices=list(CASES))
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--certified-n", type=int, default=CASES["certified_3d"])
    ap.add_argument("--child", nargs=3, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.child:
        name, n, repeats = args.child
        case(name, 300, 1)  # warm-up: imports, numba's cached kernels
        print(json.dumps(case(name, int(n), int(repeats))))
        return
    print(f"{'case':<14} {'N':>9} {'plain s':>9} {'prestress s':>12} {'ratio':>6} {'G change':>9}")
    for name in args.cases:
        n = args.certified_n if name == "certified_3d" else CASES[name]
        cmd = [sys.executable, __file__, "--child", name, str(n), str(args.repeats)]
        r = json.loads(subprocess.run(cmd, check=True, capture_output=True, text=True).stdout)
        change = r["G_prestress"] / r["G_plain"] - 1
        print(
            f"{name:<14} {r['n']:>9} {r['plain']:>9.3f} {r['prestress']:>12.3f} "
            f"{r['prestress'] / r['plain']:>6.3f} {change:>9.2e}",
            flush=True,
        )


if __name__ == "__main__":
    main()
