"""Block-preconditioned GMRES (``solver.linear_solver = "iterative"``) against the direct solver on
Salt Cove: Krylov iterations per Newton step, time and peak memory, per mesh size and regime.

    python benchmarks/iterative_solver.py [--sizes 6/120 4/80 2/60 1/10.8] [--regimes stick slip k1e6]
                                          [--solvers iterative pardiso] [--out docs/figures/iterative] [--append]
                                          [--gmres-tolerance 1e-10] [--network salt_cove|synthetic] [--plot]
    python benchmarks/iterative_solver.py --scale [--scale-size 0.5/1.5] [--regime stick] [--systems N]
                                          [--out docs/figures/iterative]
    python benchmarks/iterative_solver.py --ladder --sizes 0.5/10.8 0.5/5 0.5/3 0.5/1.5 [--regimes stick k1e6]
                                          [--systems 3]

Every (size, regime, solver) runs in its own process (its peak resident memory is its own,
``resource.getrusage``). Sizes are ``h_fracture/h_far`` overrides of the demo Salt Cove scene
(``benchmarks/salt_cove_init.py``); ``--network synthetic``: the same scene with the embedded
network (``refstate_dfm.data.synthetic_network``: 5 fractures 50-90 m long, 8 crossings). Regimes:
``stick`` (the scene: friction 0.6), ``slip`` (``fracture.friction = 0.1``), ``open``
(``loads.hydrostatic_datum = 0``: the pore pressure hydrostatic from the surface exceeds the
horizontal stress, the vertical fractures open), ``slip_ramped`` (friction 0.1 reached by the
schedule 0.6, 0.4, 0.25, 0.1 on a mesh with ``mesh.intersection_refinement = 0.3``), ``k1e6``
(matrix permeability 1e6 times the fracture normal permeability, ``rock.permeability = 4.29e-12``).
Writes ``results.json``, ``table.txt`` (markdown) and ``time_memory.png`` (time and memory vs cells,
both solvers) to ``--out`` (the plot adds ``--out``'s ladder and finished ``scale*.json`` runs, also one directory down;
``--plot`` only redraws it). ``--scale``: one initialization at ``--scale-size`` with the iterative
solver, with progress on stderr (mesh, discretization, each Newton solve), the totals on stdout and
in ``--out``/``scale.json`` (per Newton system: setup seconds, GMRES iterations and seconds, peak
memory; rewritten after every Newton system, ``finished`` false until the end; ``--systems`` stops
it after that many); run it under ``timeout`` (``--timeout`` bounds each ``--sizes`` case).
``--ladder``: the Krylov growth with the mesh, the first ``--systems`` Newton systems of each (size,
regime) by ``--scale`` in its own process, in ``ladder.json`` / ``ladder.txt``. Absolute times
depend on the machine and its load (printed); read the ratios.
Not a test.
"""
from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import time
from pathlib import Path

REGIMES = {"stick": {}, "slip": {"fracture.friction": 0.1}, "k1e6": {"rock.permeability": 4.29e-12},
           # open-dominated: the pore pressure hydrostatic from the surface (examples/scenes/
           # salt_cove_surface_datum.toml) exceeds the horizontal stress, the vertical fractures open
           "open": {"loads.hydrostatic_datum": 0.0},
           # the slip regime reached as the direct solver reaches it at every size measured: the
           # friction lowered over the first iterations (homotopy, paper Remark 6) on a mesh
           # refined at the intersections (no 1-cell blocks; docs/iterative_solvers.md)
           "slip_ramped": {"fracture.friction": 0.1, "mesh.intersection_refinement": 0.3,
                           "initialization.schedule": {"fracture.friction": [0.6, 0.4, 0.25, 0.1]}}}


def _load() -> str:
    return " / ".join(f"{v:.1f}" for v in os.getloadavg())


