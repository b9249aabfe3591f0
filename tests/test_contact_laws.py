"""Contact laws: closed forms, kn = d fn / d delta by finite differences, units, bad input."""

import numpy as np
import pytest

from granbounds import Assembly, GranboundsError
from granbounds.core.contact_laws import (
    LAWS,
    ContactLawError,
    Harmonic,
    Hertz,
    HertzMindlin,
    Linear,
    contact_law,
)

GLASS = {"young": 70e9, "poisson": 0.2}


def pair(overlaps, r_p=1.0, r_q=1.5, dim=3):
    """Assembly of pairs along x with the given overlaps, one pair per contact."""
    overlaps = np.asarray(overlaps, float)
    m = len(overlaps)
    gap = r_p + r_q - overlaps
    x = np.zeros((2 * m, dim))
    x[0::2, 1] = 10.0 * np.arange(m)
    x[1::2, 1] = 10.0 * np.arange(m)
    x[1::2, 0] = gap
    r = np.tile([r_p, r_q], m)
    contacts = np.arange(2 * m).reshape(m, 2)
    box = np.full(dim, 10.0 * m + 20.0)
    return Assembly(box=box, x=x, r=r, contacts=contacts, shift=np.zeros((m, dim), int))


def test_names():
    assert LAWS == ("linear", "harmonic", "hertz", "hertz-mindlin")
    for name, cls in zip(LAWS, (Linear, Harmonic, Hertz, HertzMindlin), strict=True):
        law = contact_law(name, **(GLASS if "hertz" in name else {}))
        assert isinstance(law, cls) and law.name == name
        assert law.to_dict()["name"] == name and law.to_dict()["units"]


def test_harmonic_closed_form():
    eps, rp, rq = 2.5, 0.7, 1.3
    delta = np.array([1e-6, 1e-3, 0.05])
    s = contact_law("harmonic", epsilon=eps).state(pair(delta, rp, rq))
    sigma = rp + rq
    np.testing.assert_allclose(s.overlap, delta, rtol=1e-9, atol=1e-15)
    np.testing.assert_allclose(s.fn, eps * s.overlap / sigma**2, rtol=1e-15)
    np.testing.assert_allclose(s.kn, eps / sigma**2, rtol=1e-15)
    assert np.all(s.kt == 0) and s.n_open == 0 and s.fn_source == "law"
    # the force is -dU/dr of U = eps/2 (1 - r/sigma)^2
    law = Harmonic(eps)
    r = sigma - delta
    h = 1e-7
    u = lambda rr: law.energy(sigma - rr, rp, rq)  # noqa: E731
    np.testing.assert_allclose(-(u(r + h) - u(r - h)) / (2 * h), law.evaluate(delta, rp, rq)[0])


def test_hertz_closed_form_and_reference_numbers():
    law = contact_law("hertz", **GLASS)
    e_star = 70e9 / (2 * (1 - 0.2**2))
    assert law.effective_modulus == pytest.approx(e_star, rel=1e-15)
    # 1/E* = (1 - nu1^2)/E1 + (1 - nu2^2)/E2 for two identical grains
    assert 1 / law.effective_modulus == pytest.approx(2 * (1 - 0.04) / 70e9, rel=1e-15)
    rp, rq, delta = 1e-4, 2e-4, np.array([1e-9, 1e-7, 1e-6])  # SI: metres
    s = law.state(pair(delta, rp, rq))
    r_star = rp * rq / (rp + rq)
    a = np.sqrt(r_star * s.overlap)
    np.testing.assert_allclose(s.fn, 4 / 3 * e_star * np.sqrt(r_star) * s.overlap**1.5, rtol=1e-14)
    np.testing.assert_allclose(s.kn, 2 * e_star * a, rtol=1e-14)
    assert np.all(s.kt == 0)
    # glass beads of 0.2 mm diameter pressed by 1 N: delta = (3F / (4 E* sqrt(R*)))^(2/3)
    f = 1.0
    d1 = (3 * f / (4 * e_star * np.sqrt(0.5e-4))) ** (2 / 3)
    fn = law.evaluate(np.array([d1]), np.array([1e-4]), np.array([1e-4]))[0]
    assert fn[0] == pytest.approx(1.0, rel=1e-13)
    assert 1e-6 < d1 < 1e-5  # about 2 micrometres


