"""What exists only in two dimensions: polygons on the torus and what is built on them.

:mod:`.faces` (the polygons of a planar contact network), :mod:`.potentials` (force and
moment potentials on them: the polygon networks of the lower side), :mod:`.triangulation`
(random periodic networks), :mod:`.packing` (jammed disk packings), :mod:`.dem` (explicit
dynamics of bonded disks).  ``rotation`` and ``rotation_statics`` are deprecated paths
(their names moved to :mod:`granbounds.analysis.rotation` and :mod:`.potentials`).
"""

from .._lazy import lazy_submodules

__all__ = (
    "dem",
    "faces",
    "packing",
    "potentials",
    "rotation",
    "rotation_statics",
    "triangulation",
)
__getattr__, __dir__ = lazy_submodules(__name__, __all__)
