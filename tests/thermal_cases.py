"""Closed-form thermal cases (``test_thermal_verification.py``): scenes, tensor meshes, exact solutions.

Every case runs on the library's own model (``refstate_dfm.build``) with the ``thermal`` effect on,
on a tensor-product lattice of right triangles (``tensor_mdgrid``: given x and y node lines, a
fracture along a lattice line) so that the mesh size of a ladder level is known exactly and
the 1D solutions are sampled without the noise of an unstructured mesh.

The material numbers are the scene defaults (granite-like rock, water) unless a case says
otherwise; ``heat_capacity`` / ``conductivity`` restate the laws of ``constitutive/thermal.py``
(C = phi rho_f c_f + (1 - phi) rho_s c_s, k = phi k_f + (1 - phi) k_s) from the scene numbers, so
that the exact solutions do not depend on the code under test.
"""
from __future__ import annotations

import time
from types import SimpleNamespace

import numpy as np
from scipy.special import erfc, erfcx

import refstate_dfm as rd
from refstate_dfm.grids.mdgrid import build_mdgrid

# ------------------------------------------------------------------ meshes


def tensor_mdgrid(xs, ys, fracture_y: float | None = None):
    """Mixed-dimensional grid of the lattice ``xs`` x ``ys`` (node lines, increasing), every
    lattice rectangle split into two right triangles along the same diagonal; with
    ``fracture_y`` (one of the ``ys``, not the first or last) a fracture along that whole line."""
    xs, ys = np.asarray(xs, dtype=float), np.asarray(ys, dtype=float)
    nx, ny = xs.size - 1, ys.size - 1
    X, Y = np.meshgrid(xs, ys, indexing="xy")
    pts = np.column_stack([X.ravel(), Y.ravel()])
    ci, cj = np.meshgrid(np.arange(nx), np.arange(ny), indexing="xy")
    n00 = (cj * (nx + 1) + ci).ravel()
    n10, n01, n11 = n00 + 1, n00 + nx + 1, n00 + nx + 2
    tri = np.vstack([np.column_stack([n00, n10, n11]), np.column_stack([n00, n11, n01])])
    edges = np.zeros((0, 2), dtype=int)
    if fracture_y is not None:
        (j,) = np.flatnonzero(np.isclose(ys, fracture_y, rtol=0.0, atol=1e-12 * np.ptp(ys)))
        assert 0 < j < ny, "the fracture line must be an interior lattice line"
        i = np.arange(nx)
        edges = np.column_stack([j * (nx + 1) + i, j * (nx + 1) + i + 1])
    mesh = SimpleNamespace(points=pts, triangles=tri, fracture_edges=edges,
                           fracture_polyline=np.zeros(edges.shape[0], dtype=int))
    return build_mdgrid(mesh, (xs[0], ys[0], xs[-1], ys[-1]))


# ------------------------------------------------------------------ material numbers


def heat_capacity(scene) -> float:
    """C = phi rho_f c_f + (1 - phi) rho_s c_s of the scene (J/(m^3 K)), fluid at its reference density."""
    r, f = scene.rock, scene.fluid
    return r.porosity * f.density * f.specific_heat + (1.0 - r.porosity) * r.density * r.specific_heat


def conductivity(scene) -> float:
    """k = phi k_f + (1 - phi) k_s of the scene (W/(m K))."""
    r, f = scene.rock, scene.fluid
    return r.porosity * f.thermal_conductivity + (1.0 - r.porosity) * r.thermal_conductivity


def reference_at(model, temperature: float):
    """The stress-free reference X0 = 0 of ``model`` with T0 (and T_f0) = ``temperature``."""
    ref = model.zero_reference()
    ref.values["T"] = np.full(model.mdg.matrix.num_cells, float(temperature))
    if model.has_fractures:
        ref.values["T_f"] = np.full(model.mdg.fracture.num_cells, float(temperature))
    return ref


def march(model, ref, end_time: float, steps: int, x0=None, params=None) -> tuple[np.ndarray, list[int]]:
    """``steps`` implicit-Euler steps of equal size to ``end_time``: (final increments, Newton
    iterations per step). Every step must converge."""
    x = np.zeros(model.unknowns.total) if x0 is None else x0
    its = []
    for _ in range(steps):
        res = model.solve_step(ref, end_time / steps, dx_prev=x, params=params)
        assert res.converged, f"Newton failed: {res.history[-1] if res.history else res}"
        its.append(res.iterations)
        x = res.x
    return x, its


