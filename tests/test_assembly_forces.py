"""The optional contact forces ``fn`` (M,) of an assembly: validation, file, changed copies."""

import dataclasses

import numpy as np
import pytest
from conftest import arrays_of, square_with_rattler_and_cluster, write_npz

import granbounds as gb
from granbounds import errors


def loaded(a, fn):
    return dataclasses.replace(a, fn=fn)


def test_no_forces_by_default_and_no_member_written(tmp_path):
    a = gb.square_lattice(3, 3)
    assert a.fn is None
    assert "fn" not in a.to_arrays()
    a.save(tmp_path / "a.npz")
    assert gb.Assembly.load(tmp_path / "a.npz").fn is None


def test_forces_validated_saved_and_loaded(tmp_path):
    a = gb.square_lattice(3, 3)
    fn = np.linspace(-1.0, 2.0, a.n_contacts)
    b = loaded(a, fn.astype(np.float32))
    assert b.fn.dtype == np.float64 and b.fn.flags.c_contiguous
    b.save(tmp_path / "b.npz")
    c = gb.Assembly.load(tmp_path / "b.npz")
    np.testing.assert_array_equal(c.fn, b.fn)
    assert loaded(a, list(fn)).fn.shape == (a.n_contacts,)


@pytest.mark.parametrize(
    "fn, message",
    [
        (np.ones(5), "array 'fn' must have shape (18,) (one per contact), got shape (5,)"),
        (np.ones((18, 1)), "array 'fn' must have shape (18,)"),
        (1.0, "array 'fn' must have shape (18,) (one per contact), got shape ()"),
        (np.r_[np.ones(17), np.nan], "array 'fn' has a non-finite value nan at index (17,)"),
        (np.array(["a"] * 18), "array 'fn' must be real numbers"),
    ],
)
def test_bad_forces(fn, message):
    with pytest.raises(errors.AssemblyError) as info:
        loaded(gb.square_lattice(3, 3), fn)
    assert message in str(info.value)


def test_bad_forces_in_a_file(tmp_path):
    a = gb.square_lattice(3, 3)
    path = write_npz(tmp_path / "bad.npz", arrays_of(a, fn=np.ones(4)))
    with pytest.raises(errors.AssemblyError, match="'fn' must have one row per contact"):
        gb.Assembly.load(path)
    path = write_npz(tmp_path / "inf.npz", arrays_of(a, fn=np.full(a.n_contacts, np.inf)))
    with pytest.raises(errors.AssemblyError, match=f"{path}: array 'fn' has a non-finite"):
        gb.Assembly.load(path)


def test_forces_follow_subset_rattlers_and_stiffness():
    a = square_with_rattler_and_cluster()
    fn = np.arange(a.n_contacts, dtype=float) + 1.0
    b = loaded(a, fn)
    sub, removal = b.without_rattlers()
    assert removal.n_removed == 3
    kept = np.setdiff1d(np.arange(a.n_contacts), removal.cluster_contacts)
    np.testing.assert_array_equal(sub.fn, fn[kept])
    part, keep_c = b.subset(np.arange(a.n_particles) < 8)
    np.testing.assert_array_equal(part.fn, fn[keep_c])
    np.testing.assert_array_equal(b.with_stiffness(kn=3.0, kt=0.0).fn, fn)


def test_cell_units_scale_the_forces_with_the_lengths():
    # in 2D at fixed stiffness a force is kn delta: it scales with the lengths, so that
    # kt - fn/|l| (the geometric stiffness) is the same in the scaled copy
    a = gb.square_lattice(3, 3)
    big = dataclasses.replace(
        a, box=a.box * 2.0**40, x=a.x * 2.0**40, r=a.r * 2.0**40, fn=np.full(a.n_contacts, 0.25)
    )
    unit = big.in_cell_units()
    assert unit is not big
    ratio = unit.box[0] / big.box[0]
    np.testing.assert_array_equal(unit.fn, big.fn * ratio)
    length = lambda s: np.linalg.norm(s.branch_vectors, axis=1)  # noqa: E731
    np.testing.assert_allclose(unit.fn / length(unit), big.fn / length(big), rtol=1e-15)
