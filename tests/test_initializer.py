"""Fixed-point initializer (paper Algorithm 1): consistency, the aperture property, naive bias,
schedules, stopping rule and bad input (VERIFICATION §4; issue: initializer)."""
from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from refstate_dfm.initialization.fixed_point import InitializationError, initialize
from refstate_dfm.model import build
from refstate_dfm.scene import SceneError, load_scene_text

BASE = """
[domain]
box = [0.0, -3100.0, 100.0, -3000.0]
{fractures}
[mesh]
h_fracture = {hf}
h_far = 15.0
[loads]
hydrostatic_datum = -3000.0
{extra}
"""
FRACTURES = "[fractures]\nsegments = [[30.0, -3060.0, 70.0, -3040.0], [50.0, -3072.0, 52.0, -3028.0]]"


def scene(fractures: str = FRACTURES, hf: float = 4.0, extra: str = ""):
    return load_scene_text(BASE.format(fractures=fractures, hf=hf, extra=extra))


@pytest.fixture(scope="module")
def fractured():
    model = build(scene())
    return model, model.initialize()


@pytest.fixture(scope="module")
def unfractured():
    model = build(scene(fractures=""))
    return model, model.initialize()


@pytest.mark.parametrize("case", ["unfractured", "fractured"])
def test_forward_run_from_x0_stays_at_rest(case, request) -> None:
    """VERIFICATION §4: unchanged loads, started from X0: no motion, no flux, no state change."""
    model, init = request.getfixturevalue(case)
    assert init.converged, init.stop_reason
    run = model.run(init.reference, end_time=5 * 86400.0, time_step=86400.0)
    x0 = model.state_values(init.reference)
    final = model.state_values(run.reference, run.final.dx)
    du = np.abs(final["u"] - x0["u"]).max() / np.abs(x0["u"]).max()
    dp = np.abs(final["p"] - x0["p"]).max() / np.abs(x0["p"]).max()
    q = model.darcy_flux(run.reference, run.final.dx)
    scale = model.fluid.density_ref * 9.81 * model.scene.rock.permeability * model.mdg.matrix.face_areas.max()
    print(f"\n[{case}] du/u0 {du:.1e}, dp/p0 {dp:.1e}, max |q| / (rho g K |f|) {np.abs(q).max() / scale:.1e}, "
          f"Newton per step {[s.newton_iterations for s in run.states]}")
    assert du <= 1e-8 and dp <= 1e-8
    assert np.abs(q).max() <= 1e-10 * scale
    assert all(s.newton_iterations <= 1 for s in run.states)
    if model.contact:
        f0 = model.fields(init.reference)
        f1 = model.fields(run.reference, run.final.dx)
        np.testing.assert_array_equal(f0["contact_state"] > 0, f1["contact_state"] > 0)


def test_fixed_point_aperture_property_and_naive_bias(fractured) -> None:
    """With a_mech,0 = 0 the fixed point has a_mech = 0 and a_hydr = a_res on every fracture
    cell; the naive method (laws around the stress-free state) does not."""
    model, init = fractured
    f = model.fields(init.reference)
    a_res = model.scene.fracture.residual_aperture
    assert np.all(f["aperture_mech"] == 0.0)
    np.testing.assert_array_equal(f["aperture_hydr"], a_res)
    naive = model.initialize(method="naive")
    assert naive.converged, naive.stop_reason
    fn = model.fields(naive.reference)
    phi_ref = model.scene.rock.porosity
    print(f"\nfixed point: a_mech 0, a_hydr {a_res}; naive: a_mech min/median/max "
          f"{fn['aperture_mech'].min():.2e}/{np.median(fn['aperture_mech']):.2e}/{fn['aperture_mech'].max():.2e}, "
          f"porosity {fn['porosity'].min():.5f}-{fn['porosity'].max():.5f} (field value {phi_ref}), "
          f"{len(naive.history)} steps")
    # the naive state is compacted from the stress-free configuration: the porosity is biased
    assert np.abs(fn["porosity"] - phi_ref).max() > 1e-4
    np.testing.assert_allclose(f["porosity"], phi_ref, rtol=0, atol=1e-15)


def test_history_and_stopping_rule(fractured) -> None:
    model, init = fractured
    h = init.history
    print("\n" + "\n".join(f"it {r.iteration}: increment {r.increment_norm:.2e}, Newton {r.newton_iterations}, "
                           f"open/stick/slip {r.open}/{r.stick}/{r.slip}, changed {r.changed}" for r in h))
    assert init.stop_reason == "converged"
    last = h[-1]
    assert last.increment_norm < model.scene.initialization.tolerance and last.newton_iterations <= 1
    assert h[-1].changed == 0 and h[-2].changed == 0
    assert set(last.increment_norms) == set(model.unknowns.names)
    s = init.summary()
    assert s["converged"] and len(s["iterations"]) == len(h)


def test_improved_first_guess_on_and_off() -> None:
    """Remark 4: the hydrostatic first guess with a decoupled first mechanics step."""
    model = build(scene())
    on = model.initialize(improved_first_guess=True)
    off = model.initialize(improved_first_guess=False)
    newton_on = sum(r.newton_iterations for r in on.history)
    newton_off = sum(r.newton_iterations for r in off.history)
    print(f"\nfirst guess on: {len(on.history)} iterations, {newton_on} Newton; "
          f"off: {len(off.history)} iterations, {newton_off} Newton ({off.stop_reason})")
    assert on.converged
    assert newton_on <= newton_off or not off.converged


