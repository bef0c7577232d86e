"""The block-preconditioned GMRES solver (issue 17, ``solvers/iterative.py``): the same X0 and
Newton iterations as the direct solver, the preconditioner in every contact state, the direct
fallback and its warning, the hard-case registry with the iterative solver."""
from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import pytest
import scipy.sparse as sps
import scipy.sparse.linalg as spla

import refstate_dfm as rd
from refstate_dfm.scene import SceneError, load_scene
from refstate_dfm.solvers.blocks import block_layout
from refstate_dfm.solvers.factory import make_linear_solver
from refstate_dfm.solvers.iterative import (
    IterativeFallbackWarning,
    IterativeSolver,
    gmres_right,
)
from refstate_dfm.solvers.linear import DirectSolver, KrylovError, LinearSolverError

SCENES = Path(__file__).resolve().parents[1] / "examples" / "scenes"


def _init(name: str, solver: str, **over):
    scene = load_scene(SCENES / f"{name}.toml").replace(**{"solver.linear_solver": solver, **over})
    model = rd.build(scene)
    return model, model.initialize()


@pytest.mark.parametrize("name", ["single_fracture", "x_intersection"])
def test_same_x0_and_newton_iterations_as_direct(name):
    md, direct = _init(name, "direct")
    mi, it = _init(name, "iterative")
    assert isinstance(mi.solver, IterativeSolver)
    assert direct.converged and it.converged
    assert [h.newton_iterations for h in it.history] == [h.newton_iterations for h in direct.history]
    # the linear residuals are below a tenth of Newton's tolerance: X0 agrees to that effect
    # (Newton's tolerance 1e-10 on nondimensional unknowns of size ~1: relative 1e-7 is generous
    # for the fields of size one and more; the rigid-mode multipliers are round-off, ~1e-12)
    d = md.increment_scale()
    xd = d * md.unknowns.join(direct.reference.values)
    xi = d * mi.unknowns.join(it.reference.values)
    assert np.abs(xi - xd).max() <= 1e-6 * max(np.abs(xd).max(), 1.0)
    k = mi.solver.krylov
    assert k.failures == 0 and k.fallbacks == 0 and len(k.iterations) == it.linear.solves


def _jacobian(name: str = "single_fracture"):
    """Newton's first scaled Jacobian and residual of the scene's initialization, and the model."""
    model = rd.build(load_scene(SCENES / f"{name}.toml"))
    seen = []
    real = model.solver.factorize

    def spy(a):
        fac = real(a)

        def call(r):
            seen.append((sps.csr_matrix(a).copy(), np.array(r)))
            return fac(r)

        return call

    model.solver.factorize = spy
    model.initialize()
    return model, seen[0]


def _with_state(model, a: sps.csr_matrix, state: str) -> sps.csr_matrix:
    """``a`` with every contact row pair set to the linearization of one contact state: open
    (lambda = 0), stick (the jump fixed: the stick rows of the start, lambda absent), slip (the
    normal row on the jump, the tangential row lambda_t + mu lambda_n)."""
    lay = block_layout(model)
    cn, ct = lay.rows_of("contact_normal"), lay.rows_of("contact_tangential")
    lam = lay.cols_of("lambda").reshape(-1, 2)
    a = a.tolil(copy=True)
    for k, (rn, rt) in enumerate(zip(cn, ct)):
        if state == "open":
            a.rows[rn], a.data[rn] = [int(lam[k, 0]), int(lam[k, 1])], [0.0, 1.0]
            a.rows[rt], a.data[rt] = [int(lam[k, 0]), int(lam[k, 1])], [1.0, 0.0]
        else:
            for r in (rn, rt) if state == "stick" else (rn,):  # drop the lambda entries
                keep = [(c, v) for c, v in zip(a.rows[r], a.data[r]) if c not in (lam[k, 0], lam[k, 1])]
                a.rows[r], a.data[r] = [c for c, _ in keep], [v for _, v in keep]
            if state == "slip":
                a.rows[rt], a.data[rt] = sorted([int(lam[k, 0]), int(lam[k, 1])]), [1.0, 0.6]
    return a.tocsr()


