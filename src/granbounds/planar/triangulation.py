"""Periodic Delaunay and power (radical) triangulations of points in the cell.

The triangulation of the torus is computed from the points and their images within a margin
of the cell boundary, then folded back to periodic edges ``(p, q, shift)``.  The power
triangulation (weights ``r^2``) is the lower convex hull of the lifted points
``(x, y, |x|^2 - r^2)``; with equal weights it is the Delaunay triangulation.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import ConvexHull, Delaunay

from ..core.assembly import Assembly
from ..core.cell import cell_volume, cell_widths, fractional, images
from ..errors import TopologyError


def periodic_triangulation(x, box, radii=None, margin=None):
    """Edges of the periodic (power) triangulation.

    Parameters
    ----------
    x : (N, 2) array
        Points in the cell.
    box : (2,) or (2, 2) array
        Side lengths, or the matrix of a sheared cell (columns the cell vectors).
    radii : (N,) array, optional
        Weights ``r^2`` of the power triangulation; Delaunay if omitted.
    margin : float, optional
        Width of the band of images added around the cell (default: 6 mean spacings, at
        most half the cell; the whole 3x3 tiling if that band gives no triangulation).

    Returns
    -------
    contacts : (M, 2) int array
    shift : (M, 2) int array
        ``M = 3N`` (a triangulation of the torus), each edge once.
    """
    x = np.asarray(x, float)
    box = np.asarray(box, float)
    n = len(x)
    widths = cell_widths(box)
    full = margin is not None and margin >= widths.max()
    if margin is None:
        margin = 6.0 * np.sqrt(cell_volume(box) / n)
    if not full:
        margin = min(margin, 0.5 * widths.min())
    # the band of images is taken in fractional coordinates: margin / width of the cell
    # along each cell vector
    xi, band = fractional(x, box), margin / widths
    pts, idx, shifts = [x], [np.arange(n)], [np.zeros((n, 2), np.int64)]
    for sx in (-1, 0, 1):
        for sy in (-1, 0, 1):
            if sx == 0 and sy == 0:
                continue
            s = np.array([sx, sy])
            eta = xi + s
            keep = ((eta > -band) & (eta < 1 + band)).all(axis=1)
            pts.append(x[keep] + images(s[None, :], box))
            idx.append(np.flatnonzero(keep))
            shifts.append(np.tile(s, (int(keep.sum()), 1)))
    pts = np.concatenate(pts)
    idx = np.concatenate(idx)
    shifts = np.concatenate(shifts)
    if radii is None:
        tri = Delaunay(pts).simplices
    else:
        w = np.asarray(radii, float)[idx] ** 2
        lifted = np.column_stack([pts, (pts**2).sum(axis=1) - w])
        hull = ConvexHull(lifted)
        lower = hull.equations[:, 2] < 0
        tri = hull.simplices[lower]
    e = np.concatenate([tri[:, [0, 1]], tri[:, [1, 2]], tri[:, [2, 0]]])
    a, b = e[:, 0], e[:, 1]
    # keep edges with their first end in the cell; fold the second end back
    first_in = a < n
    swap = ~first_in & (b < n)
    a, b = np.where(swap, b, a), np.where(swap, a, b)
    keep = a < n
    a, b = a[keep], b[keep]
    p, q = idx[a], idx[b]
    s = shifts[b] - shifts[a]
    # canonical orientation then unique
    flip = (p > q) | ((p == q) & ((s[:, 0] < 0) | ((s[:, 0] == 0) & (s[:, 1] < 0))))
    p, q = np.where(flip, q, p), np.where(flip, p, q)
    s = np.where(flip[:, None], -s, s)
    key = np.unique(np.column_stack([p, q, s]), axis=0)
    contacts, shift = key[:, :2], key[:, 2:]
    if len(contacts) != 3 * n and not full:
        # a band too thin for a few points (small N): the whole 3x3 tiling settles it
        return periodic_triangulation(x, box, radii, margin=float(widths.max()))
    if len(contacts) != 3 * n:
        raise TopologyError(
            f"periodic triangulation has {len(contacts)} edges, expected 3N = {3 * n} "
            "(margin too small or degenerate points)"
        )
    return contacts, shift


def random_network(n, gamma=4.5, box=None, seed=0, kn=1.0, kt=0.5, radius_cv=0.3):
    """A random planar periodic network with coordination number close to ``gamma``.

    Points are uniform in the cell, bonded by their periodic Delaunay triangulation
    (Gamma = 6); random edges are then removed, never leaving a particle with fewer than
    three contacts, until ``Gamma`` is reached.  Radii are lognormal but play no part in the
    mechanics.  Meant for tests and examples, not as a packing (see :mod:`.packing`).
    ``box`` (default a square of side ``sqrt(n)``) may be the (2, 2) matrix of a sheared
    cell (columns the cell vectors): the points are then uniform in it.
    """
    rng = np.random.default_rng(seed)
    if box is None:
        box = np.array([1.0, 1.0]) * np.sqrt(n)
    box = np.asarray(box, float)
    x = rng.random((n, 2))
    x = x @ box.T if box.ndim == 2 else x * box
    contacts, shift = periodic_triangulation(x, box)
    target = int(round(gamma * n / 2))
    keep = np.ones(len(contacts), bool)
    while keep.sum() > target:
        # remove a random matching of removable edges (both ends keep >= 3 contacts)
        degree = np.bincount(contacts[keep].ravel(), minlength=n)
        cand = np.flatnonzero(keep & (degree[contacts] > 3).all(axis=1))
        if len(cand) == 0:
            break
        rank = rng.permutation(len(cand))
        first = np.full(n, len(cand))
        np.minimum.at(first, contacts[cand, 0], rank)
        np.minimum.at(first, contacts[cand, 1], rank)
        ok = (first[contacts[cand, 0]] == rank) & (first[contacts[cand, 1]] == rank)
        drop = cand[ok][np.argsort(rank[ok])][: keep.sum() - target]
        keep[drop] = False
    sigma = np.sqrt(np.log1p(radius_cv**2))
    r = 0.3 * rng.lognormal(-0.5 * sigma**2, sigma, n)
    return Assembly(
        box=box,
        x=x,
        r=r,
        contacts=contacts[keep],
        shift=shift[keep],
        kn=kn,
        kt=kt,
        meta={"generator": "random_network", "n": n, "gamma": gamma, "seed": seed},
    )
