"""The Python examples of the user guide run as printed (an example that calls a name the
library no longer has fails here, not in a user's hands)."""

from __future__ import annotations

import re
import runpy
from pathlib import Path

import pytest

import granbounds as gb

ROOT = Path(__file__).resolve().parents[1]
GUIDE = sorted((ROOT / "docs" / "guide").glob("*.rst"))


def python_blocks(path):
    """The ``.. code-block:: python`` blocks of a reST file, dedented."""
    text = path.read_text()
    out = []
    for m in re.finditer(r"\.\. code-block:: python\n\n((?:   .*\n|\n)+)", text):
        out.append("\n".join(line[3:] for line in m.group(1).splitlines()))
    return out


CASES = [(p.name, i, b) for p in GUIDE for i, b in enumerate(python_blocks(p))]


def test_the_guide_has_python_examples():
    assert len(CASES) >= 3


@pytest.mark.parametrize(("name", "index", "code"), CASES, ids=[f"{c[0]}-{c[1]}" for c in CASES])
def test_guide_example_runs(name, index, code, tmp_path, monkeypatch):
    # the examples read what the tutorial's first command writes: a small stand-in
    monkeypatch.chdir(tmp_path)
    (tmp_path / "granbounds-demo").mkdir()
    gb.random_network(400, 5.0, seed=1, kn=1.0, kt=0.5).save(
        tmp_path / "granbounds-demo" / "assembly.npz"
    )
    script = tmp_path / "example.py"
    script.write_text(code)
    runpy.run_path(str(script), run_name="__main__")
