"""Admissible contact wrenches of rotating disks (granbounds.network.wrenches, 2D).

The 3D side of the same module is tested in test_rotation_statics3d.py; here the disks:
the equilibrium operator against the kinematics, exact balance and stress, the bound
property and its exactness at kt = kn, the limit k_omega -> 0, and the certified bounds
whose lower side uses the projection; with them the ends of the couple-stiffness range
(refusal above it, exact_stress from duality where the polygon solve fails at tiny
k_omega).
"""

import math

import numpy as np
import pytest

import granbounds as gb
from granbounds.analysis.bounds import certified_bounds_rotating
from granbounds.analysis.rotation import analyze_rotating, couple_stiffness_scale
from granbounds.core.tensors import SYMMETRIC_PROJECTOR_2D as SYMMETRIC_PROJECTOR
from granbounds.network.form import contact_matrices
from granbounds.network.particles import RotatingParticles as RotatingDisks
from granbounds.network.statics import complementary_energy_tensor, mean_stress
from granbounds.network.wrenches import (
    WrenchProjector,
    cross,
    cross_matrix,
    symmetric_basis,
    wrench_compliances,
    wrench_imbalance,
)


def _assembly(kt=0.6, n=150, gamma=4.4, seed=21):
    return gb.random_network(n, gamma, seed=seed, kt=kt).without_rattlers()[0]


@pytest.fixture(scope="module")
def assembly():
    return _assembly()


@pytest.fixture(scope="module")
def disks(assembly):
    return RotatingDisks.from_assembly(assembly)


def _compliance(assembly, k_omega):
    kn, kt = assembly.contact_stiffness()
    C = contact_matrices(assembly.normals, 1.0 / kn, 1.0 / kt)
    return wrench_compliances(RotatingDisks.from_assembly(assembly), C, k_omega)


def _minimum_norm_tensor(assembly, k_omega):
    """D_trial (4 x 4 on sym(B_i)) of the minimum-norm admissible fields, and the fields."""
    proj = WrenchProjector(RotatingDisks.from_assembly(assembly), k_omega)
    fields = proj.minimum_norm(SYMMETRIC_PROJECTOR)
    D = complementary_energy_tensor(fields, _compliance(assembly, k_omega), assembly.area)
    return D, fields, proj


