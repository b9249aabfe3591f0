"""Tests of the packing generator: protocol invariants, reproducibility, isotropy.

Reference quantities are recomputed here independently of the generator: touching pairs and
overlaps with a periodic k-d tree, the power triangulation afresh, forces from the harmonic
law, fabric eigenvalues in closed form.
"""

import numpy as np
import pytest
import scipy.sparse as sp
from reference import array_digest
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from granbounds import analyze, periodic_triangulation, polygons
from granbounds.planar.packing import (
    DEFAULT_PRESSURE,
    FORCE_TOL,
    PackingError,
    eta_relation,
    fabric_anisotropy,
    generate_packing,
    lognormal_radii,
)

N = 800
TARGETS = (3.5, 4.0, 5.0, 6.0)


@pytest.fixture(scope="module")
def packings():
    return {g: generate_packing(N, g, seed=3) for g in TARGETS}


def touching_pairs(a):
    """All overlapping pairs (p < q) by a periodic k-d tree, with gap / (r_p + r_q)."""
    tree = cKDTree(a.x, boxsize=a.box)
    pairs = tree.query_pairs(2.0 * a.r.max(), output_type="ndarray")
    d = a.x[pairs[:, 1]] - a.x[pairs[:, 0]]
    d -= a.box * np.round(d / a.box)
    s = a.r[pairs[:, 0]] + a.r[pairs[:, 1]]
    gap = (np.hypot(d[:, 0], d[:, 1]) - s) / s
    touch = gap < 0
    return pairs[touch], gap[touch]


def keys(p, q, n):
    lo, hi = np.minimum(p, q), np.maximum(p, q)
    return lo * n + hi


def bond_gaps(a):
    l = a.branch_vectors
    s = a.r[a.contacts].sum(axis=1)
    return (np.hypot(l[:, 0], l[:, 1]) - s) / s


@pytest.mark.parametrize("gamma", TARGETS)
def test_coordination_number_on_target(packings, gamma):
    a = packings[gamma]
    assert abs(a.coordination_number - gamma) <= 0.01
    assert a.meta["coordination_number"] == pytest.approx(2 * a.n_contacts / a.n_particles)
    assert a.kn == 1.0 and a.kt == 0.5
    for key in ("n", "gamma", "cv", "aspect", "seed", "rattlers_removed", "bonds_added"):
        assert key in a.meta


@pytest.mark.parametrize("gamma", TARGETS)
def test_no_rattlers_and_accepted_by_analyze(packings, gamma):
    a = packings[gamma]
    assert a.degree.min() >= 2
    n = a.n_particles
    g = sp.coo_matrix((np.ones(a.n_contacts), tuple(a.contacts.T)), shape=(n, n))
    assert connected_components(g, directed=False)[0] == 1
    result = analyze(a)
    assert result.removed.n_removed == 0
    assert result.diagnostics["bound_chain"]["holds"]


@pytest.mark.parametrize("gamma", TARGETS)
def test_bonds_are_power_triangulation_edges(packings, gamma):
    a = packings[gamma]
    faces = polygons(a, check_planar=True)
    assert a.n_particles - a.n_contacts + faces.n_polygons == 0
    tri, tri_shift = periodic_triangulation(a.x, a.box, radii=a.r)
    n = a.n_particles

    def canon(c, s):
        flip = (c[:, 0] > c[:, 1]) | (
            (c[:, 0] == c[:, 1]) & ((s[:, 0] < 0) | ((s[:, 0] == 0) & (s[:, 1] < 0)))
        )
        p = np.where(flip, c[:, 1], c[:, 0])
        q = np.where(flip, c[:, 0], c[:, 1])
        s = np.where(flip[:, None], -s, s)
        return set(zip(p.tolist(), q.tolist(), s[:, 0].tolist(), s[:, 1].tolist(), strict=True))

    bonds = canon(a.contacts, a.shift)
    assert len(bonds) == a.n_contacts
    assert bonds <= canon(tri, tri_shift)
    assert len(tri) == 3 * n


