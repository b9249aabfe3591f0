"""The particle network of an assembly: one constructor for every kind of particle.

Without rotation (the paper's case) a node carries the displacement fluctuation ``u_p``
(``d`` unknowns) and an edge the relative displacement ``Delta_c = E l_c + u_q - u_p``
(eqs. 2, 19, 20).  With rotation a node also carries its rotation ``omega_p`` (1 component
in 2D, 3 in 3D) and an edge the relative displacement at the contact point and the rotation
jump (eq. 6):

    delta_c = E l_c + u_q - u_p + a (l_c x omega_p) + (1 - a) (l_c x omega_q),
    rho_c   = omega_q - omega_p,

with the force ``f_c = S_c delta_c`` and the couple ``kappa_c = k_omega rho_c``.  Both
particles of a bond act on each other at one shared contact point ``x_c = x_p + a l_c``
(arms ``a l`` and ``-(1 - a) l``; for touching particles the point where they touch), so a
bond is in moment balance by itself, which the statics of rotating particles need; a rigid
rotation (``E`` antisymmetric, every particle turning with it) makes ``delta = 0`` because
the two arms add up to ``l``.  Two conventions place the point across a gap or an overlap
(:func:`contact_fraction`, docs/theory/rotation.rst): ``"radius-ratio"`` (the default,
``a = R_p / (R_p + R_q)``) and ``"mid-gap"`` (YADE's ScGeom, the middle of the gap or the
overlap).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from ..errors import GranboundsError
from .form import Network, particle_gradient
from .springs import contact_matrices

#: The conventions for the shared contact point of rotating particles (:func:`contact_fraction`).
CONTACT_POINTS = ("radius-ratio", "mid-gap")
#: Each convention's ``x_c``, as the results state it.
CONTACT_POINT_FORMULAS = {
    "radius-ratio": "x_p + a l, a = R_p / (R_p + R_q)",
    "mid-gap": "x_p + (R_p - delta/2) n, delta = R_p + R_q - |l| (YADE's ScGeom)",
}


def check_contact_point(contact_point):
    """``contact_point`` if it is one of :data:`CONTACT_POINTS`, else GranboundsError."""
    if contact_point not in CONTACT_POINTS:
        raise GranboundsError(
            f"contact_point must be one of {', '.join(map(repr, CONTACT_POINTS))}, got "
            f"{contact_point!r}"
        )
    return contact_point


def contact_fraction(assembly, contact_point="radius-ratio"):
    """(M,) ``a``: the shared contact point of every bond is ``x_c = x_p + a l_c``.

    Both particles of a bond act on each other at this one point (arms ``r_pq = a l`` and
    ``r_qp = -(1 - a) l``, which add up to ``l`` whatever ``a``), so a bond is in moment
    balance by itself (docs/theory/rotation.rst).

    Parameters
    ----------
    assembly : Assembly
    contact_point : {"radius-ratio", "mid-gap"}
        ``"radius-ratio"``: ``a = R_p / (R_p + R_q)``, the gap or overlap divided in the ratio
        of the radii.  ``"mid-gap"``: YADE's ScGeom point ``x_p + (R_p - delta/2) n`` in the
        middle of the overlap or gap, ``delta = R_p + R_q - |l|`` (> 0 an overlap), so::

            a = (R_p - delta/2) / |l| = 1/2 + (R_p - R_q) / (2 |l|),
            1 - a = (R_q - delta/2) / |l| .

        For touching particles (``|l| = R_p + R_q``, ``n = l/|l|``) both give the usual
        ``x_p + R_p n``, and for equal radii both give the middle of the bond.  The mid-gap
        ``a`` leaves [0, 1] only where one centre lies inside the other sphere
        (``|l| < |R_p - R_q|``); the point is still shared, and nothing assumes it between
        the centres.

    Returns
    -------
    (M,) array
    """
    check_contact_point(contact_point)
    p, q = assembly.contacts.T
    rp, rq = assembly.r[p], assembly.r[q]
    if contact_point == "radius-ratio":
        return rp / (rp + rq)
    length = np.sqrt(np.einsum("ij,ij->i", assembly.branch_vectors, assembly.branch_vectors))
    delta = rp + rq - length
    return (rp - 0.5 * delta) / length


def particle_network(assembly, rotating=False, prestress=True, contact_point="radius-ratio"):
    """The primal network of ``assembly`` (sec. 4.1): particles, branch vectors, stiffnesses.

    Parameters
    ----------
    assembly : Assembly
    rotating : bool
        Give every particle its rotation too (module docstring); the couple stiffness is the
        ``weight`` of the network's methods.
    prestress : bool
        Include the geometric stiffness of the contact forces ``assembly.fn`` where there are
        any: without rotation as the tangential springs ``kt - fn/|l|``, with rotation as the
        centre part of the network (:mod:`granbounds.core.prestress`).
    contact_point : {"radius-ratio", "mid-gap"}
        With rotation, where both particles of a bond act (:func:`contact_fraction`).

    Returns
    -------
    Network
        With the springs ``(normals, kn, kt)`` of every contact.
    """
    from ..core.prestress import geometric_stiffness, has_forces, tangent_assembly

    check_contact_point(contact_point)
    loaded = prestress and has_forces(assembly)
    if loaded and not rotating:
        assembly = tangent_assembly(assembly)
    kn, kt = assembly.contact_stiffness()
    l = assembly.branch_vectors
    n = assembly.normals
    geometric = None
    if loaded and rotating:
        geometric = contact_matrices(n, 0.0, -geometric_stiffness(assembly))
    return Network(
        n_nodes=assembly.n_particles,
        tail=assembly.contacts[:, 0],
        head=assembly.contacts[:, 1],
        vectors=l,
        matrices=contact_matrices(n, kn, kt),
        area=assembly.area,
        springs=(n, kn, kt),
        gradient=(
            particle_gradient(
                l, contact_fraction(assembly, contact_point), centre=geometric is not None
            )
            if rotating
            else None
        ),
        prestress=geometric,
    )


@dataclass(frozen=True, eq=False)
class RotatingParticles:
    """The particle network with rotation as a record of its geometry and springs, for the
    statics of rotating particles (:mod:`granbounds.network.wrenches`): unknowns
    ``x[b p : b p + b] = (u_p, omega_p)`` a particle (``b = 3`` in 2D, 6 in 3D), fields as
    flat ``(k, b N)`` arrays.

    ``dataclasses.replace`` gives the same network with other contact stiffnesses; the
    kinematics are the :class:`~granbounds.network.form.Network`'s (:attr:`network`).
    """

    n_particles: int
    tail: np.ndarray
    head: np.ndarray
    branch: np.ndarray  # (M, d)
    normals: np.ndarray  # (M, d)
    stiffness: np.ndarray  # (M, d, d)
    arm: np.ndarray  # (M,) a of the shared contact point x_p + a l (contact_fraction)
    volume: float  # the cell's area (2D) or volume (3D)
    kn: np.ndarray
    kt: np.ndarray

    @classmethod
    def from_assembly(cls, assembly, contact_point="radius-ratio"):
        """The network of ``assembly``, its bonds acting at ``contact_point``
        (:func:`contact_fraction`)."""
        kn, kt = assembly.contact_stiffness()
        p, q = assembly.contacts.T
        return cls(
            n_particles=assembly.n_particles,
            tail=p,
            head=q,
            branch=assembly.branch_vectors,
            normals=assembly.normals,
            stiffness=contact_matrices(assembly.normals, kn, kt),
            arm=contact_fraction(assembly, contact_point),
            volume=assembly.volume,
            kn=kn,
            kt=kt,
        )

    @property
    def dim(self):
        return self.branch.shape[1]

    @property
    def width(self):
        d = self.dim
        return d + d * (d - 1) // 2

    @property
    def n_dofs(self):
        return self.width * self.n_particles

    @cached_property
    def network(self):
        """The :class:`~granbounds.network.form.Network` of these springs."""
        return Network(
            n_nodes=self.n_particles,
            tail=self.tail,
            head=self.head,
            vectors=self.branch,
            matrices=self.stiffness,
            area=self.volume,
            springs=(self.normals, self.kn, self.kt),
            gradient=particle_gradient(self.branch, self.arm),
        )

    def operator(self, k_omega):
        """CSR ``K`` (b N square) with couple stiffness ``k_omega`` (finite)."""
        return self.network.assemble(k_omega)

    def deformations(self, x, loadings=None):
        """``(delta, rho)`` (k, M, d) and (k, M, r) of fields ``x`` (k, b N), with ``E l_c``
        in ``delta`` if loadings are given."""
        w = np.asarray(x).reshape(len(x), self.n_particles, self.width)
        values = self.network.edge_values(loadings, w)
        d = self.dim
        return values[..., :d], values[..., d:]

    def relative_displacements(self, x, loadings=None):
        """(k, M, d) ``delta_c`` of fields ``x`` (k, b N)."""
        return self.deformations(x, loadings)[0]

    def rotation_jumps(self, x):
        """(k, M, r) ``omega_q - omega_p``."""
        return self.deformations(x)[1]
