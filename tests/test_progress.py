"""Progress reporting: one ``--quiet`` everywhere, bars on a terminal, plain lines in logs.

The library never prints (it hands its stages to a reporter); the command line shows them.
"""

from __future__ import annotations

import io
import os
import re
import subprocess
import sys
import time
from pathlib import Path

import pytest

import granbounds.study.plan as study_plan
import granbounds.study.sweep as sweep
from granbounds import random_network
from granbounds.cli import build_parser, main
from granbounds.cli._progress import StreamReporter, duration
from granbounds.planar.dem import dem_moduli
from granbounds.planar.packing import generate_packing
from granbounds.progress import SILENT, Reporter, as_reporter

SRC = str(Path(sweep.__file__).resolve().parents[1])
STAMP = re.compile(r"^\d{4}-\d\d-\d\d \d\d:\d\d:\d\d granbounds")
GEN = "random_network"
CLI = [sys.executable, "-c", "import sys; from granbounds.cli import main; sys.exit(main())"]


@pytest.fixture
def network_file(tmp_path):
    path = tmp_path / "net.npz"
    random_network(150, 4.6, seed=2).save(path)
    return str(path)


@pytest.fixture(autouse=True)
def fast_lines(monkeypatch):
    monkeypatch.setenv("GRANBOUNDS_PROGRESS_INTERVAL", "0")  # every line, however quick


def log_lines(err):
    """The progress lines of captured standard error; each must be a timestamped line."""
    assert "\r" not in err
    lines = [line for line in err.splitlines() if line.strip()]
    for line in lines:
        assert STAMP.match(line), f"not a timestamped progress line: {line!r}"
    return lines


# --- the switch ------------------------------------------------------------------------------


def _subcommands():
    parser = build_parser()
    action = next(a for a in parser._actions if a.dest == "command")
    return action.choices


@pytest.mark.parametrize(
    "command",
    ["analyze", "generate", "demo", "convert", "rotation", "dem", "sweep", "reproduce"],
)
def test_every_command_takes_quiet_and_the_old_spellings(command):
    sub = _subcommands()[command]
    options = {s for a in sub._actions for s in a.option_strings}
    assert {"--quiet", "-q", "--no-progress"} <= options
    quiet = next(a for a in sub._actions if "--quiet" in a.option_strings)
    legacy = next(a for a in sub._actions if "--no-progress" in a.option_strings)
    assert quiet.dest == legacy.dest == "quiet"
    help_text = sub.format_help()
    assert "--quiet" in help_text and "--no-progress" not in help_text  # old name hidden


# --- the library never prints ----------------------------------------------------------------


def test_library_functions_print_nothing_and_report_to_a_callback(tmp_path, capfd):
    events = []
    generate_packing(60, 4.5, seed=1, progress=events.append)
    dem_moduli(random_network(60, 4.5, seed=1), progress=events.append)
    grid = sweep.Grid(gammas=(4.5,), lambdas=(0.5,), n=60)
    sweep.run_sweep(grid, tmp_path, workers=0, generator=GEN, progress=events.append)
    generate_packing(60, 4.5, seed=1)  # no reporter: silent too
    cap = capfd.readouterr()
    assert cap.out == "" and cap.err == ""
    names = [e.name for e in events if e.kind == "start"]
    assert names[:2] == ["jamming 60 disks", "bonding to Gamma 4.5"]
    assert names[2:5] == ["dem K", "dem G_pure", "dem G_simple"]
    assert names[5] == "sweep: packings + points"
    ends = [e for e in events if e.kind == "end"]
    assert len(ends) == len(names)  # every stage closed
    jam = next(e for e in ends if e.name.startswith("jamming"))
    assert jam.done > 0 and "phi" in jam.status
    sw = next(e for e in ends if e.name.startswith("sweep"))
    assert sw.done == sw.total == 2  # one packing + one point


def test_as_reporter():
    assert as_reporter(None) is SILENT and as_reporter(False) is SILENT
    r = Reporter()
    assert as_reporter(r) is r
    assert isinstance(as_reporter(True), StreamReporter)
    with pytest.raises(TypeError):
        as_reporter(3)


# --- lines in a log, a bar on a terminal ------------------------------------------------------


