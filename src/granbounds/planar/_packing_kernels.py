"""Numba kernels of the packing generator: cell lists, harmonic disk forces, FIRE.

Everything here is serial and deterministic: the cell lists are counting sorts and every sum
runs in a fixed order, so the same input gives the same bits.
"""

from __future__ import annotations

import numba as nb
import numpy as np

# status codes of fire()
CONVERGED = 0
REBUILD = 1
MAX_STEPS = 2
#: FIRE also stops when the rms residual is this fraction of the max-residual threshold.
RMS_FRACTION = 0.1


@nb.njit(cache=True)
def _count_or_fill(x, box, rad, skin, cell_size, fill, start, nbr, off):
    n = x.shape[0]
    ncx = int(box[0] // cell_size)
    ncy = int(box[1] // cell_size)
    brute = ncx < 3 or ncy < 3
    count = np.zeros(n, np.int64)
    if brute:
        for i in range(n):
            k = start[i] if fill else 0
            for j in range(n):
                for sx in range(-1, 2):
                    for sy in range(-1, 2):
                        if j < i or (j == i and sx == 0 and sy == 0):
                            continue
                        ox = sx * box[0]
                        oy = sy * box[1]
                        dx = x[j, 0] + ox - x[i, 0]
                        dy = x[j, 1] + oy - x[i, 1]
                        cut = rad[i] + rad[j] + skin
                        if dx * dx + dy * dy < cut * cut:
                            if fill:
                                nbr[k] = j
                                off[k, 0] = ox
                                off[k, 1] = oy
                                k += 1
                            else:
                                count[i] += 1
        return count
    cell = np.empty(n, np.int64)
    for i in range(n):
        cx = min(int(x[i, 0] / box[0] * ncx), ncx - 1)
        cy = min(int(x[i, 1] / box[1] * ncy), ncy - 1)
        cell[i] = cx * ncy + cy
    n_cells = ncx * ncy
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
        k = start[i] if fill else 0
        cx = cell[i] // ncy
        cy = cell[i] % ncy
        for ddx in range(-1, 2):
            gx = cx + ddx
            sx = 0
            if gx < 0:
                gx += ncx
                sx = -1
            elif gx >= ncx:
                gx -= ncx
                sx = 1
            for ddy in range(-1, 2):
                gy = cy + ddy
                sy = 0
                if gy < 0:
                    gy += ncy
                    sy = -1
                elif gy >= ncy:
                    gy -= ncy
                    sy = 1
                c = gx * ncy + gy
                ox = sx * box[0]
                oy = sy * box[1]
                for t in range(head[c], head[c + 1]):
                    j = members[t]
                    if j < i or (j == i and sx == 0 and sy == 0):
                        continue
                    dx = x[j, 0] + ox - x[i, 0]
                    dy = x[j, 1] + oy - x[i, 1]
                    cut = rad[i] + rad[j] + skin
                    if dx * dx + dy * dy < cut * cut:
                        if fill:
                            nbr[k] = j
                            off[k, 0] = ox
                            off[k, 1] = oy
                            k += 1
                        else:
                            count[i] += 1
    return count


def neighbour_list(x, box, rad, skin):
    """Half Verlet list (pairs ``i < j``, every image) of the disks ``x`` within ``skin``.

    Returns
    -------
    start : (N+1,) int array
        Neighbours of ``i`` are ``nbr[start[i]:start[i+1]]``.
    nbr : (K,) int array
    off : (K, 2) float array
        Image offset ``shift * box`` of each neighbour.
    """
    cell_size = 2.0 * float(rad.max()) + skin
    dummy_i = np.zeros(0, np.int64)
    dummy_f = np.zeros((0, 2))
    count = _count_or_fill(x, box, rad, skin, cell_size, False, dummy_i, dummy_i, dummy_f)
    start = np.zeros(len(x) + 1, np.int64)
    np.cumsum(count, out=start[1:])
    nbr = np.empty(start[-1], np.int64)
    off = np.empty((start[-1], 2))
    _count_or_fill(x, box, rad, skin, cell_size, True, start, nbr, off)
    return start, nbr, off


def cell_order(x, box, cell_size):
    """Particle order sorted by cell (stable), for memory locality.

    In NumPy (a stable sort by cell is the counting sort's order): one kernel fewer for
    numba to compile on the first run.
    """
    ncx = max(int(box[0] // cell_size), 1)
    ncy = max(int(box[1] // cell_size), 1)
    cx = np.minimum((x[:, 0] / box[0] * ncx).astype(np.int64), ncx - 1)
    cy = np.minimum((x[:, 1] / box[1] * ncy).astype(np.int64), ncy - 1)
    # boustrophedon columns keep consecutive cells adjacent
    cell = cx * ncy + np.where(cx % 2 == 0, cy, ncy - 1 - cy)
    return np.argsort(cell, kind="stable")


@nb.njit(cache=True)
def _forces(x, rad, start, nbr, off, force, n_touch):
    """Harmonic repulsion ``f = delta`` (unit stiffness) of overlapping disks (half list).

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
        ri = rad[i]
        fx = 0.0
        fy = 0.0
        for k in range(start[i], start[i + 1]):
            j = nbr[k]
            dx = x[j, 0] + off[k, 0] - xi
            dy = x[j, 1] + off[k, 1] - yi
            s = ri + rad[j]
            d2 = dx * dx + dy * dy
            if d2 < s * s and d2 > 0.0:
                d = np.sqrt(d2)
                delta = s - d
                gx = delta * dx / d
                gy = delta * dy / d
                fx -= gx
                fy -= gy
                force[j, 0] += gx
                force[j, 1] += gy
                n_touch[i] += 1
                n_touch[j] += 1
                e += 0.5 * delta * delta
                w += delta * d
                touch += 1
                fs += delta
        force[i, 0] += fx
        force[i, 1] += fy
    return e, w, touch, fs


@nb.njit(cache=True)
def fire(x, v, rad, start, nbr, off, x_ref, skin, ftol, max_steps, fabs, state, out):
    """FIRE 2.0 minimisation of the harmonic energy (Guenole et al. 2020, semi-implicit Euler).

    Parameters
    ----------
    x, v : (N, 2) arrays, updated in place (unit masses).
    state : (6,) float array, updated in place: dt, alpha, n_positive, n_negative, dt_max,
        total steps.
    out : (6,) float array: energy, virial ``sum_pairs f |l|``, max |F|, mean contact force,
        number of touching pairs, root mean square |F|.

    Returns
    -------
    status : CONVERGED (with ``t = max(ftol * mean contact force, fabs)``: max |F| over the
        particles with >= 3 contacts <= t, or rms |F| <= RMS_FRACTION * t, or no overlap
        left), REBUILD
        (a particle moved more than skin / 2 since the list was built) or MAX_STEPS.
    """
    n = x.shape[0]
    force = np.empty((n, 2))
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
            f2 = force[i, 0] ** 2 + force[i, 1] ** 2
            fnorm2 += f2
            # balance is asked of the load-bearing particles (>= 3 contacts), not of the
            # rattlers, which are removed afterwards
            if f2 > fmax2 and n_touch[i] >= 3:
                fmax2 = f2
            dx = x[i, 0] - x_ref[i, 0]
            dy = x[i, 1] - x_ref[i, 1]
            d2 = dx * dx + dy * dy
            if d2 > disp2:
                disp2 = d2
            power += force[i, 0] * v[i, 0] + force[i, 1] * v[i, 1]
        out[0] = e_tot
        out[1] = w_tot
        out[2] = np.sqrt(fmax2)
        out[3] = f_tot / touch if touch > 0 else 0.0
        out[4] = touch
        out[5] = np.sqrt(fnorm2 / n)
        threshold = max(ftol * out[3], fabs)
        # the largest residual grows with N (an extreme value), the rms does not: either
        # test passes, so large packings are held to the rms one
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
                x[i, 0] -= 0.5 * dt * v[i, 0]
                x[i, 1] -= 0.5 * dt * v[i, 1]
                v[i, 0] = 0.0
                v[i, 1] = 0.0
        # semi-implicit Euler, then the FIRE mixing of velocity and force directions
        for i in range(n):
            v[i, 0] += dt * force[i, 0]
            v[i, 1] += dt * force[i, 1]
        vnorm2 = 0.0
        for i in range(n):
            vnorm2 += v[i, 0] ** 2 + v[i, 1] ** 2
        mix = alpha * np.sqrt(vnorm2 / fnorm2) if fnorm2 > 0 else 0.0
        for i in range(n):
            v[i, 0] = (1.0 - alpha) * v[i, 0] + mix * force[i, 0]
            v[i, 1] = (1.0 - alpha) * v[i, 1] + mix * force[i, 1]
            x[i, 0] += dt * v[i, 0]
            x[i, 1] += dt * v[i, 1]
        state[5] += 1
    state[0], state[1], state[2], state[3] = dt, alpha, n_pos, n_neg
    return status


@nb.njit(cache=True)
def greedy_removal(order, p, q, left, right, degree, parent, removed, n_remove, min_degree):
    """Remove bonds in ``order`` keeping the removed set a forest of the dual network.

    A bond may go when its two particles keep at least ``min_degree`` bonds and its two
    faces are not yet merged (union-find ``parent`` over the polygons): the removed bonds
    then form a forest of the dual network, so every merged face is still a disk, the
    network stays connected and spans the cell.  ``degree``, ``parent`` and ``removed``
    are updated in place, so a second pass with a smaller ``min_degree`` continues the first.

    Returns
    -------
    int, the number of bonds removed in this pass
    """
    count = 0
    for t in range(len(order)):
        if count >= n_remove:
            break
        c = order[t]
        if removed[c] or degree[p[c]] <= min_degree or degree[q[c]] <= min_degree:
            continue
        a = left[c]
        while parent[a] != a:
            parent[a] = parent[parent[a]]
            a = parent[a]
        b = right[c]
        while parent[b] != b:
            parent[b] = parent[parent[b]]
            b = parent[b]
        if a == b:
            continue
        parent[max(a, b)] = min(a, b)
        removed[c] = True
        degree[p[c]] -= 1
        degree[q[c]] -= 1
        count += 1
    return count
