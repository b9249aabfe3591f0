"""Packings at a pressure (granbounds.core.pressurised): pressure, force balance recomputed
independently, no rattlers, contacts = overlapping pairs, determinism, bad input.

The independent checks find the overlapping pairs with a periodic k-d tree and the forces
from the contact law, from the file's arrays only (not from the stored ``fn``).
"""

import numpy as np
import pytest
from scipy.spatial import cKDTree

from granbounds import Assembly, GranboundsError
from granbounds.cli import main
from granbounds.core.contact_laws import contact_law
from granbounds.core.pressurised import REDUCED_PRESSURE_RANGE, generate_pressurised
from granbounds.errors import GranboundsError as Base

E_STAR_1 = {"young": 2.0, "poisson": 0.0}  # E* = E / (2 (1 - nu^2)) = 1

#: (dim, n, law, parameters, reduced pressure): harmonic and Hertz, 2D and 3D, from the
#: high end of the range to near jamming, small n so that each runs in about a second
CASES = [
    (2, 80, "harmonic", {}, 1e-2),
    (2, 80, "harmonic", {}, 1e-6),
    (2, 80, "hertz", E_STAR_1, 1e-3),
    (2, 80, "hertz", E_STAR_1, 1e-7),
    (3, 80, "harmonic", {}, 1e-3),
    (3, 80, "harmonic", {}, 1e-7),
    (3, 80, "hertz", E_STAR_1, 1e-2),
    (3, 80, "hertz", E_STAR_1, 1e-6),
    (3, 80, "hertz-mindlin", {"young": 70e9, "poisson": 0.2}, 1e-5),
]


def case_id(case):
    dim, n, name, _params, reduced = case
    return f"{dim}D-{name}-{reduced:g}"


def make(dim, n, name, params, reduced, radius=1.0, seed=1):
    law = contact_law(name, **params)
    pressure = reduced * law.pressure_unit(2.0 * radius, dim)
    return (
        generate_pressurised(n, pressure, name, dim=dim, radius=radius, seed=seed, **params),
        law,
        pressure,
    )


@pytest.fixture(scope="module", params=CASES, ids=case_id)
def packing(request):
    dim, n, name, params, reduced = request.param
    a, law, pressure = make(dim, n, name, params, reduced)
    return a, law, pressure


def overlapping_pairs(a):
    """Every overlapping pair (minimum image, cells far wider than two radii)."""
    tree = cKDTree(a.x, boxsize=a.box)
    pairs = tree.query_pairs(2.0 * a.r.max(), output_type="ndarray")
    d = a.x[pairs[:, 1]] - a.x[pairs[:, 0]]
    d -= a.box * np.round(d / a.box)
    length = np.linalg.norm(d, axis=1)
    delta = a.r[pairs].sum(axis=1) - length
    on = delta > 0
    return pairs[on], d[on], length[on], delta[on]


def balance(n, pairs, d, length, fn):
    """Net force on every particle (+fn n on the second of a pair, -fn n on the first)."""
    g = (fn / length)[:, None] * d
    net = np.zeros((n, d.shape[1]))
    np.add.at(net, pairs[:, 0], -g)
    np.add.at(net, pairs[:, 1], g)
    return np.linalg.norm(net, axis=1)


def float_floor(a, kn):
    """Force resolution of positions in float64: kn ulp(L), the overlaps being resolved to
    ulp(L) of the cell side."""
    return np.spacing(a.box.max()) * kn.max()


def test_pressure_within_one_percent(packing):
    a, _law, pressure = packing
    l = a.branch_vectors
    achieved = np.sum(a.fn * np.linalg.norm(l, axis=1)) / (a.dim * a.volume)
    assert achieved == pytest.approx(pressure, rel=1e-2)
    assert a.meta["pressure"] == pytest.approx(achieved, rel=1e-12)
    assert a.meta["target_pressure"] == pressure


def test_stored_forces_balance_every_particle(packing):
    a, _law, _p = packing
    pairs, d, length, _delta = overlapping_pairs(a)
    # the stored fn belong to the stored contacts: order them as the k-d tree's pairs
    keys = {tuple(sorted(c)): i for i, c in enumerate(a.contacts.tolist())}
    order = np.array([keys[tuple(sorted(pq))] for pq in pairs.tolist()])
    residual = balance(a.n_particles, pairs, d, length, a.fn[order])
    assert residual.max() < 1e-12 * a.fn.mean()
    assert a.meta["residual_force"]["max"] < 1e-12


