"""Group averages (sec. 6.2, eq. 26) and correlation functions (sec. 6.3, eq. 27).

Expected values come from closed forms (honeycomb and triangular lattices), from a
brute-force pair loop written here, and from a synthetic Gaussian field of known covariance.
"""

from __future__ import annotations

import json
import math

import matplotlib
import numpy as np
import pytest
from conftest import square_with_rattler_and_cluster

import granbounds as gb
from granbounds.analysis import stats
from granbounds.core.cell import wrap

matplotlib.use("Agg")


def rotated_90(a):
    """The assembly turned by +90 degrees: x -> (-y, x), cell (Lx, Ly) -> (Ly, Lx)."""
    box = a.box[::-1].copy()
    x, _ = wrap(np.stack([-a.x[:, 1], a.x[:, 0]], 1), box)
    l = a.branch_vectors
    lr = np.stack([-l[:, 1], l[:, 0]], 1)
    p, q = a.contacts.T
    s = np.rint((lr - (x[q] - x[p])) / box).astype(np.int64)
    return gb.Assembly(
        box=box, x=x, r=a.r, contacts=a.contacts, shift=s, kn=a.kn, kt=a.kt, meta=a.meta
    )


def rotation(angle):
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, -s], [s, c]])


@pytest.fixture(scope="module")
def network():
    return gb.random_network(800, 5.0, seed=3, kt=0.4)


# --------------------------------------------------------------------------------------------
# group averages
# --------------------------------------------------------------------------------------------
def test_uniform_fields_give_unit_amplitudes(network):
    for loading in ("G_simple", "G_pure"):
        ga = stats.group_averages(network, loading)
        assert ga.zeta["uniform"] == {"n": 1.0, "t": 1.0}
        assert ga.xi["uniform"] == {"n": 1.0, "t": 1.0}
        # the random network is not uniform: exact and local amplitudes differ from 1
        assert abs(ga.zeta["exact"]["n"] - 1.0) > 0.05
        assert abs(ga.xi["exact"]["n"] - 1.0) > 0.05


def test_amplitude_is_the_weighted_least_squares_ratio():
    count = np.array([3, 0, 5, 2])
    pred = np.array([1.0, np.nan, -2.0, 0.5])
    obs = 2.5 * pred + np.array([0.1, np.nan, 0.05, -0.4])
    keep = count > 0
    # the minimiser of sum n (o - a p)^2, by a dense grid search
    grid = np.linspace(2.0, 3.0, 200001)
    resid = (count[keep] * (obs[keep] - grid[:, None] * pred[keep]) ** 2).sum(1)
    a = stats.amplitude(count, obs, pred, scale=1.0)
    assert a == pytest.approx(grid[np.argmin(resid)], abs=1e-5)
    assert stats.amplitude(count, obs, 0 * pred, scale=1.0) is None


def test_compression_has_no_tangential_amplitude(network):
    """E = I: (E l)_t = l.t = 0 on every contact, zeta_t is undefined.  The polygon vector h
    is not parallel to n, so (sigma h)_t is small but not zero and xi_t stays a number."""
    ga = stats.group_averages(network, "K")
    for kind in ("exact", "local", "uniform"):
        assert ga.zeta[kind]["t"] is None
        assert ga.zeta[kind]["n"] is not None and ga.xi[kind]["n"] is not None
    assert np.allclose(ga.bins["El_t"], 0.0, atol=1e-14)
    small = np.abs(ga.bins["sigma_h_t"]).max() / np.abs(ga.bins["sigma_h_n"]).min()
    assert 0 < small < 0.25


