"""Pictures of an assembly: disks, polygons and force chains in the periodic cell.

:func:`plot_assembly` draws one panel; :func:`plot_force_chains` the figure of
``granbounds demo``: the exact contact forces of the unit loadings of eq. (25) (isotropic
compression and pure shear by default) side by side, line width and colour by ``|f|`` on one
common scale, with a colour bar, a line-width legend and axes in units of the mean radius.
"""

from __future__ import annotations

import numpy as np

from ..core.cell import cell_matrix, images, is_matrix

#: polygons with this many sides or more share the last colour of the legend
MAX_SIDES = 8
#: loading -> panel title (the unit displacement gradients of eq. 25)
LOADING_TITLES = {
    "K": "isotropic compression (K)",
    "G_pure": "pure shear (G_pure): stretched along x, shortened along y",
    "G_simple": "simple shear (G_simple)",
}


def _axes(ax):
    if ax is None:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        _, ax = plt.subplots(figsize=(8, 8))
    return ax


def view(box):
    """``(lo, hi)`` (2,) of the region drawn: the cell, or the bounding box of a sheared one."""
    H = cell_matrix(box)
    corners = np.array([[0, 0], [1, 0], [0, 1], [1, 1]]) @ H.T
    return corners.min(axis=0), corners.max(axis=0)


def image_offsets(box):
    """(K, 2) translations of the periodic images that may reach into the :func:`view`."""
    reach = (-1, 0, 1) if not is_matrix(box) else (-2, -1, 0, 1, 2)
    shifts = np.array([(sx, sy) for sx in reach for sy in reach if sx or sy])
    return images(shifts, box)


def periodic_copies(coords, box):
    """``coords`` (K, V, 2) and the images of those reaching out of the cell, moved back in
    (into the :func:`view` of a sheared cell).

    Returns
    -------
    coords : (K', V, 2) array
    index : (K',) int array, the primitive each row copies
    """
    coords = np.asarray(coords, float)
    lo = coords.min(axis=1)
    hi = coords.max(axis=1)
    v_lo, v_hi = view(box)
    out, index = [coords], [np.arange(len(coords))]
    for d in image_offsets(box):
        # the copy moved by d overlaps the view
        hit = ((lo + d < v_hi) & (hi + d > v_lo)).all(axis=1)
        if hit.any():
            out.append(coords[hit] + d)
            index.append(np.flatnonzero(hit))
    return np.concatenate(out), np.concatenate(index)


def polygon_paths(assembly, max_sides=MAX_SIDES):
    """Every polygon as a closed outline, grouped by number of sides, with periodic copies.

    Each polygon is one closed path through its own vertices (no fan of triangles, so no
    seams inside large polygons).

    Returns
    -------
    dict
        ``n_sides`` (3 .. ``max_sides``; ``max_sides`` collects the larger ones) ->
        ``matplotlib.path.Path``, one compound path of all those polygons.
    """
    from matplotlib.path import Path

    from ..planar.faces import face_walks

    box = np.asarray(assembly.box, float)
    _, face, vertices, _, sizes = face_walks(assembly)
    n_faces = len(sizes)
    start = np.concatenate([[0], np.cumsum(sizes)[:-1]])
    lo = np.stack([np.minimum.reduceat(vertices[:, k], start) for k in range(2)], axis=1)
    hi = np.stack([np.maximum.reduceat(vertices[:, k], start) for k in range(2)], axis=1)
    verts, faces_of, copy = [vertices], [face], [face]
    block = 0
    v_lo, v_hi = view(box)
    for d in image_offsets(box):
        hit = ((lo + d < v_hi) & (hi + d > v_lo)).all(axis=1)
        if hit.any():
            block += 1
            keep = hit[face]
            verts.append(vertices[keep] + d)
            faces_of.append(face[keep])
            copy.append(face[keep] + block * n_faces)
    # every copy of a polygon is a contiguous run of its vertices in walk order
    verts, faces_of, copy = map(np.concatenate, (verts, faces_of, copy))
    cls = np.minimum(sizes, max_sides)[faces_of]
    paths = {}
    for n_sides in range(3, max_sides + 1):  # a handful of classes, each vectorised
        sel = np.flatnonzero(cls == n_sides)
        if not len(sel):
            continue
        v, c = verts[sel], copy[sel]
        head = np.r_[True, c[1:] != c[:-1]]
        n_copies = int(head.sum())
        # append the first vertex of every copy again, as its CLOSEPOLY vertex
        out = np.empty((len(v) + n_copies, 2))
        codes = np.full(len(out), Path.LINETO, dtype=Path.code_type)
        rank = np.cumsum(head) - 1  # copy index (0..) of every vertex
        pos = np.arange(len(v)) + rank
        out[pos] = v
        codes[pos[head]] = Path.MOVETO
        end = np.r_[pos[head][1:] - 1, len(out) - 1]  # slot after each copy's last vertex
        out[end] = v[head]
        codes[end] = Path.CLOSEPOLY
        paths[n_sides] = Path(out, codes)
    return paths


