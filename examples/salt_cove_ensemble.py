# ---
# jupyter:
#   jupytext:
#     formats: py:percent
#     text_representation:
#       extension: .py
#       format_name: percent
#   kernelspec:
#     display_name: Python 3
#     language: python
#     name: python3
# ---

# %% [markdown]
# # Salt Cove: what the reference state is uncertain about
#
# The reference state X0 (paper Section 4) is what the fractured rock looks like before anything
# is done to it: in-situ stress, pore pressure and the contact state of every fracture cell.
# The paper ends on its ambiguity: X0 depends on the **load path** (the friction history that
# brought the faults to today's stress) and on inputs nobody knows precisely (the **horizontal
# stress ratio**, the **friction coefficient**, the **dilation angle** and apertures). This
# notebook samples them on Salt Cove (`examples/scenes/salt_cove_ensemble.toml`) and asks two
# questions: how much does X0 spread, and which input does the spread come from?
#
# * friction 0.5-0.7, horizontal stress ratio 0.2-0.35, dilation angle 0.05-0.15 rad (uniform);
# * four friction histories: the friction held at 0.0, 0.3 or 0.5 for three initializer
#   iterations and then restored to the sample's friction ("healed" faults), or the sample's
#   friction from the start (`direct`).
#
# The samples are a Saltelli design (`[ensemble.sensitivity]`): `N (D + 2)` initializations for
# `N` base samples and D = 4 inputs (the load path is the fourth, categorical). Each row is also a
# draw from the input distribution, so the same samples give the statistics and the Sobol'
# indices. They run on Dask (`refstate-dfm ensemble SCENE --workers 2` does the same from the
# shell); `docs/uncertainty.md` has the study at a larger N.
#
# **Settings** (environment): `SALT_COVE_RESOLUTION` = `coarse` (4 m / 100 m, the default) or
# `demo` (2 m / 50 m, the scene's own); `SALT_COVE_ENSEMBLE_N` base samples (default 16, a power
# of 2); `SALT_COVE_WORKERS` (default 2 in Jupyter, 0 as a script); output in `SALT_COVE_OUT` (default
# `salt_cove_ensemble_output`). The network file is not redistributed: `REFSTATE_DFM_DATA` must
# hold `salt_cove_fractures_vertical.csv` (see `refstate_dfm.data`). Needs the optional extra
# `pip install 'refstate-dfm[distributed]'`.

# %%
import copy
import json
import os
import time
import tomllib
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

import refstate_dfm as rd


# %%
def find_scene(name: str = "salt_cove_ensemble.toml"):
    """The scene file ``name`` (``refstate_dfm.data.find_scene``): next to this file when run as
    a script, below the working directory, or shipped with the package. (Self-contained: the tests
    execute this cell alone.)"""
    from pathlib import Path

    from refstate_dfm.data import find_scene as lookup

    return lookup(name, near=Path(__file__).resolve().parent if "__file__" in globals() else None)


# %%
resolution = os.environ.get("SALT_COVE_RESOLUTION", "coarse")
MESHES = {"coarse": {"h_fracture": 4.0, "h_far": 100.0}, "demo": {}}
if resolution not in MESHES:
    raise ValueError(f"SALT_COVE_RESOLUTION must be one of {sorted(MESHES)}, got {resolution!r}")
N = int(os.environ.get("SALT_COVE_ENSEMBLE_N", "16"))
# As a script (python salt_cove_ensemble.py) the samples run in this process: Dask's worker
# processes start by re-importing the main module, which for a script is this whole file (from the
# shell, `refstate-dfm ensemble` runs the same ensemble on Dask).
as_script = "__file__" in globals()
workers = int(os.environ.get("SALT_COVE_WORKERS", "0" if as_script else "2"))
if as_script and workers:
    raise ValueError("as a script the notebook runs its samples in this process: SALT_COVE_WORKERS=0 (or "
                     "execute it as a notebook, or use `refstate-dfm ensemble SCENE --workers N`)")
out_dir = Path(os.environ.get("SALT_COVE_OUT", "salt_cove_ensemble_output"))
out_dir.mkdir(parents=True, exist_ok=True)
scene_path = find_scene()
OUTPUTS = ["u0_near_mean", "u0_far_mean", "slip_cells", "open_cells", "slip_tendency_max"]
raw = tomllib.loads(scene_path.read_text(encoding="utf-8"))
raw["mesh"].update(MESHES[resolution])
raw["ensemble"].update(samples=N, sensitivity={"outputs": OUTPUTS})
scene = rd.scene_from_dict(raw, base_dir=scene_path.parent)
spec = scene.ensemble
results = {"resolution": resolution, "base_samples": N, "workers": workers, "scene": scene_path.name}
print(f"scene {scene_path.name}, {resolution}: h {scene.mesh.h_fracture:g} m / {scene.mesh.h_far:g} m; "
      f"N = {N} base samples, {workers} worker(s); output in {out_dir.resolve()}")
