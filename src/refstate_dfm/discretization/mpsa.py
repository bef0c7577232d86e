"""MPSA-W: multi-point stress approximation with weak symmetry on 2D triangle grids.

Conventions (see ``docs/mechanics_discretization.md``):

* Unknowns are interleaved: ``u[2 c + i]`` is component ``i`` of the displacement of cell ``c``;
  face quantities are ``[2 f + i]``.
* ``T = stress @ u + bound_stress @ bc`` is the traction ``sigma . n_f`` *integrated over face
  f*, with ``n_f = grid.face_normals[f] / |f|`` (so it acts on ``face_cells[f, 0]`` from the
  side the normal points to; outward on boundary faces), in global components.
* ``bc[2 f + k]`` is the boundary datum of component ``k`` in the face basis of the
  :class:`~refstate_dfm.discretization.mechanics_bc.VectorBC`: displacement (Dirichlet) or the
  force on the face from outside the domain (Neumann). On Neumann components,
  ``basis[f] @ T_f`` equals the data exactly.
* Momentum balance per cell: ``grid.divergence(dim=2) @ T + body_force * |K| = 0``.

Method (Nordbotten 2014; weak symmetry after Keilegavlen & Nordbotten 2017): in the
interaction region of every node, each subcell carries a constant gradient ``G_K``; the
local system imposes traction and displacement continuity on interior subfaces (at the
continuity points ``x_f + eta (x_v - x_f)``) and the boundary conditions on boundary
subfaces (at face midpoints). The implementation eliminates the displacement continuity by
taking the displacements at the continuity points as local unknowns (see :class:`_Context`),
so each region solves a system of size 2 x (number of subfaces). Hooke's law is split
``C = Cs + Ca`` (:meth:`Stiffness.split`);
``Cs`` acts on the subcell gradient and ``Ca`` (the transposed off-diagonal coefficients) on
the volume-weighted region average ``Gbar``, so the subface traction is
``n . (Cs_K : G_K + Ca_K : Gbar)``. All regions of equal shape are assembled as stacked
arrays, row-scaled and solved with one batched ``numpy.linalg.solve`` call per chunk.

Crack tips (optional, ``tip_width``): at a node where a split fracture ends inside the domain,
the region's fan is open at a slit (its two boundary subfaces are the fracture's two walls, on
coincident faces). With ``tip_width`` set, each subcell ``i`` there sees its own average
``Gbar_i = sum_k w_ik G_k`` with the weights ``w_ik ~ |K_k| exp(-((theta_i - theta_k) /
tip_width)^2)``, ``theta`` the angle of the cell centre around the tip from the direction ahead
of it (the slit at +-pi), so the two walls' gradients, discontinuous across the crack, are not
averaged together while the cells ahead of the tip still are (exact for linear displacement like
the plain average). A trade-off, measured (docs/mechanics_discretization.md §3): on the sliding
compression crack the contact traction with the tips included improves 3-4x (10.9 % -> 3.75 %
at 80 fracture cells) and the slip error slightly (0.79 % -> 0.77 %), but Sneddon's opening
(mode I) gets worse (1.1e-3 -> 5.0e-3 at a/h = 40), so the default is the plain average
(``tip_width = None``).

The same local solves give the Biot operators (:mod:`refstate_dfm.discretization.biot`):
pressure enters the right-hand sides through jumps of ``alpha p`` across subfaces.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
import scipy.sparse as sps

from ..grids.grid import Grid
from .errors import DiscretizationError, format_ids
from .mechanics_bc import resolve_vector_bc
from .stiffness import Stiffness
from .subcell import SubcellTopology

__all__ = ["MechanicsDiscretization", "mpsa", "discretize_mpsa_biot"]

#: Regions per batched solve (bounds the memory of the stacked dense arrays).
CHUNK = 16384
#: Condition number (of the row-scaled local matrix) above which a region's Neumann rows drop
#: the region-averaged Ca part (see ``_Context.process``).
COND_LIMIT = 1e10
#: The suggested angular width (rad) of the region average in a crack tip's open fan (module
#: docstring), where it is used (``tip_width``; off by default): the compression crack's
#: tips-included t_n error at 80 fracture cells is 6.6 / 3.7 / 3.8 / 5.0 / 6.6 / 9.0 % at widths
#: 0.5 / 1.5 / 2 / 3 / 4 / 6 (10.9 % without), its slip error lowest (0.75-0.77 %) at 2-4.
TIP_WIDTH = 2.0


@dataclass(frozen=True, eq=False)
class MechanicsDiscretization:
    """MPSA operators of one grid (CSR). Shapes: Nc cells, Nf faces.

    ``stress`` (2Nf x 2Nc), ``bound_stress`` (2Nf x 2Nf): face tractions, ``T = stress @ u +
    bound_stress @ bc`` (global components, integrated over the face, along the face normal).
    ``bound_displacement_cell`` (2Nf x 2Nc), ``bound_displacement_face`` (2Nf x 2Nf):
    displacement at the midpoint of *boundary* faces (rows of interior faces are empty): the
    local continuity-point unknown of the face's two subfaces, averaged (exact for linear
    fields; on Dirichlet components it returns the data; needed on fracture walls for the
    jump).
    ``stress_cell`` (3Nc x 2Nc), ``stress_cell_bound`` (3Nc x 2Nf) (computed on first access):
    cell stress ``[3 c + (xx, yy, xy)]`` recovered from the face tractions,
    ``sigma_K = sym( sum_f s_Kf T_f (x_f - x_K)^T ) / |K|`` (exact for constant stress).
    """

    stress: sps.csr_matrix
    bound_stress: sps.csr_matrix
    bound_displacement_cell: sps.csr_matrix
    bound_displacement_face: sps.csr_matrix
    grid: Grid
    #: Nodes whose interaction region could not carry the region-averaged ``Ca`` part on its
    #: Neumann rows (single-cell corners with Neumann data, e.g. rollers on both sides); their
    #: Neumann rows use ``Cs`` only, as PorePy does on every Neumann row. Exactness for linear
    #: fields there needs zero shear in the corner cell's gradient.
    reduced_symmetry_nodes: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))

    @property
    def num_cells(self) -> int:
        return self.grid.num_cells

    @property
    def num_faces(self) -> int:
        return self.grid.num_faces

    def traction(self, u: np.ndarray, bc: np.ndarray) -> np.ndarray:
        """Face tractions (2 Nf,) for displacement ``u`` (2 Nc,) and data ``bc`` (2 Nf,)."""
        return self.stress @ u + self.bound_stress @ bc

    def momentum_matrix(self) -> sps.csr_matrix:
        """``div @ stress``: the cell force balance operator (2 Nc x 2 Nc)."""
        return (self.grid.divergence(dim=2) @ self.stress).tocsr()

    @cached_property
    def stress_recovery(self) -> sps.csr_matrix:
        """(3 Nc x 2 Nf): cell stress (xx, yy, xy) from face tractions (see class docstring)."""
        return stress_recovery_matrix(self.grid)

    @cached_property
    def stress_cell(self) -> sps.csr_matrix:
        return (self.stress_recovery @ self.stress).tocsr()

    @cached_property
    def stress_cell_bound(self) -> sps.csr_matrix:
        return (self.stress_recovery @ self.bound_stress).tocsr()


def stress_recovery_matrix(grid: Grid) -> sps.csr_matrix:
    """(3 Nc x 2 Nf) map from face tractions ``T`` to cell stresses ``[3 c + (xx, yy, xy)]``.

    ``sigma_K = sym( sum_f s_Kf T_f (x_f - x_K)^T ) / |K|`` with ``s_Kf`` the outward sign; by
    the divergence theorem this is exact when the stress is constant over the cell.
    """
    nc = grid.num_cells
    f = grid.cell_faces  # (Nc, 3)
    sgn = grid.cell_face_signs
    d = grid.face_centers[f] - grid.cell_centers[:, None, :]  # (Nc, 3, 2)
    w = sgn[..., None] * d / grid.cell_volumes[:, None, None]  # (Nc, 3, 2)
    # xx = sum T_x d_x ; yy = sum T_y d_y ; xy = 0.5 sum (T_x d_y + T_y d_x)
    rows, cols, vals = [], [], []
    c = np.arange(nc)[:, None]
    for comp, terms in ((0, ((0, 0, 1.0),)), (1, ((1, 1, 1.0),)), (2, ((0, 1, 0.5), (1, 0, 0.5)))):
        for tcomp, dcomp, fac in terms:
            rows.append(np.broadcast_to(3 * c + comp, f.shape).ravel())
            cols.append((2 * f + tcomp).ravel())
            vals.append((fac * w[..., dcomp]).ravel())
    return sps.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                          shape=(3 * nc, 2 * grid.num_faces))


@dataclass(frozen=True, eq=False)
class _BiotParts:
    div_u: sps.csr_matrix
    bound_div_u: sps.csr_matrix
    grad_p: sps.csr_matrix
    stabilization: sps.csr_matrix
    bound_displacement_pressure: sps.csr_matrix


def _as_stiffness(stiffness, num_cells: int) -> Stiffness:
    if not isinstance(stiffness, Stiffness):
        stiffness = Stiffness(np.asarray(stiffness, dtype=float))
    return stiffness.validate(num_cells)


def mpsa(grid: Grid, stiffness, bc, *, eta: float = 1.0 / 3.0,
         topology: SubcellTopology | None = None,
         tip_width: float | None = None) -> MechanicsDiscretization:
    """MPSA-W discretization of linear elasticity on ``grid``; see the module docstring.

    ``stiffness``: :class:`~refstate_dfm.discretization.stiffness.Stiffness` (e.g. from
    :func:`~refstate_dfm.discretization.stiffness.isotropic_stiffness`) or an (Nc, 4, 4) array;
    ``bc``: :class:`~refstate_dfm.discretization.mechanics_bc.VectorBC` (only its types and
    basis are used; the data enters through ``bound_*`` matrices). ``eta``: continuity-point
    parameter of interior subfaces; ``topology``: a :class:`SubcellTopology` of ``grid`` to reuse
    (e.g. the one MPFA used; its ``eta`` is then used); ``tip_width``: the angular width (rad) of
    the region average at crack tips (module docstring; None, the default: the plain average;
    :data:`TIP_WIDTH` is the measured choice).
    """
    mech, _ = discretize_mpsa_biot(grid, stiffness, bc, alpha=None, eta=eta, topology=topology,
                                   tip_width=tip_width)
    return mech


def discretize_mpsa_biot(grid: Grid, stiffness, bc, *, alpha=None, eta: float = 1.0 / 3.0,
                         topology: SubcellTopology | None = None, tip_width: float | None = None):
    """Both MPSA and (if ``alpha`` is given) the Biot operators from one set of local solves.

    Returns ``(MechanicsDiscretization, _BiotParts | None)``; use :func:`mpsa` or
    :func:`refstate_dfm.discretization.biot.biot` instead of calling this directly.
    """
    nc = grid.num_cells
    stiff = _as_stiffness(stiffness, nc)
    dmask, nmask, basis = resolve_vector_bc(bc, grid)
    biot = alpha is not None
    if biot:
        alpha = np.broadcast_to(np.asarray(alpha, dtype=float), (nc,)).copy()
        bad = np.flatnonzero(~np.isfinite(alpha))
        if bad.size:
            raise DiscretizationError(f"Biot coefficient is not finite in cells {format_ids(bad)}")
    else:
        alpha = np.zeros(nc)
    topo = topology if topology is not None else SubcellTopology(grid, eta=eta)
    if topo.grid is not grid:
        raise DiscretizationError("the subcell topology belongs to another grid")
    if tip_width is not None and not (float(tip_width) > 0 and np.isfinite(tip_width)):
        raise DiscretizationError(f"tip_width must be a positive angle (rad) or None, got {tip_width}")
    cs, ca = stiff.split()
    ctx = _Context(grid, topo, cs, ca, dmask, nmask, basis, alpha, biot)
    for batch in topo.batches:
        ahead = crack_tip_directions(grid, topo, batch) if tip_width is not None else None
        tips = np.flatnonzero(np.isfinite(ahead[:, 0])) if ahead is not None else np.zeros(0, dtype=np.int64)
        plain = np.setdiff1d(np.arange(batch.size), tips)
        for start in range(0, plain.size, CHUNK):
            ctx.process(batch, plain[start:start + CHUNK])
        for start in range(0, tips.size, CHUNK):
            sel = tips[start:start + CHUNK]
            ctx.process(batch, sel, ahead=ahead[sel], width=float(tip_width))
    return ctx.finish()


def crack_tip_directions(grid: Grid, topo: SubcellTopology, batch) -> np.ndarray:
    """(G, 2): for each region of ``batch`` whose fan is open at a slit (exactly two boundary
    subfaces, on distinct faces with the same centre: the two walls of a fracture ending at the
    node), the unit vector from the walls' centre to the node (ahead of the tip); NaN elsewhere."""
    out = np.full((batch.size, 2), np.nan)
    bnd = batch.incidence[:, :, 1] < 0
    if batch.size == 0 or not np.all(bnd.sum(axis=1) == 2):
        return out
    jb = np.argsort(~bnd, axis=1, kind="stable")[:, :2]
    faces = np.take_along_axis(topo.subface_face[batch.subfaces], jb, axis=1)  # (G, 2)
    xf = grid.face_centers[faces]
    d = grid.nodes[batch.nodes] - xf[:, 0]
    dist = np.hypot(d[:, 0], d[:, 1])
    gap = np.hypot(*(xf[:, 1] - xf[:, 0]).T)
    slit = (faces[:, 0] != faces[:, 1]) & (gap <= 1e-9 * dist) & (dist > 0)
    out[slit] = d[slit] / dist[slit, None]
    return out


