"""Scene files: defaults of DESIGN §7, validation messages, overrides, round trips."""
from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from refstate_dfm.scene import (
    Effects,
    FlowBC,
    MechanicsBC,
    Scene,
    SceneError,
    check_effects,
    load_scene,
    load_scene_text,
    parse_override,
    parse_overrides,
    scene_from_dict,
    with_overrides,
)

# The public contract, DESIGN §7, written out independently of the dataclass defaults.
DESIGN_DEFAULTS = {
    "domain.box": (0.0, -4000.0, 1000.0, -3000.0),
    "fractures.tolerance": 1e-3,
    "mesh.h_fracture": 1.0,
    "mesh.h_far": 30.0,
    "effects.mechanics": True,
    "effects.flow": True,
    "effects.gravity": True,
    "rock.shear_modulus": 16.8e9,
    "rock.lame_lambda": 19.73e9,
    "rock.biot_alpha": 1.0,
    "rock.porosity": 1.36e-2,
    "rock.permeability": 4.29e-18,
    "rock.density": 2653.0,
    "rock.reference_porosity": "given",
    "fracture.friction": 0.6,
    "fracture.dilation_angle": 0.1,
    "fracture.residual_aperture": 1e-4,
    "fracture.normal_permeability": 4.29e-18,
    "fracture.reference_aperture": 0.0,
    "fluid.density": 1000.0,
    "fluid.viscosity": 1e-3,
    "fluid.compressibility": 4e-10,
    "loads.gravity": 9.81,
    "loads.stress": (0.0, 0.0, 0.0),
    "loads.lithostatic": True,
    "loads.horizontal_stress_ratio": 0.25,
    "loads.hydrostatic": True,
    "loads.hydrostatic_datum": 0.0,
    "initialization.method": "fixed_point",
    "initialization.tolerance": 1e-8,
    "initialization.max_iterations": 30,
    "initialization.pseudo_time_step": 31557600.0,
    "initialization.improved_first_guess": True,
    "solver.newton_tolerance": 1e-10,
    "solver.max_newton_iterations": 50,
    "solver.linear_solver": "auto",
    "solver.characteristic_traction": 1.0e6,
    "solver.contact_constant_scale": 1.0,
    "solver.discretization": "mpfa",
    "solver.tangential_form": "return_map",
}

# DESIGN §7's example scene, with its commented-out parts switched on.
DESIGN_SCENE = """
[domain]
box = [0.0, -4000.0, 1000.0, -3000.0]
[fractures]
segments = [[400.0, -3600.0, 600.0, -3400.0]]
tolerance = 1e-3
[mesh]
h_fracture = 1.0
h_far = 30.0
[effects]
mechanics = true
flow = true
contact = true
friction = true
dilation = true
gravity = true
[rock]
shear_modulus = 16.8e9
lame_lambda = 19.73e9
biot_alpha = 1.0
porosity = 1.36e-2
permeability = 4.29e-18
density = 2653.0
[fracture]
friction = 0.6
dilation_angle = 0.1
residual_aperture = 1e-4
normal_permeability = 4.29e-18
reference_aperture = 0.0
[fluid]
density = 1000.0
viscosity = 1e-3
compressibility = 4e-10
[loads]
gravity = 9.81
stress = [0.0, 0.0, 0.0]
lithostatic = true
horizontal_stress_ratio = 0.25
hydrostatic = true
hydrostatic_datum = 0.0
[boundary]
mechanics = "traction"
flow = "pressure"
[boundary.left]
flow = { pressure = 1.0e6 }
mechanics = { displacement = [0.0, 0.0] }
[boundary.right]
mechanics = { traction = [1.0, 2.0] }
[boundary.bottom]
mechanics = "rollers"
[boundary.top]
mechanics = "fixed"
flow = "no_flow"
[initialization]
method = "fixed_point"
tolerance = 1e-8
max_iterations = 30
pseudo_time_step = 31557600.0
[initialization.schedule]
"fracture.friction" = [0.0, 0.0, 0.0, 0.6]
[solver]
newton_tolerance = 1e-10
max_newton_iterations = 50
linear_solver = "direct"
characteristic_traction = 1.0e6
contact_constant_scale = 1.0
discretization = "mpfa"
[simulation]
end_time = 864000.0
time_step = 86400.0
injection = { point = [480.0, -3500.0], rate = 1.0e-3 }
"""


