"""Triangle meshes of the box with the fracture network embedded (gmsh Python API, geo kernel).

Geometry: the box corners and every network point on the box boundary split the box sides into
boundary curves; every network edge is a gmsh line, embedded in the surface (a network edge on
the box boundary, which cleaning removes, would be used as that boundary curve instead).
Size: one Distance field per group of fracture curves of similar length (sampling about
``2 * length / h_fracture`` points per curve), each through a Threshold field (``SizeMin =
h_fracture`` up to ``DistMin = h_fracture``, then growing linearly with distance at the rate
``size_gradient`` (default 0.25) to ``SizeMax = h_far``, reached at ``DistMax = h_fracture +
(h_far - h_fracture) / size_gradient``, i.e. 117 m for 1 m / 30 m), combined by a Min field;
``Mesh.MeshSizeMax = h_far``; sizes from points, boundaries and curvature are switched off.
Graded refinement (optional), a radical grading towards the points where the solution is
singular: ``tip_refinement = r`` sets the size at distance ``d`` from a fracture tip (a network
point of degree 1 inside the box) to ``h_fracture * max(r, sqrt(d / R))`` for ``d < R``, where
``R`` = :data:`GRADING_RADIUS` (0.25) times the shortest network edge at that point (half the
half-length of a straight crack); ``intersection_refinement`` does the same at intersections
(network points of degree >= 3). The grading region is fixed in physical size (it does not
shrink with ``h_fracture``), so the size next to the point falls like ``h_fracture^2 / R`` down
to ``r * h_fracture``. gmsh fields (a MathEval of a point Distance field per factor-2 class of
``R``, cut off at ``R``, :func:`_grading_fields`), combined with the others by the Min field. With
grading on, ``Mesh.LcIntegrationPrecision`` (the relative accuracy of gmsh's adaptive integration
of 1/size along the curves, default 1e-9) is 1e-3: at 1e-9 the kinks of the graded size made the
1D meshing cost 5-100x the ungraded one (Salt Cove at 1 m: 5.0 s of 5.7 s with tip and
intersection grading at 0.05; 0.33 s at 1e-3; docs/accuracy_cost.md). Without grading it stays
gmsh's 1e-9 (the Salt Cove and crack meshes measured were the same bit for bit at 1e-3).
``size_at(points) -> sizes`` is a user size field (vectorized over an ``(n, 2)`` array, sizes
in m), evaluated through
``gmsh.model.mesh.setSizeCallback`` (deterministic: a pure function of the point), combined by
min and clipped to ``[1e-6 * h_fracture, h_far]``.
The mesh is read back from the API and checked by :func:`verify_mesh` before it is returned.

Node numbering: nodes ``0 .. network.num_points - 1`` are the network points (same order, same
coordinates), then the box corners that are not network points (counter-clockwise from
(xmin, ymin)), then all other nodes in gmsh tag order. Triangles are counter-clockwise.
"""
from __future__ import annotations

import math
import os
import sys
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..errors import InputError
from .cleanup import Network
from .network import box_array

__all__ = ["TriMesh", "MeshError", "mesh_network", "verify_mesh", "ALGORITHMS", "network_tips",
           "network_intersections"]

#: gmsh ``Mesh.Algorithm`` codes for triangle meshing.
ALGORITHMS: dict[str, int] = {
    "meshadapt": 1,
    "automatic": 2,
    "delaunay": 5,
    "frontal-delaunay": 6,
    "bamg": 7,
}

#: the radius of the graded refinement around a tip or intersection, as a fraction of the
#: shortest network edge at that point
GRADING_RADIUS = 0.25

#: gmsh ``Mesh.LcIntegrationPrecision`` when graded refinement is on (module docstring)
GRADED_INTEGRATION_PRECISION = 1e-3

_ZERO_AREA = 1e-12  # a triangle is degenerate when 2*area < this * (longest edge)^2


class MeshError(InputError, RuntimeError):
    """Meshing failed, or a mesh does not conform to its fracture network.

    An input error: what gmsh cannot mesh, or meshes wrongly, is a geometry that has to change
    (sizes, a network too fine for its tolerance), so the command line exits with code 2. It is
    also a ``RuntimeError``, as it was before :mod:`refstate_dfm.errors` existed."""


