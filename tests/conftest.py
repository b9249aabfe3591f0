"""Shared builders of small test assemblies and a CLI runner."""

from __future__ import annotations

import copy
import os
import sys

import numpy as np
import pytest

sys.path.insert(0, os.path.dirname(__file__))  # tests/reference.py

import granbounds as gb  # noqa: E402


def extend(assembly, x=(), r=(), contacts=(), shift=(), kn=None, kt=None):
    """A copy of ``assembly`` with particles and contacts appended (scalar stiffness kept)."""
    x = np.asarray(x, float).reshape(-1, 2)
    r = np.asarray(r, float).reshape(-1)
    contacts = np.asarray(contacts, np.int64).reshape(-1, 2)
    shift = np.asarray(shift, np.int64).reshape(-1, 2)
    return gb.Assembly(
        box=assembly.box,
        x=np.concatenate([assembly.x, x]),
        r=np.concatenate([assembly.r, r]),
        contacts=np.concatenate([assembly.contacts, contacts]),
        shift=np.concatenate([assembly.shift, shift]),
        kn=assembly.kn if kn is None else kn,
        kt=assembly.kt if kt is None else kt,
    )


def triangular_with_dangling(kt=0.5):
    """Triangular lattice 4 x 2 (16 particles) plus particle 16 at the centroid of the
    triangle (0, 0), (1, 0), (1/2, sqrt(3)/2), bonded to particle 0 only (degree one)."""
    lat = gb.triangular_lattice(4, 2, kt=kt)
    h = np.sqrt(3.0) / 2
    assert np.allclose(lat.x[0], [0.0, 0.0])
    return extend(lat, x=[[0.5, h / 3]], r=[0.1], contacts=[[0, lat.n_particles]], shift=[[0, 0]])


def square_with_rattler_and_cluster(kt=0.5):
    """Square lattice 4 x 4 (16 particles, 32 contacts) plus a rattler (particle 16, no
    contact) and a detached two-particle cluster (particles 17, 18, contact 32) inside the
    unit square at the origin."""
    lat = gb.square_lattice(4, 4, kt=kt)
    n = lat.n_particles
    return extend(
        lat,
        x=[[2.5, 2.5], [0.35, 0.5], [0.65, 0.5]],
        r=[0.1, 0.1, 0.1],
        contacts=[[n + 1, n + 2]],
        shift=[[0, 0]],
    )


def arrays_of(assembly, **changes):
    """The ``.npz`` arrays of an assembly with some replaced (None removes an array)."""
    arrays = assembly.to_arrays()
    for k, v in changes.items():
        if v is None:
            arrays.pop(k, None)
        else:
            arrays[k] = v
    return arrays


def write_npz(path, arrays):
    np.savez(path, **arrays)
    return str(path)


@pytest.fixture
def run_cli(capsys):
    """Run ``granbounds.cli.main(argv)``; returns (exit code, stdout, stderr)."""
    from granbounds.cli import main

    def run(*argv):
        capsys.readouterr()
        code = main([str(a) for a in argv])
        out, err = capsys.readouterr()
        return code, out, err

    return run


# -- bad input files (shared by the library and the CLI tests)
def _lattice_arrays(**changes):
    return arrays_of(gb.square_lattice(4, 4), **changes)


def _crossing_arrays():
    a = gb.square_lattice(4, 4)  # particles 0=(0,0), 1=(0,1), 4=(1,0), 5=(1,1)
    return arrays_of(
        a,
        contacts=np.concatenate([a.contacts, [[0, 5], [1, 4]]]),
        shift=np.concatenate([a.shift, [[0, 0], [0, 0]]]),
    )


def _chain_arrays(n=6):
    """A ring of particles winding once around x: connected, spans x but not y."""
    ring = np.arange(n)
    return {
        "box": np.array([float(n), 2.0]),
        "x": np.stack([ring + 0.5, np.full(n, 1.0)], 1),
        "r": np.full(n, 0.4),
        "contacts": np.stack([ring, (ring + 1) % n], 1),
        "shift": np.stack([ring == n - 1, 0 * ring], 1).astype(np.int64),
    }


