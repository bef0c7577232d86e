"""The reference state X0 (paper Section 2: s0 = (u0, p0, sigma0, lambda0)).

``values`` holds X0 per unknown (``u``, ``u_m``, ``lambda``, ``p``, ``p_f``, ``v_m``; absent
unknowns are absent), ``bc_mechanics`` / ``bc_flow`` the boundary data that belong to it (so
laws that use boundary data, such as the discrete div u in the porosity, use increments of it).
Every unknown of the model is an increment dX over X0; ``sigma0`` is not stored: by linearity
of the discrete stress it is carried by (u0, u_m0, p0) and the boundary data (eq. (3b)).
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np


@dataclass(frozen=True, eq=False)
class ReferenceState:
    values: dict[str, np.ndarray]
    bc_mechanics: np.ndarray | None = None
    bc_flow: np.ndarray | None = None
    meta: dict = field(default_factory=dict)

    def get(self, name: str, size: int) -> np.ndarray:
        v = self.values.get(name)
        return np.zeros(size) if v is None else v

    def updated(self, increments: dict[str, np.ndarray], **changes) -> ReferenceState:
        """X0 + dX (paper Algorithm 1, line 3), keeping the boundary data unless changed."""
        vals = {k: self.values.get(k, 0.0) + v for k, v in increments.items()}
        return replace(self, values=vals, **changes)

    def copy(self) -> ReferenceState:
        return replace(self, values={k: v.copy() for k, v in self.values.items()})