@dataclass(frozen=True, eq=False)
class TriMesh:
    """A conforming triangle mesh with fracture edges (arrays read-only).

    ``fracture_edges[k] = (i, j)`` is a mesh edge on a fracture, oriented along its polyline
    ``fracture_polyline[k]``; ``fracture_network_edge[k]`` is the network edge it lies on
    (``-1`` if unknown). Fracture edges are sorted by network edge, then along it.
    """

    points: np.ndarray
    triangles: np.ndarray
    fracture_edges: np.ndarray
    fracture_polyline: np.ndarray
    fracture_network_edge: np.ndarray | None = None

    def __post_init__(self) -> None:
        fe = np.array(self.fracture_edges, dtype=np.int64).reshape(-1, 2)
        ne = self.fracture_network_edge
        arrays = {
            "points": np.array(self.points, dtype=float).reshape(-1, 2),
            "triangles": np.array(self.triangles, dtype=np.int64).reshape(-1, 3),
            "fracture_edges": fe,
            "fracture_polyline": np.array(self.fracture_polyline, dtype=np.int64).reshape(-1),
            "fracture_network_edge": (
                np.full(fe.shape[0], -1, dtype=np.int64) if ne is None
                else np.array(ne, dtype=np.int64).reshape(-1)
            ),
        }
        for name, arr in arrays.items():
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)

    @property
    def num_nodes(self) -> int:
        return int(self.points.shape[0])

    @property
    def num_triangles(self) -> int:
        return int(self.triangles.shape[0])

    @property
    def num_fracture_edges(self) -> int:
        return int(self.fracture_edges.shape[0])

    def triangle_areas(self) -> np.ndarray:
        """Signed areas (positive for counter-clockwise triangles)."""
        p = self.points[self.triangles]
        e1, e2 = p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]
        return 0.5 * (e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0])


# --------------------------------------------------------------------------------------------
# Verification
# --------------------------------------------------------------------------------------------
def _triangle_angles_deg(points: np.ndarray, tri: np.ndarray) -> np.ndarray:
    p = points[tri]
    out = np.empty(tri.shape)
    for k in range(3):
        u = p[:, (k + 1) % 3] - p[:, k]
        v = p[:, (k + 2) % 3] - p[:, k]
        cross = u[:, 0] * v[:, 1] - u[:, 1] * v[:, 0]
        out[:, k] = np.degrees(np.arctan2(np.abs(cross), np.einsum("ij,ij->i", u, v)))
    return out