def test_law_forces_from_positions_balance_to_the_float_floor(packing):
    a, law, _p = packing
    pairs, d, length, delta = overlapping_pairs(a)
    fn, kn, _kt = law.evaluate(delta, a.r[pairs[:, 0]], a.r[pairs[:, 1]])
    residual = balance(a.n_particles, pairs, d, length, fn) / fn.mean()
    floor = float_floor(a, kn) / fn.mean()
    assert residual.max() < max(1e-12, 100.0 * floor)
    # the meta's figure, from the file's branch vectors (these are minimum-image ones: the
    # same to round-off, so the same floor, not the same digits)
    law_max = a.meta["residual_force"]["law_max"]
    assert law_max < max(1e-12, 100.0 * floor)
    assert 1 / 3 < residual.max() / law_max < 3 or law_max < 1e-12
    # the stored forces are the law's, changed by no more than that floor
    state = law.state(a)
    assert np.abs(a.fn - state.fn).max() < max(1e-12 * fn.mean(), 100.0 * float_floor(a, kn))


def test_contacts_are_the_overlapping_pairs_without_rattlers(packing):
    a, law, _p = packing
    pairs, _d, _length, _delta = overlapping_pairs(a)
    assert {tuple(sorted(c)) for c in a.contacts.tolist()} == {tuple(p) for p in pairs.tolist()}
    assert a.degree.min() >= a.dim + 1
    assert np.all(a.fn > 0)
    state = law.state(a)
    assert state.n_open == 0
    np.testing.assert_array_equal(a.kn, state.kn)
    np.testing.assert_array_equal(a.kt, state.kt)
    assert a.meta["coordination_number"] == pytest.approx(2 * a.n_contacts / a.n_particles)
    assert a.meta["rattlers_removed"] == a.meta["n"] - a.n_particles
    assert a.meta["contact_law"]["name"] == law.name
    assert a.meta["contact_law"]["units"]
    # jammed frictionless packings are isostatic or above: M >= d (N - 1) + 1
    assert a.n_contacts >= a.dim * (a.n_particles - 1) + 1


def test_file_round_trip(packing, tmp_path):
    a, _law, _p = packing
    path = tmp_path / "p.npz"
    a.save(path)
    b = Assembly.load(path)
    for name in ("x", "r", "contacts", "shift", "kn", "kt", "fn"):
        np.testing.assert_array_equal(getattr(b, name), getattr(a, name))
    assert b.meta == a.meta


def test_high_pressure_law_residual_below_1e_12_directly():
    # where the overlaps are large enough for float64 (p ~ 1e-2), even the law's forces
    # recomputed from the positions balance to 1e-12
    a, law, _p = make(2, 80, "harmonic", {}, 1e-2)
    pairs, d, length, delta = overlapping_pairs(a)
    fn, _kn, _kt = law.evaluate(delta, a.r[pairs[:, 0]], a.r[pairs[:, 1]])
    assert balance(a.n_particles, pairs, d, length, fn).max() < 1e-12 * fn.mean()


def test_glass_beads_in_si_units():
    # 3D glass beads, E = 70 GPa, nu = 0.2, mean radius 0.1 mm, 100 kPa
    a = generate_pressurised(
        60, 1e5, "hertz-mindlin", dim=3, radius=1e-4, seed=2, young=70e9, poisson=0.2
    )
    assert a.meta["pressure"] == pytest.approx(1e5, rel=1e-2)
    assert a.r.mean() == pytest.approx(1e-4, rel=0.2)
    np.testing.assert_allclose(a.kt / a.kn, 2 * (1 - 0.2) / (2 - 0.2), rtol=1e-12)
    # a force is about p R^2 = 1e-3 N
    assert 1e-4 < a.fn.mean() < 1e-2
    assert a.meta["contact_law"] == {
        "name": "hertz-mindlin",
        "young": 70e9,
        "poisson": 0.2,
        "units": contact_law("hertz-mindlin", young=1.0, poisson=0.0).units,
    }


def test_same_seed_same_bits(tmp_path):
    blobs = []
    for i, seed in enumerate((3, 3, 4)):
        path = tmp_path / f"a{i}.npz"
        generate_pressurised(40, 1e-4, "hertz", dim=2, seed=seed, **E_STAR_1).save(path)
        blobs.append(path.read_bytes())
    assert blobs[0] == blobs[1] and blobs[0] != blobs[2]


@pytest.mark.parametrize(
    "kwargs, error, message",
    [
        ({"contact_law": "linear"}, GranboundsError, "gives no forces"),
        ({"contact_law": "hertz", "young": 1.0}, GranboundsError, "'poisson' is required"),
        (
            {"contact_law": "hertz-mindlin", "young": 1.0, "poisson": 0.2},
            GranboundsError,
            "law of spheres",
        ),
        ({"pressure": 1.0}, GranboundsError, "in reduced units"),
        ({"pressure": 1e-12}, GranboundsError, "in reduced units"),
        ({"pressure": -1e-3}, GranboundsError, "pressure must be a finite number > 0"),
        ({"pressure": float("nan")}, GranboundsError, "pressure must be a finite number > 0"),
        ({"n": 5}, GranboundsError, "n must be an integer >= 10"),
        ({"radius": 0.0}, GranboundsError, "radius must be a finite number > 0"),
        ({"dim": 4}, GranboundsError, "dim must be 2 or 3"),
        ({"dim": 3, "aspect": 2.0}, GranboundsError, "aspect must be 1 in 3D"),
        ({"seed": -1}, GranboundsError, "seed must be an integer >= 0"),
        ({"cv": 5.0, "n": 12}, GranboundsError, "too large for the cell"),
    ],
)
def test_bad_parameters(kwargs, error, message):
    args = {"n": 40, "pressure": 1e-3, "contact_law": "harmonic", **kwargs}
    n, pressure = args.pop("n"), args.pop("pressure")
    with pytest.raises(error, match=message) as info:
        generate_pressurised(n, pressure, **args)
    assert isinstance(info.value, Base) and "\n" not in str(info.value)


