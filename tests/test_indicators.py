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
    assert ind["fracture_flow"].shape == (model.mdg.fracture.num_cells,)
    assert np.sqrt(np.sum(ind["fracture_flow"] ** 2)) < 1e-10  # the fractures at rest too
    assert ind["fracture_interface_flow"].shape == (model.mdg.fracture.num_cells,)
    assert np.sqrt(np.sum(ind["fracture_interface_flow"] ** 2)) < 1e-10  # tr p = p_f, v_m = 0
    assert np.sqrt(np.sum(ind["mechanics"] ** 2)) > 1e-4  # the lithostatic gradient: h |grad sigma| (see Limits)


def _network_t(n: int, T: float = 2.0, f_h: float = 3.0, f_v: float = 5.0):
    """A 'T' network on the unit square: a through-going horizontal fracture (y = 1/2, potential 0
    at both ends) and a vertical branch from the junction to a tip at y = 7/8, sources f_h, f_v per
    length, transmissivity T. Exact: theta_v = A - f_v (y - 7/8)^2 / (2T) on the branch (no flow
    at the tip), theta_h = f_h x (1 - x) / (2T) + Q min(x, 1 - x) / (2T) on the through fracture,
    with Q = f_v 3/8 the branch's outflow at the junction and A from continuity there. Returns the
    fracture grid, its geometry, the TPFA solution and the exact gradient / flux."""
    from lattice import lattice_mesh
    from refstate_dfm.discretization import fracture_flow as ff
    from refstate_dfm.grids.mdgrid import build_mdgrid

    h = n // 2
    mdg = build_mdgrid(lattice_mesh([(0, h, n, h), (h, h, h, 7 * n // 8)], n), (0.0, 0.0, 1.0, 1.0))
    fr = mdg.fracture
    geom = ff.fracture_flow_geometry(fr, fr.on_boundary)
    vertical = np.abs(fr.cell_centers[:, 0] - 0.5) < 1e-12
    src = np.where(vertical, f_v, f_h) * fr.cell_volumes
    ncell = fr.num_cells
    columns = np.column_stack([geom.divergence @ ff.face_fluxes(geom, T, e) for e in np.eye(ncell)])
    theta = np.linalg.solve(columns, src)  # the cell balances: net outflow = source (linear in theta)
    flux = ff.face_fluxes(geom, T, theta)
    Q, tip = f_v * 3.0 / 8.0, 7.0 / 8.0
    A = f_h * 0.25 / (2 * T) + Q * 0.5 / (2 * T) + f_v * (0.5 - tip) ** 2 / (2 * T)

    def grad(p):  # exact d theta / dx, d theta / dy at points p of each cell (cell order)
        on_v = vertical
        gx = f_h * (1 - 2 * p[:, 0]) / (2 * T) + np.where(p[:, 0] < 0.5, Q, -Q) / (2 * T)
        gy = -f_v * (p[:, 1] - tip) / T
        return np.where(on_v[:, None], np.column_stack([0 * gy, gy]), np.column_stack([gx, 0 * gx]))

    assert A > 0
    return fr, geom, theta, flux, grad, T


def _true_fracture_error(fr, geom, theta, flux, grad, T) -> float:
    """sqrt(||T^{1/2} d(theta - s_h)||^2 + ||T^{-1/2}(u - sigma_h)||^2) along the network, by
    Simpson's rule (exact: the integrands are quadratic), with the same s_h and sigma_h as the
    indicator (rebuilt here from the definitions)."""
    nc = fr.num_cells
    fe, pair = geom.face_ends, np.arange(geom.num_pairs)
    out = np.bincount(fe[:, 0], flux, 2 * nc) - np.bincount(fe[pair, 1], flux[pair], 2 * nc)
    s0, s1 = -out[0::2], out[1::2]
    a, b = fr.nodes[fr.cell_nodes[:, 0]], fr.nodes[fr.cell_nodes[:, 1]]
    L = fr.cell_volumes
    t = (b - a) / L[:, None]
    # s_h node values: the indicator's construction (local potentials averaged, Dirichlet 0)
    sc = L / 2
    loc = lambda s: theta - (s0 * (s - sc) + (s1 - s0) * (s**2 - sc**2) / (2 * L)) / T  # noqa: E731
    ends = np.column_stack([loc(0 * L), loc(L)]).ravel()
    node = fr.cell_nodes.ravel()
    sh = np.bincount(node, ends, fr.nodes.shape[0]) / np.maximum(np.bincount(node, minlength=fr.nodes.shape[0]), 1)
    sh[fr.on_boundary] = 0.0
    g_h = (sh[fr.cell_nodes[:, 1]] - sh[fr.cell_nodes[:, 0]]) / L
    tot = 0.0
    for w, xi in ((1 / 6, 0.0), (4 / 6, 0.5), (1 / 6, 1.0)):
        p = a + xi * (b - a) + 1e-13 * t * (0.5 - xi)  # inside the cell: the side of x = 1/2 at the junction
        ge = np.sum(grad(p) * t, axis=1)
        sig = s0 + xi * (s1 - s0)
        tot += np.sum(w * L * (T * (ge - g_h) ** 2 + (-T * ge - sig) ** 2 / T))
    return float(np.sqrt(tot))


def test_fracture_flow_indicator_hypercircle_identity_on_a_network():
    """The 1D estimator on a 'T' with a tip, a junction and Dirichlet ends: the fluxes are
    conservative at the junction and the sources cell-wise constant, so eta^2 equals the
    reconstruction's energy error exactly (Prager–Synge; equal transmissivities at the junction
    make the t_e-weighted node average the plain one used by the reference). The TPFA fluxes are
    exact here (linear fluxes), so the estimate is the error of the P1 potential of a quadratic
    solution: first order (measured 0.111 / 0.0550 / 0.0274 / 0.0137 at n = 8 / 16 / 32 / 64,
    effectivity 1 - 1e-11)."""
    from refstate_dfm.indicators import fracture_flow_indicator

    est = []
    for n in (8, 16, 32):
        fr, geom, theta, flux, grad, T = _network_t(n)
        eta = fracture_flow_indicator(fr, geom, flux, theta, T, dirichlet_potential=np.zeros(geom.num_faces
                                                                                              - geom.num_pairs))
        true = _true_fracture_error(fr, geom, theta, flux, grad, T)
        assert abs(np.sqrt(np.sum(eta**2)) / true - 1.0) < 1e-10, (n, np.sqrt(np.sum(eta**2)), true)
        est.append(np.sqrt(np.sum(eta**2)))
    est = np.array(est)
    assert np.all(np.abs(np.log2(est[:-1] / est[1:]) - 1.0) < 0.05), est


def test_fracture_flow_indicator_vanishes_for_a_linear_potential():
    """A linear potential along one through-going fracture with Dirichlet data at its ends: TPFA
    is exact, the reconstruction reproduces it, the indicator is round-off."""
    from lattice import lattice_mesh
    from refstate_dfm.discretization import fracture_flow as ff
    from refstate_dfm.grids.mdgrid import build_mdgrid
    from refstate_dfm.indicators import fracture_flow_indicator

    mdg = build_mdgrid(lattice_mesh([(0, 4, 8, 4)], 8), (0.0, 0.0, 1.0, 1.0))
    fr = mdg.fracture
    geom = ff.fracture_flow_geometry(fr, fr.on_boundary)
    theta = 2.0 - 3.0 * fr.cell_centers[:, 0]
    pd = 2.0 - 3.0 * fr.nodes[geom.dirichlet_nodes, 0]
    flux = ff.face_fluxes(geom, 0.5, theta, boundary_pressure=pd)
    eta = fracture_flow_indicator(fr, geom, flux, theta, 0.5, dirichlet_potential=pd[geom.dirichlet_index])
    assert eta.max() < 1e-13 and np.abs(flux).max() > 1.0


@pytest.mark.parametrize("segments, linear", [("[[0.0, 1.0, 10.0, 1.0]]", True), ("[[2.0, 0.7, 8.0, 1.3]]", False)])
def test_fracture_flow_indicator_of_a_model_state(tmp_path, segments, linear):
    """The model's fracture-flow indicator (potentials, Dirichlet data and fluxes from the flow
    effect): one through-going fracture between two pressures in an impermeable matrix carries a
    linear potential, which TPFA and the reconstruction reproduce (round-off); an immersed
    fracture in a permeable matrix exchanges fluid along its length and has tips, so its potential
    is curved: a positive estimate that halving h lowers (measured 0.0528 -> 0.0295, order 0.84;
    the bound asks for order > 0.5, what a tip singularity leaves of first order)."""
    from refstate_dfm.model import build
    from refstate_dfm.scene import load_scene
    from scenes import channel

    est = []
    for h in ((0.5, 0.25) if not linear else (0.5,)):
        p = tmp_path / f"channel_{h}.toml"
        text = channel(segments).replace("h_fracture = 0.5", f"h_fracture = {h}")
        if not linear:
            text = text.replace("[rock]\npermeability = 1e-24", "[rock]\npermeability = 1e-14").replace(
                "normal_permeability = 1e-24", "normal_permeability = 1e-10")
        p.write_text(text)
        model = build(load_scene(p))
        init = model.initialize()
        assert init.converged
        ind = error_indicators(model, init.reference)
        assert ind["fracture_flow"].shape == (model.mdg.fracture.num_cells,)
        assert np.all(np.isfinite(ind["fracture_flow"]))
        est.append(float(np.sqrt(np.sum(ind["fracture_flow"] ** 2))))
    if linear:
        assert est[0] < 1e-10, est
    else:
        print("fracture-flow estimates at h = 0.5, 0.25:", est)
        assert est[0] > 1e-3 and est[1] < 0.7 * est[0], est


def test_run_summary_has_the_indicators_of_the_final_state(tmp_path, capsys):
    """``refstate-dfm run``: X0 of the basin is at hydrostatic rest (flow indicators at
    round-off); after a day of injection into a fracture the summary's ``run.error_indicators``
    show the flow error the injection made, in the matrix and in the fractures, and the VTU
    fields stay those of X0."""
    import json

    from refstate_dfm import cli
    from scenes import basin

    p = tmp_path / "basin.toml"
    p.write_text(basin("[simulation]\nend_time = 86400.0\ntime_step = 86400.0\n"
                       "[simulation.injection]\npoint = [50.0, -3050.0]\nrate = 1.0e-3\nlength = 8.0\n"))
    assert cli.main(["run", str(p), "--json"]) == 0
    s = json.loads(capsys.readouterr().out)
    x0, after = s["error_indicators"], s["run"]["error_indicators"]
    assert {"flow", "fracture_flow", "fracture_interface_flow", "mechanics", "fracture_mechanics"} <= set(after)
    assert x0["fracture_flow"]["estimate"] < 1e-8 and x0["flow"]["estimate"] < 1e-8
    assert x0["fracture_interface_flow"]["estimate"] < 1e-8
    assert after["fracture_flow"]["estimate"] > 1e-3 and after["flow"]["estimate"] > 1e-3
    assert after["fracture_interface_flow"]["estimate"] > 1e-4
    assert after["fracture_flow"]["cells"] == s["mesh"]["fracture_cells"]


def test_coupled_flow_estimator_is_the_energy_error_on_the_manufactured_case():
    """VERIFICATION 2b (matrix, fracture and interface flow; Varela et al. 2022): the matrix and
    fracture diffusive-flux indicators and the interface-law indicator together satisfy the
    hypercircle identity of the coupled problem: sum eta^2 is the energy error of the
    reconstruction (s_h, s_f; sigma_h, sigma_f, lambda_h) against the exact solution, interface
    terms (||lambda - lambda_h||^2 + ||(tr p - p_f) - (tr s_h - s_f)||^2) included. The
    effectivity differs from 1 only by the source oscillation (f - Pi0 f) and the P1 interpolation
    of the Dirichlet data, O(h) relative: measured 0.9921, 0.9945, 0.9969, 0.9985 at h = 1/8 ...
    1/64 with the wall nodes from the interface law (``wall_potential_nodes``; 0.9908, 0.9943, ...
    with the matrix-only Oswald average: the identity holds for either). The interface part alone
    tracks its error: 8.36e-4 / 8.50e-4, 3.504e-4 / 3.514e-4, 1.612e-4 / 1.613e-4."""
    from coupled_estimator import coupled_estimate
    from refstate_dfm.geometry.cleanup import clean_network
    from refstate_dfm.geometry.mesher import mesh_network
    from refstate_dfm.grids.mdgrid import build_mdgrid
    from test_fracture_flow import UNIT, refine

    net, _ = clean_network(np.array([[0.5, 0.25, 0.5, 0.75]]), UNIT, 1e-6)
    mesh = mesh_network(net, UNIT, 1 / 8, 1 / 8)
    eff, itf = [], []
    for level in range(3):
        for walls in (True, False) if level == 0 else (True,):
            d = coupled_estimate(build_mdgrid(mesh, UNIT), walls=walls)
            eta = d["eta_matrix"] + d["eta_fracture"] + d["eta_interface"]
            err = d["err_matrix"] + d["err_fracture"] + d["err_interface"]
            if walls:
                eff.append(np.sqrt(eta / err))
                itf.append(np.sqrt(d["eta_interface"] / d["err_interface"]))
            else:  # the identity does not depend on the (conforming) reconstruction
                assert abs(1.0 - np.sqrt(eta / err)) < 0.015
        mesh = refine(mesh)
    print("coupled effectivity:", np.round(eff, 4), "interface part:", np.round(itf, 4))
    dev = np.abs(1.0 - np.array(eff))
    assert dev[0] < 0.015 and np.all(dev[1:] < 0.75 * dev[:-1])  # -> 1 at O(h)
    assert np.all(np.abs(1.0 - np.array(itf)) < 0.05)


def test_interface_indicator_on_a_well_coupled_fracture(tmp_path):
    """A conductive fracture in a tight matrix (interface coefficient 2 kappa_perp / a far above
    K / h): with the matrix wall nodes from the interface law the interface block is small beside
    the flow blocks (measured 6.9e-4 against 0.28 and 0.097); with the matrix-only reconstruction
    it was 8.9 (relative to the coupled flux norm), the O(h) mismatch of two independent P1
    potentials times c^{1/2}, not an error of the solution."""
    from refstate_dfm.model import build
    from refstate_dfm.scene import load_scene
    from test_adapt import FLOW_SCENE

    p = tmp_path / "flow.toml"
    p.write_text(FLOW_SCENE.replace("h_fracture = 0.5", "h_fracture = 1.0").replace("h_far = 2.0", "h_far = 4.0"))
    model = build(load_scene(p))
    init = model.initialize()
    s = indicator_summary(error_indicators(model, init.reference))
    assert s["fracture_interface_flow"]["cells"] == model.mdg.fracture.num_cells
    assert 0 < s["fracture_interface_flow"]["estimate"] < 0.01 * s["flow"]["estimate"]