@pytest.mark.parametrize("state", ["open", "stick", "slip"])
def test_preconditioner_in_every_contact_state(state):
    model, (a, r) = _jacobian()
    m = _with_state(model, a, state)
    x_ref = spla.spsolve(m.tocsc(), r)
    solver = IterativeSolver(block_layout(model), tolerance=1e-10, max_iterations=600, restart=100, fallback=False)
    x = solver.factorize(m)(r)
    assert np.linalg.norm(m @ x - r) <= 1e-10 * np.linalg.norm(r) * 1.0001
    assert np.abs(x - x_ref).max() <= 1e-6 * np.abs(x_ref).max()  # cond(m) ~ 1e4 times the residual
    assert solver.krylov.fallbacks == 0


@pytest.mark.parametrize("state", ["open", "stick", "slip"])
def test_mechanics_stage_is_exact_with_an_exact_elastic_solve(state):
    """The contact-mechanics stage is T K~^-1 Q (local transformations, lambda and the constrained
    jumps eliminated exactly): with its V-cycle replaced by an LU of the same matrix it inverts
    the mechanics block (u, u_m, lambda, rigid) to round-off, in every contact state."""
    from refstate_dfm.solvers.iterative import BlockPreconditioner

    model, (a, _) = _jacobian()
    m = _with_state(model, a, state)
    pc = BlockPreconditioner(block_layout(model), m)
    st = pc.mechanics
    expect = {"open": 0, "stick": 2, "slip": 1}[state]  # constrained jump components per cell
    assert np.all(st.states == expect)
    lu = spla.splu(st.amg.built_for.tocsc())
    st.amg = lu.solve
    if st.nr:
        st.z_r = np.column_stack([lu.solve(np.asarray(st.a_ur[:, i].todense()).ravel()) for i in range(st.nr)])
        st.k_r = np.asarray(st.a_ru @ st.z_r)
    am = m[st.rows][:, st.cols]
    rhs = np.random.default_rng(5).standard_normal(am.shape[0])
    x = st(rhs)
    assert np.linalg.norm(am @ x - rhs) <= 1e-9 * np.linalg.norm(rhs)


class _Captured(Exception):
    """Stops an initialization once its first Newton system is captured."""


def _first_salt_cove_system(**over):
    from refstate_dfm.cli import demo_scene

    scene, _ = demo_scene({"mesh.h_fracture": 6, "mesh.h_far": 120, **over})
    model = rd.build(scene)
    seen = []

    def spy(a):
        def call(r):
            seen.append((sps.csr_matrix(a).copy(), np.array(r)))
            raise _Captured

        return call

    model.solver.factorize = spy
    with pytest.raises(_Captured):
        model.initialize()
    return model, seen[0]


#: GMRES iterations to 1e-8 on the first Newton system of Salt Cove at 6 m / 120 m: measured 23
#: (stick and slip cells; 26 before the wall modes; docs/iterative_solvers.md); the preconditioner
#: before the contact transformation did not converge in 400. The bound leaves room for
#: platform differences in the AMG aggregation, not for a return of that failure.
SALT_COVE_ITERATIONS = 40
#: per Newton step of a whole initialization at gmres_tolerance 1e-10: measured at most 37
SALT_COVE_NEWTON_ITERATIONS = 60


def test_gmres_converges_on_salt_cove_within_a_bound():
    model, (a, r) = _first_salt_cove_system()
    solver = IterativeSolver(block_layout(model), fallback=False)  # the scene defaults: restart 40, 1e-8
    x = solver.factorize(a)(r)
    assert np.linalg.norm(a @ x - r) <= 1e-8 * np.linalg.norm(r) * 1.0001
    assert solver.krylov.iterations[-1] <= SALT_COVE_ITERATIONS, solver.krylov.iterations
    states = np.bincount(solver._pc.mechanics.states, minlength=3)
    assert states[1] > 0 and states[2] > 0  # slip and stick cells both present (the stage's two branches)


