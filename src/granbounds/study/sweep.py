"""Sweeps over coordination number Gamma and stiffness ratio lambda (sec. 6, Fig. 5).

A sweep is a grid of *points* ``(Gamma, realisation, lambda)``.  One packing is made per
``(Gamma, realisation)`` and reused for every lambda (its file is cached in
``DIR/assemblies/``); each point is one call of :func:`granbounds.analysis.moduli.analyze` at
``kn = 1``, ``kt = lambda`` (one factorisation of the particle network and one of the polygon
network, reused for the loadings K, G_pure and G_simple).  Every finished point is written
atomically to ``DIR/points/`` as one JSON file, so an interrupted sweep resumes where it
stopped; ``DIR/results.csv`` and ``DIR/results.json`` are rebuilt from the point files.

Points run on local worker processes (:class:`concurrent.futures.ProcessPoolExecutor`) or on
a Dask distributed cluster (``scheduler=ADDRESS`` or a ``distributed.Client``).  Only the
calling process writes files: workers receive the packing as an argument and return plain
dicts, so a cluster needs no shared file system.

The paper's grid (sec. 6.1: "nine different isotropic assemblies with average coordination
numbers Gamma in the range 4-6, and for each ... nine different stiffness ratios lambda in the
range 0.05-1.0"; the values themselves are not listed) is taken as

* ``PAPER_GAMMAS`` = 4, 4.25, ..., 6 (equal steps of 0.25),
* ``PAPER_LAMBDAS`` = 0.05, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.8, 1.0 (denser at small lambda,
  where the moduli change fastest),

at ``N = 50,000`` particles.
"""

from __future__ import annotations

import concurrent.futures as cf
import json
import math
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .._moved import moved
from ..analysis.moduli import ESTIMATES
from ..core.assembly import Assembly
from ..core.files import atomic_write_text
from ..errors import GranboundsError
from ..progress import as_reporter
from .backends import CONNECT_TIMEOUT, _exit_with_parent
from .backends import Backend as _Backend
from .records import (
    CERTIFIED,
    COLUMNS,
    MODULI,
    MODULI_3D,
    STAGES,
    SweepError,
    estimate_columns,
    flat_row,
    moduli_names,
    results_document,
    table_csv,
    write_tables,
)

#: the tables and the records' names live in :mod:`.records`, the workers in :mod:`.backends`
__all__ = [
    "CERTIFIED",
    "CONNECT_TIMEOUT",
    "COLUMNS",
    "MODULI",
    "MODULI_3D",
    "STAGES",
    "Grid",
    "SweepError",
    "SweepResult",
    "_exit_with_parent",
    "analyze_point",
    "collect",
    "estimate_columns",
    "flat_row",
    "make_assembly",
    "moduli_names",
    "results_document",
    "run_sweep",
    "table_csv",
    "write_tables",
]

PAPER_GAMMAS = (4.0, 4.25, 4.5, 4.75, 5.0, 5.25, 5.5, 5.75, 6.0)
PAPER_LAMBDAS = (0.05, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.8, 1.0)
PAPER_N = 50_000
#: default Gamma grid of a 3D sweep (sphere packings bond to Gamma in [4, 10])
GAMMAS_3D = (4.0, 5.0, 6.0, 7.0, 8.0, 9.0, 10.0)
GAMMA_RANGE = (3.0, 6.0)
#: coordination numbers a packing of each dimension can be bonded to
GAMMA_RANGES = {2: GAMMA_RANGE, 3: (4.0, 10.0)}
DIMS = (2, 3)
MIN_PARTICLES = 16


def _tag(generator, dim):
    """Generator part of cache and point file names: 3D files never share a 2D name."""
    return generator if dim == 2 else f"{generator}_3d"


# --- packings ------------------------------------------------------------------------------


GENERATORS = ("auto", "packing", "random_network")


def packing_generator(generator="auto"):
    """Name of the packing generator :func:`make_assembly` uses.

    ``"auto"`` is ``"packing"`` when :func:`granbounds.planar.packing.generate_packing` is
    importable, else ``"random_network"`` (:func:`granbounds.planar.triangulation.random_network`,
    a
    random planar network rather than a packing).
    """
    if generator not in GENERATORS:
        raise SweepError(f"generator must be one of {', '.join(GENERATORS)}, got {generator!r}")
    if generator != "auto":
        return generator
    try:
        from ..planar.packing import generate_packing  # noqa: F401
    except ImportError:
        return "random_network"
    return "packing"


