"""The study's ``report.md``: the paper's stated findings against what was measured.

:func:`findings` turns the sweep points (and the correlation results, when there are any)
into rows ``{finding, stated, measured, agrees, explanation}``, each computed from the data
with its criterion spelled out; :func:`render_report` writes the Markdown document with the
figures, the moduli tables, the group averages and the finite-size study.
"""

from __future__ import annotations

import importlib
import math
from datetime import UTC, datetime

import numpy as np

from ..core.files import atomic_write_text

#: The paper's numbers (sec. 6.3).
PAPER_L_U = 6.0
PAPER_L_PHI = 29.0
PAPER_L_BOX = 425.0
PAPER_N = 50_000
PAPER_N_REQUIRED_2D = 900
#: A correlation length "agrees" within this factor of the paper's value.
LENGTH_FACTOR = 1.5
#: "Narrowly bracket": the median relative width of the local-adjustment bracket is below this.
NARROW_GAP = 0.25
#: "Far tighter": the median ratio of local to uniform bracket widths is below this.
FAR_TIGHTER = 0.5


def gaps(points, modulus):
    """Per point: Gamma, lambda, the relative widths of both brackets, and bracketing.

    ``local = (local_upper - local_lower) / exact``, ``uniform = (uniform_strain -
    uniform_stress) / exact`` with ``exact = exact_strain``; ``brackets`` is true when
    ``local_lower <= exact_stress`` and ``exact_strain <= local_upper`` (eqs. 7, 8).
    """
    rows = []
    for p in points:
        m = p["moduli"][modulus]
        if m["local_lower"] is None or m["uniform_stress"] is None:
            continue  # lambda = 0: no lower bound (infinite compliance)
        ex = m["exact_strain"]
        rows.append(
            {
                "gamma": float(p["gamma_target"]),
                "lambda": float(p["lambda"]),
                "local": (m["local_upper"] - m["local_lower"]) / ex,
                "uniform": (m["uniform_strain"] - m["uniform_stress"]) / ex,
                "brackets": m["local_lower"] <= m["exact_stress"] * (1 + 1e-9)
                and m["exact_strain"] <= m["local_upper"] * (1 + 1e-9),
            }
        )
    return rows


def _improvement_by_gamma(rows):
    """gamma -> mean over lambda of ``uniform - local`` (bracket width removed, relative)."""
    by = {}
    for r in rows:
        by.setdefault(r["gamma"], []).append(r["uniform"] - r["local"])
    return {g: float(np.mean(v)) for g, v in sorted(by.items())}


def _ratio_by_gamma(rows):
    """gamma -> mean over lambda of ``local / uniform`` (ratio of the bracket widths)."""
    by = {}
    for r in rows:
        if r["uniform"] > 0:
            by.setdefault(r["gamma"], []).append(r["local"] / r["uniform"])
    return {g: float(np.mean(v)) for g, v in sorted(by.items())}


def _row(finding, stated, measured, agrees, explanation):
    return {
        "finding": finding,
        "stated": stated,
        "measured": measured,
        "agrees": agrees,
        "explanation": explanation,
    }


def _pct(x):
    return f"{100 * x:.1f}%"


