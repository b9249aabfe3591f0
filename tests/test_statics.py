"""Equilibrated force fields by projection (granbounds.network.statics), in 2D and 3D."""

import numpy as np
import pytest

import granbounds as gb
from granbounds.analysis.moduli import particle_network
from granbounds.core.lattice import random_network_3d
from granbounds.network.form import contact_matrices
from granbounds.network.statics import (
    EquilibriumProjector,
    complementary_energy_tensor,
    force_imbalance,
    mean_stress,
)


def _projector(a, weights=None):
    return EquilibriumProjector(
        a.n_particles, a.contacts[:, 0], a.contacts[:, 1], a.branch_vectors, a.volume, weights
    )


@pytest.fixture(scope="module", params=["2d", "3d"])
def network(request):
    if request.param == "2d":
        a = gb.random_network(300, 4.5, seed=5)
    else:
        a = random_network_3d(512, 7.0, seed=5)
    return a.without_rattlers()[0]


def test_projection_is_equilibrated_with_the_prescribed_stress(network):
    a = network
    d = a.dim
    rng = np.random.default_rng(0)
    proj = _projector(a, weights=rng.uniform(0.5, 2.0, a.n_contacts))
    f = rng.standard_normal((3, a.n_contacts, d))
    sigma = rng.standard_normal((3, d * d))
    g = proj.project(f, sigma)
    r = force_imbalance(a.n_particles, a.contacts[:, 0], a.contacts[:, 1], g)
    assert np.abs(r).max() <= 1e-13 * np.abs(g).max()
    assert proj.residual(g) <= 1e-13
    np.testing.assert_allclose(mean_stress(g, a.branch_vectors, a.volume), sigma, atol=1e-12)


def test_projection_is_the_closest_equilibrated_field(network):
    """Idempotent, and no other equilibrated field with that stress is closer (W norm)."""
    a = network
    d = a.dim
    rng = np.random.default_rng(1)
    w = rng.uniform(0.5, 2.0, a.n_contacts)
    proj = _projector(a, weights=w)
    f = rng.standard_normal((1, a.n_contacts, d))
    sigma = rng.standard_normal((1, d * d))
    g = proj.project(f, sigma)
    np.testing.assert_allclose(proj.project(g, sigma), g, atol=1e-12)

    def dist(h):
        return float(np.sum((h - f) ** 2 / w[None, :, None]))

    for seed in range(3):
        other = proj.project(f + np.random.default_rng(seed).standard_normal(f.shape), sigma)
        assert dist(g) < dist(other)
    # the difference to any equilibrated field of the same stress is W-orthogonal to f - g
    other = proj.project(np.random.default_rng(9).standard_normal(f.shape), sigma)
    inner = float(np.sum((f - g) * (other - g) / w[None, :, None]))
    assert abs(inner) <= 1e-10 * dist(g)


def test_a_force_circulating_around_a_loop_is_self_equilibrated():
    """A constant force around a closed (non-winding) loop of contacts balances at every
    particle and has zero average stress: the projection onto zero stress keeps it."""
    a = gb.core.lattice.cubic_lattice(3)
    # the square 0 -> 1 -> 4 -> 3 -> 0 in the plane x = 0 (particle (i, j, k) is 9i + 3j + k)
    loop = [(0, 1), (1, 4), (4, 3), (3, 0)]
    f = np.zeros((1, a.n_contacts, 3))
    force = np.array([0.3, -1.0, 2.0])
    for p, q in loop:
        c = np.flatnonzero(
            ((a.contacts[:, 0] == p) & (a.contacts[:, 1] == q) & ~a.shift.any(axis=1))
            | ((a.contacts[:, 0] == q) & (a.contacts[:, 1] == p) & ~a.shift.any(axis=1))
        )
        assert len(c) == 1
        c = int(c[0])
        f[0, c] = force if a.contacts[c, 0] == p else -force
    proj = _projector(a)
    assert proj.residual(f) == 0.0
    np.testing.assert_allclose(mean_stress(f, a.branch_vectors, a.volume), 0.0, atol=1e-15)
    np.testing.assert_allclose(proj.self_equilibrated_part(f), f, atol=1e-13)


