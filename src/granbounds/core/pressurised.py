"""Jammed frictionless packings in mechanical equilibrium at a target pressure.

The protocol, in 2D (disks in a periodic rectangle) and 3D (spheres in a periodic cube):

1. **Radii** lognormal of mean ``radius`` and coefficient of variation ``cv``, centres
   uniform in the cell at a solid fraction above jamming (that of the generators:
   :data:`PHI_START`).
2. **Jamming at fixed cell**: FIRE with the contact law's own forces (harmonic or Hertz,
   :mod:`._jamming_kernels`), decompressed in stages (:func:`.jamming.relax_to_pressure`)
   until the reduced pressure ``p / P0`` is about the target, or :data:`HANDOVER_PRESSURE`
   if that is higher (FIRE's loose stages are not reliable closer to jamming).
3. **Equilibrium at the pressure**: FIRE (loose, then to ``1e-3`` of the mean force,
   tighter if Newton needs it: :data:`FIRE_POLISH`), rattlers (fewer than ``d + 1``
   force-bearing contacts) removed, repeatedly, and Newton iterations on the sparse Hessian
   (:func:`.equilibrium.newton`, shifted to positive definite where it is not) balance the
   forces to the floating-point floor.  The radii are then rescaled, at most half way to
   the jamming point the last states imply (a secant on ``y = (p / p_target)^(1/beta)``,
   ``beta = 1`` harmonic, ``3/2`` Hertz, about linear in the solid fraction above jamming),
   and the rescaled state balanced by Newton first: a continuation of the equilibrium,
   which near jamming is far cheaper and surer than FIRE (FIRE needs ~1e5-1e6 steps to
   reach a state from which Newton converges there, Newton follows the branch in tens of
   iterations).  States found unjammed bracket the search (bisection); small packings may
   unjam at a jump above the target, where a new branch is jammed by compressing the
   unjammed state.  This ends when the pressure is within :data:`PRESSURE_TOL` of the
   target; the cell, centres and radii are finally scaled to the mean ``radius`` and
   balanced once more in those units.
4. **Forces**: the contacts are the overlapping pairs; ``kn``, ``kt``, ``fn`` come from the
   law, ``fn`` changed by the least amount that balances every particle to round-off
   (:func:`.equilibrium.project_forces`), so the stored state has a residual force per
   particle below ``1e-12`` of the mean contact force (about ``1e-15``).  The change is of
   the size of the residual of the law's forces at the stored positions, the
   floating-point resolution of the overlaps (reported in ``meta``).

Why a fixed cell with a secant/bisection on the solid fraction rather than a barostat: the
fixed-cell FIRE and its staged decompression exist, are deterministic and tested; with the
cell fixed the equilibrium is a plain energy minimum that Newton can finish exactly, and the
pressure of equilibria along a branch is a monotonic, nearly linear (after the ``1/beta``
power) function of the solid fraction, so a secant reaches 1 % (here ``2e-3``) in a few
balanced states, and a state that unjams is simply a bracket.  A barostat would add the
cell to the dynamics and need a stopping rule on both the forces and the stress.

Pressure units: ``P0 = eps / D^d`` (harmonic) or ``E* D^(3-d)`` (Hertz), ``D = 2 radius``;
``pressure`` is given and reported in the law's own units (pascals for Hertz in SI; force
per length for the 2D stress).  The reduced pressure is kept within
:data:`REDUCED_PRESSURE_RANGE`.

Everything is deterministic: the seed drives one ``numpy.random.Generator``.
"""

from __future__ import annotations

import math
import numbers

import numpy as np

from ..progress import as_reporter
from . import _jamming_kernels as jk
from .assembly import Assembly
from .cell import wrap
from .contact_laws import Harmonic, Hertz
from .contact_laws import contact_law as make_law
from .equilibrium import contact_terms, net_forces, newton, project_forces
from .jamming import (
    DEFAULT_CV,
    FORCE_TOL,
    MEAN_RADIUS,
    SKIN_RANGE,
    STAGE_FORCE_TOL,
    Jammer,
    PackingError,
    canonical_edges,
    check_cv_seed,
    lognormal_radii,
    relax_to_pressure,
    remove_rattlers,
)
from .limits import check_memory

__all__ = [
    "FIRE_WINDOW",
    "HANDOVER_PRESSURE",
    "PHI_START",
    "PRESSURE_TOL",
    "REDUCED_PRESSURE_RANGE",
    "generate_pressurised",
]

