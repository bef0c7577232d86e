"""Cleaning a 2D fracture network with one tolerance, to a fixed point; grouping into polylines.

The rules, their order and what the :class:`CleaningReport` counts are described in
``docs/cleaning.md``. In short, each pass does

1. box: coordinates within ``tol`` of a box line are set onto it; segments leaving the box are
   clipped to it, segments outside it (or touching it over less than ``tol``) are dropped, and
   edges lying on the box boundary are dropped;
2. merge: points closer than ``tol`` are merged (connected components of the "closer than
   tol" graph; the representative is the member on most box lines, then an input endpoint
   before a constructed point, then the lexicographically smallest (x, y));
3. zero-length and duplicate edges are dropped;
4. snap: a point closer than ``tol`` to the interior of an edge it is not on is moved onto the
   edge (unless it is on the box boundary) and splits it there (near-T joints; collinear
   overlaps become duplicates and are dropped); touching snaps wait for the next pass;
5. split: every proper crossing of two edges adds the intersection point and splits both;

and passes repeat until one changes nothing. All geometric searches are vectorised: candidate
pairs come from a bounding-box sweep (sort + searchsorted), never from a Python double loop.
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np
import scipy.sparse as sps
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from .network import NetworkError, box_array, segments_array

__all__ = ["Network", "CleaningReport", "clean_network", "NetworkError"]

# Point provenance; a merged point keeps the smallest kind of its members.
_ORIGINAL, _CROSSING, _CLIPPED = 0, 1, 2
_MAX_ITERATIONS = 100


# --------------------------------------------------------------------------------------------
# Data classes
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class Network:
    """A cleaned network: points, edges and the polyline of each edge (arrays are read-only).

    Invariant: the edges of polyline ``k`` are stored contiguously, in polyline order and
    oriented along it (``edges[i, 1] == edges[i + 1, 0]`` inside a polyline); polyline ids
    are ``0 .. num_polylines - 1`` in storage order. A closed polyline ends where it starts.
    """

    points: np.ndarray
    edges: np.ndarray
    edge_polyline: np.ndarray
    #: provenance (set by :func:`clean_network`): the input segment each edge comes from (split
    #: pieces inherit it; of merged duplicates the first kept), and the pairs ``(a, b)``, a < b,
    #: of different input segments some of whose pieces were merged into one edge
    edge_segment: np.ndarray | None = None
    segment_merges: np.ndarray | None = None

    def __post_init__(self) -> None:
        pts = np.array(self.points, dtype=float).reshape(-1, 2)
        edg = np.array(self.edges, dtype=np.int64).reshape(-1, 2)
        pol = np.array(self.edge_polyline, dtype=np.int64).reshape(-1)
        if pol.shape[0] != edg.shape[0]:
            raise NetworkError(f"edge_polyline has {pol.shape[0]} entries for {edg.shape[0]} edges")
        if edg.size and (edg.min() < 0 or edg.max() >= pts.shape[0]):
            raise NetworkError("edges refer to points that do not exist")
        if np.any(edg[:, 0] == edg[:, 1]):
            i = int(np.flatnonzero(edg[:, 0] == edg[:, 1])[0])
            raise NetworkError(f"edge {i} starts and ends at point {edg[i, 0]}")
        if pol.size:
            step = np.diff(pol)
            if pol[0] != 0 or np.any((step != 0) & (step != 1)):
                raise NetworkError("edge_polyline must be contiguous blocks numbered 0, 1, 2, ...")
            same = step == 0
            bad = np.flatnonzero(same & (edg[:-1, 1] != edg[1:, 0]))
            if bad.size:
                i = int(bad[0])
                raise NetworkError(
                    f"edges {i} and {i + 1} of polyline {pol[i]} do not chain (end {edg[i, 1]}, "
                    f"start {edg[i + 1, 0]})"
                )
        for name, arr in (("points", pts), ("edges", edg), ("edge_polyline", pol)):
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)
        if self.edge_segment is not None:
            src = np.array(self.edge_segment, dtype=np.int64).reshape(-1)
            if src.shape[0] != edg.shape[0]:
                raise NetworkError(f"edge_segment has {src.shape[0]} entries for {edg.shape[0]} edges")
            src.setflags(write=False)
            object.__setattr__(self, "edge_segment", src)
        if self.segment_merges is not None:
            mer = np.array(self.segment_merges, dtype=np.int64).reshape(-1, 2)
            mer.setflags(write=False)
            object.__setattr__(self, "segment_merges", mer)

    @classmethod
    def empty(cls) -> Network:
        """The network without fractures."""
        return cls(np.zeros((0, 2)), np.zeros((0, 2), dtype=np.int64), np.zeros(0, dtype=np.int64))

    @property
    def num_points(self) -> int:
        return int(self.points.shape[0])

    @property
    def num_edges(self) -> int:
        return int(self.edges.shape[0])

    @property
    def num_polylines(self) -> int:
        return int(self.edge_polyline[-1]) + 1 if self.edge_polyline.size else 0

    @property
    def polylines(self) -> list[np.ndarray]:
        """Ordered node indices of each polyline (first == last for a closed one)."""
        if not self.num_edges:
            return []
        starts = np.flatnonzero(np.r_[True, np.diff(self.edge_polyline) != 0])
        stops = np.r_[starts[1:], self.num_edges]
        return [np.r_[self.edges[a:b, 0], self.edges[b - 1, 1]] for a, b in zip(starts, stops)]

    @property
    def segments(self) -> np.ndarray:
        """The edges as ``(Ne, 4)`` coordinates ``x0, y0, x1, y1``."""
        return self.points[self.edges].reshape(-1, 4)

    @property
    def edge_lengths(self) -> np.ndarray:
        d = self.points[self.edges[:, 1]] - self.points[self.edges[:, 0]]
        return np.hypot(d[:, 0], d[:, 1])

    @property
    def point_degree(self) -> np.ndarray:
        """Number of edges at each point."""
        return np.bincount(self.edges.ravel(), minlength=self.num_points)

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Network):
            return NotImplemented
        return (
            np.array_equal(self.points, other.points)
            and np.array_equal(self.edges, other.edges)
            and np.array_equal(self.edge_polyline, other.edge_polyline)
        )

    __hash__ = object.__hash__


@dataclass
class CleaningReport:
    """What :func:`clean_network` did and measured (see ``docs/cleaning.md``)."""

    tolerance: float
    input_segments: int = 0
    input_crossings: int = 0  # input pairs properly crossing >= tol away from all 4 endpoints
    near_endpoint_crossings: int = 0  # input pairs properly crossing < tol from an endpoint
    points: int = 0
    edges: int = 0
    polylines: int = 0
    merged_points: int = 0
    snapped_endpoints: int = 0
    crossings: int = 0  # X-type interior crossing points in the result
    crossing_splits: int = 0  # proper crossings split over all passes
    dropped_zero_length: int = 0
    dropped_duplicates: int = 0
    clipped_segments: int = 0
    dropped_outside: int = 0
    dropped_on_boundary: int = 0
    box_snaps: int = 0
    boundary_points: int = 0
    shortest_edge: float | None = None
    smallest_angle_deg: float | None = None
    min_feature_distance: float | None = None
    iterations: int = 0
    degree_counts: dict[int, int] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready dict (non-finite floats become ``None``)."""
        out = asdict(self)
        for key, val in out.items():
            if isinstance(val, float) and not math.isfinite(val):
                out[key] = None
        out["degree_counts"] = {str(k): int(v) for k, v in self.degree_counts.items()}
        return out


