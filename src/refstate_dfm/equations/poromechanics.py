"""Coupling ``poromechanics`` (mechanics x flow): the Biot terms, in one place for both sides.

* mechanics side: the pressure force ``grad_p p`` in the face tractions (momentum (4e) and the
  wall force balance (4f)), and the pressure part of the cell stress (3a);
* flow side: the volumetric terms of the porosity law (3c), ``alpha div_h(u - u0)`` (with the
  boundary and interface displacement increments) and the MPSA consistency term
  ``K_cons (p - p0)``, and the Biot modulus 1/M = (alpha - phi)(1 - alpha)/K_dr.

The mechanics and the coupling operators come from one set of MPSA local solves
(``discretization/biot.py``): the coupling asks the mechanics effect to discretize with it.
"""
from __future__ import annotations

import numpy as np

from ..constitutive.matrix import biot_modulus_inverse
from ..discretization.biot import biot
from .effects import Coupling, Evaluation, _register_builtin
from .mechanics import tip_width


class Poromechanics(Coupling):
    name = "poromechanics"
    order = 110
    operators = ("biot",)
    between = ("mechanics", "flow")
    summary = "Biot: pressure force in (4e)/(4f), alpha div u and K_cons p in the porosity (3c), 1/M"

    def configure(self, model) -> None:
        alpha = model.rock.biot_alpha  # per cell ([[rock.zones]])

        def discretize(g, stiffness, bc):
            model.operators["biot"] = biot(g, stiffness, alpha, bc, tip_width=tip_width(model.scene))
            return model.operators["biot"].mechanics

        model.config["mechanics_discretization"] = discretize

    def setup(self, model) -> None:
        b = model.operators["biot"]
        bal = model.operators["balance"]
        mom, force = bal.rows(b.grad_p)
        model.operators["biot_rows"] = (mom, force)
        rock = model.rock  # per cell ([[rock.zones]])
        model.config["biot_modulus_inv"] = biot_modulus_inverse(rock.biot_alpha, rock.porosity,
                                                                 rock.drained_bulk_modulus)
        model.providers.provide("volumetric", _volumetric, self.name)
        model.contribute("cell_stress", lambda m, X, with_bc: b.stress_cell_pressure @ X["p"] if "p" in X
                         else np.zeros(3 * m.mdg.matrix.num_cells), self.name)

    def residual(self, ev: Evaluation) -> None:
        mom, force = ev.model.operators["biot_rows"]
        p = ev.X["p"] * (1.0 / ev.params.t_char)  # in t_char units (a diagonal Jacobian: cheap)
        ev.add("momentum", mom @ p)
        if "force_balance" in ev.model.equations.names:
            ev.add("force_balance", force @ p)


def _volumetric(ev: Evaluation):
    """(alpha div(u - u0), the same at the previous step, K_cons (p - p0), its previous, 1/M).

    The discrete div(u - u0) includes the increment of the mechanical boundary data over the data
    X0 belongs to (``ReferenceState.bc_mechanics``; None: the scene's full loads): zero at full
    load around an initialized X0, the whole load's boundary displacement around the stress-free
    state, and the ramped part under load ramping (``Parameters.load_factor``, ``load_factor_prev``)."""
    m, p = ev.model, ev.params
    b, ops = m.operators["biot"], m.operators["mechanics"]
    alpha = b.alpha
    values = m.mech_loads.values
    bc_ref = values if ev.ref.bc_mechanics is None else ev.ref.bc_mechanics
    d_now = values * p.load_factor - bc_ref
    d_prev = 0.0 if p.load_factor_prev is None else values * p.load_factor_prev - bc_ref

    def inside(du, du_m, dbc):
        face = ops.mortar_to_faces @ du_m + dbc if m.has_fractures else dbc
        return (b.div_u @ du + b.bound_div_u @ face) * alpha

    dum = ev.v["u_m"] if "u_m" in ev.v else np.zeros(0)
    dum_p = ev.prev["u_m"] if "u_m" in ev.prev else np.zeros(0)
    return (inside(ev.v["u"], dum, d_now), inside(ev.prev["u"], dum_p, d_prev + np.zeros(values.size)),
            b.stabilization @ ev.v["p"], b.stabilization @ ev.prev["p"], m.config["biot_modulus_inv"])


POROMECHANICS = _register_builtin(Poromechanics())
