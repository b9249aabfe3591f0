"""The one analysis pipeline: exact moduli and the six estimates, for every kind of problem.

``run(problem, k_omega)`` does, for a prepared :class:`~granbounds.analysis.problem.Problem`
in any dimension, with or without rotation:

1. **exact** (strain-controlled): one exact solve of the particle network for the basis
   loadings (:func:`granbounds.network.exact.exact_solution`: one factor, all loadings, the
   floppy-mode, split-solve and accuracy checks); its energy and average stress;
2. **upper side** (:mod:`granbounds.analysis.upper`): uniform strain and local adjustment;
3. **lower side** (:mod:`granbounds.analysis.lower`): the polygons' potentials (2D) or the
   equilibrium projection (any dimension); ``exact_stress`` from the polygon network's exact
   solve where it is solved and accurate, else by duality from the stiffness tensor;
4. **moduli** as the energies of their own loadings' fields, the tensors, the bound chain
   checked, the diagnostics, and everything scaled back to the units of the input.

Under contact forces (a prestressed problem) the same steps run on the springs with the
geometric stiffness (:mod:`granbounds.core.prestress`); the exact and upper estimates hold
while the network's stiffness is positive semi-definite (a factorisation that fails is
told apart by its inertia: UnstableError), the lower ones need every contact block positive
definite and are refused, with the count, where one is not; the wave (stress-strain) moduli
and the stability of the relaxed stiffness are reported (:func:`_prestress_diagnostics`).
"""

from __future__ import annotations

import dataclasses
import math
import time

import numpy as np

from ..core.limits import K_OMEGA_INF_CONSTANT, K_OMEGA_SCALED_MAX, scaled_couple_stiffness
from ..errors import FloppyNetworkError, GranboundsError, SolverError
from ..network.exact import exact_solution
from ..network.particles import CONTACT_POINT_FORMULAS
from ..network.weak import SPLIT_RATIO, stiff_part_floppy
from .lower import (
    REFUSED_K_OMEGA,
    REFUSED_K_OMEGA_2D,
    REFUSED_KT,
    REFUSED_PRESTRESS_ROTATING,
    combine,
    refused_prestress,
    refused_rotating_networks,
)
from .results import (
    LOWER,
    UPPER,
    check_bound_chain,
    make_analysis,
    moduli_from_energies,
    stiffness_summary,
)
from .upper import choose_local, upper_fields

#: An exact solve whose energy and flux tensors disagree by more than this is refused.
ACCURACY_LIMIT = 1e-6

#: Above this spring ratio, say whether the network is rigid only through the weak springs.
WEAK_NOTE_RATIO = 1e3

#: Up to this many particles the 2D polygon network is solved exactly by default.
DUAL_EXACT_MAX_PARTICLES = 250_000


def _rel(a, b):
    return float(np.abs(a - b).max() / max(np.abs(b).max(), 1e-300))


def _energies_of(net, weight, loadings, c, fields):
    """Energy tensor over the loadings of the analysis of node fields of the basis loadings."""
    return net.energy(net.edge_values(loadings, combine(c, fields)), weight)


