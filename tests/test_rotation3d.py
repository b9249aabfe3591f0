"""Rotating spheres with contact couples (granbounds.analysis.rotation)."""

import numpy as np
import pytest

from granbounds.analysis.moduli import analyze_3d
from granbounds.analysis.rotation import analyze_rotating_3d
from granbounds.core.lattice import cubic_lattice, fcc_lattice, random_network_3d
from granbounds.network.particles import RotatingParticles as RotatingSpheres

ANTISYMMETRIC = [np.array(v, float) for v in ([0, 1, 0, -1, 0, 0, 0, 0, 0],
                                              [0, 0, 1, 0, 0, 0, -1, 0, 0],
                                              [0, 0, 0, 0, 0, 1, 0, -1, 0])]  # fmt: skip


@pytest.fixture(scope="module")
def net3d():
    return random_network_3d(512, 7.0, seed=21)


def test_rigid_rotation_costs_nothing(net3d):
    """delta = 0 for u = theta x x, omega = theta: the arms a l and -(1 - a) l add up to l."""
    p = net3d.without_rattlers()[0]
    net = RotatingSpheres.from_assembly(p)
    theta = np.array([0.3, -0.2, 0.5])
    x = np.zeros((1, net.n_dofs))
    X = x.reshape(1, p.n_particles, 6)
    # u_q - u_p = theta x l for the bonded image, written as a uniform gradient E l
    E = np.array([[0, -theta[2], theta[1]], [theta[2], 0, -theta[0]], [-theta[1], theta[0], 0]])
    X[0, :, 3:] = theta
    d = net.relative_displacements(x, E[None])
    assert np.abs(d).max() < 1e-14


@pytest.mark.parametrize("k_omega", [0.0, 0.7, np.inf])
def test_lattices_keep_their_closed_forms(k_omega):
    # centrosymmetric lattices: the spheres do not rotate under symmetric strains
    for lat in (cubic_lattice(3, kt=0.5), fcc_lattice(2, kt=0.3)):
        rot = analyze_rotating_3d(lat, k_omega)
        plain = analyze_3d(lat)
        for name, m in rot.moduli.items():
            assert m.exact_strain == pytest.approx(plain.moduli[name].exact_strain, rel=1e-10)
        # touching spheres: the antisymmetric loadings carry no stress
        for e in ANTISYMMETRIC:
            assert np.abs(rot.stiffness_tensor @ e).max() < 1e-12


def test_couple_stiffness_orders_the_moduli(net3d):
    plain = analyze_3d(net3d)
    prev = None
    for kw in (0.0, 0.05, 1.0, 100.0, np.inf):
        res = analyze_rotating_3d(net3d, kw)
        assert res.diagnostics["primal"]["residual"] < 1e-12
        assert res.diagnostics["primal"]["energy_vs_stress_tensor"] < 1e-10
        for name, m in res.moduli.items():
            # more couple stiffness, fewer admissible motions: stiffer (eq. 7)
            if prev is not None:
                assert m.exact_strain >= prev.moduli[name].exact_strain * (1 - 1e-10)
            # rotations are extra freedom: never stiffer than non-rotating spheres
            assert m.exact_strain <= plain.moduli[name].exact_strain * (1 + 1e-10)
            assert m.exact_strain <= m.local_upper * (1 + 1e-12)
            assert m.local_upper <= m.uniform_strain * (1 + 1e-12)
            assert m.exact_stress <= m.exact_strain * (1 + 1e-12)
            # lower bounds with admissible wrenches, refused at k_omega = 0 only
            if kw == 0:
                assert m.local_lower is None and m.uniform_stress is None
            else:
                assert m.uniform_stress <= m.local_lower * (1 + 1e-12)
                assert m.local_lower <= m.exact_stress * (1 + 1e-12)
        prev = res
    # k_omega = inf: the non-rotating network with one global rotation free
    for name, m in prev.moduli.items():
        assert m.exact_strain == pytest.approx(plain.moduli[name].exact_strain, rel=1e-3)
    big = analyze_rotating_3d(net3d, 1e6)
    for name, m in prev.moduli.items():
        assert big.moduli[name].exact_strain == pytest.approx(m.exact_strain, rel=1e-5)
