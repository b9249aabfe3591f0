"""Effective moduli and the six estimates of an assembly: what users call (docs/theory/moduli.rst).

:func:`analyze` is the one entry point for every case: disks or spheres, with or without
particle rotation (a couple stiffness ``k_omega``, eq. 6).  It prepares the problem
(:class:`~granbounds.analysis.problem.Problem`) and runs the one pipeline
(:mod:`granbounds.analysis.pipeline`); the result is an
:class:`~granbounds.analysis.results.Analysis` with an :class:`Estimates` per modulus:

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

Each trial field is linear in the loading, so each has a ``d^2 x d^2`` tensor (its energy
as a quadratic form); every modulus is the energy of its own loading's field
(:func:`granbounds.core.tensors.energy_loadings`), and the tensors are returned for the unit
loadings.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..core.tensors import energy_loadings, named_loadings
from ..errors import GranboundsError
from ..network.exact import exact_solution
from ..network.particles import particle_network
from ..planar.potentials import polygon_network
from .pipeline import ACCURACY_LIMIT, DUAL_EXACT_MAX_PARTICLES, WEAK_NOTE_RATIO
from .problem import Problem, check_k_omega
from .results import (
    CHAIN_COND_CAP,
    CHAIN_RTOL,
    ESTIMATES,
    LOWER,
    TRIAL_ESTIMATES,
    UPPER,
    Analysis,
    Estimates,
    check_bound_chain,
    make_analysis,
    shear_mean,
)

__all__ = [
    "ACCURACY_LIMIT",
    "CHAIN_COND_CAP",
    "CHAIN_RTOL",
    "DUAL_EXACT_MAX_PARTICLES",
    "ESTIMATES",
    "LOADINGS",
    "LOWER",
    "TRIAL_BASIS",
    "TRIAL_ESTIMATES",
    "UPPER",
    "WEAK_NOTE_RATIO",
    "Analysis",
    "Estimates",
    "Fields",
    "analyze",
    "analyze_3d",
    "check_bound_chain",
    "make_analysis",
    "particle_network",
    "polygon_network",
    "shear_mean",
    "solve_fields",
    "strain_modulus",
    "stress_modulus",
]

#: Flattened unit loadings of the 2D moduli (eq. 25), components 11, 12, 21, 22.
LOADINGS = {name: e for name, (_, e) in named_loadings(2).items()}

#: The 2D loadings of the moduli and the rotation ``[[0, 1], [-1, 0]]`` (rows of ``P``,
#: ``P P^T = 2 I``): the basis of :func:`granbounds.core.tensors.energy_loadings`.
TRIAL_BASIS = energy_loadings(2)[0].reshape(4, 2, 2)


def strain_modulus(tensor, e):
    """2D modulus of a strain-controlled loading: ``w/(2 e^2) = e . C . e / 4`` (eq. 25)."""
    return float(e @ tensor @ e) / 4.0


def stress_modulus(tensor, e):
    """2D modulus of a stress-controlled loading: ``s^2/(2 w) = 1 / (e . D . e)`` (eq. 25)."""
    from ..core.tensors import stress_value

    return stress_value(float(e @ tensor @ e), "bulk", 1.0)


def analyze(
    assembly,
    kn=None,
    kt=None,
    solver="auto",
    check_planar=True,
    dual_exact=None,
    k_omega=None,
    lower_side=None,
    prestress=True,
    allow_unbalanced=False,
    allow_long_bonds=False,
    contact_point="radius-ratio",
):
    """Exact moduli and the four bounds of an assembly (module docstring).

    Parameters
    ----------
    assembly : Assembly
        Disks (2D) or spheres (3D).
    kn, kt : float or (M,) array, optional
        Override the contact stiffnesses stored in the assembly.
    solver : str
        Sparse solver back end (:mod:`granbounds.network.solve`).
    check_planar : bool
        2D: run the geometric crossing test on the contacts.
    dual_exact : bool or None
        2D: solve the polygon network exactly too (``exact_stress`` from the dual, and the
        duality ``Cfull @ Dfull = I`` checked and reported).  If False, ``exact_stress``
        comes from the inverse of the exact stiffness tensor, the same number by duality at
        the cost of one factorisation fewer.  None (default): True up to
        ``DUAL_EXACT_MAX_PARTICLES`` particles.
    k_omega : float, optional
        Couple stiffness of rotating particles (eq. 6), ``>= 0``; ``np.inf`` gives the
        non-rotating network with the global rotation relaxed.  None: the particles do not
        rotate (the paper's case).
    lower_side : {"polygons", "projection"}, optional
        The source of the admissible fields (:mod:`granbounds.analysis.lower`); default the
        polygons in 2D, the projection in 3D.
    prestress : bool
        Where the assembly carries contact forces (``fn``), include their geometric
        stiffness (:mod:`granbounds.core.prestress`): the moduli are then those of
        ``C = (1/V) d^2 U/dE^2`` at ``F = I + E`` with the particles relaxed, and
        ``diagnostics["prestress"]`` holds the stress, the wave moduli and the stability
        (:mod:`granbounds.analysis.prestress`).  False: the springs alone.
    allow_unbalanced : bool
        Analyse contact forces out of balance by more than
        :data:`~granbounds.core.prestress.IMBALANCE_REFUSE` of the mean force.
    allow_long_bonds : bool
        3D: analyse bonds longer than 3 times the sum of their radii (refused otherwise: a
        sphere bonded to its own image or to a far image of its partner;
        :mod:`granbounds.core.bond_lengths`).
    contact_point : {"radius-ratio", "mid-gap"}
        With rotation, the one point where both particles of a bond act, in the kinematics,
        the statics and every bound (:func:`granbounds.network.particles.contact_fraction`,
        docs/theory/rotation.rst): ``"radius-ratio"`` ``x_p + R_p/(R_p + R_q) l``, or
        ``"mid-gap"`` ``x_p + (R_p - delta/2) n`` (YADE's ScGeom, ``delta = R_p + R_q -
        |l|``).  The two differ only across gaps and overlaps of unequal particles; without
        rotation, and at ``k_omega = inf``, the point does not enter.

    Returns
    -------
    Analysis
        With ``kt = 0`` on some contact (or ``k_omega = 0``, or contact forces that make a
        contact block indefinite) the two lower bounds are None with the reason in
        ``refused``.

    Raises
    ------
    TopologyError, FloppyNetworkError, BoundChainError, SolverError
    AssemblyError
        A 3D bond too long for its radii (without ``allow_long_bonds``).
    UnstableError
        The prestressed network has negative-energy modes (an unstable packing).
    UnbalancedError, PrestressError
        Contact forces out of balance, or on non-spherical particles.
    GranboundsError
        ``k_omega`` negative or not a number, or an unknown ``contact_point``.
    """
    rotating = k_omega is not None
    if rotating:
        k_omega = check_k_omega(k_omega)
    problem = Problem(
        assembly, kn, kt, check_planar, rotating, solver, lower_side, prestress, allow_unbalanced,
        allow_long_bonds, contact_point,
    )  # fmt: skip
    if dual_exact is None:
        dual_exact = problem.pruned.n_particles <= DUAL_EXACT_MAX_PARTICLES
    return problem.analyze(k_omega, dual_exact)


def analyze_3d(assembly, kn=None, kt=None, solver="auto", prestress=True, allow_unbalanced=False):
    """:func:`analyze` with the lower side from the equilibrium projection, in any dimension.

    The 3D analysis; on a 2D assembly a polygon-free cross-check of :func:`analyze` (its
    lower bounds from the projection, not from the polygon network).
    """
    return analyze(
        assembly, kn=kn, kt=kt, solver=solver, lower_side="projection", prestress=prestress,
        allow_unbalanced=allow_unbalanced,
    )  # fmt: skip


@dataclass(frozen=True, eq=False)
class Fields:
    """Contact fields of one loading on one network, for the exact and trial solutions.

    For the particle network (``network="particles"``, loading = displacement gradient E):
    ``w`` are displacement fluctuations u (N, d), ``values`` relative displacements Delta
    (M, d) and ``duals`` contact forces f = S Delta.  For the polygon network
    (``network="polygons"``, 2D, loading = stress sigma): ``w`` are force-potential
    fluctuations phi (F, 2), ``values`` contact forces f and ``duals`` relative
    displacements C f.

    Attributes
    ----------
    assembly : Assembly
        The pruned assembly the fields live on (rattlers removed).
    faces : Polygons or None
    loading : (d, d) array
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
    """Exact, local-adjustment and uniform fields of one loading (d x d array or a name).

    ``loading`` may be one of ``"K"``, ``"G_pure"``, ``"G_simple"`` (the unit loadings of
    eq. 25, 2D) or a d x d array.  The assembly is pruned of rattlers and detached clusters
    first (see :meth:`Assembly.without_rattlers`).
    """
    from ..planar.faces import polygons

    d = assembly.dim
    if isinstance(loading, str):
        named = named_loadings(d)
        if loading not in named:
            raise ValueError(f"unknown loading {loading!r}; choose from {', '.join(named)}")
        loading = named[loading][1].reshape(d, d)
    A = np.asarray(loading, float).reshape(1, d, d)
    pruned, _ = assembly.without_rattlers()
    kn_c, kt_c = pruned.contact_stiffness()
    if network == "particles":
        net = particle_network(pruned)
        check = not bool((kt_c > 0).all())
        what = "particle network"
    elif network == "polygons":
        if d != 2:
            raise GranboundsError("the polygon network exists in 2D only")
        if faces is None:
            faces = polygons(pruned)
        if not (kt_c > 0).all():
            raise GranboundsError(
                "the polygon network needs kt > 0 on every contact: with kt = 0 the contact "
                "compliance 1/kt is infinite (eq. 5)"
            )
        net = polygon_network(pruned, faces)
        check = False
        what = "polygon network"
    else:
        raise ValueError(f"network must be 'particles' or 'polygons', got {network!r}")
    if faces is None and d == 2 and network == "particles":
        faces = polygons(pruned)
    ex = exact_solution(net, A, method=solver, check_floppy=check, what=what)
    b = net.rhs(A)
    local = net.local_adjustment(b)[0]
    w = {"exact": ex.w[0], "local": local, "uniform": np.zeros_like(ex.w[0])}
    values = {k: net.edge_values(A, v[None])[0] for k, v in w.items()}
    if ex.values is not None:
        values["exact"] = ex.values[0]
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
