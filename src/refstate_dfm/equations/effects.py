"""Effects: simulate only what a scene calls for (DESIGN §5).

An :class:`Effect` is one object in one module that owns what a piece of physics adds to the
model: its unknowns and equations (:class:`Var`, per cell kind), the operators it discretizes
(``setup``), its residual terms (``residual``, calling the laws of ``constitutive/``), its output
fields, its increment scales and its first-guess contribution. The model asks the active effects
in registry order and knows no physics itself (``model.py``). A :class:`Coupling` is an effect
between two others (``between``): it is active exactly when both are, and it is the one place
where that coupling lives (e.g. the Biot pressure force and storage, ``equations/poromechanics.py``).

Built-in effects (one module each, registered on import of :mod:`refstate_dfm.equations`):

============================  =====================================================================
``mechanics``                 u, u_m (+ rigid-mode multipliers); momentum and wall force balance
``contact``                   lambda; normal complementarity with the gap law; contact traction
                              on the walls; lambda_t = 0 unless ``friction``
``friction``                  the Coulomb tangential law (return map or complementarity)
``dilation``                  the dilation term tan(theta)|[u - u0]_t| of the gap (2b)
``flow``                      p, p_f, v_m; mass balances (4a), (4b) and the interface law (4d)
``gravity``                   body force rho_b g and rho g in the Darcy fluxes
``fluid_compressibility``     rho(p) of eq. (3e) (otherwise incompressible)
coupling ``poromechanics``    (mechanics, flow): Biot pressure force, storage from div u, the
                              MPSA consistency term, p in the stress
coupling ``wall_pressure``    (mechanics, flow) with fractures: the fracture pressure on the walls
``thermal``                   T, T_f, w_m; energy balances (conduction, upwind advection, exchange);
                              rho(p, T) and mu(T) for the flow
coupling ``thermo_mechanics`` (mechanics, thermal): thermal stress and porosity around X0
============================  =====================================================================

A new effect is one module: a subclass of :class:`Effect` registered with :func:`register_effect`
(``docs/adding_an_effect.md``); its scene table, if any, is a dataclass of ``_spec`` fields
(``table``), validated like every scene table.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np

from ..errors import InputError
from ..grids.mdgrid import MixedDimensionalGrid
from .dofs import DofMap

if TYPE_CHECKING:  # pragma: no cover
    from ..ad import AdArray
    from ..constitutive.reference import ReferenceState

#: Where unknowns and equations live: matrix cells, interface cells, fracture cells, or a
#: count the effect sets at setup (``Effect.counts``), placed after all cell-wise blocks.
MATRIX, INTERFACE, FRACTURE, GLOBAL = "matrix", "interface", "fracture", "global"


class EffectError(InputError):
    """An effect combination the scene cannot support (the message names it)."""


@dataclass(frozen=True)
class Var:
    """An unknown or an equation block: name, where it lives, components per cell."""

    name: str
    where: str
    components: int = 1


class Evaluation:
    """One evaluation of the residual G(dX; dX_prev, X0): what the effects' terms read and write.

    ``v``: the increments dX (AdArrays; without Jacobians for line-search trial points),
    ``prev``: dX_prev (arrays), ``X`` / ``Xp``: the totals X0 + dX and X0 + dX_prev, ``ref``: X0,
    ``params``: the step's :class:`~refstate_dfm.model.Parameters`. Terms are added per equation
    with :meth:`add`; quantities several effects use (the jump, the apertures, the porosity) are
    computed once per evaluation by :meth:`quantity` from the providers the effects registered.
    """

    __slots__ = ("model", "v", "prev", "X", "Xp", "ref", "dt", "params", "jacobian", "eqs", "_cache")

    def __init__(self, model, v, prev, X, Xp, ref, dt, params, jacobian: bool) -> None:
        self.model, self.v, self.prev, self.X, self.Xp = model, v, prev, X, Xp
        self.ref, self.dt, self.params, self.jacobian = ref, dt, params, jacobian
        self.eqs: dict[str, AdArray] = {}
        self._cache: dict[str, Any] = {}

    def add(self, equation: str, term) -> None:
        """Add ``term`` to the rows of ``equation`` (created by the first term)."""
        cur = self.eqs.get(equation)
        self.eqs[equation] = term if cur is None else cur + term

    def quantity(self, name: str):
        """The value of a provided quantity (cached per evaluation); KeyError if nobody provides it."""
        if name not in self._cache:
            self._cache[name] = self.model.providers[name](self)
        return self._cache[name]

    def has(self, name: str) -> bool:
        return name in self.model.providers


class Effect:
    """Base of all effects: declarations (class attributes) and no-op hooks.

    Subclasses set ``name``, ``requires``, ``unknowns``, ``equations`` (tuples of :class:`Var`),
    optionally ``table`` (a scene-table dataclass) and override the hooks they need. Hooks are
    called in registry order: every ``configure`` (choices other effects read, e.g. the gravity
    vector) before every ``setup`` (operators), then ``residual`` per evaluation.
    """

    name: ClassVar[str] = ""
    requires: ClassVar[tuple[str, ...]] = ()
    unknowns: ClassVar[tuple[Var, ...]] = ()
    equations: ClassVar[tuple[Var, ...]] = ()
    operators: ClassVar[tuple[str, ...]] = ()  # the discretizations its setup builds (declaration)
    table: ClassVar[type | None] = None  # the effect's own scene table (dataclass), if any
    needs_fractures: ClassVar[bool] = False
    summary: ClassVar[str] = ""  # one line: what it adds (``rd.effects()``)
    #: position in the registry (the order of hooks, unknowns and equations); registered effects
    #: without one come after the built-in ones, in registration order
    order: ClassVar[float] = float("inf")

    def default(self, switches: dict[str, bool], has_fractures: bool) -> bool:
        """Whether the effect is on when the scene does not say (registered effects: off)."""
        return False

    def configure(self, model) -> None:
        """Set choices other effects' setup reads (before any setup)."""

    def setup(self, model) -> None:
        """Discretize the operators this effect needs, once (``model.operators[...]``)."""

    def counts(self, model) -> dict[str, int]:
        """Sizes of this effect's :data:`GLOBAL` unknowns/equations (known after setup)."""
        return {}

    def residual(self, ev: Evaluation) -> None:
        """Add this effect's terms to ``ev`` (``ev.add(equation, term)``)."""

    def fields(self, model, ev: Evaluation, out: dict[str, np.ndarray]) -> None:
        """Add this effect's output fields of the state ``ev`` (``ev.X``) to ``out``."""

    def scales(self, model) -> dict[str, np.ndarray | float]:
        """Increment scales (Newton's nondimensional unknowns y = D dx) of this effect's unknowns."""
        return {}

    def first_guess(self, model, guess: dict[str, np.ndarray], ref: ReferenceState,
                    dx_prev: dict[str, np.ndarray]) -> None:
        """Adjust the Newton start ``guess`` (increments, by unknown) of a step in place."""

    def reference_guess(self, model) -> dict[str, np.ndarray]:
        """Values of this effect's unknowns for the initializer's improved first guess of X0
        (paper Remark 5; e.g. hydrostatic pressures)."""
        return {}


