"""Per-fracture values from ``[[fracture.groups]]`` (issue 14, build item 1): selection by input
segment index or box, later groups win, values follow the segments through cleaning, the laws
use the per-cell values and ``model.fields`` reports them."""
from __future__ import annotations

import numpy as np
import pytest

from refstate_dfm.equations.flow import fracture_darcy_flux
from refstate_dfm.equations.parameters import PER_FRACTURE_KEYS
from refstate_dfm.model import build
from refstate_dfm.scene import SceneError, load_scene_text, scene_from_dict
from scenes import basin, channel

TWO_45 = "[[20.0, -3070.0, 45.0, -3045.0], [55.0, -3055.0, 80.0, -3030.0]]"  # two closed 45-degree fractures
APERTURES = (1.0e-4, 2.0e-4)


def group(selector: str, **values: float) -> str:
    body = "\n".join(f"{k} = {v!r}" for k, v in values.items())
    return f"[[fracture.groups]]\n{selector}\n{body}\n"


def check_at_rest_with_per_fracture_apertures(model, expected: tuple[float, ...]) -> None:
    """The initializer converges with a_mech = a_mech,0 of each fracture on every cell (closed
    everywhere) and a forward run of three days stays at rest."""
    init = model.initialize()
    assert init.converged, init.stop_reason
    assert len(init.history) <= 6
    f = model.fields(init.reference)
    seg = model.mdg.fracture.segment
    a0 = np.asarray(expected)[seg]
    np.testing.assert_array_equal(f["fracture_reference_aperture"], a0)
    assert (f["contact_state"] > 0).all()
    np.testing.assert_allclose(f["aperture_mech"], a0, rtol=0, atol=1e-15)
    run = model.run(init.reference, end_time=3 * 86400.0, time_step=86400.0)
    assert all(s.newton_iterations == 0 for s in run.states)
    x0 = model.state_values(init.reference)
    x1 = model.state_values(run.reference, run.final.dx)
    assert np.abs(x1["u"] - x0["u"]).max() == 0.0 and np.abs(x1["p"] - x0["p"]).max() == 0.0


def test_two_fractures_with_their_own_measured_aperture_are_at_rest_at_x0() -> None:
    extra = "[fracture]\nreference_aperture = 1.0e-4\n" + group("segments = [1]", reference_aperture=2.0e-4)
    model = build(load_scene_text(basin(extra, segments=TWO_45, hf=4.0)))
    assert set(np.unique(model.mdg.fracture.segment)) == {0, 1}
    check_at_rest_with_per_fracture_apertures(model, APERTURES)


def test_a_box_group_selects_the_segments_inside_it() -> None:
    extra = ("[fracture]\nreference_aperture = 1.0e-4\n"
             + group("box = [50.0, -3060.0, 85.0, -3025.0]", reference_aperture=2.0e-4))
    model = build(load_scene_text(basin(extra, segments=TWO_45, hf=4.0)))
    seg = model.mdg.fracture.segment
    np.testing.assert_array_equal(model.params.reference_aperture, np.asarray(APERTURES)[seg])
    check_at_rest_with_per_fracture_apertures(model, APERTURES)


def test_later_groups_win_and_unset_keys_stay_scalar() -> None:
    extra = (group("segments = [0, 1]", reference_aperture=3.0e-4, friction=0.5)
             + group("segments = [1]", reference_aperture=2.0e-4))
    model = build(load_scene_text(basin(extra, segments=TWO_45, hf=4.0)))
    seg = model.mdg.fracture.segment
    np.testing.assert_array_equal(model.params.reference_aperture, np.where(seg == 0, 3.0e-4, 2.0e-4))
    np.testing.assert_array_equal(model.params.friction, np.full(seg.size, 0.5))
    assert np.ndim(model.params.dilation_angle) == 0  # nothing set it
    f = model.fields(model.zero_reference())
    np.testing.assert_array_equal(f["fracture_friction"], 0.5)
    assert "fracture_dilation_angle" not in f


@pytest.mark.parametrize("key,value", [("reference_aperture", 2e-4), ("residual_aperture", 3e-4),
                                       ("friction", 0.3), ("dilation_angle", 0.05), ("permeability", 1e-9),
                                       ("normal_permeability", 1e-16), ("normal_stiffness", 5e10)])
