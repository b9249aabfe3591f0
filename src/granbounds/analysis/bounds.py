"""Certified bounds beyond the paper: neighbourhood adjustment and block conjugate gradients.

The paper's bounds (eqs. 7, 8) hold for *every* admissible field: every displacement
fluctuation ``u`` of the particle network gives an upper bound on the strain-controlled
stiffness, every force-potential fluctuation ``phi`` of the polygon network a lower bound on the
stress-controlled stiffness (docs/theory/network.rst, moduli.rst).  This module builds a
hierarchy of ever better admissible fields on both networks and stops when the two sides meet:

1. **neighbourhood local adjustment**: the local problem of eqs. (21, 24) solved for a node
   together with its neighbours out to ``k`` rings (``k = 1``: the node alone, the paper's
   local adjustment), everything else held at the uniform field, keeping only the value at
   the centre node; the energy of the whole field (all nodes set at once) is the bound;
2. **optimal scaling**: ``alpha w`` is admissible for every ``alpha``; the best ``alpha``
   minimises the energy in closed form;
3. **block preconditioned conjugate gradients**, started from the local adjustment field, with
   the local adjustment (block Jacobi) as preconditioner, on all four unit loadings at once.
   Every iterate is admissible, so its energy is a rigorous bound.  Each step minimises the
   energy over the current (K-orthonormalised) search block for all loadings at once, so the
   error of the 4x4 trial tensor, ``T(X) - T(X_exact) = E^T K E / A`` with ``E`` the error of
   the fluctuations, decreases in the Loewner sense at every step (this holds step by step,
   whatever the loss of conjugacy in floating point) and the bounds of *every* loading
   combination improve at every iteration; in exact arithmetic the iterate minimises over
   the nested block Krylov spaces.

Which modulus is certified
--------------------------
A particle-network field gives the trial stiffness ``C_trial`` and a polygon-network field the
trial compliance ``D_trial`` (energy forms, docs/theory/moduli.rst) with
``inv(D_trial) <= Cfull <= C_trial`` (Loewner).  ``certified_lower`` / ``certified_upper``
bracket the **strain-controlled** modulus (``exact_strain`` of :func:`granbounds.analyze`,
``e . Cfull . e / 4``) as ``[e . inv(D_trial) . e / 4, e . C_trial . e / 4]``;
``certified_stress_lower`` / ``certified_stress_upper`` bracket the stress-controlled one
(``exact_stress``, ``1 / (e . Dfull . e)``) as ``[1 / (e . D_trial . e),
1 / (e . inv(C_trial) . e)]``.  The relative gap is ``(upper - lower) / lower``.
The ``local_*`` estimates are of the paper's kinds: ``local_upper_k*`` strain-controlled upper
bounds ``e . C . e / 4`` (eq. 7), ``local_lower_k*`` stress-controlled lower bounds
``1 / (e . D . e)`` (eq. 8), so ``local_*_k1`` equal the paper's ``local_upper`` /
``local_lower``.

The energy of a field ``X`` (2n x 4, one column per unit loading ``B_i``) is the quadratic
form (docs/theory/network.rst, ``b = -D^T M (A v)``)

    A_cell T(X) = T0 - b^T X - X^T b + X^T K X = T0 - b^T X - X^T r,      r = b - K X,

so the CG recurrence for ``r`` gives every iterate's 4x4 tensor for two small dot products;
the final tensors are evaluated again directly, contact by contact.
"""

from __future__ import annotations

import dataclasses
import json
import time
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
import scipy.sparse as sp

from ..errors import GranboundsError
from ..network.form import _invert_spd_blocks, block_energy, unit_loadings
from ..planar.faces import polygons
from .moduli import LOADINGS, Estimates, particle_network, polygon_network

#: Estimates of one modulus, in :attr:`CertifiedBounds.moduli`.
CERTIFIED = (
    "certified_lower",
    "certified_upper",
    "certified_stress_lower",
    "certified_stress_upper",
)

#: Loadings whose gap decides convergence (the brief: K and G).
#: Loadings whose gap must reach the target: every modulus the results report.
CONVERGE_ON = ("K", "G_pure", "G_simple", "G")

PRECONDITIONERS = ("local", "amg", "none")

#: Bytes allowed for one batch of dense neighbourhood matrices.
_BATCH_BYTES = 64 * 2**20


class CertificationError(GranboundsError, ValueError):
    """The bounds cannot be certified for this input (e.g. ``kt = 0``: no finite lower bound)."""


# --------------------------------------------------------------------------- operators


@dataclass(frozen=True, eq=False)
class BlockOperator:
    """``K = D^T M D`` of a :class:`~granbounds.network.form.Network` in lean block form.

    Attributes
    ----------
    K : scipy.sparse.bsr_matrix
        (dn, dn) with d x d blocks (d = 2, 3), duplicate edges between the same two nodes
        summed and self-loops (dangling contacts of the polygon network) dropped: they carry
        no energy.
    diagonal : (n,) int array
        Position of the diagonal block of every node in ``K.data``.
    jacobi : (n, d, d) array
        Inverses of the diagonal blocks ``(sum of M_c over the edges of the node)^-1`` (the
        local adjustment of eqs. 21, 24); pseudo-inverse where a block is singular.
    """

    n_nodes: int
    K: sp.bsr_matrix
    diagonal: np.ndarray
    jacobi: np.ndarray

    @property
    def dim(self):
        return self.K.blocksize[0]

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
        """Block-Jacobi step ``w_p = (sum M_c)^-1 r_p`` for (dn, k) ``R`` (eqs. 21, 24)."""
        return self._jacobi_matrix @ R


