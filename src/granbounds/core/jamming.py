"""The jamming protocol shared by disks and spheres: soft particles, FIRE, decompression.

A :class:`Jammer` holds soft frictionless particles in a fixed periodic cell (radii
``a * r0``) and relaxes them with the FIRE kernels of :mod:`._jamming_kernels`;
:func:`relax_to_pressure` decompresses it in stages until its pressure is on target, and
:func:`jammed_contacts` reads off the force-bearing network, rattlers removed.  The 2D and 3D
generators (:mod:`granbounds.planar.packing`, :mod:`granbounds.spatial.packing3d`) and the
packings at a pressure (:mod:`.pressurised`) build on it; both dimensions import it from here,
downward, so neither generator imports the other's module.

Everything is deterministic: the kernels give the same bits for the same input.
"""

from __future__ import annotations

import numpy as np

from ..errors import GranboundsError
from . import _jamming_kernels as jk
from .cell import wrap

#: Coefficient of variation of the lognormal radii.  The cell of N jammed disks of mean radius
#: 1 is ``L = sqrt(N pi (1 + cv^2) / eta_J)`` wide; measured eta_J = 0.843, 0.845, 0.849 at
#: cv = 0.1, 0.2, 0.3 give L = 434, 440, 449 at N = 50,000, against L_box ~ 425 R_avg in the
#: paper (sec. 6.3), which no cv reaches at the jammed density (eta_J <= 0.85 makes L >= 430).
#: 0.2 keeps the distribution wide enough not to crystallise, within 3.5% of the paper's cell.
DEFAULT_CV = 0.2
#: Target pressure of the jammed packing, in units of the disk stiffness (f = k delta).
DEFAULT_PRESSURE = 1e-4
#: Mean particle radius.
MEAN_RADIUS = 1.0
#: FIRE stops when the largest net force on a particle is FORCE_TOL times the mean contact
#: force in the final stage (the typical particle is much better balanced); the intermediate
#: stages, which only need the pressure, stop at STAGE_FORCE_TOL.
FORCE_TOL = 2e-2
STAGE_FORCE_TOL = 5e-2

#: FIRE time step limit (unit masses and stiffness; a contact oscillates with period 4.4).
DT_MAX = 0.5
#: Verlet skin in mean radii (adapted between these limits).
SKIN_RANGE = (0.3, 1.5)
#: FIRE also stops when the rms residual is this fraction of the max-residual threshold, per
#: dimension (0.2 in 3D: the slow modes of 3D packings near jamming make the last halving of
#: the rms residual cost as much as the whole decompression).
RMS_FRACTION = {2: 0.1, 3: 0.2}
#: Cell-list cells per neighbour cut-off, per dimension: as wide as the cut-off in 2D (a
#: 3 x 3 stencil); half of it in 3D, each sphere searching the cells within its own reach
#: (about half the volume of cut-off-wide cells in a polydisperse packing).
CELLS_PER_CUTOFF = {2: 1, 3: 2}

_MAX_STAGES = 30
_STEPS_PER_STAGE = 20_000


class PackingError(GranboundsError, ValueError):
    """A packing parameter is out of range, or the protocol could not reach its target."""


def lognormal_radii(n, cv, rng, mean=MEAN_RADIUS):
    """``n`` lognormal radii of mean ``mean`` and coefficient of variation ``cv``.

    ``ln r`` is normal with ``sigma^2 = ln(1 + cv^2)`` and ``mu = ln(mean) - sigma^2 / 2``.
    """
    sigma = np.sqrt(np.log1p(cv * cv))
    return rng.lognormal(np.log(mean) - 0.5 * sigma * sigma, sigma, n)


