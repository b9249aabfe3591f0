"""The 3D study's statistics: displacement correlations, group averages and finite size.

Each measurement is cached as JSON under ``DIR/statistics/`` (written atomically, each file
holding the parameters it was computed for), so an interrupted or repeated run resumes.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..records import cached_record as _cached_json

#: the finite-size study of L_u is at the grid's Gamma nearest this
FS_GAMMA = 6.0
#: the paper's estimate of the particles a 3D simulation needs (sec. 6.3, L_u = 6 R_avg)
PAPER_N_REQUIRED_3D = 27_000
#: Fig. 6 in 3D: the axisymmetric shear (groups about its axis) and compression
GROUP_LOADINGS = ("G_axial", "K")
#: groups of equal solid angle in the 3D group averages
GROUP_BINS = 12


def displacement_correlation(assembly, kn=1.0, kt=0.5, n_bins=30, r_max=None, solver="auto"):
    """Correlation function and length ``L_u`` of the exact displacement fluctuation (3D).

    The fluctuation ``u`` of the particle network under the isotropic strain ``E = I``
    (compression, as the paper's Fig. 7) with its mean removed;
    ``rho_u(r) = <u_p . u_q>_{|x_p - x_q| ~ r} / <|u|^2>`` over all particle pairs up to
    ``r_max`` (minimum image; a periodic k-d tree), and ``L_u = integral rho_u dr``
    (eq. 27, :func:`granbounds.analysis.stats.correlation_length`).  Distances in units of
    ``R_avg``.

    Returns
    -------
    dict
        ``r``, ``rho_u`` (``n_bins + 1``, with ``rho(0) = 1``), ``L_u``, ``L_u_fit``,
        ``reached_r_max``, ``L_box`` (cube side / R_avg), ``R_avg``, ``n_particles``,
        ``n_pairs``, ``n_required_3d`` (:func:`granbounds.analysis.stats.required_particles`).
    """
    from ...analysis.statistics_common import require_rectangular
    from ...analysis.stats import correlation_length, required_particles
    from ...core.tensors import unit_loadings
    from ...network.exact import exact_fluctuations
    from ...network.particles import particle_network
    from ...network.rigidity import prune_floppy

    require_rectangular(assembly, "displacement correlations")
    a = assembly.with_stiffness(kn=kn, kt=kt)
    pruned, _ = a.without_rattlers()
    pruned, _ = prune_floppy(pruned)
    dim = pruned.dim
    net = particle_network(pruned)
    exact = exact_fluctuations(net, net.rhs(unit_loadings(dim)), method=solver)
    diag = [i * dim + i for i in range(dim)]  # loadings 11, 22, 33: E = I
    u = exact.w[diag].sum(axis=0)  # (N, d)
    u = u - u.mean(axis=0)
    R_avg = float(pruned.r.mean())
    box = np.asarray(pruned.box, float) / R_avg
    r, rho, n_pairs = pair_correlation_3d(pruned.x / R_avg, u, box, n_bins, r_max)
    length = correlation_length(r, rho)
    return {
        "r": r.tolist(),
        "rho_u": [None if not np.isfinite(v) else float(v) for v in rho],
        "L_u": length["L"],
        "L_u_fit": length["L_fit"],
        "reached_r_max": length["reached_r_max"],
        "L_box": float(np.cbrt(np.prod(box))),
        "R_avg": R_avg,
        "n_particles": int(pruned.n_particles),
        "n_pairs": n_pairs,
        "n_required_3d": required_particles(length["L"])["3d"],
    }


#: pair budget of :func:`pair_correlation_3d` (beyond it, a seeded subset of first members)
MAX_PAIRS = 20_000_000

#: pairs held in memory at once
CHUNK_PAIRS = 2_000_000


def pair_correlation_3d(x, u, box, n_bins=30, r_max=None, max_pairs=MAX_PAIRS, seed=0):
    """``rho(r) = <u_p . u_q>_{|x_p - x_q| in bin} / <|u|^2>`` over pairs up to ``r_max``.

    Every ordered pair ``(p, q)``, ``p != q``, at minimum-image distance up to ``r_max`` (a
    periodic k-d tree), in chunks of first members of about ``CHUNK_PAIRS`` pairs; when all
    pairs would exceed ``max_pairs``, only a seeded random subset of first members ``p``
    (each with all its partners ``q``) is used.

    Parameters
    ----------
    x : (N, 3) array
        Positions in a periodic box.
    u : (N, 3) array
        The field (its mean is not removed here).
    box : (3,) array
        Cell sides.
    n_bins : int
    r_max : float, optional
        Largest distance (default and at most half the smallest side).
    max_pairs : int
    seed : int

    Returns
    -------
    r : (n_bins + 1,) array
        0, then the bin centres.
    rho : (n_bins + 1,) array
        1, then the bin means (NaN for an empty bin).
    n_pairs : int
        Ordered pairs used.
    """
    from scipy.spatial import cKDTree

    box = np.asarray(box, float)
    x = np.mod(np.asarray(x, float), box)
    u = np.asarray(u, float)
    n = len(x)
    half = 0.5 * float(box.min())
    r_max = half if r_max is None else min(float(r_max), half)
    tree = cKDTree(x, boxsize=box)
    per_point = max(1.0, n / float(np.prod(box)) * 4.0 / 3.0 * np.pi * r_max**3)
    n_first = min(n, max(1, int(max_pairs / per_point)))
    if n_first < n:
        first = np.sort(np.random.default_rng(seed).choice(n, n_first, replace=False))
    else:
        first = np.arange(n)
    chunk = max(1, int(CHUNK_PAIRS / per_point))
    edges = np.linspace(0.0, r_max, int(n_bins) + 1)
    counts = np.zeros(n_bins, np.int64)
    sums = np.zeros(n_bins)
    for start in range(0, len(first), chunk):  # chunks of particles, bounded memory
        idx = first[start : start + chunk]
        sub = cKDTree(x[idx], boxsize=box)
        m = sub.sparse_distance_matrix(tree, r_max, output_type="ndarray")
        i, j, dist = idx[m["i"]], m["j"], m["v"]
        other = i != j
        i, j, dist = i[other], j[other], dist[other]
        dots = np.einsum("ij,ij->i", u[i], u[j])
        b = np.clip(np.digitize(dist, edges) - 1, 0, n_bins - 1)
        counts += np.bincount(b, minlength=n_bins)
        sums += np.bincount(b, weights=dots, minlength=n_bins)
    norm = float(np.mean(np.einsum("ij,ij->i", u, u)))
    with np.errstate(invalid="ignore", divide="ignore"):
        rho = np.where(counts > 0, sums / np.maximum(counts, 1), np.nan) / norm
    r = np.concatenate([[0.0], 0.5 * (edges[1:] + edges[:-1])])
    return r, np.concatenate([[1.0], rho]), int(counts.sum())


def _stats_path(out, kind, n, gamma, seed, lam, tail=""):
    from ..sweep import exact_label

    name = f"{kind}_3d_N{n}_G{exact_label(gamma)}_s{seed}_L{exact_label(lam)}{tail}.json"
    return Path(out) / "statistics" / name


def group_average_study(
    out,
    packing,
    n,
    gamma,
    seed,
    lambdas,
    loadings=GROUP_LOADINGS,
    n_bins=GROUP_BINS,
    solver="auto",
    reporter=None,
):
    """Group averages (Fig. 6 in 3D) of one packing at every lambda and loading, cached.

    Returns
    -------
    dict
        loading -> list of :class:`granbounds.analysis.stats.GroupAverages`, one per lambda
        (in the order of ``lambdas``), and ``"reused"``: how many came from the cache.
    """
    from ...analysis.stats import GroupAverages, group_averages

    out_d = {name: [] for name in loadings}
    reused = 0
    for name in loadings:
        for lam in lambdas:
            params = {
                "what": "group_averages",
                "dim": 3,
                "n": n,
                "gamma": gamma,
                "seed": seed,
                "lambda": lam,
                "loading": name,
                "n_bins": n_bins,
            }

            def compute(lam=lam, name=name):
                a = packing.with_stiffness(kn=1.0, kt=lam)
                return group_averages(a, name, n_bins=n_bins, solver=solver).to_dict()

            path = _stats_path(out, "group", n, gamma, seed, lam, f"_{name}_b{n_bins}")
            d, hit = _cached_json(path, params, compute)
            reused += hit
            out_d[name].append(GroupAverages.from_dict(d))
            if reporter is not None:
                reporter.update()
    out_d["reused"] = reused
    return out_d


def finite_size_study_3d(out, sizes, gamma, lam, seeds, reporter=None, notes=None):
    """``L_u`` of packings of every size in ``sizes`` and every seed, cached per realisation.

    The packings come from (and go to) ``out/assemblies``
    (:func:`granbounds.study.sweep.cached_assembly`), each measurement to
    ``out/statistics`` (atomic JSON): a rerun redoes only what is missing.

    Returns
    -------
    rows : list of dict
        :func:`displacement_correlation` of each realisation with ``gamma``, ``lambda``,
        ``n`` (requested size) and ``seed``.
    reused : int
    """
    from ...errors import GranboundsError
    from .. import sweep as sw

    rows, reused = [], 0
    for n in sizes:
        for seed in seeds:
            params = {"what": "L_u", "dim": 3, "n": n, "gamma": gamma, "seed": seed, "lambda": lam}

            def compute(n=n, seed=seed):
                a, _ = sw.cached_assembly(out, n, gamma, seed, "packing", dim=3)
                c = displacement_correlation(a, kn=1.0, kt=lam)
                c.update(gamma=gamma, n=n, seed=seed, **{"lambda": lam})
                return c

            try:
                c, hit = _cached_json(_stats_path(out, "Lu", n, gamma, seed, lam), params, compute)
            except GranboundsError as exc:
                if notes is not None:
                    notes.append(f"finite-size study: N = {n}, seed {seed} failed: {exc}")
            else:
                rows.append(c)
                reused += hit
            if reporter is not None:
                reporter.update()
    return rows, reused


def self_consistent_size(trend, factor=5.0):
    """Particles at which the cell meets the paper's rule, if ``L_u = A L_box^s`` holds on.

    ``L_box / 2 >= factor L_u`` with ``L_u = A L_box^s`` (lengths in ``R_avg``) holds from
    ``L_box* = (2 factor A)^(1 / (1 - s))`` on when ``s < 1``; with ``N^(1/3) 2 R_avg =
    L_box`` (the paper's count) that is ``N* = (L_box* / 2)^3``.  None when ``s >= 1``
    (the rule is never met: the length grows as fast as the cell).

    Returns
    -------
    dict
        ``L_box``, ``n`` (None, None for ``s >= 1`` or no fit).
    """
    if not trend or trend.get("slope") is None or not trend["slope"] < 1.0:
        return {"L_box": None, "n": None}
    s = trend["slope"]
    exponent = (np.log(2.0 * factor) + trend["log_prefactor"]) / (1.0 - s)
    if exponent > 300:
        return {"L_box": None, "n": None}
    L_box = float(np.exp(exponent))
    return {"L_box": L_box, "n": float((L_box / 2.0) ** 3)}