def test_hertz_mindlin_closed_form():
    nu = 0.2
    law = contact_law("hertz-mindlin", young=70e9, poisson=nu)
    g = 70e9 / (2 * (1 + nu))
    g_star = g / (2 * (2 - nu))
    assert law.effective_shear_modulus == pytest.approx(g_star, rel=1e-15)
    # 1/G* = (2 - nu1)/G1 + (2 - nu2)/G2
    assert 1 / g_star == pytest.approx(2 * (2 - nu) / g, rel=1e-15)
    s = law.state(pair([1e-7, 3e-7], 1e-4, 1e-4))
    a = np.sqrt(0.5e-4 * s.overlap)
    np.testing.assert_allclose(s.kt, 8 * g_star * a, rtol=1e-14)
    np.testing.assert_allclose(s.kt / s.kn, 2 * (1 - nu) / (2 - nu), rtol=1e-14)
    hertz = contact_law("hertz", young=70e9, poisson=nu).state(pair([1e-7, 3e-7], 1e-4, 1e-4))
    np.testing.assert_array_equal(s.fn, hertz.fn)
    np.testing.assert_array_equal(s.kn, hertz.kn)


def test_makse_and_agnolin_roux_forms():
    # Makse et al. 2004: F = (2/3) (4G/(1-nu)) R^(1/2) xi^(3/2), xi = delta/2, identical R
    # Agnolin & Roux 2007: F = (E/(1-nu^2)) sqrt(d)/3 h^(3/2), d = 2R, h = delta
    young, nu, radius, delta = 70e9, 0.2, 1e-4, np.array([2e-7])
    law = Hertz(young, nu)
    fn = law.evaluate(delta, np.array([radius]), np.array([radius]))[0]
    g = young / (2 * (1 + nu))
    makse = 2 / 3 * 4 * g / (1 - nu) * np.sqrt(radius) * (delta / 2) ** 1.5
    agnolin = young / (1 - nu**2) * np.sqrt(2 * radius) / 3 * delta**1.5
    np.testing.assert_allclose(fn, makse, rtol=1e-14)
    np.testing.assert_allclose(fn, agnolin, rtol=1e-14)


@pytest.mark.parametrize("name", ["harmonic", "hertz", "hertz-mindlin"])
def test_kn_is_the_derivative_of_fn(name):
    law = contact_law(name, **({} if name == "harmonic" else GLASS))
    rp, rq = np.full(3, 1.1e-4), np.full(3, 0.8e-4)
    delta = np.array([1e-8, 1e-7, 1e-6])
    h = 1e-6 * delta
    up = law.evaluate(delta + h, rp, rq)[0]
    down = law.evaluate(delta - h, rp, rq)[0]
    np.testing.assert_allclose((up - down) / (2 * h), law.evaluate(delta, rp, rq)[1], rtol=1e-8)
    # and fn = dU/d delta
    e = law.energy
    np.testing.assert_allclose(
        (e(delta + h, rp, rq) - e(delta - h, rp, rq)) / (2 * h),
        law.evaluate(delta, rp, rq)[0],
        rtol=1e-8,
    )


def test_units_are_consistent():
    # the same beads in SI (m, Pa: N) and in mm and MPa (N/mm^2: forces in N again)
    si = contact_law("hertz-mindlin", young=70e9, poisson=0.2)
    mm = contact_law("hertz-mindlin", young=70e3, poisson=0.2)
    s_si = si.state(pair([1e-7, 5e-7], 1e-4, 2e-4))
    s_mm = mm.state(pair([1e-4, 5e-4], 1e-1, 2e-1))
    np.testing.assert_allclose(s_mm.fn, s_si.fn, rtol=1e-8)  # newtons both
    np.testing.assert_allclose(s_mm.kn * 1e3, s_si.kn, rtol=1e-8)  # N/mm -> N/m
    np.testing.assert_allclose(s_mm.kt * 1e3, s_si.kt, rtol=1e-8)
    # harmonic: eps in J with metres, or in mJ with millimetres: fn in N both
    h_si = Harmonic(2.0).state(pair([1e-5], 1e-3, 1e-3))
    h_mm = Harmonic(2000.0).state(pair([1e-2], 1.0, 1.0))
    np.testing.assert_allclose(h_mm.fn, h_si.fn, rtol=1e-8)
    # pressure scales
    assert Harmonic(2.0).pressure_unit(0.5, 2) == pytest.approx(8.0)
    assert Hertz(2.0, 0.0).pressure_unit(3.0, 3) == pytest.approx(1.0)
    assert Hertz(2.0, 0.0).pressure_unit(3.0, 2) == pytest.approx(3.0)


