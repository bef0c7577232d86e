"""The inclined crack under compression (issue 18): slip-error ladder and the tip diagnosis.

Per level: the relative L2 slip error with the tips' outer 10 % excluded / included and the
effective half-length a_eff of the discrete slip profile (fit slip^2 ~ c^2 (a_eff^2 - s^2) on
|s| <= 0.9a), for the centred crack
(:func:`~refstate_dfm.verification.problems.solve_compression_crack`) or the 5-position
geometric mean (``--offsets``). The levels are fracture-cell counts (``--cells``, default 20 ...
320: a/h from :func:`~refstate_dfm.verification.problems.compression_refinement`, so the graded
mesh has that many fracture cells) or a/h (``--levels``); the order is taken against the
fracture-cell count. ``--tip`` sets the mesher's tip_refinement (default: the ``[mesh]``
default, 0.5), ``--gradient`` a fixed mesh size gradient (default: 2.5 h/a, self-similar).

    python benchmarks/compression_crack.py                      # the default ladder, 20-320 cells
    python benchmarks/compression_crack.py --cells 20 40 80 160 --tip 1
    python benchmarks/compression_crack.py --levels 10 20 40 --gradient 0.25 --tip 1
    python benchmarks/compression_crack.py --levels 10 20 40 --modes   # mode I vs mode II, no contact

Each ladder row also has the normal contact traction t_n against the exact, uniform sigma_n
(relative L2, tips excluded / included), the normal force on the crack relative to sigma_n 2a
(minus 1) and t_n / sigma_n of the two cells next to each tip (the tip cell, then its
neighbour): where the traction error lives. ``--record FILE`` writes the rows as JSON.

``--modes``: on the compression crack's ungraded mesh, the open traction-free crack (contact
off) loaded by a far-field shear (mode II, the same slip profile as the compression case) and by
a far-field tension (mode I, Sneddon's opening): which mode the tips' error belongs to.
"""
from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from refstate_dfm.discretization.stiffness import isotropic_stiffness
from refstate_dfm.equations.contact_mechanics import ContactMechanics, ContactParameters
from refstate_dfm.equations.mechanics import build_mechanics_operators, mechanics_bc
from refstate_dfm.geometry.cleanup import clean_network
from refstate_dfm.geometry.mesher import mesh_network
from refstate_dfm.grids.mdgrid import FRACTURE_WALL, build_mdgrid
from refstate_dfm.verification.analytic import (
    LAM,
    MU,
    NU,
    A,
    E,
    compression_drop,
    compression_frame,
    compression_traction,
)
from refstate_dfm.verification.problems import (
    BOX,
    TIP_EXCLUSION,
    compression_level,
    compression_refinement,
    effective_half_length,
    solve_compression_crack,
)


def open_crack_field(x: np.ndarray, y: np.ndarray, mode: int, load: float) -> np.ndarray:
    """Exact displacement (N, 2) of the traction-free crack of the compression case under the
    far-field shear ``load`` (mode 2) or the tension ``load`` normal to it (mode 1): the uniform
    field plus the Westergaard perturbation Z = load (z / sqrt(z^2 - a^2) - 1)."""
    t, n, _, _ = compression_frame()
    sig = load * (np.outer(t, n) + np.outer(n, t) if mode == 2 else np.outer(n, n))
    tr = np.trace(sig)
    eps = (sig - NU * tr * np.eye(2)) / (2.0 * MU)
    u0 = np.column_stack([x, y]) @ eps.T
    xl, yl = x * t[0] + y * t[1], x * n[0] + y * n[1]
    z = xl + 1j * yl
    root = np.sqrt(z - A) * np.sqrt(z + A)
    zw, zb = load * (z / root - 1.0), load * (root - z)
    kappa = 3.0 - 4.0 * NU
    if mode == 2:
        uxl = ((kappa + 1) / 2 * zb.imag + yl * zw.real) / (2 * MU)
        uyl = (-(kappa - 1) / 2 * zb.real - yl * zw.imag) / (2 * MU)
    else:
        uxl = ((kappa - 1) / 2 * zb.real - yl * zw.imag) / (2 * MU)
        uyl = ((kappa + 1) / 2 * zb.imag - yl * zw.real) / (2 * MU)
    return u0 + np.outer(uxl, t) + np.outer(uyl, n)


