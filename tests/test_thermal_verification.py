"""Verification of the thermal effect (issue 15) against closed forms, with convergence orders.

Each case runs the whole model (``refstate_dfm.build``, semi-smooth Newton, implicit Euler) on a
lattice of right triangles (``thermal_cases.tensor_mdgrid``; h is the lattice spacing) or on gmsh
meshes (case 3). Errors are volume-weighted (fracture: length-weighted) RMS temperature
differences divided by the imposed temperature difference. Rates are observed orders between
consecutive levels (h halved). Run with ``-s`` to see the tables; ``-m slow`` adds finer levels.

1. **Transient conduction (erfc).** A 1 m bar, T_i = 350 K, the left end held at T_1 = 300 K
   from t = 0, otherwise insulated, no flow (impermeable rock, one pressure side, fluid without
   thermal expansion): T = T_i + (T_1 - T_i) erfc(x / (2 sqrt(kappa t))), kappa = k / C, compared
   at Fourier number kappa t / L^2 = 0.02 (the far end stays at T_i to 1e-300: a half-space).
   *Time*: nx = 160, 10 ... 80 steps; expected order 1 (implicit Euler). *Space*: nx = 10 ... 80;
   the time error is removed by Richardson extrapolation 2 T(2n) - T(n) of the runs with n = 40
   and 80 steps (its remaining O(dt^2) error, estimated from the time ladder's extrapolations,
   where the spatial error cancels, is asserted to be below 1/5 of the finest spatial error);
   expected order 2 (MPFA, cell-centred).
2. **Advection-conduction (Ogata-Banks).** The bar with a uniform Darcy flux q (pressure left
   and right, no flow top and bottom) and T_in = 300 K entering through the left side:
   (T - T_i)/(T_in - T_i) = (erfc((x - V t)/(2 sqrt(D t))) + exp(V x/D) erfc((x + V t)/(2 sqrt(D t))))/2,
   V = rho_f c_f q / C, D = k / C, after the front has moved L/2. Peclet numbers: global
   rho_f c_f q L / k = 50; per lattice column rho_f c_f q h / k = 2, 1, 0.5, 0.25 (nx = 25 ... 200);
   Courant number V dt / h = 1 (dt proportional to h). Expected order 1 (first-order upwind and
   implicit Euler). The modified equation of the scheme adds the diffusion
   delta = V (h/2) / 2 + V^2 dt / 2 = V h (1/2 + Cr) / 2 (upwind over the chain of two triangles
   per lattice column, spacing h/2, and implicit Euler), so the error is, to leading order,
   e_pred = |T_OB(D + delta) - T_OB(D)|. At the ladder's delta / D = 1.5 ... 0.19 the profile
   responds to delta sublinearly: the rates approach 1 from below (0.77, 0.86, 0.92 predicted;
   slow: 0.955, 0.976 at nx = 400, 800). Asserted: the error equals e_pred within 3 % on every
   level (measured within 0.4-1.4 %, 0.1 % at nx = 800: the remainder is the O(h^2) part), the
   rates increase, and lie within 0.03 of the predicted rates (measured 0.015, 0.009, 0.006).
3. **Uniformly heated box with rollers.** A 10 m square (mechanics, flow, thermal; no gravity, no
   in-situ loads), X0 stress-free at T_i = 400 K (the stress-free temperature of ``[loads]``,
   surface_temperature = T_i, geothermal_gradient = 0), every side at T_i + dT (dT = -50 K) and
   p = 0, one steady step (dt = inf): T = T_i + dT, p = 0, u = 0 and
   sigma_xx = sigma_yy = -beta_s K dT, K = lambda + 2 mu / 3 (the rock's bulk modulus: plane strain
   constrains it in z), exactly for the discretization (MPSA reproduces uniform states): asserted
   to 1e-10 relative (round-off of the solve of the stiffness system; measured <= 3e-14) on gmsh
   meshes h = 2, 1, 0.5 m (66 ... 940 cells). With a free top (zero traction), the exact state is
   the uniform strain eps_yy = beta_s K dT / (lambda + 2 mu): sigma_yy = 0,
   sigma_xx = -2 mu / (lambda + 2 mu) beta_s K dT, u_y = eps_yy y; also exact (MPSA reproduces
   linear displacements). The ``thermal_stress`` field is the law's -beta_s K dT I in every cell,
   also those touching the free side.
4. **Lauwerier (1955).** A fracture along y = 0 from x = 0 to the right side carries cold water
   (T_in = 300 K, injected at a fixed rate into its first cell by ``Model.run``) into rock at
   T_i = 420 K; impermeable rock and interface (no leak-off), mechanics off (constant aperture
   a = 1e-4 m), no flow and insulated on the left, top and bottom, pressure 0 on the right.
   Closed form (fracture temperature):
   (T_f - T_i)/(T_in - T_i) = erfc(k x / (rho_f c_f q sqrt(kappa (t - a x / q)))) for t > a x / q,
   else 0; q the volumetric rate per unit depth, k, kappa of the (saturated) rock. Assumptions:
   heat conducted into both walls perpendicular to the fracture only (no conduction along x in
   the fracture or the rock), the fracture temperature uniform across the aperture and equal to
   the wall temperature, the rock semi-infinite in y, constant fluid properties. The model
   conducts along x in the rock: the neglected term is 4 / Pe^2 of the one kept
   (Pe = rho_f c_f q / k, the ratio of the front length x_f = Pe sqrt(kappa t) to the penetration
   depth sqrt(kappa t)). Pe = 120 here (4 / Pe^2 = 2.8e-4; measured at 160 x 128 cells: Pe = 60
   gives 5.07e-3 instead of 4.82e-3, so the model floor at Pe = 120, ~1/4 of that difference,
   is ~8e-5, 2 % of the finest error; at Pe = 60 the finest rate drops to 0.93). The interface
   resistance a / (2 k_f) is 1.4e-4 of the rock's sqrt(pi kappa t) / k (a = 1e-5 changes the
   error by 3e-6 of itself). Box: 2.5 x_f long, 4 sqrt(kappa t) deep on each side (the image of
   the insulated boundary adds erfc(4) = 1.5e-8), compared at sqrt(kappa t) = 1 m. Ladder:
   nx x 2 ny = 20 x 16, 40 x 32, 80 x 64 cells (h_x = 15 ... 3.75 m, h_y = 0.5 ... 0.125 m; slow:
   160 x 128), dt from the front's Courant number 1 at t (4 ... 16 steps). Expected order 1:
   upwind along the fracture, the injection spread over the first cell and implicit Euler with
   dt proportional to h are first order; the rock's conduction is second order in h_y (doubling
   ny alone changes the error by 2 %). Measured rates 0.98, 1.07 (slow: 1.02 on the next pair;
   the pair below the ladder, 10 x 8 -> 20 x 16, gives 0.79: pre-asymptotic, 2 steps).
   Asserted: rates in [0.9, 1.15] (the model floor biases a rate by < 0.03).
"""
from __future__ import annotations

