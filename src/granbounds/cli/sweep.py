"""``granbounds sweep``: moduli and bounds over a grid of Gamma and lambda (Fig. 5).

Defaults are the paper's grid (:data:`granbounds.study.sweep.PAPER_GAMMAS` x
:data:`granbounds.study.sweep.PAPER_LAMBDAS`, N = 50,000).  Results go to ``DIR/results.csv`` and
``DIR/results.json``; an interrupted sweep resumes from the point files in ``DIR/points/``.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

from ..core.limits import MAX_SWEEP_POINTS, check_count, check_processes_memory
from ..network.solve import METHODS
from ..study import plan as plan_module
from ..study import sweep
from . import CommandError, require_extra
from ._inputs import check_output_directory, check_output_paths, check_solver
from ._progress import add_quiet_argument, duration, reporter_from_args

#: below this many particles x points a sweep takes seconds: no calibration run for the plan
CALIBRATE_ABOVE = 50_000


def parse_list(text, name):
    """``"4,4.5,5"`` -> ``[4.0, 4.5, 5.0]``; CommandError on anything else."""
    items = [t.strip() for t in str(text).split(",")]
    items = [t for t in items if t]
    if not items:
        raise CommandError(f"--{name} is empty: give comma-separated numbers, e.g. 4,5,6")
    try:
        return [float(t) for t in items]
    except ValueError:
        raise CommandError(f"--{name} must be comma-separated numbers, got {text!r}") from None


def add_grid_arguments(p, gammas, lambdas, n):
    p.add_argument(
        "--gamma",
        default=None,
        help="coordination numbers, comma-separated, each in [3, 6] ([4, 10] with --dim 3) "
        "(default: "
        + ",".join(f"{g:g}" for g in gammas)
        + "; with --dim 3: "
        + ",".join(f"{g:g}" for g in sweep.GAMMAS_3D)
        + ")",
    )
    p.add_argument(
        "--lambda",
        dest="lam",
        default=",".join(f"{v:g}" for v in lambdas),
        help="stiffness ratios kt/kn, comma-separated, each >= 0 (default: %(default)s)",
    )
    p.add_argument("--n", type=int, default=n, help="particles per packing (default: %(default)s)")
    p.add_argument("--realisations", type=int, default=1, help="packings per Gamma (default: 1)")
    p.add_argument(
        "--seed", type=int, default=0, help="seed of realisation 0; realisation k uses seed+k"
    )
    p.add_argument(
        "--dim",
        type=int,
        choices=sweep.DIMS,
        default=2,
        help="2: disk packings; 3: sphere packings (generator 'packing' only) (default: 2)",
    )


def add_execution_arguments(p):
    p.add_argument(
        "--workers",
        type=int,
        default=None,
        help="local worker processes (default: number of cores; 0: run in this process)",
    )
    p.add_argument(
        "--scheduler",
        metavar="ADDRESS",
        help="run on a Dask distributed cluster (e.g. tcp://host:8786) instead",
    )
    add_quiet_argument(p)
    p.add_argument(
        "--generator",
        choices=sweep.GENERATORS,
        default="auto",
        help="packing generator (auto: the jammed packings if installed, else random_network)",
    )


def add_parser(sub):
    p = sub.add_parser(
        "sweep",
        help="moduli and bounds over a grid of coordination numbers and stiffness ratios",
        description="One packing per (Gamma, realisation), analysed at every lambda; "
        "results to DIR/results.csv and DIR/results.json. Rerun to resume.",
    )
    add_grid_arguments(p, sweep.PAPER_GAMMAS, sweep.PAPER_LAMBDAS, sweep.PAPER_N)
    p.add_argument("--out", default="sweep", metavar="DIR", help="output directory")
    p.add_argument(
        "--gap",
        type=float,
        metavar="G",
        help="also certify every point to this relative gap (certified_upper/_lower columns; "
        "default: the paper's estimates only)",
    )
    p.add_argument(
        "--solver",
        choices=METHODS,
        default="auto",
        help="sparse solver back end of the exact solves ('amg': no factorisation)",
    )
    add_execution_arguments(p)
    p.add_argument(
        "--dry-run",
        action="store_true",
        help="print what the sweep would do and how long it would take, then stop",
    )
    p.set_defaults(run=run)


def _values(values):
    return ",".join(f"{v!r}" for v in values)


def plan_text(grid, out, plan, generator, backend):
    """What the sweep is about to do, in one paragraph."""
    if plan.n_todo == 0:
        when = "nothing to compute"
    elif plan.seconds != plan.seconds:  # NaN: not measured
        when = "time not estimated"
    elif plan.basis.startswith("no estimate"):
        when = "a few seconds"
    else:
        when = f"estimated {duration(plan.seconds)} (from {plan.basis})"
    return (
        f"sweep: {plan.n_points} point(s) = Gamma {_values(grid.gammas)} x lambda "
        f"{_values(grid.lambdas)} x {grid.realisations} realisation(s), N = {grid.n}, "
        + ("" if grid.dim == 2 else "3D sphere packings, ")
        + f"generator {generator}"
        + ("" if grid.gap is None else f", certified to gap {grid.gap:g}")
        + f"; {plan.n_todo} to compute ({plan.n_packings} packing(s) to make) on {backend}; "
        f"{when}; writing {out}/results.csv, results.json, points/, assemblies/ "
        "(rerun with the same --out to resume)"
    )


def announce(args, grid, out, report):
    """Print the plan (stderr, or stdout with --dry-run); returns True to go on."""
    generator = sweep.packing_generator(args.generator)
    if args.scheduler:
        backend = f"the Dask cluster {args.scheduler}"
    elif args.workers == 0:
        backend = "this process"
    else:
        backend = f"{args.workers or os.cpu_count() or 1} local process(es)"
    plan = plan_module.estimate(grid, out, args.workers, generator, calibrate=False)
    if plan.n_todo and plan.basis == "no estimate" and grid.n * plan.n_todo >= CALIBRATE_ABOVE:
        report.note("measuring the rate of this machine (one small packing)...")
        plan = plan_module.estimate(
            grid, out, args.workers, generator, solver=getattr(args, "solver", "auto")
        )
    text = plan_text(grid, out, plan, generator, backend)
    if getattr(args, "dry_run", False):
        print(text)
        return False
    if not args.quiet:
        print(text, file=sys.stderr, flush=True)
    return True


def grid_from_args(args):
    """The :class:`~granbounds.study.sweep.Grid` of the arguments; CommandError if unusable."""
    if args.workers is not None and args.workers < 0:
        raise CommandError(f"--workers must be >= 0, got {args.workers}")
    if getattr(args, "scheduler", None):
        require_extra("distributed", "--scheduler")
    check_solver(getattr(args, "solver", "auto"))
    dim = getattr(args, "dim", 2)
    if args.gamma is None:
        args.gamma = ",".join(
            f"{g:g}" for g in (sweep.PAPER_GAMMAS if dim == 2 else sweep.GAMMAS_3D)
        )
    if dim == 3 and getattr(args, "generator", "auto") == "random_network":
        raise CommandError(
            "--generator random_network makes only 2D networks: drop it for --dim 3"
        )
    try:
        grid = sweep.Grid(
            dim=dim,
            gammas=parse_list(args.gamma, "gamma"),
            lambdas=parse_list(args.lam, "lambda"),
            n=args.n,
            realisations=args.realisations,
            seed=args.seed,
            gap=getattr(args, "gap", None),
        )
    except sweep.SweepError as exc:
        raise CommandError(str(exc)) from None
    check_count(
        grid.n_points,
        "the number of points (Gamma values x lambda values x --realisations)",
        maximum=MAX_SWEEP_POINTS,
    )
    if not getattr(args, "scheduler", None):  # a cluster's memory is its own
        workers = args.workers if args.workers is not None else os.cpu_count() or 1
        check_processes_memory(grid.n, grid.dim, min(workers, grid.n_points), option="--workers")
    return grid


#: the files a sweep writes at the top of its directory
OUTPUTS = ("results.csv", "results.json")


def prepare(out, outputs=OUTPUTS):
    """Make the output directory; refuse it, or one of its ``outputs``, if not writable."""
    check_output_directory(out, outputs)
    try:
        out = sweep.prepare_directory(out)
    except sweep.SweepError as exc:
        raise CommandError(str(exc)) from None
    check_output_paths([out / name for name in outputs])
    return out


def run(args):
    grid = grid_from_args(args)
    out = Path(args.out) if args.dry_run else prepare(args.out)
    report = reporter_from_args(args)
    if not announce(args, grid, out, report):
        return 0
    result = sweep.run_sweep(
        grid,
        out,
        workers=args.workers,
        scheduler=args.scheduler,
        progress=report,
        generator=args.generator,
        solver=args.solver,
    )
    damaged = (
        f" ({len(result.damaged)} damaged point file(s) recomputed)" if result.damaged else ""
    )
    print(
        f"sweep: {len(result.rows)} point(s) ({result.n_computed} computed, {result.n_reused} "
        f"reused, {result.n_generated} packing(s) generated with {result.generator}) in "
        f"{result.seconds:.1f} s on {result.backend}; tables {out / 'results.csv'} and "
        f"{out / 'results.json'}{damaged}"
    )
    return 0
