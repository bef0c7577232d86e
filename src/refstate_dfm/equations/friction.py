"""Effect ``friction``: the Coulomb law of the tangential contact traction (eqs. (4j)–(4l)).

Replaces the contact effect's ``lambda_t = 0`` by the friction law in the form
``solver.tangential_form`` names: ``"return_map"`` (radial return, the default) or
``"complementarity"`` (PorePy's form); both in ``constitutive/contact.py``.
"""
from __future__ import annotations

from ..constitutive.contact import tangential_complementarity, tangential_return_map
from .effects import Effect, _register_builtin

TANGENTIAL_FORMS = {"return_map": tangential_return_map, "complementarity": tangential_complementarity}


class Friction(Effect):
    """Coulomb friction with the coefficient ``fracture.friction`` (schedulable)."""

    name = "friction"
    order = 30
    requires = ("contact",)
    summary = "contact_tangential: the Coulomb law (return map or complementarity form)"

    def default(self, switches, has_fractures) -> bool:
        return bool(switches.get("contact"))

    def configure(self, model) -> None:
        form = model.option("solver.tangential_form")
        if form not in TANGENTIAL_FORMS:
            raise ValueError(f"solver.tangential_form {form!r} is not one of {sorted(TANGENTIAL_FORMS)}")
        model.config["tangential_law"] = TANGENTIAL_FORMS[form]


FRICTION = _register_builtin(Friction())