import time

import numpy as np
import pytest

import refstate_dfm as rd
import thermal_cases as tc

# ------------------------------------------------------------------ 1. transient conduction
TIME_MESH = 160
TIME_STEPS = (10, 20, 40, 80)
SPACE_LEVELS = (10, 20, 40, 80)
SPACE_STEPS = 40  # Richardson pair (40, 80)


def _conduction_error(run, T=None) -> float:
    c = tc.CONDUCTION
    return tc.rel_l2(run["weights"], run["T"] if T is None else T, run["exact"], abs(c["T_1"] - c["T_i"]))


@pytest.fixture(scope="module")
def conduction_time():
    t0 = time.perf_counter()
    runs = [tc.conduction_run(TIME_MESH, n) for n in TIME_STEPS]
    return runs, time.perf_counter() - t0


@pytest.fixture(scope="module")
def conduction_space():
    t0 = time.perf_counter()
    out = []
    for nx in SPACE_LEVELS:
        a, b = tc.conduction_run(nx, SPACE_STEPS), tc.conduction_run(nx, 2 * SPACE_STEPS)
        out.append((nx, a, b))
    return out, time.perf_counter() - t0


def test_conduction_time_order(conduction_time) -> None:
    """Implicit Euler: first order in dt at fixed h (nx = 160, spatial error ~1.7e-5, 2 % of the
    smallest time error). The deviation of the rates from 1 is the relative size of the next
    term of the error expansion, O(dt / t), and of the spatial part: measured <= 0.018 (rates
    0.983, 0.986, 0.982); asserted <= 0.05."""
    runs, seconds = conduction_time
    e = [_conduction_error(r) for r in runs]
    dt = [r["time"] / n for r, n in zip(runs, TIME_STEPS)]
    r = tc.rates(dt, e)
    print(f"\n[1 conduction, time] nx = {TIME_MESH}, t = {runs[0]['time']:.4g} s, kappa = {runs[0]['kappa']:.4g} m^2/s"
          f" ({seconds:.1f} s)")
    for i, n in enumerate(TIME_STEPS):
        print(f"  steps {n:4d}  dt {dt[i]:9.3e}  error {e[i]:.4e}  rate {r[i - 1] if i else float('nan'):.3f}")
    assert all(set(run["newton"]) == {1} for run in runs)  # a linear problem: one Newton step each
    assert all(np.all(run["pressure"] == 0.0) for run in runs)  # nothing flows
    assert np.all(np.abs(r - 1.0) <= 0.05)


