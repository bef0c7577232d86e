# ---
# jupyter:
#   jupytext:
#     formats: py:percent
#     text_representation:
#       extension: .py
#       format_name: percent
#   kernelspec:
#     display_name: Python 3
#     language: python
#     name: python3
# ---

# %% [markdown]
# # Salt Cove: a consistent initial state for a fractured reservoir
#
# This notebook reproduces the numerical study of the paper (Section 4): the vertical variant of
# the Salt Cove fracture network in a 1 km x 1 km block at 3-4 km depth, loaded by its own weight
# (lithostatic vertical stress, horizontal stress 25 % of it) and a hydrostatic pore pressure.
# We reconstruct the equilibrated reference state X0 with the fixed-point initializer (paper
# Algorithm 1), compare it with the naive initialization, study its dependence on the friction
# path, ask what the pressure datum does, and run a short injection from X0.
#
# The network file is not redistributed; set `REFSTATE_DFM_DATA` to a directory that holds
# `salt_cove_fractures_vertical.csv` (see `refstate_dfm.data`).
#
# **Resolution.** `coarse` (4 m at the fractures, 60 m far away) runs in about two minutes on two
# cores; `paper` (1 m / 30 m) is the paper's mesh. Select it with `SALT_COVE_RESOLUTION`.

# %%
import json
import os
import time
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.collections import LineCollection
from matplotlib.figure import Figure
from matplotlib.tri import Triangulation
from scipy.spatial import cKDTree

import refstate_dfm as rd
from refstate_dfm.io.plotting import (
    network_bbox,
    plot_cell_field,
    plot_fracture_field,
    plot_history,
    plot_mesh,
    plot_network,
)

# %% [markdown]
# The scenes are looked up next to this file (`examples/scenes/`, when it runs as a script), in
# `scenes/` or `examples/scenes/` below the working directory (Jupyter runs a notebook in its
# own folder), and finally in the scenes shipped with the package (`refstate_dfm/scenes/`).

# %%
def find_scene(name: str = "salt_cove.toml"):
    """The scene file ``name`` (``refstate_dfm.data.find_scene``): next to this file when run as
    a script, below the working directory, or shipped with the package. (Self-contained: the tests
    execute this cell alone.)"""
    from pathlib import Path

    from refstate_dfm.data import find_scene as lookup

    return lookup(name, near=Path(__file__).resolve().parent if "__file__" in globals() else None)


# %%
resolution = os.environ.get("SALT_COVE_RESOLUTION", "coarse")
MESHES = {"coarse": {"mesh.h_fracture": 4.0, "mesh.h_far": 60.0},
          "paper": {"mesh.h_fracture": 1.0, "mesh.h_far": 30.0}}
if resolution not in MESHES:
    raise ValueError(f"SALT_COVE_RESOLUTION must be one of {sorted(MESHES)}, got {resolution!r}")
overrides = MESHES[resolution]

out_dir = Path(os.environ.get("SALT_COVE_OUT", "salt_cove_output"))
out_dir.mkdir(parents=True, exist_ok=True)
scene_path = find_scene("salt_cove.toml")
wall = {}
results = {"resolution": resolution, "mesh": overrides}
print(f"resolution {resolution}: {overrides}; scene {scene_path}; output in {out_dir.resolve()}")

# %% [markdown]
# ## 1. Setup
#
# The scene file `salt_cove.toml` holds the paper's values. The pore pressure is hydrostatic
# from the top of the domain (datum y = -3000 m), as in the paper's runs; Section 6 discusses
# the datum at the surface.

# %%
t0 = time.perf_counter()
scene = rd.load_scene(scene_path, overrides=overrides)
model = rd.build(scene)
wall["build"] = time.perf_counter() - t0
r, fr_par, fl, ld = scene.rock, scene.fracture, scene.fluid, scene.loads
print(f"domain box (xmin, ymin, xmax, ymax) = {scene.domain.box} m")
print(f"rock: G = {r.shear_modulus / 1e9:.2f} GPa, lambda = {r.lame_lambda / 1e9:.2f} GPa, alpha = {r.biot_alpha}, "
      f"phi0 = {r.porosity}, K = {r.permeability:.3g} m^2, rho_b = {r.density} kg/m^3")
print(f"fractures: mu = {fr_par.friction}, dilation angle = {fr_par.dilation_angle} rad, "
      f"residual aperture = {fr_par.residual_aperture} m, reference aperture = {fr_par.reference_aperture} m")
