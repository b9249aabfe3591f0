"""Text files read in chunks of whole lines, and the tables of numbers parsed from them.

No file is held whole in memory.  :class:`TextFile` reads a file in chunks of about
``CHUNK_CHARS`` characters that end at a line end, finds marker lines (section keywords,
dump items, comments) with a regular expression over each chunk, and hands out blocks of
lines.  :class:`Table` parses a block chunk by chunk with NumPy's C parser
(:func:`numpy.loadtxt`) and stops at the first chunk that fails; only that chunk is then
scanned line by line to name the offending line.  So the slow path runs on bad files only,
and a file of garbage costs one chunk of memory however long it is; a good file costs its
numbers (8 bytes each) and one chunk.
"""

from __future__ import annotations

import csv
import io
import os
import warnings

import numpy as np

from ..core.limits import NotRegularFileError, check_memory, check_regular_file
from ..errors import AssemblyFileError

#: characters read at a time (the chunk is extended to the end of its last line)
CHUNK_CHARS = 1 << 20
#: a longer line is refused: no format read here has one, and it would have to be held whole
MAX_LINE_CHARS = 1 << 20
#: bytes of memory a file may need per byte of it: 8 bytes per number and every number takes
#: at least 2 characters ("1 "), twice while the chunks' numbers are joined
TEXT_MEMORY_FACTOR = 8
#: the largest magnitude an integer field (id, index, shift) may have: every integer up to
#: 2^53 is exact in the float64 the parser reads
MAX_INTEGER = 2**53


def _line_starts(text):
    """Offsets of the start of every line of ``text`` and, last, ``len(text)``."""
    codes = np.frombuffer(text.encode("utf-32-le"), np.uint32)
    starts = np.flatnonzero(codes == 10) + 1
    if len(starts) == 0 or starts[-1] != len(text):
        starts = np.append(starts, len(text))
    return np.concatenate([[0], starts])


def _n_lines(text):
    return text.count("\n") + (not text.endswith("\n"))


class TextFile:
    """A text file (UTF-8, any line ends) read in chunks of whole lines.

    Opening checks that the file is a regular file (a named pipe would block), readable,
    and small enough for the memory available; a missing or unreadable file, a file that is
    not text or a line longer than ``MAX_LINE_CHARS`` is an :class:`AssemblyFileError`.
    A UTF-8 byte order mark (as spreadsheet programs write) is dropped.
    """

    def __init__(self, path):
        self.path = os.fspath(path)
        with self._errors():
            st = check_regular_file(self.path)
            check_memory(TEXT_MEMORY_FACTOR * st.st_size, f"{self.path}: reading the file")
            with open(self.path, "rb"):
                pass
        self.size = st.st_size

    def _errors(self):
        return _FileErrors(self.path)

    def chunks(self, start=1, stop=None):
        """Consecutive blocks of whole lines covering the lines ``start <= n < stop``.

        Yields
        ------
        number : int
            1-based line number of the block's first line.
        text : str
            The lines, each ending in a newline but perhaps the file's last one.
        """
        number = 1
        with self._errors(), open(self.path, encoding="utf-8-sig") as fh:
            while stop is None or number < stop:
                text = fh.read(CHUNK_CHARS)
                if not text:
                    return
                if not text.endswith("\n"):
                    tail = fh.readline(MAX_LINE_CHARS)
                    if len(tail) == MAX_LINE_CHARS and not tail.endswith("\n"):
                        raise AssemblyFileError(
                            f"{self.path}: line {number + text.count(chr(10))}: longer than "
                            f"{MAX_LINE_CHARS} characters: not a file of this format"
                        )
                    text += tail
                n = _n_lines(text)
                if number + n > start:
                    lo = max(start - number, 0)
                    hi = n if stop is None else min(stop - number, n)
                    if lo > 0 or hi < n:
                        starts = _line_starts(text)
                        text = text[starts[lo] : starts[hi]]
                    yield number + lo, text
                number += n

    def find(self, pattern, start=1, stop=None, limit=None):
        """The lines ``start <= n < stop`` where the compiled regex ``pattern`` matches.

        ``pattern`` is searched in each chunk: compile it with :data:`re.M` and anchor it
        with ``^`` and ``$`` to match whole lines.  At most ``limit`` matches are returned
        (the search stops there).

        Returns
        -------
        list of (int, str)
            The 1-based line number and the matched text of each match.
        """
        found = []
        for number, text in self.chunks(start, stop):
            at, texts = [], []
            for m in pattern.finditer(text):
                at.append(m.start())
                texts.append(m.group(0))
                if limit is not None and len(found) + len(at) >= limit:
                    break
            if at:
                lines = np.searchsorted(_line_starts(text), at, side="right") - 1
                found += [(number + int(k), t) for k, t in zip(lines, texts, strict=True)]
                if limit is not None and len(found) >= limit:
                    break
        return found

    def first_of(self, patterns, start=1, stop=None):
        """The first match of each of several regexes (compiled with :data:`re.M`).

        Parameters
        ----------
        patterns : dict
            ``{name: compiled regex}``.

        Returns
        -------
        dict
            ``{name: (line number, re.Match)}`` for the patterns that match (each match on
            its own copy of the line, not holding the chunk).
        """
        found = {}
        for number, text in self.chunks(start, stop):
            for name, pattern in patterns.items():
                if name in found:
                    continue
                m = pattern.search(text)
                if m is not None:
                    line = m.group(0)
                    found[name] = (number + text.count("\n", 0, m.start()), pattern.match(line))
            if len(found) == len(patterns):
                break
        return found

    def lines_at(self, numbers):
        """``{n: text of line n}`` for the given line numbers (those past the end left out)."""
        wanted = np.unique(np.asarray(list(numbers), np.int64))
        out = {}
        if len(wanted) == 0:
            return out
        for number, text in self.chunks(int(wanted[0]), int(wanted[-1]) + 1):
            n = _n_lines(text)
            here = wanted[(wanted >= number) & (wanted < number + n)]
            if len(here):
                starts = _line_starts(text)
                for k in (here - number).tolist():
                    out[number + k] = text[starts[k] : starts[k + 1]].rstrip("\n")
        return out

    def first_line(self):
        """The file's first line ('' for an empty file)."""
        return self.lines_at([1]).get(1, "")


