"""Statics of rotating particles: force and moment potentials, lower bounds with rotation."""

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

import granbounds as gb
from granbounds.analysis.rotation import analyze_rotating, couple_stiffness_scale, sweep_k_omega
from granbounds.core.tensors import symmetric_projector
from granbounds.network.particles import particle_network
from granbounds.planar.potentials import (
    forces_and_couples,
    rotating_polygon_network,
    uniform_moment_potentials,
)

SYMMETRIC_PROJECTOR = symmetric_projector(2)

DATA = Path(__file__).parent / "data"
J = np.array([[0.0, -1.0], [1.0, 0.0]])


@pytest.fixture(scope="module")
def network():
    return gb.random_network(150, 4.4, seed=21, kt=0.6)


def mixed():
    """Rattler, detached cluster, dangling particles, tilted normals, per-contact stiffness."""
    return gb.Assembly.load(DATA / "core_mixed.npz").without_rattlers()[0]


def rhombic_pair(a=2.0, b=1.0, kn=1.0, kt=0.4, radii=None):
    """Two disks in an a x b cell, each bonded to four images of the other (a thin cell:
    every polygon lies on both sides of some contact in different images)."""
    half = 0.5 * math.hypot(a, b)
    return gb.Assembly(
        box=[a, b],
        x=[[0.0, 0.0], [a / 2, b / 2]],
        r=[half / 2, half / 2] if radii is None else radii,
        contacts=[[0, 1]] * 4,
        shift=[[0, 0], [-1, 0], [-1, -1], [0, -1]],
        kn=kn,
        kt=kt,
    )


def checkerboard(n=4, spacing=1.0, r_a=0.3, r_b=0.15, kn=1.0, kt=0.4):
    """Square lattice, radii r_a on the sites with i + j even, r_b on the others (gapped)."""
    sq = gb.square_lattice(n, n, spacing=spacing, kn=kn, kt=kt)
    i = np.round(sq.x / spacing).astype(int)
    r = np.where((i.sum(axis=1) % 2) == 0, r_a, r_b)
    return dataclasses.replace(sq, r=r)


def balance(assembly, f, kappa):
    """Net force (N, 2) and moment about the centre (N,) on every particle (loop-free
    reference written from the definitions: force +f, couple +kappa on p; -f, -kappa on q,
    both acting at the shared contact point x_p + a l)."""
    p, q = assembly.contacts.T
    l = assembly.branch_vectors
    a = (assembly.r[p] / (assembly.r[p] + assembly.r[q]))[:, None]
    r_pq, r_qp = a * l, -(1.0 - a) * l
    force = np.zeros((assembly.n_particles, 2))
    moment = np.zeros(assembly.n_particles)
    np.add.at(force, p, f)
    np.add.at(force, q, -f)
    np.add.at(moment, p, r_pq[:, 0] * f[:, 1] - r_pq[:, 1] * f[:, 0] + kappa)
    np.add.at(moment, q, -(r_qp[:, 0] * f[:, 1] - r_qp[:, 1] * f[:, 0]) - kappa)
    return force, moment


# --- statics -----------------------------------------------------------------------------
@pytest.mark.parametrize(
    "make",
    [
        lambda: gb.random_network(150, 4.4, seed=21, kt=0.6),
        mixed,
        rhombic_pair,
        lambda: rhombic_pair(radii=[0.2, 0.45]),
        checkerboard,
    ],
    ids=["random", "mixed", "thin-cell", "thin-cell-gapped", "checkerboard"],
)
def test_random_potentials_balance_forces_and_moments(make):
    """Any phi, psi and symmetric sigma: force and moment balance at every particle to
    round-off, average stress (1/A) sum f l^T = sigma."""
    asm = make()
    net = rotating_polygon_network(asm, gb.polygons(asm))
    rng = np.random.default_rng(3)
    sigma = rng.normal(size=(5, 2, 2))
    sigma = sigma + sigma.transpose(0, 2, 1)
    x = rng.normal(size=(5, net.n_dofs))
    f, kappa = forces_and_couples(net, x, sigma)
    l = asm.branch_vectors
    scale = np.abs(f).max() * np.abs(l).max() + np.abs(kappa).max()
    for k in range(5):
        force, moment = balance(asm, f[k], kappa[k])
        assert np.abs(force).max() < 1e-12 * np.abs(f[k]).max()
        assert np.abs(moment).max() < 1e-12 * scale
        average = np.einsum("ca,cb->ab", f[k], l) / asm.area
        np.testing.assert_allclose(average, sigma[k], atol=1e-12 * np.abs(sigma[k]).max())
    assert np.abs(kappa).max() > 0.1 * np.abs(f).max()  # the couples are not trivially zero


