"""Assemblies in and out: LAMMPS, YADE, CSV and VTK files (granbounds.exchange, convert CLI)."""

from __future__ import annotations

import dataclasses
import shutil
from pathlib import Path

import meshio
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from granbounds import (
    Assembly,
    AssemblyFileError,
    TopologyError,
    analyze,
    honeycomb_lattice,
    polygons,
    random_network,
    solve_fields,
    square_lattice,
    triangular_lattice,
)
from granbounds.cli import main
from granbounds.exchange import read_assembly, write_assembly
from granbounds.exchange.lammps import write_data

DATA = Path(__file__).parent / "data" / "exchange"
ARRAYS = ("box", "x", "r", "contacts", "shift")


# -- the hand-written 3x3 lattice ---------------------------------------------------------------
# particle k sits at lattice site (i, j) = (k % 3, k // 3), centre (i + 1/2, j + 1/2) in a
# 3 x 3 cell; every file lists the same 18 bonds, rows first, then columns.


def lattice_expected():
    x = np.array([[k % 3 + 0.5, k // 3 + 0.5] for k in range(9)])
    r = np.full(9, 0.5)
    r[4] = 0.6
    contacts, shift = [], []
    for j in range(3):  # rows: (i, j) -> (i + 1, j)
        for i in range(3):
            contacts.append((3 * j + i, 3 * j + (i + 1) % 3))
            shift.append((1 if i == 2 else 0, 0))
    for i in range(3):  # columns: (i, j) -> (i, j + 1)
        for j in range(3):
            contacts.append((3 * j + i, 3 * ((j + 1) % 3) + i))
            shift.append((0, 1 if j == 2 else 0))
    return np.array([3.0, 3.0]), x, r, np.array(contacts), np.array(shift)


def assert_lattice(a, atol=0.0):
    box, x, r, contacts, shift = lattice_expected()
    np.testing.assert_array_equal(a.box, box)
    np.testing.assert_allclose(a.x, x, rtol=0, atol=atol)
    np.testing.assert_allclose(a.r, r, rtol=0, atol=atol)
    np.testing.assert_array_equal(a.contacts, contacts)
    np.testing.assert_array_equal(a.shift, shift)
    # every bond of the lattice has length 1 along an axis
    np.testing.assert_allclose(np.abs(a.branch_vectors).sum(axis=1), 1.0, atol=1e-12)


def test_lammps_hybrid_data_with_bonds():
    a = read_assembly(DATA / "lattice_hybrid.data")
    assert_lattice(a, atol=1e-15)


def test_lammps_sphere_data_with_pair_list():
    a = read_assembly(DATA / "lattice_sphere.data", contacts=DATA / "lattice_pairs.txt")
    assert_lattice(a)


def test_lammps_dump_scaled_last_snapshot_with_local_dump():
    a = read_assembly(DATA / "lattice.dump", contacts=DATA / "lattice_pairs.dump")
    assert_lattice(a, atol=1e-14)


def test_lammps_dump_with_pair_list():
    a = read_assembly(DATA / "lattice.dump", contacts=DATA / "lattice_pairs.txt")
    assert_lattice(a, atol=1e-14)


def test_yade_text_export():
    a = read_assembly(DATA / "lattice_yade.txt", contacts=DATA / "lattice_yade_interactions.txt")
    assert_lattice(a)


def test_yade_box_from_command_line_overrides_comment():
    a = read_assembly(
        DATA / "lattice_yade.txt", contacts=DATA / "lattice_yade_interactions.txt", box=(3, 3)
    )
    assert_lattice(a)
    with pytest.raises(AssemblyFileError, match="ambiguous"):
        # in a 2 x 3 cell the row bonds (length 1) are half the cell: no unique image
        read_assembly(
            DATA / "lattice_yade.txt", contacts=DATA / "lattice_yade_interactions.txt", box=(2, 3)
        )


def test_csv_ids_given_shifts_and_wrapping():
    a = read_assembly(DATA / "lattice.csv")  # contacts from the companion lattice_contacts.csv
    assert_lattice(a)
    kn, kt = a.contact_stiffness()
    np.testing.assert_array_equal(kn, [1.0] * 9 + [2.0] * 9)
    np.testing.assert_array_equal(kt, 0.5)


def test_csv_without_shifts_uses_minimum_image(tmp_path):
    lines = (DATA / "lattice_contacts.csv").read_text().splitlines()
    rows = [",".join(line.split(",")[:2]) for line in lines[1:]]
    (tmp_path / "c.csv").write_text("\n".join(rows) + "\n")
    a = read_assembly(DATA / "lattice.csv", contacts=tmp_path / "c.csv")
    assert_lattice(a)
    np.testing.assert_array_equal(a.kn, 1.0)  # the Assembly default


# -- round trips -------------------------------------------------------------------------------


def _assemblies():
    net = random_network(60, 4.5, seed=3)
    # radii large enough that every Delaunay bond is shorter than 3 (r_p + r_q); they overlap
    # as no packing does, so reading it back needs allow_overlaps (--allow-overlaps)
    net = dataclasses.replace(net, r=3.0 * net.r)
    return {
        "random": net,
        "square": square_lattice(4, 4),
        "triangular": triangular_lattice(4, 2),
        "honeycomb": honeycomb_lattice(3, 2),
    }


@pytest.mark.parametrize("name", ["random", "square", "triangular", "honeycomb"])
@pytest.mark.parametrize("ext", ["npz", "data", "lmp", "dump", "txt", "csv"])
def test_round_trip(tmp_path, name, ext):
    a = _assemblies()[name]
    write_assembly(a, tmp_path / f"a.{ext}")
    b = read_assembly(tmp_path / f"a.{ext}", allow_overlaps=name == "random")
    for k in ARRAYS:
        np.testing.assert_array_equal(getattr(b, k), getattr(a, k), err_msg=k)
    write_assembly(b, tmp_path / "b.npz")
    c = Assembly.load(tmp_path / "b.npz")
    for k in ARRAYS:
        np.testing.assert_array_equal(getattr(c, k), getattr(a, k), err_msg=k)
    if ext in ("npz", "csv", "data", "lmp", "txt"):
        assert b.meta == a.meta


def test_round_trip_keeps_wrapped_shifts_nonzero():
    # the round-trip assemblies really have contacts across the cell boundary
    for a in _assemblies().values():
        assert (a.shift != 0).any()


def test_csv_round_trip_per_contact_stiffness_and_normals(tmp_path):
    a = _assemblies()["random"]
    rng = np.random.default_rng(0)
    m = a.n_contacts
    angle = rng.random(m) * 2 * np.pi
    a = dataclasses.replace(
        a,
        kn=1 + rng.random(m),
        kt=rng.random(m),
        normal=np.column_stack([np.cos(angle), np.sin(angle)]),
    )
    write_assembly(a, tmp_path / "a.csv", fields=rng.standard_normal((m, 2)))
    b = read_assembly(tmp_path / "a.csv", allow_overlaps=True)
    for k in (*ARRAYS, "kn", "kt", "normal"):
        np.testing.assert_array_equal(getattr(b, k), getattr(a, k), err_msg=k)


def test_bpm_sphere_data_round_trip(tmp_path):
    a = square_lattice(3, 3)
    write_data(a, tmp_path / "a.data", atom_style="bpm/sphere")
    assert "Atoms # bpm/sphere" in (tmp_path / "a.data").read_text()
    b = read_assembly(tmp_path / "a.data")
    for k in ARRAYS:
        np.testing.assert_array_equal(getattr(b, k), getattr(a, k), err_msg=k)


# -- bad files ---------------------------------------------------------------------------------


def _edit(tmp_path, name, old, new):
    """Copy the example files to tmp_path with ``old`` replaced by ``new`` in ``name``.

    Returns the edited path and the 1-based line number of the edit (``None`` if removed).
    """
    for f in DATA.iterdir():
        shutil.copy(f, tmp_path / f.name)
    text = (DATA / name).read_text()
    assert old in text
    start = text.rindex(old)  # the last occurrence: the last snapshot of a dump
    text = text[:start] + new + text[start + len(old) :]
    (tmp_path / name).write_text(text)
    return tmp_path / name, text.count("\n", 0, start) + 1


BAD = [
    # (file edited, old, new, read arguments, expected words), line number always checked
    (
        "lattice_hybrid.data",
        "2 1 0.5 2.5 0.0 1.0 1.0 1 0 0 0",
        "2 1 0.5 2.5 0.0 1.0 1.0",
        {},
        "columns",
    ),
    ("lattice_hybrid.data", "3 1 1.5 2.5 0.0", "3 1 1.5 abc 0.0", {}, "not a number"),
    ("lattice_hybrid.data", "4 2 -0.5 3.5", "4 2 nan 3.5", {}, "non-finite"),
    (
        "lattice_hybrid.data",
        "6 2 1.5 3.5 0.0 1.0",
        "6 2 1.5 3.5 0.0 -1.0",
        {},
        "diameter must be > 0",
    ),
    ("lattice_hybrid.data", "9 1 9 7", "9 1 9 17", {}, "unknown atom id 17"),
    ("lattice_hybrid.data", "8 1 0.5 4.5", "7 1 0.5 4.5", {}, "appears twice"),
    ("lattice_hybrid.data", "1 1 1 2", "1 1 1 1", {}, "itself"),
    ("lattice_hybrid.data", "18 bonds", "17 bonds", {}, "header says 17 bonds"),
    ("lattice_hybrid.data", "9 atoms", "10 atoms", {}, "header says 10 atoms"),
    (
        "lattice_hybrid.data",
        "Atoms # hybrid sphere bond",
        "Atoms # ellipsoid",
        {},
        "unsupported atom style",
    ),
    ("lattice_hybrid.data", "-1.0 2.0 xlo xhi", "-1.0 xlo xhi", {}, "needs 2 number"),
    ("lattice_sphere.data", "Atoms\n", "Atoms\n", {"contacts": "lattice_pairs.txt"}, None),
    ("lattice_pairs.txt", "8 2", "8 2 3", {}, "columns"),
    (
        "lattice.dump",
        "0.16666666666666666 0.5 0.5 0.5 0.0\n5",
        "0.16666666666666666 0.5 0.5 0.5\n5",
        {"contacts": "lattice_pairs.dump"},
        "columns",
    ),
    (
        "lattice.dump",
        "5 1 0.5 0.5 0.5 0.6 0.0",
        "5 1 0.5 0.5 0.5 -0.6 0.0",
        {"contacts": "lattice_pairs.dump"},
        "radius must be > 0",
    ),
    (
        "lattice.dump",
        "NUMBER OF ATOMS\n9",
        "NUMBER OF ATOMS\n10",
        {"contacts": "lattice_pairs.dump"},
        "NUMBER OF ATOMS is 10",
    ),
    (
        "lattice.dump",
        "ITEM: BOX BOUNDS pp pp pp",
        "ITEM: BOX BOUNDS ff pp pp",
        {"contacts": "lattice_pairs.dump"},
        "not periodic in x",
    ),
    (
        "lattice.dump",
        "xs ys zs radius vx\n9",
        "xs ys zs mass vx\n9",
        {"contacts": "lattice_pairs.dump"},
        "no 'radius' or 'diameter'",
    ),
    ("lattice_pairs.dump", "9 3 0.2", "9 x 0.2", {}, "not a number"),
    ("lattice_pairs.dump", "6 9 0.2", "6 99 0.2", {}, "unknown atom id 99"),
    ("lattice_yade.txt", "1.5 1.5 0.1 0.6", "1.5 1.5 0.1 -0.6", {}, "r must be > 0"),
    ("lattice_yade.txt", "2.5 2.5 0.1 0.5", "2.5 2.5 inf 0.5", {}, "non-finite"),
    ("lattice_yade.txt", "# box: 3 3", "# box: 3", {}, "needs the cell lengths"),
    ("lattice_yade_interactions.txt", "8 2 0.5", "8 12 0.5", {}, "unknown body id 12"),
    ("lattice_yade_interactions.txt", "4 7 0.5", "4 7.5 0.5", {}, "whole number"),
    ("lattice.csv", "20,1.5,0.5,0.5", "20,1.5,0.5", {}, "columns"),
    ("lattice.csv", "40,0.5,1.5,0.5", "40,0.5,nan,0.5", {}, "non-finite"),
    ("lattice.csv", "id,x,y,r", "id,x,y,radius", {}, "no 'r' column"),
    ("lattice.csv", "id,x,y,r\n", "", {}, "missing header"),
    ("lattice_contacts.csv", "50,80,0,0", "50,81,0,0", {}, "unknown particle id 81"),
    ("lattice_contacts.csv", "p,q,sx,sy,kn,kt", "p,q,sx,sz,kn,kt", {}, "'sx' without 'sy'"),
    ("lattice_contacts.csv", "20,50,0,0,2.0", "20,50,0,0,-2.0", {}, "kn must be > 0"),
]


@pytest.mark.parametrize("name, old, new, kwargs, words", BAD)
def test_bad_file_names_file_and_line(tmp_path, name, old, new, kwargs, words):
    edited, line = _edit(tmp_path, name, old, new)
    reads = {
        "lattice_pairs.txt": ("lattice_sphere.data", {"contacts": "lattice_pairs.txt"}),
        "lattice_pairs.dump": ("lattice.dump", {"contacts": "lattice_pairs.dump"}),
        "lattice_yade_interactions.txt": (
            "lattice_yade.txt",
            {"contacts": "lattice_yade_interactions.txt"},
        ),
        "lattice_yade.txt": ("lattice_yade.txt", {"contacts": "lattice_yade_interactions.txt"}),
        "lattice_contacts.csv": ("lattice.csv", {}),
    }
    target, extra = reads.get(name, (name, kwargs))
    extra = {k: tmp_path / v for k, v in {**extra, **kwargs}.items()}
    if words is None:  # the unedited control case reads fine
        read_assembly(tmp_path / target, **extra)
        return
    with pytest.raises(AssemblyFileError) as info:
        read_assembly(tmp_path / target, **extra)
    message = str(info.value)
    assert "\n" not in message
    assert words in message
    # the edit starts on `line`; a count item names the line of the value, one below
    expected = line + 1 if words.startswith("NUMBER OF") else line
    assert message.startswith(f"{edited}: line {expected}: ")


def test_missing_box_is_reported(tmp_path):
    edited, _ = _edit(tmp_path, "lattice_hybrid.data", "-1.0 2.0 xlo xhi\n", "")
    with pytest.raises(AssemblyFileError, match="no 'xlo xhi' line"):
        read_assembly(edited)
    edited, _ = _edit(tmp_path, "lattice_yade.txt", "# box: 3 3\n", "")
    with pytest.raises(AssemblyFileError, match="cell is unknown"):
        read_assembly(edited, contacts=tmp_path / "lattice_yade_interactions.txt")
    edited, _ = _edit(tmp_path, "lattice.csv", "# box: 3 3\n", "")
    with pytest.raises(AssemblyFileError, match="cell is unknown"):
        read_assembly(edited)
    # the box on the command line makes it readable again
    assert_lattice(read_assembly(edited, box=(3, 3)))


def test_long_and_ambiguous_contacts_refused(tmp_path):
    small = dataclasses.replace(square_lattice(4, 4), r=np.full(16, 0.1))
    write_assembly(small, tmp_path / "small.data")
    with pytest.raises(AssemblyFileError, match=r"line \d+: .*more than 3 \(r_p \+ r_q\)"):
        read_assembly(tmp_path / "small.data")
    write_assembly(square_lattice(2, 2), tmp_path / "tiny.data")
    with pytest.raises(AssemblyFileError, match=r"line \d+: .*ambiguous"):
        read_assembly(tmp_path / "tiny.data")


def test_error_line_is_the_offending_bond(tmp_path):
    # the ambiguous contact is found and its own Bonds line is named
    a = square_lattice(4, 4)
    far = dataclasses.replace(a, x=a.x.copy())
    write_assembly(far, tmp_path / "a.data")
    text = (tmp_path / "a.data").read_text().splitlines()
    k = text.index("Bonds") + 2 + 5  # sixth bond line
    fields = text[k].split()
    # rebond the sixth bond to the particle two sites away (2 = half the 4-cell)
    p = int(fields[2]) - 1
    q2 = ((p // 4 + 2) % 4) * 4 + p % 4 + 1
    text[k] = f"{fields[0]} {fields[1]} {fields[2]} {q2}"
    (tmp_path / "a.data").write_text("\n".join(text) + "\n")
    with pytest.raises(AssemblyFileError, match=f"line {k + 1}: .*ambiguous"):
        read_assembly(tmp_path / "a.data")


def test_missing_files_and_unknown_extension(tmp_path):
    with pytest.raises(AssemblyFileError, match="no such file"):
        read_assembly(tmp_path / "none.data")
    with pytest.raises(AssemblyFileError, match="no such file"):
        read_assembly(tmp_path / "none.csv")
    with pytest.raises(AssemblyFileError, match="unknown extension '.xyz'"):
        read_assembly(tmp_path / "a.xyz")
    with pytest.raises(AssemblyFileError, match="cannot be read"):
        read_assembly(tmp_path / "a.vtu")
    with pytest.raises(AssemblyFileError, match="no 'Bonds' section and no contacts file"):
        read_assembly(DATA / "lattice_sphere.data")


# -- VTK ---------------------------------------------------------------------------------------


def test_vtu_particles_contacts_forces(tmp_path):
    a = random_network(80, 4.5, seed=5)
    forces = solve_fields(a, "K").duals["exact"]
    assert forces.shape == (a.n_contacts, 2)  # no rattlers in a random network
    written = write_assembly(a, tmp_path / "a.vtu", fields=forces)
    assert written == [
        str(tmp_path / "a.vtu"),
        str(tmp_path / "a_contacts.vtu"),
        str(tmp_path / "a_polygons.vtu"),
    ]
    particles = meshio.read(tmp_path / "a.vtu")
    assert [c.type for c in particles.cells] == ["vertex"]
    assert particles.cells[0].data.shape == (a.n_particles, 1)
    np.testing.assert_array_equal(particles.point_data["radius"], a.r)
    np.testing.assert_array_equal(particles.cell_data["n_contacts"][0], a.degree)
    m = meshio.read(tmp_path / "a_contacts.vtu")
    assert [c.type for c in m.cells] == ["line"]
    line = m.cells[0].data
    assert line.shape == (a.n_contacts, 2)
    across = int((a.shift != 0).any(axis=1).sum())
    assert len(m.points) == a.n_particles + across > a.n_particles
    np.testing.assert_array_equal(m.point_data["radius"][: a.n_particles], a.r)
    # every line is the branch vector itself: no line crosses the cell
    np.testing.assert_allclose(
        m.points[line[:, 1], :2] - m.points[line[:, 0], :2], a.branch_vectors, atol=1e-12
    )
    l = a.branch_vectors
    n = l / np.linalg.norm(l, axis=1)[:, None]
    fn = forces[:, 0] * n[:, 0] + forces[:, 1] * n[:, 1]
    ft = -forces[:, 0] * n[:, 1] + forces[:, 1] * n[:, 0]
    np.testing.assert_allclose(m.cell_data["normal_force"][0], fn, rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(m.cell_data["tangential_force"][0], ft, rtol=1e-12, atol=1e-14)
    # each file colours cleanly: no NaN in any array of either file
    for mesh in (particles, m):
        for values in [*mesh.point_data.values(), *(v[0] for v in mesh.cell_data.values())]:
            assert np.isfinite(values).all()
    # the forces are those of the loading E = I: the mean stress (1/A) sum f l^T has trace
    # 4 K (strain-controlled exact K of granbounds.analyze, eq. 25)
    sigma = np.einsum("ci,cj->ij", m.cell_data["force"][0][:, :2], l) / a.area
    k_exact = analyze(a).moduli["K"].exact_strain
    np.testing.assert_allclose(np.trace(sigma) / 4, k_exact, rtol=1e-8)


def test_vtu_files_have_the_mode_of_other_outputs(tmp_path):
    import os
    import stat

    a = square_lattice(3, 3)
    old = os.umask(0o022)
    try:
        write_assembly(a, tmp_path / "a.vtu")
        write_assembly(a, tmp_path / "a.csv")
    finally:
        os.umask(old)
    for name in ("a.vtu", "a_contacts.vtu", "a_polygons.vtu", "a.csv", "a_contacts.csv"):
        assert stat.S_IMODE((tmp_path / name).stat().st_mode) == 0o644, name


def test_vtu_polygons_tile_the_cell(tmp_path):
    a = random_network(80, 4.5, seed=6)
    write_assembly(a, tmp_path / "a.vtu")
    m = meshio.read(tmp_path / "a_polygons.vtu")
    faces = polygons(a)
    ids = np.concatenate(m.cell_data["polygon_id"])
    assert sorted(ids.tolist()) == list(range(faces.n_polygons))
    assert faces.n_polygons == a.n_contacts - a.n_particles  # Euler on the torus
    area = np.concatenate(m.cell_data["area"])
    np.testing.assert_allclose(area.sum(), a.area, rtol=1e-12)
    assert (area > 0).all()  # counter-clockwise walks
    # polygon vertex means are the face centres of granbounds.planar.faces (in the cell)
    centre = np.zeros((faces.n_polygons, 2))
    sizes = np.zeros(faces.n_polygons, int)
    for block, pid in zip(m.cells, m.cell_data["polygon_id"], strict=True):
        centre[pid] = m.points[block.data][:, :, :2].mean(axis=1)
        sizes[pid] = block.data.shape[1]
    np.testing.assert_allclose(centre, faces.centres, atol=1e-10)
    np.testing.assert_array_equal(sizes, faces.sizes)
    # each polygon vertex is at its particle's position up to whole cells
    d = m.points[:, :2] - a.x[m.point_data["particle_id"]]
    np.testing.assert_allclose(d / a.box - np.round(d / a.box), 0, atol=1e-10)


def test_vtu_square_lattice_polygons_are_unit_squares(tmp_path):
    write_assembly(square_lattice(4, 4), tmp_path / "s.vtu", polygons=True)
    m = meshio.read(tmp_path / "s_polygons.vtu")
    assert [c.type for c in m.cells] == ["polygon"] and m.cells[0].data.shape == (16, 4)
    np.testing.assert_allclose(m.cell_data["area"][0], 1.0)


def test_vtu_without_polygons_and_wrong_fields(tmp_path):
    a = square_lattice(3, 3)
    assert write_assembly(a, tmp_path / "a.vtu", polygons=False) == [
        str(tmp_path / "a.vtu"),
        str(tmp_path / "a_contacts.vtu"),
    ]
    assert not (tmp_path / "a_polygons.vtu").exists()
    with pytest.raises(ValueError, match=r"'fields' must have shape \(18, 2\)"):
        write_assembly(a, tmp_path / "b.vtu", fields=np.zeros((17, 2)))
    assert not (tmp_path / "b.vtu").exists() and not (tmp_path / "b_contacts.vtu").exists()


# -- the convert command -----------------------------------------------------------------------


def test_cli_convert_chain(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    a = _assemblies()["random"]
    a.save("a.npz")
    assert main(["convert", "a.npz", "b.csv"]) == 0
    assert "wrote b.csv, b_contacts.csv" in capsys.readouterr().out
    ok = "--allow-overlaps"  # a random network's radii are no packing
    assert main(["convert", "b.csv", "c.data", "--kn", "2", ok]) == 0
    assert main(["convert", "c.data", "d.dump", ok]) == 0
    assert main(["convert", "d.dump", "e.txt", ok]) == 0
    assert main(["convert", "e.txt", "f.npz", "--kn", "3", "--kt", "1", ok]) == 0
    f = Assembly.load("f.npz")
    for k in ARRAYS:
        np.testing.assert_array_equal(getattr(f, k), getattr(a, k), err_msg=k)
    assert float(f.kn) == 3.0 and float(f.kt) == 1.0
    capsys.readouterr()
    assert main(["convert", "f.npz", "g.vtu", "--forces", "G_pure"]) == 0
    out = capsys.readouterr().out
    assert "g.vtu, g_contacts.vtu, g_polygons.vtu" in out and "G_pure forces" in out
    m = meshio.read("g_contacts.vtu")
    expected = solve_fields(f, "G_pure").duals["exact"]
    np.testing.assert_allclose(m.cell_data["force"][0][:, :2], expected, atol=1e-12)


def test_cli_convert_lammps_dump_with_contacts_option(tmp_path, capsys):
    out = tmp_path / "x.npz"
    code = main(
        [
            "convert",
            str(DATA / "lattice.dump"),
            str(out),
            "--contacts",
            str(DATA / "lattice_pairs.dump"),
        ]
    )
    assert code == 0
    assert_lattice(Assembly.load(out), atol=1e-14)


@pytest.mark.parametrize(
    "argv, words",
    [
        (["in.npz", "out.xyz"], "unknown extension '.xyz'"),
        (["in.npz", "out.data", "--forces", "K"], "--forces needs an output"),
        (["in.npz", "out.csv", "--box", "1", "1"], "do not apply to a .npz input"),
        (["in.npz", "out.csv", "--kn", "-1"], "--kn must be > 0"),
        (["in.npz", "out.csv", "--kt", "nan"], "--kt must be a finite number"),
        (["in.npz", "in.npz"], "same file"),
        (["bad.csv", "out.npz"], "bad.csv: line 3: expected 3 columns"),
        (["none.csv", "out.npz"], "none.csv: no such file"),
        (["bad.csv", "out.npz", "--box", "0", "1"], "--box needs two lengths > 0"),
    ],
)
def test_cli_convert_errors(tmp_path, capsys, monkeypatch, argv, words):
    monkeypatch.chdir(tmp_path)
    square_lattice(3, 3).save("in.npz")
    Path("bad.csv").write_text("# box: 3 3\nx,y,r\n1,2\n")
    Path("bad_contacts.csv").write_text("p,q\n")
    assert main(["convert", *argv]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("granbounds convert: error:")
    assert words in err
    assert not Path("out.npz").exists() and not Path("out.csv").exists()


def test_cli_forces_of_square_lattice_with_detached_dimer(tmp_path, capsys):
    # uniform strain is exact on a Bravais lattice: under E = I every bond of length 1
    # carries the normal force kn * 1 and no tangential force; the detached dimer none
    lat = square_lattice(4, 4, kn=2.0, kt=0.5)
    a = Assembly(
        box=lat.box,
        x=np.vstack([lat.x, [[0.3, 0.5], [0.7, 0.5]]]),
        r=np.concatenate([lat.r, [0.1, 0.1]]),
        contacts=np.vstack([lat.contacts, [[16, 17]]]),
        shift=np.vstack([lat.shift, [[0, 0]]]),
        kn=2.0,
        kt=0.5,
    )
    a.save(tmp_path / "a.npz")
    assert (
        main(["convert", str(tmp_path / "a.npz"), str(tmp_path / "a.vtu"), "--forces", "K"]) == 0
    )
    m = meshio.read(tmp_path / "a_contacts.vtu")
    fn = m.cell_data["normal_force"][0]
    ft = m.cell_data["tangential_force"][0]
    np.testing.assert_allclose(fn[:-1], 2.0, rtol=1e-10)
    np.testing.assert_allclose(ft[:-1], 0.0, atol=1e-10)
    assert fn[-1] == 0.0 and ft[-1] == 0.0
    # the polygons are those of the lattice alone (dimer removed): 16 unit squares
    p = meshio.read(tmp_path / "a_polygons.vtu")
    np.testing.assert_allclose(np.concatenate(p.cell_data["area"]), 1.0)


def test_dump_variants_diameter_unwrapped_and_tilt(tmp_path):
    dump = (DATA / "lattice.dump").read_text()
    last = dump[dump.rindex("ITEM: TIMESTEP") :]
    lines = last.splitlines()
    head, rows = lines[:9], lines[9:]
    # unscaled unwrapped coordinates and a diameter column, written from the expected lattice
    box, x, r, _, _ = lattice_expected()
    shifted = x + np.array([-1.0, 2.0]) + np.array([[3.0, -3.0]])  # one cell off: wrapped back
    body = [
        f"{k + 1} 1 {shifted[k, 0]:.17g} {shifted[k, 1]:.17g} 0.0 {2 * r[k]:.17g}"
        for k in range(9)
    ]
    text = "\n".join(head[:8] + ["ITEM: ATOMS id type xu yu zu diameter"] + body) + "\n"
    (tmp_path / "u.dump").write_text(text)
    a = read_assembly(tmp_path / "u.dump", contacts=DATA / "lattice_pairs.txt")
    assert_lattice(a, atol=1e-14)
    assert len(rows) == 9
    # the same lattice sheared by F = [[1, 1/3], [0, 1]]: cell vectors (3, 0), (1, 3), tilt
    # xy = 1; a triclinic dump gives the bounding box, xhi_bound = xhi + max(0, xy)
    F = np.array([[1.0, 1.0 / 3.0], [0.0, 1.0]])
    xs = x @ F.T + np.array([-1.0, 2.0])
    body = [f"{k + 1} 1 {xs[k, 0]:.17g} {xs[k, 1]:.17g} 0.0 {2 * r[k]:.17g}" for k in range(9)]
    tilted = "\n".join(head[:8] + ["ITEM: ATOMS id type x y z diameter"] + body) + "\n"
    tilted = tilted.replace(
        "BOX BOUNDS pp pp pp\n-1.0 2.0\n2.0 5.0\n-0.5 0.5",
        "BOX BOUNDS xy xz yz pp pp pp\n-1.0 3.0 1.0\n2.0 5.0 0\n-0.5 0.5 0",
    )
    (tmp_path / "t.dump").write_text(tilted)
    t = read_assembly(tmp_path / "t.dump", contacts=DATA / "lattice_pairs.txt")
    assert t.is_sheared
    np.testing.assert_allclose(t.cell, [[3.0, 1.0], [0.0, 3.0]], rtol=0, atol=1e-15)
    _, _, _, contacts, shift = lattice_expected()
    np.testing.assert_array_equal(t.contacts, contacts)
    l0 = x[contacts[:, 1]] + shift * box - x[contacts[:, 0]]
    np.testing.assert_allclose(t.branch_vectors, l0 @ F.T, rtol=0, atol=1e-14)
    # a --box with a tilted cell is refused
    with pytest.raises(AssemblyFileError, match="tilted"):
        read_assembly(tmp_path / "t.dump", contacts=DATA / "lattice_pairs.txt", box=[3, 3])


def test_hybrid_sub_style_order_and_yade_id_column(tmp_path):
    # 'hybrid bond sphere' puts the molecule id before diameter and density
    text = (DATA / "lattice_hybrid.data").read_text()
    start = text.index("Atoms # hybrid sphere bond")
    end = text.index("Velocities")
    rows = []
    for line in text[start:end].splitlines()[2:]:
        f = line.split()
        if f:
            rows.append(" ".join(f[:5] + [f[7], f[5], f[6]] + f[8:]))
    new = text[:start] + "Atoms # hybrid bond sphere\n\n" + "\n".join(rows) + "\n\n" + text[end:]
    (tmp_path / "b.data").write_text(new)
    assert_lattice(read_assembly(tmp_path / "b.data"), atol=1e-15)
    # YADE textExt-like file with an id column: contacts name ids, not rows
    spheres = (DATA / "lattice_yade.txt").read_text().splitlines()[2:]
    ids = [100 + 7 * k for k in range(9)]
    body = "\n".join(f"{i} {s}" for i, s in zip(ids, spheres, strict=True))
    (tmp_path / "s.txt").write_text(f"#format id_x_y_z_r\n# box: 3 3\n{body}\n")
    inter = (DATA / "lattice_yade_interactions.txt").read_text().splitlines()[1:]
    pairs = "\n".join(f"{ids[int(l.split()[0])]} {ids[int(l.split()[1])]}" for l in inter)
    (tmp_path / "i.txt").write_text(pairs + "\n")
    assert_lattice(read_assembly(tmp_path / "s.txt", contacts=tmp_path / "i.txt"))


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 10_000), n_cells=st.integers(1, 3))
def test_minimum_image_recovers_shifts_of_displaced_particles(tmp_path_factory, seed, n_cells):
    # particles stored any whole number of cells away: the reader wraps them and finds the
    # bonded image again (a reference loop over contacts checks the nearest image)
    a = _assemblies()["random"]
    rng = np.random.default_rng(seed)
    cells = rng.integers(-n_cells, n_cells + 1, size=(a.n_particles, 2))
    x = a.x + cells * a.box
    d = tmp_path_factory.mktemp("mi")
    rows = "\n".join(f"{u:.17g},{v:.17g},{w:.17g}" for (u, v), w in zip(x, a.r, strict=True))
    (d / "p.csv").write_text(f"# box: {a.box[0]:.17g} {a.box[1]:.17g}\nx,y,r\n{rows}\n")
    pairs = "\n".join(f"{p},{q}" for p, q in a.contacts)
    (d / "p_contacts.csv").write_text(f"p,q\n{pairs}\n")
    b = read_assembly(d / "p.csv", allow_overlaps=True)
    np.testing.assert_allclose(b.x, a.x, atol=1e-9)
    for c, (p, q) in enumerate(a.contacts):
        best = min(
            ((sx, sy) for sx in (-1, 0, 1) for sy in (-1, 0, 1)),
            key=lambda s: np.hypot(*(b.x[q] + np.array(s) * a.box - b.x[p])),
        )
        assert tuple(b.shift[c]) == best
    np.testing.assert_array_equal(b.shift, a.shift)


def test_bond_listed_twice_names_both_lines(tmp_path):
    text = (DATA / "lattice_pairs.txt").read_text()
    (tmp_path / "p.txt").write_text(text + "4 1\n")  # bond 1-4 again, reversed
    first = text.splitlines().index("1 4") + 1
    last = len(text.splitlines()) + 1
    with pytest.raises(AssemblyFileError, match=f"p.txt: line {last}: .* as line {first} "):
        read_assembly(DATA / "lattice_sphere.data", contacts=tmp_path / "p.txt")


def test_truncated_dump_and_binary_file(tmp_path):
    text = (DATA / "lattice.dump").read_text()
    cut = text[: text.rindex("ITEM: ATOMS")]
    (tmp_path / "cut.dump").write_text(cut)
    line = cut.count("\n", 0, cut.rindex("ITEM: TIMESTEP")) + 1
    with pytest.raises(
        AssemblyFileError, match=f"snapshot \\(line {line}\\) has no 'ITEM: ATOMS'"
    ):
        read_assembly(tmp_path / "cut.dump", contacts=DATA / "lattice_pairs.txt")
    (tmp_path / "b.csv").write_bytes(b"\x89PNG\r\n\x1a\n\xff\xfe\x00")
    (tmp_path / "b_contacts.csv").write_text("p,q\n")
    with pytest.raises(AssemblyFileError, match="b.csv: not a text file"):
        read_assembly(tmp_path / "b.csv")
    (tmp_path / "e.data").write_text("")
    with pytest.raises(AssemblyFileError, match="e.data: no 'Atoms' section"):
        read_assembly(tmp_path / "e.data")


def test_writes_leave_no_temporary_files(tmp_path):
    a = square_lattice(3, 3)
    for ext in ("npz", "data", "dump", "txt", "csv", "vtu"):
        write_assembly(a, tmp_path / f"a.{ext}")
    names = sorted(p.name for p in tmp_path.iterdir())
    assert names == sorted(
        ["a.npz", "a.data", "a.dump", "a_contacts.dump", "a.txt", "a_contacts.txt", "a.csv"]
        + ["a_contacts.csv", "a.vtu", "a_contacts.vtu", "a_polygons.vtu"]
    )


FUZZ_TARGETS = [
    ("lattice_hybrid.data", "lattice_hybrid.data", {}),
    ("lattice_sphere.data", "lattice_sphere.data", {"contacts": "lattice_pairs.txt"}),
    ("lattice_pairs.txt", "lattice_sphere.data", {"contacts": "lattice_pairs.txt"}),
    ("lattice.dump", "lattice.dump", {"contacts": "lattice_pairs.dump"}),
    ("lattice_pairs.dump", "lattice.dump", {"contacts": "lattice_pairs.dump"}),
    ("lattice_yade.txt", "lattice_yade.txt", {"contacts": "lattice_yade_interactions.txt"}),
    (
        "lattice_yade_interactions.txt",
        "lattice_yade.txt",
        {"contacts": "lattice_yade_interactions.txt"},
    ),
    ("lattice.csv", "lattice.csv", {}),
    ("lattice_contacts.csv", "lattice.csv", {}),
]


@settings(max_examples=60, deadline=None)
@given(
    target=st.sampled_from(FUZZ_TARGETS),
    edits=st.lists(
        st.tuples(
            st.floats(0, 1, exclude_max=True),
            st.sampled_from(["", " ", "\n", "#", ",", "x", "-", "0", "9", ".", "nan", "1e999"]),
            st.integers(0, 3),
        ),
        min_size=1,
        max_size=3,
    ),
)
def test_mutated_files_fail_only_with_assembly_file_error(tmp_path_factory, target, edits):
    edited, read, kwargs = target
    d = tmp_path_factory.mktemp("fuzz")
    for f in DATA.iterdir():
        shutil.copy(f, d / f.name)
    text = (DATA / edited).read_text()
    for where, insert, cut in edits:
        i = int(where * len(text))
        text = text[:i] + insert + text[i + cut :]
    (d / edited).write_text(text)
    try:
        a = read_assembly(d / read, **{k: d / v for k, v in kwargs.items()})
    except AssemblyFileError as exc:
        assert "\n" not in str(exc) and str(d) in str(exc)
    else:
        assert a.n_particles == 9 and a.n_contacts > 0


def test_cli_vtu_of_non_planar_network_skips_polygons(tmp_path, capsys):
    a = square_lattice(4, 4)
    crossing = dataclasses.replace(
        a,
        contacts=np.vstack([a.contacts, [[0, 5], [1, 4]]]),  # the two diagonals of a square
        shift=np.vstack([a.shift, [[0, 0], [0, 0]]]),
    )
    crossing.save(tmp_path / "c.npz")
    assert main(["convert", str(tmp_path / "c.npz"), str(tmp_path / "c.vtu")]) == 0
    assert "no polygons file" in capsys.readouterr().out
    assert not (tmp_path / "c_polygons.vtu").exists()
    assert [len(c.data) for c in meshio.read(tmp_path / "c.vtu").cells] == [16]
    assert [len(c.data) for c in meshio.read(tmp_path / "c_contacts.vtu").cells] == [34]
    with pytest.raises(TopologyError, match="cross"):
        write_assembly(crossing, tmp_path / "d.vtu", polygons=True)
    assert not (tmp_path / "d.vtu").exists()
