"""The contact traction at an intersection and at the tips under refinement (issue 18's diagnosis).

    python benchmarks/intersection_traction.py [--levels 0.04 0.02 0.01 0.005 0.0025]
                                               [--graded 0.02 0.01] [--ratio 0.05]
                                               [--out docs/data/accuracy/x_intersection_traction.json]

The X of ``examples/scenes/x_intersection.toml`` (two 0.85 m fractures crossing at 90 degrees in
a unit square) under an anisotropic load (``loads.stress = [-2e6, -1e6, 0]``, friction 0.3; the
fractures stick), meshed uniformly (``tip_refinement = intersection_refinement = 1``) at
``--levels`` and graded towards the tips and the intersection at ``--graded`` (``--ratio``). Along
the fracture y = x, per run and per side of the intersection (the other fracture's slip makes the
normal traction jump there): the jump (the sides' linear fits over 0.05 < |r| < 0.2 m extrapolated
to r = 0), the normal traction of the cell next to the intersection against its side's fit
extrapolated to the cell, and the tip cells' normal traction against their side's fit value at
0.2 m. A local error that does not shrink with h shows as a constant deviation, a singularity as
a growing one. Not a test.
"""
from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

import refstate_dfm as rd
from refstate_dfm.scene import load_scene

SCENE = Path(__file__).resolve().parents[1] / "examples" / "scenes" / "x_intersection.toml"
LOAD = {"loads.stress": [-2.0e6, -1.0e6, 0.0], "fracture.friction": 0.3}


def run(h: float, ratio: float) -> dict:
    scene = load_scene(SCENE).replace(**{"mesh.h_fracture": h, "mesh.tip_refinement": ratio,
                                         "mesh.intersection_refinement": ratio, **LOAD})
    t0 = time.perf_counter()
    model = rd.build(scene)
    init = model.initialize()
    f = model.fields(init.reference)
    xc, t = f["fracture_cell_centers"], f["traction"]
    on = np.abs(xc[:, 0] - xc[:, 1]) < 1e-9  # the fracture y = x
    r = np.linalg.norm(xc[on] - 0.5, axis=1) * np.sign(xc[on, 0] - 0.5)  # signed distance along it
    tn = t[on, 1]
    near, tips, fit0 = [], [], []
    for side in (-1.0, 1.0):  # per side of the intersection
        m = np.sign(r) == side
        band = m & (np.abs(r) > 0.05) & (np.abs(r) < 0.2)
        line = np.polyfit(r[band], tn[band], 1)  # the smooth traction of this side
        i = np.flatnonzero(m)[np.argmin(np.abs(r[m]))]  # the cell touching the intersection
        k = np.flatnonzero(m)[np.argmax(np.abs(r[m]))]  # the tip cell
        near.append(float(tn[i] / np.polyval(line, r[i]) - 1))
        tips.append(float(tn[k] / np.polyval(line, 0.2 * side) - 1))
        fit0.append(float(np.polyval(line, 0.0)))
    last = init.history[-1]
    return {"h_fracture": h, "ratio": ratio, "cells": int(model.mdg.matrix.num_cells),
            "fracture_cells": int(model.mdg.fracture.num_cells), "converged": bool(init.converged),
            "states": [int(last.open), int(last.stick), int(last.slip)],
            "max_slip": float(np.abs(f["jump"][on, 0]).max()),
            "jump_at_intersection": float(fit0[1] / fit0[0] - 1),
            "intersection_deviation": near, "tip_deviation": tips, "seconds": time.perf_counter() - t0}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--levels", type=float, nargs="+", default=[0.04, 0.02, 0.01, 0.005, 0.0025])
    ap.add_argument("--graded", type=float, nargs="+", default=[0.02, 0.01])
    ap.add_argument("--ratio", type=float, default=0.05)
    ap.add_argument("--out", default="docs/data/accuracy/x_intersection_traction.json")
    a = ap.parse_args()
    rows = [run(h, 1.0) for h in a.levels] + [run(h, a.ratio) for h in a.graded]
    print("| h_fracture | grading | cells | fracture cells | states o/st/sl | t_n jump at the intersection | "
          "intersection cells (left, right) | tip cells (left, right) |")
    print("|---|---|---|---|---|---|---|---|")

    def pct(v: list[float]) -> str:
        return ", ".join(f"{100 * d:+.2f} %" for d in v)

    for r in rows:
        print(f"| {r['h_fracture']:g} | {r['ratio']:g} | {r['cells']} | {r['fracture_cells']} | "
              f"{'/'.join(map(str, r['states']))} | {pct([r['jump_at_intersection']])} | "
              f"{pct(r['intersection_deviation'])} | {pct(r['tip_deviation'])} |")
    Path(a.out).parent.mkdir(parents=True, exist_ok=True)
    Path(a.out).write_text(json.dumps({"scene": str(SCENE.name), "load": LOAD, "rows": rows}, indent=1) + "\n")


if __name__ == "__main__":
    main()
