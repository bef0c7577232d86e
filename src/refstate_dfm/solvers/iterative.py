"""Block-preconditioned GMRES for the Newton systems (issue 17), behind the interface of
:class:`~refstate_dfm.solvers.linear.DirectSolver`: ``factorize(a)`` returns a callable on a
right-hand side, ``stats`` counts the work, ``reset()`` / ``release()`` forget it.

**Krylov method.** Restarted GMRES with *right* preconditioning, implemented here
(:func:`gmres_right`; scipy's ``gmres`` is not used: its ``M`` enters the least-squares problem
on the preconditioned residual, while the forcing term must bound the true residual). The
Arnoldi basis is orthogonalized by classical Gram-Schmidt with one re-orthogonalization (two
matrix-vector products of BLAS size per step), the small least-squares problem by Givens
rotations; the true residual |b - A x| is recomputed at every restart. A solve stops at
``|b - A x| <= eta |b|``. Newton's right-hand side is its residual r, so eta is the
inexact-Newton forcing term: ``eta = max(min(gmres_tolerance, atol / |r|), 1e-13)`` with
``atol`` a tenth of Newton's residual tolerance in the 2-norm (``solvers/factory.py``). The cap
``atol / |r|`` makes every linear residual invisible to Newton's convergence test, so the
Newton iterations are those of the direct solver (measured: tests/test_iterative_solver.py); the
key ``solver.gmres_tolerance`` bounds eta from above (it matters where |r| is small), 1e-13
from below (round-off).

**Block preconditioner** (:class:`BlockPreconditioner`), from the model's
:func:`~refstate_dfm.solvers.blocks.block_layout`, block upper-triangular in the order
(mechanics + contact, flow, thermal, ...) and applied back to front:

* *interface-local groups* (contact): per fracture cell its contact rows and the force balance
  of its interface cells, in its tractions ``lambda`` and interface displacements ``u_m``
  (6 x 6; :attr:`BlockLayout.interface_group_rows`). The group is invertible in every contact
  state: open (``lambda = 0``), stick (the jump fixed: a saddle point of the jump constraint
  and the wall tractions) and slip; eliminating lambda alone would need the 2 x 2 lambda block,
  which is zero in stick. The groups are inverted (batched dense 6 x 6) and condensed onto the
  cell displacements: ``S_u = A_uu - A_uL blockdiag(A_LL)^-1 A_Lu``.
* *rigid-mode multipliers* (``rigid``, traction boundaries all round): augmented Lagrangian,
  ``S_u + gamma B C`` and the multiplier block ``-1/gamma``.
* *mechanics*: one V-cycle of pyamg smoothed aggregation on the augmented ``S_u`` (2 x 2 nodal
  blocks, the three rigid-body modes as near-null space ``B``).
* *flow-like blocks* (every other effect: ``flow`` (p, p_f, v_m), ``thermal`` (T, T_f, w_m)):
  the interface unknowns (v_m, w_m) condensed with their diagonal, a fixed-stress-like diagonal
  ``- diag(A_fm diag(A_mm)^-1 A_mf)`` added (the coupling to the mechanics unknowns), then one
  V-cycle of classical (Ruge-Stueben) AMG.

**Reuse.** The same matrix as last time reuses the whole preconditioner; otherwise the local
groups and Schur complements are rebuilt (sparse products, cheap) and an AMG hierarchy is rebuilt
only when its matrix changed by more than ``amg_rebuild_tol`` (relative Frobenius norm) from the
one it was built for; else the old hierarchy preconditions the new matrix.

**Failure.** No convergence within ``max_iterations`` (or a breakdown): below
``fallback_max_size`` unknowns the system is solved by a :class:`DirectSolver` with a warning
(``IterativeFallbackWarning``) that gives the residual history; above it, or with
``fallback=False``, :class:`LinearSolverError` names the history. Never a silent step.
"""
from __future__ import annotations

import logging
import time
import warnings
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sps
import scipy.sparse.linalg as spla

