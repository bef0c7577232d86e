"""Ensembles of reference states (refstate_dfm.ensemble, issue 16): the [ensemble] table, sampling,
model reuse (Model.with_scene), Dask execution (identical results for 1 and 2 workers and after a
resumed run, bitwise), failed samples, ensemble.nc and the CLI.

Scene: the 100 m basin of tests/scenes.py at h 10 m / 30 m (176 cells, 12 fracture cells);
each sample initializes in ~0.2 s, so the Dask overhead (cluster start, worker imports) dominates.
"""
from __future__ import annotations

import dataclasses
import importlib.util
import json
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

import refstate_dfm as rd
from refstate_dfm.ensemble import draw, sample_scene
from refstate_dfm.ensemble.runner import SampleTask, run_sample
from refstate_dfm.ensemble.sampling import scene_fingerprint
from refstate_dfm.scene import SceneError, load_scene_text, scene_from_dict
from scenes import basin

#: tests that run an ensemble need the optional extra (dask[distributed], xarray, netCDF4)
needs_dask = pytest.mark.skipif(any(importlib.util.find_spec(m) is None for m in ("distributed", "xarray", "netCDF4")),
                                reason="the 'distributed' extra is not installed")

H = {"hf": 10.0, "hfar": 30.0}
GROUP = """
[[fracture.groups]]
segments = [1]
friction = 0.5
"""
ENSEMBLE = """
[ensemble]
samples = 6
seed = 11
sampler = "latin_hypercube"
[ensemble.parameters]
"fracture.friction" = { distribution = "uniform", low = 0.5, high = 0.7 }
"loads.horizontal_stress_ratio" = { distribution = "uniform", low = 0.2, high = 0.35 }
[ensemble.paths]
direct = {}
healed = { "fracture.friction" = [0.0, 0.0, 0.6] }
"""
#: the documented variables of ensemble.nc (refstate_dfm/ensemble/results.py) for this scene
DOCUMENTED = ["inputs", "sample_path", "ok", "converged", "stop_reason", "error_type", "error_message", "rebuild",
              "iterations", "newton_iterations", "u0_max", "u0_far_mean", "slip_cells", "open_cells",
              "aperture_hydr_mean", "u0", "u0_magnitude", "stress", "pressure", "fracture_pressure", "traction",
              "jump", "contact_state", "aperture_mech", "aperture_hydr", "slip_tendency", "u0_magnitude_stats",
              "stress_stats", "aperture_hydr_stats", "slip_tendency_stats", "slip_probability", "open_probability",
              "path_stress_deviation", "path_stress_spread", "path_deviation_near", "path_deviation_far",
              "cell_center", "fracture_distance", "node_xy", "cell_nodes", "fracture_cell_nodes"]


def scene(extra: str = ENSEMBLE, groups: str = ""):
    return load_scene_text(basin(groups + extra, **H))


def same_dataset(a, b, skip=("seconds",)) -> list[str]:
    """Variables that differ (bitwise; NaN equal to NaN) between two datasets."""
    differ = []
    for k in a.data_vars:
        if k in skip:
            continue
        va, vb = a[k].values, b[k].values
        eq = np.array_equal(va, vb, equal_nan=True) if va.dtype.kind in "fc" else np.array_equal(va, vb)
        if not eq:
            differ.append(k)
    return differ + sorted(set(a.data_vars) ^ set(b.data_vars))


@pytest.fixture(scope="module")
def cluster():
    """A running 2-worker Dask cluster (the --scheduler path)."""
    import distributed

    c = distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=":0",
                                 env={"OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"})
    yield c
    c.close()


