"""Tests of ``granbounds reproduce``, granbounds.study.report and granbounds.plot.study."""

from __future__ import annotations

import csv
import json
import sys
import time

import matplotlib
import pytest

import granbounds.study.sweep as sweep
from granbounds.analysis.moduli import ESTIMATES
from granbounds.cli import main
from granbounds.study import report

TINY = [
    "--quick",
    "--gamma",
    "4,5",
    "--lambda",
    "0.1,0.5",
    "--n",
    "400",
    "--finite-size",
    "200,400",
    "--workers",
    "0",
    "--no-progress",
    "--generator",
    "random_network",
]
HEADER = "| Finding | Stated (paper) | Measured | Agrees | Explanation |"


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    out = tmp_path_factory.mktemp("study")
    t = time.perf_counter()
    rc = main(["reproduce", "--out", str(out), *TINY])
    return out, rc, time.perf_counter() - t


def test_quick_reproduce_writes_the_report(tiny):
    out, rc, seconds = tiny
    assert rc == 0
    assert seconds < 60
    text = (out / "report.md").read_text()
    assert HEADER in text
    for finding in (
        "The bounds narrowly bracket the moduli",
        "far tighter than the uniform bounds",
        "L_u ~ 6 R_avg",
        "L_phi ~ 29 R_avg",
        "L_phi > L_u",
    ):
        row = next(line for line in text.splitlines() if finding in line)
        assert row.count(" | ") >= 4 and ("| yes |" in row or "| no |" in row)
    for name in ("fig5_K", "fig5_G", "local_gap", "fig6", "fig7", "finite_size"):
        png = out / "figures" / f"{name}.png"
        assert png.stat().st_size > 1000
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        assert f"figures/{name}.png" in text
    assert (out / "figures" / "fig5_K.pdf").read_bytes()[:4] == b"%PDF"
    assert "random_network" in text and "NOT a packing" in text


def test_results_json_has_points_and_correlations(tiny):
    out, _, _ = tiny
    doc = json.loads((out / "results.json").read_text())
    assert len(doc["points"]) == 4
    for p in doc["points"]:
        assert set(p["moduli"]) == {"K", "G_pure", "G_simple", "G"}
        assert set(p["moduli"]["K"]) == set(ESTIMATES)
    for key in ("L_u", "L_phi", "L_box", "R_avg"):
        assert isinstance(doc[key], float) and doc[key] > 0
        assert doc[key] == doc["correlations"][key]
    # L_box in units of R_avg is sqrt(cell area) / mean radius of the analysed packing
    a = sweep.Assembly.load(sweep.packing_path(out, "random_network", 400, 5.0, 0))
    pruned, _ = a.without_rattlers()
    assert doc["L_box"] == pytest.approx(pruned.area**0.5 / pruned.r.mean(), rel=1e-9)
    assert doc["R_avg"] == pytest.approx(pruned.r.mean(), rel=1e-12)
    assert doc["correlations_at"] == {"gamma": 5.0, "lambda": 0.5, "loading": "K"}
    assert sorted(doc["group_averages"]) == ["0.1", "0.5"]
    assert [r["n_particles"] for r in doc["finite_size"]] == [200, 400]
    assert len(doc["findings"]) >= 7
    with open(out / "results.csv", newline="") as fh:
        assert len(list(csv.DictReader(fh))) == 4


def test_rerun_resumes_without_recomputing_points(tiny, monkeypatch, capsys):
    out, _, _ = tiny
    calls = []
    real = sweep.analyze_point
    monkeypatch.setattr(sweep, "analyze_point", lambda *a, **k: calls.append(a) or real(*a, **k))
    sweep.point_path(out, "random_network", 400, 4.0, 0, 0.1).unlink()
    assert main(["reproduce", "--out", str(out), *TINY]) == 0
    assert len(calls) == 1
    assert "(1 points computed, 3 reused, 0 packings generated" in (out / "report.md").read_text()


def _point(gamma, lam, lo, ex, hi, ulo, uhi):
    m = {
        "uniform_strain": uhi,
        "local_upper": hi,
        "exact_strain": ex,
        "exact_stress": ex,
        "local_lower": lo,
        "uniform_stress": ulo,
    }
    return {"gamma_target": gamma, "lambda": lam, "moduli": {"K": m, "G": dict(m)}}


def by_name(rows):
    return {r["finding"]: r for r in rows}


def test_findings_agree_when_the_data_say_so():
    # local brackets 2% wide, uniform 20% wide (ratio 0.1) at Gamma 4; 4% vs 20% at Gamma 6
    pts = [
        _point(4.0, 0.5, 0.99, 1.0, 1.01, 0.9, 1.1),
        _point(6.0, 0.5, 0.98, 1.0, 1.02, 0.9, 1.1),
    ]
    corr = {
        "L_u": 6.5,
        "L_phi": 27.0,
        "L_box": 425.0,
        "R_avg": 1.0,
        "n_particles": 50_000,
        "n_required": {"2d": 1057},
    }
    f = by_name(report.findings(pts, corr))
    assert f["The bounds narrowly bracket the moduli"]["agrees"] == "yes"
    # the median of the widths 2% and 4%
    assert "3.0% (K)" in f["The bounds narrowly bracket the moduli"]["measured"]
    assert f["Local adjustment bounds are far tighter than the uniform bounds"]["agrees"] == "yes"
    assert f["... especially at low coordination numbers"]["agrees"] == "yes"
    assert f["... and in shear at high coordination numbers"]["agrees"] == "no"  # G = K here
    assert f["L_u ~ 6 R_avg"]["agrees"] == "yes"
    assert f["L_phi ~ 29 R_avg"]["agrees"] == "yes"
    assert f["L_phi > L_u"]["agrees"] == "yes"
    assert "4.15" in f["L_phi > L_u"]["measured"]  # 27 / 6.5
    assert f["L_box ~ 425 R_avg at N = 50,000"]["agrees"] == "yes"
    assert f["N >= 900 disks suffice in 2D"]["agrees"] == "yes"


