"""Initialization cost in factorizations (issue 19): the linear solver's reuse of its analysis,
the elimination of single-entry rows, the counts the initializer reports, and the contact
predictor of the first step (same X0, fewer Newton iterations, the at-rest property kept)."""
from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest
import scipy.sparse as sps

from refstate_dfm.equations.contact import CONTACT, background_loaded, background_traction
from refstate_dfm.initialization.fixed_point import PREDICTOR_KEY, factorization_seconds
from refstate_dfm.io.summary import dumps_summary, model_summary
from refstate_dfm.model import build
from refstate_dfm.scene import load_scene_text
from refstate_dfm.solvers.linear import DirectSolver, LinearSolverError, _Pattern, pardiso_available

BACKENDS = ["scipy"] + (["pardiso"] if pardiso_available() else [])

BASE = """
[domain]
box = [0.0, -3100.0, 100.0, -3000.0]
[fractures]
segments = [[30.0, -3060.0, 70.0, -3040.0], [50.0, -3072.0, 52.0, -3028.0]]
[mesh]
h_fracture = 4.0
h_far = 15.0
[loads]
hydrostatic_datum = -3000.0
"""


def _matrix(n: int = 400, seed: int = 1) -> sps.csr_matrix:
    a = sps.random(n, n, density=0.02, random_state=seed, format="csr") + sps.eye(n) * 4.0
    a = a.tocsr()
    a.sort_indices()
    return a


def _solver(backend: str, **kw) -> DirectSolver:
    return DirectSolver(backend, reduce_min_size=0, **kw)  # small test systems: reduced and reordered too


@pytest.mark.parametrize("backend", BACKENDS)
def test_one_analysis_for_a_pattern_and_its_subsets(backend: str) -> None:
    a = _matrix()
    b = np.arange(a.shape[0], dtype=float)
    s = _solver(backend)
    for k in (1.0, 2.0, 3.0):  # same pattern, other values: numeric factorizations only
        x = s.factorize(a * k)(b)
        np.testing.assert_allclose(k * (a @ x), b, rtol=0, atol=1e-9 * np.abs(b).max())
    assert (s.stats.analyses, s.stats.factorizations, s.stats.solves) == (1, 3, 3)
    sub = a.copy()
    sub.data[::7] = 0.0
    sub.eliminate_zeros()  # a pattern inside the first one (entries dropped as zeros)
    x = s.factorize(sub)(b)
    np.testing.assert_allclose(sub @ x, b, atol=1e-9 * np.abs(b).max())
    # no analysis for the new pattern (pardiso may refresh one: its matching was of other values)
    assert s.stats.analyses - s.stats.refreshed == 1
    n_fact = s.stats.factorizations
    f = s.factorize(sub.copy())  # the same matrix again: the factorization holds
    assert s.stats.reused == 1 and s.stats.factorizations == n_fact
    np.testing.assert_allclose(sub @ f(b), b, atol=1e-9 * np.abs(b).max())
    more = (a + sps.csr_matrix(([0.5], ([0], [a.shape[0] - 1])), shape=a.shape)).tocsr()
    if more.nnz > a.nnz:  # an entry outside the pattern: a new (union) analysis
        before = s.stats.analyses - s.stats.refreshed
        s.factorize(more)(b)
        assert s.stats.analyses - s.stats.refreshed == before + 1
    off = _solver(backend, reuse=False)  # (reuse off: every factorization analyses afresh)
    for k in (1.0, 2.0):
        off.factorize(a * k)(b)
    assert off.stats.analyses == 2 and off.stats.reused == 0


def test_pattern_embedding() -> None:
    rng = np.random.default_rng(3)
    for _ in range(100):
        n = int(rng.integers(1, 25))
        p = (sps.random(n, n, density=rng.uniform(0.05, 0.9), random_state=int(rng.integers(1e6)), format="csr")
             + sps.eye(n)).tocsr()
        p.sort_indices()
        pat = _Pattern.of(p)
        keep = rng.random(p.nnz) < rng.uniform(0.3, 1.0)
        a = sps.csr_matrix((p.data * keep, p.indices.copy(), p.indptr.copy()), shape=p.shape)
        a.eliminate_zeros()
        a.sort_indices()
        v = pat.values(a)
        got = sps.csr_matrix((v, pat.indices, pat.indptr), shape=p.shape)
        np.testing.assert_array_equal(got.toarray(), a.toarray())
        free = np.argwhere(p.toarray() == 0)
        if free.size:
            i, j = free[rng.integers(len(free))]
            c = a.toarray()
            c[i, j] = 1.0
            c = sps.csr_matrix(c)
            assert pat.values(c) is None


