"""Effect ``thermal``: temperature in the matrix, the fractures and across the interface (THM).

Unknowns ``T`` (matrix cells, K), ``T_f`` (fracture cells, K) and ``w_m`` (interface cells: the
conductive heat flux from the matrix into the fracture, W per unit depth); equations
``matrix_energy``, ``fracture_energy`` and ``interface_heat_flux`` (``docs/thermal.md``):

* matrix, per cell (implicit Euler, W per unit depth)::

      ([C (T - T_ref) |K|] - [.]_prev) / dt + div(F_cond + F_adv) - c_f h (T_h - T_ref) = 0,

  C = phi rho_f(p, T) c_f + (1 - phi0) rho_s c_s
  (:func:`~refstate_dfm.constitutive.thermal.heat_capacity`, phi the porosity law (3c) of the
  flow; the solid part with the reference porosity phi0, so that the solid mass in a cell is
  constant and the energy does not depend on the choice of T_ref), ``F_cond`` the MPFA/TPFA
  conduction flux with the
  effective conductivity phi_ref k_f + (1 - phi_ref) k_s (walls: Neumann faces carrying w_m),
  ``F_adv = c_f F (T_upw - T_ref)`` with the flow's mass flux F (kg/s) and the upstream
  temperature (first order): interior faces the upstream cell; an outer face the boundary
  temperature on inflow through a ``temperature`` side, else the adjacent cell (fluid enters at
  the cell's temperature); the wall faces carry the interface exchange below;
* fracture, per cell::

      ([a_hydr rho_f c_f (T_f - T_ref) |c|] - [.]_prev) / dt + div_f(F_cond,f + F_adv,f)
          - sum_sides (w_m + c_f F_m (T_upw - T_ref)) - c_f h_f (T_h - T_ref) = 0,

  conduction along the fracture by TPFA with transmissivity a_hydr k_f (the fluid fills it),
  advection with the fracture mass flux, upwinded like the matrix; the fracture ends the flow
  keeps open (its Dirichlet nodes) exchange heat with a ``temperature`` side (conduction and
  inflow at the side's temperature) and are insulated otherwise;
* interface, per mortar cell: ``w_m - |m| k_f (2 / a_hydr)(tr T - T_f) = 0`` (conduction across
  the half aperture; tr T the MPFA wall trace with w_m as Neumann data), and the advective
  exchange ``c_f F_m (T_upw - T_ref)`` with F_m the flow's interface mass flux, upstream the
  matrix cell if v_m >= 0, else the fracture cell: one number for both sides (energy conserved).

``T_ref`` (``loads.surface_temperature``) is the zero of the internal energy c (T - T_ref); with
the mass balance solved it does not change the solution. The effect provides the temperatures
at which the flow evaluates its fluid laws rho(p, T), mu(T) (:class:`~refstate_dfm.equations.flow.FluidTemperature`),
and sets the flow's gravity to the cell form (the pressure potential is exact only for rho(p)).
The thermal stress and porosity are the coupling ``thermo_mechanics`` (``equations/thermo_mechanics.py``).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sps

from ..ad import AdArray
from ..constitutive.thermal import effective_conductivity, geotherm, heat_capacity
from ..discretization.bc import ScalarBC
from ..discretization.fracture_flow import face_fluxes
from ..discretization.mpfa import FlowDiscretization, mpfa
from ..discretization.tpfa import tpfa
from ..grids.mdgrid import FRACTURE_WALL, SIDE_NAMES, MixedDimensionalGrid
from .effects import FRACTURE, INTERFACE, MATRIX, Effect, Evaluation, Var, _register_builtin
from .flow import FluidTemperature, upwind


@dataclass(frozen=True, eq=False)
class ThermalOperators:
    """The thermal operators of one grid, built once (:func:`build_thermal_operators`).

    ``disc``: conduction (MPFA/TPFA) with walls as Neumann faces; ``data``: outer boundary data
    (temperature on ``fixed`` faces, outward face-integrated heat flux on the other outer faces;
    walls 0); ``face_temperature``: the temperature of the fluid entering through an outer face
    (the fixed temperature, or T0 at the face where the side is not a ``temperature`` side: the
    fluid laws' inflow value); ``trace_cell``/``trace_face``: wall traces per mortar cell;
    fracture: ``end_fixed``/``end_temperature`` per Dirichlet node of the flow's fracture geometry.
    """

    disc: FlowDiscretization
    data: np.ndarray
    fixed: np.ndarray  # (Nf,) outer faces with a given temperature
    neumann: np.ndarray  # (Nf,) outer Neumann faces (heat flux or insulated)
    face_temperature: np.ndarray  # (Nf,)
    trace_cell: sps.csr_matrix
    trace_face: sps.csr_matrix
    end_fixed: np.ndarray  # (Nd,) float 0/1
    end_temperature: np.ndarray  # (Nd,)
    face_fixed: np.ndarray  # (Nff,) fracture faces at a fixed-temperature end (0/1)


def boundary_temperature(scene, mdg: MixedDimensionalGrid):
    """(fixed mask, values) of the outer faces: ``temperature`` sides at T0 (the geotherm) or the
    given value; ``heat_flux`` sides carry the outward flux -q |f| (q into the domain); walls none."""
    g = mdg.matrix
    loads = scene.loads
    fixed = np.zeros(g.num_faces, dtype=bool)
    values = np.zeros(g.num_faces)
    for side in SIDE_NAMES:
        k = scene.boundary.side(side).heat
        faces = mdg.side_faces(side)
        if k.kind == "temperature":
            fixed[faces] = True
            values[faces] = (geotherm(g.face_centers[faces, 1], loads.surface_temperature,
                                      loads.geothermal_gradient) if k.value is None else k.value)
        elif k.kind == "heat_flux":
            values[faces] = -float(k.value) * g.face_areas[faces]
    walls = mdg.face_side == FRACTURE_WALL
    return fixed & ~walls, np.where(walls, 0.0, values)


def _end_sides(mdg: MixedDimensionalGrid, nodes: np.ndarray) -> list[str | None]:
    """The side each fracture node lies on (None inside; a corner: the first in SIDE_NAMES)."""
    pts = mdg.fracture.nodes[np.asarray(nodes, dtype=int)].reshape(-1, 2)
    x0, y0, x1, y1 = mdg.box
    tol = 1e-9 * max(x1 - x0, y1 - y0)
    on = {"left": np.abs(pts[:, 0] - x0) <= tol, "right": np.abs(pts[:, 0] - x1) <= tol,
          "bottom": np.abs(pts[:, 1] - y0) <= tol, "top": np.abs(pts[:, 1] - y1) <= tol}
    return [next((s for s in SIDE_NAMES if on[s][i]), None) for i in range(pts.shape[0])]


def build_thermal_operators(model) -> ThermalOperators:
    sc, mdg = model.scene, model.mdg
    g, itf = mdg.matrix, mdg.interface
    fixed, values = boundary_temperature(sc, mdg)
    walls = mdg.face_side == FRACTURE_WALL
    neumann = g.boundary_faces & ~fixed  # walls included: their data is w_m
    bc = ScalarBC(dirichlet=fixed, values=values, neumann=neumann)
    k = effective_conductivity(model.params.porosity * np.ones(g.num_cells), sc.fluid.thermal_conductivity,
                               sc.rock.thermal_conductivity)
    method = {"mpfa": mpfa, "tpfa": tpfa}[sc.solver.discretization]
    disc = method(g, k, bc, vector_source=False)
    m2f = itf.matrix_to_mortar()
    t0_faces = geotherm(g.face_centers[:, 1], sc.loads.surface_temperature, sc.loads.geothermal_gradient)
    face_T = np.where(fixed, values, t0_faces)
    geom = model.operators["flow"].fracture
    nodes = geom.dirichlet_nodes
    end_fixed = np.zeros(nodes.size)
    end_T = np.zeros(nodes.size)
    if nodes.size:
        pts = mdg.fracture.nodes[nodes].reshape(-1, 2)
        end_T = geotherm(pts[:, 1], sc.loads.surface_temperature, sc.loads.geothermal_gradient)
        for i, side in enumerate(_end_sides(mdg, nodes)):
            kind = sc.boundary.side(side).heat if side is not None else None
            if kind is not None and kind.kind == "temperature":
                end_fixed[i] = 1.0
                if kind.value is not None:
                    end_T[i] = kind.value
    face_fixed = geom.face_dirichlet_value @ end_fixed if nodes.size else np.zeros(geom.num_faces)
    return ThermalOperators(disc=disc, data=values, fixed=fixed, neumann=neumann & ~walls,
                            face_temperature=face_T, trace_cell=(m2f @ disc.bound_pressure_cell).tocsr(),
                            trace_face=(m2f @ disc.bound_pressure_face).tocsr(), end_fixed=end_fixed,
                            end_temperature=end_T, face_fixed=np.asarray(face_fixed, dtype=float))


class Thermal(Effect):
    """Effect ``thermal`` (module docstring): T, T_f, w_m; energy balances and the interface law."""

    name = "thermal"
    order = 80
    requires = ("flow",)
    operators = ("mpfa_heat",)
    unknowns = (Var("T", MATRIX, 1), Var("T_f", FRACTURE, 1), Var("w_m", INTERFACE, 1))
    equations = (Var("matrix_energy", MATRIX, 1), Var("fracture_energy", FRACTURE, 1),
                 Var("interface_heat_flux", INTERFACE, 1))
    summary = "T, T_f, w_m: energy balances (conduction, upwind advection, exchange), rho(p, T), mu(T)"

    def configure(self, model) -> None:
        sc = model.scene
        model.config["fluid_thermal"] = {"thermal_expansion": sc.fluid.thermal_expansion,
                                         "temperature_ref": sc.loads.surface_temperature,
                                         "viscosity_law": model.laws.viscosity}
        model.config["gravity_form"] = "cell"

    def setup(self, model) -> None:
        model.operators["thermal"] = build_thermal_operators(model)
        model.providers.provide("fluid_temperature", _fluid_temperature, self.name)

    # ---------------------------------------------------------------- residual
    def residual(self, ev: Evaluation) -> None:
        m, X, Xp, p = ev.model, ev.X, ev.Xp, ev.params
        # the initializer's pseudo time steps (and its first-guess step, where the flow holds the
        # hydrostatic pressures): the *steady* energy balance. Only the fixed point matters there,
        # and the thermal transient is slow (conduction time of a 60 m cell: ~100 years), so
        # pseudo steps of a year would relax T0 over hundreds of iterations.
        dt = np.inf if (p.decouple_flow or p.pseudo_time) else ev.dt
        sc, ops, fops, fl = m.scene, m.operators["thermal"], m.operators["flow"], m.fluid
        g = m.mdg.matrix
        cf, tref = sc.fluid.specific_heat, sc.loads.surface_temperature
        T, Tp = X["T"], Xp["T"]
        phi, phi_prev = ev.quantity("porosity")
        phi0 = m.reference_porosity(ev.ref, p)  # the solid fraction 1 - phi0 holds its mass
        C = heat_capacity(phi, fl.density(X["p"], T), cf, sc.rock.density, sc.rock.specific_heat, phi0)
        Cp = heat_capacity(_val(phi_prev), _val(fl.density(Xp["p"], Tp)), cf, sc.rock.density,
                           sc.rock.specific_heat, phi0)
        acc = (C * (T - tref) - Cp * (Tp - tref)) * (g.cell_volumes / dt)
        F = ev.quantity("mass_flux")
        # conduction (exact Neumann data on outer Neumann faces and walls)
        wm = X["w_m"] if "w_m" in X else AdArray(np.zeros(0))
        qn = fops.mortar_to_matrix @ wm + np.where(ops.neumann, ops.data, 0.0)
        data = qn + np.where(ops.fixed, ops.data, 0.0)
        keep = (~(ops.neumann | fops.wall)).astype(float)
        cond = (ops.disc.flux @ T + ops.disc.bound_flux @ data) * keep + qn
        # advection with the mass flux of the outer and interior faces
        Fa = F["faces"]
        first = fops.face_first_cell @ T
        other_bnd = (g.boundary_faces & ~ops.fixed & ~fops.wall).astype(float)  # inflow at the cell's T
        t_neg = fops.face_second_cell @ T + np.where(ops.fixed, ops.data, 0.0) + first * other_bnd - tref
        adv = upwind(Fa, first - tref, t_neg) * Fa * cf
        flux = cond + adv
        if m.has_fractures:
            exchange = self.advective_exchange(ev, F["interface"])
            flux = flux + fops.mortar_to_matrix @ exchange
        r = acc + fops.div @ flux - self.source(ev, p.matrix_source, T)
        ev.add("matrix_energy", r)
        if not m.has_fractures:
            return
        ev.add("fracture_energy", self.fracture_energy(ev, F, exchange, wm, dt))
        ev.add("interface_heat_flux", self.interface_law(ev))

    def fracture_energy(self, ev: Evaluation, F, exchange, wm, dt: float):
        m, X, Xp = ev.model, ev.X, ev.Xp
        sc, ops, fops, fl = m.scene, m.operators["thermal"], m.operators["flow"], m.fluid
        geom = fops.fracture
        cf, tref = sc.fluid.specific_heat, sc.loads.surface_temperature
        Tf, Tfp = X["T_f"], Xp["T_f"]
        a, a_prev = ev.quantity("aperture_hydr")
        length = m.mdg.fracture.cell_volumes
        acc = (a * fl.density(X["p_f"], Tf) * (Tf - tref)
               - _val(a_prev) * _val(fl.density(Xp["p_f"], Tfp)) * (Tfp - tref)) * (cf * length / dt)
        kf = sc.fluid.thermal_conductivity
        cond = face_fluxes(geom, a * kf, Tf, boundary_pressure=ops.end_temperature)
        cond = cond * (1.0 - geom.dirichlet_indicator + ops.face_fixed)  # insulated open ends: no conduction
        Ff = F["fracture"]
        first = geom.face_first_cell @ Tf
        free_end = geom.dirichlet_indicator - ops.face_fixed
        t_neg = geom.face_second_cell @ Tf + geom.face_dirichlet_value @ (ops.end_temperature * ops.end_fixed) \
            + first * free_end - tref
        adv = upwind(Ff, first - tref, t_neg) * Ff * cf
        return acc + geom.divergence @ (cond + adv) - fops.mortar_to_fracture @ (wm + exchange) \
            - self.source(ev, ev.params.fracture_source, Tf)

    def advective_exchange(self, ev: Evaluation, Fm):
        """c_f F_m (T_upw - T_ref) per mortar cell: the matrix cell if v_m >= 0, else the fracture."""
        m, X = ev.model, ev.X
        fops = m.operators["flow"]
        tref = m.scene.loads.surface_temperature
        t_m = fops.mortar_matrix_cell @ X["T"] - tref
        t_f = fops.fracture_to_mortar @ X["T_f"] - tref
        return upwind(X["v_m"], t_m, t_f) * Fm * m.scene.fluid.specific_heat

    def interface_law(self, ev: Evaluation):
        """w_m - |m| k_f (2 / a_hydr)(tr T - T_f) per mortar cell."""
        m, X = ev.model, ev.X
        ops, fops = m.operators["thermal"], m.operators["flow"]
        itf = m.mdg.interface
        wm = X["w_m"]
        qn = fops.mortar_to_matrix @ wm + np.where(ops.neumann, ops.data, 0.0)
        data = qn + np.where(ops.fixed, ops.data, 0.0)
        tr = ops.trace_cell @ X["T"] + ops.trace_face @ data
        a = ev.quantity("aperture_hydr")[0]
        coef = 2.0 * itf.cell_volumes * m.scene.fluid.thermal_conductivity
        return wm - coef * (tr - fops.fracture_to_mortar @ X["T_f"]) / (fops.fracture_to_mortar @ a)

    def source(self, ev: Evaluation, rate, T):
        """c_f h (T_h - T_ref): injected mass (h > 0) at the injection temperature (or the cell's,
        if none is given), produced mass (h < 0) at the cell's temperature."""
        if rate is None:
            return 0.0
        sc = ev.model.scene
        cf, tref = sc.fluid.specific_heat, sc.loads.surface_temperature
        h = np.asarray(rate, dtype=float)
        t_in = ev.params.injection_temperature
        if t_in is None:
            return (T - tref) * (cf * h)
        inj = (h > 0).astype(float)
        return (T - tref) * (cf * h * (1.0 - inj)) + cf * h * inj * (t_in - tref)

    # ---------------------------------------------------------------- the rest of the hooks
    def fields(self, model, ev: Evaluation, out: dict[str, np.ndarray]) -> None:
        out["temperature"] = ev.X["T"].val.copy()
        if model.has_fractures:
            out["fracture_temperature"] = ev.X["T_f"].val.copy()
            out["interface_heat_flux"] = ev.X["w_m"].val.copy()

    def scales(self, model) -> dict[str, np.ndarray | float]:
        """T, T_f in kelvin (increments of order one); w_m by its value for a 1 K difference
        across a_res/2."""
        itf, p = model.mdg.interface, model.params
        a = np.asarray(p.residual_aperture, dtype=float)
        a = a[itf.fracture_cell] if a.ndim else a
        return {"T": 1.0, "T_f": 1.0,
                "w_m": 1.0 / (itf.cell_volumes * 2.0 * model.scene.fluid.thermal_conductivity / a)}

    def reference_guess(self, model) -> dict[str, np.ndarray]:
        """T0 guess: the geotherm (``loads.surface_temperature``, ``loads.geothermal_gradient``)."""
        loads = model.scene.loads
        out = {"T": geotherm(model.mdg.matrix.cell_centers[:, 1], loads.surface_temperature,
                             loads.geothermal_gradient)}
        if model.has_fractures:
            out["T_f"] = geotherm(model.mdg.fracture.cell_centers[:, 1], loads.surface_temperature,
                                  loads.geothermal_gradient)
        return out


def _val(x):
    return x.val if isinstance(x, AdArray) else x


def _fluid_temperature(ev: Evaluation) -> FluidTemperature:
    """The temperatures at which the flow evaluates rho(p, T) and mu(T)."""
    m, X, Xp = ev.model, ev.X, ev.Xp
    ops = m.operators["thermal"]
    has = m.has_fractures
    return FluidTemperature(matrix=X["T"], fracture=X["T_f"] if has else np.zeros(0),
                            matrix_prev=Xp["T"].val if isinstance(Xp["T"], AdArray) else Xp["T"],
                            fracture_prev=(_val(Xp["T_f"]) if has else np.zeros(0)),
                            faces=ops.face_temperature, ends=ops.end_temperature)


THERMAL = _register_builtin(Thermal())
