"""The meshing stage: scene -> cleaned network -> gmsh triangle mesh -> split mixed-dimensional grid.

:func:`build_grid` is the glue used by the CLI and by model construction. The heavy modules
(gmsh) are imported when it is called, not when :mod:`refstate_dfm` is imported.
"""
from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .scene import Scene

__all__ = ["MeshReport", "scene_segments", "scene_segment_columns", "build_grid", "MESH_KEYS"]

#: the keys of the ``mesh`` block of summary.json (DESIGN §7)
MESH_KEYS = ("matrix_cells", "fracture_cells", "interface_cells", "intersections", "min_angle_deg")


@dataclass(frozen=True)
class MeshReport:
    """What the meshing stage did: cleaning report, timings (s) and grid counts."""

    cleaning: Any  # geometry.cleanup.CleaningReport
    timings: dict[str, float]
    grid: dict[str, Any]  # MixedDimensionalGrid.summary()
    network: Any = field(repr=False)  # the cleaned geometry.cleanup.Network
    source: str  # "file", "segments" or "none"

    def summary(self) -> dict[str, Any]:
        """The ``mesh`` block of summary.json plus the grid and cleaning counts."""
        out = dict(self.grid)
        cleaning = self.cleaning.to_dict() if self.cleaning is not None else {}
        for key, name in _CLEANING_COUNTS.items():
            out.setdefault(key, cleaning.get(name))
        out["network_source"] = self.source
        return out


#: summary key -> CleaningReport key (the full report is summary.json's ``cleaning`` block)
_CLEANING_COUNTS = {
    "network_points": "points",
    "network_edges": "edges",
    "network_crossings": "crossings",
    "merged_points": "merged_points",
    "snapped_endpoints": "snapped_endpoints",
    "clipped_segments": "clipped_segments",
    "dropped_outside": "dropped_outside",
}


def scene_segments(scene: Scene) -> tuple[np.ndarray, str]:
    """The raw fracture segments of a scene as an ``(N, 4)`` array, and where they came from.

    A box row in the CSV is ignored: the scene's ``domain.box`` always decides the domain.
    """
    fr = scene.fractures
    if fr.file is not None:
        from .geometry.network import read_network_csv

        _csv_box, segments = read_network_csv(fr.file)
        return np.asarray(segments, dtype=float).reshape(-1, 4), "file"
    if fr.segments:
        return np.asarray(fr.segments, dtype=float).reshape(-1, 4), "segments"
    return np.zeros((0, 4)), "none"


def scene_segment_columns(scene: Scene) -> dict[str, np.ndarray]:
    """The named per-segment columns of the scene's fracture file (``{}`` without a header
    line or for inline segments); see :mod:`refstate_dfm.geometry.network`."""
    fr = scene.fractures
    if fr.file is None:
        return {}
    from .geometry.network import read_network_table

    return read_network_table(fr.file)[2]


def build_grid(scene: Scene, *, quiet: bool = True,
               on_stage: Callable[[str], None] | None = None,
               size_at: Callable[[np.ndarray], np.ndarray] | None = None) -> tuple[Any, MeshReport]:
    """Clean the scene's network, mesh it with gmsh and build the split grid.

    Returns ``(mdg, report)``. ``quiet`` silences gmsh; ``on_stage(name)`` is called before each
    stage (``"clean"``, ``"mesh"``, ``"grid"``) for progress displays. The mesh sizes are the
    scene's ``[mesh]`` table (``h_fracture``, ``h_far``, ``tip_refinement``,
    ``intersection_refinement``); ``size_at(points (n, 2)) -> sizes (n,)`` (m) is an extra size
    field combined with them by min (:func:`refstate_dfm.geometry.mesher.mesh_network`). Raises
    the errors of the stages (``NetworkError``, ``MeshError``, ``GridError``), each naming what
    is wrong.
    """
    from .geometry.cleanup import clean_network
    from .geometry.mesher import mesh_network
    from .grids.mdgrid import build_mdgrid

    box = tuple(float(v) for v in scene.domain.box)
    timings: dict[str, float] = {}
    t_start = time.perf_counter()

    def stage(name: str) -> float:
        if on_stage is not None:
            on_stage(name)
        return time.perf_counter()

    t0 = stage("clean")
    segments, source = scene_segments(scene)
    network, cleaning = clean_network(segments, box, scene.fractures.tolerance)
    timings["clean"] = time.perf_counter() - t0

    t0 = stage("mesh")
    msh = scene.mesh
    trimesh = mesh_network(network, box, msh.h_fracture, msh.h_far, quiet=quiet,
                           tip_refinement=_refinement(getattr(msh, "tip_refinement", None)),
                           intersection_refinement=_refinement(getattr(msh, "intersection_refinement", None)),
                           size_at=size_at)
    timings["mesh"] = time.perf_counter() - t0

    t0 = stage("grid")
    fseg = merges = None
    if network.edge_segment is not None:  # provenance: input segment of each fracture cell
        fseg = np.asarray(network.edge_segment)[np.asarray(trimesh.fracture_network_edge, dtype=np.int64)]
        merges = network.segment_merges
    mdg = build_mdgrid(trimesh, box, fracture_segment=fseg, segment_merges=merges)
    timings["grid"] = time.perf_counter() - t0
    timings["total"] = time.perf_counter() - t_start

    report = MeshReport(cleaning=cleaning, timings=timings, grid=mdg.summary(),
                        network=network, source=source)
    return mdg, report


def _refinement(value: float | None) -> float | None:
    """A ``[mesh]`` refinement ratio; 1 (or None) is no refinement."""
    return None if value is None or float(value) >= 1.0 else float(value)
