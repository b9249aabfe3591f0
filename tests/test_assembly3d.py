"""Assemblies of spheres in a periodic box: the 3D side of the data object and its file."""

import numpy as np
import pytest

import granbounds as gb
from granbounds.core.cell import cluster_windings, minimum_image, wrap
from granbounds.core.lattice import cubic_lattice, fcc_lattice


def test_cubic_lattice_geometry():
    a = cubic_lattice(3, spacing=2.0)
    assert a.dim == 3
    assert a.n_particles == 27 and a.n_contacts == 81
    assert a.coordination_number == 6.0
    assert a.volume == pytest.approx(216.0)
    # touching spheres of radius 1 in cubes of side 2: eta = (4/3 pi) / 8 = pi/6
    assert a.solid_fraction == pytest.approx(np.pi / 6, rel=1e-14)
    np.testing.assert_allclose(np.linalg.norm(a.branch_vectors, axis=1), 2.0, rtol=1e-14)
    np.testing.assert_allclose(np.abs(a.normals).sum(axis=1), 1.0)


def test_fcc_lattice_geometry():
    a = fcc_lattice(2, radius=0.5)
    assert a.n_particles == 32 and a.coordination_number == 12.0
    # closest packing: eta = pi / sqrt(18)
    assert a.solid_fraction == pytest.approx(np.pi / np.sqrt(18), rel=1e-13)
    np.testing.assert_allclose(np.linalg.norm(a.branch_vectors, axis=1), 1.0, rtol=1e-14)
    # twelve distinct neighbour directions around every particle
    l = a.branch_vectors
    per = np.concatenate([l, -l])
    ends = np.concatenate([a.contacts[:, 0], a.contacts[:, 1]])
    for p in (0, 5, 31):
        dirs = np.round(per[ends == p], 9)
        assert len({tuple(v) for v in dirs}) == 12


def test_save_load_roundtrip_3d(tmp_path):
    rng = np.random.default_rng(1)
    a = cubic_lattice(3, kn=rng.uniform(1, 2, 81), kt=0.3)
    n = a.normals + 0.01 * rng.standard_normal((81, 3))
    a = gb.Assembly(
        box=a.box, x=a.x, r=a.r, contacts=a.contacts, shift=a.shift,
        normal=n / np.linalg.norm(n, axis=1)[:, None], kn=a.kn, kt=a.kt, meta={"k": 1},
    )  # fmt: skip
    path = tmp_path / "a.npz"
    a.save(path)
    b = gb.Assembly.load(path)
    assert b.dim == 3
    for name in ("box", "x", "r", "contacts", "shift", "normal", "kn"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
    assert b.meta == {"k": 1}
    # reproducible bit for bit
    a.save(tmp_path / "b.npz")
    assert (tmp_path / "a.npz").read_bytes() == (tmp_path / "b.npz").read_bytes()


def _arrays3d(**changes):
    arrays = cubic_lattice(3).to_arrays()
    arrays.update(changes)
    return arrays


@pytest.mark.parametrize(
    "changes, fragments",
    [
        ({"x": np.zeros((27, 2))}, ["'x'", "(N, 3)", "'box' of shape (3,)", "(27, 2)"]),
        ({"shift": np.zeros((81, 2), np.int64)}, ["'shift'", "(81, 3)", "(81, 2)"]),
        ({"normal": np.ones((81, 2))}, ["'normal'", "(81, 3)", "(81, 2)"]),
        ({"box": np.ones(4)}, ["'box'", "(2,)", "(3,)", "(4,)"]),
        ({"box": np.ones((3, 1))}, ["'box'", "(3, 1)"]),
        ({"box": np.array([3.0, 0.0, 3.0])}, ["'box'", "> 0"]),
    ],
)
def test_bad_3d_arrays(changes, fragments):
    with pytest.raises(gb.AssemblyError) as info:
        gb.Assembly(**_arrays3d(**changes))
    for f in fragments:
        assert f in str(info.value)


def test_duplicate_3d_bond_reversed():
    a = cubic_lattice(3)
    c, s = a.contacts[40], a.shift[40]
    with pytest.raises(gb.AssemblyError, match="contacts 40 and 81 are the same bond"):
        gb.Assembly(
            box=a.box, x=a.x, r=a.r,
            contacts=np.vstack([a.contacts, c[::-1]]), shift=np.vstack([a.shift, -s]),
        )  # fmt: skip


def test_self_image_bonds_differ_only_in_the_third_component():
    # one particle bonded to its own images along x and along z: two different bonds
    a = gb.Assembly(
        box=[1.0, 1.0, 1.0], x=[[0.5, 0.5, 0.5]], r=[0.5],
        contacts=[[0, 0], [0, 0]], shift=[[1, 0, 0], [0, 0, 1]],
    )  # fmt: skip
    assert a.n_contacts == 2
    with pytest.raises(gb.AssemblyError, match="same bond"):
        gb.Assembly(
            box=[1.0, 1.0, 1.0], x=[[0.5, 0.5, 0.5]], r=[0.5],
            contacts=[[0, 0], [0, 0]], shift=[[0, 0, 1], [0, 0, -1]],
        )  # fmt: skip


def test_spanning_needs_rank_three():
    # a square-lattice layer of a cubic lattice (bonds along x and y only) winds in two
    # directions: it does not span the box
    a = cubic_lattice(3)
    layer = (a.shift[:, 2] == 0) & (np.abs(a.branch_vectors[:, 2]) < 0.5)
    labels, spans = cluster_windings(a.n_particles, a.contacts[layer], a.shift[layer])
    assert len(spans) == 3 and not spans.any()  # three separate layers
    labels, spans = cluster_windings(a.n_particles, a.contacts, a.shift)
    assert spans.tolist() == [True]


def test_without_rattlers_3d_keeps_the_spanning_cluster():
    a = cubic_lattice(3)
    # add a rattler and a detached pair, plus a long chain along x that winds once (rank 1)
    extra_x = [[0.5, 0.5, 0.5], [1.4, 1.5, 0.5], [1.6, 1.5, 0.5]]
    b = gb.Assembly(
        box=a.box,
        x=np.vstack([a.x, extra_x]),
        r=np.r_[a.r, [0.05] * 3],
        contacts=np.vstack([a.contacts, [[28, 29]]]),
        shift=np.vstack([a.shift, [[0, 0, 0]]]),
    )
    pruned, removal = b.without_rattlers()
    assert pruned.n_particles == 27 and pruned.n_contacts == 81
    assert removal.rattlers.tolist() == [27]
    assert removal.cluster_particles.tolist() == [28, 29] and removal.n_clusters == 1


def test_wrap_and_minimum_image_3d():
    box = np.array([2.0, 3.0, 4.0])
    x = np.array([[-0.5, 3.5, 8.0], [1.0, 1.0, 1.0]])
    w, image = wrap(x, box)
    np.testing.assert_allclose(w, [[1.5, 0.5, 0.0], [1.0, 1.0, 1.0]])
    np.testing.assert_array_equal(image, [[-1, 1, 2], [0, 0, 0]])
    np.testing.assert_allclose(w + image * box, x)
    np.testing.assert_allclose(minimum_image(np.array([1.9, -2.0, 2.1]), box), [-0.1, 1.0, -1.9])


def test_tangents_are_2d_only():
    with pytest.raises(gb.AssemblyError, match="2D only"):
        _ = cubic_lattice(3).tangents
