"""Client files as YADE and LAMMPS users have them, read by every command.

Every command that takes an assembly reads every format; client stiffnesses are kept and
their origin reported; z is warned about (2D) or kept (3D); outputs never overwrite inputs;
two-file outputs change together.
"""

from __future__ import annotations

import dataclasses
import json
import os
import re
import shutil
from pathlib import Path

import numpy as np
import pytest

from granbounds import Assembly, AssemblyFileError, analyze, random_network, square_lattice
from granbounds.cli import main
from granbounds.errors import AssemblyWarning
from granbounds.exchange import read_any, read_assembly, write_assembly
from granbounds.exchange._common import supports_3d

DATA = Path(__file__).parent / "data" / "exchange"


def lattice_files(tmp_path):
    """The hand-written 3x3 lattice of tests/data/exchange in every readable format.

    Returns {extension: [argv of the file and its options]}; the files are copies in
    tmp_path (companions named as the readers expect them by default).
    """
    for f in DATA.iterdir():
        shutil.copy(f, tmp_path / f.name)
    shutil.copy(DATA / "lattice_yade_interactions.txt", tmp_path / "lattice_yade_contacts.txt")
    shutil.copy(DATA / "lattice_pairs.dump", tmp_path / "lattice_contacts.dump")
    a = read_assembly(DATA / "lattice_hybrid.data")
    a.save(tmp_path / "lattice.npz")
    return {
        "npz": [str(tmp_path / "lattice.npz")],
        "data": [str(tmp_path / "lattice_hybrid.data")],
        "dump": [str(tmp_path / "lattice.dump")],
        "txt": [str(tmp_path / "lattice_yade.txt")],
        "csv": [str(tmp_path / "lattice.csv"), "--contacts", str(tmp_path / "lattice_pairs.csv")],
    }


@pytest.fixture
def files(tmp_path):
    out = lattice_files(tmp_path)
    # the CSV contacts with shifts but no stiffness columns, so that every file means kn = 1
    lines = (DATA / "lattice_contacts.csv").read_text().splitlines()
    rows = [",".join(line.split(",")[:4]) for line in lines[1:]]
    (tmp_path / "lattice_pairs.csv").write_text("\n".join(rows) + "\n")
    return out


def run(capsys, *argv):
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def one_line_error(code, err, command):
    assert code != 0
    assert err.count("\n") == 1 and err.startswith(f"granbounds {command}: error:"), err
    assert "usage:" not in err and "Traceback" not in err
    assert "pickle" not in err
    return err


# -- 1. every command reads every format ----------------------------------------------------------


@pytest.mark.parametrize("ext", ["npz", "data", "dump", "txt", "csv"])
def test_analyze_reads_every_format(files, capsys, ext):
    # the square lattice (spacing 1, kn = 1, kt = 0.5): uniform strain is exact on a Bravais
    # lattice, K = kn / 2 (two unit bonds per unit cell; see test_moduli) whatever the file
    code, out, err = run(capsys, "analyze", *files[ext], "--json", "-")
    assert code == 0, err
    doc = json.loads(out)
    assert doc["n_particles"] == 9 and doc["n_contacts"] == 18
    expected = analyze(square_lattice(3, 3)).moduli["K"].exact_strain
    assert doc["moduli"]["K"]["exact_strain"] == pytest.approx(expected, rel=1e-12)
    assert doc["moduli"]["K"]["exact_strain"] == pytest.approx(0.5, rel=1e-12)
    assert (
        doc["diagnostics"]["input"]["format"]
        == {
            "npz": "npz",
            "data": "lammps",
            "dump": "dump",
            "txt": "yade",
            "csv": "csv",
        }[ext]
    )


@pytest.mark.parametrize("ext", ["data", "txt", "csv"])
def test_rotation_and_dem_read_every_format(files, capsys, tmp_path, ext):
    code, out, err = run(
        capsys,
        "rotation",
        *files[ext],
        "--out",
        tmp_path / f"rot_{ext}",
        "--points",
        "2",
        "--no-plot",
    )
    assert code == 0, err
    doc = json.loads((tmp_path / f"rot_{ext}" / "rotation.json").read_text())
    assert doc["n_particles"] == 9
    code, out, err = run(capsys, "dem", *files[ext], "--json", "-", "--quiet")
    assert code == 0, err
    doc = json.loads(out)
    assert doc["moduli"]["K"]["exact_strain"] == pytest.approx(0.5, rel=1e-12)


def test_text_file_named_npz_never_mentions_pickle(tmp_path, capsys):
    (tmp_path / "pack.npz").write_text("0.5 0.5 0 0.5\n")
    err = one_line_error(*run(capsys, "analyze", tmp_path / "pack.npz")[::2], "analyze")
    assert "not a readable .npz file" in err
    # a YADE file reaches the YADE reader, which asks for the cell, not for pickles
    (tmp_path / "pack.txt").write_text("0.5 0.5 0 0.5\n")
    (tmp_path / "pack_contacts.txt").write_text("")
    err = one_line_error(*run(capsys, "analyze", tmp_path / "pack.txt")[::2], "analyze")
    assert "cell is unknown" in err and "--box" in err


# -- 2. client data kept ----------------------------------------------------------------------


def test_yade_interaction_kn_ks_columns(tmp_path, capsys):
    shutil.copy(DATA / "lattice_yade.txt", tmp_path / "y.txt")
    body = (DATA / "lattice_yade_interactions.txt").read_text().splitlines()[1:]
    # rows and columns of the lattice get different stiffnesses
    rows = [
        f"{line.split()[0]} {line.split()[1]} {2e8 if k < 9 else 3e8} {5e7}"
        for k, line in enumerate(body)
    ]
    (tmp_path / "y_contacts.txt").write_text("# id1 id2 kn ks\n" + "\n".join(rows) + "\n")
    loaded = read_any(tmp_path / "y.txt")
    kn, kt = loaded.assembly.contact_stiffness()
    np.testing.assert_array_equal(kn, [2e8] * 9 + [3e8] * 9)
    np.testing.assert_array_equal(kt, 5e7)
    assert "column 'kn'" in loaded.stiffness_from["kn"]
    assert "column 'ks'" in loaded.stiffness_from["kt"]
    # the moduli are those of the lattice built with the same stiffnesses (second route)
    lat = square_lattice(3, 3)
    same = Assembly(
        box=lat.box,
        x=loaded.assembly.x,
        r=loaded.assembly.r,
        contacts=loaded.assembly.contacts,
        shift=loaded.assembly.shift,
        kn=kn,
        kt=kt,
    )
    code, out, err = run(capsys, "analyze", tmp_path / "y.txt", "--json", "-")
    assert code == 0, err
    doc = json.loads(out)
    want = analyze(same).moduli["K"].exact_strain
    assert doc["moduli"]["K"]["exact_strain"] == pytest.approx(want, rel=1e-12)
    # uniform strain E = I is exact here: K = (kn_rows + kn_columns) / 4 per unit cell
    assert want == pytest.approx((2e8 + 3e8) / 4, rel=1e-12)
    src = doc["diagnostics"]["input"]["stiffness_from"]
    assert "column 'kn'" in src["kn"] and "column 'ks'" in src["kt"]
    code, out, err = run(capsys, "analyze", tmp_path / "y.txt", "--kn", "1")
    assert code == 0
    assert "kn from --kn; kt from file" in out


