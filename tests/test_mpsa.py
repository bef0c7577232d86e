"""MPSA-W elasticity: exactness, conservation, convergence, reference comparison, bad input.

Run with ``-s`` to see the measured errors and rates.
"""
from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse.linalg as spla
import sympy as sp

from manufactured_mech import X, Y, cell_integral, face_traction, manufactured, rates, refine_uniform, rel_l2
from refstate_dfm.discretization.errors import BoundaryConditionError, DiscretizationError
from refstate_dfm.discretization.mechanics_bc import VectorBC, normal_tangent_basis
from refstate_dfm.discretization.mpsa import TIP_WIDTH, mpsa, stress_recovery_matrix
from refstate_dfm.discretization.stiffness import Stiffness, isotropic_stiffness
from refstate_dfm.grids.grid import Grid
from refstate_dfm.grids.structured import rectangle_triangles

MU, LAM = 1.3, 2.1


def skewed_grid(seed=3):
    """Perturbed Delaunay triangles of a 1.3 x 1 box, then sheared (non-orthogonal, skewed)."""
    g = rectangle_triangles(9, 7, box=(0, 0, 1.3, 1), perturbation=0.2, pattern="delaunay", seed=seed)
    x = g.nodes.copy()
    x[:, 0] += 0.4 * x[:, 1]
    return Grid.from_cells(x, g.cell_nodes)


def sides(g):
    """Boundary face masks of the sheared box: left (x = 0.4 y), right, bottom, top."""
    xf, bnd = g.face_centers, g.boundary_faces
    s = xf[:, 0] - 0.4 * xf[:, 1]
    return (bnd & (s < 1e-9), bnd & (s > 1.3 - 1e-9), bnd & (xf[:, 1] < 1e-9), bnd & (xf[:, 1] > 1 - 1e-9))


def linear_field(grad, u0=(0.1, -0.2), mu=MU, lam=LAM):
    grad = np.asarray(grad, dtype=float)
    eps = 0.5 * (grad + grad.T)
    sig = 2 * mu * eps + lam * np.trace(eps) * np.eye(2)
    return (lambda x: np.asarray(u0) + x @ grad.T), sig


def bc_data(g, bc, uex, sig):
    """Exact data in the face basis: displacement (Dirichlet) or force sigma n |f| (Neumann)."""
    E = bc.full_basis()
    dm, nm = bc.face_types(g)
    force = g.face_normals @ sig.T
    disp = uex(g.face_centers)
    val = np.where(dm, np.einsum("fkl,fl->fk", E, disp), np.einsum("fkl,fl->fk", E, force))
    val[~g.boundary_faces] = 0.0
    return val.ravel(), force, disp


def solve_elasticity(g, disc, bc_vec, body=None):
    div = g.divergence(dim=2)
    rhs = -div @ (disc.bound_stress @ bc_vec)
    if body is not None:
        rhs = rhs - body.ravel()
    return spla.spsolve(disc.momentum_matrix().tocsc(), rhs)


GRADS = {
    "general": [[0.3, -0.7], [0.45, 0.2]],
    "diagonal": [[0.3, 0.0], [0.0, -0.25]],
}


def bc_case(g, name):
    left, right, bot, top = sides(g)
    bnd = g.boundary_faces
    if name == "dirichlet":
        return VectorBC.all_dirichlet(g), "general"
    if name == "neumann":  # one Dirichlet side removes the rigid modes
        return VectorBC.from_faces(g, dirichlet=left, neumann=bnd & ~left), "general"
    if name == "mixed":
        return VectorBC.from_faces(g, dirichlet=left, dirichlet_x=bot & ~left,
                                   dirichlet_y=top & ~left, neumann=right), "general"
    if name == "rollers_inclined":  # rollers on the inclined left side, clamped bottom
        return VectorBC.from_faces(g, rollers=left, dirichlet=bot & ~left, neumann=(right | top) & ~bot), "general"
    if name == "rollers_all":  # rollers everywhere: single-cell corners need zero shear
        return VectorBC.from_faces(g, rollers=bnd), "diagonal"
    raise KeyError(name)