from .blocks import BlockLayout
from .linear import DirectSolver, Factorization, KrylovError, LinearSolverError, SolverStats

log = logging.getLogger(__name__)

#: the direct fallback of a failed Krylov solve is tried up to this many unknowns (the LU of
#: 400k unknowns of a 3-field Salt Cove system took 9.3 GB, issue 17)
FALLBACK_MAX_SIZE = 300_000
#: the smallest relative GMRES residual asked for (round-off of the equilibrated systems)
ROUNDOFF_RTOL = 1e-13


class IterativeFallbackWarning(RuntimeWarning):
    """GMRES did not converge; the direct solver solved the system instead."""


@dataclass
class KrylovStats:
    """What the Krylov solves did: GMRES iterations per solve (one entry per right-hand side),
    preconditioner setups, AMG hierarchies built and reused, their seconds, and the solves that
    did not converge (``failures``) and of these the ones the direct solver took (``fallbacks``)."""

    iterations: list[int] = field(default_factory=list)
    setups: int = 0
    amg_builds: int = 0
    amg_reused: int = 0
    seconds_setup: float = 0.0
    seconds_amg: float = 0.0
    seconds_krylov: float = 0.0
    failures: int = 0
    fallbacks: int = 0
    last_history: list[float] = field(default_factory=list)

    def to_dict(self) -> dict:
        it = np.asarray(self.iterations, dtype=float)
        return {"solves": len(self.iterations), "iterations_mean": float(it.mean()) if it.size else 0.0,
                "iterations_max": int(it.max()) if it.size else 0, "setups": self.setups,
                "amg_builds": self.amg_builds, "amg_reused": self.amg_reused,
                "seconds_setup": self.seconds_setup, "seconds_amg": self.seconds_amg,
                "seconds_krylov": self.seconds_krylov, "failures": self.failures, "fallbacks": self.fallbacks}


# ---------------------------------------------------------------------------------------------
# GMRES
# ---------------------------------------------------------------------------------------------
@dataclass
class GmresResult:
    x: np.ndarray
    converged: bool
    iterations: int
    history: list[float]  # |b - A x| estimates per iteration (the true one at each restart)


def gmres_right(matvec, precond, b: np.ndarray, *, rtol: float, atol: float = 0.0, restart: int = 40,
                max_iterations: int = 400) -> GmresResult:
    """Restarted GMRES, right-preconditioned: minimizes |b - A M y| over the Krylov space of A M,
    x = M y. Stops when |b - A x| <= max(rtol |b|, atol) (true residual, checked at the end)."""
    b = np.asarray(b, dtype=np.float64)
    n = b.size
    x = np.zeros(n)
    bnorm = float(np.linalg.norm(b))
    target = max(rtol * bnorm, atol)
    r = b.copy()
    beta = bnorm
    hist = [beta]
    it = 0
    if beta <= target or beta == 0.0:
        return GmresResult(x, True, 0, hist)
    while it < max_iterations:
        m = min(restart, max_iterations - it)
        V = np.empty((m + 1, n))
        H = np.zeros((m + 1, m))
        cs, sn = np.zeros(m), np.zeros(m)
        g = np.zeros(m + 1)
        g[0] = beta
        V[0] = r / beta
        k = 0
        for j in range(m):
            w = matvec(precond(V[j]))
            h = V[: j + 1] @ w
            w -= h @ V[: j + 1]
            h2 = V[: j + 1] @ w  # re-orthogonalization (CGS2)
            w -= h2 @ V[: j + 1]
            h += h2
            hn = float(np.linalg.norm(w))
            col = np.concatenate([h, [hn]])
            for i in range(j):  # the previous rotations
                t = cs[i] * col[i] + sn[i] * col[i + 1]
                col[i + 1] = -sn[i] * col[i] + cs[i] * col[i + 1]
                col[i] = t
            den = float(np.hypot(col[j], col[j + 1]))
            cs[j], sn[j] = (1.0, 0.0) if den == 0.0 else (col[j] / den, col[j + 1] / den)
            col[j], col[j + 1] = den, 0.0
            H[: j + 2, j] = col
            g[j + 1] = -sn[j] * g[j]
            g[j] = cs[j] * g[j]
            it += 1
            k = j + 1
            hist.append(abs(float(g[j + 1])))
            if hist[-1] <= target or hn <= 1e-14 * max(beta, 1e-300):
                break
            V[j + 1] = w / hn
        if H[k - 1, k - 1] == 0.0:
            break  # breakdown without progress
        y = _upper_solve(H[:k, :k], g[:k])
        x += precond(y @ V[:k])
        r = b - matvec(x)
        beta = float(np.linalg.norm(r))
        hist[-1] = beta
        if beta <= target:
            return GmresResult(x, True, it, hist)
        if not np.isfinite(beta):
            break
    return GmresResult(x, False, it, hist)


