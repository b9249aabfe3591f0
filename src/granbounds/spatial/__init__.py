"""Three dimensions: jammed sphere packings.

:mod:`.packing3d` (jammed sphere packings).  The 3D analyses are the one pipeline of
:mod:`granbounds.analysis`; ``moduli3d``, ``bounds3d``, ``rotation3d``, ``bounds_rotating3d``
and ``rotation_statics3d`` are deprecated paths to them.
"""

from .._lazy import lazy_submodules

__all__ = (
    "bounds3d",
    "bounds_rotating3d",
    "moduli3d",
    "packing3d",
    "rotation3d",
    "rotation_statics3d",
)
__getattr__, __dir__ = lazy_submodules(__name__, __all__)
