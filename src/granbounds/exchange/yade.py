"""YADE text exports: the sphere file of ``yade.export`` and an interaction list.

Sphere file (``.txt``)
    One sphere per line, white-space separated, ``#`` starts a comment.  The columns are
    named by a ``#format`` comment, as ``yade.export.text`` / ``textExt`` write it
    (``#format x_y_z_r``, ``#format id_x_y_z_r_matId``); without one they are ``x y z r``
    followed by ignored extra columns.  YADE 2023.02a's ``textExt`` takes
    ``format="x_y_z_r"``, ``"x_y_z_r_matId"`` or ``"id_x_y_z_r_matId"`` (it refuses
    ``"id_x_y_z_r"``); the last one keeps the body ids.  The periodic cell is given by the
    caller (``--box LX LY LZ``: YADE's ``O.cell.size``; ``--box LX LY`` in 2D) or by a
    comment ``# box: LX LY [LZ]`` (also ``# cell: ...``; a comment that only starts with
    the word, such as ``# box of glass beads``, is not one).  z makes a 3D assembly when
    asked for (``dim=3``) or when the spheres clearly fill a 3D region; otherwise the
    assembly is 2D and a varying z is reported with an
    :class:`~granbounds.errors.AssemblyWarning` (see
    :func:`granbounds.exchange._common.choose_dimension`).
Interaction list
    One contact per line, ``id1 id2`` optionally followed by more columns, ``#`` comments.
    A comment line naming the columns (``# id1 id2 kn ks``) gives per-contact stiffnesses:
    ``kn`` (YADE's ``phys.kn``) and ``ks`` (``phys.ks``, also spelt ``kt``); other
    columns (such as ``fn``, the normal force) are ignored.  Ids are the sphere's ``id``
    column when the format has one, else the 0-based line order of the spheres (the body
    ids of a scene of spheres only; a scene whose first bodies are walls needs the ``id``
    column: ``textExt(FILE, format="id_x_y_z_r_matId")``).  The image shift is the
    minimum image.

From YADE (2023.02a, ``tests/data/yade/packing.py``), after the scene is set up::

    from yade import export
    export.textExt("packing.txt", format="id_x_y_z_r_matId")
    with open("packing.txt", "a") as f:
        f.write("# box: {!r} {!r} {!r}\\n".format(*O.cell.size))  # or --box, O.cell.size
    with open("packing_contacts.txt", "w") as f:
        f.write("# id1 id2 kn ks fn\\n")
        for i in O.interactions:
            if i.isReal:
                fn = i.phys.normalForce.dot(i.geom.normal)  # > 0 in compression
                f.write(f"{i.id1} {i.id2} {i.phys.kn!r} {i.phys.ks!r} {fn!r}\\n")

then ``granbounds analyze packing.txt``.  To compare moduli like with like: YADE's
``Ig2_Sphere_Sphere_ScGeom(6D)`` has ``avoidGranularRatcheting=True`` by default, which
scales the relative tangential displacement of a bond, so its shear stiffness, by
``(R1 + R2)/|l|`` (below 1 for a gap, above for an overlap; measured in
``tests/data/yade/ratcheting.py``).  Either run YADE with ``avoidGranularRatcheting=False``
or write ``ks (R1 + R2)/|l|`` as the ``ks`` column; granbounds' kt acts on the relative
displacement itself.

Both files written here carry a ``# pair:`` comment with the same id; a sphere file and an
interaction list with different pair ids are refused (one was replaced without the other).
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
    collapse,
    contact_force_column,
    float_text,
    index_of_ids,
    pair_id,
    parse_meta,
    rows_text,
    unique_names,
    warn,
    write_pair,
)
from ._text import Block, Table, TextFile

_FORMAT = re.compile(r"^[ \t]*#[ \t]*format[ \t]+(\S+)[^\n]*$", re.M | re.I)
#: the cell comment: '# box:' (or '# cell:') exactly, not any comment starting with 'box'
_BOX = re.compile(r"^[ \t]*#[ \t]*(?:box|cell)[ \t]*:[ \t]*([^\n]*)$", re.M | re.I)
_META = re.compile(r"^[ \t]*#[ \t]*meta[ \t]*:[ \t]*(\{[^\n]*\})[ \t]*$", re.M)
_PAIR = re.compile(r"^[ \t]*#[ \t]*pair[ \t]*:[ \t]*(\S+)[^\n]*$", re.M)
_DATA_LINE = re.compile(r"^[ \t]*[^#\s][^\n]*$", re.M)
_ID_NAMES = re.compile(r"^[ \t]*#[ \t,]*id1[ \t,]+id2\b[^\n]*$", re.M | re.I)
_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_.\[\]]*$")
#: names of an interaction column holding kn, kt
STIFFNESS_NAMES = {"kn": ("kn",), "kt": ("ks", "kt")}


def _file_box(found, path):
    if "box" not in found:
        return None
    number, m = found["box"]
    try:
        values = [float(t) for t in m.group(1).replace(",", " ").split()]
    except ValueError:
        values = []
    if len(values) not in (2, 3, 4, 9):
        raise AssemblyFileError(
            f"{path}: line {number}: '# box:' needs the cell lengths LX LY [LZ] (or the "
            f"cell matrix row by row, 4 or 9 numbers), got {m.group(1).strip()!r}"
        )
    return check_box(values, path, f"on line {number}")


def _column_names(tf):
    """Names from the comment naming ``id1 id2 ...`` before the first interaction line."""
    first = tf.find(_DATA_LINE, limit=1)
    stop = first[0][0] if first else None
    found = tf.first_of({"names": _ID_NAMES}, stop=stop)
    if not found:
        return None
    words = found["names"][1].group(0).strip().lstrip("#").replace(",", " ").split()
    names = []
    for w in words:
        if not _NAME.match(w):
            break
        names.append(w.lower())
    return names


def _interaction_stiffness(ctable, names, sources):
    """Per-contact kn, kt from the named columns of the interaction list."""
    out = {}
    if not names:
        return out
    for key, spellings in STIFFNESS_NAMES.items():
        found = [n for n in spellings if n in names]
        if not found:
            continue
        c = names.index(found[0])
        if c >= ctable.data.shape[1]:
            raise ctable.error(
                0,
                f"the header names a column '{found[0]}' (column {c + 1}) but the line has "
                f"{ctable.data.shape[1]} columns",
            )
        v = ctable.data[:, c].copy()
        bad = v < 0 if key == "kt" else ~(v > 0)
        if bad.any():
            k = int(np.argmax(bad))
            rule = ">= 0" if key == "kt" else "> 0"
            raise ctable.error(k, f"{found[0]} must be {rule}, got {v[k]}")
        out[key] = collapse(v)
        if sources is not None:
            sources[key] = f"file ({os.path.basename(ctable.path)}, column '{found[0]}')"
    if "kn" in out and "kt" not in out:
        out["kt"] = 0.5 * out["kn"]
        if sources is not None:
            sources["kt"] = "default (lambda = 0.5 of the file's kn)"
    return out


def read_yade(path, contacts, box=None, dim=None, sources=None, allow_overlaps=False):
    """Read an assembly from a YADE sphere file and an interaction list.

    Parameters
    ----------
    path : str
        Sphere file of ``yade.export.text``.
    contacts : str
        Interaction list (``id1 id2 ...`` per line).
    box : array of 2 or 3 lengths, optional
        Cell side lengths (required unless the sphere file has a ``# box:`` comment).
    dim : {None, 2, 3}, optional
        Dimension of the assembly (default: see the module docstring).
    sources : dict, optional
        Filled with ``{"kn": where, "kt": where}`` for the stiffnesses the files give.
    allow_overlaps : bool
        Read spheres that overlap as no packing does (see
        :func:`granbounds.exchange._common.check_overlaps`).

    Returns
    -------
    Assembly
    """
    path = os.fspath(path)
    tf = TextFile(path)
    marks = tf.first_of({"format": _FORMAT, "box": _BOX, "meta": _META, "pair": _PAIR})
    if "format" in marks:
        number, fm = marks["format"]
        names = [n.lower() for n in fm.group(1).split("_")]
        unique_names(names, path, number, "'#format'")
        missing = [n for n in ("x", "y", "r") if n not in names]
        if missing:
            raise AssemblyFileError(
                f"{path}: line {number}: '#format {fm.group(1)}' has no '{missing[0]}' column"
            )
        table = Table(Block(tf, 1), "sphere", n_columns=len(names), names=names)
    else:
        table = Table(Block(tf, 1), "sphere")
        if table.n_rows and table.data.shape[1] < 4:
            raise table.error(
                0, f"expected at least 4 columns (x y z r), got {table.data.shape[1]}"
            )
        names = ["x", "y", "z", "r"] + [f"extra{k}" for k in range(table.data.shape[1] - 4)]
        table.names = names
    col = {n: k for k, n in enumerate(names)}
    file_box = _file_box(marks, path) if box is None else None
    if box is None and file_box is None:
        raise AssemblyFileError(
            f"{path}: the periodic cell is unknown: give --box LX LY (LX LY LZ in 3D, "
            "O.cell.size) or add a '# box: LX LY' comment"
        )
    d = table.data
    r = d[:, col["r"]].copy()
    check_radii(r, table, "r")
    z = d[:, col["z"]].copy() if "z" in col else None
    box, x = choose_dimension(path, d[:, [col["x"], col["y"]]], z, r, file_box, None, box, dim)
    has_id = "id" in col
    ids = table.integers(col["id"], "id") if has_id else np.arange(len(d))
    lookup = index_of_ids(ids, table, "id")
    if contacts is None:
        raise AssemblyFileError(
            f"{path}: a sphere file holds no contacts; give the interaction list"
        )
    contacts = os.fspath(contacts)
    ctf = TextFile(contacts)
    cmarks = ctf.first_of({"pair": _PAIR})
    check_pair(path, _pair_of(marks), contacts, _pair_of(cmarks))
    ctable = Table(Block(ctf, 1), "interaction")
    if ctable.n_rows and ctable.data.shape[1] < 2:
        raise ctable.error(0, "an interaction line needs two body ids")
    if ctable.n_rows:
        pairs = np.stack([ctable.integers(0, "id1"), ctable.integers(1, "id2")], axis=1)
    else:
        pairs = np.zeros((0, 2), np.int64)
        warn(f"{contacts}: no interactions: the assembly has 0 contacts")
    if not has_id and len(pairs) and (pairs.min() < 0 or pairs.max() >= len(d)):
        k = int(np.argmax((pairs < 0).any(axis=1) | (pairs >= len(d)).any(axis=1)))
        bad = pairs[k][(pairs[k] < 0) | (pairs[k] >= len(d))][0]
        raise ctable.error(
            k,
            f"unknown body id {bad}: without an id column the spheres are bodies 0..."
            f"{len(d) - 1} in file order; if the scene has other bodies (walls) export the "
            "ids too, yade.export.textExt(FILE, format='id_x_y_z_r_matId')",
        )
    idx = lookup(pairs, ctable, "body id")
    names = _column_names(ctf)
    stiffness = _interaction_stiffness(ctable, names, sources)
    fn = None
    if names and "fn" in names:
        col = {n: k for k, n in enumerate(names) if k < ctable.data.shape[1]}
        fn = contact_force_column(ctable, col)
    meta = {"source": os.path.basename(path), "format": "yade"}
    if "meta" in marks:
        number, mm = marks["meta"]
        parsed = parse_meta(mm.group(1), path, number, "'# meta:'")
        meta = meta if parsed is None else parsed
    return build_assembly(
        path,
        box,
        x,
        r,
        idx,
        ctable,
        meta=meta,
        ids=ids,
        id_name="body ids" if has_id else "bodies {} and {} (0-based, in file order)",
        allow_overlaps=allow_overlaps,
        fn=fn,
        **stiffness,
    )


def _pair_of(marks):
    return marks["pair"][1].group(1) if "pair" in marks else None


def write_yade(assembly, path, contacts_path):
    """Write the sphere file (``#format x_y_z_r``, with ``# box:``) and the interaction list.

    The image shifts are not stored: reading back recovers them by minimum image.  Per-contact
    stiffnesses go to ``kn ks`` columns of the interaction list (scalars too, so that YADE
    users see them).  Both files carry the same ``# pair:`` id and change together
    (:func:`granbounds.core.files.atomic_write_files`).
    """
    a = assembly
    n = a.n_particles
    dim = a.dim
    z = float_text(a.x[:, 2]) if dim == 3 else np.full(n, "0")
    spheres = rows_text([float_text(a.x[:, 0]), float_text(a.x[:, 1]), z, float_text(a.r)])
    kn, kt = a.contact_stiffness()
    columns = [a.contacts[:, 0].astype(str), a.contacts[:, 1].astype(str)]
    columns += [float_text(kn), float_text(kt)]
    if a.fn is not None:
        columns.append(float_text(a.fn))
    body = rows_text(columns)
    pid = pair_id(spheres, body)
    head = (
        "#format x_y_z_r\n"
        f"# box: {' '.join(repr(float(v)) for v in np.ravel(a.box))}\n"
        f"# meta: {json.dumps(a.meta, sort_keys=True)}\n"
        f"# pair: {pid}\n"
    )
    names = "# id1 id2 kn ks fn" if a.fn is not None else "# id1 id2 kn ks"
    pairs = f"{names}\n# pair: {pid}\n" + body
    return write_pair(path, head + spheres, contacts_path, pairs)
