"""The verification cases of the accuracy study (``refstate_dfm.studies.verification_cases``).

Interface (names and values checked, errors naming the offending argument), the observed order
between the two coarsest levels against each case's ``expected_order``, the stage timings and
determinism. Run with ``-s`` to see the rows.
"""
from __future__ import annotations

import time

import pytest

from refstate_dfm.solvers.linear import LinearSolverError, pardiso_available
from refstate_dfm.studies.verification_cases import CASES, STAGES, observed_orders, run_case

# Formal order of each case's error at the default options: Mandel's O(h) + O(dt) with dt ∝ h
# (implicit Euler); the Sneddon opening is a displacement jump, at best second order for MPSA.
FORMAL_ORDER = {"mandel": 1.0, "sneddon": 2.0, "inclined_crack": 2.0,
                "compression_crack": 1.0}  # P0 slip next to the square-root tip singularity
# Above the formal order only by pre-asymptotic luck: more than 0.5 above it means an error that
# does not measure the discretization (e.g. compared against the wrong field).
ABOVE_FORMAL = 0.5


def _timed_run(name: str, level: int, **options) -> tuple[dict, float]:
    t0 = time.perf_counter()
    row = run_case(name, level, **options)
    return row, time.perf_counter() - t0


@pytest.fixture(scope="module")
def coarse() -> dict[str, list[tuple[dict, float]]]:
    """Each case at its two coarsest levels, then the coarsest again (default options)."""
    out = {}
    for name, spec in CASES.items():
        out[name] = [_timed_run(name, level) for level in spec.levels[:2] + spec.levels[:1]]
    for name, runs in out.items():
        for row, wall in runs[:2]:
            sec = " ".join(f"{k} {v:.3f}" for k, v in row["seconds"].items())
            print(f"\n{name} level {row['level']}: h {row['h']:.4g}, {row['cells']} cells, "
                  f"{row['unknowns']} unknowns, Newton {row['newton_iterations']}, errors "
                  f"{row['errors']}; seconds {sec} (wall {wall:.3f})")
    return out


def test_cases_are_declared_consistently() -> None:
    assert {"mandel", "sneddon", "inclined_crack"} <= set(CASES)
    for name, spec in CASES.items():
        assert spec.name == name
        assert set(spec.expected_order) == set(spec.errors)
        assert list(spec.levels) == sorted(set(spec.levels))
        assert all(len(v) == len(set(v)) >= 1 for v in spec.options.values())
    assert CASES["mandel"].options["discretization"] == ("mpfa", "tpfa")
    for name in ("sneddon", "inclined_crack"):
        assert set(CASES[name].options) >= {"newton_tolerance", "linear_solver"}


@pytest.mark.parametrize("args, kwargs, words", [
    (("mandle", 5), {}, ["case 'mandle'", "'mandel'", "'sneddon'", "'inclined_crack'"]),
    (("mandel", 7), {}, ["level 7", "(5, 10, 20, 40)"]),
    (("mandel", 5), {"newton_tolerance": 1e-8}, ["option 'newton_tolerance'", "'dt'", "'discretization'"]),
    (("mandel", 5), {"discretization": "fem"}, ["discretization='fem'", "('mpfa', 'tpfa')"]),
    (("sneddon", 5), {"newton_tolerance": 1e-3}, ["newton_tolerance=0.001", "1e-10"]),
    (("inclined_crack", 5), {"linear_solver": "umfpack"}, ["linear_solver='umfpack'", "'pardiso'"]),
])
def test_bad_arguments_are_named(args, kwargs, words) -> None:
    with pytest.raises(ValueError) as info:
        run_case(*args, **kwargs)
    for w in words:
        assert w in str(info.value)


def test_rows_have_the_interface(coarse) -> None:
    for name, runs in coarse.items():
        spec = CASES[name]
        for row, _ in runs:
            assert row["case"] == name and row["level"] in spec.levels
            assert set(row["errors"]) == set(spec.errors)
            assert set(row["seconds"]) == set(STAGES)
            assert row["options"] == {k: v[0] for k, v in spec.options.items()}
            assert row["cells"] > 0 and row["unknowns"] >= 2 * row["cells"]
            assert row["h"] > 0


