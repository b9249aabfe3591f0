"""Exact moduli and the six estimates of 3D assemblies: closed forms, identities, the chain."""

import numpy as np
import pytest

import granbounds as gb
from granbounds.analysis.moduli import ESTIMATES, analyze_3d
from granbounds.analysis.results import moduli_from_tensors
from granbounds.core.lattice import cubic_lattice, fcc_lattice, random_network_3d
from granbounds.core.tensors import (
    deviatoric_projector,
    shear_strain_modulus,
    shear_stress_modulus,
)

SQ2 = np.sqrt(2.0)


def voigt_tensor(c11, c12, c44):
    """The 9x9 (components 11, 12, 13, 21, ..., 33) of a cubic tensor, minor-symmetric."""
    C = np.zeros((3, 3, 3, 3))
    for i in range(3):
        for j in range(3):
            C[i, i, j, j] = c11 if i == j else c12
            if i != j:
                C[i, j, i, j] = C[i, j, j, i] = c44
    return C.reshape(9, 9)


def symmetric_part(C):
    """``P_sym C P_sym``: the response of symmetric strains, as symmetric stresses."""
    eye = np.eye(9).reshape(3, 3, 3, 3)
    P = (0.5 * (eye + eye.transpose(0, 1, 3, 2))).reshape(9, 9)
    return P @ C @ P


@pytest.mark.parametrize("spacing, kn, kt", [(1.0, 1.0, 0.5), (2.0, 3.0, 0.2), (0.7, 1.0, 1.0)])
def test_simple_cubic_closed_form(spacing, kn, kt):
    # touching spheres of radius R = spacing/2, bonds along the axes: per unit cell
    # C = (1/(2R)^3) sum over 3 bonds of l S l, i.e. C11 = kn/(2R), C12 = 0, C44 = kt/(4R)
    R = spacing / 2
    res = analyze_3d(cubic_lattice(3, spacing=spacing, kn=kn, kt=kt))
    want = voigt_tensor(kn / (2 * R), 0.0, kt / (4 * R))
    np.testing.assert_allclose(symmetric_part(res.stiffness_tensor), want, rtol=0, atol=1e-12)
    m = res.moduli
    assert m["K"].exact_strain == pytest.approx(kn / (6 * R), rel=1e-12)
    assert m["G_pure_12"].exact_strain == pytest.approx(kn / (4 * R), rel=1e-12)
    assert m["G_simple_23"].exact_strain == pytest.approx(kt / (4 * R), rel=1e-12)
    # the Voigt average of a cubic tensor: (C11 - C12 + 3 C44)/5
    assert m["G"].exact_strain == pytest.approx((kn / (2 * R) + 3 * kt / (4 * R)) / 5, rel=1e-12)
    # a Bravais lattice: the uniform strain is exact
    for est in ("uniform_strain", "local_upper"):
        np.testing.assert_allclose(res.trial_tensors[est], res.stiffness_tensor, atol=1e-12)


@pytest.mark.parametrize("radius, kn, kt", [(0.5, 1.0, 0.5), (1.3, 2.0, 0.1), (0.5, 1.0, 1.0)])
def test_fcc_closed_form(radius, kn, kt):
    # 12 bonds of length 2R along <110>; cube side a = 2 sqrt2 R holds 4 spheres
    R = radius
    res = analyze_3d(fcc_lattice(2, radius=R, kn=kn, kt=kt))
    want = voigt_tensor(
        (kn + kt) / (SQ2 * R), (kn - kt) / (2 * SQ2 * R), (kn + kt) / (2 * SQ2 * R)
    )
    np.testing.assert_allclose(symmetric_part(res.stiffness_tensor), want, rtol=0, atol=1e-12)
    np.testing.assert_allclose(
        res.trial_tensors["uniform_strain"], res.stiffness_tensor, rtol=0, atol=1e-12
    )


@pytest.mark.parametrize("lam", [1e-10, 1e-13])
def test_fcc_bulk_estimates_exact_at_extreme_ratios(lam):
    # fcc under isotropic strain or stress: central forces, the uniform strain and the
    # minimum-norm equilibrated field are both exact, so all six K estimates are
    # K = (C11 + 2 C12)/3 = sqrt2 kn / (3 R) at any kt (local_lower came out 9e-7 above it
    # at kt = 1e-10: stored compliances and unit-loading contractions of order kn/kt)
    R, kn = 0.5, 1.0
    res = analyze_3d(fcc_lattice(2, radius=R, kn=kn, kt=lam))
    for est, value in res.moduli["K"].as_dict().items():
        assert value == pytest.approx(SQ2 * kn / (3 * R), rel=1e-13), est
    for name, m in res.moduli.items():
        values = [m[k] for k in ESTIMATES[::-1]]
        for lo, hi in zip(values[:-1], values[1:], strict=True):
            assert lo <= hi * (1 + 1e-13), (name, m.as_dict())


