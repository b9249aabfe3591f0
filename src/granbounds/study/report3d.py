"""The 3D study's ``report.md``: effective-medium theory (Voigt) against exact and lower bounds.

:func:`reproduce_3d` runs a 3D sweep (:mod:`granbounds.study.sweep` with ``dim = 3``: jammed
sphere packings bonded to Gamma in [4, 10]), draws K and G against coordination number at
one lambda (:func:`granbounds.plot.study.plot_moduli_vs_gamma_pair`), tabulates the uniform
strain (Voigt, the effective-medium theory of bonded grains), rigorous lower and exact moduli
over Gamma and lambda, the group averages of the contact fields (Fig. 6 in 3D:
:func:`granbounds.analysis.stats.group_averages`, groups of equal solid angle about the axis
of the axisymmetric shear ``diag(-1/2, -1/2, 1)``, and compression), measures the
displacement correlation length ``L_u`` (eq. 27) with a finite-size study over several
realisations per size, and compares it with the paper's estimate ``N >= 27,000`` (sec. 6.3:
``N^(1/3) 2 R_avg = L_box``, ``L_box / 2 >= 5 L_u``).

The statistics are cached as JSON under ``DIR/statistics/`` (written atomically, each file
holding the parameters it was computed for), so an interrupted or repeated run resumes.
"""

from __future__ import annotations

import json
import time
from datetime import UTC, datetime
from pathlib import Path

import numpy as np

from ..core.files import atomic_write_text
from .report import PAPER_L_U, _f, _md_table, amplitudes_table

#: ``reproduce --dim 3 --quick``: 3 Gamma x 3 lambda at N = 1,000 (seconds on 2 cores).
QUICK_3D = {
    "gammas": (5.0, 7.0, 9.0),
    "lambdas": (0.1, 0.5, 1.0),
    "n": 1000,
    "finite_size": (250, 500, 1000),
    "finite_size_realisations": 3,
}
#: ``reproduce --dim 3``: Gamma 4-10 x the paper's lambdas at the paper's N >= 27,000.
FULL_3D = {
    "gammas": None,
    "lambdas": None,
    "n": 27_000,
    "finite_size": (1000, 4000, 12_000, 27_000),
    "finite_size_realisations": 3,
}
#: the finite-size study of L_u is at the grid's Gamma nearest this
FS_GAMMA = 6.0
#: the lambda of the moduli-against-Gamma figure
FIG_LAMBDA = 0.5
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
    from ..analysis.stats import correlation_length, required_particles
    from ..core.tensors import unit_loadings
    from ..network.exact import exact_fluctuations
    from ..network.particles import particle_network
    from ..network.rigidity import prune_floppy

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


def _cached_json(path, params, compute):
    """``compute()``'s JSON result, cached in ``path`` with the ``params`` it belongs to.

    A file whose recorded parameters differ, or that cannot be read, is recomputed; the new
    record is written atomically (an interrupted run leaves no partial file).

    Returns
    -------
    result, reused : (dict, bool)
    """
    path = Path(path)
    if path.exists():
        try:
            record = json.loads(path.read_text())
        except (OSError, ValueError):
            record = None
        if isinstance(record, dict) and record.get("params") == params:
            return record["result"], True
    result = compute()
    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_text(path, json.dumps({"params": params, "result": result}) + "\n")
    return result, False


def _stats_path(out, kind, n, gamma, seed, lam, tail=""):
    from .sweep import exact_label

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
    from ..analysis.stats import GroupAverages, group_averages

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
    from ..errors import GranboundsError
    from . import sweep as sw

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


def voigt_table(points, modulus):
    """Rows Gamma, lambda: Voigt (uniform strain), the lower bounds, exact, Voigt / exact."""
    cells = {}
    for p in points:
        key = (float(p["gamma_target"]), float(p["lambda"]))
        cells.setdefault(key, []).append(p["moduli"][modulus])
    rows = []
    for key in sorted(cells):
        es = cells[key]

        def mean(name, es=es):
            v = [e[name] for e in es if e.get(name) is not None]
            return float(np.mean(v)) if v else None

        voigt, ex = mean("uniform_strain"), mean("exact_strain")
        rows.append(
            [
                f"{key[0]:g}",
                f"{key[1]:g}",
                _f(voigt, 4),
                _f(mean("local_upper"), 4),
                _f(ex, 4),
                _f(mean("local_lower"), 4),
                _f(mean("uniform_stress"), 4),
                "-" if voigt is None or not ex else f"{voigt / ex:.3f}",
            ]
        )
    return _md_table(
        [
            "Gamma",
            "lambda",
            "Voigt (uniform strain)",
            "local upper",
            "exact",
            "local lower",
            "uniform stress",
            "Voigt / exact",
        ],
        rows,
    )


