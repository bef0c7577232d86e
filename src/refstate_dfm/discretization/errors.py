"""Errors raised by the discretizations (bad coefficients, boundary conditions, local systems)."""
from __future__ import annotations

import numpy as np

from ..errors import InputError


class DiscretizationError(InputError):
    """A discretization cannot be built from the given data (names the offending items)."""


class BoundaryConditionError(DiscretizationError):
    """Boundary-condition data is incomplete or inconsistent with the grid."""


def format_ids(ids: np.ndarray, limit: int = 20) -> str:
    """``[3, 7, 12]`` or ``[3, 7, ..., 12] (+n more)``: a short list of ids for messages."""
    ids = np.asarray(ids).ravel()
    head = ids[:limit].tolist()
    return f"{head}" + (f" ... (+{ids.size - limit} more)" if ids.size > limit else "")
