"""Where the fracture error lives (issue 18): the Salt Cove h_fracture ladder ungraded
("uniform", ``tip_refinement = intersection_refinement = 1``), with the library's default tip
grading ("default", ``[mesh] tip_refinement``'s default) and with strong tip and intersection
grading ("graded", ``--ratio``), errors split by region, against one reference (ungraded, or
graded by ``--reference-ratio``).

    python benchmarks/fracture_error.py [--cache DIR] [--levels 2 1 0.5] [--refined 2 1]
        [--ratio 0.05] [--reference 0.25] [--reference-ratio 1] [--exclude D] [--window W]
        [--cached-only] [--docs]

Every run is a subprocess of the accuracy study (``refstate_dfm.studies.accuracy``, cached by
key, the default forward run with its fixed, distributed injection source). Errors: relative L2
against the reference run (unrefined, finest level), per quantity (t_n, |t_t|, slip of X0, a_mech
and the fracture pressure change after the injection) and per region (cells within 2 h_fracture
of a tip or intersection, "singular", vs the rest, "regular"; each normalized by the norm over
all cells so the squares add up). ``--docs`` writes docs/data/accuracy/fracture_regions.{csv,json},
the pointwise-error plot docs/figures/accuracy/fracture_pointwise.png, the errors at equal wall time
against the uniform ladder (``equal_time``) and the generated section
``fracture_regions`` of docs/accuracy_cost.md. Not a test; timings are of a shared machine.
"""
from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

import numpy as np

from refstate_dfm.scene import Mesh, load_scene
from refstate_dfm.studies.accuracy import (
    REGION_QUANTITIES,
    REGIONS,
    Config,
    FractureMesh,
    StudyPlan,
    _fmt,
    default_forward,
    end_nodes,
    fracture_pointwise,
    machine_description,
    nearest_segment,
    region_masks,
    run_study,
    scene_errors,
    singular_points,
    update_markers,
    write_table,
)

QUANTITY_NAMES = {"traction_n": "t_n", "traction_t": "|t_t|", "slip": "slip", "aperture": "a_mech",
                  "pressure": "Δp_f"}


def plan(scene, levels, refined, ratio, reference, reference_ratio: float = 1.0) -> StudyPlan:
    off = (("mesh.tip_refinement", 1.0), ("mesh.intersection_refinement", 1.0))
    graded_ref = (("mesh.tip_refinement", reference_ratio), ("mesh.intersection_refinement", reference_ratio))
    ref = Config("reference", f"h_fracture={_fmt(reference)}" + (
        f", refinement={_fmt(reference_ratio)}" if reference_ratio != 1.0 else ""),
        (("mesh.h_fracture", reference), *graded_ref))
    configs = [ref]
    configs += [Config("uniform", f"h_fracture={_fmt(h)}", (("mesh.h_fracture", h), *off)) for h in levels]
    tip = Mesh().tip_refinement  # the library's default grading (tips only)
    configs += [Config("default", f"h_fracture={_fmt(h)}, default tips={_fmt(tip)}", (("mesh.h_fracture", h),))
                for h in levels]
    configs += [Config("graded", f"h_fracture={_fmt(h)}, refinement={_fmt(ratio)}",
                       (("mesh.h_fracture", h), ("mesh.tip_refinement", ratio),
                        ("mesh.intersection_refinement", ratio))) for h in refined]
    return StudyPlan("salt_cove_regions", configs, scene, ref, default_forward(scene))


PROLONGED = ("traction_n", "traction_t", "aperture", "pressure")


def _prolongation(run: dict, ref: dict) -> tuple[FractureMesh, np.ndarray]:
    """The reference's fracture cells and, for each, the run's cell nearest its midpoint."""
    ff = FractureMesh(ref["segments"])
    return ff, nearest_segment(run["segments"], ff.centers)[0]


