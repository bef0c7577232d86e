"""Flemisch et al. 2018 flow benchmark, case 3 (examples/scenes/benchmarks): the scenes build from
the benchmark's geometry with per-fracture permeabilities ([[fracture.groups]], the "constant"
law), conserve mass, and the two blocking fractures block (issue 14, item 6 — in part: the
published reference profiles are not in the project's data, so they are not compared here)."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import refstate_dfm as rd

SCENES = Path(__file__).resolve().parents[1] / "examples" / "scenes" / "benchmarks"


def solve(case: str):
    model = rd.build(rd.load_scene(SCENES / f"flemisch2018_case{case}.toml"))
    ref = model.zero_reference()
    res = model.solve_step(ref, np.inf)  # steady
    assert res.converged
    return model, ref, res.x


@pytest.mark.parametrize("case, inlet, outlet", [("3a", "top", "bottom"), ("3b", "left", "right")])
def test_case3_conserves_mass_and_the_blocking_fractures_block(case, inlet, outlet) -> None:
    model, ref, x = solve(case)
    f = model.fields(ref, x)
    seg = model.mdg.fracture.segment
    blocking = np.isin(seg, [3, 4])
    np.testing.assert_array_equal(f["fracture_permeability"], np.where(blocking, 1e-4, 1e4))
    q = model.darcy_flux(ref, x)  # unit viscosity: the volumetric flux
    flux = {s: float(q[model.mdg.side_faces(s)].sum()) for s in ("left", "right", "top", "bottom")}
    assert flux[inlet] < 0 < flux[outlet]
    # inflow = outflow to the Newton tolerance (the no-flow sides carry nothing)
    assert abs(flux[inlet] + flux[outlet]) <= 1e-8 * flux[outlet]
    # the pressure jump across a fracture: large across the blocking ones, small across the others
    itf, p = model.mdg.interface, f["pressure"]
    side1 = itf.side < 0
    p1 = np.zeros(seg.size)
    p2 = np.zeros(seg.size)
    p1[itf.fracture_cell[side1]] = p[itf.matrix_cell[side1]]
    p2[itf.fracture_cell[~side1]] = p[itf.matrix_cell[~side1]]
    jump = np.abs(p1 - p2)
    print(f"\ncase {case}: through-flow {flux[outlet]:.4f}, mean pressure jump across blocking fractures "
          f"{jump[blocking].mean():.3f}, across conductive ones {jump[~blocking].mean():.4f}")
    assert jump[blocking].mean() > 20 * jump[~blocking].mean()
    assert 1.0 <= p.min() and p.max() <= 4.0  # the maximum principle
