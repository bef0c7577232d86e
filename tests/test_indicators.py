"""Error indicators (issue 18, item 3): exactness, the hypercircle identity of the flow
indicator, the effectivity of the mechanics indicator on Sneddon's crack, the model hook.

Measured (``python benchmarks/error_indicators.py``, docs/error_indicators.md):

* flow, p = x(1-x) sin(2 pi y) on perturbed Delaunay triangles, MPFA: effectivity against
  ``sqrt(||grad(p - s_h)||^2 + ||u - sigma_h||^2)`` 0.990 / 0.998 / 0.9995 / 0.9999 at n = 8 / 16 /
  32 / 64 (the Prager–Synge identity up to the source oscillation), against the flux error alone
  1.68 / 1.67 / 1.67 / 1.68.
* mechanics, Sneddon's crack (centred, one position): effectivity against ||sigma - sigma_h||_L2
  0.86 / 0.95 / 0.81 / 0.87 at a/h = 5 / 10 / 20 / 40 (0 deg), 0.88 / 0.95 / 0.90 / 0.83 (30 deg);
  the crack under compression 0.97 / 0.91 / 0.84 / 0.89.
"""
from __future__ import annotations

import numpy as np
import pytest

from refstate_dfm.grids.structured import rectangle_triangles
from refstate_dfm.indicators import (
    compression_stress,
    crack_run,
    error_indicators,
    flow_indicator,
    flow_manufactured_run,
    indicator_summary,
    potential_nodes,
    sneddon_stress,
    stress_jump_indicator,
    two_level,
)
from refstate_dfm.verification.analytic import LAM, MU, compression_displacement, sneddon_displacement
from scenes import TINY


def test_sneddon_stress_is_the_stress_of_the_exact_displacement():
    """Hooke's law of central differences of sneddon_displacement (step 1e-6 a: truncation
    ~1e-12 relative, round-off ~1e-10 of |u| / 1e-6) matches the closed-form stress."""
    x = np.array([0.3, 1.7, -2.0, 0.05])
    y = np.array([0.4, -0.2, 1.1, 0.02])
    for angle in (0.0, 0.5):
        e = 1e-6

        def du(dx, dy):
            return (sneddon_displacement(x + dx, y + dy, angle) - sneddon_displacement(x - dx, y - dy, angle)) / (2 * e)

        ux, uy = du(e, 0.0), du(0.0, e)
        tr = ux[:, 0] + uy[:, 1]
        fd = np.column_stack([2 * MU * ux[:, 0] + LAM * tr, 2 * MU * uy[:, 1] + LAM * tr, MU * (ux[:, 1] + uy[:, 0])])
        exact = sneddon_stress(x, y, angle)
        assert np.abs(fd - exact).max() < 1e-5 * np.abs(exact).max()


def test_compression_stress_is_the_stress_of_the_exact_displacement():
    """As above, for the slipping crack under compression (mode II Westergaard + far field)."""
    x = np.array([0.3, 1.7, -2.0, 0.05])
    y = np.array([0.4, -0.2, 1.1, 0.3])
    e = 1e-6

    def du(dx, dy):
        return (compression_displacement(x + dx, y + dy) - compression_displacement(x - dx, y - dy)) / (2 * e)

    ux, uy = du(e, 0.0), du(0.0, e)
    tr = ux[:, 0] + uy[:, 1]
    fd = np.column_stack([2 * MU * ux[:, 0] + LAM * tr, 2 * MU * uy[:, 1] + LAM * tr, MU * (ux[:, 1] + uy[:, 0])])
    exact = compression_stress(x, y)
    assert np.abs(fd - exact).max() < 1e-5 * np.abs(exact).max()


def test_compression_crack_effectivity_coarse():
    """The closed, slipping crack under compression (contact active on every cell): eta /
    ||sigma - sigma_h|| measured 0.97 / 0.91 at a/h = 5 / 10 (centred); the slip and contact
    traction errors decrease."""
    runs = [crack_run(lv, case="compression") for lv in (5, 10)]
    assert all(r["converged"] for r in runs)
    eff = np.array([r["estimate"] / r["stress_error"] for r in runs])
    assert np.all((eff > 0.6) & (eff < 1.2)), eff
    assert runs[1]["opening_error"] < runs[0]["opening_error"]  # slip, tips excluded: 0.134 -> 0.065
    assert runs[1]["traction_error"] < runs[0]["traction_error"]  # 0.047 -> 0.036
    # the wall terms compare the matrix traction with t_char R^T lambda (1 MPa here): measured
    # 0.0014 against 0.0078 for the matrix terms at a/h = 10; a sign error in the wall traction
    # would leave a ~2 MPa mismatch on every wall (~0.06)
    r = runs[1]
    assert np.sqrt(np.sum(r["eta_fracture"] ** 2)) < 0.3 * np.sqrt(np.sum(r["eta_cells"] ** 2))