# ------------------------------------------------------------------------------------------
# the [ensemble] table
# ------------------------------------------------------------------------------------------
@pytest.mark.parametrize("table, key, words", [
    ("[ensemble]\nsampels = 3", "ensemble.sampels", "did you mean 'samples'"),
    ("[ensemble]\nsamples = 0", "ensemble.samples", ">= 1"),
    ("[ensemble]\nsampler = \"halton\"", "ensemble.sampler", "latin_hypercube"),
    ("[ensemble]\ncompute = \"run\"", "ensemble.compute", "[simulation]"),
    ("[ensemble.parameters]\n\"fracture.frction\" = { distribution = \"uniform\", low = 0.1, high = 0.2 }",
     "ensemble.parameters.fracture.frction", "did you mean 'fracture.friction'"),
    ("[ensemble.parameters]\n\"fracture.friction\" = { distribution = \"beta\", low = 0.1, high = 0.2 }",
     "ensemble.parameters.fracture.friction.distribution", "uniform"),
    ("[ensemble.parameters]\n\"fracture.friction\" = { distribution = \"uniform\", low = 0.1 }",
     "ensemble.parameters.fracture.friction.high", "missing"),
    ("[ensemble.parameters]\n\"fracture.friction\" = { distribution = \"uniform\", low = 0.3, high = 0.2 }",
     "ensemble.parameters.fracture.friction.high", "must be > low"),
    ("[ensemble.parameters]\n\"fracture.friction\" = { distribution = \"uniform\", low = -0.1, high = 0.2 }",
     "ensemble.parameters.fracture.friction.low", ">= 0"),
    ("[ensemble.parameters]\n\"fracture.friction\" = { distribution = \"normal\", mean = 0.6, std = 0 }",
     "ensemble.parameters.fracture.friction.std", "> 0"),
    ("[ensemble.parameters]\n\"fracture.friction\" = { distribution = \"normal\", mean = 0.6, sigma = 1 }",
     "ensemble.parameters.fracture.friction.sigma", "unknown key"),
    ("[ensemble.parameters]\n\"fracture.friction\" = { distribution = \"choice\", values = [0.6] }",
     "ensemble.parameters.fracture.friction.values", "at least 2"),
    ("[ensemble.parameters]\n\"fracture.friction\" = { distribution = \"choice\", values = [0.5, 0.6], "
     "weights = [1] }", "ensemble.parameters.fracture.friction.weights", "2 weights"),
    ("[ensemble.parameters]\n\"fracture.groups[3].friction\" = { distribution = \"uniform\", low = 0.1, "
     "high = 0.2 }", "ensemble.parameters.fracture.groups[3].friction", "does not exist"),
    ("[ensemble.parameters]\n\"fracture.groups[0].frictio\" = { distribution = \"uniform\", low = 0.1, "
     "high = 0.2 }", "ensemble.parameters.fracture.groups[0].frictio", "per-fracture key"),
    ("[ensemble.parameters]\n\"fracture.groups[0].friction\" = { distribution = \"uniform\", low = 0.1, "
     "high = 0.2 }\n[ensemble.paths]\nhealed = { \"fracture.friction\" = [0.0, 0.6] }",
     "ensemble.parameters.fracture.groups[0].friction", "override the group"),
    ("[ensemble.paths]\nbad = { \"loads.horizontal_stress_ratio\" = [0.2, 0.3] }",
     "ensemble.paths.bad.loads.horizontal_stress_ratio", "cannot be scheduled"),
    ("[ensemble.paths]\nbad = { \"fracture.friction\" = [0.2, -1.0] }", "ensemble.paths.bad.fracture.friction[1]",
     ">= 0"),
    ("[ensemble.parameters]\n\"fracture.friction\" = { distribution = \"uniform\", low = 0.1, high = 0.2 }\n"
     "[ensemble.sensitivity]\noutputs = [\"u0_mx\"]", "ensemble.sensitivity.outputs[0]", "did you mean 'u0_max'"),
    ("[ensemble.parameters]\n\"initialization.max_iterations\" = { distribution = \"uniform\", low = 2, high = 5 }",
     "ensemble.parameters.initialization.max_iterations.distribution", "choice of integers"),
    ("[ensemble.parameters]\n\"solver.max_newton_iterations\" = { distribution = \"choice\", values = [20, 2.5] }",
     "ensemble.parameters.solver.max_newton_iterations.values[1]", "expected an integer"),
])
def test_ensemble_table_errors_name_the_key(table: str, key: str, words: str) -> None:
    with pytest.raises(SceneError) as err:
        scene(table, groups=GROUP)
    assert err.value.key == key, str(err.value)
    assert words in str(err.value) and key in str(err.value)


