"""The 2D cell grid: triangles, their edges (faces) and nodes, with orientation signs.

Conventions (used by every discretization; tested in ``tests/test_grid.py``):

* ``face_nodes[f] = (a, b)``; the face normal ``face_normals[f]`` is the right-hand normal of
  the direction a -> b, scaled by the face length. It points *out of* ``face_cells[f, 0]`` and
  *into* ``face_cells[f, 1]`` (``-1`` where the face has a single cell, i.e. on the boundary).
* ``cell_faces[c, j]`` is the face of edge ``(cell_nodes[c, j], cell_nodes[c, (j+1) % 3])`` and
  ``cell_face_signs[c, j]`` is ``+1`` when the face normal points out of ``c``, else ``-1``.
* Cells are counter-clockwise triangles.
* ``div = grid.divergence()`` (cells x faces, entries ``cell_face_signs``) maps face integrals
  of a normal flux to the net outflow of each cell.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sps

from ..errors import InputError


class GridError(InputError):
    """A grid cannot be built from the given cells (degenerate or non-manifold input)."""


@dataclass(frozen=True, eq=False)
class Grid:
    """A 2D triangle grid with face-node and cell-face topology (all arrays read-only)."""

    nodes: np.ndarray  # (Nn, 2)
    cell_nodes: np.ndarray  # (Nc, 3) counter-clockwise
    face_nodes: np.ndarray  # (Nf, 2)
    face_cells: np.ndarray  # (Nf, 2), -1 where absent
    cell_faces: np.ndarray  # (Nc, 3)
    cell_face_signs: np.ndarray  # (Nc, 3) +-1
    face_normals: np.ndarray = field(init=False)  # (Nf, 2), length-scaled
    face_areas: np.ndarray = field(init=False)  # (Nf,)
    face_centers: np.ndarray = field(init=False)  # (Nf, 2)
    cell_volumes: np.ndarray = field(init=False)  # (Nc,)
    cell_centers: np.ndarray = field(init=False)  # (Nc, 2)

    def __post_init__(self) -> None:
        x = self.nodes
        a, b = x[self.face_nodes[:, 0]], x[self.face_nodes[:, 1]]
        d = b - a
        normals = np.column_stack([d[:, 1], -d[:, 0]])
        p = x[self.cell_nodes]
        e1, e2 = p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]
        vol = 0.5 * (e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0])
        derived = {
            "face_normals": normals,
            "face_areas": np.hypot(d[:, 0], d[:, 1]),
            "face_centers": 0.5 * (a + b),
            "cell_volumes": vol,
            "cell_centers": p.mean(axis=1),
        }
        for name, value in derived.items():
            object.__setattr__(self, name, value)
        for name in ("nodes", "cell_nodes", "face_nodes", "face_cells", "cell_faces",
                     "cell_face_signs", *derived):
            getattr(self, name).setflags(write=False)

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_cells(
        cls,
        nodes: np.ndarray,
        cell_nodes: np.ndarray,
        unpaired: np.ndarray | None = None,
        min_area: float = 0.0,
    ) -> Grid:
        """Build the grid of triangles ``cell_nodes`` over ``nodes``.

        Clockwise triangles are reoriented. ``unpaired`` (Nc, 3) bool marks half-edges (edge j
        of cell c) that must become a face of their own even when another cell shares the same
        node pair: this is how fracture faces are split when their nodes are not.
        Raises :class:`GridError` naming the cells that are degenerate (area <= ``min_area``)
        or the node pairs shared by more than two cells.
        """
        nodes = np.ascontiguousarray(nodes, dtype=float)[:, :2]
        cn = np.array(cell_nodes, dtype=np.int64, copy=True)
        if cn.ndim != 2 or cn.shape[1] != 3:
            raise GridError(f"cells must be triangles, got array of shape {cn.shape}")
        p = nodes[cn]
        e1, e2 = p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]
        area = 0.5 * (e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0])
        scale = max(float(np.ptp(nodes, axis=0).max()) if len(nodes) else 1.0, 1e-300)
        bad = np.flatnonzero(np.abs(area) <= max(min_area, 1e-14 * scale**2))
        if bad.size:
            raise GridError(f"degenerate (zero-area) cells: {bad[:20].tolist()}"
                            + (" ..." if bad.size > 20 else ""))
        cw = area < 0
        cn[cw] = cn[cw][:, [0, 2, 1]]
        if unpaired is not None:
            unpaired = np.array(unpaired, dtype=bool, copy=True)
            unpaired[cw] = unpaired[cw][:, [2, 1, 0]]  # edges (0,1),(1,2),(2,0) -> (0,2),(2,1),(1,0)

        nc = cn.shape[0]
        a = cn.ravel()
        b = np.roll(cn, -1, axis=1).ravel()
        lo, hi = np.minimum(a, b), np.maximum(a, b)
        # One int64 key per node pair; unpaired half-edges get keys beyond every pair.
        nn = max(int(nodes.shape[0]), 1)
        keys = lo * nn + hi
        if unpaired is not None:
            up = unpaired.ravel()
            keys[up] = nn * nn + np.arange(int(up.sum()))
        uniq, inverse, counts = np.unique(keys, return_inverse=True, return_counts=True)
        inverse = inverse.ravel()
        if np.any(counts > 2):
            over = uniq[counts > 2][:10]
            pairs = np.column_stack([over // nn, over % nn]).tolist()
            raise GridError(f"non-manifold mesh: node pairs shared by more than two cells: {pairs}")
        nf = uniq.shape[0]
        # First half-edge (in cell order) of each face defines its orientation.
        order = np.argsort(inverse, kind="stable")
        first = np.ones(3 * nc, dtype=bool)
        sorted_faces = inverse[order]
        first[order[1:][sorted_faces[1:] == sorted_faces[:-1]]] = False
        he_cell = np.repeat(np.arange(nc), 3)
        face_nodes = np.empty((nf, 2), dtype=np.int64)
        face_cells = np.full((nf, 2), -1, dtype=np.int64)
        face_nodes[inverse[first]] = np.column_stack([a[first], b[first]])
        face_cells[inverse[first], 0] = he_cell[first]
        second = ~first
        if np.any(a[second] != face_nodes[inverse[second], 1]):
            raise GridError("overlapping or inverted cells: two cells traverse a shared edge in the same direction")
        face_cells[inverse[second], 1] = he_cell[second]
        signs = np.where(first, 1, -1).reshape(nc, 3)
        return cls(nodes=nodes, cell_nodes=cn, face_nodes=face_nodes, face_cells=face_cells,
                   cell_faces=inverse.reshape(nc, 3), cell_face_signs=signs)

    # ------------------------------------------------------------------ sizes and masks
    @property
    def num_cells(self) -> int:
        return self.cell_nodes.shape[0]

    @property
    def num_faces(self) -> int:
        return self.face_nodes.shape[0]

    @property
    def num_nodes(self) -> int:
        return self.nodes.shape[0]

    @property
    def boundary_faces(self) -> np.ndarray:
        """Mask of faces with a single cell (outer boundary and fracture walls)."""
        return self.face_cells[:, 1] < 0

    # ------------------------------------------------------------------ operators
    def cell_face_matrix(self) -> sps.csr_matrix:
        """Faces x cells matrix with the outward signs (PorePy's ``cell_faces``)."""
        nc = self.num_cells
        return sps.csr_matrix(
            (self.cell_face_signs.ravel().astype(float),
             (self.cell_faces.ravel(), np.repeat(np.arange(nc), 3))),
            shape=(self.num_faces, nc))

    def divergence(self, dim: int = 1) -> sps.csr_matrix:
        """Cells x faces divergence of face-integrated normal quantities (``dim`` components)."""
        div = self.cell_face_matrix().T.tocsr()
        return div if dim == 1 else sps.kron(div, sps.eye(dim), format="csr")

    def face_node_matrix(self) -> sps.csr_matrix:
        """Faces x nodes incidence (1 where the node belongs to the face)."""
        nf = self.num_faces
        return sps.csr_matrix((np.ones(2 * nf), (np.repeat(np.arange(nf), 2), self.face_nodes.ravel())),
                              shape=(nf, self.num_nodes))

    def cell_node_matrix(self) -> sps.csr_matrix:
        """Cells x nodes incidence."""
        nc = self.num_cells
        return sps.csr_matrix((np.ones(3 * nc), (np.repeat(np.arange(nc), 3), self.cell_nodes.ravel())),
                              shape=(nc, self.num_nodes))

    def min_angle_deg(self) -> float:
        """Smallest interior angle over all triangles, in degrees."""
        return float(np.degrees(self.cell_angles().min())) if self.num_cells else 180.0

    def cell_angles(self) -> np.ndarray:
        """Interior angles (Nc, 3) in radians, angle j at node ``cell_nodes[:, j]``."""
        p = self.nodes[self.cell_nodes]
        u = np.roll(p, -1, axis=1) - p
        v = np.roll(p, 1, axis=1) - p
        cos = np.einsum("ijk,ijk->ij", u, v) / (np.linalg.norm(u, axis=2) * np.linalg.norm(v, axis=2))
        return np.arccos(np.clip(cos, -1.0, 1.0))
