"""Exact solves at extreme stiffness ratios: the stiff/soft split (mixed) formulation.

With ``lambda = kt/kn`` far from 1 the operator ``K = D^T M D`` mixes two scales.  On a
network that is rigid only through the weak springs (floppy at ``kt = 0``, e.g. below the
isostatic coordination number), ``K`` has eigenvalues of order ``kt`` next to ones of order
``kn``: a Cholesky factor then loses about ``log10(kn/kt)`` digits, and at ``kt = 1e-15 kn``
the exact moduli come out wrong by factors of ten while the backward error looks perfect.

Split every edge matrix into a stiff part and a soft part::

    M_c = sum_j s_cj a_cj a_cj^T  +  P_c,          s_cj >> |P_c|,

(in 2D: the larger of the two springs along its direction, the smaller one as ``P_c``), and
take as extra unknowns the scaled stiff forces ``z_cj = s_cj (a_cj . d_c) / mu`` with ``mu``
a typical soft coefficient.  Stationarity of ``W = 1/2 sum_c d_c . M_c . d_c`` with
``d_c = A v_c + w[head] - w[tail]`` is then the symmetric saddle-point system

    [ K_soft / mu    D_a^T       ] [ w ]   [ b_soft / mu ]
    [ D_a           -diag(mu/s)  ] [ z ] = [ -A v . a    ]

whose entries are all of the soft scale or of order one: nothing is lost to round-off as
``mu/s -> 0``, where it becomes the constrained problem (stiff springs rigid).  The edge values
are rebuilt with their stiff components from ``z`` (``a . d = mu z / s``), which keeps the
energy of the stiff springs exact even where ``a . d`` is far below the round-off of ``A v``.
SuperLU with partial pivoting solves it (the matrix is indefinite).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from ..errors import FloppyNetworkError
from .springs import (
    tangent_bases,
)

#: Above this ratio of the two springs of a contact, exact solves use the split formulation.
SPLIT_RATIO = 1e6


def split_springs(normals, c_normal, c_tangential):
    """Stiff rows and soft matrices of contacts ``M_c = cn nn^T + ct (I - nn^T)``.

    Returns
    -------
    row_edge : (R,) int
        The contact of each stiff row.
    row_dir : (R, d) array
        Its unit direction ``a``.
    row_coef : (R,) array
        Its coefficient ``s``.
    soft : (M, d, d) array
        The soft remainder ``P_c``.
    mu : float
        The soft scale (median soft coefficient).
    """
    normals = np.asarray(normals, dtype=np.float64)
    m, d = normals.shape
    cn = np.broadcast_to(np.asarray(c_normal, dtype=np.float64), (m,))
    ct = np.broadcast_to(np.asarray(c_tangential, dtype=np.float64), (m,))
    tang = tangent_bases(normals)  # (M, d-1, d)
    normal_stiff = cn >= ct
    nn = normals[:, :, None] * normals[:, None, :]
    tt = np.einsum("mki,mkj->mij", tang, tang)
    soft = np.where(normal_stiff[:, None, None], ct[:, None, None] * tt, cn[:, None, None] * nn)
    # stiff rows: the normal of normal-stiff contacts, the d-1 tangents of the others
    ns = np.flatnonzero(normal_stiff)
    ts = np.flatnonzero(~normal_stiff)
    row_edge = np.concatenate([ns, np.repeat(ts, d - 1)])
    row_dir = np.concatenate([normals[ns], tang[ts].reshape(-1, d)])
    row_coef = np.concatenate([cn[ns], np.repeat(ct[ts], d - 1)])
    soft_coef = np.where(normal_stiff, ct, cn)
    mu = float(np.median(soft_coef))
    if not mu > 0:
        mu = float(soft_coef.max()) if soft_coef.max() > 0 else 1.0
    return row_edge, row_dir, row_coef, soft, mu


def _refine(A, lu, rhs, max_steps=30, tol=4 * 2.0**-52):
    """Solve ``A x = rhs`` by iterative refinement with extended-precision residuals.

    Where the split system itself is ill-conditioned (stiff springs closing rigid pockets
    next to floppy regions: condition up to ``s/mu``), refinement with residuals in long
    double contracts the error by about ``cond * eps`` a step, down to double round-off.
    """
    Al = A.astype(np.longdouble)
    bl = rhs.astype(np.longdouble)
    x = lu.solve(rhs).astype(np.longdouble)
    last = np.inf
    for _ in range(max_steps):
        r = bl - Al @ x
        dx = lu.solve(np.asarray(r, dtype=np.float64))
        x += dx
        size = float(np.abs(dx).max() / max(float(np.abs(x).max()), 1e-300))
        if size <= tol or size >= last:
            break
        last = size
    return np.asarray(x, dtype=np.float64)


def energy_and_flux(values, duals, vectors, area):
    """Energy tensor ``(1/A) sum d(B_i) . M d(B_j)`` and flux ``(1/A) sum (M d) v^T``."""
    k, _, d = values.shape
    energy = values.reshape(k, -1) @ duals.reshape(k, -1).T / area
    flux = np.einsum("kmi,mj->kij", duals, vectors).reshape(k, d * d) / area
    return energy, flux


def stiff_part_floppy(n_nodes, tail, head, normals, c_normal, c_tangential):
    """Lower bound on the floppy modes of the network of the stiff springs alone.

    Positive when the network is rigid only through its weak springs (e.g. below the
    isostatic coordination number at ``kt << kn``): the case that needs the split solve.
    """
    from .rigidity import floppy_lower_bound

    row_edge, _, _, _, _ = split_springs(normals, c_normal, c_tangential)
    ranks = np.bincount(row_edge, minlength=len(tail))
    return floppy_lower_bound(n_nodes, tail, head, ranks, normals.shape[1])


@dataclass(frozen=True)
class SplitSolution:
    """Exact fluctuations from the split formulation, with their accurate edge values."""

    w: np.ndarray  # (k, n, d)
    values: np.ndarray  # (k, M, d) edge values, stiff components from z
    duals: np.ndarray  # (k, M, d) M_c d_c from the split: s (a . d) a + P d
    residual: float  # backward error of the saddle-point system
    method: str
    factor_seconds: float
    solve_seconds: float
    operator_seconds: float


def exact_fluctuations_split(network, loadings, normals, c_normal, c_tangential, what="network"):
    """Minimise the energy of ``network`` (matrices ``cn nn + ct (I - nn)``) in split form.

    Parameters
    ----------
    network : Network
        Its ``matrices`` must equal ``cn nn^T + ct (I - nn^T)`` for the given normals.
    loadings : (k, d, d) array
    normals : (M, d) array
    c_normal, c_tangential : float or (M,) arrays
        The spring coefficients (stiffnesses for the particle network, compliances for the
        polygon network).
    what : str
        Name of the network in error messages.

    Returns
    -------
    SplitSolution
    """
    from .form import Network

    t_start = time.perf_counter()
    n = network.n_nodes
    d = network.vectors.shape[1]
    k = len(loadings)
    row_edge, row_dir, row_coef, soft, mu = split_springs(normals, c_normal, c_tangential)
    soft_net = Network(
        n_nodes=n,
        tail=network.tail,
        head=network.head,
        vectors=network.vectors,
        matrices=soft / mu,
        area=network.area,
    )
    K_soft = soft_net.operator
    b_soft = soft_net.rhs(loadings)  # (d n, k)
    R = len(row_edge)
    # D_a: row r is a_r . (w[head] - w[tail]) of its contact
    t, h = network.tail[row_edge], network.head[row_edge]
    comp = np.arange(d)
    rows = np.repeat(np.arange(R), 2 * d)
    cols = np.concatenate([d * h[:, None] + comp, d * t[:, None] + comp], axis=1).ravel()
    vals = np.concatenate([row_dir, -row_dir], axis=1).ravel()
    Da = sp.csr_matrix((vals, (rows, cols)), shape=(R, d * n))
    uniform = soft_net.uniform_values(loadings)  # (k, M, d): A v_c
    ea = np.einsum("krd,rd->kr", uniform[:, row_edge], row_dir)  # (k, R)
    # pin the translations of node 0 (of every component root: interpenetrating networks)
    free = network.free_dofs()
    Ks, Df = K_soft[free][:, free], Da[:, free]
    A = sp.bmat([[Ks, Df.T], [Df, sp.diags(-mu / row_coef)]], format="csc")
    rhs = np.concatenate([b_soft[free], -ea.T], axis=0)
    t0 = time.perf_counter()
    try:
        lu = spla.splu(A, permc_spec="COLAMD")
    except RuntimeError as exc:
        raise FloppyNetworkError(
            f"the {what} is singular even with its stiff springs split off ({exc}); "
            "it has zero-energy modes",
            0,
            True,
        ) from None
    t1 = time.perf_counter()
    x = _refine(A, lu, rhs)
    t2 = time.perf_counter()
    r = A @ x - rhs
    a_norm = float(abs(A).sum(axis=1).max())
    denom = a_norm * np.abs(x).max(axis=0) + np.abs(rhs).max(axis=0)
    residual = float((np.abs(r).max(axis=0) / np.where(denom > 0, denom, 1.0)).max())
    if not np.isfinite(x).all():
        raise FloppyNetworkError(
            f"the {what} is singular even with its stiff springs split off", 0, True
        )
    n_free = int(free.sum())
    w = np.zeros((k, n * d))
    w[:, free] = x[:n_free].T
    w = w.reshape(k, n, d)
    z = x[n_free:].T  # (k, R)
    values = network.edge_values(loadings, w)
    # replace the stiff components by their accurate values mu z / s
    current = np.einsum("krd,rd->kr", values[:, row_edge], row_dir)
    corr = (mu * z / row_coef - current)[:, :, None] * row_dir[None]
    np.add.at(values, (slice(None), row_edge), corr)
    # M_c d_c = s (a . d) a + P d, with s (a . d) = mu z exactly
    duals = np.einsum("mij,kmj->kmi", soft, values)
    np.add.at(duals, (slice(None), row_edge), (mu * z)[:, :, None] * row_dir[None])
    return SplitSolution(
        w=w,
        values=values,
        duals=duals,
        residual=residual,
        method="split-superlu",
        factor_seconds=t1 - t0,
        solve_seconds=t2 - t1,
        operator_seconds=t0 - t_start,
    )