def _polygon_colours(max_sides=MAX_SIDES):
    import matplotlib

    cmap = matplotlib.colormaps["Pastel2"]
    return {n: cmap((n - 3) % cmap.N) for n in range(3, max_sides + 1)}


def plot_assembly(
    assembly,
    forces=None,
    faces=None,
    ax=None,
    disks=True,
    max_width=None,
    force_color=None,
    cmap="inferno_r",
    polygons=None,
    force_scale=None,
    vmax=None,
    units="mean radius",
    legend=True,
    colorbar=True,
    network=None,
):
    """Draw the disks, the polygons (faces of the contact network) and the force chains.

    Parameters
    ----------
    assembly : Assembly
    forces : (M, 2) or (M,) array, optional
        Contact forces ``f_c`` (or their magnitudes), drawn along the branch vectors with line
        width proportional to ``|f_c|`` and (unless ``force_color``) coloured by
        ``|f_c| / force_scale``.
    faces : Polygons, optional
        Kept for compatibility: given, it turns ``polygons`` on.
    ax : matplotlib Axes, optional
    disks : bool
        Outline the disks (thin grey circles).
    max_width : float, optional
        Line width in points of a force ``vmax * force_scale`` (default: 0.7 mean radii at
        the size of the axes).
    force_color : colour, optional
        One colour for every force line instead of the colour map.
    cmap : str
        Colour map of ``|f| / force_scale``.
    polygons : bool, optional
        Fill the polygons, coloured by number of sides, with a legend (default: when
        ``faces`` is given).
    force_scale : float, optional
        Unit of the force colour and width scale (default: the mean ``|f|``).
    vmax : float, optional
        Top of the colour scale in units of ``force_scale`` (default: the 99.5th percentile
        of ``|f| / force_scale``); larger forces are drawn at ``vmax``.
    units : {"mean radius", "box"}
        Axis coordinates: ``x / R_avg`` or ``x / L_x``.
    legend : bool or "collect"
        Line-width and polygon legends beside the axes (``"collect"``: only keep their
        handles in ``ax.legend_handles_``, for a legend of the figure).
    colorbar : bool
        A colour bar of the forces.
    network : bool, optional
        Draw every contact as a thin light line (default: unless polygons are filled under
        forces).

    Returns
    -------
    matplotlib Axes
        ``ax.force_mappable`` is the force line collection (for a shared colour bar), or None.
    """
    ax = _axes(ax)
    if polygons is None:
        polygons = faces is not None
    box = np.asarray(assembly.box, float)
    scale = float(np.mean(assembly.r)) if units == "mean radius" else float(cell_matrix(box)[0, 0])
    if units not in ("mean radius", "box"):
        raise ValueError(f"units must be 'mean radius' or 'box', got {units!r}")
    x = assembly.x
    l = assembly.branch_vectors
    start = x[assembly.contacts[:, 0]]
    segs, idx = periodic_copies(np.stack([start, start + l], axis=1), box)
    handles = _draw_polygons(ax, assembly) if polygons else []
    if not legend:
        handles = []
    if network is None:
        network = forces is None or not polygons
    if network:
        from matplotlib.collections import LineCollection

        # the contact network itself, under the forces
        ax.add_collection(LineCollection(segs, colors="0.8", linewidths=0.3, zorder=1))
    if disks:
        _draw_disks(ax, assembly, box)
    ax.force_mappable = None
    if forces is not None:
        style = (max_width, force_color, cmap, force_scale, vmax, legend, colorbar)
        handles += _draw_forces(ax, assembly, forces, segs, idx, box, style)
    if disks and legend:
        from matplotlib.lines import Line2D

        handles.append(
            Line2D(
                [],
                [],
                color="0.7",
                marker="o",
                markerfacecolor="none",
                linestyle="none",
                markersize=6,
                label="disk outline",
            )
        )
    _frame(ax, box, scale, "R_avg" if units == "mean radius" else "L_x")
    ax.legend_handles_ = handles
    if handles and legend != "collect":
        ax.legend(
            handles=handles,
            loc="upper left",
            bbox_to_anchor=(1.01, 1.0),
            fontsize=8,
            frameon=False,
        )
    return ax


