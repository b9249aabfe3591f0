"""Rotating particles with contact couples (sec. 2.2 of the paper, Fig. 3; docs/theory).

Every particle carries three unknowns, its displacement fluctuation ``u_p`` and its rotation
``omega_p``.  Both particles of contact ``c = (p, q)`` act on each other at one shared contact
point ``x_c = x_p + a l_c``, ``a = R_p / (R_p + R_q)`` (arms ``r_pq = a l``, ``r_qp = -(1 - a)
l``; for touching disks ``a l = R_p n``), and the relative displacement there is (eq. 6,
reading the paper's first ``omega^p`` as ``omega^q``)

    delta_c = E l_c + u_q - u_p + omega_q rot90(r_qp) - omega_p rot90(r_pq)
            = E l_c + u_q - u_p - (a omega_p + (1 - a) omega_q) rot90(l_c)

with the force ``f_c = S_c delta_c`` and the couple ``kappa_c = k_omega (omega_q - omega_p)``
(eq. 6), so that

    W = 1/2 sum_c delta_c . S_c . delta_c + 1/2 sum_c k_omega (omega_q - omega_p)^2.

A shared point makes every bond in moment balance by itself, which the statics of rotating
particles (force and moment potentials on the polygons, :mod:`granbounds.planar.rotation_statics`)
need; arms ``R_p n`` and ``-R_q n`` would act at two points across a gap.  The macroscopic
displacement gradient ``E`` acts on the particle centres only; rotations are pure
fluctuations (no macroscopic couple acts).  Its antisymmetric part ``theta J`` is then a rigid
rotation: with ``omega_p = theta`` everywhere ``delta_c = theta J l - theta J l = 0``, so the
stiffness tensor annihilates the antisymmetric loading ``(0, -1, 1, 0)`` at every
``k_omega``, gapped bonds included.

Both variational principles use one network form with three unknowns a node,
:class:`RotatingNetwork`: the particle network here (upper bounds, eq. 7) and the polygon
network of force and moment potentials (lower bounds, eq. 8 with couples).

Limits:

``k_omega = inf``
    All rotations are equal to one global rotation ``Omega`` that no couple resists; the
    network is the non-rotating network of :mod:`granbounds.analysis.moduli` with that one unknown
    relaxed (a Schur complement), i.e. the non-rotating stiffness tensor with its
    antisymmetric strain component relaxed.  On the polygon side couples are free and the
    lower bounds are the non-rotating ones (on symmetric stresses).
``k_omega = 0``
    Free rotations.  A particle with one contact rolls about it, a bipartite loop of disks
    turns as a gear train, and with ``kt = 0`` a particle's rotation enters no spring at all.
    These zero-energy modes are counted and condensed out (free spins: fixed exactly;
    the others: the rotation unknowns are regularised by a relative 1e-10 and the solution
    refined against the unregularised operator, whose residual is reported).  The lower
    bounds are refused (a couple has infinite compliance); ``exact_stress`` comes from the
    stiffness tensor.

Upper bounds (eq. 7, minimum potential energy): every field ``(u, omega)`` is compatible, so
its energy bounds the stiffness from above.

``uniform_strain``
    ``u = 0`` and one common rotation ``omega_p = Omega`` chosen to minimise the energy (a
    common rotation costs no couple, so this bound does not depend on ``k_omega``; with
    ``Omega = 0`` it is the paper's eq. 9 field, never better).
``local_upper``
    Local adjustment with rotation: every particle solves its own 3x3 problem for
    ``(u_p, omega_p)`` with its neighbours held at the uniform field (one block-Jacobi step,
    the paper's eq. 21 with rotation; at ``k_omega = inf`` the 2x2 problem of eq. 21 with the
    rotations at the common value); the bound is the energy of the field with all particles
    adjusted at once.  At ``k_omega = inf`` it is ``analyze``'s local adjustment of the
    loading ``E - Omega J``.
``local_ritz`` (diagnostics)
    A better rigorous bound: the best field in the span of the common rotation and the four
    local corrections (one per unit loading), a Ritz step that contains both the adjusted
    and the uniform field, so ``uniform_strain >= local_ritz >= exact_strain`` is a theorem;
    it stays linear in the loading (a 4x4 tensor).  Should the plain adjusted field ever
    exceed the uniform one, ``local_upper`` reports the Ritz field instead and
    ``diagnostics["local_upper_field"]`` says so.

Lower bounds (``exact_stress``, ``local_lower``, ``uniform_stress``): see
:mod:`granbounds.planar.rotation_statics`.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from functools import cached_property

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from ..analysis.moduli import (
    ACCURACY_LIMIT,
    CHAIN_RTOL,
    ESTIMATES,
    LOADINGS,
    Estimates,
    make_analysis,
    shear_mean,
    strain_modulus,
    stress_modulus,
)
from ..core.cell import rot90
from ..core.limits import check_k_omega_range, couple_stiffness_unit
from ..errors import BoundChainError, FloppyNetworkError, GranboundsError, SolverError
from ..network.form import UNIT_LOADINGS, _apply_blocks, contact_matrices
from ..network.solve import Factor, count_zero_modes
from ..progress import as_reporter
from .faces import polygons

#: Relative size of the regularisation of the rotation unknowns at zero-energy modes.
REGULARISATION = 1e-10


def _check_k_omega(k_omega):
    try:
        k = float(k_omega)
    except (TypeError, ValueError):
        raise GranboundsError(f"k_omega must be a number >= 0 or inf, got {k_omega!r}") from None
    if not k >= 0:  # also catches NaN
        raise GranboundsError(f"k_omega must be >= 0 (or inf), got {k_omega!r}")
    return k


def contact_fraction(assembly):
    """(M,) ``a = R_p / (R_p + R_q)``: the shared contact point is ``x_c = x_p + a l_c``.

    Both particles of a bond act on each other at this one point (arms ``r_pq = a l`` and
    ``r_qp = -(1 - a) l``), so a bond is in moment balance by itself; for touching disks
    (``|l| = R_p + R_q``, ``n = l/|l|``) it is the usual ``x_p + R_p n``.
    """
    p, q = assembly.contacts.T
    return assembly.r[p] / (assembly.r[p] + assembly.r[q])


def _particle_gradient(l, a):
    """(M, 3, 6) ``G_c`` of the particle network: ``d_c = (E l_c, 0) + G_c [x_p; x_q]`` with
    ``x = (u, omega)``, ``d = (delta, omega_q - omega_p)`` (eq. 6, arms ``a l`` and
    ``-(1 - a) l``)."""
    jl = rot90(l)
    G = np.zeros((len(l), 3, 6))
    G[:, 0, 0] = G[:, 1, 1] = -1.0
    G[:, 0, 3] = G[:, 1, 4] = 1.0
    G[:, :2, 2] = -a[:, None] * jl
    G[:, :2, 5] = -(1.0 - a)[:, None] * jl
    G[:, 2, 2], G[:, 2, 5] = -1.0, 1.0
    return G


@dataclass(frozen=True, eq=False)
class _BlockPattern:
    """Sparsity of a node-block operator: 3x3 blocks at (tail, head), (head, tail), (i, i).

    ``slot[j]`` is the block of ``data`` that entry ``j`` of ``[off (tail, head); off (head,
    tail); diagonal]`` adds to (two bonds between the same two nodes share a block).
    """

    n_nodes: int
    order: np.ndarray  # entries sorted by (row, column)
    starts: np.ndarray  # first sorted entry of every block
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
        """(n_blocks, 3, 3) block values of ``sum_c`` (6x6) ``elements[c]`` on
        ``[x_tail; x_head]`` (a bond to its own image adds all four blocks to its node)."""
        n = self.n_nodes
        loop = tail == head
        diag = np.zeros((n, 3, 3))
        for a in range(3):
            for b in range(3):
                d = np.bincount(tail, elements[:, a, b], n) + np.bincount(
                    head, elements[:, 3 + a, 3 + b], n
                )
                if loop.any():
                    both = elements[loop, a, 3 + b] + elements[loop, 3 + a, b]
                    d += np.bincount(tail[loop], both, n)
                diag[:, a, b] = d
        off = elements[~loop] if loop.any() else elements
        entries = np.concatenate([off[:, :3, 3:], off[:, 3:, :3], diag])[self.order]
        if len(self.starts) == len(entries):  # no two bonds between the same two nodes
            return entries
        return np.add.reduceat(entries, self.starts, axis=0)

    def matrix(self, data):
        """CSR of block values ``data`` (n_blocks, 3, 3)."""
        n = 3 * self.n_nodes
        return sp.bsr_matrix((data, self.indices, self.indptr), shape=(n, n)).tocsr()


@dataclass(frozen=True, eq=False)
class RotatingNetwork:
    """A network with three unknowns per node and a 2-vector plus a scalar on every edge.

    The one network form behind both variational principles with rotation: edge ``c`` from
    node ``tail[c]`` to node ``head[c]`` carries

        d_c = (A v_c, s_c . A v_c) + G_c [x_tail; x_head]          (3,)
        W   = 1/2 sum_c d_c[:2] . M_c . d_c[:2] + (weight / 2) sum_c d_c[2]^2

    Particle network (:meth:`from_assembly`, upper bounds, eq. 7): nodes are particles,
    ``x = (u, omega)``, ``d = (delta, omega_q - omega_p)`` (eq. 6), ``v = l``, ``M = S_c``,
    ``s = 0``, ``weight = k_omega``.  Polygon network
    (:func:`granbounds.planar.rotation_statics.rotating_polygon_network`, lower bounds, eq. 8):
    nodes are polygons, ``x = (phi, psi)`` (force and moment potentials), ``d = (f, kappa)``,
    ``v = h``, ``M = C_c``, ``weight = 1 / k_omega``.

    Unknowns are ordered ``x[3i:3i+3]`` for node i.

    Parameters
    ----------
    n_nodes : int
    tail, head : (M,) int arrays
    vectors : (M, 2) array
        ``v_c``: branch vectors (particles) or polygon vectors (polygons).
    matrices : (M, 2, 2) array
        ``M_c``: contact stiffnesses ``S_c`` or compliances ``C_c`` (eq. 5).
    gradient : (M, 3, 6) array
        ``G_c``.
    moment_vectors : (M, 2) array
        ``s_c`` of the scalar part of the uniform field (zero for particles).
    area : float
    kn, kt : (M,) arrays
        Contact stiffnesses (eq. 4), for diagnostics and the zero-mode checks.
    """

    n_nodes: int
    tail: np.ndarray
    head: np.ndarray
    vectors: np.ndarray
    matrices: np.ndarray
    gradient: np.ndarray
    moment_vectors: np.ndarray
    area: float
    kn: np.ndarray
    kt: np.ndarray

    @classmethod
    def from_assembly(cls, assembly):
        """The particle network with rotation (eq. 6), arms to the shared contact point.

        ``delta_c = E l_c + u_q - u_p + omega_q rot90(r_qp) - omega_p rot90(r_pq)`` with
        ``r_pq = a l``, ``r_qp = -(1 - a) l`` (:func:`contact_fraction`), i.e.
        ``delta_c = E l_c + u_q - u_p - (a omega_p + (1 - a) omega_q) rot90(l_c)``.
        """
        kn, kt = assembly.contact_stiffness()
        p, q = assembly.contacts.T
        l = assembly.branch_vectors
        return cls(
            n_nodes=assembly.n_particles,
            tail=p,
            head=q,
            vectors=l,
            matrices=contact_matrices(assembly.normals, kn, kt),
            gradient=_particle_gradient(l, contact_fraction(assembly)),
            moment_vectors=np.zeros((len(p), 2)),
            area=assembly.area,
            kn=kn,
            kt=kt,
        )

    @property
    def n_particles(self):
        return self.n_nodes

    @property
    def n_contacts(self):
        return len(self.tail)

    @property
    def n_dofs(self):
        return 3 * self.n_nodes

    @property
    def stiffness(self):
        """(M, 2, 2) edge matrices (``S_c`` on the particle network)."""
        return self.matrices

    @cached_property
    def dofs(self):
        """(M, 6) global unknown indices of ``[x_tail; x_head]``."""
        k = np.arange(3)
        return np.concatenate([3 * self.tail[:, None] + k, 3 * self.head[:, None] + k], axis=1)

    @cached_property
    def _pattern(self):
        return _BlockPattern.of(self.n_nodes, self.tail, self.head)

    @cached_property
    def _vector_data(self):
        """Blocks of ``sum_c G_v^T M_c G_v`` (vector rows of ``G``)."""
        G, M = self.gradient, self.matrices
        MG = M[:, :, 0, None] * G[:, None, 0, :] + M[:, :, 1, None] * G[:, None, 1, :]
        Ke = G[:, 0, :, None] * MG[:, 0, None, :] + G[:, 1, :, None] * MG[:, 1, None, :]
        return self._pattern.data(self.tail, self.head, Ke)

    @cached_property
    def _scalar_data(self):
        """Blocks of ``sum_c g_s g_s^T`` (scalar row of ``G``)."""
        g = self.gradient[:, 2]
        return self._pattern.data(self.tail, self.head, g[:, :, None] * g[:, None, :])

    def operator(self, weight, diagonal=None):
        """CSR ``K = sum_c G^T diag(M_c, weight) G`` (3n square) for a finite ``weight``,
        plus ``diagonal`` (3n,) if given (pins, regularisation)."""
        data = self._vector_data if weight == 0 else self._vector_data + weight * self._scalar_data
        if diagonal is not None:
            data = data.copy()
            idx = np.arange(3)
            data[self._pattern.diagonal[:, None], idx, idx] += diagonal.reshape(-1, 3)
        return self._pattern.matrix(data)

    @cached_property
    def force_operator(self):
        """CSR ``sum_c G_v^T M_c G_v``: the energy of the vector parts."""
        return self.operator(0.0)

    @cached_property
    def couple_operator(self):
        """CSR ``sum_c g_s g_s^T``: the energy of the scalar parts (times ``weight``)."""
        return self._pattern.matrix(self._scalar_data)

    def uniform_values(self, loadings):
        """(k, M, 3) ``(A v_c, s_c . A v_c)`` for loadings ``A`` (k, 2, 2)."""
        v, s = self.vectors, self.moment_vectors
        out = np.empty((len(loadings), len(v), 3))
        for i in range(2):
            out[..., i] = (
                loadings[:, None, i, 0] * v[None, :, 0] + loadings[:, None, i, 1] * v[None, :, 1]
            )
        out[..., 2] = out[..., 0] * s[:, 0] + out[..., 1] * s[:, 1]
        return out

    def scatter(self, per_edge):
        """(k, 3n) sum over edges of ``(k, M, 6)`` contributions to ``[x_tail; x_head]``."""
        k = len(per_edge)
        out = np.zeros((k, self.n_dofs))
        idx = self.dofs.ravel()
        for kk in range(k):
            out[kk] = np.bincount(idx, weights=per_edge[kk].ravel(), minlength=self.n_dofs)
        return out

    def edge_duals(self, values, weight):
        """(k, M, 3) ``(M_c d[:2], weight d[2])``: forces and couples (particles), or relative
        displacements and rotation jumps (polygons)."""
        out = np.empty_like(values)
        out[..., :2] = _apply_blocks(self.matrices, values[..., :2])
        out[..., 2] = (weight if math.isfinite(weight) else 0.0) * values[..., 2]
        return out

    def rhs(self, loadings, weight=0.0):
        """(k, 3n) ``b = -sum_c G_c^T diag(M_c, weight) (A v_c, s_c . A v_c)``."""
        y = self.edge_duals(self.uniform_values(loadings), weight)
        gt = self.gradient.transpose(0, 2, 1)
        per_edge = np.matmul(gt[None], y[..., None])[..., 0]
        return -self.scatter(per_edge)

    def edge_values(self, x, loadings=None):
        """(k, M, 3) ``d_c`` of fields ``x`` (k, 3n), with the uniform part if loadings given."""
        local = x[:, self.dofs]  # (k, M, 6)
        d = np.matmul(self.gradient[None], local[..., None])[..., 0]
        if loadings is not None:
            d += self.uniform_values(loadings)
        return d

    def relative_displacements(self, x, loadings=None):
        """(k, M, 2) vector parts of :meth:`edge_values` (``delta_c`` on particles)."""
        return self.edge_values(x, loadings)[..., :2]

    def rotation_jumps(self, x):
        """(k, M) scalar parts of :meth:`edge_values` without loading (``omega_q - omega_p``
        on the particle network)."""
        return self.edge_values(x)[..., 2]

    def energy_form(self, d1, d2, weight):
        """``(1/A) [sum_c d1_i[:2] . M_c . d2_j[:2] + weight sum_c d1_i[2] d2_j[2]]`` (k1, k2).

        ``d`` are edge values (k, M, 3).  With ``weight = inf`` the fields must have zero
        scalar parts (equal rotations), and the scalar term is left out.
        """
        f2 = _apply_blocks(self.matrices, d2[..., :2])
        T = d1[..., :2].reshape(len(d1), -1) @ f2.reshape(len(f2), -1).T
        if weight > 0 and math.isfinite(weight):
            T = T + weight * (d1[..., 2] @ d2[..., 2].T)
        return T / self.area

    def flux(self, d, weight):
        """(k, 4) ``(1/A) sum_c (M_c d[:2] + weight d[2] s_c) v_c^T`` flattened.

        The average stress of a particle-network field (``s = 0``), the average strain of a
        polygon-network field (the derivative of its complementary energy with respect to
        the stress, :mod:`granbounds.planar.rotation_statics`).
        """
        y = self.edge_duals(d, weight)
        t = y[..., :2] + y[..., 2:] * self.moment_vectors[None]
        return (t.transpose(0, 2, 1) @ self.vectors).reshape(len(d), 4) / self.area

    def stress(self, d):
        """(k, 4) ``sigma = (1/A) sum_c f_c l_c^T`` of particle-network values ``d``."""
        return self.flux(d, 0.0)

    def diagonal_blocks(self, weight):
        """(n, 3, 3) per-node diagonal blocks of ``K`` (a bond to its own image included)."""
        pos = self._pattern.diagonal
        blocks = self._vector_data[pos]
        if weight > 0 and math.isfinite(weight):
            blocks = blocks + weight * self._scalar_data[pos]
        return blocks


@dataclass(frozen=True, eq=False)
class RotatingDisks:
    """The 2D particle network with rotation in the terms of 3D's
    :class:`~granbounds.spatial.rotation3d.RotatingSpheres`, for the contact wrenches of
    :mod:`granbounds.network.wrenches`: three unknowns ``x[3p:3p+3] = (u_x, u_y, omega)`` a
    particle, couples of one component.

    A frozen record of the geometry and stiffness (``dataclasses.replace`` gives the same
    network with other contact stiffnesses); the kinematics are :class:`RotatingNetwork`'s.
    """

    n_particles: int
    tail: np.ndarray
    head: np.ndarray
    branch: np.ndarray  # (M, 2)
    stiffness: np.ndarray  # (M, 2, 2)
    arm: np.ndarray  # (M,) a = R_p / (R_p + R_q)
    volume: float  # the cell's area
    kn: np.ndarray
    kt: np.ndarray

    @classmethod
    def from_assembly(cls, assembly):
        from ..network.wrenches import particle_fields

        return cls(**particle_fields(assembly))

    @cached_property
    def network(self):
        """The :class:`RotatingNetwork` of these springs."""
        return RotatingNetwork(
            n_nodes=self.n_particles,
            tail=self.tail,
            head=self.head,
            vectors=self.branch,
            matrices=self.stiffness,
            gradient=_particle_gradient(self.branch, self.arm),
            moment_vectors=np.zeros((len(self.tail), 2)),
            area=self.volume,
            kn=self.kn,
            kt=self.kt,
        )

    @property
    def n_dofs(self):
        return 3 * self.n_particles

    def operator(self, k_omega):
        """CSR ``K`` (3N square) with couple stiffness ``k_omega`` (finite)."""
        return self.network.operator(k_omega)

    def relative_displacements(self, x, loadings=None):
        """(k, M, 2) ``delta_c`` of fields ``x`` (k, 3N), with ``E l_c`` if loadings given."""
        return self.network.relative_displacements(x, loadings)

    def rotation_jumps(self, x):
        """(k, M, 1) ``omega_q - omega_p``."""
        return self.network.rotation_jumps(x)[..., None]

    def deformations(self, x, loadings=None):
        """``(delta, rho)``: :meth:`relative_displacements` and :meth:`rotation_jumps` from
        one evaluation of the network's gradient."""
        d = self.network.edge_values(x)
        rho = d[..., 2:]
        delta = d[..., :2]
        if loadings is not None:
            delta = delta + self.network.uniform_values(loadings)[..., :2]
        return delta, rho


