"""Extreme stiffness ratios and floppy networks: split solve, pebble-game count, accuracy.

Reference values come from independent routes: dense eigenvalues for floppy-mode counts,
Cholesky solves at moderate ratios (where they are accurate) extrapolated to the limit, and
the duality identity between the two networks.
"""

import numpy as np
import pytest

from granbounds.analysis.moduli import analyze, particle_network, polygon_network
from granbounds.core.lattice import square_lattice, triangular_lattice
from granbounds.errors import FloppyNetworkError, SolverError
from granbounds.network.exact import exact_fluctuations
from granbounds.network.form import UNIT_LOADINGS
from granbounds.network.rigidity import network_floppy_lower_bound
from granbounds.network.springs import accurate_duals
from granbounds.network.weak import (
    energy_and_flux,
    exact_fluctuations_split,
    stiff_part_floppy,
)
from granbounds.planar.faces import polygons
from granbounds.planar.packing import generate_packing


@pytest.fixture(scope="module")
def hypostatic():
    """A packing below the isostatic coordination number: floppy at kt = 0."""
    return generate_packing(300, 3.0, seed=3).without_rattlers()[0]


@pytest.fixture(scope="module")
def rigid45():
    """A packing above isostatic: rigid at kt = 0 (with states of self-stress)."""
    return generate_packing(300, 4.5, seed=1).without_rattlers()[0]


def _dense_zero_modes(network):
    K = network.operator.toarray()[2:, 2:]
    w = np.linalg.eigvalsh(K)
    return int((w < 1e-9 * np.abs(K).sum(axis=1).max()).sum())


def test_pebble_game_counts_the_floppy_modes_of_a_generic_packing(hypostatic):
    net = particle_network(hypostatic.with_stiffness(kt=0.0))
    assert network_floppy_lower_bound(net) == _dense_zero_modes(net) > 0


def test_pebble_game_is_a_lower_bound_on_lattices():
    # lattices are not generic: the square lattice's shear lines escape the count
    sq = particle_network(square_lattice(6, 5).with_stiffness(kt=0.0))
    tri = particle_network(triangular_lattice(6, 4).with_stiffness(kt=0.0))
    assert network_floppy_lower_bound(sq) == 0 < _dense_zero_modes(sq) == 9
    assert network_floppy_lower_bound(tri) == 0 == _dense_zero_modes(tri)


def test_rank_two_contacts_count_twice(hypostatic):
    # with kt > 0 every contact constrains both components: rigid (as the solve shows)
    net = particle_network(hypostatic)
    assert network_floppy_lower_bound(net) == 0 == _dense_zero_modes(net)


def test_kt_zero_refusal_counts_modes_without_eigensolver(hypostatic):
    with pytest.raises(FloppyNetworkError) as info:
        analyze(hypostatic, kt=0.0)
    net = particle_network(hypostatic.with_stiffness(kt=0.0))
    assert info.value.n_floppy == _dense_zero_modes(net)
    assert "at least" in str(info.value)


def test_square_lattice_at_kt_zero_still_refused_with_its_count():
    with pytest.raises(FloppyNetworkError) as info:
        analyze(square_lattice(6, 5), kt=0.0)
    assert info.value.n_floppy == 9


def test_split_solve_equals_cholesky_at_moderate_ratio(hypostatic, rigid45):
    for a in (hypostatic, rigid45):
        a = a.with_stiffness(kt=1e-3)
        kn, kt = a.contact_stiffness()
        faces = polygons(a)
        for net, cn, ct in (
            (particle_network(a), kn, kt),
            (polygon_network(a, faces), 1 / kn, 1 / kt),
        ):
            ref = exact_fluctuations(net, net.rhs(UNIT_LOADINGS))
            vals = net.edge_values(UNIT_LOADINGS, ref.w)
            E_ref, F_ref = energy_and_flux(
                vals, accurate_duals(vals, a.normals, cn, ct), net.vectors, net.area
            )
            sp = exact_fluctuations_split(net, UNIT_LOADINGS, a.normals, cn, ct)
            E, F = energy_and_flux(sp.values, sp.duals, net.vectors, net.area)
            np.testing.assert_allclose(E, E_ref, rtol=1e-9, atol=1e-12 * np.abs(E_ref).max())
            np.testing.assert_allclose(F, F_ref, rtol=1e-9, atol=1e-12 * np.abs(F_ref).max())


def test_accurate_duals_match_the_stored_matrices(rigid45):
    net = particle_network(rigid45)
    kn, kt = rigid45.contact_stiffness()
    vals = net.uniform_values(UNIT_LOADINGS)
    np.testing.assert_allclose(
        accurate_duals(vals, rigid45.normals, kn, kt), net.edge_duals(vals), atol=1e-14
    )


