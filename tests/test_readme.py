"""The README works line by line in an empty folder: every file a command or a Python
example reads was written by an earlier example, or ships with the sources."""

from __future__ import annotations

import re
import shlex
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text()

#: options whose value is a file a command reads
READS = {"--contacts"}
#: options whose value is a file or directory a command writes
WRITES = {"-o", "--output", "--json", "--out"}
#: options that take one value (so that the value is not taken for a positional argument)
VALUED = {
    "--n", "--gamma", "--seed", "--cv", "--aspect", "--lambda", "--kn", "--kt", "--gap",
    "--solver", "--k-omega", "--forces", "--workers", "--scheduler", "--points", "--min",
    "--max", "--realisations", "--atom-style", "--tol", "--frame", "--timestep",
    "--contact-point", "--pressure", "--contact-law", "--young", "--poisson", "--epsilon",
    "--radius", "--dim", "--density",
} | READS | WRITES  # fmt: skip
TWO_VALUES = {"--box"}


def blocks(language):
    return re.findall(rf"```{language}\n(.*?)```", README, flags=re.S)


def command_lines():
    for block in blocks("sh"):
        for line in block.splitlines():
            line = line.split(" # ")[0].split("|")[0].strip()
            for part in line.split("&&"):
                words = shlex.split(part)
                if words and words[0] == "granbounds":
                    yield words


def parse(words):
    """(command, positional arguments, files read via options, files written)."""
    command, rest = words[1], words[2:]
    positional, reads, writes = [], [], []
    i = 0
    while i < len(rest):
        w = rest[i]
        if w in TWO_VALUES:
            i += 3
            continue
        if w in VALUED:
            value = rest[i + 1]
            (reads if w in READS else writes if w in WRITES else []).append(value)
            i += 2
            continue
        if not w.startswith("-") or w == "-":
            positional.append(w)
        i += 1
    return command, positional, reads, writes


def shipped(path):
    return (ROOT / path).is_file()


def test_every_input_of_the_walk_through_exists_by_then():
    made = set()  # files and directories written so far
    checked = 0
    for words in command_lines():
        command, positional, reads, writes = parse(words)
        if command == "demo":
            out = writes[0] if writes else "granbounds-demo"
            made |= {f"{out}/assembly.npz", f"{out}/analysis.json", f"{out}/assembly.png"}
            continue
        inputs = list(reads)
        if command in ("analyze", "rotation", "dem", "convert"):
            inputs.append(positional[0])
        if command == "convert":
            out = Path(positional[1])
            made |= {str(out), str(out.with_name(f"{out.stem}_contacts{out.suffix}"))}
        made |= {w for w in writes if w != "-"}
        for path in inputs:
            checked += 1
            assert path in made or shipped(path), f"{' '.join(words)}: {path} does not exist yet"
    assert checked >= 10


def test_python_examples_read_only_files_written_before():
    made = {"granbounds-demo/assembly.npz"}  # the first command of the README is the demo
    assert "granbounds demo" in README.split("```")[1]
    for block in blocks("python"):
        for name in re.findall(r"""["']([\w./-]+\.(?:npz|csv|data|txt|dump))["']""", block):
            assert name in made or shipped(name), name


def test_the_readme_names_no_unreachable_example_file():
    # the files of the old walk-through that nothing wrote
    text = "\n".join(blocks("sh") + blocks("python"))
    assert not re.search(r"(?<![\w/-])assembly\.npz", text)


def test_no_placeholder_is_left_for_measured_numbers():
    # issue 21 asked for the README's "GAPPED_NUMBERS" to be replaced by measured values
    assert "GAPPED_NUMBERS" not in README
    assert "-1.51e-3 in G" in README  # YADE minus granbounds at the default point, measured
