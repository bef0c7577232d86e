"""Results of an ensemble: per-sample outputs, the xarray Dataset ``ensemble.nc``, statistics,
VTU and figures.

Per sample (:func:`sample_outputs`, run in the worker) the fields of X0 (``model.fields``) and
scalar outputs (:data:`~refstate_dfm.ensemble.spec.SCALAR_OUTPUTS`); the contact state at X0 is
``0`` open (t_n >= -1e-10 t_char), ``2`` slip (closed and on the Coulomb cone, |t_t| >=
mu (-t_n) (1 - 1e-6)), else ``1`` stick, with mu the friction in force at the end of the
schedule; the slip tendency is |t_t| / (-t_n) on closed cells (NaN on open ones).

The Dataset (:func:`build_dataset`; dims ``sample``, ``parameter``, ``cell``, ``fracture_cell``,
``xy``, ``local`` (t, n), ``stress_component`` (xx, yy, xy), ``statistic``, ``path``, ``node``,
``fracture_node``, ``vertex``, ``end``):

* inputs: ``inputs (sample, parameter)``, ``path (sample)`` with load paths;
* status: ``ok``, ``converged``, ``stop_reason``, ``error_type``, ``error_message``,
  ``rebuild`` (what the worker's model reuse did: none / reuse / operators / mesh), and with
  ``compute = "run"`` ``run_completed``;
* scalar outputs (sample), NaN where a sample has none;
* fields (sample, cell | fracture_cell, ...), NaN (contact states -1) for failed samples:
  ``u0`` (xy), ``u0_magnitude``, ``stress`` (total, Pa), ``pressure``, ``fracture_pressure``,
  ``traction`` (local, Pa), ``jump``, ``contact_state``, ``aperture_mech``, ``aperture_hydr``,
  ``slip_tendency``; with a forward run ``run_pressure``, ``run_fracture_pressure``,
  ``run_aperture_mech``, ``run_aperture_hydr``; absent when the scene does not compute them, and
  all of them when the parameters change the mesh (then only scalars are kept);
* statistics over the ``ok`` samples: ``<field>_stats (statistic, ...)`` with statistic = mean,
  std (ddof 1), p05, p50, p95 (NaN-aware: open cells have no slip tendency),
  ``slip_probability``, ``open_probability``, ``stick_probability`` (fracture_cell);
* with load paths: ``path_stress_deviation (path, cell)``, the median over the path's ok samples
  of |stress - mean stress of all ok samples| / |mean stress of all| (Frobenius norms of the
  total stress), ``path_stress_spread (cell)``, the largest |mean stress of path a - of path b|
  / |mean stress of all|, and their medians over the cells near (``fracture_distance <=
  near_distance``) and far (``>= far_distance``): ``path_deviation_near``,
  ``path_deviation_far`` (path), ``path_spread_near``, ``path_spread_far``;
* geometry: ``cell_center``, ``fracture_cell_center``, ``fracture_distance`` (of each matrix
  cell to the nearest fracture cell, m), ``node_xy``, ``cell_nodes``, ``fracture_node_xy``,
  ``fracture_cell_nodes``, ``cell_block``, ``fracture_polyline`` (enough to redraw the mesh).

Attributes: ``scene`` and ``ensemble`` (JSON), ``refstate_dfm_version``, ``near_distance``,
``far_distance``, ``samples_ok``, ``samples_failed``.
"""
from __future__ import annotations

import json
import os
import shutil
import tempfile
import time
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from .spec import RUN_SCALAR_OUTPUTS, SCALAR_OUTPUTS, EnsembleSpec

if TYPE_CHECKING:  # pragma: no cover
    from .sampling import SampleTable

__all__ = [
    "SampleRecord",
    "EnsembleResult",
    "STATISTICS",
    "sample_outputs",
    "fracture_distance",
    "build_dataset",
    "write_outputs",
    "save_record",
    "load_record",
]

STATISTICS = ("mean", "std", "p05", "p50", "p95")
#: fields and their dims after (sample, ...)
FIELD_DIMS: dict[str, tuple[str, ...]] = {
    "u0": ("cell", "xy"),
    "u0_magnitude": ("cell",),
    "stress": ("cell", "stress_component"),
    "pressure": ("cell",),
    "fracture_pressure": ("fracture_cell",),
    "traction": ("fracture_cell", "local"),
    "jump": ("fracture_cell", "local"),
    "contact_state": ("fracture_cell",),
    "aperture_mech": ("fracture_cell",),
    "aperture_hydr": ("fracture_cell",),
    "slip_tendency": ("fracture_cell",),
    "run_pressure": ("cell",),
    "run_fracture_pressure": ("fracture_cell",),
    "run_aperture_mech": ("fracture_cell",),
    "run_aperture_hydr": ("fracture_cell",),
}
#: fields that get statistics
STAT_FIELDS = ("u0_magnitude", "stress", "pressure", "fracture_pressure", "traction", "aperture_mech",
               "aperture_hydr", "slip_tendency", "run_pressure", "run_fracture_pressure", "run_aperture_mech",
               "run_aperture_hydr")
