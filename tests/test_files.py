"""Outputs never replace what is not a regular file, and fail early with the user's path.

Devices are made with ``os.mknod`` (copies of the null and full devices in ``tmp_path``, never
the system's own), so these tests run only as root; named pipes get a reader thread.
"""

from __future__ import annotations

import errno
import json
import os
import stat
import subprocess
import sys
import threading

import pytest

import granbounds as gb
from granbounds.core import files
from granbounds.errors import OutputFileError

root_only = pytest.mark.skipif(
    not hasattr(os, "geteuid") or os.geteuid() != 0, reason="making a device needs root"
)


def make_device(path, minor):
    """A character device of the memory driver: minor 3 is the null device, 7 the full one."""
    try:
        os.mknod(path, stat.S_IFCHR | 0o666, os.makedev(1, minor))
    except PermissionError:  # root in a container without CAP_MKNOD
        pytest.skip("cannot make a device here")
    return path


class Reader:
    """A thread that reads a named pipe to its end."""

    def __init__(self, path):
        self.data = None
        self.thread = threading.Thread(target=self._read, args=(path,), daemon=True)
        self.thread.start()

    def _read(self, path):
        with open(path, "rb") as fh:
            self.data = fh.read()

    def join(self):
        self.thread.join(30)
        assert not self.thread.is_alive()
        return self.data


def no_temporaries(*directories):
    return not [f for d in directories for f in os.listdir(d) if f.startswith(".tmp-")]


@pytest.fixture
def lattice(tmp_path):
    path = tmp_path / "sq.npz"
    gb.square_lattice(4, 4).save(path)
    return path


# -- the library ---------------------------------------------------------------------------
def test_symlink_keeps_pointing_to_its_replaced_target(tmp_path):
    (tmp_path / "data").mkdir()
    target = tmp_path / "data" / "real.json"
    target.write_text("old")
    os.chmod(target, 0o640)
    link = tmp_path / "link.json"
    link.symlink_to(os.path.join("data", "real.json"))
    files.atomic_write_text(link, "new")
    assert link.is_symlink() and os.readlink(link) == os.path.join("data", "real.json")
    assert target.read_text() == "new"
    assert stat.S_IMODE(target.stat().st_mode) == 0o640  # the replaced file's mode kept
    assert no_temporaries(tmp_path, tmp_path / "data")


def test_dangling_symlink_creates_its_target(tmp_path):
    link = tmp_path / "link.json"
    link.symlink_to("made.json")
    files.atomic_write_text(link, "x")
    assert link.is_symlink() and (tmp_path / "made.json").read_text() == "x"


def test_named_pipe_is_written_through(tmp_path):
    fifo = tmp_path / "pipe"
    os.mkfifo(fifo)
    reader = Reader(fifo)
    files.atomic_write_bytes(fifo, b"through the pipe")
    assert reader.join() == b"through the pipe"
    assert stat.S_ISFIFO(os.lstat(fifo).st_mode)
    assert no_temporaries(tmp_path)


def test_descriptor_is_written_at_its_position():
    r, w = os.pipe()
    try:
        target = files.output_target(f"/dev/fd/{w}")
        assert target.kind == "descriptor" and target.fd == w
        files.atomic_write_bytes(f"/dev/fd/{w}", b"abc")
        assert os.read(r, 10) == b"abc"
    finally:
        os.close(r)
        os.close(w)
    assert files.output_target("/dev/stdout").fd == 1
    assert files.output_target("/dev/stderr").kind == "descriptor"


def test_terminal_behind_a_symlink_is_written_through(tmp_path):
    pty = pytest.importorskip("pty")
    master, slave = pty.openpty()
    try:
        link = tmp_path / "tty.json"
        link.symlink_to(os.ttyname(slave))
        assert files.output_target(link).kind == "stream"
        files.atomic_write_bytes(link, b"to the terminal")
        assert os.read(master, 100).startswith(b"to the terminal")
        assert link.is_symlink()
    finally:
        os.close(master)
        os.close(slave)


@root_only
def test_character_device_is_written_through(tmp_path):
    null = make_device(tmp_path / "null", 3)
    files.atomic_write_text(null, "nothing")
    gb.square_lattice(2, 2).save(null)
    assert stat.S_ISCHR(os.lstat(null).st_mode)
    assert no_temporaries(tmp_path)


@root_only
def test_full_device_is_one_error_naming_it(tmp_path):
    full = make_device(tmp_path / "full", 7)
    with pytest.raises(OutputFileError) as info:
        files.atomic_write_text(full, "x" * 10)
    assert info.value.errno == errno.ENOSPC and info.value.filename == str(full)
    assert str(info.value) == f"{full}: cannot write: No space left on device"
    assert stat.S_ISCHR(os.lstat(full).st_mode)


