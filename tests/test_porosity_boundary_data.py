"""The porosity (3c) counts the boundary-data part of the discrete div(u - u0) (issue 14): around
the unloaded state (the naive method's laws, ``zero_reference(stress_free=True)``) and under load
ramping (``Parameters.load_factor`` / ``load_factor_prev``) the boundary displacement the loads cause
is part of the volumetric strain.

Closed form: a box without fractures under a uniform total stress (traction sides, no gravity,
p = 0 on all sides, steady): the strain is uniform, eps_v = tr(sigma) / (2 K_dr) (plane strain,
K_dr = lambda + mu), so phi = phi0 + alpha eps_v in *every* cell. MPSA reproduces uniform strains
exactly, so the porosity is exact to the solve's round-off (1e-12 relative here). Without the
boundary-data part the cells at the boundary are wrong by O(1) of the change (measured below)."""
from __future__ import annotations

from dataclasses import replace

import numpy as np

import refstate_dfm as rd

SCENE = """
[domain]
box = [0.0, 0.0, 10.0, 10.0]
[mesh]
h_fracture = 2.5
h_far = 2.5
[effects]
gravity = false
fluid_compressibility = false
[rock]
biot_alpha = 0.8
[loads]
lithostatic = false
hydrostatic = false
stress = [-1.0e7, -2.5e7, 0.0]
[boundary]
mechanics = "traction"
flow = "pressure"
"""


def test_porosity_counts_the_boundary_displacement_of_the_loads() -> None:
    m = rd.build(rd.load_scene_text(SCENE))
    r = m.scene.rock
    eps_v = (-1.0e7 - 2.5e7) / (2.0 * (r.lame_lambda + r.shear_modulus))
    change = r.biot_alpha * eps_v
    free = m.zero_reference(stress_free=True)
    res = m.solve_step(free, np.inf)
    assert res.converged
    phi = m.fields(free, res.x)["porosity"]
    err = np.abs(phi - r.porosity - change).max() / abs(change)
    # the old behaviour (boundary data of X0 = the loads): boundary cells miss their boundary part
    loaded = m.zero_reference()
    old = m.fields(loaded, res.x)["porosity"]
    err_old = np.abs(old - r.porosity - change).max() / abs(change)
    print(f"\nuniform compression: alpha eps_v = {change:.4e}; porosity error {err:.1e} (relative), "
          f"without the boundary-data part {err_old:.2f}")
    assert err < 1e-10
    assert err_old > 0.1
    # load ramping: half the load from the unloaded state, then the rest; each state's porosity
    # is alpha eps_v of its own load, and the previous time level uses the previous load
    half = m.solve_step(free, np.inf, params=replace(m.params, load_factor=0.5))
    ev = m.evaluation(half.x, np.zeros_like(half.x), free, np.inf, replace(m.params, load_factor=0.5))
    phi_half = np.asarray(ev.quantity("porosity")[0].val)
    np.testing.assert_allclose(phi_half - r.porosity, 0.5 * change, rtol=1e-10)
    p_full = replace(m.params, load_factor=1.0, load_factor_prev=0.5)
    full = m.solve_step(free, np.inf, dx_prev=half.x, params=p_full)
    ev = m.evaluation(full.x, half.x, free, np.inf, p_full)
    now, prev = ev.quantity("porosity")
    np.testing.assert_allclose(np.asarray(now.val) - r.porosity, change, rtol=1e-10)
    np.testing.assert_allclose(np.asarray(prev) - r.porosity, 0.5 * change, rtol=1e-10)
