"""Isotropic jammed packings of lognormal spheres with a chosen coordination number.

The 3D counterpart of :mod:`.packing`, with the same protocol and conventions:

1. **Radii** lognormal with mean 1 and coefficient of variation ``cv``
   (:func:`granbounds.core.jamming.lognormal_radii`); centres uniform in a periodic cubic
   cell at a solid fraction above jamming.
2. **Jamming**: frictionless harmonic spheres (``f = k delta``, unit ``k`` and masses)
   relaxed by FIRE (:mod:`granbounds.core.jamming`, 3D cell lists) and
   decompressed in stages (:func:`granbounds.core.jamming.relax_to_pressure`) until the pressure
   ``p = (1/3V) sum_c f_c |l_c|`` is about ``pressure`` (1e-4 k): the touching pairs are the
   force-bearing network.
3. **Rattlers**: a frictionless sphere needs at least ``d + 1 = 4`` contacts for stable
   equilibrium (fewer normals always lie in a closed hemisphere, so some small motion
   opens every contact); spheres with fewer are removed, repeatedly.  The remaining network
   is nearly isostatic, ``Gamma_J = 2d = 6`` plus ``O(sqrt(p))``.
4. **Coordination number on demand**, ``M = round(Gamma N / 2)`` bonds, so Gamma is exact
   to ``1/N``.  Above ``Gamma_J`` every contact is bonded and then the near-contact pairs
   in order of increasing normalised gap ``(|l| - r_p - r_q) / (r_p + r_q)`` (cement
   bridges; 3D needs no planarity, so any pair is a candidate).  Below it the touching
   pairs with the smallest normalised overlap (relative to the normal stress along their
   direction, with a fabric correction that keeps the remaining bonds isotropic:
   :func:`_lower_isotropic`) are left unbonded, first keeping every sphere at 4 bonds or
   more, then at 3 or more, and never so as to split the network.

Once bonded, a contact carries normal and tangential springs, so "rattler" means something
else than in frictionless jamming: three non-collinear bonds with ``kt > 0`` fix all six
rigid-body motions of a sphere (two leave the rotation about the line through the two
contact points), so 3 bonds is the least kept.  Maxwell counting with rotations (3
constraints per bond, 6 freedoms per sphere) gives ``Gamma >= 4``, the lower end of
:data:`GAMMA_RANGE`, as ``Gamma >= 3`` does in 2D.

Everything is deterministic: the seed drives one ``numpy.random.Generator`` and the kernels
give the same bits for the same input.
"""

from __future__ import annotations

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from ..core import _jamming_kernels as jk
from ..core.assembly import Assembly
from ..core.jamming import (
    CELLS_PER_CUTOFF,
    DEFAULT_CV,
    DEFAULT_PRESSURE,
    FORCE_TOL,
    MEAN_RADIUS,
    RMS_FRACTION,
    SKIN_RANGE,
    Jammer,
    PackingError,
    bonding_meta,
    check_cv_seed,
    edge_keys,
    fabric_anisotropy,
    half_pairs,
    jammed_contacts,
    jamming_meta,
    lognormal_radii,
    relax_to_pressure,
    residual_meta,
)
from ..core.limits import check_memory
from ..errors import TopologyError
from ..progress import as_reporter
from . import _packing3d_kernels as kern3

__all__ = ["GAMMA_RANGE", "PHI_START", "generate_packing3d"]