#: Solid fraction of the random initial state (those of the 2D and 3D generators).
PHI_START = {2: 0.88, 3: 0.70}
#: Smallest number of particles placed.
MIN_N = {2: 10, 3: 20}
#: Reduced pressures ``p / P0`` accepted: below, the overlaps (``~ p D`` harmonic,
#: ``~ p^(2/3) D`` Hertz) approach the floating-point resolution of the positions; above,
#: they are several per cent of the diameter, where neither law describes grains.
REDUCED_PRESSURE_RANGE = (1e-8, 5e-2)
#: The staged FIRE decompression (loose tolerances) stops at this reduced pressure, or at
#: the target if higher: below it a loosely converged state may still be unjamming (seen at
#: 200 disks: FIRE states of pressure 4e-6 at 5e-2 of the mean force relaxing to 1e-9 at
#: 2e-2, and at 1e-4 no convergence in 30 stages), so the way down to the target is taken
#: by equilibria (FIRE to 1e-3, Newton).
HANDOVER_PRESSURE = 1e-3
#: The staged decompression accepts a pressure within this factor of the handover one.
FIRE_WINDOW = (0.7, 1.5)
#: A secant step goes at most this fraction of the way to the jamming point it implies.
MAX_STEP_TO_JAMMING = 0.5
#: A balanced state whose force-bearing network holds fewer than this fraction of the
#: particles (or whose pressure is below 1 % of the target) counts as unjammed.
MIN_JAMMED_FRACTION = 0.5
#: Relative tolerance on the pressure of the final state (the promise is 1 %).
PRESSURE_TOL = 2e-3
#: FIRE step budget of the final FIRE stage (Newton finishes the balance).
FINAL_STEPS = 5000
#: Newton stops at this residual (max |F_i| / mean fn) or at the floating-point floor.
NEWTON_TOL = 1e-14
#: Newton's result is accepted within this factor of the floating-point floor of its
#: residual (``ulp(L) max(kn) / mean(fn)``), else FIRE tightens the state and Newton restarts.
NEWTON_ACCEPT = 100.0
#: A Newton run ending above this residual failed (FIRE takes over).
NEWTON_FAILED = 1e-6
#: FIRE tolerances (max |F_i| / mean fn) tried in turn before Newton: near jamming FIRE's
#: handover state (2e-2) may still sit on directions of negative curvature, where Newton
#: rearranges slowly; at 1e-3 it is in the basin of the minimum (seen: 3 negative
#: eigenvalues of 400 at 2e-2, none at 1e-3, Newton then in 4 steps).
FIRE_POLISH = (1e-3, 1e-5, 1e-7)
#: FIRE step budget of each of those stages.
FIRE_POLISH_STEPS = 200_000
#: Most secant steps on the cell volume.
MAX_PRESSURE_STEPS = 40
#: Peak memory per particle placed (sparse LU of the Hessian; measured with margin).
BYTES_PER_PARTICLE = {2: 4000, 3: 12000}
#: ``dp*/dphi`` of a jammed harmonic packing (reduced units), before two stages give a
#: secant (2D: 0.5 as the disk generator; 3D: 0.3 of k / R there, 0.6 in eps / D^3).
_BULK_GUESS = {2: 0.5, 3: 0.6}