def make_assembly(n, gamma, seed=0, cv=None, aspect=1.0, generator="auto", dim=2):
    """One assembly of ``n`` particles with coordination number close to ``gamma``.

    The packing generator :func:`granbounds.planar.packing.generate_packing` when available (or
    ``generator="packing"``), otherwise the test network
    :func:`granbounds.planar.triangulation.random_network` (2D only).  With ``dim=3`` a jammed
    sphere packing (``generate_packing(n, gamma, dim=3)``).  The generator's name and the
    generation time are added to ``meta["sweep"]``.
    """
    t0 = time.perf_counter()
    generator = packing_generator(generator)
    if dim not in DIMS:
        raise SweepError(f"dim must be 2 or 3, got {dim!r}")
    if dim == 3 and generator != "packing":
        raise SweepError(
            f"generator {generator!r} makes only 2D networks: a 3D sweep needs 'packing'"
        )
    if generator == "packing":
        from ..planar.packing import generate_packing

        kwargs = {} if cv is None else {"cv": cv}
        if dim == 3:
            kwargs["dim"] = 3
        else:
            kwargs["aspect"] = aspect
        assembly = generate_packing(n, gamma, seed=seed, progress=False, **kwargs)
    else:
        from ..planar.triangulation import random_network

        assembly = random_network(n, gamma, seed=seed)
    meta = dict(assembly.meta)
    meta["sweep"] = {
        "generator": generator,
        "n": int(n),
        "gamma_target": float(gamma),
        "dim": int(dim),
        "seed": int(seed),
        "seconds": time.perf_counter() - t0,
    }
    return Assembly(
        box=assembly.box,
        x=assembly.x,
        r=assembly.r,
        contacts=assembly.contacts,
        shift=assembly.shift,
        normal=assembly.normal,
        kn=assembly.kn,
        kt=assembly.kt,
        meta=meta,
    )


# --- the grid ------------------------------------------------------------------------------


def _values(name, values):
    try:
        out = [float(v) for v in values]
    except (TypeError, ValueError):
        raise SweepError(f"{name} must be numbers, got {values!r}") from None
    if not out:
        raise SweepError(f"the {name} grid is empty")
    for v in out:
        if not math.isfinite(v):
            raise SweepError(f"{name} must be finite, got {v}")
    unique = tuple(dict.fromkeys(out))
    if len(unique) < len(out):
        twice = sorted({v for v in out if out.count(v) > 1})
        raise SweepError(
            f"{name} {', '.join(repr(v) for v in twice)} given more than once: give each "
            "value once"
        )
    return unique


@dataclass(frozen=True)
class Grid:
    """The points of a sweep: every ``gamma`` x ``realisation`` x ``lambda``.

    Packing ``(gamma, realisation)`` uses the seed ``seed + realisation``.  ``dim = 3``:
    sphere packings, Gamma in [4, 10].
    """

    gammas: tuple = PAPER_GAMMAS
    lambdas: tuple = PAPER_LAMBDAS
    n: int = PAPER_N
    realisations: int = 1
    seed: int = 0
    gap: float | None = None  # also certify every point to this relative gap (bounds.py)
    dim: int = 2

    def __post_init__(self):
        set_ = object.__setattr__
        if isinstance(self.dim, bool) or self.dim not in DIMS:
            raise SweepError(f"dim must be 2 or 3, got {self.dim!r}")
        set_(self, "dim", int(self.dim))
        gammas = _values("Gamma", self.gammas)
        lo, hi = GAMMA_RANGES[self.dim]
        for g in gammas:
            if not lo <= g <= hi:
                raise SweepError(
                    f"Gamma must lie in [{lo:g}, {hi:g}]"
                    + ("" if self.dim == 2 else " in 3D")
                    + f", got {g:g}"
                )
        lambdas = _values("lambda", self.lambdas)
        for v in lambdas:
            if v < 0:
                raise SweepError(f"lambda must be >= 0, got {v:g}")
        if int(self.n) != self.n or self.n < MIN_PARTICLES:
            raise SweepError(f"N must be an integer >= {MIN_PARTICLES}, got {self.n}")
        if int(self.realisations) != self.realisations or self.realisations < 1:
            raise SweepError(f"realisations must be an integer >= 1, got {self.realisations}")
        if int(self.seed) != self.seed or self.seed < 0:
            raise SweepError(f"seed must be an integer >= 0, got {self.seed}")
        set_(self, "gammas", gammas)
        set_(self, "lambdas", lambdas)
        set_(self, "n", int(self.n))
        set_(self, "realisations", int(self.realisations))
        set_(self, "seed", int(self.seed))
        if self.gap is not None:
            if not 0 < float(self.gap) < 1:
                raise SweepError(f"gap must lie in (0, 1), got {self.gap}")
            set_(self, "gap", float(self.gap))

    @property
    def packings(self):
        """``(gamma, realisation, seed)`` of every packing."""
        return [(g, k, self.seed + k) for g in self.gammas for k in range(self.realisations)]

    @property
    def n_points(self):
        return len(self.gammas) * self.realisations * len(self.lambdas)

    def to_dict(self):
        return {
            "gammas": list(self.gammas),
            "lambdas": list(self.lambdas),
            "n": self.n,
            "realisations": self.realisations,
            "seed": self.seed,
            "gap": self.gap,
            "dim": self.dim,
        }