def get(scene: Scene, dotted: str):
    table, key = dotted.split(".")
    return getattr(getattr(scene, table), key)


def expect_error(text: str, *needles: str, **kw) -> SceneError:
    with pytest.raises(SceneError) as info:
        load_scene_text(text, **kw)
    message = str(info.value)
    assert "\n" not in message
    for needle in needles:
        assert needle in message, f"{needle!r} not in {message!r}"
    return info.value


# --------------------------------------------------------------------------------------------
# defaults
# --------------------------------------------------------------------------------------------
@pytest.mark.parametrize("key", sorted(DESIGN_DEFAULTS))
def test_empty_scene_has_design_defaults(key):
    assert get(load_scene_text(""), key) == DESIGN_DEFAULTS[key]


def test_empty_scene_boundary_and_optional_tables():
    s = load_scene_text("")
    assert s.boundary.mechanics == MechanicsBC("traction") and s.boundary.flow == FlowBC("pressure")
    for side in ("left", "right", "bottom", "top"):
        assert s.boundary.side(side).mechanics.kind == "traction"
        assert s.boundary.side(side).flow == FlowBC("pressure", None)
    assert s.initialization.schedule == {}
    assert s.simulation is None
    assert not s.has_fractures and s.fractures.file is None and s.fractures.segments is None
    assert s.path is None


def test_design_scene_parses_every_key():
    s = load_scene_text(DESIGN_SCENE)
    for key, value in DESIGN_DEFAULTS.items():
        # the DESIGN example names "direct" explicitly; our default is "auto" (pardiso where installed)
        assert get(s, key) == ("direct" if key == "solver.linear_solver" else value), key
    assert s.effects == Effects()  # all on, as written
    b = s.boundary
    assert b.left.flow == FlowBC("pressure", 1.0e6)
    assert b.left.mechanics == MechanicsBC("displacement", (0.0, 0.0))
    assert b.right.mechanics == MechanicsBC("traction", (1.0, 2.0)) and b.right.flow == FlowBC("pressure")
    assert b.bottom.mechanics.kind == "rollers" and b.top.mechanics.kind == "fixed"
    assert b.top.flow.kind == "no_flow"
    assert s.initialization.schedule == {"fracture.friction": (0.0, 0.0, 0.0, 0.6)}
    sim = s.simulation
    assert sim is not None and (sim.end_time, sim.time_step) == (864000.0, 86400.0)
    assert sim.injection is not None and sim.injection.point == (480.0, -3500.0)
    assert sim.injection.rate == 1.0e-3 and sim.injection.fracture_cell is None
    assert s.fractures.segments == ((400.0, -3600.0, 600.0, -3400.0),)


def test_simulation_table_defaults():
    sim = load_scene_text("[simulation]\n").simulation
    assert sim is not None and (sim.end_time, sim.time_step, sim.injection) == (864000.0, 86400.0, None)
    inj = load_scene_text("[simulation]\ninjection = { fracture_cell = 3 }").simulation.injection
    assert inj.fracture_cell == 3 and inj.point is None and inj.rate == 1.0e-3


def test_int_accepted_for_float():
    s = load_scene_text("[mesh]\nh_fracture = 2\nh_far = 40\n[domain]\nbox = [0, 0, 10, 10]")
    assert s.mesh.h_fracture == 2.0 and isinstance(s.mesh.h_fracture, float)
    assert s.domain.box == (0.0, 0.0, 10.0, 10.0)