class _LawJammer(Jammer):
    """A :class:`Jammer` with the forces of a harmonic or Hertz law, reporting the reduced
    pressure ``p / P0``.

    The kernel stiffness ``c`` is in the jammer's units, chosen so that a mean contact has
    ``kn ~ 1`` (FIRE's time step is set for unit stiffness): ``eps = D^2`` for harmonic
    disks; ``E* = 1 / (2 sqrt(R* delta))`` at the mean overlap for Hertz, recalibrated at
    every stage (the forces only scale; the equilibrium and the reduced pressure do not
    depend on it).
    """

    def __init__(self, x, r0, box, progress, law):
        self.hertz = isinstance(law, Hertz)
        kind = jk.LAW_HERTZ if self.hertz else jk.LAW_HARMONIC
        super().__init__(x, r0, box, progress, law=kind, c=1.0)
        self.calibrate()

    @property
    def diameter(self):
        """Nominal diameter ``D = 2 a R`` in the jammer's units."""
        return 2.0 * self.a * MEAN_RADIUS

    @property
    def unit(self):
        """``P0`` in the jammer's units (module docstring)."""
        d = self.diameter
        return self.c * d ** (3 - self.dim) if self.hertz else self.c / d**self.dim

    @property
    def pressure(self):
        return float(self.out[1] / (self.dim * self.volume)) / self.unit

    def calibrate(self):
        if not self.hertz:
            self.c = self.diameter**2
            return
        _p, _q, _s, overlap, _l = self.contacts()
        if len(overlap):
            r_star = 0.5 * self.a * MEAN_RADIUS
            self.c = 1.0 / (2.0 * math.sqrt(r_star * float(np.mean(overlap)) * self.a))

    def set_phi(self, phi):
        super().set_phi(phi)
        self.calibrate()

    def set_size(self, u):
        """Radii ``a r0`` with ``a^d = u`` (the solid fraction is proportional to ``u`` for
        a fixed set of particles); FIRE restarts from rest."""
        self.set_phi(self.phi * u / self.a**self.dim)

    def minimise(self, ftol, max_steps, fabs):
        # fabs comes in units of P0 D^(d-1), about the mean force at the target
        return super().minimise(
            ftol, max_steps, fabs * self.unit * self.diameter ** (self.dim - 1)
        )


def _check(n, pressure, law, dim, radius, cv, aspect, seed):
    if isinstance(dim, bool) or dim not in (2, 3):
        raise PackingError(f"dim must be 2 or 3, got {dim!r}")
    if isinstance(n, bool) or not isinstance(n, int | np.integer) or n < MIN_N[dim]:
        raise PackingError(f"n must be an integer >= {MIN_N[dim]} in {dim}D, got {n!r}")
    for name, value in (("pressure", pressure), ("radius", radius), ("aspect", aspect)):
        if isinstance(value, bool) or not isinstance(value, numbers.Real):
            raise PackingError(f"{name} must be a number, got {value!r}")
        if not (math.isfinite(value) and value > 0):
            raise PackingError(f"{name} must be a finite number > 0, got {value}")
    if dim == 3 and aspect != 1.0:
        raise PackingError(f"aspect must be 1 in 3D (a cubic cell), got {aspect}")
    check_cv_seed(cv, seed)
    if not law.force_law:
        raise PackingError(
            f"contact law '{law.name}' gives no forces: a packing at a pressure needs "
            "'harmonic', 'hertz' or 'hertz-mindlin'"
        )
    law.check_dimension(dim)
    check_memory(BYTES_PER_PARTICLE[dim] * int(n), f"generating {int(n):,} particles")


def _reduced_range_text(law, unit, dim):
    lo, hi = REDUCED_PRESSURE_RANGE
    what = "eps / D^d" if isinstance(law, Harmonic) else ("E*" if dim == 3 else "E* D")
    return (
        f"{lo:g} to {hi:g} in units of {what} = {unit:.4g} with D = 2 radius, "
        f"i.e. {lo * unit:.3g} to {hi * unit:.3g}"
    )


def _pressure(terms, volume, dim):
    """``p = (1/dV) sum_c fn |l|`` (eq. (2) of the paper, its trace over ``d``)."""
    return float(np.sum(terms.fn * terms.length) / (dim * volume))


def _kept(jam):
    """Keep-mask of the jammer's particles without the rattlers (iterated)."""
    p, q, _s, _overlap, _l = jam.contacts()
    return remove_rattlers(len(jam.r0), p, q, jam.dim + 1)


def _floor(result, box):
    """The floating-point floor of Newton's residual: ``ulp(L) max(kn) / mean(fn)``."""
    t = result.terms
    return float(np.spacing(np.max(box)) * np.max(t.kn) / t.mean_force)


class _Unjammed(Exception):
    """The state relaxed to (nearly) zero pressure: its solid fraction is below jamming."""


class _Unbalanced(PackingError):
    """Neither Newton nor FIRE balanced the state (the driver retries a smaller step)."""


