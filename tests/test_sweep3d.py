"""Tests of 3D sweeps (``granbounds sweep --dim 3``): tidy table, keys apart from 2D, chain."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest

import granbounds.sweep as sweep
from granbounds import Assembly
from granbounds.cli import main
from granbounds.moduli import ESTIMATES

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
