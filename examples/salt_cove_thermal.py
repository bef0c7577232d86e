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
# # Salt Cove, geothermal: cold-water injection with the thermal effect
#
# The Salt Cove block of `salt_cove.py` (1 km x 1 km at 3-4 km depth, the vertical variant of
# the fracture network, lithostatic loads, hydrostatic pore pressure) with a temperature
# (`examples/scenes/salt_cove_thermal.toml`, `[effects] thermal = true`, `docs/thermal.md`).
# The reference state X0 now includes T0, the steady geotherm (15 degC at the surface,
# 38 K/km: about 148 degC at the block centre). From X0 we inject 20 degC water into one
# fracture for 90 days and compare with an isothermal run of the same injection.
#
# **The physics.** Cold water cools the rock around the fractures it flows through. The rock
# contracts, but the surrounding rock holds it in place, so the contraction shows up as a
# thermal stress -beta_s K (T - T0) I that is *tensile* relative to the in-situ state
# (beta_s = 2.4e-5 1/K, K = lambda + 2 mu / 3 = 30.9 GPa: about 0.74 MPa per kelvin of cooling if fully
# confined). Near a cooled fracture this lowers the normal compression -t_n. At a given shear
# traction the slip tendency |t_t| / (-t_n) then rises, and fractures that the pressure alone
# would keep stuck can be reactivated. Cooling also makes the injected water denser and more viscous (rho(p, T),
# mu(T)). The isothermal twin is the same scene without the thermal effect, with the in-situ
# fluid properties (Section 5). The difference between the two runs is then the thermal stress
# of the cooled rock.
#
# The network file is not redistributed; set `REFSTATE_DFM_DATA` to a directory that holds
# `salt_cove_fractures_vertical.csv` (see `refstate_dfm.data`).
#
# **Resolution.** `coarse` (4 m at the fractures, 60 m far away; about two minutes on two
# cores) or `paper` (1 m / 30 m), selected with `SALT_COVE_RESOLUTION`. Output goes to
# `SALT_COVE_OUT` (default `salt_cove_thermal_output`).

# %%
import json
import os
import time
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.collections import LineCollection
from matplotlib.colors import BoundaryNorm, ListedColormap, TwoSlopeNorm
from matplotlib.figure import Figure
from matplotlib.tri import Triangulation

import refstate_dfm as rd
from refstate_dfm.io.plotting import network_bbox, plot_cell_field, plot_fracture_field, plot_history

# %% [markdown]
# The scenes are looked up next to this file (`examples/scenes/`, when it runs as a script), in
# `scenes/` or `examples/scenes/` below the working directory (Jupyter runs a notebook in its
# own folder), and finally in the scenes shipped with the package (`refstate_dfm/scenes/`).

# %%
def find_scene(name: str = "salt_cove_thermal.toml"):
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

out_dir = Path(os.environ.get("SALT_COVE_OUT", "salt_cove_thermal_output"))
out_dir.mkdir(parents=True, exist_ok=True)
scene_path = find_scene("salt_cove_thermal.toml")
wall = {}
results = {"resolution": resolution, "mesh": overrides, "scene": scene_path.name}
KELVIN = 273.15
DAY = 86400.0
print(f"resolution {resolution}: {overrides}; scene {scene_path}; output in {out_dir.resolve()}")

# %% [markdown]
# ## 1. Setup
#
# The thermal scene adds to `salt_cove.toml` the rock's and the water's thermal properties
# (granite: k_s = 3 W/(m K), c_s = 790 J/(kg K), beta_s = 2.4e-5 1/K volumetric; water:
# c_f = 4184 J/(kg K), beta_f = 4e-4 1/K, mu(T) by a water correlation). It also sets the
# geotherm in `[loads]`, the temperature on all sides, and the injection in `[simulation]`.

# %%
t0 = time.perf_counter()
scene = rd.load_scene(scene_path, overrides=overrides)
model = rd.build(scene)
wall["build"] = time.perf_counter() - t0
r, fl, ld, sim = scene.rock, scene.fluid, scene.loads, scene.simulation
inj_spec = sim.injection
print(f"rock: k_s = {r.thermal_conductivity} W/(m K), c_s = {r.specific_heat} J/(kg K), "
      f"beta_s = {r.thermal_expansion} 1/K, rho_s = {r.density} kg/m^3")
