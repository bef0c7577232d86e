"""Semi-smooth Newton with backtracking line search, state logging and explanatory failures.

The solver knows nothing about physics: it gets a function ``F(x) -> (residual, Jacobian)``, and
optionally a function ``state(x)`` returning an integer state per fracture cell (0 open, 1 stick,
2 slip) that is logged and used to name the cells that keep flipping when Newton fails.

Convergence: ``|D_r r|_rms <= residual_tol`` and either ``|D_x dx|_rms <= increment_tol`` or
the iteration was a full step that changed no contact state (then the semi-smooth
linearization was exact on the current branch, so a small residual is conclusive). ``D_r``,
``D_x`` are diagonal scalings (default 1). A point whose scaled residual is already below the
tolerance is accepted with zero iterations, and no linear system is solved (the initializer's
steps that start at rest cost one assembly). ``NewtonResult.linear`` counts the solver's work
(analyses, numeric factorizations, reused ones, solves; ``solvers.linear.SolverStats``).

With ``roundoff`` > 0 the residual tolerance is never below ``roundoff eps |x|_inf``: with rows
equilibrated to unit max entry the residual cannot be evaluated more accurately than that (it
matters when the unknowns are large in the scaled units, e.g. a layer 1e8 times softer than the
characteristic stiffness carrying the rest of the domain on top of it).

Globalization and guards (issue 9, docs/contact_mechanics.md §7):

* **Armijo backtracking** (``line_search``): halve the step until
  ``|r(x + s dx)| <= (1 - armijo s) |r(x)|``, down to ``min_step``; a trial with a non-finite
  residual is never accepted (halving continues down to 1e-12). Without sufficient decrease down
  to ``min_step`` the largest *admissible* step is taken (the semi-smooth step may have to cross
  a kink to change the active set). ``step_limit(x, dx)`` (optional) returns the largest
  admissible step in (0, 1] — the constraint-aware part, e.g. pressures kept where the fluid
  density law is valid; every trial, the fallback included, respects it.
* **State-cycling guard** (``freeze_after`` > 0 together with a ``freeze`` hook): a cell that has
  changed its state ``freeze_after`` times is frozen in its current state — ``freeze(branches)``
  is called with one entry per cell, the forced state or -1 (free), and later evaluations of
  ``fun`` use that branch for the cell. When Newton converges with frozen cells, the true
  (unfrozen) residual is evaluated at the solution: below the tolerance the frozen states are
  consistent and the solve has converged; otherwise every cell is unfrozen, freezing is
  disabled and Newton continues with the remaining iterations; if it still fails the reason is
  ``'cycling'`` and the message names the cells and their state sequences. Frozen branches
  can also hold Newton in a cycle or a stall that never converges (a branch without a root):
  after ``release_after`` iterations in a row with cells frozen and no new lowest residual
  (by the Armijo fraction), every cell is unfrozen and the guard switched off, as after a failed
  verification (``NewtonResult.released``). Measured: the open-dominated Salt Cove demo scene
  at 1 m / 30 m, which failed with ``'cycling'``, initializes (docs/contact_mechanics.md §8.2).

Failure reasons (:class:`NewtonError.reason`):

* ``'max_iterations'``: no convergence within ``max_iterations`` (cells flipping at least twice
  are named, with the residual history);
* ``'cycling'``: the cycling guard froze cells and the frozen state was not consistent (or
  Newton did not converge even with the frozen cells); names the cells and their states;
* ``'singular'``: the Jacobian could not be factorized (empty equations/unknowns named);
* ``'linear_solver'``: an iterative linear solve did not converge (its residual history named);
* ``'non_finite'``: a residual had NaN/inf entries (their equations named).
"""
from __future__ import annotations

import logging
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sps

from ..errors import NumericalError
from .linear import DirectSolver, KrylovError, LinearSolverError, SolverStats

Residual = Callable[[np.ndarray], tuple[np.ndarray, sps.spmatrix]]
REASONS = ("max_iterations", "cycling", "singular", "non_finite", "linear_solver")
STATE_NAMES = ("open", "stick", "slip")
log = logging.getLogger(__name__)