def test_log_reporter_prints_start_periodic_and_end_lines():
    buf = io.StringIO()
    rep = StreamReporter(buf, prefix="granbounds test", tty=False, every=0.05)
    with rep.task("points", total=4, unit="points") as task:
        for _ in range(4):
            time.sleep(0.06)
            task.update()
    rep.note("a remark")
    lines = log_lines(buf.getvalue())
    assert "points: started (4 points)" in lines[0]
    assert any(re.search(r"points: \d/4 points \(\d+%\), 0:00 elapsed", x) for x in lines)
    assert any("left" in x for x in lines)
    assert re.search(r"points: done, 4 points in 0:00", lines[-2])
    assert lines[-1].endswith("granbounds test: a remark")


def test_quick_stages_leave_no_line_in_a_log():
    buf = io.StringIO()
    rep = StreamReporter(buf, tty=False, every=10)
    with rep.task("quick", total=2) as task:
        task.update(2)
    assert buf.getvalue() == ""


def test_log_reporter_shows_a_stage_that_never_updates():
    buf = io.StringIO()
    rep = StreamReporter(buf, tty=False, every=0.2)
    with rep.task("factorising"):
        time.sleep(1.5)  # one long call, no updates: the ticker still writes lines
    lines = log_lines(buf.getvalue())
    assert sum("factorising: running" in x for x in lines) >= 2


def test_log_reporter_at_interval_zero_does_not_flood():
    # every = 0 asks for a line at every update; the ticker of a silent stage still waits
    # between lines (without a floor it spun: 1.3 million lines in one quick reproduce)
    buf = io.StringIO()
    rep = StreamReporter(buf, tty=False, every=0)
    with rep.task("factorising"):
        time.sleep(0.5)
    lines = log_lines(buf.getvalue())
    assert 2 <= sum("factorising: running" in x for x in lines) <= 10


def test_terminal_reporter_draws_a_bar():
    buf = io.StringIO()
    rep = StreamReporter(buf, tty=True, every=0)
    with rep.task("points", total=3, unit="points") as task:
        task.update(1)
        time.sleep(0.25)  # the line is redrawn at most 5 times a second
        task.update(2)
    text = buf.getvalue()
    assert "\rpoints: [" in text and "3/3 points (100%)" in text
    assert text.endswith("points: done, 3 points in 0:00\n")


def test_duration():
    assert duration(12.4) == "12 s"
    assert duration(461) == "7 min 41 s"
    assert duration(5040) == "1 h 24 min"


# --- every long command shows its stages in a log ---------------------------------------------


def test_generate_in_a_log_shows_its_stages(tmp_path):
    # a real process with standard error in a file: no terminal, no bar, plain lines
    env = dict(os.environ, PYTHONPATH=SRC, GRANBOUNDS_PROGRESS_INTERVAL="0")
    log = tmp_path / "log"
    with open(log, "w") as fh:
        rc = subprocess.call(
            [*CLI, "generate", "--n", "300", "--gamma", "4.5"] + ["-o", str(tmp_path / "g.npz")],
            stderr=fh,
            stdout=subprocess.DEVNULL,
            env=env,
        )
    assert rc == 0
    lines = log_lines(log.read_text())
    text = "\n".join(lines)
    assert "granbounds generate: jamming 300 disks: started" in text
    assert re.search(r"jamming 300 disks: \d+ FIRE steps, .*phi", text)
    assert "jamming 300 disks: done" in text and "bonding to Gamma 4.5: done" in text


def test_generate_on_a_terminal_draws_a_bar(tmp_path):
    pty = pytest.importorskip("pty")
    master, slave = pty.openpty()
    env = dict(os.environ, PYTHONPATH=SRC)
    proc = subprocess.Popen(
        [*CLI, "generate", "--n", "300", "--gamma", "4.5"] + ["-o", str(tmp_path / "g.npz")],
        stderr=slave,
        stdout=subprocess.DEVNULL,
        env=env,
    )
    os.close(slave)
    chunks = []
    while True:
        try:
            data = os.read(master, 4096)
        except OSError:
            break
        if not data:
            break
        chunks.append(data)
    assert proc.wait(120) == 0
    os.close(master)
    text = b"".join(chunks).decode(errors="replace")
    assert "jamming 300 disks" in text and "FIRE steps" in text and "\r" in text
    assert not STAMP.search(text)  # a bar, not log lines


def test_quiet_silences_the_progress(tmp_path, network_file, capsys):
    assert main(["dem", network_file, "--quiet"]) == 0
    assert main(["rotation", network_file, "--out", str(tmp_path), "--points", "2", "-q"]) == 0
    assert main(["analyze", network_file, "--gap", "1e-2", "--quiet"]) == 0
    assert capsys.readouterr().err == ""


