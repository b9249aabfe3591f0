"""Three dimensions: sphere packings, their exact moduli and bounds.

:mod:`.packing3d` (jammed sphere packings), :mod:`.moduli3d` (exact 9 x 9 moduli, Voigt,
local adjustment, projected lower bounds), :mod:`.bounds3d` (certified bounds),
:mod:`.rotation3d` (rotating spheres).
"""

from .._lazy import lazy_submodules

__all__ = ("bounds3d", "moduli3d", "packing3d", "rotation3d")
__getattr__, __dir__ = lazy_submodules(__name__, __all__)
