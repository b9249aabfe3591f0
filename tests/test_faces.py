"""Polygons on the torus (docs/theory/cell.rst) and the identities (docs/theory/identities.rst) on
the faces: Euler, ``sum_c h_c l_c^T = A I``, dual equilibrium, primal closure."""

import numpy as np
import pytest
import reference as ref
from conftest import extend, triangular_with_dangling
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import granbounds as gb
from granbounds.errors import TopologyError

RANDOM_CASES = [(60, 3.6, 1), (80, 4.5, 2), (120, 6.0, 3), (200, 5.0, 4), (40, 4.0, 5)]


def random_cases():
    return [gb.random_network(n, gamma, seed=seed) for n, gamma, seed in RANDOM_CASES]


def all_cases():
    return [
        gb.square_lattice(4, 4),
        gb.square_lattice(5, 3, spacing=0.7),
        gb.triangular_lattice(4, 2),
        gb.triangular_lattice(5, 3, spacing=1.3),
        gb.honeycomb_lattice(3, 2),
        gb.honeycomb_lattice(4, 3, spacing=0.8),
        triangular_with_dangling(),
        *random_cases(),
    ]


CASE_IDS = [
    "square4x4",
    "square5x3",
    "tri4x2",
    "tri5x3",
    "honey3x2",
    "honey4x3",
    "tri+dangling",
    *[f"random{n}-{g}" for n, g, _ in RANDOM_CASES],
]


# -- counts
@pytest.mark.parametrize(
    "make, faces_per_particle",
    [
        (lambda: gb.square_lattice(4, 4), 1.0),
        (lambda: gb.square_lattice(6, 3), 1.0),
        (lambda: gb.triangular_lattice(4, 2), 2.0),
        (lambda: gb.triangular_lattice(3, 4), 2.0),
        (lambda: gb.honeycomb_lattice(3, 2), 0.5),
        (lambda: gb.honeycomb_lattice(2, 3), 0.5),
    ],
)
def test_lattice_polygon_counts(make, faces_per_particle):
    a = make()
    f = gb.polygons(a)
    assert f.n_polygons == round(faces_per_particle * a.n_particles)
    # every face of a lattice is the same polygon: 4-gons, triangles, hexagons
    side = {1.0: 4, 2.0: 3, 0.5: 6}[faces_per_particle]
    assert (f.sizes == side).all()
    assert a.n_particles - a.n_contacts + f.n_polygons == 0


@pytest.mark.parametrize("index", range(len(CASE_IDS)), ids=CASE_IDS)
def test_euler_on_the_torus(index):
    a = all_cases()[index]
    f = gb.polygons(a)
    assert a.n_particles - a.n_contacts + f.n_polygons == 0
    assert f.sizes.sum() == 2 * a.n_contacts
    assert len(f.left) == len(f.right) == a.n_contacts


# -- against the loop-based face walk
@pytest.mark.parametrize("index", range(len(CASE_IDS)), ids=CASE_IDS)
def test_faces_match_reference_walk(index):
    a = all_cases()[index]
    f = gb.polygons(a)
    r = ref.face_geometry(a)
    assert f.n_polygons == len(r["walks"])
    # the same partition of half-edges into faces, up to relabelling
    ours = np.empty(2 * a.n_contacts, np.int64)
    ours[0::2] = f.left
    ours[1::2] = f.right
    assert ref.same_partition(ours, r["face_of"])
    sizes = sorted(len(w) for w in r["walks"])
    assert sorted(f.sizes.tolist()) == sizes
    # no face winds around the cell
    assert np.abs(r["winding"]).max() < 1e-9 * a.box.max()
    scale = np.abs(a.branch_vectors).max()
    np.testing.assert_allclose(f.rotated_polygon_vectors, r["g"], rtol=0, atol=1e-12 * scale)
    np.testing.assert_allclose(f.polygon_vectors, r["h"], rtol=0, atol=1e-12 * scale)
    # centres: same points modulo the cell
    relabel = {int(x): int(y) for x, y in zip(ours, r["face_of"], strict=False)}
    mine = np.array([f.centres[k] for k in sorted(relabel)])
    theirs = np.array([r["centres"][relabel[k]] for k in sorted(relabel)])
    d = mine - theirs
    d -= a.box * np.round(d / a.box)
    assert np.abs(d).max() < 1e-12 * a.box.max()
    assert ((f.centres >= 0) & (f.centres < a.box)).all()


