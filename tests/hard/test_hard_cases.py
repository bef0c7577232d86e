"""Issue 9, item 1: one test per named hard case (VERIFICATION §5 and beyond).

Every case lives in the registry ``refstate_dfm.studies.hard_cases.CASES`` (scene, what it runs,
the solver feature that holds it, the expected outcome); ``run_hard_case`` runs and measures
it. A case either converges to a state that satisfies the contact conditions
(``check_contact_conditions``: finite, every condition below 1e-6 in t_char / u_char units)
or stops with its documented failure whose message names the cause. The report
``refstate-dfm study robustness`` runs the same registry. Run with ``-s`` to see the numbers
(initializer iterations, Newton iterations per step, cuts, flips, frozen cells, violation).
"""
from __future__ import annotations

import math

import pytest

from refstate_dfm.equations.contact_conditions import DEFAULT_TOL
from refstate_dfm.studies.hard_cases import CASES, HardCaseResult, run_hard_case


def run(name: str) -> HardCaseResult:
    """Run a case, print its measurements, and assert its expected outcome."""
    r = run_hard_case(name)
    print("\n" + r.line())
    if r.values:
        print(f"    {r.values}")
    case = CASES[name]
    assert r.as_expected, f"{name}: {'; '.join(r.notes)}"
    if case.expect.outcome == "converges":
        assert r.converged
        assert r.contact_violation is not None and math.isfinite(r.contact_violation)
        assert r.contact_violation <= DEFAULT_TOL, r.worst_cells
    else:
        assert not r.converged and r.error == case.expect.error
        assert case.expect.match is None or r.message  # the cause is named (regex checked by as_expected)
    return r


def test_every_registered_case_has_a_test() -> None:
    missing = [n for n in CASES if f"test_{n}" not in globals()]
    assert not missing, f"hard cases without a test function: {missing}"


def test_stick_slip_cycling() -> None:
    r = run("stick_slip_cycling")
    assert "cycling between contact states" in r.message


def test_stick_slip_cycling_unguarded() -> None:
    run("stick_slip_cycling_unguarded")


def test_c_scale_range() -> None:
    r = run("c_scale_range")
    assert r.values["max_difference"] <= 1e-6
    assert len(r.values["variants"]) == 3


def test_near_zero_normal_traction() -> None:
    r = run("near_zero_normal_traction")
    assert r.values["lambda_n_rel_error"] <= 1e-6


def test_zero_friction() -> None:
    r = run("zero_friction")
    assert r.values["max_lambda_t"] <= 1e-12


def test_zero_friction_through_going() -> None:
    run("zero_friction_through_going")


def test_floating_block() -> None:
    r = run("floating_block")
    assert r.values["floating_blocks"] == [1]


def test_floating_block_contact_off() -> None:
    run("floating_block_contact_off")


def test_residual_aperture_tiny() -> None:
    run("residual_aperture_tiny")


def test_small_angle_intersection() -> None:
    r = run("small_angle_intersection")
    print(f"    minimum mesh angle {r.min_angle_deg:.2f} deg")
    assert r.min_angle_deg is not None and r.min_angle_deg < 6.0


def test_stiffness_contrast_1e8() -> None:
    r = run("stiffness_contrast_1e8")
    assert r.values["shear_modulus_contrast"] >= 1e8 * (1 - 1e-12)


def test_permeability_contrast_1e8() -> None:
    r = run("permeability_contrast_1e8")
    assert r.values["permeability_contrast"] >= 1e8 * (1 - 1e-12)


def test_large_load_naive() -> None:
    run("large_load_naive")


def test_friction_schedule_jump() -> None:
    run("friction_schedule_jump")


def test_pseudo_time_step_range() -> None:
    r = run("pseudo_time_step_range")
    assert set(r.values["variants"]) == {"1 s", "1 year", "1000 years"}


def test_fracture_touching_boundary() -> None:
    r = run("fracture_touching_boundary")
    assert r.values["boundary_ends"] >= 1


def test_x_all_arms_slipping() -> None:
    r = run("x_all_arms_slipping")
    assert r.values["arm_cells"] and all(n > 0 for n in r.values["arm_cells"])


def test_unknown_case_is_named() -> None:
    with pytest.raises(KeyError, match="no_such_case"):
        run_hard_case("no_such_case")


def test_soft_zone_1e8() -> None:
    r = run("soft_zone_1e8")
    assert r.values["shear_modulus_contrast"] >= 1e8 * (1 - 1e-12)


def test_fractures_outside_box() -> None:
    run("fractures_outside_box")


def test_sweep_coarse_torque_defect() -> None:
    """Regression from the property sweep: a legitimate coarse-mesh torque defect of 1.6e-3."""
    r = run("sweep_coarse_torque_defect")
    assert 1e-3 < r.values["rigid_reaction"] <= 1e-2


def test_false_convergence_small_step() -> None:
    """Issue 14: no ``converged = True`` with a non-equilibrium X0; the stop names the residual."""
    r = run("false_convergence_small_step")
    assert "matrix_mass" in r.message  # where the state is not at rest


def test_open_dominated() -> None:
    """Failed with 'cycling' before the guard's release (solver.release_after), measured with
    pardiso: the frozen cells held Newton in an exact 10-iteration cycle in the first step."""
    r = run("open_dominated")
    assert r.values["open_cells"] >= 0.2 * r.values["fracture_cells"]
