"""Scene files: frozen dataclasses for every TOML table, loading and validation (DESIGN §7).

A scene is a TOML file with SI units. Every key has a default (the values of DESIGN §7), so an
empty file is a valid scene of the Salt Cove loads without fractures. Loading validates every
value and raises one :class:`SceneError` whose message names the offending key (``rock.porosity``)
or file. Overrides use dotted keys (``{"mesh.h_fracture": 2.0}``, ``"boundary.left.flow"``) and
are applied to the raw tables *before* validation, so they obey the same rules as the file.

Effects that depend on others (``contact`` needs fractures and ``mechanics``, ``friction`` needs
``contact``, ``dilation`` needs ``friction``, ``fluid_compressibility`` needs ``flow``) default to
on only when what they need is on; an explicit ``true`` that cannot be supported is an error
(:func:`check_effects`).
"""
from __future__ import annotations

import copy
import dataclasses
import difflib
import math
import os
import tomllib
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

import numpy as np

from .errors import InputError

__all__ = [
    "SceneError",
    "Scene",
    "Domain",
    "Fractures",
    "Mesh",
    "Effects",
    "Rock",
    "Fracture",
    "Fluid",
    "Loads",
    "MechanicsBC",
    "FlowBC",
    "HeatBC",
    "SideBoundary",
    "Boundary",
    "Initialization",
    "Solver",
    "Injection",
    "Simulation",
    "SIDES",
    "load_scene",
    "load_scene_text",
    "scene_from_dict",
    "with_overrides",
    "parse_override",
    "parse_overrides",
    "check_effects",
]

SIDES = ("left", "right", "bottom", "top")


class SceneError(InputError):
    """Invalid scene input. ``key`` is the dotted scene key the message is about (if any)."""

    def __init__(self, message: str, key: str | None = None) -> None:
        super().__init__(message)
        self.key = key


# --------------------------------------------------------------------------------------------
# value parsers: (value, dotted key) -> validated value
# --------------------------------------------------------------------------------------------
Parser = Callable[[Any, str], Any]


def _describe(value: Any) -> str:
    if isinstance(value, bool):
        return f"boolean {str(value).lower()}"
    if isinstance(value, str):
        return f"string {value!r}"
    if isinstance(value, Mapping):
        return "a table"
    if isinstance(value, (list, tuple)):
        return f"a list of {len(value)}"
    return f"{type(value).__name__} {value!r}"


def _fail(key: str, problem: str) -> SceneError:
    return SceneError(f"{key}: {problem}", key=key)


def _as_float(value: Any, key: str) -> float:
    # bool is an int subclass in Python, but true/false is never a number in a scene.
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise _fail(key, f"expected a number, got {_describe(value)}")
    x = float(value)
    if not math.isfinite(x):
        raise _fail(key, f"expected a finite number, got {value!r}")
    return x


def _number(*, gt: float | None = None, ge: float | None = None,
            lt: float | None = None, le: float | None = None) -> Parser:
    """A float (ints accepted) with optional bounds."""

    def parse(value: Any, key: str) -> float:
        x = _as_float(value, key)
        bounds = []
        if gt is not None:
            bounds.append((x > gt, f"> {gt:g}"))
        if ge is not None:
            bounds.append((x >= ge, f">= {ge:g}"))
        if lt is not None:
            bounds.append((x < lt, f"< {lt:g}"))
        if le is not None:
            bounds.append((x <= le, f"<= {le:g}"))
        if not all(ok for ok, _ in bounds):
            raise _fail(key, f"must be {' and '.join(b for _, b in bounds)}, got {x:g}")
        return x

    parse.numeric = True  # type: ignore[attr-defined]  # schedulable
    return parse


def _off_or_number(*, ge: float) -> Parser:
    """0 (off) or a float >= ``ge``."""
    inner = _number(ge=0)

    def parse(value: Any, key: str) -> float:
        x = inner(value, key)
        if 0 < x < ge:
            raise _fail(key, f"must be 0 (off) or >= {ge:g}, got {x:g}")
        return x

    return parse


def _integer(*, ge: int | None = None) -> Parser:
    def parse(value: Any, key: str) -> int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise _fail(key, f"expected an integer, got {_describe(value)}")
        if ge is not None and value < ge:
            raise _fail(key, f"must be >= {ge}, got {value}")
        return int(value)

    return parse


def _boolean(value: Any, key: str) -> bool:
    if not isinstance(value, bool):
        raise _fail(key, f"expected true or false, got {_describe(value)}")
    return value


def _choice(*options: str) -> Parser:
    def parse(value: Any, key: str) -> str:
        if not isinstance(value, str):
            raise _fail(key, f"expected one of {_quoted(options)}, got {_describe(value)}")
        if value not in options:
            raise _fail(key, f"unknown value {value!r}; expected one of {_quoted(options)}"
                        + _suggest(value, options))
        return value

    return parse


def _law(quantity: str) -> Parser:
    """The name of a registered law of ``quantity`` (:mod:`refstate_dfm.constitutive.laws`)."""

    def parse(value: Any, key: str) -> str:
        from .constitutive import law_names  # the registry (constitutive imports nothing of scene)

        names = law_names(quantity)
        if not isinstance(value, str):
            raise _fail(key, f"expected a law name, one of {_quoted(names)}, got {_describe(value)}")
        if value not in names:
            raise _fail(key, f"unknown law {value!r} for {quantity}; registered: {_quoted(names)}"
                        + _suggest(value, names))
        return value

    return parse


def _vector(n: int) -> Parser:
    def parse(value: Any, key: str) -> tuple[float, ...]:
        if not isinstance(value, (list, tuple)) or len(value) != n:
            raise _fail(key, f"expected a list of {n} numbers, got {_describe(value)}")
        return tuple(_as_float(v, f"{key}[{i}]") for i, v in enumerate(value))

    return parse


def _quoted(options: Iterable[str]) -> str:
    return ", ".join(f'"{o}"' for o in options)


def _suggest(word: str, options: Iterable[str]) -> str:
    close = difflib.get_close_matches(word, list(options), n=1, cutoff=0.6)
    return f"; did you mean {close[0]!r}?" if close else ""


def _spec(default: Any, parse: Parser, unit: str = "") -> Any:
    """A dataclass field with its default and the parser that validates scene input."""
    return field(default=default, metadata={"parse": parse, "unit": unit})


# --------------------------------------------------------------------------------------------
# tables
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Domain:
    """Rectangular domain ``box = (xmin, ymin, xmax, ymax)`` in m; y points up."""

    box: tuple[float, float, float, float] = _spec((0.0, -4000.0, 1000.0, -3000.0), _vector(4), "m")

    @property
    def xmin(self) -> float:
        return self.box[0]

    @property
    def ymin(self) -> float:
        return self.box[1]

    @property
    def xmax(self) -> float:
        return self.box[2]

    @property
    def ymax(self) -> float:
        return self.box[3]

    @property
    def width(self) -> float:
        return self.box[2] - self.box[0]

    @property
    def height(self) -> float:
        return self.box[3] - self.box[1]

    def contains(self, point: tuple[float, float]) -> bool:
        """True when ``point`` lies in the closed box."""
        x, y = point
        return self.xmin <= x <= self.xmax and self.ymin <= y <= self.ymax