def test_conduction_space_order(conduction_space, conduction_time) -> None:
    """MPFA: second order in h with the time error extrapolated away (module docstring).
    Measured rates 1.87, 1.91, 1.97 (slow, with the (80, 160)-step pair: 1.92, 2.02, 1.99 up to
    nx = 160); the coarsest level has 3 cells across 2 sqrt(kappa t), so the first pair is
    pre-asymptotic: asserted >= 1.8 on every pair, >= 1.9 on the finest, <= 2.3 (a rate far
    above the formal order measures something else)."""
    rows, seconds = conduction_space
    runs_t, _ = conduction_time
    # the O(dt^2) error left by the extrapolation, on the time ladder's mesh: with E_n = 2 T(2n) - T(n),
    # E_20 - E_40 ~ 3 c dt_40^2 estimates the (40, 80) pair's remainder c dt_40^2 (the spatial error cancels)
    T = {n: run["T"] for n, run in zip(TIME_STEPS, runs_t)}
    ex20, ex40 = 2.0 * T[40] - T[20], 2.0 * T[80] - T[40]
    w, scale = runs_t[0]["weights"], abs(tc.CONDUCTION["T_1"] - tc.CONDUCTION["T_i"])
    floor = tc.rel_l2(w, (ex20 - ex40) / 3.0, 0.0, scale)
    order2 = np.log2(tc.rel_l2(w, 2.0 * T[20] - T[10] - ex20, 0.0, scale) / tc.rel_l2(w, ex20 - ex40, 0.0, scale))
    h = [1.0 / nx for nx, _, _ in rows]
    e = [_conduction_error(a, 2.0 * b["T"] - a["T"]) for _, a, b in rows]
    raw = [_conduction_error(b) for _, _, b in rows]
    r = tc.rates(h, e)
    print(f"\n[1 conduction, space] steps ({SPACE_STEPS}, {2 * SPACE_STEPS}) extrapolated ({seconds:.1f} s); "
          f"remaining time error (at nx = {TIME_MESH}) {floor:.2e}, its order {order2:.2f}")
    for i, (nx, _, _) in enumerate(rows):
        print(f"  nx {nx:4d}  error {e[i]:.4e}  (not extrapolated {raw[i]:.4e})  "
              f"rate {r[i - 1] if i else float('nan'):.3f}")
    assert floor < 0.2 * e[-1]
    assert np.all(r >= 1.8) and r[-1] >= 1.9 and np.all(r <= 2.3)


@pytest.mark.slow
def test_conduction_space_order_fine() -> None:
    """nx = 20 ... 160 with the (80, 160)-step pair: the rates reach 2 (measured 1.92, 2.02, 1.99)."""
    out = []
    for nx in (20, 40, 80, 160):
        a, b = tc.conduction_run(nx, 80), tc.conduction_run(nx, 160)
        out.append(_conduction_error(a, 2.0 * b["T"] - a["T"]))
    r = tc.rates([1.0 / n for n in (20, 40, 80, 160)], out)
    print(f"\n[1 conduction, space, fine] errors {np.array(out)} rates {r}")
    assert np.all(r >= 1.9) and np.all(r <= 2.2)


