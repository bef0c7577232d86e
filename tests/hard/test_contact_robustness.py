"""Contact mechanics: independence of the numerical constant c and the hard cases of
VERIFICATION §5 that concern mechanics (DESIGN §3; docs/contact_mechanics.md).

Every case either converges (and its answer is checked against what the physics requires) or
fails by name. The Newton iterations of each run are printed (run with ``-s``) and collected in
``docs/contact_mechanics.md``.

Geometry (unless stated otherwise): unit square, rock with mu = 16.8 GPa, lambda = 19.73 GPa
(the paper's values), an interior fracture of length 0.5 through the centre inclined at 30
degrees (it does not reach the boundary), bottom fixed, top displaced by (dx, dy) with dy < 0
(compression) and dx != 0 (shear), lateral sides traction-free. t_char = 1 MPa and the default
c = E / (L t_char).
"""
from __future__ import annotations

from functools import cache

import numpy as np
import pytest

from refstate_dfm.discretization.stiffness import isotropic_stiffness
from refstate_dfm.equations.contact_mechanics import ContactMechanics, ContactParameters, default_contact_constant
from refstate_dfm.equations.mechanics import (
    MechanicsSetupError,
    build_mechanics_operators,
    floating_blocks,
    mechanics_bc,
    traction_load,
)
from refstate_dfm.geometry.cleanup import clean_network
from refstate_dfm.geometry.mesher import mesh_network
from refstate_dfm.grids.mdgrid import build_mdgrid
from refstate_dfm.solvers.newton import NewtonError, NewtonOptions

MU, LAM = 16.8e9, 19.73e9
E = MU * (3 * LAM + 2 * MU) / (LAM + MU)
T_CHAR = 1.0e6
BOX = (0.0, 0.0, 1.0, 1.0)
C0 = default_contact_constant(E, 1.0, T_CHAR)
OPEN, STICK, SLIP = 0, 1, 2

# top displacement (compression + shear) of the slipping cases
DX, DY = 1.0e-4, -1.0e-4
PARTIAL_SLIP_FRICTION = 0.27  # part of the fracture sticks, part slips
FULL_SLIP_FRICTION = 0.21  # the whole fracture slips

ITERATIONS: dict[str, object] = {}  # case -> Newton iterations, printed at the end of each test


def record(case: str, value: object) -> None:
    ITERATIONS[case] = value
    print(f"\n[contact robustness] {case}: {value}")


# ----------------------------------------------------------------------------- problems
@cache
def grid(segments: tuple[tuple[float, float, float, float], ...], h: float = 0.02, h_far: float = 0.1):
    net, _ = clean_network(np.array(segments, dtype=float), BOX, 1e-6)
    return build_mdgrid(mesh_network(net, BOX, h, h_far, quiet=True), BOX)


def inclined_segment(angle_deg: float = 30.0, half: float = 0.25) -> tuple[tuple[float, ...], ...]:
    t = np.deg2rad(angle_deg)
    c, s = half * np.cos(t), half * np.sin(t)
    return ((0.5 - c, 0.5 - s, 0.5 + c, 0.5 + s),)


def kinked_segments(angles=(15.0, 30.0, 45.0), piece: float = 0.18) -> tuple[tuple[float, ...], ...]:
    """A polyline through the centre whose pieces have different dips, hence different
    |t_t / t_n| under the same load: slip starts on the steepest piece and spreads."""
    d = [np.array([np.cos(np.deg2rad(a)), np.sin(np.deg2rad(a))]) * piece for a in angles]
    p = np.array([0.5, 0.5]) - 0.5 * sum(d)
    out = []
    for v in d:
        out.append(tuple(float(x) for x in np.round(np.r_[p, p + v], 12)))
        p = p + v
    return tuple(out)


@cache
def operators(segments, sides: tuple[tuple[str, str], ...]):
    mdg = grid(segments)
    return build_mechanics_operators(mdg, isotropic_stiffness(MU, LAM, mdg.matrix.num_cells),
                                     mechanics_bc(mdg, dict(sides)))


