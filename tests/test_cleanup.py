"""Network cleaning: merge, snap, split, overlaps, box clipping, fixed point, polylines."""
from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pytest

from refstate_dfm.geometry import Network, NetworkError, clean_network, read_network_csv

DATA = Path(os.environ.get("REFSTATE_DFM_DATA", "/work/shared/data"))
SALT_COVE = DATA / "salt_cove_fractures_vertical.csv"
BOX = [0.0, 0.0, 1.0, 1.0]
TOL = 1e-3


def clean(segments, box=BOX, tol=TOL):
    return clean_network(np.asarray(segments, dtype=float), box, tol)


def check_invariants(net: Network, box=BOX, tol=TOL) -> None:
    """Properties every cleaned network has."""
    P, E = net.points, net.edges
    assert np.all(P >= np.asarray(box[:2])) and np.all(P <= np.asarray(box[2:]))
    assert np.unique(np.sort(E, axis=1), axis=0).shape[0] == E.shape[0]  # no duplicates
    assert np.all(net.edge_lengths >= tol)
    # points at least tol from every edge not incident to them (brute force)
    a, b = P[E[:, 0]], P[E[:, 1]]
    d = b - a
    t = np.clip(np.einsum("pek,ek->pe", P[:, None, :] - a[None], d) / np.sum(d * d, 1), 0, 1)
    dist = np.linalg.norm(P[:, None, :] - (a[None] + t[..., None] * d[None]), axis=2)
    incident = (E[None, :, 0] == np.arange(len(P))[:, None]) | (E[None, :, 1] == np.arange(len(P))[:, None])
    assert np.all(dist[~incident] >= tol)
    # points sorted, all used
    assert np.all(np.diff(P[:, 0]) >= 0)
    assert np.unique(E).size == P.shape[0]
    # canonical: cleaning again changes nothing
    again, rep = clean_network(net.segments, box, tol)
    assert again == net and rep.iterations == 1


def test_empty_input_gives_empty_network():
    net, rep = clean(np.zeros((0, 4)))
    assert net.num_points == net.num_edges == net.num_polylines == 0
    assert net.polylines == [] and net.segments.shape == (0, 4)
    assert rep.input_segments == 0 and rep.points == 0
    net2, _ = clean([])
    assert net2 == Network.empty()


def test_single_segment():
    net, rep = clean([[0.2, 0.3, 0.7, 0.6]])
    assert net.num_points == 2 and net.num_edges == 1 and net.num_polylines == 1
    assert rep.iterations == 1 and rep.crossings == 0
    assert rep.shortest_edge == pytest.approx(np.hypot(0.5, 0.3))
    assert rep.smallest_angle_deg is None and rep.min_feature_distance is None


def test_near_duplicate_points_are_merged():
    seg = [[0.1, 0.1, 0.5, 0.5], [0.5 + 1e-5, 0.5 - 1e-5, 0.9, 0.2]]
    net, rep = clean(seg)
    assert net.num_points == 3 and net.num_edges == 2
    assert rep.merged_points == 1
    # the joint has degree 2: one polyline through it
    assert net.num_polylines == 1
    assert net.polylines[0].tolist() == [0, 1, 2]
    check_invariants(net)


def test_merge_representative_is_smallest_input_point():
    seg = [[0.1, 0.1, 0.5, 0.5], [0.5 + 4e-4, 0.5, 0.9, 0.2]]
    net, _ = clean(seg)
    assert any(np.array_equal(p, [0.5, 0.5]) for p in net.points)  # sorted-first point kept


def test_near_t_within_tolerance_is_snapped():
    seg = [[0.1, 0.5, 0.9, 0.5], [0.5, 0.9, 0.5, 0.5 + 5e-4]]
    net, rep = clean(seg)
    assert rep.snapped_endpoints == 1
    assert net.num_points == 4 and net.num_edges == 3
    assert sorted(net.point_degree.tolist()) == [1, 1, 1, 3]
    assert net.num_polylines == 3
    assert rep.crossings == 0
    check_invariants(net)


def test_t_just_beyond_tolerance_is_not_snapped():
    seg = [[0.1, 0.5, 0.9, 0.5], [0.5, 0.9, 0.5, 0.5 + 1.5e-3]]
    net, rep = clean(seg)
    assert rep.snapped_endpoints == 0
    assert net.num_points == 4 and net.num_edges == 2
    assert rep.min_feature_distance == pytest.approx(1.5e-3)
    check_invariants(net)


