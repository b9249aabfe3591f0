"""numba kernel of the (k, k) pebble game (imported lazily: numba is slow to import)."""

from __future__ import annotations

import numba as nb
import numpy as np


@nb.njit(cache=True)
def _free(slot_to, x):
    f = 0
    for j in range(slot_to.shape[1]):
        if slot_to[x, j] < 0:
            f += 1
    return f


@nb.njit(cache=True)
def _first_free(slot_to, x):
    for j in range(slot_to.shape[1]):
        if slot_to[x, j] < 0:
            return j
    return -1


@nb.njit(cache=True)
def _search(start, u, v, slot_to, slot_edge, stamp, mark, parent, parent_slot, stack):
    """Depth-first search along directed edges for a free pebble off ``u`` and ``v``.

    Vertex ``x`` has ``k`` pebble slots; a slot covering an edge points from ``x`` to the
    edge's other end (``slot_to``), a free slot holds -1.  Returns the vertex where a free
    pebble was found (the path to it is in ``parent``), or -1.
    """
    mark[u] = stamp
    mark[v] = stamp
    top = 0
    stack[top] = start
    top += 1
    while top > 0:
        top -= 1
        x = stack[top]
        for j in range(slot_to.shape[1]):
            y = slot_to[x, j]
            if y < 0 or mark[y] == stamp:
                continue
            mark[y] = stamp
            parent[y] = x
            parent_slot[y] = j
            if _free(slot_to, y) > 0:
                return y
            stack[top] = y
            top += 1
    return -1


@nb.njit(cache=True)
def _move_pebble(found, start, slot_to, slot_edge, parent, parent_slot):
    """Reverse the path ``start -> ... -> found``, bringing a free pebble to ``start``."""
    y = found
    while y != start:
        x = parent[y]
        k = parent_slot[y]
        # the free slot of y now covers edge (x, y) directed y -> x; x's slot comes free
        j = _first_free(slot_to, y)
        slot_to[y, j] = x
        slot_edge[y, j] = slot_edge[x, k]
        slot_to[x, k] = -1
        slot_edge[x, k] = -1
        y = x


@nb.njit(cache=True)
def pebble_game(n, tail, head, k):
    """Independent edges of the (k, k) sparsity matroid, by the pebble game.

    Each vertex starts with ``k`` pebbles; an edge is accepted when ``k + 1`` pebbles can
    be gathered on its two ends (so no subgraph ends up with more than ``k V' - k`` edges),
    and then covered by one of them.  Loops (a bond to the particle's own image) never are.

    Returns
    -------
    accepted : (M,) bool
    free : int
        Pebbles left: ``k n - (number accepted)``.
    """
    m = len(tail)
    slot_to = -np.ones((n, k), dtype=np.int64)
    slot_edge = -np.ones((n, k), dtype=np.int64)
    mark = np.zeros(n, dtype=np.int64)
    parent = np.zeros(n, dtype=np.int64)
    parent_slot = np.zeros(n, dtype=np.int64)
    stack = np.zeros(n, dtype=np.int64)
    accepted = np.zeros(m, dtype=np.bool_)
    stamp = 0
    for c in range(m):
        u = tail[c]
        v = head[c]
        if u == v:
            continue
        while True:
            fu = _free(slot_to, u)
            fv = _free(slot_to, v)
            if fu + fv > k:
                break
            stamp += 1
            start = u if fu < k else v
            found = _search(
                start, u, v, slot_to, slot_edge, stamp, mark, parent, parent_slot, stack
            )
            if found < 0:
                other = v if start == u else u
                f_other = fv if start == u else fu
                if f_other < k:
                    stamp += 1
                    found = _search(
                        other, u, v, slot_to, slot_edge, stamp, mark, parent, parent_slot, stack
                    )
                    if found >= 0:
                        _move_pebble(found, other, slot_to, slot_edge, parent, parent_slot)
                        continue
                break
            _move_pebble(found, start, slot_to, slot_edge, parent, parent_slot)
        fu = _free(slot_to, u)
        fv = _free(slot_to, v)
        if fu + fv <= k:
            continue
        x, y = (u, v) if fu > 0 else (v, u)
        j = _first_free(slot_to, x)
        slot_to[x, j] = y
        slot_edge[x, j] = c
        accepted[c] = True
    free = 0
    for x in range(n):
        free += _free(slot_to, x)
    return accepted, free
