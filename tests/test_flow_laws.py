"""Fracture and fluid laws: reference values at s = s0, formulas and derivatives away from it."""
from __future__ import annotations

import numpy as np
import pytest

from refstate_dfm.ad import AdArray, assert_jacobian, variable
from refstate_dfm.constitutive.fluid import (
    Fluid,
    density,
    hydrostatic_pressure,
    mobility,
    pressure_from_potential,
    pressure_potential,
)
from refstate_dfm.constitutive.fracture import aperture_hydr, aperture_mech, gap, permeability_cubic

RNG = np.random.default_rng(7)
N = 6
JUMP0 = RNG.uniform(-1e-3, 1e-3, N)  # reference jumps [u0]
A0 = RNG.uniform(0.0, 2e-4, N)  # reference mechanical apertures
A_RES = 1e-4


# ------------------------------------------------------------------ fracture laws (2a)-(2d)
def test_aperture_mech_reference_and_formula() -> None:
    """(2a): a_mech = a_mech,0 at [u] = [u0]; slope 1 in the normal jump."""
    np.testing.assert_array_equal(aperture_mech(JUMP0, JUMP0, A0), A0)
    jump = JUMP0 + RNG.uniform(-5e-5, 5e-5, N)
    np.testing.assert_allclose(aperture_mech(jump, JUMP0, A0), A0 + jump - JUMP0, rtol=0, atol=1e-18)
    ad = aperture_mech(variable("j", jump), JUMP0, A0)
    np.testing.assert_array_equal(ad.block("j", N).diagonal(), np.ones(N))
    assert_jacobian(lambda v: aperture_mech(v["j"], JUMP0, A0), {"j": jump})


@pytest.mark.parametrize("theta", [0.0, 0.1, 0.5])
def test_gap_reference_formula_and_both_slip_directions(theta: float) -> None:
    """(2b): g = g0 at [u]_t = [u0]_t; g0 + tan(theta)|[u - u0]_t| otherwise, both signs."""
    g0 = RNG.uniform(0, 1e-4, N)
    np.testing.assert_array_equal(gap(JUMP0, JUMP0, g0, theta), g0)
    d = np.array([-3e-4, -1e-5, 2e-5, 4e-4, -7e-4, 1e-3])
    np.testing.assert_allclose(gap(JUMP0 + d, JUMP0, g0, theta), g0 + np.tan(theta) * np.abs(d), rtol=1e-14)
    ad = gap(variable("t", JUMP0 + d), JUMP0, g0, theta)
    np.testing.assert_allclose(ad.block("t", N).diagonal(), np.tan(theta) * np.sign(d), rtol=1e-14)
    assert_jacobian(lambda v: gap(v["t"], JUMP0, g0, theta), {"t": JUMP0 + d}, eps=1e-10)
    # kink convention at zero slip: derivative 0
    ad0 = gap(variable("t", JUMP0), JUMP0, g0, theta)
    np.testing.assert_array_equal(ad0.block("t", N).diagonal(), np.zeros(N))


def test_gap_vector_tangential_jump() -> None:
    """3D-ready: dim = 2 tangential components use the Euclidean norm."""
    d = np.random.default_rng(3).normal(size=2 * N) * 1e-4
    out = gap(d, np.zeros(2 * N), 0.0, 0.2, dim=2)
    np.testing.assert_allclose(out, np.tan(0.2) * np.linalg.norm(d.reshape(-1, 2), axis=1), rtol=1e-14)
    # the step must be small against |d| ~ 1e-4 (curvature of the norm)
    assert_jacobian(lambda v: gap(v["t"], np.zeros(2 * N), 0.0, 0.2, dim=2), {"t": d}, eps=1e-10)


def test_hydraulic_aperture_and_cubic_law() -> None:
    """(2c)-(2d): a_hydr = a_res + a_mech; kappa_f = a_hydr^2/12, derivative a_hydr/6."""
    a_mech = aperture_mech(JUMP0, JUMP0, A0)
    a0 = aperture_hydr(a_mech, A_RES)
    np.testing.assert_array_equal(a0, A_RES + A0)  # reference value a_hydr,0
    np.testing.assert_allclose(permeability_cubic(a0), a0**2 / 12, rtol=1e-15)
    jump = JUMP0 + RNG.uniform(0, 1e-4, N)

    def chain(v):
        return permeability_cubic(aperture_hydr(aperture_mech(v["j"], JUMP0, A0), A_RES))

    a = A_RES + A0 + jump - JUMP0
    ad = chain({"j": variable("j", jump)})
    np.testing.assert_allclose(ad.val, a**2 / 12, rtol=1e-14)
    np.testing.assert_allclose(ad.block("j", N).diagonal(), a / 6, rtol=1e-14)
    assert_jacobian(chain, {"j": jump}, rtol=1e-6, atol=1e-20)


# ------------------------------------------------------------------ fluid (3e)
FLUID = Fluid(density_ref=998.0, compressibility=4e-10, pressure_ref=1e5, viscosity=1e-3)


