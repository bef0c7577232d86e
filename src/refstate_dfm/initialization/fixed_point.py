"""Fixed-point initializer (paper Algorithm 1) and the naive initialization it replaces.

Each iteration n: solve one pseudo time step of the *same* residual G from dX = 0 with the
reference X0^(n-1), then X0^(n) = X0^(n-1) + dX (and dX, dX_prev are reset to zero). It stops
(DESIGN §4) when, after the schedules have ended,

1. the scaled increment |D dX|_rms is below ``tolerance``,
2. Newton needed at most one iteration from dX = 0, and
3. no fracture cell changed its open/stick/slip state in the last two iterations;

or at ``max_iterations`` (``converged = False``). The history is kept either way.

Step cutting (both methods; docs/initialization.md "Step cutting and load ramping"): when a
step's Newton fails, the pseudo time step is halved and the step retried, at most
``initialization.max_step_cuts`` times in a row; after a step that needed no cut it grows by
``initialization.step_growth`` back up to ``pseudo_time_step``. Because the mechanical load does
not depend on dt, every cut also halves the *load increment*: the load factor (``Parameters.
load_factor``, scaling the mechanical boundary data and body force) goes back halfway to the
last converged one, and grows again by the same rule. A cut fixed-point step is a legitimate
partial relaxation (X0 is updated with it); the stopping rule only counts steps with the full
step size and the full load (a tiny step has a tiny increment without equilibrium). Only when
the cuts are exhausted does the failure end the loop (``converged = False``, the Newton
explanation as the stop reason).

Improved first guess (paper Remark 5): the reference pressure starts hydrostatic and the first
iteration's mechanics sees it while the flow equations hold it (``decouple_flow``).
Schedules (paper Remark 6, homotopy): any numeric scene parameter can follow a list over the iterations; the
last value holds afterwards. The naive method keeps X0 = 0 (laws expanded around the stress-free
state) and solves the loaded problem to equilibrium.
"""
from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Any, Protocol, runtime_checkable

import numpy as np

from ..constitutive.reference import ReferenceState
from ..equations.dofs import DofMap
from ..errors import InputError
from ..solvers.linear import SolverStats
from ..solvers.newton import NewtonError, NewtonResult
from .coarse import COARSE_TOLERANCE, CoarseStart, coarse_start


@runtime_checkable
class InitializableModel(Protocol):
    """What the initializer needs of a model (:class:`refstate_dfm.model.Model` is one): the
    layout, the parameters, one (pseudo) time step of the residual and the contact states."""

    scene: Any
    params: Any
    unknowns: DofMap

    @property
    def mech(self) -> bool: ...

    @property
    def flow(self) -> bool: ...

    def zero_reference(self, stress_free: bool = False) -> ReferenceState: ...

    def reference_guess(self) -> dict[str, np.ndarray]: ...

    def hydrostatic_state(self) -> dict[str, np.ndarray]: ...

    def increment_scale(self) -> np.ndarray: ...

    def newton_options(self) -> Any: ...

    def initial_guess(self, dx_prev: np.ndarray, ref: ReferenceState, params: Any = None) -> np.ndarray: ...

    def solve_step(self, ref: ReferenceState, dt: float, dx_prev: np.ndarray | None = None,
                   dx_guess: np.ndarray | None = None, params: Any = None, options: Any = None) -> NewtonResult: ...

    def contact_states(self, dx: np.ndarray, dx_prev: np.ndarray, ref: ReferenceState,
                       params: Any = None) -> np.ndarray | None: ...

    def at_rest_residual(self, ref: ReferenceState, params: Any = None,
                         dx: np.ndarray | None = None) -> tuple[float, float, str]: ...

#: ``Model.config`` key under which the initializer switches the contact predictor on
#: (``equations/contact.py``, ``Contact.predict``) for a fixed point with the improved first guess.
PREDICTOR_KEY = "contact_predictor"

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


