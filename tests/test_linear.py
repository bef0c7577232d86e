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
