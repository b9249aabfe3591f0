"""Figures of the certified bounds (:mod:`~granbounds.analysis.bounds`): gap, rings, iterations."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

_LOADINGS = ("K", "G_pure", "G_simple", "G")
_COLOURS = {"K": "C0", "G_pure": "C1", "G_simple": "C2", "G": "C3"}


def _axes(ax):
    if ax is None:
        _, ax = plt.subplots(figsize=(5.0, 3.6), layout="constrained")
    return ax


def _moduli(result):
    return result.moduli if hasattr(result, "moduli") else result["moduli"]


def _history(result):
    return result.history if hasattr(result, "history") else result["history"]


def plot_gap_vs_rings(result, ax=None, loadings=_LOADINGS):
    """Relative gap ``(local_upper_k - local_lower_k) / local_lower_k`` against ``k`` rings.

    ``k = 1`` is the paper's local adjustment (eqs. 21, 24); the optimally scaled local fields
    and the certified gap are drawn as horizontal lines for comparison.

    Parameters
    ----------
    result : CertifiedBounds or its ``to_json()`` dict
    ax : matplotlib Axes, optional
    loadings : tuple of str
    """
    ax = _axes(ax)
    moduli = _moduli(result)
    for name in loadings:
        m = moduli[name]
        ks = sorted(int(k[len("local_upper_k") :]) for k in m if k.startswith("local_upper_k"))
        gaps = [
            (m[f"local_upper_k{k}"] - m[f"local_lower_k{k}"]) / m[f"local_lower_k{k}"] for k in ks
        ]
        colour = _COLOURS.get(name)
        ax.plot(ks, gaps, "o-", color=colour, label=name)
        scaled = (m["local_upper_scaled"] - m["local_lower_scaled"]) / m["local_lower_scaled"]
        ax.axhline(scaled, color=colour, ls=":", lw=1)
        ax.set_xticks(ks)
    ax.plot([], [], "k:", lw=1, label="scaled local (k = 1)")
    ax.set_yscale("log")
    ax.set_xlabel("rings k of the neighbourhood adjustment")
    ax.set_ylabel("gap of the local bounds (eq. 7 vs 8)")
    ax.set_title("Neighbourhood local adjustment")
    ax.legend(fontsize=8)
    return ax


def plot_gap_vs_iteration(result, ax=None, loadings=_LOADINGS):
    """Certified relative gap of the strain-controlled moduli against the CG iteration.

    Iteration 0 is the local adjustment field; the target gap is drawn dashed.

    Parameters
    ----------
    result : CertifiedBounds or its ``to_json()`` dict
    ax : matplotlib Axes, optional
    loadings : tuple of str
    """
    ax = _axes(ax)
    history = _history(result)
    for name in loadings:
        gaps = [rec[name]["gap"] for rec in history]
        ax.plot(range(len(gaps)), gaps, "-", color=_COLOURS.get(name), label=name)
    target = result.gap_target if hasattr(result, "gap_target") else result.get("gap_target")
    if target is not None and target > 0 and target != float("inf"):
        ax.axhline(target, color="k", ls="--", lw=1, label=f"target {target:g}")
    ax.set_yscale("log")
    ax.set_xlabel("block CG iteration")
    ax.set_ylabel("certified relative gap")
    ax.set_title("Certified gap (particles vs polygons)")
    ax.legend(fontsize=8)
    return ax
