"""Time cleaning, gmsh meshing and grid construction for Salt Cove at several fracture sizes.

    python benchmarks/mesh_pipeline.py [--sizes 2 1 0.5 0.25] [--h-far 30]

Prints a table with the seconds of each stage and the grid-construction time as a ratio of the
gmsh time (target <= 1: grid construction is vectorized, no Python loops over cells or faces).
Absolute times depend on the machine; the ratio is the result. Not a test.
"""
from __future__ import annotations

import argparse
import platform
import time

from refstate_dfm.data import salt_cove
from refstate_dfm.geometry.cleanup import clean_network
from refstate_dfm.geometry.mesher import mesh_network
from refstate_dfm.geometry.network import read_network_csv
from refstate_dfm.grids.mdgrid import build_mdgrid


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=float, nargs="+", default=[2.0, 1.0, 0.5, 0.25])
    ap.add_argument("--h-far", type=float, default=30.0)
    args = ap.parse_args()
    box, segments = read_network_csv(salt_cove(vertical=True))
    print(f"# machine: {platform.machine()} {platform.processor()} python {platform.python_version()}")
    print(f"{'h_frac':>7} {'cells':>8} {'frac':>6} {'clean_s':>8} {'gmsh_s':>8} {'grid_s':>8} {'grid/gmsh':>9} "
          f"{'us/cell':>8}")
    for h in args.sizes:
        t0 = time.perf_counter()
        network, _ = clean_network(segments, box, 1e-3)
        t1 = time.perf_counter()
        mesh = mesh_network(network, box, h, args.h_far, quiet=True)
        t2 = time.perf_counter()
        md = build_mdgrid(mesh, box)
        md.cell_block  # noqa: B018 - include the block labelling in the timing
        t3 = time.perf_counter()
        nc = md.matrix.num_cells
        print(f"{h:7.2f} {nc:8d} {md.fracture.num_cells:6d} {t1 - t0:8.3f} {t2 - t1:8.3f} {t3 - t2:8.3f} "
              f"{(t3 - t2) / (t2 - t1):9.3f} {1e6 * (t3 - t2) / nc:8.2f}")


if __name__ == "__main__":
    main()
