"""The atom styles and bond styles of LAMMPS data files: columns, sub-styles, stiffness.

Used by :mod:`.lammps` (the module docstring there describes the rules): the ``Atoms``
columns of each atom style (:func:`atom_columns`), the sub-styles of a bare ``Atoms #
hybrid`` inferred from its numbers (:func:`infer_hybrid`), and the contact stiffness of each
bond type from a ``Bond Coeffs`` section (:func:`bond_stiffness`).
"""

from __future__ import annotations

import numpy as np

from ..errors import AssemblyFileError
from ._common import warn
from ._text import Block, Table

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

#: the sub-styles tried for a bare ``Atoms # hybrid``: the common combinations of a diameter
#: and bonds (sphere with charge alone is not among them: LAMMPS allows it no bonds)
HYBRID_GUESSES = (
    "sphere",
    "sphere bond",
    "bond sphere",
    "sphere molecular",
    "molecular sphere",
    "sphere angle",
    "angle sphere",
    "sphere full",
    "full sphere",
    "bpm/sphere",
)

#: Atoms columns of the plain styles that carry a diameter
STYLE_COLUMNS = {
    "sphere": ("id", "type", "diameter", "density", "x", "y", "z"),
    "bpm/sphere": ("id", "molecule", "type", "diameter", "density", "x", "y", "z"),
}

#: Atoms columns that hold whole numbers
INTEGER_COLUMNS = ("id", "type", "molecule", "ix", "iy", "iz")


def normal_style(style):
    """``style`` with single spaces and in lower case, for comparing two spellings."""
    return " ".join(style.split()).lower()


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


def _fits(cols, data):
    """Whether the Atoms numbers ``data`` can be of the columns ``cols`` (+ image flags)."""
    n = data.shape[1]
    if n not in (len(cols), len(cols) + 3):
        return False
    names = list(cols) + ["ix", "iy", "iz"][: n - len(cols)]
    for k, name in enumerate(names):
        v = data[:, k]
        if name in INTEGER_COLUMNS and (v != np.round(v)).any():
            return False
        if name == "molecule" and (v < 0).any():
            return False
        if name in ("diameter", "density") and not (v > 0).all():
            return False
    return True


def infer_hybrid(table, path, line):
    """The sub-styles of a bare ``Atoms # hybrid`` section, from its numbers.

    Parameters
    ----------
    table : Table
        The Atoms section.
    path : str
    line : int
        Line of the ``Atoms`` keyword, for messages.

    Returns
    -------
    str
        ``"hybrid S1 S2"``: the first of :data:`HYBRID_GUESSES` that fits; every other that
        fits reads the same diameters.

    Raises
    ------
    AssemblyFileError
        No common combination fits, or two that fit read different diameters.
    """
    data = table.data
    fitting = []
    for guess in HYBRID_GUESSES:
        cols = atom_columns(f"hybrid {guess}", path, line)
        if _fits(cols, data):
            fitting.append((guess, cols.index("diameter")))
    n = data.shape[1]
    if not fitting:
        raise AssemblyFileError(
            f"{path}: line {line}: 'Atoms # hybrid' names no sub-styles and no common "
            f"combination ({', '.join(HYBRID_GUESSES)}) fits its {n} columns: give the atom "
            "style, e.g. --atom-style 'hybrid sphere bond'"
        )
    first_column = fitting[0][1]
    differ = [(g, c) for g, c in fitting if not np.array_equal(data[:, c], data[:, first_column])]
    if differ:
        options = "; ".join(
            f"'hybrid {g}' (diameter in column {c + 1})" for g, c in [fitting[0], *differ]
        )
        raise AssemblyFileError(
            f"{path}: line {line}: 'Atoms # hybrid' names no sub-styles and its {n} columns "
            f"fit several with different diameters: {options}: give the one LAMMPS ran "
            "with, --atom-style 'hybrid ...'"
        )
    return f"hybrid {fitting[0][0]}"


def warn_types_without_coeffs(path, line, bonds):
    """Bonds of several types and no coefficients: the file's stiffness is lost."""
    types = np.unique(bonds.data[:, 1]) if bonds.n_rows else []
    if len(types) > 1:
        warn(
            f"{path}: line {line}: bonds of {len(types)} types but no 'Bond Coeffs' section "
            "(LAMMPS write_data leaves it out for the bpm bond styles): every bond gets the "
            "same kn and kt, from --kn/--kt or the defaults"
        )


def warn_central(path, line, styles, dim, r, bonds):
    """Say that a central-spring bond style gives no kt, and what kt = 0 would mean."""
    gamma = 2.0 * len(bonds) / max(len(r), 1)
    need = 2 * dim
    if gamma < need:
        zero = (
            f"is floppy by Maxwell's count (Gamma = {gamma:.3g} < {need}, what a {dim}D "
            "central-force network needs)"
        )
    else:
        zero = (
            f"passes Maxwell's count (Gamma = {gamma:.3g} >= {need}; necessary, not "
            "sufficient: analyze --kt 0 says whether it is rigid)"
        )
    warn(
        f"{path}: line {line}: bond style {'/'.join(styles)} is a central spring: the file "
        "gives kn but no tangential stiffness, so kt = 0.5 kn unless --kt or --lambda says "
        f"otherwise; the network LAMMPS simulates (kt = 0) {zero}"
    )


