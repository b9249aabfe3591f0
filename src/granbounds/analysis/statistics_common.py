"""What the statistics of the contact fields share: loadings, the pruned assembly, errors.

The group averages (:mod:`.groups`, sec. 6.2 of the paper) and the correlation functions
(:mod:`.correlations`, sec. 6.3) work on the same loadings and fields.
"""

from __future__ import annotations

import math

import numpy as np

from ..errors import GranboundsError
from ..planar.faces import polygons
from .moduli import LOADINGS


class StatisticsError(GranboundsError, ValueError):
    """A statistic is not defined for this assembly or these arguments."""


def _axial():
    """``diag(-1/2, -1/2, 1)``: the axisymmetric deviatoric loading of 3D (axis ``e_3``)."""
    return np.diag([-0.5, -0.5, 1.0])


def loadings_3d():
    """Named 3x3 displacement gradients of the 3D statistics.

    ``"K"`` (``I``), ``"G_axial"`` (``diag(-1/2, -1/2, 1)``, axisymmetric about ``e_3``) and
    the axis shears of :func:`granbounds.core.tensors.named_loadings` (``"G_pure_12"``, ...,
    ``"G_simple_23"``; these are not axisymmetric).
    """
    from ..core.tensors import named_loadings as loadings

    out = {"K": np.eye(3), "G_axial": _axial()}
    for name, (_, e) in loadings(3).items():
        out.setdefault(name, e.reshape(3, 3))
    return out


def _loading(loading, dim=2):
    """``(name, E)``: a loading name (eq. 25; :func:`loadings_3d`) or a d x d gradient."""
    names = LOADINGS if dim == 2 else loadings_3d()
    if isinstance(loading, str):
        if loading not in names:
            raise StatisticsError(
                f"unknown loading {loading!r}; choose from {', '.join(names)} or pass a "
                f"{dim}x{dim} array"
            )
        value = names[loading]
        return loading, np.asarray(value, float).reshape(dim, dim).copy()
    E = np.asarray(loading, float)
    if E.shape not in ((dim, dim), (dim * dim,)) or not np.isfinite(E).all():
        raise StatisticsError(
            f"loading must be a name or a finite {dim}x{dim} array, got shape {E.shape}"
        )
    E = E.reshape(dim, dim)
    if not np.abs(E).max() > 0:
        raise StatisticsError("loading is the zero matrix: every field vanishes")
    return "custom", E


def require_rectangular(assembly, what):
    """Refuse a sheared cell where statistics over pairs of points need a rectangular one
    (periodic k-d trees and FFT grids of its axes)."""
    if assembly.is_sheared:
        raise StatisticsError(
            f"{what} need a rectangular cell (pairs of points are found on its axes); this "
            "assembly's cell is sheared"
        )


def _prepare(assembly, pairs=False):
    """Pruned assembly and its polygons; the polygon network needs ``kt > 0``; ``pairs``:
    statistics over pairs of points, which need a rectangular cell."""
    if pairs:
        require_rectangular(assembly, "the correlation functions")
    pruned, removal = assembly.without_rattlers()
    kt = pruned.contact_stiffness()[1]
    if not (kt > 0).all():
        c = int(np.argmax(~(kt > 0)))
        raise StatisticsError(
            f"kt = {kt[c]} on contact {c} (of the assembly without rattlers): the polygon "
            "network (force potentials, eq. 22) needs a finite compliance 1/kt > 0 on every "
            "contact"
        )
    return pruned, removal, polygons(pruned)


def _stress(fields):
    """``sigma = (1/A) sum_c f_c l_c^T`` of the exact particle-network field (sec. 4)."""
    a = fields.assembly
    return np.einsum("ca,cb->ab", fields.duals["exact"], a.branch_vectors) / a.area


def _jsonable(v):
    if isinstance(v, dict):
        return {k: _jsonable(x) for k, x in v.items()}
    if isinstance(v, np.ndarray):
        return [_jsonable(x) for x in v.tolist()] if v.ndim else _jsonable(v.item())
    if isinstance(v, (list, tuple)):
        return [_jsonable(x) for x in v]
    if isinstance(v, (float, np.floating)):
        return float(v) if math.isfinite(v) else None
    if isinstance(v, np.integer):
        return int(v)
    return v


def _short(value):
    """A number for a one-line summary (``None`` and NaN as ``-``)."""
    if value is None or not np.isfinite(value):
        return "-"
    return f"{value:.4g}"