def _exact_side(problem, weight, rhs):
    """The exact solve and its tensors: ``(E_exact, stress_b, solution, diagnostics)``."""
    net, Lb, c = problem.primal, problem.basis, problem.in_basis
    d = problem.dim
    what = "rotating particle network" if problem.rotating else "particle network"
    # the pebble game counts the floppy modes of the springs; under contact forces a mode
    # the springs do not resist may be held or destabilised by them: the factor decides
    check = not problem.rotating and not problem.rigid_tangent and not problem.prestressed
    ex = exact_solution(
        net, Lb, weight, method=problem.solver, check_floppy=check, what=what, rhs=rhs,
        indefinite=problem.prestressed,
    )  # fmt: skip
    if ex.values is not None:  # the split solve: its accurate values and products
        values, duals = combine(c, ex.values), combine(c, ex.duals)
        E = values.reshape(len(values), -1) @ duals.reshape(len(duals), -1).T / net.area
        flux = np.einsum("kmi,mj->kij", ex.duals[..., :d], net.vectors).reshape(len(Lb), -1)
        flux = flux / net.area
    else:
        values_b = net.edge_values(Lb, ex.w)
        E = net.energy(combine(c, values_b) if c is not None else values_b, weight)
        flux = net.flux(values_b, weight)
    Lflat = Lb.reshape(len(Lb), -1)
    stress_b = Lflat @ flux.T  # (k, l): l_k : stress of the loading l_l
    basis = problem.spec["basis"]
    E_b = E[np.ix_(basis, basis)] if c is not None else E
    diagnostics = {
        "solver": ex.method,
        "residual": ex.residual,
        "n_unknowns": int(ex.n_unknowns),
        "energy_vs_stress_tensor": _rel(E_b, stress_b),
    }
    return E, stress_b, ex, diagnostics


def _check_accuracy(problem, diag, k_omega, zero_modes):
    consistency = diag["energy_vs_stress_tensor"]
    if consistency > ACCURACY_LIMIT:
        mechanisms = (zero_modes or {}).get("rolling_and_gear") or 0
        # (at extreme kt/kn the modes counted to 1e-9 include those kt resists)
        if problem.rotating and mechanisms and problem.primal.ratio <= SPLIT_RATIO:
            # the zero modes of free rotations (k_omega = 0 or kt = 0) that the regularised
            # solve cannot tell from the field: a floppy network, not a stiffness ratio
            more = "at least " if zero_modes.get("rolling_and_gear_at_least") else ""
            raise FloppyNetworkError(
                f"the rotating particle network has {more}{mechanisms} zero-energy mode(s) "
                f"besides the rigid translations at k_omega = {k_omega:g} (rolling and gear "
                "mechanisms, some moving the particle centres): it is floppy, and its exact "
                f"solve resolves the moduli only to {consistency:.1e} (energy against stress)",
                mechanisms,
                bool(more),
            )
        where = f"kt/kn = {float(np.min(problem.kt / problem.kn)):.3g}"
        if k_omega is not None and math.isfinite(k_omega):
            where += f", k_omega/(kn R_avg^2) = {k_omega / problem.couple_unit():.3g}"
        raise SolverError(
            f"the exact solve of the particle network is accurate only to {consistency:.1e} "
            f"(energy against stress) at {where}: this stiffness ratio is beyond what double "
            "precision resolves on this network"
        )


def _upper_side(problem, weight, rhs, E_exact):
    """Energies of ``uniform_strain`` and ``local_upper`` (and the Ritz field with rotation)."""
    net, Lb, c = problem.primal, problem.basis, problem.in_basis
    LL = combine(c, Lb)
    fields, diag = upper_fields(net, weight, Lb, rhs)
    E = {
        "uniform_strain": _energies_of(net, weight, LL, c, fields["uniform"]),
        "local_upper": _energies_of(net, weight, LL, c, fields["adjusted"]),
        "exact_strain": E_exact,
    }
    named = problem.spec["named"]
    diag["local_upper_field"] = "adjusted"
    E_ritz = None
    if "ritz" in fields:  # with rotation
        E_ritz = _energies_of(net, weight, LL, c, fields["ritz"])
    # with rotation the adjusted field of a loading may come out worse than the uniform one
    # (the common rotation it starts from is held by the neighbours): then the Ritz field
    if E_ritz is not None and choose_local(E["uniform_strain"], E["local_upper"], named):
        E["local_upper"] = E_ritz
        diag["local_upper_field"] = "ritz"
    return E, E_ritz, diag, fields


def _sym_rows(problem):
    """Boolean mask of the symmetric rows of the basis (they come first)."""
    n = len(problem.basis)
    mask = np.zeros(n, bool)
    mask[: problem.spec["symmetric"]] = True
    return mask


