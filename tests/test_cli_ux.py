"""The command line as users meet it: start-up, tables, help texts, Ctrl-C, file names.

Start-up *times* are measured in ``benchmarks/bench_startup.py``; here the causes are checked:
which modules a command imports.
"""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

import granbounds as gb
from granbounds.cli import COMMANDS, build_parser, display_path, main

SRC = str(Path(gb.__file__).resolve().parents[1])
CONSOLE = "import sys; from granbounds.cli import main; sys.exit(main())"
MODULI = ("K", "G_pure", "G_simple", "G")


def child_env(**extra):
    env = dict(os.environ, PYTHONPATH=SRC + os.pathsep + os.environ.get("PYTHONPATH", ""))
    env.update(extra)
    return env


def modules_after(code):
    """Top-level packages loaded by running ``code`` in a fresh interpreter."""
    probe = (
        f"{code}\nimport sys\n"
        "print(' '.join(sorted({m.split('.')[0] for m in sys.modules})), file=sys.__stdout__)"
    )
    out = subprocess.run(
        [sys.executable, "-c", probe], capture_output=True, text=True, env=child_env()
    )
    assert out.returncode == 0, out.stderr
    return set(out.stdout.split())


# -- fast start (issue 11 item 4) ---------------------------------------------------------
def test_import_granbounds_loads_no_numerical_library():
    loaded = modules_after("import granbounds")
    assert not loaded & {"numpy", "scipy", "numba", "matplotlib", "dask", "cvxopt"}


@pytest.mark.parametrize("argv", [["--version"], ["--help"]])
def test_version_and_help_load_no_numerical_library(argv):
    code = (
        f"from granbounds.cli import main\ntry:\n    main({argv!r})\nexcept SystemExit:\n    pass"
    )
    loaded = modules_after(code)
    assert not loaded & {"numpy", "scipy", "numba", "matplotlib", "dask", "cvxopt"}


def test_analyze_does_not_load_numba_plotting_or_distributed(tmp_path):
    path = tmp_path / "a.npz"
    gb.random_network(300, 4.5, seed=1).save(path)
    loaded = modules_after(f"from granbounds.cli import main\nmain(['analyze', {str(path)!r}])")
    assert "numpy" in loaded and "scipy" in loaded
    assert not loaded & {"numba", "llvmlite", "matplotlib", "dask", "distributed", "meshio"}


def submodules_after(code, prefix):
    """Modules under ``prefix`` loaded by running ``code`` in a fresh interpreter."""
    probe = (
        f"{code}\nimport sys\n"
        f"print(' '.join(sorted(m for m in sys.modules if m.startswith({prefix!r}))), "
        "file=sys.__stdout__)"
    )
    out = subprocess.run(
        [sys.executable, "-c", probe], capture_output=True, text=True, env=child_env()
    )
    assert out.returncode == 0, out.stderr
    return set(out.stdout.splitlines()[-1].split())


def test_analyze_of_npz_loads_no_other_format_reader(tmp_path):
    path = tmp_path / "a.npz"
    gb.random_network(300, 4.5, seed=1).save(path)
    code = f"from granbounds.cli import main\nmain(['analyze', {str(path)!r}, '-q'])"
    loaded = submodules_after(code, "granbounds.exchange")
    assert loaded == {"granbounds.exchange"}


def test_format_modules_still_resolve_as_attributes():
    code = "import granbounds.exchange as ex\nassert ex.lammps.read_data and ex.yade.read_yade"
    loaded = submodules_after(code, "granbounds.exchange.")
    assert {"granbounds.exchange.lammps", "granbounds.exchange.yade"} <= loaded
    with pytest.raises(AttributeError):
        gb.exchange.no_such_format  # noqa: B018


def test_generate_2d_loads_no_3d_generator(tmp_path):
    code = (
        "from granbounds.cli import main\n"
        f"main(['generate', '--n', '30', '--gamma', '4', '-q', '-o', {str(tmp_path / 'g.npz')!r}])"
    )
    loaded = submodules_after(code, "granbounds.spatial")
    assert not loaded & {"granbounds.spatial.packing3d", "granbounds.spatial._packing3d_kernels"}