class _Equilibrium:
    """Balance the jammer's state by Newton, FIRE tightening it first as needed.

    Newton runs on the particles that are not rattlers (the rattlers stay in the jammer,
    where FIRE moves them, and are left out of the packing).  Its law is the jammer's, in
    the jammer's units.
    """

    def __init__(self, jam, law, target, progress):
        self.jam = jam
        self.n_placed = len(jam.r0)
        self.law = law
        self.target = target
        self.progress = progress
        self.newton_iterations = 0
        self.newton_solves = 0
        self.fire_polish_steps = 0
        self.result = self.idx = None

    def kernel_law(self):
        """The law of the jammer's kernels as a ContactLaw (``E* = c``, ``eps = c``)."""
        c = self.jam.c
        return Hertz(2.0 * c, 0.0) if self.jam.hertz else Harmonic(c)

    def _unjammed(self, n_kept):
        return n_kept < max(MIN_JAMMED_FRACTION * self.n_placed, 2 * (self.jam.dim + 1))

    def balance(self, newton_first=False):
        """Balance the state: Newton from it (``newton_first``: a balanced state rescaled a
        little), else, and whenever Newton misses its floating-point floor, FIRE at the
        loose stage tolerance (the state may have to rearrange) and then at each tolerance
        of :data:`FIRE_POLISH` in turn, Newton after each one FIRE reaches (rattlers
        removed, repeatedly).

        Raises _Unjammed when the state relaxes to (nearly) zero pressure.
        """
        if newton_first and self._newton_balances(self.idx):
            return
        self._fire(STAGE_FORCE_TOL)
        for k, tol in enumerate(FIRE_POLISH):
            reached = self._fire(tol)
            last = k == len(FIRE_POLISH) - 1
            if (reached or last) and self._newton_balances(None):
                return
        raise _Unbalanced(
            f"the forces could not be balanced (residual {self.result.residual:.2e} of the "
            f"mean force after Newton from FIRE's tightest state): use a larger pressure"
        )

    def _fire(self, tol):
        """FIRE to ``tol`` of the mean force; whether it got there.  Raises _Unjammed."""
        jam = self.jam
        before = jam.steps
        # the absolute floor (reduced force units: the mean force at the target is about the
        # target pressure) lets an unjamming state stop early
        reached = jam.minimise(tol, FIRE_POLISH_STEPS, tol * self.target)
        self.fire_polish_steps += jam.steps - before
        if jam.pressure < 1e-2 * self.target:
            raise _Unjammed
        return reached

    def _newton_balances(self, idx):
        """Newton (:meth:`_newton`); whether it reached its floating-point floor."""
        result, idx = self._newton(idx)
        self.result, self.idx = result, idx
        if self.pressure() < 1e-2 * self.target:
            raise _Unjammed
        return result.residual <= max(NEWTON_ACCEPT * _floor(result, self.jam.box), NEWTON_TOL)

    def _newton(self, idx=None):
        """Newton on the particles ``idx`` (default: those that are not rattlers), again
        without the rattlers it leaves, until none is left.

        The rattlers stay in the jammer (FIRE moves them) but out of Newton and of the
        packing: where Newton moves the others they may come to overlap them, which is why
        a balanced state's own set is passed on to the next Newton (``idx``).
        """
        jam = self.jam
        if idx is None:
            idx = np.flatnonzero(_kept(jam))
        while True:
            if self._unjammed(len(idx)):
                raise _Unjammed
            result = newton(
                jam.x[idx], jam.box, jam.a * jam.r0[idx], self.kernel_law(),
                tol=NEWTON_TOL, progress=self.progress,
            )  # fmt: skip
            self.newton_iterations += result.iterations
            self.newton_solves += 1
            jam.x[idx] = result.x
            t = result.terms
            local = remove_rattlers(len(idx), t.p, t.q, jam.dim + 1)
            if local.all() or result.residual > NEWTON_FAILED:
                return result, idx  # balanced; or not, and FIRE is needed, not fewer particles
            idx = idx[local]

    def pressure(self):
        """Reduced pressure of the balanced state."""
        volume = float(np.prod(self.jam.box))
        return _pressure(self.result.terms, volume, self.jam.dim) / self.jam.unit

    def save(self):
        """The jammer's state and the balanced result, for :meth:`restore`."""
        jam = self.jam
        names = ("x", "v", "r0", "state", "out")
        return (
            {k: getattr(jam, k).copy() for k in names},
            {"a": jam.a, "c": jam.c, "skin": jam.skin},
            self.result,
            self.idx,
        )

    def restore(self, saved):
        arrays, scalars, self.result, self.idx = saved
        for k, v in {**arrays, **scalars}.items():
            setattr(self.jam, k, v.copy() if isinstance(v, np.ndarray) else v)


