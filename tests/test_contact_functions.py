"""Contact complementarity functions: regimes, kinks and finite-difference Jacobians."""
from __future__ import annotations

import numpy as np
import pytest

from refstate_dfm.ad import assert_jacobian, variable
from refstate_dfm.constitutive.contact import (
    OPEN,
    SLIP,
    STICK,
    contact_state,
    friction_bound,
    normal_complementarity,
    tangential_complementarity,
    tangential_return_map,
)

C = 40.0
MU = np.array([0.6, 0.6, 0.6])


def cn(v):
    return normal_complementarity(v["ln"], v["jn"], 0.01 + 0.1 * v["jt"] * v["jt"], C)


def ct(v):
    return tangential_complementarity(v["lt"], v["dt"], v["ln"], MU, C)


def rm(v):
    return tangential_return_map(v["lt"], v["dt"], v["ln"], MU, C)


# (lambda_n, jump_n) well inside each normal regime; the kink is at -ln = c (jn - g)
NORMAL = {
    "closed": dict(ln=np.array([-1.0, -2.0, -0.5]), jn=np.array([0.0, 0.005, 0.01])),
    "open": dict(ln=np.array([0.0, 0.1, -1e-3]), jn=np.array([0.2, 0.5, 0.05])),
}
# (lambda_t, slip increment, lambda_n): stick |tau| < b, slip |tau| > b, open b = 0
TANGENTIAL = {
    "stick": dict(lt=np.array([0.1, -0.2, 0.0]), dt=np.array([0.0, 1e-3, -1e-3]), ln=np.array([-1.0, -1.0, -2.0])),
    "slip": dict(lt=np.array([0.5, -0.5, 0.3]), dt=np.array([0.02, -0.01, 0.05]), ln=np.array([-1.0, -1.0, -0.5])),
    "open": dict(lt=np.array([0.1, 0.0, -0.3]), dt=np.array([0.1, 0.0, 0.2]), ln=np.array([0.5, 1.0, 0.1])),
}


@pytest.mark.parametrize("regime", sorted(NORMAL))
def test_normal_jacobian(regime: str) -> None:
    v = dict(NORMAL[regime], jt=np.array([0.0, 0.01, -0.02]))
    assert_jacobian(cn, v)


@pytest.mark.parametrize("regime", sorted(TANGENTIAL))
@pytest.mark.parametrize("fun", [ct, rm])
def test_tangential_jacobian(regime: str, fun) -> None:
    assert_jacobian(fun, TANGENTIAL[regime])


@pytest.mark.parametrize("side", [-1.0, 1.0])
def test_jacobians_just_off_each_kink(side: float) -> None:
    # normal kink: -ln - c (jn - g) = side * 1e-4; FD steps (c * 1e-7 = 4e-6) stay on one branch
    jn = np.array([0.01, 0.02, 0.03])
    g = 0.01
    ln = -C * (jn - g) - side * 1e-4
    assert_jacobian(lambda v: normal_complementarity(v["ln"], v["jn"], g, C), dict(ln=ln, jn=jn))
    # tangential kink |tau| = b (stick/slip)
    lnt = np.array([-1.0, -1.5, -2.0])
    b = -MU * lnt
    dt = np.array([1e-3, 2e-3, -1e-3])
    lt = np.sign(dt) * b * (1 + side * 1e-4) - C * dt
    assert_jacobian(ct, dict(lt=lt, dt=dt, ln=lnt))  # steps c*eps = 4e-6 stay on the branch


def test_regimes_reduce_to_the_right_equations() -> None:
    # closed: C_n = 0 exactly when jump_n = gap
    ln, g = variable("ln", np.array([-1.0])), 0.02
    assert normal_complementarity(ln, variable("jn", np.array([0.02])), g, C).val[0] == pytest.approx(0.0)
    # open: C_n = lambda_n
    assert normal_complementarity(variable("ln", np.array([0.3])), variable("jn", np.array([1.0])), g, C).val[0] == 0.3
    # slip: C_t = 0 when lambda_t = b tau/|tau|
    lnv = variable("ln", np.array([-1.0]))
    dt = variable("dt", np.array([0.05]))
    b = 0.6
    tau_sign = 1.0
    lt = variable("lt", np.array([b * tau_sign]))
    assert tangential_complementarity(lt, dt, lnv, np.array([0.6]), C).val[0] == pytest.approx(0.0, abs=1e-14)
    assert tangential_return_map(lt, dt, lnv, np.array([0.6]), C).val[0] == pytest.approx(0.0, abs=1e-14)
    # stick: C_t is proportional to the slip increment
    lt = variable("lt", np.array([0.1]))
    r0 = tangential_complementarity(lt, variable("dt", np.array([0.0])), lnv, np.array([0.6]), C).val[0]
    assert r0 == pytest.approx(0.0, abs=1e-14)
    # open tangential: C_t = lambda_t
    r = tangential_complementarity(variable("lt", np.array([0.2])), dt, variable("ln", np.array([0.1])),
                                   np.array([0.6]), C)
    assert r.val[0] == pytest.approx(0.2)


def test_tie_branches_are_closed_and_stick() -> None:
    # on the normal kink the derivative is the closed branch: d/d jn = -c... C_n = -c (jn - g)
    ln = variable("ln", np.array([0.0]))
    jn = variable("jn", np.array([0.0]))
    r = normal_complementarity(ln, jn, 0.0, C)
    assert r.block("jn", 1).toarray()[0, 0] == -C and r.block("ln", 1).toarray()[0, 0] == 0.0
    # on the stick/slip kink max(b, |tau|) takes b (stick)
    lnv = variable("ln", np.array([-1.0]))
    lt = variable("lt", np.array([0.6]))
    dtv = variable("dt", np.array([0.0]))
    r = tangential_complementarity(lt, dtv, lnv, np.array([0.6]), C)
    np.testing.assert_allclose(r.block("dt", 1).toarray(), [[0.6 * C]])


def test_state_classification_and_bound() -> None:
    ln = np.array([0.0, -1.0, -1.0, -1.0])
    lt = np.array([0.0, 0.1, 0.6, 0.6])
    dt = np.array([0.0, 0.0, 1e-3, 0.0])
    np.testing.assert_array_equal(contact_state(ln, lt, dt, np.full(4, 0.6)), [OPEN, STICK, SLIP, STICK])
    b = friction_bound(variable("ln", ln), np.full(4, 0.6))
    np.testing.assert_allclose(b.val, [0.0, 0.6, 0.6, 0.6])
