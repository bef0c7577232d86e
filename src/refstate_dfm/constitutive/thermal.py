"""Thermal laws around the reference state (the thermal effect, ``docs/thermal.md``).

Temperatures are in kelvin. With the thermal effect the reference state X0 contains a
temperature T0 (e.g. the geotherm); every law below is written around it, so at X0 the thermal
stress is part of sigma0 and the thermal porosity change is zero:

* volumetric heat capacity of the saturated rock  C = phi rho_f c_f + (1 - phi0) rho_s c_s;
* effective conductivity (arithmetic, volume-weighted)  k = phi k_f + (1 - phi) k_s;
* thermal stress (added to (3a))  sigma_T = -beta_s K (T - T0) I, K = lambda + 2 mu / 3;
* thermal porosity change (added to (3c))  -(alpha - phi0) beta_s (T - T0);
* fluid: density rho(p, T) = rho_ref exp(c (p - p_ref) - beta_f (T - T_ref)) (the exponential
  law of :mod:`.fluid`, extended) and viscosity mu(T) (``fluid.viscosity_law``: ``constant`` or
  ``water``, the Vogel-type correlation below);
* internal energy of the fluid per unit mass  c_f (T - T_ref) (T_ref: ``loads.surface_temperature``).

Functions accept numpy values and AdArrays alike.
"""
from __future__ import annotations

import numpy as np

from ..ad import AdArray

#: Vogel-type water viscosity mu = A 10^(B / (T - C)) (T in K): A = 2.414e-5 Pa s, B = 247.8 K,
#: C = 140 K (e.g. Al-Shemmeri, "Engineering Fluid Mechanics", 2012; within 2.5 % of IAPWS
#: between 0 and 370 degC).
WATER_VISCOSITY = (2.414e-5, 247.8, 140.0)


def geotherm(y, surface_temperature: float, gradient: float):
    """T0 by depth: T = T_s + G (-y) (y up, the surface at y = 0, G in K/m)."""
    return surface_temperature - gradient * np.asarray(y, dtype=float)


def hydrostatic_pressure_geotherm(y, y_datum: float, gravity: float, rho_ref: float, compressibility: float,
                                  thermal_expansion: float, gradient: float, surface_temperature: float,
                                  temperature_ref: float) -> np.ndarray:
    """Hydrostatic pressure of a fluid column at the geotherm, p(y_datum) = 0:
    dp/dy = -rho(p, T0(y)) g with rho = rho_ref exp(c p - beta_f (T - T_ref)) and
    T0 = T_s - G y (exact). With s(y) = g exp(-beta_f (T_s - T_ref)) (exp(beta_f G y_d) -
    exp(beta_f G y)) / (beta_f G) (-> g (y_d - y) as beta_f G -> 0), the potential
    (1 - exp(-c p)) / (c rho_ref) equals s, so p = -log(1 - c rho_ref s) / c (p = rho_ref s if c = 0)."""
    y = np.asarray(y, dtype=float)
    k = float(thermal_expansion) * float(gradient)
    pre = gravity * np.exp(-float(thermal_expansion) * (surface_temperature - temperature_ref))
    if abs(k) * max(np.max(np.abs(y - y_datum), initial=0.0), 1.0) < 1e-12:
        s = pre * (y_datum - y)
    else:
        s = pre * np.exp(k * y_datum) * (-np.expm1(k * (y - y_datum))) / k
    c = float(compressibility)
    if c == 0.0:
        return rho_ref * s
    return -np.log1p(-c * rho_ref * s) / c


def heat_capacity(phi, rho_f, c_f: float, rho_s: float, c_s: float, phi_solid=None):
    """Volumetric heat capacity phi rho_f c_f + (1 - phi_s) rho_s c_s (J/(m^3 K)); ``phi_solid``
    (default ``phi``) sets the solid fraction: the model passes the reference porosity phi0, so
    the solid mass of a cell is constant (there is no solid mass balance) and the energy balance
    is independent of the zero T_ref of the internal energy."""
    ps = phi if phi_solid is None else phi_solid
    return phi * rho_f * c_f + (1.0 - ps) * (rho_s * c_s)


def effective_conductivity(phi, k_f: float, k_s):
    """phi k_f + (1 - phi) k_s (W/(m K)), per cell."""
    phi = np.asarray(phi, dtype=float)
    return phi * k_f + (1.0 - phi) * np.asarray(k_s, dtype=float)


def thermal_stress_coefficient(beta_s, bulk_modulus):
    """beta_s K (Pa/K): the thermal stress is -beta_s K (T - T0) I (beta_s volumetric, K = lambda +
    2 mu / 3 the drained bulk modulus of the rock: plane strain constrains the rock in z, so the
    in-plane stress of a constrained heated rock is -(3 lambda + 2 mu) alpha_lin dT)."""
    return np.asarray(beta_s, dtype=float) * np.asarray(bulk_modulus, dtype=float)


def thermal_stress(dT, beta_s, bulk_modulus) -> np.ndarray:
    """-beta_s K (T - T0) I per cell as (xx, yy, xy) (the continuous form)."""
    s = -thermal_stress_coefficient(beta_s, bulk_modulus) * np.asarray(dT, dtype=float)
    return np.stack([s, s, np.zeros_like(s)], axis=-1)


def thermal_porosity(dT, alpha, phi0, beta_s):
    """-(alpha - phi0) beta_s (T - T0): the porosity change of a heated grain skeleton (3c)."""
    return dT * (-(np.asarray(alpha, dtype=float) - np.asarray(phi0, dtype=float)) * np.asarray(beta_s, dtype=float))


def viscosity_constant(T, viscosity: float):
    """mu = fluid.viscosity at every temperature."""
    if isinstance(T, AdArray):
        return AdArray(np.full(T.size, float(viscosity)))
    return np.full(np.shape(T), float(viscosity))


def viscosity_water(T, viscosity: float = 0.0):
    """mu(T) = A 10^(B / (T - C)) (:data:`WATER_VISCOSITY`; 1.0e-3 Pa s at 293 K, 1.8e-4 at 423 K).

    Below T = C + 10 K (a wild Newton iterate) the correlation is continued linearly."""
    a, b, c = WATER_VISCOSITY
    tv = T.val if isinstance(T, AdArray) else np.asarray(T, dtype=float)
    floor = c + 10.0
    t = np.maximum(tv, floor)
    val = a * 10.0 ** (b / (t - c))
    der = -val * np.log(10.0) * b / (t - c) ** 2
    val = np.where(tv < floor, val + der * (tv - floor), val)
    return T.apply(val, der) if isinstance(T, AdArray) else val


def _register() -> None:
    from .laws import register_law

    register_law("fluid.viscosity", "constant", viscosity_constant, description="mu = fluid.viscosity")
    register_law("fluid.viscosity", "water", viscosity_water,
                 description="mu(T) = 2.414e-5 10^(247.8 / (T - 140)) Pa s (Vogel-type water correlation)")


_register()