def _with(arrays, name, index, value):
    a = np.array(arrays[name])
    a[index] = value
    arrays[name] = a
    return arrays


def _duplicate(reverse):
    a = gb.square_lattice(4, 4)
    c, s = a.contacts[7], a.shift[7]
    extra_c, extra_s = (c[::-1], -s) if reverse else (c, s)
    return arrays_of(
        a,
        contacts=np.concatenate([a.contacts, [extra_c]]),
        shift=np.concatenate([a.shift, [extra_s]]),
    )


# (id, builder of the .npz arrays, exception class name, fragments the message must contain):
# Assembly.load raises for BAD_ARRAYS; the files of BAD_TOPOLOGY load and analyze raises
BAD_ARRAYS = [
    ("missing-x", lambda: _lattice_arrays(x=None), "AssemblyFileError", ["missing array 'x'"]),
    (
        "missing-box",
        lambda: _lattice_arrays(box=None),
        "AssemblyFileError",
        ["missing array 'box'"],
    ),
    ("missing-r", lambda: _lattice_arrays(r=None), "AssemblyFileError", ["missing array 'r'"]),
    (
        "missing-contacts",
        lambda: _lattice_arrays(contacts=None),
        "AssemblyFileError",
        ["missing array 'contacts'"],
    ),
    (
        "missing-shift",
        lambda: _lattice_arrays(shift=None),
        "AssemblyFileError",
        ["missing array 'shift'"],
    ),
    (
        "x-shape",
        lambda: _lattice_arrays(x=np.zeros((16, 3))),
        "AssemblyError",
        ["'x'", "(N, 2)", "(16, 3)"],
    ),
    ("r-shape", lambda: _lattice_arrays(r=np.full(15, 0.5)), "AssemblyError", ["'r'", "(15,)"]),
    (
        "box-shape",
        lambda: _lattice_arrays(box=np.array([4.0, 4.0, 1.0])),
        "AssemblyError",
        ["'box'", "(3,)"],
    ),
    (
        "contacts-shape",
        lambda: _lattice_arrays(contacts=np.zeros((32, 3), np.int64)),
        "AssemblyError",
        ["'contacts'", "(32, 3)"],
    ),
    (
        "shift-shape",
        lambda: _lattice_arrays(shift=np.zeros((31, 2), np.int64)),
        "AssemblyError",
        ["'shift'", "(31, 2)"],
    ),
    (
        "x-dtype",
        lambda: _lattice_arrays(x=np.full((16, 2), "a")),
        "AssemblyError",
        ["'x'", "real numbers"],
    ),
    (
        "contacts-dtype",
        lambda: _lattice_arrays(contacts=gb.square_lattice(4, 4).contacts.astype(float)),
        "AssemblyError",
        ["'contacts'", "integers", "float64"],
    ),
    (
        "shift-dtype",
        lambda: _lattice_arrays(shift=gb.square_lattice(4, 4).shift + 0.5),
        "AssemblyError",
        ["'shift'", "integers"],
    ),
    (
        "x-nan",
        lambda: _with(_lattice_arrays(), "x", (3, 1), np.nan),
        "AssemblyError",
        ["'x'", "non-finite", "(3, 1)"],
    ),
    (
        "r-inf",
        lambda: _with(_lattice_arrays(), "r", 5, np.inf),
        "AssemblyError",
        ["'r'", "non-finite", "(5,)"],
    ),
    (
        "box-nan",
        lambda: _with(_lattice_arrays(), "box", 1, np.nan),
        "AssemblyError",
        ["'box'", "non-finite"],
    ),
    (
        "r-zero",
        lambda: _with(_lattice_arrays(), "r", 4, 0.0),
        "AssemblyError",
        ["'r'", "> 0", "particle 4"],
    ),
    (
        "r-negative",
        lambda: _with(_lattice_arrays(), "r", 2, -0.1),
        "AssemblyError",
        ["'r'", "> 0", "particle 2"],
    ),
    (
        "box-zero",
        lambda: _with(_lattice_arrays(), "box", 0, 0.0),
        "AssemblyError",
        ["'box'", "> 0"],
    ),
    (
        "box-negative",
        lambda: _with(_lattice_arrays(), "box", 1, -4.0),
        "AssemblyError",
        ["'box'", "> 0"],
    ),
    (
        "index-too-large",
        lambda: _with(_lattice_arrays(), "contacts", (5, 1), 16),
        "AssemblyError",
        ["index 16", "contact 5", "out of range", "16 particles"],
    ),
    (
        "index-negative",
        lambda: _with(_lattice_arrays(), "contacts", (9, 0), -1),
        "AssemblyError",
        ["index -1", "contact 9", "out of range"],
    ),
    (
        "self-bond",
        lambda: _with(_with(_lattice_arrays(), "contacts", 3, [6, 6]), "shift", 3, [0, 0]),
        "AssemblyError",
        ["contact 3", "particle 6", "itself"],
    ),
    ("duplicate", lambda: _duplicate(False), "AssemblyError", ["contacts 7 and 32", "same bond"]),
    (
        "duplicate-reversed",
        lambda: _duplicate(True),
        "AssemblyError",
        ["contacts 7 and 32", "same bond"],
    ),
    ("kn-zero", lambda: _lattice_arrays(kn=np.array(0.0)), "AssemblyError", ["'kn'", "> 0"]),
    ("kn-negative", lambda: _lattice_arrays(kn=np.array(-1.0)), "AssemblyError", ["'kn'", "> 0"]),
    (
        "kn-per-contact-zero",
        lambda: _lattice_arrays(kn=np.where(np.arange(32) == 11, 0.0, 1.0)),
        "AssemblyError",
        ["'kn'", "> 0", "contact 11"],
    ),
    ("kt-negative", lambda: _lattice_arrays(kt=np.array(-0.5)), "AssemblyError", ["'kt'", ">= 0"]),
    (
        "kn-nan",
        lambda: _lattice_arrays(kn=np.array(np.nan)),
        "AssemblyError",
        ["'kn'", "non-finite"],
    ),
    (
        "meta-bad-json",
        lambda: _lattice_arrays(meta=np.array("{oops")),
        "AssemblyError",
        ["'meta'", "JSON"],
    ),
    (
        "meta-not-string",
        lambda: _lattice_arrays(meta=np.array(3.0)),
        "AssemblyFileError",
        ["'meta'", "JSON string"],
    ),
    ("kn-shape", lambda: _lattice_arrays(kn=np.ones(31)), "AssemblyError", ["'kn'", "(31,)"]),
    (
        "kt-shape",
        lambda: _lattice_arrays(kt=np.ones((32, 2))),
        "AssemblyError",
        ["'kt'", "(32, 2)"],
    ),
    (
        "normal-shape",
        lambda: _lattice_arrays(normal=np.ones((32, 3))),
        "AssemblyError",
        ["'normal'", "(32, 3)"],
    ),
    (
        "normal-not-unit",
        lambda: _lattice_arrays(normal=2.0 * gb.square_lattice(4, 4).normals),
        "AssemblyError",
        ["'normal'", "unit", "contact 0"],
    ),
    (
        "coincident-centres",
        lambda: _with(_lattice_arrays(), "x", 1, [0.0, 0.0]),
        "AssemblyError",
        ["zero branch vector", "contact"],
    ),
]