#: Solid fraction of the random initial state (random close packing of these spheres ~0.65).
PHI_START = 0.70
#: FIRE step budget of the final, tight stage: near jamming its last few per cent of the rms
#: residual can take tens of thousands of steps; the state then kept has passed the stage
#: tolerance (rms residual <= 1% of the mean contact force) and is on the target pressure.
FINAL_STEPS = 5000
#: Coordination numbers that can be produced: 4 (Maxwell's count for bonded spheres with
#: rotations: 3 constraints per bond, 6 freedoms per sphere) up to 10 (near-contacts up to a
#: normalised gap of about 0.15 bonded).
GAMMA_RANGE = (4.0, 10.0)
#: Least number of frictionless contacts of a load-bearing sphere (d + 1).
MIN_CONTACTS = 4
#: Least number of bonds kept per sphere when lowering Gamma, in passes: first 4, then 3.
MIN_BONDS = (4, 3)
#: Most passes of the fabric correction when lowering Gamma (:func:`_lower_isotropic`).
FABRIC_PASSES = 8
#: Peak memory per sphere placed, for the estimate checked before anything is allocated
#: (measured: peak RSS 0.52 GB at 200,000 spheres, 0.26 GB at 50,000, about 0.15 GB of it
#: the interpreter and libraries; Gamma = 10 lists more near-contacts, hence the margin).
BYTES_PER_SPHERE = 3000
#: Smallest n accepted (the cell must be wider than the neighbour cut-off).
MIN_N = 20
#: ``dp/dphi`` of a jammed harmonic sphere packing near jamming, units of k / mean radius
#: (measured; the secant of two stages replaces it at once).
BULK_GUESS = 0.3


def _norm(l):
    return np.sqrt(np.einsum("ij,ij->i", l, l))


def _check(n, gamma, cv, seed):
    if isinstance(n, bool) or not isinstance(n, int | np.integer) or n < MIN_N:
        raise PackingError(f"n must be an integer >= {MIN_N} in 3D, got {n!r}")
    lo, hi = GAMMA_RANGE
    if not (isinstance(gamma, int | float | np.number) and np.isfinite(gamma)):
        raise PackingError(f"gamma must be a finite number, got {gamma!r}")
    if not lo <= gamma <= hi:
        raise PackingError(f"gamma must be in [{lo:g}, {hi:g}] in 3D, got {gamma}")
    check_cv_seed(cv, seed)
    check_memory(BYTES_PER_SPHERE * int(n), f"generating {int(n):,} spheres")


def _jam(r0, rng, pressure, progress):
    n = len(r0)
    side = float(np.cbrt(4.0 / 3.0 * np.pi * np.sum(r0**3) / PHI_START))
    box = np.full(3, side)
    # the Verlet lists look at the 27 nearest images only: a cut-off below the cell side
    if 2.0 * r0.max() + SKIN_RANGE[1] * r0.mean() >= side:
        raise PackingError(
            f"the largest sphere (radius {r0.max():.3g}) is too large for a cube of side "
            f"{side:.3g}: use a larger n or a smaller cv"
        )
    jam = Jammer(rng.random((n, 3)) * box, r0, box, progress)
    return relax_to_pressure(jam, pressure, bulk_guess=BULK_GUESS, final_steps=FINAL_STEPS)


def _near_pairs(x, box, r, need):
    """Every pair (each once) whose normalised gap ``gap / (r_p + r_q)`` is at most the
    ``need``-th smallest, with their normalised gaps.

    The Verlet list cuts at an absolute gap ``skin``; it holds every pair of normalised gap
    ``g`` once ``skin >= 2 max(r) g``, so the skin grows until it holds ``need`` pairs and
    then, if needed, once more to ``2 max(r) g*`` (``g*`` the ``need``-th gap).
    """
    skin = 0.25 * float(r.mean())
    while True:
        if 2.0 * r.max() + skin >= 0.5 * box.min():
            raise PackingError(
                f"near-contacts for {need} bonds reach across half the cell "
                f"(side {box.min():.3g}): use a larger n or a smaller gamma"
            )
        start, nbr, off = jk.neighbour_list(x, box, r, skin, CELLS_PER_CUTOFF[3])
        p, q, s, off = half_pairs(start, nbr, off, box)
        if len(p) < need:
            skin *= 2.0
            continue
        l = x[q] + off - x[p]
        gap = (_norm(l) - r[p] - r[q]) / (r[p] + r[q])
        g_star = float(np.partition(gap, need - 1)[need - 1]) if need else 0.0
        reach = 2.0 * float(r.max()) * g_star
        if reach < skin:
            return p, q, s, gap
        skin = 1.01 * reach


