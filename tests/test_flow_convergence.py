"""VERIFICATION 1a, pure flow: -div(K grad p) = f, p = x(1-x) sin(2 pi y) on the unit square.

Dirichlet data = exact p at boundary face centres; cell source = exact integral of f (7-point
degree-5 rule); errors: volume-weighted relative L2 of cell pressures against p(x_K), and
face-area-weighted relative L2 of face fluxes (as flux densities) against the exact face
integrals (4-point Gauss). Rates between consecutive levels (h halved).

Expected (and measured, see docs/flow_discretization.md):
* pressure: 2 on every mesh family;
* flux on smooth unstructured meshes (gmsh frontal-Delaunay): 1.5. The interior flux
  superconverges (about 2), a layer of width h along the Dirichlet boundary, where the boundary
  continuity point (face midpoint, eta = 0) differs from the interior one (eta = 1/3), has an
  O(h) flux error and gives O(h^1.5) globally. Asserted >= 1.5 on the finest pair of levels
  (measured 1.53 and 1.54; the gmsh meshes are deterministic).
* flux on *rough* meshes (nodes randomly perturbed by 0.2 h, independently on every level):
  1.0. This is the known first-order flux convergence of MPFA on h-perturbed grids (Klausen &
  Winther 2006; Wheeler & Yotov 2006: second order for edge fluxes only on sufficiently regular
  grids). Asserted > 1.0 (measured 1.05-1.10); the pressure rate stays 2.
"""
from __future__ import annotations

import numpy as np
import pytest
import sympy as sp

from manufactured import FlowSolution, X, Y, mesh_size, observed_rates, relative_l2_cells, relative_l2_faces
from refstate_dfm.discretization.bc import ScalarBC
from refstate_dfm.discretization.mpfa import mpfa
from refstate_dfm.discretization.tpfa import tpfa
from refstate_dfm.grids.grid import Grid
from refstate_dfm.grids.structured import rectangle_triangles
from refstate_dfm.solvers.linear import solve

P_EXACT = X * (1 - X) * sp.sin(2 * sp.pi * Y)
PERMEABILITIES = {"K=I": np.eye(2), "K-full": np.array([[2.0, 0.5], [0.5, 1.0]])}
LEVELS = (8, 16, 32, 64)


def delaunay_levels():
    return [rectangle_triangles(n, n, perturbation=0.2, pattern="delaunay", seed=n) for n in LEVELS]


def gmsh_levels():
    from refstate_dfm.geometry.cleanup import Network
    from refstate_dfm.geometry.mesher import mesh_network

    out = []
    for n in LEVELS:
        tm = mesh_network(Network.empty(), (0.0, 0.0, 1.0, 1.0), 1.0 / n, 1.0 / n)
        out.append(Grid.from_cells(tm.points, tm.triangles))
    return out


MESHES = {"delaunay-perturbed": delaunay_levels, "gmsh": gmsh_levels}
FLUX_RATE = {"delaunay-perturbed": 1.0, "gmsh": 1.5}


def convergence(grids, K, method=mpfa):
    sol = FlowSolution.create(P_EXACT, K)
    rows = []
    for g in grids:
        vals = np.where(g.boundary_faces, sol.face_pressure(g), 0.0)
        d = method(g, K, ScalarBC.all_dirichlet(g, vals))
        a, b = d.steady_system(g.divergence(), vals, sol.cell_source(g))
        p = solve(a, b, backend="scipy")
        q = d.face_flux(p, vals)
        rows.append((g.num_cells, mesh_size(g), relative_l2_cells(g, p, sol.cell_pressure(g)),
                     relative_l2_faces(g, q, sol.face_flux(g)),
                     np.abs(g.divergence() @ q - sol.cell_source(g)).max()))
    n, h, ep, eq, cons = map(np.array, zip(*rows))
    return n, h, ep, eq, cons


def print_table(title, n, h, ep, eq):
    rp, rq = observed_rates(h, ep), observed_rates(h, eq)
    print(f"\n[{title}]")
    print(f"  {'cells':>7} {'h':>9} {'err p':>10} {'rate':>5} {'err flux':>10} {'rate':>5}")
    for i in range(len(n)):
        a = f"{rp[i - 1]:5.2f}" if i else "    -"
        b = f"{rq[i - 1]:5.2f}" if i else "    -"
        print(f"  {n[i]:7d} {h[i]:9.2e} {ep[i]:10.3e} {a} {eq[i]:10.3e} {b}")
    return rp, rq


@pytest.mark.parametrize("kname", list(PERMEABILITIES))
@pytest.mark.parametrize("mesh", list(MESHES))
def test_mpfa_convergence(mesh, kname):
    grids = MESHES[mesh]()
    n, h, ep, eq, cons = convergence(grids, PERMEABILITIES[kname])
    rp, rq = print_table(f"MPFA {mesh} {kname}", n, h, ep, eq)
    assert np.all(rp > 1.0) and np.all(rq > 1.0)  # VERIFICATION: every rate exceeds 1
    assert rp[-1] >= 1.8 and rp[-2] >= 1.8
    assert rq[-1] >= FLUX_RATE[mesh]
    assert np.all(np.diff(ep) < 0) and np.all(np.diff(eq) < 0)
    assert cons.max() < 1e-11  # local conservation in every solved problem


def test_tpfa_does_not_converge_on_unstructured_triangles():
    """Documented: TPFA is inconsistent on non-K-orthogonal triangles (errors stagnate)."""
    grids = delaunay_levels()
    n, h, ep, eq, _ = convergence(grids, np.eye(2), method=tpfa)
    rp, rq = print_table("TPFA delaunay-perturbed K=I (inconsistent)", n, h, ep, eq)
    assert eq[-1] > 0.05 and ep[-1] > 0.05
