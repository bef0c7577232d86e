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

* *contact mechanics* (u, u_m, lambda, rigid; :class:`_ContactMechanics`): per fracture cell a
  local row transformation Q eliminates lambda exactly through the wall force balance (the
  half-difference of the two walls' rows holds lambda with the identity) and a local column
  transformation T changes (u_m side 1, side 2) to (wall average, jump). In the transformed
  system the stick (and closed-normal) contact rows are constraints on the jump, eliminated
  exactly; open cells keep their walls' own variables (lambda from the contact rows, substituted
  into each wall's balance); slip cells keep the free tangential jump with its friction row. The
  remaining (u, average, free jump) block is elasticity-like: one W-cycle of pyamg smoothed
  aggregation (:class:`AmgOptions`: 2 x 2 nodes, strength threshold 0.08; near-null space: the
  rigid-body modes of the cells and walls, zero on the jumps, and the wall translations of the
  slip and open cells, :func:`wall_translation_modes`; an overlapping Schwarz sweep on the
  fracture nodes and their neighbours, forward before and backward after the coarse correction,
  block Gauss-Seidel elsewhere). The rigid-mode multipliers (traction boundaries all round) by
  an augmented Lagrangian, ``S + gamma C^T C`` and the 3 x 3 Schur complement. The stage is
  ``T K~^-1 Q``, exact but for the cycle.
* *flow-like blocks* (every other effect: ``flow`` (p, p_f, v_m), ``thermal`` (T, T_f, w_m)):
  the interface unknowns (v_m, w_m) condensed with their diagonal, a fixed-stress-like diagonal
  ``- diag(A_fm diag(A_mm)^-1 A_mf)`` added (the coupling to the mechanics unknowns), then one
  V-cycle of classical (Ruge-Stueben) AMG.

**Reuse.** The same matrix as last time reuses the whole preconditioner; otherwise the local
groups and Schur complements are rebuilt (sparse products, cheap) and an AMG hierarchy is rebuilt
only when its matrix changed by more than ``amg_rebuild_tol`` (relative Frobenius norm) from the
one it was built for; else the old hierarchy preconditions the new matrix.

**Failure.** No convergence within ``max_iterations`` (or a breakdown, or a restart whose true
residual exceeds ``DIVERGED |b|``): below
``fallback_max_size`` unknowns the system is solved by a :class:`DirectSolver` with a warning
(``IterativeFallbackWarning``) that gives the residual history; above it, or with
``fallback=False``, :class:`LinearSolverError` names the history. Never a silent step.
"""
from __future__ import annotations

import gc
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

#: the direct fallback of a failed Krylov solve is tried up to this many unknowns by default (the
#: scene's solver, solvers/factory.py, sets it where a direct run fits by its memory estimate)
FALLBACK_MAX_SIZE = 300_000
#: the smallest relative GMRES residual asked for (round-off of the equilibrated systems)
ROUNDOFF_RTOL = 1e-13
#: a restart whose true residual is below ROUNDOFF_BACKWARD * || |A| |x| + |b| || has converged:
#: the residual of x is then round-off (a backward error of 1e3 eps; measured on the hard cases
#: stick_slip_cycling, 1.2e-13 |b|, and stiffness_contrast_1e8, |b| = 9e-12 reduced to 1.8e-18,
#: which ran to the iteration limit and the direct fallback before)
ROUNDOFF_BACKWARD = 1e3 * np.finfo(float).eps
#: a restart whose true residual exceeds this multiple of |b| ends the solve as failed
DIVERGED = 1e3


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
                max_iterations: int = 400, floor=None) -> GmresResult:
    """Restarted GMRES, right-preconditioned: minimizes |b - A M y| over the Krylov space of A M,
    x = M y. Stops when |b - A x| <= max(rtol |b|, atol) (true residual, checked at the end), or,
    with ``floor(x)`` (the attainable residual of x in floating point), at a restart whose true
    residual is below it: round-off, not a failure."""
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
        if beta <= target or (floor is not None and np.isfinite(beta) and beta <= floor(x)):
            return GmresResult(x, True, it, hist)
        if not np.isfinite(beta) or beta > DIVERGED * bnorm:
            break  # lost: the preconditioned operator amplifies round-off (no later restart recovers)
    return GmresResult(x, False, it, hist)


def _upper_solve(h: np.ndarray, g: np.ndarray) -> np.ndarray:
    from scipy.linalg import solve_triangular

    return solve_triangular(h, g, lower=False, check_finite=False)


# ---------------------------------------------------------------------------------------------
# the block preconditioner
# ---------------------------------------------------------------------------------------------
MECHANICS_BLOCKS = ("mechanics", "contact")


@dataclass(frozen=True)
class AmgOptions:
    """Options of the mechanics stage's smoothed aggregation (scene keys ``solver.amg_strength``,
    ``solver.amg_cycle``, ``solver.amg_wall_modes``; measured in docs/iterative_solvers.md,
    "Wall-translation modes").

    ``strength``: the threshold theta of pyamg's symmetric strength of connection (0 keeps every
    coupling strong, so the aggregates also follow the weak entries of MPSA's extended stencil);
    ``cycle``: ``"V"`` or ``"W"``; ``wall_modes``: add the relative translations of the two walls
    of every fracture cell whose jump is free (slip: tangential; open: tangential and normal) to
    the near-null space (:func:`wall_translation_modes`)."""

    strength: float = 0.08
    cycle: str = "W"
    wall_modes: bool = True

    def __post_init__(self) -> None:
        if not (0.0 <= self.strength < 1.0):
            raise ValueError(f"solver.amg_strength: {self.strength} is not in [0, 1)")
        if self.cycle not in ("V", "W"):
            raise ValueError(f"solver.amg_cycle: {self.cycle!r} is not 'V' or 'W'")


class _Amg:
    """An AMG hierarchy for matrix ``m`` (kept with the values it was built for). ``patches``
    (smoothed aggregation on 2 x 2 nodes): the nodes whose smoothing on the finest level is an
    overlapping Schwarz sweep over their neighbourhood (the node and the nodes its rows touch,
    exact local solves), every other node is its own subdomain (block Gauss-Seidel in the same
    sweep); the coarser levels by symmetric block Gauss-Seidel (pyamg takes a list of smoothers
    as one per level)."""

    def __init__(self, m: sps.csr_matrix, kind: str, nullspace: np.ndarray | None = None,
                 patches: np.ndarray | None = None, options: AmgOptions | None = None) -> None:
        import pyamg

        self.built_for = m
        opt = options or AmgOptions()
        cycle = "V"
        if kind == "sa":
            cycle = opt.cycle
            mb = _canonical_bsr(m) if m.shape[0] % 2 == 0 else m
            pre: object = ("block_gauss_seidel", {"sweep": "symmetric"})
            post: object = pre
            if patches is not None and patches.size and m.shape[0] % 2 == 0:
                # forward sweep before, backward after the coarse correction (the symmetric sweep
                # on both sides diverged on a Salt Cove system, measured: docs/iterative_solvers.md)
                sub, ptr = _schwarz_patches(m, patches)
                inv, iptr = _schwarz_inverses(m, sub, ptr)
                keys = {"subdomain": sub, "subdomain_ptr": ptr, "inv_subblock": inv, "inv_subblock_ptr": iptr}
                pre = [("schwarz", {**keys, "sweep": "forward"}), pre]
                post = [("schwarz", {**keys, "sweep": "backward"}), post]
            self.ml = pyamg.smoothed_aggregation_solver(
                mb, B=nullspace, symmetry="nonsymmetric", improve_candidates=None, max_coarse=500,
                strength=("symmetric", {"theta": opt.strength}),
                coarse_solver="splu", smooth=("jacobi", {"omega": 4.0 / 3.0, "weighting": "local"}),
                presmoother=pre, postsmoother=post)
        else:
            self.ml = pyamg.ruge_stuben_solver(m, strength=("classical", {"theta": 0.25}), max_coarse=500,
                                               coarse_solver="splu")
        self._pc = self.ml.aspreconditioner(cycle=cycle)

    def changed(self, m: sps.csr_matrix) -> float:
        """Relative Frobenius change of ``m`` from the matrix the hierarchy was built for; infinite
        for another sparsity pattern (in the mechanics stage: another set of constrained jumps)."""
        old = self.built_for
        if old.shape != m.shape or old.nnz != m.nnz or not (np.array_equal(old.indptr, m.indptr)
                                                             and np.array_equal(old.indices, m.indices)):
            return np.inf
        return float(spla.norm(m - old) / max(spla.norm(old), 1e-300))

    def __call__(self, b: np.ndarray) -> np.ndarray:
        return self._pc.matvec(b)


def _node_graph(m: sps.spmatrix) -> sps.csr_matrix:
    """``m``'s sparsity on 2 x 2 nodes (rows and columns of dofs 2k, 2k + 1 to node k): entry (i, j)
    counts the nonzeros of ``m`` in block (i, j)."""
    mc = sps.coo_matrix(m)
    return sps.csr_matrix((np.ones(mc.nnz), (mc.row // 2, mc.col // 2)), shape=(m.shape[0] // 2, m.shape[1] // 2))


def _schwarz_patches(m: sps.csr_matrix, nodes: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """pyamg's Schwarz subdomains (``subdomain``, ``subdomain_ptr``) on the 2 x 2 nodes of ``m``:
    for each node in ``nodes`` the node and every node its two rows touch, for every other node
    the node alone (both dofs)."""
    nn = m.shape[0] // 2
    graph = _node_graph(m)
    on = np.zeros(nn, dtype=bool)
    on[nodes] = True
    pat = (sps.diags(on.astype(float)) @ graph + sps.diags((~on).astype(float))).tocsr()
    pat.sum_duplicates()
    pat.sort_indices()
    sub = (2 * pat.indices[:, None] + np.arange(2)[None, :]).ravel().astype(np.int32)
    return sub, (2 * pat.indptr).astype(np.int32)


def _schwarz_inverses(m: sps.csr_matrix, sub: np.ndarray, ptr: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The inverses of the Schwarz subdomain blocks ``m[s][:, s]`` (``s`` the indices of one
    subdomain), row-major and concatenated as pyamg's ``inv_subblock`` / ``inv_subblock_ptr``:
    batched over the subdomains of each size (pyamg inverts them one by one in a Python loop, 1 s
    of a 2 s setup at 7k cells). A block whose smallest singular value is at most pyamg's
    ``set_tol`` times its largest gets pyamg's pseudo-inverse (those singular values dropped), as
    pyamg does. The other blocks get LAPACK's inverse, equal to pyamg's least-squares one to
    round-off (8e-15 relative on Salt Cove); the slip regime is sensitive even to that
    (docs/iterative_solvers.md: 12 direct fallbacks at 6/120 with these, none with pyamg's)."""
    from pyamg import amg_core
    from pyamg.util.params import set_tol

    size = np.diff(ptr).astype(np.int64)
    iptr = np.zeros(ptr.shape, dtype=m.indices.dtype)
    iptr[1:] = np.cumsum(size * size)
    blocks = np.zeros(int(iptr[-1]), dtype=m.dtype)
    amg_core.extract_subblocks(m.indptr, m.indices, m.data, blocks, iptr, sub, ptr, int(ptr.size - 1), m.shape[0])
    rcond = set_tol(m.dtype)
    for s in np.unique(size):
        flat = iptr[:-1][size == s][:, None] + np.arange(s * s)
        blk = blocks[flat].reshape(-1, s, s)
        sv = np.linalg.svd(blk, compute_uv=False)
        bad = ~(sv[:, -1] > rcond * sv[:, 0])  # pyamg's pseudo-inverse drops these singular values
        inv = np.empty_like(blk)
        if np.any(~bad):
            inv[~bad] = np.linalg.inv(blk[~bad])
        if np.any(bad):
            inv[bad] = np.linalg.pinv(blk[bad], rcond=rcond)
        blocks[flat] = inv.reshape(-1, s * s)
    return blocks, iptr


