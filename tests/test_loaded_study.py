"""The studies of packings under load (granbounds.study.loaded, reproduce --jamming and
--glass-beads) on grids small enough for the suite."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from granbounds.cli import main
from granbounds.study import loaded

TINY_JAMMING = {
    "pressures": (1e-2, 1e-3),
    "n": {2: 40, 3: 30},
    "seeds": (0,),
    "laws": ("harmonic",),
}


def test_ohern_exponents_closed_forms():
    # O'Hern et al. 2003: harmonic K ~ p^0, G ~ p^(1/2); Hertz K ~ p^(1/3), G ~ p^(2/3)
    assert loaded.ohern_exponents(2.0) == (0.0, 0.5)
    k, g = loaded.ohern_exponents(2.5)
    assert k == pytest.approx(1 / 3, abs=1e-15) and g == pytest.approx(2 / 3, abs=1e-15)


def test_fit_slope_of_a_power_law_skips_non_positive_values():
    x = np.logspace(-5, -2, 7)
    y = 3.0 * x**0.7
    y[2] = -1.0  # a negative (unstable) modulus is left out of the fit
    slope, used = loaded.fit_slope(x, y)
    assert slope == pytest.approx(0.7, abs=1e-12) and used == 6
    assert math.isnan(loaded.fit_slope([1.0], [1.0])[0])


def test_cached_point_reuses_and_recomputes_a_damaged_file(tmp_path):
    calls = []

    def compute():
        calls.append(1)
        return {"K": 1.5}

    path = tmp_path / "p.json"
    assert loaded.cached_point(path, {"a": 1}, compute, ("K",)) == ({"K": 1.5}, False)
    assert loaded.cached_point(path, {"a": 1}, compute, ("K",)) == ({"K": 1.5}, True)
    assert len(calls) == 1
    loaded.cached_point(path, {"a": 2}, compute, ("K",))  # other parameters
    assert len(calls) == 2
    path.write_text(json.dumps({"params": {"a": 2}, "result": {"K": float("nan")}}))
    assert loaded.cached_point(path, {"a": 2}, compute, ("K",)) == ({"K": 1.5}, False)
    path.write_text("{not json")
    assert loaded.cached_point(path, {"a": 2}, compute, ("K",))[1] is False
    assert len(calls) == 4


def test_jamming_study_pressures_prestress_softens_and_rerun_reuses(tmp_path, monkeypatch):
    rows, fits = loaded.jamming_study(tmp_path, grid=TINY_JAMMING)
    assert len(rows) == 4
    for r in rows:
        # the generator's tolerance on the pressure is 2e-3 (reduced units)
        assert r["pressure"] == pytest.approx(r["target"], rel=1e-2)
        assert r["dz"] == pytest.approx(r["z"] - 2 * r["dim"], abs=1e-12)
        # compressive forces add a negative semidefinite term to every contact: the relaxed
        # energy, hence every modulus, can only fall
        assert r["K"] <= r["K0"] * (1 + 1e-12) and r["G"] <= r["G0"] * (1 + 1e-12)
        # the wave modulus under the pressure (analysis.prestress): G_wave = G - p/2
        assert r["G_wave"] == pytest.approx(r["G"] - r["pressure"] / 2, rel=1e-9, abs=1e-15)
    assert {(f["law"], f["dim"]) for f in fits} == {("harmonic", 2), ("harmonic", 3)}
    for name in ("jamming.md", "jamming.csv", "jamming.json"):
        assert (tmp_path / name).stat().st_size > 0
    assert "| harmonic | 2 |" in (tmp_path / "jamming.md").read_text()

    def fail(*args, **kwargs):
        raise AssertionError("a kept point was computed again")

    monkeypatch.setattr(loaded, "jamming_point", fail)
    again, _ = loaded.jamming_study(tmp_path, grid=TINY_JAMMING)
    assert again == rows


def test_glass_point_bracket_and_effective_medium(tmp_path):
    grid = {"pressures": (1e6,), "n": 40, "seeds": (0,), "gap": 1e-2}
    (row,) = loaded.glass_bead_study(tmp_path, grid=grid)
    assert row["pressure"] == pytest.approx(1e6, rel=1e-2)
    for name in ("K", "G"):
        assert row[f"{name}_lower"] <= row[name] * (1 + 1e-9)
        assert row[name] <= row[f"{name}_upper"] * (1 + 1e-9)
    # Walton's theory is the affine (uniform-strain) estimate at the mean contact force: it
    # overestimates G of a relaxed packing (Makse et al. 2004), here by about 2
    assert row["emt_over_exact_G"] > 1.0
    assert row["indefinite_contacts"] == 0  # Mindlin's kt > fn/|l| on every contact
    assert (tmp_path / "glass_beads.md").read_text().count("|") > 20


def test_reproduce_loaded_refuses_the_papers_options(tmp_path, capsys):
    code = main(["reproduce", "--jamming", "--gamma", "5", "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err.strip().splitlines()
    assert code != 0 and len(err) == 1 and "--gamma" in err[0]