def test_touching_pairs_and_gap_order(packings):
    jammed = {g: packings[g].meta["jammed"]["coordination_number"] for g in TARGETS}
    for g, a in packings.items():
        pairs, _ = touching_pairs(a)
        bond_keys = set(keys(a.contacts[:, 0], a.contacts[:, 1], a.n_particles).tolist())
        touch_keys = set(keys(pairs[:, 0], pairs[:, 1], a.n_particles).tolist())
        gaps = bond_gaps(a)
        if g >= jammed[g]:
            # every touching pair is bonded; the added bonds are near-contacts
            assert touch_keys <= bond_keys
            assert a.meta["bonds_removed"] == 0
            if g <= 5:
                assert gaps.max() < 0.5  # Gamma = 6 also bridges the rattler holes
            assert gaps.max() == pytest.approx(a.meta["added_gap"]["max"], abs=1e-12)
        else:
            # only touching pairs are bonded
            assert (gaps < 0).all()
            assert bond_keys <= touch_keys
            assert a.meta["bonds_added"] == 0


def test_increasing_gamma_bonds_the_nearest_gaps(packings):
    a5, a6 = packings[5.0], packings[6.0]
    # same seed, same jammed packing: Gamma = 6 is the whole triangulation, and the Gamma = 5
    # bonds are exactly its smallest normalised gaps
    assert np.array_equal(a5.x, a6.x)
    g6 = np.sort(bond_gaps(a6))
    g5 = np.sort(bond_gaps(a5))
    np.testing.assert_allclose(g5, g6[: len(g5)], atol=1e-12)


def test_overlaps_small_and_forces_balanced(packings):
    a = packings[4.0]
    pairs, gap = touching_pairs(a)
    overlap = -gap
    assert overlap.max() < 5e-3
    assert 1e-5 < overlap.mean() < 1e-3
    # harmonic forces f = delta (unit stiffness) of the touching pairs, recomputed
    d = a.x[pairs[:, 1]] - a.x[pairs[:, 0]]
    d -= a.box * np.round(d / a.box)
    length = np.hypot(d[:, 0], d[:, 1])
    delta = a.r[pairs].sum(axis=1) - length
    f = delta[:, None] * d / length[:, None]
    net = np.zeros_like(a.x)
    np.add.at(net, pairs[:, 0], -f)
    np.add.at(net, pairs[:, 1], f)
    # FIRE stops at max |F| <= FORCE_TOL of the mean contact force; removing the rattlers
    # (~10% of the disks, each with <= 2 contacts, some loaded) leaves a few of their
    # neighbours out of balance, so bound the typical and the 90% residual
    residual = np.hypot(*net.T) / delta.mean()
    assert np.median(residual) < 0.5 * FORCE_TOL
    assert np.quantile(residual, 0.9) < FORCE_TOL
    pressure = np.sum(delta * length) / (2 * a.area)
    assert 0.3 * DEFAULT_PRESSURE < pressure < 3 * DEFAULT_PRESSURE
    assert pressure == pytest.approx(a.meta["pressure"], rel=0.2)


def test_jammed_network_is_isostatic_and_in_the_triangulation(packings):
    # frictionless jammed disks without rattlers: Gamma_J = 4 + O(sqrt(p)) (isostaticity;
    # a finite cell and the 2% force tolerance allow a little below), every touching pair an
    # edge of the power triangulation
    for a in packings.values():
        jammed = a.meta["jammed"]
        assert 3.9 < jammed["coordination_number"] < 4.2
        assert jammed["contacts_not_in_triangulation"] == 0
        assert 0 < a.meta["rattlers_removed"] < 0.15 * N


def test_solid_fraction_sane(packings):
    for a in packings.values():
        assert 0.80 < a.meta["eta_packing"] < 0.88  # jammed polydisperse disks ~0.84
        assert a.meta["eta"] == pytest.approx(a.solid_fraction)
        assert a.solid_fraction < a.meta["eta_packing"]  # rattlers removed
        assert a.meta["eta_relation"] == pytest.approx(eta_relation(a.coordination_number))


def test_eta_relation_closed_form():
    assert eta_relation(4.0) == pytest.approx(np.pi / 4)
    assert eta_relation(6.0) == pytest.approx(np.pi / 6 * np.sqrt(3))
    assert eta_relation(3.0) == pytest.approx(np.pi / 3 / np.sqrt(3))


def test_lower_gamma_keeps_two_bonds_and_spans(packings):
    a = packings[3.5]
    assert a.meta["bonds_removed"] > 0
    assert a.degree.min() >= 2
    assert a.meta["min_degree"] == a.degree.min()