def rel_l2(weights, value, exact, scale) -> float:
    """sqrt(sum w (value - exact)^2 / sum w) / scale."""
    w = np.asarray(weights, dtype=float)
    return float(np.sqrt(np.sum(w * (value - exact) ** 2) / np.sum(w)) / scale)


def rates(h, errors) -> np.ndarray:
    """Observed orders log(e_i / e_{i+1}) / log(h_i / h_{i+1}) between consecutive levels."""
    h, e = np.asarray(h, dtype=float), np.asarray(errors, dtype=float)
    return np.log(e[:-1] / e[1:]) / np.log(h[:-1] / h[1:])


# ------------------------------------------------------------------ case 1: transient conduction

CONDUCTION = dict(length=1.0, width=0.05, T_i=350.0, T_1=300.0, fourier=0.02)


def conduction_scene() -> str:
    """A 1 m x 5 cm bar, no flow (one pressure side only to pin p; impermeable rock), insulated
    except the left end held at T_1; the fluid does not expand (decoupled from the flow)."""
    c = CONDUCTION
    return f"""
[domain]
box = [0.0, 0.0, {c['length']}, {c['width']}]
[effects]
mechanics = false
gravity = false
fluid_compressibility = false
thermal = true
[rock]
permeability = 1e-20
[fluid]
thermal_expansion = 0.0
[loads]
hydrostatic = false
surface_temperature = {c['T_i']}
geothermal_gradient = 0.0
[boundary]
flow = "no_flow"
heat = "insulated"
[boundary.left]
flow = {{ pressure = 0.0 }}
heat = {{ temperature = {c['T_1']} }}
"""


def conduction_exact(x, t, kappa):
    c = CONDUCTION
    return c["T_i"] + (c["T_1"] - c["T_i"]) * erfc(x / (2.0 * np.sqrt(kappa * t)))


def conduction_run(nx: int, steps: int) -> dict:
    """The bar on an nx x 1 lattice, marched to t = fourier L^2 / kappa in ``steps`` steps:
    the cell temperatures, the exact ones, the weights, kappa, t and the wall time."""
    c = CONDUCTION
    t0 = time.perf_counter()
    scene = rd.load_scene_text(conduction_scene())
    mdg = tensor_mdgrid(np.linspace(0.0, c["length"], nx + 1), [0.0, c["width"]])
    model = rd.build(scene, mdg=mdg)
    kappa = conductivity(scene) / heat_capacity(scene)
    end = c["fourier"] * c["length"] ** 2 / kappa
    ref = reference_at(model, c["T_i"])
    x, its = march(model, ref, end, steps)
    f = model.fields(ref, x)
    xc = f["cell_centers"][:, 0]
    return dict(T=f["temperature"], exact=conduction_exact(xc, end, kappa), weights=model.mdg.matrix.cell_volumes,
                kappa=kappa, time=end, newton=its, seconds=time.perf_counter() - t0,
                pressure=f["pressure"])


# ------------------------------------------------------------------ case 2: Ogata-Banks

ADVECTION = dict(length=1.0, width=0.05, T_i=350.0, T_in=300.0, peclet=50.0, front=0.5, courant=1.0)


def advection_scene() -> str:
    """A 1 m x 5 cm bar with uniform Darcy flow left to right (pressure left/right, no flow
    top/bottom, permeability 1e-12 m^2), cold inflow T_in through the left side, the right side
    insulated (outflow carries the cell temperature). The pressure drop gives the global Peclet
    number ``peclet`` = rho_f c_f q L / k."""
    c = ADVECTION
    base = rd.load_scene_text(_advection_text(0.0))
    q = c["peclet"] * conductivity(base) / (base.fluid.density * base.fluid.specific_heat * c["length"])
    dp = q * base.fluid.viscosity * c["length"] / base.rock.permeability
    return _advection_text(dp)


def _advection_text(dp: float) -> str:
    c = ADVECTION
    return f"""
[domain]
box = [0.0, 0.0, {c['length']}, {c['width']}]
[effects]
mechanics = false
gravity = false
fluid_compressibility = false
thermal = true
[rock]
permeability = 1e-12
[fluid]
thermal_expansion = 0.0
[loads]
hydrostatic = false
surface_temperature = {c['T_i']}
geothermal_gradient = 0.0
[boundary]
flow = "no_flow"
heat = "insulated"
[boundary.left]
flow = {{ pressure = {dp!r} }}
heat = {{ temperature = {c['T_in']} }}
[boundary.right]
flow = {{ pressure = 0.0 }}
"""