print(f"fluid: c_f = {fl.specific_heat} J/(kg K), k_f = {fl.thermal_conductivity} W/(m K), "
      f"beta_f = {fl.thermal_expansion} 1/K, viscosity law {fl.viscosity_law!r}")
print(f"geotherm: T = {ld.surface_temperature} K + {ld.geothermal_gradient} K/m x depth")
print(f"injection: {inj_spec.rate} kg/s per m at {inj_spec.point}, {inj_spec.temperature - KELVIN:.1f} degC, "
      f"{sim.end_time / DAY:.0f} days in steps of {sim.time_step / DAY:.0f} days")
print("mesh:", model.mdg.summary())
print("unknowns:", model.dofs())
results["dofs"] = model.dofs()
mdg = model.mdg
fr = mdg.fracture
fr_nodes = np.asarray(fr.nodes)
net_box = network_bbox(fr_nodes, pad=0.05)

# %% [markdown]
# ## 2. The reference state X0 with T0
#
# The fixed-point initializer (paper Algorithm 1) now also reconstructs T0. Its first guess holds
# T at the geotherm, and every pseudo step solves the steady energy balance. With a homogeneous
# conductivity and the geotherm on all sides, T0 is the linear profile, up to the small jump of
# the geothermal flux across the fluid-filled apertures. At X0 the thermal stress of the in-situ
# temperature is part of sigma0: the laws are expanded around it.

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
assert init.converged, init.stop_reason
f0 = model.fields(init.reference)
T0, T0f = f0["temperature"], f0["fracture_temperature"]
geo = ld.surface_temperature - ld.geothermal_gradient * mdg.matrix.cell_centers[:, 1]
geo_f = ld.surface_temperature - ld.geothermal_gradient * fr.cell_centers[:, 1]
cs0 = np.bincount(f0["contact_state"].astype(int), minlength=3)
print(f"T0 in the block: {T0.min():.3f} - {T0.max():.3f} K ({T0.min() - KELVIN:.2f} - {T0.max() - KELVIN:.2f} degC); "
      f"fractures {T0f.min() - KELVIN:.2f} - {T0f.max() - KELVIN:.2f} degC")
print(f"max |T0 - geotherm| at the cell centres: matrix {np.abs(T0 - geo).max():.2e} K, "
      f"fractures {np.abs(T0f - geo_f).max():.2e} K")
print(f"contact states of X0 (open/stick/slip): {cs0.tolist()}")
plot_cell_field(mdg, T0 - KELVIN, out_dir / "T0.png", label="T0 [degC]", cmap="inferno")
results["initialize"] = {"converged": bool(init.converged), "stop_reason": init.stop_reason,
                         "iterations": len(init.history),
                         "newton_iterations": [int(h.newton_iterations) for h in init.history]}
results.update(T0_min=float(T0.min()), T0_max=float(T0.max()), T0_fracture_min=float(T0f.min()),
               T0_fracture_max=float(T0f.max()), T0_geotherm_deviation=float(np.abs(T0 - geo).max()),
               T0_fracture_geotherm_deviation=float(np.abs(T0f - geo_f).max()),
               geotherm_top=float(ld.surface_temperature - ld.geothermal_gradient * scene.domain.box[3]),
               geotherm_bottom=float(ld.surface_temperature - ld.geothermal_gradient * scene.domain.box[1]),
               contact_counts_X0=cs0.tolist())

# %% [markdown]
# ## 3. X0 is at rest
#
# A forward run of a year from X0 with unchanged loads and no injection must not move. Every
# step is accepted with 0 Newton iterations, and the increments dT, dp, du are exactly zero.

# %%
t0 = time.perf_counter()
rest = model.run(init.reference, end_time=365.25 * DAY, time_step=365.25 * DAY / 4, injection={})
wall["rest"] = time.perf_counter() - t0
fr_rest = model.fields(rest.final)
rest_its = [int(s.newton_iterations) for s in rest.states]
rest_dx = float(np.abs(rest.final.dx).max())
rest_dT = float(max(np.abs(fr_rest["temperature"] - T0).max(), np.abs(fr_rest["fracture_temperature"] - T0f).max()))
rest_dp = float(np.abs(fr_rest["pressure"] - f0["pressure"]).max())
rest_du = float(np.abs(fr_rest["displacement"] - f0["displacement"]).max())
print(f"one year at rest in {len(rest.states)} steps: Newton iterations {rest_its}; max |dX| = {rest_dx:.3e}, "
      f"max |dT| = {rest_dT:.3e} K, max |dp| = {rest_dp:.3e} Pa, max |du| = {rest_du:.3e} m")
