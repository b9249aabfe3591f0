"""Exact moduli and the six estimates of a sphere assembly (3D; runs in 2D too).

The upper side is the particle network of :mod:`granbounds.network.form`, which does not care
about dimension: ``d_c = E l_c + u_q - u_p`` with ``d x d`` contact stiffnesses
``S_c = kn n n^T + kt (I - n n^T)`` (eq. 5), one factorisation for all ``d^2`` unit loadings.
The lower side has no polygons in 3D: its fields are equilibrated contact forces reached by
projection (:mod:`granbounds.network.statics`).

==================  ==========================================================  ========
name                field                                                       kind
==================  ==========================================================  ========
``uniform_strain``  ``Delta = E l`` (Voigt, eq. 9)                               upper
``local_upper``     local adjustment of displacements, d x d per particle (21)  upper
``exact_strain``    equilibrium, strain prescribed                              exact
``exact_stress``    stress prescribed: ``inv(Cfull)`` by duality                exact
``local_lower``     the local-adjustment forces projected onto equilibrium,     lower
                    improved over ``uniform_stress`` by a Ritz step
``uniform_stress``  minimum-norm equilibrated forces (weights ``kn``)           lower
==================  ==========================================================  ========

Tensors are ``d^2 x d^2`` over the flattened loadings, components ordered 11, 12, 13, 21, ...,
33 (as the 4x4 of 2D, 11, 12, 21, 22).

Moduli
------
For a symmetric deviatoric loading ``e`` (flattened) the strain-controlled modulus is
``e . C . e / (2 |e|^2)`` and the stress-controlled one ``|e|^2 / (2 e . D . e)``; for the
bulk loading ``e = I``, ``e . C . e / d^2`` and ``1 / (I . D . I)`` (eq. 25; in 2D these are
the moduli of :mod:`granbounds.analysis.moduli`).  In 3D:

``K``
    ``C :: J / 3`` (strain) and ``1 / (I : D : I)`` (stress), ``J = I I / 3`` the volumetric
    projector.
``G``
    ``C :: P_dev / 10`` (strain) and ``5 / (2 D :: P_dev)`` (stress), ``P_dev`` the
    deviatoric projector on symmetric tensors (trace 5): for an isotropic
    ``C = 3K J + 2G P_dev`` both return ``K`` and ``G``.  The strain one is the mean, the
    stress one the harmonic mean, of the shear moduli of any five orthonormal deviatoric
    loadings; the trial tensors' Loewner order carries over to both.
``G_pure_12``, ``G_pure_13``, ``G_pure_23``
    Pure shears along the axes, ``e_a e_a - e_b e_b`` (for cubic symmetry
    ``(C11 - C12)/2``).
``G_simple_12``, ``G_simple_13``, ``G_simple_23``
    Symmetric shears ``e_a e_b + e_b e_a`` (``eps_ab = eps_ba``, no rotation; for cubic
    symmetry ``C44`` in Voigt notation), what DEM codes often call pure shear at 45 degrees.

Bounds: ``inv(D_trial) <= Cfull <= C_trial`` (Loewner) for every trial tensor, so every
modulus of the list inherits the bound chain (docs/theory/moduli.rst); the stress-controlled
value lies below the strain-controlled one (Cauchy-Schwarz for K, the AM-HM inequality for G).
"""

from __future__ import annotations

import time

import numpy as np

from ..analysis.moduli import (
    ESTIMATES,
    LOWER,
    UPPER,
    Estimates,
    _rel,
    analysis_result,
    particle_network,
)
from ..core.cell import cluster_windings
from ..errors import FloppyNetworkError, TopologyError
from ..network.form import contact_matrices, exact_fluctuations, unit_loadings
from ..network.statics import (
    EquilibriumProjector,
    mean_stress,
    ritz_lower,
)
from ..network.weak import edge_duals, spring_energy


def _e(pairs, d):
    m = np.zeros((d, d))
    for (a, b), v in pairs.items():
        m[a, b] += v
    return m.ravel()


