"""The law registry: every constitutive quantity of the paper by name (DESIGN §7 "Laws").

A *law* is a plain function whose first argument is its primary input (the increment over the
reference state for the aperture, gap and porosity; the hydraulic aperture for a permeability law;
the pressure for the density) and which takes everything else as keyword arguments (reference
quantities, parameters). Written with ordinary arithmetic and :mod:`refstate_dfm.ad.functions`, it
works for numpy values and for :class:`~refstate_dfm.ad.AdArray` (values with Jacobians) alike.

The equations never call a law function directly: they ask the model's :class:`LawSet` (built
from the scene, which names one law per quantity) for ``laws.<quantity>``, and pass every keyword
that quantity documents (:data:`QUANTITIES`); a law receives the keywords it declares (or all of
them if it takes ``**kwargs``). A user adds a law without touching the library::

    import refstate_dfm as rd
    def eight_times_cubic(a_hydr, **kw):
        return a_hydr * a_hydr * (8.0 / 12.0)
    rd.register_law("fracture.permeability", "eight_cubic", eight_times_cubic, units="m^2")
    rd.check_law("fracture.permeability", "eight_cubic", 1e-4)      # FD check of its derivative
    scene = rd.load_scene("scene.toml", overrides={"fracture.permeability_law": "eight_cubic"})
"""
from __future__ import annotations

import inspect
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..ad import AdArray, variable


@dataclass(frozen=True)
class Quantity:
    """A constitutive quantity: where the scene chooses its law, its primary input, its keywords."""

    name: str  # e.g. "fracture.permeability"
    scene_key: str  # the scene key naming the law, e.g. "fracture.permeability_law"
    default: str  # the default law name
    primary: str  # what the first argument is
    keywords: tuple[str, ...]  # the keywords the equations pass
    units: str
    equation: str  # paper equation


#: The quantities of the paper, with the keywords the equations pass to their laws.
QUANTITIES: dict[str, Quantity] = {q.name: q for q in (
    Quantity("fracture.aperture_mech", "fracture.aperture_law", "linear",
             "normal jump increment [u - u0]_n (m)", ("a_mech0",), "m", "(2a)"),
    Quantity("fracture.gap", "fracture.normal_law", "hard",
             "tangential jump increment [u - u0]_t (m)",
             ("g0", "dilation_angle", "traction_n", "traction_n0", "normal_stiffness", "max_closure"),
             "m", "(2b)"),
    Quantity("fracture.aperture_hydr", "fracture.hydraulic_aperture_law", "residual",
             "mechanical aperture a_mech (m)", ("a_res",), "m", "(2c)"),
    Quantity("fracture.permeability", "fracture.permeability_law", "cubic",
             "hydraulic aperture a_hydr (m)", ("permeability",), "m^2", "(2d)"),
    Quantity("matrix.stress", "rock.stress_law", "linear_elastic",
             "stress increment C eps(u - u0) per cell (Pa, xx yy xy)",
             ("sigma0", "alpha", "dp", "pressure_stress"),
             "Pa", "(3a)"),
    Quantity("matrix.porosity", "rock.porosity_law", "biot",
             "cell integral of alpha div(u - u0) (m^2)",
             ("phi0", "dp", "biot_modulus_inv", "volumes", "consistency"), "-", "(3c)"),
    Quantity("matrix.reference_porosity", "rock.reference_porosity", "given",
             "stress-free porosity phi_ref (-)", ("alpha", "bulk_modulus", "sigma0", "p0", "biot_modulus_inv"),
             "-", "(3d)"),
    Quantity("fluid.density", "fluid.density_law", "exponential", "pressure p (Pa)",
             ("rho_ref", "compressibility", "p_ref", "temperature", "thermal_expansion", "temperature_ref"),
             "kg/m^3", "(3e)"),
    Quantity("fluid.viscosity", "fluid.viscosity_law", "constant", "temperature T (K)",
             ("viscosity",), "Pa s", "-"),
    Quantity("fluid.mobility", "fluid.mobility_law", "constant_viscosity", "density rho (kg/m^3)",
             ("viscosity",), "kg/(m^3 Pa s)", "(4a)"),
)}


