"""Certified bounds beyond the paper: admissible fields improved until the bounds meet.

The paper's bounds (eqs. 7, 8) hold for *every* admissible field: every fluctuation of the
particle network gives an upper bound on the strain-controlled stiffness, every statically
admissible field a lower bound on the stress-controlled one (docs/theory/certified.rst).
:func:`certified_bounds` builds ever better fields on both sides, in any dimension and with
or without particle rotation, and stops when the two sides meet:

**Upper side** (one for every case): block preconditioned conjugate gradients
(:class:`~granbounds.network.cg.BlockCG`) on the particle network, started from the local
adjustment field (eq. 21, with rotation the b x b step), with the local adjustment as
preconditioner, on all loadings at once; every iterate is compatible, so its energy is a
rigorous bound, and the bounds of every loading improve at every iteration.  Without
rotation the neighbourhood adjustments with ``k`` rings are reported too.

**Lower side** (a strategy, :mod:`granbounds.analysis.lower`'s two sources):

- the polygon network (2D): a second block CG on the force (and moment) potentials, stepped
  alongside; every iterate is admissible;
- the projection (any dimension): the contact forces (wrenches) of the upper side's iterate
  projected onto the admissible fields and Ritz-combined with the minimum-norm ones
  (:func:`granbounds.network.statics.ritz_lower`), evaluated only when it may pay
  (:func:`~granbounds.analysis.certificates.iterate_certified`): as the iterates converge to
  the exact field their forces converge to the exact, equilibrated, forces and the two sides
  meet, both errors quadratic in the error of the field;
- both (2D with rotation): the polygon side alone converges slowly when couples are soft
  (compliance ``1/k_omega``); the projection is built when, at the rate its gap has shrunk,
  the polygon side would need more than ``check_every`` further iterations, and the lower
  bound is then the best field in the span of the projected wrenches, the polygon iterate's
  fields and the best so far.

Which modulus is certified
--------------------------
A particle-network field gives the trial stiffness ``C_trial`` and an admissible field the
trial compliance ``D_trial`` (energy forms) with ``inv(D_trial) <= Cfull <= C_trial``
(Loewner).  ``certified_lower`` / ``certified_upper`` bracket the **strain-controlled**
modulus (``exact_strain`` of :func:`granbounds.analyze`) as the moduli of ``inv(D_trial)``
and ``C_trial``; ``certified_stress_lower`` / ``certified_stress_upper`` bracket the
stress-controlled one (``exact_stress``) as those of ``D_trial`` and ``inv(C_trial)``.  The
relative gap is ``(upper - lower) / lower``.  The ``local_*`` estimates are of the paper's
kinds: ``local_upper_k*`` strain-controlled upper bounds (eq. 7), ``local_lower_k*``
stress-controlled lower bounds (eq. 8), so ``local_*_k1`` equal the paper's ``local_upper``
/ ``local_lower``.

At ``k_omega = inf`` the non-rotating bounds are certified and their trial tensors turned
into those of the rotating limit: the common rotations relax the antisymmetric strain (a
Schur complement of ``C_trial``, still an upper bound), the stress side keeps only
symmetric stresses (``D_trial`` on them, still a lower bound); both only tighten the bracket.
"""

from __future__ import annotations

import math
import time

import numpy as np

from ..core.prestress import has_forces
from ..core.tensors import (
    antisymmetric_basis,
    strain_moduli,
    stress_moduli,
    symmetric_basis,
)
from ..network.cg import (
    spatially_ordered,
)
from ..network.particles import CONTACT_POINTS
from .certificates import (
    CERTIFIED,
    CONVERGE_ON,
    PRECONDITIONERS,
    CertificationError,
    CertifiedBounds,
    Space,
    TensorBounds,
    better_of,
    certified_result,
    check_arguments,
    default_converge_on,
    iterate_certified,
    iterate_pair,
    record_of,
    relaxed_result,
    require_tangential_stiffness,
    stress_bounds,
)
from .lower import REFUSED_PRESTRESS_ROTATING, refused_prestress, refused_rotating_networks
from .problem import Problem, check_k_omega
from .sides import CGSide, Combined, Projection

__all__ = [
    "CERTIFIED",
    "CONVERGE_ON",
    "PRECONDITIONERS",
    "CertificationError",
    "CertifiedBounds",
    "TensorBounds",
    "certified_bounds",
    "certified_bounds_rotating",
]

