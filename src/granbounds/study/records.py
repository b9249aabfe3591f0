"""What a sweep's point record holds, and the tables written from the records.

A point record is a plain dict (one JSON file under ``DIR/points/``): the grid coordinates,
the assembly's figures, ``moduli`` (modulus -> estimate -> value, the JSON contract of
:func:`granbounds.analysis.moduli.analyze`) and the stage times.  ``results.csv`` (one row
a point) and ``results.json`` are rebuilt from them.
"""

from __future__ import annotations

import csv
import io
import json
import math
from pathlib import Path

from ..analysis.results import ESTIMATES
from ..core.files import atomic_write_text
from ..errors import GranboundsError


class SweepError(GranboundsError, ValueError):
    """A sweep's grid or directory is unusable, or some of its points failed."""


#: the moduli of the JSON contract, in table order
MODULI = ("K", "G_pure", "G_simple", "G")
#: the moduli of a 3D point (:mod:`granbounds.core.tensors`), in table order
MODULI_3D = (
    "K",
    "G",
    "G_pure_12",
    "G_pure_13",
    "G_pure_23",
    "G_simple_12",
    "G_simple_13",
    "G_simple_23",
)


def moduli_names(dim=2):
    """The moduli of a point of dimension ``dim``, in table order."""
    return MODULI if dim == 2 else MODULI_3D


#: analysis stages timed by ``analyze`` (``diagnostics["seconds"]``)
STAGES = (
    "topology",
    "primal_assembly",
    "primal_factor",
    "primal_solve",
    "dual_assembly",
    "dual_factor",
    "dual_solve",
    "total",
)


#: leading columns of the table, in order
COLUMNS = (
    "dim",
    "gamma_target",
    "gamma",
    "gamma_packing",
    "eta",
    "n",
    "n_particles",
    "n_contacts",
    "n_removed",
    "lambda",
    "seed",
    "realisation",
    "generator",
    "r_avg",
    "seconds",
    "seconds_generation",
)


#: certified estimates added to each loading by ``gap`` (see :func:`analyze_point`)
CERTIFIED = ("certified_lower", "certified_upper", "gap")


def estimate_columns(dim=2):
    """``<modulus>_<estimate>`` for every modulus and estimate of the JSON contract."""
    return [f"{m}_{e}" for m in moduli_names(dim) for e in ESTIMATES]


def flat_row(record):
    """One table row: the leading columns, every estimate, then the stage times."""
    row = {c: record.get(c) for c in COLUMNS}
    dim = record.get("dim", 2)  # points written before 3D sweeps are 2D
    row["dim"] = dim
    for m in moduli_names(dim):
        for e in ESTIMATES:
            row[f"{m}_{e}"] = record["moduli"].get(m, {}).get(e)
        for e in CERTIFIED:  # present when the sweep certified its points (--gap)
            if e in record["moduli"].get(m, {}):
                row[f"{m}_{e}"] = record["moduli"][m][e]
    for st in STAGES:
        row[f"seconds_{st}"] = record.get("stage_seconds", {}).get(st)
    return row


def table_csv(rows, dim=None):
    """The tidy table (one row per point, one dimension) as CSV text.

    ``dim`` defaults to that of the first row (2 when there is none).
    """
    if dim is None:
        dim = rows[0].get("dim", 2) if rows else 2
    mixed = {r.get("dim", 2) for r in rows} - {dim}
    if mixed:
        raise SweepError(f"points of dimension {sorted(mixed)} in a {dim}D table")
    buf = io.StringIO()
    names = list(COLUMNS) + estimate_columns(dim)
    certified = [
        f"{m}_{e}"
        for m in moduli_names(dim)
        for e in CERTIFIED
        if any(e in r["moduli"].get(m, {}) for r in rows)
    ]
    names += certified + [f"seconds_{s}" for s in STAGES]
    w = csv.DictWriter(buf, fieldnames=names, lineterminator="\n")
    w.writeheader()
    for r in rows:
        flat = flat_row(r)
        w.writerow(
            {
                k: ("" if v is None else repr(v) if isinstance(v, float) else v)
                for k, v in flat.items()
            }
        )
    return buf.getvalue()


def results_document(rows, grid, generator, extra=None):
    """The ``results.json`` document: parameters and every point with its ``moduli`` block."""
    doc = {
        "grid": grid.to_dict(),
        "generator": generator,
        "columns": list(COLUMNS) + estimate_columns(grid.dim),
        "points": rows,
    }
    if extra:
        doc.update(extra)
    return doc


def write_tables(rows, out, grid, generator, extra=None):
    """Write ``out/results.csv`` and ``out/results.json`` atomically."""
    out = Path(out)
    atomic_write_text(out / "results.csv", table_csv(rows, grid.dim))
    atomic_write_text(
        out / "results.json",
        json.dumps(results_document(rows, grid, generator, extra), indent=1) + "\n",
    )


def _finite(record, keys):
    return all(isinstance(record.get(k), int | float) and math.isfinite(record[k]) for k in keys)


def cached_record(path, params, compute, required=()):
    """``compute()``'s JSON result, kept in ``path`` with the ``params`` it belongs to.

    The file is reused when it holds the same parameters (and, for a dict result, finite
    numbers under the ``required`` keys); a file that cannot be read, whose parameters differ
    or that holds NaN or Infinity where a number must be is computed again.  The new record is
    written atomically (an interrupted run leaves no partial file).

    Returns
    -------
    result, reused : (object, bool)
    """
    path = Path(path)
    if path.exists():
        try:
            stored = json.loads(path.read_text())
        except (OSError, ValueError):
            stored = None
        if isinstance(stored, dict) and stored.get("params") == params and "result" in stored:
            result = stored["result"]
            if not required or (isinstance(result, dict) and _finite(result, required)):
                return result, True
    result = compute()
    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_text(path, json.dumps({"params": params, "result": result}) + "\n")
    return result, False