def _duality_compliance(problem, Cb, symmetric_only):
    """``N Cb^+ N`` (the basis compliance by duality), and the symmetric zero-stiffness strains.

    Without rotation and with ``kt > 0`` the full inverse, through the eigenvalues: a mode
    whose stiffness is lost to round-off (below ``1e-12`` of the largest) may only be
    antisymmetric (a rotation carried by ``kt`` alone, whose share of a symmetric
    loading's compliance is of order ``kt``), and is left out of the inverse.
    With rotation, or ``kt = 0``, the pseudo-inverse on the symmetric rows: a rigid rotation
    costs nothing, and eigenvalues below ``1e-10`` of the largest are zero-stiffness strains
    (an isostatic network's mechanisms at ``kt = 0``), whose loadings have an infinite
    compliance.
    """
    n2 = problem.basis_norms
    sym = _sym_rows(problem)
    if not symmetric_only:
        w, V = np.linalg.eigh(Cb)
        lost = w <= 1e-12 * w.max()
        if lost.any():
            overlap = np.linalg.norm(V[sym][:, lost], axis=0)
            if (overlap > 1e-3).any():
                raise SolverError(
                    "the exact stiffness tensor is singular to round-off in a symmetric "
                    "loading: no stress-controlled modulus"
                )
        # a rotation whose stiffness is lost to round-off (kt below 1e-12 kn) is left out:
        # its compliance 1/kt is beyond double precision, and inverted it would pollute the
        # symmetric loadings through the round-off of its mode (5e-6 at kt = 1e-30 kn)
        keep = ~lost
        inv = (V[:, keep] / w[keep]) @ V[:, keep].T
        return n2[:, None] * inv * n2[None, :], None
    S = Cb[np.ix_(sym, sym)]
    w, V = np.linalg.eigh(0.5 * (S + S.T))
    zero = w <= 1e-10 * max(float(w.max(initial=0.0)), 1e-300)
    inv = np.zeros_like(Cb)
    null = np.zeros_like(Cb)
    Vp, V0 = V[:, ~zero], V[:, zero]
    inv[np.ix_(sym, sym)] = (Vp / w[~zero]) @ Vp.T
    null[np.ix_(sym, sym)] = V0 @ V0.T
    return n2[:, None] * inv * n2[None, :], null


def _extend(Tb, c):
    """The quadratic form over all loadings from the one ``Tb`` of the basis."""
    return Tb if c is None else c @ Tb @ c.T


def _to_unit(problem, Tb):
    """A form on the basis loadings as a form on the unit loadings (d^2 x d^2)."""
    B = problem.basis_inverse
    return B @ Tb @ B.T


def _duality_error(problem, Cb, Db, sym_only):
    """``Cfull Dfull = I`` (or the symmetric projector) checked in the basis, each entry
    relative to the loadings' own scales: ``max |S^-1 (Cb N^-1 Db N^-1 - I) S|``."""
    n2 = problem.basis_norms
    M = (Cb / n2[None, :]) @ (Db / n2[None, :])
    target = np.eye(len(n2))
    if sym_only:
        target = np.diag(_sym_rows(problem).astype(float))
    s = np.sqrt(np.maximum(np.diag(Cb), 1e-300))
    t = np.sqrt(n2)
    keep = _sym_rows(problem) if sym_only else np.ones(len(n2), bool)
    scale = s[None, :] / s[:, None] * (t[:, None] / t[None, :])
    err = np.abs((M - target) * scale)[np.ix_(keep, keep)]
    return float(err.max())


