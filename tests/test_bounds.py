"""Tests of the certified bounds (granbounds.analysis.bounds).

Expected values come from a second method (the direct factorisation of
:func:`granbounds.analyze`, dense reference solves written with loops), from closed forms
(Bravais lattices, where the uniform field is exact) or from the variational theorems
(every admissible field bounds the exact modulus; block CG improves in the Loewner sense).
"""

import dataclasses
import json

import numpy as np
import pytest

import granbounds as gb
from granbounds.analysis.bounds import CertificationError, certified_bounds
from granbounds.analysis.moduli import LOADINGS, particle_network, polygon_network
from granbounds.network.cg import (
    block_operator,
    field_energy,
    neighbourhood_adjustment,
    network_rhs,
    optimal_scaling,
    spatially_ordered,
    uniform_energy,
)
from granbounds.network.form import UNIT_LOADINGS

NAMES = ("K", "G_pure", "G_simple", "G")
RTOL = 1e-10


@pytest.fixture(scope="module")
def net300():
    a = gb.random_network(300, 4.5, seed=3)
    return a, gb.analyze(a)


@pytest.fixture(scope="module")
def cert300(net300):
    return certified_bounds(net300[0], gap=1e-3)


def _networks(a):
    pruned, _ = a.without_rattlers()
    faces = gb.polygons(pruned)
    return particle_network(pruned), polygon_network(pruned, faces)


def compressed(n, seed, factor=0.8):
    """A random network with x coordinates and box scaled by ``factor`` (still planar)."""
    a = gb.random_network(n, 4.5, seed=seed)
    x = a.x.copy()
    x[:, 0] *= factor
    return dataclasses.replace(a, x=x, box=a.box * np.array([factor, 1.0]))


# ----------------------------------------------------------------- operators and energies


@pytest.mark.parametrize("which", [0, 1])
def test_block_operator_equals_network_operator(which):
    net = _networks(gb.random_network(80, 4.2, seed=1))[which]
    op = block_operator(net)
    np.testing.assert_allclose(op.K.toarray(), net.operator.toarray(), atol=1e-13)
    # the inverse diagonal blocks
    blocks = op.K.data[op.diagonal]
    np.testing.assert_allclose(
        blocks @ op.jacobi, np.broadcast_to(np.eye(2), blocks.shape), atol=1e-12
    )
    # rigid translations are in the null space
    t = np.zeros((2 * net.n_nodes, 2))
    t[0::2, 0] = t[1::2, 1] = 1.0
    assert np.abs(op.K @ t).max() < 1e-12


def test_spatial_order_is_a_renumbering():
    a = gb.random_network(200, 4.5, seed=7)
    net = _networks(a)[0]
    ordered = spatially_ordered(net, a.x, a.box, strip=2.0)
    # the same edges between renumbered nodes: node p becomes rank[p], a permutation
    rank = np.full(net.n_nodes, -1)
    rank[net.tail], rank[net.head] = ordered.tail, ordered.head
    assert np.array_equal(np.sort(rank), np.arange(net.n_nodes))
    assert np.array_equal(rank[net.tail], ordered.tail)
    assert np.array_equal(rank[net.head], ordered.head)
    # energies of the local field and the uniform field do not depend on the numbering
    for nt in (net, ordered):
        op = block_operator(nt)
        X = op.local_adjustment(network_rhs(nt))
        T = field_energy(nt, X)
        if nt is net:
            ref = T
    np.testing.assert_allclose(T, ref, rtol=1e-12)
    # nodes of one strip are numbered together: neighbours in number are close in space
    gaps = np.linalg.norm(np.diff(a.x[np.argsort(rank)], axis=0), axis=1)
    assert np.median(gaps) < 0.25 * np.median(np.linalg.norm(np.diff(a.x, axis=0), axis=1))


@pytest.mark.parametrize("which", [0, 1])
def test_chunked_rhs_equals_network_rhs(which):
    net = _networks(gb.random_network(90, 4.5, seed=4))[which]
    np.testing.assert_allclose(
        network_rhs(net, chunk=17), net.rhs(UNIT_LOADINGS), rtol=1e-12, atol=1e-14
    )


