"""Equilibrated contact forces without polygons: lower bounds in any dimension (eq. 8).

The principle of minimum complementary energy (eq. 8) needs contact forces ``f_c`` that are in
force balance at every particle and have the prescribed average stress

    sum_{c: head = p} f_c - sum_{c: tail = p} f_c = 0        (D^T f = 0, every particle p)
    (1/V) sum_c f_c l_c^T = sigma                           (d^2 linear conditions)

(``f_c`` is the force that particle ``p = tail[c]`` exerts on ``q = head[c]``).  In 2D the
polygon network's force potentials (eq. 11) parametrise this affine space; in 3D there are no
polygons, but the space is still affine: a particular field with average stress ``sigma``
plus the self-equilibrated fields (the cycle space of the contact graph, a constant force
circulating around any closed loop of contacts).

This module reaches the space by **projection**.  For weights ``W = blockdiag(W_c)`` the
closest equilibrated field to any ``f*`` in the ``W`` norm is

    f = f* + W^-1 (D u + Lambda l)        with   D^T W^-1 (D u + Lambda l) = -D^T f*
                                                 and the average stress sigma,

where ``u`` (particle vectors) and ``Lambda`` (d x d) are Lagrange multipliers: the correction
is the compatible field of the network with edge matrices ``W_c^-1`` (a displacement
fluctuation ``u`` and a uniform gradient ``Lambda``), so one factorisation of that network's
operator ``D^T W^-1 D`` serves every projection.  Two weightings matter:

``W_c = I / w_c`` (scalar weights, default ``w_c = kn_c``)
    The operator is a scalar graph Laplacian (weights ``w_c``) acting on each component
    separately: ``N x N`` instead of ``dN x dN``, much cheaper to factorise.  Projecting
    ``f* = 0`` gives the ``W``-minimum-norm equilibrated field with average stress ``sigma``:
    the exact force field of the same network with ``kt = kn`` (a vector resistor network).
    Its complementary energy is the 3D **uniform-stress** bound; at ``lambda = kt/kn = 1`` it
    is the exact stress-controlled solution (the compliance ``C_c = I/kn_c`` is then the
    weight itself).
``W_c = C_c`` (the contact compliances)
    The operator is the particle network's stiffness operator ``K = D^T S D``; projecting
    ``f* = 0`` minimises the complementary energy itself: the exact stress-controlled
    solution, by duality ``f = S Delta_exact(E)`` with ``E = inv(Cfull) sigma`` (the
    Lagrange multiplier of the stress condition is the macroscopic strain).  The same
    factorisation as the strain-controlled problem, so it buys no new number: it is kept for
    the tests (in 2D it must reproduce the polygon network's ``exact_stress``).

Any equilibrated field is a rigorous bound only if it is equilibrated to round-off, so every
projection ends with an exact correction on a spanning tree of the contact graph: the force
imbalance left by the linear solve at every particle is carried to the tree's root along the
tree's contacts (subtree sums, level by level), which makes ``D^T f`` vanish to the round-off
of those sums whatever the accuracy of the solve; the average stress is then restored with
the particular fields.  :meth:`EquilibriumProjector.residual` reports what is left.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from ..errors import SolverError, TopologyError
from .form import block_energy
from .solve import Factor


def force_imbalance(n_nodes, tail, head, forces):
    """(k, n, d) net force ``D^T f`` on every particle of the fields ``forces`` (k, M, d)."""
    k, _, d = forces.shape
    out = np.zeros((k, n_nodes, d))
    for i in range(k):
        for a in range(d):
            out[i, :, a] = np.bincount(head, forces[i, :, a], n_nodes) - np.bincount(
                tail, forces[i, :, a], n_nodes
            )
    return out


def mean_stress(forces, branch, volume):
    """(k, d^2) ``(1/V) sum_c f_c l_c^T`` flattened row by row (docs/theory/cell.rst)."""
    k, _, d = forces.shape
    return np.matmul(forces.transpose(0, 2, 1), branch).reshape(k, d * d) / volume


def complementary_energy_tensor(forces, compliances, volume):
    """``T_ij = (1/V) sum_c f_c(i) . C_c . f_c(j)`` for force fields ``forces`` (k, M, d).

    For the fields of the ``d^2`` unit stresses this is the trial compliance ``D_trial`` of
    an equilibrated field (docs/theory/moduli.rst): ``inv(D_trial) <= Cfull`` (Loewner).
    """
    T = block_energy(forces, compliances) / volume
    return 0.5 * (T + T.T)


@dataclass(frozen=True)
class _Tree:
    """A spanning tree of a connected graph, its nodes grouped by depth."""

    parent: np.ndarray  # (n,) parent node, -1 at the root
    edge: np.ndarray  # (n,) contact joining node and parent, -1 at the root
    sign: np.ndarray  # (n,) +1 if the node is the head of that contact, -1 if the tail
    levels: list  # node arrays, deepest last
    sweeps: list  # per level, deepest first: (nodes sorted by parent, run starts, parents)


def _spanning_tree(n, tail, head, forest=False):
    """A spanning tree of the contact graph from node 0 (with ``forest``, one tree per
    connected component, from its smallest node: interpenetrating networks)."""
    from scipy.sparse.csgraph import breadth_first_order

    from .rigidity import components

    m = len(tail)
    labels, roots = components(n, tail, head)
    if len(roots) != 1 and not forest:
        raise TopologyError(
            f"the contact network has {len(roots)} connected clusters: remove the detached "
            "ones first (Assembly.without_rattlers)"
        )
    # one breadth-first search from a virtual node n joined to every root
    rows = np.concatenate([tail, np.full(len(roots), n)])
    cols = np.concatenate([head, roots])
    graph = sp.coo_matrix((np.ones(len(rows)), (rows, cols)), shape=(n + 1, n + 1)).tocsr()
    _, parent = breadth_first_order(graph, n, directed=False, return_predecessors=True)
    parent = parent[:n].astype(np.int64)
    parent[roots] = -1
    child = np.arange(n)
    nonroot = parent >= 0
    # one contact joining each node to its parent (either orientation)
    key = np.concatenate([tail * n + head, head * n + tail])
    val = np.concatenate([np.arange(m), np.arange(m)])
    sgn = np.concatenate([np.ones(m, np.int64), -np.ones(m, np.int64)])
    srt = np.argsort(key, kind="stable")
    key, val, sgn = key[srt], val[srt], sgn[srt]
    edge = np.full(n, -1, np.int64)
    sign = np.zeros(n, np.int64)
    at = np.searchsorted(key, parent[nonroot] * n + child[nonroot])
    edge[nonroot] = val[at]
    sign[nonroot] = sgn[at]  # +1: contact parent -> node, the node is its head
    # depth by pointer jumping (log of the depth steps)
    depth = nonroot.astype(np.int64)
    anc = np.where(nonroot, parent, child)
    while True:
        more = parent[anc] >= 0
        if not more.any():
            break
        depth[more] += depth[anc[more]]
        anc = np.where(more, anc[anc], anc)
    srt = np.argsort(depth, kind="stable")
    bounds = np.searchsorted(depth[srt], np.arange(1, depth.max() + 2))
    levels = [srt[bounds[i] : bounds[i + 1]] for i in range(len(bounds) - 1)]
    sweeps = []
    for nodes in levels[:0:-1]:  # deepest level first; depth 1 feeds only the root
        srt = nodes[np.argsort(parent[nodes], kind="stable")]
        par = parent[srt]
        starts = np.flatnonzero(np.r_[True, par[1:] != par[:-1]])
        sweeps.append((srt, starts, par[starts]))
    return _Tree(parent=parent, edge=edge, sign=sign, levels=levels, sweeps=sweeps)


class EquilibriumProjector:
    """Projection of contact force fields onto the equilibrated ones (module docstring).

    Parameters
    ----------
    n_nodes : int
        Number of particles (a connected network spanning the cell, or several that
        interpenetrate: each spans it).
    tail, head : (M,) int arrays
        Contact ``c`` joins ``tail[c] = p`` to ``head[c] = q``.
    branch : (M, d) array
        Branch vectors ``l_c``.
    volume : float
        Cell area (2D) or volume (3D).
    weights : (M,) array or (M, d, d) array, optional
        ``W_c^-1``: scalar ``w_c`` (``W_c = I / w_c``, a scalar graph Laplacian; default 1)
        or symmetric positive-definite blocks (e.g. the contact stiffnesses ``S_c``, for
        ``W_c = C_c``).
    solver : str
        Sparse solver back end (:mod:`granbounds.network.solve`) of the weighted Laplacian, or
        ``"cg"``: no factorisation, ``cg_iterations`` steps of Jacobi-preconditioned
        conjugate gradients on all right-hand sides at once (scalar weights only).  The
        projection is then not quite the closest field, but the tree correction still
        equilibrates it to round-off, so it is as rigorous (for large 3D networks, whose
        Cholesky factors do not fit the time); or ``"amg"``: conjugate gradients
        preconditioned by smoothed-aggregation multigrid V-cycles
        (:mod:`granbounds.network.multigrid`) to the relative residual ``amg_rtol``, all
        right-hand sides at once (scalar weights only): close to the exact projection at a
        cost linear in the size.
    cg_iterations : int
        Steps of the ``"cg"`` solver.
    amg_rtol : float
        Relative residual of the ``"amg"`` solver.

    Attributes
    ----------
    particular : (d^2, M, d) array
        Equilibrated fields with the unit average stresses (components 11, 12, ..., dd): the
        ``W``-minimum-norm ones.
    residual_particular : float
        Their relative equilibrium residual.
    """

    def __init__(
        self,
        n_nodes,
        tail,
        head,
        branch,
        volume,
        weights=None,
        solver="auto",
        cg_iterations=60,
        amg_rtol=1e-6,
    ):
        t0 = time.perf_counter()
        self.n = int(n_nodes)
        self.tail = np.asarray(tail, np.int64)
        self.head = np.asarray(head, np.int64)
        self.branch = np.asarray(branch, float)
        self.volume = float(volume)
        self.dim = self.branch.shape[1]
        m = len(self.tail)
        w = np.ones(m) if weights is None else np.asarray(weights, float)
        self.scalar = w.ndim == 1
        self.weights = w
        self.cg_iterations = int(cg_iterations)
        self.amg_rtol = float(amg_rtol)
        self.solve_info = []
        if solver in ("cg", "amg") and not self.scalar:
            solver = "auto"
        # one tree per connected component: interpenetrating networks (core.clusters)
        self._tree = _spanning_tree(self.n, self.tail, self.head, forest=True)
        self._build_factor(solver)
        self.seconds = {"factor": time.perf_counter() - t0}
        t1 = time.perf_counter()
        d = self.dim
        B = np.eye(d * d).reshape(d * d, d, d)
        uniform = np.einsum("kab,cb->kca", B, self.branch)  # B_j l_c
        fields = self.equilibrate(self._apply_weights(uniform))
        self.particular, C1 = unit_stress_fields(
            fields,
            lambda f: mean_stress(f, self.branch, self.volume),
            "equilibrated force field reaches every average stress",
        )
        self.unit_stiffness = 0.5 * (C1 + C1.T)
        self.residual_particular = self.residual(self.particular)
        self.seconds["particular"] = time.perf_counter() - t1

    @property
    def method(self):
        """The solver of the weighted Laplacian (``"cg"`` or the factor's back end)."""
        if self._method in ("cg", "amg") or self._factor is None:
            return self._method
        return self._factor.method

    # -- the weighted network -----------------------------------------------------------
    def _apply_weights(self, v):
        """``W^-1 v`` for (k, M, d) ``v``."""
        if self.scalar:
            return self.weights[None, :, None] * v
        return np.einsum("cab,kcb->kca", self.weights, v)

    def _build_factor(self, solver):
        n, d = self.n, self.dim
        t, h = self.tail, self.head
        loop = t == h
        t, h = t[~loop], h[~loop]
        if self.scalar:
            w = self.weights[~loop]
            A = sp.coo_matrix(
                (np.concatenate([-w, -w]), (np.concatenate([t, h]), np.concatenate([h, t]))),
                shape=(n, n),
            ).tocsr()
            A = A + sp.diags(-np.asarray(A.sum(axis=1)).ravel())
            self._block = 1
        else:
            from .form import Network

            net = Network(
                n_nodes=n,
                tail=self.tail,
                head=self.head,
                vectors=self.branch,
                matrices=self.weights,
                area=self.volume,
            )
            A = net.operator
            self._block = d
        self._operator = A.tocsr()
        b = self._block
        self._method = solver
        if solver in ("cg", "amg"):
            self._factor = None
            self._pinned = None
            if solver == "amg":
                from .multigrid import BlockAMG

                self._amg = BlockAMG(self._operator)
            return
        # pin the root of every tree (node 0 of a connected network)
        roots = np.flatnonzero(self._tree.parent < 0)
        free = np.ones(n * b, bool)
        free[(b * roots[:, None] + np.arange(b)).ravel()] = False
        self._free = free
        if len(roots) == 1:
            self._pinned = self._operator[b:, b:].tocsc()
        else:
            self._pinned = self._operator[free][:, free].tocsc()
        if free.any():
            try:
                self._factor = Factor(
                    self._pinned,
                    method=solver,
                    block=b,
                    ordering="metis" if self.dim == 3 else "amd",
                )
            except SolverError as exc:
                raise SolverError(
                    f"the weighted contact network of the equilibrium projection: {exc}"
                ) from None
        else:
            self._factor = None

    def _solve(self, R):
        """Fluctuations ``u`` (k, n, d) with ``(D^T W^-1 D) u = R`` for (k, n, d) ``R``."""
        k, n, d = R.shape
        u = np.zeros_like(R)
        if self._method == "cg":
            cols = R.transpose(1, 0, 2).reshape(n, k * d)
            x = _jacobi_cg(self._operator, cols, self.cg_iterations)
            return x.reshape(n, k, d).transpose(1, 0, 2)
        if self._method == "amg":
            from .multigrid import block_pcg

            cols = R.transpose(1, 0, 2).reshape(n, k * d)
            x, info = block_pcg(self._operator, cols, self._amg.vcycle, rtol=self.amg_rtol)
            self.solve_info.append(info)
            return x.reshape(n, k, d).transpose(1, 0, 2)
        if self._factor is None:
            return u
        free = self._free
        if self._block == 1:
            cols = R.transpose(1, 0, 2).reshape(n, k * d)[free]
            x = self._factor.solve(np.ascontiguousarray(cols))
            # one step of iterative refinement
            x += self._factor.solve(np.ascontiguousarray(cols - self._pinned @ x))
            u[:, free] = x.reshape(-1, k, d).transpose(1, 0, 2)
        else:
            cols = R.reshape(k, n * d).T[free]
            x = self._factor.solve(np.ascontiguousarray(cols))
            x += self._factor.solve(np.ascontiguousarray(cols - self._pinned @ x))
            u.reshape(k, n * d)[:, free] = x.T
        return u

    # -- projections ----------------------------------------------------------------------
    def equilibrate(self, forces):
        """The closest (``W`` norm) field in force balance at every particle, (k, M, d).

        Its average stress is not controlled; see :meth:`project`.
        """
        forces = np.asarray(forces, float)
        r = self._imbalance(forces)
        u = self._solve(-r)
        du = u[:, self.head] - u[:, self.tail]
        out = forces + self._apply_weights(du)
        return self._tree_correction(out)

    def project(self, forces, sigma):
        """Equilibrated fields with average stresses ``sigma`` closest to ``forces``.

        Parameters
        ----------
        forces : (k, M, d) array
        sigma : (k, d, d) or (k, d^2) array

        Returns
        -------
        (k, M, d) array
        """
        k = len(forces)
        sigma = np.asarray(sigma, float).reshape(k, -1)
        f = self.equilibrate(forces)
        gap = sigma - mean_stress(f, self.branch, self.volume)
        return f + np.einsum("ki,icx->kcx", gap, self.particular)

    def minimum_norm(self, sigma):
        """The ``W``-minimum-norm equilibrated fields with average stresses ``sigma`` (k, ...)."""
        sigma = np.asarray(sigma, float)
        return np.einsum("ki,icx->kcx", sigma.reshape(len(sigma), -1), self.particular)

    def self_equilibrated_part(self, forces):
        """``project(forces, 0)``: equilibrated, zero average stress (k, M, d)."""
        return self.project(forces, np.zeros((len(forces), self.dim**2)))

    def _tree_correction(self, forces):
        """Remove the force imbalance exactly: carry it along the spanning tree to its root."""
        tree = self._tree
        r = self._imbalance(forces)  # (k, n, d)
        k, n, d = r.shape
        s = np.ascontiguousarray(r.transpose(1, 0, 2)).reshape(n, k * d)
        # subtree sums, level by level: each node's children summed in one reduceat
        for nodes, starts, parents in tree.sweeps:
            s[parents] += np.add.reduceat(s[nodes], starts, axis=0)
        s = s.reshape(n, k, d).transpose(1, 0, 2)
        out = forces.copy()
        nodes = np.flatnonzero(tree.parent >= 0)
        # contact e joins node p to its parent: adding g to f_e changes p's imbalance by
        # sign * g, so g = -sign * (imbalance of p's subtree) balances the subtree
        out[:, tree.edge[nodes]] -= tree.sign[nodes][None, :, None] * s[:, nodes]
        return out

    def _imbalance(self, forces):
        """``D^T f`` (k, n, d) of fields (k, M, d): one sparse product per field."""
        if getattr(self, "_incidence", None) is None:
            m = len(self.tail)
            rows = np.concatenate([self.head, self.tail])
            vals = np.concatenate([np.ones(m), -np.ones(m)])
            cols = np.concatenate([np.arange(m), np.arange(m)])
            self._incidence = sp.csr_matrix((vals, (rows, cols)), shape=(self.n, m))
        forces = np.asarray(forces, float)
        return np.stack([self._incidence @ f for f in forces])

    def residual(self, forces):
        """Relative equilibrium residual ``max_p |D^T f|_p / max_c |f_c|`` (max over fields)."""
        r = self._imbalance(forces)
        scale = np.abs(forces).max()
        return float(np.abs(r).max() / scale) if scale > 0 else 0.0


def unit_stress_fields(fields, coordinates, what):
    """Combinations of admissible ``fields`` (k, M, w) with the k unit stresses.

    ``coordinates(fields)`` (k, k) are the fields' stress coordinates; column j of its
    transpose ``C1`` is the stress of field j, so ``fields . inv(C1)`` has the unit stresses,
    restored exactly afterwards (``inv(C1)`` carries the round-off of ``C1``).  ``what``
    completes the message "no ... : the network does not span the cell" of a singular
    ``C1``.  Returns the fields and ``C1``.
    """
    C1 = coordinates(fields).T
    try:
        inv = np.linalg.inv(C1)
    except np.linalg.LinAlgError:
        raise TopologyError(f"no {what}: the network does not span the cell") from None
    P = np.einsum("jcx,ji->icx", fields, inv)
    err = coordinates(P) - np.eye(len(C1))
    return P - np.einsum("jcx,ij->icx", P, err), C1


def _jacobi_cg(A, B, iterations):
    """``iterations`` steps of Jacobi-preconditioned CG on ``A X = B``, every column at once.

    ``A`` is a connected graph Laplacian (singular: constants); the right-hand sides sum to
    zero, and the iterates are kept at zero mean.
    """
    diag = A.diagonal()
    inv = np.where(diag > 0, 1.0 / np.where(diag > 0, diag, 1.0), 0.0)[:, None]
    X = np.zeros_like(B)
    R = B - B.mean(axis=0)
    Z = inv * R
    P = Z.copy()
    rz = np.einsum("ij,ij->j", R, Z)
    for _ in range(iterations):
        Q = A @ P
        pq = np.einsum("ij,ij->j", P, Q)
        alpha = np.where(pq > 0, rz / np.where(pq > 0, pq, 1.0), 0.0)
        X += alpha * P
        R -= alpha * Q
        Z = inv * R
        rz_new = np.einsum("ij,ij->j", R, Z)
        beta = np.where(rz > 0, rz_new / np.where(rz > 0, rz, 1.0), 0.0)
        P = Z + beta * P
        rz = rz_new
    return X - X.mean(axis=0)


def field_energies(fields, compliances, volume):
    """(k,) complementary energies ``(1/V) sum_c f_c . C_c . f_c`` of fields (k, M, d)."""
    return np.einsum("kca,cab,kcb->k", fields, compliances, fields) / volume


def ritz_lower(base, directions, compliances, volume, base_energy=None, reference=None):
    """Best equilibrated fields ``base + directions . Gamma`` (Loewner-least energy tensor).

    ``base`` (k, M, d) are equilibrated fields of the k unit stresses, ``directions``
    (m, M, d) self-equilibrated fields (zero average stress); every ``Gamma`` (m x k) gives
    equilibrated fields with the same average stresses, and the least-squares choice
    ``Gamma = -(G^T C G)^+ G^T C F`` minimises the whole k x k energy tensor in the Loewner
    sense, so the result is below both ``base`` and ``base + directions`` (any ``Gamma``).

    Both cuts are scale-free (ratios of energies of the same kind, whatever the units of the
    forces and compliances).  A direction is only as admissible as the round-off of what it
    was made from: the projection of forces ``F`` is self-equilibrated to ``eps |F|``, a
    difference of two fields of the unit stresses to ``eps |base|``; so a direction whose
    energy is below ``1e-10`` of ``reference`` (the energy of its source) is round-off and
    dropped.  Of the others, the combinations with an energy below ``1e-10`` of the largest
    eigenvalue of ``H_dd`` are dropped: the Gram matrix is accurate to round-off of its
    largest entries only (with ``kt << kn`` a direction's normal part is far below its
    tangential one).

    Parameters
    ----------
    base : (k, M, d) array
    directions : (m, M, d) array
    compliances : (M, d, d) array
    volume : float
    base_energy : (k, k) array, optional
        The complementary energy tensor of ``base`` if already known.
    reference : (m,) array, optional
        The energy of the source of each direction (:func:`field_energies` of the forces it
        was projected from); default the largest diagonal entry of ``base_energy``, for
        directions that are differences of fields of the unit stresses.

    Returns
    -------
    fields : (k, M, d) array
    tensor : (k, k) array
        Their complementary energy tensor (per unit volume).
    """
    H_dd = complementary_energy_tensor(directions, compliances, volume)
    H_db = block_energy(directions, compliances, base) / volume
    if reference is None:
        if base_energy is None:
            base_energy = complementary_energy_tensor(base, compliances, volume)
        reference = np.full(len(directions), float(np.abs(np.diag(base_energy)).max()))
    live = np.diag(H_dd) > 1e-10 * np.asarray(reference, dtype=float)
    gamma = np.zeros((len(directions), len(base)))
    if live.any():
        lam, V = np.linalg.eigh(H_dd[np.ix_(live, live)])
        keep = lam > 1e-10 * lam.max()
        gamma[live] = -(V[:, keep] / lam[keep]) @ (V[:, keep].T @ H_db[live])
    fields = base + np.einsum("jcx,jk->kcx", directions, gamma)
    return fields, complementary_energy_tensor(fields, compliances, volume)
