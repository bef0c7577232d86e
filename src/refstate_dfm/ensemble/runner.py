"""Running an ensemble on Dask: the task function per sample, the per-sample cache, the cluster.

Everything distributed is Dask's (``distributed.LocalCluster(n_workers=N, threads_per_worker=1,
processes=True)`` and a ``Client``, or ``Client(address)`` of any running cluster); this module
only adds the task function :func:`run_sample` and the bookkeeping around it:

* **sampling up front**: every sample's values and scene are fixed by the spec and its seed
  before anything runs (``sampling.py``), so the results are identical for any number of workers;
* **one model per worker**: the client meshes the base scene once and scatters the grid to the
  workers; each worker builds the base model on it at most once (a process-wide cache) and runs
  every sample on ``base.with_scene(sample)``, which keeps the operators when only values change
  (``Model.with_scene`` lists the keys that force a rebuild); the BLAS/MKL threads of the
  worker processes are 1 (one process per core);
* **one ordering per worker**: such samples also share the base model's linear solver and its
  symbolic analysis (pardiso phase 11: fill-reducing ordering, matching and scaling; SuperLU: the
  COLAMD permutation), which is *seeded* from one matrix, the first Jacobian the base scene's
  initializer factorizes (computed once per worker, the run stopped there). A sample starts from
  the seeded ordering and factorizes numerically only (each solve's residual is checked, and a
  stale analysis is refreshed, as within one initialization); a sample whose initializer made
  a new analysis (a refresh, a new sparsity pattern) leaves the solver to be seeded again
  before the next one. So every sample's result depends only on its scene and the seed: the
  same for any number of workers, any order and a resumed run, and equal to a fresh
  ``build(sample).initialize()`` to round-off (not bitwise: a fresh build orders its own first
  matrix);
* **failures are results**: :func:`run_sample` never raises; a sample whose scene is invalid,
  whose model cannot be built or whose initializer (or forward run) fails is recorded with the
  exception type and message and the stop reason, and the ensemble goes on; a worker that dies
  (``KilledWorker``) is recorded the same way but not cached;
* **cache**: with an output folder every finished sample is written at once to
  ``<out>/samples/sample_<i>.npz`` (written by the client, so any cluster works); a rerun
  (after Ctrl-C, or with more samples of a nested design) reads the files whose fingerprint (a
  hash of the sample's resolved scene and what is computed) matches instead of computing them.

``dask[distributed]`` is optional (``pip install 'refstate-dfm[distributed]'``) and imported
here only when an ensemble runs on it; ``workers=0`` runs the samples one after the other in
this process without Dask (for debugging).
"""
from __future__ import annotations

import logging
import os
import time
import warnings
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .. import __version__
from ..errors import InputError
from ..scene import Scene, SceneError, load_scene
from .results import (
    CACHE_FORMAT,
    EnsembleResult,
    SampleRecord,
    build_dataset,
    fracture_distance,
    load_record,
    run_outputs,
    sample_outputs,
    save_record,
    scalar_outputs,
    write_outputs,
)
from .sampling import SampleTable, draw, sample_scene, scene_fingerprint
from .spec import EnsembleSpec

__all__ = ["run_ensemble", "run_sample", "SampleTask", "DistributedMissingError", "default_workers", "WORKER_ENV"]

#: environment of the local worker processes: one BLAS/MKL/OpenMP thread each (one process per core)
WORKER_ENV = {"OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1"}
#: Dask configuration of the local workers: no statistical profiler (a thread that samples the
#: running task's stack every 10 ms; measured once on Salt Cove coarse at load 12: 1.30 -> 1.18 s
#: CPU per sample)
WORKER_CONFIG = {"distributed.worker.profile.enabled": False}
INSTALL_HINT = "pip install 'refstate-dfm[distributed]'"


class DistributedMissingError(InputError):
    """dask[distributed] (or xarray / netCDF4 for the results) is not installed."""


def _distributed():
    try:
        import distributed
    except ImportError as e:
        raise DistributedMissingError(f"ensembles run on Dask, which is not installed ({e}); install the optional "
                                      f"extra: {INSTALL_HINT} (or run in this process with workers=0)") from None
    return distributed


def _check_results_deps() -> None:
    for name in ("xarray", "netCDF4"):
        try:
            __import__(name)
        except ImportError as e:
            raise DistributedMissingError(f"ensemble results need {name} ({e}); install the optional extra: "
                                          f"{INSTALL_HINT}") from None


