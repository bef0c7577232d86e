"""Mixed-dimensional single-phase flow: mass balances and the interface flux law (eqs. (4a)–(4d)).

Pure residual functions over AdArrays (or numpy arrays), evaluated on operators built once by
:func:`build_flow_operators`. Unknowns: matrix pressure ``p`` (Nc), fracture pressure ``p_f``
(Nfc), interface flux ``v_m`` (Nm; volumetric Darcy flux from the matrix into the fracture,
integrated over the mortar cell, no mobility). Residuals are in kg/s (mass balances) and m²/s
per unit depth times permeability units (interface law, the same units as ``v_m``).

Fluxes, signs and upwinding
---------------------------
* Matrix Darcy flux ``q`` (Nf): face-integrated, along ``grid.face_normals`` (outward on
  boundary faces). Wall faces (fracture walls) are Neumann faces whose data is ``v_m``, so on a
  wall face ``q = v_m`` exactly; outer Neumann faces carry their data exactly.
* Fracture Darcy flux (per fracture face, :mod:`refstate_dfm.discretization.fracture_flow`):
  TPFA with transmissivity ``a_hydr · κ_f = a³/12`` per unit depth, harmonic between two cells,
  star–delta at intersections, optional Dirichlet ends on the outer boundary.
* Mass fluxes are ``(ρ/μ)_upw · q`` with :func:`upwind`: the mobility of the upstream side by
  the sign of the current Darcy flux. Interior faces: the two cells. Dirichlet faces (matrix
  and fracture ends): the cell on outflow, ``ρ(p_D)/μ`` on inflow. Outer Neumann faces: always
  the adjacent cell. Interface: the matrix cell if ``v_m ≥ 0``, else the fracture cell. The
  interface mass flux is computed once (:func:`interface_mass_flux`) and enters the matrix
  balance (through the wall face) and the fracture balance (sum over both sides) as the same
  numbers, so the exchange conserves mass exactly.

Gravity (decision, see ``docs/fracture_flow.md``)
-------------------------------------------------
``gravity_form="potential"`` (default): the Darcy law is written with the pressure potential
ψ(p) = ∫ dp/ρ (:func:`refstate_dfm.constitutive.fluid.pressure_potential`),
``−K(∇p − ρ g) = ρ · (−K ∇(ψ − g·x))``. The MPFA/TPFA operators are applied to ψ with the
*constant* vector source ``g``, and ``q = ρ_face · w`` with ``ρ_face`` the arithmetic mean of the
two cell densities (cell and boundary density on Dirichlet faces). On Neumann faces the data
``q_N`` enters the operators as ``q_N / ρ(p_K)`` (adjacent cell) and ``q = q_N`` exactly. The
trace is ``tr p = ψ⁻¹(tr ψ)``. Hydrostatic equilibrium ``ψ(p) − g·x = const`` is a piecewise-
linear ψ, reproduced exactly by MPFA and TPFA, so the discrete hydrostatic state has zero flux
to round-off for compressible fluids too. For an incompressible fluid ψ = (p − p_ref)/ρ_ref and
the scheme is exactly ``q = flux @ p + bound_flux @ data + vector_source @ (ρ g)``.

``gravity_form="cell"``: the literal form ``q = flux @ p + bound_flux @ data + vector_source @ f``
with ``f = ρ(p_K) g`` per cell (fracture: ``Φ_e = p + ρ_c g·(x_node − x_c)``). Exact hydrostatic
balance only for piecewise-constant density; with a compressible fluid the hydrostatic state
carries spurious fluxes of relative size ~ c ρ g h (measured in ``tests/test_fracture_flow.py``).

Interface flux law (eq. (4d)): ``v_m − |m| κ⊥ (2/a_hydr)(tr p − p_f) = 0`` *without* a gravity
term. In the discrete geometry the wall face and the fracture centre line coincide (the wall
face centre *is* the fracture cell centre), so hydrostatic equilibrium means ``tr p = p_f`` and
``v_m = 0`` to round-off. PorePy's ``+ ρ g·n`` term accounts for the half-aperture offset
between wall and centre line; here it would drive a spurious flux ``|m| κ⊥ ρ g·n`` through the
fracture in opposite directions on the two sides (a hydrostatic change of ``ρ g a/2`` ≈ 0.5 Pa
for a = 0.1 mm is far below the model's resolution anyway).
"""
from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
import scipy.sparse as sps

from ..ad import AdArray
from ..ad.array import AdLike
from ..constitutive.fluid import Fluid
from ..constitutive.fracture import permeability_cubic
from ..discretization.bc import ScalarBC
from ..discretization.errors import BoundaryConditionError
from ..discretization.fracture_flow import FractureFlowGeometry, face_fluxes, fracture_flow_geometry
from ..discretization.mpfa import FlowDiscretization, mpfa
from ..discretization.tpfa import tpfa
from ..errors import InputError
from ..grids.mdgrid import MixedDimensionalGrid
from .effects import FRACTURE, INTERFACE, MATRIX, Effect, Evaluation, Var, _register_builtin
from .patterns import jump_pattern, structural

GRAVITY_FORMS = ("potential", "cell")


def _sel(rows: np.ndarray, cols: np.ndarray, nrows: int, ncols: int, vals=None) -> sps.csr_matrix:
    v = np.ones(rows.size) if vals is None else np.broadcast_to(np.asarray(vals, dtype=float), rows.shape)
    m = sps.csr_matrix((v, (rows, cols)), shape=(nrows, ncols))
    m.sum_duplicates()
    return m


