"""Deprecated path.

Rotating spheres: moved to :mod:`granbounds.analysis.rotation` and
:mod:`granbounds.network.particles`.

The names below resolve to their new places, with a DeprecationWarning.
"""

from .._moved import moved

__getattr__, __dir__ = moved(
    __name__,
    {
        "analyze_rotating_3d": "analysis.rotation",
        "RotatingSpheres": "network.particles:RotatingParticles",
        "REFUSED_REASON": "analysis.lower:REFUSED_K_OMEGA",
        "REFUSED_KT": "analysis.lower",
        "REGULARISATION": "network.exact",
    },
)
