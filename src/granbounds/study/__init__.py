"""Many runs: the sweep over coordination number and stiffness ratio, and its report.

:mod:`.sweep` (local or distributed, resumable), :mod:`.report` (the paper's figures in 2D),
:mod:`.report3d` (the 3D study).
"""

from .._lazy import lazy_submodules

__all__ = ("report", "report3d", "sweep")
__getattr__, __dir__ = lazy_submodules(__name__, __all__)