# ---------------------------------------------------------------------------- operators
@dataclass(frozen=True, eq=False)
class FlowOperators:
    """Everything the flow residuals need, built once per grid by :func:`build_flow_operators`.

    Matrix: ``discretization`` (MPFA or TPFA on the split grid, wall faces Neumann), the
    boundary condition ``bc`` actually used, masks ``wall``, ``dirichlet`` (outer Dirichlet),
    ``neumann`` (outer Neumann), ``div`` (cells x faces). Fracture: ``fracture`` (TPFA geometry),
    default Dirichlet pressures ``fracture_bc_values`` at ``fracture.dirichlet_nodes``.
    Interface: 0/1 projections. Precomputed products keep residual evaluation to a few sparse
    products: ``face_first/second_cell`` select the cells of each face (second: interior faces
    only), ``face_mean`` averages them (Dirichlet faces: half the cell), ``trace_*`` map to the
    wall-face traces per mortar cell, ``flux_gravity``/``trace_gravity`` are the vector-source
    parts (a vector for the potential form, a matrix acting on the cell density for the cell form).
    """

    mdg: MixedDimensionalGrid
    discretization: FlowDiscretization
    bc: ScalarBC
    gravity: np.ndarray
    gravity_form: str
    fracture: FractureFlowGeometry
    fracture_bc_values: np.ndarray
    div: sps.csr_matrix
    wall: np.ndarray
    dirichlet: np.ndarray
    neumann: np.ndarray
    mortar_to_matrix: sps.csr_matrix
    mortar_to_fracture: sps.csr_matrix
    fracture_to_mortar: sps.csr_matrix
    mortar_matrix_cell: sps.csr_matrix  # (Nm, Nc)
    face_first_cell: sps.csr_matrix  # (Nf, Nc)
    face_second_cell: sps.csr_matrix  # (Nf, Nc), interior rows only
    face_mean: sps.csr_matrix  # (Nf, Nc)
    trace_cell: sps.csr_matrix  # (Nm, Nc)
    trace_face: sps.csr_matrix  # (Nm, Nf)
    flux_gravity: np.ndarray | sps.csr_matrix
    trace_gravity: np.ndarray | sps.csr_matrix

    @property
    def num_cells(self) -> int:
        return self.mdg.matrix.num_cells

    @property
    def num_fracture_cells(self) -> int:
        return self.mdg.fracture.num_cells

    @property
    def num_mortar_cells(self) -> int:
        return self.mdg.interface.num_cells

    def bc_values(self, bc_values: np.ndarray | None = None) -> np.ndarray:
        """Outer boundary data (Nf): the default or ``bc_values``; wall entries are zeroed."""
        v = self.bc.values if bc_values is None else np.asarray(bc_values, dtype=float)
        if v.shape != (self.mdg.matrix.num_faces,):
            raise BoundaryConditionError(f"bc_values must have shape ({self.mdg.matrix.num_faces},), got {v.shape}")
        return np.where(self.wall, 0.0, v)

    def fracture_values(self, values: np.ndarray | None = None) -> np.ndarray:
        v = self.fracture_bc_values if values is None else np.asarray(values, dtype=float).ravel()
        if v.shape != self.fracture.dirichlet_nodes.shape:
            raise BoundaryConditionError(
                f"fracture boundary values must have {self.fracture.dirichlet_nodes.size} entries, got {v.shape}")
        return v


def build_flow_operators(mdg: MixedDimensionalGrid, K, bc: ScalarBC, method: str = "mpfa", *,
                         gravity=(0.0, 0.0), gravity_form: str = "potential",
                         fracture_dirichlet=None, fracture_bc_values=None,
                         eta: float = 1.0 / 3.0) -> FlowOperators:
    """Discretize the flow operators of ``mdg`` once.

    ``K``: matrix permeability (any form :func:`~refstate_dfm.discretization.mpfa.mpfa`
    accepts). ``bc``: boundary types/data on the outer faces of ``mdg.matrix``; wall entries are
    ignored (walls are always Neumann with data ``v_m``). ``method``: ``"mpfa"`` or ``"tpfa"``.
    ``gravity``: the vector g (e.g. ``(0, -9.81)``). ``gravity_form``: ``"potential"`` or
    ``"cell"`` (module docstring). ``fracture_dirichlet``: ``None`` (fracture ends on the boundary
    are closed), ``"boundary"`` (every fracture node on the outer boundary), ``"matching"``
    (fracture nodes on the boundary that touch an outer Dirichlet face), or node ids / a mask;
    ``fracture_bc_values`` their default pressures.
    """
    if gravity_form not in GRAVITY_FORMS:
        raise ValueError(f"gravity_form must be one of {GRAVITY_FORMS}, got {gravity_form!r}")
    g = mdg.matrix
    nc, nf = g.num_cells, g.num_faces
    itf = mdg.interface
    nm = itf.num_cells
    wall = np.zeros(nf, dtype=bool)
    wall[itf.matrix_face] = True
    bnd = g.boundary_faces
    outer = bnd & ~wall
    if bc.num_faces != nf:
        raise BoundaryConditionError(f"boundary condition has {bc.num_faces} faces but the grid has {nf}")
    dmask = np.asarray(bc.dirichlet) & outer
    nmask = None if bc.neumann is None else (np.asarray(bc.neumann) & outer) | wall
    used = ScalarBC(dirichlet=dmask, neumann=nmask, values=np.where(wall, 0.0, bc.values))
    dirichlet, neumann_all = used.face_types(g)
    neumann = neumann_all & ~wall
    if method == "mpfa":
        disc = mpfa(g, K, used, eta=eta, vector_source=True)
    elif method == "tpfa":
        disc = tpfa(g, K, used, vector_source=True)
    else:
        raise ValueError(f"method must be 'mpfa' or 'tpfa', got {method!r}")

    # fracture Dirichlet nodes
    fr = mdg.fracture
    if isinstance(fracture_dirichlet, str):
        if fracture_dirichlet == "boundary":
            fd = fr.on_boundary.copy()
        elif fracture_dirichlet == "matching":
            parents = np.zeros(mdg.node_parent.max() + 1 if mdg.node_parent.size else 0, dtype=bool)
            parents[mdg.node_parent[g.face_nodes[dirichlet].ravel()]] = True
            fd = fr.on_boundary & parents[fr.mesh_node] if parents.size else np.zeros_like(fr.on_boundary)
        else:
            raise ValueError(f"fracture_dirichlet must be None, 'boundary', 'matching', ids or a mask, "
                             f"got {fracture_dirichlet!r}")
    else:
        fd = fracture_dirichlet
    geom = fracture_flow_geometry(fr, fd)
    nd = geom.dirichlet_nodes.size
    fvals = np.zeros(nd) if fracture_bc_values is None else \
        np.broadcast_to(np.asarray(fracture_bc_values, dtype=float), (nd,)).copy()

    fc = g.face_cells
    faces = np.arange(nf)
    inner = fc[:, 1] >= 0
    first = _sel(faces, fc[:, 0], nf, nc)
    second = _sel(faces[inner], fc[inner, 1], nf, nc)
    mean = _sel(np.concatenate([faces, faces[inner]]), np.concatenate([fc[:, 0], fc[inner, 1]]), nf, nc, 0.5)
    gvec = np.asarray(gravity, dtype=float).reshape(2)
    m2f = itf.matrix_to_mortar()
    trace_cell = (m2f @ disc.bound_pressure_cell).tocsr()
    trace_face = (m2f @ disc.bound_pressure_face).tocsr()
    if gravity_form == "potential":
        gtile = np.tile(gvec, nc)
        flux_gravity = disc.vector_source @ gtile
        trace_gravity = m2f @ (disc.bound_pressure_vector_source @ gtile)
    else:
        expand = sps.kron(sps.eye(nc), sps.csr_matrix(gvec.reshape(2, 1)), format="csr")  # (2Nc, Nc)
        flux_gravity = (disc.vector_source @ expand).tocsr()
        trace_gravity = (m2f @ disc.bound_pressure_vector_source @ expand).tocsr()
    return FlowOperators(
        mdg=mdg, discretization=disc, bc=used, gravity=gvec, gravity_form=gravity_form,
        fracture=geom, fracture_bc_values=fvals, div=g.divergence(), wall=wall,
        dirichlet=dirichlet, neumann=neumann, mortar_to_matrix=itf.mortar_to_matrix(),
        mortar_to_fracture=itf.mortar_to_fracture(), fracture_to_mortar=itf.fracture_to_mortar(),
        mortar_matrix_cell=_sel(np.arange(nm), itf.matrix_cell, nm, nc),
        face_first_cell=first, face_second_cell=second, face_mean=mean,
        trace_cell=trace_cell, trace_face=trace_face, flux_gravity=flux_gravity,
        trace_gravity=trace_gravity)


