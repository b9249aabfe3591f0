"""``granbounds demo``: generate the default assembly, analyse it and draw its force chains."""

from __future__ import annotations

import io
import json
import math
import os

from ..assembly import atomic_write_bytes, atomic_write_text
from ..moduli import analyze, solve_fields
from ..packing import generate_packing
from . import CommandError
from ._progress import add_quiet_argument, reporter_from_args
from .analyze import format_table
from .generate import check_packing_arguments, summary

DEFAULT_DIR = "granbounds-demo"


def add_parser(sub):
    p = sub.add_parser(
        "demo",
        help="generate a 5,000-disk packing, analyse it and draw its force chains",
        description="Generate the default assembly (5,000 lognormal disks, Gamma = 5), "
        "compute its exact moduli and bounds at stiffness ratio lambda, and write "
        "DIR/assembly.npz, DIR/analysis.json and DIR/assembly.png (contact forces of the "
        "exact solution under isotropic compression K, and the polygons).",
    )
    p.add_argument("--out", default=DEFAULT_DIR, metavar="DIR", help="output directory")
    p.add_argument("--n", type=int, default=5000, help="number of disks (default 5000)")
    p.add_argument("--gamma", type=float, default=5.0, help="coordination number (default 5)")
    p.add_argument(
        "--lambda", dest="lam", type=float, default=0.5, help="stiffness ratio kt/kn (0.5)"
    )
    p.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    add_quiet_argument(p)
    p.set_defaults(run=run)


def _check(args):
    check_packing_arguments(args)
    if not (math.isfinite(args.lam) and args.lam >= 0):
        raise CommandError(f"--lambda must be >= 0, got {args.lam}")
    if os.path.exists(args.out) and not os.path.isdir(args.out):
        raise CommandError(f"--out {args.out} exists and is not a directory")


def run(args):
    _check(args)
    os.makedirs(args.out, exist_ok=True)
    if not os.access(args.out, os.W_OK):
        raise CommandError(f"--out {args.out} is not writable")
    report = reporter_from_args(args)
    assembly = generate_packing(args.n, args.gamma, seed=args.seed, progress=report)
    assembly = assembly.with_stiffness(kn=1.0, kt=args.lam)
    npz = os.path.join(args.out, "assembly.npz")
    assembly.save(npz)
    print(f"generated {summary(assembly)}")
    with report.task(f"analysing {assembly.n_particles} disks"):
        result = analyze(assembly)
    print(format_table(result, npz))
    doc = result.to_json()
    doc["file"] = npz
    atomic_write_text(os.path.join(args.out, "analysis.json"), json.dumps(doc, indent=2) + "\n")
    png = os.path.join(args.out, "assembly.png")
    with report.task("force-chain figure (exact forces of two loadings)"):
        atomic_write_bytes(png, picture(assembly, args.lam))
    print(f"wrote {npz}, {os.path.join(args.out, 'analysis.json')}, {png}")
    return 0


def picture(assembly, lam):
    """PNG bytes: polygons and the exact contact forces under isotropic compression."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ..plot.assembly import plot_assembly

    fields = solve_fields(assembly, "K")
    fig, ax = plt.subplots(figsize=(10, 10))
    plot_assembly(fields.assembly, forces=fields.duals["exact"], faces=fields.faces, ax=ax)
    m = assembly.meta
    ax.set_title(
        f"{assembly.n_particles} disks, Gamma = {m['coordination_number']:.2f}, "
        f"lambda = {lam:g}: contact forces (line width ~ |f|) under isotropic compression, "
        "polygons coloured by number of sides",
        fontsize=9,
    )
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=150, bbox_inches="tight")
    plt.close(fig)
    return buf.getvalue()
