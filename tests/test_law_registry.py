"""The law registry (issue 13): laws chosen by name, registered from Python, checked by FD, and
the equations calling them (a registered permeability law changes the fracture flux as it should)."""
from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

import refstate_dfm as rd
from refstate_dfm.ad import AdArray
from refstate_dfm.constitutive import QUANTITIES, LawCheckError, LawError, get_law, laws, unregister_law
from refstate_dfm.equations.flow import fracture_darcy_flux
from refstate_dfm.model import build
from refstate_dfm.scene import SceneError, load_scene_text
from scenes import channel

# One horizontal fracture across a 10 m x 2 m box, flow only (no gravity): a pressure drop of
# 1 MPa from left to right; matrix and interface nearly impermeable so the fracture carries the
# flow alone (steady state: dt = 1e12 s).
ONE_FRACTURE = channel("[[0.0, 1.0, 10.0, 1.0]]", "reference_aperture = 1e-4")


def eight_times_cubic(a_hydr, **kw):
    """8 a_hydr^2 / 12 (a test law)."""
    return a_hydr * a_hydr * (8.0 / 12.0)


def wrong_derivative(a_hydr, **kw):
    """a^2/12 with a planted derivative error (a/12 instead of a/6)."""
    if isinstance(a_hydr, AdArray):
        return a_hydr.apply(a_hydr.val ** 2 / 12.0, a_hydr.val / 12.0)
    return np.asarray(a_hydr) ** 2 / 12.0


@pytest.fixture
def registered():
    rd.register_law("fracture.permeability", "eight_cubic", eight_times_cubic, units="m^2")
    rd.register_law("fracture.permeability", "wrong_derivative", wrong_derivative)
    yield
    unregister_law("fracture.permeability", "eight_cubic")
    unregister_law("fracture.permeability", "wrong_derivative")


def steady_fracture_flux(overrides: dict) -> tuple[np.ndarray, dict]:
    model = build(load_scene_text(ONE_FRACTURE, overrides=overrides))
    res = model.solve_step(model.zero_reference(), 1e12)
    assert res.converged
    f = model.fields(model.zero_reference(), res.x)
    T = f["aperture_hydr"] * f["fracture_permeability"]
    q = fracture_darcy_flux(model.operators["flow"], model.fluid, f["fracture_pressure"], T)
    return np.asarray(q), f


def test_registered_law_changes_the_flux_as_it_should(registered) -> None:
    q1, f1 = steady_fracture_flux({})
    q8, f8 = steady_fracture_flux({"fracture.permeability_law": "eight_cubic"})
    inner = np.abs(q1) > 0.5 * np.abs(q1).max()
    # the matrix carries ~1e-24/1e-13 of the flow: the ratio is 8 to solver precision
    np.testing.assert_allclose(q8[inner] / q1[inner], 8.0, rtol=1e-8)
    np.testing.assert_allclose(f8["fracture_permeability"], 8.0 * f1["fracture_permeability"], rtol=1e-14)
    np.testing.assert_allclose(f1["fracture_permeability"], f1["aperture_hydr"] ** 2 / 12.0, rtol=1e-14)


def test_constant_law_reproduces_the_cubic_law() -> None:
    q1, f1 = steady_fracture_flux({})
    k = float((2e-4) ** 2 / 12.0)  # a_hydr = a_res + a_mech,0 = 2e-4 m (no mechanics)
    qc, fc = steady_fracture_flux({"fracture.permeability_law": "constant", "fracture.permeability": k})
    np.testing.assert_allclose(fc["fracture_permeability"], k, rtol=0)
    np.testing.assert_allclose(qc, q1, rtol=1e-12, atol=1e-12 * np.abs(q1).max())
    np.testing.assert_allclose(fc["fracture_pressure"], f1["fracture_pressure"], rtol=1e-12)


def test_check_law_catches_a_planted_derivative_error(registered) -> None:
    a = np.array([1e-5, 1e-4, 3e-4])
    rd.check_law("fracture.permeability", "cubic", a)
    rd.check_law("fracture.permeability", "eight_cubic", a)
    with pytest.raises(LawCheckError, match="wrong_derivative.*entry"):
        rd.check_law("fracture.permeability", "wrong_derivative", a)
    res = rd.check_law("fracture.permeability", "wrong_derivative", a, raise_error=False)
    np.testing.assert_allclose(res.ad / res.fd, 0.5, rtol=1e-6)  # exactly the planted factor
    with pytest.raises(LawCheckError, match="AdArray"):
        rd.check_law("fracture.permeability", lambda x: np.asarray(getattr(x, "val", x)) * 0.0, a)


