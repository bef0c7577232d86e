"""The thermal effect (issue 15) on the whole model: Jacobian, reference state, effects, injection.

1. **FD check of the full Jacobian with ``thermal`` on**, in open / stick / slip states. The scene
   and the hand-made state are those of ``tests/test_model_jacobian.py`` (its module docstring:
   every fracture cell in a chosen regime, every kink well away, Darcy fluxes both ways), with
   the thermal effect added: ``fluid.viscosity_law = "water"`` (mu(T)), thermal expansion of the
   fluid (rho(p, T)) and the rock (thermal stress, thermal porosity), temperature boundaries
   370 K left / 330 K right, an insulated top and a heat flux through the bottom, random
   temperatures T0 = 350 +- 20 K in X0 with increments +- 5 K, and random interface heat fluxes
   w_m. The advection is upwinded by the signs of the mass fluxes, which go both ways on matrix
   faces, fracture faces and the interface (checked, with the flux margins, on the model's own
   mass fluxes at the temperature of the state), and fluid enters through a temperature side.

   Step (why eps = 1e-6 here, not the isothermal check's 1e-7): the energy rows sum terms of
   size c (T - T_ref) per unit of their largest derivative c, i.e. |T - T_ref| ~ 60 K in the
   scaled units (internal energy is counted from T_ref = ``loads.surface_temperature``), so
   their round-off in a central difference is ~ 60 u_machine / h per evaluation. Measured
   (mpfa, this state): max |AD - FD| 2.4e-7 at eps = 1e-7, 3.1e-8 at 1e-6, 2.0e-9 at 1e-5, all
   in the matrix_energy rows: ~ 1/h, i.e. round-off, the truncation error is not visible. At
   eps = 1e-6 the round-off is 3x below atol = 1e-7 (RTOL, ATOL of the isothermal check) and
   the steps (h <= 5e-6 in the scaled unknowns) stay far from every kink (contact branches
   >= 0.1 away, the smallest upwinded flux 1 % of the median). The couplings weaker than atol
   on the row scale (the buoyancy of rho(p, T) in the interface law's pressure trace, |J| ~
   1e-7; the interface mass flux's mobility in the fracture balances, 2e-7 - 6e-7) are checked
   block-relative on the T and T_f columns with a larger step, eps = 1e-3 (h <= 5e-3 K; the
   dependence on T is smooth: exp(-beta_f T), the Vogel law): measured block-relative errors
   8.7e-5, 6.6e-6, 8.3e-7 at eps = 1e-5, 1e-4, 1e-3 (round-off, ~ 1/h; truncation appears at
   1e-2), checked to rtol 1e-5 of each block's largest entry. A control multiplies d mu / d T by
   1.001 and must be caught.

2. **Reference state with a geotherm**: the basin of ``tests/scenes.py`` with ``thermal`` on
   (T0 = 288.15 K + 0.03 K/m depth at every side, hydrostatic pressure at the geotherm).
   X0's temperature is the geotherm except for the fracture's thermal resistance: the
   geothermal flux q_n = k G |n_y| crosses the fluid-filled aperture (conductivity k_f < k_rock)
   with a drop q_n a_hydr / k_f, and the matrix next to the fracture sits half of it off the
   linear profile (predicted 6.6e-6 K, measured 6.59e-6 K; the same with beta_f = 0, so not
   buoyancy). A forward run of a year from X0 takes 0 Newton iterations per step and every
   increment is exactly 0.0 (bitwise, not round-off).

3. **Effects**: dofs/equations with and without ``thermal`` (T, T_f, w_m only with it, sized by
   matrix / fracture / interface cells, all else unchanged); no thermal operators without it;
   no thermal stress without mechanics; the scene errors name the key.

4. **Cold injection** (1e-3 kg/s of 293.15 K water into a fracture of the ~380 K basin for 30
   days in 3-day steps): converges; the fracture cools at the injection cell; the energy rows
   are converged; the thermal stress lowers the compressive normal traction there (vs the same
   run with rock.thermal_expansion = 0, and vs the isothermal run); and global energy
   conservation of each step, exactly: in a twin with no-flow sides and heat-flux / insulated
   sides (all outer energy fluxes known from the scene), sum(E_n - E_prev) / dt over matrix and
   fracture cells, E computed from the fields (phi rho_f c_f + (1 - phi) rho_s c_s)(T - T_ref)|K|
   and a_hydr rho_f c_f (T_f - T_ref)|c|, equals the injected enthalpy plus the boundary heat
   input to round-off (relative ~1e-10).

``test_darcy_flux_of_the_thermal_reference_is_at_rest``: ``Model.darcy_flux`` evaluates the gravity
term with rho(p, T) when the thermal effect is on (the flux of the at-rest X0 is round-off).
"""
from __future__ import annotations

