"""The one network form (docs/theory/network.rst) against loop-based references: the operator,
its null space, the right-hand side, the local adjustment and the energy tensors."""

import numpy as np
import pytest
import reference as ref
from conftest import triangular_with_dangling

import granbounds as gb
from granbounds.analysis.moduli import particle_network, polygon_network
from granbounds.network.exact import exact_fluctuations
from granbounds.network.form import UNIT_LOADINGS, contact_matrices


def cases():
    return {
        "random40": gb.random_network(40, 4.0, seed=1, kn=1.7, kt=0.3),
        "random90": gb.random_network(90, 5.2, seed=2, kn=0.8, kt=0.8),
        "random60-per-contact": _per_contact(gb.random_network(60, 4.4, seed=3)),
        "tri+dangling": triangular_with_dangling(kt=0.4),
        "honeycomb": gb.honeycomb_lattice(3, 2, kt=0.2),
        "self-image": _self_image_bond(),
    }


def _per_contact(a):
    rng = np.random.default_rng(9)
    return a.with_stiffness(
        kn=rng.uniform(0.5, 2, a.n_contacts), kt=rng.uniform(0.1, 1, a.n_contacts)
    )


def _self_image_bond():
    # a 1 x 3 column of a square lattice: particle bonded to its own image along x
    return gb.square_lattice(1, 3, kt=0.3)


def networks(a):
    yield "particles", particle_network(a)
    yield "polygons", polygon_network(a, gb.polygons(a))


def reference_matrices(a, dual):
    kn, kt = a.contact_stiffness()
    out = []
    for c in range(a.n_contacts):
        n = a.normals[c]
        out.append(
            ref.contact_matrix(n, 1 / kn[c], 1 / kt[c])
            if dual
            else ref.contact_matrix(n, kn[c], kt[c])
        )
    return np.array(out)


CASES = list(cases())


@pytest.mark.parametrize("name", CASES)
def test_contact_matrices_match_reference(name):
    a = cases()[name]
    for dual, (_, net) in zip((False, True), networks(a), strict=False):
        np.testing.assert_allclose(
            net.matrices, reference_matrices(a, dual), rtol=1e-13, atol=1e-14
        )
    kn, kt = a.contact_stiffness()
    S = contact_matrices(a.normals, kn, kt)
    # S n = kn n, S t = kt t (eq. 5)
    np.testing.assert_allclose(
        np.einsum("cab,cb->ca", S, a.normals), kn[:, None] * a.normals, atol=1e-13
    )
    np.testing.assert_allclose(
        np.einsum("cab,cb->ca", S, a.tangents), kt[:, None] * a.tangents, atol=1e-13
    )


@pytest.mark.parametrize("name", CASES)
def test_operator_matches_loop_reference(name):
    a = cases()[name]
    for _, net in networks(a):
        K = net.operator.toarray()
        K_ref = ref.operator(net.n_nodes, net.tail, net.head, net.matrices)
        scale = np.abs(K_ref).max()
        assert np.abs(K - K_ref).max() <= 1e-12 * scale


@pytest.mark.parametrize("name", CASES)
def test_operator_symmetric_psd_with_translation_null_space(name):
    a = cases()[name]
    for _, net in networks(a):
        K = net.operator
        scale = abs(K).sum(axis=1).max()
        assert abs(K - K.T).max() <= 1e-14 * scale
        null = np.zeros((K.shape[0], 2))
        null[0::2, 0] = 1.0
        null[1::2, 1] = 1.0
        assert np.abs(K @ null).max() <= 1e-13 * scale
        w = np.linalg.eigvalsh(K.toarray())
        assert w.min() >= -1e-12 * scale
        # exactly two zero modes for a rigid network with kt > 0 (the translations)
        assert (w < 1e-9 * scale).sum() == 2


@pytest.mark.parametrize("name", CASES)
def test_rhs_matches_loop_reference(name):
    a = cases()[name]
    rng = np.random.default_rng(4)
    loadings = np.concatenate([UNIT_LOADINGS, rng.normal(size=(2, 2, 2))])
    for _, net in networks(a):
        b = net.rhs(loadings)
        assert b.shape == (2 * net.n_nodes, len(loadings))
        for k, A in enumerate(loadings):
            b_ref = ref.rhs(net.n_nodes, net.tail, net.head, net.vectors, net.matrices, A)
            # the sum may cancel (lattices): compare on the scale of one edge's term
            scale = np.abs(net.matrices).max() * np.abs(A).max() * np.abs(net.vectors).max()
            np.testing.assert_allclose(b[:, k], b_ref, rtol=0, atol=1e-12 * scale)


@pytest.mark.parametrize("name", CASES)
def test_local_adjustment_matches_per_node_solves(name):
    a = cases()[name]
    rng = np.random.default_rng(5)
    loadings = np.concatenate([UNIT_LOADINGS, rng.normal(size=(1, 2, 2))])
    for _, net in networks(a):
        w = net.local_adjustment(net.rhs(loadings))
        for k, A in enumerate(loadings):
            w_ref = ref.local_adjustment(
                net.n_nodes, net.tail, net.head, net.vectors, net.matrices, A
            )
            scale = np.abs(A).max() * np.abs(net.vectors).max()
            np.testing.assert_allclose(w[k], w_ref, rtol=0, atol=1e-12 * scale)