class _FileErrors:
    """Turn the OS and decoding errors of reading ``path`` into an AssemblyFileError."""

    def __init__(self, path):
        self.path = path

    def __enter__(self):
        return self

    def __exit__(self, kind, exc, tb):
        if kind is None or issubclass(kind, AssemblyFileError | GeneratorExit):
            return False
        message = None
        if issubclass(kind, FileNotFoundError):
            message = "no such file"
        elif issubclass(kind, IsADirectoryError):
            message = "is a directory, not a file"
        elif issubclass(kind, NotRegularFileError):
            raise AssemblyFileError(str(exc)) from None
        elif issubclass(kind, PermissionError):
            message = "permission denied"
        elif issubclass(kind, UnicodeDecodeError):
            message = "not a text file"
        elif issubclass(kind, OSError):
            message = f"cannot read ({exc.strerror or exc})"
        if message is None:
            return False
        raise AssemblyFileError(f"{self.path}: {message}") from None


class Lines:
    """A few lines held in memory (a dump's box bounds), as the source of a :class:`Table`.

    Parameters
    ----------
    path : str
        The file, for messages.
    lines : list of str
    first_line : int
        1-based line number of ``lines[0]`` in the file.
    """

    def __init__(self, path, lines, first_line):
        self.path = os.fspath(path)
        self.lines = list(lines)
        self.first_line = first_line

    def chunks(self):
        if self.lines:
            yield self.first_line, "\n".join(self.lines) + "\n"


class Block:
    """The lines ``start <= n < stop`` of a :class:`TextFile`, as the source of a Table."""

    def __init__(self, file, start, stop=None):
        self.file = file
        self.path = file.path
        self.first_line = start
        self.stop = stop

    def chunks(self):
        return self.file.chunks(self.first_line, self.stop)


def csv_fields(line):
    """The fields of one CSV line, with standard quoting (``"x","y"``), each stripped."""
    return [t.strip() for t in next(csv.reader([line], skipinitialspace=True), [])]


def _strip(line, comments):
    if comments and comments in line:
        line = line[: line.index(comments)]
    return line.strip()


