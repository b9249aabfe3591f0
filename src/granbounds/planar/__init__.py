"""What exists only in two dimensions: polygons on the torus and what is built on them.

:mod:`.faces` (the polygons of a planar contact network), :mod:`.triangulation` (random
periodic networks), :mod:`.packing` (jammed disk packings), :mod:`.rotation` and
:mod:`.rotation_statics` (rotating disks: force and moment potentials), :mod:`.dem`
(explicit dynamics of bonded disks).
"""

from .._lazy import lazy_submodules

__all__ = ("dem", "faces", "packing", "rotation", "rotation_statics", "triangulation")
__getattr__, __dir__ = lazy_submodules(__name__, __all__)