# ---------------------------------------------------------------------------- helpers
@dataclass(frozen=True, eq=False)
class FluidTemperature:
    """Temperatures at which the flow evaluates the fluid laws ρ(p, T), μ(T) (provided by an
    effect with a temperature, ``equations/thermal.py``; ``None`` everywhere: isothermal).

    ``matrix`` (Nc) and ``fracture`` (Nfc) now (AdArrays), ``*_prev`` at the previous step,
    ``faces`` (Nf) on the outer faces (the inflow temperature of Dirichlet faces), ``ends`` at
    the fracture's Dirichlet nodes."""

    matrix: AdLike
    fracture: AdLike
    matrix_prev: np.ndarray
    fracture_prev: np.ndarray
    faces: np.ndarray
    ends: np.ndarray


def _T(temperature: FluidTemperature | None, where: str):
    return None if temperature is None else getattr(temperature, where)


def upwind(flux: AdLike, mobility_pos: AdLike, mobility_neg: AdLike) -> AdLike:
    """Upstream mobility per face: ``mobility_pos`` where the Darcy flux is ≥ 0, else ``mobility_neg``.

    ``flux`` is the current Darcy flux (its value decides, no derivative is taken through the
    sign). Tie branch: ``flux == 0`` takes ``mobility_pos`` (the side the face normal points out
    of); the mass flux is then 0 either way and its derivative is ``mobility_pos · dq``.
    """
    q = flux.val if isinstance(flux, AdArray) else np.asarray(flux, dtype=float)
    m = (q >= 0).astype(float)
    return mobility_pos * m + mobility_neg * (1.0 - m)


def _density_face_dirichlet(ops: FlowOperators, fluid: Fluid, values: np.ndarray, T=None) -> np.ndarray:
    """ρ(p_D)/2 on Dirichlet faces (the boundary half of the face-mean density), else 0."""
    return np.where(ops.dirichlet, 0.5 * fluid.density(np.where(ops.dirichlet, values, fluid.pressure_ref), T), 0.0)


def _matrix_potential_data(ops: FlowOperators, fluid: Fluid, p, v_m, bc_values, temperature=None):
    """(argument, rho, face data of the operators, Neumann volumetric data) for the matrix.

    Potential form: argument ψ(p), data ψ(p_D) on Dirichlet faces and q_N/ρ(p_K) on Neumann
    faces. Cell form: argument p, data p_D and q_N. The Neumann volumetric data is
    ``q_N`` on outer Neumann faces plus ``v_m`` on walls.
    """
    vals = ops.bc_values(bc_values)
    qn = ops.mortar_to_matrix @ v_m + np.where(ops.neumann, vals, 0.0)
    rho = fluid.density(p, _T(temperature, "matrix"))
    if ops.gravity_form == "potential":
        arg = fluid.potential(p)
        ddata = np.where(ops.dirichlet, fluid.potential(np.where(ops.dirichlet, vals, fluid.pressure_ref)), 0.0)
        data = qn / (ops.face_first_cell @ rho) + ddata
    else:
        arg = p
        data = qn + np.where(ops.dirichlet, vals, 0.0)
    return arg, rho, data, qn


def matrix_darcy_flux(ops: FlowOperators, fluid: Fluid, p: AdLike, v_m: AdLike, *,
                      bc_values: np.ndarray | None = None, temperature: FluidTemperature | None = None) -> AdLike:
    """Volumetric matrix Darcy flux q (Nf) = −∫ K(∇p − ρ g)·n (eq. (4a) flux); ``q = v_m`` on walls."""
    arg, rho, data, qn = _matrix_potential_data(ops, fluid, p, v_m, bc_values, temperature)
    d = ops.discretization
    w = d.flux @ arg + d.bound_flux @ data
    if ops.gravity_form == "potential":
        w = w + ops.flux_gravity
        bvals = ops.bc_values(bc_values)
        rho_face = ops.face_mean @ rho + _density_face_dirichlet(ops, fluid, bvals, _T(temperature, "faces"))
        w = rho_face * w
    else:
        w = w + ops.flux_gravity @ rho
    keep = (~(ops.neumann | ops.wall)).astype(float)
    return w * keep + qn


def matrix_pressure_trace(ops: FlowOperators, fluid: Fluid, p: AdLike, v_m: AdLike, *,
                          bc_values: np.ndarray | None = None, temperature: FluidTemperature | None = None) -> AdLike:
    """Matrix pressure reconstructed on the wall face of every mortar cell (Nm), by MPFA/TPFA."""
    arg, rho, data, _ = _matrix_potential_data(ops, fluid, p, v_m, bc_values, temperature)
    tr = ops.trace_cell @ arg + ops.trace_face @ data
    if ops.gravity_form == "potential":
        return fluid.pressure(tr + ops.trace_gravity)
    return tr + ops.trace_gravity @ rho


def fracture_transmissivity(a_hydr: AdLike) -> AdLike:
    """Tangential transmissivity per unit depth a_hydr · κ_f = a_hydr³/12 (eqs. (2d), (4b))."""
    return a_hydr * permeability_cubic(a_hydr)