# ---------------------------------------------------------------------- internals
class _Collector:
    """Blocks of one sparse output matrix, assembled by a single summation product at the end.

    Each call adds, per region ``g``, a dense block ``vals[g]`` (R x C) at global rows
    ``rows[g]`` and columns ``cols[g]``. Within a region rows and columns are distinct, so the
    blocks form a duplicate-free CSR matrix (one row per region row); rows shared between
    regions (a face has two subfaces, a cell three subcells) are summed by ``S @ M`` with the
    0/1 matrix ``S``: no COO sort.
    """

    def __init__(self, shape):
        self.shape = shape
        self.rows, self.cols, self.vals, self.widths = [], [], [], []

    def add(self, rows: np.ndarray, cols: np.ndarray, vals: np.ndarray) -> None:
        """``rows`` (G, R), ``cols`` (G, C), ``vals`` (G, R, C)."""
        g, r, c = vals.shape
        if c == 0 or r == 0:
            return
        self.rows.append(rows.reshape(-1))
        self.cols.append(np.broadcast_to(cols[:, None, :], (g, r, c)).reshape(-1))
        self.vals.append(np.ascontiguousarray(vals).reshape(-1))
        self.widths.append(np.full(g * r, c, dtype=np.int64))

    def matrix(self) -> sps.csr_matrix:
        if not self.rows:
            return sps.csr_matrix(self.shape)
        rows = np.concatenate(self.rows)
        idx_t = np.int32 if max(self.shape) < 2**31 - 1 else np.int64
        indptr = np.zeros(rows.size + 1, dtype=np.int64)
        np.cumsum(np.concatenate(self.widths), out=indptr[1:])
        if indptr[-1] < 2**31 - 1:
            indptr = indptr.astype(idx_t)
        m = sps.csr_matrix((np.concatenate(self.vals), np.concatenate(self.cols).astype(idx_t), indptr),
                           shape=(rows.size, self.shape[1]))
        s = sps.csr_matrix((np.ones(rows.size), (rows, np.arange(rows.size))),
                           shape=(self.shape[0], rows.size))
        out = (s @ m).tocsr()
        out.eliminate_zeros()
        out.sort_indices()
        return out