UNITS = {"u0": "m", "u0_magnitude": "m", "stress": "Pa", "pressure": "Pa", "fracture_pressure": "Pa",
         "traction": "Pa", "jump": "m", "aperture_mech": "m", "aperture_hydr": "m", "slip_tendency": "1",
         "run_pressure": "Pa", "run_fracture_pressure": "Pa", "run_aperture_mech": "m", "run_aperture_hydr": "m"}
CACHE_FORMAT = 1


# --------------------------------------------------------------------------------------------
# per sample (in the worker)
# --------------------------------------------------------------------------------------------
def fracture_distance(mdg: Any) -> np.ndarray:
    """Distance (m) of every matrix cell centre to the nearest fracture cell (inf without fractures)."""
    c = np.asarray(mdg.matrix.cell_centers, dtype=float)[:, :2]
    fr = mdg.fracture
    if not fr.num_cells:
        return np.full(c.shape[0], np.inf)
    seg = np.asarray(fr.nodes, dtype=float)[np.asarray(fr.cell_nodes)][..., :2]  # (Nfc, 2, 2)
    a, ab = seg[:, 0], seg[:, 1] - seg[:, 0]
    ab2 = np.maximum(np.einsum("ij,ij->i", ab, ab), 1e-300)
    out = np.empty(c.shape[0])
    chunk = max(1, 2_000_000 // max(1, a.shape[0]))
    for s in range(0, c.shape[0], chunk):
        p = c[s:s + chunk, None, :]  # (k, 1, 2)
        t = np.clip(np.einsum("kij,ij->ki", p - a[None], ab) / ab2, 0.0, 1.0)
        d = p - (a[None] + t[..., None] * ab[None])
        out[s:s + chunk] = np.sqrt(np.einsum("kij,kij->ki", d, d).min(axis=1))
    return out


def _contact(traction: np.ndarray, friction: np.ndarray, t_char: float) -> tuple[np.ndarray, np.ndarray]:
    """(contact state 0/1/2, slip tendency) at X0 from the tractions (module docstring)."""
    tt, tn = traction[:, 0], traction[:, 1]
    closed = tn < -1e-10 * t_char
    bound = np.maximum(friction * -tn, 0.0)
    state = np.where(closed, 1, 0).astype(np.int8)
    state[closed & (np.abs(tt) >= bound * (1.0 - 1e-6))] = 2
    with np.errstate(divide="ignore", invalid="ignore"):
        tendency = np.where(closed, np.abs(tt) / np.where(closed, -tn, 1.0), np.nan)
    return state, tendency


def _mean(a: np.ndarray | None, mask: np.ndarray | None = None) -> float:
    if a is None:
        return float("nan")
    a = np.asarray(a, dtype=float)
    if mask is not None:
        a = a[mask]
    return float(np.mean(a)) if a.size else float("nan")


def sample_outputs(model: Any, init: Any, *, near: float, far: float, distance: np.ndarray | None = None,
                   keep_fields: bool = True) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    """(scalars, fields) of the initializer result ``init`` of ``model`` (module docstring)."""
    from ..initialization.fixed_point import parameters_at

    f = model.fields(init.reference)
    arrays: dict[str, np.ndarray] = {}
    scalars: dict[str, Any] = {"iterations": len(init.history),
                               "newton_iterations": int(sum(h.newton_iterations for h in init.history))}
    dist = fracture_distance(model.mdg) if distance is None else distance
    if "displacement" in f:
        u = np.asarray(f["displacement"], dtype=float)
        mag = np.linalg.norm(u, axis=1)
        arrays["u0"], arrays["u0_magnitude"] = u, mag
        scalars["u0_max"] = float(mag.max()) if mag.size else float("nan")
        scalars["u0_near_mean"] = _mean(mag, dist <= near)
        scalars["u0_far_mean"] = _mean(mag, dist >= far)
    for name, key in (("stress", "stress"), ("pressure", "pressure"), ("fracture_pressure", "fracture_pressure"),
                      ("traction", "traction"), ("jump", "jump"), ("aperture_mech", "aperture_mech"),
                      ("aperture_hydr", "aperture_hydr")):
        if key in f:
            arrays[name] = np.asarray(f[key], dtype=float)
    if "traction" in arrays:
        p = parameters_at(model, init.schedule, 10**9)  # the values in force after the schedule
        nfc = arrays["traction"].shape[0]
        state, tendency = _contact(arrays["traction"], np.broadcast_to(np.asarray(p.friction, dtype=float), (nfc,)),
                                   float(p.t_char))
        arrays["contact_state"], arrays["slip_tendency"] = state, tendency
        for k, name in enumerate(("open_cells", "stick_cells", "slip_cells")):
            scalars[name] = int(np.count_nonzero(state == k))
        scalars["slip_tendency_max"] = float(np.nanmax(tendency)) if np.isfinite(tendency).any() else float("nan")
    for name in ("aperture_mech", "aperture_hydr", "fracture_pressure"):
        if name in arrays:
            scalars[f"{name}_mean"] = _mean(arrays[name])
    return scalars, (arrays if keep_fields else {})


def run_outputs(model: Any, run: Any, keep_fields: bool = True) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    """(scalars, fields) at the end of the forward run ``run``."""
    f = model.fields(run.final)
    arrays = {f"run_{k}": np.asarray(f[k], dtype=float)
              for k in ("pressure", "fracture_pressure", "aperture_mech", "aperture_hydr") if k in f}
    scalars: dict[str, Any] = {"run_steps": len(run.states),
                               "run_newton_iterations": int(sum(s.newton_iterations for s in run.states))}
    pf = arrays.get("run_fracture_pressure")
    if pf is not None and pf.size:
        scalars["run_fracture_pressure_mean"] = float(pf.mean())
        scalars["run_fracture_pressure_max"] = float(pf.max())
        if run.injection is not None and run.injection[0] == "fracture":
            scalars["run_injection_pressure"] = float(pf[int(run.injection[1])])
    if "run_aperture_hydr" in arrays:
        scalars["run_aperture_hydr_mean"] = _mean(arrays["run_aperture_hydr"])
    return scalars, (arrays if keep_fields else {})


# --------------------------------------------------------------------------------------------
# records and their cache files
# --------------------------------------------------------------------------------------------
@dataclass(eq=False)
class SampleRecord:
    """One sample's result: its ``index``, inputs, status (``ok``, ``converged``, ``stop_reason``,
    ``error_type``, ``error_message``), wall and CPU seconds in the worker, scalar outputs
    (``scalars``), fields (``arrays``), the
    ``fingerprint`` of its scene, whether it came from the cache and whether it may be cached
    (infrastructure failures, e.g. a killed worker, are not: a resumed run retries them)."""

    index: int
    values: dict[str, float]
    path: str | None
    fingerprint: str
    ok: bool = False
    converged: bool = False
    stop_reason: str = ""
    error_type: str = ""
    error_message: str = ""
    rebuild: str = ""
    run_completed: bool | None = None
    seconds: float = 0.0
    cpu_seconds: float = 0.0
    scalars: dict[str, Any] = field(default_factory=dict)
    arrays: dict[str, np.ndarray] = field(default_factory=dict)
    cached: bool = False
    cacheable: bool = True

    def failure(self) -> dict[str, Any]:
        """The failure record (``EnsembleResult.failures``)."""
        return {"sample": self.index, "values": self.values, "path": self.path, "converged": self.converged,
                "stop_reason": self.stop_reason, "error_type": self.error_type,
                "error_message": self.error_message}

    def meta(self) -> dict[str, Any]:
        return {"format": CACHE_FORMAT, "index": self.index, "values": self.values, "path": self.path,
                "fingerprint": self.fingerprint, "ok": self.ok, "converged": self.converged,
                "stop_reason": self.stop_reason, "error_type": self.error_type, "error_message": self.error_message,
                "rebuild": self.rebuild, "run_completed": self.run_completed, "seconds": self.seconds,
                "cpu_seconds": self.cpu_seconds, "scalars": self.scalars}


def record_path(cache_dir: Path, index: int) -> Path:
    return Path(cache_dir) / f"sample_{index:06d}.npz"


def save_record(rec: SampleRecord, cache_dir: Path) -> Path:
    """Write ``rec`` to ``cache_dir/sample_<index>.npz`` (atomically: a temporary file, renamed)."""
    cache_dir = Path(cache_dir)
    cache_dir.mkdir(parents=True, exist_ok=True)
    path = record_path(cache_dir, rec.index)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.stem}.", suffix=".npz", dir=cache_dir)
    try:
        with os.fdopen(fd, "wb") as fh:
            np.savez(fh, __meta__=np.array(json.dumps(rec.meta(), allow_nan=True)), **rec.arrays)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def load_record(cache_dir: Path, index: int, fingerprint: str) -> SampleRecord | None:
    """The cached record of sample ``index`` if its file exists and belongs to ``fingerprint``."""
    path = record_path(cache_dir, index)
    if not path.is_file():
        return None
    try:
        with np.load(path, allow_pickle=False) as z:
            meta = json.loads(str(z["__meta__"]))
            if meta.get("format") != CACHE_FORMAT or meta.get("fingerprint") != fingerprint:
                return None
            arrays = {k: z[k] for k in z.files if k != "__meta__"}
    except (OSError, ValueError, KeyError, json.JSONDecodeError):
        return None  # a damaged file: computed again
    keys = ("ok", "converged", "stop_reason", "error_type", "error_message", "rebuild", "run_completed",
            "seconds", "cpu_seconds", "scalars")
    return SampleRecord(index=meta["index"], values=meta["values"], path=meta["path"], fingerprint=fingerprint,
                        arrays=arrays, cached=True, **{k: meta[k] for k in keys})


