"""Simple triangulations of a rectangle for verification and tests (no gmsh needed)."""
from __future__ import annotations

import numpy as np
from scipy.spatial import Delaunay

from .grid import Grid


def rectangle_triangles(
    nx: int,
    ny: int,
    box: tuple[float, float, float, float] = (0.0, 0.0, 1.0, 1.0),
    *,
    perturbation: float = 0.0,
    pattern: str = "alternating",
    seed: int = 0,
) -> Grid:
    """Triangulate an ``nx`` x ``ny`` lattice of ``box`` (xmin, ymin, xmax, ymax).

    ``pattern`` "alternating" flips the diagonal in a checkerboard, "right" splits every
    lattice cell along the same diagonal, "delaunay" triangulates the (perturbed) points.
    ``perturbation`` moves interior
    nodes by up to that fraction of the cell size (seeded, deterministic); boundary nodes slide
    only along their side.
    """
    x0, y0, x1, y1 = box
    hx, hy = (x1 - x0) / nx, (y1 - y0) / ny
    i, j = np.meshgrid(np.arange(nx + 1), np.arange(ny + 1), indexing="xy")
    pts = np.column_stack([x0 + i.ravel() * hx, y0 + j.ravel() * hy])
    if perturbation:
        rng = np.random.default_rng(seed)
        d = (rng.random(pts.shape) - 0.5) * 2 * perturbation * np.array([hx, hy])
        ii, jj = i.ravel(), j.ravel()
        d[(ii == 0) | (ii == nx), 0] = 0.0
        d[(jj == 0) | (jj == ny), 1] = 0.0
        pts = pts + d
    if pattern == "delaunay":
        return Grid.from_cells(pts, Delaunay(pts).simplices)
    ci, cj = np.meshgrid(np.arange(nx), np.arange(ny), indexing="xy")
    ci, cj = ci.ravel(), cj.ravel()
    n00 = cj * (nx + 1) + ci
    n10, n01, n11 = n00 + 1, n00 + nx + 1, n00 + nx + 2
    if pattern == "right":
        flip = np.zeros(ci.size, dtype=bool)
    elif pattern == "alternating":
        flip = (ci + cj) % 2 == 1
    else:
        raise ValueError(f"unknown pattern {pattern!r}: use 'alternating', 'right' or 'delaunay'")
    t1 = np.where(flip[:, None], np.column_stack([n00, n10, n01]), np.column_stack([n00, n10, n11]))
    t2 = np.where(flip[:, None], np.column_stack([n10, n11, n01]), np.column_stack([n00, n11, n01]))
    return Grid.from_cells(pts, np.vstack([t1, t2]))
