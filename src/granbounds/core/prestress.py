"""Contact forces of a packing under load: its stress, its balance, and the geometric term.

A contact ``c`` from ``p`` to ``q`` (branch ``l``, length ``r = |l|``, normal ``n = l/r``)
that carries the normal force ``fn`` (compressive positive: ``+fn n`` pushes ``q`` away from
``p``) has, besides its springs, the second-order energy of a relative displacement
``Delta`` that turns the branch (docs/theory/prestress.rst)::

    1/2 Delta . K_c . Delta,    K_c = kn nn + (kt - fn/r)(I - nn)

so that, for particles that do not rotate, the prestress is exactly a change of the
tangential spring, ``kt_eff = kt - fn/r`` (:func:`tangent_assembly`), which may be negative.
The average stress of the forces (tension positive) is ``sigma = -(1/V) sum fn r n n`` and
the pressure ``p = -tr(sigma)/d`` (compression positive).
"""

from __future__ import annotations

import copy

import numpy as np

from ..errors import PrestressError, UnbalancedError

#: Relative force imbalance (max over particles of |net force| / mean |fn|) above which an
#: analysis warns that the state given is not quite in equilibrium.
IMBALANCE_WARN = 1e-6

#: ... and above which it refuses: moduli of a state out of equilibrium are not defined.
IMBALANCE_REFUSE = 1e-3


def has_forces(assembly):
    """True if ``assembly`` carries a contact force that is not zero."""
    return assembly.fn is not None and bool(np.any(assembly.fn != 0))


def geometric_stiffness(assembly):
    """(M,) ``fn / |l|``: the tangential stiffness the normal force of a contact takes away
    (zeros without forces)."""
    if assembly.fn is None:
        return np.zeros(assembly.n_contacts)
    length = np.sqrt(np.einsum("md,md->m", assembly.branch_vectors, assembly.branch_vectors))
    return assembly.fn / length


def check_geometry(assembly):
    """Refuse forces the geometric term of :func:`geometric_stiffness` does not describe.

    The term ``-(fn/r)(I - nn)`` is that of a force along the branch: with normals given
    that are not the branch directions (non-spherical particles), the second-order energy
    depends on the curvatures of the surfaces at the contact, which an assembly does not
    hold.
    """
    if assembly.normal is None or not has_forces(assembly):
        return
    l = assembly.branch_vectors
    along = l / np.sqrt(np.einsum("md,md->m", l, l))[:, None]
    off = np.abs(np.einsum("md,md->m", along, assembly.normal)) < 1 - 1e-9
    loaded = off & (assembly.fn != 0)
    if loaded.any():
        c = int(np.argmax(loaded))
        raise PrestressError(
            f"{int(loaded.sum())} loaded contact(s) have a normal that is not along the "
            f"branch (first: contact {c}): the geometric stiffness of a force between "
            "non-spherical particles needs the surface curvatures at the contact; analyse "
            "without the prestress (prestress=False, --no-prestress)"
        )


def force_stress(assembly):
    """(d, d) average stress of the contact forces, tension positive:
    ``sigma = -(1/V) sum_c fn_c r_c n_c n_c`` (zeros without forces)."""
    d = assembly.dim
    if assembly.fn is None:
        return np.zeros((d, d))
    l = assembly.branch_vectors
    g = geometric_stiffness(assembly)  # fn / r: fn r n n = (fn / r) l l
    return -np.einsum("m,mi,mj->ij", g, l, l) / assembly.volume


def pressure(assembly):
    """``p = -tr(sigma) / d``, compression positive."""
    return float(-np.trace(force_stress(assembly)) / assembly.dim)


def net_forces(assembly):
    """(N, d) net contact force on every particle: ``+fn n`` on ``q``, ``-fn n`` on ``p``."""
    p, q = assembly.contacts.T
    return summed_forces(assembly.n_particles, p, q, assembly.normals, assembly.fn)


def summed_forces(n_particles, p, q, normal, fn):
    """(N, d) net force of contact forces ``fn`` along unit ``normal`` (M, d) on the
    particles: ``+fn n`` on ``q``, ``-fn n`` on ``p`` (arrays, for :func:`net_forces` and
    :mod:`granbounds.core.equilibrium`)."""
    dim = normal.shape[1]
    g = fn[:, None] * normal
    out = np.empty((n_particles, dim))
    for k in range(dim):
        out[:, k] = np.bincount(q, g[:, k], n_particles) - np.bincount(p, g[:, k], n_particles)
    return out


def imbalance(assembly):
    """Largest net force on a particle relative to the mean contact force magnitude
    (0 without forces)."""
    if not has_forces(assembly):
        return 0.0
    f = net_forces(assembly)
    worst = float(np.sqrt(np.einsum("nd,nd->n", f, f)).max())
    return worst / float(np.mean(np.abs(assembly.fn)))


def check_balance(assembly, allow_unbalanced=False):
    """The relative imbalance of the forces (:func:`imbalance`), refused above
    :data:`IMBALANCE_REFUSE` unless ``allow_unbalanced``.

    Returns
    -------
    float, str or None
        The imbalance, and a warning text where it exceeds :data:`IMBALANCE_WARN`.
    """
    value = imbalance(assembly)
    text = (
        f"the contact forces are out of balance by {value:.1e} of the mean force (largest "
        "net force on a particle): the moduli are those of a state that is not an "
        "equilibrium"
    )
    if value > IMBALANCE_REFUSE and not allow_unbalanced:
        raise UnbalancedError(
            f"{text}; relax the packing first, or pass allow_unbalanced "
            "(--allow-unbalanced) to analyse it anyway"
        )
    return value, (text if value > IMBALANCE_WARN else None)


def tangent_assembly(assembly):
    """``assembly`` with the tangential springs of the prestress, ``kt - fn/|l|`` (M,).

    A copy for the analysis only (not validated again: its ``kt`` may be negative), whose
    ``fn`` is dropped because the springs now hold it.  ``assembly`` itself when it carries
    no force.
    """
    if not has_forces(assembly):
        return assembly
    out = copy.copy(assembly)
    kt = np.broadcast_to(assembly.kt, (assembly.n_contacts,)) - geometric_stiffness(assembly)
    object.__setattr__(out, "kt", kt)
    object.__setattr__(out, "fn", None)
    return out


def without_forces(assembly):
    """``assembly`` without its contact forces (a copy; itself when it has none)."""
    if assembly.fn is None:
        return assembly
    out = copy.copy(assembly)
    object.__setattr__(out, "fn", None)
    return out
