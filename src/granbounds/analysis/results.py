"""The results of an analysis: estimates of every modulus, tensors and diagnostics.

One result type for every case (2D and 3D, with and without rotation): :class:`Analysis`,
with an :class:`Estimates` per modulus; the bound chain is checked here
(:func:`check_bound_chain`).  The six estimates:

==================  ==================================================  ===============
name                field                                               principle
==================  ==================================================  ===============
``uniform_strain``  ``Delta = E l`` (eq. 9; with rotation: the best      upper (eq. 7)
                    common rotation)
``local_upper``     local adjustment of displacements (eq. 21)          upper (eq. 7)
``exact_strain``    equilibrium, strain prescribed                      exact
``exact_stress``    compatibility, stress prescribed                    exact
``local_lower``     local adjustment of force potentials (eq. 24; in     lower (eq. 8)
                    3D: projected local forces)
``uniform_stress``  ``f = sigma h`` (eq. 10; in 3D: the minimum-norm     lower (eq. 8)
                    equilibrated forces)
==================  ==================================================  ===============
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from ..core.tensors import (
    named_loadings,
    shear_strain_modulus,
    shear_stress_modulus,
    strain_modulus,
    stress_modulus,
    stress_value,
)
from ..errors import BoundChainError
from ..network.springs import spring_ratio

ESTIMATES = (
    "uniform_strain",
    "local_upper",
    "exact_strain",
    "exact_stress",
    "local_lower",
    "uniform_stress",
)
UPPER = ("uniform_strain", "local_upper", "exact_strain")
TRIAL_ESTIMATES = ("uniform_strain", "local_upper", "local_lower", "uniform_stress")
LOWER = ("exact_stress", "local_lower", "uniform_stress")

#: Relative slack allowed in the bound chain (round-off of sums over ~1e6 contacts).
CHAIN_RTOL = 1e-9

#: Largest spring ratio that widens the bound chain's tolerance.
CHAIN_COND_CAP = 1e8


class Estimates(Mapping):
    """Named estimates of one modulus, in the units of kn; None where refused.

    The one result type for a modulus: :func:`analyze` gives the paper's six estimates
    (:data:`ESTIMATES`), :func:`~granbounds.analysis.bounds.certified_bounds` the certified and
    neighbourhood ones.  Read a value as an attribute (``m.exact_strain``) or a key
    (``m["exact_strain"]``); ``dict(m)`` and :meth:`as_dict` give all of them.

    Parameters
    ----------
    loading : str
        ``K``, ``G_pure``, ``G_simple`` or ``G``.
    **values : float or None
        Estimate name -> value.
    """

    __slots__ = ("loading", "_values")

    def __init__(self, loading, **values):
        object.__setattr__(self, "loading", loading)
        object.__setattr__(self, "_values", dict(values))

    def __getattr__(self, name):
        if name.startswith("_"):
            raise AttributeError(name)
        try:
            return self._values[name]
        except KeyError:
            raise AttributeError(
                f"no estimate {name!r} of {self.loading}; it has {', '.join(self._values)}"
            ) from None

    def __setattr__(self, name, value):
        raise AttributeError("Estimates are read-only")

    def __getitem__(self, name):
        return self._values[name]

    def __iter__(self):
        return iter(self._values)

    def __len__(self):
        return len(self._values)

    def __reduce__(self):
        return (_estimates, (self.loading, self._values))

    def __repr__(self):
        body = ", ".join(
            f"{k}={'None' if v is None else format(v, '.6g')}" for k, v in self._values.items()
        )
        return f"Estimates({self.loading}: {body})"

    def as_dict(self):
        """Every estimate, name -> value, in order."""
        return dict(self._values)

    def chain_violation(self):
        """Largest relative violation of the chain of the paper's six estimates (0 if it holds).

        ``uniform_stress <= local_lower <= exact_stress <= exact_strain <= local_upper <=
        uniform_strain``, over the estimates present and not refused.
        """
        values = [self._values.get(n) for n in ESTIMATES[::-1]]
        values = [v for v in values if v is not None]
        if not all(np.isfinite(values)):
            return np.inf
        worst = 0.0
        for lo, hi in zip(values[:-1], values[1:], strict=True):
            worst = max(worst, (lo - hi) / max(abs(hi), abs(lo), 1e-300))
        return worst


def _estimates(loading, values):
    return Estimates(loading, **values)


def shear_mean(pure, simple):
    """``G = (G_pure + G_simple)/2`` estimate by estimate (a mean of bounds is a bound)."""
    a, b = pure.as_dict(), simple.as_dict()
    return Estimates(
        "G", **{est: None if a[est] is None else 0.5 * (a[est] + b[est]) for est in ESTIMATES}
    )


@dataclass(frozen=True, eq=False)
class Analysis:
    """Moduli, bounds, tensors and diagnostics of one assembly at one (kn, kt[, k_omega]).

    Tensors are ``d^2 x d^2`` quadratic forms on the flattened loadings
    (:mod:`granbounds.core.tensors`); ``n_polygons`` is None in 3D.
    """

    n_particles: int
    n_contacts: int
    n_polygons: int
    coordination_number: float
    solid_fraction: float
    kn: float | dict
    kt: float | dict
    moduli: dict  # loading -> Estimates
    stiffness_tensor: np.ndarray  # (d^2, d^2) Cfull, primal
    compliance_tensor: np.ndarray | None  # (d^2, d^2) Dfull, dual
    trial_tensors: dict  # estimate -> (d^2, d^2)
    removed: object  # Removal
    refused: dict = field(default_factory=dict)  # estimate -> reason
    diagnostics: dict = field(default_factory=dict)

    def __repr__(self):
        m = self.moduli
        exact = " ".join(
            f"{k} {m[k].exact_strain:.6g}"
            for k in ("K", "G")
            if k in m and m[k].exact_strain is not None
        )
        return (
            f"Analysis({self.n_particles} particles, {self.n_contacts} contacts, Gamma "
            f"{self.coordination_number:.4g}, exact_strain {exact}; moduli[...] holds all "
            "estimates)"
        )

    def to_json(self):
        """The public JSON contract (docs/guide/formats.rst): plain numbers and lists; in
        3D also ``stiffness_voigt``, the 6x6 Voigt matrix of the stiffness
        (:func:`granbounds.core.tensors.voigt`)."""
        out = {
            "n_particles": self.n_particles,
            "n_contacts": self.n_contacts,
            "n_polygons": self.n_polygons,
            "coordination_number": self.coordination_number,
            "solid_fraction": self.solid_fraction,
            "kn": self.kn,
            "kt": self.kt,
            "moduli": {k: v.as_dict() for k, v in self.moduli.items()},
            "stiffness_tensor": self.stiffness_tensor.tolist(),
            "compliance_tensor": (
                None if self.compliance_tensor is None else self.compliance_tensor.tolist()
            ),
            "removed": self.removed.to_dict(),
            "refused": dict(self.refused),
            "diagnostics": self.diagnostics,
        }
        if self.stiffness_tensor.shape == (9, 9):
            from ..core.tensors import voigt

            out["stiffness_voigt"] = voigt(self.stiffness_tensor).tolist()
        return out


def stiffness_summary(k):
    """A stiffness for the results: the number, or ``{min, mean, max}`` per contact."""
    k = np.asarray(k)
    if k.ndim == 0:
        return float(k)
    return {"min": float(k.min()), "mean": float(k.mean()), "max": float(k.max())}


def make_analysis(pruned, removal, moduli, tensors, refused, diagnostics, n_polygons):
    """:class:`Analysis` of ``pruned`` with the assembly's summary figures filled in.

    ``tensors`` is ``(trial, stiffness, compliance)`` (the compliance None where it is not
    reported); the bound chain is the caller's (:func:`analysis_result`, or rotation's own
    check, which names ``k_omega``).
    """
    trial, Cfull, Dfull = tensors
    return Analysis(
        n_particles=pruned.n_particles,
        n_contacts=pruned.n_contacts,
        n_polygons=n_polygons,
        coordination_number=pruned.coordination_number,
        solid_fraction=pruned.solid_fraction,
        kn=stiffness_summary(pruned.kn),
        kt=stiffness_summary(pruned.kt),
        moduli=moduli,
        stiffness_tensor=Cfull,
        compliance_tensor=Dfull,
        trial_tensors=trial,
        removed=removal,
        refused=refused,
        diagnostics=diagnostics,
    )


def check_bound_chain(moduli, kn_c, kt_c, rigid_tangent, extra_condition=1.0, what=""):
    """Check ``uniform_stress <= local_lower <= exact_stress <= exact_strain <= local_upper
    <= uniform_strain`` for every loading; the ``bound_chain`` diagnostics, or raise.

    The slack is ``CHAIN_RTOL + 64 eps min(kn/kt, CHAIN_COND_CAP)``, at most 1.5e-6
    relative: the check can fail at every ratio.  The trial estimates are accurate to a few
    ``eps`` at any ratio (each modulus the energy of its own field, :data:`TRIAL_BASIS`;
    energies from the springs' projections; ill-conditioned blocks solved from the springs),
    and the exact solves are gated (split solve beyond
    :data:`~granbounds.network.weak.SPLIT_RATIO`, the accuracy gate); the ``eps kn/kt``
    term covers the solves' own conditioning (Cholesky of ``K`` below the split ratio).
    ``extra_condition`` multiplies it where another ratio enters the solves (the couple
    stiffness against ``kn R^2`` with rotation); ``what`` completes the message.

    Raises
    ------
    BoundChainError
        A modulus is not finite, or the chain is violated beyond the slack.
    """
    for m in moduli.values():
        for est, v in m.as_dict().items():
            if v is not None and not np.isfinite(v):
                raise BoundChainError(f"{m.loading} {est} is {v}: not a meaningful modulus")
    cond = min(spring_ratio(kn_c, kt_c), CHAIN_COND_CAP) if rigid_tangent else 1.0
    cond *= extra_condition
    tolerance = CHAIN_RTOL + 64 * np.finfo(float).eps * cond
    worst = max(m.chain_violation() for m in moduli.values())
    if worst > tolerance:
        bad = max(moduli.values(), key=lambda m: m.chain_violation())
        raise BoundChainError(
            f"the bound chain{what} fails for {bad.loading} by {worst:.3g} (relative): "
            f"{bad.as_dict()}"
        )
    return {"holds": True, "max_violation": float(worst), "tolerance": float(tolerance)}


def moduli_from_energies(E, ED, L, spec, dim):
    """Estimates of every modulus from the energies ``l_k . T . l_k`` of the loadings ``L``.

    The named moduli are diagonal entries; ``G`` (3D) sums those of an orthogonal basis of
    the deviators (``T :: P_dev``), positive terms.  The formulas are those of
    :func:`strain_modulus`, :func:`stress_modulus`, :func:`shear_strain_modulus` and
    :func:`shear_stress_modulus`.
    """
    norm2 = (L * L).sum(axis=1)
    out = {}
    for name, (kind, k) in spec["named"].items():
        values = {est: None for est in ESTIMATES}
        for est in UPPER:
            if est in E:
                w = float(E[est][k, k])
                values[est] = w / norm2[k] ** 2 if kind == "bulk" else w / (2.0 * norm2[k])
        for est in LOWER:
            if est in ED:
                values[est] = stress_value(float(ED[est][k, k]), kind, norm2[k])
        out[name] = Estimates(loading=name, **values)
    if dim == 3:
        dev = spec["deviatoric"]
        values = {est: None for est in ESTIMATES}
        for est in UPPER:
            if est in E:
                values[est] = float(sum(E[est][k, k] / norm2[k] for k in dev)) / 10.0
        for est in LOWER:
            if est in ED:
                energy = float(sum(ED[est][k, k] / norm2[k] for k in dev))  # D :: P_dev
                values[est] = 2.5 * stress_value(energy, "bulk", 1.0)  # 5 / (2 D :: P_dev)
        G = Estimates(loading="G", **values)
        return {"K": out.pop("K"), "G": G, **out}
    out["G"] = shear_mean(out["G_pure"], out["G_simple"])
    return out


def moduli_from_tensors(C, D, dim):
    """Estimates of every modulus from trial stiffnesses ``C`` and compliances ``D``.

    ``C`` maps the upper estimates (and ``exact_strain``) to d^2 x d^2 tensors, ``D`` the
    lower ones (and ``exact_stress``); a missing estimate is None.
    """
    out = {}
    named = named_loadings(dim)
    for name, (kind, e) in named.items():
        values = {est: None for est in ESTIMATES}
        for est in UPPER:
            if est in C:
                values[est] = strain_modulus(C[est], kind, e)
        for est in LOWER:
            if est in D:
                values[est] = stress_modulus(D[est], kind, e)
        out[name] = Estimates(loading=name, **values)
    if dim == 3:
        values = {est: None for est in ESTIMATES}
        for est in UPPER:
            if est in C:
                values[est] = shear_strain_modulus(C[est], dim)
        for est in LOWER:
            if est in D:
                values[est] = shear_stress_modulus(D[est], dim)
        G = Estimates(loading="G", **values)
        return {"K": out.pop("K"), "G": G, **out}
    out["G"] = shear_mean(out["G_pure"], out["G_simple"])
    return out
