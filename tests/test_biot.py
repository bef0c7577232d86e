"""Biot operators from the MPSA local solves: properties, convergence (VERIFICATION 1a).

Run with ``-s`` to see the measured errors and rates.
"""
from __future__ import annotations

import numpy as np
import pytest
import sympy as sp

from manufactured_mech import T, X, Y, cell_integral, face_flux, face_traction, manufactured, rates, rel_l2
from refstate_dfm.discretization.bc import ScalarBC
from refstate_dfm.discretization.biot import biot
from refstate_dfm.discretization.mechanics_bc import VectorBC
from refstate_dfm.discretization.mpfa import mpfa
from refstate_dfm.discretization.mpsa import mpsa
from refstate_dfm.discretization.stiffness import isotropic_stiffness
from refstate_dfm.equations.linear_biot import BiotStepper, LinearBiot, assemble_biot_system
from refstate_dfm.grids.structured import rectangle_triangles
from test_mpsa import grid_family, sides, skewed_grid


def test_biot_mechanics_equal_mpsa():
    g = skewed_grid(seed=4)
    left, right, bot, top = sides(g)
    bc = VectorBC.from_faces(g, dirichlet=left, rollers=bot & ~left, neumann=(right | top) & ~left & ~bot)
    st = isotropic_stiffness(1.3, 2.1, g.num_cells)
    d = biot(g, st, 0.8, bc)
    m = mpsa(g, st, bc)
    for name in ("stress", "bound_stress", "bound_displacement_cell", "bound_displacement_face"):
        assert abs(getattr(d.mechanics, name) - getattr(m, name)).max() < 1e-12


def test_linear_u_uniform_p_exact():
    """Linear u and uniform p: total traction, div u and cell stress exact; Stab @ p = 0."""
    g = skewed_grid(seed=6)
    left, right, bot, top = sides(g)
    bc = VectorBC.from_faces(g, dirichlet=left | bot, neumann=(right | top) & ~(left | bot))
    mu, lam, alpha, p0 = 1.3, 2.1, 0.7, 0.9
    grad = np.array([[0.3, -0.7], [0.45, 0.2]])
    eps = 0.5 * (grad + grad.T)
    sig = 2 * mu * eps + lam * np.trace(eps) * np.eye(2) - alpha * p0 * np.eye(2)
    uex = lambda x: np.array([0.1, -0.2]) + x @ grad.T  # noqa: E731
    dm, _ = bc.face_types(g)
    force = g.face_normals @ sig.T
    vec = np.where(dm, uex(g.face_centers), force)
    vec[~g.boundary_faces] = 0
    vec = vec.ravel()
    d = biot(g, isotropic_stiffness(mu, lam, g.num_cells), alpha, bc)
    u = uex(g.cell_centers).ravel()
    p = np.full(g.num_cells, p0)
    Tt = d.traction(u, vec, p).reshape(-1, 2)
    assert np.abs(Tt - force).max() < 1e-12
    assert np.abs(g.divergence(dim=2) @ d.traction(u, vec, p)).max() < 1e-12
    div = d.alpha_div_u(u, vec, p)
    assert np.abs(div - alpha * np.trace(grad) * g.cell_volumes).max() < 1e-13
    assert np.abs(d.cell_stress(u, vec, p) - [sig[0, 0], sig[1, 1], sig[0, 1]]).max() < 1e-12
    ub = d.boundary_displacement(u, vec, p)
    assert np.abs(ub[g.boundary_faces] - uex(g.face_centers[g.boundary_faces])).max() < 1e-13


def test_pressure_operators_structure():
    """Uniform p: no net pressure force in any cell; Stab annihilates constants (Dirichlet u)."""
    g = skewed_grid(seed=9)
    d = biot(g, isotropic_stiffness(1.0, 1.5, g.num_cells), 0.6, VectorBC.all_dirichlet(g))
    one = np.ones(g.num_cells)
    assert np.abs(g.divergence(dim=2) @ (d.grad_p @ one)).max() < 1e-13
    assert np.abs(d.stabilization @ one).max() < 1e-14 * np.abs(d.stabilization).max() * 10 + 1e-16
    # the consistency term acts like a pressure diffusion: positive diagonal, non-positive
    # off-diagonal mass, constants in its kernel; on skewed grids it is not exactly symmetric and
    # its symmetric part only nearly semi-definite (like the MPFA matrix it resembles)
    s = d.stabilization.toarray()
    ev = np.linalg.eigvalsh(0.5 * (s + s.T))
    print(f"\n[stabilization] symmetric-part eigenvalues in [{ev.min():.2e}, {ev.max():.2e}], "
          f"asymmetry {np.abs(s - s.T).max() / np.abs(s).max():.2e}")
    assert ev.min() > -1e-2 * ev.max()
    assert np.all(np.diag(s) > 0)
    off = s - np.diag(np.diag(s))
    assert np.all(off.sum(axis=1) < 0)