def test_3d_arguments_are_still_checked_against_the_3d_generator(capsys):
    from granbounds.spatial.packing3d import GAMMA_RANGE, MIN_N

    assert main(["generate", "--dim", "3", "--n", "30", "--gamma", "20", "-o", "x.npz"]) == 1
    assert f"[{GAMMA_RANGE[0]:g}, {GAMMA_RANGE[1]:g}] in 3D" in capsys.readouterr().err
    assert (
        main(["generate", "--dim", "3", "--n", str(MIN_N - 1), "--gamma", "6", "-o", "x.npz"]) == 1
    )
    assert f"--n must be >= {MIN_N}" in capsys.readouterr().err


MALLOPT_PROBE = """
import ctypes, sys
from granbounds import cli
calls = []
class Libc:
    def mallopt(self, param, value):
        calls.append((param, value))
        return 1
ctypes.CDLL = lambda name: Libc()
code = cli.main(sys.argv[1:])
print(calls, code)
"""


def mallopt_calls(argv, **env):
    script = MALLOPT_PROBE.replace("cli.main(sys.argv[1:])", "cli.main()" if argv else "0")
    out = subprocess.run(
        [sys.executable, "-c", script, *argv],
        capture_output=True,
        text=True,
        env=child_env(**env),
    )
    assert out.returncode == 0, out.stderr
    return out.stdout.splitlines()[-1]


@pytest.mark.skipif(
    not sys.platform.startswith("linux") or not os.confstr("CS_GNU_LIBC_VERSION"),
    reason="glibc only",
)
def test_command_line_sets_the_mmap_threshold_unless_the_user_did(tmp_path):
    from granbounds.cli import M_MMAP_THRESHOLD, M_TRIM_THRESHOLD, MMAP_THRESHOLD

    path = tmp_path / "a.npz"
    gb.random_network(100, 4.5, seed=1).save(path)
    argv = ["analyze", str(path), "-q"]
    expected = [(M_MMAP_THRESHOLD, MMAP_THRESHOLD), (M_TRIM_THRESHOLD, 2 * MMAP_THRESHOLD)]
    assert mallopt_calls(argv) == f"{expected} 0"
    assert mallopt_calls(argv, MALLOC_TRIM_THRESHOLD_="1000000") == "[] 0"
    assert mallopt_calls(["--version"]).startswith("granbounds")  # exits before any tuning


def test_main_called_from_python_leaves_the_allocator_alone(tmp_path, monkeypatch):
    import granbounds.cli as cli

    calls = []
    monkeypatch.setattr(cli, "tune_malloc", lambda: calls.append(1))
    path = tmp_path / "a.npz"
    gb.random_network(100, 4.5, seed=1).save(path)
    assert main(["analyze", str(path), "-q"]) == 0
    assert calls == []
    monkeypatch.setattr(sys, "argv", ["granbounds", "analyze", str(path), "-q"])
    assert main() == 0
    assert calls == [1]


def test_lazy_names_are_listed_and_resolve():
    names = dir(gb)
    for name in ("certified_bounds", "read_assembly", "generate_packing", "Assembly", "analyze"):
        assert name in names
    assert set(gb.__all__) <= set(names)
    for name in gb.__all__:
        assert getattr(gb, name) is not None
    assert gb.analysis.moduli.analyze is gb.analyze  # sub-packages and modules are attributes
    with pytest.raises(AttributeError, match="no attribute 'nonsense'"):
        gb.nonsense  # noqa: B018


# -- tables that hold real numbers (issue 11 item 3) --------------------------------------
def table_values(out):
    """estimate -> four numbers, parsed from the table by whitespace."""
    rows = {}
    for line in out.splitlines():
        words = line.split()
        if words and words[0] in gb.ESTIMATES:
            rows[words[0]] = [float(w) for w in words[1:]]
    return rows


@pytest.mark.parametrize("kn", [1e8, 3.0e11, 2e-7])
def test_table_columns_stay_apart_at_any_stiffness(tmp_path, capsys, kn):
    path = tmp_path / "a.npz"
    gb.random_network(400, 4.5, seed=3).save(path)
    assert main(["analyze", str(path), "--kn", "1", "--lambda", "0.5"]) == 0
    unit = table_values(capsys.readouterr().out)
    assert main(["analyze", str(path), "--kn", repr(kn), "--lambda", "0.5"]) == 0
    out = capsys.readouterr().out
    scaled = table_values(out)
    assert set(scaled) == set(gb.ESTIMATES)
    for est, values in scaled.items():
        assert len(values) == 4, (est, out)
        # linear springs: at a fixed ratio kt/kn every modulus is proportional to kn
        np.testing.assert_allclose(np.array(values) / kn, unit[est], rtol=1e-5)