def _draw_polygons(ax, assembly):
    """Fill the polygons by number of sides; the legend handles."""
    from matplotlib.patches import Patch, PathPatch

    colours = _polygon_colours()
    for n_sides, path in polygon_paths(assembly).items():
        ax.add_patch(PathPatch(path, facecolor=colours[n_sides], edgecolor="none", zorder=0))
    return [
        Patch(facecolor=colours[n], label=f"{n} sides" if n < MAX_SIDES else f"{n}+ sides")
        for n in range(3, MAX_SIDES + 1)
    ]


def _draw_disks(ax, assembly, box):
    """Outline every disk (its periodic copies that reach into the cell)."""
    from matplotlib.collections import EllipseCollection

    x = assembly.x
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
            edgecolors="0.7",
            linewidths=0.3,
            zorder=1,
        )
    )


def _draw_forces(ax, assembly, forces, segs, idx, box, style):
    """The force lines (width and colour by ``|f| / force_scale``); the legend handles."""
    from matplotlib.collections import LineCollection
    from matplotlib.lines import Line2D

    max_width, force_color, cmap, force_scale, vmax, legend, colorbar = style
    f = np.asarray(forces, float)
    f = np.abs(f) if f.ndim == 1 else np.hypot(f[:, 0], f[:, 1])
    mean = float(f.mean()) if f.size else 0.0
    unit = force_scale if force_scale else (mean if mean > 0 else 1.0)
    rel = f / unit
    if vmax is None:
        vmax = float(np.percentile(rel, 99.5)) if rel.size else 1.0
    vmax = vmax if vmax > 0 else 1.0
    if max_width is None:
        width_pt = ax.figure.get_size_inches()[0] * ax.get_position().width * 72.0
        v_lo, v_hi = view(box)
        max_width = 0.7 * width_pt / (v_hi[0] - v_lo[0]) * float(np.mean(assembly.r))
    order = np.argsort(rel[idx], kind="stable")  # strong chains on top
    s, v = segs[order], np.minimum(rel[idx][order], vmax)
    lines = LineCollection(s, linewidths=max_width * v / vmax, capstyle="round", zorder=2)
    if force_color is None:
        lines.set_array(v)
        lines.set_cmap(cmap)
        lines.set_clim(0.0, vmax)
    else:
        lines.set_color(force_color)
    ax.add_collection(lines)
    ax.force_mappable = lines
    handles = []
    if legend:
        colour = None
        for m in _round_marks(vmax):
            if force_color is None:
                colour = lines.cmap(lines.norm(m))
            handles.append(
                Line2D(
                    [],
                    [],
                    color=force_color or colour,
                    linewidth=max_width * m / vmax,
                    solid_capstyle="round",
                    label=f"|f| = {m:g} <|f|>",
                )
            )
    if colorbar and force_color is None:
        cb = ax.figure.colorbar(lines, ax=ax, shrink=0.8, pad=0.02, extend="max")
        cb.set_label("|f| / mean |f|")
    return handles


def _round_marks(vmax):
    """Up to four round values up to ``vmax`` for the line-width legend."""
    marks = [m for m in (0.25, 0.5, 1.0, 1.5, 2.0, 3.0, 4.0, 6.0, 8.0) if m <= vmax * (1 + 1e-9)]
    return marks[-4:] or [float(vmax)]


