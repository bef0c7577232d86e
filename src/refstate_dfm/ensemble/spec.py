"""The ``[ensemble]`` scene table: what an ensemble samples and computes, as frozen dataclasses.

Syntax (every key optional; ``refstate-dfm ensemble SCENE``, :func:`refstate_dfm.ensemble`)::

    [ensemble]
    samples = 64                      # number of samples (with [ensemble.sensitivity]: base samples N)
    seed = 7                          # all sampling is done up front from it
    sampler = "latin_hypercube"       # "random" | "latin_hypercube" | "sobol" (scipy.stats.qmc)
    compute = "init"                  # "init": the initializer; "run": initializer + [simulation]
    near_distance = 10.0              # m: "near the fractures" (default 1 % of the domain's larger side)
    far_distance = 100.0              # m: "far from the fractures" (default 10 %)

    [ensemble.parameters]             # numeric scene keys (dotted) -> distribution
    "fracture.friction" = { distribution = "uniform", low = 0.5, high = 0.7 }
    "loads.horizontal_stress_ratio" = { distribution = "normal", mean = 0.27, std = 0.03 }
    "fracture.residual_aperture" = { distribution = "lognormal", mean = -9.2, sigma = 0.3 }  # of ln x
    "fracture.dilation_angle" = { distribution = "choice", values = [0.0, 0.1], weights = [1, 3] }
    "fracture.groups[0].friction" = { distribution = "uniform", low = 0.3, high = 0.5 }

    [ensemble.paths]                  # load paths: alternative [initialization.schedule] tables,
    direct = {}                       # one per sample, sampled as a choice of equal weight
    healed_00 = { "fracture.friction" = [0.0, 0.0, 0.0, 0.6] }
    healed_05 = { "fracture.friction" = [0.5, 0.5, 0.5, 0.6] }

    [ensemble.sensitivity]            # Sobol' indices (ensemble/sensitivity.py): Saltelli design
    outputs = ["u0_near_mean", "slip_cells"]

Rules (validated here, errors name the key like every scene table):

* a parameter key is a numeric scene key (the keys ``[initialization.schedule]`` accepts, e.g.
  ``rock.shear_modulus``, ``mesh.h_fracture``), an integer scene key sampled by a ``choice`` of
  integers (``initialization.max_iterations``, ``initialization.max_step_cuts``,
  ``solver.max_newton_iterations``, ``solver.freeze_after``; the value is passed as an int), or
  ``fracture.groups[i].<key>`` for an existing
  ``[[fracture.groups]]`` entry ``i`` (0-based) and a per-fracture key (``friction``,
  ``dilation_angle``, ``reference_aperture``, ...; the group's value is set, or added);
* ``uniform`` needs ``low < high``, ``normal`` ``std > 0``, ``lognormal`` ``sigma > 0`` (``mean``
  and ``sigma`` of ln x, as ``numpy.random.Generator.lognormal``), ``choice`` at least two
  ``values`` and optional positive ``weights``; the bounds of a ``uniform`` and the values of a
  ``choice`` must be valid values of the key. Values drawn from ``normal`` / ``lognormal`` tails
  are validated per sample: an invalid one is a failed sample (its reason names the key);
* a load path's keys are the initializer's schedulable keys; a path replaces the scene's
  ``[initialization.schedule]``. A scheduled key that is also sampled ends at the sampled value:
  the schedule's last entry (the value that holds after it) is replaced by the sample's;
* a per-group parameter cannot be combined with a schedule of the same key (a schedule sets one
  value for all fracture cells);
* ``compute = "run"`` needs a ``[simulation]`` table.

The unit-hypercube design has one column per parameter (in the table's order) and, with paths,
a last column for the path. :mod:`refstate_dfm.ensemble.sampling` draws it and maps it to
values; the scene layer calls :func:`parse_ensemble` lazily (nothing here imports dask or xarray).
"""
from __future__ import annotations

import dataclasses
import re
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..scene import (
    FRACTURE_GROUP_KEYS,
    TABLES,
    Fracture,
    SceneError,
    _check_keys,
    _choice,
    _describe,
    _fail,
    _flatten,
    _integer,
    _number,
    _suggest,
)

