"""``granbounds convert IN OUT``: assemblies between npz, LAMMPS, YADE, CSV and VTK files."""

from __future__ import annotations

import numpy as np

from ..analysis.moduli import LOADINGS, solve_fields
from ..errors import AssemblyError
from ..exchange import EXTENSIONS, format_of, output_files, write_assembly
from . import CommandError, require_extra
from ._inputs import (
    add_input_arguments,
    check_outputs,
    load_input,
    resolve_positionals,
    stiffness_sources,
)
from ._progress import add_quiet_argument, reporter_from_args


def add_parser(sub):
    p = sub.add_parser(
        "convert",
        help="convert an assembly between .npz, LAMMPS, YADE, CSV and VTK (.vtu) files",
        description="Convert an assembly; formats by extension: .npz (native), .data/.lmp "
        "(LAMMPS data, Bonds section), .dump (LAMMPS dump, contacts in a local dump or pair "
        "list), .txt (YADE yade.export.text spheres + interaction list), .csv (particles, "
        "contacts in <stem>_contacts.csv), .vtu (ParaView, write only; also "
        "<stem>_contacts.vtu and <stem>_polygons.vtu). Contact image shifts missing from a "
        "file are the minimum image. No output may be one of the inputs.",
    )
    add_input_arguments(p, name="input", metavar="IN", after=("output",))
    p.add_argument("output", metavar="OUT", nargs="?", help="file to write")
    p.add_argument(
        "--forces",
        choices=tuple(dict.fromkeys([*LOADINGS, *FORCE_LOADINGS_3D])),
        help="solve the exact contact forces of this unit loading and write them (.vtu "
        "cell data, .csv columns); 3D: K, G_pure_12, ..., G_simple_23",
    )
    p.add_argument("--kn", type=float, help="normal contact stiffness (default: file, else 1)")
    p.add_argument(
        "--kt", type=float, help="tangential contact stiffness (default: file, else 0.5 kn)"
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


#: --forces names: the 2D unit loadings and the 3D ones of granbounds.core.tensors.named_loadings
FORCE_LOADINGS_3D = (
    "K",
    *(f"G_{kind}_{ab}" for kind in ("pure", "simple") for ab in ("12", "13", "23")),
)


def full_forces(assembly, loading):
    """Exact contact forces of ``loading`` on every contact of ``assembly`` (M, d).

    Contacts outside the load-bearing network (detached clusters) carry no force.
    """
    _, removal = assembly.without_rattlers()
    keep = np.ones(assembly.n_contacts, bool)
    keep[removal.cluster_contacts] = False
    forces = np.zeros((assembly.n_contacts, assembly.dim))
    if assembly.dim == 2:
        if loading not in LOADINGS:
            raise CommandError(f"--forces {loading} is a 3D loading; in 2D: {', '.join(LOADINGS)}")
        forces[keep] = solve_fields(assembly, loading).duals["exact"]
        return forces
    from ..core.tensors import named_loadings as loadings
    from ..network.exact import exact_fluctuations
    from ..network.particles import particle_network

    named = loadings(3)
    if loading not in named:
        raise CommandError(
            f"--forces {loading} is a 2D loading; in 3D: {', '.join(FORCE_LOADINGS_3D)}"
        )
    A = named[loading][1].reshape(1, 3, 3)
    pruned, _ = assembly.without_rattlers()
    net = particle_network(pruned)
    rigid = bool((pruned.contact_stiffness()[1] > 0).all())
    ex = exact_fluctuations(net, net.rhs(A), check_floppy=not rigid, what="particle network")
    forces[keep] = net.edge_duals(net.edge_values(A, ex.w))[0]
    return forces


def run(args):
    resolve_positionals(args)
    _check_stiffness(args)
    fmt_out = format_of(args.output, writing=True)
    format_of(args.input)
    if args.forces and fmt_out not in ("vtk", "csv"):
        ext = ", ".join(e for e, f in EXTENSIONS.items() if f in ("vtk", "csv"))
        raise CommandError(f"--forces needs an output that holds forces ({ext})")
    if fmt_out == "vtk":
        require_extra("vtk", "a .vtu output")
    check_outputs(args, output_files(args.output), name="input")
    loaded = load_input(args, name="input")
    assembly = loaded.assembly
    if args.kn is not None or args.kt is not None:
        kn = args.kn if args.kn is not None else assembly.kn
        if args.kt is not None:
            kt = args.kt
        elif loaded.has_kt:
            kt = assembly.kt
        else:  # no kt from the file: lambda = 0.5 of the kn in force, as in analyze
            kt = 0.5 * np.asarray(kn)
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
    if (
        fmt_out == "vtk"
        and not args.no_polygons
        and not any(w.endswith("_polygons.vtu") for w in written)
    ):
        note = "; no polygons file: the network is not planar or does not span the cell"
    sources = stiffness_sources(args, loaded) if loaded.fmt != "npz" else None
    stiffness = f"; kn from {sources['kn']}, kt from {sources['kt']}" if sources else ""
    print(
        f"wrote {', '.join(written)} ({assembly.n_particles} particles, "
        f"{assembly.n_contacts} contacts"
        + (f", {args.forces} forces" if args.forces else "")
        + f"){note}{stiffness}"
    )
    return 0
