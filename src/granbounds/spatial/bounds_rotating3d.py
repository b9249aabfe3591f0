"""Certified bounds for rotating spheres in 3D: block CG on ``(u, omega)``, projected wrenches.

The 3D analogue of :func:`granbounds.analysis.bounds.certified_bounds_rotating`, built like
:func:`granbounds.spatial.bounds3d.certified_bounds_3d`:

- upper side (eq. 7): block preconditioned CG (``granbounds.analysis.bounds._BlockCG``)
  on the six-unknowns-per-particle operator of :mod:`granbounds.spatial.rotation3d`
  (displacement and rotation, eq. 6 with couples), preconditioned by its 6x6 block-Jacobi
  step (the local adjustment with rotation), started from that step at ``u = 0, omega = 0``;
  every iterate is a compatible field;
- lower side (eq. 8 with couples): the contact wrenches ``(S_c delta_c, k_omega rho_c)`` of an
  iterate are projected onto the self-equilibrated wrenches (force *and* moment balance,
  :class:`granbounds.spatial.rotation_statics3d.WrenchProjector`, exact tree correction) and
  Ritz-combined (:func:`granbounds.network.statics.ritz_lower`) with the minimum-norm
  admissible fields of the symmetric unit stresses, compliance blocks
  ``blockdiag(C_c, I / k_omega)``.  It is evaluated sparingly, as in
  :func:`~granbounds.spatial.bounds3d.certified_bounds_3d`: at iteration 0, whenever the upper
  bounds alone would meet the target against the last lower bounds or have nearly stopped
  moving, and at the latest every ``check_every`` iterations.

Only symmetric loadings carry stress.  A rigid rotation of the cell with every sphere turning
with it costs nothing (rotation3d's docstring), so the field of an antisymmetric gradient is
known exactly; the CG runs on the six orthonormal symmetric loadings
(:data:`~granbounds.spatial.rotation_statics3d.SYMMETRIC_BASIS`) and the 9 x 9 tensors are
``S^T T6 S`` (``S`` that basis): ``C_trial`` annihilates the antisymmetric strains like the
exact stiffness tensor, ``D_trial`` is the form on ``sym(B_i)`` and ``C_lower`` its inverse on
the symmetric tensors.  At finite ``k_omega > 0`` the only zero-energy modes are the rigid
translations (a common rotation of all spheres shears every contact tangentially), removed
from the search directions.

``k_omega = inf`` (all spheres turn with one global rotation): the non-rotating certified
bounds are run and turned into those of the limit, as in 2D: the common rotation relaxes the
antisymmetric strains (a Schur complement of ``C_trial`` over them, still an upper bound),
and the lower side keeps the symmetric stresses (their force fields, with free couples put in
by the tree correction, are admissible at no extra energy).  ``k_omega = 0`` is refused
(:data:`granbounds.spatial.rotation3d.REFUSED_REASON`).
"""

from __future__ import annotations

import math
import time

import numpy as np

from ..analysis.bounds import (
    CertificationError,
    RotatingBlockOperator,
    _BlockCG,
    _rel_gap,
    _tensor,
    certified_result,
    iterate_certified,
    relaxed_result,
    require_tangential_stiffness,
)
from ..core.limits import check_k_omega_range, couple_stiffness_unit
from ..network.form import contact_matrices
from ..network.statics import complementary_energy_tensor, ritz_lower
from .bounds3d import CONVERGE_ON
from .moduli3d import _check_spanning, strain_moduli, stress_moduli
from .rotation3d import REFUSED_REASON, RotatingSpheres
from .rotation_statics3d import (
    SYMMETRIC_BASIS,
    WrenchProjector,
    contact_wrenches,
    wrench_compliances,
)

#: Orthonormal basis of the antisymmetric 3x3 tensors (rows, flattened).
ANTISYMMETRIC_BASIS = np.array(
    [
        [0, 1, 0, -1, 0, 0, 0, 0, 0],
        [0, 0, 1, 0, 0, 0, -1, 0, 0],
        [0, 0, 0, 0, 0, 1, 0, -1, 0],
    ],
    float,
) / math.sqrt(2)


def _full(T6):
    """The 9 x 9 form ``S^T T6 S`` of a form on the symmetric basis."""
    return SYMMETRIC_BASIS.T @ T6 @ SYMMETRIC_BASIS


def _record(C6, D6):
    up = strain_moduli(_full(C6), 3)
    lo = strain_moduli(_full(np.linalg.inv(D6)), 3)
    return {
        name: {"upper": up[name], "lower": lo[name], "gap": _rel_gap(up[name], lo[name])}
        for name in up
    }


def _better(D_new, D_old, names):
    new = strain_moduli(_full(np.linalg.inv(D_new)), 3)
    old = strain_moduli(_full(np.linalg.inv(D_old)), 3)
    return sum(new[n] >= old[n] for n in names) >= sum(new[n] < old[n] for n in names)