def prolonged_errors(run: dict, ref: dict, exclude: float | None = None) -> dict[str, float]:
    """Relative L2 errors on the *reference's* fracture cells: each reference cell takes the value
    of the run's cell nearest its midpoint (the run's piecewise-constant field prolonged), so
    every run is measured on the same cells. :func:`scene_errors` compares each run's cells with
    the reference's averages over them instead, which credits coarse cells with averaging out
    what they do not resolve. ``exclude`` (m): also ``perr_{q}_far``, the relative error over the
    reference's cells farther than ``exclude`` from every tip and intersection (one fixed set of
    cells for all runs, the Salt Cove analogue of the verification cracks' "tips excluded")."""
    from scipy.spatial import cKDTree

    ff, owner = _prolongation(run, ref)
    w = ff.lengths
    masks = {"": np.ones(w.size, dtype=bool)}
    if exclude is not None:
        pts = singular_points(ref["segments"], ref["box"])
        masks["_far"] = cKDTree(pts).query(ff.centers)[0] > exclude if pts.size else masks[""]
    out = {}
    for q in PROLONGED:
        if q in run and q in ref:
            for suffix, m in masks.items():
                norm = float(np.sqrt(np.sum(w[m] * ref[q][m] ** 2)))
                diff = float(np.sqrt(np.sum(w[m] * (run[q][owner][m] - ref[q][m]) ** 2)))
                out[f"perr_{q}{suffix}"] = diff / norm if norm > 0 else np.nan
    if exclude is not None:
        out["perr_far_fraction"] = float(np.sum(w[masks["_far"]]) / np.sum(w))
    return out


def window_errors(run: dict, ref: dict, window: float) -> dict[str, float]:
    """Relative errors of the fracture fields integrated over fixed windows: the squares of side
    ``window`` (m) of a grid from the box corner, each window's integral over the reference's
    fracture cells in it (the run's field prolonged as in :func:`prolonged_errors`), then the
    relative L2 error over the windows, ``werr_{q}``. A weak measure: finite for fields the L2
    norm cannot hold (a traction growing like r^-1/2 towards an intersection), and the force per
    window is what a coarse cell can get right."""
    ff, owner = _prolongation(run, ref)
    w = ff.lengths
    box = np.asarray(ref["box"], dtype=float)
    ij = np.floor((ff.centers - box[:2]) / window).astype(np.int64)
    _, win = np.unique(ij, axis=0, return_inverse=True)
    win = win.ravel()
    out = {}
    for q in PROLONGED:
        if q in run and q in ref:
            fr = np.bincount(win, weights=w * ref[q])
            fc = np.bincount(win, weights=w * run[q][owner])
            norm = float(np.sqrt(np.sum(fr**2)))
            out[f"werr_{q}"] = float(np.sqrt(np.sum((fc - fr) ** 2))) / norm if norm > 0 else np.nan
    return out


def contact_extremes(run: dict) -> dict[str, float]:
    """The contact traction's extremes of X0: the cells with t_n >= 0 (open, under an in-situ
    compression of ~65 MPa on every Salt Cove fracture) and the largest |t_n| over the median
    |t_n|, each with the distance of those cells' midpoints from the nearest tip or intersection
    (median, m) and the open cells by the kind of their nearest singular point (a tip, a T where a
    fracture ends on another, an X): where the traction is wrong pointwise (docs/accuracy_cost.md)."""
    from scipy.spatial import cKDTree

    seg, tn, box = run["segments"], run["traction_n"], run["box"]
    mid = 0.5 * (seg[:, :2] + seg[:, 2:])
    pts, deg = singular_points(seg, box, with_degree=True)
    dist, near = cKDTree(pts).query(mid) if pts.size else (np.full(tn.size, np.inf), np.zeros(tn.size, dtype=int))
    open_ = tn >= 0.0
    peak = int(np.argmax(np.abs(tn)))
    out = {"open_cells": int(open_.sum()),
           "open_distance": float(np.median(dist[open_])) if open_.any() else float("nan"),
           "tn_peak_ratio": float(np.abs(tn[peak]) / np.median(np.abs(tn))), "tn_peak_distance": float(dist[peak])}
    for kind, d in (("tip", 1), ("T", 3), ("X", 4)):
        out[f"open_near_{kind}"] = int(np.sum(open_ & (deg[near] == d))) if pts.size else 0
    return out


BRANCH_KINDS = ("tip", "T_end", "T_through", "X")