def test_polygon_vectors_are_rotated():
    a = gb.random_network(50, 4.5, seed=11)
    f = gb.polygons(a)
    g, h = f.rotated_polygon_vectors, f.polygon_vectors
    np.testing.assert_array_equal(h[:, 0], -g[:, 1])
    np.testing.assert_array_equal(h[:, 1], g[:, 0])
    # h_c roughly parallel to l_c: positive projection on a random network
    assert (np.einsum("ca,ca->c", h, a.branch_vectors) > 0).all()


def test_square_lattice_polygon_vectors_by_hand():
    # the dual of the square lattice of spacing s is the square lattice of face centres:
    # g_c is l_c rotated clockwise (left face to right face), h_c = rot90(g_c) = l_c
    s = 0.8
    a = gb.square_lattice(4, 3, spacing=s)
    f = gb.polygons(a)
    l = a.branch_vectors
    np.testing.assert_allclose(f.polygon_vectors, l, atol=1e-14)
    np.testing.assert_allclose(
        f.rotated_polygon_vectors, np.stack([l[:, 1], -l[:, 0]], 1), atol=1e-14
    )
    np.testing.assert_allclose(np.sort(f.centres, axis=0)[0], [0.5 * s, 0.5 * s], atol=1e-14)


def test_honeycomb_dual_is_triangular():
    # hexagon centres of the honeycomb of bond length a form a triangular lattice of
    # spacing sqrt(3) a, and h_c is parallel to l_c with |h_c| = sqrt(3) a
    a_len = 0.9
    a = gb.honeycomb_lattice(3, 2, spacing=a_len)
    f = gb.polygons(a)
    h, l = f.polygon_vectors, a.branch_vectors
    np.testing.assert_allclose(np.hypot(*h.T), np.sqrt(3.0) * a_len, rtol=1e-13)
    cross = h[:, 0] * l[:, 1] - h[:, 1] * l[:, 0]
    assert np.abs(cross).max() < 1e-12
    assert (np.einsum("ca,ca->c", h, l) > 0).all()


# -- dangling contacts
def test_dangling_contact_has_one_face_and_zero_polygon_vector():
    a = triangular_with_dangling()
    f = gb.polygons(a)
    c = a.n_contacts - 1  # the contact of the degree-one particle
    assert a.degree[-1] == 1
    assert f.left[c] == f.right[c]
    assert (f.rotated_polygon_vectors[c] == 0).all()
    assert (f.polygon_vectors[c] == 0).all()
    # the triangle with the dangling contact has 3 + 2 half-edges; nothing else changed
    assert f.n_polygons == 32
    assert sorted(f.sizes.tolist()) == [3] * 31 + [5]
    others = np.delete(np.arange(a.n_contacts), c)
    assert (f.left[others] != f.right[others]).all()


# In a thin cell the same face lies on both sides of a load-bearing contact (in another
# periodic image): left == right there, yet g_c is a lattice vector, not 0 (a bug once).
@pytest.mark.parametrize(
    "make",
    [
        lambda: gb.square_lattice(1, 3),
        lambda: gb.square_lattice(3, 1),
        lambda: gb.honeycomb_lattice(1, 2),
    ],
    ids=["square1x3", "square3x1", "honeycomb1x2"],
)
def test_thin_cell_same_face_on_both_sides(make):
    a = make()
    f = gb.polygons(a)
    r = ref.face_geometry(a)
    # the reference walk satisfies identity 2 here ...
    np.testing.assert_allclose(
        np.einsum("ca,cb->ab", r["h"], a.branch_vectors), a.area * np.eye(2), atol=1e-12 * a.area
    )
    # ... and so must the library
    np.testing.assert_allclose(f.rotated_polygon_vectors, r["g"], atol=1e-12)


# -- identities of docs/theory/identities.rst
@pytest.mark.parametrize("index", range(len(CASE_IDS)), ids=CASE_IDS)
@pytest.mark.parametrize("centres", ["mean", "shifted"])
def test_sum_h_l_is_area_identity(index, centres):
    # identity 2: sum_c h_c l_c^T = A I, for any choice of polygon centres
    a = all_cases()[index]
    l = a.branch_vectors
    if centres == "mean":
        h = gb.polygons(a).polygon_vectors
    else:
        rng = np.random.default_rng(index)
        n_faces = len(ref.face_walks(a)[0])
        offsets = rng.normal(scale=0.3 * np.sqrt(a.area / a.n_particles), size=(n_faces, 2))
        r = ref.face_geometry(a, centre_offsets=offsets)
        unshifted = ref.face_geometry(a)
        assert np.abs(r["g"] - unshifted["g"]).max() > 1e-3  # the centres did move
        h = r["h"]
    total = np.einsum("ca,cb->ab", h, l)
    np.testing.assert_allclose(total, a.area * np.eye(2), rtol=0, atol=1e-11 * a.area)


