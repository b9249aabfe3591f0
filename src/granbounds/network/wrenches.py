"""Contact wrenches of rotating particles in force and moment balance, in 2D and 3D.

With rotation a statically admissible field is a contact **wrench** ``w_c = (f_c, kappa_c)``
at every contact: a force (``d`` components) and a couple (one component in 2D, three in 3D),
in force *and* moment balance at every particle, with the prescribed average stress
``sigma = (1/V) sum_c f_c l_c^T``.  Its complementary energy (eq. 8 with couples)::

    W* = 1/2 sum_c (f_c . C_c . f_c + |kappa_c|^2 / k_omega),   C_c = nn/kn + (I - nn)/kt,

bounds the stress-controlled stiffness from below; the minimiser over all admissible fields
is the exact stress-controlled solution.

Equilibrium is the transpose of the kinematics
-----------------------------------------------
The particle network with rotation (:class:`granbounds.network.particles.RotatingParticles`)
maps the particle unknowns ``x_p =
(u_p, omega_p)`` and the macroscopic gradient ``E`` to the contact deformations (eq. 6)::

    delta_c = E l_c + u_q - u_p + a (l_c x omega_p) + (1 - a) (l_c x omega_q),
    rho_c   = omega_q - omega_p,

``a = R_p / (R_p + R_q)``, the shared contact point ``x_c = x_p + a l_c`` (in 2D ``omega`` is
a scalar about the normal of the plane and ``l x omega = -omega rot90(l)``).  Virtual work
``sum_c (f_c . delta_c + kappa_c . rho_c)`` collects, for every particle::

    F_p = sum_{c: head = p} f_c - sum_{c: tail = p} f_c                (force balance)
    M_p = sum_{c: tail = p} (a f_c x l_c - kappa_c)
          + sum_{c: head = p} ((1 - a) f_c x l_c + kappa_c)           (moment balance)

(``f x l = f_1 l_2 - f_2 l_1`` in 2D) as the coefficients of ``u_p`` and ``omega_p``: ``f_c``
is the force that ``p = tail`` exerts on ``q = head`` at ``x_c`` and ``M_p`` the moment about
the centre of ``p``.  So the equilibrium operator is exactly ``B^T`` for the compatibility
operator ``B`` of the network (the tests check it against its arrays).  Summing ``M_p`` over
all particles gives the antisymmetric part of ``V sigma``: a field in moment balance has a
**symmetric** average stress.  Loadings are therefore the symmetric unit stresses, on the
orthonormal basis :func:`symmetric_basis`.

Projection
----------
For weights ``W = blockdiag(W_c)`` the closest admissible field to any ``w*`` is
``w = w* + W^-1 B z`` with ``(B^T W^-1 B) z = -B^T w*``, followed by the particular fields of
the stress.  ``B^T W^-1 B`` is the rotating network's own operator with edge blocks
``W^-1``, factorised once for every right-hand side.  The weights are

    W_c = blockdiag(I / kn_c, I / k_omega),

the complementary energy's own couple compliance and the normal compliance for all force
components (the non-rotating choice of :mod:`granbounds.network.statics`): the weighted
network is the rotating network with ``kt = kn``.  So the minimum-norm field is exact at
``kt = kn``, and as ``k_omega -> 0`` its couples are of order ``k_omega`` (energy
``|kappa|^2 / k_omega -> 0``): unlike force potentials held at the uniform stress (2D
``uniform_stress``), the projected fields do not lose their bound as the couple stiffness
vanishes.

``k_omega = inf``: couples cost nothing and balance any moment (their sum, the antisymmetric
stress, is zero for symmetric ``sigma``); the forces are the non-rotating projection
(:class:`granbounds.network.statics.EquilibriumProjector`, weights ``kn``) and the couples are
put in by the exact correction below.

Exact correction to round-off
-----------------------------
After the solve, a spanning tree of the contact graph carries the remaining wrench imbalance
of every subtree to its root.  Subtree sums are taken deepest level first, the moment
transported with its force: a child's subtree wrench ``(F, M)`` about the child's centre is
``(F, M + d x F)`` about the parent's, ``d`` the child's centre seen from the parent's
(``+-l_e`` along the tree contact ``e``).  The tree contact ``e`` of node ``v`` then carries
``g = -s F`` and ``h = -s M - r_v x g`` (``s = +1`` if ``v`` is the head of ``e``, ``r_v`` its
arm), which balances the subtree of ``v`` exactly; what the root is left with is
``sum_c L_c x f_c`` over the contacts outside the tree (``L_c`` the lattice vector that closes
the cycle of ``c`` in the tree's unwrapped positions; it is the antisymmetric part of
``V sigma``), which no tree contact can change.  Before the tree pass it is cancelled by
forces on ``d`` non-tree contacts of independent windings (minimum norm,
``sum_i L_i x g_i = -R``), so that after the pass every particle, the root included, is
balanced to the round-off of the sums.  :meth:`WrenchProjector.residual` reports force and
moment residuals.

``k_omega = 0`` (couples must vanish) is refused: the tree correction needs a couple on every
tree contact (one bond's force cannot carry an arbitrary moment).
"""

