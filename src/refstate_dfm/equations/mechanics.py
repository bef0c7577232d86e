"""Momentum balance and interface force balance on the split grid (paper eqs. (4e)–(4f)).

Operators are built once per grid (:func:`build_mechanics_operators`); the residual functions
are pure functions of AdArrays. Conventions (``docs/grids.md``, ``docs/contact_mechanics.md``):

* face tractions ``T = S u + B (g + Pi u_m) [+ grad_p p]`` (force per unit depth, along the face
  normal; outward on boundary and wall faces); fracture walls are Dirichlet faces, both global
  components, whose data are the interface displacements ``u_m``;
* momentum per cell: ``div T + b |K| = 0``;
* force balance per interface cell ``m`` of side ``s`` (-1: side 1, whose outward normal is
  +n): ``T_wall = -s |m| (t_char R^T lambda - p_f n)``, i.e. the matrix traction on each wall is
  the contact traction plus the fracture fluid pressure (eq. (4f), tension positive).

Rows are nondimensionalized: momentum by ``t_char sqrt|K|``, force balance by ``t_char |m|``.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sps
from scipy.sparse.linalg import spsolve

from ..ad import AdArray
from ..discretization.mechanics_bc import VectorBC, normal_tangent_basis
from ..discretization.mpsa import MechanicsDiscretization, mpsa
from ..discretization.stiffness import Stiffness
from ..errors import InputError
from ..grids.mdgrid import FRACTURE_WALL, SIDE_NAMES, MixedDimensionalGrid
from .effects import GLOBAL, INTERFACE, MATRIX, Effect, Evaluation, Var, _register_builtin

MECHANICS_BC_TYPES = ("traction", "rollers", "fixed")


class MechanicsSetupError(InputError):
    """The mechanics problem is ill-posed as set up (names the side, block or face)."""


def mechanics_bc(mdg: MixedDimensionalGrid, sides: dict[str, str]) -> VectorBC:
    """Boundary types per box side ('traction', 'rollers', 'fixed'); walls Dirichlet (global)."""
    g = mdg.matrix
    groups: dict[str, list[np.ndarray]] = {"neumann": [], "rollers": [], "dirichlet": []}
    for side in SIDE_NAMES:
        kind = sides.get(side, "traction")
        if kind not in MECHANICS_BC_TYPES:
            raise MechanicsSetupError(f"boundary.{side}.mechanics: unknown type {kind!r}; "
                                      f"choose from {MECHANICS_BC_TYPES}")
        key = {"traction": "neumann", "rollers": "rollers", "fixed": "dirichlet"}[kind]
        groups[key].append(mdg.side_faces(side))
    groups["dirichlet"].append(np.flatnonzero(mdg.face_side == FRACTURE_WALL))
    cat = {k: np.concatenate(v) if v else np.zeros(0, int) for k, v in groups.items()}
    return VectorBC.from_faces(g, dirichlet=cat["dirichlet"], neumann=cat["neumann"], rollers=cat["rollers"])


@dataclass(frozen=True, eq=False)
class MechanicsOperators:
    """Linear operators of the mechanics on a split grid, computed once."""

    mdg: MixedDimensionalGrid
    disc: MechanicsDiscretization
    bc: VectorBC
    div: sps.csr_matrix  # (2Nc x 2Nf)
    mortar_to_faces: sps.csr_matrix  # (2Nf x 2Nm): u_m as Dirichlet data of wall faces
    wall_traction: sps.csr_matrix  # (2Nm x 2Nf): wall rows of T
    jump: sps.csr_matrix  # (2Nfc x 2Nm): R (u_side2 - u_side1)
    contact_to_mortar: sps.csr_matrix  # (2Nm x 2Nfc): -s |m| R^T  (times t_char)
    pressure_to_mortar: sps.csr_matrix  # (2Nm x Nfc): -s |m| n  (times -p_f)
    rigid: sps.csr_matrix | None  # (k x 2Nc) constraints removing unconstrained rigid modes
    momentum_scale: np.ndarray  # (2Nc,) 1 / sqrt|K|
    force_scale: np.ndarray  # (2Nm,) 1 / |m|

    @property
    def num_rigid(self) -> int:
        return 0 if self.rigid is None else self.rigid.shape[0]


def tip_width(scene) -> float | None:
    """The MPSA crack-tip width of ``scene`` (``[solver] tip_width``; None for 0, the plain
    average), for every discretization of the model's mechanics (mechanics, Biot, thermal)."""
    w = float(scene.solver.tip_width)
    return w if w > 0 else None