@dataclass(frozen=True)
class _Exact:
    x: np.ndarray  # (k, 3N)
    residual: float
    method: str
    factor_seconds: float
    solve_seconds: float
    zero_modes: dict
    non_rotating: np.ndarray | None = None  # (k, 3N) with omega = 0, k_omega = inf only


def _backward_error(K, x, b):
    """Normwise backward error ``|K x - b| / (|K| |x| + |b|)``, max over columns."""
    r = x @ K.T - b if sp.issparse(K) else x @ K.T - b
    k_norm = float(abs(K).sum(axis=1).max())
    denom = k_norm * np.abs(x).max(axis=1) + np.abs(b).max(axis=1)
    return float((np.abs(r).max(axis=1) / np.where(denom > 0, denom, 1.0)).max())


def _count_zero_modes(K, factor, max_modes=256):
    """Zero eigenvalues of the SPSD ``K`` (to 1e-9 of its largest row sum), using the factor
    of the regularised ``K + eps P`` (``0 <= eps P <= 1e-10 scale``).

    The regularisation lifts a zero mode of K to at most ``eps``; the other eigenvalues only
    go up, so the count is that of the eigenvalues of ``K + eps P`` below ``1e-9 scale``:
    the largest eigenvalues of its inverse, found by Lanczos on the factor.
    """
    n = K.shape[0]
    scale = float(abs(K).sum(axis=1).max())
    if n <= 400:
        w = np.linalg.eigvalsh(K.toarray())
        return int((w < 1e-9 * scale).sum()), False
    # Lanczos needs many exact solves: never through an iterative solver
    op = spla.LinearOperator((n, n), matvec=factor.direct().solve, dtype=np.float64)
    k = 8
    while True:
        k = min(k, n - 2)
        mu = spla.eigsh(op, k=k, which="LA", return_eigenvectors=False, tol=1e-6)
        zero = int((mu > 1.0 / (1e-9 * scale)).sum())
        if zero < k or k >= max_modes or k >= n - 2:
            return zero, zero == k
        k *= 4