def test_antisymmetric_stress_has_no_moment_balanced_field(network):
    """The forces of any potential field exert a net torque A (sigma_21 - sigma_12) on the
    cell (sum_c l_c x f_c with sum h l^T = A I); couples cancel in pairs, so no choice of
    couples balances an antisymmetric average stress."""
    net = rotating_polygon_network(network, gb.polygons(network))
    f, _ = forces_and_couples(net, np.zeros((1, net.n_dofs)), J[None])
    l = network.branch_vectors
    torque = np.sum(l[:, 0] * f[0, :, 1] - l[:, 1] * f[0, :, 0])
    assert torque == pytest.approx(network.area * (J[1, 0] - J[0, 1]), rel=1e-12)


def test_operator_null_space_is_a_constant_moment_potential(network):
    """Only a constant psi costs nothing: a constant phi is a uniform couple stress."""
    net = rotating_polygon_network(network, gb.polygons(network))
    K = net.assemble(0.7).toarray()
    assert np.allclose(K, K.T, atol=1e-12 * np.abs(K).max())
    w, V = np.linalg.eigh(K)
    assert w.min() > -1e-12 * w.max()
    assert int((w < 1e-10 * w.max()).sum()) == 1
    psi = np.zeros(net.n_dofs)
    psi[2::3] = 1.0
    assert np.abs(K @ psi).max() < 1e-12 * np.abs(K).max()
    phi = np.zeros(net.n_dofs)
    phi[0::3] = 1.0
    assert phi @ K @ phi > 1e-6 * np.abs(K).max()


# --- duality and the chain -------------------------------------------------------------
@pytest.mark.parametrize("k_omega", [1e-3, 1.0, 1e3])
@pytest.mark.parametrize("seed", [1, 2])
def test_duality_on_random_networks(k_omega, seed):
    asm = gb.random_network(180, 4.2 + 0.6 * seed, seed=seed, kt=0.5)
    res = analyze_rotating(asm, k_omega)
    C, D = res.stiffness_tensor, res.compliance_tensor
    assert np.abs(C @ D - SYMMETRIC_PROJECTOR).max() < 1e-10
    assert res.diagnostics["duality_error"] < 1e-10
    assert res.diagnostics["dual"]["energy_vs_strain_tensor"] < 1e-10
    # a rigid rotation of the cell costs nothing with the shared contact point
    assert np.abs(C @ np.array([0.0, -1.0, 1.0, 0.0])).max() < 1e-12 * np.abs(C).max()
    for name, e in gb.LOADINGS.items():
        assert res.moduli[name].exact_stress == pytest.approx(1 / (e @ D @ e), rel=1e-12)


def test_chain_at_every_k_omega(network):
    unit = couple_stiffness_scale(network)
    ks = [0.0, *(unit * np.logspace(-4, 4, 9)), np.inf]
    results = sweep_k_omega(network, ks)
    previous = None
    for k, r in zip(ks, results, strict=True):
        for m in r.moduli.values():
            values = [m.uniform_stress, m.local_lower, m.exact_stress, m.exact_strain]
            values += [m.local_upper, m.uniform_strain]
            if k == 0:
                assert m.uniform_stress is None and m.local_lower is None
                values = values[2:]
            assert all(
                lo <= hi * (1 + 1e-9) for lo, hi in zip(values[:-1], values[1:], strict=True)
            )
        if previous is not None and k > 0:
            # more couple stiffness, stiffer: every lower bound grows with k_omega too
            for name in ("K", "G"):
                for est in ("exact_stress", "local_lower", "uniform_stress"):
                    now, before = getattr(r.moduli[name], est), getattr(previous.moduli[name], est)
                    if before is not None:
                        assert now >= before * (1 - 1e-9)
        previous = r


def test_infinite_limit_is_the_non_rotating_lower_bounds(network):
    """k_omega -> inf: couples are free, psi drops out, the polygon network is today's."""
    ref = gb.analyze(network)
    unit = couple_stiffness_scale(network)
    inf = analyze_rotating(network, np.inf)
    big = analyze_rotating(network, 1e8 * unit)
    for name in ("K", "G_pure", "G_simple", "G"):
        for est in ("exact_stress", "local_lower", "uniform_stress"):
            expect = getattr(ref.moduli[name], est)
            assert getattr(inf.moduli[name], est) == pytest.approx(expect, rel=1e-10)
            assert getattr(big.moduli[name], est) == pytest.approx(expect, rel=1e-6)
    # the compliance on symmetric stresses is analyze's
    P = SYMMETRIC_PROJECTOR
    np.testing.assert_allclose(inf.compliance_tensor, P @ ref.compliance_tensor @ P, atol=1e-10)


