"""Non-smooth and elementwise functions of AdArrays, with documented branches at kinks.

Semi-smooth Newton needs one element of the generalized derivative at a kink; the choices are:

* ``maximum(a, b)`` / ``minimum(a, b)``: on a tie the **first** argument's derivative is taken.
  So in the normal complementarity ``t_n + max(0, -t_n - c(jump_n - g))`` written as
  ``maximum(-t_n - c(...), 0)``, a tie counts as *closed*; in ``max(b, |tau|)`` a tie counts as
  *stick*.
* ``abs(x)``: derivative ``sign(x)``, **0 at x = 0**.
* ``norm(x, dim)`` of ``dim``-vectors stored interleaved: derivative ``x/|x|``, **0 at |x| = 0**.
* ``heaviside(x)`` (1 where ``x > 0``) and ``indicator`` functions: derivative 0.
"""
from __future__ import annotations

import numpy as np
import scipy.sparse as sps

from .array import AdArray, AdLike


def _val(x: AdLike) -> np.ndarray:
    return x.val if isinstance(x, AdArray) else np.asarray(x, dtype=float)


def _select(mask: np.ndarray, a: AdLike, b: AdLike) -> AdArray | np.ndarray:
    """``a`` where ``mask`` else ``b``, values and Jacobian rows alike."""
    m = mask.astype(float)
    va, vb = _val(a), _val(b)
    if not isinstance(a, AdArray) and not isinstance(b, AdArray):
        return np.where(mask, va, vb)
    parts = [x.scale(w) if isinstance(x, AdArray) else None for x, w in ((a, m), (b, 1.0 - m))]
    out = AdArray(np.zeros(mask.size))
    for p in parts:
        if p is not None:
            out = out + p
    out.val = np.where(mask, np.broadcast_to(va, mask.shape), np.broadcast_to(vb, mask.shape)).astype(float)
    return out


def maximum(a: AdLike, b: AdLike) -> AdArray | np.ndarray:
    """Elementwise max; ties take the first argument's derivative."""
    va, vb = np.broadcast_arrays(_val(a), _val(b))
    return _select(va >= vb, a, b)


def minimum(a: AdLike, b: AdLike) -> AdArray | np.ndarray:
    """Elementwise min; ties take the first argument's derivative."""
    va, vb = np.broadcast_arrays(_val(a), _val(b))
    return _select(va <= vb, a, b)


def abs(x: AdArray) -> AdArray:  # noqa: A001 - the paper's |.|
    """|x| with derivative sign(x) (0 at 0)."""
    return x.apply(np.abs(x.val), np.sign(x.val))


def exp(x: AdArray) -> AdArray:
    e = np.exp(x.val)
    return x.apply(e, e)


def log(x: AdArray) -> AdArray:
    return x.apply(np.log(x.val), 1.0 / x.val)


def sqrt(x: AdArray) -> AdArray:
    s = np.sqrt(x.val)
    return x.apply(s, 0.5 / np.where(s > 0, s, np.inf))


def norm(x: AdArray, dim: int) -> AdArray:
    """Euclidean norm of each ``dim``-vector in the interleaved ``x`` (derivative 0 at 0)."""
    v = x.val.reshape(-1, dim)
    n = np.sqrt((v**2).sum(axis=1))
    w = np.divide(v, n[:, None], out=np.zeros_like(v), where=n[:, None] > 0)
    k = n.size
    op = sps.csr_matrix((w.ravel(), (np.repeat(np.arange(k), dim), np.arange(k * dim))), shape=(k, k * dim))
    out = op @ x
    out.val = n
    return out


def heaviside(x: AdLike) -> np.ndarray:
    """1 where ``x > 0`` else 0, as a constant (zero derivative)."""
    return (_val(x) > 0).astype(float)


def indicator(mask: np.ndarray) -> np.ndarray:
    """A 0/1 constant from a boolean mask (zero derivative)."""
    return np.asarray(mask, dtype=float)
