"""Sobol' sensitivity (refstate_dfm.ensemble.sensitivity) verified on analytic test functions.

The Ishigami function and a linear additive function go through the same pipeline the ensemble
uses (``saltelli_design`` -> evaluate every row -> ``sobol_indices``) and are compared with
their analytic indices.

Tolerances. SALib's confidence half-widths come from a bootstrap over base samples, i.e. they
are the i.i.d. Monte Carlo error; the scrambled Sobol' design converges faster (measured on
Ishigami, max |error| of the six S1/ST over 8 design seeds: 0.04-0.21 at N = 64, 0.004-0.022 at
N = 1024, 0.0003-0.0025 at N = 4096; the 95 % half-widths at N = 4096 are 0.03-0.05). So each
index must lie within its own reported interval *and* within 0.01 of the exact value at
N = 4096 (4x the largest measured error, below the Monte Carlo interval). The convergence test
checks that the error falls at least at the Monte Carlo rate N^-1/2 (measured: about N^-1).
"""
from __future__ import annotations

import importlib
import importlib.util
import re
import sys
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
from scipy import stats

_SRC = Path(__file__).resolve().parents[1] / "src" / "refstate_dfm" / "ensemble" / "sensitivity.py"


def _load_by_path():
    """Load the module from its file, independent of the ensemble package's ``__init__``."""
    name = "_refstate_dfm_sensitivity_under_test"
    if name not in sys.modules:
        spec = importlib.util.spec_from_file_location(name, _SRC)
        module = importlib.util.module_from_spec(spec)
        sys.modules[name] = module
        spec.loader.exec_module(module)
    return sys.modules[name]


sens = _load_by_path()

# --- Ishigami: f = sin x1 + a sin^2 x2 + b x3^4 sin x1, x_i ~ U(-pi, pi) --------------------
A_ISH, B_ISH = 7.0, 0.1
ISHIGAMI = {"x1": (-np.pi, np.pi), "x2": (-np.pi, np.pi), "x3": (-np.pi, np.pi)}


def ishigami(X: np.ndarray) -> np.ndarray:
    return np.sin(X[:, 0]) + A_ISH * np.sin(X[:, 1]) ** 2 + B_ISH * X[:, 2] ** 4 * np.sin(X[:, 0])


def ishigami_exact() -> tuple[np.ndarray, np.ndarray, float]:
    """Analytic S1, ST and S13 (Ishigami & Homma 1990; Saltelli et al. 2008, Global SA, §4.6)."""
    a, b, pi = A_ISH, B_ISH, np.pi
    V1 = 0.5 * (1 + b * pi**4 / 5) ** 2
    V2 = a**2 / 8
    V13 = b**2 * pi**8 * (1 / 18 - 1 / 50)
    V = V1 + V2 + V13
    return np.array([V1, V2, 0.0]) / V, np.array([V1 + V13, V2, V13]) / V, V13 / V


S1_ISH, ST_ISH, S13_ISH = ishigami_exact()


def _max_err(r, S1, ST, o: int = 0) -> float:
    return float(max(np.abs(r.S1[o] - S1).max(), np.abs(r.ST[o] - ST).max()))


def test_ishigami_analytic_values_are_the_published_ones():
    np.testing.assert_allclose(S1_ISH, [0.3139, 0.4424, 0.0], atol=5e-5)
    np.testing.assert_allclose(ST_ISH, [0.5576, 0.4424, 0.2437], atol=5e-5)


def test_ishigami_indices_match_analytic():
    names, X = sens.saltelli_design(ISHIGAMI, 4096, seed=0)
    assert names == ["x1", "x2", "x3"] and X.shape == (4096 * (3 + 2), 3)
    r = sens.sobol_indices(names, X, {"ishigami": ishigami(X)}, seed=0)
    err1, errT = np.abs(r.S1[0] - S1_ISH), np.abs(r.ST[0] - ST_ISH)
    assert np.all(err1 <= r.S1_conf[0]) and np.all(errT <= r.ST_conf[0])
    assert max(err1.max(), errT.max()) < 0.01
    assert r.n_blocks.tolist() == [4096] and r.failed_samples == {}


