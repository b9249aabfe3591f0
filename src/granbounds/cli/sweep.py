"""``granbounds sweep``: moduli and bounds over a grid of Gamma and lambda (Fig. 5).

Defaults are the paper's grid (:data:`granbounds.sweep.PAPER_GAMMAS` x
:data:`granbounds.sweep.PAPER_LAMBDAS`, N = 50,000).  Results go to ``DIR/results.csv`` and
``DIR/results.json``; an interrupted sweep resumes from the point files in ``DIR/points/``.
"""

from __future__ import annotations

from .. import sweep
from ..solve import METHODS
from . import CommandError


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
        default=",".join(f"{g:g}" for g in gammas),
        help="coordination numbers, comma-separated, each in [3, 6] (default: %(default)s)",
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
    p.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")
    p.add_argument(
        "--generator",
        choices=sweep.GENERATORS,
        default="auto",
        help="packing generator (auto: granbounds.packing if installed, else random_network)",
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
    p.set_defaults(run=run)


def grid_from_args(args):
    """The :class:`~granbounds.sweep.Grid` of the arguments; CommandError if unusable."""
    if args.workers is not None and args.workers < 0:
        raise CommandError(f"--workers must be >= 0, got {args.workers}")
    try:
        return sweep.Grid(
            gammas=parse_list(args.gamma, "gamma"),
            lambdas=parse_list(args.lam, "lambda"),
            n=args.n,
            realisations=args.realisations,
            seed=args.seed,
            gap=getattr(args, "gap", None),
        )
    except sweep.SweepError as exc:
        raise CommandError(str(exc)) from None


def prepare(out):
    try:
        return sweep.prepare_directory(out)
    except sweep.SweepError as exc:
        raise CommandError(str(exc)) from None


def run(args):
    grid = grid_from_args(args)
    out = prepare(args.out)
    result = sweep.run_sweep(
        grid,
        out,
        workers=args.workers,
        scheduler=args.scheduler,
        progress=not args.no_progress,
        generator=args.generator,
        solver=args.solver,
    )
    print(
        f"sweep: {len(result.rows)} point(s) ({result.n_computed} computed, {result.n_reused} "
        f"reused, {result.n_generated} packing(s) generated with {result.generator}) in "
        f"{result.seconds:.1f} s on {result.backend}; tables {out / 'results.csv'} and "
        f"{out / 'results.json'}"
    )
    return 0
