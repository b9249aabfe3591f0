"""Studies of packings under load: jamming, and glass beads against effective-medium theory.

``granbounds reproduce --jamming`` (:func:`jamming_study`)
    Frictionless packings at a pressure
    (:func:`~granbounds.core.pressurised.generate_pressurised`), harmonic and Hertzian, 2D
    and 3D, over four decades of pressure or more: the exact K and G with and without the
    prestress, the wave moduli, the packings unstable to shear counted, G/K against the
    excess coordination ``dz = z - 2d`` (slope 1 expected: Wyart et al. 2005; O'Hern et al.
    2003 measure ``G/K ~ dz``), and the exponents of K and G in the pressure against O'Hern
    et al.'s scaling (``K ~ p^((a-2)/(a-1))``, ``G ~ p^((a-3/2)/(a-1))`` for the pair
    potential ``(1 - r/sigma)^a``: harmonic a = 2, Hertz a = 5/2).  Pressures and moduli are
    reduced by the law's ``P0`` (``eps/D^d``, ``E* D^(3-d)``).
``granbounds reproduce --glass-beads`` (:func:`glass_bead_study`)
    Hertz-Mindlin glass beads (E = 70 GPa, nu = 0.22, radius 0.1 mm) from 10 kPa to 10 MPa:
    the exact K and G with their certified bracket (every contact block is positive definite
    with Mindlin's kt, so the lower bounds hold under the prestress), against the
    Walton/Digby theory (:mod:`granbounds.analysis.effective_medium`), and the wave speeds at
    a grain density of 2500 kg/m^3.

Both write ``DIR/<study>.md``, ``.csv``, ``.json`` and their figures; every packing and every
point is kept under ``DIR/<study>/`` and a rerun reuses them (a point file that cannot be
read, or holds a number that is not finite where one must be, is computed again).
"""

from __future__ import annotations

import csv
import io
import json
from pathlib import Path

import numpy as np

from ..core.contact_laws import contact_law as make_law
from ..core.files import atomic_write_text
from ..progress import as_reporter
from .records import cached_record

#: the jamming study's grids: pressures (reduced: p / P0), particles per dimension, seeds
JAMMING_QUICK = {
    "pressures": (1e-2, 1e-3, 1e-4, 1e-5),
    "n": {2: 256, 3: 128},
    "seeds": (0,),
    "laws": ("harmonic", "hertz"),
}
JAMMING_FULL = {
    "pressures": (1e-2, 3e-3, 1e-3, 3e-4, 1e-4, 3e-5, 1e-5, 1e-6),
    "n": {2: 1024, 3: 512},
    "seeds": (0, 1, 2),
    "laws": ("harmonic", "hertz"),
}

#: Hertz grains of the jamming study in reduced units: E* = E / (2 (1 - nu^2)) = 1
JAMMING_POISSON = 0.25
JAMMING_YOUNG = 2.0 * (1.0 - JAMMING_POISSON**2)

#: glass beads (soda-lime glass): Young's modulus (Pa), Poisson's ratio, radius (m),
#: density (kg/m^3)
GLASS = {"young": 70e9, "poisson": 0.22, "radius": 1e-4, "density": 2500.0}
GLASS_QUICK = {"pressures": (1e4, 1e5, 1e6, 1e7), "n": 200, "seeds": (0,), "gap": 1e-3}
GLASS_FULL = {
    "pressures": (1e4, 3e4, 1e5, 3e5, 1e6, 3e6, 1e7),
    "n": 1000,
    "seeds": (0, 1),
    "gap": 1e-3,
}


#: O'Hern et al. (PRE 68, 011306, 2003): exponents of K and G in p for (1 - r/sigma)^a
def ohern_exponents(a):
    """``(K, G)`` exponents in the pressure for the pair potential exponent ``a``."""
    return (a - 2.0) / (a - 1.0), (a - 1.5) / (a - 1.0)


POTENTIAL_EXPONENT = {"harmonic": 2.0, "hertz": 2.5}


# -- points, kept on disk ------------------------------------------------------------------


def cached_point(path, params, compute, required):
    """``compute()``'s record, kept in ``path`` with its ``params``; reused when the file
    holds the same parameters and finite ``required`` values, else computed again
    (:func:`granbounds.study.records.cached_record`).

    Returns
    -------
    record, reused : (dict, bool)
    """
    return cached_record(path, params, compute, required)


