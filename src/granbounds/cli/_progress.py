"""How the command line shows progress: one ``--quiet`` switch, a bar or timestamped lines.

Every command takes ``-q``/``--quiet`` (the older ``--no-progress`` is kept, hidden).  On a
terminal the running stage of a command is one status line on standard error, redrawn in
place (a bar when its size is known), and each finished stage leaves one line.  When
standard error is not a terminal (a batch log) every stage prints one timestamped line when
it starts, one when it ends, and one every ``GRANBOUNDS_PROGRESS_INTERVAL`` seconds
(default 10) while it runs, with no carriage returns.
"""

from __future__ import annotations

import argparse

from ..progress import (
    DEFAULT_INTERVAL,
    INTERVAL_VARIABLE,
    SILENT,
    StreamReporter,
    bar_text,
    describe,
    duration,
    interval,
    stderr_reporter,
)

__all__ = [
    "DEFAULT_INTERVAL",
    "INTERVAL_VARIABLE",
    "StreamReporter",
    "add_quiet_argument",
    "bar_text",
    "describe",
    "duration",
    "interval",
    "reporter_from_args",
    "stderr_reporter",
]


def add_quiet_argument(p):
    """``-q``/``--quiet`` (and the hidden older spelling ``--no-progress``)."""
    p.add_argument(
        "-q",
        "--quiet",
        action="store_true",
        help="no progress on standard error (results are still printed)",
    )
    p.add_argument("--no-progress", dest="quiet", action="store_true", help=argparse.SUPPRESS)


def reporter_from_args(args, stream=None):
    """The reporter of a command: silent with ``--quiet``, else :func:`stderr_reporter`."""
    if getattr(args, "quiet", False):
        return SILENT
    return stderr_reporter(f"granbounds {getattr(args, 'command', '') or ''}".rstrip(), stream)
