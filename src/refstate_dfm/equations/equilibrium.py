"""Can the blocks be held? A necessary condition of static equilibrium for each matrix block.

A block (``mdg.cell_block``: matrix cells connected without crossing a fracture) whose outer
boundary is all traction (no displacement or roller component: no unknown support) is in
equilibrium only if the contact tractions on its fracture walls balance the given loads on it:

    sum_walls [-s |m| (t_char R^T lambda - p_f n)] + sum_outer faces F_N + sum_cells b |K| = 0,

the momentum balance (4e) summed over the block's cells (interior faces cancel), with every
contact traction admissible: lambda_n <= 0 (no tension) and |lambda_t| <= mu (-lambda_n)
(Coulomb). Whether such tractions exist is a small linear feasibility problem per block
(:func:`scipy.optimize.linprog`). If none exists the block slides (or is pushed apart) without
bound whatever the discretization does: the initializer stops with ``no_equilibrium`` naming the
block and the polylines that bound it, instead of spending its step cuts. Only the force
balance is required (not the moment balance, which MPSA-W's weak symmetry satisfies only up to
the discretization defect), so the condition is necessary, not sufficient: a feasible block
may still have no equilibrium, an infeasible one never has.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import linprog

from ..grids.mdgrid import FRACTURE_WALL


@dataclass(frozen=True)
class BlockObstruction:
    """A block that no admissible contact traction can hold."""

    block: int
    polylines: tuple[int, ...]  # the fracture polylines bounding it
    cells: np.ndarray  # fracture cells on its walls
    net_load: np.ndarray  # (2,) the given loads on it (N per unit depth, global x, y)
    friction: float  # the largest friction coefficient on its walls

    def describe(self) -> str:
        f = self.net_load
        return (f"block {self.block} (bounded by polylines {list(self.polylines)[:10]}, fracture cells "
                f"{self.cells[:10].tolist()}{' ...' if self.cells.size > 10 else ''}) cannot be held: no contact "
                f"tractions with friction <= {self.friction:g} balance its load ({f[0]:.3g}, {f[1]:.3g}) N/m")


def block_obstructions(model, params=None, p_f: np.ndarray | None = None) -> list[BlockObstruction]:
    """The blocks of ``model`` that cannot be in equilibrium under its full loads (module
    docstring); ``p_f`` the fracture pressure on the walls (default: none, or the hydrostatic
    one with flow). Empty without mechanics, contact or fractures."""
    if not (model.mech and model.contact and model.has_fractures):
        return []
    p = model.params if params is None else params
    mdg, loads = model.mdg, model.mech_loads
    g, itf, fr = mdg.matrix, mdg.interface, mdg.fracture
    ops = model.operators["mechanics"]
    block = mdg.cell_block
    outer = np.flatnonzero((mdg.face_side >= 0) & (mdg.face_side < FRACTURE_WALL))
    outer_block = block[g.face_cells[outer, 0]]
    supported = np.unique(outer_block[np.asarray(loads.bc.dirichlet)[outer].any(axis=1)])
    basis = loads.bc.full_basis()[outer]  # rows: the face components
    vals = loads.values.reshape(-1, 2)[outer]
    force_out = np.einsum("fkd,fk->fd", basis, vals)  # global force per outer face
    body = np.zeros((g.num_cells, 2)) if loads.body_force is None else loads.body_force.reshape(-1, 2)
    mu = np.broadcast_to(np.asarray(p.friction if "friction" in model.effects else 0.0, dtype=float),
                         (fr.num_cells,))
    if p_f is None:
        p_f = model.hydrostatic_state().get("p_f", np.zeros(fr.num_cells)) if model.flow else np.zeros(fr.num_cells)
    wall_pressure = -(ops.pressure_to_mortar @ np.asarray(p_f, dtype=float)).reshape(-1, 2)  # -P p_f per mortar
    c2m = ops.contact_to_mortar.tocsr()
    out = []
    for b in range(mdg.num_blocks):
        if b in supported:
            continue
        mortars = np.flatnonzero(block[itf.matrix_cell] == b)
        if mortars.size == 0:
            continue  # no fracture walls: the outer tractions alone (balanced by the rigid modes)
        parts = (force_out[outer_block == b], body[block == b], wall_pressure[mortars])
        load = sum(x.sum(axis=0) for x in parts)
        # the sum of the loads' sizes: a balance to 1e-8 of it is a balance (the loads are summed
        # in floating point; a block without through-going walls is balanced to round-off)
        size = sum(float(np.abs(x).sum()) for x in parts)
        cells = np.unique(itf.fracture_cell[mortars])
        rows = np.concatenate([2 * mortars, 2 * mortars + 1])
        # wall force (x, y) summed over the block's mortars as a function of lambda (t, n) of its cells
        a = c2m[rows][:, np.concatenate([2 * cells, 2 * cells + 1])].toarray() * p.t_char
        a_eq = np.vstack([a[: mortars.size].sum(axis=0), a[mortars.size:].sum(axis=0)])
        k = cells.size
        # variables (lambda_t for the k cells, then lambda_n): |lambda_t| <= -mu lambda_n, lambda_n <= 0
        m_k = mu[cells]
        eye = np.eye(k)
        scale = max(size, float(np.abs(a_eq).max()), 1e-300)
        tol = 1e-8 * size / scale
        a_ub = np.vstack([np.block([[eye, eye * m_k], [-eye, eye * m_k]]), a_eq / scale, -a_eq / scale])
        b_ub = np.concatenate([np.zeros(2 * k), -load / scale + tol, load / scale + tol])
        res = linprog(np.zeros(2 * k), A_ub=a_ub, b_ub=b_ub, bounds=[(None, None)] * k + [(None, 0.0)] * k,
                      method="highs")
        if res.status == 2:  # infeasible
            out.append(BlockObstruction(b, tuple(int(x) for x in np.unique(fr.polyline[cells])), cells, load,
                                        float(m_k.max()) if k else 0.0))
    return out