for p in spec.parameters:
    print(f"  {p.key}: {p.distribution.to_dict()}")
for path in spec.paths:
    print(f"  load path {path.name}: {dict(path.schedule) or 'the sample friction from the start'}")

# %% [markdown]
# ## 1. The ensemble
#
# Every sample changes only values the residual reads at evaluation time (friction, dilation
# angle, the in-situ stress ratio, the initializer's schedule), so the mesh and the
# discretization are built once per worker and reused (`Model.rebuild_for` says `"reuse"`; a
# sampled `[rock]` modulus would say `"operators"`, a `[mesh]` key `"mesh"`). A sample that fails
# is a result, recorded with its reason; finished samples are cached in `samples/`, so a rerun
# resumes.

# %%
t0 = time.perf_counter()
res = rd.ensemble(scene, workers=workers, out=out_dir)
wall = time.perf_counter() - t0
ds = res.dataset
ok = res.ok
print(f"{len(res.records)} samples ({res.computed} computed, {res.cached} from the cache) in {wall:.1f} s on "
      f"{res.workers} worker(s); {int(ok.sum())} ok, {int((~ok).sum())} failed")
print("model reuse per sample:", dict(zip(*np.unique(ds["rebuild"].values.astype(str), return_counts=True))))
print("median seconds per sample in the worker:", round(float(np.median(ds["seconds"].values)), 2))
print(ds)
results.update(samples=len(res.records), ok=int(ok.sum()), failed=int((~ok).sum()), seconds=wall,
               files=sorted(p.name for p in out_dir.iterdir()))

# %% [markdown]
# ## 2. How much X0 spreads
#
# The statistics are fields on the mesh over the ok samples (`<field>_stats`: mean, std, p05,
# p50, p95) and, per fracture cell, the probability of each contact state at X0. The ensemble
# wrote maps of them (`spread_u0*.png`, `slip_probability.png`), histograms of every input and
# scalar output (`histograms.png`) and the statistics as VTU (`statistics/`).

# %%
u0 = ds["u0_magnitude_stats"]
p_slip, p_open, p_stick = (ds[f"{k}_probability"].values for k in ("slip", "open", "stick"))
print(f"|u0|: mean {float(u0.sel(statistic='mean').mean()):.3f} m; largest std over the cells "
      f"{float(u0.sel(statistic='std').max()):.3e} m")
print(f"fracture cells that slip in every sample: {int(np.sum(p_slip == 1))}, in none: {int(np.sum(p_slip == 0))}, "
      f"in some: {int(np.sum((p_slip > 0) & (p_slip < 1)))} of {p_slip.size}")
# far from the fractures the stress is the in-situ load: sigma_yy = -rho_s g depth, sigma_xx = k sigma_yy
far = ds["fracture_distance"].values >= float(ds.attrs["far_distance"])
depth = -ds["cell_center"].values[:, 1]
lithostatic = -scene.rock.density * scene.loads.gravity * depth
far_syy = ds["stress_stats"].sel(statistic="mean").values[far, 1]
stress = ds["stress"].values[ok][:, far]
ratio = ds["inputs"].sel(parameter="loads.horizontal_stress_ratio").values[ok]
far_ratio = np.median(stress[:, :, 0] / stress[:, :, 1], axis=1) / ratio
print(f"far from the fractures ({int(far.sum())} cells): median sigma_yy / lithostatic "
      f"{np.median(far_syy / lithostatic[far]):.4f}; median sigma_xx / sigma_yy / k over the samples "
      f"{far_ratio.min():.4f} - {far_ratio.max():.4f}")
results["statistics"] = {
    "u0_mean_min": float(u0.sel(statistic="mean").min()), "u0_std_max": float(u0.sel(statistic="std").max()),
    "u0_p05_le_p50_le_p95": bool(np.all(u0.sel(statistic="p05") <= u0.sel(statistic="p50"))
                                 and np.all(u0.sel(statistic="p50") <= u0.sel(statistic="p95"))),
    "probability_min": float(min(p_slip.min(), p_open.min(), p_stick.min())),
    "probability_max": float(max(p_slip.max(), p_open.max(), p_stick.max())),
    "probability_sum_error": float(np.abs(p_slip + p_open + p_stick - 1.0).max()),
    "far_syy_over_lithostatic_median": float(np.median(far_syy / lithostatic[far])),
    "far_sxx_over_syy_over_ratio_median": far_ratio.tolist(),
    "aperture_hydr_min": float(np.nanmin(ds["aperture_hydr"].values[ok])),
    "residual_aperture": float(scene.fracture.residual_aperture),
}