@pytest.mark.parametrize("case", ["dirichlet", "neumann", "mixed", "rollers_inclined", "rollers_all"])
def test_linear_displacement_exact(case):
    g = skewed_grid()
    bc, gname = bc_case(g, case)
    uex, sig = linear_field(GRADS[gname])
    if case == "rollers_all":  # on the sheared box only top/bottom are axis-aligned: use a rectangle
        g = rectangle_triangles(9, 7, box=(0, 0, 1.3, 1), perturbation=0.2, pattern="delaunay", seed=3)
        bc = VectorBC.from_faces(g, rollers=g.boundary_faces)
    vec, force, disp = bc_data(g, bc, uex, sig)
    d = mpsa(g, isotropic_stiffness(MU, LAM, g.num_cells), bc)
    u = solve_elasticity(g, d, vec)
    T = d.traction(u, vec).reshape(-1, 2)
    eu = np.abs(u.reshape(-1, 2) - uex(g.cell_centers)).max()
    et = np.abs(T - force).max() / np.abs(force).max()
    # boundary-face displacement reconstruction (exclude faces at reduced-symmetry corners)
    ub = (d.bound_displacement_cell @ u + d.bound_displacement_face @ vec).reshape(-1, 2)
    corner = np.isin(g.face_nodes, d.reduced_symmetry_nodes).any(axis=1) if case == "neumann" else False
    sel = g.boundary_faces & ~corner
    eb = np.abs(ub[sel] - disp[sel]).max()
    s = (d.stress_cell @ u + d.stress_cell_bound @ vec).reshape(-1, 3)
    es = np.abs(s - [sig[0, 0], sig[1, 1], sig[0, 1]]).max() / np.abs(sig).max()
    print(f"\n[{case}] max err u {eu:.2e}, traction {et:.2e}, boundary u {eb:.2e}, cell stress {es:.2e}; "
          f"reduced-symmetry nodes {d.reduced_symmetry_nodes.tolist()}")
    assert eu < 1e-12 and et < 1e-12 and eb < 1e-12 and es < 1e-11
    # Neumann components of the traction equal the data exactly
    E = bc.full_basis()
    dm, nm = bc.face_types(g)
    Tb = np.einsum("fkl,fl->fk", E, T)
    assert np.allclose(Tb[nm], vec.reshape(-1, 2)[nm], rtol=0, atol=1e-13)


def test_face_displacement_reconstruction_dirichlet_returns_data():
    g = skewed_grid(seed=8)
    bc = VectorBC.all_dirichlet(g)
    d = mpsa(g, isotropic_stiffness(MU, LAM, g.num_cells), bc)
    rng = np.random.default_rng(0)
    vec = rng.standard_normal(2 * g.num_faces) * np.repeat(g.boundary_faces, 2)
    u = rng.standard_normal(2 * g.num_cells)
    ub = d.bound_displacement_cell @ u + d.bound_displacement_face @ vec
    assert np.allclose(ub, vec, atol=1e-13)


def test_rigid_motions_give_zero_traction():
    g = skewed_grid(seed=5)
    bc = VectorBC.all_dirichlet(g)
    d = mpsa(g, isotropic_stiffness(MU, LAM, g.num_cells), bc)
    for grad in ([[0, 0], [0, 0]], [[0, 1], [-1, 0]]):
        uex, _ = linear_field(grad, u0=(0.3, -0.1))
        vec = np.where(g.boundary_faces[:, None], uex(g.face_centers), 0).ravel()
        T = d.traction(uex(g.cell_centers).ravel(), vec)
        assert np.abs(T).max() < 1e-12