# --------------------------------------------------------------------------------------------
# effects
# --------------------------------------------------------------------------------------------
def test_dependent_effects_follow_what_they_need():
    plain = load_scene_text("")
    assert (plain.effects.contact, plain.effects.friction, plain.effects.dilation) == (False,) * 3
    frac = load_scene_text("[fractures]\nsegments = [[-3500, -3500, -3400, -3400]]\n"
                           "[domain]\nbox = [-4000, -4000, -3000, -3000]")
    assert frac.effects == Effects()
    no_mech = load_scene_text("[fractures]\nsegments = [[1, 1, 2, 2]]\n[domain]\nbox = [0, 0, 3, 3]\n"
                              "[effects]\nmechanics = false")
    assert not no_mech.effects.contact and not no_mech.effects.friction
    no_flow = load_scene_text("[effects]\nflow = false")
    assert not no_flow.effects.fluid_compressibility
    no_friction = load_scene_text("[fractures]\nsegments = [[1, 1, 2, 2]]\n[domain]\nbox = [0, 0, 3, 3]\n"
                                  "[effects]\nfriction = false")
    assert no_friction.effects.contact and not no_friction.effects.dilation


@pytest.mark.parametrize("effects, fractures, needle", [
    ("contact = true", False, "needs fractures"),
    ("friction = true", False, "friction without contact"),
    ("contact = false\nfriction = true", True, "friction without contact"),
    ("friction = false\ndilation = true", True, "dilation without friction"),
    ("mechanics = false\ncontact = true", True, "needs effects.mechanics"),
    ("flow = false\nfluid_compressibility = true", False, "needs effects.flow"),
])
def test_impossible_effect_combinations(effects, fractures, needle):
    frac = "[fractures]\nsegments = [[1, 1, 2, 2]]\n[domain]\nbox = [0, 0, 3, 3]\n" if fractures else ""
    expect_error(f"{frac}[effects]\n{effects}", needle, "effects")


def test_check_effects_directly():
    check_effects(Effects(), has_fractures=True)
    check_effects(Effects(contact=False, friction=False, dilation=False), has_fractures=False)
    with pytest.raises(SceneError, match="needs fractures"):
        check_effects(Effects(), has_fractures=False)
    with pytest.raises(SceneError, match="dilation without friction"):
        check_effects(Effects(friction=False), has_fractures=True)


# --------------------------------------------------------------------------------------------
# validation
# --------------------------------------------------------------------------------------------
POSITIVE = ["mesh.h_fracture", "mesh.h_far", "fractures.tolerance", "rock.shear_modulus",
            "rock.lame_lambda", "rock.permeability", "rock.density", "fracture.residual_aperture",
            "fracture.normal_permeability", "fluid.density", "fluid.viscosity",
            "initialization.tolerance", "initialization.pseudo_time_step",
            "solver.newton_tolerance", "solver.characteristic_traction",
            "solver.contact_constant_scale", "simulation.end_time", "simulation.time_step"]


@pytest.mark.parametrize("key", POSITIVE)
@pytest.mark.parametrize("value", ["0.0", "-1.0"])
def test_sizes_must_be_positive(key, value):
    table, name = key.split(".")
    expect_error(f"[{table}]\n{name} = {value}", key, "> 0")


@pytest.mark.parametrize("text, needles", [
    ("[rock]\nporosity = 0.0", ["rock.porosity", "> 0 and < 1"]),
    ("[rock]\nporosity = 1.0", ["rock.porosity"]),
    ("[rock]\nbiot_alpha = 1.5", ["rock.biot_alpha"]),
    ("[fracture]\nfriction = -0.1", ["fracture.friction", ">= 0"]),
    ("[fracture]\ndilation_angle = 2.0", ["fracture.dilation_angle"]),
    ("[fracture]\nreference_aperture = -1e-3", ["fracture.reference_aperture"]),
    ("[fluid]\ncompressibility = -1e-9", ["fluid.compressibility"]),
    ("[loads]\ngravity = -9.81", ["loads.gravity"]),
    ("[loads]\nhorizontal_stress_ratio = -0.1", ["loads.horizontal_stress_ratio"]),
    ("[mesh]\nh_fracture = 5.0\nh_far = 2.0", ["mesh.h_far", "h_fracture"]),
])
def test_out_of_range(text, needles):
    expect_error(text, *needles)


