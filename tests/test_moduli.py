"""Moduli and bounds (docs/theory/moduli.rst): closed forms on lattices, the bound chain,
duality, Loewner order of the trial tensors, kt = 0, degree-one particles and rattlers."""

from fractions import Fraction

import numpy as np
import pytest
import reference as ref
from conftest import extend, square_with_rattler_and_cluster, triangular_with_dangling
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import granbounds as gb
from granbounds.analysis.moduli import ESTIMATES, LOADINGS, particle_network, polygon_network
from granbounds.errors import FloppyNetworkError

SQ3 = np.sqrt(3.0)
CHAIN_ORDER = ESTIMATES[::-1]  # uniform_stress <= ... <= uniform_strain


def assert_chain(analysis, rtol=1e-9):
    for name, est in analysis.moduli.items():
        values = [getattr(est, k) for k in CHAIN_ORDER]
        values = [v for v in values if v is not None]
        assert all(np.isfinite(values)), (name, values)
        for lo, hi in zip(values[:-1], values[1:], strict=False):
            assert lo <= hi * (1 + rtol), (name, est.as_dict())


def modulus(analysis, loading, estimate):
    return getattr(analysis.moduli[loading], estimate)


def close(a, b, rtol=1e-12):
    return abs(a - b) <= rtol * abs(b)


# -- lattices: closed forms
# Uniform strain (eq. 9) gives, for the flattened unit loading e = E,
#   modulus = e.C.e / 4 = (1 / 4A) sum_c |l_c|^2 [kn (n.E.n)^2 + kt (t.E.n)^2].
# K (E = I): n.E.n = 1, t.E.n = 0.  G_pure (E = diag(1,-1)): n.E.n = cos 2t, t.E.n = -sin 2t.
# G_simple (E = [[0,1],[1,0]]): n.E.n = sin 2t, t.E.n = cos 2t  (t = angle of n).
#
# Square lattice, spacing s: M = 2N, A = N s^2, bonds at t = 0 and 90 degrees:
#   K = kn/2, G_pure = kn/2 (cos^2 2t = 1), G_simple = kt/2 (cos^2 2t = 1 in the t-term);
#   with m = M/A = 2/s^2, <l^2> = s^2: m kn <l^2>/4 = kn/2 = K and
#   m (kn+kt) <l^2>/8 = (kn+kt)/4 = (G_pure + G_simple)/2.
# Triangular lattice, spacing s: M = 3N, A = N (sqrt3/2) s^2, m = 2 sqrt3/s^2, bonds at
#   0, 60, 120 degrees: cos^2 2t and sin^2 2t average to 1/2 over them, so
#   K = m kn s^2/4 = sqrt3/2 kn and G_pure = G_simple = m (kn+kt) s^2/8 = sqrt3/4 (kn+kt).
# Both are Bravais lattices: every particle is a centre of inversion symmetry, so the forces
# of the uniform field balance and the uniform strain is the exact field.


def square_closed_form(kn, kt):
    s = 1.0  # the moduli do not depend on the spacing
    m, l2 = 2.0 / s**2, s**2
    return {
        "K": m * kn * l2 / 4,
        "G_pure": kn / 2,
        "G_simple": kt / 2,
        "G": m * (kn + kt) * l2 / 8,
    }


def triangular_closed_form(kn, kt):
    s = 1.0
    m, l2 = 2.0 * SQ3 / s**2, s**2
    g = m * (kn + kt) * l2 / 8
    return {"K": m * kn * l2 / 4, "G_pure": g, "G_simple": g, "G": g}


LATTICE_PARAMS = [(4, 4, 1.0, 1.0, 0.5), (5, 3, 0.7, 2.3, 0.1), (3, 6, 1.9, 0.4, 1.7)]


@pytest.mark.parametrize("nx, ny, spacing, kn, kt", LATTICE_PARAMS)
def test_square_lattice_closed_form(nx, ny, spacing, kn, kt):
    an = gb.analyze(gb.square_lattice(nx, ny, spacing=spacing, kn=kn, kt=kt))
    expected = square_closed_form(kn, kt)
    assert np.isclose(expected["K"], kn / 2) and np.isclose(expected["G"], (kn + kt) / 4)
    for loading, value in expected.items():
        # uniform strain is exact; so is uniform stress: the dual of the square lattice is
        # the square lattice of face centres (h_c = l_c), also Bravais
        for est in ESTIMATES:
            assert close(modulus(an, loading, est), value), (loading, est)


@pytest.mark.parametrize("nx, ny, spacing, kn, kt", LATTICE_PARAMS)
def test_triangular_lattice_closed_form(nx, ny, spacing, kn, kt):
    an = gb.analyze(gb.triangular_lattice(nx, ny, spacing=spacing, kn=kn, kt=kt))
    expected = triangular_closed_form(kn, kt)
    assert np.isclose(expected["K"], SQ3 / 2 * kn) and np.isclose(
        expected["G"], SQ3 / 4 * (kn + kt)
    )
    for loading, value in expected.items():
        for est in ("uniform_strain", "local_upper", "exact_strain", "exact_stress"):
            assert close(modulus(an, loading, est), value), (loading, est)
    # the dual (honeycomb of triangle centres) is not Bravais: the shear lower bounds are
    # strictly below the exact value, while the bulk is exact from both sides
    assert modulus(an, "G", "uniform_stress") < expected["G"] * (1 - 1e-3)
    assert close(modulus(an, "K", "uniform_stress"), expected["K"], rtol=1e-11)
    assert_chain(an)


