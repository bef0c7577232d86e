"""The per-block admissibility check (equations/equilibrium.py): a block that no contact
traction within the Coulomb cone can hold is named; the threshold friction is the closed form
|F.t| / |F.n| of a block cut off by one straight fracture."""
from __future__ import annotations

from dataclasses import replace

import numpy as np

from refstate_dfm.equations.equilibrium import block_obstructions
from refstate_dfm.model import build
from refstate_dfm.scene import scene_from_dict
from refstate_dfm.studies.hard_cases import CASES


def through_going():
    return build(scene_from_dict(CASES["zero_friction_through_going"].scene))


def test_threshold_friction_is_the_closed_form() -> None:
    model = through_going()
    assert model.mdg.num_blocks == 2
    obs = block_obstructions(model)  # friction 0
    assert sorted(o.block for o in obs) == [0, 1] and all(o.polylines == (0,) for o in obs)
    load = obs[0].net_load
    t = np.array([10.0, 4.0]) / np.hypot(10.0, 4.0)  # the fracture from (0, 3) to (10, 7)
    n = np.array([-t[1], t[0]])
    mu_star = abs(load @ t) / abs(load @ n)
    assert load @ n != 0 and 0.0 < mu_star < 1.0
    print(f"\nthrough-going fracture: block load {load} N/m, threshold friction {mu_star:.6f}")
    below = block_obstructions(model, replace(model.params, friction=mu_star * (1 - 1e-4)))
    above = block_obstructions(model, replace(model.params, friction=mu_star * (1 + 1e-4)))
    assert len(below) == 2 and not above
    # the loads on the two blocks are opposite halves of the balanced whole
    np.testing.assert_allclose(obs[0].net_load, -obs[1].net_load, rtol=1e-12)


def test_interior_fractures_and_supported_blocks_are_not_obstructions() -> None:
    for name in ("zero_friction", "x_all_arms_slipping", "stick_slip_cycling", "floating_block"):
        model = build(scene_from_dict(CASES[name].scene))
        assert not block_obstructions(model, replace(model.params, friction=0.0)), name


def test_the_initializer_stops_early_naming_the_blocks() -> None:
    model = through_going()
    init = model.initialize()
    assert not init.converged
    assert init.stop_reason.startswith("no_equilibrium: in iteration 1, block ")
    assert "polylines [0]" in init.stop_reason and init.failure_cuts == 0
