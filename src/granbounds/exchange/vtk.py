"""VTK unstructured grids (``.vtu``, through meshio) for ParaView.

``<name>.vtu`` holds the particles as ``vertex`` cells (point data ``radius``,
``particle_id``, ``image``) and the contacts as ``line`` cells from ``p`` to the bonded image
of ``q`` (so a contact across the cell boundary ends on an extra point outside the cell
instead of crossing the box).  Cell data: ``contact_id`` (-1 on vertices), ``kn``, ``kt`` and,
when contact forces are given, ``normal_force`` ``f . n``, ``tangential_force`` ``f . t`` and
``force`` (3 components); vertex cells carry NaN in the contact fields.

``<name>_polygons.vtu`` holds the polygons (faces) of the network on the torus
(docs/theory/cell.rst) as ``polygon`` cells, each drawn from the unwrapped vertices of its
face walk and shifted so its centre lies in the cell.  Cell data ``polygon_id`` (the labels
of :func:`granbounds.faces.polygons`), ``n_vertices`` and ``area``; point data
``particle_id``.
"""

from __future__ import annotations

import os
import tempfile

import numpy as np

from ..errors import TopologyError
from ..faces import face_walks, polygons
from ._common import contact_forces


def polygon_path(path):
    """``<stem>_polygons.vtu`` next to ``<stem>.vtu``."""
    stem, _ = os.path.splitext(os.fspath(path))
    return stem + "_polygons.vtu"


def _write_mesh(mesh, path):
    """meshio write through a temporary name and an atomic rename."""
    path = os.fspath(path)
    directory = os.path.dirname(os.path.abspath(path))
    fd, tmp = tempfile.mkstemp(dir=directory, prefix=".tmp-", suffix=".vtu")
    os.close(fd)
    try:
        mesh.write(tmp, file_format="vtu")
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def contact_mesh(assembly, fields=None):
    """The meshio mesh of particles (vertices) and contacts (lines).

    Parameters
    ----------
    assembly : Assembly
    fields : (M, 2) array, optional
        Contact forces ``f_c`` in cell axes, e.g.
        ``solve_fields(a, "K").duals["exact"]`` (on the assembly those fields live on).
    """
    import meshio

    a = assembly
    n, m = a.n_particles, a.n_contacts
    p, q = a.contacts[:, 0], a.contacts[:, 1]
    across = (a.shift != 0).any(axis=1)
    k = int(across.sum())
    images = a.x[q[across]] + a.shift[across] * a.box  # the bonded image of q, outside the cell
    points = np.zeros((n + k, 3))
    points[:n, :2] = a.x
    points[n:, :2] = images
    end = q.copy()
    end[across] = n + np.arange(k)
    point_data = {
        "radius": np.concatenate([a.r, a.r[q[across]]]),
        "particle_id": np.concatenate([np.arange(n), q[across]]).astype(np.int64),
        "image": np.concatenate([np.zeros(n, np.int64), np.ones(k, np.int64)]),
    }
    blocks = [("vertex", np.arange(n, dtype=np.int64)[:, None])]
    kn, kt = a.contact_stiffness()
    per_contact = {
        "contact_id": (np.arange(m, dtype=np.int64), -1),
        "kn": (kn, np.nan),
        "kt": (kt, np.nan),
    }
    if fields is not None:
        f = contact_forces(a, fields)
        per_contact["normal_force"] = (np.einsum("ij,ij->i", f, a.normals), np.nan)
        per_contact["tangential_force"] = (np.einsum("ij,ij->i", f, a.tangents), np.nan)
        per_contact["force"] = (np.column_stack([f, np.zeros(m)]), np.nan)
    cell_data = {}
    if m:
        blocks.append(("line", np.column_stack([p, end])))
    for name, (values, filler) in per_contact.items():
        on_vertices = np.full((n,) + values.shape[1:], filler, dtype=values.dtype)
        cell_data[name] = [on_vertices] + ([values] if m else [])
    return meshio.Mesh(points, blocks, point_data=point_data, cell_data=cell_data)


def polygon_mesh(assembly, faces=None):
    """The meshio mesh of the polygons, one ``polygon`` block per number of vertices."""
    import meshio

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
    """Write ``<name>.vtu`` (particles and contacts) and ``<name>_polygons.vtu``.

    Parameters
    ----------
    assembly : Assembly
    path : str
    fields : (M, 2) array, optional
        Contact forces, see :func:`contact_mesh`.
    polygons_file : {"auto", True, False}
        Write the polygons of the load-bearing network (rattlers and detached clusters
        removed).  ``"auto"`` skips them when the network is not a planar network spanning
        the cell; ``True`` raises :class:`TopologyError` then.

    Returns
    -------
    list of str
        Files written.
    """
    contacts = contact_mesh(assembly, fields)
    mesh = None
    if polygons_file:
        try:
            pruned, removal = assembly.without_rattlers()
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
    # both meshes are built before anything is written: an error leaves no file behind
    _write_mesh(contacts, path)
    written = [os.fspath(path)]
    if mesh is not None:
        target = polygon_path(path)
        _write_mesh(mesh, target)
        written.append(target)
    return written
