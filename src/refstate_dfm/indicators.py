"""A-posteriori error indicators per cell, and one adaptive remeshing step (issue 18, item 3).

Indicators (``docs/error_indicators.md``; all vectorized over cells and faces):

* **flow** (:func:`flow_indicator`): the diffusive-flux estimator of Prager–Synge type for
  cell-centred finite volumes (Vohralík 2008, *Residual flux-based a posteriori error estimates
  for finite volume and related locally conservative methods*, Numer. Math. 111; Ern & Vohralík
  2015). The FV face fluxes are the degrees of freedom of a Raviart–Thomas (RT0) flux
  ``sigma_h`` whose divergence is the cell balance; a conforming P1 potential ``s_h`` is the
  Oswald (nodal, volume-weighted) average of the locally postprocessed potential ``p~_K``
  (``-K grad p~_K = sigma_h``, ``p~_K(x_K) = p_K``), with the Dirichlet data on boundary nodes.
  ``eta_K = || K^{1/2} grad s_h + K^{-1/2} sigma_h ||_K`` (edge-midpoint rule, exact for the
  quadratic integrand). When ``div sigma_h = f`` and ``s_h`` meets the Dirichlet data,
  ``eta^2 = ||K^{1/2} grad(p - s_h)||^2 + ||K^{-1/2}(u - sigma_h)||^2`` (hypercircle identity):
  the effectivity is 1 up to the data oscillation of a non-constant source. Limits: the
  residual (oscillation) term ``h_K / pi ||f - div sigma_h||_K`` is not added (the FV balance
  makes it the source oscillation only; with storage and coupling terms it is left out), the
  density factor of the potential gravity form is taken per cell.
* **fracture flow** (:func:`fracture_flow_indicator`): the same estimator along the 1D network
  (TPFA node-pair fluxes linear along each cell, local potentials averaged at the nodes), with
  the interface fluxes as given sources.
* **mechanics** (:func:`stress_jump_indicator`): the residual (traction-jump) estimator of the
  cell-wise constant MPSA stress ``sigma_h`` (Babuška–Rheinboldt / Verfürth type):
  ``eta_K^2 = sum_{f interior} 1/2 h_f |f| |[sigma_h] n_f|^2 + sum_{f Neumann} h_f |f|
  |sigma_K n_f - t_N|^2``; on every fracture wall face the mismatch between the matrix cell
  traction ``sigma_K n`` and the contact traction plus fracture pressure of eq. (4f),
  ``-s (t_char R^T lambda - p_f n)``, is the fracture cell's ``eta_i^2 = sum_sides h_f |f|
  |sigma_K n - t_wall|^2``. It estimates ``|| sigma - sigma_h ||_L2`` (Frobenius norm), the
  error of the cell stress field (order 1 where the solution is smooth): the body-force
  volume residual is not added, and a linear (e.g. lithostatic) stress gives an indicator
  ``~ h |grad sigma|``, which is the true error of a cell-wise constant stress, not an MPSA error.
* **two-level** (:func:`two_level`): the difference between the solution on the mesh and on
  the mesh with every size halved, projected to the coarse cells (nearest fine cell centres
  averaged per coarse cell). Expensive (a second solve on ~4x the cells).

:func:`error_indicators` computes the first three from a :class:`~refstate_dfm.model.Model` state;
:func:`adapt` solves, derives a size field ``h_new = h_old (zeta* / zeta_K)^(1/order)`` from the
error density ``zeta_K = eta_K / sqrt|K|`` (equidistribution of the target ``E`` over the area),
bounded in ``[h_fracture / 8, h_far]`` and gradient-limited, remeshes once and re-initializes.
:func:`crack_run` is the Sneddon crack of ``verification/problems.py`` with these indicators,
the exact stress error and an optional size field (the effectivity and adapt studies).
"""
from __future__ import annotations

import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .errors import InputError
from .grids.grid import Grid

__all__ = ["flow_indicator", "stress_jump_indicator", "error_indicators", "indicator_summary", "SizeField",
           "size_field", "adapt", "AdaptResult", "two_level", "sneddon_stress", "crack_run",
           "flow_manufactured_run", "cell_size", "crack_adapt", "combined_matrix_indicator", "potential_nodes",
           "rt0_flux", "flux_norm", "wall_traction_from_contact", "compression_stress",
           "fracture_flow_indicator", "fracture_flux_norm", "fracture_potential_nodes", "interface_flow_indicator",
           "wall_potential_nodes"]

# 7-point degree-5 rule on the reference triangle (Dunavant): barycentric points and weights
_A1, _B1 = 0.059715871789770, 0.470142064105115
_A2, _B2 = 0.797426985353087, 0.101286507323456
_Q7 = np.array([[1 / 3, 1 / 3, 1 / 3], [_A1, _B1, _B1], [_B1, _A1, _B1], [_B1, _B1, _A1],
                [_A2, _B2, _B2], [_B2, _A2, _B2], [_B2, _B2, _A2]])
_W7 = np.array([0.225, *[0.132394152788506] * 3, *[0.125939180544827] * 3])


def _quad_points(g: Grid, rule: np.ndarray = _Q7) -> np.ndarray:
    """(Nc, nq, 2) physical quadrature points of every triangle."""
    return np.einsum("qj,cjd->cqd", rule, g.nodes[g.cell_nodes])


def cell_size(g: Grid) -> np.ndarray:
    """Equivalent edge length of each triangle: the equilateral triangle of the same area."""
    return np.sqrt(4.0 * g.cell_volumes / np.sqrt(3.0))


def _frob2(s: np.ndarray) -> np.ndarray:
    """Squared Frobenius norm of Voigt stresses (..., 3) = (xx, yy, xy)."""
    return s[..., 0] ** 2 + s[..., 1] ** 2 + 2.0 * s[..., 2] ** 2


def _traction(s: np.ndarray, n: np.ndarray) -> np.ndarray:
    """sigma n for Voigt stresses (k, 3) and unit normals (k, 2)."""
    return np.column_stack([s[:, 0] * n[:, 0] + s[:, 2] * n[:, 1], s[:, 2] * n[:, 0] + s[:, 1] * n[:, 1]])


