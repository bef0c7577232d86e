"""Fractured linear elasticity with frictional contact: unknowns, residual, one Newton step.

Unknowns are increments ``dX`` over a reference ``X0`` (all zero unless given):
``u`` (2 per matrix cell), ``u_m`` (2 per interface cell, global frame), ``lambda`` (2 per
fracture cell, local (t, n) frame, nondimensional: traction / ``t_char``) and, where the outer
boundary leaves rigid modes free, ``rigid`` (Lagrange multipliers, one per free mode).

Equations: ``momentum`` (2 per cell), ``force_balance`` (2 per interface cell), and per fracture
cell ``contact_normal`` and ``contact_tangential`` (DESIGN §3; ``constitutive/contact.py``).
Effects: ``contact=False`` gives open, traction-free fractures (no ``lambda``);
``friction=False`` gives ``lambda_t = 0``; ``dilation`` adds ``tan(theta) |[u - u0]_t|`` to the gap.
The slip in the friction law is the tangential jump increment over the step,
``[dX_m - dX_m,prev]_t``; the gap, aperture and normal jump use ``[u - u0]``.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sps

from ..ad import AdArray
from ..ad import functions as af
from ..constitutive.contact import (contact_state, normal_complementarity, tangential_complementarity,
                                    tangential_return_map)
from ..solvers.linear import DirectSolver
from ..solvers.newton import NewtonOptions, NewtonResult, newton
from .dofs import DofMap, stack
from .mechanics import (MechanicsOperators, face_tractions, floating_blocks,
                        interface_force_balance, momentum_balance, reject_floating_blocks, rigid_constraints)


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


def default_contact_constant(youngs_modulus: float, length: float, t_char: float, scale: float = 1.0) -> float:
    """c = scale / u_char with u_char = L t_char / E (METHODS §1.2 scaling)."""
    return scale * youngs_modulus / (length * t_char)


@dataclass(eq=False)
class ContactMechanics:
    """Residual and Newton solve of the fractured elasticity problem with contact."""

    ops: MechanicsOperators
    params: ContactParameters
    unknowns: DofMap = field(init=False)
    equations: DofMap = field(init=False)

    def __post_init__(self) -> None:
        self._solver = None
        self.forced: np.ndarray | None = None  # per-cell forced contact branch (Newton cycling guard)
        mdg = self.ops.mdg
        nc, nm, nfc = mdg.matrix.num_cells, mdg.interface.num_cells, mdg.fracture.num_cells
        if self.params.tangential_form not in ("complementarity", "return_map"):
            raise ValueError(f"solver tangential form {self.params.tangential_form!r} is not "
                             "'complementarity' or 'return_map'")
        u = {"u": 2 * nc, "u_m": 2 * nm}
        comp = {"u": 2, "u_m": 2, "lambda": 2}
        e = {"momentum": 2 * nc, "force_balance": 2 * nm}
        if self.params.contact and nfc:
            u["lambda"] = 2 * nfc
            e["contact_normal"] = nfc
            e["contact_tangential"] = nfc
        elif nfc:
            reject_floating_blocks(mdg)
        if self.ops.num_rigid:
            u["rigid"] = self.ops.num_rigid
            e["rigid"] = self.ops.num_rigid
        self.unknowns = DofMap.from_dict(u, comp)
        self.equations = DofMap.from_dict(e, {"momentum": 2, "force_balance": 2})
        self._t_sel = _selector(nfc, 0)
        self._n_sel = _selector(nfc, 1)

    # ------------------------------------------------------------------ residual
    def residual(self, dx: np.ndarray, dx_prev: np.ndarray, x0: np.ndarray, bc_values: np.ndarray,
                 body_force: np.ndarray | None = None, p_f: np.ndarray | None = None
                 ) -> dict[str, AdArray]:
        """G(dX; dX_prev, X0): named equation blocks as AdArrays (derivatives w.r.t. dX)."""
        p = self.params
        v = self.unknowns.ad_variables(dx)
        ref = self.unknowns.split(x0)
        prev = self.unknowns.split(dx_prev)
        u = v["u"] + ref["u"]
        u_m = v["u_m"] + ref["u_m"]
        t = face_tractions(self.ops, u, u_m, bc_values)
        lam = v["lambda"] + ref["lambda"] if "lambda" in v else None
        out = {
            "momentum": momentum_balance(self.ops, t, body_force, p.t_char, v.get("rigid")),
            "force_balance": interface_force_balance(self.ops, t, lam, p.t_char, p_f),
        }
        if lam is not None:
            cn, ct = contact_equations(self.ops, p, lam, v["u_m"], prev["u_m"], self._t_sel, self._n_sel,
                                       self.forced)
            out["contact_normal"], out["contact_tangential"] = cn, ct
        if "rigid" in v:
            out["rigid"] = rigid_constraints(self.ops, v["u"])
        return out

    def assemble(self, dx, dx_prev, x0, bc_values, body_force=None, p_f=None) -> tuple[np.ndarray, sps.csr_matrix]:
        eqs = self.residual(dx, dx_prev, x0, bc_values, body_force, p_f)
        return stack(eqs, self.equations, self.unknowns)

    # ------------------------------------------------------------------ states
    def states(self, dx: np.ndarray, dx_prev: np.ndarray, x0: np.ndarray) -> np.ndarray:
        """0 open / 1 stick / 2 slip per fracture cell (logging and flip detection)."""
        if "lambda" not in self.unknowns.names:
            return np.zeros(self.ops.mdg.fracture.num_cells, dtype=np.int8)
        d, d0, dp = (self.unknowns.split(a) for a in (dx, x0, dx_prev))
        lam = (d["lambda"] + d0["lambda"]).reshape(-1, 2)
        slip = (self.ops.jump @ (d["u_m"] - dp["u_m"])).reshape(-1, 2)[:, 0]
        return contact_state(lam[:, 1], lam[:, 0], slip * self.params.c,
                             np.broadcast_to(self.params.friction, lam.shape[:1]))

    # ------------------------------------------------------------------ solve
    def solve_step(self, dx_prev: np.ndarray, x0: np.ndarray, bc_values: np.ndarray,
                   body_force: np.ndarray | None = None, p_f: np.ndarray | None = None,
                   options: NewtonOptions = NewtonOptions(), dx_guess: np.ndarray | None = None) -> NewtonResult:
        """Solve G(dX; dX_prev, X0) = 0 by semi-smooth Newton from ``dx_guess``.

        The default guess is ``dX_prev``; from a stress-free start (every contact traction and
        interface displacement zero) the fractures start closed at one characteristic traction of compression (``lambda =
        (0, -1)``, as PorePy does): from ``lambda = 0`` the friction bound is zero, every cell
        would start in the open tangential branch and the first Newton matrix would be singular
        whenever the blocks can slide. Cells that are open in a nonzero reference stay open.
        """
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
        guess = dx_prev.copy()
        if "lambda" in self.unknowns.names:
            sl, sm = self.unknowns.slice("lambda"), self.unknowns.slice("u_m")
            if not np.any(x0[sl] + dx_prev[sl]) and not np.any(x0[sm] + dx_prev[sm]):  # stress-free start
                g = guess[sl].reshape(-1, 2)
                g[:, 1] -= 1.0
                guess[sl] = g.ravel()
        return guess

    def increment_scale(self) -> np.ndarray:
        """Nondimensionalizes the Newton increment: displacements by 1/c (u_char), lambda by 1."""
        s = self.unknowns.zeros()
        for k in ("u", "u_m"):
            s[k][:] = self.params.c
        for k in ("lambda", "rigid"):
            if k in s:
                s[k][:] = 1.0
        return self.unknowns.join(s)

    def describe_equations(self, indices: np.ndarray) -> str:
        return self._with_blocks(self.equations.describe(indices))

    def describe(self, indices: np.ndarray) -> str:
        return self._with_blocks(self.unknowns.describe(indices))

    def _with_blocks(self, text: str) -> str:
        blocks = floating_blocks(self.ops.mdg)
        if blocks.size:
            text += f" (blocks {blocks[:10].tolist()} are cut out by fractures and held only by contact)"
        return text

    def zeros(self) -> np.ndarray:
        return np.zeros(self.unknowns.total)

    def split(self, x: np.ndarray) -> dict[str, np.ndarray]:
        return self.unknowns.split(x)


def contact_equations(ops: MechanicsOperators, p: ContactParameters, lam: AdArray, du_m: AdArray,
                      du_m_prev: np.ndarray, t_sel: sps.csr_matrix, n_sel: sps.csr_matrix,
                      forced: np.ndarray | None = None) -> tuple[AdArray, AdArray]:
    """(C_n, C_t) per fracture cell from the total traction ``lam`` (nondimensional) and the
    interface displacement increments over the reference ``du_m`` (and at the previous step).

    ``forced`` (per fracture cell, -1 free, else 0 open / 1 stick / 2 slip) selects the branch
    of frozen cells (the Newton state-cycling guard); ``None``: all free."""
    jump = ops.jump @ du_m  # [u - u0] in the local frame
    jump_t, jump_n = t_sel @ jump, n_sel @ jump
    slip = jump_t - t_sel @ (ops.jump @ du_m_prev)
    lam_t, lam_n = t_sel @ lam, n_sel @ lam
    gap = af.abs(jump_t) * np.tan(p.dilation_angle) if p.dilation else np.zeros(jump_n.val.size)
    a_mech = jump_n + p.reference_aperture
    cn = normal_complementarity(lam_n, a_mech, gap, p.c, forced=forced)
    if not p.friction_on:
        ct = lam_t
    elif p.tangential_form == "return_map":
        ct = tangential_return_map(lam_t, slip, lam_n, p.friction, p.c, forced=forced)
    else:
        ct = tangential_complementarity(lam_t, slip, lam_n, p.friction, p.c, p.open_tol, forced=forced)
    return cn, ct


def _selector(n: int, k: int) -> sps.csr_matrix:
    """Picks component ``k`` of interleaved 2-vectors (n x 2n)."""
    return sps.csr_matrix((np.ones(n), (np.arange(n), 2 * np.arange(n) + k)), shape=(n, 2 * n))
