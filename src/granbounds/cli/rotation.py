"""``granbounds rotation FILE``: moduli against the couple stiffness (Fig. 3 of the paper)."""

from __future__ import annotations

import csv
import io
import json
import math
import os

import numpy as np

from ..assembly import Assembly, atomic_write_bytes, atomic_write_text
from ..rotation import couple_stiffness_scale, sweep_k_omega
from ..solve import METHODS
from . import CommandError
from ._progress import add_quiet_argument, reporter_from_args
from .analyze import _file_has, resolve_stiffness

ESTIMATES = ("exact_strain", "local_upper", "uniform_strain")
MODULI = ("K", "G_pure", "G_simple", "G")


def add_parser(sub):
    p = sub.add_parser(
        "rotation",
        help="moduli of rotating particles against the couple stiffness (Fig. 3)",
        description="Sweep the couple stiffness k_omega/(kn R_avg^2) on a log scale and write "
        "the exact moduli and the upper bounds of rotating particles (rotation.csv, "
        "rotation.json, rotation.png), with the k_omega = 0 and non-rotating limits.",
    )
    p.add_argument("file", help="assembly file (.npz)")
    p.add_argument("--out", default=".", help="output directory (default: .)")
    p.add_argument("--points", type=int, default=17, help="number of k_omega values (17)")
    p.add_argument(
        "--min", dest="kmin", type=float, default=1e-4, help="smallest k_omega/(kn R_avg^2) (1e-4)"
    )
    p.add_argument(
        "--max", dest="kmax", type=float, default=1e4, help="largest k_omega/(kn R_avg^2) (1e4)"
    )
    p.add_argument("--kn", type=float, help="normal contact stiffness (default: file, else 1)")
    g = p.add_mutually_exclusive_group()
    g.add_argument(
        "--kt", type=float, help="tangential contact stiffness (default: file, else lambda kn)"
    )
    g.add_argument(
        "--lambda", dest="lam", type=float, help="stiffness ratio kt/kn (default: file, else 0.5)"
    )
    p.add_argument("--solver", choices=METHODS, default="auto", help="sparse solver back end")
    p.add_argument("--no-plot", action="store_true", help="skip rotation.png")
    add_quiet_argument(p)
    p.set_defaults(run=run)


def _row(k_scaled, k_omega, analysis):
    row = {"k_omega_scaled": k_scaled, "k_omega": k_omega}
    for name in MODULI:
        for est in ESTIMATES:
            row[f"{name}_{est}"] = getattr(analysis.moduli[name], est)
    return row


def run(args):
    if args.points < 2:
        raise CommandError(f"--points must be >= 2, got {args.points}")
    if not (args.kmin > 0 and args.kmax > args.kmin and math.isfinite(args.kmax)):
        raise CommandError(f"need 0 < --min < --max, got {args.kmin} and {args.kmax}")
    assembly = Assembly.load(args.file)
    has_kn, has_kt = _file_has(args.file, ("kn", "kt"))
    kn, kt = resolve_stiffness(args, assembly, has_kn, has_kt)
    assembly = assembly.with_stiffness(kn=kn, kt=kt)
    if os.path.exists(args.out) and not os.path.isdir(args.out):
        raise CommandError(f"--out {args.out}: exists and is not a directory")
    os.makedirs(args.out, exist_ok=True)
    unit = couple_stiffness_scale(assembly)
    scaled = np.logspace(math.log10(args.kmin), math.log10(args.kmax), args.points)
    ks = [0.0, *(unit * scaled), math.inf]
    results = sweep_k_omega(assembly, ks, solver=args.solver, progress=reporter_from_args(args))
    zero, *middle, inf = results
    table = [_row(float(s), float(k), r) for s, k, r in zip(scaled, ks[1:-1], middle, strict=True)]
    non_rot = inf.diagnostics["non_rotating_exact_strain"]
    non_rot = {**non_rot, "G": 0.5 * (non_rot["G_pure"] + non_rot["G_simple"])}
    limits = {
        "free_rotation": {n: zero.moduli[n].exact_strain for n in MODULI},
        "infinite_couple_stiffness": {n: inf.moduli[n].exact_strain for n in MODULI},
        "non_rotating": non_rot,
    }
    doc = {
        "file": str(args.file),
        "k_omega_unit": unit,
        "k_omega_unit_is": "kn * R_avg^2 (mean kn, mean radius)",
        "kn": zero.kn,
        "kt": zero.kt,
        "n_particles": zero.n_particles,
        "n_contacts": zero.n_contacts,
        "table": table,
        "limits": limits,
        "zero_modes_at_k_omega_0": zero.diagnostics["zero_modes"],
        "refused": zero.refused,
    }
    atomic_write_text(os.path.join(args.out, "rotation.json"), json.dumps(doc, indent=2) + "\n")
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=list(table[0]), lineterminator="\n")
    writer.writeheader()
    for row in table:
        writer.writerow({k: repr(float(v)) for k, v in row.items()})
    atomic_write_text(os.path.join(args.out, "rotation.csv"), buf.getvalue())
    if not args.no_plot:
        from ..plot.rotation import plot_rotation

        ax = plot_rotation(table, limits)
        png = io.BytesIO()
        ax.figure.savefig(png, format="png", dpi=120, bbox_inches="tight")
        import matplotlib.pyplot as plt

        plt.close(ax.figure)
        atomic_write_bytes(os.path.join(args.out, "rotation.png"), png.getvalue())
    print(f"k_omega unit kn R_avg^2 = {unit:.6g}")
    print(
        f"{'k_omega/(kn R^2)':>18} {'K exact':>10} {'K local':>10} {'G exact':>10} {'G local':>10}"
    )
    print(
        f"{'0':>18} {limits['free_rotation']['K']:>10.6f} {'':>10} "
        f"{limits['free_rotation']['G']:>10.6f}"
    )
    for row in table:
        print(
            f"{row['k_omega_scaled']:>18.3g} {row['K_exact_strain']:>10.6f} "
            f"{row['K_local_upper']:>10.6f} {row['G_exact_strain']:>10.6f} "
            f"{row['G_local_upper']:>10.6f}"
        )
    print(f"{'non-rotating':>18} {non_rot['K']:>10.6f} {'':>10} {non_rot['G']:>10.6f}")
    print(
        f"wrote {args.out}/rotation.csv, rotation.json"
        + ("" if args.no_plot else ", rotation.png")
    )
    return 0
