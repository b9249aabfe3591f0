"""LAMMPS data files (``read_data`` / ``write_data``), dump files and pair lists.

Data file (``.data``, ``.lmp``)
    A title line, then header lines (``N atoms``, ``M bonds``, ``xlo xhi``, ``ylo yhi``,
    ``zlo zhi``, ``xy xz yz``), then sections headed by a capitalised keyword line
    (``Atoms``, ``Bonds``, ``Masses``, ``Velocities``, ...).  The columns of the ``Atoms``
    section depend on the atom style, read from the comment after the keyword
    (``Atoms # sphere``, as ``write_data`` writes it) or passed as ``atom_style``:

    ============================  ==================================================
    ``sphere``                    ``atom-ID atom-type diameter density x y z``
    ``bpm/sphere``                ``atom-ID molecule-ID atom-type diameter density x y z``
    ``hybrid S1 S2 ...``          ``atom-ID atom-type x y z`` then the extra columns of
                                  each sub-style in order: sphere ``diameter density``,
                                  bond/angle/molecular ``molecule-ID``, charge ``q``,
                                  full ``molecule-ID q``, bpm/sphere ``molecule-ID
                                  diameter density``
    ============================  ==================================================

    Three optional integer image flags may end every atom line (ignored: positions are
    wrapped).  Without a style comment a 7- or 10-column section is read as ``sphere``.
    Radius is half the diameter; z is ignored (2D).  ``Bonds`` lines are ``bond-ID
    bond-type atom1 atom2``.  The cell is ``[xlo, xhi) x [ylo, yhi)``, periodic (the
    ``boundary`` command is not part of a data file); a tilted cell is refused.

Dump file (``.dump``)
    Snapshots of ``ITEM: TIMESTEP``, ``ITEM: NUMBER OF ATOMS``, ``ITEM: BOX BOUNDS pp pp pp``
    (three ``lo hi`` lines; x and y must be periodic, ``pp``) and ``ITEM: ATOMS <columns>``;
    the last snapshot is read.  Columns are found by name: ``id`` (else the row number from
    1), position ``x y`` or scaled ``xs ys`` (also unwrapped ``xu yu`` / ``xsu ysu``), and
    ``radius`` or ``diameter``.

Particles are numbered in the order of their atom ids (LAMMPS writes atoms in any order).
Contacts of a dump (or extra bonds of a data file) come from a second file, either a local
dump (``ITEM: NUMBER OF ENTRIES`` ... ``ITEM: ENTRIES c_1[1] c_1[2] ...``, last snapshot; the
atom ids are the columns named ``batom1 batom2`` or ``patom1 patom2`` or ``id1 id2``, else the
first two) or a plain pair list (``id1 id2 [more columns]`` per line, ``#`` comments).  Atom
ids always refer to the ``atom-ID`` / ``id`` of the particles.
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

#: extra Atoms columns of each sub-style of ``atom_style hybrid`` (after id type x y z)
HYBRID_COLUMNS = {
    "sphere": ("diameter", "density"),
    "bond": ("molecule",),
    "angle": ("molecule",),
    "molecular": ("molecule",),
    "charge": ("q",),
    "full": ("molecule", "q"),
    "bpm/sphere": ("molecule", "diameter", "density"),
    "atomic": (),
}

#: Atoms columns of the plain styles that carry a diameter
STYLE_COLUMNS = {
    "sphere": ("id", "type", "diameter", "density", "x", "y", "z"),
    "bpm/sphere": ("id", "molecule", "type", "diameter", "density", "x", "y", "z"),
}

_SECTION = re.compile(r"^[ \t]*([A-Z][A-Za-z]*(?:[ \t]+[A-Z][A-Za-z0-9]*)*)[ \t]*(#.*)?$", re.M)
_ITEM = re.compile(r"^[ \t]*ITEM:[ \t]*(.*?)[ \t]*$", re.M)


def _line_index(text):
    """Function from a character offset to its 0-based line index."""
    codes = np.frombuffer(text.encode("utf-32-le"), np.uint32)
    newlines = np.flatnonzero(codes == 10)
    return lambda offset: int(np.searchsorted(newlines, offset, side="right"))


def atom_columns(style, path, line):
    """Names of the Atoms columns of ``style`` (without image flags)."""
    words = style.split()
    if not words:
        raise AssemblyFileError(f"{path}: line {line}: empty atom style")
    if words[0] == "hybrid":
        cols = ["id", "type", "x", "y", "z"]
        for sub in words[1:]:
            if sub not in HYBRID_COLUMNS:
                raise AssemblyFileError(
                    f"{path}: line {line}: unsupported hybrid sub-style '{sub}' (known: "
                    f"{', '.join(HYBRID_COLUMNS)})"
                )
            cols += [c for c in HYBRID_COLUMNS[sub] if c not in cols]
    elif words[0] in STYLE_COLUMNS and len(words) == 1:
        cols = list(STYLE_COLUMNS[words[0]])
    else:
        raise AssemblyFileError(
            f"{path}: line {line}: unsupported atom style '{style}' (use sphere, bpm/sphere "
            "or hybrid with a sphere sub-style)"
        )
    if "diameter" not in cols:
        raise AssemblyFileError(
            f"{path}: line {line}: atom style '{style}' has no diameter column"
        )
    return cols


def _sections(text, path):
    """Header lines and ``{keyword: (comment, 1-based keyword line, body lines)}``."""
    lines = text.splitlines()
    line_of = _line_index(text)
    heads = [
        (line_of(m.start()), m.group(1).split(), (m.group(2) or "")[1:].strip())
        for m in _SECTION.finditer(text)
    ]
    heads = [h for h in heads if h[0] > 0]  # the first line is the title
    sections = {}
    for k, (i, words, comment) in enumerate(heads):
        end = heads[k + 1][0] if k + 1 < len(heads) else len(lines)
        name = " ".join(words)
        if name in sections:
            raise AssemblyFileError(f"{path}: line {i + 1}: second '{name}' section")
        sections[name] = (comment, i + 1, lines[i + 1 : end])
    header_end = heads[0][0] if heads else len(lines)
    return lines[1:header_end], sections


_HEADER = {
    "atoms": 1,
    "bonds": 1,
    "xlo xhi": 2,
    "ylo yhi": 2,
    "zlo zhi": 2,
    "xy xz yz": 3,
}


def _parse_header(header_lines, path):
    out = {}
    for i, raw in enumerate(header_lines):
        s = raw.split("#", 1)[0].strip()
        if not s:
            continue
        number = i + 2
        for key, n in _HEADER.items():
            kw = key.split()
            tokens = s.split()
            if tokens[-len(kw) :] == kw:
                try:
                    values = [float(t) for t in tokens[: -len(kw)]]
                    if len(values) != n:
                        raise ValueError
                except ValueError:
                    raise AssemblyFileError(
                        f"{path}: line {number}: '{s}' needs {n} number(s) before '{key}'"
                    ) from None
                out[key] = (values, number)
                break
    return out


def read_data(path, contacts=None, box=None, atom_style=None):
    """Read an assembly from a LAMMPS data file.

    Parameters
    ----------
    path : str
        The data file.
    contacts : str, optional
        A pair list or local dump with extra contacts (used when there is no ``Bonds``
        section, or added to it).
    box : (2,) array, optional
        Cell side lengths overriding ``xlo xhi`` / ``ylo yhi``.
    atom_style : str, optional
        Atom style when the ``Atoms`` line does not say (``"sphere"``, ``"hybrid sphere
        bond"``, ...).

    Returns
    -------
    Assembly

    Raises
    ------
    AssemblyFileError
        Missing header line or section, wrong column count, non-numeric or non-finite value,
        repeated or unknown atom id, diameter <= 0, inconsistent counts.
    """
    path = os.fspath(path)
    text = read_text(path)
    header_lines, sections = _sections(text, path)
    header = _parse_header(header_lines, path)
    if "Atoms" not in sections:
        raise AssemblyFileError(f"{path}: no 'Atoms' section")
    comment, number, body = sections["Atoms"]
    if atom_style is None and comment:
        atom_style = comment
    if atom_style is None:
        table = Table(path, body, number + 1, "atom")
        if table.data.shape[1] not in (7, 10):
            raise AssemblyFileError(
                f"{path}: line {number}: no atom style after 'Atoms' and "
                f"{table.data.shape[1]} columns; write e.g. 'Atoms # sphere' or "
                "'Atoms # hybrid sphere bond'"
            )
        names = list(STYLE_COLUMNS["sphere"])
    else:
        names = atom_columns(atom_style, path, number)
        table = Table(
            path, body, number + 1, "atom", n_columns=(len(names), len(names) + 3), names=names
        )
    names = names + ["ix", "iy", "iz"][: table.data.shape[1] - len(names)]
    table.names = names
    col = {n: i for i, n in enumerate(names)}
    n_atoms = header.get("atoms", ([None], None))[0][0]
    if n_atoms is not None and n_atoms != table.n_rows:
        raise AssemblyFileError(
            f"{path}: line {header['atoms'][1]}: header says {int(n_atoms)} atoms, the Atoms "
            f"section has {table.n_rows}"
        )
    ids = table.integers(col["id"], "atom-ID")
    r = 0.5 * table.data[:, col["diameter"]]
    check_radii(r, table, "diameter")
    origin, cell = _cell(header, path, box)
    x = table.data[:, [col["x"], col["y"]]] - origin
    lookup = index_of_ids(ids, table, "atom-ID")

    pairs, tables = [], []
    if "Bonds" in sections:
        _, bnumber, bbody = sections["Bonds"]
        bond_columns = ["bond-ID", "bond-type", "atom1", "atom2"]
        bonds = Table(path, bbody, bnumber + 1, "bond", n_columns=4, names=bond_columns)
        n_bonds = header.get("bonds", ([None], None))[0][0]
        if n_bonds is not None and n_bonds != bonds.n_rows:
            raise AssemblyFileError(
                f"{path}: line {header['bonds'][1]}: header says {int(n_bonds)} bonds, the "
                f"Bonds section has {bonds.n_rows}"
            )
        atoms = np.stack([bonds.integers(2, "atom1"), bonds.integers(3, "atom2")], axis=1)
        pairs.append(lookup(atoms, bonds, "atom id"))
        tables.append(bonds)
    elif header.get("bonds", ([0], None))[0][0]:
        raise AssemblyFileError(
            f"{path}: line {header['bonds'][1]}: header announces bonds but there is no "
            "'Bonds' section"
        )
    if contacts is not None:
        extra = read_pairs(contacts)
        pairs.append(lookup(extra.ids, extra.table, "atom id"))
        tables.append(extra.table)
    if not pairs:
        raise AssemblyFileError(
            f"{path}: no 'Bonds' section and no contacts file: the assembly has no contacts"
        )
    title = text.split("\n", 1)[0]
    return _assemble(path, cell, x, r, ids, pairs, tables, title, "lammps-data")


def _cell(header, path, box):
    lo = np.zeros(2)
    lengths = np.full(2, np.nan)
    for k, key in enumerate(("xlo xhi", "ylo yhi")):
        if key in header:
            (a, b), number = header[key]
            lo[k] = a
            lengths[k] = b - a
            if box is None and not b > a:
                raise AssemblyFileError(f"{path}: line {number}: '{key}' needs lo < hi")
        elif box is None:
            raise AssemblyFileError(
                f"{path}: no '{key}' line in the header and no box given: the cell is unknown"
            )
    if "xy xz yz" in header:
        (xy, _, _), number = header["xy xz yz"]
        if xy != 0.0:
            raise AssemblyFileError(
                f"{path}: line {number}: tilted (triclinic) cell, xy = {xy}; only rectangular "
                "cells are supported"
            )
    if box is not None:
        lengths = check_box(box, path, "given with --box")
    return lo, lengths


def _assemble(path, cell, x, r, ids, pairs, tables, title, fmt):
    """Particles in the order of their atom ids (LAMMPS writes them in any order)."""
    perm = np.argsort(ids, kind="stable")
    rank = np.empty_like(perm)
    rank[perm] = np.arange(len(perm))
    x, r = x[perm], r[perm]
    contacts = rank[np.concatenate(pairs)]
    table = tables[0] if len(tables) == 1 else _Concatenated(tables)
    meta = {"source": os.path.basename(path), "format": fmt}
    found = re.search(r"granbounds meta: (\{.*\})\s*$", title)
    if found:
        parsed = parse_meta(found.group(1), path, 1, "the granbounds meta of the title")
        meta = meta if parsed is None else parsed
    return build_assembly(path, cell, x, r, contacts, table, meta=meta)


class _Concatenated:
    """Rows of several tables in a row, for messages naming the right file and line."""

    def __init__(self, tables):
        self.tables = tables
        self.what = tables[0].what
        self.offsets = np.cumsum([0] + [t.n_rows for t in tables])

    def error(self, row, message):
        k = int(np.searchsorted(self.offsets, row, side="right") - 1)
        return self.tables[k].error(row - int(self.offsets[k]), message)


# -- dump files ---------------------------------------------------------------------------------


def _items(text):
    """[(name, 0-based line index)] of every ``ITEM:`` line."""
    line_of = _line_index(text)
    return [(m.group(1), line_of(m.start())) for m in _ITEM.finditer(text)]


def _last_snapshot(items, path, kinds):
    starts = [k for k, (name, _) in enumerate(items) if name.startswith("TIMESTEP")]
    if not starts:
        raise AssemblyFileError(f"{path}: no 'ITEM: TIMESTEP' line: not a LAMMPS dump file")
    snap = items[starts[-1] :]
    found = {}
    for k, (name, i) in enumerate(snap):
        for kind in kinds:
            if name.startswith(kind):
                end = snap[k + 1][1] if k + 1 < len(snap) else None
                found[kind] = (name[len(kind) :].split(), i, end)
    for kind in kinds:
        if kind not in found:
            raise AssemblyFileError(
                f"{path}: the last snapshot (line {snap[0][1] + 1}) has no 'ITEM: {kind}'"
            )
    return found


def _dump_count(found, kind, lines, path):
    _, i, _ = found[kind]
    if i + 1 >= len(lines):
        raise AssemblyFileError(f"{path}: line {i + 1}: 'ITEM: {kind}' without a value")
    try:
        return int(lines[i + 1].split()[0]), i + 2
    except (ValueError, IndexError):
        raise AssemblyFileError(
            f"{path}: line {i + 2}: expected the number of {kind.split()[-1].lower()}, got "
            f"{lines[i + 1].strip()!r}"
        ) from None


def _dump_box(found, lines, path):
    flags, i, _ = found["BOX BOUNDS"]
    tilted = flags[:3] == ["xy", "xz", "yz"]
    bounds_flags = flags[3:] if tilted else flags
    for k, axis in enumerate("xy"):
        if k < len(bounds_flags) and bounds_flags[k] != "pp":
            raise AssemblyFileError(
                f"{path}: line {i + 1}: the cell is not periodic in {axis} (boundary "
                f"'{bounds_flags[k]}', expected 'pp')"
            )
    table = Table(path, lines[i + 1 : i + 4], i + 2, "box bounds", n_columns=3 if tilted else 2)
    if table.n_rows < 2:
        raise AssemblyFileError(f"{path}: line {i + 1}: 'ITEM: BOX BOUNDS' needs lo hi lines")
    lo, hi = table.data[:2, 0], table.data[:2, 1]
    if tilted:
        if table.data[0, 2] != 0.0:
            raise table.error(0, "tilted (triclinic) cell; only rectangular cells are supported")
    bad = ~(hi > lo)
    if bad.any():
        raise table.error(int(np.argmax(bad)), "box bounds need lo < hi")
    return lo, hi - lo


def read_dump(path, contacts=None, box=None):
    """Read an assembly from the last snapshot of a LAMMPS dump file.

    Parameters
    ----------
    path : str
    contacts : str
        Pair list or local dump of the contacts (atom ids of the dump's ``id`` column).
    box : (2,) array, optional
        Cell side lengths overriding the dump's box bounds.

    Returns
    -------
    Assembly
    """
    path = os.fspath(path)
    text = read_text(path)
    lines = text.splitlines()
    found = _last_snapshot(_items(text), path, ("NUMBER OF ATOMS", "BOX BOUNDS", "ATOMS"))
    n_atoms, _ = _dump_count(found, "NUMBER OF ATOMS", lines, path)
    origin, cell = _dump_box(found, lines, path)
    if box is not None:
        cell = check_box(box, path, "given with --box")
    names, i, end = found["ATOMS"]
    unique_names(names, path, i + 1, "'ITEM: ATOMS'")
    col = {n: k for k, n in enumerate(names)}
    table = Table(path, lines[i + 1 : end], i + 2, "atom", n_columns=len(names), names=names)
    if table.n_rows != n_atoms:
        raise AssemblyFileError(
            f"{path}: line {found['NUMBER OF ATOMS'][1] + 2}: NUMBER OF ATOMS is {n_atoms}, "
            f"the ATOMS item has {table.n_rows} lines"
        )
    d = table.data
    x = None
    for xn, yn, scaled in (
        ("x", "y", False),
        ("xu", "yu", False),
        ("xs", "ys", True),
        ("xsu", "ysu", True),
    ):
        if xn in col and yn in col:
            x = d[:, [col[xn], col[yn]]]
            x = x * cell if scaled else x - origin
            break
    if x is None:
        raise AssemblyFileError(
            f"{path}: line {i + 1}: no position columns (x y, xs ys, xu yu or xsu ysu) in "
            f"'ITEM: ATOMS {' '.join(names)}'"
        )
    if "radius" in col:
        r = d[:, col["radius"]].copy()
        check_radii(r, table, "radius")
    elif "diameter" in col:
        r = 0.5 * d[:, col["diameter"]]
        check_radii(r, table, "diameter")
    else:
        raise AssemblyFileError(
            f"{path}: line {i + 1}: no 'radius' or 'diameter' column in 'ITEM: ATOMS "
            f"{' '.join(names)}'"
        )
    ids = table.integers(col["id"], "id") if "id" in col else np.arange(1, len(d) + 1)
    lookup = index_of_ids(ids, table, "id")
    if contacts is None:
        raise AssemblyFileError(
            f"{path}: a dump file holds no contacts; give a pair list or local dump of them"
        )
    pairs = read_pairs(contacts)
    idx = lookup(pairs.ids, pairs.table, "atom id")
    return _assemble(path, cell, x, r, ids, [idx], [pairs.table], "", "lammps-dump")


class Pairs:
    """Atom ids of contacts read from a pair list or local dump, with their table."""

    def __init__(self, ids, table):
        self.ids = ids
        self.table = table


#: column-name pairs taken as the two atom ids of a local dump, in order of preference
ID_COLUMNS = (("batom1", "batom2"), ("patom1", "patom2"), ("id1", "id2"))


def read_pairs(path):
    """Contact atom ids from a local dump (``ITEM: ENTRIES``) or a plain pair list."""
    path = os.fspath(path)
    text = read_text(path)
    lines = text.splitlines()
    items = _items(text)
    if items:
        found = _last_snapshot(items, path, ("NUMBER OF ENTRIES", "ENTRIES"))
        n, _ = _dump_count(found, "NUMBER OF ENTRIES", lines, path)
        names, i, end = found["ENTRIES"]
        unique_names(names, path, i + 1, "'ITEM: ENTRIES'")
        if len(names) < 2:
            raise AssemblyFileError(
                f"{path}: line {i + 1}: 'ITEM: ENTRIES' needs at least two columns (atom ids)"
            )
        table = Table(
            path, lines[i + 1 : end], i + 2, "contact", n_columns=len(names), names=names
        )
        if table.n_rows != n:
            raise AssemblyFileError(
                f"{path}: line {found['NUMBER OF ENTRIES'][1] + 2}: NUMBER OF ENTRIES is {n}, "
                f"the ENTRIES item has {table.n_rows} lines"
            )
        a, b = 0, 1
        for first, second in ID_COLUMNS:
            if first in names and second in names:
                a, b = names.index(first), names.index(second)
                break
    else:
        table = Table(path, lines, 1, "contact")
        if table.n_rows and table.data.shape[1] < 2:
            raise table.error(0, "a pair line needs two atom ids")
        a, b = 0, 1
    if table.n_rows == 0:
        return Pairs(np.zeros((0, 2), np.int64), table)
    ids = np.stack([table.integers(a, "atom id"), table.integers(b, "atom id")], axis=1)
    return Pairs(ids, table)


# -- writers ------------------------------------------------------------------------------------


def _title(assembly):
    return "LAMMPS data file from granbounds; granbounds meta: " + json.dumps(
        assembly.meta, sort_keys=True
    )


def write_data(assembly, path, atom_style="hybrid sphere bond"):
    """Write ``assembly`` as a LAMMPS data file with a ``Bonds`` section.

    ``atom_style`` is ``"hybrid sphere bond"`` (columns ``id type x y z diameter density
    molecule``) or ``"bpm/sphere"``; atom ids are particle index + 1, the cell is
    ``[0, Lx) x [0, Ly)`` and ``zlo zhi`` straddle 0 by the largest radius.  The image
    shifts are not stored (LAMMPS has none per bond): reading back recovers them by
    minimum image.
    """
    n, m = assembly.n_particles, assembly.n_contacts
    ids = np.arange(1, n + 1).astype(str)
    ones = np.full(n, "1")
    xs, ys = float_text(assembly.x[:, 0]), float_text(assembly.x[:, 1])
    zero = np.full(n, "0")
    diameter = float_text(2.0 * assembly.r)
    if atom_style == "hybrid sphere bond":
        atoms = rows_text([ids, ones, xs, ys, zero, diameter, ones, ones])
    elif atom_style == "bpm/sphere":
        atoms = rows_text([ids, ones, ones, diameter, ones, xs, ys, zero])
    else:
        raise ValueError(
            f"atom_style must be 'hybrid sphere bond' or 'bpm/sphere', got {atom_style!r}"
        )
    bond_ids = np.arange(1, m + 1).astype(str)
    bonds = rows_text(
        [
            bond_ids,
            np.full(m, "1"),
            (assembly.contacts[:, 0] + 1).astype(str),
            (assembly.contacts[:, 1] + 1).astype(str),
        ]
    )
    zr = float(assembly.r.max()) if n else 0.5
    text = (
        f"{_title(assembly)}\n\n{n} atoms\n1 atom types\n{m} bonds\n1 bond types\n\n"
        f"0 {float(assembly.box[0])!r} xlo xhi\n0 {float(assembly.box[1])!r} ylo yhi\n"
        f"{-zr!r} {zr!r} zlo zhi\n\nAtoms # {atom_style}\n\n{atoms}\nBonds\n\n{bonds}"
    )
    atomic_write_text(path, text)
    return [os.fspath(path)]


def write_dump(assembly, path, contacts_path):
    """Write a one-snapshot dump (``id type x y z radius``) and a local dump of the contacts.

    The contacts go to ``contacts_path`` as ``ITEM: ENTRIES batom1 batom2``.
    """
    n, m = assembly.n_particles, assembly.n_contacts
    atoms = rows_text(
        [
            np.arange(1, n + 1).astype(str),
            np.full(n, "1"),
            float_text(assembly.x[:, 0]),
            float_text(assembly.x[:, 1]),
            np.full(n, "0"),
            float_text(assembly.r),
        ]
    )
    zr = float(assembly.r.max()) if n else 0.5
    box = f"0 {float(assembly.box[0])!r}\n0 {float(assembly.box[1])!r}\n{-zr!r} {zr!r}\n"
    text = (
        f"ITEM: TIMESTEP\n0\nITEM: NUMBER OF ATOMS\n{n}\nITEM: BOX BOUNDS pp pp pp\n{box}"
        f"ITEM: ATOMS id type x y z radius\n{atoms}"
    )
    pairs = rows_text(
        [(assembly.contacts[:, 0] + 1).astype(str), (assembly.contacts[:, 1] + 1).astype(str)]
    )
    local = (
        f"ITEM: TIMESTEP\n0\nITEM: NUMBER OF ENTRIES\n{m}\nITEM: BOX BOUNDS pp pp pp\n{box}"
        f"ITEM: ENTRIES batom1 batom2\n{pairs}"
    )
    atomic_write_text(path, text)
    atomic_write_text(contacts_path, local)
    return [os.fspath(path), os.fspath(contacts_path)]
