"""Model level: effects and dofs, VERIFICATION 3b.3 with Biot, hydrostatic equilibrium with
fractures after the improved first guess, fields and VTU export (``refstate_dfm.model``).

Every test builds small gmsh scenes (a few hundred cells) from inline TOML, so the file runs in
well under a minute. Measured numbers are printed (run with ``-s``) and recorded in
``docs/model.md``.
"""
from __future__ import annotations

from dataclasses import replace

import meshio
import numpy as np
import pytest

import refstate_dfm.discretization.mpfa as mpfa_module
import refstate_dfm.discretization.tpfa as tpfa_module
import refstate_dfm.equations.flow as flow_module
import refstate_dfm.equations.mechanics as mechanics_module
import refstate_dfm.equations.poromechanics as poromechanics_module
from refstate_dfm.equations.flow import fracture_darcy_flux, fracture_transmissivity
from refstate_dfm.equations.loads import bulk_density
from refstate_dfm.grids.mdgrid import FRACTURE_WALL
from refstate_dfm.model import build
from refstate_dfm.scene import SceneError, load_scene_text

DT = 31557600.0  # one year, the default pseudo time step


# ---------------------------------------------------------------------------- scene text
def _value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return f'"{v}"'
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{k} = {_value(x)}" for k, x in v.items()) + " }"
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_value(x) for x in v) + "]"
    return repr(float(v)) if isinstance(v, float) else str(v)


def scene_text(tables: dict) -> str:
    """TOML text from ``{"table": {...}, "boundary.left": {...}}`` (inline tables as dicts)."""
    out = []
    for name, body in tables.items():
        out.append(f"[{name}]")
        out += [f"{k} = {_value(v)}" for k, v in body.items()]
    return "\n".join(out) + "\n"


BOX = [0.0, -3100.0, 100.0, -3000.0]
# a T (stem ending on a horizontal fracture), an X, and a fracture that reaches the left side;
# no closed loop, so no matrix block is cut out
NETWORK = [[15.0, -3030.0, 55.0, -3030.0], [35.0, -3030.0, 35.0, -3008.0],
           [60.0, -3090.0, 90.0, -3060.0], [60.0, -3060.0, 90.0, -3090.0],
           [0.0, -3050.0, 30.0, -3066.0]]


def paper_scene(effects: dict | None = None, segments=NETWORK, mesh=(6.0, 20.0), extra: dict | None = None):
    t = {"domain": {"box": BOX}, "mesh": {"h_fracture": mesh[0], "h_far": mesh[1]},
         "loads": {"hydrostatic_datum": -3000.0}}
    if segments:
        t["fractures"] = {"segments": segments}
    if effects:
        t["effects"] = effects
    for k, v in (extra or {}).items():
        t.setdefault(k, {}).update(v)
    return load_scene_text(scene_text(t))


# ---------------------------------------------------------------------------- 1. effects and dofs
CASES = {
    "no_fracture": (dict(), [], {"u", "p", "rigid"}),
    "mechanics_only": (dict(flow=False), NETWORK, {"u", "u_m", "lambda", "rigid"}),
    "flow_only": (dict(mechanics=False), NETWORK, {"p", "p_f", "v_m"}),
    "full": (dict(), NETWORK, {"u", "u_m", "lambda", "p", "p_f", "v_m", "rigid"}),
}


@pytest.fixture(scope="module")
def models() -> dict:
    return {k: build(paper_scene(e, segs)) for k, (e, segs, _) in CASES.items()}