def _factor(A, solver, what, three_per_node=True):
    try:
        return Factor(A, method=solver, block=3 if three_per_node else 2)
    except SolverError:
        n_zero, at_least = count_zero_modes(A, block=3 if three_per_node else 2)
        more = "at least " if at_least else ""
        raise FloppyNetworkError(
            f"the {what} has {more}{n_zero} zero-energy mode(s) besides the rigid translations "
            "that involve no particle rotation; its moduli are not determined",
            n_zero,
            at_least,
        ) from None


def _solve_finite(net, k_omega, b, solver, count_modes=True):
    """Exact fields at a finite ``k_omega``: pin particle 0, condense the free modes.

    Pins and free spins are fixed by adding to the diagonal (the right-hand side is zero on
    those modes), so the operator keeps its 3x3 node blocks for the fill-reducing ordering.
    """
    n = net.n_dofs
    diag = np.diagonal(net.diagonal_blocks(k_omega), axis1=1, axis2=2).ravel()
    scale = float(diag.max()) if n else 1.0
    is_rot = np.zeros(n, bool)
    is_rot[2::3] = True
    # a rotation unknown no spring or couple touches: exactly decoupled, fix it at zero
    free_spin = is_rot & (diag <= 1e-14 * scale)
    pin = np.zeros(n)
    pin[:2] = scale  # rigid translations
    pin[free_spin] = scale
    Kk = net.operator(k_omega, diagonal=pin)
    zero_modes = {"free_spins": int(free_spin.sum()), "rolling_and_gear": 0}
    # zero modes beyond the free spins exist only with free rotations or kt = 0
    singular = k_omega == 0 or bool((net.kt == 0).any())
    t0 = time.perf_counter()
    if singular:
        rot = is_rot & ~free_spin
        eps = REGULARISATION * float(np.median(diag[rot])) if rot.any() else 0.0
        reg = net.operator(k_omega, diagonal=pin + np.where(rot, eps, 0.0))
        factor = _factor(reg, solver, "rotating particle network")
    else:
        factor = _factor(Kk, solver, "rotating particle network")
    t1 = time.perf_counter()
    bk = b.copy()
    bk[:, free_spin] = 0.0
    xk = factor.solve(np.ascontiguousarray(bk.T)).T
    if singular:
        # iterative refinement against the unregularised operator: the right-hand side is
        # orthogonal to the zero modes, so the residual goes to round-off
        for _ in range(8):
            r = bk - xk @ Kk.T
            if np.abs(r).max() <= 1e-14 * max(np.abs(bk).max(), 1e-300):
                break
            xk = xk + factor.solve(np.ascontiguousarray(r.T)).T
        if count_modes:
            n_zero, at_least = _count_zero_modes(Kk, factor)
            zero_modes["rolling_and_gear"] = int(n_zero)
            if at_least:
                zero_modes["rolling_and_gear_at_least"] = True
        else:
            zero_modes["rolling_and_gear"] = None  # not counted
    t2 = time.perf_counter()
    return _Exact(
        x=xk,
        residual=_backward_error(Kk, xk, bk),
        method=factor.method,
        factor_seconds=t1 - t0,
        solve_seconds=t2 - t1,
        zero_modes=zero_modes,
    )


