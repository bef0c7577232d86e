"""The small test scenes several test modules share (TOML text)."""
from __future__ import annotations

#: Two crossing fractures in a 100 m x 100 m block at 3 km depth (the initializer test scene).
TWO_FRACTURES = "[[30.0, -3060.0, 70.0, -3040.0], [50.0, -3072.0, 52.0, -3028.0]]"


def basin(extra: str = "", *, segments: str = TWO_FRACTURES, hf: float = 8.0, hfar: float = 25.0) -> str:
    """TOML of the 100 m block at 3 km depth (hydrostatic from its top) with ``segments`` and
    ``extra`` tables appended."""
    return f"""
[domain]
box = [0.0, -3100.0, 100.0, -3000.0]
[fractures]
segments = {segments}
[mesh]
h_fracture = {hf}
h_far = {hfar}
[loads]
hydrostatic_datum = -3000.0
{extra}
"""


def channel(segments: str, fracture: str = "", extra: str = "") -> str:
    """TOML of a 10 m x 2 m flow-only box (no gravity, incompressible) with nearly impermeable
    matrix and interfaces, p = 1 MPa on the left and 0 on the right, no flow elsewhere: the
    fractures ``segments`` carry the flow. ``fracture``: more [fracture] keys; ``extra``: tables."""
    return f"""
[domain]
box = [0.0, 0.0, 10.0, 2.0]
[fractures]
segments = {segments}
[mesh]
h_fracture = 0.5
h_far = 1.0
[effects]
mechanics = false
gravity = false
fluid_compressibility = false
[rock]
permeability = 1e-24
[fracture]
normal_permeability = 1e-24
residual_aperture = 1e-4
{fracture}
[loads]
hydrostatic = false
[boundary]
flow = "no_flow"
[boundary.left]
flow = {{ pressure = 1.0e6 }}
[boundary.right]
flow = {{ pressure = 0.0 }}
{extra}
"""


#: Two crossing fractures in a 10 m box under a compressive stress, mechanics only (the CLI's tiny scene).
TINY = """
[domain]
box = [0.0, 0.0, 10.0, 10.0]
[fractures]
segments = [[3.0, 3.0, 7.0, 6.0], [3.0, 6.0, 7.0, 3.0]]
[mesh]
h_fracture = 0.5
h_far = 2.0
[effects]
flow = false
gravity = false
[loads]
stress = [-1.0e6, -2.0e6, 0.0]
lithostatic = false
hydrostatic = false
"""