def loadings(dim):
    """Named flattened unit loadings of the moduli of dimension ``dim`` (module docstring).

    Returns
    -------
    dict
        name -> (kind, e) with kind ``"bulk"`` or ``"shear"``.
    """
    d = dim
    out = {"K": ("bulk", np.eye(d).ravel())}
    if d == 2:
        out["G_pure"] = ("shear", _e({(0, 0): 1, (1, 1): -1}, 2))
        out["G_simple"] = ("shear", _e({(0, 1): 1, (1, 0): 1}, 2))
        return out
    for a, b in ((0, 1), (0, 2), (1, 2)):
        out[f"G_pure_{a + 1}{b + 1}"] = ("shear", _e({(a, a): 1, (b, b): -1}, 3))
    for a, b in ((0, 1), (0, 2), (1, 2)):
        out[f"G_simple_{a + 1}{b + 1}"] = ("shear", _e({(a, b): 1, (b, a): 1}, 3))
    return out


def deviatoric_projector(dim):
    """``P_dev`` (d^2 x d^2): symmetric part minus the volumetric projector ``J = I I / d``."""
    d = dim
    eye = np.eye(d * d).reshape(d, d, d, d)
    sym = 0.5 * (eye + eye.transpose(0, 1, 3, 2))
    i = np.eye(d).ravel()
    return sym.reshape(d * d, d * d) - np.outer(i, i) / d


def strain_modulus(C, kind, e):
    """Strain-controlled modulus of loading ``e``: ``e.C.e/(2|e|^2)`` (shear), ``e.C.e/d^2``."""
    if kind == "bulk":
        return float(e @ C @ e) / float(e @ e) ** 2
    return float(e @ C @ e) / (2.0 * float(e @ e))


def stress_modulus(D, kind, e):
    """Stress-controlled modulus of loading ``e``: ``|e|^2/(2 e.D.e)`` (shear), ``1/(I.D.I)``."""
    energy = float(e @ D @ e)
    if not energy > 0:
        raise TopologyError(
            "the network carries no load in this loading (zero complementary energy): "
            "it does not span the cell"
        )
    if kind == "bulk":
        return 1.0 / energy
    return float(e @ e) / (2.0 * energy)


def shear_strain_modulus(C, dim):
    """``G = C :: P_dev / (2 n)`` with ``n = trace(P_dev)`` (5 in 3D: ``C :: P_dev / 10``)."""
    P = deviatoric_projector(dim)
    return float(np.sum(C * P)) / (2.0 * np.trace(P))


def shear_stress_modulus(D, dim):
    """``G = n / (2 D :: P_dev)`` with ``n = trace(P_dev)`` (3D: ``5 / (2 D :: P_dev)``)."""
    P = deviatoric_projector(dim)
    energy = float(np.sum(D * P))
    if not energy > 0:
        raise TopologyError(
            "the network carries no load in shear (zero complementary energy): it does not "
            "span the cell"
        )
    return float(np.trace(P)) / (2.0 * energy)


def strain_moduli(C, dim):
    """name -> strain-controlled modulus of the d^2 x d^2 stiffness ``C`` (with ``G``)."""
    out = {name: strain_modulus(C, kind, e) for name, (kind, e) in loadings(dim).items()}
    out["G"] = (
        shear_strain_modulus(C, dim) if dim == 3 else 0.5 * (out["G_pure"] + out["G_simple"])
    )
    return out


def stress_moduli(D, dim):
    """name -> stress-controlled modulus of the d^2 x d^2 compliance ``D`` (with ``G``)."""
    out = {name: stress_modulus(D, kind, e) for name, (kind, e) in loadings(dim).items()}
    out["G"] = (
        shear_stress_modulus(D, dim) if dim == 3 else 0.5 * (out["G_pure"] + out["G_simple"])
    )
    return out