def test_ishigami_second_order_interaction():
    names, X = sens.saltelli_design(ISHIGAMI, 1024, seed=1, second_order=True)
    assert X.shape == (1024 * (2 * 3 + 2), 3)
    r = sens.sobol_indices(names, X, ishigami(X), second_order=True, seed=1)
    S2, S2c = r.S2[0], r.S2_conf[0]
    exact = {(0, 1): 0.0, (0, 2): S13_ISH, (1, 2): 0.0}
    for (j, k), s in exact.items():
        assert abs(S2[j, k] - s) <= S2c[j, k] and abs(S2[j, k] - s) < 0.03
    assert np.isnan(S2[1, 0]) and r.to_dataset()["S2"].dims == ("output", "input", "input_2")


def test_convergence_error_decreases_with_n():
    ns = [64, 256, 1024, 4096]
    errs, confs = [], []
    for seed in range(4):
        names, X = sens.saltelli_design(ISHIGAMI, ns[-1], seed=seed)
        c = sens.convergence(names, X, ishigami(X), ns, seed=seed)
        assert c.ns == tuple(ns) and [int(r.n_blocks[0]) for r in c.results] == ns
        errs.append([_max_err(r, S1_ISH, ST_ISH) for r in c.results])
        confs.append([max(r.S1_conf.max(), r.ST_conf.max()) for r in c.results])
    err, conf = np.mean(errs, axis=0), np.mean(confs, axis=0)
    assert np.all(np.diff(err) < 0) and np.all(np.diff(conf) < 0)
    slope = np.polyfit(np.log(ns), np.log(err), 1)[0]
    assert slope < -0.5, f"error ~ N^{slope:.2f}, slower than Monte Carlo"
    # the bootstrap interval follows the Monte Carlo rate: x4 samples -> about /2
    assert 0.3 < conf[-1] / conf[-2] < 0.7
    # the prefix on the whole design is the full analysis
    full = sens.sobol_indices(names, X, ishigami(X), seed=3)
    np.testing.assert_array_equal(c.results[-1].S1, full.S1)
    ds = c.to_dataset()
    assert ds["S1"].dims == ("n", "output", "input") and ds["n"].values.tolist() == ns
    table = c.table()
    assert table.count("\n| ") == len(ns) + 1 and "| 4096 | 20480 |" in table


def test_bootstrap_intervals_cover_exact_values():
    covered = []
    for seed in range(20):
        names, X = sens.saltelli_design(ISHIGAMI, 256, seed=100 + seed)
        r = sens.sobol_indices(names, X, ishigami(X), seed=seed)
        covered += list(np.abs(r.S1[0] - S1_ISH) <= r.S1_conf[0]) + list(np.abs(r.ST[0] - ST_ISH) <= r.ST_conf[0])
    assert np.mean(covered) >= 0.9


# --- linear additive: Y = sum c_i x_i, S1_i = ST_i = c_i^2 Var x_i / sum_k c_k^2 Var x_k ------
MIXED = {
    "u": {"distribution": "uniform", "low": 0.0, "high": 1.0},
    "n": {"distribution": "normal", "mean": 1.0, "std": 0.5},
    "ln": {"distribution": "lognormal", "mean": 0.0, "sigma": 0.25},
    "c": {"distribution": "choice", "values": [0.0, 0.3, 0.5], "weights": [2, 1, 1]},
}
COEF = np.array([2.0, 1.0, 3.0, 2.0])


def _choice_var() -> float:
    v, p = np.array([0.0, 0.3, 0.5]), np.array([0.5, 0.25, 0.25])
    return float(p @ v**2 - (p @ v) ** 2)


def _linear_exact() -> np.ndarray:
    s = 0.25
    var = np.array([1 / 12, 0.5**2, (np.exp(s**2) - 1) * np.exp(s**2), _choice_var()])
    part = COEF**2 * var
    return part / part.sum()


def _linear(names, X) -> np.ndarray:
    recs = sens.design_records(MIXED, names, X)
    cols = np.array([[rec[k] for k in names] for rec in recs], dtype=float)  # choice -> its value
    return cols @ COEF