def exact_label(value):
    """The shortest text that reads back as exactly ``value`` (``repr`` of the float).

    ``0.3`` and ``0.3000001`` give ``"0.3"`` and ``"0.3000001"``: distinct parameters never
    share a file name.
    """
    return repr(float(value))


def packing_path(out, generator, n, gamma, seed, dim=2):
    """Cache file of one packing in ``out/assemblies/`` (named by the exact Gamma).

    3D packings are named ``GENERATOR_3d_...``: they never share a 2D packing's name.
    """
    tag = _tag(generator, dim)
    return Path(out) / "assemblies" / f"{tag}_N{n}_G{exact_label(gamma)}_s{seed}.npz"


def point_path(out, generator, n, gamma, seed, lam, gap=None, dim=2):
    """File of one finished point in ``out/points/`` (certified points are kept apart).

    The name holds the dimension (``GENERATOR_3d_...`` in 3D), the exact Gamma, lambda and
    gap (:func:`exact_label`); the record inside repeats them and is checked against them on
    reading (:func:`load_point`).
    """
    tail = "" if gap is None else f"_gap{exact_label(gap)}"
    tag = _tag(generator, dim)
    name = f"{tag}_N{n}_G{exact_label(gamma)}_s{seed}_L{exact_label(lam)}{tail}.json"
    return Path(out) / "points" / name


def _legacy_packing_path(out, generator, n, gamma, seed):
    """Name of a packing cache file written before names held exact parameters."""
    return Path(out) / "assemblies" / f"{generator}_N{n}_G{gamma:g}_s{seed}.npz"


def _legacy_point_path(out, generator, n, gamma, seed, lam, gap=None):
    tail = "" if gap is None else f"_gap{gap:g}"
    return Path(out) / "points" / f"{generator}_N{n}_G{gamma:g}_s{seed}_L{lam:g}{tail}.json"


def point_problem(record, generator, n, gamma, seed, lam, gap=None, dim=2):
    """Why ``record`` is not a valid finished point of these exact parameters (None: it is).

    A record without ``dim`` is a 2D point (written before 3D sweeps existed).
    """
    if not isinstance(record, dict):
        return "not a JSON object"
    if record.get("dim", 2) != dim:
        return f"dim is {record.get('dim', 2)!r}, not {dim!r}"
    want = {"lambda": lam, "gamma_target": gamma, "n": n, "seed": seed, "generator": generator}
    for key, value in want.items():
        if key not in record:
            return f"no {key!r}"
        if record[key] != value:
            return f"{key} is {record[key]!r}, not {value!r}"
    if record.get("gap") != gap and not (gap is None and "gap" not in record):
        return f"gap is {record.get('gap')!r}, not {gap!r}"
    moduli = record.get("moduli")
    if not isinstance(moduli, dict):
        return "no 'moduli' block"
    for m in moduli_names(dim):
        block = moduli.get(m)
        if not isinstance(block, dict):
            return f"no modulus {m!r}"
        for e in ESTIMATES:
            if e not in block or not (block[e] is None or isinstance(block[e], int | float)):
                return f"{m} {e} is missing or not a number"
        # a sweep never writes NaN or Infinity (a modulus that is not finite is refused, or
        # None): one read back means the file was damaged (JSON parsers accept both)
        for e, v in block.items():
            if isinstance(v, float) and not math.isfinite(v):
                return f"{m} {e} is {v!r}, not a finite modulus"
    return None


