"""Tests of the 3D packing generator: protocol invariants, reproducibility, isotropy.

Reference quantities are recomputed here independently of the generator: touching and
near-contact pairs with a periodic k-d tree, forces from the harmonic law, fabric values of
closed-form normal sets.
"""

import json

import numpy as np
import pytest
import scipy.sparse as sp
from reference import array_digest
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from granbounds import analyze
from granbounds.cli import main
from granbounds.core.assembly import Assembly
from granbounds.planar.packing import (
    DEFAULT_PRESSURE,
    FORCE_TOL,
    PackingError,
    fabric_anisotropy,
    generate_packing,
)
from granbounds.spatial.packing3d import GAMMA_RANGE

N = 1000
TARGETS = (4.0, 5.0, 7.0, 10.0)


def make(n, gamma, **kw):
    return generate_packing(n, gamma, dim=3, **kw)


@pytest.fixture(scope="module")
def packings():
    return {g: make(N, g, seed=3) for g in TARGETS}


def norm(v):
    return np.sqrt(np.einsum("ij,ij->i", v, v))


def near_pairs(a, cutoff):
    """All pairs (p < q) with ``|d| < r_p + r_q + cutoff``, minimum image, and gap / (r_p+r_q)."""
    tree = cKDTree(a.x, boxsize=a.box)
    pairs = tree.query_pairs(2.0 * a.r.max() + cutoff, output_type="ndarray")
    d = a.x[pairs[:, 1]] - a.x[pairs[:, 0]]
    d -= a.box * np.round(d / a.box)
    s = a.r[pairs[:, 0]] + a.r[pairs[:, 1]]
    gap = (norm(d) - s) / s
    near = norm(d) < s + cutoff
    return pairs[near], gap[near], d[near]


def keys(p, q, n):
    lo, hi = np.minimum(p, q), np.maximum(p, q)
    return lo * n + hi


def branch(a):
    c = a.contacts
    return a.x[c[:, 1]] + a.shift * a.box - a.x[c[:, 0]]


def bond_gaps(a):
    s = a.r[a.contacts].sum(axis=1)
    return (norm(branch(a)) - s) / s


def degree(a):
    return np.bincount(a.contacts.ravel(), minlength=len(a.x))


@pytest.mark.parametrize("gamma", TARGETS)
def test_coordination_number_exact(packings, gamma):
    a = packings[gamma]
    n, m = len(a.x), len(a.contacts)
    assert abs(2 * m / n - gamma) <= 1.0 / n + 1e-12
    assert a.meta["coordination_number"] == pytest.approx(2 * m / n, abs=1e-14)
    assert a.meta["n_particles"] == n and a.meta["n_contacts"] == m
    assert a.box.shape == (3,) and a.x.shape == (n, 3) and a.shift.shape == (m, 3)
    assert a.box[0] == a.box[1] == a.box[2]
    for key in ("n", "gamma", "cv", "seed", "rattlers_removed", "bonds_added", "dim"):
        assert key in a.meta
    json.dumps(a.meta)


@pytest.mark.parametrize("gamma", TARGETS)
def test_shifts_are_the_touching_images(packings, gamma):
    a = packings[gamma]
    l = branch(a)
    # the bonded image is the nearest one (contacts are far shorter than half the cell) ...
    d = a.x[a.contacts[:, 1]] - a.x[a.contacts[:, 0]]
    np.testing.assert_allclose(l, d - a.box * np.round(d / a.box), atol=1e-9)
    # ... and the branch vector is about r_p + r_q long
    s = a.r[a.contacts].sum(axis=1)
    assert np.all(np.abs(norm(l) / s - 1) < 0.3)
    assert (a.x >= 0).all() and (a.x < a.box).all()


@pytest.mark.parametrize("gamma", (4.0, 10.0))
def test_accepted_by_analyze(packings, gamma):
    a = packings[gamma]
    assert a.dim == 3 and a.kn == 1.0 and a.kt == 0.5
    assert a.coordination_number == pytest.approx(a.meta["coordination_number"], abs=1e-14)
    assert a.solid_fraction == pytest.approx(a.meta["eta"], rel=1e-12)
    result = analyze(a)
    assert result.removed.n_removed == 0
    assert result.diagnostics["bound_chain"]["holds"]


