"""Admissible contact wrenches of rotating spheres (granbounds.network.wrenches)."""

import numpy as np
import pytest

from granbounds.analysis.moduli import analyze_3d
from granbounds.analysis.rotation import analyze_rotating_3d
from granbounds.core.lattice import cubic_lattice, random_network_3d
from granbounds.core.tensors import SYMMETRIC_PROJECTOR_3D as SYMMETRIC_UNIT
from granbounds.network.form import contact_matrices
from granbounds.network.particles import RotatingParticles as RotatingSpheres
from granbounds.network.wrenches import (
    WrenchProjector,
    wrench_compliances,
    wrench_imbalance,
)

#: k_omega / (kn R^2) of the tests
SCALED = (1e-2, 1.0, 1e2)


@pytest.fixture(scope="module")
def assembly():
    return random_network_3d(343, 7.0, seed=5)


@pytest.fixture(scope="module")
def net(assembly):
    return RotatingSpheres.from_assembly(assembly.without_rattlers()[0])


def _scale(assembly):
    p = assembly.without_rattlers()[0]
    return float(np.mean(p.kn)) * float(np.mean(p.r)) ** 2


def _sym(rng, k):
    s = rng.normal(size=(k, 3, 3))
    return (s + s.transpose(0, 2, 1)).reshape(k, 9)


def test_equilibrium_is_the_transpose_of_compatibility(net):
    """sum_c (f.delta + kappa.rho) = sum_p (F_p.u_p + M_p.omega_p) + V sigma:E for any fields,
    with delta, rho from rotation3d's kinematics and (F, M) from the statics."""
    rng = np.random.default_rng(1)
    w = rng.normal(size=(3, len(net.tail), 6))
    x = rng.normal(size=(3, net.n_dofs))
    E = rng.normal(size=(3, 3, 3))
    delta = net.relative_displacements(x, E)
    rho = net.rotation_jumps(x)
    work = np.einsum("kca,kca->k", w[..., :3], delta) + np.einsum("kca,kca->k", w[..., 3:], rho)
    r = wrench_imbalance(net, w).reshape(3, -1)
    sigma = np.einsum("kca,cb->kab", w[..., :3], net.branch) / net.volume
    expected = np.einsum("ki,ki->k", r, x) + net.volume * np.einsum("kab,kab->k", sigma, E)
    scale = np.abs(w).sum() * np.abs(x).max() * 3
    assert np.abs(work - expected).max() < 1e-13 * scale


@pytest.mark.parametrize("scaled", [*SCALED, np.inf])
def test_projected_random_fields_are_admissible(assembly, net, scaled):
    kw = scaled * _scale(assembly)
    proj = WrenchProjector(net, kw)
    rng = np.random.default_rng(2)
    w = rng.normal(size=(4, len(net.tail), 6))
    sigma = _sym(rng, 4)
    out = proj.project(w, sigma)
    force, moment = proj.residual(out)
    assert force < 1e-12 and moment < 1e-12
    s = np.einsum("kca,cb->kab", out[..., :3], net.branch).reshape(4, 9) / net.volume
    assert np.abs(s - sigma).max() < 1e-12 * np.abs(sigma).max()
    # virtual work: a self-equilibrated field does no work on any compatible field with E = 0
    selfeq = proj.project(w, np.zeros((4, 9)))
    x = rng.normal(size=(4, net.n_dofs))
    d, rho = net.relative_displacements(x), net.rotation_jumps(x)
    work = np.einsum("kca,kca->k", selfeq[..., :3], d) + np.einsum(
        "kca,kca->k", selfeq[..., 3:], rho
    )
    assert np.abs(work).max() < 1e-11 * np.abs(selfeq).sum() * np.abs(x).max()
    # minimum norm: the particular fields are W-orthogonal to the self-equilibrated ones
    if np.isfinite(kw):
        W = np.concatenate(
            [np.broadcast_to(1.0 / net.kn[:, None], (len(net.tail), 3)),
             np.full((len(net.tail), 3), 1.0 / kw)], axis=1)  # fmt: skip
        cross = np.einsum("icx,cx,kcx->ik", proj.particular, W, selfeq)
        norm = np.sqrt(
            np.einsum("icx,cx,icx->i", proj.particular, W, proj.particular)[:, None]
            * np.einsum("kcx,cx,kcx->k", selfeq, W, selfeq)[None]
        )
        assert np.abs(cross / norm).max() < 1e-9


def test_infinite_couple_stiffness_gives_the_non_rotating_lower_bounds(assembly):
    """Couples free: only force balance constrains the forces (eq. 8 of moduli3d)."""
    rot = analyze_rotating_3d(assembly, np.inf)
    plain = analyze_3d(assembly)
    for name, m in rot.moduli.items():
        p = plain.moduli[name]
        for est in ("uniform_stress", "local_lower", "exact_stress"):
            assert getattr(m, est) == pytest.approx(getattr(p, est), rel=1e-10), (name, est)
    st = rot.diagnostics["statics"]
    assert st["force_residual"] < 1e-12 and st["moment_residual"] < 1e-12


def _on_sym(T):
    """``T`` restricted to the symmetric tensors (an orthonormal basis of them)."""
    w, V = np.linalg.eigh(SYMMETRIC_UNIT)
    basis = V[:, w > 0.5]  # orthonormal basis of the symmetric tensors (6)
    return basis.T @ T @ basis


