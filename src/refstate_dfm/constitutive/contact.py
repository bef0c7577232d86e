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


def normal_complementarity(lam_n: AdArray, jump_n: AdArray, gap: AdArray | np.ndarray, c: float) -> AdArray:
    """C_n = lambda_n + max(0, -lambda_n - c (jump_n - g)) (DESIGN §3, eqs. (4g)–(4i)).

    Closed (the max picks its first argument, also on a tie): ``jump_n = g``; open: ``lambda_n = 0``.
    """
    return lam_n + af.maximum(-lam_n - (jump_n - gap) * c, 0.0)


def friction_bound(lam_n: AdArray, friction: np.ndarray) -> AdArray:
    """b = max(-mu lambda_n, 0) (Coulomb bound; a tie counts as the compressive branch)."""
    return af.maximum(lam_n * (-np.asarray(friction, dtype=float)), 0.0)


def tangential_complementarity(lam_t: AdArray, slip_increment: AdArray, lam_n: AdArray,
                               friction: np.ndarray, c: float, open_tol: float = 1e-10) -> AdArray:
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
    return closed + lam_t.scale(chi)


def tangential_return_map(lam_t: AdArray, slip_increment: AdArray, lam_n: AdArray,
                          friction: np.ndarray, c: float, small: float = 1e-14) -> AdArray:
    """Alternative (radial return / Alart–Curnier) form: lambda_t - min(1, b/|tau|) tau = 0.

    Where ``|tau| < small`` the equation is ``lambda_t - tau = 0`` (the stick branch).
    """
    b = friction_bound(lam_n, friction)
    tau = lam_t + slip_increment * c
    absval = af.abs(tau)
    ratio = b / af.maximum(absval, small)
    return lam_t - af.minimum(ratio, 1.0) * tau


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
