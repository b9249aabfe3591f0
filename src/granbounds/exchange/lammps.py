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
    ``write_data`` of ``atom_style hybrid sphere bond`` writes only ``Atoms # hybrid``: the
    sub-styles are then taken from an ``atom_style hybrid ...`` comment in the title or
    header, else the reader asks for them (``atom_style="hybrid sphere bond"``, CLI
    ``--atom-style``).  Radius is half the diameter.  ``Bonds`` lines are ``bond-ID
    bond-type atom1 atom2``.  The cell is ``[xlo, xhi) x [ylo, yhi) [x [zlo, zhi)]``,
    periodic (the ``boundary`` command is not part of a data file); a tilted cell is
    refused.  The assembly is 3D when asked for (``dim=3``) or when the
    atoms clearly fill a 3D region, else 2D (z dropped, with a warning when it varies):
    see :func:`granbounds.exchange._common.choose_dimension`.

    ``Bond Coeffs`` give the contact stiffness of each bond type when their style is named
    (``Bond Coeffs # harmonic``, as ``write_data`` writes it; ``hybrid`` lines name their
    sub-style):

    ==================  ======================================  ===========================
    ``harmonic``        ``K r0``, E = K (r - r0)^2              kn = 2 K
    ``bpm/spring``      ``k epsilon_c gamma``, F = k (r - r0)   kn = k (without
                                                                ``normalize yes``)
    ``bpm/rotational``  ``k_r k_s k_t k_b ...``                 kn = k_r, kt = k_s
    ==================  ======================================  ===========================

    Other styles are reported and ignored.  Without a file kt, kt = 0.5 kn.

Dump file (``.dump``)
    Snapshots of ``ITEM: TIMESTEP``, ``ITEM: NUMBER OF ATOMS``, ``ITEM: BOX BOUNDS pp pp pp``
    (three ``lo hi`` lines; x and y must be periodic, ``pp``) and ``ITEM: ATOMS <columns>``;
    the last snapshot is read.  Columns are found by name: ``id`` (else the row number from
    1), position ``x y`` or scaled ``xs ys`` (also unwrapped ``xu yu`` / ``xsu ysu``), and
    ``radius`` or ``diameter``; ``z`` (``zs``, ``zu``, ``zsu``) when present, for 3D.

