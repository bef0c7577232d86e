"""The linear solver of a model by the scene key ``solver.linear_solver`` (issue 17).

``"direct"`` (SuperLU) and ``"pardiso"`` give a :class:`~.linear.DirectSolver`; ``"iterative"``
an :class:`~.iterative.IterativeSolver` on the model's :func:`~.blocks.block_layout`;
``"petsc"`` the PETSc backend (:class:`~.petsc.PetscSolver`, imported only when asked for). Both
Krylov solvers get GMRES's keys (``gmres_restart``, ``gmres_tolerance``,
``gmres_max_iterations``) and an absolute tolerance of a tenth of Newton's (the RMS residual
tolerance in the 2-norm), so that Newton's iteration counts are unchanged.

``"auto"`` is the direct solver (pardiso where it installs, else SuperLU) while its LU fits and
the iterative solver above (:func:`auto_choice`): the iterative solver is 7-17x slower per Newton
step than pardiso where the LU fits (docs/iterative_solvers.md). "Fits" is :func:`run_bytes` (the
direct run's estimated peak: the model and the LU) <= ``solver.auto_memory_fraction`` x
:func:`physical_memory`; ``solver.auto_iterative_unknowns`` > 0 sets a fixed size instead. The
iterative solver's direct fallback (a failed Krylov solve) is tried where a direct run fits by the
same estimate. The model calls :func:`make_linear_solver` and knows nothing of the backends.
"""
from __future__ import annotations

import logging
import math
import os
from dataclasses import asdict, dataclass
from typing import Any

from .linear import DirectSolver, LinearSolverError, resolve_backend

log = logging.getLogger(__name__)

CHOICES = ("auto", "direct", "pardiso", "iterative", "petsc")

#: c of the direct solver's peak memory above the matrix, c n log2(n) bytes for n unknowns: the
#: least-squares fit of the first Newton Jacobians of the synthetic-network scene from 87k to
#: 836k unknowns factorized by DirectSolver (benchmarks/lu_memory.py,
#: docs/figures/iterative/lu_memory.json); pardiso's nested dissection and SuperLU's COLAMD
LU_BYTES_COEFFICIENT = {"pardiso": 182.5, "scipy": 318.8}
#: the rest of a direct run's peak per unknown (mesh, operators, assembly, a forward run and its
#: records), the largest measured at >= 3e5 unknowns, rounded up: Salt Cove initializations with
#: a forward run (the accuracy study's runs) 6.3-6.7 kB per unknown above lu_bytes at 338k to
#: 1.1M unknowns; the synthetic network's initializations alone 3.1 kB (docs/iterative_solvers.md)
MODEL_BYTES_PER_UNKNOWN = 7000.0


def physical_memory() -> int:
    """Bytes of memory of this machine (the cgroup's limit where it is lower): fixed per machine,
    so that ``"auto"`` chooses the same solver on every run of a scene."""
    total = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    try:
        with open("/sys/fs/cgroup/memory.max") as f:
            limit = f.read().strip()
        if limit.isdigit():
            total = min(total, int(limit))
    except OSError:
        pass
    return int(total)


def lu_bytes(n: int, backend: str) -> float:
    """Estimated peak memory of the LU of an ``n``-unknown model Jacobian (``backend``
    ``"pardiso"`` or ``"scipy"``): ``c n log2 n`` (:data:`LU_BYTES_COEFFICIENT`), the fill of a
    nested-dissection ordering of a 2D mesh."""
    return LU_BYTES_COEFFICIENT[backend] * n * math.log2(max(n, 2))


def run_bytes(n: int, backend: str) -> float:
    """Estimated peak memory of a direct run of ``n`` unknowns: the model's
    (:data:`MODEL_BYTES_PER_UNKNOWN`) and the LU's (:func:`lu_bytes`)."""
    return MODEL_BYTES_PER_UNKNOWN * n + lu_bytes(n, backend)


