"""Fluid laws: density, mobility and the pressure potential (paper eq. (3e), DESIGN §1).

Functions accept AdArrays or numpy arrays/floats and return the same kind. The density law is
written around a *laboratory* reference pressure ``p_ref`` with density ``rho_ref``; it does not
depend on the in-situ reference pressure p0 (paper, after eq. (3e)).

The pressure potential ψ(p) = ∫_{p_ref}^p dp'/ρ(p') turns the Darcy driving force into a
gradient of one scalar field, ∇p − ρ g = ρ ∇(ψ − g·x). For the exponential law

    ψ(p) = (1 − exp(−c (p − p_ref))) / (c ρ_ref),     ψ → (p − p_ref)/ρ_ref as c → 0,

and hydrostatic equilibrium is exactly ψ(p) − g·x = const. The flow discretization uses this to
make the discrete hydrostatic state carry zero flux also for a compressible fluid
(:mod:`refstate_dfm.equations.flow`, ``docs/fracture_flow.md``).
"""
from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from ..ad import AdArray


def _is_ad(x) -> bool:
    return isinstance(x, AdArray)


def density(p, rho_ref: float, compressibility: float, p_ref: float, temperature=None,
            thermal_expansion: float = 0.0, temperature_ref: float = 0.0):
    """Fluid density ρ = ρ_ref exp(c (p − p_ref) − β_f (T − T_ref)) (eq. (3e), extended by the
    thermal expansion β_f when a temperature is given: the thermal effect); ``p_ref`` and
    ``T_ref`` are laboratory values, independent of the reference state X0."""
    c = float(compressibility)
    beta = float(thermal_expansion)
    if temperature is None or beta == 0.0:
        if _is_ad(p):
            e = rho_ref * np.exp(c * (p.val - p_ref))
            return p.apply(e, c * e)
        return rho_ref * np.exp(c * (np.asarray(p, dtype=float) - p_ref))
    p = p if _is_ad(p) else np.asarray(p, dtype=float)
    T = temperature if _is_ad(temperature) else np.asarray(temperature, dtype=float)
    arg = (p - p_ref) * c - (T - temperature_ref) * beta
    if _is_ad(arg):
        e = rho_ref * np.exp(arg.val)
        return arg.apply(e, e)
    return rho_ref * np.exp(np.asarray(arg, dtype=float))


def mobility(rho, viscosity):
    """Mass mobility ρ / μ_f (upwinded onto faces by the flow equations); μ_f a number or, with
    the thermal effect, the viscosity law's μ(T) per cell (an array or AdArray)."""
    if _is_ad(viscosity):
        return viscosity.reciprocal() * rho
    return rho * (1.0 / np.asarray(viscosity, dtype=float))


def pressure_potential(p, rho_ref: float, compressibility: float, p_ref: float):
    """ψ(p) = ∫_{p_ref}^p dp'/ρ(p') (exact for eq. (3e)); dψ/dp = 1/ρ(p)."""
    c = float(compressibility)
    pv = p.val if _is_ad(p) else np.asarray(p, dtype=float)
    s = pv - p_ref
    if c == 0.0:
        val, der = s / rho_ref, np.full_like(s, 1.0 / rho_ref)
    else:
        val = -np.expm1(-c * s) / (c * rho_ref)
        der = np.exp(-c * s) / rho_ref
    return p.apply(val, der) if _is_ad(p) else val


def pressure_from_potential(psi, rho_ref: float, compressibility: float, p_ref: float):
    """Inverse of :func:`pressure_potential`: p = p_ref − log(1 − c ρ_ref ψ)/c; dp/dψ = ρ(p).

    Where ψ approaches 1/(c ρ_ref) the pressure diverges (no pressure has a larger potential).
    Beyond ``1 - c ρ_ref ψ = 1e-3`` (p - p_ref = 6.9/c, 17 GPa for water: never a physical
    state) the inverse is continued linearly with its slope there, so a wild Newton iterate
    gets a huge but finite pressure that the line search rejects, instead of NaN.
    """
    c = float(compressibility)
    sv = psi.val if _is_ad(psi) else np.asarray(psi, dtype=float)
    if c == 0.0:
        val, der = p_ref + rho_ref * sv, np.full_like(sv, float(rho_ref))
    else:
        arg = -c * rho_ref * sv
        floor = -1.0 + 1e-3
        safe = np.maximum(arg, floor)
        val = p_ref - np.log1p(safe) / c
        der = rho_ref / (1.0 + safe)
        beyond = arg < floor
        val = np.where(beyond, val + der * (sv - (-floor / (c * rho_ref))), val)
    return psi.apply(val, der) if _is_ad(psi) else val


