"""Manufactured solutions for flow verification (sympy), quadrature and error norms.

The mechanics helpers live in ``tests/manufactured_mech.py``. Everything here is test support:
exact fields are derived symbolically, lambdified, and integrated with fixed quadrature rules
(7-point degree-5 rule on triangles, Gauss-Legendre on faces).
"""
from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import sympy as sp

from refstate_dfm.grids.grid import Grid

X, Y = sp.symbols("x y", real=True)


# ----------------------------------------------------------------------------- quadrature
def _triangle_rule_deg5() -> tuple[np.ndarray, np.ndarray]:
    """7-point degree-5 rule on the reference triangle: barycentric points (7, 3), weights (7,)."""
    r15 = np.sqrt(15.0)
    a1, a2 = (6.0 - r15) / 21.0, (6.0 + r15) / 21.0
    w1, w2 = (155.0 - r15) / 1200.0, (155.0 + r15) / 1200.0
    pts = [(1 / 3, 1 / 3, 1 / 3)]
    wts = [9.0 / 40.0]
    for a, w in ((a1, w1), (a2, w2)):
        b = 1.0 - 2.0 * a
        pts += [(a, a, b), (a, b, a), (b, a, a)]
        wts += [w, w, w]
    return np.array(pts), np.array(wts)


TRI_POINTS, TRI_WEIGHTS = _triangle_rule_deg5()


def integrate_cells(grid: Grid, fun: Callable[[np.ndarray, np.ndarray], np.ndarray]) -> np.ndarray:
    """Integral of ``fun(x, y)`` (vectorized, scalar valued) over every cell."""
    corners = grid.nodes[grid.cell_nodes]  # (Nc, 3, 2)
    pts = np.einsum("qk,ckd->cqd", TRI_POINTS, corners)  # (Nc, 7, 2)
    vals = np.asarray(fun(pts[..., 0], pts[..., 1]), dtype=float) * np.ones(pts.shape[:2])
    return grid.cell_volumes * (vals @ TRI_WEIGHTS)


def integrate_faces(grid: Grid, fun: Callable, order: int = 4) -> np.ndarray:
    """Integral over every face of ``fun(x, y, n)``, ``n`` (Nf, q, 2) the length-scaled normal.

    Returns the face integral of ``fun(x, y, n_unit) ds`` written as sum_w fun(x, y, n) w (the
    length scaling of ``n`` provides ``ds``).
    """
    s, w = np.polynomial.legendre.leggauss(order)
    s, w = 0.5 * (s + 1.0), 0.5 * w
    a = grid.nodes[grid.face_nodes[:, 0]]
    b = grid.nodes[grid.face_nodes[:, 1]]
    pts = a[:, None, :] + s[None, :, None] * (b - a)[:, None, :]  # (Nf, q, 2)
    n = np.broadcast_to(grid.face_normals[:, None, :], pts.shape)
    vals = np.asarray(fun(pts[..., 0], pts[..., 1], n), dtype=float)
    return vals @ w


# ----------------------------------------------------------------------------- flow solution
@dataclass(frozen=True)
class FlowSolution:
    """Exact steady Darcy solution ``-div(K (grad p - f)) = source``, K a constant 2x2 tensor."""

    p_expr: sp.Expr
    K: np.ndarray  # (2, 2)
    pressure: Callable
    gradient: Callable  # returns (px, py)
    source: Callable

    @classmethod
    def create(cls, p_expr: sp.Expr, K=((1.0, 0.0), (0.0, 1.0)),
               vector_source=(0.0, 0.0)) -> FlowSolution:
        K = np.array(K, dtype=float)
        Ks = sp.Matrix(K.tolist())
        fv = sp.Matrix(list(vector_source))
        grad = sp.Matrix([sp.diff(p_expr, X), sp.diff(p_expr, Y)])
        darcy = -Ks * (grad - fv)
        src = sp.simplify(sp.diff(darcy[0], X) + sp.diff(darcy[1], Y))
        return cls(p_expr=p_expr, K=K,
                   pressure=sp.lambdify((X, Y), p_expr, "numpy"),
                   gradient=sp.lambdify((X, Y), (grad - fv).T.tolist()[0], "numpy"),
                   source=sp.lambdify((X, Y), src, "numpy"))

    def cell_source(self, grid: Grid) -> np.ndarray:
        """Exact integral of the source over each cell."""
        return integrate_cells(grid, self.source)

    def cell_pressure(self, grid: Grid) -> np.ndarray:
        return self._p(grid.cell_centers)

    def face_pressure(self, grid: Grid) -> np.ndarray:
        return self._p(grid.face_centers)

    def _p(self, x: np.ndarray) -> np.ndarray:
        return np.asarray(self.pressure(x[:, 0], x[:, 1]), dtype=float) * np.ones(len(x))

    def face_flux(self, grid: Grid, order: int = 4) -> np.ndarray:
        """Exact face-integrated Darcy flux ``-int K (grad p - f) . n ds`` along face normals."""
        K = self.K

        def fun(x, y, n):
            gx, gy = (np.asarray(v, dtype=float) * np.ones_like(x) for v in self.gradient(x, y))
            ux = -(K[0, 0] * gx + K[0, 1] * gy)
            uy = -(K[1, 0] * gx + K[1, 1] * gy)
            return ux * n[..., 0] + uy * n[..., 1]

        return integrate_faces(grid, fun, order)


# ----------------------------------------------------------------------------- norms and rates
def relative_l2_cells(grid: Grid, approx: np.ndarray, exact: np.ndarray) -> float:
    """Volume-weighted relative L2 error of cell values."""
    w = grid.cell_volumes
    return float(np.sqrt(np.sum(w * (approx - exact) ** 2) / np.sum(w * exact**2)))


def relative_l2_faces(grid: Grid, approx: np.ndarray, exact: np.ndarray,
                      mask: np.ndarray | None = None) -> float:
    """Face-area-weighted relative L2 error of face-integrated fluxes (compared as flux densities)."""
    a = grid.face_areas
    if mask is None:
        mask = np.ones(a.size, dtype=bool)
    a = a[mask]
    e = (approx[mask] - exact[mask]) / a
    x = exact[mask] / a
    return float(np.sqrt(np.sum(a * e**2) / np.sum(a * x**2)))


def mesh_size(grid: Grid) -> float:
    """Square root of the mean cell area (a robust h for quasi-uniform meshes)."""
    return float(np.sqrt(np.mean(grid.cell_volumes)))


def observed_rates(h, errors) -> np.ndarray:
    """Rates log(e_i / e_{i+1}) / log(h_i / h_{i+1}) between consecutive levels."""
    h, e = np.asarray(h, dtype=float), np.asarray(errors, dtype=float)
    return np.log(e[:-1] / e[1:]) / np.log(h[:-1] / h[1:])


def box_sides(grid: Grid, box=(0.0, 0.0, 1.0, 1.0), tol: float = 1e-9) -> dict[str, np.ndarray]:
    """Boundary-face masks of the four sides of a rectangle: left, right, bottom, top."""
    x0, y0, x1, y1 = box
    fc = grid.face_centers
    b = grid.boundary_faces
    return {
        "left": b & (np.abs(fc[:, 0] - x0) < tol),
        "right": b & (np.abs(fc[:, 0] - x1) < tol),
        "bottom": b & (np.abs(fc[:, 1] - y0) < tol),
        "top": b & (np.abs(fc[:, 1] - y1) < tol),
    }
