"""Loadings and the tensors of moduli in ``d`` dimensions, shared by every layer.

A loading is a ``d x d`` matrix (a displacement gradient, or a stress), flattened row by
row: components 11, 12, 21, 22 in 2D and 11, 12, 13, 21, ..., 33 in 3D.  A stiffness or
compliance is a ``d^2 x d^2`` quadratic form on the flattened loadings.

Moduli (eq. 25 of the paper and its 3D analogue, docs/theory/moduli.rst)
-------------------------------------------------------------------------
For a symmetric deviatoric loading ``e`` the strain-controlled modulus is
``e . C . e / (2 |e|^2)`` and the stress-controlled one ``|e|^2 / (2 e . D . e)``; for the
bulk loading ``e = I``, ``e . C . e / d^2`` and ``1 / (I . D . I)``.

``K``
    Bulk modulus, loading ``I``.
``G_pure``, ``G_simple`` (2D); ``G_pure_ab``, ``G_simple_ab`` (3D)
    Pure shears along the axes (``e_a e_a - e_b e_b``) and symmetric shears
    (``e_a e_b + e_b e_a``: no rotation, what DEM codes often call pure shear at 45 degrees).
``G``
    2D: ``(G_pure + G_simple) / 2``.  3D: ``C :: P_dev / 10`` (strain) and
    ``5 / (2 D :: P_dev)`` (stress), ``P_dev`` the deviatoric projector on symmetric tensors:
    for an isotropic ``C = d K J + 2 G P_dev`` both give ``K`` and ``G``; the strain one is
    the mean, the stress one the harmonic mean, of the shear moduli of five orthonormal
    deviatoric loadings.  In 2D the two definitions agree (``tr P_dev = 2``).
"""

from __future__ import annotations

import math

import numpy as np

from ..errors import TopologyError


def unit_loadings(dim=2):
    """(d^2, d, d) unit loadings ``B_i``, components ordered row by row (11, 12, ..., dd)."""
    return np.eye(dim * dim).reshape(dim * dim, dim, dim)


def rotation_components(dim):
    """Components of a rotation (and of a couple): 1 in 2D, 3 in 3D, ``d (d - 1) / 2``."""
    return dim * (dim - 1) // 2


def symmetric_basis(dim):
    """(d(d+1)/2, d^2) orthonormal basis of the symmetric d x d tensors, flattened by rows.

    The diagonal components first, then ``(e_ij + e_ji) / sqrt 2`` for ``i < j`` in the
    order 12 (13, 23 in 3D).
    """
    rows = []
    for i in range(dim):
        e = np.zeros((dim, dim))
        e[i, i] = 1.0
        rows.append(e.ravel())
    for i in range(dim):
        for j in range(i + 1, dim):
            e = np.zeros((dim, dim))
            e[i, j] = e[j, i] = 1.0 / math.sqrt(2.0)
            rows.append(e.ravel())
    return np.array(rows)


def antisymmetric_basis(dim):
    """(r, d^2) orthonormal basis of the antisymmetric tensors, ``(e_ij - e_ji) / sqrt 2``,
    ``i < j`` in the order 12 (13, 23 in 3D)."""
    rows = []
    for i in range(dim):
        for j in range(i + 1, dim):
            e = np.zeros((dim, dim))
            e[i, j], e[j, i] = 1.0 / math.sqrt(2.0), -1.0 / math.sqrt(2.0)
            rows.append(e.ravel())
    return np.array(rows)


def symmetric_projector(dim):
    """(d^2, d^2) projector onto the symmetric tensors, on flattened components (exact:
    entries 0, 1/2 and 1)."""
    eye = np.eye(dim * dim).reshape(dim, dim, dim, dim)
    return (0.5 * (eye + eye.transpose(0, 1, 3, 2))).reshape(dim * dim, dim * dim)


