"""Which clusters of a periodic network carry load: those that span the cell.

Under a strain of the periodic cell a cluster of bonded particles that spans the cell in
every direction (its cycles wind around the cell with rank ``d``) is loaded; a cluster that
does not can follow the strain at no energy and is detached.  In 2D at most one cluster can
span (the faces of a spanning planar network are discs: a second winding cluster would cross
its contacts); in 3D two or more networks can interpenetrate without a contact between them
(two simple cubic networks, one at the body centres of the other).  Each of them is
load-bearing: they are kept together, and since they share no contact their energies add,
so the moduli of the assembly are the sum of the networks' moduli (twice one network's for
two copies).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import TopologyError
from .cell import cluster_windings


@dataclass(frozen=True)
class LoadBearing:
    """The load-bearing clusters of a network (:func:`load_bearing_clusters`).

    Attributes
    ----------
    keep : (N,) bool array
        The particles of the kept clusters.
    labels : (N,) int array
        The cluster of every particle.
    n_spanning : int
        How many kept clusters span the cell in every direction (0: none does, and the
        largest cluster is kept, which the analysis refuses as not spanning).
    """

    keep: np.ndarray
    labels: np.ndarray
    n_spanning: int


def load_bearing_clusters(n_particles, contacts, shift):
    """Every cluster that spans the cell in every direction; the largest if none does.

    Parameters
    ----------
    n_particles : int
    contacts : (M, 2) int array
    shift : (M, d) int array

    Returns
    -------
    LoadBearing

    Raises
    ------
    TopologyError
        2D: a second cluster winds around the cell besides a spanning one (their contacts
        cross or lie on each other: a second network laid over the first).
    """
    labels, spans, winds = cluster_windings(n_particles, contacts, shift, return_winds=True)
    degree = np.bincount(contacts.ravel(), minlength=n_particles)
    sizes = np.bincount(labels, weights=degree > 0, minlength=len(spans))
    if spans.any():
        kept = spans
    else:
        kept = np.zeros(len(spans), bool)
        kept[int(np.argmax(sizes))] = True
    if shift.shape[1] == 2 and spans.any() and winds.sum() > 1:
        main = int(np.flatnonzero(spans)[0])
        other = int(np.flatnonzero(winds & (np.arange(len(winds)) != main))[0])
        a, b = (int(np.argmax(labels == c)) for c in (main, other))
        raise TopologyError(
            f"the clusters of particles {a} and {b} both wind around the cell: in a "
            "planar network only one can, so their contacts cross or overlap (a second "
            "network laid over the first?)"
        )
    return LoadBearing(keep=kept[labels], labels=labels, n_spanning=int(spans.sum()))
