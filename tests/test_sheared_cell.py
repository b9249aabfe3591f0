"""Sheared (triclinic) periodic cells: the cell as a matrix of cell vectors through the core.

Two independent checks: the same network described by two cell bases gives the same moduli
(a change of basis ``H' = H U``, ``U`` unimodular, changes the shifts, not one branch
vector), and a sheared copy of an assembly (positions and cell mapped by ``F``) matches a
dense solve built from the mapped branch vectors ``F l`` and the volume ``det(F) V``.
"""

import numpy as np
import pytest
from reference import dense_stiffness, sym_part

import granbounds as gb
from granbounds.core.assembly import Assembly
from granbounds.errors import AssemblyError, TopologyError


def rebased(a, U):
    """``a`` with the cell basis ``H U`` (``U`` integer, det 1): shifts ``U^-1 s``."""
    U = np.asarray(U)
    H = a.cell @ U
    shift = np.rint(np.linalg.solve(U, a.shift.T).T).astype(np.int64)
    return Assembly(
        box=H, x=a.x, r=a.r, contacts=a.contacts, shift=shift, kn=a.kn, kt=a.kt, fn=a.fn
    )


def sheared(a, F):
    """``a`` deformed homogeneously by ``F``: positions ``F x``, cell ``F H``."""
    F = np.asarray(F, float)
    return Assembly(
        box=F @ a.cell, x=a.x @ F.T, r=a.r, contacts=a.contacts, shift=a.shift, kn=a.kn,
        kt=a.kt,
    )  # fmt: skip


def rel(a, b):
    return float(np.abs(np.asarray(a) - np.asarray(b)).max() / np.abs(np.asarray(b)).max())


def same_moduli(r1, r2, tol=1e-12):
    for name, m in r2.moduli.items():
        for est, v in m.as_dict().items():
            w = r1.moduli[name].as_dict()[est]
            if v is None:
                assert w is None, (name, est)
            else:
                assert w == pytest.approx(v, rel=tol), (name, est)


U2 = [[1, 1], [0, 1]]
U3 = [[1, 1, 0], [0, 1, -1], [0, 0, 1]]


def test_a_change_of_cell_basis_changes_nothing_2d():
    a = gb.random_network(120, 5.0, seed=3)
    b = rebased(a, U2)
    assert b.is_sheared and b.area == pytest.approx(a.area, rel=1e-14)
    assert np.allclose(b.branch_vectors, a.branch_vectors, atol=1e-12)
    ra, rb = gb.analyze(a), gb.analyze(b)
    same_moduli(rb, ra)
    assert rel(rb.stiffness_tensor, ra.stiffness_tensor) < 1e-12
    assert rb.n_polygons == ra.n_polygons
    assert rb.diagnostics["duality_error"] < 1e-12
    # rotating particles and the projection lower side
    same_moduli(gb.analyze(b, k_omega=0.2), gb.analyze(a, k_omega=0.2))
    same_moduli(gb.analyze_3d(b), gb.analyze_3d(a))


def test_a_change_of_cell_basis_changes_nothing_3d():
    a = gb.random_network_3d(343, 7.0, seed=2)
    b = rebased(a, U3)
    ra, rb = gb.analyze(a), gb.analyze(b)
    same_moduli(rb, ra)
    same_moduli(gb.analyze(b, k_omega=0.5), gb.analyze(a, k_omega=0.5))


def test_certified_bounds_in_a_sheared_cell():
    a = gb.random_network(300, 5.0, seed=1)
    b = sheared(a, [[1.0, 0.4], [0.0, 1.0]])
    exact = gb.analyze(b)
    cert = gb.certified_bounds(b, gap=1e-4, rings=())
    for name in ("K", "G"):
        m = cert.moduli[name]
        assert m["certified_lower"] <= exact.moduli[name].exact_strain * (1 + 1e-12)
        assert exact.moduli[name].exact_strain <= m["certified_upper"] * (1 + 1e-12)
    b3 = sheared(gb.random_network_3d(216, 7.0, seed=1), [[1, 0.3, 0.1], [0, 1, 0.2], [0, 0, 1]])
    exact = gb.analyze(b3)
    cert = gb.certified_bounds(b3, gap=1e-3)
    m = cert.moduli["G"]
    assert (
        m["certified_lower"]
        <= exact.moduli["G"].exact_strain
        <= m["certified_upper"] * (1 + 1e-12)
    )