def _energy_loadings(dim):
    """Loadings whose fields' energies give every modulus as a diagonal entry.

    Returns
    -------
    L : (k, d^2) array
        Flattened loadings: the named ones of :func:`loadings`, the rotations and (3D)
        ``e11 + e22 - 2 e33``, which completes an orthogonal basis of the deviators.
    spec : dict
        ``named``: name -> (kind, row); ``basis``: rows of an orthogonal basis of all
        loadings; ``deviatoric``: rows of an orthogonal basis of the deviators.
    """
    named = loadings(dim)
    rows = [e for _, e in named.values()]
    spec = {"named": {name: (kind, i) for i, (name, (kind, _)) in enumerate(named.items())}}
    if dim == 2:
        rows.append(_e({(0, 1): 1, (1, 0): -1}, 2))
        spec["basis"] = [0, 1, 2, 3]
        spec["deviatoric"] = [1, 2]
        return np.array(rows), spec
    for a, b in ((0, 1), (0, 2), (1, 2)):
        rows.append(_e({(a, b): 1, (b, a): -1}, 3))
    rows.append(_e({(0, 0): 1, (1, 1): 1, (2, 2): -2}, 3))
    # K, G_pure_12, e11 + e22 - 2 e33, the three symmetric shears, the three rotations
    spec["basis"] = [0, 1, 10, 4, 5, 6, 7, 8, 9]
    spec["deviatoric"] = [1, 10, 4, 5, 6]
    return np.array(rows), spec


def _combine(L, fields):
    """(k, n, d) fields of the loadings ``L`` from the (d^2, n, d) fields of the unit ones."""
    return np.einsum("li,ind->lnd", L, fields)


def _sub(T, rows):
    return T[np.ix_(rows, rows)]


def _extend(Tb, L, lb_inv):
    """The quadratic form of all loadings ``L`` from the one ``Tb`` of the basis rows."""
    c = L @ lb_inv  # l_j = sum_k c_jk b_k
    return c @ Tb @ c.T


def _moduli_from_energies(E, ED, L, spec, dim):
    """Estimates of every modulus from the energies ``l_k . T . l_k`` of the loadings ``L``.

    The named moduli are diagonal entries; ``G`` (3D) sums those of an orthogonal basis of
    the deviators (``T :: P_dev``), positive terms.  The formulas are those of
    :func:`strain_modulus`, :func:`stress_modulus`, :func:`shear_strain_modulus` and
    :func:`shear_stress_modulus`.
    """
    norm2 = (L * L).sum(axis=1)
    out = {}
    for name, (kind, k) in spec["named"].items():
        values = {est: None for est in ESTIMATES}
        for est in UPPER:
            if est in E:
                w = float(E[est][k, k])
                values[est] = w / norm2[k] ** 2 if kind == "bulk" else w / (2.0 * norm2[k])
        for est in LOWER:
            if est in ED:
                values[est] = _stress_value(float(ED[est][k, k]), kind, norm2[k])
        out[name] = Estimates(loading=name, **values)
    if dim == 3:
        dev = spec["deviatoric"]
        values = {est: None for est in ESTIMATES}
        for est in UPPER:
            if est in E:
                values[est] = float(sum(E[est][k, k] / norm2[k] for k in dev)) / 10.0
        for est in LOWER:
            if est in ED:
                energy = float(sum(ED[est][k, k] / norm2[k] for k in dev))  # D :: P_dev
                values[est] = 2.5 * _stress_value(energy, "bulk", 1.0)  # 5 / (2 D :: P_dev)
        G = Estimates(loading="G", **values)
        return {"K": out.pop("K"), "G": G, **out}
    from ..analysis.moduli import shear_mean

    out["G"] = shear_mean(out["G_pure"], out["G_simple"])
    return out


def _symmetric_pseudo_inverse(Cb, dim):
    """Pseudo-inverse of the basis tensor ``Cb`` and the projector on its symmetric null space.

    The basis rows of :func:`_energy_loadings` are the symmetric loadings first, then the
    rotations, which carry no stress and are left out.  Eigenvalues below ``1e-10`` of the
    largest are zero-stiffness strains (with ``kt = 0`` an isostatic network has some).
    """
    n_sym = dim * (dim + 1) // 2
    S = Cb[:n_sym, :n_sym]
    w, V = np.linalg.eigh(0.5 * (S + S.T))
    zero = w <= 1e-10 * max(float(w.max(initial=0.0)), 1e-300)
    pinv = np.zeros_like(Cb)
    null = np.zeros_like(Cb)
    Vp, V0 = V[:, ~zero], V[:, zero]
    pinv[:n_sym, :n_sym] = (Vp / w[~zero]) @ Vp.T
    null[:n_sym, :n_sym] = V0 @ V0.T
    return pinv, null


