"""``granbounds demo``: generate the default assembly, analyse it and draw its force chains."""

from __future__ import annotations

import io
import json
import math
import os

from ..analysis.moduli import analyze
from ..core.files import atomic_write_bytes, atomic_write_text
from ..core.limits import check_processes_memory
from ..planar.packing import generate_packing
from . import CommandError
from ._inputs import check_output_directory
from ._progress import add_quiet_argument, reporter_from_args
from .analyze import format_table
from .generate import check_packing_arguments, summary

DEFAULT_DIR = "granbounds-demo"
#: the files written in DIR
OUTPUTS = ("assembly.npz", "analysis.json", "assembly.png")


def add_parser(sub):
    p = sub.add_parser(
        "demo",
        help="generate a 5,000-disk packing, analyse it and draw its force chains",
        description="Generate the default assembly (5,000 lognormal disks, Gamma = 5), "
        "compute its exact moduli and bounds at stiffness ratio lambda, and write "
        "DIR/assembly.npz, DIR/analysis.json and DIR/assembly.png (exact contact forces "
        "under isotropic compression K and pure shear G_pure, width and colour by |f|).",
    )
    p.add_argument("--out", default=DEFAULT_DIR, metavar="DIR", help="output directory")
    p.add_argument("--n", type=int, default=5000, help="number of disks")
    p.add_argument("--gamma", type=float, default=5.0, help="coordination number")
    p.add_argument("--lambda", dest="lam", type=float, default=0.5, help="stiffness ratio kt/kn")
    p.add_argument("--seed", type=int, default=0, help="random seed")
    p.add_argument(
        "--polygons",
        action="store_true",
        help="fill the polygons of the figure by number of sides (default: forces only)",
    )
    add_quiet_argument(p)
    p.set_defaults(run=run)


def _check(args):
    check_packing_arguments(args)
    check_processes_memory(args.n, 2, processes=0)
    if not (math.isfinite(args.lam) and args.lam >= 0):
        raise CommandError(f"--lambda must be >= 0, got {args.lam}")
    check_output_directory(args.out, OUTPUTS)


def run(args):
    _check(args)
    os.makedirs(args.out, exist_ok=True)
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
        atomic_write_bytes(png, picture(assembly, args.lam, polygons=args.polygons))
    print(f"wrote {npz}, {os.path.join(args.out, 'analysis.json')}, {png}")
    return 0


def picture(assembly, lam, polygons=False):
    """PNG bytes: the exact contact forces under isotropic compression and pure shear."""
    import matplotlib.pyplot as plt

    from ..plot.assembly import plot_force_chains

    m = assembly.meta
    gamma = m.get("coordination_number", assembly.coordination_number)
    fig = plot_force_chains(
        assembly,
        ("K", "G_pure"),
        polygons=polygons,
        title=f"Exact contact forces of {assembly.n_particles} bonded disks, Gamma = "
        f"{gamma:.2f}, lambda = kt/kn = {lam:g} (unit strain of each loading, eq. 25)",
    )
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=150)
    plt.close(fig)
    return buf.getvalue()