def fracture_potential_face_flux(ops: FlowOperators, fluid: Fluid, p_f: AdLike, transmissivity: AdLike, *,
                                 fracture_bc_values: np.ndarray | None = None,
                                 temperature: FluidTemperature | None = None) -> AdLike:
    """``T_ij (Phi_i - Phi_j)`` per fracture face (pairs, then Dirichlet ends): in the potential
    gravity form of the pressure potential psi(p_f) (the volumetric flux divided by the face
    density), in the cell form of p_f with rho_c g (the volumetric flux itself); no mobility."""
    geom = ops.fracture
    pb = ops.fracture_values(fracture_bc_values)
    if ops.gravity_form == "potential":
        return face_fluxes(geom, transmissivity, fluid.potential(p_f), gravity=ops.gravity,
                           boundary_pressure=fluid.potential(pb))
    return face_fluxes(geom, transmissivity, p_f, gravity=ops.gravity,
                       density=fluid.density(p_f, _T(temperature, "fracture")), boundary_pressure=pb)


def fracture_darcy_flux(ops: FlowOperators, fluid: Fluid, p_f: AdLike, transmissivity: AdLike, *,
                        fracture_bc_values: np.ndarray | None = None,
                        temperature: FluidTemperature | None = None) -> AdLike:
    """Volumetric fracture fluxes per fracture face (pairs, then Dirichlet ends), no mobility."""
    w = fracture_potential_face_flux(ops, fluid, p_f, transmissivity, fracture_bc_values=fracture_bc_values,
                                     temperature=temperature)
    if ops.gravity_form != "potential":
        return w
    geom = ops.fracture
    pb = ops.fracture_values(fracture_bc_values)
    rho = fluid.density(p_f, _T(temperature, "fracture"))
    rho_b = fluid.density(pb, _T(temperature, "ends"))
    rho_face = (geom.face_first_cell @ rho + geom.face_second_cell @ rho + geom.face_dirichlet_value @ rho_b) * 0.5
    return rho_face * w


# ---------------------------------------------------------------------------- mass fluxes
def interface_mass_flux(ops: FlowOperators, fluid: Fluid, v_m: AdLike, p: AdLike, p_f: AdLike, *,
                        temperature: FluidTemperature | None = None) -> AdLike:
    """Upwinded (ρ/μ) v_m per mortar cell: matrix cell if v_m ≥ 0, else fracture cell."""
    lam_m = ops.mortar_matrix_cell @ fluid.mobility(p, _T(temperature, "matrix"))
    lam_f = ops.fracture_to_mortar @ fluid.mobility(p_f, _T(temperature, "fracture"))
    return upwind(v_m, lam_m, lam_f) * v_m


def matrix_face_mass_flux(ops: FlowOperators, fluid: Fluid, p: AdLike, v_m: AdLike, *,
                          bc_values: np.ndarray | None = None, temperature: FluidTemperature | None = None) -> AdLike:
    """Mass flux (Nf, kg/s) on the outer and interior faces: upwinded (ρ/μ) q; zero on walls."""
    q = matrix_darcy_flux(ops, fluid, p, v_m, bc_values=bc_values, temperature=temperature)
    lam = fluid.mobility(p, _T(temperature, "matrix"))
    vals = ops.bc_values(bc_values)
    lam_d = np.where(ops.dirichlet, fluid.mobility(np.where(ops.dirichlet, vals, fluid.pressure_ref),
                                                   _T(temperature, "faces")), 0.0)
    lam_pos = ops.face_first_cell @ lam
    lam_neg = ops.face_second_cell @ lam + lam_d + lam_pos * ops.neumann.astype(float)
    nonwall = (~ops.wall).astype(float)
    return (upwind(q, lam_pos, lam_neg) * q) * nonwall


def matrix_mass_flux(ops: FlowOperators, fluid: Fluid, p: AdLike, v_m: AdLike, p_f: AdLike, *,
                     bc_values: np.ndarray | None = None, temperature: FluidTemperature | None = None) -> AdLike:
    """Mass flux (Nf, kg/s): upwinded (ρ/μ) q on outer/interior faces, interface mass flux on walls."""
    F = matrix_face_mass_flux(ops, fluid, p, v_m, bc_values=bc_values, temperature=temperature)
    return F + ops.mortar_to_matrix @ interface_mass_flux(ops, fluid, v_m, p, p_f, temperature=temperature)


def fracture_mass_flux(ops: FlowOperators, fluid: Fluid, p_f: AdLike, transmissivity: AdLike, *,
                       fracture_bc_values: np.ndarray | None = None,
                       temperature: FluidTemperature | None = None) -> AdLike:
    """Mass flux per fracture face (kg/s): upwinded (ρ/μ) times the fracture Darcy flux."""
    geom = ops.fracture
    q = fracture_darcy_flux(ops, fluid, p_f, transmissivity, fracture_bc_values=fracture_bc_values,
                            temperature=temperature)
    lam = fluid.mobility(p_f, _T(temperature, "fracture"))
    lam_b = fluid.mobility(ops.fracture_values(fracture_bc_values), _T(temperature, "ends"))
    lam_pos = geom.face_first_cell @ lam
    lam_neg = geom.face_second_cell @ lam + geom.face_dirichlet_value @ lam_b
    return upwind(q, lam_pos, lam_neg) * q


# ---------------------------------------------------------------------------- residuals
def matrix_mass(ops: FlowOperators, fluid: Fluid, p: AdLike, p_prev: np.ndarray, v_m: AdLike, p_f: AdLike,
                porosity: AdLike, porosity_prev: AdLike, dt: float, *, bc_values: np.ndarray | None = None,
                source: np.ndarray | None = None, temperature: FluidTemperature | None = None,
                mass_flux: AdLike | None = None) -> AdLike:
    """Matrix mass balance per cell (eq. (4a)), implicit Euler, kg/s:

    ([ρ(p) φ |K|] − [ρ(p_prev) φ_prev |K|]) / Δt + div((ρ/μ)_upw q) − h = 0,

    ``q`` the MPFA/TPFA Darcy flux with gravity, walls as Neumann faces carrying ``v_m``;
    ``porosity`` is computed by the caller (AdArray or array); ``source`` h in kg/s per cell;
    ``dt = inf`` gives the steady balance; ``mass_flux`` the face mass flux if already computed.
    """
    vol = ops.mdg.matrix.cell_volumes
    acc = (fluid.density(p, _T(temperature, "matrix")) * porosity * vol
           - fluid.density(p_prev, _T(temperature, "matrix_prev")) * porosity_prev * vol) * (1.0 / dt)
    if mass_flux is None:
        mass_flux = matrix_mass_flux(ops, fluid, p, v_m, p_f, bc_values=bc_values, temperature=temperature)
    r = acc + ops.div @ mass_flux
    return r if source is None else r - np.asarray(source, dtype=float)


