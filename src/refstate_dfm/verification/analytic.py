"""Closed-form solutions of the verification cases (``shared/VERIFICATION.md``).

* VERIFICATION 3a, Sneddon's pressurized crack (plane strain): :func:`sneddon_opening`,
  :func:`sneddon_displacement`, with the paper's rock (:data:`SNEDDON`).
* The inclined crack under compression (frictional slip; Phan et al. 2003):
  :func:`compression_slip`, :func:`compression_displacement`, :data:`COMPRESSION`.
* VERIFICATION 1c, Mandel's problem: :func:`mandel_constants`, :func:`mandel_exact`, with the
  parameters :data:`MANDEL` (Cheng & Detournay 1988).
"""
from __future__ import annotations

from functools import lru_cache
from types import MappingProxyType

import numpy as np
from scipy.optimize import brentq

# ------------------------------------------------------------------ 3a Sneddon
MU, LAM = 16.8e9, 19.73e9  # the paper's rock
NU = LAM / (2.0 * (LAM + MU))
E = MU * (3.0 * LAM + 2.0 * MU) / (LAM + MU)
P0 = 1.0e6  # fracture pressure
A = 1.0  # crack half-length


def sneddon_opening(s: np.ndarray) -> np.ndarray:
    """Infinite-medium opening [u]_n(s) = 4 (1 - nu^2) p0 / E sqrt(a^2 - s^2) (VERIFICATION 3a);
    zero beyond the tips."""
    return 4.0 * (1.0 - NU**2) * P0 / E * np.sqrt(np.maximum(A**2 - s**2, 0.0))


def sneddon_displacement(x: np.ndarray, y: np.ndarray, angle: float) -> np.ndarray:
    """Exact plane-strain displacement (N, 2) of the pressurized crack in an infinite medium.

    The crack is centred at the origin, at ``angle`` (radians) to the x axis. Crack frame
    (x', y') with the crack on y' = 0, |x'| < a. Superposition: Griffith crack under remote
    biaxial tension p0 (Westergaard function Z = p0 z / sqrt(z^2 - a^2), its antiderivative
    Zb = p0 sqrt(z^2 - a^2), kappa = 3 - 4 nu)

        2 mu u_x' = (kappa - 1)/2 Re Zb - y' Im Z,   2 mu u_y' = (kappa + 1)/2 Im Zb - y' Re Z,

    minus the uniform biaxial stress p0, u = p0 (1 - 2 nu)/(2 mu) (x', y'). The branch
    sqrt(z - a) sqrt(z + a) is cut on the crack only and behaves like z at infinity, so the
    field decays like 1/|z|. On the crack, 2 u_y' = 4 (1 - nu^2) p0/E sqrt(a^2 - x'^2).
    """
    c, s = np.cos(angle), np.sin(angle)
    xl, yl = c * x + s * y, -s * x + c * y
    z = xl + 1j * yl
    root = np.sqrt(z - A) * np.sqrt(z + A)
    zw, zb = P0 * z / root, P0 * root
    kappa = 3.0 - 4.0 * NU
    uniform = P0 * (1.0 - 2.0 * NU) / (2.0 * MU)
    ux = ((kappa - 1.0) / 2.0 * zb.real - yl * zw.imag) / (2.0 * MU) - uniform * xl
    uy = ((kappa + 1.0) / 2.0 * zb.imag - yl * zw.real) / (2.0 * MU) - uniform * yl
    return np.column_stack([c * ux - s * uy, s * ux + c * uy])


# ------------------------------------------------------------------ inclined crack under compression
#: a straight closed crack of half-length A at ``angle_deg`` to the compression axis (the y axis),
#: Coulomb friction ``friction`` = tan 30 deg, far-field uniaxial compression ``sigma`` (Pa, > 0
#: compressive) along y and ``lateral`` x sigma along x. Phan, Napier, Gray & Kaplan (2003),
#: Int. J. Numer. Meth. Eng. 57:835-851; the contact benchmark of Berge et al. (2020).
COMPRESSION = MappingProxyType(dict(angle_deg=20.0, friction=float(np.tan(np.deg2rad(30.0))),
                                    sigma=1.0e6, lateral=0.0))


def compression_frame() -> tuple[np.ndarray, np.ndarray, float, float]:
    """``(t, n, sigma_n, tau)`` of :data:`COMPRESSION`: the crack tangent and normal (global
    frame), the resolved normal stress (tension positive, < 0 here) and shear stress t.sigma.n."""
    psi = np.deg2rad(90.0 - COMPRESSION["angle_deg"])  # the crack's angle to the x axis
    t = np.array([np.cos(psi), np.sin(psi)])
    n = np.array([-t[1], t[0]])
    S = COMPRESSION["sigma"]
    sig = np.diag([-COMPRESSION["lateral"] * S, -S])
    return t, n, float(n @ sig @ n), float(t @ sig @ n)


def compression_drop() -> float:
    """The shear stress drop Delta tau = |tau| - mu |sigma_n| (> 0: the crack slips)."""
    _, _, sn, tau = compression_frame()
    return abs(tau) - COMPRESSION["friction"] * abs(sn)


def compression_slip(s: np.ndarray) -> np.ndarray:
    """The slip magnitude along the crack, delta(s) = 4 (1 - nu^2) / E (tau - mu sigma_n)
    sqrt(a^2 - s^2) (plane strain; |tau| and |sigma_n| the resolved stresses); zero beyond the
    tips. The crack stays closed: a shear dislocation on a straight crack changes no normal
    traction on its plane, so sigma_n is uniform and the problem is Sneddon's with the pressure
    replaced by the shear stress drop (mode II)."""
    return 4.0 * (1.0 - NU**2) * compression_drop() / E * np.sqrt(np.maximum(A**2 - s**2, 0.0))


