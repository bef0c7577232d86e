"""Linear Biot poroelasticity without fractures: a model of fixed matrices on given operators.

:class:`LinearBiot` assembles the fully discrete implicit-Euler system of linear Biot from the
operators of :func:`refstate_dfm.discretization.biot.biot` (MPSA-W stress, Biot coupling and its
consistency term) and a flow discretization (MPFA or TPFA), factorizes it once and steps it
(derivation in ``docs/mechanics_discretization.md``). It serves the poroelastic verification
cases (``tests/test_biot.py``: manufactured solutions; ``tests/test_poro_verification.py``:
Terzaghi, Mandel; ``verification/problems.py``: Mandel with stage timings), whose data are not a
scene's. The nonlinear mixed-dimensional model with fractures is :class:`refstate_dfm.model.Model`
(its ``poromechanics`` coupling uses the same discretization).

:class:`BiotStepper` is the former name (it lived in ``discretization/biot.py``) and stays an
alias of :class:`LinearBiot`.
"""
from __future__ import annotations

import numpy as np
import scipy.sparse as sps

from ..discretization.biot import BiotDiscretization
from ..discretization.errors import DiscretizationError
from ..solvers.linear import factorize

__all__ = ["LinearBiot", "BiotStepper", "assemble_biot_system"]


def _vec(x, n: int, name: str) -> np.ndarray:
    if x is None:
        return np.zeros(n)
    v = np.asarray(x, dtype=float).reshape(-1)
    if v.size != n:
        raise DiscretizationError(f"{name} must have {n} entries, got {v.size}")
    return v


class LinearBiot:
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


#: The former name of :class:`LinearBiot` (kept for compatibility).
BiotStepper = LinearBiot


def assemble_biot_system(disc: BiotDiscretization, flow, *, dt: float, storage=0.0,
                         stabilization: bool = True, u_prev=None, p_prev=None, bc_u=None,
                         bc_p=None, bc_u_prev=None, body_force=None, source=None,
                         vector_source=None) -> tuple[sps.csr_matrix, np.ndarray]:
    """``(matrix, rhs)`` of one implicit-Euler Biot step (see :class:`LinearBiot`)."""
    st = LinearBiot(disc, flow, dt=dt, storage=storage, stabilization=stabilization)
    nf = disc.grid.num_faces
    rhs = st.rhs(u_prev, p_prev, bc_u=np.zeros(2 * nf) if bc_u is None else bc_u,
                 bc_p=np.zeros(nf) if bc_p is None else bc_p, bc_u_prev=bc_u_prev,
                 body_force=body_force, source=source, vector_source=vector_source)
    return st.matrix, rhs