@dataclass(frozen=True)
class Fractures:
    """Fracture network: a CSV ``file`` (resolved to an absolute path) or inline ``segments``."""

    file: Path | None = None
    segments: tuple[tuple[float, float, float, float], ...] | None = None
    tolerance: float = _spec(1e-3, _number(gt=0), "m")

    @property
    def has_fractures(self) -> bool:
        return self.file is not None or bool(self.segments)


@dataclass(frozen=True)
class Mesh:
    """Target element sizes near the fractures and far from them (m), and the accuracy preset
    (``"fast"``, ``"balanced"``, ``"accurate"``; ``"none"``: no preset) whose mesh sizes and
    tolerances fill in keys the scene does not set (:mod:`refstate_dfm.presets`)."""

    h_fracture: float = _spec(1.0, _number(gt=0), "m")
    h_far: float = _spec(30.0, _number(gt=0), "m")
    preset: str = _spec("none", _choice("none", "fast", "balanced", "accurate"))
    #: graded refinement: element size at fracture tips / intersections as a fraction of
    #: h_fracture (1 = none), graded back radically, h_fracture sqrt(d/R) (geometry.mesher). Tips:
    #: 0.5 by default (compression crack: 0.79 % slip error at 80 fracture cells, order 1.07 to
    #: 320; Salt Cove at 1 m: +6 % cells; docs/verification.md); intersections: off
    tip_refinement: float = _spec(0.5, _number(gt=0, le=1), "-")
    intersection_refinement: float = _spec(1.0, _number(gt=0, le=1), "-")


@dataclass(frozen=True)
class Effects:
    """Which physics the scene needs (DESIGN §5). Biot coupling = mechanics and flow.

    The built-in effects are fields; effects registered from Python
    (:func:`refstate_dfm.equations.effects.register_effect`) are switched in ``extra``
    (``(name, on)`` pairs). The dependency rules and defaults are the effects' own
    (``equations/effects.py``)."""

    mechanics: bool = _spec(True, _boolean)
    flow: bool = _spec(True, _boolean)
    contact: bool = _spec(True, _boolean)
    friction: bool = _spec(True, _boolean)
    dilation: bool = _spec(True, _boolean)
    gravity: bool = _spec(True, _boolean)
    fluid_compressibility: bool = _spec(True, _boolean)
    thermal: bool = _spec(False, _boolean)  # temperature, energy balance, thermal stress (needs flow)
    extra: tuple[tuple[str, bool], ...] = ()

    def switches(self) -> dict[str, bool]:
        """Every effect's switch by name (built-in and registered)."""
        out = {f.name: bool(getattr(self, f.name)) for f in fields(self) if f.name != "extra"}
        out.update(dict(self.extra))
        return out

    def __getitem__(self, name: str) -> bool:
        return self.switches()[name]


@dataclass(frozen=True)
class Rock:
    """Matrix properties."""

    shear_modulus: float = _spec(16.8e9, _number(gt=0), "Pa")
    lame_lambda: float = _spec(19.73e9, _number(gt=0), "Pa")
    biot_alpha: float = _spec(1.0, _number(ge=0, le=1), "-")
    porosity: float = _spec(1.36e-2, _number(gt=0, lt=1), "-")
    permeability: float = _spec(4.29e-18, _number(gt=0), "m^2")
    density: float = _spec(2653.0, _number(gt=0), "kg/m^3")
    # thermal properties (the thermal effect): the grain conductivity, specific heat and the
    # *volumetric* thermal expansion beta_s (3x the linear one; thermal stress -beta_s K_dr dT I)
    thermal_conductivity: float = _spec(3.0, _number(gt=0), "W/(m K)")
    specific_heat: float = _spec(790.0, _number(gt=0), "J/(kg K)")
    thermal_expansion: float = _spec(2.4e-5, _number(ge=0), "1/K")
    #: phi0: "given" (= porosity, the in-situ value) or "stress" (from the stress-free
    #: value ``porosity`` and the reference state: phi_ref + alpha^2/K_dr tr(sigma0) + p0/M, eq. (3d))
    reference_porosity: str = _spec("given", _law("matrix.reference_porosity"))
    stress_law: str = _spec("linear_elastic", _law("matrix.stress"))  # (3a)
    porosity_law: str = _spec("biot", _law("matrix.porosity"))  # (3c)
    #: heterogeneity: boxes with their own moduli/permeability (``[[rock.zones]]``, later ones win)
    zones: tuple[RockZone, ...] = ()


#: The matrix properties a ``[[rock.zones]]`` entry may set.
ZONE_PROPERTIES = ("shear_modulus", "lame_lambda", "permeability", "porosity", "biot_alpha")


@dataclass(frozen=True)
class RockZone:
    """A box ``[xmin, ymin, xmax, ymax]`` of the domain whose cells (by centre) take their own
    ``shear_modulus``, ``lame_lambda``, ``permeability``, ``porosity`` and/or ``biot_alpha``;
    unset properties keep [rock]'s."""

    box: tuple[float, float, float, float] = _spec((0.0, 0.0, 0.0, 0.0), _vector(4), "m")
    shear_modulus: float | None = _spec(None, _number(gt=0), "Pa")
    lame_lambda: float | None = _spec(None, _number(gt=0), "Pa")
    permeability: float | None = _spec(None, _number(gt=0), "m^2")
    porosity: float | None = _spec(None, _number(gt=0, lt=1), "-")
    biot_alpha: float | None = _spec(None, _number(ge=0, le=1), "-")

    def contains(self, points: np.ndarray) -> np.ndarray:
        """Boolean mask of the (n, 2) ``points`` inside the closed box."""
        x, y = np.asarray(points, dtype=float).T
        return (x >= self.box[0]) & (x <= self.box[2]) & (y >= self.box[1]) & (y <= self.box[3])


@dataclass(frozen=True)
class Fracture:
    """Fracture (contact and flow) properties."""

    friction: float = _spec(0.6, _number(ge=0), "-")
    dilation_angle: float = _spec(0.1, _number(ge=0, lt=math.pi / 2), "rad")
    residual_aperture: float = _spec(1e-4, _number(gt=0), "m")
    normal_permeability: float = _spec(4.29e-18, _number(gt=0), "m^2")
    reference_aperture: float = _spec(0.0, _number(ge=0), "m")
    #: laws by name (``rd.laws()``): (2a), (2b) "hard" | "barton_bandis", (2c), (2d) "cubic" | "constant"
    aperture_law: str = _spec("linear", _law("fracture.aperture_mech"))
    normal_law: str = _spec("hard", _law("fracture.gap"))
    hydraulic_aperture_law: str = _spec("residual", _law("fracture.aperture_hydr"))
    permeability_law: str = _spec("cubic", _law("fracture.permeability"))
    permeability: float = _spec(1e-10, _number(gt=0), "m^2")  # the "constant" law's value
    normal_stiffness: float = _spec(1e11, _number(gt=0), "Pa/m")  # Barton-Bandis k_n0
    max_closure: float = _spec(5e-4, _number(gt=0), "m")  # Barton-Bandis a_max
    #: per-fracture values (``[[fracture.groups]]``, later groups win)
    groups: tuple[FractureGroup, ...] = ()


