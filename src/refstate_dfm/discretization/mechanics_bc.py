"""Boundary conditions for the displacement (MPSA): per face, per component, in a face basis.

Every boundary face ``f`` (``grid.boundary_faces``, which includes fracture walls after
splitting) carries an orthonormal basis ``basis[f]`` whose *rows* are the directions
``e_0, e_1`` (default: the global axes ``e_x, e_y``), and a type per component ``k``:

* Dirichlet: ``u(x_f) . e_k = value[f, k]`` (displacement at the face midpoint);
* Neumann: ``F_f . e_k = value[f, k]`` where ``F_f`` is the force exerted on the face *from
  outside the domain*, i.e. the traction ``sigma . n_out`` integrated over the face (units
  N/m in 2D, per unit depth). With Biot coupling this is the *total* traction.

Rollers on any (inclined) face are ``basis = (n_hat, t_hat)`` with the types (Dirichlet,
Neumann): ``value = (u_n, F_t)``, usually ``(0, 0)``. ``t_hat`` is ``n_hat`` rotated by +90
degrees. Fracture walls are Dirichlet in both global components; their data is the interface
(mortar) displacement.

The data vector used by the discretization matrices is ``values.ravel()``, i.e. interleaved
``bc[2 f + k]``, always *in the face basis*. Values on interior faces are ignored.

:func:`resolve_vector_bc` also accepts any object with the same fields.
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


def _mask(grid: Grid, faces) -> np.ndarray:
    """Face ids or a boolean face mask -> boolean mask."""
    f = np.asarray(faces)
    if f.dtype == bool:
        if f.shape != (grid.num_faces,):
            raise BoundaryConditionError(
                f"face mask must have shape ({grid.num_faces},), got {f.shape}")
        return f.copy()
    m = np.zeros(grid.num_faces, dtype=bool)
    f = f.astype(np.int64).ravel()
    bad = f[(f < 0) | (f >= grid.num_faces)]
    if bad.size:
        raise BoundaryConditionError(f"face ids out of range: {format_ids(bad)}")
    m[f] = True
    return m


def normal_tangent_basis(grid: Grid, faces=None) -> np.ndarray:
    """(Nf, 2, 2) basis with rows ``(n_hat, t_hat)`` on ``faces`` (all if None), identity elsewhere.

    ``n_hat`` is the unit face normal (outward on boundary faces), ``t_hat = (-n_y, n_x)``.
    """
    basis = np.tile(np.eye(2), (grid.num_faces, 1, 1))
    sel = np.ones(grid.num_faces, dtype=bool) if faces is None else _mask(grid, faces)
    n = grid.face_normals[sel] / grid.face_areas[sel, None]
    basis[sel, 0] = n
    basis[sel, 1] = np.column_stack([-n[:, 1], n[:, 0]])
    return basis


@dataclass(frozen=True, eq=False)
class VectorBC:
    """Per-component Dirichlet/Neumann data for the displacement; see the module docstring.

    ``dirichlet`` (Nf, 2) bool; ``neumann`` (Nf, 2) bool or None (None: every boundary
    component that is not Dirichlet is Neumann; given: each boundary component must be in
    exactly one mask); ``values`` (Nf, 2) in the face basis (zeros if None); ``basis``
    (Nf, 2, 2) orthonormal rows per face, or None for the global axes.
    """

    dirichlet: np.ndarray
    values: np.ndarray | None = None
    neumann: np.ndarray | None = None
    basis: np.ndarray | None = None

    def __post_init__(self) -> None:
        d = np.asarray(self.dirichlet)
        if d.ndim != 2 or d.shape[1] != 2 or d.dtype != bool:
            raise BoundaryConditionError(
                f"VectorBC.dirichlet must be a (faces, 2) boolean mask, got dtype {d.dtype} "
                f"and shape {d.shape}")
        nf = d.shape[0]
        object.__setattr__(self, "dirichlet", _readonly(d))
        if self.neumann is not None:
            n = np.asarray(self.neumann)
            if n.shape != d.shape or n.dtype != bool:
                raise BoundaryConditionError(
                    f"VectorBC.neumann must be a boolean mask of shape {d.shape}, got dtype "
                    f"{n.dtype} and shape {n.shape}")
            object.__setattr__(self, "neumann", _readonly(n))
        v = np.zeros(d.shape) if self.values is None else np.asarray(self.values, dtype=float)
        if v.shape == (2 * nf,):
            v = v.reshape(nf, 2)
        if v.shape != d.shape:
            raise BoundaryConditionError(
                f"VectorBC.values must have shape {d.shape} (or {(2 * nf,)}), got {v.shape}")
        if not np.all(np.isfinite(v)):
            bad = np.flatnonzero(~np.all(np.isfinite(v), axis=1))
            raise BoundaryConditionError(f"VectorBC.values are not finite on faces {format_ids(bad)}")
        object.__setattr__(self, "values", _readonly(v))
        if self.basis is not None:
            b = np.asarray(self.basis, dtype=float)
            if b.shape != (nf, 2, 2):
                raise BoundaryConditionError(
                    f"VectorBC.basis must have shape {(nf, 2, 2)}, got {b.shape}")
            _check_orthonormal(b)
            object.__setattr__(self, "basis", _readonly(b))

    # ------------------------------------------------------------------ constructors
    @classmethod
    def all_dirichlet(cls, grid: Grid, values=0.0) -> VectorBC:
        """Both components Dirichlet on every boundary face (global axes)."""
        bnd = grid.boundary_faces
        return cls(dirichlet=np.column_stack([bnd, bnd]), neumann=np.zeros((grid.num_faces, 2), bool),
                   values=np.broadcast_to(np.asarray(values, dtype=float), (grid.num_faces, 2)))

    @classmethod
    def all_neumann(cls, grid: Grid, values=0.0) -> VectorBC:
        """Both components Neumann on every boundary face (global axes); default traction-free."""
        bnd = grid.boundary_faces
        return cls(dirichlet=np.zeros((grid.num_faces, 2), bool), neumann=np.column_stack([bnd, bnd]),
                   values=np.broadcast_to(np.asarray(values, dtype=float), (grid.num_faces, 2)))

    @classmethod
    def from_faces(cls, grid: Grid, *, dirichlet=(), neumann=(), rollers=(),
                   dirichlet_x=(), dirichlet_y=(), values=None) -> VectorBC:
        """Types per face group; every boundary face must be covered exactly once.

        ``dirichlet`` / ``neumann``: both global components; ``rollers``: normal Dirichlet and
        tangential Neumann in the (n_hat, t_hat) basis; ``dirichlet_x`` / ``dirichlet_y``: that
        global component Dirichlet, the other Neumann. Groups are face ids or boolean masks.
        """
        nf = grid.num_faces
        groups = {name: _mask(grid, faces) for name, faces in
                  (("dirichlet", dirichlet), ("neumann", neumann), ("rollers", rollers),
                   ("dirichlet_x", dirichlet_x), ("dirichlet_y", dirichlet_y))}
        count = sum(m.astype(int) for m in groups.values())
        bnd = grid.boundary_faces
        over = np.flatnonzero(count > 1)
        if over.size:
            raise BoundaryConditionError(f"faces given more than one boundary condition: {format_ids(over)}")
        interior = np.flatnonzero((count > 0) & ~bnd)
        if interior.size:
            raise BoundaryConditionError(
                f"boundary conditions given on interior faces: {format_ids(interior)}")
        d = np.zeros((nf, 2), bool)
        n = np.zeros((nf, 2), bool)
        d[groups["dirichlet"]] = True
        n[groups["neumann"]] = True
        d[groups["rollers"], 0] = True
        n[groups["rollers"], 1] = True
        d[groups["dirichlet_x"], 0] = True
        n[groups["dirichlet_x"], 1] = True
        d[groups["dirichlet_y"], 1] = True
        n[groups["dirichlet_y"], 0] = True
        basis = normal_tangent_basis(grid, groups["rollers"]) if groups["rollers"].any() else None
        bc = cls(dirichlet=d, neumann=n, basis=basis,
                 values=None if values is None else np.broadcast_to(np.asarray(values, float), (nf, 2)))
        bc.face_types(grid)
        return bc

    def with_values(self, values) -> VectorBC:
        """The same types and basis with new data ((Nf, 2) or interleaved (2 Nf,))."""
        return replace(self, values=values)

    # ------------------------------------------------------------------ queries
    @property
    def num_faces(self) -> int:
        return self.dirichlet.shape[0]

    @property
    def vector(self) -> np.ndarray:
        """Interleaved data ``bc[2 f + k]`` (face basis)."""
        return self.values.ravel()

    def full_basis(self) -> np.ndarray:
        return np.tile(np.eye(2), (self.num_faces, 1, 1)) if self.basis is None else self.basis

    def face_types(self, grid: Grid) -> tuple[np.ndarray, np.ndarray]:
        """Validated ``(dirichlet, neumann)`` (Nf, 2) masks restricted to boundary faces."""
        return _face_types(self, grid)


def _check_orthonormal(b: np.ndarray) -> None:
    err = np.abs(np.einsum("fij,fkj->fik", b, b) - np.eye(b.shape[1])).max(axis=(1, 2))
    bad = np.flatnonzero(~(err < 1e-10))
    if bad.size:
        raise BoundaryConditionError(f"boundary-condition basis is not orthonormal on faces {format_ids(bad)}")


def _face_types(bc, grid: Grid) -> tuple[np.ndarray, np.ndarray]:
    if bc.dirichlet.shape[0] != grid.num_faces:
        raise BoundaryConditionError(
            f"boundary condition has {bc.dirichlet.shape[0]} faces but the grid has {grid.num_faces}")
    bnd = grid.boundary_faces[:, None]
    d = np.asarray(bc.dirichlet) & bnd
    if bc.neumann is None:
        return d, bnd & ~d
    n = np.asarray(bc.neumann) & bnd
    missing = np.flatnonzero(np.any(bnd & ~d & ~n, axis=1))
    if missing.size:
        raise BoundaryConditionError(
            f"boundary faces without a boundary condition type (some component): {format_ids(missing)}")
    both = np.flatnonzero(np.any(d & n, axis=1))
    if both.size:
        raise BoundaryConditionError(
            f"boundary faces marked both Dirichlet and Neumann: {format_ids(both)}")
    return d, n


def resolve_vector_bc(bc, grid: Grid) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(dirichlet, neumann, basis)`` for the boundary faces, validated.

    Accepts this module's :class:`VectorBC` or any object with the same fields (``dirichlet``,
    ``neumann``, ``basis``).
    """
    if bc is None:
        raise BoundaryConditionError("mechanics needs a boundary condition (VectorBC); got None")
    for name in ("dirichlet", "neumann", "basis"):
        if not hasattr(bc, name):
            raise BoundaryConditionError(f"boundary condition object lacks the field {name!r}")
    dm = np.asarray(bc.dirichlet)
    if dm.ndim != 2 or dm.shape[1] != 2:
        raise BoundaryConditionError(f"mechanics BC needs (faces, 2) masks, got shape {dm.shape}")
    d, n = _face_types(bc, grid)
    if bc.basis is None:
        basis = np.tile(np.eye(2), (grid.num_faces, 1, 1))
    else:
        basis = np.asarray(bc.basis, dtype=float)
        if basis.shape != (grid.num_faces, 2, 2):
            raise BoundaryConditionError(
                f"boundary-condition basis must have shape {(grid.num_faces, 2, 2)}, got {basis.shape}")
        _check_orthonormal(basis[grid.boundary_faces])
    return d, n, basis