# %% [markdown]
# ## 3. The friction history matters more than the friction
#
# A healed fault was held at a lower friction while the in-situ load came on, slipped until its
# shear traction fell to that friction's Coulomb bound, and kept that shear when it healed. Its
# largest slip tendency |t_t| / (-t_n) at X0 is then the *history's* friction, not the sample's.
# Coulomb's law bounds the slip tendency of every sample by its own friction.

# %%
paths = ds["sample_path"].values.astype(str)
friction = ds["inputs"].sel(parameter="fracture.friction").values
tendency = ds["slip_tendency_max"].values
slip = ds["slip_cells"].values
fig = Figure(figsize=(10.0, 3.6), layout="constrained")
ax1, ax2 = fig.subplots(1, 2)
by_path = {}
for k, path in enumerate(spec.paths):
    m = ok & (paths == path.name)
    ax1.scatter(friction[m], tendency[m], s=12, label=path.name)
    ax2.scatter(np.full(m.sum(), k) + np.linspace(-0.15, 0.15, m.sum()), slip[m], s=12)
    by_path[path.name] = {"samples": int(m.sum()), "slip_tendency_max": float(np.max(tendency[m])) if m.any() else None,
                          "slip_cells_mean": float(np.mean(slip[m])) if m.any() else None,
                          "history_friction": (float(path.schedule["fracture.friction"][0])
                                               if "fracture.friction" in path.schedule else None)}
ax1.plot([0.5, 0.7], [0.5, 0.7], "k:", lw=1, label="the sample's friction")
ax1.set_xlabel("sampled friction")
ax1.set_ylabel("max slip tendency at X0")
ax1.legend(fontsize=7)
ax2.set_xticks(range(len(spec.paths)), [p.name for p in spec.paths])
ax2.set_ylabel("slipping fracture cells at X0")
FigureCanvasAgg(fig)
fig.savefig(out_dir / "paths.png", dpi=120)
for name, v in by_path.items():
    print(f"  {name:10s} {v['samples']:3d} samples: max slip tendency {v['slip_tendency_max']}, "
          f"mean slipping cells {v['slip_cells_mean']}")
excess = tendency[ok] - friction[ok]
print(f"largest slip tendency above the sample's friction: {np.nanmax(excess):.2e}")
results["paths"] = by_path
results["slip_tendency_excess_max"] = float(np.nanmax(excess))

# %% [markdown]
# Near the fractures the paths give different stresses; far away the stress is the in-situ
# load, whatever the history. `path_envelope.png` draws that against the distance to the nearest
# fracture; the medians near (within `near_distance`) and far (beyond `far_distance`) are:

# %%
pd = res.summary()["path_dependence"]
print(f"spread between the path means: near {pd['spread_near']:.3e}, far {pd['spread_far']:.3e} (relative stress)")
results["path_dependence"] = pd

# %% [markdown]
# ## 4. Which input matters: Sobol' indices
#
# First-order (S1) and total (ST) indices of five outputs, with 95 % bootstrap half-widths
# (`sensitivity.md`, `sensitivity.png`; the method is verified on the Ishigami function in
# `tests/test_sensitivity.py`). At a small N the half-widths are wide: compare them with the
# study of `docs/uncertainty.md`.

# %%
sob = res.sensitivity
print(sob.table())
results["sobol"] = {o: {i: {"S1": float(sob.S1[a, b]), "S1_conf": float(sob.S1_conf[a, b]),
                            "ST": float(sob.ST[a, b]), "ST_conf": float(sob.ST_conf[a, b])}
                        for b, i in enumerate(sob.inputs)} for a, o in enumerate(sob.outputs)}

# %% [markdown]
# ## 5. A failing sample is a result
#
# A normal distribution has tails: friction ~ N(0.6, 0.4) draws some negative friction
# coefficients. Those samples are recorded as failed with the key and the reason; the others
# complete. (In this process, `workers=0`: a handful of samples needs no cluster.)

# %%
raw_tails = copy.deepcopy(raw)
raw_tails["ensemble"] = {"samples": 3, "seed": 0, "sampler": "random",
                         "parameters": {"fracture.friction": {"distribution": "normal", "mean": 0.6, "std": 0.4}}}
tails = rd.scene_from_dict(raw_tails, base_dir=scene_path.parent)
bad = rd.ensemble(tails, workers=0)
for f in bad.failures:
    print(f"  sample {f['sample']}: {f['stop_reason']}: {f['error_message']}")
results["tails"] = {"samples": len(bad.records), "ok": int(bad.ok.sum()), "failures": bad.failures,
                    "friction": bad.dataset["inputs"].values[:, 0].tolist()}

# %%
(out_dir / "results.json").write_text(json.dumps(results, indent=1, default=str) + "\n", encoding="utf-8")
print("wrote", out_dir / "results.json")
