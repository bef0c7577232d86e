"""Barton-Bandis normal closure (``fracture.normal_law = "barton_bandis"``, issue 13):

* a closed fracture across the block under growing normal load closes along the hyperbola
  c(s) = a_max s / (k_n0 a_max + s) (closed form; the displacement is piecewise linear, which
  MPSA reproduces exactly, so the only error is Newton's tolerance);
* the law's derivative and the model's Jacobian with it agree with finite differences;
* the initializer converges with it and a forward run from its X0 stays at rest.
"""
from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

import refstate_dfm as rd
from refstate_dfm.ad.check import assert_system_jacobian
from refstate_dfm.constitutive.fracture import barton_bandis_closure
from refstate_dfm.equations.contact_conditions import check_contact_conditions
from refstate_dfm.model import build
from refstate_dfm.scene import load_scene_text
from scenes import basin

KN, AMAX, SIGMA = 2.0e10, 4.0e-4, 20.0e6

BLOCK = f"""
[domain]
box = [0.0, 0.0, 10.0, 10.0]
[fractures]
segments = [[0.0, 5.0, 10.0, 5.0]]
[mesh]
h_fracture = 1.0
h_far = 2.0
[effects]
flow = false
gravity = false
[rock]
shear_modulus = 1.0e9
lame_lambda = 1.0e9
[fracture]
normal_law = "barton_bandis"
normal_stiffness = {KN}
max_closure = {AMAX}
[boundary.left]
mechanics = "rollers"
[boundary.right]
mechanics = "rollers"
[boundary.bottom]
mechanics = "rollers"
[boundary.top]
mechanics = {{ traction = [0.0, {-SIGMA}] }}
"""


@pytest.fixture(scope="module")
def block():
    return build(load_scene_text(BLOCK))


def test_closure_follows_the_hyperbola(block) -> None:
    model = block
    ref = model.zero_reference()
    errors = []
    for f in (0.05, 0.1, 0.25, 0.5, 1.0):  # the load factor scales the top traction
        res = model.solve_step(ref, 1.0, params=replace(model.params, load_factor=f))
        assert res.converged, res.reason
        fl = model.fields(ref, res.x)
        s = f * SIGMA
        exact = -AMAX * s / (KN * AMAX + s)  # [u]_n = -c(s), a_mech,0 = 0, stress-free reference
        np.testing.assert_allclose(fl["traction"][:, 1], -s, rtol=1e-8)
        errors.append(np.abs(fl["jump"][:, 1] - exact).max() / abs(exact))
        assert np.all(fl["contact_state"] == 1)  # closed, sticking
    print(f"\nBarton-Bandis closure: max relative error per load {[f'{e:.1e}' for e in errors]}")
    assert max(errors) <= 1e-8
    # the closure is well inside the hyperbola's nonlinear range (c(sigma) = 0.7 a_max here)
    assert 0.5 * AMAX < float(barton_bandis_closure(SIGMA, KN, AMAX)) < AMAX


def test_the_hard_law_does_not_close(block) -> None:
    hard = build(load_scene_text(BLOCK, overrides={"fracture.normal_law": "hard"}))
    res = hard.solve_step(hard.zero_reference(), 1.0)
    assert res.converged
    assert np.abs(hard.fields(hard.zero_reference(), res.x)["jump"][:, 1]).max() <= 1e-12


def test_law_and_model_jacobian_fd(block) -> None:
    s = np.array([0.0, 1e5, 5e6, 3e7])
    rd.check_law("fracture.gap", "barton_bandis", np.array([1e-4, -2e-4, 0.0, 3e-4]), wrt="traction_n",
                 traction_n=s + 1.0, traction_n0=np.full(4, 2e6), dilation_angle=0.1, normal_stiffness=KN,
                 max_closure=AMAX)
    model = block
    ref = model.zero_reference()
    rng = np.random.default_rng(3)
    d = model.increment_scale()
    x = rng.normal(scale=0.3, size=model.unknowns.total) / d
    lam = model.unknowns.slice("lambda")
    x[lam] = np.tile([0.1, -5.0], x[lam].size // 2) + rng.normal(scale=0.2, size=x[lam].size)  # compressed
    assert_system_jacobian(lambda y: model.assemble(y, np.zeros_like(y), ref, 1.0), x, rtol=1e-5, atol=1e-7)


BASIN = basin('[fracture]\nnormal_law = "barton_bandis"\nnormal_stiffness = 1.0e10\nmax_closure = 5.0e-4',
               hf=4.0, hfar=15.0)


def test_initializer_with_barton_bandis_converges_and_stays_at_rest() -> None:
    model = build(load_scene_text(BASIN))
    init = model.initialize()
    assert init.converged, init.stop_reason
    check = check_contact_conditions(model, init.reference)
    assert check.ok(), check.describe()
    f0 = model.fields(init.reference)
    np.testing.assert_allclose(f0["aperture_mech"], 0.0, atol=1e-15)  # a_mech = a_mech,0 at X0
    run = model.run(init.reference, end_time=3 * 86400.0, time_step=86400.0)
    x0 = model.state_values(init.reference)
    final = model.state_values(run.reference, run.final.dx)
    du = np.abs(final["u"] - x0["u"]).max() / np.abs(x0["u"]).max()
    dp = np.abs(final["p"] - x0["p"]).max() / np.abs(x0["p"]).max()
    print(f"\nBarton-Bandis X0: {len(init.history)} iterations, Newton "
          f"{[h.newton_iterations for h in init.history]}; forward du/u0 {du:.1e}, dp/p0 {dp:.1e}")
    assert du <= 1e-8 and dp <= 1e-8
    assert all(s.newton_iterations <= 1 for s in run.states)
    # and it differs from the hard law's X0 (the closure is active under the in-situ stress)
    hard = build(load_scene_text(BASIN, overrides={"fracture.normal_law": "hard"}))
    h0 = hard.state_values(hard.initialize().reference)
    assert np.abs(h0["u"] - x0["u"]).max() > 1e-6
