"""Mixed-dimensional flow on given operators with fixed porosity and aperture, built from the effect.

:class:`FlowProblem` is the model of the effect ``flow`` alone (``equations/flow.py``, the same
effect object :class:`refstate_dfm.model.Model` assembles) for problems whose data are not a
scene's: the flow verification cases (``tests/test_fracture_flow.py``: linear flow along a
conductive fracture, a manufactured mixed-dimensional solution, the '+' intersection,
hydrostatic balance, mass conservation). The operators are given
(:func:`~refstate_dfm.equations.flow.build_flow_operators`), as are the fluid, the boundary data
and the sources. It follows :class:`~refstate_dfm.equations.contact_mechanics.ContactMechanics`:
the problem sets what the effect reads (``operators["flow"]``, ``fluid``, ``flow_bc``,
``fracture_bc``, ``laws``, ``params``) and calls ``Flow.attach``; the residual is the effect's.

What the flow-only setting keeps fixed comes through the effect's quantities and laws, nothing
is recomputed here:

* porosity: without mechanics (no ``volumetric`` quantity) and with 1/M = 0 the porosity law
  (3c) gives phi = phi0, and phi0 is the ``"given"`` reference-porosity law of
  ``Parameters.porosity`` = ``porosity`` (per matrix cell);
* aperture: without mechanics a_mech = a_mech,0 (2a); with a_mech,0 = 0 the hydraulic-aperture
  law (2c) gives a_hydr = a_res, so ``Parameters.residual_aperture`` = ``aperture`` (per fracture
  cell) is the hydraulic aperture of the problem;
* a ``transmissivity`` override T (per fracture cell) selects the ``"constant"`` permeability
  law with kappa_f = T / a_hydr (``Parameters.permeability``), so a_hydr kappa_f = T; otherwise
  the cubic law gives T = a_hydr^3 / 12.

Unknowns are the values themselves (the reference X0 = 0): ``p`` (matrix cells), ``p_f``
(fracture cells), ``v_m`` (interface cells), the effect's declarations; blocks on cells the grid
lacks are kept with size 0. Newton works on increments scaled by ``pressure_scale`` (pressures)
and ``flux_scale`` (interface fluxes) with rows scaled once at the start point.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sps

from ..ad import AdArray
from ..constitutive.fluid import Fluid
from ..constitutive.laws import LawSet
from ..constitutive.reference import ReferenceState
from ..discretization.bc import ScalarBC
from ..solvers.newton import NewtonOptions, NewtonResult, newton
from . import effects as fx
from . import flow
from .dofs import DofMap, stack
from .flow import FLOW, FlowOperators
from .parameters import Parameters

__all__ = ["FlowProblem"]


@dataclass(eq=False)
class FlowProblem:
    """Flow in matrix and fractures with fixed porosity and hydraulic aperture (module docstring).

    ``porosity`` per matrix cell (or scalar), ``aperture`` the hydraulic aperture per fracture
    cell (or scalar), ``kappa_perp`` the normal permeability (scalar, per fracture cell or per
    mortar cell), ``dt`` the time step (``inf``: steady), ``transmissivity`` overrides the cubic
    law when given (per fracture cell or scalar), ``source`` / ``fracture_source`` in kg/s per
    cell, ``bc_values`` / ``fracture_bc_values`` override the boundary data stored in ``ops``.
    ``pressure_scale`` and ``flux_scale`` set the size of a unit increment for the convergence
    test (scaled increments) and the residual scaling.
    """

    ops: FlowOperators
    fluid: Fluid
    porosity: np.ndarray | float = 0.1
    aperture: np.ndarray | float = 1e-3
    kappa_perp: np.ndarray | float = 1.0
    dt: float = np.inf
    transmissivity: np.ndarray | float | None = None
    source: np.ndarray | None = None
    fracture_source: np.ndarray | None = None
    bc_values: np.ndarray | None = None
    fracture_bc_values: np.ndarray | None = None
    pressure_scale: float = 1.0
    flux_scale: float | None = None
    unknowns: DofMap = field(init=False)
    equations: DofMap = field(init=False)

    def __post_init__(self) -> None:
        ops = self.ops
        self.mdg = ops.mdg
        nc, nfc = ops.num_cells, ops.num_fracture_cells
        self.has_fractures = nfc > 0
        self.porosity = np.broadcast_to(np.asarray(self.porosity, dtype=float), (nc,)).copy()
        self.aperture = np.broadcast_to(np.asarray(self.aperture, dtype=float), (nfc,)).copy()
        # what the flow effect reads from its model
        self.effects: tuple[str, ...] = (FLOW.name,)
        self.couplings: tuple[str, ...] = ()
        self.parts: list[fx.Effect] = [FLOW]
        self.operators: dict[str, object] = {"flow": ops}
        self.config: dict[str, object] = {}
        self.providers = fx.Providers()
        self.flow_bc: ScalarBC = ops.bc if self.bc_values is None else ops.bc.with_values(
            np.asarray(self.bc_values, dtype=float))
        self.fracture_bc = None if self.fracture_bc_values is None else np.asarray(self.fracture_bc_values,
                                                                                   dtype=float)
        if self.transmissivity is None:
            self.laws = LawSet.from_names({})
            permeability: np.ndarray | float = 0.0
        else:  # a_hydr kappa_f = T with the "constant" law kappa_f = T / a_hydr
            self.laws = LawSet.from_names({"fracture.permeability": "constant"})
            permeability = np.broadcast_to(np.asarray(self.transmissivity, dtype=float), (nfc,)) / self.aperture
        self.params = Parameters(
            friction=0.0, dilation_angle=0.0, residual_aperture=self.aperture, reference_aperture=0.0,
            normal_permeability=self.kappa_perp, biot_alpha=0.0, porosity=self.porosity,
            t_char=self.pressure_scale, c=1.0, permeability=permeability,
            matrix_source=self.source, fracture_source=self.fracture_source)
        FLOW.attach(self)
        ncell = {fx.MATRIX: nc, fx.FRACTURE: nfc, fx.INTERFACE: ops.num_mortar_cells}
        self.unknowns = DofMap.from_dict({v.name: v.components * ncell[v.where] for v in FLOW.unknowns})
        self.equations = DofMap.from_dict({v.name: v.components * ncell[v.where] for v in FLOW.equations})
        self._reference = ReferenceState(values=self.unknowns.zeros())

    # ------------------------------------------------------------------ what the effect asks
    def reference_porosity(self, ref: ReferenceState, p: Parameters | None = None) -> np.ndarray | float:
        """phi0 by the ``"given"`` law: the problem's porosity (``Parameters.porosity``)."""
        p = self.params if p is None else p
        return self.laws.reference_porosity(p.porosity)

    # ------------------------------------------------------------------ residual
    def evaluation(self, x: dict[str, AdArray | np.ndarray], prev: dict[str, np.ndarray],
                   jacobian: bool = True) -> fx.Evaluation:
        """The effect's evaluation at unknowns ``x`` with previous state ``prev`` (X0 = 0: the
        unknowns are their own increments)."""
        return fx.Evaluation(self, x, prev, x, prev, self._reference, self.dt, self.params, jacobian)

    def residual_terms(self, x: dict[str, AdArray | np.ndarray], prev: dict[str, np.ndarray]) -> dict:
        """The three residual blocks at unknowns ``x`` with previous state ``prev`` (the terms of
        the ``flow`` effect; a block on cells the grid lacks is empty)."""
        ev = self.evaluation(x, prev)
        FLOW.residual(ev)
        for name, size in zip(self.equations.names, self.equations.sizes):
            if name not in ev.eqs:
                if size:
                    raise RuntimeError(f"the flow effect added no term to the equation {name!r}")
                ev.eqs[name] = AdArray(np.zeros(0))
        return ev.eqs

    def assemble(self, x: np.ndarray, x_prev: np.ndarray) -> tuple[np.ndarray, sps.csr_matrix]:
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
    def fracture_transmissivity(self, ev: fx.Evaluation):
        """a_hydr kappa_f per fracture cell (eq. (4b)) of the laws the problem uses."""
        if not self.has_fractures:
            return np.zeros(0)
        return FLOW.transmissivity(ev)

    def fluxes(self, x: np.ndarray) -> dict[str, np.ndarray]:
        """Volumetric and mass fluxes at ``x`` (plain arrays)."""
        s = self.unknowns.split(x)
        ops, fl = self.ops, self.fluid
        T = self.fracture_transmissivity(self.evaluation(s, s, jacobian=False))
        kw = dict(bc_values=self.flow_bc.values)
        fb = dict(fracture_bc_values=self.fracture_bc)
        return {
            "matrix": flow.matrix_darcy_flux(ops, fl, s["p"], s["v_m"], **kw),
            "matrix_mass": flow.matrix_mass_flux(ops, fl, s["p"], s["v_m"], s["p_f"], **kw),
            "fracture": flow.fracture_darcy_flux(ops, fl, s["p_f"], T, **fb),
            "fracture_mass": flow.fracture_mass_flux(ops, fl, s["p_f"], T, **fb),
            "interface": s["v_m"],
            "interface_mass": flow.interface_mass_flux(ops, fl, s["v_m"], s["p"], s["p_f"]),
            "trace": flow.matrix_pressure_trace(ops, fl, s["p"], s["v_m"], **kw),
        }

    def fields(self, x: np.ndarray) -> dict[str, np.ndarray]:
        """The flow effect's output fields at ``x``: pressures, porosity, apertures, fracture
        permeability (as :meth:`refstate_dfm.model.Model.fields` reports them)."""
        s = {k: AdArray(v) for k, v in self.unknowns.split(x).items()}
        out: dict[str, np.ndarray] = {}
        FLOW.fields(self, self.evaluation(s, self.unknowns.split(x), jacobian=False), out)
        return out
