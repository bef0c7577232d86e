"""Flemisch et al. 2018 flow benchmarks, cases 2, 3 and 4 (examples/scenes/benchmarks): the
pressure along the benchmark's lines against the published curves (tests/data/flemisch2018),
and the figures of docs/fracture_flow.md (docs/figures/benchmarks/).

    python benchmarks/flemisch_benchmarks.py            # table of measured differences + figures
    python benchmarks/flemisch_benchmarks.py --refine   # also at h/2 and h/4 (convergence)

B. Flemisch, I. Berre, W. Boon, A. Fumagalli, N. Schwenck, A. Scotti, I. Stefansson, A. Tatomir,
"Benchmarks for single-phase flow in fractured porous media", Adv. Water Resources 111 (2018)
239-258. The module is also what ``tests/test_flemisch_benchmarks.py`` uses: it provides the
solve, the sampling along a line and the difference measure.

**Inflow (case 2).** Case 2 prescribes the Darcy velocity u.n = -1 on the left side: the scene
boundary ``[boundary.left] flow = { flux = 1.0 }``. Fracture ends on that side stay closed (the
benchmark's inflow a * u through the fracture's cross-section, 1e-4 of the total, is left out).

**Difference measure.** The cell values of our solution (piecewise constant, as the benchmark's
cell-centred participants plot them) at the points of the published curve, against the curve's
values: ``sqrt(int (p - p_ref)^2 ds / L) / dp`` over the line's arc length ``s``, with ``dp``
the pressure range of the case (the normalization of the paper's matrix errors).

Not a test (the assertions are in tests/test_flemisch_benchmarks.py).
"""
from __future__ import annotations

import argparse
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree

import refstate_dfm as rd
from refstate_dfm.equations.flow import fracture_darcy_flux
from refstate_dfm.grids.mdgrid import SIDE_NAMES

ROOT = Path(__file__).resolve().parents[1]
SCENES = ROOT / "examples" / "scenes" / "benchmarks"
REFERENCE = ROOT / "tests" / "data" / "flemisch2018"
FIGURES = ROOT / "docs" / "figures" / "benchmarks"

#: half length of the blocking piece a conductive fracture gets where it crosses a blocking one
#: (the case-3 "blocked crossings" scenes; 2 * delta = h_fracture / 2 of those scenes)
CROSSING_HALF_LENGTH = 0.0025


# ---------------------------------------------------------------------------- the cases
@dataclass(frozen=True)
class Line:
    """A published curve: ``file`` in tests/data/flemisch2018 (columns x, y, p); ``field`` the
    field of ours it is compared with (``pressure``: matrix cells; ``fracture_pressure``: the
    fracture cells the line runs along)."""

    label: str
    file: str
    field: str = "pressure"


@dataclass(frozen=True)
class Case:
    scene: str
    lines: tuple[Line, ...]
    #: pressure range of the case (normalization of the differences): cases 3 and 4 the Dirichlet
    #: values; case 2 the published curves' maximum minus the outlet pressure 1 (a lower bound of
    #: the range, so the relative differences are, if anything, overstated)
    dp: float
    curve: str  # what the published curves are (legend of the figures)


CASES: dict[str, Case] = {
    "2_conductive": Case("flemisch2018_case2_conductive.toml",
                         (Line("y = 0.7", "case2_conductive_y0.7.csv"),
                          Line("x = 0.5 (fracture)", "case2_conductive_x0.5.csv", "fracture_pressure")),
                         dp=0.4963, curve="reference (MFD)"),
    "2_blocking": Case("flemisch2018_case2_blocking.toml",
                       (Line("(0, 0.1)-(0.9, 1)", "case2_blocking_diagonal.csv"),),
                       dp=2.3392, curve="reference (MFD)"),
    "3a": Case("flemisch2018_case3a.toml", (Line("(0, 0.5)-(1, 0.9)", "case3a_line.csv"),), dp=3.0,
               curve="reference"),
    "3b": Case("flemisch2018_case3b.toml", (Line("(0, 0.5)-(1, 0.9)", "case3b_line.csv"),), dp=3.0,
               curve="reference"),
    "3a_blocked_crossings": Case("flemisch2018_case3a_blocked_crossings.toml",
                                 (Line("(0, 0.5)-(1, 0.9)", "case3a_line.csv"),), dp=3.0,
                                 curve="reference"),
    "3b_blocked_crossings": Case("flemisch2018_case3b_blocked_crossings.toml",
                                 (Line("(0, 0.5)-(1, 0.9)", "case3b_line.csv"),), dp=3.0,
                                 curve="reference"),
    "4": Case("flemisch2018_case4.toml",
              (Line("y = 500", "case4_y500_flux_mortar.csv"), Line("x = 625", "case4_x625_flux_mortar.csv")),
              dp=1013250.0, curve="Flux-Mortar (a participant)"),
}


