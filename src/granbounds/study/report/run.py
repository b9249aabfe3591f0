"""The whole study into one directory: sweep, figures, statistics, ``results.*`` and ``report.md``.

:func:`reproduce` is one run for both dimensions; its steps share a :class:`Study` (the
directory, the grid, the reporter, and what the steps found: figures, timings, notes) and
depend on the grid's dimension where the study does:

==================  =========================================  ===============================
step                2D (the paper, sec. 6)                     3D
==================  =========================================  ===============================
sweep               :func:`granbounds.study.sweep.run_sweep`   the same, sphere packings
moduli figures      Fig. 5 (K, G) and the local bracket        K, G against Gamma (Voigt)
group averages      Fig. 6: G_pure at Gamma ~ 5, every lambda  Fig. 6 in 3D: axial shear and
                                                               compression, cached
correlations        Fig. 7: L_u, L_phi at lambda ~ 0.5         L_u of every Gamma's packing
finite size         L_u, L_phi at several N                    L_u at several N and seeds
rotation            Fig. 3 at Gamma ~ 4, lambda ~ 1            (none)
==================  =========================================  ===============================

Only the sweep and the 3D statistics are resumable (points and statistics are cached in the
directory); the 2D statistics are recomputed on every run (seconds to a minute).
"""

from __future__ import annotations

import importlib
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .document import write_report
from .findings import findings
from .rotation import ROTATION_GAMMA, ROTATION_LAMBDA, rotation_study
from .statistics3d import (
    FS_GAMMA,
    GROUP_BINS,
    GROUP_LOADINGS,
    PAPER_N_REQUIRED_3D,
    displacement_correlation,
    finite_size_study_3d,
    group_average_study,
    self_consistent_size,
)

#: ``reproduce --quick``: 3 Gamma x 3 lambda at N = 2,000 (about a minute on 2 cores).
QUICK = {
    "gammas": (4.0, 5.0, 6.0),
    "lambdas": (0.05, 0.5, 1.0),
    "n": 2000,
    "finite_size": (1000, 2000),
    "rotation_points": 5,
}
#: ``reproduce``: the paper's grid at N = 50,000, finite-size study up to N = 50,000.
FULL = {
    "gammas": None,  # granbounds.study.sweep.PAPER_GAMMAS
    "lambdas": None,  # granbounds.study.sweep.PAPER_LAMBDAS
    "n": 50_000,
    "finite_size": (5_000, 12_500, 25_000, 50_000),
    "rotation_points": 9,
}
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
#: Fig. 6 is at Gamma = 5 in shear, Fig. 7 at Gamma = 5, lambda = 0.5 in compression; the
#: 3D moduli figure at lambda = 0.5.
FIG_GAMMA = 5.0
FIG_LAMBDA = 0.5
SHEAR = "G_pure"
COMPRESSION = "K"


def _nearest(values, target):
    return min(values, key=lambda v: (abs(v - target), v))


@dataclass
class Study:
    """What the steps of one :func:`reproduce` share and find."""

    out: Path
    grid: object
    reporter: object
    generator: str
    points: list
    timings: dict
    t0: float
    notes: list = field(default_factory=list)
    figures: dict = field(default_factory=dict)
    ctx: dict = field(default_factory=dict)  # the report's sections
    extra: dict = field(default_factory=dict)  # results.json beyond the points
    stage: object = None  # the last stage of the 2D study, open until report.md is written

    @property
    def figdir(self):
        return self.out / "figures"

    def save(self, figure, name, formats=None):
        from ...plot import study as pst

        if formats is None:
            pst.save_figure(figure, self.figdir / name)
        else:
            pst.save_figure(figure, self.figdir / name, formats=formats)
        self.figures[name] = f"figures/{name}.png"


