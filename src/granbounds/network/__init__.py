"""The one network form ``d_c = A v_c + w[head] - w[tail]``, in any dimension.

:mod:`.form` (assembly of the operator from d x d contact blocks, local adjustment, energies),
:mod:`.solve` (sparse direct and multigrid back ends), :mod:`.rigidity` (floppy modes, the
pebble game), :mod:`.weak` (very soft springs: the split solve), :mod:`.statics` (equilibrated
forces by projection: lower bounds without polygons).
"""

from .._lazy import lazy_submodules

__all__ = ("form", "rigidity", "solve", "statics", "weak")
__getattr__, __dir__ = lazy_submodules(__name__, __all__)
