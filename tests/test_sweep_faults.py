"""Sweeps under faults: exact point keys, damaged point files, and a parent killed by SIGKILL.

The process tests start real sweeps in a subprocess, kill it with SIGKILL and check with
psutil that its workers are gone within a few seconds.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

import granbounds.study.sweep as sweep
from granbounds import analyze, random_network
from granbounds.cli import main

psutil = pytest.importorskip("psutil")

N = 200
GEN = "random_network"
SRC = str(Path(sweep.__file__).resolve().parents[1])


def _counting(monkeypatch):
    calls = []
    real = sweep.analyze_point

    def point(assembly, lam, solver="auto"):
        calls.append(lam)
        return real(assembly, lam, solver)

    monkeypatch.setattr(sweep, "analyze_point", point)
    return calls


# --- item 1: points keyed by their exact parameters -----------------------------------------


def test_near_equal_lambdas_are_two_points_with_their_own_numbers(tmp_path):
    grid = sweep.Grid(gammas=(4.5,), lambdas=(0.3, 0.3000001), n=N)
    res = sweep.run_sweep(grid, tmp_path, workers=0, generator=GEN)
    assert res.n_computed == 2
    assert [r["lambda"] for r in res.rows] == [0.3, 0.3000001]
    assert len(list((tmp_path / "points").glob("*.json"))) == 2
    ref = random_network(N, 4.5, seed=0)
    for row in res.rows:
        # each row is the analysis at its own lambda (the two differ by ~1e-8 relative)
        direct = analyze(ref, kn=1.0, kt=row["lambda"]).to_json()["moduli"]
        assert row["moduli"]["K"]["exact_strain"] == pytest.approx(
            direct["K"]["exact_strain"], rel=1e-13
        )
    k = [r["moduli"]["K"]["exact_strain"] for r in res.rows]
    assert abs(k[1] / k[0] - 1) > 1e-10  # really two different numbers


def test_resume_never_reuses_a_near_equal_point(tmp_path, monkeypatch):
    sweep.run_sweep(
        sweep.Grid(gammas=(4.5,), lambdas=(0.3000001,), n=N), tmp_path, workers=0, generator=GEN
    )
    calls = _counting(monkeypatch)
    res = sweep.run_sweep(
        sweep.Grid(gammas=(4.5,), lambdas=(0.3,), n=N), tmp_path, workers=0, generator=GEN
    )
    assert calls == [0.3] and res.n_reused == 0
    assert [r["lambda"] for r in res.rows] == [0.3]


def test_an_old_rounded_file_name_is_used_only_for_its_exact_point(tmp_path, monkeypatch):
    # a sweep directory of an older granbounds: file names with 6 significant digits
    grid = sweep.Grid(gammas=(4.5,), lambdas=(0.3000001,), n=N)
    sweep.run_sweep(grid, tmp_path, workers=0, generator=GEN)
    new = sweep.point_path(tmp_path, GEN, N, 4.5, 0, 0.3000001)
    old = tmp_path / "points" / f"{GEN}_N{N}_G4.5_s0_L0.3.json"
    record = json.loads(new.read_text())
    del record["gap"]  # older records had no gap entry
    old.write_text(json.dumps(record))
    new.unlink()
    calls = _counting(monkeypatch)
    sweep.run_sweep(grid, tmp_path, workers=0, generator=GEN)
    assert calls == []  # the old file holds exactly this point: reused
    res = sweep.run_sweep(
        sweep.Grid(gammas=(4.5,), lambdas=(0.3,), n=N), tmp_path, workers=0, generator=GEN
    )
    assert calls == [0.3] and res.rows[0]["lambda"] == 0.3  # not the 0.3000001 record


def test_near_equal_gammas_get_their_own_packings(tmp_path):
    grid = sweep.Grid(gammas=(4.5, 4.5000001), lambdas=(0.5,), n=N)
    sweep.run_sweep(grid, tmp_path, workers=0, generator=GEN)
    assert len(list((tmp_path / "assemblies").glob("*.npz"))) == 2


@pytest.mark.parametrize("values", [(0.3, 0.3), (0.3, 0.30, 0.5)])
def test_exact_duplicates_are_refused(values):
    with pytest.raises(sweep.SweepError, match="0.3 given more than once"):
        sweep.Grid(gammas=(4.0,), lambdas=values, n=N)


def test_cli_exact_duplicate_is_a_one_line_error(tmp_path, capsys):
    rc = main(["sweep", "--out", str(tmp_path / "o"), "--n", "100", "--lambda", "0.3,0.30"])
    err = capsys.readouterr().err
    assert rc == 1 and "lambda 0.3 given more than once" in err and err.count("\n") == 1


# --- item 2: a damaged point file is recomputed, with a message ------------------------------


def test_damaged_point_files_are_recomputed_with_a_message(tmp_path, monkeypatch):
    grid = sweep.Grid(gammas=(4.0,), lambdas=(0.1, 0.4, 0.7, 0.9), n=N)
    sweep.run_sweep(grid, tmp_path, workers=0, generator=GEN)
    path = {lam: sweep.point_path(tmp_path, GEN, N, 4.0, 0, lam) for lam in grid.lambdas}
    good = json.loads(path[0.9].read_text())
    path[0.1].write_text("{}\n")  # the case
    path[0.4].write_text(path[0.4].read_text()[:50])  # truncated JSON
    wrong = dict(good, **{"lambda": 0.5})
    path[0.7].write_text(json.dumps(wrong))  # another point's record under this name
    calls = _counting(monkeypatch)
    notes = []
    res = sweep.run_sweep(grid, tmp_path, workers=0, generator=GEN, progress=notes.append)
    assert sorted(calls) == [0.1, 0.4, 0.7]
    assert len(res.damaged) == 3 and res.n_reused == 1
    texts = [e.name for e in notes if e.kind == "note"]
    assert len(texts) == 3 and all("recomputing" in t for t in texts)
    assert any("no 'lambda'" in t for t in texts)
    assert any("unreadable" in t for t in texts)
    assert any("lambda is 0.5, not 0.7" in t for t in texts)
    assert [r["lambda"] for r in res.rows] == [0.1, 0.4, 0.7, 0.9]
    for lam in grid.lambdas:  # every file valid again
        record, problem = sweep.load_point(tmp_path, GEN, N, 4.0, 0, lam)
        assert record is not None and problem is None


def test_cli_resume_over_a_damaged_point_file(tmp_path, capsys):
    args = ["sweep", "--gamma", "4", "--lambda", "0.2,0.6", "--n", str(N)]
    args += ["--out", str(tmp_path), "--workers", "0", "--generator", GEN]
    assert main(args) == 0
    bad = sweep.point_path(tmp_path, GEN, N, 4.0, 0, 0.6)
    bad.write_text("{}\n")
    capsys.readouterr()
    assert main(args) == 0
    cap = capsys.readouterr()
    assert "Traceback" not in cap.err and "KeyError" not in cap.err
    assert f"point file {bad}: no 'lambda': recomputing it" in cap.err
    assert "(1 computed, 1 reused" in cap.out and "1 damaged point file(s) recomputed" in cap.out


# --- item 3: workers exit when their parent is killed ----------------------------------------

LOCAL = """
import sys
sys.path.insert(0, {src!r})
from granbounds.study import sweep
grid = sweep.Grid(gammas=(4.0, 5.0), lambdas=tuple(0.05 * k for k in range(1, 21)), n={n})
sweep.run_sweep(grid, {out!r}, workers=2, generator="random_network")
"""

DASK = """
import sys
sys.path.insert(0, {src!r})
from distributed import Client, LocalCluster
from granbounds.study import sweep
if __name__ == "__main__":
    with LocalCluster(n_workers=2, threads_per_worker=1, dashboard_address=None) as cluster:
        with Client(cluster) as client:
            grid = sweep.Grid(gammas=(4.0, 5.0), lambdas=tuple(0.05 * k for k in range(1, 21)),
                              n={n})
            sweep.run_sweep(grid, {out!r}, scheduler=client, generator="random_network")
