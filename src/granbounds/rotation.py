"""Rotating particles with couples (sec. 2.2, Fig. 3 of the paper; docs/theory/rotation.rst).

Every particle carries three unknowns, its displacement fluctuation ``u_p`` and its rotation
``omega_p``.  At contact ``c = (p, q)`` with normal ``n``, tangent ``t = rot90(n)`` and arms
``r_pq = R_p n``, ``r_qp = -R_q n``, the relative displacement is (eq. 6, reading the paper's
first ``omega^p`` as ``omega^q``)

    delta_c = E l_c + u_q - u_p + omega_q rot90(r_qp) - omega_p rot90(r_pq)
            = E l_c + u_q - u_p - (R_p omega_p + R_q omega_q) t_c

and the contact carries the force ``f_c = S_c delta_c`` and the couple
``kappa_c = k_omega (omega_q - omega_p)`` (eq. 6), so that

    W = 1/2 sum_c delta_c . S_c . delta_c + 1/2 sum_c k_omega (omega_q - omega_p)^2.

The macroscopic displacement gradient ``E`` acts on the particle centres only; rotations are
pure fluctuations (no macroscopic couple acts).  Its antisymmetric part ``theta J`` is then a
rigid rotation: with ``omega_p = theta`` on every particle the relative displacement is
``theta (|l_c| - R_p - R_q) t_c``, zero when the bonded disks touch, so for touching disks the
stiffness tensor annihilates the antisymmetric loading ``(0, -1, 1, 0)`` at every ``k_omega``
(for bonds across a gap, ``|l| != R_p + R_q``, a rigid rotation stretches the tangential
springs and the antisymmetric response is small but not zero).

Limits (docs/theory/rotation.rst):

``k_omega = inf``
    All rotations are equal to one global rotation ``Omega`` that no couple resists; the
    network is the non-rotating network of :mod:`granbounds.moduli` with that one unknown
    relaxed (a Schur complement).  For touching disks this equals the non-rotating
    stiffness tensor with its antisymmetric strain component relaxed.
``k_omega = 0``
    Free rotations.  A particle with one contact rolls about it, a bipartite loop of disks
    turns as a gear train, and with ``kt = 0`` a particle's rotation enters no spring at all.
    These zero-energy modes are counted and condensed out (free spins: dropped exactly;
    the others: the rotation unknowns are regularised by a relative 1e-10 and the solution
    refined against the unregularised operator, whose residual is reported).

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
    adjusted at once.  As ``k_omega -> inf`` it tends to ``analyze``'s ``local_upper``.
``local_ritz`` (diagnostics)
    A better rigorous bound: the best field in the span of the uniform field, the common
    rotation and the four local corrections (one per unit loading), a Ritz step that contains
    both the adjusted and the uniform field, so ``uniform_strain >= local_ritz >=
    exact_strain`` is a theorem; it stays linear in the loading (a 4x4 tensor).  Should the
    plain adjusted field ever exceed the uniform one, ``local_upper`` reports the Ritz field
    instead and ``diagnostics["local_upper_field"]`` says so.

The polygon-network lower bounds (eq. 8) are refused: with rotations, equilibrated contact
forces must also balance moments, which the force potentials of sec. 4.2 do not enforce.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from functools import cached_property

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from .errors import BoundChainError, FloppyNetworkError, GranboundsError, SolverError
from .faces import polygons
from .moduli import (
    CHAIN_RTOL,
    ESTIMATES,
    LOADINGS,
    Analysis,
    Estimates,
    _stiffness_summary,
    shear_mean,
    strain_modulus,
)
from .network import UNIT_LOADINGS
from .progress import as_reporter
from .solve import Factor, count_zero_modes

#: Relative size of the regularisation of the rotation unknowns at zero-energy modes.
REGULARISATION = 1e-10

REFUSED_REASON = (
    "not rigorous with particle rotation: the force potentials of the polygon network "
    "(sec. 4.2) give forces in force balance but not in moment balance"
)


def _check_k_omega(k_omega):
    try:
        k = float(k_omega)
    except (TypeError, ValueError):
        raise GranboundsError(f"k_omega must be a number >= 0 or inf, got {k_omega!r}") from None
    if not k >= 0:  # also catches NaN
        raise GranboundsError(f"k_omega must be >= 0 (or inf), got {k_omega!r}")
    return k


@dataclass(frozen=True, eq=False)
class RotatingNetwork:
    """Kinematics of the particle network with rotations: 3 unknowns per particle.

    Unknowns are ordered ``x[3p:3p+3] = (u_x, u_y, omega)`` of particle p.

    Parameters
    ----------
    n_particles : int
    tail, head : (M,) int arrays
        Contact ``c`` joins ``p = tail[c]`` to ``q = head[c]``.
    branch : (M, 2) array
        Branch vectors ``l_c``.
    normal : (M, 2) array
        Unit normals ``n_c``.
    kn, kt : (M,) arrays
        Contact stiffnesses (eq. 4).
    arm_tail, arm_head : (M,) arrays
        Arm lengths ``R_p``, ``R_q`` (``r_pq = R_p n``, ``r_qp = -R_q n``).
    area : float
    """

    n_particles: int
    tail: np.ndarray
    head: np.ndarray
    branch: np.ndarray
    normal: np.ndarray
    kn: np.ndarray
    kt: np.ndarray
    arm_tail: np.ndarray
    arm_head: np.ndarray
    area: float

    @classmethod
    def from_assembly(cls, assembly):
        kn, kt = assembly.contact_stiffness()
        p, q = assembly.contacts.T
        return cls(
            n_particles=assembly.n_particles,
            tail=p,
            head=q,
            branch=assembly.branch_vectors,
            normal=assembly.normals,
            kn=kn,
            kt=kt,
            arm_tail=assembly.r[p],
            arm_head=assembly.r[q],
            area=assembly.area,
        )

    @property
    def n_contacts(self):
        return len(self.tail)

    @property
    def n_dofs(self):
        return 3 * self.n_particles

    @cached_property
    def tangent(self):
        return np.stack([-self.normal[:, 1], self.normal[:, 0]], axis=1)

    @cached_property
    def stiffness(self):
        """(M, 2, 2) contact stiffnesses ``S_c = kn nn + kt tt`` (eq. 5)."""
        n, t = self.normal, self.tangent
        return (
            self.kn[:, None, None] * n[:, :, None] * n[:, None, :]
            + self.kt[:, None, None] * t[:, :, None] * t[:, None, :]
        )

    @cached_property
    def gradient(self):
        """(M, 2, 6) ``G_c`` with ``delta_c = E l_c + G_c [x_p; x_q]`` (eq. 6)."""
        m = self.n_contacts
        G = np.zeros((m, 2, 6))
        G[:, 0, 0] = G[:, 1, 1] = -1.0
        G[:, 0, 3] = G[:, 1, 4] = 1.0
        G[:, :, 2] = -self.arm_tail[:, None] * self.tangent
        G[:, :, 5] = -self.arm_head[:, None] * self.tangent
        return G

    @cached_property
    def dofs(self):
        """(M, 6) global unknown indices of ``[x_p; x_q]``."""
        k = np.arange(3)
        return np.concatenate([3 * self.tail[:, None] + k, 3 * self.head[:, None] + k], axis=1)

    def _coo(self, blocks):
        d = self.dofs
        rows = np.broadcast_to(d[:, :, None], blocks.shape).ravel()
        cols = np.broadcast_to(d[:, None, :], blocks.shape).ravel()
        n = self.n_dofs
        return sp.coo_matrix((blocks.ravel(), (rows, cols)), shape=(n, n)).tocsr()

    @cached_property
    def element_matrices(self):
        """(M, 6, 6) ``G_c^T S_c G_c``: the contact-force energy of ``[x_p; x_q]``."""
        G = self.gradient
        return np.matmul(G.transpose(0, 2, 1), np.matmul(self.stiffness, G))

    @cached_property
    def force_operator(self):
        """CSR ``sum_c G_c^T S_c G_c`` scattered (3N square): the contact-force energy."""
        return self._coo(self.element_matrices)

    @cached_property
    def couple_operator(self):
        """CSR graph Laplacian on the rotation unknowns (times k_omega: the couple energy)."""
        g = np.zeros((self.n_contacts, 6))
        g[:, 2], g[:, 5] = -1.0, 1.0
        return self._coo(g[:, :, None] * g[:, None, :])

    def operator(self, k_omega):
        """``K = sum_c G^T S G + k_omega L`` for a finite ``k_omega``."""
        if k_omega == 0:
            return self.force_operator
        return (self.force_operator + k_omega * self.couple_operator).tocsr()

    def uniform_values(self, loadings):
        """(k, M, 2) ``E l_c`` for displacement gradients ``loadings`` (k, 2, 2)."""
        return np.einsum("kab,cb->kca", loadings, self.branch)

    def scatter(self, per_contact):
        """(k, 3N) sum over contacts of ``(k, M, 6)`` contributions to ``[x_p; x_q]``."""
        k = len(per_contact)
        out = np.zeros((k, self.n_dofs))
        idx = np.broadcast_to(self.dofs, per_contact.shape[1:]).ravel()
        for kk in range(k):
            out[kk] = np.bincount(idx, weights=per_contact[kk].ravel(), minlength=self.n_dofs)
        return out

    def rhs(self, loadings):
        """(k, 3N) ``b = -sum_c G_c^T S_c E l_c`` (minus the energy gradient at x = 0)."""
        y = np.einsum("cab,kcb->kca", self.stiffness, self.uniform_values(loadings))
        gt = self.gradient.transpose(0, 2, 1)
        return -self.scatter(np.matmul(gt[None], y[..., None])[..., 0])

    def relative_displacements(self, x, loadings=None):
        """(k, M, 2) ``delta_c`` of fields ``x`` (k, 3N), with ``E l`` if loadings given."""
        local = x[:, self.dofs]
        d = np.matmul(self.gradient[None], local[..., None])[..., 0]
        if loadings is not None:
            d = d + self.uniform_values(loadings)
        return d

    def rotation_jumps(self, x):
        """(k, M) ``omega_q - omega_p`` of fields ``x`` (k, 3N)."""
        return x[:, 3 * self.head + 2] - x[:, 3 * self.tail + 2]

    def energy_form(self, d1, w1, d2, w2, k_omega):
        """``(1/A) [sum_c d1_i . S_c . d2_j + k_omega sum_c w1_i w2_j]`` (k1, k2).

        ``d`` are relative displacements (k, M, 2), ``w`` rotation jumps (k, M).  With
        ``k_omega = inf`` the fields must have equal rotations (``w = 0``), and the couple
        term is zero.
        """
        f2 = np.matmul(self.stiffness[None], d2[..., None])[..., 0]
        T = d1.reshape(len(d1), -1) @ f2.reshape(len(f2), -1).T
        if k_omega > 0 and math.isfinite(k_omega):
            T = T + k_omega * (w1 @ w2.T)
        return T / self.area

    def stress(self, d):
        """(k, 4) ``sigma = (1/A) sum_c f_c l_c^T`` flattened, ``f_c = S_c delta_c``."""
        f = np.einsum("cab,kcb->kca", self.stiffness, d)
        return np.einsum("kca,cb->kab", f, self.branch).reshape(len(d), 4) / self.area

    def diagonal_blocks(self, k_omega):
        """(N, 3, 3) per-particle blocks of ``K`` (self-contacts excluded)."""
        Ke = self.element_matrices.copy()
        if k_omega > 0 and math.isfinite(k_omega):
            Ke[:, 2, 2] += k_omega
            Ke[:, 5, 5] += k_omega
        loop = self.tail == self.head
        blocks = np.zeros((self.n_particles, 3, 3))
        np.add.at(blocks, self.tail[~loop], Ke[~loop, :3, :3])
        np.add.at(blocks, self.head[~loop], Ke[~loop, 3:, 3:])
        return blocks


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
    """Exact fields at a finite ``k_omega``: pin particle 0, condense the free modes."""
    K = net.operator(k_omega)
    n = net.n_dofs
    diag = K.diagonal()
    scale = float(diag.max()) if n else 1.0
    is_rot = np.zeros(n, bool)
    is_rot[2::3] = True
    # a rotation unknown no spring or couple touches: exactly decoupled, drop it
    free_spin = is_rot & (diag <= 1e-14 * scale)
    keep = np.ones(n, bool)
    keep[:2] = False  # rigid translations
    keep &= ~free_spin
    idx = np.flatnonzero(keep)
    Kk = K[idx][:, idx].tocsr()
    zero_modes = {"free_spins": int(free_spin.sum()), "rolling_and_gear": 0}
    # zero modes beyond the free spins exist only with free rotations or kt = 0
    singular = k_omega == 0 or bool((net.kt == 0).any())
    t0 = time.perf_counter()
    if singular:
        rot = is_rot[idx]
        eps = REGULARISATION * float(np.median(Kk.diagonal()[rot])) if rot.any() else 0.0
        reg = sp.diags(np.where(rot, eps, 0.0))
        factor = _factor((Kk + reg).tocsr(), solver, "rotating particle network")
    else:
        factor = _factor(Kk, solver, "rotating particle network")
    t1 = time.perf_counter()
    bk = b[:, idx]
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
    x = np.zeros((len(b), n))
    x[:, idx] = xk
    return _Exact(
        x=x,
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
    if schur <= 1e-12 * max(kappa, 1e-300):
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


def _ritz(net, k_omega, base, directions):
    """Best fields ``base_i + sum_k a_ki dir_k`` (energy minimised over ``a`` for each i).

    ``base`` (4, 3N) are fluctuation fields of the unit loadings, ``directions`` (m, 3N).
    Returns the improved fields (4, 3N) and the coefficients (m, 4).  Any coefficients give
    an admissible field; the pseudo-inverse only chooses good ones.
    """
    d_b = net.relative_displacements(base, UNIT_LOADINGS)
    w_b = net.rotation_jumps(base)
    d_d = net.relative_displacements(directions)
    w_d = net.rotation_jumps(directions)
    H_dd = net.energy_form(d_d, w_d, d_d, w_d, k_omega)
    H_db = net.energy_form(d_d, w_d, d_b, w_b, k_omega)
    H_bb = net.energy_form(d_b, w_b, d_b, w_b, k_omega)
    # directions of (round-off) zero energy are dropped: their coefficient is arbitrary
    lam, V = np.linalg.eigh(H_dd)
    scale = max(float(np.abs(lam).max(initial=0.0)), float(np.abs(np.diag(H_bb)).max()), 1e-300)
    keep = lam > 1e-12 * scale
    coef = -(V[:, keep] / lam[keep]) @ (V[:, keep].T @ H_db)
    return base + coef.T @ directions, coef


def _tensor(net, k_omega, x):
    d = net.relative_displacements(x, UNIT_LOADINGS)
    w = net.rotation_jumps(x)
    return net.energy_form(d, w, d, w, k_omega), d


def _upper_bounds(net, k_omega, b):
    """Trial fields of the uniform-strain and local-adjustment bounds (module docstring)."""
    n = net.n_dofs
    common = np.zeros((1, n))
    common[0, 2::3] = 1.0
    uniform, omega = _ritz(net, k_omega, np.zeros((4, n)), common)
    # local adjustment: one block-Jacobi step from the uniform field, 3x3 per particle
    # (2x2 at k_omega = inf, where the rotations stay at the common value)
    K = net.force_operator if not math.isfinite(k_omega) else net.operator(k_omega)
    residual = b - uniform @ K.T
    blocks = net.diagonal_blocks(k_omega)
    if not math.isfinite(k_omega):
        blocks[:, 2, :] = blocks[:, :, 2] = 0.0
    inv = np.linalg.pinv(blocks, rcond=1e-12, hermitian=True)
    r = residual.reshape(4, net.n_particles, 3)
    step = np.einsum("nab,knb->kna", inv, r).reshape(4, n)
    adjusted = uniform + step
    local, coef = _ritz(net, k_omega, uniform, np.concatenate([common, step]))
    return {
        "uniform_strain": uniform,
        "local_adjusted": adjusted,
        "local_upper": local,  # the Ritz field
    }, {"common_rotation": omega[0].tolist(), "ritz_coefficients": coef.tolist()}


def _estimates(C):
    moduli = {}
    for name, e in LOADINGS.items():
        values = {est: None for est in ESTIMATES}
        for est, T in C.items():
            values[est] = strain_modulus(T, e)
        moduli[name] = Estimates(loading=name, **values)
    moduli["G"] = shear_mean(moduli["G_pure"], moduli["G_simple"])
    return moduli


def _prepare(assembly, kn, kt, check_planar):
    if kn is not None or kt is not None:
        assembly = assembly.with_stiffness(kn=kn, kt=kt)
    pruned, removal = assembly.without_rattlers(check_planar=check_planar)
    faces = polygons(pruned, check_planar=check_planar)
    return pruned, removal, faces


def _analyze_network(pruned, removal, n_polygons, net, k_omega, solver, b=None):
    t0 = time.perf_counter()
    if b is None:
        b = net.rhs(UNIT_LOADINGS)
    if math.isfinite(k_omega):
        exact = _solve_finite(net, k_omega, b, solver)
    else:
        exact = _solve_infinite(net, b, solver)
    C_exact, d_exact = _tensor(net, k_omega, exact.x)
    fields, upper_diag = _upper_bounds(net, k_omega, b)
    C_ritz = _tensor(net, k_omega, fields["local_upper"])[0]
    C = {
        "uniform_strain": _tensor(net, k_omega, fields["uniform_strain"])[0],
        "local_upper": _tensor(net, k_omega, fields["local_adjusted"])[0],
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
    refused = {name: REFUSED_REASON for name in ("exact_stress", "local_lower", "uniform_stress")}
    moduli = _estimates(C)
    worst = max(m.chain_violation() for m in moduli.values())
    if worst > CHAIN_RTOL:
        bad = max(moduli.values(), key=lambda m: m.chain_violation())
        raise BoundChainError(
            f"the bound chain with rotation fails for {bad.loading} by {worst:.3g} "
            f"(relative) at k_omega = {k_omega}: {bad.as_dict()}"
        )
    diagnostics = {
        "k_omega": k_omega if math.isfinite(k_omega) else "inf",
        "k_omega_scaled": (
            k_omega / (float(np.mean(net.kn)) * float(np.mean(pruned.r)) ** 2)
            if math.isfinite(k_omega)
            else "inf"
        ),
        "R_avg": float(np.mean(pruned.r)),
        "degree_one_particles": int((pruned.degree == 1).sum()),
        "zero_modes": exact.zero_modes,
        "rotating": {
            "solver": exact.method,
            "residual": exact.residual,
            "n_unknowns": int(net.n_dofs if math.isfinite(k_omega) else 2 * net.n_particles + 1),
            "energy_vs_stress_tensor": float(
                np.abs(C_exact - stress).max() / max(np.abs(stress).max(), 1e-300)
            ),
        },
        "local_upper_field": local_field,
        "local_ritz": {name: strain_modulus(C_ritz, e) for name, e in LOADINGS.items()},
        "bound_chain": {"holds": True, "max_violation": worst},
        "seconds": {
            "factor": exact.factor_seconds,
            "solve": exact.solve_seconds,
            "total": time.perf_counter() - t0,
        },
        **upper_diag,
    }
    if exact.non_rotating is not None:
        C0, _ = _tensor(net, k_omega, exact.non_rotating)
        diagnostics["non_rotating_exact_strain"] = {
            name: strain_modulus(C0, e) for name, e in LOADINGS.items()
        }
    Cfull = 0.5 * (stress + stress.T)
    return Analysis(
        n_particles=pruned.n_particles,
        n_contacts=pruned.n_contacts,
        n_polygons=n_polygons,
        coordination_number=pruned.coordination_number,
        solid_fraction=pruned.solid_fraction,
        kn=_stiffness_summary(pruned.kn),
        kt=_stiffness_summary(pruned.kt),
        moduli=moduli,
        stiffness_tensor=Cfull,
        compliance_tensor=None,
        trial_tensors={k: C[k] for k in ("uniform_strain", "local_upper")},
        removed=removal,
        refused=refused,
        diagnostics=diagnostics,
    )


def analyze_rotating(assembly, k_omega, kn=None, kt=None, solver="auto", check_planar=True):
    """Exact moduli and upper bounds of an assembly of rotating particles (eq. 6).

    Parameters
    ----------
    assembly : Assembly
    k_omega : float
        Couple stiffness ``k_omega >= 0`` (eq. 6); ``np.inf`` gives the non-rotating network
        with the one global rotation relaxed (docs/theory/rotation.rst).
    kn, kt : float or (M,) array, optional
        Override the contact stiffnesses of the assembly.
    solver : str
        Sparse solver back end (:mod:`granbounds.solve`).
    check_planar : bool
        Run the crossing test when counting polygons.

    Returns
    -------
    Analysis
        Same JSON contract as :func:`granbounds.moduli.analyze`; ``exact_strain``,
        ``local_upper`` and ``uniform_strain`` are given, the polygon-network estimates are
        None with the reason in ``refused``.  ``diagnostics`` holds ``k_omega``, the counted
        zero-energy modes and, at ``k_omega = inf``, the non-rotating exact moduli.

    Raises
    ------
    GranboundsError
        ``k_omega`` negative or not a number.
    FloppyNetworkError, TopologyError, BoundChainError
    """
    k_omega = _check_k_omega(k_omega)
    pruned, removal, faces = _prepare(assembly, kn, kt, check_planar)
    net = RotatingNetwork.from_assembly(pruned)
    return _analyze_network(pruned, removal, faces.n_polygons, net, k_omega, solver)


def sweep_k_omega(
    assembly, k_omegas, kn=None, kt=None, solver="auto", check_planar=True, progress=None
):
    """:func:`analyze_rotating` at several couple stiffnesses, sharing the geometry.

    The operator is refactored for every ``k_omega`` (Fig. 3 of the paper).  ``progress``
    (:mod:`granbounds.progress`) receives one unit per ``k_omega``.

    Returns
    -------
    list of Analysis
    """
    ks = [_check_k_omega(k) for k in k_omegas]
    pruned, removal, faces = _prepare(assembly, kn, kt, check_planar)
    net = RotatingNetwork.from_assembly(pruned)
    b = net.rhs(UNIT_LOADINGS)
    results = []
    with as_reporter(progress).task("k_omega values", total=len(ks), unit="solves") as task:
        for k in ks:  # one factorisation each
            results.append(
                _analyze_network(pruned, removal, faces.n_polygons, net, k, solver, b=b)
            )
            task.set_status(f"k_omega {k:.3g} done")
            task.update()
    return results


def couple_stiffness_scale(assembly):
    """``kn R_avg^2``: the unit of ``k_omega`` in Fig. 3 (mean kn, mean radius)."""
    pruned, _ = assembly.without_rattlers()
    kn, _ = pruned.contact_stiffness()
    return float(np.mean(kn)) * float(np.mean(pruned.r)) ** 2


def exact_moduli(assembly, k_omega=None, solver="auto", count_modes=False):
    """Exact strain-controlled moduli only (no bounds, no polygons): K, G_pure, G_simple, G.

    ``k_omega=None`` gives the non-rotating particles of :func:`granbounds.moduli.analyze`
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
