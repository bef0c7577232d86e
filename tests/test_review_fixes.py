"""Defects a review found (issue 14): fracture ends on a Dirichlet side get that side's pressure,
and ``model.fields`` accepts every state the library returns."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from refstate_dfm.model import build
from refstate_dfm.scene import load_scene_text
from scenes import basin

SEGMENTS = "[[0.0, -3050.0, 60.0, -3040.0], [50.0, -3072.0, 52.0, -3028.0]]"  # one touches the left side


def test_fracture_end_on_a_dirichlet_side_gets_that_sides_pressure() -> None:
    model = build(load_scene_text(basin("[boundary.left]\nflow = { pressure = 5.0e6 }", segments=SEGMENTS)))
    fops = model.operators["flow"]
    nodes = fops.fracture.dirichlet_nodes
    x = model.mdg.fracture.nodes[nodes]
    left = np.isclose(x[:, 0], 0.0)
    assert left.any()
    np.testing.assert_array_equal(model.fracture_bc[left], 5.0e6)  # was the hydrostatic ~0.49 MPa
    faces = model.mdg.side_faces("left")
    np.testing.assert_array_equal(model.flow_bc.values[faces], 5.0e6)
    # a hydrostatic side keeps the hydrostatic value at its fracture ends
    plain = build(load_scene_text(basin(segments=SEGMENTS)), mdg=model.mdg)
    rho_g = 1000.0 * 9.81
    np.testing.assert_allclose(plain.fracture_bc[left], -rho_g * (x[left, 1] + 3000.0), rtol=1e-3)


def test_fields_accepts_every_state_the_library_returns() -> None:
    model = build(load_scene_text(basin(segments=SEGMENTS)))
    init = model.initialize()
    run = model.run(init.reference, end_time=86400.0, time_step=86400.0)
    f_ref = model.fields(init.reference)
    f_run = model.fields(run.final)  # a RunState
    f_pair = model.fields(run.reference, run.final.dx)
    for k in f_pair:
        np.testing.assert_array_equal(f_run[k], f_pair[k], err_msg=k)
    np.testing.assert_allclose(f_run["displacement"], f_ref["displacement"], rtol=0, atol=1e-12)
    naive = model.initialize(method="naive")
    f_naive = model.fields(naive.reference)
    assert set(f_naive) == set(f_ref)
    run_naive = model.run(naive.reference, end_time=86400.0, time_step=86400.0)
    assert set(model.fields(run_naive.final)) == set(f_ref)


def test_closed_fracture_with_a_measured_aperture_is_at_rest_at_x0() -> None:
    """A closed 45-degree fracture given a_mech,0 = 1e-4 m: the fixed point is reached in a few
    iterations with a_mech = a_mech,0 on every cell and a forward run stays at rest (before:
    the increment stayed at 1.7e-2 forever, X0's normal jump went 1e-4 m further into
    interpenetration per iteration)."""
    for friction in (0.6, 0.0):
        extra = f"[fracture]\nreference_aperture = 1.0e-4\nfriction = {friction}"
        model = build(load_scene_text(basin(extra, segments="[[30.0, -3070.0, 70.0, -3030.0]]", hf=4.0)))
        init = model.initialize()
        assert init.converged, init.stop_reason
        f = model.fields(init.reference)
        closed = f["contact_state"] > 0
        print(f"\nfriction {friction}: {len(init.history)} iterations, Newton "
              f"{[h.newton_iterations for h in init.history]}, closed {closed.sum()}/{closed.size}, "
              f"max |a_mech - a_mech,0| {np.abs(f['aperture_mech'] - 1e-4).max():.1e}")
        assert len(init.history) <= 6
        assert closed.all()  # compressed everywhere: the case the review found
        np.testing.assert_allclose(f["aperture_mech"], 1e-4, rtol=0, atol=1e-15)
        run = model.run(init.reference, end_time=3 * 86400.0, time_step=86400.0)
        assert all(s.newton_iterations == 0 for s in run.states)
        x0 = model.state_values(init.reference)
        x1 = model.state_values(run.reference, run.final.dx)
        assert np.abs(x1["u"] - x0["u"]).max() == 0.0 and np.abs(x1["p"] - x0["p"]).max() == 0.0


def test_lowering_friction_after_equilibrium_converges(tmp_path) -> None:
    """Salt Cove coarse (4 m / 60 m), friction 0.6 for three iterations, then 0.4: after the
    drop only drainage is left (slip dilates, the fracture pressure drops and drains over the
    pseudo steps); the pseudo step grows past the scene's (``initialization.drainage_growth``)
    and the equilibrium is reached in <= 10 iterations (before: 20 iterations, not converged),
    with |t_t| <= 0.4 |t_n| on every contact cell and at rest in a forward run. Measured on the
    ungraded mesh (10 iterations); with the tip grading of the [mesh] default (0.5) it converges
    in 12."""
    import refstate_dfm as rd
    from refstate_dfm.equations.contact_conditions import check_contact_conditions
    from refstate_dfm.initialization.fixed_point import parameters_at

    scene = rd.load_scene(Path(__file__).resolve().parents[1] / "examples" / "scenes" / "salt_cove.toml",
                          overrides={"mesh.h_fracture": 4.0, "mesh.h_far": 60.0, "mesh.tip_refinement": 1.0})
    model = build(scene)
    schedule = {"fracture.friction": (0.6, 0.6, 0.6, 0.4)}
    init = model.initialize(schedule=schedule)
    h = init.history
    print(f"\nfriction 0.6 -> 0.4: {len(h)} iterations, Newton {[r.newton_iterations for r in h]}, "
          f"dt {[f'{r.time_step:.1e}' for r in h]}")
    assert init.converged, init.stop_reason
    assert len(h) <= 10
    params = parameters_at(model, schedule, len(h))
    assert params.friction == 0.4
    check = check_contact_conditions(model, init.reference, params=params)
    assert check.ok(), check.describe()
    f = model.fields(init.reference)
    closed = f["contact_state"] > 0
    t = f["traction"]
    assert np.all(np.abs(t[closed, 0]) <= 0.4 * np.abs(t[closed, 1]) * (1 + 1e-9) + 1e-9 * np.abs(t).max())
    model.params = params  # the forward run with the friction the initializer ended on
    run = model.run(init.reference, end_time=2 * 86400.0, time_step=86400.0)
    assert all(s.newton_iterations == 0 for s in run.states)
