"""The one network form behind both variational principles (docs/theory/network.rst).

An edge ``c`` from node ``tail[c]`` to node ``head[c]`` carries the value::

    d_c = (A v_c, s_c . A v_c) + G_c [x_tail; x_head]
    W   = 1/2 sum_c d_c[:d] . M_c . d_c[:d] + (weight / 2) sum_c |d_c[d:d+r]|^2

For the particle network (primal) nodes are particles, ``v`` branch vectors, ``M`` contact
stiffnesses, ``A`` the displacement gradient, ``x`` displacement fluctuations (and rotations)
and ``d`` relative displacements (and rotation jumps: eqs. 2, 6, 19, 20).  For the polygon
network (dual, 2D) nodes are polygons, ``v`` polygon vectors, ``M`` contact compliances,
``A`` the stress, ``x`` force-potential fluctuations (and moment potentials) and ``d`` contact
forces (and couples: eqs. 11, 22, 23).  Minimising ``W`` over ``x`` gives equilibrium (primal)
or compatibility (dual); any ``x`` gives a rigorous bound (eqs. 7, 8).

Without rotation ``G_c`` is the incidence, ``d_c = A v_c + x[head] - x[tail]``, and a node
carries ``d`` unknowns; this is the paper's network and has fast paths throughout.  With
rotation (``gradient`` given) a node carries ``b = d + r`` unknowns, ``r = d(d-1)/2``
rotations (1 in 2D, 3 in 3D), and the edge values have ``d + r`` components: the vector part
with the ``d x d`` matrices ``M_c``, the rotational part with one scalar ``weight`` for all
edges (``k_omega`` on particles, ``1/k_omega`` on polygons), given per call so that one network
serves every couple stiffness.

A prestressed network with rotation (``prestress`` given) has a third part, the relative
displacement of the node centres ``Delta_c = A v_c + u_head - u_tail`` (the last ``d``
components of ``d_c``, rows of ``G_c`` like the incidence), with the geometric stiffness
``P_c = -(fn/|l|)(I - nn)`` of the contact force: ``W`` gains ``1/2 sum_c Delta_c . P_c .
Delta_c`` (docs/theory/prestress.rst).  Without rotation ``Delta_c`` is the vector part
itself and the prestress is part of ``M_c`` (:func:`granbounds.core.prestress.
tangent_assembly`).

Nothing here depends on the dimension: a loading is a ``d x d`` matrix, flattened row by row
(components 11, 12, 21, 22 in 2D; 11, 12, 13, 21, ..., 33 in 3D).  Node fields are arrays
``(k, n, b)`` (one row per loading), right-hand sides ``(b n, k)``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np
import scipy.sparse as sp

from ..core.cell import rot90
from ..core.tensors import unit_loadings
from .blocks import (
    ILL_CONDITIONED_DET,
    BlockPattern,
    apply_blocks,
    block_energy,
    invert_blocks,
    invert_spd_blocks,
    solve_blocks_from_springs,
)
from .rigidity import components
from .springs import (
    STORED_MATRICES_RATIO,
    accurate_duals,
    contact_matrices,
    spring_energy,
    spring_ratio,
)

__all__ = [
    "UNIT_LOADINGS",
    "Network",
    "apply_blocks",
    "block_energy",
    "contact_matrices",
    "cross_matrix",
    "particle_gradient",
    "unit_loadings",
]

#: The four unit loadings ``B_i`` of 2D, components ordered 11, 12, 21, 22.
UNIT_LOADINGS = unit_loadings(2)

# names of the kernels as earlier modules imported them
_apply_blocks = apply_blocks
_invert_spd_blocks = invert_spd_blocks


def cross_matrix(l):
    """(M, d, r) ``X_c`` with ``X_c omega = l_c x omega`` for rotations ``omega``.

    3D: the cross-product matrix ``[l]_x``.  2D (``omega`` about the normal of the plane):
    ``l x omega e_z = omega (l_2, -l_1) = -omega rot90(l)``.
    """
    if l.shape[1] == 2:
        return -rot90(l)[:, :, None]
    z = np.zeros(len(l))
    return np.stack(
        [
            np.stack([z, -l[:, 2], l[:, 1]], -1),
            np.stack([l[:, 2], z, -l[:, 0]], -1),
            np.stack([-l[:, 1], l[:, 0], z], -1),
        ],
        1,
    )


def particle_gradient(l, arm, centre=False):
    """(M, d + r, 2b) ``G_c`` of the particle network with rotation (eq. 6); with
    ``centre``, (M, 2d + r, 2b): ``d`` more rows for the relative displacement of the
    centres ``u_q - u_p`` (the centre part of a prestressed network).

    ``x = (u, omega)`` per particle (``b = d + r``), ``d_c = (delta_c, omega_q - omega_p)``
    with, at the shared contact point ``x_c = x_p + a l_c`` (arms ``a l`` and
    ``-(1 - a) l``, ``a = arm``),

        delta_c = E l_c + u_q - u_p + a (l_c x omega_p) + (1 - a) (l_c x omega_q).

    In 2D this is ``u_q - u_p - (a omega_p + (1 - a) omega_q) rot90(l_c)``.
    """
    m, d = l.shape
    r = d * (d - 1) // 2
    b = d + r
    X = cross_matrix(l)
    G = np.zeros((m, d + r, 2 * b))
    eye = np.eye(d)
    G[:, :d, :d] = -eye
    G[:, :d, b : b + d] = eye
    G[:, :d, d:b] = arm[:, None, None] * X
    G[:, :d, b + d :] = (1.0 - arm)[:, None, None] * X
    G[:, d : d + r, d:b] = -np.eye(r)
    G[:, d : d + r, b + d :] = np.eye(r)
    if centre:
        C = np.zeros((m, d, 2 * b))
        C[:, :, :d] = -eye
        C[:, :, b : b + d] = eye
        G = np.concatenate([G, C], axis=1)
    return G


@dataclass(frozen=True, eq=False)
class Network:
    """A network of nodes with ``b`` unknowns joined by edges (module docstring).

    Parameters
    ----------
    n_nodes : int
    tail, head : (M,) int arrays
        Edge ``c`` goes ``tail[c] -> head[c]`` (p -> q, or R -> S).
    vectors : (M, d) array
        Edge vectors ``v_c`` (branch vectors, or polygon vectors).
    matrices : (M, d, d) array
        Symmetric positive semi-definite edge matrices ``M_c`` of the vector part.
    area : float
        Cell area (volume in 3D); tensors are per unit area (volume).
    springs : tuple, optional
        ``(normals, c_normal, c_tangential)`` with ``M_c = cn nn^T + ct (I - nn^T)``: products
        and energies are then taken from the two springs where their ratio is extreme
        (:mod:`granbounds.network.springs`), and ill-conditioned 2x2 node blocks are solved
        from them (:meth:`local_adjustment`).
    gradient : array, optional
        (M, d + r, 2b) ``G_c`` on ``[x_tail; x_head]``; None is the incidence (``b = d``,
        ``r = 0``).
    moment_vectors : array, optional
        (M, r, d) ``s_c`` of the rotational part of the uniform field, ``s_c . (A v_c)`` (the
        polygon network with moment potentials); None is zero.
    null_components : tuple of int, optional
        The unknowns of a node that carry a constant null mode of the operator (pinned at
        node 0 by the exact solve): the ``d`` translations by default.
    prestress : array, optional
        (M, d, d) geometric stiffnesses ``P_c`` of the centre part (networks with rotation
        under contact forces; module docstring); ``gradient`` then has ``2d + r`` rows.
    """

    n_nodes: int
    tail: np.ndarray
    head: np.ndarray
    vectors: np.ndarray
    matrices: np.ndarray
    area: float
    springs: tuple | None = None
    gradient: np.ndarray | None = None
    moment_vectors: np.ndarray | None = None
    null_components: tuple | None = None
    prestress: np.ndarray | None = None

    # -- sizes -----------------------------------------------------------------------------
    @property
    def n_edges(self):
        return len(self.tail)

    @property
    def dim(self):
        """Dimension ``d`` of the edge vectors."""
        return self.vectors.shape[1]

    @property
    def n_rotations(self):
        """Rotational components ``r`` of an edge value (0 without rotation)."""
        if self.gradient is None:
            return 0
        return self.gradient.shape[1] - self.dim * (1 if self.prestress is None else 2)

    @property
    def _rot(self):
        """Slice of the rotational part of an edge value."""
        return slice(self.dim, self.dim + self.n_rotations)

    @property
    def _centre(self):
        """Slice of the centre part of an edge value (empty without prestress)."""
        return slice(self.dim + self.n_rotations, None)

    @property
    def width(self):
        """Unknowns per node, ``b``."""
        return self.dim if self.gradient is None else self.gradient.shape[2] // 2

    @property
    def n_dofs(self):
        return self.width * self.n_nodes

    @property
    def pinned_components(self):
        """The unknowns of a node the exact solve pins (:attr:`null_components`), at the root
        of every connected component (:attr:`pinned_dofs`)."""
        if self.null_components is None:
            return tuple(range(self.dim))
        return tuple(self.null_components)

    @cached_property
    def components(self):
        """Connected components ``(labels (N,), roots (c,))``
        (:func:`~granbounds.network.rigidity.components`).  Interpenetrating 3D networks share
        no edge (:mod:`granbounds.core.clusters`): each has its own null modes, pinned at its
        root by the exact solves."""
        return components(self.n_nodes, self.tail, self.head)

    @property
    def component_roots(self):
        """(c,) int array: the first node of every connected component (``[0]`` when the
        network is connected)."""
        return self.components[1]

    @cached_property
    def pinned_dofs(self):
        """(c p,) int array: the unknowns the exact solves pin, :attr:`pinned_components` of
        every component root (the ``d`` translations of node 0 for a connected network)."""
        comps = np.asarray(self.pinned_components, dtype=np.int64)
        return (self.width * self.component_roots[:, None] + comps[None, :]).ravel()

    def free_dofs(self):
        """(n_dofs,) bool: the unknowns that are not pinned (:attr:`pinned_dofs`)."""
        free = np.ones(self.n_dofs, bool)
        free[self.pinned_dofs] = False
        return free

    @cached_property
    def ratio(self):
        """Largest ratio of the two springs of any edge (1 without ``springs``)."""
        if self.springs is None:
            return 1.0
        return spring_ratio(self.springs[1], self.springs[2])

    @cached_property
    def _dofs(self):
        """(M, 2b) int array: the unknowns ``[x_tail; x_head]`` of every edge."""
        b = self.width
        return np.concatenate(
            [b * self.tail[:, None] + np.arange(b), b * self.head[:, None] + np.arange(b)], axis=1
        )

    # -- fields ----------------------------------------------------------------------------
    def uniform_values(self, loadings):
        """(k, M, d + r) edge values ``(A v_c, s_c . A v_c)`` of the uniform field (eqs. 9, 10)."""
        v = self.vectors
        d, r = self.dim, self.n_rotations
        k, m = len(loadings), len(v)
        out = np.empty((k, m, self.gradient.shape[1] if r else d))
        # d broadcast products into place: numpy's matmul over many small blocks is far slower
        for i in range(d):
            col = loadings[:, None, i, 0] * v[None, :, 0]
            for b in range(1, d):
                col = col + loadings[:, None, i, b] * v[None, :, b]
            out[..., i] = col
        if not r:
            return out
        if self.moment_vectors is None:
            out[..., self._rot] = 0.0
        else:
            s = self.moment_vectors
            for j in range(r):
                out[..., d + j] = sum(out[..., a] * s[:, j, a] for a in range(d))
        if self.prestress is not None:
            out[..., self._centre] = out[..., :d]
        return out

    def edge_values(self, loadings, w):
        """(k, M, d + r) ``d_c`` of node fields ``w`` (k, n, b), plus the uniform part of
        ``loadings`` (k, d, d) unless None."""
        if self.gradient is None:
            if loadings is not None:  # (A v + w_q) - w_p: the order the results were made in
                return self.uniform_values(loadings) + w[:, self.head] - w[:, self.tail]
            local = w[:, self.head] - w[:, self.tail]
        else:
            pair = w.reshape(len(w), -1)[:, self._dofs]  # (k, M, 2b): [w_tail; w_head]
            local = np.matmul(self.gradient[None], pair[..., None])[..., 0]
        if loadings is None:
            return local
        return self.uniform_values(loadings) + local

    def _vector_duals(self, values):
        if self.springs is not None and self.ratio > STORED_MATRICES_RATIO:
            return accurate_duals(values, *self.springs)
        return apply_blocks(self.matrices, values)

    def edge_duals(self, values, weight=0.0):
        """(k, M, d + r) ``(M_c d[:d], weight d[d:])``: contact forces and couples (primal),
        or relative displacements and rotation jumps (dual); ``weight = inf`` counts as 0
        (rigid couples carry what they must, at no energy)."""
        d = self.dim
        if self.n_rotations == 0:
            return self._vector_duals(values)
        out = np.empty_like(values)
        out[..., :d] = self._vector_duals(values[..., :d])
        w = weight if math.isfinite(weight) else 0.0
        out[..., self._rot] = w * values[..., self._rot]
        if self.prestress is not None:
            out[..., self._centre] = apply_blocks(self.prestress, values[..., self._centre])
        return out

    def energy(self, values, weight=0.0, other=None):
        """Energy tensor ``(1/A) sum_c d_i . diag(M_c, weight, P_c) . d_j`` (k, k) of edge
        values (``P_c`` the geometric stiffness of a prestressed network with rotation).

        With ``springs``, the vector part comes from the projections of ``d`` on the two
        springs (:func:`~granbounds.network.springs.spring_energy`, accurate at any ratio);
        ``weight = inf`` leaves the rotational part out (the fields must have none).
        ``other`` (k2, M, d + r) gives the cross form ``d_i . M . other_j`` instead.
        """
        d = self.dim
        o = values if other is None else other
        if other is None and self.springs is not None:
            T = spring_energy(values[..., :d], *self.springs, self.area)
        else:
            y = apply_blocks(self.matrices, o[..., :d])
            T = values[..., :d].reshape(len(values), -1) @ y.reshape(len(o), -1).T / self.area
        if self.n_rotations and weight > 0 and math.isfinite(weight):
            a, b = values[..., self._rot], o[..., self._rot]
            T = T + weight * (a.reshape(len(a), -1) @ b.reshape(len(b), -1).T) / self.area
        if self.prestress is not None:
            a, b = values[..., self._centre], o[..., self._centre]
            y = apply_blocks(self.prestress, b)
            T = T + a.reshape(len(a), -1) @ y.reshape(len(b), -1).T / self.area
        return T

    def energy_tensor(self, values):
        """``T_ij = (1/A) sum_c d_c(B_i) . M_c . d_c(B_j)`` from the stored matrices.

        For a trial field this is the quadratic form of its energy density
        (docs/theory/moduli.rst): ``w = 1/2 e . T . e`` for a loading with flattened
        components ``e``.
        """
        k = len(values)
        y = apply_blocks(self.matrices, values[..., : self.dim])
        return values[..., : self.dim].reshape(k, -1) @ y.reshape(k, -1).T / self.area

    def flux(self, values, weight=0.0):
        """(k, d^2) ``(1/A) sum_c (M_c d[:d] + weight d[d:] . s_c) v_c^T`` flattened: the
        average stress of a primal field, or the average strain of a dual field (the
        derivative of its complementary energy with respect to the stress)."""
        d = self.dim
        y = self.edge_duals(values, weight)
        t = y[..., :d]
        if self.n_rotations and self.moment_vectors is not None:
            t = t + np.einsum("kmj,mja->kma", y[..., self._rot], self.moment_vectors)
        if self.prestress is not None:
            t = t + y[..., self._centre]
        flux = np.einsum("kmi,mj->kij", t, self.vectors)
        return flux.reshape(len(values), d * d) / self.area

    def flux_tensor(self, values):
        """:meth:`flux` without rotation: the average stress (primal) or strain (dual)."""
        return self.flux(values)

    # -- operator --------------------------------------------------------------------------
    def rhs(self, loadings, weight=0.0):
        """(b n, k) right-hand sides ``b = -sum_c G_c^T diag(M_c, weight) (A v_c, s . A v_c)``."""
        y = self.edge_duals(self.uniform_values(loadings), weight)
        k, n, b = len(loadings), self.n_nodes, self.width
        if self.gradient is None:
            out = np.zeros((k, n, b))
            for kk in range(k):
                for comp in range(b):
                    out[kk, :, comp] = np.bincount(
                        self.tail, weights=y[kk, :, comp], minlength=n
                    ) - np.bincount(self.head, weights=y[kk, :, comp], minlength=n)
            return out.reshape(k, -1).T
        per_edge = -np.matmul(self.gradient.transpose(0, 2, 1)[None], y[..., None])[..., 0]
        return self.scatter(per_edge).T

    def scatter(self, per_edge):
        """(k, b n) sums over edges of ``(k, M, 2b)`` contributions to ``[x_tail; x_head]``."""
        k = len(per_edge)
        idx = self._dofs.ravel()
        out = np.zeros((k, self.n_dofs))
        for kk in range(k):
            out[kk] = np.bincount(idx, weights=per_edge[kk].ravel(), minlength=self.n_dofs)
        return out

    @cached_property
    def _pattern(self):
        return BlockPattern.of(self.n_nodes, self.tail, self.head)

    @cached_property
    def _vector_data(self):
        """Blocks of ``sum_c G_v^T M_c G_v`` (the vector rows of ``G``)."""
        d = self.dim
        parts = [(self.gradient[:, :d], self.matrices)]
        if self.prestress is not None:
            parts.append((self.gradient[:, self._centre], self.prestress))
        Ke = 0.0
        for G, M in parts:
            MG = sum(M[:, :, a, None] * G[:, None, a, :] for a in range(d))
            Ke = Ke + sum(G[:, a, :, None] * MG[:, a, None, :] for a in range(d))
        return self._pattern.data(self.tail, self.head, Ke)

    @cached_property
    def _rotation_data(self):
        """Blocks of ``sum_c G_r^T G_r`` (the rotational rows of ``G``)."""
        g = self.gradient[:, self._rot]
        Ke = np.matmul(g.transpose(0, 2, 1), g)
        return self._pattern.data(self.tail, self.head, Ke)

    def assemble(self, weight=0.0, diagonal=None):
        """CSR ``K = sum_c G_c^T diag(M_c, weight) G_c`` (b n square) for a finite ``weight``,
        plus ``diagonal`` (b n,) if given (pins, regularisation).

        Without rotation: a block Laplacian whose null space holds the ``d`` rigid
        translations.
        """
        if self.gradient is None:
            K = self.operator
            return K if diagonal is None else (K + sp.diags(diagonal)).tocsr()
        data = self._vector_data
        if self.n_rotations and weight != 0:
            data = data + weight * self._rotation_data
        if diagonal is not None:
            data = data.copy()
            idx = np.arange(self.width)
            data[self._pattern.diagonal[:, None], idx, idx] += diagonal.reshape(-1, self.width)
        return self._pattern.matrix(data)

    @cached_property
    def operator(self):
        """``K = D^T M D`` as CSR (d n_nodes square) of a network without rotation.

        Its null space holds the d constant modes (rigid translations).  (With rotation:
        :meth:`assemble` at weight 0.)
        """
        if self.gradient is not None:
            return self.assemble(0.0)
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

    @cached_property
    def diagonal_blocks(self):
        """(n, d, d) blocks ``sum of M_c over the edges of each node`` (self-loops excluded),
        of a network without rotation (with rotation: :meth:`node_blocks`)."""
        if self.gradient is not None:
            return self.node_blocks(0.0)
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

    def node_blocks(self, weight=0.0):
        """(n, b, b) diagonal blocks of ``K`` at ``weight`` (a bond to its own image
        included with rotation; without rotation it adds nothing)."""
        if self.gradient is None:
            return self.diagonal_blocks
        pos = self._pattern.diagonal
        blocks = self._vector_data[pos]
        if self.n_rotations and weight > 0 and math.isfinite(weight):
            blocks = blocks + weight * self._rotation_data[pos]
        return blocks

    # -- local adjustment ------------------------------------------------------------------
    def local_step(self, residual, weight=0.0, frozen=None):
        """Block-Jacobi step ``x_i = (K_ii)^+ r_i`` on every node, (k, n, b): the local
        adjustment (eqs. 21, 24, with rotation) from the field whose residual is ``r``
        (k, n, b).  ``frozen`` unknowns (component indices) are held: their rows and columns
        of the blocks are dropped (the rotations at ``k_omega = inf``)."""
        blocks = self.node_blocks(weight)
        if frozen:
            blocks = blocks.copy()
            blocks[:, list(frozen), :] = 0.0
            blocks[:, :, list(frozen)] = 0.0
        return np.einsum("nab,knb->kna", invert_blocks(blocks), residual)

    def local_adjustment(self, rhs, springs=None, weight=0.0):
        """Fluctuations of the local adjustment field (eqs. 21, 24), (k, n, b).

        Each node minimises the energy of its own edges with its neighbours held at the
        uniform field: ``(sum M_c) w = sum M_c A v_c`` (``v_c`` pointing away), one
        block-Jacobi step from ``w = 0``.  A singular block (a node whose edges cannot resist
        some direction) is solved in the least-squares sense, which still minimises.

        Parameters
        ----------
        rhs : (b n, k) array
        springs : tuple, optional
            ``(normals, c_normal, c_tangential)``.
            The two springs of every edge (default: the network's own).  Given, the 2x2
            blocks whose two eigenvalues are far apart (a degree-one particle at
            ``kt << kn``: ``kn nn^T + kt tt^T``) are solved from the springs
            (:func:`~granbounds.network.blocks.solve_blocks_from_springs`) rather than from
            their stored entries, which hold the small eigenvalue only to ``eps`` times the
            large one.  Any ``w`` gives a rigorous bound (eqs. 7, 8); this keeps ``w`` the one
            of eq. 21/24.
        weight : float
            Of the rotational part (networks with rotation).
        """
        k = rhs.shape[1]
        b = rhs.T.reshape(k, self.n_nodes, self.width)
        if self.gradient is not None:
            return self.local_step(b, weight)
        springs = self.springs if springs is None else springs
        blocks = self.diagonal_blocks
        w = apply_blocks(invert_spd_blocks(blocks), b)
        if springs is not None and self.dim == 2:
            trace = np.einsum("nii->n", blocks)
            B = blocks / np.where(trace > 0, trace, 1.0)[:, None, None]  # unit trace
            det = B[:, 0, 0] * B[:, 1, 1] - B[:, 0, 1] * B[:, 1, 0]
            ill = np.flatnonzero(det < ILL_CONDITIONED_DET)
            if len(ill):
                solved, x = solve_blocks_from_springs(self, ill, b[:, ill], *springs)
                w[:, ill[solved]] = x[:, solved]
        return w