def packing(directory, n, pressure, law, dim, seed, radius=1.0, **parameters):
    """The packing at ``pressure``, generated once and kept as ``.npz`` in ``directory``."""
    from ..core.assembly import Assembly
    from ..core.pressurised import generate_pressurised

    tag = f"{law}_{dim}d_n{n}_p{pressure:.3g}_s{seed}".replace("+", "")
    path = Path(directory) / f"{tag}.npz"
    if path.exists():
        try:
            return Assembly.load(path)
        except Exception:  # a damaged file: made again
            pass
    a = generate_pressurised(n, pressure, law, dim=dim, radius=radius, seed=seed, **parameters)
    path.parent.mkdir(parents=True, exist_ok=True)
    a.save(path)
    return a


# -- jamming -------------------------------------------------------------------------------


def jamming_point(a, unit=1.0):
    """Moduli of one packing with and without the prestress, and its pressure, in units of
    ``unit`` (the law's ``P0``, from its ``pressure_unit``)."""
    from ..analysis.moduli import analyze

    loaded = analyze(a)
    plain = analyze(a, prestress=False)
    ps = loaded.diagnostics["prestress"]
    d = a.dim
    return {
        "dim": d,
        "n_particles": loaded.n_particles,
        "pressure": ps["pressure"] / unit,
        "z": loaded.coordination_number,
        "dz": loaded.coordination_number - 2 * d,
        "K": loaded.moduli["K"].exact_strain / unit,
        "G": loaded.moduli["G"].exact_strain / unit,
        "K0": plain.moduli["K"].exact_strain / unit,
        "G0": plain.moduli["G"].exact_strain / unit,
        "K_wave": ps["K_wave"] / unit,
        "G_wave": ps["G_wave"] / unit,
        "unstable": bool(ps["unstable"]),
        "negative_modes_at_pressure": ps["negative_modes_at_pressure"],
        "force_imbalance": ps["force_imbalance"],
        "accuracy": loaded.diagnostics["accuracy"],
    }


def fit_slope(x, y):
    """Least-squares slope of ``log y`` against ``log x`` over the positive pairs, and how
    many there were (``nan`` below two)."""
    x, y = np.asarray(x, float), np.asarray(y, float)
    ok = (x > 0) & (y > 0)
    if ok.sum() < 2:
        return float("nan"), int(ok.sum())
    return float(np.polyfit(np.log(x[ok]), np.log(y[ok]), 1)[0]), int(ok.sum())


def jamming_fits(rows):
    """Exponents of K and G in p (with and without prestress) and of G/K in dz, per law and
    dimension, beside O'Hern et al.'s."""
    fits = []
    for dim in sorted({r["dim"] for r in rows}):
        for law in sorted({r["law"] for r in rows}):
            sel = [r for r in rows if r["dim"] == dim and r["law"] == law]
            if not sel:
                continue
            p = [r["pressure"] for r in sel]
            k_exp, g_exp = ohern_exponents(POTENTIAL_EXPONENT[law])
            entry = {"dim": dim, "law": law, "K_ohern": k_exp, "G_ohern": g_exp}
            for name in ("K", "G", "K0", "G0"):
                entry[f"{name}_slope"], entry[f"{name}_points"] = fit_slope(
                    p, [r[name] for r in sel]
                )
            ratio = [r["G"] / r["K"] for r in sel]
            entry["G_over_K_dz_slope"], _ = fit_slope([r["dz"] for r in sel], ratio)
            entry["G0_over_K0_dz_slope"], _ = fit_slope(
                [r["dz"] for r in sel], [r["G0"] / r["K0"] for r in sel]
            )
            entry["unstable"] = sum(r["unstable"] for r in sel)
            entry["packings"] = len(sel)
            fits.append(entry)
    return fits


def jamming_study(out, quick=True, progress=None, grid=None):
    """The jamming study into ``out`` (module docstring); returns the rows and fits."""
    grid = grid or (JAMMING_QUICK if quick else JAMMING_FULL)
    out = Path(out)
    store = out / "jamming"
    jobs = [
        (law, dim, p, seed)
        for law in grid["laws"]
        for dim in (2, 3)
        for p in grid["pressures"]
        for seed in grid["seeds"]
    ]
    rows = []
    required = ("K", "G", "K0", "G0", "pressure", "z")
    with as_reporter(progress).task("jamming packings", total=len(jobs), unit="packings") as task:
        for law, dim, p, seed in jobs:
            n = grid["n"][dim]
            params = {"law": law, "dim": dim, "pressure": p, "seed": seed, "n": n}
            laws = {}
            if law == "hertz":
                laws = {"young": JAMMING_YOUNG, "poisson": JAMMING_POISSON}

            def compute(law=law, dim=dim, p=p, seed=seed, n=n, laws=laws):
                unit = make_law(law, **laws).pressure_unit(2.0, dim)  # radius 1
                a = packing(store / "packings", n, p * unit, law, dim, seed, **laws)
                return jamming_point(a, unit)

            tag = f"{law}_{dim}d_p{p:.3g}_s{seed}"
            record, _ = cached_point(store / "points" / f"{tag}.json", params, compute, required)
            rows.append({"law": law, "seed": seed, "target": p, **record})
            task.set_status(f"{law} {dim}D p {p:g}")
            task.update()
    fits = jamming_fits(rows)
    _write_jamming(out, rows, fits, grid)
    return rows, fits