__all__ = [
    "SAMPLERS",
    "COMPUTE",
    "DISTRIBUTIONS",
    "SCALAR_OUTPUTS",
    "RUN_SCALAR_OUTPUTS",
    "Distribution",
    "Parameter",
    "LoadPath",
    "Sensitivity",
    "EnsembleSpec",
    "parse_ensemble",
    "GROUP_KEY",
]

SAMPLERS = ("random", "latin_hypercube", "sobol")
COMPUTE = ("init", "run")
#: distribution -> (required keys, optional keys)
DISTRIBUTIONS: dict[str, tuple[tuple[str, ...], tuple[str, ...]]] = {
    "uniform": (("low", "high"), ()),
    "normal": (("mean", "std"), ()),
    "lognormal": (("mean", "sigma"), ()),
    "choice": (("values",), ("weights",)),
}
#: ``fracture.groups[i].key``
GROUP_KEY = re.compile(r"fracture\.groups\[(\d+)\]\.(\w+)")
#: tables whose keys change the mesh: a sample that varies one is meshed on its own
MESH_TABLES = ("domain", "fractures", "mesh")

#: scalar outputs per sample (dataset variables on the ``sample`` dimension; inputs of histograms
#: and of the sensitivity analysis)
SCALAR_OUTPUTS: dict[str, str] = {
    "iterations": "initializer iterations",
    "newton_iterations": "Newton iterations summed over the initializer",
    "u0_max": "max |u0| over the matrix cells (m)",
    "u0_near_mean": "mean |u0| over the matrix cells within near_distance of a fracture (m)",
    "u0_far_mean": "mean |u0| over the matrix cells beyond far_distance from every fracture (m)",
    "open_cells": "fracture cells open at X0",
    "stick_cells": "fracture cells closed and inside the Coulomb cone at X0",
    "slip_cells": "fracture cells closed and on the Coulomb cone at X0 (|t_t| >= mu |t_n|)",
    "slip_tendency_max": "max |t_t| / (-t_n) over the closed fracture cells",
    "aperture_mech_mean": "mean mechanical aperture at X0 (m)",
    "aperture_hydr_mean": "mean hydraulic aperture at X0 (m)",
    "fracture_pressure_mean": "mean fracture pressure at X0 (Pa)",
    "seconds": "wall time of the sample (s)",
}
RUN_SCALAR_OUTPUTS: dict[str, str] = {
    "run_steps": "time steps of the forward run",
    "run_newton_iterations": "Newton iterations summed over the forward run",
    "run_fracture_pressure_mean": "mean fracture pressure at the end of the forward run (Pa)",
    "run_fracture_pressure_max": "max fracture pressure at the end of the forward run (Pa)",
    "run_injection_pressure": "fracture pressure in the injection cell at the end of the run (Pa)",
    "run_aperture_hydr_mean": "mean hydraulic aperture at the end of the forward run (m)",
}


@dataclass(frozen=True)
class Distribution:
    """A sampling distribution; :meth:`ppf` maps uniform numbers in [0, 1) to values.

    ``uniform`` (``low``, ``high``), ``normal`` (``mean``, ``std``), ``lognormal`` (``mean``,
    ``sigma`` of ln x: the median is exp(mean)) and ``choice`` (``values``, optional ``weights``:
    level k is taken where c_{k-1} <= u < c_k, c the cumulative normalized weights)."""

    distribution: str
    low: float | None = None
    high: float | None = None
    mean: float | None = None
    std: float | None = None
    sigma: float | None = None
    values: tuple[float, ...] | None = None
    weights: tuple[float, ...] | None = None

    def cumulative(self) -> np.ndarray:
        """Cumulative normalized weights of a choice (the last one exactly 1)."""
        n = len(self.values or ())
        w = np.ones(n) if self.weights is None else np.asarray(self.weights, dtype=float)
        c = np.cumsum(w) / w.sum()
        c[-1] = 1.0
        return c

    def level(self, u: np.ndarray) -> np.ndarray:
        """The level index of a choice for uniform numbers ``u``."""
        k = np.searchsorted(self.cumulative(), np.asarray(u, dtype=float), side="right")
        return np.minimum(k, len(self.values or ()) - 1)

    def ppf(self, u: np.ndarray) -> np.ndarray:
        """Values for uniform numbers ``u`` in [0, 1) (the inverse CDF)."""
        from scipy.special import ndtri

        u = np.asarray(u, dtype=float)
        kind = self.distribution
        if kind == "uniform":
            return self.low + u * (self.high - self.low)  # type: ignore[operator]
        if kind == "choice":
            return np.asarray(self.values, dtype=float)[self.level(u)]
        z = ndtri(np.clip(u, 1e-12, 1.0 - 1e-12))  # u = 0 (a first Sobol' point) is finite
        if kind == "normal":
            return self.mean + self.std * z  # type: ignore[operator]
        return np.exp(self.mean + self.sigma * z)  # type: ignore[operator]

    def to_dict(self) -> dict[str, Any]:
        required, optional = DISTRIBUTIONS[self.distribution]
        out: dict[str, Any] = {"distribution": self.distribution}
        for k in (*required, *optional):
            v = getattr(self, k)
            if v is not None:
                out[k] = list(v) if isinstance(v, tuple) else v
        return out


