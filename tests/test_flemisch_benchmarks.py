"""Flemisch et al. 2018 flow benchmarks (examples/scenes/benchmarks; issue 14, item 6): cases 2
(regular network, conductive and blocking), 3a/3b (ten fractures, two blocking) and 4 (the
realistic network). Every scene conserves mass, satisfies the maximum principle and, where it
has blocking fractures, they block; the pressure along the benchmark's lines is compared with
the published curves (tests/data/flemisch2018, with attribution).

Difference measure (``benchmarks/flemisch_benchmarks.py``): our cell values at the published
curve's points, RMS over the arc length, relative to the case's pressure range (as the paper
normalizes its matrix errors). The tolerances were chosen after first measurements, from the
scales below (not from the measured values), and are not loosened to pass:

* against the benchmark's reference solutions (cases 2 and 3, fine-grid equi-dimensional):
  **1 % of the pressure range**. Our cells are 0.01-0.04 wide and the values cell-wise constant:
  their RMS deviation from the point values along a line is |grad p| h / sqrt(12), 0.6 % (case 2,
  h_far = 0.02, |grad p| ~ dp) to 1.2 % (case 3, h_far = 0.04) of the range; the measured
  differences are 0.07-0.54 % and fall with h (first order for case 2) (``-m slow``), so they are
  discretization error. Measured at the scenes' meshes: case 2 conductive 0.45 % (y = 0.7) and
  0.07 % (fracture, x = 0.5), blocking 0.20 %; case 3a / 3b with blocked crossings 0.54 % / 0.42 %.
* case 3 as the plain scenes model it (conductive fractures conduct through the blocking ones at
  their four crossings, the library's star-delta intersections): 2.0 % (3a) and 6.4 % (3b), the
  same at h/2 and h/4, a model difference, not a discretization error: ``xfail(strict)`` at the
  1 % tolerance until the library has a blocking intersection (then the xfail turns into a
  failure that asks to update this test).
* case 4 against the Flux-Mortar participant (the data has no reference): **3 % of the pressure
  range**. That curve is itself cell-wise constant on ~5 m pieces; its RMS deviation from its
  own piecewise-linear interpolant is 0.73 % (y = 500) and 1.31 % (x = 625), and our 20 m cells
  add |grad p| h / sqrt(12) ~ 0.8 %: twice the root sum square of the two (<= 1.5 %) is 3 %.
  Measured 1.40 % / 2.52 %; 1.51 % / 2.02 % at h/4 (it does not vanish: the curve is not a
  reference).

Time of the default tests: about 6 s (seven steady solves of 7.7k-8.8k matrix cells, one Newton
step each); the slow ones (h/2, h/4): 35-50 s.
"""
from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
REFERENCE_TOL = 0.01  # cases 2 and 3 against the benchmark's reference (module docstring)
PARTICIPANT_TOL = 0.03  # case 4 against the Flux-Mortar participant (module docstring)


