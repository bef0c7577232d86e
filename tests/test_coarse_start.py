"""The nested start of the first fixed-point step (``initialization.coarse_predictor``, issue 19):
the fracture-cell map between two meshes of one network, the transfer of tractions and jumps,
the same X0 as the plain start, the cost record, input errors; and the structural pattern that
keeps the Newton matrix's pattern fixed when cells close (``equations/patterns.py``)."""
from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest
import scipy.sparse as sps

from refstate_dfm.equations.patterns import jump_pattern
from refstate_dfm.grids.grid import GridError
from refstate_dfm.grids.mdgrid import fracture_cell_map
from refstate_dfm.initialization.fixed_point import InitializationError
from refstate_dfm.io.summary import dumps_summary, model_summary
from refstate_dfm.model import build
from refstate_dfm.scene import SceneError, load_scene_text
from scenes import basin

#: the initializer's test block with 10 MPa of background shear (half the cells slip)
SHEARED = basin("", hf=2.0, hfar=10.0)


@pytest.fixture(scope="module")
def scene():
    return load_scene_text(SHEARED, overrides={"loads.stress": [0.0, 0.0, 10e6]})


@pytest.fixture(scope="module")
def runs(scene):
    """(model, init) with the plain start and with the nested start from 2x coarser."""
    out = {}
    for factor in (0.0, 2.0):
        model = build(replace(scene, initialization=replace(scene.initialization, coarse_predictor=factor)))
        out[factor] = (model, model.initialize())
    return out


def test_fracture_cell_map_same_polyline_and_nearest(runs) -> None:
    fine = runs[2.0][0]
    coarse = fine.coarsened(2.0)
    ff, fc = fine.mdg.fracture, coarse.mdg.fracture
    assert np.array_equal(fracture_cell_map(ff, ff), np.arange(ff.num_cells))  # a mesh onto itself
    idx = fracture_cell_map(ff, fc)
    assert np.array_equal(fc.polyline[idx], ff.polyline)
    # brute force: the nearest coarse cell of the same polyline
    d = np.linalg.norm(ff.cell_centers[:, None, :] - fc.cell_centers[None, :, :], axis=2)
    d[ff.polyline[:, None] != fc.polyline[None, :]] = np.inf
    np.testing.assert_allclose(d[np.arange(ff.num_cells), idx], d.min(axis=1), rtol=0, atol=1e-12)
    assert d.min(axis=1).max() <= coarse.scene.mesh.h_fracture  # within one coarse cell
    other = replace(fc, polyline=np.full_like(fc.polyline, fc.polyline.max() + 7))
    with pytest.raises(GridError, match="polylines"):
        fracture_cell_map(ff, other)


def test_transfer_onto_the_same_mesh_is_exact_and_needs_one_iteration(runs) -> None:
    """From a model onto itself the transfer gives the tractions exactly and the jumps exactly
    (minimum-norm interface displacements), and the first step then converges in one Newton
    iteration: the start decides every branch."""
    from refstate_dfm.initialization.fixed_point import PREDICTOR_KEY, _start_reference, _step_parameters

    model = runs[0.0][0]
    model.config[PREDICTOR_KEY] = True
    try:
        ref = _start_reference(model, True)
        params = _step_parameters(model, {}, 1, True)
        dt = model.scene.initialization.pseudo_time_step
        first = model.solve_step(ref, dt, params=params)
        plain = model.initial_guess(np.zeros(model.unknowns.total), ref, params)
        start = model.transferred(plain, model, first.x)
        a, b = model.unknowns.split(start), model.unknowns.split(first.x)
        jump = model.operators["mechanics"].jump
        np.testing.assert_array_equal(a["lambda"], b["lambda"])
        np.testing.assert_allclose(jump @ a["u_m"], jump @ b["u_m"], rtol=0, atol=1e-13 * np.abs(jump @ b["u_m"]).max())
        for k in ("u", "p", "p_f"):  # the rest of the start is the plain one
            np.testing.assert_array_equal(a[k], model.unknowns.split(plain)[k])
        again = model.solve_step(ref, dt, params=params, dx_guess=start)
        assert first.iterations >= 2 and again.iterations <= 1
    finally:
        model.config.pop(PREDICTOR_KEY, None)


def test_nested_start_same_x0_fewer_first_step_iterations_and_recorded(runs) -> None:
    (m0, plain), (m2, nested) = runs[0.0], runs[2.0]
    assert plain.converged and nested.converged, (plain.stop_reason, nested.stop_reason)
    assert plain.coarse_start is None
    cs = nested.coarse_start
    assert cs is not None and cs.failure is None and cs.factor == 2.0
    assert 0 < cs.matrix_cells < m2.mdg.matrix.num_cells and 0 < cs.fracture_cells < m2.mdg.fracture.num_cells
    assert cs.newton_iterations >= 1 and cs.factorizations >= 1 and cs.seconds > 0
    assert nested.seconds >= cs.seconds  # the coarse step is part of the initializer's time
    n0, n2 = plain.history[0].newton_iterations, nested.history[0].newton_iterations
    print(f"\nfirst-step Newton: plain {n0}, nested {n2} (coarse {cs.newton_iterations} on {cs.matrix_cells} cells)")
    assert n2 < n0
    d = m0.unknowns.split(m0.increment_scale())
    for k, a in plain.reference.values.items():  # X0 the same to the Newton tolerance's effect
        b = nested.reference.values[k]
        if k in ("v_m", "rigid"):  # ~0 in the state: compare in Newton's scaled units
            assert np.abs(d[k] * (a - b)).max() <= 1e-8, k
        else:
            assert np.linalg.norm(a - b) <= 1e-9 * np.linalg.norm(b), k
    rest = m2.at_rest_residual(nested.reference)
    assert rest[0] <= rest[1]
    s = json.loads(dumps_summary(model_summary(m2, nested, timings={"mesh": 0.0, "total": 1.0})))
    assert s["coarse_start"]["matrix_cells"] == cs.matrix_cells