BAD_TOPOLOGY = [
    ("crossing", _crossing_arrays, "TopologyError", ["cross"]),
    ("not-spanning", _chain_arrays, "TopologyError", ["span"]),
]


# -- a stored regression assembly
DATA = os.path.join(os.path.dirname(__file__), "data")
CORE_MIXED = os.path.join(DATA, "core_mixed.npz")


def tilted_normals(l, t):
    """(M, 2) unit vectors ``l_c / |l_c|`` turned by ``2 arctan(t_c)`` (at most 0.3 rad for
    ``|t| <= 0.151``), computed with correctly rounded operations only: the same bits on every
    IEEE 754 machine and numpy version."""
    u = l / np.sqrt(l[:, 0] * l[:, 0] + l[:, 1] * l[:, 1])[:, None]
    d = 1.0 + t * t
    c, s = (1.0 - t * t) / d, 2.0 * t / d
    w = np.stack([c * u[:, 0] - s * u[:, 1], s * u[:, 0] + c * u[:, 1]], 1)
    return w / np.sqrt(w[:, 0] * w[:, 0] + w[:, 1] * w[:, 1])[:, None]


def write_core_mixed(path=CORE_MIXED):
    """Write :func:`build_core_mixed` to ``path``, its normals as the recipe computes them.

    :class:`~granbounds.Assembly` divides given normals by their ``hypot`` length, which can
    move a component by an ulp (library rounding again); the file holds the recipe's bits
    instead, so loading it and building it divide the same numbers by the same ``hypot``.
    """
    a = build_core_mixed()
    rng = np.random.default_rng(2002)  # the recipe's first draw is the tilt
    raw = tilted_normals(a.branch_vectors, rng.uniform(-0.151, 0.151, a.n_contacts))
    stored = copy.copy(a)
    object.__setattr__(stored, "normal", raw)
    stored.save(path)
    return a


