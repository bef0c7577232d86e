"""Execute the geothermal Salt Cove notebook (examples/salt_cove_thermal.py) at the coarse resolution and
check the physics numbers it writes to results.json.

As in tests/test_notebook.py, the jupytext percent file is converted in memory and executed with nbclient
on the ``python3`` kernel; without that kernel spec it runs as a script in a subprocess
(``runpy.run_path``). The working directory is a temporary folder (not ``examples/``). Under nbclient the
notebook finds the packaged ``refstate_dfm/scenes/salt_cove_thermal.toml``, as a script the one next to
the file. About two minutes on two cores (thermal X0 ~20 s, thermal run ~35 s, isothermal twin ~20-35 s).

The assertions check the physically expected direction. Their margins are set from the measured coarse
values (quoted at each assertion, 20 727 unknowns). They are not equalities with the measured numbers,
except for the at-rest run, which is exact by construction. The notebook runs with
``OPENBLAS_NUM_THREADS=1``. With threaded BLAS the initializer's X0 differs between runs in the last
digits (contact tractions by ~1 kPa). The injection amplifies that near the well: two outcomes were
measured, t_n change at the well +5.85 or +6.98 MPa. Single-threaded runs are bitwise reproducible and
give the first. The margins hold for both.
"""
from __future__ import annotations

import importlib.resources
import json
from pathlib import Path

import pytest

from notebooks import execute_notebook, find_scene_cell

REPO = Path(__file__).resolve().parents[1]
NOTEBOOK = REPO / "examples" / "salt_cove_thermal.py"
FIGURES = ("history.png", "T0.png", "cooled_region.png", "fracture_temperature.png", "traction_change.png",
           "traction_change_difference.png", "slip_tendency.png", "slip_tendency_difference.png",
           "contact_states.png", "apertures_over_time.png", "aperture_change.png")


def _execute(out_dir: Path, data_dir: Path, cwd: Path) -> str:
    """Run the notebook with the working directory ``cwd``; return which runner was used."""
    env = {"SALT_COVE_OUT": str(out_dir), "SALT_COVE_RESOLUTION": "coarse", "REFSTATE_DFM_DATA": str(data_dir),
           "MPLBACKEND": "Agg", "OPENBLAS_NUM_THREADS": "1"}  # reproducible (module docstring)
    return execute_notebook(NOTEBOOK, env, cwd, timeout=900)


@pytest.fixture(scope="module")
def results(tmp_path_factory, data_dir):
    out = tmp_path_factory.mktemp("salt_cove_thermal")
    runner = _execute(out, data_dir, cwd=tmp_path_factory.mktemp("salt_cove_thermal_cwd"))
    res = json.loads((out / "results.json").read_text())
    res["_runner"] = runner
    res["_out"] = str(out)
    return res


def test_files_written(results):
    out = Path(results["_out"])
    for name in FIGURES:
        assert (out / name).stat().st_size > 1000, name
    assert results["resolution"] == "coarse"
    assert results["scene"] == "salt_cove_thermal.toml"
    for key in ("build", "initialize", "rest", "run_thermal", "initialize_isothermal", "run_isothermal"):
        assert results["wall_seconds"][key] > 0.0, key


def test_reference_state_holds_the_geotherm(results):
    init = results["initialize"]
    assert init["converged"] and init["stop_reason"] == "converged", init
    assert init["iterations"] <= 30  # the scene's max_iterations (measured: 10)
    top, bottom = results["geotherm_top"], results["geotherm_bottom"]
    assert top == pytest.approx(402.15) and bottom == pytest.approx(440.15)
    # cell centres lie inside the block: T0 within the geotherm's range, spanning most of it
    # (measured 402.69 - 439.67 K)
    assert top < results["T0_min"] < top + 2.0
    assert bottom - 2.0 < results["T0_max"] < bottom
    # the steady T0 is the linear geotherm up to the flux jump across the apertures (measured 7.0e-5 K)
    assert results["T0_geotherm_deviation"] < 1e-3
    assert results["T0_fracture_geotherm_deviation"] < 1e-3
    assert results["dofs"]["T"] > 0 and results["dofs"]["T_f"] > 0
    assert results["twin"]["initialize_iterations"] <= 30


def test_at_rest_exactly(results):
    rest = results["rest"]
    assert rest["days"] >= 365.0
    assert rest["newton_iterations"] and all(n == 0 for n in rest["newton_iterations"]), rest
    assert rest["max_dx"] == 0.0
    assert rest["max_dT"] == 0.0 and rest["max_dp"] == 0.0 and rest["max_du"] == 0.0


def test_cooling_at_the_well(results):
    c = results["cooling"]
    t_inj, t0 = c["injection_temperature"], c["T0_well"]
    assert t_inj == pytest.approx(293.15)
    tf = c["Tf_well"]
    # well below T0 (measured 148.0 -> 95.0 degC after 90 days: -53 K), above the injection temperature
    # (no undershoot of the upwind scheme; measured 75 K above it)
    assert tf[-1] < t0 - 20.0
    assert tf[-1] > t_inj + 20.0
    # constant cold injection: the well keeps cooling (measured monotone, 117.4 ... 95.0 degC)
    assert all(b < a for a, b in zip(tf, tf[1:])), tf
    assert c["Tf_min_end"] <= tf[-1] + 1e-9 and c["Tf_min_end"] > t_inj  # the coldest cell is the well's
    assert c["T_min_end"] > t_inj  # the matrix too (measured 106.4 degC)
    assert c["T_max_end"] <= results["geotherm_bottom"] + 1e-6  # no heating anywhere
    # the cooled region is local: after 90 days it reaches about 10 m (measured 10.4 m, 49 fracture cells)
    assert 0 < c["cooled_fracture_cells"] < 200
    assert c["cooled_fracture_extent"] < 50.0
    # the contraction is a tensile thermal stress (measured up to +39 MPa in the cooled cells)
    assert c["thermal_stress_max_end"] > 10e6