#: The per-fracture keys a ``[[fracture.groups]]`` entry (or a named column of the fracture
#: file) may set; each is validated like the scalar of ``[fracture]``.
FRACTURE_GROUP_KEYS = ("reference_aperture", "residual_aperture", "friction", "dilation_angle",
                       "permeability", "normal_permeability", "normal_stiffness")


@dataclass(frozen=True)
class FractureGroup:
    """Values for some input segments: selected by ``segments`` (0-based indices of the input
    segments, as listed in ``fractures.segments`` or in the rows of the fracture file) or by
    ``box = (xmin, ymin, xmax, ymax)`` (the segments with both input endpoints in the closed
    box); ``values`` maps keys of :data:`FRACTURE_GROUP_KEYS` to numbers."""

    segments: tuple[int, ...] | None = None
    box: tuple[float, float, float, float] | None = None
    values: dict[str, float] = field(default_factory=dict, hash=False)

    def selects(self, segments: np.ndarray) -> np.ndarray:
        """Boolean mask of the input ``segments`` (N, 4) this group selects."""
        seg = np.asarray(segments, dtype=float).reshape(-1, 4)
        mask = np.zeros(seg.shape[0], dtype=bool)
        if self.segments is not None:
            idx = np.asarray(self.segments, dtype=np.int64)
            mask[idx[idx < seg.shape[0]]] = True
        if self.box is not None:
            x0, y0, x1, y1 = self.box
            pts = seg.reshape(-1, 2, 2)
            inside = (pts[..., 0] >= x0) & (pts[..., 0] <= x1) & (pts[..., 1] >= y0) & (pts[..., 1] <= y1)
            mask |= inside.all(axis=1)
        return mask

    def to_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {}
        if self.segments is not None:
            out["segments"] = list(self.segments)
        if self.box is not None:
            out["box"] = list(self.box)
        out.update(self.values)
        return out


def _parse_fracture(raw: Mapping[str, Any]) -> Fracture:
    values = _parse_simple(Fracture, raw, "fracture", extra=("groups",))
    groups_raw = raw.get("groups", [])
    if not isinstance(groups_raw, (list, tuple)):
        raise _fail("fracture.groups", f"expected a list of tables [[fracture.groups]], got {_describe(groups_raw)}")
    specs = {f.name: f.metadata["parse"] for f in fields(Fracture) if f.name in FRACTURE_GROUP_KEYS}
    groups = []
    for i, g in enumerate(groups_raw):
        where = f"fracture.groups[{i}]"
        if not isinstance(g, Mapping):
            raise _fail(where, f"expected a table with segments or box and values, got {_describe(g)}")
        _check_keys(g, ["segments", "box", *FRACTURE_GROUP_KEYS], where)
        if ("segments" in g) == ("box" in g):
            raise _fail(where, "give exactly one of segments = [i, ...] or box = [xmin, ymin, xmax, ymax]")
        segs = box = None
        if "segments" in g:
            raw_segs = g["segments"]
            if not isinstance(raw_segs, (list, tuple)) or not raw_segs:
                raise _fail(f"{where}.segments", f"expected a non-empty list of segment indices, got "
                                                 f"{_describe(raw_segs)}")
            segs = tuple(_integer(ge=0)(v, f"{where}.segments[{k}]") for k, v in enumerate(raw_segs))
        else:
            box = _vector(4)(g["box"], f"{where}.box")
            if box[0] > box[2] or box[1] > box[3]:
                raise _fail(f"{where}.box", f"expected [xmin, ymin, xmax, ymax] with xmin <= xmax and "
                                            f"ymin <= ymax, got {list(box)}")
        vals = {k: specs[k](g[k], f"{where}.{k}") for k in FRACTURE_GROUP_KEYS if k in g}
        if not vals:
            raise _fail(where, f"sets none of {', '.join(FRACTURE_GROUP_KEYS)}")
        groups.append(FractureGroup(segments=segs, box=box, values=vals))  # type: ignore[arg-type]
    return Fracture(**values, groups=tuple(groups))


@dataclass(frozen=True)
class Fluid:
    """Pore fluid properties; density rho = rho_ref exp(c (p - p_ref))."""

    density: float = _spec(1000.0, _number(gt=0), "kg/m^3")
    viscosity: float = _spec(1e-3, _number(gt=0), "Pa s")
    compressibility: float = _spec(4e-10, _number(ge=0), "1/Pa")
    density_law: str = _spec("exponential", _law("fluid.density"))  # (3e)
    mobility_law: str = _spec("constant_viscosity", _law("fluid.mobility"))
    # thermal properties (the thermal effect): beta_f of rho(p, T), mu(T) by viscosity_law
    specific_heat: float = _spec(4184.0, _number(gt=0), "J/(kg K)")
    thermal_conductivity: float = _spec(0.6, _number(gt=0), "W/(m K)")
    thermal_expansion: float = _spec(4.0e-4, _number(ge=0), "1/K")
    viscosity_law: str = _spec("constant", _law("fluid.viscosity"))


@dataclass(frozen=True)
class Loads:
    """Gravity, background stress and the lithostatic / hydrostatic in-situ loads."""

    gravity: float = _spec(9.81, _number(ge=0), "m/s^2")
    stress: tuple[float, float, float] = _spec((0.0, 0.0, 0.0), _vector(3), "Pa")
    lithostatic: bool = _spec(True, _boolean)
    horizontal_stress_ratio: float = _spec(0.25, _number(ge=0), "-")
    hydrostatic: bool = _spec(True, _boolean)
    hydrostatic_datum: float = _spec(0.0, _number(), "m")
    # the geotherm T0(y) = surface_temperature + geothermal_gradient * (-y) (the thermal effect)
    surface_temperature: float = _spec(288.15, _number(gt=0), "K")
    geothermal_gradient: float = _spec(0.03, _number(), "K/m")


MECHANICS_KINDS = ("traction", "rollers", "fixed")
FLOW_KINDS = ("pressure", "no_flow")
HEAT_KINDS = ("temperature", "insulated")


@dataclass(frozen=True)
class MechanicsBC:
    """Mechanical boundary condition of a side.

    ``kind`` is ``"traction"`` (``value`` None: background stress times n, rigid modes removed;
    else the traction ``(tx, ty)`` in Pa), ``"rollers"`` (u.n = 0, no shear traction),
    ``"fixed"`` (u = 0) or ``"displacement"`` (u = ``value``, m).
    """

    kind: str = "traction"
    value: tuple[float, float] | None = None

    def to_toml(self) -> str | dict[str, list[float]]:
        return self.kind if self.value is None else {self.kind: list(self.value)}


@dataclass(frozen=True)
class FlowBC:
    """Flow boundary condition: ``"pressure"`` (hydrostatic if ``value`` None, else constant
    Dirichlet pressure in Pa), ``"no_flow"``, or ``"flux"`` (``value``: the volumetric Darcy
    velocity *into* the domain, m/s, uniform over the side; fracture ends on it stay closed)."""

    kind: str = "pressure"
    value: float | None = None

    def to_toml(self) -> str | dict[str, float]:
        return self.kind if self.value is None else {self.kind: self.value}