def build_core_mixed():
    """The assembly stored in ``tests/data/core_mixed.npz``.

    A random Delaunay network (Gamma 6) thinned to Gamma ~ 4.6, 90 particles, with: a
    degree-one particle at the centroid of each of the first two triangular faces (bonded to
    the face's first vertex), a rattler, a detached two-particle cluster (inside a third
    triangle), per-contact kn and kt, and given contact normals tilted up to 0.3 rad from the
    branch vectors (non-disk shapes).

    The file is the regression reference and :func:`test_stored_core_mixed_assembly` checks it
    bit for bit against this recipe, so the recipe uses only operations IEEE 754 rounds
    correctly (``+ - * /`` and ``sqrt``): the tilt is the rational rotation
    ``((1 - t^2) / (1 + t^2), 2 t / (1 + t^2))`` with ``t = tan(angle / 2)`` drawn uniformly,
    not ``cos`` / ``sin`` of ``arctan2(l) + angle``. Library trigonometry is only accurate to
    a few ulp and its rounding differs between numpy versions and CPUs (the first version of
    this file had normals from an ``arctan2`` 1-2 ulp away from the one numpy 2.4 gives).
    """
    rng = np.random.default_rng(2002)
    base = gb.random_network(90, 4.6, seed=2002)
    faces = gb.polygons(base)
    tri = np.flatnonzero(faces.sizes == 3)[:3]
    # a vertex of each chosen triangle: the tail of a contact with that face on its left
    x_new, contacts, shift = [], [], []
    n = base.n_particles
    for k, f in enumerate(tri[:2]):
        c = int(np.flatnonzero(faces.left == f)[0])
        p = int(base.contacts[c, 0])
        centre = faces.centres[f]
        s = np.round((centre - base.x[p]) / base.box).astype(int)
        x_new.append(centre)
        contacts.append([p, n + k])
        shift.append(s)  # l = centre + s*box - x[p] is the short way
    c3 = faces.centres[tri[2]]
    rattler = faces.centres[np.flatnonzero(faces.sizes == 3)[3]]
    x_new += [rattler, c3 - [0.05, 0.0], c3 + [0.05, 0.0]]
    contacts.append([n + 3, n + 4])
    shift.append([0, 0])
    a = extend(base, x=x_new, r=[0.1] * 5, contacts=contacts, shift=shift)
    m = a.n_contacts
    normal = tilted_normals(a.branch_vectors, rng.uniform(-0.151, 0.151, m))
    return gb.Assembly(
        box=a.box,
        x=a.x,
        r=a.r,
        contacts=a.contacts,
        shift=a.shift,
        normal=normal,
        kn=rng.uniform(0.5, 2.0, m),
        kt=rng.uniform(0.05, 1.0, m),
        meta={"generator": "tests/conftest.py:build_core_mixed"},
    )


