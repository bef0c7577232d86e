"""The registry of hard cases (VERIFICATION §5 and beyond; issue 9) and their runner.

Each :class:`HardCase` is a small scene (nested tables, as TOML gives them; coarse meshes, a
second or so to solve) together with what it runs (the scene's ``[initialization]``: the fixed
point or the naive method, schedules, pseudo time steps), the solver feature it relies on and
the outcome it must have: ``"converges"`` (to a state that satisfies the contact conditions,
:func:`refstate_dfm.equations.contact_conditions.check_contact_conditions`) or a documented,
specific failure whose message names the cause. Cases with ``variants`` solve the scene once
per variant and require the same answer (c from 1e-2 to 1e2 times its default, pseudo time
steps from 1 s to 1000 years).

``run_hard_case(name, **overrides)`` runs one case and returns a :class:`HardCaseResult`: the
outcome, the initializer and Newton iterations, the pseudo-time-step cuts, the contact-state
flips, frozen cells, the mesh's minimum angle, the largest contact-condition violation and the
seconds. ``tests/hard/`` and ``refstate-dfm study robustness`` both use this registry, so the
robustness report shows exactly what the tests assert.
"""
from __future__ import annotations

import copy
import math
import re
import time
from collections.abc import Callable, Mapping
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from ..data import synthetic_salt_cove_tables
from ..equations.contact_conditions import DEFAULT_TOL, REACTION_TOL, ContactCheck, check_contact_conditions

#: The solver features a case may rely on (what holds it), with one line each for the report.
FEATURES: dict[str, str] = {
    "line_search": "Armijo backtracking in Newton (solver.line_search)",
    "step_cutting": "pseudo-time-step cutting/growth in the initializer (initialization.max_step_cuts, step_growth)",
    "load_ramp": "load ramping of a failed step (Parameters.load_factor)",
    "cycling_guard": "state-cycling guard: freeze flipping cells, verify, release after a stall "
                     "(solver.freeze_after, solver.release_after)",
    "return_map": "the return-map tangential form (solver.tangential_form)",
    "scaling": "nondimensional unknowns, row equilibration (model.newton_scaling), Newton's round-off floor",
    "rigid_modes": "rigid-mode Lagrange multipliers for traction boundaries",
    "floating_block_detection": "detection of blocks cut out by fractures (equations.mechanics.floating_blocks)",
    "initial_guess": "the closed start lambda = (0, -1) from a stress-free state",
    "equilibrium_check": "the per-block admissibility check (equations/equilibrium.py) after a Newton failure",
    "at_rest_check": "the initializer's stopping rule: max-norm increment and the at-rest residual of G at X0",
    "none": "nothing special: the plain semi-smooth Newton and fixed point",
}


@dataclass(frozen=True)
class Expect:
    """An expected outcome: ``"converges"``, ``"stops"`` (the initializer returns
    ``converged = False``; ``error`` is the Newton failure reason, e.g. ``"cycling"``, or
    ``"max_iterations"`` for the initializer's own limit) or ``"raises"`` (``error`` is the
    exception class name). ``match`` is a regular expression the message must contain: the cause."""

    outcome: str = "converges"
    error: str | None = None
    match: str | None = None

    def __post_init__(self) -> None:
        if self.outcome not in ("converges", "stops", "raises"):
            raise ValueError(f"unknown expected outcome {self.outcome!r}")

    def describe(self) -> str:
        if self.outcome == "converges":
            return "converges"
        verb = "stops" if self.outcome == "stops" else "raises"
        return f"{verb} {self.error}" + (f" /{self.match}/" if self.match else "")


CheckFn = Callable[[Any, Any], tuple[bool, str, dict[str, Any]]]


@dataclass(frozen=True)
class HardCase:
    """One named hard case (see the module docstring)."""

    name: str
    title: str  # what it is
    why: str  # why it is hard
    scene: Mapping[str, Any]  # nested tables (TOML layout)
    feature: str  # the solver feature that holds it (a key of FEATURES)
    expect: Expect = Expect()
    variants: tuple[tuple[str, Mapping[str, Any]], ...] = ()  # (label, dotted overrides): same answer
    same_answer_tol: float = 1e-6
    check: CheckFn | None = None  # case-specific assertion on (model, init): (passed, text, values)
    regression: bool = False  # found by the property sweep

    def __post_init__(self) -> None:
        if self.feature not in FEATURES:
            raise ValueError(f"case {self.name}: unknown feature {self.feature!r}")