# --------------------------------------------------------------------------------------------
# the dataset
# --------------------------------------------------------------------------------------------
def _stats(a: np.ndarray) -> np.ndarray:
    """(5, ...) mean, std (ddof 1), p05, p50, p95 over axis 0, ignoring NaN."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        if a.shape[0] == 0:
            return np.full((5, *a.shape[1:]), np.nan)
        if not np.isnan(a).any():  # (the NaN-aware functions are several times slower)
            mean, pct = a.mean(axis=0), np.percentile(a, [5.0, 50.0, 95.0], axis=0)
            std = a.std(axis=0, ddof=1) if a.shape[0] > 1 else np.full(a.shape[1:], np.nan)
            return np.concatenate([mean[None], std[None], pct], axis=0)
        mean = np.nanmean(a, axis=0)
        std = np.nanstd(a, axis=0, ddof=1) if a.shape[0] > 1 else np.full(a.shape[1:], np.nan)
        pct = np.nanpercentile(a, [5.0, 50.0, 95.0], axis=0)
    return np.concatenate([mean[None], std[None], pct], axis=0)


def _stress_norm(s: np.ndarray) -> np.ndarray:
    return np.sqrt(s[..., 0] ** 2 + s[..., 1] ** 2 + 2.0 * s[..., 2] ** 2)


def build_dataset(table: SampleTable, records: Sequence[SampleRecord], mdg: Any, scene: Any,
                  spec: EnsembleSpec, *, near: float, far: float, distance: np.ndarray | None = None) -> Any:
    """The ``xarray.Dataset`` of the ensemble (module docstring); ``records`` in sample order."""
    import xarray as xr

    from .. import __version__

    n = len(records)
    nc, nfc = mdg.matrix.num_cells, mdg.fracture.num_cells
    dist = fracture_distance(mdg) if distance is None else distance
    ok = np.array([r.ok for r in records], dtype=bool)
    data: dict[str, Any] = {}
    coords: dict[str, Any] = {"sample": np.arange(n), "statistic": list(STATISTICS), "xy": ["x", "y"],
                              "local": ["t", "n"], "stress_component": ["xx", "yy", "xy"]}
    if table.keys:
        coords["parameter"] = list(table.keys)
        data["inputs"] = (("sample", "parameter"), np.asarray(table.values, dtype=float),
                          {"long_name": "sampled parameter values"})
    if spec.paths:
        coords["path"] = [p.name for p in spec.paths]
        data["sample_path"] = (("sample",), np.array([r.path or "" for r in records], dtype=object),
                               {"long_name": "load path ([ensemble.paths]) of the sample"})
    data["ok"] = (("sample",), ok, {"long_name": "converged, and with compute = run the run completed"})
    data["converged"] = (("sample",), np.array([r.converged for r in records], dtype=bool),
                         {"long_name": "the initializer converged"})
    for name in ("stop_reason", "error_type", "error_message", "rebuild"):
        data[name] = (("sample",), np.array([getattr(r, name) or "" for r in records], dtype=object))
    if spec.compute == "run":
        data["run_completed"] = (("sample",), np.array([bool(r.run_completed) for r in records], dtype=bool))
    scalar_names = {**SCALAR_OUTPUTS, **(RUN_SCALAR_OUTPUTS if spec.compute == "run" else {})}
    for name, doc in scalar_names.items():
        vals = np.array([float(r.seconds if name == "seconds" else r.scalars.get(name, np.nan)) for r in records])
        data[name] = (("sample",), vals, {"long_name": doc})
    # fields: the union of what the samples returned, NaN / -1 where a sample has none
    if not spec.geometry_varies:
        names = [k for k in FIELD_DIMS if any(k in r.arrays for r in records)]
        sizes = {"cell": nc, "fracture_cell": nfc, "xy": 2, "local": 2, "stress_component": 3}
        for name in names:
            dims = FIELD_DIMS[name]
            shape = (n, *(sizes[d] for d in dims))
            integer = name == "contact_state"
            arr = np.full(shape, -1 if integer else np.nan, dtype=np.int8 if integer else float)
            for i, r in enumerate(records):
                if name in r.arrays and r.arrays[name].shape == shape[1:]:
                    arr[i] = r.arrays[name]
            data[name] = (("sample", *dims), arr, {"units": UNITS.get(name, "1")} if name in UNITS else
                          {"long_name": "0 open, 1 stick, 2 slip (on the Coulomb cone) at X0; -1 no result"})
        for name in STAT_FIELDS:
            if name in data:
                arr = data[name][1][ok]
                data[f"{name}_stats"] = (("statistic", *FIELD_DIMS[name]), _stats(arr),
                                         {"long_name": f"statistics of {name} over the ok samples",
                                          "units": UNITS.get(name, "1")})
        if "contact_state" in data:
            cs = data["contact_state"][1][ok]
            for k, label in enumerate(("open", "stick", "slip")):
                prob = (cs == k).mean(axis=0) if cs.shape[0] else np.full(nfc, np.nan)
                doc = f"fraction of the ok samples in which the cell is {label}"
                data[f"{label}_probability"] = (("fracture_cell",), prob, {"long_name": doc})
        if spec.paths and "stress" in data:
            _path_dependence(data, spec, records, ok, dist, near, far)
    # geometry
    g, fr = mdg.matrix, mdg.fracture
    data["cell_center"] = (("cell", "xy"), np.asarray(g.cell_centers, dtype=float)[:, :2])
    data["fracture_distance"] = (("cell",), dist, {"units": "m", "long_name": "distance to the nearest fracture"})
    data["node_xy"] = (("node", "xy"), np.asarray(g.nodes, dtype=float)[:, :2])
    data["cell_nodes"] = (("cell", "vertex"), np.asarray(g.cell_nodes, dtype=np.int64))
    data["cell_block"] = (("cell",), np.asarray(mdg.cell_block, dtype=np.int64))
    if nfc:
        data["fracture_cell_center"] = (("fracture_cell", "xy"), np.asarray(fr.cell_centers, dtype=float)[:, :2])
        data["fracture_node_xy"] = (("fracture_node", "xy"), np.asarray(fr.nodes, dtype=float)[:, :2])
        data["fracture_cell_nodes"] = (("fracture_cell", "end"), np.asarray(fr.cell_nodes, dtype=np.int64))
        data["fracture_polyline"] = (("fracture_cell",), np.asarray(fr.polyline, dtype=np.int64))
    attrs = {"title": "refstate_dfm ensemble of reference states", "refstate_dfm_version": __version__,
             "scene": json.dumps(scene.to_dict(), default=str), "ensemble": json.dumps(spec.to_dict()),
             "near_distance": near, "far_distance": far, "samples_ok": int(ok.sum()),
             "samples_failed": int(n - ok.sum()), "geometry_varies": int(spec.geometry_varies)}
    return xr.Dataset(data, coords=coords, attrs=attrs)


def stress_deviation(stress: np.ndarray, ok: np.ndarray) -> np.ndarray:
    """(sample, cell): |stress of the sample - mean stress of the ok samples| / |mean stress|
    (Frobenius norms of the 2D total stress; NaN for samples that are not ok)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        mean_all = np.nanmean(stress[ok], axis=0) if ok.any() else np.full(stress.shape[1:], np.nan)
        scale = np.maximum(_stress_norm(mean_all), 1e-300)
        dev = _stress_norm(stress - mean_all[None]) / scale[None]
    dev[~ok] = np.nan
    return dev


