"""What users ask for, in either dimension: moduli with their bounds, certified bounds, statistics.

:mod:`.moduli` (exact moduli and the paper's bounds; 3D assemblies go to
:mod:`granbounds.spatial.moduli3d`), :mod:`.bounds` (bounds certified to a gap), :mod:`.stats`
(group averages and correlation lengths).
"""

from .._lazy import lazy_submodules

__all__ = ("bounds", "moduli", "stats")
__getattr__, __dir__ = lazy_submodules(__name__, __all__)
