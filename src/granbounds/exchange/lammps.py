"""LAMMPS data files (``read_data`` / ``write_data``).

A data file is a title line, then header lines (``N atoms``, ``M bonds``, ``xlo xhi``,
``ylo yhi``, ``zlo zhi``, ``xy xz yz``), then sections headed by a capitalised keyword line
(``Atoms``, ``Bonds``, ``Bond Coeffs``, ``Masses``, ``Velocities``, ...).  Dump files and
pair lists are read by :mod:`.dump`.

Atom styles
    The columns of the ``Atoms`` section depend on the atom style, read from the comment
    after the keyword (``Atoms # sphere``, as ``write_data`` writes it) or passed as
    ``atom_style`` (CLI ``--atom-style``):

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
    wrapped).  A given ``atom_style`` that contradicts the file's own ``Atoms # STYLE``
    comment is refused: LAMMPS wrote the comment from the style it ran with, and reading
    the columns of another style would give wrong radii without any error.

    LAMMPS 22Jul2025 ``write_data`` of an ``atom_style hybrid`` writes ``Atoms # hybrid``
    without the sub-styles.  They are then taken from an ``atom_style hybrid ...`` comment
    in the title or header, else inferred from the columns
    (:func:`._lammps_styles.infer_hybrid`): every common combination of a sphere sub-style
    and a molecular one (:data:`._lammps_styles.HYBRID_GUESSES`; ``charge`` alone holds no
    bonds, so it is not among them) whose column count fits and whose integer
    columns (molecule-ID, image flags) hold whole numbers and whose diameter and density
    are > 0 is a candidate; x y z are the same columns in all of them, so when every
    candidate reads the same diameters the assembly is the same and the inferred style is
    reported (:class:`~granbounds.errors.AssemblyWarning`), else the file is refused with
    the candidates.  Without any style comment a 7- or 10-column section is read as
    ``sphere``.

    Radius is half the diameter.  ``Bonds`` lines are ``bond-ID bond-type atom1 atom2``.
    The cell is ``[xlo, xhi) x [ylo, yhi) [x [zlo, zhi)]``, periodic (the ``boundary``
    command is not part of a data file); a tilted cell is refused.  The assembly is 3D when
    asked for (``dim=3``) or when the atoms clearly fill a 3D region, else 2D (z dropped,
    with a warning when it varies): see
    :func:`granbounds.exchange._common.choose_dimension`.

Bond Coeffs
    give the contact stiffness of each bond type when their style is named (``Bond Coeffs
    # harmonic``, as ``write_data`` writes it; ``hybrid`` lines name their sub-style):

    ==================  ======================================  ===========================
    ``harmonic``        ``K r0``, E = K (r - r0)^2              kn = 2 K
    ``bpm/spring``      ``k epsilon_c gamma``, F = k (r - r0)   kn = k (without
                                                                ``normalize yes``)
    ``bpm/rotational``  ``k_r k_s k_t k_b ...``                 kn = k_r, kt = k_s
    ==================  ======================================  ===========================

    Other styles are reported and ignored.  ``harmonic`` and ``bpm/spring`` are central
    springs: the file gives no kt, and kt = 0.5 kn unless the caller gives one; a warning
    says so, with what kt = 0 (the network LAMMPS simulates) means by Maxwell's count.  A
    bond type with two lines is refused with both line numbers (LAMMPS stops there too).
    Bonds of several types without a ``Bond Coeffs`` section (LAMMPS's ``write_data`` of a
    bpm bond style) are read with a warning: every bond then gets the same stiffness.

Writing
    :func:`write_data` writes ``Atoms # bpm/sphere`` and the stiffness as ``Bond Coeffs #
    bpm/rotational``, a LAMMPS bond style that carries both kn (``k_r``) and kt (``k_s``;
    ``harmonic`` has no tangential stiffness): one bond type per distinct (kn, kt) pair,
    bending and twisting stiffness 0, no damping, critical forces 1e300 (the bonds never
    break).  Reading the file back gives the same positions, radii, contacts and stiffness,
    to the bit.
"""

from __future__ import annotations

import json
import os
import re

import numpy as np

from ..core.files import atomic_write_text
from ..errors import AssemblyFileError
from ._common import (
    check_radii,
    choose_dimension,
    collapse,
    float_text,
    index_of_ids,
    restricted_tilt,
    rows_text,
    tilted_cell,
    warn,
)
from ._lammps_styles import (
    STYLE_COLUMNS,
    atom_columns,
    bond_stiffness,
    infer_hybrid,
    normal_style,
    warn_central,
    warn_types_without_coeffs,
)
from ._text import Block, Table, TextFile
from .dump import assemble, read_pairs, slab_thickness, z_text

