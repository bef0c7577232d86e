"""One adaptive remeshing step from the error indicators (issue 18, item 3): the size field
(equidistribution, bounds, gradient limit), `adapt(scene)` and the must-show on Sneddon's crack.

Measured (``python benchmarks/error_indicators.py``, docs/error_indicators.md): on the centred
crack, the stress error ||sigma - sigma_h|| / ||sigma|| of uniform refinement is 0.344 / 0.230 /
0.149 / 0.101 at 358 / 1174 / 4328 / 16262 cells (a/h = 5 / 10 / 20 / 40); one adaptation step
from a/h = 10 with target 0.1 gives 0.127 at 3084 cells, with target 0.07 gives 0.099 at 5875
(five crack positions, geometric means: 0.131 at 2872 and 0.103 at 5394 cells against the
uniform 0.151 at 4328 and 0.101 at 16262).
"""
from __future__ import annotations

import numpy as np
import pytest

from refstate_dfm.grids.structured import rectangle_triangles
from refstate_dfm.indicators import SizeField, adapt, cell_size, crack_adapt, crack_run, size_field
from scenes import TINY

FLOW_SCENE = TINY.replace("flow = false", "flow = true").replace("hydrostatic = false", "hydrostatic = true")


def test_size_field_equidistributes_the_target():
    """Without bounds or grading, h_new = h (eta*/eta)^(1/order) gives N_new = sum (h/h_new)^2
    cells with equal indicators eta* each (predicted by eta ~ h^order) and sqrt(N_new) eta* = target."""
    g = rectangle_triangles(12, 12, perturbation=0.2, pattern="delaunay", seed=2)
    rng = np.random.default_rng(0)
    eta = rng.uniform(0.001, 0.01, g.num_cells)
    target, order = 0.02, 2.0
    _, h = size_field(g, eta, target, (0.0, 0.0, 1.0, 1.0), order=order, h_min=1e-9, h_max=1e9, gradient=1e9)
    hk = cell_size(g)
    n_new = np.sum((hk / h) ** 2)
    predicted = eta * (h / hk) ** order  # every new cell's indicator
    assert np.allclose(predicted, predicted[0], rtol=1e-12)
    assert np.sqrt(n_new) * predicted[0] == pytest.approx(target, rel=1e-12)


def test_size_field_bounds_gradient_and_sampling():
    g = rectangle_triangles(10, 10, perturbation=0.2, pattern="delaunay", seed=5)
    eta = np.where(np.linalg.norm(g.cell_centers - 0.5, axis=1) < 0.1, 1.0, 1e-6)  # a hot spot
    size, h = size_field(g, eta, 1e-3, (0.0, 0.0, 1.0, 1.0), h_min=0.01, h_max=0.2, gradient=0.5)
    assert h.min() == pytest.approx(0.01) and h.max() <= 0.2
    a, b = g.face_cells[g.face_cells[:, 1] >= 0].T
    d = np.linalg.norm(g.cell_centers[a] - g.cell_centers[b], axis=1)
    assert np.all(np.abs(h[a] - h[b]) <= 0.5 * d + 1e-12)  # Lipschitz with the gradient
    # the raster takes the nearest cell's size; one point and many points agree
    pts = np.random.default_rng(1).uniform(0.0, 1.0, (200, 2))
    many = size(pts)
    assert np.array_equal(many, np.array([size(p[None])[0] for p in pts]))
    assert many.min() >= 0.01 - 1e-12 and many.max() <= 0.2 + 1e-12
    assert isinstance(size, SizeField)


def test_adapt_beats_uniform_refinement_on_the_crack():
    """Must-show (coarse): one adaptation step from a/h = 5 (target 0.15) reaches a lower stress
    error than uniform refinement to a/h = 10 with fewer cells (measured 1022 cells, 0.203 vs
    1174 cells, 0.230); the estimate tracks the error on the adapted mesh as well."""
    before, after = crack_adapt(5, 0.15)
    uniform = crack_run(10)
    assert after["cells"] < uniform["cells"]
    assert after["stress_error"] < uniform["stress_error"]
    assert after["stress_error"] < 0.7 * before["stress_error"]
    assert 0.6 < after["estimate"] / after["stress_error"] < 1.2
    assert after["opening_error"] < before["opening_error"]


