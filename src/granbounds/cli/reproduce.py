"""``granbounds reproduce --out DIR [--quick]``: the paper's study to ``DIR/report.md``.

The sweep of Fig. 5 (the paper's 9 x 9 grid at N = 50,000, or with ``--quick`` 3 Gamma x 3
lambda at N = 2,000), Figs. 6 and 7, a finite-size study of the correlation lengths and the
paper's findings against the measurements.  Resumable: rerun with the same ``--out``.
"""

from __future__ import annotations

import math

from ..core.limits import (
    MAX_FINITE_SIZE_REALISATIONS,
    MAX_FINITE_SIZES,
    check_count,
    check_processes_memory,
)
from ..study import report, sweep
from . import CommandError
from ._progress import reporter_from_args
from .sweep import add_execution_arguments, announce, grid_from_args, parse_list, prepare

#: the files a study writes at the top of its directory
OUTPUTS = ("report.md", "results.csv", "results.json")


def add_parser(sub):
    p = sub.add_parser(
        "reproduce",
        help="the paper's whole study (Figs. 5-7, findings) to DIR/report.md",
        description="Sweep over Gamma and lambda, group averages, correlation lengths and a "
        "finite-size study, written to DIR/report.md with figures, DIR/results.csv and "
        "DIR/results.json. Rerun with the same DIR to resume.",
    )
    p.add_argument("--out", required=True, metavar="DIR", help="output directory")
    p.add_argument(
        "--quick",
        action="store_true",
        help="reduced study: Gamma 4,5,6 x lambda 0.05,0.5,1 at N = 2,000",
    )
    p.add_argument("--gamma", help="override the coordination numbers (comma-separated)")
    p.add_argument("--lambda", dest="lam", help="override the stiffness ratios")
    p.add_argument("--n", type=int, help="override the particles per packing")
    p.add_argument(
        "--finite-size",
        metavar="N,N,...",
        help="particle numbers of the finite-size study (default: 1000,2000 with "
        "--quick, else 5000,12500,25000,50000; --dim 3: 250,500,1000 with --quick, else "
        "1000,4000,12000,27000; 'none' to skip)",
    )
    p.add_argument(
        "--finite-size-realisations",
        type=int,
        metavar="K",
        help="--dim 3: packings (seeds) per size of the finite-size study, for the mean and "
        "standard error of L_u per size (default: 3)",
    )
    p.add_argument(
        "--dim",
        type=int,
        choices=(2, 3),
        default=2,
        help="3: the study on sphere packings (Voigt / lower / exact against Gamma, L_u); "
        "--quick is then Gamma 5,7,9 x lambda 0.1,0.5,1 at N = 1,000",
    )
    p.add_argument("--realisations", type=int, default=1, help="packings per Gamma")
    loaded = p.add_mutually_exclusive_group()
    loaded.add_argument(
        "--jamming",
        action="store_true",
        help="instead: frictionless packings under pressure (harmonic and Hertz, 2D and 3D, "
        "p 1e-2 to 1e-5, 1e-6 without --quick): K, G with and without prestress, G/K "
        "against z - 2d, exponents against O'Hern et al., to DIR/jamming.md",
    )
    loaded.add_argument(
        "--glass-beads",
        action="store_true",
        help="instead: Hertz-Mindlin glass beads from 10 kPa to 10 MPa, exact K, G with the "
        "certified bracket against Walton/Digby effective-medium theory, to "
        "DIR/glass_beads.md",
    )
    p.add_argument("--seed", type=int, default=0, help="seed of realisation 0")
    add_execution_arguments(p)
    p.set_defaults(run=run)


def _finite_sizes(text, default):
    if text is None:
        return tuple(default)
    if text.strip().lower() == "none":
        return ()
    values = parse_list(text, "finite-size")
    for v in values:
        if not math.isfinite(v) or v != int(v) or v < sweep.MIN_PARTICLES:
            raise CommandError(
                f"--finite-size must be integers >= {sweep.MIN_PARTICLES}, got {v:g}"
            )
    check_count(len(values), "the number of --finite-size values", maximum=MAX_FINITE_SIZES)
    return tuple(int(v) for v in values)


def _check_finite_size_memory(args, sizes, dim):
    """The largest finite-size packing must fit, analysed in one process (or this one)."""
    if sizes and not args.scheduler:
        check_processes_memory(max(sizes), dim, 0 if args.workers == 0 else 1)