#: Above this many particles the projection's Laplacian is solved iteratively, by conjugate
#: gradients preconditioned with smoothed-aggregation multigrid to a relative residual of
#: 1e-6 (the tree correction still equilibrates to round-off), instead of by a Cholesky
#: factor, whose fill grows like N^(4/3) in 3D.
PROJECTION_DIRECT_MAX = 20_000


# ---------------------------------------------------------------------------- driver


def certified_bounds(
    assembly,
    gap=1e-3,
    kn=None,
    kt=None,
    rings=(2, 3),
    max_iter=None,
    callback=None,
    precondition="local",
    converge_on=None,
    check_planar=True,
    k_omega=None,
    check_every=25,
    project=True,
    solver="auto",
    projection_solver=None,
    prestress=True,
    allow_unbalanced=False,
    allow_long_bonds=False,
    contact_point="radius-ratio",
):
    """Bounds on the effective moduli certified to a relative gap (module docstring).

    Parameters
    ----------
    assembly : Assembly
        Disks (2D) or spheres (3D).
    gap : float
        Target relative gap ``(upper - lower) / lower`` of the strain-controlled modulus of
        every loading in ``converge_on``.  ``gap = inf`` stops at the local fields.
    kn, kt : float or (M,) array, optional
        Override the contact stiffnesses of the assembly.
    rings : tuple of int
        Neighbourhood sizes ``k >= 2`` of the neighbourhood local adjustment to report (the
        paper's ``k = 1`` is always computed); not with rotation.
    max_iter : int, optional
        Largest number of CG iterations (default ``20 sqrt(n_particles) + 200``).
    callback : callable, optional
        ``callback(iteration, record)`` after every iteration, ``record`` as an entry of
        :attr:`CertifiedBounds.history`; return True to stop.
    precondition : {"local", "amg", "none"}
        Block-Jacobi (the local adjustment, eqs. 21, 24), pyamg smoothed aggregation, or
        none (the upper side; the polygon side always uses block Jacobi with rotation).
    converge_on : tuple of str, optional
        Loadings whose gap decides convergence (default every modulus in 2D, ``K`` and
        ``G`` in 3D).
    check_planar : bool
        2D: run the geometric crossing test of the contacts.
    k_omega : float, optional
        Couple stiffness of rotating particles, ``0 < k_omega <= inf`` (None: they do not
        rotate).
    check_every : int
        Largest number of iterations between two evaluations of the projected lower side.
    project : bool
        2D with rotation: use the projection when the polygon side lags (default); False
        keeps the polygon side alone (no factorisation, slow at small ``k_omega``).
    solver : str
        Sparse solver back end of the wrench projection (:mod:`granbounds.network.solve`).
    projection_solver : str, optional
        Back end of the force projection's Laplacian (default: direct up to
        ``PROJECTION_DIRECT_MAX`` particles, else ``"amg"``).
    prestress, allow_unbalanced : bool
        The contact forces, as in :func:`~granbounds.analysis.moduli.analyze`: certified
        bounds need every prestressed contact block positive definite (``kt > fn/|l|``) and
        particles that do not rotate.
    allow_long_bonds : bool
        3D: analyse bonds longer than 3 times the sum of their radii (refused otherwise).
    contact_point : {"radius-ratio", "mid-gap"}
        With rotation, the shared contact point of both sides (the particle network, the
        moment potentials and the wrench projection), as in
        :func:`~granbounds.analysis.moduli.analyze`; at ``k_omega = inf`` it does not enter.

    Returns
    -------
    CertifiedBounds
        ``diagnostics["lower_side"]`` says which lower side gave the final bounds.

    Raises
    ------
    CertificationError
        ``kt = 0`` on some contact (the compliance is infinite, no lower bound, eq. 8),
        ``k_omega <= 0``, or a bad parameter.
    TopologyError
        The contact network is not planar (2D) or does not span the cell.
    """
    converge_on = _check_settings(converge_on, assembly.dim, contact_point)
    rotating = k_omega is not None
    if rotating:
        k_omega = _check_couple(k_omega)
        rings = ()
        if prestress and has_forces(assembly):
            raise CertificationError(f"no certified lower bound: {REFUSED_PRESTRESS_ROTATING}")
        if k_omega == math.inf:
            return _relaxed(
                assembly, gap, kn, kt, max_iter, callback, converge_on, check_planar,
                check_every, allow_unbalanced, allow_long_bonds,
            )  # fmt: skip
    t_start = time.perf_counter()
    rings = check_arguments(gap, precondition, rings)
    problem = Problem(
        assembly, kn, kt, check_planar=check_planar, rotating=rotating, solver=solver,
        prestress=prestress, allow_unbalanced=allow_unbalanced,
        allow_long_bonds=allow_long_bonds, contact_point=contact_point,
    )  # fmt: skip
    _check_lower_side(problem)
    if rotating:
        problem.check_k_omega(k_omega)
    weight = problem.couple_stiffness(k_omega) if rotating else 0.0
    times = {"topology": time.perf_counter() - t_start}
    if max_iter is None:
        max_iter = int(20 * np.sqrt(problem.pruned.n_particles)) + 200
    settings = (gap, converge_on, check_every, max_iter, callback, precondition, rings)
    solvers = (solver, projection_solver, project)
    cert = _run(problem, weight, settings, solvers, times)
    cert.diagnostics.update(_case_diagnostics(problem, k_omega, weight))
    cert.diagnostics["seconds"]["total"] = time.perf_counter() - t_start
    return _rescaled(cert, problem.modulus_scale, time.perf_counter() - t_start)


