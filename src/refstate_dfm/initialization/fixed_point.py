"""Fixed-point initializer (paper Algorithm 1) and the naive initialization it replaces.

Each iteration n: solve one pseudo time step of the *same* residual G from dX = 0 with the
reference X0^(n-1), then X0^(n) = X0^(n-1) + dX (and dX, dX_prev are reset to zero). It stops
(DESIGN §4) when, after the schedules have ended,

1. the scaled increment |D dX|_rms is below ``tolerance``,
2. Newton needed at most one iteration from dX = 0, and
3. no fracture cell changed its open/stick/slip state in the last two iterations;

or at ``max_iterations`` (``converged = False``). A Newton failure ends the loop with
``converged = False`` and the failure as the stop reason; the history is kept either way.

Improved first guess (paper Remark 5): the reference pressure starts hydrostatic and the first
iteration's mechanics sees it while the flow equations hold it (``decouple_flow``).
Schedules (paper Remark 6, homotopy): any numeric scene parameter can follow a list over the iterations; the
last value holds afterwards. The naive method keeps X0 = 0 (laws expanded around the stress-free
state) and solves the loaded problem to equilibrium.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field, replace
from typing import Callable

import numpy as np

from ..constitutive.reference import ReferenceState
from ..solvers.newton import NewtonError

#: Scene keys a schedule may name, and the model parameter each one sets.
SCHEDULABLE = {
    "fracture.friction": "friction",
    "fracture.dilation_angle": "dilation_angle",
    "fracture.residual_aperture": "residual_aperture",
    "fracture.normal_permeability": "normal_permeability",
    "fracture.reference_aperture": "reference_aperture",
    "rock.porosity": "porosity",
    "solver.characteristic_traction": "t_char",
}


class InitializationError(ValueError):
    """Bad initializer input (names the key)."""


@dataclass(frozen=True)
class InitIteration:
    iteration: int
    increment_norm: float
    increment_norms: dict[str, float]
    newton_iterations: int
    open: int
    stick: int
    slip: int
    changed: int
    seconds: float
    parameters: dict[str, float]

    def to_dict(self) -> dict:
        return {"iteration": self.iteration, "increment_norm": self.increment_norm,
                "increment_norms": self.increment_norms, "newton_iterations": self.newton_iterations,
                "open": self.open, "stick": self.stick, "slip": self.slip, "changed": self.changed,
                "seconds": self.seconds, "parameters": self.parameters}


@dataclass
class InitResult:
    reference: ReferenceState
    converged: bool
    stop_reason: str
    history: list[InitIteration] = field(default_factory=list)
    method: str = "fixed_point"
    schedule: dict[str, tuple[float, ...]] = field(default_factory=dict)
    seconds_assemble: float = 0.0
    seconds_solve: float = 0.0

    @property
    def iterations(self) -> int:
        return len(self.history)

    def summary(self) -> dict:
        return {"method": self.method, "converged": self.converged, "stop_reason": self.stop_reason,
                "iterations": [h.to_dict() for h in self.history],
                "schedule": {k: list(v) for k, v in self.schedule.items()}}


def check_schedule(schedule: dict[str, tuple[float, ...]]) -> None:
    for key, values in schedule.items():
        if key not in SCHEDULABLE:
            raise InitializationError(f"initialization.schedule: {key!r} cannot be scheduled; "
                                      f"schedulable keys: {sorted(SCHEDULABLE)}")
        if not values or not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values):
            raise InitializationError(f"initialization.schedule.{key}: expected a non-empty list of numbers")


def parameters_at(model, schedule: dict[str, tuple[float, ...]], iteration: int):
    """Model parameters for 1-based ``iteration``: scheduled values, the last one held."""
    p = model.params
    changes = {SCHEDULABLE[k]: float(v[min(iteration, len(v)) - 1]) for k, v in schedule.items()}
    return replace(p, **changes) if changes else p


def initialize(model, *, method: str | None = None, tolerance: float | None = None,
               max_iterations: int | None = None, pseudo_time_step: float | None = None,
               improved_first_guess: bool | None = None, schedule: dict | None = None,
               on_iteration: Callable[[InitIteration], None] | None = None) -> InitResult:
    """Reconstruct X0 (paper Algorithm 1) or run the naive initialization; see the module docstring."""
    cfg = model.scene.initialization
    method = cfg.method if method is None else method
    tol = cfg.tolerance if tolerance is None else tolerance
    nmax = cfg.max_iterations if max_iterations is None else max_iterations
    dt = cfg.pseudo_time_step if pseudo_time_step is None else pseudo_time_step
    first_guess = cfg.improved_first_guess if improved_first_guess is None else improved_first_guess
    sched = dict(cfg.schedule if schedule is None else schedule)
    if method not in ("fixed_point", "naive"):
        raise InitializationError(f"initialization.method: {method!r} is not 'fixed_point' or 'naive'")
    if nmax < 1:
        raise InitializationError(f"initialization.max_iterations must be >= 1, got {nmax}")
    if not dt > 0:
        raise InitializationError(f"initialization.pseudo_time_step must be > 0, got {dt}")
    check_schedule(sched)
    if method == "naive":
        return _naive(model, tol, nmax, dt, on_iteration)

    ref = model.zero_reference()
    use_first_guess = first_guess and model.flow and model.mech
    if use_first_guess:
        ref = ref.updated(model.hydrostatic_state())
    scale = model.increment_scale()
    history: list[InitIteration] = []
    result = InitResult(reference=ref, converged=False, stop_reason="max_iterations", history=history,
                        schedule={k: tuple(v) for k, v in sched.items()})
    prev_states = None
    sched_len = max((len(v) for v in sched.values()), default=0)
    for n in range(1, nmax + 1):
        t0 = time.perf_counter()
        params = parameters_at(model, sched, n)
        if use_first_guess and n == 1:
            params = replace(params, decouple_flow=True)
        try:
            res = model.solve_step(ref, dt, params=params)
        except NewtonError as e:
            result.reference = ref
            result.stop_reason = f"newton_failed ({e.reason}) in iteration {n}: {e}"
            return result
        dx = res.x
        states = model.contact_states(dx, np.zeros_like(dx), ref, params)
        ref = ref.updated(model.unknowns.split(dx))
        changed = -1 if prev_states is None or states is None else int(np.count_nonzero(states != prev_states))
        norms = {k: float(np.sqrt(np.mean(v**2))) if v.size else 0.0
                 for k, v in model.unknowns.split(scale * dx).items()}
        total = float(np.sqrt(np.mean((scale * dx) ** 2))) if dx.size else 0.0
        counts = (0, 0, 0) if states is None else tuple(int(np.count_nonzero(states == k)) for k in range(3))
        rec = InitIteration(n, total, norms, res.iterations, *counts,
                            changed=changed if states is not None else 0,
                            seconds=time.perf_counter() - t0,
                            parameters={k: float(getattr(params, SCHEDULABLE[k])) for k in sched})
        history.append(rec)
        result.seconds_assemble += res.seconds_assemble
        result.seconds_solve += res.seconds_solve
        if on_iteration is not None:
            on_iteration(rec)
        prev_states = states
        settled = states is None or (len(history) >= 2 and history[-1].changed == 0 and history[-2].changed == 0)
        eligible = n > sched_len and not (use_first_guess and n == 1)
        if eligible and total < tol and res.iterations <= 1 and settled:
            result.reference, result.converged, result.stop_reason = ref, True, "converged"
            return result
    result.reference = ref
    result.stop_reason = (f"max_iterations: {nmax} iterations without meeting the stopping rule "
                          f"(last scaled increment {history[-1].increment_norm:.3e}, "
                          f"Newton iterations {history[-1].newton_iterations}, state changes {history[-1].changed})")
    return result


def _naive(model, tol: float, nmax: int, dt: float, on_iteration) -> InitResult:
    """X0 = 0 fixed: apply the loads at once and march pseudo time steps to equilibrium.

    As for the fixed point, the first step holds the pressures at the hydrostatic profile while
    the mechanics (with contact) equilibrates; then the coupled steps follow. The laws stay
    expanded around the stress-free state throughout.
    """
    ref = model.zero_reference()
    dx = np.zeros(model.unknowns.total)
    scale = model.increment_scale()
    history: list[InitIteration] = []
    prev_states = None
    out = InitResult(reference=ref, converged=False, stop_reason="max_iterations", history=history, method="naive")
    held = model.hydrostatic_state()
    for n in range(1, nmax + 1):
        t0 = time.perf_counter()
        params = model.params
        guess = None
        if n == 1 and held:
            params = replace(params, decouple_flow=True, held_pressure=held)
            parts = model.unknowns.split(dx.copy())
            parts.update({k: v.copy() for k, v in held.items()})
            guess = model.initial_guess(model.unknowns.join(parts), ref)
        try:
            res = model.solve_step(ref, dt, dx_prev=dx, params=params, dx_guess=guess)
        except NewtonError as e:
            out.stop_reason = f"newton_failed ({e.reason}) in step {n}: {e}"
            out.reference = _naive_reference(model, ref, dx)
            return out
        step = res.x - dx
        states = model.contact_states(res.x, dx, ref)
        dx = res.x
        changed = -1 if prev_states is None or states is None else int(np.count_nonzero(states != prev_states))
        prev_states = states
        total = float(np.sqrt(np.mean((scale * step) ** 2))) if step.size else 0.0
        counts = (0, 0, 0) if states is None else tuple(int(np.count_nonzero(states == k)) for k in range(3))
        rec = InitIteration(n, total, {k: float(np.sqrt(np.mean(v**2))) if v.size else 0.0
                                       for k, v in model.unknowns.split(scale * step).items()},
                            res.iterations, *counts, changed=max(changed, 0) if states is not None else 0,
                            seconds=time.perf_counter() - t0, parameters={})
        history.append(rec)
        out.seconds_assemble += res.seconds_assemble
        out.seconds_solve += res.seconds_solve
        if on_iteration is not None:
            on_iteration(rec)
        if n >= 2 and total < tol and res.iterations <= 1:
            out.converged, out.stop_reason = True, "converged"
            break
    if not out.converged:
        out.stop_reason = f"max_iterations: {nmax} steps without reaching equilibrium"
    out.reference = _naive_reference(model, ref, dx)
    return out


def _naive_reference(model, zero: ReferenceState, dx: np.ndarray) -> ReferenceState:
    """The naive state as a reference whose constitutive laws stay expanded around zero."""
    vals = model.unknowns.split(dx)
    return replace(zero, values={k: v.copy() for k, v in vals.items()}, meta={"laws_reference": "stress_free",
                                                                             "increments": dx.copy()})
