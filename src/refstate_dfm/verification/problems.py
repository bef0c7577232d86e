"""Discrete solves of the verification cases, with their errors against the closed forms and the
wall time of each stage (``time.perf_counter``): ``mesh``, ``discretize``, ``assemble``,
``solve`` and ``other`` (total minus the rest).

* VERIFICATION 3a, Sneddon's crack: :func:`solve_crack` (one mesh), :func:`crack_level` (the
  five crack positions of one level and their geometric-mean error).
* The inclined crack under compression (frictional slip, Phan et al. 2003):
  :func:`solve_compression_crack`, :func:`compression_level`, :func:`compression_refinement`
  (the a/h of a given fracture-cell count on the graded mesh).
* Both cracks are set up by :func:`crack_setup` (mesh, operators, contact problem, exact far
  field), which ``indicators.crack_run`` uses too.
* VERIFICATION 1c, Mandel's problem: :func:`mandel`.

Compression crack setup: the crack of half-length a at 20 deg to the compression axis (y) in the
box [-10a, 10a]^2 under uniaxial compression 1 MPa, friction tan 30 deg, no fluid pressure; the
exact infinite-medium displacement (:func:`~refstate_dfm.verification.analytic.compression_displacement`)
on the box (Dirichlet), solved in one semi-smooth Newton solve from the closed, stress-free
start (proportional loading: the slip of one step is the slip of the loading path). Mesh: gmsh
with h = a / refinement along the crack, ``h_far`` = 20 h, a size gradient 2.5 h/a (as Sneddon's:
every mesh size halves from one level to the next; the library's fixed gradient 0.25 leaves the
cells at distance d >~ 4h from the crack at ~0.25 d on every level, and the error of that
unrefined far mesh held the observed order at 0.85) and the mesher's ``tip_refinement`` (None:
the library default of ``[mesh]``, 0.5; the tip grading adds (1 - r) a/h fracture cells, so the
crack has (3 - r) a/h of them). Errors:
relative L2 norms (cell-length weighted) of the slip magnitude over the fracture cells farther
than 0.1a from the tips (``error``) and over all cells (``error_tips``), exact slip at the cell
centres; the same norms of the normal contact traction t_n against the exact, uniform sigma_n
(``traction_error``, ``traction_error_tips``; the tangential one is mu |t_n| wherever the discrete
crack slides, so its error is the same), and ``force_error``, the normal force on the crack
relative to sigma_n 2a, minus 1.

Sneddon setup (as in ``tests/test_sneddon.py``, which asserts its rates). A crack of half-length
a in the box [-10a, 10a]^2, fluid pressure p0 as ``p_f``, no matrix pressure, contact on
(friction 0.6). The exact infinite-medium displacement is imposed on the box (Dirichlet): with
zero displacement at 10a the truncation error ~(a/R)^2 (1.6 % at a/h = 20) would swamp the
discretization error below h ~ a/10 (docs/contact_mechanics.md). Meshes: gmsh with
h = h_fracture = a / refinement along the crack, h_far = 20 h and a size gradient 2.5 h/a, so that
every size halves from one level to the next; no tip grading (whatever the ``[mesh]`` default: the
rates of VERIFICATION 3a are those of the ungraded mesh). One unstructured mesh's error scatters by up to a
factor 2 with the mesh alignment near the tips, so a level is solved for the five fixed crack
positions :data:`OFFSETS` (centre shifted by < 0.05a; the exact far field moves with it) and its
error is the geometric mean. Error: relative L2 norm of the opening over fracture cells farther
than 0.1a from the tips (cell-length weighted, exact opening at the cell centres).

Mandel setup (VERIFICATION 1c): perturbed Delaunay triangles of size h (seed 4), MPSA-W + MPFA
(or TPFA) Biot, implicit Euler from the exact undrained state to t = 50 s; west/south rollers,
north rigid plate (rollers with the exact plate displacement), east traction-free and drained.
Errors: relative volume-weighted L2 errors of p and u at the final time.
"""
from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..discretization.bc import ScalarBC
from ..discretization.biot import biot
from ..discretization.mechanics_bc import VectorBC
from ..discretization.mpfa import mpfa
from ..discretization.mpsa import mpsa
from ..discretization.stiffness import isotropic_stiffness
from ..discretization.tpfa import tpfa
from ..equations.contact_mechanics import ContactMechanics, ContactParameters, default_contact_constant
from ..equations.linear_biot import LinearBiot
from ..equations.mechanics import build_mechanics_operators, mechanics_bc
from ..geometry.cleanup import clean_network
from ..geometry.mesher import mesh_network
from ..grids.grid import Grid
from ..grids.mdgrid import FRACTURE_WALL, build_mdgrid
from ..grids.structured import rectangle_triangles
from ..solvers.newton import NewtonOptions
from .analytic import (
    COMPRESSION,
    LAM,
    MANDEL,
    MU,
    P0,
    A,
    E,
    compression_displacement,
    compression_frame,
    compression_slip,
    compression_traction,
    mandel_exact,
    sneddon_displacement,
    sneddon_opening,
)

