"""Poromechanics verification: Terzaghi (1b), Mandel (1c), gravity column (1d), consistency term.

Run with ``-s`` to see the measured errors.
"""
from __future__ import annotations

import numpy as np
import pytest

from manufactured_mech import rates, refine_uniform
from refstate_dfm.discretization.bc import ScalarBC
from refstate_dfm.discretization.biot import biot
from refstate_dfm.discretization.mechanics_bc import VectorBC
from refstate_dfm.discretization.mpfa import mpfa
from refstate_dfm.discretization.stiffness import isotropic_stiffness
from refstate_dfm.equations.linear_biot import LinearBiot
from refstate_dfm.grids.structured import rectangle_triangles
from refstate_dfm.solvers.linear import solve
from refstate_dfm.verification.analytic import mandel_constants, mandel_exact
from refstate_dfm.verification.problems import box_sides, mandel

# ------------------------------------------------------------------ 1b Terzaghi
TZ = dict(lam=1.65e9, mu=1.475e9, F=6e8, k=9.86e-14, muf=1e-3, h=1.0)


def terzaghi_exact(y, t, n=400):
    lam, mu, k, muf, h, F = (TZ[s] for s in ("lam", "mu", "k", "muf", "h", "F"))
    cv = k * (lam + 2 * mu) / muf
    m = 2 * np.arange(1, n + 1) - 1
    tt = cv * t / h**2
    e = np.exp(-m**2 * np.pi**2 * tt / 4)
    sign = (-1.0) ** (np.arange(n))
    p = 4 * F / np.pi * np.sum((sign / m * e)[None] * np.cos(m[None] * np.pi * y[:, None] / (2 * h)), axis=1)
    U = 1 - 8 / np.pi**2 * np.sum(e / m**2)
    return p, U


def terzaghi(nx, ny, nsteps, times=(0.15, 0.3), *, k=None, stabilization=True, start="undrained", seed=2):
    lam, mu, F, muf, h = (TZ[s] for s in ("lam", "mu", "F", "muf", "h"))
    k = TZ["k"] if k is None else k
    box = (0.0, 0.0, h * nx / ny, h)
    g = rectangle_triangles(nx, ny, box=box, perturbation=0.2, pattern="delaunay", seed=seed)
    nc, nf = g.num_cells, g.num_faces
    left, right, bot, top = box_sides(g, box)
    side = left | right
    bcu = VectorBC.from_faces(g, rollers=side, dirichlet=bot & ~side, neumann=top & ~side)
    load = np.zeros((nf, 2))
    load[top & ~side, 1] = -F * g.face_areas[top & ~side]  # force from outside, pushing down
    gu = load.ravel()
    bcp = ScalarBC.from_faces(g, dirichlet_faces=np.flatnonzero(top), neumann_faces=np.flatnonzero(bot | side))
    d = biot(g, isotropic_stiffness(mu, lam, nc), 1.0, bcu)
    fl = mpfa(g, k / muf, bcp)
    if start == "undrained":  # the exact undrained state: u = 0, p = F (storage 0, alpha 1)
        u, p, gprev = np.zeros(2 * nc), np.full(nc, F), gu
    else:  # from rest, load applied in the first step
        u, p, gprev = np.zeros(2 * nc), np.zeros(nc), np.zeros(2 * nf)
    out, t = [], 0.0
    for tend in times:
        st = LinearBiot(d, fl, dt=(tend - t) / nsteps, storage=0.0, stabilization=stabilization,
                        backend="scipy")
        for _ in range(nsteps):
            u, p = st.step(u, p, bc_u=gu, bc_u_prev=gprev, bc_p=np.zeros(nf))
            gprev = gu
        t = tend
        ub = d.boundary_displacement(u, gu, p)
        utop = np.sum(ub[top, 1] * g.face_areas[top]) / np.sum(g.face_areas[top])
        out.append(dict(t=t, p=p, u=u, U=-utop * (lam + 2 * mu) / (h * F)))
    return g, out


def test_terzaghi():
    print("\n[Terzaghi] relative L2 pressure error and degree of consolidation U")
    errs = []
    for nx, ny, ns in [(2, 10, 5), (4, 20, 10), (8, 40, 20)]:
        g, out = terzaghi(nx, ny, ns)
        row = []
        for o in out:
            pe, Ue = terzaghi_exact(g.cell_centers[:, 1], o["t"])
            V = g.cell_volumes
            ep = np.sqrt(np.sum(V * (o["p"] - pe) ** 2) / np.sum(V * pe**2))
            row.append((ep, o["U"], Ue))
            print(f"  h = {1 / ny:.4f}, dt = {0.15 / ns:.4f}: t = {o['t']}: "
                  f"p err {ep:.3e}, U = {o['U']:.4f} (exact {Ue:.4f})")
        errs.append(row)
    # first order in (h, dt) together; U within 1 % at the finest level
    for i in range(2):
        e = [r[i][0] for r in errs]
        assert np.all(rates(e) > 0.8)
        assert errs[-1][i][0] < 0.01
        assert abs(errs[-1][i][1] - errs[-1][i][2]) < 0.01 * errs[-1][i][2]
    assert abs(terzaghi_exact(np.zeros(1), 0.15)[1] - 0.294) < 1e-3
    assert abs(terzaghi_exact(np.zeros(1), 0.3)[1] - 0.416) < 1e-3


