"""The parameters of a model that a schedule may change between steps (the initializer's
homotopy, paper Remark 6), and the per-step data (sources, load factor, frozen contact branches)."""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from .contact import default_contact_constant

if TYPE_CHECKING:  # pragma: no cover
    from ..grids.mdgrid import MixedDimensionalGrid
    from ..scene import Scene

#: per-fracture parameters (scalars of ``[fracture]``) that groups and file columns may set;
#: the same names as the Parameters fields
PER_FRACTURE_KEYS = ("reference_aperture", "residual_aperture", "friction", "dilation_angle",
                     "permeability", "normal_permeability", "normal_stiffness")


@dataclass(frozen=True)
class Parameters:
    """Physical and numerical parameters that a schedule may change between steps."""

    # the per-fracture ones are floats or (Nfc,) arrays (``[[fracture.groups]]``, file columns)
    friction: float | np.ndarray
    dilation_angle: float | np.ndarray
    residual_aperture: float | np.ndarray
    normal_permeability: float | np.ndarray
    reference_aperture: float | np.ndarray
    biot_alpha: float
    porosity: float
    t_char: float
    c: float
    permeability: float | np.ndarray = 0.0  # fracture permeability of the "constant" law (m^2)
    normal_stiffness: float | np.ndarray = 1e11  # Barton-Bandis k_n0 (Pa/m)
    max_closure: float = 5e-4  # Barton-Bandis a_max (m)
    matrix_source: np.ndarray | None = None  # kg/s per matrix cell
    fracture_source: np.ndarray | None = None  # kg/s per fracture cell
    injection_temperature: float | None = None  # K of the injected mass (thermal; None: the cell's)
    #: a pseudo time step of the initializer (paper Algorithm 1): only the fixed point matters, so an
    #: effect whose transient is slow and irrelevant to it (heat) may take its steady balance
    pseudo_time: bool = False
    decouple_flow: bool = False  # first-guess step: mechanics sees p, the flow equations hold p
    held_pressure: dict | None = None  # pressures held when decoupled (default: the reference's)
    load_factor: float = 1.0  # scales the mechanical boundary data and body force (load ramping)
    #: the load factor of the previous time level (load ramping of the naive initializer); None: the
    #: previous state belongs to the reference's boundary data (fixed point, forward runs)
    load_factor_prev: float | None = None
    contact_branch: np.ndarray | None = None  # per fracture cell: -1 free, else forced 0/1/2 (cycling guard)

    @classmethod
    def from_scene(cls, scene: Scene, mdg: MixedDimensionalGrid | None = None) -> Parameters:
        """The scene's parameters; with the grid ``mdg``, the per-fracture keys set by a
        ``[[fracture.groups]]`` entry or a named column of the fracture file become per-fracture-
        cell arrays (see :func:`fracture_cell_values`)."""
        r, f, s = scene.rock, scene.fracture, scene.solver
        e = r.shear_modulus * (3 * r.lame_lambda + 2 * r.shear_modulus) / (r.lame_lambda + r.shear_modulus)
        box = scene.domain.box
        length = max(box[2] - box[0], box[3] - box[1])
        per_fracture = {key: getattr(f, key) for key in PER_FRACTURE_KEYS}
        if mdg is not None:
            per_fracture.update(fracture_cell_values(scene, mdg))
        porosity = r.porosity
        if mdg is not None and any(z.porosity is not None for z in r.zones):  # [[rock.zones]] porosity
            from .rock import rock_fields

            porosity = rock_fields(r, mdg.matrix.cell_centers).porosity
        return cls(biot_alpha=r.biot_alpha, porosity=porosity, t_char=s.characteristic_traction,
                   c=default_contact_constant(e, length, s.characteristic_traction, s.contact_constant_scale),
                   max_closure=f.max_closure, **per_fracture)


def fracture_segment_values(scene: Scene, num_segments: int | None = None) -> dict[str, np.ndarray]:
    """Per-input-segment values of the per-fracture keys that the fracture file's named columns
    or ``[[fracture.groups]]`` set: ``[fracture]``'s scalar, then the file's column (where not
    empty), then the groups in order (later ones win). Keys nothing sets are absent.

    Raises :class:`~refstate_dfm.scene.SceneError` naming the column, group or segment.
    """
    from ..meshing import scene_segment_columns, scene_segments
    from ..scene import Fracture, SceneError

    groups = scene.fracture.groups
    columns = scene_segment_columns(scene)
    if not groups and not columns:
        return {}
    segments = scene_segments(scene)[0]
    n = segments.shape[0] if num_segments is None else num_segments
    specs = {fl.name: fl.metadata["parse"] for fl in dataclasses.fields(Fracture) if fl.name in PER_FRACTURE_KEYS}
    out: dict[str, np.ndarray] = {}

    def column(key: str) -> np.ndarray:
        if key not in out:
            out[key] = np.full(n, float(getattr(scene.fracture, key)))
        return out[key]

    for name, values in columns.items():
        where = f"fractures.file column {name}"
        if name not in specs:
            raise SceneError(f"{where}: not a per-fracture key (allowed: {', '.join(PER_FRACTURE_KEYS)})",
                             key="fractures.file")
        arr = column(name)
        for i in np.flatnonzero(~np.isnan(values)):
            arr[i] = specs[name](float(values[i]), f"{where} (segment {i})")
    for g, group in enumerate(groups):
        where = f"fracture.groups[{g}]"
        if group.segments is not None:
            bad = [i for i in group.segments if i >= n]
            if bad:
                raise SceneError(f"{where}.segments: segment {bad[0]} does not exist (the network has {n} "
                                 f"input segments, 0..{n - 1})", key=f"{where}.segments")
        mask = group.selects(segments)
        if not mask.any():
            raise SceneError(f"{where}.box: {list(group.box or ())} contains no input segment "
                             f"(both endpoints inside)", key=f"{where}.box")
        for key, value in group.values.items():
            column(key)[mask] = value
    return out


def fracture_cell_values(scene: Scene, mdg: MixedDimensionalGrid) -> dict[str, np.ndarray]:
    """Per-fracture-cell arrays of the per-fracture keys set by file columns or groups (see
    :func:`fracture_segment_values`); each cell takes the value of the input segment it comes
    from (``mdg.fracture.segment``). Input segments merged by cleaning (collinear overlaps,
    duplicates) must have equal values, else a SceneError names both."""
    from ..scene import SceneError

    fr = mdg.fracture
    seg_values = fracture_segment_values(scene)
    if not seg_values or fr.num_cells == 0:
        return {}
    if fr.segment is None:
        raise SceneError("per-fracture values need the input segment of each fracture cell: build the grid "
                         "with refstate_dfm.meshing.build_grid (or rd.build(scene))", key="fracture.groups")
    merges = fr.segment_merges if fr.segment_merges is not None else np.zeros((0, 2), dtype=np.int64)
    for key, arr in seg_values.items():
        differ = np.flatnonzero(arr[merges[:, 0]] != arr[merges[:, 1]]) if merges.size else np.zeros(0, int)
        if differ.size:
            a, b = (int(v) for v in merges[differ[0]])
            raise SceneError(f"fracture.{key}: input segments {a} and {b} overlap and are merged by cleaning, "
                             f"but their {key} differs ({arr[a]:g} vs {arr[b]:g})", key=f"fracture.{key}")
    return {key: arr[fr.segment].copy() for key, arr in seg_values.items()}