def open_crack(refinement: int, mode: int) -> tuple[float, float]:
    """(error with the tips excluded, a_eff) of the jump component of ``mode`` on the mesh of
    :func:`solve_compression_crack` (centred, no tip grading: the diagnosis of the ungraded
    tips), contact off."""
    h = A / refinement
    t = compression_frame()[0]
    net, _ = clean_network(np.r_[-A * t, A * t][None, :], BOX, 1e-6)
    mdg = build_mdgrid(mesh_network(net, BOX, h, 20.0 * h, quiet=True, size_gradient=2.5 * h / A), BOX)
    g, fr = mdg.matrix, mdg.fracture
    ops = build_mechanics_operators(mdg, isotropic_stiffness(MU, LAM, g.num_cells),
                                    mechanics_bc(mdg, {k: "fixed" for k in ("left", "right", "bottom", "top")}))
    cm = ContactMechanics(ops, ContactParameters(contact=False))
    values = np.zeros((g.num_faces, 2))
    outer = (mdg.face_side >= 0) & (mdg.face_side < FRACTURE_WALL)
    load = compression_drop()
    values[outer] = open_crack_field(g.face_centers[outer, 0], g.face_centers[outer, 1], mode, load)
    res = cm.solve_step(cm.zeros(), cm.zeros(), values.ravel())
    jump = np.abs((ops.jump @ cm.split(res.x)["u_m"]).reshape(-1, 2)[:, 2 - mode])
    s = fr.cell_centers @ t
    exact = 4.0 * (1.0 - NU**2) * load / E * np.sqrt(np.maximum(A**2 - s**2, 0.0))
    m, w = np.abs(s) < (1.0 - TIP_EXCLUSION) * A, fr.cell_volumes
    err = np.sqrt(np.sum(w[m] * (jump[m] - exact[m]) ** 2) / np.sum(w[m] * exact[m] ** 2))
    return float(err), effective_half_length(s, jump, exact)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cells", type=int, nargs="+", default=None,
                    help="fracture-cell counts (default 20 40 80 160 320)")
    ap.add_argument("--levels", type=float, nargs="+", default=None, help="a/h instead of --cells")
    ap.add_argument("--gradient", type=float, default=None, help="fixed size gradient (default 2.5 h/a)")
    ap.add_argument("--tip", type=float, default=None, help="tip_refinement (default: [mesh] default)")
    ap.add_argument("--hfar", type=float, default=20.0, help="h_far / h")
    ap.add_argument("--offsets", action="store_true", help="5-position geometric mean")
    ap.add_argument("--modes", action="store_true", help="open crack, mode I vs mode II (module docstring)")
    ap.add_argument("--record", default=None, help="write the ladder's rows to this JSON file")
    ap.add_argument("--tip-width", type=float, default=None,
                    help="MPSA's crack-tip average width (rad; default: off, the plain average)")
    a = ap.parse_args()
    if a.modes:
        print("a/h | mode I error | (a_eff - a)/h | mode II error | (a_eff - a)/h")
        for k in a.levels or (10, 20, 40, 80):
            k = int(k)
            (e1, a1), (e2, a2) = open_crack(k, 1), open_crack(k, 2)
            print(f"{k} | {100 * e1:.3f} % | {(a1 - A) * k:+.3f} | {100 * e2:.3f} % | {(a2 - A) * k:+.3f}", flush=True)
        return
    if a.levels is not None:
        levels = list(a.levels)
    else:
        levels = [compression_refinement(n, a.tip) for n in (a.cells or (20, 40, 80, 160, 320))]
    kw = dict(tip_refinement=a.tip, size_gradient=a.gradient, h_far_factor=a.hfar, tip_width=a.tip_width)
    print("a/h | cells | fracture cells | error (tips excl.) | tips incl. | (a_eff - a)/h | order | order incl. "
          "| t_n error (tips excl.) | tips incl. | force - 1 | t_n/sigma_n at the tips (cell 1, 2) | seconds")
    rows = []
    sn = compression_traction()[1]
    for k in levels:
        t0 = time.perf_counter()
        if a.offsets:
            r = compression_level(k, **kw)
            cells = int(np.mean([x["cells"] for x in r["runs"]]))
        else:
            r = solve_compression_crack(k, **kw)
            cells = r["cells"]
        n = r["fracture_cells"]
        orders = ["", ""] if not rows else [
            f"{np.log(rows[-1][key] / r[key]) / np.log(n / rows[-1]['n']):.2f}" for key in ("error", "error_tips")]
        one = r["runs"][0] if a.offsets else r  # the tip cells of the first (centred) position
        order = np.argsort(one["s"])
        tips = [float(one["traction"][i, 1] / sn) for i in (*order[:2], *order[::-1][:2])]
        force = float(np.mean([x["force_error"] for x in r["runs"]])) if a.offsets else r["force_error"]
        print(f"{k:.2f} | {cells} | {n} | {100 * r['error']:.3f} % | {100 * r['error_tips']:.3f} % | "
              f"{(r['a_eff'] - A) * k / A:+.3f} | {orders[0]} | {orders[1]} | "
              f"{100 * r['traction_error']:.3f} % | {100 * r['traction_error_tips']:.2f} % | {100 * force:+.2f} % | "
              f"{', '.join(f'{x:.2f}' for x in tips)} | {time.perf_counter() - t0:.1f}", flush=True)
        rows.append({"n": n, "a_over_h": float(k), "cells": int(cells), "error": r["error"],
                     "error_tips": r["error_tips"], "traction_error": r["traction_error"],
                     "traction_error_tips": r["traction_error_tips"], "force_error": force,
                     "tip_traction_ratio": tips, "seconds": time.perf_counter() - t0})
    for lo in rows:
        for hi in rows:
            if hi["n"] == 4 * lo["n"]:
                print(f"order {lo['n']} -> {hi['n']} fracture cells: "
                      f"{np.log(lo['error'] / hi['error']) / np.log(4):.2f} (tips excl.), "
                      f"{np.log(lo['error_tips'] / hi['error_tips']) / np.log(4):.2f} (tips incl.); t_n "
                      f"{np.log(lo['traction_error'] / hi['traction_error']) / np.log(4):.2f} (tips excl.), "
                      f"{np.log(lo['traction_error_tips'] / hi['traction_error_tips']) / np.log(4):.2f} (tips incl.)")
    if a.record:
        out = {"tip_refinement": a.tip, "tip_width": a.tip_width, "size_gradient": a.gradient, "h_far_factor": a.hfar,
               "offsets": bool(a.offsets), "rows": rows}
        Path(a.record).parent.mkdir(parents=True, exist_ok=True)
        Path(a.record).write_text(json.dumps(out, indent=1) + "\n")


if __name__ == "__main__":
    main()
