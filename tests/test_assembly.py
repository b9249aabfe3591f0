"""The assembly data object and its ``.npz`` file: validation of every bad input (issue item
7), removal of rattlers and detached clusters, derived quantities, save/load."""

import os

import numpy as np
import pytest
from conftest import (
    BAD_ARRAYS,
    BAD_TOPOLOGY,
    arrays_of,
    square_with_rattler_and_cluster,
    triangular_with_dangling,
    write_npz,
)
from hypothesis import given, settings
from hypothesis import strategies as st

import granbounds as gb
from granbounds import errors


def _check(exc_info, name, fragments, path=None):
    assert type(exc_info.value).__name__ == name
    msg = str(exc_info.value)
    for frag in fragments:
        assert frag in msg, (frag, msg)
    if path is not None:
        assert str(path) in msg


@pytest.mark.parametrize("case", BAD_ARRAYS, ids=[c[0] for c in BAD_ARRAYS])
def test_bad_file_arrays(tmp_path, case):
    name, build, exc, fragments = case
    path = write_npz(tmp_path / f"{name}.npz", build())
    with pytest.raises(errors.AssemblyError) as info:
        gb.Assembly.load(path)
    _check(info, exc, fragments, path)


# a missing array is a file problem only; the rest are caught by the constructor too
BAD_VALUES = [c for c in BAD_ARRAYS if c[2] != "AssemblyFileError"]


@pytest.mark.parametrize("case", BAD_VALUES, ids=[c[0] for c in BAD_VALUES])
def test_bad_arrays_in_constructor(case):
    name, build, exc, fragments = case
    with pytest.raises(errors.AssemblyError) as info:
        gb.Assembly(**build())
    _check(info, exc, fragments)


@pytest.mark.parametrize("case", BAD_TOPOLOGY, ids=[c[0] for c in BAD_TOPOLOGY])
def test_bad_topology(tmp_path, case):
    name, build, exc, fragments = case
    path = write_npz(tmp_path / f"{name}.npz", build())
    a = gb.Assembly.load(path)  # the arrays are fine
    with pytest.raises(errors.TopologyError) as info:
        gb.analyze(a)
    _check(info, exc, fragments)


def test_not_a_zip_file(tmp_path):
    path = tmp_path / "text.npz"
    path.write_text("this is not a zip archive\n")
    with pytest.raises(errors.AssemblyFileError) as info:
        gb.Assembly.load(path)
    assert str(path) in str(info.value) and "not a readable .npz" in str(info.value)


def test_truncated_npz(tmp_path):
    good = tmp_path / "good.npz"
    gb.square_lattice(4, 4).save(good)
    path = tmp_path / "truncated.npz"
    path.write_bytes(good.read_bytes()[:200])
    with pytest.raises(errors.AssemblyFileError) as info:
        gb.Assembly.load(path)
    assert str(path) in str(info.value)


def test_missing_file(tmp_path):
    path = tmp_path / "nowhere.npz"
    with pytest.raises(errors.AssemblyFileError, match="no such file"):
        gb.Assembly.load(path)


def test_directory(tmp_path):
    with pytest.raises(errors.AssemblyFileError, match="directory"):
        gb.Assembly.load(tmp_path)


def test_single_npy_array(tmp_path):
    path = tmp_path / "one.npy"
    np.save(path, np.zeros(3))
    with pytest.raises(errors.AssemblyFileError, match="not a .npz"):
        gb.Assembly.load(path)


def test_pickled_object_array_refused(tmp_path):
    arrays = arrays_of(
        gb.square_lattice(4, 4), x=np.array([None] * 32, dtype=object).reshape(16, 2)
    )
    path = tmp_path / "pickled.npz"
    np.savez(path, **arrays)
    with pytest.raises(errors.AssemblyFileError) as info:
        gb.Assembly.load(path)
    assert str(path) in str(info.value)