def _check_lower_side(problem):
    """CertificationError where no admissible field has a finite complementary energy."""
    reason = None
    if problem.prestressed and problem.forces["indefinite_contacts"]:
        reason = refused_prestress(problem.forces["indefinite_contacts"], problem.kt.size)
    elif problem.rotating and problem.n_networks > 1:
        reason = refused_rotating_networks(problem.n_networks)
    if reason is not None:
        raise CertificationError(
            f"no certified lower bound: {reason}; the exact moduli and the upper bounds "
            "come from analyze()"
        )
    require_tangential_stiffness(
        problem.kt, "admissible wrench field" if problem.rotating else "equilibrated force field"
    )


def _check_settings(converge_on, dim, contact_point):
    """``converge_on`` (its default for ``dim`` if None), and ``contact_point`` checked."""
    if contact_point not in CONTACT_POINTS:
        raise CertificationError(
            f"contact_point must be one of {', '.join(map(repr, CONTACT_POINTS))}, got "
            f"{contact_point!r}"
        )
    if converge_on is None:
        return default_converge_on(dim)
    names = list(strain_moduli(np.eye(dim * dim), dim))
    unknown = [c for c in converge_on if c not in names]
    if unknown:
        raise CertificationError(f"unknown loading(s) in converge_on: {unknown}")
    return converge_on


def _check_couple(k_omega):
    from ..errors import GranboundsError

    try:
        k_omega = check_k_omega(k_omega)
    except GranboundsError:
        raise CertificationError(f"k_omega must be > 0 (or inf), got {k_omega!r}") from None
    if not k_omega > 0:
        from .lower import REFUSED_K_OMEGA

        raise CertificationError(
            "certified bounds with rotation need k_omega > 0: at k_omega = 0 no "
            f"couple-carrying field has finite complementary energy (eq. 8); {REFUSED_K_OMEGA}"
        )
    return k_omega


def _sides(problem, weight, settings, solvers, times):
    """The upper side and the lower side of one case (the module docstring's table):
    ``(upper, polygon side or None, lower strategy or None, lower space, local lower
    tensors)``."""
    pruned, d, rotating = problem.pruned, problem.dim, problem.rotating
    space_up = Space("basis" if rotating and d == 3 else "unit", d, symmetric_inverse=rotating)
    primal = spatially_ordered(problem.primal, pruned.x, pruned.box)
    if d == 3:
        return _projected_sides(problem, primal, space_up, weight, settings, solvers, times)
    return _polygon_sides(problem, primal, space_up, weight, settings, solvers, times)