def reproduce(
    out,
    grid,
    finite_size=(),
    workers=None,
    scheduler=None,
    progress=None,
    generator="auto",
    title=None,
    rotation_points=9,
    fig_lambda=FIG_LAMBDA,
    correlation_lambdas=None,
    finite_size_realisations=1,
    group_bins=GROUP_BINS,
):
    """The whole study into ``out`` (module docstring), in the grid's dimension.

    Parameters
    ----------
    out : str or path-like
    grid : Grid
        :class:`granbounds.study.sweep.Grid` (its ``dim`` chooses the study).
    finite_size : tuple of int
        Cell sizes (particles) of the finite-size study.
    workers, scheduler, progress, generator
        As for :func:`granbounds.study.sweep.run_sweep` (3D always uses packings).
    title : str, optional
        Of the 2D report.
    rotation_points : int
        2D: couple stiffnesses of Fig. 3 (0: skipped).
    fig_lambda : float
        3D: the lambda of the moduli figure (the grid's nearest).
    correlation_lambdas : list of float, optional
        3D: where ``L_u`` is measured on every Gamma's packing (default ``fig_lambda``).
    finite_size_realisations : int
        3D: packings (seeds) per size of the finite-size study.
    group_bins : int
        3D: groups of equal solid angle of the group averages.

    Returns
    -------
    dict
        The report context (see :func:`granbounds.study.report.document.render_report`)
        plus ``"results"``: the document written to ``results.json`` (2D).
    """
    from .. import sweep as sw

    if grid.dim == 3 and int(finite_size_realisations) < 1:
        raise sw.SweepError(
            f"finite_size_realisations must be >= 1, got {finite_size_realisations}"
        )
    study = _sweep(out, grid, workers, scheduler, progress, generator)
    if grid.dim == 2:
        _moduli_figures_2d(study)
        packing, lams = _statistics_2d(study, finite_size)
        if rotation_points and lams:
            _rotation(study, lams, rotation_points)
        return _write_2d(study, title)
    lam_fig = _moduli_figure_3d(study, fig_lambda)
    _group_averages_3d(study, fig_lambda, group_bins)
    corr_lams = [v for v in (correlation_lambdas or [lam_fig]) if v > 0]
    _correlations_3d(study, corr_lams)
    _finite_size_3d(study, finite_size, corr_lams, finite_size_realisations)
    return _write_3d(study)


def _sweep(out, grid, workers, scheduler, progress, generator):
    """Step 1: the sweep (resumable), and the :class:`Study` of what follows."""
    from ...progress import as_reporter
    from .. import sweep as sw

    out = Path(out)
    t0 = time.perf_counter()
    if grid.dim == 3:
        generator = "packing"
    res = sw.run_sweep(
        grid, out, workers=workers, scheduler=scheduler, progress=progress, generator=generator
    )
    timings = {
        f"sweep ({res.n_computed} points computed, {res.n_reused} reused, "
        f"{res.n_generated} packings generated, {res.backend})": res.seconds
    }
    study = Study(
        out=out,
        grid=grid,
        reporter=as_reporter(progress),
        generator=res.generator,
        points=res.rows,
        timings=timings,
        t0=t0,
    )
    study.figdir.mkdir(exist_ok=True)
    return study


# --- 2D ---------------------------------------------------------------------------------------


def _moduli_figures_2d(study):
    """Fig. 5 (K, G) and the relative width of the local bracket against Gamma."""
    from ...plot import study as pst

    with study.reporter.task("figures: Fig. 5 and the local bracket"):
        for m in ("K", "G"):
            axes = pst.plot_bounds(study.points, m)
            study.save(axes.ravel()[0].figure, f"fig5_{m}")
        fig, axes = pst.plt.subplots(1, 2, figsize=(9.0, 3.6), sharey=True)
        for ax, m in zip(axes, ("K", "G"), strict=True):
            pst.plot_local_gap(study.points, ax=ax, moduli=(m,), uniform=True)
        study.save(fig, "local_gap")


