"""Sweeps that certify their points (``granbounds sweep --gap``): issue 5 inside issue 6."""

import csv

from granbounds.study import sweep


def test_certified_points_bracket_the_exact_moduli(tmp_path):
    grid = sweep.Grid(gammas=(4.5,), lambdas=(0.2, 0.8), n=400, gap=1e-3)
    result = sweep.run_sweep(grid, tmp_path, workers=0, generator="random_network")
    assert result.n_computed == 2
    rows = list(csv.DictReader(open(tmp_path / "results.csv")))
    assert len(rows) == 2
    for row in rows:
        for m in ("K", "G"):
            lo, ex, up = (
                float(row[f"{m}_{e}"])
                for e in ("certified_lower", "exact_strain", "certified_upper")
            )
            assert lo <= ex * (1 + 1e-12) and ex <= up * (1 + 1e-12)
            assert (up - lo) / lo < 1e-3
    # certified points are stored apart: a plain sweep of the same grid computes its own
    plain = sweep.Grid(gammas=(4.5,), lambdas=(0.2, 0.8), n=400)
    again = sweep.run_sweep(plain, tmp_path, workers=0, generator="random_network")
    assert again.n_computed == 2
    rows = list(csv.DictReader(open(tmp_path / "results.csv")))
    assert "K_certified_lower" not in rows[0]
