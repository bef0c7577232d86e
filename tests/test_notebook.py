"""Execute the Salt Cove notebook (examples/salt_cove.py) at the coarse resolution and check the
numbers it writes to results.json.

The jupytext percent file is converted in memory and executed with nbclient on the ``python3``
kernel. If that kernel spec is not installed, the same file is run as a script in a subprocess
(``python -m runpy``-style, via ``runpy.run_path``) with the same environment; the notebook code
does not depend on IPython. Either way the working directory is a temporary folder (not
``examples/``), so the notebook must find its scene by itself: under nbclient (no ``__file__``)
the packaged ``refstate_dfm/scenes/salt_cove.toml``, as a script the one next to the file. The
cheap ``test_find_scene_*`` tests execute only the notebook's lookup cell.
"""
from __future__ import annotations

import importlib.resources
import json
from pathlib import Path

import pytest

from notebooks import execute_notebook, find_scene_cell

REPO = Path(__file__).resolve().parents[1]
NOTEBOOK = REPO / "examples" / "salt_cove.py"


def _execute(out_dir: Path, data_dir: Path, cwd: Path) -> str:
    """Run the notebook with the working directory ``cwd``; return which runner was used."""
    env = {"SALT_COVE_OUT": str(out_dir), "SALT_COVE_RESOLUTION": "coarse", "REFSTATE_DFM_DATA": str(data_dir),
           "MPLBACKEND": "Agg"}
    return execute_notebook(NOTEBOOK, env, cwd, timeout=600)


@pytest.fixture(scope="module")
def results(tmp_path_factory, data_dir):
    out = tmp_path_factory.mktemp("salt_cove")
    runner = _execute(out, data_dir, cwd=tmp_path_factory.mktemp("salt_cove_cwd"))
    res = json.loads((out / "results.json").read_text())
    res["_runner"] = runner
    res["_out"] = str(out)
    return res


def test_figures_written(results):
    out = Path(results["_out"])
    for name in ("network.png", "mesh.png", "history.png", "aperture_fixed_point.png", "u0_domain.png",
                 "slip_tendency.png", "path_dependence.png", "injection_history.png"):
        assert (out / name).stat().st_size > 1000, name
    if results["pyvista"]:
        assert (out / "u0_pyvista.png").stat().st_size > 1000


def test_initializer_converges_and_reference_is_consistent(results):
    assert results["converged"], results["stop_reason"]
    assert results["stop_reason"] == "converged"
    assert results["iterations"] <= 10
    # at the fixed point the laws are expanded around X0: apertures and porosity are the references
    assert results["a_mech_min"] == 0.0 and results["a_mech_max"] == 0.0
    assert results["porosity_min"] == pytest.approx(results["porosity_reference"], rel=1e-12)
    assert results["porosity_max"] == pytest.approx(results["porosity_reference"], rel=1e-12)


def test_naive_is_inconsistent(results):
    """The naive state (laws around the stress-free state) biases apertures and porosity."""
    assert results["naive_converged"], results["naive_stop_reason"]
    phi0 = results["porosity_reference"]
    assert results["naive_porosity_min"] < phi0 * (1 - 1e-2)  # compaction from the stress-free state
    assert results["naive_a_mech_max"] > 1e-4  # dilation opens apertures beyond a_res = 1e-4 m
    assert results["naive_cells_dilated"] > 0


def test_path_dependence_near_exceeds_far(results):
    assert all(results["path_converged"].values())
    for mu in ("0.0", "0.5"):
        row = results["path_dependence"][mu]
        assert row["u_near"] > row["u_far"]
        assert row["stress_near"] > 0.0
        assert row["stress_ratio"] > 5.0, row
        assert row["traction_rms"] > 0.0


def test_surface_datum_reported(results):
    assert results["datum_p_over_sigma_v"] == pytest.approx(1000.0 / 2653.0)
    if not results["surface_datum_converged"]:
        assert "newton_failed" in results["surface_datum_stop_reason"]


def test_forward_runs(results):
    fw = results["forward"]
    assert fw["rest_max_dx"] < 1e-8 and fw["rest_max_dp"] < 1e-3 and fw["rest_max_du"] < 1e-10
    dp = fw["injection_dp"]
    assert dp[0] > 0.0 and all(b > a for a, b in zip(dp, dp[1:]))


def _find_scene(name: str, script: bool):
    return find_scene_cell(NOTEBOOK, name, script)


def test_find_scene_as_a_script_from_another_folder(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert _find_scene("salt_cove.toml", script=True) == REPO / "examples" / "scenes" / "salt_cove.toml"
    assert _find_scene("single_fracture.toml", script=True).parent == REPO / "examples" / "scenes"


def test_find_scene_without_file_uses_the_working_directory_then_the_package(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    packaged = importlib.resources.files("refstate_dfm").joinpath("scenes").joinpath("salt_cove.toml")
    assert _find_scene("salt_cove.toml", script=False) == Path(str(packaged))
    (tmp_path / "scenes").mkdir()
    (tmp_path / "scenes" / "salt_cove.toml").write_text("# local copy\n")
    assert _find_scene("salt_cove.toml", script=False) == tmp_path / "scenes" / "salt_cove.toml"
    monkeypatch.chdir(REPO)
    assert _find_scene("salt_cove.toml", script=False) == REPO / "examples" / "scenes" / "salt_cove.toml"


def test_find_scene_names_what_it_looked_for(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    with pytest.raises(FileNotFoundError) as info:
        _find_scene("no_such_scene.toml", script=False)
    msg = str(info.value)
    assert "'no_such_scene.toml'" in msg
    assert str(tmp_path / "scenes" / "no_such_scene.toml") in msg
    assert str(tmp_path / "examples" / "scenes" / "no_such_scene.toml") in msg
    assert "refstate_dfm/scenes/no_such_scene.toml" in msg


def test_surface_datum_scene_is_salt_cove_with_the_datum_at_the_surface(repo_root):
    """The notebook derives its surface-datum run from salt_cove.toml (the packaged scene has no
    surface-datum file); it must be the example scene salt_cove_surface_datum.toml."""
    from refstate_dfm import load_scene

    scenes = repo_root / "examples" / "scenes"
    derived = load_scene(scenes / "salt_cove.toml", overrides={"loads.hydrostatic_datum": 0.0})
    assert derived.to_dict() == load_scene(scenes / "salt_cove_surface_datum.toml").to_dict()
