"""Topology invariants of the grid and of the split mixed-dimensional grid."""
from __future__ import annotations

import numpy as np
import pytest

from lattice import NETWORKS, check_grid_invariants, lattice_mesh
from refstate_dfm.grids import Grid, GridError
from refstate_dfm.grids.mdgrid import FRACTURE_WALL, build_mdgrid
from refstate_dfm.grids.structured import rectangle_triangles

BOX = (0.0, 0.0, 1.0, 1.0)

# (blocks, holes) of the split domain, expected node copies {copies: how many fracture nodes}
EXPECTED = {
    "single": (1, 1, {1: 2, 2: 3}),
    "inclined": (1, 1, {1: 2, 2: 3}),
    "T": (1, 1, {1: 3, 2: 4, 3: 1}),
    "X": (1, 1, {1: 4, 2: 4, 4: 1}),
    "touching": (1, 0, {1: 1, 2: 4}),
    "crossing": (2, 0, {2: 9}),
    "single_element": (1, 1, {1: 2}),
}


@pytest.mark.parametrize("name", sorted(NETWORKS))
def test_split_grid_topology(name: str) -> None:
    mesh = lattice_mesh(NETWORKS[name])
    md = build_mdgrid(mesh, BOX)
    g, fr, itf = md.matrix, md.fracture, md.interface
    check_grid_invariants(g, 1.0)
    nfc = fr.num_cells
    assert nfc == len(mesh.fracture_edges)
    assert itf.num_cells == 2 * nfc
    # every split face copy has exactly one cell; every other face is interior or outer boundary
    assert np.all(g.face_cells[itf.matrix_face, 1] == -1)
    assert np.unique(itf.matrix_face).size == 2 * nfc
    assert np.all(md.face_side[itf.matrix_face] == FRACTURE_WALL)
    # the two copies coincide geometrically, with opposite normals; side 1 has outward +n
    f1, f2 = itf.matrix_face[:nfc], itf.matrix_face[nfc:]
    np.testing.assert_allclose(g.face_centers[f1], g.face_centers[f2], atol=1e-14)
    np.testing.assert_allclose(g.face_normals[f1], -g.face_normals[f2], atol=1e-14)
    n_unit = g.face_normals[f1] / g.face_areas[f1, None]
    np.testing.assert_allclose(n_unit, fr.normals, atol=1e-14)
    np.testing.assert_allclose(g.face_areas[f1], fr.cell_volumes, rtol=1e-14)
    # the mortar cell's matrix cell is the face's only cell
    np.testing.assert_array_equal(itf.matrix_cell, g.face_cells[itf.matrix_face, 0])
    # node copies: 1 at a tip, 2 along a fracture or at a boundary end, 3 at a T, 4 at an X
    blocks, holes, copies = EXPECTED[name]
    got = np.bincount(md.node_copies[fr.mesh_node])
    assert {k: int(v) for k, v in enumerate(got) if v} == copies
    assert np.all(md.node_copies[np.setdiff1d(np.arange(md.node_copies.size), fr.mesh_node)] == 1)
    # split nodes sit at their parent's position
    np.testing.assert_array_equal(g.nodes, mesh.points[md.node_parent])
    # Euler characteristic of the split grid: components minus holes
    assert g.num_nodes - g.num_faces + g.num_cells == blocks - holes
    assert md.num_blocks == blocks
    # tips have degree 1 and lie inside; boundary ends on the box
    assert np.all(md.node_copies[fr.mesh_node[fr.tips[:, 0]]] == 1)
    assert np.all(md.node_copies[fr.mesh_node[fr.boundary_ends[:, 0]]] == 2)


def test_boundary_side_tags() -> None:
    md = build_mdgrid(lattice_mesh(NETWORKS["X"]), BOX)
    g = md.matrix
    for side, (axis, value) in {"left": (0, 0.0), "right": (0, 1.0), "bottom": (1, 0.0), "top": (1, 1.0)}.items():
        faces = md.side_faces(side)
        assert faces.size == 8
        np.testing.assert_allclose(g.face_centers[faces, axis], value)
    assert np.all((md.face_side >= 0) == g.boundary_faces)


