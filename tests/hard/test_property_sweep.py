"""Issue 9, item 2: a property-based sweep of the initializer over random small scenes.

Scenes (``hard_cases.sweep_tables``): a 100 m box at 3000–3100 m depth with gravity, 1–3
random segments (endpoints up to 10 m outside the box, so they are clipped; any angles,
0.5 m resolution), friction 0–1, lithostatic stress with a horizontal ratio 0.2–2, pore
pressure hydrostatic from the top of the box (datum −3000 m), from the surface (0 m) or
over-pressured (datum +1000 m); coarse mesh (8 m / 25 m).

Property: the fixed-point initializer either converges to a finite state that satisfies the
contact conditions (``check_contact_conditions``, 1e-6) with a rigid-mode reaction below
1e-3 of the load (an equilibrium, not a state held by the multipliers), or ends with one of the documented
failures, each with its cause in the message:

* initializer stops (``InitResult.converged = False``) with the Newton failure reason
  - ``cycling``: cells cycling between contact states, named with their state sequences;
  - ``max_iterations``: no convergence, with the residual history (and the flipping cells);
  - ``non_finite``: the equations where NaN/inf appeared, named;
  - ``singular``: the empty equations/unknowns or the rigid-mode / floating-block hint;
  or the initializer's own ``max_iterations`` ("without meeting the stopping rule");
* raises ``SceneError`` (naming the key, e.g. ``effects`` when every segment was dropped),
  ``NetworkError`` / ``MeshError`` / ``GridError`` (geometry, naming what is wrong) or
  ``MechanicsSetupError`` (naming the side or block).

Anything else (another exception, NaN, a "converged" state violating the conditions, a failure
without its cause) is a failure of the property; every one found becomes a named regression
case in the registry (``regression=True``) with its own test in ``test_hard_cases.py``.

``max_examples`` comes from ``REFSTATE_DFM_HYPOTHESIS_EXAMPLES`` (default 8 for CI);
``derandomize=True`` makes runs deterministic; no deadline, no example database.
"""
from __future__ import annotations

import math
import os
import re

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from refstate_dfm.equations.contact_conditions import DEFAULT_TOL, REACTION_TOL
from refstate_dfm.studies.hard_cases import HardCase, run_case, sweep_tables

EXAMPLES = int(os.environ.get("REFSTATE_DFM_HYPOTHESIS_EXAMPLES", "8"))

#: documented failures: (outcome, error) -> the regular expression that names the cause
DOCUMENTED = {
    ("stopped", "cycling"): r"cycling between contact states.*cell \d+: ",
    ("stopped", "max_iterations"): r"residual history|without meeting the stopping rule",
    ("stopped", "non_finite"): r"non-finite .* in ",
    # no static equilibrium (e.g. a through-going fracture with friction 0: the registry case
    # zero_friction_through_going): the initializer names the blocks and their polylines
    ("stopped", "no_equilibrium"): r"block \d+ \(bounded by polylines \[[\d, ]+\].*cannot be held",
    ("stopped", "singular"):
        r"singular Jacobian.*(empty equations|unknowns no equation|rigid-body mode|floating block)",
    ("raised", "SceneError"): r"^[\w.\[\]]+: |needs fractures",
    ("raised", "NetworkError"): r".",
    ("raised", "MeshError"): r".",
    ("raised", "GridError"): r".",
    ("raised", "MechanicsSetupError"): r"(blocks|boundary)",
}

coord_x = st.integers(-20, 220).map(lambda v: v / 2)  # -10 .. 110 m, 0.5 m steps
coord_y = st.integers(-6220, -5980).map(lambda v: v / 2)  # -3110 .. -2990 m
segment = st.tuples(coord_x, coord_y, coord_x, coord_y).filter(
    lambda s: math.hypot(s[2] - s[0], s[3] - s[1]) >= 2.0)
network = st.lists(segment, min_size=1, max_size=3)
friction = st.integers(0, 100).map(lambda v: v / 100)
ratio = st.integers(20, 200).map(lambda v: v / 100)
datum = st.sampled_from([-3000.0, 0.0, 1000.0])


def check_example(segments, mu: float, stress_ratio: float, p_datum: float) -> None:
    case = HardCase("sweep", "property-sweep example", "random", sweep_tables(segments, mu, stress_ratio, p_datum),
                    "none")
    r = run_case(case)
    print(f"\n[sweep] segments {segments}, friction {mu}, ratio {stress_ratio}, datum {p_datum}: "
          f"{r.outcome} ({r.error}), Newton {r.newton_iterations}, cuts {r.cuts}, flips {r.flips}, "
          f"violation {r.contact_violation}, rigid reaction {r.values.get('rigid_reaction')}, {r.seconds:.1f} s")
    if r.outcome == "converged":
        assert r.contact_violation is not None and r.contact_violation <= DEFAULT_TOL, (r.worst_cells, r.message)
        assert r.values.get("rigid_reaction", 0.0) <= REACTION_TOL, r.notes
        return
    key = (r.outcome, r.error)
    assert key in DOCUMENTED, f"undocumented failure {key}: {r.message}"
    assert re.search(DOCUMENTED[key], r.message), f"the message does not name the cause: {r.message}"


@settings(max_examples=EXAMPLES, derandomize=True, deadline=None, database=None, print_blob=True,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])
@given(network, friction, ratio, datum)
def test_initializer_converges_or_fails_by_name(segments, mu, stress_ratio, p_datum) -> None:
    check_example([list(s) for s in segments], mu, stress_ratio, p_datum)