@pytest.mark.skipif(os.geteuid() == 0, reason="root reads every file")
def test_unreadable_file(tmp_path):
    path = tmp_path / "locked.npz"
    gb.square_lattice(4, 4).save(path)
    path.chmod(0)
    try:
        with pytest.raises(errors.AssemblyFileError, match="permission"):
            gb.Assembly.load(path)
    finally:
        path.chmod(0o600)


def test_errors_are_value_errors():
    assert issubclass(errors.AssemblyFileError, errors.AssemblyError)
    for cls in (errors.AssemblyError, errors.TopologyError, errors.FloppyNetworkError):
        assert issubclass(cls, ValueError) and issubclass(cls, errors.GranboundsError)


def test_bond_to_own_image_is_allowed():
    # one column of a square lattice: every particle bonded to its own image along x
    a = gb.square_lattice(1, 3)
    p, q = a.contacts.T
    assert ((p == q) & (np.abs(a.shift).sum(axis=1) > 0)).any()
    f = gb.polygons(a)
    assert a.n_particles - a.n_contacts + f.n_polygons == 0 and f.n_polygons == 3
    # (its moduli: see test_moduli.py::test_thin_cell_lattice_moduli, a known bug)


# -- derived quantities
def test_derived_quantities_of_a_lattice():
    a = gb.triangular_lattice(4, 2, spacing=2.0, kn=3.0, kt=1.2)
    assert a.n_particles == 16 and a.n_contacts == 48
    assert np.isclose(a.area, 16 * np.sqrt(3) / 2 * 4.0)
    np.testing.assert_allclose(np.hypot(*a.branch_vectors.T), 2.0, rtol=1e-14)
    assert (a.degree == 6).all() and a.coordination_number == 6.0
    # disks of radius s/2 on the triangular lattice: eta = pi / (2 sqrt 3)
    assert np.isclose(a.solid_fraction, np.pi / (2 * np.sqrt(3)))
    n, t = a.normals, a.tangents
    np.testing.assert_allclose(np.einsum("ca,ca->c", n, t), 0, atol=1e-15)
    np.testing.assert_allclose(n[:, 0] * t[:, 1] - n[:, 1] * t[:, 0], 1, atol=1e-15)
    assert a.stiffness_ratio == pytest.approx(0.4)
    kn, kt = a.contact_stiffness()
    assert kn.shape == (48,) and (kn == 3.0).all() and (kt == 1.2).all()


def test_coordination_counts_degree_one_not_rattlers():
    a = triangular_with_dangling()
    assert a.coordination_number == 2 * 49 / 17
    b = square_with_rattler_and_cluster()
    # the rattler does not count, the two-particle cluster does (2 * 33 contacts / 18)
    assert b.coordination_number == pytest.approx(2 * 33 / 18)
    pruned, removal = b.without_rattlers()
    assert pruned.n_particles == 16 and pruned.n_contacts == 32
    assert pruned.coordination_number == 4.0
    assert removal.n_removed == 3
    np.testing.assert_array_equal(pruned.x, b.x[:16])


def test_given_normals_used_and_checked():
    a = gb.square_lattice(3, 3)
    rng = np.random.default_rng(1)
    angle = rng.uniform(-0.3, 0.3, a.n_contacts)
    n0 = a.normals
    rot = np.stack(
        [
            np.cos(angle) * n0[:, 0] - np.sin(angle) * n0[:, 1],
            np.sin(angle) * n0[:, 0] + np.cos(angle) * n0[:, 1],
        ],
        1,
    )
    b = gb.Assembly(box=a.box, x=a.x, r=a.r, contacts=a.contacts, shift=a.shift, normal=rot)
    np.testing.assert_allclose(b.normals, rot, atol=1e-15)
    with pytest.raises(errors.AssemblyError, match="unit"):
        gb.Assembly(box=a.box, x=a.x, r=a.r, contacts=a.contacts, shift=a.shift, normal=2 * rot)


