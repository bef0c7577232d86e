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

:class:`BiotStepper` / :func:`assemble_biot_system` build the fully discrete implicit-Euler
system (documented in ``docs/mechanics_discretization.md``) used by the verification tests.
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np
import scipy.sparse as sps

from ..grids.grid import Grid
from ..solvers.linear import factorize
from .errors import DiscretizationError
from .mpsa import MechanicsDiscretization, discretize_mpsa_biot

__all__ = ["BiotDiscretization", "biot", "BiotStepper", "assemble_biot_system"]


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
         topology=None) -> BiotDiscretization:
    """MPSA-W mechanics and Biot coupling from one set of local solves.

    ``alpha``: Biot coefficient, scalar or (Nc,); ``stiffness`` and ``bc`` as in
    :func:`refstate_dfm.discretization.mpsa.mpsa` (also ``eta`` and ``topology``).
    """
    mech, parts = discretize_mpsa_biot(grid, stiffness, bc, alpha=alpha, eta=eta, topology=topology)
    a = np.broadcast_to(np.asarray(alpha, dtype=float), (grid.num_cells,)).copy()
    a.setflags(write=False)
    return BiotDiscretization(mechanics=mech, div_u=parts.div_u, bound_div_u=parts.bound_div_u,
                              grad_p=parts.grad_p, stabilization=parts.stabilization,
                              bound_displacement_pressure=parts.bound_displacement_pressure, alpha=a)


# ---------------------------------------------------------------------- fully discrete system
def _vec(x, n: int, name: str) -> np.ndarray:
    if x is None:
        return np.zeros(n)
    v = np.asarray(x, dtype=float).reshape(-1)
    if v.size != n:
        raise DiscretizationError(f"{name} must have {n} entries, got {v.size}")
    return v


class BiotStepper:
    """Implicit-Euler steps of linear Biot with MPSA-W + MPFA; the matrix is factorized once.

    Unknowns ``x = [u (2Nc, interleaved), p (Nc)]``. Per step (see the docs for the derivation):

    * momentum (2Nc rows): ``div2 (stress u + grad_p p) = -div2 bound_stress g_u - b``
    * mass (Nc rows), multiplied by ``dt``::

        alpha div_u u + (Stab + S|K|) p + dt div(flux p)
          = alpha div_u u_n + (Stab + S|K|) p_n - alpha bound_div_u (g_u - g_u_n)
            - dt div(bound_flux g_p + vector_source f) + dt Q

    ``b``: body force integrated per cell (2Nc,), ``Q``: fluid source integrated per cell
    (Nc,), ``S``: storage (1/M) per cell, ``flux``: the Darcy flux operator of ``flow`` (its
    permeability must already include the mobility 1/mu_f). ``stabilization=False`` drops
    ``Stab`` (for demonstrating why it is needed).
    """

    def __init__(self, disc: BiotDiscretization, flow, *, dt: float, storage=0.0,
                 stabilization: bool = True, backend: str = "auto"):
        grid = disc.grid
        nc = grid.num_cells
        if not dt > 0:
            raise DiscretizationError(f"time step must be positive, got {dt}")
        self.disc, self.flow, self.dt = disc, flow, float(dt)
        self.stabilization = bool(stabilization)
        self.storage = np.broadcast_to(np.asarray(storage, dtype=float), (nc,)).copy()
        self.div1 = grid.divergence()
        self.div2 = grid.divergence(dim=2)
        self.nc = nc
        a = sps.diags(disc.alpha)
        acc = sps.diags(self.storage * grid.cell_volumes)
        if self.stabilization:
            acc = acc + disc.stabilization
        self.accumulation = acc.tocsr()  # (Stab + S|K|)
        self.alpha_div = (a @ disc.div_u).tocsr()
        self.alpha_bound_div = (a @ disc.bound_div_u).tocsr()
        top = sps.hstack([self.div2 @ disc.stress, self.div2 @ disc.grad_p])
        bottom = sps.hstack([self.alpha_div, self.accumulation + self.dt * (self.div1 @ flow.flux)])
        self.matrix = sps.vstack([top, bottom]).tocsr()
        self.backend = backend
        self._lu = None

    def rhs(self, u_prev, p_prev, *, bc_u, bc_p, bc_u_prev=None, body_force=None, source=None,
            vector_source=None) -> np.ndarray:
        """Right-hand side of one step from the previous state and the new boundary data."""
        d, nc, nf = self.disc, self.nc, self.disc.grid.num_faces
        u_prev = _vec(u_prev, 2 * nc, "u_prev")
        p_prev = _vec(p_prev, nc, "p_prev")
        g = _vec(bc_u, 2 * nf, "bc_u")
        g_prev = g if bc_u_prev is None else _vec(bc_u_prev, 2 * nf, "bc_u_prev")
        gp = _vec(bc_p, nf, "bc_p")
        r_mom = -self.div2 @ (d.bound_stress @ g) - _vec(body_force, 2 * nc, "body_force")
        q_bnd = self.flow.bound_flux @ gp
        if vector_source is not None:
            q_bnd = q_bnd + self.flow.vector_source @ _vec(vector_source, 2 * nc, "vector_source")
        r_mass = (self.alpha_div @ u_prev + self.accumulation @ p_prev
                  - self.alpha_bound_div @ (g - g_prev)
                  - self.dt * (self.div1 @ q_bnd) + self.dt * _vec(source, nc, "source"))
        return np.concatenate([r_mom, r_mass])

    def solve(self, rhs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        if self._lu is None:
            self._lu = factorize(self.matrix, self.backend, equilibrate=True)  # entries over ~20 decades
        x = self._lu(rhs)
        return x[: 2 * self.nc], x[2 * self.nc:]

    def step(self, u_prev, p_prev, **data) -> tuple[np.ndarray, np.ndarray]:
        """One implicit-Euler step; ``data`` as in :meth:`rhs`. Returns ``(u, p)``."""
        return self.solve(self.rhs(u_prev, p_prev, **data))


def assemble_biot_system(disc: BiotDiscretization, flow, *, dt: float, storage=0.0,
                         stabilization: bool = True, u_prev=None, p_prev=None, bc_u=None,
                         bc_p=None, bc_u_prev=None, body_force=None, source=None,
                         vector_source=None) -> tuple[sps.csr_matrix, np.ndarray]:
    """``(matrix, rhs)`` of one implicit-Euler Biot step (see :class:`BiotStepper`)."""
    st = BiotStepper(disc, flow, dt=dt, storage=storage, stabilization=stabilization)
    nf = disc.grid.num_faces
    rhs = st.rhs(u_prev, p_prev, bc_u=np.zeros(2 * nf) if bc_u is None else bc_u,
                 bc_p=np.zeros(nf) if bc_p is None else bc_p, bc_u_prev=bc_u_prev,
                 body_force=body_force, source=source, vector_source=vector_source)
    return st.matrix, rhs
