"""Kernels on many small blocks: products, energies, inverses and the block pattern of an
operator with ``b`` unknowns a node.

Everything here is vectorised over contacts or nodes; the blocks are ``d x d`` contact
matrices or ``b x b`` node blocks (``b = d`` without rotation, ``d + d(d-1)/2`` with it).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp


def apply_blocks(blocks, vectors):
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


def invert_spd_blocks(blocks):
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


def solve_blocks_from_springs(network, nodes, b, normals, c_normal, c_tangential):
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
    diag = network.node_blocks()[nodes]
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


def invert_blocks(blocks, rtol=1e-12):
    """Pseudo-inverses of symmetric positive semi-definite (n, b, b) blocks.

    Each block is scaled to a unit diagonal first (``S B S``, ``S = diag(B)^-1/2``) and its
    eigenvalues cut relative to the largest of the scaled block: the displacement and
    rotation entries of a block differ by the couple stiffness, and a cut on the unscaled
    block lost accuracy with it (4e-7 at a ratio of 1e8) and dropped the displacements from
    1e12 up.  Unknowns whose diagonal entry is below ``1e-12`` of the translations' (the
    first ``d`` unknowns, ``d = b`` for ``b <= 3``, else 3) are left out (zero rows and
    columns): a rotation that no spring resists at ``kt = k_omega = 0``.
    """
    b = blocks.shape[1]
    d = 2 if b == 3 else (3 if b == 6 else b)
    diag = np.einsum("nii->ni", blocks)
    ref = diag[:, :d].max(axis=1, keepdims=True)
    ref = np.where(ref > 0, ref, diag.max(axis=1, keepdims=True))
    live = diag > 1e-12 * ref
    scale = np.where(live, 1.0 / np.sqrt(np.where(live, diag, 1.0)), 0.0)
    scaled = blocks * scale[:, :, None] * scale[:, None, :]
    w, V = np.linalg.eigh(scaled)
    top = np.maximum(w.max(axis=1, keepdims=True), 1e-300)
    inv_w = np.where(w > rtol * top, 1.0 / np.where(w > 0, w, 1.0), 0.0)
    inv = np.einsum("nab,nb,ncb->nac", V, inv_w, V)
    return inv * scale[:, :, None] * scale[:, None, :]


@dataclass(frozen=True, eq=False)
class BlockPattern:
    """Sparsity of a node-block operator: b x b blocks at (tail, head), (head, tail), (i, i).

    ``order`` sorts the entries ``[off (tail, head); off (head, tail); diagonal]`` by block;
    ``starts`` are the first entries of every block (two bonds between the same two nodes
    share a block).
    """

    n_nodes: int
    order: np.ndarray
    starts: np.ndarray
    indices: np.ndarray  # block column of every block
    indptr: np.ndarray
    diagonal: np.ndarray  # block of every node's diagonal

    @classmethod
    def of(cls, n, tail, head):
        t, h = tail.astype(np.int64), head.astype(np.int64)
        loop = t == h
        t, h = t[~loop], h[~loop]
        key = np.concatenate([t * n + h, h * n + t, np.arange(n, dtype=np.int64) * (n + 1)])
        order = np.argsort(key, kind="stable")
        key = key[order]
        first = np.r_[True, key[1:] != key[:-1]]
        row, col = np.divmod(key[first], n)
        indptr = np.r_[0, np.cumsum(np.bincount(row, minlength=n))]
        return cls(
            n_nodes=n,
            order=order,
            starts=np.flatnonzero(first),
            indices=col.astype(np.int32 if n < 2**31 else np.int64),
            indptr=indptr,
            diagonal=np.flatnonzero(row == col),
        )

    def data(self, tail, head, elements):
        """(n_blocks, b, b) block values of ``sum_c`` (2b x 2b) ``elements[c]`` on
        ``[x_tail; x_head]`` (a bond to its own image adds all four blocks to its node)."""
        n = self.n_nodes
        b = elements.shape[1] // 2
        loop = tail == head
        diag = np.zeros((n, b, b))
        for i in range(b):
            for j in range(b):
                v = np.bincount(tail, elements[:, i, j], n) + np.bincount(
                    head, elements[:, b + i, b + j], n
                )
                if loop.any():
                    both = elements[loop, i, b + j] + elements[loop, b + i, j]
                    v += np.bincount(tail[loop], both, n)
                diag[:, i, j] = v
        off = elements[~loop] if loop.any() else elements
        entries = np.concatenate([off[:, :b, b:], off[:, b:, :b], diag])[self.order]
        if len(self.starts) == len(entries):  # no two bonds between the same two nodes
            return entries
        return np.add.reduceat(entries, self.starts, axis=0)

    def matrix(self, data):
        """CSR of block values ``data`` (n_blocks, b, b)."""
        n = data.shape[1] * self.n_nodes
        return sp.bsr_matrix((data, self.indices, self.indptr), shape=(n, n)).tocsr()