@pytest.mark.parametrize("case", list(CASES))
def test_dofs_are_exactly_the_variables_of_the_effects(models, case: str) -> None:
    m = models[case]
    expected = CASES[case][2]
    d = m.dofs()
    print(f"\n{case}: effects {m.effects}\n  dofs {d}\n  operators {sorted(m.operators)}")
    assert set(d) - {"total"} == expected
    assert set(m.unknowns.names) == expected
    eqs = {"u": {"momentum"}, "u_m": {"force_balance"}, "lambda": {"contact_normal", "contact_tangential"},
           "p": {"matrix_mass"}, "p_f": {"fracture_mass"}, "v_m": {"interface_flux"}, "rigid": {"rigid"}}
    assert set(m.equations.names) == set().union(*(eqs[k] for k in expected))
    assert d["total"] == m.unknowns.total == m.equations.total
    nc, nfc, nm = m.mdg.matrix.num_cells, m.mdg.fracture.num_cells, m.mdg.interface.num_cells
    sizes = {"u": 2 * nc, "p": nc, "u_m": 2 * nm, "lambda": 2 * nfc, "p_f": nfc, "v_m": nm, "rigid": 3}
    assert all(d[k] == sizes[k] for k in expected)
    if case != "no_fracture":
        assert nm == 2 * nfc and nfc > 0
    # operators: only what the effects use
    ops = set(m.operators)
    assert ("flow" in ops) == ("p" in expected)
    assert ("mechanics" in ops) == ("u" in expected)
    assert ("biot" in ops) == ({"u", "p"} <= expected)


def test_rigid_multipliers_only_when_traction_leaves_modes_free() -> None:
    m = build(paper_scene({}, [], extra={"boundary.bottom": {"mechanics": "fixed"}}))
    assert set(m.dofs()) - {"total"} == {"u", "p"}
    m = build(paper_scene({}, [], extra={"boundary.bottom": {"mechanics": "rollers"}}))
    assert m.dofs()["rigid"] == 1  # rollers at the bottom fix y-translation and rotation only


def _raise(*args, **kwargs):
    raise AssertionError("a flow discretization was computed")


def _raise_mech(*args, **kwargs):
    raise AssertionError("a mechanics discretization was computed")


def test_mechanics_only_scene_never_computes_a_flow_operator(monkeypatch) -> None:
    for target in (mpfa_module, flow_module):
        monkeypatch.setattr(target, "mpfa", _raise)
    for target in (tpfa_module, flow_module):
        monkeypatch.setattr(target, "tpfa", _raise)
    m = build(paper_scene(dict(flow=False)))
    assert "flow" not in m.operators and "biot" not in m.operators
    res = m.solve_step(m.zero_reference(), DT)
    assert res.converged
    f = m.fields(m.zero_reference(), res.x)
    assert not {"pressure", "fracture_pressure", "porosity"} & set(f)
    assert {"displacement", "stress", "jump", "traction", "contact_state"} <= set(f)
    # control: the patched functions are the ones a flow scene calls
    with pytest.raises(AssertionError, match="flow discretization"):
        build(paper_scene(dict(mechanics=False)))


def test_flow_only_scene_never_computes_a_mechanics_operator(monkeypatch) -> None:
    monkeypatch.setattr(mechanics_module, "mpsa", _raise_mech)  # where the effects discretize
    monkeypatch.setattr(poromechanics_module, "biot", _raise_mech)
    m = build(paper_scene(dict(mechanics=False)))
    assert set(m.operators) == {"flow"}
    ref = m.zero_reference().updated(m.hydrostatic_state())
    res = m.solve_step(ref, DT)
    assert res.converged
    f = m.fields(ref, res.x)
    assert not {"displacement", "stress", "traction", "jump", "contact_state"} & set(f)
    assert {"pressure", "fracture_pressure", "aperture_hydr"} <= set(f)
    with pytest.raises(AssertionError, match="mechanics discretization"):
        build(paper_scene(dict(flow=False)))


@pytest.mark.parametrize("effects, segments, words", [
    (dict(contact=False, friction=True), NETWORK, "friction without contact"),
    (dict(friction=False, dilation=True), NETWORK, "dilation without friction"),
    (dict(contact=True), [], "needs fractures"),
    (dict(mechanics=False, contact=True), NETWORK, "contact = true needs effects.mechanics"),
    (dict(flow=False, fluid_compressibility=True), NETWORK, "fluid_compressibility = true needs effects.flow"),
])
def test_impossible_combinations_are_rejected_by_name(effects, segments, words) -> None:
    with pytest.raises(SceneError, match=words) as err:
        paper_scene(effects, segments)
    assert err.value.key == "effects"
    print(f"\nrejected: {err.value}")


