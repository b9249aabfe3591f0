"""Hard input (issue 12, items 2-5): hostile and unusual files end in one clean line, broken
assemblies are refused, valid ones are accepted whatever their scale or translation.

Every hostile file is built here, small: a huge member is a small one whose *declared*
size is checked (or the memory limit is lowered), so the tests never need the memory the
files ask for.
"""

from __future__ import annotations

import dataclasses
import io
import json
import os
import re
import struct
import threading
import time
import tracemalloc
import warnings
import zipfile

import numpy as np
import pytest

import granbounds as gb
from granbounds.core import limits
from granbounds.errors import AssemblyError, AssemblyFileError, MemoryLimitError, TopologyError
from granbounds.exchange import read_assembly, write_assembly

DEEP = 100_000  # nesting of the hostile meta texts


# -- building .npz files member by member ------------------------------------------------------
def _npy_bytes(array):
    buf = io.BytesIO()
    np.lib.format.write_array(buf, np.asarray(array), allow_pickle=False)
    return buf.getvalue()


def _npy_declaring(shape, dtype="<f8", data=b"\0" * 64):
    """A ``.npy`` member whose header declares ``shape`` but which holds only ``data``."""
    buf = io.BytesIO()
    header = {"descr": dtype, "fortran_order": False, "shape": tuple(shape)}
    np.lib.format.write_array_header_1_0(buf, header)
    return buf.getvalue() + data


def _write_zip(path, members, method=zipfile.ZIP_DEFLATED):
    """``members``: name -> bytes (or array), written in order."""
    with zipfile.ZipFile(path, "w", compression=method) as zf:
        for name, value in members.items():
            zf.writestr(name, value if isinstance(value, bytes) else _npy_bytes(value))
    return str(path)


def _lattice_members(**changes):
    arrays = gb.square_lattice(4, 4).to_arrays()
    arrays.update(changes)
    return {k + ".npy": v for k, v in arrays.items() if v is not None}


def _patch_member(path, name, flag=None, method=None):
    """Set the general-purpose flag bits and/or method of one member (local and central)."""
    data = bytearray(open(path, "rb").read())
    encoded = name.encode()
    # signature, offset of the flag bits (the method follows), of the name length, of the name
    for signature, flag_at, length_at, name_at in (
        (b"PK\x03\x04", 6, 26, 30),
        (b"PK\x01\x02", 8, 28, 46),
    ):
        at = data.find(signature)
        while at >= 0:
            n = struct.unpack_from("<H", data, at + length_at)[0]
            if bytes(data[at + name_at : at + name_at + n]) == encoded:
                if flag is not None:
                    struct.pack_into("<H", data, at + flag_at, flag)
                if method is not None:
                    struct.pack_into("<H", data, at + flag_at + 2, method)
            at = data.find(signature, at + 4)
    open(path, "wb").write(bytes(data))
    return str(path)


def _corrupt_deflate(path, name):
    """Make the first byte of a member's deflate stream an invalid block type."""
    with zipfile.ZipFile(path) as zf:
        info = zf.getinfo(name)
    data = bytearray(open(path, "rb").read())
    at = info.header_offset
    n, extra = struct.unpack_from("<HH", data, at + 26)
    data[at + 30 + n + extra] = 0xFF  # BFINAL = 1, BTYPE = 11 (reserved)
    open(path, "wb").write(bytes(data))
    return str(path)


def _deep_meta():
    return '{"a": ' + "[" * DEEP + "]" * DEEP + "}"


# -- the hostile .npz files, by name -> builder(tmp_path) -> path
def encrypted(tmp):
    path = _write_zip(tmp / "encrypted.npz", _lattice_members())
    return _patch_member(path, "x.npy", flag=0x1)


def unsupported_method(tmp):
    path = _write_zip(tmp / "method.npz", _lattice_members(), method=zipfile.ZIP_STORED)
    return _patch_member(path, "x.npy", method=99)


def corrupt_deflate(tmp):
    return _corrupt_deflate(_write_zip(tmp / "deflate.npz", _lattice_members()), "x.npy")


def header_rows_1e12(tmp):
    members = _lattice_members(x=None)
    members["x.npy"] = _npy_declaring((10**12, 2))
    return _write_zip(tmp / "rows.npz", members)