# ---------------------------------------------------------------------------- mechanics
def stress_jump_indicator(g: Grid, stress: np.ndarray, *, neumann_faces: np.ndarray | None = None,
                          neumann_force: np.ndarray | None = None, wall_faces: np.ndarray | None = None,
                          wall_traction: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Traction-jump indicator of the cell stresses ``stress`` (Nc, 3) (module docstring).

    ``neumann_faces``: outer faces with traction data ``neumann_force`` (Nf, 2) (face-integrated
    force, global components). ``wall_faces`` (Nm,): the matrix face of each interface cell;
    ``wall_traction`` (Nm, 2): the traction the fracture exerts there (per unit length, global).
    Returns ``(eta_cells (Nc,), eta_walls (Nm,))`` (Pa m, i.e. L2 norms of a stress).
    """
    stress = np.asarray(stress, dtype=float).reshape(-1, 3)
    area = g.face_areas
    nhat = g.face_normals / area[:, None]
    c0, c1 = g.face_cells[:, 0], g.face_cells[:, 1]
    eta2 = np.zeros(g.num_cells)
    inner = c1 >= 0
    jump = _traction(stress[c0[inner]] - stress[c1[inner]], nhat[inner])
    w = 0.5 * area[inner] ** 2 * np.sum(jump**2, axis=1)
    eta2 += np.bincount(c0[inner], w, g.num_cells) + np.bincount(c1[inner], w, g.num_cells)
    if neumann_faces is not None:
        f = np.flatnonzero(np.asarray(neumann_faces)) if np.asarray(neumann_faces).dtype == bool \
            else np.asarray(neumann_faces, dtype=np.int64)
        force = np.asarray(neumann_force, dtype=float).reshape(-1, 2)
        r = _traction(stress[c0[f]], nhat[f]) - force[f] / area[f, None]
        eta2 += np.bincount(c0[f], area[f] ** 2 * np.sum(r**2, axis=1), g.num_cells)
    eta_w = np.zeros(0)
    if wall_faces is not None and np.size(wall_faces):
        f = np.asarray(wall_faces, dtype=np.int64)
        r = _traction(stress[c0[f]], nhat[f]) - np.asarray(wall_traction, dtype=float).reshape(-1, 2)
        eta_w = np.sqrt(area[f] ** 2 * np.sum(r**2, axis=1))
    return np.sqrt(eta2), eta_w


def wall_traction_from_contact(mdg, lam: np.ndarray | None, t_char: float,
                               p_f: np.ndarray | None = None) -> np.ndarray:
    """(Nm, 2) traction on each wall face per unit length, global frame, eq. (4f):
    ``-s (t_char R^T lambda - p_f n)`` (``lambda`` nondimensional, local (t, n); None: open, traction-free)."""
    itf, fr = mdg.interface, mdg.fracture
    nfc = fr.num_cells
    t = np.zeros((nfc, 2))
    if lam is not None:
        lam = np.asarray(lam, dtype=float).reshape(-1, 2)
        t += t_char * (lam[:, :1] * fr.tangents + lam[:, 1:] * fr.normals)
    if p_f is not None:
        t -= np.asarray(p_f, dtype=float).reshape(-1)[:, None] * fr.normals
    return -itf.side[:, None] * t[itf.fracture_cell]


# ---------------------------------------------------------------------------- flow
def potential_nodes(g: Grid, flux: np.ndarray, potential: np.ndarray, permeability,
                    dirichlet_faces: np.ndarray | None = None, dirichlet_values: np.ndarray | None = None,
                    ) -> np.ndarray:
    """Nodal values of the potential reconstruction ``s_h`` (P1): the Oswald (volume-weighted)
    average at each node of the locally postprocessed potentials ``p~_K`` (Vohralík 2008):
    ``-K grad p~_K = sigma_h`` on K (RT0 of ``flux``) and ``p~_K(x_K) = p_K``, i.e.
    ``p~_K(x) = p_K - (sigma_h(x_K).(x - x_K) + b_K/2 |x - x_K|^2) / K`` with
    ``b_K = div sigma_h / 2``; exact for linear potentials. Nodes of Dirichlet faces take the
    mean of their faces' data."""
    K = np.broadcast_to(np.asarray(permeability, dtype=float), (g.num_cells,))
    xc = g.cell_centers
    sig_c = rt0_flux(g, flux, xc[:, None, :])[:, 0, :]
    b = np.sum(g.cell_face_signs * np.asarray(flux, dtype=float)[g.cell_faces], axis=1) / (2.0 * g.cell_volumes)
    d = g.nodes[g.cell_nodes] - xc[:, None, :]  # (Nc, 3, 2)
    vals = np.asarray(potential, dtype=float)[:, None] - (np.einsum("cd,cjd->cj", sig_c, d)
                                                          + 0.5 * b[:, None] * np.sum(d**2, axis=2)) / K[:, None]
    w = np.repeat(g.cell_volumes, 3)
    cn = g.cell_nodes.ravel()
    den = np.bincount(cn, w, g.num_nodes)
    out = np.bincount(cn, w * vals.ravel(), g.num_nodes) / np.where(den > 0, den, 1.0)
    if dirichlet_faces is not None and np.any(dirichlet_faces):
        f = np.flatnonzero(dirichlet_faces)
        nodes = g.face_nodes[f].ravel()
        cnt = np.bincount(nodes, minlength=g.num_nodes)
        s = np.bincount(nodes, np.repeat(np.asarray(dirichlet_values, dtype=float)[f], 2), g.num_nodes)
        hit = cnt > 0
        out[hit] = s[hit] / cnt[hit]
    return out


def _p1_gradient(g: Grid, node_values: np.ndarray) -> np.ndarray:
    """(Nc, 2) gradient of the P1 interpolant of ``node_values``."""
    p = g.nodes[g.cell_nodes]  # (Nc, 3, 2)
    v = node_values[g.cell_nodes]
    e1, e2 = p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]
    det = e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0]
    d1, d2 = v[:, 1] - v[:, 0], v[:, 2] - v[:, 0]
    return np.column_stack([(d1 * e2[:, 1] - d2 * e1[:, 1]) / det, (-d1 * e2[:, 0] + d2 * e1[:, 0]) / det])


def rt0_flux(g: Grid, flux: np.ndarray, x: np.ndarray) -> np.ndarray:
    """The RT0 vector field of the face fluxes ``flux`` (Nf, face-integrated along the face
    normals) evaluated at points ``x`` (Nc, nq, 2) of each cell: ``sum_j F_Kj (x - a_j) / (2|K|)``
    with ``F_Kj`` the outward flux of face j and ``a_j`` the vertex opposite it."""
    out_flux = g.cell_face_signs * np.asarray(flux, dtype=float)[g.cell_faces]  # (Nc, 3)
    opposite = g.nodes[np.roll(g.cell_nodes, -2, axis=1)]  # face j = (node j, node j+1): opposite j+2
    d = x[:, :, None, :] - opposite[:, None, :, :]  # (Nc, nq, 3, 2)
    return np.einsum("cj,cqjd->cqd", out_flux, d) / (2.0 * g.cell_volumes[:, None, None])


def flow_indicator(g: Grid, flux: np.ndarray, potential: np.ndarray, permeability: np.ndarray | float, *,
                   dirichlet_faces: np.ndarray | None = None, dirichlet_values: np.ndarray | None = None,
                   nodes: np.ndarray | None = None) -> np.ndarray:
    """Diffusive-flux indicator per cell (module docstring): ``|| K^{1/2} grad s_h + K^{-1/2} sigma_h ||_K``.

    ``flux`` (Nf,): face-integrated flux ``-K grad(potential) . n |f|`` (per unit mobility);
    ``potential`` (Nc,): cell values; ``permeability``: isotropic K (scalar or (Nc,)).
    ``dirichlet_faces`` / ``dirichlet_values`` (Nf,): where the potential is prescribed;
    ``nodes``: the node values of ``s_h`` if already computed (:func:`potential_nodes` of the same
    arguments).
    """
    K = np.broadcast_to(np.asarray(permeability, dtype=float), (g.num_cells,))
    s = potential_nodes(g, flux, potential, K, dirichlet_faces, dirichlet_values) if nodes is None else nodes
    grad = _p1_gradient(g, s)
    mids = 0.5 * (g.nodes[g.cell_nodes] + g.nodes[np.roll(g.cell_nodes, -1, axis=1)])  # (Nc, 3, 2)
    sig = rt0_flux(g, flux, mids)
    r = K[:, None, None] * grad[:, None, :] + sig
    return np.sqrt(g.cell_volumes / 3.0 * np.sum(r**2, axis=(1, 2)) / K)


