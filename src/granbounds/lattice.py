"""Periodic Bravais and honeycomb lattices: assemblies with closed-form answers.

Used by the tests (uniform strain is exact on Bravais lattices, DESIGN.md section 6) and as
small built-in examples.
"""

import numpy as np

from .assembly import Assembly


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