class Table:
    """Rows of numbers parsed from consecutive lines of a file, with their line numbers.

    Parameters
    ----------
    source : Block or Lines
        The lines (blank and ``#`` comment lines allowed).
    what : str
        What a row is ("atom", "bond", "particle", "contact"), for messages.
    n_columns : int or sequence of int, optional
        Allowed numbers of columns; default: whatever the first row has.
    delimiter : str, optional
        Column separator (``None``: white space).
    names : list of str, optional
        Column names (from a header line), for messages.

    Attributes
    ----------
    data : (n_rows, n_columns) float array
    """

    comments = "#"

    def __init__(self, source, what, n_columns=None, delimiter=None, names=None):
        self.source = source
        self.path = source.path
        self.first_line = source.first_line
        self.what = what
        self.delimiter = delimiter
        self.names = names
        allowed = None
        if n_columns is not None:
            allowed = (n_columns,) if np.ndim(n_columns) == 0 else tuple(n_columns)
        parts, self._chunk_rows = [], []
        width = None
        for k, (number, text) in enumerate(source.chunks()):
            data = self._parse(number, text, allowed, width)
            if data is None:
                continue
            if width is None:
                width = data.shape[1]
                if allowed is not None and width not in allowed:
                    raise self._error_in(number, text, 0, self._count_message(allowed, width))
            bad = ~np.isfinite(data)
            if bad.any():
                i, c = (int(v) for v in np.argwhere(bad)[0])
                raise self._error_in(
                    number, text, i, f"non-finite value {data[i, c]} in {self._column(c)}"
                )
            parts.append(data)
            self._chunk_rows.append((k, len(data)))
        if parts:
            self.data = parts[0] if len(parts) == 1 else np.concatenate(parts)
        else:
            self.data = np.zeros((0, allowed[0] if allowed else 0))

    def _parse(self, number, text, allowed, width):
        """The numbers of one chunk (None if it has no data line); its bad line refused."""
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")  # a chunk of comments warns "no data"
                data = np.loadtxt(
                    io.StringIO(text),
                    ndmin=2,
                    delimiter=self.delimiter,
                    comments=self.comments,
                    dtype=float,
                    quotechar='"' if self.delimiter == "," else None,
                )
        except ValueError:
            self._diagnose(number, text, allowed, width)
            raise AssemblyFileError(
                f"{self.path}: line {number}: cannot read the {self.what} lines"
            ) from None
        if data.size == 0:
            return None
        if width is not None and data.shape[1] != width:
            self._diagnose(number, text, allowed, width)
        return data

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

    def _data_lines(self, number, text):
        """(line number, stripped text) of every data line of a chunk: the slow path."""
        for i, line in enumerate(io.StringIO(text)):
            s = _strip(line, self.comments)
            if s:
                yield number + i, s

    def _diagnose(self, number, text, allowed, width):
        """Raise naming the first bad line of a chunk that failed to parse."""
        for line, s in self._data_lines(number, text):
            tokens = csv_fields(s) if self.delimiter == "," else s.split(self.delimiter)
            n = len(tokens)
            if allowed is not None and n not in allowed:
                raise AssemblyFileError(
                    f"{self.path}: line {line}: {self._count_message(allowed, n)}"
                )
            if width is None:
                width = n
            elif n != width:
                raise AssemblyFileError(
                    f"{self.path}: line {line}: expected {width} columns in a {self.what} "
                    f"line (as on the first one), got {n}"
                )
            for c, t in enumerate(tokens):
                try:
                    float(t)
                except ValueError:
                    raise AssemblyFileError(
                        f"{self.path}: line {line}: {t.strip()!r} in {self._column(c)} is "
                        "not a number"
                    ) from None

    def _error_in(self, number, text, i, message):
        for k, (line, _) in enumerate(self._data_lines(number, text)):
            if k == i:
                return AssemblyFileError(f"{self.path}: line {line}: {message}")
        return AssemblyFileError(f"{self.path}: line {number}: {message}")

    def line(self, row):
        """1-based file line number of data row ``row`` (re-reads one chunk: errors only)."""
        if not 0 <= row < self.n_rows:
            return self.first_line
        ends = np.cumsum([n for _, n in self._chunk_rows])
        at = int(np.searchsorted(ends, row, side="right"))
        chunk = self._chunk_rows[at][0]
        first = int(ends[at - 1]) if at else 0
        for j, (number, text) in enumerate(self.source.chunks()):
            if j == chunk:
                for i, (line, _) in enumerate(self._data_lines(number, text)):
                    if i == row - first:
                        return line
        return self.first_line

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
