"""Finite-size studies of the correlation lengths (sec. 6.3): packing property or box effect?"""

from __future__ import annotations

import math

import numpy as np

from .correlations import correlations
from .statistics_common import StatisticsError, _jsonable


def finite_size_study(assemblies, loading="K", **kwargs):
    """Correlation lengths at several cell sizes (sec. 6.3): packing property or box effect?

    A correlation length that is a property of the packing stays put as the cell grows; one
    that grows with ``L_box`` (or whose ``rho`` is cut by its zero crossing at a fixed
    fraction of ``L_box``) is a finite-size effect: over a periodic cell the mean-free
    fluctuations correlate to exactly zero.

    Measured (``generate_packing``, Gamma = 5, lambda = 0.5, compression, default
    arguments): ``L_u / R_avg`` = 8.5 and 6.0 (two seeds, N = 5,000, L_box = 138), 15.6 and
    16.1 (N = 20,000, L_box = 276), 28.7 (N = 50,000, L_box = 436), 38.3 (N = 100,000,
    L_box = 617), 40.5 (N = 200,000, L_box = 873): ``L_box / L_u`` stays between 15 and 23,
    so in these packings ``L_u`` is set by the cell, not by the packing, as for the
    response of a 2D elastic continuum to random local disorder (``u`` decaying like
    ``1/r`` from each source, correlations like ``log(L_box / r)``).  ``L_phi`` grows
    likewise (14.0, 10.9; 12.0, 16.8; 25.6; 33.7; 42.1).

    Parameters
    ----------
    assemblies : iterable of Assembly
        E.g. packings of N = 5,000 ... 200,000 at the same coordination number.
    loading : str or (2, 2) array
    **kwargs
        Passed to :func:`correlations`.

    Returns
    -------
    list of dict
        One per assembly, in order: ``n_particles``, ``n_polygons``, ``R_avg``, ``L_box``,
        ``L_u``, ``L_phi``, ``L_u_fit``, ``L_phi_fit``, ``r_cut_u``, ``r_cut_phi``,
        ``L_box_over_L_u``, ``L_box_over_L_phi``, ``n_required``.
    """
    rows = []
    for a in assemblies:
        c = correlations(a, loading=loading, **kwargs)
        rows.append(
            _jsonable(
                {
                    "n_particles": c.n_particles,
                    "n_polygons": c.n_polygons,
                    "R_avg": c.R_avg,
                    "L_box": c.L_box,
                    "L_u": c.L_u,
                    "L_phi": c.L_phi,
                    "L_u_fit": c.L_u_fit,
                    "L_phi_fit": c.L_phi_fit,
                    "r_cut_u": c.length_u["r_cut"],
                    "r_cut_phi": c.length_phi["r_cut"],
                    "L_box_over_L_u": None if not c.L_u else c.L_box / c.L_u,
                    "L_box_over_L_phi": None if not c.L_phi else c.L_box / c.L_phi,
                    "n_required": c.n_required,
                }
            )
        )
    return rows


