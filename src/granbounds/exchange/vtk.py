"""VTK unstructured grids (``.vtu``, through meshio) for ParaView.

Particles and contacts go to two files, so that every array colours cleanly: a file holds
only cells that the array describes (VTK cell data covers every cell of a file, and the
contact arrays would otherwise be NaN on the particle cells, which ParaView paints in its
NaN colour).  Open both (and the polygons) together in ParaView.

``<name>.vtu``: the particles
    ``vertex`` cells at the centres.  Point data ``radius`` (for a Glyph filter: scale by
    ``radius``, sphere or disk source of radius 1), ``particle_id``, ``n_contacts``;
    the same as cell data, so the vertices colour by them in the Surface representation.
``<name>_contacts.vtu``: the contacts
    ``line`` cells from ``p`` to the bonded image of ``q`` (a contact across the cell
    boundary ends on an extra point outside the cell instead of crossing the box).  Cell
    data ``contact_id``, ``p``, ``q``, ``kn``, ``kt`` and, when contact forces are given,
    ``normal_force`` ``f . n``, ``force`` (3 components) and in 2D ``tangential_force``
    ``f . t``.  Point data ``particle_id``, ``radius`` and ``image`` (1 on the extra
    points).
``<name>_polygons.vtu`` (2D only)
    The polygons (faces) of the network on the torus as ``polygon`` cells, each drawn from
    the unwrapped vertices of its face walk and shifted so its centre lies in the cell.
    Cell data ``polygon_id`` (the labels of :func:`granbounds.planar.faces.polygons`),
    ``n_vertices`` and ``area``; point data ``particle_id``.

Every file is written with the mode of any other output (``0666`` less the umask) and the
set is replaced together (:func:`granbounds.core.files.replace_together`).
"""

from __future__ import annotations

import os

import numpy as np

from ..core.cell import images as cell_images
from ..core.files import _unlink_quietly, replace_together, temporary_path
from ..errors import TopologyError
from ._common import contact_forces


def polygon_path(path):
    """``<stem>_polygons.vtu`` next to ``<stem>.vtu``."""
    stem, _ = os.path.splitext(os.fspath(path))
    return stem + "_polygons.vtu"


def contacts_path(path):
    """``<stem>_contacts.vtu`` next to ``<stem>.vtu``."""
    stem, _ = os.path.splitext(os.fspath(path))
    return stem + "_contacts.vtu"


def _write_meshes(items):
    """meshio writes to temporary names, then one :func:`replace_together`."""
    moves = []
    try:
        for mesh, path in items:
            tmp = temporary_path(path, suffix=".vtu")
            moves.append((tmp, os.fspath(path)))
            mesh.write(tmp, file_format="vtu")
    except BaseException:
        for tmp, _ in moves:
            _unlink_quietly(tmp)
        raise
    replace_together(moves)


def _points(x):
    """(N, 3) points of (N, d) positions (z = 0 in 2D)."""
    points = np.zeros((len(x), 3))
    points[:, : x.shape[1]] = x
    return points


def particle_mesh(assembly):
    """The meshio mesh of the particles: one ``vertex`` cell per particle."""
    import meshio

    a = assembly
    n = a.n_particles
    data = {
        "radius": a.r,
        "particle_id": np.arange(n, dtype=np.int64),
        "n_contacts": a.degree.astype(np.int64),
    }
    return meshio.Mesh(
        _points(a.x),
        [("vertex", np.arange(n, dtype=np.int64)[:, None])],
        point_data=data,
        cell_data={k: [v] for k, v in data.items()},
    )