def test_failed_write_names_the_output_not_the_temporary(tmp_path, monkeypatch):
    def full_disk(fd):
        raise OSError(errno.ENOSPC, "No space left on device")

    out = tmp_path / "a.npz"
    out.write_bytes(b"old")
    monkeypatch.setattr(files.os, "fsync", full_disk)
    with pytest.raises(OutputFileError) as info:
        gb.square_lattice(2, 2).save(out)
    assert info.value.filename == str(out) and ".tmp-" not in str(info.value)
    assert out.read_bytes() == b"old" and no_temporaries(tmp_path)


def test_pair_through_symlinks_replaces_both_targets(tmp_path):
    (tmp_path / "real").mkdir()
    for name in ("a.csv", "a_contacts.csv"):
        (tmp_path / "real" / name).write_text("old")
        (tmp_path / name).symlink_to(tmp_path / "real" / name)
    gb.write_assembly(gb.square_lattice(3, 3), tmp_path / "a.csv")
    for name in ("a.csv", "a_contacts.csv"):
        assert (tmp_path / name).is_symlink()
        assert (tmp_path / "real" / name).read_text() != "old"
    assert gb.read_assembly(tmp_path / "a.csv").n_contacts == 18


@pytest.mark.parametrize(
    "make, message",
    [
        (lambda p: p.mkdir() or p, "is a directory"),
        (lambda p: p / "missing" / "out.json", "does not exist"),
        (lambda p: (p.write_text(""), p / "out.json")[1], "is not a directory"),
    ],
)
def test_unwritable_outputs_are_known_up_front(tmp_path, make, message):
    path = make(tmp_path / "x")
    with pytest.raises(OutputFileError, match=message):
        files.check_output_path(path)
    with pytest.raises(OutputFileError, match=message):
        files.atomic_write_text(path, "x")


def in_read_only_mount(directory, code):
    """Run Python ``code`` with ``directory`` a read-only mount (root: a private mount
    namespace of its own, gone with the process); returns the CompletedProcess."""
    script = 'mount -t tmpfs -o ro tmpfs "$0" && exec "$1" -c "$2"'
    argv = ["unshare", "-m", "--propagation", "private", "sh", "-c", script]
    try:
        done = subprocess.run(
            [*argv, str(directory), sys.executable, code], capture_output=True, text=True
        )
    except FileNotFoundError:
        pytest.skip("no unshare(1) to make a read-only mount")
    if done.returncode != 0 and "mount" in done.stderr and "granbounds" not in done.stderr:
        pytest.skip(f"cannot make a read-only mount here: {done.stderr.strip()}")
    return done


def test_read_only_directory_is_known_up_front(tmp_path):
    d = tmp_path / "ro"
    d.mkdir()
    out = str(d / "out.json")
    if os.geteuid() != 0:
        os.chmod(d, 0o555)
        with pytest.raises(OutputFileError, match="not writable"):
            files.check_output_path(out)
        return
    code = f"""
from granbounds.core import files
try:
    files.check_output_path({out!r})
except Exception as exc:
    print(type(exc).__name__, exc)
"""
    done = in_read_only_mount(d, code)
    assert done.stdout == f"OutputFileError {out}: directory {d} is not writable\n", done


# -- the command line ----------------------------------------------------------------------
def test_cli_json_onto_a_named_pipe(tmp_path, run_cli, lattice):
    fifo = tmp_path / "pipe"
    os.mkfifo(fifo)
    reader = Reader(fifo)
    code, _, err = run_cli("analyze", lattice, "--json", fifo, "-q")
    assert code == 0, err
    assert json.loads(reader.join())["n_particles"] == 16
    assert stat.S_ISFIFO(os.lstat(fifo).st_mode)


def test_cli_json_and_generate_onto_a_symlink(tmp_path, run_cli, lattice):
    target = tmp_path / "target.json"
    target.write_text("{}")
    link = tmp_path / "link.json"
    link.symlink_to(target)
    code, _, err = run_cli("analyze", lattice, "--json", link, "-q")
    assert code == 0, err
    assert link.is_symlink() and json.loads(target.read_text())["n_particles"] == 16
    npz_link = tmp_path / "out.npz"
    npz_link.symlink_to(tmp_path / "real.npz")
    code, _, err = run_cli("generate", "--n", 10, "--gamma", 4, "-o", npz_link, "-q")
    assert code == 0, err
    assert npz_link.is_symlink() and gb.Assembly.load(tmp_path / "real.npz").n_particles > 0