_STYLE_COMMENT = re.compile(r"atom_style[ \t]+(hybrid(?:[ \t]+[a-z/]+)+|[a-z/]+)", re.I)
_SECTION = re.compile(r"^[ \t]*([A-Z][A-Za-z]*(?:[ \t]+[A-Z][A-Za-z0-9]*)*)[ \t]*(#.*)?$", re.M)
#: a data file has a score of section keywords; more keyword lines cannot be one
MAX_SECTIONS = 100

_HEADER = {
    "atoms": 1,
    "bonds": 1,
    "xlo xhi": 2,
    "ylo yhi": 2,
    "zlo zhi": 2,
    "xy xz yz": 3,
}
_HEADER_LINE = re.compile(
    r"^[^#\n]*?(?:atoms|bonds|xlo[ \t]+xhi|ylo[ \t]+yhi|zlo[ \t]+zhi|xy[ \t]+xz[ \t]+yz)"
    r"[ \t]*(?:#[^\n]*)?$",
    re.M,
)
_STYLE_LINE = re.compile(r"^[^\n]*atom_style[^\n]*$", re.M | re.I)


def _sections(tf):
    """End of the header and ``{keyword: (comment, keyword line, end line)}`` of a data file."""
    heads = tf.find(_SECTION, start=2, limit=MAX_SECTIONS + 1)
    if len(heads) > MAX_SECTIONS:
        raise AssemblyFileError(
            f"{tf.path}: line {heads[-1][0]}: more than {MAX_SECTIONS} section keyword lines: "
            "not a LAMMPS data file"
        )
    sections = {}
    for k, (number, text) in enumerate(heads):
        m = _SECTION.match(text)
        name = " ".join(m.group(1).split())
        comment = (m.group(2) or "")[1:].strip()
        if name in sections:
            raise AssemblyFileError(f"{tf.path}: line {number}: second '{name}' section")
        end = heads[k + 1][0] if k + 1 < len(heads) else None
        sections[name] = (comment, number, end)
    header_end = heads[0][0] if heads else None
    return header_end, sections


def _parse_header(tf, header_end):
    out = {}
    for number, raw in tf.find(_HEADER_LINE, start=2, stop=header_end, limit=MAX_SECTIONS):
        s = raw.split("#", 1)[0].strip()
        tokens = s.split()
        for key, n in _HEADER.items():
            kw = key.split()
            if tokens[-len(kw) :] == kw:
                try:
                    values = [float(t) for t in tokens[: -len(kw)]]
                    if len(values) != n:
                        raise ValueError
                except ValueError:
                    raise AssemblyFileError(
                        f"{tf.path}: line {number}: '{s}' needs {n} number(s) before '{key}'"
                    ) from None
                out[key] = (values, number)
                break
    return out


def _style_from_header(tf, header_end):
    """``atom_style ...`` named in a comment of the title or header (None if none)."""
    for _, line in tf.find(_STYLE_LINE, stop=header_end, limit=MAX_SECTIONS):
        m = _STYLE_COMMENT.search(line)
        if m:
            return normal_style(m.group(1))
    return None


def _atom_style(tf, header_end, comment, number, given):
    """The atom style to read with: the given one, the file's, or None (to infer).

    Returns
    -------
    style : str or None
    hybrid_bare : bool
        The file says only ``Atoms # hybrid`` (infer the sub-styles when style is None).
    """
    said = normal_style(comment) if comment else None
    if given is not None:
        given = normal_style(given)
        bare = said == "hybrid" and given.split()[:1] == ["hybrid"]
        if said is not None and said != given and not bare:
            raise AssemblyFileError(
                f"{tf.path}: line {number}: the file says 'Atoms # {comment}' and the atom "
                f"style given is '{given}': LAMMPS wrote the style it ran with, and the "
                "columns of another would be misread; give no atom style (or the file's)"
            )
        return given, False
    if said == "hybrid":
        header = _style_from_header(tf, header_end)
        if header is not None and header.split()[0] == "hybrid" and len(header.split()) > 1:
            return header, False
        return None, True
    return said, False


