"""The PETSc backend vs the direct solver on Salt Cove (issue 17 item 2, docs/iterative_solvers_petsc.md).

    python benchmarks/petsc_solver.py [--sizes 4:60 2:30 1:30] [--mpi 2] [--json FILE]
    python benchmarks/petsc_solver.py --one HF:HFAR --solver petsc|direct   (one run, JSON line)

Each (size, solver) runs in a fresh process (peak resident memory of that run alone): the
initializer of ``examples/scenes/salt_cove.toml`` with ``mesh.h_fracture = HF, mesh.h_far =
HFAR``, with the model's direct solver (``DirectSolver("auto")``: pypardiso where installed and
not disabled, else SuperLU) or :class:`~refstate_dfm.solvers.petsc.PetscSolver` with its
defaults. Prints per run: cells, unknowns, Newton iterations, Krylov iterations per Newton step,
seconds per Newton step (the linear solver's and the whole initializer's over its Newton
iterations), peak RSS; and the max difference of X0 (scaled unknowns) between the two solvers.
``--mpi P``: also the PETSc run under ``mpiexec -n P`` (every process assembles the whole
system, only the solve is distributed). Needs petsc4py (the PETSc venv of the docs). Absolute
times depend on the machine (shared, 2 cores: the load average is printed); read the ratios.
Not a test.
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

ROOT = Path(__file__).resolve().parents[1]
SCENE = ROOT / "examples" / "scenes" / "salt_cove.toml"


def one(hf: float, hfar: float, solver: str, x0_out: str | None) -> dict:
    import refstate_dfm as rd
    from refstate_dfm.solvers.blocks import block_layout

    model = rd.build(rd.load_scene(SCENE, {"mesh.h_fracture": hf, "mesh.h_far": hfar}))
    rank, size = 0, 1
    if solver == "petsc":
        from refstate_dfm.solvers.petsc import PetscSolver

        model.solver = PetscSolver(block_layout(model))
        rank, size = model.solver.comm.getRank(), model.solver.comm.getSize()
    t0 = time.perf_counter()
    init = model.initialize()
    seconds = time.perf_counter() - t0
    newton = int(sum(h.newton_iterations for h in init.history))
    st = init.linear
    out = {"h_fracture": hf, "h_far": hfar, "solver": solver, "processes": size,
           "backend": getattr(model.solver, "backend", "petsc"),
           "matrix_cells": int(model.mdg.matrix.num_cells), "fracture_cells": int(model.mdg.fracture.num_cells),
           "unknowns": int(model.unknowns.total), "converged": bool(init.converged), "newton": newton,
           "initialize_s": seconds, "solver_s": st.seconds, "solver_s_per_newton": st.seconds / max(newton, 1),
           "initialize_s_per_newton": seconds / max(newton, 1),
           "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0,
           "load": os.getloadavg()[0]}
    if solver == "petsc":
        out["krylov"] = list(model.solver.krylov_iterations)
        out["setups"], out["setups_reused"] = model.solver.petsc.setups, model.solver.petsc.setups_reused
        out["reasons"] = list(model.solver.petsc.reasons)
        if init.failure is not None:
            out["failure"] = str(init.failure)[:400]
    if x0_out and rank == 0:
        un = model.unknowns
        x = un.join({k: init.reference.values[k] for k in un.names}) * model.increment_scale()
        np.save(x0_out, x)
    return out if rank == 0 else {}


def _child(args: list[str], mpi: int = 0) -> dict:
    cmd = [sys.executable, __file__, *args]
    if mpi:
        cmd = ["mpiexec", "--allow-run-as-root", "--oversubscribe", "-n", str(mpi), *cmd] if os.geteuid() == 0 \
            else ["mpiexec", "-n", str(mpi), *cmd]
    done = subprocess.run(cmd, capture_output=True, text=True, check=False)
    lines = [ln for ln in done.stdout.splitlines() if ln.startswith("{")]
    if done.returncode != 0 or not lines:
        return {"error": (done.stderr or done.stdout)[-600:], "cmd": " ".join(cmd)}
    return json.loads(lines[-1])


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", nargs="*", default=["4:60", "2:30", "1:30"], help="HF:HFAR mesh sizes (m)")
    ap.add_argument("--mpi", type=int, default=0, help="also run PETSc with mpiexec -n MPI")
    ap.add_argument("--json", default=None, help="write the results here")
    ap.add_argument("--one", default=None, help=argparse.SUPPRESS)
    ap.add_argument("--solver", default="petsc", help=argparse.SUPPRESS)
    ap.add_argument("--x0", default=None, help=argparse.SUPPRESS)
    a = ap.parse_args(argv)
    if a.one:
        hf, hfar = (float(v) for v in a.one.split(":"))
        res = one(hf, hfar, a.solver, a.x0)
        if res:
            print(json.dumps(res))
        return 0
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for s in a.sizes:
            runs = {}
            for solver in ("direct", "petsc"):
                x0 = os.path.join(tmp, f"{solver}_{s.replace(':', '_')}.npy")
                runs[solver] = _child(["--one", s, "--solver", solver, "--x0", x0])
                runs[solver]["x0_file"] = x0
            if a.mpi:
                x0 = os.path.join(tmp, f"mpi_{s.replace(':', '_')}.npy")
                runs[f"petsc_mpi{a.mpi}"] = _child(["--one", s, "--solver", "petsc", "--x0", x0], mpi=a.mpi)
                runs[f"petsc_mpi{a.mpi}"]["x0_file"] = x0
            ref = runs["direct"].get("x0_file")
            for name, r in runs.items():
                f = r.pop("x0_file")
                if name != "direct" and "error" not in r and "error" not in runs["direct"]:
                    r["x0_max_scaled_diff"] = float(np.abs(np.load(f) - np.load(ref)).max())
                r["run"] = name
                rows.append(r)
                _print(r)
    if a.json:
        Path(a.json).write_text(json.dumps(rows, indent=1))
    return 0


def _print(r: dict) -> None:
    if "error" in r:
        print(f"[{r['run']}] FAILED: {r['cmd']}\n{r['error']}")
        return
    kr = r.get("krylov")
    kry = f", Krylov/step {kr} (setups {r['setups']}, reused {r['setups_reused']})" if kr is not None else ""
    diff = f", X0 max scaled diff vs direct {r['x0_max_scaled_diff']:.1e}" if "x0_max_scaled_diff" in r else ""
    print(f"[{r['run']} x{r['processes']}] hf {r['h_fracture']:g} / {r['h_far']:g}: {r['matrix_cells']} cells, "
          f"{r['unknowns']} unknowns, backend {r['backend']}, Newton {r['newton']}{kry}; s/Newton step: solver "
          f"{r['solver_s_per_newton']:.2f}, initializer {r['initialize_s_per_newton']:.2f} "
          f"(total {r['initialize_s']:.1f} s); peak RSS {r['peak_rss_mb']:.0f} MB; load {r['load']:.2f}{diff}",
          flush=True)


if __name__ == "__main__":
    raise SystemExit(main())