def test_reduced_pressure_range_is_what_the_docs_say():
    lo, hi = REDUCED_PRESSURE_RANGE
    assert lo <= 1e-7 and hi >= 1e-2


# -- the command line -----------------------------------------------------------------------
def test_cli_pressure(tmp_path, capsys):
    out = tmp_path / "p.npz"
    args = ["generate", "--n", "60", "--pressure", "1e-4", "--contact-law", "hertz"]
    args += ["--young", "2", "--poisson", "0", "--dim", "3", "--seed", "5", "-q", "-o", str(out)]
    assert main(args) == 0
    captured = capsys.readouterr()
    assert captured.out.startswith(f"wrote {out}: ") and "hertz law" in captured.out
    state = captured.err.strip().splitlines()
    assert len(state) == 1 and state[0].startswith("z ") and "residual force" in state[0]
    a = Assembly.load(out)
    assert a.fn is not None and a.meta["pressure"] == pytest.approx(1e-4, rel=1e-2)
    assert a.meta["seed"] == 5 and a.dim == 3


def test_cli_pressure_default_law_and_radius(tmp_path, capsys):
    out = tmp_path / "h.npz"
    args = ["generate", "--n", "40", "--pressure", "1e-5", "--radius", "0.5", "-q"]
    assert main(args + ["-o", str(out)]) == 0
    a = Assembly.load(out)
    assert a.meta["contact_law"]["name"] == "harmonic"
    assert a.meta["mean_radius"] == 0.5
    # harmonic pressure unit eps / D^d with D = 1: the reduced pressure is the pressure
    assert a.meta["reduced_pressure"] == pytest.approx(1e-5, rel=1e-2)


@pytest.mark.parametrize(
    "args, message",
    [
        (["--gamma", "4", "--pressure", "1e-3"], "exclude each other"),
        ([], "give --gamma"),
        (["--gamma", "4", "--young", "1"], "--young goes with --pressure"),
        (["--gamma", "4", "--radius", "2"], "--radius goes with --pressure"),
        (["--pressure", "1e-3", "--contact-law", "hertz"], "needs --young and --poisson"),
        (["--pressure", "1e-3", "--young", "1"], "not harmonic"),
        (
            ["--pressure", "1e-3", "--contact-law", "hertz", "--young", "1", "--poisson", "0.6"],
            "--poisson must be in",
        ),  # fmt: skip
        (
            ["--pressure", "1e-3", "--contact-law", "hertz", "--young", "-1", "--poisson", "0.2"],
            "--young must be a finite number > 0",
        ),  # fmt: skip
        (
            [
                "--pressure",
                "1e-3",
                "--contact-law",
                "hertz-mindlin",
                "--young",
                "1",
                "--poisson",
                "0.2",
            ],
            "use --dim 3",
        ),  # fmt: skip
        (["--pressure", "0"], "--pressure must be a finite number > 0"),
        (["--pressure", "inf"], "--pressure must be a finite number > 0"),
        (["--pressure", "1e-3", "--radius", "-1"], "--radius must be a finite number > 0"),
        (["--pressure", "1e-3", "--epsilon", "0"], "--epsilon must be a finite number > 0"),
        (["--pressure", "10"], "in reduced units"),
        (["--pressure", "1e-3", "--n", "5"], "--n must be >= 10"),
    ],
)
def test_cli_bad_pressure_arguments(tmp_path, capsys, args, message):
    argv = ["generate", "--n", "40", *args, "-q", "-o", str(tmp_path / "x.npz")]
    if "--n" in args:
        argv = ["generate", *args, "-q", "-o", str(tmp_path / "x.npz")]
    assert main(argv) == 1
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1, err
    assert message in err and "Traceback" not in err
    assert not (tmp_path / "x.npz").exists()


def test_progress_stages_and_no_print(capsys):
    events = []
    generate_pressurised(40, 1e-4, "hertz", dim=2, seed=1, progress=events.append, **E_STAR_1)
    assert capsys.readouterr() == ("", "")
    names = [e.name for e in events if e.kind == "start"]
    assert names[0].startswith("jamming 40 disks") and names[1] == "equilibrium at the pressure"
    for name in names:  # every event of a stage lies between its start and its end
        kinds = [e.kind for e in events if e.name == name]
        assert kinds[0] == "start" and kinds[-1] == "end" and kinds.count("end") == 1
    assert any("p / p_target" in e.status for e in events if e.kind == "status")