@pytest.mark.parametrize("text, needles", [
    ("[rock]\nporosity = \"small\"", ["rock.porosity", "expected a number", "string"]),
    ("[rock]\nporosity = true", ["rock.porosity", "expected a number", "boolean"]),
    ("[rock]\nporosity = [0.1]", ["rock.porosity", "expected a number"]),
    ("[rock]\nporosity = nan", ["rock.porosity", "finite"]),
    ("[mesh]\nh_far = inf", ["mesh.h_far", "finite"]),
    ("[initialization]\nmax_iterations = 3.0", ["initialization.max_iterations", "integer"]),
    ("[initialization]\nmax_iterations = true", ["initialization.max_iterations", "integer"]),
    ("[solver]\nmax_newton_iterations = 0", ["solver.max_newton_iterations", ">= 1"]),
    ("[initialization]\nmax_iterations = 0", ["initialization.max_iterations", ">= 1"]),
    ("[effects]\nflow = 1", ["effects.flow", "true or false"]),
    ("[loads]\nlithostatic = \"yes\"", ["loads.lithostatic", "true or false"]),
    ("[loads]\nstress = [0.0, 0.0]", ["loads.stress", "3 numbers"]),
    ("[loads]\nstress = [0.0, \"a\", 0.0]", ["loads.stress[1]", "expected a number"]),
    ("rock = 3", ["rock", "expected a table"]),
])
def test_wrong_types(text, needles):
    expect_error(text, *needles)


@pytest.mark.parametrize("text, needles", [
    ("[rocks]\nporosity = 0.1", ["rocks", "unknown table", "did you mean 'rock'"]),
    ("[rock]\nporosty = 0.1", ["rock.porosty", "unknown key", "did you mean 'porosity'"]),
    ("[mesh]\nh_fracutre = 1.0", ["mesh.h_fracutre", "did you mean 'h_fracture'"]),
    ("[boundary.lefft]\nflow = \"no_flow\"", ["boundary.lefft", "did you mean 'left'"]),
    ("[boundary.left]\nflwo = \"no_flow\"", ["boundary.left.flwo", "did you mean 'flow'"]),
    ("[simulation]\ninjection = { point = [1.0, 2.0], rat = 1.0 }", ["simulation.injection.rat"]),
])
def test_unknown_names(text, needles):
    expect_error(text, *needles)


@pytest.mark.parametrize("text, needles", [
    ("[boundary]\nmechanics = \"roller\"", ["boundary.mechanics", "'roller'", "did you mean 'rollers'"]),
    ("[boundary]\nflow = \"noflow\"", ["boundary.flow", "did you mean 'no_flow'"]),
    ("[boundary.top]\nflow = { pressur = 1.0 }", ["boundary.top.flow", "pressure"]),
    ("[boundary.top]\nmechanics = { velocity = [0.0, 0.0] }", ["boundary.top.mechanics", "displacement"]),
    ("[boundary.top]\nmechanics = { displacement = [0.0] }", ["boundary.top.mechanics.displacement", "2 numbers"]),
    ("[boundary.top]\nmechanics = 3", ["boundary.top.mechanics"]),
    ("[initialization]\nmethod = \"newton\"", ["initialization.method", "fixed_point", "naive"]),
    ("[solver]\nlinear_solver = \"umfpack\"", ["solver.linear_solver", "direct", "pardiso"]),
    ("[solver]\ndiscretization = \"mpsa\"", ["solver.discretization", "mpfa", "tpfa"]),
])
def test_unknown_enum_strings(text, needles):
    expect_error(text, *needles)


@pytest.mark.parametrize("box, needle", [
    ("[1.0, 0.0, 1.0, 1.0]", "xmin < xmax"),
    ("[2.0, 0.0, 1.0, 1.0]", "xmin < xmax"),
    ("[0.0, 1.0, 1.0, 1.0]", "ymin < ymax"),
    ("[0.0, 0.0, 1.0]", "4 numbers"),
])
def test_degenerate_box(box, needle):
    expect_error(f"[domain]\nbox = {box}", "domain.box", needle)


