"""Limits on what a file or an argument may ask for: memory, counts, JSON nesting, file kinds,
the couple stiffness.

Every reader checks what a file *declares* (sizes, shapes, nesting) against these limits
before it allocates or parses, and every command checks the counts it is given (particles,
points, realisations, worker processes) before it starts, so a hostile or mistyped input
ends in one line naming the estimate and the limit, never in an allocation that takes the
machine down or a parser that recurses out of its stack.
"""

from __future__ import annotations

import json
import math
import os
import stat

import numpy as np

from ..errors import GranboundsError, MemoryLimitError

#: deepest nesting of lists and objects accepted in a ``meta`` JSON text
MAX_META_DEPTH = 64
#: longest ``meta`` JSON text accepted, in bytes
MAX_META_BYTES = 4 * 2**20

#: memory limit in bytes; None: the memory available now (``MemAvailable`` of
#: ``/proc/meminfo``, else psutil).  Tests and batch jobs may set it lower.
memory_limit = None


#: cgroup files of a container's memory limit and use (v2, then v1)
_CGROUP = (
    ("/sys/fs/cgroup/memory.max", "/sys/fs/cgroup/memory.current"),
    (
        "/sys/fs/cgroup/memory/memory.limit_in_bytes",
        "/sys/fs/cgroup/memory/memory.usage_in_bytes",
    ),
)


def _read_int(path):
    try:
        with open(path, encoding="ascii") as fh:
            return int(fh.read().split()[0])
    except (OSError, ValueError, IndexError):
        return None  # absent, or "max": no limit


def available_memory():
    """Bytes of memory available to this process (None when it cannot be told).

    The machine's ``MemAvailable`` (else psutil's), and no more than what is left below the
    memory limit of the container (cgroup), if it has one.
    """
    if memory_limit is not None:
        return int(memory_limit)
    machine = None
    try:
        with open("/proc/meminfo", encoding="ascii") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    machine = int(line.split()[1]) * 1024
                    break
    except (OSError, ValueError, IndexError):
        pass
    if machine is None:
        try:
            import psutil

            machine = int(psutil.virtual_memory().available)
        except ImportError:  # pragma: no cover - every supported platform has one of them
            pass
    for limit_file, usage_file in _CGROUP:
        limit, usage = _read_int(limit_file), _read_int(usage_file)
        if limit is not None and usage is not None and limit < 2**60:
            left = max(limit - usage, 0)
            machine = left if machine is None else min(machine, left)
            break
    return machine


def format_bytes(n):
    """``n`` bytes as text with a binary prefix: ``'14.6 TiB'``."""
    n = float(n)
    for unit in ("B", "KiB", "MiB", "GiB", "TiB", "PiB"):
        if abs(n) < 1024 or unit == "PiB":
            return f"{n:.0f} {unit}" if unit == "B" else f"{n:.3g} {unit}"
        n /= 1024
    raise AssertionError("unreachable")  # pragma: no cover


def check_memory(estimate, what):
    """Raise :class:`MemoryLimitError` if ``estimate`` bytes exceed the available memory.

    Parameters
    ----------
    estimate : float
        Bytes the operation is expected to need.
    what : str
        The operation, for the message (``"reading x.npy of A.npz"``).
    """
    limit = available_memory()
    if limit is not None and estimate > limit:
        raise MemoryLimitError(
            f"{what} needs about {format_bytes(estimate)} of memory, more than the "
            f"{format_bytes(limit)} available"
        )


class CountLimitError(GranboundsError, ValueError):
    """A count (of points, realisations, sizes ...) outside the range a command accepts."""


def check_count(value, name, minimum=1, maximum=None, why=None):
    """Refuse a count that is not an integer in ``[minimum, maximum]``.

    Parameters
    ----------
    value : int
    name : str
        How the caller named it (``"--points"``), for the message.
    minimum, maximum : int, optional
        ``maximum`` None: no upper limit.
    why : str, optional
        Why the upper limit is what it is, appended to the message.

    Raises
    ------
    CountLimitError
    """
    if isinstance(value, bool) or int(value) != value:
        raise CountLimitError(f"{name} must be an integer, got {value!r}")
    if value < minimum:
        raise CountLimitError(f"{name} must be >= {minimum}, got {value}")
    if maximum is not None and value > maximum:
        reason = f" ({why})" if why else ""
        raise CountLimitError(f"{name} must be <= {maximum:,}{reason}, got {value:,}")
    return int(value)


