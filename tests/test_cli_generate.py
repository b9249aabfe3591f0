"""The ``granbounds generate`` and ``granbounds demo`` commands."""

import json

import numpy as np
import pytest

from granbounds import Assembly
from granbounds.cli import main


def test_generate_writes_file_accepted_by_analyze(tmp_path, capsys):
    out = tmp_path / "p.npz"
    code = main(["generate", "--n", "300", "--gamma", "4.5", "--seed", "2", "-o", str(out)])
    assert code == 0
    lines = capsys.readouterr().out.strip().splitlines()
    assert len(lines) == 1 and "(target 4.5)" in lines[0]
    a = Assembly.load(out)
    assert abs(a.coordination_number - 4.5) <= 1.0 / a.n_particles + 1e-12
    assert a.meta["seed"] == 2 and a.meta["gamma"] == 4.5
    js = tmp_path / "p.json"
    assert main(["analyze", str(out), "--json", str(js)]) == 0
    text = capsys.readouterr().out
    assert "removed:" not in text
    doc = json.loads(js.read_text())
    assert doc["removed"]["rattlers"]["count"] == 0
    assert doc["removed"]["clusters"]["count"] == 0
    assert doc["n_particles"] == a.n_particles


def test_generate_options_reach_the_generator(tmp_path, capsys):
    out = tmp_path / "q.npz"
    args = ["generate", "--n", "200", "--gamma", "5", "--cv", "0.1", "--aspect", "1.5"]
    assert main(args + ["--seed", "4", "-q", "-o", str(out)]) == 0
    a = Assembly.load(out)
    assert a.box[0] / a.box[1] == pytest.approx(1.5)
    assert a.meta["cv"] == 0.1 and a.meta["aspect"] == 1.5
    # a cv of 0.1 among ~200 disks: the sample cv is 0.1 within sampling error
    assert np.std(a.r) / np.mean(a.r) == pytest.approx(0.1, abs=0.03)


@pytest.mark.parametrize(
    "args, message",
    [
        (["--n", "9", "--gamma", "4"], "--n"),
        (["--n", "100", "--gamma", "2.5"], "--gamma"),
        (["--n", "100", "--gamma", "6.5"], "--gamma"),
        (["--n", "100", "--gamma", "nan"], "--gamma"),
        (["--n", "100", "--gamma", "4", "--cv", "-0.5"], "--cv"),
        (["--n", "100", "--gamma", "4", "--aspect", "0"], "--aspect"),
        (["--n", "100", "--gamma", "4", "--aspect", "-2"], "--aspect"),
    ],
)
def test_generate_bad_arguments(tmp_path, capsys, args, message):
    code = main(["generate", *args, "-o", str(tmp_path / "x.npz")])
    assert code == 1
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1
    assert message in err and "Traceback" not in err
    assert not (tmp_path / "x.npz").exists()


def test_generate_unwritable_output(tmp_path, capsys):
    for out in (tmp_path / "missing" / "x.npz", tmp_path):
        code = main(["generate", "--n", "100", "--gamma", "4", "-o", str(out)])
        assert code == 1
        err = capsys.readouterr().err
        assert len(err.strip().splitlines()) == 1 and "error" in err


def test_demo_writes_assembly_analysis_and_picture(tmp_path, capsys):
    out = tmp_path / "demo"
    code = main(["demo", "--out", str(out), "--n", "300", "--gamma", "4.5", "--lambda", "0.3"])
    assert code == 0
    text = capsys.readouterr().out
    assert "exact_strain" in text and "bound chain" in text and "holds" in text
    a = Assembly.load(out / "assembly.npz")
    assert a.kt == pytest.approx(0.3)
    doc = json.loads((out / "analysis.json").read_text())
    assert doc["n_particles"] == a.n_particles
    assert doc["kt"] == pytest.approx(0.3)
    assert set(doc["moduli"]) >= {"K", "G_pure", "G_simple", "G"}
    assert (out / "assembly.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.mark.parametrize(
    "args",
    [["--lambda", "-1"], ["--n", "5"], ["--gamma", "7"]],
)
def test_demo_bad_arguments(tmp_path, capsys, args):
    code = main(["demo", "--out", str(tmp_path / "d"), *args])
    assert code == 1
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1
