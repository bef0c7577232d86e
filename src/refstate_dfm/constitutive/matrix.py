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
                       sigma0: np.ndarray, p0: np.ndarray, biot_modulus_inv: np.ndarray | float) -> np.ndarray:
    """phi0 = phi_ref + (alpha^2 / K_dr) tr(sigma0) + p0 / M (eq. (3d)); 2D trace xx + yy."""
    tr = sigma0[:, 0] + sigma0[:, 1]
    return np.asarray(phi_ref) + np.asarray(alpha) ** 2 / np.asarray(bulk_modulus) * tr + p0 * np.asarray(biot_modulus_inv)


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
