"""Nested start of the first fixed-point step (``initialization.coarse_predictor``, issue 19).

The first step from the stress-free state sets nearly every contact state of X0, and Newton
finds them in a cascade (slip moving load to its neighbours; docs/initialization.md). With
``coarse_predictor = f`` the step is solved first on the scene meshed ``f`` times coarser
(``Model.coarsened``); its contact tractions and displacement jumps, carried to this mesh's
fracture cells (``Model.transferred``: the nearest cell of the same fracture), start this
mesh's first step. The laws being piecewise linear in the jumps, that start decides the
branches of the first linearization; the converged step, and X0, are those of the plain start
to the Newton tolerance. Everything else of the step is unchanged. If the coarse mesh or its
step fails, the step starts as without it and the failure is recorded (``CoarseStart.failure``).
"""
from __future__ import annotations

import gc
import logging
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from ..errors import RefstateError
from ..scene import SceneError
from ..solvers.newton import NewtonResult

log = logging.getLogger(__name__)

#: scaled-residual tolerance of the coarse step (a start needs its branches, not its digits)
COARSE_TOLERANCE = 1e-5


@dataclass
class CoarseStart:
    """What the nested start cost and gave (``InitResult.coarse_start``, ``summary.json``)."""

    factor: float
    matrix_cells: int = 0
    fracture_cells: int = 0
    newton_iterations: int = 0
    factorizations: int = 0
    seconds_build: float = 0.0  # meshing and discretizing the coarse model
    seconds_step: float = 0.0  # its first step
    failure: str | None = None  # why there is no coarse start (the step then starts plainly)

    @property
    def seconds(self) -> float:
        return self.seconds_build + self.seconds_step

    def to_dict(self) -> dict:
        return {"factor": self.factor, "matrix_cells": self.matrix_cells, "fracture_cells": self.fracture_cells,
                "newton_iterations": self.newton_iterations, "factorizations": self.factorizations,
                "seconds_build": self.seconds_build, "seconds_step": self.seconds_step,
                "seconds": self.seconds, "failure": self.failure}


def coarse_start(model, factor: float, first_step: Callable[[object], NewtonResult],
                 guess: np.ndarray) -> tuple[np.ndarray | None, CoarseStart]:
    """The start of ``model``'s first step from that step on the coarser mesh.

    ``first_step(m)`` solves the first fixed-point step of model ``m`` (the initializer's own,
    with ``model``'s predictor settings);
    ``guess`` is ``model``'s plain start, whose contact unknowns the coarse solution replaces.
    Returns ``(None, record)`` when the coarse model or its step fails (named in the record)."""
    rec = CoarseStart(factor=float(factor))
    t0 = time.perf_counter()
    try:
        coarse = model.coarsened(factor)
    except SceneError:  # no scene mesh to coarsen (a model built from a given grid): bad input
        raise
    except RefstateError as e:  # a scene that cannot be meshed coarser: start plainly
        rec.failure = f"coarse mesh: {e}"
        rec.seconds_build = time.perf_counter() - t0
        log.warning("initialization.coarse_predictor: %s; the first step starts without it", rec.failure)
        return None, rec
    rec.seconds_build = time.perf_counter() - t0
    rec.matrix_cells, rec.fracture_cells = coarse.mdg.matrix.num_cells, coarse.mdg.fracture.num_cells
    t1 = time.perf_counter()
    stats0 = _factorizations(coarse)
    res = None
    try:
        res = first_step(coarse)
        rec.newton_iterations = res.iterations
    except RefstateError as e:  # Newton on the coarse mesh failed: start plainly
        rec.failure = f"coarse first step: {e}"
        rec.newton_iterations = len(getattr(e, "history", None) or [])
    rec.seconds_step = time.perf_counter() - t1
    rec.factorizations = _factorizations(coarse) - stats0
    out = None if res is None else model.transferred(guess, coarse, res.x)
    release = getattr(coarse.solver, "release", None)  # pardiso keeps its memory until told
    if callable(release):
        release()
    del coarse, res
    gc.collect()  # the coarse model's arrays (reference cycles) freed before this mesh's factorizations
    if out is None:
        log.warning("initialization.coarse_predictor: %s; the first step starts without it", rec.failure)
    return out, rec


def _factorizations(model) -> int:
    return int(getattr(getattr(model.solver, "stats", None), "factorizations", 0))