import time
from dataclasses import replace

import numpy as np
import pytest
import scipy.sparse as sps

from refstate_dfm.ad import AdArray
from refstate_dfm.constitutive.thermal import effective_conductivity, geotherm
from refstate_dfm.equations.flow import matrix_darcy_flux
from refstate_dfm.model import build
from refstate_dfm.scene import SceneError, load_scene_text
from scenes import basin
from test_model_jacobian import ATOL, DT, RTOL, SCENE, _block_report, _margins, _state

#: FD step of the thermal check (module docstring) and of the block-relative T-column check
EPS, EPS_T, RTOL_T = 1e-6, 1e-3, 1e-5
THERMAL_ON = "[effects]\nthermal = true\n"
YEAR = 3.15576e7
DAY = 86400.0
INJECTION = {"point": [40.0, -3055.0], "rate": 1.0e-3, "temperature": 293.15}


def _sub(text: str, old: str, new: str) -> str:
    assert old in text, f"the scene of test_model_jacobian lost {old!r}"
    return text.replace(old, new, 1)


def thermal_scene(method: str) -> str:
    """``test_model_jacobian.SCENE`` with the thermal effect (module docstring, item 1)."""
    s = SCENE % method
    s = _sub(s, "fluid_compressibility = true\n", "fluid_compressibility = true\nthermal = true\n")
    s = _sub(s, "[fluid]\n", '[fluid]\nthermal_expansion = 4.0e-4\nviscosity_law = "water"\n')
    s = _sub(s, "[boundary.left]\nflow = { pressure = 2.0e6 }\n",
             "[boundary.left]\nflow = { pressure = 2.0e6 }\nheat = { temperature = 370.0 }\n")
    s = _sub(s, "[boundary.right]\nflow = { pressure = 1.0e6 }\n",
             "[boundary.right]\nflow = { pressure = 1.0e6 }\nheat = { temperature = 330.0 }\n")
    return s + '[boundary.top]\nheat = "insulated"\n[boundary.bottom]\nheat = { heat_flux = 0.5 }\n'


def _thermal_state(m, iso, seed: int = 11):
    """The state of ``test_model_jacobian._state`` (built on the isothermal twin ``iso``, same
    grid) plus T0 = 350 +- 20 K, increments +- 5 K (previous step: 0.3 of them +- 1 K) and
    random w_m of order one in the scaled units."""
    dx_i, dxp_i, ref_i, regime = _state(iso)
    rng = np.random.default_rng(seed)
    U, mdg = m.unknowns, m.mdg
    nc, nfc, nm = mdg.matrix.num_cells, mdg.fracture.num_cells, mdg.interface.num_cells
    parts, prev = iso.unknowns.split(dx_i), iso.unknowns.split(dxp_i)
    w_scale = m.increment_scale()[U.slice("w_m")]
    parts.update(T=rng.uniform(-5, 5, nc), T_f=rng.uniform(-5, 5, nfc), w_m=rng.normal(size=nm) / w_scale)
    prev.update(T=0.3 * parts["T"] + rng.uniform(-1, 1, nc), T_f=0.3 * parts["T_f"] + rng.uniform(-1, 1, nfc),
                w_m=0.3 * parts["w_m"])
    vals = dict(ref_i.values)
    vals.update(T=350.0 + rng.uniform(-20, 20, nc), T_f=350.0 + rng.uniform(-20, 20, nfc))
    return U.join(parts), U.join(prev), m.zero_reference().updated(vals), regime