@pytest.mark.parametrize("gamma", TARGETS)
def test_connected_no_rattlers(packings, gamma):
    a = packings[gamma]
    n = len(a.x)
    g = sp.coo_matrix((np.ones(len(a.contacts)), tuple(a.contacts.T)), shape=(n, n))
    assert connected_components(g, directed=False)[0] == 1
    deg = degree(a)
    # three non-collinear bonds hold a sphere (with rotation); lowering keeps >= 3, raising
    # starts from the jammed network, whose spheres all have >= 4 contacts
    assert deg.min() >= (3 if gamma < 6 else 4)
    assert a.meta["min_degree"] == deg.min()
    # no duplicate bonds, no bond to the same image
    c = np.column_stack([a.contacts, a.shift])
    flip = a.contacts[:, 0] > a.contacts[:, 1]
    c[flip] = np.column_stack([a.contacts[flip][:, ::-1], -a.shift[flip]])
    assert len(np.unique(c, axis=0)) == len(c)


def test_no_overlap_beyond_jamming_tolerance(packings):
    # every overlapping pair of the assembly, by an independent search: the jammed pressure
    # 1e-4 k means overlaps ~1e-4 of r_p + r_q
    for a in packings.values():
        _, gap, _ = near_pairs(a, 0.0)
        assert (-gap).max() < 5e-3
        assert 1e-5 < (-gap).mean() < 1e-3


def test_raising_bonds_contacts_then_the_nearest_gaps(packings):
    for g in (7.0, 10.0):
        a = packings[g]
        n = len(a.x)
        gaps = bond_gaps(a)
        pairs, gap, _ = near_pairs(a, 2.0)
        bonded = set(keys(a.contacts[:, 0], a.contacts[:, 1], n).tolist())
        pair_keys = keys(pairs[:, 0], pairs[:, 1], n)
        is_bonded = np.isin(pair_keys, list(bonded))
        # every touching pair is bonded, no pair left out is closer than a bonded one
        assert is_bonded[gap < 0].all()
        assert gap[~is_bonded].min() >= gaps.max() - 1e-12
        assert a.meta["bonds_removed"] == 0
        assert a.meta["added_gap"]["max"] == pytest.approx(gaps.max(), abs=1e-12)
    # near-contacts: Gamma = 10 bridges gaps of a small fraction of r_p + r_q
    assert bond_gaps(packings[10.0]).max() < 0.3
    assert bond_gaps(packings[7.0]).max() < 0.05


def test_same_jammed_packing_for_all_targets(packings):
    # same seed, same jammed packing: the Gamma = 7 bonds are the smallest gaps of Gamma = 10
    a7, a10 = packings[7.0], packings[10.0]
    assert np.array_equal(a7.x, a10.x) and np.array_equal(packings[4.0].x, a10.x)
    g7, g10 = np.sort(bond_gaps(a7)), np.sort(bond_gaps(a10))
    np.testing.assert_allclose(g7, g10[: len(g7)], atol=1e-12)


def test_lowering_unbonds_touching_pairs_only(packings):
    for g in (4.0, 5.0):
        a = packings[g]
        n = len(a.x)
        pairs, gap, _ = near_pairs(a, 0.0)
        touch = set(keys(pairs[:, 0], pairs[:, 1], n).tolist())
        bonded = set(keys(a.contacts[:, 0], a.contacts[:, 1], n).tolist())
        assert bonded <= touch
        assert (bond_gaps(a) < 0).all()
        assert a.meta["bonds_added"] == 0
        assert a.meta["bonds_removed"] == a.meta["jammed"]["n_contacts"] - len(a.contacts)


def test_forces_balanced_and_pressure(packings):
    a = packings[7.0]
    pairs, gap, d = near_pairs(a, 0.0)
    length = norm(d)
    delta = a.r[pairs].sum(axis=1) - length
    f = delta[:, None] * d / length[:, None]
    net = np.zeros_like(a.x)
    np.add.at(net, pairs[:, 0], -f)
    np.add.at(net, pairs[:, 1], f)
    # FIRE stops at max |F| <= FORCE_TOL of the mean contact force (or rms at a tenth of
    # it); removing the rattlers unbalances a few of their neighbours
    residual = norm(net) / delta.mean()
    assert np.median(residual) < 0.5 * FORCE_TOL
    assert np.quantile(residual, 0.9) < FORCE_TOL
    volume = np.prod(a.box)
    pressure = np.sum(delta * length) / (3 * volume)  # p = (1/3V) sum f |l|
    assert 0.3 * DEFAULT_PRESSURE < pressure < 3 * DEFAULT_PRESSURE
    assert pressure == pytest.approx(a.meta["pressure"], rel=0.2)


def test_jammed_network_isostatic(packings):
    # frictionless jammed spheres without rattlers: Gamma_J = 2d = 6 + O(sqrt(p))
    for a in packings.values():
        jammed = a.meta["jammed"]
        assert 5.95 < jammed["coordination_number"] < 6.4
        assert 0 < a.meta["rattlers_removed"] < 0.1 * N
        assert 0.62 < a.meta["eta_packing"] < 0.68  # random close packing, cv = 0.2
        eta = 4 / 3 * np.pi * np.sum(a.r**3) / np.prod(a.box)
        assert a.meta["eta"] == pytest.approx(eta)