def branch_profiles(run: dict, cells: int = 6) -> dict[str, np.ndarray]:
    """t_n / median |t_n| of X0 (positive in compression, 0 where open) on the first ``cells``
    fracture cells of every branch leaving a singular point, rows = branches (NaN past a branch's
    end), by kind: ``tip``; ``T_end``, the fracture that ends at a T; ``T_through``, the two
    branches of the fracture it ends on (the pair of the three closest to opposite); ``X``."""
    seg, tn = run["segments"], run["traction_n"]
    e = end_nodes(seg, run["box"])
    a, b = e.cell_node[:, 0], e.cell_node[:, 1]
    incident = [[] for _ in range(e.degree.size)]
    for c in range(seg.shape[0]):
        incident[a[c]].append(c)
        incident[b[c]].append(c)
    med = float(np.median(np.abs(tn)))
    out: dict[str, list] = {k: [] for k in BRANCH_KINDS}
    for node in np.flatnonzero(e.singular):
        p, inc = e.points[node], incident[node]
        away = np.array([(seg[c, 2:] if a[c] == node else seg[c, :2]) - p for c in inc])
        away /= np.linalg.norm(away, axis=1, keepdims=True)
        if len(inc) == 1:
            kinds = ["tip"]
        elif len(inc) == 3:
            dots = away @ away.T + 3.0 * np.eye(3)
            i, j = np.unravel_index(np.argmin(dots), dots.shape)
            kinds = ["T_through" if k in (i, j) else "T_end" for k in range(3)]
        else:
            kinds = ["X"] * len(inc)
        for c, kind in zip(inc, kinds):
            chain, at = [c], node
            while len(chain) < cells:
                nxt = b[chain[-1]] if a[chain[-1]] == at else a[chain[-1]]
                if e.degree[nxt] != 2:
                    break
                at = nxt
                chain.append(next(x for x in incident[nxt] if x != chain[-1]))
            row = np.full(cells, np.nan)
            row[:len(chain)] = -tn[chain] / med
            out[kind].append(row)
    return {k: np.array(v).reshape(-1, cells) for k, v in out.items()}


def branch_table(rows: list[dict], arrays: dict) -> str:
    """Per run and kind of singular point: the branches' first three cells' t_n / median |t_n|
    (median over branches, and the largest), and the open first cells."""
    head = ["run", "kind", "branches", "cell 1: median / largest", "cell 2", "cell 3", "open first cells"]
    out = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in rows:
        run = arrays.get("reference" if r["group"] == "reference" else r["label"])
        if run is None:
            continue
        prof = branch_profiles(run)
        for kind in BRANCH_KINDS:
            m = prof[kind]
            if m.shape[0] == 0:
                continue
            cols = [f"{np.nanmedian(m[:, k]):.2f} / {np.nanmax(m[:, k]):.2f}" for k in range(3)]
            out.append(f"| {r['label']} | {kind} | {m.shape[0]} | " + " | ".join(cols)
                       + f" | {int(np.sum(m[:, 0] <= 0.0))} |")
    return "\n".join(out)


def extremes_table(rows: list[dict]) -> str:
    head = ["run", "fracture cells", "open cells (t_n >= 0)", "nearest a tip / T / X", "their distance (m, median)",
            "max \\|t_n\\| / median", "its distance (m)"]
    out = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in rows:
        if "open_cells" in r:
            out.append(f"| {r['label']} | {r['fracture_cells']} | {r['open_cells']} | {r['open_near_tip']} / "
                       f"{r['open_near_T']} / {r['open_near_X']} | {r['open_distance']:.3g} | "
                       f"{r['tn_peak_ratio']:.2f} | {r['tn_peak_distance']:.3g} |")
    return "\n".join(out)


