"""VERIFICATION 3b patch tests (exact to solver tolerance) and FD checks of the full residual."""
from __future__ import annotations

import numpy as np
import pytest

from lattice import lattice_mesh
from refstate_dfm.ad import assert_system_jacobian
from refstate_dfm.discretization.stiffness import isotropic_stiffness
from refstate_dfm.equations.contact_mechanics import ContactMechanics, ContactParameters, default_contact_constant
from refstate_dfm.equations.mechanics import build_mechanics_operators, mechanics_bc, traction_load
from refstate_dfm.geometry.cleanup import clean_network
from refstate_dfm.geometry.mesher import mesh_network
from refstate_dfm.grids.mdgrid import build_mdgrid
from refstate_dfm.solvers.newton import NewtonOptions

MU, LAM = 1.0e9, 1.5e9
E = MU * (3 * LAM + 2 * MU) / (LAM + MU)
T_CHAR = 1.0e6
TIGHT = NewtonOptions(residual_tol=1e-12, increment_tol=1e-12, linear_solver="scipy")


def model_for(mdg, sides, length, **params):
    ops = build_mechanics_operators(mdg, isotropic_stiffness(MU, LAM, mdg.matrix.num_cells), mechanics_bc(mdg, sides))
    p = dict(t_char=T_CHAR, c=default_contact_constant(E, length, T_CHAR))
    p.update(params)
    return ContactMechanics(ops, ContactParameters(**p))


def gmsh_mdg(segments, box, h=0.5, h_far=1.5):
    net, _ = clean_network(np.asarray(segments, dtype=float), box, 1e-3)
    return build_mdgrid(mesh_network(net, box, h, h_far, quiet=True), box)


def solve(model, bc_values, **kw):
    res = model.solve_step(model.zeros(), model.zeros(), bc_values, options=TIGHT, **kw)
    assert res.converged
    x = model.split(res.x)
    jump = (model.ops.jump @ x["u_m"]).reshape(-1, 2)
    lam = x.get("lambda", np.zeros(2 * model.ops.mdg.fracture.num_cells)).reshape(-1, 2) * T_CHAR
    return res, x, jump, lam


@pytest.mark.parametrize("angle", [0.0, 17.0, 45.0, 70.0])
def test_closed_under_compression_at_any_angle(angle: float) -> None:
    """3b.1 / 3b.5: uniform stress by boundary tractions, rigid modes removed, high friction."""
    box = (0.0, 0.0, 10.0, 10.0)
    c, s = np.cos(np.radians(angle)), np.sin(np.radians(angle))
    half = 4.0
    seg = [[5 - half * c, 5 - half * s, 5 + half * c, 5 + half * s]]
    mdg = gmsh_mdg(seg, box)
    model = model_for(mdg, {k: "traction" for k in ("left", "right", "bottom", "top")}, 10.0, friction=10.0)
    sigma = (-2.0e6, -1.0e6, 0.3e6)
    outer = np.flatnonzero((mdg.face_side >= 0) & (mdg.face_side < 4))
    res, x, jump, lam = solve(model, traction_load(mdg, sigma, outer).ravel())
    assert model.unknowns.size("rigid") == 3
    S = np.array([[sigma[0], sigma[2]], [sigma[2], sigma[1]]])
    tr = np.einsum("ij,fj->fi", S, mdg.fracture.normals)
    expected = np.column_stack([np.einsum("fi,fi->f", tr, mdg.fracture.tangents),
                                np.einsum("fi,fi->f", tr, mdg.fracture.normals)])
    np.testing.assert_allclose(lam, expected, rtol=0, atol=1e-8 * T_CHAR)
    assert np.abs(jump).max() < 1e-12
    assert np.abs(x["rigid"]).max() < 1e-9  # balanced load: the multipliers stay zero
    assert res.iterations <= 2


@pytest.mark.parametrize("top", [(0.0, 1e-3), (4e-4, 1e-3)])
def test_opening_by_pull(top) -> None:
    """3b.2: bottom fixed, top displaced upwards (and sideways), lateral rollers or traction-free."""
    mdg = build_mdgrid(lattice_mesh([(0, 4, 8, 4)], n=8), (0.0, 0.0, 1.0, 1.0))
    lateral = "rollers" if top[0] == 0.0 else "traction"
    model = model_for(mdg, {"left": lateral, "right": lateral, "bottom": "fixed", "top": "fixed"}, 1.0)
    vals = np.zeros((mdg.matrix.num_faces, 2))
    vals[mdg.side_faces("top")] = top
    _, x, jump, lam = solve(model, vals.ravel())
    np.testing.assert_allclose(jump, np.tile(top, (len(jump), 1)), atol=1e-15)
    assert np.abs(lam).max() < 1e-8 * T_CHAR
    u = x["u"].reshape(-1, 2)
    lower = mdg.matrix.cell_centers[:, 1] < 0.5
    assert np.abs(u[lower]).max() < 1e-15
    np.testing.assert_allclose(u[~lower], np.tile(top, (int((~lower).sum()), 1)), atol=1e-15)


