"""VERIFICATION 3a: Sneddon's pressurized crack (plane strain), opened by fracture pressure.

A crack of half-length a in a box 20a wide, internal fluid pressure p0 given as ``p_f``, no
matrix pressure. Infinite-medium opening: [u]_n(s) = 4 (1 - nu^2) p0 / E sqrt(a^2 - s^2).

Boundary data: the exact infinite-medium displacement is imposed on the box (Dirichlet). With
zero displacement at 10a from the centre instead, the truncation error of the opening is
~(a/R)^2 (measured at a/h = 20: 1.6 % at R = 10a, 0.34 % at R = 20a), which would swamp the
discretization error below h ~ a/10 (docs/contact_mechanics.md).

Meshes: gmsh, h = h_fracture along the crack, graded away from it with h_far = 20 h and a
size gradient 2.5 h/a, so that every size halves from one level to the next (with a fixed
gradient the error stalls at ~1 % because the cells a distance ~a from the crack do not
shrink). The error of one unstructured mesh scatters by up to a factor 2 with the mesh
alignment near the tips, so each level is solved for five crack positions (centre shifted by
less than 0.05a; the exact far field moves with it) and the rate is that of the geometric mean.

Error: relative L2 norm of the opening over fracture cells farther than 0.1a from the tips
(cell-length weighted, exact opening at the cell centres).
"""
from __future__ import annotations

import numpy as np
import pytest

from refstate_dfm.discretization.stiffness import isotropic_stiffness
from refstate_dfm.equations.contact_mechanics import (ContactMechanics, ContactParameters,
                                                      default_contact_constant)
from refstate_dfm.equations.mechanics import build_mechanics_operators, mechanics_bc
from refstate_dfm.geometry.cleanup import clean_network
from refstate_dfm.geometry.mesher import mesh_network
from refstate_dfm.grids.mdgrid import FRACTURE_WALL, build_mdgrid

MU, LAM = 16.8e9, 19.73e9  # the paper's rock
NU = LAM / (2.0 * (LAM + MU))
E = MU * (3.0 * LAM + 2.0 * MU) / (LAM + MU)
P0 = 1.0e6
T_CHAR = 1.0e6
A = 1.0
HALF_WIDTH = 10.0 * A  # box [-10a, 10a]^2: 20a wide
BOX = (-HALF_WIDTH, -HALF_WIDTH, HALF_WIDTH, HALF_WIDTH)
OFFSETS = ((0.0, 0.0), (0.0123, 0.0371), (-0.0291, 0.0177), (0.0417, -0.0213), (-0.011, -0.043))
LEVELS = (5, 10, 20, 40)  # a / h_fracture
SLOW_LEVEL = 80
TIP_EXCLUSION = 0.1  # fraction of a
MIN_RATE = 1.5


def sneddon_opening(s: np.ndarray) -> np.ndarray:
    return 4.0 * (1.0 - NU**2) * P0 / E * np.sqrt(np.maximum(A**2 - s**2, 0.0))


def sneddon_displacement(x: np.ndarray, y: np.ndarray, angle: float) -> np.ndarray:
    """Exact plane-strain displacement (N, 2) of the pressurized crack in an infinite medium.

    Crack frame (x', y') with the crack on y' = 0, |x'| < a. Superposition: Griffith crack under
    remote biaxial tension p0 (Westergaard function Z = p0 z / sqrt(z^2 - a^2), its antiderivative
    Zb = p0 sqrt(z^2 - a^2), kappa = 3 - 4 nu)

        2 mu u_x' = (kappa - 1)/2 Re Zb - y' Im Z,   2 mu u_y' = (kappa + 1)/2 Im Zb - y' Re Z,

    minus the uniform biaxial stress p0, u = p0 (1 - 2 nu)/(2 mu) (x', y'). The branch
    sqrt(z - a) sqrt(z + a) is cut on the crack only and behaves like z at infinity, so the
    field decays like 1/|z|. On the crack, 2 u_y' = 4 (1 - nu^2) p0/E sqrt(a^2 - x'^2).
    """
    c, s = np.cos(angle), np.sin(angle)
    xl, yl = c * x + s * y, -s * x + c * y
    z = xl + 1j * yl
    root = np.sqrt(z - A) * np.sqrt(z + A)
    zw, zb = P0 * z / root, P0 * root
    kappa = 3.0 - 4.0 * NU
    uniform = P0 * (1.0 - 2.0 * NU) / (2.0 * MU)
    ux = ((kappa - 1.0) / 2.0 * zb.real - yl * zw.imag) / (2.0 * MU) - uniform * xl
    uy = ((kappa + 1.0) / 2.0 * zb.imag - yl * zw.real) / (2.0 * MU) - uniform * yl
    return np.column_stack([c * ux - s * uy, s * ux + c * uy])