def _path_dependence(data: dict[str, Any], spec: EnsembleSpec, records: Sequence[SampleRecord], ok: np.ndarray,
                     dist: np.ndarray, near: float, far: float) -> None:
    """Path-dependence fields (module docstring)."""
    stress = data["stress"][1]
    paths = np.array([r.path or "" for r in records], dtype=object)
    dev = stress_deviation(stress, ok)
    nearm, farm = dist <= near, dist >= far
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        mean_all = np.nanmean(stress[ok], axis=0) if ok.any() else np.full(stress.shape[1:], np.nan)
        scale = np.maximum(_stress_norm(mean_all), 1e-300)
        sel = [ok & (paths == p.name) for p in spec.paths]
        means = np.stack([np.nanmean(stress[m], axis=0) if m.any() else np.full(stress.shape[1:], np.nan)
                          for m in sel])
        spread = np.zeros(stress.shape[1])
        for a in range(len(spec.paths)):
            for b in range(a + 1, len(spec.paths)):
                spread = np.fmax(spread, _stress_norm(means[a] - means[b]) / scale)
        per_path = np.stack([np.nanmedian(dev[m], axis=0) if m.any() else np.full(stress.shape[1], np.nan)
                             for m in sel])

        def zone(v: np.ndarray, mask: np.ndarray) -> float:
            return float(np.nanmedian(v[mask])) if mask.any() else float("nan")

    data["path_stress_deviation"] = (("path", "cell"), per_path, {
        "long_name": "median over the path's ok samples of |stress - mean stress of all| / |mean stress of all|"})
    data["path_stress_spread"] = (("cell",), spread, {
        "long_name": "largest |mean stress of path a - of path b| / |mean stress of all ok samples|"})
    data["path_deviation_near"] = (("path",), np.array([zone(d, nearm) for d in per_path]),
                                   {"long_name": "median of path_stress_deviation near the fractures"})
    data["path_deviation_far"] = (("path",), np.array([zone(d, farm) for d in per_path]),
                                  {"long_name": "median of path_stress_deviation far from them"})
    data["path_spread_near"] = ((), zone(spread, nearm), {"long_name": "median of path_stress_spread near"})
    data["path_spread_far"] = ((), zone(spread, farm), {"long_name": "median of path_stress_spread far"})
    data["path_samples_ok"] = (("path",), np.array([int(m.sum()) for m in sel]))


