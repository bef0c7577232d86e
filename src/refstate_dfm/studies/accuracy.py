"""What accuracy costs in time: error against wall time for a scene and the verification cases.

``refstate-dfm study accuracy SCENE`` sweeps, one factor at a time around the scene's own
settings (the *base*), the fracture mesh size (a ladder of factors of the base ``h_fracture``;
the finest run is the *reference*), the far-field size, the Newton and initializer tolerances,
MPFA vs TPFA and the linear solver backend, plus the ``h_fracture`` x ``h_far`` combinations and
the presets of :mod:`refstate_dfm.presets`. Every configuration runs in its own subprocess (so
peak memory and timings are per run) and writes one JSON result (and an ``.npz`` of the fields
needed for the errors) atomically into a cache directory under a key that hashes the resolved
scene (``Scene.to_dict()``), the study options and the library version; re-running skips cached
runs, ``--fresh`` ignores the cache. A progress bar on stderr shows runs done / total.

Each run records the wall time split into mesh / discretize / assemble / solve / other (the
initializer and the short forward run together), CPU time, peak resident memory, the initializer
and Newton iterations, the cell and unknown counts and the linear solver actually used. Errors
are relative L2 errors against the reference run, after a transfer without O(h) interpolation
error (see :func:`matrix_error` and :func:`fracture_error`):

* ``u0_near`` / ``u0_far``: the reference displacement u0 in matrix cells closer than 1 % of the
  domain size L to a fracture (10 m on Salt Cove) / farther than 10 % of L (100 m);
* ``traction_n`` / ``traction_t``: the contact traction of X0, normal component and magnitude of
  the tangential one (frame invariant: the tangent orientation may differ between meshes);
* ``aperture`` / ``pressure``: the mechanical aperture and the fracture pressure change after a
  short injection from X0 (at the fixed point a_mech = 0 on every fracture cell by construction,
  so the aperture of X0 itself is trivially exact);
* ``open`` / ``stick`` / ``slip``: counts of the contact states of X0 (numbers, no error).

``--cases`` adds the verification cases of :mod:`refstate_dfm.studies.verification_cases`
(errors against their closed-form solutions, observed orders between levels). ``--docs`` writes
the tables into ``docs/data/accuracy/``, the plots into ``docs/figures/accuracy/`` and the
generated sections of ``docs/accuracy_cost.md``.
"""
from __future__ import annotations

import argparse
import csv
import hashlib
import json
import math
import os
import platform
import re
import resource
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from . import StudyError

__all__ = [
    "ERRORS", "COUNTS", "Config", "StudyPlan", "MatrixMesh", "FractureMesh", "add_arguments", "main",
    "scene_plan", "case_plan", "run_key", "run_study", "pareto_front", "matrix_error", "fracture_error",
    "lsq_gradient", "locate", "nearest_segment", "machine_description", "scene_errors",
]

#: version of the stored run format (part of every cache key)
FORMAT = 1
#: error metrics of a scene run against the reference (relative L2)
ERRORS = ("u0_near", "u0_far", "traction_n", "traction_t", "aperture", "pressure")
COUNTS = ("open", "stick", "slip")
TIME_PARTS = ("mesh", "discretize", "assemble", "solve", "other")
#: distance thresholds of the near / far regions, as fractions of L = max(width, height)
NEAR, FAR = 0.01, 0.1
#: fracture quantities split by region (:func:`fracture_region_errors`): within
#: ``SINGULAR_RADIUS`` x the run's h_fracture of a fracture tip or intersection ("singular")
#: and elsewhere ("regular")
REGION_QUANTITIES = ("traction_n", "traction_t", "slip", "aperture", "pressure")
REGIONS = ("singular", "regular")
SINGULAR_RADIUS = 2.0
#: the default forward run's source length (m): the injection is spread over +-4 m along the
#: fracture (Flow.injection), so that it does not move with the mesh (2 cells at h_fracture 4 m)
INJECTION_LENGTH = 8.0
#: default one-factor sweeps (factors of the base value, or absolute values)
LADDER = (4.0, 2.0, 1.0, 0.5, 0.25)
H_FAR_FACTORS = (5.0 / 3.0, 10.0 / 3.0)
NEWTON_TOLERANCES = (1e-4, 1e-6, 1e-8, 1e-12)
INIT_TOLERANCES = (1e-4, 1e-6, 1e-10)
#: tip gradings (``mesh.tip_refinement``; 1 = ungraded) swept at these factors of the base h_fracture
TIP_REFINEMENTS = (1.0, 0.3)
TIP_FACTORS = (2.0, 1.0, 0.5)
#: one ``init --adapt`` step (:func:`refstate_dfm.indicators.adapt`) from these factors of the base
#: h_fracture, to these fractions of the first level's estimate
ADAPT_FACTORS = (2.0, 1.0)
ADAPT_FRACTIONS = (0.5, 0.25)
#: the same step with the fracture-mechanics indicator weighted by this factor (``adapt(weights=)``)
ADAPT_FRACTURE_WEIGHT = 10.0
GROUPS = ("h_fracture", "h_far", "combination", "tip_refinement", "adapt", "newton_tolerance", "init_tolerance",
          "discretization", "linear_solver", "preset")
#: groups whose ratios are read against the default run at the solver-sweep mesh
SOLVER_GROUPS = ("newton_tolerance", "init_tolerance", "discretization", "linear_solver")


# ============================================================================================
# the plan: configurations and their keys
# ============================================================================================
@dataclass(frozen=True)
class Config:
    """One run: a scene configuration (``overrides`` on the base scene) or a verification case."""

    group: str
    label: str
    overrides: tuple[tuple[str, Any], ...] = ()
    case: str | None = None
    level: int | None = None
    options: tuple[tuple[str, Any], ...] = ()
    #: scene runs: adapt the mesh once first, to this fraction of the first estimate (``adapt``),
    #: with these indicator weights
    adapt: float | None = None
    adapt_weights: tuple[tuple[str, float], ...] = ()

    @property
    def kind(self) -> str:
        return "scene" if self.case is None else "case"


@dataclass
class StudyPlan:
    """Configurations of one study and how to run them."""

    name: str
    configs: list[Config]
    base_scene: Any = None  # a Scene for scene studies
    reference: Config | None = None
    forward: dict[str, Any] = field(default_factory=dict)


def _fmt(x: float) -> str:
    return f"{x:g}"


def scene_plan(scene: Any, name: str, *, ladder: Sequence[float] = LADDER,
               h_far: Sequence[float] | None = None, groups: Iterable[str] = GROUPS,
               forward: Mapping[str, Any] | None = None, solver_factor: float = 2.0) -> StudyPlan:
    """The one-factor-at-a-time sweep around ``scene`` (the base) and its reference run.

    ``ladder``: factors of the base ``h_fracture`` (the smallest gives the reference);
    ``h_far``: absolute far-field sizes (default: 5/3 and 10/3 of the base h_far, i.e. 50 and
    100 m for 30 m); combinations pair the ladder's factors coarser than the base with these
    sizes. The solver settings (Newton and initializer tolerances, discretization, linear solver)
    are swept at ``solver_factor`` times the base h_fracture (2 m on Salt Cove), where a run
    costs a fraction of the base's; their ratios are read against the default run there.
    """
    from ..presets import PRESETS, preset_overrides

    groups = set(groups)
    unknown = groups - set(GROUPS)
    if unknown:
        raise StudyError(f"unknown study group(s) {sorted(unknown)}; choose from {GROUPS}")
    if not ladder:
        raise StudyError("the h_fracture ladder is empty")
    hf0, hfar0 = scene.mesh.h_fracture, scene.mesh.h_far
    h_far = tuple(h_far) if h_far else tuple(round(f * hfar0, 9) for f in H_FAR_FACTORS)
    ladder = sorted({float(f) for f in ladder}, reverse=True)
    hfs = [round(f * hf0, 12) for f in ladder]
    ref = Config("reference", f"h_fracture={_fmt(hfs[-1])}", (("mesh.h_fracture", hfs[-1]),))
    configs: list[Config] = [ref]
    if "h_fracture" in groups:
        configs += [Config("h_fracture", f"h_fracture={_fmt(h)}", (("mesh.h_fracture", h),)) for h in hfs[:-1]]
    if "h_far" in groups:
        configs += [Config("h_far", f"h_far={_fmt(h)}", (("mesh.h_far", h),)) for h in h_far]
    if "combination" in groups:
        for h in hfs[:-1]:
            if h <= hf0:
                continue
            configs += [Config("combination", f"h_fracture={_fmt(h)}, h_far={_fmt(H)}",
                               (("mesh.h_fracture", h), ("mesh.h_far", H))) for H in h_far if H >= h]
    if "tip_refinement" in groups:
        for f in TIP_FACTORS:
            h = round(f * hf0, 12)
            configs += [Config("tip_refinement", f"tip_refinement={_fmt(t)}, h_fracture={_fmt(h)}",
                               (("mesh.h_fracture", h), ("mesh.tip_refinement", t)))
                        for t in TIP_REFINEMENTS if t != scene.mesh.tip_refinement]
    if "adapt" in groups:
        for f in ADAPT_FACTORS:
            h = round(f * hf0, 12)
            configs += [Config("adapt", f"adapt from h_fracture={_fmt(h)} to {_fmt(q)} of the estimate",
                               (("mesh.h_fracture", h),), adapt=q) for q in ADAPT_FRACTIONS]
            w = ADAPT_FRACTURE_WEIGHT
            configs += [Config("adapt", f"adapt from h_fracture={_fmt(h)} to {_fmt(q)} of the estimate, "
                               f"fracture_mechanics x{_fmt(w)}", (("mesh.h_fracture", h),), adapt=q,
                               adapt_weights=(("fracture_mechanics", w),)) for q in ADAPT_FRACTIONS]
    hs = round(solver_factor * hf0, 12)
    at = (("mesh.h_fracture", hs),) if hs != hf0 else ()
    where = f" (h_fracture={_fmt(hs)})" if at else ""
    if "newton_tolerance" in groups:
        configs += [Config("newton_tolerance", f"newton_tolerance={_fmt(t)}{where}",
                           at + (("solver.newton_tolerance", t),))
                    for t in NEWTON_TOLERANCES if t != scene.solver.newton_tolerance]
    if "init_tolerance" in groups:
        configs += [Config("init_tolerance", f"init_tolerance={_fmt(t)}{where}",
                           at + (("initialization.tolerance", t),))
                    for t in INIT_TOLERANCES if t != scene.initialization.tolerance]
    if "discretization" in groups:
        other = "tpfa" if scene.solver.discretization == "mpfa" else "mpfa"
        configs.append(Config("discretization", f"discretization={other}{where}",
                              at + (("solver.discretization", other),)))
    if "linear_solver" in groups:
        configs.append(Config("linear_solver", f"linear_solver=direct (SuperLU){where}",
                              at + (("solver.linear_solver", "direct"),)))
    if at and groups & {"newton_tolerance", "init_tolerance", "discretization", "linear_solver"}:
        configs.append(Config("solver_base", f"h_fracture={_fmt(hs)}", at))
    if "preset" in groups:
        configs += [Config("preset", f"preset {p}", tuple(sorted(preset_overrides(p, scene.domain.box).items())))
                    for p in PRESETS]
    base = Config("base", "base (scene as given)")
    configs.insert(1, base)
    return StudyPlan(name=name, configs=configs, base_scene=scene, reference=ref,
                     forward=dict(forward or default_forward(scene)))