def verify_mesh(trimesh: TriMesh) -> dict[str, float | int]:
    """Check a :class:`TriMesh`; raise :class:`MeshError` naming the first bad element or edge.

    Checks: indices in range; every node used by a triangle; no zero-area or inverted
    (clockwise) triangle; every triangle edge shared by at most two triangles and the mesh a
    topological disk (Euler characteristic V - E + F = 1); every fracture edge a triangle edge
    of exactly two triangles (one if it lies on the outer boundary); fracture edges not
    degenerate, not repeated, with one polyline id each, and chained consistently along their
    polyline (no node left twice or entered twice). Returns statistics.
    """
    P, T = trimesh.points, trimesh.triangles
    fe, fp = trimesh.fracture_edges, trimesh.fracture_polyline
    nn, nt = P.shape[0], T.shape[0]
    if nt == 0:
        raise MeshError("mesh has no triangles")
    if not np.all(np.isfinite(P)):
        raise MeshError(f"node {int(np.flatnonzero(~np.isfinite(P).all(1))[0])} has a non-finite coordinate")
    if T.min() < 0 or T.max() >= nn:
        k = int(np.flatnonzero((T < 0).any(1) | (T >= nn).any(1))[0])
        raise MeshError(f"triangle {k} {T[k].tolist()} refers to a node that does not exist")
    used = np.zeros(nn, dtype=bool)
    used[T.ravel()] = True
    if not used.all():
        k = int(np.flatnonzero(~used)[0])
        raise MeshError(f"node {k} {P[k].tolist()} belongs to no triangle")
    rep = (T[:, 0] == T[:, 1]) | (T[:, 1] == T[:, 2]) | (T[:, 0] == T[:, 2])
    if rep.any():
        k = int(np.flatnonzero(rep)[0])
        raise MeshError(f"triangle {k} {T[k].tolist()} repeats a node (zero area)")
    area2 = 2.0 * trimesh.triangle_areas()
    p = P[T]
    longest2 = np.max([np.sum((p[:, (k + 1) % 3] - p[:, k]) ** 2, axis=1) for k in range(3)], axis=0)
    bad = area2 <= _ZERO_AREA * longest2
    if bad.any():
        k = int(np.flatnonzero(bad)[0])
        what = "is inverted (clockwise)" if area2[k] < -_ZERO_AREA * longest2[k] else "has zero area"
        raise MeshError(f"triangle {k} {T[k].tolist()} {what}: signed area {area2[k] / 2:.3g}")

    # triangle edges and their multiplicities
    te = np.sort(np.concatenate([T[:, [0, 1]], T[:, [1, 2]], T[:, [2, 0]]]), axis=1)
    keys, counts = np.unique(te[:, 0] * nn + te[:, 1], return_counts=True)
    if counts.max() > 2:
        k = int(np.argmax(counts))
        raise MeshError(
            f"mesh edge {int(keys[k] // nn)}-{int(keys[k] % nn)} is shared by {counts[k]} triangles"
        )
    euler = nn - keys.size + nt
    if euler != 1:
        raise MeshError(f"mesh is not a single disk: Euler characteristic V - E + F = {euler} != 1")

    # fracture edges
    nf = fe.shape[0]
    if fp.shape[0] != nf or trimesh.fracture_network_edge.shape[0] != nf:
        raise MeshError(f"{nf} fracture edges but {fp.shape[0]} polyline ids")
    if nf:
        if fe.min() < 0 or fe.max() >= nn:
            k = int(np.flatnonzero((fe < 0).any(1) | (fe >= nn).any(1))[0])
            raise MeshError(f"fracture edge {k} {fe[k].tolist()} refers to a node that does not exist")
        if np.any(fe[:, 0] == fe[:, 1]):
            k = int(np.flatnonzero(fe[:, 0] == fe[:, 1])[0])
            raise MeshError(f"fracture edge {k} {fe[k].tolist()} has a single node")
        fkey = np.sort(fe, axis=1)
        fkey = fkey[:, 0] * nn + fkey[:, 1]
        uniq, first, fcount = np.unique(fkey, return_index=True, return_counts=True)
        if fcount.max() > 1:
            k = int(np.flatnonzero(fkey == uniq[np.argmax(fcount)])[1])
            raise MeshError(f"fracture edge {k} {fe[k].tolist()} repeats fracture edge "
                            f"{int(first[np.argmax(fcount)])}")
        pos = np.searchsorted(keys, fkey)
        pos = np.minimum(pos, keys.size - 1)
        mult = np.where(keys[pos] == fkey, counts[pos], 0)
        if np.any(mult == 0):
            k = int(np.flatnonzero(mult == 0)[0])
            raise MeshError(
                f"fracture edge {k} {fe[k].tolist()} (polyline {int(fp[k])}) is not an edge of any triangle"
            )
        for end, word in ((0, "leaves"), (1, "enters")):
            key2 = fp * nn + fe[:, end]
            u2, c2 = np.unique(key2, return_counts=True)
            if c2.max() > 1:
                k = int(u2[np.argmax(c2)])
                raise MeshError(
                    f"polyline {k // nn} {word} node {k % nn} along {c2.max()} fracture edges "
                    "(inconsistent orientation or branching)"
                )
        boundary_fracture = int(np.sum(mult == 1))
        lengths = np.hypot(*(P[fe[:, 1]] - P[fe[:, 0]]).T)
    else:
        boundary_fracture = 0
        lengths = np.zeros(0)
    angles = _triangle_angles_deg(P, T)
    return {
        "num_nodes": int(nn),
        "num_triangles": int(nt),
        "num_fracture_edges": int(nf),
        "num_boundary_fracture_edges": boundary_fracture,
        "min_angle_deg": float(angles.min()),
        "max_angle_deg": float(angles.max()),
        "min_area": float(area2.min() / 2),
        "total_area": float(area2.sum() / 2),
        "min_fracture_edge_length": float(lengths.min()) if nf else None,
        "max_fracture_edge_length": float(lengths.max()) if nf else None,
    }


