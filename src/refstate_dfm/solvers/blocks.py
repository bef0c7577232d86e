"""The block structure of a model's Jacobian, for block preconditioners (issue 17).

A model's unknowns and equations are laid out effect by effect (``equations/effects.py``,
``layout``): every effect owns a set of unknown blocks (columns) and equation blocks (rows) of
equal total size. :func:`block_layout` returns, per effect, the flat row and column indices of its
blocks, plus the positions of the vector unknowns (matrix cell centres for ``u``, the wall-face
centres for ``u_m``) from which rigid-body modes (near-null space of elasticity) are built.

Nothing here knows physics beyond the names of the fields' roles: ``"mechanics"`` (u, u_m,
rigid), ``"contact"`` (lambda), ``"flow"`` (p, p_f, v_m), ``"thermal"`` (T, T_f, w_m). The
solvers (``solvers/iterative.py``, ``solvers/petsc.py``) read only this dataclass.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True)
class Block:
    """One effect's part of the system: its equation rows and unknown columns (flat indices of
    the stacked system), and the names of its blocks."""

    name: str
    rows: np.ndarray
    cols: np.ndarray
    unknowns: tuple[str, ...]
    equations: tuple[str, ...]

    @property
    def size(self) -> int:
        return int(self.cols.size)


@dataclass(frozen=True)
class BlockLayout:
    """Per-effect blocks of a square system of size ``n`` (in the model's effect order), and the
    coordinates of the 2-component unknowns of the mechanics block (``vector_coords[k]`` is the
    position of unknown pair ``(vector_dofs[k, 0], vector_dofs[k, 1])``; empty without
    mechanics)."""

    n: int
    blocks: tuple[Block, ...]
    vector_dofs: np.ndarray = field(default_factory=lambda: np.zeros((0, 2), dtype=np.int64))
    vector_coords: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    #: per unknown block name: (start, stop) columns, and where it lives ("matrix", "fracture",
    #: "interface", "global"); per equation block name: (start, stop) rows
    unknown_ranges: dict[str, tuple[int, int]] = field(default_factory=dict)
    unknown_where: dict[str, str] = field(default_factory=dict)
    equation_ranges: dict[str, tuple[int, int]] = field(default_factory=dict)
    #: the interface-local groups of the contact mechanics, one row per fracture cell: equation
    #: rows (the cell's ``contact_normal``, ``contact_tangential`` rows, then the ``force_balance``
    #: rows of its interface cells) and unknown columns (its two ``lambda``, then the ``u_m`` of
    #: its interface cells), padded with -1 where a cell has fewer interface cells than the most;
    #: empty without interface displacements
    interface_group_rows: np.ndarray = field(default_factory=lambda: np.zeros((0, 0), dtype=np.int64))
    interface_group_cols: np.ndarray = field(default_factory=lambda: np.zeros((0, 0), dtype=np.int64))
    #: per fracture cell its two interface cells (side 1, whose outward normal is the fracture
    #: normal, then side 2; ``grids/mdgrid.py``) and its rotation ``R = [t; n]`` (global to
    #: local): the jump is ``R (u_m[side 2] - u_m[side 1])``. Empty without interface
    #: displacements, or where a fracture cell does not have exactly one interface cell per side.
    fracture_mortars: np.ndarray = field(default_factory=lambda: np.zeros((0, 2), dtype=np.int64))
    fracture_rotations: np.ndarray = field(default_factory=lambda: np.zeros((0, 2, 2)))

    def cols_of(self, *names: str) -> np.ndarray:
        """The columns of the unknown blocks ``names`` (those present), concatenated."""
        parts = [np.arange(*self.unknown_ranges[n]) for n in names if n in self.unknown_ranges]
        return np.concatenate(parts).astype(np.int64) if parts else np.zeros(0, dtype=np.int64)

    def rows_of(self, *names: str) -> np.ndarray:
        """The rows of the equation blocks ``names`` (those present), concatenated."""
        parts = [np.arange(*self.equation_ranges[n]) for n in names if n in self.equation_ranges]
        return np.concatenate(parts).astype(np.int64) if parts else np.zeros(0, dtype=np.int64)

    def names(self) -> tuple[str, ...]:
        return tuple(b.name for b in self.blocks)

    def get(self, name: str) -> Block | None:
        for b in self.blocks:
            if b.name == name:
                return b
        return None

    def rigid_body_modes(self, cols: np.ndarray) -> np.ndarray:
        """The three 2D rigid-body modes (two translations, one rotation about the centroid),
        restricted to the columns ``cols`` of the system (columns that are not vector unknowns
        get 0): an array (cols.size, 3), columns normalized to unit max norm."""
        b = np.zeros((cols.size, 3))
        if self.vector_dofs.size == 0:
            return b
        pos = np.full(self.n, -1, dtype=np.int64)
        pos[cols] = np.arange(cols.size)
        xy = self.vector_coords - self.vector_coords.mean(axis=0)
        for comp in (0, 1):
            idx = pos[self.vector_dofs[:, comp]]
            ok = idx >= 0
            b[idx[ok], comp] = 1.0
            # rotation (-y, x)
            b[idx[ok], 2] = -xy[ok, 1] if comp == 0 else xy[ok, 0]
        scale = np.abs(b).max(axis=0)
        return b / np.where(scale > 0, scale, 1.0)


def block_layout(model) -> BlockLayout:
    """The :class:`BlockLayout` of ``model`` (a ``refstate_dfm.model.Model``)."""
    unk, eqs = model.unknowns, model.equations
    blocks = []
    for part in model.parts:
        un = tuple(v.name for v in getattr(part, "unknowns", ()) if v.name in unk.names)
        en = tuple(v.name for v in getattr(part, "equations", ()) if v.name in eqs.names)
        if not un and not en:
            continue
        cols = np.concatenate([np.arange(unk.slice(n).start, unk.slice(n).stop) for n in un]) if un else \
            np.zeros(0, dtype=np.int64)
        rows = np.concatenate([np.arange(eqs.slice(n).start, eqs.slice(n).stop) for n in en]) if en else \
            np.zeros(0, dtype=np.int64)
        blocks.append(Block(part.name, rows.astype(np.int64), cols.astype(np.int64), un, en))
    dofs, coords = [], []
    mdg = model.mdg
    if "u" in unk.names:
        s = unk.slice("u")
        nc = (s.stop - s.start) // 2
        dofs.append(s.start + 2 * np.arange(nc)[:, None] + np.arange(2)[None, :])
        coords.append(mdg.matrix.cell_centers[:nc])
    if "u_m" in unk.names:
        s = unk.slice("u_m")
        intf = mdg.interface
        nm = (s.stop - s.start) // 2
        dofs.append(s.start + 2 * np.arange(nm)[:, None] + np.arange(2)[None, :])
        coords.append(mdg.matrix.face_centers[intf.matrix_face[:nm]])
    vd = np.concatenate(dofs).astype(np.int64) if dofs else np.zeros((0, 2), dtype=np.int64)
    vc = np.concatenate(coords) if coords else np.zeros((0, 2))
    u_rng = {n: (unk.slice(n).start, unk.slice(n).stop) for n in unk.names}
    e_rng = {n: (eqs.slice(n).start, eqs.slice(n).stop) for n in eqs.names}
    where = {v.name: v.where for part in model.parts for v in getattr(part, "unknowns", ()) if v.name in unk.names}
    g_rows, g_cols = _interface_groups(mdg, u_rng, e_rng)
    mortars, rot = _fracture_sides(mdg) if "u_m" in u_rng else (np.zeros((0, 2), dtype=np.int64), np.zeros((0, 2, 2)))
    return BlockLayout(unk.total, tuple(blocks), vd, vc, u_rng, where, e_rng, g_rows, g_cols, mortars, rot)


def _fracture_sides(mdg) -> tuple[np.ndarray, np.ndarray]:
    """(:attr:`BlockLayout.fracture_mortars`, :attr:`BlockLayout.fracture_rotations`)."""
    intf, nf = mdg.interface, mdg.interface.num_fracture_cells
    empty = (np.zeros((0, 2), dtype=np.int64), np.zeros((0, 2, 2)))
    if nf == 0 or intf.num_cells == 0:
        return empty
    fc, side = np.asarray(intf.fracture_cell, dtype=np.int64), np.asarray(intf.side)
    out = np.full((nf, 2), -1, dtype=np.int64)
    for k, s in enumerate((-1, 1)):
        on = side == s
        if np.bincount(fc[on], minlength=nf).max(initial=0) > 1:
            return empty
        out[fc[on], k] = np.flatnonzero(on)
    if np.any(out < 0):
        return empty
    return out, np.asarray(mdg.fracture.rotations(), dtype=float)


def _interface_groups(mdg, u_rng: dict, e_rng: dict) -> tuple[np.ndarray, np.ndarray]:
    """Rows and columns of the interface-local groups (:attr:`BlockLayout.interface_group_rows`)."""
    empty = np.zeros((0, 0), dtype=np.int64)
    if "u_m" not in u_rng or "force_balance" not in e_rng:
        return empty, empty
    intf = mdg.interface
    nf, nm = intf.num_fracture_cells, intf.num_cells
    if nf == 0 or nm == 0:
        return empty, empty
    fc = np.asarray(intf.fracture_cell[:nm], dtype=np.int64)
    order = np.argsort(fc, kind="stable")
    counts = np.bincount(fc, minlength=nf)
    width = int(counts.max())
    slot = np.arange(nm) - np.repeat(np.cumsum(counts) - counts, counts)  # position within the cell
    mort = np.full((nf, width), -1, dtype=np.int64)
    mort[fc[order], slot] = order
    comp = np.arange(2)
    um = np.where(mort[:, :, None] >= 0, u_rng["u_m"][0] + 2 * mort[:, :, None] + comp, -1).reshape(nf, 2 * width)
    fb = np.where(mort[:, :, None] >= 0, e_rng["force_balance"][0] + 2 * mort[:, :, None] + comp, -1).reshape(
        nf, 2 * width)
    if "lambda" in u_rng and "contact_normal" in e_rng and "contact_tangential" in e_rng:
        k = np.arange(nf)
        lam = u_rng["lambda"][0] + 2 * k[:, None] + comp
        crow = np.column_stack([e_rng["contact_normal"][0] + k, e_rng["contact_tangential"][0] + k])
        return np.hstack([crow, fb]), np.hstack([lam, um])
    return fb, um
