"""DEM time to 1e-3 accuracy against the exact solve, on the same assemblies, in one run.

For every assembly (a jammed packing from :func:`granbounds.planar.packing.generate_packing` when
it is importable and works, else :func:`granbounds.random_network`) and every rotation
setting (no rotation; free rotation ``k_omega = 0``; ``k_omega = 0.1 kn R_avg^2``):

- exact: :func:`granbounds.analysis.rotation.exact_moduli` (sparse assembly, one factorisation, the
  four unit loadings), zero-mode counting off;
- DEM: :func:`granbounds.planar.dem.dem_moduli` (three loadings K, G_pure, G_simple) at the
  stopping tolerances ``--tols``; the fastest tolerance whose K and G are both within 1e-3
  of the exact values gives the ratio ``DEM seconds / exact seconds``.

A warm-up call on a small network loads numba's cached kernels first.

    python benchmarks/bench_dem.py                  # 5,000 disks
    python benchmarks/bench_dem.py --n 5000 50000
    python benchmarks/bench_dem.py --file pack5000.npz pack50000.npz
"""

from __future__ import annotations

import argparse
import json
import time


def make_assembly(n, gamma, seed, source):
    if source == "packing":
        try:
            from granbounds.planar.packing import generate_packing

            return generate_packing(n, gamma, seed=seed), "packing"
        except Exception as exc:  # noqa: BLE001 - fall back, and say so
            print(f"  packing unavailable ({type(exc).__name__}: {exc}); using random_network")
    from granbounds import random_network

    return random_network(n, gamma, seed=seed), "random_network"


def one_assembly(assembly, tols, k_settings):
    from granbounds.analysis.rotation import couple_stiffness_scale, exact_moduli
    from granbounds.planar.dem import dem_moduli

    unit = couple_stiffness_scale(assembly)
    rows = []
    for label, factor in k_settings:
        k_omega = None if factor is None else factor * unit
        exact = exact_moduli(assembly, k_omega)
        runs = []
        for tol in tols:
            dem = dem_moduli(assembly, k_omega, tol=tol)
            err = {n: abs(dem["moduli"][n] / exact[n] - 1.0) for n in ("K", "G")}
            runs.append(
                {
                    "tol": tol,
                    "steps": dem["steps"],
                    "seconds": dem["seconds"],
                    "error_K": err["K"],
                    "error_G": err["G"],
                    "unbalanced_force": dem["unbalanced_force"],
                }
            )
        ok = [r for r in runs if max(r["error_K"], r["error_G"]) <= 1e-3]
        best = min(ok, key=lambda r: r["seconds"]) if ok else None
        rows.append(
            {
                "rotation": label,
                "k_omega": k_omega,
                "exact_seconds": exact["seconds"],
                "K": exact["K"],
                "G": exact["G"],
                "runs": runs,
                "ratio_dem_over_exact": None
                if best is None
                else best["seconds"] / exact["seconds"],
                "tol_used": None if best is None else best["tol"],
            }
        )
    return rows


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, nargs="+", default=[5000])
    ap.add_argument("--gamma", type=float, default=4.0)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--source", choices=["packing", "random"], default="packing")
    ap.add_argument("--tols", type=float, nargs="+", default=[1e-3, 3e-4, 1e-4])
    ap.add_argument(
        "--file", nargs="+", help="assembly files (.npz) to use instead of generating them"
    )
    ap.add_argument("--json", help="write the results to this file")
    args = ap.parse_args(argv)

    from granbounds import random_network
    from granbounds.planar.dem import run_dem

    run_dem(random_network(100, 4.5, seed=0), "K", k_omega=0.1)  # warm-up (numba)
    run_dem(random_network(100, 4.5, seed=0), "K")
    k_settings = [("none", None), ("free (k_omega=0)", 0.0), ("k_omega=0.1 kn R^2", 0.1)]
    results = []
    jobs = args.file if args.file else args.n
    for n in jobs:
        t = time.perf_counter()
        if args.file:
            from granbounds import Assembly

            assembly = Assembly.load(n)
            source = f"{n} ({assembly.meta.get('generator', 'file')})"
        else:
            assembly, source = make_assembly(n, args.gamma, args.seed, args.source)
        gen = time.perf_counter() - t
        print(
            f"{source}: {assembly.n_particles} particles, {assembly.n_contacts} contacts, "
            f"Gamma {assembly.coordination_number:.3f} (generated in {gen:.1f} s)"
        )
        rows = one_assembly(assembly, args.tols, k_settings)
        for row in rows:
            print(
                f"  rotation {row['rotation']:<20} exact {row['exact_seconds']:7.3f} s   "
                f"K {row['K']:.6f}  G {row['G']:.6f}"
            )
            for r in row["runs"]:
                print(
                    f"    DEM tol {r['tol']:7.1e}: {r['steps']:7d} steps {r['seconds']:8.3f} s"
                    f"   error K {r['error_K']:.1e}  G {r['error_G']:.1e}"
                )
            ratio = row["ratio_dem_over_exact"]
            print(
                "    DEM / exact time at 1e-3 accuracy: "
                + ("not reached" if ratio is None else f"{ratio:.1f}x (tol {row['tol_used']:g})")
            )
        results.append(
            {
                "n_requested": n,
                "source": source,
                "n_particles": assembly.n_particles,
                "n_contacts": assembly.n_contacts,
                "rows": rows,
            }
        )
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(results, fh, indent=2, default=float)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