from __future__ import annotations

import math
import time
from dataclasses import replace

import numpy as np
import scipy.sparse as sp

from ..core.tensors import rotation_components as moment_components
from ..core.tensors import symmetric_basis
from ..errors import GranboundsError, TopologyError
from .exact import factor_or_floppy
from .statics import EquilibriumProjector, _spanning_tree, mean_stress, unit_stress_fields


def cross(a, b):
    """``a x b`` of (..., d) arrays: (..., 1) in 2D (the out-of-plane component), (..., 3)
    in 3D."""
    if a.shape[-1] == 2:
        return (a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0])[..., None]
    return np.cross(a, b)


def cross_matrix(l):
    """(M, r, d) ``[l]_x`` with ``[l]_x g = l x g`` (:func:`cross`) for the rows of ``l``."""
    if l.shape[1] == 2:
        return np.stack([-l[:, 1], l[:, 0]], axis=-1)[:, None, :]
    z = np.zeros(len(l))
    return np.stack(
        [
            np.stack([z, -l[:, 2], l[:, 1]], -1),
            np.stack([l[:, 2], z, -l[:, 0]], -1),
            np.stack([-l[:, 1], l[:, 0], z], -1),
        ],
        1,
    )


def _incidence(net):
    """(P, Q) CSR ``(N, M)`` incidence of the tails and heads of ``net``'s contacts."""
    n, m = net.n_particles, len(net.tail)
    cols = np.arange(m)
    P = sp.csr_matrix((np.ones(m), (net.tail, cols)), shape=(n, m))
    Q = sp.csr_matrix((np.ones(m), (net.head, cols)), shape=(n, m))
    return P, Q


def wrench_imbalance(net, wrenches, incidence=None):
    """(k, N, d + r) net force and moment about the centre on every particle.

    Written from the statics (forces at the shared contact point, arms ``a l`` and
    ``-(1 - a) l``; module docstring), not from the network's gradient: the tests check that
    it is its transpose.

    Parameters
    ----------
    net : RotatingParticles
    wrenches : (k, M, d + r) array
        ``(f_c, kappa_c)`` of ``k`` fields.
    incidence : tuple, optional
        The tail and head incidence matrices of ``net`` if already built.
    """
    w = np.asarray(wrenches, float)
    k, m, _ = w.shape
    d = net.branch.shape[1]
    f, kap = w[..., :d], w[..., d:]
    fxl = cross(f, net.branch[None])
    a = net.arm[None, :, None]
    on_tail = np.concatenate([-f, a * fxl - kap], axis=-1)  # (k, M, d + r)
    on_head = np.concatenate([f, (1.0 - a) * fxl + kap], axis=-1)
    n = net.n_particles
    P, Q = _incidence(net) if incidence is None else incidence
    width = w.shape[2]
    flat = lambda v: v.transpose(1, 0, 2).reshape(m, k * width)  # noqa: E731
    out = P @ flat(on_tail) + Q @ flat(on_head)
    return np.asarray(out).reshape(n, k, width).transpose(1, 0, 2)


