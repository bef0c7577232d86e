"""MPFA O-method: exactness, boundary conditions, trace, gravity, conservation, bad input."""
from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from manufactured import box_sides
from refstate_dfm.discretization.bc import ScalarBC
from refstate_dfm.discretization.errors import BoundaryConditionError, DiscretizationError
from refstate_dfm.discretization.mpfa import FlowDiscretization, mpfa, permeability_tensors
from refstate_dfm.discretization.subcell import SubcellTopology
from refstate_dfm.grids.grid import Grid
from refstate_dfm.grids.structured import rectangle_triangles
from refstate_dfm.solvers.linear import solve

K_FULL = np.array([[2.0, 0.7], [0.7, 1.0]])


def skewed(grid: Grid, shear: float = 0.6) -> Grid:
    """Affinely sheared copy (x + shear*y, y): obtuse, non-Delaunay, non-K-orthogonal cells."""
    x = grid.nodes
    return Grid.from_cells(np.column_stack([x[:, 0] + shear * x[:, 1], x[:, 1]]), grid.cell_nodes)


def grids():
    yield "right-perturbed", rectangle_triangles(11, 9, perturbation=0.2, pattern="right", seed=4)
    yield "alternating-perturbed", rectangle_triangles(9, 12, perturbation=0.2, pattern="alternating", seed=5)
    yield "delaunay-perturbed", rectangle_triangles(10, 10, perturbation=0.2, pattern="delaunay", seed=6)
    yield "skewed", skewed(rectangle_triangles(10, 8, perturbation=0.15, pattern="right", seed=7))


GRIDS = dict(grids())


def linear_bc(grid: Grid, K: np.ndarray, grad: np.ndarray, p0: float, dirichlet: np.ndarray):
    """Exact data of p = p0 + grad.x: Dirichlet pressure, Neumann outward face flux."""
    p_face = p0 + grid.face_centers @ grad
    q_face = -(grid.face_normals @ (K @ grad))
    vals = np.where(dirichlet, p_face, np.where(grid.boundary_faces, q_face, 0.0))
    return ScalarBC(dirichlet=dirichlet, values=vals), p_face, q_face


def solve_steady(grid, disc: FlowDiscretization, bc_values, source=None, f=None):
    src = np.zeros(grid.num_cells) if source is None else source
    a, b = disc.steady_system(grid.divergence(), bc_values, src, f)
    return solve(a, b, backend="scipy")


def mixed_mask(grid: Grid) -> np.ndarray:
    """Dirichlet on the bottom side and on the left half of the boundary, Neumann elsewhere."""
    sides = box_sides(grid, box=tuple(grid.nodes.min(0)) + tuple(grid.nodes.max(0)))
    fc = grid.face_centers
    return grid.boundary_faces & ((fc[:, 0] < np.median(fc[:, 0])) | sides["bottom"])


# ------------------------------------------------------------------------------ exactness
@pytest.mark.parametrize("name", list(GRIDS))
@pytest.mark.parametrize("bc_kind", ["dirichlet", "mixed"])
@pytest.mark.parametrize("K", [1.0, K_FULL], ids=["K=I", "K-full"])
def test_linear_pressure_reproduced(name, bc_kind, K):
    g = GRIDS[name]
    kt = permeability_tensors(K, g.num_cells)[0]
    grad = np.array([0.3, -1.2])
    dmask = g.boundary_faces.copy() if bc_kind == "dirichlet" else mixed_mask(g)
    bc, p_face, q_face = linear_bc(g, kt, grad, 2.0, dmask)
    d = mpfa(g, K, bc)
    p = solve_steady(g, d, bc.values)
    p_ex = 2.0 + g.cell_centers @ grad
    q = d.face_flux(p, bc.values)
    tr = d.pressure_trace(p, bc.values)
    b = g.boundary_faces
    ep = np.abs(p - p_ex).max()
    eq = np.abs(q - q_face).max() / np.abs(q_face).max()
    et = np.abs(tr[b] - p_face[b]).max()
    print(f"\n[mpfa linear {name} {bc_kind}] |p err| {ep:.2e} |q err|/|q| {eq:.2e} |trace err| {et:.2e}")
    assert ep < 1e-12 and eq < 1e-12 and et < 1e-12
    assert np.all(tr[~b] == 0)
    # flux of the exact cell pressures, without a solve (consistency of the operators)
    assert np.abs(d.face_flux(p_ex, bc.values) - q_face).max() < 1e-12


