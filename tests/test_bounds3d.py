"""Certified bounds on 3D assemblies: block CG above, projected CG forces below."""

import numpy as np
import pytest

from granbounds.analysis.bounds import CertificationError, certified_bounds
from granbounds.analysis.moduli import analyze_3d
from granbounds.core.lattice import fcc_lattice, random_network_3d


@pytest.fixture(scope="module")
def case():
    a = random_network_3d(1000, 7.0, seed=12)
    return a, analyze_3d(a, kt=0.2), certified_bounds(a, gap=1e-4, kt=0.2, rings=(2,))


def test_certified_interval_contains_exact(case):
    _, exact, cert = case
    assert cert.converged
    for name, m in cert.moduli.items():
        e = exact.moduli[name]
        tol = 1e-12 * e.exact_strain
        assert m["certified_lower"] - tol <= e.exact_strain <= m["certified_upper"] + tol
        assert m["certified_stress_lower"] - tol <= e.exact_stress
        assert e.exact_stress <= m["certified_stress_upper"] + tol
        assert m["gap"] <= 1e-4 or name not in ("K", "G")
    assert cert.diagnostics["equilibrium_residual"] < 1e-13


def test_local_bounds_match_analyze_and_improve_with_rings(case):
    _, exact, cert = case
    for name, m in cert.moduli.items():
        e = exact.moduli[name]
        assert m["local_upper_k1"] == pytest.approx(e.local_upper, rel=1e-10)
        assert m["local_lower_k1"] == pytest.approx(e.local_lower, rel=1e-10)
        assert e.exact_strain <= m["local_upper_k2"] <= m["local_upper_k1"] * (1 + 1e-12)
        assert m["local_lower_k1"] <= m["local_lower_k2"] * (1 + 1e-12)
        assert m["local_lower_k2"] <= e.exact_stress * (1 + 1e-12)
        assert e.exact_strain <= m["local_upper_scaled"] <= m["local_upper_k1"] * (1 + 1e-12)


def test_loewner_tensor_bounds(case):
    _, exact, cert = case
    tb = cert.tensor_bounds
    C = exact.stiffness_tensor
    s = np.abs(C).max()
    assert np.linalg.eigvalsh(tb.C_upper - C).min() >= -1e-10 * s
    assert np.linalg.eigvalsh(C - tb.C_lower).min() >= -1e-10 * s


def test_history_gap_shrinks(case):
    _, _, cert = case
    gaps = [h["G"]["gap"] for h in cert.history]
    assert gaps[-1] < gaps[0]
    uppers = [h["G"]["upper"] for h in cert.history]
    assert all(b <= a * (1 + 1e-12) for a, b in zip(uppers[:-1], uppers[1:], strict=True))


def test_lattice_is_certified_at_once():
    # uniform strain is exact on FCC, and so is the local adjustment: nothing to iterate
    cert = certified_bounds(fcc_lattice(2, kt=0.4), gap=1e-6, rings=())
    assert cert.converged and cert.iterations == 0


def test_kt_zero_refused_3d():
    with pytest.raises(CertificationError, match="kt = 0"):
        certified_bounds(fcc_lattice(2, kt=0.0))


def test_cg_projection_certifies_too(case):
    from granbounds.analysis.bounds import certified_bounds_3d

    a, exact, _ = case
    cert = certified_bounds_3d(a, gap=1e-4, kt=0.2, rings=(), projection_solver="cg")
    assert cert.converged and cert.diagnostics["projection_solver"] == "cg"
    assert cert.diagnostics["equilibrium_residual"] < 1e-13
    for name, m in cert.moduli.items():
        e = exact.moduli[name].exact_strain
        assert m["certified_lower"] <= e * (1 + 1e-12) and e <= m["certified_upper"] * (1 + 1e-12)