def fracture_mass(ops: FlowOperators, fluid: Fluid, p_f: AdLike, p_f_prev: np.ndarray, a_hydr: AdLike,
                  a_hydr_prev: AdLike, v_m: AdLike, p: AdLike, dt: float, *, transmissivity: AdLike | None = None,
                  fracture_bc_values: np.ndarray | None = None, source: np.ndarray | None = None,
                  temperature: FluidTemperature | None = None, mass_flux: tuple | None = None) -> AdLike:
    """Fracture mass balance per fracture cell (eq. (4b)), implicit Euler, kg/s:

    ([ρ a_hydr |cell|] − [·]_prev) / Δt + div_f((ρ/μ)_upw q_f) − Σ_sides (ρ/μ)_upw v_m − h_f = 0,

    ``q_f`` the fracture TPFA flux with transmissivity ``a_hydr³/12`` (or ``transmissivity``),
    the interface term summed over both sides of each fracture cell; ``mass_flux``: (fracture
    face, interface) mass fluxes if already computed.
    """
    geom = ops.fracture
    length = ops.mdg.fracture.cell_volumes
    acc = (fluid.density(p_f, _T(temperature, "fracture")) * a_hydr * length
           - fluid.density(p_f_prev, _T(temperature, "fracture_prev")) * a_hydr_prev * length) * (1.0 / dt)
    if mass_flux is None:
        T = fracture_transmissivity(a_hydr) if transmissivity is None else transmissivity
        mass_flux = (fracture_mass_flux(ops, fluid, p_f, T, fracture_bc_values=fracture_bc_values,
                                        temperature=temperature),
                     interface_mass_flux(ops, fluid, v_m, p, p_f, temperature=temperature))
    F, Fm = mass_flux
    r = acc + geom.divergence @ F - ops.mortar_to_fracture @ Fm
    return r if source is None else r - np.asarray(source, dtype=float)


def interface_flux(ops: FlowOperators, fluid: Fluid, v_m: AdLike, p: AdLike, p_f: AdLike, a_hydr: AdLike,
                   kappa_perp: np.ndarray | float, *, bc_values: np.ndarray | None = None,
                   temperature: FluidTemperature | None = None) -> AdLike:
    """Interface flux law per mortar cell (eq. (4d)): v_m − |m| κ⊥ (2/a_hydr)(tr p − p_f) = 0.

    ``tr p`` is the wall-face pressure reconstructed by MPFA/TPFA (with ``v_m`` as Neumann
    data); ``a_hydr`` per fracture cell (AdArray or array), ``kappa_perp`` scalar, per fracture
    cell or per mortar cell. No gravity term (module docstring).
    """
    tr = matrix_pressure_trace(ops, fluid, p, v_m, bc_values=bc_values, temperature=temperature)
    dp = tr - ops.fracture_to_mortar @ p_f
    return v_m - interface_coefficient(ops, a_hydr, kappa_perp) * dp


def interface_coefficient(ops: FlowOperators, a_hydr: AdLike, kappa_perp: np.ndarray | float) -> AdLike:
    """The interface law's coefficient per mortar cell, ``|m| κ⊥ 2 / a_hydr`` (eq. (4d): ``v_m =
    coefficient (tr p − p_f)``); ``a_hydr`` per fracture cell, ``kappa_perp`` scalar, per fracture
    cell or per mortar cell."""
    itf = ops.mdg.interface
    k = np.asarray(kappa_perp, dtype=float)
    if k.ndim and k.size == ops.num_fracture_cells and k.size != itf.num_cells:
        k = k[itf.fracture_cell]
    return (2.0 * itf.cell_volumes * k) / (ops.fracture_to_mortar @ a_hydr)