def test_neumann_rows_are_exact_data():
    g = GRIDS["delaunay-perturbed"]
    bc = ScalarBC(mixed_mask(g))
    d = mpfa(g, K_FULL, bc)
    neu = bc.face_types(g)[1]
    assert d.flux[neu].nnz == 0 and d.vector_source[neu].nnz == 0
    bf = d.bound_flux[neu].tocoo()
    assert np.all(bf.data == 1.0) and np.array_equal(np.flatnonzero(neu)[bf.row], bf.col)
    dirf = bc.face_types(g)[0]
    bp = d.bound_pressure_face[dirf].tocoo()
    assert np.all(bp.data == 1.0) and np.array_equal(np.flatnonzero(dirf)[bp.row], bp.col)
    assert d.bound_pressure_cell[dirf].nnz == 0
    assert d.bound_pressure_cell[~g.boundary_faces].nnz == 0


def wall_grid(seed: int = 2) -> tuple[Grid, np.ndarray]:
    """A grid with an internal 'fracture': the horizontal edges at y = 0.5 for 0.25 < x < 0.75
    are split into two boundary faces (nodes left unsplit, so the regions of the fracture nodes
    hold both walls, like tip nodes)."""
    base = rectangle_triangles(12, 12, perturbation=0.2, pattern="alternating", seed=seed)
    x = base.nodes.copy()
    # snap the lattice row j = 6 back onto y = 0.5 so the fracture is straight
    row = np.abs(base.nodes[:, 1] * 12 - 6) < 0.25
    x[row, 1] = 0.5
    g0 = Grid.from_cells(x, base.cell_nodes)
    a = g0.nodes[g0.cell_nodes]
    b = np.roll(a, -1, axis=1)
    mid = 0.5 * (a + b)
    unpaired = (np.abs(a[..., 1] - 0.5) < 1e-12) & (np.abs(b[..., 1] - 0.5) < 1e-12) \
        & (mid[..., 0] > 0.25) & (mid[..., 0] < 0.75)
    g = Grid.from_cells(g0.nodes, g0.cell_nodes, unpaired=unpaired)
    fc = g.face_centers
    wall = g.boundary_faces & (np.abs(fc[:, 1] - 0.5) < 1e-12)
    return g, wall


def test_fracture_walls_as_neumann_faces():
    """Wall faces carry the interface flux as Neumann data (outward = matrix -> fracture);
    linear pressure with the matching wall fluxes is reproduced, and the trace is exact."""
    g, wall = wall_grid()
    assert wall.sum() >= 10
    grad = np.array([-0.4, 1.1])
    dmask = g.boundary_faces & ~wall
    bc, p_face, q_face = linear_bc(g, K_FULL, grad, 1.0, dmask)
    d = mpfa(g, K_FULL, bc)
    p = solve_steady(g, d, bc.values)
    tr = d.pressure_trace(p, bc.values)
    assert np.abs(p - (1.0 + g.cell_centers @ grad)).max() < 1e-12
    assert np.abs(tr[wall] - p_face[wall]).max() < 1e-12
    # the two walls of one fracture cell have opposite normals: v_m of both sides sum to zero
    # for a flux that just crosses the fracture
    q = d.face_flux(p, bc.values)
    up = wall & (g.face_normals[:, 1] > 0)
    assert np.isclose(q[up].sum(), -q[wall & ~up].sum())