#: Bond Coeffs columns -> (kn, kt) of each bond style read, with the fewest coefficients
BOND_STYLES = {
    "harmonic": (lambda c: 2.0 * c[:, 0], None, 2, "kn = 2K"),
    "bpm/spring": (lambda c: c[:, 0], None, 1, "kn = k"),
    "bpm/rotational": (lambda c: c[:, 0], lambda c: c[:, 1], 2, "kn = k_r, kt = k_s"),
}


def _hybrid_coeffs(tf, number, end):
    """(types, sub-styles, coefficients, lines) of a ``Bond Coeffs # hybrid`` section.

    One line per bond type (a handful), each naming its sub-style: read line by line.
    """
    types, styles, values, lines = [], [], [], []
    for start, text in Block(tf, number + 1, end).chunks():
        for i, raw in enumerate(text.splitlines()):
            tokens = raw.split("#", 1)[0].split()
            if not tokens:
                continue
            line = start + i
            if len(tokens) < 2:
                raise AssemblyFileError(
                    f"{tf.path}: line {line}: a 'Bond Coeffs # hybrid' line is 'type style "
                    f"coefficients...', got {raw.strip()!r}"
                )
            try:
                types.append(int(tokens[0]))
                values.append([float(v) for v in tokens[2:]])
            except ValueError:
                raise AssemblyFileError(
                    f"{tf.path}: line {line}: cannot read the bond coefficients "
                    f"{' '.join(tokens)!r}"
                ) from None
            styles.append(tokens[1].lower())
            lines.append(line)
    return np.array(types, np.int64), styles, values, lines


def bond_stiffness(tf, section):
    """Per-type stiffness from a ``Bond Coeffs`` section, or None (with a warning).

    Returns
    -------
    types : (T,) int array, sorted
    kn, kt : (T,) arrays (kt None when the style has none)
    where : (str, str or None)
        Where kn and kt come from, for the report.
    central : list of str
        The central-spring styles (no kt) among those of the section.
    """
    if section is None:
        return None
    path = tf.path
    comment, number, end = section
    style = comment.split()[0].lower() if comment.split() else None
    if style is None:
        warn(
            f"{path}: line {number}: 'Bond Coeffs' without a style comment (e.g. 'Bond "
            "Coeffs # harmonic'): the bond stiffness is not read"
        )
        return None
    if style == "hybrid":  # one sub-style per line: 'type style coeffs...'
        types, subs, values, lines = _hybrid_coeffs(tf, number, end)
    else:
        if style not in BOND_STYLES:
            _warn_unknown(path, number, style)
            return None
        table = Table(Block(tf, number + 1, end), "Bond Coeffs")
        types = table.integers(0, "bond type") if table.n_rows else np.zeros(0, np.int64)
        subs = [style] if table.n_rows else []  # the one style of every line
        values = table.data[:, 1:]
        lines = None
    unknown = sorted(set(subs) - set(BOND_STYLES))
    if unknown:
        _warn_unknown(path, number, unknown[0])
        return None

    def line_of(k):
        return lines[k] if lines is not None else table.line(k)

    order = np.argsort(types, kind="stable")
    same = np.flatnonzero(types[order][1:] == types[order][:-1])
    if len(same):
        a, b = sorted((int(order[same[0]]), int(order[same[0] + 1])))
        raise AssemblyFileError(
            f"{path}: line {line_of(b)}: a second 'Bond Coeffs' line for bond type "
            f"{types[a]} (the first is line {line_of(a)}); LAMMPS refuses a data file with "
            "two, and which one a simulation used is unknown"
        )
    n = len(types)
    kn, kt = np.zeros(n), np.full(n, np.nan)
    styles = sorted(set(subs))
    for sub in styles:
        get_kn, get_kt, need, _ = BOND_STYLES[sub]
        if style == "hybrid":
            rows = np.flatnonzero(np.asarray(subs, object) == sub)
            short = [k for k in rows.tolist() if len(values[k]) < need]
            if short:
                k = short[0]
                raise AssemblyFileError(
                    f"{path}: line {line_of(k)}: bond style {sub} needs {need} coefficients, "
                    f"got {len(values[k])}"
                )
            c = np.array([values[k][:need] for k in rows.tolist()], float).reshape(-1, need)
        else:
            rows = np.arange(n)
            if values.shape[1] < need:
                raise AssemblyFileError(
                    f"{path}: line {line_of(0)}: bond style {sub} needs {need} coefficients, "
                    f"got {values.shape[1]}"
                )
            c = values
        kn[rows] = get_kn(c)
        bad = ~np.isfinite(c).all(axis=1) | ~(kn[rows] > 0)
        if get_kt is not None:
            kt[rows] = get_kt(c)
            bad |= ~(kt[rows] >= 0)
        if bad.any():
            k = int(rows[np.argmax(bad)])
            raise AssemblyFileError(
                f"{path}: line {line_of(k)}: bond type {types[k]} gives kn = {kn[k]:g}"
                + ("" if get_kt is None else f", kt = {kt[k]:g}")
                + ": kn must be > 0 and kt >= 0"
            )
    has_kt = not np.isnan(kt).any()
    central = [s for s in styles if BOND_STYLES[s][1] is None]
    rule = "; ".join(BOND_STYLES[s][3] for s in styles)
    where = f"file (Bond Coeffs, {'/'.join(styles)}: {rule})"
    return (
        types[order],
        kn[order],
        kt[order] if has_kt else None,
        (where, where if has_kt else None),
        central,
    )


def _warn_unknown(path, number, style):
    warn(
        f"{path}: line {number}: bond style '{style}' is not read (known: "
        f"{', '.join(BOND_STYLES)}): the bond stiffness is not taken from the file"
    )
