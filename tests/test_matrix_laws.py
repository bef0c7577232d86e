"""Matrix constitutive laws: formulas and reference-state behaviour (paper eqs. (3a)-(3d))."""
from __future__ import annotations

import numpy as np
import pytest

from refstate_dfm.ad import assert_jacobian, variable
from refstate_dfm.constitutive.matrix import (
    biot_modulus_inverse,
    drained_bulk_modulus,
    porosity,
    reference_porosity,
    reference_stress,
    total_stress,
)

RNG = np.random.default_rng(3)


def test_stress_equals_reference_at_reference_state() -> None:
    sigma0 = RNG.normal(size=(5, 3))
    np.testing.assert_array_equal(total_stress(sigma0, np.zeros((5, 3)), np.full(5, 0.8), np.zeros(5)), sigma0)


def test_stress_formula_away_from_reference() -> None:
    sigma0 = RNG.normal(size=(4, 3))
    ce = RNG.normal(size=(4, 3))
    dp = RNG.normal(size=4)
    s = total_stress(sigma0, ce, 0.7, dp)
    np.testing.assert_allclose(s[:, 0], sigma0[:, 0] + ce[:, 0] - 0.7 * dp)
    np.testing.assert_allclose(s[:, 1], sigma0[:, 1] + ce[:, 1] - 0.7 * dp)
    np.testing.assert_allclose(s[:, 2], sigma0[:, 2] + ce[:, 2])  # no pressure in shear
    np.testing.assert_allclose(reference_stress(ce, 1.0, dp)[:, :2], ce[:, :2] - dp[:, None])


def test_porosity_reference_value_formula_and_derivative() -> None:
    vol = RNG.uniform(1, 2, 6)
    phi0 = np.full(6, 0.0136)
    assert np.array_equal(porosity(phi0, np.zeros(6), np.zeros(6), 1e-11, vol), phi0)
    ad = np.array([0.1, -0.2, 0.0, 0.3, 0.05, 0.0]) * vol
    dp = RNG.normal(scale=1e6, size=6)
    np.testing.assert_allclose(porosity(phi0, ad, dp, 1e-11, vol), phi0 + ad / vol + 1e-11 * dp)

    def fun(v):
        return porosity(phi0, v["d"] * 0.5, v["p"], 2e-3, vol, consistency=v["p"] * 1e-2)

    assert_jacobian(fun, {"d": RNG.normal(size=6), "p": RNG.normal(size=6)})
    out = fun({"d": variable("d", np.zeros(6)), "p": variable("p", np.ones(6))})
    np.testing.assert_allclose(out.block("p", 6).diagonal(), 2e-3 + 1e-2 / vol)


def test_reference_porosity_from_reference_stress() -> None:
    mu, lam = 16.8e9, 19.73e9
    k = drained_bulk_modulus(mu, lam)
    sigma0 = np.array([[-2e7, -8e7, 0.0]])
    p0 = np.array([3e7])
    minv = biot_modulus_inverse(0.8, 0.0136, k)
    phi0 = reference_porosity(0.0136, 0.8, k, sigma0, p0, minv)
    assert phi0[0] == pytest.approx(0.0136 + 0.64 / k * (-1e8) + 3e7 * minv)
    # stress-free and zero pressure: the laboratory value
    assert reference_porosity(0.0136, 0.8, k, np.zeros((1, 3)), np.zeros(1), minv)[0] == 0.0136
    assert biot_modulus_inverse(1.0, 0.1, k) == 0.0  # alpha = 1: incompressible grains