def build_mechanics_operators(mdg: MixedDimensionalGrid, stiffness: Stiffness, bc: VectorBC,
                              disc: MechanicsDiscretization | None = None) -> MechanicsOperators:
    """MPSA on the split grid plus the interface operators; see the module docstring."""
    g, itf, fr = mdg.matrix, mdg.interface, mdg.fracture
    walls = itf.matrix_face
    d = bc.dirichlet
    if walls.size and not (np.all(d[walls]) and (bc.basis is None or np.allclose(bc.basis[walls], np.eye(2)))):
        raise MechanicsSetupError("fracture wall faces must be Dirichlet in both global components")
    disc = disc if disc is not None else mpsa(g, stiffness, bc)
    rot = fr.rotations()  # (Nfc, 2, 2) rows t, n
    nm = itf.num_cells
    blocks = (-itf.side[:, None, None] * itf.cell_volumes[:, None, None]
              * np.transpose(rot[itf.fracture_cell], (0, 2, 1)))
    rows = 2 * np.arange(nm)[:, None, None] + np.arange(2)[None, :, None]
    cols = 2 * itf.fracture_cell[:, None, None] + np.arange(2)[None, None, :]
    rows, cols = np.broadcast_arrays(rows, cols)
    contact_to_mortar = sps.csr_matrix((blocks.ravel(), (rows.ravel(), cols.ravel())),
                                       shape=(2 * nm, 2 * fr.num_cells))
    pn = -itf.side[:, None] * itf.cell_volumes[:, None] * fr.normals[itf.fracture_cell]
    pressure_to_mortar = sps.csr_matrix(
        (pn.ravel(), (np.arange(2 * nm), np.repeat(itf.fracture_cell, 2))), shape=(2 * nm, fr.num_cells))
    return MechanicsOperators(
        mdg=mdg, disc=disc, bc=bc, div=g.divergence(dim=2),
        mortar_to_faces=itf.mortar_to_matrix(2), wall_traction=itf.matrix_to_mortar(2),
        jump=itf.jump(rot), contact_to_mortar=contact_to_mortar, pressure_to_mortar=pressure_to_mortar,
        rigid=rigid_mode_constraints(mdg, bc),
        momentum_scale=np.repeat(1.0 / np.sqrt(g.cell_volumes), 2),
        force_scale=np.repeat(1.0 / itf.cell_volumes, 2) if nm else np.zeros(0))


def rigid_mode_constraints(mdg: MixedDimensionalGrid, bc: VectorBC, tol: float = 1e-10) -> sps.csr_matrix | None:
    """Constraints on the rigid-body modes that the outer Dirichlet data leaves free.

    The rigid modes (x- and y-translation, rotation about the centroid) are evaluated on the
    Dirichlet components of the outer boundary faces (in their face basis); the modes in the
    null space of that matrix are unconstrained (all three under traction on every side). Each
    free mode gets one constraint ``r(x_a) . u_a + r(x_b) . u_b = 0`` on two *anchor* cells: the
    cells nearest to the bottom-left and bottom-right corners of the box, far from the
    fractures of a typical scene (the rotation is taken about the anchors' midpoint). The
    constraints enter the momentum balance with Lagrange
    multipliers (the reactions at the anchors). Under balanced loads the translation reactions
    vanish to round-off and the rotation reaction is the small discrete torque imbalance of
    MPSA-W's weak symmetry. Anchoring at two cells keeps the Jacobian sparse: constraints on
    all cells would add dense rows and columns that ruin the fill-reducing ordering of the
    direct solver (measured: 1.4 s instead of 0.1 s per pardiso factorization at 15k unknowns).
    Returns None if all modes are fixed.
    """
    g = mdg.matrix
    outer = (mdg.face_side >= 0) & (mdg.face_side < FRACTURE_WALL)
    f = np.flatnonzero(outer)
    x0, y0, x1, _ = mdg.box
    touching = np.isin(mdg.cell_block, np.unique(mdg.cell_block[g.face_cells[f, 0]]))
    cand = np.flatnonzero(touching)
    anchors = [int(cand[np.argmin(np.linalg.norm(g.cell_centers[cand] - corner, axis=1))])
               for corner in ((x0, y0), (x1, y0))]
    # rotation about the anchors' midpoint: its reactions then have no net force, so under a
    # balanced load the translation multipliers vanish and only the rotation one is nonzero
    xc = g.cell_centers[anchors].mean(axis=0)
    basis = bc.full_basis() if hasattr(bc, "full_basis") else np.tile(np.eye(2), (g.num_faces, 1, 1))

    def modes(x: np.ndarray) -> np.ndarray:  # (n, 3, 2): value of each mode at x
        r = x - xc
        m = np.zeros((x.shape[0], 3, 2))
        m[:, 0, 0] = 1.0
        m[:, 1, 1] = 1.0
        m[:, 2, 0], m[:, 2, 1] = -r[:, 1], r[:, 0]
        return m

    vals = np.einsum("fkd,fjd->fjk", basis[f], modes(g.face_centers[f]))  # (nf, 3, 2): comp k
    rows = np.transpose(vals, (0, 2, 1))[bc.dirichlet[f]]  # (ndir, 3)
    if rows.shape[0]:
        _, s, vt = np.linalg.svd(rows / np.abs(rows).max(), full_matrices=True)
        free = vt[int(np.sum(s > tol)):]
    else:
        free = np.eye(3)
    if free.shape[0] == 0:
        return None
    length = max(np.ptp(g.nodes, axis=0).max(), 1e-300)
    w = np.einsum("kj,njd->knd", free, modes(g.cell_centers[anchors])) / length  # (k, 2 anchors, 2)
    k = free.shape[0]
    r = np.repeat(np.arange(k), 4)
    c = np.tile((2 * np.asarray(anchors)[:, None] + np.arange(2)).ravel(), k)
    return sps.csr_matrix((w.reshape(k, 4).ravel(), (r, c)), shape=(k, 2 * g.num_cells))