def test_ensemble_table_round_trip_and_overrides() -> None:
    sc = scene(ENSEMBLE.replace("[ensemble.paths]", "[ensemble.parameters.\"fracture.groups[0].dilation_angle\"]\n"
                                "distribution = \"choice\"\nvalues = [0.0, 0.1]\nweights = [1.0, 3.0]\n"
                                "[ensemble.paths]"), groups=GROUP)
    spec = sc.ensemble
    assert spec.keys == ("fracture.friction", "loads.horizontal_stress_ratio", "fracture.groups[0].dilation_angle")
    assert [p.name for p in spec.paths] == ["direct", "healed"] and spec.dimensions == 4
    again = scene_from_dict(sc.to_dict())
    assert again.ensemble == spec and again == sc
    over = sc.replace(**{"ensemble.samples": 3, "ensemble.parameters.fracture.friction":
                         {"distribution": "normal", "mean": 0.6, "std": 0.05}})
    assert over.ensemble.samples == 3 and over.ensemble.parameters[0].distribution.std == 0.05
    assert scene("").ensemble is None and "ensemble" not in scene("").to_dict()


# ------------------------------------------------------------------------------------------
# sampling
# ------------------------------------------------------------------------------------------
def test_sampling_is_fixed_by_the_seed() -> None:
    spec = scene().ensemble
    a, b = draw(spec), draw(spec)
    assert np.array_equal(a.values, b.values) and a.paths == b.paths
    assert not np.array_equal(a.values, draw(dataclasses.replace(spec, seed=12)).values)
    # Latin hypercube: one sample per stratum in every column
    u = a.unit
    for j in range(u.shape[1]):
        assert sorted(np.floor(u[:, j] * len(a)).astype(int)) == list(range(len(a)))
    assert a.values[:, 0].min() >= 0.5 and a.values[:, 0].max() <= 0.7
    assert set(a.paths) == {"direct", "healed"} and a.paths.count("direct") == 3  # stratified
    # random and Sobol' designs are nested: the first samples do not depend on the count
    for sampler in ("random", "sobol"):
        s = scene(ENSEMBLE.replace('"latin_hypercube"', f'"{sampler}"')).ensemble
        assert np.array_equal(draw(s, 4).values, draw(s, 8).values[:4])


def test_distributions() -> None:
    spec = scene("""
[ensemble]
samples = 4000
sampler = "random"
[ensemble.parameters]
"fracture.residual_aperture" = { distribution = "lognormal", mean = -9.0, sigma = 0.5 }
"loads.horizontal_stress_ratio" = { distribution = "normal", mean = 0.3, std = 0.02 }
"fracture.dilation_angle" = { distribution = "choice", values = [0.0, 0.1], weights = [1.0, 3.0] }
""").ensemble
    v = draw(spec).values
    assert abs(np.median(v[:, 0]) / np.exp(-9.0) - 1) < 0.05
    assert abs(v[:, 1].mean() - 0.3) < 2e-3 and abs(v[:, 1].std() - 0.02) < 2e-3
    assert set(np.unique(v[:, 2])) == {0.0, 0.1} and abs((v[:, 2] == 0.1).mean() - 0.75) < 0.03