def _check_k_omega(k_omega):
    try:
        k_omega = float(k_omega)
    except (TypeError, ValueError):
        raise CertificationError(f"k_omega must be a number > 0 or inf, got {k_omega!r}") from None
    if k_omega == 0:
        raise CertificationError(f"certified bounds with rotation refused at {REFUSED_REASON}")
    if not k_omega > 0:
        raise CertificationError(f"k_omega must be > 0 (or inf), got {k_omega!r}")
    return k_omega


def certified_bounds_rotating_3d(
    assembly,
    k_omega,
    gap=1e-3,
    kn=None,
    kt=None,
    max_iter=None,
    callback=None,
    converge_on=CONVERGE_ON,
    check_every=25,
    solver="auto",
):
    """Bounds on the moduli of rotating spheres (3D, eq. 6) certified to a relative gap.

    Parameters
    ----------
    assembly : Assembly
        3D.
    k_omega : float
        Couple stiffness, ``0 < k_omega <= inf`` (module docstring).
    gap, kn, kt, max_iter, callback, converge_on, check_every
        As for :func:`granbounds.spatial.bounds3d.certified_bounds_3d` (no ring bounds).
    solver : str
        Sparse solver back end of the wrench projection
        (:class:`~granbounds.spatial.rotation_statics3d.WrenchProjector`).

    Returns
    -------
    CertifiedBounds
        As :func:`granbounds.analysis.bounds.certified_bounds`, moduli those of
        :mod:`granbounds.spatial.moduli3d`.  ``local_upper_k1`` is the block-Jacobi step from
        ``u = 0, omega = 0`` (without the common rotation of
        :func:`~granbounds.spatial.rotation3d.analyze_rotating_3d`'s uniform field, so it can
        lie slightly above its ``local_upper``); ``local_lower_k1`` the projected wrenches of
        that step after the Ritz step.  ``diagnostics["equilibrium_residual"]`` is the larger
        of the force and moment residuals of every lower-side field (``"force_residual"``,
        ``"moment_residual"`` separately).

    Raises
    ------
    CertificationError
        ``k_omega <= 0``, ``kt = 0`` on some contact, or a bad parameter.
    """
    t_start = time.perf_counter()
    k_omega = _check_k_omega(k_omega)
    if assembly.dim != 3:
        raise CertificationError("certified_bounds_rotating_3d needs a 3D assembly")
    if not gap > 0:
        raise CertificationError(f"gap must be > 0, got {gap!r}")
    names = list(strain_moduli(np.eye(9), 3))
    unknown = [c for c in converge_on if c not in names]
    if unknown:
        raise CertificationError(f"unknown loading(s) in converge_on: {unknown}")
    if k_omega == np.inf:
        return _infinite(assembly, gap, kn, kt, max_iter, callback, converge_on, check_every)
    times = {}
    if kn is not None or kt is not None:
        assembly = assembly.with_stiffness(kn=kn, kt=kt)
    pruned, removal = assembly.without_rattlers()
    _check_spanning(pruned)
    check_k_omega_range(pruned, k_omega)
    kn_c, kt_c = pruned.contact_stiffness()
    require_tangential_stiffness(kt_c, "admissible wrench field")
    volume = pruned.volume
    times["topology"] = time.perf_counter() - t_start

    t = time.perf_counter()
    net = RotatingSpheres.from_assembly(pruned)
    L = SYMMETRIC_BASIS.reshape(6, 3, 3)
    blocks = net.diagonal_blocks(k_omega)
    op = RotatingBlockOperator(  # null space: the rigid translations, unknowns 0-2
        n_nodes=net.n_particles,
        K=net.operator(k_omega),
        jacobi=np.linalg.pinv(blocks, rcond=1e-12, hermitian=True),
        null_components=(0, 1, 2),
    )
    del blocks
    B = np.ascontiguousarray(net.rhs(L).T)  # (6N, 6)
    y = net.uniform_values(L)  # (6, M, 3): E l_c
    T0 = np.einsum("kca,cab,jcb->kj", y, net.stiffness, y)
    T0 = 0.5 * (T0 + T0.T)
    del y
    times["upper_assembly"] = time.perf_counter() - t

    t = time.perf_counter()
    proj = WrenchProjector(net, k_omega, solver=solver)
    compliance = wrench_compliances(
        net, contact_matrices(pruned.normals, 1.0 / kn_c, 1.0 / kt_c), k_omega
    )
    base = proj.particular  # (6, M, 6): admissible fields of the basis stresses
    base_energy = complementary_energy_tensor(base, compliance, volume)
    times["projection_setup"] = time.perf_counter() - t
    residuals = [proj.residual(base)]
    zero_stress = np.zeros((6, 9))

    def lower(X):
        w = contact_wrenches(net, np.ascontiguousarray(X.T), k_omega, L)
        directions = proj.project(w, zero_stress)
        fields, D = ritz_lower(base, directions, compliance, volume, base_energy)
        residuals.append(proj.residual(fields))
        return D

    t = time.perf_counter()
    X1 = op.local_adjustment(B)
    op.project_null(X1)
    KX1 = op.apply(X1)
    local_up = _tensor(T0, B, X1, B - KX1, volume)
    local_lo = lower(X1)
    bw = np.einsum("ik,ik->k", B, X1)
    wkw = np.einsum("ik,ik->k", X1, KX1)
    alpha = np.where(wkw > 0, bw / np.where(wkw > 0, wkw, 1.0), 0.0)
    scaled_up = _tensor(T0, B, X1 * alpha[None, :], B - KX1 * alpha[None, :], volume)
    times["local"] = time.perf_counter() - t
    cg = _BlockCG(op, B, X1, T0, volume, op.local_adjustment)
    del X1, KX1
    D_best = local_lo
    if max_iter is None:
        max_iter = int(20 * np.cbrt(pruned.n_particles) ** 1.5) + 200
    t = time.perf_counter()
    history, iterations, D_best, n_lower, t_lower = iterate_certified(
        cg,
        _record,
        lower,
        lambda new, old: _better(new, old, converge_on),
        D_best,
        gap,
        converge_on,
        check_every,
        max_iter,
        callback,
    )
    n_lower += 1
    times["cg"] = time.perf_counter() - t
    times["lower_evaluations"] = t_lower

    t = time.perf_counter()
    exhausted = cg.exhausted
    cg.release()
    C6 = net.energy_tensor(np.ascontiguousarray(cg.X.T), k_omega, L)[0]
    times["final_evaluation"] = time.perf_counter() - t
    recurrence_error = float(np.abs(C6 - cg.tensor()).max() / np.abs(C6).max())
    final = _record(C6, D_best)
    converged = all(final[name]["gap"] <= gap for name in converge_on)
    C_trial, D_trial = _full(C6), _full(D_best)
    stress_lo = stress_moduli(D_trial, 3)
    stress_up = stress_moduli(_full(np.linalg.inv(C6)), 3)
    local = {1: (strain_moduli(_full(local_up), 3), stress_moduli(_full(local_lo), 3))}
    scaled = (strain_moduli(_full(scaled_up), 3), local[1][1])
    times["total"] = time.perf_counter() - t_start
    force_res = float(max(r[0] for r in residuals))
    moment_res = float(max(r[1] for r in residuals))
    diagnostics = {
        "dim": 3,
        "k_omega": k_omega,
        "k_omega_scaled": k_omega / couple_stiffness_unit(pruned),
        "n_particles": pruned.n_particles,
        "n_contacts": pruned.n_contacts,
        "n_polygons": None,
        "n_unknowns": {"upper": int(net.n_dofs)},
        "target_met": {name: bool(m["gap"] <= gap) for name, m in final.items()},
        "removed": removal.to_dict(),
        "precondition": "local (6x6 block Jacobi)",
        "converge_on": list(converge_on),
        "energy_recurrence_error": recurrence_error,
        "lower_side": "projected CG wrenches + Ritz step (granbounds.spatial.rotation_statics3d)",
        "lower_evaluations": n_lower,
        "projection_solver": proj.method,
        "force_residual": force_res,
        "moment_residual": moment_res,
        "equilibrium_residual": max(force_res, moment_res),
        "block_rank": {"upper": cg.rank_history[-1:]},
        "exhausted": {"upper": exhausted},
    }
    run = (history, iterations, converged, float(gap), ())
    tensors = (_full(np.linalg.inv(D_best)), C_trial, D_trial)
    return certified_result(
        final, (stress_lo, stress_up), local, scaled, tensors, run, diagnostics, times
    )