class LawError(KeyError):
    """Unknown quantity or law name (the message lists what is registered)."""

    def __str__(self) -> str:  # KeyError quotes its message; laws' messages are sentences
        return str(self.args[0]) if self.args else ""


@dataclass(frozen=True)
class Law:
    """One registered law: ``fn(primary, **keywords)``; see the module docstring."""

    quantity: str
    name: str
    fn: Callable[..., Any]
    units: str
    equation: str
    description: str = ""
    accepts: frozenset[str] | None = field(default=None, compare=False)  # None: takes **kwargs

    def __call__(self, primary, **keywords):
        if self.accepts is not None:
            keywords = {k: v for k, v in keywords.items() if k in self.accepts}
        return self.fn(primary, **keywords)


_REGISTRY: dict[str, dict[str, Law]] = {q: {} for q in QUANTITIES}


def _accepted(fn: Callable) -> frozenset[str] | None:
    try:
        sig = inspect.signature(fn)
    except (TypeError, ValueError):
        return None
    params = list(sig.parameters.values())
    if any(p.kind is p.VAR_KEYWORD for p in params):
        return None
    return frozenset(p.name for p in params[1:] if p.kind in (p.POSITIONAL_OR_KEYWORD, p.KEYWORD_ONLY))


def register_law(quantity: str, name: str, fn: Callable[..., Any], *, units: str | None = None,
                 equation: str | None = None, description: str = "", replace: bool = False) -> Law:
    """Register ``fn`` as law ``name`` of ``quantity``; the scene can then name it.

    ``replace=False`` refuses to overwrite an existing name (a :class:`LawError`)."""
    if quantity not in QUANTITIES:
        raise LawError(f"unknown quantity {quantity!r}; quantities: {', '.join(QUANTITIES)}")
    if not callable(fn):
        raise TypeError(f"law {quantity}/{name}: {fn!r} is not callable")
    if not isinstance(name, str) or not name:
        raise LawError(f"law names are non-empty strings, got {name!r}")
    if name in _REGISTRY[quantity] and not replace:
        raise LawError(f"law {name!r} of {quantity} is already registered (pass replace=True)")
    q = QUANTITIES[quantity]
    doc = description or (inspect.getdoc(fn) or "").split("\n")[0]
    law = Law(quantity, name, fn, units or q.units, equation or "", doc, _accepted(fn))
    _REGISTRY[quantity][name] = law
    return law


def unregister_law(quantity: str, name: str) -> None:
    """Remove a registered law (tests clean up after themselves)."""
    _REGISTRY.get(quantity, {}).pop(name, None)


def get_law(quantity: str, name: str) -> Law:
    """The law ``name`` of ``quantity`` (a :class:`LawError` listing the registered names)."""
    if quantity not in QUANTITIES:
        raise LawError(f"unknown quantity {quantity!r}; quantities: {', '.join(QUANTITIES)}")
    try:
        return _REGISTRY[quantity][name]
    except KeyError:
        raise LawError(f"unknown law {name!r} for {quantity} (registered: "
                       f"{', '.join(sorted(_REGISTRY[quantity]))})") from None


def law_names(quantity: str) -> tuple[str, ...]:
    return tuple(sorted(_REGISTRY.get(quantity, {})))


def laws() -> list[dict[str, str]]:
    """The registered laws: quantity, name, scene key, units, paper equation, description."""
    return [{"quantity": q, "name": law.name, "scene_key": QUANTITIES[q].scene_key, "units": law.units,
             "equation": law.equation, "description": law.description}
            for q in QUANTITIES for law in sorted(_REGISTRY[q].values(), key=lambda x: x.name)]


@dataclass(frozen=True)
class LawSet:
    """The laws a model uses, one per quantity (attribute names: the quantity's last part)."""

    aperture_mech: Law
    gap: Law
    aperture_hydr: Law
    permeability: Law
    stress: Law
    porosity: Law
    reference_porosity: Law
    density: Law
    viscosity: Law
    mobility: Law

    @classmethod
    def from_names(cls, names: Mapping[str, str]) -> LawSet:
        """``names``: quantity -> law name (missing quantities take their default)."""
        return cls(**{q.split(".")[1]: get_law(q, names.get(q, QUANTITIES[q].default)) for q in QUANTITIES})

    def names(self) -> dict[str, str]:
        return {q: getattr(self, q.split(".")[1]).name for q in QUANTITIES}


