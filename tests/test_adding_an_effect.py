"""The docs' worked example of a new effect (docs/adding_an_effect.md) runs as written: one module,
registered from Python, switched on by a scene, touching no other file (issue 13).

Checks: its scene table is validated; its unknowns come after the others and the other effects'
dofs are unchanged; the initializer's X0 contains the steady geotherm exactly (MPFA reproduces a
linear temperature) and a forward run stays at rest; a scene without it is identical to before.
"""
from __future__ import annotations

import importlib.util
import re
import sys
from pathlib import Path

import numpy as np
import pytest

from refstate_dfm.equations.effects import registry, unregister_effect
from refstate_dfm.model import build
from refstate_dfm.scene import SceneError, load_scene_text
from scenes import basin

DOC = Path(__file__).resolve().parents[1] / "docs" / "adding_an_effect.md"

HEAT = "[effects]\nheat_conduction = true\n[heat_conduction]\nconductivity = 2.5\ngradient = 0.03\n"


def effect_module_source() -> str:
    text = DOC.read_text(encoding="utf-8")
    m = re.search(r"<!-- effect module -->\s*```python\n(.*?)```", text, re.S)
    assert m, "docs/adding_an_effect.md lost its effect module block"
    return m.group(1)


@pytest.fixture(scope="module")
def heat(tmp_path_factory):
    path = tmp_path_factory.mktemp("effect") / "heat_conduction.py"
    path.write_text(effect_module_source(), encoding="utf-8")
    spec = importlib.util.spec_from_file_location("heat_conduction_example", path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # as an import would (dataclasses look their module up)
    spec.loader.exec_module(module)  # registers the effect
    assert "heat_conduction" in registry()
    yield module
    unregister_effect("heat_conduction")
    del sys.modules[spec.name]


def test_the_example_is_one_module_with_its_table(heat) -> None:
    src = effect_module_source()
    assert "register_effect(HeatConduction())" in src
    with pytest.raises(SceneError, match=r"heat_conduction\.conductivity: expected a number"):
        load_scene_text(basin(HEAT.replace("conductivity = 2.5", 'conductivity = "high"')))
    with pytest.raises(SceneError, match=r"unknown key in \[heat_conduction\]"):
        load_scene_text(basin(HEAT + "diffusivity = 1.0\n"))


def test_dofs_are_the_others_plus_temperature(heat) -> None:
    plain = build(load_scene_text(basin()))
    warm = build(load_scene_text(basin(HEAT)), mdg=plain.mdg)
    d0, d1 = plain.dofs(), warm.dofs()
    # T after the other effects' cell unknowns, before the global rigid-mode multipliers
    assert [k for k in d1 if k != "T"] == list(d0) and list(d1).index("T") == list(d0).index("rigid")
    assert {k: v for k, v in d1.items() if k not in ("T", "total")} == {k: v for k, v in d0.items() if k != "total"}
    assert d1["T"] == plain.mdg.matrix.num_cells and d1["total"] == d0["total"] + d1["T"]
    assert "heat_conduction" in warm.effects and "heat_conduction" not in plain.effects


def test_x0_has_the_exact_geotherm_and_stays_at_rest(heat) -> None:
    plain = build(load_scene_text(basin()))
    model = build(load_scene_text(basin(HEAT)), mdg=plain.mdg)
    init = model.initialize()
    assert init.converged, init.stop_reason
    f = model.fields(init.reference)
    y = model.mdg.matrix.cell_centers[:, 1]
    exact = 288.0 - 0.03 * y
    err = np.abs(f["temperature"] - exact).max()
    print(f"\nheat_conduction example: geotherm error {err:.1e} K over {exact.min():.1f}-{exact.max():.1f} K, "
          f"initializer Newton {[h.newton_iterations for h in init.history]}")
    assert err <= 1e-9 * exact.max()
    run = model.run(init.reference, end_time=2 * 86400.0, time_step=86400.0)
    final = model.state_values(run.reference, run.final.dx)
    x0 = model.state_values(init.reference)
    assert np.abs(final["T"] - x0["T"]).max() <= 1e-9 * exact.max()
    assert all(s.newton_iterations <= 1 for s in run.states)
    # passive: the mechanics and flow of X0 are those of the scene without it
    ref0 = plain.state_values(plain.initialize().reference)
    for k in ("u", "p", "lambda"):
        np.testing.assert_allclose(x0[k], ref0[k], rtol=1e-9, atol=1e-9 * np.abs(ref0[k]).max())
