"""Contact forces in the moduli: the geometric (prestress) term, its refusals and reports.

Independent references: closed forms of Bravais lattices under isotropic compression
(derived by hand below), a dense Hessian built contact by contact from the energy (with
and without particle rotation), and identities (frictionless rotation, rigid couples).
"""

import math

import numpy as np
import pytest

import granbounds as gb
from granbounds.core.assembly import Assembly
from granbounds.core.lattice import cubic_lattice, fcc_lattice, square_lattice
from granbounds.errors import PrestressError, UnbalancedError, UnstableError

# -- helpers -------------------------------------------------------------------------------


def with_forces(a, fn, kt=None, kn=None):
    """``a`` with contact forces ``fn`` (scalar or (M,)) and optionally other springs."""
    m = a.n_contacts
    return Assembly(
        box=a.box, x=a.x, r=a.r, contacts=a.contacts, shift=a.shift,
        kn=a.kn if kn is None else kn, kt=a.kt if kt is None else kt,
        fn=np.broadcast_to(np.asarray(fn, dtype=float), (m,)).copy(),
    )  # fmt: skip


def lengths(a):
    return np.sqrt(np.einsum("md,md->m", a.branch_vectors, a.branch_vectors))


def self_stress(a):
    """A balanced set of contact forces: the projection of all-ones onto the states of
    self-stress (null space of the equilibrium matrix), scaled to mean 1."""
    n, d = a.n_particles, a.dim
    A = np.zeros((n * d, a.n_contacts))
    for c, (p, q) in enumerate(a.contacts):
        A[d * q : d * q + d, c] += a.normals[c]
        A[d * p : d * p + d, c] -= a.normals[c]
    _, s, Vt = np.linalg.svd(A)
    null = Vt[(s > 1e-10 * s.max()).sum() :]
    f = null.T @ (null @ np.ones(a.n_contacts))
    return f / f.mean()


def voigt_3d(C):
    """C11, C12, C44 of a cubic 3D stiffness on flattened components."""
    T = np.asarray(C).reshape(3, 3, 3, 3)
    sym = 0.25 * (T + T.transpose(1, 0, 2, 3) + T.transpose(0, 1, 3, 2) + T.transpose(1, 0, 3, 2))
    return sym[0, 0, 0, 0], sym[0, 0, 1, 1], sym[1, 2, 1, 2]


def cross_matrix(l):
    """``X`` with ``X w = l x w`` (2D: ``w`` about the normal of the plane)."""
    if len(l) == 2:
        return np.array([[l[1]], [-l[0]]])  # l x (w e_z) = w (l_y, -l_x)
    return np.array([[0, -l[2], l[1]], [l[2], 0, -l[0]], [-l[1], l[0], 0]])


def dense_stiffness(a, k_omega=None, prestress=True):
    """(d^2, d^2) ``(D - Xi^T H^+ Xi) / V`` built contact by contact from the energy.

    Unknowns ``z = [u_1 (w_1), ..., u_N (w_N), E]``; per contact the relative displacement
    at the contact point, the rotation jump and the centres' relative displacement, with
    the springs, the couple and the geometric stiffness ``-(fn/r)(I - nn)``.
    """
    d, n = a.dim, a.n_particles
    r_ = d * (d - 1) // 2 if k_omega is not None else 0
    b = d + r_
    size = b * n + d * d
    Q = np.zeros((size, size))
    kn, kt = a.contact_stiffness()
    fn = a.fn if (a.fn is not None and prestress) else np.zeros(a.n_contacts)
    for c, (p, q) in enumerate(a.contacts):
        l = a.branch_vectors[c]
        r = np.linalg.norm(l)
        nv = l / r
        P_perp = np.eye(d) - np.outer(nv, nv)
        S = kn[c] * np.outer(nv, nv) + kt[c] * P_perp
        G = -(fn[c] / r) * P_perp
        El = np.zeros((d, d * d))  # E l as a linear map of flattened E
        for i in range(d):
            El[i, i * d : i * d + d] = l
        centre = np.zeros((d, size))
        centre[:, b * q : b * q + d] += np.eye(d)
        centre[:, b * p : b * p + d] -= np.eye(d)
        centre[:, b * n :] = El
        if k_omega is None:
            Q += centre.T @ (S + G) @ centre
            continue
        arm = a.r[p] / (a.r[p] + a.r[q])
        X = cross_matrix(l)
        point = centre.copy()
        point[:, b * p + d : b * p + b] += arm * X
        point[:, b * q + d : b * q + b] += (1 - arm) * X
        jump = np.zeros((r_, size))
        jump[:, b * q + d : b * q + b] += np.eye(r_)
        jump[:, b * p + d : b * p + b] -= np.eye(r_)
        Q += point.T @ S @ point + k_omega * jump.T @ jump + centre.T @ G @ centre
    H, Xi, D = Q[: b * n, : b * n], Q[: b * n, b * n :], Q[b * n :, b * n :]
    return (D - Xi.T @ np.linalg.pinv(H, rcond=1e-12) @ Xi) / a.volume