STAGES = ("mesh", "discretize", "assemble", "solve", "other")

# ------------------------------------------------------------------ 3a Sneddon
T_CHAR = 1.0e6
HALF_WIDTH = 10.0 * A  # box [-10a, 10a]^2: 20a wide
BOX = (-HALF_WIDTH, -HALF_WIDTH, HALF_WIDTH, HALF_WIDTH)
OFFSETS = ((0.0, 0.0), (0.0123, 0.0371), (-0.0291, 0.0177), (0.0417, -0.0213), (-0.011, -0.043))
TIP_EXCLUSION = 0.1  # fraction of a


def _split_seconds(total: float, parts: dict[str, float]) -> dict[str, float]:
    out = {k: float(parts.get(k, 0.0)) for k in STAGES[:-1]}
    out["other"] = float(total - sum(out.values()))
    return out


@dataclass(frozen=True)
class CrackSetup:
    """A straight crack of half-length a in :data:`BOX`, meshed, discretized, with the exact
    far field on the box (:func:`crack_setup`). ``t``: the unit tangent, ``s``: the fracture cell
    centres' coordinate along it, ``values``: the Dirichlet face displacements, ``p_f``: the
    fracture pressure (Sneddon) or None; ``seconds``: ``mesh`` (meshing and grid) and ``discretize``."""

    case: str
    mdg: Any
    ops: Any
    cm: ContactMechanics
    centre: np.ndarray
    t: np.ndarray
    s: np.ndarray
    values: np.ndarray
    p_f: np.ndarray | None
    seconds: dict[str, float]


CRACK_CASES = ("sneddon", "compression")