class Coupling(Effect):
    """An effect between two others: active exactly when both are (never switched by a scene)."""

    between: ClassVar[tuple[str, str]] = ("", "")
    needs_fractures: ClassVar[bool] = False

    def active(self, effects: tuple[str, ...], has_fractures: bool) -> bool:
        return set(self.between) <= set(effects) and (has_fractures or not self.needs_fractures)


EFFECTS: dict[str, Effect] = {}
COUPLINGS: dict[str, Coupling] = {}
_BUILTIN_LOADED = [False]


def _load_builtin() -> None:
    """Import the built-in effect modules once (they register themselves)."""
    if not _BUILTIN_LOADED[0]:
        _BUILTIN_LOADED[0] = True
        from . import builtin  # noqa: F401


def register_effect(effect: Effect, *, replace: bool = False) -> Effect:
    """Register an effect (or a :class:`Coupling`) instance under ``effect.name``."""
    _load_builtin()
    registry = COUPLINGS if isinstance(effect, Coupling) else EFFECTS
    if not effect.name:
        raise EffectError(f"{type(effect).__name__} has no name")
    if (effect.name in EFFECTS or effect.name in COUPLINGS) and not replace:
        raise EffectError(f"effect {effect.name!r} is already registered (pass replace=True)")
    for r in effect.requires:
        if r not in EFFECTS and r != effect.name:
            raise EffectError(f"effect {effect.name!r} requires {r!r}, which is not a registered effect")
    return _insert(registry, effect)


