"""Figures of the field statistics: group averages (sec. 6.2, Fig. 6) and correlations (Fig. 7).

Each function takes the axes to draw on (``ax=None`` / ``axes=None``: a new figure) and
returns them; nothing is shown or saved here.
"""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

#: (bins key prefix, uniform-field key, label, symbol of the amplitude)
_QUANTITIES = {
    "Delta_n": ("Delta_n", "El_n", r"$\Delta_n$", "zeta", "n"),
    "Delta_t": ("Delta_t", "El_t", r"$\Delta_t$", "zeta", "t"),
    "f_n": ("f_n", "sigma_h_n", r"$f_n$", "xi", "n"),
    "f_t": ("f_t", "sigma_h_t", r"$f_t$", "xi", "t"),
}
_GREEK = {"zeta": r"\zeta", "xi": r"\xi"}


def _draw_group(ga, ax, quantity):
    prefix, uniform, label, amp, comp = _QUANTITIES[quantity]
    deg = np.degrees(ga.theta)
    u = ga.bins[uniform]
    three = getattr(ga, "dim", 2) == 3
    if three and uniform.startswith("sigma_h"):
        what = "uniform stress (minimum-norm equilibrated)"
    else:
        what = "uniform (eq. 9/10)"
    ax.plot(deg, u, color="0.6", lw=1, marker="." if three else None, label=what)
    styles = {"exact": ("C0", "o", "-"), "local": ("C3", "s", "--")}
    for kind, (color, marker, ls) in styles.items():
        obs = ga.bins[f"{prefix}_{kind}"]
        a = getattr(ga, amp)[kind][comp]
        ax.plot(
            deg,
            obs,
            marker,
            color=color,
            ms=4,
            mfc="none" if kind == "local" else color,
            label=f"{kind}",
        )
        if a is not None:
            ax.plot(
                deg,
                a * u,
                ls,
                color=color,
                lw=1.2,
                label=rf"eq. 26, ${_GREEK[amp]}_{comp}={a:.3f}$",
            )
    ax.axhline(0.0, color="k", lw=0.5)
    if getattr(ga, "dim", 2) == 3:
        ax.set_xlim(0, 90)
        ax.set_xticks([0, 30, 60, 90])
        ax.set_xlabel(r"angle $\theta$ of the normal to the loading axis (degrees)")
    else:
        ax.set_xlim(0, 180)
        ax.set_xticks([0, 45, 90, 135, 180])
        ax.set_xlabel(r"contact normal orientation $\theta$ (degrees)")
    ax.set_ylabel(f"group average of {label}")
    ax.legend(fontsize=7, loc="best")
    return ax


def plot_group_averages(ga, ax=None, quantity=None):
    """Group averages against the normal orientation, exact vs local adjustment (sec. 6.2).

    Markers: group averages of the exact (filled) and local-adjustment (open) fields; lines:
    the generalised uniform fields of eq. (26), the fitted amplitude times the uniform field's
    group average; grey: the uniform field itself.  A 3D ``ga`` is drawn against the angle
    to its loading axis, 0 to 90 degrees, at the centres of its groups of equal solid
    angle (the tangential component is the meridional one; the local force field is the
    projected local-adjustment field of the 3D lower bound).

    Parameters
    ----------
    ga : GroupAverages
    ax : Axes or sequence of four Axes, optional
        None: a new 2x2 figure with ``Delta_n``, ``Delta_t``, ``f_n``, ``f_t``.  A single
        Axes draws ``quantity`` only.
    quantity : {"Delta_n", "Delta_t", "f_n", "f_t"}, optional
        What to draw on a single Axes (default ``"Delta_n"``).

    Returns
    -------
    Axes or array of four Axes
    """
    if ax is None:
        fig, axes = plt.subplots(2, 2, figsize=(10, 7.5), constrained_layout=True)
        dim = getattr(ga, "dim", 2)
        fig.suptitle(
            f"group averages, loading {ga.loading} ({ga.n_contacts} contacts"
            + (", 3D, groups of equal solid angle)" if dim == 3 else ")")
        )
        for a, q in zip(axes.ravel(), _QUANTITIES, strict=True):
            _draw_group(ga, a, q)
        return axes
    if isinstance(ax, (list, tuple, np.ndarray)):
        axes = np.asarray(ax, dtype=object).ravel()
        for a, q in zip(axes, _QUANTITIES, strict=True):
            _draw_group(ga, a, q)
        return ax
    return _draw_group(ga, ax, quantity or "Delta_n")