def _solve_infinite(net, b, solver):
    """Exact fields at ``k_omega = inf``: u and one global rotation Omega (Schur complement)."""
    Kf = net.force_operator
    n = net.n_dofs
    u_dofs = np.flatnonzero(np.arange(n) % 3 != 2)
    rot_dofs = np.arange(2, n, 3)
    pinned = u_dofs[2:]
    Kuu = Kf[pinned][:, pinned].tocsr()
    k_col = np.asarray(Kf[pinned][:, rot_dofs].sum(axis=1)).ravel()
    kappa = float(Kf[rot_dofs][:, rot_dofs].sum())
    bu = b[:, pinned]
    bO = b[:, rot_dofs].sum(axis=1)
    if (net.kt == 0).any() and len(pinned):
        n_zero, at_least = count_zero_modes(Kuu)
        if n_zero:
            raise FloppyNetworkError(
                f"the non-rotating particle network has {'at least ' if at_least else ''}"
                f"{n_zero} zero-energy mode(s) besides the rigid translations",
                n_zero,
                at_least,
            )
    t0 = time.perf_counter()
    factor = _factor(Kuu, solver, "non-rotating particle network", three_per_node=False)
    t1 = time.perf_counter()
    sol = factor.solve(np.ascontiguousarray(np.column_stack([bu.T, k_col]))).T
    y, z = sol[:-1], sol[-1]  # K^-1 b_u (k, n), K^-1 k (n,)
    schur = kappa - float(k_col @ z)
    zero_modes = {"free_spins": 0, "rolling_and_gear": 0}
    # compare with the stiffness a common rotation would meet if every spring resisted it
    # (the round-off of kn n n^T rot90(l) is not exactly zero when kt = 0)
    reference = float(
        np.sum(np.maximum(net.kn, net.kt) * np.einsum("ca,ca->c", net.vectors, net.vectors))
    )
    if schur <= 1e-12 * max(reference, 1e-300):
        omega = np.zeros(len(b))  # no spring resists a common rotation (kt = 0)
        zero_modes["free_spins"] = 1
    else:
        omega = (bO - y @ k_col) / schur
    u = y - omega[:, None] * z[None, :]
    t2 = time.perf_counter()
    x = np.zeros((len(b), n))
    x[:, pinned] = u
    x[:, rot_dofs] = omega[:, None]
    x0 = np.zeros((len(b), n))
    x0[:, pinned] = y
    # residual of the bordered system [[Kuu, k], [k^T, kappa]] [u; Omega] = [b_u; b_Omega]
    r_u = u @ Kuu.T + omega[:, None] * k_col[None, :] - bu
    r_o = u @ k_col + kappa * omega - bO
    k_norm = float(abs(Kuu).sum(axis=1).max()) + float(np.abs(k_col).max(initial=0.0))
    k_norm = max(k_norm, abs(kappa))
    size = np.maximum(np.abs(u).max(axis=1, initial=0.0), np.abs(omega))
    denom = k_norm * size + np.maximum(np.abs(bu).max(axis=1, initial=0.0), np.abs(bO))
    res = np.maximum(np.abs(r_u).max(axis=1, initial=0.0), np.abs(r_o)) / np.where(
        denom > 0, denom, 1.0
    )
    return _Exact(
        x=x,
        residual=float(res.max()),
        method=factor.method,
        factor_seconds=t1 - t0,
        solve_seconds=t2 - t1,
        zero_modes=zero_modes,
        non_rotating=x0,
    )