# -- file round trip
def test_save_load_round_trip_is_exact_and_reproducible(tmp_path):
    rng = np.random.default_rng(3)
    a = gb.random_network(60, 4.5, seed=3)
    a = a.with_stiffness(kn=rng.uniform(1, 2, a.n_contacts), kt=0.25)
    p1, p2 = tmp_path / "a.npz", tmp_path / "b.npz"
    a.save(p1)
    a.save(p2)
    assert p1.read_bytes() == p2.read_bytes()
    b = gb.Assembly.load(p1)
    for name in ("box", "x", "r", "contacts", "shift", "kn"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
    assert float(b.kt) == 0.25 and b.meta == a.meta
    assert not [f for f in os.listdir(tmp_path) if f.startswith(".tmp-")]


def test_file_without_optional_arrays_uses_defaults(tmp_path):
    a = gb.square_lattice(4, 4)
    arrays = arrays_of(a, kn=None, kt=None, meta=None)
    path = write_npz(tmp_path / "plain.npz", arrays)
    b = gb.Assembly.load(path)
    assert float(b.kn) == 1.0 and float(b.kt) == 0.5 and b.meta == {}


def test_saved_file_mode_follows_umask(tmp_path):
    old = os.umask(0o022)
    try:
        path = tmp_path / "a.npz"
        gb.square_lattice(2, 2).save(path)
    finally:
        os.umask(old)
    assert path.stat().st_mode & 0o777 == 0o644


def test_duplicate_of_a_self_image_bond():
    # (p, p, s) and (p, p, -s) are the same bond to the same image
    a = gb.square_lattice(1, 3)
    c = int(np.flatnonzero(a.contacts[:, 0] == a.contacts[:, 1])[0])
    with pytest.raises(errors.AssemblyError, match="same bond"):
        gb.Assembly(
            box=a.box,
            x=a.x,
            r=a.r,
            contacts=np.concatenate([a.contacts, a.contacts[c : c + 1]]),
            shift=np.concatenate([a.shift, -a.shift[c : c + 1]]),
        )


@settings(max_examples=60, deadline=None)
@given(data=st.data())
def test_property_any_single_corruption_is_an_assembly_error(data):
    a = gb.random_network(30, 4.5, seed=1)
    arrays = {k: np.array(v) for k, v in a.to_arrays().items() if k != "meta"}
    kind = data.draw(st.sampled_from(["nonfinite", "radius", "box", "index", "self", "stiffness"]))
    if kind == "nonfinite":
        name = data.draw(st.sampled_from(["x", "r", "box"]))
        flat = arrays[name].reshape(-1)
        flat[data.draw(st.integers(0, len(flat) - 1))] = data.draw(
            st.sampled_from([np.nan, np.inf, -np.inf])
        )
    elif kind == "radius":
        name = "r"
        arrays["r"][data.draw(st.integers(0, 29))] = -data.draw(st.floats(0, 1e6))
    elif kind == "box":
        name = "box"
        arrays["box"][data.draw(st.integers(0, 1))] = -data.draw(st.floats(0, 1e6))
    elif kind == "index":
        name = "contacts"
        bad = data.draw(st.one_of(st.integers(-(2**40), -1), st.integers(30, 2**40)))
        arrays["contacts"][
            data.draw(st.integers(0, a.n_contacts - 1)), data.draw(st.integers(0, 1))
        ] = bad
    elif kind == "self":
        name = "itself"
        c = data.draw(st.integers(0, a.n_contacts - 1))
        arrays["contacts"][c, 1] = arrays["contacts"][c, 0]
        arrays["shift"][c] = 0
    else:
        name = data.draw(st.sampled_from(["kn", "kt"]))
        arrays[name] = np.array(-data.draw(st.floats(1e-300, 1e6)) if name == "kt" else 0.0)
    with pytest.raises(errors.AssemblyError) as info:
        gb.Assembly(**arrays)
    assert name in str(info.value)


def test_no_contacts_is_a_topology_error():
    from conftest import empty_arrays

    with pytest.raises(errors.TopologyError, match="no contacts"):
        gb.analyze(gb.Assembly(**empty_arrays(3)))


def test_no_particles_is_a_granbounds_error():
    from conftest import empty_arrays

    with pytest.raises(errors.GranboundsError):
        gb.analyze(gb.Assembly(**empty_arrays(0)))
