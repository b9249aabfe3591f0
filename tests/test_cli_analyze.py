"""``granbounds analyze``: the JSON contract, stiffness overrides and defaults, the table,
and every bad input turned into one line on standard error with a non-zero exit code."""

import json
import math

import numpy as np
import pytest
from conftest import (
    BAD_ARRAYS,
    BAD_TOPOLOGY,
    arrays_of,
    square_with_rattler_and_cluster,
    triangular_with_dangling,
    write_npz,
)

import granbounds as gb
from granbounds.analysis.moduli import ESTIMATES

MODULI = ("K", "G_pure", "G_simple", "G")
CONTRACT = (
    "n_particles",
    "n_contacts",
    "n_polygons",
    "coordination_number",
    "solid_fraction",
    "kn",
    "kt",
    "moduli",
    "stiffness_tensor",
    "compliance_tensor",
    "removed",
)


def strict_json(text):
    """Parse JSON, refusing NaN and Infinity (not JSON)."""

    def bad(name):
        raise ValueError(f"not JSON: {name}")

    return json.loads(text, parse_constant=bad)


def assert_one_line_error(code, out, err, *fragments):
    assert code != 0
    assert out == ""
    assert err.endswith("\n") and err.count("\n") == 1, err
    assert "Traceback" not in err
    assert err.startswith("granbounds analyze: error:")
    for frag in fragments:
        assert frag in err, (frag, err)


@pytest.fixture
def lattice_file(tmp_path):
    path = tmp_path / "square.npz"
    gb.square_lattice(4, 4, kn=2.0, kt=0.6).save(path)
    return path


# -- JSON contract
def test_json_to_stdout_has_the_contract(run_cli, lattice_file):
    code, out, err = run_cli("analyze", lattice_file, "--json", "-")
    assert code == 0, err
    doc = strict_json(out)  # nothing but JSON on stdout
    for key in CONTRACT:
        assert key in doc, key
    assert doc["n_particles"] == 16 and doc["n_contacts"] == 32 and doc["n_polygons"] == 16
    assert doc["coordination_number"] == 4.0
    assert math.isclose(doc["solid_fraction"], math.pi / 4, rel_tol=1e-12)
    assert doc["kn"] == 2.0 and doc["kt"] == 0.6
    assert set(doc["moduli"]) == set(MODULI)
    for name in MODULI:
        assert set(doc["moduli"][name]) == set(ESTIMATES)
    # square lattice closed form: K = kn/2, G_pure = kn/2, G_simple = kt/2
    expected = {"K": 1.0, "G_pure": 1.0, "G_simple": 0.3, "G": 0.65}
    for name, value in expected.items():
        for est in ESTIMATES:
            assert math.isclose(doc["moduli"][name][est], value, rel_tol=1e-12), (name, est)
    C = np.array(doc["stiffness_tensor"])
    D = np.array(doc["compliance_tensor"])
    assert C.shape == (4, 4) and D.shape == (4, 4)
    np.testing.assert_allclose(C @ D, np.eye(4), atol=1e-10)
    assert doc["removed"]["rattlers"]["count"] == 0
    assert doc["removed"]["clusters"]["count"] == 0


def test_json_to_file_and_table_to_stdout(run_cli, lattice_file, tmp_path):
    target = tmp_path / "out.json"
    code, out, err = run_cli("analyze", lattice_file, "--json", target)
    assert code == 0, err
    doc = strict_json(target.read_text())
    assert doc["n_particles"] == 16
    assert "uniform_strain" in out and not out.lstrip().startswith("{")


def test_table_mentions_every_estimate(run_cli, lattice_file):
    code, out, err = run_cli("analyze", lattice_file)
    assert code == 0, err
    assert err == ""
    for est in ESTIMATES:
        assert est in out, est
    for name in MODULI:
        assert name in out
    assert "holds" in out
    # the closed-form values appear in the table
    assert "1.000000" in out and "0.300000" in out and "0.650000" in out


def test_lambda_overrides_file(run_cli, lattice_file):
    code, out, err = run_cli("analyze", lattice_file, "--lambda", "0.2", "--json", "-")
    assert code == 0, err
    doc = strict_json(out)
    assert doc["kn"] == 2.0 and math.isclose(doc["kt"], 0.4)
    assert math.isclose(doc["moduli"]["G_simple"]["exact_strain"], 0.2, rel_tol=1e-12)


def test_kt_overrides_file(run_cli, lattice_file):
    code, out, err = run_cli("analyze", lattice_file, "--kt", "1.4", "--json", "-")
    assert code == 0, err
    doc = strict_json(out)
    assert doc["kn"] == 2.0 and doc["kt"] == 1.4
    assert math.isclose(doc["moduli"]["G_simple"]["uniform_stress"], 0.7, rel_tol=1e-12)


