"""Deprecated path.

3D moduli: moved to :mod:`granbounds.analysis.moduli` (the one pipeline) and
:mod:`granbounds.core.tensors` (loadings and moduli of tensors).

The names below resolve to their new places, with a DeprecationWarning.
"""

from .._moved import moved

__getattr__, __dir__ = moved(
    __name__,
    {
        "analyze_3d": "analysis.moduli",
        "loadings": "core.tensors:named_loadings",
        "deviatoric_projector": "core.tensors",
        "strain_moduli": "core.tensors",
        "stress_moduli": "core.tensors",
        "strain_modulus": "core.tensors",
        "stress_modulus": "core.tensors",
        "shear_strain_modulus": "core.tensors",
        "shear_stress_modulus": "core.tensors",
        "moduli_from_tensors": "analysis.results",
        "prune_floppy": "network.rigidity",
    },
)