def default_forward(scene: Any) -> dict[str, Any]:
    """The short forward run after X0: ``[simulation]`` if the scene has an injection, else
    1e-4 kg/s into the fracture nearest the domain centre for two days in 1-day steps, spread over
    :data:`INJECTION_LENGTH` along it (a fixed, mesh-independent source)."""
    sim = scene.simulation
    if sim is not None and sim.injection is not None and sim.injection.point is not None:
        return {"end_time": sim.end_time, "time_step": sim.time_step,
                "point": list(sim.injection.point), "rate": sim.injection.rate,
                "length": float(getattr(sim.injection, "length", 0.0)) or INJECTION_LENGTH}
    x0, y0, x1, y1 = scene.domain.box
    return {"end_time": 2 * 86400.0, "time_step": 86400.0, "point": [0.5 * (x0 + x1), 0.5 * (y0 + y1)],
            "rate": 1e-4, "length": INJECTION_LENGTH}


#: options of the verification cases that change only the cost (solver settings): their
#: alternative values run at the second-finest level only; the others at every level
SOLVER_OPTIONS = ("newton_tolerance", "linear_solver")


def case_plan(names: Iterable[str] | None = None, max_level: int | None = None) -> StudyPlan:
    """Verification cases: every level with the default options; every alternative value of
    each option (one at a time) at every level, except the solver options
    (:data:`SOLVER_OPTIONS`), which run at the second-finest level. ``max_level`` drops finer levels."""
    from . import verification_cases as vc

    names = list(vc.CASES) if names is None else list(names)
    configs: list[Config] = []
    for name in names:
        if name not in vc.CASES:
            raise StudyError(f"unknown verification case {name!r}; choose from {sorted(vc.CASES)}")
        spec = vc.CASES[name]
        levels = [lv for lv in spec.levels if max_level is None or lv <= max_level] or [spec.levels[0]]
        configs += [Config(f"case:{name}", "default", case=name, level=int(lv)) for lv in levels]
        for opt, values in spec.options.items():
            at = levels[-2:-1] or levels[-1:] if opt in SOLVER_OPTIONS else levels
            for v in tuple(values)[1:]:
                configs += [Config(f"case:{name}", f"{opt}={v}", case=name, level=int(lv), options=((opt, v),))
                            for lv in at]
    return StudyPlan(name="verification", configs=configs)


def _jsonable(x: Any) -> Any:
    if isinstance(x, Mapping):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, (np.integer,)):
        return int(x)
    if isinstance(x, (np.floating,)):
        return float(x)
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, Path):
        return str(x)
    return x


def run_key(payload: Mapping[str, Any]) -> str:
    """Cache key: sha256 of the canonical JSON of ``payload`` (scene dict, options, version)."""
    from .. import __version__

    text = json.dumps(_jsonable({"payload": payload, "version": __version__, "format": FORMAT}),
                      sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:24]


def _job(plan: StudyPlan, cfg: Config) -> dict[str, Any]:
    """The worker's input for ``cfg`` (its key hashes all of it)."""
    if cfg.kind == "case":
        return {"kind": "case", "case": cfg.case, "level": cfg.level, "options": dict(cfg.options)}
    scene = plan.base_scene.replace(**dict(cfg.overrides)) if cfg.overrides else plan.base_scene
    job = {"kind": "scene", "scene": scene.to_dict(), "forward": plan.forward}
    if cfg.adapt is not None:
        job["adapt"] = float(cfg.adapt)
        if cfg.adapt_weights:
            job["adapt_weights"] = dict(cfg.adapt_weights)
    return job


# ============================================================================================
# the worker (one configuration, in its own process)
# ============================================================================================
def _peak_rss_mb() -> float:
    kb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return kb / 1024.0 if sys.platform != "darwin" else kb / 1024.0 ** 2


def _segment_array(fr: Any) -> np.ndarray:
    return np.hstack([fr.nodes[fr.cell_nodes[:, 0]], fr.nodes[fr.cell_nodes[:, 1]]])


def _run_scene(job: Mapping[str, Any]) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    from ..model import build
    from ..scene import scene_from_dict
    from ..solvers.linear import resolve_backend

    scene = scene_from_dict(job["scene"])
    fwd = job["forward"]
    t0, c0 = time.perf_counter(), time.process_time()
    acc = {"assemble": 0.0, "solve": 0.0, "mesh": 0.0, "discretize": 0.0}
    adapted = None
    if job.get("adapt") is None:
        model = build(scene, quiet=True)
        init = model.initialize()
    else:  # one adaptation step; the first level's work is counted in the split
        from ..indicators import adapt

        adapted = adapt(scene, target_fraction=float(job["adapt"]), weights=job.get("adapt_weights"))
        model, init = adapted.model, adapted.init
        for k in acc:
            acc[k] += adapted.model0.timings.get(k, 0.0)
    solve_step = model.solve_step

    def counted(*a: Any, **k: Any) -> Any:
        res = solve_step(*a, **k)
        acc["assemble"] += res.seconds_assemble
        acc["solve"] += res.seconds_solve
        return res

    model.solve_step = counted  # type: ignore[method-assign]  # forward-run assemble/solve split
    f0 = model.fields(init.reference)
    run = None
    forward_possible = model.flow and model.has_fractures
    if init.converged and forward_possible:
        run = model.run(init.reference, end_time=fwd["end_time"], time_step=fwd["time_step"],
                        injection={"point": tuple(fwd["point"]), "rate": fwd["rate"],
                                   "length": float(fwd.get("length", 0.0))})
    f1 = model.fields(run.reference, run.final.dx) if run is not None else None
    total, cpu = time.perf_counter() - t0, time.process_time() - c0
    t = model.timings
    sec = {"mesh": t.get("mesh", 0.0) + acc["mesh"], "discretize": t.get("discretize", 0.0) + acc["discretize"],
           "assemble": t.get("assemble", 0.0) + acc["assemble"], "solve": t.get("solve", 0.0) + acc["solve"]}
    sec["other"] = max(total - sum(sec.values()), 0.0)
    sec["total"] = total
    sec["initialize"] = t.get("initialize", 0.0)
    sec["forward"] = t.get("run", 0.0)
    g, fr, mdg = model.mdg.matrix, model.mdg.fracture, model.mdg
    n_unknowns = int(model.dofs()["total"])
    name = scene.solver.linear_solver
    backend = name if name in ("iterative", "petsc") else resolve_backend({"direct": "scipy"}.get(name, name))
    if backend == "pardiso" and n_unknowns < model.solver.pardiso_min_size:
        backend = "scipy"
    last = init.history[-1] if init.history else None
    result = {
        "status": "ok" if init.converged else "not_converged",
        "stop_reason": init.stop_reason,
        "cells": int(g.num_cells), "fracture_cells": int(fr.num_cells), "unknowns": n_unknowns,
        "h_fracture": scene.mesh.h_fracture, "h_far": scene.mesh.h_far,
        "tip_refinement": scene.mesh.tip_refinement,
        "newton_tolerance": scene.solver.newton_tolerance, "init_tolerance": scene.initialization.tolerance,
        "discretization": scene.solver.discretization, "linear_solver": scene.solver.linear_solver,
        "backend": backend,
        "init_iterations": len(init.history),
        "newton_per_iteration": [h.newton_iterations for h in init.history],
        "forward_newton": [s.newton_iterations for s in run.states] if run is not None else [],
        "seconds": sec, "cpu_seconds": cpu,
        "open": last.open if last else 0, "stick": last.stick if last else 0, "slip": last.slip if last else 0,
        "injection_cell": run.injection[1] if run is not None and run.injection else None,
    }
    if adapted is not None:
        result["adapt"] = _jsonable(adapted.summary())
    unsplit = np.zeros((int(mdg.node_parent.max()) + 1, 2))
    unsplit[mdg.node_parent] = g.nodes
    arrays: dict[str, np.ndarray] = {
        "nodes": unsplit, "tris": mdg.node_parent[g.cell_nodes], "centers": g.cell_centers,
        "volumes": g.cell_volumes, "pairs": vertex_pairs(g.cell_nodes),
        "box": np.asarray(scene.domain.box, dtype=float),
    }
    if "displacement" in f0:
        arrays["u0"] = f0["displacement"]
    if fr.num_cells:
        arrays["segments"] = _segment_array(fr)
        arrays["h_fracture"] = np.array(float(scene.mesh.h_fracture))
        if "traction" in f0:
            arrays["traction_n"] = f0["traction"][:, 1]
            arrays["traction_t"] = np.abs(f0["traction"][:, 0])
        if "jump" in f0:
            arrays["slip"] = np.abs(f0["jump"][:, 0])
        if f1 is not None:
            arrays["aperture"] = f1["aperture_mech"]
            if "fracture_pressure" in f1:
                arrays["pressure"] = f1["fracture_pressure"] - f0["fracture_pressure"]
    result["peak_rss_mb"] = _peak_rss_mb()
    return result, arrays


