"""The mixed-dimensional poromechanics model of a scene, assembled from the effects it names.

``build(scene)`` meshes the scene and returns a :class:`Model`: the active effects
(``equations/effects.py``) discretize the operators they need, and the residual is the paper's
``G(dX; dX_prev, X0, t)`` (eqs. (4a)–(4r)), the sum of the terms the effects add, each calling the
laws of ``constitutive/`` that the scene names. All unknowns are increments ``dX`` over a
:class:`ReferenceState` ``X0``. The same residual serves the forward model and the initializer
(DESIGN §4). The model knows no physics: it orders the effects' unknowns and equations, evaluates
their terms, stacks the Jacobian and hands it to Newton.
"""
from __future__ import annotations

import copy
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any, TypedDict

import numpy as np
import scipy.sparse as sps

from .ad import AdArray
from .constitutive.laws import QUANTITIES, LawSet
from .constitutive.reference import ReferenceState
from .equations import effects as fx
from .equations.dofs import stack
from .equations.mechanics import floating_blocks_note, small_blocks_note
from .equations.parameters import Parameters
from .equations.rock import rock_fields
from .grids.mdgrid import MixedDimensionalGrid
from .scene import Scene, SceneError
from .solvers.factory import make_linear_solver
from .solvers.linear import DirectSolver
from .solvers.newton import NewtonOptions, NewtonResult, newton, residual_tolerance

if TYPE_CHECKING:  # pragma: no cover
    import scipy.sparse

    from .discretization.biot import BiotDiscretization
    from .equations.flow import FlowOperators
    from .equations.mechanics import BalanceOperators, MechanicsOperators


class ModelOperators(TypedDict, total=False):
    """What the built-in effects discretize, by key (registered effects add their own keys)."""

    mechanics: MechanicsOperators  # MPSA-W on the split grid + interface operators (mechanics)
    balance: BalanceOperators  # precomputed momentum / force-balance rows (mechanics)
    biot: BiotDiscretization  # Biot coupling operators (poromechanics)
    biot_rows: tuple[scipy.sparse.csr_matrix, scipy.sparse.csr_matrix]  # pressure force rows
    flow: FlowOperators  # MPFA/TPFA, fracture TPFA, interface projections (flow)
    contact_force: scipy.sparse.csr_matrix  # contact traction on the walls (contact)
    wall_pressure: scipy.sparse.csr_matrix  # p_f on the walls (wall_pressure)
    body_force_rows: np.ndarray  # the weight in the momentum rows (gravity)

#: Fields written to matrix.vtu / fractures.vtu by :meth:`Model.export`.
MATRIX_FIELDS = ("displacement", "stress", "pressure", "porosity", "temperature", "thermal_stress")
FRACTURE_FIELDS = ("jump", "traction", "aperture_mech", "aperture_hydr", "contact_state", "fracture_pressure",
                   "fracture_permeability", "fracture_tangent", "fracture_normal", "fracture_temperature")


def scene_laws(scene: Scene) -> LawSet:
    """The laws the scene names (one per quantity, :data:`~refstate_dfm.constitutive.laws.QUANTITIES`)."""
    names = {}
    for q in QUANTITIES.values():
        table, key = q.scene_key.split(".")
        names[q.name] = getattr(getattr(scene, table), key)
    try:
        return LawSet.from_names(names)
    except KeyError as err:
        bad = next(q for q in QUANTITIES.values() if names[q.name] not in _names(q.name))
        raise SceneError(f"{bad.scene_key}: {err}", key=bad.scene_key) from None


def _names(quantity: str) -> tuple[str, ...]:
    from .constitutive.laws import law_names

    return law_names(quantity)


#: tables whose keys change the mesh (``Model.with_scene``: a full build)
MESH_TABLES = ("domain", "fractures", "mesh")
#: the effects and couplings whose setup ``Model.with_scene`` knows: with only these active, the
#: keys of :func:`_reusable` keep the grid and the operators
BUILTIN_REUSE_EFFECTS = frozenset({"mechanics", "contact", "friction", "dilation", "flow", "gravity",
                                   "fluid_compressibility", "poromechanics", "wall_pressure"})
#: load values and law names read at evaluation time (or recomputed by ``Model.with_scene``)
REUSE_KEYS = frozenset({"loads.stress", "loads.horizontal_stress_ratio", "loads.lithostatic", "loads.hydrostatic",
                        "loads.hydrostatic_datum", "rock.stress_law", "rock.porosity_law", "rock.reference_porosity"})


def _flat(d: Any, prefix: str = "") -> dict[str, Any]:
    if not isinstance(d, dict):
        return {prefix[:-1]: d}
    out: dict[str, Any] = {}
    for k, v in d.items():
        out.update(_flat(v, f"{prefix}{k}."))
    return out