def test_opening_by_fluid_pressure() -> None:
    """3b.3 without matrix pressure: [u]_n = p H / (lambda + 2 mu)."""
    box = (0.0, 0.0, 1.0, 1.0)
    mdg = build_mdgrid(lattice_mesh([(0, 4, 8, 4)], n=8), box)
    model = model_for(mdg, {"left": "rollers", "right": "rollers", "bottom": "fixed", "top": "fixed"}, 1.0)
    p = 3.0e6
    _, x, jump, lam = solve(model, np.zeros(2 * mdg.matrix.num_faces), p_f=np.full(mdg.fracture.num_cells, p))
    np.testing.assert_allclose(jump[:, 1], p * 1.0 / (LAM + 2 * MU), rtol=1e-12)
    assert np.abs(jump[:, 0]).max() < 1e-15 and np.abs(lam).max() < 1e-8 * T_CHAR


def test_frictionless_under_shear_with_dirichlet_anchoring() -> None:
    """3b.4: mu = 0, bottom fixed, top pushed down and sideways: t_t = 0, the upper block slides."""
    box = (0.0, 0.0, 1.0, 1.0)
    mdg = build_mdgrid(lattice_mesh([(0, 4, 8, 4)], n=8), box)
    for friction_on, mu in ((True, 0.0), (False, 0.6)):
        model = model_for(mdg, {"left": "traction", "right": "traction", "bottom": "fixed", "top": "fixed"}, 1.0,
                          friction=mu, friction_on=friction_on)
        vals = np.zeros((mdg.matrix.num_faces, 2))
        vals[mdg.side_faces("top")] = (5e-4, -1e-4)
        _, x, jump, lam = solve(model, vals.ravel())
        assert np.abs(lam[:, 0]).max() < 1e-8 * T_CHAR
        assert np.all(lam[:, 1] < 0)  # closed
        # the upper block slides by about the imposed 0.5 mm (the clamped ends' Poisson
        # constraint makes it non-uniform by ~0.3 %); closed: no normal jump
        assert np.all(np.abs(jump[:, 0] - 5e-4) < 1e-2 * 5e-4)
        np.testing.assert_allclose(jump[:, 1], 0.0, atol=1e-15)


def test_no_contact_fracture_is_traction_free() -> None:
    """contact = False: no lambda unknowns, the walls are traction free (open fracture)."""
    box = (0.0, 0.0, 10.0, 10.0)
    mdg = gmsh_mdg([[3.0, 5.0, 7.0, 5.0]], box)
    model = model_for(mdg, {"left": "rollers", "right": "rollers", "bottom": "fixed", "top": "fixed"}, 10.0,
                      contact=False)
    assert "lambda" not in model.unknowns.names
    vals = np.zeros((mdg.matrix.num_faces, 2))
    vals[mdg.side_faces("top")] = (0.0, 1e-3)
    _, x, jump, _ = solve(model, vals.ravel())
    assert np.all(jump[:, 1] > 0)  # a pulled slit opens
    t = model.ops.wall_traction @ (model.ops.disc.stress @ x["u"] + model.ops.disc.bound_stress
                                   @ (model.ops.mortar_to_faces @ x["u_m"] + vals.ravel()))
    assert np.abs(t).max() < 1e-6 * T_CHAR * 1e-3


def _small_model(**params):
    box = (0.0, 0.0, 1.0, 1.0)
    mdg = build_mdgrid(lattice_mesh([(1, 1, 3, 3), (3, 1, 3, 2)], n=4), box)
    return mdg, model_for(mdg, {"left": "traction", "right": "traction", "bottom": "fixed", "top": "fixed"},
                          1.0, **params)


@pytest.mark.parametrize("regime", ["open", "stick", "slip"])
@pytest.mark.parametrize("form", ["complementarity", "return_map"])
def test_full_jacobian_matches_finite_differences(regime: str, form: str) -> None:
    mdg, model = _small_model(friction=0.5, dilation=True, dilation_angle=0.1, tangential_form=form)
    rng = np.random.default_rng(1)
    n = model.unknowns
    parts = {k: rng.normal(scale=1e-4, size=s) for k, s in zip(n.names, n.sizes)}
    nf = mdg.fracture.num_cells
    lam = np.zeros((nf, 2))
    if regime == "open":
        lam[:, 1] = 0.5  # tension: open branch
        lam[:, 0] = rng.normal(scale=0.1, size=nf)
    elif regime == "stick":
        lam[:, 1] = -2.0
        lam[:, 0] = 0.1 * rng.uniform(-1, 1, nf)  # |tau| <= 0.1 + c |slip| ~ 0.4 < b = 1
    else:
        lam[:, 1] = -1.0
        lam[:, 0] = 2.0 * np.sign(rng.normal(size=nf))
    parts["lambda"] = lam.ravel()
    x = n.join(parts)
    x_prev = np.zeros_like(x)
    bc = rng.normal(scale=1e-4, size=2 * mdg.matrix.num_faces)
    states = model.states(x, x_prev, np.zeros_like(x))
    expected = {"open": 0, "stick": 1, "slip": 2}[regime]
    assert np.count_nonzero(states == expected) >= nf // 2

    r, jac = model.assemble(x, x_prev, np.zeros_like(x), bc)
    assert_system_jacobian(lambda y: model.assemble(y, x_prev, np.zeros_like(y), bc), x, rtol=1e-6, atol=1e-8)
