"""Fourth-order stiffness tensors per cell, stored as (Nc, 4, 4) matrices (2D, plane strain).

Layout: a displacement gradient ``G[a, b] = d u_a / d x_b`` is flattened to ``g[2 a + b]`` and
a stress ``sigma[i, j]`` to ``s[2 i + j]``; the stiffness is the matrix ``C[c]`` with
``s = C[c] @ g``. Hooke's law ``sigma = C : eps(u)`` only sees the symmetric part of ``G``,
so a valid tensor has the minor symmetries (``sigma`` symmetric and independent of the
skew part of ``G``) and the major symmetry, and is positive definite on symmetric strains.

For the isotropic plane-strain law ``sigma = 2 mu eps + lam tr(eps) I`` this means
``mu > 0`` and ``lam + mu > 0`` (the 2D bulk modulus).

:meth:`Stiffness.split` returns the weak-symmetry split of MPSA-W (Keilegavlen & Nordbotten
2017): ``C = Cs + Ca`` where ``Ca`` holds only the coefficients that map ``G[j, i]`` to the
off-diagonal stress ``sigma[i, j]`` (``i != j``), i.e. the "transposed" part; for isotropic
``C`` that is ``mu G[j, i]`` in ``sigma[i, j]``.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .errors import DiscretizationError, format_ids

#: Flat index of (i, j) in the 2D layout.
_IDX = np.array([[0, 1], [2, 3]])


@dataclass(frozen=True, eq=False)
class Stiffness:
    """Per-cell stiffness ``values`` (Nc, 4, 4); see the module docstring for the layout."""

    values: np.ndarray

    def __post_init__(self) -> None:
        v = np.array(self.values, dtype=float, copy=True)
        if v.ndim != 3 or v.shape[1:] != (4, 4):
            raise DiscretizationError(f"stiffness values must have shape (cells, 4, 4), got {v.shape}")
        v.setflags(write=False)
        object.__setattr__(self, "values", v)

    @property
    def num_cells(self) -> int:
        return self.values.shape[0]

    # ------------------------------------------------------------------ validation
    def validate(self, num_cells: int | None = None, rtol: float = 1e-10) -> Stiffness:
        """Check shape, finiteness, symmetries and positive definiteness; name bad cells."""
        v = self.values
        if num_cells is not None and v.shape[0] != num_cells:
            raise DiscretizationError(
                f"stiffness is given for {v.shape[0]} cells but the grid has {num_cells}")
        bad = np.flatnonzero(~np.all(np.isfinite(v), axis=(1, 2)))
        if bad.size:
            raise DiscretizationError(f"stiffness is not finite in cells {format_ids(bad)}")
        scale = np.abs(v).max(axis=(1, 2))
        scale = np.where(scale > 0, scale, 1.0)
        tol = rtol * scale
        # Minor symmetries: rows (stress) xy == yx, and columns (gradient) xy == yx.
        asym = np.maximum(np.abs(v[:, 1, :] - v[:, 2, :]).max(axis=1),
                          np.abs(v[:, :, 1] - v[:, :, 2]).max(axis=1))
        # Major symmetry.
        asym = np.maximum(asym, np.abs(v - np.swapaxes(v, 1, 2)).max(axis=(1, 2)))
        bad = np.flatnonzero(asym > tol)
        if bad.size:
            raise DiscretizationError(
                f"stiffness lacks the major/minor symmetries in cells {format_ids(bad)}")
        eig = np.linalg.eigvalsh(self.voigt())
        bad = np.flatnonzero(~(eig[:, 0] > tol))
        if bad.size:
            raise DiscretizationError(
                f"stiffness is not positive definite in cells {format_ids(bad)} "
                f"(smallest eigenvalue {eig[bad[0], 0]:.3e})")
        return self

    # ------------------------------------------------------------------ representations
    def voigt(self) -> np.ndarray:
        """(Nc, 3, 3) matrix on (eps_xx, eps_yy, sqrt(2) eps_xy) (orthonormal Mandel basis)."""
        v = self.values
        r2 = np.sqrt(2.0)
        # basis tensors: E1 = e_x e_x, E2 = e_y e_y, E3 = (e_x e_y + e_y e_x)/sqrt(2)
        basis = np.zeros((3, 4))
        basis[0, 0] = 1.0
        basis[1, 3] = 1.0
        basis[2, 1] = basis[2, 2] = 1.0 / r2
        return np.einsum("ik,nkl,jl->nij", basis, v, basis)

    def split(self) -> tuple[np.ndarray, np.ndarray]:
        """``(Cs, Ca)``, each (Nc, 4, 4), with ``Cs + Ca = values`` (weak-symmetry split)."""
        ca = np.zeros_like(self.values)
        # sigma_xy <- G_yx and sigma_yx <- G_xy.
        ca[:, 1, 2] = self.values[:, 1, 2]
        ca[:, 2, 1] = self.values[:, 2, 1]
        return self.values - ca, ca


def isotropic_stiffness(mu, lam, num_cells: int | None = None) -> Stiffness:
    """Isotropic plane-strain stiffness from shear modulus ``mu`` and Lame ``lam`` per cell.

    ``mu`` and ``lam`` are scalars or arrays of length ``num_cells``. Raises
    :class:`DiscretizationError` naming the cells where ``mu <= 0`` or ``lam + mu <= 0`` (the
    tensor is then not positive definite on plane strains) or the data is not finite.
    """
    mu = np.asarray(mu, dtype=float)
    lam = np.asarray(lam, dtype=float)
    if num_cells is None:
        num_cells = int(max(mu.size, lam.size))
    try:
        mu = np.broadcast_to(mu, (num_cells,)).copy()
        lam = np.broadcast_to(lam, (num_cells,)).copy()
    except ValueError as e:
        raise DiscretizationError(
            f"mu and lam must be scalars or arrays of length {num_cells}: {e}") from None
    bad = np.flatnonzero(~(np.isfinite(mu) & np.isfinite(lam)))
    if bad.size:
        raise DiscretizationError(f"stiffness parameters are not finite in cells {format_ids(bad)}")
    bad = np.flatnonzero(~((mu > 0) & (lam + mu > 0)))
    if bad.size:
        raise DiscretizationError(
            "stiffness is not positive definite (need mu > 0 and lam + mu > 0) in cells "
            f"{format_ids(bad)}")
    v = np.zeros((num_cells, 4, 4))
    for i in range(2):
        for j in range(2):
            r = _IDX[i, j]
            # mu (G_ij + G_ji)
            v[:, r, _IDX[i, j]] += mu
            v[:, r, _IDX[j, i]] += mu
            if i == j:
                for k in range(2):
                    v[:, r, _IDX[k, k]] += lam
    return Stiffness(v)


def stress_from_gradient(stiffness: Stiffness, grad: np.ndarray) -> np.ndarray:
    """``sigma = C : G`` per cell; ``grad`` (Nc, 2, 2) -> (Nc, 2, 2)."""
    g = np.asarray(grad, dtype=float).reshape(-1, 4)
    return np.einsum("nij,nj->ni", stiffness.values, g).reshape(-1, 2, 2)