def test_contact_without_fracture_cells_is_rejected_at_build() -> None:
    """The scene has segments, but none survives inside the box: build names the effect."""
    sc = paper_scene(dict(contact=True), segments=[[200.0, -3050.0, 300.0, -3050.0]])
    with pytest.raises(SceneError, match="contact") as err:
        build(sc)
    print(f"\nrejected at build: {err.value}")


# ---------------------------------------------------------------------------- 2. VERIFICATION 3b.3 with Biot
MU, LAM = 16.8e9, 19.73e9
UNIT = [0.0, 0.0, 1.0, 1.0]


PRESSURIZED = {
    "domain": {"box": UNIT},
    "fractures": {"segments": [[0.0, 0.5, 1.0, 0.5]]},  # through the whole width
    "mesh": {"h_fracture": 0.1, "h_far": 0.2},
    "effects": {"gravity": False},
    "rock": {"shear_modulus": MU, "lame_lambda": LAM, "biot_alpha": 1.0},
    "loads": {"lithostatic": False, "hydrostatic": False, "stress": [0.0, 0.0, 0.0]},
    "boundary": {"mechanics": "rollers", "flow": "no_flow"},
    "boundary.top": {"mechanics": "fixed"}, "boundary.bottom": {"mechanics": "fixed"},
    "solver": {"newton_tolerance": 1e-12}}


def pressurized_fracture_scene(alpha: float):
    t = dict(PRESSURIZED)
    t["rock"] = dict(t["rock"], biot_alpha=alpha)
    return load_scene_text(scene_text(t))


@pytest.mark.parametrize("alpha, matrix_pressure", [(1.0, True), (0.5, True), (0.0, True), (1.0, False)])
def test_opening_by_fluid_pressure_with_biot(alpha: float, matrix_pressure: bool) -> None:
    """[u]_n = (1 - alpha) p H / (lambda + 2 mu) with matrix pressure p (p H/(lambda + 2 mu) without)."""
    m = build(pressurized_fracture_scene(alpha))
    p, H = 3.0e6, 1.0
    nc, nfc = m.mdg.matrix.num_cells, m.mdg.fracture.num_cells
    ref = m.zero_reference().updated({"p": np.full(nc, p if matrix_pressure else 0.0), "p_f": np.full(nfc, p)})
    res = m.solve_step(ref, DT, params=replace(m.params, decouple_flow=True))
    assert res.converged
    f = m.fields(ref, res.x)
    expected = (1.0 - alpha if matrix_pressure else 1.0) * p * H / (LAM + 2 * MU)
    scale = p * H / (LAM + 2 * MU)
    err_n = np.abs(f["jump"][:, 1] - expected).max() / scale
    err_t = np.abs(f["jump"][:, 0]).max() / scale
    print(f"\n3b.3 alpha={alpha} matrix p={matrix_pressure}: {nc} cells, {nfc} fracture cells, "
          f"{res.iterations} Newton its; [u]_n expected {expected:.6e} m, max rel err {err_n:.1e}, "
          f"max |[u]_t|/scale {err_t:.1e}, max |t| {np.abs(f['traction']).max():.1e} Pa, "
          f"states {np.bincount(f['contact_state'], minlength=3)}")
    assert err_n < 1e-9 and err_t < 1e-9
    assert np.abs(f["traction"]).max() < 1e-6 * p  # open: no contact traction
    np.testing.assert_array_equal(f["pressure"], ref.values["p"])  # decoupled: p held at p0
    # uniaxial strain: sigma_yy = -p_f on the walls, everywhere
    np.testing.assert_allclose(f["stress"][:, 1], -p, rtol=0, atol=1e-8 * p)
    if expected > 0:
        assert np.all(f["contact_state"] == 0)
        np.testing.assert_allclose(f["aperture_mech"], expected, rtol=1e-9)


PULL = {"domain": {"box": UNIT}, "fractures": {"segments": [[0.0, 0.5, 1.0, 0.5]]},
        "mesh": {"h_fracture": 0.1, "h_far": 0.2}, "effects": {"gravity": False, "flow": False},
        "loads": {"lithostatic": False, "hydrostatic": False},
        "boundary": {"mechanics": "rollers"}, "boundary.bottom": {"mechanics": "fixed"},
        "boundary.top": {"mechanics": {"displacement": [0.0, 1e-4]}}}