@dataclass(frozen=True)
class Parameter:
    """A sampled scene key and its distribution (``integer``: an integer key, sampled by a
    ``choice`` of integers)."""

    key: str
    distribution: Distribution
    integer: bool = False

    @property
    def group(self) -> tuple[int, str] | None:
        """(group index, per-fracture key) of a ``fracture.groups[i].key`` parameter, else None."""
        m = GROUP_KEY.fullmatch(self.key)
        return (int(m.group(1)), m.group(2)) if m else None

    @property
    def table(self) -> str:
        return self.key.split(".", 1)[0]


@dataclass(frozen=True)
class LoadPath:
    """A named alternative ``[initialization.schedule]`` (``{}``: no schedule)."""

    name: str
    schedule: dict[str, tuple[float, ...]] = field(default_factory=dict, hash=False)


@dataclass(frozen=True)
class Sensitivity:
    """``[ensemble.sensitivity]``: the Saltelli design replaces the sampler and the Sobol' indices
    of ``outputs`` are computed after the runs (``ensemble/sensitivity.py``)."""

    outputs: tuple[str, ...] = ("u0_near_mean", "slip_cells")
    second_order: bool = False
    confidence: float = 0.95
    num_resamples: int = 100


@dataclass(frozen=True)
class EnsembleSpec:
    """The validated ``[ensemble]`` table (module docstring)."""

    samples: int = 16
    seed: int = 0
    sampler: str = "latin_hypercube"
    compute: str = "init"
    near_distance: float | None = None
    far_distance: float | None = None
    parameters: tuple[Parameter, ...] = ()
    paths: tuple[LoadPath, ...] = ()
    sensitivity: Sensitivity | None = None

    @property
    def keys(self) -> tuple[str, ...]:
        """The sampled parameter keys, in the table's order."""
        return tuple(p.key for p in self.parameters)

    @property
    def dimensions(self) -> int:
        """Columns of the unit-hypercube design: one per parameter, one for the path."""
        return len(self.parameters) + (1 if self.paths else 0)

    @property
    def geometry_varies(self) -> bool:
        """True when a parameter changes the mesh (a key of [domain], [fractures] or [mesh]):
        the samples then have different grids and the dataset keeps only scalar outputs."""
        return any(p.table in MESH_TABLES for p in self.parameters)

    def path(self, name: str) -> LoadPath:
        for p in self.paths:
            if p.name == name:
                return p
        raise KeyError(name)

    def with_samples(self, samples: int) -> EnsembleSpec:
        """The same spec with another sample count (``--samples``)."""
        if isinstance(samples, bool) or not isinstance(samples, (int, np.integer)) or samples < 1:
            raise SceneError(f"ensemble.samples: expected an integer >= 1, got {samples!r}", key="ensemble.samples")
        return dataclasses.replace(self, samples=int(samples))

    def distances(self, box: tuple[float, float, float, float]) -> tuple[float, float]:
        """(near, far) distances (m): the table's, else 1 % and 10 % of the box's larger side."""
        size = max(box[2] - box[0], box[3] - box[1])
        near = self.near_distance if self.near_distance is not None else 0.01 * size
        far = self.far_distance if self.far_distance is not None else 0.1 * size
        return float(near), float(far)

    def to_dict(self) -> dict[str, Any]:
        """The table as TOML-serialisable data (``parse_ensemble`` reads it back)."""
        out: dict[str, Any] = {"samples": self.samples, "seed": self.seed, "sampler": self.sampler,
                               "compute": self.compute}
        if self.near_distance is not None:
            out["near_distance"] = self.near_distance
        if self.far_distance is not None:
            out["far_distance"] = self.far_distance
        if self.parameters:
            out["parameters"] = {p.key: p.distribution.to_dict() for p in self.parameters}
        if self.paths:
            out["paths"] = {p.name: {k: list(v) for k, v in p.schedule.items()} for p in self.paths}
        if self.sensitivity is not None:
            s = self.sensitivity
            out["sensitivity"] = {"outputs": list(s.outputs), "second_order": s.second_order,
                                  "confidence": s.confidence, "num_resamples": s.num_resamples}
        return out


