"""Fractured linear elasticity with frictional contact on given operators, built from the effects.

:class:`ContactMechanics` is the model of the effects ``mechanics``, ``contact``, ``friction``
and ``dilation`` — the same effect objects that :class:`refstate_dfm.model.Model` assembles —
for problems whose boundary data are not a scene's (the verification cases of
``verification/problems.py``: Sneddon's crack with the exact far field on the box, contact
patches). The operators are given (:func:`~refstate_dfm.equations.mechanics.build_mechanics_operators`);
the boundary data, a body force and a fracture pressure ``p_f`` on the walls are per-call data.

Unknowns are increments ``dX`` over a reference ``X0`` (all zero unless given): ``u``, ``u_m``,
``lambda`` (nondimensional: traction / ``t_char``) and, where the outer boundary leaves rigid
modes free, ``rigid``. ``contact=False`` gives open, traction-free fractures (no ``lambda``);
``friction_on=False`` gives ``lambda_t = 0``; ``dilation`` adds ``tan(theta) |[u - u0]_t|`` to the gap.
"""
from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
import scipy.sparse as sps

from ..ad import AdArray
from ..constitutive.laws import LawSet
from ..constitutive.reference import ReferenceState
from ..solvers.linear import DirectSolver
from ..solvers.newton import NewtonOptions, NewtonResult, newton
from . import effects as fx
from .contact import CONTACT, default_contact_constant
from .dilation import DILATION
from .dofs import stack
from .friction import FRICTION, TANGENTIAL_FORMS
from .loads import MechanicsLoads
from .mechanics import MECHANICS, MechanicsOperators, floating_blocks_note, reject_floating_blocks
from .parameters import Parameters

__all__ = ["ContactMechanics", "ContactParameters", "default_contact_constant"]


@dataclass(frozen=True)
class ContactParameters:
    """Contact data and scaling. ``c`` is the numerical constant (1/m): by default
    ``contact_constant_scale / u_char`` with ``u_char = L t_char / E``."""

    friction: np.ndarray | float = 0.6
    dilation_angle: float = 0.0
    reference_aperture: np.ndarray | float = 0.0  # a_mech,0
    t_char: float = 1.0e6
    c: float = 1.0
    contact: bool = True
    friction_on: bool = True
    dilation: bool = False
    tangential_form: str = "return_map"  # or "complementarity" (PorePy's form; see docs/contact_mechanics.md)
    open_tol: float = 1e-10


