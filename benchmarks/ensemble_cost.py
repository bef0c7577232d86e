"""What an ensemble sample costs: per-sample marginal cost vs a fresh init, and 2 vs 1 workers.

    python benchmarks/ensemble_cost.py [--samples 64] [--repeat 1] [--scene examples/scenes/salt_cove_ensemble.toml]

On Salt Cove at the demo resolution (2 m / 50 m, ``refstate-dfm demo``) with the uncertain
friction (0.5-0.7), horizontal stress ratio (0.2-0.35) and dilation angle (0.05-0.15) of
``examples/scenes/salt_cove_ensemble.toml`` (its load paths are left out here: a healed friction
history costs more Newton iterations than the base scene, which would mix path cost into the
comparison). Measured in one run, in this order:

1. **fresh init** (a new process per measurement, one BLAS/MKL thread as the Dask workers):
   ``refstate-dfm init SCENE --json`` (interpreter start, imports, mesh, discretization,
   initializer, summary; what a wrapper script pays per sample), and ``rd.build(scene)`` +
   ``model.initialize()`` timed inside a fresh process (without the interpreter start and the
   imports);
2. **N samples on 1 worker**: ``rd.ensemble(scene, workers=1, samples=N)`` wall time (cluster
   start, meshing, the worker's base model, every sample, the dataset; no files written); the
   per-sample marginal cost is that time / N;
3. **N samples on 2 workers**: the same with ``workers=2``; speedup = time(1) / time(2);
   with ``--repeat R`` steps 2 and 3 alternate R times and the best time of each counts (other
   work on a shared 2-core machine slows the 2-worker run most);
4. fresh init again (the two fresh measurements bracket the ensembles; their mean counts).

Targets (issue 16): marginal / fresh init <= 0.5, speedup >= 1.6 on 2 cores. It also checks that
the 1- and 2-worker datasets are bitwise identical. Absolute times depend on the machine and its
load; the ratios are what to read. Not a test.
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

import refstate_dfm as rd

ROOT = Path(__file__).resolve().parents[1]
ONE_THREAD = {"OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1"}

IN_PROCESS = """
import json, sys, time
import refstate_dfm as rd
scene = rd.load_scene(sys.argv[1])
t0, c0 = time.perf_counter(), time.process_time()
model = rd.build(scene)
t1 = time.perf_counter()
init = model.initialize()
t2, c2 = time.perf_counter(), time.process_time()
print(json.dumps({"build": t1 - t0, "initialize": t2 - t1, "total": t2 - t0, "cpu": c2 - c0,
                  "converged": init.converged, "newton": [h.newton_iterations for h in init.history]}))
"""


def _children_cpu() -> float:
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def fresh_cli(scene_file: Path) -> tuple[float, float]:
    """(wall, CPU) seconds of ``refstate-dfm init SCENE --json`` in a new process."""
    env = {**os.environ, **ONE_THREAD}
    t0, c0 = time.perf_counter(), _children_cpu()
    out = subprocess.run([sys.executable, "-m", "refstate_dfm", "init", str(scene_file), "--json"],
                         capture_output=True, text=True, env=env, check=False)
    wall, cpu = time.perf_counter() - t0, _children_cpu() - c0
    if out.returncode != 0:
        raise SystemExit(f"refstate-dfm init failed: {out.stderr[-2000:]}")
    return wall, cpu


def fresh_in_process(scene_file: Path) -> dict:
    env = {**os.environ, **ONE_THREAD}
    out = subprocess.run([sys.executable, "-c", IN_PROCESS, str(scene_file)], capture_output=True, text=True,
                         env=env, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def bench_scene(src: Path):
    """The scene of ``src`` without its load paths (see the module docstring); its model is the
    file's (the [ensemble] table does not enter a fresh init)."""
    import tomllib

    raw = tomllib.loads(src.read_text(encoding="utf-8"))
    raw["ensemble"].pop("paths", None)
    return rd.scene_from_dict(raw, base_dir=src.parent)