def wrench_compliances(net, compliances, k_omega):
    """(M, d + r, d + r) ``blockdiag(C_c, I / k_omega)`` (zero couple block at ``inf``)."""
    m, d, _ = compliances.shape
    width = d + moment_components(d)
    out = np.zeros((m, width, width))
    out[:, :d, :d] = compliances
    if math.isfinite(k_omega):
        out[:, d:, d:] = np.eye(width - d) / k_omega
    return out


def contact_wrenches(net, x, k_omega, loadings):
    """(k, M, d + r) wrenches ``(S_c delta_c, k_omega rho_c)`` of compatible fields ``x``.

    ``x`` (k, n_dofs); at ``k_omega = inf`` the couples are set to zero (they are not
    determined by the kinematics and cost no complementary energy).
    """
    delta, rho = net.deformations(x, loadings)
    f = np.einsum("cab,kcb->kca", net.stiffness, delta)
    if math.isfinite(k_omega):
        kap = k_omega * rho
    else:
        kap = np.zeros(f.shape[:-1] + (moment_components(f.shape[-1]),))
    return np.concatenate([f, kap], axis=-1)


class WrenchProjector:
    """Projection of contact wrench fields onto the admissible ones (module docstring).

    Parameters
    ----------
    net : RotatingParticles
        The rotating particle network (pruned, connected, spanning the cell).
    k_omega : float
        ``0 < k_omega <= inf``: the couple weight ``W_kappa^-1 = k_omega I``.
    solver : str
        Sparse solver back end (:mod:`granbounds.network.solve`).

    Attributes
    ----------
    basis : (s, d^2) array
        :func:`symmetric_basis` of the dimension.
    particular : (s, M, d + r) array
        Admissible fields of the orthonormal symmetric unit stresses (``basis``), the
        ``W``-minimum-norm ones.
    """

    def __init__(self, net, k_omega, solver="auto"):
        if not k_omega > 0:
            raise GranboundsError(
                f"the wrench projection needs k_omega > 0 (couples on the tree), got {k_omega}"
            )
        t0 = time.perf_counter()
        self.net = net
        self.dim = d = net.branch.shape[1]
        self.width = d + moment_components(d)
        self.basis = symmetric_basis(d)
        self.k_omega = float(k_omega)
        self.finite = math.isfinite(self.k_omega)
        self.volume = net.volume
        self._incidence = _incidence(net)
        self._tree = _spanning_tree(net.n_particles, net.tail, net.head)
        self._tree_geometry()
        if self.finite:
            eye = np.broadcast_to(np.eye(d), net.stiffness.shape)
            self.weighted = replace(net, stiffness=net.kn[:, None, None] * eye, kt=net.kn)
            K = self.weighted.operator(self.k_omega)
            keep = np.ones(net.n_dofs, bool)
            keep[:d] = False  # translations of particle 0
            self._idx = np.flatnonzero(keep)
            self._K = K[self._idx][:, self._idx].tocsr()
            self._factor = factor_or_floppy(
                self._K, solver, 1, d, "weighted rotating network of the wrench projection"
            )
            self.method = self._factor.method
            self._forces = None
        else:
            self._forces = EquilibriumProjector(
                net.n_particles,
                net.tail,
                net.head,
                net.branch,
                net.volume,
                weights=net.kn,
                solver=solver,
            )
            self.method = self._forces.method
        self.seconds = {"factor": time.perf_counter() - t0}
        t1 = time.perf_counter()
        self._particular()
        self.seconds["particular"] = time.perf_counter() - t1

    # -- the spanning tree -----------------------------------------------------------------
    def _tree_geometry(self):
        net, tree, d = self.net, self._tree, self.dim
        n = net.n_particles
        X = np.zeros((n, d))
        for nodes in tree.levels:  # depth 1 first (the root is in no level)
            X[nodes] = (
                X[tree.parent[nodes]] + tree.sign[nodes][:, None] * net.branch[tree.edge[nodes]]
            )
        nonroot = np.flatnonzero(tree.parent >= 0)
        self._nodes = nonroot
        e = tree.edge[nonroot]
        s = tree.sign[nonroot]
        a = net.arm[e]
        self._arm = np.where(s[:, None] > 0, -(1.0 - a)[:, None], a[:, None]) * net.branch[e]
        in_tree = np.zeros(len(net.tail), bool)
        in_tree[e] = True
        L = X[net.head] - X[net.tail] - net.branch
        L[in_tree] = 0.0
        self._L = L
        self._root_edges = _independent_windings(L, d)
        # sum_i L_i x g_i = [L_1]x g_1 + ...: r x (d d), minimum-norm inverse
        A = np.concatenate(list(cross_matrix(L[self._root_edges])), axis=1)
        self._root_inverse = np.linalg.pinv(A)

    def _root_fix(self, root_moment):
        """(k, M, d + r) forces on the root contacts with ``sum_i L_i x g_i = -R``."""
        k, d = len(root_moment), self.dim
        w = np.zeros((k, len(self.net.tail), self.width))
        w[:, self._root_edges, :d] = (-root_moment @ self._root_inverse.T).reshape(k, d, d)
        return w

    def _tree_pass(self, w):
        """``w`` plus the tree contacts' wrenches that balance every subtree (in place)."""
        tree, d = self._tree, self.dim
        s = wrench_imbalance(self.net, w, self._incidence)  # (k, N, d + r)
        for nodes in tree.levels[:0:-1]:  # deepest level first; depth 1 feeds only the root
            par = tree.parent[nodes]
            off = tree.sign[nodes][:, None] * self.net.branch[tree.edge[nodes]]
            F = s[:, nodes, :d]
            moved = np.concatenate([F, s[:, nodes, d:] + cross(off[None], F)], axis=-1)
            np.add.at(s, (slice(None), par), moved)
        nodes = self._nodes
        sign = tree.sign[nodes][None, :, None]
        g = -sign * s[:, nodes, :d]
        h = -sign * s[:, nodes, d:] - cross(self._arm[None], g)
        e = tree.edge[nodes]
        w[:, e, :d] += g
        w[:, e, d:] += h
        return w

    def tree_correction(self, wrenches):
        """Balance every particle exactly: the root fix, then the subtree wrenches carried
        along the spanning tree (module docstring).  (k, M, d + r).

        The root is left with the round-off of the moments transported to it; that
        remainder, measured at the root, is removed by a second root fix whose own (tiny)
        imbalance is carried along the tree on its own.
        """
        d = self.dim
        w = np.array(wrenches, float)
        R = cross(self._L[None], w[..., :d]).sum(axis=1)  # (k, r) root moment, exactly
        w = self._tree_pass(w + self._root_fix(R))
        root = self._tree.parent < 0
        left = wrench_imbalance(self.net, w, self._incidence)[:, root, d:].sum(axis=1)
        return w + self._tree_pass(self._root_fix(left))

    # -- projections -----------------------------------------------------------------------
    def _solve_step(self, w):
        r = wrench_imbalance(self.net, w, self._incidence).reshape(len(w), -1)
        z = np.zeros_like(r)
        z[:, self._idx] = self._factor.solve(np.ascontiguousarray(-r[:, self._idx].T)).T
        return w + contact_wrenches(self.weighted, z, self.k_omega, None)

    def equilibrate(self, wrenches):
        """The closest (``W`` norm) field in force and moment balance, (k, M, d + r).

        Its average stress is not controlled (its antisymmetric part is zero); see
        :meth:`project`.
        """
        d = self.dim
        w = np.asarray(wrenches, float)
        if self.finite:
            # one direct solve: its error only moves the field off the closest one (the
            # tree correction balances it exactly whatever the accuracy)
            w = self._solve_step(w)
        else:
            # force balance, then no antisymmetric stress (the non-rotating minimum-norm
            # fields of the antisymmetric unit stresses): the W-closest such forces
            f = self._forces.equilibrate(w[..., :d])
            s = mean_stress(f, self.net.branch, self.volume)
            anti = s - s @ (self.basis.T @ self.basis)
            f = f - np.einsum("ki,icx->kcx", anti, self._forces.particular)
            w = np.concatenate(
                [f, np.zeros(f.shape[:-1] + (self.width - d,))],
                axis=-1,
            )
        return self.tree_correction(w)

    def _particular(self):
        net, d = self.net, self.dim
        n_sym = len(self.basis)
        B = self.basis.reshape(n_sym, d, d)
        zeros = np.zeros((n_sym, len(net.tail), self.width - d))
        if self.finite:
            E = np.einsum("kab,cb->kca", B, net.branch)
            uniform = np.concatenate([net.kn[None, :, None] * E, zeros], axis=-1)
            fields = self.equilibrate(uniform)
        else:
            # the non-rotating minimum-norm fields of the symmetric unit stresses
            f = np.einsum("ki,icx->kcx", self.basis, self._forces.particular)
            fields = self.tree_correction(np.concatenate([f, zeros], axis=-1))
        self.particular, _ = unit_stress_fields(
            fields,
            self.stress_coordinates,
            "admissible wrench field reaches every symmetric average stress",
        )

    def stress_coordinates(self, wrenches):
        """(k, s) coordinates of the average stress on :attr:`basis`."""
        d = self.dim
        return mean_stress(wrenches[..., :d], self.net.branch, self.volume) @ self.basis.T

    def project(self, wrenches, sigma):
        """Admissible fields with the symmetric average stresses ``sigma`` closest to
        ``wrenches`` (k, M, d + r); ``sigma`` (k, d, d) or (k, d^2), its symmetric part."""
        k = len(wrenches)
        s = np.asarray(sigma, float).reshape(k, self.dim**2) @ self.basis.T
        w = self.equilibrate(wrenches)
        gap = s - self.stress_coordinates(w)
        return w + np.einsum("ki,icx->kcx", gap, self.particular)

    def minimum_norm(self, sigma):
        """The ``W``-minimum-norm admissible fields of the stresses ``sigma`` (k, d^2)."""
        s = np.asarray(sigma, float).reshape(len(sigma), self.dim**2) @ self.basis.T
        return np.einsum("ki,icx->kcx", s, self.particular)

    def residual(self, wrenches):
        """Relative equilibrium residuals ``(force, moment)``: ``max |F_p| / max |f_c|`` and
        ``max |M_p| / max(max |f_c| max |l_c|, max |kappa_c|)`` over all fields."""
        d = self.dim
        w = np.asarray(wrenches, float)
        r = wrench_imbalance(self.net, w, self._incidence)
        f_scale = float(np.abs(w[..., :d]).max())
        m_scale = max(
            f_scale * float(np.abs(self.net.branch).max()), float(np.abs(w[..., d:]).max())
        )
        force = float(np.abs(r[..., :d]).max()) / f_scale if f_scale > 0 else 0.0
        moment = float(np.abs(r[..., d:]).max()) / m_scale if m_scale > 0 else 0.0
        return force, moment


def _independent_windings(L, d):
    """``d`` contacts whose closing lattice vectors ``L`` (M, d) are independent."""
    norm = np.linalg.norm(L, axis=1)
    scale = max(float(norm.max(initial=0.0)), 1e-300)
    ok = norm > 1e-6 * scale
    if ok.sum() < d:
        raise TopologyError("the contact network does not span the periodic cell")
    u = np.where(ok[:, None], L / np.where(ok, norm, 1.0)[:, None], 0.0)
    c1 = int(np.argmax(norm))
    c2 = int(np.argmax(np.linalg.norm(cross(u, u[c1]), axis=1)))
    picked = [c1, c2]
    if d == 3:
        picked.append(int(np.argmax(np.abs(u @ np.cross(u[c1], u[c2])))))
    picked = np.array(picked)
    if not abs(float(np.linalg.det(u[picked]))) > 1e-6:
        raise TopologyError(
            f"the contact network's cycles do not wind in all {d} directions: it does not "
            "span the periodic cell"
        )
    return picked