def test_stress_jump_indicator_vanishes_for_a_uniform_stress_and_sees_a_jump():
    g = rectangle_triangles(6, 6, perturbation=0.2, pattern="delaunay", seed=1)
    s = np.tile([1.0e6, -2.0e6, 3.0e5], (g.num_cells, 1))
    eta, _ = stress_jump_indicator(g, s)
    assert np.all(eta == 0.0)
    # one interior cell off by ds: its faces carry |ds n| jumps, each shared half and half with the
    # neighbour: eta_K^2 = sum_f 1/2 |f|^2 |ds n_f|^2
    k = int(np.argmin(np.linalg.norm(g.cell_centers - 0.5, axis=1)))
    s2 = s.copy()
    s2[k, 0] += 1.0e5
    eta, _ = stress_jump_indicator(g, s2)
    n = g.face_normals[g.cell_faces[k]]  # |f| n_f
    expected = np.sqrt(0.5 * np.sum((1.0e5 * n[:, 0]) ** 2))
    assert eta[k] == pytest.approx(expected, rel=1e-12)
    nb = np.setdiff1d(g.face_cells[g.cell_faces[k]].ravel(), [k, -1])
    assert np.all(eta[nb] > 0) and np.count_nonzero(eta) == 1 + nb.size


def test_potential_reconstruction_is_exact_for_linear_potentials():
    """p = 2 + 3x - y, sigma = -grad p: the postprocessed, averaged potential is p at the nodes
    and the flow indicator vanishes (to round-off)."""
    g = rectangle_triangles(7, 5, perturbation=0.25, pattern="delaunay", seed=3)
    grad = np.array([3.0, -1.0])
    flux = -(g.face_normals @ grad)
    p = 2.0 + g.cell_centers @ grad
    s = potential_nodes(g, flux, p, 1.0)
    assert np.abs(s - (2.0 + g.nodes @ grad)).max() < 1e-12
    assert flow_indicator(g, flux, p, 1.0).max() < 1e-12


@pytest.mark.parametrize("method", ["mpfa", "tpfa"])
def test_flow_indicator_hypercircle_identity(method):
    """div sigma_h = f_K and s_h = 0 on the boundary: eta^2 = ||grad(p - s_h)||^2 + ||u - sigma_h||^2
    up to the source oscillation (O(h) relative, measured 1.0 % at n = 8 for MPFA). Holds for any
    locally conservative flux, also TPFA on these triangles, where the error does not vanish."""
    rows = [flow_manufactured_run(n, method=method) for n in (8, 16, 32)]
    eff = np.array([r["effectivity"] for r in rows])
    assert np.all(np.abs(eff - 1.0) < 0.02), eff
    assert abs(eff[-1] - 1.0) < abs(eff[0] - 1.0)  # the oscillation term shrinks
    for r in rows:
        assert r["estimate"] >= r["potential_error"]  # the guaranteed bound (Prager–Synge)
        assert r["balance"] < 1e-12
    if method == "mpfa":  # consistent: first order, the flux effectivity in a constant band
        est = np.array([r["estimate"] for r in rows])
        assert np.all(np.log2(est[:-1] / est[1:]) > 0.9)
        fe = np.array([r["flux_effectivity"] for r in rows])
        assert fe.max() / fe.min() < 1.05, fe


def test_sneddon_effectivity_coarse():
    """eta / ||sigma - sigma_h||_L2 on Sneddon's crack at a/h = 5, 10, 20 (centred crack):
    measured 0.86 / 0.95 / 0.81; the band [0.6, 1.2] and a spread < 1.3 hold the measured
    values with the mesh-alignment scatter of one unstructured mesh (VERIFICATION 3a notes up
    to 2x in the opening error) shrunk by the global norm. The wall-traction part decreases."""
    runs = [crack_run(lv) for lv in (5, 10, 20)]
    eff = np.array([r["estimate"] / r["stress_error"] for r in runs])
    assert np.all((eff > 0.6) & (eff < 1.2)), eff
    assert eff.max() / eff.min() < 1.3, eff
    err = np.array([r["stress_error"] for r in runs])
    assert np.all(err[1:] < err[:-1])
    walls = np.array([np.sqrt(np.sum(r["eta_fracture"] ** 2)) / r["norm"] for r in runs])
    assert walls[-1] < 0.6 * walls[0], walls


