"""PETSc backend of the Newton solves (issue 17, ``solver.linear_solver = "petsc"``), through
petsc4py, behind the interface of :class:`~refstate_dfm.solvers.linear.DirectSolver`:
``factorize(a)`` returns a callable on a right-hand side, ``stats`` counts the work
(preconditioner setups as ``analyses``, Krylov solves as ``solves``), ``reset()`` / ``release()``
forget it. Optional: petsc4py is not a pip dependency (the package index has only source
distributions, which compile PETSc); :data:`INSTALL_HINT` is the route measured on Debian 12
(``docs/iterative_solvers_petsc.md``, "Installing PETSc").

**Krylov method.** FGMRES (``ksp_type``), right-preconditioned, on the scaled Newton system
``R J D^-1`` with the Newton residual as right-hand side; a solve stops at
``|b - A x| <= max(rtol |b|, atol)`` (PETSc's default test on the unpreconditioned residual):
``rtol`` is the inexact-Newton forcing term, ``atol`` keeps the solves from going below what
Newton can see.

**Preconditioner** (defaults :data:`DEFAULT_OPTIONS`, chosen by measurement, see the docs),
built from the model's :func:`~refstate_dfm.solvers.blocks.block_layout`:

* PCFIELDSPLIT, Schur type, upper factorization, two fields: ``mech`` = mechanics + contact
  (u, u_m, rigid, lambda) and ``flow`` = every other effect (p, p_f, v_m; T, T_f, w_m).
* ``mech``: the contact rows are not condensed apart here: the whole mechanics + contact block
  (a saddle point in stick, where the traction block is zero) is factorized by MUMPS (LU with
  pivoting), exact in every contact state; ``-fieldsplit_mech_pc_type gamg`` (the rigid-body
  modes are attached as near-null space) or ``hypre`` can be passed instead (measured: they do
  not converge on the contact saddle point, docs).
* ``flow``: at most 5 GMRES iterations on the Schur complement, preconditioned by one BoomerAMG
  V-cycle (hypre) on a fixed-stress-like approximation of it,
  ``A_ff - diag(A_fm diag(A_mm)^-1 A_mf)`` (:func:`fixed_stress_schur`), given to PETSc as the
  user Schur preconditioning matrix (one V-cycle alone: 456 outer iterations on a system of
  ``x_intersection.toml``, 11 with the inner GMRES; measured). With a thermal effect the flow
  field (flow + thermal) is factorized by MUMPS instead (:data:`THERMAL_FLOW_OPTIONS`).

**Reuse.** A matrix of the last pattern is copied into the same PETSc Mat (``setValuesCSR``); the
same matrix as last time reuses everything. The preconditioner of the last setup is kept
(``KSPSetReusePreconditioner``) while the matrix changed by less than ``reuse_tol`` (relative
Frobenius norm) from the one it was built for and the solve with it converged in at most
``reuse_max_iterations`` iterations; otherwise it is set up afresh.

**MPI.** With more than one process (``mpiexec -n P``) every process holds the whole scipy
matrix (the assembly is serial and repeated on each), passes the rows it owns to a distributed
AIJ Mat and gathers the solution: only the solve is distributed.

**Failure.** No convergence: :class:`~refstate_dfm.solvers.linear.KrylovError` (a LinearSolverError) naming the
KSP converged reason and the residual history. Never a silent wrong step.
"""
from __future__ import annotations

import itertools
import time
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sps

from .blocks import BlockLayout
from .linear import Factorization, KrylovError, LinearSolverError, SolverStats, _Pattern

#: how to get petsc4py, measured on Debian 12 (bookworm) as root (docs/iterative_solvers_petsc.md)
INSTALL_HINT = (
    "apt-get install -y python3-petsc4py; then a venv of the system python that sees it and keeps "
    "numpy 1.x (Debian's petsc4py is built against numpy 1.24): "
    "/usr/bin/python3 -m venv --system-site-packages VENV && VENV/bin/pip install 'numpy<2' -e '.[test]' && "
    "echo /usr/lib/petscdir/petsc3.18/x86_64-linux-gnu-real/lib/python3/dist-packages "
    "> VENV/lib/python3.11/site-packages/debian-petsc4py.pth "
    "(or export PETSC_DIR=/usr/lib/petscdir/petsc3.18/x86_64-linux-gnu-real); "
    "see docs/iterative_solvers_petsc.md, 'Installing PETSc'")

