"""Assemblies in and out: LAMMPS, YADE, CSV and VTK files.

The format is chosen by extension (or ``fmt``):

=========  =============  ==============================================  =====  =====
extension  ``fmt``        what                                            read   write
=========  =============  ==============================================  =====  =====
``.npz``   ``npz``        the native format (:meth:`Assembly.save`)       yes    yes
``.data``  ``lammps``     LAMMPS data file with a ``Bonds`` section       yes    yes
``.lmp``   ``lammps``     (same)                                          yes    yes
``.dump``  ``dump``       LAMMPS dump + contacts (local dump/pair list)   yes    yes
``.txt``   ``yade``       ``yade.export.text`` spheres + interactions     yes    yes
``.csv``   ``csv``        particles CSV + contacts CSV                    yes    yes
``.vtu``   ``vtk``        ParaView: particles, contacts, polygons         no     yes
=========  =============  ==============================================  =====  =====

Formats with their contacts in a second file use the companion ``<stem>_contacts.<ext>``
next to the particles file unless ``contacts`` names another; the two files of an output
are replaced together (a failed write leaves the old pair), and the CSV and YADE files carry
a pair id that their readers check.  Only the CSV format stores the periodic image shift of
each contact; for the others it is recovered on reading as the image of ``q`` nearest to
``p`` (minimum image), and a contact whose nearest image is ambiguous (branch vector not
shorter than half the cell) or longer than 3 (r_p + r_q) is refused with a message naming
the file and line.  Positions outside the cell are wrapped.

Dimension.  Files with a z coordinate (LAMMPS, YADE, CSV with a ``z`` column) give a 3D
assembly (``box`` of 3 lengths) when ``dim=3``, or when the particles clearly fill a 3D
region (z spreads over at least the largest diameter: more than one layer of spheres);
the cell's z length then comes from ``box`` (three lengths, e.g. YADE's ``O.cell.size``) or
the file.  Otherwise the assembly is 2D: a z that varies is reported with an
:class:`~granbounds.errors.AssemblyWarning` (the 2D analysis uses the x-y projection of the
centres), and a ``box`` of three lengths gives LX LY (its LZ ignored, with a warning).

Stiffness.  Per-contact stiffnesses stored by the client program are kept: CSV ``kn, kt``
columns or ``# kn:`` lines, YADE interaction-list columns ``kn ks``, LAMMPS ``Bond Coeffs``
(see :mod:`.lammps` for the styles read).  :func:`read_any` says where each came from.

The details of each format are in its module: :mod:`.lammps` (data files), :mod:`.dump`
(dumps, local dumps, pair lists), :mod:`.yade`, :mod:`.csvfmt`, :mod:`.vtk`.  Every text
file is read in chunks (:mod:`._text`): memory stays bounded by the numbers a file holds,
and a bad line stops the reading where it is.
"""

from __future__ import annotations

import os
import warnings
import zipfile
from dataclasses import dataclass, field

from ..core.assembly import Assembly
from ..errors import AssemblyFileError, AssemblyWarning

#: the format modules, imported on first use (a .npz file needs none of them)
FORMAT_MODULES = ("csvfmt", "dump", "lammps", "vtk", "yade")

#: extension -> format name
EXTENSIONS = {
    ".npz": "npz",
    ".data": "lammps",
    ".lmp": "lammps",
    ".dump": "dump",
    ".txt": "yade",
    ".csv": "csv",
    ".vtu": "vtk",
}
READABLE = ("npz", "lammps", "dump", "yade", "csv")
WRITABLE = ("npz", "lammps", "dump", "yade", "csv", "vtk")
#: formats whose contacts live in a companion file
COMPANION_EXT = {"csv": ".csv", "dump": ".dump", "yade": ".txt"}


def format_of(path, fmt=None, writing=False):
    """The format name for ``path`` (from ``fmt`` or the extension)."""
    path = os.fspath(path)
    allowed = WRITABLE if writing else READABLE
    if fmt is None:
        ext = os.path.splitext(path)[1].lower()
        if ext not in EXTENSIONS:
            known = ", ".join(e for e, f in EXTENSIONS.items() if f in allowed)
            raise AssemblyFileError(f"{path}: unknown extension '{ext}' (known: {known})")
        fmt = EXTENSIONS[ext]
    if fmt not in allowed:
        verb = "written" if writing else "read"
        raise AssemblyFileError(
            f"{path}: format '{fmt}' cannot be {verb} (choose from {', '.join(allowed)})"
        )
    return fmt


def companion_path(path, fmt=None):
    """``<stem>_contacts.<ext>``: where a format with a second file keeps the contacts."""
    fmt = format_of(path, fmt, writing=True)
    if fmt not in COMPANION_EXT:
        return None
    stem, _ = os.path.splitext(os.fspath(path))
    return stem + "_contacts" + COMPANION_EXT[fmt]