def test_heterogeneous_layers_piecewise_linear_exact():
    """Two materials in horizontal layers; u_y piecewise linear with continuous sigma_yy."""
    g0 = rectangle_triangles(8, 8, pattern="alternating")
    x = g0.nodes.copy()
    rng = np.random.default_rng(1)
    inner = (x[:, 0] > 0) & (x[:, 0] < 1)
    x[inner, 0] += 0.35 / 8 * (rng.random(inner.sum()) - 0.5) * 2  # skew, keep horizontal lines
    g = Grid.from_cells(x, g0.cell_nodes)
    upper = g.cell_centers[:, 1] > 0.5
    mu = np.where(upper, 5.0, 1.0)
    lam = np.where(upper, 3.0, 0.5)
    m_lo, m_up = 0.5 + 2 * 1.0, 3.0 + 2 * 5.0
    syy = -1.0
    a_lo, a_up = syy / m_lo, syy / m_up

    def uy(y):
        return np.where(y <= 0.5, a_lo * y, a_lo * 0.5 + a_up * (y - 0.5))

    bc = VectorBC.all_dirichlet(g)
    vec = np.where(g.boundary_faces[:, None],
                   np.column_stack([0 * g.face_centers[:, 0], uy(g.face_centers[:, 1])]), 0).ravel()
    d = mpsa(g, isotropic_stiffness(mu, lam, g.num_cells), bc)
    u = solve_elasticity(g, d, vec)
    err = np.abs(u[1::2] - uy(g.cell_centers[:, 1])).max() + np.abs(u[0::2]).max()
    T = d.traction(u, vec).reshape(-1, 2)
    horiz = np.abs(g.face_normals[:, 0]) < 1e-12
    et = np.abs(T[horiz, 1] - syy * g.face_normals[horiz, 1]).max()
    print(f"\n[layers] max err u {err:.2e}, sigma_yy on horizontal faces {et:.2e}")
    assert err < 1e-12 and et < 1e-12


def test_conservation_per_cell():
    """div T + body force |K| = 0 to round-off in every cell (manufactured body force)."""
    sol = manufactured([X * (1 - X) * sp.sin(2 * sp.pi * Y), sp.sin(2 * sp.pi * X) * sp.sin(2 * sp.pi * Y)],
                       mu=MU, lam=LAM)
    g = skewed_grid(seed=11)
    left, right, bot, top = sides(g)
    bc = VectorBC.from_faces(g, dirichlet=left | bot, neumann=(right | top) & ~(left | bot))
    Tex = face_traction(g, sol)
    dm, _ = bc.face_types(g)
    vec = np.where(dm, sol.u(g.face_centers[:, 0], g.face_centers[:, 1]), Tex)
    vec[~g.boundary_faces] = 0
    vec = vec.ravel()
    d = mpsa(g, isotropic_stiffness(MU, LAM, g.num_cells), bc)
    b = cell_integral(g, lambda x, y: sol.body_force(x, y))
    u = solve_elasticity(g, d, vec, b)
    res = (g.divergence(dim=2) @ d.traction(u, vec) + b.ravel()).reshape(-1, 2)
    rel = np.abs(res).max() / np.abs(b).max()
    print(f"\n[conservation] max |div T + b|K|| / max |b|K|| = {rel:.2e}")
    assert rel < 1e-11


def test_stress_recovery_exact_for_constant_stress():
    g = skewed_grid(seed=2)
    sig = np.array([[1.0, -0.4], [-0.4, 2.5]])
    T = (g.face_normals @ sig.T).ravel()
    s = (stress_recovery_matrix(g) @ T).reshape(-1, 3)
    assert np.allclose(s, [1.0, 2.5, -0.4], atol=1e-13)