def _upper_solve(h: np.ndarray, g: np.ndarray) -> np.ndarray:
    from scipy.linalg import solve_triangular

    return solve_triangular(h, g, lower=False, check_finite=False)


# ---------------------------------------------------------------------------------------------
# the block preconditioner
# ---------------------------------------------------------------------------------------------
MECHANICS_BLOCKS = ("mechanics", "contact")
#: the penalty of the contact constraint rows in the condensed mechanics block, relative to
#: the rows' diagonal (augmented Lagrangian per fracture cell; module docstring)
PENALTY = 1.0


class _Amg:
    """An AMG hierarchy for matrix ``m`` (kept with the values it was built for)."""

    def __init__(self, m: sps.csr_matrix, kind: str, nullspace: np.ndarray | None = None) -> None:
        import pyamg

        self.built_for = m
        if kind == "sa":
            mb = m.tobsr(blocksize=(2, 2)) if m.shape[0] % 2 == 0 else m
            self.ml = pyamg.smoothed_aggregation_solver(mb, B=nullspace, symmetry="nonsymmetric",
                                                         improve_candidates=None, max_coarse=500,
                                                         coarse_solver="pinv")
        else:
            self.ml = pyamg.ruge_stuben_solver(m, strength=("classical", {"theta": 0.25}), max_coarse=500,
                                               coarse_solver="splu")
        self._pc = self.ml.aspreconditioner(cycle="V")

    def changed(self, m: sps.csr_matrix) -> float:
        """Relative Frobenius change of ``m`` from the matrix the hierarchy was built for."""
        old = self.built_for
        if old.shape != m.shape:
            return np.inf
        return float(spla.norm(m - old) / max(spla.norm(old), 1e-300))

    def __call__(self, b: np.ndarray) -> np.ndarray:
        return self._pc.matvec(b)


def _sub(a: sps.csr_matrix, rows: np.ndarray, cols: np.ndarray) -> sps.csr_matrix:
    return a[rows][:, cols].tocsr()


