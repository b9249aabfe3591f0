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
next to the particles file unless ``contacts`` names another.  Only the CSV format stores
the periodic image shift of each contact; for the others it is recovered on reading as the
image of ``q`` nearest to ``p`` (minimum image), and a contact whose nearest image is
ambiguous (branch vector not shorter than half the cell) or longer than 3 (r_p + r_q) is
refused with a message naming the file and line.  Positions outside the cell are wrapped.
The details of each format are in its module: :mod:`.lammps`, :mod:`.yade`,
:mod:`.csvfmt`, :mod:`.vtk`.
"""

from __future__ import annotations

import os

from ..assembly import Assembly
from ..errors import AssemblyFileError
from . import csvfmt, lammps, vtk, yade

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


def read_assembly(path, fmt=None, contacts=None, box=None, atom_style=None):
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
    box : (2,) array, optional
        Periodic cell ``(LX, LY)``; overrides the cell the file gives.
    atom_style : str, optional
        LAMMPS atom style when the data file does not name it.

    Returns
    -------
    Assembly

    Raises
    ------
    AssemblyFileError
        The file is missing, unreadable, or inconsistent; the message names the file and
        the line.
    """
    path = os.fspath(path)
    fmt = format_of(path, fmt)
    if fmt == "npz":
        if contacts is not None or box is not None:
            raise AssemblyFileError(f"{path}: a .npz file holds its own contacts and cell")
        return Assembly.load(path)
    if fmt == "lammps":
        return lammps.read_data(path, contacts=contacts, box=box, atom_style=atom_style)
    if contacts is None:
        contacts = companion_path(path, fmt)
        if not os.path.exists(path):
            raise AssemblyFileError(f"{path}: no such file")
        if not os.path.exists(contacts):
            raise AssemblyFileError(
                f"{path}: no contacts file given and {contacts} does not exist"
            )
    if fmt == "dump":
        return lammps.read_dump(path, contacts=contacts, box=box)
    if fmt == "yade":
        return yade.read_yade(path, contacts=contacts, box=box)
    return csvfmt.read_csv(path, contacts=contacts, box=box)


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
        return vtk.write_vtu(assembly, path, fields=fields, polygons_file=polygons)
    if fmt == "lammps":
        return lammps.write_data(assembly, path)
    if contacts is None:
        contacts = companion_path(path, fmt)
    if os.path.abspath(contacts) == os.path.abspath(os.fspath(path)):
        raise AssemblyFileError(f"{path}: the contacts file must differ from the particles file")
    if fmt == "dump":
        return lammps.write_dump(assembly, path, contacts)
    if fmt == "yade":
        return yade.write_yade(assembly, path, contacts)
    return csvfmt.write_csv(assembly, path, contacts, fields=fields)


__all__ = ["EXTENSIONS", "companion_path", "format_of", "read_assembly", "write_assembly"]