def run_case(size: str, regime: str, solver: str, gmres_tolerance: float | None = None,
             network: str = "salt_cove") -> dict:
    import refstate_dfm as rd
    from refstate_dfm.cli import demo_scene

    hf, hfar = (float(v) for v in size.split("/"))
    over = {"mesh.h_fracture": hf, "mesh.h_far": hfar, "solver.linear_solver": solver, **REGIMES[regime]}
    if gmres_tolerance is not None and solver in ("iterative", "petsc"):
        over["solver.gmres_tolerance"] = gmres_tolerance
    scene, _ = demo_scene(over, synthetic=network == "synthetic")
    t0 = time.perf_counter()
    model = rd.build(scene)
    t_build = time.perf_counter() - t0
    init = model.initialize()
    total = time.perf_counter() - t0
    newton = [h.newton_iterations for h in init.history]
    k = getattr(model.solver, "krylov", None)
    last = init.history[-1] if init.history else None
    out = {"size": size, "regime": regime, "solver": solver, "network": network,
           "gmres_tolerance": scene.solver.gmres_tolerance, "cells": model.mdg.matrix.num_cells,
           "fracture_cells": model.mdg.fracture.num_cells, "unknowns": model.unknowns.total,
           "converged": bool(init.converged), "newton": newton, "seconds_total": total,
           "seconds_build": t_build, "seconds_solve": model.timings.get("solve", 0.0),
           "seconds_discretize": model.timings.get("discretize", 0.0), "seconds_mesh": model.timings.get("mesh", 0.0),
           "newton_steps": int(sum(newton)),
           "peak_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, "load": _load(),
           "states": None if last is None else [last.open, last.stick, last.slip]}
    if k is not None:
        out["krylov"] = k.to_dict()
        out["krylov_iterations"] = list(k.iterations)
    return out