@dataclass(frozen=True)
class HeatBC:
    """Thermal boundary condition (the thermal effect): ``"temperature"`` (the geotherm T0 at the
    face if ``value`` is None, else the constant temperature ``value`` in K), ``"heat_flux"``
    (``value`` W/m^2 *into* the domain, e.g. a basal heat flow) or ``"insulated"``."""

    kind: str = "temperature"
    value: float | None = None

    def to_toml(self) -> str | dict[str, float]:
        return self.kind if self.value is None else {self.kind: self.value}


def _parse_heat_bc(value: Any, key: str) -> HeatBC:
    if isinstance(value, str):
        return HeatBC(_choice(*HEAT_KINDS)(value, key))
    if isinstance(value, Mapping):
        if len(value) != 1 or next(iter(value)) not in ("temperature", "heat_flux"):
            raise _fail(key, "an inline table must be { temperature = T } (K) or { heat_flux = q } "
                             f"(W/m^2 into the domain), got keys {sorted(value)}")
        (kind, v), = value.items()
        out = HeatBC(kind, _as_float(v, f"{key}.{kind}"))
        if kind == "temperature" and not out.value > 0:  # type: ignore[operator]
            raise _fail(f"{key}.temperature", f"a temperature is in kelvin and positive, got {v!r}")
        return out
    raise _fail(key, f"expected one of {_quoted(HEAT_KINDS)}, {{ temperature = T }} or {{ heat_flux = q }}, "
                     f"got {_describe(value)}")


def _parse_mechanics_bc(value: Any, key: str) -> MechanicsBC:
    if isinstance(value, str):
        return MechanicsBC(_choice(*MECHANICS_KINDS)(value, key))
    if isinstance(value, Mapping):
        if len(value) != 1 or next(iter(value)) not in ("displacement", "traction"):
            raise _fail(key, "an inline table must be { displacement = [ux, uy] } or "
                             f"{{ traction = [tx, ty] }}, got keys {sorted(value)}")
        (kind, vec), = value.items()
        return MechanicsBC(kind, _vector(2)(vec, f"{key}.{kind}"))  # type: ignore[arg-type]
    raise _fail(key, f"expected one of {_quoted(MECHANICS_KINDS)} or an inline table "
                     f"{{ displacement = [..] }} / {{ traction = [..] }}, got {_describe(value)}")


def _parse_flow_bc(value: Any, key: str) -> FlowBC:
    if isinstance(value, str):
        return FlowBC(_choice(*FLOW_KINDS)(value, key))
    if isinstance(value, Mapping):
        if len(value) != 1 or next(iter(value)) not in ("pressure", "flux"):
            raise _fail(key, "an inline table must be { pressure = p } (Pa) or { flux = u } (m/s into "
                             f"the domain), got keys {sorted(value)}")
        (kind, v), = value.items()
        return FlowBC(kind, _as_float(v, f"{key}.{kind}"))
    raise _fail(key, f"expected one of {_quoted(FLOW_KINDS)}, {{ pressure = p }} or {{ flux = u }}, "
                     f"got {_describe(value)}")


@dataclass(frozen=True)
class SideBoundary:
    """The resolved conditions of one side (left, right, bottom or top)."""

    mechanics: MechanicsBC = MechanicsBC()
    flow: FlowBC = FlowBC()
    heat: HeatBC = HeatBC()


@dataclass(frozen=True)
class Boundary:
    """Defaults for all sides plus the resolved per-side conditions."""

    mechanics: MechanicsBC = MechanicsBC()
    flow: FlowBC = FlowBC()
    heat: HeatBC = HeatBC()
    left: SideBoundary = SideBoundary()
    right: SideBoundary = SideBoundary()
    bottom: SideBoundary = SideBoundary()
    top: SideBoundary = SideBoundary()

    def side(self, name: str) -> SideBoundary:
        """The conditions of side ``name`` (one of :data:`SIDES`)."""
        if name not in SIDES:
            raise KeyError(f"unknown side {name!r}; expected one of {SIDES}")
        return getattr(self, name)


@dataclass(frozen=True)
class Initialization:
    """The reference-state initializer (paper Algorithm 1) and its homotopy schedules."""

    method: str = _spec("fixed_point", _choice("fixed_point", "naive"))
    tolerance: float = _spec(1e-8, _number(gt=0), "-")
    max_iterations: int = _spec(30, _integer(ge=1))
    pseudo_time_step: float = _spec(31557600.0, _number(gt=0), "s")
    improved_first_guess: bool = _spec(True, _boolean)
    max_step_cuts: int = _spec(6, _integer(ge=0))  # pseudo-time-step / load cuts in a row after a failure
    step_growth: float = _spec(2.0, _number(gt=1))  # growth after a success, back to the scene step
    #: growth of the pseudo time step past the scene's step while only drainage is left (no
    #: contact-state change, schedule done, full load); 1 keeps the scene's step
    drainage_growth: float = _spec(1.0e6, _number(ge=1))
    #: nested start of the first step (initialization/coarse.py): 0 off; else that step is solved
    #: first on the scene meshed coarser by this factor (h_fracture and h_far times it) and its
    #: contact tractions and jumps start the step here
    coarse_predictor: float = _spec(0.0, _off_or_number(ge=1))
    schedule: dict[str, tuple[float, ...]] = field(default_factory=dict)

    def value(self, key: str, iteration: int, default: float) -> float:
        """Scheduled value of scene key ``key`` at initializer iteration ``iteration`` (0-based);
        the last value holds afterwards, ``default`` when the key has no schedule."""
        values = self.schedule.get(key)
        if not values:
            return default
        return values[min(iteration, len(values) - 1)]