def findings(points, correlation=None, finite_size=None, n=None):
    """The paper's findings (secs. 6.1-6.3, 7), each measured from the data.

    Parameters
    ----------
    points : list of dict
        Sweep records (``gamma_target``, ``lambda``, ``moduli``).
    correlation : dict, optional
        :meth:`granbounds.analysis.stats.Correlations.to_dict` (lengths in units of ``R_avg``).
    finite_size : list of dict, optional
        :func:`granbounds.analysis.stats.finite_size_study` rows.
    n : int, optional
        Particles per packing of the sweep.

    Returns
    -------
    list of dict
        ``finding``, ``stated``, ``measured``, ``agrees`` (``"yes"``, ``"no"`` or ``"not
        measured"``) and ``explanation`` (the criterion and the numbers behind it).
    """
    out = []
    g = {m: gaps(points, m) for m in ("K", "G")}

    # 1. the bounds narrowly bracket the moduli
    if g["K"] and g["G"]:
        all_rows = g["K"] + g["G"]
        n_ok = sum(r["brackets"] for r in all_rows)
        med = {m: float(np.median([r["local"] for r in g[m]])) for m in g}
        worst = {m: max(g[m], key=lambda r: r["local"]) for m in g}
        ok = n_ok == len(all_rows) and max(med.values()) <= NARROW_GAP
        out.append(
            _row(
                "The bounds narrowly bracket the moduli",
                "local adjustment bounds tightly bracket the exact K and G (Fig. 5, sec. 7)",
                f"bracketed at {n_ok}/{len(all_rows)} (point, modulus) pairs; median local "
                f"bracket width {_pct(med['K'])} (K), {_pct(med['G'])} (G) of the modulus",
                "yes" if ok else "no",
                f"criterion: every point bracketed and median width <= {_pct(NARROW_GAP)}. "
                f"Widest: K {_pct(worst['K']['local'])} at Gamma={worst['K']['gamma']:g}, "
                f"lambda={worst['K']['lambda']:g}; G {_pct(worst['G']['local'])} at "
                f"Gamma={worst['G']['gamma']:g}, lambda={worst['G']['lambda']:g} (the bracket "
                "widens as lambda -> 0, where the lower bounds go to zero).",
            )
        )
        # 2. local adjustment far tighter than uniform
        ratio = {
            m: float(np.median([r["local"] / r["uniform"] for r in g[m] if r["uniform"] > 0]))
            for m in g
        }
        ok = max(ratio.values()) <= FAR_TIGHTER
        out.append(
            _row(
                "Local adjustment bounds are far tighter than the uniform bounds",
                "much tighter than the uniform strain and stress bounds (sec. 6.1)",
                f"median ratio of bracket widths local/uniform: {ratio['K']:.2f} (K), "
                f"{ratio['G']:.2f} (G)",
                "yes" if ok else "no",
                f"criterion: median ratio <= {FAR_TIGHTER:g} for both K and G.",
            )
        )
        rat = {m: _ratio_by_gamma(g[m]) for m in g}
        imp = {m: _improvement_by_gamma(g[m]) for m in g}
        gam = sorted(rat["K"])
        if len(gam) >= 2:
            lo, hi = gam[0], gam[-1]
            # 3. especially at low Gamma (same measure as 2: the ratio of bracket widths)
            ok = rat["K"][lo] < rat["K"][hi] and rat["G"][lo] < rat["G"][hi]
            out.append(
                _row(
                    "... especially at low coordination numbers",
                    "the tightening is strongest for low Gamma (sec. 6.1)",
                    f"ratio of bracket widths local/uniform (mean over lambda): K "
                    f"{rat['K'][lo]:.2f} at Gamma={lo:g} vs {rat['K'][hi]:.2f} at "
                    f"Gamma={hi:g}; G {rat['G'][lo]:.2f} vs {rat['G'][hi]:.2f}",
                    "yes" if ok else "no",
                    "criterion: a smaller ratio at the lowest Gamma than at the highest, for "
                    "both K and G. For reference, the bracket width removed (uniform - local, "
                    f"relative): K {_pct(imp['K'][lo])} vs {_pct(imp['K'][hi])}, G "
                    f"{_pct(imp['G'][lo])} vs {_pct(imp['G'][hi])}.",
                )
            )
            # 4. and in shear at high Gamma
            ok = rat["G"][hi] < rat["K"][hi]
            out.append(
                _row(
                    "... and in shear at high coordination numbers",
                    "at high Gamma the tightening is strong in shear (sec. 6.1)",
                    f"at Gamma={hi:g}: ratio local/uniform {rat['G'][hi]:.2f} for G vs "
                    f"{rat['K'][hi]:.2f} for K",
                    "yes" if ok else "no",
                    "criterion: at the highest Gamma a smaller ratio for G than for K. For "
                    f"reference, the width removed: G {_pct(imp['G'][hi])}, K "
                    f"{_pct(imp['K'][hi])}.",
                )
            )
        else:
            for f in (
                "... especially at low coordination numbers",
                "... and in shear at high coordination numbers",
            ):
                out.append(_row(f, "see sec. 6.1", "one Gamma only", "not measured", ""))
    else:
        out.append(
            _row(
                "The bounds narrowly bracket the moduli",
                "sec. 6.1",
                "no point with a lower bound",
                "not measured",
                "every lambda was 0 (no finite contact compliance, eq. 8)",
            )
        )

    # 5.-8. correlation lengths (sec. 6.3), in units of R_avg
    if correlation is None:
        for f in ("L_u ~ 6 R_avg", "L_phi ~ 29 R_avg", "L_phi > L_u"):
            out.append(_row(f, "sec. 6.3", "-", "not measured", "no correlation results"))
        return out
    L_u, L_phi, L_box = correlation.get("L_u"), correlation.get("L_phi"), correlation["L_box"]
    n_corr = correlation.get("n_particles")
    box_note = (
        f" The cell is L_box = {L_box:.0f} R_avg wide ({n_corr} particles; the paper's "
        f"{PAPER_L_BOX:g} R_avg at N = {PAPER_N:,}); rho is integrated to its first zero "
        "crossing, so a length near L_box/2 is cut by the cell."
    )
    trend = _finite_size_trend(finite_size)
    for name, value, stated in (("L_u", L_u, PAPER_L_U), ("L_phi", L_phi, PAPER_L_PHI)):
        if value is None:
            out.append(
                _row(
                    f"{name} ~ {stated:g} R_avg",
                    f"{name} = {stated:g} R_avg",
                    "undefined",
                    "not measured",
                    "rho never became small enough to integrate",
                )
            )
            continue
        ok = stated / LENGTH_FACTOR <= value <= stated * LENGTH_FACTOR
        out.append(
            _row(
                f"{name} ~ {stated:g} R_avg",
                f"{name} = {stated:g} R_avg (Gamma = 5, lambda = 0.5, compression)",
                f"{name} = {value:.2f} R_avg",
                "yes" if ok else "no",
                f"criterion: within a factor {LENGTH_FACTOR:g} of {stated:g}."
                + box_note
                + trend.get(name, ""),
            )
        )
    if L_u is not None and L_phi is not None:
        out.append(
            _row(
                "L_phi > L_u",
                "L_phi > L_u: force potentials correlate further (force chains, sec. 7)",
                f"L_phi / L_u = {L_phi / L_u:.2f}",
                "yes" if L_phi > L_u else "no",
                "criterion: ratio > 1.",
            )
        )
    expect = PAPER_L_BOX * math.sqrt(n_corr / PAPER_N) if n_corr else None
    if expect:
        ok = abs(L_box / expect - 1) <= 0.1
        out.append(
            _row(
                "L_box ~ 425 R_avg at N = 50,000",
                "L_box = 425 R_avg (N = 50,000)",
                f"L_box = {L_box:.1f} R_avg at N = {n_corr}",
                "yes" if ok else "no",
                f"criterion: within 10% of 425 sqrt(N/50,000) = {expect:.1f} (same solid "
                "fraction and size distribution as the paper).",
            )
        )
    req = (correlation.get("n_required") or {}).get("2d")
    if req:
        ok = req <= 2 * PAPER_N_REQUIRED_2D
        out.append(
            _row(
                "N >= 900 disks suffice in 2D",
                "L_box/2 >= 5 L_u needs N >= 900 in 2D (sec. 6.3)",
                f"(5 L_u / R_avg)^2 = {req} disks",
                "yes" if ok else "no",
                f"criterion: within a factor 2 of {PAPER_N_REQUIRED_2D}.",
            )
        )
    return out