@dataclass(frozen=True)
class NewtonOptions:
    residual_tol: float = 1e-10
    increment_tol: float = 1e-10
    max_iterations: int = 50
    line_search: bool = True
    min_step: float = 1.0 / 64.0
    armijo: float = 1e-4
    linear_solver: str = "auto"  # backend name, see solvers.linear.DirectSolver
    freeze_after: int = 0  # state-cycling guard: freeze a cell after this many state changes (0: off)
    #: the guard's release: with cells frozen, this many iterations in a row without a new lowest
    #: residual unfreeze every cell and switch the guard off (the frozen branches hold Newton in a
    #: cycle or a stall); 0: never released
    release_after: int = 6
    #: round-off floor: the residual tolerance is max(residual_tol, roundoff eps |x|_inf); 0: off.
    #: For rows equilibrated to unit max entry, evaluating r(x) already errs by ~eps nnz_row |x|_inf
    roundoff: float = 0.0
    #: iterate at least this often even when the start already meets the tolerance (the
    #: initializer's refinement of an X0 whose max-norm at-rest residual is above it)
    min_iterations: int = 0

    def __post_init__(self) -> None:
        if self.freeze_after < 0:
            raise ValueError(f"freeze_after must be >= 0, got {self.freeze_after}")
        if self.release_after < 0:
            raise ValueError(f"release_after must be >= 0, got {self.release_after}")
        if not 0 < self.min_step <= 1:
            raise ValueError(f"min_step must be in (0, 1], got {self.min_step}")


@dataclass(frozen=True)
class NewtonIteration:
    """One logged iteration (after the update)."""

    iteration: int
    residual_norm: float
    increment_norm: float
    step: float
    state_counts: tuple[int, int, int] | None
    changed: np.ndarray  # indices of cells whose state changed in this iteration
    seconds_assemble: float
    seconds_solve: float
    frozen: int = 0  # cells frozen by the cycling guard after this iteration


@dataclass
class NewtonResult:
    x: np.ndarray
    converged: bool
    iterations: int
    history: list[NewtonIteration] = field(default_factory=list)
    initial_residual_norm: float = 0.0
    frozen: int = 0  # cells frozen at convergence (their frozen states were verified)
    frozen_cells: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=int))
    released: bool = False  # the guard released its frozen cells after a stall (``release_after``)
    #: the linear-solver work of this solve (analyses, numeric factorizations, reuses, solves)
    linear: SolverStats = field(default_factory=SolverStats)

    @property
    def factorizations(self) -> int:
        """Numeric factorizations (a reused analysis or ordering included; reused factors not)."""
        return self.linear.factorizations

    @property
    def linear_solves(self) -> int:
        return self.linear.solves

    @property
    def seconds_assemble(self) -> float:
        return sum(h.seconds_assemble for h in self.history)

    @property
    def seconds_solve(self) -> float:
        return sum(h.seconds_solve for h in self.history)

    @property
    def flips(self) -> int:
        """Total number of contact-state changes over the iterations."""
        return int(sum(h.changed.size for h in self.history))


class NewtonError(NumericalError):
    """Newton failed; ``reason`` is one of :data:`REASONS` (see the module docstring):
    'max_iterations', 'cycling', 'singular', 'non_finite', 'linear_solver'. ``cells`` are the flipping/cycling
    fracture cells or the non-finite equations; ``history`` the iterations done."""

    def __init__(self, reason: str, message: str, history: list[NewtonIteration],
                 cells: np.ndarray | None = None) -> None:
        super().__init__(message)
        self.reason = reason
        self.history = history
        self.cells = np.zeros(0, dtype=int) if cells is None else cells


def _rms(v: np.ndarray) -> float:
    return float(np.sqrt(np.mean(v**2))) if v.size else 0.0


def _counts(s: np.ndarray | None) -> tuple[int, int, int] | None:
    return None if s is None else tuple(int(np.count_nonzero(s == k)) for k in range(3))


def _finite(v: np.ndarray) -> bool:
    return bool(np.all(np.isfinite(v)))


