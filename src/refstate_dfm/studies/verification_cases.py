"""The verification cases of the accuracy–cost study (issue 8): one run per (case, level, options).

Cases (``shared/VERIFICATION.md``; the solves are in :mod:`refstate_dfm.verification.problems`,
the closed forms in :mod:`refstate_dfm.verification.analytic`):

* ``mandel`` (VERIFICATION 1c): level = b/h (cells across the 10 m height), h = 10 m / level.
  Errors ``p``, ``u``: relative L2 errors at t = 50 s. Option ``dt``: ``"h"`` refines the time
  step with h as ``tests/test_poro_verification.py::test_mandel`` does (dt = 12.5 s/m · h: 25 s
  at 2 m), ``"h2"`` with h² (dt = 6.25 s/m² · h², so that implicit Euler's O(dt) no longer
  dominates), ``"fixed"`` keeps 25 s. ``discretization``: the Darcy flux, ``"mpfa"`` or
  ``"tpfa"`` (mechanics is always MPSA-W; TPFA is inconsistent on these triangles). Linear: no
  Newton (``newton_iterations`` 0), one factorization and one back-substitution per step.
* ``sneddon`` (VERIFICATION 3a) and ``inclined_crack`` (the same crack at 30°): level = a/h
  along the crack, h = a / level. Error ``opening``: the geometric mean over the crack positions
  of the relative L2 opening error away from the tips. Options ``newton_tolerance`` (residual and
  increment tolerance of the semi-smooth Newton solve), ``positions`` (5, as the test, or the
  centred crack alone). ``cells`` and ``unknowns`` are those of the first (centred) position;
  ``seconds`` sums all positions; ``newton_iterations`` lists the iterations per position.
  The crack ends open, where the problem is linear: Newton takes 2 iterations (the first opens
  the crack from the closed start, the second is exact) at every ``newton_tolerance``, so the
  tolerance changes no error (bitwise equal at a/h = 20, measured).

* ``compression_crack``: the crack at 20 deg to uniaxial compression with friction tan 30 deg
  (frictional slip, Phan et al. 2003; :func:`~refstate_dfm.verification.problems.solve_compression_crack`),
  level = a/h (2 level fracture cells without refinement), centred crack. Errors ``slip`` (tips'
  outer 10 % excluded) and ``slip_tips`` (all cells). Option ``tip_refinement``: the mesher's
  radical tip grading ratio (1.0: none, the case's default; the ``[mesh]`` default is 0.5 since
  issue 18; 0.05 measured in docs/verification.md).

``linear_solver`` everywhere: the direct backend of :mod:`refstate_dfm.solvers.linear`
(``"scipy"`` SuperLU, ``"pardiso"`` MKL; for the cracks also ``"auto"``, pardiso from 10^4
unknowns); the default is what the verification test uses. Levels stop at a/h = 40: the test's
``slow`` level 80 (63k cells, 5 positions) took 53 s, too much for a study of every option.
SuperLU solves the unscaled Biot matrix (1-norm condition ~1e20) with a relative error ~1e-5 in
p per step (pardiso ~1e-13; measured by one step of iterative refinement at h = 1 and 0.5 m):
far below Mandel's error with dt ∝ h, but not at level 40 with dt ∝ h².

``expected_order`` is the lower bound on the observed order that the verification tests assert
at the default options: Sneddon's 1.5 (``test_sneddon.py``, every level pair). For Mandel
``test_mandel`` asserts error levels only; its bound 0.8 is the one ``test_terzaghi`` asserts for
the same first-order O(h) + O(dt) consolidation problem with dt ∝ h (and is asserted by
``tests/test_verification_cases.py``).
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any

from ..solvers.linear import pardiso_available
from ..solvers.newton import NewtonOptions
from ..verification.analytic import mandel_constants
from ..verification.problems import OFFSETS, STAGES, compression_level, crack_level, mandel

MANDEL_HEIGHT = 10.0  # b (m)
MANDEL_DT = {"h": lambda h: 12.5 * h, "h2": lambda h: 6.25 * h**2, "fixed": lambda h: 25.0}


@dataclass(frozen=True)
class CaseSpec:
    """One verification case: its levels, options (name -> allowed values, first = default), the
    errors it reports and the observed order the verification tests assert per error."""

    name: str
    description: str
    levels: tuple[int, ...]
    options: dict[str, tuple]
    errors: tuple[str, ...]
    expected_order: dict[str, float]


# Newton tolerance: the test's default and the two ends (it changes no Sneddon error, see above)
_CRACK_OPTIONS = {"newton_tolerance": (1e-10, 1e-4, 1e-12),
                  "linear_solver": ("auto", "scipy", "pardiso"),
                  "positions": (len(OFFSETS), 1)}

CASES: dict[str, CaseSpec] = {
    "mandel": CaseSpec(
        "mandel", "Mandel's problem (VERIFICATION 1c): Biot, MPSA-W + MPFA, implicit Euler to t = 50 s; "
        "level = b/h", (5, 10, 20, 40),
        {"dt": ("h", "h2", "fixed"), "discretization": ("mpfa", "tpfa"),
         "linear_solver": ("scipy", "pardiso")},
        ("p", "u"), {"p": 0.8, "u": 0.8}),
    "sneddon": CaseSpec(
        "sneddon", "Sneddon's pressurized crack (VERIFICATION 3a), horizontal, contact on, "
        "5 crack positions; level = a/h", (5, 10, 20, 40),
        dict(_CRACK_OPTIONS), ("opening",), {"opening": 1.5}),
    "inclined_crack": CaseSpec(
        "inclined_crack", "Sneddon's crack inclined at 30 degrees (VERIFICATION 3a, frame invariance); "
        "level = a/h", (5, 10, 20, 40),
        dict(_CRACK_OPTIONS), ("opening",), {"opening": 1.5}),
    "compression_crack": CaseSpec(
        "compression_crack", "Inclined crack under compression (20 degrees, friction tan 30 degrees, slip); "
        "level = a/h", (10, 20, 40, 80, 160),
        {"tip_refinement": (1.0, 0.05), "linear_solver": ("auto", "scipy", "pardiso")},
        ("slip", "slip_tips"), {"slip": 0.6, "slip_tips": 0.6}),
}
_ANGLE = {"sneddon": 0.0, "inclined_crack": 30.0}


def resolve_options(name: str, level: int, **options: Any) -> dict[str, Any]:
    """Check ``name``, ``level`` and ``options`` against :data:`CASES`; the options with the
    defaults filled in. Raises ValueError naming the offending argument and the allowed values."""
    if name not in CASES:
        raise ValueError(f"case {name!r} is not one of {tuple(CASES)}")
    spec = CASES[name]
    if level not in spec.levels:
        raise ValueError(f"level {level!r} of case {name!r} is not one of {spec.levels}")
    for key, value in options.items():
        if key not in spec.options:
            raise ValueError(f"option {key!r} of case {name!r} is not one of {tuple(spec.options)}")
        if value not in spec.options[key]:
            raise ValueError(f"option {key}={value!r} of case {name!r} is not one of {spec.options[key]}")
    # the allowed value itself (e.g. 5 for 5.0)
    return {key: allowed[allowed.index(options[key])] if key in options else allowed[0]
            for key, allowed in spec.options.items()}


def run_case(name: str, level: int, **options: Any) -> dict:
    """Solve case ``name`` at ``level`` with ``options``; errors, sizes and stage timings.

    Keys: case, level, h, cells, unknowns, newton_iterations, errors (name -> relative error
    against the closed form), seconds (mesh, discretize, assemble, solve, other; other = total
    wall time of the solve minus the rest), options (resolved). One-time imports and the
    cached closed-form constants are done before the clock starts.
    """
    opts = resolve_options(name, level, **options)
    level = CASES[name].levels[CASES[name].levels.index(level)]
    # one-time process setup stays off the clock: pypardiso's import (its MKL lookup takes
    # 0.5-1 s) and the cached Mandel series roots
    if opts["linear_solver"] != "scipy":
        pardiso_available()
    if name == "mandel":
        mandel_constants()
    t0 = time.perf_counter()
    if name == "mandel":
        h = MANDEL_HEIGHT / level
        r = mandel(h, MANDEL_DT[opts["dt"]](h), flow=opts["discretization"], backend=opts["linear_solver"])
        cells, unknowns, iterations = r["grid"].num_cells, r["unknowns"], 0
        errors = {"p": r["p_error"], "u": r["u_error"]}
    elif name == "compression_crack":
        h = 1.0 / level  # a = 1
        r = compression_level(level, OFFSETS[:1], tip_refinement=opts["tip_refinement"],
                              newton=NewtonOptions(linear_solver=opts["linear_solver"]))
        first = r["runs"][0]
        cells, unknowns, iterations = first["cells"], first["unknowns"], [int(first["iterations"])]
        errors = {"slip": r["error"], "slip_tips": r["error_tips"]}
    else:
        h = 1.0 / level  # a = 1
        tol = opts["newton_tolerance"]
        newton = NewtonOptions(residual_tol=tol, increment_tol=tol, linear_solver=opts["linear_solver"])
        r = crack_level(level, _ANGLE[name], OFFSETS[:opts["positions"]], newton=newton)
        first = r["runs"][0]
        cells, unknowns = first["cells"], first["unknowns"]
        iterations = [int(x["iterations"]) for x in r["runs"]]
        errors = {"opening": r["error"]}
    total = time.perf_counter() - t0
    seconds = {k: float(r["seconds"][k]) for k in STAGES[:-1]}
    seconds["other"] = float(total - sum(seconds.values()))
    return {"case": name, "level": level, "h": float(h), "cells": int(cells), "unknowns": int(unknowns),
            "newton_iterations": iterations, "errors": {k: float(v) for k, v in errors.items()},
            "seconds": seconds, "options": opts}


def observed_orders(rows: list[dict], error: str) -> list[float]:
    """Observed orders log(e_i / e_{i+1}) / log(h_i / h_{i+1}) of ``error`` between successive
    levels (coarse to fine) of rows with the same case and options; groups in the order they
    first appear in ``rows``, their rates concatenated."""
    groups: dict[tuple, list[dict]] = {}
    for row in rows:
        if error not in row["errors"]:
            raise ValueError(f"error {error!r} is not one of {tuple(row['errors'])} (case {row['case']!r})")
        key = (row["case"], tuple(sorted((k, repr(v)) for k, v in row["options"].items())))
        groups.setdefault(key, []).append(row)
    rates = []
    for group in groups.values():
        group = sorted(group, key=lambda r: -r["h"])
        for a, b in zip(group, group[1:]):
            rates.append(math.log(a["errors"][error] / b["errors"][error]) / math.log(a["h"] / b["h"]))
    return rates
