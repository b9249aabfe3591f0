"""Certified bounds: their result type, the spaces of loadings they work on, and the loops.

A certified run improves admissible fields of both sides until the rigorous bounds meet
(:mod:`granbounds.analysis.bounds`).  Here: the :class:`CertifiedBounds` result, the
:class:`Space` of loadings each side's block CG works on (the unit loadings, an orthonormal
basis of the symmetric ones, or the symmetric parts of the unit loadings) and how its
tensors become forms on the unit loadings, the record of one iteration, and the two loops
(:func:`iterate_pair`: both sides stepped together; :func:`iterate_certified`: the lower
side evaluated only when it may pay).
"""

from __future__ import annotations

import dataclasses
import json
import time
from dataclasses import dataclass, field

import numpy as np

from ..core.tensors import (
    energy_loadings,
    strain_moduli,
    stress_moduli,
    stress_value,
    symmetric_basis,
    symmetric_projector,
    unit_loadings,
)
from ..errors import GranboundsError
from .results import Estimates

#: Estimates of one modulus, in :attr:`CertifiedBounds.moduli`.
CERTIFIED = (
    "certified_lower",
    "certified_upper",
    "certified_stress_lower",
    "certified_stress_upper",
)

#: Loadings whose gap must reach the target by default: every modulus the results report
#: in 2D, K and G in 3D.
CONVERGE_ON = ("K", "G_pure", "G_simple", "G")
CONVERGE_ON_3D = ("K", "G")

PRECONDITIONERS = ("local", "amg", "none")


def default_converge_on(dim):
    return CONVERGE_ON if dim == 2 else CONVERGE_ON_3D


@dataclass(frozen=True, eq=False)
class Space:
    """The loadings one side's block CG works on, and its tensors as unit-loading forms.

    ``kind``: ``"unit"`` (the ``d^2`` unit loadings: tensors are unit forms already),
    ``"basis"`` (an orthonormal basis of the symmetric tensors, ``rows`` (s, d^2): a form
    ``T`` is ``rows^T T rows``), or ``"symmetric"`` (the symmetric parts ``sym(B_i)`` of the
    unit loadings: the form annihilates the antisymmetric ones and is a unit form already).
    ``symmetric_inverse``: a unit space whose forms annihilate the antisymmetric loadings
    (rotating particles: a rigid rotation costs nothing), inverted on the symmetric ones.
    """

    kind: str
    dim: int
    symmetric_inverse: bool = False

    @property
    def rows(self):
        d = self.dim
        if self.kind == "unit":
            return np.eye(d * d)
        if self.kind == "basis":
            return symmetric_basis(d)
        return symmetric_projector(d)

    @property
    def loadings(self):
        d = self.dim
        if self.kind == "unit":
            return unit_loadings(d)
        return self.rows.reshape(-1, d, d)

    def full(self, T):
        """``T`` as a d^2 x d^2 form on the unit loadings."""
        if self.kind == "basis":
            S = self.rows
            return S.T @ T @ S
        return T

    def inverse(self, D):
        """The stiffness bound ``D^-1`` of a trial compliance ``D`` as a unit form (on the
        symmetric tensors where the space is)."""
        if self.kind == "unit" and not self.symmetric_inverse:
            return np.linalg.inv(D)
        if self.kind == "basis":
            S = self.rows
            return S.T @ np.linalg.inv(D) @ S
        P = symmetric_projector(self.dim)
        return np.linalg.pinv(P @ D @ P, hermitian=True, rcond=1e-12)

    def coordinates(self, e):
        """A flattened loading ``e`` (symmetric where the space is) in the space's columns."""
        return self.rows @ e if self.kind == "basis" else e


def moduli_of_energies(energies, dim, kind="strain", area=1.0):
    """Moduli from the energies ``e . T . e`` (times ``area``) of the loadings of
    :func:`granbounds.core.tensors.energy_loadings` (row -> energy): the strain-controlled
    ones (``kind="strain"``) or the stress-controlled ones (``"stress"``, the energies
    complementary)."""
    L, spec = energy_loadings(dim)
    norm2 = (L * L).sum(axis=1)
    out = {}
    for name, (k, i) in spec["named"].items():
        w = energies[i]
        if kind == "strain":
            out[name] = w / (norm2[i] ** 2 * area) if k == "bulk" else w / (2.0 * norm2[i] * area)
        else:
            out[name] = area / w if k == "bulk" else norm2[i] * area / (2.0 * w)
    if dim == 2:
        out["G"] = 0.5 * (out["G_pure"] + out["G_simple"])
        return out
    dev = spec["deviatoric"]
    total = float(sum(energies[i] / norm2[i] for i in dev)) / area
    G = total / 10.0 if kind == "strain" else 2.5 * stress_value(total, "bulk", 1.0)
    return {"K": out.pop("K"), "G": G, **out}