@pytest.mark.parametrize("which", [0, 1])
def test_energy_forms_agree(which):
    net = _networks(gb.random_network(120, 4.5, seed=2))[which]
    op = block_operator(net)
    B = net.rhs(UNIT_LOADINGS)
    rng = np.random.default_rng(0)
    X = rng.normal(size=(2 * net.n_nodes, 4))
    values = net.edge_values(UNIT_LOADINGS, X.T.reshape(4, net.n_nodes, 2))
    direct = net.energy_tensor(values)
    np.testing.assert_allclose(field_energy(net, X, chunk=37), direct, rtol=1e-12)
    # the quadratic form T0 - B^T X - X^T B + X^T K X of docs/theory/certified.rst
    T = (uniform_energy(net) - B.T @ X - X.T @ B + X.T @ (op.K @ X)) / net.area
    np.testing.assert_allclose(T, direct, rtol=1e-11, atol=1e-13)
    np.testing.assert_allclose(
        uniform_energy(net) / net.area,
        net.energy_tensor(net.uniform_values(UNIT_LOADINGS)),
        rtol=1e-12,
    )


# ------------------------------------------------------------ neighbourhood adjustment


def _reference_neighbourhood(net, B, rings):
    """Loop reference: per node, dense solve on the nodes within graph distance rings - 1."""
    K = net.operator.toarray()
    n = net.n_nodes
    adj = [set() for _ in range(n)]
    for t, h in zip(net.tail, net.head, strict=True):
        if t != h:
            adj[t].add(h)
            adj[h].add(t)
    W = np.zeros_like(B)
    for p in range(n):
        hood = {p}
        for _ in range(rings - 1):
            hood = hood | set().union(*(adj[q] for q in hood))
        nodes = sorted(hood)
        dof = np.array([[2 * q, 2 * q + 1] for q in nodes]).ravel()
        sol = np.linalg.solve(K[np.ix_(dof, dof)], B[dof])
        i = nodes.index(p)
        W[2 * p : 2 * p + 2] = sol[2 * i : 2 * i + 2]
    return W


@pytest.mark.parametrize("which", [0, 1])
@pytest.mark.parametrize("rings", [2, 3])
def test_neighbourhood_adjustment_matches_loop_reference(which, rings):
    net = _networks(gb.random_network(150, 4.5, seed=5))[which]
    op = block_operator(net)
    B = net.rhs(UNIT_LOADINGS)
    got = neighbourhood_adjustment(op, B, rings)
    np.testing.assert_allclose(got, _reference_neighbourhood(net, B, rings), rtol=1e-9, atol=1e-12)


def test_neighbourhood_one_ring_is_paper_local_adjustment():
    net = _networks(gb.random_network(100, 4.5, seed=6))[0]
    B = net.rhs(UNIT_LOADINGS)
    got = neighbourhood_adjustment(block_operator(net), B, 1)
    ref = net.local_adjustment(B)  # (k, n, 2)
    np.testing.assert_allclose(got.T.reshape(4, net.n_nodes, 2), ref, rtol=1e-12)


def test_k1_equals_paper_local_bounds(net300, cert300):
    _, an = net300
    for name in NAMES:
        m, c = an.moduli[name], cert300.moduli[name]
        assert c["local_upper_k1"] == pytest.approx(m.local_upper, rel=RTOL)
        assert c["local_lower_k1"] == pytest.approx(m.local_lower, rel=RTOL)


def test_every_ring_field_bounds_the_exact_moduli(net300, cert300):
    _, an = net300
    for name in NAMES:
        m, c = an.moduli[name], cert300.moduli[name]
        for k in (1, 2, 3):
            assert c[f"local_upper_k{k}"] >= m.exact_strain * (1 - RTOL)
            assert c[f"local_lower_k{k}"] <= m.exact_stress * (1 + RTOL)
            # the hierarchy never falls below the uniform bounds it starts from
            assert c[f"local_upper_k{k}"] <= m.uniform_strain * (1 + RTOL)
            assert c[f"local_lower_k{k}"] >= m.uniform_stress * (1 - RTOL)