class InitializationError(InputError):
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
    cuts: int = 0  # failed attempts (step cuts) before this step succeeded
    time_step: float = 0.0  # the pseudo time step used (s)
    flips: int = 0  # contact-state changes over this step's Newton iterations
    load_factor: float = 1.0  # fraction of the mechanical load applied in this step
    frozen: int = 0  # cells frozen (and verified) by Newton's cycling guard
    increment_max: float = 0.0  # max |D dX| (the stopping rule's max norm)
    at_rest_residual: float | None = None  # max |R G| at rest, where the stopping rule checked it
    factorizations: int = 0  # numeric factorizations of this step (failed attempts included)
    linear_solves: int = 0  # linear solves (right-hand sides) of this step (failed attempts included)

    def to_dict(self) -> dict:
        return {"iteration": self.iteration, "increment_norm": self.increment_norm,
                "increment_norms": self.increment_norms, "newton_iterations": self.newton_iterations,
                "open": self.open, "stick": self.stick, "slip": self.slip, "changed": self.changed,
                "seconds": self.seconds, "parameters": self.parameters, "cuts": self.cuts,
                "time_step": self.time_step, "flips": self.flips, "load_factor": self.load_factor,
                "frozen": self.frozen, "increment_max": self.increment_max,
                "at_rest_residual": self.at_rest_residual, "factorizations": self.factorizations,
                "linear_solves": self.linear_solves}


@dataclass
class StepControl:
    """Pseudo-time-step and load-factor control: cut both on failure, grow after success.

    ``dt`` starts at ``full_step``; the load factor ``load`` at 1 with nothing converged yet
    (``done = 0``). A cut halves dt and moves the load halfway back to ``done``; a success
    without cut multiplies dt by ``growth`` (capped at ``full_step``) and the next load
    increment by ``growth`` (capped at 1).
    """

    full_step: float
    max_cuts: int
    growth: float
    cut_factor: float = 0.5
    drain_growth: float = 1.0  # growth of dt past full_step while only drainage remains (1: off)
    max_step: float = float("inf")
    dt: float = field(init=False)
    load: float = 1.0  # load factor of the next attempt
    done: float = 0.0  # load factor of the last converged step
    cuts: int = 0  # cuts in a row for the current step

    def __post_init__(self) -> None:
        self.dt = self.full_step

    def cut(self) -> bool:
        """Cut after a failure; False when ``max_cuts`` cuts in a row are exhausted."""
        self.cuts += 1
        if self.cuts > self.max_cuts:
            return False
        self.dt *= self.cut_factor
        self.load = self.done + self.cut_factor * (self.load - self.done)
        return True

    def success(self) -> None:
        inc = self.load - self.done
        grow = self.growth if self.cuts == 0 else 1.0
        self.done = self.load
        if self.dt < self.full_step:  # (a drainage step past full_step keeps its size)
            self.dt = min(self.full_step, self.dt * grow)
        self.load = min(1.0, self.done + inc * grow) if self.done < 1.0 else 1.0
        self.cuts = 0

    def drain(self) -> None:
        """Grow dt past ``full_step`` (by ``drain_growth``, up to ``max_step``): only drainage is
        left, which a pseudo step of the scene's size relaxes by a fixed fraction per step."""
        if self.load >= 1.0 and self.cuts == 0:
            self.dt = min(max(self.dt, self.full_step) * self.drain_growth, self.max_step)

    def full(self, dt: float, load: float) -> bool:
        """Was a step of size ``dt`` at load ``load`` a full one (eligible for the stopping rule)?"""
        return dt >= self.full_step * (1 - 1e-12) and load >= 1.0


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
    #: the Newton failure that stopped the initializer (after ``failure_cuts`` step cuts), if any:
    #: its ``reason``, ``cells`` and per-iteration ``history`` of the failed step
    failure: NewtonError | None = None
    failure_cuts: int = 0
    #: wall-clock seconds of the whole initialization (``initialize``)
    seconds: float = 0.0
    #: the linear-solver work of the whole initialization (failed attempts included): symbolic
    #: analyses, numeric factorizations, reused factorizations, solves and their seconds
    linear: SolverStats = field(default_factory=SolverStats)
    #: seconds of one factorization of the model's Jacobian at X0 (``initialize(measure_lu=True)``,
    #: :func:`factorization_seconds`: a fresh solver, analysis and numeric); None if not measured
    lu_seconds: float | None = None
    #: seconds of the solver's last factorization from a fresh analysis in the run (of the
    #: matrix it factorized: the core without the rows the solver eliminates), free to know
    lu_seconds_run: float | None = None
    #: the nested start of the first step (``initialization.coarse_predictor``): its coarse mesh,
    #: Newton iterations, factorizations (of the coarse solver, not in ``linear``) and seconds
    #: (in ``seconds``); None when off
    coarse_start: CoarseStart | None = None

    @property
    def iterations(self) -> int:
        return len(self.history)

    @property
    def factorizations(self) -> int:
        return self.linear.factorizations

    @property
    def linear_solves(self) -> int:
        return self.linear.solves

    @property
    def lu_equivalents(self) -> float | None:
        """The initialization's cost in factorizations: ``seconds / lu_seconds`` (the measured one
        at X0, else the run's own fresh factorization ``lu_seconds_run``)."""
        lu = self.lu_seconds or self.lu_seconds_run
        return None if not lu else self.seconds / lu

    def cost(self) -> dict:
        """Counts and seconds of the linear algebra and the cost in LU-equivalents."""
        return {"seconds": self.seconds, **self.linear.to_dict(), "lu_seconds": self.lu_seconds,
                "lu_seconds_run": self.lu_seconds_run, "lu_equivalents": self.lu_equivalents,
                "lu_basis": "X0" if self.lu_seconds else ("run" if self.lu_seconds_run else None)}

    def summary(self) -> dict:
        return {"method": self.method, "converged": self.converged, "stop_reason": self.stop_reason,
                "iterations": [h.to_dict() for h in self.history],
                "schedule": {k: list(v) for k, v in self.schedule.items()}, "cost": self.cost(),
                "coarse_start": None if self.coarse_start is None else self.coarse_start.to_dict()}