def _polygon_sides(problem, primal, space_up, weight, settings, solvers, times):
    """2D: the upper side, the polygon side (force, and moment, potentials), and with
    rotation the projection that joins when the polygon side lags."""
    from ..planar.potentials import (
        polygon_network,
        rotating_polygon_network,
        uniform_moment_potentials,
    )

    gap, converge_on, check_every, _, _, precondition, rings = settings
    solver, _, project = solvers
    pruned, faces, rotating = problem.pruned, problem.faces, problem.rotating
    t_up, t_lo = {}, {}
    upper = CGSide(primal, weight, space_up, precondition, rings, times=t_up)
    space_lo = Space("symmetric" if rotating else "unit", 2)
    if rotating:
        # start from the local adjustment about the uniform stress with the best moment
        # potentials
        w = 1.0 / weight
        dual = rotating_polygon_network(pruned, faces, problem.contact_point)
        dual = spatially_ordered(dual, faces.centres, pruned.box)
        L = space_lo.loadings
        uniform = uniform_moment_potentials(dual, L, solver)
        k = len(L)
        b = dual.rhs(L, w).T.reshape(k, dual.n_nodes, dual.width)
        residual = b - (uniform.reshape(k, -1) @ dual.assemble(w).T).reshape(b.shape)
        start = (uniform + dual.local_step(residual, w)).reshape(k, -1).T
        polygon = CGSide(dual, w, space_lo, "local", (), start=start, times=t_lo)
    else:
        dual = spatially_ordered(polygon_network(pruned, faces), faces.centres, pruned.box)
        polygon = CGSide(dual, 0.0, space_lo, precondition, rings, times=t_lo)
    times.update({f"upper_{k}": v for k, v in t_up.items()})
    times.update({f"lower_{k}": v for k, v in t_lo.items()})
    if not rotating or not project:
        return upper, polygon, None, space_lo, dict(polygon.local)
    record = record_of(space_up, space_lo)

    def gap_of(C, D):
        rec = record(C, D)
        return max(rec[name]["gap"] for name in converge_on) / gap

    def make():
        return Projection(
            pruned, primal, space_up, weight, True, solver, space_lo, problem.contact_point
        )

    combined = Combined(make, polygon, upper, gap_of, check_every)
    return upper, polygon, combined, space_lo, dict(polygon.local)


def _projected_sides(problem, primal, space_up, weight, settings, solvers, times):
    """The upper side and the projected lower side (3D), the projected local fields."""
    _, _, _, _, _, precondition, rings = settings
    solver, projection_solver, _ = solvers
    pruned, d, rotating = problem.pruned, problem.dim, problem.rotating
    space_lo = Space("basis" if rotating else "unit", d)
    if projection_solver is None:
        direct = pruned.n_particles <= PROJECTION_DIRECT_MAX
        projection_solver = solver if rotating else ("auto" if direct else "amg")
    t = time.perf_counter()
    projection = Projection(
        pruned, primal, space_up, weight, rotating, projection_solver, space_lo,
        problem.contact_point,
    )  # fmt: skip
    times["projection_setup"] = time.perf_counter() - t
    local_lo = {}

    def project_local(k, X):  # the neighbourhood fields' forces, projected
        local_lo[k] = projection.lower(X)

    t_up = {}
    upper = CGSide(
        primal, weight, space_up, precondition, rings, times=t_up, on_local=project_local
    )
    times.update({f"upper_{k}": v for k, v in t_up.items()})
    return upper, None, projection, space_lo, local_lo