def test_fracture_file_missing_names_the_path(tmp_path):
    scene = tmp_path / "s.toml"
    scene.write_text('[fractures]\nfile = "no_such_network.csv"\n')
    with pytest.raises(SceneError) as info:
        load_scene(scene)
    assert str(tmp_path / "no_such_network.csv") in str(info.value)
    assert "fractures.file" in str(info.value) and "s.toml" in str(info.value)


@pytest.mark.parametrize("text, needles", [
    ('[fractures]\nfile = "a.csv"\nsegments = [[0.0, 0.0, 1.0, 1.0]]', ["fractures", "not both"]),
    ("[fractures]\nsegments = [[0.0, 0.0, 1.0]]", ["fractures.segments[0]", "4 numbers"]),
    ("[fractures]\nsegments = [[0.0, 0.0, 1.0, 1.0], [0.0, 0.0, \"x\", 1.0]]", ["fractures.segments[1][2]"]),
    ("[fractures]\nsegments = [0.0, 0.0, 1.0, 1.0]", ["fractures.segments[0]"]),
    ("[fractures]\nsegments = 3", ["fractures.segments", "list"]),
    ("[fractures]\nfile = 3", ["fractures.file", "file name"]),
])
def test_malformed_fractures(text, needles):
    expect_error(text, *needles)


@pytest.mark.parametrize("text, needles", [
    ('[initialization.schedule]\n"fracture.frictoin" = [0.0]',
     ["fracture.frictoin", "did you mean 'fracture.friction'"]),
    ('[initialization.schedule]\n"solver.linear_solver" = [1.0]', ["solver.linear_solver", "not a numeric scene key"]),
    ('[initialization.schedule]\n"fracture.friction" = ["a", "b"]',
     ["initialization.schedule.fracture.friction[0]", "number"]),
    ('[initialization.schedule]\n"fracture.friction" = []', ["fracture.friction", "non-empty list"]),
    ('[initialization.schedule]\n"fracture.friction" = 0.6', ["fracture.friction", "list"]),
    ('[initialization.schedule]\n"fracture.friction" = [0.0, -0.6]', ["fracture.friction[1]", ">= 0"]),
    ("[initialization]\nschedule = 3", ["initialization.schedule", "table"]),
])
def test_bad_schedules(text, needles):
    expect_error(text, *needles)


def test_schedule_with_unquoted_dotted_key_and_value_lookup():
    s = load_scene_text("[initialization.schedule]\nfracture.friction = [0.0, 0.3, 0.6]\n"
                        "rock.permeability = [1e-15]")
    init = s.initialization
    assert init.schedule == {"fracture.friction": (0.0, 0.3, 0.6), "rock.permeability": (1e-15,)}
    assert [init.value("fracture.friction", k, 9.0) for k in range(5)] == [0.0, 0.3, 0.6, 0.6, 0.6]
    assert init.value("fluid.viscosity", 2, 1e-3) == 1e-3


@pytest.mark.parametrize("text, needles", [
    ("[simulation]\ninjection = { point = [1.0, 2.0], fracture_cell = 1 }", ["simulation.injection", "exactly one"]),
    ("[simulation]\ninjection = { rate = 1.0 }", ["simulation.injection", "exactly one"]),
    ("[simulation]\ninjection = { point = [0.0, 0.0] }", ["simulation.injection.point", "outside"]),
    ("[simulation]\ninjection = { fracture_cell = -1 }", ["simulation.injection.fracture_cell"]),
    ("[simulation]\ninjection = { point = [480.0, -3500.0], rate = true }", ["simulation.injection.rate"]),
    ("[simulation]\ntime_step = 10.0\nend_time = 5.0", ["simulation.time_step", "end_time"]),
    ("[simulation]\ninjection = 3", ["simulation.injection"]),
])
def test_bad_simulation(text, needles):
    expect_error(text, *needles)


