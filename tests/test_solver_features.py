"""Solver features for the hard cases (issue 9, item 3): each test fails without its feature.

* state-cycling guard (``NewtonOptions.freeze_after``, scene ``solver.freeze_after``): freezing,
  verification of the frozen state, its release after a stall (``release_after``), the 'cycling'
  failure, the frozen residual branches (FD);
* pseudo-time-step cutting and load ramping in the initializer (``initialization.max_step_cuts``,
  ``initialization.step_growth``, ``Parameters.load_factor``), both methods;
* the constraint-aware line search (``solver.line_search``, ``Model.pressure_step_limit``);
* the return-map tangential form is selectable per scene (its failing-without test is
  ``tests/hard/test_contact_robustness.py::test_complementarity_form_at_large_c_fails_by_name``
  together with ``test_c_independence_full_slip``).

Numbers quoted in the docstrings were measured on this machine (docs/contact_mechanics.md §7,
docs/initialization.md "Step cutting and load ramping").
"""
from __future__ import annotations

import dataclasses
import sys
from pathlib import Path

import numpy as np
import pytest
import scipy.sparse as sps

from refstate_dfm.ad import assert_jacobian, variable
from refstate_dfm.ad import functions as af
from refstate_dfm.constitutive.contact import (
    FREE,
    OPEN,
    SLIP,
    STICK,
    normal_complementarity,
    tangential_complementarity,
    tangential_return_map,
)
from refstate_dfm.model import build
from refstate_dfm.scene import SceneError
from refstate_dfm.solvers.newton import NewtonError, NewtonOptions, newton

sys.path.insert(0, str(Path(__file__).parent / "hard"))
sys.path.insert(0, str(Path(__file__).parent))

# ============================================================================ cycling guard
# An LCP min(x, M x + q) = 0 (3 unknowns, found by a seeded search) on which plain semi-smooth
# Newton (no line search) cycles through active sets from x0; M is not a P-matrix, the LCP has
# solutions, one of which the cycling guard reaches.
LCP_M = np.array([[0.19, -0.993, 1.218], [0.4, 0.351, -0.852], [2.322, 1.556, 1.667]])
LCP_Q = np.array([0.095, 0.404, 0.395])
LCP_X0 = np.array([0.408, -0.88, 2.153])


def lcp_problem(m: np.ndarray, q: np.ndarray):
    """(fun, freeze, state) of min(x, M x + q) = 0; state 0: ``x`` active, 1: ``M x + q`` active."""
    ms = sps.csr_matrix(m)
    forced = {"b": None}

    def fun(x):
        v = variable("x", x)
        w = ms @ v + q
        r = af.minimum(v, w)
        b = forced["b"]
        if b is not None:
            r = r.scale((b == FREE).astype(float)) + v.scale((b == 0).astype(float)) + w.scale((b == 1).astype(float))
        return r.val, r.block("x", x.size)

    def freeze(b: np.ndarray) -> None:
        forced["b"] = b.copy() if np.any(b >= 0) else None

    return fun, freeze, lambda x: (x > m @ x + q).astype(int)


OPTS = dict(line_search=False, max_iterations=30, residual_tol=1e-12, increment_tol=1e-12)


def test_cycling_guard_rescues_a_cycling_lcp() -> None:
    """Without the guard (freeze_after = 0) Newton cycles through active sets until
    max_iterations; with freeze_after = 2 two cells are frozen, Newton converges (5 iterations)
    and the frozen state passes the verification: the LCP conditions hold."""
    fun, freeze, state = lcp_problem(LCP_M, LCP_Q)
    with pytest.raises(NewtonError) as e:
        newton(fun, LCP_X0, NewtonOptions(**OPTS), state=state, freeze=freeze)
    assert e.value.reason == "max_iterations" and e.value.cells.size > 0
    res = newton(fun, LCP_X0, NewtonOptions(freeze_after=2, **OPTS), state=state, freeze=freeze)
    x = res.x
    w = LCP_M @ x + LCP_Q
    print(f"\nLCP: converged in {res.iterations} iterations, {res.frozen} frozen, {res.flips} flips; "
          f"without the guard: {e.value}")
    assert res.converged and res.frozen == 2 and res.iterations <= 10
    assert np.all(x >= -1e-12) and np.all(w >= -1e-12) and abs(x @ w) <= 1e-12
    assert max(h.frozen for h in res.history) == 2