#: most couple stiffnesses of one ``rotation`` sweep: each is an exact solve and the bounds
#: of the whole assembly (Fig. 3 of the paper has 17)
MAX_ROTATION_POINTS = 1000
#: most points (Gamma x lambda x realisation) of one sweep; each is a full analysis and a
#: point file (the paper's grid has 81)
MAX_SWEEP_POINTS = 100_000
#: most particle numbers of one finite-size study, and packings per number
MAX_FINITE_SIZES = 100
MAX_FINITE_SIZE_REALISATIONS = 1000

#: memory of one worker process of a sweep before its analysis: the interpreter with NumPy,
#: SciPy and granbounds loaded (measured: 140 MiB with a 2,000-disk analysis done)
PROCESS_BYTES = 128 * 2**20
#: peak memory of one analysis per particle, by dimension (measured: 4.1-4.5 kB a disk at
#: 20,000-80,000 disks; 26-33 kB a sphere at 2,700-12,000 spheres, growing with the fill-in
#: of the factorisation); more than the generation of the packing needs
ANALYSIS_BYTES_PER_PARTICLE = {2: 5_000, 3: 40_000}


def analysis_memory(n_particles, dim=2):
    """Bytes the analysis of ``n_particles`` disks (``dim`` 2) or spheres (3) needs."""
    return ANALYSIS_BYTES_PER_PARTICLE[3 if dim == 3 else 2] * int(n_particles)