def rows_of(records, cache: Path, exclude: float | None = None,
            window: float | None = None) -> tuple[list[dict], dict]:
    ref_rec = next(r for r in records if r.config.group == "reference")
    ref = dict(np.load(cache / f"{ref_rec.key}.npz"))
    memo: dict = {}
    rows, arrays = [], {}
    for rec in records:
        res = rec.result
        row = {"group": rec.config.group, "label": rec.config.label, "status": res.get("status"),
               "h_fracture": res.get("h_fracture"), "cells": res.get("cells"),
               "fracture_cells": res.get("fracture_cells"), "t_total": res.get("seconds", {}).get("total"),
               "t_mesh": res.get("seconds", {}).get("mesh"), "load_average": res.get("load_average")}
        if res.get("status") in ("ok", "not_converged"):
            row.update(contact_extremes(ref if rec is ref_rec else dict(np.load(cache / f"{rec.key}.npz"))))
        if rec is not ref_rec and res.get("status") in ("ok", "not_converged"):
            run = dict(np.load(cache / f"{rec.key}.npz"))
            arrays[rec.config.label] = run
            for k, v in scene_errors(run, ref, memo).items():
                row[f"err_{k}"] = v
            row.update(prolonged_errors(run, ref, exclude))
            if window is not None:
                row.update(window_errors(run, ref, window))
        rows.append(row)
    return rows, {"reference": ref, **arrays}


def md_table(rows: list[dict]) -> str:
    head = ["run", "cells", "fracture cells", "wall (s)", "singular cells"]
    for q in REGION_QUANTITIES:
        head += [f"{QUANTITY_NAMES[q]} all", "near tips/int.", "elsewhere"]
    out = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in rows:
        if r["group"] == "reference":
            continue
        cells = [r["label"], str(r["cells"]), str(r["fracture_cells"]), f"{r['t_total']:.0f}",
                 f"{100 * r.get('err_singular_cells', float('nan')):.0f} %"]
        for q in REGION_QUANTITIES:
            cells += [f"{r.get(f'err_{q}', float('nan')):.3g}"] + [
                f"{r.get(f'err_{q}_{g}', float('nan')):.3g}" for g in REGIONS]
        out.append("| " + " | ".join(cells) + " |")
    return "\n".join(out)


def prolonged_table(rows: list[dict], suffix: str = "", prefix: str = "perr") -> str:
    """The errors of :func:`prolonged_errors` (``suffix`` "_far": away from the singular points;
    ``prefix`` "werr": :func:`window_errors`)."""
    head = ["run", "cells", "wall (s)"] + [QUANTITY_NAMES[q] for q in PROLONGED]
    out = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in rows:
        if r["group"] != "reference" and f"{prefix}_traction_n{suffix}" in r:
            out.append("| " + " | ".join([r["label"], str(r["cells"]), f"{r['t_total']:.0f}"]
                                         + [f"{r.get(f'{prefix}_{q}{suffix}', float('nan')):.3g}" for q in PROLONGED])
                       + " |")
    return "\n".join(out)


def orders(rows: list[dict]) -> str:
    lines = []
    for group in ("uniform", "default", "graded"):
        rs = sorted([r for r in rows if r["group"] == group and "err_traction_n" in r], key=lambda r: -r["h_fracture"])
        for a, b in zip(rs, rs[1:]):
            f = np.log(a["h_fracture"] / b["h_fracture"])
            parts = []
            for q in REGION_QUANTITIES:
                for g in ("", *REGIONS):
                    k = f"err_{q}" + (f"_{g}" if g else "")
                    if k in a and k in b and a[k] > 0 and b[k] > 0:
                        parts.append(f"{QUANTITY_NAMES[q]}{' ' + g if g else ''} {np.log(a[k] / b[k]) / f:.2f}")
            lines.append(f"- {group} h_fracture {_fmt(a['h_fracture'])} → {_fmt(b['h_fracture'])}: " + ", ".join(parts))
    return "\n".join(lines)


