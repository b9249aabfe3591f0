"""What every reader shares: tables of numbers with line numbers, and building the assembly.

Readers parse a block of text lines with NumPy's C parser (:func:`numpy.loadtxt`); only when
that fails, or a value is bad, are the lines scanned one by one to name the offending line,
so the slow path runs on bad files only.  :func:`build_assembly` turns particle positions
and contact pairs read from any format into an :class:`~granbounds.assembly.Assembly`:
positions are wrapped into the cell and, when a file gives no image shifts, every contact
gets the minimum image of ``q`` seen from ``p``.
"""

from __future__ import annotations

import csv
import os
import warnings

import numpy as np

from ..assembly import BOND_TOLERANCE, MAX_CELLS_AWAY, Assembly, bond_spans, long_bond_text
from ..cell import wrap
from ..errors import AssemblyError, AssemblyFileError
from ..limits import (
    JSONLimitError,
    NotRegularFileError,
    check_memory,
    check_regular_file,
    load_json,
)

#: a contact whose minimum-image branch vector is longer than this times r_p + r_q is rejected
MAX_LENGTH_RATIO = 3.0


#: bytes of memory needed per byte of a text file read into tables (the text, its lines,
#: the parsed numbers), for the estimate checked before reading
TEXT_MEMORY_FACTOR = 8
#: the largest magnitude an integer field (id, index, shift) may have: every integer up to
#: 2^53 is exact in the float64 the parser reads
MAX_INTEGER = 2**53


def read_text(path):
    """The text of ``path``; a missing or unreadable file is an :class:`AssemblyFileError`.

    Only a regular file is opened (a named pipe would block); its size is checked against
    the memory available first, and a UTF-8 byte order mark (as spreadsheet programs write)
    is dropped.
    """
    path = os.fspath(path)
    try:
        st = check_regular_file(path)
        check_memory(TEXT_MEMORY_FACTOR * st.st_size, f"{path}: reading the file")
        with open(path, encoding="utf-8-sig") as fh:
            return fh.read()
    except FileNotFoundError:
        raise AssemblyFileError(f"{path}: no such file") from None
    except IsADirectoryError:
        raise AssemblyFileError(f"{path}: is a directory, not a file") from None
    except NotRegularFileError as exc:
        raise AssemblyFileError(str(exc)) from None
    except PermissionError:
        raise AssemblyFileError(f"{path}: permission denied") from None
    except UnicodeDecodeError:
        raise AssemblyFileError(f"{path}: not a text file") from None
    except OSError as exc:
        raise AssemblyFileError(f"{path}: cannot read ({exc.strerror or exc})") from None


def parse_meta(text, path, line, what):
    """The ``meta`` JSON object of a file's comment or title, its size and depth checked.

    Returns None when ``text`` is not valid JSON (the caller decides); a text nested too
    deep or too long is refused with an :class:`AssemblyFileError` naming the line.
    """
    try:
        return load_json(text)
    except JSONLimitError as exc:
        raise AssemblyFileError(f"{path}: line {line}: {what} is refused: {exc}") from None
    except ValueError:
        return None


def csv_fields(line):
    """The fields of one CSV line, with standard quoting (``"x","y"``), each stripped."""
    return [t.strip() for t in next(csv.reader([line], skipinitialspace=True), [])]


def unique_names(names, path, line, what):
    """Refuse a column name given twice (the file would be read with one of them)."""
    seen = set()
    for name in names:
        if name in seen:
            raise AssemblyFileError(
                f"{path}: line {line}: column '{name}' appears twice in {what}"
            )
        seen.add(name)


def _strip(line, comments):
    if comments and comments in line:
        line = line[: line.index(comments)]
    return line.strip()


