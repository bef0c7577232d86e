"""Salt Cove initializer at two sizes: wall time split, cost in factorizations, peak memory.

    python benchmarks/salt_cove_init.py [--sizes small large paper] [--repeat 3] [--lu-repeat 3]
                                        [--path-dependence] [--coarse-predictor 0 2]

Sizes (h_fracture, h_far) are chosen to hit the cell counts of the issue's reference runs:
``small`` ~7.5k matrix / 0.9k fracture cells, ``large`` ~34k / 1.6k (1 m / 10.8 m); ``paper``
is 1 m / 30 m. Prints mesh / discretize / assemble / solve / other seconds, Newton iterations
per initializer iteration, the linear-solver work (symbolic analyses, numeric factorizations,
reused factorizations, linear solves), the time of one factorization of the model's own
Jacobian at X0 (a fresh solver: analysis and numeric factorization, the fastest of
``--lu-repeat``), the initialization's cost in LU-equivalents (initializer seconds / that
time) and peak resident memory (after the initialization, before the extra factorization).
``--repeat``: initialize that many freshly built models and report each and the fastest
(the machine may be shared: the load average is printed with every run). With
``--path-dependence`` it also runs the friction histories 0.0 and 0.5 restored to 0.6 after
three iterations and prints the far-field (> 100 m from any fracture) and near-fracture
(< 10 m) differences of u0 against the constant-friction run. Absolute times depend on the
machine; read the ratios. ``--coarse-predictor``: the values of
``initialization.coarse_predictor`` to run at each size (0: the plain start; 2: the nested start
from the 2x coarser mesh, whose cells, Newton iterations, factorizations and seconds are printed,
its seconds inside the initializer's); with several values the runs alternate in one process.
Not a test.
"""
from __future__ import annotations

import argparse
import os
import platform
import resource
import time

import numpy as np
from scipy.spatial import cKDTree

import refstate_dfm as rd
from refstate_dfm.cli import demo_scene
from refstate_dfm.initialization.fixed_point import factorization_seconds

SIZES = {"small": (2.0, 60.0), "large": (1.0, 10.8), "paper": (1.0, 30.0)}


def run(hf: float, hfar: float, schedule: list[float] | None = None, coarse: float = 0.0):
    over = {"mesh.h_fracture": hf, "mesh.h_far": hfar, "initialization.coarse_predictor": coarse}
    scene, _ = demo_scene(over)
    t0 = time.perf_counter()
    model = rd.build(scene)
    init = model.initialize(schedule=None if schedule is None else {"fracture.friction": tuple(schedule)})
    total = time.perf_counter() - t0
    return model, init, total


def _load() -> str:
    return "load average " + " / ".join(f"{v:.2f}" for v in os.getloadavg())


def report(name: str, model, init, total: float, lu: float, rss_mb: float) -> None:
    t = model.timings
    other = total - t["mesh"] - t["discretize"] - t["assemble"] - t["solve"]
    nc, nf = model.mdg.matrix.num_cells, model.mdg.fracture.num_cells
    print(f"\n[{name}] {nc} matrix cells, {nf} fracture cells, {model.dofs()['total']} unknowns; "
          f"converged {init.converged} ({init.stop_reason}); {_load()}")
    print(f"  seconds: mesh {t['mesh']:.2f}, discretize {t['discretize']:.2f}, assemble {t['assemble']:.2f}, "
          f"solve {t['solve']:.2f}, other {other:.2f}, total {total:.2f}; solve share {t['solve'] / total:.2f}")
    print(f"  Newton iterations per initializer iteration: {[h.newton_iterations for h in init.history]}")
    w = init.linear
    print(f"  linear algebra: {w.analyses} analyses ({w.seconds_analysis:.2f} s), {w.factorizations} numeric "
          f"factorizations ({w.seconds_factorization:.2f} s), {w.reused} reused, {w.refreshed} refreshed, "
          f"{w.solves} solves ({w.seconds_solve:.2f} s); per iteration "
          f"{[h.factorizations for h in init.history]} factorizations")
    print(f"  initializer {init.seconds:.2f} s; one factorization of the Jacobian at X0 {lu:.2f} s "
          f"-> cost {init.seconds / lu:.2f} LU-equivalents (against the run's own fresh factorization of the "
          f"reduced Newton matrix, {init.lu_seconds_run or 0:.2f} s: {init.lu_equivalents or 0:.2f})")
    print(f"  open/stick/slip of the last iteration: {init.history[-1].open}/{init.history[-1].stick}/"
          f"{init.history[-1].slip}")
    print(f"  peak resident memory {rss_mb:.0f} MB (after the initialization)")
    cs = init.coarse_start
    if cs is not None:
        print(f"  nested start (coarse_predictor {cs.factor:g}): {cs.matrix_cells} matrix / {cs.fracture_cells} "
              f"fracture cells, {cs.newton_iterations} Newton iterations, {cs.factorizations} factorizations, "
              f"build {cs.seconds_build:.2f} s + step {cs.seconds_step:.2f} s (in the initializer's seconds)"
              + (f"; failed: {cs.failure}" if cs.failure else ""))