def test_wrong_frozen_state_is_unfrozen_and_reported_as_cycling() -> None:
    """|x| + 1 = 0 has no root; from x = 0.5 without line search the sign flips every step.
    Frozen on the branch x > 0 (residual x + 1), Newton 'converges' to x = -1, where the true
    residual is 2: the verification rejects it, every cell is unfrozen, and when the unfrozen
    iteration also fails the reason is 'cycling', naming the cells and their state sequences."""
    forced = {"b": None}

    def fun(x):
        v = variable("x", x)
        r = af.abs(v) + 1.0
        if forced["b"] is not None:
            b = forced["b"]
            r = r.scale((b < 0).astype(float)) + (v + 1.0).scale((b == 1).astype(float)) \
                + (1.0 - v).scale((b == 0).astype(float))
        return r.val, r.block("x", x.size)

    calls = []

    def freeze(b):
        calls.append(b.copy())
        forced["b"] = b.copy() if np.any(b >= 0) else None

    with pytest.raises(NewtonError) as e:
        newton(fun, np.array([0.5]), NewtonOptions(max_iterations=12, line_search=False, freeze_after=3),
               state=lambda x: (x > 0).astype(int), freeze=freeze)
    assert e.value.reason == "cycling"
    assert "frozen states were inconsistent" in str(e.value)
    assert "cell 0: " in str(e.value) and e.value.cells.tolist() == [0]
    assert any(np.all(c >= 0) for c in calls) and np.all(calls[-1] == -1)  # frozen, then unfrozen


def test_cycling_guard_on_the_contact_problem() -> None:
    """Fracture at 30 degrees, friction 0.26 (part sticks, part slips), complementarity form at
    c = 100 x default. Without the guard Newton cycles stick<->slip to max_iterations (50).
    With freeze_after = 3 cells are frozen (up to 12); the frozen solution is not consistent,
    so the guard unfreezes them and Newton converges from there (22 iterations, measured) to a
    state that satisfies the Coulomb conditions."""
    from test_contact_robustness import (
        ANCHORED,
        DX,
        DY,
        check_coulomb,
        inclined_segment,
        operators,
        solve,
        top_displacement,
    )

    ops = operators(inclined_segment(), ANCHORED)
    bcv = top_displacement(ops.mdg, DX, DY)
    with pytest.raises(NewtonError) as e:
        solve(ops, 0.26, bcv, scale=1e2, tangential_form="complementarity", options=NewtonOptions(freeze_after=0))
    assert e.value.reason == "max_iterations"
    cm, res = solve(ops, 0.26, bcv, scale=1e2, tangential_form="complementarity",
                    options=NewtonOptions(freeze_after=3))
    froze = max(h.frozen for h in res.history)
    print(f"\ncontact, friction 0.26, c x 1e2: without the guard {str(e.value)[:120]}...; with it converged in "
          f"{res.iterations} iterations, up to {froze} cells frozen, {res.flips} flips")
    assert res.converged and froze > 0
    states = check_coulomb(cm, res.x, cm.zeros(), 0.26)
    assert np.count_nonzero(states == SLIP) > 0 and np.count_nonzero(states == STICK) > 0


def _stall_problem():
    """One cell, the state x > 0: r = 1 + x^2 there (no root), arctan(x + 1) elsewhere (root -1)."""
    forced = {"b": None}

    def fun(x):
        v = float(x[0])
        b = forced["b"]
        k = int(v > 0) if b is None or b[0] < 0 else int(b[0])
        r, d = (1 + v * v, 2 * v) if k == 1 else (np.arctan(v + 1), 1 / (1 + (v + 1) ** 2))
        return np.array([r]), sps.csr_matrix([[d]])

    def freeze(b: np.ndarray) -> None:
        forced["b"] = b.copy() if np.any(b >= 0) else None

    return fun, freeze, lambda x: (x > 0).astype(int)