def fabric_anisotropy(normals):
    """Anisotropy of the second-order fabric tensor of contact normals (2D or 3D).

    ``F = (1/M) sum_c n_c n_c^T`` (trace 1).

    * 2D: ``a = 2 (lambda_max - lambda_min) / trace(F)``, so that a normal density
      ``(1 + a cos 2(theta - theta_0)) / (2 pi)`` has anisotropy ``a``.  For M independent
      isotropic normals ``a`` is about ``sqrt(pi / M)``.
    * 3D: the normal density ``(1 + a_ij n_i n_j) / (4 pi)`` (``a_ij`` deviatoric) has
      fabric ``F = I/3 + (2/15) a``, so ``a = (15/2) dev F``; the anisotropy is its
      von Mises norm ``a = sqrt((3/2) a_ij a_ij)``, which is ``a`` for the axisymmetric
      density ``1 + a (cos^2 theta - 1/3)``.  For M independent isotropic normals its root
      mean square is ``7.5 / sqrt(M)`` (``E |dev F|^2 = 2 / (3M)``).

    Returns
    -------
    anisotropy : float
    fabric : (d, d) array
    """
    n = np.asarray(normals, float)
    fabric = n.T @ n / len(n)
    if n.shape[1] == 3:
        dev = 7.5 * (fabric / np.trace(fabric) - np.eye(3) / 3.0)
        return float(np.sqrt(1.5 * np.sum(dev * dev))), fabric
    lam = np.linalg.eigvalsh(fabric)
    return float(2.0 * (lam[1] - lam[0]) / np.trace(fabric)), fabric


def check_cv_seed(cv, seed):
    """Raise PackingError unless ``cv`` is finite and >= 0 and ``seed`` an integer >= 0."""
    if not (np.isfinite(cv) and cv >= 0):
        raise PackingError(f"cv must be a finite number >= 0, got {cv}")
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
        raise PackingError(f"seed must be an integer >= 0, got {seed!r}")