def _stress_value(energy, kind, norm2):
    if energy == np.inf:
        return 0.0
    if not energy > 0:
        raise TopologyError(
            "the network carries no load in this loading (zero complementary energy): "
            "it does not span the cell"
        )
    return 1.0 / energy if kind == "bulk" else norm2 / (2.0 * energy)


def moduli_from_tensors(C, D, dim):
    """Estimates of every modulus from trial stiffnesses ``C`` and compliances ``D``.

    ``C`` maps the upper estimates (and ``exact_strain``) to d^2 x d^2 tensors, ``D`` the
    lower ones (and ``exact_stress``); a missing estimate is None.
    """
    out = {}
    named = loadings(dim)
    for name, (kind, e) in named.items():
        values = {est: None for est in ESTIMATES}
        for est in UPPER:
            if est in C:
                values[est] = strain_modulus(C[est], kind, e)
        for est in LOWER:
            if est in D:
                values[est] = stress_modulus(D[est], kind, e)
        out[name] = Estimates(loading=name, **values)
    if dim == 3:
        values = {est: None for est in ESTIMATES}
        for est in UPPER:
            if est in C:
                values[est] = shear_strain_modulus(C[est], dim)
        for est in LOWER:
            if est in D:
                values[est] = shear_stress_modulus(D[est], dim)
        G = Estimates(loading="G", **values)
        return {"K": out.pop("K"), "G": G, **out}
    from ..analysis.moduli import shear_mean

    out["G"] = shear_mean(out["G_pure"], out["G_simple"])
    return out


def prune_floppy(assembly):
    """Remove, repeatedly, particles that central contacts alone cannot hold (3D rigidity).

    The pebble game is exact only in 2D.  With ``kt > 0`` every contact resists all
    relative motion and a connected network has no zero modes besides the translations; a
    particle whose contacts all have ``kt = 0`` is held by central springs only and is floppy
    when it has fewer than ``d`` of them.  Such particles are removed until none is left; any
    zero mode that remains (a larger floppy mechanism) is found numerically when the exact
    solve counts the zero eigenvalues (``FloppyNetworkError``).

    Returns
    -------
    Assembly, (k,) int array of the removed particles (indices of ``assembly``)
    """
    _, kt = assembly.contact_stiffness()
    n, d = assembly.n_particles, assembly.dim
    keep = np.ones(n, bool)
    alive = np.ones(assembly.n_contacts, bool)
    p, q = assembly.contacts.T
    while True:
        alive = keep[p] & keep[q]
        deg = np.bincount(assembly.contacts[alive].ravel(), minlength=n)
        held = np.bincount(assembly.contacts[alive & (kt > 0)].ravel(), minlength=n) > 0
        floppy = keep & ~held & (deg < d)
        if not floppy.any():
            break
        keep &= ~floppy
    removed = np.flatnonzero(~keep)
    if not len(removed):
        return assembly, removed
    if not keep.any():
        raise FloppyNetworkError(
            "every particle is floppy (fewer than d central contacts)", int(n) * d
        )
    sub, _ = assembly.subset(keep)
    sub, removal = sub.without_rattlers()
    if removal.n_removed:
        kept = np.flatnonzero(keep)
        extra = np.concatenate([removal.rattlers, removal.cluster_particles])
        removed = np.sort(np.concatenate([removed, kept[extra]]))
    return sub, removed


def _check_spanning(assembly):
    _, spans = cluster_windings(assembly.n_particles, assembly.contacts, assembly.shift)
    if not spans.all():
        dirs = "both directions" if assembly.dim == 2 else "all three directions"
        raise TopologyError(
            f"the contact network does not span the periodic cell in {dirs}: its moduli vanish"
        )