@pytest.mark.parametrize("quantity, name, primary, kw, wrt", [
    ("fracture.aperture_mech", "linear", [-1e-4, 0.0, 2e-4], {"a_mech0": 1e-4}, None),
    ("fracture.gap", "hard", [-1e-3, 2e-3], {"g0": 1e-4, "dilation_angle": 0.1}, None),
    ("fracture.gap", "barton_bandis", [-1e-3, 2e-3], {"dilation_angle": 0.1, "traction_n": [1e6, 3e7],
                                                       "traction_n0": [2e6, 2e6], "normal_stiffness": 1e10,
                                                       "max_closure": 5e-4}, "traction_n"),
    ("fracture.aperture_hydr", "residual", [1e-5, 3e-4], {"a_res": 1e-4}, None),
    ("fracture.permeability", "cubic", [1e-4, 3e-4], {}, None),
    ("fluid.density", "exponential", [1e5, 3e7], {"rho_ref": 1000.0, "compressibility": 4e-10, "p_ref": 0.0},
     None),
    ("fluid.mobility", "constant_viscosity", [990.0, 1010.0], {"viscosity": 1e-3}, None),
    ("matrix.porosity", "biot", [1e-3, -2e-3], {"phi0": 0.01, "dp": np.zeros(2), "biot_modulus_inv": 1e-11,
                                                "volumes": np.ones(2)}, None),
])
def test_built_in_laws_pass_the_fd_check(quantity, name, primary, kw, wrt) -> None:
    kw = {k: (np.asarray(v, dtype=float) if isinstance(v, list) else v) for k, v in kw.items()}
    rd.check_law(quantity, name, np.asarray(primary, dtype=float), wrt=wrt, **kw)


def test_unknown_law_name_is_a_scene_error_listing_the_registered_names() -> None:
    with pytest.raises(SceneError, match=r"fracture\.permeability_law: unknown law 'quartic'.*\"constant\", \"cubic\""):
        load_scene_text(ONE_FRACTURE, overrides={"fracture.permeability_law": "quartic"})
    with pytest.raises(SceneError, match=r"fracture\.normal_law: unknown law 'soft'.*barton_bandis"):
        load_scene_text(ONE_FRACTURE, overrides={"fracture.normal_law": "soft"})
    with pytest.raises(LawError, match="registered"):
        get_law("fracture.permeability", "quartic")
    with pytest.raises(LawError, match="already registered"):
        rd.register_law("fracture.permeability", "cubic", eight_times_cubic)


def test_laws_lists_every_quantity_with_units_and_equation() -> None:
    rows = laws()
    assert {r["quantity"] for r in rows} == set(QUANTITIES)
    by = {(r["quantity"], r["name"]): r for r in rows}
    assert by[("fracture.permeability", "cubic")]["equation"] == "(2d)"
    assert by[("fracture.gap", "barton_bandis")]["units"] == "m"
    assert by[("fluid.density", "exponential")]["scene_key"] == "fluid.density_law"


def test_a_law_receives_only_the_keywords_it_declares() -> None:
    seen = {}

    def narrow(a_hydr, permeability):
        seen["kw"] = permeability
        return a_hydr * 0.0 + permeability

    rd.register_law("fracture.permeability", "narrow", narrow)
    try:
        q, f = steady_fracture_flux({"fracture.permeability_law": "narrow", "fracture.permeability": 3e-9})
        assert seen["kw"] == 3e-9
        np.testing.assert_allclose(f["fracture_permeability"], 3e-9)
    finally:
        unregister_law("fracture.permeability", "narrow")


def test_model_parameters_carry_the_law_keys() -> None:
    model = build(load_scene_text(ONE_FRACTURE, overrides={"fracture.normal_stiffness": 2e10,
                                                           "fracture.max_closure": 1e-3}))
    assert model.params.normal_stiffness == 2e10 and model.params.max_closure == 1e-3
    assert model.laws.names()["fracture.permeability"] == "cubic"
    p = replace(model.params, permeability=1.0)
    assert p.permeability == 1.0