def _run(problem, weight, settings, solvers, times):
    """Both sides run to the target; the :class:`CertifiedBounds` in the analysis' units."""
    gap, converge_on, check_every, max_iter, callback, precondition, rings = settings
    d = problem.dim
    upper, polygon, lower, space_lo, local_lo = _sides(problem, weight, settings, solvers, times)
    space_up = upper.space
    record = record_of(space_up, space_lo)
    scaled_lo = None if polygon is None else polygon.scaled_moduli("stress")
    t = time.perf_counter()
    cg_up = upper.cg
    n_lower, t_lower = 0, 0.0
    if lower is None:  # the polygon side alone, stepped with the upper side
        history = [record(cg_up.tensor(), polygon.cg.tensor())]

        def done(rec):
            return all(rec[name]["gap"] <= gap for name in converge_on)

        iterations, _ = iterate_pair(cg_up, polygon.cg, record, history, done, callback, max_iter)
        D_best = None
    elif polygon is None:  # the projection alone
        better = better_of(space_lo, converge_on)
        history, iterations, D_best, n_lower, t_lower = iterate_certified(
            cg_up, record, lower.lower, better, local_lo[1], gap, converge_on, check_every,
            max_iter, callback,
        )  # fmt: skip
        n_lower += 1 + len(rings)
    else:  # both: the projection joins when the polygon side lags
        history, iterations, D_best, n_lower, t_lower = iterate_certified(
            cg_up, record, lower.lower, lambda new, old: True, polygon.cg.tensor(), gap,
            converge_on, check_every, max_iter, callback, partner=polygon.cg,
        )  # fmt: skip
        if lower.projection is not None and not lower.current():
            D_best = lower.lower(cg_up.X)  # the last iterates of both sides
        n_lower = lower.evaluations
    times["cg"] = time.perf_counter() - t
    if n_lower:
        times["lower_evaluations"] = t_lower
    t = time.perf_counter()
    exhausted = {"upper": cg_up.exhausted}
    if polygon is not None:
        exhausted["lower"] = polygon.cg.exhausted
    C_trial = upper.final()
    errors = [float(np.abs(C_trial - cg_up.tensor()).max() / np.abs(C_trial).max())]
    if polygon is not None:
        D_dual = polygon.final()
        errors.append(float(np.abs(D_dual - polygon.cg.tensor()).max() / np.abs(D_dual).max()))
        D_trial = D_dual if D_best is None or getattr(lower, "projection", 1) is None else D_best
    else:
        D_trial = D_best
    times["final_evaluation"] = time.perf_counter() - t
    final = record(C_trial, D_trial)
    converged = all(final[name]["gap"] <= gap for name in converge_on)
    stress = stress_bounds(space_up, space_lo, C_trial, D_trial)
    local = {
        k: (
            strain_moduli(space_up.full(upper.local[k]), d),
            stress_moduli(space_lo.full(local_lo[k]), d),
        )
        for k in (1, *rings)
        if k in local_lo
    }
    # the Ritz step of a projected lower side already contains every scaling
    scaled = (upper.scaled_moduli("strain"), local[1][1] if scaled_lo is None else scaled_lo)
    diagnostics = {
        "energy_recurrence_error": max(errors),
        "block_rank": {"upper": cg_up.rank_history[-1:]},
        "exhausted": exhausted,
        "precondition": precondition,
        "converge_on": list(converge_on),
        "target_met": {name: bool(m["gap"] <= gap) for name, m in final.items()},
        "scaling_alpha": {"upper": upper.scaling_alpha},
    }
    if polygon is not None:
        diagnostics["block_rank"]["lower"] = polygon.cg.rank_history[-1:]
        diagnostics["scaling_alpha"]["lower"] = polygon.scaling_alpha
    diagnostics.update(_lower_diagnostics(polygon, lower, n_lower))
    tensors = (space_lo.inverse(D_trial), space_up.full(C_trial), space_lo.full(D_trial))
    run = (history, iterations, converged, float(gap), rings)
    times["total"] = 0.0
    return certified_result(final, stress, local, scaled, tensors, run, diagnostics, times)


def _lower_diagnostics(polygon, lower, n_lower):
    if lower is None:
        return {"lower_side": "polygon network (block CG)"}
    if polygon is None:
        return {
            "lower_side": "projected CG forces + Ritz step (granbounds.network.statics)",
            "lower_evaluations": n_lower,
            "projection_solver": lower.method,
            **lower.residual_diagnostics(),
        }
    out = {
        "lower_side": (
            "polygon network of force and moment potentials (block CG, no factorisation)"
            if lower.projection is None
            else "Ritz step over the projected particle-side wrenches "
            "(granbounds.network.wrenches) and the polygon network's fields"
        ),
        **lower.diagnostics(),
    }
    return out


def _case_diagnostics(problem, k_omega, weight):
    pruned = problem.pruned
    out = {
        "dim": problem.dim,
        "n_particles": pruned.n_particles,
        "n_contacts": pruned.n_contacts,
        "n_polygons": None if problem.faces is None else problem.faces.n_polygons,
        "removed": problem.removal.to_dict(),
    }
    if problem.rotating:
        out["contact_point"] = problem.contact_point
    if problem.dim == 3:
        out["floppy_particles_removed"] = problem.floppy.tolist()
    if problem.rotating:
        out["k_omega"] = k_omega
        out["k_omega_scaled"] = weight / problem.couple_unit()
    return out


def _rescaled(cert, f, seconds):
    """``cert`` in the units of the input: moduli, history and tensors scaled by ``f``."""
    import dataclasses

    from .results import Estimates

    diagnostics = dict(cert.diagnostics)
    diagnostics["seconds"] = {**cert.diagnostics["seconds"], "total": seconds}
    if f == 1.0:
        return dataclasses.replace(cert, seconds=seconds, diagnostics=diagnostics)
    moduli = {
        name: Estimates(name, **{k: v if k == "gap" else f * v for k, v in m.items()})
        for name, m in cert.moduli.items()
    }
    history = [
        {name: {**r, "upper": f * r["upper"], "lower": f * r["lower"]} for name, r in rec.items()}
        for rec in cert.history
    ]
    tb = cert.tensor_bounds
    tensor_bounds = TensorBounds(
        C_lower=f * tb.C_lower, C_upper=f * tb.C_upper, D_trial=tb.D_trial / f,
        C_trial=f * tb.C_trial,
    )  # fmt: skip
    return dataclasses.replace(
        cert, moduli=moduli, history=history, tensor_bounds=tensor_bounds, seconds=seconds,
        diagnostics=diagnostics,
    )  # fmt: skip


