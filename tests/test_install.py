"""A light base install: what analyze, generate, convert and demo need, the rest in extras,
and one clear line naming the extra when an optional package is missing."""

from __future__ import annotations

import ast
import os
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

import granbounds as gb
from granbounds.cli import EXTRAS, main

ROOT = Path(__file__).resolve().parents[1]
SRC = str(ROOT / "src")


def project():
    return tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]


def names(requirements):
    """Distribution names of requirement strings, without versions and extras."""
    out = set()
    for req in requirements:
        name = req.split(";")[0]
        for stop in "<>=![ ":
            name = name.split(stop)[0]
        out.add(name.strip().lower())
    return out


def test_base_install_has_no_cluster_or_vtk_packages():
    base = names(project()["dependencies"])
    assert not base & {"dask", "distributed", "meshio"}
    assert {"numpy", "scipy", "numba", "matplotlib", "cvxopt"} <= base
    extras = project()["optional-dependencies"]
    assert names(extras["vtk"]) == {"meshio"}
    assert names(extras["distributed"]) == {"dask"}
    # the dispatcher's hints name extras that exist
    assert set(EXTRAS.values()) <= set(extras)


#: import name -> distribution, for the third-party modules the tests import
DISTRIBUTION = {"meshio": "meshio", "hypothesis": "hypothesis", "pytest": "pytest"}


def test_test_extra_installs_what_the_tests_import():
    imported = set()
    for path in (ROOT / "tests").glob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                imported |= {a.name.split(".")[0] for a in node.names}
            elif isinstance(node, ast.ImportFrom) and node.module and not node.level:
                imported.add(node.module.split(".")[0])
    local = {p.stem for p in (ROOT / "tests").glob("*.py")} | {"granbounds"}
    third_party = imported - set(sys.stdlib_module_names) - local
    project_ = project()
    provided = names(project_["dependencies"]) | names(project_["optional-dependencies"]["test"])
    assert "dask" in provided  # the sweep tests run on a local Dask cluster
    for module in third_party:
        assert DISTRIBUTION.get(module, module) in provided, module


BLOCK = (
    "import sys\n"
    "for name in ('dask', 'distributed', 'meshio'):\n"
    "    sys.modules[name] = None  # importing it raises ModuleNotFoundError\n"
    "from granbounds.cli import main\n"
    "sys.exit(main(sys.argv[1:]))\n"
)


def run_without_extras(*argv, cwd):
    env = dict(os.environ, PYTHONPATH=SRC)
    return subprocess.run(
        [sys.executable, "-c", BLOCK, *argv], capture_output=True, text=True, cwd=cwd, env=env
    )


def test_main_commands_run_without_the_extras(tmp_path):
    out = run_without_extras(
        "generate", "--n", "300", "--gamma", "4.5", "--seed", "2", "-o", "g.npz", cwd=tmp_path
    )
    assert out.returncode == 0, out.stderr
    out = run_without_extras("analyze", "g.npz", cwd=tmp_path)
    assert out.returncode == 0 and "exact_strain" in out.stdout, out.stderr
    out = run_without_extras("convert", "g.npz", "g.csv", cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    out = run_without_extras("convert", "g.npz", "g.data", cwd=tmp_path)
    assert out.returncode == 0, out.stderr


def test_missing_meshio_names_the_extra(tmp_path, monkeypatch, capsys):
    path = tmp_path / "a.npz"
    gb.square_lattice(4, 4).save(path)
    monkeypatch.setitem(sys.modules, "meshio", None)
    code = main(["convert", str(path), str(tmp_path / "a.vtu")])
    err = capsys.readouterr().err
    assert code == 1
    assert err.count("\n") == 1 and "Traceback" not in err
    assert "pip install 'granbounds[vtk]'" in err and "meshio" in err
    assert not (tmp_path / "a.vtu").exists()


def test_missing_distributed_names_the_extra(tmp_path, monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "distributed", None)
    code = main(
        [
            "sweep",
            "--gamma",
            "4.5",
            "--lambda",
            "0.5",
            "--n",
            "200",
            "--out",
            str(tmp_path / "s"),
            "--scheduler",
            "tcp://127.0.0.1:1",
        ]
    )
    err = capsys.readouterr().err
    assert code == 1 and "Traceback" not in err, err
    # (progress output aside) one error line, with the extra to install
    (line,) = [w for w in err.replace("\r", "\n").splitlines() if "error:" in w]
    assert "pip install '.[distributed]' in a checkout" in line
    assert "pip install 'granbounds[distributed]' from a package index" in line


def _boom(*args, **kwargs):
    raise AssertionError("the work started before the optional package was checked")


@pytest.mark.parametrize(
    "module, argv, work",
    [
        ("meshio", ["convert", "{lattice}", "{tmp}/a.vtu"], "granbounds.cli.convert.load_input"),
        (
            "distributed",
            ["sweep", "--out", "{tmp}/s", "--scheduler", "tcp://127.0.0.1:1"],
            "granbounds.study.plan.estimate",
        ),
        (
            "sksparse",
            ["analyze", "{lattice}", "--solver", "cholmod"],
            "granbounds.cli.analyze.load_input",
        ),
        (
            "sksparse",
            ["sweep", "--out", "{tmp}/s", "--solver", "cholmod"],
            "granbounds.study.plan.estimate",
        ),
    ],
)
def test_missing_extra_is_named_before_the_work(tmp_path, monkeypatch, capsys, module, argv, work):
    path = tmp_path / "a.npz"
    gb.square_lattice(4, 4).save(path)
    monkeypatch.setitem(sys.modules, module, None)
    monkeypatch.setattr(work, _boom)
    extra = {"meshio": "vtk", "distributed": "distributed", "sksparse": "cholmod"}[module]
    code = main([w.format(lattice=path, tmp=tmp_path) for w in argv])
    err = capsys.readouterr().err
    assert code == 1 and err.count("\n") == 1 and "Traceback" not in err, err
    assert f"optional package '{module}', which is not installed" in err
    assert f"pip install '.[{extra}]' in a checkout of granbounds" in err
    assert f"pip install 'granbounds[{extra}]' from a package index" in err
    assert not (tmp_path / "s").exists()


@pytest.mark.parametrize("module", ["numba", "matplotlib", "scipy"])
def test_base_dependencies_are_declared(module):
    assert module in names(project()["dependencies"])


def test_every_third_party_import_of_the_package_is_declared():
    """Modules imported anywhere in granbounds come from the base install or an extra."""
    imported = set()
    for path in (ROOT / "src" / "granbounds").rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                imported |= {a.name.split(".")[0] for a in node.names}
            elif isinstance(node, ast.ImportFrom) and node.module and not node.level:
                imported.add(node.module.split(".")[0])
    third_party = imported - set(sys.stdlib_module_names) - {"granbounds"}
    p = project()
    declared = names(p["dependencies"])
    for extra in p["optional-dependencies"].values():
        declared |= names(extra)
    distribution = {"sksparse": "scikit-sparse", "distributed": "dask"}
    for module in third_party:
        assert distribution.get(module, module) in declared, module