def test_isotropic_normalisations():
    """For C = 3K J + 2G P_dev the projections return K and G; so do the stress-controlled
    formulas for its inverse on the symmetric tensors."""
    K, G = 0.7, 0.3
    i = np.eye(3).ravel()
    J = np.outer(i, i) / 3
    P = deviatoric_projector(3)
    C = 3 * K * J + 2 * G * P
    D = J / (3 * K) + P / (2 * G)
    assert np.trace(P) == pytest.approx(5.0)
    assert shear_strain_modulus(C, 3) == pytest.approx(G, rel=1e-14)
    assert shear_stress_modulus(D, 3) == pytest.approx(G, rel=1e-14)
    m = moduli_from_tensors({"exact_strain": C}, {"exact_stress": D}, 3)
    for name, est in m.items():
        want = K if name == "K" else G
        assert est.exact_strain == pytest.approx(want, rel=1e-14), name
        assert est.exact_stress == pytest.approx(want, rel=1e-14), name


@pytest.fixture(scope="module")
def random3d():
    return random_network_3d(1000, 8.0, seed=3)


def test_uniform_strain_identities(random3d):
    """Voigt for any assembly of spheres (normals along the branch vectors):
    K = m kn <l^2> / 9 and G = m <l^2> (2 kn + 3 kt) / 30, m = M / V (cf. K = m kn <l^2>/4
    in 2D).  For equal touching spheres m <l^2> = 3 Z phi / (2 pi R): K = Z phi kn/(6 pi R),
    G = Z phi (2 kn + 3 kt)/(20 pi R), the effective-medium (Walton-type) values."""
    kn, kt = 1.7, 0.4
    res = analyze_3d(random3d, kn=kn, kt=kt)
    p = random3d.without_rattlers()[0]
    l2 = np.sum(p.branch_vectors**2, axis=1)
    m = p.n_contacts / p.volume
    assert res.moduli["K"].uniform_strain == pytest.approx(m * kn * l2.mean() / 9, rel=1e-12)
    assert res.moduli["G"].uniform_strain == pytest.approx(
        m * l2.mean() * (2 * kn + 3 * kt) / 30, rel=1e-12
    )


def test_effective_medium_values_of_equal_spheres():
    # FCC: Z = 12, phi = pi/sqrt(18); Voigt is exact there, and matches the closed forms
    R, kn, kt = 0.5, 1.0, 0.3
    res = analyze_3d(fcc_lattice(2, radius=R, kn=kn, kt=kt))
    Z, phi = 12.0, np.pi / np.sqrt(18.0)
    assert res.moduli["K"].exact_strain == pytest.approx(Z * phi * kn / (6 * np.pi * R))
    assert res.moduli["G"].exact_strain == pytest.approx(
        Z * phi * (2 * kn + 3 * kt) / (20 * np.pi * R)
    )


@pytest.mark.parametrize("lam", [0.01, 0.2, 0.5, 1.0, 3.0])
def test_bound_chain_random_3d(random3d, lam):
    res = analyze_3d(random3d, kn=1.0, kt=lam)
    for name, m in res.moduli.items():
        v = [getattr(m, e) for e in gb.ESTIMATES]
        # uniform_strain >= local_upper >= exact_strain >= exact_stress >= local_lower >= ...
        tol = 1e-9 * v[0]
        assert all(a >= b - tol for a, b in zip(v[:-1], v[1:], strict=True)), (name, v)
    assert res.diagnostics["bound_chain"]["holds"]
    assert res.diagnostics["statics"]["equilibrium_residual"] < 1e-13
    assert res.diagnostics["primal"]["residual"] < 1e-12


def test_bound_chain_per_contact_stiffness(random3d):
    rng = np.random.default_rng(8)
    m = random3d.n_contacts
    res = analyze_3d(
        random3d.with_stiffness(kn=rng.uniform(0.5, 2, m), kt=rng.uniform(0.05, 1, m))
    )
    assert res.diagnostics["bound_chain"]["holds"]