def test_heat_flux_side_gives_the_exact_linear_profile() -> None:
    """Steady companion of case 1: q = 100 W/m^2 *into* the bar through the left side, the right end
    at 350 K: T = 350 + q (L - x) / k, reproduced by MPFA to round-off (asserted 1e-9 K; measured
    8e-13 K). Checks the sign convention of ``heat = { heat_flux = q }``."""
    q, T_r = 100.0, 350.0
    text = tc.conduction_scene().replace(f"heat = {{ temperature = {tc.CONDUCTION['T_1']} }}",
                                         f"heat = {{ heat_flux = {q} }}")
    sc = rd.load_scene_text(text + f"[boundary.right]\nheat = {{ temperature = {T_r} }}\n")
    m = rd.build(sc, mdg=tc.tensor_mdgrid(np.linspace(0.0, 1.0, 21), [0.0, tc.CONDUCTION["width"]]))
    ref = tc.reference_at(m, T_r)
    res = m.solve_step(ref, np.inf)
    f = m.fields(ref, res.x)
    x = f["cell_centers"][:, 0]
    err = np.abs(f["temperature"] - (T_r + q * (1.0 - x) / tc.conductivity(sc))).max()
    print(f"\n[1 heat flux side] max |T - exact| {err:.1e} K over {np.ptp(f['temperature']):.2f} K")
    assert res.converged and err <= 1e-9


# ------------------------------------------------------------------ 2. Ogata-Banks
ADVECTION_LEVELS = (25, 50, 100, 200)


def _advection_rows(levels):
    c = tc.ADVECTION
    rows = []
    for nx in levels:
        run = tc.advection_run(nx)
        V, D, t = run["velocity"], run["diffusivity"], run["time"]
        delta = V * run["h"] * (0.5 + c["courant"]) / 2.0
        xs = np.linspace(0.0, c["length"], 20001)
        pred = float(np.sqrt(np.mean((tc.ogata_banks(xs, t, V, D + delta) - tc.ogata_banks(xs, t, V, D)) ** 2)))
        err = tc.rel_l2(run["weights"], run["T"], run["exact"], abs(c["T_in"] - c["T_i"]))
        rows.append(dict(nx=nx, run=run, error=err, predicted=pred, delta=delta))
    return rows


@pytest.fixture(scope="module")
def advection():
    t0 = time.perf_counter()
    rows = _advection_rows(ADVECTION_LEVELS)
    return rows, time.perf_counter() - t0


def _check_advection(rows, seconds) -> None:
    h = [row["run"]["h"] for row in rows]
    e = np.array([row["error"] for row in rows])
    p = np.array([row["predicted"] for row in rows])
    r, rp = tc.rates(h, e), tc.rates(h, p)
    run0 = rows[0]["run"]
    print(f"\n[2 Ogata-Banks] global Peclet {tc.ADVECTION['peclet']:g}, Courant {tc.ADVECTION['courant']:g}, "
          f"V = {run0['velocity']:.4g} m/s, D = {run0['diffusivity']:.4g} m^2/s, t = {run0['time']:.4g} s "
          f"({seconds:.1f} s)")
    for i, row in enumerate(rows):
        run = row["run"]
        print(f"  nx {row['nx']:4d}  Pe_h {run['peclet_cell']:.3f}  delta/D {row['delta'] / run['diffusivity']:.3f}  "
              f"steps {run['steps']:4d}  error {e[i]:.4e}  predicted {p[i]:.4e}  ratio {e[i] / p[i]:.4f}  "
              f"rate {r[i - 1] if i else float('nan'):.3f} (predicted {rp[i - 1] if i else float('nan'):.3f})")
    for row in rows:  # the flow is uniform: MPFA reproduces the linear pressure
        np.testing.assert_allclose(row["run"]["q_faces"], row["run"]["q"], rtol=1e-9)
    assert np.all(np.abs(e / p - 1.0) <= 0.03)
    assert np.all(np.diff(r) > 0) and np.all(np.abs(r - rp) <= 0.03) and np.all(r <= 1.05)


def test_ogata_banks_first_order(advection) -> None:
    """First order; the error is the modified equation's numerical diffusion (module docstring)."""
    rows, seconds = advection
    _check_advection(rows, seconds)


