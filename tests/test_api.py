"""The Python API as its ecosystem expects it: a public constructor from pairs, one-line
``repr`` of every result, one result type for the estimates of a modulus."""

from __future__ import annotations

import pickle

import numpy as np
import pytest

import granbounds as gb
from granbounds.errors import AssemblyError


def test_from_pairs_recovers_the_image_shifts():
    a = gb.random_network(500, 4.5, seed=5)
    assert (a.shift != 0).any()  # contacts across the cell boundary
    # positions moved by whole cells: the nearest images are the same bonds
    rng = np.random.default_rng(0)
    moved = a.x + rng.integers(-2, 3, size=a.x.shape) * a.box
    b = gb.Assembly.from_pairs(moved, a.r, a.contacts, a.box, kn=2.0, kt=0.3)
    np.testing.assert_allclose(b.branch_vectors, a.branch_vectors, atol=1e-9)
    assert b.kn == 2.0 and b.kt == 0.3
    ra, rb = gb.analyze(a, kn=2.0, kt=0.3), gb.analyze(b)
    for name in ("K", "G"):
        assert rb.moduli[name].exact_strain == pytest.approx(ra.moduli[name].exact_strain)


def test_from_pairs_on_a_square_lattice_gives_its_closed_form():
    # 4 x 4 square lattice of spacing 1: the bonds that wrap are found by minimum image
    i, j = np.meshgrid(np.arange(4), np.arange(4), indexing="ij")
    x = np.stack([i.ravel(), j.ravel()], axis=1).astype(float) + 0.5
    idx = (i * 4 + j).ravel()
    right = ((i + 1) % 4 * 4 + j).ravel()
    up = (i * 4 + (j + 1) % 4).ravel()
    pairs = np.concatenate([np.stack([idx, right], 1), np.stack([idx, up], 1)])
    a = gb.Assembly.from_pairs(x, np.full(16, 0.5), pairs, [4.0, 4.0], kn=1.0, kt=0.5)
    assert np.abs(a.branch_vectors).sum(axis=1).max() == pytest.approx(1.0)
    res = gb.analyze(a)
    # square lattice, unit spacing: K = kn/2 (eq. 25 with sigma = (1/A) sum f l)
    assert res.moduli["K"].exact_strain == pytest.approx(0.5)


def test_from_pairs_refuses_ambiguous_and_bad_pairs():
    x = np.array([[0.0, 0.0], [2.0, 0.5], [1.0, 1.0]])
    with pytest.raises(AssemblyError, match="ambiguous"):
        gb.Assembly.from_pairs(x, np.ones(3), [[0, 1]], [4.0, 4.0])  # exactly half a cell
    with pytest.raises(AssemblyError, match="out of range"):
        gb.Assembly.from_pairs(x, np.ones(3), [[0, 3]], [4.0, 4.0])
    with pytest.raises(AssemblyError, match="'pairs'"):
        gb.Assembly.from_pairs(x, np.ones(3), [[0, 1, 2]], [4.0, 4.0])


def test_reprs_are_one_line():
    a = gb.random_network(3000, 4.5, seed=1)
    res = gb.analyze(a)
    cb = gb.certified_bounds(a, gap=1e-2, rings=())
    objects = [
        a,
        res,
        res.moduli["K"],
        cb,
        cb.moduli["G"],
        gb.group_averages(a, "K"),
        gb.correlations(a, "K"),
    ]
    for obj in objects:
        text = repr(obj)
        assert "\n" not in text and len(text) < 400, text
        assert text.startswith(type(obj).__name__ + "(")
    assert "2D, 3000 particles" in repr(a) and f"{a.n_contacts} contacts" in repr(a)
    per_contact = a.with_stiffness(kn=np.linspace(1.0, 2.0, a.n_contacts))
    assert "kn=[1..2]" in repr(per_contact)


def test_analyze_and_certified_bounds_give_one_result_type():
    a = gb.random_network(400, 4.5, seed=2)
    m = gb.analyze(a).moduli["K"]
    c = gb.certified_bounds(a, gap=1e-2, rings=()).moduli["G"]
    assert type(m) is type(c) is gb.Estimates
    # attribute and key access, everywhere
    assert m["exact_strain"] == m.exact_strain and set(m) == set(gb.ESTIMATES)
    assert c["certified_lower"] == c.certified_lower <= c.certified_upper
    assert dict(c) == c.as_dict() and "gap" in c
    with pytest.raises(AttributeError, match="no estimate 'nonsense' of K"):
        m.nonsense  # noqa: B018
    with pytest.raises(AttributeError):
        m.exact_strain = 1.0
    assert pickle.loads(pickle.dumps(m)) == m  # results cross process boundaries (sweeps)


def test_from_pairs_in_3d():
    a = gb.random_network_3d(300, 8.0, seed=1)
    moved = a.x + np.array([1, -2, 3]) * a.box
    b = gb.Assembly.from_pairs(moved, a.r, a.contacts, a.box)
    assert b.dim == 3 and "3D" in repr(b)
    np.testing.assert_allclose(b.branch_vectors, a.branch_vectors, atol=1e-9)


def test_3d_results_are_the_same_type():
    a = gb.random_network_3d(300, 8.0, seed=2)
    m = gb.analyze(a).moduli["K"]
    c = gb.certified_bounds(a, gap=5e-2, rings=()).moduli["G"]
    assert type(m) is type(c) is gb.Estimates
    assert c.certified_lower == c["certified_lower"] <= c.certified_upper


@pytest.mark.parametrize(
    "module, name, new",
    [
        ("granbounds.spatial.moduli3d", "analyze_3d", "granbounds.analysis.moduli"),
        ("granbounds.spatial.rotation3d", "analyze_rotating_3d", "granbounds.analysis.rotation"),
        ("granbounds.spatial.bounds3d", "certified_bounds_3d", "granbounds.analysis.bounds"),
        ("granbounds.planar.rotation", "analyze_rotating", "granbounds.analysis.rotation"),
        (
            "granbounds.planar.rotation_statics",
            "uniform_moment_potentials",
            "granbounds.planar.potentials",
        ),
    ],
)
def test_moved_names_resolve_from_their_old_paths_with_a_warning(module, name, new):
    """The old module paths of the one-path layout are deprecation shims for one release."""
    import importlib

    old = importlib.import_module(module)
    with pytest.warns(DeprecationWarning, match=f"moved to {new}"):
        value = getattr(old, name)
    assert value is getattr(importlib.import_module(new), name)
    with pytest.raises(AttributeError):
        old.not_a_name  # noqa: B018
