"""Time the Newton iterations of the full Salt Cove model and of its mechanics-only variant.

    python benchmarks/model_newton.py [--h-fracture 1.0] [--h-far 30] [--linear-solver auto]
                                      [--profile] [--skip-mechanics-only]

Scene: ``examples/scenes/salt_cove.toml`` with the network from ``refstate_dfm.data.salt_cove()``
(set ``REFSTATE_DFM_DATA``) and the paper's pressure datum at the top of the box,
``loads.hydrostatic_datum = -3000``. Two models are built on the *same* mesh:

* **full**: mechanics, contact, friction, dilation, flow, gravity, fluid compressibility.
  Timed: the improved first-guess step (paper Remark 4: reference p = hydrostatic, flow
  equations replaced by ``dp = 0``, ``decouple_flow=True``) and the coupled step that follows;
* **mechanics-only**: ``effects.flow = false`` (no p, p_f, v_m; no MPFA, no Biot), one step
  from the stress-free reference.

For each Newton iteration the script prints ``NewtonResult.history[i].seconds_assemble``
(residual + Jacobian assembly after the update, including line-search evaluations) and
``seconds_solve`` (factorization + solve), the assembly share of the iteration, and at the end
the per-iteration ratio mechanics-only / full. The row-scaling assembly and the first assembly of
``newton`` are not part of any iteration; they are listed separately. ``--profile`` runs cProfile
over one assembly of each model at its converged state and prints the top functions.
Absolute times depend on the machine; this is not a test.
"""
from __future__ import annotations

import argparse
import cProfile
import io
import platform
import pstats
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

import refstate_dfm as rd
from refstate_dfm.data import salt_cove
from refstate_dfm.model import build
from refstate_dfm.solvers.linear import resolve_backend

SCENE = Path(__file__).resolve().parents[1] / "examples" / "scenes" / "salt_cove.toml"


def _iterations_table(label: str, res) -> tuple[float, float, int]:
    print(f"{label}: {res.iterations} iterations, converged {res.converged}, "
          f"initial residual {res.initial_residual_norm:.3e}")
    if not res.history:
        return 0.0, 0.0, 0
    print(f"{'it':>3} {'residual':>10} {'step':>6} {'open':>5} {'stick':>5} {'slip':>5} "
          f"{'assemble_s':>10} {'solve_s':>8} {'asm share':>9}")
    for h in res.history:
        o, st, sl = h.state_counts if h.state_counts else (0, 0, 0)
        tot = h.seconds_assemble + h.seconds_solve
        print(f"{h.iteration:3d} {h.residual_norm:10.3e} {h.step:6.3f} {o:5d} {st:5d} {sl:5d} "
              f"{h.seconds_assemble:10.3f} {h.seconds_solve:8.3f} {h.seconds_assemble / tot:9.2f}")
    full = [h for h in res.history if h.step == 1.0] or res.history
    asm = float(np.mean([h.seconds_assemble for h in full]))
    sol = float(np.mean([h.seconds_solve for h in full]))
    print(f"  per full-step iteration: assembly {asm:.3f} s, solve {sol:.3f} s, "
          f"assembly share {asm / (asm + sol):.2f} (target <= 0.30)")
    a_all, s_all = res.seconds_assemble, res.seconds_solve
    print(f"  all {len(res.history)} iterations (line-search evaluations included): assembly {a_all:.2f} s, "
          f"solve {s_all:.2f} s, assembly share {a_all / (a_all + s_all):.2f}")
    return asm, sol, len(full)


def _profile(model, x, ref, dt, params, limit: int = 18) -> None:
    zero = np.zeros_like(x)
    prof = cProfile.Profile()
    prof.enable()
    model.assemble(x, zero, ref, dt, params)
    prof.disable()
    for key, what in (("tottime", "own time"), ("cumulative", "cumulative time")):
        out = io.StringIO()
        pstats.Stats(prof, stream=out).sort_stats(key).print_stats(limit)
        text = out.getvalue().splitlines()
        start = next(i for i, line in enumerate(text) if "ncalls" in line)
        print(f"  cProfile of one assembly, sorted by {what}:")
        print("\n".join("    " + line.replace(str(Path(rd.__file__).parents[1]) + "/", "")
                        for line in text[start:start + limit + 1]))