def sym_part(C):
    d = int(round(math.sqrt(len(C))))
    T = np.asarray(C).reshape(d, d, d, d)
    S = 0.25 * (T + T.transpose(1, 0, 2, 3) + T.transpose(0, 1, 3, 2) + T.transpose(1, 0, 3, 2))
    return S.reshape(d * d, d * d)


def rel(a, b):
    return float(np.abs(np.asarray(a) - np.asarray(b)).max() / np.abs(np.asarray(b)).max())


# -- closed forms --------------------------------------------------------------------------


@pytest.mark.parametrize("f", [0.0, 0.01, 0.05])
def test_simple_cubic_under_compression(f):
    # every particle a centre of symmetry: the uniform field is exact.  Per particle three
    # contacts along the axes (r = a, volume a^3), A_ijkl = (1/V) sum K_ik l_j l_l with
    # K = kn nn + (kt - f/a)(I - nn): C11 = kn/a, C12 = 0, C44 = (kt - f/a)/(2a)
    a_, kn, kt = 1.3, 2.0, 0.7
    lat = with_forces(cubic_lattice(3, spacing=a_, kn=kn, kt=kt), f)
    res = gb.analyze(lat)
    C11, C12, C44 = voigt_3d(res.stiffness_tensor)
    assert C11 == pytest.approx(kn / a_, rel=1e-12)
    assert abs(C12) < 1e-12 * kn
    assert C44 == pytest.approx((kt - f / a_) / (2 * a_), rel=1e-12)
    # the pressure of the forces: sigma = -(1/V) sum f r n n = -(f/a^2) I
    if f:
        assert res.diagnostics["prestress"]["pressure"] == pytest.approx(f / a_**2, rel=1e-12)


@pytest.mark.parametrize("f", [0.0, 0.02, 0.1])
def test_fcc_under_compression(f):
    # six contacts per particle along (1, +-1, 0)/sqrt2 and permutations, r = a/sqrt2,
    # volume a^3/4; with kt' = kt - f/r the sums over the contacts give
    # C11 = (2/a)(kn + kt'), C12 = (kn - kt')/a, C44 = (kn + kt')/a
    # (kt' = 0: the Cauchy relation C12 = C44 of central forces)
    R, kn, kt = 0.5, 1.0, 0.4
    lat = with_forces(fcc_lattice(2, radius=R, kn=kn, kt=kt), f)
    a_ = 2 * math.sqrt(2) * R
    kt_ = kt - f / (2 * R)
    C11, C12, C44 = voigt_3d(gb.analyze(lat).stiffness_tensor)
    assert C11 == pytest.approx(2 * (kn + kt_) / a_, rel=1e-12)
    assert C12 == pytest.approx((kn - kt_) / a_, rel=1e-12)
    assert C44 == pytest.approx((kn + kt_) / a_, rel=1e-12)