def test_invalid_toml_names_the_file(tmp_path):
    p = tmp_path / "broken.toml"
    p.write_text("[rock\nporosity = 0.1\n")
    with pytest.raises(SceneError, match="broken.toml.*invalid TOML"):
        load_scene(p)


def test_errors_from_a_file_name_the_file(tmp_path):
    p = tmp_path / "mine.toml"
    p.write_text("[rock]\nporosity = 2.0\n")
    with pytest.raises(SceneError) as info:
        load_scene(p)
    assert str(info.value).startswith(f"{p}: rock.porosity")
    assert info.value.key == "rock.porosity"


def test_missing_scene_file(tmp_path):
    with pytest.raises(FileNotFoundError, match="nope.toml"):
        load_scene(tmp_path / "nope.toml")


# --------------------------------------------------------------------------------------------
# fracture files
# --------------------------------------------------------------------------------------------
def test_fracture_file_relative_to_the_scene_file(tmp_path, monkeypatch):
    (tmp_path / "nets").mkdir()
    csv = tmp_path / "nets" / "net.csv"
    csv.write_text("0.1,0.1,0.9,0.9\n")
    scene = tmp_path / "scene.toml"
    scene.write_text('[domain]\nbox = [0, 0, 1, 1]\n[fractures]\nfile = "nets/net.csv"\n')
    monkeypatch.chdir(Path("/"))
    s = load_scene(scene)
    assert s.fractures.file == csv.resolve() and s.has_fractures
    assert s.path == scene.resolve()
    assert s.effects.contact  # fractures + mechanics: contact on by default


def test_salt_cove_file_names_resolve_through_data(tmp_path, data_dir):
    scene = tmp_path / "scene.toml"
    scene.write_text('[fractures]\nfile = "salt_cove_fractures_vertical.csv"\n')
    assert load_scene(scene).fractures.file == (data_dir / "salt_cove_fractures_vertical.csv").resolve()
    scene.write_text('[fractures]\nfile = "salt_cove_fractures.csv"\n')
    assert load_scene(scene).fractures.file == (data_dir / "salt_cove_fractures.csv").resolve()


def test_example_scenes_load(repo_root, data_dir):
    scenes = sorted((repo_root / "examples" / "scenes").glob("*.toml"))
    assert {p.name for p in scenes} >= {"salt_cove.toml", "single_fracture.toml",
                                        "x_intersection.toml", "no_fractures.toml"}
    for p in scenes:
        s = load_scene(p)
        assert scene_from_dict(s.to_dict()) == s, p.name
    sc = load_scene(repo_root / "examples" / "scenes" / "salt_cove.toml")
    assert sc.domain.box == (0.0, -4000.0, 1000.0, -3000.0)
    assert sc.fractures.file.name == "salt_cove_fractures_vertical.csv"
    assert (sc.mesh.h_fracture, sc.mesh.h_far, sc.fractures.tolerance) == (1.0, 30.0, 1e-3)
    assert sc.effects == Effects()
    # the paper's runs measured the pore pressure from the top of the domain
    changed = {"loads.hydrostatic_datum": -3000.0}
    for key, value in DESIGN_DEFAULTS.items():
        assert get(sc, key) == changed.get(key, value), key


def test_packaged_demo_scene_matches_the_example(repo_root):
    packaged = repo_root / "src" / "refstate_dfm" / "scenes" / "salt_cove.toml"
    assert packaged.read_text() == (repo_root / "examples" / "scenes" / "salt_cove.toml").read_text()