def test_sample_scene_applies_values_groups_and_paths() -> None:
    sc = scene(ENSEMBLE.replace("[ensemble.paths]", "[ensemble.parameters.\"fracture.groups[0].dilation_angle\"]\n"
                                "distribution = \"uniform\"\nlow = 0.0\nhigh = 0.2\n[ensemble.paths]"), groups=GROUP)
    base = sc.replace()
    values = {"fracture.friction": 0.55, "loads.horizontal_stress_ratio": 0.3,
              "fracture.groups[0].dilation_angle": 0.15}
    s = sample_scene(base, sc.ensemble, values, "healed")
    assert s.fracture.friction == 0.55 and s.loads.horizontal_stress_ratio == 0.3 and s.ensemble is None
    assert s.fracture.groups[0].values == {"friction": 0.5, "dilation_angle": 0.15}
    # the sampled friction ends the friction history: the schedule's last value is replaced
    assert s.initialization.schedule == {"fracture.friction": (0.0, 0.0, 0.55)}
    assert sample_scene(base, sc.ensemble, values, "direct").initialization.schedule == {}
    with pytest.raises(SceneError, match="fracture.friction: must be >= 0"):
        sample_scene(base, sc.ensemble, {**values, "fracture.friction": -0.1}, "direct")


def test_integer_keys_are_sampled_by_choice() -> None:
    """An integer key (here the initializer's iteration limit) is a choice of integers, passed to
    the scene as an int; a limit of 1 is a planted initializer failure (the basin needs 3-4
    iterations), recorded with its stop reason while the others complete."""
    sc = scene("[ensemble]\nsamples = 6\nseed = 2\n[ensemble.parameters]\n"
               "\"initialization.max_iterations\" = { distribution = \"choice\", values = [1, 30] }\n"
               "\"fracture.friction\" = { distribution = \"uniform\", low = 0.5, high = 0.7 }")
    p = sc.ensemble.parameters[0]
    assert p.integer and p.distribution.values == (1, 30) and not sc.ensemble.parameters[1].integer
    assert sc.ensemble.to_dict()["parameters"]["initialization.max_iterations"]["values"] == [1, 30]
    one = sample_scene(sc.replace(), sc.ensemble, {"initialization.max_iterations": 30.0, "fracture.friction": 0.6})
    assert one.initialization.max_iterations == 30 and isinstance(one.initialization.max_iterations, int)
    res = rd.ensemble(sc, workers=0)
    limit = res.dataset["inputs"].sel(parameter="initialization.max_iterations").values
    assert set(limit.tolist()) == {1.0, 30.0}
    assert res.ok.tolist() == (limit == 30).tolist()
    for f in res.failures:
        assert not f["converged"] and f["error_type"] == "" and f["stop_reason"], f


# ------------------------------------------------------------------------------------------
# model reuse
# ------------------------------------------------------------------------------------------
@pytest.mark.parametrize("overrides, kind", [
    ({"fracture.friction": 0.55, "fracture.dilation_angle": 0.05}, "reuse"),
    ({"loads.horizontal_stress_ratio": 0.3, "loads.stress": [-1.0e6, 0.0, 2.0e5]}, "reuse"),
    ({"loads.hydrostatic_datum": -2900.0, "fracture.residual_aperture": 2e-4}, "reuse"),
    ({"initialization.schedule": {"fracture.friction": [0.0, 0.0, 0.6]},
      "solver.tangential_form": "complementarity"}, "reuse"),
    ({"fracture.groups[0].friction": 0.3}, "reuse"),
    ({"rock.shear_modulus": 10e9}, "operators"),
    ({"mesh.h_far": 28.0}, "mesh"),
])
def test_with_scene_is_bitwise_a_fresh_build(overrides: dict, kind: str) -> None:
    """A model reused for a varied scene gives bitwise the initializer result of a fresh build."""
    base = scene("", groups=GROUP)
    if "fracture.groups[0].friction" in overrides:
        spec = scene("[ensemble.parameters]\n\"fracture.groups[0].friction\" = { distribution = \"uniform\", "
                     "low = 0.1, high = 0.5 }", groups=GROUP).ensemble
        variant = sample_scene(base, spec, overrides)
        assert variant.fracture.groups[0].values["friction"] == 0.3
    else:
        variant = base.replace(**overrides)
    model = rd.build(base)
    model.initialize()  # the solver has factorized (and stores an ordering) before the variant
    assert model.rebuild_for(variant) == kind
    reused = model.with_scene(variant)
    assert (reused.operators["mechanics"] is model.operators["mechanics"]) == (kind == "reuse")
    a, b = reused.initialize(), rd.build(variant).initialize()
    assert a.converged and b.converged
    for k in b.reference.values:
        assert np.array_equal(a.reference.values[k], b.reference.values[k]), k
    assert [h.to_dict() | {"seconds": 0} for h in a.history] == [h.to_dict() | {"seconds": 0} for h in b.history]
    assert model.scene == base  # the base model is untouched


