"""The coupled flow estimator on VERIFICATION 2b (the manufactured mixed-dimensional case of
``tests/test_fracture_flow.py``): the three indicators (matrix, fracture, interface law) and the
energy error of their reconstruction, computed with the exact solution."""
from __future__ import annotations

import numpy as np

from manufactured import TRI_POINTS, TRI_WEIGHTS
from refstate_dfm.discretization.bc import ScalarBC
from refstate_dfm.equations import flow
from refstate_dfm.equations.flow_problem import FlowProblem
from refstate_dfm.indicators import (
    _end_fluxes,
    _p1_gradient,
    flow_indicator,
    fracture_flow_indicator,
    fracture_potential_nodes,
    interface_flow_indicator,
    potential_nodes,
    rt0_flux,
    wall_potential_nodes,
)
from test_fracture_flow import UNIT_FLUID, Varela, _subdivide

GL_X, GL_W = np.polynomial.legendre.leggauss(5)  # exact for the degree-8 integrands on segments


def _segment(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Gauss points (n, 5, 2) and weights (n, 5) on the segments a -> b."""
    t = 0.5 * (GL_X + 1.0)
    pts = a[:, None, :] + t[None, :, None] * (b - a)[:, None, :]
    return pts, 0.5 * GL_W[None, :] * np.linalg.norm(b - a, axis=1)[:, None]


def coupled_estimate(mdg, walls: bool = True) -> dict[str, float]:
    """Solve 2b on ``mdg`` (MPFA) and return the squared indicators (``eta_matrix``,
    ``eta_fracture``, ``eta_interface``) and the squared energy errors of the reconstruction
    (``err_matrix``: ||grad(p - s_h)||^2 + ||u - sigma_h||^2, ``err_fracture`` the same along the
    fracture, ``err_interface``: ||lambda - lambda_h||^2 + ||(tr p - p_f) - (tr s_h - s_f)||^2;
    k = T = 1, kappa_perp 2 / a = 1). ``walls``: the matrix potential's wall nodes from the interface
    law (:func:`~refstate_dfm.indicators.wall_potential_nodes`, as ``error_indicators`` does), else
    the Oswald average of the matrix alone."""
    V = Varela
    g, fr, itf = mdg.matrix, mdg.fracture, mdg.interface
    wall = np.isin(np.arange(g.num_faces), itf.matrix_face)
    outer = g.boundary_faces & ~wall
    fc = g.face_centers
    dvals = np.where(outer, V.pressure(fc[:, 0], fc[:, 1]), 0.0)
    ops = flow.build_flow_operators(mdg, 1.0, ScalarBC(dirichlet=outer, values=dvals), "mpfa")
    ya, yb = fr.nodes[fr.cell_nodes[:, 0], 1], fr.nodes[fr.cell_nodes[:, 1], 1]
    fsrc = (V.dbeta(yb) - V.dbeta(ya) - 2 * (V.int_beta(yb) - V.int_beta(ya))) * np.sign(yb - ya)
    model = FlowProblem(ops, UNIT_FLUID, aperture=1.0, kappa_perp=0.5, transmissivity=np.ones(fr.num_cells),
                        source=V.cell_sources(g), fracture_source=fsrc, pressure_scale=1e-2, flux_scale=1e-2)
    res = model.solve(np.zeros(model.unknowns.total))
    assert res.converged
    s, fl = model.unknowns.split(res.x), model.fluxes(res.x)
    q, qf, vm = fl["matrix"], fl["fracture"], s["v_m"]
    sm = potential_nodes(g, q, s["p"], 1.0, outer, dvals)
    sf = fracture_potential_nodes(fr, ops.fracture, qf, s["p_f"], 1.0)
    if walls:
        keep = np.zeros(g.num_nodes, dtype=bool)
        keep[g.face_nodes[outer].ravel()] = True
        sm = wall_potential_nodes(mdg, sm, sf, vm, 1.0, keep)
    out = {"eta_matrix": float(np.sum(flow_indicator(g, q, s["p"], 1.0, nodes=sm) ** 2)),
           "eta_fracture": float(np.sum(fracture_flow_indicator(fr, ops.fracture, qf, s["p_f"], 1.0) ** 2)),
           "eta_interface": float(np.sum(interface_flow_indicator(mdg, sm, sf, vm, 1.0) ** 2))}
    # matrix error: 16 sub-triangles per cell, degree-5 rule
    tri = g.nodes[g.cell_nodes]
    sub = _subdivide(tri, 2).reshape(16, g.num_cells, 3, 2).transpose(1, 0, 2, 3)  # (Nc, 16, 3, 2)
    pts = np.einsum("qk,cskd->csqd", TRI_POINTS, sub).reshape(g.num_cells, -1, 2)
    e1, e2 = sub[:, :, 1] - sub[:, :, 0], sub[:, :, 2] - sub[:, :, 0]
    area = 0.5 * np.abs(e1[..., 0] * e2[..., 1] - e1[..., 1] * e2[..., 0])  # (Nc, 16)
    w = (area[:, :, None] * TRI_WEIGHTS[None, None, :]).reshape(g.num_cells, -1)
    gx, gy = V.gradient(pts[..., 0], pts[..., 1])
    grad = np.stack([gx, gy], axis=-1)
    gs = _p1_gradient(g, sm)[:, None, :]
    sig = rt0_flux(g, q, pts)
    out["err_matrix"] = float(np.sum(w * (np.sum((grad - gs) ** 2, axis=-1) + np.sum((-grad - sig) ** 2, axis=-1))))
    # fracture error along each cell, s from end 0 to end 1
    a, b = fr.nodes[fr.cell_nodes[:, 0]], fr.nodes[fr.cell_nodes[:, 1]]
    gp, gw = _segment(a, b)
    L = np.linalg.norm(b - a, axis=1)
    t = np.linalg.norm(gp - a[:, None, :], axis=2) / L[:, None]
    dy = np.sign(b[:, 1] - a[:, 1])[:, None]
    dpf = -V.dbeta(gp[..., 1]) * dy  # d p_f / ds, p_f = -beta
    s0, s1 = _end_fluxes(ops.fracture, qf, fr.num_cells)
    sigf = s0[:, None] + t * (s1 - s0)[:, None]
    dsf = ((sf[fr.cell_nodes[:, 1]] - sf[fr.cell_nodes[:, 0]]) / L)[:, None]
    out["err_fracture"] = float(np.sum(gw * ((dpf - dsf) ** 2 + (-dpf - sigf) ** 2)))
    # interface error on each wall face (both sides): lambda = tr p - p_f = beta
    fn = g.face_nodes[itf.matrix_face]
    pa, pb = g.nodes[fn[:, 0]], g.nodes[fn[:, 1]]
    ip, iw = _segment(pa, pb)
    cn = fr.cell_nodes[itf.fracture_cell]
    near0 = np.linalg.norm(pa - fr.nodes[cn[:, 0]], axis=1) <= np.linalg.norm(pa - fr.nodes[cn[:, 1]], axis=1)
    fa, fb = np.where(near0, cn[:, 0], cn[:, 1]), np.where(near0, cn[:, 1], cn[:, 0])
    ti = np.linalg.norm(ip - pa[:, None, :], axis=2) / np.linalg.norm(pb - pa, axis=1)[:, None]
    jump_h = (sm[fn[:, 0]] - sf[fa])[:, None] * (1 - ti) + (sm[fn[:, 1]] - sf[fb])[:, None] * ti
    lam_h = (vm / itf.cell_volumes)[:, None]
    beta = V.beta(ip[..., 1])
    out["err_interface"] = float(np.sum(iw * ((beta - lam_h) ** 2 + (beta - jump_h) ** 2)))
    return out