def _statistics_2d(study, finite_size):
    """Fig. 6 (group averages in shear), Fig. 7 (correlations in compression) and the
    finite-size study, at the grid's Gamma nearest 5; their figures."""
    from ...core.assembly import Assembly
    from .. import sweep as sw

    grid, ctx, notes = study.grid, study.ctx, study.notes
    t = time.perf_counter()
    g5 = _nearest(grid.gammas, FIG_GAMMA)
    lams = [v for v in grid.lambdas if v > 0]
    lam5 = _nearest(lams, FIG_LAMBDA) if lams else None
    if g5 != FIG_GAMMA or (lam5 is not None and lam5 != FIG_LAMBDA):
        notes.append(
            f"Figs. 6 and 7 use the grid's nearest Gamma = {g5:g} and lambda = {lam5} "
            f"(the paper: Gamma = {FIG_GAMMA:g}, lambda = {FIG_LAMBDA:g})."
        )
    packing = Assembly.load(sw.find_packing(study.out, study.generator, grid.n, g5, grid.seed))
    try:
        stats = importlib.import_module("granbounds.analysis.stats")
    except ImportError as exc:
        stats = None
        notes.append(f"granbounds.analysis.stats is not available ({exc}): no Figs. 6, 7.")
    gas, corr, fs = [], None, None
    if stats is not None and lams:
        gas = _group_averages_2d(study, stats, packing, lams, g5)
        corr = _correlations_2d(study, stats, packing, g5, lam5)
        fs = _finite_size_2d(study, stats, finite_size, g5, lam5)
    study.timings["statistics (group averages, correlations, finite size)"] = (
        time.perf_counter() - t
    )
    _statistics_figures_2d(study, stats, lams, gas, corr, fs)
    corr_d = ctx.get("correlation")
    study.extra.update(
        {
            "group_averages": (
                {f"{lam:g}": ga.to_dict() for lam, ga in zip(lams, gas, strict=True)}
                if gas
                else None
            ),
            "group_averages_at": {"gamma": g5, "loading": SHEAR} if gas else None,
            "correlations": corr_d,
            "correlations_at": (
                {"gamma": g5, "lambda": lam5, "loading": COMPRESSION} if corr_d else None
            ),
            "finite_size": fs,
        }
    )
    for key in ("L_u", "L_phi", "L_box", "R_avg"):
        study.extra[key] = None if corr_d is None else corr_d.get(key)
    return packing, lams


def _group_averages_2d(study, stats, packing, lams, g5):
    from ...errors import GranboundsError

    try:
        with study.reporter.task("group averages (Fig. 6)", total=len(lams), unit="lambdas") as st:
            gas = []
            for lam in lams:
                gas.append(stats.group_averages(packing.with_stiffness(kn=1.0, kt=lam), SHEAR))
                st.update()
        study.ctx["amplitudes"] = (lams, gas, g5)
        return gas
    except GranboundsError as exc:
        study.notes.append(f"group averages failed: {exc}")
        return []


def _correlations_2d(study, stats, packing, g5, lam5):
    from ...errors import GranboundsError

    try:
        with study.reporter.task("correlations (Fig. 7)"):
            corr = stats.correlations(packing.with_stiffness(kn=1.0, kt=lam5), COMPRESSION)
        study.ctx["correlation"] = corr.to_dict()
        study.ctx["correlation_at"] = (g5, lam5)
        return corr
    except GranboundsError as exc:
        study.notes.append(f"correlations failed: {exc}")
        return None


def _finite_size_2d(study, stats, finite_size, g5, lam5):
    from ...errors import GranboundsError
    from .. import sweep as sw

    grid, notes = study.grid, study.notes
    fs_assemblies = []
    task = study.reporter.task("finite-size study: packings", total=len(finite_size), unit="N")
    for n in finite_size:
        task.set_status(f"N = {n}")
        try:
            a, _ = sw.cached_assembly(study.out, n, g5, grid.seed, study.generator)
        except GranboundsError as exc:
            notes.append(f"finite-size study: no packing of N = {n}: {exc}")
            continue
        finally:
            task.update()
        fs_assemblies.append(a.with_stiffness(kn=1.0, kt=lam5))
    task.close()
    if not fs_assemblies:
        return None
    try:
        with study.reporter.task(f"finite-size study: {len(fs_assemblies)} correlation runs"):
            fs = stats.finite_size_study(fs_assemblies, COMPRESSION)
        study.ctx["finite_size"] = fs
        return fs
    except GranboundsError as exc:
        notes.append(f"finite-size study failed: {exc}")
        return None


