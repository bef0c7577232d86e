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
