"""Sampling of an ensemble, all of it up front from the spec's seed.

:func:`draw` returns the :class:`SampleTable`: the design in the unit hypercube (one column per
parameter and, with load paths, one for the path), the parameter values (the distributions'
inverse CDFs of the columns) and each sample's path. The samplers are scipy's (``random``:
``numpy.random.default_rng(seed).random``; ``latin_hypercube``: ``scipy.stats.qmc.LatinHypercube``;
``sobol``: scrambled ``scipy.stats.qmc.Sobol``, best with a power-of-2 sample count). With
``[ensemble.sensitivity]`` the Saltelli design of :func:`refstate_dfm.ensemble.sensitivity.saltelli_design`
replaces the sampler (``samples`` base points, ``samples (D + 2)`` rows).

Sample i is a function of (spec, i) alone, so results do not depend on the number of workers.
``random`` and ``sobol`` designs are nested (the first n samples of a larger ensemble are the
n samples of the smaller one); a Latin hypercube is not.

:func:`sample_scene` turns a sample into a scene: the base scene's tables with the sampled keys
set (``fracture.groups[i].key`` in the group's table), the path's schedule as
``[initialization.schedule]`` (the last entry of a scheduled key that is also sampled replaced
by the sample's value), validated like a scene file; the ``[ensemble]`` table is dropped.
"""
from __future__ import annotations

import copy
import dataclasses
import hashlib
import json
import warnings
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..scene import Scene, scene_from_dict
from .spec import GROUP_KEY, Distribution, EnsembleSpec

__all__ = ["SampleTable", "draw", "unit_design", "sample_scene", "scene_fingerprint"]


@dataclass(frozen=True, eq=False)
class SampleTable:
    """The samples of an ensemble: ``values`` (n, parameters) in the order of ``keys``, the load
    path of each sample (``paths``; None without paths), the design ``unit`` in [0, 1)^d (None
    for a Saltelli design) and, for the sensitivity analysis, its design matrix ``design`` with
    the input names ``design_names`` (choice columns as level indices, the path as a level)."""

    spec: EnsembleSpec
    keys: tuple[str, ...]
    values: np.ndarray
    paths: tuple[str | None, ...]
    unit: np.ndarray | None = None
    design: np.ndarray | None = None
    design_names: tuple[str, ...] = ()

    def __len__(self) -> int:
        return self.values.shape[0]

    def sample(self, i: int) -> dict[str, float]:
        """The parameter values of sample ``i`` by key."""
        return {k: float(v) for k, v in zip(self.keys, self.values[i])}


def unit_design(spec: EnsembleSpec, samples: int | None = None) -> np.ndarray:
    """The (n, d) design in [0, 1)^d of the spec's sampler and seed (module docstring)."""
    n = spec.samples if samples is None else int(samples)
    d = spec.dimensions
    if d == 0:
        return np.zeros((n, 0))
    if spec.sampler == "random":
        return np.random.default_rng(spec.seed).random((n, d))
    from scipy.stats import qmc

    rng = np.random.default_rng(spec.seed)
    if spec.sampler == "latin_hypercube":
        return qmc.LatinHypercube(d=d, rng=rng).random(n)
    with warnings.catch_warnings():  # "balance properties of Sobol' points require n = 2^m"
        warnings.simplefilter("ignore", UserWarning)
        return qmc.Sobol(d=d, scramble=True, rng=rng).random(n)


def _path_distribution(spec: EnsembleSpec) -> Distribution:
    return Distribution("choice", values=tuple(float(i) for i in range(len(spec.paths))))


def draw(spec: EnsembleSpec, samples: int | None = None) -> SampleTable:
    """Every sample of the ensemble (``samples`` overrides ``spec.samples``)."""
    if samples is not None:
        spec = spec.with_samples(samples)
    keys = spec.keys
    if spec.sensitivity is not None:
        return _saltelli(spec)
    u = unit_design(spec)
    values = np.column_stack([p.distribution.ppf(u[:, j]) for j, p in enumerate(spec.parameters)]) \
        if spec.parameters else np.zeros((u.shape[0], 0))
    paths: tuple[str | None, ...] = (None,) * u.shape[0]
    if spec.paths:
        idx = _path_distribution(spec).level(u[:, -1])
        paths = tuple(spec.paths[int(k)].name for k in idx)
    return SampleTable(spec, keys, values, paths, unit=u)


def _saltelli(spec: EnsembleSpec) -> SampleTable:
    """The Saltelli design of the sensitivity analysis (``ensemble/sensitivity.py``)."""
    from . import sensitivity

    params: dict[str, Any] = {p.key: p.distribution for p in spec.parameters}
    if spec.paths:
        params["path"] = _path_distribution(spec)
    names, x = sensitivity.saltelli_design(params, spec.samples, seed=spec.seed,
                                           second_order=spec.sensitivity.second_order)  # type: ignore[union-attr]
    records = sensitivity.design_records(params, names, x)
    keys = spec.keys
    values = np.array([[float(r[k]) for k in keys] for r in records]).reshape(len(records), len(keys))
    paths: tuple[str | None, ...] = (None,) * len(records)
    if spec.paths:
        paths = tuple(spec.paths[int(r["path"])].name for r in records)
    return SampleTable(spec, keys, values, paths, design=np.asarray(x, dtype=float), design_names=tuple(names))


def _schedule(base: Scene, spec: EnsembleSpec, values: Mapping[str, float],
              path: str | None) -> dict[str, tuple[float, ...]]:
    schedule = dict(spec.path(path).schedule if path is not None else base.initialization.schedule)
    for key, seq in schedule.items():
        if key in values:  # the history ends at the sampled value
            schedule[key] = (*seq[:-1], float(values[key]))
    return schedule


def sample_scene(base: Scene, spec: EnsembleSpec, values: Mapping[str, float], path: str | None = None) -> Scene:
    """The scene of one sample (module docstring). Raises :class:`~refstate_dfm.scene.SceneError`
    naming the key when a sampled value is not valid for it."""
    raw = copy.deepcopy(base._raw if base._raw is not None else base.to_dict())
    raw.pop("ensemble", None)
    overrides: dict[str, Any] = {}
    integer = {p.key for p in spec.parameters if p.integer}
    for key, value in values.items():
        m = GROUP_KEY.fullmatch(key)
        if m:
            raw["fracture"]["groups"][int(m.group(1))][m.group(2)] = float(value)
        else:
            overrides[key] = int(round(value)) if key in integer else float(value)
    schedule = _schedule(base, spec, values, path)
    if schedule != dict(base.initialization.schedule):
        overrides["initialization.schedule"] = {k: list(v) for k, v in schedule.items()}
    base_dir = base._base_dir or (base.path.parent if base.path else None)
    scene = scene_from_dict(raw, base_dir=base_dir, overrides=overrides)
    return dataclasses.replace(scene, path=base.path)


def scene_fingerprint(scene: Scene, *extra: Any) -> str:
    """A hash of the scene's resolved values (and ``extra``): the identity of a sample's result."""
    text = json.dumps([scene.to_dict(), *extra], sort_keys=True, default=str)
    return hashlib.sha256(text.encode("utf-8")).hexdigest()
