"""Fracture constitutive laws around the reference state (paper eqs. (2a)–(2d), DESIGN §1).

Each law is one short function of the current state and its reference values, written like the
paper. Arguments may be AdArrays (values with Jacobians) or numpy arrays/floats; the result is
of the same kind. Jumps are per fracture cell in the local frame (2D: one tangential and one
normal component), ``[u]`` the current jump and ``[u0]`` its reference value, so that
``[u - u0] = jump - jump0``; a positive normal jump opens the fracture.
"""
from __future__ import annotations

import numpy as np

from ..ad import AdArray
from ..ad import functions as af


def aperture_mech(jump_n, jump_n0, a_mech0):
    """Mechanical aperture a_mech = a_mech,0 + [u − u0]_n (eq. (2a)).

    Not clipped: it is non-negative by the contact conditions (a_mech − g ≥ 0, eq. (4g)), so a
    converged contact state never produces a negative value.
    """
    return (jump_n - jump_n0) + a_mech0


def gap(jump_t, jump_t0, g0, dilation_angle, dim: int = 1):
    """Fracture gap g = g0 + tan(θ_dil) |[u − u0]_t| (eq. (2b)).

    ``dim`` is the number of tangential components per cell (1 in 2D; the norm is taken over
    interleaved components otherwise). At a zero tangential jump the derivative of |·| is taken
    as 0 (the kink convention of :mod:`refstate_dfm.ad.functions`).
    """
    d = jump_t - jump_t0
    if isinstance(d, AdArray):
        mag = af.abs(d) if dim == 1 else af.norm(d, dim)
    else:
        d = np.asarray(d, dtype=float)
        mag = np.abs(d) if dim == 1 else np.linalg.norm(d.reshape(-1, dim), axis=1)
    return mag * float(np.tan(dilation_angle)) + g0


def aperture_hydr(a_mech, a_res):
    """Hydraulic aperture a_hydr = a_res + a_mech (eq. (2c))."""
    return a_mech + a_res


def permeability_cubic(a_hydr):
    """Cubic-law fracture permeability κ_f = a_hydr² / 12 (eq. (2d)).

    The tangential transmissivity per unit depth used by the fracture flux is
    a_hydr · κ_f = a_hydr³ / 12 (METHODS §1.2 E6).
    """
    return (a_hydr * a_hydr) * (1.0 / 12.0)
