"""What the contact forces of a prestressed analysis add to its results.

(docs/theory/prestress.rst)

The moduli of a prestressed analysis are those of ``C = (1/V) d^2 U / dE^2`` with the
strain applied as ``F = I + E`` (``E`` symmetric) and the particles relaxed: the
convention of ``jax_md.elasticity.athermal_moduli``.  Two more things follow from ``C`` and
the average stress ``sigma`` of the forces (tension positive):

* the **wave (stress-strain) tensor** ``B_ijkl = C_ijkl + 1/4 (sigma_ik d_jl + sigma_jk
  d_il + sigma_il d_jk + sigma_jl d_ik) - sigma_ij d_kl`` (Wallace's coefficients), which
  relates the change of the Cauchy stress to the strain and, under a hydrostatic prestress,
  gives the wave speeds: ``rho v_s^2 = G_wave``, ``rho v_p^2 = K_wave + 2 (d - 1)/d
  G_wave``.  Its isotropic projections are ``K_wave = K + p (d - 1)/d`` and ``G_wave = G -
  p/2`` with ``p = -tr(sigma)/d``, for any prestress.
* **stability**: ``B`` is also the second derivative of the enthalpy ``U + p V`` per unit
  volume, so a packing held at its pressure is stable only if ``B`` is positive definite
  on the symmetric strains; a negative eigenvalue is a deformation of the cell the packing
  would take by itself, and ``G_wave < 0`` is a packing unstable to shear on average.
"""

from __future__ import annotations

import numpy as np

from ..core.tensors import symmetric_basis, symmetric_projector

#: An eigenvalue of a stiffness below ``-STABILITY_RTOL`` times its largest magnitude is
#: negative; within it, round-off.
STABILITY_RTOL = 1e-10


def wave_tensor(C, stress):
    """(d^2, d^2) ``B`` of the stiffness ``C`` (d^2, d^2, on symmetric strains) and the
    stress ``stress`` (d, d, tension positive): module docstring."""
    d = len(stress)
    s, eye = np.asarray(stress, dtype=float), np.eye(d)
    S = 0.25 * (
        np.einsum("ik,jl->ijkl", s, eye)
        + np.einsum("jk,il->ijkl", s, eye)
        + np.einsum("il,jk->ijkl", s, eye)
        + np.einsum("jl,ik->ijkl", s, eye)
    )
    B = C.reshape(d, d, d, d) + S - np.einsum("ij,kl->ijkl", s, eye)
    return B.reshape(d * d, d * d)


def symmetric_eigenvalues(T):
    """Eigenvalues of the form ``T`` (d^2, d^2) on the symmetric tensors (Mandel form)."""
    d = int(round(np.sqrt(len(T))))
    S = symmetric_basis(d)
    M = S @ T @ S.T
    return np.linalg.eigvalsh(0.5 * (M + M.T))


def negative_modes(T):
    """How many eigenvalues of ``T`` on the symmetric tensors are negative (beyond
    :data:`STABILITY_RTOL` of the largest)."""
    w = symmetric_eigenvalues(T)
    scale = max(float(np.abs(w).max(initial=0.0)), 1e-300)
    return int((w < -STABILITY_RTOL * scale).sum())


def symmetric_part(T):
    """``P_sym T P_sym``: the stiffness on symmetric strains (minor symmetries)."""
    P = symmetric_projector(int(round(np.sqrt(len(T)))))
    return P @ T @ P


def prestress_diagnostics(forces, moduli, C, dim, scale):
    """The ``prestress`` diagnostics of an analysis, in the units of the input.

    Parameters
    ----------
    forces : dict
        :attr:`~granbounds.analysis.problem.Problem.forces` (units of the analysis).
    moduli : dict
        name -> :class:`~granbounds.analysis.results.Estimates` (units of the input).
    C : (d^2, d^2) array
        The exact stiffness tensor (units of the input).
    dim : int
    scale : float
        A stress of the input is ``scale`` times one of the analysis.

    Returns
    -------
    dict
        ``stress``, ``pressure``, ``force_imbalance``, ``indefinite_contacts``, the wave
        moduli ``K_wave`` and ``G_wave`` of the exact moduli, ``negative_modes`` of ``C`` and
        of ``B`` (stability at fixed cell and at the pressure), ``unstable`` and what it
        means.
    """
    stress = scale * np.asarray(forces["stress"])
    p = scale * forces["pressure"]
    Csym = symmetric_part(C)
    B = wave_tensor(Csym, stress)
    K, G = moduli["K"].exact_strain, moduli["G"].exact_strain
    out = {
        "stress": stress.tolist(),
        "pressure": float(p),
        "force_imbalance": float(forces["imbalance"]),
        "indefinite_contacts": int(forces["indefinite_contacts"]),
        "K_wave": float(K + p * (dim - 1) / dim),
        "G_wave": float(G - p / 2.0),
        "wave_tensor": B.tolist(),
        "negative_modes_fixed_stress": negative_modes(Csym),
        "negative_modes_at_pressure": negative_modes(B),
    }
    reasons = []
    if out["G_wave"] < 0:
        reasons.append("its shear-wave modulus G_wave is negative (unstable to shear)")
    if out["negative_modes_at_pressure"]:
        reasons.append(
            f"its wave tensor B has {out['negative_modes_at_pressure']} negative "
            "eigenvalue(s) on the symmetric strains (deformations of the cell it would take "
            "by itself at this pressure)"
        )
    out["unstable"] = bool(reasons)
    if reasons:
        out["note"] = "the packing is unstable: " + "; ".join(reasons)
    if forces.get("warning"):
        out["warning"] = forces["warning"]
    return out
