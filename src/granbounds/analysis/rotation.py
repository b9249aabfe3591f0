"""Rotating particles (sec. 2.2 of the paper, Fig. 3): analyses at one or many couple stiffnesses.

Every particle carries its displacement fluctuation and its rotation; a contact carries the
force ``f_c = S_c delta_c`` at the shared contact point and the couple
``kappa_c = k_omega (omega_q - omega_p)`` (eq. 6; the kinematics are
:mod:`granbounds.network.particles`').  The analysis is the one pipeline of
:func:`granbounds.analysis.moduli.analyze` with ``k_omega`` given; here are the names that
ask for it directly and the couple-stiffness sweep of Fig. 3, which shares the geometry.

Limits: ``k_omega = inf`` makes all rotations one global rotation that no couple resists (the
non-rotating network with its antisymmetric strain relaxed); ``k_omega = 0`` lets particles
roll and gear freely: those zero modes are counted and condensed out, and the lower bounds
are refused (a couple has infinite compliance).
"""

from __future__ import annotations

import time

import numpy as np

from ..core.limits import couple_stiffness_unit
from ..core.prestress import has_forces
from ..core.tensors import named_loadings, strain_moduli
from ..network.exact import exact_solution
from ..network.particles import particle_network
from ..progress import as_reporter
from .moduli import analyze
from .problem import Problem, check_k_omega, couple_in_units, modulus_scale


def analyze_rotating(
    assembly, k_omega, kn=None, kt=None, solver="auto", check_planar=True, dual_exact=True,
    prestress=True, allow_unbalanced=False, contact_point="radius-ratio",
):  # fmt: skip
    """Exact moduli and the four bounds of an assembly of rotating particles (eq. 6).

    :func:`granbounds.analysis.moduli.analyze` with ``k_omega``; ``dual_exact`` (2D) solves
    the rotating polygon network exactly (``exact_stress`` and the duality check
    ``|Cfull Dfull - P_sym|``); if False ``exact_stress`` is the pseudo-inverse of the
    stiffness tensor.  At ``k_omega = 0`` or with ``kt = 0`` the two lower bounds are
    refused (reason in ``refused``), as with contact forces (``prestress``: exact and upper
    estimates only, :mod:`granbounds.analysis.prestress`).  ``contact_point``
    (``"radius-ratio"`` or YADE's ``"mid-gap"``) places the point where both particles of a
    bond act (:func:`granbounds.network.particles.contact_fraction`).
    """
    return analyze(
        assembly, kn=kn, kt=kt, solver=solver, check_planar=check_planar,
        dual_exact=dual_exact, k_omega=check_k_omega(k_omega), prestress=prestress,
        allow_unbalanced=allow_unbalanced, contact_point=contact_point,
    )  # fmt: skip


def analyze_rotating_3d(
    assembly, k_omega, kn=None, kt=None, solver="auto", lower_bounds=True, prestress=True,
    allow_unbalanced=False, contact_point="radius-ratio",
):  # fmt: skip
    """:func:`analyze_rotating` of a 3D assembly; ``lower_bounds=False`` refuses the two
    lower bounds ("not requested") and saves the wrench projection's factorisation;
    ``contact_point`` as there."""
    from ..errors import GranboundsError

    if assembly.dim != 3:
        raise GranboundsError("analyze_rotating_3d needs a 3D assembly")
    k_omega = check_k_omega(k_omega)
    problem = Problem(
        assembly, kn, kt, rotating=True, solver=solver, prestress=prestress,
        allow_unbalanced=allow_unbalanced, contact_point=contact_point,
    )  # fmt: skip
    if not lower_bounds:
        problem.lower_bounds_requested = False
    return problem.analyze(k_omega)


