"""Algebraic multigrid V-cycles on blocks of right-hand sides, and block conjugate gradients.

The smoothed-aggregation hierarchy comes from pyamg (Vanek, Mandel & Brezina, Computing 56,
1996); what pyamg's own cycle does one vector at a time is done here on an ``(n, k)`` block,
so that one sparse product serves all ``k`` columns (27 for the nine unit loadings of a 3D
projection, three components each).  The smoother is damped Jacobi, the same number of sweeps
before and after the coarse correction, so the cycle is a symmetric positive (semi-)definite
preconditioner and conjugate gradients may use it.  The coarsest level is solved by a dense
pseudo-inverse, which also serves the singular operators met here (connected graph
Laplacians, whose null space is the constants: the right-hand sides must then sum to zero,
which the force imbalance of any contact force field does, and the iterates are kept at zero
mean).
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from ..errors import SolverError

#: Damped-Jacobi sweeps before (and after) each coarse correction.
SWEEPS = 2

#: Coarsest level solved densely.
MAX_COARSE = 400


def _spectral_radius(A, inv_diag, iterations=15, seed=0):
    """Upper estimate of the largest eigenvalue of ``D^-1 A`` (power iteration, +5%)."""
    x = np.random.default_rng(seed).standard_normal(A.shape[0])
    lam = 1.0
    for _ in range(iterations):
        y = inv_diag * (A @ x)
        lam = float(np.linalg.norm(y) / max(np.linalg.norm(x), 1e-300))
        x = y / max(np.linalg.norm(y), 1e-300)
    return 1.05 * lam


class BlockAMG:
    """Smoothed-aggregation hierarchy of a symmetric positive (semi-)definite matrix.

    Parameters
    ----------
    A : (n, n) sparse matrix
    near_null : (n, m) array, optional
        Near-null space for the aggregation (default: the constants, right for a graph
        Laplacian).
    singular : bool
        ``A`` has exactly the constants as null space (a connected graph Laplacian):
        residuals are projected onto zero-mean vectors.

    Attributes
    ----------
    n_levels : int
    operator_complexity : float
        Non-zeros of all levels over those of ``A``.
    """

    def __init__(self, A, near_null=None, singular=True):
        import pyamg

        A = sp.csr_matrix(A, dtype=float)
        n = A.shape[0]
        if near_null is None:
            near_null = np.ones((n, 1))
        ml = pyamg.smoothed_aggregation_solver(
            A, B=near_null, symmetry="hermitian", max_coarse=MAX_COARSE, keep=False
        )
        self.singular = bool(singular)
        self.levels = []
        for level in ml.levels[:-1]:
            Al = level.A.tocsr()
            diag = Al.diagonal()
            if not (diag > 0).all():
                raise SolverError("multigrid: a level has a non-positive diagonal entry")
            inv = 1.0 / diag
            omega = 4.0 / (3.0 * _spectral_radius(Al, inv))
            self.levels.append((Al, level.P.tocsr(), level.R.tocsr(), (omega * inv)[:, None]))
        coarse = ml.levels[-1].A.toarray()
        self.coarse = np.linalg.pinv(0.5 * (coarse + coarse.T), hermitian=True)
        self.n_levels = len(ml.levels)
        nnz = sum(lvl.A.nnz for lvl in ml.levels)
        self.operator_complexity = nnz / max(A.nnz, 1)

    def _cycle(self, i, B):
        if i == len(self.levels):
            return self.coarse @ B
        A, P, R, winv = self.levels[i]
        X = winv * B
        for _ in range(SWEEPS - 1):
            X += winv * (B - A @ X)
        X += P @ self._cycle(i + 1, R @ (B - A @ X))
        for _ in range(SWEEPS):
            X += winv * (B - A @ X)
        return X

    def vcycle(self, B):
        """One V-cycle from zero for every column of ``B`` (n, k): an approximate ``A^-1 B``."""
        B = np.asarray(B, float)
        if self.singular:
            B = B - B.mean(axis=0)
        X = self._cycle(0, B)
        if self.singular:
            X -= X.mean(axis=0)
        return X


def block_pcg(A, B, precondition, rtol=1e-10, max_iter=200, singular=True):
    """Conjugate gradients on ``A X = B`` for every column at once, preconditioned.

    Each column runs its own CG (its own step lengths); they share the sparse products.
    Columns stop updating once ``|r_j| <= rtol |b_j|``.

    Parameters
    ----------
    A : (n, n) sparse matrix, symmetric positive (semi-)definite
    B : (n, k) array
    precondition : callable
        ``(n, k) -> (n, k)``, symmetric positive definite (e.g. :meth:`BlockAMG.vcycle`).
    singular : bool
        ``A`` is a connected graph Laplacian: the right-hand sides are made to sum to zero
        and the solution has zero mean.

    Returns
    -------
    X : (n, k) array
    info : dict
        ``iterations`` and the largest relative residual ``residual``.
    """
    B = np.asarray(B, float)
    if singular:
        B = B - B.mean(axis=0)
    norm_b = np.linalg.norm(B, axis=0)
    target = rtol * np.where(norm_b > 0, norm_b, 1.0)
    X = np.zeros_like(B)
    R = B.copy()
    active = norm_b > 0
    Z = precondition(R)
    P = Z.copy()
    rz = np.einsum("ij,ij->j", R, Z)
    iterations = 0
    rel = np.zeros(B.shape[1])
    while iterations < max_iter:
        iterations += 1
        Q = A @ P
        pq = np.einsum("ij,ij->j", P, Q)
        alpha = np.where(active & (pq > 0), rz / np.where(pq > 0, pq, 1.0), 0.0)
        X += alpha * P
        R -= alpha * Q
        norm_r = np.linalg.norm(R, axis=0)
        rel = norm_r / np.where(norm_b > 0, norm_b, 1.0)
        active &= norm_r > target
        if not active.any():
            break
        Z = precondition(R)
        rz_new = np.einsum("ij,ij->j", R, Z)
        beta = np.where(active & (rz > 0), rz_new / np.where(rz > 0, rz, 1.0), 0.0)
        P = Z + beta * P
        rz = rz_new
    if singular:
        X -= X.mean(axis=0)
    return X, {"iterations": iterations, "residual": float(rel.max(initial=0.0))}
