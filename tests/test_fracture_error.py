"""Fracture-error tooling of issue 18: the mesh-independent injection source."""
from __future__ import annotations

import numpy as np
import pytest

from refstate_dfm.equations.flow import injection_weights
from refstate_dfm.geometry import clean_network, mesh_network
from refstate_dfm.grids.mdgrid import build_mdgrid
from refstate_dfm.scene import SceneError, scene_from_dict

BOX = (0.0, 0.0, 10.0, 10.0)
# a kinked fracture (two segments of one polyline) crossed by a second one
SEGMENTS = np.array([[1.0, 2.0, 5.0, 5.0], [5.0, 5.0, 9.0, 5.5], [3.0, 1.0, 3.0, 9.0]])


def _fracture(h: float):
    net, _ = clean_network(SEGMENTS, BOX, 1e-6)
    return build_mdgrid(mesh_network(net, BOX, h, 2.0), BOX).fracture


def _arclength_centroid(fr, w, cell):
    cells = np.flatnonzero(fr.polyline == fr.polyline[cell])
    stop = np.cumsum(fr.cell_volumes[cells])
    mid = stop - 0.5 * fr.cell_volumes[cells]
    return float(np.sum(w[cells] * mid)), (float((mid[w[cells] > 0]).min()), float((mid[w[cells] > 0]).max()))


@pytest.mark.parametrize("point,length", [((4.2, 4.4), 2.0), ((5.0, 5.0), 1.3)])
def test_injection_is_distributed_conservatively_and_mesh_independently(point, length):
    centroids = []
    for h in (0.31, 0.17, 0.09):
        fr = _fracture(h)
        cell = int(np.argmin(np.linalg.norm(fr.cell_centers - np.asarray(point), axis=1)))
        w = injection_weights(fr, cell, np.asarray(point), length)
        assert w.sum() == pytest.approx(1.0, abs=1e-14) and np.all(w >= 0)
        assert np.all(w[fr.polyline != fr.polyline[cell]] == 0)  # only along the point's fracture
        # exactly the interval's overlap: every fully covered cell gets length_c / length
        full = w > 0
        assert np.sum(w[full] * length) == pytest.approx(length)
        c, (lo, hi) = _arclength_centroid(fr, w, cell)
        hmax = fr.cell_volumes.max()
        assert hi - lo <= length + hmax  # support: the interval, partial end cells included
        # the centroid of the cell sources (at cell midpoints) is the interval's centre up to
        # the offset of the two partial end cells' midpoints, <= hmax^2 / length
        s0 = (np.hypot(1.2, 0.9) if point == (4.2, 4.4)  # the cleaned polyline starts at (3, 3.5)
              else np.hypot(2.0, 1.5))  # the kink (5, 5): 2.5 m from the crossing
        assert abs(c - s0) <= hmax**2 / length
        centroids.append(abs(c - s0))
    assert centroids[-1] < 0.1 * 0.31**2 / length or centroids[-1] < centroids[0]


def test_scene_length_key():
    base = {"fractures": {"segments": SEGMENTS.tolist()}, "simulation": {"injection": {"point": [4.2, 4.4],
                                                                                       "length": 2.0}}}
    sc = scene_from_dict({"domain": {"box": list(BOX)}, **base})
    assert sc.simulation.injection.length == 2.0
    assert scene_from_dict(sc.to_dict()).simulation.injection.length == 2.0
    with pytest.raises(SceneError, match="length"):
        scene_from_dict({"domain": {"box": list(BOX)}, "fractures": base["fractures"],
                         "simulation": {"injection": {"point": [4.2, 4.4], "length": -1.0}}})


def test_region_split_of_the_fracture_error():
    from refstate_dfm.studies.accuracy import FractureMesh, fracture_error, fracture_region_errors, region_masks

    # a T: a crossing bar (tips at x = 1, 9) and a stem ending on it at (5, 5) and a tip at (5, 1)
    def cells(h):
        out = []
        for a, b in (((1.0, 5.0), (5.0, 5.0)), ((5.0, 5.0), (9.0, 5.0)), ((5.0, 1.0), (5.0, 5.0))):
            n = int(round(4.0 / h))
            p = np.linspace(a, b, n + 1)
            out.append(np.hstack([p[:-1], p[1:]]))
        return np.vstack(out)

    coarse, fine = cells(0.5), cells(0.125)
    masks = region_masks(coarse, BOX, 0.5)
    mid = 0.5 * (coarse[:, :2] + coarse[:, 2:])
    from refstate_dfm.studies.accuracy import singular_points

    pts = singular_points(coarse, BOX)
    expect = {(1.0, 5.0), (9.0, 5.0), (5.0, 1.0), (5.0, 5.0)}
    assert {tuple(p) for p in np.round(pts, 12).tolist()} == expect
    pts_d, deg = singular_points(coarse, BOX, with_degree=True)
    assert np.array_equal(pts_d, pts)
    assert {tuple(p): int(d) for p, d in zip(np.round(pts, 12).tolist(), deg)} == {
        (1.0, 5.0): 1, (9.0, 5.0): 1, (5.0, 1.0): 1, (5.0, 5.0): 3}  # three tips and the T
    near = np.min(np.hypot(mid[:, None, 0] - pts[None, :, 0], mid[:, None, 1] - pts[None, :, 1]), axis=1) < 1.0
    assert np.array_equal(masks["singular"], near) and np.array_equal(masks["regular"], ~near)
    assert masks["singular"].sum() == 2 * 3 + 2 * 3  # 2 cells at each tip, 2 per branch at the T
    # an error only near the T: all of it is "singular"; the squares add up to the total
    vf = np.ones(fine.shape[0])
    vc = np.ones(coarse.shape[0])
    vc[np.hypot(mid[:, 0] - 5.0, mid[:, 1] - 5.0) < 0.8] += 0.1
    cf, ff = FractureMesh(coarse), FractureMesh(fine)
    e = fracture_region_errors(cf, ff, vc, vf, masks)
    assert e["regular"] == 0.0 and e["singular"] > 0
    assert np.hypot(e["singular"], e["regular"]) == pytest.approx(fracture_error(cf, ff, vc, vf), rel=1e-12)
    assert e["singular"] == pytest.approx(np.sqrt(6 * 0.5 * 0.01 / 12.0), rel=1e-12)