def test_zero_limit_moments_balanced_by_forces_alone(network):
    """k_omega -> 0: the exact couples vanish like k_omega and exact_stress tends to the
    free-rotation modulus; uniform force potentials cannot balance the moments, so their
    bounds vanish like k_omega (the couple energy kappa0^2 / k_omega dominates)."""
    unit = couple_stiffness_scale(network)
    zero = analyze_rotating(network, 0.0)
    small = [analyze_rotating(network, k * unit) for k in (1e-6, 1e-7)]
    for name in ("K", "G"):
        assert small[0].moduli[name].exact_stress == pytest.approx(
            zero.moduli[name].exact_stress, rel=1e-4
        )
        u0, u1 = (s.moduli[name].uniform_stress for s in small)
        assert u0 / u1 == pytest.approx(10.0, rel=1e-3)
    couples = [s.diagnostics["dual"]["max_couple_over_force_moment"] for s in small]
    assert couples[1] < 0.2 * couples[0]


# --- closed forms --------------------------------------------------------------------------
@pytest.mark.parametrize("k_omega", [1e-2, 1.0, np.inf])
def test_rhombic_pair_stress_controlled_shear(k_omega):
    """Two touching disks, bonds (+-a/2, +-b/2): forces on parallel bonds are equal (every
    particle is an inversion centre), so every moment-balanced periodic field is f = sigma h
    and uniform stress is exact.  With G_simple decoupled from K and G_pure (mirror
    symmetry) the stress- and strain-controlled G_simple agree: kn ab/(a^2 + b^2) with
    rotation, at every k_omega (test_rotation derives it from the common rotation)."""
    a, b, kn, kt = 2.0, 1.0, 1.0, 0.4
    res = analyze_rotating(rhombic_pair(a, b, kn, kt), k_omega)
    expect = kn * a * b / (a * a + b * b)
    for est in ("exact_stress", "local_lower", "uniform_stress", "exact_strain"):
        assert getattr(res.moduli["G_simple"], est) == pytest.approx(expect, rel=1e-12)


@pytest.mark.parametrize("k_omega", [1e-2, 0.5, 20.0])
def test_checkerboard_lattice_closed_form(k_omega):
    """Square lattice, spacing L, radii r_a and r_b on the two sublattices (bonds across a
    gap, contact point x_A + a l with a = r_a / (r_a + r_b) off the bond midpoint).

    Strain side: every site is an inversion centre, u = 0; all bonds carry the same
    ``c = a omega_A + (1 - a) omega_B`` in their tangential displacement, +L - L c on
    horizontal and -L - L c on vertical bonds (A -> B) under G_simple, so c = 0 and
    omega = 0: K = G_pure = kn/2, G_simple = kt/2 exactly, without couples.

    Stress side: polygon centres sit at (+-L/2, +-L/2) from the sites, so a bond's two
    polygon centres have the bond midpoint as mean and ``m - x_c = (1/2 - a) l``.  The
    uniform field (phi = psi = 0) has f = sigma h (exact) but couples
    ``kappa0 = (1/2 - a) l x sigma h = +-(1/2 - a) L^2 sigma_12`` (+ horizontal, - vertical,
    A -> B), two bonds per particle, so with psi = 0

        e.D.e = 2/kt + 2 (1/2 - a)^2 L^2 / k_omega          (G_simple, sigma_12 = 1),

    while psi = +-(1/2 - a) L^2 sigma_12 / 2 on the checkerboard of polygons cancels every
    kappa0: the best moment potentials make uniform_stress exact, G_simple = kt/2.
    """
    L, r_a, r_b, kn, kt = 1.5, 0.5, 0.2, 1.0, 0.4
    asm = checkerboard(4, L, r_a, r_b, kn, kt)
    a = r_a / (r_a + r_b)
    res = analyze_rotating(asm, k_omega)
    expect = {"K": kn / 2, "G_pure": kn / 2, "G_simple": kt / 2}
    for name, v in expect.items():
        for est, got in res.moduli[name].as_dict().items():
            assert got == pytest.approx(v, rel=1e-10), (name, est)
    # the naive uniform field, psi = 0
    net = rotating_polygon_network(asm, gb.polygons(asm))
    e = gb.LOADINGS["G_simple"]
    sigma = e.reshape(1, 2, 2)
    d = net.edge_values(sigma, np.zeros((1, net.n_nodes, 3)))
    eDe = float(net.energy(d, 1.0 / k_omega, other=d)[0, 0])  # 2 w* per unit area
    assert eDe == pytest.approx(2 / kt + 2 * (0.5 - a) ** 2 * L**2 / k_omega, rel=1e-12)
    kappa0 = np.abs(d[0, :, 2])
    np.testing.assert_allclose(kappa0, abs(0.5 - a) * L**2, rtol=1e-12)
    best = uniform_moment_potentials(net, sigma)
    assert np.abs(net.edge_values(sigma, best)[0, :, 2]).max() < 1e-12


