"""Isotropic jammed packings of lognormal disks with a chosen coordination number.

The protocol (section 6 of the paper describes 50,000-disk isotropic assemblies from a fairly
wide lognormal size distribution, Gamma between 4 and 6):

1. **Radii** lognormal with mean 1 and coefficient of variation ``cv``; centres uniform in a
   periodic rectangular cell at a solid fraction above jamming.
2. **Jamming**: frictionless harmonic disks (contact force ``f = k delta``, unit stiffness ``k``
   and unit masses) are brought to mechanical equilibrium by FIRE energy minimisation; the
   disks are then shrunk (an isotropic decompression, affine in the radii) in stages, each
   followed by a new minimisation, until the pressure ``p = (1/2A) sum_c f_c |l_c|`` is
   ``p`` ~ ``pressure`` (1e-4 in units of ``k``): the packing is just above jamming and the
   touching pairs (overlap ``delta > 0``) are its force-bearing contact network.
3. **Rattlers**: particles with fewer than three force-bearing contacts (the 2D frictionless
   minimum for local stability) are removed, repeatedly, until none is left.
4. **Coordination number on demand**.  The bonds are taken from the periodic power (radical)
   triangulation of the remaining disks (:func:`.triangulation.periodic_triangulation`),
   whose edges include every touching pair (checked).  To raise ``Gamma = 2M/N`` above the
   jammed value, the triangulation edges are bonded in order of increasing normalised gap
   ``(|l| - r_p - r_q) / (r_p + r_q)``: near-contacts bridged by cement.  To lower it, the
   touching pairs with the smallest overlap are unbonded first, keeping every particle at two
   bonds or more and the removed bonds a forest of the dual (polygon) network, so the network
   stays connected, planar and spanning (every polygon a disk).  The bonds are therefore
   always a subset of a triangulation and the network is planar.

Everything is deterministic: the seed drives one ``numpy.random.Generator`` and the kernels
(:mod:`granbounds.core._jamming_kernels`) give the same bits for the same input.
"""

from __future__ import annotations

import numpy as np

from ..core import _jamming_kernels as jk
from ..core.assembly import Assembly
from ..core.cell import wrap
from ..core.limits import check_memory
from ..errors import GranboundsError, TopologyError
from ..progress import as_reporter
from . import _packing_kernels as kern
from .faces import polygons
from .triangulation import periodic_triangulation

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
#: Solid fraction at which the random initial state is quenched (above jamming).
PHI_START = 0.88
#: FIRE stops when the largest net force on a particle is FORCE_TOL times the mean contact
#: force in the final stage (the typical particle is much better balanced); the intermediate
#: stages, which only need the pressure, stop at STAGE_FORCE_TOL.
FORCE_TOL = 2e-2
STAGE_FORCE_TOL = 5e-2
#: Range of Gamma that can be produced: 3 (the least for a network with kt > 0 to keep its
#: polygons small) up to 6 (the full triangulation).
GAMMA_RANGE = (3.0, 6.0)

#: FIRE time step limit (unit masses and stiffness; a contact oscillates with period 4.4).
DT_MAX = 0.5
#: Verlet skin in mean radii (adapted between these limits).
SKIN_RANGE = (0.3, 1.5)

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


def eta_relation(gamma):
    """The paper's relation ``eta ~ (pi/Gamma) / tan(pi/Gamma)`` (Kruijt & Rothenburg 1996)."""
    t = np.pi / gamma
    return float(t / np.tan(t))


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


#: peak memory of the generator per disk placed (measured: 1.74 GB at 10^6 disks, see
#: benchmarks/bench_packing.py), for the estimate checked before anything is allocated
BYTES_PER_DISK = 1800


