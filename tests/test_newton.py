"""Semi-smooth Newton: convergence, line search, and failures that explain themselves."""
from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sps

from refstate_dfm.ad import functions as af
from refstate_dfm.ad import variable
from refstate_dfm.solvers.newton import NewtonError, NewtonOptions, newton


def ad_residual(expr):
    def fun(x):
        r = expr(variable("x", x))
        return r.val, r.block("x", x.size)
    return fun


def test_smooth_system_converges_quadratically() -> None:
    fun = ad_residual(lambda x: af.exp(x) - 2.0 + 0.1 * (x * x))
    res = newton(fun, np.zeros(3), NewtonOptions(residual_tol=1e-13, increment_tol=1e-12))
    assert res.converged and res.iterations <= 6
    r = [h.residual_norm for h in res.history]
    # quadratic: each residual about the square of the previous (relative to O(1) start)
    assert r[-2] < 1e-6 and r[-1] < 1e-12


def test_complementarity_lcp_finite_termination() -> None:
    # min(x, M x + q) = 0 (an LCP): semi-smooth Newton terminates once the active set is right
    rng = np.random.default_rng(0)
    a = rng.normal(size=(6, 6))
    m = sps.csr_matrix(a @ a.T + 6 * np.eye(6))
    q = rng.normal(size=6)
    res = newton(ad_residual(lambda x: af.minimum(x, m @ x + q)), np.ones(6),
                 NewtonOptions(residual_tol=1e-12, increment_tol=1e-12), state=lambda x: (x > 1e-12).astype(int))
    x = res.x
    assert res.converged and res.iterations <= 8
    w = m @ x + q
    assert np.all(x >= -1e-12) and np.all(w >= -1e-10) and abs(x @ w) < 1e-10


def test_zero_iterations_when_already_converged() -> None:
    res = newton(ad_residual(lambda x: x * 2.0), np.zeros(4))
    assert res.converged and res.iterations == 0 and not res.history


@pytest.mark.filterwarnings("ignore:overflow encountered")
def test_line_search_globalizes_arctan() -> None:
    # plain Newton diverges for arctan from x0 = 3; backtracking converges
    fun = ad_residual(lambda x: x.apply(np.arctan(x.val), 1.0 / (1.0 + x.val**2)))
    with pytest.raises(NewtonError):
        newton(fun, np.array([3.0]), NewtonOptions(line_search=False, max_iterations=10))
    res = newton(fun, np.array([3.0]), NewtonOptions(max_iterations=30))
    assert res.converged and abs(res.x[0]) < 1e-10
    assert min(h.step for h in res.history) < 1.0


def test_singular_jacobian_names_the_empty_equation() -> None:
    def fun(x):
        return np.array([x[0] - 1.0, 0.0 * x[1] + 1.0]), sps.csr_matrix(np.array([[1.0, 0.0], [0.0, 0.0]]))
    with pytest.raises(NewtonError, match="empty equations") as e:
        newton(fun, np.zeros(2), NewtonOptions(linear_solver="scipy"), describe=lambda i: f"rows {list(i)}")
    assert e.value.reason == "singular"


@pytest.mark.filterwarnings("ignore:invalid value encountered in log")
def test_non_finite_residual_is_located() -> None:
    fun = ad_residual(lambda x: af.log(x))
    with pytest.raises(NewtonError, match=r"non-finite residual") as e:
        newton(fun, np.array([1.0, -1.0]))
    assert e.value.reason == "non_finite" and e.value.cells.tolist() == [1]


def test_max_iterations_reports_flipping_cells() -> None:
    # |x| - 1e-3 sign-flips every step from a symmetric start: the state keeps changing
    def fun(x):
        r = af.abs(variable("x", x)) + 1.0
        return r.val, r.block("x", x.size) + sps.eye(x.size) * 0.0
    with pytest.raises(NewtonError, match="did not converge") as e:
        newton(fun, np.array([0.5, -0.5]), NewtonOptions(max_iterations=6, line_search=False),
               state=lambda x: (x > 0).astype(int))
    assert e.value.reason == "max_iterations"
    assert e.value.cells.tolist() == [0, 1]
    assert "flipping state repeatedly: [0, 1]" in str(e.value)
