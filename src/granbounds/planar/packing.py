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
(:mod:`granbounds.core.jamming`) give the same bits for the same input.
"""

from __future__ import annotations

import numpy as np

from ..core.assembly import Assembly
from ..core.jamming import (
    DEFAULT_CV,
    DEFAULT_PRESSURE,
    DT_MAX,
    FORCE_TOL,
    MEAN_RADIUS,
    SKIN_RANGE,
    STAGE_FORCE_TOL,
    Jammer,
    PackingError,
    bonding_meta,
    canonical_edges,
    check_cv_seed,
    edge_keys,
    fabric_anisotropy,
    half_pairs,
    jammed_contacts,
    jamming_meta,
    lognormal_radii,
    relax_to_pressure,
    remove_rattlers,
    residual_meta,
)
from ..core.limits import check_memory
from ..errors import TopologyError
from ..progress import as_reporter
from . import _packing_kernels as kern
from .faces import polygons
from .triangulation import periodic_triangulation

__all__ = [
    # the shared protocol (granbounds.core.jamming), re-exported where it was first defined
    "DEFAULT_CV",
    "DEFAULT_PRESSURE",
    "DT_MAX",
    "FORCE_TOL",
    "MEAN_RADIUS",
    "SKIN_RANGE",
    "STAGE_FORCE_TOL",
    "PackingError",
    "bonding_meta",
    "canonical_edges",
    "check_cv_seed",
    "edge_keys",
    "fabric_anisotropy",
    "half_pairs",
    "jammed_contacts",
    "jamming_meta",
    "lognormal_radii",
    "relax_to_pressure",
    "remove_rattlers",
    "residual_meta",
    # 2D
    "BYTES_PER_DISK",
    "GAMMA_RANGE",
    "PHI_START",
    "eta_relation",
    "generate_packing",
]

#: Solid fraction at which the random initial state is quenched (above jamming).
PHI_START = 0.88
#: Range of Gamma that can be produced: 3 (the least for a network with kt > 0 to keep its
#: polygons small) up to 6 (the full triangulation).
GAMMA_RANGE = (3.0, 6.0)


def eta_relation(gamma):
    """The paper's relation ``eta ~ (pi/Gamma) / tan(pi/Gamma)`` (Kruijt & Rothenburg 1996)."""
    t = np.pi / gamma
    return float(t / np.tan(t))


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


def _jam(r0, aspect, rng, pressure, progress):
    """Jammed frictionless packing at pressure ~ ``pressure``; returns the Jammer."""
    n = len(r0)
    area = np.pi * np.sum(r0**2) / PHI_START
    box = np.array([np.sqrt(area * aspect), np.sqrt(area / aspect)])
    # the Verlet lists look at the 9 nearest images only: a cut-off below the cell width
    if 2.0 * r0.max() + SKIN_RANGE[1] * r0.mean() >= box.min():
        raise PackingError(
            f"the largest disk (radius {r0.max():.3g}) is too large for a cell of "
            f"{box[0]:.3g} x {box[1]:.3g}: use a larger n or a smaller cv"
        )
    jam = Jammer(rng.random((n, 2)) * box, r0, box, progress)
    return relax_to_pressure(jam, pressure)


def _normal_anisotropy(l):
    """Fabric anisotropy of the directions of branch vectors ``l`` (M, 2)."""
    return fabric_anisotropy(l / np.hypot(*l.T)[:, None])[0]


def _triangulated(x, r, box, p, q, shift):
    """The power triangulation's edges ``(p, q, shift, keys)``, the contacts' keys, and
    which contacts are triangulation edges."""
    n = len(x)
    tri_c, tri_s = periodic_triangulation(x, box, radii=r)
    tp, tq, ts = canonical_edges(tri_c[:, 0], tri_c[:, 1], tri_s)
    tri_keys = edge_keys(tp, tq, ts, n)
    contact_keys = edge_keys(p, q, shift, n)
    return (tp, tq, ts, tri_keys), contact_keys, np.isin(contact_keys, tri_keys)


def _bond_up(x, r, box, triangulation, contact_keys, target_m):
    """Bonds raising Gamma: the ``target_m`` triangulation edges with the smallest normalised
    gap (the contacts first, overlaps being negative gaps); returns ``(p, q, shift, gaps of
    the bonds that are no contact)``."""
    tp, tq, ts, tri_keys = triangulation
    l = x[tq] + ts * box - x[tp]
    gap = (np.hypot(l[:, 0], l[:, 1]) - r[tp] - r[tq]) / (r[tp] + r[tq])
    order = np.lexsort((tri_keys, gap))[:target_m]
    order.sort()
    added = ~np.isin(tri_keys[order], contact_keys)
    return tp[order], tq[order], ts[order], gap[order][added]


def _bond_down(x, r, box, jammed, in_tri, target_m):
    """Bonds lowering Gamma: the contacts of the triangulation, the smallest-overlap ones
    unbonded while the network stays connected and spanning (a dual forest, degree >= 2,
    then >= 1); returns ``(p, q, shift, n_removed)``, ``n_removed`` None where ``target_m``
    cannot be reached."""
    p, q, shift, overlap = jammed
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
            order, bp, bq, faces.left, faces.right, degree, parent, removed, need, min_degree
        )
        if need == 0:
            break
    if need:
        return bp, bq, bs, None
    return bp[~removed], bq[~removed], bs[~removed], int(removed.sum())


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
    jammed_anisotropy = _normal_anisotropy(x[q] + shift * box - x[p])
    n_jammed = len(p)

    triangulation, contact_keys, in_tri = _triangulated(x, r, box, p, q, shift)
    n_not_in_tri = int((~in_tri).sum())

    target_m = int(round(gamma * n_kept / 2.0))
    if target_m >= int(in_tri.sum()):
        bp, bq, bs, gap_added = _bond_up(x, r, box, triangulation, contact_keys, target_m)
        n_added, n_removed = len(gap_added), 0
    else:
        bp, bq, bs, n_removed = _bond_down(x, r, box, (p, q, shift, overlap), in_tri, target_m)
        if n_removed is None:
            raise PackingError(
                f"could not lower Gamma to {gamma} keeping the network connected and spanning"
            )
        n_added = 0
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
