"""Cost of the thermal effect on the Salt Cove thermal scene: assembly vs linear solve per Newton
iteration, and the thermal run and initializer relative to the isothermal twin.

    python benchmarks/thermal_cost.py [--resolution coarse|paper] [--out docs/figures/thermal]
                                      [--twins insitu scene] [--repeat N]

For each model (the thermal scene ``salt_cove_thermal.toml``; the isothermal twins with
``effects.thermal = false``) it builds, runs the initializer and the scene's injection
(``[simulation]``: 1e-3 kg/s per m of 20 degC water, 90 days in 9-day steps), and measures:

* ``assemble``: time in ``model.assemble`` (residual + Jacobian of all effects + stacking; this
  includes the one assembly per step for the row scaling), split by effect (each part's
  ``residual`` hook) and the stacking to one sparse matrix;
* ``residual_only``: residual evaluations without the Jacobian (line-search trial points);
* ``linear``: factorization + solve of the Newton systems (``model.solver``: SuperLU without
  pypardiso), split into factorize and back-substitution;
* ``other``: the rest of the run's wall time (contact states, scaling, bookkeeping);
* per Newton iteration: ``assemble / iterations`` and ``linear / iterations``, and the assembly share
  ``assemble / (assemble + linear)``.

Twins: ``insitu`` is the notebook's twin (the scene without the thermal effect, with the fluid's
density and viscosity at T0 of the well, so that it pressurizes the network like the thermal run);
``scene`` is the scene with only ``effects.thermal = false`` (constant density 1000 kg/m^3 and
viscosity 1e-3 Pa s, the laws' laboratory values: cold water everywhere). The ratios thermal /
twin are reported for both. With ``--repeat N`` there are N rounds, each measuring every model
once, back to back. The ratios are taken per round (similar load), and their median and range are
reported, from wall times (perf_counter) and from the process's CPU times (process_time, less
sensitive to other processes on the machine). Absolute times depend on the machine and on its
load (the load average is recorded); read the ratios. Not a test.

The JSON goes to ``<out>/cost.json`` (``cost_<resolution>.json`` for other resolutions than coarse).
"""
from __future__ import annotations

import argparse
import importlib.resources
import json
import os
import platform
import subprocess
import time
from pathlib import Path

import numpy as np

import refstate_dfm as rd

REPO = Path(__file__).resolve().parents[1]
MESHES = {"coarse": {"mesh.h_fracture": 4.0, "mesh.h_far": 60.0},
          "paper": {"mesh.h_fracture": 1.0, "mesh.h_far": 30.0}}


def source_state() -> dict:
    """The commit and whether src/ has uncommitted changes (read-only git queries; None without git)."""
    try:
        head = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=REPO, capture_output=True, text=True,
                              timeout=10).stdout.strip() or None
        dirty = subprocess.run(["git", "diff", "--quiet", "HEAD", "--", "src"], cwd=REPO, timeout=10).returncode != 0
    except (OSError, subprocess.SubprocessError):
        return {"commit": None, "src_modified": None}
    return {"commit": head, "src_modified": dirty}


def scene_path() -> Path:
    here = REPO / "examples" / "scenes" / "salt_cove_thermal.toml"
    if here.is_file():
        return here
    return Path(str(importlib.resources.files("refstate_dfm").joinpath("scenes").joinpath("salt_cove_thermal.toml")))


class Timers:
    """Instance-level wrappers around model.assemble / model.residual / the parts' residual hooks and
    the model's linear solver. Per key, the accumulated wall seconds go to ``wall``, the CPU seconds of
    the process (all threads) to ``cpu`` and the number of calls to ``n``."""

    def __init__(self, model) -> None:
        self.model = model
        self.wall: dict[str, float] = {}
        self.cpu: dict[str, float] = {}
        self.n: dict[str, int] = {}
        self._installed: list[tuple[object, str]] = []

    def add(self, key: str, wall: float, cpu: float) -> None:
        self.wall[key] = self.wall.get(key, 0.0) + wall
        self.cpu[key] = self.cpu.get(key, 0.0) + cpu
        self.n[key] = self.n.get(key, 0) + 1

    def _wrap(self, obj, name: str, make) -> None:
        orig = getattr(obj, name)
        setattr(obj, name, make(orig))
        self._installed.append((obj, name))

    def timed(self, key: str, fn, *a, **k):
        w0, c0 = time.perf_counter(), time.process_time()
        out = fn(*a, **k)
        self.add(key, time.perf_counter() - w0, time.process_time() - c0)
        return out

    def install(self) -> None:
        m = self

        def assemble(orig):
            def f(*a, **k):
                return m.timed("assemble", orig, *a, **k)
            return f

        def residual(orig):
            def f(*a, **k):
                jac = k.get("jacobian", a[5] if len(a) > 5 else True)
                return orig(*a, **k) if jac else m.timed("residual_only", orig, *a, **k)
            return f

        def part_residual(name):
            def make(orig):
                def f(ev):
                    return m.timed(f"part:{name}", orig, ev) if ev.jacobian else orig(ev)
                return f
            return make

        def factorize(orig):
            def f(a):
                fact = m.timed("factorize", orig, a)

                def solve(b):
                    return m.timed("back_substitution", fact, b)
                return solve
            return f

        self._wrap(self.model, "assemble", assemble)
        self._wrap(self.model, "residual", residual)
        self._wrap(self.model.solver, "factorize", factorize)
        for part in self.model.parts:  # registry objects, shared between models: removed in uninstall
            self._wrap(part, "residual", part_residual(part.name))

    def uninstall(self) -> None:
        for obj, name in reversed(self._installed):
            try:
                delattr(obj, name)  # back to the class attribute
            except AttributeError:
                pass
        self._installed.clear()

    def reset(self) -> None:
        self.wall.clear()
        self.cpu.clear()
        self.n.clear()