@pytest.mark.parametrize("index", range(len(CASE_IDS)), ids=CASE_IDS)
def test_dual_forces_are_in_equilibrium(index):
    # identity 3: f_c = sigma h_c + phi_S - phi_R balance at every particle, for any phi
    a = all_cases()[index]
    f = gb.polygons(a)
    rng = np.random.default_rng(100 + index)
    sigma = rng.normal(size=(2, 2))
    phi = rng.normal(size=(f.n_polygons, 2))
    forces = f.polygon_vectors @ sigma.T + phi[f.right] - phi[f.left]
    net = ref.particle_force_sums(a, forces)
    scale = np.abs(forces).max()
    assert np.abs(net).max() < 1e-12 * scale * a.degree.max()
    # the same with the half-edges' reference polygon vectors and shifted centres
    offsets = rng.normal(size=(f.n_polygons, 2))
    r = ref.face_geometry(a, centre_offsets=offsets)
    forces = r["h"] @ sigma.T + phi[r["right"]] - phi[r["left"]]
    net = ref.particle_force_sums(a, forces)
    assert np.abs(net).max() < 1e-12 * np.abs(forces).max() * a.degree.max()


def test_dual_equilibrium_test_can_fail():
    # the same check with the polygon vectors of the wrong sign of phi does not balance
    a = gb.random_network(60, 4.5, seed=7)
    f = gb.polygons(a)
    rng = np.random.default_rng(0)
    phi = rng.normal(size=(f.n_polygons, 2))
    forces = phi[f.left] + phi[f.right]
    assert np.abs(ref.particle_force_sums(a, forces)).max() > 1e-3


@pytest.mark.parametrize("index", range(len(CASE_IDS)), ids=CASE_IDS)
def test_primal_relative_displacements_close_around_polygons(index):
    # identity 4: Delta_c = E l_c + u_q - u_p sums to zero around every face walk
    a = all_cases()[index]
    rng = np.random.default_rng(200 + index)
    E = rng.normal(size=(2, 2))
    u = rng.normal(size=(a.n_particles, 2))
    p, q = a.contacts.T
    delta = a.branch_vectors @ E.T + u[q] - u[p]
    walks, _ = ref.face_walks(a)
    worst = 0.0
    for walk in walks:
        total = np.zeros(2)
        for hh in walk:
            c, forward = divmod(hh, 2)
            total += delta[c] if forward == 0 else -delta[c]
        worst = max(worst, np.abs(total).max())
    assert worst < 1e-12 * np.abs(delta).max() * max(len(w) for w in walks)


# -- topology errors
def test_crossing_contacts_are_refused():
    a = gb.square_lattice(4, 4)
    # both diagonals of the unit square at the origin: particles 0=(0,0), 1=(0,1),
    # 4=(1,0), 5=(1,1)
    assert np.allclose(a.x[[0, 1, 4, 5]], [[0, 0], [0, 1], [1, 0], [1, 1]])
    bad = extend(a, contacts=[[0, 5], [1, 4]], shift=[[0, 0], [0, 0]])
    with pytest.raises(TopologyError, match="cross"):
        gb.polygons(bad)


def test_crossing_contacts_refused_without_geometric_check():
    # the Euler characteristic catches the crossing too
    a = gb.square_lattice(4, 4)
    bad = extend(a, contacts=[[0, 5], [1, 4]], shift=[[0, 0], [0, 0]])
    with pytest.raises(TopologyError, match="not planar|tile the torus|cross"):
        gb.polygons(bad, check_planar=False)


def chain_along_x(n=6):
    # a ring of particles winding once around x: spans x but not y
    return gb.Assembly(
        box=[float(n), 2.0],
        x=np.stack([np.arange(n) + 0.5, np.full(n, 1.0)], 1),
        r=np.full(n, 0.4),
        contacts=np.stack([np.arange(n), (np.arange(n) + 1) % n], 1),
        shift=np.stack([np.arange(n) == n - 1, np.zeros(n)], 1).astype(int),
    )


def test_network_that_does_not_span_is_refused():
    with pytest.raises(TopologyError, match="span"):
        gb.polygons(chain_along_x())