def default_workers() -> int:
    """The number of cores this process may use."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        return os.cpu_count() or 1


# --------------------------------------------------------------------------------------------
# the task function (runs in the worker)
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class SampleTask:
    """What a worker needs for one sample: its index, inputs and scene, the base scene (and its
    key, for the per-worker model cache), what to compute and the near/far distances."""

    index: int
    values: dict[str, float]
    path: str | None
    fingerprint: str
    scene: Scene
    base: Scene
    base_key: str
    compute: str
    near: float
    far: float
    keep_fields: bool


@dataclass(eq=False)
class _Base:
    """Per process: the base model of the ensemble being run, its distances, the first matrix its
    initializer factorizes (the seed of the shared solver's ordering) and whether the solver
    holds the ordering of that seed now."""

    model: Any
    distance: np.ndarray
    seed_matrix: Any = None
    seeded: bool = False


#: per process: the base model of the ensemble being run, by base key
_MODELS: dict[str, _Base] = {}


class _FirstMatrix(BaseException):
    """Stops the base model's initializer at its first factorization (:func:`_first_matrix`)."""


def _first_matrix(model: Any) -> Any:
    """The first matrix the initializer of ``model`` factorizes (the run stops there), or None."""
    import scipy.sparse as sps

    from ..solvers.linear import DirectSolver

    solver = getattr(model, "solver", None)
    if not isinstance(solver, DirectSolver):  # (an iterative solver keeps no ordering to share)
        return None
    got: list[Any] = []

    def capture(a: Any) -> Any:
        got.append(sps.csr_matrix(a, dtype=np.float64, copy=True))
        raise _FirstMatrix

    solver.factorize = capture
    try:
        model.initialize()
    except _FirstMatrix:
        pass
    except Exception:  # noqa: BLE001 - no seed: every sample then orders its own matrices
        return None
    finally:
        del solver.factorize
    return got[0] if got else None


def _seed(base: _Base, solver: Any) -> None:
    """Give ``solver`` the ordering of the seed matrix: a fresh analysis (pardiso phase 11, or
    SuperLU's COLAMD) of it, and one solve (the residual that later reuses are checked against)."""
    a = base.seed_matrix
    solver.reset()
    solver.factorize(a)(a @ np.ones(a.shape[1]))
    base.seeded = True


def _base_model(task: SampleTask, mdg: Any) -> _Base:
    hit = _MODELS.get(task.base_key)
    if hit is None:
        from ..model import build

        _MODELS.clear()  # one ensemble at a time per process
        model = build(task.base, mdg=mdg) if mdg is not None else build(task.base)
        hit = _MODELS[task.base_key] = _Base(model, fracture_distance(model.mdg), _first_matrix(model))
    return hit


def _one_line(e: BaseException) -> str:
    return " ".join(str(e).split()) or type(e).__name__


def run_sample(task: SampleTask, mdg: Any = None) -> SampleRecord:
    """Initialize (and with ``compute = "run"`` run forward) one sample; never raises: a failure
    is recorded in the returned :class:`SampleRecord` (module docstring). ``mdg``: the base
    scene's grid (scattered by the client), None to mesh it here."""
    t0, c0 = time.perf_counter(), time.process_time()
    rec = SampleRecord(task.index, dict(task.values), task.path, task.fingerprint)
    try:
        entry = _base_model(task, mdg)
        base, dist = entry.model, entry.distance
        rec.rebuild = base.rebuild_for(task.scene)
        shared = rec.rebuild in ("none", "reuse") and entry.seed_matrix is not None
        model = base.with_scene(task.scene, reset_solver=not shared)
        if model.mdg is not base.mdg:
            dist = fracture_distance(model.mdg)
        if shared:  # every sample starts from the seed's ordering (module docstring)
            if not entry.seeded:
                _seed(entry, model.solver)
            analyses = model.solver.stats.analyses
            entry.seeded = False  # (until the initializer returns without a new analysis)
            init = model.initialize()
            entry.seeded = model.solver.stats.analyses == analyses
        else:
            init = model.initialize()
        rec.converged, rec.stop_reason = bool(init.converged), str(init.stop_reason)
        rec.scalars, rec.arrays = sample_outputs(model, init, near=task.near, far=task.far, distance=dist,
                                                 keep_fields=task.keep_fields)
    except Exception as e:  # noqa: BLE001 - every failure is a result of the sample
        rec.error_type, rec.error_message = type(e).__name__, _one_line(e)
        rec.stop_reason = rec.stop_reason or f"error: {type(e).__name__}"
        rec.seconds, rec.cpu_seconds = time.perf_counter() - t0, time.process_time() - c0
        return rec
    if task.compute == "run":
        rec.run_completed = False
        if not rec.converged:
            rec.error_message = "the forward run was skipped: the initializer did not converge"
        else:
            try:
                run = model.run(init.reference)
                scalars, arrays = run_outputs(model, run, keep_fields=task.keep_fields)
                rec.scalars.update(scalars)
                rec.arrays.update(arrays)
                rec.run_completed = True
            except Exception as e:  # noqa: BLE001
                rec.error_type, rec.error_message = type(e).__name__, f"forward run: {_one_line(e)}"
    rec.ok = rec.converged and not rec.error_type and (task.compute != "run" or bool(rec.run_completed))
    rec.seconds, rec.cpu_seconds = time.perf_counter() - t0, time.process_time() - c0
    return rec


# --------------------------------------------------------------------------------------------
# execution
# --------------------------------------------------------------------------------------------
def _serial(tasks: Iterable[SampleTask], mdg: Any, on_record: Callable[[SampleRecord], None]) -> None:
    for task in tasks:
        on_record(run_sample(task, mdg))


def _on_dask(tasks: list[SampleTask], mdg: Any, on_record: Callable[[SampleRecord], None], *,
             workers: int | None, scheduler: str | None) -> int:
    """Run ``tasks`` on a local process cluster of ``workers`` or on the cluster at ``scheduler``;
    returns the number of workers."""
    distributed = _distributed()
    cluster = None
    if scheduler is not None:
        try:
            client = distributed.Client(scheduler, timeout="10s")
        except (OSError, TimeoutError, ValueError) as e:
            raise InputError(f"cannot connect to the Dask scheduler at {scheduler!r}: {_one_line(e)}") from None
    else:
        import dask

        with dask.config.set(WORKER_CONFIG):  # (the nannies pass this configuration to their workers)
            cluster = distributed.LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                                               dashboard_address=":0", silence_logs=logging.ERROR,
                                               env=dict(WORKER_ENV))
        client = distributed.Client(cluster)
    try:
        n_workers = len(client.scheduler_info().get("workers", {}))
        if n_workers == 0:
            warnings.warn(f"the Dask scheduler at {scheduler} has no workers yet: the samples wait for them",
                          RuntimeWarning, stacklevel=3)
        grid = client.scatter(mdg, broadcast=True, hash=False) if mdg is not None else None
        futures = {client.submit(run_sample, t, grid, pure=False): t for t in tasks}
        for fut in distributed.as_completed(futures):
            task = futures.pop(fut)
            if fut.status == "finished":
                rec = fut.result()
            else:  # the task did not return (a worker died, a cancelled future): not cached, retried later
                exc = fut.exception()
                rec = SampleRecord(task.index, dict(task.values), task.path, task.fingerprint,
                                   error_type=type(exc).__name__, error_message=_one_line(exc),
                                   stop_reason=f"error: {type(exc).__name__}", cacheable=False)
            fut.release()
            on_record(rec)
        return n_workers
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