def _statistics_figures_2d(study, stats, lams, gas, corr, fs):
    from ...plot import study as pst

    try:
        plot_stats = importlib.import_module("granbounds.plot.stats")
    except ImportError:
        plot_stats = None
    study.stage = study.reporter.task("figures: Figs. 6, 7, finite size; report.md")
    if plot_stats is not None:
        if gas:
            study.save(plot_stats.plot_amplitudes(lams, gas).figure, "fig6")
        if corr is not None:
            axes = plot_stats.plot_correlations(corr)
            study.save(np.asarray(axes).ravel()[0].figure, "fig7")
    elif stats is not None:
        study.notes.append("granbounds.plot.stats is not available: Figs. 6 and 7 not drawn.")
    if fs:
        study.save(pst.plot_finite_size(fs).figure, "finite_size")


def _rotation(study, lams, rotation_points):
    """Fig. 3: the rotation study of the packing at Gamma ~ 4, lambda ~ 1."""
    from ...core.assembly import Assembly
    from ...errors import GranboundsError
    from ...plot.rotation import plot_bracket, plot_rotation
    from .. import sweep as sw

    grid = study.grid
    t = time.perf_counter()
    g4 = _nearest(grid.gammas, ROTATION_GAMMA)
    lam1 = _nearest(lams, ROTATION_LAMBDA)
    path = sw.packing_path(study.out, study.generator, grid.n, g4, grid.seed)
    rot_asm = Assembly.load(path)
    try:
        rot = rotation_study(rot_asm.with_stiffness(kn=1.0, kt=lam1), rotation_points)
        rot.update(gamma=g4, **{"lambda": lam1})
        study.ctx["rotation"] = rot
        study.save(plot_rotation(rot["table"], rot["limits"]).figure, "fig3")
        study.save(plot_bracket(rot["table"]).figure, "fig3_bracket")
    except GranboundsError as exc:
        study.notes.append(f"Fig. 3 (rotation) failed: {exc}")
    study.timings["rotation (Fig. 3)"] = time.perf_counter() - t


def _write_2d(study, title):
    """``results.*`` and ``report.md`` of the 2D study."""
    from .. import sweep as sw

    grid, gen = study.grid, study.generator
    rows = findings(
        study.points, study.ctx.get("correlation"), study.ctx.get("finite_size"), grid.n
    )
    study.extra["findings"] = rows
    study.extra["rotation"] = study.ctx.get("rotation")
    study.timings["total"] = time.perf_counter() - study.t0
    study.extra["seconds"] = study.timings
    sw.write_tables(study.points, study.out, grid, gen, study.extra)
    ctx = {
        "dim": 2,
        "title": title or "Micromechanical bounds for granular materials: the study",
        "grid": grid.to_dict(),
        "generator": gen,
        "packing_available": sw.packing_generator("auto") == "packing",
        "points": study.points,
        "findings": rows,
        "figures": study.figures,
        "timings": study.timings,
        "notes": study.notes,
        **study.ctx,
    }
    write_report(study.out / "report.md", ctx)
    if study.stage is not None:
        study.stage.close()
    ctx["results"] = sw.results_document(study.points, grid, gen, study.extra)
    return ctx


# --- 3D ---------------------------------------------------------------------------------------