def scene_changes(a: Scene, b: Scene) -> list[str]:
    """The dotted keys whose resolved values differ between scenes ``a`` and ``b`` (the
    ``[ensemble]`` table is ignored; lists such as ``fracture.groups`` compare as one value)."""
    fa, fb = _flat(a.to_dict()), _flat(b.to_dict())
    keys = [k for k in {**fa, **fb} if not k.startswith("ensemble.") and k != "ensemble"]
    return sorted(k for k in keys if fa.get(k, _MISSING) != fb.get(k, _MISSING))


_MISSING = object()


def _reusable(key: str, known_effects: bool) -> bool:
    """Whether a change of ``key`` keeps the grid and operators (``Model.with_scene``)."""
    table = key.split(".", 1)[0]
    if table in ("initialization", "simulation"):
        return True
    if not known_effects:
        return False
    if table == "fracture":
        return True
    if table == "solver":
        return key != "solver.discretization"
    return key in REUSE_KEYS


@dataclass(eq=False)
class Model:
    """Grid, operators and residual of a scene (see :func:`build`).

    ``effects``: the active effect names; ``couplings``: the active couplings; ``parts``: both,
    as objects, in the order their hooks run; ``laws``: the :class:`LawSet` the scene names;
    ``operators``: what the effects discretized (by name); ``config``: the choices effects make
    for each other at configure time; ``providers``: the shared quantities of an evaluation.
    """

    scene: Scene
    mdg: MixedDimensionalGrid
    effects: tuple[str, ...]
    params: Parameters
    mesh_report: object | None = None
    timings: dict[str, float] = field(default_factory=dict)
    operators: ModelOperators = field(default_factory=dict)  # type: ignore[assignment]

    def __post_init__(self) -> None:
        t0 = time.perf_counter()
        sc, mdg = self.scene, self.mdg
        self.has_fractures = mdg.fracture.num_cells > 0
        self.couplings = fx.active_couplings(self.effects, self.has_fractures)
        reg, cpl = fx.registry(), fx.couplings()
        self.parts: list[fx.Effect] = [reg[n] for n in self.effects] + [cpl[n] for n in self.couplings]
        self.laws = scene_laws(sc)
        self.rock = rock_fields(sc.rock, mdg.matrix.cell_centers)  # per-cell moduli and permeability
        self.config: dict[str, Any] = {}
        self.providers = fx.Providers()
        self._contributions: dict[str, list[tuple[str, Callable]]] = {}
        self.mech_loads = None
        self.fluid = None
        self.flow_bc = None
        for part in self.parts:
            part.configure(self)
        for part in self.parts:
            part.setup(self)
        counts: dict[str, int] = {}
        for part in self.parts:
            counts.update(part.counts(self))
        self.unknowns, self.equations = fx.layout(self.parts, mdg, counts)
        # solver.linear_solver: a direct or iterative solver (solvers/factory.py)
        self.solver = make_linear_solver(sc.solver.linear_solver, self)
        self.timings["discretize"] = time.perf_counter() - t0

    # ------------------------------------------------------------------ what is active
    @property
    def mech(self) -> bool:
        return "mechanics" in self.effects

    @property
    def flow(self) -> bool:
        return "flow" in self.effects

    @property
    def contact(self) -> bool:
        return "contact" in self.effects

    def option(self, key: str):
        """A scene value by dotted key (e.g. ``"solver.tangential_form"``) for the effects."""
        table, name = key.split(".")
        return getattr(self.scene.table(table), name)

    def part(self, name: str) -> fx.Effect:
        """The active effect or coupling ``name`` (KeyError if it is not active)."""
        for p in self.parts:
            if p.name == name:
                return p
        raise KeyError(f"effect {name!r} is not active (active: {[p.name for p in self.parts]})")

    @property
    def minv(self) -> np.ndarray | float:
        """1/M of the porosity law per cell (0 without the poromechanics coupling)."""
        return self.config.get("biot_modulus_inv", 0.0)

    def contribute(self, name: str, fn: Callable, owner: str) -> None:
        """Register a part of a sum several effects add to (e.g. the cell stress of (3a))."""
        self._contributions.setdefault(name, []).append((owner, fn))

    def total(self, name: str, *args, only: str | None = None):
        """The sum of the contributions to ``name`` (or only the one of effect ``only``)."""
        parts = [fn for owner, fn in self._contributions.get(name, []) if only is None or owner == only]
        if not parts:
            raise KeyError(f"nothing contributes to {name!r}" + (f" from {only!r}" if only else ""))
        out = parts[0](self, *args)
        for fn in parts[1:]:
            out = out + fn(self, *args)
        return out

    # ------------------------------------------------------------------ references
    def zero_reference(self, stress_free: bool = False) -> ReferenceState:
        """X0 = 0. Its mechanical boundary data (``bc_mechanics``, what the porosity's discrete
        div(u - u0) takes increments of): unspecified (None: the scene's loads) by default, zero
        with ``stress_free`` (the laws expanded around the unloaded state: the naive method)."""
        return ReferenceState(values={n: np.zeros(s) for n, s in zip(self.unknowns.names, self.unknowns.sizes)},
                              bc_mechanics=self.boundary_data(0.0) if stress_free else None,
                              bc_flow=None if self.flow_bc is None else self.flow_bc.values.copy())

    def boundary_data(self, load_factor: float = 1.0) -> np.ndarray | None:
        """The mechanical boundary data at ``load_factor`` (what a state computed at that load
        belongs to, ``ReferenceState.bc_mechanics``); None without mechanics."""
        return None if self.mech_loads is None else self.mech_loads.values * float(load_factor)

    def hydrostatic_state(self) -> dict[str, np.ndarray]:
        """Hydrostatic pressures in the matrix and fractures (for first guesses); {} without flow."""
        return self.part("flow").hydrostatic_state(self) if self.flow else {}

    def reference_guess(self) -> dict[str, np.ndarray]:
        """The improved first guess of X0 (paper Remark 5): what the active effects propose for
        their unknowns (the flow: hydrostatic pressures)."""
        out: dict[str, np.ndarray] = {}
        for part in self.parts:
            out.update(part.reference_guess(self))
        return out

    def reference_porosity(self, ref: ReferenceState, p: Parameters | None = None) -> np.ndarray | float:
        """phi0 by the law ``rock.reference_porosity`` names: ``"given"`` (the in-situ value
        ``rock.porosity``) or ``"stress"``, eq. (3d) phi_ref + alpha^2/K_dr tr(sigma0) + p0/M with
        sigma0, p0 of the reference state (as ``"given"`` without mechanics)."""
        from .equations.flow import reference_porosity

        return reference_porosity(self, ref, self.params if p is None else p)

    # ------------------------------------------------------------------ residual
    def evaluation(self, dx: np.ndarray, dx_prev: np.ndarray, ref: ReferenceState, dt: float,
                   params: Parameters | None = None, jacobian: bool = True) -> fx.Evaluation:
        """The state of one residual evaluation (increments, totals, reference, parameters)."""
        p = self.params if params is None else params
        U = self.unknowns
        v = U.ad_variables(dx) if jacobian else {k: AdArray(a) for k, a in U.split(dx).items()}
        prev = U.split(dx_prev)
        X = {k: v[k] + ref.get(k, s) for k, s in zip(U.names, U.sizes)}
        Xp = {k: prev[k] + ref.get(k, s) for k, s in zip(U.names, U.sizes)}
        return fx.Evaluation(self, v, prev, X, Xp, ref, dt, p, jacobian)

    def residual(self, dx: np.ndarray, dx_prev: np.ndarray, ref: ReferenceState, dt: float,
                 params: Parameters | None = None, jacobian: bool = True) -> dict[str, AdArray]:
        """G(dX; dX_prev, X0) as named AdArray blocks: the sum of the active effects' terms
        (derivatives with respect to dX; none when ``jacobian`` is False, which is all a
        line-search trial point needs)."""
        ev = self.evaluation(dx, dx_prev, ref, dt, params, jacobian)
        for part in self.parts:
            part.residual(ev)
        missing = [n for n in self.equations.names if n not in ev.eqs]
        if missing:
            raise RuntimeError(f"no effect added a term to the equations {missing}")
        return ev.eqs

    # ------------------------------------------------------------------ assembly and solve
    def assemble(self, dx, dx_prev, ref, dt, params=None) -> tuple[np.ndarray, sps.csr_matrix]:
        eqs = self.residual(dx, dx_prev, ref, dt, params)
        return stack(eqs, self.equations, self.unknowns)

    @staticmethod
    def row_scale(jac: sps.csr_matrix) -> np.ndarray:
        """Row equilibration 1 / max_j |J_ij| (rows without entries keep 1)."""
        a = abs(jac).max(axis=1).toarray().ravel()
        return 1.0 / np.where(a > 0, a, 1.0)

    def increment_scale(self) -> np.ndarray:
        """Nondimensional increments (each effect scales its own unknowns: displacements by c,
        pressures by 1/t_char, interface fluxes by their value for a t_char pressure drop over
        a_res/2, tractions by 1)."""
        return fx.increment_scale(self)

    def newton_options(self) -> NewtonOptions:
        """Newton options of ``[solver]`` (tolerances, iterations, line_search, freeze_after,
        release_after); the residual tolerance has the round-off floor 1e3 eps |y|_inf of the
        equilibrated rows (the residual of a row with ~50 unit-bounded entries errs by ~50 eps
        |y|_inf, 20x margin)."""
        s = self.scene.solver
        return NewtonOptions(residual_tol=s.newton_tolerance, increment_tol=s.newton_tolerance,
                             max_iterations=s.max_newton_iterations, line_search=s.line_search,
                             freeze_after=s.freeze_after, release_after=s.release_after, roundoff=1e3)

    def newton_scaling(self, dx, dx_prev, ref: ReferenceState, dt: float,
                       params: Parameters | None = None) -> tuple[np.ndarray, np.ndarray]:
        """(D, R): unknown scaling (``increment_scale``) and row equilibration of ``J D^-1`` at ``dx``.

        Newton works on nondimensional unknowns y = D x (displacements in u_char, pressures in
        t_char, ...) and equilibrated rows R (from the Jacobian at the start point, so
        deterministic): it solves R G(D^-1 y) = 0 (also used by ``solvers.diagnostics``)."""
        d = self.increment_scale()
        _, jac0 = self.assemble(dx, dx_prev, ref, dt, params)
        return d, self.row_scale((jac0 @ sps.diags(1.0 / d)).tocsr())

    def at_rest_residual(self, ref: ReferenceState, params: Parameters | None = None,
                         dx: np.ndarray | None = None) -> tuple[float, float, str]:
        """How far a state is from an equilibrium of G: (|R G(dX; dX, X0)|_rms, Newton's residual
        tolerance there, where the largest entry is) at dX = ``dx`` (default 0: the state X0), in
        the scaled equations and the norm Newton uses. The rows are equilibrated with the
        *steady* Jacobian (dt = inf): the accumulation terms vanish at rest anyway, and a scaling
        by a small pseudo time step shrinks the flux residual of a state far from equilibrium
        (measured: 1.5e-9 at dt = 1e-4 s for a pressure 44 MPa off hydrostatic, 18.8 steady).
        The RMS norm, not the max norm: on round-off-limited states (a 1e8 stiffness contrast)
        single rows sit at 1.4e3 eps |y| while Newton, in its RMS norm, cannot improve them."""
        z = np.zeros(self.unknowns.total) if dx is None else np.asarray(dx, dtype=float)
        # one assembly gives the residual and the steady Jacobian of its row scaling (as
        # ``newton_scaling``, whose residual would be discarded)
        d = self.increment_scale()
        r0, jac0 = self.assemble(z, z, ref, np.inf, params)
        r = self.row_scale((jac0 @ sps.diags(1.0 / d)).tocsr()) * r0 if z.size else z
        offset = d * self.unknowns.join({k: ref.get(k, n) for k, n in zip(self.unknowns.names, self.unknowns.sizes)})
        tol = residual_tolerance(self.newton_options(), d * z, offset)
        worst = int(np.argmax(np.abs(r))) if r.size else 0
        where = self.equations.describe(np.array([worst])) if r.size else ""
        return (float(np.sqrt(np.mean(r**2))) if r.size else 0.0), tol, where

    def equilibrium_obstructions(self, params: Parameters | None = None) -> list:
        """The matrix blocks that no admissible contact traction can hold under the full loads
        (a necessary condition of equilibrium, ``equations/equilibrium.py``); [] if none."""
        from .equations.equilibrium import block_obstructions

        return block_obstructions(self, params)

    def pressure_step_limit(self, ref: ReferenceState, d: np.ndarray) -> object | None:
        """The flow's line-search constraint on the pressures (``Flow.step_limit``); None without flow."""
        return self.part("flow").step_limit(self, ref, d) if self.flow else None

    def solve_step(self, ref: ReferenceState, dt: float, dx_prev: np.ndarray | None = None,
                   dx_guess: np.ndarray | None = None, params: Parameters | None = None,
                   options: NewtonOptions | None = None) -> NewtonResult:
        """Solve G(dX; dX_prev, X0) = 0 for one (pseudo) time step by semi-smooth Newton."""
        dx_prev = np.zeros(self.unknowns.total) if dx_prev is None else dx_prev
        start = self.initial_guess(dx_prev, ref, params) if dx_guess is None else dx_guess
        opts = options or self.newton_options()
        # scaled residual = size of the correction still needed, in the units of D; the rows R
        # equilibrated by the Jacobian at the start (as ``newton_scaling``), whose assembly also
        # serves Newton's first evaluation (one assembly less per step)
        d = self.increment_scale()
        cinv = sps.diags(1.0 / d)
        r0, jac0 = self.assemble(start, dx_prev, ref, dt, params)
        rs = self.row_scale((jac0 @ cinv).tocsr())
        dinv = 1.0 / d

        def scaled(j: sps.csr_matrix) -> sps.csr_matrix:
            # R J D^-1 on J's own pattern: explicit zeros (the contact rows' structural pattern)
            # stay, so the linear solver sees one pattern and reuses its analysis
            j = sps.csr_matrix(j)
            return sps.csr_matrix((j.data * np.repeat(rs, np.diff(j.indptr)) * dinv[j.indices], j.indices, j.indptr),
                                  shape=j.shape)

        base = self.params if params is None else params
        cur = {"p": base}
        y0 = d * start
        # Newton's first evaluation is at y0 / d: the start's assembly serves it where that is the
        # start to the last bit (the initializer's steps from dX = 0 or from the contact
        # predictor), else it is assembled there as before (a semi-smooth path follows round-off)
        first = {"y": y0, "rj": (rs * r0, scaled(jac0))} if np.array_equal(y0 / d, start) else {}
        del jac0

        def freeze(branches: np.ndarray) -> None:  # hook of Newton's state-cycling guard
            cur["p"] = replace(base, contact_branch=branches.copy() if np.any(branches >= 0) else None)

        def fun(y):
            if first and cur["p"].contact_branch is base.contact_branch and np.array_equal(y, first["y"]):
                out = first["rj"]  # the start, assembled above with the same parameters
                first.clear()
                return out
            first.clear()
            r, j = self.assemble(y / d, dx_prev, ref, dt, cur["p"])
            return rs * r, scaled(j)

        def residual_only(y):
            eqs = self.residual(y / d, dx_prev, ref, dt, cur["p"], jacobian=False)
            return rs * np.concatenate([eqs[n].val for n in self.equations.names])

        res = newton(fun, d * start, opts, residual=residual_only,
                     state=lambda y: self.contact_states(y / d, dx_prev, ref, params),
                     describe=self._describe_rows, describe_unknowns=self._describe_cols, solver=self.solver,
                     freeze=freeze if self.contact else None, step_limit=self.pressure_step_limit(ref, d),
                     offset=d * self.unknowns.join({k: ref.get(k, n) for k, n in
                                                    zip(self.unknowns.names, self.unknowns.sizes)}))
        res.x = res.x / d
        return res

    def initial_guess(self, dx_prev: np.ndarray, ref: ReferenceState, params: Parameters | None = None) -> np.ndarray:
        """dX_prev, adjusted by the effects (``Effect.first_guess``; e.g. closed fractures from a
        stress-free start, ``equations/contact.py``), then by the step predictors of the effects
        that have one (``predict(model, guess, ref, dx_prev, params)``, with the step's
        ``params``: the contact tractions of the background stress from a stress-free start)."""
        guess = fx.first_guess(self, dx_prev, ref)
        return self._predicted(guess, dx_prev, ref, self.params if params is None else params)

    def _predicted(self, guess: np.ndarray, dx_prev: np.ndarray, ref: ReferenceState, params: Parameters) -> np.ndarray:
        """``guess`` adjusted in place by the ``predict`` hooks of the active effects (issue 19)."""
        hooks = [part.predict for part in self.parts if callable(getattr(part, "predict", None))]
        if not hooks:
            return guess
        parts, prev = self.unknowns.split(guess), self.unknowns.split(dx_prev)
        for hook in hooks:
            hook(self, parts, ref, prev, params)
        return self.unknowns.join(parts)

    def coarsened(self, factor: float) -> Model:
        """The model of this scene meshed ``factor`` times coarser (``mesh.h_fracture`` and
        ``mesh.h_far`` times ``factor``; the nested start, ``initialization/coarse.py``).
        It is built from the scene: what was set on this model in Python after :func:`build`
        (parameters, laws) is not in it. Raises :class:`SceneError` for a model built from a
        given grid (no scene mesh to coarsen)."""
        if self.mesh_report is None:
            raise SceneError("initialization.coarse_predictor: this model was built from a given grid, "
                             "not meshed from its scene, so it has no coarser mesh; set it to 0",
                             key="initialization.coarse_predictor")
        mesh = replace(self.scene.mesh, h_fracture=self.scene.mesh.h_fracture * factor,
                       h_far=self.scene.mesh.h_far * factor)
        return build(replace(self.scene, mesh=mesh))

    def transferred(self, guess: np.ndarray, source: Model, source_dx: np.ndarray) -> np.ndarray:
        """``guess`` with the state ``source_dx`` of ``source`` (the same scene on another mesh)
        carried over by the effects' ``transfer`` hooks (``transfer(model, guess, source,
        source_dx, fracture_map)``; the fracture cells mapped by
        :func:`~refstate_dfm.grids.mdgrid.fracture_cell_map`)."""
        from .grids.mdgrid import fracture_cell_map

        hooks = [part.transfer for part in self.parts if callable(getattr(part, "transfer", None))]
        if not hooks:
            return guess
        fmap = fracture_cell_map(self.mdg.fracture, source.mdg.fracture)
        parts, src = self.unknowns.split(guess.copy()), source.unknowns.split(source_dx)
        for hook in hooks:
            hook(self, parts, source, src, fmap)
        return self.unknowns.join(parts)

    def contact_states(self, dx, dx_prev, ref: ReferenceState, params: Parameters | None = None) -> np.ndarray | None:
        """0 open / 1 stick / 2 slip per fracture cell (None without contact)."""
        if not self.contact:
            return None
        p = self.params if params is None else params
        return self.part("contact").states(self, self.unknowns.split(dx), self.unknowns.split(dx_prev), ref, p)

    def _describe_rows(self, idx) -> str:
        return self._blocks_note(self.equations.describe(idx))

    def _describe_cols(self, idx) -> str:
        return self._blocks_note(self.unknowns.describe(idx))

    def failure_note(self) -> str:
        """What the mesh may contribute to a failed contact solve (appended to the initializer's
        ``newton_failed`` stop reason): the blocks of at most 2 cells enclosed by fractures."""
        return small_blocks_note(self.mdg) if self.mech and self.has_fractures and self.contact else ""

    def _blocks_note(self, text: str) -> str:
        return floating_blocks_note(self.mdg, text) if self.mech and self.has_fractures else text

    # ------------------------------------------------------------------ output
    def state_values(self, ref: ReferenceState, dx: np.ndarray | None = None) -> dict[str, np.ndarray]:
        """Total values X = X0 + dX per unknown."""
        d = self.unknowns.split(np.zeros(self.unknowns.total) if dx is None else dx)
        return {k: d[k] + ref.get(k, d[k].size) for k in d}

    def fields(self, ref: ReferenceState | RunState, dx: np.ndarray | None = None) -> dict[str, np.ndarray]:
        """Named fields of the state X0 + dX (DESIGN §7), as the laws return them; absent when the
        scene does not compute them. ``ref`` is any state the library returns: a reference
        (initializer, naive) with optional increments ``dx``, or a forward run's ``RunState``.

        For a naive reference (laws expanded around the stress-free state) the apertures and
        porosity are those of the naive model, i.e. relative to X = 0.
        """
        if isinstance(ref, RunState):
            if ref.reference is None:
                raise ValueError("this RunState carries no reference; pass (run.reference, state.dx)")
            ref, dx = ref.reference, ref.dx if dx is None else ref.dx + dx
        ref, dx = self._law_reference(ref, dx)
        d = np.zeros(self.unknowns.total) if dx is None else dx
        ev = self.evaluation(d, d, ref, self.scene.initialization.pseudo_time_step, jacobian=False)
        g, fr = self.mdg.matrix, self.mdg.fracture
        out: dict[str, np.ndarray] = {"cell_centers": g.cell_centers.copy()}
        if self.has_fractures:
            out["fracture_cell_centers"] = fr.cell_centers.copy()
            out["fracture_tangent"] = fr.tangents.copy()
            out["fracture_normal"] = fr.normals.copy()
        for part in self.parts:
            part.fields(self, ev, out)
        if self.has_fractures:  # per-fracture values in use ([[fracture.groups]], file columns)
            from .equations.parameters import PER_FRACTURE_KEYS

            for name in PER_FRACTURE_KEYS:
                value = getattr(self.params, name)
                if np.ndim(value) == 1 and np.size(value) == fr.num_cells:  # a law's output wins
                    out.setdefault(f"fracture_{name}", np.array(value, dtype=float))
        return out

    def _law_reference(self, ref: ReferenceState, dx: np.ndarray | None):
        """(reference of the constitutive laws, increments over it) for a state."""
        if ref.meta.get("laws_reference") == "stress_free":
            base = ref.meta["increments"]
            return self.zero_reference(stress_free=True), base.copy() if dx is None else base + dx
        return ref, dx

    # ------------------------------------------------------------------ initializer and runs
    def initialize(self, **options):
        """Reconstruct X0 (paper Algorithm 1); options override ``[initialization]``."""
        from .initialization.fixed_point import initialize

        t0 = time.perf_counter()
        out = initialize(self, **options)
        self.timings["initialize"] = time.perf_counter() - t0
        self.timings["assemble"] = self.timings.get("assemble", 0.0) + out.seconds_assemble
        self.timings["solve"] = self.timings.get("solve", 0.0) + out.seconds_solve
        return out

    def run(self, reference: ReferenceState, *, end_time: float | None = None, time_step: float | None = None,
            injection: dict | None = None, on_step=None) -> RunResult:
        """Forward implicit-Euler run from ``reference`` over ``[simulation]`` (or the arguments)."""
        from .solvers.timestepping import TimeSchedule, run_implicit_euler

        sim = self.scene.simulation
        end = end_time if end_time is not None else (sim.end_time if sim else 864000.0)
        step = time_step if time_step is not None else (sim.time_step if sim else 86400.0)
        if injection is None and sim is not None and sim.injection is not None:
            injection = {"point": sim.injection.point, "fracture_cell": sim.injection.fracture_cell,
                         "rate": sim.injection.rate, "temperature": sim.injection.temperature,
                         "length": sim.injection.length}
        params = self.params
        target = None
        if injection:
            if not self.flow:
                raise SceneError("simulation.injection needs effects.flow = true", key="simulation.injection")
            params, target = self.part("flow").injection(self, self.params, injection)
            if injection.get("temperature") is not None:  # the thermal effect's source temperature
                params = replace(params, injection_temperature=float(injection["temperature"]))
        base, dx0 = self._law_reference(reference, None)
        dx0 = np.zeros(self.unknowns.total) if dx0 is None else dx0
        states: list[RunState] = []

        def one(x_prev, t, dt):
            return self.solve_step(base, dt, dx_prev=x_prev, params=params)

        def record(rec, x):
            states.append(RunState(time=rec.time, dx=x.copy(), newton_iterations=rec.newton_iterations,
                                   cuts=rec.cuts, reference=base))
            if on_step is not None:
                on_step(rec)

        t0 = time.perf_counter()
        final, records = run_implicit_euler(one, dx0, TimeSchedule(end_time=end, time_step=step), on_step=record)
        self.timings["run"] = time.perf_counter() - t0
        return RunResult(reference=base, states=states, history=records, injection=target)

    def darcy_flux(self, ref: ReferenceState, dx: np.ndarray | None = None) -> np.ndarray:
        """Matrix Darcy flux per face of the state X0 + dX, without the mobility 1/mu:
        ``-K (grad p - rho g) . n |f|`` per unit depth; divide by mu for m^2/s."""
        ev = self._state_evaluation(ref, dx)
        return self.part("flow").darcy_flux(self, ev)

    def fracture_potential_flux(self, ref: ReferenceState, dx: np.ndarray | None = None) -> dict[str, np.ndarray]:
        """The fracture TPFA flux of the state X0 + dX as a potential flow (flux per fracture face,
        cell and Dirichlet potentials, transmissivity; ``Flow.fracture_potential_flux``)."""
        ev = self._state_evaluation(ref, dx)
        return self.part("flow").fracture_potential_flux(self, ev)

    def _state_evaluation(self, ref: ReferenceState, dx: np.ndarray | None):
        """The residual evaluation (no Jacobian) of the steady state X0 + dX, for the flux queries."""
        d = np.zeros(self.unknowns.total) if dx is None else dx
        return self.evaluation(d, d, ref, np.inf, jacobian=False)

    def interface_potential_flux(self, ref: ReferenceState, dx: np.ndarray | None = None) -> dict[str, np.ndarray]:
        """The interface flux v_m of the state X0 + dX with its law's coefficient per unit wall
        length and the fracture density (``Flow.interface_potential_flux``)."""
        ev = self._state_evaluation(ref, dx)
        return self.part("flow").interface_potential_flux(self, ev)

    def export(self, ref: ReferenceState, out_dir, dx: np.ndarray | None = None) -> list[Path]:
        """VTU files of the state (matrix and fracture fields) via meshio."""
        from .io.vtk import write_mdgrid

        f = self.fields(ref, dx)
        cell = {k: f[k] for k in MATRIX_FIELDS if k in f}
        frac = None
        if self.has_fractures:
            frac = {k: f[k] for k in FRACTURE_FIELDS if k in f}
            # the per-fracture values in use ([[fracture.groups]], file columns) and their segment
            frac.update({k: v for k, v in f.items() if k.startswith("fracture_") and k not in frac
                         and k != "fracture_cell_centers" and np.ndim(v) == 1})
            segment = getattr(self.mdg.fracture, "segment", None)
            if segment is not None:
                frac["segment"] = np.asarray(segment)
        return write_mdgrid(self.mdg, out_dir, cell_data=cell, fracture_data=frac)

    def dofs(self) -> dict[str, int]:
        return self.unknowns.as_dict()

    # ------------------------------------------------------------------ variants (ensembles)
    def rebuild_for(self, scene: Scene) -> str:
        """What :meth:`with_scene` must redo for ``scene``: ``"none"`` (same values), ``"reuse"``
        (only values read at evaluation time change: grid and operators are kept), ``"operators"``
        (same grid, new discretization) or ``"mesh"`` (a full build); see :meth:`with_scene`."""
        changed = scene_changes(self.scene, scene)
        if not changed:
            return "none"
        if any(k.split(".", 1)[0] in MESH_TABLES for k in changed):
            return "mesh"
        known = set(self.effects) <= BUILTIN_REUSE_EFFECTS and set(self.couplings) <= BUILTIN_REUSE_EFFECTS
        if all(_reusable(k, known) for k in changed):
            return "reuse"
        return "operators"

    def with_scene(self, scene: Scene, *, reset_solver: bool = True) -> Model:
        """A model of ``scene``, a variant of this model's scene, reusing what it can.

        * **Reused grid and operators** (``rebuild_for(scene) == "reuse"``) when only values the
          residual reads at evaluation time change: every ``[fracture]`` key (friction, dilation
          angle, apertures, normal permeability, the law names, ``[[fracture.groups]]``
          values), the in-situ load values ``loads.stress``, ``loads.horizontal_stress_ratio``,
          ``loads.lithostatic``, ``loads.hydrostatic``, ``loads.hydrostatic_datum`` (the
          mechanical boundary data ``mech_loads`` and the flow boundary values ``flow_bc`` /
          ``fracture_bc`` are recomputed: their types are unchanged), the matrix law names
          ``rock.stress_law``, ``rock.porosity_law``, ``rock.reference_porosity``, every
          ``[initialization]`` and ``[simulation]`` key and every ``[solver]`` key but
          ``solver.discretization``. ``params`` and ``laws`` are rebuilt from ``scene``; the
          variant shares the operators and the linear solver (its pardiso handle) with this
          model, whose stored ordering is reset: use the two one at a time. Its initializer
          result is bitwise that of a fresh ``build(scene)`` (``tests/test_ensemble.py``).
        * **Rebuilt operators on the same grid** (``build(scene, mdg=self.mdg)``) for the keys that
          enter a discretization or a setup: ``[rock]`` values and zones (moduli, Biot alpha,
          porosity, permeability, density), ``[fluid]`` (density, viscosity, compressibility,
          its laws), ``loads.gravity`` and the thermal loads, ``[boundary]``, ``[effects]``,
          ``solver.discretization`` and the tables of registered effects; with an effect or
          coupling other than the built-in mechanics, contact, friction, dilation, flow, gravity,
          fluid_compressibility, poromechanics and wall_pressure (e.g. ``thermal``) every key
          outside ``[initialization]`` and ``[simulation]``.
        * **A full build** (new mesh) when a ``[domain]``, ``[fractures]`` or ``[mesh]`` key changes.

        The ``[ensemble]`` table is ignored. ``reset_solver=False`` keeps the shared solver's
        stored ordering (pardiso analysis, SuperLU permutation) for the variant: its result then
        depends on that ordering (to round-off); the ensemble runner seeds it with the same matrix
        before every sample (``ensemble/runner.py``).
        """
        kind = self.rebuild_for(scene)
        if kind == "mesh":
            return build(scene)
        if kind == "operators":
            return build(scene, mdg=self.mdg)
        from .equations.loads import flow_bc as scene_flow_bc
        from .equations.loads import fracture_boundary_pressure, mechanics_loads

        new = copy.copy(self)
        new.scene = scene
        new.params = Parameters.from_scene(scene, self.mdg)
        new.laws = scene_laws(scene)
        new.timings = {"mesh": 0.0, "discretize": 0.0}
        new.config = dict(self.config)
        new.operators = dict(self.operators)  # type: ignore[assignment]
        for part in new.parts:
            if part.name == "friction":  # the tangential form (solver.tangential_form)
                part.configure(new)
        if self.mech_loads is not None:
            new.mech_loads = replace(self.mech_loads, values=mechanics_loads(scene, self.mdg).values)
        if self.flow_bc is not None:
            new.flow_bc = scene_flow_bc(scene, self.mdg)
            nodes = self.operators["flow"].fracture.dirichlet_nodes
            new.fracture_bc = fracture_boundary_pressure(scene, self.mdg, nodes) if nodes.size else np.zeros(0)
        gmres = ("linear_solver", "gmres_restart", "gmres_tolerance", "gmres_max_iterations", "newton_tolerance",
                 "amg_strength", "amg_cycle", "amg_wall_modes", "auto_memory_fraction", "auto_iterative_unknowns")
        changed = {k for k in gmres if getattr(scene.solver, k) != getattr(self.scene.solver, k)}
        auto = {"auto_memory_fraction", "auto_iterative_unknowns"}  # "auto" may choose another solver
        if changed and ("linear_solver" in changed or not isinstance(self.solver, DirectSolver)
                        or (scene.solver.linear_solver == "auto" and changed & auto)):
            new.solver = make_linear_solver(scene.solver.linear_solver, new)
        reset = getattr(new.solver, "reset", None) if reset_solver else None
        if reset is not None:  # a fresh ordering as in a new model: the result does not depend on earlier solves
            reset()
        return new


