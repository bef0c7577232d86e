"""Execute the Salt Cove ensemble notebook (examples/salt_cove_ensemble.py) at a small sample count on
the coarse mesh (4 m / 100 m) and check what it computed: the dataset, the statistics, the load-path
physics, the Sobol' indices and a recorded failing sample.

N = 4 Saltelli base samples in D = 4 inputs: 24 initializations on 2 Dask workers, plus 3 samples
in process (one of them a planted invalid friction). The notebook runs with nbclient (tests/notebooks.py;
under nbclient it finds the packaged ``refstate_dfm/scenes/salt_cove_ensemble.toml``) and with
``OPENBLAS_NUM_THREADS=1`` (reproducible X0, as the Dask workers). Skipped only without the optional
``distributed`` extra (dask[distributed], xarray, netCDF4, SALib), which CI installs.
"""
from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest

from notebooks import execute_notebook

pytestmark = pytest.mark.skipif(
    any(importlib.util.find_spec(m) is None for m in ("distributed", "xarray", "netCDF4", "SALib")),
    reason="the optional extra 'distributed' is not installed (pip install 'refstate-dfm[distributed]')")

REPO = Path(__file__).resolve().parents[1]
NOTEBOOK = REPO / "examples" / "salt_cove_ensemble.py"
N, D = 4, 4
FIGURES = ("spread_u0.png", "spread_u0_zoom.png", "slip_probability.png", "histograms.png", "path_envelope.png",
           "sensitivity.png", "paths.png")


@pytest.fixture(scope="module")
def run(tmp_path_factory, data_dir):
    out = tmp_path_factory.mktemp("salt_cove_ensemble")
    env = {"SALT_COVE_OUT": str(out), "SALT_COVE_RESOLUTION": "coarse", "SALT_COVE_ENSEMBLE_N": str(N),
           "REFSTATE_DFM_DATA": str(data_dir), "MPLBACKEND": "Agg", "OPENBLAS_NUM_THREADS": "1"}
    # (under nbclient on 2 Dask workers; as a script, without a kernel, in this process)
    execute_notebook(NOTEBOOK, env, tmp_path_factory.mktemp("salt_cove_ensemble_cwd"), timeout=600)
    res = json.loads((out / "results.json").read_text())
    return res, out


def test_files_and_dataset(run):
    import xarray as xr

    res, out = run
    for name in (*FIGURES, "ensemble.nc", "summary.json", "sensitivity.md", "sensitivity.nc"):
        assert (out / name).stat().st_size > 1000, name
    assert any((out / "statistics").glob("*.vtu"))
    assert len(list((out / "samples").glob("sample_*.npz"))) == N * (D + 2)  # the per-sample cache
    with xr.open_dataset(out / "ensemble.nc") as ds:
        assert ds.sizes["sample"] == N * (D + 2) == res["samples"]
        assert ds["u0"].dims == ("sample", "cell", "xy") and ds["traction"].dims[:2] == ("sample", "fracture_cell")
        # inputs inside the scene's ranges, every load path drawn
        bounds = {"fracture.friction": (0.5, 0.7), "loads.horizontal_stress_ratio": (0.2, 0.35),
                  "fracture.dilation_angle": (0.05, 0.15)}
        for key, (lo, hi) in bounds.items():
            v = ds["inputs"].sel(parameter=key).values
            assert np.all((v >= lo) & (v <= hi)), key
        assert set(ds["sample_path"].values.astype(str)) == {"direct", "healed_00", "healed_03", "healed_05"}
        # the mesh and operators were reused by every sample (only values change)
        assert set(ds["rebuild"].values.astype(str)) == {"reuse"}
        assert ds["ok"].values.all() and res["failed"] == 0 and ds.attrs["samples_failed"] == 0
        assert np.all(ds["newton_iterations"].values > 0)


