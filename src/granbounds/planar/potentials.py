"""Force and moment potentials on the polygons of a planar network: the 2D lower side.

Without rotation (sec. 4.2, 5.2 of the paper) a polygon R carries a force potential
``Phi_R`` and contact ``c`` (R on the left of p -> q, S on the right) the force
``f_c = Phi_S - Phi_R`` (eq. 11), in equilibrium at every particle for any potentials; on the
torus ``Phi_R = sigma J X_R + phi_R`` with ``phi`` periodic, so ``f_c = sigma h_c + phi_S -
phi_R`` (eq. 23): the polygon network (:func:`polygon_network`) of the one network form, with
the contact compliances ``C_c`` as edge matrices.

With rotation (below) a polygon also carries a moment potential.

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
(:func:`granbounds.network.particles.contact_fraction`).  About a fixed origin the moment that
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
:class:`granbounds.network.form.Network` with ``v = h``, ``s = J m``, ``weight =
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

import dataclasses

import numpy as np
import scipy.sparse as sp

from ..core.cell import rot90
from ..network.form import Network
from ..network.particles import contact_fraction
from ..network.solve import Factor
from ..network.springs import contact_matrices


def polygon_network(assembly, faces):
    """The dual network: polygons, polygon vectors, contact compliances (sec. 4.2).

    Requires ``kt > 0`` on every contact (the compliance ``1/kt`` must be finite).
    """
    kn, kt = assembly.contact_stiffness()
    return Network(
        n_nodes=faces.n_polygons,
        tail=faces.left,
        head=faces.right,
        vectors=faces.polygon_vectors,
        matrices=contact_matrices(assembly.normals, 1.0 / kn, 1.0 / kt),
        area=assembly.area,
        springs=(assembly.normals, 1.0 / kn, 1.0 / kt),
    )


def rotating_polygon_network(assembly, faces, contact_point="radius-ratio"):
    """The polygon network with force and moment potentials (module docstring).

    Parameters
    ----------
    assembly : Assembly
        Pruned (no rattlers), ``kt > 0`` on every contact.
    faces : Polygons
        :func:`granbounds.planar.faces.polygons` of ``assembly``.
    contact_point : {"radius-ratio", "mid-gap"}
        The shared contact point ``x_c`` of the moment potentials
        (:func:`granbounds.network.particles.contact_fraction`): the particle network's.

    Returns
    -------
    Network
        Nodes are polygons, ``x = (phi_x, phi_y, psi)``, edge values ``(f_c, kappa_c)``,
        edge matrices ``C_c`` (weight ``1/k_omega`` on the couples).
    """
    kn, kt = assembly.contact_stiffness()
    l = assembly.branch_vectors
    a = contact_fraction(assembly, contact_point)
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
    return dataclasses.replace(
        polygon_network(assembly, faces),
        gradient=G,
        # m x (sigma h) = rot90(m) . sigma h
        moment_vectors=rot90(0.5 * (b_left + b_right))[:, None, :],
        null_components=(2,),  # a constant psi
    )


def forces_and_couples(net, x, loadings):
    """(k, M, 2) forces and (k, M) couples of the potentials ``x`` (k, 3F) at the stresses
    ``loadings`` (k, 2, 2) on a :func:`rotating_polygon_network`."""
    w = np.asarray(x).reshape(len(x), net.n_nodes, net.width)
    d = net.edge_values(loadings, w)
    return d[..., :2], d[..., 2]


def _pin(A, dofs, scale):
    """``A`` plus ``scale`` on the diagonal at ``dofs``: fixes null modes that only those
    unknowns see, without changing the solution for right-hand sides orthogonal to them."""
    d = np.zeros(A.shape[0])
    d[dofs] = scale
    return (A + sp.diags(d)).tocsr()


def uniform_moment_potentials(net, loadings, solver="auto"):
    """The uniform-stress field's best moment potentials (module docstring), (k, 3F).

    With ``phi = phi_0`` (constant) and ``f = sigma h``, minimise ``sum_c kappa_c^2`` over
    ``psi`` (F) and ``phi_0`` (2): ``kappa = kappa0 + D psi + Z phi_0`` with ``D`` the
    polygon incidence and ``Z = [rot90(b_S) - rot90(b_R)]`` (M, 2); normal equations by a
    pinned scalar Laplacian and a 2x2 Schur complement.  Independent of ``k_omega``.

    Returns
    -------
    (k, F, 3) array
    """
    n_f, m = net.n_nodes, net.n_edges
    kappa0 = net.uniform_values(loadings)[..., 2]  # (k, M)
    rows = np.repeat(np.arange(m), 2)
    cols = np.stack([net.head, net.tail], axis=1).ravel()
    vals = np.tile([1.0, -1.0], m)
    D = sp.csr_matrix((vals, (rows, cols)), shape=(m, n_f))  # self-loops cancel
    Z = net.gradient[:, 2, 3:5] + net.gradient[:, 2, 0:2]  # (M, 2)
    L = (D.T @ D).tocsr()
    A = _pin(L, [0], max(float(L.diagonal().max()), 1.0))
    factor = Factor(A, method=solver, block=1)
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
    return x