def flux_norm(g: Grid, flux: np.ndarray, permeability) -> float:
    """||K^{-1/2} sigma_h||_L2 of the RT0 flux (the scale of the relative flow indicator)."""
    K = np.broadcast_to(np.asarray(permeability, dtype=float), (g.num_cells,))
    mids = 0.5 * (g.nodes[g.cell_nodes] + g.nodes[np.roll(g.cell_nodes, -1, axis=1)])
    sig = rt0_flux(g, flux, mids)
    return float(np.sqrt(np.sum(g.cell_volumes / 3.0 * np.sum(sig**2, axis=(1, 2)) / K)))


def _end_fluxes(geom, flux: np.ndarray, nc: int) -> tuple[np.ndarray, np.ndarray]:
    """The fracture flux sigma_h at end 0 and end 1 of every cell, along end 0 -> end 1: minus the
    outflow of end 0 through its faces, the outflow of end 1."""
    F = np.asarray(flux, dtype=float)
    fe, pair = geom.face_ends, np.arange(geom.num_pairs)
    out = np.bincount(fe[:, 0], F, 2 * nc) - np.bincount(fe[pair, 1], F[pair], 2 * nc)  # outflow per end
    return -out[0::2], out[1::2]


def fracture_flow_indicator(fracture, geom, flux: np.ndarray, potential: np.ndarray, transmissivity, *,
                            dirichlet_potential: np.ndarray | None = None) -> np.ndarray:
    """Diffusive-flux indicator of the fracture TPFA flow per fracture cell (the 1D form of
    :func:`flow_indicator`): ``|| T^{1/2} ds_h/ds + T^{-1/2} sigma_h ||_c``.

    ``sigma_h`` is linear along each cell between its end fluxes (the outflows of its ends
    through the node-pair and Dirichlet faces of ``geom``, a
    :class:`~refstate_dfm.discretization.fracture_flow.FractureFlowGeometry`), so its derivative is
    the cell balance; the local potential ``p~_c`` solves ``-T_c dp~/ds = sigma_h`` with
    ``p~_c(x_c) = potential_c``; ``s_h`` is P1 along the network with the node values averaged
    over the ends meeting at a node (weights t_e = T_c / d_e; tips take their one end; Dirichlet
    nodes the data ``dirichlet_potential`` per Dirichlet face). With an equilibrated ``sigma_h``
    the node-pair fluxes conserve mass at every intersection, so the hypercircle identity of the
    matrix estimator holds on the network: ``eta^2 = ||T^{1/2} d(p - s_h)||^2 + ||T^{-1/2}(u -
    sigma_h)||^2`` for a cell-wise constant source. Simpson's rule is exact (quadratic integrand).
    """
    nc = fracture.num_cells
    T = np.broadcast_to(np.asarray(transmissivity, dtype=float), (nc,))
    s0, s1 = _end_fluxes(geom, flux, nc)
    L = geom.half_distance.reshape(nc, 2).sum(axis=1)
    sh = fracture_potential_nodes(fracture, geom, flux, potential, T, dirichlet_potential=dirichlet_potential)
    grad = (sh[fracture.cell_nodes[:, 1]] - sh[fracture.cell_nodes[:, 0]]) / L
    r0, rm, r1 = (T * grad + s0), (T * grad + 0.5 * (s0 + s1)), (T * grad + s1)
    return np.sqrt(L / 6.0 * (r0**2 + 4.0 * rm**2 + r1**2) / T)


def fracture_potential_nodes(fracture, geom, flux: np.ndarray, potential: np.ndarray, transmissivity, *,
                             dirichlet_potential: np.ndarray | None = None) -> np.ndarray:
    """Node values (``fracture.nodes``) of the P1 potential ``s_h`` along the network of
    :func:`fracture_flow_indicator`: the local potentials ``p~_c`` at the ends meeting at a node,
    averaged with the weights ``t_e = T_c / d_e``; Dirichlet nodes take the data."""
    nc = fracture.num_cells
    T = np.broadcast_to(np.asarray(transmissivity, dtype=float), (nc,))
    s0, s1 = _end_fluxes(geom, flux, nc)
    d = geom.half_distance.reshape(nc, 2)
    L, sc = d.sum(axis=1), d[:, 0]

    def local(s: np.ndarray) -> np.ndarray:  # p~_c(s), s measured from end 0
        return potential - (s0 * (s - sc) + (s1 - s0) * (s**2 - sc**2) / (2.0 * L)) / T

    ends = np.column_stack([local(np.zeros(nc)), local(L)]).ravel()
    w = np.repeat(T, 2) / geom.half_distance
    node = geom.node_of_end
    nn = fracture.nodes.shape[0]
    den = np.bincount(node, w, nn)
    sh = np.bincount(node, w * ends, nn) / np.where(den > 0, den, 1.0)
    if dirichlet_potential is not None and geom.num_faces > geom.num_pairs:
        dn = geom.dirichlet_nodes[geom.dirichlet_index]
        cnt = np.bincount(dn, minlength=nn)
        val = np.bincount(dn, np.asarray(dirichlet_potential, dtype=float), nn)
        hit = cnt > 0
        sh[hit] = val[hit] / cnt[hit]
    return sh


def _wall_fracture_nodes(mdg) -> tuple[np.ndarray, np.ndarray]:
    """(Nm, 2) nodes of each wall face and (Nm, 2) the fracture nodes at the same points (the
    wall face and its fracture cell coincide; the nearer end of the cell)."""
    g, fr, itf = mdg.matrix, mdg.fracture, mdg.interface
    fn = g.face_nodes[itf.matrix_face]
    cn = fr.cell_nodes[itf.fracture_cell]
    flip = np.linalg.norm(g.nodes[fn[:, 0]] - fr.nodes[cn[:, 0]], axis=1) > \
        np.linalg.norm(g.nodes[fn[:, 0]] - fr.nodes[cn[:, 1]], axis=1)
    return fn, np.where(flip[:, None], cn[:, ::-1], cn)


def wall_potential_nodes(mdg, matrix_nodes: np.ndarray, fracture_nodes: np.ndarray, v_m: np.ndarray,
                         coefficient, keep: np.ndarray | None = None) -> np.ndarray:
    """The matrix P1 potential with its wall nodes set from the interface law: at every node of a
    wall face, ``s_f + lambda_h / c`` (the fracture potential there plus the potential difference
    the discrete interface flux carries, ``lambda_h = v_m / |m|``), averaged over the wall faces
    meeting at the node; nodes in ``keep`` (Dirichlet data) are left. Any potential continuous on
    each side keeps the coupled hypercircle identity; this one makes the interface residual of
    :func:`interface_flow_indicator` the variation of ``lambda_h / c`` only, so that a large ``c``
    (a nearly pressure-continuous interface) does not turn the O(h) mismatch of two independent
    reconstructions into an interface error of size c^{1/2} h |grad p|."""
    itf = mdg.interface
    c = np.broadcast_to(np.asarray(coefficient, dtype=float), (itf.num_cells,))
    fn, cn = _wall_fracture_nodes(mdg)
    val = fracture_nodes[cn] + (np.asarray(v_m, dtype=float) / itf.cell_volumes / c)[:, None]
    n = matrix_nodes.size
    cnt = np.bincount(fn.ravel(), minlength=n)
    out = matrix_nodes.copy()
    hit = cnt > 0
    if keep is not None:
        hit &= ~keep
    out[hit] = np.bincount(fn.ravel(), val.ravel(), n)[hit] / cnt[hit]
    return out


