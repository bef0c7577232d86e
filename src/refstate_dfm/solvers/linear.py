"""Sparse direct linear solvers behind one small interface.

``"pardiso"`` (pypardiso, MKL) is used by ``"auto"`` where it is installed; ``"scipy"`` (SuperLU
with the COLAMD column ordering; optionally on the row- and column-equilibrated matrix) always
works. Nothing outside ``solvers/`` chooses a backend.

Setting the environment variable ``REFSTATE_DFM_NO_PARDISO=1`` (any value but empty, ``0``,
``false``, ``no`` or ``off``) makes the library behave exactly as if pypardiso were not
installed: :func:`pardiso_available` returns False, ``"auto"`` resolves to ``"scipy"`` and an
explicit ``"pardiso"`` raises the same :class:`LinearSolverError` as when the package is
missing. It is read at every call (not at import), e.g. to run the test suite as on a machine
without the ``fast`` extra: ``REFSTATE_DFM_NO_PARDISO=1 python -m pytest``.
"""
from __future__ import annotations

import os
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sps
import scipy.sparse.linalg as spla

from ..errors import NumericalError

BACKENDS = ("auto", "scipy", "pardiso")
NO_PARDISO_ENV = "REFSTATE_DFM_NO_PARDISO"


class LinearSolverError(NumericalError):
    """The linear system could not be factorized (singular or non-finite matrix)."""


def pardiso_disabled() -> bool:
    """True when ``REFSTATE_DFM_NO_PARDISO`` is set to a true value (see the module docstring)."""
    return os.environ.get(NO_PARDISO_ENV, "").strip().lower() not in ("", "0", "false", "no", "off")


def pardiso_available() -> bool:
    """pypardiso is importable and not disabled by ``REFSTATE_DFM_NO_PARDISO``."""
    if pardiso_disabled():
        return False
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


class DirectSolver:
    """A reusable sparse direct solver.

    ``"auto"`` uses pypardiso for systems of at least ``pardiso_min_size`` unknowns when it is
    installed, SuperLU otherwise: creating a pardiso handle costs ~0.7 s once (measured on this
    machine kind), and below ~10^4 unknowns SuperLU factorizes faster than that. The pardiso
    handle is created once per ``DirectSolver`` and reused; a pardiso :class:`Factorization`
    stays valid only until the next ``factorize`` call on the same solver.
    """

    def __init__(self, backend: str = "auto", pardiso_min_size: int = 10_000, *, equilibrate: bool = False) -> None:
        self.requested = backend
        self.equilibrate = equilibrate
        self.backend = resolve_backend(backend)
        self.pardiso_min_size = pardiso_min_size if backend in ("auto", "direct") else 0
        self._pardiso = None

    def factorize(self, a: sps.spmatrix) -> Factorization:
        a = sps.csr_matrix(a, dtype=np.float64)
        if a.shape[0] != a.shape[1]:
            raise LinearSolverError(f"matrix is not square: {a.shape}")
        if not np.all(np.isfinite(a.data)):
            bad = np.unique(np.repeat(np.arange(a.shape[0]), np.diff(a.indptr))[~np.isfinite(a.data)])
            raise LinearSolverError(f"matrix has non-finite entries in rows {bad[:20].tolist()}")
        empty = np.flatnonzero(np.diff(a.indptr) == 0)
        if empty.size:
            raise LinearSolverError(f"matrix is singular: empty rows {empty[:20].tolist()}")
        if self.backend == "pardiso" and a.shape[0] >= self.pardiso_min_size:
            return self._factorize_pardiso(a)
        if not self.equilibrate:
            try:
                lu = spla.splu(a.tocsc(), permc_spec="COLAMD")
            except RuntimeError as e:  # SuperLU: "Factor is exactly singular"
                raise LinearSolverError(f"scipy SuperLU: {e}") from e
            return Factorization("scipy", lu.solve)
        # SuperLU's partial pivoting is only as good as the scaling: equilibrate rows, then
        # columns, to unit max-norm (R A C) y = R b, x = C y. On a Biot matrix with entries over
        # ~20 decades this takes the error of a solve from ~1e-5 to round-off. Callers that
        # scale their systems themselves (the model's Newton: nondimensional unknowns and
        # equilibrated rows; scaling by |J| x_char) keep their scaling: off by default.
        r = 1.0 / abs(a).max(axis=1).toarray().ravel()
        ra = sps.diags(r) @ a
        cmax = abs(ra).max(axis=0).toarray().ravel()
        c = 1.0 / np.where(cmax > 0, cmax, 1.0)
        try:
            lu = spla.splu((ra @ sps.diags(c)).tocsc(), permc_spec="COLAMD")
        except RuntimeError as e:  # SuperLU: "Factor is exactly singular"
            raise LinearSolverError(f"scipy SuperLU: {e}") from e

        def solve(b: np.ndarray) -> np.ndarray:
            b = np.asarray(b, dtype=np.float64)
            return (lu.solve(b * r if b.ndim == 1 else b * r[:, None]).T * c).T

        return Factorization("scipy", solve)

    def _factorize_pardiso(self, a: sps.csr_matrix) -> Factorization:
        import pypardiso

        if self._pardiso is None:
            self._pardiso = pypardiso.PyPardisoSolver()
        solver = self._pardiso
        a.sort_indices()
        try:
            solver.factorize(a)
        except ValueError as e:
            raise LinearSolverError(f"pardiso: {e}") from e

        def solve(b: np.ndarray) -> np.ndarray:
            return solver.solve(a, np.asarray(b, dtype=np.float64))

        return Factorization("pardiso", solve)


def factorize(a: sps.spmatrix, backend: str | DirectSolver = "auto", *, equilibrate: bool = False) -> Factorization:
    """Factorize the square sparse matrix ``a`` (a backend name or a reusable solver);
    ``equilibrate``: SuperLU on the row- and column-equilibrated matrix (for a named backend)."""
    solver = backend if isinstance(backend, DirectSolver) else DirectSolver(backend, equilibrate=equilibrate)
    return solver.factorize(a)


def solve(a: sps.spmatrix, b: np.ndarray, backend: str | DirectSolver = "auto", *,
          equilibrate: bool = False) -> np.ndarray:
    """Solve ``a x = b`` by a sparse direct method."""
    return factorize(a, backend, equilibrate=equilibrate)(b)
