"""Progress of long computations, reported to a caller-supplied object (the library never prints).

Long-running functions of the library (:func:`granbounds.generate_packing`,
:func:`granbounds.study.sweep.run_sweep`, :func:`granbounds.planar.dem.dem_moduli`,
:func:`granbounds.study.report.reproduce`, :func:`granbounds.analysis.rotation.sweep_k_omega`)
take a ``progress`` argument: a :class:`Reporter`, or a plain callable that receives one
:class:`Event` per change.  They open one :class:`Task` per stage
(``reporter.task("jamming 5000 disks", unit="FIRE steps")``), advance it and close it; short
remarks (a damaged file recomputed, a plan) go to :meth:`Reporter.note`.  The command line
turns these into a progress bar on a terminal and timestamped lines in a log
(:class:`StreamReporter`, :func:`stderr_reporter`).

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

import os
import sys
import threading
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
        return stderr_reporter()
    if callable(progress):
        return CallbackReporter(progress)
    raise TypeError(f"progress must be a Reporter, a callable or None, got {progress!r}")


# --- on standard error: a bar on a terminal, timestamped lines in a log ------------------

#: seconds between two lines of a running stage in a log (environment override)
DEFAULT_INTERVAL = 10.0
#: shortest time between two wakes of the ticker that keeps a silent stage's lines coming
TICK_FLOOR = 0.1
INTERVAL_VARIABLE = "GRANBOUNDS_PROGRESS_INTERVAL"


def interval():
    """Seconds between two log lines of one stage."""
    try:
        value = float(os.environ.get(INTERVAL_VARIABLE, DEFAULT_INTERVAL))
    except ValueError:
        return DEFAULT_INTERVAL
    return value if value >= 0 else DEFAULT_INTERVAL


def stderr_reporter(prefix="granbounds", stream=None):
    """A :class:`StreamReporter` on ``stream`` (standard error), bar or lines as it suits."""
    return StreamReporter(sys.stderr if stream is None else stream, prefix=prefix)


def _clock(seconds):
    seconds = int(round(seconds))
    h, rest = divmod(seconds, 3600)
    m, s = divmod(rest, 60)
    return f"{h}:{m:02d}:{s:02d}" if h else f"{m}:{s:02d}"


def duration(seconds):
    """``"12 s"``, ``"7 min 41 s"``, ``"1 h 24 min"``."""
    seconds = int(round(seconds))
    if seconds < 60:
        return f"{seconds} s"
    m, s = divmod(seconds, 60)
    if m < 60:
        return f"{m} min {s} s"
    h, m = divmod(m, 60)
    return f"{h} h {m} min"


def describe(task):
    """``"points 3/12 (25%), 0:41 elapsed, about 2:03 left; status"`` of a task."""
    unit = f" {task.unit}" if task.unit else ""
    if task.total:
        text = f"{task.done}/{task.total}{unit} ({100.0 * task.done / task.total:.0f}%)"
    else:
        text = f"{task.done}{unit}" if task.done else "running"
    text += f", {_clock(task.elapsed)} elapsed"
    if task.total and 0 < task.done < task.total:
        text += f", about {_clock(task.elapsed * (task.total - task.done) / task.done)} left"
    if task.status:
        text += f"; {task.status}"
    return text


def bar_text(task, width=24):
    """``"[#######.....]  3/12 points (25%), 0:41 elapsed, about 2:03 left; status"``."""
    if task.total:
        filled = int(width * min(task.done, task.total) / task.total)
        return f"[{'#' * filled}{'.' * (width - filled)}] {describe(task)}"
    return describe(task)


class StreamReporter(Reporter):
    """Progress on a text stream: a status line on a terminal, timestamped lines otherwise.

    Parameters
    ----------
    stream : text file
    prefix : str
        Start of every log line (the command).
    tty : bool, optional
        A status line redrawn in place (True) or log lines (False); default
        ``stream.isatty()``.
    every : float, optional
        Seconds between two lines of a running stage (default :func:`interval`).  In a log,
        a stage shorter than ``min(every, 1 s)`` leaves no line at all (quick commands stay
        quiet); a longer one has a start line, a line every ``every`` seconds and an end
        line.
    """

    def __init__(self, stream, prefix="granbounds", tty=None, every=None):
        self.stream = stream
        self.prefix = prefix
        if tty is None:
            isatty = getattr(stream, "isatty", None)
            tty = bool(isatty()) if isatty is not None else False
        self.tty = tty
        self.every = interval() if every is None else float(every)
        self.quiet_below = min(self.every, 1.0)
        self._lock = threading.RLock()
        self._open = {}  # task -> None (tty) or time of its last line (log), in start order
        self._thread = None
        self._wake = threading.Event()
        self._drawn = False
        self._last_draw = 0.0

    # --- output ---------------------------------------------------------------------------

    def _write(self, text):
        try:
            self.stream.write(text)
            self.stream.flush()
        except (OSError, ValueError):  # the stream is closed: nothing more to show
            self._open.clear()

    def _line(self, text):
        stamp = time.strftime("%Y-%m-%d %H:%M:%S")
        self._write(f"{stamp} {self.prefix}: {text}\n")

    def note(self, text):
        with self._lock:
            if self.tty:
                self._clear()
                self._write(f"{text}\n")
                self._draw(force=True)
            else:
                self._line(str(text))

    def handle(self, task, kind):
        with self._lock:
            if self.tty:
                self._bar(task, kind)
            else:
                self._log(task, kind)

    # --- a terminal: one status line, redrawn in place; a finished stage leaves one line ---

    def _clear(self):
        if self._drawn:
            self._write("\r\x1b[K")
            self._drawn = False

    def _draw(self, force=False):
        now = time.monotonic()
        if not self._open or (not force and now - self._last_draw < 0.2):
            return
        self._last_draw = now
        task = next(reversed(self._open))  # the innermost stage
        text = f"{task.name}: {bar_text(task)}"
        width = max(self._columns() or 100, 20) - 1
        self._drawn = True
        self._write("\r" + text[:width] + "\x1b[K")

    def _bar(self, task, kind):
        if kind == "start":
            self._open[task] = None
            self._start_ticker()
            self._draw(force=True)
        elif task in self._open:
            if kind == "end":
                del self._open[task]
                self._clear()
                if task.elapsed >= self.quiet_below:
                    done = f"{task.done} {task.unit} ".lstrip() if task.done else ""
                    status = f"; {task.status}" if task.status else ""
                    elapsed = _clock(task.elapsed)
                    self._write(f"{task.name}: done, {done}in {elapsed}{status}\n")
                self._draw(force=True)
            else:
                self._draw()

    def _columns(self):
        try:
            return os.get_terminal_size(self.stream.fileno()).columns
        except (AttributeError, OSError, ValueError):
            return 0

    def _log(self, task, kind):
        now = time.monotonic()
        if kind == "start":
            self._open[task] = None  # no line yet: a stage shorter than `quiet_below` has none
            self._start_ticker()
        if task not in self._open:
            return
        last = self._open[task]
        if kind == "end":
            del self._open[task]
            if last is not None:
                done = f"{task.done} {task.unit} ".lstrip() if task.done else ""
                status = f"; {task.status}" if task.status else ""
                self._line(f"{task.name}: done, {done}in {_clock(task.elapsed)}{status}")
        elif last is None:
            if task.elapsed >= self.quiet_below:
                what = f" ({task.total} {task.unit})".rstrip() if task.total else ""
                self._line(f"{task.name}: started{what}")
                self._open[task] = now
        elif now - last >= self.every:
            self._open[task] = now
            self._line(f"{task.name}: {describe(task)}")

    # --- a stage that does not update for a long time still shows it is alive -------------

    def _start_ticker(self):
        if self._thread is None:
            self._wake.clear()
            self._thread = threading.Thread(target=self._tick, daemon=True, name="progress")
            self._thread.start()

    def _tick(self):
        # at least TICK_FLOOR between two wakes: with ``every = 0`` (a line at every update)
        # a ticker without a floor would spin and write lines as fast as it can
        step = 0.5 if self.tty else min(max(self.every, TICK_FLOOR), 1.0)
        while not self._wake.wait(step):
            with self._lock:
                if not self._open:
                    self._thread = None
                    return
                for task in list(self._open):
                    if self.tty:
                        self._draw(force=True)  # the elapsed time moves on
                        break
                    self._log(task, "tick")
