"""Rotating particles with couple stiffness (sec. 2.2, eq. 6; docs/theory/rotation.rst)."""

import json
import math
from pathlib import Path

import numpy as np
import pytest

import granbounds as gb
from granbounds.analysis.moduli import ESTIMATES
from granbounds.analysis.rotation import (
    analyze_rotating,
    couple_stiffness_scale,
    exact_moduli,
    sweep_k_omega,
)
from granbounds.cli import main
from granbounds.errors import GranboundsError
from granbounds.network.exact import solve_with_rotations
from granbounds.network.particles import RotatingParticles

DATA = Path(__file__).parent / "data"
ANTISYMMETRIC = np.array([0.0, -1.0, 1.0, 0.0])
UNIT = {
    "K": np.array([[1.0, 0.0], [0.0, 1.0]]),
    "G_pure": np.array([[1.0, 0.0], [0.0, -1.0]]),
    "G_simple": np.array([[0.0, 1.0], [1.0, 0.0]]),
}


@pytest.fixture(scope="module")
def network():
    return gb.random_network(120, 4.4, seed=11, kt=0.6)


@pytest.fixture(scope="module")
def small():
    return gb.random_network(36, 4.5, seed=5, kt=0.5)


def rhombic_pair(a=2.0, b=1.0, kn=1.0, kt=0.4):
    """Two touching disks in an a x b cell, each bonded to four images of the other."""
    half = 0.5 * math.hypot(a, b)
    return gb.Assembly(
        box=[a, b],
        x=[[0.0, 0.0], [a / 2, b / 2]],
        r=[half / 2, half / 2],
        contacts=[[0, 1]] * 4,
        shift=[[0, 0], [-1, 0], [-1, -1], [0, -1]],
        kn=kn,
        kt=kt,
    )


def with_pendant(assembly, particle=7):
    """``assembly`` plus one small particle bonded only to ``particle`` (degree one)."""
    x = np.vstack([assembly.x, assembly.x[particle] + [0.05, 0.03]])
    return gb.Assembly(
        box=assembly.box,
        x=x,
        r=np.append(assembly.r, 0.02),
        contacts=np.vstack([assembly.contacts, [particle, assembly.n_particles]]),
        shift=np.vstack([assembly.shift, [0, 0]]),
        kn=assembly.kn,
        kt=assembly.kt,
    )


# --- a slow loop reference written from the paper's eq. (6) -------------------------------
def loop_quadratic_form(assembly, k_omega, E):
    """Energy ``W(x) = 1/2 x.Q.x + g.x + c`` of eq. (6) built contact by contact."""
    n = assembly.n_particles
    Q = np.zeros((3 * n, 3 * n))
    g = np.zeros(3 * n)
    c0 = 0.0
    kn, kt = assembly.contact_stiffness()
    perm = np.array([[0.0, 1.0], [-1.0, 0.0]])  # e_ij, two-dimensional permutation tensor
    for c, (p, q) in enumerate(assembly.contacts):
        l = assembly.x[q] + assembly.shift[c] * assembly.box - assembly.x[p]
        nrm = l / np.linalg.norm(l) if assembly.normal is None else assembly.normal[c]
        tng = np.array([-nrm[1], nrm[0]])
        S = kn[c] * np.outer(nrm, nrm) + kt[c] * np.outer(tng, tng)
        # the one contact point shared by both particles, x_c = x_p + a l
        a = assembly.r[p] / (assembly.r[p] + assembly.r[q])
        r_pq, r_qp = a * l, -(1.0 - a) * l
        # delta_i = U^q_i + e_ji r^qp_j w^q - U^p_i - e_ji r^pq_j w^p, as B x + E l
        B = np.zeros((2, 3 * n))
        B[:, 3 * q : 3 * q + 2] += np.eye(2)
        B[:, 3 * p : 3 * p + 2] -= np.eye(2)
        B[:, 3 * q + 2] += perm.T @ r_qp
        B[:, 3 * p + 2] -= perm.T @ r_pq
        d0 = E @ l
        Q += B.T @ S @ B
        g += B.T @ S @ d0
        c0 += 0.5 * d0 @ S @ d0
        if k_omega > 0:
            b = np.zeros(3 * n)
            b[3 * q + 2], b[3 * p + 2] = 1.0, -1.0
            Q += k_omega * np.outer(b, b)
    return Q, g, c0