def test_fcc_frictionless_under_compression_and_its_wave_moduli():
    # kt = 0: the lower bounds are refused (every contact block indefinite), the exact
    # moduli still follow the closed form, and K_wave = K + 2p/3, G_wave = G - p/2 with
    # p = -tr(sigma)/3 = (1/(3 V_p)) sum over a particle's 6 contacts of f r
    R, kn, f = 0.5, 1.0, 0.01
    lat = with_forces(fcc_lattice(2, radius=R, kn=kn, kt=0.0), f)
    res = gb.analyze(lat)
    a_, kt_ = 2 * math.sqrt(2) * R, -f / (2 * R)
    C11, C12, C44 = voigt_3d(res.stiffness_tensor)
    assert C11 == pytest.approx(2 * (kn + kt_) / a_, rel=1e-12)
    assert C44 == pytest.approx((kn + kt_) / a_, rel=1e-12)
    assert set(res.refused) >= {"local_lower", "uniform_stress"}
    assert "indefinite" in res.refused["local_lower"]
    p = 6 * f * (2 * R) / (3 * a_**3 / 4)  # (1/(d V_p)) sum over a particle's contacts
    ps = res.diagnostics["prestress"]
    assert ps["pressure"] == pytest.approx(p, rel=1e-12)
    K, G = res.moduli["K"].exact_strain, res.moduli["G"].exact_strain
    assert K == pytest.approx((C11 + 2 * C12) / 3, rel=1e-12)
    assert G == pytest.approx((C11 - C12 + 3 * C44) / 5, rel=1e-12)
    assert ps["K_wave"] == pytest.approx(K + 2 * p / 3, rel=1e-12)
    assert ps["G_wave"] == pytest.approx(G - p / 2, rel=1e-12)


@pytest.mark.parametrize("f", [0.0, 0.03])
def test_square_lattice_under_compression(f):
    # 2D: two contacts per particle (r = a, area a^2): C11 = kn, C12 = 0, C_1212 = kt'/2
    a_, kn, kt = 0.8, 1.5, 0.6
    lat = with_forces(square_lattice(4, 4, spacing=a_, kn=kn, kt=kt), f)
    T = sym_part(gb.analyze(lat).stiffness_tensor).reshape(2, 2, 2, 2)
    assert T[0, 0, 0, 0] == pytest.approx(kn, rel=1e-12)
    assert abs(T[0, 0, 1, 1]) < 1e-12
    assert T[0, 1, 0, 1] == pytest.approx((kt - f / a_) / 2, rel=1e-12)


def test_lattice_held_only_by_friction_it_lacks_is_unstable():
    # a simple cubic lattice under compression without tangential springs has transverse
    # modes of negative energy -f/a |Delta_t|^2: refused as unstable, with the count
    lat = with_forces(cubic_lattice(3, kn=1.0, kt=0.0), 0.01)
    with pytest.raises(UnstableError, match="negative eigenvalue") as info:
        gb.analyze(lat)
    assert info.value.n_negative > 0
    # without the prestress the same springs are floppy, not unstable
    with pytest.raises(gb.errors.FloppyNetworkError):
        gb.analyze(lat, prestress=False)


# -- a dense Hessian, contact by contact ---------------------------------------------------


@pytest.fixture(scope="module")
def loaded_2d():
    a = gb.random_network(40, 5.0, seed=4)
    return with_forces(a, 0.01 * self_stress(a), kt=1.0)


@pytest.fixture(scope="module")
def loaded_3d():
    a = gb.random_network_3d(64, 8.0, seed=2)
    return with_forces(a, 0.02 * self_stress(a), kt=0.3)


@pytest.mark.parametrize("which", ["loaded_2d", "loaded_3d"])
def test_prestressed_moduli_equal_a_dense_hessian(which, request):
    a = request.getfixturevalue(which)
    res = gb.analyze(a)
    assert rel(sym_part(res.stiffness_tensor), sym_part(dense_stiffness(a))) < 1e-12
    plain = gb.analyze(a, prestress=False)
    ref = sym_part(dense_stiffness(a, prestress=False))
    assert rel(sym_part(plain.stiffness_tensor), ref) < 1e-12
    # the forces change the moduli by much more than the tolerance
    assert rel(sym_part(res.stiffness_tensor), sym_part(plain.stiffness_tensor)) > 1e-4


@pytest.mark.parametrize("which", ["loaded_2d", "loaded_3d"])
@pytest.mark.parametrize("k_omega", [0.0, 0.05, 2.0])
def test_rotating_prestressed_moduli_equal_a_dense_hessian(which, k_omega, request):
    a = request.getfixturevalue(which)
    res = gb.analyze(a, k_omega=k_omega)
    ref = sym_part(dense_stiffness(a, k_omega=k_omega))
    assert rel(sym_part(res.stiffness_tensor), ref) < 1e-11
    # with rotation the lower side is refused, with the reason
    assert "rotating particles" in res.refused["local_lower"]


