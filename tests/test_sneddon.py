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

from refstate_dfm.verification.analytic import A
from refstate_dfm.verification.problems import HALF_WIDTH, OFFSETS, crack_level, solve_crack

LEVELS = (5, 10, 20, 40)  # a / h_fracture
SLOW_LEVEL = 80
MIN_RATE = 1.5


def convergence(levels, angle_deg: float) -> list[dict]:
    rows = []
    for n in levels:
        rows.append(crack_level(n, angle_deg))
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
