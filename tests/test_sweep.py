"""Tests of granbounds.study.sweep and ``granbounds sweep``: the tidy table, resuming, Dask."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest

import granbounds.study.sweep as sweep
from granbounds import Assembly, analyze
from granbounds.analysis.moduli import ESTIMATES
from granbounds.cli import main

N = 200
GEN = "random_network"  # fast and independent of the packing generator


def small_grid(**kw):
    args = {"gammas": (4.0, 5.0), "lambdas": (0.2, 0.7), "n": N}
    args.update(kw)
    return sweep.Grid(**args)


def read_csv(path):
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def moduli_columns(row):
    return {k: v for k, v in row.items() if not k.startswith("seconds")}


@pytest.fixture(scope="module")
def serial_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("serial")
    grid = small_grid(realisations=2)
    result = sweep.run_sweep(grid, out, workers=0, generator=GEN)
    return grid, out, result


def test_table_has_every_point_and_every_estimate(serial_run):
    grid, out, result = serial_run
    rows = read_csv(out / "results.csv")
    assert len(rows) == grid.n_points == 8
    want = {(g, k, lam) for g in grid.gammas for k in (0, 1) for lam in grid.lambdas}
    got = {(float(r["gamma_target"]), int(r["realisation"]), float(r["lambda"])) for r in rows}
    assert got == want
    for m in ("K", "G_pure", "G_simple", "G"):
        for e in ESTIMATES:
            assert all(r[f"{m}_{e}"] != "" for r in rows), f"{m}_{e} missing"
    for r in rows:
        # the bound chain (docs/theory/moduli.rst), read back from the table
        for m in ("K", "G"):
            v = [float(r[f"{m}_{e}"]) for e in ESTIMATES]
            assert all(a >= b * (1 - 1e-9) for a, b in zip(v[:-1], v[1:], strict=True)), (m, v)
        assert int(r["seed"]) == int(r["realisation"])  # seed 0 + realisation
        assert r["generator"] == GEN
        assert float(r["seconds"]) > 0
    doc = json.loads((out / "results.json").read_text())
    assert len(doc["points"]) == 8
    assert set(doc["points"][0]["moduli"]) == {"K", "G_pure", "G_simple", "G"}
    assert result.n_computed == 8 and result.n_generated == 4 and result.n_reused == 0


def test_numbers_match_a_direct_analysis_of_the_cached_packing(serial_run):
    grid, out, _ = serial_run
    rows = read_csv(out / "results.csv")
    r = next(r for r in rows if float(r["gamma_target"]) == 5.0 and r["realisation"] == "1")
    path = sweep.packing_path(out, GEN, N, 5.0, 1)
    assembly = Assembly.load(path)
    # the cached packing is the generator's output for that seed
    from granbounds import random_network

    ref = random_network(N, 5.0, seed=1)
    assert np.array_equal(assembly.contacts, ref.contacts)
    assert float(r["gamma_packing"]) == pytest.approx(2 * ref.n_contacts / ref.n_particles)
    lam = float(r["lambda"])
    direct = analyze(ref, kn=1.0, kt=lam).to_json()["moduli"]
    for m in ("K", "G_simple"):
        for e in ESTIMATES:
            assert float(r[f"{m}_{e}"]) == pytest.approx(direct[m][e], rel=1e-12)


def test_realisations_are_different_packings(serial_run):
    _, out, _ = serial_run
    a = Assembly.load(sweep.packing_path(out, GEN, N, 4.0, 0))
    b = Assembly.load(sweep.packing_path(out, GEN, N, 4.0, 1))
    assert not np.array_equal(a.x, b.x)


def _counting(monkeypatch, fail_after=None, exc=KeyboardInterrupt):
    calls = {"points": [], "packings": 0}
    real_point, real_make = sweep.analyze_point, sweep.make_assembly

    def point(assembly, lam, solver="auto"):
        if fail_after is not None and len(calls["points"]) >= fail_after:
            raise exc("stop")
        calls["points"].append(lam)
        return real_point(assembly, lam, solver)

    def make(*a, **kw):
        calls["packings"] += 1
        return real_make(*a, **kw)

    monkeypatch.setattr(sweep, "analyze_point", point)
    monkeypatch.setattr(sweep, "make_assembly", make)
    return calls


def test_resume_computes_only_the_missing_points(tmp_path, monkeypatch):
    grid = small_grid(lambdas=(0.1, 0.4, 0.9))
    sweep.run_sweep(grid, tmp_path, workers=0, generator=GEN)
    before = [moduli_columns(r) for r in read_csv(tmp_path / "results.csv")]
    gone = [
        sweep.point_path(tmp_path, GEN, N, 4.0, 0, 0.4),
        sweep.point_path(tmp_path, GEN, N, 5.0, 0, 0.9),
    ]
    for p in gone:
        p.unlink()
    assert len(read_csv(tmp_path / "results.csv")) == 6  # the old table is still there
    calls = _counting(monkeypatch)
    result = sweep.run_sweep(grid, tmp_path, workers=0, generator=GEN)
    assert sorted(calls["points"]) == [0.4, 0.9]
    assert calls["packings"] == 0  # both packings came from the cache
    assert result.n_computed == 2 and result.n_reused == 4
    after = [moduli_columns(r) for r in read_csv(tmp_path / "results.csv")]
    assert after == before
    # a third run computes nothing
    calls["points"].clear()
    sweep.run_sweep(grid, tmp_path, workers=0, generator=GEN)
    assert calls["points"] == []


def test_interrupted_sweep_resumes_where_it_stopped(tmp_path, monkeypatch):
    grid = small_grid(lambdas=(0.1, 0.4, 0.9))
    _counting(monkeypatch, fail_after=4)
    with pytest.raises(KeyboardInterrupt):
        sweep.run_sweep(grid, tmp_path, workers=0, generator=GEN)
    assert len(list((tmp_path / "points").glob("*.json"))) == 4
    assert not list(tmp_path.rglob(".tmp-*"))  # no half-written file left behind
    monkeypatch.undo()
    calls = _counting(monkeypatch)
    sweep.run_sweep(grid, tmp_path, workers=0, generator=GEN)
    assert len(calls["points"]) == 2 and calls["packings"] == 0
    assert len(read_csv(tmp_path / "results.csv")) == 6


def test_a_failing_point_keeps_the_others(tmp_path, monkeypatch):
    grid = small_grid(gammas=(4.0,), lambdas=(0.1, 0.4, 0.9))
    real = sweep.analyze_point

    def point(assembly, lam, solver="auto"):
        if lam == 0.4:
            raise sweep.SweepError("deliberate")
        return real(assembly, lam, solver)

    monkeypatch.setattr(sweep, "analyze_point", point)
    with pytest.raises(sweep.SweepError, match="1 task.*deliberate"):
        sweep.run_sweep(grid, tmp_path, workers=0, generator=GEN)
    assert len(read_csv(tmp_path / "results.csv")) == 2


def test_local_processes_and_dask_give_the_same_numbers(tmp_path):
    distributed = pytest.importorskip("distributed")
    grid = small_grid()
    local = sweep.run_sweep(grid, tmp_path / "local", workers=2, generator=GEN)
    assert local.backend.startswith("2 local")
    with (
        distributed.LocalCluster(
            n_workers=1, threads_per_worker=2, processes=False, dashboard_address=None
        ) as cluster,
        distributed.Client(cluster) as client,
    ):
        remote = sweep.run_sweep(grid, tmp_path / "dask", scheduler=client, generator=GEN)
        assert remote.backend.startswith("dask")
        # the same run through the scheduler's address, on a fresh directory
        sweep.run_sweep(
            small_grid(gammas=(4.0,)),
            tmp_path / "addr",
            scheduler=cluster.scheduler_address,
            generator=GEN,
        )
    a = [moduli_columns(r) for r in read_csv(tmp_path / "local" / "results.csv")]
    b = [moduli_columns(r) for r in read_csv(tmp_path / "dask" / "results.csv")]
    c = [moduli_columns(r) for r in read_csv(tmp_path / "addr" / "results.csv")]
    assert len(a) == 4 and a == b
    assert c == a[:2]


def test_cli_sweep_writes_the_tables(tmp_path, capsys):
    rc = main(
        [
            "sweep",
            "--gamma",
            "4.5",
            "--lambda",
            "0.3,0.6",
            "--n",
            str(N),
            "--out",
            str(tmp_path),
            "--workers",
            "0",
            "--no-progress",
            "--generator",
            GEN,
        ]
    )
    assert rc == 0
    assert "2 point(s) (2 computed" in capsys.readouterr().out
    assert len(read_csv(tmp_path / "results.csv")) == 2


@pytest.mark.parametrize(
    "args, message",
    [
        (["--gamma", ""], "--gamma is empty"),
        (["--lambda", " , "], "--lambda is empty"),
        (["--gamma", "2.5"], "Gamma must lie in [3, 6]"),
        (["--gamma", "4,6.5"], "Gamma must lie in [3, 6]"),
        (["--lambda", "0.5,-0.1"], "lambda must be >= 0"),
        (["--gamma", "four"], "comma-separated numbers"),
        (["--lambda", "nan"], "lambda must be finite"),
        (["--n", "3"], "N must be an integer >="),
        (["--realisations", "0"], "realisations must be"),
        (["--workers", "-1"], "--workers must be >= 0"),
    ],
)
def test_cli_bad_arguments_are_one_line_errors(tmp_path, capsys, args, message):
    rc = main(["sweep", "--out", str(tmp_path / "o"), "--n", "100", *args])
    err = capsys.readouterr().err
    assert rc == 1
    assert message in err
    assert err.count("\n") == 1 and "Traceback" not in err
    assert not (tmp_path / "o").exists()  # nothing written for a bad grid


def test_cli_unwritable_directory(tmp_path, capsys):
    blocker = tmp_path / "file"
    blocker.write_text("not a directory")
    rc = main(["sweep", "--out", str(blocker / "sub"), "--n", "100", "--workers", "0"])
    err = capsys.readouterr().err
    assert rc == 1 and "cannot write to directory" in err and err.count("\n") == 1


def test_unreachable_scheduler_is_a_one_line_error(tmp_path, capsys, monkeypatch):
    monkeypatch.setattr("granbounds.study.backends.CONNECT_TIMEOUT", "1s")
    rc = main(
        [
            "sweep",
            "--out",
            str(tmp_path),
            "--n",
            "100",
            "--gamma",
            "4",
            "--lambda",
            "0.5",
            "--scheduler",
            "tcp://127.0.0.1:9",
            "--generator",
            GEN,
            "--no-progress",
        ]
    )
    err = capsys.readouterr().err
    assert rc == 1 and "Dask scheduler" in err and err.count("\n") == 1
