"""Coupling ``thermo_mechanics`` (mechanics x thermal): the thermal stress and porosity, around X0.

* mechanics side: the thermal stress ``-beta_s K (T - T0) I`` added to (3a) around X0 (beta_s the
  volumetric expansion, K = lambda + 2 mu / 3 the rock's drained bulk modulus: in plane strain the
  rock is constrained in z, so the in-plane thermal stress is that of the 3D modulus), i.e.
  sigma = sigma0 + C eps(u - u0) - alpha (p - p0) I - beta_s K_dr (T - T0) I with sigma0 (3b)
  holding the thermal stress of X0, ``-beta_s K_dr (T0 - T_sf) I``, relative to the stress-free
  temperature T_sf: the geotherm of ``[loads]`` (``surface_temperature``, ``geothermal_gradient``).
  As for the pressure, the equations carry the total form (sigma0 is never stored), so the
  fixed-point iterations do not forget the thermal stress X0 already holds. Discretized like the
  Biot pressure term: its face force is the MPSA-Biot pressure operator with the coefficient
  beta_s K_dr in place of alpha (``grad_T``), in the momentum balance (4e) and the wall force
  balance (4f); its cell stress is part of the ``stress`` field and reported as ``thermal_stress``;
* flow side: the thermal porosity change ``-(alpha - phi0) beta_s (T - T0)`` in (3c) and the
  MPSA consistency term of the thermal stress (the part of the discrete alpha div u that
  responds to T), added to the porosity's volumetric term.

At X0 (T = T0) the increments vanish: the thermal stress of the in-situ state is part of sigma0.

The MPSA-Biot operators are linear in the per-cell coefficient (the pressure enters the local
systems as alpha_K p_K): with alpha > 0 everywhere the thermal operators are the poromechanics
coupling's scaled by beta_s K_dr / alpha per column; otherwise one more set of local solves with
a unit coefficient gives them.
"""
from __future__ import annotations

import numpy as np
import scipy.sparse as sps

from ..constitutive.thermal import geotherm, thermal_porosity, thermal_stress, thermal_stress_coefficient
from ..discretization.biot import biot
from .effects import Coupling, Evaluation, _register_builtin
from .mechanics import tip_width


class ThermoMechanics(Coupling):
    name = "thermo_mechanics"
    order = 130
    between = ("mechanics", "thermal")
    summary = "thermal stress -beta_s K_dr (T - T0) I in (4e)/(4f) and (3a); -(alpha - phi0) beta_s dT in (3c)"

    def configure(self, model) -> None:
        inner = model.config["mechanics_discretization"]  # the poromechanics coupling's (biot)
        coef = thermal_stress_coefficient(model.scene.rock.thermal_expansion,
                                          model.rock.bulk_modulus) * np.ones(model.mdg.matrix.num_cells)

        def discretize(g, stiffness, bc):
            mech = inner(g, stiffness, bc)
            b = model.operators["biot"]
            alpha = b.alpha
            if np.all(alpha > 0):
                unit = sps.diags(1.0 / alpha)
                grad1, stab1 = b.grad_p @ unit, unit @ b.stabilization @ unit
                cell1 = b.stress_cell_pressure @ unit
            else:
                b1 = biot(g, stiffness, 1.0, bc, tip_width=tip_width(model.scene))
                grad1, stab1, cell1 = b1.grad_p, b1.stabilization, b1.stress_cell_pressure
            c = sps.diags(coef)
            model.operators["thermal_stress"] = {
                "grad_T": (grad1 @ c).tocsr(),  # face force of -beta K dT I (2Nf x Nc)
                "consistency": (sps.diags(alpha) @ stab1 @ c).tocsr(),  # (Nc x Nc)
                "cell_stress": (cell1 @ c).tocsr(),  # (3Nc x Nc)
            }
            return mech

        model.config["mechanics_discretization"] = discretize

    def setup(self, model) -> None:
        ops = model.operators["thermal_stress"]
        loads = model.scene.loads
        ops["stress_free"] = geotherm(model.mdg.matrix.cell_centers[:, 1], loads.surface_temperature,
                                      loads.geothermal_gradient)
        model.operators["thermal_stress_rows"] = model.operators["balance"].rows(ops["grad_T"])
        model.providers.extend("volumetric", _volumetric_thermal, self.name)
        model.contribute("cell_stress", _cell_stress, self.name)

    def residual(self, ev: Evaluation) -> None:
        m = ev.model
        mom, force = m.operators["thermal_stress_rows"]
        dT = (ev.X["T"] - m.operators["thermal_stress"]["stress_free"]) * (1.0 / ev.params.t_char)  # t_char units
        ev.add("momentum", mom @ dT)
        if "force_balance" in m.equations.names:
            ev.add("force_balance", force @ dT)

    def fields(self, model, ev: Evaluation, out: dict[str, np.ndarray]) -> None:
        ops = model.operators["thermal_stress"]
        # the law's value per cell (the discrete recovered part differs next to traction sides)
        out["thermal_stress"] = thermal_stress(ev.X["T"].val - ops["stress_free"], model.scene.rock.thermal_expansion,
                                               model.rock.bulk_modulus)
        if "stress" in out:  # the mechanics' stress: sigma0 (with X0's thermal part) + the increments
            out["stress"] = out["stress"] + (ops["cell_stress"] @ ev.v["T"].val).reshape(-1, 3)


def _cell_stress(model, X: dict[str, np.ndarray], with_bc: bool) -> np.ndarray:
    """The thermal part of the cell stress (3Nc,) of the state X: -beta_s K_dr (T - T_sf) I."""
    ops = model.operators["thermal_stress"]
    if "T" not in X:
        return np.zeros(ops["cell_stress"].shape[0])
    return ops["cell_stress"] @ (X["T"] - ops["stress_free"])


def _volumetric_thermal(ev: Evaluation, base):
    """The poromechanics volumetric term plus the thermal porosity change -(alpha - phi0)
    beta_s (T - T0) |K| and the thermal consistency term (now and at the previous step)."""
    vn, vp, cn, cp, minv = base
    m = ev.model
    ops = m.operators["thermal_stress"]
    vol = m.mdg.matrix.cell_volumes
    phi0 = m.reference_porosity(ev.ref, ev.params)
    alpha, beta = m.rock.biot_alpha, m.scene.rock.thermal_expansion
    dT, dTp = ev.v["T"], ev.prev["T"]
    th_n, th_p = thermal_porosity(dT, alpha, phi0, beta), thermal_porosity(dTp, alpha, phi0, beta)  # the law
    vn = vn + th_n * vol + ops["consistency"] @ dT
    vp = vp + th_p * vol + ops["consistency"] @ dTp
    return vn, vp, cn, cp, minv


THERMO_MECHANICS = _register_builtin(ThermoMechanics())
