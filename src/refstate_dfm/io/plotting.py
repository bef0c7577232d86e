"""Figures of the fracture network and the mesh (matplotlib, Agg canvas, no pyplot state)."""
from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib import colormaps
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.collections import LineCollection
from matplotlib.colors import ListedColormap
from matplotlib.figure import Figure

__all__ = ["plot_network", "plot_mesh", "network_bbox", "plot_history", "plot_fracture_field", "plot_cell_field"]

Box = tuple[float, float, float, float]


def _save(fig: Figure, path: str | os.PathLike[str]) -> Path:
    path = Path(path)
    FigureCanvasAgg(fig)
    fig.savefig(path, dpi=130)
    return path


def _style(ax: Axes, title: str) -> None:
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title(title)


def _draw_box(ax: Axes, box: Sequence[float], **kw: Any) -> None:
    x0, y0, x1, y1 = box
    ax.plot([x0, x1, x1, x0, x0], [y0, y0, y1, y1, y0], **kw)


def network_bbox(points: np.ndarray, pad: float = 0.1) -> Box | None:
    """Bounding box of ``points`` grown by ``pad`` times its larger side (None if empty)."""
    points = np.asarray(points, dtype=float).reshape(-1, 2)
    if points.size == 0:
        return None
    lo, hi = points.min(axis=0), points.max(axis=0)
    margin = pad * max(float((hi - lo).max()), 1e-12)
    return (lo[0] - margin, lo[1] - margin, hi[0] + margin, hi[1] + margin)


def plot_network(network: Any, path: str | os.PathLike[str], *, box: Sequence[float] | None = None,
                 title: str = "Cleaned fracture network") -> Path:
    """Draw the cleaned network (edges coloured by polyline, junctions of degree > 2 marked).

    ``network`` has ``points (Np, 2)``, ``edges (Ne, 2)`` and ``edge_polyline (Ne,)``; ``box``
    (xmin, ymin, xmax, ymax) is outlined when given. The view is the network's bounding box.
    """
    pts = np.asarray(network.points, dtype=float).reshape(-1, 2)
    edges = np.asarray(network.edges, dtype=np.int64).reshape(-1, 2)
    poly = np.asarray(network.edge_polyline).reshape(-1)
    fig = Figure(figsize=(7, 6), layout="constrained")
    ax = fig.add_subplot()
    if edges.size:
        segs = pts[edges]
        lc = LineCollection(segs, cmap="tab20", linewidths=1.2)
        lc.set_array(poly % 20)
        lc.set_clim(0, 19)
        ax.add_collection(lc)
        degree = np.bincount(edges.ravel(), minlength=len(pts))
        junction = degree > 2
        ax.plot(pts[junction, 0], pts[junction, 1], "k.", ms=3, label="junctions (degree > 2)")
        ax.legend(loc="best", fontsize="small")
    view = network_bbox(pts[np.unique(edges)] if edges.size else pts) or (tuple(box) if box else None)
    if box is not None:
        _draw_box(ax, box, color="0.4", lw=0.8)
    if view is not None:
        ax.set_xlim(view[0], view[2])
        ax.set_ylim(view[1], view[3])
    npoly = int(np.unique(poly).size) if poly.size else 0
    _style(ax, f"{title}: {len(edges)} edges, {npoly} polylines")
    return _save(fig, path)


def plt_colors(name: str, n: int) -> list[tuple[float, float, float, float]]:
    """The first ``n`` colours of a qualitative matplotlib colormap."""
    cmap = colormaps[name]
    return [cmap(i) for i in range(n)]


def _draw_mesh(ax: Axes, mdg: Any, view: Box | None) -> None:
    g = mdg.matrix
    nodes = np.asarray(g.nodes, dtype=float)
    faces = np.asarray(g.face_nodes, dtype=np.int64)
    segs = nodes[faces]
    if view is not None:  # keep only faces near the view (speed on large meshes)
        c = segs.mean(axis=1)
        w = max(view[2] - view[0], view[3] - view[1]) * 0.05
        keep = ((c[:, 0] > view[0] - w) & (c[:, 0] < view[2] + w)
                & (c[:, 1] > view[1] - w) & (c[:, 1] < view[3] + w))
        segs = segs[keep]
    blocks = np.asarray(mdg.cell_block)
    if blocks.size and blocks.max() > 0:  # shade the blocks cut out by fractures
        # the largest block (the surrounding rock) stays white, the others cycle through pastels
        rank = np.empty(blocks.max() + 1, dtype=np.int64)
        rank[np.argsort(-np.bincount(blocks), kind="stable")] = np.arange(rank.size)
        r = rank[blocks]
        colours = np.where(r == 0, 0, 1 + (r - 1) % 9)
        cmap = ListedColormap(["white", *plt_colors("Pastel1", 9)])
        ax.tripcolor(nodes[:, 0], nodes[:, 1], np.asarray(g.cell_nodes), facecolors=colours,
                     cmap=cmap, vmin=-0.5, vmax=9.5, edgecolors="none")
    ax.add_collection(LineCollection(segs, colors="0.45", linewidths=0.25))
    f = mdg.fracture
    if f.num_cells:
        fseg = np.asarray(f.nodes, dtype=float)[np.asarray(f.cell_nodes, dtype=np.int64)]
        ax.add_collection(LineCollection(fseg, colors="tab:red", linewidths=1.0))