@pytest.mark.parametrize("scaled", SCALED)
def test_bound_chain_and_loewner_order(assembly, scaled):
    res = analyze_rotating_3d(assembly, scaled * _scale(assembly))
    st = res.diagnostics["statics"]
    assert st["force_residual"] < 1e-12 and st["moment_residual"] < 1e-12
    assert st["mean_stress_error"] < 1e-12
    for name, m in res.moduli.items():
        chain = (m.uniform_stress, m.local_lower, m.exact_stress, m.exact_strain)
        chain += (m.local_upper, m.uniform_strain)
        assert all(a <= b * (1 + 1e-10) for a, b in zip(chain[:-1], chain[1:], strict=True)), (
            name,
            chain,
        )
    T = res.trial_tensors
    C = res.stiffness_tensor
    D_exact = np.linalg.pinv(C, hermitian=True, rcond=1e-10)
    tol = 1e-10 * np.abs(T["uniform_stress"]).max()
    for hi, lo in ((T["uniform_stress"], T["local_lower"]), (T["local_lower"], D_exact)):
        assert np.linalg.eigvalsh(_on_sym(hi - lo)).min() > -tol
    tol = 1e-10 * np.abs(T["uniform_strain"]).max()
    for hi, lo in ((T["uniform_strain"], T["local_upper"]), (T["local_upper"], C)):
        assert np.linalg.eigvalsh(hi - lo).min() > -tol
    # the lower trial compliances annihilate the antisymmetric loadings
    anti = np.eye(9) - SYMMETRIC_UNIT
    assert np.abs(T["local_lower"] @ anti).max() < 1e-12 * np.abs(T["local_lower"]).max()


def test_equal_springs_make_the_minimum_norm_field_exact():
    """kt = kn: the weights are the compliances, the minimum-norm field is the exact one."""
    a = random_network_3d(216, 8.0, seed=3).with_stiffness(kn=1.0, kt=1.0)
    res = analyze_rotating_3d(a, 0.3)
    for name, m in res.moduli.items():
        assert m.uniform_stress == pytest.approx(m.exact_stress, rel=1e-10), name
        assert m.local_lower == pytest.approx(m.exact_stress, rel=1e-10), name


@pytest.mark.parametrize("k_omega", [0.02, 1.0, np.inf])
def test_simple_cubic_lattice_closed_form(k_omega):
    """Touching spheres of radius R, kn, kt: C11 = kn/(2R), C12 = 0, C44 = kt/(4R) at every
    k_omega (centrosymmetric: no rotation; the uniform force field s^2 sigma e_a is in moment
    balance for symmetric sigma and carries no couple)."""
    kn, kt, R = 1.0, 0.3, 0.5
    res = analyze_rotating_3d(cubic_lattice(3, kn=kn, kt=kt), k_omega)
    gp, gs = kn / (4 * R), kt / (4 * R)
    lower = ("exact_stress", "local_lower", "uniform_stress")
    for est in lower + ("exact_strain", "local_upper", "uniform_strain"):
        m = res.moduli
        assert getattr(m["K"], est) == pytest.approx(kn / (6 * R), rel=1e-12)
        assert getattr(m["G_pure_12"], est) == pytest.approx(gp, rel=1e-12)
        assert getattr(m["G_simple_23"], est) == pytest.approx(gs, rel=1e-12)
        G = 5.0 / (2.0 / gp + 3.0 / gs) if est in lower else (2 * gp + 3 * gs) / 5.0
        assert getattr(m["G"], est) == pytest.approx(G, rel=1e-12)


def test_trial_compliance_is_the_energy_of_its_fields(net):
    """D_trial e.e is the complementary energy (f.C.f + |kappa|^2/k_omega)/V of the field of e."""
    kw = 0.05
    proj = WrenchProjector(net, kw)
    rng = np.random.default_rng(4)
    e = _sym(rng, 1)
    field = proj.minimum_norm(e)[0]
    C = contact_matrices(np.eye(3)[np.zeros(len(net.tail), int)], 1.0, 1.0)
    comp = wrench_compliances(net, C, kw)
    energy = (
        np.einsum("ca,ca->", field[:, :3], field[:, :3])
        + np.einsum("ca,ca->", field[:, 3:], field[:, 3:]) / kw
    ) / net.volume
    assert np.einsum("ca,cab,cb->", field, comp, field) / net.volume == pytest.approx(energy)


def test_refusals(assembly):
    zero = analyze_rotating_3d(assembly, 0.0)
    assert set(zero.refused) == {"local_lower", "uniform_stress"}
    assert "k_omega = 0" in zero.refused["uniform_stress"]
    assert zero.moduli["K"].uniform_stress is None
    skip = analyze_rotating_3d(assembly, 1.0, lower_bounds=False)
    assert "not requested" in skip.refused["local_lower"]
    kt = np.full(assembly.n_contacts, 0.5)
    kt[::10] = 0.0  # a few frictionless bonds: the network stays rigid, 1/kt is infinite
    slip = analyze_rotating_3d(assembly.with_stiffness(kn=1.0, kt=kt), 1.0)
    assert "kt = 0" in slip.refused["local_lower"]


def test_small_couple_stiffness_keeps_positive_lower_bounds(assembly):
    """As k_omega -> 0+ the couples of the minimum-norm field are O(k_omega): the bounds tend
    to a positive limit below the free-rotation modulus (k_omega = 0)."""
    s = _scale(assembly)
    free = analyze_rotating_3d(assembly, 0.0)
    a, b = (analyze_rotating_3d(assembly, k * s) for k in (1e-7, 1e-5))
    for name in ("K", "G"):
        lo_a, lo_b = a.moduli[name].uniform_stress, b.moduli[name].uniform_stress
        assert 0 < lo_a <= free.moduli[name].exact_strain
        assert lo_a == pytest.approx(lo_b, rel=1e-3)
        assert a.moduli[name].exact_stress == pytest.approx(
            free.moduli[name].exact_stress, rel=1e-4
        )
