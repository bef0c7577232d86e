"""The split mixed-dimensional grid: matrix, fracture cells, interface cells, intersections.

Built from a conforming triangle mesh whose fracture elements are triangle edges:

1. every fracture face is duplicated, one copy per side, each keeping its cell;
2. every node on a fracture is duplicated once per connected component of the cells around it
   (connected through unsplit faces): 1 copy at a tip, 2 along a fracture or where a fracture
   ends on the outer boundary, 3 at a T, 4 at an X;
3. the fracture cells form a 1D grid (one cell per fracture element) with a local
   (tangential, normal) frame;
4. one interface (mortar) cell per split face copy; side 1 is the copy whose outward normal is
   the fracture normal ``n``, side 2 the other. Mortar ``m < Nf`` is side 1 of fracture cell
   ``m``, mortar ``Nf + i`` is side 2 of fracture cell ``i``.

Jump: ``[u] = R (u_side2 - u_side1)``, ``R = [t; n]`` rotates global to local (tangential,
normal) components, so a positive normal jump opens the fracture.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
import scipy.sparse as sps
from scipy.sparse.csgraph import connected_components

from .grid import Grid, GridError

SIDE_NAMES = ("left", "right", "bottom", "top")
FRACTURE_WALL = 4
INTERIOR = -1


@dataclass(frozen=True, eq=False)
class FractureGrid:
    """All fracture cells (1D elements) of the network, with their connectivity.

    ``cell_nodes`` index ``nodes`` (the unsplit mesh coordinates of fracture nodes);
    ``mesh_node`` maps each fracture node to its node in the unsplit triangle mesh.
    Cell ends: ``end_node[c, 0]`` is the start (along the tangent), ``end_node[c, 1]`` the end.
    Nodes are classified by their degree (number of incident fracture cells): 1 = tip or
    boundary end, 2 = internal face between two cells, >= 3 = intersection.
    """

    nodes: np.ndarray  # (n, 2)
    mesh_node: np.ndarray  # (n,)
    cell_nodes: np.ndarray  # (Nfc, 2)
    polyline: np.ndarray  # (Nfc,)
    on_boundary: np.ndarray  # (n,) bool: node lies on the outer boundary
    #: provenance: the input segment (0-based, as in the scene's list or file) of each cell, and
    #: the pairs (a, b) of input segments merged by cleaning; None when the grid was built
    #: from a mesh without that information
    segment: np.ndarray | None = None  # (Nfc,)
    segment_merges: np.ndarray | None = None  # (k, 2)
    tangents: np.ndarray = field(init=False)
    normals: np.ndarray = field(init=False)
    cell_centers: np.ndarray = field(init=False)
    cell_volumes: np.ndarray = field(init=False)  # lengths

    def __post_init__(self) -> None:
        a, b = self.nodes[self.cell_nodes[:, 0]], self.nodes[self.cell_nodes[:, 1]]
        d = b - a
        length = np.hypot(d[:, 0], d[:, 1])
        t = d / length[:, None]
        for name, value in {"tangents": t, "normals": np.column_stack([-t[:, 1], t[:, 0]]),
                            "cell_centers": 0.5 * (a + b), "cell_volumes": length}.items():
            object.__setattr__(self, name, value)

    @property
    def num_cells(self) -> int:
        return self.cell_nodes.shape[0]

    @cached_property
    def node_degree(self) -> np.ndarray:
        return np.bincount(self.cell_nodes.ravel(), minlength=self.nodes.shape[0])

    @cached_property
    def node_cells(self) -> tuple[np.ndarray, np.ndarray]:
        """CSR (indptr, (cell, end)) of the cell ends at each node, end 0 = start, 1 = end."""
        flat = self.cell_nodes.ravel()
        order = np.argsort(flat, kind="stable")
        ptr = np.concatenate([[0], np.cumsum(self.node_degree)])
        return ptr, np.column_stack([order // 2, order % 2])

    @cached_property
    def internal_faces(self) -> np.ndarray:
        """(Nint, 3): node, cell a, cell b at nodes where exactly two fracture cells meet."""
        ptr, ends = self.node_cells
        nodes = np.flatnonzero(self.node_degree == 2)
        return np.column_stack([nodes, ends[ptr[nodes], 0], ends[ptr[nodes] + 1, 0]])

    @cached_property
    def tips(self) -> np.ndarray:
        """(Ntip, 3): node, cell, end of fracture ends inside the domain."""
        return self._single_ends(~self.on_boundary)

    @cached_property
    def boundary_ends(self) -> np.ndarray:
        """(Nb, 3): node, cell, end of fracture ends lying on the outer boundary."""
        return self._single_ends(self.on_boundary)

    def _single_ends(self, where: np.ndarray) -> np.ndarray:
        ptr, ends = self.node_cells
        nodes = np.flatnonzero((self.node_degree == 1) & where)
        return np.column_stack([nodes, ends[ptr[nodes]]]).reshape(-1, 3)

    @cached_property
    def intersections(self) -> Intersections:
        ptr, ends = self.node_cells
        nodes = np.flatnonzero(self.node_degree >= 3)
        counts = self.node_degree[nodes]
        iptr = np.concatenate([[0], np.cumsum(counts)])
        idx = np.repeat(ptr[nodes], counts) + np.arange(iptr[-1]) - np.repeat(iptr[:-1], counts)
        return Intersections(node=nodes, point=self.nodes[nodes], indptr=iptr,
                             cells=ends[idx, 0], ends=ends[idx, 1])

    def rotations(self) -> np.ndarray:
        """(Nfc, 2, 2) rotation R = [t; n] from global to local (tangential, normal)."""
        return np.stack([self.tangents, self.normals], axis=1)


@dataclass(frozen=True, eq=False)
class Intersections:
    """Fracture nodes where three or more fracture cells meet (CSR over incident cell ends)."""

    node: np.ndarray  # fracture node id
    point: np.ndarray  # (Ni, 2)
    indptr: np.ndarray  # (Ni + 1,)
    cells: np.ndarray  # fracture cells incident to each intersection
    ends: np.ndarray  # which end (0 start, 1 end) of the cell touches it

    @property
    def num(self) -> int:
        return self.node.shape[0]

    def cells_of(self, i: int) -> np.ndarray:
        return self.cells[self.indptr[i]:self.indptr[i + 1]]


@dataclass(frozen=True, eq=False)
class Interface:
    """Interface (mortar) cells: one per split matrix face copy, matching 1:1.

    With matching grids the integrated and averaged projections coincide, so one 0/1 matrix
    serves both ("int" for extensive quantities such as fluxes and forces, "avg" for
    intensive ones such as displacements and pressures).
    """

    matrix_face: np.ndarray  # (Nm,)
    matrix_cell: np.ndarray  # (Nm,)
    fracture_cell: np.ndarray  # (Nm,)
    side: np.ndarray  # (Nm,) -1 for side 1, +1 for side 2
    cell_volumes: np.ndarray  # (Nm,) face lengths
    num_matrix_faces: int
    num_fracture_cells: int

    @property
    def num_cells(self) -> int:
        return self.matrix_face.shape[0]

    def _m(self, rows: np.ndarray, nrows: int, values: np.ndarray | None = None) -> sps.csr_matrix:
        nm = self.num_cells
        v = np.ones(nm) if values is None else values
        return sps.csr_matrix((v, (rows, np.arange(nm))), shape=(nrows, nm))

    def mortar_to_matrix(self, dim: int = 1) -> sps.csr_matrix:
        """Matrix faces x mortar cells (0/1): places mortar values on their wall faces."""
        return _kron(self._m(self.matrix_face, self.num_matrix_faces), dim)

    def matrix_to_mortar(self, dim: int = 1) -> sps.csr_matrix:
        return self.mortar_to_matrix(dim).T.tocsr()

    def mortar_to_fracture(self, dim: int = 1) -> sps.csr_matrix:
        """Fracture cells x mortar cells (0/1): sums both sides onto the fracture cell."""
        return _kron(self._m(self.fracture_cell, self.num_fracture_cells), dim)

    def fracture_to_mortar(self, dim: int = 1) -> sps.csr_matrix:
        """Mortar cells x fracture cells (0/1): copies a fracture value to both sides."""
        return self.mortar_to_fracture(dim).T.tocsr()

    def sign_of_sides(self, dim: int = 1) -> sps.csr_matrix:
        return _kron(sps.diags(self.side.astype(float)).tocsr(), dim)

    def jump(self, rotations: np.ndarray) -> sps.csr_matrix:
        """(2 Nfc x 2 Nm) map from mortar displacements (global) to local jumps R(u2 - u1)."""
        nfc = self.num_fracture_cells
        rot = rotations[self.fracture_cell] * self.side[:, None, None]  # (Nm, 2, 2)
        rows = 2 * self.fracture_cell[:, None, None] + np.arange(2)[None, :, None]
        cols = 2 * np.arange(self.num_cells)[:, None, None] + np.arange(2)[None, None, :]
        rows, cols = np.broadcast_arrays(rows, cols)
        return sps.csr_matrix((rot.ravel(), (rows.ravel(), cols.ravel())), shape=(2 * nfc, 2 * self.num_cells))


def fracture_cell_map(target: FractureGrid, source: FractureGrid) -> np.ndarray:
    """For each ``target`` fracture cell, the ``source`` cell on the same polyline (the same
    fracture of the network) nearest to its centre: meshes of one network at two sizes.

    Raises :class:`GridError` naming a polyline of ``target`` that ``source`` does not have."""
    from scipy.spatial import cKDTree

    missing = np.setdiff1d(target.polyline, source.polyline)
    if missing.size:
        raise GridError(f"fracture polylines {missing[:10].tolist()} of the target mesh have no cells "
                        "in the source mesh: the meshes are not of one network")
    pts = np.vstack([target.cell_centers, source.cell_centers])
    sep = 4.0 * float(np.ptp(pts, axis=0).max()) + 1.0  # polylines apart: no cross-polyline match

    def keyed(fr: FractureGrid) -> np.ndarray:
        return np.column_stack([fr.cell_centers[:, 0] + sep * fr.polyline, fr.cell_centers[:, 1]])

    return cKDTree(keyed(source)).query(keyed(target))[1].astype(int)


def _kron(m: sps.csr_matrix, dim: int) -> sps.csr_matrix:
    return m if dim == 1 else sps.kron(m, sps.eye(dim), format="csr")


@dataclass(frozen=True, eq=False)
class MixedDimensionalGrid:
    """Split matrix grid + fracture grid + interface, with boundary tags and blocks."""

    matrix: Grid
    fracture: FractureGrid
    interface: Interface
    node_parent: np.ndarray  # (Nn_split,) node of the unsplit mesh
    face_side: np.ndarray  # (Nf,) -1 interior, 0..3 = left/right/bottom/top, 4 fracture wall
    box: tuple[float, float, float, float]
    unsplit_min_angle_deg: float

    @cached_property
    def cell_block(self) -> np.ndarray:
        """Connected component (block) of each matrix cell through unsplit faces."""
        g = self.matrix
        inner = g.face_cells[:, 1] >= 0
        a, b = g.face_cells[inner, 0], g.face_cells[inner, 1]
        adj = sps.coo_matrix((np.ones(a.size), (a, b)), shape=(g.num_cells, g.num_cells))
        return connected_components(adj, directed=False)[1]

    @property
    def num_blocks(self) -> int:
        return int(self.cell_block.max()) + 1 if self.matrix.num_cells else 0

    def side_faces(self, side: str) -> np.ndarray:
        """Boundary faces on one side of the box: 'left', 'right', 'bottom' or 'top'."""
        return np.flatnonzero(self.face_side == SIDE_NAMES.index(side))

    @cached_property
    def node_copies(self) -> np.ndarray:
        """Number of copies of each unsplit mesh node in the split grid."""
        return np.bincount(self.node_parent)

    def summary(self) -> dict:
        """The ``mesh`` block of summary.json (DESIGN §7) plus a few grid counts."""
        g = self.matrix
        return {
            "matrix_cells": int(g.num_cells),
            "fracture_cells": int(self.fracture.num_cells),
            "interface_cells": int(self.interface.num_cells),
            "intersections": int(self.fracture.intersections.num),
            "min_angle_deg": float(self.unsplit_min_angle_deg),
            "matrix_faces": int(g.num_faces),
            "matrix_nodes": int(g.num_nodes),
            "fracture_tips": int(self.fracture.tips.shape[0]),
            "fracture_boundary_ends": int(self.fracture.boundary_ends.shape[0]),
            "polylines": int(np.unique(self.fracture.polyline).size),
            "blocks": self.num_blocks,
        }


def build_mdgrid(mesh, box, *, boundary_tol: float | None = None,
                 fracture_segment: np.ndarray | None = None,
                 segment_merges: np.ndarray | None = None) -> MixedDimensionalGrid:
    """Split a conforming triangle mesh along its fracture edges (see module docstring).

    ``mesh`` has ``points`` (Nn, 2), ``triangles`` (Nc, 3), ``fracture_edges`` (Nfe, 2) node
    pairs oriented along their polyline and ``fracture_polyline`` (Nfe,). Raises
    :class:`GridError` naming the fracture element that is not an interior triangle edge, or
    the faces that lie on the boundary but not on the box. ``fracture_segment`` (Nfe,) and
    ``segment_merges`` are the provenance stored on the fracture grid (see :class:`FractureGrid`).
    """
    points = np.asarray(mesh.points, dtype=float)[:, :2]
    g0 = Grid.from_cells(points, mesh.triangles)
    cn = g0.cell_nodes
    nc, nn = g0.num_cells, g0.num_nodes
    box = tuple(float(v) for v in box)
    scale = max(box[2] - box[0], box[3] - box[1])
    tol = 1e-9 * scale if boundary_tol is None else boundary_tol

    fe = np.asarray(mesh.fracture_edges, dtype=np.int64).reshape(-1, 2)
    fpoly = np.asarray(mesh.fracture_polyline, dtype=np.int64).reshape(-1)
    nfc = fe.shape[0]

    # --- match fracture edges to half-edges ------------------------------------------
    ha, hb = cn.ravel(), np.roll(cn, -1, axis=1).ravel()
    hkey = np.minimum(ha, hb) * nn + np.maximum(ha, hb)
    fkey = np.minimum(fe[:, 0], fe[:, 1]) * nn + np.maximum(fe[:, 0], fe[:, 1])
    if np.unique(fkey).size != nfc:
        _, first, cnt = np.unique(fkey, return_index=True, return_counts=True)
        raise GridError(f"fracture elements listed twice: {np.sort(first[cnt > 1])[:10].tolist()}")
    order = np.argsort(hkey, kind="stable")
    lo = np.searchsorted(hkey, fkey, sorter=order)
    hi = np.searchsorted(hkey, fkey, side="right", sorter=order)
    count = hi - lo
    if np.any(count == 0):
        bad = np.flatnonzero(count == 0)
        raise GridError(f"fracture elements that are not triangle edges: {bad[:10].tolist()}")
    if np.any(count == 1):
        bad = np.flatnonzero(count == 1)
        raise GridError(f"fracture elements on the outer boundary (one adjacent cell): {bad[:10].tolist()}")
    he_pair = order[np.column_stack([lo, lo + 1])]  # (Nfc, 2) half-edge ids

    # --- sides: side 1 has outward normal +n ------------------------------------------
    x = points
    t = x[fe[:, 1]] - x[fe[:, 0]]
    n = np.column_stack([-t[:, 1], t[:, 0]])
    d = x[hb[he_pair]] - x[ha[he_pair]]  # (Nfc, 2, 2) half-edge directions
    outward = np.stack([d[..., 1], -d[..., 0]], axis=-1)
    is_side1 = np.einsum("fsk,fk->fs", outward, n) > 0
    if np.any(is_side1[:, 0] == is_side1[:, 1]):
        bad = np.flatnonzero(is_side1[:, 0] == is_side1[:, 1])
        raise GridError(f"fracture elements whose two cells lie on the same side: {bad[:10].tolist()}")
    he_side1 = np.where(is_side1[:, 0], he_pair[:, 0], he_pair[:, 1])
    he_side2 = np.where(is_side1[:, 0], he_pair[:, 1], he_pair[:, 0])
    unpaired = np.zeros(3 * nc, dtype=bool)
    unpaired[he_pair.ravel()] = True

    # --- node splitting by connected components of incidences (cell, node) -----------
    is_fnode = np.zeros(nn, dtype=bool)
    is_fnode[fe.ravel()] = True
    frac_face = np.zeros(g0.num_faces, dtype=bool)
    frac_face[g0.cell_faces.ravel()[he_pair.ravel()]] = True
    inner = (g0.face_cells[:, 1] >= 0) & ~frac_face
    rows, cols = [], []
    for k in (0, 1):
        v = g0.face_nodes[inner, k]
        sel = is_fnode[v]
        c0, c1, v = g0.face_cells[inner, 0][sel], g0.face_cells[inner, 1][sel], v[sel]
        rows.append(3 * c0 + np.argmax(cn[c0] == v[:, None], axis=1))
        cols.append(3 * c1 + np.argmax(cn[c1] == v[:, None], axis=1))
    rows, cols = np.concatenate(rows), np.concatenate(cols)
    graph = sps.coo_matrix((np.ones(rows.size), (rows, cols)), shape=(3 * nc, 3 * nc))
    _, label = connected_components(graph, directed=False)
    inc = np.flatnonzero(is_fnode[cn.ravel()])  # incidences at fracture nodes
    inc_node = cn.ravel()[inc]
    # order components of each node by their smallest incidence id (deterministic)
    comp_min = np.full(3 * nc, np.iinfo(np.int64).max)
    np.minimum.at(comp_min, label[inc], inc)
    key = np.column_stack([inc_node, comp_min[label[inc]]])
    uniq, comp_of_inc = np.unique(key, axis=0, return_inverse=True)
    comp_of_inc = comp_of_inc.ravel()
    first_of_node = np.ones(uniq.shape[0], dtype=bool)
    first_of_node[1:] = uniq[1:, 0] != uniq[:-1, 0]
    new_id = np.empty(uniq.shape[0], dtype=np.int64)
    new_id[first_of_node] = uniq[first_of_node, 0]
    extra = np.flatnonzero(~first_of_node)
    new_id[extra] = nn + np.arange(extra.size)
    node_parent = np.concatenate([np.arange(nn), uniq[extra, 0]])
    cn_split = cn.ravel().copy()
    cn_split[inc] = new_id[comp_of_inc]
    cn_split = cn_split.reshape(nc, 3)
    matrix = Grid.from_cells(x[node_parent], cn_split, unpaired=unpaired.reshape(nc, 3))

    # --- fracture grid -------------------------------------------------------------------
    fnodes = np.flatnonzero(is_fnode)
    fmap = np.full(nn, -1, dtype=np.int64)
    fmap[fnodes] = np.arange(fnodes.size)
    on_bnd = _on_box(x[fnodes], box, tol)
    fseg = None
    if fracture_segment is not None:
        fseg = np.asarray(fracture_segment, dtype=np.int64).reshape(-1)
        if fseg.shape[0] != nfc:
            raise GridError(f"fracture_segment has {fseg.shape[0]} entries for {nfc} fracture elements")
    merges = None if segment_merges is None else np.asarray(segment_merges, dtype=np.int64).reshape(-1, 2)
    fracture = FractureGrid(nodes=x[fnodes], mesh_node=fnodes, cell_nodes=fmap[fe], polyline=fpoly,
                            on_boundary=on_bnd, segment=fseg, segment_merges=merges)

    # --- interface ----------------------------------------------------------------------
    hcell = np.repeat(np.arange(nc), 3)
    he_m = np.concatenate([he_side1, he_side2])
    mface = matrix.cell_faces.ravel()[he_m]
    interface = Interface(
        matrix_face=mface, matrix_cell=hcell[he_m], fracture_cell=np.tile(np.arange(nfc), 2),
        side=np.repeat([-1, 1], nfc), cell_volumes=matrix.face_areas[mface],
        num_matrix_faces=matrix.num_faces, num_fracture_cells=nfc)

    # --- boundary tags -----------------------------------------------------------------
    face_side = np.full(matrix.num_faces, INTERIOR, dtype=np.int8)
    bnd = matrix.boundary_faces.copy()
    face_side[mface] = FRACTURE_WALL
    bnd[mface] = False
    fn = matrix.nodes[matrix.face_nodes[bnd]]  # (nb, 2, 2)
    tags = np.full(int(bnd.sum()), INTERIOR, dtype=np.int8)
    for code, (axis, value) in enumerate([(0, box[0]), (0, box[2]), (1, box[1]), (1, box[3])]):
        hit = np.all(np.abs(fn[:, :, axis] - value) <= tol, axis=1) & (tags == INTERIOR)
        tags[hit] = code
    if np.any(tags == INTERIOR):
        bad = np.flatnonzero(bnd)[tags == INTERIOR]
        raise GridError(f"boundary faces that are neither on the box nor fracture walls: {bad[:10].tolist()}")
    face_side[bnd] = tags
    return MixedDimensionalGrid(matrix=matrix, fracture=fracture, interface=interface,
                                node_parent=node_parent, face_side=face_side, box=box,
                                unsplit_min_angle_deg=g0.min_angle_deg())


def _on_box(p: np.ndarray, box: tuple[float, float, float, float], tol: float) -> np.ndarray:
    return ((np.abs(p[:, 0] - box[0]) <= tol) | (np.abs(p[:, 0] - box[2]) <= tol)
            | (np.abs(p[:, 1] - box[1]) <= tol) | (np.abs(p[:, 1] - box[3]) <= tol))