def test_tree_correction_balances_any_field_exactly(network):
    a = network
    proj = _projector(a)
    f = np.random.default_rng(2).standard_normal((2, a.n_contacts, a.dim))
    g = proj._tree_correction(f)
    assert proj.residual(g) <= 1e-14
    # only the n - 1 tree contacts change
    changed = np.abs(g - f).max(axis=(0, 2)) > 0
    assert changed.sum() <= a.n_particles - 1


def test_minimum_complementary_energy_is_the_polygon_exact_stress_in_2d():
    """In 2D the least complementary energy over all equilibrated fields (W = C projection)
    must equal the polygon network's exact stress-controlled compliance."""
    a = gb.random_network(400, 4.4, seed=11)
    rng = np.random.default_rng(3)
    a = a.with_stiffness(
        kn=rng.uniform(0.5, 2, a.n_contacts), kt=rng.uniform(0.1, 1, a.n_contacts)
    )
    res = gb.analyze(a, dual_exact=True)
    p = a.without_rattlers()[0]
    kn, kt = p.contact_stiffness()
    S = contact_matrices(p.normals, kn, kt)
    C = contact_matrices(p.normals, 1 / kn, 1 / kt)
    proj = _projector(p, weights=S)
    D = complementary_energy_tensor(proj.particular, C, p.area)
    np.testing.assert_allclose(D, res.compliance_tensor, rtol=0, atol=1e-11)
    # the polygon network solved exactly: its dual residual is round-off too
    assert res.diagnostics["dual"]["residual"] < 1e-12


@pytest.mark.parametrize("dim", [2, 3])
def test_minimum_norm_field_is_exact_at_lambda_one(dim):
    """With kt = kn on every contact (per-contact values) the network is a vector resistor
    network: the kn-weighted minimum-norm equilibrated field is the exact one."""
    if dim == 2:
        a = gb.random_network(300, 4.5, seed=4)
    else:
        a = random_network_3d(512, 8.0, seed=4)
    a = a.without_rattlers()[0]
    k = np.random.default_rng(0).uniform(0.5, 2.0, a.n_contacts)
    a = a.with_stiffness(kn=k, kt=k)
    proj = _projector(a, weights=k)
    C = contact_matrices(a.normals, 1 / k, 1 / k)
    D = complementary_energy_tensor(proj.particular, C, a.volume)
    # the exact strain-controlled stiffness, inverted (duality)
    from granbounds.core.tensors import unit_loadings
    from granbounds.network.exact import exact_fluctuations

    net = particle_network(a)
    U = unit_loadings(dim)
    ex = exact_fluctuations(net, net.rhs(U))
    stress = net.flux_tensor(net.edge_values(U, ex.w)).T
    np.testing.assert_allclose(D @ (0.5 * (stress + stress.T)), np.eye(dim * dim), atol=1e-10)


def test_inexact_cg_projection_is_still_exactly_equilibrated(network):
    """solver="cg": a few CG steps instead of a factor; the tree correction still gives
    force balance to round-off and the stress restoration the exact average stress."""
    a = network
    d = a.dim
    proj = EquilibriumProjector(
        a.n_particles, a.contacts[:, 0], a.contacts[:, 1], a.branch_vectors, a.volume,
        solver="cg", cg_iterations=5,
    )  # fmt: skip
    assert proj.method == "cg"
    rng = np.random.default_rng(4)
    f = rng.standard_normal((2, a.n_contacts, d))
    sigma = rng.standard_normal((2, d * d))
    g = proj.project(f, sigma)
    assert proj.residual(g) <= 1e-13
    np.testing.assert_allclose(mean_stress(g, a.branch_vectors, a.volume), sigma, atol=1e-12)
