"""Certified bounds for 3D assemblies: block CG on the particle network, projected forces.

The upper side is that of :func:`granbounds.analysis.bounds.certified_bounds` (dimension-generic:
neighbourhood local adjustment, block preconditioned CG on all nine unit loadings, every
iterate a compatible field, eq. 7).  There is no polygon network in 3D; the lower side comes
from the same iterates: the contact forces ``f = S Delta(X)`` of an iterate ``X`` are
projected onto the equilibrated fields (:mod:`granbounds.network.statics`) and combined with the
minimum-norm fields of the unit stresses by a Ritz step
(:func:`granbounds.network.statics.ritz_lower`),
so every lower bound is a complementary energy of fields in force balance to round-off with
the prescribed average stress (eq. 8).  As the iterates converge to the exact displacement
field their forces converge to the exact, equilibrated, forces and the Ritz step recovers them:
the two sides meet, both errors quadratic in the error of the field.

The lower side costs a projection (one solve with the scalar graph Laplacian of the contacts,
factorised once, for 27 right-hand sides) per evaluation, so it is evaluated at iteration 0,
then whenever the upper bounds alone would meet the target against the last lower bounds, and
whenever they move by less than a quarter of the target gap in one iteration, and at the
latest every ``check_every`` iterations.
"""

from __future__ import annotations

import time

import numpy as np

from ..analysis.bounds import (
    CertificationError,
    _amg_preconditioner,
    _BlockCG,
    _rel_gap,
    _tensor,
    block_operator,
    certified_result,
    check_arguments,
    iterate_certified,
    neighbourhood_adjustment,
    network_rhs,
    require_tangential_stiffness,
    spatially_ordered,
    uniform_energy,
)
from ..analysis.moduli import particle_network
from ..network.form import _apply_blocks, contact_matrices
from ..network.statics import EquilibriumProjector, complementary_energy_tensor, ritz_lower
from .moduli3d import _check_spanning, prune_floppy, strain_moduli, stress_moduli

#: Loadings whose gap decides convergence.
CONVERGE_ON = ("K", "G")

#: Above this many particles the projection's Laplacian is solved iteratively, by conjugate
#: gradients preconditioned with smoothed-aggregation multigrid to a relative residual of
#: 1e-6 (the tree correction still equilibrates to round-off), instead of by a Cholesky
#: factor, whose fill grows like N^(4/3) in 3D.
PROJECTION_DIRECT_MAX = 20_000