def test_assemble_matches_stepper():
    g = rectangle_triangles(4, 4, perturbation=0.2, pattern="delaunay", seed=2)
    nc, nf = g.num_cells, g.num_faces
    d = biot(g, isotropic_stiffness(1.0, 1.0, nc), 0.5, VectorBC.all_dirichlet(g))
    fl = mpfa(g, 1.0, ScalarBC.all_dirichlet(g))
    rng = np.random.default_rng(0)
    data = dict(u_prev=rng.random(2 * nc), p_prev=rng.random(nc), bc_u=rng.random(2 * nf),
                bc_p=rng.random(nf), bc_u_prev=rng.random(2 * nf), body_force=rng.random(2 * nc),
                source=rng.random(nc))
    A, b = assemble_biot_system(d, fl, dt=0.1, storage=0.2, **data)
    assert BiotStepper is LinearBiot  # the former name stays an alias
    st = LinearBiot(d, fl, dt=0.1, storage=0.2)
    u_prev, p_prev = data.pop("u_prev"), data.pop("p_prev")
    assert abs(A - st.matrix).max() == 0
    assert np.allclose(b, st.rhs(u_prev, p_prev, **data))
    u, p = st.step(u_prev, p_prev, **data)
    x = np.concatenate([u, p])
    assert np.abs(A @ x - b).max() < 1e-10 * np.abs(b).max()


# ------------------------------------------------------------------ VERIFICATION 1a (Biot)
ALPHA, STORAGE = 0.5, 0.1
BIOT_SOL = manufactured([T * X * (1 - X) * sp.sin(2 * sp.pi * Y), T * sp.sin(2 * sp.pi * X) * sp.sin(2 * sp.pi * Y)],
                        T * X * (1 - X) * sp.sin(2 * sp.pi * Y), mu=1.0, lam=1.0, alpha=ALPHA,
                        storage=STORAGE, k=1.0)


def biot_errors(g, dt, stabilization=True):
    """Implicit Euler from t = 0 (u = p = 0) to t = 1; Dirichlet u and p on the boundary."""
    sol = BIOT_SOL
    nc, nf = g.num_cells, g.num_faces
    xf, bnd = g.face_centers, g.boundary_faces
    d = biot(g, isotropic_stiffness(1.0, 1.0, nc), ALPHA, VectorBC.all_dirichlet(g))
    fl = mpfa(g, 1.0, ScalarBC.all_dirichlet(g))
    st = LinearBiot(d, fl, dt=dt, storage=STORAGE, stabilization=stabilization, backend="scipy")
    u, p = np.zeros(2 * nc), np.zeros(nc)
    gu_prev = np.zeros(2 * nf)
    nsteps = int(round(1.0 / dt))
    for k in range(nsteps):
        t = (k + 1) * dt
        gu = np.where(bnd[:, None], sol.u(xf[:, 0], xf[:, 1], t), 0).ravel()
        gp = np.where(bnd, sol.p(xf[:, 0], xf[:, 1], t), 0)
        b = cell_integral(g, lambda x, y: sol.body_force(x, y, t)).ravel()
        q = cell_integral(g, lambda x, y: sol.source(x, y, t))
        u, p = st.step(u, p, bc_u=gu, bc_p=gp, bc_u_prev=gu_prev, body_force=b, source=q)
        gu_prev = gu
    xc, A = g.cell_centers, g.face_areas
    ue, pe = sol.u(xc[:, 0], xc[:, 1], 1.0), sol.p(xc[:, 0], xc[:, 1], 1.0)
    Th, Te = d.traction(u, gu, p).reshape(-1, 2), face_traction(g, sol, 1.0)
    qh, qe = fl.face_flux(p, gp), face_flux(g, sol, 1.0)
    return dict(u=rel_l2(u.reshape(-1, 2) - ue, ue, g.cell_volumes), p=rel_l2(p - pe, pe, g.cell_volumes),
                flux=rel_l2((qh - qe) / A, qe / A, A), traction=rel_l2((Th - Te) / A[:, None], Te / A[:, None], A))


def run_biot_family(kind):
    grids = grid_family(kind, 4)
    errs = [biot_errors(g, 0.25 / 4**k) for k, g in enumerate(grids)]
    r = {key: rates([e[key] for e in errs]) for key in errs[0]}
    print(f"\n[Biot 1a, {kind}] cells {[g.num_cells for g in grids]}, dt = 0.25/4^level")
    for key in errs[0]:
        print(f"  {key:9s} errors {np.array([e[key] for e in errs])}  rates {np.round(r[key], 2)}")
    return r


@pytest.mark.parametrize("kind", ["refined", "gmsh"])
def test_biot_convergence(kind):
    r = run_biot_family(kind)
    assert r["u"][-1] >= 1.8 and r["p"][-1] >= 1.8
    assert r["flux"][-1] >= 1.5 and r["traction"][-1] >= 1.4
    for v in r.values():
        assert np.all(v > 1.0)


def test_biot_convergence_fresh_random_meshes():
    r = run_biot_family("fresh")
    assert r["u"][-1] >= 1.8 and r["p"][-1] >= 1.8
    for v in r.values():
        assert np.all(v > 1.0)  # VERIFICATION 1a: every rate exceeds 1 (measured flux 1.04 at worst)