def _with_bond_coeffs(tmp_path, section, types=None):
    text = (DATA / "lattice_hybrid.data").read_text()
    if types is not None:
        lines = text.splitlines()
        start = lines.index("Bonds") + 2
        for k in range(18):
            f = lines[start + k].split()
            f[1] = str(types[k])
            lines[start + k] = " ".join(f)
        text = "\n".join(lines) + "\n"
        text = text.replace("1 bond types", f"{max(types)} bond types")
    text = text.replace("\nAtoms # hybrid sphere bond", section + "\nAtoms # hybrid sphere bond")
    path = tmp_path / "b.data"
    path.write_text(text)
    return path


def test_lammps_harmonic_bond_coeffs_give_kn_2k(tmp_path, capsys):
    # E = K (r - r0)^2 (LAMMPS bond_style harmonic, the 1/2 inside K): force 2 K dr
    path = _with_bond_coeffs(
        tmp_path, "\nBond Coeffs # harmonic\n\n1 1.5 1.0\n2 4.0 1.0\n", types=[1] * 9 + [2] * 9
    )
    loaded = read_any(path)
    kn, kt = loaded.assembly.contact_stiffness()
    np.testing.assert_array_equal(kn, [3.0] * 9 + [8.0] * 9)
    np.testing.assert_array_equal(kt, 0.5 * kn)  # no kt in the file: lambda = 0.5
    assert "harmonic: kn = 2K" in loaded.stiffness_from["kn"]
    assert not loaded.has_kt
    code, out, err = run(capsys, "analyze", path)
    assert code == 0, err
    assert "kn from file (Bond Coeffs, harmonic: kn = 2K); kt from default" in out
    # --lambda applies to the file's kn
    code, out, err = run(capsys, "analyze", path, "--lambda", "0.1", "--json", "-")
    doc = json.loads(out)
    assert doc["kt"]["mean"] == pytest.approx(0.1 * np.mean(kn))
    assert doc["diagnostics"]["input"]["stiffness_from"]["kt"].startswith("--lambda 0.1")


def test_lammps_bpm_bond_coeffs(tmp_path):
    # bpm/spring: F = k (r - r0), coefficients k epsilon_c gamma -> kn = k
    path = _with_bond_coeffs(tmp_path, "\nBond Coeffs # bpm/spring\n\n1 7.0 0.1 0.0\n")
    a = read_any(path).assembly
    assert float(a.kn) == 7.0 and float(a.kt) == 3.5
    # bpm/rotational: k_r k_s k_t k_b ... -> kn = k_r, kt = k_s
    path = _with_bond_coeffs(
        tmp_path,
        "\nBond Coeffs # bpm/rotational\n\n1 9.0 2.0 1.0 1.0 1 1 1 1 0 0 0 0\n",
    )
    loaded = read_any(path)
    assert float(loaded.assembly.kn) == 9.0 and float(loaded.assembly.kt) == 2.0
    assert loaded.has_kn and loaded.has_kt
    # hybrid: the sub-style on every line
    path = _with_bond_coeffs(
        tmp_path,
        "\nBond Coeffs # hybrid\n\n1 harmonic 1.0 1.0\n2 bpm/spring 5.0 0.1 0\n",
        types=[1] * 9 + [2] * 9,
    )
    kn, _ = read_any(path).assembly.contact_stiffness()
    np.testing.assert_array_equal(kn, [2.0] * 9 + [5.0] * 9)


def test_lammps_bond_coeffs_errors_and_unknown_styles(tmp_path):
    path = _with_bond_coeffs(tmp_path, "\nBond Coeffs # harmonic\n\n2 1.5 1.0\n")
    with pytest.raises(AssemblyFileError, match=r"b.data: line \d+: bond type 1 has no line"):
        read_any(path)
    path = _with_bond_coeffs(tmp_path, "\nBond Coeffs # harmonic\n\n1 -1.5 1.0\n")
    with pytest.raises(AssemblyFileError, match="kn must be > 0"):
        read_any(path)
    path = _with_bond_coeffs(tmp_path, "\nBond Coeffs # fene\n\n1 30 1.5 1 1\n")
    loaded = read_any(path)
    assert not loaded.has_kn and "bond style 'fene' is not read" in loaded.warnings[0]
    path = _with_bond_coeffs(tmp_path, "\nBond Coeffs\n\n1 1.5 1.0\n")
    loaded = read_any(path)
    assert not loaded.has_kn and "without a style comment" in loaded.warnings[0]


def test_yade_z_varies_warns_for_2d(tmp_path, capsys):
    text = (DATA / "lattice_yade.txt").read_text().replace("2.5 2.5 0.1 0.5", "2.5 2.5 0.5 0.5")
    (tmp_path / "z.txt").write_text(text)
    shutil.copy(DATA / "lattice_yade_interactions.txt", tmp_path / "z_contacts.txt")
    with pytest.warns(AssemblyWarning, match="z varies over 0.4"):
        read_assembly(tmp_path / "z.txt")
    code, out, err = run(capsys, "convert", tmp_path / "z.txt", tmp_path / "z.npz")
    assert code == 0
    assert err.startswith("granbounds convert: warning: ") and "z varies" in err
    assert err.count("\n") == 1
    # a flat layer (every z the same, as in the lattice file) is no news
    with __import__("warnings").catch_warnings():
        __import__("warnings").simplefilter("error", AssemblyWarning)
        read_assembly(DATA / "lattice_yade.txt", contacts=DATA / "lattice_yade_interactions.txt")


def test_box_of_three_lengths_is_never_the_usage_text(tmp_path, capsys):
    shutil.copy(DATA / "lattice_yade.txt", tmp_path / "y.txt")
    shutil.copy(DATA / "lattice_yade_interactions.txt", tmp_path / "y_contacts.txt")
    # O.cell.size of a monolayer: LX LY used, LZ ignored with one warning line
    code, out, err = run(capsys, "analyze", tmp_path / "y.txt", "--box", "3", "3", "20")
    assert code == 0
    assert err.count("\n") == 1 and "ignores LZ = 20" in err
    for bad, words in [
        (["3", "3", "x"], "got 'x'"),
        (["3"], "got 1"),
        (["3", "3", "3", "3", "3"], "got 5"),
        (["3", "3", "3", "3"], "det"),  # a cell matrix, degenerate
        (["3", "-1"], "lengths > 0"),
    ]:
        err = one_line_error(
            *run(capsys, "analyze", tmp_path / "y.txt", "--box", *bad)[::2], "analyze"
        )
        assert words in err