def record_of(space_up, space_lo):
    """``record(C, D)``: loading -> ``upper``, ``lower``, ``gap`` of the strain-controlled
    moduli bounded by the trial tensors ``C`` (upper side) and ``D`` (lower side, or a tuple
    of rigorous ones: the best bound per loading)."""
    d = space_up.dim

    def record(C, D):
        up = strain_moduli(space_up.full(C), d)
        Ds = D if isinstance(D, tuple) else (D,)
        los = [strain_moduli(space_lo.inverse(Di), d) for Di in Ds]
        lo = {name: max(x[name] for x in los) for name in up}
        return {
            name: {"upper": up[name], "lower": lo[name], "gap": rel_gap(up[name], lo[name])}
            for name in up
        }

    return record


def better_of(space_lo, names):
    """``better(D_new, D_old)``: whether the new lower side is at least as good on most of
    ``names`` (both are rigorous; the better one is kept)."""
    d = space_lo.dim

    def better(D_new, D_old):
        new = strain_moduli(space_lo.inverse(D_new), d)
        old = strain_moduli(space_lo.inverse(D_old), d)
        return sum(new[n] >= old[n] for n in names) >= sum(new[n] < old[n] for n in names)

    return better


def stress_bounds(space_up, space_lo, C, D):
    """Stress-controlled moduli bounded by the trial tensors: ``1 / (e . D . e)`` (lower) and
    ``1 / (e . C^-1 . e)`` (upper)."""
    d = space_up.dim
    lower = stress_moduli(space_lo.full(D), d)
    upper = stress_moduli(space_up.inverse(C), d)
    return lower, upper


class CertificationError(GranboundsError, ValueError):
    """The bounds cannot be certified for this input (e.g. ``kt = 0``: no finite lower bound)."""


def rel_gap(upper, lower):
    return (upper - lower) / lower if lower > 0 else float("inf")


@dataclass(frozen=True, eq=False)
class TensorBounds:
    """Loewner bounds ``C_lower = inv(D_trial) <= Cfull <= C_upper = C_trial`` (4x4).

    Components ordered 11, 12, 21, 22 (flattened 2x2 loadings, as :data:`UNIT_LOADINGS`).
    """

    C_lower: np.ndarray
    C_upper: np.ndarray
    D_trial: np.ndarray
    C_trial: np.ndarray

    def directional(self, theta, kind="strain"):
        """Bounds on the directional moduli along ``theta`` (radians).

        With ``n = (cos theta, sin theta)`` and ``e`` the flattened ``n n^T``:

        - ``kind="strain"``: the uniaxial-strain modulus ``e . Cfull . e`` (normal stress
          along n per unit strain along n, all other strains zero), bounded by
          ``[e . C_lower . e, e . C_upper . e]``;
        - ``kind="stress"``: the uniaxial-stress (Young-type) modulus ``1 / (e . Dfull . e)``
          (strain along n per unit stress along n, all other stresses zero), bounded by
          ``[1 / (e . D_trial . e), 1 / (e . inv(C_trial) . e)]``.

        Returns
        -------
        lower, upper : arrays shaped like ``theta``
        """
        theta = np.asarray(theta, float)
        c, s = np.cos(theta), np.sin(theta)
        e = np.stack([c * c, c * s, c * s, s * s], axis=-1)

        def form(T):
            return np.einsum("...i,ij,...j->...", e, T, e)

        if kind == "strain":
            return form(self.C_lower), form(self.C_upper)
        if kind == "stress":
            return 1.0 / form(self.D_trial), 1.0 / form(np.linalg.inv(self.C_trial))
        raise ValueError(f"kind must be 'strain' or 'stress', got {kind!r}")

    def to_json(self):
        return {
            "C_lower": self.C_lower.tolist(),
            "C_upper": self.C_upper.tolist(),
        }