# ------------------------------------------------------------------ reference implementation
def reference_mpsa(g, stiff, dmask, nmask, basis, alpha, eta=1 / 3):
    """Plain per-node loops, gradient unknowns (Nordbotten 2014 form): dense T and div blocks."""
    from refstate_dfm.discretization.mpsa import COND_LIMIT

    nc, nf = g.num_cells, g.num_faces
    cs, ca = stiff.split()
    xc, xf, xn = g.cell_centers, g.face_centers, g.nodes
    ncol = 2 * nc + 2 * nf + nc
    Tm = np.zeros((2 * nf, ncol))
    Dm = np.zeros((nc, ncol))

    def Nop(v):
        return np.array([[v[0], v[1], 0, 0], [0, 0, v[0], v[1]]])

    for v in range(g.num_nodes):
        cells = list(np.flatnonzero((g.cell_nodes == v).any(axis=1)))
        faces = list(np.flatnonzero((g.face_nodes == v).any(axis=1)))
        if not cells:
            continue
        loc = {c: i for i, c in enumerate(cells)}
        m = len(cells)
        vol = g.cell_volumes[cells] / 3
        wca = vol * np.abs(ca[cells]).reshape(m, -1).max(axis=1)  # Gbar: volume x stiffness scale
        wn = wca / wca.sum()

        def build(with_ca_neu):
            rows, rhs = [], []
            for f in faces:
                c0, c1 = g.face_cells[f]
                n = g.face_normals[f] / 2
                bnd = c1 < 0
                x = xf[f] if bnd else xf[f] + eta * (xn[v] - xf[f])
                if not bnd:
                    for t in range(2):
                        r = np.zeros(4 * m)
                        q = np.zeros(ncol)
                        r[4 * loc[c0]:4 * loc[c0] + 4] += (Nop(n) @ cs[c0])[t]
                        r[4 * loc[c1]:4 * loc[c1] + 4] -= (Nop(n) @ cs[c1])[t]
                        for i, _c in enumerate(cells):
                            r[4 * i:4 * i + 4] += wn[i] * (Nop(n) @ (ca[c0] - ca[c1]))[t]
                        q[2 * nc + 2 * nf + c0] += alpha[c0] * n[t]
                        q[2 * nc + 2 * nf + c1] -= alpha[c1] * n[t]
                        rows.append(r)
                        rhs.append(q)
                    for a in range(2):
                        r = np.zeros(4 * m)
                        q = np.zeros(ncol)
                        r[4 * loc[c0]:4 * loc[c0] + 4] += Nop(x - xc[c0])[a]
                        r[4 * loc[c1]:4 * loc[c1] + 4] -= Nop(x - xc[c1])[a]
                        q[2 * c1 + a] += 1
                        q[2 * c0 + a] -= 1
                        rows.append(r)
                        rhs.append(q)
                else:
                    E = basis[f]
                    for k in range(2):
                        r = np.zeros(4 * m)
                        q = np.zeros(ncol)
                        if dmask[f, k]:
                            r[4 * loc[c0]:4 * loc[c0] + 4] = E[k] @ Nop(x - xc[c0])
                            q[2 * nc + 2 * f + k] = 1
                            q[2 * c0:2 * c0 + 2] -= E[k]
                        else:
                            r[4 * loc[c0]:4 * loc[c0] + 4] = E[k] @ Nop(n) @ cs[c0]
                            if with_ca_neu:
                                for i, _c in enumerate(cells):
                                    r[4 * i:4 * i + 4] += wn[i] * (E[k] @ Nop(n) @ ca[c0])
                            q[2 * nc + 2 * f + k] = 0.5
                            q[2 * nc + 2 * nf + c0] += alpha[c0] * (E[k] @ n)
                        rows.append(r)
                        rhs.append(q)
            return np.array(rows), np.array(rhs)

        M, R = build(True)
        s = np.abs(M).sum(axis=1, keepdims=True)
        if np.linalg.cond(M / s) >= COND_LIMIT:
            M, R = build(False)
        Gv = np.linalg.solve(M, R).reshape(m, 4, ncol)
        Gbar = np.einsum("i,ikc->kc", wn, Gv)
        for f in faces:
            c0, c1 = g.face_cells[f]
            n = g.face_normals[f] / 2
            t = Nop(n) @ cs[c0] @ Gv[loc[c0]] + Nop(n) @ ca[c0] @ Gbar
            t[:, 2 * nc + 2 * nf + c0] -= alpha[c0] * n
            if c1 < 0:
                E = basis[f]
                tb = E @ t
                for k in range(2):
                    if nmask[f, k]:
                        tb[k] = 0
                        tb[k, 2 * nc + 2 * f + k] = 0.5
                t = E.T @ tb
            Tm[2 * f:2 * f + 2] += t
        for i, c in enumerate(cells):
            Dm[c] += vol[i] * (Gv[i, 0] + Gv[i, 3])
    return Tm, Dm


