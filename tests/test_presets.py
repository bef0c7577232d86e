"""Accuracy presets: ``[mesh] preset`` in a scene, ``--preset`` on the command line, precedence,
scaling with the domain size, bad names."""
from __future__ import annotations

import json
from pathlib import Path

import pytest

from refstate_dfm.cli import main as cli_main
from refstate_dfm.presets import ABSOLUTE, PRESETS, RELATIVE, preset_overrides
from refstate_dfm.scene import SceneError, load_scene, load_scene_text, scene_from_dict

BOX = "[domain]\nbox = [0.0, 0.0, 200.0, 100.0]\n"  # L = 200 m


def test_preset_values_scale_with_the_domain() -> None:
    assert PRESETS == ("fast", "balanced", "accurate")
    for name in PRESETS:
        salt_cove = preset_overrides(name)  # the default box: 1000 m x 1000 m
        small = preset_overrides(name, (0.0, 0.0, 10.0, 5.0))
        for key, frac in RELATIVE[name].items():
            assert salt_cove[key] == pytest.approx(frac * 1000.0)
            assert small[key] == pytest.approx(frac * 10.0)
        for key, value in ABSOLUTE[name].items():
            assert salt_cove[key] == small[key] == value
        assert salt_cove["mesh.h_far"] >= salt_cove["mesh.h_fracture"]
    # ordered from coarse to fine
    hf = [preset_overrides(n)["mesh.h_fracture"] for n in PRESETS]
    assert hf == sorted(hf, reverse=True)


@pytest.mark.parametrize("name", PRESETS)
def test_preset_in_the_scene_fills_unset_keys(name: str) -> None:
    s = load_scene_text(BOX + f'[mesh]\npreset = "{name}"\n')
    expect = preset_overrides(name, (0.0, 0.0, 200.0, 100.0))
    assert s.mesh.preset == name
    assert s.mesh.h_fracture == pytest.approx(expect["mesh.h_fracture"])
    assert s.mesh.h_far == pytest.approx(expect["mesh.h_far"])
    assert s.solver.newton_tolerance == expect["solver.newton_tolerance"]
    assert s.initialization.tolerance == expect["initialization.tolerance"]


def test_explicit_keys_in_the_scene_win_over_its_preset() -> None:
    s = load_scene_text(BOX + '[mesh]\npreset = "fast"\nh_fracture = 0.3\n[solver]\nnewton_tolerance = 1e-9\n')
    fast = preset_overrides("fast", (0.0, 0.0, 200.0, 100.0))
    assert s.mesh.h_fracture == 0.3 and s.solver.newton_tolerance == 1e-9
    assert s.mesh.h_far == pytest.approx(fast["mesh.h_far"])
    assert s.initialization.tolerance == fast["initialization.tolerance"]
    # overrides win over the file's preset too
    t = load_scene_text(BOX + '[mesh]\npreset = "fast"\n', overrides={"mesh.h_far": 7.0})
    assert t.mesh.h_far == 7.0 and t.mesh.h_fracture == pytest.approx(fast["mesh.h_fracture"])


def test_preset_as_override_replaces_file_values_and_set_wins(repo_root: Path) -> None:
    path = repo_root / "examples" / "scenes" / "salt_cove.toml"
    s = load_scene(path, overrides={"mesh.preset": "fast"})
    fast = preset_overrides("fast")
    assert (s.mesh.h_fracture, s.mesh.h_far) == (fast["mesh.h_fracture"], fast["mesh.h_far"])
    assert s.solver.newton_tolerance == fast["solver.newton_tolerance"]
    t = load_scene(path, overrides={"mesh.preset": "accurate", "mesh.h_far": 40.0})
    assert t.mesh.h_far == 40.0
    assert t.mesh.h_fracture == preset_overrides("accurate")["mesh.h_fracture"]
    # derived scenes keep the preset's values and take new overrides
    u = s.replace(**{"fracture.friction": 0.5})
    assert (u.mesh.h_fracture, u.fracture.friction) == (fast["mesh.h_fracture"], 0.5)
    assert scene_from_dict(s.to_dict()) == s


def test_example_and_packaged_salt_cove_keep_their_values(repo_root: Path) -> None:
    import importlib.resources

    packaged = importlib.resources.files("refstate_dfm").joinpath("scenes/salt_cove.toml").read_text()
    for s in (load_scene(repo_root / "examples" / "scenes" / "salt_cove.toml"),
              load_scene_text(packaged, base_dir=repo_root / "examples" / "scenes")):
        assert s.mesh.preset == "none"
        assert (s.mesh.h_fracture, s.mesh.h_far) == (1.0, 30.0)
        assert (s.solver.newton_tolerance, s.initialization.tolerance) == (1e-10, 1e-8)


@pytest.mark.parametrize("text, overrides", [
    ('[mesh]\npreset = "fastest"\n', None),
    ("[mesh]\npreset = 3\n", None),
    ("", {"mesh.preset": "quick"}),
])
def test_unknown_preset_names_the_key_and_the_choices(text: str, overrides: dict | None) -> None:
    with pytest.raises(SceneError) as err:
        load_scene_text(text, overrides=overrides)
    assert err.value.key == "mesh.preset"
    for word in ("mesh.preset", "fast", "balanced", "accurate"):
        assert word in str(err.value)


def test_cli_preset_option(repo_root: Path, capsys: pytest.CaptureFixture[str]) -> None:
    scene = str(repo_root / "examples" / "scenes" / "single_fracture.toml")
    code = cli_main(["mesh", scene, "--json", "--preset", "fast", "--set", "mesh.h_fracture=0.5",
                     "--set", "mesh.h_far=2"])
    assert code == 0
    summary = json.loads(capsys.readouterr().out)
    sc = summary["scene"]
    assert sc["mesh"]["preset"] == "fast"
    assert (sc["mesh"]["h_fracture"], sc["mesh"]["h_far"]) == (0.5, 2.0)  # --set wins
    assert sc["solver"]["newton_tolerance"] == ABSOLUTE["fast"]["solver.newton_tolerance"]  # the preset's
    code = cli_main(["mesh", scene, "--json", "--preset", "turbo"])
    assert code == 2
    err = capsys.readouterr().err
    assert "mesh.preset" in err and "accurate" in err