def transform(assembly, Q=((1, 0), (0, 1)), t=(0.0, 0.0)):
    """The assembly mapped by ``x -> Q x + t`` (``Q`` a signed permutation: axis swaps and
    mirrors), positions wrapped back into the cell and image shifts adjusted so that every
    branch vector becomes ``Q l``."""
    Q = np.asarray(Q, float)
    box = np.abs(Q) @ assembly.box
    x = assembly.x @ Q.T + np.asarray(t, float)
    shift = np.rint(assembly.shift @ Q.T).astype(np.int64)
    image = np.floor(x / box).astype(np.int64)
    x = x - image * box
    p, q = assembly.contacts.T
    shift = shift + image[q] - image[p]
    return gb.Assembly(
        box=box,
        x=x,
        r=assembly.r,
        contacts=assembly.contacts,
        shift=shift,
        normal=None if assembly.normal is None else assembly.normal @ Q.T,
        kn=assembly.kn,
        kt=assembly.kt,
    )


def relabel(assembly, particle_order, contact_order, reverse):
    """The same assembly with particles and contacts renumbered and the contacts in
    ``reverse`` (bool (M,), in the new order) written as ``(q, p, -shift)``."""
    new_index = np.empty(assembly.n_particles, np.int64)
    new_index[particle_order] = np.arange(assembly.n_particles)
    contacts = new_index[assembly.contacts[contact_order]]
    shift = assembly.shift[contact_order].copy()
    contacts[reverse] = contacts[reverse][:, ::-1]
    shift[reverse] = -shift[reverse]

    def per_contact(v):
        return v if np.ndim(v) == 0 else np.asarray(v)[contact_order]

    normal = None
    if assembly.normal is not None:
        normal = assembly.normal[contact_order].copy()
        normal[reverse] = -normal[reverse]
    return gb.Assembly(
        box=assembly.box,
        x=assembly.x[particle_order],
        r=assembly.r[particle_order],
        contacts=contacts,
        shift=shift,
        normal=normal,
        kn=per_contact(assembly.kn),
        kt=per_contact(assembly.kt),
    )


def crossing_k4_arrays(side=3.0, box=6.0):
    """A lone square of particles with both diagonals, in a cell of side ``box``.

    Drawn with its crossing diagonals, K4's angular order traces a torus (N - M + F =
    4 - 6 + 2 = 0) and no face winds around the cell, so only a geometric test sees the
    crossing; it does not span the cell either.
    """
    x0 = 0.5
    return {
        "box": np.array([box, box]),
        "x": np.array([[x0, x0], [x0 + side, x0], [x0 + side, x0 + side], [x0, x0 + side]]),
        "r": np.full(4, 0.3),
        "contacts": np.array([[0, 1], [1, 2], [2, 3], [3, 0], [0, 2], [1, 3]]),
        "shift": np.zeros((6, 2), np.int64),
    }


def empty_arrays(n_particles):
    """A cell with ``n_particles`` particles and no contact."""
    return {
        "box": np.array([2.0, 2.0]),
        "x": np.linspace(0.2, 1.8, 2 * n_particles).reshape(n_particles, 2),
        "r": np.full(n_particles, 0.1),
        "contacts": np.zeros((0, 2), np.int64),
        "shift": np.zeros((0, 2), np.int64),
    }