@pytest.mark.parametrize("kt", [0.3, 1.7])
def test_honeycomb_closed_form_and_isotropy(kt):
    """Honeycomb: each particle's three bonds at 120 degrees; under any shear E the second
    sublattice shifts by u = -a kappa e^{3 i theta0} (complex notation), kappa =
    (kn - kt)/(kn + kt), so Delta_n = (1 - kappa)(E l)_n and Delta_t = (1 + kappa)(E l)_t on
    every bond; the local adjustment moves both sublattices, doubling the shift.  The
    polygons are triangles of a Bravais lattice: the uniform stress is exact, xi = 1."""
    kn = 1.0
    kappa = (kn - kt) / (kn + kt)
    a = gb.honeycomb_lattice(4, 3, kn=kn, kt=kt)
    for angle in (0.0, 0.3, 1.1, math.pi / 4):
        R = rotation(angle)
        ga = stats.group_averages(a, R @ np.diag([1.0, -1.0]) @ R.T)
        assert ga.zeta["exact"]["n"] == pytest.approx(1 - kappa, abs=1e-12)
        assert ga.zeta["exact"]["t"] == pytest.approx(1 + kappa, abs=1e-12)
        assert ga.zeta["local"]["n"] == pytest.approx(1 - 2 * kappa, abs=1e-12)
        assert ga.zeta["local"]["t"] == pytest.approx(1 + 2 * kappa, abs=1e-12)
        for kind in ("exact", "local", "exact_particles"):
            assert ga.xi[kind]["n"] == pytest.approx(1.0, abs=1e-12)
            assert ga.xi[kind]["t"] == pytest.approx(1.0, abs=1e-12)


def test_triangular_lattice_is_the_dual_of_the_honeycomb():
    """Triangular (Bravais): uniform strain exact, zeta = 1.  Its polygons form a honeycomb
    with compliances, so xi follows the honeycomb form with 1/kn, 1/kt:
    xi_n = 2 kn/(kn + kt), xi_t = 2 kt/(kn + kt), local (3kn - kt)/(kn + kt) and
    (3kt - kn)/(kn + kt)."""
    kn, kt = 1.0, 0.3
    a = gb.triangular_lattice(4, 3, kn=kn, kt=kt)
    for loading in ("G_simple", "G_pure"):
        ga = stats.group_averages(a, loading)
        for kind in ("exact", "local"):
            assert ga.zeta[kind]["n"] == pytest.approx(1.0, abs=1e-12)
            assert ga.zeta[kind]["t"] == pytest.approx(1.0, abs=1e-12)
        assert ga.xi["exact"]["n"] == pytest.approx(2 * kn / (kn + kt), abs=1e-12)
        assert ga.xi["exact"]["t"] == pytest.approx(2 * kt / (kn + kt), abs=1e-12)
        assert ga.xi["local"]["n"] == pytest.approx((3 * kn - kt) / (kn + kt), abs=1e-12)
        assert ga.xi["local"]["t"] == pytest.approx((3 * kt - kn) / (kn + kt), abs=1e-12)
        assert ga.diagnostics["exact_force_difference"] < 1e-12


def test_bins_cover_all_contacts_and_reversal_is_the_same_contact(network):
    a = square_with_rattler_and_cluster()
    ga = stats.group_averages(a, "G_simple", n_bins=7)
    assert ga.bins["count"].sum() == ga.n_contacts == 32  # the cluster's contact is pruned
    ga = stats.group_averages(network, "G_simple", n_bins=12)
    assert ga.bins["count"].sum() == network.n_contacts
    assert len(ga.theta) == 12 and np.all(np.diff(ga.theta) > 0)
    assert ga.theta[0] > 0 and ga.theta[-1] < np.pi
    # normals on the edges of [0, pi): theta = 0 and pi are the same orientation
    n = np.array([[1.0, 0.0], [-1.0, 0.0], [0.0, 1.0], [0.0, -1.0], [-1.0, -1e-17], [1, -1e-20]])
    idx, theta = stats.orientation_bins(n, 4)
    assert idx.tolist() == [0, 0, 2, 2, 0, 0]
    assert np.all((theta >= 0) & (theta < np.pi))
    # reversing every contact (q -> p, -shift) changes nothing
    rev = gb.Assembly(
        box=network.box,
        x=network.x,
        r=network.r,
        contacts=network.contacts[:, ::-1],
        shift=-network.shift,
        kn=network.kn,
        kt=network.kt,
    )
    gr = stats.group_averages(rev, "G_simple", n_bins=12)
    assert np.array_equal(gr.bins["count"], ga.bins["count"])
    for key in ("Delta_n_exact", "Delta_t_local", "f_n_exact", "f_t_local"):
        assert np.allclose(gr.bins[key], ga.bins[key], rtol=1e-9, atol=1e-12)