def _finite_size_trend(rows):
    if not rows or len(rows) < 2:
        return {}
    rows = sorted(rows, key=lambda r: r["n_particles"])
    a, b = rows[0], rows[-1]
    out = {}
    for name in ("L_u", "L_phi"):
        if a.get(name) and b.get(name):
            out[name] = (
                f" Finite size: {name} = {a[name]:.2f} at N = {a['n_particles']} and "
                f"{b[name]:.2f} at N = {b['n_particles']} (change {_pct(b[name] / a[name] - 1)})."
            )
    return out


# --- Markdown ------------------------------------------------------------------------------


def _md_table(header, rows):
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for r in rows:
        lines.append("| " + " | ".join(str(c).replace("|", "/") for c in r) + " |")
    return "\n".join(lines)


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


def _f(v, digits):
    return "-" if v is None else f"{v:.{digits}f}"


def render_report(ctx):
    """The Markdown text of ``report.md`` from the study's context dict.

    Keys: ``title``, ``grid`` (dict), ``generator``, ``points``, ``findings``, ``figures``
    (name -> relative path), ``timings`` (dict of seconds), ``notes`` (list of str) and,
    optionally, ``amplitudes`` (``(lambdas, group_averages, gamma)``), ``correlation``
    (dict), ``correlation_at`` (``(gamma, lambda)``), ``finite_size`` (rows).
    """
    grid = ctx["grid"]
    fig = ctx.get("figures", {})
    L = [
        f"# {ctx.get('title', 'Micromechanical bounds: the study')}",
        "",
        f"Generated by `granbounds reproduce` on "
        f"{datetime.now(UTC).strftime('%Y-%m-%d %H:%M UTC')}. Kruyt & Rothenburg, "
        "IJSS 39 (2002), sec. 6: exact moduli and bounds over coordination number Gamma and "
        "stiffness ratio lambda = kt/kn (kn = 1, moduli in units of kn).",
        "",
        "## Set-up",
        "",
        f"- Grid: Gamma = {', '.join(f'{v:g}' for v in grid['gammas'])}; lambda = "
        f"{', '.join(f'{v:g}' for v in grid['lambdas'])}; N = {grid['n']:,} particles per "
        f"packing; {grid['realisations']} realisation(s), seed {grid['seed']}; "
        f"{len(ctx['points'])} points.",
        f"- Packings: `{ctx['generator']}`"
        + (
            " (generate_packing: jammed lognormal disks, bonded to Gamma)."
            if ctx["generator"] == "packing"
            else " (granbounds.random_network: a random planar network, NOT a packing; "
            + (
                "chosen with --generator)."
                if ctx.get("packing_available")
                else "the packing generator was not available)."
            )
        ),
    ]
    for k, v in ctx.get("timings", {}).items():
        L.append(f"- {k}: {v:.1f} s")
    for note in ctx.get("notes", []):
        L.append(f"- {note}")
    L += ["", "## Findings: stated vs measured", "", findings_table(ctx["findings"]), ""]
    L += [
        "## Fig. 5: bounds and exact moduli",
        "",
        "Thin lines: uniform strain (upper) and uniform stress (lower) bounds; thick grey: "
        "local adjustment bounds; triangles: exact (strain-controlled) moduli.",
        "",
    ]
    for name in ("fig5_K", "fig5_G", "local_gap"):
        if name == "local_gap" and name in fig:
            L += [
                "Relative width of the bracket against Gamma, one colour per lambda: local "
                "adjustment bounds (markers) and uniform bounds (dotted).",
                "",
            ]
        if name in fig:
            L += [f"![{name}]({fig[name]})", ""]
    for m in ("K", "G"):
        L += [
            f"### {m}: exact [local lower, local upper]",
            "",
            moduli_table(ctx["points"], m),
            "",
        ]
    if ctx.get("amplitudes"):
        lambdas, gas, gamma = ctx["amplitudes"]
        L += [
            f"## Fig. 6: group averages at Gamma = {gamma:g} in shear (G_pure)",
            "",
            "Amplitudes of the generalised uniform fields Delta = zeta E l, f = xi sigma h "
            "(eq. 26), fitted separately for the normal (n) and tangential (t) components, "
            "for the exact fields and the local adjustment fields.",
            "",
        ]
        if "fig6" in fig:
            L += [f"![fig6]({fig['fig6']})", ""]
        L += [amplitudes_table(lambdas, gas), ""]
    if ctx.get("correlation"):
        c = ctx["correlation"]
        gam, lam = ctx.get("correlation_at", (None, None))
        L += [
            f"## Fig. 7: correlations at Gamma = {gam:g}, lambda = {lam:g} in compression",
            "",
            f"L_u = {_f(c.get('L_u'), 2)} R_avg, L_phi = {_f(c.get('L_phi'), 2)} R_avg "
            f"(exponential fits: {_f(c.get('L_u_fit'), 2)}, {_f(c.get('L_phi_fit'), 2)}), "
            f"L_box = {c['L_box']:.1f} R_avg, R_avg = {c['R_avg']:.4g}; "
            f"{c.get('n_particles')} particles, {c.get('n_polygons')} polygons.",
            "",
        ]
        if "fig7" in fig:
            L += [f"![fig7]({fig['fig7']})", ""]
    if ctx.get("finite_size"):
        L += [
            "## Finite-size study of L_u and L_phi",
            "",
            finite_size_table(ctx["finite_size"]),
            "",
        ]
        if "finite_size" in fig:
            L += [f"![finite size]({fig['finite_size']})", ""]
    if ctx.get("rotation"):
        L += rotation_section(ctx["rotation"], fig)
    L += [
        "## Files",
        "",
        "- `results.csv`: one row per point, every estimate of K, G_pure, G_simple, G.",
        "- `results.json`: every point with its `moduli` block; `L_u`, `L_phi`, `L_box`, "
        "`R_avg` and the full `correlations`, `group_averages`, `finite_size`, `findings`.",
        "- `points/`, `assemblies/`: the resumable per-point results and cached packings.",
        "",
    ]
    return "\n".join(L)