def interface_flow_indicator(mdg, matrix_nodes: np.ndarray, fracture_nodes: np.ndarray, v_m: np.ndarray,
                             coefficient) -> np.ndarray:
    """Interface-law indicator per mortar cell (the coupling term of the mixed-dimensional
    estimator, Varela et al. 2022): ``|| c^{-1/2} (lambda_h - c (tr s_h - s_f)) ||_m`` with
    ``lambda_h = v_m / |m|`` the interface flux density, ``c`` the law's ``coefficient`` per unit
    wall length (eq. (4d): ``lambda = c (tr p - p_f)``), ``tr s_h`` the matrix P1 potential
    (``matrix_nodes``, :func:`potential_nodes`) on the wall face and ``s_f`` the fracture one
    (``fracture_nodes``, :func:`fracture_potential_nodes`) at the same points (the wall face and
    its fracture cell coincide). Simpson's rule is exact (quadratic integrand). With the matrix
    and fracture flux indicators it completes the hypercircle identity of the coupled problem:
    ``sum eta^2`` is the energy error of the reconstruction, interface terms included."""
    itf = mdg.interface
    c = np.broadcast_to(np.asarray(coefficient, dtype=float), (itf.num_cells,))
    fn, cn = _wall_fracture_nodes(mdg)
    jump = matrix_nodes[fn] - fracture_nodes[cn]  # tr s_h - s_f at the two ends
    lam = np.asarray(v_m, dtype=float) / itf.cell_volumes
    r0, r1 = lam - c * jump[:, 0], lam - c * jump[:, 1]
    rm = 0.5 * (r0 + r1)
    return np.sqrt(itf.cell_volumes / 6.0 * (r0**2 + 4.0 * rm**2 + r1**2) / c)


def fracture_flux_norm(fracture, geom, flux: np.ndarray, transmissivity, factor=1.0) -> float:
    """||T^{-1/2} factor sigma_h|| over the network (the scale of the relative fracture-flow
    indicator; ``factor`` per cell, e.g. the density from a potential flux to a volumetric one)."""
    nc = fracture.num_cells
    T = np.broadcast_to(np.asarray(transmissivity, dtype=float), (nc,))
    s0, s1 = _end_fluxes(geom, flux, nc)
    L = geom.half_distance.reshape(nc, 2).sum(axis=1)
    return float(np.sqrt(np.sum(L / 3.0 * (s0**2 + s0 * s1 + s1**2) / T * np.asarray(factor, dtype=float)**2)))


# ---------------------------------------------------------------------------- model
def error_indicators(model, ref, dx: np.ndarray | None = None, *, relative: bool = True) -> dict[str, np.ndarray]:
    """Per-cell indicators of a model state X0 + dX: ``mechanics`` (matrix cells),
    ``fracture_mechanics`` (fracture cells), ``flow`` (matrix cells), as present.

    ``relative``: divided by the L2 norm of the discrete field (``||sigma_h||`` of the cell
    stress, ``||K^{-1/2} sigma_h||`` of the Darcy flux, floored by the buoyancy flux
    ``||K^{1/2} rho g||`` and by the flux of a pressure drop of 1e-6 t_char across the domain, so
    that a state at rest does not divide round-off by round-off), so that ``sqrt(sum eta_K^2)`` is
    a relative error; otherwise in Pa m (mechanics) and m Pa (flow, ``||K^{-1/2} q||`` per unit
    viscosity). The flow potential is that of the scene's gravity form: ``psi(p) - g.x`` with
    ``q = -rho K grad(psi - g.x)`` ("potential"), ``p - rho_K g.x`` ("cell").
    """
    mdg, g = model.mdg, model.mdg.matrix
    f = model.fields(ref, dx)
    out: dict[str, np.ndarray] = {}
    if model.mech and "stress" in f:
        stress = np.asarray(f["stress"], dtype=float).reshape(-1, 3)
        bc = model.mech_loads.bc
        outer = (mdg.face_side >= 0) & (mdg.face_side < 4)
        neumann = outer & ~np.asarray(bc.dirichlet).any(axis=1)
        wall_faces = wall = None
        if model.has_fractures:
            wall_faces = mdg.interface.matrix_face
            lam = f["traction"] / model.params.t_char if "traction" in f else None
            p_f = f.get("fracture_pressure") if "wall_pressure" in model.couplings else None
            wall = wall_traction_from_contact(mdg, lam, model.params.t_char, p_f)
        em, ew = stress_jump_indicator(g, stress, neumann_faces=neumann, neumann_force=model.mech_loads.values,
                                       wall_faces=wall_faces, wall_traction=wall)
        scale = float(np.sqrt(np.sum(g.cell_volumes * _frob2(stress)))) if relative else 1.0
        scale = scale if scale > 0 else 1.0
        out["mechanics"] = em / scale
        if model.has_fractures:
            out["fracture_mechanics"] = np.sqrt(np.bincount(mdg.interface.fracture_cell, ew**2,
                                                            mdg.fracture.num_cells)) / scale
    if model.flow and "pressure" in f:
        p = np.asarray(f["pressure"], dtype=float)
        ops, fluid = model.operators["flow"], model.fluid
        q = model.darcy_flux(ref, dx)
        gvec = np.asarray(ops.gravity, dtype=float)
        rho = np.asarray(fluid.density(p), dtype=float) * np.ones(g.num_cells)
        K = np.broadcast_to(np.asarray(model.rock.permeability, dtype=float), (g.num_cells,))
        bcp = model.flow_bc
        dfaces = np.asarray(bcp.dirichlet, dtype=bool)
        fc = np.flatnonzero(dfaces)
        dvals = np.zeros(g.num_faces)
        if ops.gravity_form == "potential":  # q = -rho K grad(psi(p) - g.x), psi = int dp / rho
            phi, k_eff = np.asarray(fluid.potential(p), dtype=float) - g.cell_centers @ gvec, K * rho
            dvals[fc] = np.asarray(fluid.potential(bcp.values[fc]), dtype=float) - g.face_centers[fc] @ gvec
        else:  # q = -K (grad p - rho_K g)
            phi, k_eff = p - rho * (g.cell_centers @ gvec), K
            dvals[fc] = bcp.values[fc] - rho[g.face_cells[fc, 0]] * (g.face_centers[fc] @ gvec)
        # in the units of ||K^{-1/2} q|| in both forms: || K^{-1/2} (k_eff grad s_h + sigma_h) ||_K
        s_nodes = potential_nodes(g, q, phi, k_eff, dfaces, dvals)
        if model.has_fractures:  # the coupled reconstruction: wall nodes from the interface law
            eta_f, sf_nodes, nf = _fracture_flow(model, ref, dx, relative)
            st = model.interface_potential_flux(ref, dx)
            c_pot = st["coefficient"] * st["density"]  # per potential difference
            keep = np.zeros(g.num_nodes, dtype=bool)
            keep[g.face_nodes[fc].ravel()] = True
            s_nodes = wall_potential_nodes(mdg, s_nodes, sf_nodes, st["flux"], c_pot, keep)
        ef = flow_indicator(g, q, phi, k_eff, nodes=s_nodes) * np.sqrt(k_eff / K)
        if relative:
            # the flux norm, floored by the buoyancy flux ||K^{1/2} rho g|| and by the flux of a
            # 1e-6 t_char pressure drop across the domain: a state at rest is not divided by round-off
            x0, y0, x1, y1 = mdg.box
            diam = float(np.hypot(x1 - x0, y1 - y0))
            vol = g.cell_volumes
            floor = max(float(np.sqrt(np.sum(vol * K * rho**2))) * float(np.linalg.norm(gvec)),
                        1e-6 * model.params.t_char / diam * float(np.sqrt(np.sum(vol * K))))
            nq = flux_norm(g, q, K)
            ef = ef / max(nq, floor)
        out["flow"] = ef
        if model.has_fractures:
            out["fracture_flow"] = eta_f
            ei, ni = _interface_flow(model, st, s_nodes, sf_nodes)
            if relative:
                # the interface term is relative to the coupled flux norm (matrix, fractures and
                # interface: one energy norm, the blocks share its units), with the matrix's floor;
                # its own norm vanishes where the coupling is weak
                ei = ei / max(float(np.sqrt(nq**2 + nf**2 + ni**2)), floor)
            out["fracture_interface_flow"] = ei
    return out


