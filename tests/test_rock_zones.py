"""Heterogeneous rock: ``[[rock.zones]]`` parsing and the two-layer closed forms.

Layers in series whose interface is a mesh line: the discrete solution is the exact piecewise
linear one (MPSA and MPFA are exact for piecewise linear fields with coefficient jumps across
faces), so the checks are at round-off level, amplified by the contrast.
"""
from __future__ import annotations

import numpy as np
import pytest

import refstate_dfm as rd
from lattice import lattice_mesh
from refstate_dfm.equations.rock import rock_fields
from refstate_dfm.grids.mdgrid import build_mdgrid
from refstate_dfm.scene import SceneError
from scenes import basin

MU, LAM = 16.8e9, 19.73e9
SCENE = """
[domain]
box = [0.0, 0.0, 1.0, 1.0]
[effects]
gravity = false
mechanics = {mech}
flow = {flow}
[loads]
lithostatic = false
hydrostatic = false
stress = [0.0, -1.0e6, 0.0]
[fluid]
compressibility = 0.0  # incompressible: the steady flux q (not rho q) is uniform
[boundary]
mechanics = "rollers"
flow = "no_flow"
[boundary.top]
mechanics = "traction"
[boundary.left]
flow = {{ pressure = 2.0e5 }}
[boundary.right]
flow = {{ pressure = 1.0e5 }}
{zones}
"""


def scene(zones: str, mech: bool = True, flow: bool = False) -> rd.Scene:
    return rd.load_scene_text(SCENE.format(zones=zones, mech=str(mech).lower(), flow=str(flow).lower()))


def lattice_model(sc: rd.Scene, n: int = 8) -> rd.Model:
    return rd.build(sc, mdg=build_mdgrid(lattice_mesh([], n=n), (0.0, 0.0, 1.0, 1.0)))


def test_zones_parse_round_trip_and_cell_values() -> None:
    sc = scene("[[rock.zones]]\nbox = [0, 0, 1, 0.5]\nshear_modulus = 1e9\n"
               "[[rock.zones]]\nbox = [0, 0, 0.5, 1]\nshear_modulus = 2e9\npermeability = 1e-12\n")
    assert len(sc.rock.zones) == 2 and sc.rock.zones[1].lame_lambda is None
    again = rd.scene_from_dict(sc.to_dict())
    assert again.rock.zones == sc.rock.zones
    centers = np.array([[0.25, 0.25], [0.75, 0.25], [0.25, 0.75], [0.75, 0.75]])
    f = rock_fields(sc.rock, centers)
    assert f.shear_modulus.tolist() == [2e9, 1e9, 2e9, MU]  # the later zone wins
    assert f.lame_lambda.tolist() == [LAM] * 4
    assert f.permeability.tolist() == [1e-12, sc.rock.permeability, 1e-12, sc.rock.permeability]
    assert f.heterogeneous and not rock_fields(scene("").rock, centers).heterogeneous


@pytest.mark.parametrize("zones, key", [
    ("[[rock.zones]]\nshear_modulus = 1e9\n", "rock.zones[0].box"),
    ("[[rock.zones]]\nbox = [0, 0, 1, 1]\n", "rock.zones[0]"),
    ("[[rock.zones]]\nbox = [1, 0, 0, 1]\nshear_modulus = 1e9\n", "rock.zones[0].box"),
    ("[[rock.zones]]\nbox = [2, 2, 3, 3]\nshear_modulus = 1e9\n", "rock.zones[0].box"),
    ("[[rock.zones]]\nbox = [0, 0, 1, 1]\nshear_modulus = -1.0\n", "rock.zones[0].shear_modulus"),
    ("[[rock.zones]]\nbox = [0, 0, 1, 1]\nshear_modulos = 1e9\n", "rock.zones[0].shear_modulos"),
    ("[rock]\nzones = 3\n", "rock.zones"),
])
def test_bad_zones_are_named(zones: str, key: str) -> None:
    with pytest.raises(SceneError) as e:
        scene(zones)
    assert e.value.key == key, str(e.value)


@pytest.mark.parametrize("soft", [1e-3, 1e3])
def test_two_layer_column_under_load_is_exact(soft: float) -> None:
    """Uniaxial strain: sigma_yy = -1 MPa in both layers, u_y piecewise linear with slopes
    sigma / (lambda + 2 mu) per layer (lower layer: moduli times ``soft``)."""
    sc = scene(f"[[rock.zones]]\nbox = [0, 0, 1, 0.5]\nshear_modulus = {MU * soft}\nlame_lambda = {LAM * soft}\n")
    model = lattice_model(sc)
    init = model.initialize()
    assert init.converged, init.stop_reason
    f = model.fields(init.reference)
    y = f["cell_centers"][:, 1]
    m_top, m_bottom = LAM + 2 * MU, soft * (LAM + 2 * MU)
    exact = np.where(y < 0.5, -1e6 * y / m_bottom, -1e6 * (0.5 / m_bottom + (y - 0.5) / m_top))
    u = f["displacement"]
    assert np.abs(u[:, 1] - exact).max() <= 1e-10 * np.abs(exact).max()
    assert np.abs(u[:, 0]).max() <= 1e-10 * np.abs(exact).max()
    assert np.abs(f["stress"][:, 1] + 1e6).max() <= 1e-9 * 1e6


