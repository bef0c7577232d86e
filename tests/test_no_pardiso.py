"""``REFSTATE_DFM_NO_PARDISO=1``: the library behaves as if pypardiso were not installed
(``solvers/linear.py``; issue 14). The whole suite must pass with it set:
``REFSTATE_DFM_NO_PARDISO=1 python -m pytest``.
"""
from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pytest
import scipy.sparse as sps

from refstate_dfm.model import build
from refstate_dfm.scene import load_scene_text
from refstate_dfm.solvers import linear
from refstate_dfm.solvers.linear import (
    NO_PARDISO_ENV,
    DirectSolver,
    LinearSolverError,
    factorize,
    pardiso_available,
    resolve_backend,
    solve,
)


def _installed(monkeypatch) -> bool:
    """Whether pypardiso is really installed (the switch unset)."""
    monkeypatch.delenv(NO_PARDISO_ENV, raising=False)
    return pardiso_available()


def _matrix(n: int) -> sps.csr_matrix:
    return sps.diags([-np.ones(n - 1), 4.0 * np.ones(n), -np.ones(n - 1)], [-1, 0, 1], format="csr")


@pytest.mark.parametrize("value", ["1", "yes", "TRUE", "on"])
def test_switch_makes_auto_resolve_to_scipy(monkeypatch, value) -> None:
    monkeypatch.setenv(NO_PARDISO_ENV, value)
    assert linear.pardiso_disabled()
    assert not pardiso_available()
    assert resolve_backend("auto") == "scipy"
    assert resolve_backend("direct") == "scipy"
    # a system above the size from which "auto" takes pardiso: still SuperLU
    n = 10_050
    s = DirectSolver("auto", pardiso_min_size=10_000)
    assert s.backend == "scipy"
    fac = s.factorize(_matrix(n))
    assert fac.backend == "scipy"
    b = np.ones(n)
    np.testing.assert_allclose(_matrix(n) @ fac(b), b, rtol=1e-12)
    assert factorize(_matrix(50)).backend == "scipy"
    np.testing.assert_allclose(_matrix(50) @ solve(_matrix(50), np.ones(50)), 1.0, rtol=1e-12)


@pytest.mark.parametrize("value", ["", "0", "false", "No", "off"])
def test_false_values_leave_pardiso_alone(monkeypatch, value) -> None:
    installed = _installed(monkeypatch)
    monkeypatch.setenv(NO_PARDISO_ENV, value)
    assert not linear.pardiso_disabled()
    assert pardiso_available() == installed
    assert resolve_backend("auto") == ("pardiso" if installed else "scipy")


def test_explicit_pardiso_raises_the_missing_package_error(monkeypatch) -> None:
    monkeypatch.setenv(NO_PARDISO_ENV, "1")
    with pytest.raises(LinearSolverError) as info:
        resolve_backend("pardiso")
    msg = str(info.value)
    assert "'pardiso'" in msg and "pypardiso is not installed" in msg and "refstate-dfm[fast]" in msg
    with pytest.raises(LinearSolverError, match="pypardiso is not installed"):
        DirectSolver("pardiso")
    with pytest.raises(LinearSolverError, match="pypardiso is not installed"):
        solve(_matrix(10), np.ones(10), "pardiso")
    # the same error as when the package cannot be imported
    monkeypatch.delenv(NO_PARDISO_ENV)
    monkeypatch.setitem(sys.modules, "pypardiso", None)  # import pypardiso -> ImportError
    assert not pardiso_available()
    with pytest.raises(LinearSolverError) as missing:
        resolve_backend("pardiso")
    assert str(missing.value) == msg
    assert resolve_backend("auto") == "scipy"


def test_scene_asking_for_pardiso_is_refused_clearly(monkeypatch) -> None:
    monkeypatch.setenv(NO_PARDISO_ENV, "1")
    text = """
[domain]
box = [0.0, -3100.0, 100.0, -3000.0]
[mesh]
h_fracture = 25.0
h_far = 25.0
[solver]
linear_solver = "{backend}"
"""
    with pytest.raises(LinearSolverError, match="pypardiso is not installed"):
        build(load_scene_text(text.format(backend="pardiso")))
    model = build(load_scene_text(text.format(backend="auto")))
    assert model.solver.backend == "scipy"


def test_switch_never_imports_pypardiso() -> None:
    """With the switch set in a fresh process, an "auto" solve above the pardiso size neither
    uses nor imports pypardiso (as on a machine without it)."""
    code = ("import sys, numpy as np, scipy.sparse as sps\n"
            "from refstate_dfm.solvers.linear import DirectSolver, pardiso_available\n"
            "n = 10050\n"
            "a = sps.diags([-np.ones(n - 1), 4 * np.ones(n), -np.ones(n - 1)], [-1, 0, 1], format='csr')\n"
            "f = DirectSolver('auto').factorize(a)\n"
            "f(np.ones(n))\n"
            "print(f.backend, pardiso_available(), 'pypardiso' in sys.modules)\n")
    env = {**os.environ, NO_PARDISO_ENV: "1"}
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True,
                         timeout=120)
    assert out.stdout.split() == ["scipy", "False", "False"]