def test_lammps_hybrid_without_sub_styles_is_inferred_or_given(tmp_path, capsys):
    text = (DATA / "lattice_hybrid.data").read_text()
    bare = text.replace("Atoms # hybrid sphere bond", "Atoms # hybrid")
    (tmp_path / "h.data").write_text(bare)
    code, out, err = run(capsys, "analyze", tmp_path / "h.data")
    assert code == 0, err
    assert "line 17: 'Atoms # hybrid' names no sub-styles" in err
    assert "read as 'hybrid sphere bond'" in err
    code, out, err = run(
        capsys, "analyze", tmp_path / "h.data", "--atom-style", "hybrid sphere bond"
    )
    assert code == 0 and "names no sub-styles" not in err, err
    # the style named in a header comment is used
    commented = bare.replace("9 atoms", "9 atoms  # atom_style hybrid sphere bond", 1)
    (tmp_path / "c.data").write_text(commented)
    loaded = read_any(tmp_path / "c.data")
    assert loaded.assembly.n_particles == 9 and loaded.assembly.n_contacts == 18
    assert loaded.warnings == []
    err = one_line_error(
        *run(capsys, "analyze", tmp_path / "y.txt", "--atom-style", "sphere")[::2], "analyze"
    )


def test_yade_ids_of_a_scene_with_walls_hint_the_id_column(tmp_path, capsys):
    shutil.copy(DATA / "lattice_yade.txt", tmp_path / "w.txt")
    body = (DATA / "lattice_yade_interactions.txt").read_text().splitlines()[1:]
    # six walls are bodies 0..5: the spheres are bodies 6..14
    shifted = [f"{int(l.split()[0]) + 6} {int(l.split()[1]) + 6}" for l in body]
    (tmp_path / "w_contacts.txt").write_text("\n".join(shifted) + "\n")
    err = one_line_error(*run(capsys, "analyze", tmp_path / "w.txt")[::2], "analyze")
    assert "unknown body id 9" in err and "id_x_y_z_r" in err and "line 4" in err


def test_empty_local_dump_warns(tmp_path, capsys):
    text = (DATA / "lattice_pairs.dump").read_text()
    last = text[: text.index("ITEM: ENTRIES")].replace(
        "NUMBER OF ENTRIES\n18", "NUMBER OF ENTRIES\n0"
    )
    (tmp_path / "e.dump").write_text(last + "ITEM: ENTRIES c_1[1] c_1[2] c_2[1]\n")
    code, out, err = run(
        capsys,
        "convert",
        DATA / "lattice.dump",
        tmp_path / "e.npz",
        "--contacts",
        tmp_path / "e.dump",
    )
    assert code == 0
    assert "warning:" in err and "no entries: the assembly has 0 contacts" in err
    assert Assembly.load(tmp_path / "e.npz").n_contacts == 0


# -- 4. no output is an input -----------------------------------------------------------------


