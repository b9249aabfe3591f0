"""Deprecated path.

Certified bounds in 3D: moved to :mod:`granbounds.analysis.bounds` (one driver).

The names below resolve to their new places, with a DeprecationWarning.
"""

from .._moved import moved

__getattr__, __dir__ = moved(
    __name__,
    {
        "certified_bounds_3d": "analysis.bounds",
        "PROJECTION_DIRECT_MAX": "analysis.bounds",
        "CONVERGE_ON": "analysis.certificates:CONVERGE_ON_3D",
    },
)