def test_interface_projections_and_jump() -> None:
    md = build_mdgrid(lattice_mesh(NETWORKS["inclined"]), BOX)
    fr, itf = md.fracture, md.interface
    nfc, nm = fr.num_cells, itf.num_cells
    # fracture -> mortar copies to both sides; mortar -> fracture sums them
    ones = np.ones(nfc)
    np.testing.assert_array_equal(itf.mortar_to_fracture() @ (itf.fracture_to_mortar() @ ones), 2 * ones)
    assert itf.mortar_to_matrix().shape == (md.matrix.num_faces, nm)
    assert itf.mortar_to_matrix(2).shape == (2 * md.matrix.num_faces, 2 * nm)
    # jump: side 2 displaced by d along n and s along t, side 1 at rest -> [u] = (s, d)
    u_m = np.zeros((nm, 2))
    u_m[nfc:] = 0.3 * fr.normals + 0.1 * fr.tangents
    jump = (itf.jump(fr.rotations()) @ u_m.ravel()).reshape(-1, 2)
    np.testing.assert_allclose(jump, np.tile([0.1, 0.3], (nfc, 1)), atol=1e-15)
    # a rigid translation of both sides has no jump
    u_m[:] = [0.2, -0.5]
    np.testing.assert_allclose(itf.jump(fr.rotations()) @ u_m.ravel(), 0.0, atol=1e-15)


def test_intersection_records() -> None:
    md = build_mdgrid(lattice_mesh(NETWORKS["X"]), BOX)
    ix = md.fracture.intersections
    assert ix.num == 1
    np.testing.assert_allclose(ix.point[0], [0.5, 0.5])
    cells = ix.cells_of(0)
    assert cells.size == 4 and np.unique(md.fracture.polyline[cells]).size == 2
    # each listed end is the one touching the intersection
    ends = ix.ends[ix.indptr[0]:ix.indptr[1]]
    np.testing.assert_array_equal(md.fracture.cell_nodes[cells, ends], ix.node[0])
    assert md.fracture.internal_faces.shape[0] == 4  # 2 per arm pair along each polyline


def test_unfractured_grid_and_orientation_fix() -> None:
    g = rectangle_triangles(5, 3, (0.0, -2.0, 3.0, 1.0), perturbation=0.15, pattern="delaunay", seed=3)
    check_grid_invariants(g, 9.0)
    cw = Grid.from_cells(g.nodes, g.cell_nodes[:, ::-1])
    np.testing.assert_allclose(cw.cell_volumes.sum(), 9.0)


def test_rejects_bad_meshes() -> None:
    mesh = lattice_mesh(NETWORKS["single"])
    with pytest.raises(GridError, match="degenerate"):
        Grid.from_cells(np.array([[0, 0], [1, 0], [2, 0.0]]), np.array([[0, 1, 2]]))
    bad = mesh.fracture_edges.copy()
    bad[0] = [0, 80]  # not a triangle edge
    mesh.fracture_edges = bad
    with pytest.raises(GridError, match=r"not triangle edges: \[0\]"):
        build_mdgrid(mesh, BOX)
    boundary = lattice_mesh([(0, 0, 3, 0)])
    with pytest.raises(GridError, match="outer boundary"):
        build_mdgrid(boundary, BOX)
    with pytest.raises(GridError, match="neither on the box"):
        build_mdgrid(lattice_mesh(NETWORKS["single"]), (0.0, 0.0, 2.0, 1.0))


def test_split_is_deterministic() -> None:
    a = build_mdgrid(lattice_mesh(NETWORKS["X"]), BOX)
    b = build_mdgrid(lattice_mesh(NETWORKS["X"]), BOX)
    np.testing.assert_array_equal(a.matrix.cell_nodes, b.matrix.cell_nodes)
    np.testing.assert_array_equal(a.interface.matrix_face, b.interface.matrix_face)


def test_no_fractures() -> None:
    mesh = lattice_mesh([])
    md = build_mdgrid(mesh, BOX)
    check_grid_invariants(md.matrix, 1.0)
    assert md.fracture.num_cells == 0 and md.interface.num_cells == 0
    assert md.summary()["intersections"] == 0 and md.num_blocks == 1
