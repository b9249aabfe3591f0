"""Markdown tables of a study's report, 2D and 3D.

Every table is built from plain numbers (the sweep's point records, the statistics' dicts),
so the report can be rebuilt from ``results.json`` alone.
"""

from __future__ import annotations

import numpy as np

from .findings import PAPER_L_U
from .statistics3d import PAPER_N_REQUIRED_3D, self_consistent_size


def _md_table(header, rows):
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for r in rows:
        lines.append("| " + " | ".join(str(c).replace("|", "/") for c in r) + " |")
    return "\n".join(lines)


def _f(v, digits):
    return "-" if v is None else f"{v:.{digits}f}"


def findings_table(rows):
    """The findings as a Markdown table."""
    return _md_table(
        ["Finding", "Stated (paper)", "Measured", "Agrees", "Explanation"],
        [[r["finding"], r["stated"], r["measured"], r["agrees"], r["explanation"]] for r in rows],
    )


def moduli_table(points, modulus):
    """Gamma rows x lambda columns: ``exact [local_lower, local_upper]`` (realisation means)."""
    gammas = sorted({float(p["gamma_target"]) for p in points})
    lambdas = sorted({float(p["lambda"]) for p in points})
    cells = {}
    for p in points:
        key = (float(p["gamma_target"]), float(p["lambda"]))
        cells.setdefault(key, []).append(p["moduli"][modulus])
    rows = []
    for gam in gammas:
        row = [f"{gam:g}"]
        for lam in lambdas:
            es = cells.get((gam, lam))
            if not es:
                row.append("-")
                continue

            def mean(name, es=es):
                v = [e[name] for e in es if e[name] is not None]
                return float(np.mean(v)) if v else None

            lo, ex, hi = mean("local_lower"), mean("exact_strain"), mean("local_upper")
            row.append(f"{ex:.4f} [{'-' if lo is None else f'{lo:.4f}'}, {hi:.4f}]")
        rows.append(row)
    return _md_table(["Gamma \\ lambda"] + [f"{v:g}" for v in lambdas], rows)


def amplitudes_table(lambdas, group_averages):
    """zeta and xi (eq. 26) of the exact and local fields per lambda."""
    rows = []
    for lam, ga in zip(lambdas, group_averages, strict=True):
        d = ga if isinstance(ga, dict) else ga.to_dict()
        row = [f"{lam:g}"]
        for amp in ("zeta", "xi"):
            for kind in ("exact", "local"):
                for c in ("n", "t"):
                    v = d[amp][kind][c]
                    row.append("-" if v is None else f"{v:.3f}")
        rows.append(row)
    head = ["lambda"] + [
        f"{a}_{c} {k}" for a in ("zeta", "xi") for k in ("exact", "local") for c in ("n", "t")
    ]
    return _md_table(head, rows)


def finite_size_table(rows):
    return _md_table(
        [
            "N (analysed)",
            "L_box / R_avg",
            "L_u / R_avg",
            "L_phi / R_avg",
            "L_box / L_u",
            "L_box / L_phi",
        ],
        [
            [
                r["n_particles"],
                _f(r["L_box"], 1),
                _f(r["L_u"], 2),
                _f(r["L_phi"], 2),
                _f(r.get("L_box_over_L_u"), 1),
                _f(r.get("L_box_over_L_phi"), 1),
            ]
            for r in rows
        ],
    )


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


def finite_size_summary_table(summary):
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