# --------------------------------------------------------------------------------------------
# parsing
# --------------------------------------------------------------------------------------------
def _flatten_parameters(raw: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    """``{"fracture": {"friction": {distribution...}}}`` (unquoted TOML keys) -> dotted keys;
    a table with a ``distribution`` key (or anything that is not a table) is a leaf."""
    out: dict[str, Any] = {}
    for k, v in raw.items():
        key = f"{prefix}{k}"
        if isinstance(v, Mapping) and "distribution" not in v and v and all(isinstance(x, Mapping) for x in v.values()):
            out.update(_flatten_parameters(v, key + "."))
        else:
            out[key] = v
    return out


def _group_parsers() -> dict[str, Callable[[Any, str], Any]]:
    return {f.name: f.metadata["parse"] for f in dataclasses.fields(Fracture) if f.name in FRACTURE_GROUP_KEYS}


def _key_parser(key: str, keys: Mapping[str, Callable] | None, fracture_groups: int,
                where: str) -> Callable[[Any, str], Any] | None:
    """The value parser of a parameter key (None: any number, for ``keys=None``); raises naming
    the key when it is not a numeric scene key or a valid group key."""
    m = GROUP_KEY.fullmatch(key)
    if m:
        i, name = int(m.group(1)), m.group(2)
        if name not in FRACTURE_GROUP_KEYS:
            raise _fail(where, f"{name!r} is not a per-fracture key; expected one of "
                               f"{', '.join(FRACTURE_GROUP_KEYS)}{_suggest(name, FRACTURE_GROUP_KEYS)}")
        if i >= fracture_groups:
            have = f"0..{fracture_groups - 1}" if fracture_groups else "none"
            raise _fail(where, f"fracture.groups[{i}] does not exist (the scene's [[fracture.groups]]: {have})")
        return _group_parsers()[name]
    if keys is None:
        return None
    if key not in keys:
        raise _fail(where, f"{key!r} is not a numeric scene key{_suggest(key, keys)}")
    return keys[key]


def _integer_keys() -> dict[str, Callable[[Any, str], Any]]:
    """The integer scene keys (``initialization.max_iterations``, ...) and their parsers: the
    fields whose parser returns an ``int`` (not a float) for an integer."""
    out = {}
    for name, cls in TABLES.items():
        for f in dataclasses.fields(cls):
            parse = f.metadata.get("parse")
            if parse is None:
                continue
            try:
                v = parse(10**6, f"{name}.{f.name}")
            except (SceneError, TypeError, ValueError):
                continue
            if isinstance(v, int) and not isinstance(v, bool):
                out[f"{name}.{f.name}"] = parse
    return out


def _numbers(value: Any, where: str, *, min_len: int = 1) -> tuple[float, ...]:
    if not isinstance(value, (list, tuple)) or len(value) < min_len:
        raise _fail(where, f"expected a list of at least {min_len} numbers, got {_describe(value)}")
    return tuple(_number()(v, f"{where}[{i}]") for i, v in enumerate(value))


def _parse_distribution(raw: Any, where: str, check: Callable[[Any, str], Any] | None,
                        integer: bool = False) -> Distribution:
    if not isinstance(raw, Mapping):
        raise _fail(where, f"expected a table {{ distribution = ..., ... }} ({', '.join(DISTRIBUTIONS)}), "
                           f"got {_describe(raw)}")
    if "distribution" not in raw:
        raise _fail(f"{where}.distribution", f"missing: one of {', '.join(DISTRIBUTIONS)}")
    kind = _choice(*DISTRIBUTIONS)(raw["distribution"], f"{where}.distribution")
    required, optional = DISTRIBUTIONS[kind]
    _check_keys(raw, ["distribution", *required, *optional], where)
    for k in required:
        if k not in raw:
            raise _fail(f"{where}.{k}", f"missing: a {kind} distribution needs {', '.join(required)}")
    num = _number()
    if integer and kind != "choice":
        raise _fail(f"{where}.distribution", f"an integer key is sampled by a choice of integers "
                                             f"(distribution = \"choice\", values = [...]), not {kind!r}")
    if kind == "choice":
        values = _numbers(raw["values"], f"{where}.values", min_len=2)
        if integer:  # the raw values, so that 3.0 or 2.5 is named as not an integer
            values = tuple(check(v, f"{where}.values[{i}]") for i, v in enumerate(raw["values"]))  # type: ignore[misc]
        weights = None
        if "weights" in raw:
            weights = _numbers(raw["weights"], f"{where}.weights")
            if len(weights) != len(values):
                raise _fail(f"{where}.weights", f"expected {len(values)} weights (one per value), got {len(weights)}")
            if any(not w > 0 for w in weights):
                raise _fail(f"{where}.weights", f"weights must be > 0, got {list(weights)}")
        if check is not None:
            for i, v in enumerate(values):
                check(v, f"{where}.values[{i}]")
        return Distribution(kind, values=values, weights=weights)
    a, b = (num(raw[k], f"{where}.{k}") for k in required)
    if kind == "uniform":
        if not a < b:
            raise _fail(f"{where}.high", f"high ({b:g}) must be > low ({a:g})")
        if check is not None:
            check(a, f"{where}.low")
            check(b, f"{where}.high")
        return Distribution(kind, low=a, high=b)
    if not b > 0:
        raise _fail(f"{where}.{required[1]}", f"must be > 0, got {b:g}")
    if kind == "normal":
        return Distribution(kind, mean=a, std=b)
    return Distribution(kind, mean=a, sigma=b)


def _parse_paths(raw: Any, schedulable: Mapping[str, Callable] | None) -> tuple[LoadPath, ...]:
    if not isinstance(raw, Mapping):
        raise _fail("ensemble.paths", f"expected a table of named schedules, got {_describe(raw)}")
    paths = []
    for name, sched in raw.items():
        where = f"ensemble.paths.{name}"
        if not isinstance(sched, Mapping):
            raise _fail(where, f"expected a schedule table {{ \"fracture.friction\" = [..] }} (or {{}}), "
                               f"got {_describe(sched)}")
        schedule: dict[str, tuple[float, ...]] = {}
        for key, seq in _flatten(sched).items():
            kw = f"{where}.{key}"
            if schedulable is not None and key not in schedulable:
                raise _fail(kw, f"{key!r} cannot be scheduled; schedulable keys: "
                                f"{', '.join(sorted(schedulable))}{_suggest(key, schedulable)}")
            if not isinstance(seq, (list, tuple)) or not seq:
                raise _fail(kw, f"expected a non-empty list of numbers, got {_describe(seq)}")
            parse = schedulable[key] if schedulable is not None else _number()
            schedule[key] = tuple(parse(v, f"{kw}[{i}]") for i, v in enumerate(seq))
        paths.append(LoadPath(str(name), schedule))
    if not paths:
        raise _fail("ensemble.paths", "expected at least one named schedule (e.g. direct = {})")
    return tuple(paths)


def _parse_sensitivity(raw: Any, compute: str) -> Sensitivity:
    where = "ensemble.sensitivity"
    if not isinstance(raw, Mapping):
        raise _fail(where, f"expected a table, got {_describe(raw)}")
    _check_keys(raw, ["outputs", "second_order", "confidence", "num_resamples"], where)
    values: dict[str, Any] = {}
    known = {**SCALAR_OUTPUTS, **(RUN_SCALAR_OUTPUTS if compute == "run" else {})}
    if "outputs" in raw:
        outs = raw["outputs"]
        if not isinstance(outs, (list, tuple)) or not outs or not all(isinstance(o, str) for o in outs):
            raise _fail(f"{where}.outputs", f"expected a non-empty list of output names, got {_describe(outs)}")
        for i, o in enumerate(outs):
            if o not in known:
                extra = " (run outputs need compute = \"run\")" if o in RUN_SCALAR_OUTPUTS else ""
                raise _fail(f"{where}.outputs[{i}]", f"unknown output {o!r}{extra}; known: "
                                                     f"{', '.join(known)}{_suggest(o, known)}")
        values["outputs"] = tuple(outs)
    if "second_order" in raw:
        v = raw["second_order"]
        if not isinstance(v, bool):
            raise _fail(f"{where}.second_order", f"expected true or false, got {_describe(v)}")
        values["second_order"] = v
    if "confidence" in raw:
        values["confidence"] = _number(gt=0, lt=1)(raw["confidence"], f"{where}.confidence")
    if "num_resamples" in raw:
        values["num_resamples"] = _integer(ge=1)(raw["num_resamples"], f"{where}.num_resamples")
    return Sensitivity(**values)


def parse_ensemble(raw: Any, *, keys: Mapping[str, Callable] | None = None, fracture_groups: int = 0,
                   schedulable: Mapping[str, Callable] | None = None,
                   schedule: Mapping[str, Any] | None = None, has_simulation: bool = True) -> EnsembleSpec:
    """Validate the ``[ensemble]`` table ``raw`` (the scene layer passes its context).

    ``keys``: the numeric scene keys and their value parsers (None: any key, for ensembles of a
    function instead of a scene); ``fracture_groups``: the number of ``[[fracture.groups]]``;
    ``schedulable``: the initializer's schedulable keys (None: any); ``schedule``: the scene's
    ``[initialization.schedule]``; ``has_simulation``: whether the scene has ``[simulation]``.
    Raises :class:`~refstate_dfm.scene.SceneError` naming the key.
    """
    if not isinstance(raw, Mapping):
        raise _fail("ensemble", f"expected a table [ensemble], got {_describe(raw)}")
    top = ["samples", "seed", "sampler", "compute", "near_distance", "far_distance",
           "parameters", "paths", "sensitivity"]
    _check_keys(raw, top, "ensemble")
    values: dict[str, Any] = {}
    if "samples" in raw:
        values["samples"] = _integer(ge=1)(raw["samples"], "ensemble.samples")
    if "seed" in raw:
        values["seed"] = _integer(ge=0)(raw["seed"], "ensemble.seed")
    if "sampler" in raw:
        values["sampler"] = _choice(*SAMPLERS)(raw["sampler"], "ensemble.sampler")
    if "compute" in raw:
        values["compute"] = _choice(*COMPUTE)(raw["compute"], "ensemble.compute")
        if values["compute"] == "run" and not has_simulation:
            raise _fail("ensemble.compute", 'compute = "run" needs a [simulation] table (the forward run)')
    for k in ("near_distance", "far_distance"):
        if k in raw:
            values[k] = _number(gt=0)(raw[k], f"ensemble.{k}")
    if "near_distance" in values and "far_distance" in values and values["near_distance"] > values["far_distance"]:
        raise _fail("ensemble.far_distance", f"far_distance ({values['far_distance']:g}) must be >= "
                                             f"near_distance ({values['near_distance']:g})")
    params_raw = raw.get("parameters", {})
    if not isinstance(params_raw, Mapping):
        raise _fail("ensemble.parameters", f"expected a table of key = {{ distribution = ... }}, "
                                           f"got {_describe(params_raw)}")
    parameters = []
    for key, dist in _flatten_parameters(params_raw).items():
        where = f"ensemble.parameters.{key}"
        ints = _integer_keys() if keys is not None and key not in keys and "." in key else {}
        integer = key in ints
        check = ints[key] if integer else _key_parser(key, keys, fracture_groups, where)
        parameters.append(Parameter(key, _parse_distribution(dist, where, check, integer), integer))
    paths = _parse_paths(raw["paths"], schedulable) if "paths" in raw else ()
    scheduled = set().union(*(p.schedule for p in paths)) if paths else set(schedule or {})
    for p in parameters:
        if p.group is not None and f"fracture.{p.group[1]}" in scheduled:
            source = "a load path ([ensemble.paths])" if paths else "[initialization.schedule]"
            raise _fail(f"ensemble.parameters.{p.key}",
                        f"{source} schedules fracture.{p.group[1]}, which sets one value for every fracture "
                        f"cell and would override the group's sampled value")
    compute = values.get("compute", "init")
    sens = _parse_sensitivity(raw["sensitivity"], compute) if "sensitivity" in raw else None
    if sens is not None and not parameters and not paths:
        raise _fail("ensemble.sensitivity", "needs sampled inputs ([ensemble.parameters] or [ensemble.paths])")
    return EnsembleSpec(**values, parameters=tuple(parameters), paths=paths, sensitivity=sens)