def run(h_fracture: float, h_far: float, linear_solver: str, profile: bool, mechanics_only: bool) -> None:
    overrides = {"fractures.file": str(salt_cove(vertical=True)), "loads.hydrostatic_datum": -3000.0,
                 "mesh.h_fracture": h_fracture, "mesh.h_far": h_far, "solver.linear_solver": linear_solver}
    scene = rd.load_scene(SCENE, overrides=overrides)
    dt = scene.initialization.pseudo_time_step
    t0 = time.perf_counter()
    full = build(scene)
    t_build = time.perf_counter() - t0
    mdg = full.mdg
    print(f"\n## Salt Cove h_fracture = {h_fracture} m, h_far = {h_far} m: {mdg.matrix.num_cells} matrix cells, "
          f"{mdg.fracture.num_cells} fracture cells, {mdg.interface.num_cells} interface cells")
    print(f"linear solver {linear_solver!r} -> {resolve_backend(linear_solver)} "
          f"(pardiso for >= {full.solver.pardiso_min_size} unknowns)")
    print(f"full model: dofs {full.dofs()}")
    print(f"  mesh {full.timings['mesh']:.2f} s, discretize {full.timings['discretize']:.2f} s "
          f"(build total {t_build:.2f} s); operators {sorted(full.operators)}")

    ref = full.zero_reference().updated(full.hydrostatic_state())
    fg = replace(full.params, decouple_flow=True)
    t1 = time.perf_counter()
    res1 = full.solve_step(ref, dt, params=fg)
    t_fg = time.perf_counter() - t1
    asm1, sol1, n1 = _iterations_table(f"full, first-guess step (decouple_flow, {t_fg:.2f} s wall)", res1)
    ref1 = ref.updated(full.unknowns.split(res1.x))
    t2 = time.perf_counter()
    res2 = full.solve_step(ref1, dt)
    t_c = time.perf_counter() - t2
    asm2, sol2, n2 = _iterations_table(f"full, coupled step after the first guess ({t_c:.2f} s wall)", res2)
    r2b = full.solve_step(ref1, dt, dx_guess=np.zeros(full.unknowns.total))
    print(f"  the same coupled step started from dX = 0 instead of Model.initial_guess: {r2b.iterations} "
          f"iterations (initial residual {r2b.initial_residual_norm:.1e})")
    n = n1 + n2
    asm_full = (asm1 * n1 + asm2 * n2) / max(n, 1)
    sol_full = (sol1 * n1 + sol2 * n2) / max(n, 1)
    q = full.darcy_flux(ref1, res2.x)
    print(f"  after the coupled step: max |Darcy flux q| {np.abs(q).max():.3e} (q = K (grad p - rho g).n |f|, "
          f"no mobility; rho g K |f| ~ {1000 * 9.81 * scene.rock.permeability * mdg.matrix.face_areas.max():.1e}), "
          f"rigid multipliers {ref1.values.get('rigid')}")
    t3 = time.perf_counter()
    full.assemble(res1.x, np.zeros_like(res1.x), ref, dt, fg)
    print(f"  one extra assembly at the converged state: {time.perf_counter() - t3:.3f} s")
    if profile:
        _profile(full, res1.x, ref, dt, fg)

    if not mechanics_only:
        return
    mscene = rd.load_scene(SCENE, overrides={**overrides, "effects.flow": False})
    t4 = time.perf_counter()
    mech = build(mscene, mdg=mdg)
    print(f"\nmechanics-only model: dofs {mech.dofs()}, operators {sorted(mech.operators)}, "
          f"discretize {mech.timings['discretize']:.2f} s (build {time.perf_counter() - t4:.2f} s)")
    mref = mech.zero_reference()
    t5 = time.perf_counter()
    res3 = mech.solve_step(mref, dt)
    t_m = time.perf_counter() - t5
    asm3, sol3, n3 = _iterations_table(f"mechanics-only step ({t_m:.2f} s wall)", res3)
    if profile:
        _profile(mech, res3.x, mref, dt, None)
    print("\n## per-iteration cost (mean over full-step iterations)")
    print(f"{'model':>16} {'iters':>5} {'assemble_s':>10} {'solve_s':>8} {'total_s':>8} {'asm share':>9}")
    for name, a, s, k in (("full", asm_full, sol_full, n), ("mechanics-only", asm3, sol3, n3)):
        print(f"{name:>16} {k:5d} {a:10.3f} {s:8.3f} {a + s:8.3f} {a / max(a + s, 1e-300):9.2f}")
    if n and n3:
        print(f"ratio mechanics-only / full per iteration: total {(asm3 + sol3) / (asm_full + sol_full):.2f}, "
              f"assembly {asm3 / asm_full:.2f}, solve {sol3 / sol_full:.2f}; unknowns "
              f"{mech.unknowns.total / full.unknowns.total:.2f}")
        per_full = (res1.seconds_assemble + res1.seconds_solve + res2.seconds_assemble + res2.seconds_solve) / \
            max(res1.iterations + res2.iterations, 1)
        per_mech = (res3.seconds_assemble + res3.seconds_solve) / max(res3.iterations, 1)
        print(f"including line-search evaluations: {per_full:.3f} s (full) and {per_mech:.3f} s (mechanics-only) "
              f"per iteration, ratio {per_mech / per_full:.2f}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--h-fracture", type=float, default=1.0)
    ap.add_argument("--h-far", type=float, default=30.0)
    ap.add_argument("--linear-solver", default="auto")
    ap.add_argument("--profile", action="store_true")
    ap.add_argument("--skip-mechanics-only", action="store_true")
    args = ap.parse_args()
    print(f"# machine: {platform.machine()} {platform.processor()} python {platform.python_version()}")
    run(args.h_fracture, args.h_far, args.linear_solver, args.profile, not args.skip_mechanics_only)


if __name__ == "__main__":
    main()