def _next_phi(jammed, phi_unjammed, phi_j_guess, target, beta):
    """The next size ``u = a^d`` (called ``phi``: the solid fraction is ``u`` times that of
    the particles at ``a = 1``) to balance.

    ``jammed`` holds ``(u, p)`` of the balanced states in order.  The reduced
    ``y = (p / target)^(1/beta)`` is about linear in ``u`` above jamming: the secant of the
    last two (or the line through the last one and the guessed jamming point
    ``phi_j_guess``) gives the target, stepped at most :data:`MAX_STEP_TO_JAMMING` of the
    way to the jamming point the line implies, and kept above the largest unjammed ``u``
    (else bisection).
    """
    f2, p2 = jammed[-1]
    y2 = (p2 / target) ** (1 / beta)
    phi_j = phi_j_guess
    if len(jammed) >= 2:
        f1, p1 = jammed[-2]
        y1 = (p1 / target) ** (1 / beta)
        if (y2 - y1) * (f2 - f1) > 0 and abs(f2 - f1) > 1e-12 * f2:
            phi_j = f2 - y2 * (f2 - f1) / (y2 - y1)
    phi = phi_j + (f2 - phi_j) / y2
    reach = MAX_STEP_TO_JAMMING * (f2 - phi_j)
    phi = float(np.clip(phi, f2 - reach, f2 + reach))
    if phi <= phi_unjammed * (1.0 + 1e-12):
        above = min((f for f, _p in jammed if f > phi_unjammed), default=f2)
        phi = 0.5 * (phi_unjammed + above)
    return phi


def _branch_ends_above(jammed, u, target, beta):
    """Whether the balanced states ``jammed`` (``(u, p)``) cannot reach the target above the
    unjammed size ``u``: the line through the two nearest above it, at ``u``, is still
    above the target by more than :data:`PRESSURE_TOL` (the branch unjams at a jump, which
    small packings do), or they are within ``1e-9`` of ``u``."""
    above = sorted({f: p for f, p in jammed if f > u}.items())  # one per size, the latest
    if not above:
        return False
    (f2, p2) = above[0]
    if f2 - u <= 1e-9 * u:
        return True
    y2 = (p2 / target) ** (1 / beta)
    if y2 <= 1.0 + PRESSURE_TOL or len(above) < 2:
        return False
    f3, p3 = above[1]
    slope = ((p3 / target) ** (1 / beta) - y2) / (f3 - f2)
    return slope > 0 and y2 - slope * (f2 - u) > (1.0 + PRESSURE_TOL) ** (1 / beta)


def _jamming_guess(stages, u, p, dim, beta):
    """Where ``y = p^(1/beta)`` vanishes on the line through FIRE's last two stages of
    distinct size (``(u, p)`` pairs), else as the bulk guess puts it from ``(u, p)``."""
    distinct = [st for st in stages if abs(st[0] - stages[-1][0]) > 1e-9 * stages[-1][0]]
    if distinct:
        (f1, q1), (f2, q2) = distinct[-1], stages[-1]
        y1, y2 = q1 ** (1 / beta), q2 ** (1 / beta)
        if (y2 - y1) * (f2 - f1) > 0:
            guess = f2 - y2 * (f2 - f1) / (y2 - y1)
            if 0 < guess < u * (1.0 - 1e-9):
                return guess
    # p ~ B (phi - phi_J) / phi (harmonic), its 3/2 power for Hertz with the same B
    return u * (1.0 - (p / _BULK_GUESS[dim]) ** (1 / beta))


