"""Statics of rotating particles: forces and couples from force and moment potentials.

With rotation a statically admissible field is a contact force ``f_c`` and a contact couple
``kappa_c`` at every contact, in force *and* moment balance at every particle, with the
prescribed average stress ``sigma = (1/A) sum_c f_c l_c^T``.  Any such field bounds the
stress-controlled stiffness from below through its complementary energy (eq. 8 with couples)

    W* = 1/2 sum_c (f_c . C_c . f_c + kappa_c^2 / k_omega),

and the minimiser over all admissible fields is the exact stress-controlled solution.

Potentials (docs/theory, rotation)
----------------------------------
Contact ``c = (p, q)`` acts on p with ``+f_c`` and ``+kappa_c`` and on q with ``-f_c`` and
``-kappa_c``, at the one contact point ``x_c = x_p + a l_c`` shared by both particles
(:func:`granbounds.planar.rotation.contact_fraction`).  About a fixed origin the moment that
contact
c carries into p is ``mu_c = kappa_c + x_c x f_c`` (2D cross product ``a x b = a_1 b_2 -
a_2 b_1``), into q ``-mu_c``: ``mu`` is an edge quantity of the same kind as ``f``.  So, as
force balance follows from ``f_c = Phi_S - Phi_R`` (eq. 11, R on the left of p -> q, S on
the right), moment balance about the origin (equivalent to moment balance about the
particle centre once the forces balance) follows from

    kappa_c + x_c x f_c = Psi_S - Psi_R                           (moment potential Psi)

for any polygon values ``Psi_R``: around particle p the differences telescope.  In the
plane (the periodic cover of the cell) these are all the admissible fields.

The periodic part.  With ``J = rot90`` and ``X_R`` the polygon centres, the force potential
is ``Phi_R = sigma J X_R + phi_R`` with ``phi`` periodic (eq. 22; ``J g_c = h_c``).  Let
``Psi(R + L) - Psi(R)`` be the jump of ``Psi`` across a period ``L`` of the cell: the sum of
``mu`` along a dual path from R to its image.  Translating the path by another period
``L'`` moves every contact point by ``L'`` and adds ``L' x sum f = L' x (sigma J L)``; the
two ways round a cell (``L1`` then ``L2``, or ``L2`` then ``L1``) agree only if
``L1 x sigma J L2 = L2 x sigma J L1``, i.e. ``M = J^T sigma J`` is symmetric, i.e.
**sigma is symmetric**: a periodic field in moment balance has no antisymmetric average
stress (the couples and forces cannot produce a net torque on the cell).  For symmetric
sigma the jumps are ``X_R^T M L + L x phi_R + c(L)``, which is what

    Psi_R = 1/2 X_R^T M X_R + X_R x phi_R + psi_R,      psi periodic,

gives (``X x phi`` carries the jump ``L x phi_R``; ``c(L)`` is linear and comes from the
constant part of ``phi``, see below).  The quadratic part is the continuum moment potential
of a uniform stress (``grad Psi = x x dPhi/dx``, integrable iff sigma is symmetric).
Subtracting ``x_c x f_c`` leaves a periodic couple, in periodic unknowns only:

    f_c     = sigma h_c + phi_S - phi_R                                        (eq. 23)
    kappa_c = m_c x sigma h_c + b_S x phi_S - b_R x phi_R + psi_S - psi_R

with ``b_R = X_R - x_c``, ``b_S = X_S - x_c`` (the centres of the two polygons seen from
the contact point, in the image that contains the contact; ``b_S - b_R = g_c``) and
``m_c = (b_R + b_S)/2``: for the uniform force field the discrete differences of the
quadratic part are exactly ``(X_R + X_S)/2 x sigma h_c``.  A constant ``phi_R = phi_0`` no
longer drops out: it adds ``g_c x phi_0`` to every couple, a uniform couple stress, which is
admissible (``g`` closes around every particle) and free (no macroscopic curvature acts on
the particle network, whose rotations are periodic).  The only null mode is a constant
``psi``.  Counting: ``3F + 3 - 1 = 3(M - N) + 2`` unknowns for the ``3M - (3N - 2)``
dimensional space of equilibrated fields (Euler ``N - M + F = 0``; the sums of the force
balances are identities, the sum of the moment balances is the symmetry of sigma).

So the rotating polygon network has three unknowns ``(phi_R, psi_R)`` per polygon, edge
values ``(f_c, kappa_c)`` and edge matrices ``diag(C_c, 1/k_omega)``: the network form of
:class:`granbounds.planar.rotation.RotatingNetwork` with ``v = h``, ``s = J m``, ``weight =
1/k_omega``.  Loadings are symmetric stresses; the energy form is taken on the unit
loadings ``sym(B_i)``, so the 4x4 compliance annihilates the antisymmetric component and the
duality reads ``Cfull Dfull = P_sym``.

Estimates (all rigorous lower bounds, eq. 8, for every ``0 < k_omega <= inf``)
-------------------------------------------------------------------------------
``uniform_stress``
    ``f = sigma h`` (eq. 10) with the best moment potentials: ``psi`` and the uniform couple
    stress ``phi_0`` minimise ``sum_c kappa_c^2`` with ``f`` held uniform, one scalar graph
    Laplacian solve on the polygons (bordered by the two components of ``phi_0``).  The
    minimiser does not depend on ``k_omega`` (the force part does not see psi), so the
    compliance is ``D_f + D_kappa / k_omega`` for every couple stiffness.
``local_lower``
    The analogue of eq. 24: every polygon solves its own 3x3 problem for ``(phi_R, psi_R)``
    with its neighbours at the uniform field above (one block-Jacobi step from it); the
    bound is the energy of the field with all polygons adjusted at once.  Should it ever be
    worse than the uniform field, the best field in the span of the two is used instead
    (a Ritz step; ``diagnostics["local_lower_field"]`` says so).
``exact_stress``
    The minimiser over all ``(phi, psi)``.

Limits: at ``k_omega = inf`` couples cost nothing, psi drops out and the network is the
non-rotating polygon network of :mod:`granbounds.analysis.moduli` (on symmetric stresses), so all
three estimates equal the non-rotating ones.  As ``k_omega -> 0`` the couples must vanish:
the forces alone must balance the moments, which uniform force potentials cannot do, so the
uniform and local bounds tend to zero like ``k_omega`` while ``exact_stress`` tends to the
free-rotation modulus; at ``k_omega = 0`` the lower bounds are refused and ``exact_stress``
is taken from the stiffness tensor (duality).
"""