def correlation_table(rows):
    """The measured correlation lengths and the particles they ask for."""
    out = []
    for c in rows:
        out.append(
            [
                f"{c['gamma']:g}",
                f"{c['lambda']:g}",
                str(c["n_particles"]),
                f"{c['L_box']:.1f}",
                _f(c["L_u"], 2) + (" (to r_max)" if c["reached_r_max"] else ""),
                _f(c["L_u_fit"], 2),
                "-" if c["n_required_3d"] is None else f"{c['n_required_3d']:,}",
            ]
        )
    return _md_table(
        ["Gamma", "lambda", "N", "L_box / R_avg", "L_u / R_avg", "L_u fit", "N >= (5 L_u)^3"],
        out,
    )


def group_average_section(ctx):
    """Markdown lines of the Fig. 6 section of the 3D report."""
    ga = ctx.get("group_averages")
    if not ga:
        return []
    lams = ga["lambdas"]
    fig = ctx.get("figures", {})
    L = [
        f"## Fig. 6 in 3D: group averages at Gamma = {ga['gamma']:g}",
        "",
        "Contacts grouped by the angle theta of their normal to the loading axis, in "
        f"{ga['n_bins']} groups of equal solid angle (equal width in cos theta: an isotropic "
        "packing puts the same expected number of contacts in each; groups of equal width in "
        "theta would hold counts ~ sin theta, nearly empty near the axis). Loadings: the "
        "axisymmetric shear E = diag(-1/2, -1/2, 1) (axis e_3) and compression E = I. "
        "Amplitudes of the generalised uniform fields Delta = zeta E l, f = xi sigma h "
        "(eq. 26), fitted to the group averages separately for the normal (n) and the "
        "meridional tangential (t) components; in 3D the uniform-stress field sigma h is "
        "the minimum-norm equilibrated force field (weights kn) of the exact stress, and "
        "the local force field is the projected local-adjustment field of the lower bound.",
        "",
    ]
    for key, what in (("fig6", "amplitudes against lambda"), ("fig6_groups", "group averages")):
        if key in fig:
            L += [f"![{what}]({fig[key]})", ""]
    for name in ga["loadings"]:
        L += [f"### {name}", "", amplitudes_table(lams, ga["results"][name]), ""]
    return L


