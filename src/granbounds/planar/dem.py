"""Discrete element method for bonded linear contacts, in the manner of Cundall & Strack.

A small homogeneous strain ``E`` deforms the periodic cell; the particles move in the
fluctuation field relative to it (``x_p = (I + E) X_p + u_p``), so the relative displacement
at a contact is that of :mod:`granbounds.network.particles` (eq. 6, or eq. 2 without rotation),

    delta_c = E l_c + u_q - u_p - (a omega_p + (1 - a) omega_q) rot90(l_c),

with the shared contact point ``x_p + a l_c`` of the chosen convention
(:func:`granbounds.network.particles.contact_fraction`; ``(R_p omega_p + R_q omega_q) t_c``
for touching disks), linear in the displacements (small strain: the contact frames are those
of the reference configuration).  The fluctuations follow Newton's equations with disk masses
``m = rho pi r^2`` and rotational inertia ``I = m r^2 / 2``, integrated explicitly by
velocity Verlet.  The time step is the critical one ``2 / omega_max`` of the undamped
system, ``omega_max`` bounded from above by Gershgorin's theorem on the mass-scaled
stiffness, times a safety factor.

Damping.  Only the static state matters, so the dynamics are damped by FIRE (Bitzek et al.,
PRL 97, 170201, 2006): inertial steps, velocities mixed towards the force direction while
the power ``F . v`` is positive, and frozen with a smaller time step when it turns negative.
It needs no estimate of the lowest eigenfrequency, which global viscous damping at the
critical damping of the lowest mode would need (and which depends on the sample size and
the unknown stiffness).  Measured to an unbalanced force of 1e-4 on a 1000-particle random
network (Gamma 4.5, no rotation): FIRE 224 steps; global viscous damping at critical damping
of the lowest mode (its frequency taken from an eigen-solve) 250 steps; local non-viscous
Cundall damping (coefficient 0.7) 450 steps.

Stopping.  The unbalanced force, ``sqrt(mean_p (|F_p|^2 + (T_p/R_p)^2))`` over the mean
contact force ``mean_c |f_c|`` (floored at 1e-6 of its affine value, for loadings that end
with no force), below ``tol``.  Measured against the exact solve (tests and
``benchmarks/bench_dem.py``), the default ``tol = 1e-4`` leaves relative errors of K and G
below 3e-5 on random networks of 300 to 50,000 particles and on packings of 4,711 and
47,267 disks, with and without rotation; ``tol = 1e-3`` stayed below 1.5e-4 there.  Slow
modes of other assemblies may need a smaller ``tol``: ``granbounds dem`` prints the error
against the exact solve.

Stress: ``sigma = (1/A) sum_c f_c l_c^T`` (docs/theory/cell.rst).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from ..core.tensors import named_loadings
from ..errors import GranboundsError, SolverError
from ..progress import as_reporter

#: Safety factor on the critical time step.
SAFETY = 0.9
#: Steps per call of the compiled kernel (between progress updates).
CHUNK = 500
#: What the DEM covers, as a refusal of anything else says it.
DEM_SCOPE = (
    "the DEM cross-check is for 2D assemblies (disks) only; for spheres the exact moduli and "
    "their bounds come from analyze (checked against YADE), or run a 3D DEM code"
)


@dataclass(frozen=True, eq=False)
class DemResult:
    """Quasi-static state of a DEM run under one imposed strain.

    Attributes
    ----------
    loading : (2, 2) array
        Unit displacement gradient ``e`` (the imposed one is ``strain * e``).
    strain : float
    stress : (2, 2) array
        ``sigma = (1/A) sum_c f_c l_c^T`` per unit strain.
    modulus : float
        ``e : sigma / (2 e : e)``; for the unit loadings of eq. 25 (``e : e = 2``) this is
        ``e . C . e / 4``, the modulus of :mod:`granbounds.analysis.moduli`.
    steps : int
    unbalanced_force : float
        Final unbalanced force over the mean contact force.
    converged : bool
    seconds : float
    dt : float
        Critical time step times the safety factor (FIRE adapts below it).
    u : (N, 2) array
        Displacement fluctuations per unit strain.
    omega : (N,) array or None
        Rotations per unit strain (None without rotation).
    k_omega : float or None
    """

    loading: np.ndarray
    strain: float
    stress: np.ndarray
    modulus: float
    steps: int
    unbalanced_force: float
    converged: bool
    seconds: float
    dt: float
    u: np.ndarray
    omega: np.ndarray | None
    k_omega: float | None

    def to_dict(self):
        return {
            "loading": self.loading.tolist(),
            "modulus": self.modulus,
            "stress": self.stress.tolist(),
            "steps": self.steps,
            "unbalanced_force": self.unbalanced_force,
            "converged": self.converged,
            "seconds": self.seconds,
            "dt": self.dt,
            "k_omega": self.k_omega,
        }


def _loading(loading):
    if isinstance(loading, str):
        LOADINGS = {name: e for name, (_, e) in named_loadings(2).items()}
        if loading not in LOADINGS:
            raise GranboundsError(
                f"unknown loading {loading!r}; choose from {', '.join(LOADINGS)} or a 2x2 array"
            )
        return LOADINGS[loading].reshape(2, 2)
    E = np.asarray(loading, dtype=float)
    if E.shape != (2, 2) or not np.isfinite(E).all() or not np.abs(E).max() > 0:
        raise GranboundsError(f"loading must be a finite non-zero 2x2 array, got {loading!r}")
    return E


def _check_arguments(assembly, k_omega, tol, safety, contact_point):
    """``k_omega`` as a float (or None), the other arguments checked (GranboundsError)."""
    from ..network.particles import check_contact_point

    if assembly.dim != 2:
        raise GranboundsError(DEM_SCOPE)
    check_contact_point(contact_point)
    if k_omega is not None:
        k_omega = float(k_omega)
        if not (k_omega >= 0 and math.isfinite(k_omega)):
            raise GranboundsError(
                f"k_omega must be finite and >= 0 for the DEM (None: no rotation), got {k_omega}"
            )
    if not (tol > 0):
        raise GranboundsError(f"tol must be > 0, got {tol}")
    if not (0 < safety < 1):
        raise GranboundsError(f"safety must be in (0, 1), got {safety}")
    return k_omega


def _stiffness(n, t, kn, kt):
    return (
        kn[:, None, None] * n[:, :, None] * n[:, None, :]
        + kt[:, None, None] * t[:, :, None] * t[:, None, :]
    )


def critical_time_step(assembly, k_omega=None, density=1.0, contact_point="radius-ratio"):
    """``2 / omega_max`` of the undamped system, ``omega_max^2`` bounded by Gershgorin.

    Every row ``i`` of the mass-scaled stiffness ``M^-1/2 K M^-1/2`` contributes
    ``sum_j |K_ij| / sqrt(m_i m_j)``; the largest is an upper bound of ``omega_max^2``.
    """
    from ..network.particles import particle_network

    net = particle_network(assembly, rotating=True, contact_point=contact_point)
    rotating = k_omega is not None
    K = net.assemble(k_omega) if rotating else net.assemble(0.0)
    m = density * np.pi * assembly.r**2
    mass = np.stack([m, m, 0.5 * m * assembly.r**2], axis=1).ravel()
    if not rotating:
        keep = np.arange(net.n_dofs) % 3 != 2
        K = K[keep][:, keep]
        mass = mass[keep]
    Ka = abs(K).tocoo()
    s = 1.0 / np.sqrt(mass)
    row = np.bincount(Ka.row, weights=Ka.data * s[Ka.row] * s[Ka.col], minlength=len(mass))
    omega2 = float(row.max()) if len(row) else 0.0
    if not omega2 > 0:
        raise GranboundsError("the assembly has no stiffness: no critical time step")
    return 2.0 / math.sqrt(omega2)


def run_dem(
    assembly,
    loading,
    k_omega=None,
    tol=1e-4,
    max_steps=1_000_000,
    progress=None,
    strain=1e-4,
    density=1.0,
    safety=SAFETY,
    contact_point="radius-ratio",
):
    """Quasi-static response to a small strain imposed through the periodic cell.

    Parameters
    ----------
    assembly : Assembly
        Rattlers and detached clusters are removed first, as in :func:`granbounds.analyze`.
    loading : str or (2, 2) array
        ``"K"``, ``"G_pure"``, ``"G_simple"`` (the unit loadings of eq. 25) or a displacement
        gradient.
    k_omega : float, optional
        Couple stiffness (eq. 6) of rotating particles; None: non-rotating particles.
    tol : float
        Stop when the unbalanced force over the mean contact force is below ``tol``.
    max_steps : int
    progress : Reporter or callable, optional
        Receives the stage "dem LOADING" (steps, unbalanced force); see
        :mod:`granbounds.progress`.
    strain : float
        Size of the imposed strain (the response is linear; only round-off depends on it).
    density : float
        Particle density ``rho`` (disk mass ``rho pi r^2``); the static state does not
        depend on it.
    safety : float
        Factor on the critical time step (< 1).
    contact_point : {"radius-ratio", "mid-gap"}
        With rotation, where both particles of a bond act
        (:func:`granbounds.network.particles.contact_fraction`).

    Returns
    -------
    DemResult

    Raises
    ------
    SolverError
        ``max_steps`` reached before the unbalanced force fell below ``tol``.
    GranboundsError
        A 3D assembly (the DEM is for disks), or a bad parameter.
    """
    from ..network.particles import contact_fraction

    E = _loading(loading)
    k_omega = _check_arguments(assembly, k_omega, tol, safety, contact_point)
    t0 = time.perf_counter()
    pruned, _ = assembly.without_rattlers()
    n_part = pruned.n_particles
    p = np.ascontiguousarray(pruned.contacts[:, 0])
    q = np.ascontiguousarray(pruned.contacts[:, 1])
    nrm = np.ascontiguousarray(pruned.normals)
    tng = np.ascontiguousarray(pruned.tangents)
    kn, kt = pruned.contact_stiffness()
    El = np.ascontiguousarray(strain * pruned.branch_vectors @ E.T)
    # rotations act about the contact point x_p + a l shared by both particles
    frac = contact_fraction(pruned, contact_point)[:, None]
    jl = np.stack([-pruned.branch_vectors[:, 1], pruned.branch_vectors[:, 0]], axis=1)
    Rp, Rq = np.ascontiguousarray(frac * jl), np.ascontiguousarray((1.0 - frac) * jl)
    m = density * np.pi * pruned.r**2
    inertia = 0.5 * m * pruned.r**2
    dt = safety * critical_time_step(pruned, k_omega, density, contact_point)
    u = np.zeros((n_part, 2))
    w = np.zeros(n_part)
    v = np.zeros((n_part, 2))
    vw = np.zeros(n_part)
    F = np.zeros((n_part, 2))
    T = np.zeros(n_part)
    fc = np.zeros((len(p), 2))
    free = np.ones(n_part, np.bool_)
    kw = -1.0 if k_omega is None else k_omega
    # a loading that ends with no force at all (a rigid rotation of freely rotating disks)
    # must still stop: the reference force never drops below 1e-6 of the affine state's
    f_affine = np.einsum("cab,cb->ca", _stiffness(nrm, tng, kn, kt), El)
    f_floor = 1e-6 * float(np.mean(np.hypot(f_affine[:, 0], f_affine[:, 1]))) if len(p) else 0.0
    # start FIRE below the critical step and let it grow up to it
    state = np.array([0.1 * dt, 0.1, 0.0, np.inf])
    name = loading if isinstance(loading, str) else "strain"
    arrays = (u, w, v, vw, m, inertia, pruned.r, free, El, p, q, nrm, tng, kn, kt, Rp, Rq, kw)
    steps = _fire(arrays, (F, T, fc), state, max_steps, tol, dt, f_floor, name, progress)
    unbalanced = float(state[3])
    converged = unbalanced < tol
    if not converged:
        raise SolverError(
            f"DEM did not reach an unbalanced force of {tol:g} in {max_steps} steps "
            f"(reached {unbalanced:.3g}); raise max_steps or tol"
        )
    sigma = fc.T @ pruned.branch_vectors / pruned.area / strain
    modulus = float(np.sum(E * sigma) / (2.0 * np.sum(E * E)))
    return DemResult(
        loading=E,
        strain=strain,
        stress=sigma,
        modulus=modulus,
        steps=int(steps),
        unbalanced_force=unbalanced,
        converged=converged,
        seconds=time.perf_counter() - t0,
        dt=dt,
        u=u / strain,
        omega=None if k_omega is None else w / strain,
        k_omega=k_omega,
    )


def _fire(arrays, outputs, state, max_steps, tol, dt, f_floor, name, progress):
    """FIRE steps in compiled chunks until the unbalanced force is below ``tol`` (or
    ``max_steps``), with the progress of each chunk; the steps taken."""
    from . import _dem_kernels as kernels  # numba loads here, not on import

    steps = 0
    bar = as_reporter(progress).task(f"dem {name}", unit="steps")
    try:
        while steps < max_steps:
            chunk = min(CHUNK, max_steps - steps)
            done = kernels.fire_chunk(*arrays, *outputs, state, chunk, tol, dt, f_floor)
            steps += done
            bar.set_status(f"unbalanced force {state[3]:.1e} (stop at {tol:g})")
            bar.update(done)
            if done < chunk:
                break
    finally:
        bar.close()
    return steps


def dem_moduli(
    assembly, k_omega=None, tol=1e-4, max_steps=1_000_000, progress=None,
    contact_point="radius-ratio",
):  # fmt: skip
    """K, G_pure, G_simple and G = (G_pure + G_simple)/2 from three DEM runs (disks only:
    :data:`DEM_SCOPE`); ``contact_point`` as in :func:`run_dem`.

    Returns
    -------
    dict
        ``moduli`` name -> value, ``runs`` loading -> :class:`DemResult`, ``steps`` (total),
        ``unbalanced_force`` (largest), ``seconds`` (total).
    """
    if assembly.dim != 2:
        raise GranboundsError(DEM_SCOPE)
    runs = {
        name: run_dem(
            assembly, name, k_omega, tol, max_steps, progress, contact_point=contact_point
        )
        for name in ("K", "G_pure", "G_simple")
    }
    moduli = {name: r.modulus for name, r in runs.items()}
    moduli["G"] = 0.5 * (moduli["G_pure"] + moduli["G_simple"])
    return {
        "moduli": moduli,
        "runs": runs,
        "steps": sum(r.steps for r in runs.values()),
        "unbalanced_force": max(r.unbalanced_force for r in runs.values()),
        "seconds": sum(r.seconds for r in runs.values()),
    }