def plot_mesh(mdg: Any, path: str | os.PathLike[str], zoom_box: Sequence[float] | None = None) -> Path:
    """Draw the matrix mesh with the fracture cells in red: the whole domain and a zoom.

    The zoom is ``zoom_box`` (xmin, ymin, xmax, ymax) or, by default, the padded bounding box of
    the fracture cells; without fractures only the whole domain is drawn.
    """
    box: Box = tuple(float(v) for v in mdg.box)  # type: ignore[assignment]
    if zoom_box is None and mdg.fracture.num_cells:
        zoom_box = network_bbox(np.asarray(mdg.fracture.nodes))
    panels: list[tuple[str, Box]] = [("Mesh", box)]
    if zoom_box is not None:
        panels.append(("Zoom on the fractures", tuple(float(v) for v in zoom_box)))  # type: ignore[arg-type]
    fig = Figure(figsize=(6.5 * len(panels), 6), layout="constrained")
    s = mdg.summary()
    for k, (title, view) in enumerate(panels):
        ax = fig.add_subplot(1, len(panels), k + 1)
        _draw_mesh(ax, mdg, None if k == 0 else view)
        ax.set_xlim(view[0], view[2])
        ax.set_ylim(view[1], view[3])
        if k == 0 and zoom_box is not None:
            _draw_box(ax, zoom_box, color="tab:blue", lw=0.8)
        _style(ax, title)
    fig.suptitle(f"{s['matrix_cells']} triangles, {s['fracture_cells']} fracture cells, "
                 f"min angle {s['min_angle_deg']:.1f}°")
    return _save(fig, path)


def plot_history(init: Any, path: str | os.PathLike[str]) -> Path:
    """Initializer convergence: scaled increment per variable, Newton iterations, states."""
    fig = Figure(figsize=(11, 3.6))
    axs = fig.subplots(1, 3)
    it = [h.iteration for h in init.history]
    names = sorted({k for h in init.history for k in h.increment_norms})
    for name in names:
        vals = [max(h.increment_norms.get(name, 0.0), 1e-18) for h in init.history]
        axs[0].semilogy(it, vals, marker="o", label=name)
    axs[0].set_xlabel("initializer iteration")
    axs[0].set_ylabel("scaled increment (rms)")
    axs[0].legend(fontsize=7)
    axs[1].bar(it, [h.newton_iterations for h in init.history], color="tab:gray")
    axs[1].set_xlabel("initializer iteration")
    axs[1].set_ylabel("Newton iterations")
    for key, color in (("open", "tab:red"), ("stick", "tab:blue"), ("slip", "tab:orange")):
        axs[2].plot(it, [getattr(h, key) for h in init.history], marker="o", color=color, label=key)
    axs[2].set_xlabel("initializer iteration")
    axs[2].set_ylabel("fracture cells")
    axs[2].legend(fontsize=7)
    fig.suptitle(f"{init.method}: {init.stop_reason[:80]}", fontsize=9)
    fig.tight_layout()
    return _save(fig, path)


def plot_fracture_field(mdg: Any, values: np.ndarray, path: str | os.PathLike[str], *, label: str,
                        zoom_box: Sequence[float] | None = None, cmap: str = "viridis") -> Path:
    """A field on the fracture cells, drawn as coloured segments."""
    fr = mdg.fracture
    fig = Figure(figsize=(6.4, 5.6))
    ax = fig.subplots()
    segs = fr.nodes[fr.cell_nodes]
    lc = LineCollection(segs, array=np.asarray(values, dtype=float), cmap=colormaps[cmap], linewidths=2.0)
    ax.add_collection(lc)
    fig.colorbar(lc, ax=ax, label=label, shrink=0.85)
    view = zoom_box or network_bbox(fr.nodes) or mdg.box
    ax.set_xlim(view[0], view[2])
    ax.set_ylim(view[1], view[3])
    _style(ax, label)
    return _save(fig, path)


def plot_cell_field(mdg: Any, values: np.ndarray, path: str | os.PathLike[str], *, label: str,
                    zoom_box: Sequence[float] | None = None, cmap: str = "magma") -> Path:
    """A cell field of the matrix (tripcolor), the fractures drawn on top."""
    from matplotlib.tri import Triangulation

    g, fr = mdg.matrix, mdg.fracture
    fig = Figure(figsize=(6.4, 5.6))
    ax = fig.subplots()
    tri = Triangulation(g.nodes[:, 0], g.nodes[:, 1], g.cell_nodes)
    values = np.asarray(values, dtype=float)
    view = zoom_box or mdg.box
    c = g.cell_centers
    inside = (c[:, 0] >= view[0]) & (c[:, 0] <= view[2]) & (c[:, 1] >= view[1]) & (c[:, 1] <= view[3])
    lim = (values[inside].min(), values[inside].max()) if inside.any() else (None, None)
    pc = ax.tripcolor(tri, facecolors=values, cmap=colormaps[cmap], shading="flat", vmin=lim[0], vmax=lim[1])
    fig.colorbar(pc, ax=ax, label=label, shrink=0.85)
    if fr.num_cells:
        ax.add_collection(LineCollection(fr.nodes[fr.cell_nodes], colors="w", linewidths=0.8))
    ax.set_xlim(view[0], view[2])
    ax.set_ylim(view[1], view[3])
    _style(ax, label)
    return _save(fig, path)