@pytest.mark.parametrize(
    "make, F",
    [
        (lambda: gb.random_network(60, 5.0, seed=7), [[1.0, 0.5], [0.0, 1.0]]),
        (lambda: gb.random_network(60, 5.0, seed=8), [[1.2, -0.3], [0.1, 0.9]]),
        (
            lambda: gb.random_network_3d(64, 7.0, seed=3),
            [[1.0, 0.4, -0.2], [0.0, 1.1, 0.3], [0.1, 0.0, 0.9]],
        ),
    ],
)
@pytest.mark.parametrize("k_omega", [None, 0.3])
def test_a_sheared_copy_matches_a_dense_solve_of_the_mapped_branches(make, F, k_omega):
    a = make()
    F = np.asarray(F)
    b = sheared(a, F)
    res = gb.analyze(b, k_omega=k_omega)
    ref = dense_stiffness(
        a, k_omega=k_omega, vectors=a.branch_vectors @ F.T, volume=np.linalg.det(F) * a.volume
    )
    assert rel(sym_part(res.stiffness_tensor), sym_part(ref)) < 1e-11


def test_sheared_files_round_trip_and_bad_cells_are_refused(tmp_path):
    b = sheared(gb.random_network(50, 5.0, seed=2), [[1.0, 0.3], [0.0, 1.0]])
    path = tmp_path / "sheared.npz"
    b.save(path)
    c = gb.Assembly.load(path)
    assert c.is_sheared and np.array_equal(c.box, b.box) and np.array_equal(c.x, b.x)
    assert gb.analyze(c).moduli["G"].as_dict() == gb.analyze(b).moduli["G"].as_dict()
    # a diagonal matrix is the rectangular cell
    d = Assembly(box=np.diag([2.0, 3.0]), x=[[0.1, 0.2]], r=[0.1], contacts=np.zeros((0, 2), int),
                 shift=np.zeros((0, 2), int))  # fmt: skip
    assert not d.is_sheared and d.box.tolist() == [2.0, 3.0]
    with pytest.raises(AssemblyError, match="left-handed"):
        Assembly(box=[[0.0, 1.0], [1.0, 0.0]], x=[[0.1, 0.2]], r=[0.1],
                 contacts=np.zeros((0, 2), int), shift=np.zeros((0, 2), int))  # fmt: skip
    with pytest.raises(AssemblyError, match="degenerate"):
        Assembly(box=[[1.0, 2.0], [1.0, 2.0]], x=[[0.1, 0.2]], r=[0.1],
                 contacts=np.zeros((0, 2), int), shift=np.zeros((0, 2), int))  # fmt: skip


def test_crossings_are_found_in_a_sheared_cell():
    # a square lattice with one diagonal in every square, plus one crossing diagonal,
    # described in a sheared basis
    lat = gb.square_lattice(4, 4)
    p = lat.contacts
    extra_a = [0, 5]  # (0,0)-(1,1)
    extra_b = [1, 4]  # (1,0)-(0,1): crosses the first
    contacts = np.vstack([p, extra_a, extra_b])
    shift = np.vstack([lat.shift, [0, 0], [0, 0]])
    a = Assembly(box=lat.box, x=lat.x, r=lat.r * 0.5, contacts=contacts, shift=shift)
    with pytest.raises(TopologyError, match="cross"):
        gb.analyze(a)
    with pytest.raises(TopologyError, match="cross"):
        gb.analyze(rebased(a, U2))


def test_sheared_assembly_reports_its_cell():
    b = sheared(gb.random_network(50, 5.0, seed=2), [[1.0, 0.3], [0.0, 1.0]])
    assert "box [" in repr(b)
    assert b.cell.shape == (2, 2) and b.area == pytest.approx(np.linalg.det(b.cell))


# -- files as LAMMPS writes them (tests/data/lammps/lammps_triclinic.in) ------------------