from __future__ import annotations

import math
import time

import numpy as np
import scipy.sparse as sp

from ..core.cell import rot90
from ..errors import FloppyNetworkError, SolverError
from ..network.form import UNIT_LOADINGS, contact_matrices
from ..network.solve import Factor
from .rotation import RotatingNetwork, contact_fraction

#: ``sym(B_i)`` of the four unit loadings (components 11, 12, 21, 22).
SYMMETRIC_LOADINGS = 0.5 * (UNIT_LOADINGS + UNIT_LOADINGS.transpose(0, 2, 1))

#: Projector onto the symmetric 2x2 matrices, on flattened components.
SYMMETRIC_PROJECTOR = np.array(
    [[1.0, 0, 0, 0], [0, 0.5, 0.5, 0], [0, 0.5, 0.5, 0], [0, 0, 0, 1.0]]
)


def rotating_polygon_network(assembly, faces):
    """The polygon network with force and moment potentials (module docstring).

    Parameters
    ----------
    assembly : Assembly
        Pruned (no rattlers), ``kt > 0`` on every contact.
    faces : Polygons
        :func:`granbounds.planar.faces.polygons` of ``assembly``.

    Returns
    -------
    RotatingNetwork
        Nodes are polygons, ``x = (phi_x, phi_y, psi)``, edge values ``(f_c, kappa_c)``,
        edge matrices ``C_c`` (weight ``1/k_omega`` on the couples).
    """
    kn, kt = assembly.contact_stiffness()
    l = assembly.branch_vectors
    a = contact_fraction(assembly)
    g = faces.rotated_polygon_vectors
    b_left = faces.left_offsets - a[:, None] * l  # X_R - x_c
    b_right = b_left + g  # X_S - x_c
    m = len(l)
    G = np.zeros((m, 3, 6))
    G[:, 0, 0] = G[:, 1, 1] = -1.0  # f = sigma h + phi_S - phi_R       eq. (23)
    G[:, 0, 3] = G[:, 1, 4] = 1.0
    G[:, 2, :2] = -rot90(b_left)  # b x phi = rot90(b) . phi
    G[:, 2, 3:5] = rot90(b_right)
    G[:, 2, 2], G[:, 2, 5] = -1.0, 1.0
    return RotatingNetwork(
        n_nodes=faces.n_polygons,
        tail=faces.left,
        head=faces.right,
        vectors=faces.polygon_vectors,
        matrices=contact_matrices(assembly.normals, 1.0 / kn, 1.0 / kt),
        gradient=G,
        moment_vectors=rot90(0.5 * (b_left + b_right)),  # m x (sigma h) = rot90(m) . sigma h
        area=assembly.area,
        kn=kn,
        kt=kt,
    )