def _scaled(result, kt):
    return {
        name: np.array([m.exact_strain, m.exact_stress]) / kt for name, m in result.moduli.items()
    }


def test_vanishing_kt_on_a_network_rigid_only_through_kt(hypostatic):
    """Moduli / kt at kt -> 0: Cholesky at 1e-5 and 1e-6 extrapolated, against the split."""
    assert stiff_part_floppy(
        hypostatic.n_particles,
        hypostatic.contacts[:, 0],
        hypostatic.contacts[:, 1],
        hypostatic.normals,
        *hypostatic.contact_stiffness(),
    )
    r5, r6 = (analyze(hypostatic, kt=kt) for kt in (1e-5, 1e-6))
    assert r6.diagnostics["primal"]["solver"] != "split-superlu"
    s5, s6 = _scaled(r5, 1e-5), _scaled(r6, 1e-6)
    for kt in (1e-15, 1e-30):
        r = analyze(hypostatic, kt=kt)
        assert r.diagnostics["primal"]["solver"] == "split-superlu"
        assert r.diagnostics["duality_error"] < 1e-10
        assert r.diagnostics["weak_springs"]["rigid_only_through"] == "kt"
        assert r.diagnostics["bound_chain"]["tolerance"] < 2e-6
        got = _scaled(r, kt)
        for name in got:
            # the linear term in kt: M(kt)/kt = a + b kt, a from the two Cholesky points
            limit = s6[name] + (s6[name] - s5[name]) * 1e-6 / (1e-5 - 1e-6)
            np.testing.assert_allclose(got[name], limit, rtol=1e-5)
            assert r.diagnostics["accuracy"] < 1e-10


def test_vanishing_kt_on_a_rigid_network(rigid45):
    """Gamma 4.5: moduli tend to the central-force network's; duality holds or is replaced."""
    ref = analyze(rigid45, kt=1e-6)
    for kt in (1e-15, 1e-30):
        r = analyze(rigid45, kt=kt)
        assert r.diagnostics["bound_chain"]["holds"]
        assert r.diagnostics["bound_chain"]["tolerance"] < 2e-6
        assert "weak_springs" not in r.diagnostics
        for name in ("K", "G_pure", "G_simple"):
            m, m0 = r.moduli[name], ref.moduli[name]
            # kt contributes O(kt) relative: 1e-6 is the reference's own distance
            assert m.exact_strain == pytest.approx(m0.exact_strain, rel=1e-4)
            assert m.exact_stress == pytest.approx(m0.exact_stress, rel=1e-4)
            assert m.exact_stress <= m.exact_strain * (1 + 2e-6)


def test_inaccurate_primal_is_refused(monkeypatch, hypostatic):
    import granbounds.analysis.pipeline as pipeline

    monkeypatch.setattr(pipeline, "ACCURACY_LIMIT", 0.0)
    with pytest.raises(SolverError, match="accurate only to"):
        analyze(hypostatic, kt=0.5)


def test_bound_chain_check_can_fail_at_extreme_ratios(monkeypatch, hypostatic):
    """exact_stress raised 1e-5 above exact_strain is caught at kt = 1e-30 (tolerance was
    1e16 there)."""
    import granbounds.analysis.results as results
    from granbounds.errors import BoundChainError

    K = analyze(hypostatic, kt=1e-30).moduli["K"]
    factor = K.exact_strain / K.exact_stress * (1 + 1e-5)
    real = results.stress_value
    monkeypatch.setattr(results, "stress_value", lambda w, k, n: real(w, k, n) * factor)
    with pytest.raises(BoundChainError):
        analyze(hypostatic, kt=1e-30)


def test_cli_says_rigid_only_through_kt_and_the_accuracy(tmp_path, hypostatic, run_cli):
    path = tmp_path / "h.npz"
    hypostatic.save(path)
    code, out, err = run_cli("analyze", str(path), "--kt", "1e-15")
    assert code == 0, err
    assert "rigid only through kt" in out
    assert "exact moduli accurate to" in out
    assert "split-superlu" in out


def test_certified_gap_is_met_by_every_loading(rigid45):
    from granbounds.analysis.bounds import certified_bounds

    cert = certified_bounds(rigid45, gap=1e-4)
    assert cert.converged
    for name, m in cert.moduli.items():
        assert cert.diagnostics["target_met"][name] and m["gap"] <= 1e-4, name
    short = certified_bounds(rigid45, gap=1e-6, max_iter=2)
    assert not short.converged
    met = short.diagnostics["target_met"]
    assert not all(met.values())
    for name, m in short.moduli.items():
        assert met[name] == (m["gap"] <= 1e-6)
