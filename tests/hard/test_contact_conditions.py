"""The contact-condition checker (``refstate_dfm.equations.contact_conditions``): every
condition is caught on a state crafted to violate it, and converged solves pass."""
from __future__ import annotations

from dataclasses import replace
from functools import cache

import numpy as np
import pytest

from refstate_dfm.equations.contact_conditions import (
    CONDITIONS,
    DEFAULT_TOL,
    REACTION_TOL,
    check_contact_conditions,
    evaluate_conditions,
)
from refstate_dfm.model import build
from refstate_dfm.scene import scene_from_dict
from refstate_dfm.studies.hard_cases import MECH, merge

# three cells (nondimensional): closed and stuck, closed and slipping (on the cone, slip along
# lambda_t), open (no traction, positive gap); friction 0.5
LAM_T = np.array([0.1, 0.5, 0.0])
LAM_N = np.array([-1.0, -1.0, 0.0])
GAP = np.array([0.0, 0.0, 0.3])
SLIP = np.array([0.0, 0.2, 0.05])
MU = 0.5


def violations(**change):
    a = {"lam_t": LAM_T.copy(), "lam_n": LAM_N.copy(), "gap": GAP.copy(), "slip": SLIP.copy()}
    for k, (i, v) in change.items():
        a[k][i] = v
    return evaluate_conditions(a["lam_t"], a["lam_n"], a["gap"], a["slip"], MU)


def test_valid_state_has_no_violation() -> None:
    v = violations()
    assert set(v) == set(CONDITIONS)
    assert all(np.all(x == 0.0) for x in v.values())


@pytest.mark.parametrize("change, condition, cell, value", [
    ({"lam_n": (2, 0.1)}, "normal_traction", 2, 0.1),          # tension on an open cell
    ({"gap": (0, -0.2)}, "gap", 0, 0.2),                        # interpenetration
    ({"gap": (0, 0.05)}, "complementarity", 0, 0.05),           # closed (compressed) and open at once
    ({"lam_t": (0, 0.7)}, "coulomb", 0, 0.2),                   # outside the cone (bound 0.5)
    ({"slip": (0, 0.01)}, "stick", 0, 0.01),                    # inside the cone but slipping
    ({"lam_t": (1, 0.3)}, "stick", 1, 0.2),                     # slipping below the cone
    ({"lam_t": (1, -0.5)}, "slip_direction", 1, 0.2),           # on the cone, against the slip
])
def test_each_violation_is_caught(change, condition, cell, value) -> None:
    v = violations(**change)
    assert v[condition][cell] == pytest.approx(value, rel=1e-12)
    others = [k for k in CONDITIONS if k != condition and np.any(v[k] > 0)]
    # only the cone/stick pair may trigger together (a traction against the slip is also below it)
    assert set(others) <= {"stick", "slip_direction", "coulomb"}


def test_friction_off_requires_zero_tangential_traction() -> None:
    v = evaluate_conditions(LAM_T, LAM_N, GAP, SLIP, MU, friction_on=False)
    np.testing.assert_allclose(v["coulomb"], np.abs(LAM_T))
    assert not np.any(v["stick"]) and not np.any(v["slip_direction"])


# ----------------------------------------------------------------------------- on a model
@cache
def slipping_model():
    """An X with friction 0.1 under shear: every fracture cell slips in the first step."""
    sc = scene_from_dict(merge(MECH, {"fractures": {"segments": [[2.0, 2.0, 8.0, 8.0], [2.0, 8.0, 8.0, 2.0]]},
                                      "fracture": {"friction": 0.1}, "loads": {"stress": [-1.0e6, -3.0e6, 0.0]}}))
    return build(sc)


def test_converged_newton_step_passes_with_slip() -> None:
    """The first step from the stress-free state: slip increments are nonzero, so the stick,
    cone and direction conditions are all active, and hold."""
    model = slipping_model()
    ref = model.zero_reference()
    res = model.solve_step(ref, model.scene.initialization.pseudo_time_step)
    chk = check_contact_conditions(model, ref, res.x)
    print(f"\nconverged step: max violation {chk.max_violation:.2e}, worst {chk.worst}")
    assert res.converged and chk.finite and chk.ok()
    assert np.count_nonzero(chk.states == 2) == model.mdg.fracture.num_cells  # all slip
    assert chk.max_violation <= 1e-9


def test_converged_initializer_passes_and_naive_too() -> None:
    model = slipping_model()
    init = model.initialize()
    chk = check_contact_conditions(model, init.reference)
    naive = model.initialize(method="naive")
    chk_naive = check_contact_conditions(model, naive.reference)
    print(f"\nfixed point {chk.max_violation:.2e}, naive {chk_naive.max_violation:.2e}")
    assert init.converged and naive.converged
    assert chk.ok() and chk_naive.ok()