class Jammer:
    """The soft-particle state of the jamming protocol (fixed cell, radii ``a * r0``).

    Disks (``d = 2``) or spheres (``d = 3``), the dimension that of ``x``; both run the
    kernels of :mod:`._jamming_kernels` with the settings of the dimension
    (:data:`RMS_FRACTION`, :data:`CELLS_PER_CUTOFF`).

    Parameters
    ----------
    x : (N, d) array
        Centres in the cell (updated in place by :meth:`minimise`).
    r0 : (N,) array
        Radii at ``a = 1``.
    box : (d,) array
    progress : Task or None
        Receives the FIRE steps and a status line.
    law, c : int, float
        Contact law of the kernels (``jk.LAW_UNIT``, ``LAW_HARMONIC``, ``LAW_HERTZ``) and its
        stiffness; by default ``f = delta``, the unit harmonic springs of the generators.
    """

    def __init__(self, x, r0, box, progress, law=jk.LAW_UNIT, c=1.0):
        self.law = law
        self.c = c
        self.dim = x.shape[1]
        self.rms_fraction = RMS_FRACTION[self.dim]
        self.cells_per_cutoff = CELLS_PER_CUTOFF[self.dim]
        self.x = x
        self.v = np.zeros_like(x)
        self.r0 = r0
        self.box = box
        self.a = 1.0
        self.state = np.array([0.1 * DT_MAX, 0.25, 0.0, 0.0, DT_MAX, 0.0])
        self.skin = SKIN_RANGE[0]
        self.out = np.zeros(6)
        self.steps = 0
        self.rebuilds = 0
        self.progress = progress

    @property
    def volume(self):
        """Measure of the cell: area (2D) or volume (3D)."""
        if self.dim == 3:
            return float(self.box[0] * self.box[1] * self.box[2])
        return float(self.box[0] * self.box[1])

    @property
    def phi(self):
        """Solid fraction of the particles of radii ``a * r0``."""
        if self.dim == 3:
            return float(4.0 / 3.0 * np.pi * np.sum((self.a * self.r0) ** 3) / self.volume)
        return float(np.pi * np.sum((self.a * self.r0) ** 2) / (self.box[0] * self.box[1]))

    @property
    def pressure(self):
        """``p = (1/dV) sum_pairs f |l|`` in units of the contact stiffness (``f = k delta``,
        unit ``k``: scale invariant in 2D, in units of ``k`` per length unit of the cell
        in 3D)."""
        return float(self.out[1] / (self.dim * self.volume))

    def set_phi(self, phi):
        """Rescale the radii to solid fraction ``phi`` and restart FIRE from rest."""
        if self.dim == 3:
            self.a = float(np.cbrt(phi / self.phi) * self.a)
        else:
            self.a = float(np.sqrt(phi / self.phi) * self.a)
        self.v[:] = 0.0
        self.state[:4] = [0.1 * self.state[4], 0.25, 0.0, 0.0]
        self.state[5] = 0.0
        self.skin = SKIN_RANGE[0]

    def neighbours(self, skin):
        """Wrap, sort the particles by cell (memory locality) and build the Verlet list."""
        self.x, _ = wrap(self.x, self.box)
        rad = self.a * self.r0
        order = jk.cell_order(self.x, self.box, 2.0 * float(rad.max()) + skin)
        self.x, self.v, self.r0 = self.x[order], self.v[order], self.r0[order]
        return jk.neighbour_list(self.x, self.box, self.a * self.r0, skin, self.cells_per_cutoff)

    def minimise(self, ftol, max_steps, fabs):
        """FIRE until ``max |F| <= max(ftol * mean contact force, fabs)`` or ``max_steps``."""
        mean_r = self.a * float(np.mean(self.r0))
        budget = max_steps
        while True:
            skin = self.skin * mean_r
            start, nbr, off = self.neighbours(skin)
            x_ref = self.x.copy()
            rad = self.a * self.r0
            before = self.state[5]
            chunk = min(budget, 2000)
            status = jk.fire(
                self.x,
                self.v,
                rad,
                start,
                nbr,
                off,
                x_ref,
                skin,
                ftol,
                chunk,
                fabs,
                self.state,
                self.out,
                self.rms_fraction,
                jk.AXES[self.dim],
                self.law,
                self.c,
            )
            done = int(self.state[5] - before)
            self.steps += done
            budget -= done
            if self.progress is not None:
                self.progress.set_status(
                    f"phi {self.phi:.4f} p {self.pressure:.2e} |F|max/f {self._frel():.1e}"
                )
                self.progress.update(done)
            if status == jk.REBUILD:
                self.rebuilds += 1
                # a wider skin when lists expire quickly (early, large motions), and back
                if done < 25:
                    self.skin = min(1.5 * self.skin, SKIN_RANGE[1])
                elif done > 400:
                    self.skin = max(self.skin / 1.5, SKIN_RANGE[0])
                continue
            if status == jk.CONVERGED or budget <= 0:
                return status == jk.CONVERGED
            # a whole chunk without a rebuild: the motions are small, narrow the skin
            self.skin = max(self.skin / 1.5, SKIN_RANGE[0])

    def _frel(self):
        return float(self.out[2] / self.out[3]) if self.out[3] > 0 else 0.0

    def _length(self, l):
        if self.dim == 3:
            return np.sqrt(np.einsum("ij,ij->i", l, l))
        return np.hypot(l[:, 0], l[:, 1])

    def contacts(self):
        """Touching pairs ``(p, q, shift)`` (each once), their overlaps and lengths."""
        start, nbr, off = self.neighbours(0.0)
        rad = self.a * self.r0  # after the sort by cell
        p, q, shift, off = half_pairs(start, nbr, off, self.box)
        l = self.x[q] + off - self.x[p]
        d = self._length(l)
        overlap = rad[p] + rad[q] - d
        touch = overlap > 0
        return p[touch], q[touch], shift[touch], overlap[touch] / self.a, d[touch] / self.a


