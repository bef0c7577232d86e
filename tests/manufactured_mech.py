"""Manufactured solutions (sympy) and quadrature helpers for the mechanics/Biot tests.

Conventions as in the library: plane strain, tension positive, total stress
``sigma = 2 mu eps(u) + lam div(u) I - alpha p I``; momentum ``div sigma + b = 0`` (so the body
force is ``b = -div sigma``); mass ``d/dt(alpha div u + S p) + div q = f`` with the Darcy flux
``q = -k grad p``.
"""
from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import sympy as sp

X, Y, T = sp.symbols("x y t", real=True)

# Dunavant degree-5, 7-point rule on the reference triangle (barycentric coordinates, weights
# summing to 1).
_A1, _B1 = 0.059715871789770, 0.470142064105115
_A2, _B2 = 0.797426985353087, 0.101286507323456
_TRI_BARY = np.array([
    [1 / 3, 1 / 3, 1 / 3],
    [_A1, _B1, _B1], [_B1, _A1, _B1], [_B1, _B1, _A1],
    [_A2, _B2, _B2], [_B2, _A2, _B2], [_B2, _B2, _A2],
])
_TRI_W = np.array([0.225] + [0.132394152788506] * 3 + [0.125939180544827] * 3)
# 3-point Gauss on [0, 1]
_GL_X = 0.5 + 0.5 * np.array([-np.sqrt(3 / 5), 0.0, np.sqrt(3 / 5)])
_GL_W = np.array([5 / 18, 8 / 18, 5 / 18])


def cell_integral(grid, f: Callable[[np.ndarray, np.ndarray], np.ndarray]) -> np.ndarray:
    """``int_K f`` per cell with a degree-5 rule; ``f(x, y)`` returns (N,) or (N, m)."""
    p = grid.nodes[grid.cell_nodes]  # (Nc, 3, 2)
    pts = np.einsum("qk,ckd->cqd", _TRI_BARY, p)  # (Nc, 7, 2)
    vals = np.asarray(f(pts[..., 0].ravel(), pts[..., 1].ravel()))
    vals = vals.reshape((grid.num_cells, len(_TRI_W)) + vals.shape[1:])
    return np.einsum("q,cq...->c...", _TRI_W, vals) * grid.cell_volumes.reshape(
        (-1,) + (1,) * (vals.ndim - 2))


def face_integral(grid, f: Callable[[np.ndarray, np.ndarray], np.ndarray]) -> np.ndarray:
    """``int_f f ds`` per face with 3-point Gauss; ``f(x, y)`` returns (N,) or (N, m)."""
    a = grid.nodes[grid.face_nodes[:, 0]]
    b = grid.nodes[grid.face_nodes[:, 1]]
    pts = a[:, None, :] + _GL_X[None, :, None] * (b - a)[:, None, :]  # (Nf, 3, 2)
    vals = np.asarray(f(pts[..., 0].ravel(), pts[..., 1].ravel()))
    vals = vals.reshape((grid.num_faces, 3) + vals.shape[1:])
    return np.einsum("q,fq...->f...", _GL_W, vals) * grid.face_areas.reshape(
        (-1,) + (1,) * (vals.ndim - 2))


def _lamb(expr):
    fn = sp.lambdify((X, Y, T), expr, "numpy")

    def call(x, y, t=1.0):
        x = np.asarray(x, dtype=float)
        v = fn(x, np.asarray(y, dtype=float), t)
        return np.broadcast_to(np.asarray(v, dtype=float), x.shape).copy()

    return call


@dataclass
class Manufactured:
    """Callables ``f(x, y, t)`` of a manufactured (poro)elastic solution."""

    u: Callable  # -> (N, 2)
    p: Callable  # -> (N,)
    stress: Callable  # total stress -> (N, 2, 2)
    body_force: Callable  # b = -div sigma -> (N, 2)
    flux: Callable  # q = -k grad p -> (N, 2)
    source: Callable  # f = d/dt(alpha div u + S p) + div q -> (N,)


