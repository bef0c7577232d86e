"""gmsh meshing of cleaned networks, mesh verification, and random networks (hypothesis)."""
from __future__ import annotations

import os
import time
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

from refstate_dfm.geometry import (
    MeshError,
    Network,
    NetworkError,
    TriMesh,
    clean_network,
    mesh_network,
    read_network_csv,
    verify_mesh,
)

DATA = Path(os.environ.get("REFSTATE_DFM_DATA", "/work/shared/data"))
SALT_COVE = DATA / "salt_cove_fractures_vertical.csv"
UNIT = [0.0, 0.0, 1.0, 1.0]


def independent_check(mesh: TriMesh, net: Network, box) -> dict:
    """Conformity checks written independently of verify_mesh."""
    P, T = mesh.points, mesh.triangles
    area = mesh.triangle_areas()
    box_area = (box[2] - box[0]) * (box[3] - box[1])
    assert np.all(area > 0)
    assert abs(area.sum() - box_area) <= 1e-9 * box_area
    edge_count: dict[tuple[int, int], int] = {}
    for tri in T.tolist():
        for k in range(3):
            key = tuple(sorted((tri[k], tri[(k + 1) % 3])))
            edge_count[key] = edge_count.get(key, 0) + 1
    for a, b in mesh.fracture_edges.tolist():
        assert edge_count.get(tuple(sorted((a, b))), 0) in (1, 2)
    # network points are the first nodes, unchanged
    assert np.array_equal(P[: net.num_points], net.points)
    # each network edge covered end to end by fracture edges oriented along it
    for i, (a, b) in enumerate(net.edges.tolist()):
        fe = mesh.fracture_edges[mesh.fracture_network_edge == i]
        assert fe[0, 0] == a and fe[-1, 1] == b
        assert np.array_equal(fe[1:, 0], fe[:-1, 1])
        d = P[b] - P[a]
        assert np.all((P[fe[:, 1]] - P[fe[:, 0]]) @ d > 0)
        assert np.all(mesh.fracture_polyline[mesh.fracture_network_edge == i] == net.edge_polyline[i])
    stats = verify_mesh(mesh)
    assert stats["num_triangles"] == T.shape[0]
    assert stats["num_fracture_edges"] == mesh.fracture_edges.shape[0]
    return stats


def mesh_of(segments, box=UNIT, h=0.05, far=0.2, **kw):
    net, _ = clean_network(np.asarray(segments, dtype=float), box, 1e-3)
    mesh = mesh_network(net, box, h, far, **kw)
    return net, mesh, independent_check(mesh, net, box)


def boundary_mult(mesh: TriMesh) -> np.ndarray:
    """Number of triangles at each fracture edge."""
    te = np.sort(np.concatenate([mesh.triangles[:, [0, 1]], mesh.triangles[:, [1, 2]], mesh.triangles[:, [2, 0]]]), 1)
    keys, counts = np.unique(te[:, 0] * mesh.num_nodes + te[:, 1], return_counts=True)
    fk = np.sort(mesh.fracture_edges, 1)
    return counts[np.searchsorted(keys, fk[:, 0] * mesh.num_nodes + fk[:, 1])]


def test_single_fracture():
    net, mesh, stats = mesh_of([[0.2, 0.3, 0.8, 0.6]])
    assert stats["num_fracture_edges"] >= np.hypot(0.6, 0.3) / 0.05
    assert np.all(boundary_mult(mesh) == 2)
    assert stats["min_angle_deg"] > 20
    assert set(mesh.fracture_polyline.tolist()) == {0}


def test_t_junction():
    net, mesh, stats = mesh_of([[0.2, 0.5, 0.8, 0.5], [0.5, 0.5, 0.5, 0.9]])
    assert net.num_polylines == 3
    assert np.all(boundary_mult(mesh) == 2)
    assert stats["min_angle_deg"] > 20
    deg = np.bincount(mesh.fracture_edges.ravel(), minlength=mesh.num_nodes)
    assert sorted(deg[deg > 0].tolist()).count(3) == 1