def equal_time(rows: list[dict], base: str = "uniform", region: str = "", prefix: str = "err",
               quantities: tuple[str, ...] = REGION_QUANTITIES) -> str:
    """Each other run's error against the ``base`` ladder's at the same wall time: the base's
    error interpolated log-log in the wall time between its bracketing runs (outside its range:
    not reported), divided by the run's. > 1: the run is that many times more accurate than the
    base ladder at its cost. ``region``: "" all cells, else one of ``REGIONS``; ``prefix``
    ``"perr"``: the errors on the reference's cells (:func:`prolonged_errors`)."""
    suffix = f"_{region}" if region else ""
    ladder = sorted((r for r in rows if r["group"] == base and r.get("t_total") and "err_traction_n" in r),
                    key=lambda r: r["t_total"])
    t = np.log([r["t_total"] for r in ladder])
    lines = []
    for r in rows:
        if r["group"] in ("reference", base) or not r.get("t_total") or "err_traction_n" not in r:
            continue
        x = np.log(r["t_total"])
        if len(ladder) < 2 or not (t[0] <= x <= t[-1]):
            lines.append(f"- {r['label']} ({r['t_total']:.0f} s): outside the {base} ladder's wall times")
            continue
        parts = []
        for q in quantities:
            e = np.log([lr[f"{prefix}_{q}{suffix}"] for lr in ladder])
            parts.append(f"{QUANTITY_NAMES[q]} {np.exp(np.interp(x, t, e)) / r[f'{prefix}_{q}{suffix}']:.2f}x")
        lines.append(f"- {r['label']} ({r['t_total']:.0f} s): " + ", ".join(parts))
    return "\n".join(lines)


