"""The Salt Cove study of docs/uncertainty.md: an ensemble of reference states and its Sobol' indices.

    python benchmarks/uncertainty_study.py [--base-samples 32] [--workers 2] [--out /tmp/uncertainty_study]
                                           [--figures docs/figures/uncertainty] [--coarse]

The scene is ``examples/scenes/salt_cove_ensemble.toml`` (Salt Cove at the demo resolution
2 m / 50 m; ``--coarse``: 4 m / 100 m) with uncertain friction (0.5-0.7), horizontal stress ratio
(0.2-0.35), dilation angle (0.05-0.15 rad) and four friction histories, plus an
``[ensemble.sensitivity]`` table: the samples are a Saltelli design of ``N`` base samples in the
D = 4 inputs (the load path is the fourth, categorical), ``N (D + 2)`` initializations; every row
is also a draw from the input distribution, so the same samples give the statistics, the maps and
the path-dependence envelope. Writes into ``--figures``: the spread and slip-probability maps, the
histograms, the path envelope, the slip tendency per load path (``paths.png``), the Sobol' bar
chart, the convergence of the indices with N (``sobol_convergence.png``), the two tables
(``sensitivity.txt``, ``sobol_convergence.txt``) and ``study.json`` with every number the docs
page quotes (times, samples, failures, statistics, indices, convergence). The ensemble's own files (``ensemble.nc``,
VTU, per-sample cache: the study resumes) go to ``--out``. Not a test.
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import shutil
import time
import tomllib
from pathlib import Path

import numpy as np

import refstate_dfm as rd
from refstate_dfm.ensemble import sensitivity as sens

ROOT = Path(__file__).resolve().parents[1]
SCENE = ROOT / "examples" / "scenes" / "salt_cove_ensemble.toml"
#: the Sobol' outputs of the study (scalar outputs of refstate_dfm.ensemble.spec.SCALAR_OUTPUTS)
OUTPUTS = ["u0_near_mean", "u0_far_mean", "slip_cells", "open_cells", "slip_tendency_max"]
FIGURES = ["spread_u0.png", "spread_u0_zoom.png", "slip_probability.png", "histograms.png", "path_envelope.png",
           "sensitivity.png"]


def study_scene(base_samples: int, coarse: bool):
    raw = tomllib.loads(SCENE.read_text(encoding="utf-8"))
    raw["ensemble"]["samples"] = base_samples
    raw["ensemble"]["sensitivity"] = {"outputs": OUTPUTS}
    if coarse:
        raw["mesh"].update(h_fracture=4.0, h_far=100.0)
    return rd.scene_from_dict(raw, base_dir=SCENE.parent)


def plot_convergence(conv: sens.SobolConvergence, path: Path) -> Path:
    """ST (solid) and S1 (dashed) of every input vs the base samples N, one panel per output."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    first = conv.results[0]
    n_out = len(first.outputs)
    fig = Figure(figsize=(3.3 * n_out, 3.2), layout="constrained")
    axes = fig.subplots(1, n_out, squeeze=False)[0]
    ns = np.array(conv.ns)
    for o, ax in enumerate(axes):
        for j, name in enumerate(first.inputs):
            st = np.array([r.ST[o, j] for r in conv.results])
            s1 = np.array([r.S1[o, j] for r in conv.results])
            line = ax.plot(ns, st, "-o", ms=3, label=f"{name} $S_T$")[0]
            ax.plot(ns, s1, "--", color=line.get_color(), lw=1)
        ax.set_xscale("log", base=2)
        ax.set_xlabel("base samples N")
        ax.set_title(first.outputs[o], fontsize=9)
        ax.axhline(0.0, color="0.5", lw=0.6)
    axes[0].set_ylabel("Sobol' index ($S_T$ solid, $S_1$ dashed)")
    axes[-1].legend(fontsize=7)
    FigureCanvasAgg(fig)
    fig.savefig(path, dpi=120)
    return path