def test_kn_override(run_cli, lattice_file):
    code, out, err = run_cli("analyze", lattice_file, "--kn", "5", "--kt", "1", "--json", "-")
    assert code == 0, err
    doc = strict_json(out)
    assert doc["kn"] == 5.0 and doc["kt"] == 1.0
    assert math.isclose(doc["moduli"]["K"]["exact_stress"], 2.5, rel_tol=1e-12)


def test_defaults_without_stiffness_in_file(run_cli, tmp_path):
    # kn = 1 and lambda = 0.5 when the file has neither
    path = write_npz(
        tmp_path / "plain.npz",
        arrays_of(gb.square_lattice(4, 4, kn=7.0, kt=3.0), kn=None, kt=None, meta=None),
    )
    code, out, err = run_cli("analyze", path, "--json", "-")
    assert code == 0, err
    doc = strict_json(out)
    assert doc["kn"] == 1.0 and doc["kt"] == 0.5
    assert math.isclose(doc["moduli"]["G_simple"]["exact_strain"], 0.25, rel_tol=1e-12)
    # lambda = 0.5 follows a given kn
    code, out, err = run_cli("analyze", path, "--kn", "4", "--json", "-")
    assert code == 0, err
    doc = strict_json(out)
    assert doc["kn"] == 4.0 and doc["kt"] == 2.0


def test_removed_in_json(run_cli, tmp_path):
    path = tmp_path / "extra.npz"
    square_with_rattler_and_cluster().save(path)
    code, out, err = run_cli("analyze", path, "--json", "-")
    assert code == 0, err
    doc = strict_json(out)
    assert doc["n_particles"] == 16 and doc["n_contacts"] == 32
    removed = doc["removed"]
    assert removed["rattlers"]["count"] == 1 and removed["rattlers"]["particles"] == [16]
    assert removed["clusters"]["count"] == 1
    assert removed["clusters"]["particles"] == [17, 18]
    assert removed["clusters"]["contacts"] == [32]
    code, out, err = run_cli("analyze", path)
    assert code == 0 and "removed" in out and "rattler" in out


def test_degree_one_particle_kept(run_cli, tmp_path):
    path = tmp_path / "dangling.npz"
    triangular_with_dangling().save(path)
    code, out, err = run_cli("analyze", path, "--json", "-")
    assert code == 0, err
    doc = strict_json(out)
    assert doc["n_particles"] == 17 and doc["removed"]["rattlers"]["count"] == 0


def test_kt_zero_refuses_lower_bounds_in_json_and_table(run_cli, tmp_path):
    path = tmp_path / "tri.npz"
    gb.triangular_lattice(4, 2).save(path)
    code, out, err = run_cli("analyze", path, "--kt", "0", "--json", "-")
    assert code == 0, err
    doc = strict_json(out)
    assert doc["kt"] == 0.0
    for name in MODULI:
        assert doc["moduli"][name]["uniform_stress"] is None
        assert doc["moduli"][name]["local_lower"] is None
        assert doc["moduli"][name]["exact_strain"] > 0
    assert doc["compliance_tensor"] is None
    code, out, err = run_cli("analyze", path, "--kt", "0")
    assert code == 0, err
    assert "refused" in out
    for est in ESTIMATES:
        assert est in out


# -- bad input
@pytest.mark.parametrize(
    "case", BAD_ARRAYS + BAD_TOPOLOGY, ids=[c[0] for c in BAD_ARRAYS + BAD_TOPOLOGY]
)
def test_bad_file_is_one_line(run_cli, tmp_path, case):
    name, build, _, fragments = case
    path = write_npz(tmp_path / f"{name}.npz", build())
    code, out, err = run_cli("analyze", path)
    assert_one_line_error(code, out, err, *fragments)
    code, out, err = run_cli("analyze", path, "--json", "-")
    assert_one_line_error(code, out, err, *fragments)


def test_not_a_zip_is_one_line(run_cli, tmp_path):
    path = tmp_path / "text.npz"
    path.write_text("hello\n")
    assert_one_line_error(*run_cli("analyze", path), str(path), "not a readable .npz")


def test_missing_file_is_one_line(run_cli, tmp_path):
    path = tmp_path / "none.npz"
    assert_one_line_error(*run_cli("analyze", path), str(path), "no such file")


def test_directory_is_one_line(run_cli, tmp_path):
    assert_one_line_error(*run_cli("analyze", tmp_path), "directory")


def test_npy_file_is_one_line(run_cli, tmp_path):
    path = tmp_path / "one.npy"
    np.save(path, np.zeros(3))
    assert_one_line_error(*run_cli("analyze", path), str(path))