def _iso_parts(iso, m, dx, dx_prev, ref):
    """(dx, dx_prev, ref) of the isothermal twin: the thermal state without T, T_f, w_m."""
    def strip(x):
        parts = m.unknowns.split(x)
        return iso.unknowns.join({k: parts[k] for k in iso.unknowns.names})
    ref_iso = iso.zero_reference().updated({k: ref.values[k] for k in iso.unknowns.names})
    return strip(dx), strip(dx_prev), ref_iso


def _flux_margins(m, dx, dx_prev, ref) -> dict:
    """Signs and smallest relative size of the mass fluxes the energy advection is upwinded by
    (the model's own, at the state's temperatures), and the inflow through temperature sides."""
    ev = m.evaluation(dx, dx_prev, ref, DT, jacobian=False)
    F = ev.quantity("mass_flux")
    fops, ops = m.operators["flow"], m.operators["thermal"]
    active = ~(fops.neumann | fops.wall)
    out = {}
    for name, v in (("matrix", F["faces"].val[active]), ("fracture", F["fracture"].val),
                    ("interface", F["interface"].val), ("v_m", ev.X["v_m"].val)):
        out[f"{name} signs"] = (int(np.sum(v > 0)), int(np.sum(v < 0)))
        out[f"{name} min|F|/median"] = float(np.abs(v).min() / np.median(np.abs(v)))
    Fa = F["faces"].val
    out["inflow faces at a fixed T"] = int(np.sum((Fa < 0) & ops.fixed))
    return out


def _residual_fn(m, dx_prev, ref, d, rs):
    def res(y):
        eqs = m.residual(y / d, dx_prev, ref, DT, jacobian=False)
        return rs * np.concatenate([eqs[k].val for k in m.equations.names])
    return res


def _fd_columns(res, y, cols, eps):
    """Central differences of ``res`` at ``y`` for the columns ``cols`` (h = eps max(1, |y_i|))."""
    out = []
    for i in cols:
        h = eps * max(1.0, abs(y[i]))
        yp, ym = y.copy(), y.copy()
        yp[i] += h
        ym[i] -= h
        out.append((res(yp) - res(ym)) / (2 * h))
    return np.column_stack(out)


def _scaled_viscosity_derivative(law, factor: float):
    """``law`` with d mu / d T multiplied by ``factor`` (values unchanged)."""
    def mu(T, viscosity=0.0):
        v = law(T, viscosity=viscosity)
        return (v - v.val) * factor + v.val if isinstance(v, AdArray) else v
    return mu


#: blocks the thermal effect couples (nonzero in the scaled Jacobian, > 1e-6 of the row scale)
COUPLED = [("matrix_energy", "T"), ("matrix_energy", "p"), ("matrix_energy", "u"), ("matrix_energy", "u_m"),
           ("matrix_energy", "v_m"), ("matrix_energy", "w_m"), ("matrix_energy", "p_f"), ("matrix_energy", "T_f"),
           ("fracture_energy", "T_f"), ("fracture_energy", "u_m"), ("fracture_energy", "p_f"),
           ("fracture_energy", "v_m"), ("fracture_energy", "w_m"),
           ("interface_heat_flux", "T"), ("interface_heat_flux", "T_f"), ("interface_heat_flux", "w_m"),
           ("interface_heat_flux", "u_m"), ("momentum", "T"), ("force_balance", "T"), ("matrix_mass", "T"),
           ("matrix_mass", "T_f"), ("fracture_mass", "T_f")]
#: couplings weaker than atol on the row scale (checked block-relative on the T, T_f columns)
WEAK = [("interface_flux", "T"), ("fracture_mass", "T"), ("fracture_energy", "T")]