def test_rotation_by_90_degrees_rolls_the_groups(network):
    rot = rotated_90(network)
    R = rotation(math.pi / 2)
    E = gb.LOADINGS["G_pure"].reshape(2, 2)
    ga = stats.group_averages(network, E, n_bins=18)
    gr = stats.group_averages(rot, R @ E @ R.T, n_bins=18)
    for amp in ("zeta", "xi"):
        for kind in ("exact", "local"):
            for comp in ("n", "t"):
                got = getattr(gr, amp)[kind][comp]
                assert got == pytest.approx(getattr(ga, amp)[kind][comp], rel=1e-9)
    for key in ("count", "Delta_n_exact", "Delta_t_exact", "f_n_local", "f_t_exact"):
        assert np.allclose(np.roll(ga.bins[key], 9), gr.bins[key], rtol=1e-9, atol=1e-12)


def test_group_averages_to_dict_is_json(network):
    d = stats.group_averages(network, "G_simple").to_dict()
    text = json.dumps(d, allow_nan=False)
    back = json.loads(text)
    assert back["zeta"]["exact"]["n"] == pytest.approx(d["zeta"]["exact"]["n"])
    assert len(back["bins"]["count"]) == back["n_bins"] == 18


def test_empty_groups_are_nan_not_zero():
    ga = stats.group_averages(gb.square_lattice(3, 3), "G_simple", n_bins=8)
    empty = ga.bins["count"] == 0
    assert empty.any() and np.isnan(ga.bins["Delta_n_exact"][empty]).all()
    assert json.dumps(ga.to_dict(), allow_nan=False)


def test_group_averages_bad_input(network):
    with pytest.raises(stats.StatisticsError, match="unknown loading"):
        stats.group_averages(network, "shear")
    with pytest.raises(stats.StatisticsError, match="2x2"):
        stats.group_averages(network, np.ones(3))
    with pytest.raises(stats.StatisticsError, match="n_bins"):
        stats.group_averages(network, "K", n_bins=0)
    with pytest.raises(stats.StatisticsError, match="kt = 0.0 on contact 0"):
        stats.group_averages(network.with_stiffness(kt=0.0), "K")
    assert issubclass(stats.StatisticsError, gb.GranboundsError)


# --------------------------------------------------------------------------------------------
# correlation functions
# --------------------------------------------------------------------------------------------
def brute_force(x, v, box, edges):
    """Pair sums by a loop over the points, minimum image written out."""
    n_bins = len(edges) - 1
    width = edges[1] - edges[0]
    num = np.zeros(n_bins)
    cnt = np.zeros(n_bins)
    for i in range(len(x)):
        d = x - x[i]
        d -= box * np.round(d / box)
        r = np.hypot(d[:, 0], d[:, 1])
        r[i] = -1.0
        ok = (r > 0) & (r <= edges[-1])
        b = np.minimum(np.ceil(r[ok] / width).astype(int) - 1, n_bins - 1)
        np.add.at(num, b, v[ok] @ v[i])
        np.add.at(cnt, b, 1)
    norm = (v * v).sum() / len(x)
    with np.errstate(invalid="ignore"):
        return cnt, num / cnt / norm


def test_pairs_method_equals_brute_force():
    rng = np.random.default_rng(5)
    box = np.array([13.0, 9.0])
    x = rng.random((400, 2)) * box
    v = rng.standard_normal((400, 2)) + np.sin(x)  # correlated, with a mean
    edges = np.linspace(0, 4.4, 12)
    p = stats.pair_correlation(x, v, box, r_max=4.4, n_bins=11, method="pairs")
    cnt, rho = brute_force(x, v, box, edges)
    assert p.n_centres == 400
    assert np.array_equal(p.n_pairs, cnt)
    assert np.allclose(p.rho, rho, rtol=1e-10, atol=1e-12)