def test_overshooting_t_becomes_a_t():
    seg = [[0.1, 0.5, 0.9, 0.5], [0.5, 0.9, 0.5, 0.5 - 5e-4]]
    net, rep = clean(seg)
    assert net.num_points == 4 and net.num_edges == 3 and rep.crossings == 0
    assert sorted(net.point_degree.tolist()) == [1, 1, 1, 3]
    check_invariants(net)


@pytest.mark.parametrize(
    "seg",
    [
        [[0.1, 0.5, 0.6, 0.5], [0.4, 0.5, 0.9, 0.5]],  # partial overlap
        [[0.1, 0.5, 0.9, 0.5], [0.6, 0.5, 0.4, 0.5]],  # contained, reversed
        [[0.1, 0.5, 0.4, 0.5], [0.4, 0.5 + 2e-4, 0.9, 0.5]],  # touching, nearly collinear
        [[0.1, 0.5, 0.6, 0.5], [0.4, 0.5 + 3e-4, 0.9, 0.5 + 3e-4]],  # overlap within tol
    ],
)
def test_collinear_overlaps_become_their_union(seg):
    net, _ = clean(seg)
    assert net.num_polylines == 1
    line = net.polylines[0]
    assert net.points[line[0]][0] == pytest.approx(0.1) and net.points[line[-1]][0] == pytest.approx(0.9)
    assert net.edge_lengths.sum() == pytest.approx(0.8, abs=2e-3)
    assert np.all(net.point_degree <= 2)
    check_invariants(net)


def test_collinear_overlap_splits_at_inner_endpoints():
    net, rep = clean([[0.1, 0.5, 0.6, 0.5], [0.4, 0.5, 0.9, 0.5]])
    assert np.allclose(net.points[:, 0], [0.1, 0.4, 0.6, 0.9])
    assert net.num_edges == 3 and rep.dropped_duplicates == 1


def test_zero_length_segments_are_dropped():
    seg = [[0.5, 0.5, 0.5, 0.5], [0.3, 0.3, 0.3 + 1e-4, 0.3], [0.1, 0.1, 0.2, 0.2]]
    net, rep = clean(seg)
    assert net.num_edges == 1 and rep.dropped_zero_length == 2
    net, rep = clean([[0.5, 0.5, 0.5, 0.5]])
    assert net == Network.empty() and rep.dropped_zero_length == 1


def test_duplicates_are_dropped():
    seg = [[0.1, 0.1, 0.8, 0.3], [0.8, 0.3, 0.1, 0.1], [0.1, 0.1, 0.8, 0.3], [0.1, 0.1 + 1e-5, 0.8, 0.3]]
    net, rep = clean(seg)
    assert net.num_edges == 1 and rep.dropped_duplicates == 3


def test_segment_partly_outside_is_clipped():
    net, rep = clean([[0.5, 0.5, 1.5, 0.7]])
    assert rep.clipped_segments == 1 and rep.boundary_points == 1
    assert net.points.tolist() == [[0.5, 0.5], [1.0, 0.6]]
    check_invariants(net)


def test_segment_fully_outside_is_dropped():
    net, rep = clean([[1.5, 0.5, 2.5, 0.7], [0.2, 0.2, 0.3, 0.3], [-1, 0.5, 0.5, 2.0]])
    assert rep.dropped_outside == 2 and net.num_edges == 1


def test_segment_crossing_whole_domain_is_clipped_at_both_ends():
    net, rep = clean([[-1.0, 0.25, 2.0, 0.55]])
    assert rep.clipped_segments == 1
    assert np.allclose(net.points, [[0.0, 0.35], [1.0, 0.45]])
    assert net.points[0, 0] == 0.0 and net.points[1, 0] == 1.0  # exactly on the box
    check_invariants(net)


def test_point_near_box_is_snapped_and_boundary_edges_dropped():
    net, rep = clean([[0.5, 0.5, 0.5, 0.9995], [0.0, 0.2, 0.0, 0.8], [0.3, 1.0004, 0.7, 1.0004]])
    assert rep.box_snaps >= 1 and rep.dropped_on_boundary == 2
    assert net.points.tolist() == [[0.5, 0.5], [0.5, 1.0]]
    assert rep.boundary_points == 1


def test_segment_through_corner_region():
    net, rep = clean([[-0.2, 0.3, 0.3, -0.2]])  # cuts the (0, 0) corner
    assert net.num_edges == 1
    assert np.allclose(net.points, [[0.0, 0.1], [0.1, 0.0]])
    check_invariants(net)