def read_assembly(
    path,
    fmt=None,
    contacts=None,
    box=None,
    atom_style=None,
    dim=None,
    sources=None,
    frame=None,
    timestep=None,
    allow_overlaps=False,
):
    """Read an assembly from any supported file.

    Parameters
    ----------
    path : str
        Particles file (or the ``.npz`` / LAMMPS data file holding everything).
    fmt : str, optional
        Format name (see the table above); default from the extension.
    contacts : str, optional
        Contacts file; default the companion ``<stem>_contacts.<ext>`` for CSV, dump and
        YADE files (LAMMPS data files use their ``Bonds`` section, and add these).
    box : array of 2 or 3 lengths, optional
        Periodic cell ``(LX, LY)`` or ``(LX, LY, LZ)`` (3D); overrides the cell the file
        gives.
    atom_style : str, optional
        LAMMPS atom style when the data file does not name it.
    dim : {None, 2, 3}, optional
        Dimension of the assembly for files with z (default: see "Dimension" above).
    sources : dict, optional
        Filled with ``{"kn": where, "kt": where}`` for the stiffnesses the file gives.
    frame : int, optional
        LAMMPS dump files: the snapshot to read, 0-based, negative from the end (default
        -1, the last: the final state of the run).
    timestep : int, optional
        LAMMPS dump files: read the snapshot of this timestep instead.
    allow_overlaps : bool
        Read particles that overlap by more than half the smaller radius, as no packing
        does (refused by default: the mark of a cell read too small; see
        :func:`granbounds.exchange._common.check_overlaps`).  For networks whose radii are
        not a packing, such as :func:`granbounds.random_network`.

    Returns
    -------
    Assembly

    Raises
    ------
    AssemblyFileError
        The file is missing, unreadable, or inconsistent; the message names the file and
        the line.

    Warns
    -----
    AssemblyWarning
        Something was dropped or is suspicious (z of a 2D read, no contacts, ...).
    """
    path = os.fspath(path)
    if os.path.isdir(path):
        raise AssemblyFileError(f"{path}: is a directory, not an assembly file")
    fmt = format_of(path, fmt)
    if fmt == "npz" and (contacts is not None or box is not None or atom_style is not None):
        raise AssemblyFileError(f"{path}: a .npz file holds its own contacts and cell")
    if (frame is not None or timestep is not None) and fmt != "dump":
        what = "a frame" if frame is not None else "a timestep"
        raise AssemblyFileError(f"{path}: {what} applies to LAMMPS dump files (.dump) only")
    if fmt == "npz":
        a = Assembly.load(path)
        if dim is not None and len(a.box) != dim:
            raise AssemblyFileError(f"{path}: a {len(a.box)}D assembly, not {dim}D (--dim)")
        if sources is not None:
            sources.update(_npz_sources(path))
        return a
    if atom_style is not None and fmt != "lammps":
        raise AssemblyFileError(f"{path}: an atom style applies to LAMMPS data files only")
    if fmt == "lammps":
        from . import lammps

        return lammps.read_data(
            path,
            contacts=contacts,
            box=box,
            atom_style=atom_style,
            dim=dim,
            sources=sources,
            allow_overlaps=allow_overlaps,
        )
    if contacts is None:
        contacts = companion_path(path, fmt)
        if not os.path.exists(path):
            raise AssemblyFileError(f"{path}: no such file")
        if not os.path.exists(contacts):
            raise AssemblyFileError(
                f"{path}: no contacts file given and {contacts} does not exist"
            )
    kwargs = {
        "contacts": contacts,
        "box": box,
        "dim": dim,
        "sources": sources,
        "allow_overlaps": allow_overlaps,
    }
    if fmt == "dump":
        from . import dump

        return dump.read_dump(path, frame=frame, timestep=timestep, **kwargs)
    if fmt == "yade":
        from . import yade

        return yade.read_yade(path, **kwargs)
    from . import csvfmt

    return csvfmt.read_csv(path, **kwargs)


def _npz_sources(path):
    try:
        with zipfile.ZipFile(path) as zf:
            names = set(zf.namelist())
    except (OSError, zipfile.BadZipFile):
        return {}
    return {k: f"file (array '{k}')" for k in ("kn", "kt") if f"{k}.npy" in names}


@dataclass
class Loaded:
    """An assembly read by :func:`read_any`, with what the reading found out.

    Attributes
    ----------
    assembly : Assembly
    path : str
    fmt : str
        Format name.
    files : list of str
        The files read (the particles file first).
    stiffness_from : dict
        ``{"kn": where, "kt": where}`` for the stiffnesses the file gives (absent key: the
        file gives none, the caller's default applies).
    warnings : list of str
        Messages of the :class:`~granbounds.errors.AssemblyWarning` raised while reading.
    """

    assembly: Assembly
    path: str
    fmt: str
    files: list = field(default_factory=list)
    stiffness_from: dict = field(default_factory=dict)
    warnings: list = field(default_factory=list)

    @property
    def has_kn(self):
        return "kn" in self.stiffness_from

    @property
    def has_kt(self):
        """The file gives kt itself (not the reader's default 0.5 kn of a file's kn)."""
        return not self.stiffness_from.get("kt", "default").startswith("default")


