"""What every command that takes an assembly shares: its arguments and how it reads them.

:func:`add_input_arguments` adds the assembly file and ``--box``, ``--contacts``,
``--atom-style``, ``--dim``, ``--frame``, ``--timestep``, ``--allow-overlaps``,
``--allow-long-bonds``;
:func:`check_outputs` refuses, before anything is read, an output that is one of the inputs
or cannot be written (:func:`check_output_paths`, :func:`check_output_directory`);
:func:`load_input` reads the file of any format through
:func:`granbounds.exchange.read_any` and prints the reader's warnings, one line each.
"""

from __future__ import annotations

import dataclasses
import math
import os
import sys

from . import CommandError, display_path

#: --box: two lengths (2D) or three (3D, e.g. YADE's O.cell.size), or a cell matrix
BOX_HELP = (
    "periodic cell lengths LX LY (2D) or LX LY LZ (3D, e.g. YADE's O.cell.size), or a "
    "sheared cell as its matrix row by row (4 or 9 numbers: YADE's O.cell.hSize, whose "
    "columns are the cell vectors), for files without a cell (YADE, CSV); overrides the "
    "cell of the others"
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
        "--allow-long-bonds",
        action="store_true",
        help="3D: analyse bonds longer than 3 times the sum of their radii (refused: a sphere "
        "bonded to its own image or to a far image of its partner); for networks that "
        "really have long bonds",
    )
    p.add_argument(
        "--dim",
        type=int,
        choices=(2, 3),
        help="dimension of files with z (default: 3 when the particles clearly fill a 3D "
        "region, more than one layer, else 2)",
    )


def resolve_positionals(args):
    """Positional arguments given after ``--box`` (which takes 2, 3, 4 or 9 numbers).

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
    if len(out) in (4, 9):  # a sheared cell: the matrix of cell vectors, row by row
        if not all(math.isfinite(v) for v in out):
            raise CommandError(f"--box: the cell matrix must be finite, got {' '.join(values)}")
        return out
    if len(out) not in (2, 3):
        raise CommandError(
            f"--box takes two lengths LX LY (2D), three LX LY LZ (3D), or a sheared cell's "
            f"matrix row by row (4 or 9 numbers), got {len(out)}"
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


def check_solver(method):
    """Refuse, before any work, a ``--solver`` whose back end is not installed."""
    from . import require_extra

    if method in ("auto", "superlu", "amg"):  # always there ("auto" takes what is)
        return
    if method == "cholmod":
        require_extra("cholmod", "--solver cholmod")
    from ..network.solve import resolve_method

    resolve_method(method)


def check_outputs(args, outputs, name="file"):
    """Refuse, before reading, any output that is one of the inputs or cannot be written.

    ``None`` entries and ``"-"`` (standard output) are skipped; see
    :func:`check_output_paths`.
    """
    from ..exchange import refuse_overwrite

    outputs = [os.fspath(o) for o in outputs if o is not None and o != "-"]
    refuse_overwrite(inputs_of(args, name), outputs)
    check_output_paths(outputs)


def check_output_paths(outputs):
    """Refuse, before any work, an output that is a directory, a socket, lies in a missing or
    read-only directory, or is a read-only file.

    Devices, named pipes, ``/dev/stdout`` and links are accepted: they are written through
    or followed (:mod:`granbounds.core.files`).

    Raises
    ------
    granbounds.errors.OutputFileError
        Naming the output as given.
    """
    from ..core.files import check_output_path

    for out in outputs:
        if out is not None and out != "-":
            check_output_path(out)


def check_output_directory(directory, names=(), option="--out"):
    """Refuse, before any work, an output directory that cannot be made or written.

    Parameters
    ----------
    directory : str
        Made when missing (with its parents) by the command, after this check.
    names : iterable of str
        The files the command writes in it, checked too when the directory exists.
    option : str
        The option that names the directory, for the message.

    Raises
    ------
    CommandError
        ``directory`` exists and is not a directory, or it (or, when missing, its nearest
        existing parent) is not writable.
    granbounds.errors.OutputFileError
        One of ``names`` cannot be written (:func:`check_output_paths`).
    """
    directory = os.fspath(directory)
    if os.path.isdir(directory):
        if not os.access(directory, os.W_OK | os.X_OK):
            raise CommandError(f"cannot write to directory {directory} ({option}): not writable")
        check_output_paths([os.path.join(directory, n) for n in names])
        return
    if os.path.lexists(directory):
        raise CommandError(f"{option} {directory}: exists and is not a directory")
    parent = os.path.dirname(os.path.abspath(directory))
    while not os.path.isdir(parent):
        if os.path.lexists(parent):
            raise CommandError(
                f"cannot write to directory {directory} ({option}): {parent} is not a directory"
            )
        parent = os.path.dirname(parent)
    if not os.access(parent, os.W_OK | os.X_OK):
        raise CommandError(
            f"cannot write to directory {directory} ({option}): {parent} is not writable"
        )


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
    if getattr(args, "allow_long_bonds", False):
        # every analysis of the command honours the assembly's own declaration
        from ..core.bond_lengths import ALLOW_LONG_BONDS

        meta = {**loaded.assembly.meta, ALLOW_LONG_BONDS: True}
        loaded = dataclasses.replace(
            loaded, assembly=dataclasses.replace(loaded.assembly, meta=meta)
        )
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