def load_point(out, generator, n, gamma, seed, lam, gap=None, dim=2):
    """The record of a finished point, or ``(None, reason)`` if it must be (re)computed.

    Returns ``(record, None)`` for a valid point file.  A file that cannot be parsed or
    whose record does not match the exact parameters gives ``(None, "PATH: reason")``; a
    missing file gives ``(None, None)``.  A point file of an older granbounds (rounded
    parameters in its name) is used when its record matches exactly.
    """
    path = point_path(out, generator, n, gamma, seed, lam, gap, dim=dim)
    candidates = [path]
    legacy = _legacy_point_path(out, generator, n, gamma, seed, lam, gap)
    if legacy != path and dim == 2:
        candidates.append(legacy)
    for i, p in enumerate(candidates):
        if not p.exists():
            continue
        try:
            record = json.loads(p.read_text())
        except (OSError, ValueError) as exc:
            problem = f"unreadable ({type(exc).__name__}: {exc})"
        else:
            problem = point_problem(record, generator, n, gamma, seed, lam, gap, dim=dim)
        if problem is None:
            return record, None
        if i == 0:  # a legacy file that does not match is another point's: not an error
            return None, f"{p}: {problem}"
    return None, None


def prepare_directory(out):
    """Create ``out``, ``out/assemblies`` and ``out/points`` and check they are writable."""
    out = Path(out)
    try:
        for d in (out, out / "assemblies", out / "points"):
            d.mkdir(parents=True, exist_ok=True)
        probe = out / ".write-test"
        probe.write_text("")
        probe.unlink()
    except OSError as exc:
        raise SweepError(f"cannot write to directory {out}: {exc.strerror or exc}") from None
    return out


def cached_assembly(out, n, gamma, seed, generator="auto", dim=2):
    """The packing of ``(n, gamma, seed)`` from ``out/assemblies/``, made and cached if new.

    Returns ``(assembly, generated)``.
    """
    generator = packing_generator(generator)
    path = packing_path(out, generator, n, gamma, seed, dim=dim)
    cached = find_packing(out, generator, n, gamma, seed, dim=dim)
    if cached is not None:
        return Assembly.load(cached), False
    kw = {} if dim == 2 else {"dim": dim}
    assembly = make_assembly(n, gamma, seed=seed, generator=generator, **kw)
    path.parent.mkdir(parents=True, exist_ok=True)
    assembly.save(path)
    return assembly, True


def find_packing(out, generator, n, gamma, seed, dim=2):
    """The cached packing file of these exact parameters, or None.

    A file of an older granbounds (Gamma rounded in its name) is used when the parameters
    recorded in it are exactly these (2D only).
    """
    path = packing_path(out, generator, n, gamma, seed, dim=dim)
    if path.exists():
        return path
    if dim != 2:
        return None
    legacy = _legacy_packing_path(out, generator, n, gamma, seed)
    if legacy == path or not legacy.exists():
        return None
    try:
        meta = Assembly.load(legacy).meta.get("sweep", {})
    except (GranboundsError, OSError, ValueError):
        return None
    ok = meta.get("gamma_target") == gamma and meta.get("seed") == seed and meta.get("n") == n
    return legacy if ok else None


# --- one point -----------------------------------------------------------------------------


def analyze_point(assembly, lam, solver="auto", gap=None):
    """Exact moduli and bounds of ``assembly`` at ``kn = 1``, ``kt = lam`` as a flat dict.

    The record holds the achieved Gamma and solid fraction eta of the analysed (pruned)
    network, the ``moduli`` block of :meth:`Analysis.to_json`, and the stage times.  With
    ``gap`` the certified bounds of :func:`granbounds.analysis.bounds.certified_bounds` are added
    to
    each loading (``certified_upper``, ``certified_lower``, ...), as ``analyze --gap`` does.
    """
    from ..analysis.moduli import analyze

    t0 = time.perf_counter()
    result = analyze(assembly, kn=1.0, kt=float(lam), solver=solver)
    doc = result.to_json()
    if gap is not None:
        from ..analysis.bounds import certified_bounds

        cert = certified_bounds(assembly, gap=gap, kn=1.0, kt=float(lam), rings=()).to_json()
        for name, values in cert["moduli"].items():
            if name in doc["moduli"]:
                doc["moduli"][name].update(values)
    return {
        "dim": int(assembly.dim),
        "lambda": float(lam),
        "gamma": float(result.coordination_number),
        "gamma_packing": float(assembly.coordination_number),
        "eta": float(result.solid_fraction),
        "n_particles": int(result.n_particles),
        "n_contacts": int(result.n_contacts),
        "n_removed": int(result.removed.n_removed),
        "r_avg": float(np.mean(assembly.r)),
        "moduli": doc["moduli"],
        "refused": doc["refused"],
        "bound_chain": doc["diagnostics"]["bound_chain"],
        "stage_seconds": {k: float(v) for k, v in doc["diagnostics"]["seconds"].items()},
        "seconds": time.perf_counter() - t0,
    }