class _Span:
    """Energies of the fields ``base_i + sum_k a_ki dir_k`` from their edge values.

    ``d_base`` (4, M, 3) are the edge values of the fields of the four unit loadings,
    ``d_dirs`` (m, M, 3) those of the directions (no loading).  Every such field is
    admissible; its 4x4 tensor is ``H_bb + a^T H_db + H_db^T a + a^T H_dd a``.
    """

    def __init__(self, net, weight, d_base, d_dirs):
        self.H_dd = net.energy_form(d_dirs, d_dirs, weight)
        self.H_db = net.energy_form(d_dirs, d_base, weight)
        self.H_bb = net.energy_form(d_base, d_base, weight)

    def tensor(self, coef):
        """(4, 4) energy tensor of the fields with coefficients ``coef`` (m, 4)."""
        T = self.H_bb + coef.T @ self.H_db + self.H_db.T @ coef + coef.T @ self.H_dd @ coef
        return 0.5 * (T + T.T)

    def ritz(self):
        """(m, 4) coefficients of the least-energy fields (pseudo-inverse: directions of
        round-off zero energy are dropped, their coefficient is arbitrary)."""
        lam, V = np.linalg.eigh(self.H_dd)
        scale = max(
            float(np.abs(lam).max(initial=0.0)), float(np.abs(np.diag(self.H_bb)).max()), 1e-300
        )
        keep = lam > 1e-12 * scale
        return -(V[:, keep] / lam[keep]) @ (V[:, keep].T @ self.H_db)