def plot_amplitudes(lambdas, group_averages, ax=None):
    """Amplitudes of eq. (26) against the stiffness ratio (the paper's Fig. 6).

    ``zeta_n``, ``zeta_t``, ``xi_n``, ``xi_t`` of the exact fields (filled markers, solid)
    and of the local-adjustment fields (open markers, dashed).

    Parameters
    ----------
    lambdas : sequence of float
        Stiffness ratios ``kt/kn``, one per entry of ``group_averages``.
    group_averages : sequence of GroupAverages
    ax : Axes, optional

    Returns
    -------
    Axes
    """
    lam = np.asarray(lambdas, float)
    if len(lam) != len(group_averages):
        raise ValueError(f"{len(lam)} stiffness ratios for {len(group_averages)} group averages")
    if ax is None:
        _, ax = plt.subplots(figsize=(6.5, 4.8), constrained_layout=True)
    order = np.argsort(lam)
    series = [
        ("zeta", "n", "C0", "o"),
        ("zeta", "t", "C1", "s"),
        ("xi", "n", "C2", "^"),
        ("xi", "t", "C3", "D"),
    ]
    for amp, comp, color, marker in series:
        for kind, ls in (("exact", "-"), ("local", "--")):
            y = np.array(
                [
                    np.nan if getattr(g, amp)[kind][comp] is None else getattr(g, amp)[kind][comp]
                    for g in group_averages
                ]
            )[order]
            ax.plot(
                lam[order],
                y,
                ls,
                marker=marker,
                color=color,
                mfc=color if kind == "exact" else "none",
                label=rf"${_GREEK[amp]}_{comp}$ {kind}",
            )
    ax.axhline(1.0, color="0.6", lw=0.8)
    ax.set_xlabel(r"stiffness ratio $\lambda = k_t / k_n$")
    ax.set_ylabel("amplitude (eq. 26)")
    loadings = sorted({g.loading for g in group_averages})
    ax.set_title(
        f"generalised uniform strain and stress, loading {', '.join(loadings)}", fontsize=9
    )
    ax.legend(fontsize=7, ncol=2)
    return ax


def plot_correlations(corr, axes=None):
    """Correlation functions of ``u`` and ``phi`` and their logarithms (the paper's Fig. 7).

    Left: ``rho`` against ``r / R_avg``; right: ``ln rho`` with the exponential fits (lines
    over their fit windows, dotted beyond) and the correlation lengths in the legend.

    Parameters
    ----------
    corr : Correlations
    axes : sequence of two Axes, optional

    Returns
    -------
    array of two Axes
    """
    if axes is None:
        _, axes = plt.subplots(1, 2, figsize=(11, 4.5), constrained_layout=True)
    ax_rho, ax_log = axes[0], axes[1]
    data = [
        ("u", corr.r_u, corr.rho_u, corr.length_u, "C0", "o"),
        (r"\phi", corr.r_phi, corr.rho_phi, corr.length_phi, "C3", "s"),
    ]
    for name, r, rho, length, color, marker in data:
        ok = np.isfinite(r) & np.isfinite(rho)
        if not ok.any():  # the fluctuation vanishes (uniform field exact): nothing to draw
            continue
        L = length["L"]
        value = "?" if L is None else f"{L:.1f}"
        ax_rho.plot(
            r[ok],
            rho[ok],
            marker,
            color=color,
            ms=3.5,
            ls="-",
            lw=0.8,
            label=rf"$\rho_{{{name}}}$, $L_{{{name}}}={value}\,R_{{avg}}$",
        )
        pos = ok & (rho > 0)
        ax_log.plot(
            r[pos],
            np.log(rho[pos]),
            marker,
            color=color,
            ms=3.5,
            ls="none",
            label=rf"$\ln\rho_{{{name}}}$",
        )
        if length["L_fit"] is not None:
            lo, hi = length["fit_range"]
            xs = np.linspace(0, r[ok].max(), 200)
            ys = np.log(length["A_fit"]) - xs / length["L_fit"]
            inside = (xs >= lo) & (xs <= hi)
            ax_log.plot(xs, ys, ":", color=color, lw=0.8)
            ax_log.plot(
                xs[inside],
                ys[inside],
                "-",
                color=color,
                lw=1.5,
                label=rf"fit, decay length {length['L_fit']:.1f}$\,R_{{avg}}$",
            )
    ax_rho.axhline(0.0, color="k", lw=0.5)
    ax_rho.set_xlabel(r"$r / R_{avg}$")
    ax_rho.set_ylabel(r"$\rho$")
    ax_rho.set_title(
        f"loading {corr.loading}, N = {corr.n_particles}, "
        rf"$L_{{box}} = {corr.L_box:.0f}\,R_{{avg}}$",
        fontsize=9,
    )
    ax_rho.legend(fontsize=8)
    ax_log.set_xlabel(r"$r / R_{avg}$")
    ax_log.set_ylabel(r"$\ln \rho$")
    ax_log.set_ylim(bottom=max(ax_log.get_ylim()[0], -5.0))
    ax_log.legend(fontsize=8)
    return axes