@pytest.mark.parametrize("hetero", [False, True])
def test_batched_matches_reference_loops(hetero):
    from refstate_dfm.discretization.biot import biot

    g = rectangle_triangles(5, 4, box=(0, 0, 1.2, 1), perturbation=0.2, pattern="delaunay", seed=7)
    nc, nf = g.num_cells, g.num_faces
    rng = np.random.default_rng(3)
    mu = 1 + rng.random(nc) if hetero else 1.0
    lam = 1 + rng.random(nc) if hetero else 2.0
    alpha = 0.3 + 0.5 * rng.random(nc) if hetero else np.full(nc, 0.7)
    xf, bnd = g.face_centers, g.boundary_faces
    left, right = bnd & (xf[:, 0] < 1e-9), bnd & (xf[:, 0] > 1.2 - 1e-9)
    bot, top = bnd & (xf[:, 1] < 1e-9), bnd & (xf[:, 1] > 1 - 1e-9)
    bc = VectorBC.from_faces(g, dirichlet=left, rollers=bot & ~left, neumann=(right | top) & ~left & ~bot)
    stiff = isotropic_stiffness(mu, lam, nc)
    d = biot(g, stiff, alpha, bc)
    dm, nm = bc.face_types(g)
    Tm, Dm = reference_mpsa(g, stiff, dm, nm, bc.full_basis(), np.broadcast_to(alpha, (nc,)))
    su, sb, sp_ = slice(0, 2 * nc), slice(2 * nc, 2 * nc + 2 * nf), slice(2 * nc + 2 * nf, None)
    scale = np.abs(Tm).max()
    for mat, ref in ((d.stress, Tm[:, su]), (d.bound_stress, Tm[:, sb]), (d.grad_p, Tm[:, sp_])):
        assert np.abs(mat.toarray() - ref).max() < 1e-10 * scale
    dscale = np.abs(Dm).max()
    assert np.abs(d.div_u.toarray() - Dm[:, su]).max() < 1e-10 * dscale
    assert np.abs(d.bound_div_u.toarray() - Dm[:, sb]).max() < 1e-10 * dscale
    stab_ref = np.asarray(alpha)[:, None] * Dm[:, sp_]
    assert np.abs(d.stabilization.toarray() - stab_ref).max() < 1e-10 * dscale


# ------------------------------------------------------------------ convergence (VERIFICATION 1a)
SOL = manufactured([X * (1 - X) * sp.sin(2 * sp.pi * Y), sp.sin(2 * sp.pi * X) * sp.sin(2 * sp.pi * Y)],
                   mu=1.0, lam=1.0)


def grid_family(kind: str, levels: int):
    """Unstructured triangle grids of the unit square, coarse to fine (h halved per level)."""
    if kind == "refined":  # Delaunay of perturbed points, then uniform refinement
        g = rectangle_triangles(6, 6, perturbation=0.2, pattern="delaunay", seed=1)
        out = [g]
        for _ in range(levels - 1):
            out.append(refine_uniform(out[-1]))
        return out
    if kind == "fresh":  # a new Delaunay triangulation of perturbed points per level
        return [rectangle_triangles(8 * 2**k, 8 * 2**k, perturbation=0.2, pattern="delaunay", seed=1)
                for k in range(levels)]
    if kind == "gmsh":
        from refstate_dfm.geometry.cleanup import Network
        from refstate_dfm.geometry.mesher import mesh_network

        net = Network(points=np.zeros((0, 2)), edges=np.zeros((0, 2), int), edge_polyline=np.zeros(0, int))
        out = []
        for k in range(levels):
            h = 0.16 / 2**k
            m = mesh_network(net, (0.0, 0.0, 1.0, 1.0), h, h)
            out.append(Grid.from_cells(m.points, m.triangles))
        return out
    raise KeyError(kind)


def elasticity_errors(g, neumann_right=True):
    xf, bnd = g.face_centers, g.boundary_faces
    right = bnd & (xf[:, 0] > 1 - 1e-9)
    bc = VectorBC.from_faces(g, dirichlet=bnd & ~right, neumann=right) if neumann_right else VectorBC.all_dirichlet(g)
    Tex = face_traction(g, SOL)
    dm, _ = bc.face_types(g)
    vec = np.where(dm, SOL.u(xf[:, 0], xf[:, 1]), Tex)
    vec[~bnd] = 0
    vec = vec.ravel()
    d = mpsa(g, isotropic_stiffness(1.0, 1.0, g.num_cells), bc)
    b = cell_integral(g, lambda x, y: SOL.body_force(x, y))
    u = solve_elasticity(g, d, vec, b)
    T = d.traction(u, vec).reshape(-1, 2)
    ue = SOL.u(g.cell_centers[:, 0], g.cell_centers[:, 1])
    A = g.face_areas
    return (rel_l2(u.reshape(-1, 2) - ue, ue, g.cell_volumes),
            rel_l2((T - Tex) / A[:, None], Tex / A[:, None], A))


