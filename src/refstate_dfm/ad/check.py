"""Finite-difference check of AD Jacobians, used by the tests on every residual."""
from __future__ import annotations

from collections.abc import Callable, Mapping

import numpy as np

from .array import AdArray, variable


def fd_jacobian(fun: Callable[[dict[str, AdArray]], AdArray], values: Mapping[str, np.ndarray],
                eps: float = 1e-7) -> tuple[np.ndarray, np.ndarray]:
    """(AD Jacobian, central-difference Jacobian) of ``fun`` at ``values``, dense.

    Columns follow the order of ``values``; the step is ``eps * max(1, |x_i|)``.
    """
    names = list(values)
    x = {k: np.asarray(v, dtype=float) for k, v in values.items()}
    ad = fun({k: variable(k, x[k]) for k in names})
    jac = ad.jacobian([(k, x[k].size) for k in names]).toarray()
    cols = []
    for k in names:
        for i in range(x[k].size):
            h = eps * max(1.0, abs(x[k][i]))
            plus = {n: (v.copy() if n == k else v) for n, v in x.items()}
            minus = {n: (v.copy() if n == k else v) for n, v in x.items()}
            plus[k][i] += h
            minus[k][i] -= h
            fp = fun({n: AdArray(v) for n, v in plus.items()}).val
            fm = fun({n: AdArray(v) for n, v in minus.items()}).val
            cols.append((fp - fm) / (2 * h))
    return jac, np.column_stack(cols) if cols else np.zeros((ad.val.size, 0))


def assert_jacobian(fun: Callable[[dict[str, AdArray]], AdArray], values: Mapping[str, np.ndarray],
                    rtol: float = 1e-6, atol: float = 1e-8, eps: float = 1e-7) -> float:
    """Raise AssertionError if the AD and FD Jacobians differ; return the max abs difference.

    The FD error of central differences is O(eps^2 f''') plus round-off O(u/eps), so with the
    default eps = 1e-7 agreement to ~1e-6 relative is what a correct Jacobian gives away from kinks.
    """
    jac, fd = fd_jacobian(fun, values, eps)
    return _compare(jac, fd, rtol, atol)


def _compare(jac: np.ndarray, fd: np.ndarray, rtol: float, atol: float) -> float:
    """Raise naming the worst entry where |AD - FD| > atol + rtol max(|AD|, |FD|)."""
    diff = np.abs(jac - fd)
    bound = atol + rtol * np.maximum(np.abs(jac), np.abs(fd))
    if np.any(diff > bound):
        r, c = np.unravel_index(np.argmax(diff - bound), diff.shape)
        raise AssertionError(f"Jacobian mismatch at row {r}, column {c}: AD {jac[r, c]!r} vs FD {fd[r, c]!r}")
    return float(diff.max()) if diff.size else 0.0


def assert_system_jacobian(fun: Callable[[np.ndarray], tuple[np.ndarray, object]], x: np.ndarray,
                           rtol: float = 1e-6, atol: float = 1e-8, eps: float = 1e-7) -> float:
    """Like :func:`assert_jacobian` for an assembled system ``fun(x) -> (residual, sparse J)``."""
    x = np.asarray(x, dtype=float)
    r0, jac = fun(x)
    jac = jac.toarray() if hasattr(jac, "toarray") else np.asarray(jac)
    fd = np.empty_like(jac)
    for i in range(x.size):
        h = eps * max(1.0, abs(x[i]))
        xp, xm = x.copy(), x.copy()
        xp[i] += h
        xm[i] -= h
        fd[:, i] = (fun(xp)[0] - fun(xm)[0]) / (2 * h)
    return _compare(jac, fd, rtol, atol)