@dataclass(frozen=True, eq=False)
class CertifiedBounds:
    """Certified and hierarchical bounds of one assembly.

    Attributes
    ----------
    moduli : dict
        Loading (``K``, ``G_pure``, ``G_simple``, ``G``) ->
        :class:`~granbounds.analysis.moduli.Estimates` (the type
        :func:`~granbounds.analysis.moduli.analyze`
        returns; attribute or key access):
        ``certified_lower``/``certified_upper`` (strain-controlled modulus),
        ``certified_stress_lower``/``certified_stress_upper`` (stress-controlled modulus),
        ``gap`` (relative, strain-controlled), ``local_upper_k{k}``/``local_lower_k{k}``
        (neighbourhood adjustment with ``k`` rings; ``k = 1`` is the paper's),
        ``local_upper_scaled``/``local_lower_scaled`` (optimally scaled local fields).
    history : list of dict
        Per CG iteration (0 = the local adjustment field): loading -> ``upper``, ``lower``,
        ``gap`` of the strain-controlled modulus.
    iterations : int
    converged : bool
        The gap of every loading in ``converge_on`` is below ``gap``
        (``diagnostics["target_met"]`` says it per loading).
    seconds : float
    tensor_bounds : TensorBounds
    gap_target : float
    diagnostics : dict
    """

    moduli: dict
    history: list
    iterations: int
    converged: bool
    seconds: float
    tensor_bounds: TensorBounds
    gap_target: float
    rings: tuple
    diagnostics: dict = field(default_factory=dict)

    def __repr__(self):
        gaps = " ".join(f"{k} {v['gap']:.2g}" for k, v in self.moduli.items())
        return (
            f"CertifiedBounds(gap target {self.gap_target:g}, "
            f"{'converged' if self.converged else 'NOT converged'} after {self.iterations} "
            f"iterations: {gaps})"
        )

    def summary(self):
        """A text table: certified interval, gap and the hierarchy of local bounds."""
        ks = [1, *self.rings]
        head = f"{'':8s} {'certified lower':>15s} {'certified upper':>15s} {'gap':>9s}"
        head += "".join(f" {'local k' + str(k):>19s}" for k in ks) + f" {'local scaled':>19s}"
        lines = [
            f"certified bounds (strain-controlled moduli), target gap {self.gap_target:g}: "
            f"{'converged' if self.converged else 'NOT converged'} after {self.iterations} "
            f"block-CG iterations, {self.seconds:.2f} s",
            head,
        ]
        for name, m in self.moduli.items():
            row = f"{name:8s} {m['certified_lower']:15.8f} {m['certified_upper']:15.8f}"
            row += f" {m['gap']:9.2e}"
            for k in ks:
                row += f" [{m[f'local_lower_k{k}']:8.5f},{m[f'local_upper_k{k}']:8.5f}]"
            row += f" [{m['local_lower_scaled']:8.5f},{m['local_upper_scaled']:8.5f}]"
            lines.append(row)
        return "\n".join(lines)

    def to_json(self):
        """Plain numbers, lists and dicts (``json.dumps`` works on it)."""
        out = {
            "gap_target": self.gap_target,
            "iterations": self.iterations,
            "converged": self.converged,
            "seconds": self.seconds,
            "rings": list(self.rings),
            "moduli": {k: dict(v) for k, v in self.moduli.items()},
            "history": self.history,
            "tensor_bounds": self.tensor_bounds.to_json(),
            "diagnostics": self.diagnostics,
        }
        return json.loads(json.dumps(_finite(out)))


