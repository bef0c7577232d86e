"""Check the contact conditions of a state, cell by cell, independently of how it was computed.

``check_contact_conditions(model, reference, dx, dx_prev, params)`` evaluates, on the state
X = X0 + dX, every condition the frictional contact laws stand for (DESIGN §3; the conventions
of ``constitutive/contact.py``: tension positive, contact means ``lambda_n < 0``, local frame
(t, n), ``[u]_n > 0`` opens, the friction law's trial traction ``tau = lambda_t + c s`` with the
slip increment ``s`` over the step, so in slip ``lambda_t = b s/|s|`` is *aligned* with ``s``).

Everything is unscaled by the solver's row scaling and nondimensional in the units of the
model: tractions in ``t_char`` (``lambda``), displacements in ``u_char = 1/c`` (``c * jump``).
Per fracture cell, with ``g`` the normal gap the normal law sees (``[u - u0]_n + a_mech,0``
minus the gap of the scene's normal law (2b): the dilation term ``tan(theta) |[u - u0]_t|``, and the
Barton-Bandis closure if it is the law), both from the model's laws, and ``b = mu max(-lambda_n, 0)``:

=====================  =============================================================
``normal_traction``    ``max(lambda_n, 0)``: no tension in contact
``gap``                ``max(-c g, 0)``: no interpenetration
``complementarity``    ``min(max(-lambda_n, 0), max(c g, 0))``: closed cells have no gap, open
                       cells no traction (``lambda_n g = 0``)
``coulomb``            ``max(|lambda_t| - b, 0)`` (``|lambda_t|`` with friction off)
``stick``              ``min(max(b - |lambda_t|, 0), c |s|)``: inside the cone there is no slip,
                       a slipping cell is on the cone
``slip_direction``     ``min(c |s|, max(-lambda_t sign(s), 0))``: slip along the traction
``residual_normal``    ``|C_n|``, the model's own normal contact row at X
``residual_tangential`` ``|C_t|``, its tangential row
=====================  =============================================================

Non-finite values anywhere in the state make ``finite`` false and ``max_violation`` infinite.
One global condition guards the equilibrium itself: with traction boundaries the rigid modes
are removed by Lagrange multipliers whose reaction force must stay at the discretization
defect of weak-symmetry MPSA (measured up to 1.6e-4 of the load, docs/robustness.md).
``rigid_reaction`` = ``|C^T mu t_char|_1 / (|Neumann boundary forces|_1 + |body force|_1)``; a
state with no equilibrium (a block sliding without bound) can only be "held" by these reactions
and is caught by ``ok`` (``reaction_tol``, default 1e-2).
For a naive reference (laws expanded around the stress-free state) the conditions are
evaluated with the naive laws; its default ``dx_prev`` is the state itself (a state at rest).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

#: the conditions, in the order they are reported
CONDITIONS = ("normal_traction", "gap", "complementarity", "coulomb", "stick", "slip_direction",
              "residual_normal", "residual_tangential")

#: Default tolerance of :meth:`ContactCheck.ok` (nondimensional: 1e-6 t_char, 1e-6 u_char). The
#: initializer stops at a scaled increment rms of 1e-8 and Newton at a scaled residual of 1e-10;
#: the largest single-cell violation of a converged state measured on the hard cases and the
#: property sweep is 3e-11 (docs/robustness.md), so 1e-6 leaves over four orders of margin and
#: still catches a violation of one pascal at t_char = 1 MPa.
DEFAULT_TOL = 1e-6
#: Default bound of the rigid-mode reaction relative to the load: 6 x the largest MPSA
#: weak-symmetry defect measured on a converged state (1.6e-3 on the property sweep's coarsest
#: meshes, decreasing with h: 5.4e-4 and 1.6e-4 at h/2 and h/4; <= 1.6e-4 on the hard cases)
#: and 3 x below the smallest reaction of a state without equilibrium (3.4e-2, not decreasing
#: with h; docs/robustness.md).
REACTION_TOL = 1e-2


@dataclass(frozen=True, eq=False)
class ContactCheck:
    """Per-cell violations (nondimensional, >= 0) of each condition of :data:`CONDITIONS`."""

    violations: dict[str, np.ndarray]
    finite: bool
    nonfinite: dict[str, np.ndarray] = field(default_factory=dict)  # unknown -> entries that are not finite
    states: np.ndarray | None = None  # 0 open / 1 stick / 2 slip per fracture cell
    rigid_reaction: float | None = None  # rigid-mode reaction / load (None: no rigid multipliers)

    @property
    def num_cells(self) -> int:
        return next(iter(self.violations.values())).size if self.violations else 0

    @property
    def worst(self) -> dict[str, float]:
        """Largest violation per condition (0 without fracture cells; inf where non-finite)."""
        return {k: (float(np.max(np.where(np.isfinite(v), v, np.inf))) if v.size else 0.0)
                for k, v in self.violations.items()}

    @property
    def max_violation(self) -> float:
        if not self.finite:
            return float("inf")
        return max(self.worst.values(), default=0.0)

    def worst_cells(self, n: int = 5) -> list[tuple[int, str, float]]:
        """The ``n`` largest (cell, condition, violation) triples, largest first."""
        rows = [(int(c), k, float(v[c])) for k, v in self.violations.items()
                for c in np.argsort(-np.nan_to_num(v, nan=np.inf))[:n]]
        rows = [r for r in rows if r[2] > 0 or not np.isfinite(r[2])]
        rows.sort(key=lambda r: -np.nan_to_num(r[2], nan=np.inf))
        return rows[:n]

    def reaction_ok(self, reaction_tol: float = REACTION_TOL) -> bool:
        return self.rigid_reaction is None or self.rigid_reaction <= reaction_tol

    def ok(self, tol: float = DEFAULT_TOL, reaction_tol: float = REACTION_TOL) -> bool:
        """Finite, every condition satisfied to ``tol`` and the rigid reaction below ``reaction_tol``."""
        return self.finite and self.max_violation <= tol and self.reaction_ok(reaction_tol)

    def describe(self, tol: float = DEFAULT_TOL, reaction_tol: float = REACTION_TOL) -> str:
        """One line: ok or which conditions fail where."""
        if not self.finite:
            where = ", ".join(f"{k} at {v[:10].tolist()}" for k, v in self.nonfinite.items())
            return f"non-finite values: {where}"
        bad = [f"{k} {v:.2e}" for k, v in self.worst.items() if v > tol]
        if not self.reaction_ok(reaction_tol):
            bad.append(f"rigid-mode reaction {self.rigid_reaction:.2e} of the load > {reaction_tol:g} "
                       "(no equilibrium: the state is held by the rigid-mode multipliers)")
        if not bad:
            return f"contact conditions hold (max violation {self.max_violation:.2e} <= {tol:g})"
        cells = ", ".join(f"cell {c} {k} {v:.2e}" for c, k, v in self.worst_cells())
        return f"contact conditions violated: {'; '.join(bad)} (worst: {cells})"


def evaluate_conditions(lam_t: np.ndarray, lam_n: np.ndarray, gap: np.ndarray, slip: np.ndarray,
                        friction: np.ndarray | float, *, friction_on: bool = True,
                        residual_normal: np.ndarray | None = None,
                        residual_tangential: np.ndarray | None = None) -> dict[str, np.ndarray]:
    """The violations of :data:`CONDITIONS` from nondimensional per-cell arrays: tractions in
    t_char, ``gap`` and ``slip`` (the slip increment) already multiplied by c."""
    lam_t, lam_n, gap, slip = (np.asarray(a, dtype=float) for a in (lam_t, lam_n, gap, slip))
    n = lam_n.size
    mu = np.broadcast_to(np.asarray(friction, dtype=float), (n,))
    press = np.maximum(-lam_n, 0.0)
    out = {
        "normal_traction": np.maximum(lam_n, 0.0),
        "gap": np.maximum(-gap, 0.0),
        "complementarity": np.minimum(press, np.maximum(gap, 0.0)),
    }
    abs_t = np.abs(lam_t)
    if friction_on:
        b = mu * press
        out["coulomb"] = np.maximum(abs_t - b, 0.0)
        out["stick"] = np.minimum(np.maximum(b - abs_t, 0.0), np.abs(slip))
        out["slip_direction"] = np.minimum(np.abs(slip), np.maximum(-lam_t * np.sign(slip), 0.0))
    else:
        out["coulomb"] = abs_t
        out["stick"] = np.zeros(n)
        out["slip_direction"] = np.zeros(n)
    out["residual_normal"] = np.zeros(n) if residual_normal is None else np.abs(residual_normal)
    out["residual_tangential"] = np.zeros(n) if residual_tangential is None else np.abs(residual_tangential)
    return out


def check_contact_conditions(model, reference, dx: np.ndarray | None = None, dx_prev: np.ndarray | None = None,
                             params=None) -> ContactCheck:
    """The contact conditions of ``model`` at X = ``reference`` + ``dx`` (see the module docstring).

    ``dx_prev`` is the previous step's increment (the slip increment is ``[dx - dx_prev]_t``);
    default zero (fixed point) or the state itself (naive reference). ``params`` are the model
    parameters to check against (default ``model.params``; pass the scheduled ones, e.g.
    ``initialization.fixed_point.parameters_at``, when a schedule ended on another value).
    """
    p = model.params if params is None else params
    U = model.unknowns
    total = U.total
    naive = reference.meta.get("laws_reference") == "stress_free"
    if naive:
        base = reference.meta["increments"]
        law_ref = model.zero_reference()
        d = base.copy() if dx is None else base + dx
        d_prev = d.copy() if dx_prev is None else base + dx_prev
    else:
        law_ref = reference
        d = np.zeros(total) if dx is None else np.asarray(dx, dtype=float)
        d_prev = np.zeros(total) if dx_prev is None else np.asarray(dx_prev, dtype=float)
    state = model.state_values(law_ref, d)
    nonfinite = {k: np.flatnonzero(~np.isfinite(v)) for k, v in state.items()}
    nonfinite = {k: v for k, v in nonfinite.items() if v.size}
    finite = not nonfinite
    reaction = _rigid_reaction(model, state, p) if finite else None
    nfc = model.mdg.fracture.num_cells
    if not (model.contact and nfc):
        return ContactCheck({k: np.zeros(0) for k in CONDITIONS}, finite, nonfinite, rigid_reaction=reaction)
    parts, prev = U.split(d), U.split(d_prev)
    jump_op = model.operators["mechanics"].jump
    lam = state["lambda"].reshape(-1, 2)
    jump = (jump_op @ parts["u_m"]).reshape(-1, 2)  # [u - u0], local (t, n)
    slip = (jump_op @ (parts["u_m"] - prev["u_m"])).reshape(-1, 2)[:, 0]
    # a_mech - g by the model's own laws (2a), (2b) (the contact effect's normal gap)
    ng = model.part("contact").normal_gap(model.evaluation(d, d_prev, law_ref, np.inf, p, jacobian=False))
    gap = np.asarray(ng.aperture_mech.val) - np.asarray(getattr(ng.gap, "val", ng.gap))
    res_n = res_t = None
    if finite:
        eqs = model.residual(d, d_prev, law_ref, model.scene.initialization.pseudo_time_step, p, jacobian=False)
        res_n, res_t = np.asarray(eqs["contact_normal"].val), np.asarray(eqs["contact_tangential"].val)
    viol = evaluate_conditions(lam[:, 0], lam[:, 1], gap * p.c, slip * p.c, p.friction,
                               friction_on="friction" in model.effects,
                               residual_normal=res_n, residual_tangential=res_t)
    if not finite:
        bad = ~(np.isfinite(lam).all(axis=1) & np.isfinite(jump).all(axis=1))
        for v in viol.values():
            v[bad] = np.inf
    states = model.contact_states(d, d_prev, law_ref, p) if finite else None
    return ContactCheck(viol, finite, nonfinite, states, reaction)


def _rigid_reaction(model, state: dict[str, np.ndarray], p) -> float | None:
    """|rigid-mode reaction|_1 / (|Neumann boundary forces|_1 + |body force|_1) at the state."""
    if not model.mech or "rigid" not in state:
        return None
    ops, loads = model.operators["mechanics"], model.mech_loads
    reaction = np.abs(ops.rigid.T @ state["rigid"] * p.t_char).sum()
    g = model.mdg.matrix
    boundary = np.zeros((g.num_faces, 2), dtype=bool)
    outer = (model.mdg.face_side >= 0) & (model.mdg.face_side < 4)
    boundary[outer] = True
    neumann = boundary & ~np.asarray(loads.bc.dirichlet)
    load = np.abs(loads.values.reshape(-1, 2)[neumann]).sum() * p.load_factor
    if loads.body_force is not None:
        load += np.abs(loads.body_force).sum() * p.load_factor
    return float(reaction / load) if load > 0 else (0.0 if reaction == 0 else float("inf"))
