"""The split grid on gmsh meshes of crafted networks and of Salt Cove."""
from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest
import scipy.sparse as sps
from scipy.sparse.csgraph import connected_components

from lattice import check_grid_invariants
from refstate_dfm.geometry.cleanup import clean_network
from refstate_dfm.geometry.mesher import mesh_network
from refstate_dfm.geometry.network import read_network_csv
from refstate_dfm.grids.mdgrid import build_mdgrid

BOX = (0.0, 0.0, 10.0, 10.0)
# segments, expected (blocks, holes), expected node-copy histogram of fracture nodes (copies > 2)
CASES = {
    "single": ([[3.0, 3.0, 7.0, 6.0]], (1, 1), {3: 0, 4: 0}),
    "T": ([[2.0, 5.0, 8.0, 5.0], [5.0, 5.0, 5.2, 8.0]], (1, 1), {3: 1, 4: 0}),
    "X": ([[2.0, 2.0, 8.0, 8.0], [2.0, 8.0, 8.0, 2.0]], (1, 1), {3: 0, 4: 1}),
    "touching": ([[0.0, 4.0, 6.0, 5.0]], (1, 0), {3: 0, 4: 0}),
    "crossing": ([[0.0, 4.0, 10.0, 6.0]], (2, 0), {3: 0, 4: 0}),
}


@pytest.mark.parametrize("name", sorted(CASES))
def test_crafted_networks(name: str) -> None:
    segs, (blocks, holes), high = CASES[name]
    net, _ = clean_network(np.array(segs), BOX, 1e-3)
    md = build_mdgrid(mesh_network(net, BOX, 0.5, 2.0, quiet=True), BOX)
    g = md.matrix
    check_grid_invariants(g, 100.0)
    assert md.interface.num_cells == 2 * md.fracture.num_cells
    assert g.num_nodes - g.num_faces + g.num_cells == blocks - holes
    assert md.num_blocks == blocks
    copies = md.node_copies[md.fracture.mesh_node]
    for k, n in high.items():
        assert np.count_nonzero(copies == k) == n
    # tips are single copies; every other fracture node is split
    assert np.all(copies[md.fracture.tips[:, 0]] == 1)
    assert np.count_nonzero(copies == 1) == md.fracture.tips.shape[0]


def salt_cove_path() -> Path:
    return Path(os.environ.get("REFSTATE_DFM_DATA", Path(__file__).parents[2] / "shared" / "data")) \
        / "salt_cove_fractures_vertical.csv"


def test_salt_cove_paper_resolution() -> None:
    """Salt Cove at 1 m / 30 m: ~17k triangles, ~1.6k fracture cells, min angle 7.4 degrees."""
    box, segs = read_network_csv(salt_cove_path())
    net, report = clean_network(segs, box, 1e-3)
    md = build_mdgrid(mesh_network(net, box, 1.0, 30.0, quiet=True), box)
    s = md.summary()
    print("\nSalt Cove 1 m / 30 m:", s)
    assert 15_000 <= s["matrix_cells"] <= 19_000
    assert 1_400 <= s["fracture_cells"] <= 1_800
    assert s["interface_cells"] == 2 * s["fracture_cells"]
    assert s["min_angle_deg"] == pytest.approx(7.4, abs=0.1)
    assert s["min_angle_deg"] == pytest.approx(report.smallest_angle_deg, abs=1e-6)
    check_grid_invariants(md.matrix, 1000.0 * 1000.0)
    g = md.matrix
    # intersections: every fracture node of degree >= 3 has as many copies as incident cells
    # (the network's own cells all meet there), tips have one copy
    deg = md.fracture.node_degree
    copies = md.node_copies[md.fracture.mesh_node]
    np.testing.assert_array_equal(copies[deg >= 3], deg[deg >= 3])
    np.testing.assert_array_equal(copies[deg == 2], 2)
    # Topology of the cut: each fracture cluster (connected component of the fracture graph;
    # none touches the boundary here) adds one boundary loop, and each independent cycle of the
    # fracture graph cuts out one block. So blocks = 1 + cycle rank and V - E + F = blocks - clusters.
    fc = md.fracture.cell_nodes
    nv = md.fracture.nodes.shape[0]
    adj = sps.coo_matrix((np.ones(len(fc)), (fc[:, 0], fc[:, 1])), shape=(nv, nv))
    clusters = connected_components(adj, directed=False)[0]
    assert md.num_blocks == 1 + len(fc) - nv + clusters
    assert g.num_nodes - g.num_faces + g.num_cells == md.num_blocks - clusters