def contact_mesh(assembly, fields=None):
    """The meshio mesh of the contacts: one ``line`` cell per contact.

    Parameters
    ----------
    assembly : Assembly
    fields : (M, d) array, optional
        Contact forces ``f_c`` in cell axes, e.g.
        ``solve_fields(a, "K").duals["exact"]`` (on the assembly those fields live on).
    """
    import meshio

    a = assembly
    n, m = a.n_particles, a.n_contacts
    p, q = a.contacts[:, 0], a.contacts[:, 1]
    across = (a.shift != 0).any(axis=1)
    k = int(across.sum())
    images = a.x[q[across]] + cell_images(a.shift[across], a.box)  # q's bonded image, outside
    points = _points(np.vstack([a.x, images]))
    end = q.copy()
    end[across] = n + np.arange(k)
    point_data = {
        "radius": np.concatenate([a.r, a.r[q[across]]]),
        "particle_id": np.concatenate([np.arange(n), q[across]]).astype(np.int64),
        "image": np.concatenate([np.zeros(n, np.int64), np.ones(k, np.int64)]),
    }
    kn, kt = a.contact_stiffness()
    cell_data = {
        "contact_id": np.arange(m, dtype=np.int64),
        "p": p.astype(np.int64),
        "q": q.astype(np.int64),
        "kn": kn,
        "kt": kt,
    }
    if fields is not None:
        f = contact_forces(a, fields)
        cell_data["normal_force"] = np.einsum("ij,ij->i", f, a.normals)
        if a.dim == 2:
            cell_data["tangential_force"] = np.einsum("ij,ij->i", f, a.tangents)
        cell_data["force"] = _points(f)
    cells = [("line", np.column_stack([p, end]).astype(np.int64))]
    return meshio.Mesh(
        points, cells, point_data=point_data, cell_data={k: [v] for k, v in cell_data.items()}
    )


def polygon_mesh(assembly, faces=None):
    """The meshio mesh of the polygons, one ``polygon`` block per number of vertices."""
    import meshio

    from ..planar.faces import face_walks, polygons

    if faces is None:
        polygons(assembly)  # refuses a network that is not planar or does not span
    order, face, vertices, particle, sizes = face_walks(assembly)
    n_faces = len(sizes)
    first = np.concatenate([[0], np.cumsum(sizes)[:-1]])
    # shoelace area of each walk (counter-clockwise: face on the left of its half-edges)
    following = np.arange(len(face)) + 1
    following[first + sizes - 1] = first
    v, w = vertices, vertices[following]
    area = 0.5 * np.bincount(
        face, weights=v[:, 0] * w[:, 1] - v[:, 1] * w[:, 0], minlength=n_faces
    )
    points = np.zeros((len(vertices), 3))
    points[:, :2] = vertices
    blocks, data = [], {"polygon_id": [], "n_vertices": [], "area": []}
    for s in np.unique(sizes):
        ids = np.flatnonzero(sizes == s)
        blocks.append(("polygon" if s > 2 else "line", first[ids][:, None] + np.arange(s)))
        data["polygon_id"].append(ids.astype(np.int64))
        data["n_vertices"].append(np.full(len(ids), s, np.int64))
        data["area"].append(area[ids])
    return meshio.Mesh(
        points, blocks, point_data={"particle_id": particle.astype(np.int64)}, cell_data=data
    )


def write_vtu(assembly, path, fields=None, polygons_file="auto"):
    """Write ``<name>.vtu`` (particles), ``<name>_contacts.vtu`` and ``<name>_polygons.vtu``.

    Parameters
    ----------
    assembly : Assembly
    path : str
    fields : (M, d) array, optional
        Contact forces, see :func:`contact_mesh`.
    polygons_file : {"auto", True, False}
        Write the polygons of the load-bearing network (rattlers and detached clusters
        removed; 2D only).  ``"auto"`` skips them when the network is not a planar network
        spanning the cell (or is 3D); ``True`` raises :class:`TopologyError` then.

    Returns
    -------
    list of str
        Files written.
    """
    items = [
        (particle_mesh(assembly), path),
        (contact_mesh(assembly, fields), contacts_path(path)),
    ]
    mesh = None
    if polygons_file:
        if len(assembly.box) != 2:
            if polygons_file != "auto":
                raise TopologyError("polygons exist in 2D only")
        else:
            try:
                pruned, removal = assembly.without_rattlers()  # refuses crossing contacts
                mesh = polygon_mesh(pruned)
            except TopologyError:
                if polygons_file != "auto":
                    raise
            if mesh is not None and removal.n_removed:
                kept = np.setdiff1d(
                    np.arange(assembly.n_particles),
                    np.concatenate([removal.rattlers, removal.cluster_particles]),
                )
                mesh.point_data["particle_id"] = kept[mesh.point_data["particle_id"]]
    if mesh is not None:
        items.append((mesh, polygon_path(path)))
    # every mesh is built before anything is written: an error leaves no file behind; the
    # particles file, which names the set, is replaced last
    items = items[1:] + items[:1]
    _write_meshes(items)
    return [os.fspath(items[-1][1])] + [os.fspath(p) for _, p in items[:-1]]