def test_adapt_beats_uniform_refinement_on_the_compression_crack():
    """Must-show for the contact traction: the slipping crack under compression, one step from
    a/h = 10 with target 0.0035 (measured 2612 cells: slip error 0.0177, traction error 0.0113)
    against uniform a/h = 20 (4342 cells: 0.0259, 0.0148): lower slip and traction errors with
    fewer cells."""
    _, after = crack_adapt(10, 0.0035, case="compression")
    uniform = crack_run(20, case="compression")
    assert after["converged"] and uniform["converged"]
    assert after["cells"] < uniform["cells"]
    assert after["traction_error"] < uniform["traction_error"]
    assert after["opening_error"] < uniform["opening_error"]  # the slip, tips excluded
    assert after["stress_error"] < uniform["stress_error"]


@pytest.mark.slow
def test_adapt_beats_uniform_refinement_fine():
    """From a/h = 10 with target 0.1: 3084 cells (0.127) against a/h = 20 (4328 cells, 0.149); with
    target 0.07: 5875 cells (0.099) for the error of a/h = 40 (16262 cells, 0.101)."""
    _, after = crack_adapt(10, 0.1)
    uniform = crack_run(20)
    assert after["cells"] < uniform["cells"] and after["stress_error"] < uniform["stress_error"]
    _, after = crack_adapt(10, 0.07)
    uniform = crack_run(40)
    assert after["cells"] < 0.5 * uniform["cells"]
    assert after["stress_error"] < 1.05 * uniform["stress_error"]


def test_adapt_scene(tmp_path):
    from refstate_dfm.scene import load_scene

    p = tmp_path / "flow.toml"
    p.write_text(FLOW_SCENE)
    res = adapt(load_scene(p))
    s = res.summary()
    assert res.remeshed and s["remeshed"]
    assert s["after"]["matrix_cells"] > s["before"]["matrix_cells"]
    assert s["after"]["estimate"] < s["before"]["estimate"]  # measured 0.159 -> 0.102 (target 0.079)
    assert res.init.converged and res.init0.converged
    assert {"flow", "mechanics", "fracture_mechanics"} <= set(s["after"]["error_indicators"])
    assert {"first_solve", "remesh", "second_solve", "total"} <= set(s["seconds"])


def test_adapt_keeps_a_mesh_that_meets_the_target(tmp_path):
    """The first level's estimate (0.20 on this coarse mesh, 173 cells) meets the target 1.0: no remeshing."""
    from refstate_dfm.scene import load_scene

    p = tmp_path / "flow.toml"
    p.write_text(FLOW_SCENE.replace("h_fracture = 0.5", "h_fracture = 1.0").replace("h_far = 2.0", "h_far = 4.0"))
    kept = adapt(load_scene(p), target_error=1.0)
    assert not kept.remeshed and kept.model is kept.model0
    assert kept.summary()["after"] == kept.summary()["before"]


def test_adapt_weights_steer_the_refinement_to_the_fractures(tmp_path):
    """Weights act on the size field only: with the matrix blocks weighted out, the step refines
    for the fracture indicators, fewer new matrix cells per new fracture cell than the plain step
    (measured on this flow scene: 928 / 32 = 29 plain, 290 / 24 = 12 fracture-driven)."""
    from refstate_dfm.scene import load_scene

    p = tmp_path / "flow.toml"
    p.write_text(FLOW_SCENE)
    scene = load_scene(p)
    with pytest.raises(ValueError, match="fracture_mechanic"):
        adapt(scene, weights={"fracture_mechanic": 10.0})
    with pytest.raises(ValueError, match="non-negative"):
        adapt(scene, weights={"flow": -1.0})
    plain = adapt(scene).summary()
    frac = adapt(scene, weights={"mechanics": 0.0, "flow": 0.0}).summary()
    assert frac["weights"] == {"mechanics": 0.0, "flow": 0.0} and plain["weights"] == {}
    assert frac["before"] == plain["before"]  # the same first level
    assert frac["after"]["fracture_cells"] > frac["before"]["fracture_cells"]
    grown = [(s["after"]["matrix_cells"] - s["before"]["matrix_cells"]) /
             (s["after"]["fracture_cells"] - s["before"]["fracture_cells"]) for s in (plain, frac)]
    assert grown[1] < 0.6 * grown[0]