@dataclass(frozen=True)
class AutoChoice:
    """What ``"auto"`` chose and why (in summary.json's ``linear_solver.auto``)."""

    solver: str  # "direct" or "iterative"
    direct_backend: str  # the direct solver's backend: "pardiso" or "scipy"
    unknowns: int
    lu_bytes: float  # estimated LU peak (lu_bytes)
    run_bytes: float  # estimated direct run's peak (run_bytes)
    limit_bytes: float  # auto_memory_fraction x physical_memory
    fixed_unknowns: int  # solver.auto_iterative_unknowns (0: not set)
    max_direct_unknowns: int  # the largest system "auto" solves directly

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def max_direct_unknowns(backend: str, limit: float, fixed: int = 0) -> int:
    """The largest ``n`` with ``run_bytes(n) <= limit``, or ``fixed - 1`` when ``fixed`` > 0."""
    if fixed > 0:
        return fixed - 1
    lo, hi = 1, 2
    while run_bytes(hi, backend) <= limit and hi < 2**40:
        hi *= 2
    while hi - lo > 1:  # run_bytes is increasing in n
        mid = (lo + hi) // 2
        lo, hi = (mid, hi) if run_bytes(mid, backend) <= limit else (lo, mid)
    return lo


def auto_choice(n: int, *, memory_fraction: float = 0.75, fixed_unknowns: int = 0,
                memory: int | None = None) -> AutoChoice:
    """``"auto"``'s solver for ``n`` unknowns: with ``fixed_unknowns`` > 0 iterative from that
    many unknowns on; else iterative when the direct run is estimated (:func:`run_bytes`) not
    to fit in ``memory_fraction`` of ``memory`` (default :func:`physical_memory`); else direct."""
    backend = resolve_backend("auto")
    limit = memory_fraction * (physical_memory() if memory is None else memory)
    lu, run = lu_bytes(n, backend), run_bytes(n, backend)
    big = n >= fixed_unknowns if fixed_unknowns > 0 else run > limit
    return AutoChoice("iterative" if big else "direct", backend, int(n), lu, run, limit, int(fixed_unknowns),
                      max_direct_unknowns(backend, limit, fixed_unknowns))


def _direct(name: str) -> DirectSolver:
    # SuperLU equilibrates each Newton Jacobian: the row scaling of solve_step is fixed at the
    # start point while the contact rows change branch
    return DirectSolver({"direct": "scipy"}.get(name, name), equilibrate=True)


def make_linear_solver(name: str, model: Any) -> Any:
    """The solver for ``model`` (its ``scene.solver`` keys and its unknown count). With
    ``"auto"`` the solver carries its :class:`AutoChoice` as ``auto``."""
    if name not in CHOICES:
        raise LinearSolverError(f"solver.linear_solver: unknown choice {name!r}; choose from {CHOICES}")
    s = model.scene.solver
    n = int(model.unknowns.total)
    choice = None
    if name == "auto":
        choice = auto_choice(n, memory_fraction=float(s.auto_memory_fraction),
                             fixed_unknowns=int(s.auto_iterative_unknowns))
        if choice.solver == "iterative":
            log.info("solver.linear_solver 'auto': %d unknowns, a direct run estimated at %.1f GB (LU %.1f GB) "
                     "against %.1f GB (solver.auto_memory_fraction of the memory), solver.auto_iterative_unknowns "
                     "= %d: the iterative solver", n, choice.run_bytes / 1e9, choice.lu_bytes / 1e9,
                     choice.limit_bytes / 1e9, choice.fixed_unknowns)
        name = "iterative" if choice.solver == "iterative" else "auto"
    solver = _make(name, model, s, n)
    if choice is not None:
        solver.auto = choice
    return solver


def _make(name: str, model: Any, s: Any, n: int) -> Any:
    if name not in ("iterative", "petsc"):
        return _direct(name)
    from .blocks import block_layout

    atol = 0.1 * float(s.newton_tolerance) * n ** 0.5
    keys = {"restart": int(s.gmres_restart), "max_iterations": int(s.gmres_max_iterations), "atol": atol}
    if name == "petsc":
        try:
            from .petsc import PetscSolver
        except ImportError as e:  # the module's own imports (petsc4py is imported lazily)
            raise LinearSolverError(f"solver.linear_solver 'petsc': {e}") from e
        return PetscSolver(block_layout(model), rtol=float(s.gmres_tolerance), **keys)
    from .iterative import AmgOptions, IterativeSolver

    # the direct fallback of a failed Krylov solve: up to where the LU fits on this machine
    backend = resolve_backend("auto")
    fallback = max_direct_unknowns(backend, float(s.auto_memory_fraction) * physical_memory())
    amg = AmgOptions(strength=float(s.amg_strength), cycle=str(s.amg_cycle), wall_modes=bool(s.amg_wall_modes))
    return IterativeSolver(block_layout(model), tolerance=float(s.gmres_tolerance), amg_options=amg,
                           fallback_max_size=fallback, **keys)