def _relaxed(
    assembly, gap, kn, kt, max_iter, callback, converge_on, check_planar, check_every,
    allow_unbalanced, allow_long_bonds,
):  # fmt: skip
    """``k_omega = inf``: the non-rotating bounds with the common rotations relaxed (module
    docstring); never with prestress (refused before)."""
    cert = certified_bounds(
        assembly, gap=gap, kn=kn, kt=kt, rings=(), max_iter=max_iter, callback=callback,
        converge_on=converge_on, check_planar=check_planar, check_every=check_every,
        prestress=False, allow_unbalanced=allow_unbalanced, allow_long_bonds=allow_long_bonds,
    )  # fmt: skip
    d = assembly.dim
    C, D = cert.tensor_bounds.C_trial, cert.tensor_bounds.D_trial
    A = antisymmetric_basis(d).T  # (d^2, r): a rigid rotation, relaxed by the common rotation
    CA = C @ A
    C_rot = C - CA @ np.linalg.solve(A.T @ CA, CA.T)
    C_rot = 0.5 * (C_rot + C_rot.T)
    S = symmetric_basis(d)
    D_s = S @ D @ S.T
    C_low = S.T @ np.linalg.inv(D_s) @ S
    D_sym = S.T @ D_s @ S
    up, lo = strain_moduli(C_rot, d), strain_moduli(C_low, d)
    stress_lo = stress_moduli(D_sym, d)
    stress_up = stress_moduli(S.T @ np.linalg.inv(S @ C_rot @ S.T) @ S, d)
    if converge_on is None:
        converge_on = default_converge_on(d)
    return relaxed_result(
        cert, (up, lo, stress_lo, stress_up), (C_low, C_rot, D_sym), gap, converge_on,
        "non-rotating certified bounds (common rotation relaxed, symmetric stresses)",
    )  # fmt: skip


def certified_bounds_rotating(
    assembly,
    k_omega,
    gap=1e-3,
    kn=None,
    kt=None,
    max_iter=None,
    callback=None,
    converge_on=None,
    check_planar=True,
    solver="auto",
    check_every=25,
    project=True,
    contact_point="radius-ratio",
):
    """:func:`certified_bounds` of rotating particles (eq. 6) at couple stiffness
    ``k_omega``, ``0 < k_omega <= inf`` (2D or 3D), bonds acting at ``contact_point``."""
    return certified_bounds(
        assembly, gap=gap, kn=kn, kt=kt, max_iter=max_iter, callback=callback,
        converge_on=converge_on, check_planar=check_planar, k_omega=k_omega,
        check_every=check_every, project=project, solver=solver, contact_point=contact_point,
    )  # fmt: skip


def certified_bounds_3d(
    assembly,
    gap=1e-3,
    kn=None,
    kt=None,
    rings=(2,),
    max_iter=None,
    callback=None,
    precondition="local",
    converge_on=("K", "G"),
    check_every=25,
    projection_solver=None,
):
    """:func:`certified_bounds` with the 3D defaults (one ring, converge on K and G)."""
    return certified_bounds(
        assembly, gap=gap, kn=kn, kt=kt, rings=rings, max_iter=max_iter, callback=callback,
        precondition=precondition, converge_on=converge_on, check_every=check_every,
        projection_solver=projection_solver,
    )  # fmt: skip


def certified_bounds_rotating_3d(
    assembly,
    k_omega,
    gap=1e-3,
    kn=None,
    kt=None,
    max_iter=None,
    callback=None,
    converge_on=("K", "G"),
    check_every=25,
    solver="auto",
    contact_point="radius-ratio",
):
    """:func:`certified_bounds` of rotating spheres (3D) at ``0 < k_omega <= inf``, bonds
    acting at ``contact_point``."""
    if assembly.dim != 3:
        raise CertificationError("certified_bounds_rotating_3d needs a 3D assembly")
    return certified_bounds(
        assembly, gap=gap, kn=kn, kt=kt, max_iter=max_iter, callback=callback,
        converge_on=converge_on, k_omega=k_omega, check_every=check_every, solver=solver,
        contact_point=contact_point,
    )  # fmt: skip