class ContactMechanics:
    """Residual and Newton solve of the fractured elasticity problem with contact (module docstring)."""

    def __init__(self, ops: MechanicsOperators, params: ContactParameters) -> None:
        if params.tangential_form not in TANGENTIAL_FORMS:
            raise ValueError(f"solver tangential form {params.tangential_form!r} is not "
                             "'complementarity' or 'return_map'")
        self.ops, self.contact_params = ops, params
        self.mdg = ops.mdg
        self.has_fractures = self.mdg.fracture.num_cells > 0
        on = ["mechanics"]
        if params.contact and self.has_fractures:
            on += ["contact"] + (["friction"] if params.friction_on else [])
            on += ["dilation"] if params.friction_on and params.dilation else []
        elif self.has_fractures:
            reject_floating_blocks(self.mdg)
        self.effects = tuple(on)
        self.couplings: tuple[str, ...] = ()
        self.parts = [{"mechanics": MECHANICS, "contact": CONTACT, "friction": FRICTION,
                       "dilation": DILATION}[n] for n in on]
        self.params = Parameters(friction=params.friction, dilation_angle=params.dilation_angle,
                                 residual_aperture=1.0, normal_permeability=1.0,
                                 reference_aperture=params.reference_aperture, biot_alpha=0.0, porosity=0.0,
                                 t_char=params.t_char, c=params.c)
        self.laws = LawSet.from_names({})
        self.operators: dict[str, object] = {}
        self.config: dict[str, object] = {}
        self.providers = fx.Providers()
        self._contributions: dict[str, list] = {}
        self.mech_loads = MechanicsLoads(bc=ops.bc, values=np.zeros(ops.disc.bound_stress.shape[1]), body_force=None)
        MECHANICS.attach(self, ops)
        for part in self.parts[1:]:
            part.configure(self)
        for part in self.parts[1:]:
            part.setup(self)
        self.unknowns, self.equations = fx.layout(self.parts, self.mdg, {"rigid": ops.num_rigid})
        self.forced: np.ndarray | None = None  # per-cell forced contact branch (Newton cycling guard)
        self._solver: DirectSolver | None = None

    # ------------------------------------------------------------------ what effects ask
    def option(self, key: str):
        return {"solver.tangential_form": self.contact_params.tangential_form}[key]

    def contribute(self, name: str, fn, owner: str) -> None:
        self._contributions.setdefault(name, []).append((owner, fn))

    # ------------------------------------------------------------------ residual
    def residual(self, dx: np.ndarray, dx_prev: np.ndarray, x0: np.ndarray, bc_values: np.ndarray,
                 body_force: np.ndarray | None = None, p_f: np.ndarray | None = None) -> dict[str, AdArray]:
        """G(dX; dX_prev, X0): named equation blocks as AdArrays (derivatives w.r.t. dX)."""
        U = self.unknowns
        v = U.ad_variables(dx)
        ref = ReferenceState(values=U.split(x0))
        prev = U.split(dx_prev)
        X = {k: v[k] + ref.values[k] for k in U.names}
        Xp = {k: prev[k] + ref.values[k] for k in U.names}
        self.mech_loads = replace(self.mech_loads, values=np.asarray(bc_values, dtype=float))
        p = self.params if self.forced is None else replace(self.params, contact_branch=self.forced)
        ev = fx.Evaluation(self, v, prev, X, Xp, ref, np.inf, p, True)
        for part in self.parts:
            part.residual(ev)
        bal = self.operators["balance"]
        if body_force is not None:  # a given weight (as equations/gravity.py adds the scene's)
            ev.add("momentum", (bal.momentum_scale @ np.asarray(body_force, dtype=float)) * (1.0 / p.t_char))
        if p_f is not None and self.has_fractures:  # a given fracture pressure on the walls
            wall = (bal.force_scale @ self.ops.pressure_to_mortar) @ np.asarray(p_f, dtype=float)
            ev.add("force_balance", wall * (1.0 / p.t_char))
        return ev.eqs

    def assemble(self, dx, dx_prev, x0, bc_values, body_force=None, p_f=None) -> tuple[np.ndarray, sps.csr_matrix]:
        eqs = self.residual(dx, dx_prev, x0, bc_values, body_force, p_f)
        return stack(eqs, self.equations, self.unknowns)

    # ------------------------------------------------------------------ states
    def states(self, dx: np.ndarray, dx_prev: np.ndarray, x0: np.ndarray) -> np.ndarray:
        """0 open / 1 stick / 2 slip per fracture cell (logging and flip detection)."""
        if "lambda" not in self.unknowns.names:
            return np.zeros(self.mdg.fracture.num_cells, dtype=np.int8)
        U = self.unknowns
        return CONTACT.states(self, U.split(dx), U.split(dx_prev), ReferenceState(values=U.split(x0)),
                              replace(self.params, friction=np.broadcast_to(self.params.friction,
                                                                            (self.mdg.fracture.num_cells,))))

    # ------------------------------------------------------------------ solve
    def solve_step(self, dx_prev: np.ndarray, x0: np.ndarray, bc_values: np.ndarray,
                   body_force: np.ndarray | None = None, p_f: np.ndarray | None = None,
                   options: NewtonOptions = NewtonOptions(), dx_guess: np.ndarray | None = None) -> NewtonResult:
        """Solve G(dX; dX_prev, X0) = 0 by semi-smooth Newton from ``dx_guess`` (default
        :meth:`initial_guess`: the effects' first guesses, e.g. closed fractures from a
        stress-free start)."""
        start = self.initial_guess(dx_prev, x0) if dx_guess is None else dx_guess

        def freeze(branches: np.ndarray) -> None:  # the state-cycling guard's hook
            self.forced = branches if np.any(branches >= 0) else None

        try:
            return newton(lambda x: self.assemble(x, dx_prev, x0, bc_values, body_force, p_f), start, options,
                          increment_scale=self.increment_scale(),
                          state=lambda x: self.states(x, dx_prev, x0),
                          describe=self.describe_equations, describe_unknowns=self.describe,
                          solver=self._direct_solver(options.linear_solver), freeze=freeze)
        finally:
            self.forced = None

    def _direct_solver(self, backend: str) -> DirectSolver:
        """One reusable solver per problem (a pardiso handle is costly to create)."""
        if self._solver is None or self._solver.requested != backend:
            self._solver = DirectSolver(backend, equilibrate=True)  # as Model: rows scaled once only
        return self._solver

    def initial_guess(self, dx_prev: np.ndarray, x0: np.ndarray) -> np.ndarray:
        return fx.first_guess(self, dx_prev, ReferenceState(values=self.unknowns.split(x0)))

    def increment_scale(self) -> np.ndarray:
        """Nondimensionalizes the Newton increment (the effects' scales: displacements by c, lambda by 1)."""
        return fx.increment_scale(self)

    def describe_equations(self, indices: np.ndarray) -> str:
        return self._with_blocks(self.equations.describe(indices))

    def describe(self, indices: np.ndarray) -> str:
        return self._with_blocks(self.unknowns.describe(indices))

    def _with_blocks(self, text: str) -> str:
        return floating_blocks_note(self.mdg, text)

    def zeros(self) -> np.ndarray:
        return np.zeros(self.unknowns.total)

    def split(self, x: np.ndarray) -> dict[str, np.ndarray]:
        return self.unknowns.split(x)
