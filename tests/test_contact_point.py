"""The shared contact point of rotating particles: ``radius-ratio`` and YADE's ``mid-gap``.

Expected values come from a dense solve built contact by contact from YADE's own formula
for the contact point (ScGeom: ``x_p + (R_p - delta/2) n``), from the identities of the
theory (a shared point: rigid rotations cost nothing, duality of the two networks, the bound
chain), and from YADE itself (``tests/data/yade/contact_point.py``, run with YADE 2023.02a).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import granbounds as gb
from granbounds.core.tensors import strain_moduli, voigt
from granbounds.errors import GranboundsError
from granbounds.network.particles import contact_fraction

YADE = Path(__file__).parent / "data" / "yade"


# -- a reference solve, contact by contact ----------------------------------------------------


def _cross(r):
    """[r]_x with [r]_x w = r x w (3D); in 2D the (2, 1) column of w -> w e_z x r."""
    if len(r) == 2:
        return np.array([[-r[1]], [r[0]]])  # e_z x r, times the scalar rotation
    return np.array([[0.0, -r[2], r[1]], [r[2], 0.0, -r[0]], [-r[1], r[0], 0.0]])


def _branch(a, c):
    p, q = a.contacts[c]
    return a.x[q] + a.shift[c] * a.box - a.x[p]


def yade_arms(a, c):
    """YADE's arms of contact ``c``: ScGeom's contact point ``x_p + (R_p - delta/2) n``
    seen from both centres (``delta = R_p + R_q - |l|``)."""
    p, q = a.contacts[c]
    l = _branch(a, c)
    length = np.linalg.norm(l)
    n = l / length
    delta = a.r[p] + a.r[q] - length
    arm_p = (a.r[p] - 0.5 * delta) * n
    return arm_p, arm_p - l  # from x_q (its image across the bond) to the same point


def dense_stiffness(a, k_omega, arms=yade_arms):
    """(n_sym, n_sym) stiffness on the symmetric unit strains (Voigt order: 11, 22, 33, 23,
    13, 12 in 3D with engineering shears; 11, 22, 12 in 2D) of rotating particles whose
    bonds act at ``arms``, by a dense least-squares solve, every contact block written out.

    Unknowns ``(u_p, omega_p)``; relative displacement at the contact point
    ``delta = E l + (u_q + omega_q x r_q) - (u_p + omega_p x r_p)``, force ``S delta``,
    couple ``k_omega (omega_q - omega_p)``.
    """
    d = a.dim
    r = 1 if d == 2 else 3
    b = d + r
    kn, kt = a.contact_stiffness()
    n_dof = b * a.n_particles
    K = np.zeros((n_dof, n_dof))
    if d == 2:
        pairs = ((0, 0, 1.0), (1, 1, 1.0), (0, 1, 0.5))
    else:
        pairs = ((0, 0, 1.0), (1, 1, 1.0), (2, 2, 1.0), (1, 2, 0.5), (0, 2, 0.5), (0, 1, 0.5))
    loads = []
    for i, j, v in pairs:
        E = np.zeros((d, d))
        E[i, j] += v
        E[j, i] += v if i != j else 0.0
        loads.append(E)
    blocks = []
    for c in range(a.n_contacts):
        p, q = a.contacts[c]
        l = _branch(a, c)
        n = l / np.linalg.norm(l)
        S = kn[c] * np.outer(n, n) + kt[c] * (np.eye(d) - np.outer(n, n))
        r_p, r_q = arms(a, c)
        B = np.zeros((d, 2 * b))  # delta from (u_p, omega_p, u_q, omega_q)
        B[:, :d] = -np.eye(d)
        B[:, d:b] = -_cross(r_p)
        B[:, b : b + d] = np.eye(d)
        B[:, b + d :] = _cross(r_q)
        R = np.zeros((r, 2 * b))  # rotation jump
        R[:, d:b] = -np.eye(r)
        R[:, b + d :] = np.eye(r)
        idx = np.r_[b * p : b * p + b, b * q : b * q + b]
        K[np.ix_(idx, idx)] += B.T @ S @ B + k_omega * R.T @ R
        blocks.append((idx, B, S, l))
    F = np.zeros((n_dof, len(loads)))
    for idx, B, S, l in blocks:
        for k, E in enumerate(loads):
            F[idx, k] -= B.T @ S @ (E @ l)
    X = np.linalg.lstsq(K, F, rcond=1e-10)[0]
    C = np.zeros((len(loads), len(loads)))
    for idx, B, S, l in blocks:
        delta = np.stack([B @ X[idx, k] + E @ l for k, E in enumerate(loads)])
        C += delta @ S @ delta.T
    # couples: (omega_q - omega_p) k_omega (omega_q - omega_p), from the same fields
    if k_omega:
        for c in range(a.n_contacts):
            p, q = a.contacts[c]
            jump = X[b * q + d : b * q + b] - X[b * p + d : b * p + b]
            C += k_omega * jump.T @ jump
    return C / a.volume


def voigt_sym(C, d):
    """The Voigt matrix of a flattened d^2 x d^2 stiffness (engineering shears)."""
    if d == 3:
        return voigt(C)
    idx = [0, 3, 1]  # 11, 22, 12
    return np.asarray(C)[np.ix_(idx, idx)]


@pytest.fixture(scope="module")
def gapped_2d():
    # random bonds across gaps (up to ~9 R) and overlaps of unequal disks
    return gb.random_network(40, 4.5, seed=3)


@pytest.fixture(scope="module")
def gapped_3d():
    a = gb.random_network_3d(27, 7.0, seed=2)
    # unequal radii, with bonds across gaps and overlaps
    rng = np.random.default_rng(5)
    import dataclasses

    return dataclasses.replace(a, r=a.r * rng.uniform(0.7, 1.3, a.n_particles))


# -- the point itself ---------------------------------------------------------------------------


@pytest.mark.parametrize("dim", [2, 3])
def test_mid_gap_is_the_middle_of_the_gap_and_the_arms_add_to_l(dim, gapped_2d, gapped_3d):
    a = gapped_2d if dim == 2 else gapped_3d
    p, q = a.contacts.T
    l = a.branch_vectors
    n = l / np.linalg.norm(l, axis=1)[:, None]
    xq = a.x[p] + l  # q's image across the bond
    surface_p, surface_q = a.x[p] + a.r[p][:, None] * n, xq - a.r[q][:, None] * n
    frac = contact_fraction(a, "mid-gap")
    point = a.x[p] + frac[:, None] * l
    # the middle of the two surfaces along the line of centres, gap or overlap
    assert np.allclose(point, 0.5 * (surface_p + surface_q), rtol=0, atol=1e-12)
    # the arms a l and -(1 - a) l reach the one point from both centres
    assert np.allclose(xq - (1 - frac)[:, None] * l, point, rtol=0, atol=1e-12)
    gaps = a.r[p] + a.r[q] - np.linalg.norm(l, axis=1)
    assert (gaps > 0).any() and (gaps < 0).any()  # overlaps and gaps both tested
    rr = contact_fraction(a, "radius-ratio")
    assert np.allclose(rr, a.r[p] / (a.r[p] + a.r[q]))
    assert np.abs(frac - rr).max() > 1e-2  # the two really differ here


def _touching_lattice(dim):
    """A square (cubic) lattice of alternating radii 0.3 and 0.7: every bond touches."""
    m = 4
    grid = np.stack(np.meshgrid(*[np.arange(m)] * dim, indexing="ij"), -1).reshape(-1, dim)
    r = np.where(grid.sum(axis=1) % 2 == 0, 0.3, 0.7)
    index = {tuple(g): i for i, g in enumerate(grid)}
    pairs = []
    for g in grid:
        for ax in range(dim):
            h = g.copy()
            h[ax] = (h[ax] + 1) % m
            pairs.append((index[tuple(g)], index[tuple(h)]))
    return gb.Assembly.from_pairs(
        grid.astype(float) + 0.5, r, np.array(pairs), np.full(dim, float(m)), kn=1.0, kt=0.4
    )


@pytest.mark.parametrize("dim", [2, 3])
def test_the_two_conventions_agree_for_touching_particles(dim):
    a = _touching_lattice(dim)
    p, q = a.contacts.T
    assert np.allclose(np.linalg.norm(a.branch_vectors, axis=1), a.r[p] + a.r[q])
    assert np.allclose(contact_fraction(a, "mid-gap"), a.r[p] / (a.r[p] + a.r[q]), atol=1e-15)
    one = gb.analyze(a, k_omega=0.3, contact_point="radius-ratio")
    two = gb.analyze(a, k_omega=0.3, contact_point="mid-gap")
    for name in one.moduli:
        for est in ("exact_strain", "exact_stress", "local_upper", "uniform_stress"):
            x, y = getattr(one.moduli[name], est), getattr(two.moduli[name], est)
            assert y == pytest.approx(x, rel=1e-12), (name, est)


def test_unknown_contact_point_is_refused(gapped_2d):
    with pytest.raises(GranboundsError, match="contact_point must be one of"):
        gb.analyze(gapped_2d, k_omega=1.0, contact_point="middle")
    with pytest.raises(GranboundsError, match="contact_point must be one of"):
        gb.certified_bounds(gapped_2d, k_omega=1.0, contact_point="yade")
    with pytest.raises(GranboundsError, match="contact_point must be one of"):
        contact_fraction(gapped_2d, "mid_gap")


# -- the kinematics: a dense solve at YADE's point ---------------------------------------------


@pytest.mark.parametrize("dim", [2, 3])
@pytest.mark.parametrize("k_omega", [0.0, 0.05])
def test_exact_moduli_at_mid_gap_match_a_dense_solve(dim, k_omega, gapped_2d, gapped_3d):
    a = gapped_2d if dim == 2 else gapped_3d
    pruned = a.without_rattlers()[0]
    expected = dense_stiffness(pruned, k_omega)
    res = gb.analyze(a, k_omega=k_omega, contact_point="mid-gap")
    got = voigt_sym(np.asarray(res.stiffness_tensor), dim)
    scale = np.abs(expected).max()
    assert np.abs(got - expected).max() < 1e-9 * scale
    # and the radius-ratio point is a different problem, which the comparison detects
    other = voigt_sym(
        np.asarray(gb.analyze(a, k_omega=k_omega, contact_point="radius-ratio").stiffness_tensor),
        dim,
    )
    assert np.abs(other - expected).max() > 1e-4 * scale


# -- the statics on the same point: duality, chain, exact lower bound -------------------------


def test_2d_moment_potentials_at_mid_gap_are_dual_to_the_particle_network(gapped_2d):
    res = gb.analyze(gapped_2d, k_omega=0.05, contact_point="mid-gap", dual_exact=True)
    assert res.diagnostics["bound_chain"]["holds"]
    assert res.diagnostics["contact_point"] == "mid-gap"
    assert res.diagnostics["duality_error"] < 1e-10
    for m in res.moduli.values():
        assert m.exact_stress == pytest.approx(m.exact_strain, rel=2e-2)


def test_mismatched_statics_would_break_duality(gapped_2d):
    # the duality above can fail: with the moment potentials at the other point the exact
    # polygon network is no longer the inverse of the particle network
    from granbounds.analysis.problem import Problem
    from granbounds.core.tensors import symmetric_basis
    from granbounds.network.exact import exact_solution
    from granbounds.planar.potentials import rotating_polygon_network

    k_omega = 0.05
    prob = Problem(gapped_2d, rotating=True, contact_point="mid-gap")
    S = symmetric_basis(2).reshape(3, 2, 2)  # orthonormal symmetric loadings
    primal = exact_solution(prob.primal, S, k_omega)
    C = prob.primal.energy(prob.primal.edge_values(S, primal.w), k_omega)
    errors = {}
    for cp in ("mid-gap", "radius-ratio"):
        dual = rotating_polygon_network(prob.pruned, prob.faces, cp)
        ex = exact_solution(dual, S, 1.0 / k_omega)
        D = dual.energy(dual.edge_values(S, ex.w), 1.0 / k_omega)
        errors[cp] = np.abs(C @ D - np.eye(3)).max()
    assert errors["mid-gap"] < 1e-9
    assert errors["radius-ratio"] > 1e-4


def test_3d_wrench_projection_at_mid_gap_is_exact_when_kt_equals_kn(gapped_3d):
    # with kt = kn the minimum-norm admissible wrench field is the exact one
    # (docs/theory/rotation.rst), only if the statics act at the kinematics' point
    res = gb.analyze(gapped_3d, kn=1.0, kt=1.0, k_omega=0.1, contact_point="mid-gap")
    assert res.diagnostics["bound_chain"]["holds"]
    for m in res.moduli.values():
        assert m.uniform_stress == pytest.approx(m.exact_stress, rel=1e-8)
    st = res.diagnostics["statics"]
    assert st["force_residual"] < 1e-10 and st["moment_residual"] < 1e-10


@pytest.mark.parametrize("dim", [2, 3])
def test_certified_bounds_at_mid_gap_bracket_the_exact_value(dim, gapped_2d, gapped_3d):
    a = gapped_2d if dim == 2 else gapped_3d
    k_omega = 0.05
    exact = gb.analyze(a, k_omega=k_omega, contact_point="mid-gap", dual_exact=False)
    other = gb.analyze(a, k_omega=k_omega, contact_point="radius-ratio", dual_exact=False)
    cert = gb.certified_bounds(a, gap=1e-6, k_omega=k_omega, contact_point="mid-gap")
    assert cert.diagnostics["contact_point"] == "mid-gap"
    outside = 0
    for name in ("K", "G"):
        lo, up = cert.moduli[name]["certified_lower"], cert.moduli[name]["certified_upper"]
        x = exact.moduli[name].exact_strain
        assert lo <= x * (1 + 1e-9) and x <= up * (1 + 1e-9), name
        y = other.moduli[name].exact_strain
        outside += not (lo <= y <= up)
    assert outside  # the other point's moduli are not in the bracket


# -- against YADE ------------------------------------------------------------------------------


def _yade_stiffness():
    rows = [
        line.split()
        for line in (YADE / "contact_point_yade.txt").read_text().splitlines()
        if line.strip() and not line.startswith("#")
    ]
    return np.array(rows, dtype=float)


def _from_voigt(V):
    """The flattened 9x9 stiffness of a Voigt matrix (engineering shear strains)."""
    pairs = ((0, 0), (1, 1), (2, 2), (1, 2), (0, 2), (0, 1))
    C = np.zeros((9, 9))
    for i, (a, b) in enumerate(pairs):
        for j, (c, d) in enumerate(pairs):
            for p, q in {(a, b), (b, a)}:
                for r, t in {(c, d), (d, c)}:
                    C[3 * p + q, 3 * r + t] = V[i, j]
    return C


def test_yade_quasi_static_moduli_are_those_of_the_mid_gap_point():
    # contact_point.py: YADE 2023.02a relaxed each strain to a force and torque residual of
    # 1e-10 of the mean contact force, near double precision's floor (~4e-11 here); its
    # Voigt entries are good to about 1e-6 of the largest, which bounds the tolerances
    from granbounds.exchange import read_any

    a = read_any(YADE / "contact_point.txt").assembly
    C_yade = _yade_stiffness()
    assert C_yade.shape == (6, 6)
    assert np.abs(C_yade - C_yade.T).max() < 1e-8 * np.abs(C_yade).max()  # an energy
    p, q = a.contacts.T
    gaps = (a.r[p] + a.r[q] - np.linalg.norm(a.branch_vectors, axis=1)) / a.r.mean()
    assert gaps.min() < -0.2 and gaps.max() > 0.2  # gaps and overlaps up to ~0.25 R
    yade = strain_moduli(_from_voigt(C_yade), 3)
    scale = np.abs(C_yade).max()
    diff, rel = {}, {}
    for cp in ("mid-gap", "radius-ratio"):
        res = gb.analyze(a, k_omega=0.0, contact_point=cp)
        diff[cp] = np.abs(voigt(np.asarray(res.stiffness_tensor)) - C_yade).max() / scale
        rel[cp] = {n: yade[n] / res.moduli[n].exact_strain - 1 for n in ("K", "G")}
    assert diff["mid-gap"] < 5e-6 and diff["radius-ratio"] > 5e-4
    assert abs(rel["mid-gap"]["K"]) < 1e-6 and abs(rel["mid-gap"]["G"]) < 5e-6
    assert rel["radius-ratio"]["G"] < -1e-3  # YADE's G is below the radius-ratio point's


def test_dense_solve_at_yade_point_matches_yade():
    # the reference solve above, on YADE's own packing and springs
    from granbounds.exchange import read_any

    a = read_any(YADE / "contact_point.txt").assembly
    C_yade = _yade_stiffness()
    assert np.abs(dense_stiffness(a, 0.0) - C_yade).max() < 5e-6 * np.abs(C_yade).max()


def test_yade_contact_point_of_two_rotating_spheres_is_mid_gap():
    # arms.py (YADE 2023.02a): one sphere turned, the others held, across a gap and an overlap
    rows = [
        line.split()
        for line in (YADE / "arms.txt").read_text().splitlines()
        if line.strip() and not line.startswith("#")
    ]
    assert len(rows) == 8
    r1, r2 = 0.5, 0.3
    for gap, ratcheting, who, kinematic, torque in rows:
        gap, kinematic, torque = float(gap), float(kinematic), float(torque)
        two = gb.Assembly(
            box=np.full(3, 4.0),
            x=np.array([[1.0, 2.0, 2.0], [1.0 + r1 + r2 + gap, 2.0, 2.0]]),
            r=np.array([r1, r2]),
            contacts=np.array([[0, 1]]),
            shift=np.zeros((1, 3), np.int64),
        )
        length = r1 + r2 + gap
        (a,) = contact_fraction(two, "mid-gap")
        arm = a * length if who == "a" else (1 - a) * length
        assert torque == pytest.approx(arm, abs=1e-9)  # the force acts at the mid-gap point
        if ratcheting == "False":
            assert kinematic == pytest.approx(arm, abs=1e-9)  # and is measured there
        else:  # YADE's default measures it at R_p n, -R_q n: no shared point
            assert kinematic == pytest.approx(r1 if who == "a" else r2, abs=1e-9)
            assert abs(kinematic - arm) > 0.04


def test_cli_contact_point_reaches_every_side(tmp_path, gapped_2d, capsys):
    import json

    from granbounds.cli import main

    path = tmp_path / "g.npz"
    gapped_2d.save(path)
    exact = {
        cp: gb.analyze(gapped_2d, k_omega=0.05, contact_point=cp).moduli["G"].exact_strain
        for cp in ("mid-gap", "radius-ratio")
    }
    argv = ["analyze", str(path), "--k-omega", "0.05", "--gap", "1e-5", "--json", "-", "-q"]
    assert main([*argv, "--contact-point", "mid-gap"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["diagnostics"]["contact_point"] == "mid-gap"
    assert doc["certified"]["diagnostics"]["contact_point"] == "mid-gap"
    g = doc["moduli"]["G"]
    assert g["exact_strain"] == pytest.approx(exact["mid-gap"], rel=1e-12)
    lo, up = g["certified_lower"] * (1 - 1e-12), g["certified_upper"] * (1 + 1e-12)
    assert lo <= exact["mid-gap"] <= up
    assert not lo <= exact["radius-ratio"] <= up
    # the default is the radius-ratio point, and the table names the point used
    assert main(["analyze", str(path), "--k-omega", "0.05", "-q"]) == 0
    out = capsys.readouterr().out
    assert "contact point radius-ratio (x_p + a l, a = R_p / (R_p + R_q))" in out
    assert f"{exact['radius-ratio']:.6f}" in out
    # rotation and dem take it too
    out_dir = tmp_path / "rot"
    argv = ["rotation", str(path), "--out", str(out_dir), "--points", "2", "--no-plot", "-q"]
    assert main([*argv, "--contact-point", "mid-gap"]) == 0
    assert "contact point mid-gap" in capsys.readouterr().out
    assert json.loads((out_dir / "rotation.json").read_text())["contact_point"] == "mid-gap"
    argv = ["dem", str(path), "--k-omega", "0.05", "--contact-point", "mid-gap", "--json", "-"]
    assert main([*argv, "-q"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["contact_point"] == "mid-gap"
    assert doc["moduli"]["G"]["exact_strain"] == pytest.approx(exact["mid-gap"], rel=1e-12)
    # a point that does not exist is a usage error naming the choices
    with pytest.raises(SystemExit) as exc:
        main(["analyze", str(path), "--contact-point", "middle"])
    assert exc.value.code == 2 and "radius-ratio" in capsys.readouterr().err
