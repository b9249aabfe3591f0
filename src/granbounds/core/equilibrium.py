"""Mechanical equilibrium of frictionless soft particles: forces, Hessian, Newton, projection.

The energy of overlapping particles under a force law (:mod:`.contact_laws`) is
``U = sum_c u(delta_c)``, ``delta_c = r_p + r_q - |l_c|``.  With the normal
``n_c = l_c / |l_c|`` (from ``p`` to ``q``), the contact force ``f_c = u'(delta_c)`` pushes
``q`` along ``n_c`` and ``p`` against it, and the second derivative with respect to the
relative displacement ``u_q - u_p`` is the block (DESIGN.md sec. 10)::

    K_c = kn n n^T - (f_c / |l_c|) (I - n n^T),      kn = u''(delta_c),

assembled as ``[[K, -K], [-K, K]]`` into the sparse Hessian ``H`` (``N d`` x ``N d``).
:func:`newton` solves ``H dx = F`` (``F`` the net forces) until the largest net force is a
small fraction of the mean contact force; rigid translations are removed by pinning one
particle.  Rattlers (fewer than ``d + 1`` force-bearing contacts) must be removed first:
their rows are empty or singular.

Floating point sets a floor under the residual computed from positions: a branch-vector
component is resolved to ``ulp(L)`` of the cell side ``L``, so a contact force to
``kn ulp(L)``, that is to ``ulp(L) / delta`` of itself (relative ``1e-8`` for harmonic disks
at a pressure of ``1e-7``, where ``delta ~ 1e-7 D``).  :func:`project_forces` then gives the
forces of the stored state: the law's forces changed by the least amount (least squares)
that balances every particle to round-off, a change of the size of that floor.

Everything is vectorised over contacts (NumPy, SciPy sparse); the factorisations are
CHOLMOD's (``cvxopt.cholmod``, a Cholesky that fails on an indefinite matrix, which tells
Newton to shift it), SuperLU where CHOLMOD cannot serve.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp
from scipy.sparse.linalg import splu

from . import _jamming_kernels as jk
from .prestress import summed_forces as net_forces

__all__ = [
    "ContactTerms",
    "NewtonResult",
    "contact_terms",
    "hessian",
    "net_forces",
    "newton",
    "pair_candidates",
    "project_forces",
    "unit_normal_matrix",
]


def _lengths(l):
    if l.shape[1] == 2:
        return np.hypot(l[:, 0], l[:, 1])
    return np.sqrt(np.einsum("ij,ij->i", l, l))


def pair_candidates(x, box, rad, skin, cells_per_cutoff=1):
    """Every pair within ``r_p + r_q + skin`` once: ``(p, q, shift)``, ``p <= q``.

    Parameters
    ----------
    x : (N, d) array
        Centres in the cell ``[0, L)``.
    box : (d,) array
    rad : (N,) array
    skin : float

    Returns
    -------
    p, q : (K,) int arrays
    shift : (K, d) int array
        Image of ``q`` seen from ``p``: ``l = x[q] + shift * box - x[p]``.
    """
    start, nbr, off = jk.neighbour_list(x, box, rad, skin, cells_per_cutoff)
    owner = np.repeat(np.arange(len(start) - 1), np.diff(start))
    shift = np.rint(off / box).astype(np.int64)
    # each pair once: p < q, or a particle and its own image with a positive shift
    pos = shift[:, -1] > 0
    for k in range(shift.shape[1] - 2, -1, -1):
        pos = (shift[:, k] > 0) | ((shift[:, k] == 0) & pos)
    keep = (owner < nbr) | ((owner == nbr) & pos)
    return owner[keep], nbr[keep], shift[keep]


@dataclass(frozen=True, eq=False)
class ContactTerms:
    """The touching pairs of a state and their forces and stiffnesses.

    Attributes
    ----------
    p, q : (M,) int arrays
    shift : (M, d) int array
    length : (M,) array
        ``|l_c|``.
    normal : (M, d) array
        ``l_c / |l_c|``.
    overlap, fn, kn : (M,) arrays
        ``delta_c > 0``, ``u'(delta_c)`` and ``u''(delta_c)``.
    energy : float
    """

    p: np.ndarray
    q: np.ndarray
    shift: np.ndarray
    length: np.ndarray
    normal: np.ndarray
    overlap: np.ndarray
    fn: np.ndarray
    kn: np.ndarray
    energy: float = 0.0

    @property
    def mean_force(self):
        return float(self.fn.mean()) if len(self.fn) else 0.0


def contact_terms(x, box, rad, p, q, shift, law):
    """:class:`ContactTerms` of the candidate pairs ``(p, q, shift)`` that overlap."""
    l = x[q] + shift * box - x[p]
    length = _lengths(l)
    overlap = rad[p] + rad[q] - length
    touch = overlap > 0
    p, q, shift, l, length, overlap = (v[touch] for v in (p, q, shift, l, length, overlap))
    rp, rq = rad[p], rad[q]
    fn, kn, _kt = law.evaluate(overlap, rp, rq)
    energy = float(np.sum(law.energy(overlap, rp, rq)))
    return ContactTerms(p, q, shift, length, l / length[:, None], overlap, fn, kn, energy)


def _assemble(n_particles, p, q, blocks):
    """``sum_c B_c^T K_c B_c`` (CSR, ``N d`` square) of the (M, d, d) blocks ``K_c`` acting on
    the relative displacement ``u_q - u_p``."""
    m, dim, _ = blocks.shape
    dof_p = p[:, None] * dim + np.arange(dim)
    dof_q = q[:, None] * dim + np.arange(dim)
    rows, cols, data = [], [], []
    for a, b, sign in ((dof_p, dof_p, 1.0), (dof_q, dof_q, 1.0), (dof_p, dof_q, -1.0),
                       (dof_q, dof_p, -1.0)):  # fmt: skip
        rows.append(np.repeat(a, dim, axis=1).ravel())
        cols.append(np.tile(b, (1, dim)).ravel())
        data.append((sign * blocks).ravel())
    size = n_particles * dim
    matrix = sp.coo_matrix(
        (np.concatenate(data), (np.concatenate(rows), np.concatenate(cols))), shape=(size, size)
    )
    return matrix.tocsr()  # duplicates sum


def hessian(n_particles, terms):
    """The Hessian ``d^2 U / dx^2`` (CSR, ``N d`` square) of the touching pairs ``terms``.

    Blocks ``K_c = kn n n^T - (fn / |l|) (I - n n^T)`` (module docstring).
    """
    n = terms.normal
    dim = n.shape[1]
    nn = np.einsum("ci,cj->cij", n, n)
    geometric = (terms.fn / terms.length)[:, None, None]
    blocks = terms.kn[:, None, None] * nn - geometric * (np.eye(dim) - nn)
    return _assemble(n_particles, terms.p, terms.q, blocks)


def unit_normal_matrix(n_particles, p, q, normal):
    """``A A^T`` (CSR) of the equilibrium matrix ``A`` (``N d`` x ``M``, column ``c`` is
    ``n_c`` at ``q`` and ``-n_c`` at ``p``): blocks ``n n^T``."""
    return _assemble(n_particles, p, q, np.einsum("ci,cj->cij", normal, normal))


def _solve_pinned(matrix, rhs, dim, pin, shift=0.0, definite=False):
    """Solve ``matrix x = rhs`` with particle ``pin``'s ``d`` unknowns fixed at 0.

    ``shift`` adds ``shift * mean(diag)`` to the diagonal (Levenberg-Marquardt).  With
    ``definite`` the matrix must be positive definite: it is factorised by CHOLMOD
    (``cvxopt.cholmod``, supernodal), whose Cholesky factorisation fails on any other
    matrix; else (or should CHOLMOD fail for another reason) by SuperLU.  Returns None when
    the matrix is refused (not positive definite) or singular.
    """
    size = matrix.shape[0]
    free = np.ones(size, bool)
    free[pin * dim : pin * dim + dim] = False
    reduced = matrix[free][:, free].tocsc()
    diag = reduced.diagonal()
    if shift:
        reduced = reduced + sp.diags(shift * float(np.mean(np.abs(diag))) * np.ones(len(diag)))
    out = np.zeros(size)
    if definite:
        solved = _cholesky_solve(reduced, rhs[free])
        if solved is False:
            return None  # not positive definite
        if solved is not None:
            out[free] = solved
            return out if np.all(np.isfinite(out)) else None
    try:
        lu = splu(reduced, permc_spec="MMD_AT_PLUS_A")
    except RuntimeError:  # "Factor is exactly singular"
        return None
    out[free] = lu.solve(rhs[free])
    if not np.all(np.isfinite(out)):
        return None
    return out


def _cholesky_solve(matrix, rhs):
    """``matrix^-1 rhs`` by CHOLMOD; False if ``matrix`` is not positive definite, None if
    CHOLMOD is not at hand."""
    try:
        import cvxopt
        import cvxopt.cholmod as cholmod
    except ImportError:  # pragma: no cover - cvxopt is a dependency
        return None
    low = sp.tril(matrix, format="coo")
    M = cvxopt.spmatrix(low.data, low.row.astype(int), low.col.astype(int), matrix.shape)
    try:
        factor = cholmod.symbolic(M, uplo="L")
        cholmod.numeric(M, factor)
    except ArithmeticError:
        return False
    b = cvxopt.matrix(np.array(rhs, dtype=float))
    cholmod.solve(factor, b)
    return np.array(b).ravel()


@dataclass
class NewtonResult:
    """The state :func:`newton` reached.

    Attributes
    ----------
    x : (N, d) array
    terms : ContactTerms
    residual : float
        ``max_i |F_i| / mean(fn)``.
    iterations : int
    history : list of float
        The residual after each iteration.
    """

    x: np.ndarray
    terms: ContactTerms
    residual: float
    iterations: int
    history: list = field(default_factory=list)


def _wrap(x, box):
    return x - np.floor(x / box) * box


#: Longest Newton step, in mean radii (the line search shortens it further)
TRUST = 0.1
#: Levenberg-Marquardt shifts of the Newton system, in units of the mean diagonal of H
_SHIFTS = (0.0, 1e-10, 1e-8, 1e-6, 1e-5, 1e-4, 1e-3, 1e-2, 1e-1, 1.0, 1e2)


def newton(x, box, rad, law, tol=1e-14, max_iterations=300, skin=None, progress=None):
    """Newton iterations on the sparse Hessian to mechanical equilibrium.

    Each step solves ``(H + mu mean(diag H)) dx = F`` (one particle pinned), ``mu`` the
    least of :data:`_SHIFTS` that makes the matrix positive definite (its Cholesky
    factorisation succeeds: away from a minimum ``H`` may be indefinite, and a Newton step
    would head for a saddle), so that ``dx`` is a descent direction; the step, at most
    :data:`TRUST` mean radii long, is
    halved until it lowers the energy (Armijo) or, where the energy no longer resolves the
    change, ``|F|``.  The iterations stop at ``max |F_i| <= tol mean(fn)``, when no step
    helps or the residual stops falling (the floating-point floor of the module docstring),
    or after ``max_iterations``.

    Parameters
    ----------
    x : (N, d) array
        Centres in the cell; a copy is iterated.
    box : (d,) array
    rad : (N,) array
    law : ContactLaw
        A force law (``evaluate`` and ``energy`` of the overlaps).
    tol : float
    max_iterations : int
    skin : float, optional
        Verlet skin of the candidate pairs (default a tenth of the mean radius); the pairs
        are found again when a particle has moved half of it.
    progress : Task, optional
        Advanced by one per iteration, with the residual as status.

    Returns
    -------
    NewtonResult
    """
    x = _wrap(np.array(x, float), box)
    n, dim = x.shape
    skin = 0.1 * float(np.mean(rad)) if skin is None else float(skin)
    cells = 1 if dim == 2 else 2

    def state(xs, pairs):
        terms = contact_terms(xs, box, rad, *pairs, law)
        force = net_forces(n, terms.p, terms.q, terms.normal, terms.fn)
        return terms, force

    def measure(terms, force):
        mean = terms.mean_force
        norm = np.sqrt(np.einsum("ij,ij->i", force, force))
        return (float(norm.max()) / mean if mean > 0 else 0.0), float(np.sqrt(np.sum(norm**2)))

    pairs = pair_candidates(x, box, rad, skin, cells)
    x_ref = x.copy()
    terms, force = state(x, pairs)
    residual, fnorm = measure(terms, force)
    history = [residual]
    best = residual
    stalled = 0
    iterations = 0
    for iterations in range(1, max_iterations + 1):  # noqa: B007
        if residual <= tol or len(terms.fn) == 0:
            iterations -= 1
            break
        H = hessian(n, terms)
        pin = int(np.argmax(np.bincount(np.r_[terms.p, terms.q], minlength=n)))
        trust = TRUST * float(np.mean(rad))
        step = None
        for mu in _SHIFTS:
            dx = _solve_pinned(H, force.ravel(), dim, pin, mu, definite=True)
            if dx is None:
                continue
            descent = float(force.ravel() @ dx)
            if not descent > 0:
                continue  # H + mu is indefinite along dx: a larger shift
            dx = dx.reshape(n, dim)
            # a step of at most twice the mean overlap, halved until it is accepted
            alpha = min(1.0, trust / float(np.sqrt(np.max(np.sum(dx * dx, axis=1)))))
            for _halving in range(12):
                trial = x + alpha * dx
                t_terms, t_force = state(trial, pairs)
                t_res, t_norm = measure(t_terms, t_force)
                change = t_terms.energy - terms.energy
                flat = abs(change) <= 1e-10 * abs(terms.energy)
                if change < -1e-4 * alpha * descent or (flat and t_norm < fnorm):
                    step = (trial, t_terms, t_force, t_res, t_norm)
                    break
                alpha *= 0.5
            if step is not None:
                break
        if step is None:
            iterations -= 1
            break  # no step lowers the energy or |F|: the floating-point floor
        trial, t_terms, t_force, t_res, t_norm = step
        x, terms, force, residual, fnorm = trial, t_terms, t_force, t_res, t_norm
        history.append(residual)
        if progress is not None:
            progress.set_status(f"|F|max/f {residual:.1e}")
            progress.update(1)
        # Newton halves the residual at least once it converges: three steps that do not,
        # at a small residual, are the floating-point floor (sixty at larger ones: contacts
        # opening and closing, or shifted steps far from the minimum)
        stalled = stalled + 1 if residual > 0.5 * best else 0
        best = min(best, residual)
        if stalled >= (3 if residual < 1e-6 else 60):
            break
        moved = np.max(np.sum((x - x_ref) ** 2, axis=1))
        if moved > (0.5 * skin) ** 2:
            x = _wrap(x, box)
            pairs = pair_candidates(x, box, rad, skin, cells)
            x_ref = x.copy()
            terms, force = state(x, pairs)
            residual, fnorm = measure(terms, force)
    return NewtonResult(_wrap(x, box), terms, residual, iterations, history)


def project_forces(n_particles, p, q, normal, fn, rounds=2):
    """The least change of the forces ``fn`` that balances every particle.

    ``fn + dfn`` with ``A dfn = -A fn`` and ``|dfn|`` least: ``dfn = -A^T y``,
    ``(A A^T) y = A fn`` (``A`` the equilibrium matrix of :func:`unit_normal_matrix`), one
    particle pinned; ``rounds`` passes remove the round-off of the first.

    Returns
    -------
    fn : (M,) array
    change : float
        ``max |dfn| / mean(fn)``.
    """
    fn0 = np.array(fn, float)
    fn = fn0.copy()
    dim = normal.shape[1]
    if len(fn) == 0:
        return fn, 0.0
    AAt = unit_normal_matrix(n_particles, p, q, normal)
    pin = int(np.argmax(np.bincount(np.r_[p, q], minlength=n_particles)))
    for _ in range(rounds):
        residual = net_forces(n_particles, p, q, normal, fn).ravel()
        y = _solve_pinned(AAt, residual, dim, pin, definite=True)
        if y is None:
            y = _solve_pinned(AAt, residual, dim, pin, 1e-12)
        if y is None:  # pragma: no cover - a floppy frictionless network is not jammed
            break
        y = y.reshape(n_particles, dim)
        fn = fn - np.einsum("ci,ci->c", normal, y[q] - y[p])
    return fn, float(np.max(np.abs(fn - fn0)) / np.mean(fn0))