def check_schedule(schedule: dict[str, tuple[float, ...]]) -> None:
    for key, values in schedule.items():
        if key not in SCHEDULABLE:
            raise InitializationError(f"initialization.schedule: {key!r} cannot be scheduled; "
                                      f"schedulable keys: {sorted(SCHEDULABLE)}")
        if not values or not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values):
            raise InitializationError(f"initialization.schedule.{key}: expected a non-empty list of numbers")


def _start_reference(model: InitializableModel, use_first_guess: bool) -> ReferenceState:
    """X0 of the first iteration: zero, with the improved first guess's fields (Remark 5)."""
    ref = model.zero_reference()
    return ref.updated(model.reference_guess()) if use_first_guess else ref


def _step_parameters(model: InitializableModel, schedule: dict, n: int, use_first_guess: bool):
    """The parameters of fixed-point step n: scheduled, pseudo time, the first step decoupled
    from the flow under the improved first guess."""
    params = replace(parameters_at(model, schedule, n), pseudo_time=True)
    return replace(params, decouple_flow=True) if use_first_guess and n == 1 else params


def parameters_at(model: InitializableModel, schedule: dict[str, tuple[float, ...]], iteration: int):
    """Model parameters for 1-based ``iteration``: scheduled values, the last one held."""
    p = model.params
    changes = {SCHEDULABLE[k]: float(v[min(iteration, len(v)) - 1]) for k, v in schedule.items()}
    return replace(p, **changes) if changes else p


def initialize(model: InitializableModel, *, method: str | None = None, tolerance: float | None = None,
               max_iterations: int | None = None, pseudo_time_step: float | None = None,
               improved_first_guess: bool | None = None, schedule: dict | None = None,
               max_step_cuts: int | None = None, step_growth: float | None = None,
               drainage_growth: float | None = None, coarse_predictor: float | None = None,
               on_iteration: Callable[[InitIteration], None] | None = None,
               measure_lu: bool = False) -> InitResult:
    """Reconstruct X0 (paper Algorithm 1) or run the naive initialization; see the module docstring.

    The result counts the linear-solver work (``InitResult.linear``) and times the whole run
    (``seconds``); ``lu_seconds_run`` is the solver's last factorization from a fresh analysis
    (``DirectSolver.lu_seconds``). ``measure_lu``: afterwards, time one factorization of the
    Jacobian at X0 (:func:`factorization_seconds`, not part of ``seconds``) as ``lu_seconds``;
    ``lu_equivalents`` is the cost in factorizations."""
    t0 = time.perf_counter()
    before = _solver_stats(model)
    cfg = model.scene.initialization
    # the contact predictor of the first step (equations/contact.py, Contact.predict) belongs to
    # the improved first guess of the fixed point; the naive method and the plain algorithm
    # (improved_first_guess = false) keep the closed start
    predict = ((cfg.method if method is None else method) == "fixed_point"
               and (cfg.improved_first_guess if improved_first_guess is None else improved_first_guess))
    config = getattr(model, "config", None)
    saved = config.get(PREDICTOR_KEY) if isinstance(config, dict) else None
    if isinstance(config, dict):
        config[PREDICTOR_KEY] = bool(predict)
    try:
        out = _initialize(model, method=method, tolerance=tolerance, max_iterations=max_iterations,
                          pseudo_time_step=pseudo_time_step, improved_first_guess=improved_first_guess,
                          schedule=schedule, max_step_cuts=max_step_cuts, step_growth=step_growth,
                          drainage_growth=drainage_growth, coarse_predictor=coarse_predictor,
                          on_iteration=on_iteration)
    finally:
        if isinstance(config, dict):
            if saved is None:
                config.pop(PREDICTOR_KEY, None)
            else:
                config[PREDICTOR_KEY] = saved
    out.seconds = time.perf_counter() - t0
    if before is not None:
        out.linear = _solver_stats(model).since(before)
        out.lu_seconds_run = getattr(model.solver, "lu_seconds", None)
    if measure_lu:
        out.lu_seconds = factorization_seconds(model, out.reference)
    return out


