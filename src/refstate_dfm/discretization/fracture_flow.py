"""TPFA along the fracture network with a differentiable, aperture-dependent transmissivity.

Fracture cells are the 1D elements of :class:`~refstate_dfm.grids.mdgrid.FractureGrid`. A cell
*end* ``e = 2 c + k`` is end ``k`` (0 start, 1 end) of cell ``c``; it touches fracture node
``cell_nodes[c, k]`` at the distance ``d_e = |x_node − x_c|`` (half the cell length).

Given the per-cell transmissivity ``T_c`` (per unit depth; ``a_hydr · κ_f = a³/12`` with the
cubic law), the half transmissibility of an end is ``t_e = T_c / d_e``. Flux "faces":

* **node connections.** At every fracture node of degree ≥ 2 that is not a Dirichlet node the
  node pressure is eliminated (star–delta, Karimi-Fard et al. 2004). With the end potentials
  ``Φ_e`` (below) the branch flux from end ``i`` into the node is ``t_i (Φ_i − Φ_x)`` with
  ``Φ_x = Σ t_k Φ_k / Σ t_k``; written over pairs this is
  ``Σ_j T_ij (Φ_i − Φ_j)``, ``T_ij = t_i t_j / Σ_k t_k``. One face per pair ``(i, j)`` of ends at
  the node carries ``T_ij (Φ_i − Φ_j)`` from ``cell(i)`` to ``cell(j)``. At a degree-2 node
  (internal face) this is the harmonic mean ``t_i t_j / (t_i + t_j)``; at an intersection of
  degree n there are n(n−1)/2 faces. The node itself has no unknown and no storage, and the sum
  of the branch fluxes is zero by construction (every pair flux enters two branches with
  opposite signs), also after mobilities are upwinded per face.
* **Dirichlet ends.** Every end at a Dirichlet node (a fracture node on the outer boundary with
  prescribed pressure) carries ``t_e (Φ_e − p_D)`` out of the domain.
* Tips and closed boundary ends carry no flux and have no face.

End potential (gravity through the potential, like TPFA's vector source):
``Φ_e = p_c + ρ_c g·(x_node − x_c)``. A pressure field with ``p_c = p0 + ρ g·x_c`` (constant
ρ) gives equal ``Φ`` at every node and hence zero flux. The flow equations use it with
``p = ψ(p_f)`` (the pressure potential) and ``ρ = 1``, which is exact for compressible fluids
too (see :mod:`refstate_dfm.equations.flow`). Everything here is linear algebra on precomputed
index arrays and sparse selection matrices: no loop over cells, nodes or faces.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sps

from ..grids.mdgrid import FractureGrid
from .errors import BoundaryConditionError, format_ids


def _rows(rows: np.ndarray, cols: np.ndarray, nrows: int, ncols: int) -> sps.csr_matrix:
    return sps.csr_matrix((np.ones(rows.size), (rows, cols)), shape=(nrows, ncols))


def _select(rows_to_cols: np.ndarray, ncols: int, values: np.ndarray | None = None) -> sps.csr_matrix:
    n = rows_to_cols.size
    v = np.ones(n) if values is None else values
    return sps.csr_matrix((v, (np.arange(n), rows_to_cols)), shape=(n, ncols))


@dataclass(frozen=True, eq=False)
class FractureFlowGeometry:
    """Precomputed TPFA geometry of the fracture network (all arrays read-only).

    Ends ``e = 2 c + k``. Faces are the node-connection pairs first, then the Dirichlet ends:
    ``face_ends[f] = (i, j)`` (``j = -1`` for a Dirichlet end), ``face_cells[f] = (c_i, c_j)``
    (``-1`` for a Dirichlet end); the flux of face ``f`` is positive from ``c_i`` to ``c_j`` (out
    of the domain for a Dirichlet end). ``face_node[f]`` is the fracture node of the face.
    """

    num_cells: int
    num_nodes: int
    node_of_end: np.ndarray  # (2Nfc,)
    half_distance: np.ndarray  # (2Nfc,) |x_node - x_cell|
    end_offset: np.ndarray  # (2Nfc, 2) x_node - x_cell
    face_ends: np.ndarray  # (Nff, 2)
    face_cells: np.ndarray  # (Nff, 2)
    face_node: np.ndarray  # (Nff,)
    num_pairs: int
    star_nodes: np.ndarray  # nodes with eliminated pressure (degree >= 2, not Dirichlet)
    star_ptr: np.ndarray  # CSR over star_ends
    star_ends: np.ndarray  # ends at each star node
    dirichlet_nodes: np.ndarray  # fracture nodes with prescribed pressure
    dirichlet_index: np.ndarray  # (Nd_faces,) index into dirichlet_nodes of each Dirichlet face
    tip_ends: np.ndarray  # ends at tips (no flow)
    closed_boundary_ends: np.ndarray  # ends on the outer boundary without Dirichlet data (no flow)
    # operators
    end_cell: sps.csr_matrix  # (2Nfc, Nfc) cell of each end
    face_first_end: sps.csr_matrix  # (Nff, 2Nfc): end i of each face
    face_second_end: sps.csr_matrix  # (Nff, 2Nfc): end j of pair faces, zero rows for Dirichlet
    face_star: sps.csr_matrix  # (Nff, Nstar): star node of pair faces, zero rows for Dirichlet
    face_dirichlet_value: sps.csr_matrix  # (Nff, Nd_nodes): boundary value of Dirichlet faces
    dirichlet_indicator: np.ndarray  # (Nff,) 1.0 on Dirichlet faces, else 0.0
    star_sum: sps.csr_matrix  # (Nstar, 2Nfc)
    divergence: sps.csr_matrix  # (Nfc, Nff) net outflow per cell
    face_first_cell: sps.csr_matrix  # (Nff, Nfc)
    face_second_cell: sps.csr_matrix  # (Nff, Nfc), zero rows for Dirichlet faces
    branch: sps.csr_matrix  # (N star ends, Nff): flux of each star end into its node

    @property
    def num_faces(self) -> int:
        return self.face_ends.shape[0]

    @property
    def num_dirichlet_faces(self) -> int:
        return self.num_faces - self.num_pairs

    @property
    def is_dirichlet_face(self) -> np.ndarray:
        return np.arange(self.num_faces) >= self.num_pairs

    def intersection_rows(self) -> np.ndarray:
        """Star nodes of degree ≥ 3 (true intersections), as indices into ``star_nodes``."""
        return np.flatnonzero(np.diff(self.star_ptr) >= 3)


def fracture_flow_geometry(fracture: FractureGrid, dirichlet_nodes=None) -> FractureFlowGeometry:
    """Build the fracture TPFA geometry; ``dirichlet_nodes`` are fracture node ids (or a mask).

    Dirichlet nodes must lie on the outer boundary (``fracture.on_boundary``); otherwise a
    :class:`BoundaryConditionError` names them.
    """
    nfc, nn = fracture.num_cells, fracture.nodes.shape[0]
    cn = fracture.cell_nodes
    node_of_end = cn.ravel().astype(np.int64)
    cell_of_end = np.repeat(np.arange(nfc), 2)
    offset = fracture.nodes[node_of_end] - fracture.cell_centers[cell_of_end]
    half = np.hypot(offset[:, 0], offset[:, 1])
    if np.any(~(half > 0)):
        raise BoundaryConditionError(f"fracture cells of zero length: {format_ids(cell_of_end[~(half > 0)])}")

    dmask = np.zeros(nn, dtype=bool)
    if dirichlet_nodes is not None:
        d = np.asarray(dirichlet_nodes)
        if d.dtype == bool:
            if d.shape != (nn,):
                raise BoundaryConditionError(f"fracture Dirichlet mask must have {nn} entries, got {d.shape}")
            dmask = d.copy()
        else:
            d = d.astype(np.int64).ravel()
            if d.size and (d.min() < 0 or d.max() >= nn):
                raise BoundaryConditionError(f"fracture Dirichlet nodes out of range 0..{nn - 1}")
            dmask[d] = True
    bad = np.flatnonzero(dmask & ~fracture.on_boundary)
    if bad.size:
        raise BoundaryConditionError(
            f"fracture Dirichlet nodes not on the outer boundary: {format_ids(bad)}")

    degree = fracture.node_degree
    order = np.argsort(node_of_end, kind="stable")  # ends grouped by node
    ptr = np.concatenate([[0], np.cumsum(degree)])

    # --- star nodes and their ends ---------------------------------------------------------
    star = np.flatnonzero((degree >= 2) & ~dmask)
    scount = degree[star]
    sptr = np.concatenate([[0], np.cumsum(scount)]).astype(np.int64)
    sidx = np.repeat(ptr[star], scount) + np.arange(sptr[-1]) - np.repeat(sptr[:-1], scount)
    star_ends = order[sidx]
    star_row = np.repeat(np.arange(star.size), scount)

    # pairs (i < j in the per-node order), grouped by degree: a few groups
    pi, pj, pnode_row = [], [], []
    for deg in np.unique(scount):
        rows = np.flatnonzero(scount == deg)
        ends = star_ends[sptr[rows][:, None] + np.arange(deg)]  # (n, deg)
        a, b = np.triu_indices(int(deg), 1)
        pi.append(ends[:, a].ravel())
        pj.append(ends[:, b].ravel())
        pnode_row.append(np.repeat(rows, a.size))
    pi = np.concatenate(pi) if pi else np.zeros(0, dtype=np.int64)
    pj = np.concatenate(pj) if pj else np.zeros(0, dtype=np.int64)
    pnode_row = np.concatenate(pnode_row) if pnode_row else np.zeros(0, dtype=np.int64)
    # deterministic order: by node, then by ends
    o = np.lexsort((pj, pi, pnode_row))
    pi, pj, pnode_row = pi[o], pj[o], pnode_row[o]
    npairs = pi.size

    # --- Dirichlet ends ----------------------------------------------------------------------
    dnodes = np.flatnonzero(dmask)
    dends = np.flatnonzero(dmask[node_of_end])
    dindex = np.searchsorted(dnodes, node_of_end[dends])

    single = degree[node_of_end] == 1
    tips = np.flatnonzero(single & ~fracture.on_boundary[node_of_end])
    closed = np.flatnonzero(single & fracture.on_boundary[node_of_end] & ~dmask[node_of_end])

    face_ends = np.concatenate([np.column_stack([pi, pj]),
                                np.column_stack([dends, np.full(dends.size, -1)])]).astype(np.int64)
    face_cells = np.where(face_ends >= 0, face_ends // 2, -1)
    face_node = node_of_end[face_ends[:, 0]]
    nff = face_ends.shape[0]
    ne = 2 * nfc

    isp = np.arange(nff) < npairs
    rows = np.concatenate([np.arange(nff), np.flatnonzero(isp)])
    cols = np.concatenate([face_cells[:, 0], face_cells[isp, 1]])
    vals = np.concatenate([np.ones(nff), -np.ones(npairs)])
    divergence = sps.csr_matrix((vals, (cols, rows)), shape=(nfc, nff))
    second = sps.csr_matrix((np.ones(npairs), (np.flatnonzero(isp), face_cells[isp, 1])), shape=(nff, nfc))

    # branch fluxes: star end s gets +flux of pairs where it is first, -flux where second
    pos_of_end = np.full(ne, -1, dtype=np.int64)
    pos_of_end[star_ends] = np.arange(star_ends.size)
    branch = sps.csr_matrix(
        (np.concatenate([np.ones(npairs), -np.ones(npairs)]),
         (np.concatenate([pos_of_end[pi], pos_of_end[pj]]), np.concatenate([np.arange(npairs)] * 2))),
        shape=(star_ends.size, nff))

    geom = FractureFlowGeometry(
        num_cells=nfc, num_nodes=nn, node_of_end=node_of_end, half_distance=half, end_offset=offset,
        face_ends=face_ends, face_cells=face_cells, face_node=face_node, num_pairs=npairs,
        star_nodes=star, star_ptr=sptr, star_ends=star_ends, dirichlet_nodes=dnodes,
        dirichlet_index=dindex, tip_ends=tips, closed_boundary_ends=closed,
        end_cell=_select(cell_of_end, nfc),
        face_first_end=_select(face_ends[:, 0], ne),
        face_second_end=_rows(np.arange(npairs), pj, nff, ne),
        face_star=_rows(np.arange(npairs), pnode_row, nff, star.size),
        face_dirichlet_value=_rows(np.arange(npairs, nff), dindex, nff, dnodes.size),
        dirichlet_indicator=(~isp).astype(float),
        star_sum=sps.csr_matrix((np.ones(star_ends.size), (star_row, star_ends)), shape=(star.size, ne)),
        divergence=divergence, face_first_cell=_select(face_cells[:, 0], nfc),
        face_second_cell=second, branch=branch)
    for name in ("node_of_end", "half_distance", "end_offset", "face_ends", "face_cells", "face_node",
                 "star_nodes", "star_ptr", "star_ends", "dirichlet_nodes", "dirichlet_index",
                 "tip_ends", "closed_boundary_ends", "dirichlet_indicator"):
        getattr(geom, name).setflags(write=False)
    return geom


# ---------------------------------------------------------------------------- transmissibilities
def half_transmissibilities(geom: FractureFlowGeometry, transmissivity):
    """t_e = T_cell(e) / d_e for every cell end (AdArray if ``transmissivity`` is one)."""
    T = transmissivity if not np.isscalar(transmissivity) else np.full(geom.num_cells, float(transmissivity))
    return (geom.end_cell @ T) * (1.0 / geom.half_distance)


def face_transmissibilities(geom: FractureFlowGeometry, transmissivity):
    """Face transmissibilities: T_ij = t_i t_j / Σ_k t_k at star nodes, t_e at Dirichlet ends.

    In face order (pairs, then Dirichlet ends). Differentiable in the transmissivity.
    """
    t = half_transmissibilities(geom, transmissivity)
    one = geom.dirichlet_indicator
    # pairs: t_j / sum_t; Dirichlet rows: (0 + 1) / (0 + 1) = 1
    ratio = (geom.face_second_end @ t + one) / (geom.face_star @ (geom.star_sum @ t) + one)
    return (geom.face_first_end @ t) * ratio


def end_potentials(geom: FractureFlowGeometry, pressure, gravity=None, density=1.0):
    """Φ_e = p_c + ρ_c g·(x_node − x_c) per end; ``density`` scalar, per cell or AdArray."""
    phi = geom.end_cell @ pressure
    if gravity is None:
        return phi
    gdx = geom.end_offset @ np.asarray(gravity, dtype=float).reshape(2)
    if np.isscalar(density):
        return phi + float(density) * gdx
    return phi + (geom.end_cell @ density) * gdx


def face_fluxes(geom: FractureFlowGeometry, transmissivity, pressure, *, gravity=None, density=1.0,
                boundary_pressure=None):
    """Volumetric fracture fluxes per face (no mobility), positive from ``face_cells[:, 0]``.

    ``pressure`` (Nfc) is the cell pressure (or the pressure potential ψ, with ``density=1``),
    ``boundary_pressure`` the values at ``geom.dirichlet_nodes`` (zeros when omitted). The
    pair fluxes are ``T_ij (Φ_i − Φ_j)``, the Dirichlet fluxes ``t_e (Φ_e − p_D)``.
    """
    T = face_transmissibilities(geom, transmissivity)
    phi = end_potentials(geom, pressure, gravity, density)
    pb = np.zeros(geom.dirichlet_nodes.size) if boundary_pressure is None \
        else np.asarray(boundary_pressure, dtype=float).reshape(geom.dirichlet_nodes.size)
    dphi = geom.face_first_end @ phi - geom.face_second_end @ phi - geom.face_dirichlet_value @ pb
    return T * dphi


def node_potentials(geom: FractureFlowGeometry, transmissivity, pressure, *, gravity=None, density=1.0):
    """Eliminated node values Φ_x = Σ t_i Φ_i / Σ t_i at ``geom.star_nodes`` (diagnostic)."""
    t = half_transmissibilities(geom, transmissivity)
    phi = end_potentials(geom, pressure, gravity, density)
    return (geom.star_sum @ (t * phi)) / (geom.star_sum @ t)


def branch_fluxes(geom: FractureFlowGeometry, face_flux):
    """Flux of every star end into its node (CSR order of ``geom.star_ends``/``star_ptr``).

    Equals ``t_i (Φ_i − Φ_x)`` for volumetric fluxes; for any face flux (also upwinded mass
    fluxes) the branches of one node sum to zero up to round-off.
    """
    return geom.branch @ face_flux
