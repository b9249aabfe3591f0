"""Certified bounds for rotating spheres in 3D: block CG on (u, omega), projected wrenches."""

import numpy as np
import pytest

from granbounds.analysis.bounds import CertificationError, certified_bounds_rotating_3d
from granbounds.analysis.rotation import analyze_rotating_3d
from granbounds.core.lattice import cubic_lattice, random_network_3d

GAP = 1e-3


@pytest.fixture(scope="module")
def network():
    a = random_network_3d(1000, 7.0, seed=3)
    kn, _ = a.contact_stiffness()
    return a, float(np.mean(kn)) * float(np.mean(a.r)) ** 2


@pytest.fixture(scope="module", params=[1e-2, 1.0, 1e2, np.inf])
def case(request, network):
    a, unit = network
    k_omega = request.param * unit
    exact = analyze_rotating_3d(a, k_omega)
    return exact, certified_bounds_rotating_3d(a, k_omega, gap=GAP)


def test_certified_interval_contains_exact(case):
    exact, cert = case
    assert cert.converged
    for name, m in cert.moduli.items():
        e = exact.moduli[name]
        tol = 1e-12 * e.exact_strain
        assert m["certified_lower"] - tol <= e.exact_strain <= m["certified_upper"] + tol
        assert m["certified_stress_lower"] - tol <= e.exact_stress
        assert e.exact_stress <= m["certified_stress_upper"] + tol
        # the certified bracket is tighter than the paper's local bounds
        assert m["certified_lower"] >= e.local_lower * (1 - 1e-12)
        assert m["certified_upper"] <= e.local_upper * (1 + 1e-12)
    for name in ("K", "G"):
        assert cert.moduli[name]["gap"] <= GAP


def test_equilibrium_residuals(case):
    _, cert = case
    d = cert.diagnostics
    if d["k_omega"] == "inf":  # forces of the non-rotating run, free couples
        assert d["equilibrium_residual"] < 1e-12
    else:
        assert d["force_residual"] < 1e-12 and d["moment_residual"] < 1e-12


def test_loewner_tensor_bounds(case):
    exact, cert = case
    tb = cert.tensor_bounds
    C = exact.stiffness_tensor  # annihilates the antisymmetric strains
    s = np.abs(C).max()
    assert np.linalg.eigvalsh(tb.C_upper - C).min() >= -1e-10 * s
    assert np.linalg.eigvalsh(C - tb.C_lower).min() >= -1e-10 * s
    # a rigid rotation of the cell costs nothing on both sides
    w = np.array([0, 1, 0, -1, 0, 0, 0, 0, 0], float)
    assert np.abs(tb.C_upper @ w).max() < 1e-10 * s
    assert np.abs(tb.C_lower @ w).max() < 1e-10 * s


def test_history_upper_decreases(case):
    _, cert = case
    uppers = [h["G"]["upper"] for h in cert.history]
    assert all(b <= a * (1 + 1e-12) for a, b in zip(uppers[:-1], uppers[1:], strict=True))


def test_simple_cubic_bulk_modulus_closed_form():
    # simple cubic, unit spacing, R = 1/2: isotropic strain is affine and the axial
    # forces balance, so K = kn / 3 (three bonds a particle, V = 1) on both certified sides
    a = cubic_lattice(3, kt=0.5)
    cert = certified_bounds_rotating_3d(a, 2.0, gap=1e-6)
    m = cert.moduli["K"]
    assert m["certified_lower"] == pytest.approx(1 / 3, rel=1e-12)
    assert m["certified_upper"] == pytest.approx(1 / 3, rel=1e-12)


def test_refusals():
    a = random_network_3d(216, 7.0, seed=4)
    with pytest.raises(CertificationError, match="k_omega = 0"):
        certified_bounds_rotating_3d(a, 0.0)
    with pytest.raises(CertificationError, match="k_omega must be > 0"):
        certified_bounds_rotating_3d(a, -1.0)
    with pytest.raises(CertificationError, match="kt = 0"):
        certified_bounds_rotating_3d(a, 1.0, kt=0.0)
    with pytest.raises(CertificationError, match="unknown loading"):
        certified_bounds_rotating_3d(a, 1.0, converge_on=("nope",))
