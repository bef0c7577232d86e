"""The mixed-dimensional poromechanics model of a scene, built from the effects it names.

``build(scene)`` meshes the scene, discretizes only the operators its effects use and returns a
:class:`Model` whose residual is the paper's ``G(dX; dX_prev, X0, t)`` (eqs. (4a)–(4r)): all
unknowns are increments ``dX`` over a :class:`ReferenceState` ``X0``, and every constitutive
law is expanded around X0 (aperture, gap, porosity; the stress by linearity of the discrete
operators). The same residual serves the forward model and the initializer (DESIGN §4).
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
import scipy.sparse as sps

from .ad import AdArray
from .ad import functions as af
from .constitutive.contact import contact_state
from .constitutive.matrix import biot_modulus_inverse, reference_porosity
from .constitutive.reference import ReferenceState
from .discretization.biot import biot
from .discretization.mpsa import mpsa
from .discretization.stiffness import isotropic_stiffness
from .equations import effects as fx
from .equations.contact_mechanics import ContactParameters, _selector, contact_equations, default_contact_constant
from .equations.dofs import stack
from .equations.flow import build_flow_operators, fracture_mass, interface_flux, matrix_darcy_flux, matrix_mass
from .equations.loads import MechanicsLoads, flow_bc, fluid_model, hydrostatic, mechanics_loads
from .equations.mechanics import (build_linear_balance, build_mechanics_operators, floating_blocks,
                                  reject_floating_blocks, rigid_constraints)
from .equations.rock import rock_fields
from .grids.mdgrid import MixedDimensionalGrid
from .scene import Scene
from .solvers.linear import DirectSolver
from .solvers.newton import NewtonOptions, NewtonResult, newton


#: Fields written to matrix.vtu / fractures.vtu by :meth:`Model.export`.
MATRIX_FIELDS = ("displacement", "stress", "pressure", "porosity")
FRACTURE_FIELDS = ("jump", "traction", "aperture_mech", "aperture_hydr", "contact_state", "fracture_pressure",
                   "fracture_tangent", "fracture_normal")


@dataclass(frozen=True)
class Parameters:
    """Physical and numerical parameters that a schedule may change between steps."""

    friction: float
    dilation_angle: float
    residual_aperture: float
    normal_permeability: float
    reference_aperture: float
    biot_alpha: float
    porosity: float
    t_char: float
    c: float
    matrix_source: np.ndarray | None = None  # kg/s per matrix cell
    fracture_source: np.ndarray | None = None  # kg/s per fracture cell
    decouple_flow: bool = False  # first-guess step: mechanics sees p, the flow equations hold p
    held_pressure: dict | None = None  # pressures held when decoupled (default: the reference's)
    load_factor: float = 1.0  # scales the mechanical boundary data and body force (load ramping)
    contact_branch: np.ndarray | None = None  # per fracture cell: -1 free, else forced 0/1/2 (cycling guard)

    @classmethod
    def from_scene(cls, scene: Scene) -> "Parameters":
        r, f, s = scene.rock, scene.fracture, scene.solver
        e = r.shear_modulus * (3 * r.lame_lambda + 2 * r.shear_modulus) / (r.lame_lambda + r.shear_modulus)
        box = scene.domain.box
        length = max(box[2] - box[0], box[3] - box[1])
        return cls(friction=f.friction, dilation_angle=f.dilation_angle, residual_aperture=f.residual_aperture,
                   normal_permeability=f.normal_permeability, reference_aperture=f.reference_aperture,
                   biot_alpha=r.biot_alpha, porosity=r.porosity, t_char=s.characteristic_traction,
                   c=default_contact_constant(e, length, s.characteristic_traction, s.contact_constant_scale))


@dataclass(eq=False)
class Model:
    """Grid, operators and residual of a scene (see :func:`build`)."""

    scene: Scene
    mdg: MixedDimensionalGrid
    effects: tuple[str, ...]
    params: Parameters
    mesh_report: object | None = None
    timings: dict[str, float] = field(default_factory=dict)
    operators: dict[str, object] = field(default_factory=dict)

    def __post_init__(self) -> None:
        t0 = time.perf_counter()
        sc, mdg = self.scene, self.mdg
        g = mdg.matrix
        self.has_fractures = mdg.fracture.num_cells > 0
        self.mech = "mechanics" in self.effects
        self.flow = "flow" in self.effects
        self.contact = "contact" in self.effects
        needed = fx.operators_needed(self.effects)
        self.rock = rock_fields(sc.rock, g.cell_centers)  # per-cell moduli and permeability
        self.fluid = fluid_model(sc)
        self.gravity = np.array([0.0, -sc.loads.gravity]) if "gravity" in self.effects else np.zeros(2)
        self.mech_loads: MechanicsLoads | None = None
        if self.mech:
            self.mech_loads = mechanics_loads(sc, mdg)
            stiff = isotropic_stiffness(self.rock.shear_modulus, self.rock.lame_lambda, g.num_cells)
            if "biot" in needed:
                self.operators["biot"] = biot(g, stiff, sc.rock.biot_alpha, self.mech_loads.bc)
                disc = self.operators["biot"].mechanics
            else:
                disc = mpsa(g, stiff, self.mech_loads.bc)
            if self.has_fractures and not self.contact:
                reject_floating_blocks(mdg)  # traction-free fractures cannot hold a cut-out block
            self.operators["mechanics"] = build_mechanics_operators(mdg, stiff, self.mech_loads.bc, disc=disc)
            self.balance = build_linear_balance(self.operators["mechanics"],
                                                self.operators["biot"].grad_p if "biot" in needed else None)
        if self.flow:
            self.flow_bc = flow_bc(sc, mdg)
            self.operators["flow"] = build_flow_operators(
                mdg, self.rock.permeability, self.flow_bc,
                method=sc.solver.discretization, gravity=self.gravity, fracture_dirichlet="matching",
                fracture_bc_values=None)
            fops = self.operators["flow"]
            nodes = fops.fracture.dirichlet_nodes
            self.fracture_bc = hydrostatic(sc, mdg.fracture.nodes[nodes]) if nodes.size else np.zeros(0)
        num_rigid = self.operators["mechanics"].num_rigid if self.mech else 0
        self.unknowns, self.equations = fx.layout(self.effects, mdg, num_rigid)
        nfc = mdg.fracture.num_cells
        self._t_sel, self._n_sel = _selector(nfc, 0), _selector(nfc, 1)
        self.minv = (biot_modulus_inverse(sc.rock.biot_alpha, sc.rock.porosity, self.rock.drained_bulk_modulus)
                     if self.mech else 0.0)
        # "auto": pypardiso where installed (large systems), else SuperLU; "direct": SuperLU
        # (SuperLU equilibrates each Newton Jacobian: the row scaling of solve_step is fixed at the
        # start point while the contact rows change branch)
        self.solver = DirectSolver({"direct": "scipy"}.get(sc.solver.linear_solver, sc.solver.linear_solver),
                                   equilibrate=True)
        self.timings["discretize"] = time.perf_counter() - t0

    # ------------------------------------------------------------------ references
    def zero_reference(self) -> ReferenceState:
        """The stress-free reference X0 = 0 with the scene's boundary data."""
        return ReferenceState(values={n: np.zeros(s) for n, s in zip(self.unknowns.names, self.unknowns.sizes)},
                              bc_mechanics=None if self.mech_loads is None else self.mech_loads.values.copy(),
                              bc_flow=None if not self.flow else self.flow_bc.values.copy())

    def hydrostatic_state(self) -> dict[str, np.ndarray]:
        """Hydrostatic pressures in the matrix and fractures (for first guesses)."""
        out = {}
        if self.flow:
            out["p"] = hydrostatic(self.scene, self.mdg.matrix.cell_centers)
            if self.has_fractures:
                out["p_f"] = hydrostatic(self.scene, self.mdg.fracture.cell_centers)
        return out

    # ------------------------------------------------------------------ residual
    def residual(self, dx: np.ndarray, dx_prev: np.ndarray, ref: ReferenceState, dt: float,
                 params: Parameters | None = None, jacobian: bool = True) -> dict[str, AdArray]:
        """G(dX; dX_prev, X0) as named AdArray blocks (derivatives with respect to dX; none
        when ``jacobian`` is False, which is all a line-search trial point needs)."""
        p = self.params if params is None else params
        U = self.unknowns
        v = U.ad_variables(dx) if jacobian else {k: AdArray(a) for k, a in U.split(dx).items()}
        prev = U.split(dx_prev)
        X = {k: v[k] + ref.get(k, s) for k, s in zip(U.names, U.sizes)}
        Xp = {k: prev[k] + ref.get(k, s) for k, s in zip(U.names, U.sizes)}
        eqs: dict[str, AdArray] = {}
        if self.mech:
            ops = self.operators["mechanics"]
            # the rigid-mode multipliers are part of the state (the reaction to the discrete torque
            # imbalance of MPSA-W's weak symmetry); the constraints act on the increments
            xs = {k: X[k] for k in ("u", "u_m", "p", "lambda", "rigid") if k in X}
            if self.flow and self.has_fractures:
                xs["p_f"] = X["p_f"]
            bcv, bf = self.mech_loads.values, self.mech_loads.body_force
            if p.load_factor != 1.0:  # load ramping (initializer): boundary data and body force scaled
                bcv, bf = bcv * p.load_factor, None if bf is None else bf * p.load_factor
            mom, fb = self.balance.evaluate(xs, bcv, bf, p.t_char)
            eqs["momentum"] = mom
            if self.has_fractures:
                eqs["force_balance"] = fb
            if self.contact:
                cp = self.contact_parameters(p)
                eqs["contact_normal"], eqs["contact_tangential"] = contact_equations(
                    ops, cp, X["lambda"], v["u_m"], prev["u_m"], self._t_sel, self._n_sel, p.contact_branch)
            if "rigid" in v:
                eqs["rigid"] = rigid_constraints(ops, v["u"])
        if self.flow:
            fops = self.operators["flow"]
            fl = self.fluid
            vm = X["v_m"] if "v_m" in X else AdArray(np.zeros(0))
            pf_ = X["p_f"] if "p_f" in X else AdArray(np.zeros(0))
            held = p.held_pressure or {}
            if p.decouple_flow:  # first guess (paper Remark 5): the pressures are held (p = p0 by default)
                eqs["matrix_mass"] = (X["p"] - held["p"]) if "p" in held else v["p"] + 0.0
            else:
                phi, phi_prev = self._porosity(v, prev, ref, p)
                eqs["matrix_mass"] = matrix_mass(fops, fl, X["p"], Xp["p"], vm, pf_, phi, phi_prev, dt,
                                                 bc_values=self.flow_bc.values, source=p.matrix_source)
            if self.has_fractures:
                a, a_prev = self._aperture_hydr(v, prev, p)
                if p.decouple_flow:
                    eqs["fracture_mass"] = (X["p_f"] - held["p_f"]) if "p_f" in held else v["p_f"] + 0.0
                else:
                    eqs["fracture_mass"] = fracture_mass(fops, fl, X["p_f"], Xp["p_f"], a, a_prev, vm, X["p"], dt,
                                                         fracture_bc_values=self.fracture_bc,
                                                         source=p.fracture_source)
                eqs["interface_flux"] = interface_flux(fops, fl, vm, X["p"], X["p_f"], a, p.normal_permeability,
                                                       bc_values=self.flow_bc.values)
        return eqs

    def contact_parameters(self, p: Parameters | None = None) -> ContactParameters:
        p = self.params if p is None else p
        return ContactParameters(friction=p.friction, dilation_angle=p.dilation_angle,
                                 reference_aperture=p.reference_aperture, t_char=p.t_char, c=p.c,
                                 contact=self.contact, friction_on="friction" in self.effects,
                                 dilation="dilation" in self.effects,
                                 tangential_form=self.scene.solver.tangential_form)

    def _jump_n(self, du_m) -> AdArray | np.ndarray:
        return self._n_sel @ (self.operators["mechanics"].jump @ du_m)

    def _aperture_hydr(self, v, prev, p: Parameters):
        """a_hydr = a_res + max(a_mech,0 + [u - u0]_n, 0) (eqs. (2a), (2c)); constant without mechanics."""
        nfc = self.mdg.fracture.num_cells
        if self.mech:
            a = af.maximum(self._jump_n(v["u_m"]) + p.reference_aperture, 0.0) + p.residual_aperture
            a_prev = np.maximum(self._jump_n(prev["u_m"]) + p.reference_aperture, 0.0) + p.residual_aperture
            return a, a_prev
        a = np.full(nfc, p.reference_aperture + p.residual_aperture)
        return a, a

    def reference_porosity(self, ref: ReferenceState, p: Parameters | None = None) -> np.ndarray | float:
        """phi0: the given in-situ porosity, or (``rock.reference_porosity = "stress"``) eq. (3d)
        phi_ref + alpha^2/K_dr tr(sigma0) + p0/M with sigma0, p0 of the reference state."""
        p = self.params if p is None else p
        if self.scene.rock.reference_porosity == "given" or not self.mech:
            return p.porosity
        ops = self.operators["mechanics"]
        X0 = self.state_values(ref)
        bc = self.mech_loads.values + ops.mortar_to_faces @ X0.get("u_m", np.zeros(ops.mortar_to_faces.shape[1]))
        sigma0 = ops.disc.stress_cell @ X0["u"] + ops.disc.stress_cell_bound @ bc
        if self.flow:
            sigma0 = sigma0 + self.operators["biot"].stress_cell_pressure @ X0["p"]
        sc = self.scene.rock
        return reference_porosity(p.porosity, sc.biot_alpha, self.rock.drained_bulk_modulus,
                                  sigma0.reshape(-1, 3), X0["p"] if self.flow else 0.0, self.minv)

    def _porosity(self, v, prev, ref: ReferenceState, p: Parameters):
        """phi = phi0 + [alpha div_h(u - u0) + K_cons (p - p0)]/|K| + (p - p0)/M (eq. (3c))."""
        g = self.mdg.matrix
        vol = g.cell_volumes
        phi0 = self.reference_porosity(ref, p)
        if not self.mech:
            return v["p"] * self.minv + phi0, prev["p"] * self.minv + phi0
        b = self.operators["biot"]
        ops = self.operators["mechanics"]
        alpha = b.alpha

        def phi(du, du_m, dp):
            inside = b.div_u @ du
            if self.has_fractures:
                inside = inside + b.bound_div_u @ (ops.mortar_to_faces @ du_m)
            return (inside * alpha + b.stabilization @ dp) * (1.0 / vol) + dp * self.minv + phi0

        dum = v["u_m"] if "u_m" in v else np.zeros(0)
        dum_p = prev["u_m"] if "u_m" in prev else np.zeros(0)
        return phi(v["u"], dum, v["p"]), phi(prev["u"], dum_p, prev["p"])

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
        """Nondimensional increments: displacements by c (1/u_char), pressures by 1/t_char,
        interface fluxes by their value for a t_char pressure drop over a_res/2, lambda by 1."""
        s = self.unknowns.zeros()
        p = self.params
        itf = self.mdg.interface
        for k in s:
            if k in ("u", "u_m"):
                s[k][:] = p.c
            elif k in ("p", "p_f"):
                s[k][:] = 1.0 / p.t_char
            elif k == "v_m":
                s[k][:] = 1.0 / (itf.cell_volumes * p.normal_permeability * 2.0 / p.residual_aperture * p.t_char)
            else:
                s[k][:] = 1.0
        return self.unknowns.join(s)

    def newton_options(self) -> NewtonOptions:
        """Newton options of ``[solver]`` (tolerances, iterations, line_search, freeze_after); the
        residual tolerance has the round-off floor 1e3 eps |y|_inf of the equilibrated rows (the
        residual of a row with ~50 unit-bounded entries errs by ~50 eps |y|_inf, 20x margin)."""
        s = self.scene.solver
        return NewtonOptions(residual_tol=s.newton_tolerance, increment_tol=s.newton_tolerance,
                             max_iterations=s.max_newton_iterations, line_search=s.line_search,
                             freeze_after=s.freeze_after, roundoff=1e3)

    def newton_scaling(self, dx, dx_prev, ref: ReferenceState, dt: float,
                       params: Parameters | None = None) -> tuple[np.ndarray, np.ndarray]:
        """(D, R): unknown scaling (``increment_scale``) and row equilibration of ``J D^-1`` at ``dx``.

        Newton works on nondimensional unknowns y = D x (displacements in u_char, pressures in
        t_char, ...) and equilibrated rows R (from the Jacobian at the start point, so
        deterministic): it solves R G(D^-1 y) = 0 (also used by ``solvers.diagnostics``)."""
        d = self.increment_scale()
        _, jac0 = self.assemble(dx, dx_prev, ref, dt, params)
        return d, self.row_scale((jac0 @ sps.diags(1.0 / d)).tocsr())

    def pressure_step_limit(self, ref: ReferenceState, d: np.ndarray) -> "object | None":
        """Line-search constraint (scaled unknowns y = D dx): the largest step in (0, 1] keeping
        every pressure where the density law exp(c_f (p - p_ref)) is valid, |c_f (p - p_ref)| <= 10
        (22 GPa for water), and changing it by at most 1/c_f per iteration; None without flow."""
        if not self.flow or self.fluid.compressibility == 0.0:
            return None
        cf, pref = self.fluid.compressibility, self.fluid.pressure_ref
        idx = np.concatenate([np.arange(self.unknowns.slice(k).start, self.unknowns.slice(k).stop)
                              for k in ("p", "p_f") if k in self.unknowns.names])
        p0 = np.concatenate([ref.get(k, self.unknowns.slice(k).stop - self.unknowns.slice(k).start)
                             for k in ("p", "p_f") if k in self.unknowns.names])
        lim = 10.0 / cf

        def limit(y: np.ndarray, dy: np.ndarray) -> float:
            p = p0 + y[idx] / d[idx]
            dp = dy[idx] / d[idx]
            step = 1.0
            big = np.abs(dp) > 1.0 / cf
            if np.any(big):
                step = min(step, float(np.min(1.0 / (cf * np.abs(dp[big])))))
            end = p + step * dp - pref
            out = np.abs(end) > lim
            if np.any(out):  # largest s with |p - p_ref + s dp| <= lim where the iterate is inside
                room = np.where(dp[out] > 0, lim - (p[out] - pref), -lim - (p[out] - pref)) / dp[out]
                step = min(step, float(np.min(np.clip(room, 0.0, 1.0))))
            return step

        return limit

    def solve_step(self, ref: ReferenceState, dt: float, dx_prev: np.ndarray | None = None,
                   dx_guess: np.ndarray | None = None, params: Parameters | None = None,
                   options: NewtonOptions | None = None) -> NewtonResult:
        """Solve G(dX; dX_prev, X0) = 0 for one (pseudo) time step by semi-smooth Newton."""
        dx_prev = np.zeros(self.unknowns.total) if dx_prev is None else dx_prev
        start = self.initial_guess(dx_prev, ref) if dx_guess is None else dx_guess
        opts = options or self.newton_options()
        # scaled residual = size of the correction still needed, in the units of D
        d, rs = self.newton_scaling(start, dx_prev, ref, dt, params)
        cinv = sps.diags(1.0 / d)
        rmat = sps.diags(rs)
        base = self.params if params is None else params
        cur = {"p": base}

        def freeze(branches: np.ndarray) -> None:  # hook of Newton's state-cycling guard
            cur["p"] = replace(base, contact_branch=branches.copy() if np.any(branches >= 0) else None)

        def fun(y):
            r, j = self.assemble(y / d, dx_prev, ref, dt, cur["p"])
            return rs * r, (rmat @ j @ cinv).tocsr()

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

    def initial_guess(self, dx_prev: np.ndarray, ref: ReferenceState) -> np.ndarray:
        """dX_prev; from a stress-free start (every contact traction zero) the fractures start
        closed at -t_char (see ``ContactMechanics.solve_step``)."""
        guess = dx_prev.copy()
        if "lambda" in self.unknowns.names:
            sl, sm = self.unknowns.slice("lambda"), self.unknowns.slice("u_m")
            lam = ref.get("lambda", sl.stop - sl.start) + dx_prev[sl]
            u_m = ref.get("u_m", sm.stop - sm.start) + dx_prev[sm]
            if not np.any(lam) and not np.any(u_m):  # stress-free start only
                g = guess[sl].reshape(-1, 2)
                g[:, 1] -= 1.0
                guess[sl] = g.ravel()
        return guess

    def contact_states(self, dx, dx_prev, ref: ReferenceState, params: Parameters | None = None) -> np.ndarray | None:
        if not self.contact:
            return None
        p = self.params if params is None else params
        U = self.unknowns
        d, dp = U.split(dx), U.split(dx_prev)
        lam = (d["lambda"] + ref.get("lambda", d["lambda"].size)).reshape(-1, 2)
        slip = (self.operators["mechanics"].jump @ (d["u_m"] - dp["u_m"])).reshape(-1, 2)[:, 0]
        return contact_state(lam[:, 1], lam[:, 0], slip * p.c, np.full(lam.shape[0], p.friction))

    def _describe_rows(self, idx) -> str:
        return self._blocks_note(self.equations.describe(idx))

    def _describe_cols(self, idx) -> str:
        return self._blocks_note(self.unknowns.describe(idx))

    def _blocks_note(self, text: str) -> str:
        if self.mech and self.has_fractures:
            blocks = floating_blocks(self.mdg)
            if blocks.size:
                text += f" (blocks {blocks[:10].tolist()} are cut out by fractures and held only by contact)"
        return text

    # ------------------------------------------------------------------ output
    def state_values(self, ref: ReferenceState, dx: np.ndarray | None = None) -> dict[str, np.ndarray]:
        """Total values X = X0 + dX per unknown."""
        d = self.unknowns.split(np.zeros(self.unknowns.total) if dx is None else dx)
        return {k: d[k] + ref.get(k, d[k].size) for k in d}

    def fields(self, ref: ReferenceState, dx: np.ndarray | None = None) -> dict[str, np.ndarray]:
        """Named fields of the state X0 + dX (DESIGN §7); absent when the scene does not compute them.

        For a naive reference (laws expanded around the stress-free state) the apertures and
        porosity are those of the naive model, i.e. relative to X = 0.
        """
        ref, dx = self._law_reference(ref, dx)
        X = self.state_values(ref, dx)
        du = self.unknowns.split(np.zeros(self.unknowns.total) if dx is None else dx)
        g, fr = self.mdg.matrix, self.mdg.fracture
        out: dict[str, np.ndarray] = {"cell_centers": g.cell_centers.copy()}
        p = self.params
        if self.mech:
            ops = self.operators["mechanics"]
            u_m = X.get("u_m", np.zeros(2 * self.mdg.interface.num_cells))
            bc = self.mech_loads.values + ops.mortar_to_faces @ u_m
            sig = ops.disc.stress_cell @ X["u"] + ops.disc.stress_cell_bound @ bc
            if self.flow:
                sig = sig + self.operators["biot"].stress_cell_pressure @ X["p"]
            out["displacement"] = X["u"].reshape(-1, 2)
            out["stress"] = sig.reshape(-1, 3)
        if self.flow:
            out["pressure"] = X["p"].copy()
            out["porosity"] = np.asarray(self._porosity(du, du, ref, p)[0])
        if self.has_fractures:
            out["fracture_cell_centers"] = fr.cell_centers.copy()
            out["fracture_tangent"] = fr.tangents.copy()
            out["fracture_normal"] = fr.normals.copy()
            if self.flow:
                out["fracture_pressure"] = X["p_f"].copy()
            if self.mech:
                ops = self.operators["mechanics"]
                out["jump"] = (ops.jump @ X["u_m"]).reshape(-1, 2)
                rel = self._jump_n(du["u_m"])
                a_mech = np.maximum(rel + p.reference_aperture, 0.0)
            else:
                a_mech = np.full(fr.num_cells, p.reference_aperture)
            out["aperture_mech"] = a_mech
            out["aperture_hydr"] = a_mech + p.residual_aperture
            if self.contact:
                out["traction"] = X["lambda"].reshape(-1, 2) * p.t_char
                out["contact_state"] = self.contact_states(
                    np.zeros(self.unknowns.total) if dx is None else dx,
                    np.zeros(self.unknowns.total), ref)
        return out

    def _law_reference(self, ref: ReferenceState, dx: np.ndarray | None):
        """(reference of the constitutive laws, increments over it) for a state."""
        if ref.meta.get("laws_reference") == "stress_free":
            base = ref.meta["increments"]
            return self.zero_reference(), base.copy() if dx is None else base + dx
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
            injection: dict | None = None, on_step=None) -> "RunResult":
        """Forward implicit-Euler run from ``reference`` over ``[simulation]`` (or the arguments)."""
        from .solvers.timestepping import TimeSchedule, run_implicit_euler

        sim = self.scene.simulation
        end = end_time if end_time is not None else (sim.end_time if sim else 864000.0)
        step = time_step if time_step is not None else (sim.time_step if sim else 86400.0)
        if injection is None and sim is not None and sim.injection is not None:
            injection = {"point": sim.injection.point, "fracture_cell": sim.injection.fracture_cell,
                         "rate": sim.injection.rate}
        params = self.params
        target = None
        if injection:
            params, target = self._with_injection(injection)
        base, dx0 = self._law_reference(reference, None)
        dx0 = np.zeros(self.unknowns.total) if dx0 is None else dx0
        states: list[RunState] = []

        def one(x_prev, t, dt):
            return self.solve_step(base, dt, dx_prev=x_prev, params=params)

        def record(rec, x):
            states.append(RunState(time=rec.time, dx=x.copy(), newton_iterations=rec.newton_iterations,
                                   cuts=rec.cuts))
            if on_step is not None:
                on_step(rec)

        t0 = time.perf_counter()
        final, records = run_implicit_euler(one, dx0, TimeSchedule(end_time=end, time_step=step), on_step=record)
        self.timings["run"] = time.perf_counter() - t0
        return RunResult(reference=base, states=states, history=records, injection=target)

    def _with_injection(self, injection: dict):
        """Parameters with a point source (kg/s) in the nearest fracture cell (or matrix cell)."""
        rate = float(injection.get("rate", 1e-3))
        fr, g = self.mdg.fracture, self.mdg.matrix
        cell = injection.get("fracture_cell")
        point = injection.get("point")
        if self.has_fractures and (cell is not None or point is not None):
            if cell is None:
                cell = int(np.argmin(np.linalg.norm(fr.cell_centers - np.asarray(point), axis=1)))
            if not 0 <= int(cell) < fr.num_cells:
                raise ValueError(f"simulation.injection.fracture_cell = {cell} is not a fracture cell "
                                 f"(0..{fr.num_cells - 1})")
            src = np.zeros(fr.num_cells)
            src[int(cell)] = rate
            return replace(self.params, fracture_source=src), ("fracture", int(cell))
        c = int(np.argmin(np.linalg.norm(g.cell_centers - np.asarray(point if point is not None else g.cell_centers[0]), axis=1)))
        src = np.zeros(g.num_cells)
        src[c] = rate
        return replace(self.params, matrix_source=src), ("matrix", c)

    def darcy_flux(self, ref: ReferenceState, dx: np.ndarray | None = None) -> np.ndarray:
        """Matrix Darcy flux per face of the state X0 + dX, without the mobility 1/mu:
        ``-K (grad p - rho g) . n |f|`` per unit depth; divide by mu for m^2/s."""
        X = self.state_values(ref, dx)
        vm = X.get("v_m", np.zeros(0))
        q = matrix_darcy_flux(self.operators["flow"], self.fluid, AdArray(X["p"]), AdArray(vm),
                              bc_values=self.flow_bc.values)
        return q.val if isinstance(q, AdArray) else q

    def export(self, ref: ReferenceState, out_dir, dx: np.ndarray | None = None) -> list[Path]:
        """VTU files of the state (matrix and fracture fields) via meshio."""
        from .io.vtk import write_mdgrid

        f = self.fields(ref, dx)
        cell = {k: f[k] for k in MATRIX_FIELDS if k in f}
        frac = {k: f[k] for k in FRACTURE_FIELDS if k in f} if self.has_fractures else None
        return write_mdgrid(self.mdg, out_dir, cell_data=cell, fracture_data=frac)

    def dofs(self) -> dict[str, int]:
        return self.unknowns.as_dict()


@dataclass(frozen=True, eq=False)
class RunState:
    time: float
    dx: np.ndarray  # increments over the run's reference
    newton_iterations: int
    cuts: int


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
    e = scene.effects
    switches = {n: bool(getattr(e, n)) for n in fx.EFFECTS}
    try:
        effects = fx.resolve(switches, mdg.fracture.num_cells > 0)
    except fx.EffectError as err:
        from .scene import SceneError
        raise SceneError(str(err), key="effects") from err
    model = Model(scene=scene, mdg=mdg, effects=effects, params=Parameters.from_scene(scene), mesh_report=report)
    model.timings["mesh"] = t_mesh
    return model