def power_law_fit(x, y):
    """Least-squares fit ``ln y = ln A + s ln x`` with the standard errors of ``s`` and ``A``.

    Ordinary least squares over all the points given (several realisations at one ``x``
    each count): ``s = S_xy / S_xx`` over the centred logarithms, the residual variance
    ``r^2 = RSS / (n - 2)``, ``se(s) = r / sqrt(S_xx)``, ``se(ln A) = r sqrt(1/n +
    mean(ln x)^2 / S_xx)``, and the 95 % interval ``s +- t_(0.975, n-2) se(s)``.

    Parameters
    ----------
    x, y : (n,) arrays of positive numbers

    Returns
    -------
    dict
        ``slope``, ``slope_se``, ``slope_ci95`` (pair), ``log_prefactor`` (``ln A``),
        ``log_prefactor_se``, ``prefactor``, ``n_points``, ``n_sizes`` (distinct ``x``),
        ``dof``, ``residual_sd``.  The errors are None with fewer than three points or one
        distinct ``x`` (no scatter to estimate), the slope None with one distinct ``x``.

    Raises
    ------
    StatisticsError
        Lengths differ, or a value is not positive and finite.
    """
    from scipy.stats import t as student_t

    x = np.asarray(x, float).ravel()
    y = np.asarray(y, float).ravel()
    if x.shape != y.shape:
        raise StatisticsError(f"x and y must have the same length, got {len(x)} and {len(y)}")
    if not (np.isfinite(x).all() and np.isfinite(y).all() and (x > 0).all() and (y > 0).all()):
        raise StatisticsError("a power-law fit needs positive finite values")
    n = len(x)
    out = {
        "slope": None,
        "slope_se": None,
        "slope_ci95": None,
        "log_prefactor": None,
        "log_prefactor_se": None,
        "prefactor": None,
        "n_points": n,
        "n_sizes": int(len(np.unique(x))),
        "dof": max(n - 2, 0),
        "residual_sd": None,
    }
    if out["n_sizes"] < 2:
        return out
    lx, ly = np.log(x), np.log(y)
    mx, my = lx.mean(), ly.mean()
    sxx = float(np.sum((lx - mx) ** 2))
    slope = float(np.sum((lx - mx) * (ly - my)) / sxx)
    intercept = float(my - slope * mx)
    out.update(slope=slope, log_prefactor=intercept, prefactor=math.exp(intercept))
    if n >= 3:
        rss = float(np.sum((ly - intercept - slope * lx) ** 2))
        sd = math.sqrt(rss / (n - 2))
        se = sd / math.sqrt(sxx)
        half = float(student_t.ppf(0.975, n - 2)) * se
        out.update(
            slope_se=se,
            slope_ci95=[slope - half, slope + half],
            log_prefactor_se=sd * math.sqrt(1.0 / n + mx * mx / sxx),
            residual_sd=sd,
        )
    return out


def finite_size_summary(rows, key="L_u", by="n"):
    """Mean and standard error of a correlation length per cell size, and its trend.

    Parameters
    ----------
    rows : list of dict
        One per realisation, with ``by`` (the size it was made at, e.g. the requested
        ``n``), ``L_box``, ``n_particles`` and ``key``.
    key : str
        The length (``"L_u"``, ``"L_phi"``).
    by : str
        The key that groups the realisations of one size.

    Returns
    -------
    dict
        ``sizes``: per size (increasing) ``{by, n_realisations, n_particles (mean),
        L_box (mean), key (mean), key_sd, key_se (sd / sqrt(k), None for k = 1),
        values}``, over the realisations with a positive length;
        ``trend``: :func:`power_law_fit` of ``key`` against ``L_box`` over every such
        realisation (the slope of ``ln key`` against ``ln L_box``), None with fewer than
        two sizes.
    """
    groups = {}
    for r in rows:
        v = r.get(key)
        if v is None or not v > 0:
            continue
        groups.setdefault(r[by], []).append(r)
    sizes = []
    for size in sorted(groups):
        rs = groups[size]
        vals = np.array([r[key] for r in rs], float)
        k = len(vals)
        sd = float(vals.std(ddof=1)) if k > 1 else None
        sizes.append(
            {
                by: size,
                "n_realisations": k,
                "n_particles": float(np.mean([r["n_particles"] for r in rs])),
                "L_box": float(np.mean([r["L_box"] for r in rs])),
                key: float(vals.mean()),
                f"{key}_sd": sd,
                f"{key}_se": None if sd is None else sd / math.sqrt(k),
                "values": vals.tolist(),
            }
        )
    trend = None
    if len(sizes) >= 2:
        used = [r for s in sorted(groups) for r in groups[s]]
        trend = power_law_fit([r["L_box"] for r in used], [r[key] for r in used])
    return {"key": key, "sizes": sizes, "trend": trend}