# --------------------------------------------------------------------------------------------
# Vectorised geometric kernels
# --------------------------------------------------------------------------------------------
def _expand_ranges(start: np.ndarray, stop: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Row ids and positions of all ``range(start[i], stop[i])``, concatenated."""
    counts = np.maximum(stop - start, 0)
    rows = np.repeat(np.arange(start.size), counts)
    offsets = np.arange(counts.sum()) - np.repeat(np.cumsum(counts) - counts, counts)
    return rows, np.repeat(start, counts) + offsets


def _box_pairs(
    lo_a: np.ndarray, hi_a: np.ndarray, lo_b: np.ndarray, hi_b: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """All pairs (i, j) whose closed boxes ``[lo_a[i], hi_a[i]]`` and ``[lo_b[j], hi_b[j]]`` overlap.

    Sweep on x: either ``lo_b.x`` lies in ``[lo_a.x, hi_a.x]`` or ``lo_a.x`` lies in
    ``(lo_b.x, hi_b.x]`` (disjoint cases); each is a searchsorted range; y is then filtered.
    """
    if lo_a.shape[0] == 0 or lo_b.shape[0] == 0:
        return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)
    ob = np.argsort(lo_b[:, 0], kind="stable")
    xb = lo_b[ob, 0]
    i1, p1 = _expand_ranges(np.searchsorted(xb, lo_a[:, 0], "left"), np.searchsorted(xb, hi_a[:, 0], "right"))
    oa = np.argsort(lo_a[:, 0], kind="stable")
    xa = lo_a[oa, 0]
    j2, p2 = _expand_ranges(np.searchsorted(xa, lo_b[:, 0], "right"), np.searchsorted(xa, hi_b[:, 0], "right"))
    ia = np.concatenate([i1, oa[p2]])
    ib = np.concatenate([ob[p1], j2])
    keep = (lo_a[ia, 1] <= hi_b[ib, 1]) & (lo_b[ib, 1] <= hi_a[ia, 1])
    return ia[keep], ib[keep]


def _edge_pairs(P: np.ndarray, E: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Edge pairs ``i < j`` with overlapping bounding boxes and no common point."""
    a, b = P[E[:, 0]], P[E[:, 1]]
    lo, hi = np.minimum(a, b), np.maximum(a, b)
    i, j = _box_pairs(lo, hi, lo, hi)
    keep = i < j
    i, j = i[keep], j[keep]
    share = (E[i, 0] == E[j, 0]) | (E[i, 0] == E[j, 1]) | (E[i, 1] == E[j, 0]) | (E[i, 1] == E[j, 1])
    return i[~share], j[~share]


def _point_edge_pairs(P: np.ndarray, E: np.ndarray, radius: float) -> tuple[np.ndarray, np.ndarray]:
    """(point, edge) pairs with the point in the edge's box padded by ``radius``, non-incident."""
    a, b = P[E[:, 0]], P[E[:, 1]]
    p, e = _box_pairs(P, P, np.minimum(a, b) - radius, np.maximum(a, b) + radius)
    keep = (E[e, 0] != p) & (E[e, 1] != p)
    return p[keep], e[keep]


def _point_segment(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Distance from points ``p`` to segments ``a``-``b`` and the projection parameter."""
    d = b - a
    t = np.einsum("ij,ij->i", p - a, d) / np.einsum("ij,ij->i", d, d)
    q = a + np.clip(t, 0.0, 1.0)[:, None] * d
    return np.hypot(p[:, 0] - q[:, 0], p[:, 1] - q[:, 1]), t


def _cross(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    return u[:, 0] * v[:, 1] - u[:, 1] * v[:, 0]


def _lex_less(p: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Row-wise lexicographic ``p < q`` for (n, k) arrays."""
    diff = p != q
    first = np.argmax(diff, axis=1)
    rows = np.arange(p.shape[0])
    return diff.any(axis=1) & (p[rows, first] < q[rows, first])


def _canonical_edges(P: np.ndarray, E: np.ndarray) -> np.ndarray:
    """Edges oriented from the lexicographically smaller point (order-independent arithmetic)."""
    flip = _lex_less(P[E[:, 1]], P[E[:, 0]])
    return np.where(flip[:, None], E[:, ::-1], E)


def _proper_crossings(
    P: np.ndarray, E: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Edge pairs (i, j) that properly cross: edge parameters s, u and the intersection points.

    The arithmetic depends on coordinates only (edges oriented and pairs ordered
    lexicographically), not on indices or input orientation, so the result is reproducible.
    """
    flip = _lex_less(P[E[:, 1]], P[E[:, 0]])
    E = _canonical_edges(P, E)
    i, j = _edge_pairs(P, E)
    swap = _lex_less(P[E[j]].reshape(-1, 4), P[E[i]].reshape(-1, 4))
    i, j = np.where(swap, j, i), np.where(swap, i, j)
    a, b, c, d = P[E[i, 0]], P[E[i, 1]], P[E[j, 0]], P[E[j, 1]]
    r, q = b - a, d - c
    o1, o2 = _cross(r, c - a), _cross(r, d - a)
    o3, o4 = _cross(q, a - c), _cross(q, b - c)
    hit = (np.sign(o1) * np.sign(o2) < 0) & (np.sign(o3) * np.sign(o4) < 0)
    i, j, a, r, c, q = i[hit], j[hit], a[hit], r[hit], c[hit], q[hit]
    den = _cross(r, q)
    s = _cross(c - a, q) / den
    u = _cross(c - a, r) / den
    s, u = np.clip(s, 0.0, 1.0), np.clip(u, 0.0, 1.0)
    x = a + s[:, None] * r
    # parameters along the caller's edge orientation
    s = np.where(flip[i], 1.0 - s, s)
    u = np.where(flip[j], 1.0 - u, u)
    return i, j, s, u, x


def _split_edges(
    E: np.ndarray, e: np.ndarray, t: np.ndarray, p: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Split edges ``E[e]`` at points ``p`` (ordered by parameter ``t``); untouched edges first.

    Returns the new edges and, for each, the index of the edge of ``E`` it comes from.
    """
    if e.size == 0:
        return E, np.arange(E.shape[0])
    key = np.unique(np.column_stack([e, p]), axis=0, return_index=True)[1]
    e, t, p = e[key], t[key], p[key]
    split = np.unique(e)
    ee = np.concatenate([split, split, e])
    tt = np.concatenate([np.full(split.size, -1.0), np.full(split.size, 2.0), t])
    nn = np.concatenate([E[split, 0], E[split, 1], p])
    order = np.lexsort((tt, ee))
    ee, nn = ee[order], nn[order]
    link = ee[:-1] == ee[1:]
    pieces = np.column_stack([nn[:-1][link], nn[1:][link]])
    keep = np.ones(E.shape[0], dtype=bool)
    keep[split] = False
    return np.concatenate([E[keep], pieces]), np.concatenate([np.flatnonzero(keep), ee[:-1][link]])


def _drop_degenerate(E: np.ndarray) -> tuple[np.ndarray, int, int, np.ndarray, np.ndarray]:
    """Drop zero-length edges and duplicates (same point pair, either direction; first kept).

    Also returns the index (into the input ``E``) of each kept edge, and the pairs (kept,
    dropped) of input indices of the duplicates.
    """
    zero = E[:, 0] == E[:, 1]
    alive = np.flatnonzero(~zero)
    E = E[alive]
    key = np.sort(E, axis=1)
    if E.size:
        _, first, inverse = np.unique(key, axis=0, return_index=True, return_inverse=True)
        inverse = inverse.reshape(-1)
        dup = np.flatnonzero(first[inverse] != np.arange(E.shape[0]))
        pairs = np.column_stack([alive[first[inverse[dup]]], alive[dup]])
        first = np.sort(first)
    else:
        first = np.zeros(0, dtype=np.int64)
        pairs = np.zeros((0, 2), dtype=np.int64)
    return E[first], int(zero.sum()), int(E.shape[0] - first.size), alive[first], pairs


def _compact(P: np.ndarray, kind: np.ndarray, E: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Drop points used by no edge."""
    used = np.unique(E)
    remap = np.full(P.shape[0], -1, dtype=np.int64)
    remap[used] = np.arange(used.size)
    return P[used], kind[used], remap[E]


def _on_box(P: np.ndarray, box: np.ndarray | None) -> np.ndarray:
    """Number of box lines (0, 1 or 2) each point lies on exactly."""
    if box is None:
        return np.zeros(P.shape[0], dtype=np.int64)
    onx = (P[:, 0] == box[0]) | (P[:, 0] == box[2])
    ony = (P[:, 1] == box[1]) | (P[:, 1] == box[3])
    return onx.astype(np.int64) + ony.astype(np.int64)


# --------------------------------------------------------------------------------------------
# Cleaning steps (each returns the new state and what it changed)
# --------------------------------------------------------------------------------------------
def _snap_to_box(P: np.ndarray, box: np.ndarray, tol: float) -> tuple[np.ndarray, int]:
    P = P.copy()
    changed = np.zeros(P.shape[0], dtype=bool)
    for axis, lo, hi in ((0, box[0], box[2]), (1, box[1], box[3])):
        for target in (lo, hi):
            near = (np.abs(P[:, axis] - target) < tol) & (P[:, axis] != target)
            P[near, axis] = target
            changed |= near
    return P, int(changed.sum())


def _clip_to_box(
    P: np.ndarray, kind: np.ndarray, E: np.ndarray, box: np.ndarray, tol: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray, int, int, int, np.ndarray]:
    """Clip edges to the box; drop edges outside it or lying on its boundary (last: kept ids)."""
    lo, hi = box[:2], box[2:]
    E = _canonical_edges(P, E)
    outside = np.any((P < lo) | (P > hi), axis=1)
    out_end = outside[E]
    cand = np.flatnonzero(out_end.any(axis=1))
    n_clipped = n_outside = 0
    drop = np.zeros(E.shape[0], dtype=bool)
    if cand.size:
        a = P[E[cand, 0]]
        d = P[E[cand, 1]] - a
        t0, t1 = np.zeros(cand.size), np.ones(cand.size)
        with np.errstate(divide="ignore", invalid="ignore"):
            for k in range(2):
                ta, tb = (lo[k] - a[:, k]) / d[:, k], (hi[k] - a[:, k]) / d[:, k]
                flat = d[:, k] == 0
                inside = (a[:, k] >= lo[k]) & (a[:, k] <= hi[k])
                enter = np.where(flat, np.where(inside, -np.inf, np.inf), np.minimum(ta, tb))
                leave = np.where(flat, np.where(inside, np.inf, -np.inf), np.maximum(ta, tb))
                t0, t1 = np.maximum(t0, enter), np.minimum(t1, leave)
            length = (t1 - t0) * np.hypot(d[:, 0], d[:, 1])
        gone = ~(length >= tol)
        drop[cand[gone]] = True
        n_outside = int(gone.sum())
        keep = ~gone
        cand, a, d, t0, t1 = cand[keep], a[keep], d[keep], t0[keep], t1[keep]
        n_clipped = cand.size
        new_pts, new_ids = [], []
        base = P.shape[0]
        for end, t in ((0, t0), (1, t1)):
            moved = out_end[cand, end]
            q = np.clip(a[moved] + t[moved, None] * d[moved], lo, hi)
            ids = base + np.arange(q.shape[0])
            base += q.shape[0]
            E[cand[moved], end] = ids
            new_pts.append(q)
            new_ids.append(ids)
        added = np.concatenate(new_pts)
        P = np.concatenate([P, added])
        kind = np.concatenate([kind, np.full(added.shape[0], _CLIPPED)])
        P, _ = _snap_to_box(P, box, tol)
    x, y = P[E, 0], P[E, 1]
    along = (
        ((x[:, 0] == x[:, 1]) & ((x[:, 0] == box[0]) | (x[:, 0] == box[2])))
        | ((y[:, 0] == y[:, 1]) & ((y[:, 0] == box[1]) | (y[:, 0] == box[3])))
    ) & ~drop
    n_boundary = int(along.sum())
    kept = np.flatnonzero(~(drop | along))
    return P, kind, E[kept], n_clipped, n_outside, n_boundary, kept


def _merge_points(
    P: np.ndarray, kind: np.ndarray, E: np.ndarray, box: np.ndarray | None, tol: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:
    """Merge points closer than ``tol`` (connected components); see module docstring.

    The representative depends on coordinates and provenance only, never on indices.
    """
    n = P.shape[0]
    pairs = cKDTree(P).query_pairs(tol, output_type="ndarray") if n else np.zeros((0, 2), int)
    if pairs.size:
        dist = np.hypot(*(P[pairs[:, 0]] - P[pairs[:, 1]]).T)
        pairs = pairs[dist < tol]
    if pairs.size == 0:
        return P, kind, E, 0
    graph = sps.coo_matrix((np.ones(pairs.shape[0]), (pairs[:, 0], pairs[:, 1])), shape=(n, n))
    ncomp, label = connected_components(graph, directed=False)
    order = np.lexsort((P[:, 1], P[:, 0], kind, -_on_box(P, box), label))
    first = np.r_[True, label[order][1:] != label[order][:-1]]
    rep = order[first]  # one per component, in component order
    new_kind = np.full(ncomp, _CLIPPED + 1)
    np.minimum.at(new_kind, label, kind)
    return P[rep], new_kind, label[E], n - ncomp


def _snap_points_to_edges(
    P: np.ndarray, E: np.ndarray, box: np.ndarray | None, tol: float
) -> tuple[np.ndarray, np.ndarray, int, np.ndarray]:
    """Snap points closer than ``tol`` to the interior of an edge onto it and split it there.

    A snapped point moves onto its nearest such edge (by less than ``tol``) unless it lies on
    the box boundary. Snaps that touch each other (the split edge has a snapped endpoint) are
    not done in the same pass: of two such, only the one with the smaller distance (ties
    broken by coordinates) is done now, the other is re-examined in the next pass.
    """
    if E.shape[0] < 2:
        return P, E, 0, np.arange(E.shape[0])
    p, e = _point_edge_pairs(P, E, tol)
    dist, t = _point_segment(P[p], P[E[e, 0]], P[E[e, 1]])
    hit = (dist < tol) & (t > 0.0) & (t < 1.0)
    p, e, t, dist = p[hit], e[hit], t[hit], dist[hit]
    if p.size == 0:
        return P, E, 0, np.arange(E.shape[0])
    mid = P[E[e, 0]] + P[E[e, 1]]
    key = np.empty(p.size)
    key[np.lexsort((mid[:, 1], mid[:, 0], P[p, 1], P[p, 0], dist))] = np.arange(p.size)
    n = P.shape[0]
    by_point = np.full(n, np.inf)  # smallest key of a snap moving this point
    np.minimum.at(by_point, p, key)
    by_end = np.full(n, np.inf)  # smallest key of a snap splitting an edge at this point
    np.minimum.at(by_end, E[e, 0], key)
    np.minimum.at(by_end, E[e, 1], key)
    ok = (key <= np.minimum(by_point[E[e, 0]], by_point[E[e, 1]])) & (key <= by_end[p])
    p, e, t, dist = p[ok], e[ok], t[ok], dist[ok]
    # move each point onto its nearest accepted edge (not if it is on the box boundary)
    first = np.lexsort((dist, p))
    first = first[np.r_[True, p[first][1:] != p[first][:-1]]]
    movable = _on_box(P[p[first]], box) == 0
    sel = first[movable]
    a, b = P[E[e[sel], 0]], P[E[e[sel], 1]]
    P = P.copy()
    P[p[sel]] = a + t[sel, None] * (b - a)
    E, src = _split_edges(E, e, t, p)
    return P, E, int(p.size), src


def _split_all_crossings(
    P: np.ndarray, kind: np.ndarray, E: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, int, np.ndarray]:
    i, j, s, u, x = _proper_crossings(P, E)
    if i.size == 0:
        return P, kind, E, 0, np.arange(E.shape[0])
    ids = P.shape[0] + np.arange(i.size)
    E, src = _split_edges(E, np.concatenate([i, j]), np.concatenate([s, u]), np.concatenate([ids, ids]))
    P = np.concatenate([P, x])
    kind = np.concatenate([kind, np.full(i.size, _CROSSING)])
    return P, kind, E, int(i.size), src


# --------------------------------------------------------------------------------------------
# Canonical form, polylines and measurements
# --------------------------------------------------------------------------------------------
def _trace_polylines(E: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Group edges into polylines through degree-2 points; return oriented edges and ids.

    Polylines start at their lower-index end point (a closed loop: at its lowest point) and
    leave it towards the lower-index neighbour; ids follow that start (then the neighbour).
    One walk over the edges, O(Ne). Also returns the input index of each output edge.
    """
    ne = E.shape[0]
    deg = np.bincount(E.ravel(), minlength=n)
    other = np.concatenate([E[:, 1], E[:, 0]])  # other node of half-edge h (edge h % ne)
    node = np.concatenate([E[:, 0], E[:, 1]])
    order = np.lexsort((other, node))  # incident half-edges per node, by neighbour index
    ptr = np.r_[0, np.cumsum(deg)]
    inc = order % ne  # edge of each incident slot
    nbr = other[order]
    visited = np.zeros(ne, dtype=bool)
    out_edges: list[tuple[int, int]] = []
    out_ids: list[int] = []
    out_src: list[int] = []

    def walk(start: int, slot: int, pid: int) -> None:
        a, e, b = start, int(inc[slot]), int(nbr[slot])
        while True:
            visited[e] = True
            out_edges.append((a, b))
            out_ids.append(pid)
            out_src.append(e)
            if deg[b] != 2 or b == start:
                return
            s0 = ptr[b]
            nxt = int(inc[s0]) if int(inc[s0]) != e else int(inc[s0 + 1])
            if visited[nxt]:
                return
            a, e = b, nxt
            b = int(E[e, 1]) if E[e, 0] == a else int(E[e, 0])

    pid = 0
    for v in np.flatnonzero(deg != 2):  # open polylines (and loops at junctions)
        for slot in range(ptr[v], ptr[v + 1]):
            if not visited[inc[slot]]:
                walk(int(v), slot, pid)
                pid += 1
    for v in np.flatnonzero(deg == 2):  # closed polylines without a junction
        if not visited[inc[ptr[v]]]:
            walk(int(v), int(ptr[v]), pid)
            pid += 1
    return (np.array(out_edges, dtype=np.int64).reshape(-1, 2), np.array(out_ids, dtype=np.int64),
            np.array(out_src, dtype=np.int64))


def _smallest_angle_deg(P: np.ndarray, E: np.ndarray) -> float | None:
    """Smallest angle between two edges meeting at a point, over all points (degrees)."""
    node = np.concatenate([E[:, 0], E[:, 1]])
    other = np.concatenate([E[:, 1], E[:, 0]])
    d = P[other] - P[node]
    ang = np.arctan2(d[:, 1], d[:, 0])
    order = np.lexsort((ang, node))
    node, ang = node[order], ang[order]
    same = node[1:] == node[:-1]
    gaps = np.diff(ang)[same]
    start = np.r_[True, ~same]
    stop = np.r_[~same, True]
    deg = np.bincount(node)[node[start]]
    wrap = 2 * np.pi - (ang[stop] - ang[start])
    wrap = wrap[deg >= 2]
    allg = np.concatenate([gaps, wrap])
    return float(np.degrees(allg.min())) if allg.size else None


def _min_feature(P: np.ndarray, E: np.ndarray) -> tuple[float | None, int, int]:
    """Smallest distance from a point to an edge not incident to it, with the point and edge."""
    if E.shape[0] < 2:
        return None, -1, -1
    lo, hi = P.min(axis=0), P.max(axis=0)
    diam = float(np.hypot(*(hi - lo)))
    d = np.hypot(*(P[E[:, 1]] - P[E[:, 0]]).T)
    radius = max(float(d.min()), 1e-12 * max(diam, 1.0))
    while True:  # any pair found within `radius` bounds the global minimum
        p, e = _point_edge_pairs(P, E, radius)
        if p.size:
            dist, _ = _point_segment(P[p], P[E[e, 0]], P[E[e, 1]])
            k = int(np.argmin(dist))
            if dist[k] <= radius:
                return float(dist[k]), int(p[k]), int(e[k])
        if radius > 2 * diam:
            return (float(dist[k]), int(p[k]), int(e[k])) if p.size else (None, -1, -1)
        radius *= 4.0


def _count_input_crossings(segments: np.ndarray, tol: float) -> tuple[int, int]:
    """Proper crossings among the raw input segments: (>= tol from all endpoints, the others)."""
    n = segments.shape[0]
    if n < 2:
        return 0, 0
    P = segments.reshape(-1, 2)
    E = np.arange(2 * n).reshape(-1, 2)
    pts, inv = np.unique(P, axis=0, return_inverse=True)
    E = inv.reshape(-1)[E]
    ok = E[:, 0] != E[:, 1]
    E = E[ok]
    i, j, _, _, x = _proper_crossings(pts, E)
    ends = np.stack([pts[E[i, 0]], pts[E[i, 1]], pts[E[j, 0]], pts[E[j, 1]]], axis=1)
    dmin = np.min(np.hypot(*(ends - x[:, None, :]).transpose(2, 0, 1)), axis=1)
    far = int((dmin >= tol).sum())
    return far, int(i.size) - far


# --------------------------------------------------------------------------------------------
# Public entry point
# --------------------------------------------------------------------------------------------
def clean_network(
    segments: object, box: object = None, tolerance: float = 1e-3
) -> tuple[Network, CleaningReport]:
    """Clean a segment list to a fixed point and group it into polylines.

    ``segments``: ``(N, 4)`` (or anything :func:`segments_array` accepts); ``box``: ``(xmin,
    ymin, xmax, ymax)`` or ``None`` (no clipping). The result is canonical: points sorted by
    (x, y), polylines as in :func:`_trace_polylines`, so cleaning a cleaned network returns an
    identical :class:`Network`. Raises :class:`NetworkError` for bad input, when the passes do
    not reach a fixed point, or when a point ends up closer than ``tolerance`` to an edge.
    """
    seg = segments_array(segments)
    bx = None if box is None else box_array(box)
    tol = float(tolerance)
    if not (math.isfinite(tol) and tol > 0):
        raise NetworkError(f"tolerance must be a positive number, got {tolerance!r}")
    if bx is not None and min(bx[2] - bx[0], bx[3] - bx[1]) <= 2 * tol:
        raise NetworkError(f"box {bx.tolist()} is not larger than twice the tolerance {tol}")
    report = CleaningReport(tolerance=tol, input_segments=int(seg.shape[0]))
    if seg.shape[0] == 0:
        return Network.empty(), report
    report.input_crossings, report.near_endpoint_crossings = _count_input_crossings(seg, tol)

    P, inv = np.unique(seg.reshape(-1, 2), axis=0, return_inverse=True)
    E = inv.reshape(-1, 2).astype(np.int64)
    L = np.arange(E.shape[0], dtype=np.int64)  # input segment of each edge (provenance)
    merges: list[np.ndarray] = []  # (kept, dropped) input segments of merged duplicates
    kind = np.full(P.shape[0], _ORIGINAL)
    for iteration in range(1, _MAX_ITERATIONS + 1):  # noqa: B007 - the count is read after the loop
        changes = 0
        if bx is not None:
            P, n = _snap_to_box(P, bx, tol)
            report.box_snaps += n
            P, kind, E, n_clip, n_out, n_bnd, src = _clip_to_box(P, kind, E, bx, tol)
            L = L[src]
            report.clipped_segments += n_clip
            report.dropped_outside += n_out
            report.dropped_on_boundary += n_bnd
            changes += n + n_clip + n_out + n_bnd
        P, kind, E, n = _merge_points(P, kind, E, bx, tol)
        report.merged_points += n
        changes += n
        E, n_zero, n_dup, src, pairs = _drop_degenerate(E)
        merges.append(L[pairs])
        L = L[src]
        report.dropped_zero_length += n_zero
        report.dropped_duplicates += n_dup
        changes += n_zero + n_dup
        snapped = _snap_points_to_edges(P, E, bx, tol)
        P, E, n = snapped[:3]
        # (a stand-in returning (P, E, n) splits nothing: the edges keep their order)
        L = L[snapped[3]] if len(snapped) > 3 else L
        report.snapped_endpoints += n
        changes += n
        E, _, n_dup, src, pairs = _drop_degenerate(E)
        merges.append(L[pairs])
        L = L[src]
        report.dropped_duplicates += n_dup
        changes += n_dup
        P, kind, E, n, src = _split_all_crossings(P, kind, E)
        L = L[src]
        report.crossing_splits += n
        changes += n
        P, kind, E = _compact(P, kind, E)
        if changes == 0:
            break
    else:
        raise NetworkError(f"network cleaning did not reach a fixed point in {_MAX_ITERATIONS} passes")
    report.iterations = iteration

    if E.shape[0] == 0:
        return Network.empty(), report
    order = np.lexsort((P[:, 1], P[:, 0]))
    rank = np.empty_like(order)
    rank[order] = np.arange(order.size)
    P, kind, E = P[order], kind[order], rank[E]
    E, pid, src = _trace_polylines(E, P.shape[0])
    merged = np.concatenate([np.zeros((0, 2), dtype=np.int64), *merges])
    merged = merged[merged[:, 0] != merged[:, 1]]
    merged = np.unique(np.sort(merged, axis=1), axis=0) if merged.size else merged
    net = Network(P, E, pid, edge_segment=L[src], segment_merges=merged)

    dist, ip, ie = _min_feature(P, E)
    if dist is not None and dist < tol:
        raise NetworkError(
            f"minimum feature size violated after cleaning: point {ip} {P[ip].tolist()} is "
            f"{dist:.3g} from edge {ie} {E[ie].tolist()} (< tolerance {tol})"
        )
    deg = net.point_degree
    report.points, report.edges, report.polylines = net.num_points, net.num_edges, net.num_polylines
    report.crossings = int(np.sum(kind == _CROSSING))
    report.boundary_points = int(np.sum(_on_box(P, bx) > 0))
    report.shortest_edge = float(net.edge_lengths.min())
    report.smallest_angle_deg = _smallest_angle_deg(P, E)
    report.min_feature_distance = dist
    report.degree_counts = {int(k): int(v) for k, v in zip(*np.unique(deg, return_counts=True))}
    return net, report
