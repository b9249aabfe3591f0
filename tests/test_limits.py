"""Counts a user gives (points, realisations, sizes, particles, worker processes) are bounded
before any work: a clear limit, or an estimate of the memory against what is available.

Every command test replaces the work with a function that fails, so that a missing check
shows as that failure, never as a run that allocates gigabytes.
"""

from __future__ import annotations

import pytest

import granbounds as gb
from granbounds.core import limits
from granbounds.errors import MemoryLimitError


def _boom(*args, **kwargs):
    raise AssertionError("the work started before its counts were checked")


@pytest.fixture
def lattice(tmp_path):
    path = tmp_path / "sq.npz"
    gb.square_lattice(4, 4).save(path)
    return path


@pytest.fixture
def one_gib(monkeypatch):
    monkeypatch.setattr(limits, "memory_limit", 2**30)


# -- the library ---------------------------------------------------------------------------
def test_check_count():
    assert limits.check_count(5, "--points", 2, 10) == 5
    with pytest.raises(limits.CountLimitError, match=r"--points must be >= 2, got 1"):
        limits.check_count(1, "--points", 2, 10)
    with pytest.raises(limits.CountLimitError, match=r"<= 10 \(why\), got 1,000,000"):
        limits.check_count(10**6, "--points", 2, 10, "why")
    with pytest.raises(limits.CountLimitError, match="integer"):
        limits.check_count(2.5, "--points")
    assert isinstance(limits.CountLimitError("x"), gb.GranboundsError)


def test_processes_memory_says_how_many_fit(one_gib):
    limits.check_processes_memory(1000, 2, processes=4)  # 4 x (128 MiB + 5 MB)
    with pytest.raises(MemoryLimitError) as info:
        limits.check_processes_memory(100_000, 2, processes=8, option="--workers")
    text = str(info.value)
    assert "analysing 100,000 disks in 8 processes at once" in text
    assert "1 GiB available" in text and "use --workers 1" in text
    with pytest.raises(MemoryLimitError, match="analysing 30,000 spheres needs about 1.12 GiB"):
        limits.check_processes_memory(30_000, 3, processes=0)


# -- the command line ----------------------------------------------------------------------
def test_rotation_points_are_bounded(run_cli, lattice, monkeypatch):
    monkeypatch.setattr("granbounds.cli.rotation.load_input", _boom)
    code, _, err = run_cli("rotation", lattice, "--points", 10**9, "--out", lattice.parent)
    assert code == 1 and err.count("\n") == 1
    assert "--points must be <= 1,000" in err and "got 1,000,000,000" in err


@pytest.mark.parametrize(
    "argv, words",
    [
        (["--realisations", 10**9], "number of points (Gamma values x lambda values"),
        (["--gamma", "4", "--lambda", "0.5", "--n", 10**6, "--workers", 0], "1 GiB available"),
        (
            ["--gamma", "4,5", "--lambda", "0.5", "--n", 100_000, "--workers", 8],
            "in 2 processes at once",  # no more processes than points
        ),
    ],
)
def test_sweep_counts_are_bounded_before_the_work(
    tmp_path, run_cli, monkeypatch, one_gib, argv, words
):
    monkeypatch.setattr("granbounds.study.sweep.run_sweep", _boom)
    monkeypatch.setattr("granbounds.study.plan.estimate", _boom)
    code, _, err = run_cli("sweep", "--out", tmp_path / "s", *argv, "-q")
    assert code == 1 and err.count("\n") == 1 and words in err, err


def test_sweep_on_a_cluster_is_not_bounded_by_local_memory(tmp_path, run_cli, monkeypatch):
    monkeypatch.setattr(limits, "memory_limit", 2**20)
    monkeypatch.setattr("granbounds.study.plan.estimate", _boom)
    with pytest.raises(AssertionError, match="the work started"):  # reached the plan
        run_cli("sweep", "--out", tmp_path / "s", "--n", 10**5, "--scheduler", "tcp://x:1")


@pytest.mark.parametrize(
    "argv, words",
    [
        (["--finite-size", 10**9], "analysing 1,000,000,000 disks"),
        (["--finite-size", ",".join(["100"] * 101)], "number of --finite-size values"),
        (["--dim", "3", "--finite-size-realisations", 10**6], "must be <= 1,000"),
        (["--dim", "3", "--finite-size", 10**6], "analysing 1,000,000 spheres"),
    ],
)
def test_reproduce_counts_are_bounded_before_the_work(
    tmp_path, run_cli, monkeypatch, one_gib, argv, words
):
    monkeypatch.setattr("granbounds.study.report.reproduce", _boom)
    monkeypatch.setattr("granbounds.study.report.reproduce", _boom)
    monkeypatch.setattr("granbounds.study.plan.estimate", _boom)
    code, _, err = run_cli("reproduce", "--out", tmp_path / "r", "--quick", *argv, "-q")
    assert code == 1 and err.count("\n") == 1 and words in err, err


def test_demo_checks_the_memory_of_its_analysis(tmp_path, run_cli, monkeypatch, one_gib):
    # 300,000 disks: generating them fits in 1 GiB (0.5 GB), analysing them does not
    monkeypatch.setattr("granbounds.cli.demo.generate_packing", _boom)
    code, _, err = run_cli("demo", "--out", tmp_path / "d", "--n", 300_000, "-q")
    assert code == 1 and "analysing 300,000 disks needs about 1.4 GiB" in err, err
