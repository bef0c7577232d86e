"""VTU output of the mixed-dimensional grid with meshio (points get z = 0 for ParaView)."""
from __future__ import annotations

import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import meshio
import numpy as np

__all__ = ["write_mdgrid", "append_cell_data"]


def _points3(nodes: np.ndarray) -> np.ndarray:
    nodes = np.asarray(nodes, dtype=float)
    return np.column_stack([nodes[:, :2], np.zeros(nodes.shape[0])])


def _cell_arrays(data: Mapping[str, Any] | None, n: int, what: str) -> dict[str, list[np.ndarray]]:
    """meshio cell data; 2-component vectors are padded to 3 so ParaView shows them as vectors."""
    out: dict[str, list[np.ndarray]] = {}
    for name, values in (data or {}).items():
        arr = np.asarray(values)
        if arr.shape[0] != n:
            raise ValueError(f"{what} cell data {name!r} has {arr.shape[0]} rows, expected {n}")
        if arr.ndim == 2 and arr.shape[1] == 2:
            arr = np.column_stack([arr, np.zeros(n, dtype=arr.dtype)])
        out[name] = [arr]
    return out


def write_mdgrid(mdg: Any, out_dir: str | os.PathLike[str],
                 cell_data: Mapping[str, Any] | None = None,
                 fracture_data: Mapping[str, Any] | None = None) -> list[Path]:
    """Write ``matrix.vtu`` (triangles; cell data ``block`` plus ``cell_data``) and, when the
    grid has fracture cells, ``fractures.vtu`` (lines; cell data ``polyline`` plus
    ``fracture_data``) into ``out_dir``. Returns the written paths."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    g = mdg.matrix
    matrix_data = {"block": np.asarray(mdg.cell_block, dtype=np.int64), **(cell_data or {})}
    matrix = meshio.Mesh(_points3(g.nodes), [("triangle", np.asarray(g.cell_nodes, dtype=np.int64))],
                         cell_data=_cell_arrays(matrix_data, g.num_cells, "matrix"))
    paths = [out / "matrix.vtu"]
    meshio.write(paths[0], matrix, file_format="vtu")
    f = mdg.fracture
    if f.num_cells:
        frac_data = {"polyline": np.asarray(f.polyline, dtype=np.int64), **(fracture_data or {})}
        lines = meshio.Mesh(_points3(f.nodes), [("line", np.asarray(f.cell_nodes, dtype=np.int64))],
                            cell_data=_cell_arrays(frac_data, f.num_cells, "fracture"))
        paths.append(out / "fractures.vtu")
        meshio.write(paths[1], lines, file_format="vtu")
    return paths


def append_cell_data(path: str | os.PathLike[str], data: Mapping[str, Any]) -> Path:
    """Add cell fields ``data`` (one value per cell, or 2-vectors) to the single-block VTU file
    ``path`` written by :func:`write_mdgrid`, and rewrite it. Raises ValueError naming the
    field whose length does not match the file's cells."""
    path = Path(path)
    mesh = meshio.read(path)
    n = sum(len(block.data) for block in mesh.cells)
    extra = _cell_arrays(data, n, path.name)
    mesh.cell_data.update(extra)
    meshio.write(path, mesh, file_format="vtu")
    return path