@dataclass(frozen=True)
class Solver:
    """Newton, linear solver, scaling and the matrix flow discretization."""

    newton_tolerance: float = _spec(1e-10, _number(gt=0), "-")
    max_newton_iterations: int = _spec(50, _integer(ge=1))
    #: "auto": the direct solver (pardiso where it installs, else SuperLU) while its LU fits, the
    #: iterative solver above (solvers/factory.py: the iterative solver is slower than pardiso where
    #: the LU fits, docs/iterative_solvers.md); "direct": SuperLU; "iterative": block-preconditioned
    #: GMRES (pyamg); "petsc": the PETSc backend (petsc4py)
    linear_solver: str = _spec("auto", _choice("auto", "direct", "pardiso", "iterative", "petsc"))
    #: "auto" takes the iterative solver when a direct run's estimated peak memory (the model and
    #: the LU, solvers.factory.run_bytes) exceeds this fraction of the machine's physical memory
    auto_memory_fraction: float = _spec(0.75, _number(gt=0, le=1), "-")
    #: "auto": the iterative solver from this many unknowns on, the direct solver below, whatever
    #: the memory (the same on every machine); 0: by the memory estimate
    auto_iterative_unknowns: int = _spec(0, _integer(ge=0))
    gmres_restart: int = _spec(40, _integer(ge=1))  # GMRES restart length (iterative)
    #: relative GMRES tolerance |b - A x| <= tol |b|: the inexact-Newton forcing term (iterative);
    #: 1e-12: with the wall modes in the AMG (amg_wall_modes) Salt Cove's semi-smooth Newton took
    #: other active-set paths at 1e-10 (5 -> 7 and 5 -> 11 iterations at 2 m / 60 m and 1 m /
    #: 10.8 m) and at 1e-11 (5 -> 9 at 1 m / 10.8 m), pardiso's at 1e-12 at all four sizes
    #: (docs/iterative_solvers.md)
    gmres_tolerance: float = _spec(1e-12, _number(gt=0), "-")
    gmres_max_iterations: int = _spec(400, _integer(ge=1))  # then the direct fallback or an error
    #: the mechanics AMG (iterative): strength threshold theta, cycle, and the wall-translation
    #: modes of the slip and open cells in its near-null space (docs/iterative_solvers.md)
    amg_strength: float = _spec(0.08, _number(ge=0, lt=1), "-")
    amg_cycle: str = _spec("W", _choice("V", "W"))
    amg_wall_modes: bool = _spec(True, _boolean)
    characteristic_traction: float = _spec(1.0e6, _number(gt=0), "Pa")
    contact_constant_scale: float = _spec(1.0, _number(gt=0), "-")
    discretization: str = _spec("mpfa", _choice("mpfa", "tpfa"))
    #: MPSA at crack tips: the angular width (rad) of the weak symmetry's region average in a tip's
    #: open fan (discretization.mpsa, "Crack tips"); 0: the plain region average. 2 (TIP_WIDTH):
    #: the sliding compression crack's tips-included traction error 3-4x lower, Sneddon's opening
    #: error 4x higher at a/h = 40 (docs/mechanics_discretization.md §3)
    tip_width: float = _spec(0.0, _number(ge=0), "rad")
    tangential_form: str = _spec("return_map", _choice("return_map", "complementarity"))
    line_search: bool = _spec(True, _boolean)  # Armijo backtracking in Newton
    freeze_after: int = _spec(3, _integer(ge=0))  # state-cycling guard: freeze after k changes (0 off)
    #: the guard's release: unfreeze every cell after this many iterations without decrease (0 never)
    release_after: int = _spec(6, _integer(ge=0))


@dataclass(frozen=True)
class Injection:
    """Injection of ``rate`` kg/s into the fracture cell nearest ``point`` or a given cell.

    ``length`` (m): with a ``point``, the rate is distributed over the fracture cells within
    +-length/2 along the fracture from the point (on the polyline of the nearest cell),
    proportionally to each cell's overlap with that interval, so the source does not move with
    the mesh; 0 puts it all in the nearest cell."""

    point: tuple[float, float] | None = None
    fracture_cell: int | None = None
    rate: float = 1.0e-3
    temperature: float | None = None  # K, with the thermal effect (None: at the receiving cell's)
    length: float = 0.0  # m


@dataclass(frozen=True)
class Simulation:
    """Forward run after the initializer (implicit Euler)."""

    end_time: float = _spec(864000.0, _number(gt=0), "s")
    time_step: float = _spec(86400.0, _number(gt=0), "s")
    injection: Injection | None = None


# --------------------------------------------------------------------------------------------
# the scene
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Scene:
    """A validated scene. Build it with :func:`load_scene`, :func:`load_scene_text` or
    :func:`scene_from_dict`; derive variants with :meth:`replace`."""

    domain: Domain = Domain()
    fractures: Fractures = Fractures()
    mesh: Mesh = Mesh()
    effects: Effects = Effects(contact=False, friction=False, dilation=False)
    rock: Rock = Rock()
    fracture: Fracture = Fracture()
    fluid: Fluid = Fluid()
    loads: Loads = Loads()
    boundary: Boundary = Boundary()
    initialization: Initialization = Initialization()
    solver: Solver = Solver()
    simulation: Simulation | None = None
    #: tables of registered effects (``Effect.table`` dataclasses), by effect name
    extensions: dict[str, Any] = field(default_factory=dict)
    #: the ``[ensemble]`` table (:class:`refstate_dfm.ensemble.spec.EnsembleSpec`), None without one
    ensemble: Any = None
    path: Path | None = field(default=None, compare=False)
    # The raw (unvalidated) tables and base directory the scene was built from, kept so that
    # overrides of defaults (e.g. ``boundary.flow``) propagate exactly as in a file.
    _raw: dict[str, Any] | None = field(default=None, repr=False, compare=False)
    _base_dir: Path | None = field(default=None, repr=False, compare=False)

    @property
    def has_fractures(self) -> bool:
        return self.fractures.has_fractures

    def to_dict(self) -> dict[str, Any]:
        """Resolved values as plain, JSON- and TOML-serialisable data (no ``path``)."""
        out: dict[str, Any] = {}
        for name in TABLES:
            obj = getattr(self, name)
            if obj is None:
                continue
            out[name] = _table_to_dict(name, obj)
        for name, obj in self.extensions.items():
            out[name] = _table_to_dict(name, obj)
        if self.ensemble is not None:
            out["ensemble"] = self.ensemble.to_dict()
        return out

    def table(self, name: str) -> Any:
        """A table by name: built-in (``scene.table("rock")``) or of a registered effect."""
        if name in TABLES:
            return getattr(self, name)
        return self.extensions[name]

    def replace(self, **overrides: Any) -> Scene:
        """A new scene with dotted-key overrides, e.g. ``scene.replace(**{"mesh.h_fracture": 2})``."""
        return with_overrides(self, overrides)


TABLES: dict[str, type] = {
    "domain": Domain,
    "fractures": Fractures,
    "mesh": Mesh,
    "effects": Effects,
    "rock": Rock,
    "fracture": Fracture,
    "fluid": Fluid,
    "loads": Loads,
    "boundary": Boundary,
    "initialization": Initialization,
    "solver": Solver,
    "simulation": Simulation,
}


def _table_to_dict(name: str, obj: Any) -> dict[str, Any]:
    if name == "effects":
        return obj.switches()
    if name == "fractures":
        d: dict[str, Any] = {"tolerance": obj.tolerance}
        if obj.file is not None:
            d["file"] = str(obj.file)
        if obj.segments is not None:
            d["segments"] = [list(s) for s in obj.segments]
        return d
    if name == "boundary":
        d = {"mechanics": obj.mechanics.to_toml(), "flow": obj.flow.to_toml(), "heat": obj.heat.to_toml()}
        for side in SIDES:
            s = obj.side(side)
            d[side] = {"mechanics": s.mechanics.to_toml(), "flow": s.flow.to_toml(), "heat": s.heat.to_toml()}
        return d
    if name == "initialization":
        d = {f.name: getattr(obj, f.name) for f in fields(obj) if f.name != "schedule"}
        if obj.schedule:
            d["schedule"] = {k: list(v) for k, v in obj.schedule.items()}
        return d
    if name == "rock":
        d = {f.name: getattr(obj, f.name) for f in fields(obj) if f.name != "zones"}
        if obj.zones:
            d["zones"] = [{"box": list(z.box), **{k: getattr(z, k) for k in ZONE_PROPERTIES
                                                  if getattr(z, k) is not None}} for z in obj.zones]
        return d
    if name == "fracture":
        d = {f.name: getattr(obj, f.name) for f in fields(obj) if f.name != "groups"}
        if obj.groups:
            d["groups"] = [g.to_dict() for g in obj.groups]
        return d
    if name == "simulation":
        d = {"end_time": obj.end_time, "time_step": obj.time_step}
        if obj.injection is not None:
            inj = obj.injection
            d["injection"] = {"rate": inj.rate}
            if inj.point is not None:
                d["injection"]["point"] = list(inj.point)
            if inj.fracture_cell is not None:
                d["injection"]["fracture_cell"] = inj.fracture_cell
            if inj.temperature is not None:
                d["injection"]["temperature"] = inj.temperature
            if inj.length:
                d["injection"]["length"] = inj.length
        return d
    return {f.name: (list(v) if isinstance(v := getattr(obj, f.name), tuple) else v)
            for f in fields(obj) if not (name == "mesh" and f.name == "preset" and obj.preset == "none")}