@pytest.mark.parametrize("method", ["mpfa", "tpfa"])
def test_thermal_jacobian_matches_finite_differences(method: str) -> None:
    iso = build(load_scene_text(SCENE % method))
    m = build(load_scene_text(thermal_scene(method)), mdg=iso.mdg)
    assert "thermal" in m.effects and "thermo_mechanics" in m.couplings
    dx, dx_prev, ref, regime = _thermal_state(m, iso)
    states = m.contact_states(dx, dx_prev, ref)
    np.testing.assert_array_equal(states, regime)
    U = m.unknowns
    mg = _margins(iso, *_iso_parts(iso, m, dx, dx_prev, ref), regime)
    assert mg["a_mech/a0 min"] > 0.5 and mg["|jump_t| min"] >= 2e-5 and mg["normal closed where expected"]
    assert mg["normal branch margin"] > 0.1 and mg["stick margin b-|tau|"] > 0.5 and mg["slip margin |tau|-b"] > 0.5
    fm = _flux_margins(m, dx, dx_prev, ref)
    for k in ("matrix", "fracture", "interface", "v_m"):
        assert min(fm[f"{k} signs"]) >= 2, k  # upwinding both ways
        assert fm[f"{k} min|F|/median"] > 1e-3, k
    assert fm["inflow faces at a fixed T"] >= 1
    X = m.state_values(ref, dx)
    assert 300.0 < X["T"].min() and X["T"].max() < 400.0 and np.abs(X["w_m"]).min() > 0

    d = m.increment_scale()
    r_asm, jac_asm = m.assemble(dx, dx_prev, ref, DT)
    rs = 1.0 / abs(jac_asm @ sps.diags(1.0 / d)).max(axis=1).toarray().ravel()
    jac = (sps.diags(rs) @ jac_asm @ sps.diags(1.0 / d)).toarray()
    res = _residual_fn(m, dx_prev, ref, d, rs)
    y = d * dx
    np.testing.assert_allclose(res(y), rs * r_asm, rtol=0, atol=1e-12)
    t0 = time.perf_counter()
    fd = _fd_columns(res, y, range(y.size), EPS)
    seconds = time.perf_counter() - t0
    report = _block_report(m, jac, fd)
    bad = np.abs(jac - fd) > ATOL + RTOL * np.maximum(np.abs(jac), np.abs(fd))
    print(f"\n[{method}] thermal {m.dofs()}; open/stick/slip {np.bincount(states, minlength=3)}; "
          f"FD ({y.size} columns, eps {EPS:g}) {seconds:.1f} s; scaled residual max {np.abs(res(y)).max():.2e}")
    print("  flux margins: " + ", ".join(f"{k} {v:.2g}" if isinstance(v, float) else f"{k} {v}" for k, v in fm.items()))
    print(f"  max |AD - FD| = {np.abs(jac - fd).max():.2e} (atol {ATOL:g}, rtol {RTOL:g}); the thermal blocks:")
    thermal_names = {"T", "T_f", "w_m", "matrix_energy", "fracture_energy", "interface_heat_flux"}
    for e, u, diff, amax in sorted(report, key=lambda r: -r[2]):
        if amax > 0 and (e in thermal_names or u in thermal_names):
            print(f"    {e:>19} / {u:<6} max|AD-FD| {diff:.1e}  max|J| {amax:.1e}")
    if bad.any():
        blocks = sorted({(m.equations.describe(np.array([r])), U.describe(np.array([c])))
                         for r, c in zip(*np.nonzero(bad))})[:10]
        raise AssertionError(f"Jacobian mismatch (AD vs FD) at {int(bad.sum())} entries, e.g. {blocks}")
    coupled = {(e, u) for e, u, _, amax in report if amax > 1e-6}
    for pair in COUPLED:
        assert pair in coupled, pair

    # the weak T couplings, block-relative, with a larger step on the T and T_f columns
    cols = np.concatenate([np.arange(U.slice(k).start, U.slice(k).stop) for k in ("T", "T_f")])
    fd_t = _fd_columns(res, y, cols, EPS_T)
    worst = []
    for e in m.equations.names:
        rows = m.equations.slice(e)
        for k in ("T", "T_f"):
            sel = np.isin(cols, np.arange(U.slice(k).start, U.slice(k).stop))
            a, f = jac[rows][:, cols[sel]], fd_t[rows][:, sel]
            amax = np.abs(a).max()
            if amax > 0:
                worst.append((np.abs(a - f).max() / amax, e, k, amax))
            else:
                assert np.abs(f).max() <= 1e-12, (e, k)  # no dependence the AD misses
    print(f"  T, T_f columns block-relative (eps {EPS_T:g}): " +
          ", ".join(f"{e}/{k} {r:.1e} (|J| {a:.0e})" for r, e, k, a in sorted(worst, reverse=True)[:6]))
    for r, e, k, amax in worst:
        assert r <= RTOL_T, (e, k, r, amax)
    assert {(e, k) for _, e, k, _ in worst} >= set(WEAK)

    # control: a 0.1 % error in d mu / d T (the water viscosity law) is caught
    if method == "mpfa":
        real = m.fluid
        m.fluid = replace(real, viscosity_law=_scaled_viscosity_derivative(real.viscosity_law, 1.001))
        try:
            jm = (sps.diags(rs) @ m.assemble(dx, dx_prev, ref, DT)[1] @ sps.diags(1.0 / d)).toarray()
        finally:
            m.fluid = real
        caught = [(e, u) for e, u, diff, amax in _block_report(m, jm, fd) if diff > ATOL + RTOL * amax]
        print(f"  control (d mu/dT x 1.001): mismatching blocks {caught}")
        for pair in [("matrix_mass", "T"), ("fracture_mass", "T_f"), ("fracture_energy", "T_f")]:
            assert pair in caught, pair