def _run_case(job: Mapping[str, Any]) -> dict[str, Any]:
    from . import verification_cases as vc

    t0, c0 = time.perf_counter(), time.process_time()
    out = dict(vc.run_case(job["case"], int(job["level"]), **job["options"]))
    total, cpu = time.perf_counter() - t0, time.process_time() - c0
    sec = {k: float(v) for k, v in dict(out.get("seconds", {})).items()}
    parts = {k: sec.get(k, 0.0) for k in TIME_PARTS if k != "other"}
    sec.update(parts)
    sec["other"] = max(total - sum(parts.values()), 0.0)
    sec["total"] = total
    out["seconds"] = sec
    out["cpu_seconds"] = cpu
    out["status"] = "ok"
    out["peak_rss_mb"] = _peak_rss_mb()
    return _jsonable(out)


def _atomic_write(path: Path, write: Callable[[Path], None]) -> None:
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        write(tmp)
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()


def source_hash() -> str:
    """sha256 (16 hex digits) of the package's Python sources: recorded with every run (not part
    of the cache key), so that a table mixing runs of different code says so."""
    import refstate_dfm

    root = Path(refstate_dfm.__file__).resolve().parent
    h = hashlib.sha256()
    for path in sorted(root.rglob("*.py")):
        h.update(path.relative_to(root).as_posix().encode())
        h.update(path.read_bytes())
    return h.hexdigest()[:16]


def worker(job_file: str | os.PathLike[str]) -> int:
    """Run the job in ``job_file`` (JSON with ``job``, ``result``, ``fields``); write the result
    JSON (and the fields ``.npz``) atomically. The result is written last: it marks completion."""
    spec = json.loads(Path(job_file).read_text(encoding="utf-8"))
    job, result_path = spec["job"], Path(spec["result"])
    try:
        if job["kind"] == "scene":
            result, arrays = _run_scene(job)
            fields_path = Path(spec["fields"])
            _atomic_write(fields_path, lambda p: np.savez_compressed(open(p, "wb"), **arrays))
        else:
            result = _run_case(job)
    except Exception as e:  # noqa: BLE001 - a failed configuration is a result of the study
        import traceback

        traceback.print_exc()
        result = {"status": "failed", "error": f"{type(e).__name__}: {e}", "peak_rss_mb": _peak_rss_mb()}
    result["job"] = job
    result["source_hash"] = source_hash()
    try:  # 1-minute load average at the end of the run: timings on a loaded machine are inflated
        result["load_average"] = round(os.getloadavg()[0], 2)
    except OSError:
        pass
    _atomic_write(result_path, lambda p: p.write_text(json.dumps(_jsonable(result), indent=1), encoding="utf-8"))
    return 0


# ============================================================================================
# running a plan (subprocesses, cache, progress)
# ============================================================================================
def default_cache() -> Path:
    """``$REFSTATE_DFM_CACHE/accuracy`` (or the user cache's ``accuracy``)."""
    from ..data import cache_dir

    return cache_dir() / "accuracy"


def _child_env() -> dict[str, str]:
    import refstate_dfm

    env = dict(os.environ)
    root = str(Path(refstate_dfm.__file__).resolve().parents[1])
    env["PYTHONPATH"] = os.pathsep.join([root, *[p for p in env.get("PYTHONPATH", "").split(os.pathsep) if p]])
    env.setdefault("MPLBACKEND", "Agg")
    return env


def _launch(job: Mapping[str, Any], key: str, cache: Path, timeout: float | None) -> dict[str, Any]:
    result, fields_path, log = cache / f"{key}.json", cache / f"{key}.npz", cache / f"{key}.log"
    with tempfile.NamedTemporaryFile("w", suffix=".json", dir=cache, delete=False) as fh:
        json.dump({"job": _jsonable(job), "result": str(result), "fields": str(fields_path)}, fh)
        job_file = fh.name
    try:
        with open(log, "w", encoding="utf-8") as lf:
            proc = subprocess.Popen([sys.executable, "-m", "refstate_dfm.studies.accuracy", "worker", job_file],
                                    stdout=lf, stderr=subprocess.STDOUT, env=_child_env())
            try:
                code = proc.wait(timeout=timeout)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
                return {"status": "failed", "error": f"timeout after {timeout:g} s", "job": job, "cached": False}
            except BaseException:
                proc.kill()
                proc.wait()
                raise
    finally:
        Path(job_file).unlink(missing_ok=True)
    if not result.is_file():
        tail = log.read_text(encoding="utf-8", errors="replace")[-2000:]
        return {"status": "failed", "error": f"worker exited with code {code}: {tail.strip()[-500:]}",
                "job": job, "cached": False}
    return json.loads(result.read_text(encoding="utf-8"))


@dataclass
class RunRecord:
    """A configuration with its key and result."""

    config: Config
    key: str
    result: dict[str, Any]
    new: bool


def run_study(plan: StudyPlan, cache: Path, *, fresh: bool = False, timeout: float | None = None,
              progress: bool | None = None, launch: Callable[..., dict[str, Any]] | None = None,
              cached_only: bool = False) -> list[RunRecord]:
    """Run every configuration of ``plan`` not yet in ``cache`` (all with ``fresh``), one
    subprocess each; configurations with equal keys run once. Returns one record per config.
    With ``cached_only`` nothing runs: missing configurations get the status ``"missing"``."""
    cache.mkdir(parents=True, exist_ok=True)
    launch = launch or _launch
    jobs = [(cfg, _job(plan, cfg)) for cfg in plan.configs]
    keys = [run_key(job) for _, job in jobs]
    done: dict[str, dict[str, Any]] = {}
    if not fresh:
        for key in set(keys):
            path = cache / f"{key}.json"
            if path.is_file():
                res = json.loads(path.read_text(encoding="utf-8"))
                if res.get("status") != "failed":
                    done[key] = res
    todo = [(cfg, job, key) for (cfg, job), key in zip(jobs, keys) if key not in done]
    unique_todo = sorted({key: (cfg, job, key) for cfg, job, key in todo}.values(),
                         key=lambda item: _cost_rank(plan, item[0]))
    if cached_only:
        for _, job, key in unique_todo:
            done[key] = {"status": "missing", "error": "not run yet", "job": job}
        unique_todo = []
    show = sys.stderr.isatty() if progress is None else progress
    new: set[str] = set()
    with _progress_bar(show, len(set(keys)), len(set(keys)) - len(unique_todo), plan.name) as step:
        for cfg, job, key in unique_todo:
            step(f"{cfg.group}: {cfg.label}" + (f" level {cfg.level}" if cfg.level is not None else ""), None)
            t0 = time.perf_counter()
            res = launch(job, key, cache, timeout)
            done[key] = res
            new.add(key)
            step(None, f"{cfg.label}: {res.get('status')} in {time.perf_counter() - t0:.1f} s")
    return [RunRecord(cfg, key, done[key], key in new) for (cfg, _), key in zip(jobs, keys)]


def _cost_rank(plan: StudyPlan, cfg: Config) -> tuple[int, float]:
    """Run order: the reference first (every error needs it), then cheapest first (so that a
    stopped study has the most results): by level, or by the estimated cell count (L / h)^2."""
    if cfg == plan.reference:
        return (0, 0.0)
    if cfg.kind == "case":
        return (1, float(cfg.level or 0))
    over = dict(cfg.overrides)
    h = float(over.get("mesh.h_fracture", plan.base_scene.mesh.h_fracture))
    slow = 2.0 if over.get("solver.linear_solver") == "direct" else 1.0  # SuperLU on a large system
    return (1, slow / h**2)


class _progress_bar:
    """Runs done / total on stderr (rich on a terminal, one line per run otherwise)."""

    def __init__(self, rich_bar: bool, total: int, completed: int, name: str) -> None:
        self.rich, self.total, self.completed, self.name = rich_bar, total, completed, name
        self.progress: Any = None

    def __enter__(self) -> Callable[[str | None, str | None], None]:
        if self.rich:
            from rich.console import Console
            from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

            self.progress = Progress(TextColumn(f"{self.name}"), BarColumn(), MofNCompleteColumn(),
                                     TimeElapsedColumn(), TextColumn("{task.description}"),
                                     console=Console(stderr=True), transient=False)
            self.progress.__enter__()
            self.task = self.progress.add_task("", total=self.total, completed=self.completed)
        elif self.completed:
            print(f"[{self.name}] {self.completed}/{self.total} runs cached", file=sys.stderr, flush=True)
        return self.step

    def step(self, starting: str | None, finished: str | None) -> None:
        if starting is not None:
            if self.progress is not None:
                self.progress.update(self.task, description=starting)
            else:
                print(f"[{self.name}] {self.completed + 1}/{self.total} {starting} ...", file=sys.stderr, flush=True)
        if finished is not None:
            self.completed += 1
            if self.progress is not None:
                self.progress.update(self.task, advance=1)
                self.progress.console.print(f"  {finished}")
            else:
                print(f"[{self.name}]   {finished}", file=sys.stderr, flush=True)

    def __exit__(self, *exc: Any) -> None:
        if self.progress is not None:
            self.progress.__exit__(*exc)