# ---------------------------------------------------------------------------- the effect
class Flow(Effect):
    """Effect ``flow``: single-phase flow in the matrix, the fractures and across the interface.

    Unknowns ``p`` (matrix cells), ``p_f`` (fracture cells), ``v_m`` (interface cells); equations
    ``matrix_mass`` (4a), ``fracture_mass`` (4b) and ``interface_flux`` (4d). The laws it calls:
    the porosity (3c) around phi0 (3d), the hydraulic aperture (2c) of the mechanical aperture
    (2a) (provided by ``mechanics``; without it a_mech = a_mech,0), the fracture permeability
    (2d), the density (3e) and the mobility. Provides the quantities ``aperture_hydr`` and
    ``porosity``; the volumetric coupling to the mechanics is ``equations/poromechanics.py``.
    """

    name = "flow"
    order = 50
    operators = ("mpfa", "fracture_flow")
    unknowns = (Var("p", MATRIX, 1), Var("p_f", FRACTURE, 1), Var("v_m", INTERFACE, 1))
    equations = (Var("matrix_mass", MATRIX, 1), Var("fracture_mass", FRACTURE, 1),
                 Var("interface_flux", INTERFACE, 1))
    summary = "p, p_f, v_m: mass balances (4a), (4b), interface law (4d); MPFA/TPFA"

    def default(self, switches, has_fractures) -> bool:
        return True

    def setup(self, model) -> None:
        from .loads import flow_bc, fracture_boundary_pressure

        sc, mdg = model.scene, model.mdg
        model.fluid = Fluid(density_ref=sc.fluid.density,
                            compressibility=model.config.get("fluid_compressibility", 0.0), pressure_ref=0.0,
                            viscosity=sc.fluid.viscosity, density_law=model.laws.density,
                            mobility_law=model.laws.mobility, **model.config.get("fluid_thermal", {}))
        model.flow_bc = flow_bc(sc, mdg)
        model.operators["flow"] = build_flow_operators(
            mdg, model.rock.permeability, model.flow_bc, method=sc.solver.discretization,
            gravity=model.config.get("gravity", np.zeros(2)),
            gravity_form=model.config.get("gravity_form", "potential" if model.fluid.exponential else "cell"),
            fracture_dirichlet="matching", fracture_bc_values=None)
        nodes = model.operators["flow"].fracture.dirichlet_nodes
        model.fracture_bc = fracture_boundary_pressure(sc, mdg, nodes) if nodes.size else np.zeros(0)
        self.attach(model)

    def attach(self, model) -> None:
        """Register the flow's quantities in ``model`` once ``model.operators["flow"]``,
        ``model.fluid``, ``model.flow_bc`` and ``model.fracture_bc`` are set (``setup`` does this
        from the scene; a model on given operators sets them itself): ``aperture_hydr`` (and
        ``aperture_mech`` = a_mech,0 when no mechanics provides it) and ``porosity``."""
        if model.has_fractures:
            if not model.providers.get("aperture_mech"):  # no mechanics: a_mech = a_mech,0
                model.providers.provide("aperture_mech", _aperture_mech_fixed, self.name)
            model.providers.provide("aperture_hydr", _aperture_hydr, self.name)
        model.providers.provide("porosity", _porosity, self.name)
        model.providers.provide("mass_flux", _mass_flux, self.name)

    def residual(self, ev: Evaluation) -> None:
        m, p, X, Xp = ev.model, ev.params, ev.X, ev.Xp
        fops, fl = m.operators["flow"], m.fluid
        vm = X["v_m"] if "v_m" in X else AdArray(np.zeros(0))
        pf_ = X["p_f"] if "p_f" in X else AdArray(np.zeros(0))
        held = p.held_pressure or {}
        temp = ev.quantity("fluid_temperature") if ev.has("fluid_temperature") else None
        if p.decouple_flow:  # first guess (paper Remark 5): the pressures are held (p = p0 by default)
            ev.add("matrix_mass", (X["p"] - held["p"]) if "p" in held else ev.v["p"] + 0.0)
        else:
            phi, phi_prev = ev.quantity("porosity")
            F = ev.quantity("mass_flux")
            ev.add("matrix_mass", matrix_mass(fops, fl, X["p"], Xp["p"], vm, pf_, phi, phi_prev, ev.dt,
                                              bc_values=m.flow_bc.values, source=p.matrix_source,
                                              temperature=temp, mass_flux=F["matrix"]))
        if not m.has_fractures:
            return
        a, a_prev = ev.quantity("aperture_hydr")
        if p.decouple_flow:
            ev.add("fracture_mass", (X["p_f"] - held["p_f"]) if "p_f" in held else ev.v["p_f"] + 0.0)
        else:
            F = ev.quantity("mass_flux")
            mass = fracture_mass(fops, fl, X["p_f"], Xp["p_f"], a, a_prev, vm, X["p"], ev.dt,
                                 fracture_bc_values=m.fracture_bc, source=p.fracture_source,
                                 temperature=temp, mass_flux=(F["fracture"], F["interface"]))
            ev.add("fracture_mass", self.structural(m, mass, "fracture_mass", getattr(mass, "jac", {}).get("p_f"))
                   if ev.jacobian else mass)
        flux = interface_flux(fops, fl, vm, X["p"], X["p_f"], a, p.normal_permeability,
                              bc_values=m.flow_bc.values, temperature=temp)
        ev.add("interface_flux", self.structural(m, flux, "interface_flux", m.mdg.interface.fracture_cell)
               if ev.jacobian else flux)

    def structural(self, model, eq: AdArray, name: str, rows_to_cells) -> AdArray:
        """The rows ``name`` with their ``u_m`` block on its structural pattern
        (``equations/patterns.py``): the interface displacements of the fracture cells whose
        a_mech and a_hydr they see (``rows_to_cells``, cached under ``name``: the row's own
        fracture cell for an interface flux, the cells its p_f couples to for a fracture mass). Where a cell is closed
        below the residual aperture the branch of (2c) has no entry there, and the Newton matrix
        would change pattern as cells open (measured: 448 and 48 new entries in the first step at
        1 m / 30 m from a transferred start, each a fresh analysis of the factorization)."""
        if (not isinstance(eq, AdArray) or "u_m" not in eq.jac or rows_to_cells is None
                or "mechanics" not in model.operators):
            return eq
        key = f"{name}_pattern"
        pat = model.config.get(key)
        if pat is None:
            pat = model.config[key] = jump_pattern(model, rows_to_cells)
        return structural(eq, {"u_m": pat})

    def transmissivity(self, ev: Evaluation):
        """a_hydr kappa_f per fracture cell (eq. (4b)), kappa_f by the scene's permeability law (2d)."""
        a = ev.quantity("aperture_hydr")[0]
        return a * ev.model.laws.permeability(a, permeability=ev.params.permeability)

    def fields(self, model, ev: Evaluation, out: dict[str, np.ndarray]) -> None:
        out["pressure"] = ev.X["p"].val.copy()
        out["porosity"] = np.asarray(_val(ev.quantity("porosity")[0]))
        if model.has_fractures:
            out["fracture_pressure"] = ev.X["p_f"].val.copy()
            a = ev.quantity("aperture_hydr")[0]
            out["aperture_hydr"] = np.asarray(_val(a)).copy()
            out["fracture_permeability"] = np.asarray(_val(model.laws.permeability(
                a, permeability=ev.params.permeability))) * np.ones(model.mdg.fracture.num_cells)
            if "aperture_mech" not in out:
                out["aperture_mech"] = np.asarray(_val(ev.quantity("aperture_mech")[0])).copy()

    def scales(self, model) -> dict[str, np.ndarray | float]:
        """p, p_f by 1/t_char; v_m by its value for a t_char pressure drop over a_res/2 (the
        parameters may be per fracture cell: mapped to the interface cells)."""
        p, itf = model.params, model.mdg.interface

        def on_interface(v):
            v = np.asarray(v, dtype=float)
            return v[itf.fracture_cell] if v.ndim else v

        k, a = on_interface(p.normal_permeability), on_interface(p.residual_aperture)
        return {"p": 1.0 / p.t_char, "p_f": 1.0 / p.t_char,
                "v_m": 1.0 / (itf.cell_volumes * k * 2.0 / a * p.t_char)}

    def reference_guess(self, model) -> dict[str, np.ndarray]:
        return self.hydrostatic_state(model)

    # ---------------------------------------------------------------- services of the flow
    def hydrostatic_state(self, model) -> dict[str, np.ndarray]:
        """Hydrostatic pressures in the matrix and fractures (for first guesses)."""
        from .loads import hydrostatic

        out = {"p": hydrostatic(model.scene, model.mdg.matrix.cell_centers)}
        if model.has_fractures:
            out["p_f"] = hydrostatic(model.scene, model.mdg.fracture.cell_centers)
        return out

    def step_limit(self, model, ref, d: np.ndarray):
        """Line-search constraint (scaled unknowns y = D dx): the largest step in (0, 1] keeping
        every pressure where the density law exp(c_f (p - p_ref)) is valid, |c_f (p - p_ref)| <= 10
        (22 GPa for water), and changing it by at most 1/c_f per iteration; None if incompressible."""
        if model.fluid.compressibility == 0.0:
            return None
        cf, pref = model.fluid.compressibility, model.fluid.pressure_ref
        U = model.unknowns
        names = [k for k in ("p", "p_f") if k in U.names]
        idx = np.concatenate([np.arange(U.slice(k).start, U.slice(k).stop) for k in names])
        p0 = np.concatenate([ref.get(k, U.size(k)) for k in names])
        lim = 10.0 / cf

        def limit(y: np.ndarray, dy: np.ndarray) -> float:
            p = p0 + y[idx] / d[idx]
            dp = dy[idx] / d[idx]
            step = 1.0
            big = np.abs(dp) > 1.0 / cf
            if np.any(big):
                step = min(step, float(np.min(1.0 / (cf * np.abs(dp[big])))))
            end = p + step * dp - pref
            out = np.abs(end) > lim
            if np.any(out):  # largest s with |p - p_ref + s dp| <= lim where the iterate is inside
                room = np.where(dp[out] > 0, lim - (p[out] - pref), -lim - (p[out] - pref)) / dp[out]
                step = min(step, float(np.min(np.clip(room, 0.0, 1.0))))
            return step

        return limit

    def injection(self, model, params, injection: dict):
        """Parameters with a point source (kg/s) in the nearest fracture cell (or matrix cell).

        With ``length`` > 0 (m) and a ``point``, the rate is distributed over the fracture cells
        of the nearest cell's polyline within +-length/2 along it from the point's projection,
        proportionally to their overlap (renormalized where the interval passes a polyline end),
        so the source is the same on every mesh; the target is the nearest cell."""
        rate = float(injection.get("rate", 1e-3))
        fr, g = model.mdg.fracture, model.mdg.matrix
        cell = injection.get("fracture_cell")
        point = injection.get("point")
        length = float(injection.get("length") or 0.0)
        if model.has_fractures and (cell is not None or point is not None):
            if cell is None:
                cell = int(np.argmin(np.linalg.norm(fr.cell_centers - np.asarray(point), axis=1)))
            if not 0 <= int(cell) < fr.num_cells:
                raise InputError(f"simulation.injection.fracture_cell = {cell} is not a fracture cell "
                                 f"(0..{fr.num_cells - 1})")
            src = np.zeros(fr.num_cells)
            if length > 0.0 and point is not None:
                src = rate * injection_weights(fr, int(cell), np.asarray(point, dtype=float), length)
            else:
                src[int(cell)] = rate
            return replace(params, fracture_source=src), ("fracture", int(cell))
        where = np.asarray(point if point is not None else g.cell_centers[0])
        c = int(np.argmin(np.linalg.norm(g.cell_centers - where, axis=1)))
        src = np.zeros(g.num_cells)
        src[c] = rate
        return replace(params, matrix_source=src), ("matrix", c)

    def fracture_potential_flux(self, model, ev: Evaluation) -> dict[str, np.ndarray]:
        """The fracture TPFA flux of the state ``ev`` as a potential flow, for the a-posteriori
        indicators: ``flux`` per fracture face (pairs, then Dirichlet ends) ``T_ij (Phi_i - Phi_j)``
        without density and mobility, ``potential`` per cell (``psi(p_f) - g.x_c`` in the potential
        gravity form, ``p_f - rho_c g.x_c`` in the cell form), ``dirichlet_potential`` per Dirichlet
        face (at its node), ``transmissivity`` a_hydr kappa_f (eq. (4b)) and ``density`` per cell (the
        factor from ``flux`` to the volumetric flux of the potential form; ones in the cell form)."""
        ops, fl = model.operators["flow"], model.fluid
        geom, fr = ops.fracture, model.mdg.fracture
        T = np.asarray(_val(self.transmissivity(ev)), dtype=float)
        pf = ev.X["p_f"].val
        pb = ops.fracture_values(model.fracture_bc)
        temp = ev.quantity("fluid_temperature") if ev.has("fluid_temperature") else None
        w = np.asarray(_val(fracture_potential_face_flux(ops, fl, pf, T, fracture_bc_values=model.fracture_bc,
                                                         temperature=temp)), dtype=float)
        gv = np.asarray(ops.gravity, dtype=float).reshape(2)
        rho = np.asarray(_val(fl.density(pf, _T(temp, "fracture"))), dtype=float) * np.ones(pf.size)
        xn = fr.nodes[geom.dirichlet_nodes[geom.dirichlet_index]] @ gv
        if ops.gravity_form == "potential":
            psi, psib = np.asarray(_val(fl.potential(pf)), dtype=float), np.asarray(_val(fl.potential(pb)), dtype=float)
            return {"flux": w, "potential": psi - fr.cell_centers @ gv, "transmissivity": T, "density": rho,
                    "dirichlet_potential": psib[geom.dirichlet_index] - xn}
        rho_d = rho[geom.face_cells[np.arange(geom.num_pairs, geom.num_faces), 0]]
        return {"flux": w, "potential": pf - rho * (fr.cell_centers @ gv), "transmissivity": T,
                "density": np.ones(pf.size), "dirichlet_potential": pb[geom.dirichlet_index] - rho_d * xn}

    def interface_potential_flux(self, model, ev: Evaluation) -> dict[str, np.ndarray]:
        """The interface flux of the state ``ev`` for the a-posteriori indicators: ``flux`` v_m per
        mortar cell (volumetric, per unit mobility), ``coefficient`` the law's ``κ⊥ 2 / a_hydr``
        per unit wall length (:func:`interface_coefficient` over ``|m|``: ``v_m / |m| =
        coefficient (tr p − p_f)``) and ``density`` of the fracture cell (the factor from a
        difference of the potential form's potentials to one of pressures; ones in the cell form)."""
        ops, fl = model.operators["flow"], model.fluid
        itf = model.mdg.interface
        a = ev.quantity("aperture_hydr")[0]
        coef = np.asarray(_val(interface_coefficient(ops, a, ev.params.normal_permeability)), dtype=float)
        pf = ev.X["p_f"].val
        rho = np.ones(pf.size)
        if ops.gravity_form == "potential":
            temp = ev.quantity("fluid_temperature") if ev.has("fluid_temperature") else None
            rho = rho * np.asarray(_val(fl.density(pf, _T(temp, "fracture"))), dtype=float)
        return {"flux": ev.X["v_m"].val.copy(), "coefficient": coef / itf.cell_volumes,
                "density": rho[itf.fracture_cell]}

    def darcy_flux(self, model, ev: Evaluation) -> np.ndarray:
        """Matrix Darcy flux per face without the mobility 1/mu of the state ``ev`` (see
        ``Model.darcy_flux``), at the temperature an effect provides (rho(p, T) in the gravity part)."""
        vm = ev.X["v_m"] if "v_m" in ev.X else AdArray(np.zeros(0))
        temp = ev.quantity("fluid_temperature") if ev.has("fluid_temperature") else None
        q = matrix_darcy_flux(model.operators["flow"], model.fluid, ev.X["p"], vm,
                              bc_values=model.flow_bc.values, temperature=temp)
        return q.val if isinstance(q, AdArray) else q