# ------------------------------------------------------------------------------------------
# running on Dask
# ------------------------------------------------------------------------------------------
@needs_dask
def test_results_identical_for_1_and_2_workers_and_after_resume(tmp_path: Path, cluster) -> None:
    sc = scene()
    one = rd.ensemble(sc, workers=1, out=tmp_path / "one")
    two = rd.ensemble(sc, scheduler=cluster.scheduler_address, out=tmp_path / "two")
    assert one.workers == 1 and two.workers == 2 and one.computed == two.computed == 6
    assert not one.failures and one.ok.all()
    assert same_dataset(one.dataset, two.dataset) == []  # bitwise (wall times aside)
    assert {r.rebuild for r in one.records} == {"reuse"}
    # resume: delete two sample files, rerun: only those are computed, the rest is read
    for i in (1, 4):
        (tmp_path / "two" / "samples" / f"sample_{i:06d}.npz").unlink()
    again = rd.ensemble(sc, scheduler=cluster.scheduler_address, out=tmp_path / "two")
    assert again.computed == 2 and again.cached == 4
    assert same_dataset(one.dataset, again.dataset) == []
    # ensemble.nc opens with xarray and has the documented variables
    import xarray as xr

    ds = xr.open_dataset(tmp_path / "two" / "ensemble.nc")
    missing = [v for v in DOCUMENTED if v not in ds]
    assert not missing, missing
    assert ds.sizes["sample"] == 6 and list(ds["parameter"].values) == list(sc.ensemble.keys)
    assert ds["u0"].dims == ("sample", "cell", "xy") and ds["traction"].dims == ("sample", "fracture_cell", "local")
    assert list(ds["statistic"].values) == ["mean", "std", "p05", "p50", "p95"]
    np.testing.assert_array_equal(ds["u0_magnitude_stats"].sel(statistic="mean").values,
                                  np.nanmean(ds["u0_magnitude"].values, axis=0))
    assert ds["converged"].dtype == bool and set(ds["sample_path"].values) == {"direct", "healed"}
    assert same_dataset(ds.load(), again.dataset) == []
    for name in ("statistics/matrix.vtu", "statistics/fractures.vtu", "spread_u0.png", "histograms.png",
                 "path_envelope.png", "slip_probability.png", "summary.json"):
        assert (tmp_path / "two" / name).is_file(), name