# ============================================================================================
# transfer between meshes and errors
# ============================================================================================
@dataclass
class MatrixMesh:
    """A matrix triangulation (unsplit nodes) with cell centres, areas and face-neighbour pairs."""

    nodes: np.ndarray
    tris: np.ndarray
    centers: np.ndarray
    volumes: np.ndarray
    pairs: np.ndarray  # (m, 2) neighbouring cells (sharing a node of the split grid)

    @classmethod
    def from_arrays(cls, a: Mapping[str, np.ndarray]) -> MatrixMesh:
        return cls(a["nodes"], a["tris"], a["centers"], a["volumes"], a["pairs"])

    @classmethod
    def from_triangles(cls, nodes: np.ndarray, tris: np.ndarray) -> MatrixMesh:
        """From nodes and triangles (neighbours: triangles sharing a node)."""
        p = nodes[tris]
        area = 0.5 * np.abs((p[:, 1, 0] - p[:, 0, 0]) * (p[:, 2, 1] - p[:, 0, 1])
                            - (p[:, 2, 0] - p[:, 0, 0]) * (p[:, 1, 1] - p[:, 0, 1]))
        return cls(nodes, tris, p.mean(axis=1), area, vertex_pairs(tris))


def vertex_pairs(cell_nodes: np.ndarray) -> np.ndarray:
    """Pairs (i < j) of cells that share a node. On a split grid the nodes along a fracture are
    duplicated, so the pairs do not cross fractures (except at a tip node)."""
    import scipy.sparse as sps

    n = cell_nodes.shape[0]
    inc = sps.csr_matrix((np.ones(cell_nodes.size), (np.repeat(np.arange(n), cell_nodes.shape[1]),
                                                     cell_nodes.ravel())), shape=(n, int(cell_nodes.max()) + 1))
    adj = sps.triu(inc @ inc.T, k=1).tocoo()
    return np.column_stack([adj.row, adj.col]).astype(np.int64)


def locate(mesh: MatrixMesh, points: np.ndarray) -> np.ndarray:
    """Index of the triangle of ``mesh`` containing each point (-1 outside)."""
    from matplotlib.tri import TrapezoidMapTriFinder, Triangulation

    tri = Triangulation(mesh.nodes[:, 0], mesh.nodes[:, 1], mesh.tris)
    return np.asarray(TrapezoidMapTriFinder(tri)(points[:, 0], points[:, 1]), dtype=int)


def lsq_gradient(mesh: MatrixMesh, values: np.ndarray) -> np.ndarray:
    """Least-squares cell gradients from the neighbours of :func:`vertex_pairs` (which do not
    cross fractures);
    zero where the neighbours do not span the plane. ``values`` (n,) or (n, k) -> (n, 2[, k])."""
    v = values.reshape(values.shape[0], -1)
    a, b = mesh.pairs[:, 0], mesh.pairs[:, 1]
    d = mesh.centers[b] - mesh.centers[a]
    dv = v[b] - v[a]
    n = mesh.centers.shape[0]
    idx = np.concatenate([a, b])
    dd = np.concatenate([d[:, :, None] * d[:, None, :]] * 2)
    dr = np.concatenate([d[:, :, None] * dv[:, None, :]] * 2)
    m = _bincount_rows(idx, np.ones(idx.size), dd.reshape(idx.size, 4), n).reshape(n, 2, 2)
    r = _bincount_rows(idx, np.ones(idx.size), dr.reshape(idx.size, -1), n).reshape(n, 2, v.shape[1])
    det = m[:, 0, 0] * m[:, 1, 1] - m[:, 0, 1] * m[:, 1, 0]
    scale = np.maximum(m[:, 0, 0] + m[:, 1, 1], 1e-300) ** 2
    ok = det > 1e-10 * scale
    inv = np.zeros_like(m)
    inv[ok, 0, 0], inv[ok, 1, 1] = m[ok, 1, 1] / det[ok], m[ok, 0, 0] / det[ok]
    inv[ok, 0, 1], inv[ok, 1, 0] = -m[ok, 0, 1] / det[ok], -m[ok, 1, 0] / det[ok]
    g = np.einsum("nij,njk->nik", inv, r)
    return g.reshape((n, 2) + values.shape[1:])


def _rel_l2(diff: np.ndarray, ref: np.ndarray, w: np.ndarray) -> float:
    num = float(np.sum(w * np.sum(diff.reshape(diff.shape[0], -1) ** 2, axis=1)))
    den = float(np.sum(w * np.sum(ref.reshape(ref.shape[0], -1) ** 2, axis=1)))
    if den == 0.0:
        return 0.0 if num == 0.0 else math.inf
    return math.sqrt(num / den)


def _bincount_rows(idx: np.ndarray, weights: np.ndarray, values: np.ndarray, n: int) -> np.ndarray:
    """sum of ``weights * values`` per ``idx`` (values (m, k)) -> (n, k)."""
    return np.column_stack([np.bincount(idx, weights=weights * values[:, k], minlength=n)
                            for k in range(values.shape[1])])


