"""refstate_dfm: consistent reference-state initialization of mixed-dimensional fractured
poromechanics models (DFM, cell-centred finite volumes), after Both & Berre.

Public entry points (DESIGN §7)::

    import refstate_dfm as rd
    scene = rd.load_scene("examples/scenes/salt_cove.toml", overrides={"mesh.h_fracture": 2.0})
    model = rd.build(scene)                 # mesh + grids + the operators the effects use
    init = model.initialize()               # InitResult: .reference (X0), .history, .converged
    res = model.run(init.reference)         # forward schedule from X0
    model.export(init.reference, "out/")    # VTU files

Extending the constitutive layer and the physics (DESIGN §5, §7)::

    rd.laws()                                              # registered laws per quantity
    rd.register_law("fracture.permeability", "mine", fn)   # the scene can then name it
    rd.check_law("fracture.permeability", "mine", a)       # FD check of its derivative
    rd.register_effect(MyEffect())                         # a new effect (docs/adding_an_effect.md)

Ensembles of reference states (the scene's ``[ensemble]`` table; Dask, ``pip install
'refstate-dfm[distributed]'``)::

    ens = rd.ensemble(scene, workers=2, out="ens/")   # EnsembleResult: .dataset (ensemble.nc), .failures
"""
from .constitutive import check_law, laws, register_law
from .constitutive.reference import ReferenceState
from .data import DataError, salt_cove
from .ensemble import EnsembleResult, ensemble
from .equations.effects import Coupling, Effect, register_effect
from .equations.effects import effects as effects  # noqa: PLC0414  (rd.effects(): the registry)
from .errors import InputError, NumericalError, RefstateError
from .initialization.fixed_point import InitResult
from .meshing import MeshReport, build_grid
from .model import Model, RunResult, build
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
    "Coupling",
    "EnsembleResult",
    "Effect",
    "InputError",
    "NumericalError",
    "RefstateError",
    "InitResult",
    "Model",
    "ReferenceState",
    "RunResult",
    "build",
    "MeshReport",
    "Scene",
    "SceneError",
    "build_grid",
    "check_law",
    "effects",
    "ensemble",
    "laws",
    "register_effect",
    "register_law",
    "check_effects",
    "load_scene",
    "load_scene_text",
    "parse_override",
    "salt_cove",
    "scene_from_dict",
    "with_overrides",
]