def analyze_3d(assembly, kn=None, kt=None, solver="auto"):
    """Exact moduli and the six estimates of a 3D assembly (module docstring).

    Also runs on 2D assemblies (the lower bounds then come from the projection, not from the
    polygon network: a polygon-free cross-check of :func:`granbounds.analysis.moduli.analyze`).

    Parameters
    ----------
    assembly : Assembly
    kn, kt : float or (M,) array, optional
        Override the contact stiffnesses stored in the assembly.
    solver : str
        Sparse solver back end (:mod:`granbounds.network.solve`).

    Returns
    -------
    Analysis
        The JSON contract of :func:`granbounds.analysis.moduli.analyze`; ``n_polygons`` is None and
        the tensors are ``d^2 x d^2``.  ``diagnostics["statics"]`` holds the equilibrium
        residuals of the lower-bound fields.

    Raises
    ------
    TopologyError, FloppyNetworkError, BoundChainError
    """
    times = {}
    t0 = time.perf_counter()
    if kn is not None or kt is not None:
        assembly = assembly.with_stiffness(kn=kn, kt=kt)
    pruned, removal = assembly.without_rattlers()
    pruned, floppy = prune_floppy(pruned)
    _check_spanning(pruned)
    dim = pruned.dim
    U = unit_loadings(dim)
    times["topology"] = time.perf_counter() - t0
    kn_c, kt_c = pruned.contact_stiffness()
    rigid_tangent = bool((kt_c > 0).all())
    diagnostics = {
        "dim": dim,
        "degree_one_particles": int((pruned.degree == 1).sum()),
        "floppy_particles_removed": floppy.tolist(),
    }

    # --- particle network: upper bounds and the exact strain-controlled solution ---------
    # energies are taken for the fields of the moduli's own loadings (_ENERGY_LOADINGS), from
    # the springs' projections: a contraction of unit-loading tensors would lose
    # log10(kn/kt) digits where a unit loading's field is far stiffer than the modulus
    L, spec = _energy_loadings(dim)
    LL = L.reshape(-1, dim, dim)
    lb = L[spec["basis"]]  # orthogonal rows: T = lb^T diag(1/|l|^2) T_b diag(1/|l|^2) lb
    lb_inv = lb.T / (lb * lb).sum(axis=1)
    t = time.perf_counter()
    primal = particle_network(pruned)
    b = primal.rhs(U)
    uniform = primal.uniform_values(LL)
    w_local = primal.local_adjustment(b)
    local = primal.edge_values(LL, _combine(L, w_local))
    times["primal_assembly"] = time.perf_counter() - t
    exact = exact_fluctuations(
        primal, b, method=solver, check_floppy=not rigid_tangent, what="particle network"
    )
    times["primal_assembly"] += exact.operator_seconds
    times["primal_factor"] = exact.factor_seconds
    times["primal_solve"] = exact.solve_seconds
    t = time.perf_counter()
    exact_values = primal.edge_values(LL, _combine(L, exact.w))
    vol = pruned.volume
    springs = (pruned.normals, kn_c, kt_c)
    E = {
        "uniform_strain": spring_energy(uniform, *springs, vol),
        "local_upper": spring_energy(local, *springs, vol),
        "exact_strain": spring_energy(exact_values, *springs, vol),
    }
    duals = edge_duals(primal, exact_values, *springs)
    flux = np.einsum("kmi,mj->kij", duals, primal.vectors).reshape(len(L), -1) / vol
    stress_b = lb @ flux[spec["basis"]].T  # (k, l): l_k : stress of the loading l_l
    diagnostics["primal"] = {
        "solver": exact.method,
        "residual": exact.residual,
        "n_unknowns": dim * primal.n_nodes,
        "energy_vs_stress_tensor": _rel(_sub(E["exact_strain"], spec["basis"]), stress_b),
    }
    Cb = 0.5 * (stress_b + stress_b.T)
    Cfull = lb_inv @ Cb @ lb_inv.T
    C = {k: lb_inv @ _sub(v, spec["basis"]) @ lb_inv.T for k, v in E.items()}
    times["primal_tensors"] = time.perf_counter() - t

    # --- equilibrated forces: lower bounds; exact_stress by duality ----------------------
    D = {}
    refused = {}
    if rigid_tangent:
        t = time.perf_counter()
        proj = EquilibriumProjector(
            pruned.n_particles,
            pruned.contacts[:, 0],
            pruned.contacts[:, 1],
            pruned.branch_vectors,
            pruned.volume,
            weights=kn_c,
            solver=solver,
        )
        compliance = contact_matrices(pruned.normals, 1.0 / kn_c, 1.0 / kt_c)
        base = proj.particular  # W-minimum-norm fields of the unit stresses
        # self-equilibrated parts of the local-adjustment forces, one per unit strain
        forces_local = primal.edge_duals(primal.edge_values(U, w_local))
        directions = proj.self_equilibrated_part(forces_local)
        fields_ll, _ = ritz_lower(base, directions, compliance, pruned.volume)
        # any equilibrated field bounds (eq. 8): its energy from the springs, loading by
        # loading (the Ritz step's own tensor holds the compliance 1/kt to eps/kt only)
        compliances = (pruned.normals, 1.0 / kn_c, 1.0 / kt_c)
        ED = {
            "uniform_stress": spring_energy(_combine(L, base), *compliances, vol),
            "local_lower": spring_energy(_combine(L, fields_ll), *compliances, vol),
        }
        Dfull = np.linalg.inv(Cfull)
        # l_k . inv(C) . l_l = (N Cb^-1 N)_kl (N = diag |l|^2), and the other loadings from
        # the basis ones: the rotations' compliances 1/kt stay in their own block
        n2 = (lb * lb).sum(axis=1)
        ED["exact_stress"] = _extend(n2[:, None] * np.linalg.inv(Cb) * n2[None, :], L, lb_inv)
        D = {k: lb_inv @ _sub(v, spec["basis"]) @ lb_inv.T for k, v in ED.items()}
        D["exact_stress"] = Dfull
        stress_check = mean_stress(fields_ll, pruned.branch_vectors, pruned.volume)
        diagnostics["statics"] = {
            "weights": "kn (W_c = I / kn_c)",
            "solver": proj.method,
            "equilibrium_residual": max(proj.residual(base), proj.residual(fields_ll)),
            "mean_stress_error": float(np.abs(stress_check - np.eye(dim * dim)).max()),
        }
        diagnostics["exact_stress_from"] = "inverse of the stiffness tensor (duality)"
        times["statics"] = time.perf_counter() - t
    else:
        reason = (
            "kt = 0 on some contacts: the contact compliance 1/kt is infinite, so no "
            "equilibrated force field has finite complementary energy (eq. 8)"
        )
        refused = {"local_lower": reason, "uniform_stress": reason}
        Dfull = np.linalg.pinv(Cfull, hermitian=True, rcond=1e-10)
        D["exact_stress"] = Dfull
        n2 = (lb * lb).sum(axis=1)
        pinv_b, null_b = _symmetric_pseudo_inverse(Cb, dim)
        ED = {"exact_stress": _extend(n2[:, None] * pinv_b * n2[None, :], L, lb_inv)}
        # a stress with a part along a zero-stiffness strain (an isostatic network's shear
        # modes) has infinite compliance: its stress-controlled modulus is zero
        z = (L @ lb_inv) * n2[None, :]
        along = np.einsum("lk,km,lm->l", z, null_b, z)
        soft = along > 1e-8 * np.einsum("lk,lk->l", z, z)
        ED["exact_stress"][soft, soft] = np.inf
        if soft.any():
            diagnostics["zero_stiffness_strains"] = int(round(np.trace(null_b)))
        diagnostics["exact_stress_from"] = (
            "pseudo-inverse of the stiffness tensor on the symmetric tensors"
        )

    moduli = _moduli_from_energies(E, ED, L, spec, dim)
    trial = {k: C[k] for k in ("uniform_strain", "local_upper")}
    trial.update({k: D[k] for k in ("local_lower", "uniform_stress") if k in D})
    tensors = (trial, Cfull, Dfull)
    return analysis_result(pruned, removal, moduli, tensors, refused, diagnostics, times, t0, None)