@pytest.mark.parametrize("backend", BACKENDS)
def test_single_entry_rows_are_eliminated_exactly(backend: str) -> None:
    """Held unknowns (one entry in their row) are solved apart; the rest is the factorized core."""
    n, held = 300, np.arange(0, 300, 3)
    a = _matrix(n).tolil()
    for i in held:
        a[i, :] = 0.0
        a[i, i] = 2.0 + i  # x_i = b_i / (2 + i)
    a = a.tocsr()
    a.eliminate_zeros()
    b = np.random.default_rng(0).standard_normal((n, 2))
    s = _solver(backend)
    x = s.factorize(a)(b)
    single = np.count_nonzero(np.diff(a.indptr) == 1)  # the held rows (and any row of the matrix with one entry)
    assert s._reduction.active and s._reduction.size == n - single and single >= held.size
    np.testing.assert_allclose(a @ x, b, atol=1e-10)
    np.testing.assert_allclose(x[held], b[held] / (2.0 + held)[:, None], rtol=1e-14)
    ref = DirectSolver(backend, reduce=False, reduce_min_size=0).factorize(a)(b)
    np.testing.assert_allclose(x, ref, rtol=1e-9, atol=1e-12)
    z = a.copy()
    z.data[z.indptr[held[4]]] = 0.0  # a held row with an explicit zero: singular
    with pytest.raises(LinearSolverError, match="single, zero entry"):
        _solver(backend).factorize(z)


@pytest.mark.skipif(not pardiso_available(), reason="pypardiso not installed")
def test_reused_pardiso_analysis_is_checked_and_refreshed() -> None:
    """The pattern of I + P (P a cyclic shift): analysed with a dominant diagonal, then solved
    with a zero diagonal. The weighted matching of the first values pivots on zeros: the solve's
    residual check fails, the current matrix is analysed afresh and the solve repeated."""
    n = 200
    shift = sps.csr_matrix((np.ones(n), (np.arange(n), (np.arange(n) + 1) % n)), shape=(n, n))
    a1 = (10.0 * sps.eye(n, format="csr") + 1e-3 * shift).tocsr()
    a1.sort_indices()
    a2 = sps.csr_matrix((np.where(a1.data == 10.0, 0.0, 1.0), a1.indices.copy(), a1.indptr.copy()), shape=a1.shape)
    b = np.arange(1.0, n + 1.0)
    s = DirectSolver("pardiso", reduce=False)
    s.factorize(a1)(b)
    g = s.factorize(a2)  # the same pattern (explicit zeros on the diagonal): the analysis is reused
    x = g(b)
    assert s.stats.refreshed == 1 and s.stats.analyses == 2 and s.stats.factorizations == 3
    assert g.residual is not None and g.residual < 1e-14
    np.testing.assert_allclose(a2 @ x, b, atol=1e-12)


@pytest.fixture(scope="module")
def sheared():
    """The initializer's test block with 10 MPa of background shear: half the cells slip."""
    return load_scene_text(BASE, overrides={"loads.stress": [0.0, 0.0, 10e6]})


def _init(scene, predictor: bool):
    old = CONTACT.background_predictor
    CONTACT.background_predictor = predictor
    try:
        model = build(scene)
        return model, model.initialize()
    finally:
        CONTACT.background_predictor = old


def test_counts_and_cost_are_reported(sheared) -> None:
    model = build(sheared)
    model.solver.reduce_min_size = 0  # the small scene treated as a large one (stored ordering)
    init = model.initialize()
    assert init.converged, init.stop_reason
    newton = [h.newton_iterations for h in init.history]
    # one numeric factorization per Newton iteration, none in the steps that start at rest
    assert [h.factorizations for h in init.history] == newton
    assert init.factorizations == sum(newton) == init.linear_solves
    assert init.linear.analyses == 1  # one pattern for the whole first step
    assert all(h.factorizations == 0 for h in init.history if h.newton_iterations == 0)
    assert init.seconds > 0 and init.lu_seconds_run is not None and init.lu_equivalents > 0
    lu = factorization_seconds(model, init.reference, repeat=1)
    assert lu > 0
    s = model_summary(model, init, timings={"mesh": 0.0, "total": 1.0})
    assert s["timings"]["initialize"] == init.seconds and "factorize" in s["timings"]
    cost = json.loads(dumps_summary(s))["linear_solver"]
    assert cost["factorizations"] == init.factorizations and cost["solves"] == init.linear_solves
    assert cost["lu_basis"] == "run" and cost["backend"] == model.solver.backend


def test_predictor_same_x0_fewer_newton_iterations_at_rest(sheared) -> None:
    """The background traction resolved on the fractures as the first step's start: fewer Newton
    iterations (2 instead of 3 here), the same X0 and the same at-rest property."""
    m_on, on = _init(sheared, True)
    m_off, off = _init(sheared, False)
    assert on.converged and off.converged
    assert on.history[0].slip > 0  # the case has slip
    print(f"\nNewton per iteration: predictor {[h.newton_iterations for h in on.history]}, "
          f"closed guess {[h.newton_iterations for h in off.history]}")
    assert on.history[0].newton_iterations < off.history[0].newton_iterations
    d = m_on.unknowns.split(m_on.increment_scale())
    for k, a in on.reference.values.items():
        b = off.reference.values[k]
        if k in ("v_m", "rigid"):  # ~0 in the state: compare in Newton's scaled units
            assert np.abs(d[k] * (a - b)).max() <= 1e-8, k
        else:
            assert np.linalg.norm(a - b) <= 1e-10 * np.linalg.norm(b), k
    for model, init in ((m_on, on), (m_off, off)):
        rest = model.at_rest_residual(init.reference)
        assert rest[0] <= rest[1]
    run = m_on.run(on.reference, end_time=2 * 86400.0, time_step=86400.0)
    assert all(s.newton_iterations == 0 for s in run.states)


