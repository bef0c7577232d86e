"""Effect ``fluid_compressibility``: the density law rho = rho_ref exp(c (p - p_ref)) (eq. (3e)).

Without it the fluid is incompressible (c = 0); with it, ``fluid.compressibility``.
"""
from __future__ import annotations

from .effects import Effect, _register_builtin


class FluidCompressibility(Effect):
    name = "fluid_compressibility"
    order = 70
    requires = ("flow",)
    summary = "rho(p) with the compressibility fluid.compressibility (3e)"

    def default(self, switches, has_fractures) -> bool:
        return bool(switches.get("flow"))

    def configure(self, model) -> None:
        model.config["fluid_compressibility"] = model.scene.fluid.compressibility


FLUID_COMPRESSIBILITY = _register_builtin(FluidCompressibility())