class Table:
    """Rows of numbers parsed from consecutive lines of a file, with their line numbers.

    Parameters
    ----------
    path : str
        The file, for messages.
    lines : list of str
        The lines of the block (blank and comment lines allowed).
    first_line : int
        1-based line number of ``lines[0]`` in the file.
    what : str
        What a row is ("atom", "bond", "particle", "contact"), for messages.
    n_columns : int or sequence of int, optional
        Allowed numbers of columns; default: whatever the first row has.
    delimiter : str, optional
        Column separator (``None``: white space).
    names : list of str, optional
        Column names (from a header line), for messages.
    """

    def __init__(self, path, lines, first_line, what, n_columns=None, delimiter=None, names=None):
        self.path = os.fspath(path)
        self.lines = lines
        self.first_line = first_line
        self.what = what
        self.delimiter = delimiter
        self.names = names
        self.comments = "#"
        allowed = None
        if n_columns is not None:
            allowed = (n_columns,) if np.ndim(n_columns) == 0 else tuple(n_columns)
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")  # an empty block warns; it is checked below
                data = np.loadtxt(
                    lines,
                    ndmin=2,
                    delimiter=delimiter,
                    comments=self.comments,
                    dtype=float,
                    quotechar='"' if delimiter == "," else None,
                )
        except ValueError:
            self._diagnose(allowed)
            raise AssemblyFileError(f"{self.path}: cannot read the {what} lines") from None
        if data.size == 0:
            data = np.zeros((0, allowed[0] if allowed else 0))
        if allowed is not None and data.shape[1] not in allowed:
            raise self.error(0, self._count_message(allowed, data.shape[1]))
        bad = ~np.isfinite(data)
        if bad.any():
            k, c = (int(v) for v in np.argwhere(bad)[0])
            raise self.error(k, f"non-finite value {data[k, c]} in {self._column(c)}")
        self.data = data

    @property
    def n_rows(self):
        return len(self.data)

    def _column(self, c):
        if self.names is not None and c < len(self.names):
            return f"column '{self.names[c]}'"
        return f"column {c + 1}"

    def _count_message(self, allowed, got):
        want = " or ".join(str(a) for a in allowed)
        return f"expected {want} columns in a {self.what} line, got {got}"

    def _data_lines(self):
        """(line number, stripped text) of every data line: the slow path, for errors only."""
        for i, line in enumerate(self.lines):
            s = _strip(line, self.comments)
            if s:
                yield self.first_line + i, s

    def _diagnose(self, allowed):
        first = None
        for number, s in self._data_lines():
            tokens = csv_fields(s) if self.delimiter == "," else s.split(self.delimiter)
            n = len(tokens)
            if allowed is not None and n not in allowed:
                raise AssemblyFileError(
                    f"{self.path}: line {number}: {self._count_message(allowed, n)}"
                )
            if first is None:
                first = n
            elif n != first:
                raise AssemblyFileError(
                    f"{self.path}: line {number}: expected {first} columns in a {self.what} "
                    f"line (as on the first one), got {n}"
                )
            for c, t in enumerate(tokens):
                try:
                    float(t)
                except ValueError:
                    raise AssemblyFileError(
                        f"{self.path}: line {number}: {t.strip()!r} in {self._column(c)} is "
                        "not a number"
                    ) from None

    def line(self, row):
        """1-based file line number of data row ``row``."""
        for k, (number, _) in enumerate(self._data_lines()):
            if k == row:
                return number
        return self.first_line + len(self.lines)

    def error(self, row, message):
        """An :class:`AssemblyFileError` naming the file and the line of ``row``."""
        return AssemblyFileError(f"{self.path}: line {self.line(row)}: {message}")

    def integers(self, column, name):
        """Column ``column`` as int64, every value a whole number."""
        v = self.data[:, column]
        frac = v != np.round(v)
        if frac.any():
            k = int(np.argmax(frac))
            raise self.error(k, f"{name} must be a whole number, got {v[k]}")
        big = np.abs(v) > MAX_INTEGER
        if big.any():
            k = int(np.argmax(big))
            raise self.error(k, f"{name} {v[k]:.17g} is out of range (|{name}| <= 2^53)")
        return v.astype(np.int64)


