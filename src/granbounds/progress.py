"""Progress of long computations, reported to a caller-supplied object (the library never prints).

Long-running functions of the library (:func:`granbounds.generate_packing`,
:func:`granbounds.study.sweep.run_sweep`, :func:`granbounds.planar.dem.dem_moduli`,
:func:`granbounds.study.report.reproduce`, :func:`granbounds.analysis.rotation.sweep_k_omega`)
take a ``progress`` argument: a :class:`Reporter`, or a plain callable that receives one
:class:`Event` per change.  They open one :class:`Task` per stage
(``reporter.task("jamming 5000 disks", unit="FIRE steps")``), advance it and close it; short
remarks (a damaged file recomputed, a plan) go to :meth:`Reporter.note`.  The command line
turns these into a progress bar on a terminal and timestamped lines in a log
(``granbounds.cli._progress``).

Examples
--------
>>> events = []
>>> with as_reporter(events.append).task("points", total=2) as task:
...     task.update()
...     task.update()
>>> [e.kind for e in events]
['start', 'update', 'update', 'end']
"""

from __future__ import annotations

import time
from dataclasses import dataclass


@dataclass(frozen=True)
class Event:
    """One change of a task, as a callable reporter receives it.

    Attributes
    ----------
    kind : {"start", "update", "status", "end", "note"}
    name : str
        The task's name (the text, for ``"note"``).
    done : int
        Units done so far.
    total : int or None
        Units in the task, None when unknown.
    unit : str
    status : str
        The task's latest status text ("" if none).
    elapsed : float
        Seconds since the task started.
    """

    kind: str
    name: str
    done: int = 0
    total: int | None = None
    unit: str = ""
    status: str = ""
    elapsed: float = 0.0


class Task:
    """One stage of a computation; this base class records its state and shows nothing.

    Use as a context manager, or call :meth:`close`.
    """

    def __init__(self, name, total=None, unit="", reporter=None):
        self.name = str(name)
        self.total = None if total is None else int(total)
        self.unit = str(unit)
        self.done = 0
        self.status = ""
        self.closed = False
        self.t0 = time.monotonic()
        self._reporter = reporter

    @property
    def elapsed(self):
        return time.monotonic() - self.t0

    def update(self, n=1):
        """Advance by ``n`` units."""
        self.done += int(n)
        self._emit("update")

    def set_status(self, text):
        """Replace the status text (e.g. the current residual)."""
        self.status = str(text)
        self._emit("status")

    def close(self):
        if not self.closed:
            self.closed = True
            self._emit("end")

    def event(self, kind):
        return Event(kind, self.name, self.done, self.total, self.unit, self.status, self.elapsed)

    def _emit(self, kind):
        if self._reporter is not None:
            self._reporter.handle(self, kind)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False


class Reporter:
    """Receives the progress of the library; the base class ignores it.

    Subclasses override :meth:`handle` (every change of every task) and :meth:`note`.
    """

    def task(self, name, total=None, unit=""):
        """Open a :class:`Task` (a stage) of ``total`` units (None: unknown)."""
        task = Task(name, total, unit, self)
        self.handle(task, "start")
        return task

    def handle(self, task, kind):
        """``task`` changed: ``kind`` is ``"start"``, ``"update"``, ``"status"`` or ``"end"``."""

    def note(self, text):
        """A one-line remark (a file recomputed, what a command is about to do)."""


class CallbackReporter(Reporter):
    """Hands every change to ``callback(event)`` (an :class:`Event`)."""

    def __init__(self, callback):
        self.callback = callback

    def handle(self, task, kind):
        self.callback(task.event(kind))

    def note(self, text):
        self.callback(Event("note", str(text)))


#: the reporter that ignores everything
SILENT = Reporter()


def as_reporter(progress):
    """The :class:`Reporter` of a ``progress`` argument.

    ``None`` or ``False``: :data:`SILENT`; a :class:`Reporter`: itself; a callable: a
    :class:`CallbackReporter`; ``True`` (the older boolean switch): the command line's
    reporter on standard error (a bar on a terminal, timestamped lines otherwise).
    """
    if progress is None or progress is False:
        return SILENT
    if isinstance(progress, Reporter):
        return progress
    if progress is True:
        from .cli._progress import stderr_reporter

        return stderr_reporter()
    if callable(progress):
        return CallbackReporter(progress)
    raise TypeError(f"progress must be a Reporter, a callable or None, got {progress!r}")