def _ritz(net, weight, base, directions, loadings):
    """Best fields ``base_i + sum_k a_ki dir_k`` (energy minimised over ``a`` for each i).

    ``base`` (4, 3n) are fluctuation fields of the four ``loadings``, ``directions`` (m, 3n).
    Returns the improved fields (4, 3n) and the coefficients (m, 4).
    """
    span = _Span(net, weight, net.edge_values(base, loadings), net.edge_values(directions))
    coef = span.ritz()
    return base + coef.T @ directions, coef


def _tensor(net, weight, x, loadings=UNIT_LOADINGS):
    d = net.edge_values(x, loadings)
    return net.energy_form(d, d, weight), d


def _upper_bounds(net, k_omega, b):
    """Trial tensors of the uniform-strain and local-adjustment bounds (module docstring).

    Returns
    -------
    C : dict
        ``uniform_strain``, ``local_adjusted`` and ``local_ritz`` -> (4, 4).
    diagnostics : dict
    """
    n = net.n_dofs
    common = np.zeros((1, n))
    common[0, 2::3] = 1.0
    d_load = net.uniform_values(UNIT_LOADINGS)
    d_common = net.edge_values(common)
    omega = _Span(net, k_omega, d_load, d_common).ritz()  # (1, 4) best common rotation
    uniform = omega.T @ common
    # local adjustment: one block-Jacobi step from the uniform field, 3x3 per particle
    # (2x2 at k_omega = inf, where the rotations stay at the common value)
    K = net.force_operator if not math.isfinite(k_omega) else net.operator(k_omega)
    residual = b - uniform @ K.T
    blocks = net.diagonal_blocks(k_omega)
    if not math.isfinite(k_omega):
        blocks = blocks.copy()
        blocks[:, 2, :] = blocks[:, :, 2] = 0.0
    step = _local_step(blocks, residual)
    # the span of the common rotation and the four steps holds all three fields
    span = _Span(net, k_omega, d_load, np.concatenate([d_common, net.edge_values(step)]))
    unif_coef = np.vstack([omega, np.zeros((4, 4))])
    coef = span.ritz()
    C = {
        "uniform_strain": span.tensor(unif_coef),
        "local_adjusted": span.tensor(unif_coef + np.vstack([np.zeros((1, 4)), np.eye(4)])),
        "local_ritz": span.tensor(coef),
    }
    return C, {"common_rotation": omega[0].tolist(), "ritz_coefficients": coef.tolist()}


def _local_step(blocks, residual):
    from .rotation_statics import local_step

    return local_step(blocks, residual)


def _estimates(C, D):
    moduli = {}
    for name, e in LOADINGS.items():
        values = {est: None for est in ESTIMATES}
        for est, T in C.items():
            values[est] = strain_modulus(T, e)
        for est, T in D.items():
            values[est] = stress_modulus(T, e)
        moduli[name] = Estimates(loading=name, **values)
    moduli["G"] = shear_mean(moduli["G_pure"], moduli["G_simple"])
    return moduli


