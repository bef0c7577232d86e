"""refstate_dfm: consistent reference-state initialization of mixed-dimensional fractured
poromechanics models (DFM, cell-centred finite volumes), after Both & Berre.

Public entry points (DESIGN §7)::

    import refstate_dfm as rd
    scene = rd.load_scene("examples/scenes/salt_cove.toml", overrides={"mesh.h_fracture": 2.0})
    mdg, report = rd.build_grid(scene)      # clean network -> gmsh mesh -> split grid
"""
from .data import DataError, salt_cove
from .meshing import MeshReport, build_grid
from .scene import (
    Scene,
    SceneError,
    check_effects,
    load_scene,
    load_scene_text,
    parse_override,
    scene_from_dict,
    with_overrides,
)

__version__ = "0.1.0"

__all__ = [
    "__version__",
    "DataError",
    "MeshReport",
    "Scene",
    "SceneError",
    "build_grid",
    "check_effects",
    "load_scene",
    "load_scene_text",
    "parse_override",
    "salt_cove",
    "scene_from_dict",
    "with_overrides",
]