def test_fft_is_the_pair_estimator_for_points_at_cell_centres():
    """Points at the centres of grid cells: every cell lag is the exact pair separation."""
    rng = np.random.default_rng(6)
    h = 0.5
    ng = np.array([30, 22])
    box = ng * h
    cells = rng.choice(ng[0] * ng[1], 350, replace=False)
    x = (np.stack([cells // ng[1], cells % ng[1]], 1) + 0.5) * h
    v = rng.standard_normal((350, 2)) + np.cos(x)
    r_max, n_bins = 5.37, 9  # no pair distance on a bin edge
    p = stats.pair_correlation(
        x, v, box, r_max, n_bins, method="fft", grid_spacing=h, n_exact_bins=0
    )
    cnt, rho = brute_force(x, v, box, np.linspace(0, r_max, n_bins + 1))
    assert np.array_equal(p.n_pairs, cnt)
    assert np.allclose(p.rho, rho, rtol=1e-9, atol=1e-12)


def test_subsampled_pairs_are_counted_and_seeded():
    rng = np.random.default_rng(7)
    box = np.array([40.0, 40.0])
    x = rng.random((3000, 2)) * box
    v = rng.standard_normal(3000)
    a = stats.pair_correlation(x, v, box, 5.0, 5, method="pairs", max_pairs=50_000, seed=1)
    b = stats.pair_correlation(x, v, box, 5.0, 5, method="pairs", max_pairs=50_000, seed=1)
    assert a.n_centres < 3000 and np.array_equal(a.rho, b.rho)
    # each centre has ~ density pi r^2 = 147 neighbours: ~50,000 pairs in all
    assert 30_000 < a.n_pairs.sum() < 60_000


def gaussian_field(box, length, ng, rng):
    """Two independent periodic Gaussian fields with covariance exp(-r/length) on a grid
    (circulant embedding: the FFT of the covariance is the spectrum)."""
    h = box / ng
    lag = np.fft.fftfreq(ng, 1.0 / ng) * h
    cov = np.exp(-np.hypot(lag[:, None], lag[None, :]) / length)
    spectrum = np.clip(np.fft.fft2(cov).real, 0.0, None)
    z = rng.standard_normal((2, ng, ng))
    return np.fft.ifft2(np.sqrt(spectrum) * np.fft.fft2(z)).real, h


def test_synthetic_field_gives_its_correlation_length_back():
    """rho = exp(-r/L) integrates to L and has decay length L.  Over ten seeds the estimates
    scatter by 3% (integral) and 5% (fit) around L = 3 in a 300 x 300 cell (100 lengths per
    side); the tolerance 15% is five standard deviations."""
    length, box, ng = 3.0, 300.0, 600
    rng = np.random.default_rng(11)
    field, h = gaussian_field(box, length, ng, rng)
    x = rng.random((30000, 2)) * box
    idx = np.rint(x / h).astype(int) % ng
    v = field[:, idx[:, 0], idx[:, 1]].T
    v = v - v.mean(axis=0)
    p = stats.pair_correlation(x, v, [box, box], r_max=30.0, n_bins=60, grid_spacing=h / 2)
    r = np.concatenate([[0.0], p.r])
    rho = np.concatenate([[1.0], p.rho])
    out = stats.correlation_length(r, rho, fit_start=1.0)
    assert out["L"] == pytest.approx(length, rel=0.15)
    assert out["L_fit"] == pytest.approx(length, rel=0.15)
    # both components alone correlate alike (isotropic, independent components)
    assert np.allclose(p.rho_components[0, :10], p.rho_components[1, :10], atol=0.08)
    assert np.allclose(p.rho[:10], np.exp(-p.r[:10] / length), atol=0.08)


def test_correlation_length_closed_forms():
    r = np.linspace(0.0, 40.0, 4001)
    out = stats.correlation_length(r, np.exp(-r / 4.0), fit_start=1.0)
    assert out["L"] == pytest.approx(4.0 * (1 - math.exp(-10.0)), rel=1e-5)
    assert out["reached_r_max"] and out["r_cut"] == 40.0
    assert out["L_fit"] == pytest.approx(4.0, rel=1e-10)
    assert out["A_fit"] == pytest.approx(1.0, rel=1e-10)
    # fit window: from fit_start to the first rho < 0.05, i.e. r < 4 ln 20
    assert out["fit_range"][0] == pytest.approx(1.0)
    assert out["fit_range"][1] == pytest.approx(4.0 * math.log(20.0), abs=0.011)
    # a triangle 1 - r/a integrates to a/2 and is cut at its zero a
    r = np.array([0.0, 1.0, 2.0, 3.0, 4.0])
    out = stats.correlation_length(r, 1.0 - r / 2.5)
    assert out["L"] == pytest.approx(1.25, rel=1e-12)
    assert out["r_cut"] == pytest.approx(2.5, rel=1e-12)
    assert out["L_fit"] is None  # fewer than three points above the floor


def test_required_particles_matches_the_paper():
    assert stats.required_particles(6.0) == {"2d": 900, "3d": 27000}
    assert stats.required_particles(None) == {"2d": None, "3d": None}


@pytest.fixture(scope="module")
def corr(network):
    return stats.correlations(network, n_bins=30)


def test_correlations_of_a_network(network, corr):
    assert corr.rho_u[0] == 1.0 and corr.rho_phi[0] == 1.0
    assert (corr.rho_u_components[:, 0] == 1.0).all()
    assert corr.r[0] == 0.0 and len(corr.r) == len(corr.rho_u) == 31
    R = network.r.mean()
    assert corr.R_avg == pytest.approx(R)
    assert corr.L_box == pytest.approx(math.sqrt(network.area) / R)
    assert corr.n_pairs_u[0] == network.n_particles
    assert corr.n_polygons == corr.n_pairs_phi[0] == network.n_contacts - network.n_particles
    # all ordered pairs within r_max: about n^2 pi r_max^2 / A
    r_max = corr.pair_u.edges[-1] * R
    expect = network.n_particles**2 * math.pi * r_max**2 / network.area
    assert corr.n_pairs_u[1:].sum() == pytest.approx(expect, rel=0.05)
    assert 0 < corr.L_u < corr.r_u[-1] and 0 < corr.L_phi < corr.r_phi[-1]
    assert corr.n_required == stats.required_particles(corr.L_u)
    d = corr.to_dict()
    json.dumps(d, allow_nan=False)
    for key in ("L_u", "L_phi", "L_box", "R_avg", "L_u_fit", "L_phi_fit", "n_required"):
        assert key in d


def test_fft_and_pairs_agree_on_a_network(network, corr):
    exact = stats.correlations(network, n_bins=30, method="pairs")
    ok = corr.n_pairs_u > 0
    assert np.allclose(corr.rho_u[ok], exact.rho_u[ok], atol=0.02)
    assert np.allclose(corr.rho_phi, exact.rho_phi, atol=0.02, equal_nan=True)
    assert corr.L_u == pytest.approx(exact.L_u, rel=0.05)
    assert corr.L_phi == pytest.approx(exact.L_phi, rel=0.05)


def test_correlations_are_invariant_under_rotation(network):
    a = stats.correlations(network, n_bins=20, method="pairs", r_max=12.0)
    b = stats.correlations(rotated_90(network), n_bins=20, method="pairs", r_max=12.0)
    assert np.array_equal(a.n_pairs_u, b.n_pairs_u)
    assert np.allclose(a.rho_u, b.rho_u, rtol=1e-8, atol=1e-10, equal_nan=True)
    assert np.allclose(a.rho_phi, b.rho_phi, rtol=1e-8, atol=1e-10, equal_nan=True)
    # the components trade places: x of the rotated field is y of the original
    assert np.allclose(
        a.rho_u_components[::-1], b.rho_u_components, rtol=1e-8, atol=1e-10, equal_nan=True
    )
    assert a.L_u == pytest.approx(b.L_u, rel=1e-9)


def test_honeycomb_fluctuation_alternates_between_sublattices():
    """Under shear the exact u of a honeycomb is +-u0/2 on its two sublattices (see the
    group-average test), so rho over a shell is the mean of s_i s_j, s = +-1 the sublattice:
    -1 for nearest neighbours.  Its polygons form a Bravais lattice: phi vanishes."""
    a = gb.honeycomb_lattice(6, 4)
    s = np.where(np.arange(a.n_particles) % 4 % 2 == 0, 1.0, -1.0)  # sites 0, 2 vs 1, 3
    assert (s[a.contacts[:, 0]] * s[a.contacts[:, 1]] == -1).all()  # bipartite
    r_max, n_bins = 9.1, 13  # in R_avg = 0.5; no neighbour shell on a bin edge
    R = a.r.mean()
    for angle in (0.0, 0.7):
        E = rotation(angle) @ np.diag([1.0, -1.0]) @ rotation(angle).T
        c = stats.correlations(a, E, r_max=r_max, n_bins=n_bins, method="pairs")
        edges = np.linspace(0, r_max, n_bins + 1)
        cnt, rho = brute_force(a.x / R, s[:, None], a.box / R, edges)
        assert np.array_equal(c.n_pairs_u[1:], cnt)
        assert np.allclose(c.rho_u[1:], rho, atol=1e-9, equal_nan=True)
        first = int(np.flatnonzero(cnt)[0])
        assert c.rho_u[1 + first] == pytest.approx(-1.0, abs=1e-9)
        assert c.diagnostics["vanishing"] == ["phi"]
        assert c.L_phi is None and np.isnan(c.rho_phi).all() and c.pair_phi is None
        assert c.L_u is not None
        json.dumps(c.to_dict(), allow_nan=False)


def test_triangular_lattice_phi_alternates_between_up_and_down_triangles():
    a = gb.triangular_lattice(6, 4)
    faces = gb.polygons(a)
    h = math.sqrt(3.0) / 2  # row spacing: up triangles have centres h/3 above a row
    s = np.where(np.mod(faces.centres[:, 1] / h, 1.0) < 0.5, 1.0, -1.0)
    assert (s[faces.left] * s[faces.right] == -1).all()
    R = a.r.mean()
    r_max, n_bins = 5.9, 10
    c = stats.correlations(a, "G_simple", r_max=r_max, n_bins=n_bins, method="pairs")
    cnt, rho = brute_force(faces.centres / R, s[:, None], a.box / R, np.linspace(0, r_max, 11))
    assert c.diagnostics["vanishing"] == ["u"] and c.L_u is None
    assert c.n_required == {"2d": None, "3d": None}
    assert np.array_equal(c.n_pairs_phi[1:], cnt)
    assert np.allclose(c.rho_phi[1:], rho, atol=1e-9, equal_nan=True)


def test_correlation_bad_input(network):
    with pytest.raises(stats.StatisticsError, match="r_max"):
        stats.correlations(network, r_max=1e6)
    with pytest.raises(stats.StatisticsError, match="method"):
        stats.correlations(network, method="slow")
    with pytest.raises(stats.StatisticsError, match="zero"):
        stats.pair_correlation(network.x, np.zeros(network.n_particles), network.box, 3.0)
    with pytest.raises(stats.StatisticsError, match="same n"):
        stats.pair_correlation(network.x, np.ones(5), network.box, 3.0)


def test_finite_size_study_rows():
    rows = stats.finite_size_study(
        [gb.random_network(n, 5.0, seed=1) for n in (300, 600)], n_bins=20
    )
    assert [r["n_particles"] for r in rows] == [300, 600]
    side = [r["L_box"] * r["R_avg"] for r in rows]  # random_network: side sqrt(n)
    assert side == pytest.approx([math.sqrt(300), math.sqrt(600)], rel=1e-12)
    for r in rows:
        assert r["L_u"] > 0 and r["L_phi"] > 0
        assert r["L_box_over_L_u"] == pytest.approx(r["L_box"] / r["L_u"])
    json.dumps(rows, allow_nan=False)


# --------------------------------------------------------------------------------------------
# figures
# --------------------------------------------------------------------------------------------
def test_figures(network, corr, tmp_path):
    import matplotlib.pyplot as plt

    from granbounds.plot import stats as plots

    ga = stats.group_averages(network, "G_simple")
    axes = plots.plot_group_averages(ga)
    assert axes.shape == (2, 2)
    # per panel: uniform, zero line, exact markers and fit, local markers and fit
    assert all(len(ax.lines) == 6 for ax in axes.ravel())
    ax = plots.plot_group_averages(ga, ax=axes[0, 0], quantity="f_t")
    assert ax is axes[0, 0]
    lams = [0.2, 0.5]
    gas = [stats.group_averages(network.with_stiffness(kt=k), "G_simple") for k in lams]
    ax = plots.plot_amplitudes(lams, gas)
    assert len(ax.lines) == 8 + 1
    y = ax.lines[0].get_ydata()
    assert y[1] == pytest.approx(gas[1].zeta["exact"]["n"])
    with pytest.raises(ValueError, match="stiffness ratios"):
        plots.plot_amplitudes([0.1], gas)
    axes = plots.plot_correlations(corr)
    assert len(axes) == 2
    axes[0].figure.savefig(tmp_path / "fig7.png")
    assert (tmp_path / "fig7.png").stat().st_size > 1000
    # a vanishing phi (honeycomb) draws u only
    honey = stats.correlations(gb.honeycomb_lattice(6, 4), "G_simple", n_bins=10)
    axes = plots.plot_correlations(honey)
    assert len(axes[0].lines) == 2  # rho_u and the zero line
    axes = plots.plot_group_averages(ga, ax=list(plt.subplots(1, 4)[1]))
    assert len(axes) == 4 and all(len(a.lines) == 6 for a in axes)
