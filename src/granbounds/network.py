"""The one network form behind both variational principles (DESIGN.md section 2).

An edge ``c`` from node ``tail[c]`` to node ``head[c]`` carries the value

    d_c = A . v_c + w[head_c] - w[tail_c]          W = 1/2 sum_c d_c . M_c . d_c

For the particle network (primal) nodes are particles, ``v`` branch vectors, ``M`` contact
stiffnesses, ``A`` the displacement gradient, ``w`` displacement fluctuations and ``d`` relative
displacements (eqs. 2, 19, 20).  For the polygon network (dual) nodes are polygons, ``v``
polygon vectors, ``M`` contact compliances, ``A`` the stress, ``w`` force-potential
fluctuations and ``d`` contact forces (eqs. 11, 22, 23).  Minimising ``W`` over ``w`` gives
equilibrium (primal) or compatibility (dual); any ``w`` gives a rigorous bound (eqs. 7, 8).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np
import scipy.sparse as sp

from .cell import rot90
from .errors import FloppyNetworkError, SolverError
from .solve import Factor, count_zero_modes, resolve_method

#: The four unit loadings ``B_i``, components ordered 11, 12, 21, 22.
UNIT_LOADINGS = np.eye(4).reshape(4, 2, 2)


def contact_matrices(normals, k_normal, k_tangential):
    """(M, 2, 2) matrices ``k_n n n^T + k_t t t^T`` (eq. 5).

    With ``k = (kn, kt)`` this is the contact stiffness ``S_c``; with ``k = (1/kn, 1/kt)``
    the compliance ``C_c``.
    """
    t = rot90(normals)
    kn = np.broadcast_to(k_normal, (len(normals),))
    kt = np.broadcast_to(k_tangential, (len(normals),))
    return (
        kn[:, None, None] * normals[:, :, None] * normals[:, None, :]
        + kt[:, None, None] * t[:, :, None] * t[:, None, :]
    )


def _apply_blocks(blocks, vectors):
    """``blocks[c] @ vectors[k, c]`` for (M, 2, 2) blocks and (k, M, 2) vectors."""
    m00, m01 = blocks[:, 0, 0], blocks[:, 0, 1]
    m10, m11 = blocks[:, 1, 0], blocks[:, 1, 1]
    v0, v1 = vectors[..., 0], vectors[..., 1]
    return np.stack([m00 * v0 + m01 * v1, m10 * v0 + m11 * v1], axis=-1)


@dataclass(frozen=True, eq=False)
class Network:
    """A network of 2-vector nodes joined by edges with 2x2 edge matrices.

    Parameters
    ----------
    n_nodes : int
    tail, head : (M,) int arrays
        Edge ``c`` goes ``tail[c] -> head[c]`` (p -> q, or R -> S).
    vectors : (M, 2) array
        Edge vectors ``v_c`` (branch vectors, or polygon vectors).
    matrices : (M, 2, 2) array
        Symmetric positive semi-definite edge matrices ``M_c``.
    area : float
        Cell area; tensors are per unit area.
    """

    n_nodes: int
    tail: np.ndarray
    head: np.ndarray
    vectors: np.ndarray
    matrices: np.ndarray
    area: float

    @property
    def n_edges(self):
        return len(self.tail)

    @cached_property
    def operator(self):
        """``K = D^T M D`` as CSR (2 n_nodes square): a block Laplacian with 2x2 blocks.

        Its null space holds the two constant modes (rigid translations).
        """
        # off-diagonal blocks -M_c at (tail, head) and (head, tail); diagonal blocks summed
        # per node first, so the COO holds 8 entries an edge and 4 a node, not 16 an edge
        loop = self.tail == self.head  # a bond to its own image: no net contribution
        t, h, M = self.tail[~loop], self.head[~loop], self.matrices[~loop]
        comp = np.arange(2)
        nodes = np.arange(self.n_nodes)

        def block_entries(r, c, vals):
            rows = np.broadcast_to((2 * r[:, None] + comp)[:, :, None], vals.shape)
            cols = np.broadcast_to((2 * c[:, None] + comp)[:, None, :], vals.shape)
            return rows.ravel(), cols.ravel(), vals.ravel()

        parts = [
            block_entries(t, h, -M),
            block_entries(h, t, -M),
            block_entries(nodes, nodes, self.diagonal_blocks),
        ]
        n = 2 * self.n_nodes
        K = sp.coo_matrix(
            (
                np.concatenate([v for _, _, v in parts]),
                (
                    np.concatenate([r for r, _, _ in parts]),
                    np.concatenate([c for _, c, _ in parts]),
                ),
            ),
            shape=(n, n),
        )
        return K.tocsr()

    def uniform_values(self, loadings):
        """(k, M, 2) edge values ``A v_c`` of the uniform field (eqs. 9, 10)."""
        v = self.vectors
        # two broadcast products: numpy's matmul over many 2x2 blocks is far slower
        return (
            loadings[:, None, :, 0] * v[None, :, 0, None]
            + loadings[:, None, :, 1] * v[None, :, 1, None]
        )

    def rhs(self, loadings):
        """(2 n_nodes, k) right-hand sides ``b = -D^T M (A v)``, one column per loading."""
        y = self.edge_duals(self.uniform_values(loadings))
        k = len(loadings)
        b = np.zeros((k, self.n_nodes, 2))
        for kk in range(k):
            for comp in range(2):
                b[kk, :, comp] = np.bincount(
                    self.tail, weights=y[kk, :, comp], minlength=self.n_nodes
                ) - np.bincount(self.head, weights=y[kk, :, comp], minlength=self.n_nodes)
        return b.reshape(k, -1).T

    def edge_values(self, loadings, w):
        """(k, M, 2) ``d_c = A v_c + w[head] - w[tail]`` for fluctuations ``w`` (k, n, 2)."""
        return self.uniform_values(loadings) + w[:, self.head] - w[:, self.tail]

    def edge_duals(self, values):
        """(k, M, 2) ``M_c d_c``: contact forces (primal) or relative displacements (dual)."""
        return _apply_blocks(self.matrices, values)

    def energy_tensor(self, values):
        """``T_ij = (1/A) sum_c d_c(B_i) . M_c . d_c(B_j)`` for the four unit loadings.

        For a trial field this is the quadratic form of its energy density (DESIGN.md
        section 5): ``w = 1/2 e . T . e`` for a loading with flattened components ``e``.
        """
        k = len(values)
        return values.reshape(k, -1) @ self.edge_duals(values).reshape(k, -1).T / self.area

    def flux_tensor(self, values):
        """(k, 4) ``(1/A) sum_c (M_c d_c) v_c^T`` flattened: the average stress of a primal
        field, or the average strain of a dual field (DESIGN.md section 4)."""
        flux = np.matmul(np.swapaxes(self.edge_duals(values), 1, 2), self.vectors)
        return flux.reshape(len(values), 4) / self.area

    @cached_property
    def diagonal_blocks(self):
        """(n, 2, 2) blocks ``sum of M_c over the edges of each node`` (self-loops excluded)."""
        loop = self.tail == self.head
        M = self.matrices[~loop].reshape(-1, 4)
        ends = np.concatenate([self.tail[~loop], self.head[~loop]])
        blocks = np.stack(
            [
                np.bincount(ends, weights=np.tile(M[:, k], 2), minlength=self.n_nodes).astype(
                    np.float64
                )
                for k in range(4)
            ],
            axis=1,
        )
        return blocks.reshape(-1, 2, 2)

    def local_adjustment(self, rhs):
        """Fluctuations of the local adjustment field (eqs. 21, 24), (k, n, 2).

        Each node minimises the energy of its own edges with its neighbours held at the
        uniform field: ``(sum M_c) w = sum M_c A v_c`` (``v_c`` pointing away), one
        block-Jacobi step from ``w = 0``.  A singular block (a node whose edges cannot resist
        some direction) is solved in the least-squares sense, which still minimises.
        """
        blocks = self.diagonal_blocks
        k = rhs.shape[1]
        b = rhs.T.reshape(k, self.n_nodes, 2)
        # invert blocks scaled to unit trace: no overflow for stiffnesses near the float range
        trace = blocks[:, 0, 0] + blocks[:, 1, 1]
        scale = np.where(trace > 0, trace, 1.0)
        B = blocks / scale[:, None, None]
        det = B[:, 0, 0] * B[:, 1, 1] - B[:, 0, 1] * B[:, 1, 0]
        regular = det > 1e-12
        inv = np.zeros_like(blocks)
        Br = B[regular]
        inv[regular, 0, 0] = Br[:, 1, 1]
        inv[regular, 1, 1] = Br[:, 0, 0]
        inv[regular, 0, 1] = -Br[:, 0, 1]
        inv[regular, 1, 0] = -Br[:, 1, 0]
        inv[regular] /= det[regular, None, None]
        if (~regular).any():
            inv[~regular] = np.linalg.pinv(B[~regular], hermitian=True)
        inv /= scale[:, None, None]
        return _apply_blocks(inv, b)


#: Largest pinned operator whose zero modes are counted by eigenvalues after a failed factor.
COUNT_MODES_MAX_UNKNOWNS = 20_000


def _count_floppy(Kp):
    """Zero modes of a singular operator: counted where cheap, else at least one."""
    if Kp.shape[0] <= COUNT_MODES_MAX_UNKNOWNS:
        n_zero, at_least = count_zero_modes(Kp)
        if n_zero:
            return n_zero, at_least
    return 1, True


@dataclass(frozen=True)
class ExactSolution:
    """Exact fluctuations of a network for the unit loadings, with diagnostics."""

    w: np.ndarray  # (k, n, 2)
    residual: float  # max over loadings of the backward error |K w - b| / (|K||w| + |b|)
    method: str
    factor_seconds: float
    solve_seconds: float
    operator_seconds: float = 0.0  # building K and pinning it


def exact_fluctuations(network, rhs, method="auto", check_floppy=False, what="network"):
    """Minimise the network energy: solve ``K w = b`` with one node pinned.

    Parameters
    ----------
    network : Network
    rhs : (2n, k) array
    method : str
        Solver back end (see :mod:`granbounds.solve`).
    check_floppy : bool
        Look for zero-energy modes besides the translations before factorising (needed
        when some edge matrices are singular, e.g. ``kt = 0``).
    what : str
        Name of the network in error messages.

    Raises
    ------
    FloppyNetworkError
        The pinned operator is singular: the network has zero-energy modes.
    """
    import time

    t_start = time.perf_counter()
    K = network.operator
    n2 = K.shape[0]
    # pin node 0: removes the two translations, the pinned operator is positive definite
    Kp = K[2:, 2:]
    if check_floppy and n2 > 2:
        # the pebble game certifies floppy modes in near-linear time (granbounds.rigidity);
        # a zero count is not proof of rigidity (non-generic geometry), the factor checks
        from .rigidity import network_floppy_lower_bound

        n_zero = network_floppy_lower_bound(network)
        if n_zero:
            raise FloppyNetworkError(
                f"the {what} has at least {n_zero} zero-energy (floppy) mode(s) besides the "
                "rigid translations (pebble-game count); its moduli are not determined",
                n_zero,
                True,
            )
    method = resolve_method(method)  # a missing back end is not a floppy network
    t0 = time.perf_counter()
    t_operator = t0 - t_start
    try:
        factor = Factor(Kp, method=method)
        if check_floppy and factor.near_singular():
            raise SolverError("a pivot of the factor vanishes to round-off")
    except SolverError:
        n_zero, at_least = _count_floppy(Kp)
        more = "at least " if at_least else ""
        raise FloppyNetworkError(
            f"the {what} has {more}{n_zero} zero-energy (floppy) mode(s) besides the rigid "
            "translations; its moduli are not determined",
            n_zero,
            at_least,
        ) from None
    t1 = time.perf_counter()
    x = np.zeros_like(rhs)
    if n2 > 2:
        x[2:] = factor.solve(rhs[2:])
    t2 = time.perf_counter()
    r = K @ x - rhs
    # normwise backward error |r| / (|K| |x| + |b|): meaningful even where b cancels to
    # round-off because the uniform field is already exact (Bravais lattices)
    k_norm = float(abs(K).sum(axis=1).max())
    denom = k_norm * np.abs(x).max(axis=0) + np.abs(rhs).max(axis=0)
    res = np.abs(r).max(axis=0) / np.where(denom > 0, denom, 1.0)
    k = rhs.shape[1]
    return ExactSolution(
        w=x.T.reshape(k, network.n_nodes, 2),
        residual=float(res.max()),
        method=factor.method,
        factor_seconds=t1 - t0,
        solve_seconds=t2 - t1,
        operator_seconds=t_operator,
    )
