"""3D group averages (sec. 6.2 in 3D) and the finite-size statistics of correlation lengths.

Expected values come from closed forms on Bravais lattices (the exact field is affine), from
the duality of the 3D bounds (:func:`granbounds.analysis.moduli.analyze_3d`'s trial
compliances), from the binomial law of counts in groups of equal solid angle, and from
:func:`scipy.stats.linregress`.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from scipy.stats import chi2, linregress

from granbounds.analysis import stats
from granbounds.analysis.moduli import analyze_3d
from granbounds.core.lattice import cubic_lattice, fcc_lattice, random_network_3d
from granbounds.network.form import contact_matrices

AXIAL = np.diag([-0.5, -0.5, 1.0])


@pytest.fixture(scope="module")
def packing():
    from granbounds.study.sweep import make_assembly

    return make_assembly(1000, 6.0, seed=0, dim=3).with_stiffness(kn=1.0, kt=0.4)


def reference_groups(a, E, axis, n_bins, kt):
    """Group means of the closed-form fields of a Bravais lattice, by a loop over contacts.

    Affine field: ``Delta = E l``, ``f = S E l``; the minimum-norm equilibrated forces of
    ``sigma = (1/V) sum f l^T`` are ``V sigma F^-1 l`` with ``F = sum l l^T`` (kn = 1: the
    Lagrange conditions ``f_c = Lambda l_c`` hold with zero fluctuation by inversion
    symmetry).
    """
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    l = a.branch_vectors
    V = a.volume
    f_exact = []
    for c in range(a.n_contacts):
        n = l[c] / np.linalg.norm(l[c])
        S = np.outer(n, n) + kt * (np.eye(3) - np.outer(n, n))
        f_exact.append(S @ E @ l[c])
    f_exact = np.array(f_exact)
    sigma = sum(np.outer(f_exact[c], l[c]) for c in range(a.n_contacts)) / V
    F = sum(np.outer(v, v) for v in l)
    sums = {k: np.zeros(n_bins) for k in ("El_n", "El_t", "f_n", "f_t", "sh_n", "sh_t")}
    count = np.zeros(n_bins, int)
    for c in range(a.n_contacts):
        n = l[c] / np.linalg.norm(l[c])
        s = -1.0 if n @ axis < 0 else 1.0
        n1 = s * n
        cos = min(abs(n @ axis), 1.0)
        k = min(int((1.0 - cos) * n_bins), n_bins - 1)
        g = axis - cos * n1  # towards the axis: e_theta is minus its direction
        e_theta = -g / np.linalg.norm(g) if np.linalg.norm(g) > 1e-9 else None
        count[k] += 1
        for key, v in (
            ("El", E @ l[c]),
            ("f", f_exact[c]),
            ("sh", V * sigma @ np.linalg.solve(F, l[c])),
        ):
            sums[f"{key}_n"][k] += v @ n
            if e_theta is not None:
                sums[f"{key}_t"][k] += s * (v @ e_theta)
            else:  # along the axis: no tangential part in the loadings tested here
                assert np.linalg.norm(v - (v @ n) * n) < 1e-12
    with np.errstate(invalid="ignore"):
        return count, {k: v / count for k, v in sums.items()}, sigma


@pytest.mark.parametrize(
    "lattice",
    [lambda kt: fcc_lattice(2, kt=kt), lambda kt: cubic_lattice(3, kt=kt)],
    ids=["fcc", "simple cubic"],
)
@pytest.mark.parametrize("loading", ["K", "G_axial", "tilted"])
def test_bravais_lattice_group_averages_are_the_affine_closed_forms(lattice, loading):
    """Every particle of a Bravais lattice is a centre of inversion: the exact displacement
    field is affine at any lambda, so the exact and local group averages are the uniform
    ones to round-off; the forces are ``S E l`` and the uniform-stress field ``V sigma F^-1
    l``, and the Ritz step of the local lower field reaches the exact forces."""
    kt = 0.35
    a = lattice(kt)
    if loading == "tilted":  # an axisymmetric loading about an oblique axis
        rng = np.random.default_rng(5)
        Q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
        E = Q @ AXIAL @ Q.T
    else:
        E = stats.loadings_3d()[loading]
    n_bins = 5
    ga = stats.group_averages(a, E if loading == "tilted" else loading, n_bins=n_bins)
    axis, axisymmetric = stats.loading_axis(E)
    assert axisymmetric
    np.testing.assert_allclose(ga.axis, axis, atol=1e-12)
    if loading == "tilted":  # the axis is Q e_3 (up to sign)
        assert abs(abs(ga.axis @ Q[:, 2]) - 1.0) < 1e-12
    count, ref, sigma = reference_groups(a, E, axis, n_bins, kt)
    b = ga.bins
    np.testing.assert_array_equal(b["count"], count)
    assert b["count"].sum() == a.n_contacts == ga.n_contacts
    np.testing.assert_allclose(ga.stress, sigma, atol=1e-12 * np.abs(sigma).max())
    scale = np.nanmax(np.abs(ref["El_n"]))
    fscale = np.nanmax(np.abs(ref["f_n"]))
    for comp in ("n", "t"):
        full = count > 0
        np.testing.assert_allclose(
            b[f"El_{comp}"][full], ref[f"El_{comp}"][full], atol=1e-12 * scale
        )
        for kind in ("exact", "local"):
            np.testing.assert_allclose(
                b[f"Delta_{comp}_{kind}"][full], ref[f"El_{comp}"][full], atol=1e-10 * scale
            )
            np.testing.assert_allclose(
                b[f"f_{comp}_{kind}"][full], ref[f"f_{comp}"][full], atol=1e-9 * fscale
            )
        np.testing.assert_allclose(
            b[f"sigma_h_{comp}"][full], ref[f"sh_{comp}"][full], atol=1e-9 * fscale
        )
        assert np.isnan(b[f"El_{comp}"][~full]).all()
    for kind in ("exact", "local"):
        for comp in ("n", "t"):
            z = ga.zeta[kind][comp]
            if z is not None:
                assert z == pytest.approx(1.0, abs=1e-10)
    # xi: the count-weighted least squares of the closed forms
    for comp in ("n", "t"):
        full = count > 0
        p, o, w = ref[f"sh_{comp}"][full], ref[f"f_{comp}"][full], count[full]
        if np.sum(w * p * p) > 1e-20 * fscale**2 * a.n_contacts:
            assert ga.xi["exact"][comp] == pytest.approx(
                np.sum(w * o * p) / np.sum(w * p * p), rel=1e-9
            )
    assert ga.diagnostics["equilibrium_residual"] < 1e-12
    assert np.nanmax(np.abs(b["El_a"])) < 1e-12 * scale  # axisymmetric: no azimuthal part


def test_lambda_one_exact_forces_are_the_uniform_stress_field():
    """kt = kn: the minimum-norm equilibrated forces (weights kn) are the exact ones, on any
    network, although the displacements are not affine."""
    a = random_network_3d(600, gamma=8.0, seed=2, kt=1.0)
    ga = stats.group_averages(a, "G_axial", n_bins=6)
    assert ga.xi["exact"]["n"] == pytest.approx(1.0, abs=1e-8)
    assert ga.xi["exact"]["t"] == pytest.approx(1.0, abs=1e-8)
    np.testing.assert_allclose(
        ga.bins["f_n_exact"], ga.bins["sigma_h_n"], atol=1e-8 * np.abs(ga.bins["sigma_h_n"]).max()
    )
    assert ga.zeta["exact"]["n"] < 0.99  # the displacement fluctuations are real


def test_trial_force_fields_carry_the_3d_lower_bounds(packing):
    """The complementary energies ``(1/V) sum f . C f`` of the uniform-stress, local and
    exact force fields are ``sigma : D : sigma`` of analyze_3d's compliances, and the
    fields are equilibrated with mean stress sigma."""
    from granbounds.network.statics import force_imbalance, mean_stress

    fields = stats.contact_fields_3d(packing, AXIAL)
    pruned = fields["assembly"]
    res = analyze_3d(packing)
    kn, kt = pruned.contact_stiffness()
    C = contact_matrices(pruned.normals, 1.0 / kn, 1.0 / kt)
    V = pruned.volume
    s = fields["stress"].ravel()
    D = {
        "uniform": res.trial_tensors["uniform_stress"],
        "local": res.trial_tensors["local_lower"],
        "exact": res.compliance_tensor,
    }
    for kind, f in fields["f"].items():
        energy = np.einsum("ca,cab,cb->", f, C, f) / V
        assert energy == pytest.approx(s @ D[kind] @ s, rel=1e-8), kind
        imbalance = force_imbalance(
            pruned.n_particles, pruned.contacts[:, 0], pruned.contacts[:, 1], f[None]
        )
        assert np.abs(imbalance).max() < 1e-10 * np.abs(f).max()
        np.testing.assert_allclose(
            mean_stress(f[None], pruned.branch_vectors, V)[0], s, atol=1e-10 * np.abs(s).max()
        )
    # the bound chain in this loading: uniform >= local >= exact complementary energy
    e = {k: s @ D[k] @ s for k in D}
    assert e["uniform"] >= e["local"] >= e["exact"] * (1 - 1e-12)


def test_equal_solid_angle_groups_hold_binomial_counts():
    """Isotropic unit vectors: every group of equal solid angle has probability 1/n_bins,
    counts within 4 binomial standard deviations and a chi-square below its 0.999
    quantile; groups of equal width in theta fail the same test (counts ~ sin theta)."""
    rng = np.random.default_rng(11)
    v = rng.normal(size=(60_000, 3))
    v /= np.linalg.norm(v, axis=1)[:, None]
    n_bins = 10
    m = len(v)
    p = 1.0 / n_bins
    idx, theta = stats.orientation_bins(v, n_bins, axis=[0.3, -0.2, 0.9])
    count = np.bincount(idx, minlength=n_bins)
    assert count.sum() == m
    sd = math.sqrt(m * p * (1 - p))
    assert np.abs(count - m * p).max() < 4 * sd
    assert np.sum((count - m * p) ** 2 / (m * p)) < chi2.ppf(0.999, n_bins - 1)
    assert theta.min() >= 0 and theta.max() <= np.pi / 2
    wrong = np.bincount(np.minimum((theta / (np.pi / 2) * n_bins).astype(int), n_bins - 1))
    assert np.sum((wrong - m * p) ** 2 / (m * p)) > 100 * chi2.ppf(0.999, n_bins - 1)
    edges, centres = stats.orientation_edges(n_bins, 3)
    solid = 4 * np.pi * (np.cos(edges[:-1]) - np.cos(edges[1:]))
    np.testing.assert_allclose(solid, 4 * np.pi / n_bins, rtol=1e-12)
    assert ((centres > edges[:-1]) & (centres < edges[1:])).all()


def test_packing_groups_hold_equal_counts(packing):
    """A jammed sphere packing is isotropic: its contacts fill the groups of equal solid
    angle evenly (chi-square below its 0.999 quantile, fixed seed), and the counts sum to
    the contacts."""
    ga = stats.group_averages(packing, "G_axial", n_bins=8)
    c = ga.bins["count"]
    assert c.sum() == ga.n_contacts
    e = c.sum() / len(c)
    assert np.sum((c - e) ** 2 / e) < chi2.ppf(0.999, len(c) - 1)


def test_reversed_contacts_are_the_same_groups(packing):
    a = random_network_3d(400, gamma=7.0, seed=4, kt=0.5)
    flip = np.arange(a.n_contacts) % 2 == 0
    contacts = a.contacts.copy()
    contacts[flip] = contacts[flip][:, ::-1]
    shift = a.shift.copy()
    shift[flip] = -shift[flip]
    import dataclasses

    rev = dataclasses.replace(a, contacts=contacts, shift=shift)
    g1 = stats.group_averages(a, "G_axial", n_bins=6)
    g2 = stats.group_averages(rev, "G_axial", n_bins=6)
    # round-off relative to the largest group average (the azimuthal parts are round-off)
    scale = max(np.nanmax(np.abs(v)) for k, v in g1.bins.items() if k != "count")
    for k, v in g1.bins.items():
        np.testing.assert_allclose(g2.bins[k], v, atol=1e-10 * scale, err_msg=k)


def test_meridional_frame_is_orthonormal():
    rng = np.random.default_rng(3)
    n = rng.normal(size=(500, 3))
    n /= np.linalg.norm(n, axis=1)[:, None]
    n[0] = [0, 0, 1]
    n[1] = [0, 0, -1]
    a = np.array([0.0, 0.0, 1.0])
    s, et, ep = stats.meridional_frame(n, a)
    n1 = s[:, None] * n
    for u, w in ((n1, et), (n1, ep), (et, ep)):
        np.testing.assert_allclose(np.einsum("ij,ij->i", u, w), 0.0, atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(et, axis=1), 1.0, atol=1e-12)
    assert (n1 @ a >= 0).all()
    assert (et[2:] @ a <= 1e-12).all()  # towards the equator, away from the axis


def test_loading_axis():
    axis, sym = stats.loading_axis(AXIAL)
    np.testing.assert_allclose(axis, [0, 0, 1])
    assert sym
    axis, sym = stats.loading_axis(np.eye(3))
    assert sym
    _, sym = stats.loading_axis(stats.loadings_3d()["G_simple_12"])
    assert not sym
    axis, sym = stats.loading_axis(np.diag([2.0, -1.0, -1.0]))
    np.testing.assert_allclose(axis, [1, 0, 0])
    assert sym


def test_group_averages_3d_round_trip_and_json(packing):
    ga = stats.group_averages(packing, "K", n_bins=6)
    d = ga.to_dict()
    text = json.dumps(d)
    back = stats.GroupAverages.from_dict(json.loads(text))
    assert back.dim == 3 and back.loading == "K"
    assert back.zeta == ga.zeta and back.xi == ga.xi
    for k, v in ga.bins.items():
        np.testing.assert_array_equal(back.bins[k], v)
    assert ga.zeta["exact"]["t"] is None  # compression: (E l)_t = 0 for spheres
    assert "3D K" in repr(ga)
    with pytest.raises(stats.StatisticsError, match="not a GroupAverages"):
        stats.GroupAverages.from_dict({"loading": "K"})


def test_group_averages_3d_bad_input(packing):
    with pytest.raises(stats.StatisticsError, match="unknown loading"):
        stats.group_averages(packing, "G_pure")
    with pytest.raises(stats.StatisticsError, match="3x3"):
        stats.group_averages(packing, np.eye(2))
    with pytest.raises(stats.StatisticsError, match="kt = 0"):
        stats.group_averages(packing.with_stiffness(kt=0.0), "K")
    with pytest.raises(stats.StatisticsError, match="axis"):
        stats.group_averages(packing, "K", axis=[0, 0, 0])
    import granbounds as gb

    with pytest.raises(stats.StatisticsError, match="3D"):
        stats.group_averages(gb.random_network(200, 5.0, seed=1), "K", axis=[0, 0, 1])


# --------------------------------------------------------------------------------------------
# finite-size statistics
# --------------------------------------------------------------------------------------------
def test_power_law_fit_is_linear_regression_of_the_logarithms():
    rng = np.random.default_rng(0)
    x = np.repeat([12.0, 20.0, 35.0, 60.0], 3)
    y = 1.7 * x**0.6 * np.exp(rng.normal(0, 0.1, len(x)))
    fit = stats.power_law_fit(x, y)
    ref = linregress(np.log(x), np.log(y))
    assert fit["slope"] == pytest.approx(ref.slope, rel=1e-12)
    assert fit["slope_se"] == pytest.approx(ref.stderr, rel=1e-10)
    assert fit["log_prefactor"] == pytest.approx(ref.intercept, rel=1e-12)
    assert fit["log_prefactor_se"] == pytest.approx(ref.intercept_stderr, rel=1e-10)
    lo, hi = fit["slope_ci95"]
    assert lo < 0.6 < hi and fit["n_sizes"] == 4 and fit["dof"] == 10
    exact = stats.power_law_fit([10.0, 20.0, 40.0], [3 * 10**0.25, 3 * 20**0.25, 3 * 40**0.25])
    assert exact["slope"] == pytest.approx(0.25, rel=1e-12)
    assert exact["prefactor"] == pytest.approx(3.0, rel=1e-12)
    assert exact["slope_se"] < 1e-12
    one = stats.power_law_fit([10.0, 10.0], [1.0, 2.0])
    assert one["slope"] is None and one["n_sizes"] == 1
    with pytest.raises(stats.StatisticsError, match="positive"):
        stats.power_law_fit([1.0, 2.0], [1.0, -1.0])


def test_finite_size_summary_means_and_standard_errors():
    rows = []
    for n, lb, values in (
        (500, 15.0, [1.0, 1.4, 1.2]),
        (1000, 19.0, [1.5, 1.9]),
        (2000, 24.0, [2.0]),
    ):
        for i, v in enumerate(values):
            rows.append({"n": n, "L_box": lb + 0.01 * i, "n_particles": n - 10 * i, "L_u": v})
    rows.append({"n": 2000, "L_box": 24.0, "n_particles": 1990, "L_u": None})  # failed: dropped
    s = stats.finite_size_summary(rows)
    assert [z["n"] for z in s["sizes"]] == [500, 1000, 2000]
    z = s["sizes"][0]
    assert z["n_realisations"] == 3 and z["L_u"] == pytest.approx(1.2)
    assert z["L_u_se"] == pytest.approx(np.std([1.0, 1.4, 1.2], ddof=1) / math.sqrt(3))
    assert s["sizes"][2]["L_u_se"] is None
    used = [r for r in rows if r["L_u"] is not None]
    ref = linregress(np.log([r["L_box"] for r in used]), np.log([r["L_u"] for r in used]))
    assert s["trend"]["slope"] == pytest.approx(ref.slope, rel=1e-12)
    assert s["trend"]["n_points"] == 6


def test_self_consistent_size_meets_the_rule():
    from granbounds.study.report import self_consistent_size

    trend = {"slope": 0.5, "log_prefactor": math.log(0.5)}
    sc = self_consistent_size(trend)
    assert sc["L_box"] == pytest.approx(25.0)  # L/2 = 5 * 0.5 * sqrt(L)
    assert sc["L_box"] / 2 == pytest.approx(5 * 0.5 * sc["L_box"] ** 0.5)
    assert sc["n"] == pytest.approx(12.5**3)
    assert self_consistent_size({"slope": 1.1, "log_prefactor": 0.0})["n"] is None
    assert self_consistent_size(None)["n"] is None