# ---------------------------------------------------------------------------- basin scenes
@pytest.fixture(scope="module")
def plain():
    """The isothermal basin (its grid is shared by the thermal models below)."""
    return build(load_scene_text(basin()))


@pytest.fixture(scope="module")
def warm(plain):
    """The basin with the thermal effect and its X0 (timed)."""
    t0 = time.perf_counter()
    m = build(load_scene_text(basin(THERMAL_ON)), mdg=plain.mdg)
    init = m.initialize()
    return m, init, time.perf_counter() - t0


def test_reference_state_has_the_geotherm_and_stays_at_rest(warm) -> None:
    m, init, seconds = warm
    assert init.converged, init.stop_reason
    sc, g, fr = m.scene, m.mdg.matrix, m.mdg.fracture
    ld = sc.loads
    X = m.state_values(init.reference)
    dev = np.abs(X["T"] - geotherm(g.cell_centers[:, 1], ld.surface_temperature, ld.geothermal_gradient)).max()
    dev_f = np.abs(X["T_f"] - geotherm(fr.cell_centers[:, 1], ld.surface_temperature, ld.geothermal_gradient)).max()
    # the half temperature drop of the geothermal flux across the fluid-filled aperture
    k = effective_conductivity(m.params.porosity, sc.fluid.thermal_conductivity, sc.rock.thermal_conductivity)
    a = float(np.max(m.fields(init.reference)["aperture_hydr"]))
    q_n = k * ld.geothermal_gradient * np.abs(fr.normals[:, 1])
    half_drop = float(np.max(q_n * a / (2 * sc.fluid.thermal_conductivity)))
    t0 = time.perf_counter()
    run = m.run(init.reference, end_time=YEAR, time_step=YEAR / 4)
    t_run = time.perf_counter() - t0
    iters = [s.newton_iterations for s in run.states]
    inc = {k: max(float(np.abs(m.unknowns.split(s.dx)[k]).max()) for s in run.states) for k in m.unknowns.names}
    print(f"\nthermal basin {m.dofs()['total']} unknowns: X0 in {seconds:.1f} s (initializer Newton "
          f"{[h.newton_iterations for h in init.history]}), T0 - geotherm max {dev:.2e} K (fractures {dev_f:.2e} K; "
          f"predicted half drop across the aperture {half_drop:.2e} K) over {X['T'].min():.2f}-{X['T'].max():.2f} K")
    print(f"  a year in 4 steps from X0: {t_run:.2f} s, Newton iterations {iters}, max |increment| {inc}")
    assert dev <= 1.5 * half_drop and dev_f <= 1.5 * half_drop
    assert iters == [0] * 4
    assert all(np.all(s.dx == 0.0) for s in run.states)  # exactly, not to round-off


