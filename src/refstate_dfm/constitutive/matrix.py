"""Matrix laws around the reference state (paper eqs. (3a)–(3d)).

Discrete forms: the stress is carried by face tractions (MPSA), so ``sigma0`` is never stored:
``T(u, p) = T0 + S (u - u0) + B (g - g0) + P (p - p0)`` holds by linearity, with
``T0 = S u0 + B g0 + P p0`` the reference traction (eq. (3b)). Porosity is integrated over each
cell: ``phi |K| = phi0 |K| + alpha [div_h (u - u0)] + K_cons (p - p0) + |K| (p - p0) / M``.
"""
from __future__ import annotations

import numpy as np

from ..ad import AdArray


def total_stress(sigma0: np.ndarray, strain_stress: np.ndarray, alpha: np.ndarray, dp: np.ndarray) -> np.ndarray:
    """sigma = sigma0 + C eps(u - u0) - alpha (p - p0) I (eq. (3a)), per cell as (xx, yy, xy).

    ``strain_stress`` is ``C eps(u - u0)`` (Nc, 3); ``dp = p - p0`` (Nc,).
    """
    s = np.array(sigma0, dtype=float) + strain_stress
    s[:, :2] -= (np.asarray(alpha) * np.asarray(dp))[:, None]
    return s


def reference_stress(strain_stress0: np.ndarray, alpha: np.ndarray, p0: np.ndarray) -> np.ndarray:
    """sigma0 = C eps(u0) - alpha p0 I (eq. (3b)), per cell as (xx, yy, xy)."""
    return total_stress(np.zeros_like(strain_stress0), strain_stress0, alpha, p0)


def porosity(phi0: np.ndarray, alpha_div_du: AdArray | np.ndarray, dp: AdArray | np.ndarray,
             biot_modulus_inv: np.ndarray | float, volumes: np.ndarray,
             consistency: AdArray | np.ndarray | float = 0.0) -> AdArray | np.ndarray:
    """phi = phi0 + alpha div(u - u0) + (p - p0)/M (eq. (3c)), as a cell *average*.

    ``alpha_div_du`` is the cell integral of alpha div(u - u0) (MPSA ``div_u`` with its
    boundary part), ``consistency`` the MPSA consistency term ``K_cons (p - p0)`` (integrated);
    both are divided by the cell volume here.
    """
    inv_v = 1.0 / np.asarray(volumes, dtype=float)
    out = (alpha_div_du + consistency) * inv_v + dp * np.asarray(biot_modulus_inv, dtype=float) + phi0
    return out


def reference_porosity(phi_ref: np.ndarray | float, alpha: np.ndarray | float, bulk_modulus: np.ndarray | float,
                       sigma0: np.ndarray, p0: np.ndarray | float, biot_modulus_inv: np.ndarray | float) -> np.ndarray:
    """phi0 = phi_ref + (alpha^2 / K_dr) tr(sigma0) + p0 / M (eq. (3d)); 2D trace xx + yy."""
    tr = sigma0[:, 0] + sigma0[:, 1]
    return (np.asarray(phi_ref) + np.asarray(alpha) ** 2 / np.asarray(bulk_modulus) * tr
            + p0 * np.asarray(biot_modulus_inv))