def test_step_from_a_converged_state_with_open_and_closed_cells_needs_no_iteration() -> None:
    """DESIGN §4: from a converged X0, dX = 0 solves G and Newton needs 0 iterations, also with
    open cells (zero traction) next to closed ones: 3b.3 with a short vertical fracture in the
    compressed lower half."""
    t = dict(PRESSURIZED)
    t["fractures"] = {"segments": [[0.0, 0.5, 1.0, 0.5], [0.5, 0.1, 0.5, 0.3]]}
    t["rock"] = dict(t["rock"], biot_alpha=0.5)
    m = build(load_scene_text(scene_text(t)))
    nc = m.mdg.matrix.num_cells
    vertical = np.abs(m.mdg.fracture.tangents[:, 0]) < 0.5  # no fluid pressure there: it stays closed
    ref = m.zero_reference().updated({"p": np.full(nc, 3e6), "p_f": np.where(vertical, 0.0, 3e6)})
    dec = replace(m.params, decouple_flow=True)
    r1 = m.solve_step(ref, DT, params=dec)
    ref1 = ref.updated(m.unknowns.split(r1.x))
    states = np.bincount(m.contact_states(r1.x, 0 * r1.x, ref), minlength=3)
    r2 = m.solve_step(ref1, DT, params=dec)
    print(f"\nopen/stick/slip {states}; re-solve from the converged X0: {r2.iterations} its")
    assert states[0] > 0 and states[1] + states[2] > 0
    assert r2.iterations == 0


def test_step_from_a_converged_all_open_state_needs_no_iteration() -> None:
    """DESIGN §4 with every fracture cell open (3b.2: pulled apart): dX = 0 solves G, Newton
    must need 0 iterations, also with the default initial guess (every contact traction of
    this X0 is zero, but it is not the stress-free start), and Algorithm 1 stops."""
    m = build(load_scene_text(scene_text(PULL)))
    ref = m.zero_reference()
    r1 = m.solve_step(ref, DT)
    ref1 = ref.updated(m.unknowns.split(r1.x))
    r0 = m.solve_step(ref1, DT, dx_guess=np.zeros(m.unknowns.total))
    r2 = m.solve_step(ref1, DT)
    print(f"\nopen cells {np.count_nonzero(m.contact_states(r1.x, 0 * r1.x, ref) == 0)} of "
          f"{m.mdg.fracture.num_cells}; max|lambda0| {np.abs(ref1.values['lambda']).max():.1e}; re-solve from "
          f"dX = 0: {r0.iterations} its; with the default guess: {r2.iterations} its (initial residual "
          f"{r2.initial_residual_norm:.1e})")
    assert r0.iterations == 0
    assert r2.iterations == 0
    init = m.initialize(max_iterations=5)
    print(f"  initializer: converged {init.converged} after {len(init.history)} iterations, Newton "
          f"{[h.newton_iterations for h in init.history]}")
    assert init.converged and len(init.history) <= 3  # the stopping rule needs two unchanged iterations


# ---------------------------------------------------------------------------- 3. hydrostatic equilibrium
@pytest.fixture(scope="module", params=["mpfa", "tpfa"])
def hydrostatic_run(request) -> dict:
    sc = paper_scene({}, extra={"solver": {"discretization": request.param}})
    m = build(sc)
    ref = m.zero_reference().updated(m.hydrostatic_state())
    r1 = m.solve_step(ref, DT, params=replace(m.params, decouple_flow=True))
    assert r1.converged
    ref1 = ref.updated(m.unknowns.split(r1.x))
    r2 = m.solve_step(ref1, DT)
    assert r2.converged
    return dict(method=request.param, model=m, ref=ref, ref1=ref1, first=r1, coupled=r2)