def test_every_per_fracture_key_becomes_a_per_cell_array_reported_by_fields(key, value) -> None:
    assert key in PER_FRACTURE_KEYS
    scene = load_scene_text(basin(group("segments = [1]", **{key: value}), segments=TWO_45, hf=8.0))
    model = build(scene)
    seg = model.mdg.fracture.segment
    expected = np.where(seg == 1, value, getattr(scene.fracture, key))
    np.testing.assert_array_equal(getattr(model.params, key), expected)
    f = model.fields(model.zero_reference())
    if key != "permeability":  # fracture_permeability is the (cubic) law's output
        np.testing.assert_array_equal(f[f"fracture_{key}"], expected)
    # the scene round-trips through to_dict
    assert scene_from_dict(scene.to_dict()).fracture.groups == scene.fracture.groups


def test_unknown_key_and_bad_selection_are_scene_errors_naming_them() -> None:
    with pytest.raises(SceneError, match=r"fracture\.groups\[0\]\.aperture"):
        load_scene_text(basin(group("segments = [0]", aperture=1e-4), segments=TWO_45))
    with pytest.raises(SceneError, match=r"fracture\.groups\[0\]\.friction"):
        load_scene_text(basin(group("segments = [0]", friction=-1.0), segments=TWO_45))
    with pytest.raises(SceneError, match=r"fracture\.groups\[0\]\.segments\[0\]"):
        load_scene_text(basin(group("segments = [-1]", friction=0.3), segments=TWO_45))
    with pytest.raises(SceneError, match=r"exactly one of segments"):
        load_scene_text(basin(group("segments = [0]\nbox = [0.0, -3100.0, 1.0, -3099.0]", friction=0.3),
                              segments=TWO_45))
    with pytest.raises(SceneError, match=r"fracture\.groups\[0\]: sets none"):
        load_scene_text(basin("[[fracture.groups]]\nsegments = [0]\n", segments=TWO_45))
    scene = load_scene_text(basin(group("segments = [0, 5]", friction=0.3), segments=TWO_45))
    with pytest.raises(SceneError, match=r"fracture\.groups\[0\]\.segments: segment 5 does not exist"):
        build(scene)
    scene = load_scene_text(basin(group("box = [0.0, -3100.0, 1.0, -3099.0]", friction=0.3), segments=TWO_45))
    with pytest.raises(SceneError, match=r"fracture\.groups\[0\]\.box: .* contains no input segment"):
        build(scene)


OVERLAP = "[[20.0, -3050.0, 60.0, -3050.0], [40.0, -3050.0, 80.0, -3050.0]]"  # collinear, overlapping


def test_merged_overlapping_segments_with_different_values_are_an_error_naming_both() -> None:
    scene = load_scene_text(basin(group("segments = [1]", reference_aperture=2e-4), segments=OVERLAP))
    with pytest.raises(SceneError, match=r"fracture\.reference_aperture: input segments 0 and 1 overlap"):
        build(scene)
    # identical values are fine, and split pieces inherit them
    model = build(load_scene_text(basin(group("segments = [0, 1]", reference_aperture=2e-4), segments=OVERLAP)))
    np.testing.assert_array_equal(model.params.reference_aperture, 2e-4)
    assert set(np.unique(model.mdg.fracture.segment)) == {0, 1}


# Flow only, no gravity, matrix and interfaces nearly impermeable: a horizontal fracture of two
# 5 m input segments carries the flow from p = 1 MPa (left) to p = 0 (right).
SERIES = channel("[[0.0, 1.0, 5.0, 1.0], [5.0, 1.0, 10.0, 1.0]]",
                 'permeability_law = "constant"\npermeability = 1e4')


def steady_flux(extra: str = "") -> tuple[np.ndarray, dict, object]:
    model = build(load_scene_text(SERIES + extra))
    res = model.solve_step(model.zero_reference(), 1e12)
    assert res.converged
    f = model.fields(model.zero_reference(), res.x)
    T = f["aperture_hydr"] * f["fracture_permeability"]
    q = np.asarray(fracture_darcy_flux(model.operators["flow"], model.fluid, f["fracture_pressure"], T))
    return q, f, model