@pytest.mark.slow
def test_ogata_banks_first_order_fine() -> None:
    """Adds nx = 400, 800 (Pe_h 0.125, 0.0625): the rates approach 1 (predicted 0.96, 0.98)."""
    t0 = time.perf_counter()
    rows = _advection_rows(ADVECTION_LEVELS[1:] + (400, 800))
    _check_advection(rows, time.perf_counter() - t0)
    assert tc.rates([row["run"]["h"] for row in rows], [row["error"] for row in rows])[-1] >= 0.95


# ------------------------------------------------------------------ 3. heated box
BOX_MESHES = (2.0, 1.0, 0.5)
FREE_TOP = "{ traction = [0.0, 0.0] }"
EXACT_RTOL = 1e-10


def _heated_box(top: str, h: float):
    sc = rd.load_scene_text(tc.heated_box_scene(top, h))
    m = rd.build(sc)
    ref = tc.reference_at(m, tc.BOX["T_i"])
    res = m.solve_step(ref, np.inf)
    assert res.converged
    f = m.fields(ref, res.x)
    return sc, m, f


@pytest.fixture(scope="module")
def heated_boxes():
    t0 = time.perf_counter()
    out = {(top, h): _heated_box(top, h) for top in ('"rollers"', FREE_TOP) for h in BOX_MESHES}
    return out, time.perf_counter() - t0


def _moduli(sc):
    r = sc.rock
    K = r.lame_lambda + 2.0 * r.shear_modulus / 3.0  # the rock's bulk modulus (plane strain: constrained in z)
    return r.lame_lambda, r.shear_modulus, K, -r.thermal_expansion * K * tc.BOX["dT"]


def test_heated_box_with_rollers_is_exact(heated_boxes) -> None:
    boxes, seconds = heated_boxes
    print(f"\n[3 heated box, rollers] ({seconds:.1f} s for all boxes)")
    for h in BOX_MESHES:
        sc, m, f = boxes[('"rollers"', h)]
        _, _, _, s = _moduli(sc)
        exact = np.array([s, s, 0.0])
        e_T = np.abs(f["temperature"] - tc.BOX["T_i"] - tc.BOX["dT"]).max()
        e_th = np.abs(f["thermal_stress"] - exact).max() / abs(s)
        e_s = np.abs(f["stress"] - exact).max() / abs(s)
        u = np.abs(f["displacement"]).max()
        print(f"  h {h:4.1f}  cells {m.mdg.matrix.num_cells:5d}  sigma = {s:.6e} Pa: |T - T_exact| {e_T:.1e} K, "
              f"thermal_stress {e_th:.1e}, stress {e_s:.1e} (relative), |p| {np.abs(f['pressure']).max():.1e} Pa, "
              f"|u| {u:.1e} m")
        assert e_T <= EXACT_RTOL * tc.BOX["T_i"] and np.abs(f["pressure"]).max() <= EXACT_RTOL * abs(s)
        assert e_th <= EXACT_RTOL and e_s <= EXACT_RTOL
        assert u <= EXACT_RTOL * sc.rock.thermal_expansion * abs(tc.BOX["dT"]) * 10.0


def test_heated_box_with_a_free_side_is_exact(heated_boxes) -> None:
    boxes, _ = heated_boxes
    print("\n[3 heated box, free top]")
    for h in BOX_MESHES:
        sc, m, f = boxes[(FREE_TOP, h)]
        lam, mu, K, s = _moduli(sc)
        sxx = 2.0 * mu / (lam + 2.0 * mu) * s
        eps_yy = sc.rock.thermal_expansion * K * tc.BOX["dT"] / (lam + 2.0 * mu)
        exact = np.array([sxx, 0.0, 0.0])
        e_s = np.abs(f["stress"] - exact).max() / abs(s)
        y = f["cell_centers"][:, 1]
        e_u = np.abs(f["displacement"] - np.column_stack([0.0 * y, eps_yy * y])).max() / abs(eps_yy * 10.0)
        print(f"  h {h:4.1f}  sigma_xx = {sxx:.6e} Pa, eps_yy = {eps_yy:.6e}: stress {e_s:.1e}, "
              f"u {e_u:.1e} (relative)")
        assert e_s <= EXACT_RTOL and e_u <= EXACT_RTOL


