"""Statics of rotating spheres (3D): contact wrenches in force and moment balance.

With rotation a statically admissible field is a contact **wrench** ``w_c = (f_c, kappa_c)``
(a force and a couple, 3 + 3 components) at every contact, in force *and* moment balance at
every particle, with the prescribed average stress ``sigma = (1/V) sum_c f_c l_c^T``.  Its
complementary energy (eq. 8 with couples)::

    W* = 1/2 sum_c (f_c . C_c . f_c + |kappa_c|^2 / k_omega),   C_c = nn/kn + (I - nn)/kt,

bounds the stress-controlled stiffness from below, and its minimiser over all admissible
fields is the exact stress-controlled solution.

Equilibrium is the transpose of the kinematics
-----------------------------------------------
:mod:`granbounds.spatial.rotation3d` maps the particle unknowns ``x_p = (u_p, omega_p)`` and
the macroscopic gradient ``E`` to the contact deformations::

    delta_c = E l_c + u_q - u_p + a (l_c x omega_p) + (1 - a) (l_c x omega_q),
    rho_c   = omega_q - omega_p                                    (eq. 6),

``a = R_p / (R_p + R_q)``, the shared contact point ``x_c = x_p + a l_c``.  Virtual work
``sum_c (f_c . delta_c + kappa_c . rho_c)`` then collects, for every particle::

    F_p = sum_{c: head = p} f_c - sum_{c: tail = p} f_c                (force balance)
    M_p = sum_{c: tail = p} (a f_c x l_c - kappa_c)
          + sum_{c: head = p} ((1 - a) f_c x l_c + kappa_c)           (moment balance)

as the coefficients of ``u_p`` and ``omega_p``, and ``V sigma : E`` as the coefficient of
``E``: ``f_c`` is the force that ``p = tail`` exerts on ``q = head`` at ``x_c``, ``kappa_c`` the
couple, and ``M_p`` the moment about the centre of ``p`` (arms ``r_p = a l_c``,
``r_q = -(1 - a) l_c``).  So the equilibrium operator is exactly ``B^T`` for the compatibility
operator ``B`` of rotation3d (checked in the tests against its arrays), and the average
stress is the one whose product with ``E`` is the work: the stress definition of
rotation3d's stiffness tensor.  Summing ``M_p`` over all particles gives
``sum_c f_c x l_c = V eps : sigma``: a field in moment balance has a **symmetric** average
stress, the dual of the stiffness tensor annihilating the antisymmetric strains.  Loadings
are therefore the symmetric unit stresses ``sym(B_i)``, and the 9 x 9 trial compliances
annihilate the antisymmetric components.

Projection
----------
For weights ``W = blockdiag(W_c)`` (6 x 6 per contact) the closest admissible field to any
``w*`` is ``w = w* + W^-1 B z`` with ``(B^T W^-1 B) z = -B^T w*``, followed by the particular
fields of the stress: ``B^T W^-1 B`` is the rotating sphere network's operator with edge
blocks ``W^-1``, factorised once for every right-hand side.  The weights used are

    W_c = blockdiag(I / kn_c, I / k_omega),

the complementary energy's own couple compliance and the normal compliance for all force
components (the 3D non-rotating choice of :mod:`granbounds.network.statics`): the weighted
network is the rotating network with ``kt = kn``, so the minimum-norm field (``uniform_stress``)
is exact at ``kt = kn``, tends to the non-rotating 3D ``uniform_stress`` as
``k_omega -> inf`` and to a positive limit as ``k_omega -> 0`` (couples of order
``k_omega``, energy ``|kappa|^2 / k_omega -> 0``), unlike uniform force potentials in 2D.

``k_omega = inf``: couples cost nothing, so they can balance any moment (the sum of the moment
imbalances is the antisymmetric stress, zero for symmetric ``sigma``); the forces are the
non-rotating projection (:class:`granbounds.network.statics.EquilibriumProjector`, weights
``kn``) and the couples are put in by the exact correction below.

Exact correction to round-off
-----------------------------
After the solve, a spanning tree of the contact graph carries the remaining wrench imbalance
of every subtree to its root.  Subtree sums are taken deepest level first, the moment
transported with its force: a child's subtree wrench ``(F, M)`` about the child's centre is
``(F, M + d x F)`` about the parent's, ``d`` the child's centre seen from the parent's
(``+-l_e`` along the tree contact ``e``).  The tree contact ``e`` of node ``v`` then carries
``g = -s F`` and ``h = -s M - r_v x g`` (``s = +1`` if ``v`` is the head of ``e``,
``r_v`` its arm), which balances the subtree of ``v`` exactly; what the root is left with is
``sum_c L_c x f_c`` over the contacts outside the tree (``L_c`` the lattice vector that
closes the cycle of ``c`` in the tree's unwrapped positions; it equals ``V eps : sigma``),
which no tree contact can change.  Before the tree pass it is cancelled by forces on three
non-tree contacts of independent windings (minimum norm, ``sum_i L_i x g_i = -R``), so that
after the pass every particle, the root included, is balanced to the round-off of the sums.
:meth:`WrenchProjector.residual` reports force and moment residuals.

``k_omega = 0`` (couples must vanish) is refused: the tree correction needs a couple on every
tree contact (one bond's force cannot carry an arbitrary moment), so no field can be shown to
be in moment balance to round-off.
"""