def _point_task(assembly, lam, solver, gap=None):
    if gap is None:
        return analyze_point(assembly, lam, solver)
    return analyze_point(assembly, lam, solver, gap=gap)


def _packing_task(n, gamma, seed, generator, dim=2):
    kw = {} if dim == 2 else {"dim": dim}
    return make_assembly(n, gamma, seed=seed, generator=generator, **kw)


# --- execution -----------------------------------------------------------------------------


#: seconds between two checks of a worker that its parent process is still alive
@dataclass
class SweepResult:
    """What a sweep did: the table rows and how many points were computed or reused."""

    grid: Grid
    out: Path
    generator: str
    rows: list
    n_computed: int
    n_reused: int
    n_generated: int
    seconds: float
    backend: str
    errors: list = field(default_factory=list)
    damaged: list = field(default_factory=list)

    def to_dict(self):
        return {
            "grid": self.grid.to_dict(),
            "generator": self.generator,
            "n_points": len(self.rows),
            "n_computed": self.n_computed,
            "n_reused": self.n_reused,
            "n_generated": self.n_generated,
            "seconds": self.seconds,
            "backend": self.backend,
        }


def run_sweep(
    grid, out, workers=None, scheduler=None, progress=None, solver="auto", generator="auto"
):
    """Run (or resume) a sweep and rebuild ``out/results.csv`` and ``out/results.json``.

    Parameters
    ----------
    grid : Grid
    out : str or path-like
        Output directory (created); packings go to ``out/assemblies/``, points to
        ``out/points/``.
    workers : int, optional
        Local worker processes (default: the number of cores); 0 runs every task in this
        process.  Workers exit when this process dies.
    scheduler : str or distributed.Client, optional
        Run on a Dask cluster instead of local processes.
    progress : Reporter or callable, optional
        Receives the stage "packings + points" and a note for every point file that is
        damaged or does not match its parameters (it is recomputed); see
        :mod:`granbounds.progress`.
    solver : str
        Sparse solver back end (:mod:`granbounds.network.solve`).
    generator : {"auto", "packing", "random_network"}
        See :func:`make_assembly`; part of the cache and point file names.

    Returns
    -------
    SweepResult
        ``damaged`` lists the point files that were recomputed, with the reason.

    Raises
    ------
    SweepError
        The directory is not writable, or points failed (the others are kept; rerun to retry).
    """
    t0 = time.perf_counter()
    reporter = as_reporter(progress)
    out = prepare_directory(out)
    generator = packing_generator(generator)
    todo, damaged = missing_points(grid, out, generator)
    for problem in damaged:
        reporter.note(f"point file {problem}: recomputing it")
    n_generated = n_computed = 0
    errors = []
    backend = "none (every point already computed)"
    if todo:
        n_generated, n_computed, errors, backend = _execute(
            grid, out, generator, todo, workers, scheduler, reporter, solver
        )
    rows = collect(grid, out, generator)
    write_tables(rows, out, grid, generator)
    result = SweepResult(
        grid=grid,
        out=out,
        generator=generator,
        rows=rows,
        n_computed=n_computed,
        n_reused=grid.n_points - sum(len(v) for v in todo.values()),
        n_generated=n_generated,
        seconds=time.perf_counter() - t0,
        backend=backend,
        errors=errors,
        damaged=damaged,
    )
    if errors:
        what, key, exc = errors[0]
        raise SweepError(
            f"{len(errors)} task(s) of the sweep failed, first: {what} Gamma={key[0]:g} "
            f"seed={key[2]}: {type(exc).__name__}: {exc} (finished points are kept; rerun to "
            "retry the rest)"
        )
    return result