def manufactured(u_expr, p_expr=0, *, mu=1.0, lam=1.0, alpha=0.0, storage=0.0, k=1.0) -> Manufactured:
    """Build the callables from sympy expressions in ``x, y, t`` (see module docstring)."""
    ux, uy = (sp.sympify(e) for e in u_expr)
    p = sp.sympify(p_expr)
    grad = sp.Matrix([[sp.diff(ux, X), sp.diff(ux, Y)], [sp.diff(uy, X), sp.diff(uy, Y)]])
    eps = (grad + grad.T) / 2
    div = grad.trace()
    sig = 2 * mu * eps + (lam * div - alpha * p) * sp.eye(2)
    b = [-(sp.diff(sig[i, 0], X) + sp.diff(sig[i, 1], Y)) for i in range(2)]
    q = [-k * sp.diff(p, X), -k * sp.diff(p, Y)]
    f = sp.diff(alpha * div + storage * p, T) + sp.diff(q[0], X) + sp.diff(q[1], Y)
    lu = [_lamb(sp.simplify(e)) for e in (ux, uy)]
    ls = [[_lamb(sp.simplify(sig[i, j])) for j in range(2)] for i in range(2)]
    lb = [_lamb(sp.simplify(e)) for e in b]
    lq = [_lamb(sp.simplify(e)) for e in q]
    lp, lf = _lamb(p), _lamb(sp.simplify(f))

    def vec(fs):
        return lambda x, y, t=1.0: np.stack([fn(x, y, t) for fn in fs], axis=-1)

    def mat(x, y, t=1.0):
        return np.stack([np.stack([ls[i][j](x, y, t) for j in range(2)], axis=-1) for i in range(2)],
                        axis=-2)

    return Manufactured(u=vec(lu), p=lp, stress=mat, body_force=vec(lb), flux=vec(lq), source=lf)


def face_traction(grid, sol: Manufactured, t: float = 1.0) -> np.ndarray:
    """Exact ``int_f sigma n_f`` (Nf, 2) along the unit face normal."""
    nrm = grid.face_normals / grid.face_areas[:, None]
    a = grid.nodes[grid.face_nodes[:, 0]]
    b = grid.nodes[grid.face_nodes[:, 1]]
    pts = a[:, None, :] + _GL_X[None, :, None] * (b - a)[:, None, :]
    s = sol.stress(pts[..., 0].ravel(), pts[..., 1].ravel(), t).reshape(grid.num_faces, 3, 2, 2)
    tr = np.einsum("fqij,fj->fqi", s, nrm)
    return np.einsum("q,fqi->fi", _GL_W, tr) * grid.face_areas[:, None]


def face_flux(grid, sol: Manufactured, t: float = 1.0) -> np.ndarray:
    """Exact ``int_f q . n_f`` (Nf,)."""
    nrm = grid.face_normals / grid.face_areas[:, None]
    return face_integral(grid, lambda x, y: np.einsum("ni,ni->n", sol.flux(x, y, t),
                                                       np.repeat(nrm, 3, axis=0)))


def rel_l2(err: np.ndarray, ref: np.ndarray, weights: np.ndarray) -> float:
    """Weighted relative L2 error; rows of ``err``/``ref`` are items (cells or faces)."""
    e = np.asarray(err).reshape(len(weights), -1)
    r = np.asarray(ref).reshape(len(weights), -1)
    return float(np.sqrt(np.sum(weights[:, None] * e ** 2) / np.sum(weights[:, None] * r ** 2)))


def rates(errors) -> np.ndarray:
    e = np.asarray(errors, dtype=float)
    return np.log2(e[:-1] / e[1:])


def refine_uniform(grid):
    """Split every triangle into four through its edge midpoints (a smooth refinement family)."""
    from refstate_dfm.grids.grid import Grid

    nn, nf = grid.num_nodes, grid.num_faces
    nodes = np.vstack([grid.nodes, grid.face_centers])
    cn = grid.cell_nodes
    m = nn + grid.cell_faces  # midpoint of edge (cn[:, j], cn[:, j+1]) is m[:, j]
    tris = np.vstack([
        np.column_stack([cn[:, 0], m[:, 0], m[:, 2]]),
        np.column_stack([cn[:, 1], m[:, 1], m[:, 0]]),
        np.column_stack([cn[:, 2], m[:, 2], m[:, 1]]),
        np.column_stack([m[:, 0], m[:, 1], m[:, 2]]),
    ])
    del nf
    return Grid.from_cells(nodes, tris)
