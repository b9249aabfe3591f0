"""Checks of the arrays of an assembly, done once when it is made.

Every check names the array, the expected and the actual shape or value, and raises
:class:`~granbounds.errors.AssemblyError`.  The geometric ones work in any cell, rectangular or
sheared (:mod:`granbounds.core.cell`).
"""

from __future__ import annotations

import numpy as np

from ..errors import AssemblyError
from .cell import branch_vectors, cell_lengths, fractional, wrap

#: Dimensions an assembly may have (length of ``box``).
DIMENSIONS = (2, 3)


def describe_array(a):
    return f"shape {a.shape} and dtype {a.dtype}"


def shape_text(shape, free):
    dims = (
        ["N" if s is None else str(s) for s in shape]
        if free == "N"
        else ["M" if s is None else str(s) for s in shape]
    )
    return "(" + ", ".join(dims) + ("," if len(dims) == 1 else "") + ")"


def float_array(name, value, shape, free="N", why=""):
    """``value`` as a finite float64 array of ``shape`` (None matches any length)."""
    a = np.asarray(value)
    if a.dtype == object or a.dtype.kind not in "iuf":
        raise AssemblyError(f"array '{name}' must be real numbers, got {describe_array(a)}")
    if a.ndim != len(shape) or any(
        s is not None and s != t for s, t in zip(shape, a.shape, strict=True)
    ):
        want = shape_text(shape, free)
        raise AssemblyError(f"array '{name}' must have shape {want}{why}, got shape {a.shape}")
    a = np.array(a, dtype=np.float64, order="C")
    bad = ~np.isfinite(a)
    if bad.any():
        idx = tuple(int(i) for i in np.argwhere(bad)[0])
        raise AssemblyError(f"array '{name}' has a non-finite value {a[idx]} at index {idx}")
    return a


def int_array(name, value, shape, why=""):
    a = np.asarray(value)
    if a.dtype.kind not in "iu":
        raise AssemblyError(f"array '{name}' must be integers, got {describe_array(a)}")
    if a.ndim != len(shape) or any(
        s is not None and s != t for s, t in zip(shape, a.shape, strict=True)
    ):
        want = shape_text(shape, "M")
        raise AssemblyError(f"array '{name}' must have shape {want}{why}, got shape {a.shape}")
    if a.dtype.kind == "u" and a.dtype.itemsize >= 8 and a.size:
        big = a > np.iinfo(np.int64).max
        if big.any():
            idx = tuple(int(i) for i in np.argwhere(big)[0])
            raise AssemblyError(
                f"array '{name}' has {a[idx]} at index {idx}, out of the range of a signed "
                "64-bit integer (a negative number stored as unsigned?)"
            )
    return np.array(a, dtype=np.int64, order="C")


def stiffness_array(name, value, n_contacts, allow_zero):
    a = np.asarray(value)
    if a.ndim == 0:
        a = float_array(name, a, ())
    else:
        a = float_array(name, a, (n_contacts,))
    bad = (a < 0) | (a == 0) if not allow_zero else a < 0
    with np.errstate(divide="ignore", over="ignore"):
        tiny = (a > 0) & ~np.isfinite(1.0 / np.where(a > 0, a, 1.0))
    if tiny.any():
        i = int(np.argmax(tiny)) if a.ndim else 0
        where = f" at contact {i}" if a.ndim else ""
        raise AssemblyError(
            f"'{name}' = {a.ravel()[i]:g}{where} is too small: its compliance 1/{name} "
            "overflows (use 0 for no stiffness)"
        )
    if bad.any():
        rule = ">= 0" if allow_zero else "> 0"
        if a.ndim == 0:
            raise AssemblyError(f"'{name}' must be {rule}, got {float(a)}")
        i = int(np.argmax(bad))
        raise AssemblyError(f"'{name}' must be {rule}, got {a[i]} at contact {i}")
    return a


#: a centre further than this many cell lengths from the origin has lost its place in the
#: cell to round-off (to worse than 2^30 * 2^-52 = 2.4e-7 of the cell) and is refused
MAX_CELLS_AWAY = 2**30
#: relative round-off allowed on the bond rule ``|l_k| <= L_k``
BOND_TOLERANCE = 1e-9
AXES = "xyz"


def into_cell(x, box, contacts, shift):
    """Positions wrapped into the cell, shifts corrected, every bond at most one cell long.

    Wrapping first makes every later geometric test work on coordinates of the size of the
    cell (a network translated by whole cells is the same assembly).  A bond joins
    neighbouring particles, so its branch vector spans at most one cell length along each
    axis, ``|l_k| <= L_k``: the rule is scale-free, accepts a particle bonded to its own
    nearest image, and refuses a shift that sends a contact across many cells (which would
    otherwise cost memory and time in proportion to the cells it crosses).

    Parameters
    ----------
    x : (N, d) array
    box : (d,) or (d, d) array
    contacts, shift : (M, 2), (M, d) int arrays

    Returns
    -------
    x : (N, d) array in the cell (fractional coordinates in ``[0, 1)``)
    shift : (M, d) int array, the same branch vectors
    """
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
        cells = np.abs(fractional(x, box))
    far = ~(cells <= MAX_CELLS_AWAY)
    if far.any():
        i, k = (int(v) for v in np.argwhere(far)[0])
        raise AssemblyError(
            f"particle {i} at {x[i].tolist()} lies {cells[i, k]:.3g} cell lengths from the "
            f"origin along {AXES[k]}: its place in the cell is lost to round-off (more than "
            f"2^30 cells away)"
        )
    x, image = wrap(x, box)
    moved, span = bond_spans(x, image, box, contacts, shift)
    long = ~(span <= 1.0 + BOND_TOLERANCE)
    if long.any():
        c, k = (int(v) for v in np.argwhere(long)[0])
        raise AssemblyError(
            f"contact {c} {contacts[c].tolist()} {long_bond_text(shift[c], span[c, k], k)}"
        )
    return x, moved