def jammed_contacts(jam, min_contacts, noun):
    """The contact network of a jammed state, in the cell of mean radius 1, rattlers removed.

    Parameters
    ----------
    jam : Jammer
        After :func:`relax_to_pressure`.
    min_contacts : int
        ``d + 1``: fewer frictionless contacts make a rattler (:func:`remove_rattlers`).
    noun : str
        "disks" or "spheres", for the error message.

    Returns
    -------
    box, x, r : the cell and the kept particles (cell order)
    p, q, shift, overlap : the touching pairs of the kept particles, canonical
        (:func:`canonical_edges`), and their overlaps
    r_all : (N,) the radii of every particle placed (cell order)
    n_rattlers : int
    """
    p, q, shift, overlap, _length = jam.contacts()
    r_all = jam.r0  # the particles are now in cell order
    box = jam.box / jam.a
    x, image = wrap(jam.x / jam.a, box)
    shift = shift + image[q] - image[p]
    n = len(r_all)
    keep = remove_rattlers(n, p, q, min_contacts)
    if keep.sum() < min_contacts + 1:
        raise PackingError(
            f"only {int(keep.sum())} of {n} {noun} are in the jammed network: use a larger n"
        )
    new_index = np.cumsum(keep) - 1
    live = keep[p] & keep[q]
    p, q, shift, overlap = new_index[p[live]], new_index[q[live]], shift[live], overlap[live]
    p, q, shift = canonical_edges(p, q, shift)
    return box, x[keep], r_all[keep], p, q, shift, overlap, r_all, int(n - keep.sum())


def jamming_meta(jam, phi_start):
    """The ``protocol`` entries of the jamming stages (part of the packing ``meta``)."""
    return {
        "target_pressure": DEFAULT_PRESSURE,
        "phi_start": phi_start,
        "stages": jam.stages,
        "fire_steps": int(jam.steps),
        "neighbour_rebuilds": int(jam.rebuilds),
    }


def residual_meta(jam):
    """The ``residual_force`` entry of the packing ``meta``: FIRE's final residuals."""
    return {
        "max": float(jam.out[2]),
        "rms": float(jam.out[5]),
        "mean_contact_force": float(jam.out[3]),
    }


def bonding_meta(rel_overlap, gap_added):
    """The ``overlap`` and ``added_gap`` entries of the packing ``meta``."""
    return {
        "overlap": {
            "definition": "delta / (r_p + r_q) of the touching pairs of the jammed network",
            "mean": float(rel_overlap.mean()),
            "median": float(np.median(rel_overlap)),
            "max": float(rel_overlap.max()),
        },
        "added_gap": {
            "definition": "gap / (r_p + r_q) of the bridged near-contacts",
            "count": int(len(gap_added)),
            "mean": float(gap_added.mean()) if len(gap_added) else 0.0,
            "max": float(gap_added.max()) if len(gap_added) else 0.0,
        },
    }


def half_pairs(start, nbr, off, box):
    """Each pair of a Verlet list once: ``p < q``, or ``p == q`` with a positive shift.

    Returns
    -------
    p, q : (K,) int arrays
    shift : (K, d) int array
    off : (K, d) float array, ``shift * box``
    """
    owner = np.repeat(np.arange(len(start) - 1), np.diff(start))
    shift = np.rint(off / box).astype(np.int64)
    keep = (owner < nbr) | ((owner == nbr) & _positive_shift(shift))
    return owner[keep], nbr[keep], shift[keep], off[keep]


