"""Block multigrid and block PCG (granbounds.network.multigrid) against direct solves."""

import numpy as np
import pytest
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from granbounds.core.lattice import random_network_3d
from granbounds.network.form import block_energy
from granbounds.network.multigrid import BlockAMG, block_pcg
from granbounds.network.statics import EquilibriumProjector, complementary_energy_tensor


def laplacian(n=3000, seed=0):
    a = random_network_3d(n, 8.0, seed=seed).without_rattlers()[0]
    kn, _ = a.contact_stiffness()
    t, h = a.contacts[:, 0], a.contacts[:, 1]
    w = kn * (1.0 + np.random.default_rng(seed).random(len(t)))  # uneven weights
    m = a.n_particles
    A = sp.coo_matrix((np.r_[-w, -w], (np.r_[t, h], np.r_[h, t])), shape=(m, m)).tocsr()
    return A + sp.diags(-np.asarray(A.sum(axis=1)).ravel()), a


def test_vcycle_is_symmetric_positive_on_zero_mean_vectors():
    A, _ = laplacian()
    amg = BlockAMG(A)
    assert amg.n_levels >= 2
    rng = np.random.default_rng(1)
    X = rng.standard_normal((A.shape[0], 4))
    X -= X.mean(axis=0)
    MX = amg.vcycle(X)
    G = X.T @ MX
    np.testing.assert_allclose(G, G.T, rtol=0, atol=1e-12 * np.abs(G).max())
    assert np.linalg.eigvalsh(0.5 * (G + G.T)).min() > 0


@pytest.mark.parametrize("rtol", [1e-6, 1e-10])
def test_block_pcg_matches_a_direct_solve(rtol):
    A, _ = laplacian()
    n = A.shape[0]
    rng = np.random.default_rng(2)
    B = rng.standard_normal((n, 5))
    B -= B.mean(axis=0)
    X, info = block_pcg(A, B, BlockAMG(A).vcycle, rtol=rtol)
    assert info["residual"] <= rtol
    # reference: pin node 0, solve, shift to zero mean
    ref = np.zeros_like(B)
    ref[1:] = spla.splu(A[1:, 1:].tocsc()).solve(B[1:])
    ref -= ref.mean(axis=0)
    err = np.linalg.norm(X - ref, axis=0) / np.linalg.norm(ref, axis=0)
    assert err.max() < 1e4 * rtol  # condition of the Laplacian on these sizes < 1e4
    assert np.abs(X.mean(axis=0)).max() < 1e-12 * np.abs(X).max()


def test_amg_projection_is_close_to_the_exact_one_and_equilibrated():
    _, a = laplacian(2000, seed=3)
    kn, _ = a.contact_stiffness()
    args = (a.n_particles, a.contacts[:, 0], a.contacts[:, 1], a.branch_vectors, a.volume)
    exact = EquilibriumProjector(*args, weights=kn, solver="superlu")
    amg = EquilibriumProjector(*args, weights=kn, solver="amg", amg_rtol=1e-10)
    assert amg.method == "amg"
    assert amg.residual_particular < 1e-12
    np.testing.assert_allclose(
        amg.particular, exact.particular, rtol=0, atol=1e-7 * np.abs(exact.particular).max()
    )
    f = np.random.default_rng(4).standard_normal((3, a.n_contacts, 3))
    p = amg.self_equilibrated_part(f)
    assert amg.residual(p) < 1e-12


def test_block_energy_equals_the_contact_sum():
    rng = np.random.default_rng(5)
    M, d = 50, 3
    C = rng.standard_normal((M, d, d))
    C = C @ C.transpose(0, 2, 1)
    F, G = rng.standard_normal((4, M, d)), rng.standard_normal((2, M, d))
    ref = np.array([[sum(F[i, c] @ C[c] @ G[j, c] for c in range(M)) for j in range(2)]
                    for i in range(4)])  # fmt: skip
    np.testing.assert_allclose(block_energy(F, C, G), ref, rtol=1e-12)
    T = complementary_energy_tensor(F, C, 2.0)
    ref_ff = np.array([[sum(F[i, c] @ C[c] @ F[j, c] for c in range(M)) for j in range(4)]
                       for i in range(4)]) / 2.0  # fmt: skip
    np.testing.assert_allclose(T, ref_ff, rtol=1e-12)