def test_frictionless_rotation_changes_nothing(loaded_2d):
    # kt = 0: a rotation moves the contact point across the normal only, which no spring
    # resists; the couples act on the rotations alone: the same moduli as without rotation
    a = with_forces(loaded_2d, 0.1 * loaded_2d.fn, kt=0.0)  # small enough to be stable
    plain = gb.analyze(a)
    for k_omega in (0.0, 0.4):
        rot = gb.analyze(a, k_omega=k_omega)
        for name in ("K", "G"):
            assert rot.moduli[name].exact_strain == pytest.approx(
                plain.moduli[name].exact_strain, rel=1e-12
            )


def test_rigid_couples_held_at_no_rotation_are_the_non_rotating_moduli(loaded_3d):
    rot = gb.analyze(loaded_3d, k_omega=np.inf)
    plain = gb.analyze(loaded_3d)
    held = rot.diagnostics["non_rotating_exact_strain"]
    for name in ("K", "G"):
        assert held[name] == pytest.approx(plain.moduli[name].exact_strain, rel=1e-12)


# -- which bounds hold ---------------------------------------------------------------------


def test_lower_bounds_hold_where_every_contact_block_is_definite(loaded_2d):
    # kt = 1 against fn/|l| < 0.4: every block positive definite, the whole chain
    # with the prestressed springs, the dual solved exactly, and C D = I
    res = gb.analyze(loaded_2d)
    assert not res.refused
    assert res.diagnostics["bound_chain"]["holds"]
    assert res.diagnostics["duality_error"] < 1e-12
    assert res.diagnostics["prestress"]["indefinite_contacts"] == 0
    # the 3D projection gives its own lower bounds on the same assembly
    res3 = gb.analyze_3d(loaded_2d)
    for name in ("K", "G"):
        m, m3 = res.moduli[name], res3.moduli[name]
        assert m3.local_lower <= m.exact_stress * (1 + 1e-12)
        assert m3.exact_strain == pytest.approx(m.exact_strain, rel=1e-12)


def test_lower_bounds_refused_exactly_where_a_block_turns_indefinite(loaded_2d):
    from granbounds.core.prestress import geometric_stiffness

    g = geometric_stiffness(loaded_2d)
    kt = np.where(g > 0, 1.5 * g, 0.1)  # a tensile contact's block is definite anyway
    assert (g > 0)[[7, 11]].all()
    res = gb.analyze(with_forces(loaded_2d, loaded_2d.fn, kt=kt))
    assert "local_lower" not in res.refused
    kt[7] = g[7] * 0.999  # one contact's block indefinite
    kt[11] = g[11]  # one exactly singular (kt - fn/|l| = 0)
    res = gb.analyze(with_forces(loaded_2d, loaded_2d.fn, kt=kt))
    assert res.moduli["K"].local_lower is None and res.moduli["G"].uniform_stress is None
    assert (
        f"make 2 of {loaded_2d.n_contacts} contact stiffnesses indefinite"
        in (res.refused["local_lower"])
    )
    assert res.diagnostics["prestress"]["indefinite_contacts"] == 2


def test_without_prestress_the_numbers_are_those_of_the_springs_bit_for_bit(loaded_2d):
    bare = Assembly(
        box=loaded_2d.box, x=loaded_2d.x, r=loaded_2d.r, contacts=loaded_2d.contacts,
        shift=loaded_2d.shift, kn=loaded_2d.kn, kt=loaded_2d.kt,
    )  # fmt: skip
    a, b = gb.analyze(loaded_2d, prestress=False), gb.analyze(bare)
    for name in a.moduli:
        assert a.moduli[name].as_dict() == b.moduli[name].as_dict()
    assert np.array_equal(a.stiffness_tensor, b.stiffness_tensor)
    assert "prestress" not in a.diagnostics
    # forces that are all zero are no prestress either
    z = gb.analyze(with_forces(bare, 0.0))
    assert "prestress" not in z.diagnostics
    assert z.moduli["G"].as_dict() == b.moduli["G"].as_dict()


# -- the state given -----------------------------------------------------------------------


