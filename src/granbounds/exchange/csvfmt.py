"""Plain CSV: a particles file and a contacts file.

Particles file
    Optional leading comment lines, among them ``# box: LX LY`` (the periodic cell
    ``[0, LX) x [0, LY)``; or give the box to the reader) and ``# meta: {json}``; then a
    header line naming the columns, ``x,y,r`` or ``id,x,y,r`` (any order, other columns
    ignored), then one particle per line.
Contacts file
    Optional comment lines (``# kn: VALUE`` and ``# kt: VALUE`` give scalar stiffnesses), a
    header with ``p,q`` and optionally ``sx,sy`` (integer image shift of q seen from p),
    ``nx,ny`` (unit normal), ``kn``, ``kt`` (per-contact stiffness); other columns (such as
    the forces ``fx,fy,fn,ft`` that :func:`write_csv` adds) are ignored.  ``p`` and ``q``
    are particle ids when the particles file has an ``id`` column, else 0-based row
    numbers; particles keep the order of their rows.  Without ``sx,sy`` the shift is the
    minimum image.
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
    contact_forces,
    csv_fields,
    float_text,
    index_of_ids,
    parse_meta,
    read_text,
)

_BOX = re.compile(r"^#\s*(?:box|cell)\s*[:=]?\s*(.*)$", re.I)
_VALUE = re.compile(r"^#\s*(kn|kt|meta)\s*[:=]\s*(.*)$", re.I)


def _split_header(path, text, required, what):
    """Leading comments, header names and the data lines of a CSV file."""
    lines = text.splitlines()
    comments = []
    h = 0
    while h < len(lines) and (not lines[h].strip() or lines[h].lstrip().startswith("#")):
        comments.append((h + 1, lines[h].strip()))
        h += 1
    if h == len(lines):
        raise AssemblyFileError(f"{path}: missing header line (expected {','.join(required)})")
    names = [t.lower() for t in csv_fields(lines[h])]
    try:
        [float(t) for t in names]
        numeric = True
    except ValueError:
        numeric = False
    if numeric:
        raise AssemblyFileError(
            f"{path}: line {h + 1}: missing header line (expected column names such as "
            f"{','.join(required)}, got numbers)"
        )
    missing = [n for n in required if n not in names]
    if missing:
        raise AssemblyFileError(
            f"{path}: line {h + 1}: the header has no '{missing[0]}' column (expected "
            f"{','.join(required)}, got {','.join(names)})"
        )
    repeated = [n for n in names if names.count(n) > 1]
    if repeated:
        raise AssemblyFileError(f"{path}: line {h + 1}: column '{repeated[0]}' appears twice")
    table = Table(
        path, lines[h + 1 :], h + 2, what, n_columns=len(names), delimiter=",", names=names
    )
    return comments, {n: k for k, n in enumerate(names)}, table


def _comment_values(comments, path):
    box, values = None, {}
    for number, c in comments:
        m = _BOX.match(c)
        if m and box is None:
            try:
                box = [float(t) for t in m.group(1).replace(",", " ").split()[:2]]
            except ValueError:
                box = []
            if len(box) != 2:
                raise AssemblyFileError(
                    f"{path}: line {number}: '# box:' needs two lengths LX LY, got {m.group(1)!r}"
                )
            continue
        m = _VALUE.match(c)
        if m:
            values[m.group(1).lower()] = (m.group(2).strip(), number)
    return box, values


def _scalar(values, key, path):
    if key not in values:
        return None
    text, number = values[key]
    try:
        return float(text)
    except ValueError:
        raise AssemblyFileError(f"{path}: line {number}: '# {key}:' needs a number") from None


def read_csv(path, contacts=None, box=None):
    """Read an assembly from a CSV particles file and a CSV contacts file.

    Parameters
    ----------
    path : str
        Particles file.
    contacts : str
        Contacts file (default ``<stem>_contacts.csv`` next to ``path``).
    box : (2,) array, optional
        Cell side lengths, overriding a ``# box:`` comment.

    Returns
    -------
    Assembly
    """
    path = os.fspath(path)
    if contacts is None:
        contacts = companion(path)
    contacts = os.fspath(contacts)
    comments, col, table = _split_header(path, read_text(path), ("x", "y", "r"), "particle")
    file_box, values = _comment_values(comments, path)
    if box is not None:
        box = check_box(box, path, "given with --box")
    elif file_box is not None:
        box = check_box(file_box, path, "of the '# box:' comment")
    else:
        raise AssemblyFileError(
            f"{path}: the periodic cell is unknown: add a '# box: LX LY' line or give --box"
        )
    d = table.data
    x = d[:, [col["x"], col["y"]]]
    r = d[:, col["r"]].copy()
    check_radii(r, table, "r")
    ids = table.integers(col["id"], "id") if "id" in col else np.arange(len(d))
    lookup = index_of_ids(ids, table, "id")
    meta = {"source": os.path.basename(path), "format": "csv"}
    if "meta" in values:
        text, number = values["meta"]
        meta = parse_meta(text, path, number, "'# meta:'")
        if meta is None:
            raise AssemblyFileError(f"{path}: line {number}: '# meta:' is not valid JSON")

    ccomments, ccol, ctable = _split_header(contacts, read_text(contacts), ("p", "q"), "contact")
    _, cvalues = _comment_values(ccomments, contacts)
    c = ctable.data
    pq = np.stack([ctable.integers(ccol["p"], "p"), ctable.integers(ccol["q"], "q")], axis=1)
    idx = lookup(pq, ctable, "particle id")
    shift = _pair(ccol, ctable, "sx", "sy", contacts)
    if shift is not None:
        shift = np.stack(
            [ctable.integers(ccol["sx"], "sx"), ctable.integers(ccol["sy"], "sy")], axis=1
        )
    normal = _pair(ccol, ctable, "nx", "ny", contacts)
    if normal is not None:
        length = np.hypot(normal[:, 0], normal[:, 1])
        bad = np.abs(length - 1.0) > 1e-6
        if bad.any():
            k = int(np.argmax(bad))
            raise ctable.error(
                k, f"normal (nx, ny) must be a unit vector, got length {length[k]:.6g}"
            )
    stiffness = {}
    for key, allow_zero in (("kn", False), ("kt", True)):
        if key in ccol:
            v = c[:, ccol[key]].copy()
            bad = v < 0 if allow_zero else ~(v > 0)
            if bad.any():
                k = int(np.argmax(bad))
                raise ctable.error(
                    k, f"{key} must be {'>= 0' if allow_zero else '> 0'}, got {v[k]}"
                )
            stiffness[key] = v
        else:
            stiffness[key] = _scalar(cvalues, key, contacts)
    return build_assembly(
        path, box, x, r, idx, ctable, shift=shift, normal=normal, meta=meta, **stiffness
    )


def _pair(col, table, a, b, path):
    if (a in col) != (b in col):
        have, lack = (a, b) if a in col else (b, a)
        raise AssemblyFileError(
            f"{path}: line {table.first_line - 1}: column '{have}' without '{lack}'"
        )
    if a not in col:
        return None
    return table.data[:, [col[a], col[b]]].copy()


def companion(path):
    """``<stem>_contacts.csv`` next to a particles file ``<stem>.csv``."""
    stem, _ = os.path.splitext(os.fspath(path))
    return stem + "_contacts.csv"


def _join(columns):
    if len(columns[0]) == 0:
        return ""
    out = columns[0].astype(object)
    for c in columns[1:]:
        out = out + "," + c.astype(object)
    return "\n".join(out.tolist()) + "\n"


def write_csv(assembly, path, contacts_path=None, fields=None):
    """Write the particles (``x,y,r``) and contacts (``p,q,sx,sy[,nx,ny][,kn,kt]``) files.

    Scalar stiffnesses go in ``# kn:`` / ``# kt:`` comments of the contacts file, per-contact
    ones in columns.  ``fields``, contact forces (M, 2) in cell axes, add columns
    ``fx,fy,fn,ft`` (``fn = f . n``, ``ft = f . t``), which the reader ignores.

    Returns
    -------
    list of str
        The two files written.
    """
    contacts_path = companion(path) if contacts_path is None else os.fspath(contacts_path)
    a = assembly
    head = (
        f"# box: {float(a.box[0])!r} {float(a.box[1])!r}\n"
        f"# meta: {json.dumps(a.meta, sort_keys=True)}\n"
    )
    particles = (
        head + "x,y,r\n" + _join([float_text(a.x[:, 0]), float_text(a.x[:, 1]), float_text(a.r)])
    )
    names = ["p", "q", "sx", "sy"]
    cols = [a.contacts[:, 0].astype(str), a.contacts[:, 1].astype(str)]
    cols += [a.shift[:, 0].astype(str), a.shift[:, 1].astype(str)]
    if a.normal is not None:
        names += ["nx", "ny"]
        cols += [float_text(a.normal[:, 0]), float_text(a.normal[:, 1])]
    chead = ""
    for key in ("kn", "kt"):
        v = getattr(a, key)
        if np.ndim(v) == 0:
            chead += f"# {key}: {float(v)!r}\n"
        else:
            names.append(key)
            cols.append(float_text(v))
    if fields is not None:
        f = contact_forces(a, fields)
        fn = np.einsum("ij,ij->i", f, a.normals)
        ft = np.einsum("ij,ij->i", f, a.tangents)
        names += ["fx", "fy", "fn", "ft"]
        cols += [float_text(f[:, 0]), float_text(f[:, 1]), float_text(fn), float_text(ft)]
    text = chead + ",".join(names) + "\n" + (_join(cols) if a.n_contacts else "")
    atomic_write_text(path, particles)
    atomic_write_text(contacts_path, text)
    return [os.fspath(path), contacts_path]