def split(t: dict[str, float], total: float) -> dict:
    """The run's time split from the accumulated timers ``t`` (wall or CPU seconds)."""
    asm = t.get("assemble", 0.0)
    lin = t.get("factorize", 0.0) + t.get("back_substitution", 0.0)
    parts = {k.split(":", 1)[1]: v for k, v in t.items() if k.startswith("part:")}
    return {"total": total, "assemble": asm, "residual_only": t.get("residual_only", 0.0),
            "factorize": t.get("factorize", 0.0), "back_substitution": t.get("back_substitution", 0.0),
            "linear": lin, "other": total - asm - t.get("residual_only", 0.0) - lin,
            "parts": parts, "stacking": asm - sum(parts.values()),
            "assembly_share": asm / (asm + lin) if asm + lin > 0 else 0.0}


def measure(label: str, overrides: dict) -> dict:
    """Build, initialize and run the scene's injection once: times, counts and a few physics numbers."""
    t0 = time.perf_counter()
    model = rd.build(rd.load_scene(scene_path(), overrides=overrides))
    t_build = time.perf_counter() - t0
    timers = Timers(model)
    timers.install()
    try:
        w0, c0 = time.perf_counter(), time.process_time()
        init = model.initialize()
        init_wall, init_cpu = time.perf_counter() - w0, time.process_time() - c0
        if not init.converged:
            raise RuntimeError(f"{label}: the initializer did not converge ({init.stop_reason})")
        init_split = {"wall": split(timers.wall, init_wall), "cpu": split(timers.cpu, init_cpu)}
        timers.reset()
        w0, c0 = time.perf_counter(), time.process_time()
        run = model.run(init.reference)
        run_wall, run_cpu = time.perf_counter() - w0, time.process_time() - c0
        run_split = {"wall": split(timers.wall, run_wall), "cpu": split(timers.cpu, run_cpu)}
        calls = dict(timers.n)
    finally:
        timers.uninstall()
    newton = [int(r.newton_iterations) for r in run.history]
    its = max(sum(newton), 1)
    for kind in ("wall", "cpu"):
        run_split[kind]["assemble_per_iteration"] = run_split[kind]["assemble"] / its
        run_split[kind]["linear_per_iteration"] = run_split[kind]["linear"] / its
    f0, fe = model.fields(init.reference), model.fields(run.final)
    well = run.injection[1]
    dtn = (fe["traction"][:, 1] - f0["traction"][:, 1]) / 1e6
    physics = {"dp_well_MPa": float(fe["fracture_pressure"][well] - f0["fracture_pressure"][well]) / 1e6,
               "dtn_well_MPa": float(dtn[well]), "dtn_max_MPa": float(dtn.max()),
               "slip_end": int(np.count_nonzero(fe["contact_state"] == 2)),
               "da_mean_m": float((fe["aperture_mech"] - f0["aperture_mech"]).mean()),
               "da_max_m": float((fe["aperture_mech"] - f0["aperture_mech"]).max())}
    if "fracture_temperature" in fe:
        physics["Tf_well_end_K"] = float(fe["fracture_temperature"][well])
    z = np.zeros(model.unknowns.total)
    _, jac = model.assemble(z, z, init.reference, model.scene.simulation.time_step)
    row = {"build": t_build, "initialize": {"wall": init_wall, "cpu": init_cpu, "split": init_split},
           "run": run_split, "calls": calls, "newton": newton, "newton_total": int(sum(newton)),
           "cuts": int(sum(r.cuts for r in run.history)), "init_iterations": len(init.history),
           "init_newton_total": int(sum(h.newton_iterations for h in init.history)),
           "dofs": model.dofs()["total"], "jacobian_nnz": int(jac.nnz), "effects": list(model.effects),
           "couplings": list(model.couplings), "physics_end": physics}
    w = run_split["wall"]
    print(f"  {label}: init {init_wall:.1f} s ({len(init.history)} iterations), run {w['total']:.1f} s wall / "
          f"{run_split['cpu']['total']:.1f} s CPU, {row['newton_total']} Newton iterations, "
          f"assembly share {w['assembly_share']:.2f} (CPU {run_split['cpu']['assembly_share']:.2f})", flush=True)
    return row