def _solver_stats(model) -> SolverStats | None:
    solver = getattr(model, "solver", None)
    stats = getattr(solver, "stats", None)
    return stats.copy() if isinstance(stats, SolverStats) else None


def factorization_seconds(model, reference: ReferenceState, *, repeat: int = 3, params: Any = None) -> float:
    """Seconds of one factorization of the model's own Jacobian at ``reference`` (X0): Newton's
    scaled matrix of a fixed-point step from dX = 0 there, factorized by a fresh solver of the
    model's kind (analysis and numeric factorization), the fastest of ``repeat`` runs."""
    import scipy.sparse as sps

    from ..solvers.linear import DirectSolver

    p = replace(model.params if params is None else params, pseudo_time=True)
    z = np.zeros(model.unknowns.total)
    dt = model.scene.initialization.pseudo_time_step
    d, rs = model.newton_scaling(z, z, reference, dt, p)
    _, jac = model.assemble(z, z, reference, dt, p)
    jac = (sps.diags(rs) @ jac @ sps.diags(1.0 / d)).tocsr()
    own = getattr(model, "solver", None)
    backend = getattr(own, "requested", "auto")
    best = float("inf")
    for _ in range(max(1, repeat)):
        solver = DirectSolver(backend, equilibrate=getattr(own, "equilibrate", False))
        if backend in ("auto", "pardiso") and solver.backend == "pardiso" and jac.shape[0] >= solver.pardiso_min_size:
            solver._handle()  # (the handle's creation is not part of a factorization)
        t0 = time.perf_counter()
        solver.factorize(jac)
        best = min(best, time.perf_counter() - t0)
        solver.release()
    return best