def read_data(
    path, contacts=None, box=None, atom_style=None, dim=None, sources=None, allow_overlaps=False
):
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
        bond"``, ...); it must agree with the file's ``Atoms # STYLE`` comment when there is
        one (a bare ``hybrid`` is completed by it).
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

    Raises
    ------
    AssemblyFileError
        Missing header line or section, wrong column count, non-numeric or non-finite value,
        repeated or unknown atom id, diameter <= 0, inconsistent counts, an atom style that
        contradicts the file's, a bond type with two ``Bond Coeffs`` lines.

    Warns
    -----
    AssemblyWarning
        The sub-styles of a bare ``Atoms # hybrid`` were inferred; the bond style is a
        central spring (kt is not in the file); z of a 2D read varies; ...
    """
    path = os.fspath(path)
    tf = TextFile(path)
    header_end, sections = _sections(tf)
    header = _parse_header(tf, header_end)
    if "Atoms" not in sections:
        raise AssemblyFileError(f"{path}: no 'Atoms' section")
    comment, number, end = sections["Atoms"]
    title = tf.first_line()
    style, bare = _atom_style(tf, header_end, comment, number, atom_style)
    body = Block(tf, number + 1, end)
    if style is None:
        table = Table(body, "atom")
        if bare:
            style = infer_hybrid(table, path, number)
            warn(
                f"{path}: line {number}: 'Atoms # hybrid' names no sub-styles; its "
                f"{table.data.shape[1]} columns are read as '{style}' (the only common "
                "combination that fits; --atom-style to give another)"
            )
            names = atom_columns(style, path, number)
        elif table.data.shape[1] not in (7, 10):
            raise AssemblyFileError(
                f"{path}: line {number}: no atom style after 'Atoms' and "
                f"{table.data.shape[1]} columns; write e.g. 'Atoms # sphere' or "
                "'Atoms # hybrid sphere bond', or give --atom-style"
            )
        else:
            names = list(STYLE_COLUMNS["sphere"])
    else:
        names = atom_columns(style, path, number)
        table = Table(body, "atom", n_columns=(len(names), len(names) + 3), names=names)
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
    box = _tilted(header, path, box)
    lookup = index_of_ids(ids, table, "atom-ID")

    pairs, tables, kn, kt = _bonds(tf, sections, header, lookup, sources, (path, box, r))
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
    return assemble(
        path, box, x, r, ids, pairs, tables, title, "lammps-data", stiffness, allow_overlaps,
        thickness=slab_thickness(cell, box),
    )  # fmt: skip


def _bonds(tf, sections, header, lookup, sources, where):
    """The ``Bonds`` section: ``(pairs, tables, kn, kt)`` lists (empty without one), the
    stiffness of each bond from its type's ``Bond Coeffs`` line where there is one."""
    path, box, r = where
    pairs, tables, kn, kt = [], [], [], []
    if "Bonds" in sections:
        _, bnumber, bend = sections["Bonds"]
        bond_columns = ["bond-ID", "bond-type", "atom1", "atom2"]
        bonds = Table(Block(tf, bnumber + 1, bend), "bond", n_columns=4, names=bond_columns)
        n_bonds = header.get("bonds", ([None], None))[0][0]
        if n_bonds is not None and n_bonds != bonds.n_rows:
            raise AssemblyFileError(
                f"{path}: line {header['bonds'][1]}: header says {n_bonds:g} bonds, the "
                f"Bonds section has {bonds.n_rows}"
            )
        atoms = np.stack([bonds.integers(2, "atom1"), bonds.integers(3, "atom2")], axis=1)
        pairs.append(lookup(atoms, bonds, "atom id"))
        tables.append(bonds)
        coeffs = bond_stiffness(tf, sections.get("Bond Coeffs"))
        if "Bond Coeffs" not in sections:
            warn_types_without_coeffs(path, bnumber, bonds)
        if coeffs is not None:
            types, kn_type, kt_type, where, central = coeffs
            btype = bonds.integers(1, "bond-type")
            if len(types) == 0 and len(btype):
                raise bonds.error(0, f"bond type {btype[0]} has no line in 'Bond Coeffs'")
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
            if central:
                warn_central(path, sections["Bond Coeffs"][1], central, len(box), r, atoms)
                if sources is not None:  # for the caller to say what kt = 0 gives
                    sources["central_springs"] = "/".join(central)
    elif header.get("bonds", ([0], None))[0][0]:
        raise AssemblyFileError(
            f"{path}: line {header['bonds'][1]}: header announces bonds but there is no "
            "'Bonds' section"
        )
    return pairs, tables, kn, kt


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
    if box is not None:
        tilt = header.get("xy xz yz", ((0.0, 0.0, 0.0), None))
        if any(tilt[0]):
            raise AssemblyFileError(
                f"{path}: line {tilt[1]}: a tilted (triclinic) cell and a --box: give the "
                "cell matrix as --box (4 or 9 numbers, row by row) or drop --box"
            )
        return lo, None
    return lo, lengths if np.isfinite(lengths[2]) else lengths[:2]


def _tilted(header, path, box):
    """The cell with the header's tilt factors ``xy xz yz`` (:func:`tilted_cell`)."""
    if "xy xz yz" not in header:
        return box
    tilt, number = header["xy xz yz"]
    return tilted_cell(box, tilt, f"{path}: line {number}")