results["rest"] = {"newton_iterations": rest_its, "max_dx": rest_dx, "max_dT": rest_dT, "max_dp": rest_dp,
                   "max_du": rest_du, "days": 365.25}

# %% [markdown]
# ## 4. Cold injection
#
# `[simulation]`: 1e-3 kg/s per metre of 20 degC water into the fracture cell nearest
# (480, -3500) for 90 days in steps of 9 days (implicit Euler; the injection is a mass source
# carrying the enthalpy of the injected water). For each step we record the Newton iterations
# and the fields.

# %%
def run_and_collect(m, reference, label):
    """Run the scene's injection from ``reference``; fields of every step and Newton counts."""
    t_start = time.perf_counter()
    res = m.run(reference)
    seconds = time.perf_counter() - t_start
    states = [m.fields(s) for s in res.states]
    its = [int(s.newton_iterations) for s in res.states]
    cuts = [int(s.cuts) for s in res.states]
    print(f"{label}: {len(res.states)} steps, Newton iterations {its} (total {sum(its)}), cuts {sum(cuts)}, "
          f"{seconds:.1f} s; injection into {res.injection[0]} cell {res.injection[1]}")
    return res, states, seconds, its, cuts


run_th, fields_th, wall["run_thermal"], its_th, cuts_th = run_and_collect(model, init.reference, "thermal")
kind, well = run_th.injection
times = np.array([s.time for s in run_th.states]) / DAY
well_xy = fr.cell_centers[well]
T_inj = float(inj_spec.temperature)
print(f"well cell {well} at {well_xy.round(1)} m, normal {fr.normals[well].round(3)}; "
      f"T0 there {T0f[well] - KELVIN:.2f} degC, t_n(X0) = {f0['traction'][well, 1] / 1e6:.2f} MPa")

# %% [markdown]
# ## 5. The isothermal twin
#
# Same scene and injection with `effects.thermal = false`, so there is no temperature and no
# thermal stress. The fluid laws then lose their temperature argument: `fluid.density` and
# `fluid.viscosity` are constants. The scene's values (1000 kg/m^3 and 1e-3 Pa s) are those of
# the law at the laboratory temperature, that is of cold water. A twin with them would
# pressurize the network with water 5x more viscous than the reservoir's and roughly double the
# pressure rise, which would hide the thermal stress we want to see. So the twin uses the
# in-situ properties at the well, rho(0, T0) and mu(T0), from the thermal model's own laws.

# %%
T0_well = float(T0f[well])
mu_insitu = float(np.asarray(model.fluid.viscosity_at(np.array([T0_well])), dtype=float).ravel()[0])
rho_insitu = float(np.asarray(model.fluid.density(np.array([0.0]), np.array([T0_well])), dtype=float).ravel()[0])
twin_overrides = {**overrides, "effects.thermal": False, "fluid.viscosity": mu_insitu, "fluid.density": rho_insitu}
print(f"twin fluid at T0(well) = {T0_well - KELVIN:.2f} degC: mu = {mu_insitu:.4e} Pa s, "
      f"rho_ref = {rho_insitu:.2f} kg/m^3 (scene: {fl.viscosity} Pa s, {fl.density} kg/m^3 at "
      f"{ld.surface_temperature - KELVIN:.0f} degC)")
t0 = time.perf_counter()
model_iso = rd.build(rd.load_scene(scene_path, overrides=twin_overrides))
wall["build_isothermal"] = time.perf_counter() - t0
t0 = time.perf_counter()
init_iso = model_iso.initialize()
wall["initialize_isothermal"] = time.perf_counter() - t0
assert init_iso.converged, init_iso.stop_reason
print(f"isothermal X0: {len(init_iso.history)} iterations, Newton {[h.newton_iterations for h in init_iso.history]}, "
      f"{wall['initialize_isothermal']:.1f} s; unknowns {model_iso.dofs()['total']} (thermal {model.dofs()['total']})")
f0_iso = model_iso.fields(init_iso.reference)
run_iso, fields_iso, wall["run_isothermal"], its_iso, cuts_iso = run_and_collect(model_iso, init_iso.reference,
                                                                                "isothermal")
assert run_iso.injection == run_th.injection, (run_iso.injection, run_th.injection)
results["twin"] = {"viscosity": mu_insitu, "density": rho_insitu, "T0_well": T0_well,
                   "initialize_iterations": len(init_iso.history)}