class WeightsError(InputError):
    """``adapt(weights=...)`` names a block the scene's indicators do not have, or a weight that
    is negative or not finite."""


def indicator_blocks(model) -> tuple[str, ...]:
    """The indicator blocks :func:`error_indicators` gives for ``model`` (by its effects)."""
    frac = bool(model.has_fractures)
    return tuple(name for name, on in (("mechanics", model.mech), ("fracture_mechanics", model.mech and frac),
                                       ("flow", model.flow), ("fracture_flow", model.flow and frac),
                                       ("fracture_interface_flow", model.flow and frac)) if on)


def _fracture_flow(model, ref, dx, relative: bool) -> np.ndarray:
    """The fracture-flow indicator of the state, in the units of ||T^{-1/2} q|| (q the volumetric
    flux per unit mobility); relative: divided by that norm of the fracture flux, floored like
    the matrix flow's (the buoyancy flux and a 1e-6 t_char drop across the domain)."""
    fr, geom = model.mdg.fracture, model.operators["flow"].fracture
    st = model.fracture_potential_flux(ref, dx)
    T, rho = st["transmissivity"], st["density"]
    eta = fracture_flow_indicator(fr, geom, st["flux"], st["potential"], T,
                                  dirichlet_potential=st["dirichlet_potential"]) * rho
    nodes = fracture_potential_nodes(fr, geom, st["flux"], st["potential"], T,
                                     dirichlet_potential=st["dirichlet_potential"])
    norm = fracture_flux_norm(fr, geom, st["flux"], T, rho)
    if not relative:
        return eta, nodes, norm
    x0, y0, x1, y1 = model.mdg.box
    length = fr.cell_volumes
    gnorm = float(np.linalg.norm(model.operators["flow"].gravity))
    floor = max(float(np.sqrt(np.sum(length * T * rho**2))) * gnorm,
                1e-6 * model.params.t_char / float(np.hypot(x1 - x0, y1 - y0)) * float(np.sqrt(np.sum(length * T))))
    return eta / max(norm, floor), nodes, norm


def _interface_flow(model, st: dict, matrix_nodes: np.ndarray, fracture_nodes: np.ndarray) -> tuple[np.ndarray, float]:
    """The interface-law indicator of the state per fracture cell (both sides, root sum of
    squares) in the units of ||c^{-1/2} lambda|| (c the law's coefficient per unit wall length;
    the units of the matrix and fracture flow blocks), and that norm of the interface flux. The
    potentials are those of the scene's gravity form: their difference is one of pressures over
    the fracture density (potential form) or, for a compressible fluid in the cell form, up to
    (rho_K - rho_c) g.x. ``st``: ``Model.interface_potential_flux`` of the state."""
    itf, fr = model.mdg.interface, model.mdg.fracture
    c, rho = st["coefficient"], st["density"]
    eta_m = interface_flow_indicator(model.mdg, matrix_nodes, fracture_nodes, st["flux"], c * rho) * np.sqrt(rho)
    m = itf.cell_volumes
    return np.sqrt(np.bincount(itf.fracture_cell, eta_m**2, fr.num_cells)), \
        float(np.sqrt(np.sum((st["flux"] / m) ** 2 * m / c)))


def indicator_summary(ind: dict[str, np.ndarray]) -> dict[str, dict[str, float]]:
    """The ``error_indicators`` block of summary.json: per quantity the estimate
    ``sqrt(sum eta^2)``, the maximum and the cell of the maximum."""
    out = {}
    for k, v in ind.items():
        v = np.asarray(v, dtype=float)
        out[k] = {"estimate": float(np.sqrt(np.sum(v**2))) if v.size else 0.0,
                  "max": float(v.max()) if v.size else 0.0, "argmax": int(np.argmax(v)) if v.size else -1,
                  "cells": int(v.size)}
    return out


def combined_matrix_indicator(mdg, ind: dict[str, np.ndarray]) -> np.ndarray:
    """One indicator per matrix cell: the root sum of squares of every matrix quantity, with each
    fracture cell's indicator split evenly onto its two wall cells."""
    g = mdg.matrix
    eta2 = np.zeros(g.num_cells)
    for k, v in ind.items():
        v = np.asarray(v, dtype=float)
        if k.startswith("fracture_"):
            itf = mdg.interface
            eta2 += np.bincount(itf.matrix_cell, 0.5 * v[itf.fracture_cell] ** 2, g.num_cells)
        elif v.size == g.num_cells:
            eta2 += v**2
    return np.sqrt(eta2)


# ---------------------------------------------------------------------------- size field
@dataclass(frozen=True, eq=False)
class SizeField:
    """A size field (m) sampled on a raster of the box, bilinear in between; callable as
    ``size_at(points (n, 2)) -> (n,)`` for :func:`~refstate_dfm.geometry.mesher.mesh_network`."""

    x0: float
    y0: float
    dx: float
    dy: float
    values: np.ndarray  # (ny, nx)

    def __call__(self, points: np.ndarray) -> np.ndarray:
        p = np.asarray(points, dtype=float).reshape(-1, 2)
        if p.shape[0] == 1:  # gmsh's size callback asks one point at a time: scalar arithmetic
            return np.array([self.at(float(p[0, 0]), float(p[0, 1]))])
        ny, nx = self.values.shape
        fx = np.clip((p[:, 0] - self.x0) / self.dx, 0.0, nx - 1.000001)
        fy = np.clip((p[:, 1] - self.y0) / self.dy, 0.0, ny - 1.000001)
        i, j = fy.astype(np.int64), fx.astype(np.int64)
        ty, tx = fy - i, fx - j
        v = self.values
        return ((1 - ty) * ((1 - tx) * v[i, j] + tx * v[i, j + 1])
                + ty * ((1 - tx) * v[i + 1, j] + tx * v[i + 1, j + 1]))

    def at(self, x: float, y: float) -> float:
        """The size at one point (bilinear, as :meth:`__call__`)."""
        ny, nx = self.values.shape
        fx = min(max((x - self.x0) / self.dx, 0.0), nx - 1.000001)
        fy = min(max((y - self.y0) / self.dy, 0.0), ny - 1.000001)
        i, j = int(fy), int(fx)
        ty, tx = fy - i, fx - j
        item = self.values.item
        return ((1 - ty) * ((1 - tx) * item(i, j) + tx * item(i, j + 1))
                + ty * ((1 - tx) * item(i + 1, j) + tx * item(i + 1, j + 1)))