def _canonical_bsr(m: sps.csr_matrix) -> sps.bsr_matrix:
    """``m`` (sorted CSR, no duplicates) on 2 x 2 blocks, flagged canonical: its block columns are
    sorted and unique (checked), so pyamg's ``abs`` of it does not run scipy's BSR
    ``sum_duplicates`` (1 s per call at 35k cells)."""
    mb = m.tobsr(blocksize=(2, 2))
    mb.sort_indices()
    rows = np.repeat(np.arange(mb.indptr.size - 1), np.diff(mb.indptr))
    if not np.any((np.diff(mb.indices) == 0) & (np.diff(rows) == 0)):
        mb.has_canonical_format = True
    return mb


def _sub(a: sps.csr_matrix, rows: np.ndarray, cols: np.ndarray) -> sps.csr_matrix:
    return a[rows][:, cols].tocsr()


def _local_blocks(a: sps.csr_matrix, rows: np.ndarray, cols: np.ndarray) -> np.ndarray:
    """The dense blocks ``a[rows[i]][:, cols[i]]`` of all i at once: (n, p, q)."""
    n, p = rows.shape
    q = cols.shape[1]
    sub = a[rows.ravel()][:, cols.ravel()].tocoo()
    bi, bj = sub.row // p, sub.col // q
    on = bi == bj
    out = np.zeros((n, p, q))
    np.add.at(out, (bi[on], sub.row[on] % p, sub.col[on] % q), sub.data[on])
    return out