def test_hydrostatic_equilibrium_with_fractures(hydrostatic_run) -> None:
    """After the first-guess step the coupled step needs 0-1 Newton iterations and the discrete
    Darcy fluxes (matrix faces, interface, fracture faces) vanish to round-off."""
    h = hydrostatic_run
    m, ref1, r1, r2 = h["model"], h["ref1"], h["first"], h["coupled"]
    sc, g, fr = m.scene, m.mdg.matrix, m.mdg.fracture
    assert {"gravity", "fluid_compressibility", "contact", "friction", "dilation"} <= set(m.effects)
    summary = m.mdg.summary()
    assert summary["intersections"] == 2 and summary["fracture_boundary_ends"] == 1 and summary["blocks"] == 1
    rho_g = sc.fluid.density * sc.loads.gravity
    q = m.darcy_flux(ref1, r2.x)
    q_scale = rho_g * sc.rock.permeability * g.face_areas  # flux of one hydrostatic gradient
    rel_q = np.abs(q / q_scale).max()
    # the same operator on a zero pressure reproduces the scale (a sanity check of q_scale)
    zero = m.zero_reference()
    q0 = m.darcy_flux(zero, np.zeros(m.unknowns.total))
    vert = np.abs(g.face_normals[:, 1]) / g.face_areas > 0.999
    interior = g.face_cells[:, 1] >= 0
    ratio0 = np.median(np.abs(q0[vert & interior]) / q_scale[vert & interior])
    X = m.state_values(ref1, r2.x)
    itf = m.mdg.interface
    a = m.fields(ref1, r2.x)["aperture_hydr"]
    vm_scale = (itf.cell_volumes * sc.fracture.normal_permeability * 2.0 / a[itf.fracture_cell] * rho_g
                * sc.mesh.h_fracture)
    rel_vm = np.abs(X["v_m"] / vm_scale).max()
    qf = fracture_darcy_flux(m.operators["flow"], m.fluid, X["p_f"], fracture_transmissivity(a),
                             fracture_bc_values=m.fracture_bc)
    rel_qf = np.abs(np.asarray(qf) / (rho_g * fracture_transmissivity(a).max())).max()
    r, _ = m.assemble(r2.x, np.zeros_like(r2.x), ref1, DT)
    rows = {k: np.abs(r[m.equations.slice(k)]).max() for k in ("matrix_mass", "fracture_mass")}
    mass_scale = {"matrix_mass": sc.fluid.density / sc.fluid.viscosity * np.abs(q_scale).max(),
                  "fracture_mass": sc.fluid.density / sc.fluid.viscosity * rho_g * fracture_transmissivity(a).max()}
    # the contact state is classified by the slip increment over the step: the cells that slipped
    # during the first-guess step (loading from the stress-free state) sit on the Coulomb cone
    s1 = m.contact_states(r1.x, np.zeros_like(r1.x), h["ref"])
    lam = X["lambda"].reshape(-1, 2)
    cone = np.abs(lam[:, 0]) - sc.fracture.friction * np.abs(lam[:, 1])
    s2 = m.contact_states(r2.x, np.zeros_like(r2.x), ref1)
    rigid = ref1.values["rigid"]
    outer = (m.mdg.face_side >= 0) & (m.mdg.face_side < FRACTURE_WALL)
    load = np.abs(m.mech_loads.values.reshape(-1, 2)[outer]).sum()
    L = max(BOX[2] - BOX[0], BOX[3] - BOX[1])
    rigid_force = np.abs(rigid) * sc.solver.characteristic_traction / L  # net force of each mode (N/m)
    # torque of the multiplier forces C^T mu t_char against the torque scale of the boundary loads
    ops = m.operators["mechanics"]
    f_mult = (ops.rigid.T @ rigid * sc.solver.characteristic_traction).reshape(-1, 2)
    xc = (g.cell_volumes[:, None] * g.cell_centers).sum(0) / g.cell_volumes.sum()
    r_c = g.cell_centers - xc
    torque = np.sum(r_c[:, 0] * f_mult[:, 1] - r_c[:, 1] * f_mult[:, 0])
    net = np.abs(f_mult.sum(axis=0)) / load
    B = m.mech_loads.values.reshape(-1, 2)
    r_f = g.face_centers - xc
    torque_scale = np.sum(np.abs(r_f[outer, 0] * B[outer, 1] - r_f[outer, 1] * B[outer, 0]))
    print(f"\nhydrostatic [{h['method']}]: {g.num_cells} cells, {fr.num_cells} fracture cells, "
          f"dofs {m.unknowns.total}; first guess {r1.iterations} its (states o/st/sl "
          f"{r1.history[-1].state_counts}), coupled {r2.iterations} its (initial residual "
          f"{r2.initial_residual_norm:.1e})\n  max|q|/(rho g K |f|) = {rel_q:.1e} "
          f"(zero-pressure control: median {ratio0:.3f}), max|v_m|/scale {rel_vm:.1e}, "
          f"max|q_f|/(rho g a^3/12) {rel_qf:.1e}, mass residual / flux scale "
          f"{ {k: float(v / mass_scale[k]) for k, v in rows.items()} }\n"
          f"  rigid multipliers {rigid} -> translation force / total load {rigid_force[:2] / load}, "
          f"net multiplier force / load {net}, multiplier torque / load torque scale {torque / torque_scale:.1e}\n"
          f"  first-guess states {np.bincount(s1, minlength=3)}, coupled {np.bincount(s2, minlength=3)}; "
          f"max (|t_t| - mu|t_n|)/|t_n| on slipping cells {np.max(cone[s1 == 2] / np.abs(lam[s1 == 2, 1])):.1e}")
    assert r2.iterations <= 1
    assert 0.5 < ratio0 < 1.5
    assert rel_q < 1e-10 and rel_vm < 1e-10 and rel_qf < 1e-10
    assert all(v / mass_scale[k] < 1e-10 for k, v in rows.items())
    assert np.all(lam[:, 1] < 0) and np.all(s2 != 0)  # all closed
    assert np.all(np.abs(cone[s1 == 2]) < 1e-9 * np.abs(lam[s1 == 2, 1]))
    assert np.all(cone <= 1e-9 * np.abs(lam[:, 1]))
    # balanced loads (weight of rho_b against the lithostatic tractions): translations stay at zero
    assert np.all(rigid_force[:2] / load < 1e-12) and np.all(net < 1e-12)
    assert abs(torque) / torque_scale < 1e-3  # the rotation multiplier: a small discrete torque