def test_x_crossing():
    net, mesh, stats = mesh_of([[0.2, 0.2, 0.8, 0.8], [0.2, 0.8, 0.8, 0.2]])
    deg = np.bincount(mesh.fracture_edges.ravel(), minlength=mesh.num_nodes)
    assert (deg == 4).sum() == 1
    assert stats["min_angle_deg"] > 20
    assert set(mesh.fracture_polyline.tolist()) == {0, 1, 2, 3}


def test_fracture_touching_the_boundary():
    net, mesh, stats = mesh_of([[0.5, 0.5, 1.2, 0.8]])  # clipped at x = 1
    end = np.flatnonzero(net.points[:, 0] == 1.0)
    assert end.size == 1
    assert np.all(boundary_mult(mesh) == 2)  # the fracture is not on the boundary
    # the end node lies on two outer boundary edges
    te = np.sort(np.concatenate([mesh.triangles[:, [0, 1]], mesh.triangles[:, [1, 2]], mesh.triangles[:, [2, 0]]]), 1)
    keys, counts = np.unique(te, axis=0, return_counts=True)
    outer = keys[counts == 1]
    assert np.sum(outer == end[0]) == 2
    assert stats["min_angle_deg"] > 15


def test_fracture_crossing_the_whole_domain():
    net, mesh, stats = mesh_of([[-0.5, 0.3, 1.5, 0.6], [0.4, 0.0, 0.45, 1.0]])
    assert (net.points[:, 0] == 0.0).sum() == 1 and (net.points[:, 0] == 1.0).sum() == 1
    assert (net.points[:, 1] == 0.0).sum() == 1 and (net.points[:, 1] == 1.0).sum() == 1
    assert np.all(boundary_mult(mesh) == 2)
    assert stats["min_angle_deg"] > 15


def test_fracture_ending_at_a_corner():
    net, mesh, stats = mesh_of([[0.0, 0.0, 0.6, 0.5]])
    assert np.array_equal(net.points[0], [0.0, 0.0])
    assert np.array_equal(mesh.points[0], [0.0, 0.0])


def test_empty_network_gives_box_mesh():
    mesh = mesh_network(Network.empty(), [0, 0, 2, 1], 0.05, 0.25)
    stats = verify_mesh(mesh)
    assert mesh.num_fracture_edges == 0 and stats["total_area"] == pytest.approx(2.0, rel=1e-12)
    assert np.allclose(mesh.points[:4], [[0, 0], [2, 0], [2, 1], [0, 1]])
    assert 20 < stats["num_triangles"] < 200


def test_network_edge_on_the_boundary_is_used_as_boundary_curve():
    net = Network([[0.0, 0.2], [0.0, 0.6], [0.5, 0.6]], [[0, 1], [1, 2]], [0, 0])
    mesh = mesh_network(net, UNIT, 0.05, 0.2)
    stats = verify_mesh(mesh)
    mult = boundary_mult(mesh)
    assert stats["num_boundary_fracture_edges"] == (mult == 1).sum() > 0
    assert np.all(mult[mesh.fracture_network_edge == 1] == 2)


def test_algorithms_and_bad_arguments():
    net, _ = clean_network([[0.2, 0.3, 0.8, 0.6]], UNIT)
    for algo in ("delaunay", "meshadapt", 5):
        verify_mesh(mesh_network(net, UNIT, 0.05, 0.2, algorithm=algo))
    with pytest.raises(MeshError, match="unknown algorithm"):
        mesh_network(net, UNIT, 0.05, 0.2, algorithm="quads")
    with pytest.raises(MeshError, match="positive"):
        mesh_network(net, UNIT, 0.0, 0.2)
    with pytest.raises(MeshError, match="h_far"):
        mesh_network(net, UNIT, 0.2, 0.1)
    with pytest.raises(MeshError, match="outside the box"):
        mesh_network(net, [0, 0, 0.5, 0.5], 0.05, 0.2)


def test_deterministic():
    seg = [[0.2, 0.2, 0.8, 0.8], [0.2, 0.8, 0.8, 0.2], [0.1, 0.5, 0.9, 0.55]]
    _, m1, _ = mesh_of(seg)
    _, m2, _ = mesh_of(seg)
    assert np.array_equal(m1.points, m2.points) and np.array_equal(m1.triangles, m2.triangles)
    assert np.array_equal(m1.fracture_edges, m2.fracture_edges)