# Honeycomb lattice, bond length a: M = 3N/2, A = N (3 sqrt3/4) a^2, m = 2/(sqrt3 a^2).
# Its polygon network is the triangular lattice of hexagon centres (spacing sqrt3 a), with
# h_c parallel to n_c and |h_c|^2 = 3 a^2: a Bravais lattice, so the uniform force-potential
# field is compatible (every polygon is an inversion centre) and uniform stress is exact.
# Uniform stress (eq. 10) gives e.D.e = (1/A) sum_c |h_c|^2 [(n.S.n)^2/kn + (t.S.n)^2/kt]:
#   K = 1/(m <h^2>/kn) = kn/(2 sqrt3);
#   G = 1/(m <h^2> (1/kn + 1/kt)/2) = kn kt / (sqrt3 (kn + kt))   (bond angles 90, 210, 330).
# The primal is not Bravais: uniform strain is exact for K only (three-fold symmetric nodes),
#   K = m kn a^2/4 = kn/(2 sqrt3), G_uniform_strain = m (kn + kt) a^2/8 = (kn + kt)/(4 sqrt3).
@pytest.mark.parametrize("nx, ny, spacing, kn, kt", LATTICE_PARAMS)
def test_honeycomb_lattice_closed_form(nx, ny, spacing, kn, kt):
    an = gb.analyze(gb.honeycomb_lattice(nx, ny, spacing=spacing, kn=kn, kt=kt))
    m, h2, l2 = 2 / (SQ3 * spacing**2), 3 * spacing**2, spacing**2
    K = kn / (m * h2)
    G = 2 / (m * h2 * (1 / kn + 1 / kt))
    assert np.isclose(K, kn / (2 * SQ3)) and np.isclose(G, kn * kt / (SQ3 * (kn + kt)))
    for est in ESTIMATES:
        assert close(modulus(an, "K", est), K), est
    for loading in ("G_pure", "G_simple", "G"):
        for est in ("exact_strain", "exact_stress", "local_lower", "uniform_stress"):
            assert close(modulus(an, loading, est), G), (loading, est)
        assert close(modulus(an, loading, "uniform_strain"), m * (kn + kt) * l2 / 8)
        assert modulus(an, loading, "uniform_strain") > G * (1 + 1e-3)
    assert_chain(an)


@pytest.mark.parametrize("nx, ny", [(1, 3), (3, 1), (1, 1), (2, 2)])
def test_thin_cell_square_lattice_moduli(nx, ny):
    # one particle wide: every particle is bonded to its own image, and the same face lies
    # on both sides of the other contacts (left == right with g_c a lattice vector)
    an = gb.analyze(gb.square_lattice(nx, ny, kn=1.0, kt=0.5))
    for name, value in square_closed_form(1.0, 0.5).items():
        for est in ESTIMATES:
            assert close(modulus(an, name, est), value), (name, est)


@pytest.mark.parametrize("nx, ny", [(1, 1), (1, 2), (2, 1)])
def test_thin_cell_triangular_and_honeycomb_moduli(nx, ny):
    kn, kt = 1.0, 0.5
    an = gb.analyze(gb.triangular_lattice(nx, ny, kn=kn, kt=kt))
    for name, value in triangular_closed_form(kn, kt).items():
        for est in ("uniform_strain", "local_upper", "exact_strain", "exact_stress"):
            assert close(modulus(an, name, est), value, 1e-11), (name, est)
    assert_chain(an)
    an = gb.analyze(gb.honeycomb_lattice(nx, ny, kn=kn, kt=kt))
    G = kn * kt / (SQ3 * (kn + kt))
    for name in ("G_pure", "G_simple", "G"):
        for est in ("exact_strain", "exact_stress", "uniform_stress"):
            assert close(modulus(an, name, est), G, 1e-11), (name, est)
    assert close(modulus(an, "K", "uniform_stress"), kn / (2 * SQ3), 1e-11)
    assert_chain(an)


# -- uniform-strain formulas on any assembly
# K needs no isotropy: n.I.n = 1 and t.I.n = 0 for every contact, so K_us = m kn <l^2>/4
# exactly.  For G = (G_pure + G_simple)/2, cos^2 2t + sin^2 2t = 1 in both terms, so
# G_us = m (kn + kt) <l^2>/8 exactly as well; only G_pure and G_simple separately need isotropy.
@pytest.mark.parametrize("n, gamma, seed", [(50, 4.0, 1), (150, 5.5, 2), (300, 3.8, 3)])
def test_uniform_strain_formulas_exact_for_k_and_mean_g(n, gamma, seed):
    rng = np.random.default_rng(seed)
    kn, kt = rng.uniform(0.2, 3.0), rng.uniform(0.0, 2.0)
    a = gb.random_network(n, gamma, seed=seed)
    an = gb.analyze(a, kn=kn, kt=kt)
    l = ref.branch_vectors(a)
    m, l2 = a.n_contacts / a.area, float(np.mean((l**2).sum(axis=1)))
    assert close(modulus(an, "K", "uniform_strain"), m * kn * l2 / 4)
    assert close(modulus(an, "G", "uniform_strain"), m * (kn + kt) * l2 / 8)
    # and they are only statistical for the two shears separately
    assert not close(modulus(an, "G_pure", "uniform_strain"), m * (kn + kt) * l2 / 8, rtol=1e-6)


def test_uniform_estimates_match_loop_formulas():
    # eqs. 9 and 10 evaluated contact by contact with the reference polygon vectors
    a = gb.random_network(80, 4.7, seed=21)
    rng = np.random.default_rng(0)
    kn = rng.uniform(0.5, 2.0, a.n_contacts)
    kt = rng.uniform(0.1, 1.0, a.n_contacts)
    an = gb.analyze(a, kn=kn, kt=kt)
    l = ref.branch_vectors(a)
    h = ref.face_geometry(a)["h"]
    for name, e in LOADINGS.items():
        E = e.reshape(2, 2)
        w_strain, w_stress = 0.0, 0.0
        for c in range(a.n_contacts):
            n = l[c] / np.hypot(*l[c])
            S = ref.contact_matrix(n, kn[c], kt[c])
            C = ref.contact_matrix(n, 1 / kn[c], 1 / kt[c])
            w_strain += (E @ l[c]) @ S @ (E @ l[c])
            w_stress += (E @ h[c]) @ C @ (E @ h[c])
        assert close(modulus(an, name, "uniform_strain"), w_strain / a.area / 4, rtol=1e-11)
        assert close(modulus(an, name, "uniform_stress"), a.area / w_stress, rtol=1e-11)


