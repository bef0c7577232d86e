"""JSON run summaries (``summary.json``, DESIGN §7)."""
from __future__ import annotations

import json
import math
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["to_jsonable", "dumps_summary", "write_summary"]


def to_jsonable(obj: Any) -> Any:
    """Convert numpy scalars/arrays, paths, tuples and sets into plain JSON data.

    Non-finite floats become ``None`` (JSON has no NaN or infinity).
    """
    if isinstance(obj, Mapping):
        return {str(k): to_jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple, set, frozenset)):
        items = sorted(obj, key=str) if isinstance(obj, (set, frozenset)) else obj
        return [to_jsonable(v) for v in items]
    if isinstance(obj, np.ndarray):
        return to_jsonable(obj.tolist())
    if isinstance(obj, (bool, np.bool_)):
        return bool(obj)
    if isinstance(obj, (int, np.integer)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        x = float(obj)
        return x if math.isfinite(x) else None
    if isinstance(obj, os.PathLike):
        return os.fspath(obj)
    if obj is None or isinstance(obj, str):
        return obj
    if hasattr(obj, "to_dict"):
        return to_jsonable(obj.to_dict())
    raise TypeError(f"cannot write {type(obj).__name__} to JSON: {obj!r}")


def dumps_summary(summary: Mapping[str, Any]) -> str:
    """The summary as indented JSON text with sorted keys."""
    return json.dumps(to_jsonable(summary), indent=2, sort_keys=True, allow_nan=False)


def write_summary(summary: Mapping[str, Any], path: str | os.PathLike[str]) -> Path:
    """Write ``summary`` as JSON (sorted keys, numpy types converted); return the path."""
    path = Path(path)
    path.write_text(dumps_summary(summary) + "\n", encoding="utf-8")
    return path


def _stats(v: np.ndarray) -> dict[str, float | None]:
    v = np.asarray(v, dtype=float)
    if v.size == 0:
        return {"min": None, "median": None, "max": None}
    return {"min": float(v.min()), "median": float(np.median(v)), "max": float(v.max())}


def _timings(timings: Mapping[str, float], init: Any) -> dict[str, float]:
    """The caller's timings, with the initializer's own seconds and its factorizations' (issue 19)."""
    out = dict(timings)
    lin = getattr(init, "linear", None)
    if getattr(init, "seconds", 0.0):
        out.setdefault("initialize", float(init.seconds))
    if lin is not None and lin.factorizations:
        out.setdefault("factorize", float(lin.seconds_analysis + lin.seconds_factorization))
    return out


def _linear_solver(model: Any, init: Any) -> dict[str, Any]:
    """Counts of the initializer's linear algebra and its cost in LU-equivalents
    (``InitResult.cost``: analyses, numeric factorizations, reused ones, solves, seconds)."""
    solver = getattr(model, "solver", None)
    out: dict[str, Any] = {"backend": getattr(solver, "backend", None)}
    cost = getattr(init, "cost", None)
    if callable(cost):
        out.update(cost())
    auto = getattr(solver, "auto", None)  # solver.linear_solver "auto": what it chose and why
    if auto is not None:
        out["auto"] = auto.to_dict()
    krylov = getattr(solver, "krylov", None)  # the iterative solver: GMRES iterations per Newton step
    if krylov is not None:
        out["krylov"] = krylov.to_dict()
    return out


def model_summary(model: Any, init: Any, *, timings: Mapping[str, float], run: Any = None,
                  indicators: Mapping[str, np.ndarray] | None = None,
                  adapt: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """The summary.json content of an initialization (and optional forward run), DESIGN §7.

    ``indicators``: the per-cell error indicators of X0 (:func:`refstate_dfm.indicators.error_indicators`),
    summarized as the ``error_indicators`` block (per quantity: estimate = root sum of squares,
    max, argmax, cells), and, with a forward ``run``, those of its final state in
    ``run.error_indicators``; ``adapt``: the ``adapt`` block (:meth:`refstate_dfm.indicators.AdaptResult.summary`).
    """
    from .. import __version__

    f = model.fields(init.reference)
    counts = {"open": 0, "stick": 0, "slip": 0}
    if "contact_state" in f:
        cs = f["contact_state"]
        counts = {k: int(np.count_nonzero(cs == i)) for i, k in enumerate(("open", "stick", "slip"))}
    last = init.history[-1] if init.history else None
    if last is not None and model.contact:  # the state of the last pseudo time step
        counts = {"open": last.open, "stick": last.stick, "slip": last.slip}
    out: dict[str, Any] = {
        "version": __version__,
        "scene": model.scene.to_dict(),
        "mesh": model.mdg.summary() if model.mesh_report is None else model.mesh_report.summary(),
        "dofs": model.dofs(),
        "effects": list(model.effects),
        "converged": bool(init.converged),
        "stop_reason": init.stop_reason,
        "method": init.method,
        "schedule": {k: list(v) for k, v in init.schedule.items()},
        "iterations": [{"iteration": h.iteration, "increment_norm": h.increment_norm,
                        "newton_iterations": h.newton_iterations,
                        "open": h.open, "stick": h.stick, "slip": h.slip, "changed": h.changed,
                        "seconds": h.seconds, "increment_norms": h.increment_norms,
                        "parameters": h.parameters} for h in init.history],
        "timings": _timings(timings, init),
        "linear_solver": _linear_solver(model, init),
        "fracture": {"aperture_mech": _stats(f.get("aperture_mech", [])),
                     "aperture_hydr": _stats(f.get("aperture_hydr", [])), **counts},
        "matrix": {"displacement_max": float(np.abs(f["displacement"]).max()) if "displacement" in f else None,
                   "pressure_min": float(f["pressure"].min()) if "pressure" in f else None,
                   "pressure_max": float(f["pressure"].max()) if "pressure" in f else None},
        "files": [],
    }
    coarse = getattr(init, "coarse_start", None)
    if coarse is not None:  # the nested start of the first step (initialization.coarse_predictor)
        out["coarse_start"] = coarse.to_dict()
    if indicators is not None:
        from ..indicators import indicator_summary

        out["error_indicators"] = indicator_summary(indicators)
    if adapt is not None:
        out["adapt"] = dict(adapt)
    if "temperature" in f:  # the thermal effect
        out["temperature"] = {"matrix": _stats(f["temperature"]),
                              "fracture": _stats(f.get("fracture_temperature", []))}
    if run is not None:
        fr = model.fields(run.reference, run.final.dx)
        out["run"] = {"steps": len(run.states), "end_time": run.final.time,
                      "newton_iterations": [s.newton_iterations for s in run.states],
                      "cuts": [s.cuts for s in run.states], "injection": run.injection,
                      "fracture_pressure_max_change": float(np.max(fr["fracture_pressure"] - f["fracture_pressure"]))
                      if "fracture_pressure" in fr else None,
                      "aperture_hydr": _stats(fr.get("aperture_hydr", []))}
        if indicators is not None:  # the indicators of the final state (X0 is at rest: its flow ones are round-off)
            from ..indicators import error_indicators, indicator_summary

            out["run"]["error_indicators"] = indicator_summary(error_indicators(model, run.reference, run.final.dx))
        if "temperature" in fr:
            out["run"]["temperature"] = {"matrix": _stats(fr["temperature"]),
                                         "fracture": _stats(fr.get("fracture_temperature", [])),
                                         "matrix_min_change": float(np.min(fr["temperature"] - f["temperature"]))}
    return out