def test_a_stalled_frozen_state_is_released() -> None:
    """From x = 0.1 without line search the cell changes state twice (0.1 -> -4.95 -> 17.0) and
    is frozen (freeze_after = 2) on the branch x > 0, whose residual 1 + x^2 has no root: the
    frozen iteration wanders with |r| >= 1 and no verification ever runs. Without the release
    (release_after = 0) that is the 'cycling' failure after max_iterations; with it, six
    iterations without a new lowest residual unfreeze the cell and Newton converges from there
    to the root -1 (measured: frozen in iterations 2-19, released in 20, converged in 25)."""
    opts = dict(max_iterations=40, line_search=False, freeze_after=2, residual_tol=1e-12, increment_tol=1e-12)
    fun, freeze, state = _stall_problem()
    with pytest.raises(NewtonError) as e:
        newton(fun, np.array([0.1]), NewtonOptions(release_after=0, **opts), state=state, freeze=freeze)
    assert e.value.reason == "cycling" and "even with them frozen" in str(e.value)
    assert all(h.frozen == 1 for h in e.value.history[1:])
    fun, freeze, state = _stall_problem()
    res = newton(fun, np.array([0.1]), NewtonOptions(release_after=6, **opts), state=state, freeze=freeze)
    assert res.converged and res.released and res.frozen == 0
    assert abs(res.x[0] + 1.0) < 1e-12
    frozen = [h.frozen for h in res.history]
    first, last = frozen.index(1), len(frozen) - 1 - frozen[::-1].index(1)
    assert all(frozen[first:last + 1]) and not any(frozen[last + 1:])
    # the release came after six iterations without a new lowest residual (by the Armijo fraction)
    norms = [h.residual_norm for h in res.history[first:last + 1]]
    best = int(np.argmin(norms))
    assert len(norms) - 1 - best == 5  # + the release iteration itself: 6 without decrease
    with pytest.raises(ValueError, match="release_after"):
        NewtonOptions(release_after=-1)


def test_no_freezing_without_hook_or_when_disabled() -> None:
    with pytest.raises(ValueError, match="freeze_after"):
        NewtonOptions(freeze_after=-1)
    fun, freeze, state = lcp_problem(LCP_M, LCP_Q)
    with pytest.raises(NewtonError) as e:  # no hook: the guard cannot act
        newton(fun, LCP_X0, NewtonOptions(freeze_after=2, **OPTS), state=state)
    assert e.value.reason == "max_iterations"


@pytest.mark.parametrize("form", ["return_map", "complementarity"])
def test_forced_branches_match_finite_differences(form: str) -> None:
    """Every forced branch (and free cells next to forced ones) has the FD Jacobian; the state of
    each cell is away from its kinks (|tau| >= 0.3, lambda_n <= -0.5 where closed)."""
    rng = np.random.default_rng(3)
    n = 8
    forced = np.array([FREE, OPEN, STICK, SLIP, FREE, SLIP, STICK, OPEN])
    vals = {"lt": rng.uniform(-0.4, 0.4, n), "ln": -rng.uniform(0.5, 2.0, n),
            "s": np.where(rng.random(n) < 0.5, -1.0, 1.0) * rng.uniform(0.5, 1.0, n) * 1e-3,
            "jn": rng.uniform(-1e-3, 1e-3, n)}
    c, mu = 1.0e3, 0.6

    def tangential(v):
        if form == "return_map":
            return tangential_return_map(v["lt"], v["s"], v["ln"], mu, c, forced=forced)
        return tangential_complementarity(v["lt"], v["s"], v["ln"], mu, c, forced=forced)

    assert_jacobian(tangential, vals)
    assert_jacobian(lambda v: normal_complementarity(v["ln"], v["jn"], 0.0, c, forced=forced), vals)
    # the forced branches are the branch formulas
    x = {k: variable(k, a) for k, a in vals.items()}
    ct = tangential(x).val
    tau = vals["lt"] + c * vals["s"]
    b = -mu * vals["ln"]
    np.testing.assert_allclose(ct[forced == OPEN], vals["lt"][forced == OPEN])
    if form == "return_map":
        np.testing.assert_allclose(ct[forced == STICK], (vals["lt"] - tau)[forced == STICK])
        sl = forced == SLIP
        np.testing.assert_allclose(ct[sl], vals["lt"][sl] - b[sl] * np.sign(tau[sl]), rtol=1e-12)
    cn = normal_complementarity(x["ln"], x["jn"], 0.0, c, forced=forced).val
    np.testing.assert_allclose(cn[forced == OPEN], vals["ln"][forced == OPEN])
    np.testing.assert_allclose(cn[forced == STICK], (-c * vals["jn"])[forced == STICK], rtol=1e-12)


def test_forced_branch_of_the_model_residual() -> None:
    """Parameters.contact_branch reaches the model's contact rows: forcing every cell OPEN
    makes C_n = lambda_n and C_t = lambda_t exactly."""
    from test_initializer import scene

    m = build(scene(hf=10.0))
    ref = m.zero_reference()
    x = m.initial_guess(np.zeros(m.unknowns.total), ref)
    nfc = m.mdg.fracture.num_cells
    p = dataclasses.replace(m.params, contact_branch=np.full(nfc, OPEN))
    eqs = m.residual(x, np.zeros_like(x), ref, 1.0, p, jacobian=False)
    lam = m.unknowns.split(x)["lambda"].reshape(-1, 2)
    np.testing.assert_array_equal(eqs["contact_normal"].val, lam[:, 1])
    np.testing.assert_array_equal(eqs["contact_tangential"].val, lam[:, 0])