def test_table_says_what_the_units_are(tmp_path, capsys):
    path = tmp_path / "a.npz"
    gb.square_lattice(4, 4).save(path)
    assert main(["analyze", str(path)]) == 0
    out = capsys.readouterr().out
    assert "(units of kn)" not in out
    assert "force per length" in out and "force per area" in out
    assert "divide these by its out-of-plane thickness" in out


# -- help texts give every default (issue 11 item 6) --------------------------------------
def _subparsers():
    import argparse

    parser = build_parser()
    (action,) = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    return action.choices


@pytest.mark.parametrize("command", list(COMMANDS))
def test_every_default_is_in_the_help(command):
    import argparse

    sub = _subparsers()[command]
    formatter = sub._get_formatter()
    for action in sub._actions:
        if (
            action.default in (None, False, argparse.SUPPRESS)
            or not action.option_strings
            or action.nargs == 0
        ):
            continue
        text = formatter._expand_help(action)
        default = action.default
        shown = {str(default), f"{default:g}" if isinstance(default, float) else str(default)}
        if isinstance(default, (list, tuple)):
            shown |= {",".join(f"{v:g}" if isinstance(v, float) else str(v) for v in default)}
        assert any(s in text for s in shown), (command, action.option_strings, default, text)


@pytest.mark.parametrize("command", list(COMMANDS))
def test_no_default_is_given_twice(command):
    # neither "default" written twice, nor a value in parentheses that the formatter's
    # "(default: X)" repeats: "number of k_omega values (17) (default: 17)"
    sub = _subparsers()[command]
    formatter = sub._get_formatter()
    for action in sub._actions:
        text = formatter._expand_help(action) if action.help else ""
        assert text.count("default") <= 1, (command, action.option_strings, text)
        if isinstance(action.default, (int, float)) and not isinstance(action.default, bool):
            written = re.findall(r"\(([-+0-9.e]+)\)", action.help or "")
            assert not [w for w in written if float(w) == action.default], (command, text)


def test_help_says_spheres_where_dim_3_makes_them():
    commands = _subparsers()
    for command in ("generate", "sweep"):
        sub = commands[command]
        for action in sub._actions:
            text = action.help or ""
            if "disk" in text and action.dest != "dim":
                assert "sphere" in text, (command, action.option_strings, text)
        text = (sub.description or "") + (sub.format_help())
        assert "sphere" in text
    assert "spheres" in COMMANDS["generate"][1]
    assert "2D" in commands["dem"].description


@pytest.mark.parametrize("command", list(COMMANDS))
def test_summary_in_top_level_help_is_the_commands_own(command):
    # ``granbounds --help`` shows the summaries of COMMANDS without importing the commands
    import argparse

    parser = build_parser()
    (action,) = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    helps = {c.dest: c.help for c in action._choices_actions}
    assert helps[command] == COMMANDS[command][1]


def test_help_output_lists_every_command(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["--help"])
    assert exc.value.code == 0
    out = capsys.readouterr().out
    for command, (_, summary) in COMMANDS.items():
        assert command in out
        assert summary.split()[0] in out


def test_unknown_command_is_a_usage_error(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["analyse"])
    assert exc.value.code == 2
    assert "invalid choice" in capsys.readouterr().err


# -- Ctrl-C and file names (issue 13 item 7) ----------------------------------------------
def test_ctrl_c_while_a_command_imports_exits_130_quietly(monkeypatch, capsys):
    import importlib

    real = importlib.import_module

    def interrupted(name, package=None):
        if name.endswith("analyze"):
            raise KeyboardInterrupt
        return real(name, package)

    monkeypatch.setattr(importlib, "import_module", interrupted)
    assert main(["analyze", "whatever.npz"]) == 130
    out, err = capsys.readouterr()
    assert out == "" and "Traceback" not in err