def _traction_operator(n: np.ndarray) -> np.ndarray:
    """(..., 2, 4) matrix mapping flat sigma (or G) to sigma . n (or G n)."""
    out = np.zeros(n.shape[:-1] + (2, 4))
    out[..., 0, 0] = n[..., 0]
    out[..., 0, 1] = n[..., 1]
    out[..., 1, 2] = n[..., 0]
    out[..., 1, 3] = n[..., 1]
    return out


class _Context:
    """Discretizes batches of interaction regions and collects the output blocks.

    Local unknowns of a region: the displacement ``w_j`` (2 components) at the continuity
    point of every subface ``j``. The gradient of subcell ``i`` is the linear interpolant
    through ``(x_K, u_K)`` and its two subfaces' ``(x_j, w_j)``:
    ``G_i = sum_m (w_{j_m} - u_K) r_{i,m}^T`` with ``r_{i,m}`` the rows of
    ``[x_{j_0} - x_K, x_{j_1} - x_K]^{-1}``. This builds displacement continuity at the
    continuity points into the unknowns, leaving 2 equations per subface: traction continuity
    (interior), or the boundary condition per component in the face basis (boundary). It is
    the same scheme as the gradient-unknown form (Nordbotten 2014), with systems of size
    ``2 n_subfaces`` instead of ``4 n_subcells``.
    """

    def __init__(self, grid, topo, cs, ca, dmask, nmask, basis, alpha, biot):
        self.grid, self.topo = grid, topo
        self.cs, self.ca = cs, ca
        self.dmask, self.nmask, self.basis = dmask, nmask, basis
        self.alpha, self.biot = alpha, biot
        self.fallback_nodes = []
        nc, nf = grid.num_cells, grid.num_faces
        self.nc, self.nf = nc, nf
        self.out = {
            "stress": _Collector((2 * nf, 2 * nc)),
            "bound_stress": _Collector((2 * nf, 2 * nf)),
            "bound_displacement_cell": _Collector((2 * nf, 2 * nc)),
            "bound_displacement_face": _Collector((2 * nf, 2 * nf)),
        }
        if biot:
            self.out.update({
                "div_u": _Collector((nc, 2 * nc)),
                "bound_div_u": _Collector((nc, 2 * nf)),
                "stabilization": _Collector((nc, nc)),
                "grad_p": _Collector((2 * nf, nc)),
                "bound_displacement_pressure": _Collector((2 * nf, nc)),
            })
        self.sf_normal = topo.subface_normal
        self.sf_point = topo.continuity_points
        self.sf_face = topo.subface_face
        self.sc_cell = topo.subcell_cell
        self.xc = grid.cell_centers
        self.xf = grid.face_centers
        # Is Ca the same in every cell? Then the Ca parts of interior traction-continuity rows
        # cancel exactly (both sides see the same region average) and are skipped.
        self.ca_uniform = bool(np.all(ca == ca[:1])) if ca.shape[0] else True
        scale = np.abs(ca).reshape(ca.shape[0], -1).max(axis=1) if ca.shape[0] else np.zeros(0)
        self.ca_scale = np.where(scale > 0, scale / (scale.max() if scale.size else 1.0), 1.0)

    # ------------------------------------------------------------------
    def average_weights(self, cells: np.ndarray, nodes: np.ndarray, ahead: np.ndarray | None,
                        width: float) -> np.ndarray:
        """(G, m, nsc): the weights of the region average ``Gbar`` over the subcells, one row
        (m = 1) or, at crack tips (``ahead``: the direction ahead of each tip), one row per
        subcell (m = nsc), weighted by angle (module docstring). Each row sums to 1."""
        # subcell volume x the cell's stiffness scale, so that in a region across a stiffness
        # jump the rotation of soft cells does not load the stiff cells through their Ca (volume
        # weights alone gave rigid-mode reactions of 4.6e3 x the load at contrast 1e8); in
        # homogeneous rock these are the volume weights
        wvol = self.grid.cell_volumes[cells] * self.ca_scale[cells]
        if ahead is None:
            return (wvol / wvol.sum(axis=1, keepdims=True))[:, None, :]
        d = self.xc[cells] - self.grid.nodes[nodes][:, None, :]
        left = np.column_stack([-ahead[:, 1], ahead[:, 0]])
        theta = np.arctan2(np.einsum("gkj,gj->gk", d, left), np.einsum("gkj,gj->gk", d, ahead))
        w = np.exp(-(((theta[:, :, None] - theta[:, None, :]) / width) ** 2)) * wvol[:, None, :]
        return w / w.sum(axis=2, keepdims=True)

    def process(self, batch, sel: np.ndarray, ahead: np.ndarray | None = None, width: float = TIP_WIDTH) -> None:
        subcells = batch.subcells[sel]
        subfaces = batch.subfaces[sel]
        inc = batch.incidence[sel]
        G, nsc = subcells.shape
        nsf = subfaces.shape[1]
        nodes = batch.nodes[sel]
        gi = np.arange(G)[:, None]
        ji = np.arange(nsf)[None, :]
        cells = self.sc_cell[subcells]  # (G, nsc)
        faces = self.sf_face[subfaces]  # (G, nsf)
        bnd = inc[:, :, 1] < 0
        it = ~bnd
        itf = it.astype(float)
        nb = int(bnd[0].sum()) if G else 0
        if not np.all(bnd.sum(axis=1) == nb):
            raise DiscretizationError("interaction regions of one batch differ in boundary subfaces")
        # -------- subcell -> its two subfaces (local ids)
        side_sc = inc.reshape(G, 2 * nsf)  # (G, 2 nsf): subcell at (j, side)
        valid = side_sc >= 0
        cnt = np.zeros((G, nsc + 1), dtype=np.int64)
        np.add.at(cnt, (np.broadcast_to(gi, side_sc.shape), np.where(valid, side_sc, nsc)), 1)
        if not np.all(cnt[:, :nsc] == 2):
            bad = np.flatnonzero(np.any(cnt[:, :nsc] != 2, axis=1))
            raise DiscretizationError(
                f"interaction regions of nodes {format_ids(nodes[bad])} are not fans of triangles "
                "(a subcell without exactly two subfaces at its node)")
        if 2 * nsf != 2 * nsc + nb:  # closed fan: nsf = nsc; open fan: one more subface per fan
            raise DiscretizationError(
                f"interaction regions of nodes {format_ids(nodes)} have {nsc} subcells, {nsf} subfaces "
                f"and {nb} boundary subfaces: not closed or open fans")
        key = np.where(valid, side_sc, nsc) * (2 * nsf) + np.arange(2 * nsf)
        sjm = (np.argsort(key, axis=1, kind="stable")[:, : 2 * nsc] // 2).reshape(G, nsc, 2)
        s0 = inc[:, :, 0]
        s1 = np.where(bnd, 0, inc[:, :, 1])  # clipped; masked by ``it``
        c0 = np.take_along_axis(cells, s0, axis=1)  # (G, nsf)
        c1 = np.take_along_axis(cells, s1, axis=1)

        # -------- interpolation: G_i[a, b] = sum_m r[i, m, b] (w[j_m, a] - u[i, a])
        xK = self.xc[cells]
        xt = self.sf_point[subfaces]
        dv = xt[gi[:, :, None], sjm] - xK[:, :, None, :]  # (G, nsc, 2(m), 2)
        det = dv[:, :, 0, 0] * dv[:, :, 1, 1] - dv[:, :, 0, 1] * dv[:, :, 1, 0]
        r = np.empty_like(dv)
        r[:, :, 0, 0] = dv[:, :, 1, 1]
        r[:, :, 0, 1] = -dv[:, :, 1, 0]
        r[:, :, 1, 0] = -dv[:, :, 0, 1]
        r[:, :, 1, 1] = dv[:, :, 0, 0]
        r /= det[:, :, None, None]
        rsum = r[:, :, 0] + r[:, :, 1]  # (G, nsc, 2(b))
        n = self.sf_normal[subfaces]
        N = _traction_operator(n)  # (G, nsf, 2, 4)
        E = self.basis[faces]  # (G, nsf, 2, 2)
        isd = self.dmask[faces] & bnd[..., None]
        isn = self.nmask[faces] & bnd[..., None]
        has_neu = bool(isn.any())
        wavg = self.average_weights(cells, nodes, ahead, width)  # (G, m, nsc)
        m = wavg.shape[1]
        nw = 2 * nsf
        ncol_u, ncol_b = 2 * nsc, 2 * nb
        ncol_p = nsc if self.biot else 0
        ncols = ncol_u + ncol_b + ncol_p

        def through(K, Gb, side):
            """``K : Gbar`` on every row (j, t): K (G, 2 nsf, 4), Gb (G, m, 4, cols), the average
            of subface j's subcell ``side`` (the region's one average where m = 1)."""
            if m == 1:
                return K @ Gb[:, 0]
            return (K.reshape(G, nsf, 2, 4) @ Gb[gi, side]).reshape(G, nw, -1)

        def side_operator(K, sub):
            """``K : G_sub`` as (w-part (G, nsf, 2, nsf, 2), u-part (G, nsf, 2, nsc, 2))."""
            Kr = K.reshape(G, nsf, 2, 2, 2)  # [t, a, b]
            rs = r[gi, sub]  # (G, nsf, 2(m), 2(b))
            W = (Kr[:, :, None, :, :, 0] * rs[:, :, :, None, None, 0]
                 + Kr[:, :, None, :, :, 1] * rs[:, :, :, None, None, 1])  # (G, nsf, m, t, a)
            Aw = np.zeros((G, nsf, 2, nsf, 2))
            cols = sjm[gi, sub]
            Aw[gi, ji, :, cols[:, :, 0], :] = W[:, :, 0]
            Aw[gi, ji, :, cols[:, :, 1], :] += W[:, :, 1]
            Au = np.zeros((G, nsf, 2, nsc, 2))
            Au[gi, ji, :, sub, :] = -(W[:, :, 0] + W[:, :, 1])
            return Aw, Au

        # region-average gradients Gbar_i = sum_k wavg_ik G_k as (w-part (G, m, 4, 2nsf), u-part
        # (G, m, 4, 2nsc))
        onehot = (sjm[..., None] == np.arange(nsf)).astype(float)  # (G, nsc, 2(m), nsf)
        if m == 1:
            cw = np.einsum("gimb,gimj->gbj", wavg[:, 0, :, None, None] * r, onehot)[:, None]
        else:
            rk = np.einsum("gkmb,gkmj->gkbj", r, onehot).reshape(G, nsc, 2 * nsf)
            cw = (wavg @ rk).reshape(G, m, 2, nsf)  # (G, m, 2(b), nsf)
        Gbw = np.zeros((G, m, 2, 2, nsf, 2))
        Gbw[:, :, 0, :, :, 0] = cw
        Gbw[:, :, 1, :, :, 1] = cw
        Gbw = Gbw.reshape(G, m, 4, nw)
        Gbu = np.zeros((G, m, 2, 2, nsc, 2))
        cu = -wavg[:, :, None, :] * np.swapaxes(rsum, 1, 2)[:, None]  # (G, m, 2(b), nsc)
        Gbu[:, :, 0, :, :, 0] = cu
        Gbu[:, :, 1, :, :, 1] = cu
        Gbu = Gbu.reshape(G, m, 4, ncol_u)

        NC0 = N @ self.cs[c0]  # side-0 traction per unit gradient
        A0w, A0u = side_operator(NC0, s0)  # traction n.Cs0 G0 on every subface
        A0w = A0w.reshape(G, nw, nw)
        A0u = A0u.reshape(G, nw, ncol_u)
        NCa0 = (N @ self.ca[c0]).reshape(G, nw, 4)
        # -------- local matrix (rows (j, t)) and u right-hand side (moved to the rhs: minus)
        rowi = np.repeat(itf, 2, axis=1)[:, :, None]  # interior rows
        A = A0w * rowi
        Ru = -A0u * rowi
        A1w, A1u = side_operator(N @ self.cs[c1], s1)
        A -= A1w.reshape(G, nw, nw) * rowi
        Ru += A1u.reshape(G, nw, ncol_u) * rowi
        # Ca parts of the interior rows, n.(Ca0 Gbar_s0 - Ca1 Gbar_s1): where both sides see
        # the region's one average (m = 1) that is n.(Ca0 - Ca1) Gbar, zero in uniform Ca
        if m == 1 and not self.ca_uniform:
            Kd = ((N @ (self.ca[c0] - self.ca[c1])).reshape(G, nw, 4)) * rowi
            A += through(Kd, Gbw, s0)
            Ru -= through(Kd, Gbu, s0)
        elif m > 1:
            K0, K1 = (N @ self.ca[c0]).reshape(G, nw, 4) * rowi, (N @ self.ca[c1]).reshape(G, nw, 4) * rowi
            A += through(K0, Gbw, s0) - through(K1, Gbw, s1)
            Ru -= through(K0, Gbu, s0) - through(K1, Gbu, s1)
        if nb:
            EE = np.zeros((G, nsf, 2, nsf, 2))
            EE[gi, ji, :, ji, :] = E
            EE = EE.reshape(G, nw, nw)  # block-diagonal face bases
            rown = isn.reshape(G, nw)[:, :, None].astype(float)
            rowd = isd.reshape(G, nw)[:, :, None].astype(float)
            A += rown * (EE @ A0w) + rowd * EE  # Neumann: e_k . traction; Dirichlet: e_k . w_j
            Ru -= rown * (EE @ A0u)
        if has_neu:
            Kn = rown * (EE @ NCa0)
            An = A + through(Kn, Gbw, s0)
            Run = Ru - through(Kn, Gbu, s0)
            sc = np.abs(An).sum(axis=2, keepdims=True)
            ok = np.linalg.cond(An / np.where(sc > 0, sc, 1.0)) < COND_LIMIT
            if not ok.all():
                self.fallback_nodes.append(nodes[~ok])
            A = np.where(ok[:, None, None], An, A)
            Ru = np.where(ok[:, None, None], Run, Ru)
        # -------- boundary data and pressure right-hand sides
        bslot = np.where(bnd, np.cumsum(bnd, axis=1) - 1, 0)
        Rb = np.zeros((G, nsf, 2, nb, 2))
        if nb:
            coef = np.where(isd, 1.0, np.where(isn, 0.5, 0.0))
            for k in range(2):
                Rb[gi, ji, k, bslot, k] = coef[:, :, k]
        parts = [Ru, Rb.reshape(G, nw, ncol_b)]
        if self.biot:
            a0 = self.alpha[c0]
            a1 = self.alpha[c1]
            Rp = np.zeros((G, nsf, 2, nsc))
            Rp[gi, ji, :, s0] = (a0 * itf)[..., None] * n
            Rp[gi, ji, :, s1] -= (a1 * itf)[..., None] * n
            if nb:
                En = np.einsum("gjkl,gjl->gjk", E, n)
                Rp[gi, ji, :, s0] += np.where(isn, a0[..., None] * En, 0.0)
            parts.append(Rp.reshape(G, nw, nsc))
        R = np.concatenate(parts, axis=2)

        # -------- solve (row-scaled)
        scale = np.abs(A).sum(axis=2)
        if np.any(scale == 0):
            bad = np.flatnonzero(np.any(scale == 0, axis=1))
            raise DiscretizationError(
                f"empty local equation in the interaction regions of nodes {format_ids(nodes[bad])}")
        A /= scale[:, :, None]
        R /= scale[:, :, None]
        try:
            X = np.linalg.solve(A, R)  # (G, 2 nsf, ncols): w as a function of (u, bc, p)
        except np.linalg.LinAlgError:
            cond = np.linalg.cond(A)
            bad = np.flatnonzero(~(cond < 1e14))
            raise DiscretizationError(
                f"singular local MPSA system in the interaction regions of nodes {format_ids(nodes[bad])} "
                "(degenerate cells, or boundary conditions that leave a local rigid mode free)") from None
        if not np.all(np.isfinite(X)):
            bad = np.flatnonzero(~np.all(np.isfinite(X), axis=(1, 2)))
            raise DiscretizationError(
                f"singular local MPSA system in the interaction regions of nodes {format_ids(nodes[bad])}")

        # -------- outputs
        colu = (2 * cells[:, :, None] + np.arange(2)).reshape(G, ncol_u)
        jb = np.argsort(~bnd, axis=1, kind="stable")[:, :nb]  # boundary subfaces in slot order
        bf = np.take_along_axis(faces, jb, axis=1)
        colb = (2 * bf[:, :, None] + np.arange(2)).reshape(G, ncol_b)
        su, sb, sp = slice(0, ncol_u), slice(ncol_u, ncol_u + ncol_b), slice(ncol_u + ncol_b, ncols)
        Gbar = Gbw @ X[:, None]  # (G, m, 4, ncols)
        Gbar[..., su] += Gbu
        # subface traction from side 0: n.(Cs0 G0 + Ca0 Gbar_s0) - alpha0 p0 n
        T = A0w @ X + through(NCa0, Gbar, s0)
        T[:, :, su] += A0u
        T = T.reshape(G, nsf, 2, ncols)
        if self.biot:
            T[gi, ji, :, ncol_u + ncol_b + s0] -= self.alpha[c0][..., None] * n
        if nb:
            Tb = E[gi, jb] @ T[gi, jb]  # face basis
            nbm = isn[gi, jb]
            Tb = np.where(nbm[..., None], 0.0, Tb)
            gg, bb, kk = np.nonzero(nbm)
            Tb[gg, bb, kk, ncol_u + 2 * bb + kk] = 0.5
            T[gi, jb] = np.swapaxes(E[gi, jb], 2, 3) @ Tb
        rows_t = (2 * faces[:, :, None] + np.arange(2)).reshape(G, nw)
        T = T.reshape(G, nw, ncols)
        self.out["stress"].add(rows_t, colu, T[:, :, su])
        self.out["bound_stress"].add(rows_t, colb, T[:, :, sb])
        if self.biot:
            self.out["grad_p"].add(rows_t, cells, T[:, :, sp])
        if nb:
            # boundary continuity points are the face midpoints: the unknown w_j is the face
            # displacement there (half per subface)
            U = 0.5 * X.reshape(G, nsf, 2, ncols)[gi, jb].reshape(G, 2 * nb, ncols)
            rows_u = (2 * bf[:, :, None] + np.arange(2)).reshape(G, 2 * nb)
            self.out["bound_displacement_cell"].add(rows_u, colu, U[:, :, su])
            self.out["bound_displacement_face"].add(rows_u, colb, U[:, :, sb])
            if self.biot:
                self.out["bound_displacement_pressure"].add(rows_u, cells, U[:, :, sp])
        if self.biot:
            # volume-integrated divergence: sum over subcells of |K|/3 tr(G_i)
            w3 = self.grid.cell_volumes[cells] / 3.0
            Dw = np.einsum("gima,gimj->gija", w3[:, :, None, None] * r, onehot)  # (G, nsc, nsf, 2)
            Dv = Dw.reshape(G, nsc, nw) @ X  # (G, nsc, ncols)
            Du = np.zeros((G, nsc, nsc, 2))
            ii = np.arange(nsc)
            Du[:, ii, ii, :] = -w3[:, :, None] * rsum
            Dv[:, :, su] += Du.reshape(G, nsc, ncol_u)
            self.out["div_u"].add(cells, colu, Dv[:, :, su])
            self.out["bound_div_u"].add(cells, colb, Dv[:, :, sb])
            self.out["stabilization"].add(cells, cells, self.alpha[cells][..., None] * Dv[:, :, sp])

    def finish(self):
        m = {k: c.matrix() for k, c in self.out.items()}
        mech = MechanicsDiscretization(
            stress=m["stress"], bound_stress=m["bound_stress"],
            bound_displacement_cell=m["bound_displacement_cell"],
            bound_displacement_face=m["bound_displacement_face"],
            grid=self.grid,
            reduced_symmetry_nodes=np.sort(np.concatenate(self.fallback_nodes)).astype(np.int64)
            if self.fallback_nodes else np.zeros(0, dtype=np.int64))
        parts = None
        if self.biot:
            parts = _BiotParts(div_u=m["div_u"], bound_div_u=m["bound_div_u"], grad_p=m["grad_p"],
                               stabilization=m["stabilization"],
                               bound_displacement_pressure=m["bound_displacement_pressure"])
        return mech, parts
