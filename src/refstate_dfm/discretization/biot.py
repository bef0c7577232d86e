"""Biot poroelasticity from the MPSA local solves (Nordbotten 2016, SINUM 54(2)).

One call, :func:`biot`, solves the local MPSA systems once and returns both the mechanics
operators and the coupling operators (the local inverse is reused: pressure enters the local
right-hand sides through the jumps of ``alpha p`` across subfaces and through the Neumann rows).

Sign conventions (tension positive; total stress ``sigma = C : eps(u) - alpha p I``):

* Total face traction, integrated over the face along ``grid.face_normals``::

      T = stress @ u + bound_stress @ bc_u + grad_p @ p

  ``grad_p`` holds the direct force ``-alpha_K p_K n_f |f|`` (from the face's side-0 cell)
  plus the traction induced by the pressure jumps through the local systems. On Neumann
  components the total traction is the data, so those rows of ``grad_p`` are zero.
* Volume-integrated divergence (``int_K alpha div u``) as it enters the mass balance::

      alpha_K * (div_u @ u + bound_div_u @ bc_u)_K + (stabilization @ p)_K

  ``div_u``/``bound_div_u`` are ``sum_v |K|/3 tr(G_{K,v})`` from the subcell gradients (no
  alpha); ``stabilization = diag(alpha) * d/dp sum_v |K|/3 tr(G_{K,v})`` is the part of the
  same discrete divergence that responds to pressure (the consistency term of Nordbotten 2016).
  It vanishes for a uniform pressure away from Neumann boundaries and acts like a pressure
  diffusion of size ~ alpha^2 h^2 / (lambda + 2 mu); it keeps the scheme stable for small
  time steps and low permeability.

Operators only: the fully discrete implicit-Euler system built from them (documented in
``docs/mechanics_discretization.md``) is a model, :class:`refstate_dfm.equations.linear_biot.LinearBiot`.
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np
import scipy.sparse as sps

from ..grids.grid import Grid
from .mpsa import MechanicsDiscretization, discretize_mpsa_biot

__all__ = ["BiotDiscretization", "biot"]


@dataclass(frozen=True, eq=False)
class BiotDiscretization:
    """MPSA mechanics plus the Biot coupling operators of one grid (see module docstring).

    Shapes (Nc cells, Nf faces): ``div_u`` (Nc x 2Nc), ``bound_div_u`` (Nc x 2Nf), ``grad_p``
    (2Nf x Nc), ``stabilization`` (Nc x Nc), ``bound_displacement_pressure`` (2Nf x Nc: the
    pressure part of the boundary-face displacement reconstruction).
    """

    mechanics: MechanicsDiscretization
    div_u: sps.csr_matrix
    bound_div_u: sps.csr_matrix
    grad_p: sps.csr_matrix
    stabilization: sps.csr_matrix
    bound_displacement_pressure: sps.csr_matrix
    alpha: np.ndarray

    # ------------------------------------------------------------------ delegation
    @property
    def grid(self) -> Grid:
        return self.mechanics.grid

    @property
    def stress(self) -> sps.csr_matrix:
        return self.mechanics.stress

    @property
    def bound_stress(self) -> sps.csr_matrix:
        return self.mechanics.bound_stress

    @cached_property
    def stress_cell_pressure(self) -> sps.csr_matrix:
        """(3Nc x Nc): pressure part of the cell total stress (recovered from face tractions)."""
        return (self.mechanics.stress_recovery @ self.grad_p).tocsr()

    # ------------------------------------------------------------------ evaluation
    def traction(self, u: np.ndarray, bc_u: np.ndarray, p: np.ndarray) -> np.ndarray:
        """Total face traction ``stress @ u + bound_stress @ bc_u + grad_p @ p`` (2Nf,)."""
        return self.mechanics.stress @ u + self.mechanics.bound_stress @ bc_u + self.grad_p @ p

    def alpha_div_u(self, u: np.ndarray, bc_u: np.ndarray, p: np.ndarray,
                    stabilization: bool = True) -> np.ndarray:
        """``int_K alpha div u`` per cell (Nc,), with or without the consistency term."""
        out = self.alpha * (self.div_u @ u + self.bound_div_u @ bc_u)
        return out + self.stabilization @ p if stabilization else out

    def cell_stress(self, u: np.ndarray, bc_u: np.ndarray, p: np.ndarray) -> np.ndarray:
        """Total cell stress (Nc, 3) as (xx, yy, xy)."""
        return self.mechanics.stress_recovery.dot(self.traction(u, bc_u, p)).reshape(-1, 3)

    def boundary_displacement(self, u: np.ndarray, bc_u: np.ndarray, p: np.ndarray) -> np.ndarray:
        """Displacement at boundary-face midpoints (Nf, 2); zero rows on interior faces."""
        m = self.mechanics
        return (m.bound_displacement_cell @ u + m.bound_displacement_face @ bc_u
                + self.bound_displacement_pressure @ p).reshape(-1, 2)


def biot(grid: Grid, stiffness, alpha, bc, *, eta: float = 1.0 / 3.0,
         topology=None, tip_width: float | None = None) -> BiotDiscretization:
    """MPSA-W mechanics and Biot coupling from one set of local solves.

    ``alpha``: Biot coefficient, scalar or (Nc,); ``stiffness`` and ``bc`` as in
    :func:`refstate_dfm.discretization.mpsa.mpsa` (also ``eta``, ``topology`` and ``tip_width``).
    """
    mech, parts = discretize_mpsa_biot(grid, stiffness, bc, alpha=alpha, eta=eta, topology=topology,
                                       tip_width=tip_width)
    a = np.broadcast_to(np.asarray(alpha, dtype=float), (grid.num_cells,)).copy()
    a.setflags(write=False)
    return BiotDiscretization(mechanics=mech, div_u=parts.div_u, bound_div_u=parts.bound_div_u,
                              grad_p=parts.grad_p, stabilization=parts.stabilization,
                              bound_displacement_pressure=parts.bound_displacement_pressure, alpha=a)