def _lower(n, p, q, overlap_rel, target_m):
    """Unbond the smallest-overlap contacts down to ``target_m``, keeping degree >= 3 and one
    connected network.  Returns the removed-mask."""
    m = len(p)
    order = np.lexsort((np.arange(m), overlap_rel))
    degree = np.bincount(p, minlength=n) + np.bincount(q, minlength=n)
    removed = np.zeros(m, bool)
    keep = np.zeros(m, bool)
    for _attempt in range(20):
        need = m - target_m - int(removed.sum())
        for min_degree in MIN_BONDS:
            if need == 0:
                break
            need -= kern3.greedy_unbond(order, p, q, degree, removed, keep, need, min_degree)
        if need:
            raise PackingError(
                f"could not lower Gamma to {2.0 * target_m / n:.4g} keeping every sphere at "
                f"{MIN_BONDS[-1]} bonds or more; the least reached is "
                f"{2.0 * (m - removed.sum()) / n:.4g}"
            )
        live = ~removed
        graph = coo_matrix((np.ones(int(live.sum())), (p[live], q[live])), shape=(n, n))
        n_comp, labels = connected_components(graph, directed=False)
        if n_comp == 1:
            return removed
        # rebond the unbonded contacts that join two pieces and keep them; unbond as many
        # others on the next pass
        bridge = removed & (labels[p] != labels[q])
        removed[bridge] = False
        keep[bridge] = True
        np.add.at(degree, p[bridge], 1)
        np.add.at(degree, q[bridge], 1)
    raise PackingError(  # pragma: no cover - never seen
        f"could not lower Gamma to {2.0 * target_m / n:.4g} keeping the network connected"
    )


def _lower_isotropic(n, box, x, r, p, q, shift, overlap_rel, target_m, jammed_anisotropy):
    """Unbond down to ``target_m`` bonds, the weakest contacts first, keeping the fabric
    isotropic.

    A jammed packing in a fixed cell keeps a small deviatoric stress (a few per cent of ``p``
    at 5,000 spheres, ``O(N^-1/2)``), so its weakest contacts are not isotropic and leaving
    them unbonded would make the fabric anisotropic (0.066 at Gamma = 4, 5,000 spheres,
    against 0.027 for the jammed contacts).  Two corrections: the overlap is measured
    against the normal stress in the contact's own direction, ``n.sigma.n / p``
    (``sigma = (1/V) sum f l n^T``, eq. (2) of the paper in 3D), and then, repeatedly, the
    score is multiplied by ``exp(-4 n.dev(F).n)`` of the fabric ``F`` left by the previous
    pass, so over-represented directions lose bonds first.  The passes stop when the
    anisotropy is half that of the jammed contacts (or after :data:`FABRIC_PASSES`); the
    most isotropic pass is kept.

    Returns
    -------
    removed : (M,) bool array
    n_passes : int
    """
    l = x[q] + shift * box - x[p]
    length = _norm(l)
    normal = l / length[:, None]
    force = overlap_rel * (r[p] + r[q])  # f = k delta, unit k
    sigma = np.einsum("c,ci,cj->ij", force * length, normal, normal)
    along = np.einsum("ci,ij,cj->c", normal, sigma, normal) / (np.trace(sigma) / 3.0)
    score = overlap_rel / along
    weight = np.ones(len(p))
    best = None
    for k in range(FABRIC_PASSES):
        removed = _lower(n, p, q, score * weight, target_m)
        anisotropy, fabric = fabric_anisotropy(normal[~removed])
        if best is None or anisotropy < best[0]:
            best = (anisotropy, removed, k + 1)
        if anisotropy <= 0.5 * jammed_anisotropy:
            break
        dev = fabric / np.trace(fabric) - np.eye(3) / 3.0
        weight = weight * np.exp(-4.0 * np.einsum("ci,ij,cj->c", normal, dev, normal))
    return best[1], best[2]


