"""Sparse direct linear solvers behind one small interface.

``"pardiso"`` (pypardiso, MKL) is used by ``"auto"`` where it is installed; ``"scipy"`` (SuperLU
with the COLAMD column ordering) always works. Nothing outside ``solvers/`` chooses a backend.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import numpy as np
import scipy.sparse as sps
import scipy.sparse.linalg as spla

BACKENDS = ("auto", "scipy", "pardiso")


class LinearSolverError(RuntimeError):
    """The linear system could not be factorized (singular or non-finite matrix)."""


def pardiso_available() -> bool:
    try:
        import pypardiso  # noqa: F401
    except Exception:  # noqa: BLE001 - any import failure means "not available"
        return False
    return True


def resolve_backend(name: str) -> str:
    """Map ``"auto"``/``"direct"`` to a concrete backend; reject unknown names."""
    if name in ("auto", "direct"):
        return "pardiso" if (name == "auto" and pardiso_available()) else "scipy"
    if name == "pardiso" and not pardiso_available():
        raise LinearSolverError("linear_solver 'pardiso' requested but pypardiso is not installed "
                                "(pip install 'refstate-dfm[fast]')")
    if name not in BACKENDS:
        raise LinearSolverError(f"unknown linear solver backend {name!r}; choose from {BACKENDS}")
    return name


@dataclass
class Factorization:
    """A factorized matrix; call it with a right-hand side (vector or columns)."""

    backend: str
    _solve: Callable[[np.ndarray], np.ndarray] = field(repr=False)

    def __call__(self, b: np.ndarray) -> np.ndarray:
        x = self._solve(b)
        if not np.all(np.isfinite(x)):
            raise LinearSolverError(f"{self.backend}: solution has non-finite entries (singular matrix?)")
        return x


def factorize(a: sps.spmatrix, backend: str = "auto") -> Factorization:
    """Factorize the square sparse matrix ``a`` with the chosen backend."""
    backend = resolve_backend(backend)
    a = sps.csr_matrix(a)
    if a.shape[0] != a.shape[1]:
        raise LinearSolverError(f"matrix is not square: {a.shape}")
    if not np.all(np.isfinite(a.data)):
        bad = np.unique(np.repeat(np.arange(a.shape[0]), np.diff(a.indptr))[~np.isfinite(a.data)])
        raise LinearSolverError(f"matrix has non-finite entries in rows {bad[:20].tolist()}")
    if backend == "pardiso":
        import pypardiso

        solver = pypardiso.PyPardisoSolver()
        solver.set_iparm(1, 1)
        a = a.astype(np.float64)
        a.sort_indices()
        solver.factorize(a)

        def solve(b: np.ndarray) -> np.ndarray:
            return solver.solve(a, np.asarray(b, dtype=np.float64))

        return Factorization("pardiso", solve)
    try:
        lu = spla.splu(a.tocsc(), permc_spec="COLAMD")
    except RuntimeError as e:  # SuperLU: "Factor is exactly singular"
        raise LinearSolverError(f"scipy SuperLU: {e}") from e
    return Factorization("scipy", lu.solve)


def solve(a: sps.spmatrix, b: np.ndarray, backend: str = "auto") -> np.ndarray:
    """Solve ``a x = b`` by a sparse direct method."""
    return factorize(a, backend)(b)