LAMMPS = __import__("pathlib").Path(__file__).parent / "data" / "lammps"


def simple_cubic_moduli(kn, kt):
    # a Bravais lattice: uniform strain exact; C11 = kn/a, C12 = 0, C44 = kt/(2a), a = 1
    return {"K": kn / 3, "G_pure_12": kn / 2, "G_simple_12": kt / 2}


def test_a_triclinic_lammps_data_file_and_dump():
    import warnings

    from granbounds.exchange import read_assembly

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        data = read_assembly(LAMMPS / "lammps_triclinic.data")
        dump = read_assembly(
            LAMMPS / "lammps_triclinic.dump", contacts=LAMMPS / "lammps_triclinic_bonds.dump"
        )
    H = [[4.0, 1.0, 1.0], [0.0, 3.0, -1.0], [0.0, 0.0, 3.0]]  # columns a, b, c
    for a in (data, dump):
        assert a.is_sheared and a.n_particles == 36 and a.n_contacts == 108
        np.testing.assert_array_equal(a.cell, H)
        assert a.volume == pytest.approx(36.0, rel=1e-15)
        # every bond is a unit step along an axis of the cubic lattice
        assert np.allclose(np.sort(np.abs(a.branch_vectors), axis=1), [0, 0, 1], atol=1e-12)
    res = gb.analyze(data)  # kn = 2K = 100 from 'Bond Coeffs # harmonic', kt = 0.5 kn
    for name, value in simple_cubic_moduli(100.0, 50.0).items():
        assert res.moduli[name].exact_strain == pytest.approx(value, rel=1e-12)
    res = gb.analyze(dump)
    for name, value in simple_cubic_moduli(1.0, 0.5).items():
        assert res.moduli[name].exact_strain == pytest.approx(value, rel=1e-12)


def test_a_sheared_assembly_through_a_lammps_data_file(tmp_path):
    from granbounds.errors import AssemblyFileError
    from granbounds.exchange import read_assembly, write_assembly

    a = sheared(gb.random_network_3d(64, 7.0, seed=4), [[1, 0.2, -0.1], [0, 1, 0.3], [0, 0, 1]])
    path = tmp_path / "a.data"
    write_assembly(a, path)
    assert "xy xz yz" in path.read_text()
    b = read_assembly(path, allow_overlaps=True)
    np.testing.assert_allclose(b.cell, a.cell, rtol=1e-15)
    np.testing.assert_allclose(b.branch_vectors, a.branch_vectors, rtol=0, atol=1e-12)
    # a cell that is not LAMMPS's restricted triclinic (lower-triangular entries) is refused
    c = sheared(gb.random_network_3d(64, 7.0, seed=4), [[1, 0, 0], [0.2, 1, 0], [0, 0, 1]])
    with pytest.raises(AssemblyFileError, match="restricted triclinic"):
        write_assembly(c, tmp_path / "c.data")
    # 2D: the tilt xy only
    d = sheared(gb.core.lattice.triangular_lattice(4, 4), [[1.0, 0.2], [0.0, 1.0]])
    write_assembly(d, tmp_path / "d.data")
    e = read_assembly(tmp_path / "d.data", allow_overlaps=True)
    np.testing.assert_allclose(e.cell, d.cell, rtol=1e-15)
    assert gb.analyze(e).moduli["G"].exact_strain == pytest.approx(
        gb.analyze(d).moduli["G"].exact_strain, rel=1e-12
    )


@pytest.mark.parametrize("suffix", [".txt", ".dump"])
def test_sheared_assemblies_through_yade_and_dump_files(tmp_path, suffix):
    from granbounds.exchange import read_assembly, write_assembly

    a = sheared(gb.random_network_3d(64, 7.0, seed=5), [[1, 0.25, 0.1], [0, 1, -0.2], [0, 0, 1]])
    path = tmp_path / f"a{suffix}"
    written = write_assembly(a, path)
    text = path.read_text()
    assert ("# box:" in text) if suffix == ".txt" else ("BOX BOUNDS xy xz yz" in text)
    contacts = written[1] if len(written) > 1 else None
    b = read_assembly(path, contacts=contacts, allow_overlaps=True)
    np.testing.assert_allclose(b.cell, a.cell, rtol=1e-15, atol=1e-15)
    np.testing.assert_allclose(b.branch_vectors, a.branch_vectors, rtol=0, atol=1e-12)