def _insert(registry: dict, effect: Effect) -> Effect:
    """Put ``effect`` into ``registry`` keeping it sorted by ``order`` (stable: ties keep the
    registration order), so the layout never depends on which module was imported first."""
    registry.pop(effect.name, None)
    items = sorted([*registry.values(), effect], key=lambda e: e.order)
    registry.clear()
    registry.update({e.name: e for e in items})
    return effect


def _register_builtin(effect: Effect) -> Effect:
    """Registration of the built-in modules (no lazy load: they are being loaded)."""
    return _insert(COUPLINGS if isinstance(effect, Coupling) else EFFECTS, effect)


def unregister_effect(name: str) -> None:
    EFFECTS.pop(name, None)
    COUPLINGS.pop(name, None)


def registry() -> dict[str, Effect]:
    _load_builtin()
    return EFFECTS


def couplings() -> dict[str, Coupling]:
    _load_builtin()
    return COUPLINGS


def effects() -> list[dict[str, Any]]:
    """The registered effects and couplings: name, requires, unknowns, equations, summary."""
    reg = registry()
    rows = [{"name": e.name, "kind": "effect", "requires": list(e.requires),
             "unknowns": [u.name for u in e.unknowns], "equations": [q.name for q in e.equations],
             "summary": e.summary} for e in reg.values()]
    rows += [{"name": c.name, "kind": "coupling", "requires": list(c.between),
              "unknowns": [u.name for u in c.unknowns], "equations": [q.name for q in c.equations],
              "summary": c.summary} for c in couplings().values()]
    return rows


def defaults(raw: dict[str, bool], has_fractures: bool) -> dict[str, bool]:
    """The scene's switches with every effect it does not name at its default (in registry
    order, so a default may depend on the effects before it)."""
    out = dict(raw)
    for name, e in registry().items():
        if name not in out:
            out[name] = bool(e.default(out, has_fractures))
    return out


def resolve(switches: dict[str, bool], has_fractures: bool) -> tuple[str, ...]:
    """Active effect names (in registry order); raise :class:`EffectError` on impossible sets.

    The dependency rules are the effects' ``requires`` and ``needs_fractures``: declared once.
    """
    reg = registry()
    unknown = sorted(set(switches) - set(reg))
    if unknown:
        raise EffectError(f"unknown effects {unknown}; known: {sorted(reg)}")
    on = {k for k, v in switches.items() if v}
    for name in reg:
        if name in on and reg[name].needs_fractures and not has_fractures:
            raise EffectError(f"effects.{name} = true needs fractures, but the scene has none")
    for name in reg:
        if name not in on:
            continue
        missing = [r for r in reg[name].requires if r not in on]
        if missing:
            raise EffectError(f"effects.{name} = true needs effects.{missing[0]} = true "
                              f"({name} without {missing[0]})")
    if not on & {"mechanics", "flow"}:
        raise EffectError("a scene needs at least one of the effects 'mechanics' and 'flow'")
    return tuple(n for n in reg if n in on)