@root_only
def test_cli_outputs_onto_devices(tmp_path, run_cli, lattice):
    null = make_device(tmp_path / "null", 3)
    assert run_cli("analyze", lattice, "--json", null, "-q")[0] == 0
    assert run_cli("generate", "--n", 10, "--gamma", 4, "-o", null, "-q")[0] == 0
    assert run_cli("convert", lattice, make_device(tmp_path / "n.data", 3), "-q")[0] == 0
    assert stat.S_ISCHR(os.lstat(null).st_mode)
    assert stat.S_ISCHR(os.lstat(tmp_path / "n.data").st_mode)
    full = make_device(tmp_path / "full", 7)
    code, out, err = run_cli("analyze", lattice, "--json", full, "-q")
    assert code == 1 and "Traceback" not in err
    assert err == f"granbounds analyze: error: {full}: cannot write: No space left on device\n"
    assert stat.S_ISCHR(os.lstat(full).st_mode)


def _boom(*args, **kwargs):
    raise AssertionError("the work started before the outputs were checked")


#: command line with {bad} for the unwritable output, and the work that must not start
COMMANDS = {
    "analyze": (["analyze", "{lattice}", "--json", "{bad}"], "granbounds.cli.analyze.analyze"),
    "generate": (
        ["generate", "--n", "10", "--gamma", "4", "-o", "{bad}"],
        "granbounds.cli.generate.generate_packing",
    ),
    "convert": (["convert", "{lattice}", "{bad}.csv"], "granbounds.cli.convert.load_input"),
    "dem": (["dem", "{lattice}", "--json", "{bad}"], "granbounds.cli.dem.load_input"),
    "demo": (["demo", "--out", "{bad}"], "granbounds.cli.demo.generate_packing"),
    "rotation": (
        ["rotation", "{lattice}", "--out", "{bad}"],
        "granbounds.cli.rotation.load_input",
    ),
    "sweep": (["sweep", "--out", "{bad}", "--n", "100"], "granbounds.study.sweep.run_sweep"),
    "reproduce": (["reproduce", "--out", "{bad}", "--quick"], "granbounds.study.report.reproduce"),
}
#: an output each command writes, and what it is made into
DIRECTORY_OUTPUTS = {"demo": "analysis.json", "rotation": "rotation.json", "sweep": "results.csv"}
DIRECTORY_OUTPUTS["reproduce"] = "report.md"


def _unwritable(tmp_path, command, problem):
    """An output of ``command`` that cannot be written (a directory to mount read-only)."""
    if problem == "read-only":
        ro = tmp_path / "ro"
        ro.mkdir()
        bad = str(ro / "granbounds-out")
        if command in DIRECTORY_OUTPUTS:  # the directory itself cannot be made
            bad = os.path.join(bad, "sub")
        if os.geteuid() != 0:
            os.chmod(ro, 0o555)
        return bad, ro
    if problem == "missing directory":
        bad = str(tmp_path / "missing" / "sub" / "out.json")
        if command in DIRECTORY_OUTPUTS:  # made with its parents: a file stands in the way
            (tmp_path / "file").write_text("")
            bad = str(tmp_path / "file" / "out")
        return bad, None
    bad = str(tmp_path / "out.json")
    os.mkdir(bad)
    if command == "convert":
        os.mkdir(bad + ".csv")
    elif command in DIRECTORY_OUTPUTS:  # one of the files it writes is a directory
        os.mkdir(os.path.join(bad, DIRECTORY_OUTPUTS[command]))
    return bad, None


@pytest.mark.parametrize("command", list(COMMANDS))
@pytest.mark.parametrize("problem", ["directory", "missing directory", "read-only"])
def test_cli_unwritable_output_is_one_line_before_the_work(
    tmp_path, run_cli, lattice, monkeypatch, command, problem
):
    argv, work = COMMANDS[command]
    bad, mount = _unwritable(tmp_path, command, problem)
    words = [w.format(lattice=lattice, bad=bad) for w in argv] + ["-q"]
    if mount is not None and os.geteuid() == 0:  # root writes anywhere but on a read-only mount
        code = f"""
import sys
from unittest import mock
import granbounds.cli as cli
def boom(*args, **kwargs):
    raise AssertionError("the work started before the outputs were checked")
with mock.patch({work!r}, boom), mock.patch("granbounds.study.plan.estimate", boom):
    sys.exit(cli.main({words!r}))
"""
        done = in_read_only_mount(mount, code)
        code, err = done.returncode, done.stderr
    else:
        monkeypatch.setattr(work, _boom)
        monkeypatch.setattr("granbounds.study.plan.estimate", _boom)
        code, _, err = run_cli(*words)
    assert code == 1, err
    assert "Traceback" not in err and len(err.splitlines()) == 1, err
    assert err.startswith(f"granbounds {command}: error: ") and bad in err
    assert ".tmp-" not in err