Particles are numbered in the order of their atom ids (LAMMPS writes atoms in any order).
Contacts of a dump (or extra bonds of a data file) come from a second file, either a local
dump (``ITEM: NUMBER OF ENTRIES`` ... ``ITEM: ENTRIES c_1[1] c_1[2] ...``, last snapshot; the
atom ids are the columns named ``batom1 batom2`` or ``patom1 patom2`` or ``id1 id2``, else the
first two) or a plain pair list (``id1 id2 [more columns]`` per line, ``#`` comments).  Atom
ids always refer to the ``atom-ID`` / ``id`` of the particles.  A contacts file without
entries gives an assembly without contacts and an
:class:`~granbounds.errors.AssemblyWarning`.
"""

from __future__ import annotations

import json
import os
import re

import numpy as np

from ..core.files import atomic_write_text
from ..errors import AssemblyFileError
from ._common import (
    Table,
    build_assembly,
    check_radii,
    choose_dimension,
    collapse,
    float_text,
    index_of_ids,
    parse_meta,
    read_text,
    rows_text,
    unique_names,
    warn,
    write_pair,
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

_STYLE_COMMENT = re.compile(r"atom_style[ \t]+(hybrid(?:[ \t]+[a-z/]+)+|[a-z/]+)", re.I)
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
    if words == ["hybrid"]:
        raise AssemblyFileError(
            f"{path}: line {line}: 'Atoms # hybrid' does not say which sub-styles (so which "
            "columns): give the atom style, e.g. --atom-style 'hybrid sphere bond'"
        )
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
            f"{path}: line {line}: atom style '{style}' has no diameter column (give the "
            "style with its sphere sub-style, e.g. --atom-style 'hybrid sphere bond')"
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


def _style_from_header(title, header_lines):
    """``atom_style ...`` named in a comment of the title or header (None if none)."""
    for line in [title, *header_lines]:
        m = _STYLE_COMMENT.search(line)
        if m:
            return " ".join(m.group(1).split()).lower()
    return None


def read_data(path, contacts=None, box=None, atom_style=None, dim=None, sources=None):
    """Read an assembly from a LAMMPS data file.

    Parameters
    ----------
    path : str
        The data file.
    contacts : str, optional
        A pair list or local dump with extra contacts (used when there is no ``Bonds``
        section, or added to it).
    box : array of 2 or 3 lengths, optional
        Cell side lengths overriding ``xlo xhi`` / ``ylo yhi`` [/ ``zlo zhi``].
    atom_style : str, optional
        Atom style when the ``Atoms`` line does not say (``"sphere"``, ``"hybrid sphere
        bond"``, ...).
    dim : {None, 2, 3}, optional
        Dimension (default: see the module docstring).
    sources : dict, optional
        Filled with ``{"kn": where, "kt": where}`` for the stiffnesses the file gives.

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
    title = text.split("\n", 1)[0]
    if atom_style is None and comment:
        atom_style = comment
        if comment.split() == ["hybrid"]:
            atom_style = _style_from_header(title, header_lines) or comment
    if atom_style is None:
        table = Table(path, body, number + 1, "atom")
        if table.data.shape[1] not in (7, 10):
            raise AssemblyFileError(
                f"{path}: line {number}: no atom style after 'Atoms' and "
                f"{table.data.shape[1]} columns; write e.g. 'Atoms # sphere' or "
                "'Atoms # hybrid sphere bond', or give --atom-style"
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
            f"{path}: line {header['atoms'][1]}: header says {n_atoms:g} atoms, the Atoms "
            f"section has {table.n_rows}"
        )
    ids = table.integers(col["id"], "atom-ID")
    r = 0.5 * table.data[:, col["diameter"]]
    check_radii(r, table, "diameter")
    origin, cell = _cell(header, path, box)
    xyz = table.data[:, [col["x"], col["y"], col["z"]]] - origin
    box, x = choose_dimension(path, xyz[:, :2], xyz[:, 2], r, cell, None, box, dim)
    lookup = index_of_ids(ids, table, "atom-ID")

    pairs, tables, kn, kt = [], [], [], []
    if "Bonds" in sections:
        _, bnumber, bbody = sections["Bonds"]
        bond_columns = ["bond-ID", "bond-type", "atom1", "atom2"]
        bonds = Table(path, bbody, bnumber + 1, "bond", n_columns=4, names=bond_columns)
        n_bonds = header.get("bonds", ([None], None))[0][0]
        if n_bonds is not None and n_bonds != bonds.n_rows:
            raise AssemblyFileError(
                f"{path}: line {header['bonds'][1]}: header says {n_bonds:g} bonds, the "
                f"Bonds section has {bonds.n_rows}"
            )
        atoms = np.stack([bonds.integers(2, "atom1"), bonds.integers(3, "atom2")], axis=1)
        pairs.append(lookup(atoms, bonds, "atom id"))
        tables.append(bonds)
        coeffs = _bond_stiffness(path, sections.get("Bond Coeffs"))
        if coeffs is not None:
            types, kn_type, kt_type, where = coeffs
            btype = bonds.integers(1, "bond-type")
            pos = np.searchsorted(types, btype)
            pos_c = np.minimum(pos, len(types) - 1)
            missing = types[pos_c] != btype
            if missing.any():
                k = int(np.argmax(missing))
                raise bonds.error(k, f"bond type {btype[k]} has no line in 'Bond Coeffs'")
            kn.append(kn_type[pos_c])
            kt.append(None if kt_type is None else kt_type[pos_c])
            if sources is not None:
                sources["kn"] = where[0]
                if where[1]:
                    sources["kt"] = where[1]
    elif header.get("bonds", ([0], None))[0][0]:
        raise AssemblyFileError(
            f"{path}: line {header['bonds'][1]}: header announces bonds but there is no "
            "'Bonds' section"
        )
    if contacts is not None:
        extra = read_pairs(contacts)
        pairs.append(lookup(extra.ids, extra.table, "atom id"))
        tables.append(extra.table)
        if kn:  # contacts added to bonds with known stiffness: refuse to guess theirs
            raise AssemblyFileError(
                f"{contacts}: extra contacts for a data file whose Bond Coeffs give the "
                "bonds' stiffness: their stiffness is unknown (add them as bonds instead)"
            )
    if not pairs:
        raise AssemblyFileError(
            f"{path}: no 'Bonds' section and no contacts file: the assembly has no contacts"
        )
    stiffness = {}
    if kn:
        stiffness["kn"] = collapse(kn[0])
        stiffness["kt"] = collapse(0.5 * kn[0] if kt[0] is None else kt[0])
        if kt[0] is None and sources is not None:
            sources["kt"] = "default (lambda = 0.5 of the file's kn)"
    return _assemble(path, box, x, r, ids, pairs, tables, title, "lammps-data", stiffness)


#: Bond Coeffs columns -> (kn, kt) of each bond style read
BOND_STYLES = {
    "harmonic": (lambda c: 2.0 * c[:, 0], None, 2, "kn = 2K"),
    "bpm/spring": (lambda c: c[:, 0], None, 1, "kn = k"),
    "bpm/rotational": (lambda c: c[:, 0], lambda c: c[:, 1], 2, "kn = k_r, kt = k_s"),
}


def _bond_stiffness(path, section):
    """Per-type stiffness from a ``Bond Coeffs`` section, or None (with a warning)."""
    if section is None:
        return None
    comment, number, body = section
    style = comment.split()[0].lower() if comment.split() else None
    if style is None:
        warn(
            f"{path}: line {number}: 'Bond Coeffs' without a style comment (e.g. 'Bond "
            "Coeffs # harmonic'): the bond stiffness is not read"
        )
        return None
    rows = [(i, line.split("#", 1)[0].split()) for i, line in enumerate(body)]
    rows = [(i, t) for i, t in rows if t]
    if style == "hybrid":  # one sub-style per line: 'type style coeffs...'
        styles = {t[1].lower() for _, t in rows if len(t) > 1}
    else:
        styles = {style}
    unknown = sorted(styles - set(BOND_STYLES))
    if unknown:
        warn(
            f"{path}: line {number}: bond style '{unknown[0]}' is not read (known: "
            f"{', '.join(BOND_STYLES)}): the bond stiffness is not taken from the file"
        )
        return None
    n = len(rows)
    types = np.zeros(n, np.int64)
    kn, kt = np.zeros(n), np.full(n, np.nan)
    has_kt = True
    for k, (i, tokens) in enumerate(rows):  # one line per bond type, not per bond
        line = number + 1 + i
        sub = tokens[1].lower() if style == "hybrid" else style
        values = tokens[2:] if style == "hybrid" else tokens[1:]
        get_kn, get_kt, need, _ = BOND_STYLES[sub]
        try:
            types[k] = int(tokens[0])
            c = np.array([float(v) for v in values], float)[None, :]
        except ValueError:
            raise AssemblyFileError(
                f"{path}: line {line}: cannot read the bond coefficients {' '.join(tokens)!r}"
            ) from None
        if c.shape[1] < need or not np.isfinite(c).all():
            raise AssemblyFileError(
                f"{path}: line {line}: bond style {sub} needs {need} finite coefficients, got "
                f"{' '.join(values)!r}"
            )
        kn[k] = get_kn(c)[0]
        if get_kt is None:
            has_kt = False
        else:
            kt[k] = get_kt(c)[0]
        if not kn[k] > 0 or (get_kt is not None and kt[k] < 0):
            raise AssemblyFileError(
                f"{path}: line {line}: bond type {types[k]} gives kn = {kn[k]:g}"
                + ("" if get_kt is None else f", kt = {kt[k]:g}")
                + ": kn must be > 0 and kt >= 0"
            )
    order = np.argsort(types)
    rule = "; ".join(BOND_STYLES[s][3] for s in sorted(styles))
    where = f"file (Bond Coeffs, {'/'.join(sorted(styles))}: {rule})"
    return (
        types[order],
        kn[order],
        kt[order] if has_kt else None,
        (where, where if has_kt else None),
    )


def _cell(header, path, box):
    """Origin (3,) and lengths of the cell: 2 or 3 of them (z when ``zlo zhi`` is given)."""
    lo = np.zeros(3)
    lengths = np.full(3, np.nan)
    for k, key in enumerate(("xlo xhi", "ylo yhi", "zlo zhi")):
        if key in header:
            (a, b), number = header[key]
            lo[k] = a
            lengths[k] = b - a
            if box is None and not b > a:
                raise AssemblyFileError(f"{path}: line {number}: '{key}' needs lo < hi")
        elif box is None and k < 2:
            raise AssemblyFileError(
                f"{path}: no '{key}' line in the header and no box given: the cell is unknown"
            )
    if "xy xz yz" in header:
        (xy, xz, yz), number = header["xy xz yz"]
        if xy != 0.0 or xz != 0.0 or yz != 0.0:
            raise AssemblyFileError(
                f"{path}: line {number}: tilted (triclinic) cell, xy xz yz = {xy} {xz} {yz}; "
                "only rectangular cells are supported"
            )
    if box is not None:
        return lo, None
    return lo, lengths if np.isfinite(lengths[2]) else lengths[:2]


def _assemble(path, cell, x, r, ids, pairs, tables, title, fmt, stiffness=None):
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
    return build_assembly(path, cell, x, r, contacts, table, meta=meta, **(stiffness or {}))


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
    """Origin (3,) and lengths of a dump's box: 3 when the third ``lo hi`` line is there."""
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
    k = min(table.n_rows, 3)
    lo, hi = table.data[:k, 0], table.data[:k, 1]
    if tilted:
        if (table.data[:k, 2] != 0.0).any():
            raise table.error(0, "tilted (triclinic) cell; only rectangular cells are supported")
    bad = ~(hi > lo)
    if bad.any():
        raise table.error(int(np.argmax(bad)), "box bounds need lo < hi")
    z_periodic = len(bounds_flags) < 3 or bounds_flags[2] == "pp"
    if k == 3 and not z_periodic:
        k = 2  # a 2D cell in a slab: z is not a cell direction
    origin = np.zeros(3)
    origin[: len(lo)] = lo
    return origin, (hi - lo)[:k]


def read_dump(path, contacts=None, box=None, dim=None, sources=None):
    """Read an assembly from the last snapshot of a LAMMPS dump file.

    Parameters
    ----------
    path : str
    contacts : str
        Pair list or local dump of the contacts (atom ids of the dump's ``id`` column).
    box : array of 2 or 3 lengths, optional
        Cell side lengths overriding the dump's box bounds.
    dim : {None, 2, 3}, optional
        Dimension (default: see the module docstring).
    sources : dict, optional
        Unused (a dump holds no stiffness); for a uniform reader signature.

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
    x = z = None
    for xn, yn, zn, scaled in (
        ("x", "y", "z", False),
        ("xu", "yu", "zu", False),
        ("xs", "ys", "zs", True),
        ("xsu", "ysu", "zsu", True),
    ):
        if xn in col and yn in col:
            x = d[:, [col[xn], col[yn]]]
            x = x * cell[:2] if scaled else x - origin[:2]
            if zn in col:
                z = d[:, col[zn]]
                if scaled:
                    z = z * cell[2] if len(cell) == 3 else None
                else:
                    z = z - origin[2]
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
    box, x = choose_dimension(path, x, z, r, cell, None, box, dim)
    ids = table.integers(col["id"], "id") if "id" in col else np.arange(1, len(d) + 1)
    lookup = index_of_ids(ids, table, "id")
    if contacts is None:
        raise AssemblyFileError(
            f"{path}: a dump file holds no contacts; give a pair list or local dump of them"
        )
    pairs = read_pairs(contacts)
    idx = lookup(pairs.ids, pairs.table, "atom id")
    return _assemble(path, box, x, r, ids, [idx], [pairs.table], "", "lammps-dump")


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
        warn(f"{path}: no entries: the assembly has 0 contacts")
        return Pairs(np.zeros((0, 2), np.int64), table)
    ids = np.stack([table.integers(a, "atom id"), table.integers(b, "atom id")], axis=1)
    return Pairs(ids, table)


# -- writers ------------------------------------------------------------------------------------


def _title(assembly):
    return "LAMMPS data file from granbounds; granbounds meta: " + json.dumps(
        assembly.meta, sort_keys=True
    )


def _z_text(assembly):
    """z column text and the ``zlo zhi`` of the cell: the box in 3D, a slab around 0 in 2D."""
    n = assembly.n_particles
    if len(assembly.box) == 3:
        return float_text(assembly.x[:, 2]), (0.0, float(assembly.box[2]))
    zr = float(assembly.r.max()) if n else 0.5
    return np.full(n, "0"), (-zr, zr)


def write_data(assembly, path, atom_style="hybrid sphere bond"):
    """Write ``assembly`` as a LAMMPS data file with a ``Bonds`` section.

    ``atom_style`` is ``"hybrid sphere bond"`` (columns ``id type x y z diameter density
    molecule``) or ``"bpm/sphere"``; atom ids are particle index + 1, the cell is
    ``[0, Lx) x [0, Ly)`` and in 2D ``zlo zhi`` straddle 0 by the largest radius (in 3D
    ``[0, Lz)``).  The image shifts are not stored (LAMMPS has none per bond): reading back
    recovers them by minimum image.
    """
    n, m = assembly.n_particles, assembly.n_contacts
    ids = np.arange(1, n + 1).astype(str)
    ones = np.full(n, "1")
    xs, ys = float_text(assembly.x[:, 0]), float_text(assembly.x[:, 1])
    zs, (zlo, zhi) = _z_text(assembly)
    diameter = float_text(2.0 * assembly.r)
    if atom_style == "hybrid sphere bond":
        atoms = rows_text([ids, ones, xs, ys, zs, diameter, ones, ones])
    elif atom_style == "bpm/sphere":
        atoms = rows_text([ids, ones, ones, diameter, ones, xs, ys, zs])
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
    text = (
        f"{_title(assembly)}\n\n{n} atoms\n1 atom types\n{m} bonds\n1 bond types\n\n"
        f"0 {float(assembly.box[0])!r} xlo xhi\n0 {float(assembly.box[1])!r} ylo yhi\n"
        f"{zlo!r} {zhi!r} zlo zhi\n\nAtoms # {atom_style}\n\n{atoms}\nBonds\n\n{bonds}"
    )
    atomic_write_text(path, text)
    return [os.fspath(path)]


def write_dump(assembly, path, contacts_path):
    """Write a one-snapshot dump (``id type x y z radius``) and a local dump of the contacts.

    The contacts go to ``contacts_path`` as ``ITEM: ENTRIES batom1 batom2``; the two files
    are replaced together (:func:`granbounds.core.files.atomic_write_files`; a dump has no
    comment lines, so no pair id).
    """
    n, m = assembly.n_particles, assembly.n_contacts
    zs, (zlo, zhi) = _z_text(assembly)
    atoms = rows_text(
        [
            np.arange(1, n + 1).astype(str),
            np.full(n, "1"),
            float_text(assembly.x[:, 0]),
            float_text(assembly.x[:, 1]),
            zs,
            float_text(assembly.r),
        ]
    )
    box = f"0 {float(assembly.box[0])!r}\n0 {float(assembly.box[1])!r}\n{zlo!r} {zhi!r}\n"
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
    return write_pair(path, text, contacts_path, local)
