"""Group averages of the contact fields (sec. 6.2 of the paper, eq. 26), in 2D and 3D.

Contacts are grouped by the orientation ``theta`` of their normal in ``[0, pi)`` (a contact
and its reverse ``q -> p`` have normals ``n`` and ``-n``, the same group; the normal and
tangential components ``Delta.n``, ``Delta.t``, ``f.n``, ``f.t`` do not change under the
reversal).  Per group the mean normal and tangential relative displacement and force are
compared with the generalised uniform fields ``Delta = zeta E l`` and ``f = xi sigma h``
(eq. 26), with ``zeta`` and ``xi`` fitted separately for the normal and the tangential
components.

In 3D (spheres) contacts are grouped by the angle ``theta`` in ``[0, pi/2]`` between the
contact normal and the principal axis ``a`` of an axisymmetric loading (the normal taken as
``+-n`` with ``n . a >= 0``: a contact and its reverse are one group), in groups of equal
solid angle, i.e. of equal width in ``cos theta``; the tangential component is the
meridional one, along ``e_theta``.  The 3D uniform-stress field is the minimum-norm
equilibrated force field (weights ``kn``, :mod:`granbounds.network.statics`): there are no
polygon vectors ``h`` in 3D.  Both dimensions share the binning rule (groups of equal measure
on the sphere of directions ``S^(d-1)``), the group means and the fits.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .moduli import solve_fields
from .statistics_common import (
    StatisticsError,
    _jsonable,
    _loading,
    _prepare,
    _short,
    _stress,
)

# --------------------------------------------------------------------------------------------
# group averages, sec. 6.2
# --------------------------------------------------------------------------------------------
#: Relative size below which the prediction of a component counts as zero (no fit).
NULL_PREDICTION = 1e-20


def orientation_bins(normals, n_bins, axis=None):
    """Group index of each contact by its normal orientation: groups of equal solid angle.

    2D: the orientation ``theta`` of ``n`` in ``[0, pi)`` (``n`` and ``-n`` are one
    orientation), groups of equal width ``pi / n_bins``; group ``k`` is
    ``[k pi / n_bins, (k + 1) pi / n_bins)``.

    3D: the angle ``theta`` in ``[0, pi/2]`` between the axis ``a`` and the normal taken as
    ``+-n`` with ``n . a >= 0``, groups of equal width ``1 / n_bins`` in ``cos theta``;
    group ``k`` is ``1 - (k + 1) / n_bins < cos theta <= 1 - k / n_bins``.  The zone
    ``theta_1 < theta < theta_2`` of the unit sphere has solid angle
    ``2 pi (cos theta_1 - cos theta_2)`` on each side, so these groups have equal solid
    angle ``4 pi / n_bins`` (both signs of ``n``): an isotropic network puts the same
    expected number of contacts ``M / n_bins`` in each.  Groups of equal width in
    ``theta`` would hold counts ``~ sin theta``, nearly empty near the axis.  In both
    dimensions the groups have equal measure on the sphere of directions.

    Parameters
    ----------
    normals : (M, d) array
    n_bins : int
    axis : (3,) array, optional
        3D only: the loading axis ``a`` (normalised here; default ``e_3``).

    Returns
    -------
    index : (M,) int array in ``[0, n_bins)``
    theta : (M,) array, the orientation (2D, in ``[0, pi)``) or the angle to the axis (3D,
        in ``[0, pi/2]``)
    """
    normals = np.asarray(normals, float)
    if normals.ndim != 2 or normals.shape[1] not in (2, 3):
        raise StatisticsError(f"normals must be an (M, 2) or (M, 3) array, got {normals.shape}")
    if normals.shape[1] == 2:
        if axis is not None:
            raise StatisticsError("axis is for 3D normals only (2D groups by orientation)")
        theta = np.mod(np.arctan2(normals[:, 1], normals[:, 0]), np.pi)
        theta[theta >= np.pi] = 0.0  # mod of -1e-20 rounds to pi, the same orientation as 0
        index = np.minimum((theta * (n_bins / np.pi)).astype(np.int64), n_bins - 1)
        return index, theta
    a = _unit_axis(axis)
    cos = np.minimum(np.abs(normals @ a), 1.0)
    index = np.minimum(((1.0 - cos) * n_bins).astype(np.int64), n_bins - 1)
    return index, np.arccos(cos)


def _unit_axis(axis):
    a = np.array([0.0, 0.0, 1.0]) if axis is None else np.asarray(axis, float).reshape(-1)
    norm = float(np.linalg.norm(a)) if a.shape == (3,) else 0.0
    if not (np.isfinite(norm) and norm > 0):
        raise StatisticsError(f"axis must be a nonzero finite 3-vector, got {axis!r}")
    return a / norm


def orientation_edges(n_bins, dim=2):
    """``(edges, centres)`` of the groups of :func:`orientation_bins` (radians).

    3D: ``theta_k = arccos(1 - k / n_bins)``; the centre of a group is the angle of the
    middle of its ``cos theta`` range (half its solid angle on either side).
    """
    if dim == 2:
        edges = np.linspace(0.0, np.pi, n_bins + 1)
        return edges, 0.5 * (edges[1:] + edges[:-1])
    k = np.arange(n_bins + 1)
    edges = np.arccos(np.clip(1.0 - k / n_bins, -1.0, 1.0))
    return edges, np.arccos(1.0 - (k[:-1] + 0.5) / n_bins)


def loading_axis(E):
    """Principal axis of a 3x3 loading and whether the loading is axisymmetric about it.

    The eigenvector of the deviatoric part of ``(E + E^T) / 2`` whose eigenvalue lies
    farthest from the mean of the other two (``e_3`` of ``diag(-1/2, -1/2, 1)``); an
    isotropic loading (``K``) has no preferred axis and gets ``e_3``.  The sign is chosen
    so that the largest component is positive.

    Returns
    -------
    axis : (3,) array
    axisymmetric : bool
        The other two eigenvalues are equal (to ``1e-9`` of the largest).
    """
    S = 0.5 * (np.asarray(E, float) + np.asarray(E, float).T)
    dev = S - np.trace(S) / 3.0 * np.eye(3)
    w, V = np.linalg.eigh(dev)
    scale = float(np.abs(w).max())
    if not scale > 1e-12 * max(float(np.abs(S).max()), 1e-300):
        return np.array([0.0, 0.0, 1.0]), True
    others = (w.sum() - w) / 2.0
    gap = np.abs(w - others)
    i = int(np.argmax(np.round(gap / scale, 9)))
    a = V[:, i]
    a = a if a[np.argmax(np.abs(a))] > 0 else -a
    rest = np.delete(w, i)
    return a, bool(abs(rest[0] - rest[1]) <= 1e-9 * scale)


def meridional_frame(normals, axis):
    """``(s, e_theta, e_phi)``: the 3D frame of the tangential components.

    ``s = sign(n . a)`` (``+1`` on the equator) turns each normal into ``n' = s n`` with
    ``n' . a >= 0``, the orientation :func:`orientation_bins` groups by; ``e_theta`` is the
    meridional unit vector ``(cos theta n' - a) / sin theta`` (in the plane of ``n'`` and
    ``a``, towards the equator) and ``e_phi = n' x e_theta`` the azimuthal one.  A vector
    ``v`` of the contact has components ``v . n`` and ``s v . e_theta``, ``s v . e_phi``:
    the same for the contact and its reverse (``v -> -v``, ``n -> -n``).  For a normal
    along the axis (``sin theta < 1e-9``) ``e_theta`` is any fixed direction normal to
    ``a``.

    Returns
    -------
    s : (M,) array of +-1
    e_theta, e_phi : (M, 3) arrays
    """
    a = _unit_axis(axis)
    c = normals @ a
    s = np.where(c < 0, -1.0, 1.0)
    n1 = s[:, None] * normals
    cos = np.abs(c)
    e = n1 * cos[:, None] - a
    sin = np.linalg.norm(e, axis=1)
    fallback = np.eye(3)[int(np.argmin(np.abs(a)))]
    fallback = fallback - (fallback @ a) * a
    fallback /= np.linalg.norm(fallback)
    polar = sin < 1e-9
    e_theta = np.where(polar[:, None], fallback, e / np.where(polar, 1.0, sin)[:, None])
    return s, e_theta, np.cross(n1, e_theta)


def _group_means(index, values, n_bins):
    """Per-group means of ``values`` (M,); NaN in an empty group."""
    count = np.bincount(index, minlength=n_bins)
    total = np.bincount(index, weights=values, minlength=n_bins)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(count > 0, total / np.maximum(count, 1), np.nan)


def amplitude(count, observed, predicted, scale):
    """Least-squares amplitude ``a`` of ``observed ~ a * predicted`` over the groups.

    ``a = sum_k n_k o_k p_k / sum_k n_k p_k^2`` with ``n_k`` the number of contacts of group
    ``k`` and ``o_k``, ``p_k`` the group averages: the least-squares fit of the group-average
    curve, each group weighted by the contacts it represents (empty groups drop out).  For the
    uniform field ``o = p`` and ``a = 1`` exactly.

    Returns None where the prediction vanishes (``sum n p^2 <= NULL_PREDICTION * scale``,
    e.g. the tangential component under isotropic compression), as the ratio is undefined.
    """
    keep = count > 0
    n, o, p = count[keep], observed[keep], predicted[keep]
    den = float(np.sum(n * p * p))
    if not den > NULL_PREDICTION * scale:
        return None
    return float(np.sum(n * o * p)) / den


def _nan_array(v):
    return np.array([np.nan if x is None else x for x in v], float)


@dataclass(frozen=True, eq=False)
class GroupAverages:
    """Group averages of the contact fields of one loading, and the amplitudes of eq. (26).

    Attributes
    ----------
    loading : str
        Name of the loading (2D: ``"K"``, ``"G_pure"``, ``"G_simple"``; 3D: those of
        :func:`loadings_3d`) or ``"custom"``.
    strain : (d, d) array
        Displacement gradient ``E`` prescribed on the particle network.
    stress : (d, d) array
        ``sigma``, the average stress of the exact solution for ``E``, prescribed on the
        polygon network (2D) or on the equilibrated force fields (3D), so that both sides
        describe the same loading.
    theta : (n_bins,) array
        Group centres (radians): the normal orientation in ``[0, pi)`` (2D), the angle of the
        normal to ``axis`` in ``[0, pi/2]`` at the middle of the group's ``cos theta`` range
        (3D).
    edges : (n_bins + 1,) array
        Group edges in ``theta`` (3D: ``arccos(1 - k / n_bins)``, equal solid angle).
    bins : dict of (n_bins,) arrays
        ``"count"``: contacts per group (they sum to the number of contacts);
        ``"El_n"``, ``"El_t"``: the uniform strain field ``E l`` (eq. 9);
        ``"Delta_n_exact"``, ``"Delta_t_exact"``, ``"Delta_n_local"``, ``"Delta_t_local"``:
        relative displacements of the exact and local-adjustment (eq. 21) particle fields;
        ``"sigma_h_n"``, ``"sigma_h_t"``: the uniform stress field, ``sigma h`` (eq. 10)
        in 2D, the minimum-norm equilibrated forces (weights ``kn``) of stress ``sigma`` in
        3D (on a Bravais lattice ``V sigma F^-1 kn l`` with ``F = sum kn l l^T``: ``h``
        becomes ``V F^-1 kn l``, with ``sum_c h_c l_c^T = V I`` as in 2D);
        ``"f_n_exact"``, ``"f_t_exact"``, ``"f_n_local"``, ``"f_t_local"``: forces of the
        exact and lower-bound trial fields (2D: the polygon network, eqs. 23, 24; 3D: the
        exact forces ``S Delta_exact``, which by duality are the stress-controlled
        solution for ``sigma``, and the local-adjustment forces projected onto
        equilibrium and improved by a Ritz step, the field of the 3D ``local_lower``
        bound); 2D also ``"f_n_exact_particles"``, ``"f_t_exact_particles"``: forces
        ``S Delta`` of the exact particle field (the same as ``f_exact`` by duality, up to
        round-off).  3D also the azimuthal components ``"El_a"``, ``"Delta_a_exact"``,
        ``"Delta_a_local"``, ``"sigma_h_a"``, ``"f_a_exact"``, ``"f_a_local"`` (zero for
        ``E l`` under an axisymmetric loading; they average to zero in an isotropic
        packing).  ``_n`` is the component along the contact normal ``n``, ``_t`` along
        ``t = rot90(n)`` (2D) or the meridian ``e_theta`` (3D, :func:`meridional_frame`);
        an empty group holds NaN (``None`` in :meth:`to_dict`).
    zeta, xi : dict
        ``{"exact": {"n": .., "t": ..}, "local": {..}, "uniform": {..}}`` (2D ``xi`` also
        has ``"exact_particles"``): amplitudes of eq. (26) from :func:`amplitude`,
        ``zeta_n`` fitting ``Delta_n`` to ``(E l)_n``, ``zeta_t`` ``Delta_t`` to
        ``(E l)_t``, ``xi_n`` ``f_n`` to ``(sigma h)_n``, ``xi_t`` ``f_t`` to
        ``(sigma h)_t``.  ``"uniform"`` is 1 by construction; a component whose prediction
        vanishes is None.
    n_contacts : int
    diagnostics : dict
        Residuals of the exact solves (and in 3D of equilibrium), the largest difference of
        the two exact forces (2D), whether the loading is axisymmetric (3D).
    dim : int
    axis : (3,) array or None
        The loading axis the 3D groups are measured from (:func:`loading_axis`).
    """

    loading: str
    strain: np.ndarray
    stress: np.ndarray
    theta: np.ndarray
    edges: np.ndarray
    bins: dict
    zeta: dict
    xi: dict
    n_contacts: int
    diagnostics: dict = field(default_factory=dict)
    dim: int = 2
    axis: np.ndarray | None = None

    def __repr__(self):
        z, x = self.zeta.get("exact", {}), self.xi.get("exact", {})
        where = "orientation" if self.dim == 2 else "equal-solid-angle"
        return (
            f"GroupAverages({self.dim}D {self.loading}: {self.n_contacts} contacts in "
            f"{len(self.theta)} {where} groups, exact zeta_n {_short(z.get('n'))} zeta_t "
            f"{_short(z.get('t'))} xi_n {_short(x.get('n'))} xi_t {_short(x.get('t'))})"
        )

    def to_dict(self):
        """Plain numbers and lists (NaN as None), ready for :func:`json.dumps`."""
        return _jsonable(
            {
                "loading": self.loading,
                "dim": self.dim,
                "axis": self.axis,
                "binning": "equal width in theta"
                if self.dim == 2
                else "equal solid angle (equal width in cos theta)",
                "strain": self.strain,
                "stress": self.stress,
                "n_bins": len(self.theta),
                "theta": self.theta,
                "edges": self.edges,
                "bins": self.bins,
                "zeta": self.zeta,
                "xi": self.xi,
                "n_contacts": self.n_contacts,
                "diagnostics": self.diagnostics,
            }
        )

    @classmethod
    def from_dict(cls, d):
        """The inverse of :meth:`to_dict` (None back to NaN in the group arrays)."""
        try:
            return cls(
                loading=d["loading"],
                strain=np.asarray(d["strain"], float),
                stress=np.asarray(d["stress"], float),
                theta=np.asarray(d["theta"], float),
                edges=np.asarray(d["edges"], float),
                bins={
                    k: np.asarray(v, np.int64) if k == "count" else _nan_array(v)
                    for k, v in d["bins"].items()
                },
                zeta=d["zeta"],
                xi=d["xi"],
                n_contacts=int(d["n_contacts"]),
                diagnostics=d.get("diagnostics", {}),
                dim=int(d.get("dim", 2)),
                axis=None if d.get("axis") is None else np.asarray(d["axis"], float),
            )
        except (KeyError, TypeError, ValueError) as exc:
            raise StatisticsError(f"not a GroupAverages record: {exc!r}") from None


def _amplitudes(bins, count, xi_kinds):
    """zeta and xi (eq. 26) of the group averages ``bins`` (:func:`amplitude`)."""

    def fit(prefix, predicted, kind):
        scale = float(
            np.nansum(count * (bins[f"{predicted}_n"] ** 2 + bins[f"{predicted}_t"] ** 2))
        )
        out = {}
        for comp in ("n", "t"):
            obs = (
                bins[f"{predicted}_{comp}"]
                if kind == "uniform"
                else bins[f"{prefix}_{comp}_{kind}"]
            )
            out[comp] = amplitude(count, obs, bins[f"{predicted}_{comp}"], scale)
        return out

    zeta = {k: fit("Delta", "El", k) for k in ("exact", "local", "uniform")}
    xi = {k: fit("f", "sigma_h", k) for k in xi_kinds}
    return zeta, xi


def group_averages(assembly, loading, n_bins=18, solver="auto", axis=None):
    """Group averages of relative displacements and forces by contact orientation (sec. 6.2).

    The particle network is loaded by the displacement gradient ``E`` of ``loading``
    (exact and local-adjustment relative displacements ``Delta``, eqs. 20, 21); the force
    side by the stress ``sigma`` of the exact solution of the same loading: in 2D the
    polygon network (``solve_fields(a, sigma, "polygons")``: exact and local-adjustment
    forces ``f``, eqs. 23, 24); in 3D, which has no polygons, the equilibrated force fields
    of :mod:`granbounds.network.statics` (the minimum-norm field of ``sigma``, weights
    ``kn``, in the role of ``sigma h``; the projected local-adjustment forces with their
    Ritz step; the exact forces ``S Delta_exact``).  Contacts are grouped by normal
    orientation (:func:`orientation_bins`: 2D by ``theta`` in ``[0, pi)``, 3D by the angle
    to the loading axis in groups of equal solid angle), and per group the mean normal and
    tangential components are fitted to the generalised uniform fields (eq. 26)::

        Delta_n = zeta_n (E l)_n     Delta_t = zeta_t (E l)_t
        f_n     = xi_n (sigma h)_n   f_t     = xi_t (sigma h)_t

    each amplitude by the count-weighted least-squares ratio of group averages
    (:func:`amplitude`): ``zeta_n = sum_k n_k <Delta_n>_k <(E l)_n>_k / sum_k n_k
    <(E l)_n>_k^2`` over the groups k with ``n_k`` contacts, and likewise for the others.
    This fits the group-average curves the paper compares (its Fig. 6 plots the four
    amplitudes against lambda for Gamma = 5 in shear); it is not a fit contact by contact,
    which would weigh the scatter within a group as well.  ``zeta = xi = 1`` for the uniform
    fields (eqs. 9, 10).  With groups of equal solid angle (3D) an isotropic network gives
    every group the same expected count, so the fit weighs all directions of the sphere
    alike, as the integral over directions of the continuum picture does.

    Parameters
    ----------
    assembly : Assembly
        2D or 3D.  Rattlers and detached clusters are removed first.
    loading : str or (d, d) array
        2D: ``"K"``, ``"G_pure"``, ``"G_simple"`` (eq. 25); 3D: ``"K"``, ``"G_axial"``
        (``diag(-1/2, -1/2, 1)``, the axisymmetric shear: the 3D analogue of Fig. 6) or
        the axis shears (:func:`loadings_3d`); or a displacement gradient.  Under
        compression ``(E l)_t = l.t = 0`` for disks and spheres, so ``zeta_t`` is None;
        ``(sigma h)_t`` is small but not zero, so ``xi_t`` is a number, of little meaning
        there.
    n_bins : int
        Number of orientation groups (2D: in ``[0, pi)``; 3D: in ``cos theta``).
    solver : str
        Sparse solver back end.
    axis : (3,) array, optional
        3D: the axis the angle ``theta`` is measured from; default :func:`loading_axis`
        of ``E`` (``e_3`` for ``"K"`` and ``"G_axial"``).  For a loading that is not
        axisymmetric about it the groups mix azimuths whose uniform fields differ; the
        fits still compare like with like, ``diagnostics["axisymmetric"]`` says so.

    Returns
    -------
    GroupAverages

    Raises
    ------
    StatisticsError
        Bad loading, axis or ``n_bins``, or ``kt = 0`` somewhere (no polygon network in 2D,
        no finite complementary energy in 3D).
    TopologyError, FloppyNetworkError
    """
    n_bins = int(n_bins)
    if n_bins < 1:
        raise StatisticsError(f"n_bins must be a positive integer, got {n_bins}")
    if assembly.dim == 3:
        return _group_averages_3d(assembly, loading, n_bins, solver, axis)
    if axis is not None:
        raise StatisticsError("axis is for 3D assemblies only (2D groups by orientation)")
    name, E = _loading(loading)
    pruned, removal, faces = _prepare(assembly)
    prim = solve_fields(pruned, E, "particles", solver=solver, faces=faces)
    sigma = _stress(prim)
    dual = solve_fields(pruned, sigma, "polygons", solver=solver, faces=faces)

    n = pruned.normals
    t = pruned.tangents
    index, _ = orientation_bins(n, n_bins)
    count = np.bincount(index, minlength=n_bins)

    def components(v):
        return np.einsum("ca,ca->c", v, n), np.einsum("ca,ca->c", v, t)

    per_contact = {}
    per_contact["El_n"], per_contact["El_t"] = components(prim.values["uniform"])
    per_contact["sigma_h_n"], per_contact["sigma_h_t"] = components(dual.values["uniform"])
    for kind in ("exact", "local"):
        per_contact[f"Delta_n_{kind}"], per_contact[f"Delta_t_{kind}"] = components(
            prim.values[kind]
        )
        per_contact[f"f_n_{kind}"], per_contact[f"f_t_{kind}"] = components(dual.values[kind])
    per_contact["f_n_exact_particles"], per_contact["f_t_exact_particles"] = components(
        prim.duals["exact"]
    )
    f_scale = max(float(np.abs(prim.duals["exact"]).max()), 1e-300)
    diagnostics = {
        "residual_particles": prim.residual,
        "residual_polygons": dual.residual,
        "exact_force_difference": float(
            np.abs(prim.duals["exact"] - dual.values["exact"]).max() / f_scale
        ),
        "removed": removal.to_dict(),
    }
    kinds = ("exact", "local", "uniform", "exact_particles")
    return _grouped(name, E, sigma, index, count, per_contact, kinds, pruned, diagnostics)


def contact_fields_3d(assembly, E, solver="auto"):
    """Relative displacements and forces of one loading on a 3D network, per contact.

    The particle network under the displacement gradient ``E``: the uniform (eq. 9),
    exact (eq. 20) and local-adjustment (eq. 21) relative displacements; the exact forces
    ``S Delta_exact`` and their mean stress ``sigma``; for that ``sigma`` the minimum-norm
    equilibrated forces (weights ``kn``: the 3D uniform-stress field) and the projected
    local-adjustment forces improved by the Ritz step of
    :func:`granbounds.analysis.moduli.analyze` (the ``local_lower`` field): the complementary
    energy ``(1/V) sum f . C f`` of these two is ``sigma : D_trial : sigma`` of the
    ``uniform_stress`` and ``local_lower`` compliances.

    Parameters
    ----------
    assembly : Assembly
        3D, ``kt > 0`` on every contact; rattlers and detached clusters are removed here.
    E : (3, 3) array

    Returns
    -------
    dict
        ``assembly`` (the pruned one), ``removal``, ``stress`` (3, 3), ``Delta`` and ``f``:
        dicts ``"uniform"``, ``"exact"``, ``"local"`` -> (M, 3) arrays; ``residual`` (exact
        solve), ``equilibrium_residual`` (of the two equilibrated fields).
    """
    from ..core.tensors import unit_loadings
    from ..network.exact import exact_fluctuations
    from ..network.particles import particle_network
    from ..network.rigidity import check_spanning as _check_spanning
    from ..network.springs import contact_matrices
    from ..network.statics import EquilibriumProjector, field_energies, ritz_lower

    pruned, removal = assembly.without_rattlers()
    kn, kt = pruned.contact_stiffness()
    if not (kt > 0).all():
        c = int(np.argmax(~(kt > 0)))
        raise StatisticsError(
            f"kt = {kt[c]} on contact {c} (of the assembly without rattlers): the "
            "equilibrated force fields (eq. 8) need a finite compliance 1/kt > 0 on every "
            "contact"
        )
    _check_spanning(pruned)
    E = np.asarray(E, float).reshape(1, 3, 3)
    net = particle_network(pruned)
    b = net.rhs(E)
    exact = exact_fluctuations(net, b, method=solver, what="particle network")
    Delta = {
        "uniform": net.uniform_values(E)[0],
        "exact": net.edge_values(E, exact.w)[0],
        "local": net.edge_values(E, net.local_adjustment(b))[0],
    }
    f_exact = net.edge_duals(Delta["exact"][None])[0]
    V = pruned.volume
    l = pruned.branch_vectors
    sigma = np.einsum("ca,cb->ab", f_exact, l) / V
    proj = EquilibriumProjector(
        pruned.n_particles,
        pruned.contacts[:, 0],
        pruned.contacts[:, 1],
        l,
        V,
        weights=kn,
        solver=solver,
    )
    U = unit_loadings(3)
    local_U = net.edge_values(U, net.local_adjustment(net.rhs(U)))
    sources = net.edge_duals(local_U)
    directions = proj.self_equilibrated_part(sources)
    compliance = contact_matrices(pruned.normals, 1.0 / kn, 1.0 / kt)
    reference = field_energies(sources, compliance, V)
    fields_ll, _ = ritz_lower(proj.particular, directions, compliance, V, reference=reference)
    s = sigma.ravel()
    f = {
        "uniform": np.einsum("i,icx->cx", s, proj.particular),
        "exact": f_exact,
        "local": np.einsum("i,icx->cx", s, fields_ll),
    }
    return {
        "assembly": pruned,
        "removal": removal,
        "stress": sigma,
        "Delta": Delta,
        "f": f,
        "residual": exact.residual,
        "equilibrium_residual": max(
            proj.residual(f["uniform"][None]), proj.residual(f["local"][None])
        ),
    }


def _group_averages_3d(assembly, loading, n_bins, solver, axis):
    if assembly.dim != 3:
        raise StatisticsError(f"a 3D assembly is needed, got dim = {assembly.dim}")
    name, E = _loading(loading, dim=3)
    a_default, axisymmetric = loading_axis(E)
    if axis is None:
        a = a_default
    else:
        a = _unit_axis(axis)
        axisymmetric = axisymmetric and abs(abs(float(a @ a_default)) - 1.0) < 1e-9
    fields = contact_fields_3d(assembly, E, solver=solver)
    pruned = fields["assembly"]
    n = pruned.normals
    index, _ = orientation_bins(n, n_bins, axis=a)
    s, e_theta, e_phi = meridional_frame(n, a)
    count = np.bincount(index, minlength=n_bins)

    def components(v):
        return (
            np.einsum("ca,ca->c", v, n),
            s * np.einsum("ca,ca->c", v, e_theta),
            s * np.einsum("ca,ca->c", v, e_phi),
        )

    per_contact = {}
    D, f = fields["Delta"], fields["f"]
    per_contact["El_n"], per_contact["El_t"], per_contact["El_a"] = components(D["uniform"])
    per_contact["sigma_h_n"], per_contact["sigma_h_t"], per_contact["sigma_h_a"] = components(
        f["uniform"]
    )
    for kind in ("exact", "local"):
        for prefix, v in (("Delta", D[kind]), ("f", f[kind])):
            cn, ct, ca = components(v)
            per_contact[f"{prefix}_n_{kind}"] = cn
            per_contact[f"{prefix}_t_{kind}"] = ct
            per_contact[f"{prefix}_a_{kind}"] = ca
    diagnostics = {
        "residual_particles": fields["residual"],
        "equilibrium_residual": fields["equilibrium_residual"],
        "axisymmetric": axisymmetric,
        "removed": fields["removal"].to_dict(),
    }
    kinds = ("exact", "local", "uniform")
    return _grouped(
        name, E, fields["stress"], index, count, per_contact, kinds, pruned, diagnostics, axis=a
    )


def _grouped(name, E, sigma, index, count, per_contact, kinds, pruned, diagnostics, **extra):
    """:class:`GroupAverages` of per-contact quantities grouped by ``index`` (2D or 3D)."""
    n_bins = len(count)
    bins = {"count": count}
    bins.update({k: _group_means(index, v, n_bins) for k, v in per_contact.items()})
    zeta, xi = _amplitudes(bins, count, kinds)
    edges, centres = orientation_edges(n_bins, pruned.dim)
    return GroupAverages(
        loading=name,
        strain=E,
        stress=sigma,
        theta=centres,
        edges=edges,
        bins=bins,
        zeta=zeta,
        xi=xi,
        n_contacts=pruned.n_contacts,
        diagnostics=diagnostics,
        dim=pruned.dim,
        **extra,
    )