def _check(n, gamma, cv, aspect, seed):
    if isinstance(n, bool) or not isinstance(n, int | np.integer) or n < 10:
        raise PackingError(f"n must be an integer >= 10, got {n!r}")
    check_memory(BYTES_PER_DISK * int(n), f"generating {int(n):,} disks")
    if not (np.isfinite(gamma) and GAMMA_RANGE[0] <= gamma <= GAMMA_RANGE[1]):
        raise PackingError(f"gamma must be in [{GAMMA_RANGE[0]}, {GAMMA_RANGE[1]}], got {gamma}")
    if not (np.isfinite(aspect) and aspect > 0):
        raise PackingError(f"aspect must be > 0, got {aspect}")
    check_cv_seed(cv, seed)


def check_cv_seed(cv, seed):
    """Raise PackingError unless ``cv`` is finite and >= 0 and ``seed`` an integer >= 0."""
    if not (np.isfinite(cv) and cv >= 0):
        raise PackingError(f"cv must be a finite number >= 0, got {cv}")
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
        raise PackingError(f"seed must be an integer >= 0, got {seed!r}")


class _Jammer:
    """The soft-disk state of the jamming protocol (fixed cell, radii ``a * r0``).

    The 3D protocol (:mod:`granbounds.spatial.packing3d`) subclasses it with the sphere
    settings; both run the kernels of :mod:`granbounds.core._jamming_kernels`.
    """

    #: the dimension, FIRE's rms stopping fraction and the cell-list cells per cut-off of
    #: the shared kernels (:mod:`granbounds.core._jamming_kernels`)
    dim = 2
    rms_fraction = kern.RMS_FRACTION
    cells_per_cutoff = kern.CELLS_PER_CUTOFF

    def __init__(self, x, r0, box, progress):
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
    def phi(self):
        return float(np.pi * np.sum((self.a * self.r0) ** 2) / (self.box[0] * self.box[1]))

    @property
    def pressure(self):
        """``p = (1/2A) sum_pairs f |l|`` in units of the disk stiffness (scale invariant)."""
        return float(self.out[1] / (2.0 * self.box[0] * self.box[1]))

    def set_phi(self, phi):
        self.a = float(np.sqrt(phi / self.phi) * self.a)
        self.v[:] = 0.0
        self.state[:4] = [0.1 * DT_MAX, 0.25, 0.0, 0.0]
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
        """FIRE until max |F| <= max(ftol * mean contact force, fabs) or ``max_steps``."""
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

    @staticmethod
    def _length(l):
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
    jam : _Jammer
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


def _jam(r0, aspect, rng, pressure, progress):
    """Jammed frictionless packing at pressure ~ ``pressure``; returns the _Jammer."""
    n = len(r0)
    area = np.pi * np.sum(r0**2) / PHI_START
    box = np.array([np.sqrt(area * aspect), np.sqrt(area / aspect)])
    # the Verlet lists look at the 9 nearest images only: a cut-off below the cell width
    if 2.0 * r0.max() + SKIN_RANGE[1] * r0.mean() >= box.min():
        raise PackingError(
            f"the largest disk (radius {r0.max():.3g}) is too large for a cell of "
            f"{box[0]:.3g} x {box[1]:.3g}: use a larger n or a smaller cv"
        )
    jam = _Jammer(rng.random((n, 2)) * box, r0, box, progress)
    return relax_to_pressure(jam, pressure)


def relax_to_pressure(
    jam,
    pressure,
    bulk_guess=0.5,
    force_tol=FORCE_TOL,
    stage_tol=STAGE_FORCE_TOL,
    final_steps=None,
):
    """Decompress the jammer in stages, FIRE after each, until its pressure is ``pressure``.

    Parameters
    ----------
    jam : _Jammer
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

    Returns
    -------
    _Jammer, with ``stages`` (list of dicts) set.
    """
    fabs = 1e-4 * pressure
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
        on_target = 0.7 * pressure <= p <= 1.5 * pressure
        if final and final_steps is not None and on_target:
            break
        if p > 1e-2 * pressure:
            jammed.append((jam.phi, p))
        else:
            # unjammed (or a loosely converged state that relaxed away): jamming lies above
            phi_unjammed = max(phi_unjammed, jam.phi)
            jammed = [s for s in jammed if s[0] > phi_unjammed]
        if converged and 0.7 * pressure <= p <= 1.5 * pressure:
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


