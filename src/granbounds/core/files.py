"""Writing files so that nothing a user asked to save is lost: atomic writes and renames.

A regular file is written to a temporary name beside its target and renamed over it once
complete, so an interrupted write (Ctrl-C, kill, a full disk) leaves the old file, never half
a new one.  Several files of one output (a particles file and its contacts file) change
together (:func:`replace_together`).

What is not a regular file is never replaced (:func:`output_target` tells them apart):

- a symbolic link is followed, and the file it points to is replaced atomically (the link
  stays a link, pointing where it pointed);
- a character or block device (``/dev/null``, a terminal) and a named pipe are written
  through, as a shell's ``>`` would: no temporary file, no rename;
- ``/dev/stdout``, ``/dev/stderr``, ``/dev/fd/N`` (``/proc/self/fd/N``) are written to the
  process's own descriptor N, at its current position;
- a directory and a socket are refused.

Every failure is an :class:`~granbounds.errors.OutputFileError` naming the path as the
caller gave it, never a temporary file; :func:`check_output_path` finds before any work what
can be known up front (a directory, a missing or read-only directory, a read-only file).
"""

from __future__ import annotations

import os
import re
import stat
import sys
import tempfile
from dataclasses import dataclass

from ..errors import OutputFileError

#: symbolic links followed before a path is refused as a loop (Linux's own limit)
MAX_LINKS = 40

#: names of the process's own descriptors: /dev/stdin, /dev/stdout, /dev/stderr
_STD_NAMES = {"/dev/stdin": 0, "/dev/stdout": 1, "/dev/stderr": 2}
_FD_PATTERN = re.compile(r"^(?:/dev/fd|/proc/self/fd|/proc/(\d+)/fd)/(\d+)$")


@dataclass(frozen=True)
class OutputTarget:
    """Where an output goes, and how it is written.

    Attributes
    ----------
    path : str
        The output as the caller named it.
    target : str
        The file written: ``path`` with every symbolic link followed.
    kind : {"file", "stream", "descriptor"}
        ``"file"``: a regular file or a new one, replaced atomically; ``"stream"``: a
        device or a named pipe, written through; ``"descriptor"``: one of the process's
        own open descriptors (``/dev/stdout``), written through.
    fd : int or None
        The descriptor of a ``"descriptor"`` target.
    exists : bool
        Whether ``target`` exists now.
    """

    path: str
    target: str
    kind: str
    fd: int | None = None
    exists: bool = False

    def describe(self):
        """``path``, with the file a link points to when that is another."""
        if self.kind == "descriptor" or os.path.abspath(self.path) == self.target:
            return self.path
        return f"{self.path} (a link to {self.target})"


def _descriptor_of(path):
    """The descriptor an absolute, normalised path names (``/dev/stdout`` -> 1), or None."""
    if path in _STD_NAMES:
        return _STD_NAMES[path]
    m = _FD_PATTERN.match(path)
    if m is None or (m.group(1) is not None and int(m.group(1)) != os.getpid()):
        return None
    return int(m.group(2))


def output_target(path):
    """Resolve ``path`` to the file an output to it writes (see the module's notes).

    Parameters
    ----------
    path : str or path-like

    Returns
    -------
    OutputTarget

    Raises
    ------
    OutputFileError
        ``path`` is (or points to) a directory or a socket, its directory does not exist
        or is not a directory, or its links loop.
    """
    given = os.fspath(path)
    if isinstance(given, bytes):
        given = os.fsdecode(given)
    current = os.path.normpath(os.path.abspath(given))
    for _ in range(MAX_LINKS):
        fd = _descriptor_of(current)
        if fd is None:  # directories on the way may be links too (/dev/fd -> /proc/self/fd)
            head, tail = os.path.split(current)
            current = os.path.join(os.path.realpath(head), tail)
            fd = _descriptor_of(current)
        if fd is not None:
            return OutputTarget(given, current, "descriptor", fd=fd, exists=True)
        if not os.path.islink(current):
            break
        link = os.readlink(current)
        current = os.path.normpath(os.path.join(os.path.dirname(current), link))
    else:
        raise OutputFileError(given, f"more than {MAX_LINKS} symbolic links (a loop?)")
    try:
        st = os.stat(current)
    except FileNotFoundError:
        directory = os.path.dirname(current)
        if not os.path.isdir(directory):
            where = "does not exist" if not os.path.lexists(directory) else "is not a directory"
            raise OutputFileError(given, f"directory {directory} {where}") from None
        return OutputTarget(given, current, "file")
    except NotADirectoryError:
        raise OutputFileError(given, f"{os.path.dirname(current)} is not a directory") from None
    except OSError as exc:
        raise OutputFileError(given, exc.strerror or str(exc), exc.errno) from None
    if stat.S_ISDIR(st.st_mode):
        raise OutputFileError(given, "is a directory")
    if stat.S_ISSOCK(st.st_mode):
        raise OutputFileError(given, "is a socket: cannot write an output to it")
    if stat.S_ISREG(st.st_mode):
        return OutputTarget(given, current, "file", exists=True)
    return OutputTarget(given, current, "stream", exists=True)  # device or named pipe


