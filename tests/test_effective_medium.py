"""Effective-medium theory (Walton/Digby) against the rock-physics closed forms, and the
identity that makes it the uniform-strain estimate of a packing."""

import math

import numpy as np
import pytest

import granbounds as gb
from granbounds.analysis.effective_medium import effective_medium, wave_speeds
from granbounds.core.contact_laws import ContactLawError, apply_law, contact_law


@pytest.mark.parametrize("nu", [0.0, 0.2, 0.25, 0.45])
@pytest.mark.parametrize("p", [1e4, 1e6, 1e7])
def test_hertz_mindlin_moduli_of_the_rock_physics_handbook(nu, p):
    # Mavko, Mukerji & Dvorkin, sec. 5.4: with the grain shear modulus mu and the solid
    # fraction phi = 1 - porosity,
    #   K = [z^2 phi^2 mu^2 p / (18 pi^2 (1 - nu)^2)]^(1/3)
    #   G = (5 - 4 nu)/(5 (2 - nu)) [3 z^2 phi^2 mu^2 p / (2 pi^2 (1 - nu)^2)]^(1/3)
    E, z, phi, R = 70e9, 6.3, 0.63, 1e-4
    mu = E / (2 * (1 + nu))
    law = contact_law("hertz-mindlin", young=E, poisson=nu)
    emt = effective_medium(law, z, phi, R, p)
    K = (z**2 * phi**2 * mu**2 * p / (18 * math.pi**2 * (1 - nu) ** 2)) ** (1 / 3)
    G = (
        (5 - 4 * nu)
        / (5 * (2 - nu))
        * (3 * z**2 * phi**2 * mu**2 * p / (2 * math.pi**2 * (1 - nu) ** 2)) ** (1 / 3)
    )
    assert emt["K"] == pytest.approx(K, rel=1e-12)
    assert emt["G_no_slip"] == pytest.approx(G, rel=1e-12)
    assert emt["G_frictionless"] == pytest.approx(0.6 * K, rel=1e-12)  # Walton's smooth
    # the force that gives the pressure: p = z phi f / (4 pi R^2)
    assert z * phi * emt["mean_force"] / (4 * math.pi * R**2) == pytest.approx(p, rel=1e-14)


def test_isotropic_projections_of_the_uniform_strain_tensor_ignore_the_fabric():
    # for equal kn, kt on every contact, K and G of the uniform strain depend only on
    # sum r^2: K = kn sum r^2 / (9 V), G = (2 kn + 3 kt) sum r^2 / (30 V), whatever the
    # directions (this is what makes the EMT of identical spheres a closed form)
    a = gb.random_network_3d(300, 7.0, seed=5, jitter=0.4, kn=2.0, kt=0.7)
    l = a.branch_vectors
    r2 = float(np.einsum("md,md->", l, l))
    res = gb.analyze(a)
    assert res.moduli["K"].uniform_strain == pytest.approx(2.0 * r2 / (9 * a.volume), rel=1e-12)
    expected_G = (2 * 2.0 + 3 * 0.7) * r2 / (30 * a.volume)
    assert res.moduli["G"].uniform_strain == pytest.approx(expected_G, rel=1e-12)


def test_a_touching_fcc_crystal_is_its_own_effective_medium():
    # identical contacts of length 2R: the uniform-strain estimate with the Hertz-Mindlin
    # stiffness at the mean force is the EMT (here z = 12, phi = pi/(3 sqrt 2))
    R = 1e-3
    lat = gb.core.lattice.fcc_lattice(2, radius=R)
    law = contact_law("hertz-mindlin", young=70e9, poisson=0.2)
    p = 1e6
    emt = effective_medium(law, lat.coordination_number, lat.solid_fraction, R, p)
    assert lat.coordination_number == 12
    assert lat.solid_fraction == pytest.approx(math.pi / (3 * math.sqrt(2)), rel=1e-12)
    res = gb.analyze(lat, kn=emt["kn"], kt=emt["kt"])
    assert res.moduli["K"].uniform_strain == pytest.approx(emt["K"], rel=1e-12)
    assert res.moduli["G"].uniform_strain == pytest.approx(emt["G_no_slip"], rel=1e-12)
    # and a crystal is exact at the uniform strain: EMT is exact here
    assert res.moduli["G"].exact_strain == pytest.approx(emt["G_no_slip"], rel=1e-12)


def test_laws_applied_to_the_overlaps_of_a_file():
    path = "tests/data/prestress/hz3d_n64_p1e-03.npz"
    a = gb.Assembly.load(path)
    law = contact_law("hertz-mindlin", young=1.0, poisson=0.3)
    b, state = apply_law(a, law)
    assert state.n_open == 0 and b.fn is not None
    assert b.meta["contact_law"]["name"] == "hertz-mindlin"
    # kt / kn = 2 (1 - nu) / (2 - nu) (Mindlin over Hertz)
    assert np.allclose(b.kt / b.kn, 2 * 0.7 / 1.7, rtol=1e-14)
    with pytest.raises(ContactLawError, match="Hertz contacts"):
        effective_medium(contact_law("harmonic"), 6, 0.6, 1.0, 1e-3)


