"""The one network form behind both variational principles (docs/theory/network.rst).

An edge ``c`` from node ``tail[c]`` to node ``head[c]`` carries the value

    d_c = A . v_c + w[head_c] - w[tail_c]          W = 1/2 sum_c d_c . M_c . d_c

For the particle network (primal) nodes are particles, ``v`` branch vectors, ``M`` contact
stiffnesses, ``A`` the displacement gradient, ``w`` displacement fluctuations and ``d`` relative
displacements (eqs. 2, 19, 20).  For the polygon network (dual) nodes are polygons, ``v``
polygon vectors, ``M`` contact compliances, ``A`` the stress, ``w`` force-potential
fluctuations and ``d`` contact forces (eqs. 11, 22, 23).  Minimising ``W`` over ``w`` gives
equilibrium (primal) or compatibility (dual); any ``w`` gives a rigorous bound (eqs. 7, 8).

Nothing here depends on the dimension: nodes carry ``d``-vectors (``d = 2`` or ``3``, the
number of columns of the edge vectors), edge matrices are ``d x d`` and a loading is a
``d x d`` matrix, flattened row by row (components 11, 12, 21, 22 in 2D; 11, 12, 13, 21, ...,
33 in 3D).  The polygon network exists in 2D only; in 3D the particle network is used as is.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np
import scipy.sparse as sp

from ..core.cell import rot90
from ..errors import FloppyNetworkError, SolverError
from .solve import Factor, count_zero_modes, resolve_method

#: The four unit loadings ``B_i`` of 2D, components ordered 11, 12, 21, 22.
UNIT_LOADINGS = np.eye(4).reshape(4, 2, 2)


def unit_loadings(dim=2):
    """(d^2, d, d) unit loadings ``B_i``, components ordered row by row (11, 12, ..., dd)."""
    return np.eye(dim * dim).reshape(dim * dim, dim, dim)


def contact_matrices(normals, k_normal, k_tangential):
    """(M, d, d) matrices ``k_n n n^T + k_t (I - n n^T)`` (eq. 5).

    In 2D ``I - n n^T = t t^T`` with ``t = rot90(n)``.  With ``k = (kn, kt)`` this is the
    contact stiffness ``S_c``; with ``k = (1/kn, 1/kt)`` the compliance ``C_c``.
    """
    kn = np.broadcast_to(k_normal, (len(normals),))
    kt = np.broadcast_to(k_tangential, (len(normals),))
    nn = normals[:, :, None] * normals[:, None, :]
    if normals.shape[1] == 2:
        t = rot90(normals)
        return kn[:, None, None] * nn + kt[:, None, None] * t[:, :, None] * t[:, None, :]
    eye = np.eye(normals.shape[1])
    return kn[:, None, None] * nn + kt[:, None, None] * (eye - nn)


def _apply_blocks(blocks, vectors):
    """``blocks[c] @ vectors[k, c]`` for (M, d, d) blocks and (k, M, d) vectors."""
    d = blocks.shape[1]
    if d == 2:
        m00, m01 = blocks[:, 0, 0], blocks[:, 0, 1]
        m10, m11 = blocks[:, 1, 0], blocks[:, 1, 1]
        v0, v1 = vectors[..., 0], vectors[..., 1]
        return np.stack([m00 * v0 + m01 * v1, m10 * v0 + m11 * v1], axis=-1)
    # broadcast products per component: numpy's matmul over many small blocks is slower
    out = np.zeros(vectors.shape)
    for a in range(d):
        for b in range(d):
            out[..., a] += blocks[:, a, b] * vectors[..., b]
    return out


def block_energy(F, blocks, G=None):
    """``T_ij = sum_c F[i, c] . blocks[c] . G[j, c]`` for (k, M, d) ``F``, (m, M, d) ``G``.

    One matrix product per entry of the d x d blocks, over all contacts and fields at once
    (about five times faster than the equivalent einsum on 3D networks).  ``G`` defaults to
    ``F``.  Returns a (k, m) array.
    """
    d = blocks.shape[1]
    Fa = [np.ascontiguousarray(F[..., a]) for a in range(d)]
    Gb = Fa if G is None else [np.ascontiguousarray(G[..., b]) for b in range(d)]
    T = np.zeros((len(Fa[0]), len(Gb[0])))
    for a in range(d):
        for b in range(d):
            T += (Fa[a] * blocks[:, a, b]) @ Gb[b].T
    return T


def _invert_spd_blocks(blocks):
    """Inverses of (n, d, d) symmetric PSD blocks; pseudo-inverse where one is singular.

    Blocks are scaled to unit trace first: no overflow for stiffnesses near the float range.
    """
    d = blocks.shape[1]
    trace = np.einsum("nii->n", blocks)
    scale = np.where(trace > 0, trace, 1.0)
    B = blocks / scale[:, None, None]
    inv = np.zeros_like(blocks)
    if d == 2:
        det = B[:, 0, 0] * B[:, 1, 1] - B[:, 0, 1] * B[:, 1, 0]
        regular = det > 1e-12
        Br = B[regular]
        inv[regular, 0, 0] = Br[:, 1, 1]
        inv[regular, 1, 1] = Br[:, 0, 0]
        inv[regular, 0, 1] = -Br[:, 0, 1]
        inv[regular, 1, 0] = -Br[:, 1, 0]
        inv[regular] /= det[regular, None, None]
    else:
        # unit trace: the determinant is small exactly when the smallest eigenvalue is
        det = np.linalg.det(B)
        regular = det > 1e-12
        if regular.any():
            inv[regular] = np.linalg.inv(B[regular])
    if (~regular).any():
        inv[~regular] = np.linalg.pinv(B[~regular], hermitian=True)
    return inv / scale[:, None, None]


#: A 2x2 block with ``det < ILL_CONDITIONED_DET trace^2`` (eigenvalue ratio below about
#: 1e-6) is solved from the springs in :meth:`Network.local_adjustment`.
ILL_CONDITIONED_DET = 1e-6


def _solve_blocks_from_springs(network, nodes, b, normals, c_normal, c_tangential):
    """Solve the 2x2 blocks of ``nodes`` from the springs of their edges, no cancellation.

    With rank-one terms ``(u, w) = (n_c, cn_c), (t_c, ct_c)`` over the node's edges,
    ``H = sum w u u^T`` has ``det H = sum_{i<j} w_i w_j (u_i x u_j)^2`` (Cauchy-Binet) and
    ``adj(H) = sum w (rot u)(rot u)^T``: both sums of positive terms, ``adj(H) b`` from
    projections of ``b``, so ``H^-1 b = adj(H) b / det H`` is accurate to a few ``eps``
    however far apart the eigenvalues are.  Vectorised over the edge ends (and pairs of
    ends) of the nodes, which are few: only the ill-conditioned blocks come here.

    Parameters
    ----------
    network : Network
    nodes : (q,) int
    b : (k, q, 2) array
        Right-hand sides of those nodes.
    normals : (M, 2) array
    c_normal, c_tangential : float or (M,) arrays

    Returns
    -------
    solved : (q,) bool
        Where ``det H > 0`` (elsewhere the least-squares solution stands).
    x : (k, q, 2) array
    """
    m = network.n_edges
    cn = np.broadcast_to(np.asarray(c_normal, dtype=np.float64), (m,))
    ct = np.broadcast_to(np.asarray(c_tangential, dtype=np.float64), (m,))
    slot = np.full(network.n_nodes, -1)
    slot[nodes] = np.arange(len(nodes))
    loop = network.tail == network.head
    edge = np.concatenate([np.flatnonzero(~loop)] * 2)
    end = slot[np.concatenate([network.tail[~loop], network.head[~loop]])]
    keep = end >= 0
    edge, end = edge[keep], end[keep]
    order = np.argsort(end, kind="stable")
    edge, end = edge[order], end[order]
    n = normals[edge]
    t = np.stack([-n[:, 1], n[:, 0]], axis=1)
    q = len(nodes)
    # each node's coefficients relative to its block's trace: no overflow near the float range
    diag = network.diagonal_blocks[nodes]
    scale = diag[:, 0, 0] + diag[:, 1, 1]
    scale = np.where(scale > 0, scale, 1.0)
    a, c = cn[edge] / scale[end], ct[edge] / scale[end]
    # own pair (n_c, t_c) of each end: n x t = |n|^2
    nn = n[:, 0] * n[:, 0] + n[:, 1] * n[:, 1]
    det = np.bincount(end, weights=a * c * nn * nn, minlength=q)
    # pairs of ends of one node: (n_i, n_j), (t_i, t_j) with (n_i x n_j)^2, the mixed ones
    # with (n_i . n_j)^2 (n_i x t_j = n_i . n_j)
    counts = np.bincount(end, minlength=q)
    start = np.concatenate([[0], np.cumsum(counts)[:-1]])
    pos = np.arange(len(end))
    partners = counts[end] - (pos - start[end]) - 1  # later ends of the same node
    i = np.repeat(pos, partners)
    offset = np.arange(len(i)) - np.repeat(np.cumsum(partners) - partners, partners)
    j = i + 1 + offset
    cross = n[i, 0] * n[j, 1] - n[i, 1] * n[j, 0]
    dot = n[i, 0] * n[j, 0] + n[i, 1] * n[j, 1]
    pair = (a[i] * a[j] + c[i] * c[j]) * cross * cross + (a[i] * c[j] + c[i] * a[j]) * dot * dot
    det += np.bincount(end[i], weights=pair, minlength=q)
    # adj(H) b = sum cn (t . b) t + ct (n . b) n
    bb = b[:, end]  # (k, E, 2)
    bt = bb[..., 0] * t[:, 0] + bb[..., 1] * t[:, 1]
    bn = bb[..., 0] * n[:, 0] + bb[..., 1] * n[:, 1]
    y = (a * bt)[..., None] * t + (c * bn)[..., None] * n
    adj_b = np.stack(
        [
            np.stack([np.bincount(end, weights=yk[:, comp], minlength=q) for comp in (0, 1)], 1)
            for yk in y
        ]
    )
    solved = det > 0
    x = np.zeros_like(adj_b)
    x[:, solved] = adj_b[:, solved] / det[solved, None] / scale[solved, None]
    return solved, x


@dataclass(frozen=True, eq=False)
class Network:
    """A network of d-vector nodes joined by edges with d x d edge matrices (d = 2, 3).

    Parameters
    ----------
    n_nodes : int
    tail, head : (M,) int arrays
        Edge ``c`` goes ``tail[c] -> head[c]`` (p -> q, or R -> S).
    vectors : (M, d) array
        Edge vectors ``v_c`` (branch vectors, or polygon vectors).
    matrices : (M, d, d) array
        Symmetric positive semi-definite edge matrices ``M_c``.
    area : float
        Cell area (volume in 3D); tensors are per unit area (volume).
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

    @property
    def dim(self):
        """Dimension ``d`` of the node vectors."""
        return self.vectors.shape[1]

    @cached_property
    def operator(self):
        """``K = D^T M D`` as CSR (d n_nodes square): a block Laplacian with d x d blocks.

        Its null space holds the d constant modes (rigid translations).
        """
        # off-diagonal blocks -M_c at (tail, head) and (head, tail); diagonal blocks summed
        # per node first, so the COO holds 2 d^2 entries an edge and d^2 a node, not 4 d^2
        loop = self.tail == self.head  # a bond to its own image: no net contribution
        t, h, M = self.tail[~loop], self.head[~loop], self.matrices[~loop]
        d = self.dim
        comp = np.arange(d)
        nodes = np.arange(self.n_nodes)

        def block_entries(r, c, vals):
            rows = np.broadcast_to((d * r[:, None] + comp)[:, :, None], vals.shape)
            cols = np.broadcast_to((d * c[:, None] + comp)[:, None, :], vals.shape)
            return rows.ravel(), cols.ravel(), vals.ravel()

        parts = [
            block_entries(t, h, -M),
            block_entries(h, t, -M),
            block_entries(nodes, nodes, self.diagonal_blocks),
        ]
        n = d * self.n_nodes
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
        """(k, M, d) edge values ``A v_c`` of the uniform field (eqs. 9, 10)."""
        v = self.vectors
        # d broadcast products: numpy's matmul over many small blocks is far slower
        out = loadings[:, None, :, 0] * v[None, :, 0, None]
        for b in range(1, self.dim):
            out = out + loadings[:, None, :, b] * v[None, :, b, None]
        return out

    def rhs(self, loadings):
        """(d n_nodes, k) right-hand sides ``b = -D^T M (A v)``, one column per loading."""
        y = self.edge_duals(self.uniform_values(loadings))
        k = len(loadings)
        d = self.dim
        b = np.zeros((k, self.n_nodes, d))
        for kk in range(k):
            for comp in range(d):
                b[kk, :, comp] = np.bincount(
                    self.tail, weights=y[kk, :, comp], minlength=self.n_nodes
                ) - np.bincount(self.head, weights=y[kk, :, comp], minlength=self.n_nodes)
        return b.reshape(k, -1).T

    def edge_values(self, loadings, w):
        """(k, M, d) ``d_c = A v_c + w[head] - w[tail]`` for fluctuations ``w`` (k, n, d)."""
        return self.uniform_values(loadings) + w[:, self.head] - w[:, self.tail]

    def edge_duals(self, values):
        """(k, M, d) ``M_c d_c``: contact forces (primal) or relative displacements (dual)."""
        return _apply_blocks(self.matrices, values)

    def energy_tensor(self, values):
        """``T_ij = (1/A) sum_c d_c(B_i) . M_c . d_c(B_j)`` for the d^2 unit loadings.

        For a trial field this is the quadratic form of its energy density
        (docs/theory/moduli.rst): ``w = 1/2 e . T . e`` for a loading with flattened
        components ``e``.
        """
        k = len(values)
        return values.reshape(k, -1) @ self.edge_duals(values).reshape(k, -1).T / self.area

    def flux_tensor(self, values):
        """(k, d^2) ``(1/A) sum_c (M_c d_c) v_c^T`` flattened: the average stress of a primal
        field, or the average strain of a dual field (docs/theory/cell.rst)."""
        flux = np.matmul(np.swapaxes(self.edge_duals(values), 1, 2), self.vectors)
        return flux.reshape(len(values), self.dim**2) / self.area

    @cached_property
    def diagonal_blocks(self):
        """(n, d, d) blocks ``sum of M_c over the edges of each node`` (self-loops excluded)."""
        d = self.dim
        loop = self.tail == self.head
        M = self.matrices[~loop].reshape(-1, d * d)
        ends = np.concatenate([self.tail[~loop], self.head[~loop]])
        blocks = np.stack(
            [
                np.bincount(ends, weights=np.tile(M[:, k], 2), minlength=self.n_nodes).astype(
                    np.float64
                )
                for k in range(d * d)
            ],
            axis=1,
        )
        return blocks.reshape(-1, d, d)

    def local_adjustment(self, rhs, springs=None):
        """Fluctuations of the local adjustment field (eqs. 21, 24), (k, n, d).

        Each node minimises the energy of its own edges with its neighbours held at the
        uniform field: ``(sum M_c) w = sum M_c A v_c`` (``v_c`` pointing away), one
        block-Jacobi step from ``w = 0``.  A singular block (a node whose edges cannot resist
        some direction) is solved in the least-squares sense, which still minimises.

        Parameters
        ----------
        rhs : (d n, k) array
        springs : (normals, c_normal, c_tangential), optional
            The two springs of every edge, ``M_c = cn nn^T + ct (I - nn^T)`` (2D).  Given,
            the blocks whose two eigenvalues are far apart (a degree-one particle at
            ``kt << kn``: ``kn nn^T + kt tt^T``) are solved from the springs
            (:func:`_solve_blocks_from_springs`) rather than from their stored entries,
            which hold the small eigenvalue only to ``eps`` times the large one.  Any
            ``w`` gives a rigorous bound (eqs. 7, 8); this keeps ``w`` the one of eq. 21/24.
        """
        k = rhs.shape[1]
        b = rhs.T.reshape(k, self.n_nodes, self.dim)
        blocks = self.diagonal_blocks
        w = _apply_blocks(_invert_spd_blocks(blocks), b)
        if springs is not None and self.dim == 2:
            trace = np.einsum("nii->n", blocks)
            B = blocks / np.where(trace > 0, trace, 1.0)[:, None, None]  # unit trace
            det = B[:, 0, 0] * B[:, 1, 1] - B[:, 0, 1] * B[:, 1, 0]
            ill = np.flatnonzero(det < ILL_CONDITIONED_DET)
            if len(ill):
                solved, x = _solve_blocks_from_springs(self, ill, b[:, ill], *springs)
                w[:, ill[solved]] = x[:, solved]
        return w