def _block_diagonal(blocks: np.ndarray, rows: np.ndarray, cols: np.ndarray, n: int) -> sps.csr_matrix:
    """The n x n matrix with ``blocks[i]`` at ``(rows[i], cols[i])`` and the identity on every row
    outside ``rows`` (its column equal to its row)."""
    k, p, q = blocks.shape
    r = np.broadcast_to(rows[:, :, None], (k, p, q)).ravel()
    c = np.broadcast_to(cols[:, None, :], (k, p, q)).ravel()
    rest = np.setdiff1d(np.arange(n), rows.ravel())
    return sps.csr_matrix((np.concatenate([blocks.ravel(), np.ones(rest.size)]),
                           (np.concatenate([r, rest]), np.concatenate([c, rest]))), shape=(n, n))


#: graph steps over the cells by which a wall-translation mode extends from the walls (measured on
#: the first Newton systems of Salt Cove and the synthetic network, docs/iterative_solvers.md: at
#: Salt Cove 0.25/10.8 0 steps 71 GMRES iterations, 3: 46, 4: 40, 6: 54, 16-200: 62-70; 1-8 steps
#: within 15 % of each other at the other sizes)
WALL_MODE_HOPS = 4
#: the cells a mode reaches from several walls take their mean if the walls agree within this
#: relative variance (sin^2 of half the angle between two contributions: 60 degrees), else 0
WALL_MODE_SPREAD = 0.25