# --------------------------------------------------------------------------------------------
# overrides
# --------------------------------------------------------------------------------------------
@pytest.mark.parametrize("text, expected", [
    ("mesh.h_fracture=2", ("mesh.h_fracture", 2)),
    ("fracture.friction = 0.3", ("fracture.friction", 0.3)),
    ("effects.flow=false", ("effects.flow", False)),
    ("boundary.flow=no_flow", ("boundary.flow", "no_flow")),
    ('boundary.flow="no_flow"', ("boundary.flow", "no_flow")),
    ("domain.box=[0, 0, 1, 1]", ("domain.box", [0, 0, 1, 1])),
    ("boundary.left.flow={pressure=1e6}", ("boundary.left.flow", {"pressure": 1e6})),
    ("fluid.viscosity=1e-3", ("fluid.viscosity", 1e-3)),
    ("initialization.schedule.fracture.friction=[0.0, 0.6]",
     ("initialization.schedule.fracture.friction", [0.0, 0.6])),
])
def test_parse_override(text, expected):
    assert parse_override(text) == expected


@pytest.mark.parametrize("text", ["mesh.h_fracture", "=2", "mesh.h_fracture=[1,", "a.b=x y"])
def test_parse_override_rejects(text):
    with pytest.raises(SceneError):
        parse_override(text)


def test_overrides_apply_before_validation():
    s = load_scene_text("[boundary]\nflow = \"pressure\"\n[boundary.top]\nflow = { pressure = 5.0 }",
                        overrides=parse_overrides(["boundary.flow=no_flow", "mesh.h_far=60",
                                                   "boundary.left.mechanics=rollers"]))
    assert s.mesh.h_far == 60.0
    assert s.boundary.flow == FlowBC("no_flow")
    assert s.boundary.right.flow == FlowBC("no_flow")  # default propagates to sides
    assert s.boundary.top.flow == FlowBC("pressure", 5.0)  # the side's own setting wins
    assert s.boundary.left.mechanics == MechanicsBC("rollers")


def test_override_schedule_and_fractures():
    s = load_scene_text('[fractures]\nfile = "missing.csv"', overrides={
        "fractures.segments": [[0.0, 0.0, 1.0, 1.0]], "domain.box": [-1, -1, 2, 2],
        "initialization.schedule.fracture.friction": [0.0, 0.6]})
    assert s.fractures.file is None and s.fractures.segments == ((0.0, 0.0, 1.0, 1.0),)
    assert s.initialization.schedule == {"fracture.friction": (0.0, 0.6)}


@pytest.mark.parametrize("overrides, needles", [
    ({"rock.porosity": 2.0}, ["rock.porosity", "override"]),
    ({"rock.porosty": 0.1}, ["rock.porosty", "did you mean 'porosity'"]),
    ({"rocks.porosity": 0.1}, ["rocks", "did you mean 'rock'"]),
    ({"porosity": 0.1}, ["porosity", "table.key"]),
    ({"mesh.h_fracture.x": 0.1}, ["mesh.h_fracture", "not a table"]),
    ({"boundary.left.flow": "nope"}, ["boundary.left.flow", "override"]),
])
def test_bad_overrides(overrides, needles):
    expect_error("[mesh]\nh_fracture = 1.0", *needles, overrides=overrides)


def test_replace_and_with_overrides(tmp_path):
    p = tmp_path / "s.toml"
    p.write_text("[boundary]\nmechanics = \"rollers\"\n")
    s = load_scene(p, overrides={"mesh.h_fracture": 2.0})
    assert s.mesh.h_fracture == 2.0
    t = s.replace(**{"boundary.mechanics": "fixed", "mesh.h_far": 45})
    assert t.boundary.bottom.mechanics == MechanicsBC("fixed") and t.mesh.h_far == 45.0
    assert t.mesh.h_fracture == 2.0 and t.path == s.path
    assert s.boundary.bottom.mechanics == MechanicsBC("rollers")  # the original is unchanged
    assert with_overrides(s, {"mesh.h_far": 45}).mesh == s.replace(**{"mesh.h_far": 45}).mesh
    with pytest.raises(SceneError, match="s.toml: rock.density"):
        s.replace(**{"rock.density": -1.0})
    # a scene built directly (no source tables) can be derived from too
    assert Scene().replace(**{"rock.density": 3000}).rock.density == 3000.0