def header_5gib(tmp):
    members = _lattice_members(x=None)
    members["x.npy"] = _npy_declaring((5 * 2**30 // 16, 2))  # 5 GiB of float64 declared
    return _write_zip(tmp / "x5gib.npz", members)


def deep_meta_npz(tmp):
    return _write_zip(tmp / "meta.npz", _lattice_members(meta=np.asarray(_deep_meta())))


def _lattice_with_shift(shift, dtype=np.int64):
    a = gb.square_lattice(4, 4)
    s = a.shift.copy()
    s[0] = shift
    return _lattice_members(shift=s.astype(dtype))


def shift_1e9(tmp):
    return _write_zip(tmp / "shift1e9.npz", _lattice_with_shift([10**9, 0]))


def shift_300(tmp):
    return _write_zip(tmp / "shift300.npz", _lattice_with_shift([300, 300]))


def shift_uint64(tmp):
    a = gb.square_lattice(4, 4)
    contacts, shift = a.contacts.copy(), a.shift.copy()
    k = int(np.flatnonzero(shift[:, 0] == 1)[0])  # a bond across the cell along x
    contacts[k], shift[k] = contacts[k, ::-1], -shift[k]  # the same bond, seen from q: -1
    assert (shift < 0).any()
    return _write_zip(
        tmp / "uint64.npz",
        _lattice_members(contacts=contacts, shift=shift.astype(np.int64).view(np.uint64)),
    )


def overlaid_copy(tmp):
    a = gb.square_lattice(4, 4)
    n = a.n_particles
    two = gb.Assembly(
        box=a.box,
        x=np.vstack([a.x, a.x + [0.5, 0.5]]),
        r=np.concatenate([a.r, a.r]),
        contacts=np.vstack([a.contacts, a.contacts + n]),
        shift=np.vstack([a.shift, a.shift]),
    )
    two.save(tmp / "overlaid.npz")
    return str(tmp / "overlaid.npz")


def triangle_across(tmp):
    a = gb.square_lattice(4, 4)
    n = a.n_particles
    three = gb.Assembly(
        box=a.box,
        x=np.vstack([a.x, [[0.5, 0.5], [1.5, 0.5], [1.0, 1.5]]]),
        r=np.concatenate([a.r, [0.3, 0.3, 0.3]]),
        contacts=np.vstack([a.contacts, [[n, n + 1], [n + 1, n + 2], [n + 2, n]]]),
        shift=np.vstack([a.shift, np.zeros((3, 2), np.int64)]),
    )
    three.save(tmp / "triangle.npz")
    return str(tmp / "triangle.npz")


HOSTILE_NPZ = {
    "encrypted": (encrypted, AssemblyFileError, ["x.npy", "encrypted"]),
    "unsupported-method": (unsupported_method, AssemblyFileError, ["x.npy", "method 99"]),
    "corrupt-deflate": (corrupt_deflate, AssemblyFileError, ["x.npy", "invalid block type"]),
    "rows-1e12": (header_rows_1e12, AssemblyFileError, ["x.npy", "(1000000000000, 2)", "TiB"]),
    "x-5GiB": (header_5gib, AssemblyFileError, ["x.npy", "5 GiB", "holds"]),
    "deep-meta": (deep_meta_npz, AssemblyError, ["meta", f"{DEEP + 1} deep"]),
    "shift-1e9": (shift_1e9, AssemblyError, ["contact 0", "[1000000000, 0]", "cell length"]),
    "shift-300": (shift_300, AssemblyError, ["contact 0", "[300, 300]", "cell length"]),
    "shift-uint64": (shift_uint64, AssemblyError, ["'shift'", "18446744073709551615"]),
}


@pytest.mark.parametrize("name", list(HOSTILE_NPZ))
def test_hostile_npz_is_one_clean_error(tmp_path, name):
    build, exc, fragments = HOSTILE_NPZ[name]
    path = build(tmp_path)
    with pytest.raises(exc) as info:
        gb.Assembly.load(path)
    msg = str(info.value)
    assert path in msg and "\n" not in msg
    for frag in fragments:
        assert frag in msg, (frag, msg)


@pytest.mark.parametrize("build", [overlaid_copy, triangle_across])
def test_crossing_clusters_are_refused_before_they_are_dropped(tmp_path, build):
    a = gb.Assembly.load(build(tmp_path))  # the arrays are fine
    if build is triangle_across:
        # a detached cluster: without the crossing test it would be dropped
        pruned, removal = a.without_rattlers(check_planar=False)
        assert removal.n_clusters == 1 and pruned.n_particles == 16
    else:
        # a second spanning network: refused by topology even without the crossing test
        with pytest.raises(TopologyError, match="both wind around the cell"):
            a.without_rattlers(check_planar=False)
    for run in (gb.analyze, a.without_rattlers, gb.solve_fields, gb.certified_bounds):
        with pytest.raises(TopologyError) as info:
            run(a) if run is not gb.solve_fields else run(a, "K")
        msg = str(info.value)
        assert "cross" in msg
        i, j = (int(t) for t in re.match(r"contacts (\d+) \[.*?\] and (\d+) ", msg).groups())
        # the two contacts named cross, one of the lattice and one of the added cluster
        assert i < 32 <= j
        assert _segments_cross(a, i, j)


def _segments_cross(a, i, j):
    """Reference: do contacts i and j cross, with any periodic image of j?"""
    p0, l0 = a.x[a.contacts[i, 0]], a.branch_vectors[i]
    for dx in (-1, 0, 1):
        for dy in (-1, 0, 1):
            p1 = a.x[a.contacts[j, 0]] + np.array([dx, dy]) * a.box
            l1 = a.branch_vectors[j]
            m = np.array([l0, -l1]).T
            if abs(np.linalg.det(m)) < 1e-12:
                continue
            s, t = np.linalg.solve(m, p1 - p0)
            if 1e-9 < s < 1 - 1e-9 and 1e-9 < t < 1 - 1e-9:
                return True
    return False


def test_unneeded_members_are_never_inflated(tmp_path, monkeypatch):
    members = _lattice_members()
    members["junk.npy"] = np.zeros(2**23)  # 64 MiB of zeros, a few kB compressed
    members["broken.npy"] = b"\0" * 4096
    path = _write_zip(tmp_path / "junk.npz", members)
    _corrupt_deflate(path, "broken.npy")
    assert os.path.getsize(path) < 2**20
    monkeypatch.setattr(limits, "memory_limit", 2**24)  # 16 MiB
    tracemalloc.start()
    try:
        a = gb.Assembly.load(path)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert a.n_particles == 16 and peak < 2**22


def test_arrays_larger_than_memory_are_refused_before_inflating(tmp_path, monkeypatch):
    # consistent shapes, 2^22 particles: 64 MiB of x and 32 MiB of r, tiny compressed
    n = 2**22
    members = {
        "box.npy": np.array([4.0, 4.0]),
        "x.npy": np.zeros((n, 2)),
        "r.npy": np.ones(n),
        "contacts.npy": np.zeros((0, 2), np.int64),
        "shift.npy": np.zeros((0, 2), np.int64),
    }
    path = _write_zip(tmp_path / "big.npz", members)
    monkeypatch.setattr(limits, "memory_limit", 2**25)  # 32 MiB
    tracemalloc.start()
    try:
        with pytest.raises(MemoryLimitError) as info:
            gb.Assembly.load(path)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    msg = str(info.value)
    # 96 MiB of arrays plus their float64 working copies; the limit as set
    assert "needs about" in msg and "MiB" in msg and "32 MiB available" in msg, msg
    assert peak < 2**22


def test_mismatched_declared_rows_refused_before_inflating(tmp_path):
    members = _lattice_members(x=None)
    members["x.npy"] = np.zeros((2**22, 2))  # 64 MiB of x for 16 radii
    path = _write_zip(tmp_path / "rows.npz", members)
    tracemalloc.start()
    try:
        with pytest.raises(AssemblyError, match=r"'r'.*16 .*'x'|'x'.*16") as info:
            gb.Assembly.load(path)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert "(16,)" in str(info.value) or "4194304" in str(info.value)
    assert peak < 2**22


def _fifo_with_watchdog(path, seconds=5.0):
    """A named pipe, and a thread that opens its writing end after ``seconds`` (so a reader
    that blocked on it would end, late, instead of hanging the test run)."""
    os.mkfifo(path)

    def release():
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline + 30:
            time.sleep(0.05)
            if time.monotonic() < deadline:
                continue
            try:
                os.close(os.open(path, os.O_WRONLY | os.O_NONBLOCK))
                return
            except OSError:  # no reader (the pipe was refused, as it should be)
                pass

    threading.Thread(target=release, daemon=True).start()
    return str(path)


@pytest.mark.parametrize("suffix", [".npz", ".csv", ".data", ".dump", ".txt"])
def test_named_pipe_is_refused_at_once(tmp_path, suffix):
    path = _fifo_with_watchdog(tmp_path / f"pipe{suffix}")
    t0 = time.monotonic()
    kwargs = {} if suffix in (".npz", ".data") else {"contacts": path}
    with pytest.raises(AssemblyFileError) as info:
        read_assembly(path, **kwargs)
    assert time.monotonic() - t0 < 2.0
    assert "named pipe" in str(info.value) and path in str(info.value)


# -- text formats
def _written(tmp, fmt, a=None):
    a = gb.square_lattice(4, 4) if a is None else a
    ext = {"csv": ".csv", "lammps": ".data", "dump": ".dump", "yade": ".txt"}[fmt]
    files = write_assembly(a, tmp / f"a{ext}")
    return files


def _edit(path, old, new, count=1):
    text = open(path, encoding="utf-8").read()
    assert old in text, (old, text[:300])
    open(path, "w", encoding="utf-8").write(text.replace(old, new, count))


def csv_deep_meta(tmp):
    p, _ = _written(tmp, "csv")
    text = open(p).read().splitlines()
    text = [("# meta: " + _deep_meta()) if t.startswith("# meta:") else t for t in text]
    open(p, "w").write("\n".join(text) + "\n")
    return p


def lammps_deep_meta(tmp):
    (p,) = _written(tmp, "lammps")
    text = open(p).read().split("\n", 1)
    open(p, "w").write("title; granbounds meta: " + _deep_meta() + "\n" + text[1])
    return p


def yade_deep_meta(tmp):
    p, _ = _written(tmp, "yade")
    text = open(p).read().splitlines()
    text = [("# meta: " + _deep_meta()) if t.startswith("# meta:") else t for t in text]
    open(p, "w").write("\n".join(text) + "\n")
    return p


def csv_shift_1e12(tmp):
    p, c = _written(tmp, "csv")
    lines = open(c).read().splitlines()
    k = next(i for i, t in enumerate(lines) if t[:1].isdigit())
    fields = lines[k].split(",")
    fields[2] = "1e12"
    lines[k] = ",".join(fields)
    open(c, "w").write("\n".join(lines) + "\n")
    return p


def csv_integer_out_of_range(tmp):
    p, c = _written(tmp, "csv")
    lines = open(c).read().splitlines()
    k = next(i for i, t in enumerate(lines) if t[:1].isdigit())
    fields = lines[k].split(",")
    fields[3] = "1e300"
    lines[k] = ",".join(fields)
    open(c, "w").write("\n".join(lines) + "\n")
    return p


def dump_x_twice(tmp):
    p, _ = _written(tmp, "dump")
    _edit(p, "ITEM: ATOMS id type x y z radius", "ITEM: ATOMS id type x y x radius")
    return p


def dump_entries_twice(tmp):
    p, c = _written(tmp, "dump")
    _edit(c, "ITEM: ENTRIES batom1 batom2", "ITEM: ENTRIES batom1 batom1")
    return p


def yade_format_twice(tmp):
    p, _ = _written(tmp, "yade")
    _edit(p, "#format x_y_z_r", "#format x_y_x_r")
    return p


HOSTILE_TEXT = {
    "csv-deep-meta": (csv_deep_meta, ["line 2", "meta", f"{DEEP + 1} deep"]),
    "lammps-deep-meta": (lammps_deep_meta, ["line 1", "meta", f"{DEEP + 1} deep"]),
    "yade-deep-meta": (yade_deep_meta, ["line 3", "meta", f"{DEEP + 1} deep"]),
    "csv-shift-1e12": (csv_shift_1e12, ["_contacts.csv: line 6", "1e+12", "cell length"]),
    "csv-int-range": (csv_integer_out_of_range, ["_contacts.csv: line 6", "out of range"]),
    "dump-x-twice": (dump_x_twice, ["line 9", "column 'x' appears twice"]),
    "dump-entries-twice": (dump_entries_twice, ["column 'batom1' appears twice"]),
    "yade-format-twice": (yade_format_twice, ["line 1", "column 'x' appears twice"]),
}


@pytest.mark.parametrize("name", list(HOSTILE_TEXT))
def test_hostile_text_file_is_one_clean_error(tmp_path, name):
    build, fragments = HOSTILE_TEXT[name]
    path = build(tmp_path)
    with pytest.raises(AssemblyFileError) as info:
        read_assembly(path)
    msg = str(info.value)
    assert "\n" not in msg
    for frag in fragments:
        assert frag in msg, (frag, msg)


def test_csv_with_bom_and_quoted_headers_is_read(tmp_path):
    a = gb.random_network(40, 4.5, seed=3)
    p, c = _written(tmp_path, "csv", a)
    _edit(p, "x,y,r\n", '"x","y","r"\n')
    _edit(c, "p,q,sx,sy\n", '"p", "q","sx","sy"\n')
    for f in (p, c):
        raw = open(f, "rb").read()
        open(f, "wb").write(b"\xef\xbb\xbf" + raw)  # the UTF-8 BOM spreadsheets write
    # a quoted number is standard CSV too
    lines = open(p).read().splitlines()
    k = next(i for i, t in enumerate(lines) if t[:1].isdigit() or t[:1] == "-")
    fields = lines[k].split(",")
    lines[k] = ",".join([f'"{fields[0]}"'] + fields[1:])
    open(p, "w").write("\n".join(lines) + "\n")
    b = read_assembly(p, allow_overlaps=True)  # a random network's radii are no packing
    for name in ("box", "x", "r", "contacts", "shift"):
        np.testing.assert_array_equal(getattr(b, name), getattr(a, name))


def test_shifts_of_wrapped_csv_positions_are_bounded_after_wrapping(tmp_path):
    # every centre moved by whole cells and the shifts compensating: a valid file
    a = gb.square_lattice(4, 4)
    moved = np.arange(16)[:, None] * np.array([[3, -2]])
    x = a.x + moved * a.box
    s = a.shift + moved[a.contacts[:, 0]] - moved[a.contacts[:, 1]]
    b = gb.Assembly(box=a.box, x=x, r=a.r, contacts=a.contacts, shift=s)
    np.testing.assert_allclose(b.branch_vectors, a.branch_vectors, atol=1e-12)
    np.testing.assert_array_equal(b.shift, a.shift)
    assert (b.x >= 0).all() and (b.x < b.box).all()


def test_integer_fields_from_uint64_in_range_are_accepted():
    a = gb.square_lattice(4, 4)
    b = gb.Assembly(box=a.box, x=a.x, r=a.r, contacts=a.contacts.astype(np.uint64), shift=a.shift)
    np.testing.assert_array_equal(b.contacts, a.contacts)


def test_position_far_beyond_the_cell_is_refused():
    a = gb.square_lattice(4, 4)
    x = a.x.copy()
    x[3, 1] = 1e300
    with pytest.raises(AssemblyError, match="particle 3 .*round-off"):
        gb.Assembly(box=a.box, x=x, r=a.r, contacts=a.contacts, shift=a.shift)


# -- meta limits
def test_meta_depth_and_size_caps():
    assert limits.json_depth('{"a": [1, {"b": "[[[[\\"[["}]}') == 3  # brackets in strings
    assert limits.json_depth('"\\\\"[[]]') == 2  # an escaped backslash ends the string
    assert limits.load_json("[" * 64 + "]" * 64) == eval("[" * 64 + "]" * 64)  # noqa: S307
    with pytest.raises(limits.JSONLimitError, match="65 deep"):
        limits.load_json("[" * 65 + "]" * 65)
    with pytest.raises(limits.JSONLimitError, match="MiB of JSON"):
        limits.load_json(json.dumps({"s": "x" * (limits.MAX_META_BYTES + 1)}))
    a = gb.square_lattice(2, 2)
    with pytest.raises(AssemblyError, match="meta"):
        dataclasses.replace(a, meta=_deep_meta())


# -- valid input accepted
def _moduli(result):
    return np.array([[getattr(m, e) for e in gb.ESTIMATES] for m in result.moduli.values()])


@pytest.fixture(scope="module")
def network():
    a = gb.random_network(60, 4.5, seed=1)
    return a, _moduli(gb.analyze(a))


def test_translated_by_1e8_is_the_same_assembly(network):
    a, base = network
    t = dataclasses.replace(a, x=a.x + 1e8)
    assert (t.x >= 0).all() and (t.x < t.box).all()
    # the shifts absorb the whole cells removed: the same branch vectors to round-off
    np.testing.assert_allclose(t.branch_vectors, a.branch_vectors, rtol=0, atol=1e-7)
    # the positions carry the round-off of 1e8 (1.5e-8), relative to a cell of ~8
    np.testing.assert_allclose(_moduli(gb.analyze(t)), base, rtol=1e-7)


@pytest.mark.parametrize("numpy_max", [10**9, 0])
@pytest.mark.parametrize("scale", [1e-160, 1e155])
def test_scaled_crossing_is_found(monkeypatch, scale, numpy_max):
    monkeypatch.setattr("granbounds.core.crossings.NUMPY_CROSSING_MAX_CONTACTS", numpy_max)
    a = gb.square_lattice(4, 4)
    bad = gb.Assembly(
        box=a.box * scale,
        x=np.vstack([a.x, [[0.5, 0.5], [1.5, 0.5]]]) * scale,
        r=np.concatenate([a.r, [0.3, 0.3]]) * scale,
        contacts=np.vstack([a.contacts, [[16, 17]]]),
        shift=np.vstack([a.shift, [[0, 0]]]),
    )
    with pytest.raises(TopologyError, match=r"contacts \d+ \[4, 5\] and 32 \[16, 17\] cross"):
        gb.core.crossings.check_no_crossings(bad)


@pytest.mark.parametrize("scale", [1e-160, 1e155])
def test_scaled_assembly_gives_the_same_moduli(network, scale):
    # 2D moduli are force per length, like kn: with kn fixed they do not change with scale
    a, base = network
    s = dataclasses.replace(a, x=a.x * scale, r=a.r * scale, box=a.box * scale)
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)  # no overflow or underflow on the way
        faces = gb.polygons(s)
        result = gb.analyze(s)
    assert faces.n_polygons == gb.polygons(a).n_polygons
    np.testing.assert_allclose(_moduli(result), base, rtol=1e-10)
    assert result.diagnostics["bound_chain"]["holds"]


def test_bond_of_one_cell_length_is_accepted():
    # a one-particle square lattice: each particle bonded to its own image, |l| = L exactly
    a = gb.square_lattice(1, 1)
    assert np.allclose(np.abs(a.branch_vectors).max(axis=0), a.box)
    assert gb.polygons(a).n_polygons == 1


def test_bond_longer_than_the_cell_is_refused():
    # one particle, bonds (1, 0) and (2, 1): a valid lattice basis, but a bond two cells long
    with pytest.raises(AssemblyError, match=r"contact 1 .*spans 2 cell lengths along x"):
        gb.Assembly(box=[1, 1], x=[[0.5, 0.5]], r=[0.5], contacts=[[0, 0], [0, 0]],
                    shift=[[1, 0], [2, 1]])  # fmt: skip


@pytest.mark.parametrize("numpy_max", [10**9, 0])  # the NumPy grid, the compiled walk
def test_long_contact_crossing_found_without_tiling(monkeypatch, numpy_max):
    monkeypatch.setattr("granbounds.core.crossings.NUMPY_CROSSING_MAX_CONTACTS", numpy_max)
    # a contact spanning the whole cell of a 12 x 12 lattice crosses 11 bonds across it
    a = gb.square_lattice(12, 12)
    n = a.n_particles
    bad = gb.Assembly(
        box=a.box,
        x=np.vstack([a.x, [[0.5, 5.5]]]),
        r=np.concatenate([a.r, [0.3]]),
        contacts=np.vstack([a.contacts, [[n, n]]]),
        shift=np.vstack([a.shift, [[1, 0]]]),
    )
    with pytest.raises(TopologyError, match="cross"):
        gb.polygons(bad)


# -- memory for generation
def test_generate_refuses_more_than_memory():
    from granbounds.planar.packing import generate_packing

    with pytest.raises(MemoryLimitError, match=r"1,000,000,000 disks needs about .* TiB"):
        generate_packing(10**9, 4.5)


# -- the command line: one line, non-zero exit, no traceback, for every hostile file
ALL_HOSTILE = {**{k: v[0] for k, v in HOSTILE_NPZ.items()}}
ALL_HOSTILE.update({k: v[0] for k, v in HOSTILE_TEXT.items()})
#: readable files of broken assemblies: converted as they are, refused by analyze
CROSSING = {"overlaid": overlaid_copy, "triangle": triangle_across}


@pytest.mark.parametrize("name", list(ALL_HOSTILE) + list(CROSSING))
def test_cli_hostile_file_is_one_line(tmp_path, run_cli, name):
    src = tmp_path / "in"
    src.mkdir()
    path = {**ALL_HOSTILE, **CROSSING}[name](src)
    out = tmp_path / "out"
    out.mkdir()
    runs = [] if name in CROSSING else [("convert", path, out / "b.npz")]
    if path.endswith(".npz"):
        runs.append(("analyze", path))
    for argv in runs:
        code, stdout, err = run_cli(*argv)
        assert code != 0, (argv, stdout)
        assert "Traceback" not in err
        assert len(err.strip().splitlines()) == 1, err
        assert err.startswith(f"granbounds {argv[0]}: error:"), err


@pytest.mark.parametrize("command", ["analyze", "convert"])
def test_cli_named_pipe_is_one_line(tmp_path, run_cli, command):
    path = _fifo_with_watchdog(tmp_path / "pipe.npz")
    argv = [command, path] + ([str(tmp_path / "b.csv")] if command == "convert" else [])
    t0 = time.monotonic()
    code, _, err = run_cli(*argv)
    assert time.monotonic() - t0 < 2.0
    assert code != 0 and "named pipe" in err and len(err.strip().splitlines()) == 1


@pytest.mark.parametrize("n", ["1000000000000", "1000000000"])
def test_cli_generate_beyond_memory_is_one_line(tmp_path, run_cli, n):
    code, _, err = run_cli("generate", "--n", n, "--gamma", "4.5", "-o", tmp_path / "g.npz")
    assert code != 0 and "Traceback" not in err
    assert len(err.strip().splitlines()) == 1 and "memory" in err and "available" in err
    assert not (tmp_path / "g.npz").exists()


def test_oversized_meta_member_refused_before_inflating(tmp_path):
    text = '{"s": "' + "x" * (limits.MAX_META_BYTES + 1) + '"}'  # 4 MiB of text, as U4: 16 MiB
    path = _write_zip(tmp_path / "meta.npz", _lattice_members(meta=np.asarray(text)))
    del text
    assert os.path.getsize(path) < 2**20
    tracemalloc.start()
    try:
        with pytest.raises(AssemblyFileError, match="'meta' holds 16 MiB"):
            gb.Assembly.load(path)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 2**22


def test_npy_members_of_every_format_version_and_layout_are_read(tmp_path):
    a = gb.square_lattice(4, 4)
    for k, (version, x) in enumerate(
        [((3, 0), a.x), ((2, 0), a.x), (None, a.x.astype(">f8")), (None, np.asfortranarray(a.x))]
    ):
        buf = io.BytesIO()
        np.lib.format.write_array(buf, x, version=version, allow_pickle=False)
        members = _lattice_members(x=None)
        members["x.npy"] = buf.getvalue()
        b = gb.Assembly.load(_write_zip(tmp_path / f"v{k}.npz", members))
        np.testing.assert_array_equal(b.x, a.x)


def test_negative_declared_dimension_is_refused(tmp_path):
    members = _lattice_members(x=None)
    members["x.npy"] = _npy_declaring((-5, 2))
    path = _write_zip(tmp_path / "neg.npz", members)
    with pytest.raises(AssemblyFileError, match=r"x.npy declares a negative dimension"):
        gb.Assembly.load(path)


@pytest.mark.parametrize("offset", [0.0, 1e-12])
def test_second_network_on_top_of_the_first_is_refused(offset):
    # an exact (or nearly exact) second copy: no contact crosses another by the geometric
    # test (they lie on each other), but two clusters winding around one torus cannot be
    # disjoint in a planar drawing
    a = gb.square_lattice(4, 4)
    n = a.n_particles
    two = gb.Assembly(
        box=a.box,
        x=np.vstack([a.x, a.x + offset]),
        r=np.concatenate([a.r, a.r]),
        contacts=np.vstack([a.contacts, a.contacts + n]),
        shift=np.vstack([a.shift, a.shift]),
    )
    with pytest.raises(TopologyError, match=r"particles 0 and 16 both wind around the cell"):
        gb.analyze(two)


def test_detached_cluster_that_winds_in_a_spanning_network_is_refused():
    # a chain along x of the 4 x 4 square lattice's images laid at y = 0.5 between rows:
    # it crosses every vertical bond, and it also winds, so both checks see it
    a = gb.square_lattice(4, 4)
    n = a.n_particles
    ring = np.arange(4)
    b = gb.Assembly(
        box=a.box,
        x=np.vstack([a.x, np.stack([ring + 0.5, np.full(4, 0.5)], 1)]),
        r=np.concatenate([a.r, np.full(4, 0.2)]),
        contacts=np.vstack([a.contacts, np.stack([n + ring, n + (ring + 1) % 4], 1)]),
        shift=np.vstack([a.shift, np.stack([ring == 3, 0 * ring], 1).astype(np.int64)]),
    )
    with pytest.raises(TopologyError, match="wind around the cell|cross"):
        gb.analyze(b)
    with pytest.raises(TopologyError, match="wind around the cell"):
        b.without_rattlers(check_planar=False)


def test_cli_unforeseen_out_of_memory_is_one_line(tmp_path, run_cli, monkeypatch):
    path = tmp_path / "a.npz"
    gb.square_lattice(4, 4).save(path)

    def exhausted(*args, **kwargs):
        raise MemoryError("Unable to allocate 7.28 TiB for an array")

    monkeypatch.setattr("granbounds.analysis.problem.particle_network", exhausted)
    code, _, err = run_cli("analyze", path)
    assert code == 1 and "Traceback" not in err and len(err.strip().splitlines()) == 1
    assert "out of memory (Unable to allocate 7.28 TiB" in err


# -- the same rules in 3D
def test_3d_long_shift_refused_and_translation_wrapped():
    from granbounds.core.lattice import cubic_lattice

    a = cubic_lattice(3)
    s = a.shift.copy()
    s[0] = [0, 0, 10**9]
    with pytest.raises(AssemblyError, match=r"contact 0 .*spans 1e\+09 cell lengths along z"):
        dataclasses.replace(a, shift=s)
    t = dataclasses.replace(a, x=a.x + 1e8)
    assert (t.x >= 0).all() and (t.x < t.box).all()
    np.testing.assert_allclose(t.branch_vectors, a.branch_vectors, atol=1e-7)
    np.testing.assert_allclose(gb.analyze(t).stiffness_tensor, gb.analyze(a).stiffness_tensor)


def test_3d_interpenetrating_networks_are_not_called_crossing():
    # two simple cubic networks, one at the body centres of the other (as in CsCl): in 3D
    # they need not meet, so neither the crossing nor the winding rule applies
    from granbounds.core.lattice import cubic_lattice

    a = cubic_lattice(3)
    n = a.n_particles
    two = gb.Assembly(
        box=a.box,
        x=np.vstack([a.x, a.x + 0.5]),
        r=np.concatenate([a.r, a.r]) * 0.5,
        contacts=np.vstack([a.contacts, a.contacts + n]),
        shift=np.vstack([a.shift, a.shift]),
    )
    pruned, removal = two.without_rattlers()
    # both span the cell: both carry load, neither is a detached cluster (issue 20, item 4)
    assert pruned.n_particles == 2 * n and removal.n_clusters == 0
    assert removal.spanning_clusters == 2


def test_available_memory_respects_a_container_limit(tmp_path, monkeypatch):
    (tmp_path / "max").write_text(f"{2**30}\n")
    (tmp_path / "current").write_text(f"{2**28}\n")
    monkeypatch.setattr(limits, "_CGROUP", ((str(tmp_path / "max"), str(tmp_path / "current")),))
    assert limits.available_memory() <= 3 * 2**28
    (tmp_path / "max").write_text("max\n")  # cgroup v2 without a limit
    assert limits.available_memory() > 0
    monkeypatch.setattr(limits, "memory_limit", 12345)
    assert limits.available_memory() == 12345


# -- round 3 (issue 20): broken files refused, bad lines found early -------------------------
EXCHANGE = os.path.join(os.path.dirname(__file__), "data", "exchange")


def _one_line(run_cli, *argv):
    code, _, err = run_cli(*argv)
    assert code != 0 and "Traceback" not in err and len(err.strip().splitlines()) == 1, err
    return err


@pytest.mark.parametrize("ext", ["data", "dump", "txt", "csv"])
def test_cell_too_short_wraps_spheres_onto_each_other_and_is_refused(tmp_path, run_cli, ext):
    # the 6 x 6 x 6 cubic lattice (spacing 1) read with half its height: the layers z = 3, 4,
    # 5 wrap onto z = 0, 1, 2, every sphere on another (the moduli would double), while every
    # bond is still a unit step
    from granbounds.core.lattice import cubic_lattice

    a = cubic_lattice(6)
    files = write_assembly(a, tmp_path / f"a.{ext}")
    kwargs = {"box": (6.0, 6.0, 3.0)}
    if ext == "data":
        text = open(files[0]).read()
        assert "0.0 6.0 zlo zhi" in text
        open(files[0], "w").write(text.replace("0.0 6.0 zlo zhi", "0.0 3.0 zlo zhi"))
        kwargs = {}
    with pytest.raises(AssemblyFileError) as info:
        read_assembly(files[0], **kwargs)
    message = str(info.value)
    # 6 x 6 columns, three coincident pairs each; the worst overlaps by 2 radii (distance 0)
    assert "108 pairs of particles overlap by more than 0.5 of the smaller radius" in message
    ids = re.search(r"the worst, [a-zA-Z -]*?(\d+) and (\d+).*?, by 2 \(centres 0 apart", message)
    assert ids, message
    # the ids of the file: LAMMPS atom-IDs are index + 1, the other formats 0-based rows;
    # the two are one column of the lattice (index 36 i + 6 j + k), three layers apart
    assert abs(int(ids[1]) - int(ids[2])) == 3
    argv = ["analyze", files[0]] + ([] if ext == "data" else ["--box", "6", "6", "3"])
    assert "108 pairs of particles overlap" in _one_line(run_cli, *argv)
    # a network whose radii are no packing is read when asked for
    b = read_assembly(files[0], allow_overlaps=True, **kwargs)
    assert b.n_particles == 216 and np.ptp(b.x[:, 2]) == 2.0


def _with_bond_coeffs(tmp, section):
    """The hand-written 3x3 lattice data file with a Bond Coeffs section before its Atoms.

    Returns the path and the 1-based line of the section's first coefficient line.
    """
    text = open(os.path.join(EXCHANGE, "lattice_hybrid.data")).read()
    at = text.index("Atoms # hybrid sphere bond")
    path = tmp / "b.data"
    path.write_text(text[:at] + section + "\n" + text[at:])
    return path, text.count("\n", 0, at) + 3


def test_bond_coeffs_twice_for_one_type_names_both_lines(tmp_path, run_cli):
    path, first = _with_bond_coeffs(tmp_path, "Bond Coeffs # harmonic\n\n1 1.5 1\n1 9 1\n")
    with pytest.raises(AssemblyFileError) as info:
        read_assembly(path)
    message = str(info.value)
    assert message.startswith(f"{path}: line {first + 1}: ")
    assert f"bond type 1 (the first is line {first})" in message
    assert "second 'Bond Coeffs' line" in _one_line(run_cli, "analyze", path)


def test_short_hybrid_bond_coeffs_line_is_one_clean_error(tmp_path, run_cli):
    path, first = _with_bond_coeffs(tmp_path, "Bond Coeffs # hybrid\n\n1\n")
    with pytest.raises(AssemblyFileError, match=f"b.data: line {first}: a 'Bond Coeffs # hybrid'"):
        read_assembly(path)
    err = _one_line(run_cli, "analyze", path)
    assert f"line {first}" in err and "'type style coefficients...'" in err
    path, first = _with_bond_coeffs(tmp_path, "Bond Coeffs # hybrid\n\n1 harmonic\n")
    with pytest.raises(AssemblyFileError, match=f"line {first}: bond style harmonic needs 2"):
        read_assembly(path)


def _garbage_contacts(tmp, fmt, n_lines):
    """A good particles file and a contacts file of one good line then ``n_lines`` of garbage.

    Returns the particles file and the 1-based line of the first bad line.
    """
    files = write_assembly(
        gb.square_lattice(4, 4), tmp / {"yade": "a.txt", "csv": "a.csv", "dump": "a.dump"}[fmt]
    )
    head = {
        "yade": "0 1\n",
        "csv": "p,q\n0,1\n",
        "dump": "ITEM: TIMESTEP\n0\nITEM: NUMBER OF ENTRIES\n1\nITEM: BOX BOUNDS pp pp pp\n"
        "0 4\n0 4\n-0.5 0.5\nITEM: ENTRIES batom1 batom2\n1 2\n",
    }[fmt]
    with open(files[1], "w") as f:  # two-letter lines: no string of them is shared
        f.write(head + "ab\n" * n_lines)
    return files[0], head.count("\n") + 1


@pytest.mark.parametrize("fmt", ["yade", "csv", "dump"])
def test_garbage_contacts_file_stops_at_its_first_bad_line_in_bounded_memory(tmp_path, fmt):
    # the whole file was split into lines before any was parsed: 4 million lines of 'ab'
    # (12 MB) took 240 MiB, and 10^8 of them more than 4 GiB; read in chunks, the first bad
    # chunk ends the reading, whatever the length of the file
    peaks = []
    for n_lines in (10**6, 4 * 10**6):
        path, bad = _garbage_contacts(tmp_path, fmt, n_lines)
        tracemalloc.start()
        try:
            with pytest.raises(AssemblyFileError, match=f"line {bad}: "):
                read_assembly(path)
            peaks.append(tracemalloc.get_traced_memory()[1])
        finally:
            tracemalloc.stop()
    assert max(peaks) < 24 * 2**20, peaks
    assert peaks[1] < 1.5 * peaks[0] + 2**20, peaks  # not growing with the file


@pytest.mark.parametrize("fmt", ["yade", "csv"])
def test_a_comment_about_a_box_is_not_the_box(tmp_path, fmt):
    files = write_assembly(
        gb.square_lattice(3, 3), tmp_path / f"a.{'txt' if fmt == 'yade' else 'csv'}"
    )
    text = open(files[0]).read()
    assert "# box: 3.0 3.0\n" in text
    open(files[0], "w").write(text.replace("# box: 3.0 3.0\n", "# box of glass beads, run 12\n"))
    with pytest.raises(AssemblyFileError, match="the periodic cell is unknown"):
        read_assembly(files[0])
    # the comment next to a real '# box:' line, before it
    open(files[0], "w").write(
        text.replace("# box: 3.0 3.0\n", "# box of glass beads, run 12\n# box: 3.0 3.0\n")
    )
    np.testing.assert_array_equal(read_assembly(files[0]).box, [3.0, 3.0])


def test_atom_style_contradicting_the_file_is_refused(tmp_path, run_cli):
    # the file says 'hybrid sphere bond' (diameter before molecule); read as 'hybrid bond
    # sphere' the density column would give every radius 0.5, atom 5's 0.6 lost silently
    path = os.path.join(EXCHANGE, "lattice_hybrid.data")
    assert read_assembly(path).r[4] == 0.6
    with pytest.raises(AssemblyFileError) as info:
        read_assembly(path, atom_style="hybrid bond sphere")
    message = str(info.value)
    assert "line 17: the file says 'Atoms # hybrid sphere bond'" in message
    assert "'hybrid bond sphere'" in message
    err = _one_line(run_cli, "analyze", path, "--atom-style", "bpm/sphere")
    assert "the file says 'Atoms # hybrid sphere bond'" in err
    # the file's own style, spelt otherwise, and a bare 'Atoms # hybrid' completed: read
    assert read_assembly(path, atom_style="hybrid  Sphere bond").r[4] == 0.6
    bare = os.path.join(EXCHANGE, "lammps_lattice_hybrid.data")
    assert read_assembly(bare, atom_style="hybrid sphere bond").r[4] == 0.6
    with pytest.raises(AssemblyFileError, match="the file says 'Atoms # hybrid'"):
        read_assembly(bare, atom_style="sphere")