def symmetric_unit_loadings(dim):
    """(d^2, d, d) ``sym(B_i)`` of the unit loadings."""
    B = unit_loadings(dim)
    return 0.5 * (B + B.transpose(0, 2, 1))


def _e(pairs, d):
    m = np.zeros((d, d))
    for (a, b), v in pairs.items():
        m[a, b] += v
    return m.ravel()


def named_loadings(dim):
    """Named flattened loadings of the moduli of dimension ``dim`` (module docstring).

    Returns
    -------
    dict
        name -> (kind, e) with kind ``"bulk"`` or ``"shear"`` and ``e`` (d^2,).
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


def moduli_names(dim):
    """Names of the moduli of dimension ``dim``, in the order of the results (G second)."""
    named = list(named_loadings(dim))
    if dim == 2:
        return [*named, "G"]
    return ["K", "G", *named[1:]]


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


def stress_value(energy, kind, norm2):
    """Stress-controlled modulus from the complementary energy ``e . D . e`` of a loading
    with ``|e|^2 = norm2``: ``1 / energy`` (bulk), ``norm2 / (2 energy)`` (shear); 0 for an
    infinite compliance.

    Raises
    ------
    TopologyError
        The energy is not positive: the network carries no load in this loading.
    """
    if energy == np.inf:
        return 0.0
    if not energy > 0:
        raise TopologyError(
            "the network carries no load in this loading (zero complementary energy): "
            "it does not span the cell"
        )
    return 1.0 / energy if kind == "bulk" else norm2 / (2.0 * energy)


def stress_modulus(D, kind, e):
    """Stress-controlled modulus of loading ``e``: ``|e|^2/(2 e.D.e)`` (shear), ``1/(I.D.I)``."""
    return stress_value(float(e @ D @ e), kind, float(e @ e))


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
    out = {name: strain_modulus(C, kind, e) for name, (kind, e) in named_loadings(dim).items()}
    if dim == 2:
        out["G"] = 0.5 * (out["G_pure"] + out["G_simple"])
        return out
    return {"K": out.pop("K"), "G": shear_strain_modulus(C, dim), **out}


def stress_moduli(D, dim):
    """name -> stress-controlled modulus of the d^2 x d^2 compliance ``D`` (with ``G``)."""
    out = {name: stress_modulus(D, kind, e) for name, (kind, e) in named_loadings(dim).items()}
    if dim == 2:
        out["G"] = 0.5 * (out["G_pure"] + out["G_simple"])
        return out
    return {"K": out.pop("K"), "G": shear_stress_modulus(D, dim), **out}


def energy_loadings(dim):
    """Loadings whose fields' energies give every modulus as a diagonal entry.

    A modulus taken as the energy of its own loading's field, not as a contraction of the
    tensor of the unit loadings ``B_i``: at ``kt << kn`` a unit loading's uniform or local
    field carries tangential forces of order one (``B_11 h`` is not along the normal), its
    complementary energy is of order ``kn/kt``, and ``e . D . e`` of order one would be the
    difference of such entries, losing ``log10(kn/kt)`` digits.

    Returns
    -------
    L : (k, d^2) array
        Flattened loadings: the named ones of :func:`named_loadings`, the rotations and (3D)
        ``e11 + e22 - 2 e33``, which completes an orthogonal basis of the deviators.  In 2D
        these are K, G_pure, G_simple and the rotation ``[[0, 1], [-1, 0]]``.
    spec : dict
        ``named``: name -> (kind, row); ``basis``: rows of an orthogonal basis of all
        loadings; ``deviatoric``: rows of an orthogonal basis of the deviators;
        ``symmetric``: how many rows of the basis are symmetric (they come first).
    """
    named = named_loadings(dim)
    rows = [e for _, e in named.values()]
    spec = {"named": {name: (kind, i) for i, (name, (kind, _)) in enumerate(named.items())}}
    if dim == 2:
        rows.append(_e({(0, 1): 1, (1, 0): -1}, 2))
        spec["basis"] = [0, 1, 2, 3]
        spec["deviatoric"] = [1, 2]
        spec["symmetric"] = 3
        return np.array(rows), spec
    for a, b in ((0, 1), (0, 2), (1, 2)):
        rows.append(_e({(a, b): 1, (b, a): -1}, 3))
    rows.append(_e({(0, 0): 1, (1, 1): 1, (2, 2): -2}, 3))
    # K, G_pure_12, e11 + e22 - 2 e33, the three symmetric shears, the three rotations
    spec["basis"] = [0, 1, 10, 4, 5, 6, 7, 8, 9]
    spec["deviatoric"] = [1, 10, 4, 5, 6]
    spec["symmetric"] = 6
    return np.array(rows), spec


def voigt(C):
    """(6, 6) Voigt matrix ``C_IJ`` of a 3D stiffness on flattened components (9 x 9).

    Indices 1..6 = 11, 22, 33, 23, 13, 12 with engineering shear strains
    (``gamma_23 = 2 eps_23``): ``sigma_I = C_IJ eps_J`` for symmetric strains, ``sigma`` the
    symmetric part of the stress.  The matrix is that of ``P C P`` (``P`` the symmetric
    projector), so ``C_44 = C_2323`` where ``C`` has the minor symmetries (rotating
    particles) and ``(C_(23)(23) + C_(23)(32)) / 2`` where a rotation costs energy
    (non-rotating particles).
    """
    sym = symmetric_projector(3) @ np.asarray(C, float) @ symmetric_projector(3)
    pairs = ((0, 0), (1, 1), (2, 2), (1, 2), (0, 2), (0, 1))
    idx = [3 * a + b for a, b in pairs]
    return sym[np.ix_(idx, idx)]


def isotropic_fit(C, dim):
    """The isotropic stiffness nearest to ``C`` and how far ``C`` is from it.

    The projection, in the tensor (Frobenius) norm on the symmetric strains, of ``C`` onto
    ``d K I I + 2 G P_dev`` (docs/theory/moduli.rst): ``K = I.C.I / d^2`` and
    ``G = C :: P_dev / (2 tr P_dev)``, the strain-controlled ``K`` and ``G`` of
    :func:`strain_moduli`.

    Returns
    -------
    K, G : float
    distance : float
        ``|P C P - C_iso| / |P C P|`` (``P`` the symmetric projector): 0 for an isotropic
        stiffness.
    """
    C = np.asarray(C, float)
    P = symmetric_projector(dim)
    i = np.eye(dim).ravel()
    K = float(i @ C @ i) / dim**2
    G = shear_strain_modulus(C, dim)
    iso = K * np.outer(i, i) + 2.0 * G * deviatoric_projector(dim)
    sym = P @ C @ P
    norm = float(np.linalg.norm(sym))
    return K, G, float(np.linalg.norm(sym - iso)) / norm if norm > 0 else 0.0


def universal_anisotropy(K_voigt, G_voigt, K_reuss, G_reuss):
    """``A^U = 5 G_V / G_R + K_V / K_R - 6`` (Ranganathan & Ostoja-Starzewski, PRL 101,
    055504, 2008), >= 0 and zero only for an isotropic stiffness; ``V`` the strain-controlled
    (Voigt) and ``R`` the stress-controlled (Reuss) ``K`` and ``G`` of 3D (:func:`strain_moduli`,
    :func:`stress_moduli`).  None where a Reuss modulus is zero (a mechanism)."""
    if not (K_reuss > 0 and G_reuss > 0):
        return None
    return 5.0 * G_voigt / G_reuss + K_voigt / K_reuss - 6.0


# constants of earlier modules, by dimension
SYMMETRIC_PROJECTOR_2D = symmetric_projector(2)
SYMMETRIC_LOADINGS_2D = symmetric_unit_loadings(2)
SYMMETRIC_BASIS_3D = symmetric_basis(3)
SYMMETRIC_PROJECTOR_3D = symmetric_projector(3)
