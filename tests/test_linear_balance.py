"""The momentum/force-balance rows the effects assemble (mechanics, contact, gravity and the
couplings, each adding its own terms with precomputed products) equal the paper's equations
(4e)-(4f) written operator by operator with the discrete operators."""
from __future__ import annotations

from dataclasses import replace

import numpy as np

from refstate_dfm.ad import variable
from refstate_dfm.model import build
from refstate_dfm.scene import load_scene_text

SCENE = """
[domain]
box = [0.0, -3100.0, 100.0, -3000.0]
[fractures]
segments = [[30.0, -3060.0, 70.0, -3040.0], [50.0, -3072.0, 52.0, -3028.0]]
[mesh]
h_fracture = 8.0
h_far = 25.0
"""


def test_linear_balance_matches_the_operator_products() -> None:
    model = build(load_scene_text(SCENE))
    ops, biot = model.operators["mechanics"], model.operators["biot"]
    rng = np.random.default_rng(5)
    values = {k: rng.normal(size=s) for k, s in zip(model.unknowns.names, model.unknowns.sizes)}
    x = {k: variable(k, v) for k, v in values.items()}
    bc, body, t_char = model.mech_loads.values, model.mech_loads.body_force, 1.3e6
    params = replace(model.params, t_char=t_char)
    # the model's rows: X = X0 + dX with X0 = 0 and dX = the random values
    eqs = model.residual(model.unknowns.join(values), np.zeros(model.unknowns.total), model.zero_reference(),
                         1.0, params)
    mom, fb = eqs["momentum"], eqs["force_balance"]
    # eq. (4e): [div T + b] / (t_char sqrt|K|) + C^T mu / sqrt|K|; (4f): [W T - t_char L lambda + P p_f] / (t_char |m|)
    t = ops.disc.stress @ x["u"] + ops.disc.bound_stress @ (ops.mortar_to_faces @ x["u_m"] + bc) + biot.grad_p @ x["p"]
    mom_ref = (ops.div @ t + body + ops.rigid.T.tocsr() @ x["rigid"] * t_char).scale(ops.momentum_scale / t_char)
    fb_ref = (ops.wall_traction @ t - ops.contact_to_mortar @ x["lambda"] * t_char
              + ops.pressure_to_mortar @ x["p_f"]).scale(ops.force_scale / t_char)
    cols = list(zip(model.unknowns.names, model.unknowns.sizes))
    for a, b in ((mom, mom_ref), (fb, fb_ref)):
        np.testing.assert_allclose(a.val, b.val, rtol=1e-12, atol=1e-12 * np.abs(b.val).max())
        diff = abs(a.jacobian(cols) - b.jacobian(cols)).max()
        assert diff <= 1e-12 * abs(b.jacobian(cols)).max()


def test_residual_without_jacobian_has_the_same_values() -> None:
    """Line-search trial points evaluate G without derivatives: same numbers."""
    model = build(load_scene_text(SCENE))
    rng = np.random.default_rng(2)
    x = rng.normal(scale=1e-6, size=model.unknowns.total)
    ref = model.zero_reference().updated(model.hydrostatic_state())
    full = model.residual(x, 0 * x, ref, 3.0e7)
    cheap = model.residual(x, 0 * x, ref, 3.0e7, jacobian=False)
    for name, eq in full.items():
        np.testing.assert_array_equal(cheap[name].val, eq.val)
        assert not cheap[name].jac