#: Fig. 3 of the paper is at Gamma = 4, lambda = 1.
ROTATION_GAMMA = 4.0
ROTATION_LAMBDA = 1.0


def rotation_study(assembly, n_points, kmin=1e-4, kmax=1e4):
    """Fig. 3 with both sides: every estimate at ``n_points`` values of
    ``k_omega / (kn R_avg^2)`` from ``kmin`` to ``kmax`` (log scale), plus both limits.

    Returns
    -------
    dict
        ``table`` (rows of :func:`granbounds.analysis.rotation.fig3_row`), ``limits`` (exact moduli
        at
        ``k_omega = 0``, ``inf`` and non-rotating), ``unit`` (``kn R_avg^2``), ``n_particles``.
    """
    from ..analysis.rotation import couple_stiffness_scale, fig3_row, sweep_k_omega

    unit = couple_stiffness_scale(assembly)
    scaled = np.logspace(math.log10(kmin), math.log10(kmax), n_points)
    ks = [0.0, *(unit * scaled), math.inf]
    zero, *middle, inf = sweep_k_omega(assembly, ks)
    non_rot = dict(inf.diagnostics["non_rotating_exact_strain"])
    non_rot["G"] = 0.5 * (non_rot["G_pure"] + non_rot["G_simple"])
    return {
        "table": [
            fig3_row(float(x), float(k), r)
            for x, k, r in zip(scaled, ks[1:-1], middle, strict=True)
        ],
        "limits": {
            "free_rotation": {n: m.exact_strain for n, m in zero.moduli.items()},
            "infinite_couple_stiffness": {n: m.exact_strain for n, m in inf.moduli.items()},
            "non_rotating": non_rot,
        },
        "unit": unit,
        "n_particles": zero.n_particles,
    }


