"""Hard input, round 3 (issue 20, items 2-6, 9, 15): valid input gives the right numbers.

Every expected value comes from an independent reason: the scale laws of the moduli
(lengths, stiffnesses), the additivity of the energies of networks that share no contact,
the leading order ``kt C1`` of a network rigid only through ``kt`` computed from the null
space of its normal-stretch matrix, the limit ``k_omega -> inf`` and the geometry of the
bonds.
"""

from __future__ import annotations

import numpy as np
import pytest

import granbounds as gb
from granbounds.errors import FloppyNetworkError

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