@pytest.mark.parametrize("kind", ["refined", "gmsh"])
def test_elasticity_convergence(kind):
    grids = grid_family(kind, 4)
    eu, et = zip(*(elasticity_errors(g) for g in grids))
    ru, rt = rates(eu), rates(et)
    print(f"\n[elasticity, {kind}] cells {[g.num_cells for g in grids]}")
    print(f"  u  errors {np.array(eu)}  rates {np.round(ru, 2)}")
    print(f"  T  errors {np.array(et)}  rates {np.round(rt, 2)}")
    assert ru[-1] >= 1.8 and np.all(ru > 1.0)
    assert rt[-1] >= 1.4 and np.all(rt > 1.0)


def test_elasticity_convergence_fresh_random_meshes():
    """Independent random meshes per level (rough family): u still 2nd order, traction > 1."""
    grids = grid_family("fresh", 4)
    eu, et = zip(*(elasticity_errors(g) for g in grids))
    ru, rt = rates(eu), rates(et)
    print(f"\n[elasticity, fresh random Delaunay] cells {[g.num_cells for g in grids]}")
    print(f"  u  rates {np.round(ru, 2)}   T rates {np.round(rt, 2)}")
    assert ru[-1] >= 1.8 and np.all(ru > 1.0)
    assert np.all(rt > 1.0)


# ------------------------------------------------------------------ bad input
def test_non_positive_definite_stiffness_names_cells():
    g = rectangle_triangles(3, 3)
    mu = np.ones(g.num_cells)
    lam = np.ones(g.num_cells)
    mu[[2, 7]] = -1.0
    lam[5] = -3.0  # lam + mu < 0
    with pytest.raises(DiscretizationError, match=r"\[2, 5, 7\]"):
        isotropic_stiffness(mu, lam, g.num_cells)
    v = isotropic_stiffness(1.0, 1.0, g.num_cells).values.copy()
    v[4] *= -1
    with pytest.raises(DiscretizationError, match=r"positive definite in cells \[4\]"):
        mpsa(g, Stiffness(v), VectorBC.all_dirichlet(g))
    v = isotropic_stiffness(1.0, 1.0, g.num_cells).values.copy()
    v[3, 0, 1] = 0.5  # breaks minor symmetry
    with pytest.raises(DiscretizationError, match=r"symmetr.*\[3\]"):
        Stiffness(v).validate()
    with pytest.raises(DiscretizationError, match="cells"):
        mpsa(g, isotropic_stiffness(1.0, 1.0, g.num_cells + 1), VectorBC.all_dirichlet(g))


def test_missing_or_bad_boundary_conditions_rejected():
    g = rectangle_triangles(3, 3)
    bnd = np.flatnonzero(g.boundary_faces)
    st = isotropic_stiffness(1.0, 1.0, g.num_cells)
    with pytest.raises(BoundaryConditionError, match="without a boundary condition type"):
        VectorBC.from_faces(g, dirichlet=bnd[:-2], neumann=bnd[-1:])
    d = np.zeros((g.num_faces, 2), bool)
    n = np.zeros((g.num_faces, 2), bool)
    d[bnd, 0] = True
    n[bnd[1:], 1] = True  # component 1 of the first boundary face has no type
    with pytest.raises(BoundaryConditionError, match=rf"\[{bnd[0]}\]"):
        mpsa(g, st, VectorBC(dirichlet=d, neumann=n))
    with pytest.raises(BoundaryConditionError, match="more than one"):
        VectorBC.from_faces(g, dirichlet=bnd, neumann=bnd[:1])
    interior = np.flatnonzero(~g.boundary_faces)[:2]
    with pytest.raises(BoundaryConditionError, match="interior faces"):
        VectorBC.from_faces(g, dirichlet=np.concatenate([bnd, interior]))
    basis = normal_tangent_basis(g)
    basis[bnd[0], 1] *= 2.0
    with pytest.raises(BoundaryConditionError, match="orthonormal"):
        VectorBC(dirichlet=np.zeros((g.num_faces, 2), bool), basis=basis)
    with pytest.raises(BoundaryConditionError, match="None"):
        mpsa(g, st, None)