def _lower_side(problem, k_omega, weight, Cb, dual_exact, fields, rhs):
    """Energies of the lower-side estimates and of ``exact_stress``, the basis compliance,
    the refusals and diagnostics."""
    c = problem.in_basis
    refused, diag = {}, {}
    symmetric_only = problem.rotating or not problem.rigid_tangent
    reason = None
    if not problem.lower_bounds_requested:
        reason = "not requested (lower_bounds=False)"
    elif problem.prestressed and problem.rotating:
        reason = REFUSED_PRESTRESS_ROTATING
    elif problem.prestressed and problem.forces["indefinite_contacts"]:
        reason = refused_prestress(problem.forces["indefinite_contacts"], problem.kn.size)
    elif not problem.rigid_tangent:
        reason = REFUSED_KT
    elif problem.rotating and k_omega == 0:
        reason = REFUSED_K_OMEGA_2D if problem.lower_side == "polygons" else REFUSED_K_OMEGA
    elif problem.rotating and problem.n_networks > 1:
        reason = refused_rotating_networks(problem.n_networks)
    ED, Db = {}, None
    if reason is None:
        statics = problem.statics()
        if statics.name == "polygons":
            kw = weight if problem.rotating else None
            side = statics.estimates(problem.basis, c, kw, exact=dual_exact)
        else:
            # the local-adjustment fields of the basis strains from u = 0 (and omega = 0):
            # their forces (wrenches) are projected
            net = problem.primal
            k = len(problem.basis)
            b = rhs.T.reshape(k, net.n_nodes, net.width)
            if net.gradient is None:
                local = fields["adjusted"]
            else:
                frozen = range(net.dim, net.width) if not math.isfinite(weight) else None
                local = net.local_step(b, weight, frozen=frozen)
            side = statics.estimates(
                problem.basis, c, net, local, weight if problem.rotating else None
            )
        ED.update(side.energies)
        diag.update({k: v for k, v in side.diagnostics.items() if k != "dual_energy_basis"})
        if side.strain is not None:
            # (k, l): l_k : strain of the stress l_l; with rotation the stresses are the
            # symmetric parts of the loadings (a rotation's is zero, as is its field)
            Ls = problem.basis
            if problem.rotating:
                Ls = 0.5 * (Ls + Ls.transpose(0, 2, 1))
            strain = Ls.reshape(len(Ls), -1) @ side.strain.T
            Db = 0.5 * (strain + strain.T)
            E_b = side.diagnostics["dual_energy_basis"]
            diag["dual"]["energy_vs_strain_tensor"] = _rel(E_b, strain)
            duality = _duality_error(problem, Cb, Db, symmetric_only)
            diag["duality_error"] = duality
            worst = max(duality, diag["dual"]["energy_vs_strain_tensor"])
            if worst > ACCURACY_LIMIT:
                # the primal passed its own check: an inaccurate dual solve (both springs, or
                # the couples, matter at once on this network) is replaced by duality
                where = f"kt/kn = {float(np.min(problem.kt / problem.kn)):.3g}"
                if problem.rotating and math.isfinite(k_omega):
                    where = f"k_omega/(kn R_avg^2) = {weight / problem.couple_unit():.3g}"
                diag["dual_exact_failed"] = (
                    f"the polygon-network solve is accurate only to {worst:.1e} at {where}; "
                    "exact_stress from duality"
                )
                Db = None
                ED.pop("exact_stress")
    else:
        refused = {"local_lower": reason, "uniform_stress": reason}
    null = None
    unstable = _unstable_modes(problem, Cb) if Db is None else 0
    if unstable:
        # a stiffness with a negative eigenvalue: no stress-controlled state to invert
        refused["exact_stress"] = (
            f"the relaxed stiffness tensor has {unstable} negative eigenvalue(s) on the "
            "symmetric strains: the packing is unstable to a deformation of its cell and has "
            "no stress-controlled modulus"
        )
    elif Db is None:
        Db, null = _duality_compliance(problem, Cb, symmetric_only)
        ED["exact_stress"] = _extend(Db, c)
        if null is not None:
            # a stress with a part along a zero-stiffness strain (an isostatic network's
            # shear modes) has infinite compliance: its stress-controlled modulus is zero
            n2 = problem.basis_norms
            z = (problem.loadings @ problem.basis_inverse) * n2[None, :]
            along = np.einsum("lk,km,lm->l", z, null, z)
            soft = along > 1e-8 * np.einsum("lk,lk->l", z, z)
            ED["exact_stress"][soft, soft] = np.inf
            if soft.any():
                diag["zero_stiffness_strains"] = int(round(np.trace(null)))
        if symmetric_only:
            diag["exact_stress_from"] = (
                "pseudo-inverse of the stiffness tensor (symmetric tensors)"
            )
        else:
            diag["exact_stress_from"] = "inverse of the stiffness tensor (duality)"
        if problem.rotating and problem.rigid_tangent and "duality_error" not in diag:
            # the inversion's own accuracy (the Fig. 3 tables carry it in every case)
            diag["duality_error"] = _duality_error(problem, Cb, Db, True)
    return ED, Db, refused, diag