def test_loewner_order_of_trial_tensors(random3d):
    res = analyze_3d(random3d, kn=1.0, kt=0.3)
    C = res.stiffness_tensor
    T = res.trial_tensors
    scale = np.abs(C).max()

    def psd(A):
        return np.linalg.eigvalsh(0.5 * (A + A.T)).min() >= -1e-10 * scale

    assert psd(T["uniform_strain"] - T["local_upper"])
    assert psd(T["local_upper"] - C)
    assert psd(C - np.linalg.inv(T["local_lower"]))
    assert psd(np.linalg.inv(T["local_lower"]) - np.linalg.inv(T["uniform_stress"]))
    # duality of the exact tensors
    np.testing.assert_allclose(C @ res.compliance_tensor, np.eye(9), atol=1e-10)


def test_minimum_norm_lower_bound_is_exact_at_lambda_one(random3d):
    res = analyze_3d(random3d, kn=2.0, kt=2.0)
    for m in res.moduli.values():
        assert m.uniform_stress == pytest.approx(m.exact_stress, rel=1e-10)
        assert m.local_lower == pytest.approx(m.exact_stress, rel=1e-10)


def test_in_2d_the_projection_bounds_bracket_the_polygon_exact_values():
    a = gb.random_network(400, 4.5, seed=6)
    r2 = gb.analyze(a)
    r3 = analyze_3d(a)
    for name, m in r2.moduli.items():
        p = r3.moduli[name]
        assert p.exact_strain == pytest.approx(m.exact_strain, rel=1e-12)
        assert p.exact_stress == pytest.approx(m.exact_stress, rel=1e-10)
        assert p.uniform_stress <= m.exact_stress * (1 + 1e-12)
        assert p.local_lower <= m.exact_stress * (1 + 1e-12)


def test_json_contract_3d(random3d):
    import json

    doc = json.loads(json.dumps(analyze_3d(random3d).to_json()))
    assert list(doc["moduli"])[:2] == ["K", "G"]
    assert set(doc["moduli"]["G"]) == set(gb.ESTIMATES)
    assert np.asarray(doc["stiffness_tensor"]).shape == (9, 9)
    assert doc["n_polygons"] is None


def test_not_spanning_3d():
    a = cubic_lattice(3)
    layer = np.abs(a.branch_vectors[:, 2]) < 0.5  # no bond along z: layers
    b = gb.Assembly(box=a.box, x=a.x, r=a.r, contacts=a.contacts[layer], shift=a.shift[layer])
    with pytest.raises(gb.TopologyError, match="span"):
        analyze_3d(b)


def test_central_forces_3d():
    # FCC with kt = 0 is rigid (12 central bonds a sphere): exact, lower bounds refused
    res = analyze_3d(fcc_lattice(2, kn=1.0, kt=0.0))
    R = 0.5
    assert res.moduli["G_simple_12"].exact_strain == pytest.approx(1 / (2 * SQ2 * R), rel=1e-10)
    assert res.moduli["K"].local_lower is None and "local_lower" in res.refused
    # simple cubic with kt = 0 shears freely
    with pytest.raises(gb.FloppyNetworkError):
        analyze_3d(cubic_lattice(3, kt=0.0))


def test_floppy_particles_pruned():
    # a sphere held by two central bonds to an FCC lattice (kt = 0) is floppy: removed
    a = fcc_lattice(2, kt=0.0)
    x = np.vstack([a.x, [[0.3, 0.3, 0.3]]])
    n = a.n_particles
    b = gb.Assembly(
        box=a.box, x=x, r=np.r_[a.r, 0.1],
        contacts=np.vstack([a.contacts, [[0, n], [1, n]]]),
        shift=np.vstack([a.shift, [[0, 0, 0], [0, 0, 0]]]), kn=1.0, kt=0.0,
    )  # fmt: skip
    res = analyze_3d(b)
    assert res.diagnostics["floppy_particles_removed"] == [n]
    assert res.n_particles == n


def test_residual_is_meaningful_on_a_bravais_lattice():
    """FCC: uniform strain is exact, b and the fluctuations are round-off; the backward
    error must still be round-off (it printed 0.27 when normalised by |K||x| + |b|)."""
    from granbounds.analysis.moduli import analyze
    from granbounds.core.lattice import fcc_lattice

    assert analyze(fcc_lattice(3, 3, 3)).diagnostics["primal"]["residual"] < 1e-12