# ============================================================================ step cutting
SHEAR = "stress = [0.0, 0.0, 1.0e8]\n"  # 100 MPa background shear on the initializer test scene


def _scene(extra: str):
    from test_initializer import scene

    return scene(hf=10.0, extra=extra)


def test_fixed_point_load_ramping_rescues_a_large_load() -> None:
    """A 100 MPa background shear applied at once without the improved first guess: with a
    budget of 12 Newton iterations the first fixed-point iteration fails (measured: 15 would be
    needed) however small dt is, since the mechanical load does not depend on dt. Without cutting
    (max_step_cuts = 0) the initializer stops with newton_failed; with it the load is ramped
    (measured: 6 cuts, loads 1/64 ... 1/2, 1.0 with 8, 6, 7, 5, 5, 9, 10 Newton iterations), dt grows
    back to the scene step and the stopping rule is met at the full step and load. (The budget
    was 30 before the constitutive-layer redesign: the semi-smooth Newton path changed at a
    round-off-level kink, from 43 iterations with cycling to 15; the converged states agree.)"""
    m = build(_scene(SHEAR + "[solver]\nmax_newton_iterations = 12"))
    off = m.initialize(improved_first_guess=False, max_step_cuts=0)
    assert not off.converged and off.stop_reason.startswith("newton_failed (")
    assert "in iteration 1 after 0 step cuts" in off.stop_reason
    # the failure is kept: its reason, named cells and the failed step's Newton history
    assert off.failure is not None and off.failure_cuts == 0 and off.stop_reason.startswith(
        f"newton_failed ({off.failure.reason})") and len(off.failure.history) == 12
    on = m.initialize(improved_first_guess=False)
    h = on.history
    steps = [(r.cuts, r.load_factor, r.time_step, r.newton_iterations, r.flips) for r in h]
    print(f"\nwithout cuts: {off.stop_reason[:110]}\nwith: {steps}")
    assert on.converged, on.stop_reason
    assert sum(r.cuts for r in h) >= 1 and h[0].load_factor < 1.0
    loads = [r.load_factor for r in h]
    assert loads == sorted(loads) and loads[-1] == 1.0
    full = m.scene.initialization.pseudo_time_step
    # back to the scene step, and past it once only drainage is left (initialization.drainage_growth)
    assert h[-1].time_step >= full and h[-1].cuts == 0
    assert any(r.time_step == full for r in h)
    d = h[0].to_dict()
    assert {"cuts", "time_step", "flips", "load_factor", "frozen"} <= set(d)


def test_naive_load_ramping_rescues_a_large_instantaneous_load() -> None:
    """Naive initialization under a 400 MPa background shear with a budget of 5 Newton
    iterations: its first (decoupled) step fails at the full load (no cuts: newton_failed);
    with cutting, the load (boundary data, body force and the held pressure) is ramped over
    decoupled steps (measured: 1 cut, load 0.5 with 5 Newton iterations, then 1.0 with 3), then
    the coupled step finds equilibrium with 0 iterations. Measured on the ungraded mesh (186
    cells). The instance was 200 MPa with a budget of 4 (1 cut, 3 + 3 iterations) until the
    packages of 2026-12-17 (numpy 2.4.6, scipy 1.17.1, pypardiso 0.4.7 with mkl 2026.2.2):
    with them the same code needs 5 iterations at 200 MPa at once and its ramped steps cycle
    within 4 even at load 1/64, with and without pardiso (a round-off-level change of the
    semi-smooth Newton path at its kinks; at 800 MPa and 5: 4 cuts, loads 1/16 ... 1)."""
    m = build(_scene("stress = [0.0, 0.0, 4.0e8]\n[solver]\nmax_newton_iterations = 5")
              .replace(**{"mesh.tip_refinement": 1.0}))
    off = m.initialize(method="naive", max_step_cuts=0)
    assert not off.converged and "newton_failed" in off.stop_reason
    on = m.initialize(method="naive")
    h = on.history
    steps = [(r.cuts, r.load_factor, r.time_step, r.newton_iterations) for r in h]
    print(f"\nnaive without cuts: {off.stop_reason[:100]}\nwith: {steps}")
    assert on.converged, on.stop_reason
    assert h[0].cuts >= 1 and h[0].load_factor < 1.0 and h[-1].load_factor == 1.0
    assert h[-1].newton_iterations <= 1


