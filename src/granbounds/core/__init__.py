"""The data: periodic cell geometry, the assembly object and its file, lattices, limits.

:mod:`.cell` (image shifts, branch vectors) -> :mod:`.assembly` (the frozen data object, its
validation and ``.npz`` file) ; :mod:`.lattice` (closed-form lattices, random 3D networks),
:mod:`.limits` (memory and file-size guards).  Dimension-generic.
"""

from .._lazy import lazy_submodules

__all__ = ("assembly", "cell", "lattice", "limits")
__getattr__, __dir__ = lazy_submodules(__name__, __all__)
