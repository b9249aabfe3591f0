"""Admissible fields by iteration: block conjugate gradients and neighbourhood adjustment.

The paper's bounds (eqs. 7, 8) hold for *every* admissible field of a network: every
fluctuation of the particle network bounds the strain-controlled stiffness from above, every
potential of the polygon network the stress-controlled one from below.  This module builds
ever better fields on one network, in any dimension and with or without rotation
(``b`` unknowns a node):

- :func:`neighbourhood_adjustment`: the local problem of eqs. (21, 24) solved for a node
  together with its neighbours out to ``k`` rings, everything else held at the uniform
  field, the value at the centre kept (``k = 1``: the paper's local adjustment);
- :func:`optimal_scaling`: ``alpha w`` is admissible for every ``alpha``; the best ``alpha``
  in closed form;
- :class:`BlockCG`: block preconditioned conjugate gradients on all loadings at once, every
  iterate admissible, its energy tensor decreasing in the Loewner sense at every step.

The energy of a field ``X`` (bn x k, one column per loading) is the quadratic form
(docs/theory/network.rst, ``b = -D^T M (A v)``)

    A_cell T(X) = T0 - b^T X - X^T b + X^T K X = T0 - b^T X - X^T r,      r = b - K X,

so the CG recurrence for ``r`` gives every iterate's tensor for two small dot products.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from functools import cached_property

import numpy as np
import scipy.sparse as sp

from ..core.cell import cell_lengths, fractional, is_matrix
from ..core.tensors import unit_loadings
from .blocks import block_energy, invert_blocks, invert_spd_blocks

#: Bytes allowed for one batch of dense neighbourhood matrices.
_BATCH_BYTES = 64 * 2**20


@dataclass(frozen=True, eq=False)
class BlockOperator:
    """``K`` of a :class:`~granbounds.network.form.Network` for :class:`BlockCG`.

    Attributes
    ----------
    K : scipy.sparse matrix
        (bn, bn): without rotation a BSR matrix with d x d blocks (d = 2, 3), duplicate
        edges between the same two nodes summed and self-loops (dangling contacts of the
        polygon network) dropped: they carry no energy; with rotation the network's
        operator at its couple weight.
    diagonal : (n,) int array or None
        Position of the diagonal block of every node in ``K.data`` (BSR only).
    jacobi : (n, b, b) array
        Inverses of the diagonal blocks (the local adjustment of eqs. 21, 24, with rotation
        the b x b step); pseudo-inverse where a block is singular.
    null_components : tuple of int
        The unknowns of a node with a constant null mode (default: all of them, the
        translations of a network without rotation).
    """

    n_nodes: int
    K: sp.spmatrix
    diagonal: np.ndarray | None
    jacobi: np.ndarray
    null_components: tuple | None = None

    @property
    def dim(self):
        """Unknowns per node, ``b``."""
        return self.jacobi.shape[1]

    @property
    def indptr(self):
        return self.K.indptr

    @property
    def indices(self):
        return self.K.indices

    @property
    def blocks(self):
        return self.K.data

    def apply(self, X):
        """``K @ X`` for (dn, k) X."""
        return self.K @ X

    @cached_property
    def _jacobi_matrix(self):
        n, d = self.n_nodes, self.dim
        return sp.bsr_matrix((self.jacobi, np.arange(n), np.arange(n + 1)), shape=(d * n, d * n))

    def local_adjustment(self, R):
        """Block-Jacobi step ``w_p = (sum M_c)^-1 r_p`` for (bn, k) ``R`` (eqs. 21, 24)."""
        return self._jacobi_matrix @ R

    def project_null(self, Z):
        """``Z`` (bn, k) with the mean over the nodes of its null components removed (they
        carry no energy), in place."""
        Zn = Z.reshape(self.n_nodes, self.dim, -1)
        if self.null_components is None:
            Zn -= Zn.mean(axis=0, keepdims=True)
            return Z
        c = list(self.null_components)
        Zn[:, c] -= Zn[:, c].mean(axis=0, keepdims=True)
        return Z


def block_operator(network, weight=0.0):
    """Assemble :class:`BlockOperator` from the edges of ``network`` (vectorised).

    Without rotation, memory: one sort of the ``2M + n`` block keys; the blocks are gathered
    once in sorted order (``32 (2M + n)`` bytes), duplicates summed only if there are any.
    With rotation the network's own block assembly at the couple ``weight``.
    """
    if network.gradient is not None:
        blocks = network.node_blocks(weight)
        return BlockOperator(
            n_nodes=network.n_nodes,
            K=network.assemble(weight),
            diagonal=None,
            jacobi=invert_blocks(blocks),
            null_components=network.pinned_components,
        )
    n = network.n_nodes
    d = network.vectors.shape[1]
    loop = network.tail == network.head
    has_loops = bool(loop.any())
    tail = (network.tail[~loop] if has_loops else network.tail).astype(np.int64)
    head = (network.head[~loop] if has_loops else network.head).astype(np.int64)
    Mc = network.matrices[~loop] if has_loops else network.matrices
    m = len(tail)
    diag = np.zeros((n, d, d))
    for a in range(d):
        for b in range(d):
            diag[:, a, b] = np.bincount(tail, Mc[:, a, b], n) + np.bincount(head, Mc[:, a, b], n)
    # every off-diagonal block twice (both orientations), then the diagonal
    key = np.concatenate([tail * n + head, head * n + tail, np.arange(n) * (n + 1)])
    del tail, head
    order = np.argsort(key, kind="stable")
    key = key[order]
    first = np.r_[True, key[1:] != key[:-1]]
    urow, ucol = np.divmod(key[first], n)
    del key
    # gather -M (edges) or the diagonal block in sorted order
    data = np.empty((len(order), d, d))
    edge = order < 2 * m
    data[edge] = Mc[order[edge] % max(m, 1)]
    np.negative(data, out=data)
    data[~edge] = diag[order[~edge] - 2 * m]
    del order, edge
    if not first.all():  # two contacts between the same two nodes: sum their blocks
        data = np.add.reduceat(data, np.flatnonzero(first), axis=0)
    del first
    indptr = np.r_[0, np.cumsum(np.bincount(urow, minlength=n))]
    K = sp.bsr_matrix(
        (data, ucol.astype(np.int32 if n < 2**31 else np.int64), indptr), shape=(d * n, d * n)
    )
    diagonal = np.flatnonzero(urow == ucol)
    return BlockOperator(n_nodes=n, K=K, diagonal=diagonal, jacobi=invert_node_blocks(diag))


def spatially_ordered(network, points, box, strip=8.0):
    """``network`` with its nodes renumbered along strips of the cell (boustrophedon).

    Nodes close in space get close numbers, so the sparse products gather from nearby
    memory (2x faster ``K @ X`` at 10^6 nodes than in the random order of a generator).
    Energies do not depend on the numbering.

    Parameters
    ----------
    network : Network
    points : (n, d) array
        Node positions (particle centres, or polygon centres).
    box : (d,) or (d, d) array
    strip : float
        Strip height in mean node spacings (in 3D: strips of square cross-section, ordered
        row by row within layers, both boustrophedon).
    """
    n = network.n_nodes
    if n < 2:
        return network
    if is_matrix(box):  # a sheared cell: strips along its cell vectors (only the order
        # matters here)
        lengths = cell_lengths(box)
        points, box = fractional(points, box) * lengths, lengths
    d = len(box)
    if d == 2:
        h = strip * np.sqrt(box[0] * box[1] / n)
        row = np.floor(points[:, 1] / h).astype(np.int64)
        along = np.where(row % 2 == 0, points[:, 0], -points[:, 0])
        order = np.lexsort((along, row))
    else:
        h = strip * np.cbrt(np.prod(box) / n)
        layer = np.floor(points[:, 2] / h).astype(np.int64)
        row = np.floor(points[:, 1] / h).astype(np.int64)
        row = np.where(layer % 2 == 0, row, -row)
        along = np.where((row + layer) % 2 == 0, points[:, 0], -points[:, 0])
        order = np.lexsort((along, row, layer))
    rank = np.empty(n, np.int64)
    rank[order] = np.arange(n)
    return dataclasses.replace(network, tail=rank[network.tail], head=rank[network.head])


def network_rhs(network, chunk=2**20):
    """(dn, d^2) right-hand sides ``b = -D^T M (B_i v)`` of the unit loadings, C-ordered.

    Same as :meth:`Network.rhs` but summed in chunks of contacts (bounded memory).
    """
    n = network.n_nodes
    d = network.vectors.shape[1]
    b = np.zeros((n, d, d * d))
    for s in range(0, network.n_edges, chunk):
        sl = slice(s, s + chunk)
        # y_c = M_c (B_(ab) v_c): column (a, b) is M_c[:, a] v_b
        y = np.einsum("cxa,cb->cxab", network.matrices[sl], network.vectors[sl]).reshape(
            -1, d, d * d
        )
        for x in range(d):
            for i in range(d * d):
                b[:, x, i] += np.bincount(network.tail[sl], y[:, x, i], n)
                b[:, x, i] -= np.bincount(network.head[sl], y[:, x, i], n)
    return b.reshape(d * n, d * d)


def invert_node_blocks(blocks):
    """Inverse of (n, d, d) symmetric blocks; pseudo-inverse for the singular ones."""
    if blocks.shape[1] != 2:
        return invert_spd_blocks(blocks)
    det = blocks[:, 0, 0] * blocks[:, 1, 1] - blocks[:, 0, 1] * blocks[:, 1, 0]
    trace = blocks[:, 0, 0] + blocks[:, 1, 1]
    regular = det > 1e-12 * np.maximum(trace, 1e-300) ** 2
    inv = np.empty_like(blocks)
    inv[:, 0, 0] = blocks[:, 1, 1]
    inv[:, 1, 1] = blocks[:, 0, 0]
    inv[:, 0, 1] = -blocks[:, 0, 1]
    inv[:, 1, 0] = -blocks[:, 1, 0]
    inv /= np.where(regular, det, 1.0)[:, None, None]
    if (~regular).any():
        inv[~regular] = np.linalg.pinv(blocks[~regular], hermitian=True)
    return inv


def uniform_energy(network, weight=0.0):
    """``T0 = sum_c (B_i v_c) . M_c . (B_j v_c)`` (d^2 x d^2, not divided by the area; eqs. 9,
    10)."""
    # (B_(ab) v)_x = delta_xa v_b  ->  T0[(ab),(cd)] = sum_c M_c[a, c] v_b v_d
    if network.gradient is not None:
        d = network.dim
        values = network.uniform_values(unit_loadings(d))
        return network.area * network.energy(values, weight)
    v, Mc = network.vectors, network.matrices
    d = v.shape[1]
    T0 = np.einsum("mac,mb,md->abcd", Mc, v, v).reshape(d * d, d * d)
    return 0.5 * (T0 + T0.T)


def field_energy(network, X, chunk=2**20, loadings=None, weight=0.0):
    """Energy tensor of fluctuations ``X`` (bn, k) evaluated contact by contact.

    ``T_ij = (1/A) sum_c d_c(B_i) . M_c . d_c(B_j)`` with ``d_c = B_i v_c + w[head] - w[tail]``
    (docs/theory/moduli.rst) for the ``d^2`` unit loadings, summed in chunks of contacts to
    bound the memory.  With rotation (``network.gradient``), the energy of the fields of
    ``loadings`` (k, d, d) at the couple ``weight``, from the network's own forms.
    """
    if network.gradient is not None:
        W = np.ascontiguousarray(X.T).reshape(X.shape[1], network.n_nodes, network.width)
        values = network.edge_values(loadings, W)
        T = network.energy(values, weight, other=values)
        return 0.5 * (T + T.T)
    dim = network.vectors.shape[1]
    W = X.reshape(network.n_nodes, dim, dim * dim)
    T = np.zeros((dim * dim, dim * dim))
    U = unit_loadings(dim)
    for s in range(0, network.n_edges, chunk):
        sl = slice(s, s + chunk)
        d = np.einsum("kab,cb->cak", U, network.vectors[sl])
        d += W[network.head[sl]] - W[network.tail[sl]]
        T += block_energy(d.transpose(2, 0, 1), network.matrices[sl])
    return 0.5 * (T + T.T) / network.area


def energy_tensor(T0, B, X, R, area):
    """``(T0 - B^T X - X^T R) / A`` symmetrised: the energy tensor when ``R = B - K X``."""
    T = T0 - B.T @ X - X.T @ R
    return 0.5 * (T + T.T) / area


# --------------------------------------------------------------- neighbourhood adjustment


def neighbourhood_adjustment(op, B, rings):
    """Fluctuations of the ``rings``-ring neighbourhood local adjustment, (2n, k).

    For every node p the energy is minimised over the fluctuations of the nodes within graph
    distance ``rings - 1`` of p (``rings = 1``: p alone, eqs. 21, 24), all other nodes held at
    the uniform field; that is the principal sub-system ``K[N, N] w_N = b_N``.  Only the value
    at p is kept, and all nodes are set at once.  The local systems are sorted by size and
    solved in batches of stacked dense matrices.

    Parameters
    ----------
    op : BlockOperator
    B : (dn, k) array
        Right-hand sides ``b = -D^T M (A v)``.
    rings : int
        ``k >= 1``.
    """
    if rings < 1:
        raise ValueError(f"rings must be >= 1, got {rings}")
    if rings == 1:
        return op.local_adjustment(B)
    n, k, d = op.n_nodes, B.shape[1], op.dim
    nnzb = len(op.indices)
    pattern = sp.csr_matrix((np.ones(nnzb, np.float32), op.indices, op.indptr), shape=(n, n))
    hood = pattern
    for _ in range(rings - 2):
        hood = hood @ pattern
    hood = hood.tocsr()
    hood.sort_indices()
    h_ptr, h_idx = hood.indptr.astype(np.int64), hood.indices.astype(np.int64)
    del hood
    sizes = np.diff(h_ptr)
    order = np.argsort(sizes, kind="stable")
    Bn = B.reshape(n, d, k)
    W = np.zeros((n, d, k))
    i = 0
    while i < n:
        S = int(sizes[order[min(n - 1, i)]])
        count = max(1, int(_BATCH_BYTES // (8 * (d * S) ** 2 * 3)))
        # the batch ends where its own largest size would exceed the budget
        j = min(n, i + count)
        S = int(sizes[order[j - 1]])
        count = max(1, int(_BATCH_BYTES // (8 * (d * S) ** 2 * 3)))
        j = min(j, i + count)
        S = int(sizes[order[j - 1]])
        W[order[i:j]] = _solve_neighbourhoods(op, Bn, order[i:j], h_ptr, h_idx, sizes, S)
        i = j
    return W.reshape(d * n, k)


def _solve_neighbourhoods(op, Bn, centres, h_ptr, h_idx, sizes, S):
    n, k, d = op.n_nodes, Bn.shape[2], op.dim
    c = len(centres)
    s = sizes[centres]
    slot = np.arange(S)
    valid = slot[None, :] < s[:, None]
    pos = h_ptr[centres][:, None] + np.minimum(slot[None, :], s[:, None] - 1)
    members = h_idx[pos]  # (c, S), padded by repeating the last member
    Kl = np.zeros(c * S * d * S * d)

    def put(ci, la, lb, blocks):
        # flat positions of the d x d block (la, lb) of local matrix ci, shaped (c, S, d, S, d)
        base = ((ci * S + la) * d * S + lb) * d
        for x in range(d):
            for y in range(d):
                Kl[base + (x * d * S + y)] = blocks[..., x, y]

    # padded slots: identity, zero right-hand side
    pad_c, pad_l = np.nonzero(~valid)
    put(pad_c, pad_l, pad_l, np.eye(d))
    # blocks K[a, b] for a, b both in the neighbourhood (diagonal blocks included)
    inc_c, inc_l = np.nonzero(valid)
    a = members[inc_c, inc_l]
    deg = op.indptr[a + 1] - op.indptr[a]
    rep = np.repeat(np.arange(len(a)), deg)
    offset = np.r_[0, np.cumsum(deg)[:-1]]
    j = op.indptr[a][rep] + (np.arange(len(rep)) - offset[rep])
    b = op.indices[j].astype(np.int64)
    keys = inc_c.astype(np.int64) * n + a  # sorted: rows by centre, members ascending
    rc = inc_c[rep]
    query = rc.astype(np.int64) * n + b
    at = np.minimum(np.searchsorted(keys, query), len(keys) - 1)
    found = keys[at] == query
    row_start = np.r_[0, np.cumsum(s)[:-1]]
    sel = np.flatnonzero(found)
    put(rc[sel], inc_l[rep][sel], at[sel] - row_start[rc[sel]], op.blocks[j[sel]])
    rhs = np.where(valid[:, :, None, None], Bn[members], 0.0).reshape(c, d * S, k)
    Kl = Kl.reshape(c, d * S, d * S)
    # a neighbourhood covering the whole network is singular (translations): least squares
    whole = s >= n
    sol = np.empty_like(rhs)
    if (~whole).any():
        sol[~whole] = np.linalg.solve(Kl[~whole], rhs[~whole])
    if whole.any():
        sol[whole] = np.linalg.pinv(Kl[whole], hermitian=True) @ rhs[whole]
    centre_slot = np.searchsorted(keys, np.arange(c, dtype=np.int64) * n + centres) - row_start
    return sol.reshape(c, S, d, k)[np.arange(c), centre_slot]


def optimal_scaling(T0, B, X, KX, loadings=None):
    """Energies of the optimally scaled fields ``alpha X e``, one per flattened loading.

    ``loadings`` maps a name to ``e``, the loading's coordinates in the columns of ``X``
    (default: the named loadings of the moduli, :func:`granbounds.core.tensors.named_loadings`,
    for the unit loadings).

    The energy of ``alpha w`` is ``T0_e - 2 alpha b.w + alpha^2 w.K.w``, least at
    ``alpha = b.w / w.K.w``, where it is ``T0_e - (b.w)^2 / w.K.w`` (not divided by the area).

    Returns
    -------
    dict
        loading name -> (energy e.T.e of the scaled field, alpha).
    """
    if loadings is None:
        from ..core.tensors import named_loadings

        d = int(round(np.sqrt(len(T0))))
        loadings = {name: e for name, (_, e) in named_loadings(d).items()}
    out = {}
    for name, e in loadings.items():
        bw = float((B @ e) @ (X @ e))
        wkw = float((X @ e) @ (KX @ e))
        alpha = bw / wkw if wkw > 0 else 0.0
        out[name] = (float(e @ T0 @ e) - alpha * bw, alpha)
    return out


# ----------------------------------------------------------------------- block CG


class BlockCG:
    """Breakdown-free block preconditioned CG on ``K X = B`` (Ji & Li 2017, O'Leary 1980).

    The search block ``P`` is made K-orthonormal every step (eigen-decomposition of
    ``P^T K P``, dropping dependent directions), so ``alpha = P^T R`` and the energy tensor
    decreases by exactly ``alpha^T alpha``.
    """

    def __init__(self, op, B, X0, T0, area, precondition):
        self.op, self.T0, self.area = op, T0, area
        self.precondition = precondition
        self.X = X0  # updated in place
        self.R = B - op.apply(X0)
        self.energy = T0 - B.T @ self.X - self.X.T @ self.R  # A_cell * T, 4x4
        self.energy = 0.5 * (self.energy + self.energy.T)
        self.scale = max(float(np.abs(np.diag(T0)).max()), 1e-300)
        self.P = self._preconditioned(self.R)
        self.exhausted = False
        self.rank_history = []
        self._buffer = None

    def _preconditioned(self, R):
        # remove the null space of K (rigid translations, a constant potential): it carries
        # no energy
        return self.op.project_null(self.precondition(R))

    def step(self):
        if self.exhausted:
            return
        P = self.P
        Q = self.op.apply(P)
        G = P.T @ Q
        G = 0.5 * (G + G.T)
        d2 = np.diag(G)
        keep = d2 > 1e-24 * self.scale
        if not keep.any():
            self.exhausted = True
            return
        d = np.sqrt(d2[keep])
        Gs = G[np.ix_(keep, keep)] / np.outer(d, d)
        lam, V = np.linalg.eigh(Gs)
        good = lam > 1e-10 * lam.max()
        Tmat = np.zeros((len(d2), int(good.sum())))
        Tmat[keep] = (V[:, good] / np.sqrt(lam[good])) / d[:, None]
        self.rank_history.append(int(good.sum()))
        # the K-orthonormal block is P @ Tmat (Q @ Tmat its image); it is never formed,
        # its coefficients are folded into the small matrices instead
        alpha = Tmat.T @ (P.T @ self.R)
        step = Tmat @ alpha
        self.X += self._mul(P, step)
        self.R -= self._mul(Q, step)
        self.energy -= alpha.T @ alpha
        Z = self._preconditioned(self.R)
        Z -= self._mul(P, Tmat @ (Tmat.T @ (Q.T @ Z)))
        self.P = Z

    def _mul(self, X, T):
        """``X @ T`` into a buffer reused between steps (no fresh pages every step)."""
        if self._buffer is None or self._buffer.shape != (X.shape[0], T.shape[1]):
            self._buffer = np.empty((X.shape[0], T.shape[1]))
        return np.matmul(X, T, out=self._buffer)

    def release(self):
        """Drop the search state (residual, search block), keep the field and its energy."""
        self.R = self.P = self._buffer = None
        self.exhausted = True

    def tensor(self):
        return 0.5 * (self.energy + self.energy.T) / self.area


def amg_preconditioner(op):
    import pyamg

    A = op.K.tocsr()
    n, b = op.n_nodes, op.dim
    comps = range(b) if op.null_components is None else op.null_components
    null = np.zeros((b * n, len(comps)))
    for j, comp in enumerate(comps):
        null[comp::b, j] = 1.0
    ml = pyamg.smoothed_aggregation_solver(A, B=null, symmetry="hermitian")
    M = ml.aspreconditioner(cycle="V")

    def apply(R):
        return np.column_stack([M @ R[:, j] for j in range(R.shape[1])])

    return apply
