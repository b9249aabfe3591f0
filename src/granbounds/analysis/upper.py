"""The upper side of an analysis: compatible fields of the particle network (eq. 7).

Every field of the particle network (displacement fluctuations, and rotations where
particles rotate) is compatible, so its energy bounds the strain-controlled stiffness from
above (eq. 7, minimum potential energy).  Two are built for every loading, in every
dimension and with or without rotation:

``uniform_strain``
    ``u = 0`` (eq. 9).  With rotation, one common rotation ``omega_p = Omega`` chosen to
    minimise the energy (a common rotation costs no couple, so the bound does not depend on
    ``k_omega``; with ``Omega = 0`` it is the paper's eq. 9 field, never better).
``local_upper``
    Local adjustment (eq. 21): every particle solves its own ``b x b`` problem (``b = d``,
    or ``d + r`` with rotation; the rotations held at the common value at ``k_omega = inf``)
    with its neighbours held at the uniform field, one block-Jacobi step; the bound is the
    energy of the field with all particles adjusted at once.  Should the adjusted field of
    some modulus ever exceed the uniform one, the best field in the span of the common
    rotations and the local corrections (a Ritz step, which contains both, so
    ``uniform_strain >= local_ritz >= exact_strain`` is a theorem) is reported instead and
    ``diagnostics["local_upper_field"]`` says so.  With rotation the Ritz field's moduli are
    always reported (``diagnostics["local_ritz"]``).
"""

from __future__ import annotations

import math

import numpy as np

from ..core.tensors import strain_modulus


def span_energies(net, weight, base, directions):
    """Energy forms of the fields ``base_i + sum_k a_ki dir_k`` (edge values).

    Returns ``(H_bb, H_db, H_dd)`` with the energy tensor of coefficients ``a`` (m, k)
    ``H_bb + a^T H_db + H_db^T a + a^T H_dd a``.
    """
    H_dd = net.energy(directions, weight, other=directions)
    H_db = net.energy(directions, weight, other=base)
    H_bb = net.energy(base, weight)
    return H_bb, H_db, H_dd


def span_tensor(H, coef):
    """(k, k) energy tensor of the span fields with coefficients ``coef`` (m, k)."""
    H_bb, H_db, H_dd = H
    T = H_bb + coef.T @ H_db + H_db.T @ coef + coef.T @ H_dd @ coef
    return 0.5 * (T + T.T)


def ritz_coefficients(H, rtol=1e-12):
    """(m, k) coefficients of the least-energy span fields (pseudo-inverse: directions of
    round-off zero energy are dropped, their coefficient is arbitrary)."""
    H_bb, H_db, H_dd = H
    lam, V = np.linalg.eigh(H_dd)
    scale = max(float(np.abs(lam).max(initial=0.0)), float(np.abs(np.diag(H_bb)).max()), 1e-300)
    keep = lam > rtol * scale
    return -(V[:, keep] / lam[keep]) @ (V[:, keep].T @ H_db)


def common_rotations(net):
    """(r, n, b) fields turning every particle by the same unit rotation about each axis."""
    n, b, d = net.n_nodes, net.width, net.dim
    out = np.zeros((b - d, n, b))
    for a in range(b - d):
        out[a, :, d + a] = 1.0
    return out


def upper_fields(net, weight, loadings, rhs):
    """Node fields of ``uniform_strain`` and ``local_upper`` for ``loadings`` (module
    docstring).

    Parameters
    ----------
    net : Network
        The particle network (with or without rotation).
    weight : float
        The couple stiffness ``k_omega`` (``inf``: rotations held at the common value).
    loadings : (k, d, d) array
    rhs : (b n, k) array
        ``net.rhs(loadings, weight)``.

    Returns
    -------
    fields : dict
        ``uniform``, ``adjusted``, ``ritz`` -> (k, n, b) node fields (``ritz`` only with
        rotation, or where the adjusted field is worse than the uniform one).
    diagnostics : dict
    """
    k = len(loadings)
    b = rhs.T.reshape(k, net.n_nodes, net.width)
    if net.gradient is None:
        w = net.local_adjustment(rhs)
        zero = np.zeros_like(w)
        return {"uniform": zero, "adjusted": w}, {}
    # the best common rotation of every loading: a Ritz step on the uniform field
    common = common_rotations(net)
    d_load = net.uniform_values(loadings)
    d_common = net.edge_values(None, common)
    omega = ritz_coefficients(span_energies(net, weight, d_load, d_common))  # (r, k)
    uniform = np.einsum("ak,anb->knb", omega, common)
    # one block-Jacobi step from it (rotations frozen at the common value at k_omega = inf)
    residual = b - _apply(net, weight, uniform)
    frozen = range(net.dim, net.width) if not math.isfinite(weight) else None
    step = net.local_step(residual, weight, frozen=frozen)
    directions = np.concatenate([common, step])
    H = span_energies(net, weight, d_load, net.edge_values(None, directions))
    coef = ritz_coefficients(H)
    ritz = np.einsum("mk,mnb->knb", coef, directions)
    fields = {"uniform": uniform, "adjusted": uniform + step, "ritz": ritz}
    return fields, {"common_rotation": omega, "ritz_coefficients": coef}


def _apply(net, weight, x):
    """``K x`` of node fields (k, n, b), as (k, n, b)."""
    K = net.assemble(weight if math.isfinite(weight) else 0.0)
    k = len(x)
    return (x.reshape(k, -1) @ K.T).reshape(x.shape)


def choose_local(E_uniform, E_adjusted, named):
    """Whether the adjusted field's modulus exceeds the uniform one's for some named loading
    (the energies are over the loadings of ``named``: name -> (kind, row))."""
    for _, i in named.values():
        if E_adjusted[i, i] > E_uniform[i, i]:
            return True
    return False


def strain_values(C, loadings):
    """name -> strain-controlled modulus of ``C`` for flattened ``loadings`` (name -> (kind,
    e))."""
    return {name: strain_modulus(C, kind, e) for name, (kind, e) in loadings.items()}