def test_a_yade_file_in_a_sheared_cell_given_by_its_hsize(tmp_path, capsys):
    # YADE prints O.cell.hSize row by row (its columns are the cell vectors): --box takes the
    # 9 numbers, and '# cell:' in the file too
    from granbounds.cli import main
    from granbounds.exchange import write_assembly

    a = sheared(gb.random_network_3d(64, 7.0, seed=5), [[1, 0.25, 0.1], [0, 1, -0.2], [0, 0, 1]])
    path = tmp_path / "y.txt"
    write_assembly(a, path)
    lines = path.read_text().splitlines()
    lines = [ln for ln in lines if not ln.startswith("# box:")]
    path.write_text("\n".join(lines) + "\n")
    rows = " ".join(repr(float(v)) for v in a.cell.ravel())
    argv = ["analyze", str(path), "--allow-overlaps", "--json", "-", "--box", *rows.split()]
    assert main(argv) == 0
    import json

    doc = json.loads(capsys.readouterr().out)
    assert doc["moduli"]["G"]["exact_strain"] == pytest.approx(
        gb.analyze(a).moduli["G"].exact_strain, rel=1e-12
    )
    path.write_text(f"# cell: {rows}\n" + "\n".join(lines) + "\n")
    assert main(["analyze", str(path), "--allow-overlaps"]) == 0


def test_pair_statistics_refuse_a_sheared_cell_and_plots_draw_it(tmp_path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from granbounds.errors import GranboundsError
    from granbounds.plot.assembly import plot_assembly, view

    b = sheared(gb.random_network(200, 5.0, seed=2), [[1.0, 0.5], [0.0, 1.0]])
    with pytest.raises(GranboundsError, match="rectangular cell"):
        gb.correlations(b)
    # the region drawn is the cell's bounding box, with the cell outlined
    lo, hi = view(b.box)
    H = b.cell
    assert np.allclose(lo, [0, 0]) and np.allclose(hi, [H[0, 0] + H[0, 1], H[1, 1]])
    fig, ax = plt.subplots()
    plot_assembly(b, ax=ax)
    assert ax.get_xlim() == pytest.approx((lo[0], hi[0]))
    assert any(line.get_linestyle() == "--" for line in ax.lines)
    plt.close(fig)


def test_a_random_network_made_in_a_sheared_cell():
    # the periodic Delaunay triangulation of points uniform in the sheared cell: 3N edges
    # (a triangulation of the torus), planar, and the same statistics as in a square
    H = np.array([[17.3, 6.0], [0.0, 17.3]])
    tri = gb.planar.triangulation.random_network(300, 6.0, seed=3, box=H)
    assert tri.is_sheared and tri.n_contacts == 3 * 300
    tri.check_planar()
    b = gb.planar.triangulation.random_network(300, 5.0, seed=3, box=H)
    res = gb.analyze(b)
    assert res.diagnostics["bound_chain"]["holds"] and res.n_polygons > 0
    # Euler on the torus: N - M + F = 0
    assert b.without_rattlers()[0].n_particles - res.n_contacts + res.n_polygons == 0


def test_deformed_is_the_affine_image():
    a = gb.random_network_3d(64, 7.0, seed=3)
    F = np.array([[1.0, 0.4, -0.2], [0.0, 1.1, 0.3], [0.1, 0.0, 0.9]])
    b = a.deformed(F)
    np.testing.assert_allclose(b.branch_vectors, a.branch_vectors @ F.T, atol=1e-12)
    assert b.volume == pytest.approx(np.linalg.det(F) * a.volume, rel=1e-14)
    assert not a.deformed(np.diag([2.0, 1.0, 0.5])).is_sheared
    with pytest.raises(AssemblyError, match="left-handed"):
        a.deformed(np.diag([-1.0, 1.0, 1.0]))
