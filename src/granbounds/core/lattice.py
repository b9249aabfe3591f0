"""Periodic Bravais and honeycomb lattices: assemblies with closed-form answers.

Used by the tests (uniform strain is exact on Bravais lattices, docs/theory/network.rst) and as
small built-in examples.
"""

import numpy as np

from .assembly import Assembly
from .bond_lengths import ALLOW_LONG_BONDS


def _from_unit_cell(basis, cell, bonds, nx, ny, radius, kn, kt, name):
    """Tile a unit cell ``nx x ny`` times.

    ``bonds`` lists ``(a, b, di, dj)``: site ``a`` of cell ``(i, j)`` to site ``b`` of cell
    ``(i + di, j + dj)``.
    """
    basis = np.asarray(basis, float)
    nb = len(basis)
    i, j = np.meshgrid(np.arange(nx), np.arange(ny), indexing="ij")
    i, j = i.ravel(), j.ravel()
    cells = np.stack([i, j], axis=1)
    x = (cells[:, None, :] * cell + basis[None]).reshape(-1, 2)
    box = np.array([nx, ny]) * cell
    contacts, shifts = [], []
    for a, b, di, dj in bonds:
        ti, tj = i + di, j + dj
        contacts.append(
            np.stack([(i * ny + j) * nb + a, ((ti % nx) * ny + tj % ny) * nb + b], axis=1)
        )
        shifts.append(np.stack([ti // nx, tj // ny], axis=1))
    return Assembly(
        box=box,
        x=x,
        r=np.full(len(x), radius),
        contacts=np.concatenate(contacts),
        shift=np.concatenate(shifts),
        kn=kn,
        kt=kt,
        meta={"generator": name, "nx": nx, "ny": ny},
    )


def square_lattice(nx=4, ny=4, spacing=1.0, kn=1.0, kt=0.5):
    """Square lattice (Gamma = 4), bonds along the axes."""
    return _from_unit_cell(
        [[0.0, 0.0]],
        np.array([spacing, spacing]),
        [(0, 0, 1, 0), (0, 0, 0, 1)],
        nx,
        ny,
        0.5 * spacing,
        kn,
        kt,
        "square_lattice",
    )


def triangular_lattice(nx=4, ny=2, spacing=1.0, kn=1.0, kt=0.5):
    """Triangular lattice (Gamma = 6) in a rectangular cell of ``nx x 2*ny`` rows."""
    h = np.sqrt(3.0) / 2 * spacing
    return _from_unit_cell(
        [[0.0, 0.0], [0.5 * spacing, h]],
        np.array([spacing, 2 * h]),
        [(0, 0, 1, 0), (1, 1, 1, 0), (0, 1, 0, 0), (0, 1, -1, 0), (1, 0, 0, 1), (1, 0, 1, 1)],
        nx,
        ny,
        0.5 * spacing,
        kn,
        kt,
        "triangular_lattice",
    )


def honeycomb_lattice(nx=3, ny=2, spacing=1.0, kn=1.0, kt=0.5):
    """Honeycomb lattice (Gamma = 3), bond length ``spacing``, rectangular cell."""
    a = spacing
    w = np.sqrt(3.0) * a
    basis = [[0.0, 0.0], [0.0, a], [0.5 * w, 1.5 * a], [0.5 * w, 2.5 * a]]
    bonds = [(0, 1, 0, 0), (1, 2, 0, 0), (2, 3, 0, 0), (1, 2, -1, 0), (3, 0, 1, 1), (3, 0, 0, 1)]
    # check: site 3 at (w/2, 2.5a) joins site 0 of the cell above at (0, 3a) and (w, 3a)
    return _from_unit_cell(
        basis, np.array([w, 3 * a]), bonds, nx, ny, 0.5 * a, kn, kt, "honeycomb_lattice"
    )


def _from_unit_cell_3d(basis, cell, bonds, n, radius, kn, kt, name):
    """Tile a 3D unit cell ``n = (nx, ny, nz)`` times.

    ``bonds`` lists ``(a, b, di, dj, dk)``: site ``a`` of cell ``(i, j, k)`` to site ``b`` of
    cell ``(i + di, j + dj, k + dk)``.
    """
    basis = np.asarray(basis, float)
    nb = len(basis)
    n = np.asarray(n, np.int64)
    cells = np.stack(np.meshgrid(*(np.arange(m) for m in n), indexing="ij"), -1).reshape(-1, 3)
    x = (cells[:, None, :] * cell + basis[None]).reshape(-1, 3)
    box = n * cell

    def index(c):
        return ((c[:, 0] * n[1] + c[:, 1]) * n[2] + c[:, 2]) * nb

    contacts, shifts = [], []
    for a, b, *di in bonds:
        target = cells + np.asarray(di)
        contacts.append(np.stack([index(cells) + a, index(target % n) + b], axis=1))
        shifts.append(target // n)
    return Assembly(
        box=box,
        x=x,
        r=np.full(len(x), radius),
        contacts=np.concatenate(contacts),
        shift=np.concatenate(shifts),
        kn=kn,
        kt=kt,
        meta={"generator": name, "nx": int(n[0]), "ny": int(n[1]), "nz": int(n[2])},
    )


def cubic_lattice(n=3, spacing=1.0, kn=1.0, kt=0.5):
    """Simple cubic lattice of touching spheres (Gamma = 6), ``n`` cells a side (n >= 3).

    Radius ``spacing/2``; bonds along the three axes.
    """
    return _from_unit_cell_3d(
        [[0.0, 0.0, 0.0]],
        np.full(3, float(spacing)),
        [(0, 0, 1, 0, 0), (0, 0, 0, 1, 0), (0, 0, 0, 0, 1)],
        (n, n, n),
        0.5 * spacing,
        kn,
        kt,
        "cubic_lattice",
    )


def fcc_lattice(n=2, radius=0.5, kn=1.0, kt=0.5):
    """Face-centred cubic lattice of touching spheres (Gamma = 12), ``n`` cubic cells a side.

    Cube side ``a = 2 sqrt(2) radius``, four sites a cube; each sphere is bonded to its
    twelve nearest neighbours at distance ``2 radius`` (six bonds listed per site).
    """
    a = 2.0 * np.sqrt(2.0) * radius
    basis = np.array([[0, 0, 0], [0, 0.5, 0.5], [0.5, 0, 0.5], [0.5, 0.5, 0]]) * a
    # every site's 12 neighbours at (+-1/2, +-1/2, 0) a and permutations; list each bond once
    # as (site, its neighbour) over the neighbour vectors with a positive leading component
    vectors = np.array(
        [
            v
            for v in {(s1 * 0.5, s2 * 0.5, 0.0) for s1 in (-1, 1) for s2 in (-1, 1)}
            | {(s1 * 0.5, 0.0, s2 * 0.5) for s1 in (-1, 1) for s2 in (-1, 1)}
            | {(0.0, s1 * 0.5, s2 * 0.5) for s1 in (-1, 1) for s2 in (-1, 1)}
            if next(c for c in v if c != 0) > 0
        ]
    )
    frac = basis / a
    bonds = []
    for i, site in enumerate(frac):
        for v in sorted(map(tuple, vectors)):
            target = site + np.asarray(v)
            cell = np.floor(target + 1e-9).astype(int)
            j = int(np.flatnonzero(np.abs(frac - (target - cell)).sum(axis=1) < 1e-9)[0])
            bonds.append((i, j, *cell.tolist()))
    return _from_unit_cell_3d(
        basis, np.full(3, a), bonds, (n, n, n), radius, kn, kt, "fcc_lattice"
    )


def random_network_3d(n=1000, gamma=8.0, seed=0, jitter=0.3, kn=1.0, kt=0.5):
    """A random periodic network of spheres: a jittered cubic lattice with random bonds.

    ``m^3`` particles (``m = round(n^(1/3))``, at least 3; unit lattice spacing) displaced
    uniformly by up to ``jitter`` in each coordinate, bonded to near neighbours (within 1.8
    spacings): the candidate pairs are ranked by distance times a random factor in [1, 1.5]
    and the first ``gamma N / 2`` kept, so short bonds are preferred and the contact
    directions are isotropic on average.  Radii are half the shortest bond of each particle,
    so bonds are up to several times the sum of their radii long: ``meta["allow_long_bonds"]``
    says so (:mod:`granbounds.core.bond_lengths`).  Meant for tests and benchmarks, not as a
    packing.

    Parameters
    ----------
    n : int
        About how many spheres: the network has the nearest cube, ``round(n^(1/3))^3``
        (``n = 2000`` gives 13^3 = 2,197 spheres, ``n = 1000`` exactly 1,000); ``meta["n"]``
        keeps the number asked for, ``n_particles`` the number made.
    gamma : float
        Coordination number ``2M/N``.
    seed : int
    jitter : float
        Largest displacement of a sphere from its lattice site, per coordinate.
    kn, kt : float

    Returns
    -------
    Assembly
    """
    from scipy.spatial import cKDTree

    rng = np.random.default_rng(seed)
    m = max(3, int(round(n ** (1.0 / 3.0))))
    g = np.stack(np.meshgrid(*(np.arange(m),) * 3, indexing="ij"), -1).reshape(-1, 3)
    box = np.full(3, float(m))
    x = (g + 0.5 + rng.uniform(-jitter, jitter, g.shape)) % box
    pairs = cKDTree(x, boxsize=box).query_pairs(1.8, output_type="ndarray")
    p, q = pairs[:, 0], pairs[:, 1]
    shift = -np.round((x[q] - x[p]) / box).astype(np.int64)
    length = np.linalg.norm(x[q] + shift * box - x[p], axis=1)
    score = length * rng.uniform(1.0, 1.5, len(p))
    target = int(round(gamma * len(x) / 2))
    keep = np.sort(np.argsort(score, kind="stable")[:target])
    p, q, shift, length = p[keep], q[keep], shift[keep], length[keep]
    shortest = np.full(len(x), np.inf)
    np.minimum.at(shortest, p, length)
    np.minimum.at(shortest, q, length)
    r = 0.5 * np.where(np.isfinite(shortest), shortest, 1.0)
    return Assembly(
        box=box,
        x=x,
        r=r,
        contacts=np.stack([p, q], 1),
        shift=shift,
        kn=kn,
        kt=kt,
        meta={
            "generator": "random_network_3d",
            "n": int(n),
            "gamma": gamma,
            "seed": seed,
            # bonds up to 1.8 spacings between spheres of radius half the shortest bond
            ALLOW_LONG_BONDS: True,
        },
    )
