"""Fig. 3 of the paper: moduli against the couple stiffness k_omega, bounded from both sides."""

from __future__ import annotations

import math

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

COLOURS = {"K": "tab:blue", "G": "tab:red"}


def plot_rotation(table, limits, ax=None, moduli=("K", "G")):
    """K and G (exact, local-adjustment and uniform bounds from both sides) against
    ``k_omega / (kn R_avg^2)``, log scale.

    Parameters
    ----------
    table : list of dict
        Rows with ``k_omega_scaled`` and ``<modulus>_<estimate>`` columns (the six estimates
        of :data:`granbounds.ESTIMATES`), as written by ``granbounds rotation``.
    limits : dict
        ``{"free_rotation": {"K": .., "G": ..}, "non_rotating": {"K": .., "G": ..}}``: the
        ``k_omega = 0`` and non-rotating values, drawn as horizontal lines.
    ax : matplotlib Axes, optional

    Returns
    -------
    matplotlib Axes
    """
    if ax is None:
        _, ax = plt.subplots(figsize=(6.5, 4.8))
    k = [row["k_omega_scaled"] for row in table]
    for name in moduli:
        c = COLOURS.get(name, None)

        def col(est, name=name):
            # a refused estimate (None, e.g. the lower bounds at kt = 0) is left out
            return [
                math.nan if row[f"{name}_{est}"] is None else row[f"{name}_{est}"] for row in table
            ]

        ax.plot(k, col("exact_strain"), "o-", color=c, ms=3, label=f"{name} exact")
        ax.fill_between(k, col("local_lower"), col("local_upper"), color=c, alpha=0.15, lw=0)
        ax.plot(k, col("local_upper"), "--", color=c, label=f"{name} local-adjustment bounds")
        ax.plot(k, col("local_lower"), "--", color=c)
        ax.plot(k, col("uniform_strain"), ":", color=c, label=f"{name} uniform bounds")
        ax.plot(k, col("uniform_stress"), ":", color=c)
        if name in limits.get("free_rotation", {}):
            ax.axhline(limits["free_rotation"][name], color=c, lw=0.8, ls="-.", alpha=0.7)
        if name in limits.get("non_rotating", {}):
            ax.axhline(limits["non_rotating"][name], color=c, lw=0.8, ls="-", alpha=0.7)
    ax.set_xscale("log")
    ax.set_ylim(bottom=0)
    ax.set_xlabel(r"$k_\omega / (k_n R_{avg}^2)$")
    ax.set_ylabel("modulus / $k_n$")
    ax.set_title(
        "Effect of the couple stiffness (thin lines: $k_\\omega=0$ and non-rotating)", fontsize=9
    )
    ax.legend(fontsize=7, loc="best")
    return ax


def plot_bracket(table, ax=None, moduli=("K", "G")):
    """Relative widths of the two-sided brackets against ``k_omega / (kn R_avg^2)``:
    ``(local_upper - local_lower) / exact`` (solid) and the uniform one (dotted), log-log.

    Parameters
    ----------
    table : list of dict
        Rows with ``<modulus>_bracket`` and ``<modulus>_uniform_bracket`` columns
        (:func:`granbounds.analysis.rotation.fig3_row`).
    ax : matplotlib Axes, optional

    Returns
    -------
    matplotlib Axes
    """
    if ax is None:
        _, ax = plt.subplots(figsize=(5.5, 3.8))
    k = [row["k_omega_scaled"] for row in table]
    for name in moduli:
        c = COLOURS.get(name, None)
        ax.plot(
            k,
            [r[f"{name}_bracket"] for r in table],
            "o-",
            ms=3,
            color=c,
            label=f"{name} local adjustment",
        )
        ax.plot(
            k, [r[f"{name}_uniform_bracket"] for r in table], ":", color=c, label=f"{name} uniform"
        )
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel(r"$k_\omega / (k_n R_{avg}^2)$")
    ax.set_ylabel("(upper - lower) / exact")
    ax.set_title("Width of the two-sided bracket with rotation", fontsize=9)
    ax.legend(fontsize=7, loc="best")
    return ax