def test_findings_disagree_when_the_data_say_so():
    # exact outside the local bracket; local as wide as uniform; short L_phi
    pts = [
        _point(4.0, 0.5, 0.5, 1.0, 0.99, 0.5, 1.0),  # width ratio local/uniform 0.98
        _point(6.0, 0.5, 0.9, 1.0, 1.1, 0.8, 1.2),  # 0.5
    ]
    corr = {"L_u": 12.0, "L_phi": 10.0, "L_box": 100.0, "R_avg": 1.0, "n_particles": 50_000}
    f = by_name(report.findings(pts, corr))
    assert f["The bounds narrowly bracket the moduli"]["agrees"] == "no"
    assert "bracketed at 2/4" in f["The bounds narrowly bracket the moduli"]["measured"]
    assert f["Local adjustment bounds are far tighter than the uniform bounds"]["agrees"] == "no"
    assert f["... especially at low coordination numbers"]["agrees"] == "no"
    assert f["L_u ~ 6 R_avg"]["agrees"] == "no"
    assert f["L_phi ~ 29 R_avg"]["agrees"] == "no"
    assert f["L_phi > L_u"]["agrees"] == "no"
    assert f["L_box ~ 425 R_avg at N = 50,000"]["agrees"] == "no"


def test_findings_without_correlations_are_not_measured():
    rows = report.findings([_point(5.0, 0.5, 0.99, 1.0, 1.01, 0.9, 1.1)], None)
    f = by_name(rows)
    assert f["L_u ~ 6 R_avg"]["agrees"] == "not measured"
    assert f["... especially at low coordination numbers"]["agrees"] == "not measured"
    table = report.findings_table(rows)
    assert table.splitlines()[0] == HEADER
    assert len(table.splitlines()) == 2 + len(rows)


def test_without_the_statistics_module_the_report_says_so(tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "granbounds.analysis.stats", None)  # import fails
    args = [a if a != "200,400" else "none" for a in TINY]
    assert main(["reproduce", "--out", str(tmp_path), *args]) == 0
    text = (tmp_path / "report.md").read_text()
    assert "granbounds.analysis.stats is not available" in text
    assert "| L_u ~ 6 R_avg | sec. 6.3 | - | not measured |" in text
    doc = json.loads((tmp_path / "results.json").read_text())
    assert doc["L_u"] is None and len(doc["points"]) == 4


@pytest.mark.parametrize(
    "args, message",
    [
        (["--lambda", "0"], "at least one value > 0"),
        (["--gamma", "6.5"], "Gamma must lie in [3, 6]"),
        (["--gamma", ""], "--gamma is empty"),
        (["--lambda=-0.5,0.5"], "lambda must be >= 0"),
        (["--finite-size", "100,3"], "--finite-size must be integers >="),
        (["--n", "2"], "N must be an integer >="),
    ],
)
def test_bad_arguments(tmp_path, capsys, args, message):
    rc = main(["reproduce", "--out", str(tmp_path / "o"), "--quick", *args])
    err = capsys.readouterr().err
    assert rc == 1 and message in err and err.count("\n") == 1
    assert not (tmp_path / "o").exists()


def test_unwritable_directory(tmp_path, capsys):
    (tmp_path / "f").write_text("")
    rc = main(["reproduce", "--out", str(tmp_path / "f" / "o"), "--quick"])
    err = capsys.readouterr().err
    assert rc == 1 and "cannot write to directory" in err and err.count("\n") == 1


def test_study_figures_use_the_agg_backend():
    from granbounds.plot import study

    assert matplotlib.get_backend().lower() == "agg"
    pts = [
        _point(g, lam, 0.9 * g, g, 1.1 * g, 0.8 * g, 1.2 * g)
        for g in (4.0, 5.0)
        for lam in (0.2, 0.6)
    ]
    axes = study.plot_bounds(pts, "K")
    assert axes.size == 2
    ax = axes.ravel()[1]
    # thin uniform lines at 0.8 g, 1.2 g; thick grey local lines; triangles at g (Gamma = 5)
    ys = sorted(round(float(line.get_ydata()[0]), 6) for line in ax.get_lines())
    assert ys == [4.0, 4.5, 5.0, 5.5, 6.0]
    gap = study.relative_gaps(pts, "K")
    assert gap[4.0][1] == pytest.approx([0.2, 0.2])


def test_report_has_fig3_with_both_sides(tiny):
    """Fig. 3 (rotation): exact, both local and both uniform bounds against k_omega, with the
    bracket widths; the chain holds in every row and the bracket narrows as k_omega grows."""
    out, _, _ = tiny
    text = (out / "report.md").read_text()
    assert "## Fig. 3: rotating particles" in text
    for name in ("fig3", "fig3_bracket"):
        assert (out / "figures" / f"{name}.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        assert f"figures/{name}.png" in text
    rot = json.loads((out / "results.json").read_text())["rotation"]
    table = rot["table"]
    assert len(table) == 5
    for row in table:
        for m in ("K", "G"):
            chain = [row[f"{m}_{e}"] for e in ("uniform_stress", "local_lower", "exact_stress")]
            chain += [row[f"{m}_{e}"] for e in ("exact_strain", "local_upper", "uniform_strain")]
            assert all(a <= b * (1 + 1e-9) for a, b in zip(chain[:-1], chain[1:], strict=True))
        assert row["duality_error"] < 1e-8
    assert table[-1]["G_bracket"] < table[0]["G_bracket"]