def test_darcy_flux_of_the_thermal_reference_is_at_rest(warm) -> None:
    m, init, _ = warm
    X = m.state_values(init.reference)
    z = np.zeros(m.unknowns.total)
    temp = m.evaluation(z, z, init.reference, np.inf, jacobian=False).quantity("fluid_temperature")
    true = matrix_darcy_flux(m.operators["flow"], m.fluid, AdArray(X["p"]), AdArray(X["v_m"]),
                             bc_values=m.flow_bc.values, temperature=temp).val
    reported = m.darcy_flux(init.reference)
    print(f"\nDarcy flux (K grad potential per face, no 1/mu) at X0: with rho(p, T) max {np.abs(true).max():.1e}, "
          f"Model.darcy_flux max {np.abs(reported).max():.1e}")
    np.testing.assert_allclose(reported, true, rtol=1e-6, atol=1e-3 * np.abs(reported).max())


def test_effects_dofs_operators_and_scene_errors(plain) -> None:
    warm_m = build(load_scene_text(basin(THERMAL_ON)), mdg=plain.mdg)
    d0, d1 = plain.dofs(), warm_m.dofs()
    new = ("T", "T_f", "w_m")
    assert [k for k in d1 if k not in new] == list(d0)
    assert {k: v for k, v in d1.items() if k not in (*new, "total")} == {k: v for k, v in d0.items() if k != "total"}
    mdg = plain.mdg
    sizes = {"T": mdg.matrix.num_cells, "T_f": mdg.fracture.num_cells, "w_m": mdg.interface.num_cells}
    assert {k: d1[k] for k in new} == sizes and d1["total"] == d0["total"] + sum(sizes.values())
    eqs = ("matrix_energy", "fracture_energy", "interface_heat_flux")
    assert [e for e in warm_m.equations.names if e not in eqs] == list(plain.equations.names)
    assert [warm_m.equations.size(e) for e in eqs] == [sizes[k] for k in new]
    assert all(k not in plain.operators for k in ("thermal", "thermal_stress"))
    assert "thermal" not in plain.effects and "thermo_mechanics" not in plain.couplings
    assert {"thermal", "thermal_stress"} <= set(warm_m.operators) and "thermo_mechanics" in warm_m.couplings
    # without mechanics: no thermal stress; without fractures: only T
    flow_only = build(load_scene_text(basin(THERMAL_ON + "mechanics = false\n")), mdg=plain.mdg)
    assert "thermo_mechanics" not in flow_only.couplings and "thermal_stress" not in flow_only.operators
    assert {k: flow_only.dofs()[k] for k in new} == sizes
    solid = build(load_scene_text(basin(THERMAL_ON, segments="[]")))
    assert "T" in solid.dofs() and "T_f" not in solid.dofs() and "w_m" not in solid.dofs()
    print(f"\ndofs without thermal {d0}\n     with thermal    {d1}")

    with pytest.raises(SceneError, match=r"effects\.thermal = true needs effects\.flow = true") as err:
        build(load_scene_text(basin(THERMAL_ON + "flow = false\n")))
    assert err.value.key == "effects"
    bad = {
        "boundary.left.heat.temperature": '[boundary.left]\nheat = { temperature = -5.0 }\n',
        "boundary.left.heat": '[boundary.left]\nheat = "adiabatic"\n',
        "boundary.heat": '[boundary]\nheat = { flux = 1.0 }\n',
        "rock.thermal_conductivty": "[rock]\nthermal_conductivty = 2.0\n",
        "rock.thermal_conductivity": "[rock]\nthermal_conductivity = -1.0\n",
        "fluid.viscosity_law": '[fluid]\nviscosity_law = "honey"\n',
        "simulation.injection.temperature":
            "[simulation]\ninjection = { point = [40.0, -3055.0], rate = 1e-3, temperature = -3.0 }\n",
    }
    for key, table in bad.items():
        with pytest.raises(SceneError) as err:
            load_scene_text(basin(THERMAL_ON + table))
        assert err.value.key == key and str(err.value).startswith(key), (key, str(err.value))


