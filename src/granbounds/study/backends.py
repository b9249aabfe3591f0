"""Where a sweep's points run: local worker processes, this process, or a Dask cluster.

Workers never write files: they receive their packing as an argument and return plain
dicts.  A local worker ignores Ctrl-C (the parent handles it and stops the workers) and ends
when its parent dies, even by SIGKILL, so no orphan is left behind.
"""

from __future__ import annotations

import concurrent.futures as cf
import multiprocessing
import os
import signal
import sys
import threading
import time

from .records import SweepError

#: how long to try to reach a Dask scheduler given by address
CONNECT_TIMEOUT = "10s"

PARENT_POLL = 0.5
_PR_SET_PDEATHSIG = 1


def _exit_with_parent(parent_pid, poll=PARENT_POLL):
    """End this process (exit code 1) as soon as ``parent_pid`` is no longer its parent.

    On Linux the kernel sends SIGKILL when the parent dies (``prctl(PR_SET_PDEATHSIG)``); on
    every system a daemon thread also polls ``os.getppid()`` (a child whose parent died is
    adopted by another process), which also covers a parent that died before the ``prctl``.
    """
    if sys.platform.startswith("linux"):
        try:
            import ctypes

            libc = ctypes.CDLL(None, use_errno=True)
            libc.prctl(_PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0)
        except (OSError, AttributeError):  # pragma: no cover - no prctl: the thread remains
            pass

    def watch():
        while os.getppid() == parent_pid:
            time.sleep(poll)
        os._exit(1)

    if os.getppid() != parent_pid:
        os._exit(1)
    threading.Thread(target=watch, daemon=True, name="parent-watchdog").start()


def _worker_init(parent_pid):
    """Worker initialiser: Ctrl-C is the parent's to handle (it stops the workers), and the
    worker exits when the parent dies (even by SIGKILL), leaving no orphan behind."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    _exit_with_parent(parent_pid)


class Serial(cf.Executor):
    """Runs every task at once in this process (``workers=0``; tests and debugging)."""

    def submit(self, fn, /, *args, **kwargs):
        """Run ``fn`` now; a finished future with its result or exception."""
        fut = cf.Future()
        try:
            fut.set_result(fn(*args, **kwargs))
        except Exception as exc:  # noqa: BLE001 - handed to the caller through the future
            fut.set_exception(exc)
        return fut


class Backend:
    """An executor plus a way to ship a large object to the workers once."""

    def __init__(self, workers=None, scheduler=None):
        self.client = None
        self._own_client = False
        if scheduler is not None:
            try:
                from distributed import Client
            except ImportError:  # the optional extra granbounds[distributed]
                raise SweepError(
                    "a scheduler needs dask.distributed, which is not installed: "
                    "pip install 'granbounds[distributed]'"
                ) from None
            if isinstance(scheduler, str):
                try:
                    self.client = Client(scheduler, timeout=CONNECT_TIMEOUT)
                except (OSError, TimeoutError, ValueError) as exc:
                    raise SweepError(
                        f"cannot connect to the Dask scheduler at {scheduler}: {exc}"
                    ) from None
                self._own_client = True
            else:
                self.client = scheduler
            self.executor = self.client.get_executor(pure=False)
            self.kind = f"dask {self.client.scheduler.address}"
        elif workers == 0:
            self.executor = Serial()
            self.kind = "serial"
        else:
            n = workers or os.cpu_count() or 1
            self.executor = cf.ProcessPoolExecutor(
                max_workers=n,
                mp_context=multiprocessing.get_context("spawn"),
                initializer=_worker_init,
                initargs=(os.getpid(),),
            )
            self.kind = f"{n} local process(es)"

    def share(self, obj):
        if self.client is not None:
            return self.client.scatter(obj, broadcast=False)
        return obj

    def close(self, cancel=False):
        if self.client is None:
            if cancel:  # interrupted: stop the running tasks too (they are recomputed later)
                procs = getattr(self.executor, "_processes", None) or {}
                for proc in list(procs.values()):
                    proc.terminate()
            self.executor.shutdown(wait=not cancel, cancel_futures=cancel)
        elif self._own_client:
            self.client.close()
