"""Semi-smooth Newton with backtracking line search, state logging and explanatory failures.

The solver knows nothing about physics: it gets a function ``F(x) -> (residual, Jacobian)``, and
optionally a function ``state(x)`` returning an integer state per fracture cell (0 open, 1 stick,
2 slip) that is logged and used to name the cells that keep flipping when Newton fails.

Convergence: ``|D_r r|_rms <= residual_tol`` and either ``|D_x dx|_rms <= increment_tol`` or
the iteration was a full step that changed no contact state (then the semi-smooth
linearization was exact on the current branch, so a small residual is conclusive). ``D_r``,
``D_x`` are diagonal scalings (default 1). A point whose scaled residual is already below the
tolerance is accepted with zero iterations.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Callable

import numpy as np
import scipy.sparse as sps

from .linear import DirectSolver, LinearSolverError

Residual = Callable[[np.ndarray], tuple[np.ndarray, sps.spmatrix]]


@dataclass(frozen=True)
class NewtonOptions:
    residual_tol: float = 1e-10
    increment_tol: float = 1e-10
    max_iterations: int = 50
    line_search: bool = True
    min_step: float = 1.0 / 64.0
    armijo: float = 1e-4
    linear_solver: str = "auto"  # backend name, see solvers.linear.DirectSolver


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


@dataclass
class NewtonResult:
    x: np.ndarray
    converged: bool
    iterations: int
    history: list[NewtonIteration] = field(default_factory=list)
    initial_residual_norm: float = 0.0

    @property
    def seconds_assemble(self) -> float:
        return sum(h.seconds_assemble for h in self.history)

    @property
    def seconds_solve(self) -> float:
        return sum(h.seconds_solve for h in self.history)


class NewtonError(RuntimeError):
    """Newton failed; ``reason`` is one of 'max_iterations', 'singular', 'non_finite'."""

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
) -> NewtonResult:
    """Solve ``F(x) = 0`` from ``x0``; raise :class:`NewtonError` explaining any failure.

    ``describe(rows)`` / ``describe_unknowns(cols)`` turn equation and unknown indices into names
    (e.g. "momentum[cell 17, component 0]") for error messages. ``solver`` reuses a
    :class:`DirectSolver` across Newton solves (a pardiso handle is costly to create).
    ``residual(x)`` evaluates the residual alone for line-search trial points (default: ``fun``).
    """
    res_only = residual or (lambda y: fun(y)[0])
    name = describe or (lambda idx: f"indices {np.asarray(idx)[:10].tolist()}")
    name_cols = describe_unknowns or name
    x = np.array(x0, dtype=float, copy=True)
    history: list[NewtonIteration] = []
    t0 = time.perf_counter()
    r, jac = fun(x)
    t_asm = time.perf_counter() - t0
    _check_finite(r, "residual", history, name)
    rnorm = _rms(residual_scale * r)
    result = NewtonResult(x=x, converged=False, iterations=0, history=history, initial_residual_norm=rnorm)
    s_prev = None if state is None else state(x)
    if rnorm <= options.residual_tol:
        result.converged = True
        return result
    flips: dict[int, int] = {}
    solver = solver if solver is not None else DirectSolver(options.linear_solver)
    for it in range(1, options.max_iterations + 1):
        t1 = time.perf_counter()
        try:
            dx = -solver.factorize(jac)(r)
        except LinearSolverError as e:
            raise NewtonError("singular", f"singular Jacobian at iteration {it}: {e}; "
                              f"{_singular_hint(sps.csr_matrix(jac), name, name_cols)}", history) from e
        t_sol = time.perf_counter() - t1
        step = 1.0
        t2 = time.perf_counter()
        x_new = x + dx
        r_new, jac_new = fun(x_new)
        if options.line_search and rnorm > options.residual_tol:
            # (below the residual tolerance the Armijo test only sees round-off: full steps)
            trial = r_new
            # a non-finite trial is never accepted: halve down to 1e-12 then; the Armijo
            # sufficient decrease is sought down to min_step only
            while ((not np.all(np.isfinite(trial)) and step > 1e-12) or
                   (np.all(np.isfinite(trial)) and step > options.min_step and
                    _rms(residual_scale * trial) > (1 - options.armijo * step) * rnorm)):
                step *= 0.5
                trial = res_only(x + step * dx)  # trial points need no Jacobian
            if _rms(residual_scale * trial) > rnorm and np.all(np.isfinite(trial)):
                step = 1.0  # no sufficient decrease down to min_step: take the full semi-smooth step
            if step < 1.0:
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
            flips[int(c)] = flips.get(int(c), 0) + 1
        s_prev = s
        history.append(NewtonIteration(it, rnorm, inc, step, _counts(s), changed, t_asm, t_sol))
        settled = step == 1.0 and changed.size == 0
        if rnorm <= options.residual_tol and (inc <= options.increment_tol or settled):
            result.x, result.converged, result.iterations = x, True, it
            return result
    cycling = np.array(sorted(c for c, n in flips.items() if n >= 2), dtype=int)
    msg = (f"Newton did not converge in {options.max_iterations} iterations: residual "
           f"{history[-1].residual_norm:.3e}, increment {history[-1].increment_norm:.3e}")
    if cycling.size:
        msg += f"; fracture cells flipping state repeatedly: {cycling[:20].tolist()}"
    msg += "; residual history " + ", ".join(f"{h.residual_norm:.2e}" for h in history[-8:])
    raise NewtonError("max_iterations", msg, history, cycling)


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