def ogata_banks(x, t, velocity, diffusivity):
    """Ogata & Banks (1961): c(0, t) = 1, c(x, 0) = 0 on x > 0 for c_t + V c_x = D c_xx:
    c = (erfc((x - V t) / (2 sqrt(D t))) + exp(V x / D) erfc((x + V t) / (2 sqrt(D t)))) / 2,
    the second term written with erfcx (no overflow of exp(V x / D))."""
    s = 2.0 * np.sqrt(diffusivity * t)
    a, b = (x - velocity * t) / s, (x + velocity * t) / s
    return 0.5 * (erfc(a) + erfcx(b) * np.exp(velocity * x / diffusivity - b**2))


def advection_run(nx: int) -> dict:
    """The bar on an nx x 1 lattice, marched until the front has moved ``front`` L with the
    Courant number ``courant`` (V dt / h; V = rho_f c_f q / C the thermal front velocity)."""
    c = ADVECTION
    t0 = time.perf_counter()
    scene = rd.load_scene_text(advection_scene())
    mdg = tensor_mdgrid(np.linspace(0.0, c["length"], nx + 1), [0.0, c["width"]])
    model = rd.build(scene, mdg=mdg)
    C, k = heat_capacity(scene), conductivity(scene)
    cw = scene.fluid.density * scene.fluid.specific_heat
    dp = scene.boundary.left.flow.value
    q = scene.rock.permeability / scene.fluid.viscosity * dp / c["length"]
    V, D = cw * q / C, k / C
    end = c["front"] * c["length"] / V
    h = c["length"] / nx
    steps = int(round(end * V / (c["courant"] * h)))
    ref = reference_at(model, c["T_i"])
    x, its = march(model, ref, end, steps)
    f = model.fields(ref, x)
    xc = f["cell_centers"][:, 0]
    exact = c["T_i"] + (c["T_in"] - c["T_i"]) * ogata_banks(xc, end, V, D)
    darcy = model.darcy_flux(ref, x) / scene.fluid.viscosity  # m^2/s per face
    g = model.mdg.matrix
    vertical = np.abs(g.face_normals[:, 0]) > 0.5 * g.face_areas  # faces x = const
    qx = darcy[vertical] / g.face_normals[vertical, 0]
    return dict(T=f["temperature"], exact=exact, weights=g.cell_volumes, h=h, steps=steps, newton=its,
                velocity=V, diffusivity=D, time=end, q=q, q_faces=qx, peclet_cell=cw * q * h / k,
                seconds=time.perf_counter() - t0)


# ------------------------------------------------------------------ case 3: heated box

BOX = dict(T_i=400.0, dT=-50.0)


def heated_box_scene(top: str = '"rollers"', mesh: float = 2.0) -> str:
    """A 10 m square at rest (no gravity, no lithostatic or hydrostatic loads), rollers on every
    side but ``top``, pressure 0 and temperature T_i + dT on every side."""
    c = BOX
    return f"""
[domain]
box = [0.0, 0.0, 10.0, 10.0]
[mesh]
h_fracture = {mesh}
h_far = {mesh}
[effects]
gravity = false
thermal = true
[loads]
hydrostatic = false
lithostatic = false
surface_temperature = {c['T_i']}
geothermal_gradient = 0.0
[boundary]
mechanics = "rollers"
flow = {{ pressure = 0.0 }}
heat = {{ temperature = {c['T_i'] + c['dT']} }}
[boundary.top]
mechanics = {top}
"""


# ------------------------------------------------------------------ case 4: Lauwerier

LAUWERIER = dict(T_i=420.0, T_in=300.0, peclet=120.0, aperture=1e-4, penetration=1.0, reach=2.5, depth=4.0,
                 courant=1.0)


