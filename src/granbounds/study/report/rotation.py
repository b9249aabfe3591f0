"""Fig. 3 of the paper with both sides: rotating particles against the couple stiffness."""

from __future__ import annotations

import math

import numpy as np

#: Fig. 3 of the paper is at Gamma = 4, lambda = 1.
ROTATION_GAMMA = 4.0

ROTATION_LAMBDA = 1.0


def rotation_study(assembly, n_points, kmin=1e-4, kmax=1e4):
    """Fig. 3 with both sides: every estimate at ``n_points`` values of
    ``k_omega / (kn R_avg^2)`` from ``kmin`` to ``kmax`` (log scale), plus both limits.

    Returns
    -------
    dict
        ``table`` (rows of :func:`granbounds.analysis.rotation.fig3_row`), ``limits`` (exact moduli
        at
        ``k_omega = 0``, ``inf`` and non-rotating), ``unit`` (``kn R_avg^2``), ``n_particles``.
    """
    from ...analysis.rotation import couple_stiffness_scale, fig3_row, sweep_k_omega

    unit = couple_stiffness_scale(assembly)
    scaled = np.logspace(math.log10(kmin), math.log10(kmax), n_points)
    ks = [0.0, *(unit * scaled), math.inf]
    zero, *middle, inf = sweep_k_omega(assembly, ks)
    non_rot = dict(inf.diagnostics["non_rotating_exact_strain"])
    non_rot["G"] = 0.5 * (non_rot["G_pure"] + non_rot["G_simple"])
    return {
        "table": [
            fig3_row(float(x), float(k), r)
            for x, k, r in zip(scaled, ks[1:-1], middle, strict=True)
        ],
        "limits": {
            "free_rotation": {n: m.exact_strain for n, m in zero.moduli.items()},
            "infinite_couple_stiffness": {n: m.exact_strain for n, m in inf.moduli.items()},
            "non_rotating": non_rot,
        },
        "unit": unit,
        "n_particles": zero.n_particles,
    }