@dataclass
class HardCaseResult:
    """What :func:`run_hard_case` measured (JSON-serialisable via :meth:`to_dict`)."""

    name: str
    feature: str
    expected: str
    outcome: str  # "converged", "stopped", "raised"
    error: str | None  # Newton reason / initializer stop / exception class
    message: str
    as_expected: bool
    initializer_iterations: int
    newton_iterations: list[int]
    cuts: int
    flips: int
    frozen: int
    min_angle_deg: float | None
    contact_violation: float | None  # max over the final state (nondimensional); None if not evaluated
    worst_cells: list[tuple[int, str, float]]
    seconds: float
    values: dict[str, Any] = field(default_factory=dict)  # case-specific measurements
    notes: list[str] = field(default_factory=list)  # why as_expected is false, if it is

    @property
    def converged(self) -> bool:
        return self.outcome == "converged"

    @property
    def newton_total(self) -> int:
        return int(sum(self.newton_iterations))

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["converged"] = self.converged
        d["newton_total"] = self.newton_total
        return _jsonable(d)

    def line(self) -> str:
        v = "-" if self.contact_violation is None else f"{self.contact_violation:.1e}"
        return (f"[hard case] {self.name}: {self.outcome}{'' if self.error is None else ' (' + self.error + ')'}"
                f", expected {self.expected}: {'ok' if self.as_expected else 'NOT AS EXPECTED'}; "
                f"initializer {self.initializer_iterations}, Newton {self.newton_iterations}, cuts {self.cuts}, "
                f"flips {self.flips}, frozen {self.frozen}, violation {v}, min angle "
                f"{'-' if self.min_angle_deg is None else f'{self.min_angle_deg:.2f}'}, {self.seconds:.2f} s"
                + (f"; {'; '.join(self.notes)}" if self.notes else ""))


