"""Figures of the Gamma x lambda study (Fig. 5 of the paper and the gap of the local bounds).

The functions take the point records of a sweep (:func:`granbounds.study.sweep.collect`, or the
``"points"`` of ``results.json``): dicts with ``gamma_target``, ``lambda`` and the ``moduli``
block of :meth:`granbounds.analysis.moduli.Analysis.to_json`.  Realisations of one ``(Gamma,
lambda)``
are averaged.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

LABELS = {"K": "bulk modulus $K / k_n$", "G": "shear modulus $G / k_n$"}


def _table(points, modulus):
    """gamma -> (lambdas, {estimate: mean values}) over realisations."""
    by = {}
    for p in points:
        est = p["moduli"][modulus]
        key = (float(p["gamma_target"]), float(p["lambda"]))
        by.setdefault(key, []).append(est)
    out = {}
    for g in sorted({k[0] for k in by}):
        lams = sorted(k[1] for k in by if k[0] == g)
        values = {}
        for name in by[(g, lams[0])][0]:
            col = []
            for lam in lams:
                vs = [e[name] for e in by[(g, lam)] if e[name] is not None]
                col.append(np.mean(vs) if vs else np.nan)
            values[name] = np.asarray(col)
        out[g] = (np.asarray(lams), values)
    return out


def gammas_of(points):
    return sorted({float(p["gamma_target"]) for p in points})


def plot_bounds_panel(points, gamma, modulus="K", ax=None):
    """One panel of Fig. 5: a modulus against lambda at one Gamma.

    Uniform strain and uniform stress bounds (eqs. 9, 10) as thin lines, the local
    adjustment bounds (eqs. 21, 24) as thick grey lines, the exact modulus as triangles.
    """
    if ax is None:
        _, ax = plt.subplots(figsize=(3.2, 2.6))
    lams, v = _table(points, modulus)[float(gamma)]
    ax.plot(lams, v["uniform_strain"], "k-", lw=0.8, label="uniform strain / stress")
    ax.plot(lams, v["uniform_stress"], "k-", lw=0.8)
    ax.plot(lams, v["local_upper"], "-", color="0.6", lw=3.0, label="local adjustment")
    ax.plot(lams, v["local_lower"], "-", color="0.6", lw=3.0)
    ax.plot(lams, v["exact_strain"], "k^", ms=4, mfc="none", label="exact")
    ax.set_title(f"$\\Gamma$ = {gamma:g}", fontsize=9)
    ax.set_xlabel("$\\lambda = k_t/k_n$")
    ax.set_ylabel(LABELS.get(modulus, modulus))
    ax.set_xlim(0, max(1.0, float(lams.max())) * 1.02)
    ax.set_ylim(bottom=0)
    return ax


def plot_bounds(points, modulus="K", axes=None, ncols=3):
    """Fig. 5: one panel per Gamma (a grid of ``ncols`` columns); returns the Axes array."""
    gammas = gammas_of(points)
    if axes is None:
        nrows = -(-len(gammas) // ncols)
        ncols = min(ncols, len(gammas))
        fig, axes = plt.subplots(
            nrows, ncols, figsize=(3.0 * ncols, 2.5 * nrows), squeeze=False, sharex=True
        )
        fig.suptitle(f"{modulus}: bounds and exact modulus (Fig. 5)", fontsize=10)
    flat = np.asarray(axes).ravel()
    for ax, g in zip(flat, gammas, strict=False):
        plot_bounds_panel(points, g, modulus, ax=ax)
    for ax in flat[len(gammas) :]:
        ax.set_visible(False)
    fig = flat[0].figure
    handles, labels = flat[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=3, fontsize=7, frameon=False)
    fig.tight_layout(rect=(0, 0.06, 1, 1))
    return np.asarray(axes)


def relative_gaps(points, modulus, lower="local_lower", upper="local_upper"):
    """gamma -> (lambdas, ``(upper - lower) / exact_strain``) averaged over realisations."""
    out = {}
    for g, (lams, v) in _table(points, modulus).items():
        out[g] = (lams, (v[upper] - v[lower]) / v["exact_strain"])
    return out


def plot_local_gap(points, ax=None, moduli=("K", "G"), uniform=False):
    """Relative gap ``(local_upper - local_lower) / exact`` against Gamma, one line per lambda.

    K solid, G dashed; with ``uniform=True`` the uniform bounds' gap is drawn too (dotted).
    """
    if ax is None:
        _, ax = plt.subplots(figsize=(4.5, 3.4))
    styles = {"K": "-o", "G": "--s", "G_pure": ":^", "G_simple": "-.v"}
    lams_all = sorted({float(p["lambda"]) for p in points})
    cmap = plt.get_cmap("viridis")
    colour = {lam: cmap(i / max(len(lams_all) - 1, 1)) for i, lam in enumerate(lams_all)}
    for m in moduli:
        pairs = [("local_lower", "local_upper", styles.get(m, "-"), 1.2)]
        if uniform:
            pairs.append(("uniform_stress", "uniform_strain", ":", 0.8))
        for lo, hi, style, lw in pairs:
            gaps = relative_gaps(points, m, lo, hi)
            gammas = sorted(gaps)
            for lam in lams_all:
                ys = []
                for g in gammas:
                    lams, gap = gaps[g]
                    hit = np.flatnonzero(np.isclose(lams, lam))
                    ys.append(gap[hit[0]] if len(hit) else np.nan)
                ends = lam in (lams_all[0], lams_all[-1])
                if lo == "local_lower":
                    label = f"{m} local, $\\lambda$={lam:g}" if ends else None
                else:
                    label = f"{m} uniform, $\\lambda$={lam:g}" if ends else None
                ax.plot(gammas, ys, style, color=colour[lam], lw=lw, ms=3, label=label)
    ax.set_yscale("log")
    ax.set_xlabel("coordination number $\\Gamma$")
    ax.set_ylabel("(upper - lower bound) / exact")
    ax.set_title(", ".join(moduli), fontsize=9)
    ax.legend(fontsize=6)
    ax.figure.tight_layout()
    return ax


#: estimates of :func:`plot_moduli_vs_gamma`: (estimate, style, label)
AGAINST_GAMMA = (
    ("uniform_strain", "k-", "effective-medium theory (uniform strain, Voigt)"),
    ("exact_strain", "ko", "exact"),
    ("local_lower", "-s", "local adjustment lower bound"),
    ("uniform_stress", "--v", "uniform stress lower bound"),
)


def moduli_against_gamma(points, lam, modulus="K"):
    """gammas, {estimate: values} of one modulus at stiffness ratio ``lam`` (realisation means).

    Gammas without a point at ``lam`` are left out.
    """
    gammas, values = [], {}
    for g, (lams, v) in sorted(_table(points, modulus).items()):
        hit = np.flatnonzero(np.isclose(lams, lam))
        if not len(hit):
            continue
        gammas.append(g)
        for name, col in v.items():
            values.setdefault(name, []).append(col[hit[0]])
    return np.asarray(gammas), {k: np.asarray(v) for k, v in values.items()}


def plot_moduli_vs_gamma(points, lam, modulus="K", ax=None):
    """A modulus against coordination number Gamma at one stiffness ratio ``lam``.

    What rock physics calls effective-medium theory for bonded grains (Digby, Walton:
    every contact follows the mean strain) is the uniform strain bound (eq. 9), drawn as a
    line; below it the exact modulus (circles) and the rigorous lower bounds of the uniform
    stress (eq. 10) and local adjustment (eq. 24) fields.  Four lines.

    Parameters
    ----------
    points : list of dict
        Point records of a sweep (2D or 3D).
    lam : float
        Stiffness ratio ``kt / kn`` of the curve.
    modulus : str
        ``"K"`` or ``"G"`` (or any loading of the records).
    ax : matplotlib Axes, optional

    Returns
    -------
    matplotlib Axes
    """
    if ax is None:
        _, ax = plt.subplots(figsize=(4.2, 3.2))
    gammas, v = moduli_against_gamma(points, lam, modulus)
    if not len(gammas):
        raise ValueError(f"no point at lambda = {lam:g}")
    for name, style, label in AGAINST_GAMMA:
        ys = v.get(name)
        if ys is None:
            ys = np.full(len(gammas), np.nan)
        if name == "exact_strain":  # on top, larger: the bounds' markers lie close to it
            kw = {"mfc": "none", "ms": 8, "mew": 1.2, "zorder": 3}
        else:
            kw = {"ms": 4}
        ax.plot(gammas, ys, style, lw=1.2, label=label, **kw)
    ax.set_xlabel("coordination number $\\Gamma$")
    ax.set_ylabel(LABELS.get(modulus, modulus))
    ax.set_title(f"{modulus} at $\\lambda = k_t/k_n$ = {lam:g}", fontsize=9)
    ax.set_ylim(bottom=0)
    ax.legend(fontsize=6)
    return ax


def plot_moduli_vs_gamma_pair(points, lam, moduli=("K", "G"), axes=None):
    """:func:`plot_moduli_vs_gamma` for K and G side by side; returns the Axes array."""
    if axes is None:
        fig, axes = plt.subplots(1, len(moduli), figsize=(4.0 * len(moduli), 3.2))
    axes = np.atleast_1d(axes)
    for ax, m in zip(axes, moduli, strict=True):
        plot_moduli_vs_gamma(points, lam, m, ax=ax)
    axes[0].figure.tight_layout()
    return axes


def save_figure(fig, stem, formats=("png", "pdf"), dpi=150):
    """Write ``fig`` to ``stem.png`` and ``stem.pdf``; returns the paths."""
    stem = Path(stem)
    paths = []
    for fmt in formats:
        path = stem.with_suffix("." + fmt)
        fig.savefig(path, dpi=dpi, metadata={"CreationDate": None} if fmt == "pdf" else None)
        paths.append(path)
    plt.close(fig)
    return paths


def plot_finite_size(rows, ax=None):
    """Correlation lengths ``L_u``, ``L_phi`` (units of R_avg) against the cell size L_box.

    ``rows`` are those of :func:`granbounds.analysis.stats.finite_size_study`; the dotted line is
    ``L_box / 2``, the largest distance a periodic cell can resolve.
    """
    if ax is None:
        _, ax = plt.subplots(figsize=(4.2, 3.2))
    rows = sorted(rows, key=lambda r: r["L_box"])
    lb = np.array([r["L_box"] for r in rows], float)
    for key, style, label in (("L_u", "o-", "$L_u$"), ("L_phi", "s--", "$L_\\phi$")):
        ys = np.array([np.nan if r[key] is None else r[key] for r in rows], float)
        ax.plot(lb, ys, style, label=label)
    return _length_axes(ax, lb)


def plot_length_scaling(summary, ax=None, label="$L_u$"):
    """A correlation length against the cell size over several realisations per size.

    ``summary`` is :func:`granbounds.analysis.stats.finite_size_summary`: each realisation
    (small grey dots), the mean of each size with its standard error (error bars), the
    fitted power law ``A L_box^s`` (line, slope and its standard error in the legend) and
    ``L_box / 2``, the largest distance a periodic cell resolves (dotted).
    """
    if ax is None:
        _, ax = plt.subplots(figsize=(4.4, 3.4))
    key = summary["key"]
    sizes = summary["sizes"]
    lb = np.array([s["L_box"] for s in sizes], float)
    mean = np.array([s[key] for s in sizes], float)
    se = np.array([np.nan if s[f"{key}_se"] is None else s[f"{key}_se"] for s in sizes])
    for s in sizes:
        ax.plot([s["L_box"]] * len(s["values"]), s["values"], ".", color="0.6", ms=4)
    ax.errorbar(
        lb,
        mean,
        yerr=np.nan_to_num(se),
        fmt="o",
        color="C0",
        capsize=3,
        label=f"{label}: mean $\\pm$ s.e.",
    )
    trend = summary.get("trend")
    if trend and trend.get("slope") is not None:
        xs = np.geomspace(lb.min(), lb.max(), 50)
        err = "" if trend["slope_se"] is None else f" $\\pm$ {trend['slope_se']:.2f}"
        ax.plot(
            xs,
            trend["prefactor"] * xs ** trend["slope"],
            "-",
            color="C0",
            lw=1,
            label=f"fit, slope {trend['slope']:.2f}{err}",
        )
    return _length_axes(ax, lb)


def _length_axes(ax, lb):
    """Log axes of a correlation length against the cell size, with ``L_box / 2`` dotted."""
    ax.plot(lb, lb / 2, "k:", lw=0.8, label="$L_{box}/2$")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("$L_{box} / R_{avg}$")
    ax.set_ylabel("correlation length / $R_{avg}$")
    ax.legend(fontsize=7)
    ax.figure.tight_layout()
    return ax