# --------------------------------------------------------------------------------------------
# gmsh session
# --------------------------------------------------------------------------------------------
@contextmanager
def _gmsh_session(quiet: bool) -> Iterator[Any]:
    """A gmsh model of our own; gmsh is finalized afterwards if we initialized it."""
    import gmsh

    own = not gmsh.isInitialized()
    saved_fd = None
    if own:
        if quiet:  # nothing may reach stdout, not even during initialize
            sys.stdout.flush()
            saved_fd = os.dup(1)
            devnull = os.open(os.devnull, os.O_WRONLY)
            os.dup2(devnull, 1)
            os.close(devnull)
        try:
            gmsh.initialize(readConfigFiles=False, interruptible=False)
        finally:
            if saved_fd is not None:
                os.dup2(saved_fd, 1)
                os.close(saved_fd)
    saved = {}
    try:
        for name in ("General.Terminal", "General.Verbosity") if quiet else ():
            saved[name] = gmsh.option.getNumber(name)
            gmsh.option.setNumber(name, 0)
        gmsh.model.add(f"refstate_dfm_{id(saved):x}")
        yield gmsh
    finally:
        try:
            if own:
                gmsh.finalize()
            else:
                gmsh.model.remove()
                for name, value in saved.items():
                    gmsh.option.setNumber(name, value)
        except Exception:  # pragma: no cover - cleanup must not hide the original error
            pass