def plot_pointwise(arrays: dict, labels: list[str], out: Path, n_fractures: int = 3) -> Path:
    import matplotlib.pyplot as plt

    ref = arrays["reference"]
    ff = FractureMesh(ref["segments"])
    box = ref["box"]
    first = arrays[labels[0]]
    # the longest polylines of the first run: chains of its segments (by input segment is not
    # stored; use the fracture cells' straight runs: group cells by direction and line offset)
    seg = first["segments"]
    d = seg[:, 2:] - seg[:, :2]
    ang = np.round(np.degrees(np.arctan2(d[:, 1], d[:, 0])) % 180.0, 1)
    nrm = np.column_stack([-np.sin(np.radians(ang)), np.cos(np.radians(ang))])
    off = np.round(np.einsum("ij,ij->i", nrm, seg[:, :2]), 1)
    keys, inv, cnt = np.unique(np.column_stack([ang, off]), axis=0, return_inverse=True, return_counts=True)
    picks = np.argsort(-cnt)[:n_fractures]
    fig, axes = plt.subplots(len(picks), 2, figsize=(11, 2.8 * len(picks)), squeeze=False)
    for row, k in enumerate(picks):
        for col, q in enumerate(("traction_n", "aperture")):
            ax = axes[row, col]
            for label in labels:
                run = arrays[label]
                s2 = run["segments"]
                d2 = s2[:, 2:] - s2[:, :2]
                a2 = np.round(np.degrees(np.arctan2(d2[:, 1], d2[:, 0])) % 180.0, 1)
                n2 = np.column_stack([-np.sin(np.radians(a2)), np.cos(np.radians(a2))])
                o2 = np.round(np.einsum("ij,ij->i", n2, s2[:, :2]), 1)
                m = (np.abs(a2 - keys[k, 0]) < 0.15) & (np.abs(o2 - keys[k, 1]) < 0.15)
                if not m.any() or q not in run:
                    continue
                cf = FractureMesh(s2)
                diff, avg = fracture_pointwise(cf, ff, run[q], ref[q])
                scale = np.sqrt(np.mean(ref[q] ** 2))
                t = np.array([np.cos(np.radians(keys[k, 0])), np.sin(np.radians(keys[k, 0]))])
                s = cf.centers[m] @ t
                o = np.argsort(s)
                sing = region_masks(s2, box, float(run["h_fracture"]))["singular"][m][o]
                line, = ax.plot(s[o], diff[m][o] / scale, lw=0.8, label=label)
                ax.plot(s[o][sing], diff[m][o][sing] / scale, ".", ms=3, color=line.get_color())
            ax.set_title(f"{QUANTITY_NAMES[q]}: fracture at {keys[k, 0]:.0f}°, offset {keys[k, 1]:.0f} m", fontsize=9)
            ax.set_xlabel("position along the fracture (m)")
            ax.set_ylabel("error / rms(reference)")
            ax.grid(alpha=0.3)
    axes[0, 0].legend(fontsize=7)
    fig.suptitle("Pointwise fracture error against the reference (dots: within 2 h_fracture of a tip or "
                 "intersection)", fontsize=9)
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--scene", default="examples/scenes/salt_cove.toml")
    p.add_argument("--cache", default=os.environ.get("REFSTATE_DFM_CACHE", str(Path.home() / ".cache" / "refstate_dfm"))
                   + "/accuracy")
    p.add_argument("--levels", type=float, nargs="+", default=[2.0, 1.0, 0.5])
    p.add_argument("--refined", type=float, nargs="+", default=[2.0, 1.0])
    p.add_argument("--ratio", type=float, default=0.05)
    p.add_argument("--reference", type=float, default=0.25)
    p.add_argument("--reference-ratio", type=float, default=1.0,
                   help="tip and intersection refinement of the reference (1: ungraded, the default)")
    p.add_argument("--exclude", type=float, default=None,
                   help="also the errors on the reference's cells farther than this (m) from tips and intersections")
    p.add_argument("--window", type=float, default=None,
                   help="also the errors of the fields integrated over square windows of this side (m)")
    p.add_argument("--cached-only", action="store_true", help="run nothing; tables from the cached runs")
    p.add_argument("--docs", action="store_true")
    p.add_argument("--out", default="fracture_error_study")
    args = p.parse_args(argv)
    scene = load_scene(args.scene)
    cache = Path(args.cache)
    pl = plan(scene, args.levels, args.refined, args.ratio, args.reference, args.reference_ratio)
    records = run_study(pl, cache, cached_only=args.cached_only)
    rows, arrays = rows_of(records, cache, args.exclude, args.window)
    data = Path("docs/data/accuracy") if args.docs else Path(args.out)
    figs = Path("docs/figures/accuracy") if args.docs else Path(args.out)
    meta = {"machine": machine_description(), "forward": pl.forward, "reference": pl.reference.label}
    write_table(rows, data / "fracture_regions", meta)
    labels = [r["label"] for r in rows if r["group"] != "reference" and r["label"] in arrays]
    chosen = [lab for lab in labels if lab.startswith(("h_fracture=1", "h_fracture=2"))][:4] or labels[:3]
    fig = plot_pointwise(arrays, chosen, figs / "fracture_pointwise.png")
    table = (md_table(rows) + "\n\nObserved orders:\n\n" + orders(rows)
             + "\n\nAt equal wall time, the uniform ladder's error over the run's (log-log interpolation), "
             + "all cells:\n\n" + equal_time(rows)
             + f"\n\nthe same, cells {REGIONS[1]} (not within 2 h_fracture of a tip or intersection):\n\n"
             + equal_time(rows, region=REGIONS[1])
             + "\n\nErrors on the reference's cells (each run's field prolonged, `prolonged_errors`):\n\n"
             + prolonged_table(rows) + "\n\nand at equal wall time against the uniform ladder:\n\n"
             + equal_time(rows, prefix="perr", quantities=PROLONGED))
    table += "\n\nThe contact traction's extremes of X0 (`contact_extremes`):\n\n" + extremes_table(rows)
    table += ("\n\nt_n / median |t_n| of X0 on the first cells of the branches leaving each kind of singular "
              "point (`branch_profiles`):\n\n" + branch_table(rows, arrays))
    if args.exclude is not None:
        far = next((r["perr_far_fraction"] for r in rows if "perr_far_fraction" in r), float("nan"))
        table += (f"\n\nThe same on the reference's cells farther than {_fmt(args.exclude)} m from every tip and "
                  f"intersection ({100 * far:.0f} % of the fracture length; one set of cells for all runs):\n\n"
                  + prolonged_table(rows, "_far") + "\n\nand at equal wall time against the uniform ladder:\n\n"
                  + equal_time(rows, region="far", prefix="perr", quantities=PROLONGED))
    if args.window is not None:
        table += (f"\n\nThe fields integrated over {_fmt(args.window)} m square windows (`window_errors`; the "
                  "force per window for t_n):\n\n" + prolonged_table(rows, prefix="werr")
                  + "\n\nand at equal wall time against the uniform ladder:\n\n"
                  + equal_time(rows, prefix="werr", quantities=PROLONGED))
    print(table)
    print(json.dumps({"figure": str(fig)}))
    if args.docs:
        update_markers(Path("docs/accuracy_cost.md"), {"fracture_regions": table})
    return 0


if __name__ == "__main__":
    sys.exit(main())