def _free_side_cells(m) -> np.ndarray:
    """Cells with a node on the free (top) side."""
    g = m.mdg.matrix
    top = m.mdg.side_faces("top")
    return np.isin(g.cell_nodes, g.face_nodes[top]).any(axis=1)


def test_heated_box_thermal_stress_field_away_from_a_free_side(heated_boxes) -> None:
    boxes, _ = heated_boxes
    for h in BOX_MESHES:
        sc, m, f = boxes[(FREE_TOP, h)]
        _, _, _, s = _moduli(sc)
        away = ~_free_side_cells(m)
        dev = np.abs(f["thermal_stress"][away] - [s, s, 0.0]).max() / abs(s)
        assert away.sum() > 0.5 * away.size and dev <= EXACT_RTOL


def test_heated_box_thermal_stress_field_near_a_free_side(heated_boxes) -> None:
    boxes, _ = heated_boxes
    sc, m, f = boxes[(FREE_TOP, BOX_MESHES[0])]
    _, _, _, s = _moduli(sc)
    near = _free_side_cells(m)
    dev = np.abs(f["thermal_stress"][near] - [s, s, 0.0]).max(axis=1) / abs(s)
    print(f"\n[3 heated box, free top] thermal_stress field - (-beta_s K dT I) in the {near.sum()} cells touching "
          f"the free side: max {dev.max():.3f}, median {np.median(dev):.3f} (relative)")
    assert dev.max() <= EXACT_RTOL


# ------------------------------------------------------------------ 4. Lauwerier
LAUWERIER_LEVELS = ((20, 8), (40, 16), (80, 32))


def _lauwerier_rows(levels):
    c = tc.LAUWERIER
    rows = []
    for nx, ny in levels:
        run = tc.lauwerier_run(nx, ny)
        rows.append(dict(nx=nx, ny=ny, run=run,
                         error=tc.rel_l2(run["weights"], run["T_f"], run["exact"], abs(c["T_in"] - c["T_i"]))))
    return rows


@pytest.fixture(scope="module")
def lauwerier():
    t0 = time.perf_counter()
    rows = _lauwerier_rows(LAUWERIER_LEVELS)
    return rows, time.perf_counter() - t0


def _check_lauwerier(rows, seconds):
    c = tc.LAUWERIER
    h = [row["run"]["h"] for row in rows]
    e = [row["error"] for row in rows]
    r = tc.rates(h, e)
    run0 = rows[0]["run"]
    geo = tc.lauwerier_geometry()
    print(f"\n[4 Lauwerier] Pe = {c['peclet']:g}, q = {run0['q']:.4g} m^2/s, a = {run0['aperture']:.3g} m, "
          f"t = {run0['time']:.4g} s, box {geo['length']:g} m x 2 x {geo['depth']:g} m ({seconds:.1f} s)")
    for i, row in enumerate(rows):
        run = row["run"]
        print(f"  {row['nx']:4d} x {2 * row['ny']:3d}  h_x {run['h']:.3f} m  h_y {run['hy']:.4f} m  "
              f"steps {run['steps']:3d}  error {e[i]:.4e}  rate {r[i - 1] if i else float('nan'):.3f}  "
              f"({run['seconds']:.1f} s)")
    for row in rows:
        run = row["run"]
        assert abs(run["aperture"] - c["aperture"]) <= 1e-12 * c["aperture"]
        assert np.all(run["T_f"] >= c["T_in"] - 1e-6) and np.all(run["T_f"] <= c["T_i"] + 1e-6)  # bounded
    assert np.all(r >= 0.9) and np.all(r <= 1.15)
    return r


def test_lauwerier_first_order(lauwerier) -> None:
    rows, seconds = lauwerier
    _check_lauwerier(rows, seconds)
    assert rows[-1]["error"] < 0.015


@pytest.mark.slow
def test_lauwerier_first_order_fine() -> None:
    """Adds 160 x 128 cells (~82k unknowns, about a minute): measured rate 1.02 on the finest pair."""
    t0 = time.perf_counter()
    rows = _lauwerier_rows(LAUWERIER_LEVELS[1:] + ((160, 64),))
    _check_lauwerier(rows, time.perf_counter() - t0)