def test_ctrl_c_that_an_import_turns_into_import_error_exits_130(monkeypatch, capsys):
    # NumPy's C extension, interrupted while it loads, reports an ImportError (from
    # PyCapsule_Import, no KeyboardInterrupt in its chain) and every later import of NumPy
    # fails with "cannot load module more than once per process"
    import importlib

    real = importlib.import_module

    def interrupted(name, package=None):
        if name.endswith("analyze"):
            try:
                signal.raise_signal(signal.SIGINT)
            except KeyboardInterrupt:
                pass  # swallowed, as the C extension does
            raise ImportError("cannot load module more than once per process")
        return real(name, package)

    monkeypatch.setattr(importlib, "import_module", interrupted)
    assert main(["analyze", "whatever.npz"]) == 130
    out, err = capsys.readouterr()
    assert out == "" and "Traceback" not in err
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler  # restored


@pytest.mark.slow
def test_sigint_at_any_moment_of_the_first_numpy_import_exits_quietly(tmp_path):
    # the signal goes out at 0-200 ms once the interpreter has started and loaded
    # granbounds.cli (what happens before that is Python's own start-up): dense over the
    # first 60 ms, where NumPy and SciPy load, then sparser
    path = tmp_path / "sq.npz"
    gb.square_lattice(4, 4).save(path)
    code = "import sys; from granbounds.cli import main; print(flush=True); sys.exit(main())"
    delays = [k * 0.0005 for k in range(120)] + [0.08, 0.1, 0.15, 0.2]
    for delay in delays:
        proc = subprocess.Popen(
            [sys.executable, "-c", code, "analyze", str(path), "-q"],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            env=child_env(),
        )
        proc.stdout.readline()  # the interpreter is up
        time.sleep(delay)
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=60)
        err = err.decode(errors="replace")
        # a signal that lands before main() is entered (between the print and the call)
        # is Python's own KeyboardInterrupt in <string>: nothing of granbounds can catch it
        # (seen under load); one inside granbounds must be exit 130 without a traceback
        before_main = proc.returncode == -2 and "granbounds" not in err and "main(" not in err
        assert proc.returncode in (0, 130) or before_main, (delay, proc.returncode, err)
        assert before_main or "Traceback" not in err, (delay, err)


@pytest.fixture(scope="module")
def big_file(tmp_path_factory):
    """An assembly whose analysis lasts about a second (longer than the delays below)."""
    path = tmp_path_factory.mktemp("sigint") / "big.npz"
    gb.random_network(50000, 4.5, seed=4).save(path)
    return path