class _Problem:
    """One pruned assembly with both rotating networks, shared between couple stiffnesses."""

    def __init__(self, assembly, kn, kt, check_planar, solver):
        from .rotation_statics import (
            SYMMETRIC_LOADINGS,
            rotating_polygon_network,
            uniform_moment_potentials,
        )

        t0 = time.perf_counter()
        if kn is not None or kt is not None:
            assembly = assembly.with_stiffness(kn=kn, kt=kt)
        self.pruned, self.removal = assembly.without_rattlers(check_planar=check_planar)
        self.faces = polygons(self.pruned, check_planar=check_planar)
        self.net = RotatingNetwork.from_assembly(self.pruned)
        self.b = self.net.rhs(UNIT_LOADINGS)
        self.solver = solver
        self.dual = None
        self.rigid_tangent = bool((self.net.kt > 0).all())
        if self.rigid_tangent:
            self.dual = rotating_polygon_network(self.pruned, self.faces)
            b0 = self.dual.rhs(SYMMETRIC_LOADINGS, 0.0)
            self.dual_rhs = (b0, self.dual.rhs(SYMMETRIC_LOADINGS, 1.0) - b0)
            self.dual_uniform = uniform_moment_potentials(self.dual, SYMMETRIC_LOADINGS, solver)
        self.setup_seconds = time.perf_counter() - t0

    def analyze(self, k_omega, dual_exact=True):
        from .rotation_statics import SYMMETRIC_PROJECTOR, lower_bounds

        pruned, net = self.pruned, self.net
        check_k_omega_range(pruned, k_omega)
        t0 = time.perf_counter()
        if math.isfinite(k_omega):
            exact = _solve_finite(net, k_omega, self.b, self.solver)
        else:
            exact = _solve_infinite(net, self.b, self.solver)
        C_exact, d_exact = _tensor(net, k_omega, exact.x)
        Cu, upper_diag = _upper_bounds(net, k_omega, self.b)
        C_ritz = Cu["local_ritz"]
        C = {
            "uniform_strain": Cu["uniform_strain"],
            "local_upper": Cu["local_adjusted"],
            "exact_strain": C_exact,
        }
        local_field = "adjusted"
        if any(
            strain_modulus(C["local_upper"], e) > strain_modulus(C["uniform_strain"], e)
            for e in LOADINGS.values()
        ):
            C["local_upper"] = C_ritz
            local_field = "ritz"
        stress = net.stress(d_exact).T  # column j: stress of unit gradient j
        Cfull = 0.5 * (stress + stress.T)
        t1 = time.perf_counter()
        diagnostics = {}
        refused = {}
        Dfull = None
        if self.dual is not None and k_omega > 0:
            D, Dfull, dual_diag = lower_bounds(
                self.dual, k_omega, self.dual_rhs, self.dual_uniform, self.solver, dual_exact
            )
            diagnostics.update(dual_diag)
            if Dfull is not None:
                diagnostics["duality_error"] = float(
                    np.abs(Cfull @ Dfull - SYMMETRIC_PROJECTOR).max()
                )
                worst = max(
                    diagnostics["duality_error"],
                    diagnostics["polygons"]["energy_vs_strain_tensor"],
                )
                if worst > ACCURACY_LIMIT:
                    # the particle side passed its own check: an inaccurate polygon solve
                    # (1/k_omega >> 1/kn at small k_omega) is replaced by duality, and said so
                    diagnostics["dual_exact_failed"] = (
                        f"the rotating polygon-network solve is accurate only to {worst:.1e} "
                        f"at k_omega/(kn R_avg^2) = {k_omega / couple_stiffness_unit(pruned):.3g}"
                        "; exact_stress from duality"
                    )
                    Dfull = None
            if Dfull is None:
                D["exact_stress"] = np.linalg.pinv(
                    SYMMETRIC_PROJECTOR @ Cfull @ SYMMETRIC_PROJECTOR
                )
                diagnostics["exact_stress_from"] = "pseudo-inverse of the stiffness tensor"
        else:
            D = {
                "exact_stress": np.linalg.pinv(
                    SYMMETRIC_PROJECTOR @ Cfull @ SYMMETRIC_PROJECTOR, hermitian=True, rcond=1e-10
                )
            }
            diagnostics["exact_stress_from"] = "pseudo-inverse of the stiffness tensor (duality)"
            reason = (
                "kt = 0 on some contacts: the contact compliance 1/kt is infinite, so no "
                "equilibrated force field has finite complementary energy (eq. 8)"
                if self.dual is None
                else "k_omega = 0: a contact couple has infinite compliance 1/k_omega, so an "
                "admissible field needs forces alone in moment balance, which uniform force "
                "potentials do not give; any k_omega > 0 has both lower bounds"
            )
            refused = {"local_lower": reason, "uniform_stress": reason}
        t2 = time.perf_counter()
        moduli = _estimates(C, D)
        # the exact solves lose about cond digits of round-off: compliances span 1/kn to
        # 1/kt, couples 1/k_omega against them
        unit = couple_stiffness_unit(pruned)
        cond = float(np.max(net.kn) / np.min(net.kt)) if self.rigid_tangent else 1.0
        if 0 < k_omega < math.inf:
            cond *= max(k_omega / unit, unit / k_omega, 1.0)
        tolerance = CHAIN_RTOL + 64 * np.finfo(float).eps * cond
        worst = max(m.chain_violation() for m in moduli.values())
        if worst > tolerance:
            bad = max(moduli.values(), key=lambda m: m.chain_violation())
            raise BoundChainError(
                f"the bound chain with rotation fails for {bad.loading} by {worst:.3g} "
                f"(relative) at k_omega = {k_omega}: {bad.as_dict()}"
            )
        diagnostics.update(
            {
                "k_omega": k_omega if math.isfinite(k_omega) else "inf",
                "k_omega_scaled": k_omega / unit if math.isfinite(k_omega) else "inf",
                "R_avg": float(np.mean(pruned.r)),
                "contact_point": "x_p + a l, a = R_p / (R_p + R_q)",
                "degree_one_particles": int((pruned.degree == 1).sum()),
                "zero_modes": exact.zero_modes,
                "rotating": {
                    "solver": exact.method,
                    "residual": exact.residual,
                    "n_unknowns": int(
                        net.n_dofs if math.isfinite(k_omega) else 2 * net.n_particles + 1
                    ),
                    "energy_vs_stress_tensor": float(
                        np.abs(C_exact - stress).max() / max(np.abs(stress).max(), 1e-300)
                    ),
                },
                "local_upper_field": local_field,
                "local_ritz": {name: strain_modulus(C_ritz, e) for name, e in LOADINGS.items()},
                "bound_chain": {
                    "holds": True,
                    "max_violation": worst,
                    "tolerance": float(tolerance),
                },
                "seconds": {
                    "setup": self.setup_seconds,
                    "factor": exact.factor_seconds,
                    "solve": exact.solve_seconds,
                    "particles": t1 - t0,
                    "polygons": t2 - t1,
                    "total": self.setup_seconds + time.perf_counter() - t0,
                },
                **upper_diag,
            }
        )
        if exact.non_rotating is not None:
            C0, _ = _tensor(net, k_omega, exact.non_rotating)
            diagnostics["non_rotating_exact_strain"] = {
                name: strain_modulus(C0, e) for name, e in LOADINGS.items()
            }
        trial = {k: C[k] for k in ("uniform_strain", "local_upper")}
        trial.update({k: D[k] for k in ("local_lower", "uniform_stress") if k in D})
        return make_analysis(
            pruned,
            self.removal,
            moduli,
            (trial, Cfull, Dfull),
            refused,
            diagnostics,
            self.faces.n_polygons,
        )