def measure(name: str, hf: float, hfar: float, lu_repeat: int, coarse: float = 0.0) -> tuple[float, float]:
    model, init, total = run(hf, hfar, coarse=coarse)
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    lu = factorization_seconds(model, init.reference, repeat=lu_repeat)
    report(name, model, init, total, lu, rss)
    return init.seconds, lu


def path_dependence(hf: float, hfar: float) -> None:
    base_model, base, _ = run(hf, hfar)
    f0 = base_model.fields(base.reference)
    fr = base_model.mdg.fracture
    dist = cKDTree(np.vstack([fr.nodes, fr.cell_centers])).query(f0["cell_centers"])[0]
    far, near = dist > 100.0, dist < 10.0
    for mu0 in (0.0, 0.5):
        model, init, _ = run(hf, hfar, [mu0, mu0, mu0, 0.6])
        f = model.fields(init.reference)
        du = np.linalg.norm(f["displacement"] - f0["displacement"], axis=1)
        dt = np.linalg.norm(f["traction"] - f0["traction"], axis=1)
        u = np.linalg.norm(f0["displacement"], axis=1)
        ds = np.linalg.norm(f["stress"] - f0["stress"], axis=1)  # rigid-motion invariant
        s0 = np.linalg.norm(f0["stress"], axis=1)
        print(f"  friction {mu0} -> 0.6: |du0| far (>100 m) max {du[far].max():.2e} m "
              f"(rel {du[far].max() / u[far].max():.1e}), "
              f"near (<10 m) max {du[near].max():.2e} m (rel {du[near].max() / u[near].max():.1e}); "
              f"stress difference far max {ds[far].max() / s0[far].max():.1e}, "
              f"near {ds[near].max() / s0[near].max():.1e} (rel); "
              f"contact traction difference max {dt.max():.3e} Pa (rel {dt.max() / np.abs(f0['traction']).max():.1e}); "
              f"iterations {len(init.history)}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", nargs="+", default=["small", "large"], choices=sorted(SIZES))
    ap.add_argument("--repeat", type=int, default=1, help="initializations per size (fresh models)")
    ap.add_argument("--lu-repeat", type=int, default=3, help="timed factorizations at X0 (fastest kept)")
    ap.add_argument("--path-dependence", action="store_true")
    ap.add_argument("--coarse-predictor", nargs="+", type=float, default=[0.0],
                    help="initialization.coarse_predictor values to run (0: plain start)")
    args = ap.parse_args()
    print(f"# machine: {platform.machine()} {platform.processor()}, {os.cpu_count()} cpus, "
          f"python {platform.python_version()}; {_load()}")
    for name in args.sizes:
        runs: dict[float, list[tuple[float, float]]] = {c: [] for c in args.coarse_predictor}
        for _ in range(max(1, args.repeat)):  # alternating the variants
            for c in args.coarse_predictor:
                runs[c].append(measure(f"{name}, coarse_predictor {c:g}", *SIZES[name], args.lu_repeat, c))
        for c, rs in runs.items():
            if len(rs) > 1:
                best, lu = min(r[0] for r in rs), min(r[1] for r in rs)
                print(f"  [{name}, coarse_predictor {c:g}] fastest of {len(rs)}: initializer {best:.2f} s, "
                      f"factorization {lu:.2f} s, cost {best / lu:.2f} LU-equivalents")
        if args.path_dependence:
            path_dependence(*SIZES[name])


if __name__ == "__main__":
    main()