def test_bad_factor_and_grid_built_model_are_errors(scene) -> None:
    with pytest.raises(SceneError, match="initialization.coarse_predictor"):
        load_scene_text(SHEARED + "\n[initialization]\ncoarse_predictor = 0.5\n")
    model = build(scene)
    with pytest.raises(InitializationError, match="coarse_predictor"):
        model.initialize(coarse_predictor=0.5)
    given = build(scene, mdg=model.mdg)  # built from a given grid: nothing to coarsen
    with pytest.raises(SceneError, match="given grid"):
        given.initialize(coarse_predictor=2.0)


def test_jump_pattern_is_the_jump_operators_columns(runs) -> None:
    model = runs[0.0][0]
    jump = model.operators["mechanics"].jump.tocsr()
    itf = model.mdg.interface
    keys, shape = jump_pattern(model, itf.fracture_cell)
    assert shape == (itf.num_cells, jump.shape[1])
    rows, cols = keys // shape[1], keys % shape[1]
    for r in range(0, itf.num_cells, 7):
        f = itf.fracture_cell[r]
        want = np.unique((2 * (jump[2 * f:2 * f + 2].indices // 2))[:, None] + np.arange(2))
        np.testing.assert_array_equal(np.sort(cols[rows == r]), want)


def test_newton_matrix_pattern_does_not_depend_on_the_state(runs) -> None:
    """The Jacobian at the stress-free start and at a state with every fracture closed far
    below its residual aperture (the aperture law's constant branch) has one pattern."""
    model, init = runs[0.0]
    ref = init.reference
    dt = model.scene.initialization.pseudo_time_step
    zero = np.zeros(model.unknowns.total)
    closed = model.unknowns.split(zero.copy())
    jump = model.operators["mechanics"].jump
    target = np.zeros(jump.shape[0])
    target[1::2] = -1.0  # normal jump -1 m: every cell closed beyond its residual aperture
    closed["u_m"][:] = jump.T @ sps.linalg.spsolve((jump @ jump.T).tocsc(), target)
    pats = []
    for x in (zero, model.unknowns.join(closed)):
        _, jac = model.assemble(x, zero, ref, dt)
        j = sps.csr_matrix(jac)
        j.sort_indices()
        pats.append((j.indptr.copy(), j.indices.copy()))
    assert np.array_equal(pats[0][0], pats[1][0]) and np.array_equal(pats[0][1], pats[1][1])


def test_cli_prints_the_nested_start(runs, capsys) -> None:
    from refstate_dfm.cli import _print_init_block

    model, init = runs[2.0]
    _print_init_block(model_summary(model, init, timings={"mesh": 0.0, "total": 1.0}))
    line = next(ln for ln in capsys.readouterr().out.splitlines() if "nested start" in ln)
    assert f"{init.coarse_start.matrix_cells} coarse cells" in line and "coarse_predictor 2" in line


#: three fractures crossing pairwise at the corners of a ~2 m triangle: a tiny enclosed block
TRIANGLE = ("[[46.0, -3051.0, 54.0, -3051.0], [47.0, -3054.4, 52.0, -3045.9], "
            "[53.0, -3054.4, 48.0, -3045.9]]")


def test_tiny_enclosed_blocks_are_named_when_a_contact_step_fails() -> None:
    """A 1-2-cell block enclosed by fractures (docs/iterative_solvers.md: with its walls slipping
    nothing holds it) is named in the stop reason of a failed step, with the remedy."""
    from refstate_dfm.equations.mechanics import floating_blocks, small_floating_blocks

    scene = load_scene_text(basin("", segments=TRIANGLE, hf=2.0, hfar=10.0),
                            overrides={"loads.stress": [0.0, 0.0, 10e6], "solver.max_newton_iterations": 1,
                                       "initialization.max_step_cuts": 0})
    model = build(scene)
    small = small_floating_blocks(model.mdg)
    cells = np.bincount(model.mdg.cell_block)
    assert small.size >= 1 and set(small) <= set(floating_blocks(model.mdg)) and cells[small].max() <= 2
    init = model.initialize()
    assert not init.converged and init.stop_reason.startswith("newton_failed")
    assert f"{small.size} blocks of at most 2 cells" in init.stop_reason
    assert "mesh.intersection_refinement" in init.stop_reason
    plain = build(load_scene_text(SHEARED))  # two crossing fractures enclose nothing small
    assert small_floating_blocks(plain.mdg).size == 0 and plain.failure_note() == ""