def _plot(rows: list[dict], out: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(1, 2, figsize=(10, 4))
    for solver, mk in (("iterative", "o-"), ("pardiso", "s--"), ("direct", "^:")):
        rs = sorted((r for r in rows if r["solver"] == solver and r["regime"] == "stick" and "error" not in r),
                    key=lambda r: r["cells"])
        if not rs:
            continue
        c = [r["cells"] for r in rs]
        ax[0].loglog(c, [r["seconds_solve"] / max(r["newton_steps"], 1) for r in rs], mk, label=solver)
        ax[1].loglog(c, [r["peak_mb"] for r in rs], mk, label=solver)
    # beyond the LU: the ladder's first Newton systems and the finished --scale runs (iterative)
    lad = json.loads((out / "ladder.json").read_text()) if (out / "ladder.json").exists() else []
    lad = sorted((r for r in lad if r["regime"] == "stick" and r["gmres_iterations"]), key=lambda r: r["cells"])
    if lad:
        c = [r["cells"] for r in lad]
        ax[0].loglog(c, [(sum(r["gmres_s"]) + sum(r["setup_s"])) / len(r["gmres_s"]) for r in lad], "o:",
                     mfc="none", label="iterative, ladder (first Newton systems)")
        ax[1].loglog(c, [r["peak_mb"] for r in lad], "o:", mfc="none", label="iterative, ladder (first Newton systems)")
    for f in sorted([*out.glob("scale*.json"), *out.glob("*/scale*.json")]):
        r = json.loads(f.read_text())
        if r.get("finished"):
            lab = f"iterative, finished init. ({r.get('network', 'salt_cove')}, {f.relative_to(out)})"
            ax[0].loglog([r["cells"]], [r["seconds_solve"] / max(sum(r["newton"]), 1)], "*", ms=12, label=lab)
            ax[1].loglog([r["cells"]], [r["peak_mb"]], "*", ms=12, label=lab)
    ax[0].set(xlabel="matrix cells", ylabel="linear-solve seconds per Newton step")
    ax[1].set(xlabel="matrix cells", ylabel="peak resident memory (MB)")
    for a in ax:
        a.legend(fontsize=6, loc="upper left")
        a.grid(True, which="both", alpha=0.3)
    fig.tight_layout()
    fig.savefig(out / "time_memory.png", dpi=120)


def _table(rows: list[dict]) -> str:
    lines = ["| size h_f/h_far | regime | solver | cells | unknowns | Newton | Krylov it./step mean (max) | "
             "fallbacks | solve s/step | total s | peak MB | load |", "|" + "---|" * 12]
    for r in rows:
        if "error" in r:
            lines.append(f"| {r['size']} | {r['regime']} | {r['solver']} | – | – | failed: {r['error'][:80]} |"
                         " | | | | | |")
            continue
        k = r.get("krylov")
        kr = f"{k['iterations_mean']:.0f} ({k['iterations_max']})" if k else "–"
        lines.append(f"| {r['size']} | {r['regime']} | {r['solver']} | {r['cells']} | {r['unknowns']} | "
                     f"{r['newton']} | {kr} | {k['fallbacks'] if k else '–'} | "
                     f"{r['seconds_solve'] / max(r['newton_steps'], 1):.2f} | "
                     f"{r['seconds_total']:.1f} | {r['peak_mb']:.0f} | {r['load']} |")
    return "\n".join(lines) + "\n"


class _Stopped(Exception):
    """Raised by ``scale`` after its ``systems`` Newton systems."""


def scale(size: str, out: Path | None = None, regime: str = "stick", systems: int | None = None,
          name: str = "scale.json", network: str = "salt_cove") -> None:
    import logging

    logging.basicConfig(level=logging.INFO, stream=sys.stderr, format="%(asctime)s %(name)s %(message)s")
    import refstate_dfm as rd
    from refstate_dfm.cli import demo_scene

    hf, hfar = (float(v) for v in size.split("/"))
    scene, _ = demo_scene({"mesh.h_fracture": hf, "mesh.h_far": hfar, "solver.linear_solver": "iterative",
                           **REGIMES[regime]}, synthetic=network == "synthetic")
    t0 = time.perf_counter()
    model = rd.build(scene)
    nc = model.mdg.matrix.num_cells
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(f"[scale] {network}: {nc} matrix cells, {model.mdg.fracture.num_cells} fracture cells, "
          f"{model.unknowns.total} unknowns; mesh {model.timings['mesh']:.1f} s, discretize "
          f"{model.timings['discretize']:.1f} s ({1e6 * model.timings['discretize'] / nc:.1f} us/cell); "
          f"peak {rss:.0f} MB; load {_load()}", file=sys.stderr, flush=True)
    solver = model.solver
    real = solver.factorize
    steps: list[dict] = []
    built = {"seconds_mesh": model.timings["mesh"], "seconds_discretize": model.timings["discretize"],
             "seconds_build": time.perf_counter() - t0, "peak_mb_build": rss}

    def logged(a):
        t1 = time.perf_counter()
        fac = real(a)
        setup = time.perf_counter() - t1
        print(f"[scale] preconditioner setup {setup:.1f} s", file=sys.stderr, flush=True)

        def call(b):
            t2 = time.perf_counter()
            x = fac(b)
            peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
            steps.append({"setup_s": setup, "gmres_iterations": solver.krylov.iterations[-1],
                          "gmres_s": time.perf_counter() - t2, "peak_mb": peak, "load": _load()})
            if out is not None:  # kept after every Newton system (a run stopped by a limit keeps them)
                out.mkdir(parents=True, exist_ok=True)
                (out / name).write_text(json.dumps({"size": size, "regime": regime, "network": network,
                                                     "cells": nc, "build": built,
                                                     "steps": steps, "finished": False}, indent=1) + "\n")
            print(f"[scale] GMRES {solver.krylov.iterations[-1]} iterations, {time.perf_counter() - t2:.1f} s; "
                  f"peak {peak:.0f} MB", file=sys.stderr, flush=True)
            if systems is not None and len(steps) >= systems:
                raise _Stopped
            return x

        return call

    solver.factorize = logged
    try:
        init = model.initialize()
    except _Stopped:
        print(f"[scale] stopped after {len(steps)} Newton systems (--systems)", file=sys.stderr, flush=True)
        return
    total = time.perf_counter() - t0
    t = model.timings
    rec = {"size": size, "regime": regime, "network": network, "cells": nc,
           "fracture_cells": model.mdg.fracture.num_cells,
           "unknowns": model.unknowns.total, "converged": bool(init.converged),
           "newton": [h.newton_iterations for h in init.history], "seconds_total": total,
           "seconds_solve": t.get("solve"), "solve_share": t.get("solve", 0) / total,
           "seconds_mesh": t.get("mesh"), "seconds_discretize": t.get("discretize"),
           "discretize_us_per_cell": 1e6 * t.get("discretize", 0) / nc,
           "peak_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, "build": built, "steps": steps,
           "krylov": solver.krylov.to_dict(), "load": _load(), "finished": True}
    print(json.dumps(rec))
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)
        (out / name).write_text(json.dumps(rec, indent=1) + "\n")


