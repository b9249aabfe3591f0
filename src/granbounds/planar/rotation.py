"""Deprecated path.

Rotating disks: moved to :mod:`granbounds.analysis.rotation` (the analyses),
:mod:`granbounds.network.particles` (the kinematics) and :mod:`granbounds.network.exact` (the
solves).

The names below resolve to their new places, with a DeprecationWarning.
"""

from .._moved import moved

__getattr__, __dir__ = moved(
    __name__,
    {
        "analyze_rotating": "analysis.rotation",
        "sweep_k_omega": "analysis.rotation",
        "exact_moduli": "analysis.rotation",
        "fig3_row": "analysis.rotation",
        "couple_stiffness_scale": "analysis.rotation",
        "contact_fraction": "network.particles",
        "RotatingDisks": "network.particles:RotatingParticles",
        "REGULARISATION": "network.exact",
    },
)