def base_scene(scene: Scene) -> Scene:
    """``scene`` without its ``[ensemble]`` table (what every sample varies)."""
    import dataclasses

    raw = dict(scene._raw) if scene._raw is not None else scene.to_dict()
    raw.pop("ensemble", None)
    return dataclasses.replace(scene, ensemble=None, _raw=raw)


def run_ensemble(scene: Scene | str | os.PathLike[str], *, workers: int | None = None, scheduler: str | None = None,
                 out: str | os.PathLike[str] | None = None, samples: int | None = None,
                 progress: Callable[[SampleRecord, int, int], None] | None = None) -> EnsembleResult:
    """:func:`refstate_dfm.ensemble` (see its docstring)."""
    from ..meshing import build_grid

    t_start = time.perf_counter()
    if not isinstance(scene, Scene):
        scene = load_scene(scene)
    spec: EnsembleSpec | None = scene.ensemble
    if spec is None:
        raise SceneError(f"{scene.path or 'the scene'}: no [ensemble] table (what to sample: "
                         f"[ensemble] samples, seed, sampler and [ensemble.parameters])", key="ensemble")
    if samples is not None:
        spec = spec.with_samples(samples)
    if workers is not None and scheduler is not None:
        raise InputError("give either workers (a local cluster) or scheduler (an existing one), not both")
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, (int, np.integer)) or workers < 0):
        raise InputError(f"workers must be an integer >= 0 (0: in this process), got {workers!r}")
    if workers is None and scheduler is None:
        workers = default_workers()
    _check_results_deps()
    if workers != 0 or scheduler is not None:
        _distributed()  # before any work: a clear error when Dask is missing
    out_dir = Path(out).expanduser().absolute() if out is not None else None
    if out_dir is not None and out_dir.exists() and not out_dir.is_dir():
        raise InputError(f"out: {out_dir} exists and is not a directory")
    timings: dict[str, float] = {}

    t0 = time.perf_counter()
    table: SampleTable = draw(spec)  # (a Saltelli design has samples (D + 2) rows)
    base = base_scene(scene)
    mdg, _ = build_grid(base, quiet=True)
    near, far = spec.distances(base.domain.box)
    dist = fracture_distance(mdg)
    base_key = scene_fingerprint(base, "base", CACHE_FORMAT)
    cache_dir = out_dir / "samples" if out_dir is not None else None
    n = len(table)
    records: list[SampleRecord | None] = [None] * n
    tasks: list[SampleTask] = []
    for i in range(n):
        values, path = table.sample(i), table.paths[i]
        try:
            sc = sample_scene(base, spec, values, path)
        except SceneError as e:  # an invalid sampled value: a failed sample, named
            message = _one_line(e).replace("(set by an override)", "(the sampled value)")
            records[i] = SampleRecord(i, values, path, "", error_type=type(e).__name__, error_message=message,
                                      stop_reason="invalid input", cacheable=False)
            continue
        fp = scene_fingerprint(sc, spec.compute, CACHE_FORMAT, __version__)
        cached = load_record(cache_dir, i, fp) if cache_dir is not None else None
        if cached is not None:
            records[i] = cached
            continue
        tasks.append(SampleTask(i, values, path, fp, sc, base, base_key, spec.compute, near, far,
                                not spec.geometry_varies))
    timings["prepare"] = time.perf_counter() - t0
    n_cached = sum(1 for r in records if r is not None and r.cached)
    done = [n - len(tasks)]

    def on_record(rec: SampleRecord) -> None:
        records[rec.index] = rec
        if cache_dir is not None and rec.cacheable:
            save_record(rec, cache_dir)
        done[0] += 1
        if progress is not None:
            progress(rec, done[0], n)

    t0 = time.perf_counter()
    if workers == 0 and scheduler is None:
        _serial(tasks, mdg, on_record)
        n_workers = 0
    elif not tasks:  # everything cached (or invalid): no cluster needed
        n_workers = 0
    else:
        n_workers = _on_dask(tasks, mdg, on_record, workers=workers, scheduler=scheduler)
    timings["samples"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    final = [r for r in records if r is not None]
    assert len(final) == n, "every sample has a record"
    ds = build_dataset(table, final, mdg, base, spec, near=near, far=far, distance=dist)
    timings["dataset"] = time.perf_counter() - t0
    result = EnsembleResult(dataset=ds, spec=spec, samples=table, records=final, seconds=0.0,
                            computed=len(tasks), cached=n_cached, workers=n_workers, scheduler=scheduler,
                            out=out_dir, timings=timings)
    extra = []
    if spec.sensitivity is not None:
        extra = _sensitivity(result, table, spec)
    result.seconds = time.perf_counter() - t_start
    if out_dir is not None:
        write_outputs(result, mdg, out_dir, extra)
        result.seconds = time.perf_counter() - t_start
    return result


def _sensitivity(result: EnsembleResult, table: SampleTable, spec: EnsembleSpec) -> list[Callable[[Path], list[Path]]]:
    """The hook of ``[ensemble.sensitivity]``: Sobol' indices of the chosen scalar outputs from the
    Saltelli design (``ensemble/sensitivity.py``); returns the writers of its files."""
    from . import sensitivity

    s = spec.sensitivity
    assert s is not None and table.design is not None
    try:
        res = sensitivity.sobol_indices(list(table.design_names), table.design,
                                        scalar_outputs(result.dataset, s.outputs), second_order=s.second_order,
                                        confidence=s.confidence, num_resamples=s.num_resamples, seed=spec.seed)
    except InputError as e:  # e.g. too many failed samples: the ensemble itself stands
        result.timings["sensitivity_failed"] = 1.0
        result.dataset.attrs["sensitivity_error"] = _one_line(e)
        return []
    result.sensitivity = res

    def write(d: Path) -> list[Path]:
        (d / "sensitivity.md").write_text(res.table() + "\n", encoding="utf-8")
        res.to_dataset().to_netcdf(d / "sensitivity.nc", engine="netcdf4")
        return [d / "sensitivity.md", d / "sensitivity.nc", res.bar_chart(d / "sensitivity.png")]

    return [write]
