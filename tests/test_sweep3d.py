"""Tests of 3D sweeps (``granbounds sweep --dim 3``): tidy table, keys apart from 2D, chain."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest

import granbounds.study.sweep as sweep
from granbounds import Assembly
from granbounds.analysis.moduli import ESTIMATES
from granbounds.cli import main

N = 400
GAMMAS = (5.0, 7.0)
LAMBDAS = (0.2, 1.0)
#: the paper's chain, lowest first
CHAIN = ESTIMATES[::-1]


def read_csv(path):
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


@pytest.fixture(scope="module")
def run3d(tmp_path_factory):
    out = tmp_path_factory.mktemp("sweep3d")
    code = main(
        [
            "sweep",
            "--dim",
            "3",
            "--n",
            str(N),
            "--gamma",
            ",".join(map(str, GAMMAS)),
            "--lambda",
            ",".join(map(str, LAMBDAS)),
            "--workers",
            "0",
            "--quiet",
            "--out",
            str(out),
        ]
    )
    assert code == 0
    return out


def test_csv_has_one_3d_row_per_point(run3d):
    rows = read_csv(run3d / "results.csv")
    assert len(rows) == len(GAMMAS) * len(LAMBDAS)
    assert {r["dim"] for r in rows} == {"3"}
    assert {(float(r["gamma_target"]), float(r["lambda"])) for r in rows} == {
        (g, lam) for g in GAMMAS for lam in LAMBDAS
    }
    for name in sweep.MODULI_3D:
        assert f"{name}_exact_strain" in rows[0]
    assert "G_pure_exact_strain" not in rows[0]  # the 2D loadings are not 3D columns
    for r in rows:  # the bonding reaches Gamma = 2M/N within 1/N (before pruning)
        assert abs(float(r["gamma_packing"]) - float(r["gamma_target"])) <= 1.0 / N + 1e-12


def test_every_point_satisfies_the_bound_chain(run3d):
    rows = read_csv(run3d / "results.csv")
    for r in rows:
        for m in ("K", "G", *sweep.MODULI_3D[2:]):
            values = [float(r[f"{m}_{e}"]) for e in CHAIN]
            assert all(v > 0 for v in values), (m, values)
            diffs = np.diff(values)
            assert (diffs >= -1e-9 * values[-1]).all(), (m, r["lambda"], values)
    doc = json.loads((run3d / "results.json").read_text())
    assert doc["grid"]["dim"] == 3
    assert all(p["bound_chain"]["holds"] for p in doc["points"])


def test_voigt_bulk_modulus_is_the_closed_form(run3d):
    """Uniform strain eps = I: every contact stretches by its branch vector, so
    ``K_voigt = sum kn |l|^2 / (9 V)`` (kn = 1) on the analysed network."""
    doc = json.loads((run3d / "results.json").read_text())
    for p in doc["points"]:
        if p["gamma_target"] != GAMMAS[0]:
            continue
        path = sweep.packing_path(run3d, "packing", N, p["gamma_target"], p["seed"], dim=3)
        pruned, _ = Assembly.load(path).without_rattlers()
        assert pruned.n_particles == p["n_particles"]
        lsq = (pruned.branch_vectors**2).sum(axis=1)
        expect = lsq.sum() / (9.0 * pruned.volume)
        assert p["moduli"]["K"]["uniform_strain"] == pytest.approx(expect, rel=1e-10)


def test_at_lambda_one_the_projected_lower_bound_is_exact(run3d):
    """kt = kn: the network is a vector resistor network and the minimum-norm forces (weights
    kn) are the exact ones."""
    doc = json.loads((run3d / "results.json").read_text())
    for p in doc["points"]:
        if p["lambda"] == 1.0:
            for m in ("K", "G"):
                est = p["moduli"][m]
                assert est["uniform_stress"] == pytest.approx(est["exact_stress"], rel=1e-9)


def test_2d_and_3d_points_never_mix(run3d):
    # the 3D points are invisible to a 2D grid of the same parameters in the same directory
    grid2 = sweep.Grid(gammas=(5.0,), lambdas=LAMBDAS, n=N, dim=2)
    todo, damaged = sweep.missing_points(grid2, run3d, "packing")
    assert sum(len(v) for v in todo.values()) == len(LAMBDAS)
    assert damaged == []
    assert sweep.collect(grid2, run3d, "packing") == []
    # a 3D record under a 2D name is refused on reading (the record says dim 3)
    src = sweep.point_path(run3d, "packing", N, 5.0, 0, 0.2, dim=3)
    dst = sweep.point_path(run3d, "packing", N, 5.0, 0, 0.2)
    assert src != dst
    dst.write_text(src.read_text())
    try:
        record, problem = sweep.load_point(run3d, "packing", N, 5.0, 0, 0.2)
        assert record is None and "dim is 3" in problem
    finally:
        dst.unlink()
    with pytest.raises(sweep.SweepError, match="dimension"):
        sweep.table_csv([{"dim": 3, "moduli": {}}], dim=2)


def test_3d_grid_checks():
    assert sweep.Grid(gammas=(9.5,), lambdas=(0.5,), n=N, dim=3).gammas == (9.5,)
    with pytest.raises(sweep.SweepError, match=r"\[4, 10\] in 3D"):
        sweep.Grid(gammas=(3.5,), lambdas=(0.5,), n=N, dim=3)
    with pytest.raises(sweep.SweepError, match=r"\[3, 6\]"):
        sweep.Grid(gammas=(7.0,), lambdas=(0.5,), n=N)
    with pytest.raises(sweep.SweepError, match="dim"):
        sweep.Grid(gammas=(5.0,), lambdas=(0.5,), n=N, dim=4)
    with pytest.raises(sweep.SweepError, match="only 2D"):
        sweep.make_assembly(N, 5.0, generator="random_network", dim=3)


def test_cli_refuses_random_network_in_3d(tmp_path, capsys):
    code = main(
        ["sweep", "--dim", "3", "--generator", "random_network", "--out", str(tmp_path / "x")]
    )
    assert code != 0
    err = capsys.readouterr().err
    assert "only 2D" in err and "Traceback" not in err


def test_moduli_against_gamma_figure_draws(run3d):
    import matplotlib

    from granbounds.plot import study

    assert matplotlib.get_backend().lower() == "agg"
    points = json.loads((run3d / "results.json").read_text())["points"]
    ax = study.plot_moduli_vs_gamma(points, 0.2, "K")
    lines = ax.get_lines()
    assert len(lines) == len(study.AGAINST_GAMMA) == 4
    by_label = {ln.get_label(): ln for ln in lines}
    voigt = by_label["effective-medium theory (uniform strain, Voigt)"].get_ydata()
    exact = by_label["exact"].get_ydata()
    lower = by_label["local adjustment lower bound"].get_ydata()
    assert list(by_label["exact"].get_xdata()) == list(GAMMAS)
    assert (voigt >= exact).all() and (exact >= lower).all()
    axes = study.plot_moduli_vs_gamma_pair(points, 1.0)
    assert len(axes) == 2 and all(len(a.get_lines()) == 4 for a in axes)
    with pytest.raises(ValueError, match="no point"):
        study.plot_moduli_vs_gamma(points, 0.5)
    study.plt.close("all")


def test_reproduce_dim3_quick_writes_the_report(tmp_path, capsys):
    out = tmp_path / "r3d"
    code = main(
        ["reproduce", "--dim", "3", "--quick", "--workers", "0", "--quiet", "--out", str(out)]
    )
    assert code == 0
    assert "reproduce --dim 3" in capsys.readouterr().out
    text = (out / "report.md").read_text()
    assert "![moduli against Gamma](figures/moduli_vs_gamma.png)" in text
    assert (out / "figures" / "moduli_vs_gamma.png").stat().st_size > 0
    assert "27,000" in text and "Voigt / exact" in text
    rows = read_csv(out / "results.csv")
    assert {r["dim"] for r in rows} == {"3"} and len(rows) == 9
    # every table row: Voigt >= exact >= local lower >= uniform stress, Voigt / exact >= 1
    table = [ln for ln in text.splitlines() if ln.startswith("| ") and ln[2].isdigit()]
    moduli_rows = [ln for ln in table if ln.count("|") == 9]
    assert len(moduli_rows) == 2 * 9
    for ln in moduli_rows:
        cells = [c.strip() for c in ln.strip("|").split("|")]
        voigt, up, ex, lo, us, ratio = map(float, cells[2:])
        assert voigt >= up >= ex >= lo >= us > 0
        assert ratio >= 1.0
    doc = json.loads((out / "results.json").read_text())
    corr = doc["correlations"]
    assert len(corr) == 3
    for c in corr:
        assert c["rho_u"][0] == 1.0 and c["L_u"] > 0
        # the paper's rule N >= (5 L_u / R_avg)^3 (sec. 6.3)
        assert c["n_required_3d"] == pytest.approx((5 * c["L_u"]) ** 3, abs=1.0)
    fs = doc["finite_size"]
    # three sizes, three realisations (seeds 0, 1, 2) each
    assert [(c["n"], c["seed"]) for c in fs] == [
        (n, s) for n in (250, 500, 1000) for s in range(3)
    ]
    boxes = [c["L_box"] for c in fs]
    # more spheres at about the same density: a larger cell, whatever the seed
    by_n = [[c["L_box"] for c in fs if c["n"] == n] for n in (250, 500, 1000)]
    assert max(by_n[0]) < min(by_n[1]) and max(by_n[1]) < min(by_n[2])
    assert "Finite-size study" in text and (out / "figures" / "finite_size.png").exists()
    summary = doc["finite_size_summary"]
    for z in summary["sizes"]:
        vals = [c["L_u"] for c in fs if c["n"] == z["n"]]
        assert z["n_realisations"] == 3 == len(vals)
        assert z["L_u"] == pytest.approx(np.mean(vals), rel=1e-12)
        assert z["L_u_se"] == pytest.approx(np.std(vals, ddof=1) / np.sqrt(3), rel=1e-10)
        assert f"{z['L_u']:.2f} +- {z['L_u_se']:.2f}" in text
    from scipy.stats import linregress

    ref = linregress(np.log(boxes), np.log([c["L_u"] for c in fs]))
    trend = summary["trend"]
    assert trend["slope"] == pytest.approx(ref.slope, rel=1e-10)
    assert trend["slope_se"] == pytest.approx(ref.stderr, rel=1e-8)
    assert f"{trend['slope']:.2f} +- {trend['slope_se']:.2f}" in text
    # Fig. 6 in 3D: shear and compression at every lambda, counts summing to the contacts
    ga = doc["group_averages"]
    assert "Fig. 6 in 3D" in text and (out / "figures" / "fig6.png").exists()
    assert (out / "figures" / "fig6_groups.png").exists()
    for name in ("G_axial", "K"):
        assert sorted(ga[name]) == ["0.1", "0.5", "1"]
        for g in ga[name].values():
            assert g["dim"] == 3 and sum(g["bins"]["count"]) == g["n_contacts"]
            assert g["zeta"]["uniform"]["n"] == 1.0
    # lambda = 1: the minimum-norm equilibrated forces are exact, xi = 1
    assert ga["G_axial"]["1"]["xi"]["exact"]["n"] == pytest.approx(1.0, abs=1e-8)
    # a rerun reuses every statistic and gives the same numbers
    first = {k: doc[k] for k in ("finite_size_summary", "group_averages")}
    assert (
        main(
            ["reproduce", "--dim", "3", "--quick", "--workers", "0", "--quiet", "--out", str(out)]
        )
        == 0
    )
    doc2 = json.loads((out / "results.json").read_text())
    assert {k: doc2[k] for k in first} == first
    text2 = (out / "report.md").read_text()
    assert "9 of 9 L_u reused" in text2 and "6 of 6 reused" in text2


def test_statistics_cache_recomputes_on_other_parameters_or_damage(tmp_path):
    from granbounds.study.report import _cached_json

    calls = []

    def compute():
        calls.append(1)
        return {"value": len(calls)}

    path = tmp_path / "statistics" / "x.json"
    assert _cached_json(path, {"n": 1}, compute) == ({"value": 1}, False)
    assert _cached_json(path, {"n": 1}, compute) == ({"value": 1}, True)
    assert _cached_json(path, {"n": 2}, compute) == ({"value": 2}, False)  # other parameters
    path.write_text('{"params": {"n": 2}, "res')  # an interrupted write of another program
    assert _cached_json(path, {"n": 2}, compute) == ({"value": 3}, False)
    assert json.loads(path.read_text()) == {"params": {"n": 2}, "result": {"value": 3}}


def test_reproduce_2d_refuses_finite_size_realisations(tmp_path, capsys):
    code = main(["reproduce", "--finite-size-realisations", "2", "--out", str(tmp_path / "x")])
    assert code != 0
    err = capsys.readouterr().err
    assert "--dim 3 only" in err and "Traceback" not in err


def test_pair_correlation_of_a_plane_wave_is_sinc():
    """u = e_x cos(k x): over pairs at distance r, <u_p . u_q> averages cos(k . dr) / 2 over
    directions, sin(k r) / (2 k r); with <|u|^2> = 1/2, rho(r) = sin(k r) / (k r)."""
    from granbounds.study.report import pair_correlation_3d

    rng = np.random.default_rng(1)
    L = 20.0
    x = rng.random((6000, 3)) * L
    k = 2 * np.pi / L * 2
    u = np.zeros_like(x)
    u[:, 0] = np.cos(k * x[:, 0])
    r, rho, n_pairs = pair_correlation_3d(x, u, (L, L, L), n_bins=20)
    assert rho[0] == 1.0 and n_pairs > 0
    # bin means of sin(kr)/(kr) over uniformly scattered pairs: weight r^2 within a bin
    width = r[2] - r[1]
    expect = []
    for c in r[1:]:
        t = np.linspace(c - width / 2, c + width / 2, 2001)
        w = t**2
        expect.append((np.sinc(k * t / np.pi) * w).sum() / w.sum())  # sinc(t) = sin(pi t)/(pi t)
    err = np.abs(rho[1:] - np.asarray(expect))
    assert err[0] < 0.06  # ~1,200 pairs in the first bin: sampling noise ~ 0.02
    assert err[1:].max() < 0.01
    # a pair budget: a subset of first members, the same function within sampling noise
    r2, rho2, n2 = pair_correlation_3d(x, u, (L, L, L), n_bins=20, max_pairs=n_pairs // 4)
    assert n2 < n_pairs / 2
    assert np.abs(rho2[2:] - rho[2:]).max() < 0.05