def test_density_reference_value_and_independence_of_p0() -> None:
    """(3e): rho(p_ref) = rho_ref; rho at an in-situ p0 != p_ref is *not* rho_ref."""
    assert density(1e5, 998.0, 4e-10, 1e5) == 998.0
    assert FLUID.density(np.array([1e5]))[0] == 998.0
    p0 = 3.0e7
    assert FLUID.density(p0) == pytest.approx(998.0 * np.exp(4e-10 * (p0 - 1e5)), rel=1e-15)
    assert FLUID.density(p0) > 998.0 * 1.01
    p = np.linspace(1e6, 5e7, 7)
    ad = FLUID.density(variable("p", p))
    np.testing.assert_allclose(ad.block("p", 7).diagonal(), 4e-10 * FLUID.density(p), rtol=1e-14)
    assert_jacobian(lambda v: FLUID.density(v["p"]) * 1e-3, {"p": p}, eps=1e-6)
    # incompressible: constant
    np.testing.assert_array_equal(density(p, 1000.0, 0.0, 0.0), np.full(7, 1000.0))


def test_mobility() -> None:
    np.testing.assert_allclose(mobility(np.array([1000.0, 998.0]), 1e-3), [1e6, 9.98e5], rtol=1e-15)
    p = np.array([1e6, 2e7])
    assert_jacobian(lambda v: FLUID.mobility(v["p"]) * 1e-6, {"p": p}, eps=1e-6)


@pytest.mark.parametrize("c", [0.0, 4e-10, 1e-7])
def test_pressure_potential(c: float) -> None:
    """psi(p_ref) = 0, dpsi/dp = 1/rho, inverse round trip, and the incompressible limit."""
    fl = Fluid(1000.0, c, 1e5, 1e-3)
    assert fl.potential(1e5) == 0.0
    p = np.linspace(1e5, 6e7, 9)
    ad = fl.potential(variable("p", p))
    np.testing.assert_allclose(ad.block("p", 9).diagonal(), 1.0 / fl.density(p), rtol=1e-14)
    np.testing.assert_allclose(fl.pressure(fl.potential(p)), p, rtol=1e-14)
    back = fl.pressure(ad)
    np.testing.assert_allclose(back.val, p, rtol=1e-14)
    np.testing.assert_allclose(back.block("p", 9).diagonal(), 1.0, rtol=1e-12)
    assert_jacobian(lambda v: fl.potential(v["p"]), {"p": p}, eps=1e-6)
    # small c tends to the incompressible potential
    small = Fluid(1000.0, 1e-15, 1e5, 1e-3).potential(p)
    np.testing.assert_allclose(small, (p - 1e5) / 1000.0, rtol=1e-7)
    if c > 0:  # near/beyond the largest potential: finite, continued linearly (C1)
        top = 0.999 / (c * 1000.0)
        vals = pressure_from_potential(np.array([top * (1 - 1e-9), top, 1.01 / (c * 1000.0)]), 1000.0, c, 1e5)
        assert np.all(np.isfinite(vals)) and vals[2] > vals[1] > vals[0] > 1e5
        slope = (vals[2] - vals[1]) / (1.01 / (c * 1000.0) - top)
        assert slope == pytest.approx(1000.0 * 1000.0, rel=1e-9)  # rho at the continuation point
    assert pressure_potential(2e5, 1000.0, 0.0, 1e5) == pytest.approx(100.0)


def test_hydrostatic_pressure_satisfies_dp_dy() -> None:
    """grad p = rho(p) g for the compressible profile through a datum."""
    fl = Fluid(1000.0, 1e-8, 0.0, 1e-3)  # strongly compressible to make the check sharp
    y = np.linspace(-4000.0, 0.0, 4001)
    pts = np.column_stack([np.zeros_like(y), y])
    p = hydrostatic_pressure(pts, fl, (0.0, -9.81), (0.0, 0.0), 1e5)
    assert p[-1] == pytest.approx(1e5, rel=1e-15)
    dpdy = np.gradient(p, y)
    rho = fl.density(p)
    np.testing.assert_allclose(dpdy[1:-1], -rho[1:-1] * 9.81, rtol=1e-6)
    assert p[0] > 1000.0 * 9.81 * 4000.0  # denser at depth than the incompressible column


def test_fluid_validation() -> None:
    with pytest.raises(ValueError):
        Fluid(density_ref=-1.0)
    with pytest.raises(ValueError):
        Fluid(viscosity=0.0)
    with pytest.raises(ValueError):
        Fluid(compressibility=-1e-9)


def test_laws_accept_plain_arrays_and_ad() -> None:
    """Every law returns the kind it was given (ndarray in, ndarray out; AdArray in, AdArray out)."""
    x = np.array([1e-4, 2e-4])
    assert isinstance(permeability_cubic(x), np.ndarray)
    assert isinstance(permeability_cubic(variable("a", x)), AdArray)
    assert isinstance(gap(x, 0.0, 0.0, 0.1), np.ndarray)
    assert isinstance(FLUID.density(x), np.ndarray)
    assert isinstance(FLUID.potential(variable("p", x)), AdArray)
