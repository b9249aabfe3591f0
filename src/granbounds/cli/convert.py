"""``granbounds convert IN OUT``: assemblies between npz, LAMMPS, YADE, CSV and VTK files."""

from __future__ import annotations

import os

import numpy as np

from ..errors import AssemblyError
from ..exchange import EXTENSIONS, companion_path, format_of, read_assembly, write_assembly
from ..moduli import LOADINGS, solve_fields
from . import CommandError
from ._progress import add_quiet_argument, reporter_from_args


def add_parser(sub):
    p = sub.add_parser(
        "convert",
        help="convert an assembly between .npz, LAMMPS, YADE, CSV and VTK (.vtu) files",
        description="Convert an assembly; formats by extension: .npz (native), .data/.lmp "
        "(LAMMPS data, Bonds section), .dump (LAMMPS dump, contacts in a local dump or pair "
        "list), .txt (YADE yade.export.text spheres + interaction list), .csv (particles, "
        "contacts in <stem>_contacts.csv), .vtu (ParaView, write only; also "
        "<stem>_polygons.vtu). Contact image shifts missing from a file are the minimum "
        "image.",
    )
    p.add_argument("input", metavar="IN", help="assembly file to read")
    p.add_argument("output", metavar="OUT", help="file to write")
    p.add_argument(
        "--box",
        nargs=2,
        type=float,
        metavar=("LX", "LY"),
        help="periodic cell side lengths (YADE/CSV files without a '# box:' line; "
        "overrides the cell of LAMMPS files)",
    )
    p.add_argument(
        "--contacts",
        metavar="FILE",
        help="contacts file of IN (default <stem>_contacts.<ext>; a pair list or local "
        "dump for LAMMPS files)",
    )
    p.add_argument(
        "--forces",
        choices=tuple(LOADINGS),
        help="solve the exact contact forces of this unit loading and write them (.vtu "
        "cell data, .csv columns)",
    )
    p.add_argument("--kn", type=float, help="normal contact stiffness (default: file, else 1)")
    p.add_argument(
        "--kt", type=float, help="tangential contact stiffness (default: file, else 0.5)"
    )
    p.add_argument(
        "--atom-style", help="LAMMPS atom style when the data file's Atoms line does not say"
    )
    p.add_argument(
        "--no-polygons", action="store_true", help=".vtu output: do not write <stem>_polygons.vtu"
    )
    add_quiet_argument(p)
    p.set_defaults(run=run)


def _check_stiffness(args):
    for name in ("kn", "kt"):
        v = getattr(args, name)
        if v is not None and not np.isfinite(v):
            raise CommandError(f"--{name} must be a finite number, got {v}")
    if args.kn is not None and args.kn <= 0:
        raise CommandError(f"--kn must be > 0, got {args.kn}")
    if args.kt is not None and args.kt < 0:
        raise CommandError(f"--kt must be >= 0, got {args.kt}")


def full_forces(assembly, loading):
    """Exact contact forces of ``loading`` on every contact of ``assembly`` (M, 2).

    Contacts outside the load-bearing network (detached clusters) carry no force.
    """
    fields = solve_fields(assembly, loading)
    _, removal = assembly.without_rattlers()
    keep = np.ones(assembly.n_contacts, bool)
    keep[removal.cluster_contacts] = False
    forces = np.zeros((assembly.n_contacts, 2))
    forces[keep] = fields.duals["exact"]
    return forces


def run(args):
    _check_stiffness(args)
    if args.box is not None:
        box = np.asarray(args.box, float)
        if not np.isfinite(box).all() or (box <= 0).any():
            raise CommandError(f"--box needs two lengths > 0, got {args.box[0]} {args.box[1]}")
    fmt_in = format_of(args.input)
    fmt_out = format_of(args.output, writing=True)
    if fmt_in == "npz" and (args.box is not None or args.contacts is not None):
        raise CommandError("--box and --contacts do not apply to a .npz input")
    if args.forces and fmt_out not in ("vtk", "csv"):
        ext = ", ".join(e for e, f in EXTENSIONS.items() if f in ("vtk", "csv"))
        raise CommandError(f"--forces needs an output that holds forces ({ext})")
    if os.path.abspath(args.input) == os.path.abspath(args.output):
        raise CommandError("IN and OUT are the same file")
    companion = companion_path(args.output)
    if companion and os.path.abspath(companion) == os.path.abspath(args.input):
        raise CommandError(f"writing {args.output} would overwrite IN ({companion})")
    assembly = read_assembly(
        args.input, contacts=args.contacts, box=args.box, atom_style=args.atom_style
    )
    if args.kn is not None or args.kt is not None:
        kn = args.kn if args.kn is not None else assembly.kn
        kt = args.kt if args.kt is not None else assembly.kt
        try:
            assembly = assembly.with_stiffness(kn=kn, kt=kt)
        except AssemblyError as exc:
            raise CommandError(str(exc)) from None
    forces = None
    if args.forces:
        with reporter_from_args(args).task(f"exact forces of {args.forces}"):
            forces = full_forces(assembly, args.forces)
    written = write_assembly(
        assembly, args.output, fields=forces, polygons=not args.no_polygons and "auto"
    )
    note = ""
    if fmt_out == "vtk" and not args.no_polygons and len(written) == 1:
        note = "; no polygons file: the network is not planar or does not span the cell"
    print(
        f"wrote {', '.join(written)} ({assembly.n_particles} particles, "
        f"{assembly.n_contacts} contacts"
        + (f", {args.forces} forces" if args.forces else "")
        + f"){note}"
    )
    return 0