def crack_setup(case: str, refinement: float, angle_deg: float = 0.0, offset=(0.0, 0.0), *,
                tip_refinement: float | None = 1.0, size_at: Callable[[np.ndarray], np.ndarray] | None = None,
                h_far_factor: float = 20.0, size_gradient: float | None = None, contact: bool = True,
                tip_width: float | None = None) -> CrackSetup:
    """The one setup of the verification cracks (module docstring): ``case`` ``"sneddon"`` (the
    crack at ``angle_deg``, pressure p0 on its walls, friction 0.6) or ``"compression"`` (20 deg
    to the uniaxial load, friction tan 30 deg, no fluid; ``angle_deg`` ignored), centre ``offset``,
    h = a / ``refinement`` along the crack, ``h_far = h_far_factor * h``, the size gradient 2.5 h/a
    (``size_gradient`` None) or a fixed one; ``tip_refinement`` is the mesher's ratio (None: the
    ``[mesh]`` default, 1: off) and ``size_at`` an extra size field (m) combined by min;
    ``tip_width``: MPSA's crack-tip average (:func:`~refstate_dfm.discretization.mpsa.mpsa`; None:
    the plain average, the default)."""
    if case not in CRACK_CASES:
        raise ValueError(f"crack case {case!r} is not one of {CRACK_CASES}")
    t_start = time.perf_counter()
    h = A / refinement
    angle = np.deg2rad(angle_deg)
    t = compression_frame()[0] if case == "compression" else np.array([np.cos(angle), np.sin(angle)])
    centre = np.asarray(offset, dtype=float)
    net, _ = clean_network(np.r_[centre - A * t, centre + A * t][None, :], BOX, 1e-6)
    if tip_refinement is None:
        from ..scene import Mesh

        tip_refinement = Mesh().tip_refinement
    gradient = 2.5 * h / A if size_gradient is None else size_gradient
    trimesh = mesh_network(net, BOX, h, h_far_factor * h, quiet=True, size_gradient=gradient,
                           tip_refinement=None if tip_refinement >= 1.0 else tip_refinement, size_at=size_at)
    mdg = build_mdgrid(trimesh, BOX)
    t_mesh = time.perf_counter()
    g, fr = mdg.matrix, mdg.fracture
    bc = mechanics_bc(mdg, {side: "fixed" for side in ("left", "right", "bottom", "top")})
    stiff = isotropic_stiffness(MU, LAM, g.num_cells)
    ops = build_mechanics_operators(mdg, stiff, bc, disc=mpsa(g, stiff, bc, tip_width=tip_width))
    friction = COMPRESSION["friction"] if case == "compression" else 0.6
    cm = ContactMechanics(ops, ContactParameters(friction=friction, t_char=T_CHAR, contact=contact,
                                                 c=default_contact_constant(E, 2.0 * HALF_WIDTH, T_CHAR)))
    values = np.zeros((g.num_faces, 2))
    outer = (mdg.face_side >= 0) & (mdg.face_side < FRACTURE_WALL)
    xf = g.face_centers[outer] - centre
    values[outer] = (compression_displacement(xf[:, 0], xf[:, 1]) if case == "compression"
                     else sneddon_displacement(xf[:, 0], xf[:, 1], angle))
    p_f = None if case == "compression" else np.full(fr.num_cells, P0)
    return CrackSetup(case=case, mdg=mdg, ops=ops, cm=cm, centre=centre, t=t,
                      s=(fr.cell_centers - centre) @ t, values=values.ravel(), p_f=p_f,
                      seconds={"mesh": t_mesh - t_start, "discretize": time.perf_counter() - t_mesh})


def solve_crack(refinement: int, angle_deg: float = 0.0, offset=(0.0, 0.0), contact: bool = True,
                newton: NewtonOptions = NewtonOptions(), tip_width: float | None = None) -> dict:
    """Mesh, discretize and solve one Sneddon crack (VERIFICATION 3a); the opening error,
    diagnostics and the stage timings (``seconds``); ``tip_width``: MPSA's crack-tip average
    (None: off)."""
    t_start = time.perf_counter()
    st = crack_setup("sneddon", refinement, angle_deg, offset, tip_refinement=1.0, contact=contact,
                     tip_width=tip_width)
    mdg, ops, cm, s = st.mdg, st.ops, st.cm, st.s
    g, fr = mdg.matrix, mdg.fracture
    cm.assemble, t_asm = _timed(cm.assemble)  # every residual/Jacobian evaluation of the Newton solve
    res = cm.solve_step(cm.zeros(), cm.zeros(), st.values, p_f=st.p_f, options=newton)
    sp = cm.split(res.x)
    jump = (ops.jump @ sp["u_m"]).reshape(-1, 2)
    exact = sneddon_opening(s)
    inner = np.abs(s) < (1.0 - TIP_EXCLUSION) * A
    w = fr.cell_volumes[inner]
    err = np.sqrt(np.sum(w * (jump[inner, 1] - exact[inner]) ** 2) / np.sum(w * exact[inner] ** 2))
    out = {
        "error": float(err), "cells": g.num_cells, "fracture_cells": fr.num_cells,
        "unknowns": int(cm.unknowns.total), "iterations": res.iterations, "opening": jump[:, 1], "s": s,
        "lambda_max": float(np.abs(sp["lambda"]).max()) if "lambda" in sp else 0.0,
        "states": cm.states(res.x, cm.zeros(), cm.zeros()),
        # the exact tangential jump is zero; same norm as the opening error
        "tangential_error": float(np.sqrt(np.sum(w * jump[inner, 0] ** 2) / np.sum(w * exact[inner] ** 2))),
    }
    out["seconds"] = _split_seconds(time.perf_counter() - t_start, {
        **st.seconds, "assemble": t_asm[0], "solve": res.seconds_solve})
    return out