def injection_weights(fr, cell: int, point: np.ndarray, length: float) -> np.ndarray:
    """Weights (summing to 1) of the fracture cells overlapping the interval of ``length`` (m)
    centred at the projection of ``point`` on fracture cell ``cell``, measured along its
    polyline (arclength over the polyline's cells in storage order, which chain along it)."""
    cells = np.flatnonzero(fr.polyline == fr.polyline[cell])
    ends = fr.cell_nodes[cells]
    if cells.size > 1 and np.any(ends[1:, 0] != ends[:-1, 1]):
        # not one chain (should not happen for a grid built by build_mdgrid): along the tangent
        s_mid = (fr.cell_centers[cells] - fr.cell_centers[cell]) @ fr.tangents[cell]
        start, stop = s_mid - 0.5 * fr.cell_volumes[cells], s_mid + 0.5 * fr.cell_volumes[cells]
        s0 = float((point - fr.cell_centers[cell]) @ fr.tangents[cell])
    else:
        stop = np.cumsum(fr.cell_volumes[cells])
        start = stop - fr.cell_volumes[cells]
        k = int(np.flatnonzero(cells == cell)[0])
        a = fr.nodes[fr.cell_nodes[cell, 0]]
        s0 = start[k] + float(np.clip((point - a) @ fr.tangents[cell], 0.0, fr.cell_volumes[cell]))
    overlap = np.minimum(stop, s0 + 0.5 * length) - np.maximum(start, s0 - 0.5 * length)
    overlap = np.where(overlap > 1e-12 * length, overlap, 0.0)  # no round-off slivers
    w = np.zeros(fr.num_cells)
    if overlap.sum() <= 0.0:
        w[cell] = 1.0
        return w
    w[cells] = overlap / overlap.sum()
    return w