@dataclass(eq=False)
class Solution:
    model: rd.Model
    ref: rd.ReferenceState
    x: np.ndarray
    fields: dict[str, np.ndarray]
    newton_iterations: int
    seconds: float


def load(case: str, overrides: dict | None = None) -> rd.Scene:
    scene = rd.load_scene(SCENES / CASES[case].scene)
    return rd.with_overrides(scene, overrides) if overrides else scene


def solve(case: str, overrides: dict | None = None) -> Solution:
    """The steady state of a benchmark scene (one Newton step of infinite length)."""
    t0 = time.perf_counter()
    model = rd.build(load(case, overrides))
    ref = model.zero_reference()
    res = model.solve_step(ref, np.inf)
    if not res.converged:
        raise RuntimeError(f"case {case}: the steady solve did not converge")
    return Solution(model, ref, res.x, model.fields(ref, res.x), res.iterations, time.perf_counter() - t0)


# ---------------------------------------------------------------------------- sampling
def reference_curve(line: Line) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(arc length s, points (n, 2), pressure) of a published curve."""
    d = np.loadtxt(REFERENCE / line.file, delimiter=",", comments="#", skiprows=0, ndmin=2)
    pts = d[:, :2]
    s = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(pts, axis=0).T))])
    return s, pts, d[:, 2]


def matrix_cells_at(g, pts: np.ndarray, k: int = 12) -> np.ndarray:
    """A matrix cell containing each point (barycentric test among the k nearest cell centres;
    on a shared edge or node any of the cells)."""
    tree = cKDTree(g.cell_centers)
    _, cand = tree.query(pts, k=min(k, g.num_cells))
    X = g.nodes[g.cell_nodes[cand]]  # (n, k, 3, 2)
    a, b, c = X[..., 0, :], X[..., 1, :], X[..., 2, :]
    p = pts[:, None, :]

    def cross(u, v):
        return u[..., 0] * v[..., 1] - u[..., 1] * v[..., 0]

    det = cross(b - a, c - a)
    l1, l2 = cross(b - p, c - p) / det, cross(c - p, a - p) / det
    inside = (l1 >= -1e-9) & (l2 >= -1e-9) & (1.0 - l1 - l2 >= -1e-9)
    first = np.argmax(inside, axis=1)
    if not inside.any(axis=1).all():
        raise RuntimeError(f"{int((~inside.any(axis=1)).sum())} sample points in no matrix cell")
    return cand[np.arange(len(pts)), first]


def fracture_cells_at(fr, pts: np.ndarray) -> np.ndarray:
    """The fracture cell nearest to each point (the line runs along a fracture)."""
    a, b = fr.nodes[fr.cell_nodes[:, 0]], fr.nodes[fr.cell_nodes[:, 1]]
    d = b - a
    t = np.clip(np.einsum("nkd,kd->nk", pts[:, None, :] - a[None], d) / np.einsum("kd,kd->k", d, d), 0.0, 1.0)
    dist = np.linalg.norm(pts[:, None, :] - (a[None] + t[..., None] * d[None]), axis=2)
    return np.argmin(dist, axis=1)


def profile(sol: Solution, line: Line) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(s, ours, published) along ``line``."""
    s, pts, p_ref = reference_curve(line)
    if line.field == "fracture_pressure":
        cells = fracture_cells_at(sol.model.mdg.fracture, pts)
    else:
        cells = matrix_cells_at(sol.model.mdg.matrix, pts)
    return s, sol.fields[line.field][cells], p_ref


def difference(s: np.ndarray, p: np.ndarray, p_ref: np.ndarray, dp: float) -> float:
    """RMS difference along the arc length (trapezoidal rule) relative to ``dp``."""
    return float(np.sqrt(np.trapezoid((p - p_ref) ** 2, s) / s[-1]) / dp)