def _moduli_figure_3d(study, fig_lambda):
    """K and G against Gamma at the grid's lambda nearest ``fig_lambda``; that lambda."""
    from ...plot import study as pst

    grid = study.grid
    lams = [v for v in grid.lambdas if v > 0] or list(grid.lambdas)
    lam_fig = _nearest(lams, fig_lambda)
    if lam_fig != fig_lambda:
        study.notes.append(f"The figures use the grid's nearest lambda = {lam_fig:g}.")
    with study.reporter.task("figure: moduli against Gamma"):
        axes = pst.plot_moduli_vs_gamma_pair(study.points, lam_fig)
        study.save(axes[0].figure, "moduli_vs_gamma")
    return lam_fig


def _group_averages_3d(study, fig_lambda, group_bins):
    """Fig. 6 in 3D: the group averages of ``GROUP_LOADINGS`` at every lambda > 0 on the
    packing at Gamma ~ ``FS_GAMMA`` (cached in ``statistics/``)."""
    from ...core.assembly import Assembly
    from ...errors import GranboundsError
    from .. import sweep as sw

    grid = study.grid
    t = time.perf_counter()
    g_fs = _nearest(grid.gammas, FS_GAMMA)
    ga_lams = [v for v in grid.lambdas if v > 0]
    study.ctx["group_averages"] = None
    if ga_lams:
        path = sw.find_packing(study.out, "packing", grid.n, g_fs, grid.seed, dim=3)
        packing = Assembly.load(path)
        total = len(ga_lams) * len(GROUP_LOADINGS)
        try:
            with study.reporter.task("group averages (Fig. 6, 3D)", total=total) as st:
                res = group_average_study(
                    study.out, packing, grid.n, g_fs, grid.seed, ga_lams, n_bins=group_bins,
                    reporter=st,
                )  # fmt: skip
        except GranboundsError as exc:
            study.notes.append(f"group averages failed: {exc}")
        else:
            _group_figures_3d(study, res, ga_lams, g_fs, fig_lambda, group_bins, total)
    study.timings["group averages (Fig. 6)"] = time.perf_counter() - t


def _group_figures_3d(study, res, ga_lams, g_fs, fig_lambda, group_bins, total):
    from ...plot import stats as pstats

    if res["reused"]:
        study.notes.append(f"group averages: {res['reused']} of {total} reused from statistics/.")
    ga = {
        "gamma": g_fs,
        "lambdas": ga_lams,
        "n_bins": group_bins,
        "loadings": list(GROUP_LOADINGS),
        "results": {name: res[name] for name in GROUP_LOADINGS},
        "reused": res["reused"],
    }
    shear = res[GROUP_LOADINGS[0]]
    # PNG only: a PDF costs about a second each, --quick runs in seconds
    study.save(pstats.plot_amplitudes(ga_lams, shear).figure, "fig6", formats=("png",))
    at = min(range(len(ga_lams)), key=lambda i: (abs(ga_lams[i] - fig_lambda), i))
    # the curves of the shear; compression is in the table (its tangential prediction
    # vanishes)
    name = GROUP_LOADINGS[0]
    axes = pstats.plot_group_averages(res[name][at])
    axes.ravel()[0].figure.suptitle(
        f"3D group averages, loading {name}, Gamma = {g_fs:g}, lambda = "
        f"{ga_lams[at]:g} ({res[name][at].n_contacts} contacts, {group_bins} "
        "groups of equal solid angle)",
        fontsize=9,
    )
    study.save(axes.ravel()[0].figure, "fig6_groups", formats=("png",))
    ga["figure_lambda"] = ga_lams[at]
    study.ctx["group_averages"] = ga


def _correlations_3d(study, corr_lams):
    """``L_u`` of every Gamma's packing (realisation 0) at each of ``corr_lams``."""
    from ...core.assembly import Assembly
    from ...errors import GranboundsError
    from .. import sweep as sw

    grid = study.grid
    t = time.perf_counter()
    corr = []
    if corr_lams:
        total = len(grid.gammas) * len(corr_lams)
        with study.reporter.task("correlation lengths", total=total) as st:
            for g in grid.gammas:
                path = sw.find_packing(study.out, "packing", grid.n, g, grid.seed, dim=3)
                packing = Assembly.load(path)
                for lam in corr_lams:
                    try:
                        c = displacement_correlation(packing, kn=1.0, kt=lam)
                    except GranboundsError as exc:
                        study.notes.append(f"L_u at Gamma = {g:g}, lambda = {lam:g} failed: {exc}")
                    else:
                        c.update(gamma=g, **{"lambda": lam})
                        corr.append(c)
                    st.update()
    study.ctx["correlations"] = corr
    study.timings["correlation lengths"] = time.perf_counter() - t


