"""Effects: simulate only what a scene calls for (DESIGN §5).

Each effect is a plain record that declares the unknowns and equations it adds, the operators
that must be discretized for it and the residual terms it contributes (by name; the terms
themselves live in ``equations/model_residual.py``). :func:`resolve` turns the scene's switches
into the active set and rejects impossible combinations; :func:`layout` builds the union of
unknowns and equations for a grid, so a scene without fractures has no fracture, interface or
contact unknowns and a scene without flow has no pressure unknowns and no flow operators.
"""
from __future__ import annotations

from dataclasses import dataclass

from ..grids.mdgrid import MixedDimensionalGrid
from .dofs import DofMap


class EffectError(ValueError):
    """An effect combination the scene cannot support (the message names it)."""


@dataclass(frozen=True)
class Effect:
    """What one effect adds: unknowns, equations (per cell kind), operators and terms."""

    name: str
    requires: tuple[str, ...]
    unknowns: tuple[tuple[str, str, int], ...]  # (name, lives on, components)
    equations: tuple[tuple[str, str, int], ...]
    operators: tuple[str, ...]
    terms: tuple[str, ...]


#: Where unknowns and equations live: matrix cells, interface cells or fracture cells.
MATRIX, INTERFACE, FRACTURE = "matrix", "interface", "fracture"

EFFECTS: dict[str, Effect] = {e.name: e for e in (
    Effect("mechanics", (), ((("u", MATRIX, 2)), ("u_m", INTERFACE, 2)),
           (("momentum", MATRIX, 2), ("force_balance", INTERFACE, 2)), ("mpsa",),
           ("momentum: div T(u, u_m)", "force_balance: wall traction T(u, u_m)")),
    Effect("contact", ("mechanics",), (("lambda", FRACTURE, 2),),
           (("contact_normal", FRACTURE, 1), ("contact_tangential", FRACTURE, 1)), (),
           ("force_balance: contact traction", "contact_normal: C_n", "contact_tangential: lambda_t = 0")),
    Effect("friction", ("contact",), (), (), (), ("contact_tangential: Coulomb C_t",)),
    Effect("dilation", ("friction",), (), (), (), ("contact_normal: gap g0 + tan(theta)|[u - u0]_t|",)),
    Effect("flow", (), (("p", MATRIX, 1), ("p_f", FRACTURE, 1), ("v_m", INTERFACE, 1)),
           (("matrix_mass", MATRIX, 1), ("fracture_mass", FRACTURE, 1), ("interface_flux", INTERFACE, 1)),
           ("mpfa", "fracture_flow"),
           ("matrix_mass: accumulation + div F", "fracture_mass: accumulation + div F_f - sum v_m",
            "interface_flux: v_m law", "force_balance: fracture pressure (with mechanics)",
            "momentum: Biot pressure force (with mechanics)", "matrix_mass: Biot storage (with mechanics)")),
    Effect("gravity", (), (), (), (), ("momentum: bulk weight", "matrix_mass/fracture_mass: rho g in the fluxes")),
    Effect("fluid_compressibility", ("flow",), (), (), (), ("rho = rho_ref exp(c (p - p_ref))",)),
)}


def resolve(switches: dict[str, bool], has_fractures: bool) -> tuple[str, ...]:
    """Active effect names (in registry order); raise :class:`EffectError` on impossible sets."""
    unknown = sorted(set(switches) - set(EFFECTS))
    if unknown:
        raise EffectError(f"unknown effects {unknown}; known: {sorted(EFFECTS)}")
    on = {k for k, v in switches.items() if v}
    if "contact" in on and not has_fractures:
        raise EffectError("effect 'contact' needs fractures, but the scene has none")
    for name in on:
        missing = [r for r in EFFECTS[name].requires if r not in on]
        if missing:
            raise EffectError(f"effect '{name}' needs {missing} ({name} without {missing[0]})")
    if not on & {"mechanics", "flow"}:
        raise EffectError("a scene needs at least one of the effects 'mechanics' and 'flow'")
    return tuple(n for n in EFFECTS if n in on)


def layout(effects: tuple[str, ...], mdg: MixedDimensionalGrid, num_rigid: int = 0) -> tuple[DofMap, DofMap]:
    """(unknowns, equations) of the active effects on ``mdg``; fracture blocks vanish without fractures."""
    counts = {MATRIX: mdg.matrix.num_cells, INTERFACE: mdg.interface.num_cells, FRACTURE: mdg.fracture.num_cells}
    unk: dict[str, int] = {}
    eqs: dict[str, int] = {}
    comp: dict[str, int] = {}
    for name in effects:
        e = EFFECTS[name]
        for target, items in ((unk, e.unknowns), (eqs, e.equations)):
            for var, where, k in items:
                if counts[where]:
                    target[var] = k * counts[where]
                    comp[var] = k
    if num_rigid:
        unk["rigid"] = eqs["rigid"] = num_rigid
    return DofMap.from_dict(unk, comp), DofMap.from_dict(eqs, comp)


def operators_needed(effects: tuple[str, ...]) -> set[str]:
    """The discretizations the active effects use ('biot' when mechanics and flow are both on)."""
    ops = {o for n in effects for o in EFFECTS[n].operators}
    if {"mechanics", "flow"} <= set(effects):
        ops.add("biot")
    return ops