def generate_packing3d(n, gamma, cv=DEFAULT_CV, seed=0, progress=False):
    """A jammed isotropic packing of lognormal spheres bonded to coordination number ``gamma``.

    Parameters
    ----------
    n : int
        Number of spheres placed (>= 20); rattlers are removed, so the assembly has fewer.
    gamma : float
        Target coordination number ``Gamma = 2M/N`` in [4, 10], reached within ``1/N``.
    cv : float
        Coefficient of variation of the lognormal radii (mean radius 1).
    seed : int
        Seed of the random generator; the same seed gives the same assembly bit for bit.
    progress : Reporter or callable, optional
        Receives the stage "jamming" (FIRE steps, with phi and the pressure)
        (:mod:`granbounds.progress`); the function itself prints nothing.

    Returns
    -------
    Assembly
        ``box`` (3,), ``x`` (N, 3), ``r`` (N,), ``contacts`` (M, 2), ``shift`` (M, 3);
        ``kn = 1``, ``kt = 0.5``; ``meta`` holds the parameters, the seed and the measured
        statistics (achieved Gamma, eta, fabric anisotropy, overlaps, rattlers removed,
        bonds added/removed, pressure).
    """
    fields = packing3d_arrays(n, gamma, cv=cv, seed=seed, progress=progress)
    return Assembly(**fields, kn=1.0, kt=0.5)


def packing3d_arrays(n, gamma, cv=DEFAULT_CV, seed=0, progress=False):
    """The arrays and ``meta`` of :func:`generate_packing3d`, as a dict of Assembly fields."""
    _check(n, gamma, cv, seed)
    return jammed_network(n, cv, seed, progress, gamma=float(gamma))


def jammed_network(n, cv=DEFAULT_CV, seed=0, progress=False, gamma=None):
    """The jammed, rattler-free contact network (a dict for :func:`bond_to_gamma`), or, with
    ``gamma``, its bonded assembly fields."""
    _check(n, 6.0 if gamma is None else gamma, cv, seed)
    n, cv, seed = int(n), float(cv), int(seed)
    rng = np.random.default_rng(seed)
    r0 = lognormal_radii(n, cv, rng)
    reporter = as_reporter(progress)
    with reporter.task(f"jamming {n} spheres", unit="FIRE steps") as task:
        jam = _jam(r0, rng, DEFAULT_PRESSURE, task)
    box, x, r, p, q, shift, overlap, r0, n_rattlers = jammed_contacts(jam, MIN_CONTACTS, "spheres")
    eta_packing = float(4.0 / 3.0 * np.pi * np.sum(r0**3) / float(np.prod(box)))
    l = x[q] + shift * box - x[p]
    jammed_anisotropy, _ = fabric_anisotropy(l / _norm(l)[:, None])
    overlap_rel = overlap / (r[p] + r[q])
    jammed = {
        "n": n,
        "cv": cv,
        "seed": seed,
        "jam": jam,
        "box": box,
        "x": x,
        "r": r,
        "p": p,
        "q": q,
        "shift": shift,
        "overlap_rel": overlap_rel,
        "eta_packing": eta_packing,
        "n_rattlers": n_rattlers,
        "jammed_anisotropy": jammed_anisotropy,
    }
    return jammed if gamma is None else bond_to_gamma(jammed, float(gamma))