def check_output_path(path):
    """Refuse, before any work, an output that cannot be written.

    Parameters
    ----------
    path : str or path-like

    Returns
    -------
    OutputTarget

    Raises
    ------
    OutputFileError
        As :func:`output_target`, and when the file or its directory is read-only (a
        read-only file system included) or a descriptor is not open for writing.
    """
    target = output_target(path)
    name = target.describe()
    if target.kind == "descriptor":
        _check_descriptor(target)
    elif target.kind == "stream" or target.exists:
        if not os.access(target.target, os.W_OK):
            raise OutputFileError(name, "is not writable (read-only)")
    if target.kind == "file":
        directory = os.path.dirname(target.target)
        if not os.access(directory, os.W_OK | os.X_OK):
            raise OutputFileError(name, f"directory {directory} is not writable")
    return target


def _check_descriptor(target):
    try:
        import fcntl
    except ImportError:  # pragma: no cover - not POSIX
        return
    try:
        flags = fcntl.fcntl(target.fd, fcntl.F_GETFL)
    except OSError:
        raise OutputFileError(target.path, f"descriptor {target.fd} is not open") from None
    if flags & os.O_ACCMODE == os.O_RDONLY:
        raise OutputFileError(target.path, f"descriptor {target.fd} is open for reading only")


def _write_through(target, data):
    """Write ``data`` to a device, named pipe or open descriptor: no temporary, no rename."""
    view = memoryview(data)
    try:
        if target.kind == "descriptor":
            for stream in (sys.stdout, sys.stderr):  # what Python holds goes out first
                try:
                    if stream is not None and stream.fileno() == target.fd:
                        stream.flush()
                except (AttributeError, OSError, ValueError):
                    pass
            fd, close = target.fd, False
        else:  # a named pipe blocks here until it has a reader, as with a shell's ">"
            fd, close = os.open(target.target, os.O_WRONLY | getattr(os, "O_NOCTTY", 0)), True
        try:
            while view:
                view = view[os.write(fd, view) :]
        finally:
            if close:
                os.close(fd)
    except OSError as exc:
        raise _write_error(target.path, exc) from None


def _write_error(path, exc):
    if isinstance(exc, OutputFileError):
        return exc
    reason = exc.strerror or str(exc)
    if isinstance(exc, BrokenPipeError):
        reason = "the reader closed the pipe before the output was complete"
    return OutputFileError(os.fspath(path), f"cannot write: {reason}", exc.errno)


def temporary_path(path, suffix=".part"):
    """A new empty file to be renamed onto ``path`` (see :func:`replace_together`).

    It lies beside the file ``path`` names (a link's target: same directory, so the rename
    is atomic); for a device, pipe or descriptor, which are written through, in the
    system's temporary directory.  Its mode is that of the file it replaces, else what a
    plain ``open()`` would give (``0666`` less the umask), not the ``0600`` of
    :func:`tempfile.mkstemp`.
    """
    target = output_target(path)
    regular = target.kind == "file"
    directory = os.path.dirname(target.target) if regular else None
    try:
        fd, tmp = tempfile.mkstemp(dir=directory, prefix=".tmp-", suffix=suffix)
        os.close(fd)
        if regular and target.exists:
            mode = stat.S_IMODE(os.stat(target.target).st_mode)
        else:
            umask = os.umask(0)
            os.umask(umask)
            mode = 0o666 & ~umask
        os.chmod(tmp, mode)
    except OSError as exc:
        raise _write_error(target.path, exc) from None
    return tmp


