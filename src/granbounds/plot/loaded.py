"""Figures of the studies of packings under load (:mod:`granbounds.study.loaded`)."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from .study import save_figure  # noqa: E402

MARKERS = {"harmonic": "o", "hertz": "s"}


def _positive(x, y):
    x, y = np.asarray(x, float), np.asarray(y, float)
    ok = y > 0
    return x[ok], y[ok]


def plot_jamming(rows, directory):
    """K, G against p with and without the prestress, and G/K against dz, per dimension.

    Returns
    -------
    list of Path
        The PNG files written in ``directory``.
    """
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    dims = sorted({r["dim"] for r in rows})
    fig, axes = plt.subplots(1, len(dims), figsize=(5.5 * len(dims), 4.5), squeeze=False)
    for ax, dim in zip(axes[0], dims, strict=True):
        for law in sorted({r["law"] for r in rows}):
            sel = [r for r in rows if r["dim"] == dim and r["law"] == law]
            p = [r["pressure"] for r in sel]
            m = MARKERS.get(law, "^")
            for name, colour in (("K", "C0"), ("G", "C3")):
                ax.loglog(*_positive(p, [r[name] for r in sel]), m, color=colour,
                          label=f"{name} {law}")  # fmt: skip
                ax.loglog(*_positive(p, [r[name + "0"] for r in sel]), m, color=colour,
                          mfc="none", alpha=0.6, label=f"{name} {law}, no prestress")  # fmt: skip
        negative = sum(r["G"] <= 0 for r in rows if r["dim"] == dim)
        ax.set_xlabel("reduced pressure p / P0")
        ax.set_ylabel("modulus / P0")
        note = f"; {negative} with G <= 0 not shown" if negative else ""
        ax.set_title(f"{dim}D: filled with prestress, open without{note}", fontsize=10)
        ax.legend(fontsize=7)
    fig.tight_layout()
    paths = save_figure(fig, directory / "moduli", formats=("png",))
    fig, axes = plt.subplots(1, len(dims), figsize=(5.5 * len(dims), 4.5), squeeze=False)
    for ax, dim in zip(axes[0], dims, strict=True):
        sel = [r for r in rows if r["dim"] == dim]
        for law in sorted({r["law"] for r in sel}):
            s = [r for r in sel if r["law"] == law]
            dz = [r["dz"] for r in s]
            ax.loglog(*_positive(dz, [r["G"] / r["K"] for r in s]), MARKERS.get(law, "^"),
                      label=f"{law}, with prestress")  # fmt: skip
            ax.loglog(*_positive(dz, [r["G0"] / r["K0"] for r in s]), MARKERS.get(law, "^"),
                      mfc="none", label=f"{law}, no prestress")  # fmt: skip
        good = [r["dz"] for r in sel if r["dz"] > 0]
        if good:
            x = np.geomspace(min(good), max(good), 20)
            ref = np.median([r["G0"] / r["K0"] / r["dz"] for r in sel if r["dz"] > 0])
            ax.loglog(x, ref * x, "k--", lw=0.8, label="slope 1")
        ax.set_xlabel("excess coordination dz = z - 2d")
        ax.set_ylabel("G / K")
        ax.set_title(f"{dim}D")
        ax.legend(fontsize=7)
    fig.tight_layout()
    return paths + save_figure(fig, directory / "ratio_dz", formats=("png",))


def plot_glass_beads(rows, directory):
    """K and G (GPa) against p (MPa) with the certified brackets and Walton/Digby's lines;
    wave speeds beside.

    Returns
    -------
    list of Path
    """
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    p = np.array([r["pressure"] for r in rows]) / 1e6
    order = np.argsort(p)
    fig, (ax, av) = plt.subplots(1, 2, figsize=(11, 4.5))
    for name, colour in (("K", "C0"), ("G", "C3")):
        v = np.array([r[name] for r in rows]) / 1e9
        lo = v - np.array([r[name + "_lower"] for r in rows]) / 1e9
        hi = np.array([r[name + "_upper"] for r in rows]) / 1e9 - v
        ax.errorbar(p, v, yerr=[lo, hi], fmt="o", color=colour, label=f"{name} exact "
                    "(certified bracket)")  # fmt: skip
        emt = np.array([r[name + "_emt"] for r in rows]) / 1e9
        ax.plot(p[order], emt[order], "-", color=colour, label=f"{name} Walton/Digby")
    g_smooth = np.array([r["G_emt_frictionless"] for r in rows]) / 1e9
    ax.plot(p[order], g_smooth[order], ":", color="C3", label="G Walton (frictionless)")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("confining pressure (MPa)")
    ax.set_ylabel("modulus (GPa)")
    ax.set_title("glass beads: exact against effective-medium theory")
    ax.legend(fontsize=7)
    for name, colour in (("Vp", "C0"), ("Vs", "C3")):
        v = np.array([np.nan if r[name] is None else r[name] for r in rows], float)
        av.plot(p, v, "o", color=colour, label=f"{name} exact")
        e = np.array([r[name + "_emt"] for r in rows], float)
        av.plot(p[order], e[order], "-", color=colour, label=f"{name} EMT")
    av.set_xscale("log")
    av.set_yscale("log")
    av.set_xlabel("confining pressure (MPa)")
    av.set_ylabel("wave speed (m/s)")
    av.legend(fontsize=7)
    fig.tight_layout()
    return save_figure(fig, directory / "moduli_speeds", formats=("png",))