@pytest.mark.parametrize("tip_width", [None, TIP_WIDTH])
@pytest.mark.parametrize("name", ["single", "inclined", "T", "X", "touching"])
def test_split_grid_walls_as_dirichlet_linear_exact(name, tip_width):
    """Fracture walls are Dirichlet faces with the interface data; linear u stays exact, with the
    plain region average and with the crack-tip average (``tip_width``) in the tips' fans."""
    from lattice import NETWORKS, lattice_mesh
    from refstate_dfm.grids.mdgrid import build_mdgrid

    md = build_mdgrid(lattice_mesh(NETWORKS[name]), (0.0, 0.0, 1.0, 1.0))
    g = md.matrix
    wall = np.zeros(g.num_faces, bool)
    wall[md.interface.matrix_face] = True
    xf, bnd = g.face_centers, g.boundary_faces
    outer = bnd & ~wall
    left = outer & (xf[:, 0] < 1e-9)
    bc = VectorBC.from_faces(g, dirichlet=wall | left, neumann=outer & ~left)
    uex, sig = linear_field(GRADS["general"])
    vec, force, disp = bc_data(g, bc, uex, sig)
    d = mpsa(g, isotropic_stiffness(MU, LAM, g.num_cells), bc, tip_width=tip_width)
    u = solve_elasticity(g, d, vec)
    T = d.traction(u, vec).reshape(-1, 2)
    eu = np.abs(u.reshape(-1, 2) - uex(g.cell_centers)).max()
    et = np.abs(T - force).max() / np.abs(force).max()
    print(f"\n[split grid {name}, tip_width {tip_width}] max err u {eu:.2e}, traction {et:.2e} "
          f"(incl. {wall.sum()} wall faces)")
    assert eu < 1e-12 and et < 1e-12


def test_accepts_duck_typed_bc_and_topology_reuse():
    """Any object with VectorBC's fields works; a reused SubcellTopology too."""
    from types import SimpleNamespace

    from refstate_dfm.discretization.subcell import SubcellTopology

    g = skewed_grid(seed=12)
    left, right, bot, top = sides(g)
    mine = VectorBC.from_faces(g, rollers=left, dirichlet=bot & ~left, neumann=(right | top) & ~bot)
    other = SimpleNamespace(dirichlet=np.array(mine.dirichlet), neumann=np.array(mine.neumann),
                            basis=np.array(mine.basis), values=None)
    st = isotropic_stiffness(MU, LAM, g.num_cells)
    a = mpsa(g, st, mine)
    b = mpsa(g, st, other, topology=SubcellTopology(g))
    assert abs(a.stress - b.stress).max() == 0 and abs(a.bound_stress - b.bound_stress).max() == 0
    with pytest.raises(DiscretizationError, match="another grid"):
        mpsa(g, st, mine, topology=SubcellTopology(skewed_grid(seed=13)))


def _split_lattice(name):
    from lattice import NETWORKS, lattice_mesh
    from refstate_dfm.grids.mdgrid import build_mdgrid

    md = build_mdgrid(lattice_mesh(NETWORKS[name]), (0.0, 0.0, 1.0, 1.0))
    g = md.matrix
    wall = np.zeros(g.num_faces, bool)
    wall[md.interface.matrix_face] = True
    left = g.boundary_faces & ~wall & (g.face_centers[:, 0] < 1e-9)
    bc = VectorBC.from_faces(g, dirichlet=wall | left, neumann=g.boundary_faces & ~wall & ~left)
    return md, g, bc


@pytest.mark.parametrize("name,count", [("single", 2), ("inclined", 2), ("T", 3), ("X", 4), ("touching", 1),
                                        ("crossing", 0), ("single_element", 2)])