def generate_packing(n, gamma, cv=DEFAULT_CV, aspect=1.0, seed=0, progress=False, dim=2):
    """A jammed isotropic packing of lognormal disks bonded to coordination number ``gamma``.

    Parameters
    ----------
    n : int
        Number of disks placed (>= 10); rattlers are removed, so the assembly has fewer.
    gamma : float
        Target coordination number ``Gamma = 2M/N`` in [3, 6], reached within ``1/N``
        ([4, 10] in 3D).
    cv : float
        Coefficient of variation of the lognormal radii (mean radius 1).
    aspect : float
        Cell aspect ratio ``Lx / Ly`` (2D only; the 3D cell is a cube).
    seed : int
        Seed of the random generator; the same seed gives the same assembly bit for bit.
    progress : Reporter or callable, optional
        Receives the stages "jamming" (FIRE steps, with phi and the pressure) and "bonding"
        (:mod:`granbounds.progress`); the function itself prints nothing.
    dim : {2, 3}
        Disks in a periodic rectangle, or spheres in a periodic cube
        (:func:`.packing3d.generate_packing3d`).

    Returns
    -------
    Assembly
        ``kn = 1``, ``kt = 0.5``; ``meta`` holds the parameters, the seed and the measured
        statistics (achieved Gamma, eta and ``eta_relation = (pi/Gamma)/tan(pi/Gamma)``,
        fabric anisotropy, overlaps, rattlers removed, bonds added/removed, pressure).
    """
    if isinstance(dim, bool) or dim not in (2, 3):
        raise PackingError(f"dim must be 2 or 3, got {dim!r}")
    if dim == 3:
        if aspect != 1.0:
            raise PackingError(f"aspect must be 1 in 3D (a cubic cell), got {aspect}")
        from ..spatial.packing3d import generate_packing3d

        return generate_packing3d(n, gamma, cv=cv, seed=seed, progress=progress)
    _check(n, gamma, cv, aspect, seed)
    n, gamma, cv, aspect, seed = int(n), float(gamma), float(cv), float(aspect), int(seed)
    rng = np.random.default_rng(seed)
    r0 = lognormal_radii(n, cv, rng)
    reporter = as_reporter(progress)
    with reporter.task(f"jamming {n} disks", unit="FIRE steps") as task:
        jam = _jam(r0, aspect, rng, DEFAULT_PRESSURE, task)
    bonding = reporter.task(f"bonding to Gamma {gamma:g}")
    box, x, r, p, q, shift, overlap, r0, n_rattlers = jammed_contacts(jam, 3, "disks")
    eta_packing = float(np.pi * np.sum(r0**2) / (box[0] * box[1]))
    n_kept = len(x)
    contact_normals = x[q] + shift * box - x[p]
    jammed_anisotropy, _ = fabric_anisotropy(
        contact_normals / np.hypot(*contact_normals.T)[:, None]
    )
    n_jammed = len(p)

    tri_c, tri_s = periodic_triangulation(x, box, radii=r)
    tp, tq, ts = canonical_edges(tri_c[:, 0], tri_c[:, 1], tri_s)
    tri_keys = edge_keys(tp, tq, ts, n_kept)
    contact_keys = edge_keys(p, q, shift, n_kept)
    in_tri = np.isin(contact_keys, tri_keys)
    n_not_in_tri = int((~in_tri).sum())

    target_m = int(round(gamma * n_kept / 2.0))
    if target_m >= int(in_tri.sum()):
        # bond the triangulation edges with the smallest normalised gap
        l = x[tq] + ts * box - x[tp]
        gap = (np.hypot(l[:, 0], l[:, 1]) - r[tp] - r[tq]) / (r[tp] + r[tq])
        order = np.lexsort((tri_keys, gap))[:target_m]
        order.sort()
        bp, bq, bs, bgap = tp[order], tq[order], ts[order], gap[order]
        is_contact = np.isin(tri_keys[order], contact_keys)
        added = ~is_contact
        n_added, n_removed = int(added.sum()), 0
        gap_added = bgap[added]
    else:
        bp, bq, bs, ov = p[in_tri], q[in_tri], shift[in_tri], overlap[in_tri]
        net = Assembly(box=box, x=x, r=r, contacts=np.column_stack([bp, bq]), shift=bs)
        faces = polygons(net, check_planar=False)
        degree = net.degree.copy()
        parent = np.arange(faces.n_polygons)
        removed = np.zeros(len(bp), bool)
        order = np.lexsort((np.arange(len(bp)), ov / (r[bp] + r[bq])))
        need = len(bp) - target_m
        for min_degree in (2, 1):
            need -= kern.greedy_removal(
                order,
                bp,
                bq,
                faces.left,
                faces.right,
                degree,
                parent,
                removed,
                need,
                min_degree,
            )
            if need == 0:
                break
        if need:
            raise PackingError(
                f"could not lower Gamma to {gamma} keeping the network connected and spanning"
            )
        bp, bq, bs = bp[~removed], bq[~removed], bs[~removed]
        n_added, n_removed = 0, int(removed.sum())
        gap_added = np.zeros(0)
    contacts = np.column_stack([bp, bq])
    assembly = Assembly(box=box, x=x, r=r, contacts=contacts, shift=bs, kn=1.0, kt=0.5)
    # the bonds are triangulation edges, so planar; check it, and that they span the cell
    try:
        faces = polygons(assembly)
    except TopologyError as exc:  # pragma: no cover - a bug, never bad input
        raise TopologyError(f"generated network is not a spanning planar network: {exc}") from None
    bonding.close()  # (on an error the reporter's task is simply left unfinished)
    achieved = assembly.coordination_number
    anisotropy, fabric = fabric_anisotropy(assembly.normals)
    rel_overlap = overlap / (r[p] + r[q])
    degree = assembly.degree
    meta = {
        "generator": "granbounds.planar.packing.generate_packing",
        "n": n,
        "gamma": gamma,
        "cv": cv,
        "aspect": aspect,
        "seed": seed,
        "mean_radius": MEAN_RADIUS,
        "protocol": {
            "contact_law": "frictionless harmonic disks, f = k delta, unit k and masses",
            "minimiser": "FIRE 2.0",
            "force_tolerance": FORCE_TOL,
            **jamming_meta(jam, PHI_START),
            "bonding": "power-triangulation edges by increasing gap/(r_p + r_q)"
            if n_added or not n_removed
            else "smallest-overlap contacts unbonded, dual forest, degree >= 2",
        },
        "pressure": jam.pressure,
        "residual_force": residual_meta(jam),
        "eta_packing": eta_packing,
        "n_particles": int(assembly.n_particles),
        "n_contacts": int(assembly.n_contacts),
        "n_polygons": int(faces.n_polygons),
        "rattlers_removed": n_rattlers,
        "jammed": {
            "n_contacts": n_jammed,
            "coordination_number": 2.0 * n_jammed / n_kept,
            "fabric_anisotropy": jammed_anisotropy,
            "contacts_not_in_triangulation": n_not_in_tri,
        },
        "bonds_added": n_added,
        "bonds_removed": n_removed,
        "coordination_number": achieved,
        "eta": assembly.solid_fraction,
        "eta_relation": eta_relation(achieved),
        "fabric_anisotropy": anisotropy,
        "fabric_tensor": fabric.tolist(),
        "min_degree": int(degree.min()),
        **bonding_meta(rel_overlap, gap_added),
    }
    return Assembly(box=box, x=x, r=r, contacts=contacts, shift=bs, kn=1.0, kt=0.5, meta=meta)
