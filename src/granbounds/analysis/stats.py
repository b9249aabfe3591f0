"""Statistics of the contact fields: group averages (sec. 6.2) and correlations (sec. 6.3).

Group averages (eq. 26)
    Contacts are grouped by the orientation ``theta`` of their normal in ``[0, pi)`` (a
    contact and its reverse ``q -> p`` have normals ``n`` and ``-n``, the same group; the
    normal and tangential components ``Delta.n``, ``Delta.t``, ``f.n``, ``f.t`` do not change
    under the reversal).  Per group the mean normal and tangential relative displacement and
    force are compared with the generalised uniform fields ``Delta = zeta E l`` and
    ``f = xi sigma h`` (eq. 26), with ``zeta`` and ``xi`` fitted separately for the normal
    and the tangential components.

    In 3D (spheres) contacts are grouped by the angle ``theta`` in ``[0, pi/2]`` between the
    contact normal and the principal axis ``a`` of an axisymmetric loading (the normal taken
    as ``+-n`` with ``n . a >= 0``: a contact and its reverse are one group), in groups of
    equal solid angle, i.e. of equal width in ``cos theta``; the tangential component is the
    meridional one, along ``e_theta``.  The 3D uniform-stress field is the minimum-norm
    equilibrated force field (weights ``kn``, :mod:`granbounds.network.statics`): there are no
    polygon vectors ``h`` in 3D.  Both dimensions share the binning rule (groups of equal
    measure on the sphere of directions ``S^(d-1)``), the group means and the fits.

Correlations (eq. 27)
    ``rho(r) = <w(x) . w(x + r)> / <w . w>`` over pairs of nodes at periodic (minimum
    image) distance ``r``, for the displacement fluctuations ``u`` over particles and the
    force-potential fluctuations ``phi`` over polygon centres, and the correlation length
    ``L = integral of rho dr``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import scipy.fft

from ..core.cell import wrap
from ..errors import GranboundsError
from ..planar.faces import polygons
from .moduli import LOADINGS, solve_fields

#: Largest FFT grid per side in :func:`pair_correlation` (memory: a few arrays of this squared).
MAX_GRID = 4096


class StatisticsError(GranboundsError, ValueError):
    """A statistic is not defined for this assembly or these arguments."""


# --------------------------------------------------------------------------------------------
# helpers
# --------------------------------------------------------------------------------------------
def _axial():
    """``diag(-1/2, -1/2, 1)``: the axisymmetric deviatoric loading of 3D (axis ``e_3``)."""
    return np.diag([-0.5, -0.5, 1.0])


def loadings_3d():
    """Named 3x3 displacement gradients of the 3D statistics.

    ``"K"`` (``I``), ``"G_axial"`` (``diag(-1/2, -1/2, 1)``, axisymmetric about ``e_3``) and
    the axis shears of :func:`granbounds.spatial.moduli3d.loadings` (``"G_pure_12"``, ...,
    ``"G_simple_23"``; these are not axisymmetric).
    """
    from ..spatial.moduli3d import loadings

    out = {"K": np.eye(3), "G_axial": _axial()}
    for name, (_, e) in loadings(3).items():
        out.setdefault(name, e.reshape(3, 3))
    return out


def _loading(loading, dim=2):
    """``(name, E)``: a loading name (eq. 25; :func:`loadings_3d`) or a d x d gradient."""
    names = LOADINGS if dim == 2 else loadings_3d()
    if isinstance(loading, str):
        if loading not in names:
            raise StatisticsError(
                f"unknown loading {loading!r}; choose from {', '.join(names)} or pass a "
                f"{dim}x{dim} array"
            )
        value = names[loading]
        return loading, np.asarray(value, float).reshape(dim, dim).copy()
    E = np.asarray(loading, float)
    if E.shape not in ((dim, dim), (dim * dim,)) or not np.isfinite(E).all():
        raise StatisticsError(
            f"loading must be a name or a finite {dim}x{dim} array, got shape {E.shape}"
        )
    E = E.reshape(dim, dim)
    if not np.abs(E).max() > 0:
        raise StatisticsError("loading is the zero matrix: every field vanishes")
    return "custom", E


def _prepare(assembly):
    """Pruned assembly and its polygons; the polygon network needs ``kt > 0``."""
    pruned, removal = assembly.without_rattlers()
    kt = pruned.contact_stiffness()[1]
    if not (kt > 0).all():
        c = int(np.argmax(~(kt > 0)))
        raise StatisticsError(
            f"kt = {kt[c]} on contact {c} (of the assembly without rattlers): the polygon "
            "network (force potentials, eq. 22) needs a finite compliance 1/kt > 0 on every "
            "contact"
        )
    return pruned, removal, polygons(pruned)


def _stress(fields):
    """``sigma = (1/A) sum_c f_c l_c^T`` of the exact particle-network field (sec. 4)."""
    a = fields.assembly
    return np.einsum("ca,cb->ab", fields.duals["exact"], a.branch_vectors) / a.area


def _jsonable(v):
    if isinstance(v, dict):
        return {k: _jsonable(x) for k, x in v.items()}
    if isinstance(v, np.ndarray):
        return [_jsonable(x) for x in v.tolist()] if v.ndim else _jsonable(v.item())
    if isinstance(v, (list, tuple)):
        return [_jsonable(x) for x in v]
    if isinstance(v, (float, np.floating)):
        return float(v) if math.isfinite(v) else None
    if isinstance(v, np.integer):
        return int(v)
    return v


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


def _short(value):
    """A number for a one-line summary (``None`` and NaN as ``-``)."""
    if value is None or not np.isfinite(value):
        return "-"
    return f"{value:.4g}"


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
    :func:`granbounds.spatial.moduli3d.analyze_3d` (the ``local_lower`` field): the complementary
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
    from ..network.form import contact_matrices, exact_fluctuations, unit_loadings
    from ..network.statics import EquilibriumProjector, ritz_lower
    from ..spatial.moduli3d import _check_spanning
    from .moduli import particle_network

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
    directions = proj.self_equilibrated_part(net.edge_duals(local_U))
    compliance = contact_matrices(pruned.normals, 1.0 / kn, 1.0 / kt)
    fields_ll, _ = ritz_lower(proj.particular, directions, compliance, V)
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


# --------------------------------------------------------------------------------------------
# correlation functions, sec. 6.3
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class PairCorrelation:
    """Binned pair correlation of a vector field sampled at points of a periodic cell.

    Attributes
    ----------
    edges : (n_bins + 1,) array
        Bin edges in distance, from 0 to ``r_max``.
    r : (n_bins,) array
        Mean pair separation of each bin (exact distances, or cell-lag distances in the FFT
        bins); NaN where a bin has no pair.
    n_pairs : (n_bins,) int array
        Ordered pairs ``(i, j)``, ``i != j``, counted in each bin (each unordered pair twice).
    rho : (n_bins,) array
        ``<w_i . w_j> / <w . w>`` over the pairs of the bin; NaN where it has none.
    rho_components : (k, n_bins) array
        The same for each component alone, ``<w_ik w_jk> / <w_k^2>``.
    n_points : int
    n_centres : int
        Points used as the first member of the exactly counted pairs (all of them, unless
        subsampled to ``max_pairs``).
    method : str
    grid_spacing : float or None
        Cell size of the FFT grid.
    """

    edges: np.ndarray
    r: np.ndarray
    n_pairs: np.ndarray
    rho: np.ndarray
    rho_components: np.ndarray
    n_points: int
    n_centres: int
    method: str
    grid_spacing: float | None


def pair_correlation(
    points,
    values,
    box,
    r_max,
    n_bins=60,
    method="fft",
    grid_spacing=None,
    n_exact_bins=4,
    max_pairs=20_000_000,
    seed=0,
):
    """Correlation function ``rho(r) = <w(x) . w(x + r)> / <w . w>`` (eq. 27) of a sampled field.

    The average in the numerator is over the ordered pairs of distinct points whose periodic
    (minimum image) distance falls in the bin; the denominator is the average over the points
    (the pair ``i = j``, so ``rho(0) = 1``).  ``values`` are used as given: remove their mean
    first if it is not part of the fluctuation.

    Parameters
    ----------
    points : (n, 2) array
        Positions in the cell (wrapped into it here).
    values : (n,) or (n, k) array
        The field (k components).
    box : (2,) array
        Cell side lengths.
    r_max : float
        Largest distance, at most half the smaller side (beyond it the minimum image
        no longer sees whole circles).
    n_bins : int
        Equal-width bins ``(r_i, r_i+1]`` of ``(0, r_max]``.
    method : {"fft", "pairs"}
        ``"pairs"``: exact periodic distances of all pairs within ``r_max``
        (``cKDTree(boxsize=box).sparse_distance_matrix``, in chunks of first members).  When
        that would exceed ``max_pairs`` pairs, only a random subset of the points (seeded by
        ``seed``) serves as first members: an unbiased estimate of the same averages from
        fewer pairs, reported in ``n_centres``.
        ``"fft"`` (default): every point is put in its cell of a periodic grid of spacing
        ``grid_spacing`` (nearest grid point, no smoothing); the FFT autocorrelations of the
        grid sums of the field and of the point counts sum ``w_i . w_j`` and count the pairs
        over **all** pairs of points, each at the lag of its two cells.  This is the pair
        estimator itself, except that a pair's distance is replaced by its cell-lag distance,
        which differs by less than ``sqrt(2) * grid_spacing`` (pairs within that of a bin
        edge may land in the neighbouring bin).  Where the pair density varies fastest, at
        the contact scale, that matters, so the first ``n_exact_bins`` bins come from the
        exact ``"pairs"`` estimator instead.  Cost ``O(n + G log G)`` for G grid cells,
        independent of ``r_max``, against ``O(n^2 r_max^2 / A)`` for ``"pairs"``.
    grid_spacing : float, optional
        FFT grid spacing (default: a quarter of the bin width, coarsened if a side would
        exceed ``MAX_GRID`` cells).
    n_exact_bins : int
        Leading bins computed with exact distances by ``method="fft"``.
    max_pairs : int
        Budget of pairs of the exact estimator.
    seed : int
        Seed of its subsampling.

    Returns
    -------
    PairCorrelation
    """
    box = np.asarray(box, float)
    x = np.asarray(points, float)
    v = np.asarray(values, float)
    if v.ndim == 1:
        v = v[:, None]
    if x.ndim != 2 or x.shape[1] != 2 or v.ndim != 2 or len(v) != len(x):
        raise StatisticsError(
            f"points must be (n, 2) and values (n,) or (n, k) with the same n, got "
            f"{x.shape} and {np.shape(values)}"
        )
    if len(x) < 2:
        raise StatisticsError(f"need at least two points, got {len(x)}")
    if not (np.isfinite(x).all() and np.isfinite(v).all()):
        raise StatisticsError("points and values must be finite")
    r_max = float(r_max)
    if not 0 < r_max <= 0.5 * box.min() * (1 + 1e-12):
        raise StatisticsError(
            f"r_max = {r_max} must lie in (0, {0.5 * box.min()}] (half the smaller cell side)"
        )
    n_bins = int(n_bins)
    if n_bins < 1:
        raise StatisticsError(f"n_bins must be a positive integer, got {n_bins}")
    x, _ = wrap(x, box)
    edges = np.linspace(0.0, r_max, n_bins + 1)
    self_sum = (v * v).sum(axis=0)  # (k,)
    if not (self_sum > 0).all():
        raise StatisticsError("the field is zero (a component has <w^2> = 0): rho is undefined")
    h = None
    if method == "fft":
        num, cnt, rsum, h = _pairs_fft(x, v, box, edges, grid_spacing)
        n_exact = min(max(int(n_exact_bins), 0), n_bins)
        n_centres = len(x)
        if n_exact:
            e_num, e_cnt, e_rsum, centres = _pairs_exact(
                x, v, box, edges[: n_exact + 1], max_pairs, seed
            )
            # both estimate the same per-pair averages; rescale the exact sums to all points
            scale = len(x) / len(centres)
            num[:, :n_exact] = e_num * scale
            cnt[:n_exact] = e_cnt * scale
            rsum[:n_exact] = e_rsum * scale
            n_centres = len(centres)
        norm = self_sum / len(x)
    elif method == "pairs":
        num, cnt, rsum, centres = _pairs_exact(x, v, box, edges, max_pairs, seed)
        n_centres = len(centres)
        norm = (v[centres] ** 2).sum(axis=0) / len(centres)
    else:
        raise StatisticsError(f"method must be 'fft' or 'pairs', got {method!r}")
    with np.errstate(invalid="ignore", divide="ignore"):
        r = np.where(cnt > 0, rsum / np.maximum(cnt, 1e-300), np.nan)
        per_pair = np.where(cnt > 0, num / np.maximum(cnt, 1e-300), np.nan)  # (k, n_bins)
        rho_components = per_pair / norm[:, None]
        rho = per_pair.sum(axis=0) / norm.sum()
    return PairCorrelation(
        edges=edges,
        r=r,
        n_pairs=np.rint(cnt).astype(np.int64),
        rho=rho,
        rho_components=rho_components,
        n_points=len(x),
        n_centres=int(n_centres),
        method=method,
        grid_spacing=h,
    )


def _pairs_fft(x, v, box, edges, grid_spacing):
    """Pair sums over all pairs by FFT autocorrelation of the gridded field (see above)."""
    n_bins = len(edges) - 1
    width = edges[1] - edges[0]
    h = width / 4 if grid_spacing is None else float(grid_spacing)
    if not h > 0:
        raise StatisticsError(f"grid_spacing must be positive, got {grid_spacing}")
    ng = np.minimum(np.maximum(np.ceil(box / h).astype(np.int64), 1), MAX_GRID)
    # FFT-friendly sizes (small prime factors) for large grids: slightly finer, much faster
    ng = np.array([scipy.fft.next_fast_len(int(k), real=True) if k > 256 else k for k in ng])
    hxy = box / ng
    cell = np.minimum((x / hxy).astype(np.int64), ng - 1)
    flat = cell[:, 0] * ng[1] + cell[:, 1]
    shape = (int(ng[0]), int(ng[1]))

    def autocorrelation(weights):
        g = np.bincount(flat, weights=weights, minlength=shape[0] * shape[1]).reshape(shape)
        f = scipy.fft.rfft2(g)
        return scipy.fft.irfft2(f * np.conj(f), s=shape)

    # minimum-image distance of every grid lag
    lx = np.fft.fftfreq(shape[0], 1.0 / shape[0]) * hxy[0]
    ly = np.fft.fftfreq(shape[1], 1.0 / shape[1]) * hxy[1]
    dist = np.hypot(lx[:, None], ly[None, :])
    # distinct pairs in one cell: mean separation of two uniform points in a cell
    dist[0, 0] = 0.5214 * math.sqrt(hxy[0] * hxy[1])
    inside = dist <= edges[-1]
    b = np.clip(np.ceil(dist[inside] / width).astype(np.int64) - 1, 0, n_bins - 1)
    counts = np.rint(autocorrelation(None))
    counts[0, 0] -= len(x)  # the self pairs are the denominator, not a bin
    c_in = counts[inside]
    cnt = np.rint(np.bincount(b, weights=c_in, minlength=n_bins))
    rsum = np.bincount(b, weights=c_in * dist[inside], minlength=n_bins)
    num = np.empty((v.shape[1], n_bins))
    for k in range(v.shape[1]):
        s = autocorrelation(v[:, k])
        s[0, 0] -= float(v[:, k] @ v[:, k])
        num[k] = np.bincount(b, weights=s[inside], minlength=n_bins)
    return num, cnt, rsum, float(min(hxy))


#: Pairs held in memory at once by :func:`_pairs_exact`.
PAIR_CHUNK = 4_000_000


def _pairs_exact(x, v, box, edges, max_pairs, seed):
    """Pair sums with exact periodic distances, subsampling the first members if needed.

    Returns ``num`` (k, n_bins), ``cnt``, ``rsum`` (sum of distances) and the first members.
    """
    from scipy.spatial import cKDTree

    n = len(x)
    n_bins = len(edges) - 1
    width = edges[1] - edges[0]
    r_max = edges[-1]
    per_centre = max(n / float(box[0] * box[1]) * math.pi * r_max**2, 1.0)
    n_centres = int(min(n, max(1, max_pairs // per_centre)))
    if n_centres < n:
        centres = np.sort(np.random.default_rng(seed).choice(n, n_centres, replace=False))
    else:
        centres = np.arange(n)
    tree = cKDTree(x, boxsize=box)  # x is wrapped: inside [0, L)
    chunk = int(max(1, PAIR_CHUNK // per_centre))
    num = np.zeros((v.shape[1], n_bins))
    cnt = np.zeros(n_bins)
    rsum = np.zeros(n_bins)
    for start in range(0, len(centres), chunk):
        first = centres[start : start + chunk]
        pairs = cKDTree(x[first], boxsize=box).sparse_distance_matrix(
            tree, r_max, output_type="ndarray"
        )
        i, j, d = first[pairs["i"]], pairs["j"], pairs["v"]
        distinct = i != j
        i, j, d = i[distinct], j[distinct], d[distinct]
        b = np.clip(np.ceil(d / width).astype(np.int64) - 1, 0, n_bins - 1)
        cnt += np.bincount(b, minlength=n_bins)
        rsum += np.bincount(b, weights=d, minlength=n_bins)
        for k in range(v.shape[1]):
            num[k] += np.bincount(b, weights=v[i, k] * v[j, k], minlength=n_bins)
    return num, cnt, rsum, centres


def correlation_length(r, rho, fit_start=4.0, fit_floor=0.05):
    """Correlation length ``L = integral_0^inf rho dr`` (eq. 27) and the exponential-fit length.

    Parameters
    ----------
    r : (m,) array
        Increasing distances, ``r[0] = 0`` with ``rho[0] = 1``; NaN entries (bins without
        pairs) are skipped.
    rho : (m,) array
    fit_start : float
        Smallest distance of the exponential fit (same units as ``r``).
    fit_floor : float
        The fit stops before the first point with ``rho < fit_floor`` (noise dominates
        below it).

    Returns
    -------
    dict
        ``"L"``: trapezoidal integral of ``rho`` from 0 to ``r_cut``, the first zero crossing
        of ``rho`` (linear interpolation); a finite sample's ``rho`` is noise beyond its
        decay and turns negative (over the whole periodic cell the mean-free fluctuations
        correlate to exactly zero), so integrating on would add noise, not correlation.
        ``"r_cut"``; ``"reached_r_max"``: True if ``rho`` stays positive up to the last
        point (the integral is then truncated at ``r_max``, an underestimate).
        ``"L_fit"``: decay length of the least-squares fit ``ln rho = ln A - r / L_fit``
        over the points with ``fit_start <= r`` up to the first point with
        ``rho < fit_floor``; ``"A_fit"``, ``"fit_range"``, ``"n_fit"``; ``L_fit`` is None
        with fewer than three points or a non-decaying fit.
    """
    r = np.asarray(r, float)
    rho = np.asarray(rho, float)
    ok = np.isfinite(r) & np.isfinite(rho)
    r, rho = r[ok], rho[ok]
    out = {"L": None, "r_cut": None, "reached_r_max": False}
    if len(r) >= 2:
        nonpos = np.flatnonzero(rho <= 0)
        if len(nonpos) and nonpos[0] > 0:
            j = int(nonpos[0])
            r_cut = r[j - 1] + (r[j] - r[j - 1]) * rho[j - 1] / (rho[j - 1] - rho[j])
            L = np.trapezoid(rho[:j], r[:j]) + 0.5 * rho[j - 1] * (r_cut - r[j - 1])
        else:
            r_cut = r[-1]
            L = np.trapezoid(rho, r)
            out["reached_r_max"] = True
        out["L"], out["r_cut"] = float(L), float(r_cut)
    below = np.flatnonzero(~(rho >= fit_floor))
    stop = int(below[0]) if len(below) else len(r)
    sel = np.arange(len(r)) < stop
    sel &= r >= fit_start
    out.update({"L_fit": None, "A_fit": None, "fit_range": None, "n_fit": int(sel.sum())})
    if sel.sum() >= 3:
        slope, intercept = np.polyfit(r[sel], np.log(rho[sel]), 1)
        if slope < 0:
            out["L_fit"] = float(-1.0 / slope)
            out["A_fit"] = float(np.exp(intercept))
        out["fit_range"] = [float(r[sel][0]), float(r[sel][-1])]
    return out


def required_particles(L_u):
    """Particles a simulation needs so that the cell sees past the correlations (sec. 6.3).

    The paper asks ``L_box / 2 >= 5 L_u`` with ``N^(1/d) 2 R_avg = L_box`` (a square or cubic
    arrangement), i.e. ``N >= (5 L_u / R_avg)^d``; ``L_u = 6 R_avg`` gives 900 (2D) and
    27,000 (3D).

    Parameters
    ----------
    L_u : float or None
        Displacement correlation length in units of ``R_avg``.

    Returns
    -------
    dict
        ``{"2d": int, "3d": int}`` (None for an unknown length).
    """
    if L_u is None:
        return {"2d": None, "3d": None}
    side = 5.0 * float(L_u)  # N^(1/d) = L_box / (2 R_avg) >= 10 L_u / (2 R_avg)
    # round first so that round-off in an integer answer does not add one
    return {"2d": math.ceil(round(side**2, 9)), "3d": math.ceil(round(side**3, 9))}


@dataclass(frozen=True, eq=False)
class Correlations:
    """Correlation functions and lengths of the fluctuation fields of one loading (sec. 6.3).

    Distances are in units of the mean particle radius ``R_avg``.

    Attributes
    ----------
    loading : str
    r : (n_bins + 1,) array
        ``0`` then the bin centres.
    rho_u, rho_phi : (n_bins + 1,) arrays
        ``rho(0) = 1``, then the correlation function of the displacement fluctuation over
        particle pairs and of the force-potential fluctuation over polygon-centre pairs;
        NaN in a bin with no pair (no two particles are closer than ``2 R_min``).
    rho_u_components, rho_phi_components : (2, n_bins + 1) arrays
        Each component alone (the paper: practically identical).
    r_u, r_phi : (n_bins + 1,) arrays
        Mean pair separation of each bin (where ``rho`` is plotted and integrated).
    n_pairs_u, n_pairs_phi : (n_bins + 1,) int arrays
        Ordered pairs per bin (the first entry: the points themselves).
    L_u, L_phi : float or None
        Correlation lengths ``integral rho dr`` (eq. 27), truncated at the first zero
        crossing (:func:`correlation_length`).
    L_u_fit, L_phi_fit : float or None
        Decay lengths of the exponential fits of ``ln rho``.
    length_u, length_phi : dict
        Everything :func:`correlation_length` returns (cut, fit range, amplitude).
    L_box : float
        ``sqrt(cell area)`` (the side of a square cell).
    box : (2,) array
        Cell sides.
    R_avg : float
        Mean radius of the particles (rattlers removed), in the assembly's units.
    n_required : dict
        ``{"2d": .., "3d": ..}``: particles a simulation needs by the paper's rule
        (sec. 6.3) ``L_box / 2 >= 5 L_u`` with ``N^(1/d) 2 R_avg = L_box``, i.e.
        ``N >= (5 L_u / R_avg)^d``.
    n_particles, n_polygons : int
    pair_u, pair_phi : PairCorrelation or None
        The raw binned estimates (distances in units of ``R_avg``).  None for a fluctuation
        that vanishes to round-off (its uniform field is exact, e.g. ``u`` on a Bravais
        lattice, ``phi`` on a honeycomb): its ``rho`` is then NaN, its lengths None, and
        ``diagnostics["vanishing"]`` names it.
    """

    loading: str
    r: np.ndarray
    rho_u: np.ndarray
    rho_phi: np.ndarray
    rho_u_components: np.ndarray
    rho_phi_components: np.ndarray
    r_u: np.ndarray
    r_phi: np.ndarray
    n_pairs_u: np.ndarray
    n_pairs_phi: np.ndarray
    L_u: float
    L_phi: float
    L_u_fit: float | None
    L_phi_fit: float | None
    length_u: dict
    length_phi: dict
    L_box: float
    box: np.ndarray
    R_avg: float
    n_required: dict
    n_particles: int
    n_polygons: int
    pair_u: PairCorrelation
    pair_phi: PairCorrelation
    diagnostics: dict = field(default_factory=dict)

    def __repr__(self):
        return (
            f"Correlations({self.loading}: {self.n_particles} particles, {self.n_polygons} "
            f"polygons, L_u {_short(self.L_u)} L_phi {_short(self.L_phi)} R_avg, L_box "
            f"{_short(self.L_box)} R_avg, {len(self.r) - 1} bins)"
        )

    def to_dict(self):
        """Plain numbers and lists (NaN as None), ready for :func:`json.dumps`."""
        return _jsonable(
            {
                "loading": self.loading,
                "units": "R_avg",
                "R_avg": self.R_avg,
                "L_box": self.L_box,
                "box": self.box,
                "L_u": self.L_u,
                "L_phi": self.L_phi,
                "L_u_fit": self.L_u_fit,
                "L_phi_fit": self.L_phi_fit,
                "length_u": self.length_u,
                "length_phi": self.length_phi,
                "n_required": self.n_required,
                "n_particles": self.n_particles,
                "n_polygons": self.n_polygons,
                "r": self.r,
                "rho_u": self.rho_u,
                "rho_phi": self.rho_phi,
                "rho_u_components": self.rho_u_components,
                "rho_phi_components": self.rho_phi_components,
                "r_u": self.r_u,
                "r_phi": self.r_phi,
                "n_pairs_u": self.n_pairs_u,
                "n_pairs_phi": self.n_pairs_phi,
                "method": None if self.pair_u is None else self.pair_u.method,
                "grid_spacing": None if self.pair_u is None else self.pair_u.grid_spacing,
                "n_centres_u": None if self.pair_u is None else self.pair_u.n_centres,
                "n_centres_phi": None if self.pair_phi is None else self.pair_phi.n_centres,
                "diagnostics": self.diagnostics,
            }
        )


#: Relative size (against the uniform field) below which a fluctuation is round-off.
VANISHING = 1e-10


def correlations(
    assembly,
    loading="K",
    r_max=None,
    n_bins=60,
    solver="auto",
    max_pairs=20_000_000,
    method="fft",
    grid_spacing=None,
    n_exact_bins=4,
    fit_start=4.0,
    fit_floor=0.05,
    seed=0,
):
    """Correlation functions and lengths of ``u`` and ``phi`` (sec. 6.3, eq. 27).

    ``u`` is the exact displacement fluctuation of the particle network under the
    displacement gradient ``E`` of ``loading`` (eq. 19); ``phi`` the exact force-potential
    fluctuation of the polygon network under the stress ``sigma`` of that solution (eq. 22),
    each with its mean over the nodes removed (the exact solve fixes a node; a constant is
    no fluctuation).  ``rho_u`` is averaged over particle pairs, ``rho_phi`` over pairs of
    polygon centres (:func:`pair_correlation`, minimum image), and the lengths come from
    :func:`correlation_length`.

    Parameters
    ----------
    assembly : Assembly
    loading : str or (2, 2) array
        ``"K"`` (compression, the paper's Fig. 7) by default.
    r_max : float, optional
        Largest distance in units of ``R_avg`` (default ``L_min / 2``, half the smaller cell
        side: the whole range the minimum image sees; on packings of 5,000 to 50,000 disks
        ``rho_u`` keeps a tail out to a fixed fraction of the cell, so a shorter range would
        cut the integral).
    n_bins : int
        Bins of ``(0, r_max]``.
    solver : str
    max_pairs : int
        Pair budget of the exact estimator (all of ``method="pairs"``, the first
        ``n_exact_bins`` of ``"fft"``); beyond it a seeded random subset of first members is
        used (see :func:`pair_correlation`).  ``"fft"`` counts all pairs in its other bins.
    method : {"fft", "pairs"}
    grid_spacing : float, optional
        FFT grid spacing in units of ``R_avg`` (default: bin width / 4).
    n_exact_bins : int
        Leading bins (the contact scale) estimated from exact pair distances by ``"fft"``.
    fit_start, fit_floor : float
        Window of the exponential fit (``fit_start`` in units of ``R_avg``).
    seed : int
        Seed of the pair subsampling of ``method="pairs"``.

    Returns
    -------
    Correlations
    """
    name, E = _loading(loading)
    pruned, removal, faces = _prepare(assembly)
    R_avg = float(pruned.r.mean())
    if not R_avg > 0:
        raise StatisticsError(f"the mean particle radius must be positive, got {R_avg}")
    box = pruned.box / R_avg
    half = 0.5 * float(box.min())
    r_max = half if r_max is None else float(r_max)
    prim = solve_fields(pruned, E, "particles", solver=solver, faces=faces)
    dual = solve_fields(pruned, _stress(prim), "polygons", solver=solver, faces=faces)
    u = prim.w["exact"] - prim.w["exact"].mean(axis=0)
    phi = dual.w["exact"] - dual.w["exact"].mean(axis=0)
    kw = {
        "r_max": r_max,
        "n_bins": n_bins,
        "method": method,
        "grid_spacing": grid_spacing,
        "n_exact_bins": n_exact_bins,
        "max_pairs": max_pairs,
        "seed": seed,
    }
    vanishing = []

    def estimate(what, points, w, fields):
        # a fluctuation that is round-off (the uniform field is exact, as on a Bravais
        # network) has no correlation function
        size = np.sqrt(np.mean((fields.values["exact"] - fields.values["uniform"]) ** 2))
        if not size > VANISHING * np.sqrt(np.mean(fields.values["uniform"] ** 2)):
            vanishing.append(what)
            return None
        return pair_correlation(points, w, box, **kw)

    pu = estimate("u", pruned.x / R_avg, u, prim)
    pp = estimate("phi", faces.centres / R_avg, phi, dual)
    edges = np.linspace(0.0, r_max, int(n_bins) + 1)
    r = np.concatenate([[0.0], 0.5 * (edges[1:] + edges[:-1])])

    def with_zero(p):
        if p is None:
            nan = np.full(len(r), np.nan)
            return nan, np.stack([nan, nan]), nan, np.zeros(len(r), np.int64)
        rho = np.concatenate([[1.0], p.rho])
        comps = np.concatenate([np.ones((p.rho_components.shape[0], 1)), p.rho_components], 1)
        rr = np.concatenate([[0.0], p.r])
        npairs = np.concatenate([[p.n_points], p.n_pairs])
        return rho, comps, rr, npairs

    rho_u, cu, r_u, nu = with_zero(pu)
    rho_phi, cp, r_phi, nphi = with_zero(pp)
    lu = correlation_length(r_u, rho_u, fit_start, fit_floor)
    lp = correlation_length(r_phi, rho_phi, fit_start, fit_floor)
    L_box = math.sqrt(float(box[0] * box[1]))
    n_required = required_particles(lu["L"])
    return Correlations(
        loading=name,
        r=r,
        rho_u=rho_u,
        rho_phi=rho_phi,
        rho_u_components=cu,
        rho_phi_components=cp,
        r_u=r_u,
        r_phi=r_phi,
        n_pairs_u=nu,
        n_pairs_phi=nphi,
        L_u=lu["L"],
        L_phi=lp["L"],
        L_u_fit=lu["L_fit"],
        L_phi_fit=lp["L_fit"],
        length_u=lu,
        length_phi=lp,
        L_box=L_box,
        box=box,
        R_avg=R_avg,
        n_required=n_required,
        n_particles=pruned.n_particles,
        n_polygons=faces.n_polygons,
        pair_u=pu,
        pair_phi=pp,
        diagnostics={
            "residual_particles": prim.residual,
            "residual_polygons": dual.residual,
            "removed": removal.to_dict(),
            "vanishing": vanishing,
        },
    )


def finite_size_study(assemblies, loading="K", **kwargs):
    """Correlation lengths at several cell sizes (sec. 6.3): packing property or box effect?

    A correlation length that is a property of the packing stays put as the cell grows; one
    that grows with ``L_box`` (or whose ``rho`` is cut by its zero crossing at a fixed
    fraction of ``L_box``) is a finite-size effect: over a periodic cell the mean-free
    fluctuations correlate to exactly zero.

    Measured (``generate_packing``, Gamma = 5, lambda = 0.5, compression, default
    arguments): ``L_u / R_avg`` = 8.5 and 6.0 (two seeds, N = 5,000, L_box = 138), 15.6 and
    16.1 (N = 20,000, L_box = 276), 28.7 (N = 50,000, L_box = 436), 38.3 (N = 100,000,
    L_box = 617), 40.5 (N = 200,000, L_box = 873): ``L_box / L_u`` stays between 15 and 23,
    so in these packings ``L_u`` is set by the cell, not by the packing, as for the
    response of a 2D elastic continuum to random local disorder (``u`` decaying like
    ``1/r`` from each source, correlations like ``log(L_box / r)``).  ``L_phi`` grows
    likewise (14.0, 10.9; 12.0, 16.8; 25.6; 33.7; 42.1).

    Parameters
    ----------
    assemblies : iterable of Assembly
        E.g. packings of N = 5,000 ... 200,000 at the same coordination number.
    loading : str or (2, 2) array
    **kwargs
        Passed to :func:`correlations`.

    Returns
    -------
    list of dict
        One per assembly, in order: ``n_particles``, ``n_polygons``, ``R_avg``, ``L_box``,
        ``L_u``, ``L_phi``, ``L_u_fit``, ``L_phi_fit``, ``r_cut_u``, ``r_cut_phi``,
        ``L_box_over_L_u``, ``L_box_over_L_phi``, ``n_required``.
    """
    rows = []
    for a in assemblies:
        c = correlations(a, loading=loading, **kwargs)
        rows.append(
            _jsonable(
                {
                    "n_particles": c.n_particles,
                    "n_polygons": c.n_polygons,
                    "R_avg": c.R_avg,
                    "L_box": c.L_box,
                    "L_u": c.L_u,
                    "L_phi": c.L_phi,
                    "L_u_fit": c.L_u_fit,
                    "L_phi_fit": c.L_phi_fit,
                    "r_cut_u": c.length_u["r_cut"],
                    "r_cut_phi": c.length_phi["r_cut"],
                    "L_box_over_L_u": None if not c.L_u else c.L_box / c.L_u,
                    "L_box_over_L_phi": None if not c.L_phi else c.L_box / c.L_phi,
                    "n_required": c.n_required,
                }
            )
        )
    return rows


def power_law_fit(x, y):
    """Least-squares fit ``ln y = ln A + s ln x`` with the standard errors of ``s`` and ``A``.

    Ordinary least squares over all the points given (several realisations at one ``x``
    each count): ``s = S_xy / S_xx`` over the centred logarithms, the residual variance
    ``r^2 = RSS / (n - 2)``, ``se(s) = r / sqrt(S_xx)``, ``se(ln A) = r sqrt(1/n +
    mean(ln x)^2 / S_xx)``, and the 95 % interval ``s +- t_(0.975, n-2) se(s)``.

    Parameters
    ----------
    x, y : (n,) arrays of positive numbers

    Returns
    -------
    dict
        ``slope``, ``slope_se``, ``slope_ci95`` (pair), ``log_prefactor`` (``ln A``),
        ``log_prefactor_se``, ``prefactor``, ``n_points``, ``n_sizes`` (distinct ``x``),
        ``dof``, ``residual_sd``.  The errors are None with fewer than three points or one
        distinct ``x`` (no scatter to estimate), the slope None with one distinct ``x``.

    Raises
    ------
    StatisticsError
        Lengths differ, or a value is not positive and finite.
    """
    from scipy.stats import t as student_t

    x = np.asarray(x, float).ravel()
    y = np.asarray(y, float).ravel()
    if x.shape != y.shape:
        raise StatisticsError(f"x and y must have the same length, got {len(x)} and {len(y)}")
    if not (np.isfinite(x).all() and np.isfinite(y).all() and (x > 0).all() and (y > 0).all()):
        raise StatisticsError("a power-law fit needs positive finite values")
    n = len(x)
    out = {
        "slope": None,
        "slope_se": None,
        "slope_ci95": None,
        "log_prefactor": None,
        "log_prefactor_se": None,
        "prefactor": None,
        "n_points": n,
        "n_sizes": int(len(np.unique(x))),
        "dof": max(n - 2, 0),
        "residual_sd": None,
    }
    if out["n_sizes"] < 2:
        return out
    lx, ly = np.log(x), np.log(y)
    mx, my = lx.mean(), ly.mean()
    sxx = float(np.sum((lx - mx) ** 2))
    slope = float(np.sum((lx - mx) * (ly - my)) / sxx)
    intercept = float(my - slope * mx)
    out.update(slope=slope, log_prefactor=intercept, prefactor=math.exp(intercept))
    if n >= 3:
        rss = float(np.sum((ly - intercept - slope * lx) ** 2))
        sd = math.sqrt(rss / (n - 2))
        se = sd / math.sqrt(sxx)
        half = float(student_t.ppf(0.975, n - 2)) * se
        out.update(
            slope_se=se,
            slope_ci95=[slope - half, slope + half],
            log_prefactor_se=sd * math.sqrt(1.0 / n + mx * mx / sxx),
            residual_sd=sd,
        )
    return out


def finite_size_summary(rows, key="L_u", by="n"):
    """Mean and standard error of a correlation length per cell size, and its trend.

    Parameters
    ----------
    rows : list of dict
        One per realisation, with ``by`` (the size it was made at, e.g. the requested
        ``n``), ``L_box``, ``n_particles`` and ``key``.
    key : str
        The length (``"L_u"``, ``"L_phi"``).
    by : str
        The key that groups the realisations of one size.

    Returns
    -------
    dict
        ``sizes``: per size (increasing) ``{by, n_realisations, n_particles (mean),
        L_box (mean), key (mean), key_sd, key_se (sd / sqrt(k), None for k = 1),
        values}``, over the realisations with a positive length;
        ``trend``: :func:`power_law_fit` of ``key`` against ``L_box`` over every such
        realisation (the slope of ``ln key`` against ``ln L_box``), None with fewer than
        two sizes.
    """
    groups = {}
    for r in rows:
        v = r.get(key)
        if v is None or not v > 0:
            continue
        groups.setdefault(r[by], []).append(r)
    sizes = []
    for size in sorted(groups):
        rs = groups[size]
        vals = np.array([r[key] for r in rs], float)
        k = len(vals)
        sd = float(vals.std(ddof=1)) if k > 1 else None
        sizes.append(
            {
                by: size,
                "n_realisations": k,
                "n_particles": float(np.mean([r["n_particles"] for r in rs])),
                "L_box": float(np.mean([r["L_box"] for r in rs])),
                key: float(vals.mean()),
                f"{key}_sd": sd,
                f"{key}_se": None if sd is None else sd / math.sqrt(k),
                "values": vals.tolist(),
            }
        )
    trend = None
    if len(sizes) >= 2:
        used = [r for s in sorted(groups) for r in groups[s]]
        trend = power_law_fit([r["L_box"] for r in used], [r[key] for r in used])
    return {"key": key, "sizes": sizes, "trend": trend}