def _infinite(assembly, gap, kn, kt, max_iter, callback, converge_on, check_every):
    """``k_omega = inf`` from the non-rotating certified bounds (module docstring)."""
    from .bounds3d import certified_bounds_3d

    cert = certified_bounds_3d(
        assembly, gap=gap, kn=kn, kt=kt, rings=(), max_iter=max_iter, callback=callback,
        converge_on=converge_on, check_every=check_every,
    )  # fmt: skip
    C, D = cert.tensor_bounds.C_trial, cert.tensor_bounds.D_trial
    A = ANTISYMMETRIC_BASIS.T  # (9, 3)
    CA = C @ A
    C_rot = C - CA @ np.linalg.solve(A.T @ CA, CA.T)
    C_rot = 0.5 * (C_rot + C_rot.T)
    S = SYMMETRIC_BASIS
    D6 = S @ D @ S.T
    C_low = _full(np.linalg.inv(D6))
    D_sym = _full(D6)
    up, lo = strain_moduli(C_rot, 3), strain_moduli(C_low, 3)
    stress_lo = stress_moduli(D_sym, 3)
    stress_up = stress_moduli(_full(np.linalg.inv(S @ C_rot @ S.T)), 3)
    return relaxed_result(
        cert,
        (up, lo, stress_lo, stress_up),
        (C_low, C_rot, D_sym),
        gap,
        converge_on,
        "non-rotating certified bounds (common rotation relaxed, symmetric stresses)",
    )