def fibonacci_sphere(k):
    i = np.arange(k) + 0.5
    z = 1 - 2 * i / k
    phi = np.pi * (1 + 5**0.5) * i
    rho = np.sqrt(1 - z * z)
    return np.column_stack([rho * np.cos(phi), rho * np.sin(phi), z])


def test_fabric_anisotropy_3d_closed_forms():
    axes = np.vstack([np.eye(3), -np.eye(3)])
    assert fabric_anisotropy(axes)[0] == pytest.approx(0.0, abs=1e-14)
    assert fabric_anisotropy(fibonacci_sphere(20000))[0] == pytest.approx(0.0, abs=1e-3)
    # all along x: a = (15/2) diag(2/3, -1/3, -1/3), von Mises norm 15/2
    assert fabric_anisotropy(np.tile([0.0, 0.0, 1.0], (5, 1)))[0] == pytest.approx(7.5)
    # density 1 + a (cos^2 theta - 1/3) on the sphere has anisotropy a
    n = fibonacci_sphere(200000)
    w = 1 + 0.2 * (n[:, 2] ** 2 - 1 / 3)
    aniso, fabric = fabric_anisotropy(n * np.sqrt(w / w.mean())[:, None])
    assert aniso == pytest.approx(0.2, rel=1e-3)
    # F_zz = 1/3 + (2/15)(2a/3)
    assert fabric[2, 2] == pytest.approx(1 / 3 + 2 / 15 * 2 * 0.2 / 3, rel=1e-3)
    # 2D unchanged: ring of normals along x gives 2
    assert fabric_anisotropy(np.tile([1.0, 0.0], (4, 1)))[0] == pytest.approx(2.0)


def test_isotropy(packings):
    # M independent isotropic normals: a^2 = (225 / 4M) chi2_5 / 5, so a > 2.5 * 7.5/sqrt(M)
    # has probability ~1e-5; packing normals are, if anything, more regular
    for a in packings.values():
        l = branch(a)
        m = len(l)
        n = l / norm(l)[:, None]
        dev = 7.5 * (n.T @ n / m - np.eye(3) / 3)
        expected = np.sqrt(1.5 * np.sum(dev * dev))
        assert a.meta["fabric_anisotropy"] == pytest.approx(expected, abs=1e-12)
        assert expected < 2.5 * 7.5 / np.sqrt(m)


def test_isotropy_few_thousand():
    a = make(4000, 6.0, seed=2)
    m = len(a.contacts)
    assert abs(2 * m / len(a.x) - 6.0) <= 1.0 / len(a.x)
    # the chi2_5 bound of test_isotropy, here 0.18 (measured 0.05 at seed 2)
    assert a.meta["fabric_anisotropy"] < 2.5 * 7.5 / np.sqrt(m)
    m_jammed = a.meta["jammed"]["n_contacts"]
    assert a.meta["jammed"]["fabric_anisotropy"] < 2.5 * 7.5 / np.sqrt(m_jammed)


def test_same_seed_same_result(tmp_path):
    runs = [make(60, 6.5, seed=s) for s in (5, 5, 6)]
    blobs = []
    for i, a in enumerate(runs):
        path = tmp_path / f"a{i}.npz"
        a.save(path)
        blobs.append(path.read_bytes())
    assert blobs[0] == blobs[1] and blobs[0] != blobs[2]
    for name in ("box", "x", "r", "contacts", "shift"):
        assert np.array_equal(getattr(runs[0], name), getattr(runs[1], name))
    assert json.dumps(runs[0].meta) == json.dumps(runs[1].meta)
    assert not np.array_equal(runs[0].r, runs[2].r)


@pytest.mark.parametrize(
    "kwargs",
    [
        {"n": 19, "gamma": 6},
        {"n": 100, "gamma": GAMMA_RANGE[0] - 0.1},
        {"n": 100, "gamma": GAMMA_RANGE[1] + 0.1},
        {"n": 100, "gamma": float("nan")},
        {"n": 100, "gamma": 6, "cv": -0.1},
        {"n": 100, "gamma": 6, "seed": -1},
        {"n": 100.5, "gamma": 6},
        {"n": 100, "gamma": 6, "aspect": 2.0},
        {"n": 100, "gamma": 6, "dim": 4},
    ],
)
def test_bad_parameters(kwargs):
    kwargs.setdefault("dim", 3)
    with pytest.raises(PackingError):
        generate_packing(**kwargs)