def test_design_marginals_follow_the_distributions():
    names, X = sens.saltelli_design(MIXED, 1024, seed=2)
    A = X[:: len(names) + 2]  # the A rows: one independent draw per base sample
    assert stats.kstest(A[:, 0], stats.uniform(0, 1).cdf).pvalue > 0.01
    assert stats.kstest(A[:, 1], stats.norm(1.0, 0.5).cdf).pvalue > 0.01
    assert stats.kstest(A[:, 2], stats.lognorm(0.25, scale=1.0).cdf).pvalue > 0.01
    assert set(np.unique(X[:, 3])) == {0.0, 1.0, 2.0}
    freq = np.bincount(A[:, 3].astype(int)) / len(A)
    np.testing.assert_allclose(freq, [0.5, 0.25, 0.25], atol=0.01)  # Sobol' points: near-exact
    recs = sens.design_records(MIXED, names, X[:3])
    assert recs[0]["c"] in (0.0, 0.3, 0.5) and recs[0]["u"] == X[0, 0]


def test_linear_additive_indices_match_analytic():
    exact = _linear_exact()
    names, X = sens.saltelli_design(MIXED, 2048, seed=3)
    r = sens.sobol_indices(names, X, {"linear": _linear(names, X)}, seed=3)
    for S, conf in ((r.S1[0], r.S1_conf[0]), (r.ST[0], r.ST_conf[0])):
        err = np.abs(S - exact)
        assert np.all(err <= conf) and err.max() < 0.02, (S, exact)
    assert abs(r.S1[0].sum() - 1.0) < 0.03  # additive: no interactions


# --- failed samples -------------------------------------------------------------------------


def test_failed_samples_drop_whole_blocks():
    from SALib.analyze import sobol as salib

    names, X = sens.saltelli_design(ISHIGAMI, 512, seed=4)
    y = ishigami(X)
    step = len(names) + 2
    bad = [7, 12, 13, 2000]  # rows; blocks 1, 2, 2, 400
    y_failed = y.copy()
    y_failed[bad] = [np.nan, np.inf, np.nan, np.nan]
    with pytest.warns(RuntimeWarning, match=r"rows 7, 12, 13, 2000; dropping 3 of 512 Saltelli blocks \(1, 2, 400\)"):
        r = sens.sobol_indices(names, X, {"y": y_failed}, seed=4)
    assert r.failed_samples == {"y": (7, 12, 13, 2000)} and r.dropped_blocks == {"y": (1, 2, 400)}
    assert r.n_blocks.tolist() == [509] and "3 block(s) dropped" in r.table()
    # same as SALib on the complete blocks only
    keep = np.setdiff1d(np.arange(512), [1, 2, 400])
    y_keep = y.reshape(512, step)[keep].ravel()
    problem = {"num_vars": 3, "names": names, "bounds": [[0, 1]] * 3}
    ref = salib.analyze(problem, y_keep, calc_second_order=False, seed=np.random.default_rng(4))
    for k in ("S1", "ST", "S1_conf", "ST_conf"):
        np.testing.assert_array_equal(getattr(r, k)[0], ref[k])
    assert int(r.to_dataset()["n_dropped_blocks"][0]) == 3


def test_random_failures_leave_indices_within_their_intervals():
    names, X = sens.saltelli_design(ISHIGAMI, 4096, seed=7)
    y = ishigami(X)
    y[np.random.default_rng(3).random(y.size) < 0.01] = np.nan  # 1 % of runs -> ~5 % of blocks
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        r = sens.sobol_indices(names, X, y)
    assert 3700 < r.n_blocks[0] < 4000
    assert np.all(np.abs(r.S1[0] - S1_ISH) <= r.S1_conf[0]) and np.all(np.abs(r.ST[0] - ST_ISH) <= r.ST_conf[0])


def test_failed_samples_raise_names_rows():
    names, X = sens.saltelli_design(ISHIGAMI, 64, seed=5)
    y = ishigami(X)
    y[[3, 41]] = np.nan
    with pytest.raises(sens.SensitivityError, match=r"2 failed sample\(s\).*rows 3, 41 .*blocks 0, 8"):
        sens.sobol_indices(names, X, y, on_failure="raise")
    y[:] = np.nan
    y[:5] = 1.0
    with pytest.raises(sens.SensitivityError, match="only 1 of 64 blocks"):
        sens.sobol_indices(names, X, y)


# --- design, spec and outputs ---------------------------------------------------------------


