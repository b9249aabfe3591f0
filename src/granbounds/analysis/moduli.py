"""Effective moduli and the four bounds of an assembly (docs/theory/moduli.rst).

For the loadings K, G_pure, G_simple (and G, their shear mean) six estimates are computed:

==================  ==================================================  ===============
name                field                                               principle
==================  ==================================================  ===============
``uniform_strain``  ``Delta = E l`` (eq. 9)                             upper (eq. 7)
``local_upper``     local adjustment of displacements (eq. 21)          upper (eq. 7)
``exact_strain``    equilibrium, strain prescribed                      exact
``exact_stress``    compatibility, stress prescribed                    exact
``local_lower``     local adjustment of force potentials (eq. 24)       lower (eq. 8)
``uniform_stress``  ``f = sigma h`` (eq. 10)                            lower (eq. 8)
==================  ==================================================  ===============

Each trial field is linear in the loading, so each has a 4x4 tensor (its energy as a
quadratic form); every modulus is a contraction of one of those tensors.  The tensors are
computed for the loadings of the moduli themselves (:data:`TRIAL_BASIS`: K, G_pure, G_simple
and the rotation), where a modulus is a diagonal entry, and returned for the unit loadings.
"""

from __future__ import annotations

import time
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from ..errors import (
    BoundChainError,
    FloppyNetworkError,
    GranboundsError,
    SolverError,
    TopologyError,
)
from ..network.form import Network, contact_matrices, exact_fluctuations
from ..network.weak import (
    exact_tensors,
    spring_energy,
    spring_ratio,
    spring_rhs,
    stiff_part_floppy,
)
from ..planar.faces import polygons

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

#: Flattened unit loadings of the moduli (eq. 25), components 11, 12, 21, 22.
LOADINGS = {
    "K": np.array([1.0, 0.0, 0.0, 1.0]),
    "G_pure": np.array([1.0, 0.0, 0.0, -1.0]),
    "G_simple": np.array([0.0, 1.0, 1.0, 0.0]),
}

#: The loadings the trial fields are built for: K, G_pure, G_simple and the rotation
#: ``[[0, 1], [-1, 0]]`` (rows of ``P``, ``P P^T = 2 I``).  A modulus is then the diagonal
#: entry of a trial tensor in this basis, the energy of its own field, not a contraction of
#: the tensor of the unit loadings ``B_i``: at ``kt << kn`` a unit loading's uniform or local
#: field carries tangential forces of order one (``B_11 h`` is not along the normal), its
#: complementary energy is of order ``kn/kt``, and ``e . D . e`` of order one would be the
#: difference of such entries, losing ``log10(kn/kt)`` digits.
TRIAL_BASIS = np.array(
    [LOADINGS["K"], LOADINGS["G_pure"], LOADINGS["G_simple"], [0.0, 1.0, -1.0, 0.0]]
).reshape(4, 2, 2)

#: The macroscopic rotation in the coordinates of :data:`TRIAL_BASIS`.
ROTATION_IN_BASIS = np.array([0.0, 0.0, 0.0, 1.0])

#: Relative slack allowed in the bound chain (round-off of sums over ~1e6 contacts).
CHAIN_RTOL = 1e-9

#: Largest spring ratio that widens the bound chain's tolerance.
CHAIN_COND_CAP = 1e8

#: An exact solve whose energy and flux tensors disagree by more than this is refused.
ACCURACY_LIMIT = 1e-6

#: Above this spring ratio, say whether the network is rigid only through the weak springs.
WEAK_NOTE_RATIO = 1e3


def strain_modulus(tensor, e):
    """Modulus of a strain-controlled loading: ``w/(2 e^2) = e . C . e / 4`` (eq. 25)."""
    return float(e @ tensor @ e) / 4.0