def differences(case: str, sol: Solution) -> dict[str, float]:
    c = CASES[case]
    return {ln.label: difference(*profile(sol, ln), c.dp) for ln in c.lines}


# ---------------------------------------------------------------------------- balances
def boundary_fluxes(sol: Solution) -> dict[str, tuple[float, float]]:
    """Outflow (volumetric, without 1/mu) per side: (matrix faces, fracture Dirichlet ends)."""
    m = sol.model
    q = m.darcy_flux(sol.ref, sol.x)
    out = {s: [float(q[m.mdg.side_faces(s)].sum()), 0.0] for s in SIDE_NAMES}
    if m.has_fractures and m.operators["flow"].fracture.num_dirichlet_faces:
        f = sol.fields
        T = f["aperture_hydr"] * f["fracture_permeability"]
        geom = m.operators["flow"].fracture
        w = fracture_darcy_flux(m.operators["flow"], m.fluid, f["fracture_pressure"], T,
                                fracture_bc_values=m.fracture_bc)
        w = np.asarray(getattr(w, "val", w))[geom.num_pairs:]
        pts = m.mdg.fracture.nodes[geom.dirichlet_nodes[geom.dirichlet_index]]
        x0, y0, x1, y1 = m.mdg.box
        tol = 1e-9 * max(x1 - x0, y1 - y0)
        on = {"left": np.abs(pts[:, 0] - x0) <= tol, "right": np.abs(pts[:, 0] - x1) <= tol,
              "bottom": np.abs(pts[:, 1] - y0) <= tol, "top": np.abs(pts[:, 1] - y1) <= tol}
        done = np.zeros(len(w), dtype=bool)
        for side in SIDE_NAMES:  # a corner end counts for the first side (left, right, bottom, top)
            sel = on[side] & ~done
            out[side][1] = float(w[sel].sum())
            done |= sel
    return {s: (v[0], v[1]) for s, v in out.items()}


def wall_jumps(sol: Solution) -> np.ndarray:
    """|p(side 1) - p(side 2)| of the matrix cells on the two walls of each fracture cell."""
    itf, p = sol.model.mdg.interface, sol.fields["pressure"]
    n = sol.model.mdg.fracture.num_cells
    p1, p2 = np.zeros(n), np.zeros(n)
    side1 = itf.side < 0
    p1[itf.fracture_cell[side1]] = p[itf.matrix_cell[side1]]
    p2[itf.fracture_cell[~side1]] = p[itf.matrix_cell[~side1]]
    return np.abs(p1 - p2)


# ---------------------------------------------------------------------------- case-3 geometry
def blocked_crossings_segments(delta: float = CROSSING_HALF_LENGTH) -> tuple[np.ndarray, np.ndarray]:
    """The case-3 network with every conductive fracture cut where it meets a blocking one:
    rows 0..9 are the benchmark's segments (a cut one keeps its piece before the crossing), then
    per crossing the piece of length 2 delta around it (blocking) and the rest (conductive).
    Returns (segments (n, 4), blocking (n,) bool)."""
    path = SCENES / "flemisch2018_case3_complex.csv"
    seg = np.loadtxt(path, delimiter=",", comments="#")[1:]
    blocking = [3, 4]
    rows = [list(s) for s in seg]
    block = [i in blocking for i in range(len(seg))]
    for i in range(len(seg)):
        if i in blocking:
            continue
        a, b = seg[i, :2], seg[i, 2:]
        r = b - a
        for j in blocking:
            q, s = seg[j, :2], seg[j, 2:] - seg[j, :2]
            den = r[0] * s[1] - r[1] * s[0]
            u = ((q - a)[0] * s[1] - (q - a)[1] * s[0]) / den  # along segment i
            v = ((q - a)[0] * r[1] - (q - a)[1] * r[0]) / den  # along segment j
            if not (-1e-9 <= u <= 1 + 1e-9 and -1e-9 <= v <= 1 + 1e-9):
                continue
            du = delta / np.linalg.norm(r)
            u0, u1 = max(u - du, 0.0), min(u + du, 1.0)
            rows[i] = [*a, *(a + u0 * r)]
            rows.append([*(a + u0 * r), *(a + u1 * r)])
            block.append(True)
            if u1 < 1.0:
                rows.append([*(a + u1 * r), *b])
                block.append(False)
    return np.array(rows), np.array(block)


