"""Accuracy presets ``fast | balanced | accurate`` (``[mesh] preset`` or ``--preset NAME``).

A preset is a set of dotted scene overrides: the two mesh sizes, *relative to the domain size*
L = max(width, height) of ``domain.box`` (so that they carry over to other domains), the tip
grading (``mesh.tip_refinement``) and the Newton and initializer tolerances. The values were
picked from the measured accuracy–cost front of the Salt Cove study (``refstate-dfm study
accuracy``, docs/accuracy_cost.md); on Salt Cove (L = 1000 m) they are

=========  ==========  =====  ==============  ================  ====================
preset     h_fracture  h_far  tip_refinement  newton_tolerance  initializer tolerance
=========  ==========  =====  ==============  ================  ====================
fast       4 m         100 m  0.5             1e-8              1e-6
balanced   1 m         30 m   0.3             1e-10             1e-8
accurate   0.5 m       30 m   0.3             1e-10             1e-8
=========  ==========  =====  ==============  ================  ====================

Measured there (docs/accuracy_cost.md, the study run of 2026-12-17): ``fast`` is the cheapest
run of the sweep (0.10 of ``accurate``'s time) with 2.0–2.7x ``accurate``'s contact-traction and
aperture errors and 10–14x its u0 and pressure errors; ``balanced`` takes 0.39 of ``accurate``'s
time for 1.2–2.8x its errors. Tips graded to 0.3 h_fracture beat the default grading (0.5) at
1 m and 0.5 m in every error for about the same time (+2 % cells), and h_far 50 m instead of
30 m no longer saves time. A Newton tolerance of 1e-4 misses the response to an injection (no
Newton iteration in the forward run); 1e-6 raised the pressure-change error 1.3x at 2 m, hence
1e-8 for ``fast``; tighter than 1e-10 only costs time. The initializer tolerance (1e-4 … 1e-10)
changed neither the iterations nor the errors.

Precedence: in a scene file, keys set explicitly next to ``[mesh] preset`` win over the preset;
a preset given as an override (``--preset NAME``, i.e. ``mesh.preset`` in the overrides) replaces
the file's values, and the other overrides (``--set``) win over it.
"""
from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

__all__ = ["PRESETS", "RELATIVE", "ABSOLUTE", "preset_overrides", "apply_preset"]

#: mesh sizes as fractions of L = max(domain width, height)
RELATIVE: dict[str, dict[str, float]] = {
    "fast": {"mesh.h_fracture": 4e-3, "mesh.h_far": 0.1},
    "balanced": {"mesh.h_fracture": 1e-3, "mesh.h_far": 0.03},
    "accurate": {"mesh.h_fracture": 5e-4, "mesh.h_far": 0.03},
}
#: absolute (dimensionless) settings
ABSOLUTE: dict[str, dict[str, float]] = {
    "fast": {"mesh.tip_refinement": 0.5, "solver.newton_tolerance": 1e-8, "initialization.tolerance": 1e-6},
    "balanced": {"mesh.tip_refinement": 0.3, "solver.newton_tolerance": 1e-10, "initialization.tolerance": 1e-8},
    "accurate": {"mesh.tip_refinement": 0.3, "solver.newton_tolerance": 1e-10, "initialization.tolerance": 1e-8},
}
PRESETS: tuple[str, ...] = tuple(RELATIVE)

#: the default domain box of a scene (Salt Cove's), used when a scene gives none
_DEFAULT_BOX = (0.0, -4000.0, 1000.0, -3000.0)


def preset_overrides(name: str, box: Sequence[float] = _DEFAULT_BOX) -> dict[str, float]:
    """The dotted scene overrides of preset ``name`` for a domain ``box = (xmin, ymin, xmax, ymax)``.

    Raises ``KeyError`` for an unknown name (scene loading turns it into a ``SceneError`` naming
    ``mesh.preset``).
    """
    if name not in RELATIVE:
        raise KeyError(f"unknown preset {name!r}; expected one of {', '.join(PRESETS)}")
    length = max(float(box[2]) - float(box[0]), float(box[3]) - float(box[1]))
    out = {k: round(v * length, 12) for k, v in RELATIVE[name].items()}
    out.update(ABSOLUTE[name])
    return out


def _get(raw: Mapping[str, Any], dotted: str) -> tuple[bool, Any]:
    node: Any = raw
    for part in dotted.split("."):
        if not isinstance(node, Mapping) or part not in node:
            return False, None
        node = node[part]
    return True, node


def _box(raw: Mapping[str, Any]) -> tuple[float, ...] | None:
    found, box = _get(raw, "domain.box")
    if not found:
        return _DEFAULT_BOX
    ok = (isinstance(box, (list, tuple)) and len(box) == 4
          and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in box))
    if not ok or box[2] <= box[0] or box[3] <= box[1]:
        return None  # invalid: the domain parser reports it
    return tuple(float(v) for v in box)


def apply_preset(merged: Mapping[str, Any], source: Mapping[str, Any],
                 overrides: Mapping[str, Any]) -> dict[str, Any]:
    """Fill in the preset named by ``mesh.preset`` of ``merged`` (the scene tables with the
    overrides applied) for every key not set explicitly.

    Explicit keys are the ``overrides``; when the preset itself comes from the file (not from
    ``overrides``), also every key present in the file's tables ``source``. An unknown or
    mistyped name is left for the scene parser to report (``mesh.preset``).
    """
    out = {k: (dict(v) if isinstance(v, Mapping) else v) for k, v in merged.items()}
    found, name = _get(merged, "mesh.preset")
    if not found or not isinstance(name, str) or name not in RELATIVE:
        return out
    box = _box(merged)
    if box is None:
        return out
    from_file = "mesh.preset" not in overrides
    for key, value in preset_overrides(name, box).items():
        if key in overrides or (from_file and _get(source, key)[0]):
            continue
        table, leaf = key.split(".")
        node = out.setdefault(table, {})
        if isinstance(node, dict):
            node[leaf] = value
    return out