@dataclass(frozen=True)
class Fluid:
    """A single-phase fluid: reference density at ``pressure_ref``, compressibility, viscosity.

    ``density_law`` / ``mobility_law`` are the registered laws of ``fluid.density`` and
    ``fluid.mobility`` (:mod:`refstate_dfm.constitutive.laws`; default: eq. (3e) and ρ/μ). The
    pressure potential is the exact integral of the exponential law: with another density law
    the flow equations use the cell form of gravity (:mod:`refstate_dfm.equations.flow`).
    """

    density_ref: float = 1000.0
    compressibility: float = 0.0
    pressure_ref: float = 0.0
    viscosity: float = 1e-3
    density_law: Callable | None = field(default=None, compare=False)
    mobility_law: Callable | None = field(default=None, compare=False)
    #: with the thermal effect: β_f (1/K) of ρ(p, T), the laboratory temperature T_ref of the
    #: density law (K) and the viscosity law μ(T) (``fluid.viscosity_law``)
    thermal_expansion: float = 0.0
    temperature_ref: float = 0.0
    viscosity_law: Callable | None = field(default=None, compare=False)

    def __post_init__(self) -> None:
        if not (self.density_ref > 0 and self.viscosity > 0 and self.compressibility >= 0):
            raise ValueError(f"invalid fluid {self}: density and viscosity must be positive, "
                             "compressibility non-negative")

    @property
    def exponential(self) -> bool:
        """True when the density law is eq. (3e) (the potential form of gravity is exact)."""
        return self.density_law is None or getattr(self.density_law, "fn", None) is density

    def density(self, p, T=None):
        """ρ(p) or, given the temperature ``T`` at the same points, ρ(p, T)."""
        kw = {} if T is None else {"temperature": T, "thermal_expansion": self.thermal_expansion,
                                   "temperature_ref": self.temperature_ref}
        if self.density_law is None:
            return density(p, self.density_ref, self.compressibility, self.pressure_ref, **kw)
        return self.density_law(p, rho_ref=self.density_ref, compressibility=self.compressibility,
                                p_ref=self.pressure_ref, **kw)

    def viscosity_at(self, T=None):
        """μ_f: the constant ``viscosity``, or the viscosity law μ(T) where ``T`` is given."""
        if T is None or self.viscosity_law is None:
            return self.viscosity
        return self.viscosity_law(T, viscosity=self.viscosity)

    def mobility(self, p, T=None):
        """ρ/μ at ``p`` (and the temperature ``T`` at the same points, if given)."""
        mu = self.viscosity_at(T)
        if self.mobility_law is None:
            return mobility(self.density(p, T), mu)
        return self.mobility_law(self.density(p, T), viscosity=mu)

    def potential(self, p):
        return pressure_potential(p, self.density_ref, self.compressibility, self.pressure_ref)

    def pressure(self, psi):
        return pressure_from_potential(psi, self.density_ref, self.compressibility, self.pressure_ref)


def hydrostatic_pressure(points: np.ndarray, fluid: Fluid, gravity, datum_point, datum_pressure: float) -> np.ndarray:
    """Exact hydrostatic pressure ∇p = ρ(p) g through ``datum_pressure`` at ``datum_point``.

    ψ(p(x)) = ψ(p_datum) + g·(x − x_datum); ``gravity`` is the vector g (e.g. (0, −9.81)).
    """
    x = np.asarray(points, dtype=float).reshape(-1, 2)
    g = np.asarray(gravity, dtype=float).reshape(2)
    psi = fluid.potential(float(datum_pressure)) + (x - np.asarray(datum_point, dtype=float)) @ g
    return fluid.pressure(psi)


def _register() -> None:
    from .laws import register_law

    register_law("fluid.density", "exponential", density, equation="(3e)",
                 description="rho = rho_ref exp(c (p - p_ref)), p_ref a laboratory pressure (not p0)")
    register_law("fluid.mobility", "constant_viscosity", mobility, equation="(4a)",
                 description="rho / mu_f")


_register()