def test_stiffness_contrast_1e8_converges_at_round_off() -> None:
    """A lower layer 1e8 times softer carries the stiff one: the top moves ~1e3 m while the
    stiff layer strains by 1e-5, so the residual cannot be evaluated below ~eps |u| in the
    scaled units. Newton's round-off floor (1e3 eps |y|_inf) accepts the exact-branch solve
    after one iteration; with the bare 1e-10 tolerance the fixed point stalled at residuals
    2-3e-9 for 50 iterations (max_iterations). The displacement is then exact to the
    conditioning: measured 1.9e-7 relative (eps x contrast 1e8 x ~10)."""
    soft = 1e-8
    sc = scene(f"[[rock.zones]]\nbox = [0, 0, 1, 0.5]\nshear_modulus = {MU * soft}\nlame_lambda = {LAM * soft}\n")
    model = lattice_model(sc)
    init = model.initialize()
    assert init.converged, init.stop_reason
    assert [h.newton_iterations for h in init.history] == [1, 0]
    f = model.fields(init.reference)
    y = f["cell_centers"][:, 1]
    m_top, m_bottom = LAM + 2 * MU, soft * (LAM + 2 * MU)
    exact = np.where(y < 0.5, -1e6 * y / m_bottom, -1e6 * (0.5 / m_bottom + (y - 0.5) / m_top))
    assert np.abs(f["displacement"][:, 1] - exact).max() <= 1e-6 * np.abs(exact).max()


def test_two_layer_permeability_contrast_1e8_flux_is_exact() -> None:
    """Steady flow across two layers with K_left / K_right = 1e8: one flux q = dp / (mu
    (L1/K1 + L2/K2)) through every vertical line, pressure linear in each layer."""
    k_left = 4.29e-10
    sc = scene(f"[[rock.zones]]\nbox = [0, 0, 0.5, 1]\npermeability = {k_left}\n", mech=False, flow=True)
    model = lattice_model(sc)
    k_right = sc.rock.permeability
    init = model.initialize()
    assert init.converged, init.stop_reason
    p = model.fields(init.reference)["pressure"]
    x = model.mdg.matrix.cell_centers[:, 0]
    q = 1e5 / (0.5 / k_left + 0.5 / k_right)  # K dp/dx per unit viscosity
    p_mid = 2e5 - q * 0.5 / k_left
    exact = np.where(x < 0.5, 2e5 - q * x / k_left, p_mid - q * (x - 0.5) / k_right)
    assert np.abs(p - exact).max() <= 1e-8 * 1e5
    flux = model.darcy_flux(init.reference)
    g = model.mdg.matrix
    vertical = np.abs(g.face_normals[:, 0]) > 0.99 * np.linalg.norm(g.face_normals, axis=1)
    qx = flux[vertical] / g.face_normals[vertical, 0]  # per unit length along x
    assert np.allclose(qx, q, rtol=1e-6), (qx.min(), qx.max(), q)


def test_zones_set_porosity_and_biot_alpha_per_cell() -> None:
    """Issue 14: [[rock.zones]] set porosity and Biot alpha too. The deep test scene with a lower
    zone of porosity 0.2 and alpha 0.5: the Biot operators carry alpha per cell, phi0 ("given")
    is the zone's porosity on its cells at X0, and with reference_porosity = "stress" phi0 is
    eq. (3d) with the per-cell alpha, porosity and 1/M."""
    zone = "[[rock.zones]]\nbox = [0.0, -3100.0, 100.0, -3050.0]\nporosity = 0.2\nbiot_alpha = 0.5\n"
    model = rd.build(rd.load_scene_text(basin(zone)))
    y = model.mdg.matrix.cell_centers[:, 1]
    lower = y <= -3050.0
    np.testing.assert_array_equal(model.operators["biot"].alpha, np.where(lower, 0.5, 1.0))
    init = model.initialize()
    assert init.converged, init.stop_reason
    f = model.fields(init.reference)
    np.testing.assert_allclose(f["porosity"], np.where(lower, 0.2, 0.0136), rtol=0, atol=1e-15)
    stress = rd.build(rd.load_scene_text(basin(zone + '[rock]\nreference_porosity = "stress"')), mdg=model.mdg)
    init = stress.initialize()
    assert init.converged, init.stop_reason
    f = stress.fields(init.reference)
    r = stress.rock
    expected = (r.porosity + r.biot_alpha ** 2 / r.drained_bulk_modulus * (f["stress"][:, 0] + f["stress"][:, 1])
                + f["pressure"] * stress.minv)
    np.testing.assert_allclose(f["porosity"], expected, rtol=1e-12)
    assert np.ptp(stress.minv) > 0  # 1/M = (alpha - phi)(1 - alpha)/K_dr differs between the zones
