"""Do two contacts cross?  The planarity test of a 2D contact network on the torus.

A contact network of disks is the graph of a planar drawing only if no two of its contact
segments cross; the polygons (:mod:`granbounds.planar.faces`) need that drawing.  The test is
cell geometry (segments in the periodic cell, in units of the cell), so it lives here, below
the layers that use it: :meth:`granbounds.core.assembly.Assembly.check_planar` runs it once
per assembly.
"""

from __future__ import annotations

import numpy as np

from ..errors import TopologyError
from .cell import fractional, wrap

#: Up to this many contacts the crossing test runs in NumPy (memory ~0.5 kB a contact);
#: above, in a compiled kernel, whose one-off cost (importing numba, about 0.4 s) is small
#: beside the analysis of such a network.
NUMPY_CROSSING_MAX_CONTACTS = 300_000
#: the NumPy test enters each segment in every grid cell its bounding box covers; when that
#: would be more than this many entries a contact (long contacts among short ones), the
#: compiled cell walk runs instead, whose memory does not grow with contact length
NUMPY_CROSSING_MAX_ENTRIES = 16


def check_no_crossings(assembly):
    """Raise :class:`TopologyError` if two contact segments cross.

    Segments touching at a shared particle are not crossings.  Each segment is entered in
    every cell of a periodic grid (spacing about the median contact length) that its
    bounding box covers, shifted to that cell's image, so any two segments that cross share
    the cell holding their crossing point, in the same image: only pairs within a cell are
    tested.  The two contacts named are the crossing pair with the smallest indices.  Large
    networks, or ones whose long contacts would fill the grid, go to a compiled cell walk
    instead (it names some crossing pair).  Both work in fractional coordinates (a linear
    map of the plane keeps every crossing), so the test means the same for a cell of size
    1e-160 or 1e155, rectangular or sheared.
    """
    l = assembly.branch_vectors
    if len(l) < 2:
        return
    # in fractional coordinates (units of the cell; a sheared cell becomes the unit square,
    # and a linear map keeps every crossing): positions already wrapped into it, bonds at
    # most one cell long
    box = assembly.box
    start = fractional(assembly.x[assembly.contacts[:, 0]], box)
    l = fractional(l, box)
    unit = np.ones(2)
    m = len(l)
    if m <= NUMPY_CROSSING_MAX_CONTACTS and _grid_entries(l) <= NUMPY_CROSSING_MAX_ENTRIES * m:
        pair = first_crossing(start, l, unit)
    else:
        pair = _first_crossing_compiled(start, l, unit)
    if pair is not None:
        a, b = pair
        raise TopologyError(
            f"contacts {a} {assembly.contacts[a].tolist()} and {b} "
            f"{assembly.contacts[b].tolist()} cross: the network is not planar"
        )


def _crossing(ax, ay, bx, by, dx, dy, tol):
    """Whether segments ``0 -> a`` and ``d -> d + b`` cross at a point inside both.

    Strict orientation tests with tolerance ``tol``: segments that only touch (a shared
    particle) or are collinear do not cross.
    """
    o1 = ax * dy - ay * dx
    o2 = ax * (dy + by) - ay * (dx + bx)
    o3 = by * dx - bx * dy
    o4 = bx * (ay - dy) - by * (ax - dx)
    return (((o1 > tol) & (o2 < -tol)) | ((o1 < -tol) & (o2 > tol))) & (
        ((o3 > tol) & (o4 < -tol)) | ((o3 < -tol) & (o4 > tol))
    )


def _grid_cells(l, box):
    """Cells of the grid of :func:`first_crossing` along each axis (about the median)."""
    length = np.hypot(l[:, 0], l[:, 1])
    target = max(float(np.median(length)), float(box.max()) / (4 * len(l) + 16))
    return np.maximum(1, (box / target).astype(np.int64))


def _grid_entries(l):
    """Upper bound of the entries :func:`first_crossing` makes for segments ``l`` (cell
    units): a segment spanning ``s`` cells along an axis covers at most ``s + 2``."""
    n_cells = _grid_cells(l, np.ones(2))
    return float(np.prod(np.abs(l) * n_cells + 2, axis=1).sum())