def test_symmetric_basis_is_orthonormal_and_symmetric():
    for d in (2, 3):
        B = symmetric_basis(d)
        assert B.shape == (d * (d + 1) // 2, d * d)
        np.testing.assert_allclose(B @ B.T, np.eye(len(B)), atol=1e-15)
        M = B.reshape(-1, d, d)
        np.testing.assert_array_equal(M, M.transpose(0, 2, 1))
    # 2D: the projector onto the symmetric matrices of the 2D statics
    B = symmetric_basis(2)
    np.testing.assert_allclose(B.T @ B, SYMMETRIC_PROJECTOR, atol=1e-15)


def test_two_dimensional_cross_products():
    rng = np.random.default_rng(3)
    a, b = rng.normal(size=(5, 2)), rng.normal(size=(5, 2))
    # the out-of-plane component of the 3D product of the vectors in the plane
    a3, b3 = np.pad(a, ((0, 0), (0, 1))), np.pad(b, ((0, 0), (0, 1)))
    np.testing.assert_allclose(cross(a, b)[:, 0], np.cross(a3, b3)[:, 2], atol=1e-15)
    np.testing.assert_allclose(
        np.einsum("cij,cj->ci", cross_matrix(a), b), cross(a, b), atol=1e-15
    )


def test_equilibrium_is_the_transpose_of_the_kinematics(disks):
    # virtual work: sum_c w_c . (delta_c, rho_c)(x) = sum_p (F_p, M_p) . x_p for every x
    rng = np.random.default_rng(0)
    w = rng.normal(size=(3, disks.tail.size, 3))
    x = rng.normal(size=(3, disks.n_dofs))
    d = np.concatenate([disks.relative_displacements(x), disks.rotation_jumps(x)], axis=-1)
    internal = np.einsum("kcx,kcx->k", w, d)
    external = np.einsum("kn,kn->k", wrench_imbalance(disks, w).reshape(3, -1), x)
    np.testing.assert_allclose(internal, external, rtol=1e-12)


def test_one_bond_in_moment_balance_by_itself():
    # a single bond between two disks with force f along any direction at the shared
    # contact point and a couple kappa: the moments about the two centres cancel the force's
    a = gb.square_lattice(2, 1).without_rattlers()[0]
    net = RotatingDisks.from_assembly(a)
    w = np.zeros((1, net.tail.size, 3))
    w[0, 0] = [0.3, -0.7, 0.2]
    r = wrench_imbalance(net, w)[0]
    p, q = net.tail[0], net.head[0]
    l, arm = net.branch[0], net.arm[0]
    f = w[0, 0, :2]
    fxl = f[0] * l[1] - f[1] * l[0]
    assert r[p, 2] == pytest.approx(arm * fxl - 0.2)
    assert r[q, 2] == pytest.approx((1 - arm) * fxl + 0.2)
    np.testing.assert_allclose(r[p, :2], -f)
    np.testing.assert_allclose(r[q, :2], f)


@pytest.mark.parametrize("scaled", [1e-3, 1.0, 1e2])
def test_minimum_norm_fields_are_admissible(assembly, scaled):
    k_omega = scaled * couple_stiffness_scale(assembly)
    _, fields, proj = _minimum_norm_tensor(assembly, k_omega)
    force, moment = proj.residual(fields)
    assert force < 1e-12 and moment < 1e-12
    stress = mean_stress(fields[..., :2], proj.net.branch, proj.volume)
    np.testing.assert_allclose(stress, SYMMETRIC_PROJECTOR, atol=1e-12)
    # projecting an arbitrary field onto a prescribed stress
    rng = np.random.default_rng(1)
    sigma = rng.normal(size=(2, 2, 2))
    sigma = sigma + sigma.transpose(0, 2, 1)
    w = proj.project(rng.normal(size=(2, proj.net.tail.size, 3)), sigma)
    force, moment = proj.residual(w)
    assert force < 1e-12 and moment < 1e-12
    np.testing.assert_allclose(
        mean_stress(w[..., :2], proj.net.branch, proj.volume), sigma.reshape(2, 4), atol=1e-12
    )


@pytest.mark.parametrize("scaled", [1e-2, 1.0, 1e2])
def test_exact_at_equal_spring_stiffnesses(scaled):
    # the projection's weights are the complementary energy itself when kt = kn: the
    # minimum-norm admissible fields are the exact stress-controlled solution
    a = _assembly(kt=1.0)
    k_omega = scaled * couple_stiffness_scale(a)
    D, _, _ = _minimum_norm_tensor(a, k_omega)
    exact = analyze_rotating(a, k_omega).compliance_tensor
    np.testing.assert_allclose(D, exact, atol=1e-12 * np.abs(exact).max())


@pytest.mark.parametrize("scaled", [1e-3, 1e-1, 10.0])
def test_minimum_norm_fields_bound_the_compliance(assembly, scaled):
    # eq. 8 with couples: D_trial - D_exact is positive semi-definite (Loewner)
    k_omega = scaled * couple_stiffness_scale(assembly)
    D, _, _ = _minimum_norm_tensor(assembly, k_omega)
    exact = analyze_rotating(assembly, k_omega).compliance_tensor
    assert np.linalg.eigvalsh(D - exact).min() > -1e-12 * np.abs(exact).max()
    assert np.abs(D - exact).max() > 1e-3 * np.abs(exact).max()  # kt < kn: not exact


def test_the_bound_keeps_a_positive_limit_as_k_omega_vanishes(assembly):
    # couples of order k_omega cost |kappa|^2 / k_omega -> 0: the bound tends to a positive
    # limit, where force potentials held at the uniform stress lose theirs like k_omega
    scale = couple_stiffness_scale(assembly)
    moduli = {}
    for s in (1e-3, 1e-5):
        D, _, _ = _minimum_norm_tensor(assembly, s * scale)
        res = analyze_rotating(assembly, s * scale)
        v = np.array([0.0, 1.0, 1.0, 0.0]) / math.sqrt(2)  # simple shear
        moduli[s] = (1.0 / (v @ D @ v), res.moduli["G_simple"].uniform_stress)
    (lim3, uni3), (lim5, uni5) = moduli[1e-3], moduli[1e-5]
    assert lim5 == pytest.approx(lim3, rel=0.02)
    assert uni5 < 0.05 * uni3


def test_certified_bounds_at_small_couple_stiffness_converge_fast(assembly):
    # the polygon side alone needs thousands of iterations here; the projected particle
    # side converges with the upper side
    k_omega = 1e-3 * couple_stiffness_scale(assembly)
    cert = certified_bounds_rotating(assembly, k_omega, gap=1e-4)
    res = analyze_rotating(assembly, k_omega)
    assert cert.converged
    assert cert.iterations < 100
    for name in ("K", "G_pure", "G_simple", "G"):
        m, ex = cert.moduli[name], res.moduli[name]
        assert m["certified_lower"] <= ex.exact_strain * (1 + 1e-10)
        assert ex.exact_strain <= m["certified_upper"] * (1 + 1e-10)
        assert m["gap"] <= 1e-4
    assert cert.diagnostics["force_residual"] < 1e-12
    assert cert.diagnostics["moment_residual"] < 1e-12
    lower = [h["G"]["lower"] for h in cert.history]
    assert all(b >= a * (1 - 1e-12) for a, b in zip(lower[:-1], lower[1:], strict=True))
    # the polygon side alone (no projection) is still rigorous, but far slower here
    alone = certified_bounds_rotating(assembly, k_omega, gap=1e-4, project=False)
    assert alone.iterations > 3 * cert.iterations
    assert "moment_residual" not in alone.diagnostics
    for name in ("K", "G"):
        assert alone.moduli[name]["certified_lower"] <= res.moduli[name].exact_strain * (1 + 1e-10)


def test_the_projection_is_built_only_when_the_polygon_side_lags(assembly):
    # stiff couples: the polygon side alone is on course, so nothing is factorised and the
    # run is the polygon side's own; soft couples: the projection is built
    scale = couple_stiffness_scale(assembly)
    stiff = certified_bounds_rotating(assembly, 1e2 * scale, gap=1e-3)
    alone = certified_bounds_rotating(assembly, 1e2 * scale, gap=1e-3, project=False)
    assert stiff.diagnostics["projection"] == "not needed"
    assert stiff.iterations == alone.iterations
    for name in ("K", "G"):
        assert stiff.moduli[name]["certified_lower"] == alone.moduli[name]["certified_lower"]
    soft = certified_bounds_rotating(assembly, 1e-3 * scale, gap=1e-3)
    assert soft.diagnostics["lower_evaluations"] >= 1 and "projection_solver" in soft.diagnostics


def test_block_inverse_keeps_the_displacements_of_stiff_rotation_blocks():
    # a particle's block couples displacements (~kn) and a rotation (~k_omega deg); at a
    # disparity of 1e14 the inverse must still be the inverse (a cut on the unscaled
    # eigenvalues dropped the displacements from 1e12 on)
    from granbounds.network.blocks import invert_blocks

    rng = np.random.default_rng(4)
    A = rng.normal(size=(5, 3, 3))
    blocks = np.einsum("nab,ncb->nac", A, A) + 0.1 * np.eye(3)
    for stiff in (1.0, 1e8, 1e14):
        B = blocks.copy()
        B[:, 2, :] *= math.sqrt(stiff)
        B[:, :, 2] *= math.sqrt(stiff)
        inv = invert_blocks(B)
        np.testing.assert_allclose(
            np.einsum("nab,nbc->nac", inv, B), np.broadcast_to(np.eye(3), B.shape), atol=1e-6
        )


def test_couple_stiffness_beyond_the_accurate_range_is_solved_at_inf(assembly, tmp_path, capsys):
    from granbounds.cli import main
    from granbounds.core.limits import K_OMEGA_SCALED_MAX
    from granbounds.errors import GranboundsError

    k_omega = 10 * K_OMEGA_SCALED_MAX * couple_stiffness_scale(assembly)
    # answered with the k_omega = inf solution, said so (issue 20, item 6)
    beyond = analyze_rotating(assembly, k_omega)
    assert "k_omega_as_inf" in beyond.diagnostics
    # certified bounds stay refused: the lower bound at inf does not bound the modulus at k
    with pytest.raises(GranboundsError, match="use k_omega = inf"):
        certified_bounds_rotating(assembly, k_omega, gap=1e-3)
    path = tmp_path / "a.npz"
    assembly.save(path)
    assert main(["analyze", str(path), "--k-omega", f"{k_omega:g}"]) == 0
    assert "those of k_omega = inf" in capsys.readouterr().out
    assert main(["rotation", str(path), "--max", "1e12", "--out", str(tmp_path / "r")]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--max" in err
    # at the limit itself the moduli are those at inf to far better than its accuracy
    at = analyze_rotating(assembly, K_OMEGA_SCALED_MAX * couple_stiffness_scale(assembly))
    inf = analyze_rotating(assembly, np.inf)
    for name in ("K", "G"):
        assert beyond.moduli[name].as_dict() == inf.moduli[name].as_dict()
        assert at.moduli[name].exact_strain == pytest.approx(
            inf.moduli[name].exact_strain, rel=1e-8
        )
        assert at.moduli[name].local_upper == pytest.approx(inf.moduli[name].local_upper, rel=1e-8)


@pytest.mark.parametrize("scaled", [1e-18, 1e-14, 1e-12, 1e-10])
def test_soft_couples_keep_an_accurate_exact_stress(scaled):
    # at tiny k_omega the polygon network's compliances 1/k_omega >> 1/kn defeat its
    # factorisation or its accuracy: exact_stress must then come from duality (the
    # stiffness tensor), never from an inaccurate solve, and the analysis must not fail
    a = _assembly(n=600, seed=3)
    k_omega = scaled * couple_stiffness_scale(a)
    res = analyze_rotating(a, k_omega)
    P = SYMMETRIC_PROJECTOR
    D = np.linalg.pinv(P @ res.stiffness_tensor @ P)
    for name, e in gb.LOADINGS.items():
        e = np.asarray(e, float)
        # the stress-controlled modulus of the loading e (normalised as e . C . e / 4 is
        # the strain-controlled one): 1 / (e . D . e)
        assert res.moduli[name].exact_stress == pytest.approx(1.0 / (e @ D @ e), rel=1e-6)
    d = res.diagnostics
    assert "dual_exact_failed" in d or d["duality_error"] <= 1e-6