def index_of_ids(ids, table, id_column_name):
    """Map of particle ids to 0-based indices, rejecting repeated ids.

    Returns a function ``lookup(values, contacts_table, name)`` that turns ids read from
    ``contacts_table`` into indices, raising on an id that is not a particle.
    """
    order = np.argsort(ids, kind="stable")
    sorted_ids = ids[order]
    same = sorted_ids[1:] == sorted_ids[:-1]
    if same.any():
        k = int(order[int(np.argmax(same)) + 1])
        raise table.error(k, f"{id_column_name} {ids[k]} appears twice")

    def lookup(values, contacts_table, name):
        pos = np.searchsorted(sorted_ids, values)
        pos_c = np.minimum(pos, len(sorted_ids) - 1)
        missing = (pos >= len(sorted_ids)) | (sorted_ids[pos_c] != values)
        if missing.any():
            k, c = (int(v) for v in np.argwhere(missing)[0])
            raise contacts_table.error(k, f"unknown {name} {values[k, c]} (no such particle)")
        return order[pos_c]

    return lookup


def check_radii(r, table, name="radius"):
    bad = ~(r > 0)
    if bad.any():
        k = int(np.argmax(bad))
        raise table.error(k, f"{name} must be > 0, got {r[k]}")


def check_box(box, path, source):
    box = np.asarray(box, float)
    if box.shape != (2,) or not np.isfinite(box).all() or (box <= 0).any():
        raise AssemblyFileError(
            f"{path}: the cell {source} must be two lengths > 0, got {np.asarray(box).tolist()}"
        )
    return box


def minimum_image_shifts(x, box, r, contacts, table):
    """Integer shifts of the image of ``q`` nearest to ``p``, with the contacts checked.

    Parameters
    ----------
    x : (N, 2) array
        Positions in the cell.
    box : (2,) array
    r : (N,) array
    contacts : (M, 2) int array
    table : Table
        Where the contacts came from, to name the line of a rejected contact.

    Returns
    -------
    (M, 2) int array
        ``s`` with ``l = x[q] + s * box - x[p]`` the shortest branch vector.

    Raises
    ------
    AssemblyFileError
        A contact bonds a particle to itself, its minimum image is ambiguous (branch vector
        at least half the shorter side of the cell) or it is longer than
        ``MAX_LENGTH_RATIO * (r_p + r_q)``.
    """
    p, q = contacts[:, 0], contacts[:, 1]
    d = x[q] - x[p]
    shift = -np.round(d / box).astype(np.int64)
    l = d + shift * box
    length = np.hypot(l[:, 0], l[:, 1])
    half = 0.5 * float(box.min())
    self_bond = p == q
    if self_bond.any():
        k = int(np.argmax(self_bond))
        raise table.error(k, f"{table.what} bonds a particle to itself")
    ambiguous = length >= half * (1.0 - 1e-9)
    if ambiguous.any():
        k = int(np.argmax(ambiguous))
        raise table.error(
            k,
            f"{table.what} with an ambiguous periodic image: the shortest branch vector "
            f"({length[k]:.6g}) is not shorter than half the cell ({half:.6g}); give the "
            "image shifts explicitly",
        )
    too_long = length > MAX_LENGTH_RATIO * (r[p] + r[q])
    if too_long.any():
        k = int(np.argmax(too_long))
        raise table.error(
            k,
            f"{table.what} too long: the nearest images of its particles are "
            f"{length[k]:.6g} apart, more than {MAX_LENGTH_RATIO:g} (r_p + r_q) = "
            f"{MAX_LENGTH_RATIO * (r[p[k]] + r[q[k]]):.6g}",
        )
    return shift


def _check_repeated(contacts, shift, table):
    """Refuse a bond listed twice, also as ``(q, p, -shift)``, naming both lines."""
    if len(contacts) < 2:
        return
    p, q, s = contacts[:, 0], contacts[:, 1], shift
    flip = (p > q) | ((p == q) & ((s[:, 0] < 0) | ((s[:, 0] == 0) & (s[:, 1] < 0))))
    keys = np.column_stack(
        [np.where(flip, q, p), np.where(flip, p, q), np.where(flip[:, None], -s, s)]
    )
    order = np.lexsort(keys.T[::-1])
    same = (keys[order][1:] == keys[order][:-1]).all(axis=1)
    if same.any():
        i = int(np.argmax(same))
        first, second = sorted((int(order[i]), int(order[i + 1])))
        other = table.error(first, "").args[0].rsplit(":", 2)[-2].strip()
        raise table.error(second, f"the same {table.what} as {other} (listed twice)")


