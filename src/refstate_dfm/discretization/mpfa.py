"""MPFA O-method for the Darcy flux on triangle grids, with full-tensor permeability.

The face-integrated Darcy flux in the direction of the face normal (``grid.face_normals``)

    q_f = -int_f K (grad p - f) . n ds

is written as the affine map

    q = flux @ p + bound_flux @ bc_values + vector_source @ f

with ``p`` the cell pressures, ``bc_values`` one number per face (pressure on Dirichlet faces,
outward face-integrated flux on Neumann faces, ignored on interior faces; see
:mod:`.bc`) and ``f`` a cell-wise constant vector source (e.g. ``rho * g``), interleaved as
``f.ravel()`` of an (Nc, 2) array. The pressure trace on boundary faces is

    p_face = bound_pressure_cell @ p + bound_pressure_face @ bc_values
             + bound_pressure_vector_source @ f

(it equals the data on Dirichlet faces, rows are zero on interior faces).

Local problem (one per interaction region, i.e. per node of the split grid). In every subcell
(K, v) the pressure is linear, ``p_K + g_K . (x - x_K)``, with an unknown gradient ``g_K``. Per
subface (half face, normal ``n`` = half the face normal):

* interior subface between K (side 0) and L: flux continuity
  ``n.K_K (g_K - f_K) = n.K_L (g_L - f_L)`` and pressure continuity at the continuity point
  ``x~ = x_f + eta (x_v - x_f)``: ``p_K + g_K.(x~ - x_K) = p_L + g_L.(x~ - x_L)``;
* Dirichlet subface: ``p_K + g_K.(x_f - x_K) = p_D``;
* Neumann subface: ``-n.K_K (g_K - f_K) = q_N / 2`` (half the face data per subface).

The vector source enters the flux-continuity and Neumann rows (Starnoni et al. 2019): when
``p`` is the continuous piecewise-linear hydrostatic field with ``grad p = f`` per cell, ``g = f``
solves every local system and the flux vanishes to round-off, also for piecewise-constant ``f``.
Rows are scaled by their absolute row sums; all regions of one shape are solved with one
batched LAPACK call. Subface fluxes are ``-n.K_K (g_K - f_K)`` from the side-0 subcell.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sps

from ..grids.grid import Grid
from .bc import ScalarBC
from .errors import DiscretizationError, format_ids
from .subcell import RegionBatch, SubcellTopology


# ---------------------------------------------------------------------------- result container
@dataclass(frozen=True, eq=False)
class FlowDiscretization:
    """Linear flux and pressure-trace operators of a cell-centred flow discretization.

    Shapes (Nc cells, Nf faces): ``flux`` (Nf, Nc), ``bound_flux`` (Nf, Nf), ``vector_source``
    (Nf, 2 Nc) or ``None``, ``bound_pressure_cell`` (Nf, Nc), ``bound_pressure_face`` (Nf, Nf),
    ``bound_pressure_vector_source`` (Nf, 2 Nc) or ``None``. ``dirichlet`` / ``neumann`` are
    the boundary-face masks the operators were built for; ``method`` is ``"mpfa"`` or ``"tpfa"``.
    """

    flux: sps.csr_matrix
    bound_flux: sps.csr_matrix
    vector_source: sps.csr_matrix | None
    bound_pressure_cell: sps.csr_matrix
    bound_pressure_face: sps.csr_matrix
    bound_pressure_vector_source: sps.csr_matrix | None
    dirichlet: np.ndarray
    neumann: np.ndarray
    method: str

    def __post_init__(self) -> None:
        for name in ("dirichlet", "neumann"):
            getattr(self, name).setflags(write=False)

    @property
    def num_faces(self) -> int:
        return self.flux.shape[0]

    @property
    def num_cells(self) -> int:
        return self.flux.shape[1]

    def _vs(self, mat: sps.csr_matrix | None, f: np.ndarray | None) -> np.ndarray | float:
        if f is None:
            return 0.0
        if mat is None:
            raise DiscretizationError("vector source given but the discretization was built "
                                      "with vector_source=False")
        f = np.asarray(f, dtype=float).reshape(-1)
        if f.size != 2 * self.num_cells:
            raise DiscretizationError(f"vector source must have 2 x {self.num_cells} entries, got {f.size}")
        return mat @ f

    def face_flux(self, p: np.ndarray, bc_values: np.ndarray, f: np.ndarray | None = None) -> np.ndarray:
        """Face-integrated Darcy flux ``flux @ p + bound_flux @ bc_values (+ vector_source @ f)``."""
        return self.flux @ p + self.bound_flux @ bc_values + self._vs(self.vector_source, f)

    def pressure_trace(self, p: np.ndarray, bc_values: np.ndarray,
                       f: np.ndarray | None = None) -> np.ndarray:
        """Pressure on boundary faces (zero on interior faces)."""
        return (self.bound_pressure_cell @ p + self.bound_pressure_face @ bc_values
                + self._vs(self.bound_pressure_vector_source, f))

    def steady_system(self, div: sps.spmatrix, bc_values: np.ndarray, source: np.ndarray,
                      f: np.ndarray | None = None) -> tuple[sps.csr_matrix, np.ndarray]:
        """``(A, b)`` of the steady mass balance ``div q = source`` (source integrated per cell).

        ``div`` is ``grid.divergence()``; ``A = div @ flux``,
        ``b = source - div @ (bound_flux @ bc_values + vector_source @ f)``.
        """
        a = (div @ self.flux).tocsr()
        b = np.asarray(source, dtype=float) - div @ (self.bound_flux @ bc_values
                                                    + self._vs(self.vector_source, f))
        return a, b


# ---------------------------------------------------------------------------- permeability
def permeability_tensors(K, num_cells: int) -> np.ndarray:
    """Validate a permeability and return it as (Nc, 2, 2) symmetric positive-definite tensors.

    Accepted: a scalar, (Nc,) isotropic values, (Nc, 3) ``[kxx, kyy, kxy]``, (Nc, 2, 2) full
    tensors, or one (2, 2) tensor for all cells. Raises :class:`DiscretizationError` naming the
    cells whose tensor is not finite, not symmetric or not positive definite.
    """
    k = np.asarray(K, dtype=float)
    nc = num_cells
    if k.ndim == 0:
        t = np.zeros((nc, 2, 2))
        t[:, 0, 0] = t[:, 1, 1] = k
    elif k.shape == (nc,):
        t = np.zeros((nc, 2, 2))
        t[:, 0, 0] = t[:, 1, 1] = k
    elif k.shape == (nc, 3):
        t = np.empty((nc, 2, 2))
        t[:, 0, 0], t[:, 1, 1] = k[:, 0], k[:, 1]
        t[:, 0, 1] = t[:, 1, 0] = k[:, 2]
    elif k.shape == (nc, 2, 2):
        t = k.copy()
    elif k.shape == (2, 2):
        t = np.broadcast_to(k, (nc, 2, 2)).copy()
    else:
        raise DiscretizationError(
            f"permeability must be a scalar, ({nc},), ({nc}, 3) [kxx, kyy, kxy], ({nc}, 2, 2) or "
            f"(2, 2); got shape {k.shape}")
    finite = np.all(np.isfinite(t), axis=(1, 2))
    if not finite.all():
        raise DiscretizationError(f"permeability is not finite in cells {format_ids(np.flatnonzero(~finite))}")
    scale = np.maximum(np.abs(t).max(axis=(1, 2)), np.finfo(float).tiny)
    asym = np.abs(t[:, 0, 1] - t[:, 1, 0]) > 1e-12 * scale
    if asym.any():
        raise DiscretizationError(f"permeability is not symmetric in cells {format_ids(np.flatnonzero(asym))}")
    t[:, 0, 1] = t[:, 1, 0] = 0.5 * (t[:, 0, 1] + t[:, 1, 0])
    det = t[:, 0, 0] * t[:, 1, 1] - t[:, 0, 1] ** 2
    notpd = ~((t[:, 0, 0] > 0) & (det > 1e-14 * scale**2))
    if notpd.any():
        raise DiscretizationError(
            f"permeability is not positive definite in cells {format_ids(np.flatnonzero(notpd))}")
    return t


# ---------------------------------------------------------------------------- helpers
def _row_mask(mask: np.ndarray) -> sps.csr_matrix:
    return sps.diags(mask.astype(float), format="csr")


def _finalize(flux, bound_flux, vs, bp_cell, bp_face, bp_vs, dirichlet, neumann, method):
    """Impose the exact boundary rows: Neumann flux = data, Dirichlet trace = data."""
    keep_q = _row_mask(~neumann)
    flux = (keep_q @ flux).tocsr()
    bound_flux = (keep_q @ bound_flux + _row_mask(neumann)).tocsr()
    if vs is not None:
        vs = (keep_q @ vs).tocsr()
    keep_p = _row_mask(neumann)  # trace rows only on Neumann faces (Dirichlet: data)
    bp_cell = (keep_p @ bp_cell).tocsr()
    bp_face = (keep_p @ bp_face + _row_mask(dirichlet)).tocsr()
    if bp_vs is not None:
        bp_vs = (keep_p @ bp_vs).tocsr()
    for m in (flux, bound_flux, vs, bp_cell, bp_face, bp_vs):
        if m is not None:
            m.eliminate_zeros()
            m.sort_indices()
    return FlowDiscretization(flux=flux, bound_flux=bound_flux, vector_source=vs,
                              bound_pressure_cell=bp_cell, bound_pressure_face=bp_face,
                              bound_pressure_vector_source=bp_vs,
                              dirichlet=dirichlet.copy(), neumann=neumann.copy(), method=method)


# ---------------------------------------------------------------------------- MPFA
def mpfa(grid: Grid, K, bc: ScalarBC, *, eta: float = 1.0 / 3.0, vector_source: bool = True,
         topology: SubcellTopology | None = None) -> FlowDiscretization:
    """MPFA O-method discretization of the Darcy flux (see the module docstring).

    ``K``: permeability (see :func:`permeability_tensors`). ``bc``: boundary types (values are
    not used here). ``eta``: continuity-point parameter on interior subfaces. ``topology``: an
    existing :class:`SubcellTopology` of ``grid`` to reuse (its ``eta`` is then used).
    """
    nc, nf = grid.num_cells, grid.num_faces
    kt = permeability_tensors(K, nc)
    dirichlet, neumann = bc.face_types(grid)
    top = topology if topology is not None else SubcellTopology(grid, eta)
    if top.grid is not grid:
        raise DiscretizationError("the subcell topology belongs to another grid")

    # ---- per-subface geometry (global arrays, indexed per batch)
    sfs = top.subface_subcells  # (Nsf, 2)
    sf_face = top.subface_face
    normal = top.subface_normal
    cpt = top.continuity_points
    xc = grid.cell_centers
    c0 = sfs[:, 0] // 3
    has1 = sfs[:, 1] >= 0
    c1 = np.where(has1, sfs[:, 1] // 3, 0)
    kn0 = np.einsum("sij,sj->si", kt[c0], normal)
    kn1 = np.where(has1[:, None], np.einsum("sij,sj->si", kt[c1], normal), 0.0)
    d0 = cpt - xc[c0]
    d1 = np.where(has1[:, None], cpt - xc[c1], 0.0)
    # subface type: 0 interior, 1 Dirichlet, 2 Neumann
    kind = np.zeros(sf_face.size, dtype=np.int8)
    kind[dirichlet[sf_face]] = 1
    kind[neumann[sf_face]] = 2
    kind[has1] = 0

    parts: dict[str, list] = {k: [] for k in ("flux", "bflux", "vs", "pc", "pf", "pvs")}
    for batch in top.batches:
        _mpfa_batch(batch, kind, sf_face, kn0, kn1, d0, d1, vector_source, parts)

    keep_q = (~neumann).astype(float)  # flux rows: Neumann faces carry the data only
    keep_p = neumann.astype(float)  # trace rows: computed on Neumann faces, data on Dirichlet
    flux = _assemble(parts["flux"], nf, nc, keep_q)
    bflux = _assemble(parts["bflux"], nf, nf, keep_q) + sps.diags(keep_p, format="csr")
    pc = _assemble(parts["pc"], nf, nc, keep_p)
    pf = _assemble(parts["pf"], nf, nf, keep_p) + sps.diags(dirichlet.astype(float), format="csr")
    vs = _assemble(parts["vs"], nf, 2 * nc, keep_q) if vector_source else None
    pvs = _assemble(parts["pvs"], nf, 2 * nc, keep_p) if vector_source else None
    mats = [flux, bflux.tocsr(), vs, pc, pf.tocsr(), pvs]
    for mtx in mats:
        if mtx is not None:
            mtx.eliminate_zeros()
            mtx.sort_indices()
    flux, bflux, vs, pc, pf, pvs = mats
    return FlowDiscretization(flux=flux, bound_flux=bflux, vector_source=vs, bound_pressure_cell=pc,
                              bound_pressure_face=pf, bound_pressure_vector_source=pvs,
                              dirichlet=dirichlet.copy(), neumann=neumann.copy(), method="mpfa")


def _assemble(blocks, nrows: int, ncols: int, row_weight: np.ndarray) -> sps.csr_matrix:
    """Sum dense local rows into a global CSR matrix.

    ``blocks``: list of ``(target, cols, vals)`` with ``target`` (G, r) global row ids, ``cols``
    (G, c) global column ids (distinct within a region) and ``vals`` (G, r, c). The local rows
    form one CSR matrix without sorting (fixed row length per block); a 0/1 selection matrix,
    weighted by ``row_weight[target]``, sums them into the global rows.
    """
    if not blocks:
        return sps.csr_matrix((nrows, ncols))
    data, indices, lengths, targets = [], [], [], []
    for target, cols, vals in blocks:
        g, r, c = vals.shape
        data.append(vals.reshape(-1))
        indices.append(np.broadcast_to(cols[:, None, :], (g, r, c)).reshape(-1))
        lengths.append(np.full(g * r, c, dtype=np.int64))
        targets.append(target.reshape(-1))
    lengths = np.concatenate(lengths)
    indptr = np.concatenate([[0], np.cumsum(lengths)])
    local = sps.csr_matrix((np.concatenate(data), np.concatenate(indices), indptr),
                           shape=(lengths.size, ncols))
    target = np.concatenate(targets)
    w = row_weight[target]
    sel = w != 0
    pick = sps.csr_matrix((w[sel], (target[sel], np.flatnonzero(sel))), shape=(nrows, lengths.size))
    return (pick @ local).tocsr()


def _mpfa_batch(batch: RegionBatch, kind, sf_face, kn0, kn1, d0, d1, with_vs: bool, parts) -> None:
    """Assemble, scale and solve the local systems of one batch; append the local rows to ``parts``."""
    G, m, s = batch.size, batch.num_subcells, batch.num_subfaces
    sf = batch.subfaces  # (G, s)
    inc = batch.incidence
    k0 = inc[:, :, 0]
    bnd = inc[:, :, 1] < 0
    knd = kind[sf]
    interior = knd == 0
    isdir = knd == 1
    isneu = knd == 2
    nbnd = bnd.sum(axis=1)
    nb = 2 * (s - m)
    if np.any(nbnd != nb):
        bad = batch.nodes[nbnd != nb]
        raise DiscretizationError(f"interaction regions of nodes {format_ids(bad)} do not give square "
                                  "local systems (non-manifold node neighbourhood?)")
    if np.any(bnd & interior):
        bad = batch.nodes[np.any(bnd & interior, axis=1)]
        raise DiscretizationError(f"boundary subfaces without a boundary type at nodes {format_ids(bad)}")
    n2 = 2 * m
    k1 = np.where(bnd, m, inc[:, :, 1])  # boundary subfaces: a dummy subcell m (dropped)

    K0, K1 = kn0[sf], kn1[sf]  # (G, s, 2); K1 = 0 on boundary subfaces
    D0, D1 = d0[sf], d1[sf]
    gi = np.arange(G)[:, None, None]
    gi2 = np.arange(G)[:, None]
    comp = np.arange(2)[None, None, :]
    # equation rows: r0 (flux continuity / boundary condition) and, on interior subfaces,
    # r1 (pressure continuity) right after it; r1 of boundary subfaces goes to a dummy row n2
    pos0 = np.arange(s)[None, :] + np.cumsum(interior, axis=1) - interior
    pos1 = np.where(interior, pos0 + 1, n2)
    p0, p1 = pos0[:, :, None], pos1[:, :, None]
    gc0 = 2 * k0[:, :, None] + comp
    gc1 = 2 * k1[:, :, None] + comp
    intr = interior[:, :, None]

    M = np.zeros((G, n2 + 1, n2 + 2))
    M[gi, p0, gc0] = np.where(intr, K0, np.where(isdir[:, :, None], D0, -K0))
    M[gi, p0, gc1] = -K1
    M[gi, p1, gc0] = D0
    M[gi, p1, gc1] = -D1
    M = M[:, :n2, :n2]

    # right-hand side columns: [cell pressures m | face data nb | vector source 2m | 3 dummies]
    of = m + nb
    dummy = of + n2
    ncols = dummy
    R = np.zeros((G, n2 + 1, dummy + 3))
    pc1 = np.where(bnd, dummy, k1)
    R[gi2, pos0, k0] = np.where(isdir, -1.0, 0.0)
    R[gi2, pos1, k0] = -1.0
    R[gi2, pos1, pc1] = 1.0
    if nb:
        jb = np.nonzero(bnd)[1].reshape(G, nb)  # local ids of the boundary subfaces
        R[gi2, np.take_along_axis(pos0, jb, 1), m + np.arange(nb)[None, :]] = np.where(
            np.take_along_axis(isdir, jb, 1), 1.0, 0.5)
    if with_vs:
        fc0 = of + gc0
        fc1 = np.where(bnd[:, :, None], dummy + 1 + comp, of + gc1)
        R[gi, p0, fc0] = np.where(intr, K0, np.where(isneu[:, :, None], -K0, 0.0))
        R[gi, p0, fc1] = -K1
    else:
        ncols = of
    R = R[:, :n2, :ncols]

    scale = np.abs(M).sum(axis=2)
    if np.any(scale == 0):
        bad = batch.nodes[np.any(scale == 0, axis=1)]
        raise DiscretizationError(f"empty local equations in the interaction regions of nodes {format_ids(bad)}")
    inv_scale = (1.0 / scale)[:, :, None]
    M = M * inv_scale
    R = R * inv_scale

    # output rows: subface flux -n.K_K0 g_K0 (s rows), trace increment d0.g_K0 (nb rows)
    W = np.zeros((G, s + nb, n2 + 2))
    W[gi, np.arange(s)[None, :, None], gc0] = -K0
    if nb:
        W[gi, s + np.arange(nb)[None, :, None], np.take_along_axis(gc0, jb[:, :, None], 1)] = \
            np.take_along_axis(D0, jb[:, :, None], 1)
    W = W[:, :, :n2]
    try:
        Y = np.linalg.solve(np.swapaxes(M, 1, 2), np.swapaxes(W, 1, 2))  # M^-T W^T
    except np.linalg.LinAlgError:
        cond = np.linalg.cond(M)
        bad = batch.nodes[~(cond < 1e14)]
        raise DiscretizationError(f"singular MPFA local systems at nodes {format_ids(bad)} "
                                  "(degenerate cells or inconsistent boundary types)") from None
    X = np.swapaxes(Y, 1, 2) @ R  # W M^-1 R: (G, s + nb, ncols)
    finite = np.all(np.isfinite(X), axis=(1, 2))
    if not finite.all():
        raise DiscretizationError(f"MPFA local systems at nodes {format_ids(batch.nodes[~finite])} "
                                  "gave non-finite transmissibilities (degenerate cells?)")

    face = sf_face[sf]  # (G, s)
    cells = batch.subcells // 3  # (G, m)
    parts["flux"].append((face, cells, X[:, :s, :m]))
    if with_vs:
        fcols = (2 * cells[:, :, None] + np.arange(2)[None, None, :]).reshape(G, n2)
        Xf = X[:, :s, of:]
        Xf[gi, np.arange(s)[None, :, None], gc0] += K0  # direct part + n.K_K0 f_K0
        parts["vs"].append((face, fcols, Xf))
    if nb:
        face_b = np.take_along_axis(face, jb, 1)  # (G, nb)
        k0b = np.take_along_axis(k0, jb, 1)
        parts["bflux"].append((face, face_b, X[:, :s, m:of]))
        Xc = X[:, s:, :m]
        Xc[gi2, np.arange(nb)[None, :], k0b] += 1.0  # trace: p_K0 + d0.g_K0
        parts["pc"].append((face_b, cells, 0.5 * Xc))  # face value = mean of its 2 subfaces
        parts["pf"].append((face_b, face_b, 0.5 * X[:, s:, m:of]))
        if with_vs:
            parts["pvs"].append((face_b, fcols, 0.5 * X[:, s:, of:]))
