"""DofMap and equation stacking."""
from __future__ import annotations

import numpy as np
import pytest

from refstate_dfm.equations.dofs import DofMap, stack


def test_split_join_describe() -> None:
    d = DofMap.from_dict({"u": 6, "p": 3}, {"u": 2})
    x = np.arange(9.0)
    parts = d.split(x)
    np.testing.assert_array_equal(parts["p"], [6, 7, 8])
    np.testing.assert_array_equal(d.join(parts), x)
    assert d.describe([5, 7]) == "u[cell 2, component 1], p[cell 1]"
    assert d.as_dict() == {"u": 6, "p": 3, "total": 9}
    with pytest.raises(ValueError, match="does not match"):
        d.split(np.zeros(4))
    with pytest.raises(KeyError, match="missing"):
        d.join({"u": np.zeros(6)})


def test_stack_builds_the_global_jacobian() -> None:
    unk = DofMap.from_dict({"a": 2, "b": 1})
    eqs = DofMap.from_dict({"e1": 2, "e2": 1})
    x = np.array([1.0, 2.0, 3.0])
    v = unk.ad_variables(x)
    r, jac = stack({"e1": v["a"] * v["a"], "e2": v["b"] * 2.0 + v["a"][:1]}, eqs, unk)
    np.testing.assert_allclose(r, [1.0, 4.0, 7.0])
    np.testing.assert_allclose(jac.toarray(), [[2, 0, 0], [0, 4, 0], [1, 0, 2]])
    with pytest.raises(ValueError, match="expected 1"):
        stack({"e1": v["a"], "e2": v["a"]}, eqs, unk)