@pytest.fixture(scope="module")
def fb():
    """benchmarks/flemisch_benchmarks.py (loaded as a module)."""
    spec = importlib.util.spec_from_file_location("flemisch_benchmarks", ROOT / "benchmarks" / "flemisch_benchmarks.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # dataclasses look their module up
    spec.loader.exec_module(module)
    yield module
    del sys.modules[spec.name]


@pytest.fixture(scope="module")
def solved(fb):
    """Steady solutions by case name, solved once per module."""
    cache: dict = {}

    def get(case: str):
        if case not in cache:
            cache[case] = fb.solve(case)
        return cache[case]

    return get


def outflow(fb, sol) -> dict[str, float]:
    return {s: a + b for s, (a, b) in fb.boundary_fluxes(sol).items()}


def assert_conserves_mass(fb, sol) -> None:
    """The scheme is conservative: summed over all matrix and fracture cells, the interior and
    interface fluxes cancel, so the net outflow equals the signed sum of the mass residuals that
    Newton leaves (in the outflow's units: divided by the mobility rho/mu, constant as the fluid is
    incompressible), to the round-off of summing n cell residuals of fluxes at most the outflow
    (n eps max outflow; measured 1e-16 and 4e-24 in case 4), and is bounded by their moduli's sum."""
    fluid = sol.model.fluid
    assert fluid.compressibility == 0.0
    flux = outflow(fb, sol)
    net, scale = sum(flux.values()), max(abs(v) for v in flux.values())
    eqs = sol.model.residual(sol.x, sol.x, sol.ref, np.inf, jacobian=False)
    r = np.concatenate([eqs[k].val for k in ("matrix_mass", "fracture_mass")]) * fluid.viscosity / fluid.density_ref
    assert abs(net - r.sum()) <= r.size * np.finfo(float).eps * scale
    assert abs(net) <= np.abs(r).sum()


# ---------------------------------------------------------------------------- case 2
@pytest.mark.parametrize("variant", ["conductive", "blocking"])
def test_case2_conserves_mass_and_satisfies_the_maximum_principle(fb, solved, variant) -> None:
    sol = solved(f"2_{variant}")
    k = 1e4 if variant == "conductive" else 1e-4
    np.testing.assert_array_equal(sol.fields["fracture_permeability"], k)
    fl = fb.boundary_fluxes(sol)
    left, right = fl["left"], fl["right"]
    # the inflow is the Neumann data: u.n = -1 on the unit-length left side
    assert left[0] == pytest.approx(-1.0, rel=1e-12) and left[1] == 0.0
    assert fl["top"] == (0.0, 0.0) and fl["bottom"] == (0.0, 0.0)
    # out on the right, through the matrix faces and the two fracture ends there, all of it
    assert_conserves_mass(fb, sol)
    p, pf = sol.fields["pressure"], sol.fields["fracture_pressure"]
    # maximum principle: minimum on the Dirichlet side (p = 1), maximum next to the inflow side
    g = sol.model.mdg.matrix
    at_left = g.face_cells[sol.model.mdg.side_faces("left"), 0]
    assert p.min() >= 1.0 - 1e-12 and pf.min() >= 1.0 - 1e-12
    assert p[at_left].max() == p.max() and pf.max() <= p.max()
    jump = fb.wall_jumps(sol)
    print(f"\ncase 2 {variant}: {g.num_cells} cells, out right: matrix {right[0]:.6f} + fracture ends "
          f"{right[1]:.3g}; p in [{p.min():.4f}, {p.max():.4f}]; mean wall jump {jump.mean():.3g}")
    if variant == "conductive":  # most of the flow leaves through the two fracture ends
        assert right[1] > 0.5
    else:  # blocking: the fractures carry next to nothing (a k_f = 1e-8 against K = 1)
        assert right[1] < 1e-6


def test_case2_blocking_fractures_block(solved, fb) -> None:
    """Across the same fractures the blocking variant's pressure jumps are far larger."""
    jc, jb = fb.wall_jumps(solved("2_conductive")), fb.wall_jumps(solved("2_blocking"))
    print(f"\ncase 2: mean pressure jump across the fractures {jb.mean():.3f} (blocking) vs "
          f"{jc.mean():.2e} (conductive)")
    assert jb.mean() > 100 * jc.mean()


@pytest.mark.parametrize("case, line", [("2_conductive", 0), ("2_conductive", 1), ("2_blocking", 0)])
def test_case2_pressure_along_the_benchmark_lines(fb, solved, case, line) -> None:
    sol, ln = solved(case), fb.CASES[case].lines[line]
    d = fb.difference(*fb.profile(sol, ln), fb.CASES[case].dp)
    print(f"\ncase {case}, {ln.label}: RMS difference to the reference {100 * d:.3f} % of the range")
    assert d <= REFERENCE_TOL


# ---------------------------------------------------------------------------- case 3
CASE3 = [("3a", "top", "bottom"), ("3b", "left", "right"),
         ("3a_blocked_crossings", "top", "bottom"), ("3b_blocked_crossings", "left", "right")]


def case3_blocking(fb, case: str, sol) -> np.ndarray:
    seg = sol.model.mdg.fracture.segment
    if "blocked" in case:
        return fb.blocked_crossings_segments()[1][seg]
    return np.isin(seg, [3, 4])


@pytest.mark.parametrize("case, inlet, outlet", CASE3)
def test_case3_conserves_mass_and_the_blocking_fractures_block(fb, solved, case, inlet, outlet) -> None:
    sol = solved(case)
    f = sol.fields
    blocking = case3_blocking(fb, case, sol)
    np.testing.assert_array_equal(f["fracture_permeability"], np.where(blocking, 1e-4, 1e4))
    flux = outflow(fb, sol)
    assert flux[inlet] < 0 < flux[outlet]
    # inflow = outflow but for the mass residuals Newton leaves (the no-flow sides carry nothing)
    assert_conserves_mass(fb, sol)
    # the pressure jump across a fracture: large across the blocking ones, small across the others
    jump = fb.wall_jumps(sol)
    main = np.isin(sol.model.mdg.fracture.segment, [3, 4])  # the benchmark's two blocking fractures
    print(f"\ncase {case}: through-flow {flux[outlet]:.4f}, mean pressure jump across blocking fractures "
          f"{jump[main].mean():.3f}, across conductive ones {jump[~blocking].mean():.4f}")
    assert jump[main].mean() > 20 * jump[~blocking].mean()
    p, pf = f["pressure"], f["fracture_pressure"]
    assert 1.0 <= p.min() and p.max() <= 4.0  # the maximum principle
    assert 1.0 <= pf.min() and pf.max() <= 4.0


@pytest.mark.parametrize("case", ["3a_blocked_crossings", "3b_blocked_crossings"])
def test_case3_blocked_crossings_pressure_along_the_benchmark_line(fb, solved, case) -> None:
    sol, ln = solved(case), fb.CASES[case].lines[0]
    d = fb.difference(*fb.profile(sol, ln), fb.CASES[case].dp)
    print(f"\ncase {case}: RMS difference to the reference {100 * d:.3f} % of the range")
    assert d <= REFERENCE_TOL


@pytest.mark.xfail(strict=True, reason="model difference: the library's star-delta intersections let the "
                   "conductive fractures conduct through the blocking ones where they cross; the benchmark's "
                   "reference blocks there (see the *_blocked_crossings scenes)")
@pytest.mark.parametrize("case", ["3a", "3b"])
def test_case3_pressure_along_the_benchmark_line(fb, solved, case) -> None:
    sol, ln = solved(case), fb.CASES[case].lines[0]
    d = fb.difference(*fb.profile(sol, ln), fb.CASES[case].dp)
    print(f"\ncase {case}: RMS difference to the reference {100 * d:.3f} % of the range")
    assert d <= REFERENCE_TOL


def test_case3_blocked_crossings_network_is_the_benchmark_cut_at_the_crossings(fb) -> None:
    """The scene's file is what ``blocked_crossings_segments`` gives, and its pieces tile the
    benchmark's ten segments (same lines, same total length, blocking pieces 2 delta long)."""
    from refstate_dfm.geometry.network import read_network_table

    _, segs, cols = read_network_table(fb.SCENES / "flemisch2018_case3_complex_blocked_crossings.csv")
    rows, block = fb.blocked_crossings_segments()
    np.testing.assert_allclose(segs, rows, rtol=0, atol=1e-11)
    np.testing.assert_array_equal(cols["permeability"] == 1e-4, block)
    orig = np.loadtxt(fb.SCENES / "flemisch2018_case3_complex.csv", delimiter=",", comments="#")[1:]

    def length(s):
        return np.hypot(s[..., 2] - s[..., 0], s[..., 3] - s[..., 1])

    def on(o, q) -> bool:  # q on the segment o
        d, r = o[2:] - o[:2], q - o[:2]
        return abs(d[0] * r[1] - d[1] * r[0]) <= 1e-12 * length(o) and -1e-12 <= d @ r <= d @ d + 1e-12

    total = np.zeros(len(orig))
    for s in segs:
        hits = [i for i, o in enumerate(orig) if on(o, s[:2]) and on(o, s[2:])]
        assert len(hits) == 1, f"piece {s} lies on segments {hits}"
        total[hits[0]] += length(s)
    np.testing.assert_allclose(total, length(orig), rtol=1e-12)
    pieces = length(segs[block][2:])  # after the two blocking fractures: the crossing pieces
    delta = fb.CROSSING_HALF_LENGTH
    assert pieces.size == 4 and np.all((pieces >= delta - 1e-12) & (pieces <= 2 * delta + 1e-12))


# ---------------------------------------------------------------------------- case 4
def test_case4_conserves_mass_and_satisfies_the_maximum_principle(fb, solved) -> None:
    sol = solved("4")
    flux = outflow(fb, sol)
    assert flux["top"] == 0.0 and flux["bottom"] == 0.0
    assert flux["left"] < 0 < flux["right"]
    # conservative (with K = 1e-14 m^2 the through-flow is only 6e-8, in + out 1.7e-20)
    assert_conserves_mass(fb, sol)
    p, pf = sol.fields["pressure"], sol.fields["fracture_pressure"]
    assert 0.0 <= min(p.min(), pf.min()) and max(p.max(), pf.max()) <= 1013250.0
    np.testing.assert_array_equal(sol.fields["fracture_permeability"], 1e-8)
    m = sol.model.mdg
    ends = fb.boundary_fluxes(sol)
    print(f"\ncase 4: {m.matrix.num_cells} cells, {m.fracture.num_cells} fracture cells, "
          f"through-flow mu Q = {flux['right']:.4g} Pa m^2 (through fracture ends {ends['right'][1]:.3g}), "
          f"{sol.seconds:.1f} s")


@pytest.mark.parametrize("line", [0, 1])
def test_case4_pressure_along_the_benchmark_lines(fb, solved, line) -> None:
    sol, ln = solved("4"), fb.CASES["4"].lines[line]
    d = fb.difference(*fb.profile(sol, ln), fb.CASES["4"].dp)
    print(f"\ncase 4, {ln.label}: RMS difference to Flux-Mortar {100 * d:.3f} % of the range")
    assert d <= PARTICIPANT_TOL


# ---------------------------------------------------------------------------- convergence (slow)
@pytest.mark.slow
@pytest.mark.parametrize("case", ["2_conductive", "2_blocking", "3a_blocked_crossings", "3b_blocked_crossings"])
def test_differences_to_the_references_fall_with_the_mesh_size(fb, case) -> None:
    """At h, h/2, h/4 the difference to the reference falls on every line (discretization error)."""
    levels = [fb.differences(case, fb.solve(case, fb.refined(case, k) if k else None)) for k in (0, 1, 2)]
    for label in levels[0]:
        d = [lv[label] for lv in levels]
        print(f"\ncase {case}, {label}: " + ", ".join(f"{100 * v:.3f} %" for v in d))
        assert d[2] < d[1] < d[0]


@pytest.mark.slow
def test_case4_on_finer_meshes_stays_within_the_participant_spread(fb) -> None:
    for k in (1, 2):
        d = fb.differences("4", fb.solve("4", fb.refined("4", k)))
        print(f"\ncase 4 at h/{2 ** k}: " + ", ".join(f"{lb}: {100 * v:.3f} %" for lb, v in d.items()))
        assert max(d.values()) <= PARTICIPANT_TOL
