"""A small flow-only mixed-dimensional model: unknowns {p, p_f, v_m}, three equations, Newton.

The prototype of the later assembler: the residual is a pure function of the unknowns and the
previous state, built from the residual functions of :mod:`refstate_dfm.equations.flow`; the
unknowns and equations are named blocks (:class:`~refstate_dfm.equations.dofs.DofMap`) stacked
by :func:`~refstate_dfm.equations.dofs.stack`; :func:`~refstate_dfm.solvers.newton.newton`
solves it. Parameters that the flow-only setting keeps fixed (porosity, apertures) are plain
arrays here; in the coupled model they are AdArrays of the displacement unknowns.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sps

from refstate_dfm.ad import AdArray
from refstate_dfm.constitutive.fluid import Fluid
from refstate_dfm.equations import flow
from refstate_dfm.equations.dofs import DofMap, stack
from refstate_dfm.solvers.newton import NewtonOptions, NewtonResult, newton


@dataclass
class FlowModel:
    """Flow in matrix and fractures with fixed porosity and hydraulic aperture.

    ``porosity`` per matrix cell (or scalar), ``aperture`` the hydraulic aperture per fracture
    cell (or scalar), ``kappa_perp`` the normal permeability, ``dt`` the time step (``inf``:
    steady), ``transmissivity`` overrides the cubic law when given, ``source`` /
    ``fracture_source`` in kg/s per cell, ``bc_values`` / ``fracture_bc_values`` override the
    boundary data stored in ``ops``. ``pressure_scale`` and ``flux_scale`` set the size of a
    unit increment for the convergence test (scaled increments) and the residual scaling.
    """

    ops: flow.FlowOperators
    fluid: Fluid
    porosity: np.ndarray | float = 0.1
    aperture: np.ndarray | float = 1e-3
    kappa_perp: np.ndarray | float = 1.0
    dt: float = np.inf
    transmissivity: np.ndarray | None = None
    source: np.ndarray | None = None
    fracture_source: np.ndarray | None = None
    bc_values: np.ndarray | None = None
    fracture_bc_values: np.ndarray | None = None
    pressure_scale: float = 1.0
    flux_scale: float | None = None
    unknowns: DofMap = field(init=False)
    equations: DofMap = field(init=False)

    def __post_init__(self) -> None:
        nc, nfc, nm = self.ops.num_cells, self.ops.num_fracture_cells, self.ops.num_mortar_cells
        self.porosity = np.broadcast_to(np.asarray(self.porosity, dtype=float), (nc,)).copy()
        self.aperture = np.broadcast_to(np.asarray(self.aperture, dtype=float), (nfc,)).copy()
        self.unknowns = DofMap.from_dict({"p": nc, "p_f": nfc, "v_m": nm})
        self.equations = DofMap.from_dict({"matrix_mass": nc, "fracture_mass": nfc, "interface_flux": nm})

    # ------------------------------------------------------------------ residual
    def residual_terms(self, x: dict[str, AdArray | np.ndarray], prev: dict[str, np.ndarray]) -> dict:
        """The three residual blocks at unknowns ``x`` with previous state ``prev``."""
        ops, fl = self.ops, self.fluid
        p, p_f, v_m = x["p"], x["p_f"], x["v_m"]
        return {
            "matrix_mass": flow.matrix_mass(
                ops, fl, p, prev["p"], v_m, p_f, self.porosity, self.porosity, self.dt,
                bc_values=self.bc_values, source=self.source),
            "fracture_mass": flow.fracture_mass(
                ops, fl, p_f, prev["p_f"], self.aperture, self.aperture, v_m, p, self.dt,
                transmissivity=self.transmissivity, fracture_bc_values=self.fracture_bc_values,
                source=self.fracture_source),
            "interface_flux": flow.interface_flux(
                ops, fl, v_m, p, p_f, self.aperture, self.kappa_perp, bc_values=self.bc_values),
        }

    def assemble(self, x: np.ndarray, x_prev: np.ndarray):
        """(residual, Jacobian) of the stacked equations at the flat vector ``x``."""
        terms = self.residual_terms(self.unknowns.ad_variables(x), self.unknowns.split(x_prev))
        return stack(terms, self.equations, self.unknowns)

    # ------------------------------------------------------------------ scaling and solve
    def increment_scale(self) -> np.ndarray:
        q = self.flux_scale if self.flux_scale is not None else self.pressure_scale
        return self.unknowns.join({"p": np.full(self.unknowns.size("p"), 1 / self.pressure_scale),
                                   "p_f": np.full(self.unknowns.size("p_f"), 1 / self.pressure_scale),
                                   "v_m": np.full(self.unknowns.size("v_m"), 1 / q)})

    def residual_scale(self, jac) -> np.ndarray:
        """1 / (|J| · characteristic unknowns): each row relative to the size of its terms."""
        xchar = 1.0 / self.increment_scale()
        size = abs(jac) @ xchar
        return 1.0 / np.where(size > 0, size, 1.0)

    def solve(self, x0: np.ndarray, x_prev: np.ndarray | None = None,
              options: NewtonOptions = NewtonOptions(line_search=False, linear_solver="scipy")) -> NewtonResult:
        """Newton from ``x0``; rows are scaled once (at ``x0``) by :meth:`residual_scale`.

        The scaled system ``(D r, D J)`` has the same Newton steps but a far better conditioned
        LU (mass rows in kg/s, interface rows in flux units otherwise differ by many decades).
        """
        x_prev = x0 if x_prev is None else x_prev
        _, jac0 = self.assemble(x0, x_prev)
        D = sps.diags(self.residual_scale(jac0))

        def fun(x):
            r, jac = self.assemble(x, x_prev)
            return D @ r, (D @ jac).tocsr()

        return newton(fun, x0, options, increment_scale=self.increment_scale(), describe=self.describe)

    def describe(self, idx: np.ndarray) -> str:
        return self.equations.describe(idx)

    # ------------------------------------------------------------------ diagnostics
    def fluxes(self, x: np.ndarray) -> dict[str, np.ndarray]:
        """Volumetric and mass fluxes at ``x`` (plain arrays)."""
        s = self.unknowns.split(x)
        ops, fl = self.ops, self.fluid
        T = flow.fracture_transmissivity(self.aperture) if self.transmissivity is None else self.transmissivity
        kw = dict(bc_values=self.bc_values)
        return {
            "matrix": flow.matrix_darcy_flux(ops, fl, s["p"], s["v_m"], **kw),
            "matrix_mass": flow.matrix_mass_flux(ops, fl, s["p"], s["v_m"], s["p_f"], **kw),
            "fracture": flow.fracture_darcy_flux(ops, fl, s["p_f"], T, fracture_bc_values=self.fracture_bc_values),
            "fracture_mass": flow.fracture_mass_flux(ops, fl, s["p_f"], T,
                                                     fracture_bc_values=self.fracture_bc_values),
            "interface": s["v_m"],
            "interface_mass": flow.interface_mass_flux(ops, fl, s["v_m"], s["p"], s["p_f"]),
            "trace": flow.matrix_pressure_trace(ops, fl, s["p"], s["v_m"], **kw),
        }
