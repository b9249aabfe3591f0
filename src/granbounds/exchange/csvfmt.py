"""Plain CSV: a particles file and a contacts file.

Particles file
    Optional leading comment lines, among them ``# box: LX LY`` (the periodic cell
    ``[0, LX) x [0, LY)``; ``# box: LX LY LZ`` in 3D; or give the box to the reader) and
    ``# meta: {json}``; then a header line naming the columns, ``x,y,r`` or ``id,x,y,r``
    (any order, other columns ignored; ``z`` too in 3D), then one particle per line.  A
    ``z`` column makes a 3D assembly under the rule of
    :func:`granbounds.exchange._common.choose_dimension` (``dim=3`` or clearly 3D
    positions).
Contacts file
    Optional comment lines (``# kn: VALUE`` and ``# kt: VALUE`` give scalar stiffnesses), a
    header with ``p,q`` and optionally ``sx,sy`` (integer image shift of q seen from p;
    ``sx,sy,sz`` in 3D), ``nx,ny`` (unit normal; ``nx,ny,nz``), ``kn``, ``kt`` (per-contact
    stiffness), ``fn`` (the normal contact force, compressive positive: a packing under
    load); other columns (such as the forces ``load_fx,load_fy,load_fn,load_ft`` of a
    loading that :func:`write_csv` adds) are ignored.  ``p`` and ``q`` are particle ids
    when the particles file has an ``id`` column, else 0-based row numbers; particles keep
    the order of their rows.
    Without ``sx,sy`` the shift is the minimum image.
The pair
    :func:`write_csv` writes ``# pair: ID`` in both files and ``# particles: N`` in the
    contacts file, and replaces the two files together (a failure leaves the old pair).
    The reader refuses a particles file and a contacts file whose pair ids differ, or a
    contacts file written for another number of particles.
"""

from __future__ import annotations

import json
import os
import re

import numpy as np

from ..errors import AssemblyFileError
from ._common import (
    build_assembly,
    check_box,
    check_pair,
    check_radii,
    choose_dimension,
    contact_force_column,
    contact_forces,
    float_text,
    index_of_ids,
    pair_id,
    parse_meta,
    warn,
    write_pair,
)
from ._text import Block, Table, TextFile, csv_fields

#: the cell comment: '# box:' (or '# cell:') exactly, not any comment starting with 'box'
_BOX = re.compile(r"^[ \t]*#[ \t]*(?:box|cell)[ \t]*:[ \t]*([^\n]*)$", re.M | re.I)
#: the other leading comments read: '# KEY: VALUE' (or 'KEY = VALUE')
VALUE_KEYS = ("kn", "kt", "meta", "pair", "particles")
_VALUES = {
    key: re.compile(rf"^[ \t]*#[ \t]*{key}[ \t]*[:=][ \t]*([^\n]*?)[ \t]*$", re.M | re.I)
    for key in VALUE_KEYS
}
_HEADER_LINE = re.compile(r"^[ \t]*[^#\s][^\n]*$", re.M)


def _split_header(path, required, what):
    """The leading comments read, the header's column names and the table of the rows.

    Returns
    -------
    box : list of float or None
        From a ``# box:`` comment.
    values : dict
        ``{key: (text, line)}`` of the ``# KEY: VALUE`` comments (:data:`VALUE_KEYS`).
    col : dict
        Column name -> index.
    table : Table
    """
    tf = TextFile(path)
    first = tf.find(_HEADER_LINE, limit=1)
    if not first:
        raise AssemblyFileError(f"{path}: missing header line (expected {','.join(required)})")
    h, header = first[0]
    names = [t.lower() for t in csv_fields(header)]
    try:
        [float(t) for t in names]
        numeric = True
    except ValueError:
        numeric = False
    if numeric:
        raise AssemblyFileError(
            f"{path}: line {h}: missing header line (expected column names such as "
            f"{','.join(required)}, got numbers)"
        )
    missing = [n for n in required if n not in names]
    if missing:
        raise AssemblyFileError(
            f"{path}: line {h}: the header has no '{missing[0]}' column (expected "
            f"{','.join(required)}, got {','.join(names)})"
        )
    repeated = [n for n in names if names.count(n) > 1]
    if repeated:
        raise AssemblyFileError(f"{path}: line {h}: column '{repeated[0]}' appears twice")
    marks = tf.first_of({"box": _BOX, **_VALUES}, stop=h)
    box = None
    if "box" in marks:
        number, m = marks["box"]
        try:
            box = [float(t) for t in m.group(1).replace(",", " ").split()]
        except ValueError:
            box = []
        if len(box) not in (2, 3, 4, 9):
            raise AssemblyFileError(
                f"{path}: line {number}: '# box:' needs two lengths LX LY (three in 3D; or "
                f"the cell matrix row by row, 4 or 9 numbers), got {m.group(1)!r}"
            )
    values = {k: (m.group(1), number) for k, (number, m) in marks.items() if k != "box"}
    table = Table(Block(tf, h + 1), what, n_columns=len(names), delimiter=",", names=names)
    return box, values, {n: k for k, n in enumerate(names)}, table