def test_design_is_deterministic_and_checked():
    names, X = sens.saltelli_design(ISHIGAMI, 64, seed=9)
    _, X2 = sens.saltelli_design(ISHIGAMI, 64, seed=9)
    np.testing.assert_array_equal(X, X2)
    y = ishigami(X)
    r1, r2 = sens.sobol_indices(names, X, y, seed=0), sens.sobol_indices(names, X, y, seed=0)
    np.testing.assert_array_equal(r1.S1_conf, r2.S1_conf)  # seed=0 is honoured (bootstrap)
    with pytest.raises(sens.SensitivityError, match="not a Saltelli design"):
        sens.sobol_indices(names, X[np.random.default_rng(0).permutation(len(X))], y)
    with pytest.raises(sens.SensitivityError, match="not a Saltelli design of blocks of 5 rows"):
        sens.sobol_indices(names, X[:-1], y[:-1])
    with pytest.raises(sens.SensitivityError, match="not a Saltelli design.*made with second_order=False"):
        sens.sobol_indices(names, X, y, second_order=True)
    with pytest.raises(sens.SensitivityError, match=r"output 'y' has shape \(10,\)"):
        sens.sobol_indices(names, X, {"y": y[:10]})
    with pytest.warns(RuntimeWarning, match="'c' is constant over the design"):
        rc = sens.sobol_indices(names, X, {"c": np.full(len(X), 3.0), "y": y})
    assert np.all(np.isnan(rc.S1[0])) and np.all(np.isfinite(rc.S1[1]))
    with pytest.raises(sens.SensitivityError, match="ns must be"):
        sens.convergence(names, X, y, [32, 128])


@pytest.mark.parametrize(
    ("spec", "match"),
    [
        ({"distribution": "uniform", "low": 1.0, "high": 0.5}, "low .* must be < high"),
        ({"distribution": "normal", "mean": 0.0}, "missing std"),
        ({"distribution": "lognormal", "mean": 0.0, "sigma": 1.0, "scale": 2}, "unknown key.*scale"),
        ({"distribution": "beta", "a": 1}, "unknown distribution 'beta'"),
        ({"distribution": "choice", "values": ["only"]}, "at least 2 values"),
        ({"distribution": "choice", "values": [1, 2], "weights": [1, -1]}, "positive"),
        ("0.5", "expected"),
        ({"distribution": "normal", "mean": "zero", "std": 1.0}, "must be numbers"),
    ],
)
def test_bad_parameter_specs_are_named(spec, match):
    with pytest.raises(sens.SensitivityError, match=rf"parameter 'fracture.friction'.*{match}"):
        sens.saltelli_design({"fracture.friction": spec}, 16, seed=0)


def test_spec_objects_and_tuples_are_accepted():
    @dataclass
    class Spec:
        distribution: str
        low: float | None = None
        high: float | None = None
        mean: float | None = None
        std: float | None = None

    params = {"a": Spec("uniform", low=0.5, high=0.7), "b": Spec("normal", mean=0.0, std=1.0), "c": [0.2, 0.35]}
    names, X = sens.saltelli_design(params, 16, seed=0)
    assert names == ["a", "b", "c"] and X.shape == (16 * 5, 3)
    assert 0.5 <= X[:, 0].min() and X[:, 0].max() <= 0.7 and 0.2 <= X[:, 2].min() and X[:, 2].max() <= 0.35


def test_table_dataset_and_bar_chart(tmp_path):
    names, X = sens.saltelli_design(ISHIGAMI, 256, seed=6)
    y = ishigami(X)
    Y = np.column_stack([y, X[:, 0] + 2 * X[:, 1]])
    r = sens.sobol_indices(names, X, Y)
    assert r.outputs == ("y0", "y1") and r.S1.shape == (2, 3)
    table = r.table()
    assert table.startswith("| output | input | S1 | ST |")
    assert re.search(r"\| y1 \| x2 \| 0\.(79|80)\d ± 0\.\d{3} \|", table)
    assert "95 % bootstrap confidence half-width" in table
    ds = r.to_dataset()
    assert ds["ST"].dims == ("output", "input") and list(ds["input"].values) == names
    np.testing.assert_array_equal(ds["ST_conf"].sel(output="y0").values, r.ST_conf[0])
    path = r.bar_chart(tmp_path / "sobol.png", title="Ishigami")
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_importable_from_the_ensemble_package():
    # works as a namespace package before refstate_dfm/ensemble/__init__.py exists, and after
    module = importlib.import_module("refstate_dfm.ensemble.sensitivity")
    assert callable(module.sobol_indices) and Path(module.__file__).resolve() == _SRC
    assert issubclass(module.SensitivityError, ValueError)