def bond_to_gamma(jammed, gamma):
    """Bond a jammed network (from :func:`jammed_network`) to coordination number ``gamma``.

    Returns
    -------
    dict of Assembly fields (``box``, ``x``, ``r``, ``contacts``, ``shift``, ``meta``)
    """
    n, cv, seed, jam = jammed["n"], jammed["cv"], jammed["seed"], jammed["jam"]
    _check(n, gamma, cv, seed)
    gamma = float(gamma)
    box, x, r = jammed["box"], jammed["x"], jammed["r"]
    p, q, shift, overlap_rel = jammed["p"], jammed["q"], jammed["shift"], jammed["overlap_rel"]
    eta_packing, n_rattlers = jammed["eta_packing"], jammed["n_rattlers"]
    jammed_anisotropy = jammed["jammed_anisotropy"]
    n_kept, n_jammed = len(x), len(p)
    volume = float(np.prod(box))
    target_m = int(round(gamma * n_kept / 2.0))
    if target_m >= n_jammed:
        cp, cq, cs, gap = _near_pairs(x, box, r, target_m)
        cand_keys = edge_keys(cp, cq, cs, n_kept)
        contact_keys = edge_keys(p, q, shift, n_kept)
        sorter = np.argsort(contact_keys)
        at = np.searchsorted(contact_keys, cand_keys, sorter=sorter)
        at = sorter[np.minimum(at, n_jammed - 1)]
        is_contact = contact_keys[at] == cand_keys
        if int(is_contact.sum()) != n_jammed:  # pragma: no cover - a bug, never bad input
            raise TopologyError("a touching pair is missing from the near-contact list")
        # the contacts first (their jammed overlaps, free of the rescaling's round-off),
        # then the near-contacts by increasing gap; ties by edge key
        gap = np.where(is_contact, -overlap_rel[at], np.maximum(gap, 0.0))
        order = np.lexsort((cand_keys, gap, ~is_contact))[:target_m]
        order.sort()
        bp, bq, bs = cp[order], cq[order], cs[order]
        added = ~is_contact[order]
        gap_added = gap[order][added]
        n_added, n_removed = int(added.sum()), 0
        n_iterations = 0
    else:
        removed, n_iterations = _lower_isotropic(
            n_kept, box, x, r, p, q, shift, overlap_rel, target_m, jammed_anisotropy
        )
        bp, bq, bs = p[~removed], q[~removed], shift[~removed]
        gap_added = np.zeros(0)
        n_added, n_removed = 0, int(removed.sum())
    m = len(bp)
    contacts = np.column_stack([bp, bq])
    l = x[bq] + bs * box - x[bp]
    length = _norm(l)
    anisotropy, fabric = fabric_anisotropy(l / length[:, None])
    degree = np.bincount(bp, minlength=n_kept) + np.bincount(bq, minlength=n_kept)
    graph = coo_matrix((np.ones(m), (bp, bq)), shape=(n_kept, n_kept))
    n_components = int(connected_components(graph, directed=False)[0])
    bond_gap = (length - r[bp] - r[bq]) / (r[bp] + r[bq])
    meta = {
        "generator": "granbounds.spatial.packing3d.generate_packing3d",
        "dim": 3,
        "n": n,
        "gamma": gamma,
        "cv": cv,
        "seed": seed,
        "mean_radius": MEAN_RADIUS,
        "protocol": {
            "contact_law": "frictionless harmonic spheres, f = k delta, unit k and masses",
            "minimiser": "FIRE 2.0",
            "force_tolerance": FORCE_TOL,
            "rms_force_tolerance": RMS_FRACTION[3] * FORCE_TOL,
            "final_stage_steps": FINAL_STEPS,
            "final_stage_converged": bool(jam.stages[-1]["converged"]),
            **jamming_meta(jam, PHI_START),
            "rattlers": f"fewer than {MIN_CONTACTS} contacts, removed repeatedly",
            "bonding": "contacts, then near-contacts by increasing gap/(r_p + r_q)"
            if n_added or not n_removed
            else "smallest overlap / (n.sigma.n / p) unbonded, fabric-corrected, degree >= 4 "
            "then >= 3, connected",
            "fabric_passes": n_iterations,
        },
        "pressure": jam.pressure,
        "residual_force": residual_meta(jam),
        "eta_packing": eta_packing,
        "n_particles": n_kept,
        "n_contacts": m,
        "n_components": n_components,
        "rattlers_removed": n_rattlers,
        "jammed": {
            "n_contacts": n_jammed,
            "coordination_number": 2.0 * n_jammed / n_kept,
            "fabric_anisotropy": jammed_anisotropy,
        },
        "bonds_added": n_added,
        "bonds_removed": n_removed,
        "coordination_number": 2.0 * m / n_kept,
        "eta": float(4.0 / 3.0 * np.pi * np.sum(r**3) / volume),
        "fabric_anisotropy": anisotropy,
        "fabric_anisotropy_definition": "sqrt(3/2 a:a), a = (15/2) dev <n n>",
        "fabric_tensor": fabric.tolist(),
        "min_degree": int(degree.min()),
        **bonding_meta(overlap_rel, gap_added),
        "bond_gap_range": [float(bond_gap.min()), float(bond_gap.max())],
    }
    return {"box": box, "x": x, "r": r, "contacts": contacts, "shift": bs, "meta": meta}
