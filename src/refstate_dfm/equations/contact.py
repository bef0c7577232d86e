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
from .patterns import Pattern, jump_pattern, structural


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
        normal = normal_complementarity(lam_n, ng.aperture_mech, ng.gap, p.c, forced=p.contact_branch)
        tangential = m.config["tangential_law"](lam_t, slip, lam_n, p.friction, p.c, forced=p.contact_branch)
        ev.add("contact_normal", self.structural(m, normal) if ev.jacobian else normal)
        ev.add("contact_tangential", self.structural(m, tangential) if ev.jacobian else tangential)

    def structural(self, model, eq: AdArray) -> AdArray:
        """``eq`` (contact rows) with its ``lambda`` and ``u_m`` Jacobian blocks on the rows'
        structural pattern: the cell's two tractions and the displacements of its interface
        cells, explicit zeros where the current branch has no entry. The branches (open, stick,
        slip) differ in which of these entries are nonzero, and sparse products drop zeros: with
        the union kept, every Newton Jacobian has one pattern and the linear solver reuses its
        analysis (issue 19; measured on Salt Cove at 1 m / 30 m: 658, 250, 114, 60 entries new
        in the contact rows in the first step's iterations 2-5 without it)."""
        pats = model.config.get("contact_pattern")
        if pats is None:
            pats = model.config["contact_pattern"] = _contact_pattern(model)
        return structural(eq, pats)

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

    def transfer(self, model, guess: dict[str, np.ndarray], source, source_dx: dict[str, np.ndarray],
                 fracture_map: np.ndarray) -> None:
        """The contact tractions of ``source`` (the same scene on another mesh) on this model's
        fracture cells (``fracture_map``: the source cell of each; local (t, n) components, which
        a reversed cell orientation leaves unchanged: t, n and the walls all swap)."""
        if "lambda" in source_dx and fracture_map.size:
            guess["lambda"][:] = source_dx["lambda"].reshape(-1, 2)[fracture_map].ravel()

    #: predict the contact tractions of a stress-free start from the background stress (``predict``)
    background_predictor: bool = True

    def first_guess(self, model, guess, ref, dx_prev) -> None:
        """From a stress-free start (every contact traction and interface displacement zero) the
        fractures start closed at one characteristic traction of compression (lambda = (0, -1)):
        from lambda = 0 the friction bound is zero, every cell would start in the open tangential
        branch and the first Newton matrix would be singular whenever the blocks can slide.
        Where the loads are the background stress, ``predict`` replaces this guess."""
        if stress_free_start(guess, ref, dx_prev):
            g = guess["lambda"].reshape(-1, 2)
            g[:, 1] -= 1.0

    def predict(self, model, guess, ref, dx_prev, params) -> None:
        """Where the initializer asks for it (``model.config["contact_predictor"]``: the fixed
        point with the improved first guess; the naive method and the plain algorithm keep the
        closed start), from a stress-free start under the background stress (:func:`background_traction`):
        lambda = that stress resolved on each fracture cell, with the fracture pressure of the
        start (issue 19). It is the traction of the unfractured (glued) elastic solution under
        the same loads, and Newton's first linearization there predicts the states by Coulomb:
        slip where |lambda_t| > mu |lambda_n|, open where lambda_n >= 0, stick elsewhere.

        Not projected onto the Coulomb cone: measured on Salt Cove at 1 m / 30 m, the first
        step takes 5 Newton iterations from the unprojected traction and 10 from the projected
        one (the line search cuts the first steps there), 14 from the closed guess; 4, 5 and 7
        at 4 m / 60 m. No displacement predictor goes with it: from (u = 0, lambda) and from
        (u of the glued solution, lambda) the first linearization is the same (zero jumps, the
        same branches), so both reach the same first iterate (measured: the same iteration
        counts, at the cost of one more factorization for the glued u)."""
        if not (self.background_predictor and model.config.get("contact_predictor", False)
                and stress_free_start(guess, ref, dx_prev)):
            return
        lam = background_traction(model, ref, guess, params)
        if lam is not None:
            guess["lambda"][:] = lam - ref.get("lambda", lam.size)


def stress_free_start(guess: dict[str, np.ndarray], ref, dx_prev: dict[str, np.ndarray]) -> bool:
    """Every contact traction and interface displacement of the start (X0 + dX_prev) is zero."""
    lam = ref.get("lambda", guess["lambda"].size) + dx_prev["lambda"]
    u_m = ref.get("u_m", guess["u_m"].size) + dx_prev["u_m"]
    return not np.any(lam) and not np.any(u_m)


def background_loaded(model) -> bool:
    """Whether the unfractured body is at equilibrium under the background stress
    (``equations/loads.background_stress``): every outer side has the traction of the background
    stress (``"traction"`` without a value) and the rock's weight is there exactly when the
    stress is lithostatic. (With rock zones the background stress is still an equilibrium
    stress, not necessarily the elastic one: the predictor stays a guess.)"""
    from ..grids.mdgrid import SIDE_NAMES

    sc = model.scene
    sides = [sc.boundary.side(s).mechanics for s in SIDE_NAMES]
    if not all(b.kind == "traction" and b.value is None for b in sides):
        return False
    return bool(sc.effects.gravity) == bool(sc.loads.lithostatic)


def background_traction(model, ref, guess: dict[str, np.ndarray], params) -> np.ndarray | None:
    """The contact traction (interleaved t, n per fracture cell, in t_char) of the background
    stress at the fracture cells at the step's load factor, with the fracture pressure of the
    start on the walls (force balance (4f): t_char lambda = R (sigma n) + p_f e_n); None where
    the loads are not the background stress (:func:`background_loaded`)."""
    from .loads import background_stress

    if not background_loaded(model):
        return None
    fr = model.mdg.fracture
    s = background_stress(model.scene, fr.cell_centers[:, 1]) * float(params.load_factor)
    n, t = fr.normals, fr.tangents
    sn = np.column_stack([s[:, 0] * n[:, 0] + s[:, 2] * n[:, 1], s[:, 2] * n[:, 0] + s[:, 1] * n[:, 1]])
    p_f = 0.0
    if "wall_pressure" in model.couplings and "p_f" in guess:
        p_f = ref.get("p_f", guess["p_f"].size) + guess["p_f"]
    lam = np.column_stack([np.einsum("ij,ij->i", sn, t), np.einsum("ij,ij->i", sn, n) + p_f])
    return (lam / params.t_char).ravel()


def _contact_pattern(model) -> dict[str, Pattern]:
    """Structural pattern of a contact row (one per fracture cell) per unknown block:
    ``lambda``: the cell's two components; ``u_m``: both components of the cell's interface
    cells (from the jump operator, :func:`~refstate_dfm.equations.patterns.jump_pattern`)."""
    nfc = model.operators["mechanics"].jump.shape[0] // 2
    cell = np.repeat(np.arange(nfc), 2)
    lam_keys = cell * (2 * nfc) + np.tile(np.arange(2), nfc) + 2 * cell
    return {"lambda": (np.unique(lam_keys.astype(np.int64)), (nfc, 2 * nfc)),
            "u_m": jump_pattern(model, np.arange(nfc))}


def selector(n: int, k: int) -> sps.csr_matrix:
    """Picks component ``k`` of interleaved 2-vectors (n x 2n)."""
    return sps.csr_matrix((np.ones(n), (np.arange(n), 2 * np.arange(n) + k)), shape=(n, 2 * n))


CONTACT = _register_builtin(Contact())
