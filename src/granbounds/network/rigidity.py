"""Counting floppy modes fast: a pebble-game certificate for a network's zero modes.

A network node has ``d`` unknowns (displacement or force potential); an edge whose matrix
``M_c`` has rank ``r`` constrains ``r`` combinations of its two ends' unknowns.  Whatever
the geometry, a sub-network on ``V'`` nodes can constrain at most ``d V' - d`` combinations
(its ``d`` common translations cost it nothing), so the rank of the operator ``K = D^T M D``
is at most the size of a maximal ``(d, d)``-sparse set of edges (each edge counted ``r``
times).  The ``(d, d)`` pebble game finds such a set in near-linear time.  Hence

    zero modes of K besides the translations  >=  (pebbles left) - d

is a rigorous lower bound, found without a factorisation or an eigen-solver.  For a generic
geometry in 2D on the flat torus it is usually exact (it misses only sub-networks whose
cycles all close without winding, where the plane's ``2 V' - 3`` count applies); lattices are
not generic (a square lattice at ``kt = 0`` has floppy shear lines the count does not see), so
a zero count is not proof of rigidity: the factorisation still checks that.
"""

from __future__ import annotations

import numpy as np

from ..core.cell import cluster_windings
from ..errors import FloppyNetworkError, TopologyError


def edge_ranks(matrices, rtol=1e-12):
    """(M,) rank of each symmetric PSD edge matrix, relative to its own largest eigenvalue."""
    w = np.linalg.eigvalsh(matrices)
    top = w[:, -1:]
    return ((w > rtol * np.where(top > 0, top, 1.0)) & (top > 0)).sum(axis=1)


def components(n_nodes, tail, head):
    """Connected components of a network: ``(labels, roots)``.

    ``labels`` (N,) is the component of every node, ``roots`` (c,) the smallest node of
    every component, in the order of the labels (``[0]`` for a connected network; a node
    without edges is a component of its own).
    """
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    tail = np.asarray(tail, dtype=np.int64)
    head = np.asarray(head, dtype=np.int64)
    graph = coo_matrix((np.ones(len(tail)), (tail, head)), shape=(n_nodes, n_nodes))
    _, labels = connected_components(graph, directed=False)
    roots = np.unique(labels, return_index=True)[1].astype(np.int64)
    return labels.astype(np.int64), roots


def floppy_lower_bound(n_nodes, tail, head, ranks, d):
    """Lower bound on the zero modes of a network besides the ``d`` translations of each of
    its connected components.

    Parameters
    ----------
    n_nodes : int
    tail, head : (M,) int arrays
    ranks : (M,) int array
        How many independent constraints each edge imposes (rank of ``M_c``).
    d : int
        Unknowns per node.

    Returns
    -------
    int
    """
    from ._rigidity_kernels import pebble_game

    ranks = np.asarray(ranks, dtype=np.int64)
    t = np.repeat(np.asarray(tail, dtype=np.int64), ranks)
    h = np.repeat(np.asarray(head, dtype=np.int64), ranks)
    if n_nodes <= 1:
        return 0
    # every component keeps d pebbles: its own translations (interpenetrating networks)
    rigid = d * len(components(n_nodes, t, h)[1])
    # the counting argument alone settles under-constrained networks
    quick = max(d * n_nodes - rigid - len(t), 0)
    _, free = pebble_game(int(n_nodes), t, h, int(d))
    return max(int(free) - rigid, quick, 0)


#: A tangential spring at most this fraction of the normal one is lost to round-off next to
#: it in ``kn nn + kt (I - nn)`` (the machine epsilon): the contact acts as a central spring.
LOST_SPRING = float(np.finfo(float).eps)