def test_quiet_prints_nothing(capfd):
    net, _ = clean_network([[0.2, 0.3, 0.8, 0.6], [0.2, 0.6, 0.8, 0.3]], UNIT)
    mesh_network(net, UNIT, 0.05, 0.2, quiet=True)
    out, err = capfd.readouterr()
    assert out == "" and err == ""


def test_verbose_mode_talks(capfd):
    net, _ = clean_network([[0.2, 0.3, 0.8, 0.6]], UNIT)
    mesh_network(net, UNIT, 0.05, 0.2, quiet=False)
    out, _ = capfd.readouterr()
    assert "Meshing" in out


# ---- verify_mesh on crafted bad meshes -------------------------------------------------------
SQUARE = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
TWO = np.array([[0, 1, 2], [0, 2, 3]])


def _fracture_edge_lengths_and_mid(mesh: TriMesh):
    a, b = mesh.points[mesh.fracture_edges[:, 0]], mesh.points[mesh.fracture_edges[:, 1]]
    return np.hypot(*(b - a).T), 0.5 * (a + b)


def test_tip_refinement_grades_the_fracture_elements_towards_the_tips():
    seg = [[0.2, 0.5, 0.8, 0.5]]
    net, plain, _ = mesh_of(seg, h=0.04)
    _, fine, _ = mesh_of(seg, h=0.04, tip_refinement=0.25)
    lp, _ = _fracture_edge_lengths_and_mid(plain)
    lf, mid = _fracture_edge_lengths_and_mid(fine)
    r = np.minimum(np.abs(mid[:, 0] - 0.2), np.abs(mid[:, 0] - 0.8))
    # size at the tips ~ 0.25 h (the first element is at most half of h), graded back to h
    assert lf[np.argmin(r)] <= 0.5 * 0.04 and lp.min() > 0.6 * 0.04
    assert np.all(lf[r > 0.2] > 0.6 * 0.04)  # beyond (1 - 0.25) h / 0.25 = 0.12: unrefined
    assert 1.2 * plain.num_fracture_edges < fine.num_fracture_edges < 3 * plain.num_fracture_edges
    with pytest.raises(MeshError, match="tip_refinement"):
        mesh_of(seg, tip_refinement=0.0)


def test_intersection_refinement_refines_only_at_intersections():
    seg = [[0.2, 0.5, 0.8, 0.5], [0.5, 0.2, 0.5, 0.8]]
    net, fine, _ = mesh_of(seg, h=0.04, intersection_refinement=0.2)
    lf, mid = _fracture_edge_lengths_and_mid(fine)
    d = np.hypot(mid[:, 0] - 0.5, mid[:, 1] - 0.5)
    assert lf[d < 0.02].max() <= 0.5 * 0.04
    tips = np.hypot(*(mid[:, None, :] - np.array([[0.2, 0.5], [0.8, 0.5], [0.5, 0.2], [0.5, 0.8]])[None]).T).min(0)
    assert lf[tips < 0.05].min() > 0.6 * 0.04


@pytest.mark.slow  # a CPU-time ratio: kept out of the default run (timings flake on shared machines)
def test_graded_meshing_costs_about_its_cell_count():
    """gmsh's 1D meshing integrates 1/size along every curve to Mesh.LcIntegrationPrecision; at
    gmsh's 1e-9 the kinks of the graded size made it dominate (docs/accuracy_cost.md). 40 random
    fractures (80 tips, 15 intersections), h_fracture 1, grading 0.05 at both (1.7x the cells):
    measured CPU per cell 1.5x the ungraded mesh's at the mesher's 1e-3, 6.8x at 1e-9; the bound
    3 separates the two with a factor 2 on either side."""
    rng = np.random.default_rng(3)
    c, ang, half = rng.uniform(10, 90, (40, 2)), rng.uniform(0, np.pi, 40), rng.uniform(2.5, 15, 40)
    d = half[:, None] * np.column_stack([np.cos(ang), np.sin(ang)])
    box = (0.0, 0.0, 100.0, 100.0)
    net, _ = clean_network(np.clip(np.column_stack([c - d, c + d]), 0.5, 99.5), box, 1e-2)

    def cpu(**kw):
        best, mesh = np.inf, None
        for _ in range(2):
            t0 = time.process_time()
            mesh = mesh_network(net, box, 1.0, 10.0, **kw)
            best = min(best, time.process_time() - t0)
        return best, mesh

    t_plain, plain = cpu()
    t_graded, graded = cpu(tip_refinement=0.05, intersection_refinement=0.05)
    cells = graded.num_triangles / plain.num_triangles
    assert 1.4 < cells < 2.1  # measured 1.71
    assert t_graded / t_plain < 3.0 * cells