print(f"fluid: rho_w = {fl.density} kg/m^3, viscosity = {fl.viscosity} Pa s, "
      f"compressibility = {fl.compressibility} 1/Pa")
print(f"loads: g = {ld.gravity} m/s^2, lithostatic = {ld.lithostatic}, sxx/syy = {ld.horizontal_stress_ratio}, "
      f"hydrostatic datum y = {ld.hydrostatic_datum} m")
print("cleaning:", model.mesh_report.cleaning.to_dict())
print("mesh:", model.mdg.summary())
print("unknowns:", model.dofs())
results["dofs"] = model.dofs()["total"]

# %% [markdown]
# ## 2. Network and mesh
#
# The cleaned network (merged near-duplicate points, snapped intersections) and the conforming
# triangulation; the zoom shows the refinement towards the fractures.

# %%
mdg = model.mdg
net = model.mesh_report.network
plot_network(net, out_dir / "network.png", box=mdg.box)
fr_nodes = np.asarray(mdg.fracture.nodes)
zoom = network_bbox(fr_nodes, pad=0.02)
cx, cy = 0.5 * (zoom[0] + zoom[2]), 0.5 * (zoom[1] + zoom[3])
small_zoom = (cx - 60.0, cy - 60.0, cx + 60.0, cy + 60.0)
plot_mesh(mdg, out_dir / "mesh.png", zoom_box=small_zoom)
print("network bounding box:", tuple(round(v, 1) for v in zoom))

# %% [markdown]
# ## 3. The fixed-point initializer
#
# Each iteration solves one pseudo time step (one year) of the full model from dX = 0 around the
# current reference and adds the increment to X0. It stops when the scaled increment is below the
# tolerance, Newton needs at most one iteration and no contact state changes.

# %%
t0 = time.perf_counter()
init = model.initialize()
wall["initialize"] = time.perf_counter() - t0
print(f"converged: {init.converged} ({init.stop_reason}), {len(init.history)} iterations, "
      f"{wall['initialize']:.1f} s")
print(f"{'it':>3} {'|D dX|':>10} {'Newton':>7} {'open':>5} {'stick':>6} {'slip':>5} {'changed':>8}")
for h in init.history:
    print(f"{h.iteration:>3} {h.increment_norm:10.3e} {h.newton_iterations:>7} {h.open:>5} {h.stick:>6} "
          f"{h.slip:>5} {h.changed:>8}")
plot_history(init, out_dir / "history.png")
results.update(converged=bool(init.converged), stop_reason=init.stop_reason, iterations=len(init.history),
               newton_iterations=[int(h.newton_iterations) for h in init.history])

# %% [markdown]
# ## 4. The equilibrated state
#
# **Consistent vs naive.** At the fixed point the constitutive laws are expanded around X0, so
# the mechanical aperture and the porosity equal their measured reference values
# (a_mech = reference aperture = 0, phi = phi0) by construction. The naive method keeps X0 = 0
# and applies the loads at once (pressure held hydrostatic in its first step, like the fixed
# point's first guess); its apertures and porosity are then relative to the stress-free state:
# the slip accumulated while loading dilates the gap (tan(0.1) |[u]_t|) and opens apertures far
# beyond the measured residual aperture, and the compaction lowers the porosity.

# %%
f0 = model.fields(init.reference)
a0, phi0 = f0["aperture_mech"], f0["porosity"]
cs = np.bincount(f0["contact_state"].astype(int), minlength=3)
print(f"fixed point: a_mech in [{a0.min():.3e}, {a0.max():.3e}] m, porosity in [{phi0.min():.5f}, {phi0.max():.5f}]; "
      f"open/stick/slip = {cs.tolist()}")
results.update(a_mech_min=float(a0.min()), a_mech_max=float(a0.max()), porosity_min=float(phi0.min()),
               porosity_max=float(phi0.max()), contact_counts=cs.tolist(), porosity_reference=float(r.porosity))

t0 = time.perf_counter()
with np.errstate(all="ignore"):  # a failing Newton step overflows on its way to the diagnosis
    naive = model.initialize(method="naive")
