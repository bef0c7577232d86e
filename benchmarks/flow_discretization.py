"""Benchmark: MPFA / TPFA discretization time vs. one sparse LU factorization.

    PYTHONPATH=src python benchmarks/flow_discretization.py [--sizes 10000 50000 200000]
                                                              [--repeat 3] [--json out.json]

For each size, a perturbed Delaunay triangulation of the unit square with about that many
triangles is discretized (best of ``--repeat`` runs, including the subcell topology), the
pressure matrix ``A = div @ flux`` is factorized once with every available backend of
``refstate_dfm.solvers.linear`` (scipy SuperLU with COLAMD, pypardiso with a reused handle:
analysis + numerical factorization), and peak memory of one MPFA
discretization is measured with ``tracemalloc`` (numpy allocations; separate, untimed run).
Not a test: the numbers are reported in docs/flow_discretization.md.
"""
from __future__ import annotations

import argparse
import json
import platform
import time
import tracemalloc

import numpy as np

from refstate_dfm.discretization.bc import ScalarBC
from refstate_dfm.discretization.mpfa import mpfa
from refstate_dfm.discretization.tpfa import tpfa
from refstate_dfm.grids.structured import rectangle_triangles
from refstate_dfm.solvers import linear

pardiso_available = linear.pardiso_available


def make_solver(backend: str):
    """A reusable direct solver (the pardiso handle costs ~0.5 s to create, not timed)."""
    if hasattr(linear, "DirectSolver"):
        return linear.DirectSolver(backend).factorize
    return lambda a: linear.factorize(a, backend)

K_FULL = np.array([[2.0, 0.5], [0.5, 1.0]])


def best_time(fn, repeat: int) -> tuple[float, object]:
    best, out = np.inf, None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return best, out


def run(sizes, repeat: int) -> list[dict]:
    backends = ["scipy"] + (["pardiso"] if pardiso_available() else [])
    warm = rectangle_triangles(10, 10, pattern="delaunay", perturbation=0.2)
    a0 = (warm.divergence() @ mpfa(warm, 1.0, ScalarBC.all_dirichlet(warm)).flux).tocsr()
    solvers = {be: make_solver(be) for be in backends}
    for be in backends:  # one-off library initialization (handle, MKL threads) is not timed
        solvers[be](a0)
    rows = []
    for target in sizes:
        n = int(round(np.sqrt(target / 2)))
        g = rectangle_triangles(n, n, perturbation=0.2, pattern="delaunay", seed=1)
        bc = ScalarBC.all_dirichlet(g)
        div = g.divergence()
        row = {"cells": g.num_cells, "faces": g.num_faces, "nodes": g.num_nodes}
        for name, meth in (("mpfa", mpfa), ("tpfa", tpfa)):
            t, d = best_time(lambda: meth(g, K_FULL, bc), repeat)
            a = (div @ d.flux).tocsr()
            row[name] = {"seconds": t, "us_per_cell": 1e6 * t / g.num_cells, "nnz": int(a.nnz),
                         "flux_nnz": int(d.flux.nnz)}
            for be in backends:
                tf, _ = best_time(lambda: solvers[be](a), 1)
                row[name][f"lu_{be}_seconds"] = tf
                row[name][f"ratio_to_{be}"] = t / tf
        tracemalloc.start()
        mpfa(g, K_FULL, bc)
        _, peak = tracemalloc.get_traced_memory()
        tracemalloc.stop()
        row["mpfa"]["peak_mb"] = peak / 2**20
        rows.append(row)
        print(_format_row(row, backends), flush=True)
    per = np.array([r["mpfa"]["us_per_cell"] for r in rows])
    print(f"MPFA time per cell: max/min across sizes = {per.max() / per.min():.2f} (must be <= 1.5)")
    return rows


def _format_row(r: dict, backends) -> str:
    s = f"{r['cells']:>7d} cells |"
    for name in ("mpfa", "tpfa"):
        m = r[name]
        s += f" {name} {m['seconds']:7.3f} s ({m['us_per_cell']:5.1f} us/cell)"
        for be in backends:
            s += f" LU[{be}] {m[f'lu_{be}_seconds']:6.2f} s ratio {m[f'ratio_to_{be}']:5.2f}"
        s += " |"
    return s + f" peak {r['mpfa']['peak_mb']:.0f} MB"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[10_000, 50_000, 200_000])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--json", default=None)
    args = ap.parse_args()
    print(f"python {platform.python_version()}, numpy {np.__version__}, {platform.machine()}")
    rows = run(args.sizes, args.repeat)
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(rows, fh, indent=2)


if __name__ == "__main__":
    main()