def lauwerier_scene(length: float, depth: float) -> str:
    """A box [0, length] x [-depth, depth] cut by a fracture along y = 0 from side to side:
    impermeable rock and interface (no leak-off), mechanics off (constant aperture), no flow and
    insulated on the left, top and bottom, pressure 0 and insulated on the right (the outflow
    carries the fracture temperature); the injection (``lauwerier_params``) feeds the first
    fracture cell."""
    c = LAUWERIER
    return f"""
[domain]
box = [0.0, {-depth}, {length}, {depth}]
[fractures]
segments = [[0.0, 0.0, {length}, 0.0]]
[effects]
mechanics = false
gravity = false
fluid_compressibility = false
thermal = true
[rock]
permeability = 1e-24
[fracture]
normal_permeability = 1e-24
residual_aperture = {c['aperture']}
[fluid]
thermal_expansion = 0.0
[loads]
hydrostatic = false
surface_temperature = {c['T_i']}
geothermal_gradient = 0.0
[boundary]
flow = "no_flow"
heat = "insulated"
[boundary.right]
flow = {{ pressure = 0.0 }}
"""


def lauwerier(x, t, *, q: float, cw: float, k: float, kappa: float, aperture: float):
    """Lauwerier (1955), fracture temperature (T - T_i) / (T_in - T_i) at x, t:

        erfc(k x / (cw q sqrt(kappa (t - aperture x / q))))  for t > aperture x / q, else 0,

    q the volumetric flow rate in the fracture per unit depth (m^2/s), cw = rho_f c_f, k and
    kappa the conductivity and diffusivity of the (saturated, immobile) rock, heat conducted
    into both walls, perpendicular to the fracture only."""
    tau = t - aperture * x / q
    arg = k * x / (cw * q * np.sqrt(kappa * np.maximum(tau, 1e-300)))
    return np.where(tau > 0, erfc(arg), 0.0)


def lauwerier_geometry() -> dict:
    """Length and depth of the box from the case numbers: the penetration depth s = sqrt(kappa t)
    sets t; the front reaches x_f = Pe s (erfc(1) there) and the box is ``reach`` x_f long and
    ``depth`` s deep on each side."""
    c = LAUWERIER
    s = c["penetration"]
    return dict(length=c["reach"] * c["peclet"] * s, depth=c["depth"] * s)


def lauwerier_run(nx: int, ny: int) -> dict:
    """The Lauwerier case on an nx x (2 ny) lattice (uniform in x and in y), run forward by
    ``Model.run`` with the injection (rate q rho_f at T_in into the first fracture cell) and
    the steps dt = t / steps of the front's Courant number ``courant`` at t (x_f ~ sqrt(t))."""
    c = LAUWERIER
    t0 = time.perf_counter()
    geo = lauwerier_geometry()
    length, depth = geo["length"], geo["depth"]
    scene = rd.load_scene_text(lauwerier_scene(length, depth))
    mdg = tensor_mdgrid(np.linspace(0.0, length, nx + 1), np.linspace(-depth, depth, 2 * ny + 1), fracture_y=0.0)
    model = rd.build(scene, mdg=mdg)
    C, k = heat_capacity(scene), conductivity(scene)
    cw = scene.fluid.density * scene.fluid.specific_heat
    kappa = k / C
    end = c["penetration"] ** 2 / kappa
    q = c["peclet"] * k / cw  # m^2/s
    fr = model.mdg.fracture
    first = int(np.argmin(fr.cell_centers[:, 0]))
    # x_f = Pe sqrt(kappa t): the front speed at the end is x_f / (2 t); Courant number by it
    h = length / nx
    steps = int(round(c["peclet"] * c["penetration"] / 2.0 / (c["courant"] * h)))
    ref = reference_at(model, c["T_i"])
    injection = {"fracture_cell": first, "rate": q * scene.fluid.density, "temperature": c["T_in"]}  # kg/s per m
    run = model.run(ref, end_time=end, time_step=end / steps, injection=injection)
    assert run.injection == ("fracture", first) and len(run.states) == steps
    assert abs(run.final.time - end) <= 1e-9 * end
    x, its = run.final.dx, [s.newton_iterations for s in run.states]
    f = model.fields(ref, x)
    xf = f["fracture_cell_centers"][:, 0]
    a = float(np.mean(f["aperture_hydr"]))
    exact = c["T_i"] + (c["T_in"] - c["T_i"]) * lauwerier(xf, end, q=q, cw=cw, k=k, kappa=kappa, aperture=a)
    return dict(T_f=f["fracture_temperature"], exact=exact, weights=fr.cell_volumes, x=xf, h=h, hy=depth / ny,
                steps=steps, newton=its, time=end, q=q, aperture=a, seconds=time.perf_counter() - t0,
                model=model, ref=ref, dx=x)
