"""Rotating spheres with contact couples (3D): six unknowns per particle.

Every particle carries its displacement fluctuation ``u_p`` and its rotation ``omega_p``
(3-vectors).  A bond ``c = (p, q)`` acts at one contact point shared by both spheres,
``x_c = x_p + a l_c`` with ``a = R_p / (R_p + R_q)`` (arms ``r_p = a l`` and
``r_q = -(1 - a) l``; for touching spheres the point where they touch), so that

    delta_c = E l_c + u_q + omega_q x r_q - u_p - omega_p x r_p
            = E l_c + u_q - u_p + a (l_c x omega_p) + (1 - a) (l_c x omega_q)      (eq. 6)

carries the force ``f_c = S_c delta_c`` (``S_c = kn nn + kt (I - nn)``), and the couple is
``kappa_c = k_omega (omega_q - omega_p)``, one ``k_omega`` for twisting (about ``n``) and
rolling (about the tangents)::

    W = 1/2 sum_c delta_c . S_c . delta_c + 1/2 sum_c k_omega |omega_q - omega_p|^2.

A rigid rotation (``E`` antisymmetric with every particle turning with it) makes ``delta = 0``
because the two arms add up to ``l``: the stiffness tensor annihilates the antisymmetric
loadings at every ``k_omega``, and the stress-controlled compliance is its pseudo-inverse on
the symmetric tensors.

Limits: ``k_omega = inf`` makes all rotations one global rotation ``Omega`` (three unknowns,
a Schur complement); ``k_omega = 0`` lets spheres spin about a lone bond and gear freely:
those zero modes are regularised (relative 1e-10 on the rotation unknowns) and the solution
refined against the unregularised operator, whose residual is reported.

Estimates.  Upper bounds (eq. 7): ``uniform_strain`` (``u = 0`` and the best common
rotation), ``local_upper`` (one 6x6 block-Jacobi step per particle from it; the Ritz field of
the uniform field, the common rotations and the local corrections if the plain step were ever
worse), ``exact_strain``.  Lower bounds (eq. 8 with couples, for ``0 < k_omega <= inf`` and
``kt > 0``): admissible contact wrenches, in force and moment balance at every particle
(:mod:`granbounds.spatial.rotation_statics3d`): ``uniform_stress`` is the minimum-norm
admissible field (weights ``I/kn`` on forces, ``I/k_omega`` on couples), ``local_lower``
projects the wrenches of the local-adjustment fields of the nine unit strains onto the
self-equilibrated ones and Ritz-combines them with it; ``exact_stress`` is the pseudo-inverse
of the stiffness tensor on the symmetric tensors.  At ``k_omega = 0`` (couples must vanish)
and with ``kt = 0`` (infinite compliance) the lower bounds are refused.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from functools import cached_property

import numpy as np
import scipy.sparse as sp

from ..analysis.moduli import check_bound_chain, make_analysis
from ..core.limits import check_k_omega_range, couple_stiffness_unit
from ..errors import BoundChainError, FloppyNetworkError, GranboundsError, SolverError
from ..network.form import contact_matrices, unit_loadings
from ..network.solve import Factor, count_zero_modes
from .moduli3d import _check_spanning, moduli_from_tensors, strain_moduli

#: Relative size of the regularisation of the rotation unknowns at zero-energy modes.
REGULARISATION = 1e-10

#: Why the lower bounds are refused at ``k_omega = 0``.
REFUSED_REASON = (
    "k_omega = 0: no contact carries a couple, so the forces alone must balance the moments, "
    "and the exact correction to round-off (a wrench carried along a spanning tree) needs a "
    "couple on every tree contact; no field is provably in moment balance (the bounds tend "
    "to positive values as k_omega -> 0+)"
)

#: Why the lower bounds are refused with ``kt = 0`` on some contact.
REFUSED_KT = (
    "kt = 0 on some contacts: the contact compliance 1/kt is infinite, so no admissible "
    "wrench field has finite complementary energy (eq. 8)"
)


def _cross_matrix(l):
    """(M, 3, 3) ``[l]_x`` with ``[l]_x w = l x w``."""
    z = np.zeros(len(l))
    return np.stack(
        [
            np.stack([z, -l[:, 2], l[:, 1]], -1),
            np.stack([l[:, 2], z, -l[:, 0]], -1),
            np.stack([-l[:, 1], l[:, 0], z], -1),
        ],
        1,
    )


@dataclass(frozen=True, eq=False)
class RotatingSpheres:
    """Kinematics of the 3D particle network with rotations: 6 unknowns per particle.

    Unknowns are ordered ``x[6p:6p+6] = (u_x, u_y, u_z, omega_x, omega_y, omega_z)``.
    """

    n_particles: int
    tail: np.ndarray
    head: np.ndarray
    branch: np.ndarray  # (M, 3)
    stiffness: np.ndarray  # (M, 3, 3)
    arm: np.ndarray  # (M,) a = R_p / (R_p + R_q)
    volume: float
    kn: np.ndarray
    kt: np.ndarray

    @classmethod
    def from_assembly(cls, assembly):
        from ..network.wrenches import particle_fields

        if assembly.dim != 3:
            raise GranboundsError("RotatingSpheres needs a 3D assembly")
        return cls(**particle_fields(assembly))

    @property
    def n_dofs(self):
        return 6 * self.n_particles

    @cached_property
    def gradient(self):
        """(M, 3, 12) ``G_c`` with ``delta_c = E l_c + G_c [x_p; x_q]`` (eq. 6)."""
        m = len(self.tail)
        L = _cross_matrix(self.branch)
        G = np.zeros((m, 3, 12))
        G[:, :, 0:3] = -np.eye(3)
        G[:, :, 3:6] = self.arm[:, None, None] * L
        G[:, :, 6:9] = np.eye(3)
        G[:, :, 9:12] = (1.0 - self.arm)[:, None, None] * L
        return G

    @cached_property
    def dofs(self):
        k = np.arange(6)
        return np.concatenate([6 * self.tail[:, None] + k, 6 * self.head[:, None] + k], axis=1)

    def element_matrices(self, k_omega):
        """(M, 12, 12) ``G^T S G`` plus the couple energy ``k_omega |omega_q - omega_p|^2``."""
        G = self.gradient
        Ke = np.einsum("cai,cab,cbj->cij", G, self.stiffness, G)
        if k_omega > 0 and math.isfinite(k_omega):
            eye = k_omega * np.eye(3)
            Ke[:, 3:6, 3:6] += eye
            Ke[:, 9:12, 9:12] += eye
            Ke[:, 3:6, 9:12] -= eye
            Ke[:, 9:12, 3:6] -= eye
        return Ke

    def operator(self, k_omega):
        """CSR ``K`` (6N square); ``k_omega = inf`` gives the force part only."""
        Ke = self.element_matrices(k_omega)
        d = self.dofs
        rows = np.broadcast_to(d[:, :, None], Ke.shape).ravel()
        cols = np.broadcast_to(d[:, None, :], Ke.shape).ravel()
        n = self.n_dofs
        return sp.coo_matrix((Ke.ravel(), (rows, cols)), shape=(n, n)).tocsr()

    def uniform_values(self, loadings):
        return np.einsum("kab,cb->kca", loadings, self.branch)

    def rhs(self, loadings):
        """(k, 6N) ``b = -sum_c G_c^T S_c E l_c``."""
        y = np.einsum("cab,kcb->kca", self.stiffness, self.uniform_values(loadings))
        per = -np.einsum("cai,kca->kci", self.gradient, y)  # (k, M, 12)
        out = np.zeros((len(loadings), self.n_dofs))
        idx = self.dofs.ravel()
        for i in range(len(loadings)):
            out[i] = np.bincount(idx, weights=per[i].ravel(), minlength=self.n_dofs)
        return out

    def relative_displacements(self, x, loadings=None):
        d = np.einsum("cai,kci->kca", self.gradient, x[:, self.dofs])
        if loadings is not None:
            d = d + self.uniform_values(loadings)
        return d

    def rotation_jumps(self, x):
        X = x.reshape(len(x), self.n_particles, 6)[:, :, 3:]
        return X[:, self.head] - X[:, self.tail]

    def deformations(self, x, loadings=None):
        """``(delta, rho)``: :meth:`relative_displacements` and :meth:`rotation_jumps`."""
        return self.relative_displacements(x, loadings), self.rotation_jumps(x)

    def energy_tensor(self, x, k_omega, loadings):
        d = self.relative_displacements(x, loadings)
        f = np.einsum("cab,kcb->kca", self.stiffness, d)
        k = len(x)
        T = d.reshape(k, -1) @ f.reshape(k, -1).T
        if k_omega > 0 and math.isfinite(k_omega):
            w = self.rotation_jumps(x).reshape(k, -1)
            T = T + k_omega * (w @ w.T)
        return 0.5 * (T + T.T) / self.volume, f

    def stress(self, f):
        return np.einsum("kca,cb->kab", f, self.branch).reshape(len(f), 9) / self.volume

    def diagonal_blocks(self, k_omega):
        Ke = self.element_matrices(k_omega)
        loop = self.tail == self.head
        blocks = np.zeros((self.n_particles, 6, 6))
        np.add.at(blocks, self.tail[~loop], Ke[~loop, :6, :6])
        np.add.at(blocks, self.head[~loop], Ke[~loop, 6:, 6:])
        if loop.any():
            # a bond to the particle's own image: both ends are the same six unknowns
            Kl = Ke[loop]
            np.add.at(
                blocks,
                self.tail[loop],
                Kl[:, :6, :6] + Kl[:, 6:, 6:] + Kl[:, :6, 6:] + Kl[:, 6:, :6],
            )
        return blocks


def _backward_error(K, x, b):
    r = x @ K.T - b
    k_norm = float(abs(K).sum(axis=1).max())
    denom = k_norm * np.abs(x).max(axis=1) + np.abs(b).max(axis=1)
    return float((np.abs(r).max(axis=1) / np.where(denom > 0, denom, 1.0)).max())


def _factor(A, solver, block):
    try:
        return Factor(A, method=solver, block=block, ordering="metis")
    except SolverError:
        n_zero, at_least = count_zero_modes(A, block=block)
        raise FloppyNetworkError(
            f"the rotating sphere network has {'at least ' if at_least else ''}{n_zero} "
            "zero-energy mode(s) besides the rigid translations",
            n_zero,
            at_least,
        ) from None


def _solve_finite(net, k_omega, b, solver):
    K = net.operator(k_omega)
    n = net.n_dofs
    keep = np.ones(n, bool)
    keep[:3] = False  # translations of particle 0
    is_rot = (np.arange(n) % 6) >= 3
    diag = K.diagonal()
    free_spin = is_rot & (diag <= 1e-14 * float(diag.max()))
    keep &= ~free_spin
    idx = np.flatnonzero(keep)
    Kk = K[idx][:, idx].tocsr()
    singular = k_omega == 0
    t0 = time.perf_counter()
    if singular:
        rot = is_rot[idx]
        eps = REGULARISATION * float(np.median(Kk.diagonal()[rot]))
        factor = _factor((Kk + sp.diags(np.where(rot, eps, 0.0))).tocsr(), solver, 1)
    else:
        factor = _factor(Kk, solver, 1)
    t1 = time.perf_counter()
    bk = b[:, idx]
    xk = factor.solve(np.ascontiguousarray(bk.T)).T
    if singular:
        for _ in range(8):
            r = bk - xk @ Kk.T
            if np.abs(r).max() <= 1e-14 * max(np.abs(bk).max(), 1e-300):
                break
            xk = xk + factor.solve(np.ascontiguousarray(r.T)).T
    x = np.zeros((len(b), n))
    x[:, idx] = xk
    return x, _backward_error(Kk, xk, bk), factor.method, t1 - t0, int(free_spin.sum())


def _solve_infinite(net, b, solver):
    """All rotations equal to one global Omega (3 unknowns): Schur complement."""
    Kf = net.operator(np.inf)
    n = net.n_dofs
    u_dofs = np.flatnonzero(np.arange(n) % 6 < 3)[3:]
    rot = [np.arange(3 + a, n, 6) for a in range(3)]
    Kuu = Kf[u_dofs][:, u_dofs].tocsr()
    k_col = np.column_stack([np.asarray(Kf[u_dofs][:, r].sum(axis=1)).ravel() for r in rot])
    kappa = np.array([[float(Kf[ra][:, rb].sum()) for rb in rot] for ra in rot])
    bu = b[:, u_dofs]
    bO = np.column_stack([b[:, r].sum(axis=1) for r in rot])
    t0 = time.perf_counter()
    factor = _factor(Kuu, solver, 1)
    t1 = time.perf_counter()
    sol = factor.solve(np.ascontiguousarray(np.column_stack([bu.T, k_col])))
    y, z = sol[:, : len(b)].T, sol[:, len(b) :]  # K^-1 b_u (k, n), K^-1 k (n, 3)
    schur = kappa - k_col.T @ z
    omega = np.linalg.lstsq(schur, (bO - y @ k_col).T, rcond=1e-12)[0].T  # (k, 3)
    u = y - omega @ z.T
    x = np.zeros((len(b), n))
    x[:, u_dofs] = u
    for a in range(3):
        x[:, rot[a]] = omega[:, a : a + 1]
    r_u = u @ Kuu.T + omega @ k_col.T - bu
    r_o = u @ k_col + omega @ kappa - bO
    scale = float(abs(Kuu).sum(axis=1).max()) * max(np.abs(x).max(), 1e-300) + np.abs(b).max()
    res = max(np.abs(r_u).max(), np.abs(r_o).max()) / scale
    held = np.zeros((len(b), n))  # Omega held at zero: the non-rotating solution
    held[:, u_dofs] = y
    return x, float(res), factor.method, t1 - t0, 0, held


def _ritz(net, k_omega, U, base, directions):
    """Best fields ``base + coef^T directions`` (energy minimised for every loading)."""
    k, m = len(base), len(directions)
    both = np.concatenate([base, directions])
    loads = np.concatenate([U, np.zeros((m, 3, 3))])
    T, _ = net.energy_tensor(both, k_omega, loads)
    H_dd, H_db, H_bb = T[k:, k:], T[k:, :k], T[:k, :k]
    lam, V = np.linalg.eigh(H_dd)
    scale = max(float(np.abs(lam).max(initial=0.0)), float(np.abs(np.diag(H_bb)).max()), 1e-300)
    keep = lam > 1e-12 * scale
    coef = -(V[:, keep] / lam[keep]) @ (V[:, keep].T @ H_db)
    return base + coef.T @ directions


def analyze_rotating_3d(assembly, k_omega, kn=None, kt=None, solver="auto", lower_bounds=True):
    """Exact moduli and upper bounds of a 3D assembly of rotating spheres (module docstring).

    Parameters
    ----------
    assembly : Assembly
        3D.
    k_omega : float
        Couple stiffness ``>= 0``, or ``np.inf``.

    lower_bounds : bool
        Compute ``uniform_stress`` and ``local_lower`` (admissible wrenches, one more
        factorisation of a 6N network); False refuses them ("not requested").

    Returns
    -------
    Analysis
        As :func:`granbounds.spatial.moduli3d.analyze_3d`; ``exact_stress`` is the
        pseudo-inverse of the stiffness tensor on the symmetric tensors, the lower-bound
        trial compliances (9 x 9, on ``sym(B_i)``) are in ``trial_tensors`` and their
        equilibrium residuals in ``diagnostics["statics"]``.  At ``k_omega = 0`` or with
        ``kt = 0`` the lower bounds are None with the reason in ``refused``.
    """
    try:
        k_omega = float(k_omega)
    except (TypeError, ValueError):
        raise GranboundsError(f"k_omega must be a number >= 0 or inf, got {k_omega!r}") from None
    if not k_omega >= 0:
        raise GranboundsError(f"k_omega must be >= 0 (or inf), got {k_omega!r}")
    t0 = time.perf_counter()
    if kn is not None or kt is not None:
        assembly = assembly.with_stiffness(kn=kn, kt=kt)
    pruned, removal = assembly.without_rattlers()
    _check_spanning(pruned)
    check_k_omega_range(pruned, k_omega)
    net = RotatingSpheres.from_assembly(pruned)
    U = unit_loadings(3)
    b = net.rhs(U)
    held = None
    if math.isfinite(k_omega):
        x, residual, method, t_factor, spins = _solve_finite(net, k_omega, b, solver)
    else:
        x, residual, method, t_factor, spins, held = _solve_infinite(net, b, solver)
    C_exact, f_exact = net.energy_tensor(x, k_omega, U)
    stress = net.stress(f_exact).T
    # upper bounds: uniform strain with the best common rotation, then a 6x6 local step
    n = net.n_dofs
    common = np.zeros((3, n))
    for a in range(3):
        common[a, 3 + a :: 6] = 1.0
    uniform = _ritz(net, k_omega, U, np.zeros((9, n)), common)
    K = net.operator(k_omega)
    blocks = net.diagonal_blocks(k_omega)
    if not math.isfinite(k_omega):
        blocks[:, 3:, :] = blocks[:, :, 3:] = 0.0  # rotations stay at the common value
    inv = np.linalg.pinv(blocks, rcond=1e-12, hermitian=True)
    r = (b - uniform @ K.T).reshape(9, net.n_particles, 6)
    step = np.einsum("nab,knb->kna", inv, r).reshape(9, n)
    C = {
        "uniform_strain": net.energy_tensor(uniform, k_omega, U)[0],
        "local_upper": net.energy_tensor(uniform + step, k_omega, U)[0],
        "exact_strain": C_exact,
    }
    local_field = "adjusted"
    d_up = np.diag(C["uniform_strain"] - C["local_upper"])
    if (d_up < 0).any() or np.linalg.eigvalsh(C["uniform_strain"] - C["local_upper"]).min() < (
        -1e-12 * np.abs(C["uniform_strain"]).max()
    ):
        ritz = _ritz(net, k_omega, U, uniform, np.concatenate([common, step]))
        C["local_upper"] = net.energy_tensor(ritz, k_omega, U)[0]
        local_field = "ritz"
    Cfull = 0.5 * (stress + stress.T)
    D = {"exact_stress": np.linalg.pinv(Cfull, hermitian=True, rcond=1e-10)}
    kn_c, kt_c = pruned.contact_stiffness()
    rigid_tangent = bool((kt_c > 0).all())
    statics = None
    if not lower_bounds:
        reason = "not requested (lower_bounds=False)"
    elif not rigid_tangent:
        reason = REFUSED_KT
    elif k_omega == 0:
        reason = REFUSED_REASON
    else:
        reason = None
        from .rotation_statics3d import lower_bounds as wrench_bounds

        # the local-adjustment fields of all nine unit strains from u = 0, omega = 0 (the
        # common rotation of local_upper is the antisymmetric part of the gradient: the
        # same wrenches, so local_upper's fields lie in their span)
        local0 = np.einsum("nab,knb->kna", inv, b.reshape(9, net.n_particles, 6)).reshape(9, n)
        compliance = contact_matrices(pruned.normals, 1.0 / kn_c, 1.0 / kt_c)
        D_lower, _, statics = wrench_bounds(net, k_omega, compliance, local0, solver)
        D.update(D_lower)
    moduli = moduli_from_tensors(C, D, 3)
    try:
        chain = check_bound_chain(moduli, kn_c, kt_c, rigid_tangent)
    except BoundChainError as exc:
        raise BoundChainError(f"with rotation at k_omega = {k_omega}: {exc}") from None
    refused = {} if reason is None else {e: reason for e in ("local_lower", "uniform_stress")}
    diagnostics = {
        "dim": 3,
        "k_omega": k_omega if math.isfinite(k_omega) else "inf",
        "k_omega_scaled": (
            k_omega / couple_stiffness_unit(pruned) if math.isfinite(k_omega) else "inf"
        ),
        "free_spins": spins,
        "rotating": {
            "solver": method,
            "residual": residual,
            "n_unknowns": int(n),
            "energy_vs_stress_tensor": float(
                np.abs(C_exact - stress).max() / max(np.abs(stress).max(), 1e-300)
            ),
        },
        "local_upper_field": local_field,
        "exact_stress_from": "pseudo-inverse of the stiffness tensor (symmetric tensors)",
        "bound_chain": chain,
        "seconds": {"factor": t_factor, "total": time.perf_counter() - t0},
    }
    P_sym = 0.5 * (np.eye(9) + np.eye(9).reshape(3, 3, 3, 3).transpose(0, 1, 3, 2).reshape(9, 9))
    diagnostics["duality_error"] = float(np.abs(Cfull @ D["exact_stress"] - P_sym).max())
    if held is not None:
        C_held = net.energy_tensor(held, k_omega, U)[0]
        diagnostics["non_rotating_exact_strain"] = strain_moduli(C_held, 3)
    if statics is not None:
        diagnostics["statics"] = statics
        diagnostics["seconds"]["statics"] = statics["seconds"]["total"]
    trial = {
        **{k: C[k] for k in ("uniform_strain", "local_upper")},
        **{k: D[k] for k in ("local_lower", "uniform_stress") if k in D},
    }
    return make_analysis(pruned, removal, moduli, (trial, Cfull, None), refused, diagnostics, None)