def matrix_compare(coarse: MatrixMesh, fine: MatrixMesh, v_coarse: np.ndarray, v_fine: np.ndarray, *,
                   linear_correction: bool = True, fine_gradient: np.ndarray | None = None
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Per coarse cell: (coarse value at the comparison point, fine projection, counted mask,
    comparison point); values (n, k). See :func:`matrix_error`. ``fine_gradient`` may pass the fine field's
    :func:`lsq_gradient` when several coarse meshes are compared with one fine field."""
    owner = locate(coarse, fine.centers)
    inside = owner >= 0
    n = coarse.centers.shape[0]
    vf = v_fine.reshape(v_fine.shape[0], -1)
    w, o = fine.volumes[inside], owner[inside]
    area = np.bincount(o, weights=w, minlength=n)
    covered = area > 0
    avg = _bincount_rows(o, w, vf[inside], n)
    xbar = _bincount_rows(o, w, fine.centers[inside], n)
    avg[covered] /= area[covered, None]
    xbar[covered] /= area[covered, None]
    vc = v_coarse.reshape(n, -1).astype(float)
    target = vc.copy()
    point = coarse.centers.copy()
    if linear_correction:
        point[covered] = xbar[covered]
        shift = np.where(covered[:, None], xbar - coarse.centers, 0.0)
        target = vc + np.einsum("nj,njk->nk", shift, lsq_gradient(coarse, vc).reshape(n, 2, -1))
    if not covered.all():  # coarse cells finer than the fine mesh there: sample the fine field
        miss = np.flatnonzero(~covered)
        host = locate(fine, coarse.centers[miss])
        ok = host >= 0
        val = vf[host[ok]]
        if linear_correction:
            gf = lsq_gradient(fine, vf) if fine_gradient is None else fine_gradient
            gf = gf.reshape(vf.shape[0], 2, -1)
            val = val + np.einsum("nj,njk->nk", coarse.centers[miss[ok]] - fine.centers[host[ok]], gf[host[ok]])
        avg[miss[ok]] = val
        target[miss[ok]] = vc[miss[ok]]
        covered[miss[ok]] = True
    return target, avg, covered, point


def remove_rigid_motion(diff: np.ndarray, centers: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """``diff`` (n, 2) minus its weighted least-squares rigid motion (two translations and a
    rotation). Under traction boundaries u0 is defined up to a rigid motion (fixed by anchor
    cells whose position depends on the mesh), so displacements are compared modulo one."""
    xc = np.average(centers, axis=0, weights=weights)
    r = centers - xc
    modes = np.zeros((centers.shape[0], 2, 3))
    modes[:, 0, 0] = 1.0
    modes[:, 1, 1] = 1.0
    modes[:, 0, 2], modes[:, 1, 2] = -r[:, 1], r[:, 0]
    a = np.einsum("n,nik,nil->kl", weights, modes, modes)
    b = np.einsum("n,nik,ni->k", weights, modes, diff)
    return diff - modes @ np.linalg.solve(a, b)


def matrix_error(coarse: MatrixMesh, fine: MatrixMesh, v_coarse: np.ndarray, v_fine: np.ndarray,
                 mask: np.ndarray | None = None, *, linear_correction: bool = True, rigid: bool = False) -> float:
    """Relative L2 error of the coarse cell values against the fine field.

    Every fine cell is assigned, by its centroid, to the coarse cell containing it; the coarse
    value is compared with the area-weighted average of its fine cells (an L2 projection onto
    the coarse cells; fractures are edges of both meshes, so no fine cell straddles one). That
    is exact for a fine field that is piecewise constant on the coarse cells. The union of the
    assigned fine cells has a centroid x̄_K slightly off the coarse centroid x_K, an O(h_fine)
    shift that a smooth field turns into an O(h_fine) discrepancy; with ``linear_correction``
    the coarse value is moved to x̄_K with its least-squares gradient, which makes the
    comparison exact for linear fields. Coarse cells that contain no fine centroid (where the
    coarse mesh is the finer one) take the fine value at their centroid instead. With ``rigid``
    (2-vector fields) the difference's rigid motion over all cells is removed first
    (:func:`remove_rigid_motion`). ``mask`` selects the coarse cells that count.
    """
    target, avg, covered, point = matrix_compare(coarse, fine, v_coarse, v_fine, linear_correction=linear_correction)
    return _masked_errors(coarse, target, avg, covered, point, {"all": mask}, rigid)["all"]


def _masked_errors(coarse: MatrixMesh, target: np.ndarray, avg: np.ndarray, covered: np.ndarray, point: np.ndarray,
                   masks: Mapping[str, np.ndarray | None], rigid: bool) -> dict[str, float]:
    diff = target - avg
    if rigid:  # the rigid modes evaluated at the comparison points
        diff = diff.copy()
        diff[covered] = remove_rigid_motion(diff[covered], point[covered], coarse.volumes[covered])
    out = {}
    for name, mask in masks.items():
        sel = covered if mask is None else covered & mask
        out[name] = (_rel_l2(diff[sel], avg[sel], coarse.volumes[sel]) if sel.any()
                     else math.nan)  # no cell in the region (e.g. none within the near distance)
    return out


@dataclass
class FractureMesh:
    """Fracture cells as segments ``(x0, y0, x1, y1)``."""

    segments: np.ndarray

    @property
    def centers(self) -> np.ndarray:
        return 0.5 * (self.segments[:, :2] + self.segments[:, 2:])

    @property
    def lengths(self) -> np.ndarray:
        return np.hypot(*(self.segments[:, 2:] - self.segments[:, :2]).T)


def nearest_segment(segments: np.ndarray, points: np.ndarray, k: int = 16) -> tuple[np.ndarray, np.ndarray]:
    """Index of and distance to the nearest segment for each point (exact among the ``k``
    segments with the nearest midpoints, which suffices for meshes of bounded aspect)."""
    from scipy.spatial import cKDTree

    mid = 0.5 * (segments[:, :2] + segments[:, 2:])
    k = min(k, segments.shape[0])
    _, cand = cKDTree(mid).query(points, k=k)
    cand = cand.reshape(points.shape[0], k)
    a, b = segments[cand, :2], segments[cand, 2:]
    d = b - a
    t = np.clip(np.einsum("nkj,nkj->nk", points[:, None, :] - a, d)
                / np.maximum(np.einsum("nkj,nkj->nk", d, d), 1e-300), 0.0, 1.0)
    dist = np.linalg.norm(points[:, None, :] - (a + t[..., None] * d), axis=2)
    j = np.argmin(dist, axis=1)
    rows = np.arange(points.shape[0])
    return cand[rows, j], dist[rows, j]


def fracture_error(coarse: FractureMesh, fine: FractureMesh, v_coarse: np.ndarray, v_fine: np.ndarray) -> float:
    """Relative L2 (length-weighted) error of coarse fracture cell values against the fine ones:
    each fine cell goes to the coarse cell nearest its midpoint, length-weighted averages are
    compared; coarse cells without fine cells take the fine cell nearest their midpoint."""
    diff, avg = fracture_pointwise(coarse, fine, v_coarse, v_fine)
    return _rel_l2(diff, avg, coarse.lengths)


@dataclass(frozen=True)
class EndNodes:
    """The cell ends of fracture cells given as segments, merged into nodes (coincident to
    1e-9 of the extent): ``cell_node`` (Nfc, 2) the node of each cell's start and end,
    ``points`` (m, 2), ``degree`` (m,) (cells per node), ``singular`` (m,) tips (degree 1 off the
    box boundary) and intersections (degree >= 3)."""

    cell_node: np.ndarray
    points: np.ndarray
    degree: np.ndarray
    singular: np.ndarray


def end_nodes(segments: np.ndarray, box: Sequence[float]) -> EndNodes:
    """:class:`EndNodes` of ``segments`` (Nfc, 4) in ``box``."""
    n = segments.shape[0]
    ends = np.concatenate([segments[:, :2], segments[:, 2:]])
    scale = max(float(np.ptp(ends)), 1.0)
    keys = np.round(ends / (1e-9 * scale)).astype(np.int64)
    _, first, inv, deg = np.unique(keys, axis=0, return_index=True, return_inverse=True, return_counts=True)
    pts = ends[first]
    x0, y0, x1, y1 = (float(v) for v in box)
    tol = 1e-9 * scale
    on = ((np.abs(pts[:, 0] - x0) < tol) | (np.abs(pts[:, 0] - x1) < tol)
          | (np.abs(pts[:, 1] - y0) < tol) | (np.abs(pts[:, 1] - y1) < tol))
    inv = inv.ravel()
    return EndNodes(cell_node=np.column_stack([inv[:n], inv[n:]]), points=pts, degree=deg,
                    singular=((deg == 1) & ~on) | (deg >= 3))


def singular_points(segments: np.ndarray, box: Sequence[float], *,
                    with_degree: bool = False) -> np.ndarray | tuple[np.ndarray, np.ndarray]:
    """Fracture tips (cell ends of degree 1 off the box boundary) and intersections (degree >= 3)
    of fracture cells given as segments, as an ``(n, 2)`` array; ``with_degree``: also each
    point's degree (1 tip, 3 T, 4 X)."""
    e = end_nodes(segments, box)
    pts = e.points[e.singular]
    return (pts, e.degree[e.singular]) if with_degree else pts


def region_masks(segments: np.ndarray, box: Sequence[float], h: float,
                 radius: float = SINGULAR_RADIUS) -> dict[str, np.ndarray]:
    """``{"singular": cells whose midpoint is within radius * h of a tip or intersection,
    "regular": the others}`` for fracture cells given as segments."""
    from scipy.spatial import cKDTree

    pts = singular_points(segments, box)
    mid = 0.5 * (segments[:, :2] + segments[:, 2:])
    if pts.shape[0] == 0:
        near = np.zeros(mid.shape[0], dtype=bool)
    else:
        near = cKDTree(pts).query(mid)[0] < radius * h
    return {"singular": near, "regular": ~near}


def fracture_region_errors(coarse: FractureMesh, fine: FractureMesh, v_coarse: np.ndarray, v_fine: np.ndarray,
                           masks: Mapping[str, np.ndarray]) -> dict[str, float]:
    """:func:`fracture_error` restricted to each region of ``masks`` (coarse cells), each
    normalized by the norm over *all* cells, so that the squares add up to the total's square."""
    diff, avg = fracture_pointwise(coarse, fine, v_coarse, v_fine)
    w = coarse.lengths
    norm = math.sqrt(float(np.sum(w * avg**2)))
    out = {}
    for name, m in masks.items():
        out[name] = math.sqrt(float(np.sum(w[m] * diff[m] ** 2))) / norm if norm > 0 else math.nan
    return out


def fracture_pointwise(coarse: FractureMesh, fine: FractureMesh, v_coarse: np.ndarray,
                       v_fine: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(coarse - transferred fine, transferred fine) per coarse cell, the transfer of
    :func:`fracture_error`."""
    owner, _ = nearest_segment(coarse.segments, fine.centers)
    n = coarse.segments.shape[0]
    w = fine.lengths
    length = np.bincount(owner, weights=w, minlength=n)
    avg = np.bincount(owner, weights=w * v_fine, minlength=n)
    covered = length > 0
    avg[covered] /= length[covered]
    if not covered.all():
        miss = np.flatnonzero(~covered)
        host, _ = nearest_segment(fine.segments, coarse.centers[miss])
        avg[miss] = v_fine[host]
    return np.asarray(v_coarse, float) - avg, avg


def scene_errors(run: Mapping[str, np.ndarray], ref: Mapping[str, np.ndarray],
                 cache: dict[str, Any] | None = None) -> dict[str, float]:
    """The :data:`ERRORS` of a run against the reference, from their stored arrays; u0 modulo
    a rigid motion. ``cache`` keeps the reference's mesh and gradient between calls. Also
    ``slip`` and, per quantity of :data:`REGION_QUANTITIES` and region of :data:`REGIONS`,
    ``<quantity>_<region>`` (:func:`fracture_region_errors`; within 2 h_fracture of a tip or
    intersection vs elsewhere) and ``singular_cells`` (the fraction of cells near one)."""
    cache = {} if cache is None else cache
    out: dict[str, float] = {k: math.nan for k in ERRORS}
    box = run["box"]
    length = max(box[2] - box[0], box[3] - box[1])
    cm = MatrixMesh.from_arrays(run)
    if "mesh" not in cache:
        cache["mesh"] = MatrixMesh.from_arrays(ref)
    fm = cache["mesh"]
    if "u0" in run and "u0" in ref:
        if "u0_gradient" not in cache:
            cache["u0_gradient"] = lsq_gradient(fm, ref["u0"])
        target, avg, covered, point = matrix_compare(cm, fm, run["u0"], ref["u0"], fine_gradient=cache["u0_gradient"])
        if "segments" in run:
            _, dist = nearest_segment(run["segments"], cm.centers)
            masks = {"u0_near": dist < NEAR * length, "u0_far": dist > FAR * length}
        else:
            masks = {"u0_far": None}
        out.update(_masked_errors(cm, target, avg, covered, point, masks, rigid=True))
    if "segments" in run and "segments" in ref:
        cf, ff = FractureMesh(run["segments"]), FractureMesh(ref["segments"])
        for name in ("traction_n", "traction_t", "aperture", "pressure"):
            if name in run and name in ref:
                out[name] = fracture_error(cf, ff, run[name], ref[name])
        h = float(run["h_fracture"]) if "h_fracture" in run else float(np.median(cf.lengths))
        masks = region_masks(run["segments"], box, h)
        for name in REGION_QUANTITIES:
            if name in run and name in ref:
                if name == "slip":
                    out[name] = fracture_error(cf, ff, run[name], ref[name])
                for region, e in fracture_region_errors(cf, ff, run[name], ref[name], masks).items():
                    out[f"{name}_{region}"] = e
        out["singular_cells"] = float(np.mean(masks["singular"]))
    return out


def pareto_front(times: Sequence[float], errors: Sequence[float]) -> np.ndarray:
    """Mask of the points not dominated in (time, error): no other point is at least as fast
    and at least as accurate, and strictly better in one. NaN/inf points are never on it."""
    t, e = np.asarray(times, float), np.asarray(errors, float)
    ok = np.isfinite(t) & np.isfinite(e)
    le = (t[None, :] <= t[:, None]) & (e[None, :] <= e[:, None])
    lt = (t[None, :] < t[:, None]) | (e[None, :] < e[:, None])
    dominated = np.any(le & lt & ok[None, :], axis=1)
    return ok & ~dominated


# ============================================================================================
# tables
# ============================================================================================
def _scene_rows(plan: StudyPlan, records: list[RunRecord], cache: Path) -> list[dict[str, Any]]:
    ref_rec = next(r for r in records if r.config == plan.reference)
    ref_arrays = None
    if ref_rec.result.get("status") in ("ok", "not_converged") and (cache / f"{ref_rec.key}.npz").is_file():
        ref_arrays = dict(np.load(cache / f"{ref_rec.key}.npz"))
    errs: dict[str, dict[str, float]] = {}
    ref_cache: dict[str, Any] = {}
    rows = []
    for rec in records:
        res = rec.result
        row: dict[str, Any] = {"group": rec.config.group, "label": rec.config.label, "key": rec.key,
                               "status": res.get("status"), "error": res.get("error", "")}
        for k in ("h_fracture", "h_far", "tip_refinement", "newton_tolerance", "init_tolerance", "discretization",
                  "linear_solver", "backend", "cells", "fracture_cells", "unknowns", "init_iterations"):
            row[k] = res.get(k)
        row["newton_per_iteration"] = " ".join(str(i) for i in res.get("newton_per_iteration", []))
        row["forward_newton"] = " ".join(str(i) for i in res.get("forward_newton", []))
        sec = res.get("seconds", {})
        for k in (*TIME_PARTS, "total"):
            row[f"t_{k}"] = sec.get(k)
        row["cpu_seconds"] = res.get("cpu_seconds")
        row["peak_rss_mb"] = res.get("peak_rss_mb")
        row["load_average"] = res.get("load_average")
        for k in COUNTS:
            row[k] = res.get(k)
        if rec.key not in errs:
            errs[rec.key] = {k: math.nan for k in ERRORS}
            npz = cache / f"{rec.key}.npz"
            if rec.key == ref_rec.key:
                errs[rec.key] = {k: 0.0 for k in ERRORS}
            elif ref_arrays is not None and res.get("status") in ("ok", "not_converged") and npz.is_file():
                errs[rec.key] = scene_errors(dict(np.load(npz)), ref_arrays, ref_cache)
        for k in ERRORS:
            row[f"err_{k}"] = errs[rec.key][k]
        for k, v in errs[rec.key].items():  # slip and the region split (scene_errors)
            if k not in ERRORS:
                row[f"err_{k}"] = v
        row["reference"] = rec.key == ref_rec.key
        row["source_hash"] = res.get("source_hash", "")
        rows.append(row)
    return rows


def _case_rows(records: list[RunRecord]) -> list[dict[str, Any]]:
    from . import verification_cases as vc

    rows = []
    for rec in records:
        res = rec.result
        row: dict[str, Any] = {"case": rec.config.case, "variant": rec.config.label, "level": rec.config.level,
                               "key": rec.key, "status": res.get("status"), "error": res.get("error", "")}
        for k in ("h", "cells", "unknowns", "newton_iterations"):
            row[k] = res.get(k)
        sec = res.get("seconds", {})
        for k in (*TIME_PARTS, "total"):
            row[f"t_{k}"] = sec.get(k)
        row["cpu_seconds"] = res.get("cpu_seconds")
        row["peak_rss_mb"] = res.get("peak_rss_mb")
        for name, value in dict(res.get("errors", {})).items():
            row[f"err_{name}"] = value
        rows.append(row)
    # observed orders between successive levels, per case and variant (A2's observed_orders)
    groups: dict[tuple[str, str], list[int]] = {}
    for i, row in enumerate(rows):
        groups.setdefault((row["case"], row["variant"]), []).append(i)
    for idx in groups.values():
        idx = sorted((i for i in idx if rows[i]["status"] == "ok"), key=lambda i: rows[i]["level"])
        results = [records[i].result for i in idx]
        names = sorted({k[4:] for i in idx for k in rows[i] if k.startswith("err_")})
        for name in names:
            try:
                rates = list(vc.observed_orders(results, name)) if len(results) > 1 else []
            except (KeyError, ValueError, ZeroDivisionError):
                rates = []
            for j, i in enumerate(idx):
                rows[i][f"order_{name}"] = rates[j - 1] if 0 < j <= len(rates) else None
    return rows


def _columns(rows: list[dict[str, Any]]) -> list[str]:
    cols: list[str] = []
    for row in rows:
        cols += [k for k in row if k not in cols]
    return cols


def write_table(rows: list[dict[str, Any]], stem: Path, meta: Mapping[str, Any]) -> list[Path]:
    """``stem.csv`` and ``stem.json`` (rows plus ``meta``: machine, plan, totals)."""
    stem.parent.mkdir(parents=True, exist_ok=True)
    cols = _columns(rows)

    def csv_write(p: Path) -> None:
        with open(p, "w", newline="", encoding="utf-8") as fh:
            w = csv.DictWriter(fh, fieldnames=cols)
            w.writeheader()
            for row in rows:
                w.writerow({k: _csv_value(row.get(k)) for k in cols})

    def json_write(p: Path) -> None:
        clean = [{k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in r.items()}
                 for r in rows]
        p.write_text(json.dumps(_jsonable({"meta": meta, "rows": clean}), indent=1), encoding="utf-8")

    out = [stem.with_suffix(".csv"), stem.with_suffix(".json")]
    _atomic_write(out[0], csv_write)
    _atomic_write(out[1], json_write)
    return out


def _csv_value(v: Any) -> Any:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return ""
    if isinstance(v, float):
        return f"{v:.6g}"
    return v


# ============================================================================================
# machine
# ============================================================================================
def machine_description() -> dict[str, Any]:
    """Platform, CPU model (/proc/cpuinfo), cores, memory, load and library versions."""
    import scipy

    from .. import __version__
    from ..solvers.linear import pardiso_available

    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.lower().startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    mem = None
    try:
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemTotal"):
                mem = round(int(line.split()[1]) / 1024 ** 2, 1)
    except OSError:
        pass
    try:
        load = [round(x, 2) for x in os.getloadavg()]
    except OSError:
        load = None
    return {"platform": platform.platform(), "cpu": cpu, "cores": os.cpu_count(), "memory_gb": mem,
            "load_average_at_start": load, "python": platform.python_version(), "numpy": np.__version__,
            "scipy": scipy.__version__, "pypardiso": pardiso_available(), "refstate_dfm": __version__}


# ============================================================================================
# plots
# ============================================================================================
ERROR_LABELS = {"u0_near": "u0 near fractures", "u0_far": "u0 far from fractures",
                "traction_n": "normal contact traction", "traction_t": "tangential contact traction",
                "aperture": "aperture after injection", "pressure": "fracture pressure change after injection"}
_MARKERS = {"base": "*", "h_fracture": "o", "h_far": "s", "combination": "D", "tip_refinement": "p", "adapt": "8",
            "newton_tolerance": "^", "init_tolerance": "v", "discretization": "P", "linear_solver": "X", "preset": "h"}


def plot_scene(rows: list[dict[str, Any]], out_dir: Path, name: str) -> list[Path]:
    """One log-log error-vs-time plot per metric, the Pareto front marked."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out_dir.mkdir(parents=True, exist_ok=True)
    written = []
    ok = [r for r in rows if r["status"] in ("ok", "not_converged") and not r["reference"]]
    seen: set[str] = set()
    pts = []
    for r in ok:  # one point per distinct run
        if r["key"] not in seen:
            seen.add(r["key"])
            pts.append(r)
    for metric in ERRORS:
        t = np.array([r["t_total"] for r in pts], float)
        e = np.array([r[f"err_{metric}"] for r in pts], float)
        good = np.isfinite(e) & (e > 0)
        if not good.any():
            continue
        fig, ax = plt.subplots(figsize=(7.0, 4.8))
        for group in dict.fromkeys(r["group"] for r in pts):
            sel = [i for i, r in enumerate(pts) if r["group"] == group and good[i]]
            ax.scatter(t[sel], e[sel], marker=_MARKERS.get(group, "o"), s=46, label=group, zorder=3)
        front = pareto_front(np.where(good, t, np.nan), np.where(good, e, np.nan))
        order = np.flatnonzero(front)[np.argsort(t[front])]
        ax.step(t[order], e[order], where="post", color="k", lw=1.2, alpha=0.6, zorder=2, label="Pareto front")
        ax.scatter(t[order], e[order], s=150, facecolors="none", edgecolors="k", zorder=4)
        for i in order:
            ax.annotate(pts[i]["label"].replace("h_fracture=", "hf ").replace("h_far=", "hfar "), (t[i], e[i]),
                        textcoords="offset points", xytext=(5, 4), fontsize=7)
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("wall time per run (initializer + forward run) [s]")
        ax.set_ylabel(f"relative L2 error, {ERROR_LABELS[metric]}")
        ax.set_title(f"{name}: {ERROR_LABELS[metric]} vs time")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=7, loc="best")
        fig.tight_layout()
        path = out_dir / f"{name}_{metric}.png"
        fig.savefig(path, dpi=110)
        plt.close(fig)
        written.append(path)
    return written


def plot_cases(rows: list[dict[str, Any]], out_dir: Path) -> list[Path]:
    """Per verification case: error vs time for every variant (levels connected), log-log."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out_dir.mkdir(parents=True, exist_ok=True)
    written = []
    for case in dict.fromkeys(r["case"] for r in rows):
        crow = [r for r in rows if r["case"] == case and r["status"] == "ok"]
        names = sorted({k[4:] for r in crow for k in r if k.startswith("err_")})
        if not names:
            continue
        fig, axes = plt.subplots(1, len(names), figsize=(4.6 * len(names), 4.2), squeeze=False)
        for ax, name in zip(axes[0], names):
            t_all, e_all = [], []
            for variant in dict.fromkeys(r["variant"] for r in crow):
                vr = sorted((r for r in crow if r["variant"] == variant and r.get(f"err_{name}") is not None),
                            key=lambda r: r["level"])
                t = [r["t_total"] for r in vr]
                e = [r[f"err_{name}"] for r in vr]
                ax.plot(t, e, "o-", ms=4, label=variant)
                t_all += t
                e_all += e
            front = pareto_front(t_all, e_all)
            ax.scatter(np.asarray(t_all)[front], np.asarray(e_all)[front], s=110, facecolors="none",
                       edgecolors="k", zorder=4)
            ax.set_xscale("log")
            ax.set_yscale("log")
            ax.set_xlabel("wall time [s]")
            ax.set_ylabel(f"relative error {name}")
            ax.grid(True, which="both", alpha=0.3)
            ax.set_title(f"{case}: {name}")
            ax.legend(fontsize=6)
        fig.tight_layout()
        path = out_dir / f"verification_{case}.png"
        fig.savefig(path, dpi=110)
        plt.close(fig)
        written.append(path)
    return written


# ============================================================================================
# the docs page: generated sections
# ============================================================================================
def _g(x: Any, digits: int = 2) -> str:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "–"
    if isinstance(x, float):
        return f"{x:.{digits}g}" if abs(x) < 1e4 else f"{x:,.0f}"
    return str(x)


def md_scene_table(rows: list[dict[str, Any]]) -> str:
    """The Salt Cove runs as a markdown table."""
    head = ["group", "configuration", "cells", "unknowns", "init it.", "Newton/it.", "backend", "mesh", "discr.",
            "assemble", "solve", "other", "total [s]", "peak MB", *(f"e {m}" for m in ERRORS), "open/stick/slip"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in rows:
        if r["status"] not in ("ok", "not_converged"):
            lines.append(f"| {r['group']} | {r['label']} | {r['status']}: {r['error'][:80]} |" + " |" * (len(head) - 3))
            continue
        errs = ["ref" if r["reference"] else _g(r[f"err_{m}"]) for m in ERRORS]
        lines.append("| " + " | ".join([
            r["group"], r["label"] + ("" if r["status"] == "ok" else " (not converged)"), f"{r['cells']:,}",
            f"{r['unknowns']:,}", str(r["init_iterations"]), r["newton_per_iteration"], r["backend"],
            *(_g(r[f"t_{k}"], 2) for k in TIME_PARTS), _g(r["t_total"], 3), f"{r['peak_rss_mb']:.0f}",
            *errs, f"{r['open']}/{r['stick']}/{r['slip']}"]) + " |")
    return "\n".join(lines)


def md_case_table(rows: list[dict[str, Any]]) -> str:
    """Verification runs: errors and observed orders per level."""
    names = sorted({k[4:] for r in rows for k in r if k.startswith("err_")})
    head = ["case", "variant", "level", "h", "cells", "Newton", "total [s]", "peak MB",
            *(f"e {n} (order)" for n in names)]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in rows:
        if r["status"] != "ok":
            lines.append(f"| {r['case']} | {r['variant']} | {r['level']} | {r['status']}: {r['error'][:80]} |"
                         + " |" * (len(head) - 4))
            continue
        cells = []
        for n in names:
            e, o = r.get(f"err_{n}"), r.get(f"order_{n}")
            cells.append("–" if e is None else f"{e:.3g}" + (f" ({o:.2f})" if o is not None else ""))
        lines.append("| " + " | ".join([r["case"], r["variant"], str(r["level"]), _g(r["h"], 3), _g(r["cells"]),
                                        _g(r["newton_iterations"]), _g(r["t_total"], 3), _g(r["peak_rss_mb"], 3),
                                        *cells]) + " |")
    return "\n".join(lines)


def _by_label(rows: list[dict[str, Any]]) -> dict[str, dict[str, Any]]:
    return {r["label"]: r for r in rows if r["status"] in ("ok", "not_converged")}


def md_ratios(rows: list[dict[str, Any]]) -> str:
    """Plain-word ratios along the h_fracture ladder and for each one-factor change."""
    lines = []
    ladder = sorted((r for r in rows if r["group"] in ("h_fracture", "base", "reference")
                     and r["status"] in ("ok", "not_converged")), key=lambda r: -r["h_fracture"])
    base = next((r for r in rows if r["group"] == "base"), None)
    if base is not None:
        ladder = [r for r in ladder if r["h_far"] == base["h_far"] and r["newton_tolerance"] == base["newton_tolerance"]
                  and r["discretization"] == base["discretization"] and r["linear_solver"] == base["linear_solver"]]
    uniq: dict[float, dict[str, Any]] = {}
    for r in ladder:
        uniq.setdefault(r["h_fracture"], r)
    ladder = list(uniq.values())
    for a, b in zip(ladder, ladder[1:]):
        if b["reference"]:
            continue
        gains = []
        for m in ("aperture", "pressure", "u0_near", "traction_n", "traction_t"):
            ea, eb = a[f"err_{m}"], b[f"err_{m}"]
            if ea and eb and math.isfinite(ea) and math.isfinite(eb) and eb > 0:
                gains.append(f"{ea / eb:.1f}× in {ERROR_LABELS[m]} (observed order "
                             f"{math.log(ea / eb) / math.log(a['h_fracture'] / b['h_fracture']):.2f})")
        lines.append(f"- Halving h_fracture from {_fmt(a['h_fracture'])} m to {_fmt(b['h_fracture'])} m costs "
                     f"{b['t_total'] / a['t_total']:.1f}× time ({a['cells']:,} → {b['cells']:,} cells, "
                     f"{b['peak_rss_mb'] / a['peak_rss_mb']:.1f}× peak memory) and buys " + ", ".join(gains) + ".")
    solver_base = next((r for r in rows if r["group"] == "solver_base" and r["status"] in ("ok", "not_converged")),
                       base)
    for r in rows:
        if r["status"] not in ("ok", "not_converged"):
            continue
        # a tip grading against the same h_fracture; one adaptation step against uniform refinement
        against = (solver_base if r["group"] in SOLVER_GROUPS else base if r["group"] == "h_far"
                   else uniq.get(r["h_fracture"]) if r["group"] == "tip_refinement"
                   else uniq.get(r["h_fracture"] / 2) if r["group"] == "adapt" else None)
        if against is None or against["key"] == r["key"]:
            continue
        worse = [f"{ERROR_LABELS[m]} {r[f'err_{m}'] / against[f'err_{m}']:.2g}×"
                 for m in ("aperture", "pressure", "u0_near", "u0_far", "traction_n", "traction_t")
                 if against[f"err_{m}"] and math.isfinite(r[f"err_{m}"]) and math.isfinite(against[f"err_{m}"])]
        lines.append(f"- {r['label']} instead of {against['label'].replace('base (scene as given)', 'the base')}: "
                     f"{r['t_total'] / against['t_total']:.2f}× time, {r['cells'] / against['cells']:.2f}× cells, "
                     f"{r['peak_rss_mb'] / against['peak_rss_mb']:.2f}× peak memory; errors " + ", ".join(worse)
                     + " of its errors.")
    return "\n".join(lines)


def md_case_ratios(rows: list[dict[str, Any]]) -> str:
    """Per verification case (default options): what halving h costs and buys, finest pair."""
    lines = []
    for case in dict.fromkeys(r["case"] for r in rows):
        d = sorted((r for r in rows if r["case"] == case and r["variant"] == "default" and r["status"] == "ok"),
                   key=lambda r: r["level"])
        for a, b in zip(d, d[1:]):
            names = sorted(k[4:] for k in b if k.startswith("err_") and b[k] is not None and a.get(k))
            gains = ", ".join(f"{a['err_' + n] / b['err_' + n]:.1f}× in {n}" for n in names)
            lines.append(f"- {case}, level {a['level']} → {b['level']} (h {_g(a['h'], 3)} → {_g(b['h'], 3)}): "
                         f"{b['t_total'] / a['t_total']:.1f}× time, {b['cells'] / a['cells']:.1f}× cells, "
                         f"buys {gains}.")
    return "\n".join(lines)


def md_presets(rows: list[dict[str, Any]]) -> str:
    """Each preset: its settings (fractions of L and the values here), the measured time and
    errors, and time and errors relative to ``accurate``."""
    from ..presets import ABSOLUTE, PRESETS, RELATIVE

    pre = {r["label"].split()[-1]: r for r in rows if r["group"] == "preset"}
    head = ["preset", "h_fracture", "h_far", "tip ref.", "Newton tol.", "init tol.", "cells", "time [s]",
            "time / accurate",
            *(f"e {m} (/ accurate)" for m in ERRORS)]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    acc = pre.get("accurate")
    ok = acc is not None and acc["status"] in ("ok", "not_converged")
    for name in PRESETS:
        rel, ab = RELATIVE[name], ABSOLUTE[name]
        r = pre.get(name)
        setting = [name,
                   f"{rel['mesh.h_fracture']:g} L" + (f" = {_fmt(r['h_fracture'])} m" if r and r["h_fracture"] else ""),
                   f"{rel['mesh.h_far']:g} L" + (f" = {_fmt(r['h_far'])} m" if r and r["h_far"] else ""),
                   _fmt(ab["mesh.tip_refinement"]), _fmt(ab["solver.newton_tolerance"]),
                   _fmt(ab["initialization.tolerance"])]
        if r is None or r["status"] not in ("ok", "not_converged"):
            lines.append("| " + " | ".join(setting) + " | not measured |" + " |" * (len(head) - 6))
            continue
        errs = []
        for m in ERRORS:
            e, ea = r[f"err_{m}"], acc[f"err_{m}"] if ok else math.nan
            errs.append(_g(e) + (f" ({e / ea:.2g}×)" if ok and ea and math.isfinite(ea) and math.isfinite(e)
                                  and name != "accurate" else ""))
        lines.append("| " + " | ".join([*setting, f"{r['cells']:,}", _g(r["t_total"], 3),
                                        f"{r['t_total'] / acc['t_total']:.2f}" if ok else "–", *errs]) + " |")
    return "\n".join(lines)


def md_machine(m: Mapping[str, Any], totals: Mapping[str, Any]) -> str:
    return (f"Measured on: {m['cpu']}, {m['cores']} cores, {m['memory_gb']} GB, {m['platform']}; Python "
            f"{m['python']}, numpy {m['numpy']}, scipy {m['scipy']}, pypardiso "
            f"{'yes' if m['pypardiso'] else 'no'}, refstate_dfm {m['refstate_dfm']}; load average at start "
            f"{m['load_average_at_start']}. Sum of the run times: {totals['run_seconds']:.0f} s "
            f"({totals['runs']} runs).")


def update_markers(page: Path, sections: Mapping[str, str]) -> None:
    """Replace the text between ``<!-- BEGIN GENERATED: name -->`` and ``<!-- END GENERATED: name -->``."""
    text = page.read_text(encoding="utf-8")
    for name, body in sections.items():
        pat = re.compile(rf"(<!-- BEGIN GENERATED: {re.escape(name)} -->\n).*?"
                         rf"(<!-- END GENERATED: {re.escape(name)} -->)", re.S)
        if not pat.search(text):
            raise StudyError(f"{page}: no generated section {name!r} (markers <!-- BEGIN GENERATED: {name} -->)")
        text = pat.sub(lambda m: m.group(1) + body.rstrip() + "\n" + m.group(2), text)
    _atomic_write(page, lambda p: p.write_text(text, encoding="utf-8"))


# ============================================================================================
# command line
# ============================================================================================
def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add this study's command-line arguments to ``parser``."""
    parser.add_argument("scene", metavar="SCENE", nargs="?", default=None,
                        help="scene file (TOML); default with --docs: examples/scenes/salt_cove.toml")
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                        help="override a key of the base scene (repeatable)")
    parser.add_argument("--preset", metavar="NAME", default=None,
                        help="take the base configuration from a preset (fast | balanced | accurate)")
    parser.add_argument("--out", metavar="DIR", default=None,
                        help="write tables and plots here (default: accuracy_study/; with --docs: docs/...)")
    parser.add_argument("--docs", action="store_true",
                        help="write docs/data/accuracy/, docs/figures/accuracy/ and the generated sections "
                             "of docs/accuracy_cost.md (run from the repository root); includes the "
                             "verification cases")
    parser.add_argument("--cache", metavar="DIR", default=None,
                        help="run cache (default: $REFSTATE_DFM_CACHE/accuracy or ~/.cache/refstate_dfm/accuracy)")
    parser.add_argument("--fresh", action="store_true", help="ignore cached runs (re-measure everything)")
    parser.add_argument("--levels", type=float, nargs="+", default=list(LADDER), metavar="F",
                        help="h_fracture ladder as factors of the base value (the smallest is the reference; "
                             f"default {' '.join(map(_fmt, LADDER))})")
    parser.add_argument("--h-far", type=float, nargs="+", default=None, metavar="H",
                        help="far-field sizes to sweep (m; default 5/3 and 10/3 of the base h_far)")
    parser.add_argument("--groups", nargs="+", default=list(GROUPS), choices=GROUPS, metavar="GROUP",
                        help=f"sweeps to run (default: all of {', '.join(GROUPS)})")
    parser.add_argument("--cases", nargs="*", default=None, metavar="CASE",
                        help="verification cases to add (no names: all; default: all with --docs, none otherwise)")
    parser.add_argument("--no-scene", action="store_true", help="only the verification cases")
    parser.add_argument("--timeout", type=float, default=None, metavar="S", help="per-run time limit (s)")
    parser.add_argument("--list", action="store_true", help="print the configurations and whether cached; run nothing")
    parser.add_argument("--cached-only", action="store_true",
                        help="run nothing: write the tables and plots from the cached runs (missing ones marked)")
    parser.add_argument("--case-max-level", type=int, default=None, metavar="N",
                        help="verification cases: skip levels finer than N")


