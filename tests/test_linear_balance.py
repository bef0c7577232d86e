"""The precomputed momentum/force-balance products equal the operator-by-operator residual."""
from __future__ import annotations

import numpy as np

from refstate_dfm.ad import variable
from refstate_dfm.equations.mechanics import face_tractions, interface_force_balance, momentum_balance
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
    x = {k: variable(k, rng.normal(size=s)) for k, s in zip(model.unknowns.names, model.unknowns.sizes)}
    bc, body, t_char = model.mech_loads.values, model.mech_loads.body_force, 1.3e6
    mom, fb = model.balance.evaluate(x, bc, body, t_char)
    t = face_tractions(ops, x["u"], x["u_m"], bc, pressure_force=biot.grad_p @ x["p"])
    mom_ref = momentum_balance(ops, t, body, t_char, x["rigid"])
    fb_ref = interface_force_balance(ops, t, x["lambda"], t_char, x["p_f"])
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
