"""The one network form, in any dimension, with or without rotation, and its solvers.

:mod:`.form` (the network: edges, edge matrices and, with rotation, the edge gradient;
operator, right-hand sides, energies, local adjustment), :mod:`.springs` and :mod:`.blocks`
(contact springs and small-block kernels), :mod:`.particles` (the particle network of an
assembly: the one constructor), :mod:`.exact` (the one exact solve) with :mod:`.solve`
(sparse back ends), :mod:`.weak` (very soft springs: the split solve) and :mod:`.rigidity`
(floppy modes, the pebble game); :mod:`.cg` (block conjugate gradients, neighbourhood
adjustment), :mod:`.statics` and :mod:`.wrenches` (admissible forces and wrenches by
projection), :mod:`.multigrid`.
"""

from .._lazy import lazy_submodules

__all__ = (
    "blocks",
    "cg",
    "exact",
    "form",
    "multigrid",
    "particles",
    "rigidity",
    "solve",
    "springs",
    "statics",
    "weak",
    "wrenches",
)
__getattr__, __dir__ = lazy_submodules(__name__, __all__)