def test_friction_schedule_is_applied_and_reported() -> None:
    """Remark 5: friction 0.0 for three iterations, then 0.6 (the last value holds)."""
    model = build(scene(extra='[initialization.schedule]\n"fracture.friction" = [0.0, 0.0, 0.0, 0.6]'))
    init = model.initialize()
    used = [r.parameters["fracture.friction"] for r in init.history]
    print(f"\nscheduled friction per iteration {used}; states {[(r.open, r.stick, r.slip) for r in init.history]}")
    assert used[:4] == [0.0, 0.0, 0.0, 0.6] and all(v == 0.6 for v in used[3:])
    assert init.converged and len(init.history) >= 5  # the rule is only checked after the schedule
    assert init.summary()["schedule"] == {"fracture.friction": [0.0, 0.0, 0.0, 0.6]}
    # with zero friction the fractures slip in the first iterations
    assert init.history[0].slip + init.history[1].slip > 0


def test_bad_initializer_input_is_named() -> None:
    with pytest.raises(SceneError, match="initialization.schedule"):
        scene(extra='[initialization.schedule]\n"rock.colour" = [1.0, 2.0]')
    with pytest.raises(SceneError, match="initialization.schedule"):
        scene(extra='[initialization.schedule]\n"fracture.friction" = ["a", "b"]')
    with pytest.raises(SceneError, match="max_iterations"):
        scene(extra="[initialization]\nmax_iterations = 0")
    model = build(scene(fractures="", hf=10.0))
    with pytest.raises(InitializationError, match="fracture.colour"):
        initialize(model, schedule={"fracture.colour": (1.0,)})
    with pytest.raises(InitializationError, match="max_iterations"):
        initialize(model, max_iterations=0)


def test_non_convergence_is_reported_and_cli_exits_nonzero(tmp_path) -> None:
    """One iteration cannot meet the rule (the first-guess step is never eligible)."""
    model = build(scene(fractures="", hf=10.0))
    init = model.initialize(max_iterations=1)
    assert not init.converged and init.stop_reason.startswith("max_iterations") and len(init.history) == 1
    path = tmp_path / "s.toml"
    path.write_text(BASE.format(fractures="", hf=10.0, extra="[initialization]\nmax_iterations = 1"))
    r = subprocess.run([sys.executable, "-m", "refstate_dfm", "init", str(path), "--json", "--out",
                        str(tmp_path / "out")], capture_output=True, text=True, timeout=600)
    assert r.returncode == 1
    s = json.loads(r.stdout)
    assert s["converged"] is False and s["stop_reason"].startswith("max_iterations")
    assert (tmp_path / "out" / "summary.json").exists()


def test_cli_init_json_summary(tmp_path) -> None:
    path = tmp_path / "s.toml"
    path.write_text(BASE.format(fractures=FRACTURES, hf=6.0, extra=""))
    r = subprocess.run([sys.executable, "-m", "refstate_dfm", "init", str(path), "--json", "--out",
                        str(tmp_path / "out")], capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    s = json.loads(r.stdout)
    for key in ("version", "scene", "mesh", "dofs", "effects", "converged", "stop_reason", "iterations",
                "timings", "fracture", "matrix", "files"):
        assert key in s
    assert set(s["dofs"]) == {"u", "u_m", "lambda", "p", "p_f", "v_m", "rigid", "total"}
    assert {"mesh", "discretize", "assemble", "solve", "total"} <= set(s["timings"])
    assert s["fracture"]["aperture_mech"]["max"] == 0.0
    assert {"matrix.vtu", "fractures.vtu", "summary.json", "initializer.png"} <= set(s["files"])


def test_salt_cove_coarse_converges_with_the_aperture_property(tmp_path) -> None:
    """A coarse Salt Cove (4 m at the fractures, 60 m far away): converges, a_mech = 0."""
    import refstate_dfm as rd
    from refstate_dfm.cli import demo_scene

    sc, network = demo_scene({"mesh.h_fracture": 4.0, "mesh.h_far": 60.0})
    assert network == "salt_cove"
    model = rd.build(sc)
    init = model.initialize()
    f = model.fields(init.reference)
    print(f"\nSalt Cove 4 m/60 m: {model.dofs()}, iterations "
          f"{[(r.newton_iterations, r.open, r.stick, r.slip) for r in init.history]}")
    assert init.converged, init.stop_reason
    assert np.all(f["aperture_mech"] == 0.0)
    np.testing.assert_array_equal(f["aperture_hydr"], sc.fracture.residual_aperture)
    assert np.all(f["traction"][:, 1] < 0)  # every fracture closed in compression


def test_reference_porosity_from_the_reference_stress() -> None:
    """rock.reference_porosity = "stress": phi0 = phi_ref + alpha^2/K_dr tr(sigma0) + p0/M (eq. 3d)
    with sigma0, p0 of the reconstructed X0; "given" keeps the field value."""
    from refstate_dfm.constitutive.matrix import drained_bulk_modulus

    model = build(scene(extra="[rock]\nreference_porosity = \"stress\"\nbiot_alpha = 0.8"))
    init = model.initialize()
    assert init.converged, init.stop_reason
    f = model.fields(init.reference)
    r = model.scene.rock
    k = drained_bulk_modulus(r.shear_modulus, r.lame_lambda)
    expected = r.porosity + r.biot_alpha**2 / k * (f["stress"][:, 0] + f["stress"][:, 1]) + f["pressure"] * model.minv
    np.testing.assert_allclose(f["porosity"], expected, rtol=1e-12)
    print(f"\nphi0 from sigma0: {f['porosity'].min():.5f}-{f['porosity'].max():.5f} (stress-free {r.porosity})")
    assert f["porosity"].max() < r.porosity  # compressive sigma0 closes pores
