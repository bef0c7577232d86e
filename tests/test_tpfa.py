"""TPFA: same interface as MPFA, exact on K-orthogonal grids only, hydrostatic, conservation."""
from __future__ import annotations

import numpy as np
import pytest

from refstate_dfm.discretization.bc import ScalarBC
from refstate_dfm.discretization.errors import DiscretizationError
from refstate_dfm.discretization.mpfa import mpfa
from refstate_dfm.discretization.tpfa import tpfa
from refstate_dfm.grids.grid import Grid
from refstate_dfm.grids.structured import rectangle_triangles
from test_mpfa import hydrostatic, layered_grid, linear_bc, skewed, solve_steady


def equilateral_lattice(n: int = 10, m: int = 8, h: float = 0.1) -> Grid:
    """A parallelogram of equilateral triangles (K-orthogonal for isotropic K)."""
    i, j = np.meshgrid(np.arange(n + 1), np.arange(m + 1), indexing="xy")
    i, j = i.ravel(), j.ravel()
    nodes = h * np.column_stack([i + 0.5 * j, np.sqrt(3) / 2 * j])
    ci, cj = np.meshgrid(np.arange(n), np.arange(m), indexing="xy")
    v = (cj * (n + 1) + ci).ravel()
    tris = np.vstack([np.column_stack([v, v + 1, v + n + 1]),
                      np.column_stack([v + 1, v + n + 2, v + n + 1])])
    return Grid.from_cells(nodes, tris)


def mixed_mask(g: Grid) -> np.ndarray:
    fc = g.face_centers
    return g.boundary_faces & (fc[:, 0] < np.median(fc[:, 0]))


@pytest.mark.parametrize("bc_kind", ["dirichlet", "mixed"])
def test_tpfa_exact_on_k_orthogonal_grid(bc_kind):
    g = equilateral_lattice()
    assert np.allclose(np.degrees(g.cell_angles()), 60.0)
    K = np.full(g.num_cells, 3.0)
    grad = np.array([0.8, -0.5])
    dmask = g.boundary_faces.copy() if bc_kind == "dirichlet" else mixed_mask(g)
    bc, p_face, q_face = linear_bc(g, 3.0 * np.eye(2), grad, 1.0, dmask)
    d = tpfa(g, K, bc)
    p = solve_steady(g, d, bc.values)
    q = d.face_flux(p, bc.values)
    tr = d.pressure_trace(p, bc.values)
    b = g.boundary_faces
    ep = np.abs(p - (1.0 + g.cell_centers @ grad)).max()
    eq = np.abs(q - q_face).max() / np.abs(q_face).max()
    et = np.abs(tr[b] - p_face[b]).max()
    print(f"\n[tpfa K-orthogonal {bc_kind}] |p err| {ep:.2e} |q err|/|q| {eq:.2e} |trace err| {et:.2e}")
    assert ep < 1e-12 and eq < 1e-12 and et < 1e-12


@pytest.mark.parametrize("bc_kind", ["dirichlet", "mixed"])
def test_tpfa_not_exact_on_skewed_grid(bc_kind):
    """Documented inconsistency: on non-K-orthogonal triangles TPFA misses linear fields
    (MPFA on the same grid is exact)."""
    g = skewed(rectangle_triangles(10, 8, pattern="right"))
    grad = np.array([0.8, -0.5])
    dmask = g.boundary_faces.copy() if bc_kind == "dirichlet" else mixed_mask(g)
    bc, p_face, q_face = linear_bc(g, np.eye(2), grad, 1.0, dmask)
    errs = {}
    for meth in (tpfa, mpfa):
        d = meth(g, 1.0, bc)
        p = solve_steady(g, d, bc.values)
        errs[meth.__name__] = (np.abs(p - (1.0 + g.cell_centers @ grad)).max(),
                               np.abs(d.face_flux(p, bc.values) - q_face).max() / np.abs(q_face).max())
    print(f"\n[tpfa skewed {bc_kind}] tpfa |p err| {errs['tpfa'][0]:.2e} |q err|/|q| {errs['tpfa'][1]:.2e};"
          f" mpfa {errs['mpfa'][0]:.1e} / {errs['mpfa'][1]:.1e}")
    assert errs["tpfa"][0] > 1e-3 and errs["tpfa"][1] > 1e-2
    assert errs["mpfa"][0] < 1e-12 and errs["mpfa"][1] < 1e-12