# --------------------------------------------------------------------------------------------
# the result object
# --------------------------------------------------------------------------------------------
@dataclass(eq=False)
class EnsembleResult:
    """What :func:`refstate_dfm.ensemble` returns.

    ``dataset``: the xarray Dataset (also ``ensemble.nc``); ``samples``: the :class:`SampleTable`;
    ``records``: one :class:`SampleRecord` per sample; ``failures``: the failed samples (index,
    values, path, stop reason, exception type and message); ``seconds``: wall time of the call;
    ``computed`` / ``cached``: samples run now / read from ``<out>/samples``; ``workers``: Dask
    workers used (0: in this process); ``out`` and ``files``: the output folder and what was
    written; ``sensitivity``: the Sobol' result with ``[ensemble.sensitivity]``.
    """

    dataset: Any
    spec: EnsembleSpec
    samples: SampleTable
    records: list[SampleRecord]
    seconds: float
    computed: int
    cached: int
    workers: int
    scheduler: str | None = None
    out: Path | None = None
    files: list[str] = field(default_factory=list)
    sensitivity: Any = None
    timings: dict[str, float] = field(default_factory=dict)

    @property
    def failures(self) -> list[dict[str, Any]]:
        return [r.failure() for r in self.records if not r.ok]

    @property
    def ok(self) -> np.ndarray:
        return np.array([r.ok for r in self.records], dtype=bool)

    def summary(self) -> dict[str, Any]:
        """JSON-ready summary (``summary.json`` of ``refstate-dfm ensemble``)."""
        from .. import __version__

        ds = self.dataset
        ok = self.ok
        outputs = {}
        for name in (*SCALAR_OUTPUTS, *(RUN_SCALAR_OUTPUTS if self.spec.compute == "run" else ())):
            if name in ds and ok.any():
                v = np.asarray(ds[name].values, dtype=float)[ok]
                v = v[np.isfinite(v)]
                if v.size:
                    outputs[name] = {"mean": float(v.mean()), "std": float(v.std(ddof=1)) if v.size > 1 else None,
                                     "min": float(v.min()), "p05": float(np.percentile(v, 5)),
                                     "p50": float(np.percentile(v, 50)), "p95": float(np.percentile(v, 95)),
                                     "max": float(v.max())}
        out: dict[str, Any] = {
            "version": __version__, "scene": json.loads(self.dataset.attrs.get("scene", "null")),
            "ensemble": self.spec.to_dict(), "samples": len(self.records), "ok": int(ok.sum()),
            "failed": int((~ok).sum()), "computed": self.computed, "cached": self.cached, "workers": self.workers,
            "scheduler": self.scheduler, "seconds": self.seconds, "timings": dict(self.timings),
            "failures": self.failures, "outputs": outputs, "files": list(self.files),
        }
        if "path_deviation_near" in ds:
            out["path_dependence"] = {
                "spread_near": _finite(ds["path_spread_near"].values),
                "spread_far": _finite(ds["path_spread_far"].values),
                "paths": {p: {"deviation_near": _finite(ds["path_deviation_near"].values[i]),
                              "deviation_far": _finite(ds["path_deviation_far"].values[i]),
                              "samples_ok": int(ds["path_samples_ok"].values[i])}
                          for i, p in enumerate(ds["path"].values.tolist())}}
        if self.sensitivity is not None:
            res = self.sensitivity
            out["sensitivity"] = {o: {i: {"S1": _finite(res.S1[a, b]), "ST": _finite(res.ST[a, b])}
                                      for b, i in enumerate(res.inputs)} for a, o in enumerate(res.outputs)}
        if self.out is not None:
            out["out"] = str(self.out)
        return out