def _initialize(model: InitializableModel, *, method: str | None = None, tolerance: float | None = None,
                max_iterations: int | None = None, pseudo_time_step: float | None = None,
                improved_first_guess: bool | None = None, schedule: dict | None = None,
                max_step_cuts: int | None = None, step_growth: float | None = None,
                drainage_growth: float | None = None, coarse_predictor: float | None = None,
                on_iteration: Callable[[InitIteration], None] | None = None) -> InitResult:
    cfg = model.scene.initialization
    method = cfg.method if method is None else method
    tol = cfg.tolerance if tolerance is None else tolerance
    nmax = cfg.max_iterations if max_iterations is None else max_iterations
    dt = cfg.pseudo_time_step if pseudo_time_step is None else pseudo_time_step
    first_guess = cfg.improved_first_guess if improved_first_guess is None else improved_first_guess
    sched = dict(cfg.schedule if schedule is None else schedule)
    max_cuts = cfg.max_step_cuts if max_step_cuts is None else max_step_cuts
    growth = cfg.step_growth if step_growth is None else step_growth
    drain_growth = cfg.drainage_growth if drainage_growth is None else drainage_growth
    coarse_factor = cfg.coarse_predictor if coarse_predictor is None else coarse_predictor
    if coarse_factor != 0 and not coarse_factor >= 1:
        raise InitializationError(f"initialization.coarse_predictor must be 0 (off) or >= 1, got {coarse_factor}")
    if max_cuts < 0:
        raise InitializationError(f"initialization.max_step_cuts must be >= 0, got {max_cuts}")
    if not growth > 1:
        raise InitializationError(f"initialization.step_growth must be > 1, got {growth}")
    if method not in ("fixed_point", "naive"):
        raise InitializationError(f"initialization.method: {method!r} is not 'fixed_point' or 'naive'")
    if nmax < 1:
        raise InitializationError(f"initialization.max_iterations must be >= 1, got {nmax}")
    if not dt > 0:
        raise InitializationError(f"initialization.pseudo_time_step must be > 0, got {dt}")
    check_schedule(sched)
    if method == "naive":
        return _naive(model, tol, nmax, StepControl(dt, max_cuts, growth), on_iteration)

    use_first_guess = first_guess and model.flow and model.mech
    ref = _start_reference(model, use_first_guess)
    scale = model.increment_scale()
    history: list[InitIteration] = []
    result = InitResult(reference=ref, converged=False, stop_reason="max_iterations", history=history,
                        schedule={k: tuple(v) for k, v in sched.items()})
    prev_states = None
    last_rest = None  # the last at-rest check that failed
    sched_len = max((len(v) for v in sched.values()), default=0)
    ctl = StepControl(dt, max_cuts, growth, drain_growth=drain_growth)
    for n in range(1, nmax + 1):
        t0 = time.perf_counter()
        params = _step_parameters(model, sched, n, use_first_guess)
        work0 = _solver_stats(model)
        dx_guess = None  # the nested start of the first step (initialization/coarse.py)
        if n == 1 and coarse_factor and getattr(model, "contact", False):
            def first(m):  # the same first step on the coarser model m, to the predictor's tolerance
                m.config[PREDICTOR_KEY] = model.config.get(PREDICTOR_KEY, False)
                opts = replace(m.newton_options(), residual_tol=max(m.newton_options().residual_tol, COARSE_TOLERANCE),
                               increment_tol=np.inf)
                return m.solve_step(_start_reference(m, use_first_guess), dt,
                                    params=_step_parameters(m, sched, 1, use_first_guess), options=opts)

            plain = model.initial_guess(np.zeros(model.unknowns.total), ref, params)
            dx_guess, result.coarse_start = coarse_start(model, coarse_factor, first, plain)
        while True:
            step_dt, load = ctl.dt, ctl.load
            try:
                # after a failed at-rest check: at least one Newton step (its RMS criterion may
                # accept a start whose largest residual entry is above the tolerance)
                opts = None if last_rest is None else replace(model.newton_options(), min_iterations=1)
                res = model.solve_step(ref, step_dt, params=replace(params, load_factor=load), options=opts,
                                       dx_guess=dx_guess)
                break
            except NewtonError as e:
                dx_guess = None  # a cut step starts plainly
                blocked = _no_equilibrium(model, params, e, ctl.cuts)
                if blocked:  # no step cut can help: stop now, naming the blocks
                    result.reference, result.failure, result.failure_cuts = ref, e, ctl.cuts
                    result.stop_reason = f"no_equilibrium: in iteration {n}, {blocked} (Newton: {e.reason})"
                    return result
                if not ctl.cut():
                    result.reference = ref
                    result.failure, result.failure_cuts = e, max_cuts
                    result.stop_reason = (f"newton_failed ({e.reason}) in iteration {n} after {max_cuts} "
                                          f"step cuts (dt {step_dt:.3g} s, load factor {load:.3g}): {e}"
                                          f"{_failure_note(model)}")
                    return result
        cuts = ctl.cuts
        ctl.success()
        dx = res.x
        states = model.contact_states(dx, np.zeros_like(dx), ref, params)
        bc = getattr(model, "boundary_data", None)  # the loads X0 now belongs to (the step's load factor)
        ref = ref.updated(model.unknowns.split(dx), **({"bc_mechanics": bc(load)} if bc is not None else {}))
        changed = -1 if prev_states is None or states is None else int(np.count_nonzero(states != prev_states))
        norms = {k: float(np.sqrt(np.mean(v**2))) if v.size else 0.0
                 for k, v in model.unknowns.split(scale * dx).items()}
        total = float(np.sqrt(np.mean((scale * dx) ** 2))) if dx.size else 0.0
        inc_max = float(np.abs(scale * dx).max()) if dx.size else 0.0
        counts = (0, 0, 0) if states is None else tuple(int(np.count_nonzero(states == k)) for k in range(3))
        settled = states is None or (len(history) >= 1 and history[-1].changed == 0 and changed == 0)
        # a cut step (dt or load) is a partial relaxation: its small increment proves nothing
        eligible = n > sched_len and not (use_first_guess and n == 1) and ctl.full(step_dt, load)
        candidate = eligible and total < tol and inc_max < tol and res.iterations <= 1 and settled
        at_rest = model.at_rest_residual(ref, params) if candidate else None
        rec = InitIteration(n, total, norms, res.iterations, *counts,
                            changed=changed if states is not None else 0,
                            seconds=time.perf_counter() - t0,
                            parameters={k: float(getattr(params, SCHEDULABLE[k])) for k in sched},
                            cuts=cuts, time_step=step_dt, flips=res.flips, load_factor=load, frozen=res.frozen,
                            increment_max=inc_max, at_rest_residual=None if at_rest is None else at_rest[0],
                            **_step_work(model, work0))
        history.append(rec)
        result.seconds_assemble += res.seconds_assemble
        result.seconds_solve += res.seconds_solve
        if on_iteration is not None:
            on_iteration(rec)
        prev_states = states
        # only drainage left (no contact-state change, the schedule done, the load full): grow
        # the pseudo time step past the scene's one (docs/initialization.md, "Drainage")
        if eligible and changed == 0 and not candidate:
            ctl.drain()
        if candidate and at_rest[0] <= at_rest[1]:
            result.reference, result.converged, result.stop_reason = ref, True, "converged"
            return result
        if candidate:
            last_rest = at_rest
    result.reference = ref
    last = history[-1]
    rest = ""
    if last_rest is not None:
        rest = (f"; X0 is not at rest: scaled residual {last_rest[0]:.3e} > {last_rest[1]:.1e} "
                f"at {last_rest[2]}")
    result.stop_reason = (f"max_iterations: {nmax} iterations without meeting the stopping rule "
                          f"(last scaled increment {last.increment_norm:.3e} rms, {last.increment_max:.3e} max, "
                          f"Newton iterations {last.newton_iterations}, state changes {last.changed}{rest})")
    return result


