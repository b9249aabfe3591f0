"""``granbounds dem FILE``: moduli from a damped explicit DEM run, next to the exact solve."""

from __future__ import annotations

import json
import math
import sys

from ..analysis.rotation import exact_moduli
from ..core.files import atomic_write_text
from ..planar.dem import DEM_SCOPE, dem_moduli
from . import CommandError, display_path
from ._inputs import (
    add_input_arguments,
    check_outputs,
    load_input,
    resolve_positionals,
    stiffness_sources,
)
from ._progress import add_quiet_argument, reporter_from_args
from .analyze import add_contact_point_argument, resolve_stiffness


def add_parser(sub):
    p = sub.add_parser(
        "dem",
        help="moduli of a 2D assembly (disks) from an explicit DEM simulation, vs the exact solve",
        description="For 2D assemblies (disks) only, a cross-check of the exact solve: impose "
        "small strains through the periodic cell, damp the bonded assembly to its "
        "quasi-static state (FIRE), and report K and G = (G_pure + G_simple)/2 from "
        "sigma = (1/A) sum f l^T next to the exact solve.  A 3D file is refused: for "
        "spheres use analyze (its exact moduli were checked against YADE).",
    )
    add_input_arguments(p)
    p.add_argument(
        "--k-omega",
        dest="k_omega",
        type=float,
        metavar="KW",
        help="couple stiffness of rotating particles (default: no rotation)",
    )
    add_contact_point_argument(p)
    p.add_argument(
        "--tol",
        type=float,
        default=1e-4,
        help="unbalanced force / mean contact force to stop at",
    )
    p.add_argument("--max-steps", type=int, default=1_000_000, help="step limit per loading")
    p.add_argument("--kn", type=float, help="normal contact stiffness (default: file, else 1)")
    g = p.add_mutually_exclusive_group()
    g.add_argument(
        "--kt", type=float, help="tangential contact stiffness (default: file, else lambda kn)"
    )
    g.add_argument(
        "--lambda", dest="lam", type=float, help="stiffness ratio kt/kn (default: file, else 0.5)"
    )
    p.add_argument("--json", metavar="PATH", help="write JSON to PATH ('-': standard output)")
    add_quiet_argument(p)
    p.set_defaults(run=run)


def run(args):
    if args.k_omega is not None and not (args.k_omega >= 0 and math.isfinite(args.k_omega)):
        raise CommandError(f"--k-omega must be finite and >= 0, got {args.k_omega}")
    if not (args.tol > 0):
        raise CommandError(f"--tol must be > 0, got {args.tol}")
    if args.max_steps < 1:
        raise CommandError(f"--max-steps must be >= 1, got {args.max_steps}")
    resolve_positionals(args)
    check_outputs(args, [args.json])
    loaded = load_input(args)
    assembly = loaded.assembly
    if assembly.dim != 2:
        raise CommandError(f"{display_path(args.file)} is a 3D assembly: {DEM_SCOPE}")
    kn, kt = resolve_stiffness(args, assembly, loaded.has_kn, loaded.has_kt)
    assembly = assembly.with_stiffness(kn=kn, kt=kt)
    report = reporter_from_args(args)
    dem = dem_moduli(
        assembly, args.k_omega, args.tol, args.max_steps, progress=report,
        contact_point=args.contact_point,
    )  # fmt: skip
    with report.task("exact solve"):
        exact = exact_moduli(assembly, args.k_omega, contact_point=args.contact_point)
    names = ("K", "G", "G_pure", "G_simple")
    doc = {
        "file": str(args.file),
        "k_omega": args.k_omega,
        "rotation": args.k_omega is not None,
        "contact_point": args.contact_point if args.k_omega is not None else None,
        "moduli": {
            n: {
                "dem": dem["moduli"][n],
                "exact_strain": exact[n],
                "relative_error": abs(dem["moduli"][n] / exact[n] - 1.0),
            }
            for n in names
        },
        "steps": dem["steps"],
        "unbalanced_force": dem["unbalanced_force"],
        "seconds": dem["seconds"],
        "exact_seconds": exact["seconds"],
        "tol": args.tol,
        "stiffness_from": stiffness_sources(args, loaded),
        "input_warnings": list(loaded.warnings),
        "runs": {k: r.to_dict() for k, r in dem["runs"].items()},
    }
    text = json.dumps(doc, indent=2)
    if args.json == "-":
        sys.stdout.write(text + "\n")
        return 0
    if args.json:
        atomic_write_text(args.json, text + "\n")
    rot = (
        "no rotation"
        if args.k_omega is None
        else f"k_omega {args.k_omega:g}, contact point {args.contact_point}"
    )
    print(f"assembly {args.file}   {rot}   tol {args.tol:g}")
    print(f"  {'modulus':<10}{'dem':>12}{'exact':>12}{'rel. error':>12}")
    for n in names:
        m = doc["moduli"][n]
        print(f"  {n:<10}{m['dem']:>12.6f}{m['exact_strain']:>12.6f}{m['relative_error']:>12.2e}")
    print(
        f"  steps {dem['steps']}   unbalanced force {dem['unbalanced_force']:.2e}   "
        f"{dem['seconds']:.2f} s (exact solve {exact['seconds']:.2f} s)"
    )
    return 0
