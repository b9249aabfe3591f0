"""Correlations of the fluctuations (sec. 6.3 of the paper, eq. 27) and correlation lengths.

``rho(r) = <w(x) . w(x + r)> / <w . w>`` over pairs of nodes at periodic (minimum image)
distance ``r``, for the displacement fluctuations ``u`` over particles and the
force-potential fluctuations ``phi`` over polygon centres, and the correlation length
``L = integral of rho dr``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import scipy.fft

from ..core.cell import wrap
from .moduli import solve_fields
from .statistics_common import (
    StatisticsError,
    _jsonable,
    _loading,
    _prepare,
    _short,
    _stress,
)

#: Largest FFT grid per side in :func:`pair_correlation` (memory: a few arrays of this squared).
MAX_GRID = 4096


# --------------------------------------------------------------------------------------------
# correlation functions, sec. 6.3
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class PairCorrelation:
    """Binned pair correlation of a vector field sampled at points of a periodic cell.

    Attributes
    ----------
    edges : (n_bins + 1,) array
        Bin edges in distance, from 0 to ``r_max``.
    r : (n_bins,) array
        Mean pair separation of each bin (exact distances, or cell-lag distances in the FFT
        bins); NaN where a bin has no pair.
    n_pairs : (n_bins,) int array
        Ordered pairs ``(i, j)``, ``i != j``, counted in each bin (each unordered pair twice).
    rho : (n_bins,) array
        ``<w_i . w_j> / <w . w>`` over the pairs of the bin; NaN where it has none.
    rho_components : (k, n_bins) array
        The same for each component alone, ``<w_ik w_jk> / <w_k^2>``.
    n_points : int
    n_centres : int
        Points used as the first member of the exactly counted pairs (all of them, unless
        subsampled to ``max_pairs``).
    method : str
    grid_spacing : float or None
        Cell size of the FFT grid.
    """

    edges: np.ndarray
    r: np.ndarray
    n_pairs: np.ndarray
    rho: np.ndarray
    rho_components: np.ndarray
    n_points: int
    n_centres: int
    method: str
    grid_spacing: float | None


def pair_correlation(
    points,
    values,
    box,
    r_max,
    n_bins=60,
    method="fft",
    grid_spacing=None,
    n_exact_bins=4,
    max_pairs=20_000_000,
    seed=0,
):
    """Correlation function ``rho(r) = <w(x) . w(x + r)> / <w . w>`` (eq. 27) of a sampled field.

    The average in the numerator is over the ordered pairs of distinct points whose periodic
    (minimum image) distance falls in the bin; the denominator is the average over the points
    (the pair ``i = j``, so ``rho(0) = 1``).  ``values`` are used as given: remove their mean
    first if it is not part of the fluctuation.

    Parameters
    ----------
    points : (n, 2) array
        Positions in the cell (wrapped into it here).
    values : (n,) or (n, k) array
        The field (k components).
    box : (2,) array
        Cell side lengths.
    r_max : float
        Largest distance, at most half the smaller side (beyond it the minimum image
        no longer sees whole circles).
    n_bins : int
        Equal-width bins ``(r_i, r_i+1]`` of ``(0, r_max]``.
    method : {"fft", "pairs"}
        ``"pairs"``: exact periodic distances of all pairs within ``r_max``
        (``cKDTree(boxsize=box).sparse_distance_matrix``, in chunks of first members).  When
        that would exceed ``max_pairs`` pairs, only a random subset of the points (seeded by
        ``seed``) serves as first members: an unbiased estimate of the same averages from
        fewer pairs, reported in ``n_centres``.
        ``"fft"`` (default): every point is put in its cell of a periodic grid of spacing
        ``grid_spacing`` (nearest grid point, no smoothing); the FFT autocorrelations of the
        grid sums of the field and of the point counts sum ``w_i . w_j`` and count the pairs
        over **all** pairs of points, each at the lag of its two cells.  This is the pair
        estimator itself, except that a pair's distance is replaced by its cell-lag distance,
        which differs by less than ``sqrt(2) * grid_spacing`` (pairs within that of a bin
        edge may land in the neighbouring bin).  Where the pair density varies fastest, at
        the contact scale, that matters, so the first ``n_exact_bins`` bins come from the
        exact ``"pairs"`` estimator instead.  Cost ``O(n + G log G)`` for G grid cells,
        independent of ``r_max``, against ``O(n^2 r_max^2 / A)`` for ``"pairs"``.
    grid_spacing : float, optional
        FFT grid spacing (default: a quarter of the bin width, coarsened if a side would
        exceed ``MAX_GRID`` cells).
    n_exact_bins : int
        Leading bins computed with exact distances by ``method="fft"``.
    max_pairs : int
        Budget of pairs of the exact estimator.
    seed : int
        Seed of its subsampling.

    Returns
    -------
    PairCorrelation
    """
    box, x, v, r_max, n_bins = _checked_pair_input(points, values, box, r_max, n_bins)
    x, _ = wrap(x, box)
    edges = np.linspace(0.0, r_max, n_bins + 1)
    self_sum = (v * v).sum(axis=0)  # (k,)
    if not (self_sum > 0).all():
        raise StatisticsError("the field is zero (a component has <w^2> = 0): rho is undefined")
    h = None
    if method == "fft":
        num, cnt, rsum, h = _pairs_fft(x, v, box, edges, grid_spacing)
        n_exact = min(max(int(n_exact_bins), 0), n_bins)
        n_centres = len(x)
        if n_exact:
            e_num, e_cnt, e_rsum, centres = _pairs_exact(
                x, v, box, edges[: n_exact + 1], max_pairs, seed
            )
            # both estimate the same per-pair averages; rescale the exact sums to all points
            scale = len(x) / len(centres)
            num[:, :n_exact] = e_num * scale
            cnt[:n_exact] = e_cnt * scale
            rsum[:n_exact] = e_rsum * scale
            n_centres = len(centres)
        norm = self_sum / len(x)
    elif method == "pairs":
        num, cnt, rsum, centres = _pairs_exact(x, v, box, edges, max_pairs, seed)
        n_centres = len(centres)
        norm = (v[centres] ** 2).sum(axis=0) / len(centres)
    else:
        raise StatisticsError(f"method must be 'fft' or 'pairs', got {method!r}")
    with np.errstate(invalid="ignore", divide="ignore"):
        r = np.where(cnt > 0, rsum / np.maximum(cnt, 1e-300), np.nan)
        per_pair = np.where(cnt > 0, num / np.maximum(cnt, 1e-300), np.nan)  # (k, n_bins)
        rho_components = per_pair / norm[:, None]
        rho = per_pair.sum(axis=0) / norm.sum()
    return PairCorrelation(
        edges=edges,
        r=r,
        n_pairs=np.rint(cnt).astype(np.int64),
        rho=rho,
        rho_components=rho_components,
        n_points=len(x),
        n_centres=int(n_centres),
        method=method,
        grid_spacing=h,
    )


def _checked_pair_input(points, values, box, r_max, n_bins):
    """The arguments of :func:`pair_correlation` as arrays, or StatisticsError."""
    box = np.asarray(box, float)
    x = np.asarray(points, float)
    v = np.asarray(values, float)
    if v.ndim == 1:
        v = v[:, None]
    if x.ndim != 2 or x.shape[1] != 2 or v.ndim != 2 or len(v) != len(x):
        raise StatisticsError(
            f"points must be (n, 2) and values (n,) or (n, k) with the same n, got "
            f"{x.shape} and {np.shape(values)}"
        )
    if len(x) < 2:
        raise StatisticsError(f"need at least two points, got {len(x)}")
    if not (np.isfinite(x).all() and np.isfinite(v).all()):
        raise StatisticsError("points and values must be finite")
    r_max = float(r_max)
    if not 0 < r_max <= 0.5 * box.min() * (1 + 1e-12):
        raise StatisticsError(
            f"r_max = {r_max} must lie in (0, {0.5 * box.min()}] (half the smaller cell side)"
        )
    n_bins = int(n_bins)
    if n_bins < 1:
        raise StatisticsError(f"n_bins must be a positive integer, got {n_bins}")
    return box, x, v, r_max, n_bins


def _pairs_fft(x, v, box, edges, grid_spacing):
    """Pair sums over all pairs by FFT autocorrelation of the gridded field (see above)."""
    n_bins = len(edges) - 1
    width = edges[1] - edges[0]
    h = width / 4 if grid_spacing is None else float(grid_spacing)
    if not h > 0:
        raise StatisticsError(f"grid_spacing must be positive, got {grid_spacing}")
    ng = np.minimum(np.maximum(np.ceil(box / h).astype(np.int64), 1), MAX_GRID)
    # FFT-friendly sizes (small prime factors) for large grids: slightly finer, much faster
    ng = np.array([scipy.fft.next_fast_len(int(k), real=True) if k > 256 else k for k in ng])
    hxy = box / ng
    cell = np.minimum((x / hxy).astype(np.int64), ng - 1)
    flat = cell[:, 0] * ng[1] + cell[:, 1]
    shape = (int(ng[0]), int(ng[1]))

    def autocorrelation(weights):
        g = np.bincount(flat, weights=weights, minlength=shape[0] * shape[1]).reshape(shape)
        f = scipy.fft.rfft2(g)
        return scipy.fft.irfft2(f * np.conj(f), s=shape)

    # minimum-image distance of every grid lag
    lx = np.fft.fftfreq(shape[0], 1.0 / shape[0]) * hxy[0]
    ly = np.fft.fftfreq(shape[1], 1.0 / shape[1]) * hxy[1]
    dist = np.hypot(lx[:, None], ly[None, :])
    # distinct pairs in one cell: mean separation of two uniform points in a cell
    dist[0, 0] = 0.5214 * math.sqrt(hxy[0] * hxy[1])
    inside = dist <= edges[-1]
    b = np.clip(np.ceil(dist[inside] / width).astype(np.int64) - 1, 0, n_bins - 1)
    counts = np.rint(autocorrelation(None))
    counts[0, 0] -= len(x)  # the self pairs are the denominator, not a bin
    c_in = counts[inside]
    cnt = np.rint(np.bincount(b, weights=c_in, minlength=n_bins))
    rsum = np.bincount(b, weights=c_in * dist[inside], minlength=n_bins)
    num = np.empty((v.shape[1], n_bins))
    for k in range(v.shape[1]):
        s = autocorrelation(v[:, k])
        s[0, 0] -= float(v[:, k] @ v[:, k])
        num[k] = np.bincount(b, weights=s[inside], minlength=n_bins)
    return num, cnt, rsum, float(min(hxy))


#: Pairs held in memory at once by :func:`_pairs_exact`.
PAIR_CHUNK = 4_000_000


def _pairs_exact(x, v, box, edges, max_pairs, seed):
    """Pair sums with exact periodic distances, subsampling the first members if needed.

    Returns ``num`` (k, n_bins), ``cnt``, ``rsum`` (sum of distances) and the first members.
    """
    from scipy.spatial import cKDTree

    n = len(x)
    n_bins = len(edges) - 1
    width = edges[1] - edges[0]
    r_max = edges[-1]
    per_centre = max(n / float(box[0] * box[1]) * math.pi * r_max**2, 1.0)
    n_centres = int(min(n, max(1, max_pairs // per_centre)))
    if n_centres < n:
        centres = np.sort(np.random.default_rng(seed).choice(n, n_centres, replace=False))
    else:
        centres = np.arange(n)
    tree = cKDTree(x, boxsize=box)  # x is wrapped: inside [0, L)
    chunk = int(max(1, PAIR_CHUNK // per_centre))
    num = np.zeros((v.shape[1], n_bins))
    cnt = np.zeros(n_bins)
    rsum = np.zeros(n_bins)
    for start in range(0, len(centres), chunk):
        first = centres[start : start + chunk]
        pairs = cKDTree(x[first], boxsize=box).sparse_distance_matrix(
            tree, r_max, output_type="ndarray"
        )
        i, j, d = first[pairs["i"]], pairs["j"], pairs["v"]
        distinct = i != j
        i, j, d = i[distinct], j[distinct], d[distinct]
        b = np.clip(np.ceil(d / width).astype(np.int64) - 1, 0, n_bins - 1)
        cnt += np.bincount(b, minlength=n_bins)
        rsum += np.bincount(b, weights=d, minlength=n_bins)
        for k in range(v.shape[1]):
            num[k] += np.bincount(b, weights=v[i, k] * v[j, k], minlength=n_bins)
    return num, cnt, rsum, centres


def correlation_length(r, rho, fit_start=4.0, fit_floor=0.05):
    """Correlation length ``L = integral_0^inf rho dr`` (eq. 27) and the exponential-fit length.

    Parameters
    ----------
    r : (m,) array
        Increasing distances, ``r[0] = 0`` with ``rho[0] = 1``; NaN entries (bins without
        pairs) are skipped.
    rho : (m,) array
    fit_start : float
        Smallest distance of the exponential fit (same units as ``r``).
    fit_floor : float
        The fit stops before the first point with ``rho < fit_floor`` (noise dominates
        below it).

    Returns
    -------
    dict
        ``"L"``: trapezoidal integral of ``rho`` from 0 to ``r_cut``, the first zero crossing
        of ``rho`` (linear interpolation); a finite sample's ``rho`` is noise beyond its
        decay and turns negative (over the whole periodic cell the mean-free fluctuations
        correlate to exactly zero), so integrating on would add noise, not correlation.
        ``"r_cut"``; ``"reached_r_max"``: True if ``rho`` stays positive up to the last
        point (the integral is then truncated at ``r_max``, an underestimate).
        ``"L_fit"``: decay length of the least-squares fit ``ln rho = ln A - r / L_fit``
        over the points with ``fit_start <= r`` up to the first point with
        ``rho < fit_floor``; ``"A_fit"``, ``"fit_range"``, ``"n_fit"``; ``L_fit`` is None
        with fewer than three points or a non-decaying fit.
    """
    r = np.asarray(r, float)
    rho = np.asarray(rho, float)
    ok = np.isfinite(r) & np.isfinite(rho)
    r, rho = r[ok], rho[ok]
    out = {"L": None, "r_cut": None, "reached_r_max": False}
    if len(r) >= 2:
        nonpos = np.flatnonzero(rho <= 0)
        if len(nonpos) and nonpos[0] > 0:
            j = int(nonpos[0])
            r_cut = r[j - 1] + (r[j] - r[j - 1]) * rho[j - 1] / (rho[j - 1] - rho[j])
            L = np.trapezoid(rho[:j], r[:j]) + 0.5 * rho[j - 1] * (r_cut - r[j - 1])
        else:
            r_cut = r[-1]
            L = np.trapezoid(rho, r)
            out["reached_r_max"] = True
        out["L"], out["r_cut"] = float(L), float(r_cut)
    below = np.flatnonzero(~(rho >= fit_floor))
    stop = int(below[0]) if len(below) else len(r)
    sel = np.arange(len(r)) < stop
    sel &= r >= fit_start
    out.update({"L_fit": None, "A_fit": None, "fit_range": None, "n_fit": int(sel.sum())})
    if sel.sum() >= 3:
        slope, intercept = np.polyfit(r[sel], np.log(rho[sel]), 1)
        if slope < 0:
            out["L_fit"] = float(-1.0 / slope)
            out["A_fit"] = float(np.exp(intercept))
        out["fit_range"] = [float(r[sel][0]), float(r[sel][-1])]
    return out


def required_particles(L_u):
    """Particles a simulation needs so that the cell sees past the correlations (sec. 6.3).

    The paper asks ``L_box / 2 >= 5 L_u`` with ``N^(1/d) 2 R_avg = L_box`` (a square or cubic
    arrangement), i.e. ``N >= (5 L_u / R_avg)^d``; ``L_u = 6 R_avg`` gives 900 (2D) and
    27,000 (3D).

    Parameters
    ----------
    L_u : float or None
        Displacement correlation length in units of ``R_avg``.

    Returns
    -------
    dict
        ``{"2d": int, "3d": int}`` (None for an unknown length).
    """
    if L_u is None:
        return {"2d": None, "3d": None}
    side = 5.0 * float(L_u)  # N^(1/d) = L_box / (2 R_avg) >= 10 L_u / (2 R_avg)
    # round first so that round-off in an integer answer does not add one
    return {"2d": math.ceil(round(side**2, 9)), "3d": math.ceil(round(side**3, 9))}


@dataclass(frozen=True, eq=False)
class Correlations:
    """Correlation functions and lengths of the fluctuation fields of one loading (sec. 6.3).

    Distances are in units of the mean particle radius ``R_avg``.

    Attributes
    ----------
    loading : str
    r : (n_bins + 1,) array
        ``0`` then the bin centres.
    rho_u, rho_phi : (n_bins + 1,) arrays
        ``rho(0) = 1``, then the correlation function of the displacement fluctuation over
        particle pairs and of the force-potential fluctuation over polygon-centre pairs;
        NaN in a bin with no pair (no two particles are closer than ``2 R_min``).
    rho_u_components, rho_phi_components : (2, n_bins + 1) arrays
        Each component alone (the paper: practically identical).
    r_u, r_phi : (n_bins + 1,) arrays
        Mean pair separation of each bin (where ``rho`` is plotted and integrated).
    n_pairs_u, n_pairs_phi : (n_bins + 1,) int arrays
        Ordered pairs per bin (the first entry: the points themselves).
    L_u, L_phi : float or None
        Correlation lengths ``integral rho dr`` (eq. 27), truncated at the first zero
        crossing (:func:`correlation_length`).
    L_u_fit, L_phi_fit : float or None
        Decay lengths of the exponential fits of ``ln rho``.
    length_u, length_phi : dict
        Everything :func:`correlation_length` returns (cut, fit range, amplitude).
    L_box : float
        ``sqrt(cell area)`` (the side of a square cell).
    box : (2,) array
        Cell sides.
    R_avg : float
        Mean radius of the particles (rattlers removed), in the assembly's units.
    n_required : dict
        ``{"2d": .., "3d": ..}``: particles a simulation needs by the paper's rule
        (sec. 6.3) ``L_box / 2 >= 5 L_u`` with ``N^(1/d) 2 R_avg = L_box``, i.e.
        ``N >= (5 L_u / R_avg)^d``.
    n_particles, n_polygons : int
    pair_u, pair_phi : PairCorrelation or None
        The raw binned estimates (distances in units of ``R_avg``).  None for a fluctuation
        that vanishes to round-off (its uniform field is exact, e.g. ``u`` on a Bravais
        lattice, ``phi`` on a honeycomb): its ``rho`` is then NaN, its lengths None, and
        ``diagnostics["vanishing"]`` names it.
    """

    loading: str
    r: np.ndarray
    rho_u: np.ndarray
    rho_phi: np.ndarray
    rho_u_components: np.ndarray
    rho_phi_components: np.ndarray
    r_u: np.ndarray
    r_phi: np.ndarray
    n_pairs_u: np.ndarray
    n_pairs_phi: np.ndarray
    L_u: float
    L_phi: float
    L_u_fit: float | None
    L_phi_fit: float | None
    length_u: dict
    length_phi: dict
    L_box: float
    box: np.ndarray
    R_avg: float
    n_required: dict
    n_particles: int
    n_polygons: int
    pair_u: PairCorrelation
    pair_phi: PairCorrelation
    diagnostics: dict = field(default_factory=dict)

    def __repr__(self):
        return (
            f"Correlations({self.loading}: {self.n_particles} particles, {self.n_polygons} "
            f"polygons, L_u {_short(self.L_u)} L_phi {_short(self.L_phi)} R_avg, L_box "
            f"{_short(self.L_box)} R_avg, {len(self.r) - 1} bins)"
        )

    def to_dict(self):
        """Plain numbers and lists (NaN as None), ready for :func:`json.dumps`."""
        return _jsonable(
            {
                "loading": self.loading,
                "units": "R_avg",
                "R_avg": self.R_avg,
                "L_box": self.L_box,
                "box": self.box,
                "L_u": self.L_u,
                "L_phi": self.L_phi,
                "L_u_fit": self.L_u_fit,
                "L_phi_fit": self.L_phi_fit,
                "length_u": self.length_u,
                "length_phi": self.length_phi,
                "n_required": self.n_required,
                "n_particles": self.n_particles,
                "n_polygons": self.n_polygons,
                "r": self.r,
                "rho_u": self.rho_u,
                "rho_phi": self.rho_phi,
                "rho_u_components": self.rho_u_components,
                "rho_phi_components": self.rho_phi_components,
                "r_u": self.r_u,
                "r_phi": self.r_phi,
                "n_pairs_u": self.n_pairs_u,
                "n_pairs_phi": self.n_pairs_phi,
                "method": None if self.pair_u is None else self.pair_u.method,
                "grid_spacing": None if self.pair_u is None else self.pair_u.grid_spacing,
                "n_centres_u": None if self.pair_u is None else self.pair_u.n_centres,
                "n_centres_phi": None if self.pair_phi is None else self.pair_phi.n_centres,
                "diagnostics": self.diagnostics,
            }
        )


#: Relative size (against the uniform field) below which a fluctuation is round-off.
VANISHING = 1e-10


def _estimate(what, points, w, fields, box, kw, vanishing):
    """:func:`pair_correlation` of the fluctuation ``w``, or None (named in ``vanishing``)
    where it is round-off: the uniform field is exact, as on a Bravais network."""
    size = np.sqrt(np.mean((fields.values["exact"] - fields.values["uniform"]) ** 2))
    if not size > VANISHING * np.sqrt(np.mean(fields.values["uniform"] ** 2)):
        vanishing.append(what)
        return None
    return pair_correlation(points, w, box, **kw)


def _with_origin(p, n_r):
    """``rho``, its components, distances and pair counts of a :class:`PairCorrelation` with
    the trivial ``rho(0) = 1`` in front (NaN where the fluctuation vanished)."""
    if p is None:
        nan = np.full(n_r, np.nan)
        return nan, np.stack([nan, nan]), nan, np.zeros(n_r, np.int64)
    rho = np.concatenate([[1.0], p.rho])
    comps = np.concatenate([np.ones((p.rho_components.shape[0], 1)), p.rho_components], 1)
    rr = np.concatenate([[0.0], p.r])
    npairs = np.concatenate([[p.n_points], p.n_pairs])
    return rho, comps, rr, npairs


def correlations(
    assembly,
    loading="K",
    r_max=None,
    n_bins=60,
    solver="auto",
    max_pairs=20_000_000,
    method="fft",
    grid_spacing=None,
    n_exact_bins=4,
    fit_start=4.0,
    fit_floor=0.05,
    seed=0,
):
    """Correlation functions and lengths of ``u`` and ``phi`` (sec. 6.3, eq. 27).

    ``u`` is the exact displacement fluctuation of the particle network under the
    displacement gradient ``E`` of ``loading`` (eq. 19); ``phi`` the exact force-potential
    fluctuation of the polygon network under the stress ``sigma`` of that solution (eq. 22),
    each with its mean over the nodes removed (the exact solve fixes a node; a constant is
    no fluctuation).  ``rho_u`` is averaged over particle pairs, ``rho_phi`` over pairs of
    polygon centres (:func:`pair_correlation`, minimum image), and the lengths come from
    :func:`correlation_length`.

    Parameters
    ----------
    assembly : Assembly
    loading : str or (2, 2) array
        ``"K"`` (compression, the paper's Fig. 7) by default.
    r_max : float, optional
        Largest distance in units of ``R_avg`` (default ``L_min / 2``, half the smaller cell
        side: the whole range the minimum image sees; on packings of 5,000 to 50,000 disks
        ``rho_u`` keeps a tail out to a fixed fraction of the cell, so a shorter range would
        cut the integral).
    n_bins : int
        Bins of ``(0, r_max]``.
    solver : str
    max_pairs : int
        Pair budget of the exact estimator (all of ``method="pairs"``, the first
        ``n_exact_bins`` of ``"fft"``); beyond it a seeded random subset of first members is
        used (see :func:`pair_correlation`).  ``"fft"`` counts all pairs in its other bins.
    method : {"fft", "pairs"}
    grid_spacing : float, optional
        FFT grid spacing in units of ``R_avg`` (default: bin width / 4).
    n_exact_bins : int
        Leading bins (the contact scale) estimated from exact pair distances by ``"fft"``.
    fit_start, fit_floor : float
        Window of the exponential fit (``fit_start`` in units of ``R_avg``).
    seed : int
        Seed of the pair subsampling of ``method="pairs"``.

    Returns
    -------
    Correlations
    """
    name, E = _loading(loading)
    pruned, removal, faces = _prepare(assembly, pairs=True)
    R_avg = float(pruned.r.mean())
    if not R_avg > 0:
        raise StatisticsError(f"the mean particle radius must be positive, got {R_avg}")
    box = pruned.box / R_avg
    half = 0.5 * float(box.min())
    r_max = half if r_max is None else float(r_max)
    prim = solve_fields(pruned, E, "particles", solver=solver, faces=faces)
    dual = solve_fields(pruned, _stress(prim), "polygons", solver=solver, faces=faces)
    u = prim.w["exact"] - prim.w["exact"].mean(axis=0)
    phi = dual.w["exact"] - dual.w["exact"].mean(axis=0)
    kw = {
        "r_max": r_max,
        "n_bins": n_bins,
        "method": method,
        "grid_spacing": grid_spacing,
        "n_exact_bins": n_exact_bins,
        "max_pairs": max_pairs,
        "seed": seed,
    }
    vanishing = []
    pu = _estimate("u", pruned.x / R_avg, u, prim, box, kw, vanishing)
    pp = _estimate("phi", faces.centres / R_avg, phi, dual, box, kw, vanishing)
    edges = np.linspace(0.0, r_max, int(n_bins) + 1)
    r = np.concatenate([[0.0], 0.5 * (edges[1:] + edges[:-1])])
    with_zero = lambda p: _with_origin(p, len(r))  # noqa: E731
    rho_u, cu, r_u, nu = with_zero(pu)
    rho_phi, cp, r_phi, nphi = with_zero(pp)
    lu = correlation_length(r_u, rho_u, fit_start, fit_floor)
    lp = correlation_length(r_phi, rho_phi, fit_start, fit_floor)
    L_box = math.sqrt(float(box[0] * box[1]))
    n_required = required_particles(lu["L"])
    return Correlations(
        loading=name,
        r=r,
        rho_u=rho_u,
        rho_phi=rho_phi,
        rho_u_components=cu,
        rho_phi_components=cp,
        r_u=r_u,
        r_phi=r_phi,
        n_pairs_u=nu,
        n_pairs_phi=nphi,
        L_u=lu["L"],
        L_phi=lp["L"],
        L_u_fit=lu["L_fit"],
        L_phi_fit=lp["L_fit"],
        length_u=lu,
        length_phi=lp,
        L_box=L_box,
        box=box,
        R_avg=R_avg,
        n_required=n_required,
        n_particles=pruned.n_particles,
        n_polygons=faces.n_polygons,
        pair_u=pu,
        pair_phi=pp,
        diagnostics={
            "residual_particles": prim.residual,
            "residual_polygons": dual.residual,
            "removed": removal.to_dict(),
            "vanishing": vanishing,
        },
    )
