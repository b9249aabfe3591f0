"""Writing files so that nothing a user asked to save is lost: atomic writes and renames.

A file is written to a temporary name beside its target and renamed over it once complete,
so an interrupted write (Ctrl-C, kill, a full disk) leaves the old file, never half a new
one.  Several files of one output (a particles file and its contacts file) change together
(:func:`replace_together`).
"""

from __future__ import annotations

import os
import tempfile


def temporary_path(path, suffix=".part"):
    """A new empty file beside ``path`` (same directory, so a rename is atomic).

    Its mode is what a plain ``open()`` would give (``0666`` less the umask), not the
    ``0600`` of :func:`tempfile.mkstemp`.
    """
    path = os.fspath(path)
    directory = os.path.dirname(os.path.abspath(path))
    fd, tmp = tempfile.mkstemp(dir=directory, prefix=".tmp-", suffix=suffix)
    os.close(fd)
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(tmp, 0o666 & ~umask)
    return tmp


def _write_temporary(path, data):
    tmp = temporary_path(path)
    try:
        with open(tmp, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
    except BaseException:
        _unlink_quietly(tmp)
        raise
    return tmp


def _unlink_quietly(path):
    try:
        os.unlink(path)
    except OSError:
        pass


def atomic_write_bytes(path, data):
    """Write ``data`` to ``path`` through a temporary file and an atomic rename."""
    path = os.fspath(path)
    tmp = _write_temporary(path, data)
    try:
        os.replace(tmp, path)
    except BaseException:
        _unlink_quietly(tmp)
        raise


def replace_together(moves):
    """Rename the complete temporary files ``moves`` ([(tmp, final), ...]) onto their names.

    The files of one output (a particles file and its contacts file, say) must change
    together: the renames run in the order given, and when one fails the files already
    renamed are put back (from hard-link backups of the old files, or removed when there
    was none), so a failure leaves the old set, not a mix.  Only if that roll-back fails
    too can a mix remain; the two-file formats write a pair id in every file of a set so
    that their readers refuse it.

    Raises
    ------
    OSError
        The first failing rename, after the roll-back.
    """
    done, backups = [], []
    try:
        for k, (tmp, final) in enumerate(moves):
            backup = None
            if k < len(moves) - 1 and os.path.lexists(final):
                backup = temporary_path(final, suffix=".old")
                os.unlink(backup)
                try:
                    os.link(final, backup)
                    backups.append(backup)
                except OSError:
                    backup = None  # no hard links here: the pair id still guards
            os.replace(tmp, final)
            done.append((final, backup))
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


def atomic_write_files(items):
    """Write several files so that they change together (see :func:`replace_together`).

    Parameters
    ----------
    items : list of (path, bytes)
        Written in this order; the last one is the file that names the set (the particles
        file), renamed last.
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
    """Write ``text`` (UTF-8) to ``path`` atomically."""
    atomic_write_bytes(path, text.encode("utf-8"))