def newton(
    fun: Residual,
    x0: np.ndarray,
    options: NewtonOptions = NewtonOptions(),
    *,
    residual_scale: np.ndarray | float = 1.0,
    increment_scale: np.ndarray | float = 1.0,
    state: Callable[[np.ndarray], np.ndarray] | None = None,
    describe: Callable[[np.ndarray], str] | None = None,
    describe_unknowns: Callable[[np.ndarray], str] | None = None,
    solver: DirectSolver | None = None,
    residual: Callable[[np.ndarray], np.ndarray] | None = None,
    step_limit: Callable[[np.ndarray, np.ndarray], float] | None = None,
    freeze: Callable[[np.ndarray], None] | None = None,
    offset: np.ndarray | None = None,
) -> NewtonResult:
    """Solve ``F(x) = 0`` from ``x0``; raise :class:`NewtonError` explaining any failure.

    ``describe(rows)`` / ``describe_unknowns(cols)`` turn equation and unknown indices into names
    (e.g. "momentum[cell 17, component 0]") for error messages. ``solver`` reuses a
    :class:`DirectSolver` across Newton solves (a pardiso handle is costly to create).
    ``residual(x)`` evaluates the residual alone for line-search trial points (default: ``fun``).
    ``offset``: when ``x`` is an increment over a state (in the same units), that state; the
    round-off floor of the tolerance (``options.roundoff``) is taken of ``offset + x``.
    ``step_limit(x, dx)``: largest admissible step in (0, 1]; ``freeze(branches)``: the hook of
    the state-cycling guard (module docstring; needs ``state`` and ``options.freeze_after > 0``).
    """
    res_only = residual or (lambda y: fun(y)[0])
    name = describe or (lambda idx: f"indices {np.asarray(idx)[:10].tolist()}")
    name_cols = describe_unknowns or name
    x = np.array(x0, dtype=float, copy=True)
    history: list[NewtonIteration] = []
    solver = solver if solver is not None else DirectSolver(options.linear_solver)
    stats0 = solver.stats.copy()
    guard = freeze is not None and state is not None and options.freeze_after > 0
    t0 = time.perf_counter()
    if guard:
        freeze(np.full(np.asarray(state(x)).size, -1, dtype=int))
    r, jac = fun(x)
    t_asm = time.perf_counter() - t0
    _check_finite(r, "residual", history, name)
    rnorm = _rms(residual_scale * r)
    result = NewtonResult(x=x, converged=False, iterations=0, history=history, initial_residual_norm=rnorm)
    s_prev = None if state is None else state(x)
    if rnorm <= residual_tolerance(options, x, offset) and options.min_iterations <= 0:
        result.converged = True
        return result
    flips: dict[int, int] = {}
    seq: dict[int, list[int]] = {}  # state sequence of each cell that changed (for messages)
    frozen = None if s_prev is None else np.full(s_prev.size, -1, dtype=int)
    ever_frozen = np.zeros(0, dtype=int)
    verify_failed = released = False
    best, stalled = np.inf, 0  # lowest residual while cells are frozen, iterations since

    def rebranch(y: np.ndarray, branches: np.ndarray, what: str):
        """The residual, Jacobian and scaled norm at ``y`` with the frozen ``branches``, and its seconds."""
        t = time.perf_counter()
        freeze(branches.copy())
        r_b, jac_b = fun(y)
        _check_finite(r_b, what, history, name)
        return r_b, jac_b, _rms(residual_scale * r_b), time.perf_counter() - t

    for it in range(1, options.max_iterations + 1):
        t1 = time.perf_counter()
        try:
            dx = -solver.factorize(jac)(r)
        except KrylovError as e:
            raise NewtonError("linear_solver", f"the linear solve of iteration {it} did not converge: {e}",
                              history) from e
        except LinearSolverError as e:
            raise NewtonError("singular", f"singular Jacobian at iteration {it}: {e}; "
                              f"{_singular_hint(sps.csr_matrix(jac), name, name_cols)}", history) from e
        t_sol = time.perf_counter() - t1
        t2 = time.perf_counter()
        smax = 1.0 if step_limit is None else float(min(1.0, max(step_limit(x, dx), 0.0)))
        step = smax
        x_new = x + step * dx
        r_new, jac_new = fun(x_new)
        if options.line_search and rnorm > residual_tolerance(options, x, offset):
            # (below the residual tolerance the Armijo test only sees round-off: full steps)
            trial = r_new
            # a non-finite trial is never accepted: halve down to 1e-12 then; the Armijo
            # sufficient decrease is sought down to min_step only
            ref_norm = rnorm
            while ((not _finite(trial) and step > 1e-12) or
                   (_finite(trial) and step > options.min_step * smax and
                    _rms(residual_scale * trial) > (1 - options.armijo * step) * ref_norm)):
                step *= 0.5
                trial = res_only(x + step * dx)  # trial points need no Jacobian
            if _finite(trial) and _rms(residual_scale * trial) > ref_norm:
                # no decrease down to min_step: take the largest admissible semi-smooth step
                # (it may have to cross a kink; a bounded-increase or best-trial rule instead
                # stalls the contact cases, measured), unless that one is not finite
                step = smax if _finite(r_new) else step
            if step != smax:
                x_new = x + step * dx
                r_new, jac_new = fun(x_new)
        t_asm = time.perf_counter() - t2
        _check_finite(r_new, f"residual after iteration {it}", history, name)
        x, r, jac = x_new, r_new, jac_new
        rnorm = _rms(residual_scale * r)
        inc = _rms(increment_scale * step * dx)
        s = None if state is None else state(x)
        changed = np.zeros(0, dtype=int) if s is None else np.flatnonzero(s != s_prev)
        for c in changed:
            c = int(c)
            flips[c] = flips.get(c, 0) + 1
            seq.setdefault(c, [int(s_prev[c])]).append(int(s[c]))
        s_prev = s
        settled = step == 1.0 and changed.size == 0
        n_frozen = 0 if frozen is None else int(np.count_nonzero(frozen >= 0))
        tol = residual_tolerance(options, x, offset)
        if rnorm <= tol and (inc <= options.increment_tol or settled):
            if n_frozen == 0:
                history.append(NewtonIteration(it, rnorm, inc, step, _counts(s), changed, t_asm, t_sol, 0))
                result.x, result.converged, result.iterations = x, True, it
                result.linear, result.released = solver.stats.since(stats0), released
                return result
            # verification of the frozen states: the true residual at the solution
            cells = np.flatnonzero(frozen >= 0)
            frozen[:] = -1
            r, jac, rnorm, dt = rebranch(x, frozen, f"unfrozen residual after iteration {it}")
            t_asm += dt
            history.append(NewtonIteration(it, rnorm, inc, step, _counts(s), changed, t_asm, t_sol, 0))
            if rnorm <= tol:
                log.info("Newton converged with %d frozen cells (frozen states verified)", cells.size)
                result.x, result.converged, result.iterations = x, True, it
                result.frozen, result.frozen_cells = int(cells.size), cells
                result.linear, result.released = solver.stats.since(stats0), released
                return result
            log.info("frozen states of cells %s are inconsistent (true residual %.3e): unfrozen",
                     cells[:20].tolist(), rnorm)
            verify_failed, guard = True, False
            continue
        if guard:
            new = np.array([c for c, n in flips.items() if n >= options.freeze_after and frozen[c] < 0],
                           dtype=int)
            if new.size:
                frozen[new] = s[new]
                ever_frozen = np.union1d(ever_frozen, new)
                n_frozen = int(np.count_nonzero(frozen >= 0))
                r, jac, rnorm, dt = rebranch(x, frozen, f"residual with frozen cells after iteration {it}")
                t_asm += dt
                best, stalled = rnorm, 0  # new branches: the stall count restarts
            elif n_frozen:
                best, stalled = (rnorm, 0) if rnorm < (1 - options.armijo) * best else (best, stalled + 1)
                if options.release_after and stalled >= options.release_after:
                    log.info("no decrease with %d frozen cells in %d iterations: released", n_frozen, stalled)
                    frozen[:] = -1
                    r, jac, rnorm, dt = rebranch(x, frozen, f"unfrozen residual after iteration {it}")
                    t_asm += dt
                    n_frozen, released, guard = 0, True, False
        history.append(NewtonIteration(it, rnorm, inc, step, _counts(s), changed, t_asm, t_sol, n_frozen))
    if freeze is not None and frozen is not None and np.any(frozen >= 0):
        freeze(np.full(frozen.size, -1, dtype=int))  # leave the hook free for the caller
    tail = "; residual history " + ", ".join(f"{h.residual_norm:.2e}" for h in history[-8:])
    if ever_frozen.size:
        what = ("the frozen states were inconsistent (true residual above tolerance) and the "
                "unfrozen iteration did not converge" if verify_failed else
                f"Newton stalled with them frozen ({options.release_after} iterations without "
                "decrease), they were released and the unfrozen iteration did not converge" if released else
                "Newton did not converge even with them frozen")
        raise NewtonError("cycling", f"Newton did not converge in {options.max_iterations} iterations: "
                          f"fracture cells cycling between contact states (frozen after "
                          f"{options.freeze_after} changes; {what}): {_sequences(ever_frozen, seq)}"
                          + tail, history, ever_frozen)
    cycling = np.array(sorted(c for c, n in flips.items() if n >= 2), dtype=int)
    msg = (f"Newton did not converge in {options.max_iterations} iterations: residual "
           f"{history[-1].residual_norm:.3e}, increment {history[-1].increment_norm:.3e}")
    if cycling.size:
        msg += f"; fracture cells flipping state repeatedly: {cycling[:20].tolist()}"
    raise NewtonError("max_iterations", msg + tail, history, cycling)