def _finite(x: Any) -> float | None:
    x = float(x)
    return x if np.isfinite(x) else None


# --------------------------------------------------------------------------------------------
# files
# --------------------------------------------------------------------------------------------
def _write_figures(ds: Any, mdg: Any, d: Path, spec: EnsembleSpec) -> list[Path]:
    from ..io.plotting import network_bbox, plot_cell_field, plot_fracture_field

    files: list[Path] = []
    if "u0_magnitude_stats" in ds:
        std = ds["u0_magnitude_stats"].sel(statistic="std").values
        if np.isfinite(std).any():
            std = np.nan_to_num(std)
            files.append(plot_cell_field(mdg, std, d / "spread_u0.png", label="std of |u0| over the samples [m]"))
            zoom = network_bbox(mdg.fracture.nodes, pad=0.15) if mdg.fracture.num_cells else None
            if zoom is not None:
                files.append(plot_cell_field(mdg, std, d / "spread_u0_zoom.png",
                                             label="std of |u0| over the samples [m]", zoom_box=zoom))
    if "slip_probability" in ds and mdg.fracture.num_cells and np.isfinite(ds["slip_probability"].values).any():
        files.append(plot_fracture_field(mdg, np.nan_to_num(ds["slip_probability"].values), d / "slip_probability.png",
                                         label="probability of slip at X0", cmap="cividis"))
    files.append(_plot_histograms(ds, spec, d / "histograms.png"))
    if "path_stress_deviation" in ds:
        files.append(_plot_path_envelope(ds, d / "path_envelope.png"))
    return files