# --------------------------------------------------------------------------------------------
# Meshing
# --------------------------------------------------------------------------------------------
def _boundary_chain(points: np.ndarray, box: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Closed counter-clockwise chain of boundary vertices.

    Returns ``coords (m, 2)`` and ``ids (m,)`` (network point index, or -1 for a box corner).
    """
    xmin, ymin, xmax, ymax = box
    on = ((points[:, 0] == xmin) | (points[:, 0] == xmax)) & (points[:, 1] >= ymin) & (points[:, 1] <= ymax)
    on |= ((points[:, 1] == ymin) | (points[:, 1] == ymax)) & (points[:, 0] >= xmin) & (points[:, 0] <= xmax)
    idx = np.flatnonzero(on)
    corners = np.array([[xmin, ymin], [xmax, ymin], [xmax, ymax], [xmin, ymax]])
    is_corner = np.array([np.any(np.all(points[idx] == c, axis=1)) for c in corners], dtype=bool)
    coords = np.concatenate([points[idx], corners[~is_corner]])
    ids = np.concatenate([idx, np.full(int((~is_corner).sum()), -1)])
    # position along the perimeter, counter-clockwise from (xmin, ymin)
    w, h = xmax - xmin, ymax - ymin
    x, y = coords[:, 0], coords[:, 1]
    s = np.select(
        [y == ymin, x == xmax, y == ymax],
        [x - xmin, w + (y - ymin), w + h + (xmax - x)],
        2 * w + h + (ymax - y),
    )
    order = np.argsort(s, kind="stable")
    return coords[order], ids[order]


def network_tips(network: Network, box: object) -> np.ndarray:
    """Indices of the fracture tips: network points of degree 1 not on the box boundary."""
    bx = box_array(box)
    P, E = network.points, network.edges
    deg = np.bincount(E.ravel(), minlength=P.shape[0]) if E.size else np.zeros(P.shape[0], dtype=int)
    on = (np.isclose(P[:, 0], bx[0]) | np.isclose(P[:, 0], bx[2]) | np.isclose(P[:, 1], bx[1])
          | np.isclose(P[:, 1], bx[3]))
    return np.flatnonzero((deg == 1) & ~on)


def network_intersections(network: Network) -> np.ndarray:
    """Indices of the fracture intersections: network points of degree >= 3."""
    E = network.edges
    deg = np.bincount(E.ravel(), minlength=network.points.shape[0]) if E.size else np.zeros(0, dtype=int)
    return np.flatnonzero(deg >= 3)


def _grading(network: Network, idx: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(point indices, R)`` of the radical grading around the network points ``idx``: R =
    :data:`GRADING_RADIUS` x the shortest network edge at the point."""
    P, E = network.points, network.edges
    elen = np.hypot(*(P[E[:, 1]] - P[E[:, 0]]).T)
    shortest = np.full(P.shape[0], np.inf)
    np.minimum.at(shortest, E[:, 0], elen)
    np.minimum.at(shortest, E[:, 1], elen)
    return idx, GRADING_RADIUS * shortest[idx]


def _grading_fields(gmsh: Any, idx: np.ndarray, radius: np.ndarray, ratio: float, h: float) -> list[int]:
    """gmsh fields of the radical grading ``h * max(ratio, sqrt(d / R))`` (d < R) around the
    network points ``idx`` (gmsh point tags ``idx + 1``), one group per factor-2 class of R (the
    class's smallest R): a MathEval of the point Distance field, cut off beyond R by the Max
    with a Threshold that has no size there."""
    field = gmsh.model.mesh.field
    out = []
    cls = np.floor(np.log2(radius)).astype(int)
    for c in np.unique(cls):
        R = float(radius[cls == c].min())
        dist = field.add("Distance")
        field.setNumbers(dist, "PointsList", [int(t) + 1 for t in idx[cls == c]])
        graded = field.add("MathEval")
        field.setString(graded, "F", f"{h!r} * Max({ratio!r}, Sqrt(F{dist} / {R!r}))")
        cut = field.add("Threshold")  # tiny for d <= R, gmsh's "no size" beyond
        field.setNumber(cut, "InField", dist)
        field.setNumber(cut, "DistMin", R)
        field.setNumber(cut, "SizeMin", 1e-300)
        field.setNumber(cut, "DistMax", R * (1.0 + 1e-9))
        field.setNumber(cut, "SizeMax", 1e-300)
        field.setNumber(cut, "StopAtDistMax", 1)
        mx = field.add("Max")
        field.setNumbers(mx, "FieldsList", [graded, cut])
        out.append(mx)
    return out


def _size_callback(size_at: Callable[[np.ndarray], np.ndarray], lo: float, hi: float):
    """gmsh size callback: min(gmsh's size, size_at(x, y)), clipped to [lo, hi]. Errors of
    ``size_at`` are kept in ``callback.errors`` (none may cross gmsh's C callback)."""
    errors: list[str] = []

    def callback(dim, tag, x, y, z, lc):
        size = float(lc)
        try:
            val = float(np.asarray(size_at(np.array([[x, y]], dtype=float)), dtype=float).reshape(-1)[0])
        except Exception as err:
            val, msg = float("nan"), f"size_at failed at ({x}, {y}): {err!r}"
        else:
            msg = f"size_at returned {val} at ({x}, {y}); sizes must be positive and finite"
        if not (math.isfinite(val) and val > 0.0):
            if not errors:
                errors.append(msg)
        else:
            size = min(size, val)
        return min(max(size, lo), hi)

    callback.errors = errors  # type: ignore[attr-defined]
    return callback


def _fracture_size_fields(gmsh: Any, curves: np.ndarray, lengths: np.ndarray, h_fracture: float,
                          h_far: float, dist_max: float, extra: Sequence[int] = ()) -> None:
    """Distance + Threshold per length class of curves and the fields ``extra``, combined by
    Min; background field."""
    field = gmsh.model.mesh.field
    sampling = np.maximum(np.ceil(2.0 * lengths / h_fracture), 2.0) + 1
    cls = np.ceil(np.log2(sampling)).astype(int)
    thresholds = []
    for c in np.unique(cls):
        dist = field.add("Distance")
        field.setNumbers(dist, "CurvesList", [int(t) for t in curves[cls == c]])
        field.setNumber(dist, "Sampling", float(2 ** int(c)))
        thr = field.add("Threshold")
        field.setNumber(thr, "InField", dist)
        field.setNumber(thr, "SizeMin", h_fracture)
        field.setNumber(thr, "SizeMax", h_far)
        field.setNumber(thr, "DistMin", h_fracture)
        field.setNumber(thr, "DistMax", max(dist_max, 1.5 * h_fracture))
        thresholds.append(thr)
    thresholds += list(extra)
    if len(thresholds) == 1:
        field.setAsBackgroundMesh(thresholds[0])
    else:
        mn = field.add("Min")
        field.setNumbers(mn, "FieldsList", thresholds)
        field.setAsBackgroundMesh(mn)


def mesh_network(
    network: Network,
    box: object,
    h_fracture: float,
    h_far: float,
    *,
    quiet: bool = True,
    algorithm: str | int = "frontal-delaunay",
    size_gradient: float = 0.25,
    tip_refinement: float | None = None,
    intersection_refinement: float | None = None,
    size_at: Callable[[np.ndarray], np.ndarray] | None = None,
) -> TriMesh:
    """Mesh ``box`` with the cleaned ``network`` embedded; return a verified :class:`TriMesh`.

    ``h_fracture`` is the size along and near fractures (up to a distance ``h_fracture``),
    ``h_far`` far from them; in between the size grows by ``size_gradient`` per unit distance.
    ``tip_refinement`` / ``intersection_refinement`` (ratios in (0, 1], None or 1: off): the
    radical grading towards fracture tips / intersections of the module docstring, size
    ``h_fracture * max(r, sqrt(d / R))`` (off here by default; the library's default is the
    scene's ``[mesh]``, tips 0.5, which :func:`refstate_dfm.meshing.build_grid` passes).
    ``size_at(points (n, 2)) -> (n,)`` is an extra
    size field in m (combined by min; must be a deterministic function of the point).
    ``algorithm`` is a name in :data:`ALGORITHMS` or a gmsh ``Mesh.Algorithm`` code. ``quiet``
    keeps gmsh silent.
    Raises :class:`MeshError` if the input is invalid, gmsh fails or the mesh does not verify.
    """
    bx = box_array(box)
    h_fracture, h_far = float(h_fracture), float(h_far)
    if not (h_fracture > 0 and h_far > 0 and math.isfinite(h_fracture) and math.isfinite(h_far)):
        raise MeshError(f"mesh sizes must be positive, got h_fracture={h_fracture}, h_far={h_far}")
    if h_far < h_fracture:
        raise MeshError(f"h_far ({h_far}) must not be smaller than h_fracture ({h_fracture})")
    if not (size_gradient > 0 and math.isfinite(size_gradient)):
        raise MeshError(f"size_gradient must be positive, got {size_gradient}")
    for name, val in (("tip_refinement", tip_refinement), ("intersection_refinement", intersection_refinement)):
        if val is not None and not (0.0 < float(val) <= 1.0):
            raise MeshError(f"{name} must be in (0, 1] (a fraction of h_fracture), got {val}")
    if size_at is not None and not callable(size_at):
        raise MeshError(f"size_at must be a callable points (n, 2) -> sizes (n,), got {type(size_at).__name__}")
    if isinstance(algorithm, str):
        if algorithm.lower() not in ALGORITHMS:
            raise MeshError(f"unknown algorithm {algorithm!r}; choose from {sorted(ALGORITHMS)}")
        algo = ALGORITHMS[algorithm.lower()]
    else:
        algo = int(algorithm)
        if algo not in ALGORITHMS.values():
            raise MeshError(f"unsupported gmsh Mesh.Algorithm {algo}; choose from {sorted(ALGORITHMS.values())}")
    P, E = network.points, network.edges
    npnt, nedge = P.shape[0], E.shape[0]
    if npnt and (np.any(P < bx[:2]) or np.any(P > bx[2:])):
        k = int(np.flatnonzero(np.any((P < bx[:2]) | (P > bx[2:]), axis=1))[0])
        raise MeshError(f"network point {k} {P[k].tolist()} lies outside the box {bx.tolist()}")

    chain_xy, chain_id = _boundary_chain(P, bx)
    try:
        with _gmsh_session(quiet) as gmsh:
            geo = gmsh.model.geo
            # points: network points get tags 1..Np, extra corners after
            for k in range(npnt):
                geo.addPoint(float(P[k, 0]), float(P[k, 1]), 0.0, tag=k + 1)
            corner_tags = []
            chain_tags = np.empty(chain_id.size, dtype=np.int64)
            for k, (xy, pid) in enumerate(zip(chain_xy, chain_id)):
                if pid >= 0:
                    chain_tags[k] = pid + 1
                else:
                    chain_tags[k] = geo.addPoint(float(xy[0]), float(xy[1]), 0.0)
                    corner_tags.append(int(chain_tags[k]))
            # fracture lines: network edge i -> line tag i + 1, from its first to its second point
            for i in range(nedge):
                geo.addLine(int(E[i, 0]) + 1, int(E[i, 1]) + 1, tag=i + 1)
            edge_key = {(int(a), int(b)): i for i, (a, b) in enumerate(E)}
            loop, on_boundary = [], np.zeros(nedge, dtype=bool)
            m = chain_tags.size
            for k in range(m):
                a, b = int(chain_tags[k]), int(chain_tags[(k + 1) % m])
                pa, pb = a - 1, b - 1
                if (pa, pb) in edge_key:
                    loop.append(edge_key[(pa, pb)] + 1)
                    on_boundary[edge_key[(pa, pb)]] = True
                elif (pb, pa) in edge_key:
                    loop.append(-(edge_key[(pb, pa)] + 1))
                    on_boundary[edge_key[(pb, pa)]] = True
                else:
                    loop.append(geo.addLine(a, b))
            surf = geo.addPlaneSurface([geo.addCurveLoop(loop)])
            geo.synchronize()
            inner = np.flatnonzero(~on_boundary) + 1
            if inner.size:
                gmsh.model.mesh.embed(1, [int(t) for t in inner], 2, surf)
            opt = gmsh.option.setNumber
            opt("Mesh.MeshSizeFromPoints", 0)
            opt("Mesh.MeshSizeExtendFromBoundary", 0)
            opt("Mesh.MeshSizeFromCurvature", 0)
            opt("Mesh.MeshSizeMax", h_far)
            opt("Mesh.Algorithm", algo)
            opt("Mesh.ElementOrder", 1)
            opt("Mesh.RecombineAll", 0)
            if nedge:
                d = P[E[:, 1]] - P[E[:, 0]]
                extra = []
                for ratio, idx in ((tip_refinement, network_tips(network, bx)),
                                   (intersection_refinement, network_intersections(network))):
                    if ratio is not None and float(ratio) < 1.0 and idx.size:
                        extra += _grading_fields(gmsh, *_grading(network, idx), float(ratio), h_fracture)
                # module docstring: the 1D integration of the graded size (else gmsh's default)
                opt("Mesh.LcIntegrationPrecision", GRADED_INTEGRATION_PRECISION if extra else 1e-9)
                _fracture_size_fields(gmsh, np.arange(1, nedge + 1), np.hypot(d[:, 0], d[:, 1]),
                                      h_fracture, h_far, h_fracture + (h_far - h_fracture) / size_gradient,
                                      extra)
            callback = None
            if size_at is not None:
                callback = _size_callback(size_at, 1e-6 * h_fracture, h_far)
                gmsh.model.mesh.setSizeCallback(callback)
            gmsh.model.mesh.generate(2)
            if callback is not None:
                gmsh.model.mesh.removeSizeCallback()
                if callback.errors:
                    raise MeshError(callback.errors[0])
            ntags, ncoord, _ = gmsh.model.mesh.getNodes()
            ncoord = np.asarray(ncoord).reshape(-1, 3)[:, :2]
            ttypes, _, tnodes = gmsh.model.mesh.getElements(2, surf)
            if list(ttypes) != [2]:
                raise MeshError(f"gmsh produced 2D element types {list(ttypes)}, expected triangles only")
            tri_tags = np.asarray(tnodes[0], dtype=np.int64).reshape(-1, 3)
            point_node = np.empty(npnt, dtype=np.int64)
            for k in range(npnt):
                pn, _, _ = gmsh.model.mesh.getNodes(0, k + 1)
                point_node[k] = pn[0]
            corner_node = [int(gmsh.model.mesh.getNodes(0, t)[0][0]) for t in corner_tags]
            line_nodes, line_edge = [], []
            for i in range(nedge):
                ltypes, _, lnodes = gmsh.model.mesh.getElements(1, i + 1)
                if list(ltypes) != [1]:
                    raise MeshError(f"gmsh produced no line elements on network edge {i}")
                ln = np.asarray(lnodes[0], dtype=np.int64).reshape(-1, 2)
                line_nodes.append(ln)
                line_edge.append(np.full(ln.shape[0], i))
    except MeshError:
        raise
    except Exception as err:  # gmsh raises plain Exceptions
        raise MeshError(f"gmsh failed: {err}") from err

    return _assemble(P, E, network.edge_polyline, ntags, ncoord, tri_tags, point_node,
                     np.array(corner_node, dtype=np.int64), line_nodes, line_edge)


def _assemble(
    P: np.ndarray,
    E: np.ndarray,
    edge_polyline: np.ndarray,
    ntags: np.ndarray,
    ncoord: np.ndarray,
    tri_tags: np.ndarray,
    point_node: np.ndarray,
    corner_node: np.ndarray,
    line_nodes: list[np.ndarray],
    line_edge: list[np.ndarray],
) -> TriMesh:
    """Renumber gmsh nodes compactly (network points first) and build the verified TriMesh."""
    ntags = np.asarray(ntags, dtype=np.int64)
    # deduplicate node tags, then nodes with identical coordinates (first tag kept)
    utags, first = np.unique(ntags, return_index=True)
    ucoord = ncoord[first]
    _, cfirst, cinv = np.unique(ucoord, axis=0, return_index=True, return_inverse=True)
    canon = cfirst[cinv.reshape(-1)]  # for each unique tag, the position of its coordinate twin
    keep = np.unique(canon)
    # new order: network points, extra corners, then the rest by tag
    lead = np.concatenate([point_node, corner_node])
    lead_pos = canon[np.searchsorted(utags, lead)]
    if np.unique(lead_pos).size != lead_pos.size:
        raise MeshError("two network points or corners map to the same mesh node")
    rest = np.setdiff1d(keep, lead_pos, assume_unique=True)
    new_order = np.concatenate([lead_pos, rest])
    new_id = np.full(utags.size, -1, dtype=np.int64)
    new_id[new_order] = np.arange(new_order.size)
    tag_to_new = new_id[canon]  # per unique tag

    def renum(tags: np.ndarray) -> np.ndarray:
        pos = np.searchsorted(utags, tags)
        if np.any(pos >= utags.size) or np.any(utags[np.minimum(pos, utags.size - 1)] != tags):
            raise MeshError("gmsh element refers to an unknown node tag")
        return tag_to_new[pos]

    points = ucoord[new_order]
    if P.shape[0] and not np.array_equal(points[: P.shape[0]], P):
        k = int(np.flatnonzero(np.any(points[: P.shape[0]] != P, axis=1))[0])
        raise MeshError(f"mesh node of network point {k} moved to {points[k].tolist()}")
    tri = renum(tri_tags)
    p = points[tri]
    signed = ((p[:, 1, 0] - p[:, 0, 0]) * (p[:, 2, 1] - p[:, 0, 1])
              - (p[:, 1, 1] - p[:, 0, 1]) * (p[:, 2, 0] - p[:, 0, 0]))
    if np.sum(signed < 0) > np.sum(signed > 0):  # gmsh's surface normal is -z: flip all
        tri = tri[:, [0, 2, 1]]

    if line_nodes:
        fe = renum(np.concatenate(line_nodes))
        fedge = np.concatenate(line_edge)
        # orient along the network edge and sort along it
        d = P[E[fedge, 1]] - P[E[fedge, 0]]
        seg = points[fe[:, 1]] - points[fe[:, 0]]
        flip = np.einsum("ij,ij->i", seg, d) < 0
        fe[flip] = fe[flip][:, ::-1]
        mid = 0.5 * (points[fe[:, 0]] + points[fe[:, 1]]) - P[E[fedge, 0]]
        along = np.einsum("ij,ij->i", mid, d)
        order = np.lexsort((along, fedge))
        fe, fedge = fe[order], fedge[order]
        # each network edge must be covered exactly, end to end
        length = np.hypot(*(points[fe[:, 1]] - points[fe[:, 0]]).T)
        total = np.bincount(fedge, weights=length, minlength=E.shape[0])
        elen = np.hypot(*(P[E[:, 1]] - P[E[:, 0]]).T)
        if np.any(np.abs(total - elen) > 1e-9 * np.maximum(elen, 1.0)):
            i = int(np.argmax(np.abs(total - elen)))
            raise MeshError(f"fracture elements on network edge {i} do not cover it (length {total[i]} vs {elen[i]})")
        starts = np.r_[True, fedge[1:] != fedge[:-1]]
        stops = np.r_[fedge[1:] != fedge[:-1], True]
        if np.any(fe[starts, 0] != E[fedge[starts], 0]) or np.any(fe[stops, 1] != E[fedge[stops], 1]):
            raise MeshError("fracture elements do not start and end at their network edge's points")
        if np.any(fe[~stops, 1] != fe[np.flatnonzero(~stops) + 1, 0]):
            raise MeshError("fracture elements along a network edge do not chain")
        fpoly = np.asarray(edge_polyline)[fedge]
    else:
        fe = np.zeros((0, 2), dtype=np.int64)
        fedge = fpoly = np.zeros(0, dtype=np.int64)
    mesh = TriMesh(points, tri, fe, fpoly, fedge)
    verify_mesh(mesh)
    return mesh
