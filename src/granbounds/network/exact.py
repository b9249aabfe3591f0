"""The one exact solve: minimise a network's energy for all loadings at once.

Every case goes through :func:`exact_solution`: one factorisation, all right-hand sides,
the same floppy-mode, accuracy and split-solve checks.

Without rotation (:func:`exact_fluctuations`)
    Pin node 0 (the ``d`` translations); with singular edge matrices (``kt = 0``) the pebble
    game first certifies floppy modes in near-linear time; a failed factor counts them.  At
    extreme spring ratios, if the network of the stiff springs alone is floppy (rigid only
    through the weak springs), the split formulation is solved instead
    (:mod:`granbounds.network.weak`).
With rotation, finite couple weight (:func:`solve_with_rotations`)
    The pinned unknowns of node 0 (:attr:`Network.pinned_components`) and every rotation no
    spring or couple touches (a free spin) are fixed by adding to the diagonal, which keeps
    the node blocks for the fill-reducing ordering.  Zero-energy modes beyond them exist only
    at weight 0 (free rotations: rolling, gear trains) or with ``kt = 0``: the rotation
    unknowns are then regularised by a relative :data:`REGULARISATION`, the solution refined
    against the unregularised operator (the right-hand side is orthogonal to the zero
    modes), and the modes counted.
With rotation, rigid couples (:func:`solve_rigid_couples`, ``k_omega = inf``)
    All rotations equal ``r`` global rotations that no couple resists: the network without
    rotation bordered by them, solved through a Schur complement.
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse.linalg as spla

from ..errors import FloppyNetworkError, SolverError, UnstableError
from .solve import Factor, count_zero_modes, inertia, resolve_method

#: Relative size of the regularisation of the rotation unknowns at zero-energy modes.
REGULARISATION = 1e-10

COUNT_MODES_MAX_UNKNOWNS = 20_000

NO_ROTATION = " that involve no particle rotation"


def _count_floppy(Kp, d):
    """Zero modes of a singular operator: counted where cheap, else at least one."""
    if Kp.shape[0] <= COUNT_MODES_MAX_UNKNOWNS:
        n_zero, at_least = count_zero_modes(Kp, block=d)
        if n_zero:
            return n_zero, at_least
    return 1, True


def _refuse_unstable(Kp, what):
    """Raise UnstableError if the pinned operator ``Kp`` has a negative eigenvalue."""
    n_negative, n_zero = inertia(Kp)
    if n_negative:
        zeros = f" and {n_zero} zero one(s)" if n_zero else ""
        raise UnstableError(
            f"the {what} with the contact forces' geometric stiffness has {n_negative} "
            f"negative eigenvalue(s){zeros} besides the rigid translations: the packing is "
            "mechanically unstable (a state of no energy minimum has no moduli)",
            n_negative,
        )


@dataclass(frozen=True)
class ExactSolution:
    """Exact fluctuations of a network for its loadings, with diagnostics."""

    w: np.ndarray  # (k, n, b)
    residual: float  # max over loadings of the backward error |K w - b| / (|K||w| + |b|)
    method: str
    factor_seconds: float
    solve_seconds: float
    operator_seconds: float = 0.0  # building K and pinning it
    #: zero-energy modes fixed or condensed: ``free_spins``, ``rolling_and_gear``
    zero_modes: dict = field(default_factory=dict)
    #: k_omega = inf: the field with the global rotation held at zero (no rotation at all)
    held: np.ndarray | None = None
    #: the split solve's edge values and duals (accurate stiff components), else None
    values: np.ndarray | None = None
    duals: np.ndarray | None = None
    #: floppy modes of the stiff springs alone (0 unless the ratio is extreme)
    stiff_floppy: int = 0
    #: how many unknowns were solved for
    n_unknowns: int = 0


def exact_fluctuations(
    network, rhs, method="auto", check_floppy=False, what="network", indefinite=False
):
    """Minimise the network energy: solve ``K w = b`` with one node pinned.

    Parameters
    ----------
    network : Network
    rhs : (d n, k) array
    method : str
        Solver back end (see :mod:`granbounds.network.solve`).
    check_floppy : bool
        Look for zero-energy modes besides the translations before factorising (needed
        when some edge matrices are singular, e.g. ``kt = 0``).
    what : str
        Name of the network in error messages.
    indefinite : bool
        The operator may have negative eigenvalues (a prestressed network): where the
        factorisation fails, its inertia tells an unstable network from a floppy one.

    Raises
    ------
    FloppyNetworkError
        The pinned operator is singular: the network has zero-energy modes.
    UnstableError
        ``indefinite`` and the pinned operator has negative eigenvalues.
    """
    t_start = time.perf_counter()
    K = network.operator
    n2 = K.shape[0]
    d = network.dim
    # pin node 0 (the root of every component: interpenetrating networks): removes the d
    # translations, the pinned operator is positive definite
    free = _free(network)
    Kp = K[d:, d:] if free is None else K[free][:, free]
    if check_floppy and n2 > d:
        # the pebble game certifies floppy modes in near-linear time (granbounds.network.rigidity);
        # a zero count is not proof of rigidity (non-generic geometry), the factor checks
        from .rigidity import network_floppy_lower_bound

        n_zero = network_floppy_lower_bound(network)
        if n_zero:
            raise FloppyNetworkError(
                f"the {what} has at least {n_zero} zero-energy (floppy) mode(s) besides the "
                "rigid translations (pebble-game count); its moduli are not determined",
                n_zero,
                True,
            )
    method = resolve_method(method)  # a missing back end is not a floppy network
    t0 = time.perf_counter()
    t_operator = t0 - t_start
    try:
        # nested dissection in 3D: AMD's fill there costs 10-50x the factorisation time
        factor = Factor(Kp, method=method, block=d, ordering="metis" if d == 3 else "amd")
        if check_floppy and factor.near_singular():
            raise SolverError("a pivot of the factor vanishes to round-off")
    except SolverError:
        if indefinite:
            _refuse_unstable(Kp, what)
        n_zero, at_least = _count_floppy(Kp, d)
        more = "at least " if at_least else ""
        raise FloppyNetworkError(
            f"the {what} has {more}{n_zero} zero-energy (floppy) mode(s) besides the rigid "
            "translations; its moduli are not determined",
            n_zero,
            at_least,
        ) from None
    t1 = time.perf_counter()
    x = np.zeros_like(rhs)
    if free is not None:
        x[free] = factor.solve(rhs[free])
    elif n2 > d:
        x[d:] = factor.solve(rhs[d:])
    t2 = time.perf_counter()
    r = K @ x - rhs
    # normwise backward error |r| / (|K| (|x| + |v|) + |b|), with |v| the largest edge
    # vector: b = -D^T M (A v) is a sum of terms of size |K| |v| for a unit loading, so this
    # stays meaningful where b cancels to round-off because the uniform field is already
    # exact (Bravais lattices, where x and b are both of round-off size)
    k_norm = float(abs(K).sum(axis=1).max())
    v_max = float(np.abs(network.vectors).max()) if network.n_edges else 0.0
    denom = k_norm * (np.abs(x).max(axis=0) + v_max) + np.abs(rhs).max(axis=0)
    res = np.abs(r).max(axis=0) / np.where(denom > 0, denom, 1.0)
    k = rhs.shape[1]
    return ExactSolution(
        w=x.T.reshape(k, network.n_nodes, d),
        residual=float(res.max()),
        method=factor.method,
        factor_seconds=t1 - t0,
        solve_seconds=t2 - t1,
        operator_seconds=t_operator,
        n_unknowns=d * network.n_nodes,
    )


def _free(network):
    """The unknowns left after pinning the translations of every component root, or None
    for a connected network (node 0 pinned: the first ``d`` unknowns)."""
    if len(network.component_roots) == 1:
        return None
    return network.free_dofs()


def backward_error(K, x, b):
    """Normwise backward error ``|K x - b| / (|K| |x| + |b|)``, max over the rows of the
    (k, n) fields ``x`` and right-hand sides ``b``."""
    r = x @ K.T - b
    k_norm = float(abs(K).sum(axis=1).max())
    denom = k_norm * np.abs(x).max(axis=1) + np.abs(b).max(axis=1)
    return float((np.abs(r).max(axis=1) / np.where(denom > 0, denom, 1.0)).max())


def count_zero_modes_factored(K, factor, max_modes=256):
    """Zero eigenvalues of the SPSD ``K`` (to 1e-9 of its largest row sum), using the factor
    of the regularised ``K + eps P`` (``0 <= eps P <= 1e-10 scale``).

    The regularisation lifts a zero mode of K to at most ``eps``; the other eigenvalues only
    go up, so the count is that of the eigenvalues of ``K + eps P`` below ``1e-9 scale``:
    the largest eigenvalues of its inverse, found by Lanczos on the factor.
    """
    n = K.shape[0]
    scale = float(abs(K).sum(axis=1).max())
    if n <= 400:
        w = np.linalg.eigvalsh(K.toarray())
        return int((w < 1e-9 * scale).sum()), False
    # Lanczos needs many exact solves: never through an iterative solver
    op = spla.LinearOperator((n, n), matvec=factor.direct().solve, dtype=np.float64)
    k = 8
    while True:
        k = min(k, n - 2)
        mu = spla.eigsh(op, k=k, which="LA", return_eigenvectors=False, tol=1e-6)
        zero = int((mu > 1.0 / (1e-9 * scale)).sum())
        if zero < k or k >= max_modes or k >= n - 2:
            return zero, zero == k
        k *= 4


def factor_or_floppy(A, solver, block, d, what, detail="", indefinite=False):
    """A :class:`~granbounds.network.solve.Factor` of ``A``, or FloppyNetworkError with the
    zero modes counted when the factorisation fails (UnstableError if ``indefinite`` and
    ``A`` has a negative eigenvalue)."""
    try:
        return Factor(A, method=solver, block=block, ordering="metis" if d == 3 else "amd")
    except SolverError:
        if indefinite:
            _refuse_unstable(A, what)
        n_zero, at_least = count_zero_modes(A, block=block)
        more = "at least " if at_least else ""
        raise FloppyNetworkError(
            f"the {what} has {more}{n_zero} zero-energy mode(s) besides the rigid "
            f"translations{detail}; its moduli are not determined",
            n_zero,
            at_least,
        ) from None


def _tangent_lost(net):
    """Some tangential spring is zero or below the round-off of its normal one."""
    if net.springs is None:
        return False
    from .rigidity import LOST_SPRING

    _, cn, ct = net.springs
    return bool((np.abs(np.asarray(ct)) <= LOST_SPRING * np.abs(np.asarray(cn))).any())


def solve_with_rotations(
    net, weight, rhs, solver="auto", count_modes=True, what="network", indefinite=False
):
    """Exact fields of a network with rotation at a finite couple ``weight`` (module
    docstring).

    Parameters
    ----------
    net : Network
        With ``gradient``.
    weight : float
        ``0 <= weight < inf``.
    rhs : (b n, k) array
    count_modes : bool
        Count the zero modes at weight 0 or ``kt = 0`` (a Lanczos run on the factor).

    Returns
    -------
    ExactSolution
    """
    t_start = time.perf_counter()
    n, b, d = net.n_dofs, net.width, net.dim
    diag = np.diagonal(net.node_blocks(weight), axis1=1, axis2=2).ravel()
    scale = float(diag.max()) if n else 1.0
    is_rot = np.zeros(n, bool)
    for j in range(d, b):
        is_rot[j::b] = True
    # a rotation unknown no spring or couple touches: exactly decoupled, fix it at zero
    free_spin = is_rot & (diag <= 1e-14 * scale)
    pin = np.zeros(n)
    pin[net.pinned_dofs] = scale
    pin[free_spin] = scale
    K = net.assemble(weight, diagonal=pin)
    zero_modes = {"free_spins": int(free_spin.sum()), "rolling_and_gear": 0}
    singular = weight == 0 or _tangent_lost(net)
    t0 = time.perf_counter()
    if singular:
        rot = is_rot & ~free_spin
        eps = REGULARISATION * float(np.median(diag[rot])) if rot.any() else 0.0
        reg = net.assemble(weight, diagonal=pin + np.where(rot, eps, 0.0))
        factor = factor_or_floppy(reg, solver, b, d, what, NO_ROTATION, indefinite)
    else:
        factor = factor_or_floppy(K, solver, b, d, what, NO_ROTATION, indefinite)
    t1 = time.perf_counter()
    bk = np.ascontiguousarray(rhs.T)
    bk[:, free_spin] = 0.0
    xk = factor.solve(np.ascontiguousarray(bk.T)).T
    if singular:
        # iterative refinement against the unregularised operator: the right-hand side is
        # orthogonal to the zero modes, so the residual goes to round-off
        for _ in range(8):
            r = bk - xk @ K.T
            if np.abs(r).max() <= 1e-14 * max(np.abs(bk).max(), 1e-300):
                break
            xk = xk + factor.solve(np.ascontiguousarray(r.T)).T
        if count_modes:
            n_zero, at_least = count_zero_modes_factored(K, factor)
            zero_modes["rolling_and_gear"] = int(n_zero)
            if at_least:
                zero_modes["rolling_and_gear_at_least"] = True
        else:
            zero_modes["rolling_and_gear"] = None  # not counted
    t2 = time.perf_counter()
    k = rhs.shape[1]
    return ExactSolution(
        w=xk.reshape(k, net.n_nodes, b),
        residual=backward_error(K, xk, bk),
        method=factor.method,
        factor_seconds=t1 - t0,
        solve_seconds=t2 - t1,
        operator_seconds=t0 - t_start,
        zero_modes=zero_modes,
        n_unknowns=int(n),
    )


def solve_rigid_couples(net, rhs, solver="auto", what="network", indefinite=False):
    """Exact fields at ``k_omega = inf``: translations and ``r`` global rotations ``Omega``.

    The rotations are all equal to ``Omega`` (no couple resists a common rotation, every
    other one is infinitely stiff): the operator of the vector rows bordered by the ``r``
    columns of the common rotations, solved through the Schur complement.  Networks that
    share no contact (interpenetrating ones) rotate apart: ``r`` rotations each.  A direction of
    ``Omega`` that no spring resists (``kt = 0``) is left at zero and counted as a free spin.

    Returns
    -------
    ExactSolution
        With ``held``: the same field with ``Omega`` held at zero (the non-rotating one).
    """
    t_start = time.perf_counter()
    Kf = net.assemble(0.0)
    n, b, d = net.n_dofs, net.width, net.dim
    r = b - d
    k = rhs.shape[1]
    bT = rhs.T
    labels, roots = net.components
    component = np.repeat(labels, b)  # of every unknown
    comp_index = np.arange(n) % b
    kept = comp_index < d
    kept[(b * roots[:, None] + np.arange(d)).ravel()] = False
    pinned = np.flatnonzero(kept)  # the translations left once each component root is pinned
    # every component has its own r common rotations (interpenetrating networks)
    rot = [
        np.flatnonzero((comp_index == d + a) & (component == c))
        for c in range(len(roots))
        for a in range(r)
    ]
    rows = Kf[pinned]
    Kuu = rows[:, pinned].tocsr()
    k_col = np.column_stack([np.asarray(rows[:, ra].sum(axis=1)).ravel() for ra in rot])
    kappa = np.array([[float(Kf[ra][:, rb].sum()) for rb in rot] for ra in rot])
    bu = bT[:, pinned]
    bO = np.column_stack([bT[:, ra].sum(axis=1) for ra in rot])
    if _tangent_lost(net) and len(pinned) and not indefinite:
        n_zero, at_least = count_zero_modes(Kuu, block=d)
        if n_zero:
            raise FloppyNetworkError(
                f"the non-rotating particle network has {'at least ' if at_least else ''}"
                f"{n_zero} zero-energy mode(s) besides the rigid translations",
                n_zero,
                at_least,
            )
    t0 = time.perf_counter()
    plain = what.removeprefix("rotating ")  # the network without its rotations
    factor = factor_or_floppy(Kuu, solver, d, d, f"non-rotating {plain}", "", indefinite)
    t1 = time.perf_counter()
    sol = factor.solve(np.ascontiguousarray(np.column_stack([bu.T, k_col]))).T
    y, z = sol[:k], sol[k:]  # K^-1 b_u (k, n), K^-1 k (r, n)
    schur = kappa - k_col.T @ z.T
    schur = 0.5 * (schur + schur.T)
    # the stiffness a common rotation would meet if every spring resisted it (the round-off
    # of kn n n^T (l x e) is not exactly zero when kt = 0)
    springs = net.springs
    if springs is not None:
        reach = np.einsum("ca,ca->c", net.vectors, net.vectors)
        c_big = np.maximum(np.broadcast_to(springs[1], reach.shape), springs[2])
        reference = float(np.sum(c_big * reach))
    else:
        reference = float(np.abs(schur).max())
    lam, V = np.linalg.eigh(schur)
    free = lam <= 1e-12 * max(reference, 1e-300)
    zero_modes = {"free_spins": int(free.sum()), "rolling_and_gear": 0}
    rhs_o = bO - y @ k_col  # (k, r)
    omega = ((rhs_o @ V[:, ~free]) / lam[~free]) @ V[:, ~free].T
    u = y - omega @ z
    t2 = time.perf_counter()
    x = np.zeros((k, n))
    x[:, pinned] = u
    for a, ra in enumerate(rot):
        x[:, ra] = omega[:, a : a + 1]
    held = np.zeros((k, n))
    held[:, pinned] = y
    # residual of the bordered system [[Kuu, k], [k^T, kappa]] [u; Omega] = [b_u; b_Omega]
    r_u = u @ Kuu.T + omega @ k_col.T - bu
    r_o = u @ k_col + omega @ kappa - bO
    k_norm = float(abs(Kuu).sum(axis=1).max()) + float(np.abs(k_col).max(initial=0.0))
    k_norm = max(k_norm, float(np.abs(kappa).max(initial=0.0)))
    size = np.maximum(np.abs(u).max(axis=1, initial=0.0), np.abs(omega).max(axis=1, initial=0.0))
    rhs_size = np.maximum(np.abs(bu).max(axis=1, initial=0.0), np.abs(bO).max(axis=1, initial=0.0))
    denom = k_norm * size + rhs_size
    res = np.maximum(
        np.abs(r_u).max(axis=1, initial=0.0), np.abs(r_o).max(axis=1, initial=0.0)
    ) / np.where(denom > 0, denom, 1.0)
    return ExactSolution(
        w=x.reshape(k, net.n_nodes, b),
        residual=float(res.max()),
        method=factor.method,
        factor_seconds=t1 - t0,
        solve_seconds=t2 - t1,
        operator_seconds=t0 - t_start,
        zero_modes=zero_modes,
        held=held.reshape(k, net.n_nodes, b),
        n_unknowns=int(len(pinned) + len(roots) * (d + r)),
    )


def _refuse_central_floppy(net, what):
    """FloppyNetworkError before any factorisation where the springs with ``kt`` zero or lost
    to round-off leave translations free (:func:`~granbounds.network.rigidity.
    central_floppy_lower_bound`): as fast at ``kt = 1e-16 kn`` as at ``kt = 0``."""
    from .rigidity import central_floppy_lower_bound

    n_zero = central_floppy_lower_bound(net)
    if n_zero:
        raise FloppyNetworkError(
            f"the {what} has at least {n_zero} zero-energy (floppy) mode(s) besides the rigid "
            f"translations{NO_ROTATION} (pebble-game count: its contacts with kt = 0, or with kt "
            "below the round-off of kn, act as central springs); its moduli are not determined",
            n_zero,
            True,
        )


def exact_solution(
    net,
    loadings,
    weight=0.0,
    method="auto",
    check_floppy=False,
    what="network",
    count_modes=True,
    rhs=None,
    indefinite=False,
):
    """The exact field of ``net`` for ``loadings`` (k, d, d), robust at any spring ratio.

    Parameters
    ----------
    net : Network
    loadings : (k, d, d) array
    weight : float
        Of the rotational part: ``0 <= weight <= inf`` (networks with rotation).
    method : str
        Sparse solver back end (:mod:`granbounds.network.solve`).
    check_floppy : bool
        Look for zero-energy modes besides the translations before factorising (needed
        when some edge matrices are singular, e.g. ``kt = 0``; networks without rotation).
    what : str
        Name of the network in error messages.
    count_modes : bool
        Count the zero modes of a network with rotation at weight 0.
    rhs : (b n, k) array, optional
        ``net.rhs(loadings, weight)`` if already built.
    indefinite : bool
        Edge matrices may be indefinite (the geometric stiffness of contact forces): no
        split solve, and a factorisation that fails is told apart by the inertia
        (UnstableError where the operator has a negative eigenvalue).

    Returns
    -------
    ExactSolution
        With the edge values of the split solve where it was used.
    """
    from .weak import SPLIT_RATIO, exact_fluctuations_split, stiff_part_floppy

    if net.gradient is not None:
        if not indefinite:
            _refuse_central_floppy(net, what)
        if rhs is None:
            rhs = net.rhs(loadings, weight if math.isfinite(weight) else 0.0)
        if not math.isfinite(weight):
            return solve_rigid_couples(net, rhs, method, what, indefinite)
        return solve_with_rotations(net, weight, rhs, method, count_modes, what, indefinite)
    floppy = 0
    split = not indefinite and net.springs is not None and math.isfinite(net.ratio)
    if split and net.ratio > SPLIT_RATIO:
        normals, cn, ct = net.springs
        floppy = stiff_part_floppy(net.n_nodes, net.tail, net.head, normals, cn, ct)
    if floppy:
        ex = exact_fluctuations_split(net, loadings, *net.springs, what)
        return ExactSolution(
            **{f.name: getattr(ex, f.name) for f in dataclasses.fields(ex)},
            stiff_floppy=int(floppy),
            n_unknowns=net.n_dofs,
        )
    t = time.perf_counter()
    if rhs is None:
        rhs = net.rhs(loadings)
    rhs_seconds = time.perf_counter() - t
    ex = exact_fluctuations(net, rhs, method, check_floppy, what, indefinite)
    return ExactSolution(**{**ex.__dict__, "operator_seconds": ex.operator_seconds + rhs_seconds})
