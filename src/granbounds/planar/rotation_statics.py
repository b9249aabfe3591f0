"""Deprecated path.

Force and moment potentials of rotating disks: moved to :mod:`granbounds.planar.potentials`.

The names below resolve to their new places, with a DeprecationWarning.
"""

from .._moved import moved

__getattr__, __dir__ = moved(
    __name__,
    {
        "rotating_polygon_network": "planar.potentials",
        "uniform_moment_potentials": "planar.potentials",
        "polygon_network": "planar.potentials",
        "invert_blocks": "network.blocks",
        "SYMMETRIC_PROJECTOR": "core.tensors:SYMMETRIC_PROJECTOR_2D",
        "SYMMETRIC_LOADINGS": "core.tensors:SYMMETRIC_LOADINGS_2D",
    },
)
