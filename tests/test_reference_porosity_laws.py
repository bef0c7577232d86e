"""The reference-porosity laws ``rock.reference_porosity``: the paper's (3d) ("stress") and the
integrated form of (3c) with (3a) ("stress_consistent", issue 14).

In plane strain (3a) from the stress-free state gives tr sigma = 2 K_dr eps_v - 2 alpha p
(K_dr = lambda + mu, trace xx + yy), so (3c) from that state is
phi = phi_ref + alpha/(2 K_dr) tr sigma + (alpha^2/K_dr + 1/M) p.
"""
from __future__ import annotations

import numpy as np
import pytest

import refstate_dfm as rd
from refstate_dfm.constitutive.laws import get_law
from refstate_dfm.constitutive.matrix import (
    biot_modulus_inverse,
    drained_bulk_modulus,
    porosity,
    reference_porosity,
    reference_porosity_consistent,
    total_stress,
)
from refstate_dfm.model import build
from refstate_dfm.scene import load_scene_text
from scenes import basin

MU, LAM = 16.8e9, 19.73e9  # Salt Cove rock
K = drained_bulk_modulus(MU, LAM)
PHI_REF = 0.0136


def test_formula_on_numbers() -> None:
    sigma0 = np.array([[-2e7, -8e7, 5e6], [0.0, 0.0, 0.0]])
    p0 = np.array([3e7, 0.0])
    minv = biot_modulus_inverse(0.8, PHI_REF, K)
    phi0 = reference_porosity_consistent(PHI_REF, 0.8, K, sigma0, p0, minv)
    expected = PHI_REF + 0.8 / (2 * K) * (-1e8) + (0.64 / K + minv) * 3e7
    assert phi0[0] == pytest.approx(expected, rel=1e-14)
    assert phi0[1] == PHI_REF  # stress-free, p = 0: the stress-free porosity
    # the shear stress does not enter; per-cell parameters broadcast
    phi_cells = reference_porosity_consistent(np.array([PHI_REF, 0.02]), np.array([0.8, 1.0]),
                                              np.array([K, 2 * K]), sigma0, p0, np.array([minv, 0.0]))
    assert phi_cells[0] == pytest.approx(expected, rel=1e-14) and phi_cells[1] == 0.02


def test_salt_cove_centre_numbers() -> None:
    """alpha = 1 (1/M = 0), sigma0 = -(25, 80) MPa, p0 = 34 MPa and the Salt Cove centre of the
    paper's datum (sigma0 = -(22.8, 91.1) MPa, p0 = 4.9 MPa): the two laws differ by ~2.4e-3
    and ~1.7e-3 (the issue's 1.05e-2 vs 1.22e-2)."""
    for sigma, p0, stress, consistent in (((-25e6, -80e6), 34e6, 1.0723e-2, 1.3093e-2),
                                          ((-0.25 * 2653 * 9.81 * 3500, -2653 * 9.81 * 3500), 1000 * 9.81 * 500,
                                           1.048e-2, 1.218e-2)):
        s0 = np.array([[sigma[0], sigma[1], 0.0]])
        p = np.array([p0])
        minv = biot_modulus_inverse(1.0, PHI_REF, K)
        assert minv == 0.0
        phi_d = reference_porosity(PHI_REF, 1.0, K, s0, p, minv)[0]
        phi_c = reference_porosity_consistent(PHI_REF, 1.0, K, s0, p, minv)[0]
        print(f"\nsigma0 = {sigma[0] / 1e6:.1f}, {sigma[1] / 1e6:.1f} MPa, p0 = {p0 / 1e6:.2f} MPa: "
              f"(3d) {phi_d:.5e}, integrated {phi_c:.5e}, difference {phi_c - phi_d:.3e}")
        assert phi_d == pytest.approx(stress, abs=5e-6)
        assert phi_c == pytest.approx(consistent, abs=5e-6)