"""


def _kill_parent_and_watch(script, n_children, settle=None):
    """Run ``script``; once it has ``n_children`` child processes, SIGKILL it; return the
    children still alive 5 s later (and kill those, so that no test leaves orphans)."""
    proc = subprocess.Popen(
        [sys.executable, "-c", script],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        start_new_session=True,
    )
    parent = psutil.Process(proc.pid)
    children = []
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline:
            if proc.poll() is not None:
                pytest.fail(f"the sweep ended early: {proc.stderr.read().decode()[-2000:]}")
            children = parent.children(recursive=True)
            if len(children) >= n_children and (settle is None or settle()):
                break
            time.sleep(0.2)
        else:
            pytest.fail("the sweep's workers never started")
        time.sleep(1.0)  # let them start working
        children = parent.children(recursive=True)
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(10)
        t = time.monotonic()
        alive = children
        while alive and time.monotonic() - t < 5.0:
            time.sleep(0.1)
            alive = [c for c in alive if _running(c)]
        return alive, time.monotonic() - t
    finally:
        for c in children:
            if _running(c):
                c.kill()
        if proc.poll() is None:
            proc.kill()


def _running(p):
    try:
        return p.is_running() and p.status() != psutil.STATUS_ZOMBIE
    except psutil.NoSuchProcess:
        return False


def test_local_workers_exit_when_the_parent_is_killed(tmp_path):
    out = tmp_path / "sweep"
    script = LOCAL.format(src=SRC, n=4000, out=str(out))
    # 2 workers (+ a resource tracker); wait until the workers hold a packing task
    alive, seconds = _kill_parent_and_watch(script, 2)
    assert not alive, f"{len(alive)} worker(s) still alive {seconds:.1f} s after the parent died"


def test_watchdog_thread_alone_ends_an_orphan(tmp_path):
    # without prctl (as on macOS): the polling thread must notice the new parent
    armed = tmp_path / "armed"
    child = textwrap.dedent(
        f"""
        import os, sys, time
        sys.path.insert(0, {SRC!r})
        from granbounds.study import sweep
        sys.platform = "darwin"  # no PR_SET_PDEATHSIG
        sweep._exit_with_parent(int(sys.argv[1]), poll=0.1)
        open({str(armed)!r}, "w").close()
        time.sleep(60)
        """
    )
    parent = "import os, subprocess, sys, time\n"
    parent += f"subprocess.Popen([sys.executable, '-c', {child!r}, str(os.getpid())])\n"
    parent += "time.sleep(60)\n"
    alive, seconds = _kill_parent_and_watch(parent, 1, settle=armed.exists)
    assert not alive, f"the orphan still runs {seconds:.1f} s after its parent died"


def test_dask_local_cluster_workers_exit_when_the_parent_is_killed(tmp_path):
    pytest.importorskip("distributed")
    out = tmp_path / "sweep"
    script = DASK.format(src=SRC, n=4000, out=str(out))
    # 2 worker processes (nannies run in-process in recent distributed) + tracker
    alive, seconds = _kill_parent_and_watch(
        script, 2, settle=lambda: (out / "assemblies").is_dir()
    )
    assert not alive, f"{len(alive)} dask process(es) alive {seconds:.1f} s after the parent died"
