"""Sparse symmetric positive-definite solves: factor once, solve every loading.

Back ends, tried in this order by ``method="auto"``:

``cholmod``
    CHOLMOD through scikit-sparse (optional extra ``granbounds[cholmod]``, needs the system
    SuiteSparse), with the node-level AMD ordering below.
``cvxopt``
    CHOLMOD as shipped in the cvxopt wheel (with OpenBLAS; a required dependency), given a
    fill-reducing ordering computed by AMD on the *node* graph (one node per 2x2 block) and
    expanded to both components.  CHOLMOD's default strategy (AMD, then METIS or other
    orderings if the fill looks high) costs more than the factorisation itself on these
    planar networks; the node ordering is 4x smaller and keeps each node's two unknowns
    together in the supernodes.
``cholespy``
    CHOLMOD as shipped in the cholespy wheel, with its default ordering strategy (which
    cannot be changed from Python); kept as a back end, slower here (benchmarks/).
``superlu``
    scipy's SuperLU (always there; the baseline of the benchmarks).
``amg``
    Conjugate gradients preconditioned by smoothed-aggregation AMG (pyamg) with the rigid
    translations as near-null space: no factor, for networks whose factor does not fit.
"""

from __future__ import annotations

import time

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from ..errors import SolverError

METHODS = ("auto", "cholmod", "cvxopt", "cholespy", "superlu", "amg")


def _have(module):
    try:
        __import__(module)
    except ImportError:
        return False
    return True


#: Fill-reducing orderings of :func:`node_ordering`.
ORDERINGS = ("amd", "metis")


