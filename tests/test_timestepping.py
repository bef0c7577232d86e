"""Implicit Euler loop: schedule, step cutting on Newton failure, growth."""
from __future__ import annotations

import numpy as np
import pytest

from refstate_dfm.ad import variable
from refstate_dfm.solvers.newton import NewtonError, NewtonOptions, newton
from refstate_dfm.solvers.timestepping import TimeSchedule, TimeSteppingError, run_implicit_euler

K = 3.0


def euler_step(limit: float = np.inf):
    """Implicit Euler for y' = -K y, failing (like a diverging Newton) when dt > limit."""
    def step(y_prev, t, dt):
        if dt > limit:
            raise NewtonError("max_iterations", f"dt {dt} too large", [])
        def fun(y):
            a = variable("y", y)
            r = (a - y_prev) * (1.0 / dt) + a * K
            return r.val, r.block("y", y.size)
        return newton(fun, y_prev, NewtonOptions(residual_tol=1e-14, increment_tol=1e-14))
    return step


def test_constant_steps_match_the_closed_form_recursion() -> None:
    y, recs = run_implicit_euler(euler_step(), np.array([1.0]), TimeSchedule(end_time=1.0, time_step=0.1))
    assert len(recs) == 10 and recs[-1].time == pytest.approx(1.0)
    assert y[0] == pytest.approx((1 + K * 0.1) ** -10, rel=1e-12)
    assert all(r.newton_iterations == 1 for r in recs)  # linear problem: one Newton step


def test_failed_steps_are_cut_and_retried() -> None:
    y, recs = run_implicit_euler(euler_step(limit=0.3), np.array([1.0]), TimeSchedule(end_time=1.0, time_step=1.0))
    assert recs[-1].time == pytest.approx(1.0)
    assert recs[0].cuts == 2 and recs[0].dt == pytest.approx(0.25)
    assert sum(r.dt for r in recs) == pytest.approx(1.0)
    expected = np.prod([1.0 / (1 + K * r.dt) for r in recs])
    assert y[0] == pytest.approx(expected, rel=1e-12)


def test_gives_up_with_the_cause() -> None:
    with pytest.raises(TimeSteppingError, match="failed after 3 cuts") as e:
        run_implicit_euler(euler_step(limit=1e-6), np.array([1.0]),
                           TimeSchedule(end_time=1.0, time_step=1.0, max_cuts=3))
    assert isinstance(e.value.cause, NewtonError)


def test_schedule_validation_and_explicit_steps() -> None:
    assert TimeSchedule(end_time=1.0, time_step=0.3).planned() == pytest.approx([0.3, 0.3, 0.3, 0.1])
    _, recs = run_implicit_euler(euler_step(), np.array([1.0]), TimeSchedule(1.0, 1.0, steps=[0.5, 0.25, 0.25]))
    assert [r.dt for r in recs] == [0.5, 0.25, 0.25]
    with pytest.raises(ValueError, match="time_step"):
        TimeSchedule(end_time=1.0, time_step=0.0)