def test_unbalanced_forces_refused_warned_or_allowed(loaded_2d):
    rng = np.random.default_rng(0)
    noisy = loaded_2d.fn * (1 + 1e-2 * rng.standard_normal(loaded_2d.n_contacts))
    with pytest.raises(UnbalancedError, match="out of balance"):
        gb.analyze(with_forces(loaded_2d, noisy))
    res = gb.analyze(with_forces(loaded_2d, noisy), allow_unbalanced=True)
    assert res.diagnostics["prestress"]["force_imbalance"] > 1e-3
    assert "warning" in res.diagnostics["prestress"]
    slightly = loaded_2d.fn * (1 + 1e-5 * rng.standard_normal(loaded_2d.n_contacts))
    res = gb.analyze(with_forces(loaded_2d, slightly))
    assert 1e-6 < res.diagnostics["prestress"]["force_imbalance"] < 1e-3
    assert "not an equilibrium" in res.diagnostics["prestress"]["warning"]
    assert "warning" not in gb.analyze(loaded_2d).diagnostics["prestress"]


def test_forces_between_non_spherical_particles_refused(loaded_2d):
    normals = loaded_2d.normals.copy()
    turn = np.array([[np.cos(0.1), -np.sin(0.1)], [np.sin(0.1), np.cos(0.1)]])
    normals[3] = turn @ normals[3]
    a = Assembly(
        box=loaded_2d.box, x=loaded_2d.x, r=loaded_2d.r, contacts=loaded_2d.contacts,
        shift=loaded_2d.shift, normal=normals, kn=1.0, kt=1.0, fn=loaded_2d.fn,
    )  # fmt: skip
    with pytest.raises(PrestressError, match="not along the branch"):
        gb.analyze(a, allow_unbalanced=True)
    gb.analyze(a, prestress=False)  # the springs alone are fine


def test_units_scale_exactly_with_forces(loaded_2d):
    # lengths by 2^-40 and stiffness by 2^30: forces by 2^-10, moduli and stress by 2^30
    s, k = 2.0**-40, 2.0**30
    a = loaded_2d
    scaled = Assembly(
        box=a.box * s, x=a.x * s, r=a.r * s, contacts=a.contacts, shift=a.shift,
        kn=k, kt=k, fn=a.fn * s * k,
    )  # fmt: skip
    r0, r1 = gb.analyze(a), gb.analyze(scaled)
    for name in r0.moduli:
        assert r1.moduli[name].exact_strain == k * r0.moduli[name].exact_strain
    p0, p1 = r0.diagnostics["prestress"], r1.diagnostics["prestress"]
    assert p1["pressure"] == k * p0["pressure"]
    assert p1["G_wave"] == k * p0["G_wave"]


# -- the command line ----------------------------------------------------------------------