from __future__ import annotations

import math
import time
from dataclasses import replace

import numpy as np
import scipy.sparse as sp

from ..errors import GranboundsError, TopologyError
from ..network.statics import EquilibriumProjector, _spanning_tree, mean_stress

#: Orthonormal basis of the symmetric 3x3 tensors (rows: flattened 11, 12, ..., 33).
SYMMETRIC_BASIS = (
    np.array(
        [
            [1, 0, 0, 0, 0, 0, 0, 0, 0],
            [0, 0, 0, 0, 1, 0, 0, 0, 0],
            [0, 0, 0, 0, 0, 0, 0, 0, 1],
            [0, 1, 0, 1, 0, 0, 0, 0, 0],
            [0, 0, 1, 0, 0, 0, 1, 0, 0],
            [0, 0, 0, 0, 0, 1, 0, 1, 0],
        ],
        float,
    )
    / np.array([1, 1, 1, math.sqrt(2), math.sqrt(2), math.sqrt(2)])[:, None]
)

#: ``sym(B_i)`` of the nine unit loadings, flattened (9, 9).
SYMMETRIC_UNIT = SYMMETRIC_BASIS.T @ SYMMETRIC_BASIS


def wrench_imbalance(net, wrenches):
    """(k, N, 6) net force and moment about the centre on every particle (module docstring).

    Written from the statics (forces at the shared contact point, arms ``a l`` and
    ``-(1 - a) l``), not from rotation3d's gradient: the tests check that it is its transpose.

    Parameters
    ----------
    net : RotatingSpheres
    wrenches : (k, M, 6) array
        ``(f_c, kappa_c)`` of ``k`` fields.
    """
    w = np.asarray(wrenches, float)
    k, m, _ = w.shape
    f, kap = w[..., :3], w[..., 3:]
    fxl = np.cross(f, net.branch[None])
    a = net.arm[None, :, None]
    on_tail = np.concatenate([-f, a * fxl - kap], axis=-1)  # (k, M, 6)
    on_head = np.concatenate([f, (1.0 - a) * fxl + kap], axis=-1)
    n = net.n_particles
    cols = np.arange(m)
    P = sp.csr_matrix((np.ones(m), (net.tail, cols)), shape=(n, m))
    Q = sp.csr_matrix((np.ones(m), (net.head, cols)), shape=(n, m))
    flat = lambda v: v.transpose(1, 0, 2).reshape(m, k * 6)  # noqa: E731
    out = P @ flat(on_tail) + Q @ flat(on_head)
    return np.asarray(out).reshape(n, k, 6).transpose(1, 0, 2)


def wrench_compliances(net, compliances, k_omega):
    """(M, 6, 6) ``blockdiag(C_c, I / k_omega)`` (zero couple block at ``k_omega = inf``)."""
    m = len(net.tail)
    out = np.zeros((m, 6, 6))
    out[:, :3, :3] = compliances
    if math.isfinite(k_omega):
        out[:, 3:, 3:] = np.eye(3) / k_omega
    return out


