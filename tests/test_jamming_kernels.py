"""The shared 2D/3D jamming kernels against brute-force NumPy evaluations."""

import itertools

import numpy as np
import pytest

from granbounds.core import _jamming_kernels as jk


def _cloud(dim, n, side, seed):
    rng = np.random.default_rng(seed)
    box = side * (1.0 + 0.2 * rng.random(dim))
    x = rng.random((n, dim)) * box
    rad = 0.5 + 0.5 * rng.random(n)
    return x, box, rad


def _brute_pairs(x, box, rad, skin):
    """Every (i, j, shift) with i < j, or i == j and a lexicographically positive shift."""
    n, dim = x.shape
    pairs = set()
    for s in itertools.product((-1, 0, 1), repeat=dim):
        s = np.array(s)
        l = x[None, :, :] + s * box - x[:, None, :]
        close = np.linalg.norm(l, axis=2) < rad[:, None] + rad[None, :] + skin
        for i, j in zip(*np.nonzero(close), strict=True):
            positive = s[np.flatnonzero(s)[0]] > 0 if s.any() else False
            if i < j or (i == j and positive):
                pairs.add((int(i), int(j), tuple(int(v) for v in s)))
    return pairs


def _listed(start, nbr, off, box):
    owner = np.repeat(np.arange(len(start) - 1), np.diff(start))
    shift = np.rint(off / box).astype(int)
    return [(int(i), int(j), tuple(s)) for i, j, s in zip(owner, nbr, shift, strict=True)]


@pytest.mark.parametrize("dim", [2, 3])
@pytest.mark.parametrize("cells_per_cutoff", [1, 2])
@pytest.mark.parametrize(("n", "side"), [(200, 14.0), (12, 3.0)])  # cell list, every image
def test_neighbour_list_is_the_brute_force_pair_set(dim, cells_per_cutoff, n, side):
    x, box, rad = _cloud(dim, n, side if dim == 2 or n < 100 else 0.7 * side, seed=dim + n)
    skin = 0.3
    start, nbr, off = jk.neighbour_list(x, box, rad, skin, cells_per_cutoff, capacity=5)
    listed = _listed(start, nbr, off, box)
    assert len(listed) == len(set(listed))  # each pair once
    assert set(listed) == _brute_pairs(x, box, rad, skin)
    assert np.allclose(off, np.rint(off / box) * box)


@pytest.mark.parametrize("dim", [2, 3])
def test_forces_are_the_pair_sums(dim):
    x, box, rad = _cloud(dim, 150, 10.0 if dim == 2 else 6.0, seed=7)
    start, nbr, off = jk.neighbour_list(x, box, rad, 0.2, 1)
    force = np.empty_like(x)
    n_touch = np.empty(len(x), np.int64)
    e, w, touch, fsum = jk._forces(x, rad, start, nbr, off, force, n_touch, jk.AXES[dim])
    owner = np.repeat(np.arange(len(x)), np.diff(start))
    l = x[nbr] + off - x[owner]
    d = np.linalg.norm(l, axis=1)
    delta = rad[owner] + rad[nbr] - d
    on = delta > 0
    f = (delta[on] / d[on])[:, None] * l[on]  # on the neighbour, away from the owner
    expected = np.zeros_like(x)
    np.add.at(expected, nbr[on], f)
    np.add.at(expected, owner[on], -f)
    assert touch == on.sum() > 0
    assert np.allclose(force, expected, rtol=1e-12, atol=1e-12)
    assert np.allclose(force.sum(axis=0), 0.0, atol=1e-10)  # Newton's third law
    assert e == pytest.approx(0.5 * np.sum(delta[on] ** 2), rel=1e-12)
    assert w == pytest.approx(np.sum(delta[on] * d[on]), rel=1e-12)
    assert fsum == pytest.approx(np.sum(delta[on]), rel=1e-12)
    assert np.array_equal(n_touch, np.bincount(np.r_[owner[on], nbr[on]], minlength=len(x)))


@pytest.mark.parametrize("dim", [2, 3])
def test_fire_relaxes_an_overlapping_cloud(dim):
    x, box, rad = _cloud(dim, 60, 12.0 if dim == 2 else 7.0, seed=3)
    skin = 1.0
    start, nbr, off = jk.neighbour_list(x, box, rad, skin, 1)
    v = np.zeros_like(x)
    state = np.array([0.05, 0.25, 0.0, 0.0, 0.5, 0.0])
    out = np.zeros(6)
    x_ref = x.copy()
    jk.fire(x, v, rad, start, nbr, off, x_ref, skin, 0.0, 0, 0.0, state, out, 0.1, jk.AXES[dim])
    e0 = out[0]
    assert e0 > 0
    status = jk.REBUILD
    for _ in range(50):  # rebuild the list whenever a particle moved skin / 2
        x = x - np.floor(x / box) * box
        start, nbr, off = jk.neighbour_list(x, box, rad, skin, 1)
        lists = (start, nbr, off, x.copy(), skin)
        status = jk.fire(x, v, rad, *lists, 1e-3, 5000, 1e-12, state, out, 0.1, jk.AXES[dim])
        if status != jk.REBUILD:
            break
    assert status == jk.CONVERGED
    assert out[0] < e0


@pytest.mark.parametrize("dim", [2, 3])
@pytest.mark.parametrize("law", ["harmonic", "hertz"])
def test_contact_law_forces_are_the_pair_sums(dim, law):
    from granbounds.core.contact_laws import contact_law

    x, box, rad = _cloud(dim, 150, 10.0 if dim == 2 else 6.0, seed=8)
    start, nbr, off = jk.neighbour_list(x, box, rad, 0.2, 1)
    force = np.empty_like(x)
    n_touch = np.empty(len(x), np.int64)
    if law == "harmonic":
        reference, kind, c = contact_law("harmonic", epsilon=2.5), jk.LAW_HARMONIC, 2.5
    else:
        reference = contact_law("hertz", young=3.0, poisson=0.25)
        kind, c = jk.LAW_HERTZ, reference.effective_modulus
    e, w, touch, fsum = jk._forces(x, rad, start, nbr, off, force, n_touch, jk.AXES[dim], kind, c)
    owner = np.repeat(np.arange(len(x)), np.diff(start))
    l = x[nbr] + off - x[owner]
    d = np.linalg.norm(l, axis=1)
    delta = rad[owner] + rad[nbr] - d
    on = delta > 0
    f, _kn, _kt = reference.evaluate(delta[on], rad[owner[on]], rad[nbr[on]])
    pair = (f / d[on])[:, None] * l[on]
    expected = np.zeros_like(x)
    np.add.at(expected, nbr[on], pair)
    np.add.at(expected, owner[on], -pair)
    assert touch == on.sum() > 0
    np.testing.assert_allclose(force, expected, rtol=1e-12, atol=1e-12 * np.abs(f).max())
    energy = reference.energy(delta[on], rad[owner[on]], rad[nbr[on]]).sum()
    assert e == pytest.approx(energy, rel=1e-12)
    assert w == pytest.approx(np.sum(f * d[on]), rel=1e-12)
    assert fsum == pytest.approx(np.sum(f), rel=1e-12)
