"""Many runs: the sweep over coordination number and stiffness ratio, and its report.

:mod:`.sweep` (local or distributed, resumable; its point records and tables in
:mod:`.records`, its workers in :mod:`.backends`), :mod:`.report` (the whole study of a grid
and its ``report.md``, 2D or 3D).  ``report3d`` is a deprecated path.
"""

from .._lazy import lazy_submodules

__all__ = ("backends", "records", "report", "report3d", "sweep")
__getattr__, __dir__ = lazy_submodules(__name__, __all__)
