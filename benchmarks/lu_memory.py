"""Memory of the direct solver's LU per size: where ``solver.linear_solver = "auto"`` switches to
the iterative solver (issue 17).

    python benchmarks/lu_memory.py [--sizes 1/10.8 0.5/10.8 0.5/5 0.5/3 0.5/1.5] [--network synthetic]
                                   [--backends pardiso scipy] [--scipy-max 400000]
                                   [--factorize-max 1500000] [--out docs/figures/iterative/lu_memory.json]

For each size (``h_fracture/h_far`` of the demo scene, ``--network`` as in
``benchmarks/iterative_solver.py``) the first Newton Jacobian of the initialization is captured
(a model built in its own process; its cells, unknowns and non-zeros recorded) and factorized in
a fresh process per backend by the library's :class:`~refstate_dfm.solvers.linear.DirectSolver`
(the path Newton takes: equilibration, the reduction of single-entry rows, pardiso's analysis or
SuperLU's COLAMD). Recorded per backend: the process's peak resident memory above the loaded
matrix (``ru_maxrss``), the seconds, and for pardiso its own estimates after the analysis
(``iparm(15)``: peak of the analysis, ``iparm(16)`` + ``iparm(17)``: permanent memory plus the
factors' memory, in bytes). Above ``--factorize-max``
unknowns pardiso runs the analysis only (its estimate is recorded, the factorization not
attempted); SuperLU runs up to ``--scipy-max`` unknowns. The fit of the LU's peak to
``c n log2 n`` per backend is printed and stored: it is the estimate behind
``solvers.factory.lu_bytes``. Not a test.
"""
from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import scipy.sparse as sps


class _Captured(BaseException):  # not an Exception: nothing in the library catches it
    pass


def capture(size: str, network: str, path: str) -> dict:
    """Build the scene at ``size``, save its first Newton Jacobian to ``path`` (npz)."""
    import refstate_dfm as rd
    from refstate_dfm.cli import demo_scene

    hf, hfar = (float(v) for v in size.split("/"))
    scene, _ = demo_scene({"mesh.h_fracture": hf, "mesh.h_far": hfar, "solver.linear_solver": "direct"},
                          synthetic=network == "synthetic")
    model = rd.build(scene)

    def grab(a, *args, **kw):
        sps.save_npz(path, sps.csr_matrix(a), compressed=False)
        raise _Captured

    model.solver.factorize = grab
    try:
        model.initialize()
    except _Captured:
        pass
    a = sps.load_npz(path)
    return {"size": size, "network": network, "cells": int(model.mdg.matrix.num_cells),
            "fracture_cells": int(model.mdg.fracture.num_cells), "unknowns": int(a.shape[0]), "nnz": int(a.nnz)}


def factorize(path: str, backend: str, analysis_only: bool) -> dict:
    """Factorize the saved matrix with the library's direct solver; peak memory above the matrix."""
    from refstate_dfm.solvers.linear import DirectSolver

    a = sps.load_npz(path).tocsr()
    base = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
    out: dict = {"backend": backend, "analysis_only": analysis_only}
    t0 = time.perf_counter()
    if backend == "pardiso" and analysis_only:
        import pypardiso

        h = pypardiso.PyPardisoSolver()
        h.set_iparm(10, 8)
        h.set_phase(11)
        h._call_pardiso(a, np.zeros(a.shape[0]))
    else:
        s = DirectSolver(backend, equilibrate=True)
        f = s.factorize(a)
        x = f(np.ones(a.shape[0]))
        out["residual"] = float(np.linalg.norm(a @ x - 1.0) / np.sqrt(a.shape[0]))
        h = s._pardiso
    out["seconds"] = time.perf_counter() - t0
    out["peak_bytes_above_matrix"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024 - base
    if backend == "pardiso" and h is not None:
        kb = [int(h.get_iparm(i)) for i in (15, 16, 17)]
        out["pardiso_analysis_peak_bytes"] = kb[0] * 1024
        out["pardiso_factor_bytes"] = (kb[1] + kb[2]) * 1024
    return out


def _child(args: list[str]) -> dict:
    r = subprocess.run([sys.executable, __file__, *args], capture_output=True, text=True)
    if r.returncode != 0:
        return {"error": (r.stderr or r.stdout).strip().splitlines()[-1:] or [f"exit {r.returncode}"]}
    return json.loads(r.stdout.strip().splitlines()[-1])


def fit(rows: list[dict], backend: str) -> float | None:
    """Least-squares c of peak = c n log2 n over the measured factorizations of ``backend``."""
    pts = [(r["unknowns"], r[backend]["peak_bytes_above_matrix"]) for r in rows
           if isinstance(r.get(backend), dict) and "peak_bytes_above_matrix" in r[backend]
           and not r[backend].get("analysis_only")]
    if not pts:
        return None
    n, m = (np.array(v, dtype=float) for v in zip(*pts))
    g = n * np.log2(n)
    return float(g @ m / (g @ g))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", nargs="+", default=["1/10.8", "0.5/10.8", "0.5/5", "0.5/3", "0.5/1.5"])
    ap.add_argument("--network", default="synthetic", choices=["salt_cove", "synthetic"])
    ap.add_argument("--backends", nargs="+", default=["pardiso", "scipy"])
    ap.add_argument("--scipy-max", type=int, default=400_000)
    ap.add_argument("--factorize-max", type=int, default=1_500_000)
    ap.add_argument("--out", default="docs/figures/iterative/lu_memory.json")
    ap.add_argument("--child", nargs="+", help=argparse.SUPPRESS)
    a = ap.parse_args()
    if a.child:
        kind, *rest = a.child
        res = capture(rest[0], rest[1], rest[2]) if kind == "capture" else factorize(rest[0], rest[1], rest[2] == "1")
        print(json.dumps(res))
        return
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for size in a.sizes:
            path = os.path.join(tmp, "jacobian.npz")
            row = _child(["--child", "capture", size, a.network, path])
            row["load"] = " / ".join(f"{v:.1f}" for v in os.getloadavg())
            n = row.get("unknowns", 0)
            for b in a.backends:
                if "error" in row or (b == "scipy" and n > a.scipy_max):
                    continue
                row[b] = _child(["--child", "factorize", path, b, "1" if n > a.factorize_max else "0"])
            rows.append(row)
            print(json.dumps(row), flush=True)
    fits = {b: fit(rows, b) for b in a.backends}
    print("fit peak = c n log2 n, c in bytes:", fits)
    Path(a.out).parent.mkdir(parents=True, exist_ok=True)
    Path(a.out).write_text(json.dumps({"rows": rows, "fit_c_bytes": fits}, indent=1) + "\n")


if __name__ == "__main__":
    main()