def input_files(path, fmt=None, contacts=None):
    """The files that reading ``path`` (with ``contacts``) may open, before opening any."""
    path = os.fspath(path)
    if os.path.isdir(path):
        raise AssemblyFileError(f"{path}: is a directory, not an assembly file")
    fmt = format_of(path, fmt)
    files = [path]
    if contacts is not None:
        files.append(os.fspath(contacts))
    elif fmt in COMPANION_EXT:
        files.append(companion_path(path, fmt))
    return files


def output_files(path, fmt=None, contacts=None):
    """Every file that writing ``path`` may create or replace (companions included)."""
    path = os.fspath(path)
    fmt = format_of(path, fmt, writing=True)
    if fmt == "vtk":
        from . import vtk

        return [path, vtk.contacts_path(path), vtk.polygon_path(path)]
    files = [path]
    if fmt in COMPANION_EXT:
        files.append(os.fspath(contacts) if contacts is not None else companion_path(path, fmt))
    return files


def _same_file(a, b):
    try:
        return os.path.samefile(a, b)
    except OSError:
        return os.path.realpath(a) == os.path.realpath(b)


def refuse_overwrite(inputs, outputs):
    """Raise if an output path is one of the inputs (same file, also through a link).

    Parameters
    ----------
    inputs, outputs : list of str

    Raises
    ------
    AssemblyFileError
        Naming the output and the input it would overwrite.
    """
    for out in outputs:
        for inp in inputs:
            if _same_file(out, inp):
                raise AssemblyFileError(
                    f"{out}: is the same file as the input {inp}; writing it would destroy "
                    "the input: choose another output name"
                )


def read_any(
    path,
    fmt=None,
    contacts=None,
    box=None,
    atom_style=None,
    dim=None,
    frame=None,
    timestep=None,
    allow_overlaps=False,
):
    """Read an assembly from any supported file and report what the reading found.

    The one reader of every command that takes an assembly; the arguments are those of
    :func:`read_assembly`.

    Returns
    -------
    Loaded
        The assembly, the files read, where its stiffnesses came from and the warnings
        (:class:`~granbounds.errors.AssemblyWarning`, collected, not re-emitted).
    """
    path = os.fspath(path)
    if os.path.isdir(path):
        raise AssemblyFileError(f"{path}: is a directory, not an assembly file")
    fmt = format_of(path, fmt)
    sources = {}
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", AssemblyWarning)
        a = read_assembly(
            path,
            fmt=fmt,
            contacts=contacts,
            box=box,
            atom_style=atom_style,
            dim=dim,
            sources=sources,
            frame=frame,
            timestep=timestep,
            allow_overlaps=allow_overlaps,
        )
    found = [str(w.message) for w in caught if issubclass(w.category, AssemblyWarning)]
    for w in caught:  # anything else goes on as it came
        if not issubclass(w.category, AssemblyWarning):
            warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
    return Loaded(a, path, fmt, input_files(path, fmt, contacts), sources, found)


def write_assembly(assembly, path, fmt=None, fields=None, contacts=None, polygons="auto"):
    """Write ``assembly`` in the format of ``path``; every file is written atomically.

    Parameters
    ----------
    assembly : Assembly
    path : str
    fmt : str, optional
        Format name; default from the extension.
    fields : (M, 2) array, optional
        Contact forces in cell axes (e.g. ``solve_fields(a, "K").duals["exact"]`` mapped to
        the contacts of ``assembly``); written by the VTK (cell data) and CSV (columns)
        formats only.
    contacts : str, optional
        Contacts file of the two-file formats (default the companion name).
    polygons : {"auto", True, False}
        VTK only: also write ``<stem>_polygons.vtu`` (see :func:`.vtk.write_vtu`).

    Returns
    -------
    list of str
        The files written.
    """
    fmt = format_of(path, fmt, writing=True)
    if fields is not None and fmt not in ("vtk", "csv"):
        raise AssemblyFileError(f"{path}: the {fmt} format cannot hold contact forces")
    if fmt == "npz":
        assembly.save(path)
        return [os.fspath(path)]
    if fmt == "vtk":
        from . import vtk

        return vtk.write_vtu(assembly, path, fields=fields, polygons_file=polygons)
    from . import csvfmt, dump, lammps, yade

    if fmt == "lammps":
        return lammps.write_data(assembly, path)
    if contacts is None:
        contacts = companion_path(path, fmt)
    if os.path.abspath(contacts) == os.path.abspath(os.fspath(path)):
        raise AssemblyFileError(f"{path}: the contacts file must differ from the particles file")
    if fmt == "dump":
        return dump.write_dump(assembly, path, contacts)
    if fmt == "yade":
        return yade.write_yade(assembly, path, contacts)
    return csvfmt.write_csv(assembly, path, contacts, fields=fields)


def __getattr__(name):
    if name in FORMAT_MODULES:  # ``granbounds.exchange.lammps`` without importing it first
        import importlib

        return importlib.import_module(f".{name}", __name__)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


__all__ = [
    "EXTENSIONS",
    "Loaded",
    "companion_path",
    "format_of",
    "input_files",
    "output_files",
    "read_any",
    "read_assembly",
    "refuse_overwrite",
    "write_assembly",
]