def test_isostatic_central_force_packing_has_zero_stress_moduli():
    # Gamma = 6 with kt = 0 and no internal floppy mode: M = 3N constraints against 3(N - 1)
    # fluctuations and 6 strains leave 3 strains of zero stiffness (Maxwell).  A stress with a
    # part along them meets infinite compliance: its stress-controlled modulus is zero, and
    # the pseudo-inverse (which ignored them) gave exact_stress far above exact_strain.
    a = gb.generate_packing3d(500, 6.0, seed=0)
    res = analyze_3d(a, kt=0.0)
    assert res.coordination_number == 6.0
    assert res.diagnostics["zero_stiffness_strains"] == 3
    assert res.diagnostics["bound_chain"]["holds"]
    for name, m in res.moduli.items():
        assert 0.0 <= m.exact_stress <= m.exact_strain, name
    assert res.moduli["G"].exact_stress == 0.0
    # above isostaticity the same packing bonded to Gamma = 8 has none
    res8 = analyze_3d(gb.generate_packing3d(500, 8.0, seed=0), kt=0.0)
    assert "zero_stiffness_strains" not in res8.diagnostics
    assert res8.moduli["G"].exact_stress > 0.9 * res8.moduli["G"].exact_strain


def test_voigt_is_the_response_to_symmetric_strains():
    # a non-rotating network's stiffness has no minor symmetry (a rotation loads kt): the
    # Voigt matrix is that of the symmetric stress under symmetric strains
    from granbounds.core.tensors import voigt

    C = analyze_3d(random_network_3d(27, 7.0, seed=4)).stiffness_tensor
    assert np.abs(C[5, 5] - C[5, 7]) > 1e-3 * np.abs(C).max()  # (23)(23) != (23)(32)
    V = voigt(C)
    pairs = ((0, 0), (1, 1), (2, 2), (1, 2), (0, 2), (0, 1))
    rng = np.random.default_rng(0)
    for _ in range(3):
        e = rng.normal(size=6)  # eps_11, eps_22, eps_33, gamma_23, gamma_13, gamma_12
        E = np.zeros((3, 3))
        for k, (a, b) in enumerate(pairs):
            E[a, b] += e[k] if a == b else 0.5 * e[k]
            if a != b:
                E[b, a] += 0.5 * e[k]
        sigma = (C @ E.ravel()).reshape(3, 3)
        sigma = 0.5 * (sigma + sigma.T)
        np.testing.assert_allclose(V @ e, [sigma[a, b] for a, b in pairs], atol=1e-12)


def test_isotropic_fit_and_universal_anisotropy():
    from granbounds.core.tensors import isotropic_fit, universal_anisotropy

    K, G = 0.7, 0.3
    i = np.eye(3).ravel()
    C = K * np.outer(i, i) + 2 * G * deviatoric_projector(3)
    k, g, distance = isotropic_fit(C, 3)
    assert (k, g) == (pytest.approx(K, rel=1e-14), pytest.approx(G, rel=1e-14))
    assert distance < 1e-14
    assert universal_anisotropy(K, G, K, G) == pytest.approx(0.0, abs=1e-14)
    # a cubic crystal: A^U = (6/5) (sqrt(A) - 1/sqrt(A))^2, A = 2 C44 / (C11 - C12)
    # (Ranganathan & Ostoja-Starzewski 2008), from the Voigt and Reuss averages
    c11, c12, c44 = 3.0, 1.0, 2.0
    gv = (c11 - c12 + 3 * c44) / 5
    gr = 5 * (c11 - c12) * c44 / (4 * c44 + 3 * (c11 - c12))
    kv = kr = (c11 + 2 * c12) / 3
    zener = 2 * c44 / (c11 - c12)
    want = 1.2 * (np.sqrt(zener) - 1 / np.sqrt(zener)) ** 2
    assert universal_anisotropy(kv, gv, kr, gr) == pytest.approx(want, rel=1e-12)
    assert universal_anisotropy(kv, gv, 0.0, gr) is None  # a mechanism: no Reuss modulus


def test_random_network_3d_makes_the_nearest_cube_and_says_so():
    a = random_network_3d(2000, 8.0, seed=1)
    assert a.n_particles == 13**3 == 2197 and a.meta["n"] == 2000
    assert "2,197" in random_network_3d.__doc__
    assert random_network_3d(1000, 8.0).n_particles == 1000