def wall_translation_modes(side1: sps.csr_matrix, side2: sps.csr_matrix, graph: sps.csr_matrix,
                           jump: np.ndarray, hops: int = WALL_MODE_HOPS) -> np.ndarray:
    """The cells' part of a near-null mode of the contact mechanics: the two walls of each fracture
    cell translated against each other by ``jump`` ((nf, 2), global frame; rows of zeros for the
    fracture cells that take no part). ``side1``, ``side2`` ((nf, ncell) patterns): the cells each
    wall's rows touch; those move by ``-jump / 2`` and ``+jump / 2``. The mode then extends by
    ``hops`` steps over ``graph`` (the cells' adjacency): a cell takes the mean of its valued
    neighbours where they agree (``WALL_MODE_SPREAD``); where contributions disagree (tips,
    intersections, between two fractures) the cell keeps 0 and stops the extension. Returns
    (ncell, 2).

    A slipping or open fracture cell has no stiffness against the relative motion of its walls, so
    the elasticity-like block has low-energy modes that are discontinuous across the fracture,
    which the rigid-body modes of an aggregate straddling the fracture cannot represent (measured:
    the GMRES count grew 1.5x per halving of h_fracture with them, about 1.1x with these added).
    """
    on = np.any(jump != 0.0, axis=1).astype(float)
    half = 0.5 * jump
    both = (side1 + side2).T.tocsr()
    n = both @ on
    v = side2.T @ half - side1.T @ half
    q = both @ (on * np.einsum("ij,ij->i", half, half))
    val = np.zeros((side1.shape[1], 2))
    have = np.zeros(side1.shape[1], dtype=bool)
    bad = np.zeros_like(have)

    def settle(cand: np.ndarray) -> None:
        mean = v[cand] / n[cand, None]
        spread = q[cand] / n[cand] - np.einsum("ij,ij->i", mean, mean)
        ok = spread <= WALL_MODE_SPREAD * q[cand] / n[cand]
        idx = np.flatnonzero(cand)
        val[idx[ok]] = mean[ok]
        have[idx[ok]] = True
        bad[idx[~ok]] = True

    settle(n > 0)
    for _ in range(hops):
        cand = ~have & ~bad & (graph @ have.astype(float) > 0)
        if not np.any(cand):
            break
        src = np.where(have[:, None], val, 0.0)
        n = graph @ have.astype(float)
        v = graph @ src
        q = graph @ np.einsum("ij,ij->i", src, src)
        settle(cand)
    return val