# ------------------------------------------------------------------------------ gravity
def layered_grid(angle: float, nx: int = 12, ny: int = 10, seed: int = 3):
    """Perturbed grid with a straight layer interface at height 0.5, rotated by ``angle``."""
    base = rectangle_triangles(nx, ny, perturbation=0.2, pattern="alternating", seed=seed)
    x = base.nodes.copy()
    row = np.abs(base.nodes[:, 1] * ny - ny // 2) < 0.25
    x[row, 1] = 0.5
    c, s = np.cos(angle), np.sin(angle)
    rot = np.array([[c, -s], [s, c]])
    g = Grid.from_cells(x @ rot.T, base.cell_nodes)
    up = rot @ np.array([0.0, 1.0])
    return g, up


def hydrostatic(g: Grid, up: np.ndarray, rho_lo: float, rho_hi: float, g0: float = 9.81,
                p_top: float = 1e5):
    """Piecewise-linear continuous hydrostatic pressure and the cell-wise vector source."""
    zc = g.cell_centers @ up
    rho = np.where(zc < 0.5, rho_lo, rho_hi)
    gvec = -g0 * up
    f = rho[:, None] * gvec[None, :]

    def p(x):
        z = x @ up
        return np.where(z >= 0.5, p_top + rho_hi * g0 * (1.0 - z),
                        p_top + rho_hi * g0 * 0.5 + rho_lo * g0 * (0.5 - z))

    return f, p, rho


@pytest.mark.parametrize("layers", [False, True], ids=["uniform", "two-density"])
@pytest.mark.parametrize("angle", [0.0, 0.4])
def test_hydrostatic_zero_flux(layers, angle):
    g, up = layered_grid(angle)
    f, p, rho = hydrostatic(g, up, 1000.0, 1800.0 if layers else 1000.0)
    zc = g.cell_centers @ up
    K = np.where((zc < 0.5)[:, None, None], K_FULL, 0.1 * K_FULL[::-1, ::-1])
    top = g.boundary_faces & (g.face_centers @ up > 1 - 1e-9)
    vals = np.where(top, p(g.face_centers), 0.0)
    bc = ScalarBC(top, vals)  # pressure on top, no flow elsewhere
    d = mpfa(g, K, bc)
    scale = 1000.0 * 9.81 * np.abs(K).max() * g.face_areas.max()  # flux scale of one face
    q = d.face_flux(p(g.cell_centers), vals, f)
    tr = d.pressure_trace(p(g.cell_centers), vals, f)
    b = g.boundary_faces
    # solving the problem reproduces the hydrostatic pressure
    ph = solve_steady(g, d, vals, f=f)
    qh = d.face_flux(ph, vals, f)
    print(f"\n[mpfa hydrostatic layers={layers} angle={angle}] max|q|/scale {np.abs(q).max() / scale:.2e}"
          f" solved: max|q|/scale {np.abs(qh).max() / scale:.2e},"
          f" |p-p_hyd|/p {np.abs(ph - p(g.cell_centers)).max() / 1e5:.2e}")
    assert np.abs(q).max() < 1e-12 * scale
    assert np.abs(tr[b] - p(g.face_centers[b])).max() < 1e-12 * 1e5
    assert np.abs(ph - p(g.cell_centers)).max() < 1e-11 * 1e5
    assert np.abs(qh).max() < 1e-10 * scale


def test_vector_source_matches_pressure_gradient_shift():
    """A constant f acts like a pressure gradient: flux(p + f.x) = flux(p) - vector_source f."""
    g = GRIDS["skewed"]
    bc = ScalarBC.all_dirichlet(g)
    d = mpfa(g, K_FULL, bc)
    fv = np.array([0.7, -0.2])
    f = np.tile(fv, (g.num_cells, 1))
    lin_c, lin_f = g.cell_centers @ fv, np.where(g.boundary_faces, g.face_centers @ fv, 0.0)
    q1 = d.face_flux(lin_c, lin_f)
    q2 = d.vector_source @ f.ravel()
    assert np.abs(q1 + q2).max() < 1e-12 * np.abs(q1).max()


def test_no_vector_source():
    g = GRIDS["right-perturbed"]
    d = mpfa(g, 1.0, ScalarBC.all_dirichlet(g), vector_source=False)
    assert d.vector_source is None and d.bound_pressure_vector_source is None
    with pytest.raises(DiscretizationError, match="vector_source=False"):
        d.face_flux(np.zeros(g.num_cells), np.zeros(g.num_faces), np.zeros(2 * g.num_cells))


# ------------------------------------------------------------------------------ conservation
def test_local_conservation_in_solved_problem():
    g = GRIDS["delaunay-perturbed"]
    rng = np.random.default_rng(0)
    src = rng.normal(size=g.num_cells) * g.cell_volumes
    dmask = mixed_mask(g)
    vals = np.where(dmask, rng.normal(size=g.num_faces), np.where(g.boundary_faces, 0.1, 0.0))
    bc = ScalarBC(dmask, vals)
    K = permeability_tensors(K_FULL, g.num_cells) * rng.uniform(0.1, 10, g.num_cells)[:, None, None]
    f = rng.normal(size=(g.num_cells, 2))
    d = mpfa(g, K, bc)
    p = solve_steady(g, d, vals, src, f)
    q = d.face_flux(p, vals, f)
    res = g.divergence() @ q - src
    print(f"\n[mpfa conservation] max |div q - source| = {np.abs(res).max():.2e}"
          f" (source scale {np.abs(src).max():.2e})")
    assert np.abs(res).max() < 1e-12 * max(np.abs(src).max(), np.abs(q).max())
    # Neumann faces carry exactly the data
    neu = bc.face_types(g)[1]
    assert np.array_equal(q[neu], vals[neu])


# ------------------------------------------------------------------------------ properties
@settings(max_examples=15, deadline=None)
@given(seed=st.integers(0, 10_000), kxx=st.floats(0.1, 10), kyy=st.floats(0.1, 10),
       rho=st.floats(-0.9, 0.9), gx=st.floats(-5, 5), gy=st.floats(-5, 5),
       pattern=st.sampled_from(["right", "alternating", "delaunay"]))
def test_linear_exactness_property(seed, kxx, kyy, rho, gx, gy, pattern):
    g = rectangle_triangles(6, 5, perturbation=0.2, pattern=pattern, seed=seed)
    kxy = rho * np.sqrt(kxx * kyy)
    K = np.array([[kxx, kxy], [kxy, kyy]])
    grad = np.array([gx, gy])
    bc, p_face, q_face = linear_bc(g, K, grad, 0.5, mixed_mask(g))
    d = mpfa(g, np.array([kxx, kyy, kxy])[None, :].repeat(g.num_cells, 0), bc)
    p_ex = 0.5 + g.cell_centers @ grad
    scale = 1.0 + np.abs(q_face).max()
    assert np.abs(d.face_flux(p_ex, bc.values) - q_face).max() < 1e-11 * scale
    tr = d.pressure_trace(p_ex, bc.values)
    b = g.boundary_faces
    assert np.abs(tr[b] - p_face[b]).max() < 1e-11 * (1 + np.abs(p_face).max())


def test_rotation_invariance():
    g = GRIDS["delaunay-perturbed"]
    c, s = np.cos(0.7), np.sin(0.7)
    rot = np.array([[c, -s], [s, c]])
    gr = Grid.from_cells(g.nodes @ rot.T, g.cell_nodes)
    bc = ScalarBC(mixed_mask(g))
    d1 = mpfa(g, K_FULL, bc)
    d2 = mpfa(gr, rot @ K_FULL @ rot.T, bc)
    assert abs(d1.flux - d2.flux).max() < 1e-12 * abs(d1.flux).max()
    assert abs(d1.bound_flux - d2.bound_flux).max() < 1e-12 * abs(d1.bound_flux).max()


def test_topology_reuse_and_eta():
    g = GRIDS["alternating-perturbed"]
    bc = ScalarBC.all_dirichlet(g)
    top = SubcellTopology(g, eta=1 / 3)
    d1, d2 = mpfa(g, K_FULL, bc), mpfa(g, K_FULL, bc, topology=top)
    assert abs(d1.flux - d2.flux).max() == 0
    d0 = mpfa(g, K_FULL, bc, eta=0.0)  # still consistent for linear fields
    grad = np.array([1.0, 2.0])
    bc2, _, q_face = linear_bc(g, K_FULL, grad, 0.0, g.boundary_faces)
    assert np.abs(d0.face_flux(g.cell_centers @ grad, bc2.values) - q_face).max() < 1e-12
    with pytest.raises(DiscretizationError, match="another grid"):
        mpfa(GRIDS["right-perturbed"], 1.0, ScalarBC.all_dirichlet(GRIDS["right-perturbed"]), topology=top)


def test_shapes_and_formats():
    g = GRIDS["right-perturbed"]
    d = mpfa(g, np.full(g.num_cells, 2.0), ScalarBC.all_neumann(g))
    nc, nf = g.num_cells, g.num_faces
    assert d.flux.shape == (nf, nc) and d.bound_flux.shape == (nf, nf)
    assert d.vector_source.shape == (nf, 2 * nc)
    assert d.bound_pressure_cell.shape == (nf, nc) and d.bound_pressure_face.shape == (nf, nf)
    assert d.bound_pressure_vector_source.shape == (nf, 2 * nc)
    for m in (d.flux, d.bound_flux, d.vector_source, d.bound_pressure_cell, d.bound_pressure_face):
        assert m.format == "csr" and m.has_sorted_indices
    # pure Neumann: constants are in the kernel of the flux
    assert np.abs(d.flux @ np.ones(nc)).max() < 1e-12
    assert d.method == "mpfa"


# ------------------------------------------------------------------------------ bad input
def test_non_pd_permeability_rejected_naming_cells():
    g = GRIDS["right-perturbed"]
    K = np.tile(K_FULL, (g.num_cells, 1, 1))
    K[[3, 17]] = [[1.0, 2.0], [2.0, 1.0]]  # indefinite
    with pytest.raises(DiscretizationError, match=r"not positive definite in cells \[3, 17\]"):
        mpfa(g, K, ScalarBC.all_dirichlet(g))
    K = np.tile(K_FULL, (g.num_cells, 1, 1))
    K[5, 0, 1] = 0.0  # not symmetric
    with pytest.raises(DiscretizationError, match=r"not symmetric in cells \[5\]"):
        mpfa(g, K, ScalarBC.all_dirichlet(g))
    k = np.ones(g.num_cells)
    k[[0, 9]] = [-1.0, 0.0]
    with pytest.raises(DiscretizationError, match=r"not positive definite in cells \[0, 9\]"):
        mpfa(g, k, ScalarBC.all_dirichlet(g))
    k = np.ones((g.num_cells, 3))
    k[4, 2] = np.nan
    with pytest.raises(DiscretizationError, match=r"not finite in cells \[4\]"):
        mpfa(g, k, ScalarBC.all_dirichlet(g))
    with pytest.raises(DiscretizationError, match="shape"):
        mpfa(g, np.ones((g.num_cells, 4)), ScalarBC.all_dirichlet(g))
    assert issubclass(DiscretizationError, ValueError)


def test_missing_boundary_type_rejected():
    g = GRIDS["right-perturbed"]
    b = np.flatnonzero(g.boundary_faces)
    dmask = np.zeros(g.num_faces, dtype=bool)
    nmask = np.zeros(g.num_faces, dtype=bool)
    dmask[b[:10]] = True
    nmask[b[12:]] = True  # b[10], b[11] have no type
    with pytest.raises(BoundaryConditionError, match=rf"without a boundary condition type: \[{b[10]}, {b[11]}\]"):
        mpfa(g, 1.0, ScalarBC(dmask, neumann=nmask))
    nmask[b[10:12]] = True
    nmask[b[0]] = True
    with pytest.raises(BoundaryConditionError, match=rf"both Dirichlet and Neumann: \[{b[0]}\]"):
        mpfa(g, 1.0, ScalarBC(dmask, neumann=nmask))
    with pytest.raises(BoundaryConditionError, match="faces but the grid"):
        mpfa(g, 1.0, ScalarBC(np.zeros(g.num_faces + 1, dtype=bool)))
    with pytest.raises(BoundaryConditionError, match="boolean"):
        ScalarBC(np.zeros(g.num_faces))
    with pytest.raises(BoundaryConditionError, match="shape"):
        ScalarBC(np.zeros(g.num_faces, dtype=bool), values=np.zeros(3))
    with pytest.raises(BoundaryConditionError, match="without a boundary condition type"):
        ScalarBC.from_faces(g, dirichlet_faces=b[:5], neumann_faces=b[6:])
    # interior faces in the masks are ignored
    ok = ScalarBC(np.ones(g.num_faces, dtype=bool), neumann=np.zeros(g.num_faces, dtype=bool))
    d, n = ok.face_types(g)
    assert np.array_equal(d, g.boundary_faces) and not n.any()


# ------------------------------------------------------------------------------ split grid
def test_split_fracture_grid_walls_x_t_tips():
    """Integration with the split mixed-dimensional grid (X crossing, T, tips, a fracture
    ending on the boundary): walls are Neumann faces; linear pressure with the exact wall
    fluxes as interface data is reproduced, the wall trace is exact, and hydrostatic pressure
    with zero interface flux gives zero flux."""
    from refstate_dfm.geometry.cleanup import clean_network
    from refstate_dfm.geometry.mesher import mesh_network
    from refstate_dfm.grids.mdgrid import FRACTURE_WALL, build_mdgrid

    box = (0.0, 0.0, 1.0, 1.0)
    segs = np.array([[0.2, 0.2, 0.8, 0.8], [0.2, 0.8, 0.8, 0.2], [0.5, 0.1, 0.5, 0.35],
                     [0.0, 0.6, 0.3, 0.6]])
    net, _ = clean_network(segs, box)
    md = build_mdgrid(mesh_network(net, box, 0.05, 0.1), box)
    g = md.matrix
    wall = md.face_side == FRACTURE_WALL
    assert wall.sum() == md.interface.num_cells
    grad = np.array([0.3, -1.1])
    bc, p_face, q_face = linear_bc(g, K_FULL, grad, 1.0, g.boundary_faces & ~wall)
    d = mpfa(g, K_FULL, bc)
    p = solve_steady(g, d, bc.values)
    ep = np.abs(p - (1.0 + g.cell_centers @ grad)).max()
    et = np.abs(d.pressure_trace(p, bc.values)[wall] - p_face[wall]).max()
    print(f"\n[mpfa split grid {md.summary()['fracture_tips']} tips, "
          f"{md.summary()['intersections']} intersection] |p err| {ep:.2e} |wall trace err| {et:.2e}")
    assert ep < 1e-12 and et < 1e-12
    # hydrostatic: v_m = 0 on the walls, pressure on the outer boundary
    f = np.tile([0.0, -9810.0], (g.num_cells, 1))
    ph = lambda x: 1e5 - 9810.0 * x[:, 1]  # noqa: E731
    outer = g.boundary_faces & ~wall
    vals = np.where(outer, ph(g.face_centers), 0.0)
    dh = mpfa(g, K_FULL, ScalarBC(outer, vals))
    q = dh.face_flux(ph(g.cell_centers), vals, f)
    assert np.abs(q).max() < 1e-12 * 9810.0 * np.abs(K_FULL).max() * g.face_areas.max()
    tr = dh.pressure_trace(ph(g.cell_centers), vals, f)
    assert np.abs(tr[wall] - ph(g.face_centers[wall])).max() < 1e-12 * 1e5