def relax_to_pressure(
    jam,
    pressure,
    bulk_guess=0.5,
    force_tol=FORCE_TOL,
    stage_tol=STAGE_FORCE_TOL,
    final_steps=None,
    window=(0.7, 1.5),
    fabs=None,
):
    """Decompress the jammer in stages, FIRE after each, until its pressure is ``pressure``.

    Parameters
    ----------
    jam : Jammer
        Soft particles at a solid fraction above jamming; updated in place.
    pressure : float
        Target pressure in units of the contact stiffness.
    bulk_guess : float
        ``dp/dphi`` used until two jammed states give a secant.
    force_tol, stage_tol : float
        FIRE tolerance (fraction of the mean contact force) of the final and the
        intermediate stages.
    final_steps : int, optional
        Step budget of the final (tight) stage.  When given, a final stage that runs out of
        it is accepted if the pressure is on target (its state already passed
        ``stage_tol``); the stage record says ``converged: False``.  By default the final
        stage has the budget of any stage and must converge.
    window : (float, float)
        The pressure is on target between ``window[0] * pressure`` and
        ``window[1] * pressure``.
    fabs : float, optional
        Absolute floor of FIRE's force tolerance (default ``1e-4 * pressure``).

    Returns
    -------
    Jammer, with ``stages`` (list of dicts) set.
    """
    fabs = 1e-4 * pressure if fabs is None else fabs
    low, high = window
    jammed = []  # (phi, p) of jammed states, in order
    phi_unjammed = 0.0
    stages = []
    final = False
    for _stage in range(_MAX_STAGES):
        tol = force_tol if final else stage_tol
        budget = final_steps if final and final_steps is not None else _STEPS_PER_STAGE
        converged = jam.minimise(tol, budget, fabs)
        p = jam.pressure
        stages.append(
            {"phi": jam.phi, "pressure": p, "steps": jam.steps, "converged": bool(converged)}
        )
        on_target = low * pressure <= p <= high * pressure
        if final and final_steps is not None and on_target:
            break
        if p > 1e-2 * pressure:
            jammed.append((jam.phi, p))
        else:
            # unjammed (or a loosely converged state that relaxed away): jamming lies above
            phi_unjammed = max(phi_unjammed, jam.phi)
            jammed = [s for s in jammed if s[0] > phi_unjammed]
        if converged and low * pressure <= p <= high * pressure:
            if final:
                break
            final = True  # the pressure is right: balance the forces more tightly
            continue
        final = False
        # p is linear in phi above jamming: secant slope of the last two jammed states
        slope = 0.0
        if len(jammed) >= 2 and jammed[-1][0] != jammed[-2][0]:
            (f1, p1), (f2, p2) = jammed[-2], jammed[-1]
            slope = (p2 - p1) / (f2 - f1)
        if slope <= 0:
            slope = bulk_guess  # about the bulk modulus of a jammed packing, units of k
        if p > 1e-2 * pressure:
            # large decompressions cost many FIRE steps: at most a factor 8 per stage,
            # and aim slightly high so the state stays jammed
            aim = max(pressure, p / 8.0)
            phi_new = jam.phi - 0.9 * (p - aim) / slope
            if phi_new <= phi_unjammed:
                phi_new = 0.5 * (phi_unjammed + jam.phi)
        else:
            phi_new = phi_unjammed + 1.2 * pressure / slope
            if jammed:
                phi_new = min(phi_new, 0.5 * (phi_unjammed + jammed[-1][0]))
        jam.set_phi(phi_new)
    else:
        raise PackingError(
            f"the jamming protocol did not reach pressure {pressure:g} in {_MAX_STAGES} "
            f"stages (last p = {jam.pressure:.3g} at phi = {jam.phi:.4f})"
        )
    jam.stages = stages
    return jam


def remove_rattlers(n, p, q, min_contacts=3):
    """Keep-mask of particles after iterated removal of those with < ``min_contacts``.

    ``min_contacts = d + 1`` (3 for disks, 4 for spheres) is the least number of
    frictionless (purely repulsive, normal) contacts that can hold a particle in stable
    equilibrium: fewer normals always lie in a closed half-space.
    """
    keep = np.ones(n, bool)
    while True:
        live = keep[p] & keep[q]
        degree = np.bincount(p[live], minlength=n) + np.bincount(q[live], minlength=n)
        drop = keep & (degree < min_contacts)
        if not drop.any():
            return keep
        keep &= ~drop


def _positive_shift(s):
    """Whether each integer shift row is lexicographically positive (first non-zero > 0)."""
    pos = s[:, -1] > 0
    for k in range(s.shape[1] - 2, -1, -1):
        pos = (s[:, k] > 0) | ((s[:, k] == 0) & pos)
    return pos


def canonical_edges(p, q, s):
    """Edges ``(p, q, s)`` and ``(q, p, -s)`` brought to one form: ``p < q``, or ``p == q``
    with a lexicographically positive shift ``s`` (any dimension)."""
    flip = (p > q) | ((p == q) & _positive_shift(-s))
    return np.where(flip, q, p), np.where(flip, p, q), np.where(flip[:, None], -s, s)


def edge_keys(p, q, s, n):
    """One int64 key per canonical edge (shifts in -1..1, any dimension)."""
    key = p * n + q
    for k in range(s.shape[1]):
        key = key * 3 + (s[:, k] + 1)
    return key
