"""Eager forward-mode automatic differentiation with per-variable Jacobian blocks.

An :class:`AdArray` is a value vector plus a mapping ``variable name -> Jacobian block``. A block
is either a :class:`Diag` (a diagonal matrix stored as a vector, what elementwise operations on a
variable produce) or a scipy CSR matrix (what products with precomputed sparse operators
produce). Linear operators are applied once per evaluation; nothing is parsed or recompiled, and
residual functions are plain Python functions of AdArrays (DESIGN §2, METHODS §4.2).
"""
from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sps


@dataclass(frozen=True)
class Diag:
    """A diagonal Jacobian block ``diag(d)``."""

    d: np.ndarray

    def tocsr(self) -> sps.csr_matrix:
        return sps.diags(self.d, format="csr")

    @property
    def shape(self) -> tuple[int, int]:
        return (self.d.size, self.d.size)


Block = Diag | sps.csr_matrix


def _as_csr(b: Block) -> sps.csr_matrix:
    return b.tocsr() if isinstance(b, Diag) else b


def _add(a: Block, b: Block) -> Block:
    if isinstance(a, Diag) and isinstance(b, Diag):
        return Diag(a.d + b.d)
    return (_as_csr(a) + _as_csr(b)).tocsr()


def _scale_rows(b: Block, s: np.ndarray) -> Block:
    """``diag(s) @ b`` (CSR: scales the data array directly, no format conversion)."""
    if isinstance(b, Diag):
        return Diag(s * b.d)
    b = sps.csr_matrix(b)
    return sps.csr_matrix((b.data * np.repeat(s, np.diff(b.indptr)), b.indices, b.indptr), shape=b.shape)


def _matmul(op: sps.csr_matrix, b: Block) -> sps.csr_matrix:
    """``op @ b`` for a sparse operator (column scaling in place when ``b`` is diagonal)."""
    if isinstance(b, Diag):
        return sps.csr_matrix((op.data * b.d[op.indices], op.indices, op.indptr), shape=op.shape)
    return (op @ b).tocsr()


class AdArray:
    """Value ``val`` (n,) and Jacobian blocks ``jac[name]`` (n x size(name))."""

    __slots__ = ("val", "jac")
    __array_ufunc__ = None  # numpy arrays defer binary operators to AdArray
    # No __len__: scipy.sparse then sees a non-array and defers ``op @ x`` to __rmatmul__.

    def __init__(self, val: np.ndarray, jac: Mapping[str, Block] | None = None) -> None:
        self.val = np.asarray(val, dtype=float)
        self.jac = dict(jac or {})

    # ---------------------------------------------------------------- basics
    @property
    def size(self) -> int:
        return self.val.size

    def __repr__(self) -> str:
        return f"AdArray(n={self.val.size}, vars={sorted(self.jac)})"

    def block(self, name: str, size: int) -> sps.csr_matrix:
        """The Jacobian block of ``name`` as CSR (zeros if the value does not depend on it)."""
        b = self.jac.get(name)
        return sps.csr_matrix((self.val.size, size)) if b is None else _as_csr(b)

    def jacobian(self, variables: Iterable[tuple[str, int]]) -> sps.csr_matrix:
        """Full Jacobian over ``(name, size)`` pairs in that column order."""
        return sps.hstack([self.block(n, s) for n, s in variables], format="csr")

    # ---------------------------------------------------------------- arithmetic
    def _binary(self, other: AdLike, sign: float) -> AdArray:
        if isinstance(other, AdArray):
            jac = dict(self.jac)
            for k, b in other.jac.items():
                b = b if sign > 0 else _scale_rows(b, -np.ones(b.shape[0]))
                jac[k] = _add(jac[k], b) if k in jac else b
            return AdArray(self.val + sign * other.val, jac)
        return AdArray(self.val + sign * np.asarray(other, dtype=float), self.jac)

    def __add__(self, other: AdLike) -> AdArray:
        return self._binary(other, 1.0)

    __radd__ = __add__

    def __sub__(self, other: AdLike) -> AdArray:
        return self._binary(other, -1.0)

    def __rsub__(self, other: AdLike) -> AdArray:
        return (-self) + other

    def __neg__(self) -> AdArray:
        return self.scale(-np.ones(self.val.size))

    def scale(self, s: np.ndarray | float) -> AdArray:
        """Multiply by constants (elementwise)."""
        s = np.broadcast_to(np.asarray(s, dtype=float), self.val.shape)
        return AdArray(s * self.val, {k: _scale_rows(b, s) for k, b in self.jac.items()})

    def __mul__(self, other: AdLike) -> AdArray:
        if isinstance(other, AdArray):
            a = self.scale(other.val)
            b = other.scale(self.val)
            out = a + b
            out.val = self.val * other.val
            return out
        return self.scale(other)

    __rmul__ = __mul__

    def __truediv__(self, other: AdLike) -> AdArray:
        if isinstance(other, AdArray):
            return self * other.reciprocal()
        return self.scale(1.0 / np.asarray(other, dtype=float))

    def __rtruediv__(self, other: AdLike) -> AdArray:
        return self.reciprocal() * other

    def reciprocal(self) -> AdArray:
        return self.apply(1.0 / self.val, -1.0 / self.val**2)

    def __pow__(self, p: float) -> AdArray:
        return self.apply(self.val**p, p * self.val ** (p - 1))

    def __rmatmul__(self, op: sps.spmatrix) -> AdArray:
        op = sps.csr_matrix(op)
        return AdArray(op @ self.val, {k: _matmul(op, b) for k, b in self.jac.items()})

    def apply(self, value: np.ndarray, derivative: np.ndarray) -> AdArray:
        """Elementwise function with given value and derivative at ``self.val`` (chain rule)."""
        return AdArray(value, {k: _scale_rows(b, derivative) for k, b in self.jac.items()})

    # ---------------------------------------------------------------- indexing
    def __getitem__(self, idx) -> AdArray:
        rows = np.arange(self.val.size)[idx]
        sel = sps.csr_matrix((np.ones(rows.size), (np.arange(rows.size), rows)),
                             shape=(rows.size, self.val.size))
        return sel @ self


AdLike = AdArray | np.ndarray | float


def variable(name: str, value: np.ndarray) -> AdArray:
    """An independent variable: its own Jacobian block is the identity."""
    value = np.asarray(value, dtype=float)
    return AdArray(value.copy(), {name: Diag(np.ones(value.size))})


def concatenate(parts: list[AdArray]) -> AdArray:
    """Stack AdArrays (rows), keeping per-variable blocks."""
    sizes = [p.val.size for p in parts]
    names = sorted({k for p in parts for k in p.jac})
    jac: dict[str, Block] = {}
    for k in names:
        ncols = next(p.jac[k].shape[1] for p in parts if k in p.jac)
        jac[k] = sps.vstack([p.block(k, ncols) for p in parts], format="csr")
    out = AdArray(np.concatenate([p.val for p in parts]), jac)
    assert out.val.size == sum(sizes)
    return out
