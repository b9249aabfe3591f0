"""How the command line shows progress: one ``--quiet`` switch, a bar or timestamped lines.

Every command takes ``-q``/``--quiet`` (the older ``--no-progress`` is kept, hidden).  On a
terminal each stage of a command is a tqdm bar on standard error; when standard error is not
a terminal (a batch log) every stage prints one timestamped line when it starts, one when it
ends, and one every ``GRANBOUNDS_PROGRESS_INTERVAL`` seconds (default 10) while it runs, with
no carriage returns.
"""

from __future__ import annotations

import argparse
import os
import sys
import threading
import time

from ..progress import SILENT, Reporter

#: seconds between two lines of a running stage in a log (environment override)
DEFAULT_INTERVAL = 10.0
INTERVAL_VARIABLE = "GRANBOUNDS_PROGRESS_INTERVAL"


def add_quiet_argument(p):
    """``-q``/``--quiet`` (and the hidden older spelling ``--no-progress``)."""
    p.add_argument(
        "-q",
        "--quiet",
        action="store_true",
        help="no progress on standard error (results are still printed)",
    )
    p.add_argument("--no-progress", dest="quiet", action="store_true", help=argparse.SUPPRESS)


def interval():
    """Seconds between two log lines of one stage."""
    try:
        value = float(os.environ.get(INTERVAL_VARIABLE, DEFAULT_INTERVAL))
    except ValueError:
        return DEFAULT_INTERVAL
    return value if value > 0 else DEFAULT_INTERVAL


def stderr_reporter(prefix="granbounds", stream=None):
    """A :class:`StreamReporter` on ``stream`` (standard error), bar or lines as it suits."""
    return StreamReporter(sys.stderr if stream is None else stream, prefix=prefix)


def reporter_from_args(args, stream=None):
    """The reporter of a command: silent with ``--quiet``, else :func:`stderr_reporter`."""
    if getattr(args, "quiet", False):
        return SILENT
    return stderr_reporter(f"granbounds {getattr(args, 'command', '') or ''}".rstrip(), stream)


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


class StreamReporter(Reporter):
    """Progress on a text stream: tqdm bars on a terminal, timestamped lines otherwise.

    Parameters
    ----------
    stream : text file
    prefix : str
        Start of every log line (the command).
    tty : bool, optional
        Bars (True) or lines (False); default ``stream.isatty()``.
    every : float, optional
        Seconds between two lines of a running stage (default :func:`interval`).
    """

    def __init__(self, stream, prefix="granbounds", tty=None, every=None):
        self.stream = stream
        self.prefix = prefix
        if tty is None:
            isatty = getattr(stream, "isatty", None)
            tty = bool(isatty()) if isatty is not None else False
        self.tty = tty
        self.every = interval() if every is None else float(every)
        self._lock = threading.RLock()
        self._open = {}  # task -> tqdm bar (tty) or time of its last line (log)
        self._thread = None
        self._wake = threading.Event()

    # --- output ---------------------------------------------------------------------------

    def _line(self, text):
        stamp = time.strftime("%Y-%m-%d %H:%M:%S")
        self.stream.write(f"{stamp} {self.prefix}: {text}\n")
        self.stream.flush()

    def note(self, text):
        with self._lock:
            if self.tty:
                from tqdm import tqdm

                tqdm.write(str(text), file=self.stream)
            else:
                self._line(str(text))

    def handle(self, task, kind):
        with self._lock:
            if self.tty:
                self._bar(task, kind)
            else:
                self._log(task, kind)

    def _bar(self, task, kind):
        if kind == "start":
            from tqdm import tqdm

            self._open[task] = tqdm(
                total=task.total,
                desc=task.name,
                unit=f" {task.unit}" if task.unit else "it",
                file=self.stream,
                dynamic_ncols=True,
                leave=True,
                mininterval=0.5,
            )
            self._start_ticker()
            return
        bar = self._open.get(task)
        if bar is None:
            return
        if kind == "update":
            bar.update(task.done - bar.n)
        elif kind == "status":
            bar.set_postfix_str(task.status, refresh=False)
        elif kind == "end":
            if task.status:
                bar.set_postfix_str(task.status, refresh=False)
            bar.close()
            del self._open[task]

    def _log(self, task, kind):
        now = time.monotonic()
        if kind == "start":
            what = f" ({task.total} {task.unit})".rstrip() if task.total else ""
            self._line(f"{task.name}: started{what}")
            self._open[task] = now
            self._start_ticker()
        elif task in self._open:
            if kind == "end":
                del self._open[task]
                done = f"{task.done} {task.unit} ".lstrip() if task.done else ""
                status = f"; {task.status}" if task.status else ""
                self._line(f"{task.name}: done, {done}in {_clock(task.elapsed)}{status}")
            elif now - self._open[task] >= self.every:
                self._open[task] = now
                self._line(f"{task.name}: {describe(task)}")

    # --- a stage that does not update for a long time still shows it is alive -------------

    def _start_ticker(self):
        if self._thread is None:
            self._wake.clear()
            self._thread = threading.Thread(target=self._tick, daemon=True, name="progress")
            self._thread.start()

    def _tick(self):
        step = 0.5 if self.tty else min(self.every, 1.0)
        while not self._wake.wait(step):
            with self._lock:
                if not self._open:
                    self._thread = None
                    return
                now = time.monotonic()
                for task, value in list(self._open.items()):
                    if self.tty:
                        value.refresh()  # the elapsed time moves on
                    elif now - value >= self.every:
                        self._open[task] = now
                        self._line(f"{task.name}: {describe(task)}")
