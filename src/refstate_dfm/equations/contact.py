"""Effect ``contact``: contact tractions on the fractures (paper eqs. (4f)–(4i), DESIGN §3).

Unknowns ``lambda`` (2 per fracture cell, local (t, n) frame, nondimensional: traction /
``t_char``); equations ``contact_normal`` (the normal complementarity C_n with the mechanical
aperture (2a) and the gap law (2b), ``fracture.normal_law``) and ``contact_tangential``
(``lambda_t = 0`` unless the effect ``friction`` installs the Coulomb law, ``equations/friction.py``);
the contact traction on the fracture walls in ``force_balance``. The slip in the friction law is
the tangential jump increment over the step, ``[dX_m - dX_m,prev]_t``; the gap, aperture and
normal jump use ``[u - u0]``.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sps

from ..ad import AdArray
from ..constitutive.contact import contact_state, normal_complementarity
from ..constitutive.fracture import gap_reference
from .effects import FRACTURE, Effect, Evaluation, Var, _register_builtin


def default_contact_constant(youngs_modulus: float, length: float, t_char: float, scale: float = 1.0) -> float:
    """c = scale / u_char with u_char = L t_char / E (METHODS §1.2 scaling)."""
    return scale * youngs_modulus / (length * t_char)


@dataclass(frozen=True)
class NormalGap:
    """What the normal law sees per fracture cell: a_mech (2a) and the gap g (2b)."""

    aperture_mech: AdArray
    gap: AdArray | np.ndarray


def frictionless(lam_t, slip, lam_n, friction, c, forced=None):
    """Tangential law without friction: lambda_t = 0."""
    return lam_t + 0.0


class Contact(Effect):
    """Contact tractions lambda with the normal complementarity (see the module docstring)."""

    name = "contact"
    order = 20
    requires = ("mechanics",)
    needs_fractures = True
    unknowns = (Var("lambda", FRACTURE, 2),)
    equations = (Var("contact_normal", FRACTURE, 1), Var("contact_tangential", FRACTURE, 1))
    summary = "lambda: normal complementarity with a_mech (2a) and the gap (2b); contact traction on the walls"

    def default(self, switches, has_fractures) -> bool:
        return has_fractures and switches.get("mechanics", True)

    def configure(self, model) -> None:
        model.config.setdefault("tangential_law", frictionless)
        model.config.setdefault("dilation", False)

    def setup(self, model) -> None:
        ops = model.operators["mechanics"]
        bal = model.operators["balance"]
        model.operators["contact_force"] = (-(bal.force_scale @ ops.contact_to_mortar)).tocsr()

    def normal_gap(self, ev: Evaluation) -> NormalGap:
        """a_mech and the gap g of the state ``ev`` (laws (2a), (2b) as the scene names them).

        The gap reference g0 (eq. (2b)) is a_mech,0 on cells that are closed in the reference
        (lambda0_n < 0) and 0 on the others: a closed cell with a measured aperture a_mech,0 > 0
        is then at rest at X0 with a_mech = a_mech,0 (a_mech - g = [u - u0]_n = 0), while with
        g0 = 0 it could only close by interpenetrating a_mech,0. From a stress-free reference
        every cell has lambda0 = 0, so the first fixed-point step closes such a cell by a_mech,0
        in u0 (the reference aperture is the aperture *at X0*, not of the stress-free state);
        the next steps keep it. (The alternative, g0 = a_mech,0 everywhere, would make open cells
        with a_mech,0 > 0 close at a_mech = a_mech,0 and so forbid any closure of a measured
        open fracture.)"""
        m, p = ev.model, ev.params
        t_sel, n_sel = m.config["t_sel"], m.config["n_sel"]
        jump, _ = ev.quantity("jump")
        lam_n = n_sel @ ev.X["lambda"]
        lam0_n = n_sel @ ev.ref.get("lambda", m.unknowns.size("lambda"))
        theta = p.dilation_angle if m.config["dilation"] else 0.0
        g0 = gap_reference(lam0_n, p.reference_aperture)
        gap = m.laws.gap(t_sel @ jump, g0=g0, dilation_angle=theta, traction_n=lam_n * (-p.t_char),
                         traction_n0=lam0_n * (-p.t_char), normal_stiffness=p.normal_stiffness,
                         max_closure=p.max_closure)
        return NormalGap(ev.quantity("aperture_mech")[0], gap)

    def residual(self, ev: Evaluation) -> None:
        m, p = ev.model, ev.params
        lam = ev.X["lambda"]
        ev.add("force_balance", m.operators["contact_force"] @ lam)
        t_sel, n_sel = m.config["t_sel"], m.config["n_sel"]
        jump, jump_prev = ev.quantity("jump")
        slip = t_sel @ jump - t_sel @ jump_prev
        lam_t, lam_n = t_sel @ lam, n_sel @ lam
        ng = self.normal_gap(ev)
        ev.add("contact_normal", normal_complementarity(lam_n, ng.aperture_mech, ng.gap, p.c, forced=p.contact_branch))
        ev.add("contact_tangential", m.config["tangential_law"](lam_t, slip, lam_n, p.friction, p.c,
                                                                 forced=p.contact_branch))

    def states(self, model, dx: dict[str, np.ndarray], dx_prev: dict[str, np.ndarray], ref, params) -> np.ndarray:
        """0 open / 1 stick / 2 slip per fracture cell (logging, flip detection, the cycling guard)."""
        lam = (dx["lambda"] + ref.get("lambda", dx["lambda"].size)).reshape(-1, 2)
        slip = (model.operators["mechanics"].jump @ (dx["u_m"] - dx_prev["u_m"])).reshape(-1, 2)[:, 0]
        return contact_state(lam[:, 1], lam[:, 0], slip * params.c, np.full(lam.shape[0], params.friction))

    def fields(self, model, ev: Evaluation, out: dict[str, np.ndarray]) -> None:
        out["traction"] = ev.X["lambda"].val.reshape(-1, 2) * ev.params.t_char
        zeros = {k: np.zeros_like(a.val) for k, a in ev.v.items()}
        out["contact_state"] = self.states(model, {k: a.val for k, a in ev.v.items()}, zeros, ev.ref, ev.params)

    def scales(self, model) -> dict[str, np.ndarray | float]:
        return {"lambda": 1.0}

    def first_guess(self, model, guess, ref, dx_prev) -> None:
        """From a stress-free start (every contact traction and interface displacement zero) the
        fractures start closed at one characteristic traction of compression (lambda = (0, -1)):
        from lambda = 0 the friction bound is zero, every cell would start in the open tangential
        branch and the first Newton matrix would be singular whenever the blocks can slide."""
        lam = ref.get("lambda", guess["lambda"].size) + dx_prev["lambda"]
        u_m = ref.get("u_m", guess["u_m"].size) + dx_prev["u_m"]
        if not np.any(lam) and not np.any(u_m):
            g = guess["lambda"].reshape(-1, 2)
            g[:, 1] -= 1.0


def selector(n: int, k: int) -> sps.csr_matrix:
    """Picks component ``k`` of interleaved 2-vectors (n x 2n)."""
    return sps.csr_matrix((np.ones(n), (np.arange(n), 2 * np.arange(n) + k)), shape=(n, 2 * n))


CONTACT = _register_builtin(Contact())