def _naive(model: InitializableModel, tol: float, nmax: int, ctl: StepControl, on_iteration) -> InitResult:
    """X0 = 0 fixed: apply the loads at once and march pseudo time steps to equilibrium.

    As for the fixed point, the first step holds the pressures at the hydrostatic profile while
    the mechanics (with contact) equilibrates; then the coupled steps follow. When that step has
    to be cut, the load (boundary data, body force and the held pressure) is ramped over several
    decoupled steps up to the full load before the coupled steps start. The laws stay
    expanded around the stress-free state throughout. Failed steps are cut (dt and load
    increment, :class:`StepControl`); equilibrium is only accepted at the full step and load.
    """
    ref = model.zero_reference(stress_free=True)  # the laws around the unloaded state (zero loads)
    dx = np.zeros(model.unknowns.total)
    scale = model.increment_scale()
    history: list[InitIteration] = []
    prev_states = None
    out = InitResult(reference=ref, converged=False, stop_reason="max_iterations", history=history, method="naive")
    held = model.hydrostatic_state()
    decoupled = bool(held)  # the first (load) steps: mechanics under the held pressure
    last_rest = None  # the last at-rest check that failed
    for n in range(1, nmax + 1):
        t0 = time.perf_counter()
        work0 = _solver_stats(model)
        while True:
            step_dt, load = ctl.dt, ctl.load
            params = replace(model.params, load_factor=load, load_factor_prev=ctl.done)  # dx_prev: at `done`
            guess = None
            if decoupled:
                # the held pore pressure is part of the load on the skeleton: it ramps with it
                scaled = {k: v * load for k, v in held.items()}
                params = replace(params, decouple_flow=True, held_pressure=scaled)
                parts = model.unknowns.split(dx.copy())
                parts.update({k: v.copy() for k, v in scaled.items()})
                guess = model.initial_guess(model.unknowns.join(parts), ref, params)
            try:
                opts = None if last_rest is None else replace(model.newton_options(), min_iterations=1)
                res = model.solve_step(ref, step_dt, dx_prev=dx, params=params, dx_guess=guess, options=opts)
                break
            except NewtonError as e:
                blocked = _no_equilibrium(model, params, e, ctl.cuts)
                if blocked:
                    out.failure, out.failure_cuts = e, ctl.cuts
                    out.stop_reason = f"no_equilibrium: in step {n}, {blocked} (Newton: {e.reason})"
                    out.reference = _naive_reference(model, ref, dx)
                    return out
                if not ctl.cut():
                    out.failure, out.failure_cuts = e, ctl.max_cuts
                    out.stop_reason = (f"newton_failed ({e.reason}) in step {n} after {ctl.max_cuts} step cuts "
                                       f"(dt {step_dt:.3g} s, load factor {load:.3g}): {e}{_failure_note(model)}")
                    out.reference = _naive_reference(model, ref, dx)
                    return out
        cuts = ctl.cuts
        ctl.success()
        was_decoupled = decoupled
        decoupled = decoupled and ctl.done < 1.0  # ramped: stay decoupled until the full load
        step = res.x - dx
        states = model.contact_states(res.x, dx, ref)
        dx = res.x
        changed = -1 if prev_states is None or states is None else int(np.count_nonzero(states != prev_states))
        prev_states = states
        total = float(np.sqrt(np.mean((scale * step) ** 2))) if step.size else 0.0
        inc_max = float(np.abs(scale * step).max()) if step.size else 0.0
        counts = (0, 0, 0) if states is None else tuple(int(np.count_nonzero(states == k)) for k in range(3))
        rec = InitIteration(n, total, {k: float(np.sqrt(np.mean(v**2))) if v.size else 0.0
                                       for k, v in model.unknowns.split(scale * step).items()},
                            res.iterations, *counts, changed=max(changed, 0) if states is not None else 0,
                            seconds=time.perf_counter() - t0, parameters={}, cuts=cuts, time_step=step_dt,
                            flips=res.flips, load_factor=load, frozen=res.frozen, increment_max=inc_max,
                            **_step_work(model, work0))
        history.append(rec)
        out.seconds_assemble += res.seconds_assemble
        out.seconds_solve += res.seconds_solve
        if on_iteration is not None:
            on_iteration(rec)
        if (n >= 2 and not was_decoupled and total < tol and inc_max < tol and res.iterations <= 1
                and ctl.full(step_dt, load)):
            at_rest = model.at_rest_residual(ref, params, dx=dx)
            history[-1] = replace(rec, at_rest_residual=at_rest[0])
            if at_rest[0] <= at_rest[1]:
                out.converged, out.stop_reason = True, "converged"
                break
            last_rest = at_rest
    if not out.converged:
        rest = "" if last_rest is None else (f"; the state is not at rest: scaled residual {last_rest[0]:.3e} > "
                                             f"{last_rest[1]:.1e} at {last_rest[2]}")
        out.stop_reason = f"max_iterations: {nmax} steps without reaching equilibrium{rest}"
    out.reference = _naive_reference(model, ref, dx)
    return out