def generate_pressurised(
    n,
    pressure,
    contact_law="harmonic",
    *,
    dim=2,
    radius=1.0,
    cv=DEFAULT_CV,
    aspect=1.0,
    seed=0,
    progress=False,
    **law_parameters,
):
    """A jammed frictionless packing in equilibrium at ``pressure`` under a contact law.

    Parameters
    ----------
    n : int
        Particles placed (>= 10 in 2D, >= 20 in 3D); the rattlers are removed.
    pressure : float
        Target pressure ``p = (1/dV) sum_c fn |l_c|`` in the law's units: ``eps / length^d``
        (harmonic), the unit of ``young`` (Hertz: Pa for SI; force per length in 2D).  Its
        reduced value ``p / P0`` must lie in :data:`REDUCED_PRESSURE_RANGE`.
    contact_law : str or ContactLaw
        ``"harmonic"`` (``epsilon``, default 1), ``"hertz"`` or ``"hertz-mindlin"`` (3D;
        ``young``, ``poisson``), as :func:`.contact_laws.contact_law`, or a law object.
        Hertz-Mindlin grains are compacted frictionless (Hertz forces only, no tangential
        force) and get Mindlin's ``kt = 8 G* a``.
    dim : {2, 3}
    radius : float
        Mean radius of the lognormal radii, in the length unit of the law (m for SI).
    cv : float
        Coefficient of variation of the radii.
    aspect : float
        Cell aspect ratio ``Lx / Ly`` (2D).
    seed : int
        The same seed gives the same packing bit for bit.
    progress : Reporter or callable, optional
        Receives the stages "jamming" (FIRE steps) and "equilibrium at the pressure" (FIRE
        and Newton steps, with the pressure and residual reached).
    **law_parameters
        The law's parameters (``epsilon``; ``young``, ``poisson``).

    Returns
    -------
    Assembly
        The overlapping pairs as contacts, ``kn``, ``kt``, ``fn`` per contact from the law;
        ``meta`` names the law, its parameters and units, the target and achieved pressure
        (and reduced), the coordination number ``z``, the residual force per particle
        (stored forces, and the law's forces at the stored positions), the rattlers
        removed and the protocol's counts.

    Raises
    ------
    PackingError
        A bad parameter, or the protocol could not reach the pressure.
    ContactLawError
        A bad contact law or parameter.
    """
    law = make_law(contact_law, **law_parameters)
    _check(n, pressure, law, dim, radius, cv, aspect, seed)
    n, pressure, radius, cv = int(n), float(pressure), float(radius), float(cv)
    aspect, seed = float(aspect), int(seed)
    unit = law.pressure_unit(2.0 * radius, dim)
    reduced = pressure / unit
    lo, hi = REDUCED_PRESSURE_RANGE
    if not lo <= reduced <= hi:
        raise PackingError(
            f"pressure {pressure:g} is {reduced:.3g} in reduced units; the generator "
            f"accepts {_reduced_range_text(law, unit, dim)}"
        )
    beta = 1.5 if isinstance(law, Hertz) else 1.0
    rng = np.random.default_rng(seed)
    r0 = lognormal_radii(n, cv, rng)
    box = _initial_cell(r0, dim, aspect)
    reporter = as_reporter(progress)
    noun = "disks" if dim == 2 else "spheres"
    with reporter.task(f"jamming {n} {noun} ({law.name})", unit="FIRE steps") as task:
        jam = _LawJammer(rng.random((n, dim)) * box, r0, box, task, law)
        try:
            relax_to_pressure(
                jam, max(reduced, HANDOVER_PRESSURE), bulk_guess=_BULK_GUESS[dim],
                force_tol=FORCE_TOL, final_steps=FINAL_STEPS, window=FIRE_WINDOW,
            )  # fmt: skip
        except PackingError:
            # the loose stages wandered near jamming: the balanced states below find the
            # way from wherever they stopped
            jam.stages = []
    with reporter.task("equilibrium at the pressure", unit="FIRE and Newton steps") as task:
        jam.progress = task  # FIRE's steps from here on count in this stage
        eq = _Equilibrium(jam, law, reduced, task)
        steps, branches = _search(eq, reduced, beta, task)
        # physical units: radii radius * r0, the cell and the centres scaled alike; Newton
        # again, for the round-off of the scaling
        factor = radius / jam.a
        idx = eq.idx
        x, box, r = jam.x[idx] * factor, jam.box * factor, jam.r0[idx] * radius
        final = newton(x, box, r, law, tol=NEWTON_TOL, progress=task)
        eq.newton_iterations += final.iterations
    return _assembly(final, box, r, law, eq, dict(
        n=n, pressure=pressure, reduced=reduced, unit=unit, radius=radius, cv=cv,
        aspect=aspect, seed=seed, jam=jam, pressure_steps=steps, branches=branches,
    ))  # fmt: skip


