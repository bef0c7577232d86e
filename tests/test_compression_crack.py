"""The inclined crack under compression (friction tan 30 deg, 20 deg to the compression axis):
closed form, slip error of the discrete solve, and the mesher's tip grading (the library default
``[mesh] tip_refinement`` = 0.5 and others)."""
from __future__ import annotations

import numpy as np
import pytest

from refstate_dfm.discretization.mpsa import TIP_WIDTH
from refstate_dfm.scene import Mesh
from refstate_dfm.verification.analytic import (
    COMPRESSION,
    LAM,
    MU,
    NU,
    A,
    E,
    compression_displacement,
    compression_drop,
    compression_frame,
    compression_slip,
    compression_traction,
)
from refstate_dfm.verification.problems import compression_refinement, crack_setup, solve_compression_crack


def _stress(x: float, y: float, h: float = 1e-7) -> np.ndarray:
    """Plane-strain stress of the exact displacement by central differences."""
    def u(px, py):
        return compression_displacement(np.array([px]), np.array([py]))[0]

    dx = (u(x + h, y) - u(x - h, y)) / (2 * h)
    dy = (u(x, y + h) - u(x, y - h)) / (2 * h)
    exx, eyy, exy = dx[0], dy[1], 0.5 * (dy[0] + dx[1])
    tr = exx + eyy
    return np.array([[LAM * tr + 2 * MU * exx, 2 * MU * exy], [2 * MU * exy, LAM * tr + 2 * MU * eyy]])


def test_closed_form_resolved_stresses_and_slip_formula():
    t, n, sn, tau = compression_frame()
    th, S, mu = np.deg2rad(COMPRESSION["angle_deg"]), COMPRESSION["sigma"], COMPRESSION["friction"]
    # uniaxial compression S along y, crack at th to it: sigma_n = -S sin^2, |tau| = S sin cos
    assert sn == pytest.approx(-S * np.sin(th) ** 2, rel=1e-12)
    assert abs(tau) == pytest.approx(S * np.sin(th) * np.cos(th), rel=1e-12)
    assert compression_drop() == pytest.approx(S * np.sin(th) * (np.cos(th) - mu * np.sin(th)), rel=1e-12)
    s = np.linspace(-1.2, 1.2, 25)
    expect = 4 * (1 - NU**2) / E * compression_drop() * np.sqrt(np.clip(A**2 - s**2, 0, None))
    np.testing.assert_allclose(compression_slip(s), expect, rtol=1e-14, atol=0)


def test_closed_form_displacement_is_the_slipping_crack():
    t, n, sn, tau = compression_frame()
    # far field: the applied uniaxial compression (the perturbation decays like 1/r: 1e-6 at r ~ 400a)
    np.testing.assert_allclose(_stress(300.0, 200.0) / COMPRESSION["sigma"], [[0, 0], [0, -1]], atol=1e-5)
    for s0 in (0.3, -0.6, 0.8):
        # on the crack face: normal stress unchanged, shear at the friction limit (sliding)
        sig = _stress(*(s0 * t + 1e-5 * n), h=1e-8)
        assert n @ sig @ n == pytest.approx(compression_traction()[1], rel=2e-3)
        assert abs(t @ sig @ n) == pytest.approx(compression_traction()[0], rel=5e-3)
        assert np.sign(t @ sig @ n) == np.sign(tau)
        up = compression_displacement(*(s0 * t + 1e-10 * n)[:, None])[0]
        um = compression_displacement(*(s0 * t - 1e-10 * n)[:, None])[0]
        assert (up - um) @ t == pytest.approx(np.sign(tau) * compression_slip(np.array([s0]))[0], rel=1e-6)
        assert abs((up - um) @ n) < 1e-9 * abs((up - um) @ t)
    # equilibrium away from the crack
    h = 1e-4
    p = np.array([0.7, 0.9])
    div = ((_stress(p[0] + h, p[1])[:, 0] - _stress(p[0] - h, p[1])[:, 0])
           + (_stress(p[0], p[1] + h)[:, 1] - _stress(p[0], p[1] - h)[:, 1])) / (2 * h)
    assert np.abs(div).max() < 1e-4 * COMPRESSION["sigma"]


