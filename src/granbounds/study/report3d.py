"""The 3D study's ``report.md``: effective-medium theory (Voigt) against exact and lower bounds.

:func:`reproduce_3d` runs a 3D sweep (:mod:`granbounds.study.sweep` with ``dim = 3``: jammed
sphere packings bonded to Gamma in [4, 10]), draws K and G against coordination number at
one lambda (:func:`granbounds.plot.study.plot_moduli_vs_gamma_pair`), tabulates the uniform
strain (Voigt, the effective-medium theory of bonded grains), rigorous lower and exact moduli
over Gamma and lambda, measures the displacement correlation length ``L_u`` (eq. 27) and
compares it with the paper's estimate ``N >= 27,000`` (sec. 6.3:
``N^(1/3) 2 R_avg = L_box``, ``L_box / 2 >= 5 L_u``).
"""

from __future__ import annotations

import time
from datetime import UTC, datetime
from pathlib import Path

import numpy as np

from ..core.assembly import atomic_write_text
from .report import PAPER_L_U, _f, _md_table

#: ``reproduce --dim 3 --quick``: 3 Gamma x 3 lambda at N = 1,000 (seconds on 2 cores).
QUICK_3D = {
    "gammas": (5.0, 7.0, 9.0),
    "lambdas": (0.1, 0.5, 1.0),
    "n": 1000,
    "finite_size": (500, 1000, 2000),
}
#: ``reproduce --dim 3``: Gamma 4-10 x the paper's lambdas at the paper's N >= 27,000.
FULL_3D = {
    "gammas": None,
    "lambdas": None,
    "n": 27_000,
    "finite_size": (1000, 4000, 12_000, 27_000),
}
#: the finite-size study of L_u is at the grid's Gamma nearest this
FS_GAMMA = 6.0
#: the lambda of the moduli-against-Gamma figure
FIG_LAMBDA = 0.5
#: the paper's estimate of the particles a 3D simulation needs (sec. 6.3, L_u = 6 R_avg)
PAPER_N_REQUIRED_3D = 27_000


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
    from ..analysis.moduli import particle_network
    from ..analysis.stats import correlation_length, required_particles
    from ..network.form import exact_fluctuations, unit_loadings
    from ..spatial.moduli3d import prune_floppy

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
    fs = ctx.get("finite_size") or []
    if fs:
        L += [
            f"### Finite-size study at Gamma = {fs[0]['gamma']:g}, lambda = {fs[0]['lambda']:g}",
            "",
            "L_u of one packing per N: a length the cell resolves stays put as L_box grows; "
            "one that grows with L_box is limited by the cell.",
            "",
            correlation_table(fs),
            "",
            _fs_note(fs),
            "",
        ]
        if "finite_size" in ctx.get("figures", {}):
            L += [f"![finite size]({ctx['figures']['finite_size']})", ""]
    L += [
        "## Files",
        "",
        "- `results.csv`: one row per point (column `dim` = 3), every estimate of K, G and "
        "the axis shears G_pure_ab, G_simple_ab.",
        "- `results.json`: every point with its `moduli` block and `correlations`.",
        "",
    ]
    return "\n".join(L)


def _fs_note(fs):
    ok = [c for c in fs if c["L_u"] is not None and c["L_u"] > 0]
    if len(ok) < 2:
        return "Too few lengths for a trend."
    lb = np.log([c["L_box"] for c in ok])
    lu = np.log([c["L_u"] for c in ok])
    slope = float(np.polyfit(lb, lu, 1)[0])
    trend = (
        "close to 1: L_u grows with the cell, it is limited by the cell (not converged)"
        if slope > 0.5
        else "well below 1: L_u is close to converged (noise aside)"
    )
    return (
        f"From N = {ok[0]['n_particles']:,} to {ok[-1]['n_particles']:,} spheres "
        f"(L_box {ok[0]['L_box']:.1f} to {ok[-1]['L_box']:.1f} R_avg) the least-squares slope "
        f"of ln L_u against ln L_box is {slope:.2f}, {trend}."
    )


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
):
    """The 3D study into ``out``: sweep, moduli-against-Gamma figure, tables, ``L_u``.

    ``grid`` is a :class:`granbounds.study.sweep.Grid` with ``dim = 3``.  The figure is drawn at
    the grid's lambda nearest ``fig_lambda``; ``L_u`` is measured on every Gamma's packing
    (realisation 0) at that lambda (or at each of ``correlation_lambdas``), and on packings
    of ``finite_size`` spheres at the grid's Gamma nearest ``FS_GAMMA`` (cached in
    ``out/assemblies``): ``L_u`` against the cell size.

    Returns
    -------
    dict
        The report context (``points``, ``figures``, ``correlations``, ``timings``, ...).
    """
    from ..core.assembly import Assembly
    from ..errors import GranboundsError
    from ..plot import study as pst
    from ..progress import as_reporter
    from . import sweep as sw

    if grid.dim != 3:
        raise sw.SweepError(f"reproduce_3d needs a 3D grid, got dim = {grid.dim}")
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
        notes.append(f"The figure uses the grid's nearest lambda = {lam_fig:g}.")
    with reporter.task("figure: moduli against Gamma"):
        axes = pst.plot_moduli_vs_gamma_pair(points, lam_fig)
        pst.save_figure(axes[0].figure, figdir / "moduli_vs_gamma")
        figures["moduli_vs_gamma"] = "figures/moduli_vs_gamma.png"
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
    fs = []
    if finite_size and corr_lams:
        g_fs = min(grid.gammas, key=lambda v: (abs(v - FS_GAMMA), v))
        lam = corr_lams[0]
        with reporter.task("finite-size study of L_u", total=len(finite_size), unit="N") as st:
            for n in finite_size:
                try:
                    a, _ = sw.cached_assembly(out, n, g_fs, grid.seed, "packing", dim=3)
                    c = displacement_correlation(a, kn=1.0, kt=lam)
                except GranboundsError as exc:
                    notes.append(f"finite-size study: N = {n} failed: {exc}")
                else:
                    c.update(gamma=g_fs, n=n, **{"lambda": lam})
                    fs.append(c)
                st.update()
        if len(fs) >= 2:
            ax = pst.plot_finite_size([{**c, "L_phi": None} for c in fs])
            pst.save_figure(ax.figure, figdir / "finite_size")
            figures["finite_size"] = "figures/finite_size.png"
    timings["finite-size study"] = time.perf_counter() - t
    timings["total"] = time.perf_counter() - t0
    extra = {"correlations": corr, "finite_size": fs, "seconds": timings}
    sw.write_tables(points, out, grid, "packing", extra)
    ctx = {
        "grid": grid.to_dict(),
        "points": points,
        "figures": figures,
        "correlations": corr,
        "finite_size": fs,
        "timings": timings,
        "notes": notes,
    }
    atomic_write_text(out / "report.md", render_report_3d(ctx))
    return ctx
