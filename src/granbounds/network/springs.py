"""Contact springs: the two springs of a contact and their products, accurate at any ratio.

A contact matrix is ``M_c = cn n n^T + ct (I - n n^T)`` (eq. 5): with ``(cn, ct) = (kn, kt)``
the contact stiffness ``S_c``, with ``(1/kn, 1/kt)`` the compliance ``C_c``.  Stored as a
``d x d`` matrix its weak spring survives only to ``eps`` times the strong one; products and
energies are therefore also taken from the two springs separately (projections on ``n`` and
an orthonormal tangent basis) where the ratio of the springs is extreme.
"""

from __future__ import annotations

import numpy as np

from ..core.cell import rot90


def contact_matrices(normals, k_normal, k_tangential):
    """(M, d, d) matrices ``k_n n n^T + k_t (I - n n^T)`` (eq. 5).

    In 2D ``I - n n^T = t t^T`` with ``t = rot90(n)``.  With ``k = (kn, kt)`` this is the
    contact stiffness ``S_c``; with ``k = (1/kn, 1/kt)`` the compliance ``C_c``.
    """
    kn = np.broadcast_to(k_normal, (len(normals),))
    kt = np.broadcast_to(k_tangential, (len(normals),))
    nn = normals[:, :, None] * normals[:, None, :]
    if normals.shape[1] == 2:
        t = rot90(normals)
        return kn[:, None, None] * nn + kt[:, None, None] * t[:, :, None] * t[:, None, :]
    eye = np.eye(normals.shape[1])
    return kn[:, None, None] * nn + kt[:, None, None] * (eye - nn)


def spring_ratio(c_normal, c_tangential):
    """Largest ratio of the magnitudes of the two spring coefficients of any contact (inf if
    one is 0; a negative coefficient is that of a prestressed contact)."""
    cn = np.abs(np.atleast_1d(np.asarray(c_normal, dtype=np.float64)))
    ct = np.abs(np.atleast_1d(np.asarray(c_tangential, dtype=np.float64)))
    hi = np.maximum(cn, ct)
    lo = np.minimum(cn, ct)
    with np.errstate(divide="ignore"):
        return float(np.max(np.where(lo > 0, hi / np.where(lo > 0, lo, 1.0), np.inf)))


def tangent_bases(normals):
    """(M, d-1, d) orthonormal bases of the planes normal to each unit ``normals[c]``."""
    m, d = normals.shape
    if d == 2:
        return np.stack([-normals[:, 1], normals[:, 0]], axis=1)[:, None, :]
    # 3D: cross with the coordinate axis least aligned with n
    axis = np.zeros_like(normals)
    axis[np.arange(m), np.argmin(np.abs(normals), axis=1)] = 1.0
    t1 = np.cross(normals, axis)
    t1 /= np.linalg.norm(t1, axis=1, keepdims=True)
    t2 = np.cross(normals, t1)
    return np.stack([t1, t2], axis=1)


def accurate_duals(values, normals, c_normal, c_tangential):
    """(k, M, d) ``M_c d_c = cn (n . d) n + ct sum_j (t_j . d) t_j`` from the two springs.

    The same product as with the stored matrices ``cn nn + ct (I - nn)``, but the weak
    spring's part is not lost to the round-off of the strong one's entries: both parts come
    from projections on ``n`` and an orthonormal tangent basis ``t_j``.  (The tangential part
    as ``d - (n . d) n`` would carry an error ``eps |d|`` along ``n``, which ``ct >> cn``
    turns into an error ``eps ct / cn`` relative to the normal force.)
    """
    cn = np.broadcast_to(np.asarray(c_normal, dtype=np.float64), (normals.shape[0],))
    ct = np.broadcast_to(np.asarray(c_tangential, dtype=np.float64), (normals.shape[0],))
    dn = np.einsum("kmd,md->km", values, normals)
    out = (cn * dn)[:, :, None] * normals[None]
    tang = tangent_bases(normals)
    for j in range(tang.shape[1]):
        dt = np.einsum("kmd,md->km", values, tang[:, j])
        out = out + (ct * dt)[:, :, None] * tang[None, :, j]
    return out


#: Up to this spring ratio the stored edge matrices give ``M_c d_c`` to within ``1e3 eps``.
STORED_MATRICES_RATIO = 1e3


def spring_energy(values, normals, c_normal, c_tangential, area):
    """Energy tensor ``(1/A) sum_c cn (n . d_i)(n . d_j) + ct (t . d_i)(t . d_j)`` (eq. 5).

    ``d . M_c d`` from the projections of ``d`` on the normal and on an orthonormal tangent
    basis (eqs. 7, 8), a sum of the two springs' own quadratic forms.  With ``d . (M_c d)``
    instead, the weak spring's share ``d - (n . d) n`` carries the round-off of the strong
    one, ``eps |d|`` along ``n``, and that enters the energy linearly: a relative error of
    ``eps ct / cn`` on a field that is nearly normal at ``ct >> cn`` (1e-6 at 1e10).  Here an
    error ``eps |d|`` of a projection enters as ``2 ct (t . d) eps |d|``, small exactly when the
    weak spring's share of the energy is.

    Parameters
    ----------
    values : (k, M, d) array
        Edge values ``d_c`` of k loadings.
    normals : (M, d) array
    c_normal, c_tangential : float or (M,) arrays
    area : float

    Returns
    -------
    (k, k) array
    """
    m = normals.shape[0]
    cn = np.broadcast_to(np.asarray(c_normal, dtype=np.float64), (m,))
    ct = np.broadcast_to(np.asarray(c_tangential, dtype=np.float64), (m,))
    dn = np.einsum("kmd,md->km", values, normals)
    energy = (dn * cn) @ dn.T
    tang = tangent_bases(normals)  # (M, d-1, d)
    for j in range(tang.shape[1]):
        dt = np.einsum("kmd,md->km", values, tang[:, j])
        energy = energy + (dt * ct) @ dt.T
    return energy / area