def test_slip_error_at_a_coarse_level_and_the_tip_grading():
    """Measured (docs/verification.md, centred crack, a/h = 10, where the size gradient 2.5 h/a is
    the library's 0.25): 6.52 % (tips excluded) without grading, 2.05 % with tip_refinement =
    0.05; the error falls with h at order 1.1-1.8, so a ~25 % margin on one level separates a
    regression from mesh scatter. The tips' compliance error is a longer effective crack:
    (a_eff - a)/h = 0.43 without grading, 0.07 with it."""
    plain = solve_compression_crack(10, tip_refinement=1.0)
    graded = solve_compression_crack(10, tip_refinement=0.05)
    for r in (plain, graded):
        assert r["converged"] and np.all(r["states"][np.abs(r["s"]) < 0.9] == 2)  # slipping
        # closed: at most the tip cells open a little (measured <= 2.5e-3 of the peak slip)
        assert r["opening_max"] < 1e-2 * r["exact"].max()
    assert plain["error"] < 0.08 and graded["error"] < 0.026
    assert graded["error"] < 0.5 * plain["error"] and graded["error_tips"] < 0.5 * plain["error_tips"]
    assert graded["fracture_cells"] > plain["fracture_cells"]  # the tips really were refined
    # the graded tip cells: the first cell is ~ h^2 / R = 0.1^2 / 0.5 = 0.02a, not h = 0.1a
    tip = np.abs(graded["s"]) > 1.0 - 0.05
    assert graded["lengths"][tip].min() < 0.04 and plain["lengths"].min() > 0.06
    assert 0.3 < (plain["a_eff"] - A) / 0.1 < 0.55 and 0 < (graded["a_eff"] - A) / 0.1 < 0.15


def test_effective_length_offset_scales_with_h():
    """The slip is over-predicted because the discrete crack is longer: a_eff - a = c h with
    c = 0.43 / 0.34 / 0.33 / 0.30 at a/h = 10 / 20 / 40 / 80 (the MPSA regions of the tip
    nodes; docs/verification.md), so the slip error is first order. Measured at a/h = 20:
    2.59 % (tips excluded), c = 0.340, order 1.33 from a/h = 10 (6.52 %)."""
    r = solve_compression_crack(20, tip_refinement=1.0)
    assert r["converged"] and r["fracture_cells"] == 40
    assert r["error"] < 0.03 and r["error_tips"] < 0.04
    assert np.log(0.0652 / r["error"]) / np.log(2) > 1.15
    assert 0.25 < (r["a_eff"] - A) * 20 < 0.42
    # the profile is the exact shape stretched to a_eff: uniform amplitude, no local tip error
    mid = np.abs(r["s"]) < 0.3
    ratio = r["slip"][mid] / r["exact"][mid]
    assert ratio.mean() == pytest.approx(r["a_eff"] / A, rel=3e-3)


def test_fracture_cell_count_of_the_graded_mesh():
    """compression_refinement(N, r) is the a/h at which the graded crack has N fracture cells
    ((3 - r) a/h: the integral of 1 / size over the grading radius 0.5a at both tips)."""
    for r in (1.0, 0.5, 0.2):
        st = crack_setup("compression", compression_refinement(40, r), tip_refinement=r)
        assert abs(st.mdg.fracture.num_cells - 40) <= 1, r


@pytest.fixture(scope="module")
def default_40_80():
    """The centred crack at 40 and 80 fracture cells with the library's default tip grading."""
    return tuple(solve_compression_crack(compression_refinement(n)) for n in (40, 80))