def test_touching_disks_unchanged_gapped_moved():
    """The shared contact point x_p + a l is x_p + R_p n for touching disks: the rotation
    columns of the kinematics are the old ``-R_p t`` and ``-R_q t`` to round-off (so every
    result is unchanged), while across a gap they differ."""
    for asm in (rhombic_pair(), gb.triangular_lattice(3, 2), gb.square_lattice(3, 4)):
        net = particle_network(asm, rotating=True)
        p, q = asm.contacts.T
        t = asm.tangents
        np.testing.assert_allclose(net.gradient[:, :2, 2], -asm.r[p, None] * t, atol=1e-15)
        np.testing.assert_allclose(net.gradient[:, :2, 5], -asm.r[q, None] * t, atol=1e-15)
    gapped = checkerboard(4, 1.0, 0.45, 0.3)  # gap 0.25
    net = particle_network(gapped, rotating=True)
    p = gapped.contacts[:, 0]
    old = -gapped.r[p, None] * gapped.tangents
    assert np.abs(net.gradient[:, :2, 2] - old).max() > 0.05


# --- certified bounds with rotation -----------------------------------------------------------
@pytest.mark.parametrize("k_omega", [0.05, 2.0])
def test_certified_bounds_bracket_the_exact_rotating_moduli(network, k_omega):
    from granbounds.analysis.bounds import certified_bounds_rotating

    res = analyze_rotating(network, k_omega)
    cert = certified_bounds_rotating(network, k_omega, gap=1e-4)
    assert cert.converged
    assert cert.diagnostics["energy_recurrence_error"] < 1e-10
    for name in ("K", "G_pure", "G_simple", "G"):
        m, ex = cert.moduli[name], res.moduli[name]
        assert m["certified_lower"] <= ex.exact_strain * (1 + 1e-10)
        assert ex.exact_strain <= m["certified_upper"] * (1 + 1e-10)
        assert m["certified_stress_lower"] <= ex.exact_stress * (1 + 1e-10)
        assert ex.exact_stress <= m["certified_stress_upper"] * (1 + 1e-10)
        assert m["gap"] <= 1e-4
        # CG starts at the local adjustment about the uniform stress: analyze's local_lower
        assert m["local_lower_k1"] == pytest.approx(ex.local_lower, rel=1e-10)
    # every iterate is admissible: the bounds improve monotonically
    lower = [h["K"]["lower"] for h in cert.history]
    upper = [h["K"]["upper"] for h in cert.history]
    assert all(b >= a * (1 - 1e-12) for a, b in zip(lower[:-1], lower[1:], strict=True))
    assert all(b <= a * (1 + 1e-12) for a, b in zip(upper[:-1], upper[1:], strict=True))


def test_cli_gap_with_k_omega(tmp_path, network, capsys):
    from granbounds.cli import main

    path = tmp_path / "net.npz"
    network.save(path)
    assert main(["analyze", str(path), "--k-omega", "0.5", "--gap", "1e-3"]) == 0
    out = capsys.readouterr().out
    assert "certified gap" in out and "refused" not in out and "duality" in out
    assert main(["analyze", str(path), "--k-omega", "0", "--gap", "1e-3"]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--gap" in err


def test_certified_bounds_at_infinite_couple_stiffness(network):
    """k_omega = inf: the non-rotating run with the common rotation relaxed brackets the
    rotating limit (exact_strain is below the non-rotating one)."""
    from granbounds.analysis.bounds import certified_bounds_rotating

    res = analyze_rotating(network, np.inf)
    cert = certified_bounds_rotating(network, np.inf, gap=1e-4)
    assert cert.converged
    for name in ("K", "G_pure", "G_simple", "G"):
        m, ex = cert.moduli[name], res.moduli[name]
        assert m["certified_lower"] <= ex.exact_strain * (1 + 1e-10)
        assert ex.exact_strain <= m["certified_upper"] * (1 + 1e-10)
        assert m["certified_stress_lower"] <= ex.exact_stress * (1 + 1e-10)
        assert ex.exact_stress <= m["certified_stress_upper"] * (1 + 1e-10)


def test_cli_gap_with_infinite_k_omega(tmp_path, network, capsys):
    from granbounds.cli import main

    path = tmp_path / "net.npz"
    network.save(path)
    assert main(["analyze", str(path), "--k-omega", "inf", "--gap", "1e-3"]) == 0
    assert "certified gap" in capsys.readouterr().out
