"""The PETSc backend (issue 17 item 2, ``solvers/petsc.py``): same X0 and Newton iterations as
the direct solver, non-convergence reported with the KSP reason, and a clear error naming the
install route where petsc4py is missing (docs/iterative_solvers_petsc.md).

The tests that need PETSc are skipped only when petsc4py is not importable (the default venv has
no petsc4py: pip has only source builds of it); ``.ci/run`` runs them in a venv that sees
Debian's python3-petsc4py.
"""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest
import scipy.sparse as sps

import refstate_dfm
from refstate_dfm.solvers.linear import LinearSolverError

ROOT = Path(__file__).resolve().parents[1]
SCENES = ROOT / "examples" / "scenes"


def test_missing_petsc4py_names_the_install_route(monkeypatch):
    """Without petsc4py (import blocked), constructing the solver raises LinearSolverError that
    names the apt package and the venv route; petsc_available() is False."""
    from refstate_dfm.solvers import petsc

    for name in [m for m in sys.modules if m == "petsc4py" or m.startswith("petsc4py.")]:
        monkeypatch.delitem(sys.modules, name)
    monkeypatch.setitem(sys.modules, "petsc4py", None)  # `import petsc4py` raises ImportError
    assert not petsc.petsc_available()
    with pytest.raises(LinearSolverError) as err:
        petsc.PetscSolver(None)
    msg = str(err.value)
    assert "apt-get install -y python3-petsc4py" in msg
    assert "--system-site-packages" in msg and "numpy<2" in msg
    assert "docs/iterative_solvers_petsc.md" in msg
    # the scene key goes through solvers/factory.py: building the model says the same
    scene = refstate_dfm.load_scene(SCENES / "single_fracture.toml", {"solver.linear_solver": "petsc"})
    with pytest.raises(LinearSolverError, match="apt-get install -y python3-petsc4py"):
        refstate_dfm.build(scene)


# ---------------------------------------------------------------------------------------------
# with petsc4py
# ---------------------------------------------------------------------------------------------
def _petsc():
    return pytest.importorskip("petsc4py", reason="petsc4py not importable: the PETSc backend is optional "
                               "(apt-get install -y python3-petsc4py, docs/iterative_solvers_petsc.md)")


def _initialize(scene: Path, overrides: dict | None, petsc: bool):
    """Build and initialize ``scene``; with ``petsc`` through the scene key (solvers/factory.py)."""
    from refstate_dfm.solvers.petsc import PetscSolver

    over = {**(overrides or {}), **({"solver.linear_solver": "petsc"} if petsc else {})}
    model = refstate_dfm.build(refstate_dfm.load_scene(scene, over))
    assert isinstance(model.solver, PetscSolver) == petsc
    return model, model.initialize()


@pytest.mark.parametrize("scene, overrides", [
    ("single_fracture.toml", None),
    ("x_intersection.toml", None),
    ("salt_cove.toml", {"mesh.h_fracture": 4.0, "mesh.h_far": 60.0}),
], ids=["single_fracture", "x_intersection", "salt_cove_coarse"])
def test_same_x0_and_newton_iterations_as_direct(scene, overrides):
    """X0 with PETSc (FGMRES, rtol 1e-8, fieldsplit) equals the direct solver's to the Newton
    tolerance's effect, with the same Newton iterations per initializer step.

    Both stop at a scaled residual below ``tol`` = 1e-10 (rms); in the scaled unknowns y = D x
    (Newton's) the two roots then differ by ~cond(R J D^-1) tol: bound 1e-8 (measured 1.4e-10 on
    the coarse Salt Cove, in lambda; 1.6e-11 on the x intersection). The rigid-mode multipliers
    take up the projection of the whole momentum residual on the rigid modes, a sum over all
    rows: bound n tol (measured 5.3e-7 with n = 15546)."""
    _petsc()
    md, od = _initialize(SCENES / scene, overrides, petsc=False)
    mp, op = _initialize(SCENES / scene, overrides, petsc=True)
    assert od.converged and op.converged
    assert [h.newton_iterations for h in op.history] == [h.newton_iterations for h in od.history]
    assert mp.solver.stats.solves == len(mp.solver.krylov_iterations) > 0
    assert max(mp.solver.krylov_iterations) <= 50
    d, un = md.increment_scale(), md.unknowns
    tol = md.newton_options().residual_tol
    xd = un.join({k: od.reference.values[k] for k in un.names})
    xp = un.join({k: op.reference.values[k] for k in un.names})
    diff = np.abs(d * (xd - xp))
    for name in un.names:
        bound = un.total * tol if name == "rigid" else 1e-8
        assert diff[un.slice(name)].max() <= bound, (name, diff[un.slice(name)].max())


def _jacobian():
    """The scaled Jacobian and residual of the single fracture's first Newton step."""
    from refstate_dfm.solvers.blocks import block_layout
    from refstate_dfm.solvers.linear import DirectSolver

    model = refstate_dfm.build(refstate_dfm.load_scene(SCENES / "single_fracture.toml"))
    seen = []

    class Recorder(DirectSolver):
        def factorize(self, a):
            seen.append(sps.csr_matrix(a, copy=True))
            fac = super().factorize(a)

            def solve(b):
                seen.append(np.array(b, copy=True))
                return fac(b)
            return type(fac)(fac.backend, solve)

    model.solver = Recorder("scipy")
    model.initialize()
    return block_layout(model), seen[0], seen[1]


def test_non_convergence_reports_reason_and_history():
    """A preconditioner too weak for the contact saddle point within 3 iterations: the
    LinearSolverError names the KSP reason and the residual history (never a silent step)."""
    _petsc()
    from refstate_dfm.solvers.petsc import PetscSolver

    layout, a, b = _jacobian()
    solver = PetscSolver(layout, max_iterations=3, options={"pc_type": "jacobi"})
    with pytest.raises(LinearSolverError, match=r"DIVERGED_MAX_IT .*after 3 iterations.*residual history \["):
        solver.factorize(a)(b)


def test_solution_reuse_and_options():
    """The solve meets rtol on the true residual; the same matrix again reuses everything; a
    matrix changed by 1e-3 (relative) keeps the preconditioner (reuse_tol 0.05) and still
    converges; options reach PETSc under the solver's prefix."""
    _petsc()
    from refstate_dfm.solvers.petsc import PetscSolver

    layout, a, b = _jacobian()
    solver = PetscSolver(layout, rtol=1e-10, options={"pc_factor_mat_solver_type": "superlu"})
    x = solver.factorize(a)(b)
    assert np.linalg.norm(a @ x - b) <= 1e-10 * np.linalg.norm(b)
    assert solver._ksp.getPC().getFactorSolverType() == "superlu"
    solver.factorize(a.copy())
    assert solver.stats.reused == 1 and solver.petsc.setups == 1
    a2 = a.copy()
    a2.data *= 1.0 + 1e-3 * np.cos(np.arange(a2.nnz))
    x2 = solver.factorize(a2)(b)
    assert solver.petsc.setups == 1 and solver.petsc.setups_reused == 1
    assert np.linalg.norm(a2 @ x2 - b) <= 1e-10 * np.linalg.norm(b)
    solver.release()
    x3 = solver.factorize(a)(b)  # usable after release
    np.testing.assert_allclose(x3, x, rtol=0, atol=1e-8 * np.abs(x).max())