@pytest.mark.parametrize(
    "argv, fragments",
    [
        (["--kt", "-1"], ["--kt", ">= 0", "-1"]),
        (["--lambda", "-0.5"], ["--lambda", ">= 0", "-0.5"]),
        (["--kn", "0"], ["--kn", "> 0"]),
        (["--kn", "-2"], ["--kn", "> 0"]),
        (["--kt", "nan"], ["--kt", "number"]),
        (["--kn", "inf"], ["'kn'", "non-finite"]),
        (["--lambda", "inf"], ["'kt'", "non-finite"]),
    ],
)
def test_bad_stiffness_option_is_one_line(run_cli, lattice_file, argv, fragments):
    assert_one_line_error(*run_cli("analyze", lattice_file, *argv), *fragments)


def test_kt_zero_floppy_square_lattice_is_one_line(run_cli, lattice_file):
    # 4 x 4 square lattice with kt = 0: 4 + 4 - 2 floppy modes (rows and columns slide)
    assert_one_line_error(
        *run_cli("analyze", lattice_file, "--kt", "0"), "6 zero-energy", "floppy"
    )


def test_kt_zero_degree_one_is_one_line(run_cli, tmp_path):
    path = tmp_path / "dangling.npz"
    triangular_with_dangling().save(path)
    assert_one_line_error(*run_cli("analyze", path, "--lambda", "0"), "1 zero-energy")


def test_json_into_missing_directory_is_one_line(run_cli, lattice_file, tmp_path):
    target = tmp_path / "no" / "such" / "dir" / "out.json"
    assert_one_line_error(*run_cli("analyze", lattice_file, "--json", target))
    assert not target.exists()


def test_main_without_command_is_usage_error(run_cli):
    code, out, err = run_cli()
    assert code != 0 and "Traceback" not in err


def _missing_back_end():
    from granbounds.network.solve import METHODS, available_methods

    missing = [m for m in METHODS if m != "auto" and m not in available_methods()]
    return missing[0] if missing else None


@pytest.mark.skipif(_missing_back_end() is None, reason="every solver back end is installed")
def test_missing_solver_back_end_is_one_line(run_cli, lattice_file):
    method = _missing_back_end()
    assert_one_line_error(*run_cli("analyze", lattice_file, "--solver", method), method)


@pytest.mark.parametrize("method", ["superlu", "amg", "cholespy"])
def test_solver_option(run_cli, lattice_file, method):
    code, out, err = run_cli("analyze", lattice_file, "--solver", method, "--json", "-")
    assert code == 0, err
    doc = strict_json(out)
    assert math.isclose(doc["moduli"]["K"]["exact_strain"], 1.0, rel_tol=1e-9)


def test_long_crossing_cluster_is_one_line(run_cli, tmp_path):
    from conftest import crossing_k4_arrays

    path = write_npz(tmp_path / "k4.npz", crossing_k4_arrays(side=3.0, box=6.0))
    assert_one_line_error(*run_cli("analyze", path))


def test_no_contacts_is_one_line(run_cli, tmp_path):
    from conftest import empty_arrays

    path = write_npz(tmp_path / "empty.npz", empty_arrays(3))
    assert_one_line_error(*run_cli("analyze", path), "no contacts")


def test_no_particles_is_one_line(run_cli, tmp_path):
    from conftest import empty_arrays

    path = write_npz(tmp_path / "none.npz", empty_arrays(0))
    assert_one_line_error(*run_cli("analyze", path))


def test_stored_mixed_assembly_through_the_cli(run_cli):
    from conftest import CORE_MIXED

    code, out, err = run_cli("analyze", CORE_MIXED, "--json", "-")
    assert code == 0, err
    doc = strict_json(out)
    assert doc["n_particles"] == 92 and doc["n_contacts"] == 209
    assert doc["removed"]["rattlers"]["particles"] == [92]
    assert doc["removed"]["clusters"]["particles"] == [93, 94]
    # per-contact stiffness is summarised
    assert (
        set(doc["kn"]) == {"min", "mean", "max"}
        and 0.5 <= doc["kn"]["min"] <= doc["kn"]["max"] <= 2
    )
    an = gb.analyze(gb.Assembly.load(CORE_MIXED))
    for name in MODULI:
        for est in ESTIMATES:
            value = getattr(an.moduli[name], est)
            assert math.isclose(doc["moduli"][name][est], value, rel_tol=1e-12)
    code, out, err = run_cli("analyze", CORE_MIXED)
    assert code == 0 and "removed: 1 rattler(s), 2 particle(s) in 1 detached cluster(s)" in out
