"""The data: periodic cell geometry, the assembly object and its file, tensors, limits.

:mod:`.cell` (image shifts, branch vectors, windings) and :mod:`.crossings` (the planarity
test of the contacts) -> :mod:`.assembly` (the frozen data object, its validation and
``.npz`` file, :mod:`.npzfile`; writes through :mod:`.files`) ; :mod:`.tensors` (loadings
and the moduli of d^2 x d^2 tensors, shared by every layer), :mod:`.lattice` (closed-form
lattices, random 3D networks), :mod:`.limits` (memory, file-size and argument guards).
Dimension-generic.
"""

from .._lazy import lazy_submodules

__all__ = (
    "assembly",
    "cell",
    "crossings",
    "files",
    "lattice",
    "limits",
    "npzfile",
    "tensors",
)
__getattr__, __dir__ = lazy_submodules(__name__, __all__)