def render_report_3d(ctx):
    """The Markdown text of the 3D ``report.md`` from :func:`reproduce_3d`'s context."""
    grid = ctx["grid"]
    L = [
        "# Micromechanical bounds in 3D: effective-medium theory, bounds and exact moduli",
        "",
        f"Generated by `granbounds reproduce --dim 3` on "
        f"{datetime.now(UTC).strftime('%Y-%m-%d %H:%M UTC')}. Bonded sphere packings "
        "(granbounds.generate_packing(n, gamma, dim=3)), kn = 1, kt = lambda; moduli "
        "in units of kn / R with mean radius R = 1.",
        "",
        "## Set-up",
        "",
        f"- Grid: Gamma = {', '.join(f'{v:g}' for v in grid['gammas'])}; lambda = "
        f"{', '.join(f'{v:g}' for v in grid['lambdas'])}; N = {grid['n']:,} spheres per "
        f"packing; {grid['realisations']} realisation(s), seed {grid['seed']}; "
        f"{len(ctx['points'])} points.",
    ]
    for k, v in ctx.get("timings", {}).items():
        L.append(f"- {k}: {v:.1f} s")
    for note in ctx.get("notes", []):
        L.append(f"- {note}")
    L += [
        "",
        "## Moduli against coordination number",
        "",
        "Effective-medium theory of bonded grains (every contact follows the mean strain: "
        "Digby, Walton) is the uniform strain bound (eq. 9), an upper bound; the rigorous "
        "lower bounds come from equilibrated contact forces (uniform stress, eq. 10, as "
        "minimum-norm forces; local adjustment forces projected onto equilibrium, eq. 24).",
        "",
    ]
    if "moduli_vs_gamma" in ctx.get("figures", {}):
        L += [f"![moduli against Gamma]({ctx['figures']['moduli_vs_gamma']})", ""]
    for m in ("K", "G"):
        L += [f"### {m}", "", voigt_table(ctx["points"], m), ""]
    L += group_average_section(ctx)
    corr = ctx.get("correlations") or []
    L += ["## Correlation length L_u and the paper's N >= 27,000", ""]
    if corr:
        L += [
            "Displacement fluctuation under isotropic compression, `rho_u` over all particle "
            "pairs up to L_box / 2, `L_u = integral rho_u dr` up to its first zero (eq. 27).",
            "",
            correlation_table(corr),
            "",
            f"The paper (sec. 6.3) takes L_u = {PAPER_L_U:g} R_avg from its 2D study and, "
            "with N^(1/3) 2 R_avg = L_box and L_box / 2 >= 5 L_u, asks N >= (5 L_u / "
            f"R_avg)^3 = {PAPER_N_REQUIRED_3D:,} spheres in 3D. "
            + _n_note(corr, ctx["grid"]["n"]),
            "",
        ]
    else:
        L += ["Not measured (no lambda > 0 in the grid, or the solve failed).", ""]
    summary = ctx.get("finite_size_summary")
    if summary and summary["sizes"]:
        fs0 = ctx["finite_size"][0]
        L += [
            f"### Finite-size study at Gamma = {fs0['gamma']:g}, lambda = {fs0['lambda']:g}",
            "",
            "L_u of several packings (seeds) per N: a length the cell resolves stays put as "
            "L_box grows; one that grows with L_box is limited by the cell. Standard errors "
            "are over the realisations of one size; the trend is the least-squares fit of "
            "ln L_u against ln L_box over every realisation.",
            "",
            finite_size_table(summary),
            "",
            _fs_note(summary),
            "",
            _check_note(summary),
            "",
        ]
        if "finite_size" in ctx.get("figures", {}):
            L += [f"![finite size]({ctx['figures']['finite_size']})", ""]
    L += [
        "## Files",
        "",
        "- `results.csv`: one row per point (column `dim` = 3), every estimate of K, G and "
        "the axis shears G_pure_ab, G_simple_ab.",
        "- `results.json`: every point with its `moduli` block, `group_averages`, "
        "`correlations`, `finite_size` (every realisation) and `finite_size_summary`.",
        "- `statistics/`: the cached group averages and L_u measurements (a rerun reuses them).",
        "",
    ]
    return "\n".join(L)


def finite_size_table(summary):
    """Per size: realisations, N analysed, L_box, L_u mean +- s.e. and the N it asks for."""
    rows = []
    for z in summary["sizes"]:
        se = z["L_u_se"]
        need = (5.0 * z["L_u"]) ** 3
        rows.append(
            [
                f"{z['n']:,}",
                str(z["n_realisations"]),
                f"{z['n_particles']:.0f}",
                f"{z['L_box']:.1f}",
                f"{z['L_u']:.2f}" + ("" if se is None else f" +- {se:.2f}"),
                ", ".join(f"{v:.2f}" for v in z["values"]),
                f"{need:,.0f}",
            ]
        )
    return _md_table(
        [
            "N",
            "realisations",
            "N analysed (mean)",
            "L_box / R_avg",
            "L_u / R_avg (mean +- s.e.)",
            "L_u of each",
            "N >= (5 L_u)^3",
        ],
        rows,
    )