def plot_paths(ds, spec, path: Path) -> Path:
    """Per load path: the largest slip tendency at X0 against the sampled friction, and the
    number of slipping fracture cells."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    ok = np.asarray(ds["ok"].values, dtype=bool)
    paths = np.asarray(ds["sample_path"].values).astype(str)
    friction = ds["inputs"].sel(parameter="fracture.friction").values
    fig = Figure(figsize=(10.0, 3.6), layout="constrained")
    ax1, ax2 = fig.subplots(1, 2)
    for k, p in enumerate(spec.paths):
        m = ok & (paths == p.name)
        ax1.scatter(friction[m], ds["slip_tendency_max"].values[m], s=8, label=p.name)
        ax2.boxplot(ds["slip_cells"].values[m], positions=[k], widths=0.5)
    ax1.plot([0.5, 0.7], [0.5, 0.7], "k:", lw=1, label="the sample's friction")
    ax1.set_xlabel("sampled friction")
    ax1.set_ylabel("max slip tendency |t_t| / (-t_n) at X0")
    ax1.legend(fontsize=7)
    ax2.set_xticks(range(len(spec.paths)), [p.name for p in spec.paths])
    ax2.set_ylabel("slipping fracture cells at X0")
    FigureCanvasAgg(fig)
    fig.savefig(path, dpi=120)
    return path


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--base-samples", type=int, default=32, help="Saltelli base samples N (a power of 2)")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", type=Path, default=Path("/tmp/uncertainty_study"))
    ap.add_argument("--figures", type=Path, default=ROOT / "docs" / "figures" / "uncertainty")
    ap.add_argument("--coarse", action="store_true", help="4 m / 100 m instead of the demo resolution 2 m / 50 m")
    args = ap.parse_args()
    scene = study_scene(args.base_samples, args.coarse)
    load0 = os.getloadavg()[0]
    t0 = time.perf_counter()
    last = [t0]

    def progress(rec, done, total):
        if done % 20 == 0 or done == total or time.perf_counter() - last[0] > 60:
            last[0] = time.perf_counter()
            print(f"  {done}/{total} samples ({time.perf_counter() - t0:.0f} s)", flush=True)

    res = rd.ensemble(scene, workers=args.workers, out=args.out, progress=progress)
    wall = time.perf_counter() - t0
    ds, spec = res.dataset, res.spec
    ok = res.ok
    print(f"{len(res.records)} samples in {wall:.0f} s on {res.workers} worker(s); {int((~ok).sum())} failed; "
          f"{res.cached} from the cache")
    args.figures.mkdir(parents=True, exist_ok=True)
    for name in FIGURES:
        if (args.out / name).exists():
            shutil.copy2(args.out / name, args.figures / name)
    plot_paths(ds, spec, args.figures / "paths.png")
    # convergence of the indices with N (prefixes of the design)
    table = res.samples
    ns = [n for n in (4, 8, 16, 32, 64, 128, 256, 512) if n <= args.base_samples]
    conv = sens.convergence(list(table.design_names), table.design,
                            {o: np.where(ok, np.asarray(ds[o].values, dtype=float), np.nan) for o in OUTPUTS},
                            ns, seed=spec.seed)
    plot_convergence(conv, args.figures / "sobol_convergence.png")
    (args.figures / "sobol_convergence.txt").write_text(conv.table() + "\n", encoding="utf-8")
    (args.figures / "sensitivity.txt").write_text(res.sensitivity.table() + "\n", encoding="utf-8")
    summary = res.summary()
    seconds = np.asarray(ds["seconds"].values, dtype=float)
    newton = np.asarray(ds["newton_iterations"].values, dtype=float)
    paths = np.asarray(ds["sample_path"].values, dtype=object)
    per_path = {}
    for p in spec.paths:
        m = ok & (paths == p.name)
        per_path[p.name] = {"samples": int((paths == p.name).sum()), "ok": int(m.sum()),
                            "seconds_median": float(np.median(seconds[m])) if m.any() else None,
                            "newton_median": float(np.median(newton[m])) if m.any() else None,
                            "slip_cells_mean": float(np.mean(ds["slip_cells"].values[m])) if m.any() else None,
                            "u0_near_mean_mean": float(np.mean(ds["u0_near_mean"].values[m])) if m.any() else None}
    st = ds["slip_probability"].values if "slip_probability" in ds else np.zeros(0)
    out = {
        "machine": f"{platform.node()} ({os.cpu_count()} cores)", "load_average_start": load0,
        "load_average_end": os.getloadavg()[0],
        "mesh": {"h_fracture": scene.mesh.h_fracture, "h_far": scene.mesh.h_far,
                 "matrix_cells": int(ds.sizes["cell"]), "fracture_cells": int(ds.sizes.get("fracture_cell", 0))},
        "base_samples": args.base_samples, "samples": len(res.records), "workers": res.workers,
        "wall_seconds": wall, "timings": res.timings, "cached": res.cached,
        "sample_seconds": {"median": float(np.median(seconds[ok])), "p95": float(np.percentile(seconds[ok], 95)),
                           "sum": float(np.nansum(seconds))},
        "newton_iterations": {"median": float(np.median(newton[ok])), "max": float(np.max(newton[ok]))},
        "failed": int((~ok).sum()), "failures": res.failures[:20], "per_path": per_path,
        "slip_probability": {"cells_always": int(np.sum(st >= 1.0)), "cells_never": int(np.sum(st <= 0.0)),
                             "cells_between": int(np.sum((st > 0) & (st < 1)))},
        "outputs": summary["outputs"], "path_dependence": summary.get("path_dependence"),
        "sensitivity": summary.get("sensitivity"),
        "convergence": {o: {str(n): {i: {"S1": float(r.S1[a, b]), "ST": float(r.ST[a, b]),
                                         "ST_conf": float(r.ST_conf[a, b])}
                                     for b, i in enumerate(r.inputs)} for n, r in zip(conv.ns, conv.results)}
                        for a, o in enumerate(conv.results[0].outputs)},
    }
    (args.figures / "study.json").write_text(json.dumps(out, indent=1, default=str) + "\n", encoding="utf-8")
    print(res.sensitivity.table())
    print(json.dumps({k: out[k] for k in ("samples", "wall_seconds", "failed", "sample_seconds", "per_path",
                                          "path_dependence", "slip_probability")}, indent=1, default=str))


if __name__ == "__main__":
    main()
