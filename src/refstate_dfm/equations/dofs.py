"""Degrees of freedom: the ordered unknowns of a model and the stacking of its equations.

Unknowns are named like the paper (``u``, ``u_m``, ``p``, ``p_f``, ``lambda``, ``v_m``), each a
flat vector (vector unknowns interleaved per cell: ``u[2*c + i]``). Equations are named blocks of
AdArrays. Nothing here knows physics: the assembler stacks whatever the effects provide.
"""
from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sps

from ..ad import AdArray, variable


@dataclass(frozen=True)
class DofMap:
    """Ordered named blocks of a flat vector (unknowns or equations)."""

    names: tuple[str, ...]
    sizes: tuple[int, ...]
    components: tuple[int, ...] = ()  # per block: values per cell (1 or 2); default 1

    def __post_init__(self) -> None:
        if len(set(self.names)) != len(self.names):
            raise ValueError(f"duplicate names in {self.names}")
        if not self.components:
            object.__setattr__(self, "components", (1,) * len(self.names))

    @classmethod
    def from_dict(cls, sizes: Mapping[str, int], components: Mapping[str, int] | None = None) -> DofMap:
        comp = components or {}
        return cls(tuple(sizes), tuple(int(v) for v in sizes.values()), tuple(comp.get(k, 1) for k in sizes))

    @property
    def offsets(self) -> np.ndarray:
        return np.concatenate([[0], np.cumsum(self.sizes)]).astype(np.int64)

    @property
    def total(self) -> int:
        return int(sum(self.sizes))

    def size(self, name: str) -> int:
        return self.sizes[self.names.index(name)]

    def slice(self, name: str) -> slice:
        i = self.names.index(name)
        o = self.offsets
        return slice(int(o[i]), int(o[i + 1]))

    def split(self, x: np.ndarray) -> dict[str, np.ndarray]:
        if x.size != self.total:
            raise ValueError(f"vector of size {x.size} does not match {self.total} dofs")
        return {n: x[self.slice(n)] for n in self.names}

    def join(self, parts: Mapping[str, np.ndarray]) -> np.ndarray:
        missing = [n for n in self.names if n not in parts]
        if missing:
            raise KeyError(f"missing blocks {missing}")
        return np.concatenate([np.asarray(parts[n], dtype=float).ravel() for n in self.names]) \
            if self.names else np.zeros(0)

    def zeros(self) -> dict[str, np.ndarray]:
        return {n: np.zeros(s) for n, s in zip(self.names, self.sizes)}

    def ad_variables(self, x: np.ndarray) -> dict[str, AdArray]:
        return {n: variable(n, v) for n, v in self.split(x).items()}

    def describe(self, indices: np.ndarray) -> str:
        """Human-readable names of flat indices, e.g. ``u[cell 8, component 1]``."""
        idx = np.asarray(indices, dtype=np.int64).ravel()
        o = self.offsets
        out = []
        for k in idx[:10]:
            b = int(np.searchsorted(o, k, side="right") - 1)
            local = int(k - o[b])
            c = self.components[b]
            where = f"cell {local // c}, component {local % c}" if c > 1 else f"cell {local}"
            out.append(f"{self.names[b]}[{where}]")
        more = f" and {idx.size - 10} more" if idx.size > 10 else ""
        return ", ".join(out) + more

    def as_dict(self) -> dict[str, int]:
        d = dict(zip(self.names, (int(s) for s in self.sizes)))
        d["total"] = self.total
        return d


def stack(equations: Mapping[str, AdArray], eqs: DofMap, unknowns: DofMap) -> tuple[np.ndarray, sps.csr_matrix]:
    """Residual vector and Jacobian (rows in ``eqs`` order, columns in ``unknowns`` order)."""
    cols = list(zip(unknowns.names, unknowns.sizes))
    blocks, vals = [], []
    for name, size in zip(eqs.names, eqs.sizes):
        e = equations[name]
        if e.val.size != size:
            raise ValueError(f"equation {name!r} has {e.val.size} rows, expected {size}")
        vals.append(e.val)
        blocks.append(e.jacobian(cols))
    r = np.concatenate(vals) if vals else np.zeros(0)
    jac = sps.vstack(blocks, format="csr") if blocks else sps.csr_matrix((0, unknowns.total))
    return r, jac