#: PETSc options of the solver, relative to its prefix (``options`` override them)
DEFAULT_OPTIONS: dict[str, str] = {
    "pc_type": "fieldsplit",
    "pc_fieldsplit_type": "schur",
    "pc_fieldsplit_schur_fact_type": "upper",
    "fieldsplit_mech_ksp_type": "preonly",
    "fieldsplit_mech_pc_type": "lu",
    "fieldsplit_mech_pc_factor_mat_solver_type": "mumps",
    "fieldsplit_flow_ksp_type": "gmres",
    "fieldsplit_flow_ksp_max_it": "5",
    "fieldsplit_flow_pc_type": "hypre",
    "fieldsplit_flow_pc_hypre_type": "boomeramg",
}
#: with a thermal effect, the flow field (flow + thermal) by MUMPS LU instead: BoomerAMG gave NaN
#: and ILU(0) a zero pivot on its Schur approximation (coarse Salt Cove thermal, measured)
THERMAL_FLOW_OPTIONS: dict[str, str] = {
    "fieldsplit_flow_ksp_type": "preonly",
    "fieldsplit_flow_pc_type": "lu",
    "fieldsplit_flow_pc_factor_mat_solver_type": "mumps",
}
#: with one field only (no flow): the mechanics + contact preconditioner on the whole system
SINGLE_FIELD_OPTIONS: dict[str, str] = {"pc_type": "lu", "pc_factor_mat_solver_type": "mumps"}

_counter = itertools.count()


def _import_petsc():
    """petsc4py's PETSc module, initialized; :class:`LinearSolverError` naming the install route."""
    try:
        import petsc4py

        petsc4py.init(["refstate_dfm"])  # (a no-op once initialized; PETSc ignores the caller's argv)
        from petsc4py import PETSc
    except Exception as e:  # noqa: BLE001 - missing, or built against another numpy ABI
        raise LinearSolverError(f"linear_solver 'petsc' needs petsc4py, which is not importable "
                                f"({type(e).__name__}: {e}). Install: {INSTALL_HINT}") from e
    return PETSc


def petsc_available() -> bool:
    """petsc4py is importable (and initializes)."""
    try:
        _import_petsc()
    except LinearSolverError:
        return False
    return True


def fixed_stress_schur(a: sps.csr_matrix, mech: np.ndarray, flow: np.ndarray) -> sps.csr_matrix:
    """``A_ff - diag(A_fm diag(A_mm)^-1 A_mf)``: the flow block plus the diagonal of the coupling
    through the mechanics block's diagonal (a fixed-stress-like Schur complement approximation;
    rows of ``A_mm`` with a zero diagonal, the contact saddle point, are left out)."""
    a = sps.csr_matrix(a)
    dmm = a[mech][:, mech].diagonal()
    inv = np.where(dmm != 0.0, 1.0 / np.where(dmm != 0.0, dmm, 1.0), 0.0)
    afm = a[flow][:, mech]
    amf = a[mech][:, flow]
    corr = np.asarray((afm @ sps.diags(inv)).multiply(amf.T.tocsr()).sum(axis=1)).ravel()
    return (a[flow][:, flow] - sps.diags(corr)).tocsr()


@dataclass
class PetscStats:
    """Per solve: Krylov iterations, converged reasons; setups done and reused."""

    setups: int = 0
    setups_reused: int = 0
    reasons: list[str] = field(default_factory=list)
    last_history: list[float] = field(default_factory=list)