def _timed(fun: Callable) -> tuple[Callable, list[float]]:
    """``fun`` wrapped to add its wall time to the returned one-element accumulator."""
    acc = [0.0]

    def wrapped(*args, **kwargs):
        t0 = time.perf_counter()
        try:
            return fun(*args, **kwargs)
        finally:
            acc[0] += time.perf_counter() - t0

    return wrapped, acc


def crack_level(refinement: int, angle_deg: float = 0.0, offsets=OFFSETS, **kwargs) -> dict:
    """One Sneddon level: :func:`solve_crack` at every crack position in ``offsets``; ``error`` is
    the geometric mean of their opening errors, ``seconds`` the summed stage timings."""
    runs = [solve_crack(refinement, angle_deg, off, **kwargs) for off in offsets]
    errs = np.array([r["error"] for r in runs])
    return {"refinement": refinement, "runs": runs, "errors": errs,
            "error": float(np.exp(np.mean(np.log(errs)))),
            "seconds": {k: float(sum(r["seconds"][k] for r in runs)) for k in STAGES}}


# ------------------------------------------------------------------ inclined crack under compression
def solve_compression_crack(refinement: float, offset=(0.0, 0.0), *, tip_refinement: float | None = None,
                            h_far_factor: float = 20.0, size_gradient: float | None = None,
                            newton: NewtonOptions = NewtonOptions(), tip_width: float | None = None) -> dict:
    """Mesh, discretize and solve the inclined crack under compression (module docstring,
    :func:`crack_setup`) with ``refinement`` = a/h; slip and normal-traction errors (tips excluded
    / included; module docstring), the effective crack length ``a_eff``
    (:func:`effective_half_length`), the contact ``traction`` (Nfc, 2: t_t, t_n in Pa),
    diagnostics, stage timings.
    ``tip_refinement``: the mesher's ratio (None: the ``[mesh]`` default); ``size_gradient``:
    None for 2.5 h/a (every mesh size scales with h), a number for a fixed gradient; ``tip_width``:
    MPSA's crack-tip average (None: off)."""
    t_start = time.perf_counter()
    st = crack_setup("compression", refinement, offset=offset, tip_refinement=tip_refinement,
                     h_far_factor=h_far_factor, size_gradient=size_gradient, tip_width=tip_width)
    mdg, ops, cm, s = st.mdg, st.ops, st.cm, st.s
    g, fr = mdg.matrix, mdg.fracture
    cm.assemble, t_asm = _timed(cm.assemble)
    res = cm.solve_step(cm.zeros(), cm.zeros(), st.values, options=newton)
    sp = cm.split(res.x)
    jump = (ops.jump @ sp["u_m"]).reshape(-1, 2)
    exact = compression_slip(s)
    slip = np.abs(jump[:, 0])
    traction = cm.contact_params.t_char * sp["lambda"].reshape(-1, 2)  # (t_t, t_n), Pa
    _, t_n_exact = compression_traction()
    inner = np.abs(s) < (1.0 - TIP_EXCLUSION) * A
    every = np.ones(s.size, dtype=bool)
    w = fr.cell_volumes

    def rel(mask: np.ndarray, value: np.ndarray = slip, ref: np.ndarray = exact) -> float:
        ref = np.broadcast_to(ref, value.shape)
        return float(np.sqrt(np.sum(w[mask] * (value[mask] - ref[mask]) ** 2) / np.sum(w[mask] * ref[mask] ** 2)))

    out = {
        "error": rel(inner), "error_tips": rel(every),
        "traction_error": rel(inner, traction[:, 1], t_n_exact),
        "traction_error_tips": rel(every, traction[:, 1], t_n_exact),
        "force_error": float(np.sum(w * traction[:, 1]) / (t_n_exact * np.sum(w)) - 1.0),
        "traction": traction,
        "a_eff": effective_half_length(s, slip, exact),
        "opening_max": float(np.abs(jump[:, 1]).max()), "cells": g.num_cells, "fracture_cells": fr.num_cells,
        "unknowns": int(cm.unknowns.total), "iterations": res.iterations, "converged": bool(res.converged),
        "slip": slip, "exact": exact, "s": s, "lengths": w,
        "states": cm.states(res.x, cm.zeros(), cm.zeros()),
    }
    out["seconds"] = _split_seconds(time.perf_counter() - t_start, {
        **st.seconds, "assemble": t_asm[0], "solve": res.seconds_solve})
    return out