@pytest.mark.parametrize("name", ["harmonic", "hertz", "hertz-mindlin"])
def test_open_contacts_carry_nothing(name):
    law = contact_law(name, **({} if name == "harmonic" else GLASS))
    s = law.state(pair([1e-3, -1e-3, 0.0, 2e-3], 1.0, 1.0))
    assert s.n_open == 2
    for v in (s.fn, s.kn, s.kt):
        assert v[1] == 0 and v[2] == 0 and np.all(np.isfinite(v))
    assert s.fn[0] > 0 and s.kn[3] > 0


def test_linear_keeps_the_springs_and_the_files_forces():
    a = pair([1e-3, -2e-3], 1.0, 1.0, dim=2)
    s = contact_law("linear").state(a.with_stiffness(kn=2.0, kt=0.3))
    np.testing.assert_array_equal(s.kn, [2.0, 2.0])
    np.testing.assert_array_equal(s.kt, [0.3, 0.3])
    assert s.fn_source == "none" and np.all(s.fn == 0) and s.n_open == 0
    s = contact_law("linear", kn=5.0, kt=1.0).state(a)
    np.testing.assert_array_equal(s.kn, [5.0, 5.0])
    np.testing.assert_array_equal(s.kt, [1.0, 1.0])
    loaded = Assembly(box=a.box, x=a.x, r=a.r, contacts=a.contacts, shift=a.shift, fn=[0.25, -0.5])
    s = contact_law("linear").state(loaded)
    assert s.fn_source == "file"
    np.testing.assert_array_equal(s.fn, [0.25, -0.5])


def test_hertz_on_disks_is_the_sphere_formula():
    d2 = Hertz(2.0, 0.0).state(pair([1e-3], 1.0, 2.0, dim=2))
    d3 = Hertz(2.0, 0.0).state(pair([1e-3], 1.0, 2.0, dim=3))
    np.testing.assert_allclose(d2.fn, d3.fn, rtol=1e-12)
    with pytest.raises(ContactLawError, match="3D"):
        HertzMindlin(2.0, 0.0).state(pair([1e-3], 1.0, 2.0, dim=2))


@pytest.mark.parametrize(
    "name, params, message",
    [
        ("hertzian", {}, "unknown contact law 'hertzian'"),
        (None, {}, "unknown contact law"),
        ("hertz", {"young": 1.0}, "'poisson' is required"),
        ("hertz-mindlin", {"poisson": 0.2}, "'young' is required"),
        ("hertz", {"young": 0.0, "poisson": 0.2}, "young must be > 0"),
        ("hertz", {"young": float("inf"), "poisson": 0.2}, "young must be finite"),
        ("hertz", {"young": 1.0, "poisson": 0.5}, "poisson must be > -1 and < 0.5"),
        ("hertz", {"young": 1.0, "poisson": -1.0}, "poisson must be > -1 and < 0.5"),
        ("hertz", {"young": "70e9", "poisson": 0.2}, "young must be a number"),
        ("harmonic", {"epsilon": -1.0}, "epsilon must be > 0"),
        ("harmonic", {"epsilon": float("nan")}, "epsilon must be finite"),
        ("harmonic", {"eps": 1.0}, "unknown parameter 'eps'"),
        ("linear", {"kn": 0.0}, "kn must be > 0"),
        ("linear", {"kt": -1.0}, "kt must be >= 0"),
        ("linear", {"kt": True}, "kt must be a number"),
    ],
)
def test_bad_parameters(name, params, message):
    with pytest.raises(GranboundsError, match=message) as info:
        contact_law(name, **params)
    assert isinstance(info.value, ValueError)
    assert "\n" not in str(info.value)
