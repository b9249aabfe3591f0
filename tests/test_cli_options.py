"""``granbounds analyze --gap`` and ``--k-omega``: wiring of the certified and rotating paths."""

import json

import numpy as np
import pytest

import granbounds as gb
from granbounds.cli import main


@pytest.fixture(scope="module")
def network_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("opt") / "net.npz"
    gb.random_network(400, 4.6, seed=3).save(path)
    return path


def run_json(capsys, *argv):
    code = main(["analyze", *map(str, argv), "--json", "-"])
    out = capsys.readouterr()
    assert code == 0, out.err
    return json.loads(out.out)


def test_gap_brackets_exact_and_meets_target(network_file, capsys):
    doc = run_json(capsys, network_file, "--gap", "1e-3")
    for name in ("K", "G_pure", "G_simple", "G"):
        m = doc["moduli"][name]
        # certified bounds of the strain-controlled modulus bracket the direct solve
        assert m["certified_lower"] <= m["exact_strain"] * (1 + 1e-12)
        assert m["exact_strain"] <= m["certified_upper"] * (1 + 1e-12)
        assert (m["certified_upper"] - m["certified_lower"]) / m["certified_upper"] < 1e-3
        # neighbourhood bounds are rigorous: outside the exact values, inside the paper's
        assert m["exact_strain"] <= m["local_upper_k2"] * (1 + 1e-12)
        assert m["local_lower_k2"] <= m["exact_stress"] * (1 + 1e-12)
        assert m["local_upper_k2"] <= m["local_upper"] * (1 + 1e-12)
    assert doc["certified"]["converged"] is True


def test_k_omega_infinite_matches_non_rotating_closely(network_file, capsys):
    fixed = run_json(capsys, network_file)
    rot = run_json(capsys, network_file, "--k-omega", "inf")
    assert rot["k_omega"] == np.inf
    for name in ("K", "G"):
        a, b = fixed["moduli"][name]["exact_strain"], rot["moduli"][name]["exact_strain"]
        # only the one global rotation is relaxed (docs/theory/rotation.rst): never stiffer,
        # and close on an almost isotropic sample
        assert b <= a * (1 + 1e-12)
        assert b > a * (1 - 3e-3)
        # with the shared contact point the common rotation is exactly a rigid rotation:
        # the relaxation is the Schur complement of the antisymmetric strain
        C = np.array(fixed["stiffness_tensor"])
        w = np.array([0.0, -1.0, 1.0, 0.0])
        relaxed = C - np.outer(C @ w, C @ w) / (w @ C @ w)
        parts = ("K",) if name == "K" else ("G_pure", "G_simple")
        expect = np.mean([gb.LOADINGS[m] @ relaxed @ gb.LOADINGS[m] / 4 for m in parts])
        assert b == pytest.approx(expect, rel=1e-10)
        # the polygon side: couples are free at k_omega = inf, psi drops out, and the lower
        # bounds are the non-rotating ones (symmetric stresses)
        for est in ("exact_stress", "local_lower", "uniform_stress"):
            expect = fixed["moduli"][name][est]
            assert rot["moduli"][name][est] == pytest.approx(expect, rel=1e-10)
    assert rot["refused"] == {}


def test_free_rotation_is_softer(network_file, capsys):
    fixed = run_json(capsys, network_file)
    free = run_json(capsys, network_file, "--k-omega", "0")
    assert free["moduli"]["G"]["exact_strain"] < fixed["moduli"]["G"]["exact_strain"]


@pytest.mark.parametrize(
    "argv, words",
    [
        (["--gap", "0"], "--gap"),
        (["--gap", "2"], "--gap"),
        (["--k-omega", "-1"], "--k-omega"),
        (["--k-omega", "0", "--gap", "1e-3"], "KW > 0"),
    ],
)
def test_bad_options_one_line(network_file, capsys, argv, words):
    code = main(["analyze", str(network_file), *argv])
    err = capsys.readouterr().err
    assert code != 0
    assert len(err.strip().splitlines()) == 1
    assert words in err


@pytest.mark.parametrize("k_omega", ["0.3", "inf"])
def test_rotating_table_names_the_rotating_networks(network_file, capsys, k_omega):
    code = main(["analyze", str(network_file), "--k-omega", k_omega])
    out = capsys.readouterr().out
    assert code == 0
    assert f"k_omega {float(k_omega):g} (k_omega/(kn R_avg^2) = " in out
    # one line a network, named as rotating, and the duality of the rotating networks is
    # C D = P_sym (the compliance inverts the stiffness on symmetric tensors only)
    assert out.count("rotating particle network:") == 1
    assert "\n  particle network:" not in out
    assert out.count("rotating polygon network:") == 1
    assert "duality |C D - P_sym|" in out and "|C D - I|" not in out


def test_plain_table_names_the_plain_networks(network_file, capsys):
    assert main(["analyze", str(network_file)]) == 0
    out = capsys.readouterr().out
    assert "\n  particle network:" in out and "rotating" not in out
    assert "duality |C D - I|" in out