def _val(x):
    return x.val if isinstance(x, AdArray) else x


def _aperture_mech_fixed(ev: Evaluation):
    """Without mechanics the aperture stays at its reference value: a_mech = a_mech,0 (2a)."""
    n = ev.model.mdg.fracture.num_cells
    a = ev.model.laws.aperture_mech(np.zeros(n), a_mech0=ev.params.reference_aperture) * np.ones(n)
    return a, a


def _aperture_hydr(ev: Evaluation):
    """a_hydr (law (2c)) of a_mech, now and at the previous step."""
    laws, p = ev.model.laws, ev.params
    a, a_prev = ev.quantity("aperture_mech")
    return laws.aperture_hydr(a, a_res=p.residual_aperture), np.asarray(
        _val(laws.aperture_hydr(a_prev, a_res=p.residual_aperture)))


def reference_porosity(model, ref, p):
    """phi0 by the law ``rock.reference_porosity`` names (3d): ``"given"`` needs nothing else;
    the stress-based laws get sigma0 (the cell stress of X0, summed over the effects that
    contribute to it), p0 and the per-cell alpha, K_dr and 1/M. Without mechanics: a rigid
    skeleton, no stress, no coupling (alpha = 0, 1/M = 0)."""
    law = model.laws.reference_porosity
    if law.accepts is not None and "sigma0" not in law.accepts:
        return law(p.porosity)
    X0 = model.state_values(ref)
    alpha = model.rock.biot_alpha
    try:
        sigma0 = model.total("cell_stress", X0, True).reshape(-1, 3)
    except KeyError:  # nothing contributes a stress: no mechanics
        sigma0, alpha = np.zeros((model.mdg.matrix.num_cells, 3)), 0.0
    return law(p.porosity, alpha=alpha, bulk_modulus=model.rock.drained_bulk_modulus, sigma0=sigma0,
               p0=X0.get("p", 0.0), biot_modulus_inv=model.minv)


def _mass_flux(ev: Evaluation) -> dict:
    """The mass fluxes of the state (kg/s), computed once per evaluation: ``faces`` (Nf, zero on
    walls), ``interface`` (Nm, matrix to fracture), ``matrix`` (Nf: faces plus the interface flux
    on the walls, what the matrix balance takes the divergence of) and ``fracture`` (per fracture
    face). Effects that transport something with the fluid (heat) read them."""
    m, X = ev.model, ev.X
    fops, fl = m.operators["flow"], m.fluid
    temp = ev.quantity("fluid_temperature") if ev.has("fluid_temperature") else None
    vm = X["v_m"] if "v_m" in X else AdArray(np.zeros(0))
    pf_ = X["p_f"] if "p_f" in X else AdArray(np.zeros(0))
    faces = matrix_face_mass_flux(fops, fl, X["p"], vm, bc_values=m.flow_bc.values, temperature=temp)
    out = {"faces": faces}
    if m.has_fractures:
        out["interface"] = interface_mass_flux(fops, fl, vm, X["p"], pf_, temperature=temp)
        out["matrix"] = faces + fops.mortar_to_matrix @ out["interface"]
        T = Flow.transmissivity(FLOW, ev)
        out["fracture"] = fracture_mass_flux(fops, fl, pf_, T, fracture_bc_values=m.fracture_bc, temperature=temp)
    else:
        out["matrix"] = faces
    return out


def _porosity(ev: Evaluation):
    """phi (law (3c)) around phi0 (law (3d)) now and at the previous step; the volumetric terms
    come from the poromechanics coupling when the mechanics is on (else zero)."""
    m, p = ev.model, ev.params
    phi0 = m.reference_porosity(ev.ref, p)
    vol = m.mdg.matrix.cell_volumes
    if ev.has("volumetric"):
        vn, vp, cn, cp, minv = ev.quantity("volumetric")
    else:
        vn = vp = cn = cp = 0.0
        minv = 0.0
    now = m.laws.porosity(vn, phi0=phi0, dp=ev.v["p"], biot_modulus_inv=minv, volumes=vol, consistency=cn)
    prev = m.laws.porosity(vp, phi0=phi0, dp=ev.prev["p"], biot_modulus_inv=minv, volumes=vol, consistency=cp)
    return now, prev


FLOW = _register_builtin(Flow())
