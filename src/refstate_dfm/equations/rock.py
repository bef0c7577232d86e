"""Matrix properties per cell: the [rock] values, overridden in the boxes of ``[[rock.zones]]``."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..scene import ZONE_PROPERTIES, Rock


@dataclass(frozen=True)
class RockFields:
    """Per-cell shear modulus, Lame lambda (Pa), isotropic permeability (m^2), porosity (phi0, or
    phi_ref with a stress-based reference porosity law) and Biot coefficient."""

    shear_modulus: np.ndarray
    lame_lambda: np.ndarray
    permeability: np.ndarray
    porosity: np.ndarray
    biot_alpha: np.ndarray

    @property
    def drained_bulk_modulus(self) -> np.ndarray:
        """Plane-strain K_dr = lambda + mu per cell."""
        return self.lame_lambda + self.shear_modulus

    @property
    def bulk_modulus(self) -> np.ndarray:
        """The rock's (3D) drained bulk modulus lambda + 2 mu / 3 per cell: the thermal stress of a
        rock in plane strain (constrained in z) is -beta_s (lambda + 2 mu / 3) dT in the plane."""
        return self.lame_lambda + 2.0 * self.shear_modulus / 3.0

    @property
    def heterogeneous(self) -> bool:
        return any(np.ptp(getattr(self, k)) > 0 for k in ZONE_PROPERTIES)


def rock_fields(rock: Rock, cell_centers: np.ndarray) -> RockFields:
    """Cell values of the zone properties; a cell takes the last zone containing its centre."""
    n = cell_centers.shape[0]
    values = {k: np.full(n, float(getattr(rock, k))) for k in ZONE_PROPERTIES}
    for zone in rock.zones:
        inside = zone.contains(cell_centers[:, :2])
        for k in ZONE_PROPERTIES:
            v = getattr(zone, k)
            if v is not None:
                values[k][inside] = v
    return RockFields(**values)