@dataclass(frozen=True, eq=False)
class RunState:
    """One time step of a forward run: the increments ``dx`` over the run's ``reference``."""

    time: float
    dx: np.ndarray  # increments over the run's reference
    newton_iterations: int
    cuts: int
    reference: ReferenceState | None = None


@dataclass(eq=False)
class RunResult:
    """A forward run: ``states`` (one per time step), ``final``, ``history`` (step records)."""

    reference: ReferenceState
    states: list[RunState]
    history: list
    injection: tuple[str, int] | None = None

    @property
    def final(self) -> RunState:
        return self.states[-1]


def build(scene: Scene, *, quiet: bool = True, mdg: MixedDimensionalGrid | None = None) -> Model:
    """Mesh the scene (unless ``mdg`` is given), discretize what its effects use, return the model."""
    from .meshing import build_grid

    t0 = time.perf_counter()
    report = None
    if mdg is None:
        mdg, report = build_grid(scene, quiet=quiet)
    t_mesh = time.perf_counter() - t0
    try:
        effects = fx.resolve(scene.effects.switches(), mdg.fracture.num_cells > 0)
    except fx.EffectError as err:
        raise SceneError(str(err), key="effects") from err
    model = Model(scene=scene, mdg=mdg, effects=effects, params=Parameters.from_scene(scene, mdg),
                  mesh_report=report)
    model.timings["mesh"] = t_mesh
    return model