def analyze_rotating(
    assembly, k_omega, kn=None, kt=None, solver="auto", check_planar=True, dual_exact=True
):
    """Exact moduli and the four bounds of an assembly of rotating particles (eq. 6).

    Parameters
    ----------
    assembly : Assembly
    k_omega : float
        Couple stiffness ``k_omega >= 0`` (eq. 6); ``np.inf`` gives the non-rotating network
        with the one global rotation relaxed.
    kn, kt : float or (M,) array, optional
        Override the contact stiffnesses of the assembly.
    solver : str
        Sparse solver back end (:mod:`granbounds.network.solve`).
    check_planar : bool
        Run the crossing test when counting polygons.
    dual_exact : bool
        Solve the rotating polygon network exactly (``exact_stress`` and the duality
        check); if False ``exact_stress`` is the pseudo-inverse of the stiffness tensor.

    Returns
    -------
    Analysis
        Same JSON contract as :func:`granbounds.analysis.moduli.analyze`: all six estimates for
        ``k_omega > 0`` and ``kt > 0`` (the lower bounds from the rotating polygon network,
        :mod:`granbounds.planar.rotation_statics`), ``compliance_tensor`` from its exact solution
        and ``diagnostics["duality_error"] = |Cfull Dfull - P_sym|`` (symmetric loadings).
        At ``k_omega = 0`` or with ``kt = 0`` the two lower bounds are refused (reason in
        ``refused``) and ``exact_stress`` comes from the stiffness tensor.

    Raises
    ------
    GranboundsError
        ``k_omega`` negative or not a number.
    FloppyNetworkError, TopologyError, BoundChainError
    """
    k_omega = _check_k_omega(k_omega)
    return _Problem(assembly, kn, kt, check_planar, solver).analyze(k_omega, dual_exact)


def sweep_k_omega(
    assembly, k_omegas, kn=None, kt=None, solver="auto", check_planar=True, progress=None
):
    """:func:`analyze_rotating` at several couple stiffnesses, sharing the geometry.

    Both networks, their right-hand sides and the uniform moment potentials are built once;
    the operators are refactored for every ``k_omega`` (Fig. 3 of the paper).  ``progress``
    (:mod:`granbounds.progress`) receives one unit per ``k_omega``.

    Returns
    -------
    list of Analysis
    """
    ks = [_check_k_omega(k) for k in k_omegas]
    problem = _Problem(assembly, kn, kt, check_planar, solver)
    results = []
    with as_reporter(progress).task("k_omega values", total=len(ks), unit="solves") as task:
        for k in ks:  # one factorisation of each network each
            results.append(problem.analyze(k))
            task.set_status(f"k_omega {k:.3g} done")
            task.update()
    return results


def fig3_row(k_scaled, k_omega, analysis):
    """One row of the Fig. 3 table: every estimate of every modulus, the relative width of
    the local bracket ``(local_upper - local_lower) / exact_strain`` and the duality error."""
    row = {"k_omega_scaled": k_scaled, "k_omega": k_omega}
    # the strain side first, as before the lower bounds existed (CSV column order)
    order = ("exact_strain", "local_upper", "uniform_strain")
    order += ("exact_stress", "local_lower", "uniform_stress")
    for name, m in analysis.moduli.items():
        for est in order:
            row[f"{name}_{est}"] = getattr(m, est)
        row[f"{name}_bracket"] = (m.local_upper - m.local_lower) / m.exact_strain
        row[f"{name}_uniform_bracket"] = (m.uniform_strain - m.uniform_stress) / m.exact_strain
    row["duality_error"] = analysis.diagnostics["duality_error"]
    return row


def couple_stiffness_scale(assembly):
    """``kn R_avg^2``: the unit of ``k_omega`` in Fig. 3 (mean kn, mean radius, rattlers
    removed; :func:`granbounds.core.limits.couple_stiffness_unit`)."""
    return couple_stiffness_unit(assembly.without_rattlers()[0])


def exact_moduli(assembly, k_omega=None, solver="auto", count_modes=False):
    """Exact strain-controlled moduli only (no bounds, no polygons): K, G_pure, G_simple, G.

    ``k_omega=None`` gives the non-rotating particles of :func:`granbounds.analysis.moduli.analyze`
    (rotations held at zero); a number gives rotating particles (eq. 6), ``np.inf`` the
    non-rotating network with the global rotation relaxed.

    ``count_modes`` counts the zero-energy modes at ``k_omega = 0`` (a shift-invert Lanczos
    run, slower than the solve itself); the moduli do not need it.

    Returns
    -------
    dict
        name -> modulus, and ``"seconds"``: time of the assembly, factorisation and solve.
    """
    t0 = time.perf_counter()
    pruned, _ = assembly.without_rattlers()
    net = RotatingNetwork.from_assembly(pruned)
    b = net.rhs(UNIT_LOADINGS)
    if k_omega is None:
        ex = _solve_infinite(net, b, solver)
        x, k = ex.non_rotating, np.inf
    else:
        k = _check_k_omega(k_omega)
        if math.isfinite(k):
            ex = _solve_finite(net, k, b, solver, count_modes=count_modes)
        else:
            ex = _solve_infinite(net, b, solver)
        x = ex.x
    C, _ = _tensor(net, k, x)
    out = {name: strain_modulus(C, e) for name, e in LOADINGS.items()}
    out["G"] = 0.5 * (out["G_pure"] + out["G_simple"])
    out["seconds"] = time.perf_counter() - t0
    return out