@pytest.mark.parametrize("alpha", [1.0, 0.8, 0.5])
@pytest.mark.parametrize("strain, p", [((-1e-3, -2.5e-3), 3.4e7), ((-4e-4, 1e-4), 0.0), ((0.0, 0.0), 1e7)])
def test_equals_3c_from_the_stress_free_state(alpha, strain, p) -> None:
    """A uniform plane-strain compression eps = diag(exx, eyy) with pore pressure p, from the
    stress-free state (u = 0, p = 0, phi = phi_ref): sigma by (3a), phi by (3c); the law
    evaluated at (sigma, p) gives the same phi; the paper's (3d) differs."""
    exx, eyy = strain
    ev = exx + eyy
    c_eps = np.array([[LAM * ev + 2 * MU * exx, LAM * ev + 2 * MU * eyy, 0.0]])  # C eps, plane strain
    dp = np.array([p])
    sigma = total_stress(np.zeros((1, 3)), c_eps, np.array([alpha]), dp)
    assert sigma[0, 0] + sigma[0, 1] == pytest.approx(2 * K * ev - 2 * alpha * p, rel=1e-13, abs=1e-6)
    minv = biot_modulus_inverse(alpha, PHI_REF, K)
    volume = np.array([2.5])
    phi = porosity(PHI_REF, alpha * ev * volume, dp, minv, volume)  # (3c), integrated div u
    phi_law = reference_porosity_consistent(PHI_REF, alpha, K, sigma, dp, minv)
    np.testing.assert_allclose(phi_law, phi, rtol=1e-12, atol=1e-17)
    # the paper's (3d) is off by (alpha^2 - alpha/2)/K_dr tr sigma - alpha^2/K_dr p (zero only by
    # coincidence, e.g. alpha = 1/2 and p = 0)
    phi_3d = reference_porosity(PHI_REF, alpha, K, sigma, dp, minv)
    tr = sigma[0, 0] + sigma[0, 1]
    off = (alpha**2 - alpha / 2) / K * tr - alpha**2 / K * p
    assert phi_3d[0] - phi[0] == pytest.approx(off, rel=1e-9, abs=1e-17)
    if (strain, p) == ((-1e-3, -2.5e-3), 3.4e7):
        assert abs(off) > 1e-4


def test_registered_and_checked() -> None:
    law = get_law("matrix.reference_porosity", "stress_consistent")
    assert law.equation == "(3c)+(3a) integrated"
    assert law.accepts == {"alpha", "bulk_modulus", "sigma0", "p0", "biot_modulus_inv"}
    assert any(r["name"] == "stress_consistent" and r["scene_key"] == "rock.reference_porosity"
               for r in rd.laws())
    sigma0 = np.array([[-2e7, -8e7, 0.0], [-1e6, -3e6, 1e5], [0.0, 0.0, 0.0]])
    kw = dict(alpha=0.8, bulk_modulus=K, sigma0=sigma0, p0=np.array([3e7, 1e6, 0.0]),
              biot_modulus_inv=biot_modulus_inverse(0.8, PHI_REF, K))
    res = rd.check_law("matrix.reference_porosity", "stress_consistent", np.array([PHI_REF, 0.1, 0.3]), **kw)
    np.testing.assert_allclose(res.ad, 1.0)
    rd.check_law("matrix.reference_porosity", "stress_consistent", np.array([PHI_REF, 0.1, 0.3]), wrt="p0", **kw)


SCENE = basin('[rock]\nreference_porosity = "{law}"\nbiot_alpha = 0.8', hf=4.0, hfar=15.0)


def test_model_porosity_follows_the_law_from_the_reported_stress_and_pressure() -> None:
    """rock.reference_porosity = "stress_consistent": the porosity of X0 is the law evaluated at
    the reported stress and pressure of X0, and differs from the paper's (3d)."""
    model = build(load_scene_text(SCENE.replace("{law}", "stress_consistent")))
    assert model.laws.reference_porosity.name == "stress_consistent"
    init = model.initialize()
    assert init.converged, init.stop_reason
    f = model.fields(init.reference)
    r = model.scene.rock
    k = drained_bulk_modulus(r.shear_modulus, r.lame_lambda)
    tr = f["stress"][:, 0] + f["stress"][:, 1]
    expected = r.porosity + r.biot_alpha / (2 * k) * tr + (r.biot_alpha**2 / k + model.minv) * f["pressure"]
    np.testing.assert_allclose(f["porosity"], expected, rtol=1e-12)
    paper = r.porosity + r.biot_alpha**2 / k * tr + model.minv * f["pressure"]
    print(f"\nphi0 (3c)+(3a): {f['porosity'].min():.5f}-{f['porosity'].max():.5f}, (3d) "
          f"{paper.min():.5f}-{paper.max():.5f} (stress-free {r.porosity})")
    assert np.all(f["porosity"] > paper)  # compressive sigma0, alpha < 2: (3d) closes more pores
    assert f["porosity"].max() < r.porosity  # the compression outweighs the pore pressure here