wall["naive"] = time.perf_counter() - t0
print(f"naive: converged = {naive.converged} ({naive.stop_reason}), {len(naive.history)} steps")
results["naive_converged"] = bool(naive.converged)
results["naive_stop_reason"] = naive.stop_reason
assert naive.converged, naive.stop_reason
fn = model.fields(naive.reference)
an = fn["aperture_mech"]
print(f"naive: a_mech min/median/max {an.min():.3e} / {np.median(an):.3e} / {an.max():.3e} m, "
      f"a_hydr max {fn['aperture_hydr'].max():.3e} m (fixed point: {f0['aperture_hydr'].max():.3e} m everywhere); "
      f"porosity in [{fn['porosity'].min():.5f}, {fn['porosity'].max():.5f}] (measured {r.porosity}); "
      f"{np.count_nonzero(an > 0)} of {an.size} fracture cells with a_mech > 0 (shear dilation of the "
      f"slip measured from the stress-free state)")
results.update(naive_a_mech_max=float(an.max()), naive_a_mech_median=float(np.median(an)),
               naive_cells_dilated=int(np.count_nonzero(an > 0)),
               naive_porosity_min=float(fn["porosity"].min()), naive_porosity_max=float(fn["porosity"].max()))
plot_cell_field(mdg, fn["porosity"], out_dir / "porosity_naive.png", label="naive porosity [-]", cmap="viridis")
plot_fracture_field(mdg, fn["aperture_hydr"], out_dir / "aperture_naive.png", label="naive a_hydr [m]")
plot_fracture_field(mdg, a0, out_dir / "aperture_fixed_point.png", label="fixed-point a_mech [m]")

# %% [markdown]
# **Background deformation, fracture pressure, slip tendency.** The reference displacement u0
# is dominated by the compaction of the column under its own weight far from the network, and
# perturbed by the fractures near it. Slip tendency |t_t| / (mu |t_n|) = 1 marks cells at the
# Coulomb limit.

# %%
u0 = f0["displacement"]
umag = np.linalg.norm(u0, axis=1)
plot_cell_field(mdg, umag, out_dir / "u0_domain.png", label="|u0| [m]")
plot_cell_field(mdg, umag, out_dir / "u0_network.png", label="|u0| [m] (network)", zoom_box=zoom)
plot_fracture_field(mdg, f0["fracture_pressure"] / 1e6, out_dir / "fracture_pressure.png",
                    label="fracture pressure [MPa]")
tt, tn = f0["traction"][:, 0], f0["traction"][:, 1]
slip_tendency = np.abs(tt) / np.maximum(fr_par.friction * np.abs(tn), 1e-30)
plot_fracture_field(mdg, slip_tendency, out_dir / "slip_tendency.png", label="slip tendency |t_t|/(mu |t_n|) [-]",
                    cmap="plasma")
print(f"|u0| in [{umag.min():.4f}, {umag.max():.4f}] m; fracture pressure in "
      f"[{f0['fracture_pressure'].min() / 1e6:.2f}, {f0['fracture_pressure'].max() / 1e6:.2f}] MPa")
print(f"normal traction in [{tn.min() / 1e6:.2f}, {tn.max() / 1e6:.2f}] MPa (compression negative); "
      f"slip tendency: median {np.median(slip_tendency):.3f}, max {slip_tendency.max():.3f}")
results.update(u0_max=float(umag.max()), slip_tendency_max=float(slip_tendency.max()),
               slip_tendency_median=float(np.median(slip_tendency)))

# %% [markdown]
# A 3D-style rendering of |u0| with pyvista (offscreen). If no OpenGL context is available the
# cell prints that and the notebook continues.

