"""Ensembles of reference states: what X0 is uncertain about (issue 16).

``rd.ensemble(scene, workers=2)`` samples the scene's ``[ensemble]`` table (``spec.py``: the
parameters with their distributions, load paths, sample count, seed, sampler, what to compute),
runs every sample's initializer (and forward run) on Dask (``runner.py``: a local process
cluster or any cluster by address; results cached per sample, failures recorded, identical for
any number of workers) and returns an :class:`EnsembleResult` whose ``dataset`` is the xarray
Dataset written as ``ensemble.nc`` with the statistics, VTU and figures (``results.py``).

Only numpy/scipy are imported here; Dask, xarray and netCDF4 (the optional extra
``pip install 'refstate-dfm[distributed]'``) when an ensemble runs.
"""
from __future__ import annotations

import os
from collections.abc import Callable

from .results import EnsembleResult, SampleRecord
from .sampling import SampleTable, draw, sample_scene
from .spec import EnsembleSpec, parse_ensemble

__all__ = ["ensemble", "EnsembleResult", "EnsembleSpec", "SampleRecord", "SampleTable", "draw", "sample_scene",
           "parse_ensemble"]


def ensemble(scene, *, workers: int | None = None, scheduler: str | None = None,
             out: str | os.PathLike[str] | None = None, samples: int | None = None,
             progress: Callable[[SampleRecord, int, int], None] | None = None) -> EnsembleResult:
    """Run the ensemble of ``scene``'s ``[ensemble]`` table (a :class:`~refstate_dfm.scene.Scene`
    or a scene file).

    ``workers``: Dask worker processes of a local cluster (one thread each; default: the cores
    of this machine; ``0``: no Dask, the samples run one after the other in this process);
    ``scheduler``: the address of a running Dask scheduler instead (``"tcp://host:8786"``);
    ``out``: output folder (``ensemble.nc``, ``statistics/`` VTU, figures, ``summary.json``, and
    the per-sample cache ``samples/`` that makes a rerun resume); ``samples``: overrides
    ``[ensemble] samples``; ``progress(record, done, total)``: called as each sample finishes.

    The local cluster starts its worker processes by spawning them (Dask's default), which imports
    the calling script again: a script that calls this must do so under
    ``if __name__ == "__main__":`` (notebooks and the command line need nothing).

    Returns an :class:`EnsembleResult` (``.dataset``, ``.failures``, ``.seconds``, ...). Raises
    :class:`~refstate_dfm.errors.InputError` for a scene without ``[ensemble]``, an invalid
    table or a base scene that cannot be meshed; a failing *sample* never raises.
    """
    from .runner import run_ensemble

    return run_ensemble(scene, workers=workers, scheduler=scheduler, out=out, samples=samples, progress=progress)