def compression_refinement(fracture_cells: float, tip_refinement: float | None = None) -> float:
    """The a/h at which the compression crack's mesh has ``fracture_cells`` fracture cells with
    the mesher's ``tip_refinement`` (None: the ``[mesh]`` default): the radical grading
    ``h max(r, sqrt(d/R))`` over d < R = GRADING_RADIUS * 2a adds ``(R/h)(1 - r)`` cells per tip
    (the integral of 1/size), so the crack has ``(2 + 4 GRADING_RADIUS (1 - r)) a/h`` cells
    ((3 - r) a/h at GRADING_RADIUS 0.25; measured: exactly 20 ... 320 at r = 0.2, 0.3, 0.5)."""
    from ..geometry.mesher import GRADING_RADIUS
    from ..scene import Mesh

    r = Mesh().tip_refinement if tip_refinement is None else float(tip_refinement)
    return float(fracture_cells) / (2.0 + 4.0 * GRADING_RADIUS * (1.0 - min(r, 1.0)))


def effective_half_length(s: np.ndarray, slip: np.ndarray, exact: np.ndarray, reach: float = 0.9) -> float:
    """The half-length a_eff of the least-squares fit slip^2 ~ c^2 (a_eff^2 - s^2) over the cells
    with |s| <= ``reach`` a (the slip profile of a crack of half-length a_eff; ``exact`` only
    selects the cells). a_eff - a measures the tips' compliance error."""
    m = (np.abs(s) <= reach * A) & (exact > 0)
    coef, *_ = np.linalg.lstsq(np.column_stack([np.ones(m.sum()), -s[m] ** 2]), slip[m] ** 2, rcond=None)
    return float(np.sqrt(coef[0] / coef[1]))


def compression_level(refinement: int, offsets=OFFSETS, **kwargs) -> dict:
    """One level of the compression crack: :func:`solve_compression_crack` at every crack
    position in ``offsets``; ``error`` / ``error_tips`` are the geometric means over them."""
    runs = [solve_compression_crack(refinement, off, **kwargs) for off in offsets]
    out = {"refinement": refinement, "runs": runs,
           "fracture_cells": int(np.mean([r["fracture_cells"] for r in runs]))}
    for key in ("error", "error_tips", "traction_error", "traction_error_tips"):
        out[key] = float(np.exp(np.mean(np.log([r[key] for r in runs]))))
    out["a_eff"] = float(np.mean([r["a_eff"] for r in runs]))
    out["seconds"] = {k: float(sum(r["seconds"][k] for r in runs)) for k in STAGES}
    return out