def _mortar_offset(model, cell: int, local: tuple[float, float]) -> np.ndarray:
    """dx that moves side 2 of fracture cell ``cell`` by ``local`` = (t, n) components (m)."""
    fr = model.mdg.fracture
    dx = np.zeros(model.unknowns.total)
    sm = model.unknowns.slice("u_m")
    k = sm.start + 2 * (fr.num_cells + cell)
    dx[k:k + 2] = local[0] * fr.tangents[cell] + local[1] * fr.normals[cell]
    return dx


def test_crafted_model_states_are_caught() -> None:
    model = slipping_model()
    init = model.initialize()
    ref = init.reference
    c = model.params.c
    lam = ref.values["lambda"].reshape(-1, 2)
    stuck = int(np.argmax(-lam[:, 1]))
    # the jump the operator gives for the crafted offset (frame and side convention)
    dx = _mortar_offset(model, stuck, (0.0, -1e-3 / c))
    jump = (model.operators["mechanics"].jump @ model.unknowns.split(dx)["u_m"]).reshape(-1, 2)
    assert jump[stuck, 1] == pytest.approx(-1e-3 / c) and abs(jump[stuck, 0]) < 1e-18
    chk = check_contact_conditions(model, ref, dx)
    assert chk.violations["gap"][stuck] == pytest.approx(1e-3, rel=1e-9)
    assert not chk.ok() and chk.worst_cells()[0][0] == stuck and "gap" in chk.describe()
    # a slip increment on a cell inside the cone (shrink its traction first)
    lam2 = lam.copy()
    lam2[stuck, 0] *= 0.5
    ref2 = ref.updated({"lambda": (lam2 - lam).ravel()})
    chk = check_contact_conditions(model, ref2, _mortar_offset(model, stuck, (1e-3 / c, 0.0)))
    assert chk.violations["stick"][stuck] == pytest.approx(1e-3, rel=1e-6)
    # tension and a traction outside the cone, each also seen by the model's own rows
    for comp, value, cond in ((1, 1e-3, "normal_traction"), (0, 1.0, "coulomb")):
        bad = lam.copy()
        bad[stuck, comp] = value if comp == 1 else lam[stuck, 0] + np.sign(lam[stuck, 0]) * value
        chk = check_contact_conditions(model, ref.updated({"lambda": (bad - lam).ravel()}))
        assert chk.violations[cond][stuck] > 1e-4, cond
        assert (chk.violations["residual_normal"][stuck] + chk.violations["residual_tangential"][stuck]) > 1e-4
        assert not chk.ok()


def test_non_finite_state_is_caught() -> None:
    model = slipping_model()
    init = model.initialize()
    dx = np.zeros(model.unknowns.total)
    dx[model.unknowns.slice("lambda").start + 1] = np.nan
    chk = check_contact_conditions(model, init.reference, dx)
    assert not chk.finite and chk.max_violation == np.inf and not chk.ok()
    assert "lambda" in chk.nonfinite and "non-finite" in chk.describe()
    dx = np.zeros(model.unknowns.total)
    dx[0] = np.inf  # a matrix displacement
    chk = check_contact_conditions(model, init.reference, dx)
    assert not chk.ok() and "u" in chk.nonfinite


def test_scheduled_parameters_are_used() -> None:
    """A state on the cone for friction 0.1 violates the cone of friction 0.05."""
    model = slipping_model()
    init = model.initialize()
    assert check_contact_conditions(model, init.reference).ok()
    chk = check_contact_conditions(model, init.reference, params=replace(model.params, friction=0.05))
    assert chk.worst["coulomb"] > 0.01 and not chk.ok(DEFAULT_TOL)


def test_rigid_mode_reaction_is_checked() -> None:
    """Traction on all sides: the rigid-mode multipliers must not carry the load. A converged
    state has a reaction at the MPSA weak-symmetry defect; multipliers that push with a
    fraction of the load (what a state without equilibrium needs) are caught."""
    model = slipping_model()
    init = model.initialize()
    chk = check_contact_conditions(model, init.reference)
    print(f"\nrigid-mode reaction / load at the fixed point: {chk.rigid_reaction:.1e}")
    assert chk.rigid_reaction is not None and chk.rigid_reaction <= REACTION_TOL and chk.ok()
    dx = np.zeros(model.unknowns.total)
    dx[model.unknowns.slice("rigid").start] = 10.0  # an x-translation reaction, 2.5 % of the load
    bad = check_contact_conditions(model, init.reference, dx)
    assert bad.rigid_reaction > REACTION_TOL and not bad.ok() and "rigid-mode reaction" in bad.describe()
    assert bad.max_violation <= DEFAULT_TOL  # the contact conditions themselves still hold