def loop_modulus(assembly, k_omega, name):
    """Exact modulus by dense least squares on the loop form; ``inf``: one common rotation."""
    E = UNIT[name]
    Q, g, c0 = loop_quadratic_form(assembly, 0.0 if k_omega == np.inf else k_omega, E)
    n = assembly.n_particles
    if k_omega == np.inf:
        T = np.zeros((3 * n, 2 * n + 1))
        for p in range(n):
            T[3 * p, 2 * p] = T[3 * p + 1, 2 * p + 1] = 1.0
            T[3 * p + 2, 2 * n] = 1.0
        Q, g = T.T @ Q @ T, T.T @ g
    x = -np.linalg.lstsq(Q, g, rcond=1e-13)[0]
    W = 0.5 * x @ Q @ x + g @ x + c0
    return 2.0 * W / assembly.area / 4.0  # modulus = e.C.e/4 = (2 w)/4


# --- kinematics and operator ----------------------------------------------------------------
def test_operator_matches_loop_energy_and_has_translations_only(small):
    net = RotatingParticles.from_assembly(small)
    for k_omega in (0.0, 0.7):
        Q, _, _ = loop_quadratic_form(small, k_omega, np.zeros((2, 2)))
        K = net.operator(k_omega).toarray()
        assert np.allclose(K, K.T, atol=1e-13)
        assert np.abs(K - Q).max() < 1e-12 * np.abs(Q).max()
        w = np.linalg.eigvalsh(K)
        assert w.min() > -1e-12 * w.max()
        assert int((w < 1e-10 * w.max()).sum()) == 2  # the two rigid translations
        trans = np.zeros((2, 3 * small.n_particles))
        trans[0, 0::3] = trans[1, 1::3] = 1.0
        assert np.abs(trans @ K).max() < 1e-12


def test_rhs_is_minus_the_energy_gradient(small):
    net = RotatingParticles.from_assembly(small).network
    for E in UNIT.values():
        _, g, _ = loop_quadratic_form(small, 0.3, E)
        b = net.rhs(E[None], 0.3)[:, 0]
        assert np.allclose(b, -g, atol=1e-12)


def test_exact_field_balances_forces_and_moments(network):
    """Equilibrium of every particle, forces and moments (r x f plus couples), eq. (1)."""
    pruned, _ = network.without_rattlers()
    net = RotatingParticles.from_assembly(pruned)
    k_omega = 0.2
    b = net.network.rhs(np.stack(list(UNIT.values())), k_omega)
    x = solve_with_rotations(net.network, k_omega, b).w.reshape(3, -1)
    d = net.relative_displacements(x, np.stack(list(UNIT.values())))
    f = np.einsum("cab,kcb->kca", net.stiffness, d)
    kappa = k_omega * net.rotation_jumps(x)[..., 0]
    p, q = pruned.contacts.T
    a = pruned.r[p, None] / (pruned.r[p, None] + pruned.r[q, None])
    r_pq = a * pruned.branch_vectors  # arms to the shared contact point x_p + a l
    r_qp = -(1.0 - a) * pruned.branch_vectors
    for k in range(3):
        force = np.zeros((pruned.n_particles, 2))
        moment = np.zeros(pruned.n_particles)
        np.add.at(force, p, f[k])  # force on p is +f (relative displacement q - p)
        np.add.at(force, q, -f[k])
        cross_p = r_pq[:, 0] * f[k, :, 1] - r_pq[:, 1] * f[k, :, 0]
        cross_q = r_qp[:, 0] * (-f[k, :, 1]) - r_qp[:, 1] * (-f[k, :, 0])
        np.add.at(moment, p, cross_p + kappa[k])
        np.add.at(moment, q, cross_q - kappa[k])
        scale = np.abs(f[k]).max()
        assert np.abs(force).max() < 1e-10 * scale
        assert np.abs(moment).max() < 1e-10 * scale


@pytest.mark.parametrize("k_omega", [0.0, 0.05, 2.0, np.inf])
def test_exact_moduli_match_dense_loop_reference(small, k_omega):
    res = analyze_rotating(small, k_omega)
    for name in UNIT:
        ref = loop_modulus(small, k_omega, name)
        assert res.moduli[name].exact_strain == pytest.approx(ref, rel=1e-9)


@pytest.mark.parametrize("k_omega", [0.0, 0.2, np.inf])
def test_mixed_regression_assembly_matches_dense_reference(k_omega):
    """Stored assembly with a rattler, a detached cluster, dangling particles, given (tilted)
    normals and per-contact stiffness."""
    mixed = gb.Assembly.load(DATA / "core_mixed.npz")
    pruned, removal = mixed.without_rattlers()
    assert removal.n_removed > 0 and mixed.normal is not None
    res = analyze_rotating(mixed, k_omega)
    rolling = int((pruned.degree == 1).sum()) if k_omega == 0 else 0
    assert res.diagnostics["zero_modes"]["rolling_and_gear"] == rolling
    for name in UNIT:
        ref = loop_modulus(pruned, k_omega, name)
        assert res.moduli[name].exact_strain == pytest.approx(ref, rel=1e-9)