@pytest.mark.parametrize("lattice", ["square", "triangular"])
def test_lattices_upper_bounds_exact(lattice):
    # Bravais lattices: the uniform strain is exact (docs/theory/network.rst), so b = 0 on the
    # particle network and every upper bound of the hierarchy is the exact modulus
    a = gb.square_lattice(6, 6) if lattice == "square" else gb.triangular_lattice(6, 6)
    an = gb.analyze(a)
    cb = certified_bounds(a, gap=1e-9)
    assert cb.converged
    for name in ("K", "G_pure", "G_simple"):
        m, c = an.moduli[name], cb.moduli[name]
        for key in ("local_upper_k1", "local_upper_k2", "local_upper_k3", "certified_upper"):
            assert c[key] == pytest.approx(m.uniform_strain, rel=1e-9)
        # the dual side is not trivial on the triangular lattice, but it converges
        assert c["certified_lower"] == pytest.approx(m.exact_strain, rel=1e-8)
        assert c["certified_stress_lower"] == pytest.approx(m.exact_stress, rel=1e-8)
        for k in (1, 2, 3):
            assert c[f"local_lower_k{k}"] <= m.exact_stress * (1 + 1e-12)


# --------------------------------------------------------------------- optimal scaling


def test_scaled_local_fields_are_at_least_as_tight(net300, cert300):
    _, an = net300
    for name in NAMES:
        c, m = cert300.moduli[name], an.moduli[name]
        assert c["local_upper_scaled"] <= c["local_upper_k1"] * (1 + RTOL)
        assert c["local_lower_scaled"] >= c["local_lower_k1"] * (1 - RTOL)
        assert c["local_upper_scaled"] >= m.exact_strain * (1 - RTOL)
        assert c["local_lower_scaled"] <= m.exact_stress * (1 + RTOL)


def test_optimal_scaling_is_the_minimum_over_alpha():
    net = _networks(gb.random_network(200, 4.5, seed=8))[0]
    op = block_operator(net)
    B = net.rhs(UNIT_LOADINGS)
    X = op.local_adjustment(B)
    T0 = uniform_energy(net)
    best = optimal_scaling(T0, B, X, op.K @ X)
    for name, e in LOADINGS.items():
        # energy of alpha X, contact by contact, at three alphas: it is a parabola in alpha
        E = [float(e @ field_energy(net, alpha * X) @ e) * net.area for alpha in (0.0, 1.0, 2.0)]
        c2 = 0.5 * (E[2] - 2 * E[1] + E[0])
        c1 = E[1] - E[0] - c2
        alpha = -c1 / (2 * c2)
        assert best[name][1] == pytest.approx(alpha, rel=1e-9)
        assert best[name][0] == pytest.approx(E[0] - c1**2 / (4 * c2), rel=1e-9)
        assert best[name][0] <= min(E) * (1 + 1e-12)


# ------------------------------------------------------------------ conjugate gradients


def test_cg_bounds_improve_monotonically(cert300):
    h = cert300.history
    assert len(h) >= 3
    for name in NAMES:
        up = np.array([r[name]["upper"] for r in h])
        lo = np.array([r[name]["lower"] for r in h])
        # block CG: the trial tensors decrease in the Loewner sense, every loading improves
        assert (np.diff(up) <= 1e-12 * up[0]).all()
        assert (np.diff(lo) >= -1e-12 * lo[0]).all()
        assert up[-1] < up[0] and lo[-1] > lo[0]


def test_certified_interval_brackets_exact(net300, cert300):
    _, an = net300
    assert cert300.converged
    for name in NAMES:
        m, c = an.moduli[name], cert300.moduli[name]
        assert c["certified_lower"] <= m.exact_strain <= c["certified_upper"]
        assert c["certified_stress_lower"] <= m.exact_stress <= c["certified_stress_upper"]
    for name in ("K", "G"):
        c = cert300.moduli[name]
        assert (c["certified_upper"] - c["certified_lower"]) / c["certified_lower"] <= 1e-3


@pytest.mark.parametrize("seed,gamma,lam", [(0, 4.0, 0.5), (1, 5.0, 0.2), (2, 4.5, 1.0)])
def test_certified_brackets_exact_on_random_networks(seed, gamma, lam):
    a = gb.random_network(400, gamma, seed=seed)
    an = gb.analyze(a, kn=1.0, kt=lam)
    cb = certified_bounds(a, gap=1e-4, kn=1.0, kt=lam, rings=())
    assert cb.converged
    for name in NAMES:
        m, c = an.moduli[name], cb.moduli[name]
        assert c["certified_lower"] <= m.exact_strain <= c["certified_upper"]
        assert c["certified_stress_lower"] <= m.exact_stress <= c["certified_stress_upper"]
        assert c["certified_upper"] <= c["local_upper_k1"]