def _gradient_limited(g: Grid, h: np.ndarray, gradient: float) -> np.ndarray:
    """``h_K = min_L (h_L + gradient d(K, L))`` with ``d`` the shortest path through the cell
    centres across faces: one Dijkstra solve from a virtual source joined to every cell L by an
    edge of length ``h_L``."""
    import scipy.sparse as sps
    from scipy.sparse.csgraph import dijkstra

    n = g.num_cells
    c0, c1 = g.face_cells[:, 0], g.face_cells[:, 1]
    inner = c1 >= 0
    a, b = c0[inner], c1[inner]
    w = gradient * np.linalg.norm(g.cell_centers[a] - g.cell_centers[b], axis=1)
    rows = np.concatenate([a, b, np.full(n, n)])
    cols = np.concatenate([b, a, np.arange(n)])
    graph = sps.csr_matrix((np.concatenate([w, w, h]), (rows, cols)), shape=(n + 1, n + 1))
    return np.minimum(h, dijkstra(graph, directed=True, indices=n)[:n])


def size_field(g: Grid, eta: np.ndarray, target: float, box, *, order: float = 2.0, h_min: float,
               h_max: float, gradient: float = 0.5, raster: int = 512) -> tuple[SizeField, np.ndarray]:
    """The size field of one adaptation step from cell indicators ``eta`` (relative, so that
    ``sqrt(sum eta^2)`` is the estimated error) and the ``target`` error.

    ``order``: the rate of the cell indicator, ``eta_K ~ h_K^order`` (2 for an O(h) error density
    in 2D: ``eta_K^2 ~ h^2 |K|``). The new sizes ``h_K,new = h_K (eta* / eta_K)^(1/order)``
    equidistribute the error over the new cells, which minimizes their number for the estimate
    ``sqrt(sum eta^2) = target`` (the optimality condition of ``min sum h^-2`` under that
    constraint): with ``N_new = S eta*^(-2/order)``, ``S = sum_K eta_K^(2/order)``, the target gives
    ``eta* = (target^2 / S)^(order / (2 (order - 1)))``. Sizes are clipped to ``[h_min, h_max]``,
    gradient-limited (``h_K <= h_L + gradient |x_K - x_L|`` over neighbouring cells, to a fixed
    point) and sampled on a ``raster`` x ``raster`` grid (the value of the nearest cell centre;
    the gradient limit bounds the difference to the cell's own size by ``gradient`` times the
    distance). Returns the field and the per-cell sizes.
    """
    from scipy.spatial import cKDTree

    if not order > 1.0:
        raise ValueError(f"order must be > 1 (the rate of eta_K in h), got {order}")
    eta = np.maximum(np.asarray(eta, dtype=float), 1e-300)
    S = float(np.sum(eta ** (2.0 / order)))
    estar = (float(target) ** 2 / S) ** (order / (2.0 * (order - 1.0)))
    h = cell_size(g) * (estar / eta) ** (1.0 / order)
    h = np.clip(h, h_min, h_max)
    h = _gradient_limited(g, h, gradient)
    x0, y0, x1, y1 = (float(v) for v in box)
    xs, ys = np.linspace(x0, x1, raster), np.linspace(y0, y1, raster)
    X, Y = np.meshgrid(xs, ys)
    nearest = cKDTree(g.cell_centers).query(np.column_stack([X.ravel(), Y.ravel()]))[1]
    return SizeField(x0, y0, xs[1] - xs[0], ys[1] - ys[0], h[nearest].reshape(raster, raster)), h


# ---------------------------------------------------------------------------- adapt (scenes)
#: relative estimates below this are round-off (no remeshing)
ROUNDOFF = 1e-10

@dataclass(eq=False)
class AdaptResult:
    """One adaptation step: the models and initializer results before and after, the indicator
    blocks of both levels, the size field and the wall time of each stage."""

    model0: Any
    init0: Any
    model: Any
    init: Any
    indicators0: dict[str, np.ndarray]
    indicators: dict[str, np.ndarray]
    target_error: float
    size: SizeField | None
    seconds: dict[str, float] = field(default_factory=dict)
    #: False when the first level already met the target (or its estimate is at round-off)
    remeshed: bool = True
    #: the factors of the indicator blocks in the size field (``adapt(weights=...)``; others 1)
    weights: dict[str, float] = field(default_factory=dict)

    def summary(self) -> dict[str, Any]:
        """The ``adapt`` block of summary.json."""
        def level(model, init, ind):
            return {"matrix_cells": int(model.mdg.matrix.num_cells),
                    "fracture_cells": int(model.mdg.fracture.num_cells),
                    "converged": bool(init.converged), "error_indicators": indicator_summary(ind),
                    "estimate": float(np.sqrt(sum(np.sum(np.asarray(v) ** 2) for v in ind.values())))}
        return {"target_error": self.target_error, "remeshed": self.remeshed, "weights": dict(self.weights),
                "before": level(self.model0, self.init0, self.indicators0),
                "after": level(self.model, self.init, self.indicators), "seconds": dict(self.seconds)}


def adapt(scene, *, target_error: float | None = None, target_fraction: float = 0.5, order: float = 2.0,
          gradient: float = 0.5, weights: Mapping[str, float] | None = None, quiet: bool = True,
          initialize_options: dict | None = None, on_iteration=None) -> AdaptResult:
    """Solve the scene once, compute :func:`error_indicators`, remesh once with the size field of
    :func:`size_field` (bounds ``[h_fracture / 8, h_far]``) through ``build_grid(scene,
    size_at=...)`` and re-initialize. ``target_error`` (relative): default ``target_fraction``
    (one half) of the first level's estimate. ``weights``: a factor per indicator block (e.g.
    ``{"fracture_mechanics": 10}`` to refine for the contact tractions rather than the matrix
    stress; default 1 each) applied before the blocks are combined; the estimate and the target
    are of the weighted indicator. When the first estimate is already at most the target (or
    below :data:`ROUNDOFF`, e.g. a uniform stress that MPSA reproduces exactly) the mesh is kept
    (``remeshed`` False)."""
    from .meshing import build_grid
    from .model import build

    opts = dict(initialize_options or {})
    if on_iteration is not None:
        opts["on_iteration"] = on_iteration
    t0 = time.perf_counter()
    model0 = build(scene, quiet=quiet)
    w = {str(k): float(v) for k, v in (weights or {}).items()}
    blocks = indicator_blocks(model0)
    unknown = sorted(set(w) - set(blocks))
    if unknown:
        raise WeightsError(f"weights: no indicator block {unknown} in this scene; its blocks are {list(blocks)}")
    if not all(np.isfinite(v) and v >= 0 for v in w.values()):
        raise WeightsError(f"weights must be finite and non-negative, got {w}")
    init0 = model0.initialize(**opts)
    t1 = time.perf_counter()
    ind0 = error_indicators(model0, init0.reference)
    eta = combined_matrix_indicator(model0.mdg, {k: float(w.get(k, 1.0)) * np.asarray(v) for k, v in ind0.items()})
    total = float(np.sqrt(np.sum(eta**2)))
    target = float(target_fraction) * total if target_error is None else float(target_error)
    if not (target > 0 and np.isfinite(target)):
        raise ValueError(f"target_error must be positive and finite, got {target_error!r}")
    t2 = time.perf_counter()
    if total <= max(target, ROUNDOFF):  # nothing to refine: the first level is the result
        return AdaptResult(model0, init0, model0, init0, ind0, ind0, target, None,
                           {"first_solve": t1 - t0, "indicators": t2 - t1, "remesh": 0.0, "second_solve": 0.0,
                            "total": t2 - t0}, remeshed=False, weights=w)
    m = scene.mesh
    size, _ = size_field(model0.mdg.matrix, eta, target, scene.domain.box, order=order,
                         h_min=m.h_fracture / 8.0, h_max=m.h_far, gradient=gradient)
    mdg, report = build_grid(scene, quiet=quiet, size_at=size)
    t3 = time.perf_counter()
    model = build(scene, quiet=quiet, mdg=mdg)
    model.mesh_report = report
    model.timings["mesh"] = t3 - t2
    init = model.initialize(**opts)
    t4 = time.perf_counter()
    ind = error_indicators(model, init.reference)
    t5 = time.perf_counter()
    return AdaptResult(model0, init0, model, init, ind0, ind, target, size,
                       {"first_solve": t1 - t0, "indicators": (t2 - t1) + (t5 - t4), "remesh": t3 - t2,
                        "second_solve": t4 - t3, "total": t5 - t0}, weights=w)