def bond_spans(x, image, box, contacts, shift):
    """Shifts corrected for wrapped positions, and how many cell lengths each bond spans.

    Parameters
    ----------
    x : (N, d) array
        Positions in the cell.
    image : (N, d) int array
        Whole cells removed from each position by :func:`~granbounds.core.cell.wrap`.
    box : (d,) or (d, d) array
    contacts, shift : (M, 2), (M, d) int arrays
        Shifts as given (for the unwrapped positions).

    Returns
    -------
    shift : (M, d) int array
        ``shift + image[q] - image[p]`` (the same branch vectors).
    span : (M, d) array
        ``|H^-1 l|``, the branch vector in cell vectors (``|l_k| / L_k`` in a rectangular
        cell); a bond spans at most one cell along each (``<= 1``).
    """
    p, q = contacts[:, 0], contacts[:, 1]
    moved = image[q] - image[p]
    with np.errstate(over="ignore", invalid="ignore"):
        l = branch_vectors(x, box, contacts, shift.astype(float) + moved)
        span = np.abs(fractional(l, box))
    # a clipped shift is still far longer than a cell (refused all the same): the integer
    # correction for the wrapping cannot overflow
    limit = 4 * MAX_CELLS_AWAY
    return np.clip(shift, -limit, limit) + moved, span


def long_bond_text(shift, span, k):
    """Why a bond of ``shift`` spanning ``span`` cell lengths along axis ``k`` is refused."""
    return (
        f"with shift {np.asarray(shift).tolist()} spans {span:.3g} cell lengths along "
        f"{AXES[k]}: a bond joins neighbouring particles, at most one cell length apart "
        "(|l_k| <= L_k)"
    )


def vector_lengths(v):
    """(M,) Euclidean lengths of the rows of ``v`` (M, d)."""
    if v.shape[1] == 2:
        return np.hypot(v[:, 0], v[:, 1])
    return np.sqrt(np.einsum("ij,ij->i", v, v))


def cell_array(name, value):
    """``(box, d)``: side lengths (d,) > 0, or a right-handed (d, d) cell matrix that is not
    degenerate (a diagonal one becomes its diagonal), validated."""
    box = np.asarray(value)
    if box.ndim == 2 and box.shape[0] in DIMENSIONS:
        dim = box.shape[0]
        box = float_array(name, box, (dim, dim), why=" (a matrix of cell vectors)")
        lengths = cell_lengths(box)
        if not (lengths > 0).all():
            raise AssemblyError(f"array '{name}' has a zero cell vector")
        det = float(np.linalg.det(box / lengths))  # of the unit cell vectors
        if not det > 1e-9:
            what = "left-handed" if det < -1e-9 else "degenerate"
            raise AssemblyError(
                f"array '{name}' must hold right-handed cell vectors (columns, det > 0), "
                f"got a {what} cell (det of the unit vectors {det:.3g})"
            )
        if (box - np.diag(np.diag(box))).any():
            return box, dim
        box = np.diag(box).copy()
    else:
        dim = box.shape[0] if box.ndim == 1 and box.shape[0] in DIMENSIONS else 2
        box = float_array(name, box, (dim,), why=" (2D) or (3,) (3D)" if dim == 2 else "")
    if (box <= 0).any():
        raise AssemblyError(f"array '{name}' must be > 0, got {box.tolist()}")
    return box, dim


def check_duplicates(contacts, shift):
    """Raise if a contact appears twice, also as ``(q, p, -shift)``."""
    if len(contacts) < 2:
        return
    p, q = contacts[:, 0].copy(), contacts[:, 1].copy()
    s = shift.copy()
    # canonical orientation: p < q, or p == q with the shift lexicographically positive
    nonzero = s != 0
    first = np.argmax(nonzero, axis=1)
    lead = np.where(nonzero.any(axis=1), s[np.arange(len(s)), first], 0)
    flip = (p > q) | ((p == q) & (lead < 0))
    p[flip], q[flip] = q[flip], p[flip]
    s[flip] = -s[flip]
    keys = np.column_stack([p, q, s])
    order = np.lexsort(keys.T[::-1])
    sk = keys[order]
    same = (sk[1:] == sk[:-1]).all(axis=1)
    if same.any():
        i = int(np.argmax(same))
        a, b = sorted((int(order[i]), int(order[i + 1])))
        raise AssemblyError(
            f"contacts {a} and {b} are the same bond (particles {contacts[a].tolist()}, "
            f"shift {shift[a].tolist()} and {shift[b].tolist()})"
        )
