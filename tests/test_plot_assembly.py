"""The force-chain figure of ``granbounds demo`` (granbounds.plot.assembly)."""

from __future__ import annotations

import io

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402

from granbounds import generate_packing, polygons  # noqa: E402
from granbounds.analysis.moduli import solve_fields  # noqa: E402
from granbounds.plot.assembly import (  # noqa: E402
    MAX_SIDES,
    _polygon_colours,
    plot_assembly,
    plot_force_chains,
    polygon_paths,
)


@pytest.fixture(scope="module")
def packing():
    # a low coordination number: many large polygons (9+ sides)
    return generate_packing(400, 3.4, seed=5).with_stiffness(kn=1.0, kt=0.4)


def _shoelace(v):
    x, y = v[:, 0], v[:, 1]
    return 0.5 * (np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)))


def test_polygons_are_whole_outlines_that_tile_the_cell(packing):
    pruned, _ = packing.without_rattlers()
    faces = polygons(pruned)
    paths = polygon_paths(pruned)
    assert set(paths) <= set(range(3, MAX_SIDES + 1))
    for n, path in paths.items():
        # every polygon copy is one closed sub-path (MOVETO ... CLOSEPOLY), not a fan
        subs = path.to_polygons(closed_only=True)
        copies = [s for s in subs if len(s) >= 4]
        assert len(copies) == int((path.codes == path.MOVETO).sum())
        for sub in copies:
            assert len(sub) - 1 >= 3 and (n == MAX_SIDES or len(sub) - 1 == n)
        assert all(abs(_shoelace(s[:-1])) > 0 for s in copies)
    counts = {
        n: int(((faces.sizes >= n) if n == MAX_SIDES else (faces.sizes == n)).sum())
        for n in range(3, MAX_SIDES + 1)
    }
    assert sum(counts.values()) == faces.n_polygons
    g = np.stack(
        np.meshgrid(
            (np.arange(200) + 0.5) / 200 * pruned.box[0],
            (np.arange(200) + 0.5) / 200 * pruned.box[1],
        ),
        axis=-1,
    ).reshape(-1, 2)
    inside = np.zeros(len(g), int)
    for path in paths.values():
        for sub in path.to_polygons(closed_only=True):
            from matplotlib.path import Path

            inside += Path(sub).contains_points(g)
    # every sample point of the cell lies in exactly one polygon (periodic copies included)
    assert np.mean(inside == 1) > 0.995
    assert (faces.sizes >= 9).any()  # the packing does have polygons of 9+ sides


def _render(ax_fn, dpi=200):
    fig, ax = plt.subplots(figsize=(5, 5))
    ax_fn(ax)
    ax.set_axis_off()
    ax.set_position([0, 0, 1, 1])
    buf = io.BytesIO()
    fig.savefig(buf, format="rgba", dpi=dpi)
    side = int(round(5 * dpi))
    plt.close(fig)
    return np.frombuffer(buf.getvalue(), np.uint8).reshape(side, side, 4)[..., :3].astype(int)


def test_filled_polygons_have_no_seams(packing):
    from matplotlib.patches import PathPatch

    pruned, _ = packing.without_rattlers()

    def filled(ax):
        plot_assembly(
            pruned, polygons=True, disks=False, network=False, legend=False, colorbar=False, ax=ax
        )

    def outlines(ax):  # the polygon boundaries, 1.5 pt wide: where colours may blend
        for path in polygon_paths(pruned).values():
            ax.add_patch(PathPatch(path, facecolor="none", edgecolor="k", linewidth=1.5))
        ax.set_xlim(0, pruned.box[0])
        ax.set_ylim(0, pruned.box[1])
        ax.set_aspect("equal")

    img = _render(filled)[5:-5, 5:-5].reshape(-1, 3)
    edge = (_render(outlines)[5:-5, 5:-5].reshape(-1, 3) < 250).any(axis=1)
    colours = np.array([c[:3] for c in _polygon_colours().values()]) * 255
    nearest = np.abs(img[:, None, :] - colours[None]).max(axis=2).min(axis=1)
    interior = ~edge
    assert interior.mean() > 0.6
    # inside the polygons every pixel has its class colour: no white or blended seams
    assert np.mean(nearest[interior] <= 2) > 0.9995


def test_force_chain_figure_has_scales_legends_and_both_loadings(packing):
    fig = plot_force_chains(packing, polygons=True)
    panels = [ax for ax in fig.axes if ax.get_title()]
    assert [ax.get_title().split(" (")[0] for ax in panels] == [
        "isotropic compression",
        "pure shear",
    ]
    assert panels[0].get_xlabel() == "x / R_avg" and panels[0].get_ylabel() == "y / R_avg"
    labels = [t.get_text() for t in fig.legends[0].get_texts()]
    assert "3 sides" in labels and f"{MAX_SIDES}+ sides" in labels
    assert any(t.startswith("|f| = 1 <|f|>") for t in labels)
    colourbar = [ax for ax in fig.axes if "mean |f|" in ax.get_ylabel()]
    assert len(colourbar) == 1
    # the lines are the exact forces of each loading, width and colour both ~ |f| / mean |f|
    pruned, _ = packing.without_rattlers()
    faces = polygons(pruned)
    for ax, name in zip(panels, ("K", "G_pure"), strict=True):
        f = np.hypot(*solve_fields(pruned, name, faces=faces).duals["exact"].T)
        lines = ax.force_mappable
        rel = np.asarray(lines.get_array())
        vmax = lines.norm.vmax
        assert np.sort(rel)[-1] <= vmax + 1e-12
        expect = np.minimum(f / f.mean(), vmax)
        # every contact appears (periodic copies add a few more rows)
        assert len(rel) >= len(f)
        assert np.allclose(
            np.sort(np.unique(np.round(rel, 10))), np.sort(np.unique(np.round(expect, 10)))
        )
        w = np.asarray(lines.get_linewidths())
        assert np.allclose(w / w.max(), rel / vmax)
    plt.close(fig)


def test_ticks_are_in_units_of_the_mean_radius(packing):
    fig, ax = plt.subplots()
    plot_assembly(packing, legend=False, ax=ax)
    ticks = ax.get_xticks() / np.mean(packing.r)
    labels = [float(t.get_text()) for t in ax.get_xticklabels()]
    assert np.allclose(ticks, labels, rtol=1e-3)
    plt.close(fig)


def test_demo_draws_polygons_on_request(tmp_path, capsys):
    from granbounds.cli import main

    out = tmp_path / "d"
    args = ["demo", "--out", str(out), "--n", "300", "--gamma", "4.5", "--polygons", "-q"]
    assert main(args) == 0
    assert capsys.readouterr().err == ""
    png = (out / "assembly.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n"
    width, height = int.from_bytes(png[16:20], "big"), int.from_bytes(png[20:24], "big")
    assert width > 1.5 * height  # two panels side by side