def test_schwarz_inverses_are_pyamgs_and_handle_singular_blocks():
    """The batched subdomain inverses equal pyamg's own (one gelss pseudo-inverse per subdomain)
    on the Salt Cove mechanics block, and a singular subdomain gets the pseudo-inverse."""
    from pyamg.relaxation.relaxation import schwarz_parameters

    from refstate_dfm.solvers.iterative import _schwarz_inverses, _schwarz_patches

    model, (a, _) = _first_salt_cove_system()
    solver = IterativeSolver(block_layout(model))
    solver.factorize(a)
    m = solver._pc.mechanics.amg.built_for
    nodes = np.arange(m.shape[0] // 2)[:: 7]
    sub, ptr = _schwarz_patches(m, nodes)
    inv, iptr = _schwarz_inverses(m, sub, ptr)
    ref = schwarz_parameters(m.copy(), sub, ptr)  # pyamg's loop
    assert np.array_equal(iptr, ref[3])
    assert np.abs(inv - ref[2]).max() <= 1e-8 * np.abs(ref[2]).max()
    sing = sps.csr_matrix(np.array([[1.0, 1.0, 0, 0], [1.0, 1.0, 0, 0], [0, 0, 2.0, 0], [0, 0, 0, 4.0]]))
    sub1, ptr1 = np.arange(4, dtype=np.int32), np.array([0, 4], dtype=np.int32)
    inv1, _ = _schwarz_inverses(sing, sub1, ptr1)
    assert np.allclose(inv1.reshape(4, 4), np.linalg.pinv(sing.toarray()))


def test_old_preconditioner_is_freed_and_flow_hierarchy_reused(monkeypatch):
    """A new matrix frees the old preconditioner before the new one is built (3 live
    preconditioners were measured at 1.7 GB instead of 0.9 GB at 35k cells); the flow hierarchy
    is reused for a nearby matrix of the same pattern, the mechanics one is rebuilt (not offered
    for reuse: BlockPreconditioner._setup_mechanics), and a hierarchy that is not reused is
    dropped from the dict it came from."""
    import weakref

    from refstate_dfm.solvers import iterative
    from refstate_dfm.solvers.iterative import BlockPreconditioner

    model, (a, r) = _first_salt_cove_system()
    solver = IterativeSolver(block_layout(model))
    solver.factorize(a)(r)
    old = weakref.ref(solver._pc)
    flow = solver._pc.amg["flow"]
    mech = solver._pc.mechanics.amg
    alive = []

    def build(*args, **kw):  # the old preconditioner is gone when the new one is built
        alive.append(old() is not None)
        return BlockPreconditioner(*args, **kw)

    monkeypatch.setattr(iterative, "BlockPreconditioner", build)
    solver.factorize(a * 1.01)(r)  # 1 % off
    monkeypatch.undo()
    assert alive == [False]
    assert solver._pc.amg["flow"] is flow and solver._pc.mechanics.amg is not mech
    assert "mechanics" not in solver._pc.amg
    reuse = dict(solver._pc.amg)
    BlockPreconditioner(block_layout(model), a * 2.0, reuse)  # 100 % off: rebuilt, and dropped from reuse
    assert "flow" not in reuse


def test_fallback_warns_and_is_correct_and_can_be_disabled():
    model, (a, r) = _jacobian()
    lay = block_layout(model)
    x_ref = DirectSolver("scipy", equilibrate=True).factorize(a)(r)
    solver = IterativeSolver(lay, tolerance=1e-12, max_iterations=2, restart=2)
    with pytest.warns(IterativeFallbackWarning, match="residual history"):
        x = solver.factorize(a)(r)
    np.testing.assert_allclose(x, x_ref, rtol=0, atol=1e-9 * np.abs(x_ref).max())
    assert solver.krylov.fallbacks == 1 and solver.krylov.failures == 1
    strict = IterativeSolver(lay, tolerance=1e-12, max_iterations=2, restart=2, fallback=False)
    with pytest.raises(LinearSolverError, match="residual history"):
        strict.factorize(a)(r)
    small = IterativeSolver(lay, tolerance=1e-12, max_iterations=2, restart=2, fallback_max_size=10)
    with pytest.raises(LinearSolverError, match="fallback_max_size"):
        small.factorize(a)(r)


def test_newton_fails_loudly_without_fallback():
    """A Newton run whose GMRES cannot converge raises (no silent wrong step)."""
    scene = load_scene(SCENES / "single_fracture.toml").replace(
        **{"solver.linear_solver": "iterative", "solver.gmres_max_iterations": 1, "solver.gmres_restart": 1})
    model = rd.build(scene)
    model.solver.fallback = False
    init = model.initialize()
    assert not init.converged
    assert "GMRES did not converge" in init.stop_reason and "residual history" in init.stop_reason
    assert "newton_failed (linear_solver)" in init.stop_reason  # Newton's reason: not "singular"
    assert model.solver.krylov.failures >= 1 and model.solver.krylov.fallbacks == 0
    assert isinstance(init.failure.__cause__, KrylovError)


def test_gmres_right_matches_a_direct_solve():
    rng = np.random.default_rng(3)
    n = 200
    a = sps.random(n, n, density=0.02, random_state=rng) + sps.diags(np.linspace(1, 10, n))
    a = a.tocsr()
    b = rng.standard_normal(n)
    d = 1.0 / a.diagonal()
    res = gmres_right(a.dot, lambda v: d * v, b, rtol=1e-12, restart=15, max_iterations=500)
    assert res.converged
    assert np.linalg.norm(a @ res.x - b) <= 1e-12 * np.linalg.norm(b)
    assert abs(res.history[-1] - np.linalg.norm(a @ res.x - b)) <= 1e-9 * np.linalg.norm(b)


def test_scene_keys_and_factory():
    scene = load_scene(SCENES / "single_fracture.toml")
    assert scene.solver.gmres_restart == 40 and scene.solver.gmres_tolerance == 1e-12
    with pytest.raises(SceneError):
        scene.replace(**{"solver.linear_solver": "cg"})
    with pytest.raises(SceneError):
        scene.replace(**{"solver.gmres_restart": 0})
    model = rd.build(scene)
    assert isinstance(model.solver, DirectSolver)  # "auto": direct while the LU fits (solvers/factory.py)
    assert model.solver.auto.solver == "direct" and model.solver.auto.unknowns == model.unknowns.total
    it = make_linear_solver("iterative", model)
    assert isinstance(it, IterativeSolver) and it.restart == 40
    assert it.atol == pytest.approx(0.1 * scene.solver.newton_tolerance * model.unknowns.total ** 0.5)
    other = model.with_scene(scene.replace(**{"solver.linear_solver": "iterative", "solver.gmres_restart": 7}))
    assert isinstance(other.solver, IterativeSolver) and other.solver.restart == 7


def test_auto_switches_to_iterative_where_the_lu_does_not_fit(monkeypatch):
    """``"auto"``: direct while the direct run's estimate (model and LU) <= auto_memory_fraction x
    memory, iterative above, or iterative from ``auto_iterative_unknowns`` on; the iterative
    fallback's bound is where the direct run fits."""
    from refstate_dfm.io.summary import _linear_solver
    from refstate_dfm.solvers import factory

    for backend in ("pardiso", "scipy"):
        n = np.array([10**3, 10**4, 10**5, 10**6, 10**7])
        b = np.array([factory.lu_bytes(int(k), backend) for k in n])
        assert np.all(b > 0) and np.all(np.diff(b / n) > 0)  # superlinear: c n log2 n
        assert factory.run_bytes(10**6, backend) == pytest.approx(
            factory.lu_bytes(10**6, backend) + factory.MODEL_BYTES_PER_UNKNOWN * 10**6)
        limit = 4e9
        m = factory.max_direct_unknowns(backend, limit)
        assert factory.run_bytes(m, backend) <= limit < factory.run_bytes(m + 1, backend)
        assert factory.max_direct_unknowns(backend, limit, fixed=1000) == 999
    c = factory.auto_choice(10**6, memory_fraction=0.5, memory=10**15)
    assert c.solver == "direct" and c.limit_bytes == 0.5e15
    c = factory.auto_choice(10**6, memory_fraction=0.5, memory=10**9)
    assert c.solver == "iterative" and c.run_bytes > c.limit_bytes and c.max_direct_unknowns < 10**6
    assert factory.auto_choice(5000, fixed_unknowns=5000).solver == "iterative"
    assert factory.auto_choice(4999, fixed_unknowns=5000, memory=1).solver == "direct"  # whatever the memory
    assert 0 < factory.physical_memory() < 2**50

    scene = load_scene(SCENES / "single_fracture.toml")
    for bad in ({"solver.auto_memory_fraction": 0}, {"solver.auto_memory_fraction": 1.5},
                {"solver.auto_iterative_unknowns": -1}, {"solver.auto_iterative_unknowns": 2.5}):
        with pytest.raises(SceneError, match=next(iter(bad)).split(".")[1]):
            scene.replace(**bad)
    direct = rd.build(scene)
    n = direct.unknowns.total
    # a fixed size at the model's unknowns: iterative, the same X0 and Newton path as the direct
    fixed = rd.build(scene.replace(**{"solver.auto_iterative_unknowns": n}))
    assert isinstance(fixed.solver, IterativeSolver) and fixed.solver.auto.solver == "iterative"
    assert isinstance(rd.build(scene.replace(**{"solver.auto_iterative_unknowns": n + 1})).solver, DirectSolver)
    i0, i1 = direct.initialize(), fixed.initialize()
    assert [h.newton_iterations for h in i1.history] == [h.newton_iterations for h in i0.history]
    assert _linear_solver(fixed, i1)["auto"]["solver"] == "iterative"
    # the machine's memory: a direct run estimated above 0.75 of it takes the iterative solver
    est = factory.run_bytes(n, factory.resolve_backend("auto"))
    monkeypatch.setattr(factory, "physical_memory", lambda: int(est))  # the limit: 0.75 x the estimate
    small = rd.build(scene)
    assert isinstance(small.solver, IterativeSolver) and small.solver.auto.run_bytes > small.solver.auto.limit_bytes
    assert small.solver.fallback_max_size == small.solver.auto.max_direct_unknowns < n
    monkeypatch.undo()
    # with_scene rebuilds the solver when the auto keys change
    assert isinstance(direct.with_scene(scene.replace(**{"solver.auto_iterative_unknowns": 1})).solver,
                      IterativeSolver)


def test_summary_reports_krylov_iterations():
    from refstate_dfm.io.summary import _linear_solver

    model, init = _init("single_fracture", "iterative")
    out = _linear_solver(model, init)
    assert out["backend"] == "iterative"
    assert out["krylov"]["iterations_max"] >= out["krylov"]["iterations_mean"] > 0


HARD_SUBSET = ("zero_friction", "floating_block")


@pytest.mark.parametrize("name", HARD_SUBSET)
def test_hard_cases_with_the_iterative_solver(name):
    from refstate_dfm.studies.hard_cases import run_hard_case

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        r = run_hard_case(name, **{"solver.linear_solver": "iterative"})
    assert r.as_expected, (r.outcome, r.message[:300], r.notes)
    fell = [w for w in caught if issubclass(w.category, IterativeFallbackWarning)]
    assert not fell, [str(w.message)[:200] for w in fell]


@pytest.mark.slow
def test_salt_cove_same_x0_and_newton_iterations_as_direct():
    """Salt Cove (6 m / 120 m, friction 0.6: stick and slip cells) initialized with the iterative
    and the direct solver: the same Newton iterations, X0 to the linear tolerance, no fallback,
    GMRES within the bound at every step, at the scene default gmres_tolerance 1e-12 (at 1e-8
    the first step took 5 Newton iterations instead of 4 with the preconditioner of 2026-12-17;
    at 1e-10 with the wall modes 7 instead of 5 at 2 m / 60 m: docs/iterative_solvers.md)."""
    from refstate_dfm.cli import demo_scene

    runs = {}
    for solver in ("direct", "iterative"):
        scene, _ = demo_scene({"mesh.h_fracture": 6, "mesh.h_far": 120, "solver.linear_solver": solver})
        model = rd.build(scene)
        runs[solver] = (model, model.initialize())
    (md, direct), (mi, it) = runs["direct"], runs["iterative"]
    assert direct.converged and it.converged
    assert [h.newton_iterations for h in it.history] == [h.newton_iterations for h in direct.history]
    d = md.increment_scale()
    xd, xi = d * md.unknowns.join(direct.reference.values), d * mi.unknowns.join(it.reference.values)
    assert np.abs(xi - xd).max() <= 1e-6 * max(np.abs(xd).max(), 1.0)
    k = mi.solver.krylov
    assert k.failures == 0 and k.fallbacks == 0
    assert max(k.iterations) <= SALT_COVE_NEWTON_ITERATIONS, k.iterations


@pytest.mark.slow
def test_hard_case_registry_with_the_iterative_solver():
    """Every registered case has its expected outcome with the iterative solver (fallbacks allowed
    and named: the test prints them)."""
    from refstate_dfm.studies.hard_cases import CASES, run_hard_case

    bad = []
    for name in CASES:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            r = run_hard_case(name, **{"solver.linear_solver": "iterative"})
        n_fb = sum(issubclass(w.category, IterativeFallbackWarning) for w in caught)
        print(f"{name}: as_expected={r.as_expected} fallbacks={n_fb}")
        if not r.as_expected:
            bad.append(name)
    assert not bad, bad


def test_wall_translation_modes_formula():
    """Cells touched by a wall's rows move by -+jump/2 (side 1, side 2), the mode extends by
    ``hops`` graph steps with the value its valued neighbours agree on, and a cell reached by
    disagreeing walls (a tip, an intersection) keeps 0 and stops the extension."""
    from refstate_dfm.solvers.iterative import wall_translation_modes

    # two fracture cells; cells 0..7 on a chain 6-0-1-2-3-7 (4 and 5 off it)
    s1 = sps.csr_matrix(np.array([[1, 0, 0, 0, 1, 0, 0, 0], [0, 0, 0, 0, 0, 1, 0, 0]], dtype=float))
    s2 = sps.csr_matrix(np.array([[0, 1, 0, 0, 0, 0, 0, 0], [0, 0, 0, 0, 0, 1, 0, 0]], dtype=float))
    chain = [(6, 0), (0, 1), (1, 2), (2, 3), (3, 7)]
    g = sps.lil_matrix((8, 8))
    for i, j in chain:
        g[i, j] = g[j, i] = 1.0
    g = sps.csr_matrix(g + sps.identity(8))
    jump = np.array([[2.0, 0.0], [0.0, 4.0]])
    val = wall_translation_modes(s1, s2, g, jump, hops=1)
    assert np.allclose(val[0], [-1.0, 0.0]) and np.allclose(val[4], [-1.0, 0.0])  # side 1 of cell 0
    assert np.allclose(val[1], [1.0, 0.0])  # side 2
    assert np.allclose(val[5], 0.0)  # both sides of fracture cell 1: a tip, 0
    assert np.allclose(val[6], [-1.0, 0.0]) and np.allclose(val[2], [1.0, 0.0])  # one step out
    assert np.allclose(val[3], 0.0) and np.allclose(val[7], 0.0)  # beyond hops
    assert np.allclose(wall_translation_modes(s1, s2, g, jump, hops=2)[3], [1.0, 0.0])
    # a fracture cell that takes no part (zero jump) contributes nothing
    none = wall_translation_modes(s1, s2, g, np.zeros((2, 2)), hops=3)
    assert np.allclose(none, 0.0)
    # walls that disagree on a cell: 0 there, and the extension does not pass through it
    # (cell 1: side 2 of fracture cell 0, side 1 of fracture cell 1, the same jump)
    s1b = sps.csr_matrix(np.array([[1, 0, 0, 0, 0, 0, 0, 0], [0, 1, 0, 0, 0, 0, 0, 0]], dtype=float))
    s2b = sps.csr_matrix(np.array([[0, 1, 0, 0, 0, 0, 0, 0], [0, 0, 0, 0, 1, 0, 0, 0]], dtype=float))
    v = wall_translation_modes(s1b, s2b, g, np.array([[2.0, 0.0], [2.0, 0.0]]), hops=3)
    assert np.allclose(v[1], 0.0) and np.allclose(v[2:4], 0.0)  # 2, 3 are reached only through 1
    assert np.allclose(v[0], [-1.0, 0.0]) and np.allclose(v[6], [-1.0, 0.0]) and np.allclose(v[4], [1.0, 0.0])
    # contributions within 60 degrees are averaged
    s1c = sps.csr_matrix(np.array([[1, 0, 0, 0, 0, 0, 0, 0], [1, 0, 0, 0, 0, 0, 0, 0]], dtype=float))
    s2c = sps.csr_matrix(np.array([[0, 1, 0, 0, 0, 0, 0, 0], [0, 1, 0, 0, 0, 0, 0, 0]], dtype=float))
    t = np.deg2rad(40.0)
    v = wall_translation_modes(s1c, s2c, g, np.array([[2.0, 0.0], [2 * np.cos(t), 2 * np.sin(t)]]), hops=0)
    assert np.allclose(v[1], [(1 + np.cos(t)) / 2, np.sin(t) / 2])


@pytest.mark.parametrize("state", ["open", "slip", "stick"])
def test_wall_modes_in_the_near_null_space(state):
    """The mechanics hierarchy's near-null space: the three rigid-body modes, plus the tangential
    wall translation for slip cells and the tangential and normal ones for open cells. The walls'
    values match the cells': with them flipped or zeroed the mode costs more energy (|S c| / |c|
    on the test basin: 0.22 against 0.33-0.57 zeroed, 0.47-1.04 flipped)."""
    from refstate_dfm.solvers.iterative import AmgOptions, BlockPreconditioner

    model, (a, _) = _jacobian()
    m = _with_state(model, a, state)
    pc = BlockPreconditioner(block_layout(model), m)
    st = pc.mechanics
    b = st.amg.ml.levels[0].B
    assert b.shape[1] == {"open": 5, "slip": 4, "stick": 3}[state]
    without = BlockPreconditioner(block_layout(model), m, amg_options=AmgOptions(wall_modes=False))
    assert without.mechanics.amg.ml.levels[0].B.shape[1] == 3
    s, nu = st.amg.built_for, pc.u_rows.size

    def energy(v):
        return np.linalg.norm(s @ v) / np.linalg.norm(v)

    for k in range(3, b.shape[1]):
        c = b[:, k]
        assert np.abs(c[:nu]).max() > 0 and np.abs(c[nu:]).max() > 0
        zeroed, flipped = c.copy(), c.copy()
        zeroed[nu:] = 0.0
        flipped[nu:] *= -1.0
        assert energy(c) <= 0.75 * energy(zeroed)
        assert energy(c) <= 0.6 * energy(flipped)


def test_amg_scene_keys():
    from refstate_dfm.solvers.iterative import AmgOptions

    scene = load_scene(SCENES / "single_fracture.toml")
    s = scene.solver
    assert (s.amg_strength, s.amg_cycle, s.amg_wall_modes) == (0.08, "W", True)
    for key, bad in (("solver.amg_cycle", "F"), ("solver.amg_strength", 1.0), ("solver.amg_strength", -0.1),
                     ("solver.amg_wall_modes", "yes")):
        with pytest.raises(SceneError, match=key.split(".")[1]):
            scene.replace(**{key: bad})
    model = rd.build(scene.replace(**{"solver.amg_cycle": "V", "solver.amg_strength": 0.0,
                                      "solver.amg_wall_modes": False}))
    it = make_linear_solver("iterative", model)
    assert it.amg_options == AmgOptions(strength=0.0, cycle="V", wall_modes=False)
    with pytest.raises(ValueError, match="amg_cycle"):
        AmgOptions(cycle="F")


def test_krylov_count_does_not_grow_with_h_fracture():
    """The first Newton system of Salt Cove at h_fracture 6 m and 0.75 m (h_far 120 m; 2,524 and
    24,324 cells, 410 and 2,077 fracture cells), GMRES to 1e-8: measured 23 and 29 iterations
    with the wall-translation modes, 23 and 59 with the preconditioner before them (V-cycle,
    theta 0) and 22 and 47 without the modes alone (docs/iterative_solvers.md). The bounds: the
    growth at most 1.4x (measured 1.26x) and the modes' gain at 0.75 m at least 1.3x (1.62x)."""
    from refstate_dfm.solvers.iterative import AmgOptions

    counts = {}
    for hf in (6.0, 0.75):
        model, (a, r) = _first_salt_cove_system(**{"mesh.h_fracture": hf})
        for name, opt in (("modes", AmgOptions()), ("none", AmgOptions(wall_modes=False))):
            if hf == 6.0 and name == "none":
                continue
            solver = IterativeSolver(block_layout(model), fallback=False, amg_options=opt)
            x = solver.factorize(a)(r)
            assert np.linalg.norm(a @ x - r) <= 1e-8 * np.linalg.norm(r) * 1.0001
            counts[hf, name] = solver.krylov.iterations[-1]
    assert counts[0.75, "modes"] <= 1.4 * counts[6.0, "modes"], counts
    assert counts[0.75, "none"] >= 1.3 * counts[0.75, "modes"], counts