def test_cut_steps_never_meet_the_stopping_rule() -> None:
    """The guard against a false stop (with dt tiny the increment is tiny without equilibrium):
    only a step at the full scene step and the full load is eligible for the stopping rule.
    Also the cut/growth arithmetic of dt and of the load increment."""
    from refstate_dfm.initialization.fixed_point import StepControl

    ctl = StepControl(full_step=1.0, max_cuts=2, growth=2.0)
    assert ctl.cut() and ctl.dt == 0.5 and ctl.load == 0.5
    assert ctl.cut() and ctl.dt == 0.25 and ctl.load == 0.25
    assert not ctl.cut()  # the third cut in a row exceeds max_cuts
    ctl.cuts = 2
    ctl.success()  # after a cut success: no growth, same load increment
    assert ctl.dt == 0.25 and ctl.done == 0.25 and ctl.load == 0.5
    assert not ctl.full(ctl.dt, 1.0) and not ctl.full(1.0, 0.5) and ctl.full(1.0, 1.0)
    ctl.success()
    assert ctl.dt == 0.5 and ctl.load == 1.0  # growth 2 of dt and of the load increment


def test_initializer_step_keys_are_validated() -> None:
    with pytest.raises(SceneError, match="max_step_cuts"):
        _scene("[initialization]\nmax_step_cuts = -1")
    with pytest.raises(SceneError, match="step_growth"):
        _scene("[initialization]\nstep_growth = 1.0")
    with pytest.raises(SceneError, match="freeze_after"):
        _scene("[solver]\nfreeze_after = -2")
    sc = _scene("[solver]\nline_search = false\nfreeze_after = 0")
    m = build(sc)
    opts = m.newton_options()
    assert opts.line_search is False and opts.freeze_after == 0
    assert build(_scene("")).newton_options().freeze_after == 3
    assert build(_scene("")).newton_options().release_after == 6
    assert build(_scene("[solver]\nrelease_after = 0")).newton_options().release_after == 0
    with pytest.raises(SceneError, match="release_after"):
        _scene("[solver]\nrelease_after = -1")


# ============================================================================ line search
def test_pressure_step_limit_keeps_the_density_law_valid() -> None:
    """The constraint-aware part of the line search: a Newton direction that would move a
    pressure by more than 1/c_f (2.5 GPa for water) or out of |c_f (p - p_ref)| <= 10 is cut to
    the largest admissible step; small directions are untouched."""
    m = build(_scene(""))
    ref = m.zero_reference()
    d = m.increment_scale()
    limit = m.pressure_step_limit(ref, d)
    y = np.zeros(m.unknowns.total)
    dy = np.zeros_like(y)
    sl = m.unknowns.slice("p")
    dy[sl] = 1.0e6 * d[sl]  # 1 MPa everywhere
    assert limit(y, dy) == 1.0
    cf, pref = m.fluid.compressibility, m.fluid.pressure_ref
    dy[sl.start] = 4.0 / cf * d[sl.start]  # one cell 4/c_f
    assert limit(y, dy) == pytest.approx(0.25)
    y[sl.start] = (pref + 9.5 / cf) * d[sl.start]  # near the edge of the valid range
    dy[sl.start] = 0.9 / cf * d[sl.start]
    assert limit(y, dy) == pytest.approx(0.5 / 0.9)


def test_step_limit_prevents_a_non_finite_newton_step() -> None:
    """exp(50 x) - 1 = 0 from x = -1 (a density-like law far from its root): the Newton step is
    ~e^50/50 ~ 1e20, exp overflows at every trial the backtracking can reach (down to 1e-12),
    and Newton stops with 'non_finite'. With the constraint ``step_limit`` (the exponent may
    change by at most 1 per iteration, as ``Model.pressure_step_limit`` bounds c_f dp by 1)
    it converges."""
    fun = lambda x: (np.expm1(50.0 * x), sps.csr_matrix(np.diag(50.0 * np.exp(50.0 * x))))  # noqa: E731
    with np.errstate(over="ignore", invalid="ignore"), pytest.raises(NewtonError) as e:
        newton(fun, np.array([-1.0]), NewtonOptions(linear_solver="scipy"))
    assert e.value.reason == "non_finite"
    res = newton(fun, np.array([-1.0]), NewtonOptions(linear_solver="scipy", max_iterations=80),
                 step_limit=lambda x, dx: float(min(1.0, 1.0 / (50.0 * np.abs(dx).max()))))
    print(f"\nexp(50x) - 1: without the step limit {e.value.reason}; with it {res.iterations} iterations, "
          f"smallest step {min(h.step for h in res.history):.2e}")
    assert res.converged and abs(res.x[0]) < 1e-12