def _plot_histograms(ds: Any, spec: EnsembleSpec, path: Path) -> Path:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    ok = np.asarray(ds["ok"].values, dtype=bool)
    panels: list[tuple[str, np.ndarray, str]] = []
    for j, key in enumerate(ds["parameter"].values.tolist() if "parameter" in ds.coords else []):
        panels.append((f"input {key}", np.asarray(ds["inputs"].values[:, j], dtype=float), "tab:gray"))
    names = [*SCALAR_OUTPUTS, *(RUN_SCALAR_OUTPUTS if spec.compute == "run" else ())]
    for name in names:
        if name in ds and name != "seconds":
            v = np.asarray(ds[name].values, dtype=float)[ok]
            if np.isfinite(v).any():
                panels.append((name, v, "tab:blue"))
    ncol = 4
    nrow = max(1, -(-len(panels) // ncol))
    fig = Figure(figsize=(3.2 * ncol, 2.5 * nrow), layout="constrained")
    axes = fig.subplots(nrow, ncol, squeeze=False).ravel()
    for ax, (title, v, color) in zip(axes, panels):
        v = v[np.isfinite(v)]
        ax.hist(v, bins=max(5, min(30, int(np.sqrt(v.size)) + 1)), color=color, alpha=0.85)
        ax.set_title(title, fontsize=8)
        ax.tick_params(labelsize=7)
    for ax in axes[len(panels):]:
        ax.set_axis_off()
    fig.suptitle(f"{int(ok.sum())} ok samples of {ok.size} (inputs: all samples)", fontsize=9)
    FigureCanvasAgg(fig)
    fig.savefig(path, dpi=110)
    return path


def _plot_path_envelope(ds: Any, path: Path) -> Path:
    """Path dependence vs the distance to the fractures. Left: per load path, the median and the
    5-95 % band (over the path's ok samples and the cells of a distance bin) of the relative
    stress deviation from the mean of all samples; right: the spread between the path means
    (``path_stress_spread``, median and 95 % of the cells of a bin). Near / far distances marked."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    dist = np.asarray(ds["fracture_distance"].values, dtype=float)
    near, far = float(ds.attrs["near_distance"]), float(ds.attrs["far_distance"])
    finite = dist[np.isfinite(dist) & (dist > 0)]
    lo = max(float(finite.min()) if finite.size else 1e-3, 1e-3)
    hi = max(float(finite.max()) if finite.size else 1.0, lo * 10)
    edges = np.geomspace(lo, hi * (1 + 1e-9), 16)
    mid = np.sqrt(edges[1:] * edges[:-1])
    which = np.clip(np.searchsorted(edges, dist) - 1, 0, len(mid) - 1)
    ok = np.asarray(ds["ok"].values, dtype=bool)
    dev = stress_deviation(np.asarray(ds["stress"].values, dtype=float), ok)
    sample_path = np.asarray(ds["sample_path"].values, dtype=object)
    floor = 1e-8

    def binned(v: np.ndarray, q: float) -> np.ndarray:  # v: (k, cells) or (cells,)
        v = np.atleast_2d(v)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            out = np.array([np.nanpercentile(v[:, which == b], q) if (which == b).any() else np.nan
                            for b in range(len(mid))])
        return np.maximum(out, floor)

    fig = Figure(figsize=(11.0, 4.4), layout="constrained")
    ax, ax2 = fig.subplots(1, 2, sharey=True)
    for name in ds["path"].values.tolist():
        rows = dev[ok & (sample_path == name)]
        if not rows.size:
            continue
        line = ax.plot(mid, binned(rows, 50), marker="o", ms=3, label=f"{name} ({rows.shape[0]} samples)")[0]
        ax.fill_between(mid, binned(rows, 5), binned(rows, 95), color=line.get_color(), alpha=0.15)
    spread = np.asarray(ds["path_stress_spread"].values, dtype=float)
    ax2.plot(mid, binned(spread, 50), "k-o", ms=3, label="median of the cells")
    ax2.plot(mid, binned(spread, 95), "k--", lw=1, label="95 % of the cells")
    for a, title in ((ax, "samples of each path: |stress - mean| / |mean|"),
                     (ax2, "between the path means: max |mean_a - mean_b| / |mean|")):
        a.axvline(near, color="0.4", lw=0.8, ls=":")
        a.axvline(far, color="0.4", lw=0.8, ls=":")
        a.text(near, 0.98, " near", transform=a.get_xaxis_transform(), fontsize=8, va="top")
        a.text(far, 0.98, " far", transform=a.get_xaxis_transform(), fontsize=8, va="top")
        a.set_xscale("log")
        a.set_yscale("log")
        a.set_xlabel("distance of the matrix cell to the nearest fracture [m]")
        a.set_title(title, fontsize=9)
        a.legend(fontsize=7)
    ax.set_ylabel("relative stress difference")
    fig.suptitle("path dependence of X0 near vs far from the fractures", fontsize=10)
    FigureCanvasAgg(fig)
    fig.savefig(path, dpi=120)
    return path


def _vtu_statistics(ds: Any, mdg: Any, d: Path) -> list[Path]:
    from ..io.vtk import write_mdgrid

    cell, frac = {}, {}
    for name in STAT_FIELDS:
        key = f"{name}_stats"
        if key not in ds:
            continue
        target = cell if FIELD_DIMS[name][0] == "cell" else frac
        for s in STATISTICS:
            target[f"{name}_{s}"] = np.asarray(ds[key].sel(statistic=s).values)
    for name in ("open_probability", "stick_probability", "slip_probability"):
        if name in ds:
            frac[name] = np.asarray(ds[name].values)
    if "path_stress_spread" in ds:
        cell["path_stress_spread"] = np.asarray(ds["path_stress_spread"].values)
    cell["fracture_distance"] = np.asarray(ds["fracture_distance"].values)
    return write_mdgrid(mdg, d, cell_data=cell, fracture_data=frac if mdg.fracture.num_cells else None)


def write_outputs(result: EnsembleResult, mdg: Any, out: Path, extra: Sequence[Any] = ()) -> list[str]:
    """Write ``ensemble.nc``, ``statistics/`` (VTU), the figures and ``summary.json`` into ``out``
    (through a temporary folder beside the files, then moved; ``out/samples`` is left alone).
    ``extra``: callables ``f(dir) -> [paths]`` for more files (the sensitivity's). Returns the names."""
    from ..io.summary import write_summary

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=".ensemble.", dir=out))
    t0 = time.perf_counter()
    try:
        names = ["ensemble.nc"]
        result.dataset.to_netcdf(tmp / "ensemble.nc", engine="netcdf4")
        if not result.spec.geometry_varies:
            _vtu_statistics(result.dataset, mdg, tmp / "statistics")
            names.append("statistics")
            names += [p.name for p in _write_figures(result.dataset, mdg, tmp, result.spec)]
        else:
            names.append(_plot_histograms(result.dataset, result.spec, tmp / "histograms.png").name)
        for write in extra:
            names += [Path(p).name for p in write(tmp)]
        names.append("summary.json")
        result.files = names
        result.timings["write"] = time.perf_counter() - t0
        write_summary(result.summary(), tmp / "summary.json")
        for item in tmp.iterdir():
            target = out / item.name
            if target.is_dir() and not target.is_symlink():
                shutil.rmtree(target)
            os.replace(item, target)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return names


def scalar_outputs(ds: Any, names: Sequence[str]) -> Mapping[str, np.ndarray]:
    """The scalar outputs ``names`` of the dataset (NaN for failed samples), for the sensitivity."""
    ok = np.asarray(ds["ok"].values, dtype=bool)
    return {n: np.where(ok, np.asarray(ds[n].values, dtype=float), np.nan) for n in names}