# ------------------------------------------------------------------ 1c Mandel
def box_sides(g: Grid, box) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Boolean masks of the boundary faces on the left, right, bottom and top of ``box``."""
    x0, y0, x1, y1 = box
    xf, bnd = g.face_centers, g.boundary_faces
    tol = 1e-9 * max(x1 - x0, y1 - y0)
    return (bnd & (xf[:, 0] < x0 + tol), bnd & (xf[:, 0] > x1 - tol),
            bnd & (xf[:, 1] < y0 + tol), bnd & (xf[:, 1] > y1 - tol))


FLOW_DISCRETIZATIONS = {"mpfa": mpfa, "tpfa": tpfa}


def mandel(h: float, dt: float, t_end: float = 50.0, *, flow: str = "mpfa", backend: str = "scipy") -> dict:
    """Mandel's problem (VERIFICATION 1c) on ``h`` triangles with ``dt`` steps to ``t_end``.

    ``flow``: the Darcy discretization ("mpfa" or "tpfa"; mechanics is always MPSA-W).
    ``backend``: the direct solver (:mod:`refstate_dfm.solvers.linear`); the Biot matrix is
    factorized once. Returns the grid, ``p_error``, ``u_error``, ``steps`` and ``seconds``.
    """
    if flow not in FLOW_DISCRETIZATIONS:
        raise ValueError(f"flow discretization {flow!r} is not one of {tuple(FLOW_DISCRETIZATIONS)}")
    t_start = time.perf_counter()
    a, b = MANDEL["a"], MANDEL["b"]
    box = (0.0, 0.0, a, b)
    g = rectangle_triangles(int(round(a / h)), int(round(b / h)), box=box, perturbation=0.2,
                            pattern="delaunay", seed=4)
    t_mesh = time.perf_counter()
    nc, nf = g.num_cells, g.num_faces
    west, east, south, north = box_sides(g, box)
    # west/south rollers; north: rigid plate = rollers with the exact plate displacement as u_n;
    # east traction-free and drained
    bcu = VectorBC.from_faces(g, rollers=west | south | north, neumann=east & ~(south | north))
    bcp = ScalarBC.from_faces(g, dirichlet_faces=np.flatnonzero(east),
                              neumann_faces=np.flatnonzero(west | south | north))
    d = biot(g, isotropic_stiffness(MANDEL["mu"], MANDEL["lam"], nc), 1.0, bcu)
    fl = FLOW_DISCRETIZATIONS[flow](g, MANDEL["k"] / MANDEL["muf"], bcp)
    t_disc = time.perf_counter()

    def gu(t):
        v = np.zeros((nf, 2))
        v[north, 0] = mandel_exact(np.array([0.0]), np.array([b]), t)[1][0, 1]  # n = +y on north
        return v.ravel()

    xc = g.cell_centers
    p, u = mandel_exact(xc[:, 0], xc[:, 1], 0.0)  # exact undrained state
    u = u.ravel()
    t0 = time.perf_counter()
    st = LinearBiot(d, fl, dt=dt, storage=MANDEL["S"], backend=backend)
    t_asm = time.perf_counter() - t0
    t_sol = 0.0
    t, gprev = 0.0, gu(0.0)
    steps = int(round(t_end / dt))
    for _ in range(steps):
        t += dt
        gnew = gu(t)
        t0 = time.perf_counter()
        rhs = st.rhs(u, p, bc_u=gnew, bc_u_prev=gprev, bc_p=np.zeros(nf))
        t1 = time.perf_counter()
        u, p = st.solve(rhs)  # the first call factorizes
        t_asm += t1 - t0
        t_sol += time.perf_counter() - t1
        gprev = gnew
    pe, ue = mandel_exact(xc[:, 0], xc[:, 1], t)
    V = g.cell_volumes
    ep = np.sqrt(np.sum(V * (p - pe) ** 2) / np.sum(V * pe**2))
    eu = np.sqrt(np.sum(V[:, None] * (u.reshape(-1, 2) - ue) ** 2) / np.sum(V[:, None] * ue**2))
    seconds = _split_seconds(time.perf_counter() - t_start, {
        "mesh": t_mesh - t_start, "discretize": t_disc - t_mesh, "assemble": t_asm, "solve": t_sol})
    return {"grid": g, "p_error": float(ep), "u_error": float(eu), "steps": steps,
            "unknowns": 3 * nc, "seconds": seconds}