def test_size_at_is_combined_by_min_and_deterministic():
    calls = []

    def size_at(p):
        calls.append(p.shape)
        return np.where(p[:, 0] < 0.5, 0.02, 1.0)

    _, base, _ = mesh_of([], h=0.1, far=0.1)
    _, m1, _ = mesh_of([], h=0.1, far=0.1, size_at=size_at)
    _, m2, _ = mesh_of([], h=0.1, far=0.1, size_at=size_at)
    assert calls and all(c == (1, 2) for c in calls)
    assert np.array_equal(m1.points, m2.points) and np.array_equal(m1.triangles, m2.triangles)
    c = m1.points[m1.triangles].mean(1)
    area = m1.triangle_areas()
    # left half at h = 0.02 (area ~ 0.43 h^2), right half still at h_far = 0.1 (min with 1.0)
    assert np.median(area[c[:, 0] < 0.4]) < 0.43 * 0.03**2
    assert np.median(area[c[:, 0] > 0.6]) > 0.43 * 0.07**2
    assert m1.num_triangles > 5 * base.num_triangles
    with pytest.raises(MeshError, match="size_at"):
        mesh_of([], h=0.1, far=0.1, size_at=lambda p: -np.ones(p.shape[0]))


def test_build_grid_passes_size_at_and_the_scene_refinement():
    from refstate_dfm.meshing import build_grid
    from refstate_dfm.scene import scene_from_dict

    sc = scene_from_dict({"domain": {"box": [0.0, 0.0, 10.0, 10.0]},
                          "fractures": {"segments": [[2.0, 5.0, 8.0, 5.0]]},
                          "mesh": {"h_fracture": 0.5, "h_far": 2.0}})
    plain, _ = build_grid(sc.replace(**{"mesh.tip_refinement": 1.0}))
    default, _ = build_grid(sc)
    fine, _ = build_grid(sc, size_at=lambda p: np.where(p[:, 1] > 8.0, 0.3, 10.0))
    tips, _ = build_grid(sc.replace(**{"mesh.tip_refinement": 0.1}))
    c = fine.matrix.cell_centers[:, 1]
    assert np.sum(c > 8.5) > 4 * np.sum(plain.matrix.cell_centers[:, 1] > 8.5)
    assert tips.fracture.num_cells > default.fracture.num_cells > plain.fracture.num_cells
    assert tips.fracture.cell_volumes.min() < 0.3 * plain.fracture.cell_volumes.min()
    # the [mesh] default grades the tips to 0.5 h_fracture (R = 0.25 * 6 m: h^2/R = 0.33 h is capped)
    assert default.fracture.cell_volumes.min() == pytest.approx(0.5 * plain.fracture.cell_volumes.min(), rel=0.2)


def test_verify_accepts_good_mesh():
    stats = verify_mesh(TriMesh(SQUARE, TWO, [[0, 2]], [0]))
    assert stats["num_fracture_edges"] == 1 and stats["min_angle_deg"] == pytest.approx(45.0)
    assert stats["num_boundary_fracture_edges"] == 0
    stats = verify_mesh(TriMesh(SQUARE, TWO, [[0, 1]], [0]))  # on the outer boundary
    assert stats["num_boundary_fracture_edges"] == 1


def test_verify_rejects_fracture_edge_that_is_not_a_triangle_edge():
    with pytest.raises(MeshError, match=r"fracture edge 0 \[1, 3\] \(polyline 7\) is not an edge of any triangle"):
        verify_mesh(TriMesh(SQUARE, TWO, [[1, 3]], [7]))


def test_verify_rejects_zero_area_triangle():
    pts = np.array([[0.0, 0.0], [1.0, 0.0], [0.5, 1.0], [0.5, 0.0]])
    tri = np.array([[0, 3, 2], [3, 1, 2], [0, 1, 3]])  # last one is flat
    with pytest.raises(MeshError, match=r"triangle 2 \[0, 1, 3\] has zero area"):
        verify_mesh(TriMesh(pts, tri, np.zeros((0, 2)), []))


