"""Bonds a sphere's size long: the 3D rule that stands in for the 2D crossing test.

A bond joins neighbouring particles.  In 2D a bond that reaches past its neighbours crosses
other contacts and the crossing test refuses it (:mod:`granbounds.core.crossings`); in 3D
bonds never cross, and the cell rule ``|l_k| <= L_k`` (:mod:`granbounds.core.assembly`)
still accepts a sphere bonded to its own image a cell away, or to a second, far image of its
partner, which changes the moduli by percents.  So in 3D a bond is also measured against
the radii it joins: longer than :data:`LONG_BOND_RATIO` ``(r_p + r_q)`` (a gap twice as wide
as the two spheres together; the readers of formats without image shifts refuse the same,
:mod:`granbounds.exchange`) it is refused, in every format (explicit shifts included), unless
the caller says the network really has long bonds (``allow_long_bonds``, or
``meta["allow_long_bonds"]`` of the assembly, as :func:`~granbounds.core.lattice.
random_network_3d` sets: its bonds reach 1.8 lattice spacings between spheres of radius
half the shortest bond).
"""

from __future__ import annotations

import numpy as np

from ..errors import AssemblyError

#: A 3D bond longer than this many times the sum of its spheres' radii is refused.
LONG_BOND_RATIO = 3.0

#: The ``meta`` key by which an assembly declares bonds longer than that on purpose.
ALLOW_LONG_BONDS = "allow_long_bonds"


def bond_length_ratios(assembly):
    """(M,) ``|l_c| / (r_p + r_q)`` of every contact."""
    p, q = assembly.contacts.T
    length = np.sqrt(np.einsum("ci,ci->c", assembly.branch_vectors, assembly.branch_vectors))
    return length / (assembly.r[p] + assembly.r[q])


def check_bond_lengths(assembly, allow_long_bonds=False):
    """Refuse 3D bonds longer than :data:`LONG_BOND_RATIO` times the sum of their radii.

    Parameters
    ----------
    assembly : Assembly
    allow_long_bonds : bool
        Accept them (so does ``assembly.meta["allow_long_bonds"]``).  2D assemblies are not
        checked: the crossing test refuses a bond that reaches past its neighbours.

    Raises
    ------
    AssemblyError
        With the count of long bonds and the worst one: its contact, particles, shift,
        length against the radii and against the cell.
    """
    if assembly.dim != 3 or allow_long_bonds or assembly.meta.get(ALLOW_LONG_BONDS) is True:
        return
    if not assembly.n_contacts:
        return
    ratio = bond_length_ratios(assembly)
    long = ratio > LONG_BOND_RATIO * (1.0 + 1e-9)  # a bond of exactly the limit is accepted
    if not long.any():
        return
    c = int(np.argmax(ratio))
    p, q = (int(v) for v in assembly.contacts[c])
    l = assembly.branch_vectors[c]
    cells = float(np.max(np.abs(l) / assembly.box))
    raise AssemblyError(
        f"{int(long.sum())} of {assembly.n_contacts} bonds are longer than "
        f"{LONG_BOND_RATIO:g} (r_p + r_q); the longest, contact {c} (particles {p}, {q}, "
        f"shift {assembly.shift[c].tolist()}), is {ratio[c]:.3g} (r_p + r_q) long "
        f"({cells:.3g} cell lengths): a bond joins neighbouring spheres (a sphere bonded to "
        "its own image, or to a far image of its partner?); allow long bonds "
        "(--allow-long-bonds, allow_long_bonds=True) for a network that really has them"
    )