def test_coarsest_rates_match_the_expected_order(coarse) -> None:
    """The rate between the two coarsest levels lies in [expected_order, formal + 0.5].

    The lower bound is the one the verification tests assert (Sneddon: every pair >= 1.5,
    ``test_sneddon.py``; Mandel: 0.8, the bound ``test_terzaghi`` asserts for the same
    first-order O(h) + O(dt) problem with dt ∝ h; measured 0.98 for p, 0.90 for u).
    """
    for name, runs in coarse.items():
        rows = [row for row, _ in runs[:2]]
        for error, bound in CASES[name].expected_order.items():
            (rate,) = observed_orders(rows, error)
            print(f"\n{name} {error}: rate {rate:.3f} (expected >= {bound}, formal {FORMAL_ORDER[name]})")
            assert bound <= rate <= FORMAL_ORDER[name] + ABOVE_FORMAL
            assert rows[1]["errors"][error] < rows[0]["errors"][error]


def test_seconds_split_sums_to_the_wall_time(coarse) -> None:
    """The stages partition the measured wall time (warm runs: one-time imports are done before
    the clock starts, and the first run of a case pays them)."""
    for runs in coarse.values():
        for row, wall in runs[1:]:
            assert all(v >= 0.0 for v in row["seconds"].values())
            total = sum(row["seconds"].values())
            assert total <= wall
            assert wall - total <= 0.02 + 0.02 * wall  # argument checks and the returned dict


def test_runs_are_deterministic(coarse) -> None:
    for runs in coarse.values():
        (a, _), (b, _) = runs[0], runs[2]
        for key in ("h", "cells", "unknowns", "newton_iterations", "errors", "options"):
            assert a[key] == b[key]


def test_non_default_options() -> None:
    """Non-default options run and are reported; TPFA (inconsistent on triangles) is less accurate
    in p than MPFA. (The pardiso option: ``test_pardiso_agrees_with_superlu``.)"""
    base = run_case("mandel", 5)
    tp = run_case("mandel", 5, discretization="tpfa", dt="h2")
    assert tp["options"] == {"dt": "h2", "discretization": "tpfa", "linear_solver": "scipy"}
    assert tp["errors"]["p"] > base["errors"]["p"]
    one = run_case("inclined_crack", 5, positions=1, newton_tolerance=1e-4, linear_solver="scipy")
    assert one["options"] == {"newton_tolerance": 1e-4, "linear_solver": "scipy", "positions": 1}
    assert len(one["newton_iterations"]) == 1


def test_pardiso_agrees_with_superlu() -> None:
    """pardiso and SuperLU agree to round-off amplified by the conditioning of the unscaled Biot
    matrix (stiffness ~1e9 Pa against k dt / mu_f ~1e-9 m^2/Pa): measured 2.8e-9 in the
    relative p error, i.e. 2e-7 of the error itself; 1e-7 leaves a margin of 30. Without
    pypardiso the option must fail with the error naming the missing package."""
    if not pardiso_available():
        with pytest.raises(LinearSolverError, match="pypardiso is not installed"):
            run_case("mandel", 5, linear_solver="pardiso")
        pytest.skip("pypardiso not installed: no pardiso run to compare with SuperLU")
    base = run_case("mandel", 5)
    par = run_case("mandel", 5, linear_solver="pardiso")
    assert par["options"]["linear_solver"] == "pardiso"
    for k, v in base["errors"].items():
        assert abs(par["errors"][k] - v) <= 1e-7


def test_observed_orders_groups_by_options() -> None:
    def row(h, e, dt):
        return {"case": "mandel", "h": h, "errors": {"p": e}, "options": {"dt": dt}}

    rows = [row(1.0, 0.25, "h"), row(2.0, 1.0, "h"), row(2.0, 1.0, "h2"), row(0.5, 1 / 16, "h"),
            row(1.0, 0.5, "h2")]
    assert observed_orders(rows, "p") == pytest.approx([2.0, 2.0, 1.0])
    with pytest.raises(ValueError, match="'u'"):
        observed_orders(rows, "u")