def stress_modulus(tensor, e):
    """Modulus of a stress-controlled loading: ``s^2/(2 w) = 1 / (e . D . e)`` (eq. 25)."""
    energy = float(e @ tensor @ e)
    if not energy > 0:
        raise TopologyError(
            "the network carries no load in this loading (zero complementary energy): "
            "it does not span the cell"
        )
    return 1.0 / energy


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
    """Moduli, bounds, tensors and diagnostics of one assembly at one (kn, kt)."""

    n_particles: int
    n_contacts: int
    n_polygons: int
    coordination_number: float
    solid_fraction: float
    kn: float | dict
    kt: float | dict
    moduli: dict  # loading -> Estimates
    stiffness_tensor: np.ndarray  # (4, 4) Cfull, primal
    compliance_tensor: np.ndarray | None  # (4, 4) Dfull, dual
    trial_tensors: dict  # estimate -> (4, 4)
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
        """The public JSON contract (see README): plain numbers and lists."""
        return {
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


def _stiffness_summary(k):
    k = np.asarray(k)
    if k.ndim == 0:
        return float(k)
    return {"min": float(k.min()), "mean": float(k.mean()), "max": float(k.max())}


def particle_network(assembly):
    """The primal network: particles, branch vectors, contact stiffnesses (sec. 4.1)."""
    kn, kt = assembly.contact_stiffness()
    return Network(
        n_nodes=assembly.n_particles,
        tail=assembly.contacts[:, 0],
        head=assembly.contacts[:, 1],
        vectors=assembly.branch_vectors,
        matrices=contact_matrices(assembly.normals, kn, kt),
        area=assembly.area,
    )


def polygon_network(assembly, faces):
    """The dual network: polygons, polygon vectors, contact compliances (sec. 4.2).

    Requires ``kt > 0`` on every contact (the compliance ``1/kt`` must be finite).
    """
    kn, kt = assembly.contact_stiffness()
    return Network(
        n_nodes=faces.n_polygons,
        tail=faces.left,
        head=faces.right,
        vectors=faces.polygon_vectors,
        matrices=contact_matrices(assembly.normals, 1.0 / kn, 1.0 / kt),
        area=assembly.area,
    )


#: Up to this many particles the polygon network is solved exactly by default.
DUAL_EXACT_MAX_PARTICLES = 250_000


def analyze(assembly, kn=None, kt=None, solver="auto", check_planar=True, dual_exact=None):
    """Exact moduli and the four bounds of an assembly.

    A 3D assembly (``assembly.dim == 3``) is analysed by
    :func:`granbounds.spatial.moduli3d.analyze_3d` (same result object; ``check_planar`` and
    ``dual_exact`` do not apply).

    Parameters
    ----------
    assembly : Assembly
    kn, kt : float or (M,) array, optional
        Override the contact stiffnesses stored in the assembly.
    solver : str
        Sparse solver back end (:mod:`granbounds.network.solve`).
    check_planar : bool
        Run the geometric crossing test on the contacts.
    dual_exact : bool or None
        Solve the polygon network exactly too (``exact_stress`` from the dual, and the
        duality ``Cfull @ Dfull = I`` checked and reported).  If False, ``exact_stress``
        comes from the inverse of the exact stiffness tensor, the same number by duality
        (duality, docs/theory/moduli.rst) at the cost of one factorisation fewer.  None
        (default): True up to ``DUAL_EXACT_MAX_PARTICLES`` particles.

    Returns
    -------
    Analysis

    Raises
    ------
    TopologyError, FloppyNetworkError, BoundChainError
    """
    if assembly.dim == 3:
        # spheres: no polygons; lower bounds from equilibrated forces by projection
        from ..spatial.moduli3d import analyze_3d

        return analyze_3d(assembly, kn=kn, kt=kt, solver=solver)
    times = {}
    t0 = time.perf_counter()
    if kn is not None or kt is not None:
        assembly = assembly.with_stiffness(kn=kn, kt=kt)
    assembly = assembly.in_cell_units()  # scale-free: the moduli do not change
    pruned, removal = assembly.without_rattlers(check_planar=check_planar)
    faces = polygons(pruned, check_planar=check_planar)
    times["topology"] = time.perf_counter() - t0

    if dual_exact is None:
        dual_exact = pruned.n_particles <= DUAL_EXACT_MAX_PARTICLES
    kn_c, kt_c = pruned.contact_stiffness()
    rigid_tangent = bool((kt_c > 0).all())
    refused = {}
    diagnostics = {
        "euler_characteristic": pruned.n_particles - pruned.n_contacts + faces.n_polygons,
        "dangling_contacts": int(
            ((faces.left == faces.right) & ~faces.rotated_polygon_vectors.any(axis=1)).sum()
        ),
        "degree_one_particles": int((pruned.degree == 1).sum()),
    }

    # --- particle network: upper bounds and the exact strain-controlled solution ---------
    t = time.perf_counter()
    # every tensor below is the quadratic form of the loadings TRIAL_BASIS (rows of P):
    # T_b = P T P^T; the unit-loading tensors returned are T = P^T T_b P / 4
    P = TRIAL_BASIS.reshape(4, 4)
    primal = particle_network(pruned)
    springs = (pruned.normals, kn_c, kt_c)
    b = spring_rhs(primal, TRIAL_BASIS, *springs)
    uniform = primal.uniform_values(TRIAL_BASIS)
    local = primal.edge_values(TRIAL_BASIS, primal.local_adjustment(b, springs))
    times["primal_assembly"] = time.perf_counter() - t
    exact = exact_tensors(
        primal,
        b,
        TRIAL_BASIS,
        pruned.normals,
        kn_c,
        kt_c,
        method=solver,
        check_floppy=not rigid_tangent,
        what="particle network",
    )
    times["primal_assembly"] += exact.operator_seconds
    times["primal_factor"] = exact.factor_seconds
    times["primal_solve"] = exact.solve_seconds
    t = time.perf_counter()
    C = {
        "uniform_strain": _trial_energy(primal, uniform, pruned.normals, kn_c, kt_c),
        "local_upper": _trial_energy(primal, local, pruned.normals, kn_c, kt_c),
        "exact_strain": exact.energy,
    }
    stress = P @ exact.flux.T  # (k, l): P_k : stress of the loading P_l
    diagnostics["primal"] = {
        "solver": exact.method,
        "residual": exact.residual,
        "n_unknowns": 2 * primal.n_nodes,
        "energy_vs_stress_tensor": _rel(C["exact_strain"], stress),
    }
    Cb = 0.5 * (stress + stress.T)
    Cfull = P.T @ Cb @ P / 4.0
    consistency = diagnostics["primal"]["energy_vs_stress_tensor"]
    if consistency > ACCURACY_LIMIT:
        raise SolverError(
            f"the exact solve of the particle network is accurate only to {consistency:.1e} "
            f"(energy against stress) at kt/kn = {float(np.min(kt_c / kn_c)):.3g}: this "
            "stiffness ratio is beyond what double precision resolves on this network"
        )
    weak = _weak_spring_note(pruned, primal, kn_c, kt_c, exact.stiff_floppy)
    if weak:
        diagnostics["weak_springs"] = weak

    # --- polygon network: lower bounds and the exact stress-controlled solution ----------
    D = {}
    Dfull = None
    if rigid_tangent:
        dual = polygon_network(pruned, faces)
        dual_springs = (pruned.normals, 1.0 / kn_c, 1.0 / kt_c)
        bd = spring_rhs(dual, TRIAL_BASIS, *dual_springs)
        D["uniform_stress"] = _trial_energy(
            dual, dual.uniform_values(TRIAL_BASIS), pruned.normals, 1 / kn_c, 1 / kt_c
        )
        D["local_lower"] = _trial_energy(
            dual,
            dual.edge_values(TRIAL_BASIS, dual.local_adjustment(bd, dual_springs)),
            pruned.normals,
            1 / kn_c,
            1 / kt_c,
        )
        times["dual_assembly"] = time.perf_counter() - t
        dex = None
        if dual_exact:
            try:
                dex = exact_tensors(
                    dual,
                    bd,
                    TRIAL_BASIS,
                    pruned.normals,
                    1.0 / kn_c,
                    1.0 / kt_c,
                    method=solver,
                    check_floppy=False,
                    what="polygon network",
                )
            except (SolverError, FloppyNetworkError) as exc:
                # with kt > 0 the polygon network has no zero modes (its compliances are
                # positive definite and it is connected): a failed factor is round-off
                # from compliances 1/kt >> 1/kn, so fall back to duality and say so
                diagnostics["dual_exact_failed"] = " ".join(str(exc).split())
        if dex is not None:
            times["dual_assembly"] += dex.operator_seconds
            times["dual_factor"] = dex.factor_seconds
            times["dual_solve"] = dex.solve_seconds
            strain = P @ dex.flux.T  # (k, l): P_k : strain of the stress P_l
            D["exact_stress"] = dex.energy
            Db = 0.5 * (strain + strain.T)
            Dfull = P.T @ Db @ P / 4.0
            diagnostics["dual"] = {
                "solver": dex.method,
                "residual": dex.residual,
                "n_unknowns": 2 * dual.n_nodes,
                "energy_vs_strain_tensor": _rel(D["exact_stress"], strain),
            }
            duality = _duality_error(Cb, Db)
            diagnostics["duality_error"] = duality
            worst = max(duality, diagnostics["dual"]["energy_vs_strain_tensor"])
            if worst > ACCURACY_LIMIT:
                # the primal passed its own check: an inaccurate dual solve (both springs
                # matter at once on this network) is replaced by duality, and said so
                diagnostics["dual_exact_failed"] = (
                    f"the polygon-network solve is accurate only to {worst:.1e} at "
                    f"kt/kn = {float(np.min(kt_c / kn_c)):.3g}; exact_stress from duality"
                )
                dex = None
        if dex is None:
            D["exact_stress"] = 4.0 * _spd_inverse(Cb, rotation=ROTATION_IN_BASIS)
            Dfull = P.T @ D["exact_stress"] @ P / 4.0
            diagnostics["exact_stress_from"] = "inverse of the stiffness tensor (duality)"
    else:
        reason = (
            "kt = 0 on some contacts: the contact compliance 1/kt is infinite, so no "
            "equilibrated force field has finite complementary energy (eq. 8)"
        )
        refused = {"local_lower": reason, "uniform_stress": reason}
        # stress-controlled modulus from the primal: Schur complement / pseudo-inverse,
        # the rotation mode that kt = 0 leaves free is orthogonal to symmetric loadings
        D["exact_stress"] = 4.0 * np.linalg.pinv(Cb, hermitian=True, rcond=1e-10)
        diagnostics["exact_stress_from"] = "pseudo-inverse of the stiffness tensor"

    # what the exact moduli can be trusted to: the primal's own consistency, and the
    # duality check where the polygon network was solved too
    checks = [consistency]
    if "duality_error" in diagnostics and "dual_exact_failed" not in diagnostics:
        checks.append(diagnostics["duality_error"])
    diagnostics["accuracy"] = float(max(checks))
    # a modulus is a diagonal entry of a tensor in the basis: the energy of its own field
    moduli = {}
    for name, e in LOADINGS.items():
        coef = P @ e / 2.0  # e = P^T coef: a unit vector, exactly
        values = {}
        for est in UPPER:
            values[est] = strain_modulus(C[est], coef)
        for est in LOWER:
            values[est] = stress_modulus(D[est], coef) if est in D else None
        moduli[name] = Estimates(name, **values)
    trial = {k: P.T @ v @ P / 4.0 for k, v in {**C, **D}.items() if k in TRIAL_ESTIMATES}
    moduli["G"] = shear_mean(moduli["G_pure"], moduli["G_simple"])
    tensors = (trial, Cfull, Dfull)
    return analysis_result(
        pruned, removal, moduli, tensors, refused, diagnostics, times, t0, faces.n_polygons
    )


def analysis_result(pruned, removal, moduli, tensors, refused, diagnostics, times, t0, n_polygons):
    """The :class:`Analysis` of :func:`analyze` (2D) or
    :func:`granbounds.spatial.moduli3d.analyze_3d` (3D).

    Checks the bound chain (:func:`check_bound_chain`) and stops the clock.

    Parameters
    ----------
    pruned : Assembly
        The assembly analysed (rattlers removed).
    removal : Removal
        What :meth:`Assembly.without_rattlers` removed.
    moduli : dict
        Loading -> :class:`Estimates`.
    tensors : (trial, Cfull, Dfull)
        Estimate -> trial tensor (:attr:`Analysis.trial_tensors`), the exact stiffness and
        the exact compliance (reported when every ``kt > 0``).
    times : dict
        Seconds per stage, ``times["total"]`` set here (from ``t0``).
    n_polygons : int or None
        None in 3D (no polygon network).
    """
    trial, Cfull, Dfull = tensors
    kn_c, kt_c = pruned.contact_stiffness()
    rigid_tangent = bool((kt_c > 0).all())
    diagnostics["bound_chain"] = check_bound_chain(moduli, kn_c, kt_c, rigid_tangent)
    times["total"] = time.perf_counter() - t0
    diagnostics["seconds"] = times
    tensors = (trial, Cfull, Dfull if rigid_tangent else None)
    return make_analysis(pruned, removal, moduli, tensors, refused, diagnostics, n_polygons)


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
        kn=_stiffness_summary(pruned.kn),
        kt=_stiffness_summary(pruned.kt),
        moduli=moduli,
        stiffness_tensor=Cfull,
        compliance_tensor=Dfull,
        trial_tensors=trial,
        removed=removal,
        refused=refused,
        diagnostics=diagnostics,
    )