def _scalar(values, key, path):
    if key not in values:
        return None
    text, number = values[key]
    try:
        return float(text)
    except ValueError:
        raise AssemblyFileError(f"{path}: line {number}: '# {key}:' needs a number") from None


def read_csv(path, contacts=None, box=None, dim=None, sources=None, allow_overlaps=False):
    """Read an assembly from a CSV particles file and a CSV contacts file.

    Parameters
    ----------
    path : str
        Particles file.
    contacts : str
        Contacts file (default ``<stem>_contacts.csv`` next to ``path``).
    box : array of 2 or 3 lengths, optional
        Cell side lengths, overriding a ``# box:`` comment.
    dim : {None, 2, 3}, optional
        Dimension (default: see the module docstring).
    sources : dict, optional
        Filled with ``{"kn": where, "kt": where}`` for the stiffnesses the file gives.
    allow_overlaps : bool
        Read particles that overlap as no packing does (see
        :func:`granbounds.exchange._common.check_overlaps`).

    Returns
    -------
    Assembly
    """
    path = os.fspath(path)
    if contacts is None:
        contacts = companion(path)
    contacts = os.fspath(contacts)
    file_box, values, col, table = _split_header(path, ("x", "y", "r"), "particle")
    if file_box is not None and box is None:
        file_box = check_box(file_box, path, "of the '# box:' comment")
    if box is None and file_box is None:
        raise AssemblyFileError(
            f"{path}: the periodic cell is unknown: add a '# box: LX LY' line or give --box"
        )
    d = table.data
    r = d[:, col["r"]].copy()
    check_radii(r, table, "r")
    z = d[:, col["z"]].copy() if "z" in col else None
    box, x = choose_dimension(path, d[:, [col["x"], col["y"]]], z, r, file_box, None, box, dim)
    dim = len(box)
    ids = table.integers(col["id"], "id") if "id" in col else np.arange(len(d))
    lookup = index_of_ids(ids, table, "id")
    meta = {"source": os.path.basename(path), "format": "csv"}
    if "meta" in values:
        text, number = values["meta"]
        meta = parse_meta(text, path, number, "'# meta:'")
        if meta is None:
            raise AssemblyFileError(f"{path}: line {number}: '# meta:' is not valid JSON")

    _, cvalues, ccol, ctable = _split_header(contacts, ("p", "q"), "contact")
    pid = values.get("pair", (None,))[0]
    check_pair(path, pid, contacts, cvalues.get("pair", (None,))[0])
    if "particles" in cvalues:
        text, number = cvalues["particles"]
        if text.strip() != str(len(d)):
            raise AssemblyFileError(
                f"{contacts}: line {number}: written for {text.strip()} particles, but "
                f"{path} has {len(d)}: the two files do not belong together"
            )
    c = ctable.data
    if len(c) == 0:
        warn(f"{contacts}: no contacts: the assembly has 0 contacts")
    pq = np.stack([ctable.integers(ccol["p"], "p"), ctable.integers(ccol["q"], "q")], axis=1)
    idx = lookup(pq, ctable, "particle id")
    axes = "xyz"[:dim]
    shift = _columns(ccol, ctable, ["s" + a for a in axes], contacts)
    if shift is not None:
        shift = np.stack([ctable.integers(ccol["s" + a], "s" + a) for a in axes], axis=1)
    normal = _columns(ccol, ctable, ["n" + a for a in axes], contacts)
    if normal is not None:
        length = np.sqrt(np.einsum("ij,ij->i", normal, normal))
        bad = np.abs(length - 1.0) > 1e-6
        if bad.any():
            k = int(np.argmax(bad))
            raise ctable.error(
                k,
                f"normal ({', '.join('n' + a for a in axes)}) must be a unit vector, got "
                f"length {length[k]:.6g}",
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
            where = f"file ({os.path.basename(contacts)}, column '{key}')"
        else:
            stiffness[key] = _scalar(cvalues, key, contacts)
            where = f"file ({os.path.basename(contacts)}, '# {key}:' line)"
        if stiffness[key] is not None and sources is not None:
            sources[key] = where
    fn = contact_force_column(ctable, ccol)
    return build_assembly(
        path,
        box,
        x,
        r,
        idx,
        ctable,
        shift=shift,
        normal=normal,
        meta=meta,
        ids=ids,
        id_name="ids" if "id" in col else "rows {} and {} (0-based)",
        allow_overlaps=allow_overlaps,
        fn=fn,
        **stiffness,
    )


def _columns(col, table, names, path):
    """The columns ``names`` (all or none of them present) as an (M, k) array, or None."""
    have = [n for n in names if n in col]
    if not have:
        return None
    if len(have) < len(names):
        lack = next(n for n in names if n not in col)
        raise AssemblyFileError(
            f"{path}: line {table.first_line - 1}: column '{have[0]}' without '{lack}'"
        )
    return table.data[:, [col[n] for n in names]].copy()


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
    """Write the particles (``x,y[,z],r``) and contacts
    (``p,q,sx,sy[,sz][,nx,...][,kn,kt][,fn]``).

    Scalar stiffnesses go in ``# kn:`` / ``# kt:`` comments of the contacts file, per-contact
    ones in columns; the assembly's contact forces (a packing under load) in ``fn``.
    ``fields``, the contact forces (M, d) in cell axes of a loading, add columns
    ``load_fx,load_fy[,load_fz],load_fn`` and in 2D ``load_ft`` (``f . n``, ``f . t``), which
    the reader ignores.  The two files carry the same ``# pair:`` id and are replaced
    together.

    Returns
    -------
    list of str
        The two files written.
    """
    contacts_path = companion(path) if contacts_path is None else os.fspath(contacts_path)
    a = assembly
    dim = len(a.box)
    axes = "xyz"[:dim]
    particles = _join([float_text(a.x[:, k]) for k in range(dim)] + [float_text(a.r)])
    names = ["p", "q"] + ["s" + c for c in axes]
    cols = [a.contacts[:, 0].astype(str), a.contacts[:, 1].astype(str)]
    cols += [a.shift[:, k].astype(str) for k in range(dim)]
    if a.normal is not None:
        names += ["n" + c for c in axes]
        cols += [float_text(a.normal[:, k]) for k in range(dim)]
    chead = ""
    for key in ("kn", "kt"):
        v = getattr(a, key)
        if np.ndim(v) == 0:
            chead += f"# {key}: {float(v)!r}\n"
        else:
            names.append(key)
            cols.append(float_text(v))
    if a.fn is not None:
        names.append("fn")
        cols.append(float_text(a.fn))
    if fields is not None:
        f = contact_forces(a, fields)
        names += ["load_f" + c for c in axes] + ["load_fn"]
        cols += [float_text(f[:, k]) for k in range(dim)]
        cols.append(float_text(np.einsum("ij,ij->i", f, a.normals)))
        if dim == 2:
            names.append("load_ft")
            cols.append(float_text(np.einsum("ij,ij->i", f, a.tangents)))
    body = ",".join(names) + "\n" + (_join(cols) if a.n_contacts else "")
    pid = pair_id(particles, chead + body)
    head = (
        f"# box: {' '.join(repr(float(v)) for v in a.box)}\n"
        f"# meta: {json.dumps(a.meta, sort_keys=True)}\n"
        f"# pair: {pid}\n"
    )
    text = f"# pair: {pid}\n# particles: {a.n_particles}\n" + chead + body
    return write_pair(path, head + ",".join(axes) + ",r\n" + particles, contacts_path, text)