def check_processes_memory(n_particles, dim=2, processes=1, what=None, option=None):
    """Refuse, before it starts, work whose analyses do not fit in the available memory.

    Parameters
    ----------
    n_particles : int
        Particles of one analysis.
    dim : {2, 3}
    processes : int
        Analyses running at once: 0 for one in this process, else the worker processes
        (each a new interpreter, :data:`PROCESS_BYTES`, plus its analysis).
    what : str, optional
        The work, for the message.
    option : str, optional
        The option that sets the number of processes (``"--workers"``), for the advice.

    Raises
    ------
    MemoryLimitError
        With the estimate, the memory available and, for several processes, how many fit.
    """
    one = analysis_memory(n_particles, dim)
    processes = int(processes)
    each = one if processes == 0 else PROCESS_BYTES + one
    total = each * max(processes, 1)
    limit = available_memory()
    if limit is None or total <= limit:
        return
    kind = "spheres" if dim == 3 else "disks"
    what = what or f"analysing {int(n_particles):,} {kind}"
    if processes > 1:
        what += f" in {processes:,} processes at once"
        fit = int(limit // each)
        if fit < 1:
            hint = f"; one process needs {format_bytes(each)}"
        else:
            hint = f"; at most {fit:,} such process(es) fit"
            if option:
                hint += f": use {option} {fit}"
    else:
        hint = ""
    raise MemoryLimitError(
        f"{what} needs about {format_bytes(total)} of memory, more than the "
        f"{format_bytes(limit)} available{hint}"
    )


def check_regular_file(path, kind="file"):
    """``os.stat`` of ``path``, refusing what is not a regular file before it is opened.

    A named pipe or a device would block or never end; a directory cannot be read.

    Raises
    ------
    FileNotFoundError, PermissionError, OSError
        From :func:`os.stat` (the caller turns them into its own message).
    IsADirectoryError
        ``path`` is a directory.
    NotRegularFileError
        ``path`` is a pipe, socket or device.
    """
    st = os.stat(path)
    if stat.S_ISDIR(st.st_mode):
        raise IsADirectoryError(path)
    if not stat.S_ISREG(st.st_mode):
        if stat.S_ISFIFO(st.st_mode):
            what = "a named pipe"
        elif stat.S_ISSOCK(st.st_mode):
            what = "a socket"
        elif stat.S_ISCHR(st.st_mode) or stat.S_ISBLK(st.st_mode):
            what = "a device"
        else:
            what = "not a regular file"
        raise NotRegularFileError(f"{path}: is {what}, not a regular {kind}")
    return st


class NotRegularFileError(GranboundsError, OSError):
    """A path names a pipe, socket or device where a regular file is needed."""


def json_depth(text):
    """Deepest nesting of ``[`` / ``{`` outside JSON strings (vectorised scan, no recursion).

    A quote is escaped when an odd number of backslashes precedes it; brackets between an
    opening and a closing quote belong to a string and are not counted.
    """
    b = np.frombuffer(text.encode("utf-8", "surrogatepass"), np.uint8)
    if b.size == 0:
        return 0
    idx = np.arange(b.size)
    backslash = b == ord("\\")
    # length of the run of backslashes just before each position
    last_other = np.maximum.accumulate(np.where(backslash, -1, idx))
    run_before = np.empty(b.size, np.int64)
    run_before[0] = 0
    run_before[1:] = idx[:-1] - last_other[:-1]
    quote = (b == ord('"')) & (run_before % 2 == 0)
    in_string = (np.cumsum(quote) % 2 == 1) | quote
    step = np.zeros(b.size, np.int64)
    outside = ~in_string
    step[outside & ((b == ord("[")) | (b == ord("{")))] = 1
    step[outside & ((b == ord("]")) | (b == ord("}")))] = -1
    return int(max(0, np.cumsum(step).max()))


class JSONLimitError(ValueError):
    """A JSON text nests deeper or is longer than the limits allow."""


def load_json(text, max_depth=None, max_bytes=None):
    """``json.loads(text)`` after checking its size and nesting depth.

    Raises
    ------
    JSONLimitError
        More than ``max_bytes`` (default :data:`MAX_META_BYTES`) or nested deeper than
        ``max_depth`` (default :data:`MAX_META_DEPTH`).
    ValueError
        Not valid JSON.
    """
    max_depth = MAX_META_DEPTH if max_depth is None else max_depth
    max_bytes = MAX_META_BYTES if max_bytes is None else max_bytes
    if isinstance(text, bytes):
        text = text.decode("utf-8", "replace")
    size = len(text.encode("utf-8", "surrogatepass"))
    if size > max_bytes:
        raise JSONLimitError(
            f"{format_bytes(size)} of JSON, more than the {format_bytes(max_bytes)} allowed"
        )
    depth = json_depth(text)
    if depth > max_depth:
        raise JSONLimitError(f"JSON nested {depth} deep, more than the {max_depth} allowed")
    try:
        return json.loads(text)
    except RecursionError:  # pragma: no cover - the depth check comes first
        raise JSONLimitError("JSON nested too deep") from None


#: Largest finite couple stiffness, in units of ``kn R_avg^2``.  The rotating systems lose
#: accuracy like ``eps k_omega / (kn R^2)`` (the exact solves' energy against their stress
#: tensor: 5e-9 at 1e10 in 2D, 1e-7 in 3D; 5e-7 at 1e12, where the 3D local adjustment
#: loses its displacements and the factorisation fails beyond 1e15), while the moduli differ
#: from those at ``k_omega = inf`` by ``c kn R^2 / k_omega`` relative (2.5e-12 at 1e10 on
#: 1,860 disks; :data:`K_OMEGA_INF_CONSTANT`): beyond it, ``inf`` is the answer.
K_OMEGA_SCALED_MAX = 1e10

#: The largest ``c`` measured in ``|M(k_omega) / M(inf) - 1| = c kn R_avg^2 / k_omega`` over
#: the six estimates, at ``k_omega / (kn R_avg^2)`` from 1e2 to 1e8 (constant to 4 digits from
#: 1e4): 0.75 (exact moduli) and 0.28 (bounds) on 1,000 random disks at Gamma 4.5, 0.27 and
#: 0.27 on 512 random spheres at Gamma 7, 0.094 and 0.059 on a 500-disk packing at Gamma 4.
K_OMEGA_INF_CONSTANT = 0.75


def couple_stiffness_unit(pruned):
    """``kn R_avg^2`` (mean kn, mean radius) of an assembly without rattlers: the unit of
    ``k_omega`` in Fig. 3 and in :data:`K_OMEGA_SCALED_MAX`."""
    kn, _ = pruned.contact_stiffness()
    return float(np.mean(kn)) * float(np.mean(pruned.r)) ** 2


def scaled_couple_stiffness(pruned, k_omega):
    """``k_omega / (kn R_avg^2)`` (:func:`couple_stiffness_unit`)."""
    return k_omega / couple_stiffness_unit(pruned)


def check_k_omega_range(pruned, k_omega):
    """Refuse a finite ``k_omega`` above :data:`K_OMEGA_SCALED_MAX` ``kn R_avg^2``.

    Parameters
    ----------
    pruned : Assembly
        Rattlers removed (as analysed).
    k_omega : float

    Raises
    ------
    GranboundsError
        With the scaled value and the advice to use ``inf``.
    """
    if not math.isfinite(k_omega) or k_omega == 0:
        return
    scaled = scaled_couple_stiffness(pruned, k_omega)
    if scaled > K_OMEGA_SCALED_MAX:
        raise GranboundsError(
            f"k_omega = {k_omega:g} is {scaled:.3g} kn R_avg^2, above the "
            f"{K_OMEGA_SCALED_MAX:g} up to which finite couple stiffnesses are solved "
            "accurately; use k_omega = inf (the moduli approach their values there like "
            "kn R_avg^2 / k_omega)"
        )