def contact_wrenches(net, x, k_omega, loadings):
    """(k, M, 6) wrenches ``(S_c delta_c, k_omega rho_c)`` of compatible fields ``x`` (k, 6N).

    At ``k_omega = inf`` the couples are set to zero (they are not determined by the
    kinematics and cost no complementary energy).
    """
    d = net.relative_displacements(x, loadings)
    f = np.einsum("cab,kcb->kca", net.stiffness, d)
    if math.isfinite(k_omega):
        kap = k_omega * net.rotation_jumps(x)
    else:
        kap = np.zeros_like(f)
    return np.concatenate([f, kap], axis=-1)


class WrenchProjector:
    """Projection of contact wrench fields onto the admissible ones (module docstring).

    Parameters
    ----------
    net : RotatingSpheres
        The rotating sphere network (pruned, connected, spanning the cell).
    k_omega : float
        ``0 < k_omega <= inf``: the couple weight ``W_kappa^-1 = k_omega I``.
    solver : str
        Sparse solver back end (:mod:`granbounds.network.solve`).

    Attributes
    ----------
    particular : (6, M, 6) array
        Admissible fields of the orthonormal symmetric unit stresses
        (:data:`SYMMETRIC_BASIS`), the ``W``-minimum-norm ones.
    """

    def __init__(self, net, k_omega, solver="auto"):
        from .rotation3d import _factor

        if not k_omega > 0:
            raise GranboundsError(
                f"the wrench projection needs k_omega > 0 (couples on the tree), got {k_omega}"
            )
        t0 = time.perf_counter()
        self.net = net
        self.k_omega = float(k_omega)
        self.finite = math.isfinite(self.k_omega)
        self.volume = net.volume
        self._tree = _spanning_tree(net.n_particles, net.tail, net.head)
        self._tree_geometry()
        if self.finite:
            eye = np.broadcast_to(np.eye(3), net.stiffness.shape)
            self.weighted = replace(net, stiffness=net.kn[:, None, None] * eye)
            K = self.weighted.operator(self.k_omega)
            keep = np.ones(net.n_dofs, bool)
            keep[:3] = False  # translations of particle 0
            self._idx = np.flatnonzero(keep)
            self._K = K[self._idx][:, self._idx].tocsr()
            self._factor = _factor(self._K, solver, 1)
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
        net, tree = self.net, self._tree
        n = net.n_particles
        X = np.zeros((n, 3))
        for nodes in tree.levels:  # depth 1 first (the root is in no level)
            X[nodes] = (
                X[tree.parent[nodes]] + tree.sign[nodes][:, None] * net.branch[tree.edge[nodes]]
            )
        self._X = X
        nonroot = np.flatnonzero(tree.parent >= 0)
        self._nodes = nonroot
        e = tree.edge[nonroot]
        s = tree.sign[nonroot]
        a = net.arm[e]
        self._arm = np.where(s[:, None] > 0, -(1.0 - a)[:, None], a[:, None]) * net.branch[e]
        self._offset = s[:, None] * net.branch[e]  # centre of the node seen from its parent
        in_tree = np.zeros(len(net.tail), bool)
        in_tree[e] = True
        L = X[net.head] - X[net.tail] - net.branch
        L[in_tree] = 0.0
        self._L = L
        # three non-tree contacts of independent windings
        norm = np.linalg.norm(L, axis=1)
        scale = max(float(norm.max(initial=0.0)), 1e-300)
        ok = norm > 1e-6 * scale
        if ok.sum() < 3:
            raise TopologyError("the contact network does not span the periodic cell")
        u = np.where(ok[:, None], L / np.where(ok, norm, 1.0)[:, None], 0.0)
        c1 = int(np.argmax(norm))
        c2 = int(np.argmax(np.linalg.norm(np.cross(u, u[c1]), axis=1)))
        c3 = int(np.argmax(np.abs(u @ np.cross(u[c1], u[c2]))))
        picked = np.array([c1, c2, c3])
        det = abs(float(np.linalg.det(u[picked])))
        if not det > 1e-6:
            raise TopologyError(
                "the contact network's cycles do not wind in all three directions: it does "
                "not span the periodic cell"
            )
        self._root_edges = picked
        # sum_i L_i x g_i = [L_1]x g_1 + ...: 3 x 9, minimum-norm inverse
        from .rotation3d import _cross_matrix

        A = np.concatenate(list(_cross_matrix(L[picked])), axis=1)
        self._root_inverse = np.linalg.pinv(A)

    def _root_fix(self, root_moment):
        """(k, M, 6) forces on the three root contacts with ``sum_i L_i x g_i = -R``."""
        k = len(root_moment)
        w = np.zeros((k, len(self.net.tail), 6))
        w[:, self._root_edges, :3] = (-root_moment @ self._root_inverse.T).reshape(k, 3, 3)
        return w

    def _tree_pass(self, w):
        """``w`` plus the tree contacts' wrenches that balance every subtree (in place)."""
        tree = self._tree
        s = wrench_imbalance(self.net, w)  # (k, N, 6)
        for nodes in tree.levels[:0:-1]:  # deepest level first; depth 1 feeds only the root
            par = tree.parent[nodes]
            d = tree.sign[nodes][:, None] * self.net.branch[tree.edge[nodes]]
            F = s[:, nodes, :3]
            moved = np.concatenate([F, s[:, nodes, 3:] + np.cross(d[None], F)], axis=-1)
            np.add.at(s, (slice(None), par), moved)
        nodes = self._nodes
        sign = tree.sign[nodes][None, :, None]
        g = -sign * s[:, nodes, :3]
        h = -sign * s[:, nodes, 3:] - np.cross(self._arm[None], g)
        e = tree.edge[nodes]
        w[:, e, :3] += g
        w[:, e, 3:] += h
        return w

    def tree_correction(self, wrenches):
        """Balance every particle exactly: the root fix, then the subtree wrenches carried
        along the spanning tree (module docstring).  (k, M, 6).

        The root is left with the round-off of the moments transported to it (``eps`` times
        the cell size over the bond length, times the square root of the number of
        contacts); that remainder, measured at the root, is removed by a second root fix
        whose own (tiny) imbalance is carried along the tree on its own.
        """
        w = np.array(wrenches, float)
        R = np.cross(self._L[None], w[..., :3]).sum(axis=1)  # (k, 3) root moment, exactly
        w = self._tree_pass(w + self._root_fix(R))
        root = self._tree.parent < 0
        left = wrench_imbalance(self.net, w)[:, root, 3:].sum(axis=1)
        return w + self._tree_pass(self._root_fix(left))

    # -- projections -----------------------------------------------------------------------
    def _solve_step(self, w):
        r = wrench_imbalance(self.net, w).reshape(len(w), -1)
        z = np.zeros_like(r)
        z[:, self._idx] = self._factor.solve(np.ascontiguousarray(-r[:, self._idx].T)).T
        return w + contact_wrenches(self.weighted, z, self.k_omega, None)

    def equilibrate(self, wrenches):
        """The closest (``W`` norm) field in force and moment balance, (k, M, 6).

        Its average stress is not controlled (its antisymmetric part is zero); see
        :meth:`project`.
        """
        w = np.asarray(wrenches, float)
        if self.finite:
            # one direct solve: its error only moves the field off the closest one (the
            # tree correction balances it exactly whatever the accuracy), at ~1e-14 here
            w = self._solve_step(w)
        else:
            # force balance, then no antisymmetric stress (the non-rotating minimum-norm
            # fields of the antisymmetric unit stresses): the W-closest such forces
            f = self._forces.equilibrate(w[..., :3])
            s = mean_stress(f, self.net.branch, self.volume)
            anti = s - s @ SYMMETRIC_UNIT
            f = f - np.einsum("ki,icx->kcx", anti, self._forces.particular)
            w = np.concatenate([f, np.zeros_like(f)], axis=-1)
        return self.tree_correction(w)

    def _particular(self):
        net = self.net
        B = SYMMETRIC_BASIS.reshape(6, 3, 3)
        if self.finite:
            E = np.einsum("kab,cb->kca", B, net.branch)
            uniform = np.concatenate([net.kn[None, :, None] * E, np.zeros_like(E)], axis=-1)
            fields = self.equilibrate(uniform)
        else:
            # the non-rotating minimum-norm fields of the symmetric unit stresses
            P = self._forces.particular
            f = np.einsum("ki,icx->kcx", SYMMETRIC_BASIS, P)
            fields = self.tree_correction(np.concatenate([f, np.zeros_like(f)], axis=-1))
        C1 = self.stress_coordinates(fields).T  # column j: stress of field j
        try:
            inv = np.linalg.inv(C1)
        except np.linalg.LinAlgError:
            raise TopologyError(
                "no admissible wrench field reaches every symmetric average stress: the "
                "network does not span the cell"
            ) from None
        P = np.einsum("jcx,ji->icx", fields, inv)
        err = self.stress_coordinates(P) - np.eye(6)
        self.particular = P - np.einsum("jcx,ij->icx", P, err)

    def stress_coordinates(self, wrenches):
        """(k, 6) coordinates of the average stress on :data:`SYMMETRIC_BASIS`."""
        return mean_stress(wrenches[..., :3], self.net.branch, self.volume) @ SYMMETRIC_BASIS.T

    def project(self, wrenches, sigma):
        """Admissible fields with the symmetric average stresses ``sigma`` closest to
        ``wrenches`` (k, M, 6); ``sigma`` (k, 3, 3) or (k, 9), its symmetric part is used."""
        k = len(wrenches)
        s = np.asarray(sigma, float).reshape(k, 9) @ SYMMETRIC_BASIS.T
        w = self.equilibrate(wrenches)
        gap = s - self.stress_coordinates(w)
        return w + np.einsum("ki,icx->kcx", gap, self.particular)

    def minimum_norm(self, sigma):
        """The ``W``-minimum-norm admissible fields of the stresses ``sigma`` (k, 9)."""
        s = np.asarray(sigma, float).reshape(len(sigma), 9) @ SYMMETRIC_BASIS.T
        return np.einsum("ki,icx->kcx", s, self.particular)

    def residual(self, wrenches):
        """Relative equilibrium residuals ``(force, moment)``: ``max |F_p| / max |f_c|`` and
        ``max |M_p| / max(max |f_c| max |l_c|, max |kappa_c|)`` over all fields."""
        w = np.asarray(wrenches, float)
        r = wrench_imbalance(self.net, w)
        f_scale = float(np.abs(w[..., :3]).max())
        m_scale = max(
            f_scale * float(np.abs(self.net.branch).max()), float(np.abs(w[..., 3:]).max())
        )
        force = float(np.abs(r[..., :3]).max()) / f_scale if f_scale > 0 else 0.0
        moment = float(np.abs(r[..., 3:]).max()) / m_scale if m_scale > 0 else 0.0
        return force, moment