def same(a, b) -> list[str]:
    bad = []
    for k in a.data_vars:
        if k == "seconds":
            continue
        va, vb = a[k].values, b[k].values
        ok = np.array_equal(va, vb, equal_nan=True) if va.dtype.kind in "fc" else np.array_equal(va, vb)
        if not ok:
            bad.append(k)
    return bad


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int, default=64)
    ap.add_argument("--repeat", type=int, default=1,
                    help="run the 1- and 2-worker ensembles this many times, alternating; the best times count")
    ap.add_argument("--scene", type=Path, default=ROOT / "examples" / "scenes" / "salt_cove_ensemble.toml")
    args = ap.parse_args()
    print(f"{platform.node()} ({platform.machine()}, {os.cpu_count()} cores), Python {platform.python_version()}; "
          f"load average {os.getloadavg()[0]:.2f}")
    scene_file = args.scene
    scene = bench_scene(scene_file)
    print(f"scene {args.scene.name} (paths left out): h {scene.mesh.h_fracture:g} m / {scene.mesh.h_far:g} m, "
          f"parameters {list(scene.ensemble.keys)}, N = {args.samples}")
    cli = [fresh_cli(scene_file)]
    inproc = [fresh_in_process(scene_file)]
    print(f"fresh init: refstate-dfm init {cli[0][0]:.2f} s (CPU {cli[0][1]:.2f} s); build + initialize "
          f"{inproc[0]['total']:.2f} s (CPU {inproc[0]['cpu']:.2f} s; build {inproc[0]['build']:.2f}, initialize "
          f"{inproc[0]['initialize']:.2f}; Newton {inproc[0]['newton']})", flush=True)
    runs: dict[int, tuple] = {}
    for workers in (1, 2) * args.repeat:
        load = os.getloadavg()[0]
        t0 = time.perf_counter()
        res = rd.ensemble(scene, workers=workers, samples=args.samples)
        wall = time.perf_counter() - t0
        if workers not in runs or wall < runs[workers][1]:
            runs[workers] = (res, wall)
        per = np.array([r.seconds for r in res.records])
        cpu = np.array([r.cpu_seconds for r in res.records])
        newton = res.dataset["newton_iterations"].values
        busy = cpu.sum() / (res.timings["samples"] * workers)  # < 1: the workers waited (other load, the ends)
        print(f"{workers} worker(s) (load average before {load:.2f}, CPU use of the workers {busy:.2f}): "
              f"{wall:.1f} s for {args.samples} samples "
              f"({len(res.failures)} failed): {wall / args.samples:.2f} s per sample; in the worker per sample: "
              f"median {np.median(per):.2f} s wall, {np.median(cpu):.2f} s CPU (first sample {per[0]:.2f} s, "
              f"with the base model); Newton per sample {newton.min():.0f}-{newton.max():.0f}; "
              f"{', '.join(f'{k} {v:.1f} s' for k, v in res.timings.items())}", flush=True)
    cli.append(fresh_cli(scene_file))
    inproc.append(fresh_in_process(scene_file))
    print(f"fresh init again: refstate-dfm init {cli[1][0]:.2f} s (CPU {cli[1][1]:.2f} s); build + initialize "
          f"{inproc[1]['total']:.2f} s (CPU {inproc[1]['cpu']:.2f} s)")
    (r1, t1), (r2, t2) = runs[1], runs[2]
    n = args.samples
    marginal = t1 / n
    marginal_cpu = float(np.mean([r.cpu_seconds for r in r1.records[1:]]))  # without the base model's build
    cli_wall, cli_cpu = float(np.mean([c[0] for c in cli])), float(np.mean([c[1] for c in cli]))
    in_wall, in_cpu = float(np.mean([x["total"] for x in inproc])), float(np.mean([x["cpu"] for x in inproc]))
    differ = same(r1.dataset, r2.dataset)
    print("\nresults (wall time: the issue's definition; CPU time: the same ratios, insensitive to other load)")
    print(f"  per-sample marginal cost, 1 worker: wall {marginal:.2f} s (ensemble / N), CPU {marginal_cpu:.2f} s "
          f"(per sample in the worker)")
    print(f"  / fresh `refstate-dfm init` (wall {cli_wall:.2f} s, CPU {cli_cpu:.2f} s): "
          f"wall {marginal / cli_wall:.2f}, CPU {marginal_cpu / cli_cpu:.2f}   (target <= 0.5)")
    print(f"  / fresh build + initialize (wall {in_wall:.2f} s, CPU {in_cpu:.2f} s): wall {marginal / in_wall:.2f}, "
          f"CPU {marginal_cpu / in_cpu:.2f}")
    print(f"  speedup 2 workers vs 1: {t1 / t2:.2f}   (target >= 1.6; best of {args.repeat} each)")
    print(f"  1- vs 2-worker datasets bitwise equal: {not differ}" + (f" (differ: {differ})" if differ else ""))
    print(f"  load average at the end {os.getloadavg()[0]:.2f} (2 cores: other work on the machine slows the "
          f"2-worker run most)")

if __name__ == "__main__":
    main()