def _frame(ax, box, scale, name):
    """Limits (the :func:`view`), equal axes, the outline of a sheared cell, unit ticks."""
    v_lo, v_hi = view(box)
    ax.set_xlim(v_lo[0], v_hi[0])
    ax.set_ylim(v_lo[1], v_hi[1])
    ax.set_aspect("equal")
    if is_matrix(box):  # the cell itself, inside the region drawn
        corners = np.array([[0, 0], [1, 0], [1, 1], [0, 1], [0, 0]]) @ cell_matrix(box).T
        ax.plot(*corners.T, color="0.3", linewidth=0.8, linestyle="--", zorder=4)
    _unit_ticks(ax, (v_lo, v_hi), scale, name)


def _unit_ticks(ax, region, scale, name):
    """Ticks in units of ``scale`` (``x / R_avg``), at round numbers, over ``region``
    ``(lo, hi)``."""
    from matplotlib.ticker import FuncFormatter, MaxNLocator

    lo, hi = region
    for axis, a, b in ((ax.xaxis, lo[0], hi[0]), (ax.yaxis, lo[1], hi[1])):
        locator = MaxNLocator(nbins=6, steps=[1, 2, 2.5, 5, 10])
        ticks = locator.tick_values(a / scale, b / scale)
        ticks = ticks[(ticks >= a / scale - 1e-9) & (ticks <= b / scale + 1e-9)]
        axis.set_ticks(ticks * scale)
        axis.set_major_formatter(FuncFormatter(lambda v, _pos: f"{v / scale:.4g}"))
    ax.set_xlabel(f"x / {name}")
    ax.set_ylabel(f"y / {name}")
    ax.tick_params(labelsize=8)


def plot_force_chains(
    assembly,
    loadings=("K", "G_pure"),
    polygons=False,
    disks=None,
    solver="auto",
    panel_size=6.5,
    title=None,
):
    """Exact contact forces of unit loadings (eq. 25), one panel each, on one force scale.

    Every panel draws ``|f| / mean |f|`` of its own loading (each loading is a unit strain, so
    only the pattern is comparable), with one colour bar and one line-width legend for all.

    Parameters
    ----------
    assembly : Assembly
    loadings : sequence of str
        Names of :data:`granbounds.analysis.moduli.LOADINGS`.
    polygons : bool
        Fill the polygons by number of sides (with their legend) under the forces.
    disks : bool, optional
        Outline the disks (default: up to 2,000 particles, where they are still visible).
    solver : str
    panel_size : float
        Width of one panel in inches.
    title : str, optional

    Returns
    -------
    matplotlib Figure
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ..analysis.moduli import solve_fields
    from ..planar.faces import polygons as find_polygons

    pruned, _ = assembly.without_rattlers()
    faces = find_polygons(pruned)
    rel = {}
    for name in loadings:  # one exact solve per loading
        fields = solve_fields(pruned, name, solver=solver, faces=faces)
        f = np.hypot(*fields.duals["exact"].T)
        rel[name] = f / (f.mean() if f.mean() > 0 else 1.0)
    vmax = float(np.percentile(np.concatenate(list(rel.values())), 99.5))
    n = len(loadings)
    v_lo, v_hi = view(pruned.box)
    aspect = (v_hi[1] - v_lo[1]) / (v_hi[0] - v_lo[0])
    fig, axes = plt.subplots(
        1,
        n,
        figsize=(panel_size * n + 1.2, panel_size * aspect + 0.9),
        squeeze=False,
        layout="constrained",
    )
    axes = axes[0]
    for i, (ax, name) in enumerate(zip(axes, loadings, strict=True)):
        plot_assembly(
            pruned,
            forces=rel[name],
            ax=ax,
            polygons=polygons,
            disks=pruned.n_particles <= 2000 if disks is None else disks,
            force_scale=1.0,
            vmax=vmax,
            legend="collect",
            colorbar=False,
        )
        ax.set_title(LOADING_TITLES.get(name, name), fontsize=10)
        if i:
            ax.set_ylabel("")
    handles = axes[0].legend_handles_
    fig.legend(
        handles=handles, loc="outside lower center", ncol=len(handles), fontsize=9, frameon=False
    )
    cb = fig.colorbar(axes[-1].force_mappable, ax=list(axes), shrink=0.75, pad=0.01, extend="max")
    cb.set_label("contact force |f| / mean |f| (line width and colour)")
    if title:
        fig.suptitle(title, fontsize=11)
    return fig
