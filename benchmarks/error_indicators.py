"""Effectivity of the error indicators and one adaptation step vs uniform refinement (issue 18).

    python benchmarks/error_indicators.py [--positions N] [--quick] [--out docs/figures/indicators]

* flow: p = x(1-x) sin(2 pi y) on perturbed Delaunay triangles (n = 8..64), MPFA and TPFA;
  effectivity eta / sqrt(||grad(p - s_h)||^2 + ||u - sigma_h||^2) and eta / ||u - sigma_h||.
* mechanics: Sneddon's crack at 0 and 30 degrees, a/h = 5..40, the crack positions of
  ``verification/problems.py`` (``--positions``); effectivity eta / ||sigma - sigma_h|| per position.
* mechanics, the inclined crack under compression (20 deg, friction tan 30 deg,
  ``verification/problems.py::solve_compression_crack`` with Sneddon's mesh sizes here).
* adapt: cells vs stress error and opening error (Sneddon, 0 degrees) and vs stress, slip and
  contact-traction error (compression), uniform a/h = 5..40 against one adaptation step from
  a/h = 5 and 10 at several targets (geometric means over the positions).

Writes ``results.json``, ``effectivity.png`` and ``adapt.png`` to ``--out`` and prints markdown tables.
"""
from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

import numpy as np

from refstate_dfm.indicators import crack_adapt, crack_run, flow_manufactured_run
from refstate_dfm.verification.problems import OFFSETS

LEVELS = (5, 10, 20, 40)
BASES = (5, 10)
TARGETS = (0.15, 0.1, 0.07, 0.05)
COMPRESSION_TARGETS = (0.008, 0.005, 0.0035, 0.0025)


def gmean(v) -> float:
    return float(np.exp(np.mean(np.log(np.asarray(v, dtype=float)))))


def flow_study(ns=(8, 16, 32, 64)) -> list[dict]:
    rows = []
    for method in ("mpfa", "tpfa"):
        for n in ns:
            r = flow_manufactured_run(n, method=method)
            rows.append({"method": method, "n": n, "cells": r["cells"], "estimate": r["estimate"],
                         "potential_error": r["potential_error"], "flux_error": r["flux_error"],
                         "effectivity": r["effectivity"], "flux_effectivity": r["flux_effectivity"]})
    return rows


def mechanics_study(levels, offsets) -> list[dict]:
    rows = []
    for case, angle in (("sneddon", 0.0), ("sneddon", 30.0), ("compression", 20.0)):
        for lv in levels:
            runs = [crack_run(lv, angle, off, case=case) for off in offsets]
            eff = [r["estimate"] / r["stress_error"] for r in runs]
            rows.append({"case": case, "angle": angle, "level": lv, "cells": runs[0]["cells"],
                         "traction_error": gmean([r["traction_error"] for r in runs]) if case == "compression"
                         else None,
                         "estimate": gmean([r["estimate"] for r in runs]),
                         "stress_error": gmean([r["stress_error"] for r in runs]),
                         "opening_error": gmean([r["opening_error"] for r in runs]),
                         "effectivity": gmean(eff), "effectivity_min": min(eff), "effectivity_max": max(eff),
                         "seconds": sum(r["seconds"] for r in runs)})
    return rows


def adapt_study(bases, targets, offsets, case: str = "sneddon") -> list[dict]:
    rows = []
    for base in bases:
        for target in targets:
            pairs = [crack_adapt(base, target, 0.0, off, case=case) for off in offsets]
            after = [p[1] for p in pairs]
            rows.append({"case": case, "base": base, "target": target,
                         "cells": int(np.mean([r["cells"] for r in after])),
                         "traction_error": gmean([r["traction_error"] for r in after]) if case == "compression"
                         else None,
                         "fracture_cells": int(np.mean([r["fracture_cells"] for r in after])),
                         "estimate": gmean([r["estimate"] for r in after]),
                         "stress_error": gmean([r["stress_error"] for r in after]),
                         "opening_error": gmean([r["opening_error"] for r in after]),
                         "effectivity": gmean([r["estimate"] / r["stress_error"] for r in after])})
    return rows


def _uniform(res: dict, case: str) -> list[dict]:
    angle = 20.0 if case == "compression" else 0.0
    return [r for r in res["mechanics"] if r["case"] == case and r["angle"] == angle]