def test_too_wide_for_a_small_cell():
    with pytest.raises(PackingError, match="too large"):
        generate_packing(20, 6, cv=1.5, dim=3)


def test_cli_generate_3d(tmp_path, capsys):
    out = tmp_path / "s.npz"
    assert (
        main(["generate", "--dim", "3", "--n", "200", "--gamma", "7", "-q", "-o", str(out)]) == 0
    )
    lines = capsys.readouterr().out.strip().splitlines()
    assert len(lines) == 1 and "spheres" in lines[0] and "(target 7)" in lines[0]
    a = Assembly.load(out)
    assert a.box.shape == (3,) and a.meta["dim"] == 3
    assert abs(2 * a.n_contacts / a.n_particles - 7) <= 1.0 / a.n_particles + 1e-12
    assert a.without_rattlers()[1].n_removed == 0


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--n", "10", "--gamma", "6"], "--n must be >= 20"),
        (["--n", "100", "--gamma", "3.5"], "--gamma must be in [4, 10] in 3D"),
        (["--n", "100", "--gamma", "11"], "--gamma must be in [4, 10] in 3D"),
        (["--n", "100", "--gamma", "6", "--aspect", "2"], "--aspect must be 1"),
        (["--n", "100", "--gamma", "6", "--dim", "4"], "--dim must be 2 or 3"),
    ],
)
def test_cli_bad_arguments_one_line(tmp_path, capsys, args, message):
    code = main(["generate", "--dim", "3", *args, "-o", str(tmp_path / "x.npz")])
    assert code != 0
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0]
    assert not (tmp_path / "x.npz").exists()


def test_lowering_never_splits_the_network():
    # two 5-cliques joined by one bond, the weakest: unbonding it first would split the
    # network, so it must be put back and a clique bond (both ends keeping >= 3) go instead
    from itertools import combinations

    from granbounds.spatial.packing3d import _lower

    pairs = [(a, b) for a, b in combinations(range(5), 2)]
    pairs += [(a + 5, b + 5) for a, b in pairs] + [(0, 5)]
    p, q = (np.array(v) for v in zip(*pairs, strict=True))
    overlap = np.linspace(2e-4, 1e-3, len(p))
    overlap[-1] = 1e-5  # the bridge is the weakest contact
    removed = _lower(10, p, q, overlap, len(p) - 3)
    assert removed.sum() == 3 and not removed[-1]
    live = ~removed
    g = sp.coo_matrix((np.ones(live.sum()), (p[live], q[live])), shape=(10, 10))
    assert connected_components(g, directed=False)[0] == 1
    deg = np.bincount(np.concatenate([p[live], q[live]]), minlength=10)
    assert deg.min() >= 3
    # a target below what degree >= 3 allows is refused with the reason
    with pytest.raises(PackingError, match="3 bonds or more"):
        _lower(10, p, q, overlap, 10)


def test_lowering_keeps_the_fabric_isotropic(packings):
    # the weakest contacts of a fixed-cell jammed packing follow its residual deviatoric
    # stress; with the stress and fabric corrections the unbonded network is more isotropic
    # than the jammed contacts it came from (measured 0.009 against 0.027 at 5,000 spheres)
    for g in (4.0, 5.0):
        m = packings[g].meta
        assert m["fabric_anisotropy"] < m["jammed"]["fabric_anisotropy"]
        assert m["protocol"]["fabric_passes"] >= 1


#: Digests of packings made before the jamming driver moved to granbounds.core.jamming and
#: the kernels learnt other contact laws (commit 242f24d): the default protocol must keep
#: giving the same bits.  (Same bits on another platform are not promised: numba may compile
#: the kernels differently there; update the digests then, after checking the protocol.)
REFERENCE_DIGESTS = {
    (("dim", 3), ("gamma", 6.0), ("n", 150), ("seed", 3)): (
        "78031a9458bce9844f3d3c4fd443763affd19f23bee3d9a0f934b772199f9c6c"
    ),
    (("dim", 3), ("gamma", 4.5), ("n", 80), ("seed", 4)): (
        "56bc8a42d9de0cc73baae93ceaac88ad65e7135b2598b0612c8dcd261424bbf7"
    ),
    (("dim", 3), ("gamma", 8.0), ("n", 250), ("seed", 0)): (
        "3b018db33489c292313a26ce000597579f944e5e272a5fa3599f95ef05c7e137"
    ),
}


@pytest.mark.parametrize("kwargs", list(REFERENCE_DIGESTS), ids=str)
def test_same_bits_as_before(kwargs):
    assert array_digest(generate_packing(**dict(kwargs))) == REFERENCE_DIGESTS[kwargs]
