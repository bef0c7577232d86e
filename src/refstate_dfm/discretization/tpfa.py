"""Two-point flux approximation with the interface of :func:`.mpfa.mpfa`.

Half transmissibility of cell K at face f (``d = x_f - x_K``, ``n`` the face normal oriented
out of K, scaled by the face length):

    t_K,f = n . K_K d / |d|^2.

With the extrapolated face potential ``a_K = p_K + f_K . d`` (``f`` the cell-wise vector source),
the flux out of K is ``t_K (a_K - p_f)``; eliminating the face pressure gives on interior faces

    q = T (a_0 - a_1),   T = t_0 t_1 / (t_0 + t_1)   (harmonic),

on Dirichlet faces ``q = t_0 (a_0 - p_D)``, on Neumann faces ``q = q_N`` and the trace
``p_f = a_0 - q_N / t_0``. Hydrostatic pressure (continuous, piecewise linear with gradient f)
gives ``a_0 = a_1 = p(x_f)`` and thus zero flux, also for piecewise-constant f.

TPFA is consistent only on K-orthogonal grids (``K n`` parallel to ``d`` on every face, e.g.
equilateral triangles with isotropic K); on general triangulations it does not reproduce linear
pressure fields and does not converge. A non-positive half transmissibility (strongly
anisotropic K on a skewed cell) is rejected naming the cells: use MPFA there.
"""
from __future__ import annotations

import numpy as np
import scipy.sparse as sps

from ..grids.grid import Grid
from .bc import ScalarBC
from .errors import DiscretizationError, format_ids
from .mpfa import FlowDiscretization, _finalize, permeability_tensors


def tpfa(grid: Grid, K, bc: ScalarBC, *, eta: float | None = None, vector_source: bool = True,
         topology=None) -> FlowDiscretization:
    """TPFA discretization of the Darcy flux, same operators and conventions as :func:`mpfa`.

    ``eta`` and ``topology`` are accepted (and ignored) so that the two functions are
    interchangeable.
    """
    del eta, topology
    nc, nf = grid.num_cells, grid.num_faces
    kt = permeability_tensors(K, nc)
    dirichlet, neumann = bc.face_types(grid)
    fc = grid.face_cells
    xf = grid.face_centers
    normal = grid.face_normals

    c0 = fc[:, 0]
    has1 = fc[:, 1] >= 0
    c1 = np.where(has1, fc[:, 1], 0)
    d0 = xf - grid.cell_centers[c0]
    d1 = xf - grid.cell_centers[c1]
    t0 = np.einsum("fi,fij,fj->f", normal, kt[c0], d0) / np.einsum("fi,fi->f", d0, d0)
    t1 = np.where(has1, -np.einsum("fi,fij,fj->f", normal, kt[c1], d1)
                  / np.einsum("fi,fi->f", d1, d1), 1.0)
    bad = np.concatenate([c0[~(t0 > 0)], c1[has1 & ~(t1 > 0)]])
    if bad.size:
        raise DiscretizationError(
            f"TPFA half transmissibility is not positive in cells {format_ids(np.unique(bad))} "
            "(anisotropic permeability on a skewed cell): use MPFA")

    faces = np.arange(nf)
    inner = has1
    dirf = dirichlet
    tint = t0 * t1 / (t0 + t1)
    # coefficients of a_0 and a_1 in the face flux
    w0 = np.where(inner, tint, np.where(dirf, t0, 0.0))
    w1 = np.where(inner, -tint, 0.0)

    def mat(rows, cols, vals, ncols):
        m = sps.csr_matrix((vals, (rows, cols)), shape=(nf, ncols))
        m.sum_duplicates()
        return m

    fi = faces[inner]
    flux = mat(np.concatenate([faces, fi]), np.concatenate([c0, c1[inner]]),
               np.concatenate([w0, w1[inner]]), nc)
    fd = faces[dirf]
    bound_flux = mat(fd, fd, -t0[dirf], nf)
    vs = None
    if vector_source:
        rows = np.concatenate([np.repeat(faces, 2), np.repeat(fi, 2)])
        cols = np.concatenate([(2 * c0[:, None] + np.arange(2)).ravel(),
                               (2 * c1[inner][:, None] + np.arange(2)).ravel()])
        vals = np.concatenate([(w0[:, None] * d0).ravel(), (w1[inner][:, None] * d1[inner]).ravel()])
        vs = mat(rows, cols, vals, 2 * nc)

    fn = faces[neumann]
    bp_cell = mat(fn, c0[neumann], np.ones(fn.size), nc)
    bp_face = mat(fn, fn, -1.0 / t0[neumann], nf)
    bp_vs = None
    if vector_source:
        bp_vs = mat(np.repeat(fn, 2), (2 * c0[neumann][:, None] + np.arange(2)).ravel(),
                    d0[neumann].ravel(), 2 * nc)
    return _finalize(flux, bound_flux, vs, bp_cell, bp_face, bp_vs, dirichlet, neumann, "tpfa")