def compression_traction() -> tuple[float, float]:
    """``(|t_t|, t_n)``, the exact contact traction on the whole crack (Pa, tension positive):
    the slip changes no normal traction on its plane (:func:`compression_slip`), so t_n =
    sigma_n everywhere, and the crack slides, so |t_t| = mu |sigma_n| (Coulomb, eq. (4d))."""
    _, _, sn, _ = compression_frame()
    return COMPRESSION["friction"] * abs(sn), sn


def compression_displacement(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Exact plane-strain displacement (N, 2) of the slipping crack (centred at the origin) in
    an infinite medium: the uniform far field (strain (sigma - nu tr(sigma) I) / (2 mu), no
    rotation) plus the mode II Westergaard perturbation in the crack frame (x', y'), with
    Z = s Dtau (z / sqrt(z^2 - a^2) - 1), its antiderivative Zb = s Dtau (sqrt(z^2 - a^2) - z),
    s = sign(tau), kappa = 3 - 4 nu:

        2 mu u_x' = (kappa + 1)/2 Im Zb + y' Re Z,   2 mu u_y' = -(kappa - 1)/2 Re Zb - y' Im Z.

    The perturbation decays like 1/|z| and puts the shear traction -s Dtau on the crack, so the
    total shear traction there is s mu |sigma_n| (sliding); on the crack, u_x'(+) - u_x'(-) =
    s delta(x')."""
    t, n, _, tau = compression_frame()
    S, k = COMPRESSION["sigma"], COMPRESSION["lateral"]
    sxx, syy = -k * S, -S
    tr = sxx + syy
    ux0 = (sxx - NU * tr) / (2.0 * MU) * x
    uy0 = (syy - NU * tr) / (2.0 * MU) * y
    xl, yl = x * t[0] + y * t[1], x * n[0] + y * n[1]
    z = xl + 1j * yl
    root = np.sqrt(z - A) * np.sqrt(z + A)
    d = np.sign(tau) * compression_drop()
    zw, zb = d * (z / root - 1.0), d * (root - z)
    kappa = 3.0 - 4.0 * NU
    uxl = ((kappa + 1.0) / 2.0 * zb.imag + yl * zw.real) / (2.0 * MU)
    uyl = (-(kappa - 1.0) / 2.0 * zb.real - yl * zw.imag) / (2.0 * MU)
    return np.column_stack([ux0 + uxl * t[0] + uyl * n[0], uy0 + uxl * t[1] + uyl * n[1]])


# ------------------------------------------------------------------ 1c Mandel
MANDEL = MappingProxyType(dict(a=100.0, b=10.0, lam=1.65e9, mu=2.475e9, S=6.0606e-11, k=9.869e-14,
                               muf=1e-3, F=6e8))
MANDEL_ROOTS = 400  # series terms (VERIFICATION asks for >= 200)


@lru_cache(maxsize=1)
def mandel_constants() -> tuple[float, float, float, float, np.ndarray]:
    """``(nu, B, nu_u, c_f, alpha_n)`` of VERIFICATION 1c (alpha = 1; 3D drained bulk modulus
    K = lambda + 2 mu / 3 as in Cheng & Detournay). ``alpha_n``: the first :data:`MANDEL_ROOTS`
    roots of tan(x) = (1 - nu)/(nu_u - nu) x in (n pi, n pi + pi/2) (cached, read-only)."""
    lam, mu, S, k, muf = (MANDEL[s] for s in ("lam", "mu", "S", "k", "muf"))
    K = lam + 2 * mu / 3
    nu = lam / (2 * (lam + mu))
    Ku = K + 1 / S
    B = 1 / (S * Ku)
    nuu = (3 * Ku - 2 * mu) / (2 * (3 * Ku + mu))
    cf = 2 * k / muf * B**2 * mu * (1 - nu) * (1 + nuu) ** 2 / (9 * (1 - nuu) * (nuu - nu))
    c = (1 - nu) / (nuu - nu)
    roots = np.array([brentq(lambda x: np.tan(x) - c * x, n * np.pi + (1e-9 if n else 1e-6),
                             n * np.pi + np.pi / 2 - 1e-12) for n in range(MANDEL_ROOTS)])
    roots.setflags(write=False)
    return nu, B, nuu, cf, roots


def mandel_exact(x: np.ndarray, y: np.ndarray, t: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact pressure (N,) and displacement (N, 2) of Mandel's problem at time ``t``
    (VERIFICATION 1c series; ``t = 0`` gives the undrained state)."""
    a, mu, F = MANDEL["a"], MANDEL["mu"], MANDEL["F"]
    nu, B, nuu, cf, al = mandel_constants()
    if t == 0:
        return (np.full(x.shape, F * B * (1 + nuu) / (3 * a)),
                np.column_stack([F * nuu * x / (2 * mu * a), -F * (1 - nuu) * y / (2 * mu * a)]))
    E_n = np.exp(-al**2 * cf * t / a**2)
    D = al - np.sin(al) * np.cos(al)
    p = 2 * F * B * (1 + nuu) / (3 * a) * np.sum(
        (np.sin(al) / D * E_n)[None] * (np.cos(al[None] * x[:, None] / a) - np.cos(al)[None]), axis=1)
    sc = np.sum(np.sin(al) * np.cos(al) / D * E_n)
    ux = (F * nu / (2 * mu * a) - F * nuu / (mu * a) * sc) * x + F / mu * np.sum(
        (np.cos(al) / D * E_n)[None] * np.sin(al[None] * x[:, None] / a), axis=1)
    uy = (-F * (1 - nu) / (2 * mu * a) + F * (1 - nuu) / (mu * a) * sc) * y
    return p, np.column_stack([ux, uy])