class BlockPreconditioner:
    """The block preconditioner of the module docstring for one matrix ``a``; ``previous``: the
    preconditioner of an earlier matrix whose AMG hierarchies may be reused."""

    def __init__(self, layout: BlockLayout, a: sps.csr_matrix, previous: BlockPreconditioner | None = None,
                 amg_rebuild_tol: float = 0.1, stats: KrylovStats | None = None) -> None:
        self.layout, self.stats = layout, stats if stats is not None else KrylovStats()
        self.n = a.shape[0]
        self.amg: dict[str, _Amg] = {}
        old = previous.amg if previous is not None else {}
        lay = layout
        handled = np.zeros(self.n, dtype=bool)
        # ---- mechanics: u, interface groups (lambda, u_m), rigid multipliers
        self.u_rows, self.u_cols = lay.rows_of("momentum"), lay.cols_of("u")
        self.mech = self.u_cols.size > 0
        self.stages: list[tuple] = []  # (kind, rows, cols, data) in the order of application
        mech_rows, mech_cols = self.u_rows, self.u_cols
        if self.mech:
            self._setup_mechanics(a, old, amg_rebuild_tol)
            mech_rows = np.concatenate([self.u_rows, self.g_rows, self.r_rows])
            mech_cols = np.concatenate([self.u_cols, self.g_cols, self.r_cols])
            handled[mech_cols] = True
        # ---- flow-like blocks
        self.flow_blocks = []
        d_mech = _diag_of(a, self.u_rows, self.u_cols) if self.mech else None
        for blk in lay.blocks:
            if blk.name in MECHANICS_BLOCKS or blk.size == 0:
                continue
            self.flow_blocks.append(self._setup_flow(a, blk, d_mech, old, amg_rebuild_tol))
            handled[blk.cols] = True
        solved = np.zeros(0, dtype=np.int64)
        for fb in reversed(self.flow_blocks):  # the coupling of each to the blocks applied before it
            rows = np.concatenate([fb["c_rows"], fb["v_rows"]])
            fb["coupling"] = _sub(a, rows, solved) if solved.size else None
            fb["coupled_cols"] = solved
            solved = np.concatenate([solved, fb["cols"]])
        rest = np.flatnonzero(~handled)
        self.rest = rest  # unknowns of no known block: Jacobi
        self.rest_diag = a.diagonal()[rest] if rest.size else np.zeros(0)
        if rest.size and np.any(self.rest_diag == 0):
            self.rest_diag = np.where(self.rest_diag == 0, 1.0, self.rest_diag)
        # couplings of the later stages (mechanics) to the unknowns solved before (flow-like)
        other_cols = np.concatenate([fb["cols"] for fb in self.flow_blocks]) if self.flow_blocks else \
            np.zeros(0, dtype=np.int64)
        self.mech_rows_all, self.mech_cols_all = mech_rows, mech_cols
        self.mech_coupling = _sub(a, mech_rows, other_cols) if (self.mech and other_cols.size) else None
        self.other_cols = other_cols

    # -------------------------------------------------------------- mechanics
    def _setup_mechanics(self, a: sps.csr_matrix, old: dict, tol: float) -> None:
        lay = self.layout
        self.r_rows, self.r_cols = lay.rows_of("rigid"), lay.cols_of("rigid")
        # the interface block L: force balance and contact rows, in u_m and lambda (a sparse LU:
        # it lives on the fractures, ~6 unknowns per fracture cell, and is invertible in every
        # contact state: open rows lambda = 0, stick and slip rows on the jump)
        self.g_rows = lay.rows_of("force_balance", "contact_normal", "contact_tangential")
        self.g_cols = lay.cols_of("u_m", "lambda")
        a_mm = _sub(a, self.u_rows, self.u_cols)
        dm = a_mm.diagonal()
        self.sign = np.where(dm < 0, -1.0, 1.0)  # rows flipped to a positive diagonal for the AMG
        s_m = (sps.diags(self.sign) @ a_mm).tocsr()
        self.lu = None
        if self.g_rows.size:
            import scipy.sparse.linalg as _spla

            a_ll = _sub(a, self.g_rows, self.g_cols).tocsc()
            try:
                self.lu = _spla.splu(a_ll, permc_spec="COLAMD")
            except RuntimeError as e:
                raise LinearSolverError(f"iterative: the interface block (force balance, contact rows) is "
                                        f"singular: {e}") from e
            self.a_ml = _sub(a, self.u_rows, self.g_cols)
            self.c_lm = _sub(a, self.g_rows, self.u_cols)
        self.gamma = 0.0
        if self.r_rows.size:
            # gamma C^T C (C the constraint rows), sized to the mean diagonal: nonsingular
            self.a_ur = (sps.diags(self.sign) @ _sub(a, self.u_rows, self.r_cols)).tocsr()
            self.a_ru = _sub(a, self.r_rows, self.u_cols)
            ctc = (self.a_ru.T @ self.a_ru).tocsr()
            dc = ctc.diagonal()
            on = dc > 0
            self.gamma = float(np.mean(s_m.diagonal())) / float(np.mean(dc[on])) if np.any(on) else 0.0
            s_m = (s_m + self.gamma * ctc).tocsr()
        s_m.sort_indices()
        b = self.layout.rigid_body_modes(self.u_cols)
        amg = self.amg["mechanics"] = self._amg("mechanics", s_m, "sa", b, old, tol)
        if self.r_rows.size:
            # the multipliers' Schur complement through the augmented block (k x k):
            # u = q - Z m with q = S^-1 (f + gamma C^T g), Z = S^-1 B, (C Z) m = C q - g
            self.z_r = np.column_stack([amg(np.asarray(self.a_ur[:, k].todense()).ravel())
                                        for k in range(self.r_cols.size)])
            self.k_r = np.asarray(self.a_ru @ self.z_r)

    def _amg(self, key: str, m: sps.csr_matrix, kind: str, nullspace, old: dict, tol: float) -> _Amg:
        prev = old.get(key)
        if prev is not None and prev.changed(m) <= tol:
            self.stats.amg_reused += 1
            return prev
        t0 = time.perf_counter()
        out = _Amg(m, kind, nullspace)
        self.stats.amg_builds += 1
        self.stats.seconds_amg += time.perf_counter() - t0
        return out

    # -------------------------------------------------------------- flow-like
    def _setup_flow(self, a: sps.csr_matrix, blk, d_mech: np.ndarray | None, old: dict, tol: float) -> dict:
        lay = self.layout
        intf_names = [n for n in blk.unknowns if lay.unknown_where.get(n) == "interface"]
        is_intf = np.zeros(blk.size, dtype=bool)
        for nm in intf_names:
            s0, s1 = lay.unknown_ranges[nm]
            is_intf |= (blk.cols >= s0) & (blk.cols < s1)
        c_rows, c_cols = blk.rows[~is_intf], blk.cols[~is_intf]
        v_rows, v_cols = blk.rows[is_intf], blk.cols[is_intf]
        s_cc = _sub(a, c_rows, c_cols)
        out = {"name": blk.name, "rows": np.concatenate([c_rows, v_rows]), "cols": blk.cols,
               "c_rows": c_rows, "c_cols": c_cols, "v_rows": v_rows, "v_cols": v_cols}
        if v_cols.size:
            dv = _diag_of(a, v_rows, v_cols)
            dv = np.where(dv == 0.0, 1.0, dv)
            a_cv, a_vc = _sub(a, c_rows, v_cols), _sub(a, v_rows, c_cols)
            s_cc = (s_cc - a_cv @ sps.diags(1.0 / dv) @ a_vc).tocsr()
            out.update(dv=dv, a_cv=a_cv, a_vc=a_vc)
        if d_mech is not None:  # fixed-stress-like diagonal of the coupling to the displacements
            a_cu, a_uc = _sub(a, c_rows, self.u_cols), _sub(a, self.u_rows, c_cols)
            if a_cu.nnz and a_uc.nnz:
                dm = np.where(d_mech == 0.0, np.inf, d_mech)
                fs = np.asarray(a_cu.multiply((sps.diags(1.0 / dm) @ a_uc).T).sum(axis=1)).ravel()
                s_cc = (s_cc - sps.diags(fs)).tocsr()
        s_cc.sort_indices()
        out["amg"] = self._amg(blk.name, s_cc, "rs", None, old, tol)
        self.amg[blk.name] = out["amg"]
        return out

    # -------------------------------------------------------------- application
    def __call__(self, r: np.ndarray) -> np.ndarray:
        x = np.zeros(self.n)
        for fb in reversed(self.flow_blocks):  # back to front: thermal, flow, ...
            rb = r[fb["rows"]]
            if fb["coupling"] is not None:
                rb = rb - fb["coupling"] @ x[fb["coupled_cols"]]
            nb = fb["c_cols"].size
            r_c, r_v = rb[:nb], rb[nb:]
            if fb["v_cols"].size:
                xv0 = r_v / fb["dv"]
                xc = fb["amg"](r_c - fb["a_cv"] @ xv0)
                x[fb["v_cols"]] = (r_v - fb["a_vc"] @ xc) / fb["dv"]
            else:
                xc = fb["amg"](r_c)
            x[fb["c_cols"]] = xc
        if self.rest.size:
            x[self.rest] = r[self.rest] / self.rest_diag
        if self.mech:
            rm = r[self.mech_rows_all].copy()
            if self.mech_coupling is not None:
                rm -= self.mech_coupling @ x[self.other_cols]
            nu, ng = self.u_rows.size, self.g_rows.size
            r_u, r_g, r_r = rm[:nu], rm[nu:nu + ng], rm[nu + ng:]
            rhs_u = r_u
            if ng:
                rhs_u = rhs_u - self.a_ml @ self.lu.solve(r_g)
            rhs_u = self.sign * rhs_u
            if r_r.size:
                q = self.amg["mechanics"](rhs_u + self.gamma * (self.a_ru.T @ r_r))
                x_r = np.linalg.lstsq(self.k_r, self.a_ru @ q - r_r, rcond=None)[0]
                x_u = q - self.z_r @ x_r
                x[self.r_cols] = x_r
            else:
                x_u = self.amg["mechanics"](rhs_u)
            x[self.u_cols] = x_u
            if ng:
                x[self.g_cols] = self.lu.solve(r_g - self.c_lm @ x_u)
        return x


