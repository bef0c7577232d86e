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


def aperture_mech(jump_n, jump_n0=0.0, a_mech0=0.0):
    """Mechanical aperture a_mech = a_mech,0 + [u − u0]_n (eq. (2a)).

    Called by the model with the increment ``[u − u0]_n`` as ``jump_n`` (``jump_n0 = 0``).
    Not clipped: it is non-negative by the contact conditions (a_mech − g ≥ 0, eq. (4g)), so a
    converged contact state never produces a negative value.
    """
    return (jump_n - jump_n0) + a_mech0


def gap(jump_t, jump_t0=0.0, g0=0.0, dilation_angle=0.0, dim: int = 1):
    """Fracture gap g = g0 + tan(θ_dil) |[u − u0]_t| (eq. (2b)), the "hard" normal law.

    Called by the model with the increment ``[u − u0]_t`` as ``jump_t`` (``jump_t0 = 0``).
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


def gap_reference(lambda0_n, a_mech0):
    """The gap reference g0 of (2b) for a measured aperture: a_mech,0 on cells closed in the
    reference (lambda0_n < 0), 0 on open ones, so that a closed cell is at rest at X0 with
    a_mech = a_mech,0 (a_mech - g = [u - u0]_n); docs/initialization.md "Measured apertures"."""
    return np.where(np.asarray(lambda0_n) < 0.0, a_mech0, 0.0)


def aperture_hydr(a_mech, a_res):
    """Hydraulic aperture a_hydr = a_res + max(a_mech, 0) (eq. (2c)).

    A converged state has a_mech ≥ g ≥ 0 (eq. (4g)), where the clip is inactive; it keeps a
    Newton iterate that interpenetrates from producing a hydraulic aperture below a_res.
    """
    return af.maximum(a_mech, 0.0) + a_res


def permeability_cubic(a_hydr):
    """Cubic-law fracture permeability κ_f = a_hydr² / 12 (eq. (2d)).

    The tangential transmissivity per unit depth used by the fracture flux is
    a_hydr · κ_f = a_hydr³ / 12 (METHODS §1.2 E6).
    """
    return (a_hydr * a_hydr) * (1.0 / 12.0)


def permeability_constant(a_hydr, permeability):
    """Constant fracture permeability κ_f = ``fracture.permeability`` (m²), independent of a_hydr."""
    k = np.asarray(permeability, dtype=float)
    if isinstance(a_hydr, AdArray):
        return a_hydr * 0.0 + k
    return np.zeros_like(np.asarray(a_hydr, dtype=float)) + k


def barton_bandis_closure(sigma_n, normal_stiffness, max_closure):
    """Barton–Bandis closure c(σ) = a_max σ / (k_n0 a_max + σ) for σ = max(σ_n, 0) (m).

    σ_n is the effective normal compression (Pa, positive in compression), k_n0 the initial normal
    stiffness (Pa/m), a_max the maximum closure (m): c(0) = 0, c'(0) = 1/k_n0, c → a_max as σ → ∞.
    """
    s = af.maximum(sigma_n, 0.0)
    return s * float(max_closure) / (s + float(normal_stiffness) * float(max_closure))


def gap_barton_bandis(jump_t, g0=0.0, dilation_angle=0.0, traction_n=0.0, traction_n0=0.0,
                      normal_stiffness=1e11, max_closure=5e-4, dim: int = 1):
    """Gap with Barton–Bandis normal closure (the extension of eq. (2b) to normal compliance):

        g = g0 + tan(θ_dil) |[u − u0]_t| − [c(σ_n) − c(σ_n,0)],

    with c the hyperbolic closure (:func:`barton_bandis_closure`), σ_n = −λ_n t_char the normal
    compression (``traction_n``) and σ_n,0 its reference value (``traction_n0``): at X0 the
    closure terms cancel, so the reference state itself is unchanged by the law.
    """
    closure = barton_bandis_closure(traction_n, normal_stiffness, max_closure)
    closure0 = barton_bandis_closure(np.asarray(traction_n0, dtype=float), normal_stiffness, max_closure)
    return gap(jump_t, 0.0, g0, dilation_angle, dim) - (closure - closure0)


def _register() -> None:
    from .laws import register_law

    register_law("fracture.aperture_mech", "linear", aperture_mech, equation="(2a)",
                 description="a_mech = a_mech,0 + [u - u0]_n")
    register_law("fracture.gap", "hard", gap, equation="(2b)",
                 description="g = g0 + tan(theta) |[u - u0]_t| (rigid asperities, no normal compliance)")
    register_law("fracture.gap", "barton_bandis", gap_barton_bandis, equation="(2b) + Barton-Bandis",
                 description="g = g0 + tan(theta)|[u - u0]_t| - [c(sigma_n) - c(sigma_n,0)], "
                             "c = a_max sigma / (k_n0 a_max + sigma)")
    register_law("fracture.aperture_hydr", "residual", aperture_hydr, equation="(2c)",
                 description="a_hydr = a_res + max(a_mech, 0)")
    register_law("fracture.permeability", "cubic", permeability_cubic, equation="(2d)",
                 description="kappa_f = a_hydr^2 / 12 (cubic law)")
    register_law("fracture.permeability", "constant", permeability_constant, equation="(2d) alternative",
                 description="kappa_f = fracture.permeability")


_register()
