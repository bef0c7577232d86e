"""Coupling ``wall_pressure`` (mechanics x flow, with fractures): the fracture fluid pressure on
the fracture walls, ``- s |m| p_f n`` in the wall force balance (4f) (tension positive)."""
from __future__ import annotations

from .effects import Coupling, Evaluation, _register_builtin


class WallPressure(Coupling):
    name = "wall_pressure"
    order = 120
    between = ("mechanics", "flow")
    needs_fractures = True
    summary = "force_balance: the fracture pressure p_f on the walls (4f)"

    def setup(self, model) -> None:
        ops, bal = model.operators["mechanics"], model.operators["balance"]
        model.operators["wall_pressure"] = (bal.force_scale @ ops.pressure_to_mortar).tocsr()

    def residual(self, ev: Evaluation) -> None:
        ev.add("force_balance", ev.model.operators["wall_pressure"] @ (ev.X["p_f"] * (1.0 / ev.params.t_char)))


WALL_PRESSURE = _register_builtin(WallPressure())