def test_predictor_is_the_background_traction_and_only_under_background_loads(sheared) -> None:
    model = build(sheared)
    ref = model.zero_reference().updated(model.reference_guess())
    z = np.zeros(model.unknowns.total)
    closed = model.unknowns.split(model.initial_guess(z, ref, model.params))["lambda"]
    np.testing.assert_array_equal(closed.reshape(-1, 2), np.tile([0.0, -1.0], (closed.size // 2, 1)))
    model.config[PREDICTOR_KEY] = True  # what the fixed point with the improved first guess sets
    parts = model.unknowns.split(model.initial_guess(z, ref, model.params))
    lam = parts["lambda"]
    np.testing.assert_array_equal(lam, background_traction(model, ref, parts, model.params))
    assert np.all(lam.reshape(-1, 2)[:, 1] < 0)  # compressive everywhere at 3 km
    # it is the traction of the unfractured (glued) elastic solution: the first step's Newton
    # matrix with every cell forced to stick, solved once from the start
    params = replace(model.params, pseudo_time=True, decouple_flow=True,
                     contact_branch=np.ones(model.mdg.fracture.num_cells, dtype=int))
    start = model.unknowns.join(parts)
    r, j = model.assemble(start, z, ref, model.scene.initialization.pseudo_time_step, params)
    glued = model.unknowns.split(start - DirectSolver("scipy").factorize(j)(r))["lambda"]
    assert np.linalg.norm(glued - lam) <= 1e-4 * np.linalg.norm(lam)  # 3.2e-5 measured
    rollers = build(load_scene_text(BASE + '[boundary]\nmechanics = "rollers"\n'))
    assert not background_loaded(rollers)
    rollers.config[PREDICTOR_KEY] = True
    r0 = rollers.zero_reference().updated(rollers.reference_guess())
    g = rollers.unknowns.split(rollers.initial_guess(np.zeros(rollers.unknowns.total), r0))["lambda"]
    np.testing.assert_array_equal(g.reshape(-1, 2), np.tile([0.0, -1.0], (g.size // 2, 1)))  # closed guess


def test_naive_and_the_plain_algorithm_keep_the_closed_start(sheared) -> None:
    """The predictor belongs to the fixed point's improved first guess: without it (and for the
    naive method) the first step starts closed as before, and the switch is not left behind."""
    model = build(sheared)
    plain = model.initialize(improved_first_guess=False)
    naive = model.initialize(method="naive")
    with_it = model.initialize()
    assert PREDICTOR_KEY not in model.config
    assert plain.converged and naive.converged and with_it.converged
    assert with_it.history[0].newton_iterations < naive.history[0].newton_iterations


@pytest.mark.parametrize("backend", BACKENDS)
def test_a_pattern_sequence_keeps_the_stored_pattern_intact(backend: str) -> None:
    """Growing, shrinking and explicit-zero patterns on small and reduced systems: every solve
    exact, the stored pattern unchanged by the factorizations (a regression: a small system's
    zero elimination once ran on the stored pattern's own index arrays)."""
    rng = np.random.default_rng(5)
    n = 120
    base = _matrix(n, seed=6)
    for kw in ({}, {"reduce_min_size": 0}):
        s = DirectSolver(backend, **kw)
        for _ in range(6):
            a = base.copy()
            a.data *= rng.uniform(0.5, 2.0, a.nnz)
            rows = np.repeat(np.arange(n), np.diff(a.indptr))
            a.data[(rng.random(a.nnz) < 0.1) & (a.indices != rows)] = 0.0  # explicit zeros, kept
            if rng.random() < 0.5:  # sometimes an entry outside the pattern so far
                i, j = rng.integers(n, size=2)
                a = (a + sps.csr_matrix(([0.1], ([i], [j])), shape=a.shape)).tocsr()
            b = rng.standard_normal(n)
            x = s.factorize(a)(b)
            np.testing.assert_allclose(a @ x, b, atol=1e-10)
            pat = s._pattern
            keys = pat.keys().copy()
            np.testing.assert_array_equal(_Pattern._keys_of(pat.indptr, pat.indices, n), keys)


@pytest.mark.parametrize("backend", BACKENDS)
def test_an_old_factorization_is_freed_at_once(backend: str) -> None:
    """No reference cycle keeps the previous factors alive while the next ones are made (peak
    memory: measured, SuperLU at 1 m / 30 m held two factorizations, 1240 MB instead of 570)."""
    import gc
    import weakref

    a = _matrix(300)
    s = DirectSolver(backend)
    enabled = gc.isenabled()
    gc.disable()
    try:
        f = s.factorize(a)
        f(np.ones(300))
        ref = weakref.ref(f)
        del f
        s.factorize(a * 2.0)
        assert ref() is None
    finally:
        if enabled:
            gc.enable()