def test_normal_traction_against_the_closed_form(default_40_80):
    """The contact traction is uniform in the closed form (t_n = sigma_n, |t_t| = mu |sigma_n|).
    Measured at 40 / 80 fracture cells (benchmarks/compression_crack.py, record
    docs/data/verification/tip_traction_0.5.json): t_n error 0.709 / 0.567 % with the tips' outer
    10 % excluded (order 0.98 from 80 to 320 cells, slow test below), the normal force on the
    crack -0.77 / -0.81 % (first order: -0.19 % at 320), the median t_n within 0.07 % of
    sigma_n. The bounds hold for every one of the five crack positions (OFFSETS), which scatter
    the traction error more than the slip error: 0.71-1.82 % at 40 cells, 0.39-0.73 % at 80, the
    force -0.66 to -1.02 % and -0.39 to -0.81 %. With the tips included the error is ~10 %
    on every level and grading (docs/accuracy_cost.md, "The tip cell's traction"): the tip cell
    carries too little normal traction and its neighbour too much, so the force is right and the
    pointwise traction there is not; MPSA's optional crack-tip average lowers it 3-4x
    (test_crack_tip_average_lowers_the_tips_traction_error)."""
    _, sn = compression_traction()
    mu = COMPRESSION["friction"]
    for r in default_40_80:
        t = r["traction"]
        inner = np.abs(r["s"]) < 0.9
        assert np.median(t[:, 1]) == pytest.approx(sn, rel=2e-3)
        # sliding wherever it is closed: |t_t| = mu |t_n| to the solver's tolerance
        np.testing.assert_allclose(np.abs(t[inner, 0]), mu * np.abs(t[inner, 1]), rtol=1e-6)
        assert abs(r["force_error"]) < 0.012
    assert default_40_80[0]["traction_error"] < 0.02 and default_40_80[1]["traction_error"] < 0.01


@pytest.fixture(scope="module")
def tip_width_40_80():
    """The same meshes with MPSA's crack-tip average (tip_width = TIP_WIDTH = 2 rad)."""
    return tuple(solve_compression_crack(compression_refinement(n), tip_width=TIP_WIDTH) for n in (40, 80))


def test_crack_tip_average_lowers_the_tips_traction_error(default_40_80, tip_width_40_80):
    """MPSA's crack-tip average (``tip_width``, docs/mechanics_discretization.md §3) on the same
    meshes as the plain average. Measured at 40 / 80 fracture cells, centred crack (over the five
    positions OFFSETS in brackets): the t_n error with the tips included 11.6 / 10.9 % -> 2.55 /
    3.75 % (2.50-3.63 / 2.06-4.29 %); every cell's t_n within 0.94-1.14 / 0.61-1.09 sigma_n
    (0.61-1.30; the plain average opens the tip cell at 80 cells, t_n = 0); slip error 1.758 /
    0.793 % -> 1.698 / 0.767 % (<= 0.823 % at 80); normal force +0.08 / -0.03 % (-0.03 to
    +0.74 %); t_n with the tips excluded 0.825 / 0.567 % (0.83-1.90 / 0.39-0.73 %). Bounds: tips
    included < 6 % (the plain average, >= 9.8 % on every level, fails it: asserted), t_n within
    (0.4, 1.6) sigma_n in every cell, the slip error at most the plain average's and <= 1 % at 80,
    the force and the tips-excluded error as for the plain average."""
    _, sn = compression_traction()
    for plain, tip in zip(default_40_80, tip_width_40_80):
        assert tip["converged"] and tip["fracture_cells"] == plain["fracture_cells"]
        assert plain["traction_error_tips"] > 0.09 and tip["traction_error_tips"] < 0.06
        ratio = tip["traction"][:, 1] / sn
        assert ratio.min() > 0.4 and ratio.max() < 1.6
        assert tip["error"] <= plain["error"] and abs(tip["force_error"]) < 0.012
    assert tip_width_40_80[1]["error"] <= 0.01
    assert tip_width_40_80[0]["traction_error"] < 0.02 and tip_width_40_80[1]["traction_error"] < 0.01
    assert default_40_80[1]["traction"][:, 1].max() >= 0.0  # the plain average's open tip cell


