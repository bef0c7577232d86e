"""Contact complementarity functions (paper eqs. (4g)–(4l); DESIGN §3; METHODS §1.2 E3–E4).

All tractions are nondimensional (physical traction / characteristic traction) and the
numerical constant ``c`` is the inverse of a characteristic displacement, so ``c * jump`` is
nondimensional too. Vectors are per fracture cell in the local (tangential, normal) frame,
interleaved ``[t_0, n_0, t_1, n_1, ...]`` in 2D. Tension is positive, so contact means
``lambda_n < 0``; ``jump`` is the displacement jump relative to the reference, ``[u - u0]``.
"""
from __future__ import annotations

import numpy as np

from ..ad import AdArray
from ..ad import functions as af

OPEN, STICK, SLIP = 0, 1, 2
FREE = -1  # no forced branch (see ``forced`` below)


def _force(free: AdArray, forced: np.ndarray | None, branches: dict[int, AdArray]) -> AdArray:
    """``free`` where ``forced == FREE``, else the expression of the forced branch.

    ``forced`` (one entry per fracture cell: FREE, OPEN, STICK or SLIP) is set by the
    state-cycling guard of the Newton solver (``solvers/newton.py``): a frozen cell keeps the
    residual branch of its frozen state whatever its iterate.
    """
    forced = None if forced is None else np.asarray(forced)
    if forced is None or not np.any(forced != FREE):
        return free
    out = free.scale((forced == FREE).astype(float))
    for k, expr in branches.items():
        m = forced == k
        if np.any(m):
            out = out + expr.scale(m.astype(float))
    return out


def normal_complementarity(lam_n: AdArray, jump_n: AdArray, gap: AdArray | np.ndarray, c: float,
                           forced: np.ndarray | None = None) -> AdArray:
    """C_n = lambda_n + max(0, -lambda_n - c (jump_n - g)) (DESIGN §3, eqs. (4g)–(4i)).

    Closed (the max picks its first argument, also on a tie): ``jump_n = g``; open: ``lambda_n = 0``.
    ``forced``: per-cell branch (FREE = -1; OPEN gives ``lambda_n``, STICK/SLIP ``-c (jump_n - g)``).
    """
    closed_arg = -lam_n - (jump_n - gap) * c
    free = lam_n + af.maximum(closed_arg, 0.0)
    closed = lam_n + closed_arg
    return _force(free, forced, {OPEN: lam_n + 0.0, STICK: closed, SLIP: closed})


def friction_bound(lam_n: AdArray, friction: np.ndarray) -> AdArray:
    """b = max(-mu lambda_n, 0) (Coulomb bound; a tie counts as the compressive branch)."""
    return af.maximum(lam_n * (-np.asarray(friction, dtype=float)), 0.0)


def tangential_complementarity(lam_t: AdArray, slip_increment: AdArray, lam_n: AdArray,
                               friction: np.ndarray, c: float, open_tol: float = 1e-10,
                               forced: np.ndarray | None = None) -> AdArray:
    """C_t = (1 - chi)(b tau - max(b, |tau|) lambda_t) + chi lambda_t (eqs. (4j)–(4l)).

    ``tau = lambda_t + c * slip_increment`` is the trial traction, with the slip increment the
    tangential jump's change over the (pseudo) time step; ``chi = 1`` where ``b < open_tol``
    (open: ``lambda_t = 0``). Stick (``|tau| <= b``, a tie counts as stick) gives
    ``b c slip_increment = 0``; slip gives ``lambda_t = b tau / |tau|``. 2D: one tangential component.
    """
    b = friction_bound(lam_n, friction)
    tau = lam_t + slip_increment * c
    chi = af.indicator(b.val < open_tol)
    closed = (b * tau - af.maximum(b, af.abs(tau)) * lam_t).scale(1.0 - chi)
    free = closed + lam_t.scale(chi)
    if forced is None or not np.any(np.asarray(forced) != FREE):
        return free
    bc = lam_n * (-np.asarray(friction, dtype=float))  # the compressive branch of b
    return _force(free, forced, {OPEN: lam_t + 0.0, STICK: bc * tau - bc * lam_t,
                                 SLIP: bc * tau - af.abs(tau) * lam_t})


def tangential_return_map(lam_t: AdArray, slip_increment: AdArray, lam_n: AdArray,
                          friction: np.ndarray, c: float, small: float = 1e-14,
                          forced: np.ndarray | None = None) -> AdArray:
    """Alternative (radial return / Alart–Curnier) form: lambda_t - min(1, b/|tau|) tau = 0.

    Where ``|tau| < small`` the equation is ``lambda_t - tau = 0`` (the stick branch).
    ``forced``: per-cell branch (FREE = -1; OPEN ``lambda_t``, STICK ``lambda_t - tau``, SLIP
    ``lambda_t - b tau / |tau|`` with the compressive ``b = -mu lambda_n``).
    """
    b = friction_bound(lam_n, friction)
    tau = lam_t + slip_increment * c
    absval = af.abs(tau)
    ratio = b / af.maximum(absval, small)
    free = lam_t - af.minimum(ratio, 1.0) * tau
    if forced is None or not np.any(np.asarray(forced) != FREE):
        return free
    bc = lam_n * (-np.asarray(friction, dtype=float))
    return _force(free, forced, {OPEN: lam_t + 0.0, STICK: lam_t - tau,
                                 SLIP: lam_t - bc / af.maximum(absval, small) * tau})


def contact_state(lam_n: np.ndarray, lam_t: np.ndarray, slip_increment: np.ndarray,
                  friction: np.ndarray, tol: float = 1e-10) -> np.ndarray:
    """0 open, 1 stick, 2 slip per fracture cell (for logging; METHODS §1.2 state reporting).

    All arguments are nondimensional: tractions in t_char, ``slip_increment`` times the
    numerical constant c. Open if ``lambda_n >= -tol``; else stick if ``b - |lambda_t| > tol``
    or the scaled slip increment is below ``tol``; otherwise slip.
    """
    b = np.maximum(-np.asarray(friction) * lam_n, 0.0)
    state = np.full(lam_n.shape, SLIP, dtype=np.int8)
    state[(b - np.abs(lam_t) > tol) | (np.abs(slip_increment) < tol)] = STICK
    state[lam_n >= -tol] = OPEN
    return state