def run_loaded(args):
    """``--jamming`` and ``--glass-beads``: the studies of packings under load."""
    from ..study import loaded

    given = [o for o in ("gamma", "lam", "n", "finite_size") if getattr(args, o) is not None]
    if given or args.dim != 2:
        option = "--" + ("dim" if not given else given[0].replace("lam", "lambda"))
        raise CommandError(f"{option.replace('_', '-')} is an option of the paper's study")
    name = "jamming" if args.jamming else "glass_beads"
    out = prepare(args.out, (f"{name}.md", f"{name}.csv", f"{name}.json"))
    report = reporter_from_args(args)
    if args.jamming:
        rows, fits = loaded.jamming_study(out, quick=args.quick, progress=report)
        n_unstable = sum(r["unstable"] for r in rows)
        slopes = ", ".join(
            f"{f['law']} {f['dim']}D G ~ p^{f['G_slope']:.2f} (O'Hern {f['G_ohern']:.2f})"
            for f in fits
        )
        print(
            f"reproduce --jamming: {len(rows)} packing(s), {n_unstable} unstable; {slopes}; "
            f"report {out / 'jamming.md'}"
        )
        return 0
    rows = loaded.glass_bead_study(out, quick=args.quick, progress=report)
    factor = ", ".join(f"{r['pressure'] / 1e6:.3g} MPa {r['emt_over_exact_G']:.2f}" for r in rows)
    print(
        f"reproduce --glass-beads: {len(rows)} packing(s); EMT over exact G: {factor}; "
        f"report {out / 'glass_beads.md'}"
    )
    return 0


def run(args):
    if args.jamming or args.glass_beads:
        return run_loaded(args)
    if args.dim == 3:
        return run_3d(args)
    if args.finite_size_realisations is not None:
        raise CommandError("--finite-size-realisations is for --dim 3 only")
    preset = report.QUICK if args.quick else report.FULL
    gammas = preset["gammas"] or sweep.PAPER_GAMMAS
    lambdas = preset["lambdas"] or sweep.PAPER_LAMBDAS
    args.gamma = args.gamma if args.gamma is not None else ",".join(f"{v:g}" for v in gammas)
    args.lam = args.lam if args.lam is not None else ",".join(f"{v:g}" for v in lambdas)
    args.n = args.n if args.n is not None else preset["n"]
    grid = grid_from_args(args)
    if not any(v > 0 for v in grid.lambdas):
        raise CommandError("--lambda needs at least one value > 0 (lower bounds, Figs. 6, 7)")
    finite = _finite_sizes(args.finite_size, preset["finite_size"])
    _check_finite_size_memory(args, finite, 2)
    out = prepare(args.out, OUTPUTS)
    announce(args, grid, out, reporter_from_args(args))
    ctx = report.reproduce(
        out,
        grid,
        finite_size=finite,
        workers=args.workers,
        scheduler=args.scheduler,
        progress=reporter_from_args(args),
        generator=args.generator,
        rotation_points=preset["rotation_points"],
    )
    n_yes = sum(r["agrees"] == "yes" for r in ctx["findings"])
    print(
        f"reproduce: {len(ctx['points'])} point(s), {n_yes}/{len(ctx['findings'])} findings "
        f"agree, {ctx['timings']['total']:.1f} s; report {out / 'report.md'}"
    )
    return 0


def run_3d(args):
    preset = report.QUICK_3D if args.quick else report.FULL_3D
    if args.generator == "random_network":
        raise CommandError(
            "--generator random_network makes only 2D networks: drop it for --dim 3"
        )
    gammas = preset["gammas"] or sweep.GAMMAS_3D
    lambdas = preset["lambdas"] or sweep.PAPER_LAMBDAS
    args.gamma = args.gamma if args.gamma is not None else ",".join(f"{v:g}" for v in gammas)
    args.lam = args.lam if args.lam is not None else ",".join(f"{v:g}" for v in lambdas)
    args.n = args.n if args.n is not None else preset["n"]
    k = args.finite_size_realisations
    k = preset["finite_size_realisations"] if k is None else k
    check_count(k, "--finite-size-realisations", 1, MAX_FINITE_SIZE_REALISATIONS)
    grid = grid_from_args(args)
    finite = _finite_sizes(args.finite_size, preset["finite_size"])
    _check_finite_size_memory(args, finite, 3)
    out = prepare(args.out, OUTPUTS)
    announce(args, grid, out, reporter_from_args(args))
    ctx = report.reproduce(
        out,
        grid,
        workers=args.workers,
        scheduler=args.scheduler,
        progress=reporter_from_args(args),
        finite_size=finite,
        finite_size_realisations=k,
    )
    lu = [c["L_u"] for c in ctx["correlations"] if c["L_u"] is not None]
    trend = (ctx.get("finite_size_summary") or {}).get("trend") or {}
    slope = ""
    if trend.get("slope") is not None:
        se = trend["slope_se"]
        slope = f", ln L_u / ln L_box slope {trend['slope']:.2f}" + (
            "" if se is None else f" +- {se:.2f}"
        )
    print(
        f"reproduce --dim 3: {len(ctx['points'])} point(s), L_u "
        + (f"{min(lu):.2f}-{max(lu):.2f} R_avg" if lu else "not measured")
        + slope
        + f", {ctx['timings']['total']:.1f} s; report {out / 'report.md'}"
    )
    return 0