def test_converges_to_direct_solution(net300):
    a, an = net300
    cb = certified_bounds(a, gap=1e-11, rings=())
    assert cb.converged
    for name in NAMES:
        m, c = an.moduli[name], cb.moduli[name]
        assert c["certified_upper"] == pytest.approx(m.exact_strain, rel=1e-10)
        assert c["certified_lower"] == pytest.approx(m.exact_strain, rel=1e-10)
        assert c["certified_stress_lower"] == pytest.approx(m.exact_stress, rel=1e-10)
    np.testing.assert_allclose(
        cb.tensor_bounds.C_upper, an.stiffness_tensor, rtol=1e-9, atol=1e-12
    )
    # the CG energy recurrence agrees with the direct contact-by-contact evaluation
    assert cb.diagnostics["energy_recurrence_error"] < 1e-9


@pytest.mark.parametrize("precondition", ["amg", "none"])
def test_other_preconditioners_certify_the_same_moduli(net300, cert300, precondition):
    a, an = net300
    cb = certified_bounds(a, gap=1e-3, rings=(), precondition=precondition)
    assert cb.converged
    for name in NAMES:
        m, c = an.moduli[name], cb.moduli[name]
        assert c["certified_lower"] <= m.exact_strain <= c["certified_upper"]
    if precondition == "none":
        assert cb.iterations >= cert300.iterations


def test_callback_sees_every_iteration_and_can_stop(net300):
    seen = []

    def cb(i, rec):
        seen.append((i, rec["K"]["gap"]))
        return i >= 3

    res = certified_bounds(net300[0], gap=1e-12, rings=(), callback=cb)
    assert [i for i, _ in seen] == [0, 1, 2, 3]
    assert res.iterations == 3 and not res.converged
    assert [g for _, g in seen] == [r["K"]["gap"] for r in res.history]


# ----------------------------------------------------------------- anisotropic tensors


def _loewner_min(A):
    return np.linalg.eigvalsh(0.5 * (A + A.T)).min()


def test_loewner_bounds_on_compressed_assembly():
    a = compressed(400, seed=4)
    an = gb.analyze(a)
    cb = certified_bounds(a, gap=1e-4, rings=())
    tb = cb.tensor_bounds
    C = an.stiffness_tensor
    scale = np.abs(C).max()
    assert _loewner_min(tb.C_upper - C) >= -1e-12 * scale
    assert _loewner_min(C - tb.C_lower) >= -1e-12 * scale
    # the local fields' tensors bound it too, more loosely
    theta = np.linspace(0.0, np.pi, 91)
    lo, up = tb.directional(theta)
    c, s = np.cos(theta), np.sin(theta)
    e = np.stack([c * c, c * s, c * s, s * s], axis=-1)
    exact = np.einsum("ti,ij,tj->t", e, C, e)
    assert (lo <= exact * (1 + 1e-12)).all() and (exact <= up * (1 + 1e-12)).all()
    # uniaxial stress: 1 / (e . Dfull . e) from the exact compliance
    lo_s, up_s = tb.directional(theta, kind="stress")
    exact_s = 1.0 / np.einsum("ti,ij,tj->t", e, an.compliance_tensor, e)
    assert (lo_s <= exact_s * (1 + 1e-12)).all() and (exact_s <= up_s * (1 + 1e-12)).all()
    assert (exact_s < exact).all()  # the uniaxial-stress modulus is the softer one
    # scaling x by 0.8 turns the branch vectors (and normals) towards y at unchanged kn:
    # the y direction gets stiffer, and the bounds certify the anisotropy
    lo_x, up_x = tb.directional(0.0)
    lo_y, up_y = tb.directional(np.pi / 2)
    assert exact[45] > 1.5 * exact[0]  # theta = pi/2 against theta = 0
    assert lo_y > up_x


def test_loewner_order_of_trial_tensors_isotropic(cert300, net300):
    _, an = net300
    tb = cert300.tensor_bounds
    C = an.stiffness_tensor
    assert _loewner_min(tb.C_upper - C) >= -1e-12
    assert _loewner_min(C - tb.C_lower) >= -1e-12
    np.testing.assert_allclose(tb.C_lower @ tb.D_trial, np.eye(4), atol=1e-10)


# ------------------------------------------------------------------- results and errors


