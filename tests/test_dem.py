"""DEM (explicit dynamics, FIRE damping) against the exact solves."""

import json
from pathlib import Path

import numpy as np
import pytest
import scipy.linalg as la

import granbounds as gb
from granbounds.analysis.rotation import analyze_rotating
from granbounds.cli import main
from granbounds.errors import GranboundsError, SolverError
from granbounds.network.particles import RotatingParticles
from granbounds.planar.dem import critical_time_step, dem_moduli, run_dem


@pytest.fixture(scope="module")
def network():
    return gb.random_network(300, 4.5, seed=21, kt=0.5)


@pytest.fixture(scope="module")
def reference(network):
    return gb.analyze(network)


@pytest.mark.parametrize("name", ["K", "G_pure", "G_simple"])
def test_dem_without_rotation_matches_analyze(network, reference, name):
    res = run_dem(network, name)
    assert res.converged and res.unbalanced_force < 1e-4
    assert res.modulus == pytest.approx(reference.moduli[name].exact_strain, rel=1e-3)
    # the static state is the exact one: stress tensor of the unit loading as well
    e = {"K": [1, 0, 0, 1], "G_pure": [1, 0, 0, -1], "G_simple": [0, 1, 1, 0]}[name]
    sigma = reference.stiffness_tensor @ np.array(e, float)
    assert np.abs(res.stress.ravel() - sigma).max() < 2e-3 * np.abs(sigma).max()


@pytest.mark.parametrize("k_omega", [0.0, 0.05])
def test_dem_with_rotation_matches_exact(network, k_omega):
    exact = analyze_rotating(network, k_omega)
    out = dem_moduli(network, k_omega)
    for name in ("K", "G_pure", "G_simple", "G"):
        assert out["moduli"][name] == pytest.approx(exact.moduli[name].exact_strain, rel=1e-3)
    assert out["unbalanced_force"] < 1e-4
    # rotation really changes the answer here, so the agreement is not trivial
    assert exact.moduli["G"].exact_strain < 0.99 * gb.analyze(network).moduli["G"].exact_strain


@pytest.mark.parametrize("k_omega", [None, 0.0, 0.2])
def test_dem_on_mixed_regression_assembly(k_omega):
    """Rattler, detached cluster, dangling particles, tilted normals, per-contact stiffness."""
    mixed = gb.Assembly.load(Path(__file__).parent / "data" / "core_mixed.npz")
    if k_omega is None:
        exact = gb.analyze(mixed).moduli
    else:
        exact = analyze_rotating(mixed, k_omega).moduli
    out = dem_moduli(mixed, k_omega)
    for name in ("K", "G"):
        assert out["moduli"][name] == pytest.approx(exact[name].exact_strain, rel=1e-3)


def test_dem_square_lattice_closed_form():
    kn, kt = 1.0, 0.3
    sq = gb.square_lattice(6, 6, kn=kn, kt=kt)
    assert run_dem(sq, "K", k_omega=0.1).modulus == pytest.approx(kn / 2, rel=1e-3)
    assert run_dem(sq, "G_simple", k_omega=0.0).modulus == pytest.approx(kt / 2, rel=1e-3)
    # a true simple shear with free rotations: the common rotation relaxes half of it
    shear = run_dem(sq, [[0.0, 1.0], [0.0, 0.0]], k_omega=0.0)
    assert shear.modulus == pytest.approx(kt / 4, rel=1e-3)  # e:C:e/(2 e:e), C_1212 = kt/2
    assert run_dem(sq, [[0.0, 1.0], [0.0, 0.0]]).modulus == pytest.approx(kt / 2, rel=1e-3)
    # a rigid rotation of freely rotating touching disks: no force left, and the run stops
    spin = run_dem(sq, [[0.0, -1.0], [1.0, 0.0]], k_omega=0.0)
    assert abs(spin.modulus) < 1e-3 * kt
    assert np.allclose(spin.omega, 1.0, atol=1e-3)