def ladder(sizes: list[str], regimes: list[str], systems: int, out: Path, timeout: float,
           network: str = "salt_cove") -> None:
    """The first ``systems`` Newton systems of the initialization at each size and regime (each in
    its own process, ``scale``), their GMRES iterations and the growth over the sizes: ``ladder.json``,
    ``ladder.txt`` in ``out`` (per case ``ladder/<size>_<regime>.json``)."""
    rows = []
    for regime in regimes:
        for size in sizes:
            name = f"{size.replace('/', '_')}_{regime}.json"
            cmd = [sys.executable, __file__, "--scale", "--scale-size", size, "--regime", regime,
                   "--systems", str(systems), "--scale-file", name, "--out", str(out / "ladder"),
                   "--network", network]
            try:
                p = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout)
                err = None if p.returncode == 0 else p.stderr.strip()[-300:]
            except subprocess.TimeoutExpired:
                err = f"timeout {timeout} s"
            f = out / "ladder" / name
            rec = json.loads(f.read_text()) if f.exists() else {"size": size, "regime": regime, "steps": []}
            its = [st["gmres_iterations"] for st in rec["steps"]]
            row = {"size": size, "regime": regime, "cells": rec.get("cells"), "gmres_iterations": its,
                   "gmres_s": [st["gmres_s"] for st in rec["steps"]], "setup_s": [st["setup_s"] for st in rec["steps"]],
                   "peak_mb": max((st["peak_mb"] for st in rec["steps"]), default=None),
                   "load": rec["steps"][-1]["load"] if rec["steps"] else _load(), "error": err}
            rows.append(row)
            print(json.dumps(row), flush=True)
            (out / "ladder.json").write_text(json.dumps(rows, indent=1) + "\n")
    (out / "ladder.txt").write_text(ladder_table(rows))


