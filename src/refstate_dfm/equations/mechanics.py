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

from ..ad import AdArray
from ..discretization.mechanics_bc import VectorBC, normal_tangent_basis
from ..discretization.mpsa import MechanicsDiscretization, mpsa
from ..discretization.stiffness import Stiffness
from ..grids.mdgrid import FRACTURE_WALL, SIDE_NAMES, MixedDimensionalGrid

MECHANICS_BC_TYPES = ("traction", "rollers", "fixed")


class MechanicsSetupError(ValueError):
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
    blocks = -itf.side[:, None, None] * itf.cell_volumes[:, None, None] * np.transpose(rot[itf.fracture_cell], (0, 2, 1))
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
    fractures of a typical scene (the rotation is taken about the anchors' midpoint). The constraints enter the momentum balance with Lagrange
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


def reject_floating_blocks(mdg: MixedDimensionalGrid) -> None:
    """Raise :class:`MechanicsSetupError` naming the blocks that only contact could hold (for
    models whose fractures are traction-free: contact off)."""
    blocks = floating_blocks(mdg)
    if blocks.size:
        raise MechanicsSetupError(
            f"matrix blocks {blocks[:10].tolist()} are cut out by traction-free fractures "
            "(contact is off): they float; switch contact on or remove the enclosing fractures")


def face_tractions(ops: MechanicsOperators, u: AdArray, u_m: AdArray, bc_values: np.ndarray,
                   pressure_force: AdArray | None = None) -> AdArray:
    """T = S u + B (g + Pi u_m) (+ the Biot pressure force), 2Nf rows (N/m)."""
    t = ops.disc.stress @ u + ops.disc.bound_stress @ (ops.mortar_to_faces @ u_m + bc_values)
    return t if pressure_force is None else t + pressure_force


def momentum_balance(ops: MechanicsOperators, traction: AdArray, body_force: np.ndarray | AdArray | None,
                     t_char: float, multipliers: AdArray | None = None) -> AdArray:
    """div T + b |K| (+ C^T mu) = 0 per cell and component (eq. (4e)), nondimensional.

    ``body_force`` is the cell-integrated force (2Nc,) in N/m (e.g. rho_b g |K|).
    """
    r = ops.div @ traction
    if body_force is not None:
        r = r + body_force
    if multipliers is not None:
        r = r + ops.rigid.T.tocsr() @ multipliers * t_char
    return r.scale(ops.momentum_scale / t_char)


def interface_force_balance(ops: MechanicsOperators, traction: AdArray, lam: AdArray | None,
                            t_char: float, p_f: AdArray | np.ndarray | None = None) -> AdArray:
    """T_wall + s|m| t_char R^T lambda - s|m| p_f n = 0 per interface cell (eq. (4f))."""
    r = ops.wall_traction @ traction
    if lam is not None:
        r = r - ops.contact_to_mortar @ lam * t_char
    if p_f is not None:
        r = r + ops.pressure_to_mortar @ p_f
    return r.scale(ops.force_scale / t_char)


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
           "rigid_mode_constraints", "floating_blocks", "reject_floating_blocks", "face_tractions", "momentum_balance",
           "interface_force_balance", "rigid_constraints", "traction_load", "normal_tangent_basis"]


@dataclass(frozen=True, eq=False)
class LinearBalance:
    """The momentum and force-balance rows as precomputed products (computed once per grid).

    ``momentum = Ms [div (S u + B (g + Pi u_m) + G p) + b] / t_char + Ms C^T mu`` and
    ``force_balance = Fs [W (S u + B (g + Pi u_m) + G p) + P p_f] / t_char - Fs L lambda``, with
    ``Ms``/``Fs`` the nondimensionalizing row scales, lambda and the rigid-mode multipliers mu in
    units of t_char. Precomputing ``div S``, ``div B Pi``, ``W S`` ... avoids a sparse
    matrix-matrix product per residual evaluation: the linear blocks are constant, only the
    nonlinear rows are re-evaluated (the same equations as :func:`momentum_balance` and
    :func:`interface_force_balance`, which the tests compare).
    """

    physical: tuple[dict[str, sps.csr_matrix], dict[str, sps.csr_matrix]]  # (momentum, force)
    scaled: tuple[dict[str, sps.csr_matrix], dict[str, sps.csr_matrix]]  # blocks of t_char units
    bc: tuple[sps.csr_matrix, sps.csr_matrix]
    momentum_scale: np.ndarray

    def evaluate(self, x: dict[str, AdArray], bc_values: np.ndarray, body_force: np.ndarray | None,
                 t_char: float) -> tuple[AdArray, AdArray]:
        """(momentum, force_balance) for the variables present in ``x`` (total values)."""
        out = []
        for k in (0, 1):
            r = _sum_products(self.physical[k], x) + self.bc[k] @ bc_values
            if k == 0 and body_force is not None:
                r = r + self.momentum_scale * body_force
            r = r.scale(1.0 / t_char)
            nd = _sum_products(self.scaled[k], x)
            out.append(r if nd is None else r + nd)
        return out[0], out[1]


def _sum_products(ops: dict[str, sps.csr_matrix], x: dict[str, AdArray]) -> AdArray | None:
    out = None
    for name, op in ops.items():
        if name in x:
            term = op @ x[name]
            out = term if out is None else out + term
    return out


def build_linear_balance(ops: MechanicsOperators, grad_p: sps.csr_matrix | None = None) -> LinearBalance:
    """Precompute the products of :class:`LinearBalance` (``grad_p``: Biot pressure force)."""
    d = ops.disc
    ms = sps.diags(ops.momentum_scale)
    fs = sps.diags(ops.force_scale)
    div_b = (ops.div @ d.bound_stress).tocsr()
    w_b = (ops.wall_traction @ d.bound_stress).tocsr()
    mom = {"u": (ms @ ops.div @ d.stress).tocsr(), "u_m": (ms @ div_b @ ops.mortar_to_faces).tocsr()}
    force = {"u": (fs @ ops.wall_traction @ d.stress).tocsr(),
             "u_m": (fs @ w_b @ ops.mortar_to_faces).tocsr(),
             "p_f": (fs @ ops.pressure_to_mortar).tocsr()}
    if grad_p is not None:
        mom["p"] = (ms @ ops.div @ grad_p).tocsr()
        force["p"] = (fs @ ops.wall_traction @ grad_p).tocsr()
    mom_nd = {} if ops.rigid is None else {"rigid": (ms @ ops.rigid.T).tocsr()}
    force_nd = {"lambda": (-(fs @ ops.contact_to_mortar)).tocsr()}
    return LinearBalance(physical=(mom, force), scaled=(mom_nd, force_nd),
                         bc=((ms @ div_b).tocsr(), (fs @ w_b).tocsr()), momentum_scale=ops.momentum_scale)
