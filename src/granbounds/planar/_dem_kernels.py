"""Compiled kernels of the DEM solver (:mod:`.dem`): contact forces and FIRE steps.

All loops over contacts and particles live here, compiled by numba; the Python side only
calls :func:`fire_chunk` once per block of time steps.
"""

import numba as nb
import numpy as np


@nb.njit(cache=True, fastmath=False)
def contact_forces(u, w, El, p, q, n, t, kn, kt, Rp, Rq, kw, F, T, fc):
    """Forces ``F`` (N, 2), moments ``T`` (N,) and contact forces ``fc`` (M, 2).

    ``delta_c = E l_c + u_q - u_p - (w_p Rp_c + w_q Rq_c)`` (eq. 6), ``f_c = S_c delta_c``,
    couple ``k_w (w_q - w_p)``, with ``Rp_c = rot90(r_pq) = a rot90(l_c)`` and ``Rq_c =
    -rot90(r_qp) = (1 - a) rot90(l_c)`` (M, 2) for the contact point ``x_p + a l`` shared by
    both particles; the moments of ``f`` about the centres are ``Rp . f`` and ``Rq . f``.
    ``kw < 0`` means non-rotating particles (``w`` unused).
    Returns ``sum_c |f_c|``.
    """
    F[:] = 0.0
    T[:] = 0.0
    total = 0.0
    rotating = kw >= 0.0
    for c in range(len(p)):
        a = p[c]
        b = q[c]
        dx = El[c, 0] + u[b, 0] - u[a, 0]
        dy = El[c, 1] + u[b, 1] - u[a, 1]
        if rotating:
            dx -= Rp[c, 0] * w[a] + Rq[c, 0] * w[b]
            dy -= Rp[c, 1] * w[a] + Rq[c, 1] * w[b]
        dn = dx * n[c, 0] + dy * n[c, 1]
        dt = dx * t[c, 0] + dy * t[c, 1]
        fn = kn[c] * dn
        ft = kt[c] * dt
        fx = fn * n[c, 0] + ft * t[c, 0]
        fy = fn * n[c, 1] + ft * t[c, 1]
        fc[c, 0] = fx
        fc[c, 1] = fy
        total += np.sqrt(fx * fx + fy * fy)
        F[a, 0] += fx
        F[a, 1] += fy
        F[b, 0] -= fx
        F[b, 1] -= fy
        if rotating:
            couple = kw * (w[b] - w[a])
            T[a] += Rp[c, 0] * fx + Rp[c, 1] * fy + couple
            T[b] += Rq[c, 0] * fx + Rq[c, 1] * fy - couple
    return total


@nb.njit(cache=True, fastmath=False)
def fire_chunk(
    u,
    w,
    v,
    vw,
    m,
    inertia,
    radius,
    free,
    El,
    p,
    q,
    n,
    t,
    kn,
    kt,
    Rp,
    Rq,
    kw,
    F,
    T,
    fc,
    state,
    n_steps,
    tol,
    dt_max,
    f_floor,
):
    """Run at most ``n_steps`` FIRE steps (velocity Verlet with FIRE mixing), in place.

    ``state`` = ``[dt, alpha, n_positive, unbalanced]`` carries the adaptive parameters across
    calls.  The mixing uses the mass-weighted norms, so forces and moments mix consistently.
    ``free`` (N,) masks the particles that move (one is held to remove the translations).
    Stops early once the unbalanced force ``sqrt(mean_p |F_p|^2 + (T_p/R_p)^2)`` divided by
    the mean contact force (never taken below ``f_floor``) is below ``tol``.  Returns the
    number of steps taken.
    """
    n_min, f_inc, f_dec, alpha0, f_alpha = 5, 1.1, 0.5, 0.1, 0.99
    dt = state[0]
    alpha = state[1]
    n_pos = int(state[2])
    rotating = kw >= 0.0
    N = len(m)
    M = len(p)
    total = contact_forces(u, w, El, p, q, n, t, kn, kt, Rp, Rq, kw, F, T, fc)
    steps = 0
    unbalanced = 0.0
    for _ in range(n_steps):
        # unbalanced force of the current positions
        res = 0.0
        for i in range(N):
            if free[i]:
                res += F[i, 0] ** 2 + F[i, 1] ** 2
                if rotating:
                    res += (T[i] / radius[i]) ** 2
        mean_f = max(total / max(M, 1), f_floor)
        unbalanced = np.sqrt(res / N) / mean_f if mean_f > 0 else 0.0
        if unbalanced < tol:
            break
        # FIRE: power and mass-weighted norms
        P = 0.0
        vv = 0.0
        ff = 0.0
        for i in range(N):
            if free[i]:
                P += F[i, 0] * v[i, 0] + F[i, 1] * v[i, 1]
                vv += m[i] * (v[i, 0] ** 2 + v[i, 1] ** 2)
                ff += (F[i, 0] ** 2 + F[i, 1] ** 2) / m[i]
                if rotating:
                    P += T[i] * vw[i]
                    vv += inertia[i] * vw[i] ** 2
                    ff += T[i] ** 2 / inertia[i]
        if P > 0.0:
            scale = alpha * np.sqrt(vv / ff) if ff > 0 else 0.0
            for i in range(N):
                v[i, 0] = (1.0 - alpha) * v[i, 0] + scale * F[i, 0] / m[i]
                v[i, 1] = (1.0 - alpha) * v[i, 1] + scale * F[i, 1] / m[i]
                if rotating:
                    vw[i] = (1.0 - alpha) * vw[i] + scale * T[i] / inertia[i]
            n_pos += 1
            if n_pos > n_min:
                dt = min(dt * f_inc, dt_max)
                alpha *= f_alpha
        else:
            n_pos = 0
            dt *= f_dec
            alpha = alpha0
            for i in range(N):
                v[i, 0] = 0.0
                v[i, 1] = 0.0
                vw[i] = 0.0
        # velocity Verlet
        for i in range(N):
            if free[i]:
                v[i, 0] += 0.5 * dt * F[i, 0] / m[i]
                v[i, 1] += 0.5 * dt * F[i, 1] / m[i]
                u[i, 0] += dt * v[i, 0]
                u[i, 1] += dt * v[i, 1]
                if rotating:
                    vw[i] += 0.5 * dt * T[i] / inertia[i]
                    w[i] += dt * vw[i]
        total = contact_forces(u, w, El, p, q, n, t, kn, kt, Rp, Rq, kw, F, T, fc)
        for i in range(N):
            if free[i]:
                v[i, 0] += 0.5 * dt * F[i, 0] / m[i]
                v[i, 1] += 0.5 * dt * F[i, 1] / m[i]
                if rotating:
                    vw[i] += 0.5 * dt * T[i] / inertia[i]
        steps += 1
    state[0] = dt
    state[1] = alpha
    state[2] = n_pos
    state[3] = unbalanced
    return steps
