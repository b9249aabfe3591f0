"""Pictures of an assembly: disks, polygons and force chains in the periodic cell."""

from __future__ import annotations

import numpy as np

from ..cell import minimum_image


def _axes(ax):
    if ax is None:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        _, ax = plt.subplots(figsize=(8, 8))
    return ax


def periodic_copies(coords, box):
    """``coords`` (K, V, 2) and the images of those reaching out of the cell, moved back in.

    Returns
    -------
    coords : (K', V, 2) array
    index : (K',) int array, the primitive each row copies
    """
    coords = np.asarray(coords, float)
    lo = coords.min(axis=1)
    hi = coords.max(axis=1)
    out, index = [coords], [np.arange(len(coords))]
    for sx in (-1, 0, 1):
        for sy in (-1, 0, 1):
            if sx == 0 and sy == 0:
                continue
            d = np.array([sx, sy]) * box
            # the copy moved by d overlaps the cell
            hit = ((lo + d < box) & (hi + d > 0)).all(axis=1)
            if hit.any():
                out.append(coords[hit] + d)
                index.append(np.flatnonzero(hit))
    return np.concatenate(out), np.concatenate(index)


def plot_assembly(
    assembly,
    forces=None,
    faces=None,
    ax=None,
    disks=True,
    max_width=None,
    force_color="black",
    cmap="Pastel2",
):
    """Draw the disks, the polygons (faces of the contact network) and the force chains.

    Parameters
    ----------
    assembly : Assembly
    forces : (M, 2) array, optional
        Contact forces ``f_c``; drawn as lines along the branch vectors with width
        proportional to ``|f_c|`` (``max_width`` points for the largest; default: 0.6 of the
        width of a mean disk radius at the size of the axes).
    faces : Polygons, optional
        The polygons of the network (:func:`granbounds.faces.polygons`); each is filled by
        the fan of triangles from its centre to its sides, coloured by its number of sides.
    ax : matplotlib Axes, optional
    disks : bool
        Outline the disks.

    Returns
    -------
    matplotlib Axes
    """
    from matplotlib.collections import EllipseCollection, LineCollection, PolyCollection

    ax = _axes(ax)
    box = assembly.box
    x = assembly.x
    l = assembly.branch_vectors
    p = assembly.contacts[:, 0]
    start = x[p]
    segments = np.stack([start, start + l], axis=1)
    if faces is not None:
        # fan triangles (centre, x_p, x_p + l) of the faces on the left and right of c
        tri = []
        sides = []
        for side in (faces.left, faces.right):
            centre = start + minimum_image(faces.centres[side] - start, box)
            tri.append(np.stack([centre, start, start + l], axis=1))
            sides.append(faces.sizes[side])
        tri, idx = periodic_copies(np.concatenate(tri), box)
        sides = np.concatenate(sides)[idx]
        pc = PolyCollection(tri, array=np.minimum(sides, 9), cmap=cmap, edgecolors="none")
        pc.set_clim(3, 9)
        ax.add_collection(pc)
    segs, idx = periodic_copies(segments, box)
    ax.add_collection(LineCollection(segs, colors="0.6", linewidths=0.3))
    if disks:
        r = assembly.r[:, None]
        copies, di = periodic_copies(np.stack([x - r, x + r], axis=1), box)
        widths = 2.0 * assembly.r[di]
        ax.add_collection(
            EllipseCollection(
                widths,
                widths,
                np.zeros_like(widths),
                units="xy",
                offsets=copies.mean(axis=1),
                offset_transform=ax.transData,
                facecolors="none",
                edgecolors="0.55",
                linewidths=0.3,
            )
        )
    if forces is not None:
        f = np.hypot(*np.asarray(forces, float).T)
        fmax = f.max() if len(f) and f.max() > 0 else 1.0
        if max_width is None:
            fig = ax.figure
            width_pt = fig.get_size_inches()[0] * ax.get_position().width * 72.0
            max_width = 0.6 * width_pt / box[0] * float(np.mean(assembly.r))
        widths = max_width * f[idx] / fmax
        ax.add_collection(LineCollection(segs, colors=force_color, linewidths=widths))
    ax.set_xlim(0, box[0])
    ax.set_ylim(0, box[1])
    ax.set_aspect("equal")
    ax.set_xticks([])
    ax.set_yticks([])
    return ax
