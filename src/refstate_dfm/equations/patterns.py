"""Jacobian rows on their structural pattern (issue 19).

A branch of a law (a contact state, a ``max`` of an aperture) can make Jacobian entries exactly
zero, and sparse products drop zeros: the pattern of the Newton matrix would then change with
the state, and the linear solver analyse it afresh. The rows here keep, for the unknown blocks
named, the union of their own entries and a fixed structural pattern (explicit zeros where the
current branch has none), so every Newton matrix has one pattern.
"""
from __future__ import annotations

import numpy as np
import scipy.sparse as sps

from ..ad import AdArray

#: per unknown block: sorted keys ``row * ncols + col`` and the block's shape
Pattern = tuple[np.ndarray, tuple[int, int]]


def jump_pattern(model, rows_to_cells: sps.spmatrix | np.ndarray) -> Pattern:
    """The ``u_m`` pattern of rows that depend on the jumps of fracture cells: row r on both
    components of the interface displacements of the cells it is connected to in
    ``rows_to_cells`` (a (rows x fracture cells) sparse pattern, or one fracture cell per row)."""
    jump = model.operators["mechanics"].jump.tocoo()
    nfc, nm2 = jump.shape[0] // 2, jump.shape[1]
    if hasattr(rows_to_cells, "tocsr"):  # (a Jacobian block: CSR or the AD's diagonal)
        rows_to_cells = rows_to_cells.tocsr()
    if not sps.issparse(rows_to_cells):
        cells = np.asarray(rows_to_cells, dtype=int)
        rows_to_cells = sps.csr_matrix((np.ones(cells.size), (np.arange(cells.size), cells)), shape=(cells.size, nfc))
    rc = sps.csr_matrix(rows_to_cells, dtype=float, copy=True)
    rc.data[:] = 1.0
    col = (2 * (jump.col // 2))[:, None] + np.arange(2)[None, :]
    cell_cols = sps.csr_matrix((np.ones(col.size), (np.repeat(jump.row // 2, 2), col.ravel())), shape=(nfc, nm2))
    dep = (rc @ cell_cols).tocoo()
    keys = np.unique(dep.row.astype(np.int64) * nm2 + dep.col)
    return keys, (rc.shape[0], nm2)


def on_pattern(block, pattern: Pattern) -> sps.csr_matrix:
    """``block`` (a Jacobian block: Diag or CSR) as CSR on the union of its pattern and ``pattern``."""
    keys, shape = pattern
    b = sps.csr_matrix(block.tocsr() if hasattr(block, "tocsr") else block)
    if b.shape != shape:
        return b
    b.sum_duplicates()
    ncol = np.int64(shape[1])
    own = np.repeat(np.arange(shape[0], dtype=np.int64), np.diff(b.indptr)) * ncol + b.indices
    union = keys if own.size == 0 else np.union1d(keys, own)
    data = np.zeros(union.size)
    data[np.searchsorted(union, own)] = b.data
    rows = union // ncol
    indptr = np.concatenate([[0], np.cumsum(np.bincount(rows, minlength=shape[0]))])
    return sps.csr_matrix((data, (union % ncol).astype(np.int32), indptr), shape=shape)


def structural(eq: AdArray, patterns: dict[str, Pattern]) -> AdArray:
    """``eq`` with its Jacobian blocks named in ``patterns`` on their structural pattern."""
    jac = dict(eq.jac)
    for name, pat in patterns.items():
        if name in jac:
            jac[name] = on_pattern(jac[name], pat)
    return AdArray(eq.val, jac)