@pytest.mark.parametrize("layers", [False, True], ids=["uniform", "two-density"])
@pytest.mark.parametrize("angle", [0.0, 0.4])
def test_tpfa_hydrostatic_zero_flux(layers, angle):
    g, up = layered_grid(angle)
    f, p, rho = hydrostatic(g, up, 1000.0, 1800.0 if layers else 1000.0)
    K = np.where(g.cell_centers @ up < 0.5, 1.0, 0.05)
    top = g.boundary_faces & (g.face_centers @ up > 1 - 1e-9)
    vals = np.where(top, p(g.face_centers), 0.0)
    d = tpfa(g, K, ScalarBC(top, vals))
    scale = 1000.0 * 9.81 * g.face_areas.max()
    q = d.face_flux(p(g.cell_centers), vals, f)
    b = g.boundary_faces
    tr = d.pressure_trace(p(g.cell_centers), vals, f)
    ph = solve_steady(g, d, vals, f=f)
    print(f"\n[tpfa hydrostatic layers={layers} angle={angle}] max|q|/scale {np.abs(q).max() / scale:.2e}"
          f" |p-p_hyd|/p {np.abs(ph - p(g.cell_centers)).max() / 1e5:.2e}")
    assert np.abs(q).max() < 1e-12 * scale
    assert np.abs(tr[b] - p(g.face_centers[b])).max() < 1e-12 * 1e5
    assert np.abs(ph - p(g.cell_centers)).max() < 1e-11 * 1e5
    assert np.abs(d.face_flux(ph, vals, f)).max() < 1e-10 * scale


def test_tpfa_conservation_and_interface():
    g = rectangle_triangles(10, 10, perturbation=0.2, pattern="delaunay", seed=1)
    rng = np.random.default_rng(1)
    dmask = mixed_mask(g)
    vals = np.where(dmask, rng.normal(size=g.num_faces), np.where(g.boundary_faces, -0.2, 0.0))
    bc = ScalarBC(dmask, vals)
    K = rng.uniform(0.1, 10.0, g.num_cells)
    src = rng.normal(size=g.num_cells) * g.cell_volumes
    f = rng.normal(size=(g.num_cells, 2))
    d = tpfa(g, K, bc)
    dm = mpfa(g, K, bc)
    for name in ("flux", "bound_flux", "vector_source", "bound_pressure_cell",
                 "bound_pressure_face", "bound_pressure_vector_source"):
        assert getattr(d, name).shape == getattr(dm, name).shape
        assert getattr(d, name).format == "csr"
    assert d.method == "tpfa"
    p = solve_steady(g, d, vals, src, f)
    q = d.face_flux(p, vals, f)
    res = np.abs(g.divergence() @ q - src).max()
    print(f"\n[tpfa conservation] max |div q - source| = {res:.2e}")
    assert res < 1e-12 * max(np.abs(src).max(), np.abs(q).max())
    neu = bc.face_types(g)[1]
    assert np.array_equal(q[neu], vals[neu])
    # two-point stencil: at most two cells per face
    assert np.diff(d.flux.indptr).max() == 2
    # the Neumann trace recovers the face pressure of the two-point flux
    tr = d.pressure_trace(p, vals, f)
    c0 = g.face_cells[neu, 0]
    dd = g.face_centers[neu] - g.cell_centers[c0]
    t0 = np.einsum("fi,fi->f", g.face_normals[neu], dd) * K[c0] / np.einsum("fi,fi->f", dd, dd)
    assert np.allclose(t0 * (p[c0] + np.einsum("fi,fi->f", f[c0], dd) - tr[neu]), vals[neu])


def test_tpfa_rejects_negative_transmissibility_and_bad_input():
    g = skewed(rectangle_triangles(6, 6, pattern="right"), shear=2.0)
    K = np.array([[100.0, -9.9], [-9.9, 1.0]])
    with pytest.raises(DiscretizationError, match="half transmissibility is not positive in cells"):
        tpfa(g, K, ScalarBC.all_dirichlet(g))
    with pytest.raises(DiscretizationError, match="not positive definite"):
        tpfa(g, -1.0, ScalarBC.all_dirichlet(g))