# ------------------------------------------------------------------ 1c Mandel
def test_mandel():
    nu, B, nuu, cf, _ = mandel_constants()
    assert abs(nu - 0.2) < 1e-12 and abs(B - 0.8333) < 1e-4 and abs(nuu - 0.44) < 1e-4 and abs(cf - 0.4653) < 1e-4
    p0, _ = mandel_exact(np.zeros(1), np.zeros(1), 0.0)
    assert abs(p0[0] - 2.40e6) < 1e3
    print("\n[Mandel] relative L2 errors at t = 50 s")
    for h, dt in [(2.0, 25.0), (1.0, 12.5)]:
        r = mandel(h, dt)
        ep, eu = r["p_error"], r["u_error"]
        print(f"  h = {h} m ({r['grid'].num_cells} cells), dt = {dt} s: p {ep:.3e}, u {eu:.3e}")
        if h == 2.0:
            assert ep < 0.05 and eu < 1e-3


# ------------------------------------------------------------------ 1d gravity column
GC = dict(D=100.0, W=20.0, lam=1.2e10, mu=0.8e10, alpha=0.8, rho_b=2500.0, rho_w=1000.0, g=9.81)


def gravity_column(levels=4):
    D, W = GC["D"], GC["W"]
    lam, mu, al, rb, rw, gr = (GC[s] for s in ("lam", "mu", "alpha", "rho_b", "rho_w", "g"))
    box = (0.0, -D, W, 0.0)
    grid = rectangle_triangles(2, 10, box=box, perturbation=0.2, pattern="delaunay", seed=5)
    res = []
    for lev in range(levels):
        if lev:
            grid = refine_uniform(grid)
        g = grid
        nc, nf = g.num_cells, g.num_faces
        left, right, bot, top = box_sides(g, box)
        side = left | right
        bc = VectorBC.from_faces(g, rollers=side, dirichlet=bot & ~side, neumann=top & ~side)
        d = biot(g, isotropic_stiffness(mu, lam, nc), al, bc)
        p = rw * gr * (-g.cell_centers[:, 1])  # hydrostatic, atmospheric at the surface
        body = np.zeros((nc, 2))
        body[:, 1] = -rb * gr * g.cell_volumes  # bulk weight, integrated per cell
        div2 = g.divergence(dim=2)
        u = solve(div2 @ d.stress, -div2 @ (d.grad_p @ p) - body.ravel(), backend="scipy")
        uy = (rb - al * rw) * gr / (2 * (lam + 2 * mu)) * (g.cell_centers[:, 1] ** 2 - D**2)
        V = g.cell_volumes
        err = np.sqrt(np.sum(V * ((u[1::2] - uy) ** 2 + u[0::2] ** 2)) / np.sum(V * uy**2))
        T = d.traction(u, np.zeros(2 * nf), p).reshape(-1, 2)
        reaction = T[bot, 1].sum()
        weight = rb * gr * D * W
        res.append((nc, err, reaction, weight))
    return res


def test_gravity_column():
    res = gravity_column()
    print("\n[gravity column] cells, rel L2 u error, bottom reaction / weight - 1")
    for nc, err, reac, w in res:
        print(f"  {nc:6d}  {err:.3e}  {reac / w - 1:+.2e}")
    r = rates([e for _, e, _, _ in res])
    print(f"  rates {np.round(r, 3)}")
    assert np.all(r > 1.8)
    for _, _, reac, w in res:
        assert abs(reac - w) < 1e-12 * w


# ------------------------------------------------------------------ consistency term
@pytest.mark.parametrize("seed", [2, 3])
def test_consistency_term_prevents_oscillations(seed):
    """Terzaghi loading from rest with k tiny and dt tiny: the first step is (almost) undrained.

    Exact: 0 <= p <= F everywhere (p ~ F except in a layer of width sqrt(c_v dt) << h at the top).
    With the consistency term the discrete pressure satisfies the bound and is smooth;
    without it the pressure oscillates far outside [0, F].
    """
    F = TZ["F"]
    res = {}
    for stab in (True, False):
        g, out = terzaghi(4, 20, 1, times=(1e-6,), k=1e-20, stabilization=stab, start="rest", seed=seed)
        p = out[0]["p"] / F
        layer = np.floor(g.cell_centers[:, 1] * 20).astype(int)
        spread = max(np.ptp(p[layer == j]) for j in range(20))
        res[stab] = (p.min(), p.max(), spread)
        print(f"\n[consistency, {'with' if stab else 'without'} term] p/F in [{p.min():+.4f}, {p.max():+.4f}], "
              f"max spread within a layer {spread:.2e}")
    lo, hi, spread = res[True]
    assert lo >= -1e-8 and hi <= 1 + 1e-6 and spread < 1e-4
    lo, hi, spread = res[False]
    assert lo < -0.1 or hi > 1.1
    assert spread > 0.1


def test_consistency_term_is_harmless_when_resolved():
    """At Terzaghi's parameters the term changes the pressure by far less than the error."""
    g, with_ = terzaghi(4, 20, 10, times=(0.15,))
    _, without = terzaghi(4, 20, 10, times=(0.15,), stabilization=False)
    pe, _ = terzaghi_exact(g.cell_centers[:, 1], 0.15)
    V = g.cell_volumes
    nrm = np.sqrt(np.sum(V * pe**2))
    diff = np.sqrt(np.sum(V * (with_[0]["p"] - without[0]["p"]) ** 2)) / nrm
    err = np.sqrt(np.sum(V * (with_[0]["p"] - pe) ** 2)) / nrm
    print(f"\n[consistency, resolved] rel. difference with/without term {diff:.2e}, error {err:.2e}")
    assert diff < 0.2 * err