def forces_and_couples(net, x, loadings):
    """(k, M, 2) forces and (k, M) couples of potentials ``x`` (k, 3F) at stresses ``loadings``."""
    d = net.edge_values(x, loadings)
    return d[..., :2], d[..., 2]


def _pin(A, dofs, scale):
    """``A`` plus ``scale`` on the diagonal at ``dofs``: fixes null modes that only those
    unknowns see, without changing the solution for right-hand sides orthogonal to them."""
    d = np.zeros(A.shape[0])
    d[dofs] = scale
    return (A + sp.diags(d)).tocsr()


def _backward_error(K, x, b):
    """Normwise backward error ``|K x - b| / (|K| |x| + |b|)``, max over columns (k, n)."""
    r = x @ K.T - b
    k_norm = float(abs(K).sum(axis=1).max())
    denom = k_norm * np.abs(x).max(axis=1) + np.abs(b).max(axis=1)
    return float((np.abs(r).max(axis=1) / np.where(denom > 0, denom, 1.0)).max())


def _factor(A, solver, block):
    try:
        return Factor(A, method=solver, block=block)
    except SolverError as exc:
        # kt > 0 and k_omega > 0: the pinned operator is positive definite; a failed
        # factor is round-off from compliances of very different sizes
        raise FloppyNetworkError(
            f"the rotating polygon network could not be factorised ({exc}); its compliances "
            "1/kn, 1/kt and 1/k_omega span too many orders of magnitude",
            0,
            False,
        ) from None


def solve_exact(net, k_omega, b, solver="auto"):
    """Exact potentials ``x`` (k, 3F) minimising the complementary energy (eq. 8).

    ``b`` are the right-hand sides ``net.rhs(loadings, 1/k_omega)`` (k, 3F).  A constant psi
    is the only null mode (pinned at polygon 0); at ``k_omega = inf`` psi carries no energy
    and the solve is the non-rotating polygon network on phi (pinned at polygon 0).

    Returns
    -------
    x : (k, 3F) array
    info : dict
        ``solver``, ``residual`` (backward error), ``factor_seconds``, ``solve_seconds``,
        ``n_unknowns``.
    """
    n = net.n_dofs
    t0 = time.perf_counter()
    if math.isfinite(k_omega):
        weight = 1.0 / k_omega
        pin = np.zeros(n)
        pin[2] = float(np.diagonal(net.diagonal_blocks(weight), axis1=1, axis2=2).max())
        A = net.operator(weight, diagonal=pin)
        keep = np.arange(n)
        block = 3
    else:
        keep = np.flatnonzero(np.arange(n) % 3 != 2)
        K = net.force_operator[keep][:, keep].tocsr()
        scale = float(K.diagonal().max())
        A = _pin(K, [0, 1], scale)
        block = 2
    factor = _factor(A, solver, block)
    t1 = time.perf_counter()
    bk = np.ascontiguousarray(b[:, keep])
    xk = factor.solve(np.ascontiguousarray(bk.T)).T
    t2 = time.perf_counter()
    x = np.zeros((len(b), n))
    x[:, keep] = xk
    info = {
        "solver": factor.method,
        "residual": _backward_error(A, xk, bk),
        "n_unknowns": int(len(keep)),
        "factor_seconds": t1 - t0,
        "solve_seconds": t2 - t1,
    }
    return x, info