def _unstable_modes(problem, Cb):
    """Negative eigenvalues of the exact stiffness on the symmetric strains (prestressed
    problems only: without forces the stiffness is positive semi-definite)."""
    if not problem.prestressed:
        return 0
    from .prestress import negative_modes

    return negative_modes(_to_unit(problem, Cb))


def _weak_spring_note(problem):
    """Say when the network is rigid only through its weaker springs (or None)."""
    from ..network.springs import spring_ratio

    if problem.prestressed:  # kt - fn/|l| is no spring of its own
        return None
    kn_c, kt_c = problem.kn, problem.kt
    ratio = spring_ratio(kn_c, kt_c)
    if not (np.isfinite(ratio) and ratio > WEAK_NOTE_RATIO):
        return None
    net = problem.primal
    n = stiff_part_floppy(net.n_nodes, net.tail, net.head, problem.pruned.normals, kn_c, kt_c)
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


def _topology_diagnostics(problem):
    pruned = problem.pruned
    diag = {"dim": problem.dim, "degree_one_particles": int((pruned.degree == 1).sum())}
    if pruned.is_sheared:  # the cell vectors (columns), in the units of the input
        diag["cell"] = problem.input_length(pruned.cell).T.tolist()
    if problem.faces is not None:
        faces = problem.faces
        diag["euler_characteristic"] = pruned.n_particles - pruned.n_contacts + faces.n_polygons
        diag["dangling_contacts"] = int(
            ((faces.left == faces.right) & ~faces.rotated_polygon_vectors.any(axis=1)).sum()
        )
    if problem.dim == 3:
        diag["floppy_particles_removed"] = problem.floppy.tolist()
    return diag


def _rotation_diagnostics(problem, k_omega, ex, E_ritz):
    from ..core.tensors import strain_moduli

    unit = problem.couple_unit()
    weight = problem.couple_stiffness(k_omega)
    diag = {
        "k_omega": k_omega if math.isfinite(k_omega) else "inf",
        "k_omega_scaled": weight / unit if math.isfinite(k_omega) else "inf",
        "R_avg": float(problem.input_length(np.mean(problem.pruned.r))),
        "contact_point": problem.contact_point,
        "contact_point_formula": CONTACT_POINT_FORMULAS[problem.contact_point],
        "zero_modes": ex.zero_modes,
    }
    f = problem.modulus_scale
    if E_ritz is not None:
        Cr = _to_unit(problem, _basis_of(problem, E_ritz))
        diag["local_ritz"] = {n: f * v for n, v in strain_moduli(Cr, problem.dim).items()}
    if ex.held is not None:
        net = problem.primal
        held = net.energy(combine(problem.in_basis, net.edge_values(problem.basis, ex.held)), 0.0)
        Ch = _to_unit(problem, _basis_of(problem, held))
        diag["non_rotating_exact_strain"] = {
            n: f * v for n, v in strain_moduli(Ch, problem.dim).items()
        }
    return diag


