"""Hard input, round 3 (issue 20, items 2-6, 9, 15): valid input gives the right numbers.

Every expected value comes from an independent reason: the scale laws of the moduli
(lengths, stiffnesses), the additivity of the energies of networks that share no contact,
the leading order ``kt C1`` of a network rigid only through ``kt`` computed from the null
space of its normal-stretch matrix, the limit ``k_omega -> inf`` and the geometry of the
bonds.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

import granbounds as gb
from granbounds.errors import AssemblyError, FloppyNetworkError

ESTIMATES = (
    "uniform_strain", "local_upper", "exact_strain", "exact_stress", "local_lower",
    "uniform_stress",
)  # fmt: skip


def _values(result, names=None):
    """{(modulus, estimate): value} of the estimates given (None where refused)."""
    return {(k, e): getattr(m, e) for k, m in result.moduli.items() for e in (names or ESTIMATES)}


def _worst(values, reference, factor):
    """Largest ``|value / (factor reference) - 1|`` over the estimates both have."""
    worst = 0.0
    for key, v in values.items():
        ref = reference[key]
        assert (v is None) == (ref is None), key
        if v is not None:
            worst = max(worst, abs(v / (factor * ref) - 1.0))
    return worst


# -- item 4: interpenetrating spanning networks ------------------------------------------------
def _two_networks(a, b, offset):
    """``a`` and ``b`` (same cell) in one assembly, ``b`` translated by ``offset``: no contact
    joins them, and each spans the cell."""
    n = a.n_particles
    return gb.Assembly(
        box=a.box,
        x=np.vstack([a.x, b.x + offset]),
        r=np.concatenate([a.r, b.r]),
        contacts=np.vstack([a.contacts, b.contacts + n]),
        shift=np.vstack([a.shift, b.shift]),
        kn=a.kn,
        kt=a.kt,
        meta=a.meta,
    )


OFFSET = np.array([0.37, 0.21, 0.53])


@pytest.fixture(scope="module")
def network():
    return gb.random_network_3d(64, 7.0, seed=2)


@pytest.mark.parametrize("kt", [0.5, 0.0, 1e-15])
def test_two_copies_of_a_network_have_twice_its_moduli(network, kt):
    # the two networks share no contact: the energy of every field is the sum of theirs, and
    # of two copies twice one's, so every estimate doubles (the lower ones too: the best
    # admissible field splits the stress evenly between copies, half the complementary
    # energy); kt = 0 counts the floppy modes of both, kt = 1e-15 goes through the split solve
    two = _two_networks(network, network, OFFSET)
    one, both = gb.analyze(network, kt=kt), gb.analyze(two, kt=kt)
    assert both.n_particles == 2 * one.n_particles and both.removed.n_removed == 0
    assert both.removed.spanning_clusters == 2
    assert both.removed.to_dict()["kept"]["spanning_clusters"] == 2
    assert _worst(_values(both), _values(one), 2.0) < 1e-12
    assert both.refused == one.refused


def test_different_interpenetrating_networks_add_their_strain_moduli(network):
    # two different networks: the strain-controlled estimates (energies of displacement
    # fields, each network's own) are the sums of theirs
    other = gb.random_network_3d(64, 8.0, seed=5)
    both = gb.analyze(_two_networks(network, other, OFFSET))
    a, b = gb.analyze(network), gb.analyze(other)
    for name in both.moduli:
        for est in ("uniform_strain", "local_upper", "exact_strain"):
            expected = getattr(a.moduli[name], est) + getattr(b.moduli[name], est)
            assert getattr(both.moduli[name], est) == pytest.approx(expected, rel=1e-12)
        # the lower bounds still bound the exact stress-controlled modulus from below
        m = both.moduli[name]
        assert m.uniform_stress <= m.local_lower <= m.exact_stress * (1 + 1e-12)


def test_floppy_modes_of_two_networks_are_counted_besides_their_translations(network):
    # at kt = 0 a Gamma 4.5 network is floppy; two copies have twice its modes, counted
    # besides the translations of each (the pebble game keeps d pebbles a component)
    sparse = gb.random_network_3d(125, 4.5, seed=1)
    with pytest.raises(FloppyNetworkError) as one:
        gb.analyze(sparse, kt=0.0)
    with pytest.raises(FloppyNetworkError) as two:
        gb.analyze(_two_networks(sparse, sparse, OFFSET), kt=0.0)
    assert two.value.n_floppy == 2 * one.value.n_floppy > 0


def test_certified_bounds_of_two_copies_are_twice_one_networks(network):
    two = _two_networks(network, network, OFFSET)
    one, both = gb.certified_bounds(network, gap=1e-3), gb.certified_bounds(two, gap=1e-3)
    for name in ("K", "G"):
        for side in ("certified_lower", "certified_upper"):
            v1, v2 = one.moduli[name][side], both.moduli[name][side]
            assert v2 == pytest.approx(2 * v1, rel=1e-10)


@pytest.mark.parametrize("k_omega", [0.3, np.inf])
def test_two_rotating_networks_sum_and_say_why_no_lower_bound(network, k_omega):
    two = _two_networks(network, network, OFFSET)
    one, both = gb.analyze(network, k_omega=k_omega), gb.analyze(two, k_omega=k_omega)
    upper = ("uniform_strain", "local_upper", "exact_strain", "exact_stress")
    assert _worst(_values(both, upper), _values(one, upper), 2.0) < 1e-12
    assert set(both.refused) == {"local_lower", "uniform_stress"}
    assert "2 interpenetrating networks" in both.refused["local_lower"]


def test_cli_says_both_networks_are_kept(tmp_path, run_cli, network):
    path = tmp_path / "two.npz"
    _two_networks(network, network, OFFSET).save(path)
    code, out, err = run_cli("analyze", path, "-q")
    assert code == 0, err
    assert "kept: 2 interpenetrating networks" in out and "detached" not in out


# -- item 9: bonds a cell long in 3D -----------------------------------------------------------
def _lattice_with_long_bond(kind):
    """The 5 x 5 x 5 simple cubic lattice (spacing 1, radius 1/2, bonds 2 r long) with one bond
    a cell long: sphere 5 bonded to its own image along x, or contact 0 (0 -> 25, one step
    along x) sent to the far image of its partner (four steps back)."""
    a = gb.cubic_lattice(5)
    if kind == "own image":
        return gb.Assembly(
            box=a.box, x=a.x, r=a.r, contacts=np.vstack([a.contacts, [[5, 5]]]),
            shift=np.vstack([a.shift, [[1, 0, 0]]]),
        )  # fmt: skip
    shift = a.shift.copy()
    assert np.allclose(a.branch_vectors[0], [1.0, 0.0, 0.0])
    shift[0] = [-1, 0, 0]
    return gb.Assembly(box=a.box, x=a.x, r=a.r, contacts=a.contacts, shift=shift)


@pytest.mark.parametrize("kind", ["own image", "far image"])
def test_bond_a_cell_long_is_refused_with_count_and_worst(kind):
    a = _lattice_with_long_bond(kind)
    # |l| = 5 and 4 lattice spacings against r_p + r_q = 1: both within |l_k| <= L_k = 5
    with pytest.raises(AssemblyError, match=r"1 of \d+ bonds are longer than 3 \(r_p \+ r_q\)"):
        gb.analyze(a)
    with pytest.raises(AssemblyError, match="contact 0 .*shift \\[-1, 0, 0\\].* 4 \\(r_p"):
        gb.certified_bounds(_lattice_with_long_bond("far image"), gap=1e-2)
    # allowed, the bond is analysed: under E = I every bond of the uniform field stretches by
    # its own length, so K = w / 9 with w = sum kn l^2 / V: the lattice's 1/3 (375 unit bonds,
    # V = 125), plus 25/1125 for the bond to the own image (which also stays in balance: the
    # uniform field remains exact), plus (16 - 1)/1125 for contact 0 sent four steps back
    K = gb.analyze(a, allow_long_bonds=True).moduli["K"]
    if kind == "own image":
        assert K.exact_strain == pytest.approx(1.0 / 3.0 + 25.0 / 1125.0, rel=1e-12)
    else:
        assert K.uniform_strain == pytest.approx(1.0 / 3.0 + 15.0 / 1125.0, rel=1e-12)
        assert 1.0 / 3.0 < K.exact_strain < K.uniform_strain


def test_bond_of_three_radii_sums_is_accepted_and_the_readers_agree(tmp_path):
    from granbounds.exchange import read_any, write_assembly

    # a bond 3 (r_p + r_q) long is at the limit of the rule (accepted), as the readers of the
    # formats without image shifts accept it: the same rule for every format
    a = _lattice_with_long_bond("far image")
    a = gb.Assembly(box=a.box, x=a.x, r=a.r * 4.0 / 3.0, contacts=a.contacts, shift=a.shift)
    gb.analyze(a, kt=0.5)
    longer = gb.Assembly(box=a.box, x=a.x, r=a.r * 0.99, contacts=a.contacts, shift=a.shift)
    with pytest.raises(AssemblyError, match="longer than 3"):
        gb.analyze(longer)
    # minimum image: the far image is the near one in a LAMMPS file; with a radius too small
    # for even the near one, the reader refuses at the same ratio
    small = gb.Assembly(box=a.box, x=a.x, r=a.r * 0.2, contacts=a.contacts, shift=a.shift)
    files = write_assembly(small, tmp_path / "small.data")
    with pytest.raises(gb.AssemblyFileError, match="more than 3 \\(r_p \\+ r_q\\)"):
        read_any(files[0], allow_overlaps=True)


def test_existing_3d_data_pass_the_bond_length_rule():
    import glob
    import os

    from granbounds.core.bond_lengths import bond_length_ratios, check_bond_lengths

    data = os.path.join(os.path.dirname(__file__), "data")
    checked = []
    for path in sorted(glob.glob(os.path.join(data, "**", "*.*"), recursive=True)):
        try:
            a = gb.read_any(path).assembly
        except (gb.GranboundsError, ValueError):  # not an assembly file on its own
            continue
        if a.dim == 3:
            check_bond_lengths(a)
            checked.append(os.path.basename(path))
    assert len(checked) >= 12 and "packing.txt" in checked and "bpm_rotational.data" in checked
    for a in (gb.cubic_lattice(1), gb.cubic_lattice(3), gb.fcc_lattice(1), gb.fcc_lattice(2)):
        assert bond_length_ratios(a).max() == pytest.approx(1.0)  # touching spheres
        check_bond_lengths(a)
    # a sphere bonded to its own image is a lattice when the cell is one diameter
    assert gb.cubic_lattice(1).contacts.tolist() == [[0, 0]] * 3
    # random_network_3d declares its long bonds (up to 1.8 spacings, radii down to 0.2)
    r = gb.random_network_3d(1000, 12.0, seed=3)
    assert bond_length_ratios(r).max() > 3.0 and r.meta["allow_long_bonds"] is True
    check_bond_lengths(r)
    undeclared = gb.Assembly(box=r.box, x=r.x, r=r.r, contacts=r.contacts, shift=r.shift)
    with pytest.raises(AssemblyError, match="longer than 3"):
        check_bond_lengths(undeclared)


@pytest.mark.parametrize("ext", ["npz", "csv"])
def test_cli_long_bond_is_one_line_and_the_flag_allows_it(tmp_path, run_cli, ext):
    from granbounds.exchange import write_assembly

    a = _lattice_with_long_bond("far image")
    path = tmp_path / f"far.{ext}"
    if ext == "npz":
        a.save(path)
        box = ()
    else:
        write_assembly(a, path)
        box = ("--box", "5", "5", "5")
    code, out, err = run_cli("analyze", path, *box, "-q")
    assert code == 1 and "Traceback" not in err and len(err.strip().splitlines()) == 1, err
    assert "1 of 375 bonds are longer than 3 (r_p + r_q)" in err and "--allow-long-bonds" in err
    code, out, err = run_cli("analyze", path, *box, "-q", "--allow-long-bonds", "--json", "-")
    assert code == 0, err
    K = json.loads(out)["moduli"]["K"]["uniform_strain"]
    assert K == pytest.approx(1.0 / 3.0 + 15.0 / 1125.0, rel=1e-12)


# -- item 15: --k-omega 0 --kt 0 ---------------------------------------------------------------
@pytest.fixture(scope="module")
def sparse_3d():
    """A Gamma 3.5 3D network: floppy on central springs alone (Maxwell: 3N - 3 > M)."""
    return gb.random_network_3d(216, 3.5, seed=1)


@pytest.mark.parametrize("k_omega", [None, 0.0, 1.0])
def test_gamma_3_5_at_kt_0_is_floppy_not_unspanning(sparse_3d, k_omega):
    # central springs only: the centres have 3N - 3 - M zero modes at least (Maxwell's
    # count), with or without rotation (a normal spring does not feel a rotation)
    pruned, _ = sparse_3d.without_rattlers()
    maxwell = 3 * pruned.n_particles - 3 - pruned.n_contacts
    assert maxwell > 0
    with pytest.raises(FloppyNetworkError, match="floppy") as info:
        gb.analyze(sparse_3d, kt=0.0, k_omega=k_omega)
    assert "does not span" not in str(info.value)
    assert info.value.n_floppy >= maxwell


def test_gamma_3_5_at_k_omega_0_is_floppy(sparse_3d):
    # free rotations: 6 unknowns a particle, 3 constraints a contact, 6N - 3 - 3M > 0 zero
    # modes; the regularised solve cannot resolve the moduli (energy against stress 1.0)
    pruned, _ = sparse_3d.without_rattlers()
    maxwell = 6 * pruned.n_particles - 3 - 3 * pruned.n_contacts
    assert maxwell > 0
    with pytest.raises(FloppyNetworkError, match="floppy") as info:
        gb.analyze(sparse_3d, k_omega=0.0)
    assert info.value.n_floppy >= maxwell
    assert "stiffness ratio" not in str(info.value)


def test_cli_k_omega_0_kt_0_is_quiet_and_says_floppy(tmp_path, run_cli, sparse_3d):
    path = tmp_path / "sparse.npz"
    sparse_3d.save(path)
    code, out, err = run_cli("analyze", path, "--k-omega", "0", "--kt", "0", "-q")
    assert code == 1 and len(err.strip().splitlines()) == 1, err
    assert "floppy" in err and "does not span" not in err and "Warning" not in err
    rigid = tmp_path / "rigid.npz"
    gb.random_network_3d(216, 8.0, seed=3).save(rigid)
    code, out, err = run_cli("analyze", rigid, "--k-omega", "0", "--kt", "0", "-q")
    assert code == 0 and err == "", err


def test_cli_rotation_sweep_at_kt_0_writes_refused_bounds_as_empty(tmp_path, run_cli):
    import csv

    path = tmp_path / "fcc.npz"
    gb.fcc_lattice(2).save(path)
    out_dir = tmp_path / "rot"
    argv = ("rotation", path, "--kt", "0", "--points", "3", "--out", out_dir, "--no-plot", "-q")
    code, out, err = run_cli(*argv)
    assert code == 0 and "Traceback" not in err and "Warning" not in err, err
    rows = list(csv.DictReader(open(out_dir / "rotation.csv")))
    assert len(rows) == 3 and all(r["K_local_lower"] == "" for r in rows)
    # at kt = 0 no spring feels a rotation, and on a Bravais lattice the uniform field is
    # exact: the exact K equals the uniform bound at every k_omega
    assert all(
        float(r["K_exact_strain"]) == pytest.approx(float(r["K_uniform_strain"])) for r in rows
    )
    doc = json.loads(open(out_dir / "rotation.json").read())
    assert "kt = 0" in doc["refused_at_finite_k_omega"]["local_lower"]
    assert "no duality error" in out


# -- item 5: a resumed sweep over NaN and Infinity ---------------------------------------------
@pytest.mark.parametrize("bad", ["NaN", "Infinity", "-Infinity"])
def test_resumed_sweep_recomputes_a_point_file_with_non_finite_moduli(tmp_path, bad):
    import csv

    import granbounds.study.sweep as sweep

    gen, n = "random_network", 200
    grid = sweep.Grid(gammas=(4.0,), lambdas=(0.2, 0.6), n=n)
    first = sweep.run_sweep(grid, tmp_path, workers=0, generator=gen)
    path = sweep.point_path(tmp_path, gen, n, 4.0, 0, 0.6)
    record = json.loads(path.read_text())
    good = record["moduli"]["K"]["exact_strain"]
    # Python's json reads and writes NaN and Infinity: a file damaged into them parses
    text = path.read_text().replace(repr(good), bad, 1)
    assert bad in text and json.loads(text)["moduli"]["K"]["exact_strain"] != good
    path.write_text(text)
    notes = []
    res = sweep.run_sweep(grid, tmp_path, workers=0, generator=gen, progress=notes.append)
    assert len(res.damaged) == 1 and res.n_reused == 1
    assert f"K exact_strain is {float(bad)!r}, not a finite modulus" in res.damaged[0]
    assert any("recomputing" in e.name for e in notes if e.kind == "note")
    rows = list(csv.DictReader(open(tmp_path / "results.csv")))
    values = [float(v) for r in rows for k, v in r.items() if k.startswith("K_") and v]
    assert values and all(np.isfinite(values))
    again = [r for r in res.rows if r["lambda"] == 0.6][0]["moduli"]["K"]["exact_strain"]
    assert (
        again
        == good
        == [r for r in first.rows if r["lambda"] == 0.6][0]["moduli"]["K"]["exact_strain"]
    )


def test_cli_resume_over_a_nan_point_file(tmp_path, run_cli):
    import granbounds.study.sweep as sweep

    args = ["sweep", "--gamma", "4", "--lambda", "0.2,0.6", "--n", "200", "--out", tmp_path]
    args += ["--workers", "0", "--generator", "random_network"]
    assert run_cli(*args)[0] == 0
    path = sweep.point_path(tmp_path, "random_network", 200, 4.0, 0, 0.2)
    record = json.loads(path.read_text())
    record["moduli"]["G"]["local_lower"] = float("nan")
    path.write_text(json.dumps(record))  # json.dumps writes NaN
    code, out, err = run_cli(*args)
    assert code == 0 and "Traceback" not in err
    assert f"point file {path}: G local_lower is nan, not a finite modulus: recomputing it" in err
    assert "1 damaged point file(s) recomputed" in out
    text = (tmp_path / "results.csv").read_text()
    assert "nan" not in text.lower() and "inf" not in text.lower()


# -- item 6: k_omega above 1e10 kn R^2 ---------------------------------------------------------
@pytest.mark.parametrize("dim", [2, 3])
def test_k_omega_beyond_1e10_is_answered_by_the_rigid_couple_solution(dim):
    from granbounds.core.limits import couple_stiffness_unit

    a = gb.random_network(300, 4.5, seed=1) if dim == 2 else gb.random_network_3d(125, 7.0, seed=2)
    unit = couple_stiffness_unit(a.without_rattlers()[0])
    at_inf = gb.analyze(a, k_omega=np.inf)
    # the moduli approach their k_omega = inf values like M(k) = M_inf - b / k: Richardson
    # extrapolation of two finite solves gives M_inf independently of the rigid-couple solve
    m6, m8 = gb.analyze(a, k_omega=1e6 * unit), gb.analyze(a, k_omega=1e8 * unit)
    for scaled in (1e12, 1e200):
        res = gb.analyze(a, k_omega=scaled * unit)
        assert _values(res) == _values(at_inf)  # all six estimates, bit for bit
        note = res.diagnostics["k_omega_as_inf"]
        assert note["solved_at"] == "inf" and note["k_omega_scaled"] == pytest.approx(scaled)
        assert res.diagnostics["k_omega"] == scaled * unit
        assert "those of k_omega = inf" in note["note"]
        assert note["relative_difference"] == pytest.approx(0.75 / scaled)
    for name in at_inf.moduli:
        for est in ("exact_strain", "local_upper", "uniform_strain", "local_lower"):
            v6, v8 = getattr(m6.moduli[name], est), getattr(m8.moduli[name], est)
            extrapolated = v8 + (v8 - v6) / 99.0
            assert getattr(at_inf.moduli[name], est) == pytest.approx(extrapolated, rel=2e-9)
            # and the 1/k law with c <= 0.75 that the note states
            assert abs(v8 / getattr(at_inf.moduli[name], est) - 1) <= 0.75e-8


def test_cli_k_omega_beyond_1e10_prints_the_note(tmp_path, run_cli):
    path = tmp_path / "a.npz"
    gb.random_network(300, 4.5, seed=1).save(path)
    code, out, err = run_cli("analyze", path, "--k-omega", "1e15", "-q")
    assert code == 0, err
    assert "note: k_omega = 1e+15 is" in out and "those of k_omega = inf" in out
    code, out, err = run_cli("analyze", path, "--k-omega", "1e15", "-q", "--json", "-")
    assert json.loads(out)["diagnostics"]["k_omega_as_inf"]["solved_at"] == "inf"


# -- item 3: 3D networks rigid only through kt -------------------------------------------------
def _leading_order_stiffness(a):
    """``C1`` (9 x 9, unit loadings) of ``C = kt C1 + O(kt^2 / kn)``, dense and independent of
    the library's solvers: as ``kt / kn -> 0`` the normal springs become constraints
    ``n_c . Delta_c = 0`` (the network is floppy without kt: they can all be met) and the
    tangential energy is minimised on the null space of the normal-stretch matrix."""
    from scipy.linalg import null_space

    p, q = a.contacts.T
    n, m = a.n_particles, a.n_contacts
    l = a.branch_vectors
    nrm = l / np.linalg.norm(l, axis=1)[:, None]
    D = np.zeros((3 * m, 3 * n))  # relative displacements u_q - u_p, contact by contact
    for c in range(m):
        D[3 * c : 3 * c + 3, 3 * q[c] : 3 * q[c] + 3] += np.eye(3)
        D[3 * c : 3 * c + 3, 3 * p[c] : 3 * p[c] + 3] -= np.eye(3)
    N = np.einsum("ci,cij->cj", nrm, D.reshape(m, 3, 3 * n))  # the normal-stretch matrix
    T = np.zeros((3 * m, 3 * m))
    for c in range(m):
        T[3 * c : 3 * c + 3, 3 * c : 3 * c + 3] = np.eye(3) - np.outer(nrm[c], nrm[c])
    Z = null_space(N)
    fields = []
    for i in range(9):
        Bl = l @ np.eye(9)[i].reshape(3, 3).T  # B_i l_c
        u0 = np.linalg.lstsq(N, -(nrm * Bl).sum(axis=1), rcond=None)[0]
        assert np.abs(N @ u0 + (nrm * Bl).sum(axis=1)).max() < 1e-12  # constraints met
        r0 = T @ (Bl.ravel() + D @ u0)
        y = np.linalg.lstsq(T @ D @ Z, -r0, rcond=None)[0]
        fields.append(r0 + T @ D @ Z @ y)
    F = np.array(fields)
    return F @ F.T / np.prod(a.box)


@pytest.fixture(scope="module")
def weak_3d():
    """Gamma 4.5 spheres: floppy on central springs (3N - 3 > M), rigid only through kt."""
    a = gb.random_network_3d(64, 4.5, seed=2)
    return a, _leading_order_stiffness(a)


def test_leading_order_reference_is_approached_like_kt(weak_3d):
    a, C1 = weak_3d
    kt = 1e-6  # a Cholesky solve: C / kt = C1 + O(kt), the reference is not the answer itself
    err = np.abs(gb.analyze(a, kt=kt).stiffness_tensor / kt - C1).max() / np.abs(C1).max()
    assert 1e-7 < err < 1e-4


@pytest.mark.parametrize("kt", [1e-15, 1e-16, 1e-30])
def test_3d_network_rigid_only_through_kt_is_accurate(weak_3d, kt):
    # measured 5.7e-14, 5.7e-15, 6.9e-16: the O(kt) term, as at kt = 1e-6
    a, C1 = weak_3d
    res = gb.analyze(a, kt=kt)
    err = np.abs(res.stiffness_tensor / kt - C1).max() / np.abs(C1).max()
    assert err < 1e-12
    assert res.diagnostics["primal"]["solver"] == "split-superlu"
    assert res.diagnostics["weak_springs"]["rigid_only_through"] == "kt"
    assert res.diagnostics["accuracy"] < 1e-12 and res.diagnostics["bound_chain"]["holds"]


@pytest.mark.parametrize("k_omega", [0.3, np.inf, 0.0])
@pytest.mark.parametrize("kt", [1e-16, 0.0])
def test_rotating_network_with_kt_lost_is_refused_by_the_pebble_game(weak_3d, kt, k_omega):
    # kt <= eps kn vanishes next to kn in kn nn + kt (I - nn): the central network's floppy
    # modes (Maxwell: at least 3N - 3 - M) are counted before any factorisation
    a, _ = weak_3d
    with pytest.raises(FloppyNetworkError, match="pebble-game count") as info:
        gb.analyze(a, kt=kt, k_omega=k_omega)
    assert "involve no particle rotation" in str(info.value) and info.value.at_least
    if kt > 0:  # nothing pruned: the whole network's Maxwell count
        assert info.value.n_floppy >= 3 * a.n_particles - 3 - a.n_contacts


@pytest.mark.parametrize("k_omega", [0.3, np.inf])
def test_rotating_network_at_kt_1e_15_is_refused_by_the_accuracy_gate(weak_3d, k_omega):
    from granbounds.errors import SolverError

    a, _ = weak_3d
    with pytest.raises(SolverError, match="accurate only to .* at kt/kn = 1e-15"):
        gb.analyze(a, kt=1e-15, k_omega=k_omega)


def test_cli_3d_rigid_only_through_kt(tmp_path, run_cli, weak_3d):
    path = tmp_path / "weak.npz"
    weak_3d[0].save(path)
    code, out, err = run_cli("analyze", path, "--kt", "1e-15", "-q")
    assert code == 0 and "rigid only through kt" in out, err
    code, out, err = run_cli("analyze", path, "--kt", "1e-16", "--k-omega", "1", "-q")
    assert code == 1 and len(err.strip().splitlines()) == 1 and "pebble-game count" in err
    code, out, err = run_cli("analyze", path, "--kt", "0", "--k-omega", "inf", "-q")
    assert code == 1 and "non-rotating rotating" not in err


# -- item 2: 3D lower bounds in any units ------------------------------------------------------
def _ritz_inputs(a, kn):
    """What the 3D lower side projects, at the stiffness ``kn`` (kt = kn / 2): the
    minimum-norm fields of the unit stresses, the local-adjustment forces and the compliances."""
    from granbounds.core.tensors import unit_loadings
    from granbounds.network.particles import particle_network
    from granbounds.network.springs import contact_matrices
    from granbounds.network.statics import EquilibriumProjector

    a = a.with_stiffness(kn=kn, kt=0.5 * kn)
    net = particle_network(a)
    U = unit_loadings(3)
    forces = net.edge_duals(net.edge_values(U, net.local_adjustment(net.rhs(U))))
    p, q = a.contacts.T
    weights = np.full(a.n_contacts, kn)
    proj = EquilibriumProjector(a.n_particles, p, q, a.branch_vectors, a.volume, weights=weights)
    compliance = contact_matrices(a.normals, 1.0 / kn, 2.0 / kn)
    return proj.particular, proj.self_equilibrated_part(forces), forces, compliance


@pytest.mark.parametrize("kn", [1e-5, 1e5, 1e-200])
def test_ritz_lower_bound_does_not_depend_on_the_units(network, kn):
    # the same fields in other units: forces of the strain fields scale with kn, the
    # compliances with 1/kn, the fields of the unit stresses not at all; the best
    # equilibrated field is the same and its energy scales with 1/kn
    from granbounds.network.statics import field_energies, ritz_lower

    base, dirs, forces, comp = _ritz_inputs(network, 1.0)
    fields, T = ritz_lower(
        base, dirs, comp, network.volume, reference=field_energies(forces, comp, network.volume)
    )
    base_c, dirs_c, forces_c, comp_c = _ritz_inputs(network, kn)
    ref_c = field_energies(forces_c, comp_c, network.volume)
    fields_c, T_c = ritz_lower(base_c, dirs_c, comp_c, network.volume, reference=ref_c)
    np.testing.assert_allclose(fields_c, fields, rtol=0, atol=1e-12 * np.abs(fields).max())
    np.testing.assert_allclose(T_c * kn, T, rtol=1e-12)
    # and the Ritz step helps: below the minimum-norm fields' energy (the uniform_stress one)
    base_T = np.einsum("kca,cab,lcb->kl", base, comp, base) / network.volume
    assert np.trace(T) < 0.99 * np.trace(base_T)
    # directions of any size span the same fields (the default reference: the base's)
    for s in (1e-20, 1e20):
        fields_s, _ = ritz_lower(
            base,
            s * dirs,
            comp,
            network.volume,
            reference=s * s * field_energies(forces, comp, network.volume),
        )
        np.testing.assert_allclose(fields_s, fields, rtol=0, atol=1e-12 * np.abs(fields).max())


def _scaled(a, s):
    return gb.Assembly(
        box=a.box * s, x=a.x * s, r=a.r * s, contacts=a.contacts, shift=a.shift, kn=a.kn,
        kt=a.kt, meta=a.meta,
    )  # fmt: skip


@pytest.mark.parametrize("k_omega", [None, 0.3, np.inf])
def test_3d_moduli_scale_exactly_with_lengths_and_stiffnesses(network, k_omega):
    # moduli (force per area) x 1/s for lengths x s, x c for kn and kt x c; the couple
    # stiffness scales as kn L^2 (k_omega x c s^2); every estimate, to 1e-12
    ref = _values(gb.analyze(network, kn=1.0, kt=0.5, k_omega=k_omega))
    for s in (1e-150, 1e-100, 1e-20, 1e4, 1e100, 1e150):
        kw = None if k_omega is None else k_omega * s * s
        res = gb.analyze(_scaled(network, s), kn=1.0, kt=0.5, k_omega=kw)
        assert _worst(_values(res), ref, 1.0 / s) < 1e-12, s
    for c in (1e-300, 1e-5, 1e306):
        kw = None if k_omega is None else k_omega * c
        res = gb.analyze(network, kn=c, kt=0.5 * c, k_omega=kw)
        assert _worst(_values(res), ref, c) < 1e-12, c
    if k_omega is None:  # the local-adjustment lower bound stays above the uniform one
        res = gb.analyze(network, kn=1e-5, kt=5e-6)
        assert res.moduli["G"].local_lower > 1.01 * res.moduli["G"].uniform_stress


@pytest.mark.parametrize("k_omega", [None, 0.3])
def test_certified_bounds_at_kn_1e_5_reach_their_gap(network, k_omega):
    one = gb.certified_bounds(network, gap=1e-3, kn=1.0, kt=0.5, k_omega=k_omega)
    small = gb.certified_bounds(
        network, gap=1e-3, kn=1e-5, kt=5e-6, k_omega=None if k_omega is None else 1e-5 * k_omega
    )
    assert small.converged and one.converged
    for name in ("K", "G"):
        assert small.moduli[name]["gap"] <= 1e-3
        for side in ("certified_lower", "certified_upper"):
            assert small.moduli[name][side] == pytest.approx(
                1e-5 * one.moduli[name][side], rel=1e-9
            )


def test_moduli_outside_the_floating_point_range_are_refused(network):
    # kn / L = 1e-450 or 1e456: no double holds the moduli; a clear refusal, not 0 or inf
    from granbounds.errors import GranboundsError

    for s, c in ((1e150, 1e-300), (1e-150, 1e306)):
        with pytest.raises(GranboundsError, match="floating-point range"):
            gb.analyze(_scaled(network, s), kn=c, kt=0.5 * c)


def test_cli_scaled_3d_file_gives_the_scaled_moduli(tmp_path, run_cli, network):
    ref = gb.analyze(network, kn=1.0, kt=0.5).moduli["G"].local_lower
    for s in (1e-150, 1e150):
        path = tmp_path / f"s{s:g}.npz"
        _scaled(network, s).save(path)
        code, out, err = run_cli("analyze", path, "--kn", "1e-5", "--kt", "5e-6", "--json", "-")
        assert code == 0, err
        G = json.loads(out)["moduli"]["G"]["local_lower"]
        assert G == pytest.approx(ref * 1e-5 / s, rel=1e-12)


@pytest.mark.parametrize("kn", [1e-5, 1e5])
def test_3d_statistics_local_lower_forces_scale_with_kn(network, kn):
    # the statistics work in the units of the input: the force fields of a strain scale with
    # kn, the local-adjustment lower one too (it was the minimum-norm field at kn = 1e-5, 26 %
    # off, before the Ritz cut was scale-free)
    from granbounds.analysis.groups import contact_fields_3d

    E = np.diag([1.0, -1.0, 0.0])
    ref = contact_fields_3d(network.with_stiffness(kn=1.0, kt=0.5), E)["f"]
    f = contact_fields_3d(network.with_stiffness(kn=kn, kt=0.5 * kn), E)["f"]
    for kind in ("uniform", "exact", "local"):
        np.testing.assert_allclose(
            f[kind] / kn, ref[kind], rtol=0, atol=1e-12 * np.abs(ref[kind]).max()
        )
