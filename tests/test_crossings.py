"""The crossing test of :mod:`granbounds.planar.faces` against a brute-force loop over images."""

from __future__ import annotations

import numpy as np
import pytest

import granbounds as gb
from granbounds.core.crossings import _first_crossing_compiled, check_no_crossings, first_crossing
from granbounds.errors import TopologyError


def _crosses(a0, a1, b0, b1):
    """Proper crossing of two segments (loop reference, exact orientation signs)."""

    def orient(p, q, r):
        return (q[0] - p[0]) * (r[1] - p[1]) - (q[1] - p[1]) * (r[0] - p[0])

    tol = 1e-9 * np.hypot(*(a1 - a0)) * np.hypot(*(b1 - b0))
    o1, o2 = orient(a0, a1, b0), orient(a0, a1, b1)
    o3, o4 = orient(b0, b1, a0), orient(b0, b1, a1)
    return ((o1 > tol and o2 < -tol) or (o1 < -tol and o2 > tol)) and (
        (o3 > tol and o4 < -tol) or (o3 < -tol and o4 > tol)
    )


def brute_first_crossing(start, l, box, images=3):
    """Smallest crossing pair over every pair of segments and every nearby image."""
    start = np.mod(start, box)  # the same segments, moved into the cell
    m = len(l)
    for i in range(m):
        for j in range(i + 1, m):
            for kx in range(-images, images + 1):
                for ky in range(-images, images + 1):
                    shift = np.array([kx, ky]) * box
                    b0 = start[j] + shift
                    if _crosses(start[i], start[i] + l[i], b0, b0 + l[j]):
                        return i, j
    return None


@pytest.mark.parametrize("seed", range(40))
def test_numpy_crossing_test_matches_brute_force(seed):
    rng = np.random.default_rng(seed)
    box = rng.uniform(2.0, 12.0, size=2)
    m = int(rng.integers(2, 25))
    start = rng.uniform(-3.0, 15.0, size=(m, 2))  # any image, not only inside the cell
    angle = rng.uniform(0, 2 * np.pi, m)
    length = rng.uniform(0.2, 1.2, m) * box.min() * rng.uniform(0.2, 1.0)
    l = np.stack([np.cos(angle), np.sin(angle)], axis=1) * length[:, None]
    expected = brute_first_crossing(start, l, box)
    assert first_crossing(start, l, box) == expected
    compiled = _first_crossing_compiled(start, l, box)
    assert (compiled is None) == (expected is None)


def test_touching_and_collinear_segments_do_not_cross():
    box = np.array([10.0, 10.0])
    start = np.array([[1.0, 1.0], [1.0, 1.0], [3.0, 1.0], [2.0, 1.0]])
    l = np.array([[2.0, 0.0], [0.0, 2.0], [-1.0, 2.0], [0.5, 0.0]])  # shared ends, overlap
    assert brute_first_crossing(start, l, box) is None
    assert first_crossing(start, l, box) is None


def test_crossing_across_the_cell_boundary_is_found():
    box = np.array([6.0, 6.0])
    # an X drawn across the corner of the cell: the second segment is given in another image
    start = np.array([[5.5, 5.5], [6.5 - 6.0, 5.5 - 6.0 + 6.0]])
    l = np.array([[1.0, 1.0], [-1.0, 1.0]])
    assert brute_first_crossing(start, l, box) == (0, 1)
    assert first_crossing(start, l, box) == (0, 1)


def test_generated_packing_has_no_crossings_and_a_moved_contact_is_named():
    a = gb.random_network(400, 4.5, seed=2)
    check_no_crossings(a)  # planar by construction
    assert first_crossing(a.x[a.contacts[:, 0]], a.branch_vectors, a.box) is None
    # the diagonals of a quadrilateral formed by two triangles: replace one by the other
    x = np.array([[0.0, 0.0], [2.0, 0.0], [2.0, 2.0], [0.0, 2.0], [5.0, 5.0]])
    contacts = np.array([[0, 1], [1, 2], [2, 3], [3, 0], [0, 2], [1, 3]])
    b = gb.Assembly(
        box=[10.0, 10.0], x=x, r=np.ones(5), contacts=contacts, shift=np.zeros((6, 2), int)
    )
    with pytest.raises(TopologyError, match=r"contacts 4 \[0, 2\] and 5 \[1, 3\] cross"):
        check_no_crossings(b)