def _fs_note(summary):
    trend = summary.get("trend") if summary else None
    if not trend or trend.get("slope") is None:
        return "Too few sizes for a trend."
    sizes = summary["sizes"]
    s, se = trend["slope"], trend["slope_se"]
    text = (
        f"From N = {sizes[0]['n']:,} to {sizes[-1]['n']:,} spheres (L_box "
        f"{sizes[0]['L_box']:.1f} to {sizes[-1]['L_box']:.1f} R_avg, "
        f"{trend['n_points']} realisations) the least-squares slope of ln L_u against "
        f"ln L_box is {s:.2f}"
    )
    if se is None:
        return text + " (too few realisations for its standard error)."
    lo, hi = trend["slope_ci95"]
    text += f" +- {se:.2f} (s.e.; 95 % interval {lo:.2f} to {hi:.2f}): "
    if lo > 0:
        text += "L_u grows with the cell, so at these sizes it is limited by the cell"
        text += (
            " (not converged); the interval holds 1, as for a length set by the cell alone."
            if hi >= 1
            else " (not converged), though more slowly than the cell."
        )
    else:
        text += "no significant growth with the cell: consistent with a converged L_u."
    return text


def _check_note(summary):
    """The paper's N >= 27,000 against the finite-size study (largest size, trend)."""
    if not summary or not summary["sizes"]:
        return ""
    big = summary["sizes"][-1]
    L, se = big["L_u"], big["L_u_se"]
    need = (5.0 * L) ** 3
    text = f"At the largest size (N = {big['n']:,}) L_u = {L:.2f}"
    if se is not None:
        lo, hi = (5.0 * max(L - se, 0.0)) ** 3, (5.0 * (L + se)) ** 3
        text += (
            f" +- {se:.2f} R_avg asks for N >= {need:,.0f} (L_u +- s.e.: {lo:,.0f} to {hi:,.0f})"
        )
    else:
        text += f" R_avg asks for N >= {need:,.0f}"
    text += f", {'above' if need > PAPER_N_REQUIRED_3D else 'below'} the paper's 27,000"
    text += f" (its L_u = {PAPER_L_U:g} R_avg, from 2D). "
    sc = self_consistent_size(summary.get("trend"))
    trend = summary.get("trend") or {}
    margins = [z["L_box"] / (10.0 * z["L_u"]) for z in summary["sizes"]]
    if min(margins) >= 1:
        text += (
            "The rule L_box / 2 >= 5 L_u holds at every size measured (L_box / (10 L_u) from "
            f"{margins[0]:.2f} to {margins[-1]:.2f}). "
        )
    if sc["n"] is not None:
        fit = f"L_u = {trend['prefactor']:.3g} L_box^{trend['slope']:.2f}"
        text += (
            f"On the fitted {fit} (slope below 1: L_box / L_u grows with the cell) the rule "
            f"holds from L_box = {sc['L_box']:,.1f} R_avg, N = {sc['n']:,.0f} by the paper's "
            "count"
        )
        if trend.get("slope_ci95") and trend["slope_ci95"][1] >= 1:
            text += (
                " - but the slope's 95 % interval reaches 1, where no cell size meets it, so "
                "this is no more than an order of magnitude"
            )
        text += "."
    elif trend.get("slope") is not None:
        text += "The fitted slope is >= 1: no cell size meets the rule on this trend."
    return text


def _n_note(corr, n):
    ls = [c["L_u"] for c in corr if c["L_u"] is not None]
    if not ls:
        return "No L_u was measured."
    worst = max(ls)
    need = max(c["n_required_3d"] for c in corr if c["n_required_3d"] is not None)
    cut = any(c["reached_r_max"] for c in corr)
    text = (
        f"Measured here: L_u up to {worst:.2f} R_avg, i.e. N >= {need:,} by the same rule "
        f"({'above' if need > PAPER_N_REQUIRED_3D else 'at or below'} the paper's estimate)."
    )
    if cut:
        text += (
            " Some rho_u stay positive to L_box / 2: those L_u are truncated by the cell "
            "(an underestimate)."
        )
    if n < need:
        text += (
            f" These packings (N = {n:,}) are below the N this L_u asks for: their L_u is "
            "itself limited by the cell, so a finite-size study at larger N is the check."
        )
    return text


