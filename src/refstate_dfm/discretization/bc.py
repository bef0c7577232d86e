"""Boundary-condition containers shared by the flow and mechanics discretizations.

A boundary condition fixes a *type* per boundary face (what the discretization matrices
depend on) and carries default *values* (the data ``bc_values`` multiplied by ``bound_flux`` /
``bound_stress``; the values may be replaced at every evaluation without re-discretizing).

Semantics of the values (faces are oriented by ``grid.face_normals``; on a boundary face the
normal points *out of* the domain, see :mod:`refstate_dfm.grids.grid`):

* Dirichlet: the value of the primary variable at the face (pressure; displacement component).
* Neumann: the face-*integrated* normal quantity in the direction of the face normal, i.e. the
  outflow (flow: volumetric flux out of the domain; for a fracture wall face this is exactly the
  interface flux ``v_m``, positive from the matrix into the fracture) or the force on the face.

Interior faces are ignored. Every boundary face must have exactly one type; when only the
Dirichlet mask is given, every other boundary face is Neumann.
"""
from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from ..grids.grid import Grid
from .errors import BoundaryConditionError, format_ids


def _readonly(a: np.ndarray) -> np.ndarray:
    a = np.array(a, copy=True)
    a.setflags(write=False)
    return a


@dataclass(frozen=True, eq=False)
class ScalarBC:
    """Dirichlet or Neumann per boundary face for a scalar unknown (pressure).

    ``dirichlet`` (Nf,) bool: Dirichlet faces. ``neumann`` (Nf,) bool, optional: Neumann faces;
    when omitted, every boundary face that is not Dirichlet is Neumann. When given, each
    boundary face must be in exactly one of the two masks (checked by :meth:`face_types`).
    ``values`` (Nf,): default data (pressure on Dirichlet faces, outward face-integrated flux
    on Neumann faces); zeros when omitted.
    """

    dirichlet: np.ndarray
    values: np.ndarray | None = None
    neumann: np.ndarray | None = None

    def __post_init__(self) -> None:
        d = np.asarray(self.dirichlet)
        if d.ndim != 1 or d.dtype != bool:
            raise BoundaryConditionError(
                f"ScalarBC.dirichlet must be a 1D boolean mask over faces, got dtype {d.dtype} "
                f"and shape {d.shape}")
        nf = d.shape[0]
        object.__setattr__(self, "dirichlet", _readonly(d))
        if self.neumann is not None:
            n = np.asarray(self.neumann)
            if n.shape != (nf,) or n.dtype != bool:
                raise BoundaryConditionError(
                    f"ScalarBC.neumann must be a boolean mask of shape ({nf},), got dtype "
                    f"{n.dtype} and shape {n.shape}")
            object.__setattr__(self, "neumann", _readonly(n))
        v = np.zeros(nf) if self.values is None else np.asarray(self.values, dtype=float)
        if v.shape != (nf,):
            raise BoundaryConditionError(f"ScalarBC.values must have shape ({nf},), got {v.shape}")
        if not np.all(np.isfinite(v)):
            raise BoundaryConditionError(
                f"ScalarBC.values are not finite on faces {format_ids(np.flatnonzero(~np.isfinite(v)))}")
        object.__setattr__(self, "values", _readonly(v))

    # ------------------------------------------------------------------ constructors
    @classmethod
    def all_dirichlet(cls, grid: Grid, values: np.ndarray | float = 0.0) -> ScalarBC:
        """Dirichlet on every boundary face."""
        return cls(dirichlet=grid.boundary_faces.copy(),
                   values=np.broadcast_to(np.asarray(values, dtype=float), (grid.num_faces,)))

    @classmethod
    def all_neumann(cls, grid: Grid, values: np.ndarray | float = 0.0) -> ScalarBC:
        """Neumann on every boundary face (default: no flow)."""
        return cls(dirichlet=np.zeros(grid.num_faces, dtype=bool),
                   values=np.broadcast_to(np.asarray(values, dtype=float), (grid.num_faces,)))

    @classmethod
    def from_faces(cls, grid: Grid, dirichlet_faces=(), neumann_faces=None,
                   values: np.ndarray | float = 0.0) -> ScalarBC:
        """From face id lists; with ``neumann_faces`` given, types are checked to be complete."""
        d = np.zeros(grid.num_faces, dtype=bool)
        d[np.asarray(dirichlet_faces, dtype=np.int64)] = True
        n = None
        if neumann_faces is not None:
            n = np.zeros(grid.num_faces, dtype=bool)
            n[np.asarray(neumann_faces, dtype=np.int64)] = True
        bc = cls(dirichlet=d, neumann=n,
                 values=np.broadcast_to(np.asarray(values, dtype=float), (grid.num_faces,)))
        bc.face_types(grid)
        return bc

    def with_values(self, values: np.ndarray) -> ScalarBC:
        """The same types with new data."""
        return replace(self, values=values)

    # ------------------------------------------------------------------ queries
    @property
    def num_faces(self) -> int:
        return self.dirichlet.shape[0]

    def face_types(self, grid: Grid) -> tuple[np.ndarray, np.ndarray]:
        """``(dirichlet, neumann)`` masks restricted to the boundary faces of ``grid``.

        Raises :class:`BoundaryConditionError` when the masks do not match the grid, when a
        boundary face has no type, or when one has both.
        """
        if self.num_faces != grid.num_faces:
            raise BoundaryConditionError(
                f"boundary condition has {self.num_faces} faces but the grid has {grid.num_faces}")
        bnd = grid.boundary_faces
        d = self.dirichlet & bnd
        if self.neumann is None:
            return d, bnd & ~d
        n = self.neumann & bnd
        missing = np.flatnonzero(bnd & ~d & ~n)
        if missing.size:
            raise BoundaryConditionError(
                f"boundary faces without a boundary condition type: {format_ids(missing)}")
        both = np.flatnonzero(d & n)
        if both.size:
            raise BoundaryConditionError(
                f"boundary faces marked both Dirichlet and Neumann: {format_ids(both)}")
        return d, n