def test_to_json_is_plain_numbers(cert300):
    d = cert300.to_json()
    text = json.dumps(d)
    assert json.loads(text) == d
    assert set(d["moduli"]) == set(NAMES)
    keys = set(d["moduli"]["K"])
    for k in (
        "certified_upper",
        "certified_lower",
        "local_upper_k1",
        "local_lower_k1",
        "local_upper_k2",
        "local_lower_k2",
        "local_upper_k3",
        "local_lower_k3",
        "local_upper_scaled",
        "local_lower_scaled",
    ):
        assert k in keys
    assert len(d["history"]) == cert300.iterations + 1
    assert all(isinstance(v, float) for v in d["moduli"]["G"].values())


def test_zero_tangential_stiffness_is_refused():
    a = gb.random_network(60, 4.5, seed=0)
    with pytest.raises(CertificationError, match="kt = 0"):
        certified_bounds(a, kt=0.0)


@pytest.mark.parametrize(
    "kwargs,match",
    [
        ({"gap": 0.0}, "gap"),
        ({"gap": -1.0}, "gap"),
        ({"precondition": "ilu"}, "precondition"),
        ({"rings": (1,)}, "rings"),
        ({"converge_on": ("bulk",)}, "converge_on"),
    ],
)
def test_bad_parameters(kwargs, match):
    a = gb.random_network(60, 4.5, seed=0)
    with pytest.raises(CertificationError, match=match):
        certified_bounds(a, **kwargs)


def test_plots_draw_one_line_per_loading(cert300, tmp_path):
    from granbounds.plot.bounds import plot_gap_vs_iteration, plot_gap_vs_rings

    ax = plot_gap_vs_rings(cert300)
    assert len(ax.lines) == 4 + 4 + 1  # curves, scaled levels, legend proxy
    np.testing.assert_allclose(ax.lines[0].get_xdata(), [1, 2, 3])
    ax2 = plot_gap_vs_iteration(cert300.to_json())
    assert len(ax2.lines[0].get_ydata()) == cert300.iterations + 1
    ax2.figure.savefig(tmp_path / "gap.png")
    assert (tmp_path / "gap.png").stat().st_size > 1000


def with_dangling(a):
    """``a`` with one extra particle bonded by a single short contact (a dangling contact:
    a self-loop R = S of the polygon network, and a degree-one particle)."""
    q = int(np.argmin(((a.x - a.box / 2) ** 2).sum(axis=1)))
    x = np.vstack([a.x, a.x[q] + [0.03, 0.01]])
    return dataclasses.replace(
        a,
        x=x,
        r=np.r_[a.r, 0.01],
        contacts=np.vstack([a.contacts, [q, len(a.x)]]),
        shift=np.vstack([a.shift, [0, 0]]),
    )


def test_dangling_contact_self_loop():
    a = with_dangling(gb.random_network(120, 4.5, seed=9))
    primal, dual = _networks(a)
    assert (dual.tail == dual.head).sum() == 1
    for net in (primal, dual):
        np.testing.assert_allclose(
            block_operator(net).K.toarray(), net.operator.toarray(), atol=1e-13
        )
    an = gb.analyze(a)
    cb = certified_bounds(a, gap=1e-4)
    for name in NAMES:
        m, c = an.moduli[name], cb.moduli[name]
        assert c["certified_lower"] <= m.exact_strain <= c["certified_upper"]
        assert c["local_upper_k1"] == pytest.approx(m.local_upper, rel=RTOL)
        assert c["local_lower_k1"] == pytest.approx(m.local_lower, rel=RTOL)
        assert c["local_upper_k2"] >= m.exact_strain * (1 - RTOL)


def test_multi_edges_and_whole_network_neighbourhoods():
    # a 2x2 periodic square lattice bonds every pair of neighbours twice (two image shifts)
    net = particle_network(gb.square_lattice(2, 2))
    assert len(np.unique(np.sort(np.c_[net.tail, net.head], axis=1), axis=0)) < net.n_edges
    np.testing.assert_allclose(block_operator(net).K.toarray(), net.operator.toarray(), atol=1e-13)
    # on 30 particles four rings reach (nearly) every node: singular local systems
    a = gb.random_network(30, 4.5, seed=0)
    an = gb.analyze(a)
    cb = certified_bounds(a, gap=1e-6, rings=(2, 3, 4, 6))
    for name in NAMES:
        m, c = an.moduli[name], cb.moduli[name]
        assert c["certified_lower"] <= m.exact_strain <= c["certified_upper"]
        for k in (2, 3, 4, 6):
            assert m.exact_strain * (1 - RTOL) <= c[f"local_upper_k{k}"] <= m.uniform_strain
            assert m.uniform_stress <= c[f"local_lower_k{k}"] <= m.exact_stress * (1 + RTOL)