# ---------------------------------------------------------------------------- two-level
def two_level(coarse: Grid, fine: Grid, coarse_values: np.ndarray, fine_values: np.ndarray) -> np.ndarray:
    """Two-level indicator per coarse cell: ``|| v_h - Pi v_{h/2} ||_K`` with ``Pi`` the average of
    the fine cells whose centres lie in (nearest to) each coarse cell. ``*_values``: (N,) or (N, k)."""
    from scipy.spatial import cKDTree

    vc = np.asarray(coarse_values, dtype=float).reshape(coarse.num_cells, -1)
    vf = np.asarray(fine_values, dtype=float).reshape(fine.num_cells, -1)
    owner = cKDTree(coarse.cell_centers).query(fine.cell_centers)[1]
    w = fine.cell_volumes
    proj = np.stack([np.bincount(owner, w * vf[:, k], coarse.num_cells) for k in range(vf.shape[1])], axis=1)
    den = np.bincount(owner, w, coarse.num_cells)
    proj = np.where(den[:, None] > 0, proj / np.where(den > 0, den, 1.0)[:, None], vc)
    return np.sqrt(coarse.cell_volumes * np.sum((vc - proj) ** 2, axis=1))


# ---------------------------------------------------------------------------- verification
def sneddon_stress(x: np.ndarray, y: np.ndarray, angle: float = 0.0) -> np.ndarray:
    """Exact stress (N, 3) = (xx, yy, xy) of the displacement of
    :func:`~refstate_dfm.verification.analytic.sneddon_displacement` (the pressurized crack
    minus the uniform biaxial p0): Westergaard, ``Z = p0 z / sqrt(z^2 - a^2)``,
    ``Z' = -p0 a^2 / (z^2 - a^2)^{3/2}``, ``s_xx = Re Z - y Im Z' - p0``, ``s_yy = Re Z + y Im Z' - p0``,
    ``s_xy = -y Re Z'`` in the crack frame, rotated by ``angle``."""
    from .verification.analytic import P0, A

    c, s = np.cos(angle), np.sin(angle)
    xl, yl = c * x + s * y, -s * x + c * y
    z = xl + 1j * yl
    root = np.sqrt(z - A) * np.sqrt(z + A)
    zw = P0 * z / root
    dz = -P0 * A**2 / root**3
    sxx = zw.real - yl * dz.imag - P0
    syy = zw.real + yl * dz.imag - P0
    sxy = -yl * dz.real
    # rotate the crack-frame tensor back: sigma = Q sigma' Q^T, Q = [[c, -s], [s, c]]
    gxx = c * c * sxx - 2 * c * s * sxy + s * s * syy
    gyy = s * s * sxx + 2 * c * s * sxy + c * c * syy
    gxy = c * s * (sxx - syy) + (c * c - s * s) * sxy
    return np.column_stack([gxx, gyy, gxy])