def _initial_cell(r0, dim, aspect):
    """The cell of the random initial state, at solid fraction :data:`PHI_START`."""
    if dim == 2:
        volume = np.pi * np.sum(r0**2) / PHI_START[2]
        box = np.array([np.sqrt(volume * aspect), np.sqrt(volume / aspect)])
    else:
        box = np.full(3, float(np.cbrt(4.0 / 3.0 * np.pi * np.sum(r0**3) / PHI_START[3])))
    if 2.0 * r0.max() + SKIN_RANGE[1] * r0.mean() >= box.min():
        raise PackingError(
            f"the largest particle (radius {r0.max():.3g} mean radii) is too large for the "
            f"cell ({box.min():.3g} mean radii): use a larger n or a smaller cv"
        )
    return box


def _search(eq, reduced, beta, task):
    """Balanced states along a secant/bisection in the size ``u = a^d`` until the pressure
    is within :data:`PRESSURE_TOL` of ``reduced`` (module docstring, step 3).

    Returns
    -------
    steps, branches : int
        Balanced (or unjammed) states tried, and jammed branches left for new ones.
    """
    jam = eq.jam
    dim = jam.dim
    # jamming as FIRE's last two stages put it (y linear in u = a^d, phi / u the solid
    # fraction of every particle placed at a = 1)
    unit_phi = jam.phi / jam.a**dim
    stages = [(st["phi"] / unit_phi, st["pressure"]) for st in jam.stages if st["pressure"] > 0]
    phi_j_guess = None
    jammed, phi_unjammed, saved = [], 0.0, None
    steps = compressions = branches = 0
    probed = False  # whether the branch is being followed below where it unjammed
    # relative size step of a compression from an unjammed state: to about half the target
    # pressure, as the bulk guess has it
    step = 0.5 * (reduced / _BULK_GUESS[dim]) ** (1 / beta)
    near = False  # whether the state is a balanced one rescaled: Newton first
    while True:
        try:
            eq.balance(newton_first=near)
        except _Unbalanced:
            if saved is None:
                raise
            # a smaller step from the last balanced state
            failed = jam.a**dim
            eq.restore(saved)
            jam.set_size(0.5 * (jam.a**dim + failed))
            near = True
        except _Unjammed:
            u = jam.a**dim
            # a branch that unjams again after its end was probed by continuation does end
            # above the target
            ends = probed or (
                saved is not None
                and _branch_ends_above(jammed, u, reduced, beta)
                and phi_unjammed == u  # (not a first unjamming far from the branch)
            )
            probed = False
            if saved is None or ends:
                # not jammed yet, or the jammed states end (unjam at a jump) above the
                # target: compress this unjammed state until it jams again, a new branch
                if ends:
                    jammed, saved, phi_j_guess, branches = [], None, None, branches + 1
                phi_unjammed = u
                jam.set_size(u * (1.0 + step * 2.0**compressions))
                compressions += 1
            else:
                phi_unjammed = max(phi_unjammed, u)
                eq.restore(saved)
                jam.set_size(_next_phi(jammed, phi_unjammed, phi_j_guess, reduced, beta))
            near = False
        else:
            compressions = 0
            if jam.a**dim < phi_unjammed:
                phi_unjammed = 0.0  # jammed below where a larger step unjammed: no bound
            jammed.append((jam.a**dim, eq.pressure()))
            task.set_status(
                f"p / p_target {jammed[-1][1] / reduced:.4f}, residual "
                f"{eq.result.residual:.1e}, {len(eq.idx)} particles"
            )
            saved = eq.save()
            if phi_j_guess is None:
                phi_j_guess = _jamming_guess(stages, *jammed[-1], dim, beta)
            if abs(jammed[-1][1] / reduced - 1.0) <= PRESSURE_TOL:
                return steps, branches
            if phi_unjammed and _branch_ends_above(jammed, phi_unjammed, reduced, beta):
                # the states found unjammed at phi_unjammed came from a large step; the
                # balanced ones stay above the target down to it: probe below it by
                # continuation (if they unjam again, the branch ends above the target)
                phi_unjammed, probed = 0.0, True
            near = True  # continuation: Newton from the rescaled state first
            jam.set_size(_next_phi(jammed, phi_unjammed, phi_j_guess, reduced, beta))
        steps += 1
        if steps > MAX_PRESSURE_STEPS:
            last = f"{jammed[-1][1] / reduced:.4g} of it" if jammed else "unjammed"
            raise PackingError(
                f"the pressure did not settle within {PRESSURE_TOL:g} of the target in "
                f"{MAX_PRESSURE_STEPS} steps (last {last}): use a larger n"
            )


