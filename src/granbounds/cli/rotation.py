"""``granbounds rotation FILE``: moduli against the couple stiffness (Fig. 3 of the paper)."""

from __future__ import annotations

import csv
import io
import json
import math
import os

import numpy as np

from ..analysis.rotation import couple_stiffness_scale, fig3_row, sweep_k_omega
from ..core.files import atomic_write_bytes, atomic_write_text
from ..core.limits import K_OMEGA_SCALED_MAX, MAX_ROTATION_POINTS, check_count
from ..network.solve import METHODS
from . import CommandError
from ._inputs import (
    add_input_arguments,
    check_output_directory,
    check_outputs,
    check_solver,
    load_input,
    resolve_positionals,
    stiffness_sources,
)
from ._progress import add_quiet_argument, reporter_from_args
from .analyze import add_contact_point_argument, resolve_stiffness


def add_parser(sub):
    p = sub.add_parser(
        "rotation",
        help="moduli of rotating particles against the couple stiffness (Fig. 3)",
        description="Sweep the couple stiffness k_omega/(kn R_avg^2) on a log scale and write "
        "the exact moduli, the local-adjustment and the uniform bounds from both sides of "
        "rotating particles (rotation.csv, rotation.json, rotation.png), with the k_omega = 0 "
        "and non-rotating limits.",
    )
    add_input_arguments(p)
    p.add_argument("--out", default=".", metavar="DIR", help="output directory")
    p.add_argument("--points", type=int, default=17, help="number of k_omega values, 2 to 1000")
    p.add_argument(
        "--min",
        dest="kmin",
        type=float,
        default=1e-4,
        metavar="K",
        help="smallest k_omega/(kn R_avg^2)",
    )
    p.add_argument(
        "--max",
        dest="kmax",
        type=float,
        default=1e4,
        metavar="K",
        help="largest k_omega/(kn R_avg^2), at most 1e10 (k_omega = inf is added)",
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
    add_contact_point_argument(p)
    p.add_argument("--no-plot", action="store_true", help="skip rotation.png")
    add_quiet_argument(p)
    p.set_defaults(run=run)


def _sweep_3d(assembly, ks, solver, progress, contact_point):
    """:func:`granbounds.analysis.rotation.analyze_rotating_3d` at every ``k_omega``."""
    from ..analysis.rotation import analyze_rotating_3d
    from ..progress import as_reporter

    results = []
    with as_reporter(progress).task("k_omega values", total=len(ks), unit="solves") as task:
        for k in ks:
            results.append(
                analyze_rotating_3d(assembly, k, solver=solver, contact_point=contact_point)
            )
            task.set_status(f"k_omega {k:.3g} done")
            task.update()
    return results


def _csv(table):
    """The Fig. 3 table as CSV: full precision, an empty field where an estimate is refused."""
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=list(table[0]), lineterminator="\n")
    writer.writeheader()
    for row in table:
        writer.writerow({k: "" if v is None else repr(float(v)) for k, v in row.items()})
    return buf.getvalue()


def _number(value, width=9):
    return f"{'-':>{width}}" if value is None else f"{value:>{width}.5f}"


def _print_table(unit, zero, table, inf, non_rot, contact_point):
    """K and G at every k_omega, the limits and the largest duality error, on stdout."""
    print(f"k_omega unit kn R_avg^2 = {unit:.6g}; contact point {contact_point}")
    cols = ("uniform_stress", "local_lower", "exact_stress", "exact_strain", "local_upper")
    cols += ("uniform_strain",)
    short = ("unif_lo", "local_lo", "ex_stress", "ex_strain", "local_up", "unif_up")
    for name in ("K", "G"):
        print(f"{name}: {'k_omega/(kn R^2)':>16} " + " ".join(f"{c:>9}" for c in short))
        m = zero.moduli[name]
        print(
            f"   {'0':>16} {'-':>9} {'-':>9} {_number(m.exact_stress)} {_number(m.exact_strain)}"
        )
        for row in table:
            vals = " ".join(_number(row[f"{name}_{c}"]) for c in cols)
            print(f"   {row['k_omega_scaled']:>16.3g} {vals}")
        vals = " ".join(_number(getattr(inf.moduli[name], c)) for c in cols)
        print(f"   {'inf':>16} {vals}")
    errors = [r["duality_error"] for r in table if r["duality_error"] is not None]
    duality = (
        f"largest duality error {max(errors):.1e}"
        if errors
        else "no duality error (the lower bounds are refused)"
    )
    print(f"non-rotating exact_strain: K {non_rot['K']:.6f}   G {non_rot['G']:.6f}; {duality}")