def sweep_k_omega(
    assembly, k_omegas, kn=None, kt=None, solver="auto", check_planar=True, progress=None,
    prestress=True, allow_unbalanced=False, contact_point="radius-ratio",
):  # fmt: skip
    """:func:`analyze_rotating` at several couple stiffnesses, sharing the geometry.

    The pruned assembly, its polygons and both networks are built once (and the uniform
    moment potentials of the polygon side, which do not depend on ``k_omega``); the
    operators are refactored for every ``k_omega`` (Fig. 3 of the paper).  ``progress``
    (:mod:`granbounds.progress`) receives one unit per ``k_omega``; ``contact_point`` as in
    :func:`analyze_rotating`.

    Returns
    -------
    list of Analysis
    """
    ks = [check_k_omega(k) for k in k_omegas]
    problem = Problem(
        assembly, kn, kt, check_planar, rotating=True, solver=solver, prestress=prestress,
        allow_unbalanced=allow_unbalanced, contact_point=contact_point,
    )  # fmt: skip
    results = []
    with as_reporter(progress).task("k_omega values", total=len(ks), unit="solves") as task:
        for k in ks:  # one factorisation of each network each
            results.append(problem.analyze(k))
            task.set_status(f"k_omega {k:.3g} done")
            task.update()
    return results


def fig3_row(k_scaled, k_omega, analysis):
    """One row of the Fig. 3 table: every estimate of every modulus, the relative width of
    the local bracket ``(local_upper - local_lower) / exact_strain`` and the duality error
    (None where the lower bounds are refused, as at ``kt = 0``)."""
    row = {"k_omega_scaled": k_scaled, "k_omega": k_omega}
    # the strain side first, as before the lower bounds existed (CSV column order)
    order = ("exact_strain", "local_upper", "uniform_strain")
    order += ("exact_stress", "local_lower", "uniform_stress")

    def bracket(upper, lower, exact):
        return None if lower is None else (upper - lower) / exact

    for name, m in analysis.moduli.items():
        for est in order:
            row[f"{name}_{est}"] = getattr(m, est)
        row[f"{name}_bracket"] = bracket(m.local_upper, m.local_lower, m.exact_strain)
        row[f"{name}_uniform_bracket"] = bracket(
            m.uniform_strain, m.uniform_stress, m.exact_strain
        )
    row["duality_error"] = analysis.diagnostics.get("duality_error")
    return row


def couple_stiffness_scale(assembly):
    """``kn R_avg^2``: the unit of ``k_omega`` in Fig. 3 (mean kn, mean radius, rattlers
    removed; :func:`granbounds.core.limits.couple_stiffness_unit`)."""
    return couple_stiffness_unit(assembly.without_rattlers()[0])


def exact_moduli(
    assembly, k_omega=None, solver="auto", count_modes=False, prestress=True,
    contact_point="radius-ratio",
):  # fmt: skip
    """Exact strain-controlled moduli only (no bounds, no polygons).

    ``k_omega=None`` gives the non-rotating particles of
    :func:`granbounds.analysis.moduli.analyze`; a number gives rotating particles (eq. 6),
    ``np.inf`` the non-rotating network with the global rotation relaxed.

    ``count_modes`` counts the zero-energy modes at ``k_omega = 0`` (a shift-invert Lanczos
    run, slower than the solve itself); the moduli do not need it.  ``prestress`` includes
    the geometric stiffness of the contact forces (as :func:`analyze`, without its checks of
    the forces' balance); ``contact_point`` as in :func:`analyze_rotating`.

    Returns
    -------
    dict
        name -> modulus, and ``"seconds"``: time of the assembly, factorisation and solve.
    """
    t0 = time.perf_counter()
    pruned, _ = assembly.without_rattlers()
    scaled, k_len, j = pruned.in_units()
    d = pruned.dim
    f = modulus_scale(d, k_len, j)
    rotating = k_omega is not None
    net = particle_network(
        scaled, rotating=rotating, prestress=prestress, contact_point=contact_point
    )
    loaded = prestress and has_forces(scaled)
    U = np.eye(d * d).reshape(d * d, d, d)
    if rotating:
        k = check_k_omega(k_omega)
        weight = couple_in_units(k, k_len, j)
    else:
        weight = 0.0
    check = not rotating and not loaded and not bool((scaled.contact_stiffness()[1] > 0).all())
    ex = exact_solution(
        net, U, weight, method=solver, check_floppy=check, count_modes=count_modes,
        indefinite=loaded,
    )  # fmt: skip
    values = net.edge_values(U, ex.w) if ex.values is None else ex.values
    C = net.energy(values, weight)
    out = {name: f * v for name, v in strain_moduli(C, d).items()}
    if d == 2:
        out = {name: out[name] for name in (*named_loadings(2), "G")}
    out["seconds"] = time.perf_counter() - t0
    return out