def test_critical_time_step_bounds_the_highest_frequency(network):
    """Gershgorin: 2/omega_max(true) >= the step used; the step is not absurdly small."""
    pruned, _ = network.without_rattlers()
    net = RotatingParticles.from_assembly(pruned)
    for k_omega in (None, 0.5):
        K = net.operator(0.0 if k_omega is None else k_omega)
        m = np.pi * pruned.r**2
        mass = np.stack([m, m, 0.5 * m * pruned.r**2], axis=1).ravel()
        if k_omega is None:
            keep = np.arange(net.n_dofs) % 3 != 2
            K, mass = K[keep][:, keep], mass[keep]
        w2 = la.eigh(K.toarray(), np.diag(mass), eigvals_only=True).max()
        dt = critical_time_step(pruned, k_omega)
        true = 2.0 / np.sqrt(w2)
        assert dt <= true * (1 + 1e-12)
        assert dt > 0.2 * true


def test_dem_stops_with_solver_error_when_out_of_steps(network):
    with pytest.raises(SolverError, match="max_steps"):
        run_dem(network, "K", max_steps=10)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"loading": "shear"}, "unknown loading"),
        ({"loading": np.zeros((2, 2))}, "loading"),
        ({"loading": "K", "k_omega": -1.0}, "k_omega"),
        ({"loading": "K", "k_omega": np.inf}, "k_omega"),
        ({"loading": "K", "tol": 0.0}, "tol"),
    ],
)
def test_dem_bad_input(network, kwargs, match):
    with pytest.raises(GranboundsError, match=match):
        run_dem(network, **kwargs)


def test_cli_dem_json_contract(tmp_path, network, reference, capsys):
    path = tmp_path / "net.npz"
    network.save(path)
    assert main(["dem", str(path), "--json", "-", "--no-progress"]) == 0
    doc = json.loads(capsys.readouterr().out)
    for name in ("K", "G"):
        m = doc["moduli"][name]
        assert m["exact_strain"] == pytest.approx(reference.moduli[name].exact_strain, rel=1e-10)
        assert m["dem"] == pytest.approx(m["exact_strain"], rel=1e-3)
    assert doc["steps"] > 0 and doc["seconds"] > 0
    assert doc["unbalanced_force"] < 1e-4
    assert main(["dem", str(path), "--k-omega", "0.01", "--no-progress"]) == 0
    out = capsys.readouterr()
    assert "G_simple" in out.out and "steps" in out.out
    assert main(["dem", str(path), "--k-omega", "-2"]) == 1
    assert "--k-omega" in capsys.readouterr().err


def test_dem_at_the_mid_gap_point_matches_the_exact_solve_there(network):
    # the DEM's rotations act about the same shared point as the exact solve
    k_omega = 0.05
    exact = analyze_rotating(network, k_omega, contact_point="mid-gap").moduli
    other = analyze_rotating(network, k_omega, contact_point="radius-ratio").moduli
    out = dem_moduli(network, k_omega, tol=1e-5, contact_point="mid-gap")
    for name in ("K", "G"):
        assert out["moduli"][name] == pytest.approx(exact[name].exact_strain, rel=1e-4)
    # across this network's gaps the two points give moduli further apart than that
    assert abs(out["moduli"]["G"] / other["G"].exact_strain - 1) > 5e-4


def test_dem_refuses_a_3d_assembly_up_front(tmp_path, capsys):
    spheres = gb.random_network_3d(27, 6.0, seed=1)
    with pytest.raises(GranboundsError, match=r"2D assemblies \(disks\) only"):
        dem_moduli(spheres)
    with pytest.raises(GranboundsError, match=r"2D assemblies \(disks\) only"):
        run_dem(spheres, "K")
    path = tmp_path / "spheres.npz"
    spheres.save(path)
    assert main(["dem", str(path), "-q"]) == 1
    out = capsys.readouterr()
    (line,) = out.err.strip().splitlines()  # one line, no traceback
    assert "is a 3D assembly" in line and "2D assemblies (disks) only" in line
    assert out.out == ""
    # the command's scope is in its help and in the list of commands
    with pytest.raises(SystemExit):
        main(["dem", "--help"])
    assert "2D assemblies (disks) only" in " ".join(capsys.readouterr().out.split())
    with pytest.raises(SystemExit):
        main(["--help"])
    assert "moduli of a 2D assembly (disks)" in " ".join(capsys.readouterr().out.split())