def test_x_crossing_is_split_into_four_edges():
    net, rep = clean([[0.1, 0.1, 0.9, 0.9], [0.1, 0.9, 0.9, 0.1]])
    assert net.num_points == 5 and net.num_edges == 4
    assert rep.crossings == 1 and rep.crossing_splits == 1 and rep.input_crossings == 1
    centre = np.flatnonzero(net.point_degree == 4)
    assert centre.size == 1 and np.allclose(net.points[centre[0]], [0.5, 0.5])
    assert net.num_polylines == 4  # a degree-4 point ends polylines
    check_invariants(net)


def test_triple_crossing_at_one_point():
    net, rep = clean([[0.1, 0.5, 0.9, 0.5], [0.5, 0.1, 0.5, 0.9], [0.1, 0.1, 0.9, 0.9]])
    assert rep.crossings == 1 and net.num_edges == 6
    assert sorted(net.point_degree.tolist())[-1] == 6
    check_invariants(net)


def test_crossing_near_an_endpoint_becomes_shared_point():
    # two segments sharing a joint up to 1e-5 and crossing there: no X after merging
    seg = [[0.1, 0.1, 0.5, 0.5], [0.5 - 1e-5, 0.5 + 1e-5, 0.6, 0.1]]
    net, rep = clean(seg)
    assert rep.crossings == 0 and rep.near_endpoint_crossings <= 1
    assert net.num_points == 3


def test_polylines_through_degree_two_joints_in_any_input_order():
    pts = np.array([[0.1, 0.1], [0.3, 0.2], [0.5, 0.15], [0.6, 0.4], [0.8, 0.45], [0.9, 0.8]])
    seg = np.column_stack([pts[:-1], pts[1:]])
    ref, rep = clean(seg)
    assert ref.num_polylines == 1 and rep.polylines == 1
    assert np.array_equal(ref.points[ref.polylines[0]], pts)
    rng = np.random.default_rng(4)
    for _ in range(5):
        s = seg[rng.permutation(len(seg))]
        flip = rng.random(len(s)) < 0.5
        s[flip] = s[flip][:, [2, 3, 0, 1]]
        net, _ = clean(s)
        assert net == ref


def test_polylines_at_a_y_joint_and_orientation():
    seg = [[0.5, 0.5, 0.1, 0.9], [0.5, 0.5, 0.9, 0.9], [0.5, 0.1, 0.5, 0.3], [0.5, 0.3, 0.5, 0.5]]
    net, _ = clean(seg)
    assert net.num_polylines == 3
    lines = net.polylines
    # each polyline starts at its lower-index end
    assert all(line[0] < line[-1] for line in lines)
    assert [len(line) for line in lines] == [2, 3, 2] or sorted(len(x) for x in lines) == [2, 2, 3]
    # edges oriented along their polyline
    for k, line in enumerate(lines):
        e = net.edges[net.edge_polyline == k]
        assert np.array_equal(e[:, 0], line[:-1]) and np.array_equal(e[:, 1], line[1:])


def test_closed_loop_is_one_closed_polyline():
    sq = np.array([[0.2, 0.2], [0.8, 0.2], [0.8, 0.8], [0.2, 0.8]])
    seg = np.column_stack([sq, np.roll(sq, -1, axis=0)])
    net, _ = clean(seg)
    assert net.num_polylines == 1
    line = net.polylines[0]
    assert line[0] == line[-1] == 0 and len(line) == 5
    check_invariants(net)


def test_network_validates_chaining():
    with pytest.raises(NetworkError, match="do not chain"):
        Network([[0, 0], [1, 0], [2, 0]], [[0, 1], [0, 2]], [0, 0])
    with pytest.raises(NetworkError, match="contiguous"):
        Network([[0, 0], [1, 0], [2, 0]], [[0, 1], [1, 2]], [1, 1])
    with pytest.raises(NetworkError):
        Network([[0, 0], [1, 0]], [[0, 3]], [0])
    net = Network([[0, 0], [1, 0], [2, 0]], [[0, 1], [1, 2]], [0, 0])
    assert not net.points.flags.writeable