def block_operator(network):
    """Assemble :class:`BlockOperator` from the edges of ``network`` (vectorised).

    Memory: one sort of the ``2M + n`` block keys; the blocks are gathered once in sorted
    order (``32 (2M + n)`` bytes), duplicates summed only if there are any.
    """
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
    return BlockOperator(n_nodes=n, K=K, diagonal=diagonal, jacobi=_invert_blocks(diag))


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
    box : (d,) array
    strip : float
        Strip height in mean node spacings (in 3D: strips of square cross-section, ordered
        row by row within layers, both boustrophedon).
    """
    n = network.n_nodes
    if n < 2:
        return network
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


def _invert_blocks(blocks):
    """Inverse of (n, d, d) symmetric blocks; pseudo-inverse for the singular ones."""
    if blocks.shape[1] != 2:
        return _invert_spd_blocks(blocks)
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


def uniform_energy(network):
    """``T0 = sum_c (B_i v_c) . M_c . (B_j v_c)`` (d^2 x d^2, not divided by the area; eqs. 9,
    10)."""
    # (B_(ab) v)_x = delta_xa v_b  ->  T0[(ab),(cd)] = sum_c M_c[a, c] v_b v_d
    v, Mc = network.vectors, network.matrices
    d = v.shape[1]
    T0 = np.einsum("mac,mb,md->abcd", Mc, v, v).reshape(d * d, d * d)
    return 0.5 * (T0 + T0.T)


def field_energy(network, X, chunk=2**20):
    """d^2 x d^2 energy tensor of fluctuations ``X`` (dn, d^2) evaluated contact by contact.

    ``T_ij = (1/A) sum_c d_c(B_i) . M_c . d_c(B_j)`` with ``d_c = B_i v_c + w[head] - w[tail]``
    (docs/theory/moduli.rst), summed in chunks of contacts to bound the memory.
    """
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


def _tensor(T0, B, X, R, area):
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


def optimal_scaling(T0, B, X, KX):
    """Energies of the optimally scaled fields ``alpha X e``, one per flattened loading.

    The energy of ``alpha w`` is ``T0_e - 2 alpha b.w + alpha^2 w.K.w``, least at
    ``alpha = b.w / w.K.w``, where it is ``T0_e - (b.w)^2 / w.K.w`` (not divided by the area).

    Returns
    -------
    dict
        loading name -> (energy e.T.e of the scaled field, alpha).
    """
    out = {}
    for name, e in LOADINGS.items():
        bw = float((B @ e) @ (X @ e))
        wkw = float((X @ e) @ (KX @ e))
        alpha = bw / wkw if wkw > 0 else 0.0
        out[name] = (float(e @ T0 @ e) - alpha * bw, alpha)
    return out


# ----------------------------------------------------------------------- block CG


class _BlockCG:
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
        Z = self.precondition(R)
        project = getattr(self.op, "project_null", None)
        if project is not None:  # networks with 3 unknowns a node know their null space
            return project(Z)
        # remove the rigid translations (null space of K): they carry no energy
        n = self.op.n_nodes
        Zn = Z.reshape(n, self.op.dim, -1)
        Zn -= Zn.mean(axis=0, keepdims=True)
        return Z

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


def _amg_preconditioner(op):
    import pyamg

    A = op.K.tocsr()
    n, d = op.n_nodes, op.dim
    null = np.zeros((d * n, d))
    for comp in range(d):
        null[comp::d, comp] = 1.0
    ml = pyamg.smoothed_aggregation_solver(A, B=null, symmetry="hermitian")
    M = ml.aspreconditioner(cycle="V")

    def apply(R):
        return np.column_stack([M @ R[:, j] for j in range(R.shape[1])])

    return apply


# ------------------------------------------------------------------------- results


def _strain_moduli(C):
    return {name: float(e @ C @ e) / 4.0 for name, e in LOADINGS.items()}


def _stress_moduli(D):
    return {name: 1.0 / float(e @ D @ e) for name, e in LOADINGS.items()}


def _with_G(values):
    values = dict(values)
    values["G"] = 0.5 * (values["G_pure"] + values["G_simple"])
    return values


def _rel_gap(upper, lower):
    return (upper - lower) / lower if lower > 0 else float("inf")


@dataclass(frozen=True, eq=False)
class TensorBounds:
    """Loewner bounds ``C_lower = inv(D_trial) <= Cfull <= C_upper = C_trial`` (4x4).

    Components ordered 11, 12, 21, 22 (flattened 2x2 loadings, as :data:`UNIT_LOADINGS`).
    """

    C_lower: np.ndarray
    C_upper: np.ndarray
    D_trial: np.ndarray
    C_trial: np.ndarray

    def directional(self, theta, kind="strain"):
        """Bounds on the directional moduli along ``theta`` (radians).

        With ``n = (cos theta, sin theta)`` and ``e`` the flattened ``n n^T``:

        - ``kind="strain"``: the uniaxial-strain modulus ``e . Cfull . e`` (normal stress
          along n per unit strain along n, all other strains zero), bounded by
          ``[e . C_lower . e, e . C_upper . e]``;
        - ``kind="stress"``: the uniaxial-stress (Young-type) modulus ``1 / (e . Dfull . e)``
          (strain along n per unit stress along n, all other stresses zero), bounded by
          ``[1 / (e . D_trial . e), 1 / (e . inv(C_trial) . e)]``.

        Returns
        -------
        lower, upper : arrays shaped like ``theta``
        """
        theta = np.asarray(theta, float)
        c, s = np.cos(theta), np.sin(theta)
        e = np.stack([c * c, c * s, c * s, s * s], axis=-1)

        def form(T):
            return np.einsum("...i,ij,...j->...", e, T, e)

        if kind == "strain":
            return form(self.C_lower), form(self.C_upper)
        if kind == "stress":
            return 1.0 / form(self.D_trial), 1.0 / form(np.linalg.inv(self.C_trial))
        raise ValueError(f"kind must be 'strain' or 'stress', got {kind!r}")

    def to_json(self):
        return {
            "C_lower": self.C_lower.tolist(),
            "C_upper": self.C_upper.tolist(),
        }


@dataclass(frozen=True, eq=False)
class CertifiedBounds:
    """Certified and hierarchical bounds of one assembly.

    Attributes
    ----------
    moduli : dict
        Loading (``K``, ``G_pure``, ``G_simple``, ``G``) ->
        :class:`~granbounds.analysis.moduli.Estimates` (the type
        :func:`~granbounds.analysis.moduli.analyze`
        returns; attribute or key access):
        ``certified_lower``/``certified_upper`` (strain-controlled modulus),
        ``certified_stress_lower``/``certified_stress_upper`` (stress-controlled modulus),
        ``gap`` (relative, strain-controlled), ``local_upper_k{k}``/``local_lower_k{k}``
        (neighbourhood adjustment with ``k`` rings; ``k = 1`` is the paper's),
        ``local_upper_scaled``/``local_lower_scaled`` (optimally scaled local fields).
    history : list of dict
        Per CG iteration (0 = the local adjustment field): loading -> ``upper``, ``lower``,
        ``gap`` of the strain-controlled modulus.
    iterations : int
    converged : bool
        The gap of every loading in ``converge_on`` is below ``gap``
        (``diagnostics["target_met"]`` says it per loading).
    seconds : float
    tensor_bounds : TensorBounds
    gap_target : float
    diagnostics : dict
    """

    moduli: dict
    history: list
    iterations: int
    converged: bool
    seconds: float
    tensor_bounds: TensorBounds
    gap_target: float
    rings: tuple
    diagnostics: dict = field(default_factory=dict)

    def __repr__(self):
        gaps = " ".join(f"{k} {v['gap']:.2g}" for k, v in self.moduli.items())
        return (
            f"CertifiedBounds(gap target {self.gap_target:g}, "
            f"{'converged' if self.converged else 'NOT converged'} after {self.iterations} "
            f"iterations: {gaps})"
        )

    def summary(self):
        """A text table: certified interval, gap and the hierarchy of local bounds."""
        ks = [1, *self.rings]
        head = f"{'':8s} {'certified lower':>15s} {'certified upper':>15s} {'gap':>9s}"
        head += "".join(f" {'local k' + str(k):>19s}" for k in ks) + f" {'local scaled':>19s}"
        lines = [
            f"certified bounds (strain-controlled moduli), target gap {self.gap_target:g}: "
            f"{'converged' if self.converged else 'NOT converged'} after {self.iterations} "
            f"block-CG iterations, {self.seconds:.2f} s",
            head,
        ]
        for name, m in self.moduli.items():
            row = f"{name:8s} {m['certified_lower']:15.8f} {m['certified_upper']:15.8f}"
            row += f" {m['gap']:9.2e}"
            for k in ks:
                row += f" [{m[f'local_lower_k{k}']:8.5f},{m[f'local_upper_k{k}']:8.5f}]"
            row += f" [{m['local_lower_scaled']:8.5f},{m['local_upper_scaled']:8.5f}]"
            lines.append(row)
        return "\n".join(lines)

    def to_json(self):
        """Plain numbers, lists and dicts (``json.dumps`` works on it)."""
        out = {
            "gap_target": self.gap_target,
            "iterations": self.iterations,
            "converged": self.converged,
            "seconds": self.seconds,
            "rings": list(self.rings),
            "moduli": {k: dict(v) for k, v in self.moduli.items()},
            "history": self.history,
            "tensor_bounds": self.tensor_bounds.to_json(),
            "diagnostics": self.diagnostics,
        }
        return json.loads(json.dumps(_finite(out)))


def _finite(obj):
    """Non-finite floats (an infinite gap target) as None: strict JSON has no Infinity."""
    if isinstance(obj, dict):
        return {k: _finite(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_finite(v) for v in obj]
    if isinstance(obj, (float, np.floating)):
        return float(obj) if np.isfinite(obj) else None
    if isinstance(obj, np.integer):
        return int(obj)
    return obj


def _record(C, D):
    up = _with_G(_strain_moduli(C))
    lo = _with_G(_strain_moduli(np.linalg.inv(D)))
    return {
        name: {"upper": up[name], "lower": lo[name], "gap": _rel_gap(up[name], lo[name])}
        for name in up
    }


def certified_result(final, stress, local, scaled, tensors, run, diagnostics, times):
    """The :class:`CertifiedBounds` of a finished certification (2D, rotating, 3D).

    Parameters
    ----------
    final : dict
        Loading -> ``lower``, ``upper``, ``gap`` of the final strain-controlled moduli, in
        the order of the report.
    stress : (dict, dict)
        Loading -> stress-controlled modulus of the lower-side and upper-side trial tensors
        (``certified_stress_lower``/``_upper``).
    local : dict
        ``k`` -> (upper, lower) loading -> modulus of the neighbourhood local adjustment with
        ``k`` rings, ``k = 1`` first (eqs. 21, 24).
    scaled : tuple of dict
        Upper and lower loading -> modulus of the optimally scaled local fields.
    tensors : tuple
        ``(C_lower, C_trial, D_trial)``: the certified stiffness interval
        ``C_lower = D_trial^-1 <= C <= C_trial``.
    run : tuple
        ``(history, iterations, converged, gap_target, rings)``, as the attributes of
        :class:`CertifiedBounds`.
    diagnostics : dict
        Returned with ``"seconds": times`` appended.
    times : dict
        Seconds per stage; ``times["total"]`` is the run's.
    """
    history, iterations, converged, gap_target, rings = run
    stress_lo, stress_up = stress
    up_s, lo_s = scaled
    moduli = {}
    for name, m in final.items():
        values = {
            "certified_lower": m["lower"],
            "certified_upper": m["upper"],
            "gap": m["gap"],
            "certified_stress_lower": stress_lo[name],
            "certified_stress_upper": stress_up[name],
        }
        for k, (up, lo) in local.items():
            values[f"local_upper_k{k}"] = up[name]
            values[f"local_lower_k{k}"] = lo[name]
        values["local_upper_scaled"] = up_s[name]
        values["local_lower_scaled"] = lo_s[name]
        moduli[name] = Estimates(name, **values)
    C_lower, C_trial, D_trial = tensors
    tensor_bounds = TensorBounds(
        C_lower=C_lower, C_upper=C_trial, D_trial=D_trial, C_trial=C_trial
    )
    return CertifiedBounds(
        moduli=moduli,
        history=history,
        iterations=iterations,
        converged=converged,
        seconds=times["total"],
        tensor_bounds=tensor_bounds,
        gap_target=gap_target,
        rings=rings,
        diagnostics={**diagnostics, "seconds": times},
    )


def _iterate_pair(cg_up, cg_lo, record, history, done, callback, max_iter):
    """Step the block CGs of both networks together until ``done`` (or a stop).

    ``history`` holds the record of iteration 0 and gets one record per step; ``callback``
    (iteration, record) may return True to stop.  Returns ``(iterations, converged)``.
    """
    iterations = 0
    converged = done(history[-1])
    stop = callback is not None and bool(callback(0, history[-1]))
    while not (converged or stop) and iterations < max_iter:
        if cg_up.exhausted and cg_lo.exhausted:
            break
        cg_up.step()
        cg_lo.step()
        iterations += 1
        rec = record(cg_up.tensor(), cg_lo.tensor())
        history.append(rec)
        converged = done(rec)
        stop = callback is not None and bool(callback(iterations, rec))
    return iterations, converged


def iterate_certified(
    cg,
    record,
    lower,
    better,
    D_best,
    gap,
    converge_on,
    check_every,
    max_iter,
    callback,
    partner=None,
):
    """Block-CG steps of the upper side, the lower side evaluated only when it may pay.

    The lower side (a projection of the iterate's forces, the expensive part) is evaluated
    when the upper bounds alone would meet the target against the last lower bounds, when
    they move by less than a quarter of the target gap in one step, and at the latest every
    ``check_every`` steps; the better (rigorous) lower side is kept.  A ``partner`` (a block
    CG of the lower side, such as the 2D polygon network's) steps alongside: ``record`` then
    gets ``(D_best, partner.tensor())`` (both rigorous; it may take the better bound per
    loading), ``lower`` reads the partner's iterate itself, and since the partner's bounds
    stand in between evaluations, evaluations for settled upper bounds back off (1, 2, 4, ...
    steps apart, up to ``check_every``).

    Parameters
    ----------
    cg : _BlockCG
    record : callable
        ``(C, D) -> {loading: {"upper", "lower", "gap"}}``.
    lower : callable
        ``X -> D`` (trial compliance of the projected fields of the iterate ``X``).
    better : callable
        ``(D_new, D_old) -> bool``.
    D_best : array
        The lower side so far.
    gap, converge_on, check_every, max_iter, callback
        As in :func:`granbounds.spatial.bounds3d.certified_bounds_3d`.
    partner : _BlockCG, optional
        A lower-side block CG stepped with ``cg``.

    Returns
    -------
    history, iterations, D_best, n_lower, t_lower
        The records from iteration 0, the steps taken, the lower side kept, the number of
        lower-side evaluations and their seconds.
    """

    def exhausted():
        return cg.exhausted and (partner is None or partner.exhausted)

    def lower_side():
        return D_best if partner is None else (D_best, partner.tensor())

    history = [record(cg.tensor(), lower_side())]

    def done(rec):
        return all(rec[name]["gap"] <= gap for name in converge_on)

    t_lower, n_lower = 0.0, 0
    iterations, since = 0, 0
    final_seen = False  # the lower side has seen the upper side's last iterate
    wait = 1  # steps between evaluations for settled upper bounds
    converged = done(history[-1])
    stop = callback is not None and bool(callback(0, history[-1]))
    while not (converged or stop) and iterations < max_iter and not exhausted():
        cg.step()
        if partner is not None:
            partner.step()
        iterations += 1
        since += 1
        rec = record(cg.tensor(), lower_side())
        # the upper bounds have (nearly) stopped moving: time to see where the lower are
        settling = all(
            history[-1][name]["upper"] - rec[name]["upper"] <= 0.25 * gap * rec[name]["upper"]
            for name in converge_on
        ) and (since >= wait)
        fresh = not final_seen  # an iterate has changed since the last evaluation
        if fresh and (done(rec) or settling or since >= check_every or cg.exhausted):
            final_seen = exhausted()
            if partner is not None:
                wait = min(2 * wait, check_every)
            tl = time.perf_counter()
            D_new = lower(cg.X)
            t_lower += time.perf_counter() - tl
            n_lower += 1
            since = 0
            # keep the better lower side: the tensors need not be ordered (both rigorous)
            if better(D_new, D_best):
                D_best = D_new
            rec = record(cg.tensor(), lower_side())
        history.append(rec)
        converged = done(rec)
        stop = callback is not None and bool(callback(iterations, rec))
    return history, iterations, D_best, n_lower, t_lower


def certified_bounds(
    assembly,
    gap=1e-3,
    kn=None,
    kt=None,
    rings=(2, 3),
    max_iter=None,
    callback=None,
    precondition="local",
    converge_on=CONVERGE_ON,
    check_planar=True,
):
    """Bounds on the effective moduli certified to a relative gap.

    Parameters
    ----------
    assembly : Assembly
    gap : float
        Target relative gap ``(upper - lower) / lower`` of the strain-controlled modulus of
        every loading in ``converge_on``.  ``gap = inf`` stops at the local fields.
    kn, kt : float or (M,) array, optional
        Override the contact stiffnesses of the assembly.
    rings : tuple of int
        Neighbourhood sizes ``k >= 2`` of the neighbourhood local adjustment to report (the
        paper's ``k = 1`` is always computed).
    max_iter : int, optional
        Largest number of CG iterations (default ``20 sqrt(n_particles) + 200``).
    callback : callable, optional
        ``callback(iteration, record)`` after every iteration, ``record`` as an entry of
        :attr:`CertifiedBounds.history`; return True to stop.
    precondition : {"local", "amg", "none"}
        Block-Jacobi (the local adjustment, eqs. 21, 24), pyamg smoothed aggregation, or none.
    converge_on : tuple of str
        Loadings whose gap decides convergence.
    check_planar : bool
        Run the geometric crossing test of the contacts (:func:`granbounds.polygons`).

    Returns
    -------
    CertifiedBounds

    Raises
    ------
    CertificationError
        ``kt = 0`` on some contact (the compliance is infinite, no lower bound, eq. 8), or a
        bad parameter.
    TopologyError
        The contact network is not planar or does not span the cell.
    """
    if assembly.dim == 3:
        from ..spatial.bounds3d import certified_bounds_3d

        return certified_bounds_3d(
            assembly, gap=gap, kn=kn, kt=kt, rings=rings, max_iter=max_iter,
            callback=callback, precondition=precondition,
            converge_on=("K", "G") if converge_on == CONVERGE_ON else converge_on,
        )  # fmt: skip
    t_start = time.perf_counter()
    rings = check_arguments(gap, precondition, rings)
    unknown = [c for c in converge_on if c not in ("K", "G", *LOADINGS)]
    if unknown:
        raise CertificationError(f"unknown loading(s) in converge_on: {unknown}")
    times = {}
    if kn is not None or kt is not None:
        assembly = assembly.with_stiffness(kn=kn, kt=kt)
    assembly = assembly.in_cell_units()  # scale-free: the moduli do not change
    pruned, removal = assembly.without_rattlers(check_planar=check_planar)
    kn_c, kt_c = pruned.contact_stiffness()
    if not (kt_c > 0).all():
        bad = int(np.argmax(~(kt_c > 0)))
        raise CertificationError(
            f"kt = {kt_c[bad]} on contact {bad} (of the pruned assembly): the contact compliance "
            "1/kt is infinite, so no equilibrated force field has finite energy and there is "
            "no lower bound (eq. 8); certified bounds need kt > 0 on every contact"
        )
    faces = polygons(pruned, check_planar=check_planar)
    times["topology"] = time.perf_counter() - t_start

    sides = {}
    local_tensors = {}
    scaled = {}
    for side in ("upper", "lower"):
        t = time.perf_counter()
        if side == "upper":
            net = spatially_ordered(particle_network(pruned), pruned.x, pruned.box)
        else:
            net = spatially_ordered(polygon_network(pruned, faces), faces.centres, pruned.box)
        op = block_operator(net)
        B = network_rhs(net)
        T0 = uniform_energy(net)
        times[f"{side}_assembly"] = time.perf_counter() - t
        t = time.perf_counter()
        X1 = op.local_adjustment(B)
        KX1 = op.apply(X1)
        local_tensors[(side, 1)] = _tensor(T0, B, X1, B - KX1, net.area)
        scaled[side] = optimal_scaling(T0, B, X1, KX1)
        for k in rings:
            Xk = neighbourhood_adjustment(op, B, k)
            local_tensors[(side, k)] = _tensor(T0, B, Xk, B - op.apply(Xk), net.area)
            del Xk
        times[f"{side}_rings"] = time.perf_counter() - t
        if precondition == "local":
            prec = op.local_adjustment
        elif precondition == "amg":
            t = time.perf_counter()
            prec = _amg_preconditioner(op)
            times[f"{side}_amg_setup"] = time.perf_counter() - t
        else:
            prec = lambda R: R.copy()  # noqa: E731
        # keep the polygon network for the final evaluation, not the faces it came from;
        # the particle network is cheap to rebuild (memory at 10^7 particles)
        sides[side] = (net if side == "lower" else None, _BlockCG(op, B, X1, T0, net.area, prec))
        del X1, KX1, B, net
    n_polygons = faces.n_polygons
    del faces

    if max_iter is None:
        max_iter = int(20 * np.sqrt(pruned.n_particles)) + 200
    cg_up, cg_lo = sides["upper"][1], sides["lower"][1]
    history = [_record(cg_up.tensor(), cg_lo.tensor())]

    def done(rec):
        return all(rec[name]["gap"] <= gap for name in converge_on)

    t = time.perf_counter()
    iterations, converged = _iterate_pair(cg_up, cg_lo, _record, history, done, callback, max_iter)
    times["cg"] = time.perf_counter() - t

    # final fields: direct evaluation, contact by contact
    t = time.perf_counter()
    exhausted = {"upper": cg_up.exhausted, "lower": cg_lo.exhausted}
    for cg in (cg_up, cg_lo):
        cg.release()
    D_trial = field_energy(sides["lower"][0], cg_lo.X)
    del sides
    C_trial = field_energy(
        spatially_ordered(particle_network(pruned), pruned.x, pruned.box), cg_up.X
    )
    times["final_evaluation"] = time.perf_counter() - t
    recurrence_error = max(
        float(np.abs(C_trial - cg_up.tensor()).max() / np.abs(C_trial).max()),
        float(np.abs(D_trial - cg_lo.tensor()).max() / np.abs(D_trial).max()),
    )
    final = _record(C_trial, D_trial)
    converged = done(final)
    stress_lo = _with_G(_stress_moduli(D_trial))
    stress_up = _with_G(_stress_moduli(np.linalg.inv(C_trial)))
    local = {
        k: (
            _with_G(_strain_moduli(local_tensors[("upper", k)])),
            _with_G(_stress_moduli(local_tensors[("lower", k)])),
        )
        for k in (1, *rings)
    }
    area = pruned.area
    up_s = _with_G({m: v[0] / (4.0 * area) for m, v in scaled["upper"].items()})
    lo_s = _with_G({m: area / v[0] for m, v in scaled["lower"].items()})

    times["total"] = time.perf_counter() - t_start
    diagnostics = {
        "n_particles": pruned.n_particles,
        "n_contacts": pruned.n_contacts,
        "n_polygons": n_polygons,
        "removed": removal.to_dict(),
        "precondition": precondition,
        "converge_on": list(converge_on),
        "target_met": {name: bool(m["gap"] <= gap) for name, m in final.items()},
        "energy_recurrence_error": recurrence_error,
        "scaling_alpha": {
            side: {m: v[1] for m, v in scaled[side].items()} for side in ("upper", "lower")
        },
        "block_rank": {"upper": cg_up.rank_history[-1:], "lower": cg_lo.rank_history[-1:]},
        "exhausted": exhausted,
    }
    run = (history, iterations, converged, float(gap), rings)
    tensors = (np.linalg.inv(D_trial), C_trial, D_trial)
    stress = (stress_lo, stress_up)
    return certified_result(final, stress, local, (up_s, lo_s), tensors, run, diagnostics, times)


# ------------------------------------------------------------- rotating particles


@dataclass(frozen=True, eq=False)
class RotatingBlockOperator:
    """``K`` of a network of ``b`` unknowns a node (displacement and rotation) for
    :class:`_BlockCG`: the product, the b x b block-Jacobi step (the local adjustment with
    rotation, eq. 21) and the projection off the null space.  ``b = 3`` for a
    :class:`~granbounds.planar.rotation.RotatingNetwork` (translations of the particle
    network, a constant moment potential of the polygon network), ``b = 6`` for rotating
    spheres (the rigid translations)."""

    n_nodes: int
    K: sp.csr_matrix
    jacobi: np.ndarray  # (n, b, b) pseudo-inverses of the diagonal blocks
    null_components: tuple  # which of the b unknowns have a constant null mode

    def apply(self, X):
        return self.K @ X

    def local_adjustment(self, R):
        k, b = R.shape[1], self.jacobi.shape[1]
        r = R.reshape(self.n_nodes, b, k)
        return np.einsum("nab,nbk->nak", self.jacobi, r).reshape(-1, k)

    def project_null(self, Z):
        Zn = Z.reshape(self.n_nodes, self.jacobi.shape[1], -1)
        c = list(self.null_components)
        Zn[:, c] -= Zn[:, c].mean(axis=0, keepdims=True)
        return Z


def _rotating_side(net, weight, loadings, null_components, start):
    """Block CG state on one rotating network, started from ``start`` (4, 3n)."""
    from ..planar.rotation_statics import invert_blocks

    op = RotatingBlockOperator(
        n_nodes=net.n_nodes,
        K=net.operator(weight),
        jacobi=invert_blocks(net.diagonal_blocks(weight)),
        null_components=null_components,
    )
    B = np.ascontiguousarray(net.rhs(loadings, weight).T)
    d0 = net.uniform_values(loadings)
    T0 = net.area * net.energy_form(d0, d0, weight)
    T0 = 0.5 * (T0 + T0.T)
    X0 = np.ascontiguousarray(start.T)
    KX0 = op.apply(X0)
    local = _tensor(T0, B, X0, B - KX0, net.area)
    scaled = optimal_scaling(T0, B, X0, KX0)
    return _BlockCG(op, B, X0.copy(), T0, net.area, op.local_adjustment), local, scaled


def _sym_inverse(T):
    """Inverse on the symmetric 2x2 matrices of a 4x4 form (components 11, 12, 21, 22)."""
    from ..planar.rotation_statics import SYMMETRIC_PROJECTOR as P

    return np.linalg.pinv(P @ T @ P, hermitian=True, rcond=1e-12)


class _ProjectedLowerSide:
    """The projected lower side of :func:`certified_bounds_rotating` (its docstring).

    :meth:`lower` takes the particle side's iterate ``X`` (3N, 4) and returns a trial
    compliance (4 x 4 on ``sym(B_i)``): that of the best admissible wrench fields in the span
    of the minimum-norm ones, the projected wrenches of ``X``, the polygon side's fields (from
    ``cg_lo``, admissible as they are) and the best fields so far, Loewner-below each of them
    (so every lower bound only improves).  The projection (a factorisation and a few solves)
    is built at the first call at which the polygon side, at the rate its gap has shrunk
    since the last call, would need more than ``horizon`` further iterations to meet the
    target; until then a call returns the polygon side's own tensor.
    """

    def __init__(self, pruned, kn_c, kt_c, k_omega, solver, dual, cg_up, cg_lo, gap_of, horizon):
        self.pruned, self.kn_c, self.kt_c = pruned, kn_c, kt_c
        self.k_omega, self.solver, self.area, self.dual = k_omega, solver, pruned.area, dual
        self.cg_up, self.cg_lo = cg_up, cg_lo
        self.gap_of, self.horizon = gap_of, horizon
        self.proj = None
        self.seen = None  # the steps of both sides at the last evaluation
        self.evaluations = 0
        self.seconds = 0.0
        self.last = (0, gap_of(cg_up.tensor(), cg_lo.tensor()))  # polygon steps, its gap

    def _needed(self):
        """Whether the polygon side is too slow to meet the target within ``horizon``."""
        steps, gap = (
            len(self.cg_lo.rank_history),
            self.gap_of(self.cg_up.tensor(), self.cg_lo.tensor()),
        )
        (steps0, gap0), self.last = self.last, (steps, gap)
        if gap <= 1.0:  # the target is met (``gap_of`` is relative to it)
            return False
        if steps <= steps0 or not gap < gap0:
            return True  # no progress to extrapolate
        rate = np.log(gap0 / gap) / (steps - steps0)  # per iteration
        return bool(np.log(gap) / rate > self.horizon)

    def _build(self):
        from ..network.form import contact_matrices
        from ..network.statics import complementary_energy_tensor
        from ..network.wrenches import WrenchProjector, wrench_compliances
        from ..planar.rotation import RotatingDisks
        from ..planar.rotation_statics import SYMMETRIC_PROJECTOR

        t = time.perf_counter()
        self.disks = RotatingDisks.from_assembly(self.pruned)
        self.proj = WrenchProjector(self.disks, self.k_omega, solver=self.solver)
        C = contact_matrices(self.pruned.normals, 1.0 / self.kn_c, 1.0 / self.kt_c)
        self.compliance = wrench_compliances(self.disks, C, self.k_omega)
        self.base = self.proj.minimum_norm(SYMMETRIC_PROJECTOR)  # (4, M, 3): sym(B_i)
        self.base_energy = complementary_energy_tensor(self.base, self.compliance, self.area)
        self.best = self.base
        self.residuals = [self.proj.residual(self.base)]
        self.seconds = time.perf_counter() - t

    def lower(self, X):
        from ..network.form import UNIT_LOADINGS
        from ..network.statics import ritz_lower
        from ..network.wrenches import contact_wrenches
        from ..planar.rotation_statics import SYMMETRIC_LOADINGS

        if self.proj is None:
            if not self._needed():
                return self.cg_lo.tensor()
            self._build()
        k = len(UNIT_LOADINGS)
        wr = contact_wrenches(self.disks, np.ascontiguousarray(X.T), self.k_omega, UNIT_LOADINGS)
        polygon_side = self.dual.edge_values(
            np.ascontiguousarray(self.cg_lo.X.T), SYMMETRIC_LOADINGS
        )
        directions = np.concatenate(
            [
                self.proj.project(wr, np.zeros((k, 4))),
                polygon_side - self.base,
                self.best - self.base,
            ]
        )
        self.best, D = ritz_lower(
            self.base, directions, self.compliance, self.area, self.base_energy
        )
        self.residuals.append(self.proj.residual(self.best))
        self.evaluations += 1
        self.seen = self._steps()
        return D

    def _steps(self):
        return (len(self.cg_up.rank_history), len(self.cg_lo.rank_history))

    def current(self):
        """Whether the last evaluation saw the last iterates of both sides."""
        return self.seen == self._steps()

    def diagnostics(self):
        if self.proj is None:
            return {"lower_evaluations": 0, "projection": "not needed"}
        return {
            "lower_evaluations": self.evaluations,
            "projection_solver": self.proj.method,
            "force_residual": float(max(r[0] for r in self.residuals)),
            "moment_residual": float(max(r[1] for r in self.residuals)),
        }


def certified_bounds_rotating(
    assembly,
    k_omega,
    gap=1e-3,
    kn=None,
    kt=None,
    max_iter=None,
    callback=None,
    converge_on=CONVERGE_ON,
    check_planar=True,
    solver="auto",
    check_every=25,
    project=True,
):
    """Bounds on the moduli of rotating particles (eq. 6) certified to a relative gap.

    Block preconditioned CG (block Jacobi with the 3x3 node blocks, i.e. the local
    adjustment with rotation) on both rotating networks at once: the particle network
    ``(u, omega)`` (upper bounds, eq. 7) and the polygon network of force and moment
    potentials ``(phi, psi)`` (lower bounds, eq. 8 with couples,
    :mod:`granbounds.planar.rotation_statics`), started from the local adjustment fields.
    Every iterate is admissible, so every bound is rigorous.

    The polygon side alone converges slowly at small ``k_omega``: its couples have the
    compliance ``1/k_omega``, and it needed over 1,000 iterations for a gap of 1e-3 at
    ``k_omega/(kn R^2) = 1e-3`` on 1,860 disks (where the particle side takes 50).  So the
    lower side also projects the particle side's contact wrenches ``(S_c delta_c, k_omega
    rho_c)`` onto the admissible ones (:class:`granbounds.network.wrenches.WrenchProjector`,
    one factorisation of the rotating network with ``kt = kn``, exact tree correction) and
    takes the best field in their span, that of the minimum-norm admissible fields, the
    polygon iterate's and the best so far (a Ritz step,
    :func:`granbounds.network.statics.ritz_lower`), evaluated sparingly as in 3D
    (:func:`iterate_certified`): when the upper bounds alone would meet the target or have
    settled (then 1, 2, 4, ... iterations apart), and at the latest every ``check_every``
    iterations; between evaluations the polygon side's bounds count too (the better one per
    loading).  The projection is built only when it is needed: at the first evaluation at
    which the polygon side, at the rate its gap has been shrinking, would take more than
    ``check_every`` further iterations; with stiff couples it never is, and the run is the
    polygon side's own.

    The lower sides carry only symmetric stresses, so their trial compliances are inverted
    on the symmetric matrices (the strain side annihilates the antisymmetric one: a rigid
    rotation of the cell costs nothing).  Same result object as :func:`certified_bounds` (no
    ring bounds): ``local_lower_k1`` is :func:`granbounds.planar.rotation.analyze_rotating`'s
    ``local_lower``; ``local_upper_k1`` is the block-Jacobi step from ``u = 0, omega = 0``
    (eq. 21 with rotation, without the common rotation of ``analyze_rotating``'s uniform
    field, so it can lie slightly above its ``local_upper``).

    Parameters
    ----------
    assembly : Assembly
    k_omega : float
        Couple stiffness, ``0 < k_omega <= inf``.  At ``inf`` the non-rotating certified
        bounds are run and their trial tensors turned into those of the rotating limit: the
        one common rotation relaxes the antisymmetric strain (a Schur complement of
        ``C_trial``, still an upper bound), the stress side keeps only symmetric stresses
        (``D_trial`` on them, still a lower bound); both only tighten the bracket.
    gap, kn, kt, max_iter, callback, converge_on, check_planar
        As for :func:`certified_bounds`.
    solver : str
        Sparse solver back end of the wrench projection (:mod:`granbounds.network.solve`).
    check_every : int
        Largest number of iterations between two evaluations of the projected lower side.
    project : bool
        Use the projected lower side (default); False keeps the polygon side alone (no
        factorisation, slow at small ``k_omega``).

    Returns
    -------
    CertifiedBounds
        ``diagnostics["lower_side"]`` says which lower side gave the final bounds,
        ``"lower_evaluations"`` how often the projection was evaluated and
        ``"force_residual"`` / ``"moment_residual"`` the equilibrium residuals of the
        projected fields.

    Raises
    ------
    CertificationError
        ``k_omega <= 0``, ``kt = 0`` on some contact, or a bad parameter.
    """
    from ..core.limits import check_k_omega_range
    from ..network.form import UNIT_LOADINGS
    from ..planar.rotation import RotatingNetwork, _check_k_omega
    from ..planar.rotation_statics import (
        SYMMETRIC_LOADINGS,
        local_step,
        rotating_polygon_network,
        uniform_moment_potentials,
    )

    t_start = time.perf_counter()
    k_omega = _check_k_omega(k_omega)
    if k_omega == np.inf:
        return _certified_infinite_couple_stiffness(
            assembly, gap, kn, kt, max_iter, callback, converge_on, check_planar
        )
    if not k_omega > 0:
        raise CertificationError(
            "certified bounds with rotation need k_omega > 0: at k_omega = 0 no "
            "couple-carrying field has finite complementary energy (eq. 8)"
        )
    if not gap > 0:
        raise CertificationError(f"gap must be > 0, got {gap!r}")
    unknown = [c for c in converge_on if c not in ("K", "G", *LOADINGS)]
    if unknown:
        raise CertificationError(f"unknown loading(s) in converge_on: {unknown}")
    if kn is not None or kt is not None:
        assembly = assembly.with_stiffness(kn=kn, kt=kt)
    pruned, removal = assembly.without_rattlers()
    kn_c, kt_c = pruned.contact_stiffness()
    if not (kt_c > 0).all():
        bad = int(np.argmax(~(kt_c > 0)))
        raise CertificationError(
            f"kt = {kt_c[bad]} on contact {bad} (of the pruned assembly): the contact compliance "
            "1/kt is infinite, so there is no lower bound (eq. 8); certified bounds need kt > 0"
        )
    check_k_omega_range(pruned, k_omega)
    faces = polygons(pruned, check_planar=check_planar)
    times = {"topology": time.perf_counter() - t_start}
    t = time.perf_counter()
    primal = RotatingNetwork.from_assembly(pruned)
    dual = rotating_polygon_network(pruned, faces)
    n = primal.n_dofs
    # start the particle side from the paper's local adjustment with rotation (u = 0,
    # omega = 0 neighbours), the polygon side from the local adjustment about the uniform
    # stress with the best moment potentials
    b_up = primal.rhs(UNIT_LOADINGS, k_omega)
    start_up = local_step(primal.diagonal_blocks(k_omega), b_up)
    del b_up
    w = 1.0 / k_omega
    uniform = uniform_moment_potentials(dual, SYMMETRIC_LOADINGS)
    b_lo = dual.rhs(SYMMETRIC_LOADINGS, w)
    start_lo = uniform + local_step(dual.diagonal_blocks(w), b_lo - uniform @ dual.operator(w).T)
    del b_lo
    cg_up, local_up, scaled_up = _rotating_side(primal, k_omega, UNIT_LOADINGS, (0, 1), start_up)
    cg_lo, local_lo, scaled_lo = _rotating_side(dual, w, SYMMETRIC_LOADINGS, (2,), start_lo)
    times["assembly"] = time.perf_counter() - t

    def record(C, D):
        # D: one trial compliance, or several (each rigorous): the best bound per loading
        up = _with_G(_strain_moduli(C))
        los = [
            _with_G(_strain_moduli(_sym_inverse(Di)))
            for Di in (D if isinstance(D, tuple) else (D,))
        ]
        lo = {name: max(x[name] for x in los) for name in up}
        return {
            name: {"upper": up[name], "lower": lo[name], "gap": _rel_gap(up[name], lo[name])}
            for name in up
        }

    if max_iter is None:
        max_iter = int(20 * np.sqrt(pruned.n_particles)) + 200
    projection = None
    if project:
        projection = _ProjectedLowerSide(
            pruned,
            kn_c,
            kt_c,
            k_omega,
            solver,
            dual,
            cg_up,
            cg_lo,
            lambda C, D: max(record(C, D)[name]["gap"] for name in converge_on) / gap,
            horizon=check_every,
        )
        t = time.perf_counter()
        history, iterations, D_trial, n_lower, t_lower = iterate_certified(
            cg_up,
            record,
            projection.lower,
            lambda new, old: True,  # each evaluation is Loewner-below the last
            cg_lo.tensor(),  # iteration 0: the polygon side's local field
            gap,
            converge_on,
            check_every,
            max_iter,
            callback,
            partner=cg_lo,
        )
        if projection.proj is not None and not projection.current():
            D_trial = projection.lower(cg_up.X)  # the last iterates of both sides
        times["projection_setup"] = projection.seconds
        times["lower_evaluations"] = t_lower - projection.seconds
    else:  # the polygon side alone: no factorisation
        history = [record(cg_up.tensor(), cg_lo.tensor())]
        t = time.perf_counter()

        def done(rec):
            return all(rec[name]["gap"] <= gap for name in converge_on)

        iterations, _ = _iterate_pair(cg_up, cg_lo, record, history, done, callback, max_iter)
    times["cg"] = time.perf_counter() - t
    exhausted = {"upper": cg_up.exhausted, "lower": cg_lo.exhausted}
    for cg in (cg_up, cg_lo):
        cg.release()
    # final fields: direct evaluation, contact by contact (the projected side's already are)
    d = primal.edge_values(np.ascontiguousarray(cg_up.X.T), UNIT_LOADINGS)
    C_trial = primal.energy_form(d, d, k_omega)
    d = dual.edge_values(np.ascontiguousarray(cg_lo.X.T), SYMMETRIC_LOADINGS)
    D_dual = dual.energy_form(d, d, w)
    del d
    C_trial, D_dual = 0.5 * (C_trial + C_trial.T), 0.5 * (D_dual + D_dual.T)
    recurrence_error = max(
        float(np.abs(C_trial - cg_up.tensor()).max() / np.abs(C_trial).max()),
        float(np.abs(D_dual - cg_lo.tensor()).max() / np.abs(D_dual).max()),
    )
    if projection is None or projection.proj is None:
        D_trial = D_dual
    final = record(C_trial, D_trial)
    converged = all(final[name]["gap"] <= gap for name in converge_on)
    stress_lo = _with_G(_stress_moduli(D_trial))
    stress_up = _with_G(_stress_moduli(_sym_inverse(C_trial)))
    local = {1: (_with_G(_strain_moduli(local_up)), _with_G(_stress_moduli(local_lo)))}
    area = pruned.area
    up_s = _with_G({m: v[0] / (4.0 * area) for m, v in scaled_up.items()})
    lo_s = _with_G({m: area / v[0] for m, v in scaled_lo.items()})
    times["total"] = time.perf_counter() - t_start
    diagnostics = {
        "k_omega": k_omega,
        "n_particles": pruned.n_particles,
        "n_contacts": pruned.n_contacts,
        "n_polygons": faces.n_polygons,
        "n_unknowns": {"upper": n, "lower": dual.n_dofs},
        "target_met": {name: bool(m["gap"] <= gap) for name, m in final.items()},
        "removed": removal.to_dict(),
        "precondition": "local",
        "converge_on": list(converge_on),
        "energy_recurrence_error": recurrence_error,
        "exhausted": exhausted,
        "lower_side": (
            "polygon network of force and moment potentials (block CG, no factorisation)"
            if projection is None or projection.proj is None
            else "Ritz step over the projected particle-side wrenches "
            "(granbounds.network.wrenches) and the polygon network's fields"
        ),
    }
    if projection is not None:
        diagnostics.update(projection.diagnostics())
    run = (history, iterations, converged, float(gap), ())
    tensors = (_sym_inverse(D_trial), C_trial, D_trial)
    stress = (stress_lo, stress_up)
    return certified_result(final, stress, local, (up_s, lo_s), tensors, run, diagnostics, times)


def _certified_infinite_couple_stiffness(
    assembly, gap, kn, kt, max_iter, callback, converge_on, check_planar
):
    """:func:`certified_bounds_rotating` at ``k_omega = inf`` from the non-rotating run."""
    cert = certified_bounds(
        assembly,
        gap=gap,
        kn=kn,
        kt=kt,
        rings=(),
        max_iter=max_iter,
        callback=callback,
        converge_on=converge_on,
        check_planar=check_planar,
    )
    C, D = cert.tensor_bounds.C_trial, cert.tensor_bounds.D_trial
    w = np.array([0.0, -1.0, 1.0, 0.0])  # a rigid rotation: the common rotation relaxes it
    Cw = C @ w
    C_rot = C - np.outer(Cw, Cw) / float(w @ Cw)
    C_rot = 0.5 * (C_rot + C_rot.T)
    C_low = _sym_inverse(D)
    up, lo = _with_G(_strain_moduli(C_rot)), _with_G(_strain_moduli(C_low))
    stress_lo = _with_G(_stress_moduli(D))
    stress_up = _with_G(_stress_moduli(_sym_inverse(C_rot)))
    return relaxed_result(
        cert,
        (up, lo, stress_lo, stress_up),
        (C_low, C_rot, D),
        gap,
        converge_on,
        "non-rotating certified bounds",
    )


def relaxed_result(cert, values, tensors, gap, converge_on, source):
    """``cert`` with its certified moduli and tensors replaced (the ``k_omega = inf`` limits).

    Parameters
    ----------
    cert : CertifiedBounds
    values : tuple of dict
        ``(upper, lower, stress_lower, stress_upper)`` loading -> modulus.
    tensors : tuple
        ``(C_lower, C_upper, D_trial)``.
    gap : float
    converge_on : tuple of str
    source : str
        What the bounds were computed from (``diagnostics["from"]``).
    """
    up, lo, stress_lo, stress_up = values
    C_low, C_up, D = tensors
    moduli = {}
    for name, m in cert.moduli.items():
        moduli[name] = {
            **m,
            "certified_lower": lo[name],
            "certified_upper": up[name],
            "gap": _rel_gap(up[name], lo[name]),
            "certified_stress_lower": stress_lo[name],
            "certified_stress_upper": stress_up[name],
        }
    diagnostics = {
        **cert.diagnostics,
        "k_omega": "inf",
        "from": source,
        "target_met": {name: bool(m["gap"] <= gap) for name, m in moduli.items()},
    }
    return dataclasses.replace(
        cert,
        moduli={name: Estimates(name, **values) for name, values in moduli.items()},
        converged=all(moduli[name]["gap"] <= gap for name in converge_on),
        tensor_bounds=TensorBounds(C_lower=C_low, C_upper=C_up, D_trial=D, C_trial=C_up),
        diagnostics=diagnostics,
    )


def require_tangential_stiffness(kt_c, fields="equilibrated force field"):
    """Raise :class:`CertificationError` unless ``kt > 0`` on every contact (eq. 8)."""
    if not (kt_c > 0).all():
        bad = int(np.argmax(~(kt_c > 0)))
        raise CertificationError(
            f"kt = {kt_c[bad]} on contact {bad} (of the pruned assembly): the contact compliance "
            f"1/kt is infinite, so no {fields} has finite energy and there is no lower bound "
            "(eq. 8); certified bounds need kt > 0 on every contact"
        )


def check_arguments(gap, precondition, rings):
    """Validate the common arguments of the certified bounds; the rings as a tuple of ints."""
    if not gap > 0:
        raise CertificationError(f"gap must be > 0, got {gap!r}")
    if precondition not in PRECONDITIONERS:
        raise CertificationError(
            f"precondition must be one of {', '.join(PRECONDITIONERS)}, got {precondition!r}"
        )
    rings = tuple(int(k) for k in rings)
    if any(k < 2 for k in rings):
        raise CertificationError(f"rings must all be >= 2 (k = 1 is always computed), got {rings}")
    return rings