def test_verify_rejects_inverted_triangle():
    with pytest.raises(MeshError, match=r"triangle 1 \[0, 3, 2\] is inverted"):
        verify_mesh(TriMesh(SQUARE, [[0, 1, 2], [0, 3, 2]], np.zeros((0, 2)), []))


def test_verify_rejects_other_defects():
    with pytest.raises(MeshError, match="repeats fracture edge"):
        verify_mesh(TriMesh(SQUARE, TWO, [[0, 2], [2, 0]], [0, 1]))
    with pytest.raises(MeshError, match="belongs to no triangle"):
        verify_mesh(TriMesh(np.vstack([SQUARE, [[2.0, 2.0]]]), TWO, np.zeros((0, 2)), []))
    with pytest.raises(MeshError, match="does not exist"):
        verify_mesh(TriMesh(SQUARE, TWO, [[0, 9]], [0]))
    with pytest.raises(MeshError, match="shared by 3 triangles"):
        pts = np.array([[0.0, 0.0], [1.0, 0.0], [0.5, 1.0], [0.5, -1.0], [0.6, 2.0]])
        verify_mesh(TriMesh(pts, [[0, 1, 2], [1, 0, 3], [0, 1, 4]], np.zeros((0, 2)), []))
    with pytest.raises(MeshError, match="Euler"):  # two disjoint triangles
        pts = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0], [5.0, 0.0], [6.0, 0.0], [5.0, 1.0]])
        verify_mesh(TriMesh(pts, [[0, 1, 2], [3, 4, 5]], np.zeros((0, 2)), []))
    # a polyline that branches (node 0 left twice)
    pts = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0], [-1.0, 0.0], [0.0, -1.0]])
    tri = [[0, 1, 2], [0, 2, 3], [0, 3, 4], [0, 4, 1]]
    with pytest.raises(MeshError, match="polyline 0 leaves node 0"):
        verify_mesh(TriMesh(pts, tri, [[0, 1], [0, 2]], [0, 0]))


# ---- Salt Cove ---------------------------------------------------------------------------------
def test_salt_cove_1m_30m():
    box, seg = read_network_csv(SALT_COVE)
    net, _ = clean_network(seg, box, 1e-3)
    t0 = time.perf_counter()
    mesh = mesh_network(net, box, 1.0, 30.0)
    elapsed = time.perf_counter() - t0
    stats = independent_check(mesh, net, box)
    print(f"Salt Cove 1 m / 30 m: {stats} in {elapsed:.2f} s")
    assert 15_000 <= stats["num_triangles"] <= 19_000
    assert 1_400 <= stats["num_fracture_edges"] <= 1_800
    assert stats["min_angle_deg"] == pytest.approx(7.4169, abs=0.01)  # the geometry's own angle
    assert stats["num_boundary_fracture_edges"] == 0
    assert elapsed < 30


# ---- random networks ---------------------------------------------------------------------------
coord = st.one_of(
    st.floats(-0.2, 1.2, allow_nan=False, allow_infinity=False),
    st.sampled_from([0.0, 0.25, 0.5, 0.75, 1.0]),
)
segment = st.tuples(coord, coord, coord, coord)
MAX_EXAMPLES = int(os.environ.get("REFSTATE_DFM_HYPOTHESIS_EXAMPLES", "25"))


@settings(max_examples=MAX_EXAMPLES, derandomize=True, deadline=None,
          suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(segment, min_size=2, max_size=8))
def test_random_networks_mesh_conforming_or_are_rejected(segs):
    try:
        net, rep = clean_network(np.array(segs), UNIT, 1e-3)
    except NetworkError:
        event("rejected by cleaning")
        return
    if net.num_edges:
        assert rep.min_feature_distance is None or rep.min_feature_distance >= 1e-3
        again, _ = clean_network(net.segments, UNIT, 1e-3)
        assert again == net
    try:
        mesh = mesh_network(net, UNIT, 0.1, 0.25)
    except MeshError:
        event("rejected by meshing")
        return
    event("meshed" if net.num_edges else "meshed (no fracture left)")
    independent_check(mesh, net, UNIT)