def _fracture_error_module():
    import importlib.util
    from pathlib import Path

    path = Path(__file__).parents[1] / "benchmarks" / "fracture_error.py"
    spec = importlib.util.spec_from_file_location("fracture_error_benchmark", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_branch_profiles_classify_the_branches_of_a_T():
    """A fracture ending on another (a T) and three tips, unit cells: the two through branches,
    the ending branch and the tips' branches each get their first cells' t_n / median |t_n| in
    order from the point; a branch stops at the next singular point."""
    fe = _fracture_error_module()
    through = [[x, 5.0, x + 1.0, 5.0] for x in range(10)]  # (0, 5) - (10, 5)
    ending = [[5.0, 5.0 + y, 5.0, 6.0 + y] for y in range(4)]  # (5, 5) - (5, 9)
    seg = np.array(through + ending)
    tn = -np.ones(seg.shape[0])
    tn[4], tn[5] = -3.0, -2.0  # the through cells next to the T, left and right
    tn[10], tn[11] = 0.0, -0.5  # the ending fracture's first two cells from the T (open, low)
    prof = fe.branch_profiles({"segments": seg, "traction_n": tn, "box": np.array([-1.0, -1.0, 11.0, 11.0])},
                              cells=6)
    assert [prof[k].shape[0] for k in fe.BRANCH_KINDS] == [3, 1, 2, 0]
    np.testing.assert_allclose(sorted(prof["T_through"][:, 0]), [2.0, 3.0])
    np.testing.assert_allclose(prof["T_through"][:, 1:5], 1.0)  # 5 cells to each tip
    np.testing.assert_allclose(prof["T_end"][0, :4], [0.0, 0.5, 1.0, 1.0])
    assert np.isnan(prof["T_end"][0, 4:]).all()  # the ending fracture has 4 cells: then its tip
    assert sorted(np.sum(np.isfinite(prof["tip"]), axis=1)) == [4, 5, 5]  # each stops at the T


def test_window_errors_integrate_over_fixed_windows():
    """window_errors: the reference's cells grouped by square windows, the prolonged run's field
    integrated per window; equal fields and a coarse run with the reference's cell averages give
    0, a field off by a constant factor gives that factor minus 1, and an error that changes sign
    within a window cancels there (what the L2 norm of the cells counts in full)."""
    fe = _fracture_error_module()
    ref_seg = np.array([[x, 1.0, x + 0.5, 1.0] for x in np.arange(0.0, 8.0, 0.5)])  # 16 cells of 0.5 m
    run_seg = np.array([[x, 1.0, x + 1.0, 1.0] for x in np.arange(0.0, 8.0, 1.0)])  # 8 cells of 1 m
    box = np.array([0.0, 0.0, 8.0, 2.0])
    ref = {"segments": ref_seg, "box": box, "traction_n": -np.linspace(1.0, 2.0, 16)}
    exact = -0.5 * (ref["traction_n"][0::2] + ref["traction_n"][1::2])  # the run's cells' averages
    same = {"segments": run_seg, "traction_n": -exact}
    # a coarse run that carries the reference's averages over its cells has the same force per
    # window (its piecewise-constant field is not the reference's cell by cell)
    assert fe.window_errors(same, ref, 4.0)["werr_traction_n"] < 1e-12
    assert fe.prolonged_errors(same, ref)["perr_traction_n"] > 0.01
    flat = {"segments": ref_seg, "traction_n": ref["traction_n"]}
    assert fe.window_errors(flat, ref, 4.0)["werr_traction_n"] == 0.0
    scaled = {"segments": ref_seg, "traction_n": 1.1 * ref["traction_n"]}
    assert fe.window_errors(scaled, ref, 2.0)["werr_traction_n"] == pytest.approx(0.1, rel=1e-12)
    wiggle = {"segments": ref_seg, "traction_n": ref["traction_n"] + 0.3 * (-1.0) ** np.arange(16)}
    assert fe.window_errors(wiggle, ref, 4.0)["werr_traction_n"] < 1e-12
    assert fe.prolonged_errors(wiggle, ref)["perr_traction_n"] > 0.1