def _tilt_line(assembly):
    """The header line ``xy xz yz`` of a sheared assembly ("" for a rectangular one)."""
    if not assembly.is_sheared:
        return ""
    xy, xz, yz = restricted_tilt(assembly)
    return f"{xy!r} {xz!r} {yz!r} xy xz yz\n"


# -- writer -------------------------------------------------------------------------------------

#: bpm/rotational coefficients after k_r k_s: k_t k_b (no bending or twisting stiffness),
#: critical f_r f_s tau_b tau_t (never reached: the bonds do not break), no damping
_BPM_REST = "0 0 1e300 1e300 1e300 1e300 0 0 0 0"


def _title(assembly):
    return "LAMMPS data file from granbounds; granbounds meta: " + json.dumps(
        assembly.meta, sort_keys=True
    )


def bond_types(assembly):
    """One bond type per distinct (kn, kt) pair of the contacts.

    Returns
    -------
    coeffs : (T, 2) array
        ``(kn, kt)`` of types 1..T.
    types : (M,) int array
        The type of each contact, 1-based.
    """
    kn, kt = assembly.contact_stiffness()
    coeffs, inverse = np.unique(np.column_stack([kn, kt]), axis=0, return_inverse=True)
    return coeffs, inverse.reshape(-1) + 1


def write_data(assembly, path, atom_style="bpm/sphere"):
    """Write ``assembly`` as a LAMMPS data file with ``Bonds`` and ``Bond Coeffs``.

    ``atom_style`` is ``"bpm/sphere"`` (columns ``id molecule type diameter density x y
    z``; the style ``bpm/rotational`` bonds need) or ``"hybrid sphere bond"`` (``id type x
    y z diameter density molecule``); atom ids are particle index + 1, the cell is ``[0,
    Lx) x [0, Ly)`` and in 2D ``zlo zhi`` straddle 0 by the largest radius (in 3D ``[0,
    Lz)``).  The stiffness goes to ``Bond Coeffs # bpm/rotational`` (see the module
    docstring), one bond type per distinct (kn, kt).  The image shifts are not stored
    (LAMMPS has none per bond): reading back recovers them by minimum image.

    In LAMMPS (22Jul2025) a bpm bond style can only be set once a box exists, so read the
    file into a box made first (``break no``: the bonds never break)::

        atom_style bpm/sphere
        comm_modify vel yes
        region cell block 0 LX 0 LY ZLO ZHI   # the cell of the file
        create_box 1 cell bond/types T extra/bond/per/atom 16
        bond_style bpm/rotational break no smooth no
        read_data FILE add merge
    """
    n, m = assembly.n_particles, assembly.n_contacts
    lengths = np.diag(assembly.cell)
    ids = np.arange(1, n + 1).astype(str)
    ones = np.full(n, "1")
    xs, ys = float_text(assembly.x[:, 0]), float_text(assembly.x[:, 1])
    zs, (zlo, zhi) = z_text(assembly)
    diameter = float_text(2.0 * assembly.r)
    if atom_style == "hybrid sphere bond":
        atoms = rows_text([ids, ones, xs, ys, zs, diameter, ones, ones])
    elif atom_style == "bpm/sphere":
        atoms = rows_text([ids, ones, ones, diameter, ones, xs, ys, zs])
    else:
        raise ValueError(
            f"atom_style must be 'hybrid sphere bond' or 'bpm/sphere', got {atom_style!r}"
        )
    coeffs, types = bond_types(assembly)
    t = len(coeffs)
    coeff_lines = rows_text(
        [
            np.arange(1, t + 1).astype(str),
            float_text(coeffs[:, 0]),
            float_text(coeffs[:, 1]),
            np.full(t, _BPM_REST),
        ]
    )
    bonds = rows_text(
        [
            np.arange(1, m + 1).astype(str),
            types.astype(str),
            (assembly.contacts[:, 0] + 1).astype(str),
            (assembly.contacts[:, 1] + 1).astype(str),
        ]
    )
    coeff_section = f"Bond Coeffs # bpm/rotational\n\n{coeff_lines}\n" if t else ""
    text = (
        f"{_title(assembly)}\n\n{n} atoms\n1 atom types\n{m} bonds\n{max(t, 1)} bond types\n\n"
        f"0 {float(lengths[0])!r} xlo xhi\n0 {float(lengths[1])!r} ylo yhi\n"
        f"{zlo!r} {zhi!r} zlo zhi\n{_tilt_line(assembly)}\n{coeff_section}Atoms # "
        f"{atom_style}\n\n{atoms}\n"
        f"Bonds\n\n{bonds}"
    )
    atomic_write_text(path, text)
    return [os.fspath(path)]


def __getattr__(name):
    # the dump readers lived here before .dump: keep ``lammps.read_dump`` working
    if name in ("read_dump", "read_pairs", "write_dump", "Pairs"):
        from . import dump

        return getattr(dump, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