def node_ordering(A, block=2, ordering="amd"):
    """Fill-reducing ordering of a matrix with ``block x block`` node blocks.

    AMD (cvxopt's) or METIS nested dissection (pymetis; far less fill on 3D networks, whose
    graphs have no small separators for AMD to find) on the graph of the nodes, expanded so
    that each node's unknowns stay consecutive.  Returns an int array ``p`` with
    ``A[p][:, p]`` the reordered matrix.  ``"metis"`` falls back to AMD if pymetis is not
    installed.
    """
    import cvxopt
    import cvxopt.amd

    if A.shape[0] % block:
        block = 1  # not a whole number of nodes: order the unknowns themselves
    n_nodes = A.shape[0] // block
    coo = A.tocoo()
    keep = coo.row // block >= coo.col // block
    low = (
        sp.coo_matrix(
            (np.ones(int(keep.sum())), (coo.row[keep] // block, coo.col[keep] // block)),
            shape=(n_nodes, n_nodes),
        )
        .tocsr()
        .tocoo()
    )  # duplicates summed: one entry per node pair
    if ordering == "metis" and n_nodes > 1 and _have("pymetis"):
        import pymetis

        # the full symmetric node graph without its diagonal
        off = low.row != low.col
        r, c = low.row[off], low.col[off]
        graph = sp.coo_matrix(
            (np.ones(2 * len(r)), (np.r_[r, c], np.r_[c, r])), shape=(n_nodes, n_nodes)
        ).tocsr()
        perm, _ = pymetis.nested_dissection(pymetis.CSRAdjacency(graph.indptr, graph.indices))
        nodes = np.asarray(perm, dtype=np.int64)
        return (block * nodes[:, None] + np.arange(block)).ravel()
    g = cvxopt.spmatrix(1.0, low.row.astype(int), low.col.astype(int), (n_nodes, n_nodes))
    nodes = np.asarray(cvxopt.amd.order(g, uplo="L"), dtype=np.int64).ravel()
    return (block * nodes[:, None] + np.arange(block)).ravel()


#: factorising back ends -> the module each needs, in the order ``auto`` prefers them
_FACTOR_MODULES = {
    "cholmod": "sksparse.cholmod",
    "cvxopt": "cvxopt.cholmod",
    "cholespy": "cholespy",
}


def available_methods():
    """Back ends importable here, in the order ``auto`` prefers them."""
    return [m for m, module in _FACTOR_MODULES.items() if _have(module)] + ["superlu", "amg"]


def resolve_method(method):
    """The back end ``method`` stands for; SolverError if it is not installed."""
    if method not in METHODS:
        raise SolverError(f"unknown solver {method!r}; choose from {', '.join(METHODS)}")
    if method == "auto":
        # the first importable one; importing the others would only slow the start
        return next((m for m, module in _FACTOR_MODULES.items() if _have(module)), "superlu")
    if method in _FACTOR_MODULES and not _have(_FACTOR_MODULES[method]):
        hint = {
            "cholmod": "apt-get install libsuitesparse-dev; pip install 'granbounds[cholmod]'",
            "cvxopt": "pip install cvxopt",
            "cholespy": "pip install cholespy",
        }.get(method, "")
        raise SolverError(f"solver back end '{method}' is not installed ({hint})")
    return method


class _Counter:
    def __init__(self):
        self.n = 0

    def __call__(self, _xk):
        self.n += 1


class Factor:
    """A factorised SPD matrix ``A`` (n x n): ``solve(B)`` for B of shape (n,) or (n, k).

    Attributes
    ----------
    method : str
        The back end used.
    ordering : str
        Fill-reducing ordering of the ``cvxopt`` back end (:func:`node_ordering`).
    seconds : float
        Time spent factorising (or setting up the preconditioner).
    """

    #: CG iterations per right-hand side before the AMG back end gives up on a matrix.
    AMG_MAX_ITERATIONS = 300

    def __init__(self, A, method="auto", rtol=1e-12, block=2, ordering="amd"):
        A = sp.csr_matrix(A)
        self.block = block
        self.fallback = None
        if method not in METHODS:
            raise ValueError(f"unknown solver {method!r}; choose from {', '.join(METHODS)}")
        method = resolve_method(method)
        self.method = method
        self.n = A.shape[0]
        self.A = A
        self.rtol = rtol
        self.iterations = []
        t0 = time.perf_counter()
        try:
            if method == "cholmod":
                from sksparse.cholmod import CholmodNotPositiveDefiniteError, cholesky

                try:
                    self._f = cholesky(A.tocsc(), ordering_method="amd")
                except CholmodNotPositiveDefiniteError as exc:
                    raise SolverError(f"matrix is not positive definite ({exc})") from None
            elif method == "cvxopt":
                import cvxopt
                import cvxopt.cholmod as cholmod

                p = node_ordering(A, block, ordering)
                low = sp.tril(A, format="coo")
                M = cvxopt.spmatrix(
                    low.data, low.row.astype(int), low.col.astype(int), (self.n, self.n)
                )
                saved = dict(cholmod.options)
                cholmod.options["nmethods"] = 1  # use the ordering given, nothing else
                try:
                    self._f = cholmod.symbolic(M, p=cvxopt.matrix(p.astype(int)), uplo="L")
                    cholmod.numeric(M, self._f)
                except ArithmeticError as exc:
                    raise SolverError(f"matrix is not positive definite ({exc})") from None
                finally:
                    cholmod.options.clear()
                    cholmod.options.update(saved)
            elif method == "cholespy":
                from cholespy import CholeskySolverD, MatrixType

                low = sp.tril(A, format="csr")
                try:
                    self._f = CholeskySolverD(
                        self.n,
                        low.indptr.astype(np.int32),
                        low.indices.astype(np.int32),
                        low.data.astype(np.float64),
                        MatrixType.CSR,
                    )
                except ValueError as exc:
                    raise SolverError(f"matrix is not positive definite ({exc})") from None
            elif method == "superlu":
                try:
                    self._f = spla.splu(A.tocsc())
                except RuntimeError as exc:
                    raise SolverError(f"matrix is singular ({exc})") from None
            else:
                import pyamg

                # the rigid translations (one per component of a node) as near-null space;
                # two if the unknowns are not whole nodes (condensed rotating networks)
                modes = block if self.n % block == 0 else 2
                B = np.zeros((self.n, modes))
                for comp in range(modes):
                    B[comp::modes, comp] = 1.0
                self._f = pyamg.smoothed_aggregation_solver(
                    A,
                    B=B,
                    symmetry="symmetric",
                    strength="symmetric",
                    max_coarse=500,
                    # not pinv: its dense SVD takes minutes where aggregation stalls
                    coarse_solver="splu",
                )
                self._M = self._f.aspreconditioner(cycle="V")
        except SolverError:
            raise
        self.seconds = time.perf_counter() - t0

    def _fall_back_to_direct(self):
        direct = [m for m in available_methods() if m != "amg"][0]
        self._direct = Factor(self.A, method=direct, block=self.block)
        self.fallback = (
            f"AMG-preconditioned CG did not converge in {self.AMG_MAX_ITERATIONS} "
            f"iterations (near-singular matrix): solved by {direct} instead"
        )

    def direct(self):
        """A direct factor of the same matrix (self if already direct)."""
        if self.method != "amg":
            return self
        if self.fallback is None:
            self._fall_back_to_direct()
        return self._direct

    def near_singular(self, rtol=1e-11):
        """True if a pivot of the factor is zero to round-off (relative to its matrix row).

        A Cholesky factor of a singular PSD matrix often completes with pivots of order
        ``eps``; this tells such a factor from a regular one.  Only cvxopt's CHOLMOD exposes
        its pivots here; other back ends report False (their factorisation fails instead).
        """
        if self.method == "cvxopt":
            import cvxopt.cholmod as cholmod

            piv = np.array(cholmod.diag(self._f)).ravel() ** 2
        else:
            return False
        diag = np.abs(self.A.diagonal())
        scale = float(diag.max()) if diag.size else 1.0
        return bool((piv <= rtol * scale).any())

    def solve(self, b):
        b = np.asarray(b, dtype=np.float64)
        single = b.ndim == 1
        B = b[:, None] if single else b
        if self.method == "cholmod":
            X = self._f(B)
        elif self.method == "cvxopt":
            import cvxopt
            import cvxopt.cholmod as cholmod

            Y = cvxopt.matrix(np.asfortranarray(B))
            cholmod.solve(self._f, Y)
            X = np.array(Y)
        elif self.method == "cholespy":
            B = np.ascontiguousarray(B)
            X = np.zeros_like(B)
            self._f.solve(B, X)
        elif self.method == "superlu":
            X = self._f.solve(B)
        elif self.fallback is not None:
            X = self._direct.solve(B)
        else:
            X = np.empty_like(B)
            for k in range(B.shape[1]):
                counter = _Counter()
                x, info = spla.cg(
                    self.A,
                    B[:, k],
                    rtol=self.rtol,
                    atol=0.0,
                    M=self._M,
                    maxiter=self.AMG_MAX_ITERATIONS,
                    callback=counter,
                )
                self.iterations.append(counter.n)
                if info != 0:
                    # a near-singular matrix (free rotations at k_omega = 0, a weak mode):
                    # CG would crawl for ever, so factorise once and say so
                    self._fall_back_to_direct()
                    return self.solve(b)
                X[:, k] = x
        X = np.asarray(X)
        return X[:, 0] if single else X


#: largest matrix whose zero modes are counted densely when Lanczos does not converge
DENSE_ZERO_MODES_MAX = 4000


def count_zero_modes(A, max_modes=256, block=2):
    """Number of eigenvalues of the SPSD matrix ``A`` that are zero to round-off.

    Shift-invert Lanczos about a small negative shift finds the smallest eigenvalues; the
    search widens until a non-zero eigenvalue is seen or ``max_modes`` is reached.

    Returns
    -------
    n_zero : int
    at_least : bool
        True when every eigenvalue found was zero (the count is a lower bound).
    """
    A = sp.csr_matrix(A)
    n = A.shape[0]
    scale = float(abs(A).sum(axis=1).max())
    if n <= 400:
        w = np.linalg.eigvalsh(A.toarray())
        return int((w < 1e-9 * scale).sum()), False
    shift = 1e-8 * scale
    shifted = Factor(A + shift * sp.identity(n, format="csr"), method="auto", block=block)
    op = spla.LinearOperator((n, n), matvec=shifted.solve, dtype=np.float64)
    # a fixed start vector: the same count on every run (SciPy draws a new random one per
    # call otherwise).  The eigenvalues need only be on the right side of 1e-9 scale: tol
    # 1e-10 on the Ritz values 1/(lambda + shift); at tol 0 a many-fold zero eigenvalue can
    # stall its last Ritz value short of machine precision until maxiter (1 start vector in
    # 2,000 on a 15 x 15 square lattice at kt = 0, 28 zero modes: ArpackNoConvergence)
    v0 = np.random.default_rng(0).uniform(-1.0, 1.0, n)
    k = 8
    while True:
        k = min(k, n - 2)
        ncv = min(n - 1, max(2 * k + 1, k + 32))  # room beyond a cluster of k zero modes
        try:
            w = spla.eigsh(
                A, k=k, sigma=-shift, which="LM", OPinv=op, v0=v0, ncv=ncv, tol=1e-10,
                return_eigenvectors=False,
            )  # fmt: skip
        except spla.ArpackNoConvergence as exc:
            if n <= DENSE_ZERO_MODES_MAX:
                w = np.linalg.eigvalsh(A.toarray())
                return int((w < 1e-9 * scale).sum()), False
            raise SolverError(
                f"counting the zero-energy modes did not converge ({len(exc.eigenvalues)} of "
                f"{k} eigenvalues converged)"
            ) from None
        zero = int((w < 1e-9 * scale).sum())
        if zero < k or k >= max_modes or k >= n - 2:
            return zero, zero == k
        k *= 4


def inertia(A, rtol=1e-10):
    """``(n_negative, n_zero)``: eigenvalues of the symmetric matrix ``A`` below zero and
    zero to round-off (relative to its largest row sum), by Sylvester's law of inertia.

    ``A`` is factorised as ``P A P^T = L D L^T``: SuperLU's LU with the diagonal pivots of
    a symmetric fill-reducing order (threshold 0, symmetric mode), whose ``U`` has ``D`` on
    its diagonal, so the signs of the pivots are those of the eigenvalues.  Where SuperLU had
    to leave the diagonal (a zero pivot), or below :data:`DENSE_ZERO_MODES_MAX` unknowns,
    the eigenvalues are computed densely instead.
    """
    A = sp.csr_matrix(A)
    n = A.shape[0]
    scale = max(float(abs(A).sum(axis=1).max()), 1e-300)

    def dense():
        w = np.linalg.eigvalsh(A.toarray())
        return int((w < -rtol * scale).sum()), int((np.abs(w) <= rtol * scale).sum())

    if n <= 400:
        return dense()
    try:
        lu = spla.splu(
            A.tocsc(), permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0,
            options={"SymmetricMode": True},
        )  # fmt: skip
        symmetric = np.array_equal(lu.perm_r, lu.perm_c)
    except RuntimeError:  # an exactly zero pivot
        symmetric = False
    if not symmetric:
        if n <= DENSE_ZERO_MODES_MAX:
            return dense()
        raise SolverError("the inertia of the operator could not be determined (zero pivot)")
    pivots = lu.U.diagonal()
    return int((pivots < -rtol * scale).sum()), int((np.abs(pivots) <= rtol * scale).sum())