def build_assembly(
    path,
    box,
    x,
    r,
    contacts,
    contacts_table,
    shift=None,
    normal=None,
    kn=None,
    kt=None,
    meta=None,
):
    """An :class:`Assembly` from positions and contacts read from a file.

    Positions (already relative to the cell origin) are wrapped into ``[0, Lx) x [0, Ly)``;
    given shifts are corrected for the wrapping, missing ones are the minimum image
    (:func:`minimum_image_shifts`).  Any remaining inconsistency is reported as an
    :class:`AssemblyFileError` naming ``path``.
    """
    x = np.asarray(x, float)
    with np.errstate(over="ignore", invalid="ignore"):
        far = ~(np.abs(x / box) <= MAX_CELLS_AWAY)
    if far.any():
        i, k = (int(v) for v in np.argwhere(far)[0])
        raise AssemblyFileError(
            f"{os.fspath(path)}: particle {i} at {x[i].tolist()} lies more than 2^30 cell "
            f"lengths from the origin along {'xyz'[k]}: its place in the cell is lost to "
            "round-off"
        )
    x, image = wrap(x, box)
    contacts = np.asarray(contacts, np.int64).reshape(-1, 2)
    if shift is None:
        shift = minimum_image_shifts(x, box, r, contacts, contacts_table)
    else:
        # l = x_q + s L - x_p is unchanged by wrapping when s absorbs the images removed
        given = np.asarray(shift, np.int64)
        shift, span = bond_spans(x, image, box, contacts, given)
        long = ~(span <= 1.0 + BOND_TOLERANCE)
        if long.any():
            k, axis = (int(v) for v in np.argwhere(long)[0])
            raise contacts_table.error(
                k, f"{contacts_table.what} {long_bond_text(given[k], span[k, axis], axis)}"
            )
    _check_repeated(contacts, shift, contacts_table)
    return _assembly(path, box, x, r, contacts, shift, normal, kn, kt, meta)


def _assembly(path, box, x, r, contacts, shift, normal, kn, kt, meta):
    kwargs = {}
    if kn is not None:
        kwargs["kn"] = kn
    if kt is not None:
        kwargs["kt"] = kt
    try:
        return Assembly(
            box=box,
            x=x,
            r=r,
            contacts=contacts,
            shift=shift,
            normal=normal,
            meta=meta or {},
            **kwargs,
        )
    except AssemblyError as exc:
        raise AssemblyFileError(f"{os.fspath(path)}: {exc}") from None


def contact_forces(assembly, fields):
    """``fields`` checked as finite (M, 2) contact forces of ``assembly`` (cell axes)."""
    f = np.asarray(fields, dtype=float)
    if f.shape != (assembly.n_contacts, 2):
        raise AssemblyError(
            f"array 'fields' must have shape ({assembly.n_contacts}, 2), one force per "
            f"contact, got shape {f.shape}"
        )
    bad = ~np.isfinite(f)
    if bad.any():
        k = int(np.argwhere(bad)[0, 0])
        raise AssemblyError(f"array 'fields' has a non-finite value at contact {k}")
    return f


def float_text(a):
    """Shortest text of every float that reads back to the same float64."""
    return np.char.mod("%.17g", np.asarray(a, float))


def rows_text(columns):
    """Lines of space-separated columns (each a (K,) array of str), one per row."""
    if not columns or len(columns[0]) == 0:
        return ""
    out = columns[0].astype(object)
    for c in columns[1:]:
        out = out + " " + c.astype(object)
    return "\n".join(out.tolist()) + "\n"