# --- closed forms -----------------------------------------------------------------------------
@pytest.mark.parametrize("k_omega", [0.0, 0.5, np.inf])
def test_square_lattice_closed_form(k_omega):
    """K = kn/2, G_pure = kn/2, G_simple = kt/2 with or without rotation; the true simple
    shear [[0,1],[0,0]] is relaxed by a common rotation -1/2: C_1212 = kt/2, not kt."""
    kn, kt = 2.0, 0.6
    sq = gb.square_lattice(4, 4, kn=kn, kt=kt)
    res = analyze_rotating(sq, k_omega)
    expect = {"K": kn / 2, "G_pure": kn / 2, "G_simple": kt / 2}
    for name, v in expect.items():
        for est in ("exact_strain", "local_upper", "uniform_strain"):
            assert getattr(res.moduli[name], est) == pytest.approx(v, rel=1e-12, abs=1e-14)
    C = res.stiffness_tensor
    assert C[1, 1] == pytest.approx(kt / 2, rel=1e-12)
    assert np.abs(C @ ANTISYMMETRIC).max() < 1e-12  # a rigid rotation costs nothing
    non_rot = gb.analyze(sq).stiffness_tensor
    assert non_rot[1, 1] == pytest.approx(kt, rel=1e-12)


def test_square_lattice_gear_mode_counted():
    """Checkerboard rotations turn a square lattice like gears at k_omega = 0 (even sizes)."""
    assert analyze_rotating(gb.square_lattice(4, 4), 0.0).diagnostics["zero_modes"] == {
        "free_spins": 0,
        "rolling_and_gear": 1,
    }
    odd = analyze_rotating(gb.square_lattice(3, 3), 0.0).diagnostics["zero_modes"]
    assert odd["rolling_and_gear"] == 0
    assert analyze_rotating(gb.square_lattice(4, 4), 1e-3).diagnostics["zero_modes"] == {
        "free_spins": 0,
        "rolling_and_gear": 0,
    }


@pytest.mark.parametrize("k_omega", [0.0, 0.3, np.inf])
def test_two_particle_cell_closed_form(k_omega):
    """Two touching disks, bonds along (+-a/2, +-b/2), |l| = L, c = a/2L, s = b/2L.

    u = 0 by inversion symmetry; a common rotation omega = c^2 - s^2 cancels every tangential
    relative displacement of G_simple, at no couple cost:
    K = kn L^2/A, G_pure = L^2 (kn (c^2-s^2)^2 + 4 kt c^2 s^2)/A, G_simple = kn ab/(a^2+b^2),
    against G_simple = L^2 (4 kn c^2 s^2 + kt (c^2-s^2)^2)/A without rotation.
    """
    a, b, kn, kt = 2.0, 1.0, 1.0, 0.4
    pair = rhombic_pair(a, b, kn, kt)
    L = 0.5 * math.hypot(a, b)
    c, s, A = a / (2 * L), b / (2 * L), a * b
    res = analyze_rotating(pair, k_omega)
    assert res.moduli["K"].exact_strain == pytest.approx(kn * L**2 / A, rel=1e-12)
    g_pure = L**2 * (kn * (c * c - s * s) ** 2 + 4 * kt * c * c * s * s) / A
    assert res.moduli["G_pure"].exact_strain == pytest.approx(g_pure, rel=1e-12)
    assert res.moduli["G_simple"].exact_strain == pytest.approx(kn * a * b / (a * a + b * b))
    # uniform strain with the best common rotation is exact here
    assert res.moduli["G_simple"].uniform_strain == pytest.approx(kn * a * b / (a * a + b * b))
    non_rot = gb.analyze(pair).moduli["G_simple"].exact_strain
    assert non_rot == pytest.approx(
        L**2 * (4 * kn * c * c * s * s + kt * (c * c - s * s) ** 2) / A
    )
    gear = 1 if k_omega == 0 else 0  # a bipartite pair: opposite rotations roll freely
    assert res.diagnostics["zero_modes"]["rolling_and_gear"] == gear