@pytest.mark.parametrize("delay", [0.0, 0.2, 0.5])
def test_sigint_during_imports_and_analysis_exits_130_without_traceback(big_file, delay):
    path = big_file
    # -X importtime reports each finished import on stderr: the signal is sent once NumPy
    # has loaded, i.e. while the command's own modules are still importing (delay 0)
    proc = subprocess.Popen(
        [sys.executable, "-X", "importtime", "-c", CONSOLE, "analyze", str(path)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        env=child_env(),
    )
    seen = []
    for raw in proc.stderr:
        line = raw.decode(errors="replace")
        seen.append(line)
        if re.search(r"\|\s+numpy\s*$", line):
            break
    time.sleep(delay)
    proc.send_signal(signal.SIGINT)
    out, rest = proc.communicate(timeout=120)
    err = "".join(line for line in rest.decode(errors="replace").splitlines(True))
    err = "\n".join(w for w in err.splitlines() if not w.startswith("import time:"))
    assert proc.returncode == 130, (proc.returncode, err)
    assert "Traceback" not in err and "KeyboardInterrupt" not in err, err


def test_file_name_that_is_not_utf8_prints_safely(tmp_path):
    raw = os.fsencode(tmp_path) + b"/nonutf8_\xff\xfe.npz"
    gb.square_lattice(4, 4).save(os.fsdecode(raw))
    out = subprocess.run(
        [sys.executable.encode(), b"-c", CONSOLE.encode(), b"analyze", raw],
        capture_output=True,
        env=child_env(PYTHONIOENCODING="utf-8:strict", LC_ALL="C.UTF-8"),
    )
    err = out.stderr.decode()
    assert out.returncode == 0, err
    assert "Traceback" not in err
    text = out.stdout.decode("utf-8")  # valid UTF-8 throughout
    assert "nonutf8_\\xff\\xfe.npz" in text
    assert "uniform_strain" in text


def test_missing_non_utf8_file_is_one_line(tmp_path):
    raw = os.fsencode(tmp_path) + b"/missing_\xff.npz"
    out = subprocess.run(
        [sys.executable.encode(), b"-c", CONSOLE.encode(), b"analyze", raw],
        capture_output=True,
        env=child_env(PYTHONIOENCODING="utf-8:strict", LC_ALL="C.UTF-8"),
    )
    err = out.stderr.decode("utf-8")
    assert out.returncode == 1
    assert err.count("\n") == 1 and "Traceback" not in err, err
    assert "missing_\\xff.npz" in err


def test_display_path():
    assert display_path("plain.npz") == "plain.npz"
    assert display_path(os.fsdecode(b"a\xffb.npz")) == "a\\xffb.npz"
    assert display_path(b"c\xfe.npz") == "c\\xfe.npz"
    assert display_path(Path("dir") / "é.npz") == os.path.join("dir", "é.npz")


def test_3d_table_says_force_per_area(tmp_path, capsys):
    path = tmp_path / "c.npz"
    gb.cubic_lattice(3).save(path)
    assert main(["analyze", str(path)]) == 0
    out = capsys.readouterr().out
    assert "force per area, as every 3D" in out and "out-of-plane" not in out


def test_closed_pipe_stops_quietly(tmp_path):
    path = tmp_path / "a.npz"
    gb.random_network(300, 4.5, seed=1).save(path)
    read, write = os.pipe()
    os.close(read)  # the reader is gone before the first byte: every write fails with EPIPE
    proc = subprocess.run(
        [sys.executable, "-c", CONSOLE, "analyze", str(path), "--json", "-"],
        stdout=write,
        stderr=subprocess.PIPE,
        env=child_env(),
    )
    os.close(write)
    assert proc.returncode == 141
    assert proc.stderr == b""


@pytest.mark.parametrize(
    "module, inner, attribute",
    [
        ("numpy.f2py", "numpy.f2py.f2py2e", "run_main"),
        ("numpy.testing", "numpy.testing._private.utils", "assert_allclose"),
        ("numpy.polynomial", "numpy.polynomial.polynomial", "Polynomial"),
    ],
)
def test_command_line_defers_unused_numpy_modules(tmp_path, module, inner, attribute):
    # SciPy's "from numpy import *" imports NumPy's lazy sub-packages (numpy.f2py alone is
    # 0.2 s); the command line registers the unused ones lazily: not executed by a command,
    # still complete when someone uses them
    path = tmp_path / "a.npz"
    gb.square_lattice(4, 4).save(path)
    code = (
        "import sys; sys.argv = ['granbounds', 'analyze', sys.argv[1], '-q']\n"
        "from granbounds.cli import main\n"
        "rc = main()\n"
        f"before = {inner!r} in sys.modules\n"
        f"import {module}\n"
        f"from {module} import {attribute}\n"
        f"print(rc, before, callable({attribute}), {inner!r} in sys.modules)\n"
    )
    out = (
        subprocess.run(
            [sys.executable, "-c", code, str(path)], capture_output=True, text=True, check=True
        )
        .stdout.splitlines()[-1]
        .split()
    )
    assert out == ["0", "False", "True", "True"]


def test_ctrl_c_inside_an_import_lock_callback_is_deferred_not_printed():
    # a KeyboardInterrupt raised in importlib's module-lock weakref callback would be
    # "ignored" with a traceback on standard error (seen once in the sweep above): the
    # handler records it there and lets check_interrupted() raise it
    import types

    from granbounds import cli

    def frame(name, filename):
        code = types.SimpleNamespace(co_name=name, co_filename=filename)
        return types.SimpleNamespace(f_code=code)

    cli._Interrupts.received = False
    cli._on_interrupt(2, frame("cb", "<frozen importlib._bootstrap>"))
    assert cli.interrupted()
    with pytest.raises(KeyboardInterrupt):
        cli.check_interrupted()
    cli._Interrupts.received = False
    with pytest.raises(KeyboardInterrupt):
        cli._on_interrupt(2, frame("cb", "/home/user/analysis.py"))
    cli._Interrupts.received = False


def test_analyze_3d_does_not_load_numba_or_plotting(tmp_path):
    # the base install's numba and matplotlib serve generate, demo, dem, plots and kt = 0
    path = tmp_path / "a3.npz"
    gb.random_network_3d(27, 6.0, seed=1).save(path)
    loaded = modules_after(f"from granbounds.cli import main\nmain(['analyze', {str(path)!r}])")
    assert "scipy" in loaded
    assert not loaded & {"numba", "llvmlite", "matplotlib"}