@pytest.mark.slow
@pytest.mark.parametrize("case, angle", [("sneddon", 0.0), ("sneddon", 30.0), ("compression", 20.0)])
def test_sneddon_effectivity_ladder(case, angle):
    """Four levels a/h = 5..40 (centred crack): Sneddon at 0 and 30 degrees measured 0.81-0.95,
    the crack under compression 0.84-0.97."""
    runs = [crack_run(lv, angle, case=case) for lv in (5, 10, 20, 40)]
    eff = np.array([r["estimate"] / r["stress_error"] for r in runs])
    assert np.all((eff > 0.6) & (eff < 1.2)), eff
    assert eff.max() / eff.min() < 1.3, eff


def test_two_level_indicator():
    coarse = rectangle_triangles(4, 4, pattern="right")
    fine = rectangle_triangles(8, 8, pattern="right")
    const_c, const_f = np.full(coarse.num_cells, 2.0), np.full(fine.num_cells, 2.0)
    assert np.all(two_level(coarse, fine, const_c, const_f) == 0.0)
    # a linear field sampled at cell centres: the difference is O(h) per unit area, halving with h
    lin = [two_level(rectangle_triangles(n, n, pattern="right"), rectangle_triangles(2 * n, 2 * n, pattern="right"),
                     rectangle_triangles(n, n, pattern="right").cell_centers[:, 0],
                     rectangle_triangles(2 * n, 2 * n, pattern="right").cell_centers[:, 0]) for n in (4, 8)]
    totals = [np.sqrt(np.sum(v**2)) for v in lin]
    assert totals[0] > 0 and totals[1] == pytest.approx(totals[0] / 2, rel=0.05)


def test_model_indicators_and_summary(tmp_path):
    """A closed, sticking cross under a uniform stress: the exact state is the uniform stress,
    which MPSA reproduces, so the mechanics indicators are at round-off; the summary block."""
    from refstate_dfm.model import build
    from refstate_dfm.scene import load_scene

    p = tmp_path / "tiny.toml"
    p.write_text(TINY)
    model = build(load_scene(p))
    init = model.initialize()
    assert init.converged
    ind = error_indicators(model, init.reference)
    assert set(ind) == {"mechanics", "fracture_mechanics"}
    assert ind["mechanics"].shape == (model.mdg.matrix.num_cells,)
    assert ind["fracture_mechanics"].shape == (model.mdg.fracture.num_cells,)
    assert max(v.max() for v in ind.values()) < 1e-12
    s = indicator_summary(ind)
    assert set(s["mechanics"]) == {"estimate", "max", "argmax", "cells"}
    assert s["mechanics"]["cells"] == model.mdg.matrix.num_cells


def test_flow_indicator_at_hydrostatic_rest(tmp_path):
    """Gravity on, hydrostatic pressure and lithostatic stress: X0 is at rest (the paper's
    fixed-point property), the Darcy flux is round-off and so is the flow indicator (relative to
    the buoyancy flux ||K^{1/2} rho g||; measured 2e-15), in the scene's potential gravity form."""
    from refstate_dfm.model import build
    from refstate_dfm.scene import load_scene

    p = tmp_path / "rest.toml"
    text = TINY.replace("flow = false", "flow = true").replace("gravity = false", "gravity = true")
    p.write_text(text.replace("lithostatic = false", "lithostatic = true").replace("hydrostatic = false",
                                                                                  "hydrostatic = true"))
    model = build(load_scene(p))
    init = model.initialize()
    assert init.converged and model.operators["flow"].gravity_form == "potential"
    ind = error_indicators(model, init.reference)
    assert np.sqrt(np.sum(ind["flow"] ** 2)) < 1e-10
    assert np.sqrt(np.sum(ind["mechanics"] ** 2)) > 1e-4  # the lithostatic gradient: h |grad sigma| (see Limits)
