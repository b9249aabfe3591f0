"""Deprecated path.

Certified bounds of rotating spheres: moved to :mod:`granbounds.analysis.bounds`.

The names below resolve to their new places, with a DeprecationWarning.
"""

from .._moved import moved

__getattr__, __dir__ = moved(
    __name__,
    {
        "certified_bounds_rotating_3d": "analysis.bounds",
    },
)