def figures(res: dict, out: Path) -> None:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(13, 3.8))
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(1, 3, 1)
    for method in ("mpfa", "tpfa"):
        rows = [r for r in res["flow"] if r["method"] == method]
        ax.plot([r["cells"] for r in rows], [r["effectivity"] for r in rows], "o-", label=f"flow {method}")
    for case, angle, label in (("sneddon", 0.0, "Sneddon 0 deg"), ("sneddon", 30.0, "Sneddon 30 deg"),
                               ("compression", 20.0, "compression 20 deg")):
        rows = [r for r in res["mechanics"] if r["case"] == case and r["angle"] == angle]
        ax.errorbar([r["cells"] for r in rows], [r["effectivity"] for r in rows],
                    yerr=[[r["effectivity"] - r["effectivity_min"] for r in rows],
                          [r["effectivity_max"] - r["effectivity"] for r in rows]],
                    fmt="s-", capsize=3, label=label)
    ax.set_xscale("log")
    ax.set_ylim(0.0, 1.3)
    ax.set_xlabel("cells")
    ax.set_ylabel("effectivity eta / error")
    ax.legend(fontsize=7)
    panels = (("sneddon", "adapt", (("stress_error", "stress", "o"), ("opening_error", "opening", "^"))),
              ("compression", "adapt_compression", (("stress_error", "stress", "o"), ("opening_error", "slip", "^"),
                                                    ("traction_error", "traction", "v"))))
    for k, (case, key, errors) in enumerate(panels):
        ax = fig.add_subplot(1, 3, 2 + k)
        uni = _uniform(res, case)
        for err, label, marker in errors:
            ax.loglog([r["cells"] for r in uni], [r[err] for r in uni], "k" + marker + "-", label=f"uniform: {label}")
            for base, color in zip(BASES, ("C0", "C1")):
                rows = [r for r in res[key] if r["base"] == base]
                ax.loglog([r["cells"] for r in rows], [r[err] for r in rows], marker + "--", color=color,
                          label=f"adapt from a/h={base}: {label}")
        ax.set_xlabel("cells")
        ax.set_ylabel("relative error")
        ax.set_title({"sneddon": "Sneddon crack", "compression": "crack under compression"}[case], fontsize=9)
        ax.legend(fontsize=6)
    fig.tight_layout()
    fig.savefig(out / "indicators.png", dpi=120)


def tables(res: dict) -> str:
    lines = ["| method | n | cells | estimate | ‖∇(p−s_h)‖ | ‖u−σ_h‖ | effectivity | vs flux error |",
             "|---|---|---|---|---|---|---|---|"]
    for r in res["flow"]:
        lines.append(f"| {r['method']} | {r['n']} | {r['cells']} | {r['estimate']:.4f} | {r['potential_error']:.4f} "
                     f"| {r['flux_error']:.4f} | {r['effectivity']:.4f} | {r['flux_effectivity']:.3f} |")
    lines += ["", "| case | angle | a/h | cells | estimate | ‖σ−σ_h‖/‖σ‖ | effectivity (gmean) "
              "| min–max over positions | opening / slip error | traction error |",
              "|---|---|---|---|---|---|---|---|---|---|"]
    for r in res["mechanics"]:
        tr = "–" if r["traction_error"] is None else f"{r['traction_error']:.5f}"
        lines.append(f"| {r['case']} | {r['angle']:.0f}° | {r['level']} | {r['cells']} | {r['estimate']:.4f} "
                     f"| {r['stress_error']:.4f} | {r['effectivity']:.3f} "
                     f"| {r['effectivity_min']:.3f}–{r['effectivity_max']:.3f} "
                     f"| {r['opening_error']:.5f} | {tr} |")
    for case, key in (("sneddon", "adapt"), ("compression", "adapt_compression")):
        lines += ["", f"{case}:", "", "| mesh | target | cells | fracture cells | estimate | ‖σ−σ_h‖/‖σ‖ "
                  "| opening / slip error | traction error |", "|---|---|---|---|---|---|---|---|"]
        for r in _uniform(res, case):
            tr = "–" if r["traction_error"] is None else f"{r['traction_error']:.5f}"
            lines.append(f"| uniform a/h = {r['level']} | – | {r['cells']} | {2 * r['level']} | {r['estimate']:.4f} "
                         f"| {r['stress_error']:.4f} | {r['opening_error']:.5f} | {tr} |")
        for r in res[key]:
            tr = "–" if r["traction_error"] is None else f"{r['traction_error']:.5f}"
            lines.append(f"| adapt from a/h = {r['base']} | {r['target']} | {r['cells']} | {r['fracture_cells']} "
                         f"| {r['estimate']:.4f} | {r['stress_error']:.4f} | {r['opening_error']:.5f} | {tr} |")
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--positions", type=int, default=len(OFFSETS))
    ap.add_argument("--quick", action="store_true", help="coarse levels only (a few seconds)")
    ap.add_argument("--out", default="docs/figures/indicators")
    args = ap.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    offsets = OFFSETS[:args.positions]
    t0 = time.perf_counter()
    levels = LEVELS[:2] if args.quick else LEVELS
    res = {"flow": flow_study((8, 16) if args.quick else (8, 16, 32, 64)),
           "mechanics": mechanics_study(levels, offsets),
           "adapt": adapt_study(BASES[:1] if args.quick else BASES, TARGETS[:2] if args.quick else TARGETS, offsets),
           "adapt_compression": adapt_study(BASES[:1] if args.quick else BASES,
                                            COMPRESSION_TARGETS[:2] if args.quick else COMPRESSION_TARGETS,
                                            offsets, case="compression"),
           "positions": len(offsets), "load": os.getloadavg()}
    res["seconds"] = time.perf_counter() - t0
    (out / "results.json").write_text(json.dumps(res, indent=1))
    figures(res, out)
    print(tables(res))
    print(f"\n{res['seconds']:.0f} s, load average {res['load']}")


if __name__ == "__main__":
    main()