def test_statistics_are_physical(run):
    st = run[0]["statistics"]
    assert st["u0_p05_le_p50_le_p95"] and st["u0_mean_min"] > 0.0 and st["u0_std_max"] > 0.0
    # contact-state probabilities: fractions of the samples, one state per cell and sample
    assert 0.0 <= st["probability_min"] and st["probability_max"] <= 1.0
    assert st["probability_sum_error"] < 1e-12
    # beyond far_distance (100 m) of every fracture the stress is the in-situ load: sigma_yy the
    # lithostatic -rho_s g depth and sigma_xx / sigma_yy the sample's stress ratio k; the fractures
    # perturb it there by < 1 % (measured: median sigma_yy / lithostatic 0.992, ratio / k 0.995-0.999)
    assert st["far_syy_over_lithostatic_median"] == pytest.approx(1.0, abs=0.02)
    assert np.allclose(st["far_sxx_over_syy_over_ratio_median"], 1.0, atol=0.02)
    # the hydraulic aperture never falls below the residual aperture
    assert st["aperture_hydr_min"] >= st["residual_aperture"] * (1 - 1e-12)


def test_load_paths(run):
    res = run[0]
    # Coulomb: |t_t| <= mu (-t_n) at X0 for every sample (slip is flagged at 1e-6 below the cone;
    # the contact solve leaves ~1e-8 relative)
    assert res["slip_tendency_excess_max"] <= 1e-6
    paths = res["paths"]
    assert sum(p["samples"] for p in paths.values()) == res["samples"]
    for name, p in paths.items():
        assert p["samples"] > 0, name
        mu_hist = p["history_friction"]
        if mu_hist is not None:  # a healed fault keeps the shear of its history's friction
            assert p["slip_tendency_max"] <= mu_hist + 1e-6, (name, p)
    # the history at friction 0.3 / 0.5 reaches its Coulomb bound somewhere; a fault held at zero
    # friction carries no shear (measured: 0.3, 0.5 and 0.0 to round-off)
    assert paths["healed_03"]["slip_tendency_max"] == pytest.approx(0.3, abs=1e-6)
    assert paths["healed_05"]["slip_tendency_max"] == pytest.approx(0.5, abs=1e-6)
    assert paths["healed_00"]["slip_tendency_max"] == pytest.approx(0.0, abs=1e-6)
    assert paths["direct"]["slip_tendency_max"] > 0.5
    pd = res["path_dependence"]
    assert pd["spread_near"] > pd["spread_far"] >= 0.0  # the history matters near the fractures


def test_sobol_indices(run):
    """At N = 4 the estimates scatter by O(1) (their bootstrap half-widths are not bounds there; the
    estimators are verified on Ishigami in tests/test_sensitivity.py and the docs study runs N = 64),
    so this checks what the physics makes robust: which input dominates an output."""
    sob = run[0]["sobol"]
    inputs = {"fracture.friction", "loads.horizontal_stress_ratio", "fracture.dilation_angle", "path"}
    assert set(sob) == {"u0_near_mean", "u0_far_mean", "slip_cells", "open_cells", "slip_tendency_max"}
    for out, per in sob.items():
        assert set(per) == inputs, out
        for name, v in per.items():
            assert all(np.isfinite(v[k]) for k in ("S1", "S1_conf", "ST", "ST_conf")), (out, name, v)
            assert v["ST"] >= 0.0 and v["ST_conf"] >= 0.0, (out, name, v)

    def top(out):
        return max(sob[out], key=lambda k: sob[out][k]["ST"])

    # far from the fractures |u0| is the elastic response to the in-situ load, set by the stress
    # ratio; the largest slip tendency at X0 is the friction of the history (healed paths)
    assert top("u0_far_mean") == "loads.horizontal_stress_ratio"
    assert top("slip_tendency_max") == "path"
    # the dilation angle acts only through slip on the fractures: no influence on far-field |u0|
    # (measured ST 1.6e-5 against 1.26 for the stress ratio)
    far = sob["u0_far_mean"]
    assert far["fracture.dilation_angle"]["ST"] < 1e-2 * far["loads.horizontal_stress_ratio"]["ST"]


def test_failing_sample_is_recorded(run):
    tails = run[0]["tails"]
    friction = np.array(tails["friction"])
    bad = np.flatnonzero(friction < 0)
    assert bad.size >= 1 and tails["ok"] == tails["samples"] - bad.size >= 1  # the others complete
    assert sorted(f["sample"] for f in tails["failures"]) == bad.tolist()
    for f in tails["failures"]:
        assert f["stop_reason"] == "invalid input" and f["error_type"] == "SceneError"
        assert "fracture.friction" in f["error_message"]