def reference_porosity_consistent(phi_ref, alpha: np.ndarray | float, bulk_modulus: np.ndarray | float,
                                  sigma0: np.ndarray, p0: np.ndarray | float,
                                  biot_modulus_inv: np.ndarray | float):
    """phi0 = phi_ref + alpha/(2 K_dr) tr(sigma0) + (alpha^2/K_dr + 1/M) p0: (3c) integrated with (3a).

    From the stress-free state (u = 0, p = 0, sigma = 0, phi = phi_ref), (3a) in plane strain
    gives tr sigma0 = 2 K_dr eps_v - 2 alpha p0 (2D trace xx + yy, K_dr = lambda + mu), so
    eps_v = (tr sigma0 + 2 alpha p0) / (2 K_dr), and (3c) phi0 = phi_ref + alpha eps_v + p0/M is
    the expression above: the porosity that the model's own laws (3a), (3c) assign to the state
    (sigma0, p0), unlike the paper's (3d) (:func:`reference_porosity`), which has alpha^2 in front
    of tr sigma0 and no alpha^2 p0 / K_dr. ``phi_ref`` may be an AdArray (the law's primary input).
    """
    k = np.asarray(bulk_modulus, dtype=float)
    a = np.asarray(alpha, dtype=float)
    s0 = np.asarray(sigma0, dtype=float)
    tr = s0[:, 0] + s0[:, 1]
    return phi_ref + (a / (2.0 * k) * tr + (a * a / k + np.asarray(biot_modulus_inv, dtype=float)) * p0)


def drained_bulk_modulus(mu: float, lam: float) -> float:
    """Plane-strain (2D) drained bulk modulus K_dr = lambda + mu."""
    return lam + mu


def biot_modulus_inverse(alpha: float, phi_ref: float, bulk_modulus: float, fluid_compressibility: float = 0.0,
                         include_fluid: bool = False) -> float:
    """1/M = (alpha - phi_ref)(1 - alpha)/K_dr (+ phi_ref c_f if the fluid is counted here).

    With the density law rho(p) in the accumulation the fluid compressibility is accounted for
    by rho, so ``include_fluid`` is False in the model (METHODS §1.3).
    """
    inv = (alpha - phi_ref) * (1.0 - alpha) / bulk_modulus
    return inv + (phi_ref * fluid_compressibility if include_fluid else 0.0)


def stress_linear_elastic(strain_stress, sigma0, alpha, dp, pressure_stress=None):
    """The (3a) law in its registry form: first argument the increment ``C eps(u - u0)``.

    ``pressure_stress`` (Nc, 3), if given, is the discrete pressure part of the cell stress for
    ``p - p0`` (MPSA-Biot: the pressure force recovered per cell), used in place of
    ``-alpha (p - p0) I``; the two agree for a uniform pressure away from boundaries.
    """
    if pressure_stress is None:
        return total_stress(sigma0, strain_stress, alpha, dp)
    return np.asarray(sigma0, dtype=float) + strain_stress + pressure_stress


def porosity_biot(alpha_div_du, phi0, dp, biot_modulus_inv, volumes, consistency=0.0):
    """The (3c) law in its registry form: first argument the increment ``alpha div(u - u0)``."""
    return porosity(phi0, alpha_div_du, dp, biot_modulus_inv, volumes, consistency)


def reference_porosity_given(phi_ref):
    """phi0 = the given in-situ porosity (``rock.reference_porosity = "given"``)."""
    return phi_ref


def _register() -> None:
    from .laws import register_law

    register_law("matrix.stress", "linear_elastic", stress_linear_elastic, equation="(3a)",
                 description="sigma = sigma0 + C eps(u - u0) - alpha (p - p0) I")
    register_law("matrix.porosity", "biot", porosity_biot, equation="(3c)",
                 description="phi = phi0 + alpha div(u - u0) + (p - p0)/M (+ MPSA consistency term)")
    register_law("matrix.reference_porosity", "given", reference_porosity_given, equation="-",
                 description="phi0 = rock.porosity (the in-situ value)")
    register_law("matrix.reference_porosity", "stress", reference_porosity, equation="(3d)",
                 description="phi0 = phi_ref + alpha^2/K_dr tr(sigma0) + p0/M")
    register_law("matrix.reference_porosity", "stress_consistent", reference_porosity_consistent,
                 equation="(3c)+(3a) integrated",
                 description="phi0 = phi_ref + alpha/(2 K_dr) tr(sigma0) + (alpha^2/K_dr + 1/M) p0")


_register()
