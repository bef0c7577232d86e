"""Effect ``gravity``: the weight of the rock in the momentum balance and rho g in the Darcy laws.

Sets the gravity vector g = (0, -loads.gravity) that the flow discretization uses (vector
source, ``equations/flow.py``) and adds the body force ``rho_b g |K|`` (bulk density at the
reference porosity, ``equations/loads.py``) to the momentum rows (scaled with the load factor of
the initializer's load ramping).
"""
from __future__ import annotations

from dataclasses import replace

import numpy as np

from .effects import Effect, Evaluation, _register_builtin
from .loads import bulk_density


class Gravity(Effect):
    name = "gravity"
    order = 60
    summary = "momentum: the rock's weight rho_b g; flow: rho g in the Darcy fluxes"

    def default(self, switches, has_fractures) -> bool:
        return True

    def configure(self, model) -> None:
        model.config["gravity"] = np.array([0.0, -model.scene.loads.gravity])

    def setup(self, model) -> None:
        if "mechanics" not in model.effects:
            return
        g = model.mdg.matrix
        body = np.zeros((g.num_cells, 2))
        body[:, 1] = -bulk_density(model.scene) * model.scene.loads.gravity * g.cell_volumes
        model.mech_loads = replace(model.mech_loads, body_force=body.ravel())
        bal = model.operators["balance"]
        model.operators["body_force_rows"] = bal.momentum_scale @ body.ravel()

    def residual(self, ev: Evaluation) -> None:
        if "mechanics" in ev.model.effects:
            ev.add("momentum", ev.model.operators["body_force_rows"] * (ev.params.load_factor / ev.params.t_char))


GRAVITY = _register_builtin(Gravity())