def uniform_moment_potentials(net, loadings, solver="auto"):
    """The uniform-stress field's best moment potentials (module docstring), (k, 3F).

    With ``phi = phi_0`` (constant) and ``f = sigma h``, minimise ``sum_c kappa_c^2`` over
    ``psi`` (F) and ``phi_0`` (2): ``kappa = kappa0 + D psi + Z phi_0`` with ``D`` the
    polygon incidence and ``Z = [rot90(b_S) - rot90(b_R)]`` (M, 2); normal equations by a
    pinned scalar Laplacian and a 2x2 Schur complement.  Independent of ``k_omega``.
    """
    n_f, m = net.n_nodes, net.n_contacts
    kappa0 = net.uniform_values(loadings)[..., 2]  # (k, M)
    rows = np.repeat(np.arange(m), 2)
    cols = np.stack([net.head, net.tail], axis=1).ravel()
    vals = np.tile([1.0, -1.0], m)
    D = sp.csr_matrix((vals, (rows, cols)), shape=(m, n_f))  # self-loops cancel
    Z = net.gradient[:, 2, 3:5] + net.gradient[:, 2, 0:2]  # (M, 2)
    L = (D.T @ D).tocsr()
    A = _pin(L, [0], max(float(L.diagonal().max()), 1.0))
    factor = _factor(A, solver, 1)
    rhs = np.column_stack([-(D.T @ kappa0.T), D.T @ Z])  # (F, k + 2)
    sol = factor.solve(rhs)
    y, W = sol[:, : len(loadings)], sol[:, len(loadings) :]  # L^-1 (-D^T kappa0), L^-1 D^T Z
    # Schur complement on phi_0: (Z^T Z - Z^T D L^-1 D^T Z) phi_0 = -Z^T kappa0 - Z^T D y
    DZ = D @ W
    S = Z.T @ Z - Z.T @ DZ
    r = -(Z.T @ kappa0.T) - Z.T @ (D @ y)
    phi0 = np.linalg.lstsq(S, r, rcond=1e-12)[0]  # (2, k)
    psi = y - W @ phi0
    x = np.zeros((len(loadings), n_f, 3))
    x[:, :, 0] = phi0[0][:, None]
    x[:, :, 1] = phi0[1][:, None]
    x[:, :, 2] = psi.T
    return x.reshape(len(loadings), 3 * n_f)


