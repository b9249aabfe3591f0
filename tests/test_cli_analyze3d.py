"""``granbounds analyze`` on 3D files: the dimension comes from the file."""

import json

import numpy as np
import pytest

from granbounds.core.lattice import cubic_lattice, random_network_3d


def test_analyze_3d_table_and_json(tmp_path, run_cli):
    path = tmp_path / "a.npz"
    random_network_3d(343, 7.0, seed=2).save(path)
    code, out, err = run_cli("analyze", path, "--lambda", "0.3", "--json", tmp_path / "r.json")
    assert code == 0, err
    assert "dim 3 (no polygons)" in out and "G_simple_23" in out
    assert "holds" in out and "equilibrium residual" in out
    doc = json.loads((tmp_path / "r.json").read_text())
    assert np.asarray(doc["stiffness_tensor"]).shape == (9, 9)
    assert doc["kt"] == 0.3
    g = doc["moduli"]["G"]
    assert g["uniform_stress"] <= g["exact_stress"] <= g["exact_strain"] <= g["uniform_strain"]


def test_analyze_3d_gap_and_rotation(tmp_path, run_cli):
    path = tmp_path / "a.npz"
    cubic_lattice(3, kt=0.5).save(path)
    code, out, err = run_cli("analyze", path, "--gap", "1e-3", "--json", "-")
    assert code == 0, err
    doc = json.loads(out)
    # simple cubic, R = 1/2: C44 = kt/(4R) = 0.25 on every certified side
    m = doc["moduli"]["G_simple_12"]
    assert abs(m["certified_lower"] - 0.25) < 1e-12 and abs(m["certified_upper"] - 0.25) < 1e-12
    code, out, err = run_cli("analyze", path, "--k-omega", "2", "--json", "-")
    assert code == 0, err
    assert abs(json.loads(out)["moduli"]["K"]["exact_strain"] - 1 / 3) < 1e-12


def test_analyze_3d_bad_file_one_line(tmp_path, run_cli):
    a = cubic_lattice(3)
    arrays = a.to_arrays()
    arrays["shift"] = arrays["shift"][:, :2]
    np.savez(tmp_path / "bad.npz", **arrays)
    code, out, err = run_cli("analyze", tmp_path / "bad.npz")
    assert code != 0
    assert len(err.strip().splitlines()) == 1
    assert "'shift'" in err and "(81, 3)" in err and "Traceback" not in err


def test_rotation_sweep_3d_with_lower_bounds(tmp_path, run_cli):
    """``granbounds rotation`` on a 3D file: all six estimates, the chain, both limits."""
    from granbounds.analysis.moduli import analyze_3d

    a = random_network_3d(216, 7.0, seed=4)
    path = tmp_path / "a.npz"
    a.save(path)
    out = tmp_path / "fig"
    code, text, err = run_cli("rotation", path, "--out", out, "--points", "3", "--no-plot")
    assert code == 0, err
    doc = json.loads((out / "rotation.json").read_text())
    order = ("uniform_stress", "local_lower", "exact_stress", "exact_strain", "local_upper")
    order += ("uniform_strain",)
    for row in doc["table"]:
        for name in ("K", "G", "G_simple_13"):
            vals = [row[f"{name}_{e}"] for e in order]
            assert all(x <= y * (1 + 1e-10) for x, y in zip(vals[:-1], vals[1:], strict=True))
    plain = analyze_3d(a)
    assert doc["limits"]["non_rotating"]["G"] == pytest.approx(plain.moduli["G"].exact_strain)
    low = doc["limits"]["infinite_couple_stiffness_lower"]["K"]
    assert low["uniform_stress"] == pytest.approx(plain.moduli["K"].uniform_stress, rel=1e-10)
    assert "wrench" in doc["lower_bounds"]
    code, text, err = run_cli("analyze", path, "--k-omega", "0.5")
    assert code == 0, err
    assert "refused" not in text


def test_analyze_3d_gap_with_rotation(tmp_path, run_cli):
    from granbounds.analysis.rotation import analyze_rotating_3d

    a = random_network_3d(343, 7.0, seed=2)
    path = tmp_path / "a.npz"
    a.save(path)
    code, out, err = run_cli("analyze", path, "--k-omega", "0.05", "--gap", "1e-3")
    assert code == 0, err
    assert "certified_lower" in out and "certified gap (target 0.001, reached" in out
    code, out, err = run_cli("analyze", path, "--k-omega", "0.05", "--gap", "1e-3", "--json", "-")
    assert code == 0, err
    doc = json.loads(out)
    exact = analyze_rotating_3d(a, 0.05)
    for name in ("K", "G"):
        m = doc["moduli"][name]
        e = exact.moduli[name].exact_strain
        assert m["certified_lower"] <= e * (1 + 1e-12) and e <= m["certified_upper"] * (1 + 1e-12)
        assert m["gap"] <= 1e-3
    code, out, err = run_cli("analyze", path, "--k-omega", "0", "--gap", "1e-3")
    assert code != 0 and len(err.strip().splitlines()) == 1


def test_analyze_3d_gap_table(tmp_path, run_cli):
    path = tmp_path / "a.npz"
    random_network_3d(216, 7.0, seed=5).save(path)
    code, out, err = run_cli("analyze", path, "--gap", "1e-3")
    assert code == 0, err
    assert "certified gap (target 0.001, reached" in out