def floating_blocks(mdg: MixedDimensionalGrid) -> np.ndarray:
    """Ids of matrix blocks (``mdg.cell_block``) that touch no outer boundary face."""
    g = mdg.matrix
    outer = (mdg.face_side >= 0) & (mdg.face_side < FRACTURE_WALL)
    touching = np.unique(mdg.cell_block[g.face_cells[outer, 0]])
    return np.setdiff1d(np.arange(mdg.num_blocks), touching)


def small_floating_blocks(mdg: MixedDimensionalGrid, max_cells: int = 2) -> np.ndarray:
    """Ids of the floating blocks (:func:`floating_blocks`) of at most ``max_cells`` matrix cells:
    with cell-centred contact a wall of one fracture cell is one contact point, and a 1-cell
    block whose three walls slip can rotate about its circumcentre (docs/iterative_solvers.md)."""
    blocks = floating_blocks(mdg)
    cells = np.bincount(mdg.cell_block, minlength=mdg.num_blocks)
    return blocks[cells[blocks] <= max_cells]


def small_blocks_note(mdg: MixedDimensionalGrid) -> str:
    """A hint for a failed contact solve: the tiny enclosed blocks of the mesh, if any ("" if none)."""
    small = small_floating_blocks(mdg)
    if not small.size:
        return ""
    return (f"; the mesh has {small.size} blocks of at most 2 cells enclosed by fractures "
            f"({small[:10].tolist()}): with their walls open or slipping nothing may hold them (one contact "
            "point per wall); mesh.intersection_refinement < 1 refines them")


def floating_blocks_note(mdg: MixedDimensionalGrid, text: str) -> str:
    """``text`` (a solver message naming rows or unknowns) with the blocks that only contact holds."""
    blocks = floating_blocks(mdg)
    if blocks.size:
        text += f" (blocks {blocks[:10].tolist()} are cut out by fractures and held only by contact)"
    return text


def reject_floating_blocks(mdg: MixedDimensionalGrid) -> None:
    """Raise :class:`MechanicsSetupError` naming the blocks that only contact could hold (for
    models whose fractures are traction-free: contact off)."""
    blocks = floating_blocks(mdg)
    if blocks.size:
        raise MechanicsSetupError(
            f"matrix blocks {blocks[:10].tolist()} are cut out by traction-free fractures "
            "(contact is off): they float; switch contact on or remove the enclosing fractures")


def rigid_constraints(ops: MechanicsOperators, u: AdArray) -> AdArray:
    """C u = 0: the free rigid modes of the cell displacements vanish (scaled per metre)."""
    return ops.rigid @ u