def _write_temporary(path, data):
    tmp = temporary_path(path)
    try:
        with open(tmp, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
    except BaseException as exc:
        _unlink_quietly(tmp)
        if isinstance(exc, OSError):
            raise _write_error(path, exc) from None
        raise
    return tmp


def _unlink_quietly(path):
    try:
        os.unlink(path)
    except OSError:
        pass


def atomic_write_bytes(path, data):
    """Write ``data`` to ``path``: atomically for a regular file, through for a device.

    Parameters
    ----------
    path : str or path-like
        A regular file (new or replaced through a temporary file and an atomic rename; a
        link is followed and its target replaced), or a device, named pipe or descriptor
        (written through).
    data : bytes

    Raises
    ------
    OutputFileError
        Naming ``path``, when it cannot be written or the write fails.
    """
    target = output_target(path)
    if target.kind != "file":
        _write_through(target, data)
        return
    tmp = _write_temporary(path, data)
    try:
        os.replace(tmp, target.target)
    except BaseException as exc:
        _unlink_quietly(tmp)
        if isinstance(exc, OSError):
            raise _write_error(path, exc) from None
        raise


def _copy_into(tmp, target):
    with open(tmp, "rb") as fh:
        data = fh.read()
    _write_through(target, data)


def replace_together(moves):
    """Rename the complete temporary files ``moves`` ([(tmp, final), ...]) onto their names.

    The files of one output (a particles file and its contacts file, say) must change
    together: the renames run in the order given, and when one fails the files already
    renamed are put back (from hard-link backups of the old files, or removed when there
    was none), so a failure leaves the old set, not a mix.  Only if that roll-back fails
    too can a mix remain; the two-file formats write a pair id in every file of a set so
    that their readers refuse it.

    A ``final`` that is a link has its target replaced; one that is a device, a named pipe
    or a descriptor is written through (with the temporary file's content) once every
    regular file of the set is in place.  The temporary files are always removed.

    Raises
    ------
    OutputFileError
        The first failing rename or write, naming its ``final``, after the roll-back.
    """
    done, backups, streams = [], [], []
    regular = []
    try:
        for tmp, final in moves:
            target = output_target(final)
            (regular if target.kind == "file" else streams).append((tmp, target))
        for k, (tmp, target) in enumerate(regular):
            backup = None
            if k < len(regular) - 1 and os.path.lexists(target.target):
                backup = temporary_path(target.target, suffix=".old")
                os.unlink(backup)
                try:
                    os.link(target.target, backup)
                    backups.append(backup)
                except OSError:
                    backup = None  # no hard links here: the pair id still guards
            try:
                os.replace(tmp, target.target)
            except OSError as exc:
                raise _write_error(target.path, exc) from None
            done.append((target.target, backup))
    except BaseException:
        for final, backup in reversed(done):
            try:
                if backup is not None:
                    os.replace(backup, final)
                else:
                    os.unlink(final)
            except OSError:
                pass
        for tmp, _ in moves:
            _unlink_quietly(tmp)
        raise
    finally:
        for backup in backups:
            if os.path.lexists(backup):
                _unlink_quietly(backup)
    try:
        for tmp, target in streams:
            _copy_into(tmp, target)
    finally:
        for tmp, _ in streams:
            _unlink_quietly(tmp)


def atomic_write_files(items):
    """Write several files so that they change together (see :func:`replace_together`).

    Parameters
    ----------
    items : list of tuple
        ``(path, bytes)`` pairs, written in this order; the last one is the file that names
        the set (the particles file), renamed last.
    """
    moves = []
    try:
        for path, data in items:
            moves.append((_write_temporary(path, data), os.fspath(path)))
    except BaseException:
        for tmp, _ in moves:
            _unlink_quietly(tmp)
        raise
    replace_together(moves)


def atomic_write_text(path, text):
    """Write ``text`` (UTF-8) to ``path`` (see :func:`atomic_write_bytes`)."""
    atomic_write_bytes(path, text.encode("utf-8"))
