"""What users ask for, in any dimension and with or without rotation.

:mod:`.moduli` (:func:`~.moduli.analyze`: exact moduli and the paper's bounds), which prepares
a :mod:`.problem` and runs the one :mod:`.pipeline` (its :mod:`.upper` and :mod:`.lower`
sides) into :mod:`.results`; :mod:`.rotation` (rotating particles, the couple-stiffness
sweep); :mod:`.bounds` (bounds certified to a gap, with :mod:`.certificates`); :mod:`.stats`
(group averages and correlation lengths).
"""

from .._lazy import lazy_submodules

__all__ = (
    "bounds",
    "certificates",
    "lower",
    "moduli",
    "pipeline",
    "problem",
    "results",
    "rotation",
    "stats",
    "upper",
)
__getattr__, __dir__ = lazy_submodules(__name__, __all__)