def _jsonable(v: Any) -> Any:
    if isinstance(v, dict):
        return {str(k): _jsonable(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_jsonable(x) for x in v]
    if isinstance(v, np.ndarray):
        return _jsonable(v.tolist())
    if isinstance(v, (np.integer,)):
        return int(v)
    if isinstance(v, (np.floating, float)):
        x = float(v)
        return x if math.isfinite(x) else str(x)
    return v


# ============================================================================ scenes
def merge(base: Mapping[str, Any], *updates: Mapping[str, Any]) -> dict[str, Any]:
    """Deep merge of nested tables (later wins); lists are replaced."""
    out = copy.deepcopy(dict(base))
    for up in updates:
        for k, v in up.items():
            if isinstance(v, Mapping) and isinstance(out.get(k), Mapping):
                out[k] = merge(out[k], v)
            else:
                out[k] = copy.deepcopy(v)
    return out


#: 10 m box, mechanics with friction only, constant compressive background stress, traction sides
MECH = {
    "domain": {"box": [0.0, 0.0, 10.0, 10.0]},
    "mesh": {"h_fracture": 0.5, "h_far": 2.0},
    "effects": {"flow": False, "gravity": False, "dilation": False},
    "rock": {"shear_modulus": 1.0e9, "lame_lambda": 1.0e9},
    "fracture": {"friction": 0.5},
    "loads": {"stress": [-1.0e6, -2.0e6, 0.0], "lithostatic": False, "hydrostatic": False},
    "boundary": {"mechanics": "traction"},
}


def _inclined(angle_deg: float = 30.0, half: float = 0.25, centre=(0.5, 0.5)) -> list[float]:
    t = math.radians(angle_deg)
    c, s = half * math.cos(t), half * math.sin(t)
    return [round(centre[0] - c, 12), round(centre[1] - s, 12), round(centre[0] + c, 12), round(centre[1] + s, 12)]


#: unit square (the paper's rock), bottom fixed, top displaced by (1e-4, -1e-4) m: compression
#: and shear; lateral sides traction-free; an interior fracture of length 0.5 at 30 degrees
#: (docs/contact_mechanics.md §6.2 at scene level)
SHEAR = {
    "domain": {"box": [0.0, 0.0, 1.0, 1.0]},
    "mesh": {"h_fracture": 0.02, "h_far": 0.1},
    "fractures": {"segments": [_inclined()]},
    "effects": {"flow": False, "gravity": False, "dilation": False},
    "loads": {"lithostatic": False, "hydrostatic": False},
    "boundary": {"mechanics": "traction", "bottom": {"mechanics": "fixed"},
                 "top": {"mechanics": {"displacement": [1.0e-4, -1.0e-4]}}},
}

#: unit square with an X, poromechanics, pressure drop left to right (examples/scenes/x_intersection.toml, coarser)
FLOW = {
    "domain": {"box": [0.0, 0.0, 1.0, 1.0]},
    "fractures": {"segments": [[0.2, 0.2, 0.8, 0.8], [0.2, 0.8, 0.8, 0.2]]},
    "mesh": {"h_fracture": 0.05, "h_far": 0.2},
    "effects": {"gravity": False},
    "rock": {"shear_modulus": 1.0e9, "lame_lambda": 1.0e9, "permeability": 1.0e-14},
    "loads": {"stress": [-1.0e6, -1.0e6, 0.0], "lithostatic": False, "hydrostatic": False},
    "boundary": {"mechanics": "traction", "flow": "no_flow",
                 "left": {"flow": {"pressure": 2.0e5}}, "right": {"flow": {"pressure": 1.0e5}}},
}

#: 100 m box at 3000-3100 m depth: gravity, lithostatic stress, hydrostatic pressure (tests/test_initializer.py)
DEEP = {
    "domain": {"box": [0.0, -3100.0, 100.0, -3000.0]},
    "fractures": {"segments": [[30.0, -3060.0, 70.0, -3040.0], [50.0, -3072.0, 52.0, -3028.0]]},
    "mesh": {"h_fracture": 4.0, "h_far": 15.0},
    "loads": {"hydrostatic_datum": -3000.0},
}

SQUARE = [[3.0, 3.0, 7.0, 3.0], [7.0, 3.0, 7.0, 7.0], [7.0, 7.0, 3.0, 7.0], [3.0, 7.0, 3.0, 3.0]]


# ============================================================================ case checks
def _first(init) -> Any:
    return init.history[0] if init.history else None


def _check_near_zero(model, init):
    f = model.fields(init.reference)
    lam_n = f["traction"][:, 1] / model.params.t_char
    exact = -1.0 / model.params.t_char  # sigma_yy = -1 Pa on a horizontal fracture
    err = float(np.abs(lam_n / exact - 1.0).max())
    closed = bool(np.all(f["contact_state"] > 0))
    # to Newton's tolerance (the residual of the scaled contact rows is lambda's error in t_char):
    # a direct solve's last step is exact (8e-9 rel.), an inexact one only to its forcing term (2e-5)
    ok = closed and err * abs(exact) <= model.scene.solver.newton_tolerance
    return ok, f"lambda_n = -1e-6 t_char to rel. {err:.1e}, all closed: {closed}", {"lambda_n_rel_error": err}


def _check_zero_friction(model, init):
    f = model.fields(init.reference)
    lt = float(np.abs(f["traction"][:, 0]).max() / model.params.t_char)
    slip1 = _first(init).slip
    ok = lt <= 1e-12 and slip1 > 0
    return ok, f"max |lambda_t| {lt:.1e} (<= 1e-12), slipping cells in iteration 1: {slip1}", \
        {"max_lambda_t": lt, "slip_first_iteration": slip1}


def _check_floating_block(model, init):
    from ..equations.mechanics import floating_blocks

    blocks = floating_blocks(model.mdg).tolist()
    slip1 = _first(init).slip
    ok = len(blocks) == 1 and slip1 > 0
    return ok, f"floating blocks {blocks}, slipping cells in iteration 1: {slip1}", \
        {"floating_blocks": blocks, "slip_first_iteration": slip1}


def _check_aperture(model, init):
    f = model.fields(init.reference)
    a_res = model.params.residual_aperture
    err = float(np.abs(f["aperture_hydr"] - a_res).max())
    return err == 0.0, f"a_hydr = a_res = {a_res:g} m on every fracture cell (max diff {err:.1e})", \
        {"aperture_hydr_max_diff": err}


def _check_small_angle(model, init):
    angle = float(model.mdg.summary()["min_angle_deg"])
    h = model.mdg.fracture.cell_volumes
    ok = angle < 6.0
    return ok, f"mesh min angle {angle:.2f} deg (< 6), fracture cells {h.min():.3f}-{h.max():.3f} m", \
        {"min_angle_deg": angle, "min_fracture_cell": float(h.min())}


def _check_zones(kind: str) -> CheckFn:
    def check(model, init):
        zones = model.scene.rock.zones
        vals = [getattr(z, kind) for z in zones] + [getattr(model.scene.rock, kind)]
        vals = [v for v in vals if v is not None]
        contrast = max(vals) / min(vals)
        ok = contrast >= 1e8 * (1 - 1e-12)
        return ok, f"{kind} contrast {contrast:.1e}", {f"{kind}_contrast": contrast}

    return check


def _check_schedule(values: list[float]) -> CheckFn:
    def check(model, init):
        used = [r.parameters.get("fracture.friction") for r in init.history]
        ok = used[: len(values)] == values and all(v == values[-1] for v in used[len(values):])
        return ok, f"friction per iteration {used}", {"friction_per_iteration": used}

    return check


def _check_boundary_end(model, init):
    ends = int(model.mdg.fracture.boundary_ends.size)
    return ends >= 1, f"fracture ends on the boundary: {ends}", {"boundary_ends": ends}


def _check_all_arms_slip(model, init):
    fr = model.mdg.fracture
    first = _first(init)
    f = model.fields(init.reference)
    lam = f["traction"] / model.params.t_char
    bound = model.params.friction * np.maximum(-lam[:, 1], 0.0)
    on_cone = float(np.abs(np.abs(lam[:, 0]) - bound).max())
    # arms: the fracture cells of each polyline on either side of the intersection node
    centre = fr.nodes[int(np.argmax(fr.node_degree))]
    arms = {}
    for pl in np.unique(fr.polyline):
        cells = np.flatnonzero(fr.polyline == pl)
        side = np.sign((fr.cell_centers[cells] - centre) @ fr.tangents[cells[0]])
        for s in (-1.0, 1.0):
            if np.any(side == s):
                arms[(int(pl), s)] = cells[side == s]
    ok = first.slip == fr.num_cells and len(arms) == 4 and all(a.size for a in arms.values()) and on_cone <= 1e-8
    return ok, (f"iteration 1: {first.slip}/{fr.num_cells} cells slip (arms of "
                f"{[int(a.size) for a in arms.values()]} cells); final |lambda_t| on the cone to {on_cone:.1e}"), \
        {"slip_first_iteration": first.slip, "fracture_cells": fr.num_cells, "on_cone": on_cone,
         "arm_cells": [int(a.size) for a in arms.values()]}


def _check_open_dominated(model, init) -> tuple[bool, str, dict[str, Any]]:
    """The regime is what the case claims: at least a fifth of the fracture cells open at X0."""
    states = model.contact_states(np.zeros(model.unknowns.total), np.zeros(model.unknowns.total),
                                  init.reference, model.params)
    n_open = int(np.count_nonzero(states == 0))
    ok = n_open >= 0.2 * states.size
    return ok, "" if ok else f"only {n_open} of {states.size} fracture cells open", {
        "open_cells": n_open, "fracture_cells": int(states.size)}


#: the demo scene's tables with the synthetic network (refstate_dfm.data)
_SYNTHETIC_SALT_COVE = synthetic_salt_cove_tables()

# ============================================================================ the registry
_FIVE = math.radians(5.0)
_SCHEDULE = [0.6, 0.0, 1.0, 0.05, 0.6]

_CASES: list[HardCase] = [
    HardCase(
        "stick_slip_cycling",
        "complementarity form with c = 100 x default on a fully slipping fracture (friction 0.21), "
        "cycling guard on (freeze after 3 changes)",
        "the slip row carries |tau| ~ c |slip|: Newton cycles stick<->slip on most cells; no "
        "consistent frozen state exists, so the guard must stop and name the cells and their states "
        "(1 step cut and 25 Newton iterations instead of 6 and 50 keep the case fast; neither more cuts "
        "nor more iterations remove the cycling)",
        merge(SHEAR, {"fracture": {"friction": 0.21},
                      "solver": {"tangential_form": "complementarity", "contact_constant_scale": 100.0,
                                 "freeze_after": 3, "max_newton_iterations": 25},
                      "initialization": {"max_step_cuts": 1}}),
        "cycling_guard",
        Expect("stops", "cycling", r"cell \d+: (stick|slip|open)>"),
    ),
    HardCase(
        "stick_slip_cycling_unguarded",
        "the same cycling configuration without the guard (solver.freeze_after = 0)",
        "without the guard Newton runs to max_iterations; it must still name the flipping cells",
        merge(SHEAR, {"fracture": {"friction": 0.21},
                      "solver": {"tangential_form": "complementarity", "contact_constant_scale": 100.0,
                                 "freeze_after": 0, "max_newton_iterations": 25},
                      "initialization": {"max_step_cuts": 1}}),
        "none",
        Expect("stops", "max_iterations", r"flipping state repeatedly: \[\d+"),
    ),
    HardCase(
        "c_scale_range",
        "the numerical constant c at 1e-2, 1 and 1e2 times its default, partial slip (friction 0.27)",
        "c weighs the jump against the traction in the complementarity functions; the answer "
        "must not depend on it (only iteration counts may change)",
        merge(SHEAR, {"fracture": {"friction": 0.27}}),
        "scaling",
        variants=(("c x 1e-2", {"solver.contact_constant_scale": 1e-2}),
                  ("c x 1", {"solver.contact_constant_scale": 1.0}),
                  ("c x 1e2", {"solver.contact_constant_scale": 1e2})),
    ),
    HardCase(
        "near_zero_normal_traction",
        "a horizontal interior fracture under a normal traction of -1 Pa (1e-6 t_char), sxx = -1 MPa",
        "the state sits 1e-6 from the open/closed switch; open_tol and the state test are 1e-10",
        merge(MECH, {"fractures": {"segments": [[2.0, 5.0, 8.0, 5.0]]},
                     "loads": {"stress": [-1.0e6, -1.0, 0.0]}}),
        "initial_guess",
        check=_check_near_zero,
    ),
    HardCase(
        "zero_friction",
        "an interior inclined fracture with friction 0 under traction boundaries",
        "no friction bound: the tangential row is lambda_t = 0 on a closed fracture that slides freely",
        merge(MECH, {"fractures": {"segments": [[3.0, 3.0, 7.0, 6.0]]}, "fracture": {"friction": 0.0}}),
        "rigid_modes",
        check=_check_zero_friction,
    ),
    HardCase(
        "zero_friction_through_going",
        "a fracture through the whole box with friction 0 under traction boundaries and shear on it",
        "no static equilibrium exists: the two blocks slide without bound; the initializer must say so "
        "after the first Newton failure, naming the blocks and their polylines, without step cuts "
        "(before: 'cycling' after 1 cut, naming cells only)",
        merge(MECH, {"fractures": {"segments": [[0.0, 3.0, 10.0, 7.0]]}, "fracture": {"friction": 0.0},
                     "solver": {"max_newton_iterations": 25}, "initialization": {"max_step_cuts": 1}}),
        "equilibrium_check",
        Expect("stops", "no_equilibrium", r"block \d+ \(bounded by polylines \[0\].*cannot be held"),
    ),
    HardCase(
        "floating_block",
        "a block cut out by four fractures, traction on all sides, compression + shear, friction 0.1 (it slips)",
        "the block touches no boundary: only contact holds it; slipping, it can rotate in its hole",
        merge(MECH, {"fractures": {"segments": SQUARE}, "fracture": {"friction": 0.1},
                     "loads": {"stress": [-5.0e6, -5.0e6, 1.0e6]}}),
        "initial_guess",
        check=_check_floating_block,
    ),
    HardCase(
        "floating_block_contact_off",
        "the floating block with contact switched off (traction-free fractures)",
        "nothing holds the block: the system is singular; the setup must be rejected naming the block",
        merge(MECH, {"fractures": {"segments": SQUARE},
                     "effects": {"contact": False, "friction": False}}),
        "floating_block_detection",
        Expect("raises", "MechanicsSetupError", r"blocks \[1\].*float"),
    ),
    HardCase(
        "fractures_outside_box",
        "contact requested, but the only segment lies outside the box (cleaning drops it)",
        "the scene is valid as text; only after cleaning is there nothing for contact to act on "
        "(found by the property sweep as its most frequent non-converging input)",
        merge(MECH, {"fractures": {"segments": [[2.0, 10.5, 8.0, 11.0]]}}),
        "none",
        Expect("raises", "SceneError", r"contact = true needs fractures"),
    ),
    HardCase(
        "residual_aperture_tiny",
        "poromechanics on the X with residual aperture 1e-7 m",
        "the interface conductance 2 kappa/a_res and the cubic law span 1e-21..1e7: scaling of v_m and rows",
        merge(FLOW, {"fracture": {"residual_aperture": 1.0e-7}}),
        "scaling",
        check=_check_aperture,
    ),
    HardCase(
        "small_angle_intersection",
        "two fractures meeting at 5 degrees at a common end point, h_fracture 0.25 m (tiny cells at the junction)",
        "slivers: a minimum mesh angle of ~5 degrees and cells much smaller than h near the junction",
        merge(MECH, {"fractures": {"segments": [[1.0, 5.0, 9.0, 5.0],
                                                [1.0, 5.0, round(1.0 + 8.0 * math.cos(_FIVE), 12),
                                                 round(5.0 + 8.0 * math.sin(_FIVE), 12)]]},
                     "mesh": {"h_fracture": 0.25}}),
        "none",
        check=_check_small_angle,
    ),
    HardCase(
        "stiffness_contrast_1e8",
        "a stiff band (shear modulus and lambda 1e8 times larger, 1e17 Pa) across the box and the fracture",
        "MPSA with a 1e8 jump of the moduli inside the fracture's neighbourhood; c and u_char "
        "come from [rock], the band deforms 1e8 times less",
        merge(MECH, {"fractures": {"segments": [[3.0, 3.0, 7.0, 6.0]]},
                     "rock": {"zones": [{"box": [0.0, 4.0, 10.0, 6.0], "shear_modulus": 1.0e17,
                                         "lame_lambda": 1.0e17}]}}),
        "scaling",
        check=_check_zones("shear_modulus"),
    ),
    HardCase(
        "soft_zone_1e8",
        "a soft band (shear modulus and lambda 10 Pa) in rock of 1 GPa across the fracture; loads of "
        "1-2 mPa and t_char = 1 mPa so that the strains stay small (1e-4 in the band)",
        "u_char and c come from [rock]: displacements in the band are ~1e8 u_char, so round-off in "
        "the scaled increments is ~1e-8 x that; the scaled residual stalls at ~2e-9 and the increment "
        "never reaches the tolerance (step cuts do not help: measured 17 cuts, 97 s, the same stall; "
        "here max_step_cuts = 0 keeps the case at 8 s)",
        merge(MECH, {"fractures": {"segments": [[3.0, 3.0, 7.0, 6.0]]},
                     "rock": {"zones": [{"box": [0.0, 4.0, 10.0, 6.0], "shear_modulus": 10.0,
                                         "lame_lambda": 10.0}]},
                     "loads": {"stress": [-1.0e-3, -2.0e-3, 0.0]},
                     "solver": {"characteristic_traction": 1.0e-3},
                     "initialization": {"max_step_cuts": 0}}),
        "scaling",
        check=_check_zones("shear_modulus"),
    ),
    HardCase(
        "permeability_contrast_1e8",
        "poromechanics on the X with a low-permeability zone (1e-22 m^2 against 1e-14 m^2)",
        "MPFA with a 1e8 jump of K; the row scaling must keep both zones' mass balances",
        merge(FLOW, {"rock": {"zones": [{"box": [0.4, 0.0, 0.6, 1.0], "permeability": 1.0e-22}]}}),
        "scaling",
        check=_check_zones("permeability"),
    ),
    HardCase(
        "large_load_naive",
        "the naive method with a large instantaneous load: sigma = (-100, -300, 80) MPa on an X and a "
        "T, friction 0.3, dilation, from the stress-free state",
        "the load is applied at once: a long Newton path through slip and dilation from lambda = (0, -1)",
        merge(FLOW, {"fractures": {"segments": [[0.2, 0.2, 0.8, 0.8], [0.2, 0.8, 0.8, 0.2], [0.1, 0.5, 0.45, 0.5]]},
                     "effects": {"dilation": True}, "fracture": {"friction": 0.3},
                     "loads": {"stress": [-100.0e6, -300.0e6, 80.0e6]},
                     "initialization": {"method": "naive"}}),
        "return_map",
    ),
    HardCase(
        "friction_schedule_jump",
        f"a friction schedule that jumps: {_SCHEDULE} (then 0.6 holds), deep scene with gravity and flow",
        "each jump moves the state across the Coulomb cone: all cells switch stick/slip in one iteration",
        merge(DEEP, {"initialization": {"schedule": {"fracture.friction": _SCHEDULE}}}),
        "none",
        check=_check_schedule(_SCHEDULE),
    ),
    HardCase(
        "pseudo_time_step_range",
        "pseudo time steps of 1 s, 1 year and 1000 years on the X with a pressure drop (K = 1e-13 m^2)",
        "with 1 s (about the slowest pressure-diffusion time of the box) the fixed point marches "
        "to the steady pressure over many steps; with 1000 years each step is one stiff jump",
        merge(FLOW, {"rock": {"permeability": 1.0e-13}, "initialization": {"max_iterations": 60}}),
        "none",
        variants=(("1 s", {"initialization.pseudo_time_step": 1.0}),
                  ("1 year", {"initialization.pseudo_time_step": 31557600.0}),
                  ("1000 years", {"initialization.pseudo_time_step": 31557600000.0})),
    ),
    HardCase(
        "false_convergence_small_step",
        "unfractured deep box, no-flow sides, no improved first guess, pseudo time step 1e-4 s",
        "the increment shrinks with the step and one Newton iteration solves any near-linear step: "
        "the paper's increment criterion alone accepted X0 after 2 iterations with p0 44 MPa off "
        "hydrostatic (a forward run then moved p by 16 MPa); the at-rest residual (steady row "
        "scaling) of that X0 is 4.6, far above the Newton tolerance",
        merge(DEEP, {"fractures": {"segments": []}, "boundary": {"flow": "no_flow"},
                     "initialization": {"pseudo_time_step": 1.0e-4, "improved_first_guess": False}}),
        "at_rest_check",
        Expect("stops", "max_iterations", r"X0 is not at rest: scaled residual"),
    ),
    HardCase(
        "fracture_touching_boundary",
        "poromechanics with a fracture from the left side into the interior",
        "the fracture end on the boundary: split boundary nodes, Dirichlet fracture pressure at the end",
        merge(FLOW, {"fractures": {"segments": [[0.0, 0.3, 0.6, 0.7]]}}),
        "none",
        check=_check_boundary_end,
    ),
    HardCase(
        "x_all_arms_slipping",
        "an X of two fractures, friction 0.1, sigma = (-1, -3, 0) MPa: all four arms slip",
        "slip on both fractures through the intersection node (4 node copies), every cell on the cone",
        merge(MECH, {"fractures": {"segments": [[2.0, 2.0, 8.0, 8.0], [2.0, 8.0, 8.0, 2.0]]},
                     "fracture": {"friction": 0.1}, "loads": {"stress": [-1.0e6, -3.0e6, 0.0]}}),
        "return_map",
        check=_check_all_arms_slip,
    ),
    HardCase(
        "open_dominated",
        "the Salt Cove demo scene (1 km block at 3-4 km depth) with the embedded synthetic network at "
        "2 m / 60 m and the pore pressure hydrostatic from the surface (loads.hydrostatic_datum = 0)",
        "the pore pressure exceeds the horizontal stress: about a quarter of the fracture cells open "
        "and the open/closed boundary moves through the first step's iterations. The guard freezes 10 "
        "cells in branches without a root: Newton repeats an exact 10-iteration cycle (residual "
        "0.11-0.20); only the release after the stall lets it converge (33 Newton iterations with "
        "pardiso, released in the 28th; SuperLU's path converges in 6 with 3 frozen cells verified)",
        merge(_SYNTHETIC_SALT_COVE, {"mesh": {"h_fracture": 2.0, "h_far": 60.0},
                                     "loads": {"hydrostatic_datum": 0.0}}),
        "cycling_guard",
        check=_check_open_dominated,
    ),
]

#: name -> case (insertion order: the report's order)
CASES: dict[str, HardCase] = {c.name: c for c in _CASES}


def register(case: HardCase) -> None:
    """Add a case (e.g. a regression found by the property sweep)."""
    if case.name in CASES:
        raise ValueError(f"hard case {case.name!r} exists")
    CASES[case.name] = case


# ============================================================================ the runner
_REASON = re.compile(r"newton_failed \((\w+)\)")


@dataclass
class _Run:
    label: str
    outcome: str
    error: str | None
    message: str
    model: Any = None
    init: Any = None
    check: ContactCheck | None = None
    seconds: float = 0.0


def _run_scene(tables: Mapping[str, Any], overrides: Mapping[str, Any], label: str) -> _Run:
    from ..initialization.fixed_point import parameters_at
    from ..model import build
    from ..scene import scene_from_dict

    t0 = time.perf_counter()
    model = init = None
    try:
        scene = scene_from_dict(tables, overrides=dict(overrides))
        model = build(scene)
        init = model.initialize()
    except Exception as e:  # noqa: BLE001 - every failure is recorded by class and message
        return _Run(label, "raised", type(e).__name__, " ".join(str(e).split()), model, init,
                    seconds=time.perf_counter() - t0)
    params = parameters_at(model, dict(model.scene.initialization.schedule), max(len(init.history), 1))
    check = check_contact_conditions(model, init.reference, params=params)
    if init.converged:
        out = _Run(label, "converged", None, init.stop_reason, model, init, check)
    else:
        m = _REASON.match(init.stop_reason)
        reason = m.group(1) if m else init.stop_reason.split(":", 1)[0]
        out = _Run(label, "stopped", reason, init.stop_reason, model, init, check)
    out.seconds = time.perf_counter() - t0
    return out


def _counts(init) -> tuple[int, list[int], int, int, int]:
    if init is None:
        return 0, [], 0, 0, 0
    h = init.history
    return (len(h), [r.newton_iterations for r in h], int(sum(r.cuts for r in h)),
            int(sum(r.flips for r in h)), int(max((r.frozen for r in h), default=0)))


def _compare(a: _Run, b: _Run) -> dict[str, float]:
    """Largest differences of b's answer from a's per field, nondimensional: relative to a's max
    norm, but never below the model's unit (u_char = 1/c at the default c for displacements
    and jumps, t_char for tractions and pressures), so that round-off-sized fields do not count."""
    fa, fb = a.model.fields(a.init.reference), b.model.fields(b.init.reference)
    p = a.model.params
    u_unit = a.model.scene.solver.contact_constant_scale / p.c
    units = {"displacement": u_unit, "jump": u_unit, "traction": p.t_char, "pressure": p.t_char,
             "fracture_pressure": p.t_char}
    out = {}
    for k, unit in units.items():
        if k in fa and k in fb:
            scale = max(float(np.abs(fa[k]).max()), unit)
            out[k] = float(np.abs(fb[k] - fa[k]).max() / scale)
    return out


def _matches(expect: Expect, run: _Run) -> tuple[bool, str]:
    if expect.outcome == "converges":
        ok = run.outcome == "converged"
        return ok, "" if ok else f"expected to converge: {run.message[:300]}"
    want = "stopped" if expect.outcome == "stops" else "raised"
    if run.outcome != want or run.error != expect.error:
        return False, f"expected {expect.describe()}, got {run.outcome} ({run.error}): {run.message[:300]}"
    if expect.match and not re.search(expect.match, run.message):
        return False, f"message does not name the cause /{expect.match}/: {run.message[:300]}"
    return True, ""


def run_hard_case(name: str, tol: float = DEFAULT_TOL, **overrides: Any) -> HardCaseResult:
    """Run the hard case ``name`` (dotted scene ``overrides`` on top, e.g.
    ``**{"mesh.h_fracture": 0.3}``) and measure it; never raises for the case's own failures."""
    if name not in CASES:
        raise KeyError(f"unknown hard case {name!r}; known: {', '.join(CASES)}")
    return run_case(CASES[name], tol, **overrides)


def run_case(case: HardCase, tol: float = DEFAULT_TOL, **overrides: Any) -> HardCaseResult:
    """Run and measure ``case`` (registered or not); see :func:`run_hard_case`."""
    name = case.name
    t0 = time.perf_counter()
    runs: list[_Run] = []
    for label, ov in case.variants or (("", {}),):
        runs.append(_run_scene(case.scene, {**ov, **overrides}, label))
        if runs[-1].outcome != "converged":
            break
    last = next((r for r in runs if r.outcome != "converged"), runs[-1])
    ok, why = _matches(case.expect, last)
    notes = [why] if why else []
    values: dict[str, Any] = {}
    iters, newton, cuts, flips, frozen = 0, [], 0, 0, 0
    for r in runs:
        n, nw, c, f, z = _counts(r.init)
        iters, cuts, flips, frozen = iters + n, cuts + c, flips + f, max(frozen, z)
        newton.extend(nw)
        failure = getattr(r.init, "failure", None) if r.outcome == "stopped" else None
        if failure is not None:  # the failed step is not in the history: it is kept with the failure
            f_flips = int(sum(h.changed.size for h in failure.history))
            cuts += r.init.failure_cuts
            flips += f_flips
            newton.append(len(failure.history))
            values["failed_step_cuts"] = r.init.failure_cuts
            values["failed_step_newton_iterations"] = len(failure.history)
            values["failed_step_flips"] = f_flips
            values["failed_step_cells_named"] = int(failure.cells.size)
        if case.variants:
            values.setdefault("variants", {})[r.label] = {
                "outcome": r.outcome, "initializer_iterations": n, "newton_iterations": nw, "cuts": c,
                "flips": f, "seconds": round(r.seconds, 3)}
    violation, worst = None, []
    converged = [r for r in runs if r.outcome == "converged"]
    for r in runs:
        if r.check is not None and (r.outcome == "converged" or not r.check.finite):
            v = r.check.max_violation
            if violation is None or v > violation:
                violation, worst = v, r.check.worst_cells()
    reactions = [r.check.rigid_reaction for r in converged if r.check and r.check.rigid_reaction is not None]
    if reactions:
        values["rigid_reaction"] = max(reactions)
    if last.outcome == "converged" and any(not r.check.reaction_ok(REACTION_TOL) for r in converged if r.check):
        ok = False
        notes.append("converged without equilibrium: " + next(
            r.check.describe(tol) for r in converged if r.check and not r.check.reaction_ok(REACTION_TOL)))
    if case.expect.outcome == "converges" and last.outcome == "converged":
        if violation is None or violation > tol:
            ok = False
            notes.append(f"converged but the contact conditions fail: "
                         f"{next(r.check for r in converged if r.check).describe(tol)}")
    if case.variants and len(converged) == len(runs) and len(runs) > 1:
        diffs = {r.label: _compare(runs[0], r) for r in runs[1:]}
        worst_diff = max((v for d in diffs.values() for v in d.values()), default=0.0)
        values["difference_vs_" + runs[0].label.replace(" ", "_")] = diffs
        values["max_difference"] = worst_diff
        if worst_diff > case.same_answer_tol:
            ok = False
            notes.append(f"variants differ by {worst_diff:.2e} > {case.same_answer_tol:g}")
    if case.check is not None and ok and last.outcome == "converged":
        passed, text, vals = case.check(last.model, last.init)
        values.update(vals)
        values["check"] = text
        if not passed:
            ok = False
            notes.append(f"case check failed: {text}")
    model = last.model
    angle = float(model.mdg.summary()["min_angle_deg"]) if model is not None else None
    return HardCaseResult(
        name=name, feature=case.feature, expected=case.expect.describe(), outcome=last.outcome,
        error=last.error, message=last.message, as_expected=ok, initializer_iterations=iters,
        newton_iterations=newton, cuts=cuts, flips=flips, frozen=frozen, min_angle_deg=angle,
        contact_violation=violation, worst_cells=worst, seconds=time.perf_counter() - t0,
        values=values, notes=notes)


# ============================================================================ the property sweep's scenes
#: the sweep's box (100 m at 3000-3100 m depth) and mesh
SWEEP_BOX = (0.0, -3100.0, 100.0, -3000.0)


def sweep_tables(segments: list[list[float]], friction: float, stress_ratio: float, datum: float,
                 h_fracture: float = 8.0, h_far: float = 25.0) -> dict[str, Any]:
    """The scene of one property-sweep example (``tests/hard/test_property_sweep.py``): a 100 m
    box at 3000-3100 m depth with gravity, lithostatic stress with horizontal ratio
    ``stress_ratio``, pore pressure hydrostatic from ``datum`` (-3000: the top of the box, as the
    paper's runs; 0: from the surface; > 0: over-pressured), friction ``friction``, the raw
    ``segments`` (clipped to the box by the cleaning), fixed-point initializer."""
    return {
        "domain": {"box": list(SWEEP_BOX)},
        "fractures": {"segments": [list(map(float, s)) for s in segments]},
        "mesh": {"h_fracture": h_fracture, "h_far": h_far},
        "fracture": {"friction": float(friction)},
        "loads": {"horizontal_stress_ratio": float(stress_ratio), "hydrostatic_datum": float(datum)},
    }


# ============================================================================ regressions from the sweep
register(HardCase(
    "sweep_coarse_torque_defect",
    "property-sweep scene (probe 7/138): three fractures, friction 0.19, horizontal stress ratio "
    "0.21, over-pressured (datum +1000 m), 8 m / 25 m mesh",
    "on the coarsest mesh the rigid-mode (rotation) reaction is 1.6e-3 of the load: the MPSA "
    "weak-symmetry torque defect (5.4e-4 and 1.6e-4 at h/2 and h/4); it failed the first "
    "reaction bound 1e-3 and fixed the bound at 1e-2",
    merge(sweep_tables([[109.0, -3106.0, 72.0, -3074.5], [86.5, -3038.5, 101.0, -3068.0],
                        [32.5, -3006.5, 66.0, -3069.0]], 0.19, 0.21, 1000.0),
          {"mesh": {"tip_refinement": 1.0}}),  # the mesh it was found on (ungraded: 5.8e-5 with the default tips)
    "rigid_modes",
    regression=True,
))