def lower_bounds(net, k_omega, rhs_parts, uniform, solver="auto", exact=True):
    """Trial compliances of the three lower-bound fields at one ``k_omega`` (module docstring).

    Parameters
    ----------
    net : RotatingNetwork
        From :func:`rotating_polygon_network`.
    k_omega : float
        ``0 < k_omega <= inf``.
    rhs_parts : tuple of two (4, 3F) arrays
        ``net.rhs(SYMMETRIC_LOADINGS, 0)`` and the part proportional to the weight, so that
        ``b = rhs_parts[0] + rhs_parts[1] / k_omega``.
    uniform : (4, 3F) array
        :func:`uniform_moment_potentials` of the symmetric unit loadings.
    exact : bool
        Also solve the network exactly.

    Returns
    -------
    D : dict
        ``uniform_stress``, ``local_lower`` (and ``exact_stress``) -> (4, 4) energy forms on
        the symmetric unit loadings.
    Dfull : (4, 4) array or None
        The compliance from the average strain of the exact field, projected on symmetric
        matrices.
    diagnostics : dict
    """
    weight = 1.0 / k_omega if math.isfinite(k_omega) else 0.0
    b = rhs_parts[0] + weight * rhs_parts[1]
    loads = SYMMETRIC_LOADINGS

    from .rotation import _Span

    d_uniform = net.edge_values(uniform, loads)
    K = net.operator(weight)
    step = local_step(net.diagonal_blocks(weight), b - uniform @ K.T)
    span = _Span(net, weight, d_uniform, net.edge_values(step))
    D = {"uniform_stress": span.tensor(np.zeros((4, 4))), "local_lower": span.tensor(np.eye(4))}
    field = "adjusted"
    if any(
        float(e @ D["local_lower"] @ e) > float(e @ D["uniform_stress"] @ e)
        for e in _MODULUS_LOADINGS
    ):
        D["local_lower"] = span.tensor(span.ritz())
        field = "ritz"
    diagnostics = {"local_lower_field": field}
    Dfull = None
    if exact:
        try:
            x, info = solve_exact(net, k_omega, b, solver)
        except FloppyNetworkError as exc:
            # kt > 0, k_omega > 0: the network has no zero modes, a failed factor is
            # round-off from compliances of very different sizes (1/k_omega >> 1/kn at tiny
            # k_omega): the caller takes exact_stress from duality and says so
            diagnostics["dual_exact_failed"] = " ".join(str(exc).split())
            return D, None, diagnostics
        d = net.edge_values(x, loads)
        D["exact_stress"] = net.energy_form(d, d, weight)
        strain = SYMMETRIC_PROJECTOR @ net.flux(d, weight).T  # column j: strain of sym(B_j)
        Dfull = 0.5 * (strain + strain.T)
        info["energy_vs_strain_tensor"] = float(
            np.abs(D["exact_stress"] - strain).max() / max(np.abs(strain).max(), 1e-300)
        )
        forces, couples = d[..., :2], d[..., 2]
        info["max_couple_over_force_moment"] = float(
            np.abs(couples).max() / max(float(np.abs(forces).max()), 1e-300)
        )
        diagnostics["polygons"] = info
    return D, Dfull, diagnostics


_MODULUS_LOADINGS = (
    np.array([1.0, 0.0, 0.0, 1.0]),
    np.array([1.0, 0.0, 0.0, -1.0]),
    np.array([0.0, 1.0, 1.0, 0.0]),
)


def invert_blocks(blocks):
    """Pseudo-inverses of symmetric positive semi-definite (n, 3, 3) blocks.

    Each block is scaled to a unit diagonal first (``S B S``, ``S = diag(B)^-1/2``) and its
    eigenvalues cut relative to the largest of the scaled block: the displacement and
    rotation entries of a block differ by the couple stiffness, and a cut on the unscaled
    block lost accuracy with it (4e-7 at a ratio of 1e8) and dropped the displacements from
    1e12 up.  Unknowns whose diagonal entry is below ``1e-12`` of the displacements' are
    left out (zero rows and columns).
    """
    diag = np.einsum("nii->ni", blocks)
    # an unknown whose stiffness is round-off next to the displacements' (a rotation that no
    # spring resists at kt = k_omega = 0) is left out, as an unscaled cut would
    ref = diag[:, :2].max(axis=1, keepdims=True)
    ref = np.where(ref > 0, ref, diag.max(axis=1, keepdims=True))
    live = diag > 1e-12 * ref
    scale = np.where(live, 1.0 / np.sqrt(np.where(live, diag, 1.0)), 0.0)
    scaled = blocks * scale[:, :, None] * scale[:, None, :]
    w, V = np.linalg.eigh(scaled)
    top = np.maximum(w.max(axis=1, keepdims=True), 1e-300)
    inv_w = np.where(w > 1e-12 * top, 1.0 / np.where(w > 0, w, 1.0), 0.0)
    inv = np.einsum("nab,nb,ncb->nac", V, inv_w, V)
    return inv * scale[:, :, None] * scale[:, None, :]


def local_step(blocks, residual):
    """Block-Jacobi step ``x_i = (K_ii)^+ r_i`` on every node, (k, 3n): the local adjustment
    (eqs. 21, 24 with rotation) from the field whose residual is ``r`` (k, 3n); ``blocks``
    (n, 3, 3) are the diagonal blocks of ``K``."""
    inv = invert_blocks(blocks)
    k = len(residual)
    r = residual.reshape(k, len(blocks), 3)
    return np.einsum("nab,knb->kna", inv, r).reshape(k, -1)