def _diag_of(a: sps.csr_matrix, rows: np.ndarray, cols: np.ndarray) -> np.ndarray:
    """a[rows[i], cols[i]] for all i (the diagonal of a block whose rows and columns pair)."""
    sub = a[rows][:, cols]
    return np.asarray(sub.diagonal()).ravel()


# ---------------------------------------------------------------------------------------------
# the solver
# ---------------------------------------------------------------------------------------------
class IterativeSolver:
    """GMRES with the block preconditioner (module docstring), with the interface of
    :class:`DirectSolver`.

    ``restart``, ``tolerance`` (the relative forcing term), ``max_iterations``: of GMRES
    (``solver.gmres_restart``, ``solver.gmres_tolerance``, ``solver.gmres_max_iterations``);
    ``atol``: absolute floor of the stopping test (2-norm); ``fallback``: solve a failed system
    directly (with a warning) if it has at most ``fallback_max_size`` unknowns; ``direct``: the
    backend of that fallback (and of ``requested``, the kind of LU that
    ``initialization.factorization_seconds`` measures as the unit of the cost).
    """

    backend = "iterative"

    def __init__(self, layout: BlockLayout, *, restart: int = 40, tolerance: float = 1e-8,
                 max_iterations: int = 400, atol: float = 0.0, fallback: bool = True,
                 fallback_max_size: int = FALLBACK_MAX_SIZE, direct: str = "auto",
                 amg_rebuild_tol: float = 0.1) -> None:
        if restart < 1 or max_iterations < 1 or not tolerance > 0:
            raise ValueError("gmres_restart and gmres_max_iterations must be >= 1, gmres_tolerance > 0")
        self.layout = layout
        self.restart, self.tolerance, self.max_iterations, self.atol = restart, tolerance, max_iterations, atol
        self.fallback, self.fallback_max_size = fallback, fallback_max_size
        self.requested, self.equilibrate = direct, True
        self.amg_rebuild_tol = amg_rebuild_tol
        self.stats = SolverStats()
        self.krylov = KrylovStats()
        self.lu_seconds: float | None = None
        self._direct: DirectSolver | None = None
        self._pc: BlockPreconditioner | None = None
        self._last: tuple[sps.csr_matrix, Factorization] | None = None

    def reset(self) -> None:
        """Forget the preconditioner (the next factorization builds every hierarchy afresh)."""
        self._pc, self._last = None, None
        if self._direct is not None:
            self._direct.reset()

    def release(self) -> None:
        self.reset()
        if self._direct is not None:
            self._direct.release()
            self._direct = None

    def factorize(self, a: sps.spmatrix) -> Factorization:
        """Set up the preconditioner of ``a``; the returned callable solves ``a x = b`` by GMRES."""
        a = sps.csr_matrix(a)
        a.sort_indices()
        if a.shape != (self.layout.n, self.layout.n):
            raise LinearSolverError(f"iterative: matrix of shape {a.shape} for a layout of {self.layout.n} unknowns")
        if not np.all(np.isfinite(a.data)):
            raise LinearSolverError("iterative: matrix has non-finite entries")
        last = self._last
        if last is not None and last[0].shape == a.shape and last[0].nnz == a.nnz and \
                np.array_equal(last[0].indices, a.indices) and np.array_equal(last[0].indptr, a.indptr) and \
                np.array_equal(last[0].data, a.data):
            self.stats.reused += 1
            return last[1]
        t0 = time.perf_counter()
        amg0 = self.krylov.seconds_amg
        builds0 = self.krylov.amg_builds
        pc = BlockPreconditioner(self.layout, a, self._pc, self.amg_rebuild_tol, self.krylov)
        dt = time.perf_counter() - t0
        self._pc = pc
        self.krylov.setups += 1
        self.krylov.seconds_setup += dt
        self.stats.factorizations += 1
        self.stats.analyses += self.krylov.amg_builds - builds0
        self.stats.seconds_analysis += self.krylov.seconds_amg - amg0
        self.stats.seconds_factorization += dt - (self.krylov.seconds_amg - amg0)
        info: dict = {}

        def solve(b: np.ndarray) -> np.ndarray:
            b = np.asarray(b, dtype=np.float64)
            if b.ndim == 2:
                return np.column_stack([solve(b[:, k]) for k in range(b.shape[1])])
            t1 = time.perf_counter()
            nb = float(np.linalg.norm(b))
            rtol = self.tolerance if nb == 0.0 else max(min(self.tolerance, self.atol / nb if self.atol > 0
                                                                else self.tolerance), ROUNDOFF_RTOL)
            res = gmres_right(a.dot, pc, b, rtol=rtol, restart=self.restart, max_iterations=self.max_iterations)
            self.krylov.seconds_krylov += time.perf_counter() - t1
            self.krylov.iterations.append(res.iterations)
            self.krylov.last_history = res.history
            self.stats.solves += 1
            self.stats.seconds_solve += time.perf_counter() - t1
            info["residual"] = res.history[-1] / nb if nb > 0 else 0.0
            if res.converged and np.all(np.isfinite(res.x)):
                return res.x
            return self._failed(a, b, res)

        fac = Factorization("iterative", solve, info)
        self._last = (a, fac)
        return fac

    def _failed(self, a: sps.csr_matrix, b: np.ndarray, res: GmresResult) -> np.ndarray:
        self.krylov.failures += 1
        h = res.history
        pick = h if len(h) <= 12 else h[:6] + h[-6:]
        hist = ", ".join(f"{v:.3e}" for v in pick) + ("" if len(h) <= 12 else f" ({len(h)} values)")
        nb = float(np.linalg.norm(b))
        what = (f"GMRES did not converge in {res.iterations} iterations (restart {self.restart}): relative "
                f"residual {h[-1] / nb if nb else 0:.3e} > tolerance {self.tolerance:.1e} "
                f"(absolute floor {self.atol:.1e}); residual history |b - A x|: {hist}")
        if not self.fallback or a.shape[0] > self.fallback_max_size:
            why = "fallback disabled" if not self.fallback else \
                f"{a.shape[0]} unknowns > fallback_max_size {self.fallback_max_size}"
            raise KrylovError(f"iterative: {what}; no direct fallback ({why})")
        warnings.warn(f"iterative: {what}; solved by the direct solver instead", IterativeFallbackWarning,
                      stacklevel=3)
        log.warning("iterative solver fell back to the direct solver: %s", what)
        if self._direct is None:
            self._direct = DirectSolver(self.requested, equilibrate=True)
        self.krylov.fallbacks += 1
        x = self._direct.factorize(a)(b)
        self.lu_seconds = self._direct.lu_seconds
        return x
