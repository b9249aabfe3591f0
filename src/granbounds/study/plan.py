"""What a sweep would do, and roughly how long it would take, before it runs.

:func:`estimate` counts the points and packings still to compute in a directory and rates
them from the point files already there, else from one calibration run here.
"""

from __future__ import annotations

import json
import math
import os
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import GranboundsError
from .sweep import (
    _tag,
    analyze_point,
    find_packing,
    make_assembly,
    missing_points,
    packing_generator,
)

#: particles of the packing timed by :func:`estimate` when no point of the grid's N exists
CALIBRATION_N = 4000
#: cost of a packing and of a point grows about as ``N ** SCALING_EXPONENT`` (measured from
#: N = 4,000 to 16,000: packing N^1.03, point N^0.82; an estimate, not a bound)
SCALING_EXPONENT = 1.1


@dataclass
class Plan:
    """What :func:`run_sweep` would do, and roughly how long it would take.

    Attributes
    ----------
    n_points, n_todo, n_packings : int
        Points of the grid, points to compute, packings to generate.
    workers : int
        Tasks that run at once.
    seconds_packing, seconds_point : float
        Estimated time of one packing and of one point at the grid's N.
    seconds : float
        Estimated wall time of the whole sweep.
    basis : str
        Where the estimate comes from (the point files of ``out``, or a calibration run).
    """

    n_points: int
    n_todo: int
    n_packings: int
    workers: int
    seconds_packing: float
    seconds_point: float
    seconds: float
    basis: str


def estimate(grid, out, workers=None, generator="auto", calibrate=True, solver="auto"):
    """A :class:`Plan` of ``run_sweep(grid, out, workers)`` from measured rates.

    The time of a packing and of a point comes from the point files already in ``out`` at
    the grid's N (their recorded times), else from generating and analysing one packing of
    ``min(N, CALIBRATION_N)`` particles here (after a warm-up on a tiny one) and scaling by
    ``N ** SCALING_EXPONENT``
    (``calibrate=False``: no estimate, times are NaN).  Nothing is written.
    """
    generator = packing_generator(generator)
    out = Path(out)
    todo, _ = missing_points(grid, out, generator)
    n_todo = sum(len(v) for v in todo.values())
    n_pack = sum(
        find_packing(out, generator, grid.n, g, s, dim=grid.dim) is None for g, _, s in todo
    )
    if workers == 0:
        n_workers = 1
    else:
        n_workers = max(1, min(workers or os.cpu_count() or 1, os.cpu_count() or 1))
    t_pack = t_point = math.nan
    basis = "no estimate"
    done = []
    tag = _tag(generator, grid.dim)
    for path in sorted(out.glob(f"points/{tag}_N{grid.n}_*.json"))[:50]:
        try:
            record = json.loads(path.read_text())
        except (OSError, ValueError):
            continue
        if isinstance(record, dict) and isinstance(record.get("seconds"), float):
            done.append(record)
    if done:
        t_point = float(np.median([r["seconds"] for r in done]))
        gens = [r.get("seconds_generation") for r in done]
        gens = [v for v in gens if isinstance(v, float)]
        t_pack = float(np.median(gens)) if gens else t_point
        basis = f"{len(done)} point(s) already computed in {out}"
    elif calibrate and n_todo:
        n_cal = min(grid.n, CALIBRATION_N)
        g = grid.gammas[len(grid.gammas) // 2]
        lam = grid.lambdas[len(grid.lambdas) // 2]
        # warm up first (compiled kernels load, imports): not part of the rate
        kw = {} if grid.dim == 2 else {"dim": grid.dim}
        try:
            analyze_point(make_assembly(300, g, generator=generator, **kw), lam, solver)
        except GranboundsError:  # only a warm-up
            pass
        t = time.perf_counter()
        assembly = make_assembly(n_cal, g, seed=grid.seed, generator=generator, **kw)
        t_pack = time.perf_counter() - t
        t = time.perf_counter()
        analyze_point(assembly, lam, solver, gap=grid.gap)
        t_point = time.perf_counter() - t
        scale = (grid.n / n_cal) ** SCALING_EXPONENT
        t_pack, t_point = t_pack * scale, t_point * scale
        basis = f"a packing of {n_cal} particles made and analysed here"
        if n_cal < grid.n:
            basis += f", scaled as N^{SCALING_EXPONENT:g}"
    seconds = (n_pack * t_pack + n_todo * t_point) / n_workers if n_todo else 0.0
    return Plan(
        n_points=grid.n_points,
        n_todo=n_todo,
        n_packings=n_pack,
        workers=n_workers,
        seconds_packing=t_pack,
        seconds_point=t_point,
        seconds=seconds,
        basis=basis,
    )
