"""Forces, Hessian, Newton and the force projection of granbounds.core.equilibrium."""

import numpy as np
import pytest

from granbounds.core import equilibrium as eq
from granbounds.core.contact_laws import Harmonic, Hertz


def cloud(dim, n=40, seed=0):
    """Overlapping particles in a periodic cell (not in equilibrium)."""
    rng = np.random.default_rng(seed)
    box = np.full(dim, 6.0 if dim == 2 else 4.0)
    x = rng.random((n, dim)) * box
    rad = 0.55 + 0.2 * rng.random(n)
    return x, box, rad


def forces(x, box, rad, pairs, law):
    t = eq.contact_terms(x, box, rad, *pairs, law)
    return eq.net_forces(len(x), t.p, t.q, t.normal, t.fn), t


@pytest.mark.parametrize("dim", [2, 3])
@pytest.mark.parametrize("law", [Harmonic(2.0), Hertz(3.0, 0.3)], ids=["harmonic", "hertz"])
def test_hessian_is_minus_the_force_jacobian(dim, law):
    x, box, rad = cloud(dim)
    pairs = eq.pair_candidates(x, box, rad, 0.5)
    f0, t0 = forces(x, box, rad, pairs, law)
    H = eq.hessian(len(x), t0).toarray()
    h = 1e-7
    jac = np.zeros_like(H)
    for k in range(x.size):
        dx = np.zeros(x.size)
        dx[k] = h
        up = forces(x + dx.reshape(x.shape), box, rad, pairs, law)[0]
        down = forces(x - dx.reshape(x.shape), box, rad, pairs, law)[0]
        jac[:, k] = (up - down).ravel() / (2 * h)
    np.testing.assert_allclose(H, -jac, atol=1e-6 * np.abs(H).max())
    np.testing.assert_allclose(H, H.T, atol=1e-14 * np.abs(H).max())
    # rigid translations cost nothing; the forces sum to zero (Newton's third law)
    for k in range(dim):
        shift = np.zeros(x.shape)
        shift[:, k] = 1.0
        assert np.abs(H @ shift.ravel()).max() < 1e-12 * np.abs(H).max()
    assert np.abs(f0.sum(axis=0)).max() < 1e-12 * np.abs(t0.fn).max()


def test_net_forces_are_the_pair_sums():
    x, box, rad = cloud(2, seed=3)
    pairs = eq.pair_candidates(x, box, rad, 0.0)
    f, t = forces(x, box, rad, pairs, Harmonic(1.0))
    expected = np.zeros_like(x)
    for c in range(len(t.p)):  # a loop, for reference
        expected[t.q[c]] += t.fn[c] * t.normal[c]
        expected[t.p[c]] -= t.fn[c] * t.normal[c]
    np.testing.assert_allclose(f, expected, atol=1e-14)
    assert np.all(t.overlap > 0)


@pytest.mark.parametrize("dim", [2, 3])
def test_newton_balances_a_jammed_state(dim):
    from granbounds.core.pressurised import generate_pressurised

    a = generate_pressurised(60, 1e-3 if dim == 2 else 1e-4, "harmonic", dim=dim, seed=4)
    law = Harmonic(1.0)
    rng = np.random.default_rng(1)
    # perturbed by a hundredth of the smallest overlap, so that no contact opens (where one
    # does, the harmonic stiffness jumps and Newton may cycle: the generator then goes back
    # to FIRE)
    overlap = law.state(a).overlap
    x = a.x + 1e-2 * overlap.min() * rng.standard_normal(a.x.shape)
    result = eq.newton(x, a.box, a.r, law)
    assert result.history[0] > 1e-6  # perturbed
    assert result.residual < 1e-11
    assert result.history[2] < 1e-11  # quadratic convergence
    mean_overlap = overlap.mean()
    # back to the same state, up to a rigid translation (one particle is pinned)
    moved = result.x - a.x
    moved -= a.box * np.round(moved / a.box)
    moved -= moved.mean(axis=0)
    assert np.abs(moved).max() < 1e-6 * mean_overlap


def test_projection_balances_and_changes_least():
    from granbounds.core.pressurised import generate_pressurised

    a = generate_pressurised(80, 1e-3, "harmonic", dim=2, seed=5)
    p, q = a.contacts.T
    rng = np.random.default_rng(0)
    noise = 1e-3 * a.fn.mean() * rng.standard_normal(a.n_contacts)
    fn, change = eq.project_forces(a.n_particles, p, q, a.normals, a.fn + noise)
    residual = eq.net_forces(a.n_particles, p, q, a.normals, fn)
    assert np.abs(residual).max() < 1e-14 * fn.mean()
    # the balanced a.fn is one admissible answer: the least change is no larger than the noise
    assert np.linalg.norm(fn - (a.fn + noise)) <= np.linalg.norm(noise) * (1 + 1e-9)
    # and it is -A^T y: orthogonal to every self-stress (A s = 0), a.fn among them
    dfn = fn - (a.fn + noise)
    assert abs(dfn @ a.fn) < 1e-9 * np.linalg.norm(dfn) * np.linalg.norm(a.fn)
    assert change == pytest.approx(np.abs(dfn).max() / np.mean(a.fn + noise), rel=1e-12)


def test_projection_of_a_balanced_state_is_a_round_off_change():
    from granbounds.core.pressurised import generate_pressurised

    a = generate_pressurised(60, 1e-3, "harmonic", dim=2, seed=2)
    p, q = a.contacts.T
    fn, change = eq.project_forces(a.n_particles, p, q, a.normals, a.fn)
    assert change < 1e-13
    residual = eq.net_forces(a.n_particles, p, q, a.normals, fn)
    assert np.abs(residual).max() < 1e-14 * fn.mean()