def check_bound_chain(moduli, kn_c, kt_c, rigid_tangent):
    """Check ``uniform_stress <= local_lower <= exact_stress <= exact_strain <= local_upper
    <= uniform_strain`` for every loading; the ``bound_chain`` diagnostics, or raise.

    The slack is ``CHAIN_RTOL + 64 eps min(kn/kt, CHAIN_COND_CAP)``, at most 1.5e-6
    relative: the check can fail at every ratio.  The trial estimates are accurate to a few
    ``eps`` at any ratio (each modulus the energy of its own field, :data:`TRIAL_BASIS`;
    energies from the springs' projections; ill-conditioned blocks solved from the springs),
    and the exact solves are gated (split solve beyond
    :data:`~granbounds.network.weak.SPLIT_RATIO`, :data:`ACCURACY_LIMIT`); the ``eps kn/kt``
    term covers the solves' own conditioning (Cholesky of ``K`` below the split ratio).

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
    tolerance = CHAIN_RTOL + 64 * np.finfo(float).eps * cond
    worst = max(m.chain_violation() for m in moduli.values())
    if worst > tolerance:
        bad = max(moduli.values(), key=lambda m: m.chain_violation())
        raise BoundChainError(
            f"the bound chain fails for {bad.loading} by {worst:.3g} (relative): {bad.as_dict()}"
        )
    return {"holds": True, "max_violation": float(worst), "tolerance": float(tolerance)}


def _spd_inverse(C, rtol=1e-12, rotation=None):
    """Inverse of the symmetric stiffness tensor through its eigenvalues.

    ``e . inv(C) . e = sum (v_i . e)^2 / c_i`` is a sum of positive terms, with no
    cancellation where ``C`` spans many decades.  An eigenvalue lost to round-off
    (``c_i < rtol max c``) is dropped only if its mode is the macroscopic rotation: that mode
    is carried by ``kt`` alone and couples to symmetric loadings through ``kt`` alone, so at
    such ratios its share of ``e . D . e`` is of order ``kt``, below the round-off of the rest.
    ``rotation`` is that mode in the coordinates of ``C`` (default: the unit loadings,
    ``(0, 1, -1, 0) / sqrt 2``; :data:`ROTATION_IN_BASIS` for :data:`TRIAL_BASIS`).
    """
    w, V = np.linalg.eigh(C)
    lost = w <= rtol * w.max()
    if rotation is None:
        rotation = np.array([0.0, 1.0, -1.0, 0.0]) / np.sqrt(2.0)
    if lost.any():
        overlap = np.abs(rotation @ V[:, lost])
        if (overlap < 1 - 1e-6).any():
            raise SolverError(
                "the exact stiffness tensor is singular to round-off in a symmetric "
                "loading: no stress-controlled modulus"
            )
    keep = ~lost
    return (V[:, keep] / w[keep]) @ V[:, keep].T


def _duality_error(Cb, Db):
    """``max |S^-1 (Cb Db / 4 - I) S|``, ``S = diag(Cb)^(1/2)``: ``Cfull Dfull = I`` checked
    in the basis :data:`TRIAL_BASIS` (``Cb Db = 4 I`` as ``P P^T = 2 I``), each entry
    relative to the loadings' own scales.

    The rotation's stiffness is of order ``kt`` and its compliance of order ``1/kt``; unscaled,
    their products with the round-off of the other entries exceed any fixed tolerance at
    ``kt/kn ~ 1e-10`` however accurate both solves are.
    """
    s = np.sqrt(np.maximum(np.diag(Cb), 1e-300))
    return float(np.abs((Cb @ Db / 4.0 - np.eye(4)) * s[None, :] / s[:, None]).max())


def _trial_energy(network, values, normals, c_normal, c_tangential):
    """Energy tensor of a trial field, the two springs of each contact kept apart
    (:func:`~granbounds.network.weak.spring_energy`)."""
    return spring_energy(values, normals, c_normal, c_tangential, network.area)


def _weak_spring_note(pruned, primal, kn_c, kt_c, stiff_floppy):
    """Say when the network is rigid only through its weaker springs (or None)."""
    ratio = spring_ratio(kn_c, kt_c)
    if not (np.isfinite(ratio) and ratio > WEAK_NOTE_RATIO):
        return None
    n = stiff_floppy or stiff_part_floppy(
        primal.n_nodes, primal.tail, primal.head, pruned.normals, kn_c, kt_c
    )
    if not n:
        return None
    weak = "kt" if np.median(kt_c) < np.median(kn_c) else "kn"
    return {
        "rigid_only_through": weak,
        "floppy_modes_without": int(n),
        "note": (
            f"the network is rigid only through {weak}: without it, it has at least {n} "
            f"floppy modes, and the moduli it carries scale with {weak}"
        ),
    }


def _rel(a, b):
    return float(np.abs(a - b).max() / max(np.abs(b).max(), 1e-300))


@dataclass(frozen=True, eq=False)
class Fields:
    """Contact fields of one loading on one network, for the exact and trial solutions.

    For the particle network (``network="particles"``, loading = displacement gradient E):
    ``w`` are displacement fluctuations u (N, 2), ``values`` relative displacements Delta
    (M, 2) and ``duals`` contact forces f = S Delta.  For the polygon network
    (``network="polygons"``, loading = stress sigma): ``w`` are force-potential fluctuations
    phi (F, 2), ``values`` contact forces f and ``duals`` relative displacements C f.

    Attributes
    ----------
    assembly : Assembly
        The pruned assembly the fields live on (rattlers removed).
    faces : Polygons
    loading : (2, 2) array
    network : str
    w, values, duals : dict
        ``"exact"``, ``"local"`` and ``"uniform"`` -> arrays as above.
    residual : float
        Backward error of the exact solve.
    """

    assembly: object
    faces: object
    loading: np.ndarray
    network: str
    w: dict
    values: dict
    duals: dict
    residual: float


def solve_fields(assembly, loading, network="particles", solver="auto", faces=None):
    """Exact, local-adjustment and uniform fields of one loading (2x2 array or a name).

    ``loading`` may be one of ``"K"``, ``"G_pure"``, ``"G_simple"`` (the unit loadings of
    eq. 25) or a 2x2 array.  The assembly is pruned of rattlers and detached clusters first
    (see :meth:`Assembly.without_rattlers`).
    """
    if isinstance(loading, str):
        if loading not in LOADINGS:
            raise ValueError(f"unknown loading {loading!r}; choose from {', '.join(LOADINGS)}")
        loading = LOADINGS[loading].reshape(2, 2)
    A = np.asarray(loading, float).reshape(1, 2, 2)
    pruned, _ = assembly.without_rattlers()
    if faces is None:
        faces = polygons(pruned)
    kn_c, kt_c = pruned.contact_stiffness()
    if network == "particles":
        net = particle_network(pruned)
        check = not bool((kt_c > 0).all())
        springs = (pruned.normals, kn_c, kt_c)
    elif network == "polygons":
        if not (pruned.contact_stiffness()[1] > 0).all():
            raise GranboundsError(
                "the polygon network needs kt > 0 on every contact: with kt = 0 the contact "
                "compliance 1/kt is infinite (eq. 5)"
            )
        net = polygon_network(pruned, faces)
        check = False
        springs = (pruned.normals, 1.0 / kn_c, 1.0 / kt_c)
    else:
        raise ValueError(f"network must be 'particles' or 'polygons', got {network!r}")
    b = spring_rhs(net, A, *springs)
    what = {"particles": "particle network", "polygons": "polygon network"}[network]
    ex = exact_fluctuations(net, b, method=solver, check_floppy=check, what=what)
    local = net.local_adjustment(b, springs)[0]
    w = {"exact": ex.w[0], "local": local, "uniform": np.zeros_like(ex.w[0])}
    values = {k: net.edge_values(A, v[None])[0] for k, v in w.items()}
    duals = {k: net.edge_duals(v[None])[0] for k, v in values.items()}
    return Fields(
        assembly=pruned,
        faces=faces,
        loading=A[0],
        network=network,
        w=w,
        values=values,
        duals=duals,
        residual=ex.residual,
    )
