"""Effect ``dilation``: shear dilation of the gap, ``tan(theta_dil) |[u - u0]_t|`` in eq. (2b).

Without it the gap law sees ``dilation_angle = 0``; with it, ``fracture.dilation_angle``.
"""
from __future__ import annotations

from .effects import Effect, _register_builtin


class Dilation(Effect):
    name = "dilation"
    order = 40
    requires = ("friction",)
    summary = "contact_normal: the dilation term tan(theta)|[u - u0]_t| of the gap (2b)"

    def default(self, switches, has_fractures) -> bool:
        return bool(switches.get("friction"))

    def configure(self, model) -> None:
        model.config["dilation"] = True


DILATION = _register_builtin(Dilation())
