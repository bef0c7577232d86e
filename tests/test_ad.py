"""Forward AD: values, Jacobian blocks, kinks and the finite-difference checker."""
from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sps

from refstate_dfm.ad import AdArray, Diag, assert_jacobian, concatenate, fd_jacobian, variable
from refstate_dfm.ad import functions as af

RNG = np.random.default_rng(7)
OP = sps.random(5, 4, density=0.6, random_state=3, format="csr")


def smooth(v: dict[str, AdArray]) -> AdArray:
    x, y = v["x"], v["y"]
    a = OP @ (x * x + 2.0) - OP @ x.scale(np.arange(4.0))
    b = af.exp(y[:5] * 0.3) / (1.0 + y[:5] ** 2) + af.log(y[:5] ** 2 + 1.0)
    return concatenate([a * b + af.sqrt(y[:5] ** 2 + 1.0), (x - y[1:5]) / (x * x + 1.0)])


def test_smooth_expression_matches_fd() -> None:
    values = {"x": RNG.normal(size=4), "y": RNG.normal(size=6)}
    assert assert_jacobian(smooth, values) < 1e-6


def test_blocks_stay_diagonal_for_elementwise_ops() -> None:
    x = variable("x", np.array([1.0, 2.0, 3.0]))
    y = af.exp(x) * x + 3.0 * x
    assert isinstance(y.jac["x"], Diag)
    np.testing.assert_allclose(y.jac["x"].d, np.exp(x.val) * (1 + x.val) + 3.0)
    z = OP[:, :3] @ y
    assert sps.issparse(z.jac["x"])
    np.testing.assert_allclose(z.jac["x"].toarray(), OP[:, :3].toarray() * y.jac["x"].d[None, :])


@pytest.mark.parametrize("fun", [af.maximum, af.minimum])
def test_max_min_away_from_kinks(fun) -> None:
    a = RNG.normal(size=8)
    b = a + np.where(RNG.random(8) > 0.5, 0.3, -0.3)
    assert_jacobian(lambda v: fun(v["a"] * 2.0, v["b"] - 1.0 + 1.0), {"a": a / 2.0, "b": b})
    assert_jacobian(lambda v: fun(v["a"], 0.1), {"a": a})


def test_kink_branches_are_the_documented_ones() -> None:
    a, b = variable("a", np.zeros(2)), variable("b", np.zeros(2))
    # tie: first argument's derivative
    np.testing.assert_array_equal(af.maximum(a, b).block("a", 2).toarray(), np.eye(2))
    np.testing.assert_array_equal(af.maximum(a, b).block("b", 2).toarray(), 0.0)
    np.testing.assert_array_equal(af.minimum(b, a).block("b", 2).toarray(), np.eye(2))
    np.testing.assert_array_equal(af.maximum(a, 0.0).block("a", 2).toarray(), np.eye(2))
    np.testing.assert_array_equal(af.abs(a).block("a", 2).toarray(), 0.0)
    np.testing.assert_array_equal(af.norm(a, 2).block("a", 2).toarray(), 0.0)
    np.testing.assert_array_equal(af.heaviside(a), [0.0, 0.0])


def test_norm_and_abs() -> None:
    x = RNG.normal(size=6)
    assert_jacobian(lambda v: af.norm(v["x"], 2) * af.abs(v["x"][::2]), {"x": x})
    np.testing.assert_allclose(af.norm(variable("x", x), 3).val, np.linalg.norm(x.reshape(-1, 3), axis=1))


def test_checker_detects_a_wrong_jacobian() -> None:
    def wrong(v):
        x = v["x"]
        out = x * x
        out.jac["x"] = Diag(np.ones(x.val.size))  # wrong derivative
        return out

    with pytest.raises(AssertionError, match="Jacobian mismatch"):
        assert_jacobian(wrong, {"x": np.array([1.0, 2.0])})


def test_fd_shapes_and_constant_operands() -> None:
    jac, fd = fd_jacobian(lambda v: 2.0 - v["x"] * np.array([1.0, 2.0]), {"x": np.ones(2)})
    np.testing.assert_allclose(jac, -np.diag([1.0, 2.0]))
    np.testing.assert_allclose(fd, jac, atol=1e-8)