def test_rings_monotone_is_not_a_theorem():
    # Keeping only the centre value of each neighbourhood solve does not make k + 1 rings
    # at least as good as k: with strongly heterogeneous contact stiffnesses (lognormal kn,
    # sigma = 2) the two-ring upper bound on G_pure is worse than the paper's one-ring one.
    # Every ring field still bounds the exact moduli, and block CG still certifies them.
    a = gb.random_network(400, 4.0, seed=6)
    kn = np.exp(2.0 * np.random.default_rng(6).normal(size=a.n_contacts))
    an = gb.analyze(a, kn=kn, kt=0.5 * kn)
    cb = certified_bounds(a, gap=1e-3, kn=kn, kt=0.5 * kn, rings=(2, 3))
    m = cb.moduli["G_pure"]
    assert m["local_upper_k2"] > 1.05 * m["local_upper_k1"]
    assert cb.converged
    for name in NAMES:
        ex, c = an.moduli[name], cb.moduli[name]
        assert c["certified_lower"] <= ex.exact_strain <= c["certified_upper"]
        assert c["certified_stress_lower"] <= ex.exact_stress <= c["certified_stress_upper"]
        for k in (1, 2, 3):
            assert c[f"local_upper_k{k}"] >= ex.exact_strain * (1 - RTOL)
            assert c[f"local_lower_k{k}"] <= ex.exact_stress * (1 + RTOL)
        # the optimal scaling is guaranteed to help, and here it helps a lot
        assert c["local_upper_scaled"] <= c["local_upper_k1"]


def test_rings_monotone_observed_with_uniform_stiffness(cert300):
    # observed (not guaranteed, see above) on networks of equal contact stiffnesses
    for name in NAMES:
        m = cert300.moduli[name]
        assert m["local_upper_k3"] <= m["local_upper_k2"] <= m["local_upper_k1"]
        assert m["local_lower_k3"] >= m["local_lower_k2"] >= m["local_lower_k1"]


def test_summary_table_lists_every_loading(cert300):
    text = cert300.summary()
    lines = text.splitlines()
    assert "converged" in lines[0] and len(lines) == 2 + 4
    for name, line in zip(NAMES, lines[2:], strict=True):
        assert line.split()[0] == name
        assert float(line.split()[1]) == pytest.approx(cert300.moduli[name]["certified_lower"])


def test_infinite_gap_stops_at_the_local_fields(net300):
    a, an = net300
    cb = certified_bounds(a, gap=float("inf"), rings=())
    assert cb.iterations == 0 and cb.converged
    assert cb.moduli["K"]["certified_upper"] == pytest.approx(an.moduli["K"].local_upper, rel=RTOL)
    d = cb.to_json()
    assert d["gap_target"] is None
    json.dumps(d, allow_nan=False)


def test_iteration_zero_is_the_paper_local_field(cert300):
    h0 = cert300.history[0]
    for name in NAMES:
        m = cert300.moduli[name]
        assert h0[name]["upper"] == pytest.approx(m["local_upper_k1"], rel=1e-12)
        # strain-controlled lower bound from the same dual field: e.inv(D).e/4 >= 1/(e.D.e)
        # (Cauchy-Schwarz with e.e = 2), the paper's stress-controlled local_lower
        assert h0[name]["lower"] >= m["local_lower_k1"] * (1 - 1e-12)


def test_directional_kind_is_checked(cert300):
    with pytest.raises(ValueError, match="kind"):
        cert300.tensor_bounds.directional(0.0, kind="shear")


def test_exhausted_only_when_the_search_space_is_spent(cert300):
    assert cert300.diagnostics["exhausted"] == {"upper": False, "lower": False}
    # triangular lattice: b = 0 on the particle side (nothing to search), not on the dual
    cb = certified_bounds(gb.triangular_lattice(4, 4), gap=1e-9, rings=())
    assert cb.iterations >= 1
    assert cb.diagnostics["exhausted"]["upper"]
