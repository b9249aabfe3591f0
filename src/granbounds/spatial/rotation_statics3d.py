"""Deprecated path.

Statics of rotating spheres: moved to :mod:`granbounds.network.wrenches`.

The names below resolve to their new places, with a DeprecationWarning.
"""

from .._moved import moved

__getattr__, __dir__ = moved(
    __name__,
    {
        "WrenchProjector": "network.wrenches",
        "contact_wrenches": "network.wrenches",
        "wrench_compliances": "network.wrenches",
        "wrench_imbalance": "network.wrenches",
        "SYMMETRIC_BASIS": "core.tensors:SYMMETRIC_BASIS_3D",
        "SYMMETRIC_UNIT": "core.tensors:SYMMETRIC_PROJECTOR_3D",
    },
)