# %%
os.environ.setdefault("VTK_DEFAULT_OPENGL_WINDOW", "vtkEGLRenderWindow")
try:
    import pyvista as pv

    pv.OFF_SCREEN = True
    g = mdg.matrix
    pts3 = np.column_stack([g.nodes[:, 0], g.nodes[:, 1], np.zeros(len(g.nodes))])
    tris = np.asarray(g.cell_nodes, dtype=np.int64)
    cells = np.column_stack([np.full(len(tris), 3), tris]).ravel()
    grid = pv.UnstructuredGrid(cells, np.full(len(tris), pv.CellType.TRIANGLE, dtype=np.uint8), pts3)
    grid.cell_data["u0 magnitude [m]"] = umag
    plotter = pv.Plotter(off_screen=True, window_size=(900, 800))
    plotter.add_mesh(grid, scalars="u0 magnitude [m]", cmap="magma",
                     scalar_bar_args={"title": "u0 magnitude [m]"})
    fseg = np.asarray(mdg.fracture.nodes)[np.asarray(mdg.fracture.cell_nodes)]
    lines = pv.line_segments_from_points(np.column_stack([fseg.reshape(-1, 2), np.full(fseg.size // 2, 1.0)]))
    plotter.add_mesh(lines, color="white", line_width=1)
    plotter.view_xy()
    plotter.screenshot(str(out_dir / "u0_pyvista.png"))
    plotter.close()
    results["pyvista"] = True
    print("pyvista rendering written to", out_dir / "u0_pyvista.png")
except Exception as e:  # no OpenGL / no pyvista: report and continue
    results["pyvista"] = False
    print(f"pyvista could not render here ({type(e).__name__}: {e}); skipping the rendering")

# %% [markdown]
# ## 5. Path dependence (paper Figure 3)
#
# The fixed point is not unique: frictional contact remembers the path. We start with friction
# 0.0, 0.5 and 0.6, restore 0.6 after three iterations, and compare the reconstructed states with
# the one obtained at constant friction 0.6 (Section 3). Far field: matrix cells more than 100 m
# from any fracture node or cell centre; near field: less than 10 m. Displacements are compared
# directly (the rigid modes are fixed), stresses by the Frobenius norm of the difference, which
# is insensitive to rigid motions.

# %%
runs = {0.6: init}
for mu in (0.0, 0.5):
    t0 = time.perf_counter()
    runs[mu] = model.initialize(schedule={"fracture.friction": (mu, mu, mu, 0.6)})
    wall[f"initialize_mu{mu}"] = time.perf_counter() - t0
    print(f"initial friction {mu}: converged = {runs[mu].converged} ({runs[mu].stop_reason}), "
          f"{len(runs[mu].history)} iterations")
fields = {mu: (f0 if mu == 0.6 else model.fields(res.reference)) for mu, res in runs.items()}

tree = cKDTree(np.vstack([fr_nodes, mdg.fracture.cell_centers]))
dist, _ = tree.query(mdg.matrix.cell_centers)
far, near = dist > 100.0, dist < 10.0
vol = mdg.matrix.cell_volumes
print(f"far cells: {far.sum()}, near cells: {near.sum()}")


def rms(values, mask):
    return float(np.sqrt(np.sum(vol[mask] * values[mask] ** 2) / np.sum(vol[mask])))


def stress_norm(s):
    return np.sqrt(s[:, 0] ** 2 + s[:, 1] ** 2 + 2.0 * s[:, 2] ** 2)


table = {}
for mu in (0.0, 0.5):
    du = np.linalg.norm(fields[mu]["displacement"] - u0, axis=1)
    ds = stress_norm(fields[mu]["stress"] - f0["stress"])
    dt_ = np.linalg.norm(fields[mu]["traction"] - f0["traction"], axis=1)
    table[mu] = {"u_far": rms(du, far), "u_near": rms(du, near), "stress_far": rms(ds, far),
                 "stress_near": rms(ds, near), "traction_rms": float(np.sqrt(np.mean(dt_ ** 2))),
                 "traction_max": float(dt_.max()),
                 "contact_state_changes": int(np.count_nonzero(fields[mu]["contact_state"] != f0["contact_state"]))}
    table[mu]["stress_ratio"] = table[mu]["stress_near"] / max(table[mu]["stress_far"], 1e-300)
    table[mu]["u_ratio"] = table[mu]["u_near"] / max(table[mu]["u_far"], 1e-300)

print(f"{'mu0':>4} {'|du| far [m]':>13} {'|du| near [m]':>14} {'|ds| far [Pa]':>14} {'|ds| near [Pa]':>15} "
      f"{'near/far s':>11} {'|dt| rms [Pa]':>14} {'|dt| max [Pa]':>14} {'state chg':>10}")
for mu, row in table.items():
    print(f"{mu:>4} {row['u_far']:13.3e} {row['u_near']:14.3e} {row['stress_far']:14.3e} {row['stress_near']:15.3e} "
          f"{row['stress_ratio']:11.1f} {row['traction_rms']:14.3e} {row['traction_max']:14.3e} "
          f"{row['contact_state_changes']:>10}")
results["path_dependence"] = {str(mu): row for mu, row in table.items()}
results["path_converged"] = {str(mu): bool(res.converged) for mu, res in runs.items()}

fig = Figure(figsize=(12, 5.2), layout="constrained")
g = mdg.matrix
tri = Triangulation(g.nodes[:, 0], g.nodes[:, 1], g.cell_nodes)
diffs = {mu: np.linalg.norm(fields[mu]["displacement"] - u0, axis=1) for mu in (0.0, 0.5)}
for k, mu in enumerate((0.0, 0.5)):
    ax = fig.add_subplot(1, 2, k + 1)
    pc = ax.tripcolor(tri, facecolors=diffs[mu], cmap="viridis", vmin=0.0, vmax=float(diffs[mu].max()) or 1.0)
    ax.add_collection(LineCollection(fr_nodes[mdg.fracture.cell_nodes], colors="w", linewidths=0.5))
    ax.set_xlim(zoom[0], zoom[2])
    ax.set_ylim(zoom[1], zoom[3])
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title(f"|u0(mu0 = {mu}) - u0(0.6)| (own colour scale)")
    fig.colorbar(pc, ax=ax, label="displacement difference [m]", shrink=0.85)
FigureCanvasAgg(fig)
fig.savefig(out_dir / "path_dependence.png", dpi=130)

# %% [markdown]
# ## 6. The pressure datum
#
# With the datum at the surface the pore pressure at depth d is p = rho_w g d while the
# vertical stress is sigma_v = rho_b g d, so p / sigma_v = rho_w / rho_b. The total horizontal
# stress is 25 % of sigma_v; the effective horizontal stress (Biot alpha = 1) is
# sigma_h' = sigma_h - p = (0.25 - rho_w / rho_b) sigma_v, tensile when rho_w / rho_b > 0.25.
# We compute these numbers, then try the initializer with the datum at the surface (the scene
# `salt_cove.toml` with `loads.hydrostatic_datum = 0`, which is `salt_cove_surface_datum.toml`) and
# report what happens (the stop reason is printed as the library gives it).

# %%
ratio = fl.density / r.density
for name, datum in (("domain top (paper)", scene.loads.hydrostatic_datum), ("surface", 0.0)):
    print(f"datum {name}: y = {datum} m")
    for y in (-3000.0, -3500.0, -4000.0):
        sv = r.density * ld.gravity * (-y)
        p = fl.density * ld.gravity * (datum - y)
        sh = ld.horizontal_stress_ratio * sv
        print(f"  y = {y:7.0f} m: sigma_v = {sv / 1e6:6.1f} MPa, p = {p / 1e6:5.1f} MPa, "
              f"sigma_h' = {(sh - r.biot_alpha * p) / 1e6:6.1f} MPa (compression positive), "
              f"sigma_v' = {(sv - r.biot_alpha * p) / 1e6:6.1f} MPa")
print(f"surface datum: p / sigma_v = rho_w / rho_b = {ratio:.3f} > {ld.horizontal_stress_ratio}: "
      "the effective horizontal stress is tensile, the vertical fractures lose their normal support")
results["datum_p_over_sigma_v"] = ratio

t0 = time.perf_counter()
# Newton is capped at 20 iterations here (the scene's 50 end the same way, only slower).
scene_s = rd.load_scene(scene_path, overrides={**overrides, "loads.hydrostatic_datum": 0.0,
                                               "solver.max_newton_iterations": 20})
model_s = rd.build(scene_s)
with np.errstate(all="ignore"):
    init_s = model_s.initialize()
wall["surface_datum"] = time.perf_counter() - t0
print(f"surface datum: converged = {init_s.converged}; stop reason: {init_s.stop_reason}")
results["surface_datum_converged"] = bool(init_s.converged)
results["surface_datum_stop_reason"] = init_s.stop_reason
if init_s.converged:
    fs = model_s.fields(init_s.reference)
    cs_s = np.bincount(fs["contact_state"].astype(int), minlength=3)
    print(f"  open/stick/slip = {cs_s.tolist()} (paper datum: {cs.tolist()}), "
          f"a_mech max = {fs['aperture_mech'].max():.3e} m, "
          f"normal traction in [{fs['traction'][:, 1].min() / 1e6:.2f}, {fs['traction'][:, 1].max() / 1e6:.2f}] MPa")
    print("At a fixed point the mechanical aperture equals the reference aperture by construction, also "
          "here: what the datum changes is which fractures are open (zero normal traction) and the "
          "stress state, not a_mech of X0.")
    results["surface_datum_contact_counts"] = cs_s.tolist()
    plot_fracture_field(model_s.mdg, fs["contact_state"].astype(float), out_dir / "surface_datum_contact.png",
                        label="surface datum: contact state (0 open, 1 stick, 2 slip)", cmap="viridis")
else:
    print("The initializer stops in its first iteration (stop reason above); there is no X0 to show. "
          "Our reading: with a tensile effective horizontal stress the vertical fractures cannot stay "
          "closed, and the blocks that closed fracture loops cut out of the matrix lose the contact "
          "support that holds them under pure traction boundary conditions, so Newton finds no "
          "equilibrium. The surface datum is not an admissible in-situ state for these loads; "
          "the paper's runs use the datum at the domain top.")

# %% [markdown]
# ## 7. A forward run from X0
#
# Starting from the consistent X0, a run without sources must stay at rest (dX = 0): this is
# what makes X0 an initial state. Then we inject 1e-4 kg/s into one fracture cell for three days.

# %%
t0 = time.perf_counter()
rest = model.run(init.reference, end_time=2 * 86400.0, time_step=86400.0)
fr_rest = model.fields(rest.reference, rest.final.dx)
rest_dp = float(np.abs(fr_rest["pressure"] - f0["pressure"]).max())
rest_du = float(np.abs(fr_rest["displacement"] - u0).max())
rest_dx = float(np.abs(rest.final.dx).max())
print(f"no injection, 2 days: max |dp| = {rest_dp:.3e} Pa, max |du| = {rest_du:.3e} m, max |dX| = {rest_dx:.3e}")

inj = model.run(init.reference, end_time=3 * 86400.0, time_step=86400.0,
                injection={"point": (480.0, -3500.0), "rate": 1e-4})
wall["forward_runs"] = time.perf_counter() - t0
cell = inj.injection[1]
print(f"injection into {inj.injection[0]} cell {cell} at {mdg.fracture.cell_centers[cell].round(1)} m")
times, dp_inj, da_max = [], [], []
for st in inj.states:
    fs_ = model.fields(inj.reference, st.dx)
    times.append(st.time / 86400.0)
    dp_inj.append(float(fs_["fracture_pressure"][cell] - f0["fracture_pressure"][cell]))
    da_max.append(float((fs_["aperture_mech"] - a0).max()))
    print(f"  t = {times[-1]:.0f} d: dp(injection cell) = {dp_inj[-1] / 1e6:.4f} MPa, "
          f"max d a_mech = {da_max[-1]:.3e} m")
fi = model.fields(inj.reference, inj.final.dx)
fig = Figure(figsize=(11, 4), layout="constrained")
ax1, ax2 = fig.subplots(1, 2)
ax1.plot(times, np.array(dp_inj) / 1e6, "o-")
ax1.set_xlabel("time [days]")
ax1.set_ylabel("fracture pressure change at the well [MPa]")
ax2.plot(times, da_max, "o-", color="tab:red")
ax2.set_xlabel("time [days]")
ax2.set_ylabel("max mechanical aperture change [m]")
FigureCanvasAgg(fig)
fig.savefig(out_dir / "injection_history.png", dpi=130)
plot_fracture_field(mdg, (fi["fracture_pressure"] - f0["fracture_pressure"]) / 1e6, out_dir / "injection_dp.png",
                    label="fracture pressure change after 3 days [MPa]")
plot_fracture_field(mdg, fi["aperture_mech"] - a0, out_dir / "injection_da.png",
                    label="mechanical aperture change after 3 days [m]", cmap="plasma")
results["forward"] = {"rest_max_dp": rest_dp, "rest_max_du": rest_du, "rest_max_dx": rest_dx,
                      "injection_cell": int(cell), "injection_dp": dp_inj, "injection_da_max": da_max,
                      "injection_dp_max_all": float((fi["fracture_pressure"] - f0["fracture_pressure"]).max())}

# %% [markdown]
# ## 8. Summary
#
# The numbers below are what the test suite checks; they are written to `results.json`.

# %%
results["wall_seconds"] = wall
with open(out_dir / "results.json", "w") as fh:
    json.dump(results, fh, indent=2)
print(json.dumps(results, indent=2))
print("figures:", sorted(p.name for p in out_dir.glob("*.png")))