def test_a_blocking_fracture_group_reduces_the_flux_as_the_series_law_says() -> None:
    """k_f = 1e4 (conductive) on both halves vs 1e-4 (blocking) on the right one: the flux of two
    resistances in series drops by 2 / (1 + 1e8); the pressure drop sits on the blocking half."""
    q1, f1, _ = steady_flux()
    qb, fb, model = steady_flux(group("segments = [1]", permeability=1e-4))
    seg = model.mdg.fracture.segment
    np.testing.assert_array_equal(fb["fracture_permeability"], np.where(seg == 1, 1e-4, 1e4))
    # interior faces (the Dirichlet ends are evaluated without the boundary values here)
    inner = np.abs(q1 / np.median(q1) - 1.0) < 1e-6
    assert inner.sum() >= 15
    ratio = qb[inner] / q1[inner]
    print(f"\nflux ratio blocking/conductive: {np.median(ratio):.4e} (series law {2 / (1 + 1e8):.4e})")
    np.testing.assert_allclose(ratio, 2.0 / (1.0 + 1e8), rtol=1e-2)
    left = seg == 0
    assert fb["fracture_pressure"][left].min() > 0.999e6  # the conductive half is at the left pressure


# Flow only across two vertical fractures (x = 3 and x = 7): matrix k = 1e-12, left p = 1 MPa,
# right p = 0, no flow top and bottom.
ACROSS = SERIES.replace("segments = [[0.0, 1.0, 5.0, 1.0], [5.0, 1.0, 10.0, 1.0]]",
                        "segments = [[3.0, 0.0, 3.0, 2.0], [7.0, 0.0, 7.0, 2.0]]").replace(
    "[rock]\npermeability = 1e-24", "[rock]\npermeability = 1e-12").replace(
    "normal_permeability = 1e-24", "normal_permeability = 1e-12")


def matrix_pressure_bands(extra: str) -> np.ndarray:
    model = build(load_scene_text(ACROSS + extra))
    res = model.solve_step(model.zero_reference(), 1e12)
    assert res.converged
    f = model.fields(model.zero_reference(), res.x)
    x = f["cell_centers"][:, 0]
    return np.array([f["pressure"][(x > a) & (x < b)].mean() for a, b in ((0, 2.5), (3.5, 6.5), (7.5, 10))])


def test_a_group_with_a_small_normal_permeability_blocks_the_flow_across_that_fracture() -> None:
    both = matrix_pressure_bands("")
    first = matrix_pressure_bands(group("segments = [0]", normal_permeability=1e-20))
    second = matrix_pressure_bands(group("segments = [1]", normal_permeability=1e-20))
    print(f"\nband pressures (MPa): conductive {both / 1e6}, first blocking {first / 1e6}, "
          f"second blocking {second / 1e6}")
    assert np.all(np.abs(np.diff(both)) < 0.6e6)  # a smooth drop
    assert first[0] > 0.99e6 and abs(first[1] - first[2]) < 0.01e6  # the drop sits at x = 3
    assert second[2] < 0.01e6 and abs(second[0] - second[1]) < 0.01e6  # ... at x = 7


def test_export_writes_the_per_fracture_values_and_segments(tmp_path) -> None:
    import meshio

    extra = "[fracture]\nreference_aperture = 1.0e-4\n" + group("segments = [1]", reference_aperture=2.0e-4,
                                                                friction=0.3)
    model = build(load_scene_text(basin(extra, segments=TWO_45, hf=8.0)))
    model.export(model.zero_reference(), tmp_path)
    data = {k: np.asarray(v[0]) for k, v in meshio.read(tmp_path / "fractures.vtu").cell_data.items()}
    seg = model.mdg.fracture.segment
    np.testing.assert_array_equal(data["segment"], seg)
    np.testing.assert_array_equal(data["fracture_reference_aperture"], np.asarray(APERTURES)[seg])
    np.testing.assert_array_equal(data["fracture_friction"], np.where(seg == 1, 0.3, 0.6))
