"""Compiled kernel of the equilibrium projection: subtree sums on a spanning tree."""

import numba as nb


@nb.njit(cache=True, nogil=True)
def subtree_sums(order, parent, s):
    """Add every node's row of ``s`` (k, n, d) into its parent's, deepest nodes first.

    ``order`` lists the nodes root first, every parent before its children (breadth-first),
    so walking it backwards finishes each subtree before its root is passed up.
    """
    k, _, d = s.shape
    for j in range(len(order) - 1, 0, -1):
        node = order[j]
        p = parent[node]
        for i in range(k):
            for a in range(d):
                s[i, p, a] += s[i, node, a]