def _basis_of(problem, T):
    basis = problem.spec["basis"]
    return T if problem.in_basis is None else T[np.ix_(basis, basis)]


def _couple_solved(problem, k_omega):
    """The couple stiffness solved for: ``inf`` for a finite ``k_omega`` above
    :data:`~granbounds.core.limits.K_OMEGA_SCALED_MAX` ``kn R_avg^2`` (beyond double
    precision, and within ``c kn R_avg^2 / k_omega`` of the moduli at ``inf``), with the note
    saying so; else ``k_omega`` and None."""
    if not 0 < k_omega < math.inf:
        return k_omega, None
    scaled = scaled_couple_stiffness(problem.pruned, problem.couple_stiffness(k_omega))
    if scaled <= K_OMEGA_SCALED_MAX:
        return k_omega, None
    bound = K_OMEGA_INF_CONSTANT / scaled
    return math.inf, {
        "k_omega": k_omega,
        "k_omega_scaled": scaled,
        "solved_at": "inf",
        "relative_difference": bound,
        "note": (
            f"k_omega = {k_omega:g} is {scaled:.3g} kn R_avg^2, above the "
            f"{K_OMEGA_SCALED_MAX:g} up to which finite couple stiffnesses are solved: all six "
            "estimates are those of k_omega = inf, from which the moduli at this k_omega "
            f"differ by c kn R_avg^2 / k_omega relative (c <= {K_OMEGA_INF_CONSTANT:g} "
            f"measured: here below {bound:.1e})"
        ),
    }


def run(problem, k_omega=None, dual_exact=True):
    """The analysis of ``problem`` at couple stiffness ``k_omega`` (module docstring)."""
    t0 = time.perf_counter()
    times = {}
    as_inf = None
    if problem.rotating:
        k_omega, as_inf = _couple_solved(problem, k_omega)
        weight = problem.couple_stiffness(k_omega)
    else:
        weight = 0.0
    net = problem.primal
    t = time.perf_counter()
    rhs = net.rhs(problem.basis, weight if math.isfinite(weight) else 0.0)
    times["primal_assembly"] = time.perf_counter() - t
    E_exact, stress_b, ex, primal_diag = _exact_side(problem, weight, rhs)
    times["primal_assembly"] += ex.operator_seconds
    times["primal_factor"] = ex.factor_seconds
    times["primal_solve"] = ex.solve_seconds
    _check_accuracy(problem, primal_diag, k_omega, ex.zero_modes)
    t = time.perf_counter()
    E, E_ritz, upper_diag, fields = _upper_side(problem, weight, rhs, E_exact)
    Cb = 0.5 * (stress_b + stress_b.T)
    times["primal_tensors"] = time.perf_counter() - t
    t = time.perf_counter()
    ED, Db, refused, lower_diag = _lower_side(
        problem, k_omega, weight, Cb, dual_exact, fields, rhs
    )
    times["lower_side"] = time.perf_counter() - t
    times.update(lower_diag.pop("seconds", {}))
    diagnostics = {**_topology_diagnostics(problem), "primal": primal_diag, **lower_diag}
    if "common_rotation" in upper_diag:
        # per unit loading B_i (B_i = sum_k inv_ik l_k): one number a loading in 2D
        inv = problem.basis_inverse
        omega = upper_diag["common_rotation"] @ inv.T  # (r, d^2)
        upper_diag["common_rotation"] = (omega[0] if problem.dim == 2 else omega.T).tolist()
        upper_diag["ritz_coefficients"] = (upper_diag["ritz_coefficients"] @ inv.T).tolist()
    diagnostics.update(upper_diag)
    if problem.rotating:
        diagnostics.update(_rotation_diagnostics(problem, k_omega, ex, E_ritz))
        if as_inf is not None:  # the k_omega asked for, solved at inf
            diagnostics.update(k_omega=as_inf["k_omega"], k_omega_scaled=as_inf["k_omega_scaled"])
            diagnostics["k_omega_as_inf"] = as_inf
    else:
        diagnostics["zero_modes"] = ex.zero_modes or {"free_spins": 0, "rolling_and_gear": 0}
        weak = _weak_spring_note(problem)
        if weak:
            diagnostics["weak_springs"] = weak
    checks = [primal_diag["energy_vs_stress_tensor"]]
    if "duality_error" in diagnostics and "dual_exact_failed" not in diagnostics:
        checks.append(diagnostics["duality_error"])
    diagnostics["accuracy"] = float(max(checks))
    return _result(problem, k_omega, E, ED, Cb, Db, refused, diagnostics, times, t0)