def test_outputs_that_are_inputs_are_refused_before_reading(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    square_lattice(3, 3).save("A.npz")
    before = Path("A.npz").read_bytes()
    err = one_line_error(*run(capsys, "analyze", "A.npz", "--json", "A.npz")[::2], "analyze")
    assert "A.npz" in err and "same file as the input" in err
    assert Path("A.npz").read_bytes() == before
    os.link("A.npz", "B.npz")  # the same file under another name
    one_line_error(*run(capsys, "analyze", "A.npz", "--json", "B.npz")[::2], "analyze")
    one_line_error(*run(capsys, "dem", "A.npz", "--json", "./A.npz")[::2], "dem")
    assert Path("A.npz").read_bytes() == before

    write_assembly(square_lattice(3, 3), "IN.csv")
    saved = {p: Path(p).read_bytes() for p in ("IN.csv", "IN_contacts.csv")}
    err = one_line_error(*run(capsys, "convert", "IN.csv", "IN_contacts.csv")[::2], "convert")
    assert "IN_contacts.csv" in err
    write_assembly(square_lattice(3, 3), "X.dump")
    Path("OUT_contacts.csv").write_bytes(Path("X_contacts.dump").read_bytes())
    saved["OUT_contacts.csv"] = Path("OUT_contacts.csv").read_bytes()
    err = one_line_error(
        *run(capsys, "convert", "X.dump", "OUT.csv", "--contacts", "OUT_contacts.csv")[::2],
        "convert",
    )
    assert "OUT_contacts.csv" in err
    assert not Path("OUT.csv").exists()
    for p, data in saved.items():
        assert Path(p).read_bytes() == data, p
    # rotation's outputs in the input's directory
    Path("rot").mkdir()
    write_assembly(square_lattice(3, 3), "rot/rotation.csv")
    one_line_error(*run(capsys, "rotation", "rot/rotation.csv", "--out", "rot")[::2], "rotation")


# -- 5. two-file outputs change together ---------------------------------------------------------


def _failing_replace(fail_from, fail_to=None):
    real = os.replace
    calls = {"n": 0}

    def replace(src, dst):
        calls["n"] += 1
        if calls["n"] >= fail_from and (fail_to is None or calls["n"] <= fail_to):
            raise OSError(28, "No space left on device")
        return real(src, dst)

    return replace


@pytest.mark.parametrize("ext", ["csv", "txt", "dump", "vtu"])
def test_failure_between_the_two_renames_leaves_the_old_pair(tmp_path, capsys, monkeypatch, ext):
    monkeypatch.chdir(tmp_path)
    old, new = square_lattice(3, 3), square_lattice(4, 4)
    written = write_assembly(old, f"p.{ext}")
    saved = {p: Path(p).read_bytes() for p in written}
    new.save("new.npz")
    with monkeypatch.context() as m:
        m.setattr(os, "replace", _failing_replace(2, 2))  # the second rename fails
        code, out, err = run(capsys, "convert", "new.npz", f"p.{ext}")
    assert code == 1 and "No space left on device" in err and err.count("\n") == 1
    for p, data in saved.items():
        assert Path(p).read_bytes() == data, p
    assert sorted(os.listdir()) == sorted(["new.npz", *written])  # no temporaries
    if ext != "vtu":
        assert read_assembly(f"p.{ext}").n_particles == 9


def test_mixed_pair_is_refused(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    write_assembly(square_lattice(3, 3), "p.csv")
    write_assembly(square_lattice(3, 3), "p.txt")
    square_lattice(4, 4).save("new.npz")
    # the second rename fails and so does the roll-back: the new contacts beside the old
    # particles, as after a full disk with no way back
    for out in ("p.csv", "p.txt"):
        with monkeypatch.context() as m:
            m.setattr(os, "replace", _failing_replace(2))
            assert run(capsys, "convert", "new.npz", out)[0] == 1
        err = one_line_error(*run(capsys, "convert", out, "x.npz")[::2], "convert")
        assert "belongs to another output" in err
        assert not Path("x.npz").exists()
    # a contacts file written for another number of particles
    write_assembly(square_lattice(3, 3), "q.csv")
    text = Path("q_contacts.csv").read_text().replace("# pair:", "# was:")
    Path("q_contacts.csv").write_text(text.replace("# particles: 9", "# particles: 16"))
    with pytest.raises(AssemblyFileError, match="written for 16 particles, but .* has 9"):
        read_assembly("q.csv")


def test_pair_ids_are_reproducible_and_distinct(tmp_path):
    write_assembly(square_lattice(3, 3), tmp_path / "a.csv")
    write_assembly(square_lattice(3, 3), tmp_path / "b.csv")
    write_assembly(square_lattice(4, 3), tmp_path / "c.csv")
    a, b, c = ((tmp_path / f"{k}.csv").read_text() for k in "abc")
    assert a == b and a != c
    pid = [t.split("# pair: ")[1].split()[0] for t in (a, c)]
    assert pid[0] != pid[1]
    assert f"# pair: {pid[0]}" in (tmp_path / "a_contacts.csv").read_text()


# -- real LAMMPS 22 Jul 2025 files (tests/data/exchange/make_lammps.py) ------------------------


def test_real_lammps_write_data_of_hybrid_sphere_bond(capsys):
    # write_data writes a bare 'Atoms # hybrid': the sub-styles are inferred, and said
    path = DATA / "lammps_lattice_hybrid.data"
    loaded = read_any(path)
    inferred, central = loaded.warnings  # z = 0 everywhere: nothing else to say
    assert "read as 'hybrid sphere bond'" in inferred and "harmonic" in central
    a = loaded.assembly
    assert a.n_particles == 9 and a.n_contacts == 18
    np.testing.assert_allclose(a.r[4], 0.6)
    np.testing.assert_array_equal(read_any(path, atom_style="hybrid sphere bond").assembly.r, a.r)
    # bond type 1 (K = 1.5) along x, type 2 (K = 4) along y: kn = 2 K
    kn, kt = a.contact_stiffness()
    along_x = np.abs(a.branch_vectors[:, 0]) > 0.5
    np.testing.assert_array_equal(kn[along_x], 3.0)
    np.testing.assert_array_equal(kn[~along_x], 8.0)
    np.testing.assert_array_equal(kt, 0.5 * kn)
    # uniform strain is exact on the square lattice: K = (kn_x + kn_y) / 4
    code, out, err = run(capsys, "analyze", path, "--json", "-")
    assert code == 0, err
    assert json.loads(out)["moduli"]["K"]["exact_strain"] == pytest.approx(11 / 4, rel=1e-12)


def test_real_lammps_dump_and_local_dump(capsys):
    a = read_assembly(DATA / "lammps_lattice.dump")  # contacts: lammps_lattice_contacts.dump
    b = read_assembly(DATA / "lammps_lattice_hybrid.data", atom_style="hybrid sphere bond")
    np.testing.assert_array_equal(a.x, b.x)
    np.testing.assert_array_equal(a.r, b.r)
    np.testing.assert_array_equal(a.contacts, b.contacts)
    np.testing.assert_array_equal(a.shift, b.shift)
    # a local dump of a system without bonds: read, with a warning
    with pytest.warns(AssemblyWarning, match="no entries: the assembly has 0 contacts"):
        c = read_assembly(DATA / "lammps_nobonds.dump")
    assert c.n_particles == 2 and c.n_contacts == 0


# -- 3D ----------------------------------------------------------------------------------------

needs_3d = pytest.mark.skipif(not supports_3d(), reason="3D assemblies not in this build")


def cubic_expected():
    """The 3x3x3 simple cubic lattice of make_lammps.py: spacing 1, r = 0.5, 81 axis bonds."""
    x = np.array(
        [[i + 0.5, j + 0.5, k + 0.5] for k in range(3) for j in range(3) for i in range(3)]
    )
    return np.array([3.0, 3.0, 3.0]), x


@needs_3d
def test_real_lammps_3d_files_give_a_3d_assembly():
    box, x = cubic_expected()
    a = read_assembly(DATA / "lammps_cubic.data", atom_style="hybrid sphere bond")
    b = read_assembly(DATA / "lammps_cubic.dump")
    for c in (a, b):
        np.testing.assert_array_equal(c.box, box)
        np.testing.assert_allclose(c.x, x, atol=1e-15)
        assert c.n_contacts == 81 and c.shift.shape == (81, 3)
        # every bond is one unit step along one axis (the nearest image), each particle six
        l = c.branch_vectors
        np.testing.assert_allclose(np.sort(np.abs(l), axis=1), [[0, 0, 1]] * 81, atol=1e-12)
        np.testing.assert_array_equal(c.degree, 6)
        # 27 bonds along each axis, 9 of them across the cell boundary
        for k in range(3):
            assert int((np.abs(l[:, k]) > 0.5).sum()) == 27
            assert int((c.shift[:, k] != 0).sum()) == 9
    np.testing.assert_array_equal(a.contacts, b.contacts)
    np.testing.assert_array_equal(a.shift, b.shift)


@needs_3d
@pytest.mark.parametrize("ext", ["npz", "data", "lmp", "dump", "txt", "csv"])
def test_3d_round_trip(tmp_path, ext):
    a = read_assembly(DATA / "lammps_cubic.data", atom_style="hybrid sphere bond")
    rng = np.random.default_rng(1)
    # displaced a little (bonds stay the nearest images) and stored some cells away
    x = a.x + 0.05 * rng.standard_normal(a.x.shape)
    a = Assembly(
        box=a.box,
        x=x,
        r=a.r * (1 + 0.1 * rng.random(27)),
        contacts=a.contacts,
        shift=a.shift,
        kn=2.0,
        kt=0.25,
    )
    write_assembly(a, tmp_path / f"a.{ext}")
    b = read_assembly(tmp_path / f"a.{ext}")
    for k in ("box", "x", "r", "contacts", "shift"):
        np.testing.assert_array_equal(getattr(b, k), getattr(a, k), err_msg=k)
    if ext in ("npz", "csv", "txt"):
        assert float(b.kn) == 2.0 and float(b.kt) == 0.25


@needs_3d
def test_yade_3d_with_cell_size_and_vtu(tmp_path, capsys):
    box, x = cubic_expected()
    rows = "\n".join(f"{u} {v} {w} 0.5" for u, v, w in x)
    (tmp_path / "s.txt").write_text(f"#format x_y_z_r\n{rows}\n")
    a = read_assembly(DATA / "lammps_cubic.data", atom_style="hybrid sphere bond")
    pairs = "\n".join(f"{p} {q}" for p, q in a.contacts)
    (tmp_path / "s_contacts.txt").write_text(pairs + "\n")
    # three layers of spheres: clearly 3D, but '# box' is missing; O.cell.size completes it
    err = one_line_error(
        *run(capsys, "convert", tmp_path / "s.txt", tmp_path / "s.npz")[::2], "convert"
    )
    assert "LX LY LZ" in err
    code, out, err = run(
        capsys, "convert", tmp_path / "s.txt", tmp_path / "s.vtu", "--box", "3", "3", "3"
    )
    assert code == 0, err
    import meshio

    m = meshio.read(tmp_path / "s.vtu")
    np.testing.assert_allclose(m.points, x)
    c = meshio.read(tmp_path / "s_contacts.vtu")
    line = c.cells[0].data
    np.testing.assert_allclose(c.points[line[:, 1]] - c.points[line[:, 0]], a.branch_vectors)
    assert not (tmp_path / "s_polygons.vtu").exists()  # no polygons in 3D
    # --dim 2 of the same file: the x-y projection, with a warning
    with pytest.warns(AssemblyWarning) as caught:
        with pytest.raises(AssemblyFileError):  # the projected bonds along z have length 0
            read_assembly(tmp_path / "s.txt", box=(3, 3, 3), dim=2)
    messages = [str(w.message) for w in caught]
    assert any("ignores LZ = 3 (--dim 2)" in m for m in messages)
    assert any("z varies over 2" in m for m in messages)


def test_clearly_3d_file_without_the_z_length_says_how(tmp_path, capsys):
    box, x = cubic_expected()
    rows = "\n".join(f"{u} {v} {w} 0.5" for u, v, w in x)
    (tmp_path / "s.txt").write_text(f"#format x_y_z_r\n# box: 3 3\n{rows}\n")
    (tmp_path / "s_contacts.txt").write_text("0 1\n")
    err = one_line_error(*run(capsys, "analyze", tmp_path / "s.txt")[::2], "analyze")
    assert "fill a 3D region (z spreads over 2)" in err
    assert "--box LX LY LZ" in err and "--dim 2" in err


def test_file_after_box_is_read_as_the_file(tmp_path, capsys, monkeypatch):
    # argparse hands the file to --box (nargs="+"): it is taken back, never the usage text
    monkeypatch.chdir(tmp_path)
    shutil.copy(DATA / "lattice_yade.txt", "y.txt")
    shutil.copy(DATA / "lattice_yade_interactions.txt", "y_contacts.txt")
    code, out, err = run(capsys, "analyze", "--box", "3", "3", "y.txt", "--json", "-")
    assert code == 0, err
    assert json.loads(out)["n_contacts"] == 18
    code, out, err = run(capsys, "convert", "--box", "3", "3", "y.txt", "o.npz")
    assert code == 0, err
    assert Assembly.load("o.npz").n_contacts == 18
    code, out, err = run(capsys, "convert", "y.txt", "--box", "3", "3", "p.npz")
    assert code == 0, err
    assert "no assembly file given" in one_line_error(*run(capsys, "analyze")[::2], "analyze")
    assert "no OUT given" in one_line_error(*run(capsys, "convert", "y.txt")[::2], "convert")


@needs_3d
def test_analyze_real_lammps_3d_file(capsys):
    # simple cubic, spacing 1, one sphere and three axis bonds per unit volume: under the
    # strain E = e I every bond carries kn e, sigma_ii = kn e, so K = sigma_ii / (3 e) = kn / 3
    code, out, err = run(
        capsys,
        "analyze",
        DATA / "lammps_cubic.data",
        "--atom-style",
        "hybrid sphere bond",
        "--kn",
        "2",
        "--json",
        "-",
    )
    assert code == 0, err
    doc = json.loads(out)
    assert doc["moduli"]["K"]["exact_strain"] == pytest.approx(2 / 3, rel=1e-12)
    assert doc["diagnostics"]["input"]["stiffness_from"]["kn"] == "--kn"


@needs_3d
def test_convert_3d_forces(tmp_path, capsys):
    # uniform strain is exact on simple cubic: under E = I every bond (length 1, along an
    # axis) carries the normal force kn and no other
    code, out, err = run(
        capsys,
        "convert",
        DATA / "lammps_cubic.data",
        tmp_path / "c.csv",
        "--atom-style",
        "hybrid sphere bond",
        "--forces",
        "K",
        "--kn",
        "2",
    )
    assert code == 0, err
    assert "kt from default (kt = 0.5 kn)" in out
    b = read_assembly(tmp_path / "c.csv")
    assert float(b.kn) == 2.0 and float(b.kt) == 1.0
    lines = (tmp_path / "c_contacts.csv").read_text().splitlines()
    head = next(k for k, line in enumerate(lines) if line.startswith("p,q"))
    names = lines[head].split(",")
    rows = np.array([[float(v) for v in line.split(",")] for line in lines[head + 1 :]])
    f = rows[:, [names.index(n) for n in ("load_fx", "load_fy", "load_fz")]]
    np.testing.assert_allclose(rows[:, names.index("load_fn")], 2.0, rtol=1e-12)
    assert "fn" not in names  # the assembly itself carries no forces
    np.testing.assert_allclose(f, 2.0 * b.branch_vectors, atol=1e-12)
    err = one_line_error(
        *run(
            capsys,
            "convert",
            DATA / "lammps_cubic.data",
            tmp_path / "d.csv",
            "--atom-style",
            "hybrid sphere bond",
            "--forces",
            "G_pure",
        )[::2],
        "convert",
    )
    assert "G_pure_12" in err


@pytest.mark.parametrize("count", ["1e999 atoms", "nan atoms", "1e999 bonds"])
def test_lammps_header_count_not_a_number_is_one_line(tmp_path, count):
    # found by the mutation test: a count of inf or nan was converted to int in the message
    key = count.split()[1]
    text = (
        (DATA / "lattice_hybrid.data")
        .read_text()
        .replace(f"{9 if key == 'atoms' else 18} {key}", count)
    )
    (tmp_path / "h.data").write_text(text)
    with pytest.raises(AssemblyFileError, match=f"line \\d+: header says (inf|nan) {key}"):
        read_assembly(tmp_path / "h.data")


# -- round 3 (issue 21): files as LAMMPS and YADE write them ---------------------------------

LAMMPS = Path(__file__).parent / "data" / "lammps"
YADE = Path(__file__).parent / "data" / "yade"
MODULI_INPUTS = ("box", "x", "r", "contacts", "shift", "kn", "kt")


@pytest.mark.parametrize("dim", [2, 3])
def test_lammps_export_keeps_the_stiffness(tmp_path, capsys, dim):
    # convert --kn --kt writes Bond Coeffs: analyze of the data file uses them, not the
    # defaults kn = 1, kt = 0.5, and every input of the moduli comes back to the bit
    if dim == 2:
        a = random_network(80, 4.5, seed=5)  # lognormal radii, contacts across the cell
        a = dataclasses.replace(a, r=3 * a.r)  # every bond shorter than 3 (r_p + r_q)
    else:
        from granbounds.core.lattice import random_network_3d

        a = random_network_3d(64, 8.0, seed=2)
    a.save(tmp_path / "a.npz")
    code, _, err = run(
        capsys, "convert", tmp_path / "a.npz", tmp_path / "a.data", "--kn", "1e5", "--kt", "2e4"
    )
    assert code == 0, err
    assert "Bond Coeffs # bpm/rotational" in (tmp_path / "a.data").read_text()
    b = read_any(tmp_path / "a.data", allow_overlaps=True).assembly
    ref = a.with_stiffness(kn=1e5, kt=2e4)
    for k in MODULI_INPUTS:
        np.testing.assert_array_equal(getattr(b, k), getattr(ref, k), err_msg=k)
    runs = [
        ("analyze", tmp_path / "a.data", "--allow-overlaps"),
        ("analyze", tmp_path / "a.npz", "--kn", "1e5", "--kt", "2e4"),
    ]
    docs = []
    for argv in runs:
        code, out, err = run(capsys, *argv, "--json", "-", "-q")
        assert code == 0, err
        docs.append(json.loads(out))
    assert docs[0]["moduli"] == docs[1]["moduli"]
    assert docs[0]["diagnostics"]["input"]["stiffness_from"]["kt"].startswith("file (Bond")


def test_lammps_per_contact_stiffness_is_one_bond_type_per_pair(tmp_path):
    a = square_lattice(4, 4)
    rng = np.random.default_rng(3)
    pairs = np.array([[1e5, 2e4], [1e5, 0.0], [3.5e4, 2e4]])
    pick = rng.integers(0, 3, a.n_contacts)
    a = a.with_stiffness(kn=pairs[pick, 0], kt=pairs[pick, 1])
    write_assembly(a, tmp_path / "a.data")
    text = (tmp_path / "a.data").read_text()
    assert "3 bond types" in text
    b = read_assembly(tmp_path / "a.data")
    for k in MODULI_INPUTS:
        np.testing.assert_array_equal(getattr(b, k), getattr(a, k), err_msg=k)


@needs_3d
def test_lammps_applies_the_written_stiffness_as_granbounds_reads_it():
    # bpm_rotational.data is what write_data writes today (bpm_rotational.py); LAMMPS read
    # it (bpm_rotational.in) and, with atom 14 displaced by u and everything else held,
    # put on each atom the force -K u of linear springs kn n n + kt (I - n n)
    from granbounds.exchange.lammps import write_data

    a = read_assembly(LAMMPS / "bpm_rotational.data")
    text = (LAMMPS / "bpm_rotational.data").read_text()
    import tempfile

    with tempfile.TemporaryDirectory() as d:
        write_data(a, Path(d) / "again.data")
        assert (Path(d) / "again.data").read_text() == text
    kn, kt = a.contact_stiffness()
    assert sorted(set(zip(kn.tolist(), kt.tolist(), strict=True))) == [
        (5e4, 1e4),
        (1e5, 2e4),
        (2e5, 5e4),
    ]
    lines = (LAMMPS / "bpm_rotational_forces.dump").read_text().splitlines()
    start = len(lines) - lines[::-1].index("ITEM: ATOMS id x y z fx fy fz")
    rows = np.array([[float(v) for v in t.split()] for t in lines[start:]])
    force = rows[np.argsort(rows[:, 0]), 4:7]
    u = np.zeros((27, 3))
    u[13] = [1e-6, 2e-6, 3e-6]
    expected = np.zeros((27, 3))
    for c, (p, q) in enumerate(a.contacts):  # reference loop over the bonds
        n = a.branch_vectors[c] / np.linalg.norm(a.branch_vectors[c])
        k = kn[c] * np.outer(n, n) + kt[c] * (np.eye(3) - np.outer(n, n))
        f = k @ (u[q] - u[p])
        expected[p] += f
        expected[q] -= f
    np.testing.assert_allclose(force, expected, rtol=0, atol=1e-5 * np.abs(expected).max())
    # LAMMPS's own write_data leaves the bpm Bond Coeffs out: said, not silently uniform
    loaded = read_any(LAMMPS / "bpm_rotational_rewritten.data")
    assert not loaded.has_kn
    assert any("bonds of 3 types but no 'Bond Coeffs'" in w for w in loaded.warnings)


def test_lammps_bare_hybrid_sub_styles_are_inferred(tmp_path, capsys):
    # LAMMPS 22Jul2025 write_data of 'atom_style hybrid ...' writes 'Atoms # hybrid'
    cases = [
        # file, style its input script ran, radius of atom 1, of atom 5
        (DATA / "lammps_lattice_hybrid.data", "hybrid sphere bond", 0.5, 0.6),
        (LAMMPS / "hybrid_bond_sphere.data", "hybrid bond sphere", 0.625, 0.5),
    ]
    for path, style, r1, r5 in cases:
        loaded = read_any(path)
        a = loaded.assembly
        assert (a.r[0], a.r[4]) == (r1, r5)
        assert any(f"read as '{style}'" in w for w in loaded.warnings), loaded.warnings
        given = read_any(path, atom_style=style).assembly
        np.testing.assert_array_equal(given.r, a.r)
        code, out, err = run(capsys, "analyze", path, "-q")
        assert code == 0 and f"read as '{style}'" in err, err
    # diameters 2, densities 1, molecule-ID 3 fit sphere-first and bond-first, with other
    # diameters: refused, the candidates named
    text = (DATA / "lattice_hybrid.data").read_text().replace("# hybrid sphere bond", "# hybrid")
    text = re.sub(r"(?m)^(\d+ \d \S+ \S+ \S+) \S+ 1\.0 1 ", r"\1 2 1 3 ", text)
    (tmp_path / "two.data").write_text(text)
    err = one_line_error(*run(capsys, "analyze", tmp_path / "two.data")[::2], "analyze")
    assert "'hybrid sphere bond' (diameter in column 6)" in err
    assert "'hybrid bond sphere' (diameter in column 7)" in err and "--atom-style" in err
    b = read_assembly(tmp_path / "two.data", atom_style="hybrid bond sphere", allow_overlaps=True)
    np.testing.assert_array_equal(b.r, 0.5)


def _snapshot_positions(path):
    """x y of every snapshot of a dump, parsed here from the text (a reference reader)."""
    lines = path.read_text().splitlines()
    out = []
    for k, line in enumerate(lines):
        if line.startswith("ITEM: ATOMS"):
            n = int(lines[k - 5])
            rows = np.array([[float(v) for v in t.split()] for t in lines[k + 1 : k + 1 + n]])
            out.append(rows[np.argsort(rows[:, 0])][:, 2:4])
    return out


def test_dump_of_several_snapshots(tmp_path, capsys):
    # snapshots.in dumps steps 0, 10, 20; step 0 is the lattice (x, y in 0.5, 1.5, 2.5)
    path = LAMMPS / "snapshots.dump"
    frames = _snapshot_positions(path)
    sites = np.array([[i + 0.5, j + 0.5] for j in range(3) for i in range(3)])
    np.testing.assert_array_equal(frames[0], sites)
    with pytest.warns(AssemblyWarning, match=r"read timestep 20, frame 2 of the 3 snapshots"):
        last = read_assembly(path)
    np.testing.assert_array_equal(last.x, frames[2])  # the final state, not the first
    assert not np.array_equal(last.x, sites)
    for kwargs, k in [({"frame": 0}, 0), ({"frame": -2}, 1), ({"timestep": 10}, 1)]:
        with pytest.warns(AssemblyWarning, match=f"read timestep {10 * k}, frame {k} "):
            np.testing.assert_array_equal(read_assembly(path, **kwargs).x, frames[k])
    code, out, err = run(capsys, "analyze", path, "--timestep", "0", "--json", "-", "-q")
    assert code == 0 and "read timestep 0, frame 0 of the 3 snapshots" in err
    assert json.loads(out)["diagnostics"]["input"]["warnings"][0].startswith(str(path))
    for argv, words in [
        (["--frame", "3"], "no frame 3: the file holds 3 snapshots"),
        (
            ["--timestep", "5"],
            "no snapshot at timestep 5 (the file holds 3, at timesteps 0, 10, 20)",
        ),
    ]:
        err = one_line_error(*run(capsys, "analyze", path, *argv)[::2], "analyze")
        assert words in err
    # the contacts are those of the same timestep: a local dump without it is refused
    sparse = LAMMPS / "snapshots_every20_contacts.dump"
    a = read_assembly(path, contacts=sparse, frame=0)
    assert a.n_contacts == 18
    err = one_line_error(
        *run(capsys, "analyze", path, "--contacts", sparse, "--timestep", "10")[::2], "analyze"
    )
    assert "snapshots_every20_contacts.dump: no snapshot at timestep 10" in err
    assert "holds timesteps 0, 20" in err
    err = one_line_error(
        *run(capsys, "analyze", DATA / "lattice_hybrid.data", "--frame", "0")[::2], "analyze"
    )
    assert "applies to LAMMPS dump files" in err


def test_yade_advice_is_a_format_yade_accepts(tmp_path, capsys):
    # YADE 2023.02a refuses textExt(FILE, format='id_x_y_z_r'); 'id_x_y_z_r_matId' works
    from granbounds.exchange import yade

    readme = (Path(__file__).parent.parent / "README.md").read_text()
    docs = (Path(__file__).parent.parent / "docs" / "guide" / "formats.rst").read_text()
    for text in (yade.__doc__, readme, docs):
        for m in re.finditer(r"id_x_y_z_r(?!_)", text):  # only ever named as refused
            assert "refuse" in text[m.start() - 40 : m.start()], text[m.start() - 80 : m.end()]
        assert "id_x_y_z_r_matId" in text
    shutil.copy(DATA / "lattice_yade.txt", tmp_path / "w.txt")
    (tmp_path / "w_contacts.txt").write_text("0 1\n1 12\n")
    err = one_line_error(*run(capsys, "analyze", tmp_path / "w.txt")[::2], "analyze")
    assert "format='id_x_y_z_r_matId'" in err


@needs_3d
def test_real_yade_packing_with_kn_ks_and_normal_force(capsys):
    # packing.py, run by YADE 2023.02a: CohFrictMat young 1e6, poisson 0.25, whose contact
    # stiffnesses are kn = 2 E R1 R2 / (R1 + R2), ks = poisson kn
    loaded = read_any(YADE / "packing.txt")
    a = loaded.assembly
    assert a.n_particles == 27 and a.n_contacts == 81 and len(a.box) == 3
    np.testing.assert_array_equal(a.box, [3.0, 3.0, 3.0])  # the '# box:' of O.cell.size
    kn, kt = a.contact_stiffness()
    r1, r2 = a.r[a.contacts[:, 0]], a.r[a.contacts[:, 1]]
    np.testing.assert_allclose(kn, 2e6 * r1 * r2 / (r1 + r2), rtol=2e-6)  # radii to 6 digits
    np.testing.assert_allclose(kt, 0.25 * kn, rtol=1e-15)
    assert "column 'ks'" in loaded.stiffness_from["kt"]
    gap = np.linalg.norm(a.branch_vectors, axis=1) - (r1 + r2)
    assert (gap > 0).any() and (gap < 0).any()  # bonds with gaps and with overlaps
    # the fn column is kn times the overlap (> 0 in compression), read as the contact forces
    fn = np.loadtxt(YADE / "packing_contacts.txt")[:, 4]
    np.testing.assert_array_equal(a.fn, fn)
    np.testing.assert_allclose(fn, -kn * gap, rtol=0, atol=1e-5 * kn.max())
    # one step of a cohesive law from a jittered lattice is no equilibrium: the analysis
    # with these forces is refused in one line; the springs alone, or allowed, it runs
    err = one_line_error(*run(capsys, "analyze", YADE / "packing.txt", "-q")[::2], "analyze")
    assert "out of balance" in err and "--allow-unbalanced" in err
    code, out, err = run(capsys, "analyze", YADE / "packing.txt", "-q", "--no-prestress")
    assert code == 0, err
    code, out, err = run(capsys, "analyze", YADE / "packing.txt", "-q", "--allow-unbalanced")
    assert code == 0, err
    assert "warning: the contact forces are out of balance" in out


def test_lammps_central_spring_bonds_say_kt_is_assumed(tmp_path, capsys):
    # bond_style harmonic is central: its kt = 0.5 kn is granbounds' assumption, said
    path = _with_bond_coeffs(tmp_path, "\nBond Coeffs # harmonic\n\n1 1.5 1.0\n")
    loaded = read_any(path)
    (said,) = loaded.warnings
    assert "bond style harmonic is a central spring" in said and "kt = 0.5 kn" in said
    # the 3x3 square lattice has Gamma = 4 = 2d: Maxwell's count is passed, not decided
    assert "passes Maxwell's count (Gamma = 4 >= 4" in said
    # a chain has Gamma = 2: floppy whatever its geometry
    text = path.read_text()
    start = text.index("Bonds\n\n") + len("Bonds\n\n")
    chain = text[start:].splitlines()[:9]  # the three rows of the lattice, Gamma = 2
    path.write_text(text[:start].replace("18 bonds", "9 bonds") + "\n".join(chain) + "\n")
    (said,) = read_any(path).warnings
    assert "is floppy by Maxwell's count (Gamma = 2 < 4" in said
    code, out, err = run(capsys, "analyze", DATA / "lammps_lattice_hybrid.data", "--kt", "1")
    assert code == 0 and "bond style harmonic is a central spring" in err


def test_lammps_2d_thickness_is_printed_where_the_table_says_divide(tmp_path, capsys):
    # a 2D LAMMPS file keeps its zlo zhi: the slab thickness a 3D run's stress divides by
    text = (DATA / "lattice_hybrid.data").read_text()
    assert "-0.5 0.5 zlo zhi" in text
    path = tmp_path / "slab.data"
    path.write_text(text.replace("-0.5 0.5 zlo zhi", "-0.3 0.45 zlo zhi"))
    assert read_any(path).assembly.meta["thickness"] == pytest.approx(0.75)
    code, out, err = run(capsys, "analyze", path, "-q")
    assert code == 0, err
    note = " ".join(out.split())
    assert "The file's cell is 0.75 thick in z (zhi - zlo)" in note
    assert "reports these moduli divided by 0.75" in note
    # kept through a conversion: the npz carries it, a data file written back has the slab
    code, _, err = run(capsys, "convert", path, tmp_path / "slab.npz", "-q")
    assert code == 0, err
    code, out, err = run(capsys, "analyze", tmp_path / "slab.npz", "-q")
    assert code == 0 and "0.75 thick in z" in " ".join(out.split())
    code, _, err = run(capsys, "convert", tmp_path / "slab.npz", tmp_path / "back.data", "-q")
    assert code == 0, err
    assert "-0.375 0.375 zlo zhi" in (tmp_path / "back.data").read_text()
    # the dump's z bounds too (-0.5 0.5: 1 thick)
    shutil.copy(DATA / "lattice.dump", tmp_path / "l.dump")
    shutil.copy(DATA / "lattice_pairs.dump", tmp_path / "l_contacts.dump")
    assert read_any(tmp_path / "l.dump").assembly.meta["thickness"] == 1.0
    # a 3D file has no thickness to divide by, and a file with none prints no such line
    code, out, err = run(capsys, "analyze", DATA / "lammps_cubic.data", "-q")
    assert code == 0 and "thick in z" not in out
    square_lattice(3, 3).save(tmp_path / "sq.npz")
    code, out, err = run(capsys, "analyze", tmp_path / "sq.npz", "-q")
    assert code == 0 and "thick in z" not in out


def test_per_contact_stiffness_is_printed_as_mean_min_max(tmp_path, capsys):
    a = random_network(60, 4.5, seed=2)
    kn = np.linspace(1.0, 3.0, a.n_contacts)
    a = a.with_stiffness(kn=kn, kt=0.5 * kn)
    a.save(tmp_path / "k.npz")
    code, out, err = run(capsys, "analyze", tmp_path / "k.npz", "-q")
    assert code == 0, err
    pruned = a.without_rattlers()[0]
    kn_c, kt_c = pruned.contact_stiffness()
    line = next(s for s in out.splitlines() if s.strip().startswith("kn "))
    assert f"kn {kn_c.mean():.6g} ({kn_c.min():.6g} to {kn_c.max():.6g})" in line
    assert f"kt {kt_c.mean():.6g} ({kt_c.min():.6g} to {kt_c.max():.6g})" in line
    assert "mean (min to max) over the contacts" in line
    # one stiffness for every contact: one number
    a.with_stiffness(kn=2.0, kt=1.0).save(tmp_path / "one.npz")
    code, out, err = run(capsys, "analyze", tmp_path / "one.npz", "-q")
    assert "  kn 2   kt 1   lambda 0.5" in out.splitlines()


def test_lammps_central_springs_say_what_kt_zero_gives(tmp_path, capsys):
    # harmonic bonds are central: the table says whether the network LAMMPS runs (kt = 0) is
    # rigid or floppy, from an exact solve at kt = 0
    from granbounds import triangular_lattice

    tri = tmp_path / "tri.data"
    write_assembly(triangular_lattice(4, 2, kn=1.0, kt=0.5), tri)
    text = tri.read_text()
    start = text.index("Bond Coeffs")
    end = text.index("Atoms #")
    tri.write_text(text[:start] + "Bond Coeffs # harmonic\n\n1 1.5 1.0\n\n" + text[end:])
    code, out, err = run(capsys, "analyze", tri, "--json", "-", "-q")
    assert code == 0, err
    c = json.loads(out)["diagnostics"]["central_springs_at_kt_0"]
    kn = 3.0  # 2 K
    # the triangular lattice of central springs (spacing 1): K = sqrt3/2 kn, G = sqrt3/4 kn
    assert c["bond_style"] == "harmonic" and c["floppy"] is False
    assert c["K"] == pytest.approx(np.sqrt(3) / 2 * kn, rel=1e-12)
    assert c["G"] == pytest.approx(np.sqrt(3) / 4 * kn, rel=1e-12)
    code, out, err = run(capsys, "analyze", tri, "-q")
    assert "kt = 0 (bond style harmonic alone, as LAMMPS runs it): rigid" in out
    # the 3x3 square lattice: 3 rows and 3 columns slide at kt = 0, less the 2 translations
    square = DATA / "lammps_lattice_hybrid.data"
    code, out, err = run(capsys, "analyze", square, "--json", "-", "-q")
    c = json.loads(out)["diagnostics"]["central_springs_at_kt_0"]
    assert c["floppy"] is True and c["floppy_modes"] == 3 + 3 - 2
    code, out, err = run(capsys, "analyze", square, "-q")
    assert "floppy, 4 zero-energy mode(s): the moduli above need the assumed kt" in out
    # with kt given there is nothing assumed, and no second solve
    code, out, err = run(capsys, "analyze", square, "--kt", "0.2", "-q")
    assert code == 0 and "alone, as LAMMPS runs it" not in out