def _assembly(final, box, r, law, eq, run):
    """The Assembly of the balanced state: contacts, the law's stiffnesses, projected forces."""
    dim = len(box)
    x, image = wrap(final.x, box)
    t = final.terms
    p, q, shift = canonical_edges(t.p, t.q, t.shift + image[t.q] - image[t.p])
    contacts = np.column_stack([p, q])
    bare = Assembly(box=box, x=x, r=r, contacts=contacts, shift=shift, kn=1.0, kt=0.0)
    state = law.state(bare)
    if state.n_open:  # pragma: no cover - the contacts are overlapping pairs
        raise PackingError(f"{state.n_open} contacts lost their overlap while being stored")
    normal = bare.normals
    fn, change = project_forces(len(x), p, q, normal, state.fn)
    mean_force = float(np.mean(fn))
    residual = _residual(len(x), p, q, normal, fn, mean_force)
    # the law's forces at the stored positions, recomputed from the stored file's arrays
    law_terms = contact_terms(x, box, r, p, q, shift, law)
    law_residual = _residual(
        len(x), law_terms.p, law_terms.q, law_terms.normal, law_terms.fn, mean_force
    )
    volume = float(np.prod(box))
    length = np.sqrt(np.einsum("ij,ij->i", bare.branch_vectors, bare.branch_vectors))
    achieved = float(np.sum(fn * length) / (dim * volume))
    z = 2.0 * len(p) / len(x)
    jam = run["jam"]
    n_rattlers = run["n"] - len(x)
    meta = {
        "generator": "granbounds.core.pressurised.generate_pressurised",
        "dim": dim,
        "n": run["n"],
        "cv": run["cv"],
        "aspect": run["aspect"],
        "seed": run["seed"],
        "mean_radius": run["radius"],
        "contact_law": law.to_dict(),
        "target_pressure": run["pressure"],
        "pressure": achieved,
        "pressure_unit": {
            "value": run["unit"],
            "definition": ("eps / D^d" if isinstance(law, Harmonic) else "E* D^(3-d)")
            + ", D = 2 mean_radius",
        },
        "reduced_pressure": achieved / run["unit"],
        "target_reduced_pressure": run["reduced"],
        "coordination_number": z,
        "excess_coordination": z - 2 * dim,
        "n_particles": int(len(x)),
        "n_contacts": int(len(p)),
        "rattlers_removed": int(n_rattlers),
        "eta": bare.solid_fraction,
        "residual_force": {
            "definition": "max over particles of |sum_c fn n_c| / mean fn",
            "max": residual[0],
            "rms": residual[1],
            "law_max": law_residual[0],
            "law_rms": law_residual[1],
            "law_definition": "the same with fn from the law at the stored positions",
            "mean_contact_force": mean_force,
            "projection_change": change,
        },
        "overlap": {
            "definition": "delta / (r_p + r_q)",
            "mean": float(np.mean(state.overlap / (r[p] + r[q]))),
            "max": float(np.max(state.overlap / (r[p] + r[q]))),
        },
        "protocol": {
            "jamming": "FIRE 2.0 at fixed cell with the law's forces, staged decompression",
            "equilibrium": "Newton on the sparse Hessian, rattlers removed, cell rescaled "
            "(secant) to the pressure; forces projected onto equilibrium",
            "handover_pressure": max(run["reduced"], HANDOVER_PRESSURE),
            "fire_steps": int(jam.steps),
            "fire_stages": len(jam.stages),
            "fire_polish_steps": int(eq.fire_polish_steps),
            "newton_iterations": int(eq.newton_iterations),
            "newton_solves": int(eq.newton_solves),
            "pressure_steps": int(run["pressure_steps"]),
            "branches": int(run["branches"]),
            "pressure_tolerance": PRESSURE_TOL,
            "rattlers": f"fewer than {dim + 1} force-bearing contacts, removed repeatedly",
        },
    }
    return Assembly(
        box=box, x=x, r=r, contacts=contacts, shift=shift, kn=state.kn, kt=state.kt,
        fn=fn, meta=meta,
    )  # fmt: skip


def _residual(n_particles, p, q, normal, fn, mean_force):
    """``(max, rms)`` over particles of ``|F_i| / mean_force``."""
    force = net_forces(n_particles, p, q, normal, fn)
    norm = np.sqrt(np.einsum("ij,ij->i", force, force)) / mean_force
    return float(norm.max()), float(np.sqrt(np.mean(norm**2)))