# ---------------------------------------------------------------------------- cold injection
def _energy(m, f, phi0) -> float:
    """Internal energy (J per unit depth, from T_ref) of the matrix and fracture cells of fields ``f``
    (the solid fraction 1 - phi0 of the reference porosity, as the energy balance counts it)."""
    sc = m.scene
    cf, tref = sc.fluid.specific_heat, sc.loads.surface_temperature
    g, fr = m.mdg.matrix, m.mdg.fracture
    phi = f["porosity"]
    rho = m.fluid.density(f["pressure"], f["temperature"])
    c = phi * rho * cf + (1 - phi0) * sc.rock.density * sc.rock.specific_heat
    e = np.sum(c * (f["temperature"] - tref) * g.cell_volumes)
    rho_f = m.fluid.density(f["fracture_pressure"], f["fracture_temperature"])
    return float(e + np.sum(f["aperture_hydr"] * rho_f * cf * (f["fracture_temperature"] - tref) * fr.cell_volumes))


def test_cold_injection(plain, warm) -> None:
    m, init, _ = warm
    assert init.converged, init.stop_reason
    step = 3 * DAY
    runs, seconds = {}, {}
    no_stress = build(load_scene_text(basin(THERMAL_ON + "[rock]\nthermal_expansion = 0.0\n")), mdg=plain.mdg)
    init_ns = no_stress.initialize()
    init_plain = plain.initialize()
    for name, model, x0 in (("thermal", m, init), ("no thermal stress", no_stress, init_ns),
                            ("isothermal", plain, init_plain)):
        t0 = time.perf_counter()
        runs[name] = (model, x0.reference, model.run(x0.reference, end_time=30 * DAY, time_step=step,
                                                     injection=INJECTION))
        seconds[name] = time.perf_counter() - t0
    model, x0, run = runs["thermal"]
    kind, k = run.injection
    assert kind == "fracture" and len(run.states) == 10
    f0, f1 = m.fields(x0), m.fields(run.final)
    tf0, tf1 = f0["fracture_temperature"][k], f1["fracture_temperature"][k]
    cooled = int(np.sum(f1["temperature"] < f0["temperature"] - 1.0))
    # the energy rows at the converged last step, in Newton's scaled units
    params, _ = m.part("flow").injection(m, m.params, INJECTION)
    params = replace(params, injection_temperature=INJECTION["temperature"])
    dx, dxp = run.final.dx, run.states[-2].dx
    eqs = m.residual(dx, dxp, run.reference, step, params, jacobian=False)
    _, rs = m.newton_scaling(dx, dxp, run.reference, step, params)
    r = rs * np.concatenate([eqs[n].val for n in m.equations.names])
    energy_rows = {n: float(np.abs(r[m.equations.slice(n)]).max())
                   for n in ("matrix_energy", "fracture_energy", "interface_heat_flux")}
    raw_sum = sum(float(eqs[n].val.sum()) for n in ("matrix_energy", "fracture_energy"))
    t_ref = m.scene.loads.surface_temperature
    source = m.scene.fluid.specific_heat * INJECTION["rate"] * (INJECTION["temperature"] - t_ref)
    tn = {name: mm.fields(rn.final)["traction"][k, 1] for name, (mm, _, rn) in runs.items()}
    tn0 = f0["traction"][k, 1]
    print(f"\ncold injection (1e-3 kg/s at 293.15 K, 30 days / 3-day steps) into fracture cell {k}: "
          + ", ".join(f"{n} {seconds[n]:.1f} s Newton {[s.newton_iterations for s in rn.states]}"
                      for n, (_, _, rn) in runs.items()))
    print(f"  T_f at the injection cell {tf0:.2f} -> {tf1:.2f} K (min T_f {f1['fracture_temperature'].min():.2f}, "
          f"min T {f1['temperature'].min():.2f} K; {cooled} matrix cells cooled by > 1 K); p_f "
          f"{f0['fracture_pressure'][k] / 1e6:.2f} -> {f1['fracture_pressure'][k] / 1e6:.2f} MPa")
    print(f"  energy rows at the last step (scaled, Newton tol {m.newton_options().residual_tol:g}): {energy_rows}; "
          f"sum of the energy residuals {raw_sum:.2e} W (injected enthalpy {source:.2f} W)")
    print(f"  t_n at the injection cell: X0 {tn0 / 1e6:.3f} MPa; after 30 days " +
          ", ".join(f"{n} {v / 1e6:.3f}" for n, v in tn.items()) +
          f" MPa; thermal stress {(tn['thermal'] - tn['no thermal stress']) / 1e6:+.3f} MPa, "
          f"thermal vs isothermal {(tn['thermal'] - tn['isothermal']) / 1e6:+.3f} MPa; "
          f"|thermal stress| max {np.abs(f1['thermal_stress']).max() / 1e6:.2f} MPa")
    assert tf1 < tf0 - 5.0 and cooled >= 1
    assert f1["fracture_temperature"].min() >= INJECTION["temperature"] - 1e-6  # no undershoot below T_in
    assert max(energy_rows.values()) <= m.newton_options().residual_tol
    assert tn["thermal"] > tn["no thermal stress"] + 1e5  # contraction: less compression (t_n < 0)
    assert tn["thermal"] > tn["isothermal"]
    assert tn["thermal"] < 0  # still closed

    # global energy conservation of single steps, exactly: a twin whose outer energy fluxes are
    # all given by the scene (no-flow sides; heat flux in/out at the bottom/top, 0.05 W/m^2
    # into the right side, the left side insulated), run from the same X0
    q = float(effective_conductivity(m.params.porosity, m.scene.fluid.thermal_conductivity,
                                     m.scene.rock.thermal_conductivity) * m.scene.loads.geothermal_gradient)
    closed = build(load_scene_text(basin(THERMAL_ON + f"""[boundary]
flow = "no_flow"
heat = "insulated"
[boundary.bottom]
heat = {{ heat_flux = {q} }}
[boundary.top]
heat = {{ heat_flux = {-q} }}
[boundary.right]
heat = {{ heat_flux = 0.05 }}
""")), mdg=plain.mdg)
    g = closed.mdg.matrix
    heat_in = sum(v * float(g.face_areas[closed.mdg.side_faces(s)].sum()) for s, v in
                  (("bottom", q), ("top", -q), ("right", 0.05)))
    crun = closed.run(init.reference, end_time=2 * step, time_step=step, injection=INJECTION)
    phi0 = closed.reference_porosity(init.reference)
    E = [_energy(closed, closed.fields(init.reference), phi0)] + [_energy(closed, closed.fields(s), phi0)
                                                                 for s in crun.states]
    rates = np.diff(E) / step
    err = np.abs(rates - (source + heat_in)) / (source + heat_in)
    print(f"  energy conservation (closed twin, Newton {[s.newton_iterations for s in crun.states]}): dE/dt "
          f"{rates} W vs injected enthalpy {source:.4f} W + boundary heat input {heat_in:.4f} W; relative "
          f"error {err}")
    assert np.all(err <= 1e-8)
