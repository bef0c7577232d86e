"""How sensitive is the initializer's semi-smooth Newton path to the accuracy of its linear solves?
(issue 17, docs/iterative_solvers.md "Open-dominated regime").

    python benchmarks/newton_sensitivity.py perturb --regime open --eps 1e-12 1e-8 1e-6
    python benchmarks/newton_sensitivity.py compare --regime open --out lu_vs_gmres.json
    python benchmarks/newton_sensitivity.py same-x0 --regime open --out open_x0.json

The demo scene with the synthetic network at 1 m / 10.8 m (``--size``), direct solver (pardiso
where installed). ``perturb``: every Newton step's LU solution x is replaced by x (1 + eps z), z
seeded standard normal noise; prints whether the initialization still converges and its Newton
iterations. ``compare``: along the direct path, each Newton system is also solved by the
iterative solver (``solver.linear_solver = "iterative"``'s GMRES); the relative difference of the
two solutions and both residuals per system. ``same-x0``: one initialization with each solver,
their Newton paths, final contact states and the largest scaled difference of the two X0 per
unknown. Regimes as in ``benchmarks/iterative_solver.py``
(``open``: ``loads.hydrostatic_datum = 0``). Not a test.
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from iterative_solver import REGIMES  # noqa: E402


def _model(size: str, regime: str, solver: str = "auto"):
    import refstate_dfm as rd
    from refstate_dfm.cli import demo_scene

    hf, hfar = (float(v) for v in size.split("/"))
    over = {"mesh.h_fracture": hf, "mesh.h_far": hfar, "solver.linear_solver": solver, **REGIMES[regime]}
    return rd.build(demo_scene(over, synthetic=True)[0])


def _wrap(model, on_solve) -> None:
    """Route every Newton solve through ``on_solve(a, b, x) -> x'`` (x the direct solution)."""
    real = model.solver.factorize

    def factorize(a):
        fac = real(a)
        return lambda b: on_solve(a, b, fac(b))

    model.solver.factorize = factorize


def perturb(size: str, regime: str, eps: float) -> dict:
    model = _model(size, regime)
    rng = np.random.default_rng(1)
    count = [0]

    def on_solve(a, b, x):
        count[0] += 1
        return x * (1.0 + eps * rng.standard_normal(x.size))

    _wrap(model, on_solve)
    t0 = time.perf_counter()
    init = model.initialize()
    return {"regime": regime, "size": size, "eps": eps, "converged": bool(init.converged),
            "newton": [h.newton_iterations for h in init.history], "newton_systems": count[0],
            "seconds": time.perf_counter() - t0, "stop_reason": init.stop_reason[:300]}


def compare(size: str, regime: str) -> list[dict]:
    from refstate_dfm.solvers.factory import make_linear_solver

    model = _model(size, regime)
    it = make_linear_solver("iterative", model)
    rows: list[dict] = []

    def on_solve(a, b, x):
        fallbacks = it.krylov.fallbacks
        y = it.factorize(a)(b)
        nb = np.linalg.norm(b)
        rx, ry = np.linalg.norm(b - a @ x) / nb, np.linalg.norm(b - a @ y) / nb
        d = float(np.linalg.norm(x - y) / np.linalg.norm(x))
        rows.append({"system": len(rows) + 1, "gmres_iterations": it.krylov.iterations[-1],
                     "fallback": it.krylov.fallbacks > fallbacks, "res_lu": rx, "res_gmres": ry, "rel_diff": d,
                     "diff_over_res": d / max(rx, ry, 1e-300)})
        print(json.dumps(rows[-1]), flush=True)
        return x

    _wrap(model, on_solve)
    init = model.initialize()
    print(f"converged {init.converged}, Newton {[h.newton_iterations for h in init.history]}", flush=True)
    return rows


def same_x0(size: str, regime: str) -> dict:
    """Initialize with the direct and with the iterative solver: both Newton paths, both final
    contact states, and the largest difference of the two X0 per unknown, in the model's scaled
    units (``Model.increment_scale``: displacements times c, pressures over t_char, ...)."""
    out: dict = {"regime": regime, "size": size}
    scaled = {}
    for solver in ("auto", "iterative"):
        model = _model(size, regime, solver)
        t0 = time.perf_counter()
        init = model.initialize()
        k = getattr(model.solver, "krylov", None)
        zero = np.zeros(model.unknowns.total)
        states = model.contact_states(zero, zero, init.reference, model.params)
        out[solver] = {"converged": bool(init.converged), "newton": [h.newton_iterations for h in init.history],
                       "seconds": time.perf_counter() - t0,
                       "states": [int(np.count_nonzero(states == i)) for i in range(3)],
                       "gmres": None if k is None else [int(i) for i in k.iterations],
                       "fallbacks": None if k is None else int(k.fallbacks)}
        print(json.dumps(out[solver]), flush=True)
        ref = init.reference
        x = model.unknowns.join({n: ref.get(n, m) for n, m in zip(model.unknowns.names, model.unknowns.sizes)})
        scaled[solver] = (model.increment_scale() * x, model)
    (a, model), (b, _) = scaled["auto"], scaled["iterative"]
    out["per_unknown"] = {n: float(np.abs(v).max()) if v.size else 0.0
                          for n, v in model.unknowns.split(a - b).items()}
    out["max_scaled_x0"] = float(np.abs(a).max())
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("what", choices=["perturb", "compare", "same-x0"])
    ap.add_argument("--regime", default="open", choices=list(REGIMES))
    ap.add_argument("--size", default="1/10.8")
    ap.add_argument("--eps", type=float, nargs="+", default=[1e-12, 1e-10, 1e-8, 1e-6])
    ap.add_argument("--out", default=None, help="compare: write the rows to this JSON file")
    args = ap.parse_args()
    if args.what == "perturb":
        for eps in args.eps:
            print(json.dumps(perturb(args.size, args.regime, eps)), flush=True)
        return
    if args.what == "same-x0":
        res = same_x0(args.size, args.regime)
        print(json.dumps(res, indent=1))
        if args.out:
            Path(args.out).write_text(json.dumps(res, indent=1) + "\n")
        return
    rows = compare(args.size, args.regime)
    if args.out:
        Path(args.out).write_text(json.dumps(rows, indent=1) + "\n")


if __name__ == "__main__":
    main()
