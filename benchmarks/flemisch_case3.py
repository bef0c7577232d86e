"""Flemisch et al. 2018 flow benchmark case 3 (examples/scenes/benchmarks): matrix pressure of
cases 3a and 3b with the blocking fractures drawn red, written to docs/figures/benchmarks/.

    python benchmarks/flemisch_case3.py

Not a test (tests/test_flemisch_benchmarks.py checks mass conservation and the blocking); the
published reference profiles are not in the project's data and are not compared.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.collections import LineCollection
from matplotlib.figure import Figure
from matplotlib.tri import Triangulation

import refstate_dfm as rd

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    out = ROOT / "docs" / "figures" / "benchmarks"
    out.mkdir(parents=True, exist_ok=True)
    fig = Figure(figsize=(11.0, 4.8))
    for ax, case in zip(fig.subplots(1, 2), ("3a", "3b")):
        model = rd.build(rd.load_scene(ROOT / "examples" / "scenes" / "benchmarks" / f"flemisch2018_case{case}.toml"))
        ref = model.zero_reference()
        res = model.solve_step(ref, np.inf)
        f = model.fields(ref, res.x)
        g, fr = model.mdg.matrix, model.mdg.fracture
        tri = Triangulation(g.nodes[:, 0], g.nodes[:, 1], g.cell_nodes)
        pc = ax.tripcolor(tri, facecolors=f["pressure"], cmap="viridis", shading="flat", vmin=1.0, vmax=4.0)
        blocking = f["fracture_permeability"] < 1.0
        segs = fr.nodes[fr.cell_nodes]
        ax.add_collection(LineCollection(segs[~blocking], colors="w", linewidths=1.2))
        ax.add_collection(LineCollection(segs[blocking], colors="r", linewidths=2.0))
        ax.set_aspect("equal")
        ax.set_xlim(0, 1)
        ax.set_ylim(0, 1)
        ax.set_title(f"case {case}: {g.num_cells} matrix cells; blocking fractures red")
        fig.colorbar(pc, ax=ax, label="matrix pressure", shrink=0.85)
        print(f"case {case}: {g.num_cells} matrix cells, {fr.num_cells} fracture cells, "
              f"Newton {res.iterations}")
    path = out / "flemisch_case3.png"
    fig.savefig(path, dpi=110, bbox_inches="tight")
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