def _finite_size_3d(study, finite_size, corr_lams, realisations):
    """``L_u`` at every size and seed at Gamma ~ ``FS_GAMMA`` (cached), and its trend."""
    from ...analysis.stats import finite_size_summary
    from ...plot import study as pst

    grid = study.grid
    t = time.perf_counter()
    fs, summary = [], None
    if finite_size and corr_lams:
        g_fs = _nearest(grid.gammas, FS_GAMMA)
        seeds = [grid.seed + k for k in range(int(realisations))]
        total = len(finite_size) * len(seeds)
        with study.reporter.task("finite-size study of L_u", total=total, unit="packings") as st:
            fs, reused = finite_size_study_3d(
                study.out, finite_size, g_fs, corr_lams[0], seeds, reporter=st,
                notes=study.notes,
            )  # fmt: skip
        if reused:
            study.notes.append(
                f"finite-size study: {reused} of {len(fs)} L_u reused from statistics/."
            )
        summary = finite_size_summary(fs, "L_u", by="n")
        if len(summary["sizes"]) >= 2:
            study.save(pst.plot_length_scaling(summary).figure, "finite_size")
    study.ctx["finite_size"] = fs
    study.ctx["finite_size_summary"] = summary
    study.timings["finite-size study"] = time.perf_counter() - t


def _write_3d(study):
    """``results.*`` and ``report.md`` of the 3D study."""
    from .. import sweep as sw

    grid, ctx = study.grid, study.ctx
    study.timings["total"] = time.perf_counter() - study.t0
    ga, ga_json = ctx.get("group_averages"), None
    if ga:
        ga_json = {
            "gamma": ga["gamma"],
            "seed": grid.seed,
            "n_bins": ga["n_bins"],
            "binning": "equal solid angle about the loading axis (equal width in cos theta)",
            **{
                name: {
                    f"{lam:g}": g.to_dict()
                    for lam, g in zip(ga["lambdas"], ga["results"][name], strict=True)
                }
                for name in GROUP_LOADINGS
            },
        }
    summary = ctx.get("finite_size_summary")
    extra = {
        "group_averages": ga_json,
        "correlations": ctx["correlations"],
        "finite_size": ctx["finite_size"],
        "finite_size_summary": summary,
        "finite_size_check": None
        if not summary
        else {
            "paper_n_required": PAPER_N_REQUIRED_3D,
            "self_consistent": self_consistent_size(summary.get("trend")),
        },
        "seconds": study.timings,
    }
    sw.write_tables(study.points, study.out, grid, "packing", extra)
    out = {
        "dim": 3,
        "grid": grid.to_dict(),
        "points": study.points,
        "figures": study.figures,
        "group_averages": ga,
        "correlations": ctx["correlations"],
        "finite_size": ctx["finite_size"],
        "finite_size_summary": summary,
        "timings": study.timings,
        "notes": study.notes,
    }
    write_report(study.out / "report.md", out)
    return out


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
    """:func:`reproduce` of a 3D grid (``grid.dim == 3``; the 3D options)."""
    from .. import sweep as sw

    if grid.dim != 3:
        raise sw.SweepError(f"reproduce_3d needs a 3D grid, got dim = {grid.dim}")
    return reproduce(
        out, grid, finite_size=finite_size, workers=workers, scheduler=scheduler,
        progress=progress, fig_lambda=fig_lambda, correlation_lambdas=correlation_lambdas,
        finite_size_realisations=finite_size_realisations, group_bins=group_bins,
    )  # fmt: skip