@needs_dask
def test_failed_samples_are_recorded_and_the_others_complete(tmp_path: Path, cluster) -> None:
    """Planted failures on a block cut by a through-going fracture: a friction drawn from the
    normal's tail below 0 is invalid, one below ~0.25 cannot hold the blocks (no_equilibrium,
    measured: 0.2 fails, 0.3 converges); both are recorded with their reason, the others complete."""
    sc = load_scene_text(basin("""
[solver]
max_newton_iterations = 25
[ensemble]
samples = 8
seed = 26
sampler = "random"
[ensemble.parameters]
"fracture.friction" = { distribution = "normal", mean = 0.35, std = 0.25 }
""", segments="[[0.0, -3070.0, 100.0, -3030.0], [50.0, -3072.0, 52.0, -3028.0]]", **H))
    mu = draw(sc.ensemble).values[:, 0]
    invalid, stuck, ok = mu < 0, (mu >= 0) & (mu < 0.2), mu >= 0.3
    assert invalid.any() and stuck.any() and ok.sum() >= 3 and (invalid | stuck | ok).all()  # the planted cases
    res = rd.ensemble(sc, scheduler=cluster.scheduler_address, out=tmp_path / "out")
    failed = {f["sample"]: f for f in res.failures}
    assert set(failed) == set(np.flatnonzero(~ok).tolist())
    for i in np.flatnonzero(invalid):
        assert failed[i]["error_type"] == "SceneError" and failed[i]["stop_reason"] == "invalid input"
        assert "fracture.friction: must be >= 0" in failed[i]["error_message"]
    for i in np.flatnonzero(stuck):
        assert failed[i]["error_type"] == "" and not failed[i]["converged"]
        assert failed[i]["stop_reason"].startswith("no_equilibrium: in iteration 1, block")
    assert res.ok.tolist() == ok.tolist() and res.dataset.attrs["samples_failed"] == int((~ok).sum())
    ds = res.dataset
    assert np.isnan(ds["u0"].values[invalid]).all() and np.isfinite(ds["u0"].values[ok]).all()
    assert (ds["contact_state"].values[invalid] == -1).all()
    assert list(ds["stop_reason"].values[ok]) == ["converged"] * int(ok.sum())
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert summary["failed"] == int((~ok).sum()) and len(summary["failures"]) == summary["failed"]
    # the statistics are over the ok samples only
    np.testing.assert_array_equal(ds["u0_magnitude_stats"].sel(statistic="mean").values,
                                  ds["u0_magnitude"].values[ok].mean(axis=0))


def test_an_exception_in_a_sample_is_a_result(monkeypatch) -> None:
    """run_sample never raises: an exception of the initializer becomes the sample's record."""
    sc = scene()
    base = sc.replace()
    spec = sc.ensemble
    from refstate_dfm.ensemble.runner import base_scene

    b = base_scene(base)
    calls = []

    def boom(self, **kw):
        calls.append(1)
        raise RuntimeError("planted failure")

    monkeypatch.setattr(rd.Model, "initialize", boom)
    values = draw(spec).sample(0)
    s = sample_scene(b, spec, values, "direct")
    rec = run_sample(SampleTask(0, values, "direct", scene_fingerprint(s), s, b, "k", "init", 1.0, 10.0, True))
    assert calls and not rec.ok and rec.error_type == "RuntimeError" and rec.error_message == "planted failure"


@needs_dask
def test_forward_runs_and_geometry_changes_in_process() -> None:
    """compute = "run" adds the fields of the forward run; a sampled mesh size keeps scalars only
    (workers = 0: in this process, without Dask)."""
    run = rd.ensemble(scene("""
[simulation]
end_time = 172800.0
time_step = 86400.0
injection = { point = [50.0, -3050.0], rate = 1.0e-4 }
[ensemble]
samples = 2
compute = "run"
[ensemble.parameters]
"fracture.friction" = { distribution = "uniform", low = 0.5, high = 0.7 }
"""), workers=0)
    ds = run.dataset
    assert run.ok.all() and ds["run_completed"].values.all()
    assert ds["run_fracture_pressure"].dims == ("sample", "fracture_cell")
    assert (ds["run_injection_pressure"].values > ds["fracture_pressure_mean"].values).all()
    assert (ds["run_steps"].values == 2).all()
    mesh = rd.ensemble(scene("""
[ensemble]
samples = 2
[ensemble.parameters]
"mesh.h_far" = { distribution = "uniform", low = 25.0, high = 35.0 }
"""), workers=0)
    assert mesh.ok.all() and "u0" not in mesh.dataset and np.isfinite(mesh.dataset["u0_max"].values).all()
    assert {r.rebuild for r in mesh.records} == {"mesh"}


