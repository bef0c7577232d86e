"""Benchmark: MPSA-W (and Biot) discretization time vs. one sparse LU factorization.

    PYTHONPATH=src python benchmarks/mpsa_discretization.py [--sizes 10000 50000 200000]
        [--repeat 3] [--superlu-limit 300] [--no-biot] [--json out.json]

For each size, a perturbed Delaunay triangulation of the unit square with about that many
triangles (left side clamped, the rest traction boundaries) is discretized with
:func:`refstate_dfm.discretization.mpsa.mpsa` (``--repeat`` runs; best and median wall time and
the best CPU time are reported; the machine this was developed on is shared, so the best of
several runs is the meaningful number). The elasticity matrix ``A = div @ stress`` (2 Nc
unknowns) is factorized once with pypardiso (a reused handle; analysis + numerical
factorization) and with scipy SuperLU (COLAMD), the latter in a subprocess killed after
``--superlu-limit`` seconds. Peak memory of one MPSA discretization of the largest size is
measured with ``tracemalloc`` (numpy allocations; separate, untimed run) and the process'
``ru_maxrss``. Not a test: the numbers are quoted in ``docs/mechanics_discretization.md``.
"""
from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import platform
import resource
import time
import tracemalloc

import numpy as np

from refstate_dfm.discretization.biot import biot
from refstate_dfm.discretization.mechanics_bc import VectorBC
from refstate_dfm.discretization.mpsa import mpsa
from refstate_dfm.discretization.stiffness import isotropic_stiffness
from refstate_dfm.grids.structured import rectangle_triangles
from refstate_dfm.solvers import linear


def problem(target: int):
    n = int(round(np.sqrt(target / 2)))
    g = rectangle_triangles(n, n, pattern="delaunay", perturbation=0.2, seed=1)
    xf, bnd = g.face_centers, g.boundary_faces
    left = bnd & (xf[:, 0] < 1e-9)
    bc = VectorBC.from_faces(g, dirichlet=left, neumann=bnd & ~left)
    return g, isotropic_stiffness(16.8e9, 19.73e9, g.num_cells), bc


def timed(fn, repeat: int):
    walls, cpus, out = [], [], None
    for _ in range(repeat):
        w0, c0 = time.perf_counter(), time.process_time()
        out = fn()
        walls.append(time.perf_counter() - w0)
        cpus.append(time.process_time() - c0)
    return min(walls), float(np.median(walls)), min(cpus), out


def _superlu_worker(data, indices, indptr, shape, q):
    import scipy.sparse as sps
    import scipy.sparse.linalg as spla

    a = sps.csc_matrix(sps.csr_matrix((data, indices, indptr), shape=shape))
    t0 = time.perf_counter()
    spla.splu(a, permc_spec="COLAMD")
    q.put(time.perf_counter() - t0)


def superlu_time(a, limit: float):
    """Seconds for one SuperLU (COLAMD) factorization, or None if it exceeded ``limit``."""
    ctx = mp.get_context("fork")
    q = ctx.Queue()
    p = ctx.Process(target=_superlu_worker, args=(a.data, a.indices, a.indptr, a.shape, q))
    p.start()
    p.join(limit)
    if p.is_alive():
        p.kill()
        p.join()
        return None
    return q.get() if not q.empty() else None


def pardiso_time(a, solver):
    """One analysis + numeric factorization (the handle kept; the stored ordering and factors
    forgotten, else the solver would reuse them for the same matrix)."""
    solver.reset()
    t0 = time.perf_counter()
    solver.factorize(a)
    return time.perf_counter() - t0


def run(sizes, repeat: int, superlu_limit: float, with_biot: bool) -> list[dict]:
    g, st, bc = problem(2000)
    mpsa(g, st, bc)  # warm-up (imports, first-call overheads)
    par = None
    if linear.pardiso_available():
        par = linear.DirectSolver("pardiso")
        par.factorize((g.divergence(dim=2) @ mpsa(g, st, bc).stress).tocsr())  # handle creation
    rows = []
    for target in sizes:
        g, st, bc = problem(target)
        nc = g.num_cells
        best, med, cpu, d = timed(lambda: mpsa(g, st, bc), repeat)
        row = dict(cells=nc, faces=g.num_faces, nodes=g.num_nodes,
                   mpsa_s=best, mpsa_median_s=med, mpsa_cpu_s=cpu,
                   mpsa_us_per_cell=1e6 * best / nc, mpsa_cpu_us_per_cell=1e6 * cpu / nc,
                   stress_nnz=int(d.stress.nnz))
        if with_biot:
            bb, bm, bcpu, _ = timed(lambda: biot(g, st, 1.0, bc), repeat)
            row.update(biot_s=bb, biot_us_per_cell=1e6 * bb / nc, biot_cpu_us_per_cell=1e6 * bcpu / nc)
        a = (g.divergence(dim=2) @ d.stress).tocsr()
        a.sort_indices()
        row["matrix_size"] = a.shape[0]
        row["matrix_nnz"] = int(a.nnz)
        if par is not None:
            tp = min(pardiso_time(a, par) for _ in range(2))
            row.update(pardiso_s=tp, ratio_mpsa_to_pardiso=best / tp)
        ts = superlu_time(a, superlu_limit)
        row.update(superlu_s=ts, ratio_mpsa_to_superlu=None if ts is None else best / ts)
        rows.append(row)
        print(json.dumps({k: (round(v, 4) if isinstance(v, float) else v) for k, v in row.items()}),
              flush=True)
    return rows


def peak_memory(target: int) -> dict:
    g, st, bc = problem(target)
    tracemalloc.start()
    d = mpsa(g, st, bc)
    cur, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    out = sum(m.data.nbytes + m.indices.nbytes + m.indptr.nbytes
              for m in (d.stress, d.bound_stress, d.bound_displacement_cell, d.bound_displacement_face))
    return dict(cells=g.num_cells, tracemalloc_peak_MB=peak / 2**20, result_MB=out / 2**20,
                ru_maxrss_MB=resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[10_000, 50_000, 200_000])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--superlu-limit", type=float, default=300.0)
    ap.add_argument("--no-biot", action="store_true")
    ap.add_argument("--json", type=str, default=None)
    args = ap.parse_args()
    rows = run(args.sizes, args.repeat, args.superlu_limit, not args.no_biot)
    per_cell = [r["mpsa_us_per_cell"] for r in rows]
    mem = peak_memory(max(args.sizes))
    summary = dict(machine=platform.platform(), processor=platform.processor(), rows=rows,
                   per_cell_spread=max(per_cell) / min(per_cell), memory=mem)
    print(json.dumps({"per_cell_spread": round(summary["per_cell_spread"], 3), "memory": mem}))
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(summary, fh, indent=2)


if __name__ == "__main__":
    main()