def test_fabric_anisotropy_closed_forms():
    theta = np.linspace(0, np.pi, 360, endpoint=False)
    ring = np.column_stack([np.cos(theta), np.sin(theta)])
    assert fabric_anisotropy(ring)[0] == pytest.approx(0.0, abs=1e-12)
    along_x = np.tile([1.0, 0.0], (10, 1))
    assert fabric_anisotropy(along_x)[0] == pytest.approx(2.0)
    # density (1 + a cos 2 theta)/pi on [0, pi): F_xx - F_yy = a / 2, anisotropy a
    w = 1 + 0.3 * np.cos(2 * theta)
    n = ring * np.sqrt(w / w.mean())[:, None]
    assert fabric_anisotropy(n)[0] == pytest.approx(0.3, rel=1e-9)


def test_isotropy(packings):
    # M ~ 2000 independent isotropic normals give an anisotropy ~ sqrt(pi/M) ~ 0.04 with a
    # Rayleigh tail exp(-(a/(4 sigma))^2/2), sigma = (8M)^-1/2: a > 0.15 is beyond 5 sigma
    for a in packings.values():
        n = a.normals
        fab = n.T @ n / len(n)
        expected = 2 * np.hypot(fab[0, 0] - fab[1, 1], 2 * fab[0, 1]) / np.trace(fab)
        assert a.meta["fabric_anisotropy"] == pytest.approx(expected, abs=1e-12)
        assert expected < 0.15


def test_aspect_ratio_and_mean_radius():
    a = generate_packing(300, 4.5, aspect=2.0, seed=1)
    assert a.box[0] / a.box[1] == pytest.approx(2.0, rel=1e-12)
    assert abs(a.coordination_number - 4.5) <= 1.0 / a.n_particles + 1e-12
    rng = np.random.default_rng(0)
    r = lognormal_radii(200_000, 0.2, rng)
    assert r.mean() == pytest.approx(1.0, abs=3e-3)
    assert r.std() / r.mean() == pytest.approx(0.2, rel=2e-2)


def test_same_seed_same_file(tmp_path):
    paths = []
    for i, seed in enumerate((5, 5, 6)):
        p = tmp_path / f"a{i}.npz"
        generate_packing(200, 4.5, seed=seed).save(p)
        paths.append(p.read_bytes())
    assert paths[0] == paths[1]
    assert paths[0] != paths[2]


@pytest.mark.parametrize(
    "kwargs",
    [
        {"n": 9, "gamma": 4},
        {"n": 100, "gamma": 2.9},
        {"n": 100, "gamma": 6.1},
        {"n": 100, "gamma": float("nan")},
        {"n": 100, "gamma": 4, "cv": -0.1},
        {"n": 100, "gamma": 4, "aspect": 0.0},
        {"n": 100, "gamma": 4, "seed": -1},
        {"n": 100.5, "gamma": 4},
    ],
)
def test_bad_parameters(kwargs):
    with pytest.raises(PackingError):
        generate_packing(**kwargs)


def test_isotropy_moderate_n():
    # 5,000 disks, M ~ 11,700 bonds: sigma = (8M)^-1/2 ~ 0.0033 per fabric component, the
    # anisotropy 4 |(F_xx - F_yy)/2, F_xy| is Rayleigh with scale 0.013; 0.06 is 4.6 scales
    # (chance 2e-5 for independent normals; packing normals are, if anything, more regular)
    a = generate_packing(5000, 5.0, seed=11)
    assert a.meta["fabric_anisotropy"] < 0.06
    assert a.meta["jammed"]["fabric_anisotropy"] < 0.06


#: Digests of packings made before the jamming driver moved to granbounds.core.jamming and
#: the kernels learnt other contact laws (commit 242f24d): the default protocol must keep
#: giving the same bits.  (Same bits on another platform are not promised: numba may compile
#: the kernels differently there; update the digests then, after checking the protocol.)
REFERENCE_DIGESTS = {
    (("gamma", 4.0), ("n", 150), ("seed", 1)): (
        "5111a3c21d88e18f7a508c6bf016626169ee535cf827b1142052c0eb1b1e8154"
    ),
    (("aspect", 1.5), ("cv", 0.1), ("gamma", 5.5), ("n", 200), ("seed", 2)): (
        "e3744ad4dbb557f0de3dedd2732a1bf93ce6645c46fd6cf3eda4ab8adcffe9c7"
    ),
    (("gamma", 3.2), ("n", 120), ("seed", 5)): (
        "615aac1873392ed37262bbeda9ea9d04e974a486644cb41f1cfc2ccdbb76b504"
    ),
}


@pytest.mark.parametrize("kwargs", list(REFERENCE_DIGESTS), ids=str)
def test_same_bits_as_before(kwargs):
    assert array_digest(generate_packing(**dict(kwargs))) == REFERENCE_DIGESTS[kwargs]
