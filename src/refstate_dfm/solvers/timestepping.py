"""Implicit Euler time loop: constant or scheduled steps, cut and retry on Newton failure.

The loop is physics-free: ``step(x_prev, t, dt) -> NewtonResult`` solves one implicit Euler step
from the previous state ``x_prev`` to time ``t + dt`` (it raises :class:`NewtonError` when it
fails). After a failure the step is cut by ``cut_factor`` and retried, at most ``max_cuts``
times in a row; after a success the step may grow again (``growth``) up to the scheduled one.
"""
from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from ..errors import NumericalError
from .newton import NewtonError, NewtonResult


@dataclass(frozen=True)
class TimeSchedule:
    """End time and step; ``steps`` (explicit step lengths) overrides ``time_step``."""

    end_time: float
    time_step: float
    steps: Sequence[float] | None = None
    cut_factor: float = 0.5
    max_cuts: int = 6
    growth: float = 2.0

    def __post_init__(self) -> None:
        if not self.end_time > 0:
            raise ValueError(f"end_time must be > 0, got {self.end_time}")
        if not self.time_step > 0:
            raise ValueError(f"time_step must be > 0, got {self.time_step}")
        if self.steps is not None and any(not s > 0 for s in self.steps):
            raise ValueError("every scheduled step must be > 0")
        if not 0 < self.cut_factor < 1:
            raise ValueError(f"cut_factor must be in (0, 1), got {self.cut_factor}")

    def planned(self) -> list[float]:
        """The scheduled step lengths, the last one shortened to land on ``end_time``."""
        if self.steps is not None:
            return list(self.steps)
        n = int(np.floor(self.end_time / self.time_step + 1e-9))
        out = [self.time_step] * n
        rest = self.end_time - n * self.time_step
        if rest > 1e-9 * self.time_step:
            out.append(rest)
        return out


@dataclass
class StepRecord:
    time: float
    dt: float
    newton_iterations: int
    cuts: int
    result: NewtonResult = field(repr=False)


class TimeSteppingError(NumericalError):
    """A step failed even after the allowed number of cuts; carries the last Newton error."""

    def __init__(self, message: str, records: list[StepRecord], cause: NewtonError) -> None:
        super().__init__(message)
        self.records = records
        self.cause = cause


def run_implicit_euler(step: Callable[[np.ndarray, float, float], NewtonResult], x0: np.ndarray,
                       schedule: TimeSchedule, t0: float = 0.0,
                       on_step: Callable[[StepRecord, np.ndarray], None] | None = None
                       ) -> tuple[np.ndarray, list[StepRecord]]:
    """March from ``x0`` at ``t0`` over ``schedule``; return the final state and step records."""
    x, t = np.array(x0, dtype=float, copy=True), t0
    records: list[StepRecord] = []
    targets = np.cumsum(schedule.planned()) + t0
    dt_try = schedule.planned()[0]
    for target in targets:
        while t < target - 1e-12 * max(1.0, abs(target)):
            dt = min(dt_try, target - t)
            cuts = 0
            while True:
                try:
                    res = step(x, t, dt)
                    break
                except NewtonError as e:
                    cuts += 1
                    if cuts > schedule.max_cuts:
                        raise TimeSteppingError(
                            f"step from t = {t:.6g} failed after {schedule.max_cuts} cuts "
                            f"(last dt = {dt:.3g}): {e}", records, e) from e
                    dt *= schedule.cut_factor
            x, t = res.x, t + dt
            rec = StepRecord(time=t, dt=dt, newton_iterations=res.iterations, cuts=cuts, result=res)
            records.append(rec)
            if on_step is not None:
                on_step(rec, x)
            dt_try = dt * (schedule.growth if cuts == 0 else 1.0)
    return x, records