def test_hydrostatic_first_guess_pressure_is_the_scene_hydrostat(hydrostatic_run) -> None:
    """p0 = rho_f g (datum - y) for the compressible law; the first-guess step keeps it."""
    m, ref1 = hydrostatic_run["model"], hydrostatic_run["ref1"]
    sc = m.scene
    y = m.mdg.matrix.cell_centers[:, 1]
    c = sc.fluid.compressibility
    rho0, g = sc.fluid.density, sc.loads.gravity
    # exact solution of dp/dy = -rho0 exp(c p) g with p(datum) = 0
    exact = -np.log1p(-c * rho0 * g * (-3000.0 - y)) / c
    np.testing.assert_allclose(ref1.values["p"], exact, rtol=1e-13)
    assert np.all(exact > rho0 * g * (-3000.0 - y))  # denser with depth than the incompressible hydrostat
    assert bulk_density(sc) == pytest.approx(sc.rock.porosity * rho0 + (1 - sc.rock.porosity) * sc.rock.density)


def _in_situ(m):
    ref = m.zero_reference().updated(m.hydrostatic_state())
    r1 = m.solve_step(ref, DT, params=replace(m.params, decouple_flow=True))
    ref1 = ref.updated(m.unknowns.split(r1.x))
    r2 = m.solve_step(ref1, DT)
    f = m.fields(ref1)
    syy = bulk_density(m.scene) * m.scene.loads.gravity * f["cell_centers"][:, 1]
    exact = np.column_stack([0.25 * syy, syy, np.zeros_like(syy)])
    err = np.abs(f["stress"] - exact).max(axis=0) / np.abs(syy).max()
    q = m.darcy_flux(ref1, r2.x)
    q_scale = m.scene.fluid.density * m.scene.loads.gravity * m.scene.rock.permeability * m.mdg.matrix.face_areas
    return r1, r2, ref1, err, np.abs(q / q_scale).max()