def test_wave_speeds():
    vp, vs = wave_speeds(3.0, 1.5, 2.0)
    assert vs == pytest.approx(math.sqrt(0.75)) and vp == pytest.approx(math.sqrt(2.5))
    assert wave_speeds(1.0, -0.1, 1.0)[1] is None


def overlapping_fcc(R=1e-3, squeeze=1e-4):
    """An FCC crystal of touching spheres of radius R, the radii grown by ``squeeze``:
    every contact overlaps by 2 R squeeze (forces equal by symmetry: balanced)."""
    lat = gb.core.lattice.fcc_lattice(2, radius=R)
    return gb.Assembly(
        box=lat.box, x=lat.x, r=lat.r * (1 + squeeze), contacts=lat.contacts, shift=lat.shift
    )


def test_cli_contact_law_gives_forces_moduli_and_the_effective_medium(tmp_path, capsys):
    import json

    from granbounds.cli import main

    path = tmp_path / "fcc.npz"
    overlapping_fcc().save(path)
    argv = ["analyze", str(path), "--contact-law", "hertz-mindlin", "--young", "70e9"]
    argv += ["--poisson", "0.2", "--density", "2500"]
    assert main(argv) == 0
    out = capsys.readouterr().out
    assert "kn, kt from contact law hertz-mindlin" in out
    assert "effective-medium theory (Walton/Digby" in out and "wave speeds" in out
    assert main([*argv, "--json", "-"]) == 0
    doc = json.loads(capsys.readouterr().out)
    m, ps = doc["diagnostics"]["effective_medium"], doc["diagnostics"]["prestress"]
    law = contact_law("hertz-mindlin", young=70e9, poisson=0.2)
    emt = effective_medium(law, m["z"], m["phi"], m["radius"], ps["pressure"])
    assert m["K"] == pytest.approx(emt["K"], rel=1e-12)
    # a crystal's uniform strain is exact: EMT differs from the exact moduli only by the
    # prestress (f/r against kn: 1e-4 here) and by r = 2R (1 - squeeze) against 2R
    assert m["exact_over_emt"]["K"] == pytest.approx(1.0, abs=1e-3)
    assert m["exact_over_emt"]["G"] == pytest.approx(1.0, abs=1e-3)
    rho = 2500 * doc["solid_fraction"]
    K_wave, G_wave = ps["K_wave"], ps["G_wave"]
    assert m["exact_speeds"]["Vs"] == pytest.approx(math.sqrt(G_wave / rho), rel=1e-12)
    assert m["exact_speeds"]["Vp"] == pytest.approx(
        math.sqrt((K_wave + 4 * G_wave / 3) / rho), rel=1e-12
    )


@pytest.mark.parametrize(
    "extra, message",
    [
        (["--young", "1e9"], "--young goes with --contact-law"),
        (["--contact-law", "hertz", "--young", "1e9"], "needs --young and --poisson"),
        (["--contact-law", "hertz", "--young", "1e9", "--poisson", "0.7"], "--poisson"),
        (["--contact-law", "harmonic", "--kn", "2"], "drop --kn"),
        (["--contact-law", "harmonic", "--young", "1"], "not harmonic"),
        (["--density", "2500"], "--density goes with a packing of Hertz spheres"),
    ],
)
def test_cli_contact_law_arguments_refused_in_one_line(tmp_path, capsys, extra, message):
    from granbounds.cli import main

    path = tmp_path / "fcc.npz"
    overlapping_fcc().save(path)
    assert main(["analyze", str(path), *extra]) != 0
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0]


def test_cli_a_law_of_spheres_refused_on_disks(tmp_path, capsys):
    from granbounds.cli import main

    path = tmp_path / "tri.npz"
    lat = gb.core.lattice.triangular_lattice(4, 4)
    # bonded disks with a small gap between them: no contact overlaps
    gb.Assembly(
        box=lat.box, x=lat.x, r=lat.r * (1 - 1e-3), contacts=lat.contacts, shift=lat.shift
    ).save(path)
    argv = ["analyze", str(path), "--contact-law", "hertz-mindlin", "--young", "1", "--poisson"]
    assert main([*argv, "0.2"]) != 0
    assert "law of spheres" in capsys.readouterr().err
    # a force law gives such a file no contact
    assert main(["analyze", str(path), "--contact-law", "harmonic"]) != 0
    assert "overlaps" in capsys.readouterr().err
