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

Reuse (issue 19, ``docs/initialization.md`` "Cost in factorizations"): a :class:`DirectSolver`
keeps the sparsity pattern of its last factorization. A matrix whose pattern is contained in it
(Newton's Jacobians drop and regain explicit zeros as contact states change) is factorized
numerically only: pardiso reuses its analysis (ordering, symbolic factorization, the matching
and scaling), SuperLU its COLAMD column permutation. A matrix equal to the one factorized last
is not factorized again. With a reused pardiso analysis the matching is that of older values:
every solve checks its residual (one product) and, when it is above ``reuse_tol`` (or ten
times that of the last fresh analysis), analyses the current matrix afresh and solves again.
Rows with a single entry (the pressures the first fixed-point step holds) are solved apart and
only the rest is factorized (:class:`_Reduction`: on Salt Cove at 1 m / 30 m 47k of 66.5k
unknowns, the factorization 2.2 times faster, measured). Systems below 10^4 unknowns keep the
factorizations of before (no reduction, a fresh COLAMD ordering each time). Counts and seconds
of analyses, numeric factorizations, reuses and solves are in :attr:`DirectSolver.stats`
(:class:`SolverStats`).
"""
from __future__ import annotations

import os
import time
from collections.abc import Callable
from dataclasses import dataclass, field, fields, replace

import numpy as np
import scipy.sparse as sps
import scipy.sparse.linalg as spla

from ..errors import NumericalError

BACKENDS = ("auto", "scipy", "pardiso")
NO_PARDISO_ENV = "REFSTATE_DFM_NO_PARDISO"


class LinearSolverError(NumericalError):
    """The linear system could not be factorized (singular or non-finite matrix)."""


class KrylovError(LinearSolverError):
    """An iterative solve (``solvers/iterative.py``, ``solvers/petsc.py``) did not reach its
    tolerance; the message carries the residual history."""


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
class SolverStats:
    """What a :class:`DirectSolver` did: symbolic analyses (orderings), numeric factorizations,
    factorizations reused as they were (the same matrix again), fresh analyses forced by the
    accuracy check of a reused one (``refreshed``, also counted in ``analyses``), right-hand
    sides solved, and the seconds of each kind of work."""

    analyses: int = 0
    factorizations: int = 0
    reused: int = 0
    refreshed: int = 0
    solves: int = 0
    seconds_analysis: float = 0.0
    seconds_factorization: float = 0.0
    seconds_solve: float = 0.0

    def copy(self) -> SolverStats:
        return replace(self)

    def since(self, before: SolverStats) -> SolverStats:
        """The work done after the snapshot ``before`` (``stats.copy()``)."""
        return SolverStats(**{f.name: getattr(self, f.name) - getattr(before, f.name) for f in fields(self)})

    def __add__(self, other: SolverStats) -> SolverStats:
        return SolverStats(**{f.name: getattr(self, f.name) + getattr(other, f.name) for f in fields(self)})

    @property
    def seconds(self) -> float:
        return self.seconds_analysis + self.seconds_factorization + self.seconds_solve

    def to_dict(self) -> dict[str, float]:
        return {f.name: getattr(self, f.name) for f in fields(self)}


@dataclass
class Factorization:
    """A factorized matrix; call it with a right-hand side (vector or columns).

    ``residual``: the relative residual |A x - b| / |b| of the last solve where the backend
    checked it (pardiso), else None."""

    backend: str
    _solve: Callable[[np.ndarray], np.ndarray] = field(repr=False)
    #: what the solve reports (``"residual"``); shared with the solve function, which must not
    #: refer to the Factorization itself (a reference cycle keeps the factors until the cyclic
    #: garbage collector runs: measured, two SuperLU factorizations alive at once)
    _info: dict = field(default_factory=dict, repr=False)

    @property
    def residual(self) -> float | None:
        return self._info.get("residual")

    def __call__(self, b: np.ndarray) -> np.ndarray:
        x = self._solve(b)
        if not np.all(np.isfinite(x)):
            raise LinearSolverError(f"{self.backend}: solution has non-finite entries (singular matrix?)")
        return x


class _Pattern:
    """A CSR sparsity pattern (sorted indices) and the embedding of matrices whose pattern it contains."""

    def __init__(self, indptr: np.ndarray, indices: np.ndarray, shape: tuple[int, int]) -> None:
        self.indptr, self.indices, self.shape = indptr, indices, shape
        self._keys: np.ndarray | None = None

    @classmethod
    def of(cls, a: sps.csr_matrix) -> _Pattern:
        return cls(a.indptr.copy(), a.indices.copy(), a.shape)

    @property
    def nnz(self) -> int:
        return int(self.indices.size)

    @staticmethod
    def _keys_of(indptr: np.ndarray, indices: np.ndarray, n: int) -> np.ndarray:
        rows = np.repeat(np.arange(indptr.size - 1, dtype=np.int64), np.diff(indptr))
        return rows * np.int64(n) + indices

    def keys(self) -> np.ndarray:
        if self._keys is None:
            self._keys = self._keys_of(self.indptr, self.indices, self.shape[1])
        return self._keys

    def same(self, a: sps.csr_matrix) -> bool:
        return (a.shape == self.shape and a.indices.size == self.indices.size
                and np.array_equal(a.indptr, self.indptr) and np.array_equal(a.indices, self.indices))

    def values(self, a: sps.csr_matrix) -> np.ndarray | None:
        """``a``'s entries on this pattern (zeros where ``a`` has none); None if ``a`` has an
        entry outside it (or another shape). ``a`` must have sorted indices.

        Rows of the same length as the pattern's are matched position by position (the usual
        case: a few contact or aperture rows differ), the others by a search."""
        if self.same(a):
            return a.data
        n = self.shape[0]
        if a.shape != self.shape or a.nnz > self.nnz:
            return None
        la, lp = np.diff(a.indptr), np.diff(self.indptr)
        if np.any(la > lp):
            return None
        rows = np.repeat(np.arange(n), la)
        pos = self.indptr[rows] + (np.arange(a.nnz) - a.indptr[rows])  # same offset within the row
        bad_rows = la != lp
        direct = ~bad_rows[rows]
        if not np.array_equal(self.indices[pos[direct]], a.indices[direct]):
            return None  # a row of the same length with other columns: not contained
        if np.any(bad_rows):
            other = ~direct
            ka = rows[other].astype(np.int64) * np.int64(self.shape[1]) + a.indices[other]
            keys = self.keys()
            found = np.minimum(np.searchsorted(keys, ka), keys.size - 1)
            if not np.array_equal(keys[found], ka):
                return None
            pos[other] = found
        out = np.zeros(self.nnz)
        out[pos] = a.data
        return out

    def union(self, a: sps.csr_matrix) -> _Pattern:
        ones = sps.csr_matrix((np.ones(self.nnz), self.indices, self.indptr), shape=self.shape)
        both = (ones + sps.csr_matrix((np.ones(a.nnz), a.indices, a.indptr), shape=a.shape)).tocsr()
        both.sort_indices()
        return _Pattern(both.indptr, both.indices, both.shape)


class _Reduction:
    """The rows of a pattern with a single entry and the rest (the core).

    A row with one entry a_ij fixes x_j = b_i / a_ij (e.g. a pressure the first fixed-point
    step holds); column j then only moves to the right-hand side of the other rows, and the
    rest is the core ``A[R, C]``, the matrix that is factorized. Exact: every LU of the whole
    matrix must pivot on such an entry too. Positions of the pivots, the core entries and the
    coupling entries ``A[R, c1]`` in the pattern's CSR data are computed once per pattern.
    """

    def __init__(self, pat: _Pattern) -> None:
        n = pat.shape[0]
        counts = np.diff(pat.indptr)
        r1 = np.flatnonzero(counts == 1)
        c1 = pat.indices[pat.indptr[r1]]
        self.active = bool(r1.size) and np.unique(c1).size == c1.size
        self.size = n - r1.size if self.active else n  # unknowns of the core
        if not self.active:
            return
        core_r, core_c = np.ones(n, dtype=bool), np.ones(n, dtype=bool)
        core_r[r1], core_c[c1] = False, False
        self.r1, self.c1 = r1, c1
        self.rows, self.cols = np.flatnonzero(core_r), np.flatnonzero(core_c)
        rmap, cmap, smap = np.full(n, -1), np.full(n, -1), np.full(n, -1)
        rmap[self.rows], cmap[self.cols], smap[c1] = np.arange(self.size), np.arange(self.size), np.arange(r1.size)
        rr = rmap[np.repeat(np.arange(n), counts)]
        in_core = (rr >= 0) & (cmap[pat.indices] >= 0)
        in_cpl = (rr >= 0) & (smap[pat.indices] >= 0)
        self.piv_pos = pat.indptr[r1]
        self.core_pos, self.cpl_pos = np.flatnonzero(in_core), np.flatnonzero(in_cpl)

        def indptr(mask: np.ndarray) -> np.ndarray:
            return np.concatenate([[0], np.cumsum(np.bincount(rr[mask], minlength=self.size))]).astype(pat.indptr.dtype)

        idx = pat.indices.dtype
        self.core = _Pattern(indptr(in_core), cmap[pat.indices[in_core]].astype(idx), (self.size, self.size))
        self.cpl = _Pattern(indptr(in_cpl), smap[pat.indices[in_cpl]].astype(idx), (self.size, r1.size))


class _Core:
    """A factorized core: ``solve(b)``; ``refresh()`` analyses afresh (pardiso after an accuracy
    check failed); ``stale``: the factorization reuses an analysis of older values."""

    def __init__(self, solve: Callable[[np.ndarray], np.ndarray], refresh: Callable[[], None] | None = None,
                 stale: bool = False, kind: str = "scipy") -> None:
        self.solve, self._refresh, self.stale, self.kind = solve, refresh, stale, kind

    def refresh(self) -> None:
        if self._refresh is not None:
            self._refresh()
        self.stale = False


class DirectSolver:
    """A reusable sparse direct solver.

    ``"auto"`` uses pypardiso for systems of at least ``pardiso_min_size`` unknowns when it is
    installed, SuperLU otherwise: creating a pardiso handle costs ~0.7 s once (measured on this
    machine kind), and below ~10^4 unknowns SuperLU factorizes faster than that. The pardiso
    handle is created once per ``DirectSolver`` and reused; a pardiso :class:`Factorization`
    stays valid only until the next ``factorize`` call on the same solver.

    ``reuse`` (default on): keep the ordering of the last pattern and the last factorization
    (module docstring); ``reuse_tol``: the relative residual above which a solve with a reused
    pardiso analysis is repeated after a fresh analysis; ``reduce`` (default on): rows with a
    single entry are solved apart and only the rest is factorized (:class:`_Reduction`; the
    size deciding between the backends is the core's). Systems below ``reduce_min_size``
    unknowns are not reduced and SuperLU orders them afresh each time (it costs milliseconds
    there, and their factorizations stay those of before issue 19 to the last bit: a
    semi-smooth Newton path near a kink follows round-off). ``stats``: what the solver did.

    Pardiso runs with a pivot perturbation of 1e-8 |A| (``iparm(10) = 8``) instead of MKL's
    nonsymmetric default 1e-13, the rest at MKL's defaults (nested dissection, weighted matching
    and scaling, two refinement steps): on the Salt Cove Jacobians two pivots perturbed by
    1e-13 left a relative residual of 1.2e-3 that the two refinement steps could not remove;
    with 1e-8 the refinement takes it to 1e-13 (measured, 66k unknowns).
    """

    def __init__(self, backend: str = "auto", pardiso_min_size: int = 10_000, *, equilibrate: bool = False,
                 reuse: bool = True, reuse_tol: float = 1e-8, reduce: bool = True,
                 reduce_min_size: int = 10_000) -> None:
        self.requested = backend
        self.equilibrate = equilibrate
        self.backend = resolve_backend(backend)
        self.pardiso_min_size = pardiso_min_size if backend in ("auto", "direct") else 0
        self.reuse = reuse
        self.reuse_tol = reuse_tol
        self.reduce = reduce
        self.reduce_min_size = reduce_min_size
        self.stats = SolverStats()
        #: seconds of the last factorization from a fresh analysis (analysis and numeric, of the
        #: core): what one factorization of this solver's matrices costs; None before the first
        self.lu_seconds: float | None = None
        self._pardiso = None
        self._pattern: _Pattern | None = None  # pattern of the current ordering
        self._reduction: _Reduction | None = None
        self._perm: np.ndarray | None = None  # SuperLU: inverse COLAMD column permutation of the core
        self._last: tuple[np.ndarray, Factorization] | None = None  # values and factorization
        self._fresh_residual = 0.0  # relative residual of the last solve after a fresh analysis

    def reset(self) -> None:
        """Forget the stored ordering and factorization (the next factorization starts afresh)."""
        self._pattern, self._reduction, self._perm, self._last = None, None, None, None

    def release(self) -> None:
        """Free pardiso's memory (factors and analysis; MKL keeps it until told) and forget the
        stored factorization. The solver stays usable (the next factorization starts afresh)."""
        self.reset()
        h, self._pardiso = self._pardiso, None
        if h is not None:
            try:
                h.free_memory(everything=True)
            except Exception:  # noqa: BLE001 - nothing to free, or the library is gone at exit
                pass

    def __del__(self) -> None:
        if getattr(self, "_pardiso", None) is not None:  # (not when __init__ failed)
            self.release()

    def _kind(self, n: int) -> str:
        return "pardiso" if self.backend == "pardiso" and n >= self.pardiso_min_size else "scipy"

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
        a.sort_indices()  # (in place: the same matrix; pardiso and the pattern need sorted rows)
        if not self.reuse:
            self.reset()
        vals = None if self._pattern is None else self._pattern.values(a)
        if vals is not None and self._last is not None and np.array_equal(vals, self._last[0]):
            self.stats.reused += 1  # the same matrix as last time: its factorization holds
            return self._last[1]
        self._last = None  # (the previous factors are freed before the new ones are made: peak memory)
        fresh = vals is None
        if fresh:
            same = self._pattern is not None and self._pattern.shape == a.shape
            self._pattern = self._pattern.union(a) if same else _Pattern.of(a)  # another size: a new pattern
            vals = self._pattern.values(a)
            big = a.shape[0] >= self.reduce_min_size
            self._reduction = _Reduction(self._pattern) if self.reduce and big else None
            self._perm = None
        red = self._reduction
        if red is None or not red.active:
            kind = self._kind(a.shape[0])
            core = self._core(kind, vals, self._pattern, fresh)
            solve_all = core.solve
        else:
            piv = vals[red.piv_pos]
            if not np.all(piv != 0.0):
                rows = red.r1[piv == 0.0]
                raise LinearSolverError(f"matrix is singular: rows {rows[:20].tolist()} have a single, zero entry")
            cpl = sps.csr_matrix((vals[red.cpl_pos], red.cpl.indices, red.cpl.indptr), shape=red.cpl.shape)
            core = self._core(self._kind(red.size), vals[red.core_pos], red.core, fresh) if red.size else None

            def solve_all(b: np.ndarray) -> np.ndarray:
                b = np.asarray(b, dtype=np.float64)
                x = np.empty(b.shape)
                xs = b[red.r1] / (piv if b.ndim == 1 else piv[:, None])
                x[red.c1] = xs
                if core is not None:
                    x[red.cols] = core.solve(b[red.rows] - cpl @ xs)
                return x

        kind = "scipy" if core is None else core.kind
        info: dict = {}

        def solve(b: np.ndarray) -> np.ndarray:
            x = solve_all(b)
            if kind != "pardiso":
                return x
            b = np.asarray(b, dtype=np.float64)
            rel = _relative_residual(a, x, b)
            if core.stale and not rel <= max(self.reuse_tol, 10.0 * self._fresh_residual):
                # the reused analysis (matching, scaling, ordering of older values) lost accuracy
                self.stats.refreshed += 1
                core.refresh()
                x = solve_all(b)
                rel = _relative_residual(a, x, b)
            if not core.stale:
                self._fresh_residual = rel if np.isfinite(rel) else 0.0
            info["residual"] = rel
            return x

        fac = Factorization(kind, self._counted(solve), info)
        self._last = (np.array(vals, copy=True), fac) if self.reuse else None
        return fac

    def _counted(self, solve: Callable[[np.ndarray], np.ndarray]) -> Callable[[np.ndarray], np.ndarray]:
        def run(b: np.ndarray) -> np.ndarray:
            t0 = time.perf_counter()
            x = solve(b)
            self.stats.solves += 1 if np.ndim(b) < 2 else int(np.shape(b)[1])
            self.stats.seconds_solve += time.perf_counter() - t0
            return x

        return run

    def _core(self, kind: str, vals: np.ndarray, pat: _Pattern, fresh: bool) -> _Core:
        # (shares the pattern's index arrays: nothing below may change them in place)
        m = sps.csr_matrix((np.array(vals, copy=True), pat.indices, pat.indptr), shape=pat.shape)
        return self._core_pardiso(m, fresh) if kind == "pardiso" else self._core_scipy(m, fresh)

    # ------------------------------------------------------------------ SuperLU
    def _splu(self, m: sps.spmatrix, fresh: bool) -> Callable[[np.ndarray], np.ndarray]:
        """SuperLU of ``m``; a fresh pattern gets its COLAMD ordering (stored), others reuse it."""
        t0 = time.perf_counter()
        try:
            analysed = fresh or self._perm is None or self._perm.size != m.shape[1]
            if analysed:
                lu = spla.splu(m.tocsc(), permc_spec="COLAMD")
                keep = self.reuse and m.shape[0] >= self.reduce_min_size  # (small: COLAMD costs nothing)
                self._perm = np.argsort(lu.perm_c) if keep else None
                perm = None
                self.stats.analyses += 1
            else:
                perm = self._perm
                lu = spla.splu(m.tocsc()[:, perm], permc_spec="NATURAL")
        except RuntimeError as e:  # SuperLU: "Factor is exactly singular"
            raise LinearSolverError(f"scipy SuperLU: {e}") from e
        seconds = time.perf_counter() - t0
        self.stats.factorizations += 1
        self.stats.seconds_factorization += seconds  # (SuperLU's ordering is not timed apart)
        if analysed:
            self.lu_seconds = seconds

        def solve(b: np.ndarray) -> np.ndarray:
            y = lu.solve(b)
            if perm is None:
                return y
            x = np.empty_like(y)
            x[perm] = y
            return x

        return solve

    def _core_scipy(self, m: sps.csr_matrix, fresh: bool) -> _Core:
        if m.shape[0] < self.reduce_min_size:
            m = m.copy()  # (m shares the stored pattern's index arrays)
            m.eliminate_zeros()  # small: COLAMD on the entries alone, as before the stored patterns
        if not self.equilibrate:
            return _Core(self._splu(m, fresh))
        # SuperLU's partial pivoting is only as good as the scaling: equilibrate rows, then
        # columns, to unit max-norm (R A C) y = R b, x = C y. On a Biot matrix with entries over
        # ~20 decades this takes the error of a solve from ~1e-5 to round-off. Callers that
        # scale their systems themselves (the model's Newton: nondimensional unknowns and
        # equilibrated rows; scaling by |J| x_char) keep their scaling: off by default.
        rmax = abs(m).max(axis=1).toarray().ravel()
        r = 1.0 / np.where(rmax > 0, rmax, 1.0)
        ra = sps.diags(r) @ m
        cmax = abs(ra).max(axis=0).toarray().ravel()
        c = 1.0 / np.where(cmax > 0, cmax, 1.0)
        lu_solve = self._splu(ra @ sps.diags(c), fresh)

        def solve(b: np.ndarray) -> np.ndarray:
            b = np.asarray(b, dtype=np.float64)
            return (lu_solve(b * r if b.ndim == 1 else b * r[:, None]).T * c).T

        return _Core(solve)

    # ------------------------------------------------------------------ pardiso
    def _handle(self):
        if self._pardiso is None:
            self._pardiso = _pardiso_handle()
        return self._pardiso

    def _phase(self, phase: int, m: sps.csr_matrix, b: np.ndarray | None = None) -> np.ndarray:
        h = self._handle()
        h.set_phase(phase)
        rhs = np.zeros((m.shape[0], 1)) if b is None else np.asfortranarray(b, dtype=np.float64)
        try:
            return h._call_pardiso(m, rhs)
        except Exception as e:  # PyPardisoError: a failed phase (singular, out of memory)
            raise LinearSolverError(f"pardiso (phase {phase}): {e}") from e

    def _analyse_and_factor(self, m: sps.csr_matrix) -> None:
        t0 = time.perf_counter()
        self._phase(11, m)
        t1 = time.perf_counter()
        self._phase(22, m)
        t2 = time.perf_counter()
        self.stats.analyses += 1
        self.stats.factorizations += 1
        self.stats.seconds_analysis += t1 - t0
        self.stats.seconds_factorization += t2 - t1
        self.lu_seconds = t2 - t0

    def _core_pardiso(self, m: sps.csr_matrix, fresh: bool) -> _Core:
        self._handle().iparm[11] = 0  # CSR, not transposed
        if fresh:
            self._analyse_and_factor(m)
        else:
            t0 = time.perf_counter()
            self._phase(22, m)
            self.stats.factorizations += 1
            self.stats.seconds_factorization += time.perf_counter() - t0
        return _Core(lambda b: self._phase(33, m, b), lambda: self._analyse_and_factor(m), stale=not fresh,
                     kind="pardiso")


_MKL_RT: list[str] = []  # the mkl_rt library pypardiso loaded first (found once per process)


def _pardiso_handle():
    """A pypardiso solver with this module's ``iparm`` (class docstring of :class:`DirectSolver`).

    pypardiso looks for ``mkl_rt`` by a recursive glob over ``sys.prefix`` when ``find_library``
    fails (0.7 s in this venv, measured); the path found first is passed to later handles
    (``PYPARDISO_MKL_RT``), and a pip-installed MKL is looked for in ``sys.prefix/lib`` first.
    """
    import glob
    import sys

    import pypardiso

    env = "PYPARDISO_MKL_RT"
    if not _MKL_RT and os.environ.get(env) is None:
        found = sorted(glob.glob(os.path.join(sys.prefix, "lib", "libmkl_rt.so*")), key=len)
        _MKL_RT.extend(found[:1])
    saved = os.environ.get(env)
    try:
        if _MKL_RT and saved is None:
            os.environ[env] = _MKL_RT[0]
        h = pypardiso.PyPardisoSolver()
    finally:
        if saved is None:
            os.environ.pop(env, None)
    if not _MKL_RT and getattr(h.libmkl, "_name", None):
        _MKL_RT.append(h.libmkl._name)
    h.iparm[:] = 0
    h.iparm[0] = 1  # the values below, not MKL's defaults
    h.iparm[1] = 2  # METIS nested dissection
    h.iparm[7] = 2  # at most two iterative refinement steps
    h.iparm[9] = 8  # pivot perturbation 1e-8 (see DirectSolver)
    h.iparm[10] = 1  # scaling ...
    h.iparm[12] = 1  # ... and weighted matching (nonsymmetric defaults)
    # conditional numerical reproducibility on the machine's threads: without it the parallel
    # factorization's summation order varies from run to run, and the semi-smooth Newton path of
    # Salt Cove at 1 m / 10.8 m took 5 or 9 iterations in runs of the same scene (measured)
    h.iparm[33] = max(1, _mkl_threads(h))
    return h


def _mkl_threads(h) -> int:
    """The number of threads MKL will use (``mkl_get_max_threads``), else the usable cores."""
    try:
        return int(h.libmkl.mkl_get_max_threads())
    except (AttributeError, OSError):
        return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)


def _relative_residual(a: sps.csr_matrix, x: np.ndarray, b: np.ndarray) -> float:
    nb = float(np.linalg.norm(b))
    if not np.all(np.isfinite(x)):
        return float("inf")
    return float(np.linalg.norm(a @ x - b)) / nb if nb > 0 else float(np.linalg.norm(x))


def factorize(a: sps.spmatrix, backend: str | DirectSolver = "auto", *, equilibrate: bool = False) -> Factorization:
    """Factorize the square sparse matrix ``a`` (a backend name or a reusable solver);
    ``equilibrate``: SuperLU on the row- and column-equilibrated matrix (for a named backend)."""
    solver = backend if isinstance(backend, DirectSolver) else DirectSolver(backend, equilibrate=equilibrate)
    return solver.factorize(a)


def solve(a: sps.spmatrix, b: np.ndarray, backend: str | DirectSolver = "auto", *,
          equilibrate: bool = False) -> np.ndarray:
    """Solve ``a x = b`` by a sparse direct method."""
    return factorize(a, backend, equilibrate=equilibrate)(b)
