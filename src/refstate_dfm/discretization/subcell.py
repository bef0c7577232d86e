"""Subcell machinery shared by MPFA and MPSA: subcells, subfaces, interaction regions.

A *subcell* is a cell restricted to one of its nodes, ``sc = 3 * cell + k`` for the node
``cell_nodes[cell, k]``. A *subface* is half a face, ``sf = 2 * face + k`` for the node
``face_nodes[face, k]``; its normal is half the face normal. The *interaction region* of a node
holds every subcell and subface at that node. Because the grid is already split at fractures,
the two walls of a fracture belong to different regions (different node copies), and wall faces
are ordinary boundary faces.

Regions are grouped in :class:`RegionBatch` es of equal shape (same number of subcells and
subfaces), so local systems are assembled as stacked dense arrays and solved with one batched
``numpy.linalg`` call per batch: no Python loop over nodes or cells.

Continuity points (Nordbotten 2014): interior subfaces use ``x_f + eta (x_v - x_f)`` with
``eta = 1/3`` on simplices; boundary subfaces use the face midpoint (``eta = 0``).
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np
import scipy.sparse as sps

from ..grids.grid import Grid


@dataclass(frozen=True, eq=False)
class RegionBatch:
    """Interaction regions of equal size, stacked.

    ``subcells[g, i]`` / ``subfaces[g, j]`` are global ids of region ``g``; ``incidence[g, j, s]``
    is the local subcell index of side ``s`` (0: ``face_cells[:, 0]``, 1: the other) of local
    subface ``j``, ``-1`` for a boundary subface's missing side.
    """

    nodes: np.ndarray  # (G,)
    subcells: np.ndarray  # (G, nsc)
    subfaces: np.ndarray  # (G, nsf)
    incidence: np.ndarray  # (G, nsf, 2)

    @property
    def size(self) -> int:
        return self.nodes.shape[0]

    @property
    def num_subcells(self) -> int:
        return self.subcells.shape[1]

    @property
    def num_subfaces(self) -> int:
        return self.subfaces.shape[1]


@dataclass(frozen=True, eq=False)
class SubcellTopology:
    """Subcells, subfaces and interaction regions of a triangle grid."""

    grid: Grid
    eta: float = 1.0 / 3.0

    # ---------------------------------------------------------------- subcells
    @cached_property
    def subcell_cell(self) -> np.ndarray:
        return np.repeat(np.arange(self.grid.num_cells), 3)

    @cached_property
    def subcell_node(self) -> np.ndarray:
        return self.grid.cell_nodes.ravel()

    @cached_property
    def subcell_volume(self) -> np.ndarray:
        """A third of the cell area (the weight of the subcell in region averages)."""
        return self.grid.cell_volumes[self.subcell_cell] / 3.0

    # ---------------------------------------------------------------- subfaces
    @cached_property
    def subface_face(self) -> np.ndarray:
        return np.repeat(np.arange(self.grid.num_faces), 2)

    @cached_property
    def subface_node(self) -> np.ndarray:
        return self.grid.face_nodes.ravel()

    @cached_property
    def subface_normal(self) -> np.ndarray:
        """Half the face normal (Nsf, 2), oriented like the face."""
        return 0.5 * self.grid.face_normals[self.subface_face]

    @cached_property
    def subface_is_boundary(self) -> np.ndarray:
        return self.grid.boundary_faces[self.subface_face]

    @cached_property
    def subface_subcells(self) -> np.ndarray:
        """(Nsf, 2) subcell on each side of a subface (side 0 = ``face_cells[:, 0]``), -1 if none."""
        g = self.grid
        cells = g.face_cells[self.subface_face]  # (Nsf, 2)
        node = self.subface_node
        out = np.full(cells.shape, -1, dtype=np.int64)
        for s in (0, 1):
            has = cells[:, s] >= 0
            c = cells[has, s]
            k = np.argmax(g.cell_nodes[c] == node[has, None], axis=1)
            out[has, s] = 3 * c + k
        return out

    @cached_property
    def continuity_points(self) -> np.ndarray:
        """(Nsf, 2) points where continuity is imposed (eta on interior, 0 on boundary)."""
        g = self.grid
        xf = g.face_centers[self.subface_face]
        xv = g.nodes[self.subface_node]
        eta = np.where(self.subface_is_boundary, 0.0, self.eta)[:, None]
        return xf + eta * (xv - xf)

    # ---------------------------------------------------------------- regions
    @cached_property
    def subcell_local(self) -> np.ndarray:
        """Position of each subcell within its region's ``subcells`` row."""
        return _local_positions(self.subcell_node, self.grid.num_nodes)

    @cached_property
    def subface_local(self) -> np.ndarray:
        return _local_positions(self.subface_node, self.grid.num_nodes)

    @cached_property
    def batches(self) -> tuple[RegionBatch, ...]:
        """Interaction regions grouped by (number of subcells, number of subfaces)."""
        nn = self.grid.num_nodes
        sc_order = np.argsort(self.subcell_node, kind="stable")
        sf_order = np.argsort(self.subface_node, kind="stable")
        nsc = np.bincount(self.subcell_node, minlength=nn)
        nsf = np.bincount(self.subface_node, minlength=nn)
        sc_ptr = np.concatenate([[0], np.cumsum(nsc)])
        sf_ptr = np.concatenate([[0], np.cumsum(nsf)])
        used = nsc > 0
        sig = np.column_stack([nsc, nsf])[used]
        nodes_used = np.flatnonzero(used)
        out = []
        for a, b in np.unique(sig, axis=0):
            nodes = nodes_used[(sig[:, 0] == a) & (sig[:, 1] == b)]
            subcells = sc_order[sc_ptr[nodes][:, None] + np.arange(a)]
            subfaces = sf_order[sf_ptr[nodes][:, None] + np.arange(b)]
            inc = self.subface_subcells[subfaces]  # (G, b, 2) global subcell ids
            local = np.where(inc >= 0, self.subcell_local[np.maximum(inc, 0)], -1)
            out.append(RegionBatch(nodes=nodes, subcells=subcells, subfaces=subfaces, incidence=local))
        return tuple(out)

    # ---------------------------------------------------------------- maps
    def subface_to_face(self, dim: int = 1) -> sps.csr_matrix:
        """Faces x subfaces summation (per component if ``dim`` > 1)."""
        nsf = 2 * self.grid.num_faces
        m = sps.csr_matrix((np.ones(nsf), (self.subface_face, np.arange(nsf))),
                           shape=(self.grid.num_faces, nsf))
        return m if dim == 1 else sps.kron(m, sps.eye(dim), format="csr")


def _local_positions(keys: np.ndarray, num_keys: int) -> np.ndarray:
    """Rank of each entry among the entries with the same key (stable order)."""
    order = np.argsort(keys, kind="stable")
    counts = np.bincount(keys, minlength=num_keys)
    start = np.concatenate([[0], np.cumsum(counts)])[:-1]
    pos = np.empty(keys.size, dtype=np.int64)
    pos[order] = np.arange(keys.size) - np.repeat(start, counts)
    return pos


def scatter_blocks(rows: np.ndarray, cols: np.ndarray, values: np.ndarray,
                   shape: tuple[int, int]) -> sps.csr_matrix:
    """Assemble stacked dense blocks ``values[g]`` (r x c) at ``rows[g] x cols[g]`` into CSR.

    Duplicate entries are summed (deterministically, in input order).
    """
    g, r, c = values.shape
    ri = np.broadcast_to(rows[:, :, None], (g, r, c)).ravel()
    ci = np.broadcast_to(cols[:, None, :], (g, r, c)).ravel()
    v = values.ravel()
    keep = (ri >= 0) & (ci >= 0) & (v != 0)
    m = sps.coo_matrix((v[keep], (ri[keep], ci[keep])), shape=shape).tocsr()
    m.sum_duplicates()
    return m