ANCHORED = (("left", "traction"), ("right", "traction"), ("bottom", "fixed"), ("top", "fixed"))


def top_displacement(mdg, dx: float, dy: float) -> np.ndarray:
    v = np.zeros((mdg.matrix.num_faces, 2))
    v[mdg.side_faces("top")] = (dx, dy)
    return v.ravel()


def solve(ops, friction: float, bc_values: np.ndarray, *, scale: float = 1.0, dx_prev=None,
          options: NewtonOptions = NewtonOptions(), **params):
    cm = ContactMechanics(ops, ContactParameters(friction=friction, t_char=T_CHAR, c=scale * C0, **params))
    prev = cm.zeros() if dx_prev is None else dx_prev
    res = cm.solve_step(prev, cm.zeros(), bc_values, options=options)
    return cm, res


def fields(cm: ContactMechanics, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(jump (Nfc, 2) in m, lambda (Nfc, 2) nondimensional), local (t, n) frame."""
    sp = cm.split(x)
    return (cm.ops.jump @ sp["u_m"]).reshape(-1, 2), sp["lambda"].reshape(-1, 2)


def rel_max(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.abs(a - b).max() / max(np.abs(b).max(), 1e-300))


def check_coulomb(cm: ContactMechanics, x: np.ndarray, dx_prev: np.ndarray, friction: float,
                  tol: float = 1e-8) -> np.ndarray:
    """The complementarity conditions hold at ``x``; returns the states."""
    jump, lam = fields(cm, x)
    jump_prev, _ = fields(cm, dx_prev) if np.any(dx_prev) else (np.zeros_like(jump), None)
    slip = jump[:, 0] - jump_prev[:, 0]
    bound = friction * np.maximum(-lam[:, 1], 0.0)
    states = cm.states(x, dx_prev, cm.zeros())
    u_scale = 1.0 / cm.params.c
    assert np.all(lam[:, 1] <= tol), "tension in contact"
    assert np.all(jump[:, 1] >= -tol * u_scale), "interpenetration"
    assert np.all(np.abs(lam[:, 0]) <= bound + tol), "traction outside the Coulomb cone"
    closed = lam[:, 1] < -tol
    assert np.all(np.abs(jump[closed, 1]) <= tol * u_scale), "closed cells with a normal jump"
    sl = np.abs(slip) > tol * u_scale
    # slip only on the cone, in the direction of the traction
    assert np.allclose(np.abs(lam[sl, 0]), bound[sl], rtol=0, atol=tol)
    assert np.all(lam[sl, 0] * np.sign(slip[sl]) >= -tol)
    return states


# ----------------------------------------------------------------------------- c independence
@pytest.mark.parametrize("form", ["complementarity", "return_map"])
def test_c_independence_partial_slip(form: str) -> None:
    """c scaled by 1e-2, 1, 1e2 on a partly slipping fracture: same jump and traction (1e-6)."""
    seg = inclined_segment()
    ops = operators(seg, ANCHORED)
    bcv = top_displacement(ops.mdg, DX, DY)
    out, its = {}, {}
    for scale in (1e-2, 1.0, 1e2):
        cm, res = solve(ops, PARTIAL_SLIP_FRICTION, bcv, scale=scale, tangential_form=form)
        assert res.converged
        states = check_coulomb(cm, res.x, cm.zeros(), PARTIAL_SLIP_FRICTION)
        assert np.count_nonzero(states == STICK) > 0 and np.count_nonzero(states == SLIP) > 0
        out[scale] = fields(cm, res.x)
        its[scale] = res.iterations
    jump1, lam1 = out[1.0]
    diffs = {s: (rel_max(out[s][0], jump1), rel_max(out[s][1], lam1)) for s in (1e-2, 1e2)}
    record(f"c independence, partial slip ({form}): iterations per c scale", its)
    record(f"c independence, partial slip ({form}): rel. diff (jump, traction) vs scale 1", diffs)
    for dj, dl in diffs.values():
        assert dj <= 1e-6 and dl <= 1e-6


def test_c_independence_full_slip() -> None:
    """The whole fracture slips. Both forms agree wherever they converge; the return map
    converges for all three scales (the complementarity form at 1e2: see the test below)."""
    seg = inclined_segment()
    ops = operators(seg, ANCHORED)
    bcv = top_displacement(ops.mdg, DX, DY)
    ref = None
    its = {}
    for form, scales in (("return_map", (1e-2, 1.0, 1e2)), ("complementarity", (1e-2, 1.0))):
        for scale in scales:
            cm, res = solve(ops, FULL_SLIP_FRICTION, bcv, scale=scale, tangential_form=form)
            states = check_coulomb(cm, res.x, cm.zeros(), FULL_SLIP_FRICTION)
            assert np.all(states == SLIP)
            jump, lam = fields(cm, res.x)
            if ref is None:
                ref = (jump, lam)
            assert rel_max(jump, ref[0]) <= 1e-6 and rel_max(lam, ref[1]) <= 1e-6
            its[(form, scale)] = res.iterations
    record("c independence, full slip: iterations per (form, c scale)", its)


def test_complementarity_form_at_large_c_fails_by_name() -> None:
    """A known limitation, reported, not hidden: the (unscaled) complementarity form with
    c = 100 x default cycles between stick and slip on a fully slipping fracture, because its
    slip row carries the factor |tau| ~ c |slip|. Newton stops with the flipping cells named.
    The default form (the return map, i.e. the same row divided by max(b, |tau|)) converges
    for all c (test above)."""
    seg = inclined_segment()
    ops = operators(seg, ANCHORED)
    with pytest.raises(NewtonError, match="flipping state repeatedly") as e:
        solve(ops, FULL_SLIP_FRICTION, top_displacement(ops.mdg, DX, DY), scale=1e2,
              tangential_form="complementarity")
    record("c = 1e2, full slip, complementarity", f"NewtonError({e.value.reason}): {str(e.value)[:160]}")
    assert e.value.reason == "max_iterations" and e.value.cells.size > 0


# ----------------------------------------------------------------------------- hard cases
def test_return_map_matches_complementarity_on_partial_slip() -> None:
    seg = inclined_segment()
    ops = operators(seg, ANCHORED)
    bcv = top_displacement(ops.mdg, DX, DY)
    cm_a, a = solve(ops, PARTIAL_SLIP_FRICTION, bcv)
    cm_b, b = solve(ops, PARTIAL_SLIP_FRICTION, bcv, tangential_form="return_map")
    ja, la = fields(cm_a, a.x)
    jb, lb = fields(cm_b, b.x)
    record("return map vs complementarity (partial slip): iterations", {"complementarity": a.iterations,
                                                                       "return_map": b.iterations})
    assert rel_max(jb, ja) <= 1e-6 and rel_max(lb, la) <= 1e-6
    assert np.array_equal(cm_a.states(a.x, cm_a.zeros(), cm_a.zeros()),
                          cm_b.states(b.x, cm_b.zeros(), cm_b.zeros()))


def test_zero_friction_dirichlet_anchoring() -> None:
    """mu = 0: the tangential traction vanishes everywhere; friction off gives the same."""
    seg = inclined_segment()
    ops = operators(seg, ANCHORED)
    bcv = top_displacement(ops.mdg, DX, DY)
    cm, res = solve(ops, 0.0, bcv)
    jump, lam = fields(cm, res.x)
    cm2, res2 = solve(ops, 0.6, bcv, friction_on=False)
    jump2, lam2 = fields(cm2, res2.x)
    record("zero friction: iterations (friction 0, friction off)", (res.iterations, res2.iterations))
    assert np.abs(lam[:, 0]).max() <= 1e-12
    assert np.all(lam[:, 1] < 0) and np.abs(jump[:, 1]).max() <= 1e-12  # closed
    assert np.abs(jump[:, 0]).max() > 1e-6  # it slides
    assert rel_max(jump, jump2) <= 1e-8 and rel_max(lam, lam2) <= 1e-8


@pytest.mark.parametrize("sign", [-1.0, 1.0], ids=["compression", "tension"])
def test_near_zero_normal_traction(sign: float) -> None:
    """A through-going horizontal fracture under a normal load of 1e-6 t_char (1 Pa).

    Uniaxial strain (lateral rollers): the exact solution is uniform. Compression: closed,
    lambda = (0, -1e-6), no jump. Tension (top lifted by the same amount): open, lambda = 0,
    [u]_n = d (the lower half at rest, the upper half translated).
    """
    seg = ((0.0, 0.5, 1.0, 0.5),)
    sides = (("left", "rollers"), ("right", "rollers"), ("bottom", "fixed"), ("top", "fixed"))
    ops = operators(seg, sides)
    stress = 1.0  # Pa
    d = stress / (LAM + 2 * MU)  # top displacement that gives |sigma_yy| = 1 Pa below the fracture
    cm, res = solve(ops, 0.6, top_displacement(ops.mdg, 0.0, sign * d))
    jump, lam = fields(cm, res.x)
    states = cm.states(res.x, cm.zeros(), cm.zeros())
    record(f"near-zero normal traction ({'compression' if sign < 0 else 'tension'}): iterations",
           res.iterations)
    if sign < 0:
        assert np.all(states == STICK)
        np.testing.assert_allclose(lam[:, 1], -stress / T_CHAR, rtol=1e-8)
        assert np.abs(lam[:, 0]).max() <= 1e-10 * stress / T_CHAR
        assert np.abs(jump).max() <= 1e-10 * d
    else:
        assert np.all(states == OPEN)
        assert np.abs(lam).max() <= 1e-12 * stress / T_CHAR
        np.testing.assert_allclose(jump[:, 1], d, rtol=1e-8)
        assert np.abs(jump[:, 0]).max() <= 1e-8 * d


def test_stick_to_slip_over_load_steps() -> None:
    """Shear increased over load steps with dX_prev carried over (slip = increment per step).

    A kinked fracture (pieces dipping 15, 30 and 45 degrees). Step 0 is compression only (all
    stick: the largest |t_t / t_n| is ~0.98 < mu = 1); the shear then grows and the slip zone
    spreads from the steepest piece. Per step: Newton iterations and the number of cells that changed state relative to
    the previous step. Each converged step satisfies the Coulomb complementarity conditions.
    """
    ops = operators(kinked_segments(), ANCHORED)
    friction = 1.0
    steps = -np.linspace(0.0, 1.2e-4, 9)  # shear adding to the compression-induced shear
    cm = ContactMechanics(ops, ContactParameters(friction=friction, t_char=T_CHAR, c=C0))
    prev = cm.zeros()
    prev_states = None
    rows = []
    for k, dx in enumerate(steps):
        res = cm.solve_step(prev, cm.zeros(), top_displacement(ops.mdg, dx, DY))
        states = check_coulomb(cm, res.x, prev, friction)
        changed = 0 if prev_states is None else int(np.count_nonzero(states != prev_states))
        rows.append((k, float(dx), res.iterations, int(np.count_nonzero(states == OPEN)),
                     int(np.count_nonzero(states == STICK)), int(np.count_nonzero(states == SLIP)), changed))
        prev, prev_states = res.x, states
    print("\nstep  top dx (m)  newton  open  stick  slip  changed")
    for r in rows:
        print(f"{r[0]:4d}  {r[1]:10.2e}  {r[2]:6d}  {r[3]:4d}  {r[4]:5d}  {r[5]:4d}  {r[6]:7d}")
    record("stick -> slip: (step, newton, open, stick, slip, changed)",
           [(r[0], r[2], r[3], r[4], r[5], r[6]) for r in rows])
    assert rows[0][5] == 0 and rows[0][3] == 0  # compression only: all stick
    assert rows[-1][5] > rows[-1][4]  # most of it slips at the end
    slipping = [r[5] for r in rows]
    assert slipping == sorted(slipping)  # the slip zone only grows under monotone loading


SQUARE = ((0.3, 0.3, 0.7, 0.3), (0.7, 0.3, 0.7, 0.7), (0.7, 0.7, 0.3, 0.7), (0.3, 0.7, 0.3, 0.3))
ALL_TRACTION = tuple((s, "traction") for s in ("left", "right", "bottom", "top"))


def test_floating_block_held_by_contact() -> None:
    """A block cut out by four fractures, pure traction boundaries, compression plus shear.

    The outer block's rigid modes are removed by the constraints (multipliers zero for a
    balanced load); the inner block is held by contact only: closed and stuck by friction
    (|t_t / t_n| = 0.2 < 0.6). Exact: uniform stress, t = sigma n in the local frame, no jump.
    """
    ops = operators(SQUARE, ALL_TRACTION)
    mdg = ops.mdg
    blocks = floating_blocks(mdg)
    assert blocks.size == 1
    sigma = np.array([[-5.0e6, 1.0e6], [1.0e6, -5.0e6]])
    outer = np.flatnonzero((mdg.face_side >= 0) & (mdg.face_side < 4))
    load = traction_load(mdg, (sigma[0, 0], sigma[1, 1], sigma[0, 1]), outer)
    cm, res = solve(ops, 0.6, load.ravel())
    jump, lam = fields(cm, res.x)
    states = cm.states(res.x, cm.zeros(), cm.zeros())
    fr = mdg.fracture
    traction = fr.normals @ sigma  # sigma n (sigma symmetric)
    exact = np.column_stack([np.sum(fr.tangents * traction, axis=1), np.sum(fr.normals * traction, axis=1)])
    record("floating block under compression + shear: iterations", res.iterations)
    assert res.converged and np.all(states == STICK)
    np.testing.assert_allclose(lam, exact / T_CHAR, rtol=0, atol=1e-8)
    assert np.abs(jump).max() <= 1e-8 / C0
    assert np.abs(cm.split(res.x)["rigid"]).max() <= 1e-8  # balanced load


@pytest.mark.parametrize("friction", [0.1, 0.0])
def test_floating_block_slipping(friction: float) -> None:
    """The same block with friction below |t_t / t_n| = 0.2 (and frictionless): it slides and
    rotates in its hole, held only by normal contact; Newton still converges."""
    ops = operators(SQUARE, ALL_TRACTION)
    mdg = ops.mdg
    outer = np.flatnonzero((mdg.face_side >= 0) & (mdg.face_side < 4))
    load = traction_load(mdg, (-5.0e6, -5.0e6, 1.0e6), outer)
    cm, res = solve(ops, friction, load.ravel())
    states = check_coulomb(cm, res.x, cm.zeros(), friction)
    counts = tuple(int(np.count_nonzero(states == k)) for k in (OPEN, STICK, SLIP))
    # The translation multipliers vanish. The rotation multiplier does not, exactly: with a
    # non-uniform stress the weak-symmetry MPSA balances angular momentum only up to the
    # discretization error, and the multiplier takes up that defect (measured: ~1e-6 of the
    # boundary load, not growing under refinement; zero for uniform stress, see above).
    mult = cm.split(res.x)["rigid"]
    defect = np.abs(ops.rigid.T @ mult * T_CHAR).sum() / np.abs(load).sum()
    record(f"floating block, friction {friction}: iterations, (open, stick, slip), rotation defect",
           (res.iterations, counts, f"{defect:.1e}"))
    assert res.converged and counts[2] > 0
    assert np.abs(mult[:2]).max() <= 1e-8 and defect <= 1e-4


def test_floating_block_without_contact_is_named() -> None:
    ops = operators(SQUARE, ALL_TRACTION)
    block = int(floating_blocks(ops.mdg)[0])
    with pytest.raises(MechanicsSetupError, match=rf"blocks \[{block}\].*float") as e:
        ContactMechanics(ops, ContactParameters(contact=False, t_char=T_CHAR, c=C0))
    record("floating block without contact", f"MechanicsSetupError: {e.value}")