# --------------------------------------------------------------------------------------------
# round trip, immutability
# --------------------------------------------------------------------------------------------
def test_to_dict_round_trip_and_json():
    s = load_scene_text(DESIGN_SCENE)
    d = s.to_dict()
    assert json.loads(json.dumps(d)) == d
    assert scene_from_dict(d) == s
    assert scene_from_dict(json.loads(json.dumps(d))).to_dict() == d
    assert d["boundary"]["left"] == {"mechanics": {"displacement": [0.0, 0.0]},
                                     "flow": {"pressure": 1.0e6}, "heat": "temperature"}
    assert d["initialization"]["schedule"] == {"fracture.friction": [0.0, 0.0, 0.0, 0.6]}
    assert d["simulation"]["injection"] == {"point": [480.0, -3500.0], "rate": 1.0e-3}
    assert "simulation" not in load_scene_text("").to_dict()
    assert load_scene_text("").to_dict()["effects"]["contact"] is False


def test_scene_is_frozen():
    s = load_scene_text("")
    with pytest.raises(dataclasses.FrozenInstanceError):
        s.mesh = None  # type: ignore[misc]
    with pytest.raises(dataclasses.FrozenInstanceError):
        s.rock.porosity = 0.5  # type: ignore[misc]
    with pytest.raises(dataclasses.FrozenInstanceError):
        s.boundary.left.flow = FlowBC("no_flow")  # type: ignore[misc]


# --------------------------------------------------------------------------------------------
# properties
# --------------------------------------------------------------------------------------------
@settings(max_examples=60, deadline=None)
@given(key=st.sampled_from(POSITIVE[:12]),
       value=st.floats(allow_nan=False, allow_infinity=False, min_value=-1e30, max_value=1e30))
def test_positive_keys_accept_exactly_positive_values(key, value):
    overrides = {key: value}
    if key == "mesh.h_fracture":
        overrides["mesh.h_far"] = max(value, 1.0)
    if key == "mesh.h_far":
        overrides["mesh.h_fracture"] = min(abs(value), 1.0) or 1e-300
    if value > 0:
        assert get(scene_from_dict({}, overrides=overrides), key) == value
    else:
        with pytest.raises(SceneError, match=key.replace(".", r"\.")):
            scene_from_dict({}, overrides=overrides)


@settings(max_examples=40, deadline=None)
@given(x=st.floats(allow_nan=False, allow_infinity=False, width=64))
def test_override_values_survive_text_parsing(x):
    key, value = parse_override(f"loads.hydrostatic_datum={x!r}")
    assert key == "loads.hydrostatic_datum" and math.isclose(float(value), x, rel_tol=0, abs_tol=0)


def test_flow_flux_and_heat_boundary_conditions():
    """`flow = { flux = u }` (inflow velocity) and the thermal `heat` conditions parse, round-trip and
    name the key when wrong."""
    from refstate_dfm.scene import HeatBC

    s = load_scene_text("[boundary]\nheat = \"insulated\"\n[boundary.left]\nflow = { flux = 2.5 }\n"
                        "heat = { temperature = 350.0 }\n[boundary.bottom]\nheat = { heat_flux = 0.08 }")
    assert s.boundary.left.flow == FlowBC("flux", 2.5)
    assert s.boundary.left.heat == HeatBC("temperature", 350.0)
    assert s.boundary.bottom.heat == HeatBC("heat_flux", 0.08)
    assert s.boundary.top.heat == HeatBC("insulated")
    assert scene_from_dict(s.to_dict()) == s
    for text, key in [("[boundary.left]\nflow = { fluxx = 1.0 }", "boundary.left.flow"),
                      ("[boundary.left]\nflow = { flux = \"fast\" }", "boundary.left.flow.flux"),
                      ("[boundary]\nheat = \"cold\"", "boundary.heat"),
                      ("[boundary.top]\nheat = { temperature = -4.0 }", "boundary.top.heat.temperature")]:
        with pytest.raises(SceneError) as err:
            load_scene_text(text)
        assert err.value.key == key, (text, err.value.key, str(err.value))