def solve_crack(refinement: int, angle_deg: float = 0.0, offset=(0.0, 0.0), contact: bool = True) -> dict:
    """Mesh, discretize and solve one crack; the opening error and diagnostics."""
    h = A / refinement
    angle = np.deg2rad(angle_deg)
    t = np.array([np.cos(angle), np.sin(angle)])
    centre = np.asarray(offset, dtype=float)
    seg = np.r_[centre - A * t, centre + A * t][None, :]
    net, _ = clean_network(seg, BOX, 1e-6)
    mdg = build_mdgrid(mesh_network(net, BOX, h, 20.0 * h, quiet=True, size_gradient=2.5 * h / A), BOX)
    g = mdg.matrix
    bc = mechanics_bc(mdg, {side: "fixed" for side in ("left", "right", "bottom", "top")})
    ops = build_mechanics_operators(mdg, isotropic_stiffness(MU, LAM, g.num_cells), bc)
    params = ContactParameters(friction=0.6, t_char=T_CHAR, contact=contact,
                               c=default_contact_constant(E, 2.0 * HALF_WIDTH, T_CHAR))
    cm = ContactMechanics(ops, params)
    values = np.zeros((g.num_faces, 2))
    outer = (mdg.face_side >= 0) & (mdg.face_side < FRACTURE_WALL)
    xf = g.face_centers[outer] - centre
    values[outer] = sneddon_displacement(xf[:, 0], xf[:, 1], angle)
    fr = mdg.fracture
    res = cm.solve_step(cm.zeros(), cm.zeros(), values.ravel(), p_f=np.full(fr.num_cells, P0))
    sp = cm.split(res.x)
    jump = (ops.jump @ sp["u_m"]).reshape(-1, 2)
    s = (fr.cell_centers - centre) @ t
    exact = sneddon_opening(s)
    inner = np.abs(s) < (1.0 - TIP_EXCLUSION) * A
    w = fr.cell_volumes[inner]
    err = np.sqrt(np.sum(w * (jump[inner, 1] - exact[inner]) ** 2) / np.sum(w * exact[inner] ** 2))
    return {
        "error": float(err), "cells": g.num_cells, "fracture_cells": fr.num_cells,
        "iterations": res.iterations, "opening": jump[:, 1], "s": s,
        "lambda_max": float(np.abs(sp["lambda"]).max()) if "lambda" in sp else 0.0,
        "states": cm.states(res.x, cm.zeros(), cm.zeros()),
        # the exact tangential jump is zero; same norm as the opening error
        "tangential_error": float(np.sqrt(np.sum(w * jump[inner, 0] ** 2) / np.sum(w * exact[inner] ** 2))),
    }