def traction_load(mdg: MixedDimensionalGrid, stress: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Neumann data (Nf, 2) for a cell-independent stress ``(sxx, syy, sxy)`` on ``faces``:
    the force sigma . n |f| on each face, in global components."""
    g = mdg.matrix
    sxx, syy, sxy = stress
    n = g.face_normals[faces]
    out = np.zeros((g.num_faces, 2))
    out[faces, 0] = sxx * n[:, 0] + sxy * n[:, 1]
    out[faces, 1] = sxy * n[:, 0] + syy * n[:, 1]
    return out


__all__ = ["MechanicsOperators", "MechanicsSetupError", "build_mechanics_operators", "mechanics_bc",
           "rigid_mode_constraints", "floating_blocks", "floating_blocks_note", "reject_floating_blocks",
           "small_floating_blocks", "small_blocks_note",
           "rigid_constraints", "traction_load", "normal_tangent_basis", "BalanceOperators",
           "build_balance_operators", "Mechanics", "MECHANICS"]


@dataclass(frozen=True, eq=False)
class BalanceOperators:
    """The elastic part of the momentum and wall force-balance rows, precomputed once per grid.

    ``momentum = Ms [div (S u + B (g + Pi u_m))] / t_char + Ms C^T mu`` and
    ``force_balance = Fs [W (S u + B (g + Pi u_m))] / t_char`` (eqs. (4e), (4f)), with ``Ms`` /
    ``Fs`` the nondimensionalizing row scales and the rigid-mode multipliers mu in t_char units.
    Precomputed products (``div S``, ``div B Pi``, ``W S``, ...) avoid sparse matrix-matrix
    products per residual evaluation. The other terms of these rows belong to the effects that
    cause them: the contact traction (``equations/contact.py``), the Biot pressure force
    (``equations/poromechanics.py``), the fracture pressure on the walls
    (``equations/wall_pressure.py``) and the weight (``equations/gravity.py``); each is added
    in the same row scaling (``row_scale``: momentum ``Ms``, force balance ``Fs``).
    """

    momentum: dict[str, sps.csr_matrix]  # "u", "u_m": physical units (divide by t_char)
    force: dict[str, sps.csr_matrix]
    momentum_bc: sps.csr_matrix
    force_bc: sps.csr_matrix
    momentum_rigid: sps.csr_matrix | None  # already in t_char units
    momentum_scale: sps.dia_matrix  # Ms
    force_scale: sps.dia_matrix  # Fs
    div: sps.csr_matrix  # (2Nc x 2Nf)
    wall_traction: sps.csr_matrix  # (2Nm x 2Nf)

    def rows(self, face_op: sps.spmatrix) -> tuple[sps.csr_matrix, sps.csr_matrix]:
        """(``Ms div op``, ``Fs W op``): the momentum and force-balance rows of a face-traction
        operator ``op`` (e.g. the Biot pressure force), in this balance's row scaling."""
        return ((self.momentum_scale @ self.div @ face_op).tocsr(),
                (self.force_scale @ self.wall_traction @ face_op).tocsr())


def build_balance_operators(ops: MechanicsOperators) -> BalanceOperators:
    """Precompute :class:`BalanceOperators` of the mechanics operators ``ops``."""
    d = ops.disc
    ms = sps.diags(ops.momentum_scale)
    fs = sps.diags(ops.force_scale)
    div_b = (ops.div @ d.bound_stress).tocsr()
    w_b = (ops.wall_traction @ d.bound_stress).tocsr()
    mom = {"u": (ms @ ops.div @ d.stress).tocsr(), "u_m": (ms @ div_b @ ops.mortar_to_faces).tocsr()}
    force = {"u": (fs @ ops.wall_traction @ d.stress).tocsr(),
             "u_m": (fs @ w_b @ ops.mortar_to_faces).tocsr()}
    rigid = None if ops.rigid is None else (ms @ ops.rigid.T).tocsr()
    return BalanceOperators(momentum=mom, force=force, momentum_bc=(ms @ div_b).tocsr(), force_bc=(fs @ w_b).tocsr(),
                            momentum_rigid=rigid, momentum_scale=ms, force_scale=fs, div=ops.div,
                            wall_traction=ops.wall_traction)


def _linear(blocks: dict[str, sps.csr_matrix], x: dict) -> AdArray:
    out = None
    for name, op in blocks.items():
        if name in x:
            term = op @ x[name]
            out = term if out is None else out + term
    return out


# ---------------------------------------------------------------------------- the effect
class Mechanics(Effect):
    """Effect ``mechanics``: linear elasticity on the split grid (MPSA-W), eqs. (4e)–(4f).

    Unknowns ``u`` (matrix cells), ``u_m`` (interface cells, global frame) and, where the outer
    boundary leaves rigid modes free, the multipliers ``rigid``; equations ``momentum``,
    ``force_balance`` and ``rigid``. Provides the quantities ``jump`` ([u - u0] in the local
    frame, now and at the previous step) and ``aperture_mech`` (law (2a)) to the other effects.
    """

    name = "mechanics"
    order = 10
    operators = ("mpsa",)
    unknowns = (Var("u", MATRIX, 2), Var("u_m", INTERFACE, 2), Var("rigid", GLOBAL, 1))
    equations = (Var("momentum", MATRIX, 2), Var("force_balance", INTERFACE, 2), Var("rigid", GLOBAL, 1))
    summary = "u, u_m: momentum balance (4e) and wall force balance (4f), MPSA-W"

    def default(self, switches, has_fractures) -> bool:
        return True

    def setup(self, model) -> None:
        from ..discretization.stiffness import isotropic_stiffness
        from .loads import mechanics_loads

        mdg, g = model.mdg, model.mdg.matrix
        model.mech_loads = mechanics_loads(model.scene, mdg)
        stiff = isotropic_stiffness(model.rock.shear_modulus, model.rock.lame_lambda, g.num_cells)
        model.config["stiffness"] = stiff
        disc = model.config.get("mechanics_discretization")  # a coupling may discretize it (Biot)
        disc = (disc(g, stiff, model.mech_loads.bc) if disc is not None
                else mpsa(g, stiff, model.mech_loads.bc, tip_width=tip_width(model.scene)))
        if model.has_fractures and "contact" not in model.effects:
            reject_floating_blocks(mdg)  # traction-free fractures cannot hold a cut-out block
        self.attach(model, build_mechanics_operators(mdg, stiff, model.mech_loads.bc, disc=disc))

    def attach(self, model, ops: MechanicsOperators) -> None:
        """Install discretized mechanics operators ``ops`` in ``model``: the balance rows, the
        fracture selectors and the quantities ``jump`` and ``aperture_mech`` (also used by
        :class:`~refstate_dfm.equations.contact_mechanics.ContactMechanics`)."""
        mdg = ops.mdg
        model.operators["mechanics"] = ops
        model.operators["balance"] = build_balance_operators(ops)
        if mdg.fracture.num_cells:
            nfc = mdg.fracture.num_cells
            model.config["t_sel"], model.config["n_sel"] = _selector(nfc, 0), _selector(nfc, 1)
            model.providers.provide("jump", _jump, self.name)
            model.providers.provide("aperture_mech", _aperture_mech, self.name)
        model.contribute("cell_stress", _cell_stress, self.name)

    def counts(self, model) -> dict[str, int]:
        return {"rigid": model.operators["mechanics"].num_rigid}

    def residual(self, ev: Evaluation) -> None:
        p, X = ev.params, ev.X
        bal: BalanceOperators = ev.model.operators["balance"]
        bcv = ev.model.mech_loads.values
        if p.load_factor != 1.0:  # load ramping (initializer): the boundary data are scaled
            bcv = bcv * p.load_factor
        inv_t = 1.0 / p.t_char
        # scale the unknowns (diagonal Jacobians: cheap) rather than the products' CSR blocks
        Xs = {k: X[k] * inv_t for k in ("u", "u_m") if k in X}
        mom = _linear(bal.momentum, Xs) + bal.momentum_bc @ (bcv * inv_t)
        if "rigid" in X:
            # the rigid-mode multipliers are part of the state (the reaction to the discrete torque
            # imbalance of MPSA-W's weak symmetry); the constraints act on the increments
            mom = mom + bal.momentum_rigid @ X["rigid"]
            ev.add("rigid", rigid_constraints(ev.model.operators["mechanics"], ev.v["u"]))
        ev.add("momentum", mom)
        if "u_m" in X:
            ev.add("force_balance", _linear(bal.force, Xs) + bal.force_bc @ (bcv * inv_t))

    def fields(self, model, ev: Evaluation, out: dict[str, np.ndarray]) -> None:
        g = model.mdg.matrix
        X0 = {k: ev.ref.get(k, model.unknowns.size(k)) for k in model.unknowns.names}
        sigma0 = model.total("cell_stress", X0, True)
        d_strain = model.total("cell_stress", {"u": ev.v["u"].val, "u_m": _val(ev.v.get("u_m"))}, False,
                               only=self.name)
        dp = ev.v["p"].val if "p" in ev.v else np.zeros(g.num_cells)
        d_press = (model.total("cell_stress", {"p": dp}, False, only="poromechanics").reshape(-1, 3)
                   if "poromechanics" in model.couplings else None)
        alpha = model.rock.biot_alpha if "poromechanics" in model.couplings else 0.0
        out["displacement"] = ev.X["u"].val.reshape(-1, 2).copy()
        out["stress"] = np.asarray(model.laws.stress(d_strain.reshape(-1, 3), sigma0=sigma0.reshape(-1, 3),
                                                     alpha=alpha, dp=dp, pressure_stress=d_press))
        if model.has_fractures:
            ops = model.operators["mechanics"]
            out["jump"] = (ops.jump @ ev.X["u_m"].val).reshape(-1, 2)
            a_mech = ev.quantity("aperture_mech")[0]
            out["aperture_mech"] = np.asarray(a_mech.val)
            if not ev.has("aperture_hydr"):  # no flow: the hydraulic aperture (2c) is still a field
                a_hydr = model.laws.aperture_hydr(a_mech, a_res=ev.params.residual_aperture)
                out["aperture_hydr"] = np.asarray(a_hydr.val)

    def scales(self, model) -> dict[str, np.ndarray | float]:
        return {"u": model.params.c, "u_m": model.params.c, "rigid": 1.0}

    def transfer(self, model, guess: dict[str, np.ndarray], source, source_dx: dict[str, np.ndarray],
                 fracture_map: np.ndarray) -> None:
        """The jumps of ``source`` (the same scene on another mesh) on this model's fracture
        cells (``fracture_map``: the source cell of each), as the minimum-norm interface
        displacements with those jumps (u_m = J^T (J J^T)^-1 [u]; +-[u]/2 on the two walls).
        ``u`` is left as it is: with the laws piecewise linear in the jump the first
        linearization depends on the start only through the contact branches, which the jumps
        and tractions decide (initialization/coarse.py)."""
        if "u_m" not in source_dx or not fracture_map.size:
            return
        jump_src = (source.operators["mechanics"].jump @ source_dx["u_m"]).reshape(-1, 2)
        jump = model.operators["mechanics"].jump
        target = jump_src[fracture_map].ravel()
        guess["u_m"][:] = jump.T @ spsolve((jump @ jump.T).tocsc(), target)


def _val(x):
    return None if x is None else x.val


def _cell_stress(model, X: dict[str, np.ndarray], with_bc: bool) -> np.ndarray:
    """Cell stress (3Nc,) of the mechanics part R (S u + B (g + Pi u_m)) (eq. (3a), discrete)."""
    ops = model.operators["mechanics"]
    u_m = X.get("u_m")
    face = ops.mortar_to_faces @ u_m if u_m is not None and u_m.size else np.zeros(ops.disc.stress_cell_bound.shape[1])
    if with_bc:
        face = face + model.mech_loads.values
    return ops.disc.stress_cell @ X["u"] + ops.disc.stress_cell_bound @ face


def _jump(ev: Evaluation):
    """[u - u0] and [u - u0]_prev per fracture cell, local frame (interleaved t, n)."""
    jump = ev.model.operators["mechanics"].jump
    return jump @ ev.v["u_m"], jump @ ev.prev["u_m"]


def _aperture_mech(ev: Evaluation):
    """a_mech (law (2a)) now and at the previous step, from the normal jump increments."""
    m = ev.model
    n_sel = m.config["n_sel"]
    jump, jump_prev = ev.quantity("jump")
    a0 = ev.params.reference_aperture
    return (m.laws.aperture_mech(n_sel @ jump, a_mech0=a0), m.laws.aperture_mech(n_sel @ jump_prev, a_mech0=a0))


def _selector(n: int, k: int) -> sps.csr_matrix:
    """Picks component ``k`` of interleaved 2-vectors (n x 2n)."""
    return sps.csr_matrix((np.ones(n), (np.arange(n), 2 * np.arange(n) + k)), shape=(n, 2 * n))


MECHANICS = _register_builtin(Mechanics())