def reproduce_3d(
    out,
    grid,
    workers=None,
    scheduler=None,
    progress=None,
    fig_lambda=FIG_LAMBDA,
    correlation_lambdas=None,
    finite_size=(),
    finite_size_realisations=1,
    group_bins=GROUP_BINS,
):
    """The 3D study into ``out``: sweep, figures, tables, group averages, ``L_u``.

    ``grid`` is a :class:`granbounds.study.sweep.Grid` with ``dim = 3``.  The
    moduli-against-Gamma figure is drawn at the grid's lambda nearest ``fig_lambda``.  At
    the grid's Gamma nearest ``FS_GAMMA`` (realisation 0): the group averages
    (:func:`group_average_study`, ``group_bins`` groups of equal solid angle) of
    ``GROUP_LOADINGS`` at every lambda > 0 (Fig. 6 in 3D).  ``L_u`` is measured on every
    Gamma's packing (realisation 0) at that lambda (or at each of ``correlation_lambdas``),
    and on ``finite_size_realisations`` packings (seeds ``grid.seed``, ``grid.seed + 1``,
    ...) of each size in ``finite_size`` at the Gamma of the group averages
    (:func:`finite_size_study_3d`): ``L_u`` against the cell size, mean and standard error
    per size and the fitted trend (:func:`granbounds.analysis.stats.finite_size_summary`).
    Packings are cached in ``out/assemblies``, statistics in ``out/statistics``.

    Returns
    -------
    dict
        The report context (``points``, ``figures``, ``group_averages``,
        ``correlations``, ``finite_size``, ``finite_size_summary``, ``timings``, ...).
    """
    from ..analysis.stats import finite_size_summary
    from ..core.assembly import Assembly
    from ..errors import GranboundsError
    from ..plot import stats as pstats
    from ..plot import study as pst
    from ..progress import as_reporter
    from . import sweep as sw

    if grid.dim != 3:
        raise sw.SweepError(f"reproduce_3d needs a 3D grid, got dim = {grid.dim}")
    if int(finite_size_realisations) < 1:
        raise sw.SweepError(
            f"finite_size_realisations must be >= 1, got {finite_size_realisations}"
        )
    reporter = as_reporter(progress)
    out = Path(out)
    t0 = time.perf_counter()
    res = sw.run_sweep(
        grid, out, workers=workers, scheduler=scheduler, progress=progress, generator="packing"
    )
    timings = {
        f"sweep ({res.n_computed} points computed, {res.n_reused} reused, "
        f"{res.n_generated} packings generated, {res.backend})": res.seconds
    }
    points = res.rows
    notes = []
    figdir = out / "figures"
    figdir.mkdir(exist_ok=True)
    figures = {}
    lams = [v for v in grid.lambdas if v > 0] or list(grid.lambdas)
    lam_fig = min(lams, key=lambda v: (abs(v - fig_lambda), v))
    if lam_fig != fig_lambda:
        notes.append(f"The figures use the grid's nearest lambda = {lam_fig:g}.")
    with reporter.task("figure: moduli against Gamma"):
        axes = pst.plot_moduli_vs_gamma_pair(points, lam_fig)
        pst.save_figure(axes[0].figure, figdir / "moduli_vs_gamma")
        figures["moduli_vs_gamma"] = "figures/moduli_vs_gamma.png"
    g_fs = min(grid.gammas, key=lambda v: (abs(v - FS_GAMMA), v))

    # --- Fig. 6 in 3D ------------------------------------------------------------------
    t = time.perf_counter()
    ga_lams = [v for v in grid.lambdas if v > 0]
    ga_ctx = None
    if ga_lams:
        packing = Assembly.load(sw.find_packing(out, "packing", grid.n, g_fs, grid.seed, dim=3))
        total = len(ga_lams) * len(GROUP_LOADINGS)
        try:
            with reporter.task("group averages (Fig. 6, 3D)", total=total) as st:
                res_ga = group_average_study(
                    out,
                    packing,
                    grid.n,
                    g_fs,
                    grid.seed,
                    ga_lams,
                    n_bins=group_bins,
                    reporter=st,
                )
        except GranboundsError as exc:
            notes.append(f"group averages failed: {exc}")
        else:
            if res_ga["reused"]:
                notes.append(
                    f"group averages: {res_ga['reused']} of {total} reused from statistics/."
                )
            ga_ctx = {
                "gamma": g_fs,
                "lambdas": ga_lams,
                "n_bins": group_bins,
                "loadings": list(GROUP_LOADINGS),
                "results": {name: res_ga[name] for name in GROUP_LOADINGS},
                "reused": res_ga["reused"],
            }
            shear = res_ga[GROUP_LOADINGS[0]]
            ax = pstats.plot_amplitudes(ga_lams, shear)
            # PNG only: a PDF costs about a second each, --quick runs in seconds
            pst.save_figure(ax.figure, figdir / "fig6", formats=("png",))
            figures["fig6"] = "figures/fig6.png"
            at = min(range(len(ga_lams)), key=lambda i: (abs(ga_lams[i] - fig_lambda), i))
            # the curves of the shear; compression is in the table (its tangential
            # prediction vanishes)
            name = GROUP_LOADINGS[0]
            axes = pstats.plot_group_averages(res_ga[name][at])
            axes.ravel()[0].figure.suptitle(
                f"3D group averages, loading {name}, Gamma = {g_fs:g}, lambda = "
                f"{ga_lams[at]:g} ({res_ga[name][at].n_contacts} contacts, {group_bins} "
                "groups of equal solid angle)",
                fontsize=9,
            )
            pst.save_figure(axes.ravel()[0].figure, figdir / "fig6_groups", formats=("png",))
            figures["fig6_groups"] = "figures/fig6_groups.png"
            ga_ctx["figure_lambda"] = ga_lams[at]
    timings["group averages (Fig. 6)"] = time.perf_counter() - t

    # --- correlation lengths -------------------------------------------------------------
    t = time.perf_counter()
    corr = []
    corr_lams = [v for v in (correlation_lambdas or [lam_fig]) if v > 0]
    if corr_lams:
        with reporter.task("correlation lengths", total=len(grid.gammas) * len(corr_lams)) as st:
            for g in grid.gammas:
                path = sw.find_packing(out, "packing", grid.n, g, grid.seed, dim=3)
                packing = Assembly.load(path)
                for lam in corr_lams:
                    try:
                        c = displacement_correlation(packing, kn=1.0, kt=lam)
                    except GranboundsError as exc:
                        notes.append(f"L_u at Gamma = {g:g}, lambda = {lam:g} failed: {exc}")
                    else:
                        c.update(gamma=g, **{"lambda": lam})
                        corr.append(c)
                    st.update()
    timings["correlation lengths"] = time.perf_counter() - t
    t = time.perf_counter()
    fs, summary = [], None
    if finite_size and corr_lams:
        seeds = [grid.seed + k for k in range(int(finite_size_realisations))]
        with reporter.task(
            "finite-size study of L_u", total=len(finite_size) * len(seeds), unit="packings"
        ) as st:
            fs, reused = finite_size_study_3d(
                out, finite_size, g_fs, corr_lams[0], seeds, reporter=st, notes=notes
            )
        if reused:
            notes.append(f"finite-size study: {reused} of {len(fs)} L_u reused from statistics/.")
        summary = finite_size_summary(fs, "L_u", by="n")
        if len(summary["sizes"]) >= 2:
            ax = pst.plot_length_scaling(summary)
            pst.save_figure(ax.figure, figdir / "finite_size")
            figures["finite_size"] = "figures/finite_size.png"
    timings["finite-size study"] = time.perf_counter() - t
    timings["total"] = time.perf_counter() - t0
    ga_json = None
    if ga_ctx:
        ga_json = {
            "gamma": ga_ctx["gamma"],
            "seed": grid.seed,
            "n_bins": group_bins,
            "binning": "equal solid angle about the loading axis (equal width in cos theta)",
            **{
                name: {
                    f"{lam:g}": g.to_dict()
                    for lam, g in zip(ga_lams, ga_ctx["results"][name], strict=True)
                }
                for name in GROUP_LOADINGS
            },
        }
    extra = {
        "group_averages": ga_json,
        "correlations": corr,
        "finite_size": fs,
        "finite_size_summary": summary,
        "finite_size_check": None
        if not summary
        else {
            "paper_n_required": PAPER_N_REQUIRED_3D,
            "self_consistent": self_consistent_size(summary.get("trend")),
        },
        "seconds": timings,
    }
    sw.write_tables(points, out, grid, "packing", extra)
    ctx = {
        "grid": grid.to_dict(),
        "points": points,
        "figures": figures,
        "group_averages": ga_ctx,
        "correlations": corr,
        "finite_size": fs,
        "finite_size_summary": summary,
        "timings": timings,
        "notes": notes,
    }
    atomic_write_text(out / "report.md", render_report_3d(ctx))
    return ctx
