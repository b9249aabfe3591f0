"""YADE text exports: the sphere file of ``yade.export.text`` and an interaction list.

Sphere file (``.txt``)
    One sphere per line, white-space separated, ``#`` starts a comment.  The columns are
    named by a ``#format`` comment, as ``yade.export.text`` / ``textExt`` write it
    (``#format x_y_z_r``, ``#format x_y_z_r_matId``, ``#format id_x_y_z_r``); without one
    they are ``x y z r`` followed by ignored extra columns.  z is ignored (2D).  The periodic
    cell ``[0, LX) x [0, LY)`` is given by the caller (``--box LX LY``) or by a comment
    ``# box: LX LY`` (also ``# cell: LX LY [LZ]``, as from ``O.cell.hSize`` diagonal).
Interaction list
    One contact per line, ``id1 id2`` optionally followed by more columns (ignored), ``#``
    comments.  Ids are the sphere's ``id`` column when the format has one, else the 0-based
    line order of the spheres (the body ids of a scene of spheres only, as exported by
    ``yade.export.text``).  The image shift is the minimum image.
"""

from __future__ import annotations

import json
import os
import re

import numpy as np

from ..assembly import atomic_write_text
from ..errors import AssemblyFileError
from ._common import (
    Table,
    build_assembly,
    check_box,
    check_radii,
    float_text,
    index_of_ids,
    parse_meta,
    read_text,
    rows_text,
    unique_names,
)

_FORMAT = re.compile(r"^[ \t]*#[ \t]*format[ \t]+(\S+)", re.M | re.I)
_BOX = re.compile(
    r"^[ \t]*#[ \t]*(?:periodic[ \t]+)?(?:box|cell)[ \t]*[:=]?[ \t]*(.*)$", re.M | re.I
)
_META = re.compile(r"^[ \t]*#[ \t]*meta[ \t]*:[ \t]*(\{.*\})[ \t]*$", re.M)


def _file_box(text, path):
    m = _BOX.search(text)
    if m is None:
        return None
    try:
        values = [float(t) for t in m.group(1).replace(",", " ").split()]
    except ValueError:
        values = []
    number = text.count("\n", 0, m.start()) + 1
    if len(values) not in (2, 3):
        raise AssemblyFileError(
            f"{path}: line {number}: '# box:' needs the cell lengths LX LY, got "
            f"{m.group(1).strip()!r}"
        )
    return check_box(values[:2], path, f"on line {number}")


def read_yade(path, contacts, box=None):
    """Read an assembly from a YADE sphere file and an interaction list.

    Parameters
    ----------
    path : str
        Sphere file of ``yade.export.text``.
    contacts : str
        Interaction list (``id1 id2 ...`` per line).
    box : (2,) array, optional
        Cell side lengths (required unless the sphere file has a ``# box:`` comment).

    Returns
    -------
    Assembly
    """
    path = os.fspath(path)
    text = read_text(path)
    lines = text.splitlines()
    fm = _FORMAT.search(text)
    if fm:
        names = [n.lower() for n in fm.group(1).split("_")]
        unique_names(names, path, text.count("\n", 0, fm.start()) + 1, "'#format'")
        missing = [n for n in ("x", "y", "r") if n not in names]
        if missing:
            number = text.count("\n", 0, fm.start()) + 1
            raise AssemblyFileError(
                f"{path}: line {number}: '#format {fm.group(1)}' has no '{missing[0]}' column"
            )
        table = Table(path, lines, 1, "sphere", n_columns=len(names), names=names)
    else:
        table = Table(path, lines, 1, "sphere")
        if table.n_rows and table.data.shape[1] < 4:
            raise table.error(
                0, f"expected at least 4 columns (x y z r), got {table.data.shape[1]}"
            )
        names = ["x", "y", "z", "r"] + [f"extra{k}" for k in range(table.data.shape[1] - 4)]
        table.names = names
    col = {n: k for k, n in enumerate(names)}
    if box is not None:
        box = check_box(box, path, "given with --box")
    else:
        box = _file_box(text, path)
        if box is None:
            raise AssemblyFileError(
                f"{path}: the periodic cell is unknown: give --box LX LY or add a "
                "'# box: LX LY' comment"
            )
    d = table.data
    x = d[:, [col["x"], col["y"]]]
    r = d[:, col["r"]].copy()
    check_radii(r, table, "r")
    ids = table.integers(col["id"], "id") if "id" in col else np.arange(len(d))
    lookup = index_of_ids(ids, table, "id")
    if contacts is None:
        raise AssemblyFileError(
            f"{path}: a sphere file holds no contacts; give the interaction list"
        )
    contacts = os.fspath(contacts)
    ctable = Table(contacts, read_text(contacts).splitlines(), 1, "interaction")
    if ctable.n_rows and ctable.data.shape[1] < 2:
        raise ctable.error(0, "an interaction line needs two body ids")
    if ctable.n_rows:
        pairs = np.stack([ctable.integers(0, "id1"), ctable.integers(1, "id2")], axis=1)
    else:
        pairs = np.zeros((0, 2), np.int64)
    idx = lookup(pairs, ctable, "body id")
    meta = {"source": os.path.basename(path), "format": "yade"}
    mm = _META.search(text)
    if mm:
        number = text.count("\n", 0, mm.start()) + 1
        parsed = parse_meta(mm.group(1), path, number, "'# meta:'")
        meta = meta if parsed is None else parsed
    return build_assembly(path, box, x, r, idx, ctable, meta=meta)


def write_yade(assembly, path, contacts_path):
    """Write the sphere file (``#format x_y_z_r``, with ``# box:``) and the interaction list.

    The image shifts are not stored: reading back recovers them by minimum image.
    """
    a = assembly
    n = a.n_particles
    head = (
        "#format x_y_z_r\n"
        f"# box: {float(a.box[0])!r} {float(a.box[1])!r}\n"
        f"# meta: {json.dumps(a.meta, sort_keys=True)}\n"
    )
    spheres = rows_text(
        [float_text(a.x[:, 0]), float_text(a.x[:, 1]), np.full(n, "0"), float_text(a.r)]
    )
    pairs = "# id1 id2\n" + rows_text([a.contacts[:, 0].astype(str), a.contacts[:, 1].astype(str)])
    atomic_write_text(path, head + spheres)
    atomic_write_text(contacts_path, pairs)
    return [os.fspath(path), os.fspath(contacts_path)]