@pytest.mark.parametrize("name", CASES)
def test_local_adjustment_minimises_each_node(name):
    # moving one node away from its local-adjustment value cannot lower the energy of the
    # field with only that node adjusted (a second, independent check of eqs. 21, 24)
    a = cases()[name]
    rng = np.random.default_rng(6)
    A = rng.normal(size=(2, 2))
    for _, net in networks(a):
        w = net.local_adjustment(net.rhs(A[None]))[0]
        for node in rng.choice(net.n_nodes, size=min(5, net.n_nodes), replace=False):
            only = np.zeros_like(w)
            only[node] = w[node]
            e0 = ref.energy(net.tail, net.head, net.vectors, net.matrices, A, only)
            for _ in range(3):
                moved = only.copy()
                moved[node] += rng.normal(scale=0.1, size=2)
                assert ref.energy(
                    net.tail, net.head, net.vectors, net.matrices, A, moved
                ) >= e0 * (1 - 1e-12)


@pytest.mark.parametrize("name", CASES)
def test_energy_tensor_is_twice_the_energy(name):
    a = cases()[name]
    rng = np.random.default_rng(7)
    for _, net in networks(a):
        w = rng.normal(size=(4, net.n_nodes, 2))
        values = net.edge_values(UNIT_LOADINGS, w)
        T = net.energy_tensor(values)
        assert np.allclose(T, T.T, rtol=1e-12, atol=0)
        e = rng.normal(size=4)
        # the field of loading e is the combination sum_i e_i (B_i, w_i)
        A = e.reshape(2, 2)
        wc = np.einsum("i,inx->nx", e, w)
        W = ref.energy(net.tail, net.head, net.vectors, net.matrices, A, wc)
        assert e @ T @ e == pytest.approx(2 * W / net.area, rel=1e-11)


@pytest.mark.parametrize("name", CASES)
def test_exact_solution_minimises_and_balances(name):
    a = cases()[name]
    for _, net in networks(a):
        b = net.rhs(UNIT_LOADINGS)
        sol = exact_fluctuations(net, b, method="superlu")
        K = net.operator
        x = sol.w.reshape(4, -1).T
        r = K @ x - b
        edge = np.abs(net.matrices).max() * np.abs(net.vectors).max()  # b may cancel
        assert np.abs(r).max() <= 1e-10 * (abs(K).sum(axis=1).max() * np.abs(x).max() + edge)
        # the exact energy is below the local adjustment and the uniform energies
        vals = net.edge_values(UNIT_LOADINGS, sol.w)
        local = net.edge_values(UNIT_LOADINGS, net.local_adjustment(b))
        uni = net.uniform_values(UNIT_LOADINGS)
        for T_hi in (net.energy_tensor(local), net.energy_tensor(uni)):
            gap = np.linalg.eigvalsh(T_hi - net.energy_tensor(vals))
            assert gap.min() >= -1e-10 * np.abs(T_hi).max()


def test_solver_back_ends_agree():
    a = gb.random_network(150, 4.6, seed=8)
    net = particle_network(a)
    b = net.rhs(UNIT_LOADINGS)
    base = exact_fluctuations(net, b, method="superlu").w
    for method in ("cholespy", "amg"):
        w = exact_fluctuations(net, b, method=method).w
        # fluctuations pinned at node 0 in every back end
        np.testing.assert_allclose(w, base, rtol=0, atol=1e-8 * np.abs(base).max())


def test_network_of_self_loops_only():
    # one particle bonded to its own images along x and y (square_lattice(1, 1))
    a = gb.square_lattice(1, 1)
    assert (a.contacts[:, 0] == a.contacts[:, 1]).all()
    net = particle_network(a)
    assert net.diagonal_blocks.dtype == np.float64
    assert (net.diagonal_blocks == 0).all()
    w = net.local_adjustment(net.rhs(UNIT_LOADINGS))
    assert (w == 0).all()


def test_every_available_back_end_gives_the_same_moduli():
    from granbounds.network.solve import available_methods

    a = gb.random_network(200, 4.3, seed=13, kt=0.2)
    base = gb.analyze(a, solver="superlu")
    for method in available_methods():
        an = gb.analyze(a, solver=method)
        for name in base.moduli:
            for est in ("exact_strain", "exact_stress"):
                x, y = getattr(an.moduli[name], est), getattr(base.moduli[name], est)
                assert abs(x - y) <= 1e-9 * abs(y), (method, name, est)


def _missing_back_end():
    from granbounds.network.solve import METHODS, available_methods

    missing = [m for m in METHODS if m != "auto" and m not in available_methods()]
    return missing[0] if missing else None


@pytest.mark.skipif(_missing_back_end() is None, reason="every solver back end is installed")
def test_missing_back_end_is_a_solver_error():
    from granbounds.errors import SolverError

    with pytest.raises(SolverError, match=_missing_back_end()):
        gb.analyze(gb.square_lattice(4, 4), solver=_missing_back_end())