def missing_points(grid, out, generator):
    """The points of ``grid`` without a valid point file in ``out``.

    Returns
    -------
    todo : dict
        ``(gamma, realisation, seed)`` -> list of the lambdas to compute.
    damaged : list of str
        ``"PATH: reason"`` of every point file that exists but does not validate.
    """
    todo, damaged = {}, []
    for g, k, s in grid.packings:
        missing = []
        for lam in grid.lambdas:
            record, problem = load_point(out, generator, grid.n, g, s, lam, grid.gap, dim=grid.dim)
            if record is None:
                missing.append(lam)
                if problem:
                    damaged.append(problem)
        if missing:
            todo[(g, k, s)] = missing
    return todo, damaged


def _execute(grid, out, generator, todo, workers, scheduler, reporter, solver):
    """Generate missing packings and compute missing points; write each as it finishes."""
    cached = {
        key: find_packing(out, generator, grid.n, key[0], key[2], dim=grid.dim) for key in todo
    }
    n_gen = sum(path is None for path in cached.values())
    total = n_gen + sum(len(v) for v in todo.values())
    task = reporter.task("sweep: packings + points", total=total, unit="tasks")
    backend = _Backend(workers, scheduler)
    pending = {}  # future -> ("packing", key) or ("point", key, lam, assembly)
    errors = []
    counts = {"packing": 0, "point": 0}

    def submit(tag, fn, *args):
        fut = backend.executor.submit(fn, *args)
        if backend.kind == "serial":
            finish(fut, tag)  # done already: write it before the next task runs
        else:
            pending[fut] = tag

    def submit_points(key, assembly):
        shared = backend.share(assembly)
        for lam in todo[key]:
            extra = () if grid.gap is None else (grid.gap,)
            submit(("point", key, lam, assembly), _point_task, shared, lam, solver, *extra)

    def finish(fut, tag):
        what, key, *rest = tag
        g, _, s = key
        exc = fut.exception()
        if exc is not None:
            errors.append((what, key, exc))
            task.set_status(f"{len(errors)} failed")
        elif what == "packing":
            assembly = fut.result()
            assembly.save(packing_path(out, generator, grid.n, g, s, dim=grid.dim))
            counts["packing"] += 1
            task.set_status(f"packing Gamma {g:g} seed {s} made")
        else:
            lam, assembly = rest
            record = fut.result()
            record.update(
                gamma_target=g,
                n=grid.n,
                seed=s,
                generator=generator,
                gap=grid.gap,
                seconds_generation=assembly.meta.get("sweep", {}).get("seconds"),
            )
            atomic_write_text(
                point_path(out, generator, grid.n, g, s, lam, grid.gap, dim=grid.dim),
                json.dumps(record, indent=1, sort_keys=True) + "\n",
            )
            counts["point"] += 1
            task.set_status(f"point Gamma {g:g} lambda {lam:g} done")
        task.update(1)
        if exc is None and what == "packing":
            submit_points(key, assembly)

    try:
        for key in todo:
            g, _, s = key
            if cached[key] is not None:
                submit_points(key, Assembly.load(cached[key]))
            else:
                extra = () if grid.dim == 2 else (grid.dim,)
                submit(("packing", key), _packing_task, grid.n, g, s, generator, *extra)
        while pending:
            done, _ = cf.wait(list(pending), return_when=cf.FIRST_COMPLETED)
            for fut in done:
                finish(fut, pending.pop(fut))
    except BaseException:
        backend.close(cancel=True)
        raise
    finally:
        task.close()
    backend.close()
    return counts["packing"], counts["point"], errors, backend.kind


# --- what a sweep is about to do ------------------------------------------------------------


def collect(grid, out, generator="auto"):
    """The records of every valid finished point of ``grid`` in ``out/points/`` (grid order)."""
    generator = packing_generator(generator)
    rows = []
    for g, k, s in grid.packings:
        for lam in grid.lambdas:
            record, _ = load_point(out, generator, grid.n, g, s, lam, grid.gap, dim=grid.dim)
            if record is None:  # missing or damaged (run_sweep recomputes those)
                continue
            record["realisation"] = k
            rows.append(record)
    return rows


# the plan of a sweep moved to granbounds.study.plan (which imports this module)
__getattr__ = moved(
    __name__,
    {name: "study.plan" for name in ("estimate", "Plan", "CALIBRATION_N", "SCALING_EXPONENT")},
)[0]