def test_cli_reports_the_forces_and_drops_them_on_request(loaded_2d, tmp_path, capsys):
    import json

    from granbounds.cli import main

    path = tmp_path / "loaded.npz"
    loaded_2d.save(path)
    assert main(["analyze", str(path)]) == 0
    out = capsys.readouterr().out
    assert "contact forces: pressure" in out and "K_wave" in out
    assert main(["analyze", str(path), "--json", "-"]) == 0
    doc = json.loads(capsys.readouterr().out)
    ps = doc["diagnostics"]["prestress"]
    res = gb.analyze(loaded_2d)
    assert ps["G_wave"] == res.diagnostics["prestress"]["G_wave"]
    assert doc["moduli"]["G"]["exact_strain"] == res.moduli["G"].exact_strain
    assert main(["analyze", str(path), "--no-prestress", "--json", "-"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert "prestress" not in doc["diagnostics"]
    plain = gb.analyze(loaded_2d, prestress=False)
    assert doc["moduli"]["G"]["exact_strain"] == plain.moduli["G"].exact_strain


def test_cli_refuses_unstable_and_unbalanced_states_in_one_line(tmp_path, capsys):
    from granbounds.cli import main

    path = tmp_path / "sc.npz"
    with_forces(cubic_lattice(3, kn=1.0, kt=0.0), 0.01).save(path)
    assert main(["analyze", str(path)]) != 0
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "mechanically unstable" in err[0]
    a = gb.random_network(40, 5.0, seed=4)
    f = 0.01 * self_stress(a) * (1 + 0.1 * np.random.default_rng(1).standard_normal(a.n_contacts))
    with_forces(a, f, kt=1.0).save(path)
    assert main(["analyze", str(path)]) != 0
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--allow-unbalanced" in err[0]
    assert main(["analyze", str(path), "--allow-unbalanced"]) == 0
    assert "warning: the contact forces are out of balance" in capsys.readouterr().out


@pytest.mark.parametrize("g", [0.0, 0.2, 0.3, 0.3333, 0.34, 0.5])
def test_triangular_lattice_under_compression_and_its_threshold(g):
    # three contact directions at 60 degrees, spacing 1 (area sqrt3/2 a particle), kt = 0,
    # force f = g: sum n n n n = 3/8 (dd + dd + dd), sum n n = 3/2 d, so
    # C = (2/sqrt3) [3/8 (kn + g)(I x I + 2 I_sym) - 3/2 g I_sym]:
    # K = sqrt3/2 kn (no change), G = sqrt3/4 (kn - g), p = sqrt3 g, and
    # G_wave = G - p/2 = sqrt3/4 (kn - 3 g): long transverse waves soften to zero at
    # g = kn/3, beyond which the lattice is unstable even at fixed cell
    from granbounds.core.lattice import triangular_lattice

    a = with_forces(triangular_lattice(6, 4, kn=1.0, kt=0.0), g)
    if g > 1 / 3:
        with pytest.raises(UnstableError):
            gb.analyze(a)
        return
    res = gb.analyze(a)
    assert res.moduli["K"].exact_strain == pytest.approx(math.sqrt(3) / 2, rel=1e-12)
    assert res.moduli["G"].exact_strain == pytest.approx(math.sqrt(3) / 4 * (1 - g), rel=1e-12)
    if g:
        ps = res.diagnostics["prestress"]
        assert ps["pressure"] == pytest.approx(math.sqrt(3) * g, rel=1e-12)
        assert ps["G_wave"] == pytest.approx(math.sqrt(3) / 4 * (1 - 3 * g), rel=1e-9, abs=1e-12)


# -- jax-md's athermal moduli (tests/data/prestress, made with jax-md; see its README) -----

DATA = __import__("pathlib").Path(__file__).parent / "data" / "prestress"
REFERENCE = sorted(DATA.glob("*.npz"))


def reference(path):
    z = np.load(path, allow_pickle=False)
    return gb.Assembly.load(path), z


@pytest.mark.parametrize("path", REFERENCE, ids=lambda p: p.stem)
def test_moduli_equal_jax_md_with_and_without_prestress(path):
    a, z = reference(path)
    d = a.dim
    res = gb.analyze(a)
    assert res.removed.n_removed == 0  # the files hold no rattler
    assert rel(sym_part(res.stiffness_tensor), z["C_jaxmd"].reshape(d * d, -1)) < 1e-12
    assert res.moduli["K"].exact_strain == pytest.approx(float(z["K"]), rel=1e-12)
    assert res.moduli["G"].exact_strain == pytest.approx(float(z["G"]), rel=1e-9, abs=1e-14)
    plain = gb.analyze(a, prestress=False)
    assert rel(sym_part(plain.stiffness_tensor), z["C_noprestress"].reshape(d * d, -1)) < 1e-12
    ps = res.diagnostics["prestress"]
    assert ps["pressure"] == pytest.approx(float(z["pressure"]), rel=1e-11)
    assert rel(ps["wave_tensor"], z["B_wave"].reshape(d * d, -1)) < 1e-12
    # stable at fixed cell (the files' Hessians have no negative eigenvalue); the relaxed
    # stiffness's own verdict on the cell's shape agrees with the eigenvalues of B_wave
    negative_b = int(json_meta(z)["B_wave_mandel_min_eig"] < 0)
    assert (ps["negative_modes_at_pressure"] > 0) == bool(negative_b)
    assert ps["unstable"] == (bool(negative_b) or float(z["G_wave"]) < 0)
    # frictionless contacts: no lower bound
    assert "indefinite" in res.refused["local_lower"]


def json_meta(z):
    import json

    return json.loads(str(z["meta"]))


@pytest.mark.parametrize(
    "path", [p for p in REFERENCE if "fd_dstress" in np.load(p).files], ids=lambda p: p.stem
)
def test_wave_tensor_is_the_finite_difference_of_the_relaxed_stress(path):
    # F = I +- 1e-6 E applied to the cell, particles relaxed by Newton, Cauchy stress
    # differenced (compression positive, jax-md's sign): d stress = -B : E to O(eps^2)
    a, z = reference(path)
    d = a.dim
    B = np.array(gb.analyze(a).diagnostics["prestress"]["wave_tensor"])
    E = z["fd_strains"].reshape(len(z["fd_strains"]), -1)
    predicted = -(E @ B.T)
    measured = z["fd_dstress"].reshape(len(E), -1)
    assert rel(predicted, measured) < 3e-8
    # the stiffness alone, without the stress terms of B, misses by percents
    C = sym_part(gb.analyze(a).stiffness_tensor)
    assert rel(-(E @ C.T), measured) > 1e-2
    assert d in (2, 3)


def test_table_says_unstable_for_a_packing_unstable_to_shear(capsys):
    from granbounds.cli import main

    path = DATA / "h2d_n64_p1e-04.npz"
    assert main(["analyze", str(path)]) == 0
    out = capsys.readouterr().out
    assert "UNSTABLE" in out and "G_wave is negative" in out
    assert main(["analyze", str(path), "--json", "-"]) == 0
    doc = __import__("json").loads(capsys.readouterr().out)
    assert doc["diagnostics"]["prestress"]["unstable"] is True
    assert doc["diagnostics"]["prestress"]["G_wave"] < 0


# -- certified bounds ----------------------------------------------------------------------


def test_certified_bounds_with_prestress_bracket_the_exact_moduli(loaded_2d, loaded_3d):
    for a in (loaded_2d, loaded_3d):
        exact = gb.analyze(a)
        cert = gb.certified_bounds(a, gap=1e-4, rings=())
        for name in ("K", "G"):
            m = cert.moduli[name]
            assert m["certified_lower"] <= exact.moduli[name].exact_strain * (1 + 1e-12)
            assert exact.moduli[name].exact_strain <= m["certified_upper"] * (1 + 1e-12)
            assert m["gap"] < 1e-4
        plain = gb.certified_bounds(a, gap=1e-4, rings=(), prestress=False)
        g = plain.moduli["G"]["certified_upper"]
        assert cert.moduli["G"]["certified_upper"] < g  # the compression softens the shear


def test_certified_bounds_refused_without_a_lower_bound(loaded_2d):
    from granbounds.analysis.certificates import CertificationError

    frictionless = with_forces(loaded_2d, 0.1 * loaded_2d.fn, kt=0.0)
    with pytest.raises(CertificationError, match="indefinite"):
        gb.certified_bounds(frictionless, gap=1e-3)
    for k_omega in (0.3, np.inf):
        with pytest.raises(CertificationError, match="rotating particles"):
            gb.certified_bounds(loaded_2d, gap=1e-3, k_omega=k_omega)
    gb.certified_bounds(loaded_2d, gap=1e-2, k_omega=0.3, prestress=False, rings=())


def test_every_entry_point_takes_the_forces(loaded_2d, loaded_3d):
    from granbounds.analysis.rotation import exact_moduli, sweep_k_omega

    G = gb.analyze(loaded_2d).moduli["G"].exact_strain
    assert exact_moduli(loaded_2d)["G"] == pytest.approx(G, rel=1e-12)
    assert exact_moduli(loaded_2d, prestress=False)["G"] != pytest.approx(G, rel=1e-6)
    rot = gb.analyze(loaded_2d, k_omega=0.5).moduli["G"].exact_strain
    assert exact_moduli(loaded_2d, k_omega=0.5)["G"] == pytest.approx(rot, rel=1e-12)
    assert gb.analyze_rotating(loaded_2d, 0.5).moduli["G"].exact_strain == rot
    swept = sweep_k_omega(loaded_2d, [0.5, 2.0])
    assert swept[0].moduli["G"].exact_strain == pytest.approx(rot, rel=1e-14)
    r3 = gb.analyze_rotating_3d(loaded_3d, 0.5)
    assert "prestress" in r3.diagnostics
    assert gb.analyze_rotating_3d(loaded_3d, 0.5, prestress=False).moduli["G"].exact_strain != (
        r3.moduli["G"].exact_strain
    )