def compression_stress(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Exact stress (N, 3) of :func:`~refstate_dfm.verification.analytic.compression_displacement`
    (the slipping crack under compression): the uniform far field plus the mode II Westergaard
    perturbation ``Z = s Dtau (z / sqrt(z^2 - a^2) - 1)``, ``Z' = -s Dtau a^2 / (z^2 - a^2)^{3/2}``:
    ``s_x'x' = 2 Im Z + y' Re Z'``, ``s_y'y' = -y' Re Z'``, ``s_x'y' = Re Z - y' Im Z'``, rotated
    from the crack frame."""
    from .verification.analytic import COMPRESSION, A, compression_drop, compression_frame

    t, n, _, tau = compression_frame()
    S, k = COMPRESSION["sigma"], COMPRESSION["lateral"]
    xl, yl = x * t[0] + y * t[1], x * n[0] + y * n[1]
    z = xl + 1j * yl
    root = np.sqrt(z - A) * np.sqrt(z + A)
    d = np.sign(tau) * compression_drop()
    zw, dz = d * (z / root - 1.0), -d * A**2 / root**3
    sxx, syy, sxy = 2.0 * zw.imag + yl * dz.real, -yl * dz.real, zw.real - yl * dz.imag
    Q = np.column_stack([t, n])  # columns: the crack frame's axes in global components
    gxx = Q[0, 0] ** 2 * sxx + 2 * Q[0, 0] * Q[0, 1] * sxy + Q[0, 1] ** 2 * syy
    gyy = Q[1, 0] ** 2 * sxx + 2 * Q[1, 0] * Q[1, 1] * sxy + Q[1, 1] ** 2 * syy
    gxy = Q[0, 0] * Q[1, 0] * sxx + (Q[0, 0] * Q[1, 1] + Q[0, 1] * Q[1, 0]) * sxy + Q[0, 1] * Q[1, 1] * syy
    return np.column_stack([gxx - k * S, gyy - S, gxy])


def crack_run(refinement: float, angle_deg: float = 0.0, offset=(0.0, 0.0), *,
              size_at: Callable[[np.ndarray], np.ndarray] | None = None, case: str = "sneddon") -> dict:
    """Sneddon's crack as in :func:`refstate_dfm.verification.problems.solve_crack` (the same
    setup, :func:`~refstate_dfm.verification.problems.crack_setup`: box, sizes, exact far field,
    contact on), optionally with an extra size field ``size_at``; the mechanics indicators, the
    exact stress error ``||sigma - sigma_h||_L2`` (7-point rule), the relative opening error away
    from the tips, and the grid.

    ``case="compression"``: the inclined crack under compression of
    :func:`~refstate_dfm.verification.problems.solve_compression_crack` (20 deg to the load,
    friction tan 30 deg, no fluid; ``angle_deg`` ignored; no tip refinement here, whatever the
    ``[mesh]`` default); the errors are then the slip (``opening_error`` holds it, tips excluded) and the
    contact traction ``traction_error`` = ||t_char lambda - t|| / ||t|| over the cells away from
    the tips (exact: ``t_n = sigma_n``, ``t_t = sign(tau) mu |sigma_n|``)."""
    from .verification.analytic import COMPRESSION, A, compression_frame, compression_slip, sneddon_opening
    from .verification.problems import CRACK_CASES, T_CHAR, TIP_EXCLUSION, crack_setup

    if case not in CRACK_CASES:
        raise ValueError(f"case {case!r} is not 'sneddon' or 'compression'")
    compression = case == "compression"
    t0 = time.perf_counter()
    st = crack_setup(case, refinement, angle_deg, offset, tip_refinement=1.0, size_at=size_at)
    _, _, sigma_n, tau = compression_frame()
    angle = np.deg2rad(angle_deg)
    mdg, ops, cm, centre, s, values, p_f = st.mdg, st.ops, st.cm, st.centre, st.s, st.values, st.p_f
    g, fr = mdg.matrix, mdg.fracture
    res = cm.solve_step(cm.zeros(), cm.zeros(), values, p_f=p_f)
    sp = cm.split(res.x)
    face = ops.mortar_to_faces @ sp["u_m"] + values
    stress = (ops.disc.stress_cell @ sp["u"] + ops.disc.stress_cell_bound @ face).reshape(-1, 3)
    wall = wall_traction_from_contact(mdg, sp.get("lambda"), T_CHAR, p_f)
    em, ew = stress_jump_indicator(g, stress, wall_faces=mdg.interface.matrix_face, wall_traction=wall)
    ef = np.sqrt(np.bincount(mdg.interface.fracture_cell, ew**2, fr.num_cells))
    xq = _quad_points(g) - centre
    exact = (compression_stress(xq[..., 0].ravel(), xq[..., 1].ravel()) if compression
             else sneddon_stress(xq[..., 0].ravel(), xq[..., 1].ravel(), angle)).reshape(g.num_cells, -1, 3)
    err2 = g.cell_volumes * np.einsum("q,cq->c", _W7, _frob2(exact - stress[:, None, :]))
    norm = float(np.sqrt(np.sum(g.cell_volumes * np.einsum("q,cq->c", _W7, _frob2(exact)))))
    jump = (ops.jump @ sp["u_m"]).reshape(-1, 2)
    inner = np.abs(s) < (1.0 - TIP_EXCLUSION) * A
    w = fr.cell_volumes[inner]
    traction_error = None
    if compression:  # the slip magnitude, and the contact traction against (sign(tau) mu |s_n|, s_n)
        ex_open, computed = compression_slip(s), np.abs(jump[:, 0])
        t_ex = np.array([np.sign(tau) * COMPRESSION["friction"] * abs(sigma_n), sigma_n])
        dt = T_CHAR * sp["lambda"].reshape(-1, 2)[inner] - t_ex
        traction_error = float(np.sqrt(np.sum(w * np.sum(dt**2, axis=1)) / (np.sum(w) * np.sum(t_ex**2))))
    else:
        ex_open, computed = sneddon_opening(s), jump[:, 1]
    opening = float(np.sqrt(np.sum(w * (computed[inner] - ex_open[inner]) ** 2) / np.sum(w * ex_open[inner] ** 2)))
    estimate = float(np.sqrt(np.sum(em**2) + np.sum(ef**2)))
    return {"grid": g, "mdg": mdg, "stress": stress, "eta_cells": em, "eta_fracture": ef,
            "estimate": estimate / norm, "stress_error": float(np.sqrt(err2.sum())) / norm,
            "stress_error_cells": np.sqrt(err2) / norm, "opening_error": opening, "norm": norm,
            "cells": g.num_cells, "fracture_cells": fr.num_cells, "iterations": res.iterations,
            "traction_error": traction_error, "converged": bool(res.converged),
            "seconds": time.perf_counter() - t0}


def flow_manufactured_run(n: int, *, seed: int | None = None, method: str = "mpfa") -> dict:
    """-div grad p = f on the unit square, p = x(1-x) sin(2 pi y) (zero on the boundary), on
    ``n`` x ``n`` perturbed Delaunay triangles; the flow indicator, the exact errors
    ``||grad(p - s_h)||`` and ``||u - sigma_h||`` (7-point rule) and the effectivities."""
    from .discretization.bc import ScalarBC
    from .discretization.mpfa import mpfa
    from .discretization.tpfa import tpfa
    from .grids.structured import rectangle_triangles
    from .solvers.linear import solve

    g = rectangle_triangles(n, n, perturbation=0.2, pattern="delaunay", seed=n if seed is None else seed)
    pi = np.pi

    def f(x, y):
        return (2.0 + 4.0 * pi**2 * x * (1 - x)) * np.sin(2 * pi * y)

    def grad(x, y):
        return np.stack([(1 - 2 * x) * np.sin(2 * pi * y), 2 * pi * x * (1 - x) * np.cos(2 * pi * y)], axis=-1)

    xq = _quad_points(g)
    src = g.cell_volumes * np.einsum("q,cq->c", _W7, f(xq[..., 0], xq[..., 1]))
    vals = np.zeros(g.num_faces)
    bc = ScalarBC.all_dirichlet(g, vals)
    d = {"mpfa": mpfa, "tpfa": tpfa}[method](g, np.eye(2), bc)
    a, b = d.steady_system(g.divergence(), vals, src)
    p = solve(a, b, backend="scipy")
    q = d.face_flux(p, vals)
    eta = flow_indicator(g, q, p, 1.0, dirichlet_faces=g.boundary_faces, dirichlet_values=vals)
    gs = _p1_gradient(g, potential_nodes(g, q, p, 1.0, g.boundary_faces, vals))
    gp = grad(xq[..., 0], xq[..., 1])  # (Nc, 7, 2)
    sig = rt0_flux(g, q, xq)
    e_pot = float(np.sqrt(np.sum(g.cell_volumes * np.einsum("q,cq->c", _W7, np.sum((gp - gs[:, None]) ** 2, -1)))))
    e_flux = float(np.sqrt(np.sum(g.cell_volumes * np.einsum("q,cq->c", _W7, np.sum((-gp - sig) ** 2, -1)))))
    est = float(np.sqrt(np.sum(eta**2)))
    return {"grid": g, "eta": eta, "estimate": est, "potential_error": e_pot, "flux_error": e_flux,
            "effectivity": est / np.hypot(e_pot, e_flux), "flux_effectivity": est / e_flux,
            "cells": g.num_cells, "balance": float(np.abs(g.divergence() @ q - src).max())}


def crack_adapt(refinement: float, target_error: float, angle_deg: float = 0.0, offset=(0.0, 0.0), *,
                order: float = 2.0, gradient: float = 0.5, case: str = "sneddon") -> tuple[dict, dict]:
    """One adaptation step on Sneddon's crack (:func:`crack_run`): solve at ``refinement``,
    size field of the mechanics indicators (fracture cells split onto their wall cells) for
    ``target_error`` (relative, as ``estimate``), bounds ``[h / 8, 20 h]``; the runs before and after."""
    from .verification.problems import BOX

    r0 = crack_run(refinement, angle_deg, offset, case=case)
    mdg = r0["mdg"]
    ind = {"mechanics": r0["eta_cells"] / r0["norm"], "fracture_mechanics": r0["eta_fracture"] / r0["norm"]}
    eta = combined_matrix_indicator(mdg, ind)
    h = 1.0 / refinement
    size, _ = size_field(mdg.matrix, eta, target_error, BOX, order=order, h_min=h / 8.0, h_max=20.0 * h,
                         gradient=gradient)
    return r0, crack_run(refinement, angle_deg, offset, size_at=size, case=case)