def _load_base(args: argparse.Namespace) -> tuple[Any, str]:
    from ..scene import load_scene, parse_overrides

    path = args.scene
    if path is None:
        if not args.docs:
            raise FileNotFoundError("no SCENE given (give a scene file, or --docs for Salt Cove)")
        path = "examples/scenes/salt_cove.toml"
    over = {"mesh.preset": args.preset} if args.preset else {}
    over.update(parse_overrides(args.set))
    return load_scene(path, overrides=over), Path(path).stem


def main(args: argparse.Namespace) -> int:
    """Run the study from parsed arguments; return the exit code."""
    t_start = time.perf_counter()
    cache = Path(args.cache) if args.cache else default_cache()
    if args.docs:
        data_dir, fig_dir = Path("docs/data/accuracy"), Path("docs/figures/accuracy")
        page = Path("docs/accuracy_cost.md")
        if not page.is_file():
            raise FileNotFoundError(f"--docs: {page} not found (run from the repository root)")
        if args.out:
            data_dir = fig_dir = Path(args.out)
    else:
        data_dir = fig_dir = Path(args.out or "accuracy_study")
        page = None
    cases = args.cases
    if cases is None and args.docs:
        cases = []
    plans: list[StudyPlan] = []
    if not args.no_scene:
        scene, name = _load_base(args)
        plans.append(scene_plan(scene, name, ladder=args.levels, h_far=args.h_far, groups=args.groups))
    if cases is not None:
        try:
            plans.append(case_plan(cases or None, max_level=args.case_max_level))
        except ImportError as e:
            raise FileNotFoundError(f"verification cases unavailable: {e}") from None
    if args.list:
        for plan in plans:
            for cfg in plan.configs:
                key = run_key(_job(plan, cfg))
                state = "cached" if (cache / f"{key}.json").is_file() else "to run"
                lvl = f" level {cfg.level}" if cfg.level is not None else ""
                print(f"{plan.name:12s} {cfg.group:18s} {cfg.label}{lvl}  [{key}] {state}")
        return 0
    machine = machine_description()
    sections: dict[str, str] = {}
    written: list[Path] = []
    runs = new = 0
    run_seconds = 0.0
    for plan in plans:
        records = run_study(plan, cache, fresh=args.fresh, timeout=args.timeout, cached_only=args.cached_only)
        distinct = {r.key: r for r in records}
        runs += len(distinct)
        new += sum(r.new for r in distinct.values())
        run_seconds += sum(float(r.result.get("seconds", {}).get("total", 0.0)) for r in distinct.values())
        totals = {"runs": len(distinct), "run_seconds": sum(float(r.result.get("seconds", {}).get("total", 0.0))
                                                           for r in distinct.values())}
        hashes = sorted({str(r.result.get("source_hash", "")) for r in distinct.values()} - {""})
        if len(hashes) > 1:
            print(f"accuracy study: warning: the {plan.name} runs come from {len(hashes)} versions of the "
                  f"sources ({', '.join(hashes)}); rerun with --fresh for one version", file=sys.stderr)
        meta = {"machine": machine, "study": plan.name, "totals": totals, "forward": plan.forward,
                "source_hashes": hashes,
                "errors": "relative L2 against the reference run (scene) or the closed-form solution (cases)"}
        if plan.name == "verification":
            rows = _case_rows(records)
            written += write_table(rows, data_dir / "verification", meta)
            written += plot_cases(rows, fig_dir)
            sections["verification_table"] = md_case_table(rows) + "\n\n" + md_case_ratios(rows)
        else:
            rows = _scene_rows(plan, records, cache)
            meta["base_scene"] = plan.base_scene.to_dict()
            written += write_table(rows, data_dir / plan.name, meta)
            written += plot_scene(rows, fig_dir, plan.name)
            sections.update({"machine": md_machine(machine, totals), "scene_table": md_scene_table(rows),
                             "ratios": md_ratios(rows), "presets": md_presets(rows)})
    if page is not None:
        update_markers(page, sections)
        written.append(page)
    elapsed = time.perf_counter() - t_start
    print(f"accuracy study: {runs} runs ({new} new, {runs - new} cached; run time {run_seconds:.0f} s) "
          f"in {elapsed:.0f} s; wrote {len(written)} files to {data_dir}"
          + (f", {fig_dir}" if fig_dir != data_dir else ""))
    return 0


if __name__ == "__main__":
    if len(sys.argv) == 3 and sys.argv[1] == "worker":
        raise SystemExit(worker(sys.argv[2]))
    # the command line, in a process of its own: nothing in the package imports refstate_dfm.cli
    raise SystemExit(subprocess.call([sys.executable, "-m", "refstate_dfm", "study", "accuracy", *sys.argv[1:]]))