def ladder_table(rows: list[dict]) -> str:
    """The markdown table of ``ladder`` rows, per regime by cells (growth: mean over the smallest's)."""
    import numpy as np

    lines = ["| regime | h_f/h_far | matrix cells | GMRES iterations of the first Newton systems | mean | "
             "mean / smallest size's | GMRES s per iteration | peak MB | load |", "|" + "---|" * 9]
    for regime in dict.fromkeys(r["regime"] for r in rows):
        rs = sorted((r for r in rows if r["regime"] == regime and r["gmres_iterations"]), key=lambda r: r["cells"])
        base = np.mean(rs[0]["gmres_iterations"]) if rs else np.nan
        for r in rs:
            m = float(np.mean(r["gmres_iterations"]))
            per = sum(r["gmres_s"]) / sum(r["gmres_iterations"])
            lines.append(f"| {regime} | {r['size']} | {r['cells']} | {r['gmres_iterations']} | {m:.0f} | "
                         f"{m / base:.2f} | {per:.2f} | {r['peak_mb']:.0f} | {r['load']} |")
    return "\n".join(lines) + "\n"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--sizes", nargs="+", default=["6/120", "4/80", "2/60", "1/10.8"])
    ap.add_argument("--regimes", nargs="+", default=list(REGIMES), choices=list(REGIMES))
    ap.add_argument("--solvers", nargs="+", default=["iterative", "pardiso"])
    ap.add_argument("--out", default="docs/figures/iterative")
    ap.add_argument("--case", nargs=3, metavar=("SIZE", "REGIME", "SOLVER"), help=argparse.SUPPRESS)
    ap.add_argument("--scale", action="store_true")
    ap.add_argument("--scale-size", default="0.5/1.5")
    ap.add_argument("--regime", default="stick", choices=list(REGIMES), help="--scale: the regime")
    ap.add_argument("--systems", type=int, default=None,
                    help="--scale: stop after this many Newton systems; --ladder: per case (default 3)")
    ap.add_argument("--scale-file", default="scale.json", help="--scale: the record's file name in --out")
    ap.add_argument("--network", default="salt_cove", choices=["salt_cove", "synthetic"],
                    help="the demo scene's network, or the embedded synthetic one "
                         "(refstate_dfm.data.synthetic_network: 5 fractures, 8 crossings) in the same block")
    ap.add_argument("--ladder", action="store_true",
                    help="the first --systems Newton systems at each of --sizes and --regimes (ladder.json)")
    ap.add_argument("--plot", action="store_true",
                    help="only redraw time_memory.png from --out's results.json, ladder.json and scale*.json")
    ap.add_argument("--timeout", type=float, default=1500.0)
    ap.add_argument("--gmres-tolerance", type=float, default=None,
                    help="solver.gmres_tolerance of the Krylov solvers (default: the scene's)")
    ap.add_argument("--append", action="store_true",
                    help="keep the rows of --out/results.json of other (size, regime, solver, network) cases")
    args = ap.parse_args()
    if args.case:
        print(json.dumps(run_case(*args.case, gmres_tolerance=args.gmres_tolerance, network=args.network)))
        return
    if args.scale:
        scale(args.scale_size, Path(args.out), args.regime, args.systems, args.scale_file, args.network)
        return
    if args.ladder:
        ladder(args.sizes, args.regimes, args.systems or 3, Path(args.out), args.timeout, args.network)
        return
    if args.plot:
        _plot(json.loads((Path(args.out) / "results.json").read_text()), Path(args.out))
        return
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    rows = []
    if args.append and (out / "results.json").exists():
        new = {(sz, rg, sv, args.network) for sz in args.sizes for rg in args.regimes for sv in args.solvers}
        rows = [r for r in json.loads((out / "results.json").read_text())
                if (r["size"], r["regime"], r["solver"], r.get("network", "salt_cove")) not in new]
    for size in args.sizes:
        for regime in args.regimes:
            for solver in args.solvers:
                cmd = [sys.executable, __file__, "--case", size, regime, solver, "--network", args.network]
                if args.gmres_tolerance is not None:
                    cmd += ["--gmres-tolerance", str(args.gmres_tolerance)]
                try:
                    p = subprocess.run(cmd, capture_output=True, text=True, timeout=args.timeout)
                    row = json.loads(p.stdout.strip().splitlines()[-1]) if p.returncode == 0 else \
                        {"size": size, "regime": regime, "solver": solver, "error": p.stderr.strip()[-300:]}
                except subprocess.TimeoutExpired:
                    row = {"size": size, "regime": regime, "solver": solver, "error": f"timeout {args.timeout} s"}
                rows.append(row)
                print(_table([row]).splitlines()[-1], flush=True)
                (out / "results.json").write_text(json.dumps(rows, indent=1))  # (kept after every case)
    (out / "table.txt").write_text(_table(rows))
    _plot(rows, out)


if __name__ == "__main__":
    main()
