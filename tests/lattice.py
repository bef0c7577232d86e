"""Fractured lattice meshes for grid tests that need no gmsh: fractures along lattice lines."""
from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from refstate_dfm.grids import Grid
from refstate_dfm.grids.structured import rectangle_triangles

# Networks on an 8 x 8 lattice of the unit square, as lattice-index segments (i0, j0, i1, j1).
NETWORKS = {
    "single": [(2, 4, 6, 4)],
    "inclined": [(2, 2, 6, 6)],
    "T": [(2, 4, 6, 4), (4, 4, 4, 7)],
    "X": [(2, 4, 6, 4), (4, 2, 4, 6)],
    "touching": [(0, 4, 4, 4)],
    "crossing": [(0, 4, 8, 4)],
    "single_element": [(3, 4, 4, 4)],
}


def lattice_mesh(segments, n: int = 8, pattern: str = "right") -> SimpleNamespace:
    """A TriMesh-like object: an ``n`` x ``n`` lattice with fracture edges along ``segments``.

    Diagonal segments follow the lattice diagonals, which are triangle edges with
    ``pattern="right"``.
    """
    g = rectangle_triangles(n, n, pattern=pattern)

    def idx(i: int, j: int) -> int:
        return j * (n + 1) + i

    edges, poly = [], []
    for k, (i0, j0, i1, j1) in enumerate(segments):
        m = max(abs(i1 - i0), abs(j1 - j0))
        di, dj = (i1 - i0) // m, (j1 - j0) // m
        for s in range(m):
            edges.append((idx(i0 + s * di, j0 + s * dj), idx(i0 + (s + 1) * di, j0 + (s + 1) * dj)))
            poly.append(k)
    return SimpleNamespace(points=np.asarray(g.nodes), triangles=np.asarray(g.cell_nodes),
                           fracture_edges=np.array(edges, dtype=int).reshape(-1, 2),
                           fracture_polyline=np.array(poly, dtype=int))


def check_grid_invariants(g: Grid, area: float) -> None:
    assert np.all(g.cell_volumes > 0)
    assert g.cell_volumes.sum() == pytest.approx(area, rel=1e-12)
    # outward normals of each cell close: sum_f s_f n_f = 0
    closure = g.divergence() @ g.face_normals
    assert np.abs(closure).max() <= 1e-12 * g.face_areas.max()
    # every face has one or two cells, every cell three distinct faces
    assert np.all(g.face_cells[:, 0] >= 0)
    counts = np.bincount(g.cell_faces.ravel(), minlength=g.num_faces)
    np.testing.assert_array_equal(counts, 1 + (g.face_cells[:, 1] >= 0))
    # the normal points out of face_cells[:, 0]
    d = g.face_centers - g.cell_centers[g.face_cells[:, 0]]
    assert np.all(np.einsum("ij,ij->i", d, g.face_normals) > 0)