def _forces(net, X, dim):
    """(d^2, M, d) contact forces ``S_c (B_i l_c + x[head] - x[tail])`` of fields X (dn, d^2)."""
    k = dim * dim
    W = np.ascontiguousarray(X.reshape(net.n_nodes, dim, k).transpose(2, 0, 1))
    d = W[:, net.head] - W[:, net.tail]
    for i in range(k):  # loading (a, b) = divmod(i, d): (B_i l)_a = l_b
        d[i, :, i // dim] += net.vectors[:, i % dim]
    return _apply_blocks(net.matrices, d)


def _record(C, D, dim):
    up = strain_moduli(C, dim)
    lo = strain_moduli(np.linalg.inv(D), dim)
    return {
        name: {"upper": up[name], "lower": lo[name], "gap": _rel_gap(up[name], lo[name])}
        for name in up
    }


def certified_bounds_3d(
    assembly,
    gap=1e-3,
    kn=None,
    kt=None,
    rings=(2,),
    max_iter=None,
    callback=None,
    precondition="local",
    converge_on=CONVERGE_ON,
    check_every=25,
    projection_solver=None,
):
    """Bounds on the effective moduli of a 3D assembly certified to a relative gap.

    Parameters and result as :func:`granbounds.analysis.bounds.certified_bounds` (which calls this
    for 3D assemblies); the moduli are those of :mod:`granbounds.spatial.moduli3d` (``K``, ``G``,
    ``G_pure_ab``, ``G_simple_ab``).  ``local_lower_k{k}`` are the projected local
    (neighbourhood) adjustment forces after the Ritz step, stress-controlled lower bounds
    like ``local_lower`` of :func:`granbounds.spatial.moduli3d.analyze_3d`.

    Other parameters
    ----------------
    check_every : int
        Evaluate the lower bounds at least every this many CG iterations.
    projection_solver : str, optional
        Back end of the projection's Laplacian (default: direct up to
        ``PROJECTION_DIRECT_MAX`` particles, else ``"amg"``, see
        :class:`granbounds.network.statics.EquilibriumProjector`).
    """
    t_start = time.perf_counter()
    rings = check_arguments(gap, precondition, rings)
    times = {}
    if kn is not None or kt is not None:
        assembly = assembly.with_stiffness(kn=kn, kt=kt)
    pruned, removal = assembly.without_rattlers()
    pruned, floppy = prune_floppy(pruned)
    _check_spanning(pruned)
    dim = pruned.dim
    names = list(strain_moduli(np.eye(dim * dim), dim))
    unknown = [c for c in converge_on if c not in names]
    if unknown:
        raise CertificationError(f"unknown loading(s) in converge_on: {unknown}")
    kn_c, kt_c = pruned.contact_stiffness()
    require_tangential_stiffness(kt_c)
    volume = pruned.volume
    times["topology"] = time.perf_counter() - t_start

    t = time.perf_counter()
    net = spatially_ordered(particle_network(pruned), pruned.x, pruned.box)
    op = block_operator(net)
    B = network_rhs(net)
    T0 = uniform_energy(net)
    times["upper_assembly"] = time.perf_counter() - t
    t = time.perf_counter()
    if projection_solver is None:
        projection_solver = "auto" if pruned.n_particles <= PROJECTION_DIRECT_MAX else "amg"
    proj = EquilibriumProjector(
        net.n_nodes, net.tail, net.head, net.vectors, volume, weights=kn_c,
        solver=projection_solver,
    )  # fmt: skip
    compliance = contact_matrices(pruned.normals, 1.0 / kn_c, 1.0 / kt_c)
    base = proj.particular
    base_energy = complementary_energy_tensor(base, compliance, volume)
    times["projection_setup"] = time.perf_counter() - t
    residuals = [proj.residual_particular]

    def lower(X):
        directions = proj.self_equilibrated_part(_forces(net, X, dim))
        fields, D = ritz_lower(base, directions, compliance, volume, base_energy)
        residuals.append(proj.residual(fields))
        return D

    t = time.perf_counter()
    X1 = op.local_adjustment(B)
    KX1 = op.apply(X1)
    local_up = {1: _tensor(T0, B, X1, B - KX1, volume)}
    local_lo = {1: lower(X1)}
    # optimally scaled local field, every loading at once (its best alpha per unit loading)
    bw = np.einsum("ik,ik->k", B, X1)
    wkw = np.einsum("ik,ik->k", X1, KX1)
    alpha = np.where(wkw > 0, bw / np.where(wkw > 0, wkw, 1.0), 0.0)
    Xs = X1 * alpha[None, :]
    scaled_up = _tensor(T0, B, Xs, B - KX1 * alpha[None, :], volume)
    del Xs
    for k in rings:
        Xk = neighbourhood_adjustment(op, B, k)
        local_up[k] = _tensor(T0, B, Xk, B - op.apply(Xk), volume)
        local_lo[k] = lower(Xk)
        del Xk
    times["local"] = time.perf_counter() - t
    if precondition == "local":
        prec = op.local_adjustment
    elif precondition == "amg":
        prec = _amg_preconditioner(op)
    else:
        prec = lambda R: R.copy()  # noqa: E731
    cg = _BlockCG(op, B, X1, T0, volume, prec)
    del X1, KX1
    D_best = local_lo[1]
    if max_iter is None:
        max_iter = int(20 * np.cbrt(pruned.n_particles) ** 1.5) + 200
    t = time.perf_counter()
    history, iterations, D_best, n_lower, t_lower = iterate_certified(
        cg,
        lambda C, D: _record(C, D, dim),
        lower,
        lambda new, old: _better(new, old, dim, converge_on),
        D_best,
        gap,
        converge_on,
        check_every,
        max_iter,
        callback,
    )
    n_lower += 1 + len(rings)
    times["cg"] = time.perf_counter() - t
    times["lower_evaluations"] = t_lower

    t = time.perf_counter()
    exhausted = cg.exhausted
    cg.release()
    from ..analysis.bounds import field_energy

    C_trial = field_energy(net, cg.X)
    D_trial = D_best
    times["final_evaluation"] = time.perf_counter() - t
    recurrence_error = float(np.abs(C_trial - cg.tensor()).max() / np.abs(C_trial).max())
    final = _record(C_trial, D_trial, dim)
    converged = all(final[name]["gap"] <= gap for name in converge_on)
    stress_lo = stress_moduli(D_trial, dim)
    stress_up = stress_moduli(np.linalg.inv(C_trial), dim)
    local = {
        k: (strain_moduli(local_up[k], dim), stress_moduli(local_lo[k], dim)) for k in (1, *rings)
    }
    # the Ritz step of the lower side already contains every scaling
    scaled = (strain_moduli(scaled_up, dim), local[1][1])
    times["total"] = time.perf_counter() - t_start
    diagnostics = {
        "dim": dim,
        "n_particles": pruned.n_particles,
        "n_contacts": pruned.n_contacts,
        "n_polygons": None,
        "removed": removal.to_dict(),
        "floppy_particles_removed": floppy.tolist(),
        "precondition": precondition,
        "converge_on": list(converge_on),
        "target_met": {name: bool(m["gap"] <= gap) for name, m in final.items()},
        "energy_recurrence_error": recurrence_error,
        "lower_side": "projected CG forces + Ritz step (granbounds.network.statics)",
        "lower_evaluations": n_lower,
        "projection_solver": proj.method,
        "equilibrium_residual": float(max(residuals)),
        "block_rank": {"upper": cg.rank_history[-1:]},
        "exhausted": {"upper": exhausted},
    }
    run = (history, iterations, converged, float(gap), rings)
    tensors = (np.linalg.inv(D_trial), C_trial, D_trial)
    stress = (stress_lo, stress_up)
    return certified_result(final, stress, local, scaled, tensors, run, diagnostics, times)


def _better(D_new, D_old, dim, names):
    new = strain_moduli(np.linalg.inv(D_new), dim)
    old = strain_moduli(np.linalg.inv(D_old), dim)
    return sum(new[n] >= old[n] for n in names) >= sum(new[n] < old[n] for n in names)