def rotation_section(rot, fig):
    """Markdown lines of the Fig. 3 section (rotating particles, both sides)."""
    L = [
        f"## Fig. 3: rotating particles, Gamma = {rot['gamma']:g}, lambda = {rot['lambda']:g}",
        "",
        "Exact moduli, local-adjustment and uniform bounds from both sides against the couple "
        "stiffness k_omega / (kn R_avg^2) (eq. 6; R_avg = mean radius, "
        f"kn R_avg^2 = {rot['unit']:.4g}; {rot['n_particles']:,} particles). Lower bounds from "
        "the rotating polygon network (force and moment potentials, eq. 8 with couples); "
        "uniform_stress with the best moment potentials. Thin lines: k_omega = 0 (free "
        "rotation) and non-rotating. Bracket = (upper - lower) / exact_strain.",
        "",
    ]
    if "fig3" in fig:
        L += [f"![fig3]({fig['fig3']})", ""]
    if "fig3_bracket" in fig:
        L += [f"![fig3 bracket]({fig['fig3_bracket']})", ""]
    cols = ("uniform_stress", "local_lower", "exact_stress", "exact_strain", "local_upper")
    cols += ("uniform_strain",)
    for m in ("K", "G"):
        rows = [
            [f"{r['k_omega_scaled']:.3g}"]
            + [f"{r[f'{m}_{c}']:.5f}" for c in cols]
            + [f"{r[f'{m}_bracket']:.3f}", f"{r[f'{m}_uniform_bracket']:.3f}"]
            for r in rot["table"]
        ]
        L += [
            f"### {m}",
            "",
            _md_table(
                ["k_omega/(kn R^2)", *cols, "local bracket", "uniform bracket"],
                rows,
            ),
            "",
        ]
    lim = rot["limits"]
    L += [
        f"Limits (exact_strain): k_omega = 0: K {lim['free_rotation']['K']:.5f}, G "
        f"{lim['free_rotation']['G']:.5f}; k_omega = inf: K "
        f"{lim['infinite_couple_stiffness']['K']:.5f}, G "
        f"{lim['infinite_couple_stiffness']['G']:.5f}; non-rotating: K "
        f"{lim['non_rotating']['K']:.5f}, G {lim['non_rotating']['G']:.5f}. Largest duality "
        f"error |C D - P_sym| {max(r['duality_error'] for r in rot['table']):.1e}.",
        "",
    ]
    return L


