"""Numba kernels of the 3D packing generator: cell lists, harmonic sphere forces, FIRE.

The 3D counterparts of :mod:`._packing_kernels` (same signatures, so the jamming protocol of
:mod:`.packing` drives either).  Everything is serial and deterministic: the cell lists are
counting sorts and every sum runs in a fixed order, so the same input gives the same bits.
"""

from __future__ import annotations

import numba as nb
import numpy as np

from ..planar._packing_kernels import CONVERGED, MAX_STEPS, REBUILD

#: FIRE also stops when the rms residual is this fraction of the max-residual threshold
#: (0.1 in 2D: the slow modes of 3D packings near jamming make the last halving of the rms
#: residual cost as much as the whole decompression).
RMS_FRACTION = 0.2

__all__ = [
    "CONVERGED",
    "MAX_STEPS",
    "REBUILD",
    "RMS_FRACTION",
    "cell_order",
    "fire",
    "greedy_unbond",
    "neighbour_list",
]

#: A sphere needs d + 1 = 4 contacts for frictionless force balance: the force tolerance is
#: asked of those particles only (the rest are rattlers, removed afterwards).
MIN_LOADED = 4


@nb.njit(cache=True)
def _n_cells(box, cell_size):
    return (
        max(int(box[0] // cell_size), 1),
        max(int(box[1] // cell_size), 1),
        max(int(box[2] // cell_size), 1),
    )


@nb.njit(cache=True)
def _cell_of(x, box, nc):
    c = np.empty(3, np.int64)
    for a in range(3):
        c[a] = min(int(x[a] / box[a] * nc[a]), nc[a] - 1)
    return c


@nb.njit(cache=True, inline="always")
def _pair(x, box, rad, skin, i, j, sx, sy, sz, fill, k, nbr, off):
    """Test the pair (i, image (s) of j); store it at ``k`` when filling.  Returns 0 or 1."""
    ox = sx * box[0]
    oy = sy * box[1]
    oz = sz * box[2]
    dx = x[j, 0] + ox - x[i, 0]
    dy = x[j, 1] + oy - x[i, 1]
    dz = x[j, 2] + oz - x[i, 2]
    cut = rad[i] + rad[j] + skin
    if dx * dx + dy * dy + dz * dz < cut * cut:
        if fill:
            nbr[k] = j
            off[k, 0] = ox
            off[k, 1] = oy
            off[k, 2] = oz
        return 1
    return 0


@nb.njit(cache=True)
def _fill(x, box, rad, skin, cell_size, start, nbr, off):
    """One pass over the cell list, filling ``nbr``/``off`` up to their capacity.

    Returns the number of pairs found (more than the capacity: nothing valid, call again).
    """
    n = x.shape[0]
    cap = nbr.shape[0]
    ncx, ncy, ncz = _n_cells(box, cell_size)
    r_max = 0.0
    for i in range(n):
        r_max = max(r_max, rad[i])
    reach = int(np.ceil((2.0 * r_max + skin) / cell_size))
    k = 0
    if ncx < 2 * reach + 1 or ncy < 2 * reach + 1 or ncz < 2 * reach + 1:
        # small cells: every pair, every one of the 27 nearest images
        for i in range(n):
            start[i] = k
            for j in range(i, n):
                for sx in range(-1, 2):
                    for sy in range(-1, 2):
                        for sz in range(-1, 2):
                            if j == i and (sx + 1) * 9 + (sy + 1) * 3 + sz + 1 <= 13:
                                continue  # each self-image pair once (positive shift)
                            k += _pair(x, box, rad, skin, i, j, sx, sy, sz, k < cap, k, nbr, off)
        start[n] = k
        return k
    nc = np.array([ncx, ncy, ncz])
    n_cells = ncx * ncy * ncz
    cell = np.empty(n, np.int64)
    for i in range(n):
        c = _cell_of(x[i], box, nc)
        cell[i] = (c[0] * ncy + c[1]) * ncz + c[2]
    head = np.zeros(n_cells + 1, np.int64)
    for i in range(n):
        head[cell[i] + 1] += 1
    for c in range(n_cells):
        head[c + 1] += head[c]
    members = np.empty(n, np.int64)
    fillpos = head[:-1].copy()
    for i in range(n):
        members[fillpos[cell[i]]] = i
        fillpos[cell[i]] += 1
    for i in range(n):
        start[i] = k
        cz = cell[i] % ncz
        cy = (cell[i] // ncz) % ncy
        cx = cell[i] // (ncz * ncy)
        # cells within this particle's own reach r_i + r_max + skin
        ri = int(np.ceil((rad[i] + r_max + skin) / cell_size))
        for ddx in range(-ri, ri + 1):
            gx = cx + ddx
            sx = 0
            if gx < 0:
                gx += ncx
                sx = -1
            elif gx >= ncx:
                gx -= ncx
                sx = 1
            for ddy in range(-ri, ri + 1):
                gy = cy + ddy
                sy = 0
                if gy < 0:
                    gy += ncy
                    sy = -1
                elif gy >= ncy:
                    gy -= ncy
                    sy = 1
                for ddz in range(-ri, ri + 1):
                    gz = cz + ddz
                    sz = 0
                    if gz < 0:
                        gz += ncz
                        sz = -1
                    elif gz >= ncz:
                        gz -= ncz
                        sz = 1
                    c = (gx * ncy + gy) * ncz + gz
                    for t in range(head[c], head[c + 1]):
                        j = members[t]
                        if j < i or (j == i and sx == 0 and sy == 0 and sz == 0):
                            continue
                        k += _pair(x, box, rad, skin, i, j, sx, sy, sz, k < cap, k, nbr, off)
    start[n] = k
    return k


def neighbour_list(x, box, rad, skin, capacity=None):
    """Half Verlet list (pairs ``i <= j``, every image) of the spheres ``x`` within ``skin``.

    A pair is listed when ``|x_j + s box - x_i| < r_i + r_j + skin``; the cut-off
    ``2 max(r) + skin`` must be below the smallest cell side (27 nearest images).  The
    cell-list cells are half the cut-off wide and each sphere searches the cells within its
    own reach ``r_i + max(r) + skin`` (about half the volume of cut-off-wide cells in a
    polydisperse packing); each pair is found once with ``i < j``.  In cells too small for
    that, every pair and image is tested, a sphere near its own image listed once
    (``i == j``, lexicographically positive shift).

    Parameters
    ----------
    capacity : int, optional
        Expected number of pairs (one pass when enough; a second one otherwise).

    Returns
    -------
    start : (N+1,) int array
        Neighbours of ``i`` are ``nbr[start[i]:start[i+1]]``.
    nbr : (K,) int array
    off : (K, 3) float array
        Image offset ``shift * box`` of each neighbour.
    """
    cell_size = 0.5 * (2.0 * float(rad.max()) + skin)
    if capacity is None:
        # spheres of mean radius at the solid fraction of the cell, within the mean cut-off
        rm = float(rad.mean())
        density = len(x) / float(np.prod(box))
        capacity = int(0.7 * len(x) * density * 4.0 / 3.0 * np.pi * (2 * rm + skin) ** 3)
    capacity = max(int(capacity), 16)
    start = np.zeros(len(x) + 1, np.int64)
    while True:
        nbr = np.empty(capacity, np.int64)
        off = np.empty((capacity, 3))
        k = _fill(x, box, rad, skin, cell_size, start, nbr, off)
        if k <= capacity:
            return start, nbr[:k], off[:k]
        capacity = k


@nb.njit(cache=True)
def cell_order(x, box, cell_size):
    """Particle order sorted by cell (stable counting sort, snake order), for locality."""
    n = x.shape[0]
    ncx, ncy, ncz = _n_cells(box, cell_size)
    nc = np.array([ncx, ncy, ncz])
    cell = np.empty(n, np.int64)
    for i in range(n):
        c = _cell_of(x[i], box, nc)
        cy = c[1] if c[0] % 2 == 0 else ncy - 1 - c[1]
        cz = c[2] if (c[0] * ncy + cy) % 2 == 0 else ncz - 1 - c[2]
        cell[i] = (c[0] * ncy + cy) * ncz + cz
    n_cells = ncx * ncy * ncz
    head = np.zeros(n_cells + 1, np.int64)
    for i in range(n):
        head[cell[i] + 1] += 1
    for c in range(n_cells):
        head[c + 1] += head[c]
    order = np.empty(n, np.int64)
    for i in range(n):
        order[head[cell[i]]] = i
        head[cell[i]] += 1
    return order


@nb.njit(cache=True)
def _forces(x, rad, start, nbr, off, force, n_touch):
    """Harmonic repulsion ``f = delta`` (unit stiffness) of overlapping spheres (half list).

    Returns the energy, the virial ``sum f |l|``, the number of touching pairs and the sum
    of their forces.
    """
    n = x.shape[0]
    force[:] = 0.0
    n_touch[:] = 0
    e = 0.0
    w = 0.0
    touch = 0
    fs = 0.0
    for i in range(n):
        xi = x[i, 0]
        yi = x[i, 1]
        zi = x[i, 2]
        ri = rad[i]
        fx = 0.0
        fy = 0.0
        fz = 0.0
        for k in range(start[i], start[i + 1]):
            j = nbr[k]
            dx = x[j, 0] + off[k, 0] - xi
            dy = x[j, 1] + off[k, 1] - yi
            dz = x[j, 2] + off[k, 2] - zi
            s = ri + rad[j]
            d2 = dx * dx + dy * dy + dz * dz
            if d2 < s * s and d2 > 0.0:
                d = np.sqrt(d2)
                delta = s - d
                g = delta / d
                gx = g * dx
                gy = g * dy
                gz = g * dz
                fx -= gx
                fy -= gy
                fz -= gz
                force[j, 0] += gx
                force[j, 1] += gy
                force[j, 2] += gz
                n_touch[i] += 1
                n_touch[j] += 1
                e += 0.5 * delta * delta
                w += delta * d
                touch += 1
                fs += delta
        force[i, 0] += fx
        force[i, 1] += fy
        force[i, 2] += fz
    return e, w, touch, fs


@nb.njit(cache=True)
def fire(x, v, rad, start, nbr, off, x_ref, skin, ftol, max_steps, fabs, state, out):
    """FIRE 2.0 minimisation of the harmonic energy (Guenole et al. 2020, semi-implicit Euler).

    Parameters
    ----------
    x, v : (N, 3) arrays, updated in place (unit masses).
    state : (6,) float array, updated in place: dt, alpha, n_positive, n_negative, dt_max,
        total steps.
    out : (6,) float array: energy, virial ``sum_pairs f |l|``, max |F|, mean contact force,
        number of touching pairs, root mean square |F|.

    Returns
    -------
    status : CONVERGED (with ``t = max(ftol * mean contact force, fabs)``: max |F| over the
        particles with >= 4 contacts <= t, or rms |F| <= RMS_FRACTION * t, or no overlap
        left), REBUILD (a particle moved more than skin / 2 since the list was built) or
        MAX_STEPS.
    """
    n = x.shape[0]
    force = np.empty((n, 3))
    n_touch = np.empty(n, np.int64)
    dt, alpha, n_pos, n_neg, dt_max = state[0], state[1], state[2], state[3], state[4]
    dt_min = 0.02 * dt_max / 10.0
    alpha0 = 0.25
    n_delay = 20
    limit2 = (0.5 * skin) ** 2
    status = MAX_STEPS
    for step in range(max_steps + 1):
        e_tot, w_tot, touch, f_tot = _forces(x, rad, start, nbr, off, force, n_touch)
        fmax2 = 0.0
        disp2 = 0.0
        power = 0.0
        fnorm2 = 0.0
        for i in range(n):
            f2 = force[i, 0] ** 2 + force[i, 1] ** 2 + force[i, 2] ** 2
            fnorm2 += f2
            if f2 > fmax2 and n_touch[i] >= MIN_LOADED:
                fmax2 = f2
            dx = x[i, 0] - x_ref[i, 0]
            dy = x[i, 1] - x_ref[i, 1]
            dz = x[i, 2] - x_ref[i, 2]
            d2 = dx * dx + dy * dy + dz * dz
            if d2 > disp2:
                disp2 = d2
            power += force[i, 0] * v[i, 0] + force[i, 1] * v[i, 1] + force[i, 2] * v[i, 2]
        out[0] = e_tot
        out[1] = w_tot
        out[2] = np.sqrt(fmax2)
        out[3] = f_tot / touch if touch > 0 else 0.0
        out[4] = touch
        out[5] = np.sqrt(fnorm2 / n)
        threshold = max(ftol * out[3], fabs)
        if touch == 0 or out[2] <= threshold or out[5] <= RMS_FRACTION * threshold:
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
                dt = min(dt * 1.1, dt_max)
                alpha *= 0.99
        else:
            n_pos = 0
            n_neg += 1
            if state[5] > n_delay:
                dt = max(dt * 0.5, dt_min)
                alpha = alpha0
            for i in range(n):
                for a in range(3):
                    x[i, a] -= 0.5 * dt * v[i, a]
                    v[i, a] = 0.0
        for i in range(n):
            for a in range(3):
                v[i, a] += dt * force[i, a]
        vnorm2 = 0.0
        for i in range(n):
            vnorm2 += v[i, 0] ** 2 + v[i, 1] ** 2 + v[i, 2] ** 2
        mix = alpha * np.sqrt(vnorm2 / fnorm2) if fnorm2 > 0 else 0.0
        for i in range(n):
            for a in range(3):
                v[i, a] = (1.0 - alpha) * v[i, a] + mix * force[i, a]
                x[i, a] += dt * v[i, a]
        state[5] += 1
    state[0], state[1], state[2], state[3] = dt, alpha, n_pos, n_neg
    return status


@nb.njit(cache=True)
def greedy_unbond(order, p, q, degree, removed, keep, n_remove, min_degree):
    """Unbond contacts in ``order`` while both particles keep more than ``min_degree`` bonds.

    ``keep`` marks bonds that must stay (they reconnect the network); ``degree`` and
    ``removed`` are updated in place, so a second pass with a smaller ``min_degree``
    continues the first.

    Returns
    -------
    int, the number of bonds removed in this pass
    """
    count = 0
    for t in range(len(order)):
        if count >= n_remove:
            break
        c = order[t]
        if removed[c] or keep[c] or degree[p[c]] <= min_degree or degree[q[c]] <= min_degree:
            continue
        removed[c] = True
        degree[p[c]] -= 1
        degree[q[c]] -= 1
        count += 1
    return count