def _check_range(moduli, f):
    """GranboundsError where a modulus in the units of the input would underflow or overflow
    (``f`` times its value in the units of the analysis is 0 or inf)."""
    for m in moduli.values():
        for est, v in m.items():
            if v is not None and v != 0 and math.isfinite(v):
                scaled = f * v
                if scaled == 0 or not math.isfinite(scaled):
                    raise GranboundsError(
                        f"{m.loading} {est} is {v:.3g} x {f:.3g} in the units of the input, "
                        "outside the floating-point range: give the lengths or the "
                        "stiffnesses in other units"
                    )


def _result(problem, k_omega, E, ED, Cb, Db, refused, diagnostics, times, t0):
    """Moduli, tensors, the bound chain, and the units of the input."""
    f = problem.modulus_scale
    moduli = moduli_from_energies(E, ED, problem.loadings, problem.spec, problem.dim)
    if f != 1.0:
        _check_range(moduli, f)
        moduli = {
            name: type(m)(m.loading, **{k: None if v is None else f * v for k, v in m.items()})
            for name, m in moduli.items()
        }
    extra = 1.0
    if problem.rotating and 0 < k_omega < math.inf:
        ratio = problem.couple_stiffness(k_omega) / problem.couple_unit()
        extra = max(ratio, 1.0 / ratio, 1.0)
    what = f" with rotation at k_omega = {k_omega}" if problem.rotating else ""
    diagnostics["bound_chain"] = check_bound_chain(
        moduli, problem.kn, problem.kt, problem.rigid_tangent, extra, what
    )
    to_unit = lambda T: _to_unit(problem, _basis_of(problem, T))  # noqa: E731
    trial = {k: f * to_unit(E[k]) for k in ("uniform_strain", "local_upper")}
    trial.update({k: to_unit(ED[k]) / f for k in ("local_lower", "uniform_stress") if k in ED})
    Cfull = f * _to_unit(problem, Cb)
    Dfull = _to_unit(problem, Db) / f if problem.rigid_tangent and Db is not None else None
    if problem.prestressed:
        from .prestress import prestress_diagnostics

        diagnostics["prestress"] = prestress_diagnostics(
            problem.forces, moduli, Cfull, problem.dim, f
        )
    # the preparation (units, rattlers, topology) is shared by every k_omega of a sweep:
    # it counts in the first run of a problem and is 0 in the later ones
    times["topology"] = problem.setup_seconds
    problem.setup_seconds = 0.0
    times["total"] = time.perf_counter() - t0 + times["topology"]
    diagnostics["seconds"] = times
    n_polygons = None if problem.faces is None else problem.faces.n_polygons
    result = make_analysis(
        problem.loaded, problem.removal, moduli, (trial, Cfull, Dfull), refused,
        diagnostics, n_polygons,
    )  # fmt: skip
    if problem.stiffness_exponent:
        kn = stiffness_summary(problem.input_stiffness(problem.loaded.kn))
        kt = stiffness_summary(problem.input_stiffness(problem.loaded.kt))
        result = dataclasses.replace(result, kn=kn, kt=kt)
    return result


__all__ = ["ACCURACY_LIMIT", "DUAL_EXACT_MAX_PARTICLES", "LOWER", "UPPER", "run"]