def test_dem_in_a_log(network_file, capsys):
    assert main(["dem", network_file]) == 0
    text = "\n".join(log_lines(capsys.readouterr().err))
    for name in ("K", "G_pure", "G_simple"):
        assert f"granbounds dem: dem {name}: started" in text
        assert f"granbounds dem: dem {name}: done" in text
    assert "unbalanced force" in text and "exact solve: done" in text


def test_rotation_in_a_log(tmp_path, network_file, capsys):
    assert main(["rotation", network_file, "--out", str(tmp_path), "--points", "3"]) == 0
    text = "\n".join(log_lines(capsys.readouterr().err))
    assert "k_omega values: started (5 solves)" in text
    assert "k_omega values: done, 5 solves" in text


def test_analyze_gap_shows_the_cg_iterations(network_file, capsys):
    assert main(["analyze", network_file, "--gap", "1e-4"]) == 0
    text = "\n".join(log_lines(capsys.readouterr().err))
    assert "analysing 150 particles: started" in text
    assert "certifying to gap 0.0001: started" in text
    done = re.search(
        r"certifying to gap 0.0001: done, (\d+) CG iterations in .*; gap K (\S+)", text
    )
    assert done and int(done[1]) > 0 and float(done[2]) <= 1e-4


def test_sweep_says_what_it_will_do_then_shows_progress_in_a_log(tmp_path, capsys):
    args = ["sweep", "--gamma", "4,5", "--lambda", "0.2,0.6", "--n", "200"]
    args += ["--out", str(tmp_path), "--workers", "0", "--generator", GEN]
    assert main([*args, "--dry-run"]) == 0
    cap = capsys.readouterr()
    assert cap.out.startswith("sweep: 4 point(s) = Gamma 4.0,5.0 x lambda 0.2,0.6")
    assert "N = 200" in cap.out and "4 to compute (2 packing(s) to make)" in cap.out
    assert f"writing {tmp_path}/results.csv" in cap.out
    assert not list(tmp_path.iterdir())  # a dry run writes nothing
    assert main(args) == 0
    err = capsys.readouterr().err
    assert "\r" not in err
    plan, *rest = err.splitlines()
    assert plan.startswith("sweep: 4 point(s)") and "this process" in plan
    text = "\n".join(log_lines("\n".join(rest)))
    assert "sweep: packings + points: started (6 tasks)" in text
    assert "sweep: packings + points: done, 6 tasks" in text


def test_sweep_estimate_comes_from_a_measured_rate(tmp_path):
    grid = sweep.Grid(gammas=(4.0, 5.0), lambdas=(0.2, 0.6), n=400)
    plan = study_plan.estimate(grid, tmp_path, workers=0, generator=GEN)
    assert plan.n_todo == 4 and plan.n_packings == 2 and plan.workers == 1
    assert "made and analysed here" in plan.basis
    assert plan.seconds == pytest.approx(2 * plan.seconds_packing + 4 * plan.seconds_point)
    assert 0 < plan.seconds < 60
    sweep.run_sweep(grid, tmp_path, workers=0, generator=GEN)
    bigger = sweep.Grid(gammas=(4.0, 5.0, 6.0), lambdas=(0.2, 0.6), n=400)
    again = study_plan.estimate(bigger, tmp_path, generator=GEN)
    assert again.n_todo == 2 and again.n_packings == 1
    assert again.basis.startswith("4 point(s) already computed")


def test_reproduce_shows_every_stage_after_the_sweep(tmp_path, capsys):
    args = ["reproduce", "--out", str(tmp_path), "--quick", "--gamma", "4,5"]
    args += ["--lambda", "0.1,0.5", "--n", "300", "--finite-size", "200,300"]
    args += ["--workers", "0", "--generator", GEN]
    assert main(args) == 0
    err = capsys.readouterr().err
    lines = log_lines("\n".join(err.splitlines()[1:]))  # after the plan
    text = "\n".join(lines)
    for stage in (
        "sweep: packings + points",
        "figures: Fig. 5 and the local bracket",
        "group averages (Fig. 6)",
        "correlations (Fig. 7)",
        "finite-size study: packings",
        "figures: Figs. 6, 7, finite size; report.md",
    ):
        assert f"{stage}: done" in text, stage