@dataclass(frozen=True)
class LawCheck:
    """Result of :func:`check_law`: the worst AD - FD difference and where."""

    quantity: str
    name: str
    max_error: float
    worst_index: int
    ad: np.ndarray
    fd: np.ndarray

    def __str__(self) -> str:
        return (f"law {self.name!r} of {self.quantity}: derivative {self.ad[self.worst_index]!r} vs "
                f"finite difference {self.fd[self.worst_index]!r} at entry {self.worst_index} "
                f"(max error {self.max_error:.2e})")


class LawCheckError(AssertionError):
    """A law's AD derivative disagrees with finite differences (names the entry)."""


def check_law(quantity: str, law: str | Callable, primary, *, wrt: str | None = None, rtol: float = 1e-6,
              atol: float = 0.0, eps: float = 1e-6, raise_error: bool = True, **keywords) -> LawCheck:
    """Check the law's derivative with respect to its primary input against central differences.

    ``law`` is a registered name or a function; ``primary`` the input values (array or scalar),
    ``keywords`` the keyword arguments (numbers or arrays: held fixed); ``wrt`` names a keyword
    to differentiate by instead of the primary input (e.g. ``traction_n`` of a gap law). The AD derivative of an
    elementwise law is the diagonal of its Jacobian; the FD step is ``h = eps * max(|x_i|, 1e-3 scale)``
    with ``scale`` the largest |x| (relative steps: tiny inputs such as apertures, and entries
    near a kink at zero, are not stepped across by the size of the others). Central differences
    err by the truncation O(h^2 f''') ~ eps^2 = 1e-12 relative, plus the round-off of the two
    evaluations, ~ u |f| / h (u the machine epsilon; large for laws with a big offset such as
    the density). A mismatch beyond ``atol + rtol max(|AD|, |FD|) + 10 u max|f| / h`` raises
    :class:`LawCheckError` naming the entry (``raise_error=False`` returns the result instead):
    rtol 1e-6 passes a correct smooth law and catches a wrong factor anywhere.
    """
    fn = get_law(quantity, law) if isinstance(law, str) else Law(quantity, getattr(law, "__name__", "law"),
                                                                  law, "", "", accepts=_accepted(law))
    if wrt is not None and wrt not in keywords:
        raise LawError(f"check_law: wrt={wrt!r} is not among the keywords given ({', '.join(keywords)})")
    x = np.atleast_1d(np.asarray(primary if wrt is None else keywords[wrt], dtype=float)).copy()

    def call(arg):
        if wrt is None:
            return fn(arg, **keywords)
        return fn(primary, **{**keywords, wrt: arg})

    out = call(variable("x", x))
    if not isinstance(out, AdArray):
        raise LawCheckError(f"law {fn.name!r} of {quantity} did not return an AdArray for an AdArray input "
                            f"(got {type(out).__name__}): write it with AD-aware arithmetic")
    jac = out.jacobian([("x", x.size)]).toarray()
    if jac.shape != (x.size, x.size):
        raise LawCheckError(f"law {fn.name!r} of {quantity} is not elementwise: Jacobian {jac.shape}")
    ad = np.diag(jac).copy()
    scale = max(float(np.max(np.abs(x))), 1e-300)
    h = eps * np.maximum(np.abs(x), 1e-3 * scale)
    fp = np.asarray(call(x + h), dtype=float)
    fm = np.asarray(call(x - h), dtype=float)
    fd = (fp - fm) / (2.0 * h)
    err = np.abs(ad - fd)
    roundoff = 10.0 * np.finfo(float).eps * np.maximum(np.abs(fp), np.abs(fm)) / h
    bound = atol + rtol * np.maximum(np.abs(ad), np.abs(fd)) + roundoff
    worst = int(np.argmax(err - bound))
    res = LawCheck(quantity, fn.name, float(err.max()) if err.size else 0.0, worst, ad, fd)
    if raise_error and np.any(err > bound):
        raise LawCheckError(str(res))
    return res