def test_triangular_lattice_kt_zero_free_spins():
    """kt = 0: rotations touch no spring; K = sqrt(3)/2 kn, G = sqrt(3)/4 kn (central
    forces on the triangular lattice, uniform strain exact)."""
    tri = gb.triangular_lattice(4, 2, kn=1.0, kt=0.0)
    counts = {}
    for k_omega in (0.0, 1.0, np.inf):
        res = analyze_rotating(tri, k_omega)
        assert res.moduli["K"].exact_strain == pytest.approx(math.sqrt(3) / 2, rel=1e-10)
        assert res.moduli["G"].exact_strain == pytest.approx(math.sqrt(3) / 4, rel=1e-10)
        counts[k_omega] = res.diagnostics["zero_modes"]
    assert counts[0.0]["free_spins"] == tri.n_particles  # every spin free
    assert counts[1.0] == {"free_spins": 0, "rolling_and_gear": 1}  # the common rotation
    assert counts[np.inf]["free_spins"] == 1


def test_rolling_particle_is_condensed_out(network):
    """A degree-one particle rolls at k_omega = 0 and carries no force: same exact moduli."""
    pendant = with_pendant(network)
    for k_omega in (0.0, 0.1):
        with_it = analyze_rotating(pendant, k_omega)
        without = analyze_rotating(network, k_omega)
        assert with_it.diagnostics["zero_modes"]["rolling_and_gear"] == (1 if k_omega == 0 else 0)
        assert with_it.diagnostics["primal"]["residual"] < 1e-12
        for name in ("K", "G_pure", "G_simple"):
            assert with_it.moduli[name].exact_strain == pytest.approx(
                without.moduli[name].exact_strain, rel=1e-9
            )


# --- limits, monotonicity, chain -------------------------------------------------------------
def test_infinite_limit_is_nonrotating_with_global_rotation_relaxed(network):
    ref = gb.analyze(network)
    inf = analyze_rotating(network, np.inf)
    big = analyze_rotating(network, 1e8 * couple_stiffness_scale(network))
    for name in ("K", "G_pure", "G_simple"):
        # Omega held at zero: exactly analyze's non-rotating network
        nr = inf.diagnostics["non_rotating_exact_strain"][name]
        assert nr == pytest.approx(ref.moduli[name].exact_strain, rel=1e-10)
        # relaxing the one global rotation can only lower the energy, and only slightly
        assert inf.moduli[name].exact_strain <= nr * (1 + 1e-12)
        assert inf.moduli[name].exact_strain == pytest.approx(nr, rel=1e-2)
        assert big.moduli[name].exact_strain == pytest.approx(
            inf.moduli[name].exact_strain, rel=1e-6
        )
        assert big.moduli[name].local_upper == pytest.approx(
            inf.moduli[name].local_upper, rel=1e-6
        )
    # the local bound is analyze's local adjustment of the loading E - Omega J, Omega the
    # common rotation of the uniform field (a rigid rotation with the shared contact point)
    assert inf.diagnostics["local_upper_field"] == "adjusted"
    net = gb.network.particles.particle_network(network.without_rattlers()[0])
    omega = np.array(inf.diagnostics["common_rotation"])  # one per unit loading
    J = np.array([[0.0, -1.0], [1.0, 0.0]])
    loads = np.eye(4).reshape(4, 2, 2) - omega[:, None, None] * J
    local = net.edge_values(loads, net.local_adjustment(net.rhs(loads)))
    T = net.energy_tensor(local)
    for name, e in gb.LOADINGS.items():
        assert inf.moduli[name].local_upper == pytest.approx(e @ T @ e / 4, rel=1e-10)
        assert inf.moduli[name].local_upper == pytest.approx(
            ref.moduli[name].local_upper, rel=3e-3
        )


def test_infinite_limit_equals_schur_complement_for_touching_disks():
    """Touching disks: relaxing the global rotation = relaxing the antisymmetric strain of
    analyze's 4x4 tensor (a Schur complement); isotropic lattices are unchanged."""
    for asm in (rhombic_pair(), gb.triangular_lattice(3, 2), gb.square_lattice(3, 4)):
        C = gb.analyze(asm).stiffness_tensor
        w = ANTISYMMETRIC / math.sqrt(2)
        Cw = C @ w
        relaxed = C - np.outer(Cw, Cw) / (w @ Cw)
        res = analyze_rotating(asm, np.inf)
        assert np.allclose(res.stiffness_tensor, relaxed, atol=1e-12 * np.abs(C).max())


def test_zero_limit(network):
    zero = analyze_rotating(network, 0.0)
    tiny = analyze_rotating(network, 1e-10)
    for name in ("K", "G_pure", "G_simple"):
        assert tiny.moduli[name].exact_strain == pytest.approx(
            zero.moduli[name].exact_strain, rel=1e-7
        )