def write_report(path, ctx):
    """Write :func:`render_report` to ``path`` atomically; returns the text."""
    text = render_report(ctx)
    atomic_write_text(path, text)
    return text


# --- the whole study -----------------------------------------------------------------------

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
#: Fig. 6 is at Gamma = 5 in shear, Fig. 7 at Gamma = 5, lambda = 0.5 in compression.
FIG_GAMMA = 5.0
FIG_LAMBDA = 0.5
SHEAR = "G_pure"
COMPRESSION = "K"


def _nearest(values, target):
    return min(values, key=lambda v: (abs(v - target), v))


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
):
    """The whole study of sec. 6 into ``out``: sweep, figures, statistics and ``report.md``.

    1. :func:`granbounds.study.sweep.run_sweep` over ``grid`` (resumable: finished points and
       cached packings in ``out`` are reused).
    2. Fig. 5 (``figures/fig5_K``, ``fig5_G``) and the relative width of the local bracket
       against Gamma (``figures/local_gap``), PNG and PDF.
    3. Fig. 6: :func:`granbounds.analysis.stats.group_averages` of the packing at the grid's Gamma
       nearest 5 in shear for every lambda > 0; Fig. 7:
       :func:`granbounds.analysis.stats.correlations` at lambda nearest 0.5 in compression; the
       finite-size study :func:`granbounds.analysis.stats.finite_size_study` of packings of
       ``finite_size`` particles at that Gamma (cached in ``out/assemblies``).  These are
       recomputed on every run (seconds to a minute); only the sweep is resumable.
    4. ``results.json`` (every point, ``L_u``, ``L_phi``, ``L_box``, ``R_avg``, the
       correlation, group-average and finite-size results and the findings) and
       ``report.md`` with :func:`findings`.
    5. Fig. 3 (``figures/fig3``, ``fig3_bracket``): :func:`rotation_study` of the packing
       at the grid's Gamma nearest 4 with lambda nearest 1, ``rotation_points`` couple
       stiffnesses (0: skipped).

    ``progress`` (:mod:`granbounds.progress`) receives the sweep's stage, then one stage
    for each of steps 2-4.

    Returns
    -------
    dict
        The report context (see :func:`render_report`) plus ``"results"``: the document
        written to ``results.json``.
    """
    import time
    from pathlib import Path

    from ..core.assembly import Assembly
    from ..errors import GranboundsError
    from ..plot import study as pst
    from ..progress import as_reporter
    from . import sweep as sw

    reporter = as_reporter(progress)
    out = Path(out)
    t0 = time.perf_counter()
    res = sw.run_sweep(
        grid, out, workers=workers, scheduler=scheduler, progress=progress, generator=generator
    )
    gen = res.generator
    timings = {
        f"sweep ({res.n_computed} points computed, {res.n_reused} reused, "
        f"{res.n_generated} packings generated, {res.backend})": res.seconds
    }
    points = res.rows
    notes = []
    figdir = out / "figures"
    figdir.mkdir(exist_ok=True)
    figures = {}
    t = time.perf_counter()
    stage = reporter.task("figures: Fig. 5 and the local bracket")
    for m in ("K", "G"):
        axes = pst.plot_bounds(points, m)
        pst.save_figure(axes.ravel()[0].figure, figdir / f"fig5_{m}")
        figures[f"fig5_{m}"] = f"figures/fig5_{m}.png"
    fig, axes = pst.plt.subplots(1, 2, figsize=(9.0, 3.6), sharey=True)
    for ax, m in zip(axes, ("K", "G"), strict=True):
        pst.plot_local_gap(points, ax=ax, moduli=(m,), uniform=True)
    pst.save_figure(fig, figdir / "local_gap")
    figures["local_gap"] = "figures/local_gap.png"
    stage.close()

    g5 = _nearest(grid.gammas, FIG_GAMMA)
    lams = [v for v in grid.lambdas if v > 0]
    lam5 = _nearest(lams, FIG_LAMBDA) if lams else None
    if g5 != FIG_GAMMA or (lam5 is not None and lam5 != FIG_LAMBDA):
        notes.append(
            f"Figs. 6 and 7 use the grid's nearest Gamma = {g5:g} and lambda = {lam5} "
            f"(the paper: Gamma = {FIG_GAMMA:g}, lambda = {FIG_LAMBDA:g})."
        )
    packing = Assembly.load(sw.find_packing(out, gen, grid.n, g5, grid.seed))
    ctx_stats = {}
    try:
        stats = importlib.import_module("granbounds.analysis.stats")
    except ImportError as exc:
        stats = None
        notes.append(f"granbounds.analysis.stats is not available ({exc}): no Figs. 6, 7.")
    try:
        plot_stats = importlib.import_module("granbounds.plot.stats")
    except ImportError:
        plot_stats = None
    gas, corr, fs = [], None, None
    if stats is not None and lams:
        try:
            with reporter.task("group averages (Fig. 6)", total=len(lams), unit="lambdas") as st:
                gas = []
                for lam in lams:
                    gas.append(stats.group_averages(packing.with_stiffness(kn=1.0, kt=lam), SHEAR))
                    st.update()
            ctx_stats["amplitudes"] = (lams, gas, g5)
        except GranboundsError as exc:
            gas = []
            notes.append(f"group averages failed: {exc}")
        try:
            with reporter.task("correlations (Fig. 7)"):
                corr = stats.correlations(packing.with_stiffness(kn=1.0, kt=lam5), COMPRESSION)
            ctx_stats["correlation"] = corr.to_dict()
            ctx_stats["correlation_at"] = (g5, lam5)
        except GranboundsError as exc:
            notes.append(f"correlations failed: {exc}")
        fs_assemblies = []
        fs_task = reporter.task("finite-size study: packings", total=len(finite_size), unit="N")
        for n in finite_size:
            fs_task.set_status(f"N = {n}")
            try:
                a, _ = sw.cached_assembly(out, n, g5, grid.seed, gen)
            except GranboundsError as exc:
                notes.append(f"finite-size study: no packing of N = {n}: {exc}")
                continue
            finally:
                fs_task.update()
            fs_assemblies.append(a.with_stiffness(kn=1.0, kt=lam5))
        fs_task.close()
        if fs_assemblies:
            try:
                with reporter.task(f"finite-size study: {len(fs_assemblies)} correlation runs"):
                    fs = stats.finite_size_study(fs_assemblies, COMPRESSION)
                ctx_stats["finite_size"] = fs
            except GranboundsError as exc:
                notes.append(f"finite-size study failed: {exc}")
    timings["statistics (group averages, correlations, finite size)"] = time.perf_counter() - t
    stage = reporter.task("figures: Figs. 6, 7, finite size; report.md")
    if plot_stats is not None:
        if gas:
            ax = plot_stats.plot_amplitudes(lams, gas)
            pst.save_figure(ax.figure, figdir / "fig6")
            figures["fig6"] = "figures/fig6.png"
        if corr is not None:
            axes = plot_stats.plot_correlations(corr)
            pst.save_figure(np.asarray(axes).ravel()[0].figure, figdir / "fig7")
            figures["fig7"] = "figures/fig7.png"
    elif stats is not None:
        notes.append("granbounds.plot.stats is not available: Figs. 6 and 7 not drawn.")
    if fs:
        ax = pst.plot_finite_size(fs)
        pst.save_figure(ax.figure, figdir / "finite_size")
        figures["finite_size"] = "figures/finite_size.png"

    if rotation_points and lams:
        t = time.perf_counter()
        g4 = _nearest(grid.gammas, ROTATION_GAMMA)
        lam1 = _nearest(lams, ROTATION_LAMBDA)
        rot_asm = Assembly.load(sw.packing_path(out, gen, grid.n, g4, grid.seed))
        try:
            rot = rotation_study(rot_asm.with_stiffness(kn=1.0, kt=lam1), rotation_points)
            rot.update(gamma=g4, **{"lambda": lam1})
            ctx_stats["rotation"] = rot
            from ..plot.rotation import plot_bracket, plot_rotation

            ax = plot_rotation(rot["table"], rot["limits"])
            pst.save_figure(ax.figure, figdir / "fig3")
            figures["fig3"] = "figures/fig3.png"
            ax = plot_bracket(rot["table"])
            pst.save_figure(ax.figure, figdir / "fig3_bracket")
            figures["fig3_bracket"] = "figures/fig3_bracket.png"
        except GranboundsError as exc:
            notes.append(f"Fig. 3 (rotation) failed: {exc}")
        timings["rotation (Fig. 3)"] = time.perf_counter() - t

    corr_d = ctx_stats.get("correlation")
    rows = findings(points, corr_d, fs, grid.n)
    extra = {
        "findings": rows,
        "group_averages": (
            {f"{lam:g}": ga.to_dict() for lam, ga in zip(lams, gas, strict=True)} if gas else None
        ),
        "group_averages_at": {"gamma": g5, "loading": SHEAR} if gas else None,
        "correlations": corr_d,
        "correlations_at": {"gamma": g5, "lambda": lam5, "loading": COMPRESSION}
        if corr_d
        else None,
        "finite_size": fs,
        "rotation": ctx_stats.get("rotation"),
    }
    for key in ("L_u", "L_phi", "L_box", "R_avg"):
        extra[key] = None if corr_d is None else corr_d.get(key)
    timings["total"] = time.perf_counter() - t0
    extra["seconds"] = timings
    sw.write_tables(points, out, grid, gen, extra)
    ctx = {
        "title": title or "Micromechanical bounds for granular materials: the study",
        "grid": grid.to_dict(),
        "generator": gen,
        "packing_available": sw.packing_generator("auto") == "packing",
        "points": points,
        "findings": rows,
        "figures": figures,
        "timings": timings,
        "notes": notes,
        **ctx_stats,
    }
    write_report(out / "report.md", ctx)
    stage.close()
    ctx["results"] = sw.results_document(points, grid, gen, extra)
    return ctx
