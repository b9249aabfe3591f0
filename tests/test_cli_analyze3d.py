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


def _voigt_block(out):
    """The 6x6 Voigt rows of the table, as numbers ('0' for round-off entries)."""
    lines = out.splitlines()
    start = next(i for i, s in enumerate(lines) if "Voigt notation" in s) + 2
    rows = [lines[start + k].split() for k in range(6)]
    assert [r[0] for r in rows] == ["11", "22", "33", "23", "13", "12"]
    return np.array([[float(v) for v in r[1:]] for r in rows])


def test_table_prints_the_voigt_stiffness_of_fcc(tmp_path, run_cli):
    from granbounds.core.lattice import fcc_lattice

    path = tmp_path / "fcc.npz"
    kn, kt, R = 1.0, 0.5, 0.5
    fcc_lattice(3, radius=R, kn=kn, kt=kt).save(path)
    code, out, err = run_cli("analyze", path, "-q")
    assert code == 0, err
    C = _voigt_block(out)
    # the closed forms of the FCC lattice (12 bonds of length 2R along <110>)
    s2 = np.sqrt(2.0)
    c11, c12, c44 = (kn + kt) / (s2 * R), (kn - kt) / (2 * s2 * R), (kn + kt) / (2 * s2 * R)
    want = np.zeros((6, 6))
    want[:3, :3] = c12
    want[np.arange(3), np.arange(3)] = c11
    want[np.arange(3, 6), np.arange(3, 6)] = c44
    np.testing.assert_allclose(C, want, rtol=1e-4, atol=0)  # 5 digits printed, zeros as 0
    # the isotropic fit is K = (C11 + 2 C12)/3, G = (C11 - C12 + 3 C44)/5, and the universal
    # index of a cubic crystal is (6/5)(sqrt(A) - 1/sqrt(A))^2, A = 2 C44/(C11 - C12)
    fit = next(s for s in out.splitlines() if "isotropic fit" in s)
    assert f"K {(c11 + 2 * c12) / 3:.6g}" in fit and f"G {(c11 - c12 + 3 * c44) / 5:.6g}" in fit
    zener = 2 * c44 / (c11 - c12)
    index = 1.2 * (np.sqrt(zener) - 1 / np.sqrt(zener)) ** 2
    assert f"A^U {index:.3g}" in fit
    code, out, err = run_cli("analyze", path, "--json", "-")
    doc = json.loads(out)
    np.testing.assert_allclose(doc["stiffness_voigt"], want, rtol=1e-12, atol=1e-12)


def test_kt_zero_3d_table_names_the_mechanism(tmp_path, run_cli):
    path = tmp_path / "a.npz"
    random_network_3d(27, 6.0, seed=1, kt=0.0).save(path)
    code, out, err = run_cli("analyze", path, "--json", tmp_path / "r.json")
    assert code == 0, err
    doc = json.loads((tmp_path / "r.json").read_text())
    # independently: symmetric strains of zero stiffness are the null space of S C S^T
    from granbounds.core.tensors import symmetric_basis

    S = symmetric_basis(3)
    w = np.linalg.eigvalsh(S @ np.asarray(doc["stiffness_tensor"]) @ S.T)
    n = int((w <= 1e-10 * w.max()).sum())
    assert n > 0 and doc["diagnostics"]["zero_stiffness_strains"] == n
    assert doc["moduli"]["K"]["exact_stress"] == 0.0
    line = next(s for s in out.splitlines() if "zero-stiffness" in s)
    assert f"the network has {n} zero-stiffness strain(s)" in line and "mechanism" in line
    # a rigid network has no such line
    random_network_3d(27, 6.0, seed=1, kt=0.5).save(path)
    code, out, err = run_cli("analyze", path)
    assert code == 0 and "zero-stiffness" not in out
