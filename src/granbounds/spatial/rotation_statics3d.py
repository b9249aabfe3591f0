"""Statics of rotating spheres (3D): the lower bounds from admissible contact wrenches.

A statically admissible field is a contact wrench ``(f_c, kappa_c)`` (3 + 3 components) at
every contact in force and moment balance at every particle; its complementary energy
``1/2 sum_c (f_c . C_c . f_c + |kappa_c|^2 / k_omega)`` (eq. 8 with couples) bounds the
stress-controlled stiffness from below.  The projection onto those fields, the equilibrium
operator as the transpose of :mod:`granbounds.spatial.rotation3d`'s kinematics and the exact
tree correction are :mod:`granbounds.network.wrenches` (one implementation for disks and
spheres); the names are re-exported here.

Estimates (:func:`lower_bounds`)
--------------------------------
``uniform_stress``
    The minimum-norm admissible fields of the symmetric unit stresses for the weights
    ``blockdiag(I / kn_c, I / k_omega)``: the rotating network with ``kt = kn``, so exact at
    ``kt = kn``, equal to the non-rotating 3D ``uniform_stress`` as ``k_omega -> inf`` and
    with a positive limit as ``k_omega -> 0`` (couples of order ``k_omega``).
``local_lower``
    The wrenches of rotation3d's local-adjustment fields, projected onto the admissible
    fields of zero average stress and Ritz-combined with the ``uniform_stress`` fields.

``k_omega = 0`` (couples must vanish) is refused: the tree correction needs a couple on every
tree contact.
"""

from __future__ import annotations

import time

import numpy as np

from ..network.statics import mean_stress
from ..network.wrenches import (
    WrenchProjector,
    contact_wrenches,
    symmetric_basis,
    wrench_compliances,
    wrench_imbalance,
)

__all__ = [
    "SYMMETRIC_BASIS",
    "SYMMETRIC_UNIT",
    "WrenchProjector",
    "contact_wrenches",
    "lower_bounds",
    "wrench_compliances",
    "wrench_imbalance",
]

#: Orthonormal basis of the symmetric 3x3 tensors (rows: flattened 11, 22, 33, 12, 13, 23).
SYMMETRIC_BASIS = symmetric_basis(3)

#: ``sym(B_i)`` of the nine unit loadings, flattened (9, 9).
SYMMETRIC_UNIT = SYMMETRIC_BASIS.T @ SYMMETRIC_BASIS


def lower_bounds(net, k_omega, compliances, local_fields, solver="auto"):
    """Trial compliances of ``uniform_stress`` and ``local_lower`` (module docstring).

    Parameters
    ----------
    net : RotatingSpheres
    k_omega : float
        ``0 < k_omega <= inf``.
    compliances : (M, 3, 3) array
        ``C_c = nn/kn + (I - nn)/kt``.
    local_fields : (9, 6N) array
        Compatible fields of the nine unit strains whose wrenches are projected (the
        local-adjustment fields of rotation3d).

    Returns
    -------
    D : dict
        ``uniform_stress``, ``local_lower`` -> (9, 9) energy forms on ``sym(B_i)``.
    fields : dict
        The admissible wrench fields (9, M, 6) of the two estimates.
    diagnostics : dict
    """
    from ..network.form import unit_loadings
    from ..network.statics import complementary_energy_tensor, ritz_lower

    t0 = time.perf_counter()
    proj = WrenchProjector(net, k_omega, solver=solver)
    comp = wrench_compliances(net, compliances, k_omega)
    base = proj.minimum_norm(SYMMETRIC_UNIT)  # fields of sym(B_i), i = 1..9
    D = {"uniform_stress": complementary_energy_tensor(base, comp, net.volume)}
    local = contact_wrenches(net, local_fields, k_omega, unit_loadings(3))
    directions = proj.project(local, np.zeros((len(local), 9)))
    fields_ll, D["local_lower"] = ritz_lower(base, directions, comp, net.volume)
    res_u, res_l = proj.residual(base), proj.residual(fields_ll)
    stress = mean_stress(fields_ll[..., :3], net.branch, net.volume)
    diagnostics = {
        "weights": "W_c = blockdiag(I / kn_c, I / k_omega): the rotating network with kt = kn",
        "solver": proj.method,
        "force_residual": max(res_u[0], res_l[0]),
        "moment_residual": max(res_u[1], res_l[1]),
        "mean_stress_error": float(np.abs(stress - SYMMETRIC_UNIT).max()),
        "seconds": {**proj.seconds, "total": time.perf_counter() - t0},
    }
    return D, {"uniform_stress": base, "local_lower": fields_ll}, diagnostics