def write_blocked_crossings_csv(path: Path) -> None:
    segs, block = blocked_crossings_segments()
    lines = ["# Flemisch et al. 2018 benchmark case 3 (Adv. Water Resources 111), the ten fractures of",
             "# flemisch2018_case3_complex.csv with every conductive fracture cut where it meets a blocking",
             f"# one: a piece of length {2 * CROSSING_HALF_LENGTH:g} around the crossing is blocking. Rows 0-9 are the",
             "# benchmark's segments in its order (a cut one keeps its piece before the crossing); the rows",
             "# after them are the pieces. Written by benchmarks/flemisch_benchmarks.py --write-crossings.",
             "# Domain bounding box", "0,0,1,1", "x0,y0,x1,y1,permeability,normal_permeability"]
    for row, b in zip(segs, block):
        extra = "1e-4,1e-4" if b else ","
        lines.append(",".join(f"{v:.12g}" for v in row) + "," + extra)
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")


# ---------------------------------------------------------------------------- figures
def _map(ax, sol: Solution, vmin: float, vmax: float, title: str, scale: float = 1.0):
    from matplotlib.collections import LineCollection
    from matplotlib.tri import Triangulation

    g, fr = sol.model.mdg.matrix, sol.model.mdg.fracture
    tri = Triangulation(g.nodes[:, 0], g.nodes[:, 1], g.cell_nodes)
    pc = ax.tripcolor(tri, facecolors=sol.fields["pressure"] / scale, cmap="viridis", shading="flat",
                      vmin=vmin / scale, vmax=vmax / scale)
    if fr.num_cells:
        blocking = sol.fields["fracture_permeability"] < sol.model.scene.rock.permeability
        segs = fr.nodes[fr.cell_nodes]
        ax.add_collection(LineCollection(segs[~blocking], colors="w", linewidths=0.9))
        ax.add_collection(LineCollection(segs[blocking], colors="r", linewidths=1.8))
    x0, y0, x1, y1 = sol.model.mdg.box
    ax.set_aspect("equal")
    ax.set_xlim(x0, x1)
    ax.set_ylim(y0, y1)
    ax.set_title(title, fontsize=9)
    return pc


def _profile_axes(ax, case: str, line: Line, sols: dict[str, Solution], scale: float = 1.0):
    s, _, p_ref = reference_curve(line)
    ax.plot(s, p_ref / scale, "k-", lw=1.6, label=CASES[case].curve)
    for label, sol in sols.items():
        s_, p, _ = profile(sol, line)
        d = difference(s_, p, p_ref, CASES[case].dp)
        ax.plot(s_, p / scale, lw=1.0, label=f"{label}: {100 * d:.2f} %")
    ax.set_xlabel("arc length")
    ax.grid(True, lw=0.3)
    ax.legend(fontsize=7)