#: Largest pinned operator whose zero modes are counted by eigenvalues after a failed factor.
COUNT_MODES_MAX_UNKNOWNS = 20_000


def _count_floppy(Kp, d):
    """Zero modes of a singular operator: counted where cheap, else at least one."""
    if Kp.shape[0] <= COUNT_MODES_MAX_UNKNOWNS:
        n_zero, at_least = count_zero_modes(Kp, block=d)
        if n_zero:
            return n_zero, at_least
    return 1, True


@dataclass(frozen=True)
class ExactSolution:
    """Exact fluctuations of a network for the unit loadings, with diagnostics."""

    w: np.ndarray  # (k, n, d)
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
    rhs : (d n, k) array
    method : str
        Solver back end (see :mod:`granbounds.network.solve`).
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
    d = network.dim
    # pin node 0: removes the d translations, the pinned operator is positive definite
    Kp = K[d:, d:]
    if check_floppy and n2 > d:
        # the pebble game certifies floppy modes in near-linear time (granbounds.network.rigidity);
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
        # nested dissection in 3D: AMD's fill there costs 10-50x the factorisation time
        factor = Factor(Kp, method=method, block=d, ordering="metis" if d == 3 else "amd")
        if check_floppy and factor.near_singular():
            raise SolverError("a pivot of the factor vanishes to round-off")
    except SolverError:
        n_zero, at_least = _count_floppy(Kp, d)
        more = "at least " if at_least else ""
        raise FloppyNetworkError(
            f"the {what} has {more}{n_zero} zero-energy (floppy) mode(s) besides the rigid "
            "translations; its moduli are not determined",
            n_zero,
            at_least,
        ) from None
    t1 = time.perf_counter()
    x = np.zeros_like(rhs)
    if n2 > d:
        x[d:] = factor.solve(rhs[d:])
    t2 = time.perf_counter()
    r = K @ x - rhs
    # normwise backward error |r| / (|K| (|x| + |v|) + |b|), with |v| the largest edge
    # vector: b = -D^T M (A v) is a sum of terms of size |K| |v| for a unit loading, so this
    # stays meaningful where b cancels to round-off because the uniform field is already
    # exact (Bravais lattices, where x and b are both of round-off size)
    k_norm = float(abs(K).sum(axis=1).max())
    v_max = float(np.abs(network.vectors).max()) if network.n_edges else 0.0
    denom = k_norm * (np.abs(x).max(axis=0) + v_max) + np.abs(rhs).max(axis=0)
    res = np.abs(r).max(axis=0) / np.where(denom > 0, denom, 1.0)
    k = rhs.shape[1]
    return ExactSolution(
        w=x.T.reshape(k, network.n_nodes, d),
        residual=float(res.max()),
        method=factor.method,
        factor_seconds=t1 - t0,
        solve_seconds=t2 - t1,
        operator_seconds=t_operator,
    )
