"""Mixed-dimensional flow: fracture TPFA, mass balances, interface law (VERIFICATION 2a-2c, §4).

Run with ``-s`` to see the measured numbers (they are quoted in ``docs/fracture_flow.md``).
"""
from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest
from scipy.spatial import cKDTree

from lattice import lattice_mesh
from manufactured import TRI_POINTS, TRI_WEIGHTS, integrate_faces
from refstate_dfm.ad import assert_jacobian, variable
from refstate_dfm.constitutive.fluid import Fluid, hydrostatic_pressure
from refstate_dfm.constitutive.fracture import aperture_hydr, aperture_mech
from refstate_dfm.discretization import fracture_flow as ff
from refstate_dfm.discretization.bc import ScalarBC
from refstate_dfm.discretization.errors import BoundaryConditionError
from refstate_dfm.equations import flow
from refstate_dfm.equations.flow_problem import FlowProblem
from refstate_dfm.geometry.cleanup import clean_network
from refstate_dfm.geometry.mesher import mesh_network
from refstate_dfm.grids.mdgrid import build_mdgrid
from refstate_dfm.solvers.newton import NewtonOptions

UNIT = (0.0, 0.0, 1.0, 1.0)
WATER = Fluid(density_ref=1000.0, compressibility=0.0, pressure_ref=0.0, viscosity=1e-3)
UNIT_FLUID = Fluid(density_ref=1.0, compressibility=0.0, pressure_ref=0.0, viscosity=1.0)


# =============================================================================== helpers
def rel_l2(err, ref, w) -> float:
    return float(np.sqrt(np.sum(w * err**2) / np.sum(w * ref**2)))


