"""Time the semi-smooth Newton of fractured elasticity with frictional contact on Salt Cove.

    python benchmarks/contact_mechanics.py [--h-fracture 0.8 0.25] [--h-far 30] [--friction 0.6]
                                           [--linear-solver auto] [--profile]

The Salt Cove network (``refstate_dfm.data.salt_cove()``; set ``REFSTATE_DFM_DATA``) is
cleaned and meshed; the box carries a constant lithostatic-like stress on all four sides
(``traction_load``: syy = -rho g z at the box centre depth, sxx = 0.25 syy, sxy = 0; rigid modes
removed by the constraints), friction 0.6, t_char = 1 MPa, default c. For each mesh size it
prints the discretization time (MPSA + interface operators), then per Newton iteration the
assembly time (residual + Jacobian, including line-search evaluations) and the linear solve
time (factorization + solve), and the ratio assembly / (assembly + solve); the target is
assembly <= 30 % of an iteration. ``--profile`` runs cProfile over one extra assembly and
prints where it spends its time. Absolute times depend on the machine; not a test.
"""
from __future__ import annotations

import argparse
import cProfile
import io
import platform
import pstats
import time

import numpy as np

from refstate_dfm.data import salt_cove
from refstate_dfm.discretization.stiffness import isotropic_stiffness
from refstate_dfm.equations.contact_mechanics import ContactMechanics, ContactParameters, default_contact_constant
from refstate_dfm.equations.mechanics import build_mechanics_operators, floating_blocks, mechanics_bc, traction_load
from refstate_dfm.geometry.cleanup import clean_network
from refstate_dfm.geometry.mesher import mesh_network
from refstate_dfm.geometry.network import read_network_csv
from refstate_dfm.grids.mdgrid import FRACTURE_WALL, build_mdgrid
from refstate_dfm.solvers.newton import NewtonOptions

MU, LAM = 16.8e9, 19.73e9  # the paper's rock
RHO, G = 2653.0, 9.81
T_CHAR = 1.0e6


def run(h_fracture: float, h_far: float, friction: float, linear_solver: str, profile: bool) -> dict:
    box, segments = read_network_csv(salt_cove(vertical=True))
    t0 = time.perf_counter()
    network, _ = clean_network(segments, box, 1e-3)
    mdg = build_mdgrid(mesh_network(network, box, h_fracture, h_far, quiet=True), box)
    t1 = time.perf_counter()
    g = mdg.matrix
    bc = mechanics_bc(mdg, {s: "traction" for s in ("left", "right", "bottom", "top")})
    ops = build_mechanics_operators(mdg, isotropic_stiffness(MU, LAM, g.num_cells), bc)
    t2 = time.perf_counter()
    e_mod = MU * (3 * LAM + 2 * MU) / (LAM + MU)
    length = max(box[2] - box[0], box[3] - box[1])
    cm = ContactMechanics(ops, ContactParameters(friction=friction, t_char=T_CHAR,
                                                 c=default_contact_constant(e_mod, length, T_CHAR)))
    depth = -0.5 * (box[1] + box[3])
    syy = -RHO * G * depth
    outer = np.flatnonzero((mdg.face_side >= 0) & (mdg.face_side < FRACTURE_WALL))
    load = traction_load(mdg, (0.25 * syy, syy, 0.0), outer).ravel()
    t3 = time.perf_counter()
    res = cm.solve_step(cm.zeros(), cm.zeros(), load,
                        options=NewtonOptions(linear_solver=linear_solver, max_iterations=100))
    t4 = time.perf_counter()
    print(f"\n## h_fracture = {h_fracture} m, h_far = {h_far} m: {g.num_cells} matrix cells, "
          f"{mdg.fracture.num_cells} fracture cells, {cm.unknowns.total} unknowns, "
          f"{floating_blocks(mdg).size} floating blocks; syy = {syy / 1e6:.1f} MPa, sxx = 0.25 syy")
    print(f"mesh + grid {t1 - t0:.2f} s, discretization (MPSA + interface operators) {t2 - t1:.2f} s, "
          f"Newton {t4 - t3:.2f} s, {res.iterations} iterations, converged {res.converged}")
    print(f"{'it':>3} {'residual':>10} {'step':>6} {'open':>5} {'stick':>5} {'slip':>5} {'changed':>7} "
          f"{'assemble_s':>10} {'solve_s':>8} {'asm/iter':>8}")
    for h in res.history:
        o, st, sl = h.state_counts
        share = h.seconds_assemble / (h.seconds_assemble + h.seconds_solve)
        print(f"{h.iteration:3d} {h.residual_norm:10.3e} {h.step:6.3f} {o:5d} {st:5d} {sl:5d} {h.changed.size:7d} "
              f"{h.seconds_assemble:10.3f} {h.seconds_solve:8.3f} {share:8.2f}")
    asm, sol = res.seconds_assemble, res.seconds_solve
    n = max(res.iterations, 1)
    full = [h for h in res.history if h.step == 1.0]
    asm_full = np.mean([h.seconds_assemble for h in full]) if full else float("nan")
    sol_full = np.mean([h.seconds_solve for h in full]) if full else float("nan")
    print(f"per iteration: assembly {asm / n:.3f} s, linear solve {sol / n:.3f} s, "
          f"assembly share {asm / (asm + sol):.2f} (target <= 0.30); full steps only: assembly "
          f"{asm_full:.3f} s (= one residual + Jacobian), share {asm_full / (asm_full + sol_full):.2f}")
    if profile:
        x = res.x
        prof = cProfile.Profile()
        prof.enable()
        cm.assemble(x, cm.zeros(), cm.zeros(), load)
        prof.disable()
        for key, what, limit in (("tottime", "own time", 12), ("cumulative", "cumulative time, refstate_dfm only", 25)):
            out = io.StringIO()
            stats = pstats.Stats(prof, stream=out).sort_stats(key)
            if key == "cumulative":
                stats.print_stats("refstate_dfm", limit)
            else:
                stats.print_stats(limit)
            text = out.getvalue().splitlines()
            start = next(i for i, line in enumerate(text) if "ncalls" in line)
            print(f"cProfile of one assembly, sorted by {what}:")
            print("\n".join(line.replace("/work/main/src/", "") for line in text[start:start + limit + 1]))
    return {"cells": g.num_cells, "iterations": res.iterations, "assemble": asm / n, "solve": sol / n,
            "discretize": t2 - t1}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--h-fracture", type=float, nargs="+", default=[0.8, 0.25])
    ap.add_argument("--h-far", type=float, default=30.0)
    ap.add_argument("--friction", type=float, default=0.6)
    ap.add_argument("--linear-solver", default="auto")
    ap.add_argument("--profile", action="store_true")
    args = ap.parse_args()
    print(f"# machine: {platform.machine()} {platform.processor()} python {platform.python_version()}")
    rows = [run(h, args.h_far, args.friction, args.linear_solver, args.profile) for h in args.h_fracture]
    print(f"\n{'cells':>8} {'newton':>6} {'discretize_s':>12} {'assemble_s/it':>13} {'solve_s/it':>10} "
          f"{'asm share':>9}")
    for r in rows:
        print(f"{r['cells']:8d} {r['iterations']:6d} {r['discretize']:12.2f} {r['assemble']:13.3f} "
              f"{r['solve']:10.3f} {r['assemble'] / (r['assemble'] + r['solve']):9.2f}")


if __name__ == "__main__":
    main()