def _step_work(model, before: SolverStats | None) -> dict[str, int]:
    """The factorizations and linear solves since ``before`` (InitIteration fields)."""
    if before is None:
        return {}
    d = _solver_stats(model).since(before)
    return {"factorizations": d.factorizations, "linear_solves": d.solves}


def _failure_note(model: InitializableModel) -> str:
    """The model's hint on a failed step (``Model.failure_note``: tiny enclosed blocks), or ""."""
    note = getattr(model, "failure_note", None)
    return note() if callable(note) else ""


def _no_equilibrium(model: InitializableModel, params, error: NewtonError, cuts: int) -> str:
    """After the first Newton failure of a step: the blocks no admissible contact traction can
    hold under the full load (``equations/equilibrium.py``), described; "" if none (or the model
    has no such check). Checked once per step (at its first failure), before any step cut."""
    check = getattr(model, "equilibrium_obstructions", None)
    if check is None or cuts > 0:
        return ""
    blocks = check(replace(params, load_factor=1.0))
    return "; ".join(b.describe() for b in blocks[:5]) + (f"; and {len(blocks) - 5} more blocks"
                                                           if len(blocks) > 5 else "")


def _naive_reference(model: InitializableModel, zero: ReferenceState, dx: np.ndarray) -> ReferenceState:
    """The naive state as a reference whose constitutive laws stay expanded around zero."""
    vals = model.unknowns.split(dx)
    return replace(zero, values={k: v.copy() for k, v in vals.items()}, meta={"laws_reference": "stress_free",
                                                                             "increments": dx.copy()})
