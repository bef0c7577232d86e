"""Sparse direct solver backends."""
from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sps

from refstate_dfm.solvers.linear import DirectSolver, LinearSolverError, pardiso_available, solve


def system(n: int = 300):
    a = sps.random(n, n, density=0.02, random_state=1, format="csr") + sps.eye(n) * 4.0
    return a.tocsr(), np.arange(n, dtype=float)


@pytest.mark.parametrize("backend", ["scipy", "auto"] + (["pardiso"] if pardiso_available() else []))
def test_backends_solve(backend: str) -> None:
    a, b = system()
    x = solve(a, b, backend)
    assert np.abs(a @ x - b).max() < 1e-10 * np.abs(b).max()


def test_reused_solver_and_threshold() -> None:
    a, b = system()
    s = DirectSolver("auto", pardiso_min_size=10_000)
    assert s.factorize(a).backend == "scipy"  # small systems go to SuperLU
    if pardiso_available():
        p = DirectSolver("pardiso")
        for k in (1.0, 2.0):
            x = p.factorize(a * k)(b)
            assert np.abs(k * (a @ x) - b).max() < 1e-9 * np.abs(b).max()


@pytest.mark.parametrize("backend", ["scipy"] + (["pardiso"] if pardiso_available() else []))
def test_one_solver_for_systems_of_different_sizes(backend: str) -> None:
    """A reused solver handle given a matrix of another size analyses it afresh (it once tried to
    unite the two patterns and raised "inconsistent shapes"); back to the first size it solves
    that system again."""
    s = DirectSolver(backend, pardiso_min_size=1, reduce_min_size=1)
    for n in (300, 500, 300):
        a, b = system(n)
        x = s.factorize(a)(b)
        assert np.abs(a @ x - b).max() < 1e-10 * np.abs(b).max()


def test_singular_and_bad_input() -> None:
    a = sps.csr_matrix(np.array([[1.0, 0.0], [0.0, 0.0]]))
    with pytest.raises(LinearSolverError, match="empty rows \\[1\\]"):
        solve(a, np.ones(2), "scipy")
    with pytest.raises(LinearSolverError, match="singular"):
        solve(sps.csr_matrix(np.array([[1.0, 1.0], [1.0, 1.0]])), np.ones(2), "scipy")
    with pytest.raises(LinearSolverError, match="non-finite"):
        solve(sps.csr_matrix(np.array([[np.nan, 0.0], [0.0, 1.0]])), np.ones(2), "scipy")
    with pytest.raises(LinearSolverError, match="unknown linear solver"):
        DirectSolver("umfpack")


def test_scipy_backend_can_equilibrate_badly_scaled_systems() -> None:
    """A = D1 B D2 with D1, D2 over 16 decades (B well conditioned): SuperLU on A itself loses
    two digits in the scaled solution D2 x (4.1e-11 measured) that the equilibrated solve keeps
    (4.7e-13). On Mandel's Biot matrix (h = 0.25 m, dt = 0.39 s) the same equilibration took
    the p error from 7.3e-4 (polluted by the solve) to 2.79e-4, pardiso's value."""
    import scipy.sparse.linalg as spla

    n = 400
    rng = np.random.default_rng(0)
    b0 = sps.random(n, n, density=0.02, random_state=2, format="csr") + sps.eye(n) * 4.0
    d1, d2 = 10.0 ** rng.uniform(-8, 8, n), 10.0 ** rng.uniform(-8, 8, n)
    a = (sps.diags(d1) @ b0 @ sps.diags(d2)).tocsr()
    y = rng.standard_normal(n)
    x = y / d2
    b = a @ x

    def scaled_error(z: np.ndarray) -> float:
        return float(np.abs(d2 * (z - x)).max() / np.abs(y).max())

    raw = spla.splu(a.tocsc(), permc_spec="COLAMD").solve(b)
    assert scaled_error(raw) > 1e-11  # the unscaled factorization (why we equilibrate)
    assert scaled_error(solve(a, b, "scipy")) == scaled_error(raw)  # off by default
    assert scaled_error(solve(a, b, "scipy", equilibrate=True)) < 2e-12
    many = solve(a, np.column_stack([b, 2 * b]), "scipy", equilibrate=True)  # several right-hand sides
    assert many.shape == (n, 2) and scaled_error(many[:, 1] / 2) < 2e-12


@pytest.mark.skipif(not pardiso_available(), reason="pardiso (MKL) not installed")
def test_pardiso_runs_in_conditional_numerical_reproducibility_mode() -> None:
    """iparm[33] > 0 (CNR) and no parallel nested dissection (iparm[1] = 3 disables CNR): the
    threaded factorization is otherwise not bitwise reproducible, and on Salt Cove at 1 m /
    10.8 m the semi-smooth Newton path took 5 or 9 iterations in runs of the same scene."""
    from refstate_dfm.solvers.linear import _pardiso_handle

    h = _pardiso_handle()
    assert h.iparm[33] >= 1 and h.iparm[1] != 3
    a, b = system()
    s = DirectSolver("pardiso")
    x1 = s.factorize(a)(b)
    s.reset()
    x2 = s.factorize(a)(b)
    assert np.array_equal(x1, x2)
