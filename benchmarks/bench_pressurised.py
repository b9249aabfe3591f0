"""Benchmark of packings at a pressure: time, pressure reached, coordination, residual force.

    python benchmarks/bench_pressurised.py                      # the table of the report
    python benchmarks/bench_pressurised.py 2,1000,harmonic,1e-7 3,2000,hertz,1e-4

Each case is ``dim,n,law,reduced_pressure`` (``law``: harmonic, hertz, hertz-mindlin, glass:
Hertz-Mindlin E = 70 GPa, nu = 0.2, mean radius 0.1 mm, the pressure then in pascals).
Harmonic pressures are in units of ``eps / D^d`` and Hertz ones of ``E* D^(3-d)``
(``D = 2`` mean radii), the generator's reduced pressure.  Every case runs in a fresh process
(peak RSS its own); CPU time is printed beside wall time because the machine may be shared,
and the load average is printed with each line.
"""

from __future__ import annotations

import argparse
import multiprocessing as mp
import os
import resource
import time

DEFAULT = [
    f"{dim},{n},{law},{p}"
    for dim, n in ((2, 1000), (3, 1000))
    for law in ("harmonic", "hertz")
    for p in ("1e-7", "1e-4", "1e-2")
] + ["3,1000,glass,1e4", "3,1000,glass,1e7"]


def _one(spec, seed, queue):
    from granbounds.core.contact_laws import contact_law
    from granbounds.core.pressurised import generate_pressurised

    dim, n, name, p = spec.split(",")
    dim, n, p = int(dim), int(n), float(p)
    radius, params = 1.0, {}
    if name in ("hertz", "hertz-mindlin"):
        params = {"young": 2.0, "poisson": 0.0}  # E* = 1
    if name == "glass":
        name, radius, params = "hertz-mindlin", 1e-4, {"young": 70e9, "poisson": 0.2}
    unit = contact_law(name, **params).pressure_unit(2.0 * radius, dim)
    pressure = p if spec.split(",")[2] == "glass" else p * unit
    # numba compile or cache load, outside the timing
    generate_pressurised(40, 1e-3 * unit, name, dim=dim, radius=radius, seed=99, **params)
    t0, c0 = time.perf_counter(), time.process_time()
    a = generate_pressurised(n, pressure, name, dim=dim, radius=radius, seed=seed, **params)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    m = a.meta
    queue.put(
        {
            "spec": spec,
            "N": m["n_particles"],
            "target": m["target_pressure"],
            "p": m["pressure"],
            "reduced": m["reduced_pressure"],
            "z": m["coordination_number"],
            "res": m["residual_force"]["max"],
            "law_res": m["residual_force"]["law_max"],
            "fire": m["protocol"]["fire_steps"],
            "newton": m["protocol"]["newton_iterations"],
            "wall": wall,
            "cpu": cpu,
            "rss": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1e6,
            "load": os.getloadavg()[0],
        }
    )


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("cases", nargs="*", default=DEFAULT)
    parser.add_argument("--seed", type=int, default=1)
    args = parser.parse_args(argv)
    print(
        "spec                      N kept  p / target  reduced     z        residual  "
        "law residual  FIRE      Newton  CPU      wall     RSS     load"
    )
    ctx = mp.get_context("spawn")
    for spec in args.cases:
        queue = ctx.Queue()
        proc = ctx.Process(target=_one, args=(spec, args.seed, queue))
        proc.start()
        proc.join()
        if proc.exitcode:
            print(f"{spec:24s}  failed (exit {proc.exitcode})", flush=True)
            continue
        r = queue.get()
        print(
            f"{r['spec']:24s} {r['N']:7d}  {r['p'] / r['target']:.6f}  {r['reduced']:.3e}  "
            f"{r['z']:.4f}  {r['res']:.1e}   {r['law_res']:.1e}       {r['fire']:8d}  "
            f"{r['newton']:5d}  {r['cpu']:6.1f} s  {r['wall']:6.1f} s  {r['rss']:.2f} GB  "
            f"{r['load']:.1f}",
            flush=True,
        )


if __name__ == "__main__":
    main()