def _csv(rows):
    buf = io.StringIO()
    keys = list(rows[0]) if rows else []
    writer = csv.DictWriter(buf, fieldnames=keys, lineterminator="\n")
    writer.writeheader()
    writer.writerows(rows)
    return buf.getvalue()


def _write_jamming(out, rows, fits, grid):
    from ..plot.loaded import plot_jamming

    atomic_write_text(out / "jamming.csv", _csv(rows))
    doc = {"grid": {k: v for k, v in grid.items() if k != "n"}, "n": grid["n"]}
    doc.update({"rows": rows, "fits": fits})
    atomic_write_text(out / "jamming.json", json.dumps(doc, indent=1) + "\n")
    figures = plot_jamming(rows, out / "jamming")
    atomic_write_text(out / "jamming.md", jamming_report(rows, fits, figures))


def jamming_report(rows, fits, figures):
    """The jamming study's Markdown report: the table, the exponents, the figures."""
    lines = [
        "# Jamming: moduli of frictionless packings under pressure",
        "",
        "Frictionless packings at a pressure (granbounds generate --pressure), rattlers "
        "removed; exact moduli with the contact forces' geometric stiffness (K, G) and "
        "without it (K0, G0: the spring network at the same contacts), the wave moduli "
        "G_wave = G - p/2, and whether the packing is unstable (G_wave < 0 or a negative "
        "eigenvalue of the wave tensor). Units P0 = eps/D^d (harmonic), E* "
        "D^(3-d) (Hertz), D the mean diameter: p and the moduli are reduced by P0.",
        "",
        "| law | d | p | z | dz | K | G | K0 | G0 | G/G0 | unstable |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['law']} | {r['dim']} | {r['pressure']:.3g} | {r['z']:.3f} | "
            f"{r['dz']:+.3f} | {r['K']:.4g} | {r['G']:.4g} | {r['K0']:.4g} | {r['G0']:.4g} "
            f"| {r['G'] / r['G0']:.3f} | {'yes' if r['unstable'] else ''} |"
        )
    lines += [
        "",
        "## Exponents",
        "",
        "Least-squares slopes of log K and log G against log p (positive moduli only) and of "
        "log(G/K) against log dz, beside O'Hern et al. (2003).",
        "",
        "| law | d | K slope (O'Hern) | G slope (O'Hern) | K0 slope | G0 slope | G/K vs dz "
        "| G0/K0 vs dz | unstable |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for f in fits:
        lines.append(
            f"| {f['law']} | {f['dim']} | {f['K_slope']:.3f} ({f['K_ohern']:.3f}) | "
            f"{f['G_slope']:.3f} ({f['G_ohern']:.3f}) | {f['K0_slope']:.3f} | "
            f"{f['G0_slope']:.3f} | {f['G_over_K_dz_slope']:.3f} | "
            f"{f['G0_over_K0_dz_slope']:.3f} | {f['unstable']} of {f['packings']} |"
        )
    lines += ["", *[f"![{Path(p).stem}]({Path(p).parent.name}/{Path(p).name})" for p in figures]]
    return "\n".join(lines) + "\n"


# -- glass beads ---------------------------------------------------------------------------


def glass_point(a, gap, density=GLASS["density"]):
    """Exact moduli, certified bracket, EMT and wave speeds of one bead packing (SI)."""
    from ..analysis.bounds import certified_bounds
    from ..analysis.effective_medium import medium_report
    from ..analysis.moduli import analyze
    from ..core.contact_laws import law_from_meta

    res = analyze(a)
    cert = certified_bounds(a, gap=gap, rings=())
    law = law_from_meta(a.meta)
    medium = medium_report(res, law, float(a.r.mean()), density, a.solid_fraction)
    ps = res.diagnostics["prestress"]
    out = {
        "pressure": ps["pressure"],
        "z": res.coordination_number,
        "phi": res.solid_fraction,
        "n_particles": res.n_particles,
        "K": res.moduli["K"].exact_strain,
        "G": res.moduli["G"].exact_strain,
        "K0": analyze(a, prestress=False).moduli["K"].exact_strain,
        "K_emt": medium["K"],
        "G_emt": medium["G_no_slip"],
        "G_emt_frictionless": medium["G_frictionless"],
        "Vp": medium["exact_speeds"]["Vp"],
        "Vs": medium["exact_speeds"]["Vs"],
        "Vp_emt": medium["emt_speeds"]["Vp"],
        "Vs_emt": medium["emt_speeds"]["Vs"],
        "indefinite_contacts": ps["indefinite_contacts"],
    }
    for name in ("K", "G"):
        m = cert.moduli[name]
        out[f"{name}_lower"], out[f"{name}_upper"] = m["certified_lower"], m["certified_upper"]
    out["emt_over_exact_G"] = out["G_emt"] / out["G"]
    out["emt_over_exact_K"] = out["K_emt"] / out["K"]
    return out


def glass_bead_study(out, quick=True, progress=None, grid=None):
    """The glass-bead study into ``out`` (module docstring); returns the rows."""
    grid = grid or (GLASS_QUICK if quick else GLASS_FULL)
    out = Path(out)
    store = out / "glass_beads"
    jobs = [(p, seed) for p in grid["pressures"] for seed in grid["seeds"]]
    laws = {"young": GLASS["young"], "poisson": GLASS["poisson"]}
    rows = []
    required = ("K", "G", "K_lower", "K_upper", "G_lower", "G_upper", "K_emt", "G_emt")
    with as_reporter(progress).task("glass-bead packings", total=len(jobs), unit="packings") as t:
        for p, seed in jobs:
            params = {"pressure": p, "seed": seed, "n": grid["n"], "gap": grid["gap"], **GLASS}

            def compute(p=p, seed=seed):
                a = packing(
                    store / "packings", grid["n"], p, "hertz-mindlin", 3, seed,
                    radius=GLASS["radius"], **laws,
                )  # fmt: skip
                return glass_point(a, grid["gap"])

            record, _ = cached_point(
                store / "points" / f"p{p:.3g}_s{seed}.json", params, compute, required
            )
            rows.append({"seed": seed, "target": p, **record})
            t.set_status(f"p {p:g} Pa")
            t.update()
    from ..plot.loaded import plot_glass_beads

    atomic_write_text(out / "glass_beads.csv", _csv(rows))
    atomic_write_text(
        out / "glass_beads.json", json.dumps({"grid": grid, "glass": GLASS, "rows": rows}) + "\n"
    )
    figures = plot_glass_beads(rows, out / "glass_beads")
    atomic_write_text(out / "glass_beads.md", glass_report(rows, figures))
    return rows


def glass_report(rows, figures):
    """The glass-bead study's Markdown report."""
    lines = [
        "# Glass beads: Hertz-Mindlin packings against effective-medium theory",
        "",
        f"Beads of E = {GLASS['young'] / 1e9:g} GPa, nu = {GLASS['poisson']}, radius "
        f"{GLASS['radius'] * 1e3:g} mm, density {GLASS['density']:g} kg/m^3, compacted "
        "frictionless to the pressure, with Mindlin's no-slip kt = 8 G* a on every contact. "
        "Exact moduli with the prestress, their certified bracket, and Walton/Digby's "
        "effective-medium theory (no slip) at the same z, phi and p.",
        "",
        "| p (MPa) | z | phi | K (GPa) | K bracket | G (GPa) | G bracket | K_EMT | G_EMT | "
        "G_EMT / G | Vp (m/s) | Vs (m/s) |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['pressure'] / 1e6:.3g} | {r['z']:.3f} | {r['phi']:.4f} | "
            f"{r['K'] / 1e9:.4g} | [{r['K_lower'] / 1e9:.4g}, {r['K_upper'] / 1e9:.4g}] | "
            f"{r['G'] / 1e9:.4g} | [{r['G_lower'] / 1e9:.4g}, {r['G_upper'] / 1e9:.4g}] | "
            f"{r['K_emt'] / 1e9:.4g} | {r['G_emt'] / 1e9:.4g} | {r['emt_over_exact_G']:.3f} | "
            f"{r['Vp']:.4g} | {r['Vs']:.4g} |"
        )
    lines += ["", *[f"![{Path(p).stem}]({Path(p).parent.name}/{Path(p).name})" for p in figures]]
    return "\n".join(lines) + "\n"