def test_in_situ_state_without_fractures(models) -> None:
    """No fractures, full loads: after the first-guess step the cell stress is the lithostatic
    total stress (bulk density, k0 = 0.25, Pa) up to the discretization error of MPSA for the
    quadratic displacement (it decreases under refinement), the rigid multipliers vanish (no
    fractures: no torque imbalance) and the coupled step needs no iteration."""
    m = models["no_fracture"]
    fine = build(paper_scene({}, [], mesh=(10.0, 10.0)))
    for model in (m, fine):
        r1, r2, ref1, err, rel_q = _in_situ(model)
        print(f"\nno fractures: {model.mdg.matrix.num_cells} cells; first guess {r1.iterations} its, coupled "
              f"{r2.iterations}; max stress error (xx, yy, xy) / max|syy| {err}; rigid {ref1.values['rigid']}; "
              f"max|q|/(rho g K |f|) {rel_q:.1e}")
        assert r2.iterations <= 1
        assert np.all(err < 3e-3)
        assert np.abs(ref1.values["rigid"]).max() < 1e-8
        assert rel_q < 1e-10
        if model is m:
            coarse = err.max()
    assert err.max() < 0.6 * coarse  # measured: first order in the max norm (h 20 -> 10 m: 1.1e-3 -> 5.5e-4)


# ---------------------------------------------------------------------------- 5. fields and export
SHAPES = {"displacement": 2, "stress": 3, "pressure": 0, "fracture_pressure": 0, "jump": 2, "traction": 2,
          "aperture_mech": 0, "aperture_hydr": 0, "contact_state": 0, "cell_centers": 2,
          "fracture_cell_centers": 2, "fracture_tangent": 2, "fracture_normal": 2}
ON_FRACTURE = {"fracture_pressure", "jump", "traction", "aperture_mech", "aperture_hydr", "contact_state",
               "fracture_cell_centers", "fracture_tangent", "fracture_normal"}


def test_fields_have_the_documented_keys_and_shapes(hydrostatic_run) -> None:
    m, ref1 = hydrostatic_run["model"], hydrostatic_run["ref1"]
    f = m.fields(ref1)
    nc, nfc = m.mdg.matrix.num_cells, m.mdg.fracture.num_cells
    print(f"\nfields: {sorted(f)}")
    assert set(SHAPES) <= set(f)
    for k, ncomp in SHAPES.items():
        n = nfc if k in ON_FRACTURE else nc
        assert f[k].shape == ((n,) if ncomp == 0 else (n, ncomp)), k
        assert np.all(np.isfinite(f[k])), k
    # relative to the stress-free configuration: X0 itself; a zero increment changes nothing
    np.testing.assert_array_equal(f["displacement"].ravel(), ref1.values["u"])
    np.testing.assert_allclose(f["jump"].ravel(), m.operators["mechanics"].jump @ ref1.values["u_m"])
    assert set(np.unique(f["contact_state"])) <= {0, 1, 2}
    assert np.all(f["aperture_hydr"] >= m.scene.fracture.residual_aperture)
    assert np.all(f["traction"][:, 1] < 0)  # everything closed under the in-situ stress


def test_export_writes_readable_vtu_with_the_fields(hydrostatic_run, tmp_path) -> None:
    m, ref1 = hydrostatic_run["model"], hydrostatic_run["ref1"]
    paths = m.export(ref1, tmp_path)
    f = m.fields(ref1)
    names = sorted(p.name for p in paths)
    assert names == ["fractures.vtu", "matrix.vtu"]
    mat = meshio.read(tmp_path / "matrix.vtu")
    frac = meshio.read(tmp_path / "fractures.vtu")
    assert mat.cells[0].type == "triangle" and len(mat.cells[0].data) == m.mdg.matrix.num_cells
    assert frac.cells[0].type == "line" and len(frac.cells[0].data) == m.mdg.fracture.num_cells
    print(f"\nexport: matrix.vtu {sorted(mat.cell_data)}\n        fractures.vtu {sorted(frac.cell_data)}")
    for k in ("displacement", "stress", "pressure"):
        v = np.asarray(mat.cell_data[k][0])
        np.testing.assert_allclose(v[:, : f[k].shape[1]] if v.ndim == 2 else v, f[k])
    for k in ("fracture_pressure", "jump", "traction", "aperture_mech", "aperture_hydr", "contact_state"):
        v = np.asarray(frac.cell_data[k][0])
        np.testing.assert_allclose(v[:, :2] if v.ndim == 2 else v, f[k])
    if m.mdg.matrix.num_cells != m.mdg.fracture.num_cells:
        assert not ON_FRACTURE & set(mat.cell_data)
