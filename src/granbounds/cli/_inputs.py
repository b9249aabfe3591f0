"""What every command that takes an assembly shares: its arguments and how it reads them.

:func:`add_input_arguments` adds the assembly file and ``--box``, ``--contacts``,
``--atom-style``, ``--dim``, ``--frame``, ``--timestep``, ``--allow-overlaps``;
:func:`check_outputs` refuses an output that is one of the inputs before anything is read;
:func:`load_input` reads the file of any format through
:func:`granbounds.exchange.read_any` and prints the reader's warnings, one line each.
"""

from __future__ import annotations

import math
import os
import sys

from . import CommandError, display_path

#: --box: two lengths (2D) or three (3D, e.g. YADE's O.cell.size)
BOX_HELP = (
    "periodic cell lengths LX LY (2D) or LX LY LZ (3D, e.g. YADE's O.cell.size), for files "
    "without a cell (YADE, CSV); overrides the cell of the others"
)


def add_input_arguments(p, name="file", metavar=None, after=()):
    """The assembly file and the options that say how to read it.

    ``after`` names positional arguments the command adds after the file (``convert``'s
    OUT); like the file they may also follow ``--box`` (see :func:`resolve_positionals`).
    """
    p.set_defaults(positionals=(name, *after))
    p.add_argument(
        name,
        metavar=metavar,
        nargs="?",
        help="assembly file, any format by extension: .npz, .data/.lmp (LAMMPS data), "
        ".dump (LAMMPS dump), .txt (YADE), .csv",
    )
    p.add_argument("--box", nargs="+", metavar="L", help=BOX_HELP)
    p.add_argument(
        "--contacts",
        metavar="FILE",
        help="contacts file (default <stem>_contacts.<ext> for .csv, .dump, .txt; a pair "
        "list or local dump adds contacts to a LAMMPS data file)",
    )
    p.add_argument(
        "--atom-style",
        metavar="STYLE",
        help="LAMMPS atom style when the data file does not name it, e.g. 'hybrid sphere bond' "
        "(a bare 'Atoms # hybrid' is inferred when one common combination fits)",
    )
    snapshot = p.add_mutually_exclusive_group()
    snapshot.add_argument(
        "--frame",
        type=int,
        metavar="N",
        help="LAMMPS dump: the snapshot to read, 0-based, negative from the end (default -1, "
        "the last)",
    )
    snapshot.add_argument(
        "--timestep",
        type=int,
        metavar="T",
        help="LAMMPS dump: read the snapshot of timestep T (the local dump of the contacts "
        "is read at the same timestep)",
    )
    p.add_argument(
        "--allow-overlaps",
        action="store_true",
        help="read particles that overlap by more than half the smaller radius (refused: the "
        "mark of a cell too small); for networks whose radii are no packing",
    )
    p.add_argument(
        "--dim",
        type=int,
        choices=(2, 3),
        help="dimension of files with z (default: 3 when the particles clearly fill a 3D "
        "region, more than one layer, else 2)",
    )


def resolve_positionals(args):
    """Positional arguments given after ``--box`` (which takes two or three numbers).

    ``granbounds analyze --box 3 3 pack.txt`` puts ``pack.txt`` among the ``--box`` values
    (argparse cannot stop at the numbers); the trailing values that are not numbers are
    the missing positional arguments, in order.  CommandError (one line) when one is still
    missing.
    """
    names = getattr(args, "positionals", ("file",))
    missing = [n for n in names if getattr(args, n, None) is None]
    if missing and args.box:
        tail = []
        while args.box and len(tail) < len(missing) and not _is_number(args.box[-1]):
            tail.insert(0, args.box.pop())
        for n, v in zip(missing[len(missing) - len(tail) :], tail, strict=True):
            setattr(args, n, v)
    for n in names:
        if getattr(args, n, None) is None:
            label = {"file": "assembly file", "input": "IN", "output": "OUT"}.get(n, n)
            raise CommandError(f"no {label} given")


def _is_number(text):
    try:
        float(text)
    except ValueError:
        return False
    return True


def parse_box(values):
    """``--box`` values as 2 or 3 lengths > 0; CommandError (one line) otherwise."""
    if values is None:
        return None
    out = []
    for v in values:
        try:
            out.append(float(v))
        except ValueError:
            raise CommandError(
                f"--box takes two lengths LX LY (three in 3D), got {v!r} (put the file name "
                "before --box)"
            ) from None
    if len(out) not in (2, 3):
        raise CommandError(
            f"--box takes two lengths LX LY (2D) or three LX LY LZ (3D), got {len(out)}"
        )
    if not all(math.isfinite(v) and v > 0 for v in out):
        raise CommandError(f"--box needs two lengths > 0 (three in 3D), got {' '.join(values)}")
    return out


def input_path(args, name="file"):
    return getattr(args, name)


def inputs_of(args, name="file"):
    """The files reading the command's assembly may open (for :func:`check_outputs`)."""
    from ..exchange import input_files

    return input_files(input_path(args, name), contacts=args.contacts)


def check_outputs(args, outputs, name="file"):
    """Refuse any output (``None`` entries skipped) that is one of the inputs, before reading."""
    from ..exchange import refuse_overwrite

    outputs = [os.fspath(o) for o in outputs if o is not None and o != "-"]
    refuse_overwrite(inputs_of(args, name), outputs)


def load_input(args, name="file"):
    """Read the command's assembly (any format); print the reader's warnings.

    Returns
    -------
    granbounds.exchange.Loaded
    """
    from ..exchange import format_of, read_any

    path = input_path(args, name)
    box = parse_box(args.box)
    if format_of(path) == "npz" and (box is not None or args.contacts is not None):
        raise CommandError("--box and --contacts do not apply to a .npz input")
    loaded = read_any(
        path,
        contacts=args.contacts,
        box=box,
        atom_style=args.atom_style,
        dim=args.dim,
        frame=getattr(args, "frame", None),
        timestep=getattr(args, "timestep", None),
        allow_overlaps=getattr(args, "allow_overlaps", False),
    )
    for message in loaded.warnings:
        text = display_path(" ".join(message.split()))
        print(f"granbounds {args.command}: warning: {text}", file=sys.stderr)
    return loaded


def stiffness_sources(args, loaded):
    """Where kn and kt came from, as the command resolves them (see ``resolve_stiffness``).

    Returns
    -------
    dict
        ``{"kn": text, "kt": text}``.
    """
    kn = "--kn" if args.kn is not None else loaded.stiffness_from.get("kn", "default (kn = 1)")
    if getattr(args, "kt", None) is not None:
        kt = "--kt"
    elif getattr(args, "lam", None) is not None:
        kt = f"--lambda {args.lam:g} (kt = lambda kn)"
    elif loaded.has_kt:
        kt = loaded.stiffness_from["kt"]
    else:
        kt = "default (kt = 0.5 kn)"
    return {"kn": kn, "kt": kt}