def test_crack_tip_fans_are_the_fracture_tips(name, count):
    """The regions that get the angular average (module docstring, "Crack tips") are exactly the
    matrix nodes of the fracture tips inside the domain, not the intersections, the ends on the
    boundary or the nodes along the walls; the direction ahead of each tip is the tip cell's
    tangent pointing out of the fracture. (The split-grid exactness test above then covers the
    angular average on these networks.)"""
    from refstate_dfm.discretization.mpsa import crack_tip_directions
    from refstate_dfm.discretization.subcell import SubcellTopology

    md, g, _ = _split_lattice(name)
    topo = SubcellTopology(g)
    found = {}
    for batch in topo.batches:
        d = crack_tip_directions(g, topo, batch)
        for k in np.flatnonzero(np.isfinite(d[:, 0])):
            found[int(batch.nodes[k])] = d[k]
    fr = md.fracture
    expect = {}
    for node, cell, end in fr.tips:
        (mnode,) = np.flatnonzero(md.node_parent == fr.mesh_node[node])  # a tip node is not split
        other = fr.nodes[fr.cell_nodes[cell, 1 - end]]
        d = fr.nodes[node] - other
        expect[int(mnode)] = d / np.linalg.norm(d)
    assert len(expect) == count and sorted(found) == sorted(expect)
    for k, d in expect.items():
        np.testing.assert_allclose(found[k], d, atol=1e-12)


def test_tip_width_limits_and_locality():
    """A very wide angular window is the plain region average (tip_width=None) to round-off; the
    default width changes only the tractions of faces at the tip nodes; a bad width is refused."""
    md, g, bc = _split_lattice("single")
    st = isotropic_stiffness(MU, LAM, g.num_cells)
    plain = mpsa(g, st, bc, tip_width=None)
    wide = mpsa(g, st, bc, tip_width=1e8)
    tip = mpsa(g, st, bc, tip_width=TIP_WIDTH)
    for a, b in ((plain.stress, wide.stress), (plain.bound_stress, wide.bound_stress)):
        assert abs(a - b).max() < 1e-12 * abs(a).max()
    fr = md.fracture
    tip_nodes = np.flatnonzero(np.isin(md.node_parent, fr.mesh_node[fr.tips[:, 0]]))
    near = np.any(np.isin(g.face_nodes, tip_nodes), axis=1)
    diff = abs(tip.stress - plain.stress).max(axis=1).toarray().ravel().reshape(-1, 2).max(axis=1)
    assert diff[near].max() > 1e-3 * abs(plain.stress).max() and diff[~near].max() == 0.0
    for bad in (0.0, -1.0, float("nan")):
        with pytest.raises(DiscretizationError, match="tip_width"):
            mpsa(g, st, bc, tip_width=bad)


@pytest.mark.parametrize("flow", [False, True])
def test_scene_tip_width_reaches_the_model_mechanics(flow):
    """``[solver] tip_width`` sets the crack-tip average of the model's mechanics discretization,
    the plain MPSA (no flow) and the Biot one (flow on) alike; 0 (the default) is the plain
    average, and a negative width is refused naming the key."""
    from pathlib import Path

    from refstate_dfm.errors import InputError
    from refstate_dfm.model import build
    from refstate_dfm.scene import load_scene

    scene = load_scene(Path(__file__).parents[1] / "examples" / "scenes" / "single_fracture.toml")
    scene = scene.replace(**{"effects.flow": flow, "mesh.h_fracture": 1.0})
    assert scene.solver.tip_width == 0.0
    plain, tip = build(scene, quiet=True), build(scene.replace(**{"solver.tip_width": TIP_WIDTH}), quiet=True)
    assert ("biot" in tip.operators) == flow
    a, b = plain.operators["mechanics"].disc.stress, tip.operators["mechanics"].disc.stress
    g, mdg = plain.mdg.matrix, plain.mdg
    tip_nodes = np.flatnonzero(np.isin(mdg.node_parent, mdg.fracture.mesh_node[mdg.fracture.tips[:, 0]]))
    assert tip_nodes.size == 2
    diff = abs(a - b).max(axis=1).toarray().ravel().reshape(-1, 2).max(axis=1)
    near = np.any(np.isin(g.face_nodes, tip_nodes), axis=1)
    assert diff[near].max() > 1e-3 * abs(a).max() and diff[~near].max() == 0.0
    with pytest.raises(InputError, match="tip_width"):
        scene.replace(**{"solver.tip_width": -1.0})
