"""Numba kernels of the jamming protocol, disks and spheres: cell lists, harmonic forces, FIRE.

One implementation for d = 2 (:mod:`granbounds.planar.packing`) and d = 3
(:mod:`granbounds.spatial.packing3d`).  The dimension enters the compiled kernels as the
length of the tuple ``axes`` (``AXES[d]``), a compile-time constant: numba compiles one
specialisation per dimension, with the per-axis loops unrolled and the third axis compiled
out in 2D (a run-time ``d`` made the force loop about twice as slow).

Everything here is serial and deterministic: the cell lists are counting sorts and every sum
runs in a fixed order, so the same input gives the same bits.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

__all__ = [
    "AXES",
    "CONVERGED",
    "LAW_HARMONIC",
    "LAW_HERTZ",
    "LAW_UNIT",
    "MAX_STEPS",
    "REBUILD",
    "cell_order",
    "fire",
    "neighbour_list",
]

# status codes of fire()
CONVERGED = 0
REBUILD = 1
MAX_STEPS = 2

#: The ``axes`` argument of the kernels for each dimension (its length is the dimension).
AXES = {2: (0, 1), 3: (0, 1, 2)}

#: Contact laws of the force kernel (``law`` argument, with a stiffness ``c``):
#: ``f = delta`` (unit stiffness: the generators' packings, whose bits the kernel keeps),
#: ``f = c delta / sigma^2`` (harmonic soft spheres, ``c = eps``, ``sigma = r_i + r_j``) and
#: ``f = 4/3 c sqrt(R*) delta^(3/2)`` (Hertz, ``c = E*``, ``R* = r_i r_j / sigma``).
LAW_UNIT = 0
LAW_HARMONIC = 1
LAW_HERTZ = 2

#: Volume of the unit ball, for the expected size of a neighbour list.
_UNIT_BALL = {2: np.pi, 3: 4.0 / 3.0 * np.pi}


#: Options of the kernels, with an eye on the first run's compile time (empty numba cache):
#: nothing calls them through a C function pointer (no cfunc wrapper to compile), and the
#: pair test of the all-pairs search is inlined in numba's IR, not compiled on its own.  The
#: kernels allocate nothing, call no ``min``/``max``/``int``/``**`` (each an overload numba
#: compiles on first use) and the cell-list search has its pair test written out (an inlined
#: helper keeps the 3D branches in 2D, numba's dead-branch pruning runs before inlining).
_KERNEL = {"cache": True, "no_cfunc_wrapper": True}
_INLINE = {**_KERNEL, "inline": "always"}


@nb.njit(**_INLINE)
def _pair(x, box, rad, skin, i, j, sx, sy, sz, fill, k, nbr, off, axes):
    """Test the pair (i, image ``s`` of j); store it at ``k`` when filling.  Returns 0 or 1.

    ``sz`` is ignored in 2D.
    """
    dim = len(axes)
    ox = sx * box[0]
    oy = sy * box[1]
    dx = x[j, 0] + ox - x[i, 0]
    dy = x[j, 1] + oy - x[i, 1]
    d2 = dx * dx + dy * dy
    oz = 0.0
    if dim == 3:
        oz = sz * box[2]
        dz = x[j, 2] + oz - x[i, 2]
        d2 += dz * dz
    cut = rad[i] + rad[j] + skin
    if d2 < cut * cut:
        if fill:
            nbr[k] = j
            off[k, 0] = ox
            off[k, 1] = oy
            if dim == 3:
                off[k, 2] = oz
        return 1
    return 0


@nb.njit(**_KERNEL)
def _fill_all(x, box, rad, skin, start, nbr, off, axes):
    """Every pair and every one of the ``3^d`` nearest images (cells too small for a list).

    Fills ``nbr``/``off`` up to their capacity; returns the number of pairs found.
    """
    dim = len(axes)
    n = x.shape[0]
    cap = nbr.shape[0]
    # the z shifts: none in 2D
    z_images = 1 if dim == 3 else 0
    k = 0
    for i in range(n):
        start[i] = k
        for j in range(i, n):
            for sx in range(-1, 2):
                for sy in range(-1, 2):
                    for sz in range(-z_images, z_images + 1):
                        if j == i and (sx + 1) * 9 + (sy + 1) * 3 + sz + 1 <= 13:
                            continue  # each self-image pair once (positive shift)
                        k += _pair(x, box, rad, skin, i, j, sx, sy, sz, k < cap, k, nbr, off, axes)
    start[n] = k
    return k


@nb.njit(**_KERNEL)
def _fill_cells(
    x, box, rad, skin, cell_size, r_max, nc, cell, members, head, fillpos, start, nbr, off, axes
):
    """One pass over the cell list (``nc`` cells a side), filling ``nbr``/``off`` up to their
    capacity.

    ``cell``, ``members`` ``(N,)``, ``head`` ``(n_cells + 1,)`` (zero) and ``fillpos``
    ``(n_cells,)`` are work arrays.  Returns the number of pairs found (more than the
    capacity: nothing valid, call again).
    """
    dim = len(axes)
    n = x.shape[0]
    cap = nbr.shape[0]
    ncx = nc[0]
    ncy = nc[1]
    ncz = nc[2]
    z_images = 1 if dim == 3 else 0
    n_cells = ncx * ncy * ncz
    for i in range(n):
        cx = np.int64(x[i, 0] / box[0] * ncx)
        if cx > ncx - 1:
            cx = ncx - 1
        cy = np.int64(x[i, 1] / box[1] * ncy)
        if cy > ncy - 1:
            cy = ncy - 1
        cz = 0
        if dim == 3:
            cz = np.int64(x[i, 2] / box[2] * ncz)
            if cz > ncz - 1:
                cz = ncz - 1
        cell[i] = (cx * ncy + cy) * ncz + cz
    # counting sort by cell
    for i in range(n):
        head[cell[i] + 1] += 1
    for c in range(n_cells):
        head[c + 1] += head[c]
        fillpos[c] = head[c]
    for i in range(n):
        members[fillpos[cell[i]]] = i
        fillpos[cell[i]] += 1
    k = 0
    for i in range(n):
        start[i] = k
        cz = cell[i] % ncz
        cy = (cell[i] // ncz) % ncy
        cx = cell[i] // (ncz * ncy)
        # cells within this particle's own reach r_i + r_max + skin (a ceiling, q > 0)
        q = (rad[i] + r_max + skin) / cell_size
        ri = np.int64(q)
        if ri < q:
            ri += 1
        rz = ri * z_images
        for ddx in range(-ri, ri + 1):
            # the cell wrapped into [0, nc) and its image shift, on each axis
            gx = cx + ddx
            sx = 0
            if gx < 0:
                gx += ncx
                sx = -1
            elif gx >= ncx:
                gx -= ncx
                sx = 1
            ox = sx * box[0]
            for ddy in range(-ri, ri + 1):
                gy = cy + ddy
                sy = 0
                if gy < 0:
                    gy += ncy
                    sy = -1
                elif gy >= ncy:
                    gy -= ncy
                    sy = 1
                oy = sy * box[1]
                for ddz in range(-rz, rz + 1):
                    gz = cz + ddz
                    sz = 0
                    if gz < 0:
                        gz += ncz
                        sz = -1
                    elif gz >= ncz:
                        gz -= ncz
                        sz = 1
                    oz = 0.0
                    if dim == 3:
                        oz = sz * box[2]
                    c = (gx * ncy + gy) * ncz + gz
                    for t in range(head[c], head[c + 1]):
                        j = members[t]
                        if j < i or (j == i and sx == 0 and sy == 0 and sz == 0):
                            continue
                        dx = x[j, 0] + ox - x[i, 0]
                        dy = x[j, 1] + oy - x[i, 1]
                        d2 = dx * dx + dy * dy
                        if dim == 3:
                            dz = x[j, 2] + oz - x[i, 2]
                            d2 += dz * dz
                        cut = rad[i] + rad[j] + skin
                        if d2 < cut * cut:
                            if k < cap:
                                nbr[k] = j
                                off[k, 0] = ox
                                off[k, 1] = oy
                                if dim == 3:
                                    off[k, 2] = oz
                            k += 1
    start[n] = k
    return k


def neighbour_list(x, box, rad, skin, cells_per_cutoff=1, capacity=None):
    """Half Verlet list (pairs ``i <= j``, every image) of the disks or spheres ``x``.

    A pair is listed when ``|x_j + s box - x_i| < r_i + r_j + skin``; the cut-off
    ``2 max(r) + skin`` must be below the smallest cell side (``3^d`` nearest images).  The
    cell-list cells are ``1 / cells_per_cutoff`` of the cut-off wide and each particle
    searches the cells within its own reach ``r_i + max(r) + skin`` (with half-width cells
    about half the volume of cut-off-wide ones in a polydisperse packing); each pair is found
    once with ``i < j``.  In cells too small for that, every pair and image is tested, a
    particle near its own image listed once (``i == j``, lexicographically positive shift).

    Parameters
    ----------
    x : (N, d) float array
        Centres, wrapped into the cell.
    box : (d,) float array
    rad : (N,) float array
    skin : float
    cells_per_cutoff : int
        1 or 2: the cell-list cells are the cut-off or half of it wide (the order of the
        list, hence the bits of the forces summed over it, depends on it).
    capacity : int, optional
        Expected number of pairs (one pass when enough; a second one otherwise).

    Returns
    -------
    start : (N+1,) int array
        Neighbours of ``i`` are ``nbr[start[i]:start[i+1]]``.
    nbr : (K,) int array
    off : (K, d) float array
        Image offset ``shift * box`` of each neighbour.
    """
    n, dim = x.shape
    cell_size = (2.0 * float(rad.max()) + skin) / cells_per_cutoff
    if capacity is None:
        # particles of mean radius at the density of the cell, within the mean cut-off
        rm = float(rad.mean())
        density = n / float(np.prod(box))
        capacity = int(0.7 * n * density * _UNIT_BALL[dim] * (2 * rm + skin) ** dim)
    capacity = max(int(capacity), 16)
    # the cells and their work arrays here: less for numba to compile in the kernels
    r_max = float(rad.max())
    nc = np.ones(3, np.int64)
    for a in range(dim):
        nc[a] = max(int(float(box[a]) // cell_size), 1)
    reach = int(np.ceil((2.0 * r_max + skin) / cell_size))
    small = bool(np.any(nc[:dim] <= 2 * reach))
    n_cells = int(np.prod(nc))
    start = np.zeros(n + 1, np.int64)
    if not small:
        cell = np.empty(n, np.int64)
        members = np.empty(n, np.int64)
        fillpos = np.empty(n_cells, np.int64)
    while True:
        nbr = np.empty(capacity, np.int64)
        off = np.empty((capacity, dim))
        if small:
            k = _fill_all(x, box, rad, skin, start, nbr, off, AXES[dim])
        else:
            head = np.zeros(n_cells + 1, np.int64)
            k = _fill_cells(
                x, box, rad, skin, cell_size, r_max, nc, cell, members, head, fillpos, start,
                nbr, off, AXES[dim],
            )  # fmt: skip
        if k <= capacity:
            return start, nbr[:k], off[:k]
        capacity = k


def cell_order(x, box, cell_size):
    """Particle order sorted by cell (stable), for memory locality.

    The cells are numbered in snake order (each axis reversed in every other row), so
    consecutive cells are adjacent.  In NumPy (a stable sort by cell is the counting sort's
    order): one kernel fewer for numba to compile on the first run.
    """
    nc = np.maximum((box // cell_size).astype(np.int64), 1)
    c = np.minimum((x / box * nc).astype(np.int64), nc - 1)
    cell = c[:, 0]
    for a in range(1, x.shape[1]):
        cell = cell * nc[a] + np.where(cell % 2 == 0, c[:, a], nc[a] - 1 - c[:, a])
    return np.argsort(cell, kind="stable")


@nb.njit(**_KERNEL)
def _forces(x, rad, start, nbr, off, force, n_touch, axes, law=LAW_UNIT, c=1.0):
    """Repulsion ``f(delta)`` of overlapping particles (half list) under the contact ``law``.

    ``law`` is :data:`LAW_UNIT` (``f = delta``), :data:`LAW_HARMONIC` or :data:`LAW_HERTZ`
    with stiffness ``c``.  The components are scalars, the third compiled out in 2D (as fast
    as a kernel written for one dimension).  ``g = f l / |l|`` is evaluated as
    ``(f l) / |l|`` in 2D and ``(f / |l|) l`` in 3D, the orders of the kernels that generated
    the published packings, so with ``f = delta`` the bits are theirs.

    Returns the energy, the virial ``sum f |l|``, the number of touching pairs and the sum
    of their forces.
    """
    # the energy is e f delta: 1/2 for the linear laws, 2/5 for Hertz (U ~ delta^(5/2))
    e_coef = 0.4 if law == LAW_HERTZ else 0.5
    c43 = 4.0 / 3.0 * c
    dim = len(axes)
    n = x.shape[0]
    for i in range(n):
        for a in range(dim):
            force[i, a] = 0.0
        n_touch[i] = 0
    e = 0.0
    w = 0.0
    touch = 0
    fs = 0.0
    for i in range(n):
        xi = x[i, 0]
        yi = x[i, 1]
        zi = x[i, 2] if dim == 3 else 0.0
        ri = rad[i]
        fx = 0.0
        fy = 0.0
        fz = 0.0
        for k in range(start[i], start[i + 1]):
            j = nbr[k]
            dx = x[j, 0] + off[k, 0] - xi
            dy = x[j, 1] + off[k, 1] - yi
            d2 = dx * dx + dy * dy
            dz = 0.0
            if dim == 3:
                dz = x[j, 2] + off[k, 2] - zi
                d2 += dz * dz
            s = ri + rad[j]
            if d2 < s * s and d2 > 0.0:
                d = math.sqrt(d2)
                delta = s - d
                f = delta
                if law == LAW_HARMONIC:
                    f = c * delta / (s * s)
                elif law == LAW_HERTZ:
                    f = c43 * math.sqrt(ri * rad[j] / s * delta) * delta
                if dim == 3:
                    g = f / d
                    gx = g * dx
                    gy = g * dy
                    gz = g * dz
                    fz -= gz
                    force[j, 2] += gz
                else:
                    gx = f * dx / d
                    gy = f * dy / d
                fx -= gx
                fy -= gy
                force[j, 0] += gx
                force[j, 1] += gy
                n_touch[i] += 1
                n_touch[j] += 1
                e += e_coef * f * delta
                w += f * d
                touch += 1
                fs += f
        force[i, 0] += fx
        force[i, 1] += fy
        if dim == 3:
            force[i, 2] += fz
    return e, w, touch, fs


def fire(
    x, v, rad, start, nbr, off, x_ref, skin, ftol, max_steps, fabs, state, out, rms_fraction, axes,
    law=LAW_UNIT, c=1.0,
):  # fmt: skip
    """FIRE 2.0 minimisation of the contact energy (Guenole et al. 2020, semi-implicit Euler).

    Parameters
    ----------
    x, v : (N, d) arrays, updated in place (unit masses).
    state : (6,) float array, updated in place: dt, alpha, n_positive, n_negative, dt_max,
        total steps.
    out : (6,) float array: energy, virial ``sum_pairs f |l|``, max |F|, mean contact force,
        number of touching pairs, root mean square |F|.
    rms_fraction : float
        FIRE also stops when the rms residual is this fraction of the max-residual threshold.
    axes : tuple
        ``AXES[d]``: the dimension, as a compile-time constant.
    law, c : int, float
        The contact law and its stiffness (:func:`_forces`); default ``f = delta``.

    Returns
    -------
    status : CONVERGED (with ``t = max(ftol * mean contact force, fabs)``: max |F| over the
        particles with >= d + 1 contacts <= t, or rms |F| <= rms_fraction * t, or no overlap
        left), REBUILD (a particle moved more than skin / 2 since the list was built) or
        MAX_STEPS.
    """
    n, dim = x.shape
    force = np.empty((n, dim))
    n_touch = np.empty(n, np.int64)
    return _fire(
        x, v, rad, start, nbr, off, x_ref, skin, ftol, max_steps, fabs, state, out,
        rms_fraction, force, n_touch, axes, law, c,
    )  # fmt: skip


@nb.njit(**_KERNEL)
def _fire(
    x, v, rad, start, nbr, off, x_ref, skin, ftol, max_steps, fabs, state, out, rms_fraction,
    force, n_touch, axes, law, c,
):  # fmt: skip
    """:func:`fire`, with the work arrays ``force`` ``(N, d)`` and ``n_touch`` ``(N,)``."""
    dim = len(axes)
    # frictionless force balance needs d + 1 contacts: the force tolerance is asked of the
    # load-bearing particles only, not of the rattlers, which are removed afterwards
    min_loaded = dim + 1
    n = x.shape[0]
    dt, alpha, n_pos, n_neg, dt_max = state[0], state[1], state[2], state[3], state[4]
    dt_min = 0.02 * dt_max / 10.0
    alpha0 = 0.25
    n_delay = 20
    limit2 = (0.5 * skin) * (0.5 * skin)
    status = MAX_STEPS
    for step in range(max_steps + 1):
        e_tot, w_tot, touch, f_tot = _forces(x, rad, start, nbr, off, force, n_touch, axes, law, c)
        fmax2 = 0.0
        disp2 = 0.0
        power = 0.0
        fnorm2 = 0.0
        for i in range(n):
            f2 = 0.0
            d2 = 0.0
            p = 0.0
            for a in range(dim):
                f2 += force[i, a] * force[i, a]
                da = x[i, a] - x_ref[i, a]
                d2 += da * da
                p += force[i, a] * v[i, a]
            fnorm2 += f2
            if f2 > fmax2 and n_touch[i] >= min_loaded:
                fmax2 = f2
            if d2 > disp2:
                disp2 = d2
            power += p
        out[0] = e_tot
        out[1] = w_tot
        out[2] = math.sqrt(fmax2)
        out[3] = f_tot / touch if touch > 0 else 0.0
        out[4] = touch
        out[5] = math.sqrt(fnorm2 / n)
        threshold = ftol * out[3]
        if fabs > threshold:  # max(), without compiling an overload of it
            threshold = fabs
        # the largest residual grows with N (an extreme value), the rms does not: either
        # test passes, so large packings are held to the rms one
        if touch == 0 or out[2] <= threshold or out[5] <= rms_fraction * threshold:
            status = CONVERGED
            break
        if step == max_steps:
            break
        if disp2 > limit2:
            status = REBUILD
            break
        if power > 0.0:
            n_pos += 1
            n_neg = 0
            if n_pos > n_delay:
                dt = dt * 1.1
                if dt_max < dt:
                    dt = dt_max
                alpha *= 0.99
        else:
            n_pos = 0
            n_neg += 1
            if state[5] > n_delay:
                dt = dt * 0.5
                if dt_min > dt:
                    dt = dt_min
                alpha = alpha0
            for i in range(n):
                for a in range(dim):
                    x[i, a] -= 0.5 * dt * v[i, a]
                    v[i, a] = 0.0
        # semi-implicit Euler, then the FIRE mixing of velocity and force directions
        for i in range(n):
            for a in range(dim):
                v[i, a] += dt * force[i, a]
        vnorm2 = 0.0
        for i in range(n):
            v2 = 0.0
            for a in range(dim):
                v2 += v[i, a] * v[i, a]
            vnorm2 += v2
        mix = alpha * math.sqrt(vnorm2 / fnorm2) if fnorm2 > 0 else 0.0
        for i in range(n):
            for a in range(dim):
                v[i, a] = (1.0 - alpha) * v[i, a] + mix * force[i, a]
                x[i, a] += dt * v[i, a]
        state[5] += 1
    state[0], state[1], state[2], state[3] = dt, alpha, n_pos, n_neg
    return status