def test_ladder_along_x_is_refused():
    # two rings along x joined by rungs: connected, still winds only along x
    n = 5
    ring = np.arange(n)
    x = np.concatenate(
        [np.stack([ring + 0.5, np.full(n, 1.0)], 1), np.stack([ring + 0.5, np.full(n, 2.0)], 1)]
    )
    wrap = (ring == n - 1).astype(int)
    contacts = np.concatenate(
        [
            np.stack([ring, (ring + 1) % n], 1),
            np.stack([n + ring, n + (ring + 1) % n], 1),
            np.stack([ring, n + ring], 1),
        ]
    )
    shift = np.concatenate([np.stack([wrap, 0 * wrap], 1)] * 2 + [np.zeros((n, 2), int)])
    a = gb.Assembly(box=[n, 4.0], x=x, r=np.full(2 * n, 0.3), contacts=contacts, shift=shift)
    with pytest.raises(TopologyError, match="span"):
        gb.polygons(a)


def test_no_contacts_is_refused():
    a = gb.Assembly(
        box=[1, 1],
        x=[[0.5, 0.5]],
        r=[0.1],
        contacts=np.zeros((0, 2), int),
        shift=np.zeros((0, 2), int),
    )
    with pytest.raises(TopologyError):
        gb.polygons(a)


def test_crossing_k4_cluster_is_refused():
    from conftest import crossing_k4_arrays

    a = gb.Assembly(**crossing_k4_arrays(side=2.0, box=6.0))
    # Euler holds and no face winds, so only geometry can tell: the signed areas of the
    # faces (which must tile the cell once) ...
    with pytest.raises(TopologyError, match="do not tile the cell"):
        gb.polygons(a, check_planar=False)
    # ... and the crossing test, which names the two contacts
    with pytest.raises(TopologyError, match="cross"):
        gb.polygons(a)


def test_long_crossing_k4_cluster_is_refused():
    from conftest import crossing_k4_arrays

    a = gb.Assembly(**crossing_k4_arrays(side=3.0, box=6.0))
    with pytest.raises(TopologyError):
        gb.analyze(a)


@settings(max_examples=15, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(n=st.integers(20, 400), gamma=st.floats(3.5, 6.0), seed=st.integers(0, 2**31 - 1))
def test_property_faces_and_identities(n, gamma, seed):
    a = gb.random_network(n, gamma, seed=seed)
    f = gb.polygons(a)
    r = ref.face_geometry(a)
    assert a.n_particles - a.n_contacts + f.n_polygons == 0
    ours = np.empty(2 * a.n_contacts, np.int64)
    ours[0::2] = f.left
    ours[1::2] = f.right
    assert ref.same_partition(ours, r["face_of"])
    scale = np.abs(a.branch_vectors).max()
    np.testing.assert_allclose(f.rotated_polygon_vectors, r["g"], rtol=0, atol=1e-12 * scale)
    l = a.branch_vectors
    np.testing.assert_allclose(
        np.einsum("ca,cb->ab", f.polygon_vectors, l), a.area * np.eye(2), atol=1e-11 * a.area
    )
    rng = np.random.default_rng(seed)
    sigma = rng.normal(size=(2, 2))
    phi = rng.normal(size=(f.n_polygons, 2))
    forces = f.polygon_vectors @ sigma.T + phi[f.right] - phi[f.left]
    net = ref.particle_force_sums(a, forces)
    assert np.abs(net).max() < 1e-12 * np.abs(forces).max() * a.degree.max()


def test_crossing_across_the_cell_boundary_is_refused():
    # both diagonals of the face whose corners are (7, 7), (8, 7), (7, 8), (8, 8) of an
    # 8 x 8 square lattice: every diagonal leaves the cell
    a = gb.square_lattice(8, 8)

    def idx(i, j):
        return (i % 8) * 8 + j % 8

    bad = extend(
        a, contacts=[[idx(7, 7), idx(0, 0)], [idx(0, 7), idx(7, 0)]], shift=[[1, 1], [-1, 1]]
    )
    np.testing.assert_allclose(bad.branch_vectors[-2:], [[1, 1], [-1, 1]])
    with pytest.raises(TopologyError, match="cross"):
        gb.polygons(bad)


def test_overlapping_contacts_are_refused():
    # a contact over two lattice spacings runs along the lattice contact from its start
    a = gb.square_lattice(8, 8)
    bad = extend(a, contacts=[[3 * 8 + 3, 5 * 8 + 3]], shift=[[0, 0]])
    with pytest.raises(TopologyError, match="same direction|overlap"):
        gb.polygons(bad)


def test_small_random_network_whose_image_band_is_too_thin():
    """Found by hypothesis: 20 points where the half-cell band of images gave 61 edges."""
    from granbounds.planar.triangulation import random_network

    a = random_network(20, 4.0, seed=13404)
    faces = gb.polygons(a)
    assert a.n_particles - a.n_contacts + faces.n_polygons == 0
