"""The paper's findings (secs. 6.1-6.3, 7), each measured from the data of a 2D study.

:func:`findings` turns the sweep points (and the correlation results, when there are any)
into rows ``{finding, stated, measured, agrees, explanation}``, each computed from the data
with its criterion spelled out.
"""

from __future__ import annotations

import math

import numpy as np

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
    out = _bracket_findings(points)
    out += _length_findings(correlation, finite_size)
    return out


def _bracket_findings(points):
    """Findings 1-4 (sec. 6.1): the bracket of the local-adjustment bounds."""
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

    return out


def _length_findings(correlation, finite_size):
    """Findings 5-9 (sec. 6.3): correlation lengths, the cell and the particles needed."""
    out = []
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