# %% [markdown]
# ## 6. The cooled region
#
# The matrix temperature change T - T0 after 90 days, zoomed on the well. Conduction alone
# reaches about sqrt(kappa t) = 3 m in 90 days (kappa = k_s / (rho_s c_s) = 1.4e-6 m^2/s).
# The cold water is carried further along the fractures, so the cooled region follows the
# fractures out from the well, and the fracture temperature falls from T0 towards 20 degC at the
# well. On the coarse mesh the fracture cells and their matrix neighbours are 4 m wide, and the
# cooling is smeared over them.

# %%
fend = fields_th[-1]
dT_end = fend["temperature"] - T0
dTf_end = fend["fracture_temperature"] - T0f
zoom = (well_xy[0] - 30.0, well_xy[1] - 30.0, well_xy[0] + 30.0, well_xy[1] + 30.0)
g = mdg.matrix
tri = Triangulation(g.nodes[:, 0], g.nodes[:, 1], g.cell_nodes)


def mark_well(ax):
    ax.plot(*well_xy, marker="*", color="k", markersize=11, markeredgecolor="w", zorder=5)


fig = Figure(figsize=(12.5, 5.2), layout="constrained")
ax1, ax2 = fig.subplots(1, 2)
vmin = float(min(dT_end.min(), dTf_end.min(), -1e-6))
pc = ax1.tripcolor(tri, facecolors=dT_end, cmap="Blues_r", vmin=vmin, vmax=0.0)
ax1.add_collection(LineCollection(fr_nodes[fr.cell_nodes], colors="0.4", linewidths=0.6))
mark_well(ax1)
ax1.set_xlim(zoom[0], zoom[2])
ax1.set_ylim(zoom[1], zoom[3])
ax1.set_title(f"matrix T - T0 after {times[-1]:.0f} days (60 m around the well)")
fig.colorbar(pc, ax=ax1, label="T - T0 [K]", shrink=0.85)
lc = LineCollection(fr_nodes[fr.cell_nodes], array=fend["fracture_temperature"] - KELVIN, cmap="coolwarm",
                    linewidths=2.2)
ax2.add_collection(lc)
mark_well(ax2)
ax2.set_xlim(net_box[0], net_box[2])
ax2.set_ylim(net_box[1], net_box[3])
ax2.set_title(f"fracture temperature after {times[-1]:.0f} days (network)")
fig.colorbar(lc, ax=ax2, label="T_f [degC]", shrink=0.85)
for ax in (ax1, ax2):
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
FigureCanvasAgg(fig)
fig.savefig(out_dir / "cooled_region.png", dpi=130)