def convergence(levels, angle_deg: float) -> list[dict]:
    rows = []
    for n in levels:
        runs = [solve_crack(n, angle_deg, off) for off in OFFSETS]
        errs = np.array([r["error"] for r in runs])
        rows.append({"refinement": n, "runs": runs, "errors": errs,
                     "error": float(np.exp(np.mean(np.log(errs))))})
    for prev, row in zip(rows, rows[1:]):
        row["rate"] = float(np.log(prev["error"] / row["error"]) / np.log(row["refinement"] / prev["refinement"]))
    h = np.array([1.0 / r["refinement"] for r in rows])
    fit = float(np.polyfit(np.log(h), np.log([r["error"] for r in rows]), 1)[0])
    print(f"\nSneddon, crack at {angle_deg:g} deg, box {2 * HALF_WIDTH / A:g}a, exact far field, "
          f"{len(OFFSETS)} crack positions per level")
    print("  a/h  matrix cells  fracture cells  newton  opening errors (5 positions)                "
          "geo. mean  rate  [u]_t 'error'")
    for r in rows:
        rate = f"{r['rate']:.2f}" if "rate" in r else "   -"
        errs = " ".join(f"{e:.2e}" for e in r["errors"])
        tang = np.exp(np.mean(np.log([x["tangential_error"] for x in r["runs"]])))
        print(f"{r['refinement']:5d}  {r['runs'][0]['cells']:12d}  {r['runs'][0]['fracture_cells']:14d}  "
              f"{max(x['iterations'] for x in r['runs']):6d}  {errs}  {r['error']:.3e}  {rate}  {tang:.2e}")
    print(f"  least-squares rate over the levels: {fit:.2f}")
    rows[0]["fit"] = fit
    return rows


def check_open(rows: list[dict]) -> None:
    """Contact on: the crack ends open everywhere, with zero contact traction."""
    for row in rows:
        for r in row["runs"]:
            assert r["lambda_max"] <= 1e-10
            assert np.all(r["states"] == 0)
            assert np.all(r["opening"] > 0)
        # the tangential jump (exactly zero) is a discretization error no larger than the opening's
        assert np.exp(np.mean(np.log([r["tangential_error"] for r in row["runs"]]))) <= row["error"]


def check_rates(rows: list[dict]) -> None:
    for row in rows[1:]:
        assert row["rate"] >= MIN_RATE, f"rate {row['rate']:.2f} at a/h = {row['refinement']}"
    assert rows[0]["fit"] >= MIN_RATE


@pytest.fixture(scope="module")
def horizontal() -> list[dict]:
    return convergence(LEVELS, 0.0)


def test_sneddon_convergence_horizontal(horizontal) -> None:
    check_open(horizontal)
    check_rates(horizontal)
    assert horizontal[-1]["error"] < 2e-3


def test_sneddon_inclined_crack_same_profile(horizontal) -> None:
    """Frame invariance: the crack at 30 degrees has the same opening profile and accuracy."""
    inclined = convergence(LEVELS[:3], 30.0)
    check_open(inclined)
    check_rates(inclined)
    for a, b in zip(inclined, horizontal):
        ratio = a["error"] / b["error"]
        print(f"  a/h = {a['refinement']}: error inclined / horizontal = {ratio:.2f}")
        assert 0.5 <= ratio <= 2.0


def test_sneddon_contact_off_gives_the_same_opening() -> None:
    """contact=False (no lambda unknowns): the same opening as with contact on (open)."""
    on = solve_crack(10, 30.0, OFFSETS[1], contact=True)
    off = solve_crack(10, 30.0, OFFSETS[1], contact=False)
    print(f"\nSneddon a/h = 10 at 30 deg: Newton iterations contact on {on['iterations']}, "
          f"off {off['iterations']}; errors {on['error']:.4e} / {off['error']:.4e}")
    np.testing.assert_allclose(off["opening"], on["opening"], rtol=1e-9, atol=0)


@pytest.mark.slow
def test_sneddon_extra_fine_level() -> None:
    """Adds a/h = 80 (~63k cells per run) to the horizontal study."""
    rows = convergence(LEVELS + (SLOW_LEVEL,), 0.0)
    check_open(rows)
    check_rates(rows)