def equilateral_mdg(n: int, m: int, h: float):
    """A parallelogram of equilateral triangles (K-orthogonal) with a horizontal through-fracture.

    Rows j = 0..m, the fracture along row m/2 from the left to the right slanted side. The
    domain is not a box, so the grid is built with a boundary tolerance that accepts every
    boundary face (the side tags are not used by the flow operators). Returns the grid and the
    lattice index i of every split node's parent.
    """
    i, j = np.meshgrid(np.arange(n + 1), np.arange(m + 1), indexing="xy")
    i, j = i.ravel(), j.ravel()
    nodes = h * np.column_stack([i + 0.5 * j, np.sqrt(3) / 2 * j])
    ci, cj = np.meshgrid(np.arange(n), np.arange(m), indexing="xy")
    v = (cj * (n + 1) + ci).ravel()
    tris = np.vstack([np.column_stack([v, v + 1, v + n + 1]),
                      np.column_stack([v + 1, v + n + 2, v + n + 1])])
    row = (m // 2) * (n + 1)
    edges = np.column_stack([row + np.arange(n), row + np.arange(1, n + 1)])
    mesh = SimpleNamespace(points=nodes, triangles=tris, fracture_edges=edges,
                           fracture_polyline=np.zeros(n, dtype=int))
    box = (nodes[:, 0].min(), nodes[:, 1].min(), nodes[:, 0].max(), nodes[:, 1].max())
    mdg = build_mdgrid(mesh, box, boundary_tol=10.0 * (box[2] - box[0]))
    return mdg, i[mdg.node_parent]


def refine(mesh):
    """Uniform red refinement of a TriMesh-like mesh (h halved; fracture edges split in two)."""
    P = np.asarray(mesh.points, dtype=float)
    T = np.asarray(mesh.triangles, dtype=np.int64)
    nt = T.shape[0]
    E = np.sort(np.concatenate([T[:, [0, 1]], T[:, [1, 2]], T[:, [2, 0]]]), axis=1)
    uniq, inv = np.unique(E, axis=0, return_inverse=True)
    inv = inv.ravel()
    mid = P.shape[0] + np.arange(uniq.shape[0])
    P2 = np.concatenate([P, 0.5 * (P[uniq[:, 0]] + P[uniq[:, 1]])])
    m01, m12, m20 = mid[inv[:nt]], mid[inv[nt:2 * nt]], mid[inv[2 * nt:]]
    a, b, c = T.T
    T2 = np.concatenate([np.column_stack(t) for t in
                         ((a, m01, m20), (m01, b, m12), (m20, m12, c), (m01, m12, m20))])
    fe = np.asarray(mesh.fracture_edges, dtype=np.int64)
    fk = np.sort(fe, axis=1)
    nn = P2.shape[0]
    fm = mid[np.searchsorted(uniq[:, 0] * nn + uniq[:, 1], fk[:, 0] * nn + fk[:, 1])]
    fe2 = np.stack([np.column_stack([fe[:, 0], fm]), np.column_stack([fm, fe[:, 1]])], axis=1).reshape(-1, 2)
    return SimpleNamespace(points=P2, triangles=T2, fracture_edges=fe2,
                           fracture_polyline=np.repeat(np.asarray(mesh.fracture_polyline), 2))


# =============================================================================== geometry
def test_fracture_geometry_pairs_tips_and_half_distances() -> None:
    """Degree-2 nodes give one pair, a T three, an X six; tips and closed ends give none."""
    for name, segs, star_deg in (("X", [(2, 4, 6, 4), (4, 2, 4, 6)], 4),
                                 ("T", [(2, 4, 6, 4), (4, 4, 4, 7)], 3)):
        mdg = build_mdgrid(lattice_mesh(segs, 8), UNIT)
        fr = mdg.fracture
        geom = ff.fracture_flow_geometry(fr)
        deg = fr.node_degree
        expected = int(np.sum(deg[deg >= 2] * (deg[deg >= 2] - 1) // 2))
        assert geom.num_pairs == expected == geom.num_faces
        assert np.count_nonzero(deg == star_deg) == 1
        inter = geom.intersection_rows()
        assert inter.size == 1 and np.diff(geom.star_ptr)[inter[0]] == star_deg
        np.testing.assert_allclose(geom.half_distance, np.repeat(fr.cell_volumes, 2) / 2, rtol=1e-14)
        assert geom.tip_ends.size == np.count_nonzero(deg == 1)
        # divergence: each pair face leaves one cell and enters another
        np.testing.assert_array_equal(np.asarray(geom.divergence.sum(axis=0)).ravel(), 0.0)
        print(f"\n{name}: {fr.num_cells} fracture cells, {geom.num_pairs} faces, "
              f"{geom.tip_ends.size} tips")


def test_fracture_dirichlet_nodes_must_be_on_the_boundary() -> None:
    mdg = build_mdgrid(lattice_mesh([(0, 4, 6, 4)], 8), UNIT)
    fr = mdg.fracture
    inner = np.flatnonzero(~fr.on_boundary)[:2]
    with pytest.raises(BoundaryConditionError, match="not on the outer boundary"):
        ff.fracture_flow_geometry(fr, inner)
    geom = ff.fracture_flow_geometry(fr, fr.on_boundary)
    assert geom.num_dirichlet_faces == 1 and geom.closed_boundary_ends.size == 0
    geom = ff.fracture_flow_geometry(fr)
    assert geom.closed_boundary_ends.size == 1 and geom.num_dirichlet_faces == 0


def test_star_delta_equals_explicit_node_elimination() -> None:
    """Branch fluxes of the delta faces equal t_i (Phi_i - p_x) with p_x = sum t Phi / sum t.

    Also: harmonic averaging at degree-2 nodes, exact derivatives in the transmissivity, and the
    branch fluxes of every node sum to zero to round-off.
    """
    mdg = build_mdgrid(lattice_mesh([(1, 4, 7, 4), (4, 1, 4, 7), (6, 4, 6, 7)], 8), UNIT)
    fr = mdg.fracture
    geom = ff.fracture_flow_geometry(fr)
    rng = np.random.default_rng(1)
    T = rng.uniform(0.5, 2.0, fr.num_cells)
    p = rng.normal(size=fr.num_cells)
    g = np.array([0.3, -1.0])
    rho = rng.uniform(0.9, 1.1, fr.num_cells)
    q = ff.face_fluxes(geom, T, p, gravity=g, density=rho)
    t = ff.half_transmissibilities(geom, T)
    phi = ff.end_potentials(geom, p, g, rho)
    px = ff.node_potentials(geom, T, p, gravity=g, density=rho)
    branch = ff.branch_fluxes(geom, q)
    node_row = np.repeat(np.arange(geom.star_nodes.size), np.diff(geom.star_ptr))
    e = geom.star_ends
    expected = t[e] * (phi[e] - px[node_row])
    np.testing.assert_allclose(branch, expected, rtol=1e-12, atol=1e-14 * np.abs(expected).max())
    sums = np.bincount(node_row, weights=branch)
    assert np.abs(sums).max() <= 1e-15 * np.abs(branch).max() * 4
    # harmonic mean at internal faces
    deg2 = np.diff(geom.star_ptr)[node_row] == 2
    Tf = ff.face_transmissibilities(geom, T)
    two = np.flatnonzero(np.diff(geom.star_ptr)[np.searchsorted(geom.star_nodes, geom.face_node)] == 2)
    ti, tj = t[geom.face_ends[two, 0]], t[geom.face_ends[two, 1]]
    np.testing.assert_allclose(Tf[two], ti * tj / (ti + tj), rtol=1e-14)
    assert deg2.any()
    # derivatives through AD (star-delta is nonlinear in T)
    assert_jacobian(lambda v: ff.face_fluxes(geom, v["T"], v["p"], gravity=g, density=rho),
                    {"T": T, "p": p})
    x_nodes = geom.star_nodes[np.diff(geom.star_ptr) >= 3]
    print(f"\nstar-delta: {x_nodes.size} intersections (degrees "
          f"{fr.node_degree[x_nodes].tolist()}), max |branch - t(Phi - p_x)| = "
          f"{np.abs(branch - expected).max():.2e}, max |sum of branches| = {np.abs(sums).max():.2e}")


# =============================================================================== 2a
def _solve_linear_case(mdg, method, a, k_m, p_of_x, dirichlet, *, fluid=WATER):
    g = mdg.matrix
    bc = ScalarBC(dirichlet=dirichlet, values=np.where(dirichlet, p_of_x(g.face_centers), 0.0))
    ops = flow.build_flow_operators(mdg, k_m, bc, method, fracture_dirichlet="matching")
    fr = mdg.fracture
    fb = p_of_x(fr.nodes[ops.fracture.dirichlet_nodes])
    dp = np.ptp(fb) if fb.size else 1.0
    model = FlowProblem(ops, fluid, aperture=a, kappa_perp=k_m, fracture_bc_values=fb,
                        pressure_scale=dp, flux_scale=k_m * dp)
    res = model.solve(np.zeros(model.unknowns.total))
    assert res.converged
    return model, res


@pytest.mark.parametrize("case", ["lattice-mpfa", "gmsh-mpfa", "equilateral-mpfa", "equilateral-tpfa"])
def test_2a_conductive_fracture_along_the_flow(case: str) -> None:
    """VERIFICATION 2a: p linear, v_m = 0, Q = (k_m H + a^3/12) dp/(mu L); a -> 2a: Q_f x 8."""
    kind, method = case.split("-")
    p_in, p_out, k_m = 2.0e6, 1.0e6, 1e-12
    if kind == "equilateral":
        n, m, h = 12, 8, 0.1
        mdg, node_i = equilateral_mdg(n, m, h)
        L, H, x_left = n * h, m * h * np.sqrt(3) / 2, lambda y: y / np.sqrt(3)
        fi = node_i[mdg.matrix.face_nodes]
        bnd = mdg.matrix.boundary_faces
        left = bnd & np.all(fi == 0, axis=1)
        right = bnd & np.all(fi == n, axis=1)
    else:
        if kind == "lattice":
            mdg = build_mdgrid(lattice_mesh([(0, 4, 8, 4)], 8, "alternating"), UNIT)
        else:
            net, _ = clean_network(np.array([[0.0, 0.5, 1.0, 0.5]]), UNIT, 1e-6)
            mdg = build_mdgrid(mesh_network(net, UNIT, 0.08, 0.2), UNIT)
        L, H, x_left = 1.0, 1.0, lambda y: 0.0 * y
        left = np.isin(np.arange(mdg.matrix.num_faces), mdg.side_faces("left"))
        right = np.isin(np.arange(mdg.matrix.num_faces), mdg.side_faces("right"))

    def p_exact(x):  # horizontal gradient: no flow through the horizontal top and bottom
        return p_in - (p_in - p_out) * x[..., 0] / L

    rates = []
    for a in (1e-4, 2e-4):
        model, res = _solve_linear_case(mdg, method, a, k_m, p_exact, left | right)
        s = model.unknowns.split(res.x)
        g, fr = mdg.matrix, mdg.fracture
        scale = p_in - p_out
        err_p = np.abs(s["p"] - p_exact(g.cell_centers)).max() / scale
        err_pf = np.abs(s["p_f"] - p_exact(fr.cell_centers)).max() / scale
        fl = model.fluxes(res.x)
        v_rel = np.abs(s["v_m"]).max() / (k_m * scale / L * mdg.interface.cell_volumes.max())
        geom = model.ops.fracture
        qf_end = fl["fracture"][geom.is_dirichlet_face]  # out of the domain at both ends
        out_end = geom.face_cells[geom.is_dirichlet_face, 0]
        xr = fr.cell_centers[out_end, 0] - x_left(fr.cell_centers[out_end, 1])
        Qf = qf_end[xr > L / 2].sum() / WATER.viscosity
        Qm = fl["matrix"][right].sum() / WATER.viscosity
        Q_exact = (k_m * H + a**3 / 12) * scale / (WATER.viscosity * L)
        Qf_exact = a**3 / 12 * scale / (WATER.viscosity * L)
        rates.append(Qf)
        print(f"\n2a {case} a={a:.0e}: cells {g.num_cells}, fracture {fr.num_cells}, Newton {res.iterations}; "
              f"max|p-p_ex|/dp = {err_p:.1e}, max|p_f-p_ex|/dp = {err_pf:.1e}, max|v_m|/(k dp/L |m|) = {v_rel:.1e}; "
              f"Q = {Qm + Qf:.6e} (exact {Q_exact:.6e}, rel err {abs(Qm + Qf - Q_exact) / Q_exact:.1e}), "
              f"Q_f rel err {abs(Qf - Qf_exact) / Qf_exact:.1e}")
        assert err_p < 1e-12 and err_pf < 1e-12 and v_rel < 1e-10
        assert abs(Qm + Qf - Q_exact) <= 1e-11 * Q_exact
        assert abs(Qf - Qf_exact) <= 1e-11 * Qf_exact
        # the inflow end carries the same rate (no exchange with the matrix)
        assert abs(-qf_end[xr < L / 2].sum() / WATER.viscosity - Qf) <= 1e-11 * Qf
    print(f"   fracture rate ratio for doubled aperture: {rates[1] / rates[0]:.12f}")
    assert rates[1] / rates[0] == pytest.approx(8.0, rel=1e-11)


# =============================================================================== 2b
class Varela:
    """Manufactured solution of VERIFICATION 2b (Varela et al. 2022, App. D.1 type).

    Unit square, fracture x = 0.5, y in [0.25, 0.75], a = 1, k = 1, kappa_perp = 0.5. Matrix
    p = d^2.5 below/above the band (d = distance to the nearer tip), |s|^2.5 + beta(y)|s| in the
    band (s = x - 0.5), beta = (y - 0.25)^2 (y - 0.75)^2; interface flux beta per unit length on
    each side, p_f = -beta, fracture source beta'' - 2 beta. The matrix solution is C^1 across
    y = 0.25, 0.75 (its Laplacian jumps there), so cell sources are integrated exactly piecewise.
    """

    Y0, Y1, XF = 0.25, 0.75, 0.5

    @classmethod
    def beta(cls, y):
        return (y - cls.Y0) ** 2 * (y - cls.Y1) ** 2

    @classmethod
    def dbeta(cls, y):
        return 2 * (y - cls.Y0) * (y - cls.Y1) * (2 * y - cls.Y0 - cls.Y1)

    @classmethod
    def d2beta(cls, y):
        return 2 * ((y - cls.Y1) * (2 * y - 1) + (y - cls.Y0) * (2 * y - 1) + 2 * (y - cls.Y0) * (y - cls.Y1))

    @classmethod
    def int_beta(cls, y):  # antiderivative: u^2 (u - w)^2 = u^4 - 2 w u^3 + w^2 u^2
        u, w = y - cls.Y0, cls.Y1 - cls.Y0
        return u**5 / 5 - w * u**4 / 2 + w**2 * u**3 / 3

    @classmethod
    def _parts(cls, x, y):
        s = x - cls.XF
        yt = np.where(y < cls.Y0, cls.Y0, cls.Y1)
        return s, y - yt, np.sqrt(s**2 + (y - yt) ** 2), (y >= cls.Y0) & (y <= cls.Y1)

    @classmethod
    def pressure(cls, x, y):
        s, _, d, band = cls._parts(x, y)
        return np.where(band, np.abs(s) ** 2.5 + cls.beta(y) * np.abs(s), d**2.5)

    @classmethod
    def gradient(cls, x, y):
        s, dy, d, band = cls._parts(x, y)
        gx = np.where(band, np.sign(s) * (2.5 * np.abs(s) ** 1.5 + cls.beta(y)), 2.5 * np.sqrt(d) * s)
        gy = np.where(band, cls.dbeta(y) * np.abs(s), 2.5 * np.sqrt(d) * dy)
        return gx, gy

    @classmethod
    def source(cls, x, y):  # -Laplacian
        s, _, d, band = cls._parts(x, y)
        return np.where(band, -(3.75 * np.sqrt(np.abs(s)) + cls.d2beta(y) * np.abs(s)), -6.25 * np.sqrt(d))

    @classmethod
    def cell_sources(cls, grid, levels: int = 2) -> np.ndarray:
        """Cell integrals of the source: cells crossing y = 0.25/0.75 are cut exactly; every piece
        is subdivided 4^levels times and integrated with the degree-5 rule."""
        tri = grid.nodes[grid.cell_nodes]
        ymin, ymax = tri[:, :, 1].min(axis=1), tri[:, :, 1].max(axis=1)
        cut = ((ymin < cls.Y0) & (ymax > cls.Y0)) | ((ymin < cls.Y1) & (ymax > cls.Y1))
        out = np.zeros(grid.num_cells)
        out[~cut] = _integrate(_subdivide(tri[~cut], levels), cls.source).reshape(4**levels, -1).sum(axis=0)
        cells = np.flatnonzero(cut)  # one layer of cells along two lines
        if cells.size:
            pieces = [_cut(_cut(tri[c:c + 1], cls.Y0), cls.Y1) for c in cells]
            owner = np.repeat(cells, [p.shape[0] for p in pieces])
            vals = _integrate(_subdivide(np.concatenate(pieces), levels), cls.source)
            np.add.at(out, owner, vals.reshape(4**levels, -1).sum(axis=0))
        return out


def _cut(tri: np.ndarray, c: float) -> np.ndarray:
    """Triangles (n, 3, 2) split along the line y = c into triangles on either side."""
    out = []
    for t in tri:
        above = t[:, 1] > c
        if above.all() or not above.any():
            out.append(t)
            continue
        k = int(np.flatnonzero(above if above.sum() == 1 else ~above)[0])
        v, a, b = t[k], t[(k + 1) % 3], t[(k + 2) % 3]
        pa = v + (c - v[1]) / (a[1] - v[1]) * (a - v)
        pb = v + (c - v[1]) / (b[1] - v[1]) * (b - v)
        out += [np.array([v, pa, pb]), np.array([pa, a, b]), np.array([pa, b, pb])]
    return np.array(out)


def _subdivide(tri: np.ndarray, levels: int) -> np.ndarray:
    for _ in range(levels):
        a, b, c = tri[:, 0], tri[:, 1], tri[:, 2]
        ab, bc, ca = (a + b) / 2, (b + c) / 2, (c + a) / 2
        tri = np.concatenate([np.stack(t, axis=1) for t in ((a, ab, ca), (ab, b, bc), (ca, bc, c), (ab, bc, ca))])
    return tri


def _integrate(tri: np.ndarray, fun) -> np.ndarray:
    pts = np.einsum("qk,ckd->cqd", TRI_POINTS, tri)
    e1, e2 = tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]
    area = 0.5 * np.abs(e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0])
    return area * (fun(pts[..., 0], pts[..., 1]) @ TRI_WEIGHTS)


def _varela_errors(mdg, method: str = "mpfa") -> tuple[float, ...]:
    V = Varela
    g, fr, itf = mdg.matrix, mdg.fracture, mdg.interface
    wall = np.isin(np.arange(g.num_faces), itf.matrix_face)
    outer = g.boundary_faces & ~wall
    fc = g.face_centers
    bc = ScalarBC(dirichlet=outer, values=np.where(outer, V.pressure(fc[:, 0], fc[:, 1]), 0.0))
    ops = flow.build_flow_operators(mdg, 1.0, bc, method)
    ya, yb = fr.nodes[fr.cell_nodes[:, 0], 1], fr.nodes[fr.cell_nodes[:, 1], 1]
    fsrc = (V.dbeta(yb) - V.dbeta(ya) - 2 * (V.int_beta(yb) - V.int_beta(ya))) * np.sign(yb - ya)
    model = FlowProblem(ops, UNIT_FLUID, aperture=1.0, kappa_perp=0.5, transmissivity=np.ones(fr.num_cells),
                        source=V.cell_sources(g), fracture_source=fsrc, pressure_scale=1e-2, flux_scale=1e-2)
    res = model.solve(np.zeros(model.unknowns.total))
    assert res.converged and res.iterations == 1
    s, fl = model.unknowns.split(res.x), model.fluxes(res.x)
    cc = g.cell_centers
    p_ex = V.pressure(cc[:, 0], cc[:, 1])
    e_p = rel_l2(s["p"] - p_ex, p_ex, g.cell_volumes)
    q_ex = integrate_faces(g, lambda x, y, n: -(V.gradient(x, y)[0] * n[..., 0] + V.gradient(x, y)[1] * n[..., 1]))
    A = g.face_areas
    e_q = rel_l2((fl["matrix"] - q_ex)[~wall] / A[~wall], q_ex[~wall] / A[~wall], A[~wall])
    pf_ex = -V.beta(fr.cell_centers[:, 1])
    e_pf = rel_l2(s["p_f"] - pf_ex, pf_ex, fr.cell_volumes)
    geom = ops.fracture
    ci, cj = geom.face_cells[:, 0], geom.face_cells[:, 1]
    direction = np.sign(fr.cell_centers[cj, 1] - fr.cell_centers[ci, 1])
    qf_ex = V.dbeta(fr.nodes[geom.face_node, 1]) * direction  # -d p_f/dy along ci -> cj
    e_qf = rel_l2(fl["fracture"] - qf_ex, qf_ex, 0.5 * (fr.cell_volumes[ci] + fr.cell_volumes[cj]))
    ya = g.nodes[g.face_nodes[itf.matrix_face, 0], 1]
    yb = g.nodes[g.face_nodes[itf.matrix_face, 1], 1]
    v_ex = np.abs(V.int_beta(yb) - V.int_beta(ya))
    m = itf.cell_volumes
    e_v = rel_l2((s["v_m"] - v_ex) / m, v_ex / m, m)
    return e_p, e_q, e_pf, e_qf, e_v


def test_2b_manufactured_mixed_dimensional_rates() -> None:
    """VERIFICATION 2b: rates of matrix p/flux, fracture p/flux, interface flux on 4 levels.

    Coarse gmsh mesh (``mesh_network`` with the fracture segment, h = 1/8) and three uniform
    refinements, so h is exactly halved per level. Measured (MPFA, levels 1/8 ... 1/64, and a
    fifth level 1/128 in exploratory runs): matrix p 2.02 2.00 2.01 (2.01), matrix flux 1.79 1.46
    1.37 (1.41), fracture p 1.89 1.99 2.15 (2.19), fracture flux 2.26 2.03 2.00 (1.95),
    interface 2.08 1.99 2.01 (1.96); expected 1.9 / 1.7 / 1.9 / 1.3 / 2. The matrix flux settles
    at ~1.4: the solution is only C^1 across y = 0.25/0.75 (its Laplacian jumps along lines
    through the whole domain), and the Dirichlet boundary and wall layers are O(h) (docs).
    """
    net, _ = clean_network(np.array([[0.5, 0.25, 0.5, 0.75]]), UNIT, 1e-6)
    mesh = mesh_network(net, UNIT, 1 / 8, 1 / 8)
    errors = []
    for level in range(4):
        mdg = build_mdgrid(mesh, UNIT)
        errors.append(_varela_errors(mdg))
        print(f"\n2b level {level} h=1/{8 * 2**level}: cells {mdg.matrix.num_cells}, fracture cells "
              f"{mdg.fracture.num_cells}; errors p {errors[-1][0]:.3e} q {errors[-1][1]:.3e} "
              f"p_f {errors[-1][2]:.3e} q_f {errors[-1][3]:.3e} v_m {errors[-1][4]:.3e}", end="")
        mesh = refine(mesh)
    e = np.array(errors)
    rates = np.log2(e[:-1] / e[1:])
    print("\n2b rates (rows: levels; columns: matrix p, matrix flux, fracture p, fracture flux, interface)")
    print(np.array2string(rates, precision=2))
    assert np.all(rates > 1.0)
    lower = np.array([1.8, 1.25, 1.7, 1.7, 1.8])  # conservative bounds below the measured rates
    assert np.all(rates[-1] >= lower), rates[-1]
    assert np.all(rates.mean(axis=0) >= lower)


def test_2b_remeshed_gmsh_sequence_converges() -> None:
    """The same case on independently generated gmsh meshes (h = 1/8 ... 1/64).

    Measured mean rates over the three halvings: p 1.96, flux 1.63, p_f 1.70, q_f 2.06, v_m 1.99.
    Pairwise rates scatter on independent meshes (the fracture pressure error changes sign near
    h = 1/16, where its norm is small against ||beta||: pairwise 2.5, 0.85, 1.75), so only the
    overall rate is asserted here; the refined sequence above asserts every pairwise rate.
    """
    net, _ = clean_network(np.array([[0.5, 0.25, 0.5, 0.75]]), UNIT, 1e-6)
    hs = [1 / 8, 1 / 64]
    e = np.array([_varela_errors(build_mdgrid(mesh_network(net, UNIT, h, h), UNIT)) for h in hs])
    overall = np.log2(e[0] / e[1]) / 3
    print(f"\n2b remeshed gmsh, mean rate over 1/8 -> 1/64: {np.array2string(overall, precision=2)}")
    assert np.all(overall > 1.4)


# =============================================================================== 2c
def _plus(n: int, sides_high, sides_low, mdg=None):
    """The '+' of two through-going fractures on an n x n alternating lattice (mirror symmetric)."""
    if mdg is None:
        h = n // 2
        mdg = build_mdgrid(lattice_mesh([(0, h, n, h), (h, 0, h, n)], n, "alternating"), UNIT)
    g = mdg.matrix
    d = np.zeros(g.num_faces, dtype=bool)
    vals = np.zeros(g.num_faces)
    for s in sides_high:
        d[mdg.side_faces(s)] = True
        vals[mdg.side_faces(s)] = 1.0
    for s in sides_low:
        d[mdg.side_faces(s)] = True
    ops = flow.build_flow_operators(mdg, 1.0, ScalarBC(dirichlet=d, values=vals), "mpfa",
                                    fracture_dirichlet="matching")
    fr = mdg.fracture
    xn = fr.nodes[ops.fracture.dirichlet_nodes]
    high = np.zeros(xn.shape[0], dtype=bool)
    for s in sides_high:
        high |= {"left": xn[:, 0] < 1e-12, "right": xn[:, 0] > 1 - 1e-12,
                 "bottom": xn[:, 1] < 1e-12, "top": xn[:, 1] > 1 - 1e-12}[s]
    # a = 1e-4, k_f = 1e4 (T = 1), kappa_perp = 1e4: fractures 1e4 x more conductive than the matrix
    model = FlowProblem(ops, UNIT_FLUID, aperture=1e-4, kappa_perp=1e4, transmissivity=np.ones(fr.num_cells),
                        fracture_bc_values=high.astype(float), pressure_scale=1.0, flux_scale=1.0)
    res = model.solve(np.zeros(model.unknowns.total))
    assert res.converged
    return mdg, model, res


def _mirror_map(points: np.ndarray, transform) -> np.ndarray:
    dist, idx = cKDTree(points).query(transform(points))
    assert dist.max() < 1e-12
    return idx


@pytest.mark.parametrize("config", ["left-right", "corner"])
def test_2c_plus_intersection_symmetry_and_conservation(config: str) -> None:
    """VERIFICATION 2c: '+' of conductive fractures; symmetric solution, mass conserved at the
    intersection to round-off (branch fluxes sum to zero), converging under refinement.

    left-right: p = 1 on the left, 0 on the right, top/bottom closed; symmetric in y -> 1 - y,
    antisymmetric (p -> 1 - p) in x -> 1 - x, so the vertical fracture carries no flow.
    corner: p = 1 on left and bottom, 0 on right and top; symmetric under x <-> y, all four
    branches carry flow.
    """
    high, low = (("left",), ("right",)) if config == "left-right" else (("left", "bottom"), ("right", "top"))
    if config == "left-right":
        sym = [(lambda x: np.column_stack([x[:, 0], 1 - x[:, 1]]), lambda p: p),
               (lambda x: np.column_stack([1 - x[:, 0], x[:, 1]]), lambda p: 1 - p)]
    else:
        sym = [(lambda x: x[:, ::-1].copy(), lambda p: p),
               (lambda x: np.column_stack([1 - x[:, 1], 1 - x[:, 0]]), lambda p: 1 - p)]
    history = []
    for n in (8, 16, 32, 64, 128):
        mdg, model, res = _plus(n, high, low)
        s = model.unknowns.split(res.x)
        g, fr = mdg.matrix, mdg.fracture
        asym = 0.0
        for transform, value in sym:
            asym = max(asym, np.abs(s["p"][_mirror_map(g.cell_centers, transform)] - value(s["p"])).max(),
                       np.abs(s["p_f"][_mirror_map(fr.cell_centers, transform)] - value(s["p_f"])).max())
        fl = model.fluxes(res.x)
        geom = model.ops.fracture
        rows = geom.intersection_rows()
        assert rows.size == 1
        sl = slice(geom.star_ptr[rows[0]], geom.star_ptr[rows[0] + 1])
        branches = ff.branch_fluxes(geom, fl["fracture"])[sl]
        mass = ff.branch_fluxes(geom, fl["fracture_mass"])[sl]
        imbalance = max(abs(branches.sum()), abs(mass.sum())) / np.abs(branches).max()
        px = ff.node_potentials(geom, model.transmissivity, s["p_f"])[rows[0]]
        ends = geom.star_ends[sl]
        toward = fr.nodes[geom.node_of_end[ends]] - fr.cell_centers[ends // 2]
        order = np.lexsort((toward[:, 1], toward[:, 0]))  # right, top, bottom, left branches
        Q = fl["matrix"][model.ops.dirichlet].sum() + fl["fracture"][geom.is_dirichlet_face].sum()
        out = fl["matrix"][np.isin(np.arange(g.num_faces), np.concatenate([mdg.side_faces(s_) for s_ in low]))].sum()
        out += fl["fracture"][geom.is_dirichlet_face][~(model.fracture_bc_values > 0.5)].sum()
        history.append((out, np.abs(branches).max(), px))
        print(f"\n2c {config} n={n}: cells {g.num_cells}, fracture {fr.num_cells}, Newton {res.iterations}; "
              f"max asymmetry {asym:.1e}, intersection imbalance (volumetric and mass, relative) {imbalance:.1e}, "
              f"p_x = {px:.15f}, branch fluxes into node {np.array2string(branches[order], precision=6)}, "
              f"outflow {out:.10f} (net boundary flux {Q:.1e})", end="")
        assert asym < 1e-12
        assert imbalance < 1e-13
        assert abs(px - 0.5) < 1e-12
        assert abs(Q) < 1e-11 * abs(out)
    outflow = np.array([h[0] for h in history])
    branch = np.array([h[1] for h in history])
    if config == "left-right":
        # p = 1 - x on each side of the vertical fracture, offset by the tiny normal-resistance
        # jump v_m a / (2 kappa_perp): every level reproduces it, so the rate is level-independent
        spread = np.ptp(outflow) / outflow.mean()
        print(f"\n2c left-right outflow {outflow[-1]:.12f} on every level (relative spread {spread:.1e})")
        assert spread < 1e-9
    else:
        # the total outflow diverges logarithmically (p jumps from 1 to 0 at two corners); the
        # intersection branch flux converges
        diff = np.abs(np.diff(branch))
        print(f"\n2c corner: outflow grows by {np.array2string(np.diff(outflow), precision=4)} per halving "
              f"((4/pi) ln 2 = {4 / np.pi * np.log(2):.4f}: corner singularities); branch flux "
              f"{np.array2string(branch, precision=7)}, differences {np.array2string(diff, precision=2)}, "
              f"rates {np.array2string(np.log2(diff[:-1] / diff[1:]), precision=2)}")
        assert np.all(np.log2(diff[:-1] / diff[1:]) > 1.5)


# =============================================================================== hydrostatic
HBOX = (0.0, -3100.0, 100.0, -3000.0)
GRAVITY = np.array([0.0, -9.81])
HYDRO_SEGMENTS = np.array([[20.0, -3050.0, 80.0, -3050.0],  # X with the next one
                           [50.0, -3080.0, 50.0, -3020.0],
                           [65.0, -3050.0, 65.0, -3015.0],  # T on the first
                           [85.0, -3090.0, 100.0, -3075.0]])  # ends on the right boundary


@pytest.fixture(scope="module")
def hydro_mdg():
    net, _ = clean_network(HYDRO_SEGMENTS, HBOX, 1e-3)
    mdg = build_mdgrid(mesh_network(net, HBOX, 4.0, 12.0), HBOX)
    deg = mdg.fracture.node_degree
    assert np.count_nonzero(deg == 3) == 1 and np.count_nonzero(deg == 4) == 1
    assert mdg.fracture.boundary_ends.shape[0] == 1
    return mdg


def random_spd(n: int, seed: int, k: float) -> np.ndarray:
    rng = np.random.default_rng(seed)
    ang = rng.uniform(0, np.pi, n)
    lam = k * rng.uniform(0.2, 1.0, (n, 2))
    R = np.stack([np.column_stack([np.cos(ang), -np.sin(ang)]), np.column_stack([np.sin(ang), np.cos(ang)])], axis=1)
    return np.einsum("nij,nj,nkj->nik", R, lam, R)


def hydrostatic_setup(mdg, method, fluid, gravity_form="potential"):
    g, fr = mdg.matrix, mdg.fracture
    def P(x):
        return hydrostatic_pressure(x, fluid, GRAVITY, (0.0, HBOX[3]), 1.0e5)

    wall = np.isin(np.arange(g.num_faces), mdg.interface.matrix_face)
    outer = g.boundary_faces & ~wall
    K = random_spd(g.num_cells, 5, 1e-15) if method == "mpfa" else 1e-15
    ops = flow.build_flow_operators(mdg, K, ScalarBC(dirichlet=outer, values=np.where(outer, P(g.face_centers), 0.0)),
                                    method, gravity=GRAVITY, gravity_form=gravity_form, fracture_dirichlet="matching")
    assert ops.fracture.dirichlet_nodes.size == 1
    aperture = np.random.default_rng(2).uniform(1e-4, 3e-4, fr.num_cells)
    model = FlowProblem(ops, fluid, porosity=np.random.default_rng(3).uniform(0.01, 0.2, g.num_cells),
                        aperture=aperture, kappa_perp=1e-15, dt=3.15576e7,
                        fracture_bc_values=P(fr.nodes[ops.fracture.dirichlet_nodes]),
                        pressure_scale=fluid.density_ref * 9.81 * 100.0, flux_scale=1e-15 * 1e4)
    x = model.unknowns.join({"p": P(g.cell_centers), "p_f": P(fr.cell_centers),
                             "v_m": np.zeros(mdg.interface.num_cells)})
    return model, x


def hydrostatic_measures(model, x):
    """Max fluxes relative to the natural scale rho g K |face| (or rho g T, |m| kappa (2/a) rho g h)."""
    mdg, fl = model.ops.mdg, model.fluxes(x)
    rg = model.fluid.density_ref * 9.81
    K = 1e-15
    q = np.abs(fl["matrix"]).max() / (rg * K * mdg.matrix.face_areas.max())
    T = flow.fracture_transmissivity(model.aperture).max()
    qf = np.abs(fl["fracture"]).max() / (rg * T) if fl["fracture"].size else 0.0
    terms = model.residual_terms(model.unknowns.split(x), model.unknowns.split(x))
    m = mdg.interface
    coef = (2 * m.cell_volumes * 1e-15 / model.aperture[m.fracture_cell]).max()
    v = np.abs(terms["interface_flux"]).max() / (coef * rg * m.cell_volumes.max())
    return q, qf, v


@pytest.mark.parametrize("method", ["mpfa", "tpfa"])
@pytest.mark.parametrize("c", [4e-10, 1e-7])
def test_hydrostatic_equilibrium_has_zero_flux(hydro_mdg, method: str, c: float) -> None:
    """VERIFICATION §4 with fractures (T, X, one ending on a Dirichlet boundary), heterogeneous
    anisotropic K (MPFA), random apertures and porosities, compressible fluid: the exact
    hydrostatic state psi(p) - g.x = const has zero matrix, fracture and interface flux to
    round-off, and Newton (one pseudo time step of a year) accepts it with at most one iteration.
    """
    fluid = Fluid(density_ref=1000.0, compressibility=c, pressure_ref=1e5, viscosity=1e-3)
    model, x = hydrostatic_setup(hydro_mdg, method, fluid)
    q, qf, v = hydrostatic_measures(model, x)
    res = model.solve(x)
    drift = np.abs(res.x - x).max() / model.pressure_scale
    rho = fluid.density(model.unknowns.split(x)["p"])
    print(f"\nhydrostatic {method} c={c:.0e} (rho varies by {rho.max() / rho.min() - 1:.1e} "
          f"over the box): max|q|/(rho g K |f|) = {q:.1e}, max|q_f|/(rho g T) = {qf:.1e}, "
          f"max|interface residual|/(|m| kappa 2/a rho g h) = {v:.1e}; Newton iterations {res.iterations} "
          f"(initial scaled residual {res.initial_residual_norm:.1e}), max change {drift:.1e} (x rho g 100 m)")
    assert q < 1e-11 and qf < 1e-11 and v < 1e-11
    assert res.converged and res.iterations <= 1 and drift < 1e-12


def test_cell_density_gravity_form_is_exact_only_for_constant_density(hydro_mdg) -> None:
    """The literal f = rho(p_K) g per cell: exact for an incompressible fluid, but a compressible
    hydrostatic state carries spurious fluxes (why the potential form is the default)."""
    out = {}
    for c in (0.0, 4e-10, 1e-7):
        fluid = Fluid(density_ref=1000.0, compressibility=c, pressure_ref=1e5, viscosity=1e-3)
        model, x = hydrostatic_setup(hydro_mdg, "mpfa", fluid, gravity_form="cell")
        out[c] = hydrostatic_measures(model, x)
        print(f"\ncell-density gravity, c={c:.0e}: max|q|/(rho g K |f|) = {out[c][0]:.1e}, "
              f"max|q_f|/(rho g T) = {out[c][1]:.1e}, interface {out[c][2]:.1e}", end="")
    assert max(out[0.0]) < 1e-11
    assert out[1e-7][0] > 1e-6 and out[4e-10][0] > 1e-9


# =============================================================================== Jacobians
FD_SEGMENTS = [(1, 3, 5, 3), (3, 1, 3, 5), (4, 3, 4, 5), (0, 1, 2, 1)]  # X, T, one on the boundary


def fd_setup(method: str, gravity_form: str):
    mdg = build_mdgrid(lattice_mesh(FD_SEGMENTS, 6, "alternating"), UNIT)
    g, fr, itf = mdg.matrix, mdg.fracture, mdg.interface
    deg = fr.node_degree
    assert np.count_nonzero(deg == 3) == 1 and np.count_nonzero(deg == 4) == 1
    rng = np.random.default_rng(11)
    d = np.zeros(g.num_faces, dtype=bool)
    d[mdg.side_faces("left")] = True
    d[mdg.side_faces("top")] = True
    vals = np.where(d, rng.uniform(0.0, 2.0, g.num_faces), rng.uniform(-0.1, 0.1, g.num_faces))  # Neumann data too
    K = random_spd(g.num_cells, 4, 1.0) if method == "mpfa" else 1.0
    ops = flow.build_flow_operators(mdg, K, ScalarBC(dirichlet=d, values=vals), method,
                                    gravity=(0.3, -1.0), gravity_form=gravity_form, fracture_dirichlet="matching",
                                    fracture_bc_values=rng.uniform(0.0, 2.0, 1))
    fluid = Fluid(density_ref=1.0, compressibility=0.2, pressure_ref=0.3, viscosity=0.5)
    values = {"p": rng.uniform(0.0, 2.0, g.num_cells), "p_f": rng.uniform(0.0, 2.0, fr.num_cells),
              "v_m": rng.uniform(-0.3, 0.3, itf.num_cells), "jump": rng.uniform(0.0, 0.05, fr.num_cells)}
    return ops, fluid, values


def _aperture(v):
    """a_hydr(jump) through the paper's laws: a_res + a_mech,0 + [u - u0]_n."""
    return aperture_hydr(aperture_mech(v["jump"], 0.01, 0.05), 0.02)


@pytest.mark.parametrize("method", ["mpfa", "tpfa"])
@pytest.mark.parametrize("gravity_form", ["potential", "cell"])
def test_fd_jacobians_of_flow_residuals(method: str, gravity_form: str) -> None:
    """AD vs central differences for matrix_mass, fracture_mass and interface_flux: compressible
    fluid, gravity, porosity an AdArray of p, aperture an AdArray of a jump variable (so a^3 in
    the transmissivity and 2/a in the interface law are differentiated), random states with flow
    in both directions across interior faces, walls, intersections and the Dirichlet end."""
    ops, fluid, values = fd_setup(method, gravity_form)
    p_prev = values["p"] + 0.05
    pf_prev = values["p_f"] - 0.05
    a_prev = _aperture(values) * 0.9
    dt = 0.7

    def porosity(p):
        return 0.2 + (p - 0.3) * 0.05

    def matrix(v):
        return flow.matrix_mass(ops, fluid, v["p"], p_prev, v["v_m"], v["p_f"], porosity(v["p"]),
                                porosity(p_prev), dt, source=np.linspace(-1, 1, ops.num_cells))

    def fracture(v):
        return flow.fracture_mass(ops, fluid, v["p_f"], pf_prev, _aperture(v), a_prev, v["v_m"], v["p"], dt,
                                  source=np.linspace(1, -1, ops.num_fracture_cells))

    def interface(v):
        return flow.interface_flux(ops, fluid, v["v_m"], v["p"], v["p_f"], _aperture(v), 0.8)

    q = flow.matrix_darcy_flux(ops, fluid, values["p"], values["v_m"])
    inner = ops.mdg.matrix.face_cells[:, 1] >= 0
    qf = flow.fracture_darcy_flux(ops, fluid, values["p_f"], flow.fracture_transmissivity(_aperture(values)))
    assert (q[inner] > 0).any() and (q[inner] < 0).any() and (qf > 0).any() and (qf < 0).any()
    assert (values["v_m"] > 0).any() and (values["v_m"] < 0).any()
    ad = {k: variable(k, v) for k, v in values.items()}
    nf = ops.num_fracture_cells
    assert abs(fracture(ad).block("jump", nf)).sum() > 0 and abs(interface(ad).block("jump", nf)).sum() > 0
    for name, fun in (("matrix_mass", matrix), ("fracture_mass", fracture), ("interface_flux", interface)):
        err = assert_jacobian(fun, values, rtol=1e-6, atol=1e-8)
        print(f"\nFD {method}/{gravity_form} {name}: {np.size(fun(values))} rows x "
              f"{sum(v.size for v in values.values())} columns, max |AD - FD| = {err:.1e}", end="")


# =============================================================================== conservation
def conservation_model(method: str):
    """Transient compressible flow with gravity, sources in matrix and fractures (gmsh, X + T)."""
    net, _ = clean_network(HYDRO_SEGMENTS, HBOX, 1e-3)
    mdg = build_mdgrid(mesh_network(net, HBOX, 5.0, 15.0), HBOX)
    g, fr = mdg.matrix, mdg.fracture
    fluid = Fluid(density_ref=1000.0, compressibility=1e-8, pressure_ref=1e5, viscosity=1e-3)
    def P(x):
        return hydrostatic_pressure(x, fluid, GRAVITY, (0.0, HBOX[3]), 1.0e5)

    d = np.zeros(g.num_faces, dtype=bool)
    d[mdg.side_faces("top")] = True
    d[mdg.side_faces("right")] = True
    ops = flow.build_flow_operators(mdg, 1e-14, ScalarBC(dirichlet=d, values=np.where(d, P(g.face_centers), 0.0)),
                                    method, gravity=GRAVITY, fracture_dirichlet="matching")
    rng = np.random.default_rng(8)
    src = np.zeros(g.num_cells)
    src[rng.choice(g.num_cells, 5, replace=False)] = rng.uniform(-1e-3, 1e-3, 5)
    fsrc = np.zeros(fr.num_cells)
    fsrc[[0, fr.num_cells // 2]] = [2e-3, -5e-4]  # injection and production in fracture cells (kg/s)
    model = FlowProblem(ops, fluid, porosity=0.05, aperture=rng.uniform(1e-4, 5e-4, fr.num_cells),
                        kappa_perp=1e-14, dt=86400.0, source=src, fracture_source=fsrc,
                        fracture_bc_values=P(fr.nodes[ops.fracture.dirichlet_nodes]),
                        pressure_scale=1e6, flux_scale=1e-14 * 1e4)
    x0 = model.unknowns.join({"p": P(g.cell_centers), "p_f": P(fr.cell_centers),
                              "v_m": np.zeros(mdg.interface.num_cells)})
    return model, x0


def mass_budget(model, x, x_prev):
    """Accumulation, net outflow through the outer boundary and sources, each in kg/s."""
    ops, fl = model.ops, model.fluid
    s, sp = model.unknowns.split(x), model.unknowns.split(x_prev)
    g, fr = ops.mdg.matrix, ops.mdg.fracture
    acc_m = (fl.density(s["p"]) - fl.density(sp["p"])) * model.porosity * g.cell_volumes / model.dt
    acc_f = (fl.density(s["p_f"]) - fl.density(sp["p_f"])) * model.aperture * fr.cell_volumes / model.dt
    F = model.fluxes(x)
    outer = g.boundary_faces & ~ops.wall
    out = F["matrix_mass"][outer].sum() + F["fracture_mass"][ops.fracture.is_dirichlet_face].sum()
    return acc_m, acc_f, out, model.source.sum() + model.fracture_source.sum()


@pytest.mark.parametrize("method", ["mpfa", "tpfa"])
def test_mass_conservation(method: str) -> None:
    """Local and global mass conservation.

    * Any state: the sum of all residuals equals accumulation + boundary outflow − sources to
      round-off (every interior, wall and fracture face flux cancels between its two cells).
    * The interface mass flux leaving the matrix through each wall face is the one entering the
      fracture; intersection branch mass fluxes sum to zero.
    * Solved state (one implicit step with injection): every matrix and fracture cell balances
      to round-off relative to the mass fluxes through it.
    """
    model, x0 = conservation_model(method)
    rng = np.random.default_rng(4)
    x_any = x0 + model.unknowns.join({"p": rng.normal(0, 1e5, model.unknowns.size("p")),
                                      "p_f": rng.normal(0, 1e5, model.unknowns.size("p_f")),
                                      "v_m": rng.normal(0, 1e-9, model.unknowns.size("v_m"))})
    r, _ = model.assemble(x_any, x0)
    parts = model.equations.split(r)
    acc_m, acc_f, out, src = mass_budget(model, x_any, x0)
    F = model.fluxes(x_any)
    scale = np.abs(F["matrix_mass"]).sum() + np.abs(F["fracture_mass"]).sum()
    total = parts["matrix_mass"].sum() + parts["fracture_mass"].sum()
    telescoping = abs(total - (acc_m.sum() + acc_f.sum() + out - src)) / scale
    ops = model.ops
    exchange = np.abs(ops.mortar_to_matrix.T @ F["matrix_mass"] - F["interface_mass"]).max()
    geom = ops.fracture
    node_row = np.repeat(np.arange(geom.star_nodes.size), np.diff(geom.star_ptr))
    branch = ff.branch_fluxes(geom, F["fracture_mass"])
    node_sum = np.abs(np.bincount(node_row, weights=branch)).max() / np.abs(branch).max()
    print(f"\nconservation {method} (any state): |sum of residuals - (accumulation + outflow - sources)| / "
          f"sum|F| = {telescoping:.1e}; wall vs interface mass flux max diff {exchange:.1e}; "
          f"max |sum of branch mass fluxes| / max|branch| = {node_sum:.1e}", end="")
    assert telescoping < 1e-14 and exchange == 0.0 and node_sum < 1e-14

    res = model.solve(x0, x0, options=NewtonOptions(line_search=False, linear_solver="scipy", residual_tol=1e-14,
                                                    increment_tol=1e-13, max_iterations=20))
    assert res.converged
    x = res.x
    r, _ = model.assemble(x, x0)
    parts = model.equations.split(r)
    F = model.fluxes(x)
    through_m = abs(ops.div) @ np.abs(F["matrix_mass"])
    through_f = abs(geom.divergence) @ np.abs(F["fracture_mass"]) + ops.mortar_to_fracture @ np.abs(F["interface_mass"])
    local_m = np.abs(parts["matrix_mass"]).max() / through_m.max()
    local_f = np.abs(parts["fracture_mass"]).max() / through_f.max()
    acc_m, acc_f, out, src = mass_budget(model, x, x0)
    glob = abs(acc_m.sum() + acc_f.sum() + out - src) / abs(src)
    print(f"\nconservation {method} (solved, {res.iterations} Newton iterations): max cell imbalance / max "
          f"mass flux through a cell: matrix {local_m:.1e}, fracture {local_f:.1e}; global "
          f"|storage + outflow - sources| / |sources| = {glob:.1e} (storage {acc_m.sum() + acc_f.sum():.3e} kg/s, "
          f"outflow {out:.3e} kg/s, sources {src:.3e} kg/s)")
    assert local_m < 1e-12 and local_f < 1e-12 and glob < 1e-10


def test_tpfa_is_not_exact_on_right_triangles() -> None:
    """VERIFICATION 2a says 'any grid'; for TPFA that holds only on K-orthogonal grids."""
    mdg = build_mdgrid(lattice_mesh([(0, 4, 8, 4)], 8, "right"), UNIT)
    d = np.isin(np.arange(mdg.matrix.num_faces), np.concatenate([mdg.side_faces("left"), mdg.side_faces("right")]))
    model, res = _solve_linear_case(mdg, "tpfa", 1e-4, 1e-12, lambda x: 2e6 - 1e6 * x[..., 0], d)
    err = np.abs(model.unknowns.split(res.x)["p"] - (2e6 - 1e6 * mdg.matrix.cell_centers[:, 0])).max() / 1e6
    print(f"\nTPFA on the right-triangle lattice: max|p - p_ex|/dp = {err:.2e} (MPFA: round-off)")
    assert err > 1e-3


def test_no_fractures_and_input_validation() -> None:
    """Without fractures the operators and the model reduce to the matrix balance; bad options
    are rejected with messages naming them."""
    mdg = build_mdgrid(lattice_mesh([], 6), UNIT)
    g = mdg.matrix
    bc = ScalarBC.all_dirichlet(g, 1.0 - g.face_centers[:, 0])
    ops = flow.build_flow_operators(mdg, 1.0, bc, gravity=(0.0, -1.0), fracture_dirichlet="boundary")
    model = FlowProblem(ops, Fluid(1.0, 0.1, 0.0, 1.0), dt=1.0)
    assert model.unknowns.as_dict() == {"p": 72, "p_f": 0, "v_m": 0, "total": 72}
    assert model.solve(np.zeros(72)).converged
    with pytest.raises(ValueError, match="gravity_form"):
        flow.build_flow_operators(mdg, 1.0, bc, gravity_form="face")
    with pytest.raises(ValueError, match="method"):
        flow.build_flow_operators(mdg, 1.0, bc, "mfd")
    mdg = build_mdgrid(lattice_mesh([(0, 4, 6, 4)], 8), UNIT)
    ops = flow.build_flow_operators(mdg, 1.0, ScalarBC.all_neumann(mdg.matrix), fracture_dirichlet="matching")
    assert ops.fracture.dirichlet_nodes.size == 0  # no Dirichlet face to match
    with pytest.raises(BoundaryConditionError, match="fracture boundary values"):
        ops.fracture_values(np.ones(3))