def test_default_tip_refinement_meets_one_percent_at_80_fracture_cells(default_40_80):
    """Issue 18's target with the library's default refinement ([mesh] tip_refinement = 0.5), at
    equal fracture-cell count (the graded mesh's own 80 cells, a/h = 32): measured 0.793 % (tips
    excluded; 1.126 % included), 0.864 % at most over the 5 crack positions (OFFSETS), order 1.15
    from 40 cells (1.758 %; docs/verification.md). The 1 % bound is the target itself, 21 % above
    the measurement (the positions scatter by 9 %); a regression of the grading (off: 1.236 %)
    fails it, as does an order below 1 from 40 cells (which the first-order tip error gives)."""
    assert Mesh().tip_refinement == 0.5
    r40, r80 = default_40_80
    assert (r40["fracture_cells"], r80["fracture_cells"]) == (40, 80)
    for r in (r40, r80):
        assert r["converged"] and np.all(r["states"][np.abs(r["s"]) < 0.9] == 2)  # slipping
    assert r80["error"] <= 0.01 and r80["error_tips"] < 0.013
    assert np.log(r40["error"] / r80["error"]) / np.log(2) > 1.0
    h = 1.0 / compression_refinement(80)
    tip = np.abs(r80["s"]) > 0.95
    assert r80["lengths"][tip].max() < 0.65 * h  # the tip cells are graded to 0.5 h
    assert np.abs((r80["a_eff"] - 1.0) / h - 0.150) < 0.03  # measured (a_eff - a)/h = +0.150 (0.33 ungraded)


@pytest.mark.slow
def test_slip_convergence_default_refinement_to_320_cells():
    """The default ladder at 80 / 160 / 320 fracture cells (a/h = 32, 64, 128): measured 0.793 /
    0.375 / 0.180 % (tips excluded; 1.126 / 0.585 / 0.298 % included), order 1.07 from 80 to 320
    (pairs 1.08, 1.06; tips included 0.96); ~3 min, 4.8 GB peak resident at 320 cells."""
    errs = [solve_compression_crack(compression_refinement(n)) for n in (80, 160, 320)]
    assert [r["fracture_cells"] for r in errs] == [80, 160, 320]
    e = [r["error"] for r in errs]
    assert e[0] <= 0.01 and e[1] < 0.0045 and e[2] < 0.0022
    assert np.log(e[0] / e[2]) / np.log(4) >= 1.0
    # the normal traction (closed form: sigma_n; measured 0.567 / 0.269 / 0.145 %, order 0.98,
    # tips excluded) and the normal force (-0.81 / -0.40 / -0.19 %, order 1.05)
    t = [r["traction_error"] for r in errs]
    f = [abs(r["force_error"]) for r in errs]
    assert np.log(t[0] / t[2]) / np.log(4) >= 0.8 and t[2] < 0.002
    assert np.log(f[0] / f[2]) / np.log(4) >= 0.9


@pytest.mark.slow
def test_slip_convergence_without_grading():
    """No tip grading (tip_refinement = 1, the default before issue 18), a/h = 40, 80 (80 / 160
    fracture cells): measured 1.236 % / 0.554 %, order 1.16 (1.07 from a/h = 20); a/h = 160 is in
    docs/verification.md."""
    errs = [solve_compression_crack(k, tip_refinement=1.0)["error"] for k in (40, 80)]
    assert errs[0] < 0.014 and errs[1] < 0.0065
    assert np.log(errs[0] / errs[1]) / np.log(2) > 1.0


@pytest.mark.slow
def test_slip_convergence_with_tip_grading():
    """a/h = 20, 40 with tip_refinement = 0.05: the graded error is 0.170 % at the 80-cell
    level a/h = 40 (119 cells after grading), order 1.76 from 20 (0.575 %)."""
    errs = [solve_compression_crack(k, tip_refinement=0.05)["error"] for k in (20, 40)]
    assert errs[0] < 0.007 and errs[1] < 0.0022
    assert np.log(errs[0] / errs[1]) / np.log(2) > 1.5