def run(args):
    resolve_positionals(args)
    check_solver(args.solver)
    check_count(
        args.points, "--points", 2, MAX_ROTATION_POINTS, "each is one exact solve with its bounds"
    )
    if not (args.kmin > 0 and args.kmax > args.kmin and math.isfinite(args.kmax)):
        raise CommandError(f"need 0 < --min < --max, got {args.kmin} and {args.kmax}")
    if args.kmax > K_OMEGA_SCALED_MAX:
        raise CommandError(
            f"--max {args.kmax:g} is above {K_OMEGA_SCALED_MAX:g}, the largest finite "
            "k_omega/(kn R_avg^2) solved accurately; the sweep adds k_omega = inf itself"
        )
    names = [f"rotation.{ext}" for ext in ("json", "csv", "png")]
    check_output_directory(args.out, names)
    if os.path.isdir(args.out):  # a new directory holds no input
        check_outputs(args, [os.path.join(args.out, n) for n in names])
    loaded = load_input(args)
    assembly = loaded.assembly
    kn, kt = resolve_stiffness(args, assembly, loaded.has_kn, loaded.has_kt)
    assembly = assembly.with_stiffness(kn=kn, kt=kt)
    os.makedirs(args.out, exist_ok=True)
    unit = couple_stiffness_scale(assembly)
    scaled = np.logspace(math.log10(args.kmin), math.log10(args.kmax), args.points)
    ks = [0.0, *(unit * scaled), math.inf]
    progress = reporter_from_args(args)
    if assembly.dim == 3:
        results = _sweep_3d(assembly, ks, args.solver, progress, args.contact_point)
    else:
        results = sweep_k_omega(
            assembly, ks, solver=args.solver, progress=progress, contact_point=args.contact_point
        )
    zero, *middle, inf = results
    table = [
        fig3_row(float(s), float(k), r) for s, k, r in zip(scaled, ks[1:-1], middle, strict=True)
    ]
    non_rot = inf.diagnostics["non_rotating_exact_strain"]
    if assembly.dim == 2:
        non_rot = {**non_rot, "G": 0.5 * (non_rot["G_pure"] + non_rot["G_simple"])}
    MODULI = tuple(zero.moduli)
    limits = {
        "free_rotation": {n: zero.moduli[n].exact_strain for n in MODULI},
        "infinite_couple_stiffness": {n: inf.moduli[n].exact_strain for n in MODULI},
        "non_rotating": non_rot,
        "infinite_couple_stiffness_lower": {
            n: {
                e: getattr(inf.moduli[n], e)
                for e in ("exact_stress", "local_lower", "uniform_stress")
            }
            for n in MODULI
        },
    }
    doc = {
        "file": str(args.file),
        "k_omega_unit": unit,
        "k_omega_unit_is": "kn * R_avg^2 (mean kn, mean radius)",
        "contact_point": args.contact_point,
        "kn": zero.kn,
        "kt": zero.kt,
        "stiffness_from": stiffness_sources(args, loaded),
        "input_warnings": list(loaded.warnings),
        "n_particles": zero.n_particles,
        "n_contacts": zero.n_contacts,
        "table": table,
        "limits": limits,
        "zero_modes_at_k_omega_0": zero.diagnostics.get(
            "zero_modes", zero.diagnostics.get("free_spins")
        ),
        "lower_bounds": (
            "admissible contact wrenches (granbounds.network.wrenches): force and "
            "moment balance at every particle by projection (eq. 8 with couples); "
            "uniform_stress the minimum-norm field, weights I/kn and I/k_omega"
            if assembly.dim == 3
            else "rotating polygon network: force and moment potentials (eq. 8 with "
            "couples); uniform_stress with the best moment potentials"
        ),
        "refused": zero.refused,
        "refused_at_finite_k_omega": middle[0].refused,
    }
    atomic_write_text(os.path.join(args.out, "rotation.json"), json.dumps(doc, indent=2) + "\n")
    atomic_write_text(os.path.join(args.out, "rotation.csv"), _csv(table))
    if not args.no_plot:
        from ..plot.rotation import plot_rotation

        ax = plot_rotation(table, limits)
        png = io.BytesIO()
        ax.figure.savefig(png, format="png", dpi=120, bbox_inches="tight")
        import matplotlib.pyplot as plt

        plt.close(ax.figure)
        atomic_write_bytes(os.path.join(args.out, "rotation.png"), png.getvalue())
    _print_table(unit, zero, table, inf, non_rot, args.contact_point)
    print(
        f"wrote {args.out}/rotation.csv, rotation.json"
        + ("" if args.no_plot else ", rotation.png")
    )
    return 0