def active_couplings(effects: tuple[str, ...], has_fractures: bool) -> tuple[str, ...]:
    return tuple(n for n, c in couplings().items() if c.active(effects, has_fractures))


def operators_needed(effects: tuple[str, ...], has_fractures: bool = True) -> set[str]:
    """The discretizations the active effects and their couplings declare (e.g. 'biot' when
    mechanics and flow are both on)."""
    reg = registry()
    ops = {o for n in effects for o in reg[n].operators}
    ops |= {o for n in active_couplings(tuple(effects), has_fractures) for o in couplings()[n].operators}
    return ops


def increment_scale(model) -> np.ndarray:
    """Newton's nondimensional increments y = D dX of ``model`` (a model of effects: ``parts``,
    ``unknowns``): each effect scales its own unknowns (``Effect.scales``); an unknown no effect
    scales keeps scale 1."""
    s = model.unknowns.zeros()
    for part in model.parts:
        for k, val in part.scales(model).items():
            if k in s:
                s[k][:] = val
    for v in s.values():
        v[v == 0.0] = 1.0
    return model.unknowns.join(s)


def first_guess(model, dx_prev: np.ndarray, ref: ReferenceState) -> np.ndarray:
    """Newton's start of a step: dX_prev, adjusted by the effects (``Effect.first_guess``)."""
    guess = model.unknowns.split(dx_prev.copy())
    prev = model.unknowns.split(dx_prev)
    for part in model.parts:
        part.first_guess(model, guess, ref, prev)
    return model.unknowns.join(guess)


def layout(parts: list[Effect] | tuple[str, ...], mdg: MixedDimensionalGrid, counts: dict[str, int] | None = None
           ) -> tuple[DofMap, DofMap]:
    """(unknowns, equations) of the active effects ``parts`` (objects or names) on ``mdg``, in their
    order, cell-wise blocks first and :data:`GLOBAL` ones after (their sizes in ``counts``);
    blocks on cells the grid lacks (no fractures) vanish."""
    parts = [registry()[p] if isinstance(p, str) else p for p in parts]
    ncell = {MATRIX: mdg.matrix.num_cells, INTERFACE: mdg.interface.num_cells,
             FRACTURE: mdg.fracture.num_cells}
    counts = counts or {}
    out = []
    for attr in ("unknowns", "equations"):
        sizes: dict[str, int] = {}
        comp: dict[str, int] = {}
        late: dict[str, int] = {}
        for e in parts:
            for var in getattr(e, attr):
                if var.name in sizes or var.name in late:
                    raise EffectError(f"{attr[:-1]} {var.name!r} of effect {e.name!r} is declared twice")
                n = counts.get(var.name, 0) if var.where == GLOBAL else var.components * ncell[var.where]
                if n:
                    (late if var.where == GLOBAL else sizes)[var.name] = n
                    comp[var.name] = var.components
        sizes.update(late)
        out.append(DofMap.from_dict(sizes, comp))
    return out[0], out[1]


class Providers(dict):
    """Quantity name -> function(Evaluation), registered by the effects at setup; ``owners``
    records which effect provides each (a quantity has one provider)."""

    def __init__(self) -> None:
        super().__init__()
        self.owners: dict[str, str] = {}

    def provide(self, name: str, fn, owner: str) -> None:
        if name in self:
            raise EffectError(f"quantity {name!r} is provided by both {self.owners[name]!r} and {owner!r}")
        self[name] = fn
        self.owners[name] = owner

    def extend(self, name: str, fn, owner: str) -> None:
        """Add ``owner``'s part to the provided quantity ``name``: the quantity becomes
        ``fn(ev, value)`` of the value the providers so far give (e.g. a coupling adding its
        volumetric term to the porosity's); KeyError if nobody provides ``name``."""
        base = self[name]
        self[name] = lambda ev: fn(ev, base(ev))
        self.owners[name] = f"{self.owners[name]}+{owner}"
