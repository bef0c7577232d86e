"""The built-in effects, imported in registry order (the order of unknowns and equations)."""
from . import (
    contact,  # noqa: F401
    dilation,  # noqa: F401
    flow,  # noqa: F401
    fluid_compressibility,  # noqa: F401
    friction,  # noqa: F401
    gravity,  # noqa: F401
    mechanics,  # noqa: F401
    poromechanics,  # noqa: F401
    thermal,  # noqa: F401
    thermo_mechanics,  # noqa: F401
    wall_pressure,  # noqa: F401
)