def test_moduli_non_decreasing_in_k_omega_and_chain_holds(network):
    unit = couple_stiffness_scale(network)
    ks = [0.0, *(unit * np.logspace(-4, 4, 9)), np.inf]
    results = sweep_k_omega(network, ks)
    for name in ("K", "G_pure", "G_simple", "G"):
        exact = np.array([r.moduli[name].exact_strain for r in results])
        assert (np.diff(exact) >= -1e-12 * exact[:-1]).all()
        assert exact[-1] > exact[0] * 1.01  # rotation matters on a disordered network
        for r in results:
            m = r.moduli[name]
            assert m.uniform_strain >= m.local_upper * (1 - 1e-12)
            assert m.local_upper >= m.exact_strain * (1 - 1e-12)
            if name != "G":
                ritz = r.diagnostics["local_ritz"][name]
                assert m.exact_strain * (1 - 1e-12) <= ritz <= m.local_upper * (1 + 1e-12)
    # a common rotation costs no couple: the uniform bound does not depend on k_omega
    uniform = [r.moduli["K"].uniform_strain for r in results]
    assert np.ptp(uniform) < 1e-12 * uniform[0]
    # and it is never above the paper's omega = 0 field (analyze's uniform strain)
    assert results[-1].moduli["G"].uniform_strain <= gb.analyze(network).moduli["G"].uniform_strain


def test_energy_equals_stress_work(network):
    res = analyze_rotating(network, 0.4)
    assert res.diagnostics["primal"]["energy_vs_stress_tensor"] < 1e-10


def test_exact_moduli_helper_agrees(network):
    full = analyze_rotating(network, 0.2)
    quick = exact_moduli(network, 0.2)
    non_rot = exact_moduli(network, None)
    ref = gb.analyze(network)
    for name in ("K", "G_pure", "G_simple", "G"):
        assert quick[name] == pytest.approx(full.moduli[name].exact_strain, rel=1e-12)
        assert non_rot[name] == pytest.approx(ref.moduli[name].exact_strain, rel=1e-10)


# --- contract and bad input ------------------------------------------------------------------
def test_json_contract_matches_analyze(network):
    res = analyze_rotating(network, 1.0).to_json()
    ref = gb.analyze(network).to_json()
    assert set(res) == set(ref)
    assert set(res["moduli"]) == {"K", "G_pure", "G_simple", "G"}
    for m in res["moduli"].values():
        assert set(m) == set(ESTIMATES)
        assert all(m[est] is not None for est in ESTIMATES)  # nothing refused at k_omega > 0
    assert res["refused"] == {}
    assert res["compliance_tensor"] is not None
    zero = analyze_rotating(network, 0.0).to_json()
    assert set(zero["refused"]) == {"local_lower", "uniform_stress"}
    assert zero["moduli"]["K"]["exact_stress"] is not None
    text = json.dumps(analyze_rotating(network, np.inf).to_json(), allow_nan=False)
    assert json.loads(text)["diagnostics"]["k_omega"] == "inf"


@pytest.mark.parametrize("bad", [-1.0, float("nan"), "soft", None])
def test_bad_k_omega(network, bad):
    with pytest.raises(GranboundsError, match="k_omega"):
        analyze_rotating(network, bad)


def test_cli_rotation_writes_table_and_plot(tmp_path, network, capsys):
    path = tmp_path / "net.npz"
    network.save(path)
    out = tmp_path / "fig3"
    assert main(["rotation", str(path), "--out", str(out), "--points", "5"]) == 0
    doc = json.loads((out / "rotation.json").read_text())
    table = doc["table"]
    assert len(table) == 5
    assert table[0]["k_omega_scaled"] == pytest.approx(1e-4)
    assert table[-1]["k_omega_scaled"] == pytest.approx(1e4)
    ref = gb.analyze(network)
    assert doc["limits"]["non_rotating"]["G"] == pytest.approx(ref.moduli["G"].exact_strain)
    assert table[-1]["G_exact_strain"] == pytest.approx(ref.moduli["G"].exact_strain, rel=1e-3)
    assert doc["limits"]["free_rotation"]["K"] <= table[0]["K_exact_strain"]
    lines = (out / "rotation.csv").read_text().splitlines()
    assert lines[0].startswith("k_omega_scaled,k_omega,K_exact_strain")
    assert len(lines) == 6
    assert (out / "rotation.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_cli_rotation_errors(tmp_path, capsys):
    assert main(["rotation", str(tmp_path / "missing.npz")]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "missing.npz" in err
    gb.square_lattice(3, 3).save(tmp_path / "sq.npz")
    assert main(["rotation", str(tmp_path / "sq.npz"), "--points", "1"]) == 1
    assert "--points" in capsys.readouterr().err
