"""The linear solver of a model by the scene key ``solver.linear_solver`` (issue 17).

``"direct"`` (SuperLU), ``"pardiso"`` and ``"auto"`` give a :class:`~.linear.DirectSolver`;
``"iterative"`` an :class:`~.iterative.IterativeSolver` on the model's
:func:`~.blocks.block_layout`; ``"petsc"`` the PETSc backend (:class:`~.petsc.PetscSolver`,
imported only when asked for). Both Krylov solvers get GMRES's keys (``gmres_restart``,
``gmres_tolerance``, ``gmres_max_iterations``) and an absolute tolerance of a tenth of Newton's
(the RMS residual tolerance in the 2-norm), so that Newton's iteration counts are unchanged.

``"auto"`` stays direct at every size: ``"iterative"`` is 7-17x slower per Newton step than
pardiso where the LU fits (docs/iterative_solvers.md). Switching to it above the size where the
LU stops fitting (about 4e5 unknowns on 24 GB), as issue 17 asks, is not done yet.
The model calls :func:`make_linear_solver` and knows nothing of the backends.
"""
from __future__ import annotations

from typing import Any

from .linear import DirectSolver, LinearSolverError

CHOICES = ("auto", "direct", "pardiso", "iterative", "petsc")


def _direct(name: str) -> DirectSolver:
    # SuperLU equilibrates each Newton Jacobian: the row scaling of solve_step is fixed at the
    # start point while the contact rows change branch
    return DirectSolver({"direct": "scipy"}.get(name, name), equilibrate=True)


def make_linear_solver(name: str, model: Any) -> Any:
    """The solver for ``model`` (its ``scene.solver`` keys and its unknown count)."""
    if name not in CHOICES:
        raise LinearSolverError(f"solver.linear_solver: unknown choice {name!r}; choose from {CHOICES}")
    if name not in ("iterative", "petsc"):
        return _direct(name)
    from .blocks import block_layout

    s = model.scene.solver
    n = int(model.unknowns.total)
    atol = 0.1 * float(s.newton_tolerance) * n ** 0.5
    keys = {"restart": int(s.gmres_restart), "max_iterations": int(s.gmres_max_iterations), "atol": atol}
    if name == "petsc":
        try:
            from .petsc import PetscSolver
        except ImportError as e:  # the module's own imports (petsc4py is imported lazily)
            raise LinearSolverError(f"solver.linear_solver 'petsc': {e}") from e
        return PetscSolver(block_layout(model), rtol=float(s.gmres_tolerance), **keys)
    from .iterative import AmgOptions, IterativeSolver

    amg = AmgOptions(strength=float(s.amg_strength), cycle=str(s.amg_cycle), wall_modes=bool(s.amg_wall_modes))
    return IterativeSolver(block_layout(model), tolerance=float(s.gmres_tolerance), amg_options=amg, **keys)