dist = np.linalg.norm(fr.cell_centers - well_xy, axis=1)
fig = Figure(figsize=(7.5, 4.6), layout="constrained")
ax = fig.subplots()
for k in sorted({0, len(times) // 3, 2 * len(times) // 3, len(times) - 1}):
    ax.scatter(dist, fields_th[k]["fracture_temperature"] - KELVIN, s=9, label=f"{times[k]:.0f} days")
ax.scatter(dist, T0f - KELVIN, s=4, color="0.6", label="T0")
ax.axhline(T_inj - KELVIN, color="tab:blue", ls="--", lw=0.8, label="injection temperature")
ax.set_xscale("symlog", linthresh=1.0)
ax.set_xlim(left=0.0)
ax.set_xlabel("distance of the fracture cell from the well [m]")
ax.set_ylabel("fracture temperature [degC]")
ax.set_title("fracture temperature along the network")
ax.legend(fontsize=8)
FigureCanvasAgg(fig)
fig.savefig(out_dir / "fracture_temperature.png", dpi=130)

Tf_well = [float(f["fracture_temperature"][well]) for f in fields_th]
cooled_f = dTf_end < -1.0
cooled_m = dT_end < -1.0
dist_m = np.linalg.norm(g.cell_centers - well_xy, axis=1)
print(f"fracture temperature at the well: {T0f[well] - KELVIN:.1f} -> " +
      ", ".join(f"{t - KELVIN:.1f}" for t in Tf_well) + " degC")
print(f"after {times[-1]:.0f} days: min T_f = {fend['fracture_temperature'].min() - KELVIN:.2f} degC, min T = "
      f"{fend['temperature'].min() - KELVIN:.2f} degC; cooled by more than 1 K: {cooled_f.sum()} fracture cells "
      f"(up to {dist[cooled_f].max() if cooled_f.any() else 0.0:.1f} m from the well), {cooled_m.sum()} matrix "
      f"cells (up to {dist_m[cooled_m].max() if cooled_m.any() else 0.0:.1f} m)")
results["cooling"] = {"injection_temperature": T_inj, "T0_well": T0_well, "Tf_well": Tf_well,
                      "Tf_min_end": float(fend["fracture_temperature"].min()),
                      "T_min_end": float(fend["temperature"].min()),
                      "T_max_end": float(max(fend["temperature"].max(), fend["fracture_temperature"].max())),
                      "cooled_fracture_cells": int(cooled_f.sum()), "cooled_matrix_cells": int(cooled_m.sum()),
                      "cooled_fracture_extent": float(dist[cooled_f].max()) if cooled_f.any() else 0.0,
                      "thermal_stress_min_end": float(fend["thermal_stress"][:, :2].min()),
                      "thermal_stress_max_end": float(fend["thermal_stress"][:, :2].max())}

# %% [markdown]
# ## 7. Normal traction
#
# The change of the contact traction t_n after 90 days (tension positive, so a positive change
# means less compression). Both runs share the pressure part. The fracture pressure rises almost
# uniformly over the well-connected network and lowers the effective compression everywhere. The
# thermal run adds the unloading by the contraction of the cooled rock, which is concentrated in
# the cooled region. It is a fraction of the fully confined beta_s K |T - T0| (0.74 MPa/K): the
# warm rock around the cooled zone does not contract and follows part of the contraction. A
# round cooled zone in plane strain keeps about a third of the confined stress. A thin layer
# along a fracture keeps almost none across its thickness, so the fracture it lines is hardly
# unloaded, and the fractures crossing it are. Fractures inside the zone also relax by slipping.

# %%
def fracture_panels(values, titles, path, label, cmap, norm=None, vmin=None, vmax=None, box=None, cbar=None):
    """Fracture fields side by side on one colour scale (``box``: the view, default the network)."""
    view = box or net_box
    fig = Figure(figsize=(5.6 * len(values) + 0.8, 5.0), layout="constrained")
    axs = np.atleast_1d(fig.subplots(1, len(values)))
    for ax, v, title in zip(axs, values, titles):
        lc = LineCollection(fr_nodes[fr.cell_nodes], array=np.asarray(v, dtype=float), cmap=cmap, norm=norm,
                            linewidths=2.2)
        if norm is None:
            lc.set_clim(vmin, vmax)
        ax.add_collection(lc)
        mark_well(ax)
        ax.set_xlim(view[0], view[2])
        ax.set_ylim(view[1], view[3])
        ax.set_aspect("equal")
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
        ax.set_title(title, fontsize=10)
    cb = fig.colorbar(lc, ax=list(axs), label=label, shrink=0.85)
    if cbar is not None:
        cbar(cb)
    FigureCanvasAgg(fig)
    fig.savefig(out_dir / path, dpi=130)


fend_iso = fields_iso[-1]
dtn_th = (fend["traction"][:, 1] - f0["traction"][:, 1]) / 1e6
dtn_iso = (fend_iso["traction"][:, 1] - f0_iso["traction"][:, 1]) / 1e6
lim = float(max(np.abs(dtn_th).max(), np.abs(dtn_iso).max()))
dlim = float(max(np.abs(dtn_th - dtn_iso).max(), 1e-9))
fracture_panels([dtn_th, dtn_iso], ["thermal", "isothermal twin"], "traction_change.png",
                "t_n - t_n(X0) after 90 days [MPa] (> 0: less compression)", "RdBu_r", vmin=-lim, vmax=lim)
fracture_panels([dtn_th - dtn_iso], ["t_n change, thermal - isothermal (60 m around the well)"],
                "traction_change_difference.png", "thermal part of the t_n change [MPa]", "RdBu_r",
                norm=TwoSlopeNorm(0.0, -dlim, dlim), box=zoom)
near = dist < 10.0
print(f"t_n change after {times[-1]:.0f} days (MPa, > 0 less compression): at the well thermal {dtn_th[well]:+.3f}, "
      f"isothermal {dtn_iso[well]:+.3f}; max over the network thermal {dtn_th.max():+.3f}, isothermal "
      f"{dtn_iso.max():+.3f}; thermal - isothermal in [{(dtn_th - dtn_iso).min():+.3f}, "
      f"{(dtn_th - dtn_iso).max():+.3f}], "
      f"> 1 MPa in {np.count_nonzero(dtn_th - dtn_iso > 1.0)} cells (within 10 m of the well: "
      f"{np.count_nonzero(near)} cells)")
cold = dT_end < -10.0
if cold.any():
    dsig = (fend["stress"] - f0["stress"]) - (fend_iso["stress"] - f0_iso["stress"])
    print(f"matrix cells cooled by > 10 K ({np.count_nonzero(cold)}): thermal part of the stress change, mean "
          f"sxx {dsig[cold, 0].mean() / 1e6:+.2f}, syy {dsig[cold, 1].mean() / 1e6:+.2f} MPa (tension positive); "
          f"fully confined -beta_s K (T - T0): "
          f"{(fend['thermal_stress'][cold, 0] - f0['thermal_stress'][cold, 0]).mean() / 1e6:+.2f} MPa")

# %% [markdown]
# ## 8. Slip tendency and contact states
#
# Slip tendency relative to friction, |t_t| / (mu (-t_n)): 1 is the Coulomb limit, and cells at
# it slip (or are open). The frictional history leaves much of the network at or near the limit
# in X0 (stick by a hair), so the first pressure rise sets a large part of the network slipping in
# *both* runs. The thermal run differs where the cooling unloads stuck fractures near the well.
# After 90 days the cooled region is about 10 m wide on the coarse mesh. Its fractures are
# either already slipping with the pressure or held by a large compression (the nearly horizontal
# ones carry the overburden). So the contact states of the two runs differ in only a few cells
# (printed below). The cooling shows in the tractions, the slip tendency near the well and the
# apertures rather than in the count of slipping cells. Longer or colder injections widen the
# region.

# %%
mu_f = np.broadcast_to(np.asarray(model.params.friction, dtype=float), (fr.num_cells,))


def slip_tendency(f):
    return np.abs(f["traction"][:, 0]) / np.maximum(mu_f * np.maximum(-f["traction"][:, 1], 0.0), 1e-30)


st0 = np.minimum(slip_tendency(f0), 1.0)
st_th, st_iso = np.minimum(slip_tendency(fend), 1.0), np.minimum(slip_tendency(fend_iso), 1.0)
fracture_panels([st_th, st_iso], ["thermal", "isothermal twin"], "slip_tendency.png",
                "|t_t| / (mu (-t_n)) after 90 days [-]", "plasma", vmin=0.0, vmax=1.0)
slim = float(max(np.abs(st_th - st_iso).max(), 1e-9))
fracture_panels([st_th - st_iso], ["slip tendency, thermal - isothermal (60 m around the well)"],
                "slip_tendency_difference.png", "thermal part of |t_t| / (mu (-t_n)) [-]", "PuOr_r",
                norm=TwoSlopeNorm(0.0, -slim, slim), box=zoom)
state_cmap = ListedColormap(["tab:red", "tab:blue", "tab:orange"])
state_norm = BoundaryNorm([-0.5, 0.5, 1.5, 2.5], 3)
cs_th, cs_iso = fend["contact_state"].astype(int), fend_iso["contact_state"].astype(int)
count_th, count_iso = np.bincount(cs_th, minlength=3), np.bincount(cs_iso, minlength=3)


def state_ticks(cb):
    cb.set_ticks([0, 1, 2])
    cb.set_ticklabels(["open", "stick", "slip"])


fracture_panels([cs_th, cs_iso],
                [f"thermal: open/stick/slip = {count_th.tolist()}", f"isothermal: {count_iso.tolist()}"],
                "contact_states.png", "contact state after 90 days", state_cmap, norm=state_norm, cbar=state_ticks)
slip_th = [int(np.count_nonzero(f["contact_state"] == 2)) for f in fields_th]
slip_iso = [int(np.count_nonzero(f["contact_state"] == 2)) for f in fields_iso]
differ = np.flatnonzero(cs_th != cs_iso)
cooled_stick = cooled_f & (cs_th == 1)
print(f"X0: {int(np.count_nonzero(st0 > 0.99))} of {fr.num_cells} cells at slip tendency > 0.99, "
      f"median {np.median(st0):.3f}")
print(f"slipping cells per step: thermal {slip_th}; isothermal {slip_iso}")
print(f"end: thermal open/stick/slip {count_th.tolist()}, isothermal {count_iso.tolist()}; states differ in "
      f"{differ.size} cells {differ.tolist()[:10]} (distance from the well "
      f"{np.round(dist[differ], 1).tolist()[:10]} m)")
print(f"cooled cells (dT_f < -1 K): mean slip tendency thermal {st_th[cooled_f].mean():.3f}, isothermal "
      f"{st_iso[cooled_f].mean():.3f} (X0 {st0[cooled_f].mean():.3f}); of them slipping: thermal "
      f"{np.count_nonzero(cs_th[cooled_f] == 2)}, isothermal {np.count_nonzero(cs_iso[cooled_f] == 2)}")
results["traction"] = {"dtn_well_thermal": float(dtn_th[well]), "dtn_well_isothermal": float(dtn_iso[well]),
                       "dtn_max_thermal": float(dtn_th.max()), "dtn_max_isothermal": float(dtn_iso.max()),
                       "dtn_min_thermal": float(dtn_th.min()), "dtn_min_isothermal": float(dtn_iso.min()),
                       "dtn_thermal_part_max": float((dtn_th - dtn_iso).max()),
                       "dtn_thermal_part_min": float((dtn_th - dtn_iso).min()),
                       "cells_thermal_part_above_1MPa": int(np.count_nonzero(dtn_th - dtn_iso > 1.0)),
                       "tn_well_X0": float(f0["traction"][well, 1] / 1e6), "unit": "MPa, tension positive"}
results["slip"] = {"X0_cells_above_0.99": int(np.count_nonzero(st0 > 0.99)), "slip_thermal": slip_th,
                   "slip_isothermal": slip_iso, "slip_end_thermal": slip_th[-1], "slip_end_isothermal": slip_iso[-1],
                   "counts_end_thermal": count_th.tolist(), "counts_end_isothermal": count_iso.tolist(),
                   "states_differ": int(differ.size),
                   "slip_tendency_cooled_thermal": float(st_th[cooled_f].mean()) if cooled_f.any() else 0.0,
                   "slip_tendency_cooled_isothermal": float(st_iso[cooled_f].mean()) if cooled_f.any() else 0.0,
                   "slip_tendency_cooled_X0": float(st0[cooled_f].mean()) if cooled_f.any() else 0.0,
                   "cooled_stick_thermal": int(cooled_stick.sum())}

# %% [markdown]
# ## 9. Apertures and pressure over time
#
# The mechanical aperture changes by shear dilation (tan(0.1) times the slip increment) and by
# opening. We plot the maximum and the mean over the network and the value at the well, together
# with the fracture pressure and temperature at the well. The well's fracture is nearly
# horizontal, so it carries the full overburden (t_n about -91 MPa in X0). Neither the pressure
# nor the cooling unloads it enough to slip, and its aperture stays at the residual one in both
# runs. The apertures change where the network slips.

# %%
def series(fields, ref_fields):
    a0_ = ref_fields["aperture_mech"]
    da = [f["aperture_mech"] - a0_ for f in fields]
    return {"da_max": [float(d.max()) for d in da], "da_mean": [float(d.mean()) for d in da],
            "da_well": [float(d[well]) for d in da],
            "da_max_near": [float(d[dist < 10.0].max()) for d in da],
            "dp_well": [float(f["fracture_pressure"][well] - ref_fields["fracture_pressure"][well]) for f in fields],
            "dp_mean": [float((f["fracture_pressure"] - ref_fields["fracture_pressure"]).mean()) for f in fields],
            "a_hydr_well": [float(f["aperture_hydr"][well]) for f in fields]}


ser_th, ser_iso = series(fields_th, f0), series(fields_iso, f0_iso)
fig = Figure(figsize=(13, 7.5), layout="constrained")
axs = fig.subplots(2, 3)
panels = [("da_max", 1e3, "max a_mech change [mm]"), ("da_mean", 1e3, "mean a_mech change [mm]"),
          ("da_max_near", 1e3, "a_mech change within 10 m of the well [mm]"),
          ("dp_well", 1e-6, "fracture pressure change at the well [MPa]"),
          ("dp_mean", 1e-6, "mean fracture pressure change [MPa]")]
for ax, (key, scale, ylabel) in zip(axs.ravel(), panels):
    ax.plot(np.r_[0.0, times], np.r_[0.0, np.array(ser_th[key]) * scale], "o-", color="tab:red",
            label="thermal" + (": max" if key == "da_max_near" else ""))
    ax.plot(np.r_[0.0, times], np.r_[0.0, np.array(ser_iso[key]) * scale], "s--", color="tab:gray",
            label="isothermal twin" + (": max" if key == "da_max_near" else ""))
    if key == "da_max_near":  # the well cell itself (round-off below 1e-15 m shown as 0)
        for ser, style, name in ((ser_th, "x-", "thermal"), (ser_iso, "+--", "isothermal")):
            at = np.where(np.abs(ser["da_well"]) < 1e-15, 0.0, ser["da_well"])
            ax.plot(np.r_[0.0, times], np.r_[0.0, at] * scale, style, color="k", lw=0.8, label=f"{name}: at the well")
    ax.set_xlabel("time [days]")
    ax.set_ylabel(ylabel)
    ax.legend(fontsize=8)
ax = axs[1, 2]
ax.plot(np.r_[0.0, times], np.r_[T0_well, Tf_well] - KELVIN, "o-", color="tab:blue", label="thermal")
ax.axhline(T0_well - KELVIN, color="tab:gray", ls="--", label="isothermal (T0)")
ax.set_xlabel("time [days]")
ax.set_ylabel("fracture temperature at the well [degC]")
ax.legend(fontsize=8)
FigureCanvasAgg(fig)
fig.savefig(out_dir / "apertures_over_time.png", dpi=130)
plot_fracture_field(mdg, (fend["aperture_mech"] - f0["aperture_mech"]) * 1e3, out_dir / "aperture_change.png",
                    label="thermal run: a_mech change after 90 days [mm]", cmap="plasma")
print(f"{'day':>5} {'da_max th':>10} {'da_max iso':>10} {'da_mean th':>10} {'da_mean iso':>11} {'da_well th':>10} "
      f"{'da_well iso':>11} {'dp_well th':>10} {'dp_well iso':>11}")
for k, t in enumerate(times):
    print(f"{t:5.0f} {ser_th['da_max'][k]:10.3e} {ser_iso['da_max'][k]:10.3e} {ser_th['da_mean'][k]:10.3e} "
          f"{ser_iso['da_mean'][k]:11.3e} {ser_th['da_well'][k]:10.2e} {ser_iso['da_well'][k]:11.2e} "
          f"{ser_th['dp_well'][k] / 1e6:10.3f} {ser_iso['dp_well'][k] / 1e6:11.3f}")
results["apertures"] = {"thermal": ser_th, "isothermal": ser_iso, "times_days": times.tolist(),
                        "da_max_near_end_thermal": ser_th["da_max_near"][-1],
                        "da_max_near_end_isothermal": ser_iso["da_max_near"][-1],
                        "da_well_end_thermal": ser_th["da_well"][-1], "da_well_end_isothermal": ser_iso["da_well"][-1],
                        "da_max_end_thermal": ser_th["da_max"][-1], "da_max_end_isothermal": ser_iso["da_max"][-1],
                        "da_mean_end_thermal": ser_th["da_mean"][-1], "da_mean_end_isothermal": ser_iso["da_mean"][-1]}

# %% [markdown]
# ## 10. Summary
#
# The numbers below are what the test suite checks (`tests/test_thermal_notebook.py`); they are
# written to `results.json`, together with the wall times and the Newton iterations of both runs.

# %%
results["runs"] = {"injection_cell": int(well), "injection_kind": kind, "well_xy": well_xy.tolist(),
                   "newton_thermal": its_th, "newton_isothermal": its_iso, "cuts_thermal": sum(cuts_th),
                   "cuts_isothermal": sum(cuts_iso)}
results["wall_seconds"] = wall
with open(out_dir / "results.json", "w") as fh:
    json.dump(results, fh, indent=2)
print(f"T0 {results['T0_min'] - KELVIN:.2f} - {results['T0_max'] - KELVIN:.2f} degC; at rest: {rest_its} Newton "
      f"iterations, |dX| = {rest_dx}; min T_f after 90 days {results['cooling']['Tf_min_end'] - KELVIN:.2f} degC; "
      f"max t_n change thermal {dtn_th.max():.2f} MPa, isothermal {dtn_iso.max():.2f} MPa; slipping cells thermal "
      f"{slip_th[-1]}, isothermal {slip_iso[-1]}; a_mech change at the well thermal {ser_th['da_well'][-1]:.1e} m, "
      f"isothermal {ser_iso['da_well'][-1]:.1e} m")
print("wall times [s]:", {k: round(v, 1) for k, v in wall.items()})
print("figures:", sorted(p.name for p in out_dir.glob("*.png")))