def lower_bounds(net, k_omega, compliances, local_fields, solver="auto"):
    """Trial compliances of ``uniform_stress`` and ``local_lower`` (module docstring).

    Parameters
    ----------
    net : RotatingSpheres
    k_omega : float
        ``0 < k_omega <= inf``.
    compliances : (M, 3, 3) array
        ``C_c = nn/kn + (I - nn)/kt``.
    local_fields : (9, 6N) array
        Compatible fields of the nine unit strains whose wrenches are projected (the
        local-adjustment fields of rotation3d).

    Returns
    -------
    D : dict
        ``uniform_stress``, ``local_lower`` -> (9, 9) energy forms on ``sym(B_i)``.
    fields : dict
        The admissible wrench fields (9, M, 6) of the two estimates.
    diagnostics : dict
    """
    from ..network.form import unit_loadings
    from ..network.statics import complementary_energy_tensor, ritz_lower

    t0 = time.perf_counter()
    proj = WrenchProjector(net, k_omega, solver=solver)
    comp = wrench_compliances(net, compliances, k_omega)
    base = proj.minimum_norm(SYMMETRIC_UNIT)  # fields of sym(B_i), i = 1..9
    D = {"uniform_stress": complementary_energy_tensor(base, comp, net.volume)}
    local = contact_wrenches(net, local_fields, k_omega, unit_loadings(3))
    directions = proj.project(local, np.zeros((len(local), 9)))
    fields_ll, D["local_lower"] = ritz_lower(base, directions, comp, net.volume)
    res_u, res_l = proj.residual(base), proj.residual(fields_ll)
    stress = mean_stress(fields_ll[..., :3], net.branch, net.volume)
    diagnostics = {
        "weights": "W_c = blockdiag(I / kn_c, I / k_omega): the rotating network with kt = kn",
        "solver": proj.method,
        "force_residual": max(res_u[0], res_l[0]),
        "moment_residual": max(res_u[1], res_l[1]),
        "mean_stress_error": float(np.abs(stress - SYMMETRIC_UNIT).max()),
        "seconds": {**proj.seconds, "total": time.perf_counter() - t0},
    }
    return D, {"uniform_stress": base, "local_lower": fields_ll}, diagnostics