def figures(sols: dict[str, Solution]) -> list[Path]:
    from matplotlib.figure import Figure

    FIGURES.mkdir(parents=True, exist_ok=True)
    written = []
    # case 2
    fig = Figure(figsize=(12.5, 7.5), layout="constrained")
    ax = fig.subplots(2, 3)
    c, b = sols["2_conductive"], sols["2_blocking"]
    pc = _map(ax[0, 0], c, 1.0, 1.6, f"case 2 conductive (k_f = 1e4): {c.model.mdg.matrix.num_cells} cells")
    fig.colorbar(pc, ax=ax[0, 0], shrink=0.8)
    pc = _map(ax[1, 0], b, 1.0, 3.6, f"case 2 blocking (k_f = 1e-4, red): {b.model.mdg.matrix.num_cells} cells")
    fig.colorbar(pc, ax=ax[1, 0], shrink=0.8)
    for axis, line in zip((ax[0, 1], ax[0, 2]), CASES["2_conductive"].lines):
        _profile_axes(axis, "2_conductive", line, {"ours": c})
        axis.set_title(f"conductive, pressure along {line.label}", fontsize=9)
    _profile_axes(ax[1, 1], "2_blocking", CASES["2_blocking"].lines[0], {"ours": b})
    ax[1, 1].set_title(f"blocking, pressure along {CASES['2_blocking'].lines[0].label}", fontsize=9)
    ax[1, 2].axis("off")
    ax[1, 2].text(0.0, 0.5, "Flemisch et al. 2018, case 2 (regular network)\n"
                  "inflow u.n = -1 on the left, p = 1 on the right\n"
                  "K = 1, a = 1e-4; legend: RMS difference\n"
                  "relative to the pressure range", fontsize=9)
    written.append(FIGURES / "flemisch_case2.png")
    fig.savefig(written[-1], dpi=100, bbox_inches="tight")
    # case 3
    fig = Figure(figsize=(12.5, 8.0), layout="constrained")
    ax = fig.subplots(2, 2)
    for j, case in enumerate(("3a", "3b")):
        sol = sols[f"{case}_blocked_crossings"]
        pc = _map(ax[0, j], sol, 1.0, 4.0, f"case {case} (blocked crossings): blocking fractures red")
        fig.colorbar(pc, ax=ax[0, j], shrink=0.8)
        ax[0, j].plot([0, 1], [0.5, 0.9], "m--", lw=0.8)
        _profile_axes(ax[1, j], case, CASES[case].lines[0],
                      {"crossings conduct (scene 3" + case[1] + ")": sols[case],
                       "crossings blocked": sol})
        ax[1, j].set_title(f"case {case}: pressure along (0, 0.5)-(1, 0.9)", fontsize=9)
    written.append(FIGURES / "flemisch_case3.png")
    fig.savefig(written[-1], dpi=100, bbox_inches="tight")
    # case 4
    fig = Figure(figsize=(13.0, 4.2), layout="constrained")
    ax = fig.subplots(1, 3)
    s4 = sols["4"]
    pc = _map(ax[0], s4, 0.0, 1013250.0, f"case 4: {s4.model.mdg.matrix.num_cells} cells, MPa", scale=1e6)
    ax[0].axhline(500.0, color="m", ls="--", lw=0.8)
    ax[0].axvline(625.0, color="m", ls="--", lw=0.8)
    fig.colorbar(pc, ax=ax[0], shrink=0.8)
    for axis, line in zip(ax[1:], CASES["4"].lines):
        _profile_axes(axis, "4", line, {"ours": s4}, scale=1e6)
        axis.set_title(f"pressure (MPa) along {line.label}", fontsize=9)
    written.append(FIGURES / "flemisch_case4.png")
    fig.savefig(written[-1], dpi=100, bbox_inches="tight")
    return written


# ---------------------------------------------------------------------------- main
def refined(case: str, level: int) -> dict:
    """Mesh overrides halving the scene's cell sizes ``level`` times."""
    mesh = load(case).mesh
    f = 0.5 ** level
    return {"mesh.h_fracture": mesh.h_fracture * f, "mesh.h_far": mesh.h_far * f}


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--refine", action="store_true", help="also solve at h/2 and h/4")
    ap.add_argument("--no-figures", action="store_true")
    ap.add_argument("--write-crossings", action="store_true",
                    help="(re)write examples/scenes/benchmarks/flemisch2018_case3_complex_blocked_crossings.csv")
    args = ap.parse_args(argv)
    if args.write_crossings:
        path = SCENES / "flemisch2018_case3_complex_blocked_crossings.csv"
        write_blocked_crossings_csv(path)
        print(f"wrote {path}")
    sols: dict[str, Solution] = {}
    print(f"{'case':24s} {'cells':>7s} {'frac':>5s} {'time':>6s}  differences (RMS / pressure range)")
    for case in CASES:
        for level in (0, 1, 2) if args.refine else (0,):
            sol = solve(case, refined(case, level) if level else None)
            if level == 0:
                sols[case] = sol
            d = differences(case, sol)
            m = sol.model.mdg
            print(f"{case + ('' if not level else f' h/{2 ** level}'):24s} {m.matrix.num_cells:7d} "
                  f"{m.fracture.num_cells:5d} {sol.seconds:5.1f}s  "
                  + ", ".join(f"{k}: {100 * v:.3f} %" for k, v in d.items()))
        fl = boundary_fluxes(sols[case])
        print(f"{'':24s} outflow per side (matrix + fracture ends): "
              + ", ".join(f"{s} {a + b:.6g}" for s, (a, b) in fl.items() if a or b))
    if not args.no_figures:
        for path in figures(sols):
            print(f"wrote {path}")


if __name__ == "__main__":
    main()