# --------------------------------------------------------------------------------------------
# parsing
# --------------------------------------------------------------------------------------------
def _check_keys(raw: Mapping[str, Any], allowed: Iterable[str], where: str) -> None:
    allowed = list(allowed)
    for key in raw:
        if key not in allowed:
            raise _fail(f"{where}.{key}", f"unknown key in [{where}]{_suggest(key, allowed)} "
                                          f"(allowed: {', '.join(allowed)})")


def _table(raw: Mapping[str, Any], name: str) -> Mapping[str, Any]:
    value = raw.get(name, {})
    if not isinstance(value, Mapping):
        raise _fail(name, f"expected a table [{name}], got {_describe(value)}")
    return value


def _parse_simple(cls: type, raw: Mapping[str, Any], name: str, *, extra: Iterable[str] = ()) -> dict[str, Any]:
    """Validate the keys of ``raw`` that have a parser in ``cls``'s field metadata."""
    specs = {f.name: f.metadata["parse"] for f in fields(cls) if "parse" in f.metadata}
    _check_keys(raw, [*specs, *extra], name)
    return {k: specs[k](v, f"{name}.{k}") for k, v in raw.items() if k in specs}



def _field_parser(f: dataclasses.Field) -> Parser | None:
    """The parser of a table field: its ``_spec`` metadata, else one inferred from its type
    (``float``, ``int``, ``bool``, ``str``; tables of registered effects may be plain dataclasses)."""
    if "parse" in f.metadata:
        return f.metadata["parse"]
    kind = f.type if isinstance(f.type, str) else getattr(f.type, "__name__", "")
    return {"float": _number(), "int": _integer(), "bool": _boolean}.get(kind) or (
        _string if kind == "str" else None)


def _string(value: Any, key: str) -> str:
    if not isinstance(value, str):
        raise _fail(key, f"expected a string, got {_describe(value)}")
    return value


def _parse_table(cls: type, raw: Mapping[str, Any], name: str) -> Any:
    """A registered effect's scene table: every field of the dataclass ``cls`` is a key."""
    specs = {f.name: _field_parser(f) for f in fields(cls)}
    _check_keys(raw, [k for k, v in specs.items() if v is not None], name)
    return cls(**{k: specs[k](v, f"{name}.{k}") for k, v in raw.items()})


def _parse_domain(raw: Mapping[str, Any]) -> Domain:
    domain = Domain(**_parse_simple(Domain, raw, "domain"))
    xmin, ymin, xmax, ymax = domain.box
    if xmin >= xmax or ymin >= ymax:
        raise _fail("domain.box", f"expected [xmin, ymin, xmax, ymax] with xmin < xmax and "
                                  f"ymin < ymax, got {list(domain.box)}")
    return domain


def _parse_fractures(raw: Mapping[str, Any], base_dir: Path) -> Fractures:
    values = _parse_simple(Fractures, raw, "fractures", extra=("file", "segments"))
    if "file" in raw and "segments" in raw:
        raise _fail("fractures", "give either fractures.file or fractures.segments, not both")
    if "file" in raw:
        values["file"] = _resolve_fracture_file(raw["file"], base_dir)
    if "segments" in raw:
        segs = raw["segments"]
        if not isinstance(segs, (list, tuple)):
            raise _fail("fractures.segments", f"expected a list of [x0, y0, x1, y1], got {_describe(segs)}")
        values["segments"] = tuple(_vector(4)(s, f"fractures.segments[{i}]") for i, s in enumerate(segs))
    return Fractures(**values)


def _resolve_fracture_file(value: Any, base_dir: Path) -> Path:
    if not isinstance(value, (str, os.PathLike)) or not str(value):
        raise _fail("fractures.file", f"expected a file name, got {_describe(value)}")
    path = Path(value).expanduser()
    if not path.is_absolute():
        path = base_dir / path
    if path.is_file():
        return path.resolve()
    from . import data  # local import: data is only needed for the Salt Cove files

    if path.name in data.SALT_COVE_FILES:
        return data.salt_cove(vertical=data.SALT_COVE_FILES[path.name])
    raise _fail("fractures.file", f"fracture file not found: {path}")


def _parse_effects(raw: Mapping[str, Any], has_fractures: bool) -> Effects:
    from .equations import effects as fx  # the registry: each effect's default and requirements

    reg = fx.registry()
    _check_keys(raw, list(reg), "effects")
    values = {k: _boolean(v, f"effects.{k}") for k, v in raw.items()}
    # Dependent effects default to on only when what they need is on (the effects' own defaults).
    values = fx.defaults(values, has_fractures)
    builtin = {f.name for f in fields(Effects) if f.name != "extra"}
    extra = tuple((k, v) for k, v in values.items() if k not in builtin)
    return Effects(**{k: v for k, v in values.items() if k in builtin}, extra=extra)


def check_effects(effects: Effects, has_fractures: bool) -> None:
    """Reject effect combinations the scene cannot support; the message names the combination
    (the rules are the effects' declared requirements, :func:`refstate_dfm.equations.effects.resolve`)."""
    from .equations import effects as fx

    try:
        fx.resolve(effects.switches(), has_fractures)
    except fx.EffectError as err:
        raise SceneError(str(err), key="effects") from None


def effect_tables() -> dict[str, type]:
    """Scene tables of registered effects (``Effect.table``), by effect name."""
    from .equations import effects as fx

    return {name: e.table for name, e in fx.registry().items() if e.table is not None}


def _parse_boundary(raw: Mapping[str, Any]) -> Boundary:
    _check_keys(raw, ["mechanics", "flow", "heat", *SIDES], "boundary")
    mech = _parse_mechanics_bc(raw["mechanics"], "boundary.mechanics") if "mechanics" in raw else MechanicsBC()
    flow = _parse_flow_bc(raw["flow"], "boundary.flow") if "flow" in raw else FlowBC()
    heat = _parse_heat_bc(raw["heat"], "boundary.heat") if "heat" in raw else HeatBC()
    sides = {}
    for side in SIDES:
        sraw = raw.get(side, {})
        where = f"boundary.{side}"
        if not isinstance(sraw, Mapping):
            raise _fail(where, f"expected a table [boundary.{side}], got {_describe(sraw)}")
        _check_keys(sraw, ["mechanics", "flow", "heat"], where)
        sides[side] = SideBoundary(
            _parse_mechanics_bc(sraw["mechanics"], f"{where}.mechanics") if "mechanics" in sraw else mech,
            _parse_flow_bc(sraw["flow"], f"{where}.flow") if "flow" in sraw else flow,
            _parse_heat_bc(sraw["heat"], f"{where}.heat") if "heat" in sraw else heat,
        )
    return Boundary(mechanics=mech, flow=flow, heat=heat, **sides)