def _finite(obj):
    """Non-finite floats (an infinite gap target) as None: strict JSON has no Infinity."""
    if isinstance(obj, dict):
        return {k: _finite(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_finite(v) for v in obj]
    if isinstance(obj, (float, np.floating)):
        return float(obj) if np.isfinite(obj) else None
    if isinstance(obj, np.integer):
        return int(obj)
    return obj


def certified_result(final, stress, local, scaled, tensors, run, diagnostics, times):
    """The :class:`CertifiedBounds` of a finished certification (2D, rotating, 3D).

    Parameters
    ----------
    final : dict
        Loading -> ``lower``, ``upper``, ``gap`` of the final strain-controlled moduli, in
        the order of the report.
    stress : (dict, dict)
        Loading -> stress-controlled modulus of the lower-side and upper-side trial tensors
        (``certified_stress_lower``/``_upper``).
    local : dict
        ``k`` -> (upper, lower) loading -> modulus of the neighbourhood local adjustment with
        ``k`` rings, ``k = 1`` first (eqs. 21, 24).
    scaled : tuple of dict
        Upper and lower loading -> modulus of the optimally scaled local fields.
    tensors : tuple
        ``(C_lower, C_trial, D_trial)``: the certified stiffness interval
        ``C_lower = D_trial^-1 <= C <= C_trial``.
    run : tuple
        ``(history, iterations, converged, gap_target, rings)``, as the attributes of
        :class:`CertifiedBounds`.
    diagnostics : dict
        Returned with ``"seconds": times`` appended.
    times : dict
        Seconds per stage; ``times["total"]`` is the run's.
    """
    history, iterations, converged, gap_target, rings = run
    stress_lo, stress_up = stress
    up_s, lo_s = scaled
    moduli = {}
    for name, m in final.items():
        values = {
            "certified_lower": m["lower"],
            "certified_upper": m["upper"],
            "gap": m["gap"],
            "certified_stress_lower": stress_lo[name],
            "certified_stress_upper": stress_up[name],
        }
        for k, (up, lo) in local.items():
            values[f"local_upper_k{k}"] = up[name]
            values[f"local_lower_k{k}"] = lo[name]
        values["local_upper_scaled"] = up_s[name]
        values["local_lower_scaled"] = lo_s[name]
        moduli[name] = Estimates(name, **values)
    C_lower, C_trial, D_trial = tensors
    tensor_bounds = TensorBounds(
        C_lower=C_lower, C_upper=C_trial, D_trial=D_trial, C_trial=C_trial
    )
    return CertifiedBounds(
        moduli=moduli,
        history=history,
        iterations=iterations,
        converged=converged,
        seconds=times["total"],
        tensor_bounds=tensor_bounds,
        gap_target=gap_target,
        rings=rings,
        diagnostics={**diagnostics, "seconds": times},
    )


def iterate_pair(cg_up, cg_lo, record, history, done, callback, max_iter):
    """Step the block CGs of both networks together until ``done`` (or a stop).

    ``history`` holds the record of iteration 0 and gets one record per step; ``callback``
    (iteration, record) may return True to stop.  Returns ``(iterations, converged)``.
    """
    iterations = 0
    converged = done(history[-1])
    stop = callback is not None and bool(callback(0, history[-1]))
    while not (converged or stop) and iterations < max_iter:
        if cg_up.exhausted and cg_lo.exhausted:
            break
        cg_up.step()
        cg_lo.step()
        iterations += 1
        rec = record(cg_up.tensor(), cg_lo.tensor())
        history.append(rec)
        converged = done(rec)
        stop = callback is not None and bool(callback(iterations, rec))
    return iterations, converged


def iterate_certified(
    cg,
    record,
    lower,
    better,
    D_best,
    gap,
    converge_on,
    check_every,
    max_iter,
    callback,
    partner=None,
):
    """Block-CG steps of the upper side, the lower side evaluated only when it may pay.

    The lower side (a projection of the iterate's forces, the expensive part) is evaluated
    when the upper bounds alone would meet the target against the last lower bounds, when
    they move by less than a quarter of the target gap in one step, and at the latest every
    ``check_every`` steps; the better (rigorous) lower side is kept.  A ``partner`` (a block
    CG of the lower side, such as the 2D polygon network's) steps alongside: ``record`` then
    gets ``(D_best, partner.tensor())`` (both rigorous; it may take the better bound per
    loading), ``lower`` reads the partner's iterate itself, and since the partner's bounds
    stand in between evaluations, evaluations for settled upper bounds back off (1, 2, 4, ...
    steps apart, up to ``check_every``).

    Parameters
    ----------
    cg : _BlockCG
    record : callable
        ``(C, D) -> {loading: {"upper", "lower", "gap"}}``.
    lower : callable
        ``X -> D`` (trial compliance of the projected fields of the iterate ``X``).
    better : callable
        ``(D_new, D_old) -> bool``.
    D_best : array
        The lower side so far.
    gap, converge_on, check_every, max_iter, callback
        As in :func:`granbounds.analysis.bounds.certified_bounds`.
    partner : _BlockCG, optional
        A lower-side block CG stepped with ``cg``.

    Returns
    -------
    history, iterations, D_best, n_lower, t_lower
        The records from iteration 0, the steps taken, the lower side kept, the number of
        lower-side evaluations and their seconds.
    """

    def exhausted():
        return cg.exhausted and (partner is None or partner.exhausted)

    def lower_side():
        return D_best if partner is None else (D_best, partner.tensor())

    history = [record(cg.tensor(), lower_side())]

    def done(rec):
        return all(rec[name]["gap"] <= gap for name in converge_on)

    t_lower, n_lower = 0.0, 0
    iterations, since = 0, 0
    final_seen = False  # the lower side has seen the upper side's last iterate
    wait = 1  # steps between evaluations for settled upper bounds
    converged = done(history[-1])
    stop = callback is not None and bool(callback(0, history[-1]))
    while not (converged or stop) and iterations < max_iter and not exhausted():
        cg.step()
        if partner is not None:
            partner.step()
        iterations += 1
        since += 1
        rec = record(cg.tensor(), lower_side())
        # the upper bounds have (nearly) stopped moving: time to see where the lower are
        settling = all(
            history[-1][name]["upper"] - rec[name]["upper"] <= 0.25 * gap * rec[name]["upper"]
            for name in converge_on
        ) and (since >= wait)
        fresh = not final_seen  # an iterate has changed since the last evaluation
        if fresh and (done(rec) or settling or since >= check_every or cg.exhausted):
            final_seen = exhausted()
            if partner is not None:
                wait = min(2 * wait, check_every)
            tl = time.perf_counter()
            D_new = lower(cg.X)
            t_lower += time.perf_counter() - tl
            n_lower += 1
            since = 0
            # keep the better lower side: the tensors need not be ordered (both rigorous)
            if better(D_new, D_best):
                D_best = D_new
            rec = record(cg.tensor(), lower_side())
        history.append(rec)
        converged = done(rec)
        stop = callback is not None and bool(callback(iterations, rec))
    return history, iterations, D_best, n_lower, t_lower


def relaxed_result(cert, values, tensors, gap, converge_on, source):
    """``cert`` with its certified moduli and tensors replaced (the ``k_omega = inf`` limits).

    Parameters
    ----------
    cert : CertifiedBounds
    values : tuple of dict
        ``(upper, lower, stress_lower, stress_upper)`` loading -> modulus.
    tensors : tuple
        ``(C_lower, C_upper, D_trial)``.
    gap : float
    converge_on : tuple of str
    source : str
        What the bounds were computed from (``diagnostics["from"]``).
    """
    up, lo, stress_lo, stress_up = values
    C_low, C_up, D = tensors
    moduli = {}
    for name, m in cert.moduli.items():
        moduli[name] = {
            **m,
            "certified_lower": lo[name],
            "certified_upper": up[name],
            "gap": rel_gap(up[name], lo[name]),
            "certified_stress_lower": stress_lo[name],
            "certified_stress_upper": stress_up[name],
        }
    diagnostics = {
        **cert.diagnostics,
        "k_omega": "inf",
        "from": source,
        "target_met": {name: bool(m["gap"] <= gap) for name, m in moduli.items()},
    }
    return dataclasses.replace(
        cert,
        moduli={name: Estimates(name, **values) for name, values in moduli.items()},
        converged=all(moduli[name]["gap"] <= gap for name in converge_on),
        tensor_bounds=TensorBounds(C_lower=C_low, C_upper=C_up, D_trial=D, C_trial=C_up),
        diagnostics=diagnostics,
    )


def require_tangential_stiffness(kt_c, fields="equilibrated force field"):
    """Raise :class:`CertificationError` unless ``kt > 0`` on every contact (eq. 8)."""
    if not (kt_c > 0).all():
        bad = int(np.argmax(~(kt_c > 0)))
        raise CertificationError(
            f"kt = {kt_c[bad]} on contact {bad} (of the pruned assembly): the contact compliance "
            f"1/kt is infinite, so no {fields} has finite energy and there is no lower bound "
            "(eq. 8); certified bounds need kt > 0 on every contact"
        )


def check_arguments(gap, precondition, rings):
    """Validate the common arguments of the certified bounds; the rings as a tuple of ints."""
    if not gap > 0:
        raise CertificationError(f"gap must be > 0, got {gap!r}")
    if precondition not in PRECONDITIONERS:
        raise CertificationError(
            f"precondition must be one of {', '.join(PRECONDITIONERS)}, got {precondition!r}"
        )
    rings = tuple(int(k) for k in rings)
    if any(k < 2 for k in rings):
        raise CertificationError(f"rings must all be >= 2 (k = 1 is always computed), got {rings}")
    return rings