def first_crossing(start, l, box):
    """The crossing pair of segments ``start -> start + l`` with the smallest indices.

    Parameters
    ----------
    start : (M, 2) array
        First end of each segment (any image).
    l : (M, 2) array
        Segment vectors (branch vectors).
    box : (2,) array
        Periodic cell.

    Returns
    -------
    (int, int) or None
        ``(i, j)``, ``i < j``, or None if no two segments cross in any images.
    """
    m = len(l)
    length = np.hypot(l[:, 0], l[:, 1])
    end = start + l
    lo = np.minimum(start, end)
    hi = np.maximum(start, end)
    n_cells = _grid_cells(l, box)
    size = box / n_cells
    first = np.floor(lo / size).astype(np.int64)
    span = np.floor(hi / size).astype(np.int64) - first + 1
    count = span[:, 0] * span[:, 1]
    # one entry per (segment, covered grid cell), cells unwrapped, then sorted by cell
    seg = np.repeat(np.arange(m), count)
    k = np.arange(len(seg)) - np.repeat(np.cumsum(count) - count, count)
    ny = span[seg, 1]
    image_x, cell_x = np.divmod(first[seg, 0] + k // ny, n_cells[0])
    image_y, cell_y = np.divmod(first[seg, 1] + k % ny, n_cells[1])
    cell = cell_x * n_cells[1] + cell_y
    del k, ny, cell_x, cell_y
    order = np.argsort(cell, kind="stable")
    cell, seg = cell[order], seg[order]
    # the segment moved to the image of its cell, as contiguous columns
    sx = start[seg, 0] - image_x[order] * box[0]
    sy = start[seg, 1] - image_y[order] * box[1]
    del image_x, image_y, order
    vx, vy, ln = l[seg, 0], l[seg, 1], length[seg]
    x0, x1 = np.minimum(sx, sx + vx), np.maximum(sx, sx + vx)
    y0, y1 = np.minimum(sy, sy + vy), np.maximum(sy, sy + vy)
    best = None
    # entries t and t + d of one cell, for d = 1, 2, ... up to the fullest cell
    for d in range(1, len(cell)):
        t = np.flatnonzero(cell[d:] == cell[:-d])
        if not len(t):
            break
        u = t + d
        t = t[(x0[t] <= x1[u]) & (x0[u] <= x1[t]) & (y0[t] <= y1[u]) & (y0[u] <= y1[t])]
        u = t + d
        hit = _crossing(
            vx[t], vy[t], vx[u], vy[u], sx[u] - sx[t], sy[u] - sy[t], 1e-9 * ln[t] * ln[u]
        )
        if hit.any():
            i, j = seg[t[hit]], seg[u[hit]]
            a, b = np.minimum(i, j), np.maximum(i, j)
            w = np.lexsort((b, a))[0]
            pair = (int(a[w]), int(b[w]))
            best = pair if best is None else min(best, pair)
    return best


def _first_crossing_compiled(start, l, box):
    """:func:`first_crossing` for large networks: a periodic cell list and a numba kernel.

    The test runs in units of the cell.  Segments are bucketed by midpoint (buckets
    about the median contact long) and walked in bucket order, so neighbours in space are
    neighbours in memory; the kernel visits the buckets in reach unwrapped, with their image
    offsets, so a contact as long as the cell needs no tiling.  Returns some crossing pair
    (not necessarily the smallest), or None.
    """
    from ._crossings_kernels import first_crossing as kernel  # numba loads here, not on import

    m = len(l)
    half = 0.5 * l / box
    length = 2.0 * np.hypot(half[:, 0], half[:, 1])
    mid, _ = wrap(start / box + half, np.ones(2))
    target = max(float(np.median(length)), 1.0 / (4 * m + 16))
    ncx = ncy = max(1, int(1.0 / target))
    cell = np.minimum((mid[:, 0] * ncx).astype(np.int64), ncx - 1) * ncy + np.minimum(
        (mid[:, 1] * ncy).astype(np.int64), ncy - 1
    )
    items = np.argsort(cell, kind="stable")
    starts = np.searchsorted(cell[items], np.arange(ncx * ncy + 1))
    i, j = kernel(mid[items], half[items], length[items], starts, np.arange(m), ncx, ncy)
    if i < 0:
        return None
    a, b = sorted((int(items[i]), int(items[j])))
    return a, b