def _sequences(cells: np.ndarray, seq: dict[int, list[int]], limit: int = 12) -> str:
    """'cell 3: stick>slip>stick, ...' for the first ``limit`` cells."""
    parts = []
    for c in cells[:limit]:
        states = seq.get(int(c), [])[-6:]
        parts.append(f"cell {int(c)}: " + ">".join(STATE_NAMES[k] if 0 <= k < 3 else str(k) for k in states))
    more = f" (+{cells.size - limit} more)" if cells.size > limit else ""
    return ", ".join(parts) + more


def residual_tolerance(options: NewtonOptions, x: np.ndarray, offset: np.ndarray | None = None) -> float:
    """The residual tolerance at ``x``: ``residual_tol``, raised to the round-off floor
    ``roundoff eps |x|_inf`` (a residual smaller than its own evaluation error cannot be asked),
    capped at sqrt(eps)."""
    if options.roundoff <= 0.0 or x.size == 0:
        return options.residual_tol
    eps = np.finfo(float).eps
    size = float(np.abs(x if offset is None else offset + x).max())
    # never above sqrt(eps): a state whose residual cannot be evaluated to half the digits (e.g.
    # one running away without equilibrium) is not converged
    return max(options.residual_tol, min(options.roundoff * eps * size, np.sqrt(eps)))


def _check_finite(r: np.ndarray, what: str, history: list, name: Callable[[np.ndarray], str]) -> None:
    bad = np.flatnonzero(~np.isfinite(r))
    if bad.size:
        raise NewtonError("non_finite", f"non-finite {what} in {name(bad)}", history, bad)


def _singular_hint(jac: sps.csr_matrix, name: Callable[[np.ndarray], str],
                   name_cols: Callable[[np.ndarray], str]) -> str:
    zero_rows = np.flatnonzero(np.diff(jac.indptr) == 0)
    col_nnz = np.bincount(jac.indices, minlength=jac.shape[1])
    zero_cols = np.flatnonzero(col_nnz == 0)
    parts = []
    if zero_rows.size:
        parts.append(f"empty equations: {name(zero_rows)}")
    if zero_cols.size:
        parts.append(f"unknowns no equation depends on: {name_cols(zero_cols)}")
    if not parts:
        parts.append("no empty rows or columns; likely a rigid-body mode or a floating block "
                     "(traction boundaries on all sides, or matrix blocks cut out by fractures)")
    return "; ".join(parts)