def _flatten(raw: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    """``{"fracture": {"friction": [..]}}`` -> ``{"fracture.friction": [..]}`` (unquoted TOML keys)."""
    out: dict[str, Any] = {}
    for k, v in raw.items():
        key = f"{prefix}{k}"
        if isinstance(v, Mapping):
            out.update(_flatten(v, key + "."))
        else:
            out[key] = v
    return out


def _schedulable_keys() -> dict[str, Parser]:
    keys = {}
    for name, cls in TABLES.items():
        for f in fields(cls):
            parse = f.metadata.get("parse")
            if parse is not None and getattr(parse, "numeric", False):
                keys[f"{name}.{f.name}"] = parse
    return keys


def _parse_initialization(raw: Mapping[str, Any]) -> Initialization:
    values = _parse_simple(Initialization, raw, "initialization", extra=("schedule",))
    sched_raw = raw.get("schedule", {})
    if not isinstance(sched_raw, Mapping):
        raise _fail("initialization.schedule", f"expected a table, got {_describe(sched_raw)}")
    allowed = _schedulable_keys()
    schedule: dict[str, tuple[float, ...]] = {}
    for key, seq in _flatten(sched_raw).items():
        where = f"initialization.schedule.{key}"
        if key not in allowed:
            raise _fail(where, f"{key!r} is not a numeric scene key{_suggest(key, allowed)}")
        if not isinstance(seq, (list, tuple)) or not seq:
            raise _fail(where, f"expected a non-empty list of numbers, got {_describe(seq)}")
        schedule[key] = tuple(allowed[key](v, f"{where}[{i}]") for i, v in enumerate(seq))
    return Initialization(**values, schedule=schedule)


def _parse_rock(raw: Mapping[str, Any], domain: Domain) -> Rock:
    values = _parse_simple(Rock, raw, "rock", extra=("zones",))
    zones_raw = raw.get("zones", [])
    if not isinstance(zones_raw, (list, tuple)):
        raise _fail("rock.zones", f"expected a list of tables [[rock.zones]], got {_describe(zones_raw)}")
    zones = []
    for i, z in enumerate(zones_raw):
        where = f"rock.zones[{i}]"
        if not isinstance(z, Mapping):
            raise _fail(where, f"expected a table with box and properties, got {_describe(z)}")
        if "box" not in z:
            raise _fail(f"{where}.box", "missing: a zone needs box = [xmin, ymin, xmax, ymax]")
        zone = RockZone(**_parse_simple(RockZone, z, where))
        if not any(k in z for k in ZONE_PROPERTIES):
            raise _fail(where, f"sets none of {', '.join(ZONE_PROPERTIES)}")
        x0, y0, x1, y1 = zone.box
        if x0 >= x1 or y0 >= y1:
            raise _fail(f"{where}.box", f"expected [xmin, ymin, xmax, ymax] with xmin < xmax and "
                                        f"ymin < ymax, got {list(zone.box)}")
        if x1 < domain.xmin or x0 > domain.xmax or y1 < domain.ymin or y0 > domain.ymax:
            raise _fail(f"{where}.box", f"{list(zone.box)} does not meet domain.box {list(domain.box)}")
        zones.append(zone)
    return Rock(**values, zones=tuple(zones))


def _parse_simulation(raw: Mapping[str, Any], domain: Domain) -> Simulation:
    values = _parse_simple(Simulation, raw, "simulation", extra=("injection",))
    sim = Simulation(**values)
    if sim.time_step > sim.end_time:
        raise _fail("simulation.time_step", f"time_step ({sim.time_step:g} s) exceeds "
                                            f"end_time ({sim.end_time:g} s)")
    if "injection" not in raw:
        return sim
    inj = raw["injection"]
    where = "simulation.injection"
    if not isinstance(inj, Mapping):
        raise _fail(where, f"expected a table {{ point = [x, y], rate = q }}, got {_describe(inj)}")
    _check_keys(inj, ["point", "fracture_cell", "rate", "temperature", "length"], where)
    if ("point" in inj) == ("fracture_cell" in inj):
        raise _fail(where, "give exactly one of injection.point or injection.fracture_cell")
    point = cell = None
    if "point" in inj:
        point = _vector(2)(inj["point"], f"{where}.point")
        if not domain.contains(point):
            raise _fail(f"{where}.point", f"point {list(point)} lies outside domain.box {list(domain.box)}")
    else:
        cell = _integer(ge=0)(inj["fracture_cell"], f"{where}.fracture_cell")
    rate = _as_float(inj["rate"], f"{where}.rate") if "rate" in inj else Injection.rate
    temp = None
    if "temperature" in inj:
        temp = _as_float(inj["temperature"], f"{where}.temperature")
        if not temp > 0:
            raise _fail(f"{where}.temperature", f"a temperature is in kelvin and positive, got {inj['temperature']!r}")
    length = _number(ge=0)(inj["length"], f"{where}.length") if "length" in inj else 0.0
    if length and point is None:
        raise _fail(f"{where}.length", "a source length needs injection.point (not fracture_cell)")
    return dataclasses.replace(sim, injection=Injection(point, cell, rate, temp, length))  # type: ignore[arg-type]


def _parse_ensemble(raw: Mapping[str, Any], fracture: Fracture, initialization: Initialization) -> Any:
    """The ``[ensemble]`` table, validated by :func:`refstate_dfm.ensemble.spec.parse_ensemble`
    with the scene's numeric keys, fracture groups, schedule and whether it has a forward run."""
    from .ensemble.spec import parse_ensemble  # lazy: the ensemble package builds on this module
    from .initialization.fixed_point import SCHEDULABLE

    numeric = _schedulable_keys()
    return parse_ensemble(raw["ensemble"], keys=numeric, fracture_groups=len(fracture.groups),
                          schedulable={k: numeric[k] for k in SCHEDULABLE if k in numeric},
                          schedule=initialization.schedule, has_simulation="simulation" in raw)


def _build(raw: Mapping[str, Any], *, base_dir: Path, path: Path | None) -> Scene:
    if not isinstance(raw, Mapping):
        raise SceneError(f"a scene must be a table of tables, got {_describe(raw)}")
    extra_tables = effect_tables()
    allowed = [*TABLES, *extra_tables, "ensemble"]
    for name in raw:
        if name not in allowed:
            raise _fail(name, f"unknown table [{name}]{_suggest(name, allowed)} "
                              f"(allowed: {', '.join(allowed)})")
    domain = _parse_domain(_table(raw, "domain"))
    fractures = _parse_fractures(_table(raw, "fractures"), base_dir)
    mesh = Mesh(**_parse_simple(Mesh, _table(raw, "mesh"), "mesh"))
    if mesh.h_far < mesh.h_fracture:
        raise _fail("mesh.h_far", f"h_far ({mesh.h_far:g}) must be >= h_fracture ({mesh.h_fracture:g})")
    effects = _parse_effects(_table(raw, "effects"), fractures.has_fractures)
    check_effects(effects, fractures.has_fractures)
    simple = {name: TABLES[name](**_parse_simple(TABLES[name], _table(raw, name), name))
              for name in ("fluid", "loads", "solver")}
    simple["fracture"] = _parse_fracture(_table(raw, "fracture"))
    simple["rock"] = _parse_rock(_table(raw, "rock"), domain)
    boundary = _parse_boundary(_table(raw, "boundary"))
    initialization = _parse_initialization(_table(raw, "initialization"))
    return Scene(
        domain=domain,
        fractures=fractures,
        mesh=mesh,
        effects=effects,
        boundary=boundary,
        initialization=initialization,
        simulation=_parse_simulation(_table(raw, "simulation"), domain) if "simulation" in raw else None,
        extensions={name: _parse_table(cls, _table(raw, name), name) for name, cls in extra_tables.items()},
        ensemble=_parse_ensemble(raw, simple["fracture"], initialization) if "ensemble" in raw else None,
        path=path,
        _raw=copy.deepcopy(dict(raw)),
        _base_dir=base_dir,
        **simple,
    )


# --------------------------------------------------------------------------------------------
# overrides
# --------------------------------------------------------------------------------------------
def parse_override(text: str) -> tuple[str, Any]:
    """Parse ``"key=value"`` (``--set``) into ``(dotted key, value)``.

    The value is read as a TOML literal (numbers, booleans, strings, lists, inline tables); a
    bare word that is not valid TOML is taken as a string (``boundary.flow=no_flow``).
    """
    key, sep, value = text.partition("=")
    key = key.strip()
    if not sep or not key:
        raise SceneError(f"override {text!r}: expected key=value, e.g. fracture.friction=0.3")
    value = value.strip()
    try:
        return key, tomllib.loads(f"v = {value}")["v"]
    except tomllib.TOMLDecodeError:
        if value and all(c.isalnum() or c in "_-./" for c in value):
            return key, value
        raise SceneError(f"override {key}: cannot parse value {value!r} (use TOML syntax, "
                         f"e.g. 1.0, true, \"text\", [1, 2])", key=key) from None


def parse_overrides(items: Iterable[str]) -> dict[str, Any]:
    """Parse several ``key=value`` strings; later ones win."""
    return dict(parse_override(item) for item in items)


def _apply_overrides(raw: Mapping[str, Any], overrides: Mapping[str, Any]) -> dict[str, Any]:
    out = copy.deepcopy(dict(raw))
    for key, value in overrides.items():
        parts = key.split(".")
        if len(parts) < 2 or not all(parts):
            raise SceneError(f"override {key!r}: expected a dotted key table.key, "
                             f"e.g. mesh.h_fracture", key=key)
        allowed = [*TABLES, *effect_tables(), "ensemble"]
        if parts[0] not in allowed:
            raise SceneError(f"override {key}: unknown table {parts[0]!r}{_suggest(parts[0], allowed)}",
                             key=key)
        if parts[0] == "initialization" and parts[1] == "schedule" and len(parts) > 2:
            parts = [*parts[:2], ".".join(parts[2:])]  # schedule keys contain dots
        if parts[0] == "ensemble" and parts[1] in ("parameters", "paths") and len(parts) > 2:
            parts = [*parts[:2], ".".join(parts[2:])]  # parameter keys contain dots
        node = out
        for i, part in enumerate(parts[:-1]):
            child = node.setdefault(part, {})
            if not isinstance(child, dict):
                where = ".".join(parts[: i + 1])
                raise SceneError(f"override {key}: {where} is a value, not a table", key=key)
            node = child
        if parts[0] == "fractures" and parts[-1] in ("file", "segments"):
            node.pop("segments" if parts[-1] == "file" else "file", None)  # replace the source
        node[parts[-1]] = value
    return out


def _with_source(error: SceneError, source: str | None, overridden: Iterable[str]) -> SceneError:
    msg = str(error)
    key = error.key or ""
    if any(key == k or key.startswith(k + ".") or k.startswith(key + ".") for k in overridden if key):
        msg += " (set by an override)"
    if source and not msg.startswith("override "):
        msg = f"{source}: {msg}"
    return SceneError(msg, key=error.key)


def _load(raw: Mapping[str, Any], overrides: Mapping[str, Any] | None, *, base_dir: Path,
          path: Path | None, source: str | None) -> Scene:
    overrides = dict(overrides or {})
    try:
        from .presets import apply_preset  # [mesh] preset / --preset: fills keys not set explicitly

        return _build(apply_preset(_apply_overrides(raw, overrides), raw, overrides), base_dir=base_dir, path=path)
    except SceneError as e:
        raise _with_source(e, source, overrides) from None


# --------------------------------------------------------------------------------------------
# public entry points
# --------------------------------------------------------------------------------------------
def load_scene(path: str | os.PathLike[str], overrides: Mapping[str, Any] | None = None) -> Scene:
    """Load and validate a scene file; ``overrides`` maps dotted keys to values.

    Raises :class:`FileNotFoundError` for a missing scene file and :class:`SceneError` for
    invalid content; a Salt Cove fracture file that is not next to the scene is fetched by
    :func:`refstate_dfm.data.salt_cove` (which may raise :class:`~refstate_dfm.data.DataError`).
    """
    p = Path(path).expanduser()
    if not p.is_file():
        raise FileNotFoundError(f"scene file not found: {p}")
    try:
        raw = tomllib.loads(p.read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as e:
        raise SceneError(f"{p}: invalid TOML: {e}") from None
    except UnicodeDecodeError as e:
        raise SceneError(f"{p}: not a UTF-8 text file ({e.reason})") from None
    return _load(raw, overrides, base_dir=p.resolve().parent, path=p.resolve(), source=str(p))


def load_scene_text(text: str, base_dir: str | os.PathLike[str] | None = None,
                    overrides: Mapping[str, Any] | None = None) -> Scene:
    """Load a scene from TOML text; relative fracture files are resolved against ``base_dir``
    (default: the working directory)."""
    try:
        raw = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise SceneError(f"invalid TOML: {e}") from None
    base = Path(base_dir) if base_dir is not None else Path.cwd()
    return _load(raw, overrides, base_dir=base.resolve(), path=None, source=None)


def scene_from_dict(d: Mapping[str, Any], base_dir: str | os.PathLike[str] | None = None,
                    overrides: Mapping[str, Any] | None = None) -> Scene:
    """Build a scene from nested tables (as TOML would give them), e.g. ``Scene.to_dict()``."""
    base = Path(base_dir) if base_dir is not None else Path.cwd()
    return _load(d, overrides, base_dir=base.resolve(), path=None, source=None)


def with_overrides(scene: Scene, overrides: Mapping[str, Any]) -> Scene:
    """A new scene: ``scene``'s source tables with dotted-key ``overrides`` applied and validated."""
    raw = scene._raw if scene._raw is not None else scene.to_dict()
    base = scene._base_dir or (scene.path.parent if scene.path else Path.cwd())
    source = str(scene.path) if scene.path else None
    return _load(raw, overrides, base_dir=base, path=scene.path, source=source)