# -- exact fields: equilibrium and compatibility
@pytest.mark.parametrize("loading", ["K", "G_pure", "G_simple", [[0.3, -1.1], [0.4, 0.8]]])
def test_exact_fields_equilibrated_and_compatible(loading):
    a = gb.random_network(120, 4.4, seed=5, kt=0.3)
    primal = gb.solve_fields(a, loading, network="particles")
    f = primal.duals["exact"]
    scale = np.abs(f).max()
    assert np.abs(ref.particle_force_sums(primal.assembly, f)).max() < 1e-9 * scale
    # the uniform strain field is not in equilibrium on a random network (the check bites)
    assert (
        np.abs(ref.particle_force_sums(primal.assembly, primal.duals["uniform"])).max()
        > 1e-3 * scale
    )
    dual = gb.solve_fields(a, loading, network="polygons")
    delta = dual.duals["exact"]
    walks, _ = ref.face_walks(dual.assembly)

    def worst_gap(d):
        gaps = [np.abs(sum(d[h // 2] * (1 if h % 2 == 0 else -1) for h in w)).max() for w in walks]
        return max(gaps)

    assert worst_gap(delta) < 1e-9 * np.abs(delta).max()
    assert worst_gap(dual.duals["uniform"]) > 1e-3 * np.abs(delta).max()


# -- chain, duality, Loewner
def loewner_and_duality(an, rtol=1e-9):
    C = an.stiffness_tensor
    D = an.compliance_tensor
    scale = np.abs(C).max()
    assert np.abs(C - C.T).max() <= 1e-12 * scale
    np.testing.assert_allclose(C @ D, np.eye(4), rtol=0, atol=1e-10)
    for est in ("uniform_strain", "local_upper"):
        gap = np.linalg.eigvalsh(an.trial_tensors[est] - C)
        assert gap.min() >= -rtol * scale, est
    for est in ("uniform_stress", "local_lower"):
        gap = np.linalg.eigvalsh(C - np.linalg.inv(an.trial_tensors[est]))
        assert gap.min() >= -rtol * scale, est
    # the local adjustment tensors sit inside the uniform ones
    gap = np.linalg.eigvalsh(an.trial_tensors["uniform_strain"] - an.trial_tensors["local_upper"])
    assert gap.min() >= -rtol * scale
    gap = np.linalg.eigvalsh(an.trial_tensors["uniform_stress"] - an.trial_tensors["local_lower"])
    assert gap.min() >= -rtol * np.abs(D).max()


def test_trial_tensors_give_the_moduli():
    an = gb.analyze(gb.random_network(100, 4.2, seed=6))
    for name, e in LOADINGS.items():
        for est in ("uniform_strain", "local_upper"):
            assert close(modulus(an, name, est), e @ an.trial_tensors[est] @ e / 4)
        for est in ("uniform_stress", "local_lower"):
            assert close(modulus(an, name, est), 1 / (e @ an.trial_tensors[est] @ e))
        assert close(modulus(an, name, "exact_strain"), e @ an.stiffness_tensor @ e / 4, 1e-10)
        assert close(modulus(an, name, "exact_stress"), 1 / (e @ an.compliance_tensor @ e), 1e-10)
        # certified two-sided bounds on the strain-controlled modulus (docs/theory/moduli.rst)
        lo = e @ np.linalg.inv(an.trial_tensors["local_lower"]) @ e / 4
        assert lo <= modulus(an, name, "exact_strain") * (1 + 1e-12)


@pytest.mark.parametrize(
    "make",
    [
        lambda: gb.random_network(200, 4.5, seed=1),
        lambda: gb.random_network(300, 3.6, seed=2, kn=3.0, kt=0.05),
        lambda: gb.random_network(100, 6.0, seed=3, kt=2.0),
        triangular_with_dangling,
        lambda: gb.honeycomb_lattice(3, 2),
    ],
)
def test_chain_duality_loewner(make):
    an = gb.analyze(make())
    assert_chain(an)
    loewner_and_duality(an)
    assert an.diagnostics["bound_chain"]["holds"]


def test_dual_exact_off_uses_duality():
    a = gb.random_network(150, 4.8, seed=8)
    full = gb.analyze(a)
    quick = gb.analyze(a, dual_exact=False)
    for name in full.moduli:
        assert close(
            modulus(quick, name, "exact_stress"), modulus(full, name, "exact_stress"), 1e-9
        )


@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    n=st.integers(20, 400),
    gamma=st.floats(3.5, 6.0),
    seed=st.integers(0, 2**31 - 1),
    kn=st.floats(0.05, 20.0),
    lam=st.floats(0.01, 3.0),
)
def test_property_random_networks(n, gamma, seed, kn, lam):
    a = gb.random_network(n, gamma, seed=seed, kn=kn, kt=lam * kn)
    an = gb.analyze(a)
    assert an.n_particles == n and an.n_contacts == a.n_contacts
    assert an.n_particles - an.n_contacts + an.n_polygons == 0
    assert_chain(an)
    loewner_and_duality(an)
    faces = gb.polygons(a)
    for net in (particle_network(a), polygon_network(a, faces)):
        K = net.operator
        scale = abs(K).sum(axis=1).max()
        assert abs(K - K.T).max() <= 1e-14 * scale
        null = np.zeros((K.shape[0], 2))
        null[0::2, 0] = 1.0
        null[1::2, 1] = 1.0
        assert np.abs(K @ null).max() <= 1e-13 * scale
        if K.shape[0] <= 300:
            w = np.linalg.eigvalsh(K.toarray())
            assert w.min() >= -1e-12 * scale
            assert (w < 1e-10 * scale).sum() == 2  # only the translations
        else:
            # with the translations in the null space, a Cholesky factor of the operator
            # with node 0 pinned proves K positive semi-definite with nullity exactly two
            np.linalg.cholesky(K[2:, 2:].toarray())


# -- degree-one particles, rattlers, clusters
def test_degree_one_particle_kept_and_carries_no_load():
    a = triangular_with_dangling(kt=0.5)
    an = gb.analyze(a)
    assert an.n_particles == 17 and an.n_contacts == a.n_contacts
    assert an.removed.n_removed == 0
    assert an.diagnostics["dangling_contacts"] == 1
    assert an.diagnostics["degree_one_particles"] == 1
    assert_chain(an)
    # the exact moduli are those of the lattice (the dangling contact carries no force),
    # but the dangling contact enters the uniform-strain energy
    lattice = triangular_closed_form(1.0, 0.5)
    for name, value in lattice.items():
        assert close(modulus(an, name, "exact_strain"), value, 1e-10)
        assert close(modulus(an, name, "exact_stress"), value, 1e-10)
    assert modulus(an, "K", "uniform_strain") > lattice["K"] * (1 + 1e-4)
    for v in an.stiffness_tensor.ravel():
        assert np.isfinite(v)


def test_rattler_and_detached_cluster_removed_and_reported():
    a = square_with_rattler_and_cluster()
    an = gb.analyze(a)
    assert an.n_particles == 16 and an.n_contacts == 32
    assert an.removed.rattlers.tolist() == [16]
    assert an.removed.cluster_particles.tolist() == [17, 18]
    assert an.removed.cluster_contacts.tolist() == [32]
    assert an.removed.n_clusters == 1
    d = an.to_json()["removed"]
    assert d["rattlers"]["count"] == 1 and d["rattlers"]["particles"] == [16]
    assert d["clusters"]["count"] == 1 and d["clusters"]["particles"] == [17, 18]
    assert d["clusters"]["contacts"] == [32]
    expected = square_closed_form(1.0, 0.5)
    for name, value in expected.items():
        for est in ESTIMATES:
            assert close(modulus(an, name, est), value), (name, est)
    # nothing removed from the plain lattice
    plain = gb.analyze(gb.square_lattice(4, 4))
    assert plain.removed.n_removed == 0
    assert plain.to_json()["removed"]["rattlers"]["count"] == 0


# -- kt = 0
@pytest.mark.parametrize(
    "make",
    [
        lambda: gb.triangular_lattice(4, 2, kt=0.0),
        lambda: gb.random_network(120, 6.0, seed=4, kt=0.0),
    ],
    ids=["triangular", "random6"],
)
def test_kt_zero_rigid_network_refuses_lower_bounds(make):
    an = gb.analyze(make())
    assert set(an.refused) == {"local_lower", "uniform_stress"}
    for reason in an.refused.values():
        assert "kt = 0" in reason
    assert an.compliance_tensor is None
    for name, est in an.moduli.items():
        assert est.local_lower is None and est.uniform_stress is None
        for k in ("uniform_strain", "local_upper", "exact_strain", "exact_stress"):
            v = getattr(est, k)
            assert v is not None and np.isfinite(v) and v > 0, (name, k)
    assert_chain(an)
    doc = an.to_json()
    assert doc["moduli"]["K"]["uniform_stress"] is None
    assert set(doc["refused"]) == {"local_lower", "uniform_stress"}


def test_kt_zero_triangular_closed_form():
    an = gb.analyze(gb.triangular_lattice(4, 2, kn=1.3, kt=0.0))
    expected = triangular_closed_form(1.3, 0.0)
    for name, value in expected.items():
        for est in ("uniform_strain", "local_upper", "exact_strain"):
            assert close(modulus(an, name, est), value, 1e-11), (name, est)


# Square lattice nx x ny with kt = 0: an x-bond only sees the x displacements of its ends and
# a y-bond only the y displacements, so every row can slide rigidly along x (ny modes of u_x)
# and every column along y (nx modes of u_y): nx + ny modes, two of them the translations.
@pytest.mark.parametrize("nx, ny", [(4, 4), (5, 3), (3, 2), (15, 15), (40, 10)])
def test_kt_zero_square_lattice_is_floppy(nx, ny):
    with pytest.raises(FloppyNetworkError) as info:
        gb.analyze(gb.square_lattice(nx, ny, kt=0.0))
    floppy = nx + ny - 2
    assert info.value.n_floppy == floppy
    assert not info.value.at_least
    assert f"{floppy} zero-energy" in str(info.value)


def test_kt_zero_degree_one_particles_are_floppy():
    # a degree-one particle with kt = 0 slides freely across its contact: one mode each
    with pytest.raises(FloppyNetworkError) as info:
        gb.analyze(triangular_with_dangling(kt=0.0))
    assert info.value.n_floppy == 1
    a = triangular_with_dangling(kt=0.0)
    h = SQ3 / 2
    # a second dangling particle in the triangle (1, 0), (2, 0), (3/2, h), bonded to particle 4
    assert np.allclose(a.x[4], [1.0, 0.0])
    two = extend(a, x=[[1.5, h / 3]], r=[0.1], contacts=[[4, a.n_particles]], shift=[[0, 0]])
    with pytest.raises(FloppyNetworkError) as info:
        gb.analyze(two)
    assert info.value.n_floppy == 2
    assert "2 zero-energy" in str(info.value)


def test_kt_override_argument():
    a = gb.random_network(80, 4.5, seed=9, kn=1.0, kt=0.5)
    an = gb.analyze(a, kn=2.0, kt=0.2)
    assert an.kn == 2.0 and an.kt == 0.2
    ref_an = gb.analyze(gb.random_network(80, 4.5, seed=9, kn=2.0, kt=0.2))
    for name in an.moduli:
        for est in ESTIMATES:
            assert close(modulus(an, name, est), modulus(ref_an, name, est), 1e-12)
    # moduli scale with kn at fixed lambda
    scaled = gb.analyze(a, kn=3.0, kt=1.5)
    base = gb.analyze(a)
    for name in an.moduli:
        for est in ESTIMATES:
            assert close(modulus(scaled, name, est), 3 * modulus(base, name, est), 1e-10)


# -- exact tensors against a dense solve of the reference operator
def _dense_reference_tensors(a):
    normals = None if a.normal is None else list(a.normal)
    C = ref.exact_energy_tensor(*ref.network_inputs(a, dual=False, normals=normals), a.area)
    D = ref.exact_energy_tensor(*ref.network_inputs(a, dual=True, normals=normals), a.area)
    return C, D


@pytest.mark.parametrize(
    "make",
    [
        lambda: gb.random_network(40, 4.0, seed=31, kn=1.3, kt=0.4),
        lambda: gb.random_network(70, 5.5, seed=32, kn=0.7, kt=1.1),
        lambda: triangular_with_dangling(kt=0.3),
    ],
)
def test_exact_tensors_match_dense_reference(make):
    a = make()
    an = gb.analyze(a)
    C, D = _dense_reference_tensors(a)
    np.testing.assert_allclose(an.stiffness_tensor, C, rtol=0, atol=1e-10 * np.abs(C).max())
    np.testing.assert_allclose(an.compliance_tensor, D, rtol=0, atol=1e-10 * np.abs(D).max())


def test_stored_core_mixed_assembly():
    from conftest import CORE_MIXED, build_core_mixed, tilted_normals

    a = gb.Assembly.load(CORE_MIXED)
    b = build_core_mixed()
    # bit for bit: the recipe uses correctly rounded operations only (no trigonometry)
    for name in ("box", "x", "r", "contacts", "shift", "normal", "kn", "kt"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
    t = np.random.default_rng(2002).uniform(-0.151, 0.151, b.n_contacts)
    with np.load(CORE_MIXED) as raw:
        np.testing.assert_array_equal(raw["normal"], tilted_normals(b.branch_vectors, t))
    # the tilt is the rational rotation's angle 2 arctan(t), up to round-off
    u = b.branch_vectors / np.linalg.norm(b.branch_vectors, axis=1)[:, None]
    cross = u[:, 0] * b.normal[:, 1] - u[:, 1] * b.normal[:, 0]
    tilt = np.arctan2(cross, (u * b.normal).sum(1))
    np.testing.assert_allclose(tilt, 2 * np.arctan(t), rtol=0, atol=1e-14)
    assert a.n_particles == 95 and a.n_contacts == 210
    an = gb.analyze(a)
    # removed: the rattler 92 and the detached pair 93-94 with its contact 209
    assert an.removed.rattlers.tolist() == [92]
    assert an.removed.cluster_particles.tolist() == [93, 94]
    assert an.removed.cluster_contacts.tolist() == [209]
    assert an.n_particles == 92 and an.n_contacts == 209
    assert an.diagnostics["dangling_contacts"] == 2
    assert an.n_particles - an.n_contacts + an.n_polygons == 0
    assert_chain(an)
    loewner_and_duality(an)
    pruned, _ = a.without_rattlers()
    C, D = _dense_reference_tensors(pruned)
    np.testing.assert_allclose(an.stiffness_tensor, C, rtol=0, atol=1e-10 * np.abs(C).max())
    np.testing.assert_allclose(an.compliance_tensor, D, rtol=0, atol=1e-10 * np.abs(D).max())
    # uniform estimates with the given (tilted) normals, contact by contact (eqs. 9, 10)
    kn, kt = pruned.contact_stiffness()
    l = ref.branch_vectors(pruned)
    h = ref.face_geometry(pruned)["h"]
    for name, e in LOADINGS.items():
        E = e.reshape(2, 2)
        w_strain = sum(
            (E @ l[c]) @ ref.contact_matrix(pruned.normal[c], kn[c], kt[c]) @ (E @ l[c])
            for c in range(pruned.n_contacts)
        )
        w_stress = sum(
            (E @ h[c]) @ ref.contact_matrix(pruned.normal[c], 1 / kn[c], 1 / kt[c]) @ (E @ h[c])
            for c in range(pruned.n_contacts)
        )
        assert close(modulus(an, name, "uniform_strain"), w_strain / pruned.area / 4, 1e-11)
        assert close(modulus(an, name, "uniform_stress"), pruned.area / w_stress, 1e-11)


def test_some_contacts_without_tangential_stiffness():
    # kt = 0 on a few contacts only is enough to refuse the lower bounds
    a = gb.random_network(100, 6.0, seed=12)
    kt = np.full(a.n_contacts, 0.5)
    kt[::7] = 0.0
    an = gb.analyze(a, kt=kt)
    assert set(an.refused) == {"local_lower", "uniform_stress"}
    assert an.moduli["K"].uniform_stress is None
    assert_chain(an)


# -- invariance: labels, orientation, position, symmetry of the cell ---------------------------
def _assert_same_analysis(an, bn, P=None, rtol=1e-10):
    P = np.eye(4) if P is None else P
    assert (an.n_particles, an.n_contacts, an.n_polygons) == (
        bn.n_particles,
        bn.n_contacts,
        bn.n_polygons,
    )
    for name in an.moduli:
        for est in ESTIMATES:
            assert close(modulus(bn, name, est), modulus(an, name, est), rtol), (name, est)
    pairs = [
        (an.stiffness_tensor, bn.stiffness_tensor),
        (an.compliance_tensor, bn.compliance_tensor),
    ]
    pairs += [(an.trial_tensors[k], bn.trial_tensors[k]) for k in an.trial_tensors]
    for T, U in pairs:
        np.testing.assert_allclose(U, P @ T @ P.T, rtol=0, atol=rtol * np.abs(T).max())


def _mixed():
    from conftest import build_core_mixed

    return build_core_mixed()


@pytest.mark.parametrize("make", [lambda: gb.random_network(120, 4.4, seed=41), _mixed])
def test_invariant_under_relabelling_and_reversal(make):
    from conftest import relabel

    a = make()
    rng = np.random.default_rng(42)
    b = relabel(
        a,
        rng.permutation(a.n_particles),
        rng.permutation(a.n_contacts),
        rng.random(a.n_contacts) < 0.5,
    )
    _assert_same_analysis(gb.analyze(a), gb.analyze(b))


SYMMETRIES = {
    "translate": ((1, 0), (0, 1)),
    "mirror-x": ((-1, 0), (0, 1)),
    "mirror-y": ((1, 0), (0, -1)),
    "swap-axes": ((0, 1), (1, 0)),
    "rotate90": ((0, -1), (1, 0)),
    "rotate180": ((-1, 0), (0, -1)),
}


@pytest.mark.parametrize("sym", SYMMETRIES)
@pytest.mark.parametrize("make", [lambda: gb.random_network(100, 4.8, seed=43), _mixed])
def test_covariant_under_symmetries_of_the_cell(make, sym):
    # x -> Q x + t maps every field, so the 4x4 tensors transform with P = Q (x) Q and the
    # moduli K, G_pure, G_simple (invariant loadings up to sign under these Q) do not change
    from conftest import transform

    a = make()
    Q = np.array(SYMMETRIES[sym], float)
    b = transform(a, Q, t=(0.37 * a.box[0], -0.61 * a.box[1]))
    np.testing.assert_allclose(b.branch_vectors, a.branch_vectors @ Q.T, atol=1e-12)
    _assert_same_analysis(gb.analyze(a), gb.analyze(b), P=np.kron(Q, Q))


@pytest.mark.parametrize("E", [[[1.0, 0.0], [0.0, 1.0]], [[0.3, -1.1], [0.4, 0.8]]])
def test_primal_and_dual_exact_fields_coincide(E):
    # the exact solution is unique (kt > 0): the equilibrium field of strain E and the
    # compatible field of the stress sigma = Cfull E carry the same contact forces
    a = gb.random_network(150, 4.6, seed=51, kt=0.4)
    an = gb.analyze(a)
    E = np.array(E)
    sigma = (an.stiffness_tensor @ E.ravel()).reshape(2, 2)
    primal = gb.solve_fields(a, E, network="particles")
    dual = gb.solve_fields(a, sigma, network="polygons")
    f_primal, f_dual = primal.duals["exact"], dual.values["exact"]
    np.testing.assert_allclose(f_dual, f_primal, rtol=0, atol=1e-9 * np.abs(f_primal).max())
    np.testing.assert_allclose(
        dual.duals["exact"], primal.values["exact"], rtol=0, atol=1e-9 * np.abs(f_primal).max()
    )


def test_any_trial_field_is_a_bound():
    # a random admissible field (any fluctuations) has a tensor above Cfull (primal) and
    # its dual counterpart above Dfull: the variational principles of eqs. 7 and 8
    a = gb.random_network(120, 4.2, seed=52)
    an = gb.analyze(a)
    rng = np.random.default_rng(0)
    for net, exact in (
        (particle_network(a), an.stiffness_tensor),
        (polygon_network(a, gb.polygons(a)), an.compliance_tensor),
    ):
        for scale in (1e-3, 0.1, 1.0):
            w = rng.normal(scale=scale, size=(4, net.n_nodes, 2))
            T = net.energy_tensor(net.edge_values(np.eye(4).reshape(4, 2, 2), w))
            assert np.linalg.eigvalsh(T - exact).min() >= -1e-10 * np.abs(exact).max()


# -- extreme stiffness ------------------------------------------------------------------------
@pytest.mark.parametrize("kn", [1e-300, 1e-150, 1e150, 1e300])
def test_moduli_scale_with_kn_over_the_float_range(kn):
    a = gb.random_network(50, 4.5, seed=1)
    base = gb.analyze(a, kn=1.0, kt=0.5)
    an = gb.analyze(a, kn=kn, kt=0.5 * kn)
    for name in base.moduli:
        for est in ESTIMATES:
            assert close(modulus(an, name, est) / kn, modulus(base, name, est), 1e-10), (name, est)


def test_subnormal_stiffness_never_gives_nan():
    from granbounds.errors import GranboundsError

    try:
        an = gb.analyze(gb.square_lattice(4, 4), kt=1e-320)
    except GranboundsError:
        return  # refusing is fine
    for est in an.moduli.values():
        for v in est.as_dict().values():
            assert v is None or np.isfinite(v)


def test_tiny_kt_on_rigid_network_is_not_called_floppy():
    a = gb.random_network(200, 6.0, seed=2)
    assert gb.analyze(a, kt=0.0).moduli["K"].exact_strain > 0
    an = gb.analyze(a, kt=1e-16)
    assert an.moduli["K"].exact_strain > 0


def test_kt_zero_is_the_limit_of_small_kt():
    # the kt = 0 path (no dual, stress-controlled modulus from the pseudo-inverse) agrees
    # with kt -> 0: the moduli are smooth in kt, with relative change ~ kt
    a = gb.random_network(150, 6.0, seed=4)
    zero = gb.analyze(a, kt=0.0)
    # kt = 0: the macroscopic rotation costs nothing (tangential springs only resist it)
    rotation = np.array([0.0, 1.0, -1.0, 0.0])
    assert np.abs(zero.stiffness_tensor @ rotation).max() < 1e-12
    small = gb.analyze(a, kt=1e-6)
    for name in ("K", "G_pure", "G_simple", "G"):
        for est in ("uniform_strain", "local_upper", "exact_strain", "exact_stress"):
            v0, v1 = modulus(zero, name, est), modulus(small, name, est)
            assert -1e-12 <= (v1 - v0) / v0 < 1e-5, (name, est)


@pytest.mark.parametrize("lam", [3e-8, 1e-8, 1e-10, 1e-12, 1e-14])
def test_triangular_lattice_small_lambda(lam):
    an = gb.analyze(gb.triangular_lattice(4, 2), kt=lam)
    expected = triangular_closed_form(1.0, lam)
    for name, value in expected.items():
        assert close(modulus(an, name, "exact_strain"), value, 1e-10)
        assert close(modulus(an, name, "exact_stress"), value, 1e-10)
    # isotropic stress on the triangular lattice: the uniform forces sigma h are central and
    # are the exact ones, so every K estimate is the closed form, to round-off at any ratio
    for est in ESTIMATES:
        assert close(modulus(an, "K", est), expected["K"], 1e-13), est
    assert_chain(an, rtol=1e-13)


def exact_trial_energies(net, normals, c_n, c_t, loading):
    """``e . T . e`` of the uniform and of the local-adjustment field of one loading (eqs. 9,
    10, 21, 24), in exact rational arithmetic from the float inputs: edge matrices
    ``c_n nn^T + c_t tt^T``, node blocks and their 2x2 solves, energies, with no rounding."""
    m = net.n_edges
    E = [[Fraction(float(x)) for x in row] for row in np.asarray(loading).reshape(2, 2)]

    def mul(M, x):
        return (M[0][0] * x[0] + M[0][1] * x[1], M[1][0] * x[0] + M[1][1] * x[1])

    C = []
    for c in range(m):
        n0, n1 = Fraction(float(normals[c, 0])), Fraction(float(normals[c, 1]))
        a, b = Fraction(float(c_n[c])), Fraction(float(c_t[c]))
        off = (a - b) * n0 * n1
        C.append(((a * n0 * n0 + b * n1 * n1, off), (off, a * n1 * n1 + b * n0 * n0)))
    Ev = [mul(E, [Fraction(float(x)) for x in net.vectors[c]]) for c in range(m)]
    H = [[[Fraction(0)] * 2 for _ in range(2)] for _ in range(net.n_nodes)]
    r = [[Fraction(0)] * 2 for _ in range(net.n_nodes)]
    for c in range(m):
        t, h = int(net.tail[c]), int(net.head[c])
        if t == h:
            continue
        y = mul(C[c], Ev[c])
        for i in range(2):
            r[t][i] += y[i]
            r[h][i] -= y[i]
            for j in range(2):
                H[t][i][j] += C[c][i][j]
                H[h][i][j] += C[c][i][j]
    phi = []
    for (a, b), (c, d) in H:
        det = a * d - b * c
        phi.append((d, -b, -c, a, det))
    phi = [
        ((d * rp[0] + mb * rp[1]) / det, (mc * rp[0] + a * rp[1]) / det)
        for (d, mb, mc, a, det), rp in zip(phi, r, strict=True)
    ]

    def energy(w):
        total = Fraction(0)
        for c in range(m):
            t, h = int(net.tail[c]), int(net.head[c])
            dv = (Ev[c][0] + w[h][0] - w[t][0], Ev[c][1] + w[h][1] - w[t][1])
            y = mul(C[c], dv)
            total += dv[0] * y[0] + dv[1] * y[1]
        return total / Fraction(float(net.area))

    zero = (Fraction(0), Fraction(0))
    return energy([zero] * net.n_nodes), energy(phi)


def trial_errors(assembly, kt, loadings, sides=("lower", "upper")):
    """Relative errors of the four trial estimates of :func:`gb.analyze` against
    :func:`exact_trial_energies`, estimate -> loading -> error."""
    an = gb.analyze(assembly, kt=kt)
    pruned, _ = assembly.with_stiffness(kt=kt).in_cell_units().without_rattlers()
    kn_c, kt_c = pruned.contact_stiffness()
    nets = {}
    if "upper" in sides:
        nets["upper"] = (particle_network(pruned), kn_c, kt_c)
    if "lower" in sides:
        nets["lower"] = (polygon_network(pruned, gb.polygons(pruned)), 1 / kn_c, 1 / kt_c)
    err = {}
    for side, (net, c_n, c_t) in nets.items():
        for name in loadings:
            uniform, local = exact_trial_energies(net, pruned.normals, c_n, c_t, LOADINGS[name])
            if side == "upper":
                pairs = {"uniform_strain": uniform / 4, "local_upper": local / 4}
            else:
                pairs = {"uniform_stress": 1 / uniform, "local_lower": 1 / local}
            for est, value in pairs.items():
                err.setdefault(est, {})[name] = float(modulus(an, name, est) / value - 1)
    return err


@pytest.mark.parametrize("lam", [1e-10, 1e-14])
def test_trial_estimates_exact_at_extreme_ratios_triangular(lam):
    # the local_lower of K came out 1.7e-6 above exact_stress at kt = 1e-10 (the modulus was
    # a contraction of unit-loading tensors of order kn/kt); G's lower bounds are ~kt, so
    # only a relative check against exact arithmetic sees their digits
    err = trial_errors(gb.triangular_lattice(4, 2), lam, ("K", "G_pure", "G_simple"))
    for est, by_loading in err.items():
        for name, e in by_loading.items():
            assert abs(e) < 1e-14, (est, name, e)


def test_trial_estimates_exact_with_dangling_particles_at_extreme_ratio():
    # degree-one particles: local blocks kn nn + kt tt with eigenvalues 1e13 apart, whose
    # stored entries hold kt to eps kn only (local_upper was 4e-7 off at kt = 1e-13)
    from conftest import CORE_MIXED

    err = trial_errors(gb.Assembly.load(CORE_MIXED), 1e-13, ("K", "G_simple"))
    for est, by_loading in err.items():
        for name, e in by_loading.items():
            assert abs(e) < 1e-14, (est, name, e)


@pytest.mark.parametrize("lam, seed", [(1e-10, 1), (1e-12, 2), (1e-14, 3)])
def test_lower_trial_estimates_exact_on_random_network(lam, seed):
    a = gb.random_network(200, 4.5, seed=seed)
    err = trial_errors(a, lam, ("G_pure",), sides=("lower",))
    for est, by_loading in err.items():
        assert abs(by_loading["G_pure"]) < 1e-14, (est, by_loading)
    assert_chain(gb.analyze(a, kt=lam), rtol=1e-13)


@settings(max_examples=8, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(n=st.integers(20, 300), seed=st.integers(0, 2**31 - 1), kn=st.floats(0.1, 10.0))
def test_property_kt_zero_on_triangulations(n, seed, kn):
    # a periodic triangulation (Gamma = 6) is rigid with central forces alone: kt = 0 gives
    # the exact and upper estimates, refuses the lower bounds, and the chain holds
    a = gb.random_network(n, 6.0, seed=seed, kn=kn, kt=0.0)
    an = gb.analyze(a)
    assert an.coordination_number == 6.0
    assert set(an.refused) == {"local_lower", "uniform_stress"}
    assert_chain(an)
    for est in an.moduli.values():
        assert est.exact_strain > 0 and est.uniform_stress is None
    # the strain-controlled exact moduli are below those of any kt > 0
    stiffer = gb.analyze(a, kt=0.1 * kn)
    for name in an.moduli:
        assert modulus(an, name, "exact_strain") < modulus(stiffer, name, "exact_strain")


def test_detached_cluster_larger_than_the_spanning_network():
    # a 2 x 2 square lattice of spacing 10 (4 particles, spans the cell) and, inside one of
    # its faces, a detached 5 x 5 grid (25 particles, 40 contacts) that does not span
    lattice = gb.square_lattice(2, 2, spacing=10.0)
    n = lattice.n_particles
    g = np.arange(5) + 3.0
    grid = np.stack(np.meshgrid(g, g, indexing="ij"), -1).reshape(-1, 2)
    bonds = [[n + 5 * i + j, n + 5 * i + j + 5] for i in range(4) for j in range(5)]
    bonds += [[n + 5 * i + j, n + 5 * i + j + 1] for i in range(5) for j in range(4)]
    a = extend(lattice, x=grid, r=[0.1] * 25, contacts=bonds, shift=[[0, 0]] * len(bonds))
    an = gb.analyze(a)
    assert an.n_particles == 4
    assert an.removed.cluster_particles.tolist() == list(range(4, 29))
    for name, value in square_closed_form(1.0, 0.5).items():
        assert close(modulus(an, name, "exact_strain"), value)


def test_polygon_fields_with_kt_zero_are_refused():
    from granbounds.errors import GranboundsError

    with pytest.raises(GranboundsError, match="kt"):
        gb.solve_fields(gb.triangular_lattice(4, 2, kt=0.0), "K", network="polygons")


def test_particle_fields_of_a_floppy_network_are_refused():
    with pytest.raises(FloppyNetworkError) as info:
        gb.solve_fields(gb.square_lattice(4, 4, kt=0.0), "K", network="particles")
    assert info.value.n_floppy == 6


def test_zero_mode_count_is_deterministic_and_survives_no_convergence(monkeypatch):
    """The floppy count of a 15 x 15 square lattice at kt = 0 (28 modes): a fixed start
    vector and a finite tolerance (1 random start in 2,000 stalled ARPACK at tol = 0), and
    a dense count when Lanczos does not converge."""
    import scipy.sparse.linalg as spla

    calls, real = [], spla.eigsh

    def recording(*args, **kwargs):
        calls.append(kwargs)
        return real(*args, **kwargs)

    monkeypatch.setattr(spla, "eigsh", recording)
    with pytest.raises(FloppyNetworkError) as info:
        gb.analyze(gb.square_lattice(15, 15, kt=0.0))
    assert info.value.n_floppy == 28 and not info.value.at_least
    assert calls and all(c.get("v0") is not None and c.get("tol", 0) > 0 for c in calls)

    def stalled(*args, **kwargs):
        raise spla.ArpackNoConvergence("stalled", np.zeros(7), None)

    monkeypatch.setattr(spla, "eigsh", stalled)
    with pytest.raises(FloppyNetworkError) as info:
        gb.analyze(gb.square_lattice(15, 15, kt=0.0))
    assert info.value.n_floppy == 28


@pytest.mark.parametrize(
    "make, kwargs",
    [
        (lambda: gb.random_network(150, 5.0, seed=3), {}),
        (lambda: gb.random_network(150, 5.0, seed=3), {"k_omega": 0.5}),
        (lambda: gb.random_network_3d(150, seed=3), {}),
    ],
)
def test_reported_step_times_add_up_to_at_most_the_total(make, kwargs):
    # every step is timed once: the parts (assembly, factor, solve, tensors, lower side,
    # topology) are disjoint stretches of the run, so their sum cannot exceed the total
    analyze = gb.analyze_3d if "3d" in str(make.__code__.co_names) else gb.analyze
    t = analyze(make(), **kwargs).diagnostics["seconds"]
    parts = ("primal_assembly", "primal_factor", "primal_solve", "primal_tensors", "topology")
    assert all(t[p] >= 0 for p in parts)
    assert sum(t[p] for p in parts) + t["lower_side"] <= t["total"] * 1.001 + 1e-4