def test_report_to_dict_is_json_ready():
    _, rep = clean([[0.1, 0.1, 0.9, 0.9], [0.1, 0.9, 0.9, 0.1]])
    d = json.loads(json.dumps(rep.to_dict()))
    for key in ("input_segments", "points", "edges", "polylines", "merged_points", "snapped_endpoints",
                "crossings", "dropped_zero_length", "dropped_duplicates", "clipped_segments",
                "dropped_outside", "shortest_edge", "smallest_angle_deg", "min_feature_distance",
                "iterations"):
        assert key in d
    assert d["smallest_angle_deg"] == pytest.approx(90.0)


def test_bad_arguments():
    with pytest.raises(NetworkError, match="tolerance"):
        clean([[0, 0, 1, 1]], tol=0.0)
    with pytest.raises(NetworkError, match="box"):
        clean([[0, 0, 1, 1]], box=[0, 0, 1e-4, 1])
    with pytest.raises(NetworkError, match="segment 1"):
        clean_network([[0, 0, 1, 1], [0, 0]], BOX)


def test_no_box_means_no_clipping():
    net, rep = clean_network([[-5, 0, 5, 0], [0, -5, 0, 5]], None)
    assert net.num_edges == 4 and rep.crossings == 1 and rep.clipped_segments == 0


def test_idempotent_on_a_messy_network():
    rng = np.random.default_rng(0)
    seg = rng.uniform(-0.2, 1.2, size=(40, 4))
    seg[::5, 2:] = seg[1::5, :2] + 3e-4  # near-duplicate joints
    net, rep = clean(seg)
    assert rep.crossings > 10
    check_invariants(net)
    # independent of the input order and direction
    perm = seg[::-1][:, [2, 3, 0, 1]]
    assert clean(perm)[0] == net


def test_salt_cove_numbers():
    box, seg = read_network_csv(SALT_COVE)
    net, rep = clean_network(seg, box, 1e-3)
    assert (net.num_points, net.num_edges, rep.crossings) == (247, 303, 36)
    assert (rep.points, rep.edges) == (247, 303)
    # the raw data: 36 true X-crossings, 13 crossings within tol of endpoints of both
    # segments (9 at the 1e-5 near-duplicate joints, 4 at round-off level) -> merged away
    assert (rep.input_crossings, rep.near_endpoint_crossings) == (36, 13)
    assert rep.merged_points == 22 and rep.snapped_endpoints == 0
    assert rep.dropped_outside == rep.clipped_segments == rep.dropped_zero_length == 0
    assert rep.polylines == 207 and rep.degree_counts == {1: 48, 2: 96, 3: 50, 4: 49, 5: 4}
    assert rep.smallest_angle_deg == pytest.approx(7.4169, abs=1e-3)
    assert rep.shortest_edge == pytest.approx(0.4263, abs=1e-4)
    assert rep.min_feature_distance == pytest.approx(0.4041, abs=1e-4)
    assert rep.iterations == 2
    check_invariants(net, box)
    again, rep2 = clean_network(net.segments, box, 1e-3)
    assert again == net and rep2.iterations == 1 and rep2.merged_points == 0


def test_minimum_feature_check_names_point_and_edge(monkeypatch):
    # with snapping disabled a near-T survives the passes; the final check must catch it
    import refstate_dfm.geometry.cleanup as cleanup

    monkeypatch.setattr(cleanup, "_snap_points_to_edges", lambda P, E, box, tol: (P, E, 0))
    with pytest.raises(NetworkError, match=r"point \d+ \[0\.5, 0\.5005\] is 0\.0005 from edge \d+"):
        clean([[0.1, 0.5, 0.9, 0.5], [0.5, 0.9, 0.5, 0.5005]])


def test_no_fixed_point_is_an_error(monkeypatch):
    import refstate_dfm.geometry.cleanup as cleanup

    monkeypatch.setattr(cleanup, "_MAX_ITERATIONS", 1)  # an X needs a second, quiet pass
    with pytest.raises(NetworkError, match="fixed point"):
        clean([[0.1, 0.1, 0.9, 0.9], [0.1, 0.9, 0.9, 0.1]])


def test_thin_triangle_of_points_converges():
    # B is within tol of A-C and C within tol of A-B, but B and C are more than tol apart:
    # snapping both at once would oscillate; moving one point at a time converges
    a, b, c = (0.09094281, 0.95391093), (0.09251084, 0.95447037), (0.0925287, 0.95342028)
    net, rep = clean([[*a, *b], [*a, *c], [*b, 0.5, 0.5]])
    assert rep.iterations <= 5
    check_invariants(net)