class _ContactMechanics:
    """The mechanics stage of :class:`BlockPreconditioner`: u, u_m, lambda and the rigid-mode
    multipliers, on the rows (momentum, force_balance, contact_normal, contact_tangential,
    rigid) and columns (u, u_m, lambda, rigid) of the system, in that order.

    Per fracture cell (sides 1, 2; rotation R; ``BlockLayout.fracture_mortars``) the stage
    transforms the system locally, ``K = Q A T``:

    * columns: ``u_m1 = w - R^T j / 2``, ``u_m2 = w + R^T j / 2`` (wall average w, global frame;
      jump j, local frame), and ``j = Y y`` (a local rotation below);
    * rows: the force-balance rows unscaled by the solver's row equilibration (recovered from
      their ``lambda`` entries, which are ``-R^T`` on side 1 and ``+R^T`` on side 2, eq. (4f)),
      then their sum ``F1 + F2`` (no lambda: the rows of w) and half-difference
      ``Delta = R (F2 - F1) / 2 = lambda + ...`` (lambda with the identity), and the contact rows
      ``C = C_l lambda + C_j j`` with lambda eliminated exactly: ``C' = C - C_l Delta``;
    * per cell by the singular values of its 2 x 2 ``C_l``: zero (stick, a closed normal row):
      the rows are constraints on the jump, ``y_c = ...`` with the identity (exactly eliminated);
      both nonzero (open): no change of variables, ``lambda = C_l^-1 (C - C_j j)`` substituted
      into each wall's own force balance (the rows of u_m1, u_m2); one of each (slip):
      ``Y = [c, c_perp]`` from the constraint row ``c . j`` and the friction row
      ``-u_1 . C' / sigma_1`` for the free component.

    What remains, ``(u, w, y_free)`` with the momentum, wall-sum and traction rows (sign-flipped
    to a positive diagonal, the interface rows to unit max), is elasticity-like: one cycle of
    smoothed aggregation (rigid-body modes of u and w as near-null space, 0 on the jumps, and the
    wall translations of the slip and open cells, :meth:`_wall_modes`),
    augmented by ``gamma C^T C`` for the rigid-mode multipliers. The constrained jumps are
    solved before it, lambda after it (``Delta`` rows): the stage is ``T K~^-1 Q`` with ``K~``
    exact but for the cycle (measured on Salt Cove in docs/iterative_solvers.md).
    """

    def __init__(self, pc: BlockPreconditioner, a: sps.csr_matrix, old: dict, tol: float) -> None:
        lay = pc.layout
        self.rows = np.concatenate([pc.u_rows, pc.g_rows, pc.r_rows])
        self.cols = np.concatenate([pc.u_cols, pc.g_cols, pc.r_cols])
        am = _sub(a, self.rows, self.cols)
        n, nu, nr = self.rows.size, pc.u_rows.size, pc.r_rows.size
        self.n, self.nr = n, nr
        nm2 = lay.cols_of("u_m").size
        nx = nu + nm2  # the (u, u_m) columns: the elastic block
        self.nx = nx
        mort, rot = lay.fracture_mortars, lay.fracture_rotations
        nf = mort.shape[0] if nm2 else 0
        if nm2 and (nf == 0 or 4 * nf != nm2):
            raise LinearSolverError("iterative: interface displacements without two interface cells (sides 1, 2) "
                                    "per fracture cell (BlockLayout.fracture_mortars)")
        has_lam = nf > 0 and "lambda" in lay.unknown_ranges and "contact_normal" in lay.equation_ranges
        k2 = np.arange(2)
        if nf:
            side1 = nu + 2 * mort[:, 0:1] + k2  # (nf, 2): rows (force balance) and columns (u_m)
            side2 = nu + 2 * mort[:, 1:2] + k2
            walls = np.hstack([side1, side2])
            rt = np.transpose(rot, (0, 2, 1))
            eye = np.broadcast_to(np.eye(2), (nf, 2, 2))
            tj = np.concatenate([-0.5 * rt, 0.5 * rt], axis=1)  # (nf, 4, 2): u_m of a jump
            if has_lam:
                lam = nu + nm2 + 2 * np.arange(nf)[:, None] + k2
                crow = nu + nm2 + np.column_stack([np.arange(nf), nf + np.arange(nf)])
                b = _local_blocks(am, walls, lam)  # (nf, 4, 2)
                b0 = np.array([-1.0, -1.0, 1.0, 1.0])[None, :, None] * np.concatenate([rt, rt], axis=1)
                dr = np.einsum("ikj,ikj->ik", b, b0)  # the rows' scale: b = dr b0
                if np.any(~(np.abs(dr) > 0)):
                    bad = np.flatnonzero(np.any(~(np.abs(dr) > 0), axis=1))[:5]
                    raise LinearSolverError(f"iterative: force-balance rows without their contact traction "
                                            f"(fracture cells {bad.tolist()})")
            else:
                dr = np.ones((nf, 4))
            inv = 1.0 / dr
            sig = np.concatenate([eye * inv[:, None, :2], eye * inv[:, None, 2:]], axis=2)  # (nf, 2, 4)
            dlt = np.concatenate([-0.5 * rot * inv[:, None, :2], 0.5 * rot * inv[:, None, 2:]], axis=2)
            y = np.broadcast_to(np.eye(2), (nf, 2, 2)).copy()
            self.constrained = np.zeros((nf, 2), dtype=bool)
            if has_lam:
                cl = _local_blocks(am, crow, lam)
                cj = _local_blocks(am, crow, walls) @ tj
                c_prime = np.concatenate([np.zeros((nf, 2, 4)), eye], axis=2) - cl @ np.concatenate(
                    [dlt, np.zeros((nf, 2, 2))], axis=2)  # on [F1, F2, C]
                u_, sv, _ = np.linalg.svd(cl)
                size = np.maximum(np.linalg.norm(cl, axis=(1, 2)), np.linalg.norm(cj, axis=(1, 2)))
                ncon = np.sum(sv <= 1e-10 * size[:, None], axis=1)
                p = np.zeros((nf, 2, 2))
                two, none, one = ncon == 2, ncon == 0, ncon == 1
                if np.any(two):
                    det = np.linalg.det(cj[two])
                    if np.any(~(np.abs(det) > 1e-14 * size[two] ** 2)):
                        bad = np.flatnonzero(two)[~(np.abs(det) > 1e-14 * size[two] ** 2)][:5]
                        raise LinearSolverError(f"iterative: contact rows singular in the jump and the traction "
                                                f"(fracture cells {bad.tolist()})")
                    p[two] = np.linalg.inv(cj[two])
                    self.constrained[two] = True
                if np.any(none):
                    p[none] = -np.linalg.inv(cl[none])
                if np.any(one):
                    w_, v_, s1 = u_[one, :, 1], u_[one, :, 0], sv[one, 0]
                    c = np.einsum("ikj,ik->ij", cj[one], w_)  # the constraint row on j: c . j
                    cn = np.linalg.norm(c, axis=1)
                    if np.any(~(cn > 1e-14 * size[one])):
                        bad = np.flatnonzero(one)[~(cn > 1e-14 * size[one])][:5]
                        raise LinearSolverError(f"iterative: a contact row without traction nor jump "
                                                f"(fracture cells {bad.tolist()})")
                    nc = c / cn[:, None]
                    y[one] = np.stack([nc, np.column_stack([-nc[:, 1], nc[:, 0]])], axis=2)
                    p[one, 0] = w_ / cn[:, None]
                    p[one, 1] = -v_ / s1[:, None]
                    self.constrained[one, 0] = True
                grows = np.hstack([walls, crow])
                qloc = np.concatenate([np.concatenate([sig, np.zeros((nf, 2, 2))], axis=2), p @ c_prime,
                                       np.concatenate([dlt, np.zeros((nf, 2, 2))], axis=2)], axis=1)
                if np.any(none):
                    # no constraint (open): the walls' own variables and rows, lambda from the contact
                    # rows, lambda = C_l^-1 (C - C_j j), substituted into each wall's force balance
                    cli = np.linalg.inv(cl[none])
                    qloc[none] = 0.0
                    qloc[none, :4, :4] = np.eye(4)
                    qloc[none, :4, 4:] = -b[none] @ cli
                    qloc[none, 4:, 4:] = cli
                self.lam = lam.ravel()
                self.delta_rows = crow.ravel()
                self.states = ncon
            else:  # traction-free walls: the walls' own variables and rows
                grows = walls
                qloc = np.broadcast_to(np.eye(4), (nf, 4, 4))
                self.lam = self.delta_rows = np.zeros(0, dtype=np.int64)
                self.states = np.zeros(nf, dtype=np.int64)
            tloc = np.zeros((nf, 4, 4))
            tloc[:, :2, :2] = np.eye(2)
            tloc[:, 2:, :2] = np.eye(2)
            tloc[:, :, 2:] = tj @ y
            sides = self.states == 0  # open (or no contact): no change of variables
            tloc[sides] = np.eye(4)
            q = _block_diagonal(qloc, grows, grows, n)
            t = _block_diagonal(tloc, walls, walls, n)
            con = np.sort(side2[self.constrained])
        else:
            q = t = sps.identity(n, format="csr")
            con = np.zeros(0, dtype=np.int64)
            self.lam = self.delta_rows = np.zeros(0, dtype=np.int64)
            self.states = np.zeros(0, dtype=np.int64)
        k = (q @ am @ t).tocsr()
        # the elastic rows to a positive diagonal, the interface rows to unit max; constraints: identity
        d = k.diagonal()[:nx]
        if np.any(d == 0.0):
            bad = np.flatnonzero(d == 0.0)[:5]
            raise LinearSolverError(f"iterative: zero diagonal in the transformed mechanics block (rows {bad.tolist()} "
                                    f"of momentum, force_balance)")
        rs = np.ones(n)
        rs[:nx] = np.sign(d)
        if nx > nu:
            rmax = np.asarray(abs(k[nu:nx]).max(axis=1).todense()).ravel()
            rs[nu:nx] /= rmax
        rs[con] = 1.0
        scale = sps.diags(rs)
        self.q, self.t, self.k = (scale @ q).tocsr(), t.tocsr(), (scale @ k).tocsr()
        self.con = con
        self.is_con = np.zeros(nx, dtype=bool)
        self.is_con[con] = True
        kxx = self.k[:nx][:, :nx].tocsr()
        keep = sps.diags((~self.is_con).astype(float))
        s_m = (keep @ kxx @ keep + sps.diags(self.is_con.astype(float))).tocsr()
        self.k_x = self.k[:nx].tocsr()
        self.k_delta = self.k[self.delta_rows].tocsr() if self.delta_rows.size else None
        self.gamma = 0.0
        if nr:
            self.a_ur = self.k[:nx][:, n - nr:].tocsr()
            self.a_ru = self.k[n - nr:][:, :nx].tocsr()
            ctc = (self.a_ru.T @ self.a_ru).tocsr()
            dc = ctc.diagonal()
            on = dc > 0
            self.gamma = float(np.mean(s_m.diagonal()[:nu])) / float(np.mean(dc[on])) if np.any(on) else 0.0
            s_m = (s_m + self.gamma * ctc).tocsr()
        s_m.sort_indices()
        # Schwarz patches on the interface nodes (w, y) and the cell nodes their rows touch
        intf_rows = s_m[nu:nx]
        patches = np.unique(np.concatenate([np.arange(nu, nx), intf_rows.indices]) // 2) if nx > nu else None
        jumps = side2[self.states > 0] if nf else None  # the jump slots (zero rigid modes)
        modes = self._near_null(lay, jumps)
        if nf and pc.amg_options.wall_modes:
            modes = np.hstack([modes, self._wall_modes(am, nu, side1, side2, rot, y)])
        self.amg = pc._amg("mechanics", s_m, "sa", modes, old, tol, patches)
        if nr:
            # the multipliers' Schur complement through the augmented block (nr x nr):
            # x = q - Z m with q = S^-1 (f + gamma C^T g), Z = S^-1 B, (C Z) m = C q - g
            self.z_r = np.column_stack([self.amg(np.asarray(self.a_ur[:, i].todense()).ravel()) for i in range(nr)])
            self.k_r = np.asarray(self.a_ru @ self.z_r)

    def _wall_modes(self, am: sps.csr_matrix, nu: int, side1: np.ndarray, side2: np.ndarray, rot: np.ndarray,
                    y: np.ndarray) -> np.ndarray:
        """The wall-translation modes (:func:`wall_translation_modes`) in the stage's columns
        (u, w, y): tangential for the slip and open cells, normal for the open ones (stick cells
        take no part); on the walls of a slip cell w = 0 and the free jump component of
        ``Y^T j`` (the constrained one 0), of an open cell u_m = -+R^T j / 2. Columns scaled to
        unit max; none if no cell takes part."""
        graph = _node_graph(am[:nu, :nu])
        sides = []
        for sd in (side1, side2):  # (nf, ncell): the cells a wall's two rows touch
            pat = _node_graph(am[sd.ravel()][:, :nu])
            pat.data[:] = 1.0
            sides.append(pat)
        out = []
        for k, take in ((0, self.states < 2), (1, self.states == 0)):  # (tangential, normal)
            if not np.any(take):
                continue
            j_loc = np.zeros((side1.shape[0], 2))
            j_loc[take, k] = 1.0
            jump = np.einsum("ikj,ik->ij", rot, j_loc)  # R^T j
            col = np.zeros(self.nx)
            col[:nu] = wall_translation_modes(sides[0], sides[1], graph, jump).ravel()
            op, sl = take & (self.states == 0), take & (self.states == 1)
            col[side1[op]] = -0.5 * jump[op]
            col[side2[op]] = 0.5 * jump[op]
            yv = np.einsum("ikj,ik->ij", y[sl], j_loc[sl])  # Y^T j
            yv[self.constrained[sl]] = 0.0
            col[side2[sl]] = yv
            out.append(col / max(np.abs(col).max(), 1e-300))
        return np.column_stack(out) if out else np.zeros((self.nx, 0))

    def _near_null(self, lay: BlockLayout, jumps: np.ndarray | None) -> np.ndarray:
        """Rigid-body modes on (u, w, y): of the cell centres for u, of the wall-face centres for w
        (the side-1 slot of each fracture cell's u_m), zero on the jumps y (the side-2 slot)."""
        b = lay.rigid_body_modes(self.cols[:self.nx])
        if jumps is not None:
            b[jumps.ravel()] = 0.0
        scale = np.abs(b).max(axis=0)
        return b / np.where(scale > 0, scale, 1.0)

    def __call__(self, r: np.ndarray) -> np.ndarray:
        """``T K~^-1 Q r`` on the stage's rows, in its columns."""
        rp = self.q @ r
        nx, n, nr = self.nx, self.n, self.nr
        w = np.zeros(n)
        yc = rp[self.con]
        w[self.con] = yc
        rhs = rp[:nx] - self.k_x @ w if self.con.size else rp[:nx].copy()
        rhs[self.con] = yc
        if nr:
            r_r = rp[n - nr:]
            qv = self.amg(rhs + self.gamma * (self.a_ru.T @ r_r))
            x_r = np.linalg.lstsq(self.k_r, self.a_ru @ qv - r_r, rcond=None)[0]
            x = qv - self.z_r @ x_r
            w[n - nr:] = x_r
        else:
            x = self.amg(rhs)
        x[self.con] = yc
        w[:nx] = x
        if self.delta_rows.size:  # lambda from the Delta rows (the identity on lambda)
            w[self.lam] = rp[self.delta_rows] - self.k_delta @ w
        return self.t @ w


class BlockPreconditioner:
    """The block preconditioner of the module docstring for one matrix ``a``; ``reuse``: the AMG
    hierarchies of an earlier matrix's preconditioner (``BlockPreconditioner.amg``, by block), each
    reused while its block changed by at most ``amg_rebuild_tol``; the dict is consumed (a
    hierarchy not reused is removed from it and freed before its replacement is built)."""

    def __init__(self, layout: BlockLayout, a: sps.csr_matrix, reuse: dict[str, _Amg] | None = None,
                 amg_rebuild_tol: float = 0.1, stats: KrylovStats | None = None,
                 amg_options: AmgOptions | None = None) -> None:
        self.layout, self.stats = layout, stats if stats is not None else KrylovStats()
        self.amg_options = amg_options or AmgOptions()
        self.n = a.shape[0]
        self.amg: dict[str, _Amg] = {}
        old = reuse or {}
        lay = layout
        handled = np.zeros(self.n, dtype=bool)
        # ---- mechanics: u, interface groups (lambda, u_m), rigid multipliers
        self.u_rows, self.u_cols = lay.rows_of("momentum"), lay.cols_of("u")
        self.mech = self.u_cols.size > 0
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
        self.g_rows = lay.rows_of("force_balance", "contact_normal", "contact_tangential")
        self.g_cols = lay.cols_of("u_m", "lambda")
        if self.g_rows.size != self.g_cols.size:
            raise LinearSolverError(f"iterative: {self.g_rows.size} interface rows (force_balance, contact) for "
                                    f"{self.g_cols.size} interface unknowns (u_m, lambda)")
        # (the mechanics hierarchy is rebuilt for every matrix, not offered for reuse, as before
        # 2026-12-17: the slip cells' free directions turn without a change of pattern, and a trial
        # with reuse within 10 % gave 118 GMRES iterations per step and 6 direct fallbacks on the
        # slip_ramped regime at 6/120, without it 131 and 12; that regime is round-off sensitive
        # (docs/iterative_solvers.md), so the trial decides nothing, and the stick regime reused
        # it once in 5 Newton steps at 2/60)
        self.mechanics = _ContactMechanics(self, a, old, tol)

    def _amg(self, key: str, m: sps.csr_matrix, kind: str, nullspace, old: dict, tol: float,
             patches: np.ndarray | None = None) -> _Amg:
        prev = old.get(key)
        if prev is not None and prev.changed(m) <= tol:
            self.stats.amg_reused += 1
            return prev
        if prev is not None:  # not reusable: freed before the new one is built (peak memory)
            del old[key], prev
            gc.collect()
        t0 = time.perf_counter()
        out = _Amg(m, kind, nullspace, patches, self.amg_options)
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
            x[self.mech_cols_all] = self.mechanics(rm)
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
                 amg_rebuild_tol: float = 0.1, amg_options: AmgOptions | None = None) -> None:
        if restart < 1 or max_iterations < 1 or not tolerance > 0:
            raise ValueError("gmres_restart and gmres_max_iterations must be >= 1, gmres_tolerance > 0")
        self.layout = layout
        self.restart, self.tolerance, self.max_iterations, self.atol = restart, tolerance, max_iterations, atol
        self.fallback, self.fallback_max_size = fallback, fallback_max_size
        self.requested, self.equilibrate = direct, True
        self.amg_rebuild_tol = amg_rebuild_tol
        self.amg_options = amg_options or AmgOptions()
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
        # the old preconditioner's matrices are freed before the new ones are built; its AMG
        # hierarchies are kept for reuse (peak memory: one preconditioner, not three)
        reuse = self._pc.amg if self._pc is not None else None
        if self._pc is not None:
            self._pc = self._last = last = None
            gc.collect()  # (pyamg's levels and their smoothers are reference cycles: 280 MB per
            #              Newton step at 35k cells stayed allocated until the collector ran)
        t0 = time.perf_counter()
        amg0 = self.krylov.seconds_amg
        builds0 = self.krylov.amg_builds
        pc = BlockPreconditioner(self.layout, a, reuse, self.amg_rebuild_tol, self.krylov, self.amg_options)
        del reuse
        dt = time.perf_counter() - t0
        self._pc = pc
        self.krylov.setups += 1
        self.krylov.seconds_setup += dt
        self.stats.factorizations += 1
        self.stats.analyses += self.krylov.amg_builds - builds0
        self.stats.seconds_analysis += self.krylov.seconds_amg - amg0
        self.stats.seconds_factorization += dt - (self.krylov.seconds_amg - amg0)
        info: dict = {}

        def floor(x: np.ndarray, b: np.ndarray) -> float:  # |A| |x| + |b| (|A| formed when asked)
            abs_a = sps.csr_matrix((np.abs(a.data), a.indices, a.indptr), shape=a.shape)
            return ROUNDOFF_BACKWARD * float(np.linalg.norm(abs_a @ np.abs(x) + np.abs(b)))

        def solve(b: np.ndarray) -> np.ndarray:
            b = np.asarray(b, dtype=np.float64)
            if b.ndim == 2:
                return np.column_stack([solve_one(b[:, k]) for k in range(b.shape[1])])
            return solve_one(b)

        def solve_one(b: np.ndarray) -> np.ndarray:
            t1 = time.perf_counter()
            nb = float(np.linalg.norm(b))
            rtol = self.tolerance if nb == 0.0 else max(min(self.tolerance, self.atol / nb if self.atol > 0
                                                                else self.tolerance), ROUNDOFF_RTOL)
            res = gmres_right(a.dot, pc, b, rtol=rtol, restart=self.restart, max_iterations=self.max_iterations,
                              floor=lambda x: floor(x, b))
            info["rtol"] = rtol
            self.krylov.seconds_krylov += time.perf_counter() - t1
            self.krylov.iterations.append(res.iterations)
            self.krylov.last_history = res.history
            self.stats.solves += 1
            self.stats.seconds_solve += time.perf_counter() - t1
            info["residual"] = res.history[-1] / nb if nb > 0 else 0.0
            if res.converged and np.all(np.isfinite(res.x)):
                return res.x
            return self._failed(a, b, res, rtol)

        fac = Factorization("iterative", solve, info)
        self._last = (a, fac)
        return fac

    def _failed(self, a: sps.csr_matrix, b: np.ndarray, res: GmresResult, rtol: float) -> np.ndarray:
        self.krylov.failures += 1
        h = res.history
        pick = h if len(h) <= 12 else h[:6] + h[-6:]
        hist = ", ".join(f"{v:.3e}" for v in pick) + ("" if len(h) <= 12 else f" ({len(h)} values)")
        nb = float(np.linalg.norm(b))
        what = (f"GMRES did not converge in {res.iterations} iterations (restart {self.restart}): relative "
                f"residual {h[-1] / nb if nb else 0:.3e} > {rtol:.1e} (eta = max(min(gmres_tolerance "
                f"{self.tolerance:.1e}, atol {self.atol:.1e} / |b|), {ROUNDOFF_RTOL:.0e})); residual history "
                f"|b - A x|: {hist}")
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