@needs_dask
def test_sensitivity_hook(tmp_path: Path) -> None:
    """[ensemble.sensitivity]: the Saltelli design replaces the sampler and the Sobol' indices of
    the chosen outputs are computed (ensemble/sensitivity.py); here only the plumbing is checked."""
    res = rd.ensemble(scene("""
[ensemble]
samples = 2
[ensemble.parameters]
"loads.horizontal_stress_ratio" = { distribution = "uniform", low = 0.2, high = 0.35 }
[ensemble.sensitivity]
outputs = ["u0_max"]
"""), workers=0, out=tmp_path)
    assert len(res.records) == 2 * (1 + 2) and res.samples.design.shape == (6, 1)
    assert res.sensitivity is not None and res.sensitivity.outputs == ("u0_max",)
    assert (tmp_path / "sensitivity.png").is_file() and (tmp_path / "sensitivity.md").is_file()


# ------------------------------------------------------------------------------------------
# command line and optional dependency
# ------------------------------------------------------------------------------------------
@needs_dask
def test_cli_ensemble_writes_results(tmp_path: Path, capsys) -> None:
    from refstate_dfm.cli import main

    path = tmp_path / "basin_ensemble.toml"
    path.write_text(basin(ENSEMBLE, **H), encoding="utf-8")
    out = tmp_path / "out"
    assert main(["ensemble", str(path), "--workers", "2", "--out", str(out), "--samples", "4"]) == 0
    text = capsys.readouterr().out
    assert "ensemble: 4 samples, 4 ok, 0 failed" in text and "path dependence" in text
    for name in ("ensemble.nc", "statistics/matrix.vtu", "statistics/fractures.vtu", "spread_u0.png",
                 "histograms.png", "path_envelope.png", "summary.json"):
        assert (out / name).is_file(), name
    assert len(list((out / "samples").glob("sample_*.npz"))) == 4
    summary = json.loads((out / "summary.json").read_text())
    assert summary["samples"] == 4 and summary["workers"] == 2 and "u0_max" in summary["outputs"]
    # bad input: exit 2, one line naming the problem, nothing written
    bad = tmp_path / "bad.toml"
    bad.write_text(basin(ENSEMBLE.replace("seed = 11", "seed = -1"), **H), encoding="utf-8")
    for argv, words in ((["ensemble", str(bad)], "ensemble.seed"),
                        (["ensemble", str(path), "--workers", "-1"], "--workers"),
                        (["ensemble", str(path), "--workers", "1", "--scheduler", "tcp://x:1"], "exclusive"),
                        (["ensemble", str(tmp_path / "none.toml")], "not found")):
        assert main([*argv, "--out", str(tmp_path / "nothing")]) == 2
        err = capsys.readouterr().err.strip()
        assert err.startswith("refstate-dfm: error:") and words in err and "\n" not in err
        assert not (tmp_path / "nothing").exists()
    plain = tmp_path / "plain.toml"
    plain.write_text(basin("", **H), encoding="utf-8")
    assert main(["ensemble", str(plain), "--out", str(tmp_path / "nothing")]) == 2
    assert "no [ensemble] table" in capsys.readouterr().err


def test_package_imports_without_dask(tmp_path: Path) -> None:
    """refstate_dfm imports with dask, distributed and xarray missing; an ensemble then names the extra."""
    code = textwrap.dedent(f"""
        import sys
        class Block:
            def find_spec(self, name, path=None, target=None):
                if name.split(".")[0] in ("dask", "distributed", "xarray"):
                    raise ImportError(f"No module named {{name!r}} (blocked)")
        sys.meta_path.insert(0, Block())
        sys.path.insert(0, {str(Path(__file__).parent)!r})
        import refstate_dfm as rd
        from scenes import basin
        assert "dask" not in sys.modules and "xarray" not in sys.modules
        scene = rd.load_scene_text(basin({ENSEMBLE!r}, hf=10.0, hfar=30.0))
        assert scene.ensemble.samples == 6
        try:
            rd.ensemble(scene, workers=2)
        except rd.InputError as e:
            print("ERROR", e)
    """)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert "ERROR" in out.stdout and "pip install 'refstate-dfm[distributed]'" in out.stdout