def central_floppy_lower_bound(network):
    """:func:`floppy_lower_bound` of the translations of a network with rotation where its
    tangential springs are zero or lost to round-off (``kt <= eps kn``), else 0.

    A normal spring does not feel the rotations (the contact point lies on the line of
    centres), so the translations of the central network's floppy modes, with every rotation
    at zero, are zero modes of the whole operator: the pebble game counts them without a
    factorisation (the count a failed factor would cost an eigen-solver to make).
    """
    if network.springs is None:
        return 0
    _, cn, ct = network.springs
    m = network.n_edges
    cn = np.broadcast_to(np.abs(np.asarray(cn, dtype=float)), (m,))
    ct = np.broadcast_to(np.abs(np.asarray(ct, dtype=float)), (m,))
    central = ct <= LOST_SPRING * cn
    if not central.any():
        return 0
    d = network.dim
    ranks = np.where(central, 1, d)
    return floppy_lower_bound(network.n_nodes, network.tail, network.head, ranks, d)


def network_floppy_lower_bound(network, rtol=1e-12):
    """:func:`floppy_lower_bound` of a :class:`~granbounds.network.form.Network`."""
    d = network.vectors.shape[1]
    return floppy_lower_bound(
        network.n_nodes, network.tail, network.head, edge_ranks(network.matrices, rtol), d
    )


def prune_floppy(assembly):
    """Remove, repeatedly, particles that central contacts alone cannot hold (3D rigidity).

    The pebble game is exact only in 2D.  With ``kt > 0`` every contact resists all
    relative motion and a connected network has no zero modes besides the translations; a
    particle whose contacts all have ``kt = 0`` is held by central springs only and is floppy
    when it has fewer than ``d`` of them.  Such particles are removed until none is left; any
    zero mode that remains (a larger floppy mechanism) is found numerically when the exact
    solve counts the zero eigenvalues (``FloppyNetworkError``).

    Returns
    -------
    Assembly, (k,) int array of the removed particles (indices of ``assembly``)
    """
    _, kt = assembly.contact_stiffness()
    n, d = assembly.n_particles, assembly.dim
    keep = np.ones(n, bool)
    alive = np.ones(assembly.n_contacts, bool)
    p, q = assembly.contacts.T
    while True:
        alive = keep[p] & keep[q]
        deg = np.bincount(assembly.contacts[alive].ravel(), minlength=n)
        held = np.bincount(assembly.contacts[alive & (kt > 0)].ravel(), minlength=n) > 0
        floppy = keep & ~held & (deg < d)
        if not floppy.any():
            break
        keep &= ~floppy
    removed = np.flatnonzero(~keep)
    if not len(removed):
        return assembly, removed
    if not keep.any():
        _refuse_floppy(assembly, kt, f"all {n} particles")
    sub, _ = assembly.subset(keep)
    sub, removal = sub.without_rattlers(allow_long_bonds=True)  # checked before pruning
    if (
        not removal.spanning_clusters
        and cluster_windings(n, assembly.contacts, assembly.shift)[1].any()
    ):
        # the network spanned the cell: what carried the load was floppy
        _refuse_floppy(assembly, kt, f"{len(removed)} of {n} particles")
    if removal.n_removed:
        kept = np.flatnonzero(keep)
        extra = np.concatenate([removal.rattlers, removal.cluster_particles])
        removed = np.sort(np.concatenate([removed, kept[extra]]))
    return sub, removed


def _refuse_floppy(assembly, kt, which):
    """FloppyNetworkError for a 3D network whose load path :func:`prune_floppy` removed,
    with the pebble-game count of its floppy modes (a rigorous lower bound)."""
    d = assembly.dim
    ranks = np.where(kt > 0, d, 1)
    p, q = assembly.contacts.T
    n_floppy = floppy_lower_bound(assembly.n_particles, p, q, ranks, d)
    raise FloppyNetworkError(
        f"the particle network is floppy: {which} are held by fewer than {d} central "
        f"contacts (kt = 0) and, removed one after another, leave no network that spans the "
        f"cell; it has at least {n_floppy} zero-energy (floppy) mode(s) besides the rigid "
        "translations (pebble-game count)",
        n_floppy,
        True,
    )


def check_spanning(assembly):
    """Raise TopologyError unless the contact network spans the cell in every direction."""
    _, spans = cluster_windings(assembly.n_particles, assembly.contacts, assembly.shift)
    if not spans.all():
        dirs = "both directions" if assembly.dim == 2 else "all three directions"
        raise TopologyError(
            f"the contact network does not span the periodic cell in {dirs}: its moduli vanish"
        )
