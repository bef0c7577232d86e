"""Geomechanical loads and boundary data from a scene (paper eqs. (4m)–(4p); DESIGN §7).

Depth is ``-y`` (y points up, the surface is y = 0). Decisions (see ``docs/model.md``):

* the lithostatic vertical stress uses the **bulk density** ``rho_b = phi_ref rho_f + (1 -
  phi_ref) rho_s`` from the surface: ``syy = rho_b g y``; the horizontal stress of that part is
  ``horizontal_stress_ratio * syy``; ``loads.stress`` is added everywhere. The momentum balance
  uses the same ``rho_b`` for the body force, so the boundary tractions and the weight balance
  exactly (the rigid-mode multipliers stay at zero);
* the hydrostatic pressure is ``p = 0`` at ``y = hydrostatic_datum`` with ``dp/dy = -rho(p) g``
  (exact for the compressible density law; with the thermal effect rho(p, T0(y)) at the geotherm);
* all stresses are total stresses (tension positive).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..constitutive.fluid import Fluid, hydrostatic_pressure
from ..discretization.bc import ScalarBC
from ..discretization.mechanics_bc import VectorBC
from ..grids.mdgrid import FRACTURE_WALL, SIDE_NAMES, MixedDimensionalGrid
from ..scene import Scene
from .mechanics import mechanics_bc


def bulk_density(scene: Scene) -> float:
    """rho_b = phi_ref rho_f + (1 - phi_ref) rho_s (paper eq. (4e) at the reference porosity)."""
    phi = scene.rock.porosity
    return phi * scene.fluid.density + (1.0 - phi) * scene.rock.density


def gravity_vector(scene: Scene) -> np.ndarray:
    return np.array([0.0, -scene.loads.gravity]) if scene.effects.gravity else np.zeros(2)


def background_stress(scene: Scene, y: np.ndarray) -> np.ndarray:
    """Total background stress (n, 3) = (sxx, syy, sxy) at elevations ``y``."""
    loads = scene.loads
    s = np.tile(np.asarray(loads.stress, dtype=float), (np.size(y), 1))
    if loads.lithostatic:
        syy = bulk_density(scene) * loads.gravity * np.asarray(y, dtype=float)
        s[:, 1] += syy
        s[:, 0] += loads.horizontal_stress_ratio * syy
    return s


def fluid_model(scene: Scene) -> Fluid:
    c = scene.fluid.compressibility if scene.effects.fluid_compressibility else 0.0
    return Fluid(density_ref=scene.fluid.density, compressibility=c, pressure_ref=0.0,
                 viscosity=scene.fluid.viscosity)


def hydrostatic(scene: Scene, points: np.ndarray) -> np.ndarray:
    """Hydrostatic pressure at ``points`` (zero where ``loads.hydrostatic`` is off)."""
    pts = np.asarray(points, dtype=float).reshape(-1, 2)
    if not scene.loads.hydrostatic:
        return np.zeros(pts.shape[0])
    if scene.effects.thermal and scene.effects.gravity:  # the column at the geotherm: rho(p, T0(y))
        from ..constitutive.thermal import hydrostatic_pressure_geotherm

        f, ld = fluid_model(scene), scene.loads
        return hydrostatic_pressure_geotherm(pts[:, 1], ld.hydrostatic_datum, ld.gravity, f.density_ref,
                                             f.compressibility, scene.fluid.thermal_expansion,
                                             ld.geothermal_gradient, ld.surface_temperature, ld.surface_temperature)
    g = np.array([0.0, -scene.loads.gravity])
    return hydrostatic_pressure(pts, fluid_model(scene), g, (0.0, scene.loads.hydrostatic_datum), 0.0)


@dataclass(frozen=True, eq=False)
class MechanicsLoads:
    bc: VectorBC  # types and basis (walls Dirichlet)
    values: np.ndarray  # (2 Nf,) interleaved data in the face basis
    body_force: np.ndarray | None  # (2 Nc,) cell-integrated, N/m


def mechanics_loads(scene: Scene, mdg: MixedDimensionalGrid) -> MechanicsLoads:
    """Boundary types and data per side, and the weight of the rock (DESIGN §7 [boundary])."""
    g = mdg.matrix
    kinds = {s: scene.boundary.side(s).mechanics for s in SIDE_NAMES}
    bc = mechanics_bc(mdg, {s: ("fixed" if k.kind == "displacement" else k.kind) for s, k in kinds.items()})
    vals = np.zeros((g.num_faces, 2))
    for side, k in kinds.items():
        faces = mdg.side_faces(side)
        if k.kind == "traction":
            if k.value is None:
                s = background_stress(scene, g.face_centers[faces, 1])
                n = g.face_normals[faces]
                vals[faces, 0] = s[:, 0] * n[:, 0] + s[:, 2] * n[:, 1]
                vals[faces, 1] = s[:, 2] * n[:, 0] + s[:, 1] * n[:, 1]
            else:
                vals[faces] = np.asarray(k.value)[None, :] * g.face_areas[faces, None]
        elif k.kind == "displacement":
            vals[faces] = np.asarray(k.value)[None, :]
        # rollers: (u.n, F.t) = (0, 0); fixed: 0
    body = None
    if scene.effects.gravity:
        body = np.zeros((g.num_cells, 2))
        body[:, 1] = -bulk_density(scene) * scene.loads.gravity * g.cell_volumes
        body = body.ravel()
    vals[mdg.face_side == FRACTURE_WALL] = 0.0
    return MechanicsLoads(bc=bc, values=vals.ravel(), body_force=body)


def flow_bc(scene: Scene, mdg: MixedDimensionalGrid) -> ScalarBC:
    """Dirichlet/Neumann per side: 'pressure' (hydrostatic or constant), 'no_flow', or 'flux'
    (inflow velocity u: the Neumann data of the flow is the face-integrated Darcy flux without
    the mobility, outward, so ``-mu u |f|`` with mu = fluid.viscosity)."""
    g = mdg.matrix
    dirichlet = np.zeros(g.num_faces, dtype=bool)
    values = np.zeros(g.num_faces)
    for side in SIDE_NAMES:
        k = scene.boundary.side(side).flow
        faces = mdg.side_faces(side)
        if k.kind == "pressure":
            dirichlet[faces] = True
            values[faces] = hydrostatic(scene, g.face_centers[faces]) if k.value is None else k.value
        elif k.kind == "flux":
            values[faces] = -scene.fluid.viscosity * float(k.value) * g.face_areas[faces]
    walls = mdg.face_side == FRACTURE_WALL
    neumann = g.boundary_faces & ~dirichlet
    return ScalarBC(dirichlet=dirichlet & ~walls, values=values, neumann=neumann)


def fracture_boundary_pressure(scene: Scene, mdg: MixedDimensionalGrid, nodes: np.ndarray) -> np.ndarray:
    """Dirichlet pressure of fracture ends on the outer boundary: the flow condition of the side
    each end lies on (``{ pressure = p }``: p; ``"pressure"``: hydrostatic at the end), as the
    matrix faces of that side get it. An end in a corner takes the first Dirichlet side in
    left, right, bottom, top order."""
    pts = mdg.fracture.nodes[np.asarray(nodes, dtype=int)].reshape(-1, 2)
    out = hydrostatic(scene, pts)
    x0, y0, x1, y1 = mdg.box
    tol = 1e-9 * max(x1 - x0, y1 - y0)
    on = {"left": np.abs(pts[:, 0] - x0) <= tol, "right": np.abs(pts[:, 0] - x1) <= tol,
          "bottom": np.abs(pts[:, 1] - y0) <= tol, "top": np.abs(pts[:, 1] - y1) <= tol}
    done = np.zeros(pts.shape[0], dtype=bool)
    for side in SIDE_NAMES:
        k = scene.boundary.side(side).flow
        if k.kind != "pressure":
            continue
        m = on[side] & ~done
        if k.value is not None:
            out[m] = k.value
        done |= m
    return out
