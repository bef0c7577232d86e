"""Salt Cove initializer at two sizes: wall time split, Newton iterations, peak memory.

    python benchmarks/salt_cove_init.py [--sizes small large paper] [--path-dependence]

Sizes (h_fracture, h_far) are chosen to hit the cell counts of the issue's reference runs:
``small`` ~7.5k matrix / 0.9k fracture cells, ``large`` ~34k / 1.6k; ``paper`` is 1 m / 30 m.
Prints mesh / discretize / assemble / solve / other seconds, Newton iterations per initializer
iteration, and peak resident memory. With ``--path-dependence`` it also runs the friction
histories 0.0 and 0.5 restored to 0.6 after three iterations and prints the far-field
(> 100 m from any fracture) and near-fracture (< 10 m) differences of u0 against the
constant-friction run. Absolute times depend on the machine; read the ratios. Not a test.
"""
from __future__ import annotations

import argparse
import platform
import resource
import time

import numpy as np
from scipy.spatial import cKDTree

import refstate_dfm as rd
from refstate_dfm.cli import demo_scene

SIZES = {"small": (2.0, 60.0), "large": (1.0, 11.0), "paper": (1.0, 30.0)}


def run(hf: float, hfar: float, schedule: list[float] | None = None):
    over = {"mesh.h_fracture": hf, "mesh.h_far": hfar}
    scene, _ = demo_scene(over)
    t0 = time.perf_counter()
    model = rd.build(scene)
    init = model.initialize(schedule=None if schedule is None else {"fracture.friction": tuple(schedule)})
    total = time.perf_counter() - t0
    return model, init, total


def report(name: str, model, init, total: float) -> None:
    t = model.timings
    other = total - t["mesh"] - t["discretize"] - t["assemble"] - t["solve"]
    nc, nf = model.mdg.matrix.num_cells, model.mdg.fracture.num_cells
    print(f"\n[{name}] {nc} matrix cells, {nf} fracture cells, {model.dofs()['total']} unknowns; "
          f"converged {init.converged} ({init.stop_reason})")
    print(f"  seconds: mesh {t['mesh']:.2f}, discretize {t['discretize']:.2f}, assemble {t['assemble']:.2f}, "
          f"solve {t['solve']:.2f}, other {other:.2f}, total {total:.2f}; solve share {t['solve'] / total:.2f}")
    print(f"  Newton iterations per initializer iteration: {[h.newton_iterations for h in init.history]}")
    print(f"  open/stick/slip of the last iteration: {init.history[-1].open}/{init.history[-1].stick}/"
          f"{init.history[-1].slip}")
    print(f"  peak resident memory {resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024:.0f} MB")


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
    ap.add_argument("--path-dependence", action="store_true")
    args = ap.parse_args()
    print(f"# machine: {platform.machine()} {platform.processor()}, python {platform.python_version()}")
    for name in args.sizes:
        report(name, *run(*SIZES[name]))
        if args.path_dependence:
            path_dependence(*SIZES[name])


if __name__ == "__main__":
    main()