def test_twin_is_matched_in_pressure(results):
    """The twin uses the in-situ fluid, so both runs pressurize the network alike (measured at the
    well after 90 days: 8.133 vs 8.161 MPa, 0.3 %). The traction difference is then the thermal stress."""
    th, iso = results["apertures"]["thermal"], results["apertures"]["isothermal"]
    assert th["dp_well"][-1] > 1e6 and iso["dp_well"][-1] > 1e6
    assert th["dp_well"][-1] == pytest.approx(iso["dp_well"][-1], rel=0.05)
    assert results["twin"]["viscosity"] < 0.5e-3  # hot water (measured 1.84e-4 Pa s at 148 degC)


def test_cooling_reduces_normal_compression(results):
    t = results["traction"]
    # at the well: the pressure alone leaves t_n almost unchanged (measured -0.33 MPa); cooling unloads
    # it (measured +5.85 MPa, thermal part +6.17 MPa, the largest of the network; other branch +6.98 / +7.31)
    assert t["dtn_well_thermal"] > 0.0
    assert t["dtn_well_thermal"] - t["dtn_well_isothermal"] > 3.0
    assert abs(t["dtn_well_isothermal"]) < 2.0
    # over the network: a larger maximal reduction of compression (measured 17.49 vs 14.90 MPa; 18.57)
    assert t["dtn_max_thermal"] > t["dtn_max_isothermal"] + 1.0
    # the thermal part is mostly unloading (measured in [-1.28, +6.17] MPa, > 1 MPa in 30 cells; other
    # branch [-1.51, +7.31], 38 cells)
    assert t["dtn_thermal_part_max"] > 3.0
    assert t["dtn_thermal_part_max"] > 2.0 * abs(t["dtn_thermal_part_min"])
    assert t["cells_thermal_part_above_1MPa"] > 5


def test_slip_and_apertures(results):
    s, a = results["slip"], results["apertures"]
    # X0 holds every cell in stick, many of them at the Coulomb limit; the injection sets a large part of
    # the network slipping in both runs (measured 212 thermal, 211 isothermal of 499)
    assert results["contact_counts_X0"][2] == 0
    assert s["slip_end_isothermal"] > 0
    # cooling unloads more than it loads: it does not stop slip (measured one more slipping cell, both branches)
    assert s["slip_end_thermal"] >= s["slip_end_isothermal"]
    # apertures: shear dilation grows with the slip; the thermal run's mean change is larger (measured
    # 1.093e-4 vs 1.064e-4 m, +2.7 %; other branch 1.100e-4), its maximum not smaller (7.89e-4 vs 7.87e-4 m),
    # and near the well, where the cooling unloads the fractures, clearly larger (within 10 m: 0.661 vs
    # 0.595 mm, +11 %)
    assert a["da_mean_end_isothermal"] > 0.0
    assert a["da_mean_end_thermal"] > a["da_mean_end_isothermal"]
    assert a["da_max_end_thermal"] >= a["da_max_end_isothermal"]
    assert a["da_max_near_end_thermal"] > 1.03 * a["da_max_near_end_isothermal"]
    # the well's (nearly horizontal) fracture carries the overburden (t_n = -91 MPa in X0) and stays stuck
    # in both runs: no aperture change there (measured 0 up to round-off, 2e-19 m)
    assert results["traction"]["tn_well_X0"] < -50.0
    assert abs(a["da_well_end_thermal"]) < 1e-12 and abs(a["da_well_end_isothermal"]) < 1e-12


def test_newton_per_step_is_moderate(results):
    """No cuts, and a few Newton iterations per step in both runs (measured 3-8)."""
    r = results["runs"]
    assert r["cuts_thermal"] == 0 and r["cuts_isothermal"] == 0
    assert max(r["newton_thermal"]) <= 20 and max(r["newton_isothermal"]) <= 20
    assert len(r["newton_thermal"]) == len(r["newton_isothermal"]) == 10


def _find_scene(name: str, script: bool):
    return find_scene_cell(NOTEBOOK, name, script)


def test_find_scene_thermal(tmp_path, monkeypatch):
    """The notebook's own lookup cell: next to the file as a script, else the packaged scene."""
    monkeypatch.chdir(tmp_path)
    assert _find_scene("salt_cove_thermal.toml", script=True) == REPO / "examples" / "scenes" / "salt_cove_thermal.toml"
    packaged = importlib.resources.files("refstate_dfm").joinpath("scenes").joinpath("salt_cove_thermal.toml")
    assert _find_scene("salt_cove_thermal.toml", script=False) == Path(str(packaged))
    with pytest.raises(FileNotFoundError, match="no_such_scene.toml"):
        _find_scene("no_such_scene.toml", script=False)


def test_packaged_thermal_scene_is_the_example(repo_root):
    """Under nbclient the notebook reads the packaged copy: it must be the example scene."""
    example = repo_root / "examples" / "scenes" / "salt_cove_thermal.toml"
    packaged = importlib.resources.files("refstate_dfm").joinpath("scenes").joinpath("salt_cove_thermal.toml")
    assert Path(str(packaged)).read_text(encoding="utf-8") == example.read_text(encoding="utf-8")