class PetscSolver:
    """FGMRES with a fieldsplit preconditioner through PETSc (module docstring).

    ``layout``: the model's block layout (None: no fieldsplit, the single-field options);
    ``rtol``: the forcing term relative to |rhs|; ``atol``: absolute floor (2-norm); ``restart``,
    ``max_iterations``, ``ksp_type``: of the KSP; ``options``: PETSc options relative to this
    solver's prefix (e.g. ``{"fieldsplit_mech_pc_type": "gamg"}``), over :data:`DEFAULT_OPTIONS`;
    ``reuse_tol`` and ``reuse_max_iterations``: when a preconditioner is kept for a new matrix.
    """

    def __init__(self, layout: BlockLayout | None, *, rtol: float = 1e-8, restart: int = 50,
                 max_iterations: int = 500, ksp_type: str = "fgmres", options: dict[str, str] | None = None,
                 atol: float = 0.0, reuse_tol: float = 0.05, reuse_max_iterations: int = 30) -> None:
        self.PETSc = _import_petsc()
        self.layout = layout
        self.rtol, self.atol, self.restart, self.max_iterations = rtol, atol, restart, max_iterations
        self.ksp_type = ksp_type
        self.reuse_tol, self.reuse_max_iterations = reuse_tol, reuse_max_iterations
        self.comm = self.PETSc.COMM_WORLD
        self.prefix = f"refstate_dfm_{next(_counter)}_"
        self.fields = self._fields(layout)
        base = DEFAULT_OPTIONS if len(self.fields) > 1 else SINGLE_FIELD_OPTIONS
        if len(self.fields) > 1 and layout.get("thermal") is not None:
            base = {**DEFAULT_OPTIONS, **THERMAL_FLOW_OPTIONS}
        self.options = {**base, **{k.lstrip("-"): str(v) for k, v in (options or {}).items()}}
        self.stats = SolverStats()
        self.petsc = PetscStats()
        self.krylov_iterations: list[int] = []
        self._mat = self._ksp = self._pmat = None
        self._pattern: _Pattern | None = None  # of the Mat: the union of the patterns seen
        self._last: np.ndarray | None = None  # values of the matrix in the Mat
        self._built: np.ndarray | None = None  # values the preconditioner was set up for
        self._built_norm = 0.0
        self._last_fac: Factorization | None = None

    # ------------------------------------------------------------------ layout
    @staticmethod
    def _fields(layout: BlockLayout | None) -> list[tuple[str, np.ndarray]]:
        if layout is None:
            return []
        mech = [b.cols for b in layout.blocks if b.name in ("mechanics", "contact")]
        other = [b.cols for b in layout.blocks if b.name not in ("mechanics", "contact")]
        out = []
        if mech:
            out.append(("mech", np.sort(np.concatenate(mech)).astype(np.int32)))
        if other:
            out.append(("flow", np.sort(np.concatenate(other)).astype(np.int32)))
        return out if len(out) > 1 else []

    # ------------------------------------------------------------------ lifecycle
    def reset(self) -> None:
        """Forget the Mat, the KSP and its preconditioner (the next factorization starts afresh)."""
        for obj in (self._ksp, self._mat, self._pmat):
            if obj is not None:
                obj.destroy()
        self._mat = self._ksp = self._pmat = None
        self._pattern = self._last = self._built = None
        self._last_fac = None

    def release(self) -> None:
        """Free PETSc's memory; the solver stays usable."""
        self.reset()

    def __del__(self) -> None:
        try:
            self.reset()
        except Exception:  # noqa: BLE001 - PETSc finalized at exit
            pass

    # ------------------------------------------------------------------ matrices
    def _range(self, n: int) -> tuple[int, int]:
        size, rank = self.comm.getSize(), self.comm.getRank()
        counts = np.full(size, n // size) + (np.arange(size) < n % size)
        start = int(counts[:rank].sum())
        return start, start + int(counts[rank])

    def _petsc_mat(self, m: sps.csr_matrix, old=None, own: tuple[int, int] | None = None):
        """A (distributed) AIJ Mat of the scipy CSR ``m`` (the rows ``own`` this process owns, by
        default its share of an even split); ``old``: a Mat of the same pattern whose values are
        replaced."""
        PETSc = self.PETSc
        r0, r1 = self._range(m.shape[0]) if own is None else own
        c0, c1 = r0, r1
        loc = m[r0:r1]
        ip, ix = loc.indptr.astype(PETSc.IntType), loc.indices.astype(PETSc.IntType)
        if old is not None:
            old.zeroEntries()
            old.setValuesCSR(ip, ix, loc.data)
            old.assemble()
            return old
        mat = PETSc.Mat().createAIJ(size=((r1 - r0, m.shape[0]), (c1 - c0, m.shape[1])),
                                    csr=(ip, ix, loc.data), comm=self.comm)
        mat.setOption(PETSc.Mat.Option.NEW_NONZERO_ALLOCATION_ERR, True)
        return mat

    def _new_ksp(self):
        PETSc = self.PETSc
        opts = PETSc.Options(self.prefix)
        for k, v in self.options.items():
            opts[k] = v
        ksp = PETSc.KSP().create(comm=self.comm)
        ksp.setOptionsPrefix(self.prefix)
        ksp.setType(self.ksp_type)
        ksp.setTolerances(rtol=self.rtol, atol=self.atol, max_it=self.max_iterations)
        if self.ksp_type in ("gmres", "fgmres", "lgmres"):
            ksp.setGMRESRestart(self.restart)
        ksp.setPCSide(PETSc.PC.Side.RIGHT)
        ksp.setNormType(PETSc.KSP.NormType.UNPRECONDITIONED)
        ksp.setInitialGuessNonzero(False)
        ksp.setConvergenceHistory(length=self.max_iterations + 1, reset=True)
        ksp.setOperators(self._mat)
        pc = ksp.getPC()
        if self.fields:
            pc.setType("fieldsplit")
            r0, r1 = self._range(self.layout.n)
            for name, idx in self.fields:
                own = idx[(idx >= r0) & (idx < r1)]
                iset = PETSc.IS().createGeneral(own, comm=self.comm)
                if name == "mech" and self.layout.vector_dofs.size:
                    iset.compose("nearnullspace", self._near_null_space(own))
                pc.setFieldSplitIS((name, iset))
        ksp.setFromOptions()
        if self.fields and pc.getType() == "fieldsplit" and self.options.get("pc_fieldsplit_type") == "schur" \
                and self.options.get("pc_fieldsplit_schur_precondition", "user") == "user":
            pc.setFieldSplitSchurPreType(PETSc.PC.SchurPreType.USER, self._pmat)
        return ksp

    def _near_null_space(self, own: np.ndarray):
        """The rigid-body modes on the rows ``own`` of the mechanics field (GAMG's near-null space)."""
        PETSc = self.PETSc
        modes = self.layout.rigid_body_modes(own.astype(np.int64))
        vecs = []
        for k in range(modes.shape[1]):
            v = PETSc.Vec().createMPI((own.size, None), comm=self.comm)
            v.setArray(modes[:, k])
            vecs.append(v)
        # (MatNullSpace wants orthonormal vectors)
        PETSc.Vec.normalize(vecs[0])
        for k in range(1, len(vecs)):
            for j in range(k):
                vecs[k].axpy(-vecs[k].dot(vecs[j]), vecs[j])
            vecs[k].normalize()
        return PETSc.NullSpace().create(vectors=vecs, comm=self.comm)

    def _schur_pmat(self, a: sps.csr_matrix):
        (_, mech), (_, flow) = self.fields
        s = fixed_stress_schur(a, mech, flow)
        s.sort_indices()
        r0, r1 = self._range(a.shape[0])  # (the flow rows this process owns: a range of ``flow``)
        return self._petsc_mat(s, None, (int(np.searchsorted(flow, r0)), int(np.searchsorted(flow, r1))))

    # ------------------------------------------------------------------ factorize
    def factorize(self, a: sps.spmatrix) -> Factorization:
        a = sps.csr_matrix(a, dtype=np.float64)
        if a.shape[0] != a.shape[1]:
            raise LinearSolverError(f"matrix is not square: {a.shape}")
        if self.layout is not None and a.shape[0] != self.layout.n:
            raise LinearSolverError(f"petsc: matrix of size {a.shape[0]}, the block layout has {self.layout.n}")
        if not np.all(np.isfinite(a.data)):
            bad = np.unique(np.repeat(np.arange(a.shape[0]), np.diff(a.indptr))[~np.isfinite(a.data)])
            raise LinearSolverError(f"matrix has non-finite entries in rows {bad[:20].tolist()}")
        a.sort_indices()
        vals = None if self._pattern is None else self._pattern.values(a)
        if vals is not None and self._last is not None and np.array_equal(self._last, vals):
            self.stats.reused += 1  # the same matrix as last time
            return self._last_fac
        t0 = time.perf_counter()
        if vals is None:  # a new pattern: the union with the last one (contact rows drop and regain entries)
            pattern = _Pattern.of(a) if self._pattern is None else self._pattern.union(a)
            self.reset()
            self._pattern = pattern
            vals = pattern.values(a)
            a = self._on_pattern(vals)
            self._mat = self._petsc_mat(a)
        else:
            a = self._on_pattern(vals)
            self._petsc_mat(a, self._mat)
        self._last = vals.copy()
        change = np.inf if self._built is None else \
            float(np.linalg.norm(a.data - self._built)) / max(self._built_norm, 1e-300)
        keep = self._ksp is not None and change <= self.reuse_tol
        if keep:
            self._ksp.getPC().setReusePreconditioner(True)
            self._ksp.setOperators(self._mat)
            self.petsc.setups_reused += 1
        else:
            if self.fields:
                if self._pmat is not None:
                    self._pmat.destroy()
                self._pmat = self._schur_pmat(a)
            if self._ksp is None:
                self._ksp = self._new_ksp()
            else:
                self._ksp.getPC().setReusePreconditioner(False)
                self._ksp.setOperators(self._mat)
                if self.fields and self.options.get("pc_fieldsplit_type") == "schur" \
                        and self.options.get("pc_fieldsplit_schur_precondition", "user") == "user":
                    self._ksp.getPC().setFieldSplitSchurPreType(self.PETSc.PC.SchurPreType.USER,
                                                                self._pmat)
            try:
                self._ksp.setUp()
            except self.PETSc.Error as e:
                raise LinearSolverError(f"petsc: preconditioner setup failed ({e})") from e
            self._built = a.data.copy()
            self._built_norm = float(np.linalg.norm(a.data))
            self.stats.analyses += 1
            self.petsc.setups += 1
        self.stats.seconds_analysis += time.perf_counter() - t0
        fac = Factorization("petsc", self._solver_for(a, reused=keep))
        self._last_fac = fac
        return fac

    def _on_pattern(self, vals: np.ndarray) -> sps.csr_matrix:
        p = self._pattern
        return sps.csr_matrix((vals, p.indices, p.indptr), shape=p.shape)

    def _solver_for(self, a: sps.csr_matrix, reused: bool):
        PETSc = self.PETSc
        ksp, mat = self._ksp, self._mat
        n = a.shape[0]
        r0, r1 = self._range(n)

        def solve(b: np.ndarray) -> np.ndarray:
            b = np.asarray(b, dtype=np.float64)
            if b.ndim == 2:
                return np.column_stack([solve(b[:, k]) for k in range(b.shape[1])])
            t0 = time.perf_counter()
            x_vec, b_vec = mat.createVecs()
            b_vec.setArray(b[r0:r1])
            ksp.solve(b_vec, x_vec)
            reason = ksp.getConvergedReason()
            its = ksp.getIterationNumber()
            hist = np.asarray(ksp.getConvergenceHistory(), dtype=float)
            self.krylov_iterations.append(int(its))
            self.petsc.reasons.append(_reason_name(PETSc, reason))
            self.petsc.last_history = hist.tolist()
            if self.comm.getSize() > 1:
                scatter, full = PETSc.Scatter.toAll(x_vec)
                scatter.scatter(x_vec, full, False, PETSc.Scatter.Mode.FORWARD)
                x = full.getArray().copy()
                scatter.destroy()
                full.destroy()
            else:
                x = x_vec.getArray().copy()
            x_vec.destroy()
            b_vec.destroy()
            self.stats.solves += 1
            self.stats.seconds_solve += time.perf_counter() - t0
            if reused and its > self.reuse_max_iterations:
                self._built = None  # the kept preconditioner degraded: set up afresh next time
            if reason < 0:
                self._built = None
                shown = ", ".join(f"{h:.3e}" for h in hist[:5])
                tail = ", ".join(f"{h:.3e}" for h in hist[-5:]) if hist.size > 5 else ""
                raise KrylovError(
                    f"petsc {self.ksp_type} did not converge: reason {_reason_name(PETSc, reason)} ({reason}) after "
                    f"{its} iterations (rtol {self.rtol:g}, atol {self.atol:g}, |b| {np.linalg.norm(b):.3e}); "
                    f"residual history [{shown}{' ... ' + tail if tail else ''}]")
            return x

        return solve


def _reason_name(PETSc, reason: int) -> str:
    names = {v: k for k, v in vars(PETSc.KSP.ConvergedReason).items() if isinstance(v, int) and not k.startswith("_")}
    return names.get(int(reason), str(reason))
