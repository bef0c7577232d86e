"""The parameters of a model that a schedule may change between steps (the initializer's
homotopy, paper Remark 6), and the per-step data (sources, load factor, frozen contact branches)."""
from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from .contact import default_contact_constant

if TYPE_CHECKING:  # pragma: no cover
    from ..scene import Scene


@dataclass(frozen=True)
class Parameters:
    """Physical and numerical parameters that a schedule may change between steps."""

    friction: float
    dilation_angle: float
    residual_aperture: float
    normal_permeability: float
    reference_aperture: float
    biot_alpha: float
    porosity: float
    t_char: float
    c: float
    permeability: float = 0.0  # fracture permeability of the "constant" law (m^2)
    normal_stiffness: float = 1e11  # Barton-Bandis k_n0 (Pa/m)
    max_closure: float = 5e-4  # Barton-Bandis a_max (m)
    matrix_source: np.ndarray | None = None  # kg/s per matrix cell
    fracture_source: np.ndarray | None = None  # kg/s per fracture cell
    decouple_flow: bool = False  # first-guess step: mechanics sees p, the flow equations hold p
    held_pressure: dict | None = None  # pressures held when decoupled (default: the reference's)
    load_factor: float = 1.0  # scales the mechanical boundary data and body force (load ramping)
    contact_branch: np.ndarray | None = None  # per fracture cell: -1 free, else forced 0/1/2 (cycling guard)

    @classmethod
    def from_scene(cls, scene: Scene) -> Parameters:
        r, f, s = scene.rock, scene.fracture, scene.solver
        e = r.shear_modulus * (3 * r.lame_lambda + 2 * r.shear_modulus) / (r.lame_lambda + r.shear_modulus)
        box = scene.domain.box
        length = max(box[2] - box[0], box[3] - box[1])
        return cls(friction=f.friction, dilation_angle=f.dilation_angle, residual_aperture=f.residual_aperture,
                   normal_permeability=f.normal_permeability, reference_aperture=f.reference_aperture,
                   biot_alpha=r.biot_alpha, porosity=r.porosity, t_char=s.characteristic_traction,
                   c=default_contact_constant(e, length, s.characteristic_traction, s.contact_constant_scale),
                   permeability=f.permeability, normal_stiffness=f.normal_stiffness, max_closure=f.max_closure)