def ratios_of(th: dict, tw: dict, kind: str) -> dict:
    a, b = th["run"][kind], tw["run"][kind]
    return {"run": a["total"] / b["total"], "initialize": th["initialize"][kind] / tw["initialize"][kind],
            "assemble_per_iteration": a["assemble_per_iteration"] / b["assemble_per_iteration"],
            "linear_per_iteration": a["linear_per_iteration"] / b["linear_per_iteration"]}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--resolution", choices=sorted(MESHES), default="coarse")
    ap.add_argument("--out", type=Path, default=REPO / "docs" / "figures" / "thermal")
    ap.add_argument("--twins", nargs="+", choices=("insitu", "scene"), default=["insitu", "scene"])
    ap.add_argument("--repeat", type=int, default=1, help="rounds; each round measures every model once")
    args = ap.parse_args()
    mesh = MESHES[args.resolution]
    load_start = os.getloadavg()
    t_start = time.perf_counter()

    # the in-situ fluid of the twin: the thermal model's laws at T0 of the injection cell
    probe = rd.build(rd.load_scene(scene_path(), overrides=mesh))
    sim = probe.scene.simulation
    spec = {"point": sim.injection.point, "fracture_cell": sim.injection.fracture_cell, "rate": sim.injection.rate}
    _, (kind, cell) = probe.part("flow").injection(probe, probe.params, spec)  # the cell model.run picks
    loads = probe.scene.loads
    t0_well = float(loads.surface_temperature - loads.geothermal_gradient * probe.mdg.fracture.cell_centers[cell, 1])
    mu = float(np.asarray(probe.fluid.viscosity_at(np.array([t0_well])), dtype=float).ravel()[0])
    rho = float(np.asarray(probe.fluid.density(np.array([0.0]), np.array([t0_well])), dtype=float).ravel()[0])
    del probe
    configs = {"thermal": mesh}
    if "insitu" in args.twins:
        configs["isothermal_insitu"] = {**mesh, "effects.thermal": False, "fluid.viscosity": mu, "fluid.density": rho}
    if "scene" in args.twins:
        configs["isothermal_scene_fluid"] = {**mesh, "effects.thermal": False}
    print(f"Salt Cove thermal, {args.resolution} {mesh}; twin fluid at T0(well) = {t0_well:.2f} K: "
          f"mu = {mu:.4e} Pa s, rho_ref = {rho:.2f} kg/m^3; load average {load_start}", flush=True)
    rounds = []
    for k in range(args.repeat):
        print(f"round {k + 1}/{args.repeat}", flush=True)
        rounds.append({label: measure(label, over) for label, over in configs.items()})

    # ratios per round (the models of one round ran back to back, under similar load), then median
    ratios = {}
    for label in configs:
        if label == "thermal":
            continue
        ratios[label] = {}
        for kind in ("wall", "cpu"):
            per = [ratios_of(r["thermal"], r[label], kind) for r in rounds]
            ratios[label][kind] = {k: {"median": float(np.median([p[k] for p in per])),
                                       "min": float(min(p[k] for p in per)), "max": float(max(p[k] for p in per))}
                                   for k in per[0]}
        th0, tw0 = rounds[0]["thermal"], rounds[0][label]
        ratios[label]["newton_iterations"] = th0["newton_total"] / max(tw0["newton_total"], 1)
        ratios[label]["init_iterations"] = th0["init_iterations"] / tw0["init_iterations"]
        ratios[label]["dofs"] = th0["dofs"] / tw0["dofs"]
        ratios[label]["jacobian_nnz"] = th0["jacobian_nnz"] / tw0["jacobian_nnz"]
    share = {label: {kind: [r[label]["run"][kind]["assembly_share"] for r in rounds] for kind in ("wall", "cpu")}
             for label in configs}

    last = rounds[-1]
    print(f"\nlast round{'':14}" + "".join(f"{k:>24}" for k in last))
    rows = [("unknowns", lambda r: r["dofs"], "{:d}"), ("Jacobian nnz", lambda r: r["jacobian_nnz"], "{:d}"),
            ("initialize [s]", lambda r: r["initialize"]["wall"], "{:.2f}"),
            ("  CPU [s]", lambda r: r["initialize"]["cpu"], "{:.2f}"),
            ("  fixed-point iterations", lambda r: r["init_iterations"], "{:d}"),
            ("  Newton iterations", lambda r: r["init_newton_total"], "{:d}"),
            ("run [s]", lambda r: r["run"]["wall"]["total"], "{:.2f}"),
            ("  CPU [s]", lambda r: r["run"]["cpu"]["total"], "{:.2f}"),
            ("  Newton iterations", lambda r: r["newton_total"], "{:d}"),
            ("  assemble calls", lambda r: r["calls"].get("assemble", 0), "{:d}"),
            ("  factorizations", lambda r: r["calls"].get("factorize", 0), "{:d}"),
            ("  assemble [s]", lambda r: r["run"]["wall"]["assemble"], "{:.2f}"),
            ("  residual only [s]", lambda r: r["run"]["wall"]["residual_only"], "{:.2f}"),
            ("  linear [s]", lambda r: r["run"]["wall"]["linear"], "{:.2f}"),
            ("    factorize [s]", lambda r: r["run"]["wall"]["factorize"], "{:.2f}"),
            ("    back-substitution [s]", lambda r: r["run"]["wall"]["back_substitution"], "{:.3f}"),
            ("  other [s]", lambda r: r["run"]["wall"]["other"], "{:.2f}"),
            ("assemble / iteration [s]", lambda r: r["run"]["wall"]["assemble_per_iteration"], "{:.3f}"),
            ("linear / iteration [s]", lambda r: r["run"]["wall"]["linear_per_iteration"], "{:.3f}"),
            ("assembly share", lambda r: r["run"]["wall"]["assembly_share"], "{:.2f}"),
            ("assembly share (CPU)", lambda r: r["run"]["cpu"]["assembly_share"], "{:.2f}")]
    for name, get, fmt in rows:
        print(f"{name:24}" + "".join(f"{fmt.format(get(r)):>24}" for r in last.values()))
    print("\nassembly by effect during the run, last round [s wall] (Jacobian evaluations; + stacking = assemble):")
    th = last["thermal"]["run"]["wall"]["parts"]
    names = sorted({k for r in last.values() for k in r["run"]["wall"]["parts"]}, key=lambda k: -th.get(k, 0.0))
    for name in names + ["(stacking)"]:
        vals = [r["run"]["wall"]["stacking"] if name == "(stacking)" else r["run"]["wall"]["parts"].get(name)
                for r in last.values()]
        print(f"  {name:22}" + "".join(f"{'-' if v is None else f'{v:.2f}':>24}" for v in vals))
    print("\nassembly share per round (wall | CPU):")
    for label, sh in share.items():
        print(f"  {label}: " + ", ".join(f"{w:.2f}" for w in sh["wall"]) + " | "
              + ", ".join(f"{c:.2f}" for c in sh["cpu"]))
    print("\nthermal / twin (median over rounds [min, max]):")
    for label, rr in ratios.items():
        for kind in ("wall", "cpu"):
            print(f"  {label} ({kind}): " + ", ".join(f"{k} {v['median']:.2f} [{v['min']:.2f}, {v['max']:.2f}]"
                                                    for k, v in rr[kind].items()))
        print(f"  {label}: Newton iterations {rr['newton_iterations']:.2f}, fixed-point iterations "
              f"{rr['init_iterations']:.2f}, unknowns {rr['dofs']:.2f}, Jacobian nnz {rr['jacobian_nnz']:.2f}")
    print("\nafter the injection, first round (sanity; the notebook is the showcase):")
    for label, row in rounds[0].items():
        print(f"  {label}: " + ", ".join(f"{k} {v:.4g}" for k, v in row["physics_end"].items()))

    out = {"resolution": args.resolution, "mesh": mesh, "scene": scene_path().name,
           "twin_fluid": {"T0_well": t0_well, "viscosity": mu, "density": rho, "injection_cell": int(cell),
                          "injection_kind": kind},
           "rounds": rounds, "ratios": ratios, "assembly_share": share, "load_average_start": list(load_start),
           "load_average_end": list(os.getloadavg()), "cpus": os.cpu_count(), "python": platform.python_version(),
           "machine": platform.machine(), "total_seconds": time.perf_counter() - t_start,
           "openblas_threads": os.environ.get("OPENBLAS_NUM_THREADS"), "source": source_state(),
           "note": "seconds on this machine (wall: perf_counter, cpu: process_time of all threads); read the ratios"}
    args.out.mkdir(parents=True, exist_ok=True)
    path = args.out / ("cost.json" if args.resolution == "coarse" else f"cost_{args.resolution}.json")
    path.write_text(json.dumps(out, indent=2))
    print(f"\nwritten {path} ({out['total_seconds']:.0f} s)")


if __name__ == "__main__":
    main()
