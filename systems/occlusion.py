"""Occluded-region detection (NISTIR 7851 Appendix A), made robust, and its LeafSystem.

NISTIR 7851 §3 (Fig. 4) reports regions occluded by static objects (computed
from the background ranges) apart from regions occluded by moving objects
(computed from the current ranges). Appendix A gives the algorithm; this module
follows it step by step and adds what a safety function needs around it.

Algorithm (``compute_occlusion``), per scanner and then combined:

1. **Scan graph.** Each beam's reflection point becomes a node (node numbers
   follow one global counter, in insertion order); each node is connected to
   the previous and next one, and the first and last to the sensor location.
   The resulting closed ring bounds the scanner's visible (star-shaped) region.

   - ``+inf`` (no return within max range) becomes the point at ``max_range``.
     Every range is also clamped where the beam leaves the *working box* (the
     bounding box of the protected polygon and of all scanner origins, grown
     by ``box_margin``): what lies beyond the box cannot matter inside the
     protected area, and short rays keep the combined graph small.
   - ``NaN``, ``-inf``, zero and negative ranges are unknown: the node is put at
     the sensor itself (range 0). Both beam sectors next to such a beam then
     have no area, so everything behind an unknown beam counts as occluded
     (up to one beam spacing more than nearest-beam sampling would say: the
     ring cannot tell where between two beams the unknown part ends).
     ``valid = 0`` scans are all-unknown. A return beyond ``max_range`` reads
     as ``max_range``.

2. **Node reduction** (a Douglas-Peucker split on each run of known beams,
   which is the appendix's "approximately equal range" rule made exact). A run
   of nodes is replaced by the chord between its ends when, at every dropped
   node's bearing, the chord's range is at most ``range_merge_tolerance``
   shorter than that node's range and never longer. This means the reduced
   visible region lies inside the measured one, so reduction can only add
   occlusion, never hide it. The appendix's second rule (merge consecutive
   points outside the protected area) becomes: a run whose points are all
   outside the protected polygon is replaced by its chord when the polygon
   between chord and run does not touch the protected polygon, so the result
   inside the protected area is unchanged. Chords never span more than
   ``max_merge_span_deg``, and a run of unknown beams keeps one node at the
   sensor.

   The current scan is expressed relative to the (reduced) background: per
   beam its range is ``min(current, background)``. A current range within
   ``range_merge_tolerance`` of the background range is taken to *be* the
   background (sensor noise), so the two rings share nodes and edges and do
   not cross at every beam. Neither output changes: dynamic occlusion is
   "background-visible and not visible now", and what the current scan sees
   beyond the background is statically occluded anyway. The background ring
   is reduced once and cached (``OcclusionCache``). The current scan keeps
   every background node, and its runs that differ from the background (people)
   are reduced in one vectorised pass: a set of non-adjacent nodes is dropped,
   each only if the same rules allow the chord between its two neighbours.

3. **Combination.** The rings of all scanners (current and background) and the
   boundary of the protected polygon are combined into one planar graph.
   Wherever segments cross, both are cut at one new node; T-junctions,
   collinear overlaps and coincident rays are cut at the touching end point,
   and nodes closer than ``epsilon`` are merged. Adding the protected polygon
   to the graph clips the result to the protected area exactly. A connected
   part of the graph nested inside a face of another part (say, the protected
   polygon seen whole by a scanner) is joined to the part around it by a
   zero-width bridge edge, so faces with holes come out as one keyhole ring.

4. **Polygons.** From every node, along every connection, walk the graph. After
   the first move, always take the connected node with the smallest angle to
   the previous node, measured clockwise from the edge back to that previous
   node. Stop when the walk returns to its starting *edge* (a node can appear
   twice in one keyhole ring). Each walk is normalised to start at its minimum
   node number (with a repeated minimum, the lexicographically smallest such
   rotation), and duplicates are removed. ``find_polygons_by_walking`` does
   exactly this. The production path gets the same set by following every
   directed edge once. With this rule every bounded face comes out
   counter-clockwise and the outer artefact polygon of each connected part
   comes out clockwise: the outer polygon is dropped by this orientation
   test, which is the robust form of the appendix's inside test.

5. **Labels.** One interior point per polygon is found as in the appendix: the
   average of three consecutive vertices with an internal angle below 180°
   (the largest such triangle first), checked to lie inside and not within
   ``4 epsilon`` of an edge. If no such corner works, the point comes from a
   horizontal scan line (the midpoint of the widest interior span). A point
   is *visible* to a scanner when it lies in the scanner's FOV and closer than
   the scan's range at the point's bearing. That range is read off the reduced
   ring (between two nodes the ring is straight), so labels agree exactly with
   the graph's edges. A face is then:

   - outside the protected polygon: ignored;
   - not visible in any background ring: **static**;
   - visible in some background ring, in no current ring: **dynamic**;
   - otherwise visible.

   Faces too thin to hold a checked interior point take the label of their
   neighbour across their longest edge.

6. **Output.** Adjacent faces with the same label are merged: edges with the
   same label on both sides are dropped, and the walk is run again. Collinear
   vertices are removed. Each region is a counter-clockwise (K, 2) array in R.
   Holes are joined by a doubled bridge edge, so their vertices repeat. Regions
   smaller than ``min_region_area`` are not reported: the default, 10 cm², is
   far below the cross-section of one leg.

**Robustness.** Geometry never raises. The face areas inside the protected
polygon must sum to its area, and the graph must satisfy Euler's formula
V - E + F = 2C; a failed check triggers one retry with a 100x larger epsilon.
If that also fails, or anything raises, the result is the conservative one:
the whole protected polygon is reported as one *dynamic* region (dynamic, so
that consumers which accept static occlusion as known background still
react), with ``fallback = True`` and the reason in ``flags``.

``grid_occlusion`` is an independent cross-check by point sampling. It uses the
nearest beam's raw range and no graph.

Vector format of the ``occlusion_regions`` port (``pack_occlusion_regions``)::

    [stamp, valid, count,
     region_0: valid, kind (1 static, 2 dynamic), n_vertices,
               x_0, y_0, ..., x_{V-1}, y_{V-1},
     ...
     region_{R-1}]

Here R = ``max_regions`` and V = ``max_vertices``, so the size is
3 + R (3 + 2 V). ``valid = 0`` in the header means no trustworthy result: the
detector is disabled, there has been no update yet, or the algorithm fell back
(the conservative regions are still packed). A polygon with more than V
vertices is replaced by a polygon that contains it: reflex vertices are
removed first while the result stays simple, then the convex hull is taken,
then hull edges are removed by extending their neighbours, or the bounding box
is used, whichever is smaller. More than R regions are merged pairwise, the
pair whose bounding boxes grow least and preferably of one kind; the merged
polygon contains both, and a mixed pair becomes dynamic. No region is ever
dropped.

All positions are metres in the robot frame R, angles radians.
"""

import dataclasses as dc
import itertools
import math
import statistics
import time

import numpy as np
from pydrake.systems.framework import LeafSystem
from scipy.spatial import cKDTree

from systems.formats import scan_size, unpack_scan

STATIC = 1
DYNAMIC = 2
_VISIBLE = 0

REGIONS_HEADER = ("stamp", "valid", "count")
REGION_HEADER = ("valid", "kind", "n_vertices")


# --------------------------------------------------------------------------
# Parameters, inputs and results.


def _default_polygon() -> list[list[float]]:
    return [[-3.0, -2.0], [3.0, -2.0], [3.0, 2.0], [-3.0, 2.0]]


@dc.dataclass
class OcclusionParams:
    """Parameters of the occlusion detector; loadable with yaml_load_typed.

    - enabled: when false, nothing is computed and the port reads valid = 0.
    - protected_polygon: the protected area, a simple polygon in R, as a list of
      [x, y] vertices (either orientation).
    - range_merge_tolerance (m): how much shorter a merged edge may make the
      visible region at any beam, and how close to its background range a
      current range must be to count as background.
    - max_regions, max_vertices: the capacity of the occlusion_regions port.
    - min_region_area (m²): merged regions smaller than this are not reported.
    - epsilon (m): the geometric tolerance (node merging, touching tests).
    - box_margin (m): how far beyond the protected polygon and the scanner
      origins rays are still traced.
    - max_merge_span_deg: the widest beam sector one merged edge may span.
    """

    enabled: bool = True
    protected_polygon: list[list[float]] = dc.field(default_factory=_default_polygon)
    range_merge_tolerance: float = 0.03
    max_regions: int = 16
    max_vertices: int = 32
    min_region_area: float = 1e-3
    epsilon: float = 1e-8
    box_margin: float = 0.5
    max_merge_span_deg: float = 45.0

    def validate(self) -> "OcclusionParams":
        """Raises ValueError naming the first bad field; returns self."""
        def check(ok, field, why):
            if not ok:
                raise ValueError(f"OcclusionParams.{field}: {why}")

        poly = np.asarray(self.protected_polygon, dtype=float)
        check(poly.ndim == 2 and poly.shape[1] == 2 and poly.shape[0] >= 3,
              "protected_polygon", "needs at least three [x, y] vertices")
        check(np.all(np.isfinite(poly)), "protected_polygon", "must be finite")
        check(math.isfinite(self.epsilon) and self.epsilon > 0, "epsilon", "must be > 0")
        check(abs(polygon_area(poly)) > 100 * self.epsilon ** 2, "protected_polygon",
              "has no area")
        check(_is_simple(poly, self.epsilon), "protected_polygon",
              "must be simple (no repeated vertices, no crossing edges)")
        check(math.isfinite(self.range_merge_tolerance) and self.range_merge_tolerance >= 0,
              "range_merge_tolerance", "must be >= 0")
        check(int(self.max_regions) == self.max_regions and self.max_regions >= 1,
              "max_regions", "must be an integer >= 1")
        check(int(self.max_vertices) == self.max_vertices and self.max_vertices >= 4,
              "max_vertices", "must be an integer >= 4")
        check(math.isfinite(self.min_region_area) and self.min_region_area >= 0,
              "min_region_area", "must be >= 0")
        check(math.isfinite(self.box_margin) and self.box_margin > 0, "box_margin",
              "must be > 0")
        check(0 < self.max_merge_span_deg <= 90, "max_merge_span_deg", "must be in (0, 90]")
        return self

    def polygon(self) -> np.ndarray:
        """The protected polygon as a counter-clockwise (K, 2) array."""
        poly = np.asarray(self.protected_polygon, dtype=float).reshape(-1, 2)
        return poly[::-1].copy() if polygon_area(poly) < 0 else poly.copy()


@dc.dataclass
class ScannerView:
    """One scan in the robot frame R.

    origin: the sensor location (2,); angles: the beam bearings in R (N,),
    strictly monotonic and spanning less than 2π (a clockwise scan is reversed
    on construction); ranges: (N,) metres, +inf for no return within
    max_range, NaN for unknown.
    """

    origin: np.ndarray
    angles: np.ndarray
    ranges: np.ndarray
    max_range: float

    def __post_init__(self):
        self.origin = np.asarray(self.origin, dtype=float).reshape(2)
        self.angles = np.asarray(self.angles, dtype=float).reshape(-1)
        self.ranges = np.asarray(self.ranges, dtype=float).reshape(-1)
        self.max_range = float(self.max_range)
        if self.angles.size != self.ranges.size:
            raise ValueError(f"{self.angles.size} beam angles but {self.ranges.size} ranges")
        if not np.all(np.isfinite(self.origin)) or not np.all(np.isfinite(self.angles)):
            raise ValueError("scanner origin and beam angles must be finite")
        if not (math.isfinite(self.max_range) and self.max_range > 0):
            raise ValueError("max_range must be finite and > 0")
        if self.angles.size > 1:
            steps = np.diff(self.angles)
            if np.all(steps < 0):
                self.angles = self.angles[::-1].copy()
                self.ranges = self.ranges[::-1].copy()
            elif not np.all(steps > 0):
                raise ValueError("beam angles must be strictly monotonic")
            if self.angles[-1] - self.angles[0] >= 2 * math.pi:
                raise ValueError("beam angles must span less than 2π")


@dc.dataclass
class OcclusionResult:
    """What compute_occlusion found.

    static / dynamic: lists of counter-clockwise (K, 2) polygons in R (holes are
    joined by a doubled bridge edge); *_areas: their areas (m²); static_area /
    dynamic_area: the totals; protected_area: the protected polygon's area.
    fallback: the computation failed and the whole protected polygon is
    reported as dynamic. flags: short strings (e.g. "disabled", "fallback: ...",
    "unknown_beams", "retried", "degenerate_faces", "small_regions_dropped").
    """

    static: list[np.ndarray] = dc.field(default_factory=list)
    dynamic: list[np.ndarray] = dc.field(default_factory=list)
    static_areas: list[float] = dc.field(default_factory=list)
    dynamic_areas: list[float] = dc.field(default_factory=list)
    static_area: float = 0.0
    dynamic_area: float = 0.0
    protected_area: float = 0.0
    fallback: bool = False
    flags: tuple[str, ...] = ()
    num_nodes: int = 0
    num_faces: int = 0

    @property
    def ok(self) -> bool:
        """True when the regions are the result of a successful computation."""
        return not self.fallback and "disabled" not in self.flags

    def regions(self) -> list[tuple[int, np.ndarray]]:
        """[(kind, polygon)] with the static regions first."""
        return [(STATIC, p) for p in self.static] + [(DYNAMIC, p) for p in self.dynamic]


class _GeometryError(RuntimeError):
    """An internal consistency check failed."""


# --------------------------------------------------------------------------
# Small planar helpers.


def _cross(ax, ay, bx, by):
    return ax * by - ay * bx


def _shift_right(mask, fill):
    """mask moved one place later (out[i] = mask[i - 1]), fill at the start."""
    out = np.empty_like(mask)
    out[0] = fill
    out[1:] = mask[:-1]
    return out


def _shift_left(mask, fill):
    """mask moved one place earlier (out[i] = mask[i + 1]), fill at the end."""
    out = np.empty_like(mask)
    out[-1] = fill
    out[:-1] = mask[1:]
    return out


def _cumsum0(values):
    """[0, cumsum(values)...] (length n + 1)."""
    out = np.zeros(values.size + 1, dtype=np.int64)
    np.cumsum(values, out=out[1:])
    return out


def polygon_area(polygon) -> float:
    """The signed (counter-clockwise positive) shoelace area."""
    p = np.asarray(polygon, dtype=float).reshape(-1, 2)
    if p.shape[0] < 3:
        return 0.0
    x, y = p[:, 0], p[:, 1]
    return 0.5 * float(np.dot(x[:-1], y[1:]) - np.dot(y[:-1], x[1:]) + x[-1] * y[0] - y[-1] * x[0])


def points_in_polygon(points, polygon) -> np.ndarray:
    """Even-odd inside test of (M, 2) points against one ring; (M,) bool."""
    pts = np.asarray(points, dtype=float).reshape(-1, 2)
    poly = np.asarray(polygon, dtype=float).reshape(-1, 2)
    if poly.shape[0] < 3 or pts.shape[0] == 0:
        return np.zeros(pts.shape[0], dtype=bool)
    x, y = pts[:, :1], pts[:, 1:]
    ax, ay = poly[:, 0], poly[:, 1]
    bx, by = np.roll(ax, -1), np.roll(ay, -1)
    straddle = (ay > y) != (by > y)
    dy = by - ay
    xint = ax + (y - ay) * (bx - ax) / np.where(dy == 0, 1.0, dy)
    return (np.count_nonzero(straddle & (x < xint), axis=1) % 2) == 1


def _point_segment_distance(p, a, b):
    """Distances from points p to segments a-b, all broadcast together."""
    d = b - a
    len2 = np.sum(d * d, axis=-1)
    t = np.sum((p - a) * d, axis=-1) / np.where(len2 > 0, len2, 1.0)
    t = np.clip(t, 0.0, 1.0)
    closest = a + t[..., None] * d
    return np.hypot(*np.moveaxis(p - closest, -1, 0))


def _point_segment_distance2(px, py, ax, ay, bx, by):
    dx, dy = bx - ax, by - ay
    len2 = dx * dx + dy * dy
    t = ((px - ax) * dx + (py - ay) * dy) / np.where(len2 > 0, len2, 1.0)
    t = np.clip(t, 0.0, 1.0)
    return np.hypot(px - ax - t * dx, py - ay - t * dy)


def _segments_touch(a1, a2, b1, b2, eps) -> np.ndarray:
    """(n, m) bool: segment a_i and segment b_j cross or come within eps."""
    ax1, ay1, ax2, ay2 = a1[:, None, 0], a1[:, None, 1], a2[:, None, 0], a2[:, None, 1]
    bx1, by1, bx2, by2 = b1[None, :, 0], b1[None, :, 1], b2[None, :, 0], b2[None, :, 1]
    dax, day = ax2 - ax1, ay2 - ay1
    dbx, dby = bx2 - bx1, by2 - by1
    o1 = _cross(dax, day, bx1 - ax1, by1 - ay1)
    o2 = _cross(dax, day, bx2 - ax1, by2 - ay1)
    o3 = _cross(dbx, dby, ax1 - bx1, ay1 - by1)
    o4 = _cross(dbx, dby, ax2 - bx1, ay2 - by1)
    proper = (o1 * o2 < 0) & (o3 * o4 < 0)
    near = ((_point_segment_distance2(bx1, by1, ax1, ay1, ax2, ay2) <= eps)
            | (_point_segment_distance2(bx2, by2, ax1, ay1, ax2, ay2) <= eps)
            | (_point_segment_distance2(ax1, ay1, bx1, by1, bx2, by2) <= eps)
            | (_point_segment_distance2(ax2, ay2, bx1, by1, bx2, by2) <= eps))
    return proper | near


def _is_simple(poly, eps) -> bool:
    n = poly.shape[0]
    a, b = poly, np.roll(poly, -1, axis=0)
    if np.any(np.hypot(*(b - a).T) <= eps):
        return False
    touch = _segments_touch(a, b, a, b, eps)
    i, j = np.triu_indices(n, 1)
    adjacent = (j == i + 1) | ((i == 0) & (j == n - 1))
    return not np.any(touch[i[~adjacent], j[~adjacent]])


def convex_hull(points) -> np.ndarray:
    """Counter-clockwise convex hull (Andrew's monotone chain), no collinear points."""
    pts = np.unique(np.asarray(points, dtype=float).reshape(-1, 2), axis=0)
    if pts.shape[0] <= 2:
        return pts

    def half(seq):
        out = []
        for p in seq:
            while len(out) >= 2 and _cross(out[-1][0] - out[-2][0], out[-1][1] - out[-2][1],
                                           p[0] - out[-1][0], p[1] - out[-1][1]) <= 0:
                out.pop()
            out.append(p)
        return out

    rows = [tuple(p) for p in pts]
    lower, upper = half(rows), half(rows[::-1])
    return np.array(lower[:-1] + upper[:-1], dtype=float)


# --------------------------------------------------------------------------
# Appendix A, literally: walking the graph for polygons.


def normalize_polygon(node_ids) -> tuple[int, ...]:
    """Rotates a polygon (a cycle of node numbers) to start at its minimum node.

    If the minimum appears more than once (a keyhole ring), the
    lexicographically smallest of those rotations is used, so that equal
    cycles always compare equal.
    """
    ids = [int(i) for i in node_ids]
    if not ids:
        return ()
    low = min(ids)
    rotations = [tuple(ids[k:] + ids[:k]) for k, v in enumerate(ids) if v == low]
    return min(rotations)


def unique_polygons(polygons) -> list[tuple[int, ...]]:
    """Normalises every polygon and drops the repeats, keeping first-found order."""
    seen, out = set(), []
    for polygon in polygons:
        key = normalize_polygon(polygon)
        if key and key not in seen:
            seen.add(key)
            out.append(key)
    return out


def _next_half_edges(nodes, edges):
    """Half-edge arrays of the smallest-angle walk.

    Half-edge 2e runs edges[e, 0] -> edges[e, 1], half-edge 2e + 1 the other
    way. nxt[h] is the half-edge leaving h's head with the smallest angle,
    measured clockwise, from the edge back to h's tail.
    """
    num_edges = edges.shape[0]
    org = edges.reshape(-1)
    dst = edges[:, ::-1].reshape(-1)
    vec = nodes[dst] - nodes[org]
    ang = np.arctan2(vec[:, 1], vec[:, 0])
    order = np.lexsort((ang, org))
    pos = np.empty(2 * num_edges, dtype=np.int64)
    pos[order] = np.arange(2 * num_edges)
    start = np.searchsorted(org[order], np.arange(nodes.shape[0] + 1))
    twin_pos = pos[np.arange(2 * num_edges) ^ 1]
    prev = np.where(twin_pos > start[dst], twin_pos - 1, start[dst + 1] - 1)
    return org, dst, order[prev]


def find_polygons_by_walking(nodes, edges) -> list[tuple[int, ...]]:
    """Appendix A's polygon search, as written, for cross-checking.

    From every node, along every connection, walk with the smallest-angle rule
    until the walk returns to its starting connection; normalise each polygon
    to start at its minimum node number and remove the duplicates. The result
    includes the clockwise outer polygon of each connected part.
    """
    nodes = np.asarray(nodes, dtype=float).reshape(-1, 2)
    edges = np.asarray(edges, dtype=np.int64).reshape(-1, 2)
    if edges.shape[0] == 0:
        return []
    org, _, nxt = _next_half_edges(nodes, edges)
    found = []
    for first in range(org.size):
        ring, h = [], first
        for _ in range(org.size + 1):
            ring.append(int(org[h]))
            h = int(nxt[h])
            if h == first:
                break
        else:
            raise _GeometryError("walk did not return to its start")
        found.append(ring)
    return unique_polygons(found)


# --------------------------------------------------------------------------
# Building the combined graph.


def _label_components(n, a, b):
    """Connected-component labels (the smallest member) of n items joined by pairs."""
    lab = np.arange(n)
    if a.size == 0:
        return lab
    while True:
        la, lb = lab[a], lab[b]
        differ = la != lb
        if not np.any(differ):
            return lab
        la, lb = la[differ], lb[differ]
        low = np.minimum(la, lb)
        np.minimum.at(lab, la, low)
        np.minimum.at(lab, lb, low)
        while True:
            jumped = lab[lab]
            if np.array_equal(jumped, lab):
                break
            lab = jumped


def _unique_rows_first(rows):
    """Indices of the first occurrence of each distinct row, in original order."""
    order = np.lexsort(rows.T[::-1])
    srt = rows[order]
    new = np.ones(srt.shape[0], dtype=bool)
    new[1:] = np.any(srt[1:] != srt[:-1], axis=1)
    return np.sort(order[new])


def _candidate_pairs(lo, hi):
    """Index pairs i < j whose boxes [lo, hi] overlap (sweep over x)."""
    num = lo.shape[0]
    order = np.argsort(lo[:, 0], kind="stable")
    xlo = lo[order, 0]
    end = np.searchsorted(xlo, hi[order, 0], side="right")
    count = np.maximum(end - np.arange(num) - 1, 0)
    total = int(count.sum())
    if total == 0:
        return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)
    first = np.repeat(np.arange(num), count)
    offset = np.arange(total) - np.repeat(np.cumsum(count) - count, count)
    second = first + 1 + offset
    i, j = order[first], order[second]
    ok = (lo[i, 1] <= hi[j, 1]) & (lo[j, 1] <= hi[i, 1])
    i, j = i[ok], j[ok]
    return np.minimum(i, j), np.maximum(i, j)


def _node_segments(segments, eps):
    """Cuts segments at all crossings and touchings; returns (nodes, edges).

    Node numbers follow first appearance: the segments' own end points in
    segment order, then the intersection nodes.
    """
    seg = np.asarray(segments, dtype=float).reshape(-1, 4)
    seg = seg[np.hypot(seg[:, 2] - seg[:, 0], seg[:, 3] - seg[:, 1]) > eps]
    if seg.shape[0] == 0:
        return np.zeros((0, 2)), np.zeros((0, 2), dtype=np.int64)
    # Drop exact duplicates (either direction), keeping first-appearance order.
    swap = (seg[:, 0] > seg[:, 2]) | ((seg[:, 0] == seg[:, 2]) & (seg[:, 1] > seg[:, 3]))
    canon = np.where(swap[:, None], seg[:, [2, 3, 0, 1]], seg)
    seg = seg[_unique_rows_first(canon)]
    num = seg.shape[0]
    p, q = seg[:, :2], seg[:, 2:]
    d = q - p
    length = np.hypot(d[:, 0], d[:, 1])
    i, j = _candidate_pairs(np.minimum(p, q) - eps, np.maximum(p, q) + eps)
    split_seg, split_t, split_xy = [], [], []
    if i.size:
        # Cheap rejection: one segment strictly and clearly on one side of the
        # other, or two segments that share an end point and are not collinear.
        px, py, qx, qy = p[:, 0], p[:, 1], q[:, 0], q[:, 1]
        dx, dy = d[:, 0], d[:, 1]
        pix, piy, pjx, pjy = px[i], py[i], px[j], py[j]
        qix, qiy, qjx, qjy = qx[i], qy[i], qx[j], qy[j]
        dix, diy, djx, djy = dx[i], dy[i], dx[j], dy[j]
        e1, e2 = eps * length[i], eps * length[j]
        c1 = dix * (pjy - piy) - diy * (pjx - pix)
        c2 = dix * (qjy - piy) - diy * (qjx - pix)
        c3 = djx * (piy - pjy) - djy * (pix - pjx)
        c4 = djx * (qiy - pjy) - djy * (qix - pjx)
        apart = (((c1 > e1) & (c2 > e1)) | ((c1 < -e1) & (c2 < -e1))
                 | ((c3 > e2) & (c4 > e2)) | ((c3 < -e2) & (c4 < -e2)))
        shared = (((pix == pjx) & (piy == pjy)) | ((pix == qjx) & (piy == qjy))
                  | ((qix == pjx) & (qiy == pjy)) | ((qix == qjx) & (qiy == qjy)))
        collinear = ((np.abs(c1) <= e1) & (np.abs(c2) <= e1)) | (
            (np.abs(c3) <= e2) & (np.abs(c4) <= e2))
        near = ~apart & ~(shared & ~collinear)
        i, j = i[near], j[near]
    if i.size:
        p1, d1, l1 = p[i], d[i], length[i]
        p2, d2, l2 = p[j], d[j], length[j]
        w = p2 - p1
        den = _cross(d1[:, 0], d1[:, 1], d2[:, 0], d2[:, 1])
        parallel = np.abs(den) <= 1e-12 * l1 * l2
        safe = np.where(parallel, 1.0, den)
        t = _cross(w[:, 0], w[:, 1], d2[:, 0], d2[:, 1]) / safe
        s = _cross(w[:, 0], w[:, 1], d1[:, 0], d1[:, 1]) / safe
        proper = (~parallel & (t * l1 > eps) & ((1 - t) * l1 > eps)
                  & (s * l2 > eps) & ((1 - s) * l2 > eps))
        if np.any(proper):
            x = p1[proper] + t[proper, None] * d1[proper]
            split_seg += [i[proper], j[proper]]
            split_t += [t[proper], s[proper]]
            split_xy += [x, x]
        # End points lying on the other segment (T-junctions, overlaps).
        for ends, on, base, dirn, ln in (
                (p2, i, p1, d1, l1), (p2 + d2, i, p1, d1, l1),
                (p1, j, p2, d2, l2), (p1 + d1, j, p2, d2, l2)):
            rel = ends - base
            dist = np.abs(_cross(dirn[:, 0], dirn[:, 1], rel[:, 0], rel[:, 1])) / ln
            close = np.flatnonzero(dist <= eps)
            if close.size == 0:
                continue
            tt = np.sum(rel[close] * dirn[close], axis=1) / (ln[close] * ln[close])
            lc = ln[close]
            hit = (tt * lc > eps) & ((1 - tt) * lc > eps)
            if np.any(hit):
                split_seg.append(on[close[hit]])
                split_t.append(tt[hit])
                split_xy.append(ends[close[hit]])
    ent_seg = np.concatenate([np.arange(num), np.arange(num), *split_seg])
    ent_t = np.concatenate([np.zeros(num), np.ones(num), *split_t])
    ent_xy = np.concatenate([p, q, *split_xy])
    # Rank for node numbering: own end points in segment order, then intersections.
    ent_rank = np.concatenate([2 * np.arange(num), 2 * np.arange(num) + 1,
                               np.arange(2 * num, ent_seg.size)])
    # Merge coincident points exactly, then within eps.
    cplx = np.ascontiguousarray(ent_xy).view(np.complex128).reshape(-1)
    uniq, inverse = np.unique(cplx, return_inverse=True)
    inverse = inverse.reshape(-1)
    uxy = np.column_stack([uniq.real, uniq.imag])
    pairs = cKDTree(uxy).query_pairs(eps, output_type="ndarray")
    label = _label_components(uxy.shape[0], pairs[:, 0], pairs[:, 1])
    cluster = label[inverse]
    # Node number of a cluster: the lowest rank among its entries.
    big = np.iinfo(np.int64).max
    best = np.full(uxy.shape[0], big)
    np.minimum.at(best, cluster, ent_rank)
    used = np.flatnonzero(best < big)
    used = used[np.argsort(best[used])]
    node_of_cluster = np.full(uxy.shape[0], -1)
    node_of_cluster[used] = np.arange(used.size)
    rep_entry = np.empty(ent_rank.size, dtype=np.int64)
    rep_entry[ent_rank] = np.arange(ent_rank.size)
    nodes = ent_xy[rep_entry[best[used]]]
    ent_node = node_of_cluster[cluster]
    order = np.lexsort((ent_t, ent_seg))
    same = ent_seg[order[1:]] == ent_seg[order[:-1]]
    a = ent_node[order[:-1][same]]
    b = ent_node[order[1:][same]]
    keep = a != b
    lo_id, hi_id = np.minimum(a[keep], b[keep]), np.maximum(a[keep], b[keep])
    if lo_id.size == 0:
        return nodes[:0], np.zeros((0, 2), dtype=np.int64)
    _, first = np.unique(lo_id * (used.size + 1) + hi_id, return_index=True)
    first = np.sort(first)
    return _compress(nodes, np.column_stack([lo_id[first], hi_id[first]]))


def _compress(nodes, edges):
    """Drops nodes without edges, keeping the order of the rest."""
    used = np.zeros(nodes.shape[0], dtype=bool)
    used[edges.reshape(-1)] = True
    if used.all():
        return nodes, edges
    new = np.cumsum(used) - 1
    return nodes[used], new[edges]


def _bridge(nodes, edges, labels, count, eps):
    """Joins each connected part to what lies left of it by a horizontal edge.

    From each part's leftmost node a ray runs in -x to the first node or edge
    of another part; a bridge edge is added along it (the hit edge is cut).
    Bridges go from each part to parts further left, so they form a forest and
    never cross. Returns (nodes, edges, parent) where parent[e] is the edge of
    the input that new edge e comes from (orientation kept), or -1 for bridges.
    """
    x, y = nodes[:, 0], nodes[:, 1]
    order = np.lexsort((y, x))
    comps, first = np.unique(labels[order], return_index=True)
    ea, eb = edges[:, 0], edges[:, 1]
    xa, ya, xb, yb = x[ea], y[ea], x[eb], y[eb]
    ecomp = labels[ea]
    ylo, yhi = np.minimum(ya, yb), np.maximum(ya, yb)
    cuts, bridges = [], []
    for comp, v in zip(comps, order[first], strict=True):
        v = int(v)
        vx, vy = x[v], y[v]
        best_x, target = -np.inf, None
        cand = np.flatnonzero((ecomp != comp) & (ylo <= vy) & (vy <= yhi) & (ya != yb))
        if cand.size:
            xh = xa[cand] + (vy - ya[cand]) * (xb[cand] - xa[cand]) / (yb[cand] - ya[cand])
            ok = xh < vx - eps
            if np.any(ok):
                k = int(np.argmax(np.where(ok, xh, -np.inf)))
                best_x, target = xh[k], ("edge", int(cand[k]))
        hits = np.flatnonzero((labels != comp) & (np.abs(y - vy) <= eps) & (x < vx - eps))
        if hits.size:
            k = int(hits[np.argmax(x[hits])])
            if x[k] >= best_x - eps:
                best_x, target = x[k], ("node", k)
        if target is None:
            continue
        if target[0] == "node":
            bridges.append((v, target[1]))
            continue
        e = target[1]
        point = np.array([best_x, vy])
        if np.hypot(*(point - nodes[ea[e]])) <= eps:
            bridges.append((v, int(ea[e])))
        elif np.hypot(*(point - nodes[eb[e]])) <= eps:
            bridges.append((v, int(eb[e])))
        else:
            cuts.append((e, point, v))
    new_nodes = [nodes]
    next_id = nodes.shape[0]
    by_edge = {}
    for e, point, v in cuts:
        by_edge.setdefault(e, []).append((point, v))
    out_edges, parent = [], []
    replaced = np.zeros(edges.shape[0], dtype=bool)
    for e, items in by_edge.items():
        a, b = int(ea[e]), int(eb[e])
        dvec = nodes[b] - nodes[a]
        items.sort(key=lambda it, a=a, dvec=dvec: float(np.dot(it[0] - nodes[a], dvec)))
        chain, last_point = [a], None
        for point, v in items:
            if last_point is not None and np.hypot(*(point - last_point)) <= eps:
                bridges.append((v, chain[-1]))
                continue
            new_nodes.append(point[None, :])
            chain.append(next_id)
            bridges.append((v, next_id))
            next_id += 1
            last_point = point
        chain.append(b)
        for u, w in itertools.pairwise(chain):
            out_edges.append((u, w))
            parent.append(e)
        replaced[e] = True
    keep = np.flatnonzero(~replaced)
    all_edges = [edges[keep]]
    all_parent = [keep]
    if out_edges:
        all_edges.append(np.array(out_edges, dtype=np.int64))
        all_parent.append(np.array(parent, dtype=np.int64))
    if bridges:
        all_edges.append(np.array(bridges, dtype=np.int64))
        all_parent.append(np.full(len(bridges), -1, dtype=np.int64))
    return (np.concatenate(new_nodes), np.concatenate(all_edges),
            np.concatenate(all_parent))


@dc.dataclass
class _Faces:
    nodes: np.ndarray
    edges: np.ndarray
    parent: np.ndarray      # per edge: the input edge it comes from, -1 for bridges
    org: np.ndarray         # per half-edge: tail node
    dst: np.ndarray         # per half-edge: head node
    nxt: np.ndarray         # per half-edge: the next half-edge of the walk
    face: np.ndarray        # per half-edge: the polygon (face) on its left
    first: np.ndarray       # per face: its lowest half-edge
    area: np.ndarray        # per face: signed area

    def cycle(self, f) -> list[int]:
        """The half-edges of face f in walk order."""
        h0 = int(self.first[f])
        out, h = [h0], int(self.nxt[h0])
        while h != h0:
            out.append(h)
            h = int(self.nxt[h])
        return out


def _walk(nodes, edges, parent=None) -> _Faces:
    """All polygons of the smallest-angle walk, each found once.

    Every directed edge lies on exactly one polygon; polygon labels come from
    pointer jumping along the walk (each half-edge takes the lowest index on
    its cycle), which is the appendix's normalise-and-deduplicate step done
    on half-edge numbers.
    """
    parent = np.arange(edges.shape[0]) if parent is None else parent
    org, dst, nxt = _next_half_edges(nodes, edges)
    lab = np.arange(org.size)
    jump = nxt.copy()
    span = 1
    while span < org.size:
        lab = np.minimum(lab, lab[jump])
        jump = jump[jump]
        span *= 2
    first, face = np.unique(lab, return_inverse=True)
    po, pd = nodes[org], nodes[dst]
    area = 0.5 * np.bincount(face, weights=po[:, 0] * pd[:, 1] - po[:, 1] * pd[:, 0],
                             minlength=first.size)
    return _Faces(nodes, edges, parent, org, dst, nxt, face.reshape(-1), first, area)


def _face_components(fc: _Faces):
    """(count, label per node) of the connected parts, via the faces."""
    num_faces = fc.first.size
    lab = _label_components(num_faces, fc.face[0::2], fc.face[1::2])
    roots, comp_of_face = np.unique(lab, return_inverse=True)
    node_comp = np.empty(fc.nodes.shape[0], dtype=np.int64)
    node_comp[fc.org] = comp_of_face.reshape(-1)[fc.face]
    return roots.size, node_comp


def _planar_faces(nodes, edges, eps) -> _Faces:
    """Bridges nested parts, walks all faces and checks Euler's formula."""
    if edges.shape[0] == 0:
        empty = np.zeros(0, dtype=np.int64)
        return _Faces(nodes, edges, empty, empty, empty, empty, empty, empty, np.zeros(0))
    fc = _walk(nodes, edges)
    count, node_comp = _face_components(fc)
    if nodes.shape[0] - edges.shape[0] + fc.first.size != 2 * count:
        raise _GeometryError("the combined graph is not planar (Euler check)")
    if count > 1:
        nodes, edges, parent = _bridge(nodes, edges, node_comp, count, eps)
        fc = _walk(nodes, edges, parent)
        count, _ = _face_components(fc)
        if nodes.shape[0] - edges.shape[0] + fc.first.size != 2 * count:
            raise _GeometryError("the bridged graph is not planar (Euler check)")
    return fc


# --------------------------------------------------------------------------
# Interior points (Appendix A) with a scan-line fallback.


def _scanline_point(ring, min_dist):
    """A point well inside a ring: the middle of its widest horizontal span."""
    ys = np.unique(ring[:, 1])
    if ys.size < 2:
        return None
    gaps = np.diff(ys)
    mids = 0.5 * (ys[:-1] + ys[1:])
    a, b = ring, np.roll(ring, -1, axis=0)
    best, best_width = None, 0.0
    for k in np.argsort(-gaps)[:4]:
        yy = mids[k]
        straddle = (a[:, 1] > yy) != (b[:, 1] > yy)
        if not np.any(straddle):
            continue
        xs = np.sort(a[straddle, 0] + (yy - a[straddle, 1]) * (b[straddle, 0] - a[straddle, 0])
                     / (b[straddle, 1] - a[straddle, 1]))
        widths = xs[1::2] - xs[0::2]
        if widths.size == 0:
            continue
        m = int(np.argmax(widths))
        point = np.array([0.5 * (xs[2 * m] + xs[2 * m + 1]), yy])
        dist = float(np.min(_point_segment_distance(point[None, :], a, b)))
        if dist > min_dist and widths[m] > best_width:
            best, best_width = point, widths[m]
    return best


def _interior_points(fc: _Faces, faces, min_dist):
    """Interior points for the given faces; returns (points (F, 2), found (F,))."""
    num_faces = fc.first.size
    points = np.zeros((num_faces, 2))
    found = np.zeros(num_faces, dtype=bool)
    todo = np.zeros(num_faces, dtype=bool)
    todo[faces] = True
    if not np.any(todo):
        return points, found
    nodes, org, dst, nxt, face = fc.nodes, fc.org, fc.dst, fc.nxt, fc.face
    u, v, w = nodes[org], nodes[dst], nodes[dst[nxt]]
    turn = _cross(v[:, 0] - u[:, 0], v[:, 1] - u[:, 1], w[:, 0] - v[:, 0], w[:, 1] - v[:, 1])
    centroid = (u + v + w) / 3.0
    score = np.where(turn > 0, turn, -np.inf)
    order = np.lexsort((-score, face))
    start = np.searchsorted(face[order], np.arange(num_faces + 1))
    dy = v[:, 1] - u[:, 1]
    dy = np.where(dy == 0, 1.0, dy)
    hes = np.arange(face.size)
    for attempt in range(3):
        pick = start[:-1] + attempt
        ok = todo & (pick < start[1:])
        if not np.any(ok):
            break
        chosen = order[np.minimum(pick, order.size - 1)]
        ok &= np.isfinite(score[chosen])
        cand = centroid[chosen]
        if attempt:
            hes = hes[todo[face[hes]]]
        hf = face[hes]
        c = cand[hf]
        uu, vv = u[hes], v[hes]
        straddle = (uu[:, 1] > c[:, 1]) != (vv[:, 1] > c[:, 1])
        xint = uu[:, 0] + (c[:, 1] - uu[:, 1]) * (vv[:, 0] - uu[:, 0]) / dy[hes]
        crossings = np.bincount(hf, weights=straddle & (c[:, 0] < xint), minlength=num_faces)
        dist = _point_segment_distance2(c[:, 0], c[:, 1], uu[:, 0], uu[:, 1], vv[:, 0], vv[:, 1])
        dmin = np.full(num_faces, np.inf)
        np.minimum.at(dmin, hf, dist)
        good = ok & (crossings % 2 == 1) & (dmin > min_dist)
        points[good] = cand[good]
        found |= good
        todo &= ~good
    for f in np.flatnonzero(todo):
        ring = nodes[org[fc.cycle(f)]]
        point = _scanline_point(ring, min_dist)
        if point is not None and points_in_polygon(point[None, :], ring)[0]:
            points[f] = point
            found[f] = True
    return points, found


# --------------------------------------------------------------------------
# Scanner rings.


@dc.dataclass
class _Ring:
    origin: np.ndarray
    theta: np.ndarray       # bearings of the kept nodes (increasing)
    r: np.ndarray           # ranges of the kept nodes (0 = at the sensor)
    q: np.ndarray           # kept node positions relative to the origin
    kept: np.ndarray        # bool per beam
    r_beams: np.ndarray | None = None   # the ring's range at every beam's bearing

    def vertices(self) -> np.ndarray:
        """The closed ring: sensor, kept nodes in beam order (sensor implied last)."""
        return np.vstack([self.origin[None, :], self.origin + self.q])

    def segments(self) -> np.ndarray:
        v = self.vertices()
        w = np.vstack([v[1:], v[:1]])
        keep = np.any(v != w, axis=1)
        return np.hstack([v[keep], w[keep]])

    def sees(self, points) -> np.ndarray:
        """True where points lie inside the ring (in the FOV, closer than the range)."""
        pts = np.asarray(points, dtype=float).reshape(-1, 2)
        if self.theta.size < 2:
            return np.zeros(pts.shape[0], dtype=bool)
        rel = pts - self.origin
        phi = np.arctan2(rel[:, 1], rel[:, 0])
        phi = self.theta[0] + np.mod(phi - self.theta[0], 2 * math.pi)
        infov = (phi <= self.theta[-1]) & (np.hypot(rel[:, 0], rel[:, 1]) > 0)
        k = np.clip(np.searchsorted(self.theta, phi, side="right") - 1, 0, self.theta.size - 2)
        a, b = self.q[k], self.q[k + 1]
        side = _cross(b[:, 0] - a[:, 0], b[:, 1] - a[:, 1],
                      rel[:, 0] - a[:, 0], rel[:, 1] - a[:, 1])
        return infov & (side > 0) & (self.r[k] > 0) & (self.r[k + 1] > 0)


class _Ctx:
    def __init__(self, params: OcclusionParams, poly: np.ndarray, origins, eps: float):
        self.params = params
        self.eps = eps
        self.tol = float(params.range_merge_tolerance)
        self.poly = poly
        self.poly_next = np.roll(poly, -1, axis=0)
        pts = np.vstack([poly] + [np.asarray(o, float).reshape(1, 2) for o in origins])
        self.lo = pts.min(axis=0) - params.box_margin
        self.hi = pts.max(axis=0) + params.box_margin
        self.max_span = math.radians(params.max_merge_span_deg)


def _box_exit(origin, u, lo, hi):
    with np.errstate(divide="ignore", invalid="ignore"):
        tx = np.where(u[:, 0] > 0, (hi[0] - origin[0]) / u[:, 0],
                      np.where(u[:, 0] < 0, (lo[0] - origin[0]) / u[:, 0], np.inf))
        ty = np.where(u[:, 1] > 0, (hi[1] - origin[1]) / u[:, 1],
                      np.where(u[:, 1] < 0, (lo[1] - origin[1]) / u[:, 1], np.inf))
    return np.minimum(tx, ty)


def _effective_ranges(ranges, max_range, r_box, eps):
    r = np.array(ranges, dtype=float)
    r = np.where(np.isposinf(r), max_range, r)
    unknown = ~np.isfinite(r) | (r <= eps)
    r = np.minimum(np.minimum(r, max_range), r_box)
    r[unknown] = 0.0
    return r, int(np.count_nonzero(unknown))


def _polyline_ranges(u, idx, qk, rk):
    """The reduced ring's range along every beam direction u."""
    n = u.shape[0]
    if idx.size == 1:
        out = np.zeros(n)
        out[idx] = rk
        return out
    seg = np.clip(np.searchsorted(idx, np.arange(n), side="right") - 1, 0, idx.size - 2)
    a, b = qk[seg], qk[seg + 1]
    d = b - a
    den = _cross(u[:, 0], u[:, 1], d[:, 0], d[:, 1])
    num = _cross(a[:, 0], a[:, 1], d[:, 0], d[:, 1])
    with np.errstate(divide="ignore", invalid="ignore"):
        rho = num / den
    bad = (rk[seg] <= 0) | (rk[seg + 1] <= 0) | ~np.isfinite(rho)
    rho = np.where(bad, 0.0, np.maximum(rho, 0.0))
    rho[idx] = rk
    return rho


def _chord_ok(i, j, theta, r, q, u, pabs, ctx, outside_count):
    """-1 when beams i..j may be replaced by the chord i-j, else the index to keep."""
    if theta[j] - theta[i] > ctx.max_span:
        return (i + j) // 2
    a, b = q[i], q[j]
    d = b - a
    uk = u[i + 1:j]
    den = _cross(uk[:, 0], uk[:, 1], d[0], d[1])
    rho = _cross(a[0], a[1], d[0], d[1]) / np.where(den > 0, den, np.nan)
    dev = r[i + 1:j] - rho     # > 0: the chord is closer than the measurement
    if np.all((dev >= -ctx.eps) & (dev <= ctx.tol)):
        return -1
    if outside_count[j + 1] - outside_count[i] == j - i + 1 and np.all(np.isfinite(dev)):
        chain = pabs[i:j + 1]
        s1 = np.vstack([chain[:-1], chain[-1:]])
        s2 = np.vstack([chain[1:], chain[:1]])
        if (not np.any(_segments_touch(s1, s2, ctx.poly, ctx.poly_next, ctx.eps))
                and not np.any(points_in_polygon(ctx.poly, chain))):
            return -1
    worst = np.where(np.isfinite(dev), np.abs(dev), np.inf)
    return i + 1 + int(np.argmax(worst))


def _locally_removable(theta, r, q, u, origin, ctx, k):
    """For beams k (not first or last): may each go while both neighbours stay?

    The same rules as _chord_ok, for the chord (k - 1, k + 1).
    """
    if k.size == 0:
        return np.zeros(0, dtype=bool)
    a, b = q[k - 1], q[k + 1]
    d = b - a
    uk = u[k]
    den = _cross(uk[:, 0], uk[:, 1], d[:, 0], d[:, 1])
    with np.errstate(divide="ignore", invalid="ignore"):
        rho = _cross(a[:, 0], a[:, 1], d[:, 0], d[:, 1]) / np.where(den > 0, den, np.nan)
    dev = r[k] - rho
    ok = (dev >= -ctx.eps) & (dev <= ctx.tol)
    # Outside the protected polygon: the triangle must not touch it.
    rest = np.flatnonzero(~ok & np.isfinite(dev))
    if rest.size:
        kk = k[rest]
        pa, pb, pc = origin + q[kk - 1], origin + q[kk], origin + q[kk + 1]
        inside_p = points_in_polygon(np.vstack([pa, pb, pc]), ctx.poly)
        out_all = ~inside_p.reshape(3, -1).any(axis=0)
        sel = np.flatnonzero(out_all)
        if sel.size:
            pa, pb, pc = pa[sel], pb[sel], pc[sel]
            poly, nxt = ctx.poly, ctx.poly_next
            touch = (np.any(_segments_touch(pa, pb, poly, nxt, ctx.eps), axis=1)
                     | np.any(_segments_touch(pb, pc, poly, nxt, ctx.eps), axis=1)
                     | np.any(_segments_touch(pc, pa, poly, nxt, ctx.eps), axis=1))
            s1 = _cross((pb - pa)[:, None, 0], (pb - pa)[:, None, 1],
                        poly[None, :, 0] - pa[:, None, 0], poly[None, :, 1] - pa[:, None, 1])
            s2 = _cross((pc - pb)[:, None, 0], (pc - pb)[:, None, 1],
                        poly[None, :, 0] - pb[:, None, 0], poly[None, :, 1] - pb[:, None, 1])
            s3 = _cross((pa - pc)[:, None, 0], (pa - pc)[:, None, 1],
                        poly[None, :, 0] - pc[:, None, 0], poly[None, :, 1] - pc[:, None, 1])
            inside = np.any(((s1 > 0) & (s2 > 0) & (s3 > 0)) | ((s1 < 0) & (s2 < 0) & (s3 < 0)),
                            axis=1)
            ok[rest[sel]] = ~touch & ~inside
    return (ok & (theta[k + 1] - theta[k - 1] <= ctx.max_span)
            & (r[k - 1] > 0) & (r[k + 1] > 0) & (r[k] > 0))


def _reduce(theta, r, q, u, origin, ctx, forced=None, on_background=None):
    """Keeps the nodes of one scan that the reduction rules cannot drop.

    on_background marks beams known to lie exactly on the background ring:
    runs of them between kept nodes are dropped without a test.
    """
    n = r.size
    keep = np.zeros(n, dtype=bool) if forced is None else forced.copy()
    keep[0] = keep[-1] = True
    zero = r <= 0
    if np.any(zero):
        before = _shift_right(zero, False)
        after = _shift_left(zero, False)
        keep |= zero & ~before          # one node at the sensor per unknown run
        keep |= ~zero & (before | after)
    idx = np.flatnonzero(keep)
    a, b = idx[:-1], idx[1:]
    long_piece = (b - a > 1) & ~zero[np.minimum(a + 1, n - 1)]
    if on_background is not None:
        off = _cumsum0(~on_background)
        long_piece &= (off[b] - off[a + 1]) > 0
    if not np.any(long_piece):
        return keep
    a, b = a[long_piece], b[long_piece]
    if on_background is not None:
        # A current scan: one vectorised pass over the runs that differ from the
        # background (people are short runs): drop a set of non-adjacent nodes,
        # each only if its two neighbours, which stay, allow it.
        # (Between two kept nodes the beams all differ or all match.)
        inner = np.zeros(n + 1, dtype=np.int64)
        np.add.at(inner, a + 1, 1)
        np.add.at(inner, b, -1)
        interior = np.cumsum(inner[:-1]) > 0
        cand = interior & ~keep
        idx = np.flatnonzero(cand)
        cand[idx] = _locally_removable(theta, r, q, u, origin, ctx, idx)
        even = cand & (np.arange(n) % 2 == 0)
        odd = cand & ~even & ~_shift_right(even, False) & ~_shift_left(even, False)
        return (keep | interior) & ~(even | odd)
    out = keep.copy()
    pabs = origin + q
    outside_count = _cumsum0(~points_in_polygon(pabs, ctx.poly))
    for start, stop in zip(a.tolist(), b.tolist(), strict=True):
        stack = [(start, stop)]
        while stack:
            i, j = stack.pop()
            if j - i < 2:
                continue
            m = _chord_ok(i, j, theta, r, q, u, pabs, ctx, outside_count)
            if m >= 0:
                out[m] = True
                stack.append((i, m))
                stack.append((m, j))
    return out


def _make_ring(origin, theta, u, r, kept, with_ranges=True) -> _Ring:
    idx = np.flatnonzero(kept)
    qk = r[idx, None] * u[idx]
    rk = r[idx]
    r_beams = _polyline_ranges(u, idx, qk, rk) if with_ranges else None
    return _Ring(origin, theta[idx], rk, qk, kept, r_beams)


class OcclusionCache:
    """Memoises the reduced background rings (the background rarely changes)."""

    def __init__(self, capacity: int = 16):
        self.capacity = capacity
        self._store: dict = {}

    def get(self, key, build):
        if key in self._store:
            return self._store[key]
        value = build()
        if len(self._store) >= self.capacity:
            self._store.pop(next(iter(self._store)))
        self._store[key] = value
        return value


_DEFAULT_CACHE = OcclusionCache()
_VALIDATED: set[str] = set()


def _rings_for(view: ScannerView, background: ScannerView, ctx: _Ctx, cache, flags):
    key = (background.ranges.tobytes(), view.angles.tobytes(), view.origin.tobytes(),
           view.max_range, ctx.lo.tobytes(), ctx.hi.tobytes(), ctx.poly.tobytes(),
           ctx.tol, ctx.eps, ctx.max_span)

    def build_background():
        u = np.column_stack([np.cos(view.angles), np.sin(view.angles)])
        r_box = _box_exit(view.origin, u, ctx.lo, ctx.hi)
        r_bg, unknown = _effective_ranges(background.ranges, view.max_range, r_box, ctx.eps)
        q = r_bg[:, None] * u
        kept = _reduce(view.angles, r_bg, q, u, view.origin, ctx)
        return _make_ring(view.origin, view.angles, u, r_bg, kept), unknown, u, r_box

    bg, bg_unknown, u, r_box = cache.get(key, build_background)
    if bg_unknown:
        flags.add("unknown_background_beams")
    r_now, unknown = _effective_ranges(view.ranges, view.max_range, r_box, ctx.eps)
    if unknown:
        flags.add("unknown_beams")
    r_bg = bg.r_beams
    r_cur = np.minimum(r_now, r_bg)
    same = r_cur >= r_bg - ctx.tol
    r_cur[same] = r_bg[same]
    differs = ~same
    neighbour = _shift_right(differs, False) | _shift_left(differs, False)
    forced = bg.kept | (same & neighbour)
    q = r_cur[:, None] * u
    kept = _reduce(view.angles, r_cur, q, u, view.origin, ctx, forced, same)
    return _make_ring(view.origin, view.angles, u, r_cur, kept, with_ranges=False), bg


# --------------------------------------------------------------------------
# The computation.


def _fallback(poly, area_p, reason, flags=()) -> OcclusionResult:
    return OcclusionResult(
        static=[], dynamic=[poly.copy()], static_areas=[], dynamic_areas=[area_p],
        static_area=0.0, dynamic_area=area_p, protected_area=area_p, fallback=True,
        flags=(*sorted(set(flags)), f"fallback: {reason}"))


def _drop_straight_vertices(ring, eps):
    """Removes vertices within eps of the chord between their neighbours.

    Each pass drops only non-adjacent vertices, so that every removal is
    checked against neighbours that stay; passes repeat until none is left.
    """
    while ring.shape[0] > 3:
        prev = np.empty_like(ring)
        prev[1:], prev[0] = ring[:-1], ring[-1]
        nxt = np.empty_like(ring)
        nxt[:-1], nxt[-1] = ring[1:], ring[0]
        w = nxt - prev
        span = np.hypot(w[:, 0], w[:, 1])
        rel = ring - prev
        dist = np.abs(w[:, 0] * rel[:, 1] - w[:, 1] * rel[:, 0]) / np.where(span > 0, span, 1.0)
        ahead = (rel * w).sum(axis=1)
        straight = (span > 0) & (dist <= eps) & (ahead > 0) & (ahead < span * span)
        if not np.any(straight):
            break
        index = np.flatnonzero(straight)
        pick = index[np.r_[True, np.diff(index) > 1]] if index.size > 1 else index
        if pick.size > 1 and pick[0] == 0 and pick[-1] == ring.shape[0] - 1:
            pick = pick[:-1]
        if ring.shape[0] - pick.size < 3:
            break
        keep = np.ones(ring.shape[0], dtype=bool)
        keep[pick] = False
        ring = ring[keep]
    return ring


def _ring_output(fc: _Faces, f, eps):
    """Face f as a ring starting at its minimum node number, straight vertices removed."""
    ids = fc.org[fc.cycle(f)]
    starts = np.flatnonzero(ids == ids.min())
    s0 = int(starts[0])
    if starts.size > 1:
        s0 = int(min(starts, key=lambda s: ids[s:].tolist() + ids[:s].tolist()))
    if s0:
        ids = np.concatenate((ids[s0:], ids[:s0]))
    return _drop_straight_vertices(fc.nodes[ids], eps)


def _label_faces(fc: _Faces, cur_rings, bg_rings, ctx, flags):
    """Label per face (visible, STATIC or DYNAMIC), and the area check."""
    eps = ctx.eps
    num_faces = fc.first.size
    area_eps = 100.0 * eps * eps
    bounded = np.flatnonzero(fc.area > area_eps)
    points, found = _interior_points(fc, bounded, 4.0 * eps)
    cls = np.full(num_faces, _VISIBLE, dtype=np.int64)
    labelled = np.flatnonzero(found)
    area_in = 0.0
    if labelled.size:
        pts = points[labelled]
        in_p = points_in_polygon(pts, ctx.poly)
        vis_bg = np.zeros(labelled.size, dtype=bool)
        vis_now = np.zeros(labelled.size, dtype=bool)
        for ring in bg_rings:
            vis_bg |= ring.sees(pts)
        for ring in cur_rings:
            vis_now |= ring.sees(pts)
        c = np.where(~vis_bg, STATIC, np.where(~vis_now, DYNAMIC, _VISIBLE))
        cls[labelled] = np.where(in_p, c, _VISIBLE)
        area_in = float(np.sum(fc.area[labelled[in_p]]))
    area_p = polygon_area(ctx.poly)
    slack = 1e-7 * area_p + 1e3 * eps * eps
    unlabelled = np.zeros(num_faces, dtype=bool)
    unlabelled[bounded] = True
    unlabelled[labelled] = False
    if area_in > area_p + slack or (
            area_in + float(np.sum(fc.area[unlabelled])) < area_p - slack):
        raise _GeometryError("faces inside the protected polygon do not tile it")
    # Degenerate faces (no checked interior point) take a neighbour's label.
    tiny = ~found & (fc.area > -area_eps)
    tiny = np.flatnonzero(tiny)
    if tiny.size:
        flags.add("degenerate_faces")
        known = np.zeros(num_faces, dtype=bool)
        known[labelled] = True
        known[fc.area <= -area_eps] = True
        he_len = np.hypot(*(fc.nodes[fc.dst] - fc.nodes[fc.org]).T)
        for _ in range(4):
            pending = tiny[~known[tiny]]
            if pending.size == 0:
                break
            for f in pending:
                hs = np.flatnonzero(fc.face == f)
                nb = fc.face[hs ^ 1]
                good = known[nb] & (nb != f)
                if np.any(good):
                    k = int(np.argmax(np.where(good, he_len[hs], -1.0)))
                    cls[f] = cls[nb[k]]
                    known[f] = True
    return cls


def _dissolve(fc: _Faces, cls, ctx, flags):
    """Merges adjacent faces of one label; returns [(ring, area)] per label."""
    eps = ctx.eps
    area_eps = 100.0 * eps * eps
    num_faces = fc.first.size
    f_left, f_right = fc.face[0::2], fc.face[1::2]
    removed = cls[f_left] == cls[f_right]
    region = _label_components(num_faces, f_left[removed], f_right[removed])
    keep = np.flatnonzero(~removed)
    static, dynamic = [], []
    if keep.size == 0:
        return static, dynamic
    nodes, edges = _compress(fc.nodes, fc.edges[keep])
    out = _walk(nodes, edges)
    # The merged region on the left of every half-edge of the new walk.
    he_region = np.empty(out.org.size, dtype=np.int64)
    he_region[0::2] = region[f_left[keep]]
    he_region[1::2] = region[f_right[keep]]
    num_out = out.first.size
    face_region = he_region[out.first]
    lo = np.full(num_out, np.iinfo(np.int64).max)
    np.minimum.at(lo, out.face, he_region)
    if np.any(lo != face_region):
        raise _GeometryError("a merged polygon borders two regions")
    region_area = np.bincount(region, weights=fc.area * (fc.area > area_eps), minlength=num_faces)
    walk_area = np.bincount(face_region, weights=out.area, minlength=num_faces)
    wanted = np.flatnonzero((cls[np.arange(num_faces)] != _VISIBLE)
                            & (region == np.arange(num_faces)))
    dropped = False
    for reg in wanted:
        cycles = np.flatnonzero(face_region == reg)
        if cycles.size == 0:
            continue
        area = float(walk_area[reg])
        if abs(area - region_area[reg]) > 1e-6 * max(1.0, abs(region_area[reg])):
            raise _GeometryError("a merged region's boundary does not match its faces")
        if area <= area_eps:
            continue
        if area < ctx.params.min_region_area:
            dropped = True
            continue
        outer = cycles[out.area[cycles] > 0]
        if outer.size != 1:
            raise _GeometryError("a merged region without exactly one outer boundary")
        if cycles.size == 1:
            ring = _ring_output(out, int(outer[0]), eps)
        else:
            ring = _keyhole(out, cycles, int(outer[0]), eps)
        (static if cls[reg] == STATIC else dynamic).append((ring, area))
    if dropped:
        flags.add("small_regions_dropped")
    return static, dynamic


def _keyhole(out: _Faces, cycles, outer, eps):
    """One ring for a region with holes: its boundary cycles joined by bridges.

    The region is the face, after bridging, on the left of a half-edge of its
    outer boundary (not simply the largest face: a hole can be larger).
    """
    hes = np.concatenate([np.asarray(out.cycle(int(c))) for c in cycles])
    edge_ids = np.unique(hes // 2)
    nodes, edges = _compress(out.nodes, out.edges[edge_ids])
    fc = _planar_faces(nodes, edges, eps)
    h = int(out.first[outer])
    sub_edge = int(np.searchsorted(edge_ids, h // 2))
    new_edge = int(np.flatnonzero(fc.parent == sub_edge)[0])
    face = int(fc.face[2 * new_edge + (h % 2)])
    if abs(fc.area[face] - float(np.sum(out.area[cycles]))) > 1e-6 * max(1.0, fc.area[face]):
        raise _GeometryError("a keyhole ring does not match its region")
    return _ring_output(fc, face, eps)


def _compute(views, backgrounds, params, poly, cache, eps, flags) -> OcclusionResult:
    ctx = _Ctx(params, poly, [v.origin for v in views], eps)
    cur_rings, bg_rings = [], []
    for view, background in zip(views, backgrounds, strict=True):
        if view.angles.size == 0:
            continue
        cur, bg = _rings_for(view, background, ctx, cache, flags)
        cur_rings.append(cur)
        bg_rings.append(bg)
    segments = [ring.segments() for ring in cur_rings + bg_rings]
    segments.append(np.hstack([poly, np.roll(poly, -1, axis=0)]))
    nodes, edges = _node_segments(np.vstack(segments), eps)
    fc = _planar_faces(nodes, edges, eps)
    cls = _label_faces(fc, cur_rings, bg_rings, ctx, flags)
    static, dynamic = _dissolve(fc, cls, ctx, flags)
    area_p = polygon_area(poly)
    return OcclusionResult(
        static=[s[0] for s in static], dynamic=[d[0] for d in dynamic],
        static_areas=[s[1] for s in static], dynamic_areas=[d[1] for d in dynamic],
        static_area=float(sum(s[1] for s in static)),
        dynamic_area=float(sum(d[1] for d in dynamic)),
        protected_area=area_p, fallback=False, flags=tuple(sorted(flags)),
        num_nodes=int(fc.nodes.shape[0]), num_faces=int(fc.first.size))


def compute_occlusion(views, background_views=None, params: OcclusionParams | None = None,
                      cache: OcclusionCache | None = None) -> OcclusionResult:
    """Static and dynamic occluded regions inside the protected polygon.

    views: the current ScannerView of each scanner. background_views: the
    background scan of each scanner, same order, origin and beam angles; None
    means an empty background (all +inf), so that static occlusion is only what
    lies outside every FOV or beyond max range. Raises ValueError only for
    invalid params or mismatched inputs; geometry never raises (see the module
    docstring for the conservative fallback).
    """
    params = params if params is not None else OcclusionParams()
    key = repr(params)
    if key not in _VALIDATED:
        params.validate()
        if len(_VALIDATED) > 64:
            _VALIDATED.clear()
        _VALIDATED.add(key)
    poly = params.polygon()
    area_p = polygon_area(poly)
    views = list(views)
    if background_views is None:
        backgrounds = [ScannerView(v.origin, v.angles, np.full(v.angles.size, np.inf),
                                   v.max_range) for v in views]
    else:
        backgrounds = list(background_views)
        if len(backgrounds) != len(views):
            raise ValueError(f"{len(views)} views but {len(backgrounds)} background views")
        for v, b in zip(views, backgrounds, strict=True):
            if b.angles.shape != v.angles.shape or not (
                    (np.array_equal(b.angles, v.angles) or np.allclose(b.angles, v.angles))
                    and (np.array_equal(b.origin, v.origin) or np.allclose(b.origin, v.origin))):
                raise ValueError("a background view must share its scanner's origin and angles")
    if not params.enabled:
        return OcclusionResult(protected_area=area_p, flags=("disabled",))
    cache = cache if cache is not None else _DEFAULT_CACHE
    eps = float(params.epsilon)
    flags: set[str] = set()
    try:
        try:
            return _compute(views, backgrounds, params, poly, cache, eps, flags)
        except _GeometryError:
            flags.add("retried")
            return _compute(views, backgrounds, params, poly, cache, 100.0 * eps, flags)
    except Exception as exc:  # noqa: BLE001 - geometry must never raise
        return _fallback(poly, area_p, f"{type(exc).__name__}: {exc}", flags)


# --------------------------------------------------------------------------
# The grid cross-check.


def points_visible(views, points) -> np.ndarray:
    """True where any scanner sees the point: inside its FOV and closer than the
    raw range of the nearest beam (+inf reads as max_range, NaN as unknown)."""
    pts = np.asarray(points, dtype=float).reshape(-1, 2)
    visible = np.zeros(pts.shape[0], dtype=bool)
    for view in views:
        ang = view.angles
        if ang.size == 0:
            continue
        rel = pts - view.origin
        dist = np.hypot(rel[:, 0], rel[:, 1])
        phi = np.arctan2(rel[:, 1], rel[:, 0])
        phi = ang[0] + np.mod(phi - ang[0], 2 * math.pi)
        infov = phi <= ang[-1]
        k = np.clip(np.searchsorted(ang, phi), 1, max(ang.size - 1, 1))
        if ang.size > 1:
            k = np.where(np.abs(ang[k - 1] - phi) <= np.abs(ang[k] - phi), k - 1, k)
        else:
            k = np.zeros_like(k)
        r = np.where(np.isposinf(view.ranges), view.max_range, view.ranges)
        r = np.where(np.isnan(r), -np.inf, np.minimum(r, view.max_range))[k]
        visible |= infov & (dist > 0) & (dist < r)
    return visible


@dc.dataclass
class GridOcclusion:
    """Point-sampled occlusion on a regular grid over the protected polygon."""

    xs: np.ndarray
    ys: np.ndarray
    inside: np.ndarray      # (len(ys), len(xs)) bool
    static: np.ndarray
    dynamic: np.ndarray
    cell_area: float
    static_area: float
    dynamic_area: float


def grid_occlusion(views, background_views=None, params: OcclusionParams | None = None,
                   resolution: float = 0.02) -> GridOcclusion:
    """Samples cell centres: static = inside and not background-visible, dynamic
    = inside, background-visible and not visible now."""
    params = params if params is not None else OcclusionParams()
    poly = params.polygon()
    lo, hi = poly.min(axis=0), poly.max(axis=0)
    xs = np.arange(lo[0] + resolution / 2, hi[0], resolution)
    ys = np.arange(lo[1] + resolution / 2, hi[1], resolution)
    gx, gy = np.meshgrid(xs, ys)
    pts = np.column_stack([gx.ravel(), gy.ravel()])
    inside = points_in_polygon(pts, poly)
    views = list(views)
    if background_views is None:
        background_views = [ScannerView(v.origin, v.angles, np.full(v.angles.size, np.inf),
                                        v.max_range) for v in views]
    vis_bg = points_visible(background_views, pts)
    vis_now = points_visible(views, pts)
    static = inside & ~vis_bg
    dynamic = inside & vis_bg & ~vis_now
    cell = resolution * resolution
    shape = gx.shape
    return GridOcclusion(xs, ys, inside.reshape(shape), static.reshape(shape),
                         dynamic.reshape(shape), cell, float(static.sum() * cell),
                         float(dynamic.sum() * cell))


# --------------------------------------------------------------------------
# Conservative simplification and the port vector.


def _clean_ring(poly, eps):
    p = np.asarray(poly, dtype=float).reshape(-1, 2)
    if p.shape[0] == 0:
        return p
    keep = np.any(np.abs(p - np.roll(p, 1, axis=0)) > 0, axis=1)
    p = p[keep] if np.any(keep) else p[:1]
    if polygon_area(p) < 0:
        p = p[::-1]
    return p


def _bbox_polygon(points, pad=0.0):
    lo = points.min(axis=0) - pad
    hi = points.max(axis=0) + pad
    return np.array([[lo[0], lo[1]], [hi[0], lo[1]], [hi[0], hi[1]], [lo[0], hi[1]]])


def _remove_reflex_vertices(poly, max_vertices, eps):
    """Removes reflex (and straight) vertices while the ring stays simple.

    Each removal adds the triangle (prev, v, next), which lies outside the
    polygon, so the result contains the input. A batch of non-adjacent
    removals is taken per round, smallest added area first.
    """
    ring = poly
    while ring.shape[0] > max_vertices:
        n = ring.shape[0]
        prev, nxt = np.roll(ring, 1, axis=0), np.roll(ring, -1, axis=0)
        d1, d2 = ring - prev, nxt - ring
        turn = _cross(d1[:, 0], d1[:, 1], d2[:, 0], d2[:, 1])
        scale = np.hypot(d1[:, 0], d1[:, 1]) * np.hypot(d2[:, 0], d2[:, 1])
        cand = np.flatnonzero(turn <= eps * np.maximum(scale, eps))
        if cand.size == 0:
            break
        # Nothing else may lie in the added triangle or cross the new chord.
        a, v, b = prev[cand], ring[cand], nxt[cand]
        pts = ring[None, :, :]

        def side(p0, p1, pts=pts):
            return _cross(p1[:, None, 0] - p0[:, None, 0], p1[:, None, 1] - p0[:, None, 1],
                          pts[..., 0] - p0[:, None, 0], pts[..., 1] - p0[:, None, 1])

        # The triangle a, v, b is clockwise (v is reflex): inside means <= 0 on all.
        s1, s2, s3 = side(a, v), side(v, b), side(b, a)
        tol = eps * (1.0 + np.abs(ring).max())
        in_tri = (s1 <= tol) & (s2 <= tol) & (s3 <= tol)
        corner = np.zeros_like(in_tri)
        for c in (a, v, b):
            corner |= np.hypot(pts[..., 0] - c[:, None, 0], pts[..., 1] - c[:, None, 1]) <= eps
        blocked = np.any(in_tri & ~corner, axis=1)
        e1, e2 = ring, nxt
        da = b - a
        o1 = _cross(da[:, None, 0], da[:, None, 1], e1[None, :, 0] - a[:, None, 0],
                    e1[None, :, 1] - a[:, None, 1])
        o2 = _cross(da[:, None, 0], da[:, None, 1], e2[None, :, 0] - a[:, None, 0],
                    e2[None, :, 1] - a[:, None, 1])
        de = e2 - e1
        o3 = _cross(de[None, :, 0], de[None, :, 1], a[:, None, 0] - e1[None, :, 0],
                    a[:, None, 1] - e1[None, :, 1])
        o4 = _cross(de[None, :, 0], de[None, :, 1], b[:, None, 0] - e1[None, :, 0],
                    b[:, None, 1] - e1[None, :, 1])
        blocked |= np.any((o1 * o2 < 0) & (o3 * o4 < 0), axis=1)
        # A straight vertex or a zero-width spike goes without changing the region.
        blocked &= np.abs(turn[cand]) > eps * np.maximum(scale[cand], eps)
        ok = cand[~blocked]
        if ok.size == 0:
            break
        added = -turn[ok]
        # Straight vertices first; then a few of the smallest additions per round.
        flat = np.abs(turn[ok]) <= eps * np.maximum(scale[ok], eps)
        if np.any(flat):
            ok, added = ok[flat], added[flat]
        limit = n - max_vertices if np.any(flat) else max(1, (n - max_vertices) // 4)
        chosen, taken = [], np.zeros(n, dtype=bool)
        for k in ok[np.argsort(added)]:
            if taken[k] or taken[(k - 1) % n] or taken[(k + 1) % n]:
                continue
            chosen.append(k)
            taken[k] = True
            if len(chosen) >= limit:
                break
        mask = np.ones(n, dtype=bool)
        mask[chosen] = False
        ring = ring[mask]
        if ring.shape[0] < 3:
            return None
    return ring


def _reduce_hull(hull, max_vertices):
    """Drops hull edges by extending their neighbours until max_vertices remain."""
    ring = hull
    while ring.shape[0] > max_vertices:
        n = ring.shape[0]
        d = np.roll(ring, -1, axis=0) - ring          # edge i: ring[i] -> ring[i+1]
        d_prev = np.roll(d, 1, axis=0)                 # edge i-1
        d_next = np.roll(d, -1, axis=0)                # edge i+1
        den = _cross(d_prev[:, 0], d_prev[:, 1], d_next[:, 0], d_next[:, 1])
        ok = den > 1e-15
        # Intersection of line (ring[i], d_prev) with line (ring[i+1], d_next).
        p0, p1 = ring, np.roll(ring, -1, axis=0)
        w = p1 - p0
        t = _cross(w[:, 0], w[:, 1], d_next[:, 0], d_next[:, 1]) / np.where(ok, den, 1.0)
        apex = p0 + t[:, None] * d_prev
        added = 0.5 * np.abs(_cross(w[:, 0], w[:, 1], apex[:, 0] - p0[:, 0],
                                    apex[:, 1] - p0[:, 1]))
        added = np.where(ok & (t >= 0), added, np.inf)
        i = int(np.argmin(added))
        if not np.isfinite(added[i]):
            return None
        ring = np.vstack([ring[:i], apex[i:i + 1], ring[i + 2:]]) if i + 1 < n else \
            np.vstack([apex[i:i + 1], ring[1:i]])
    return ring


def _contains(outer, inner, eps):
    """Every vertex of inner lies inside or on outer (a containment sanity check)."""
    if outer is None or outer.shape[0] < 3:
        return False
    inside = points_in_polygon(inner, outer)
    if np.all(inside):
        return True
    a, b = outer, np.roll(outer, -1, axis=0)
    rest = inner[~inside]
    dist = _point_segment_distance(rest[:, None, :], a[None], b[None]).min(axis=1)
    return bool(np.all(dist <= max(eps, 1e-9) * 10))


def simplify_conservative(polygon, max_vertices: int, eps: float = 1e-8) -> np.ndarray:
    """A counter-clockwise polygon of at most max_vertices (>= 4) vertices that
    contains the given one (see the module docstring for the steps)."""
    ring = _clean_ring(polygon, eps)
    if ring.shape[0] < 3 or abs(polygon_area(ring)) <= eps * eps:
        return _bbox_polygon(ring if ring.size else np.zeros((1, 2)), pad=eps)
    if ring.shape[0] <= max_vertices:
        return ring
    reduced = _remove_reflex_vertices(ring, max_vertices, eps)
    if reduced is not None and reduced.shape[0] <= max_vertices and _contains(reduced, ring, eps):
        return reduced
    hull = convex_hull(ring)
    if hull.shape[0] <= max_vertices:
        return hull
    box = _bbox_polygon(ring)
    cut = _reduce_hull(hull, max_vertices)
    if cut is not None and _contains(cut, ring, eps) and polygon_area(cut) < polygon_area(box):
        return cut
    return box


def fit_regions(regions, max_regions: int, max_vertices: int, eps: float = 1e-8):
    """Makes [(kind, polygon)] fit the port: each polygon at most max_vertices,
    at most max_regions regions, each output containing its inputs."""
    regs = [(int(k), simplify_conservative(p, max_vertices, eps)) for k, p in regions]
    while len(regs) > max_regions:
        boxes = np.array([[*p.min(axis=0), *p.max(axis=0)] for _, p in regs])
        kinds = np.array([k for k, _ in regs])
        areas = np.array([abs(polygon_area(p)) for _, p in regs])
        lo = np.minimum(boxes[:, None, :2], boxes[None, :, :2])
        hi = np.maximum(boxes[:, None, 2:], boxes[None, :, 2:])
        union = np.prod(hi - lo, axis=2)
        cost = union - areas[:, None] - areas[None, :]
        cost = cost + np.where(kinds[:, None] != kinds[None, :], 1e9, 0.0)
        cost[np.tril_indices(len(regs))] = np.inf
        i, j = np.unravel_index(int(np.argmin(cost)), cost.shape)
        kind = regs[i][0] if regs[i][0] == regs[j][0] else DYNAMIC
        merged = simplify_conservative(convex_hull(np.vstack([regs[i][1], regs[j][1]])),
                                       max_vertices, eps)
        regs = [r for k, r in enumerate(regs) if k not in (i, j)] + [(kind, merged)]
    return regs


def occlusion_regions_size(max_regions: int, max_vertices: int) -> int:
    """The size of an occlusion_regions vector."""
    return len(REGIONS_HEADER) + max_regions * (len(REGION_HEADER) + 2 * max_vertices)


def pack_occlusion_regions(stamp: float, valid: bool, regions, max_regions: int,
                           max_vertices: int) -> np.ndarray:
    """Packs [(kind, polygon)]; polygons and counts are fitted conservatively."""
    regs = fit_regions(regions, max_regions, max_vertices)
    out = np.zeros(occlusion_regions_size(max_regions, max_vertices))
    out[0] = stamp
    out[1] = 1.0 if valid else 0.0
    out[2] = len(regs)
    stride = len(REGION_HEADER) + 2 * max_vertices
    body = out[len(REGIONS_HEADER):].reshape(max_regions, stride)
    for row, (kind, poly) in zip(body, regs, strict=False):
        row[0] = 1.0
        row[1] = kind
        row[2] = poly.shape[0]
        row[3:3 + 2 * poly.shape[0]] = poly.ravel()
    return out


def unpack_occlusion_regions(vector, max_vertices: int):
    """Returns (stamp, valid, [(kind, polygon)]) with only the valid regions."""
    vector = np.asarray(vector, dtype=float).reshape(-1)
    stride = len(REGION_HEADER) + 2 * max_vertices
    count, remainder = divmod(vector.size - len(REGIONS_HEADER), stride)
    if remainder or count < 1:
        raise ValueError(f"{vector.size} is not an occlusion_regions size for "
                         f"max_vertices={max_vertices}")
    body = vector[len(REGIONS_HEADER):].reshape(count, stride)
    regions = []
    for row in body:
        if row[0] > 0.5:
            n = round(float(row[2]))
            if not 0 < n <= max_vertices:
                raise ValueError(f"region with {n} vertices")
            regions.append((round(float(row[1])), row[3:3 + 2 * n].reshape(n, 2).copy()))
    return float(vector[0]), bool(vector[1] > 0.5), regions


def pack_occlusion_result(stamp: float, result: OcclusionResult,
                          params: OcclusionParams) -> np.ndarray:
    """The port vector of one OcclusionResult (valid = result.ok)."""
    return pack_occlusion_regions(stamp, result.ok, result.regions(), params.max_regions,
                                  params.max_vertices)


# --------------------------------------------------------------------------
# The LeafSystem.


class OcclusionDetector(LeafSystem):
    """Periodically computes the occluded regions of the protected area.

    .. pydrake_system::

        name: OcclusionDetector
        input_ports:
        - scan_<name> (one per scanner)
        - background_ranges_<name> (one per scanner, optional)
        output_ports:
        - occlusion_regions

    ``scan_<name>`` is a scan vector [stamp, valid, ranges...] (systems/formats.py).
    ``background_ranges_<name>`` is that scanner's N background ranges; when it
    is not connected the background is empty (all +inf), so every occlusion
    by an object is reported as dynamic. ``occlusion_regions`` is a state
    output, updated at the given period, in the vector format of this module.
    Its stamp is the newest scan stamp.
    """

    def __init__(self, scanners: dict, params: OcclusionParams, period: float):
        """Args:
            scanners: name -> (X_RS as (x, y, yaw) in R or a Pose2d, beam angles
                in S (N,), max_range).
            params: the OcclusionParams (validated here).
            period: the update period (s).
        """
        super().__init__()
        self._params = params.validate()
        if not (math.isfinite(period) and period > 0):
            raise ValueError("period must be > 0")
        self._cache = OcclusionCache()
        self._scanners = []
        for name, (X_RS, angles_S, max_range) in scanners.items():
            if hasattr(X_RS, "yaw"):
                x, y, yaw = X_RS.x, X_RS.y, X_RS.yaw
            else:
                x, y, yaw = (float(v) for v in X_RS)
            angles = yaw + np.asarray(angles_S, dtype=float).reshape(-1)
            origin = np.array([x, y])
            ScannerView(origin, angles, np.zeros(angles.size), max_range)  # validates
            scan_port = self.DeclareVectorInputPort(f"scan_{name}", scan_size(angles.size))
            bg_port = self.DeclareVectorInputPort(f"background_ranges_{name}", angles.size)
            self._scanners.append((origin, angles, float(max_range), scan_port, bg_port))
        initial = pack_occlusion_regions(0.0, False, [], params.max_regions, params.max_vertices)
        self._state_index = self.DeclareDiscreteState(initial)
        self.DeclarePeriodicDiscreteUpdateEvent(period_sec=period, offset_sec=0.0,
                                                update=self._update)
        self.DeclareStateOutputPort("occlusion_regions", self._state_index)

    def params(self) -> OcclusionParams:
        return self._params

    def _update(self, context, discrete_state):
        views, backgrounds, stamp = [], [], -math.inf
        for origin, angles, max_range, scan_port, bg_port in self._scanners:
            scan_stamp, valid, ranges = unpack_scan(scan_port.Eval(context))
            stamp = max(stamp, scan_stamp)
            if not valid:
                ranges = np.full(angles.size, np.nan)
            if bg_port.HasValue(context):
                bg = np.asarray(bg_port.Eval(context), dtype=float)
            else:
                bg = np.full(angles.size, np.inf)
            views.append(ScannerView(origin, angles, ranges, max_range))
            backgrounds.append(ScannerView(origin, angles, bg, max_range))
        result = compute_occlusion(views, backgrounds, self._params, cache=self._cache)
        if not math.isfinite(stamp):
            stamp = 0.0
        vector = pack_occlusion_result(stamp, result, self._params)
        discrete_state.get_mutable_vector(int(self._state_index)).SetFromVector(vector)


# --------------------------------------------------------------------------
# Benchmark.


def _cast(origin, angles, circles, walls, max_range):
    """Nearest hits of rays from origin against circles (x, y, r) and segments."""
    u = np.column_stack([np.cos(angles), np.sin(angles)])
    best = np.full(angles.size, np.inf)
    for cx, cy, cr in circles:
        w = np.array([cx, cy]) - origin
        b = u @ w
        disc = b * b - (w @ w - cr * cr)
        t = b - np.sqrt(np.maximum(disc, 0.0))
        best = np.where((disc >= 0) & (t > 0), np.minimum(best, t), best)
    for (x1, y1), (x2, y2) in walls:
        a, d = np.array([x1, y1]) - origin, np.array([x2 - x1, y2 - y1])
        den = _cross(u[:, 0], u[:, 1], d[0], d[1])
        with np.errstate(divide="ignore", invalid="ignore"):
            t = _cross(a[0], a[1], d[0], d[1]) / den
            s = _cross(a[0], a[1], u[:, 0], u[:, 1]) / den
        hit = (np.abs(den) > 1e-12) & (t > 0) & (s >= 0) & (s <= 1)
        best = np.where(hit, np.minimum(best, t), best)
    return np.where(best <= max_range, best, np.inf)


def benchmark_occlusion(iterations: int = 200, seed: int = 0) -> dict:
    """Times compute_occlusion on two 361-beam scanners with three people.

    The scene is a 10 m x 8 m room with two columns (the background) around a
    6 m x 4 m protected area, scanners at two opposite corners, and three
    people (two legs each) walking at random, with 1 cm range noise. Returns
    wall-clock milliseconds per scan (median, p99, max, and the cold first
    call, before the background is cached) and the median CPU time, which is
    less disturbed by other processes.
    """
    rng = np.random.default_rng(seed)
    params = OcclusionParams(protected_polygon=[[-3, -2], [3, -2], [3, 2], [-3, 2]])
    walls = [((-5, -4), (5, -4)), ((5, -4), (5, 4)), ((5, 4), (-5, 4)), ((-5, 4), (-5, -4))]
    columns = [(1.0, 0.5, 0.15), (-1.5, -0.8, 0.15)]
    scanners = [(np.array([-3.3, -2.3]), math.radians(45.0)),
                (np.array([3.3, 2.3]), math.radians(225.0))]
    beams = np.radians(np.linspace(-90.0, 90.0, 361))
    backgrounds = []
    for origin, yaw in scanners:
        ranges = _cast(origin, yaw + beams, columns, walls, 30.0)
        backgrounds.append(ScannerView(origin, yaw + beams, ranges, 30.0))
    people = rng.uniform([-2.5, -1.5], [2.5, 1.5], (3, 2))
    heading = rng.uniform(0, 2 * math.pi, 3)
    cache = OcclusionCache()
    times, cpu, nodes, flags = [], [], [], set()
    for _ in range(iterations + 1):
        people += 0.03 * np.column_stack([np.cos(heading), np.sin(heading)])
        heading += rng.normal(0, 0.2, 3)
        people = np.clip(people, [-2.8, -1.8], [2.8, 1.8])
        legs = []
        for (px, py), h in zip(people, heading, strict=True):
            side = 0.12 * np.array([-math.sin(h), math.cos(h)])
            legs += [(px + side[0], py + side[1], 0.06), (px - side[0], py - side[1], 0.06)]
        views = []
        for origin, yaw in scanners:
            ranges = _cast(origin, yaw + beams, columns + legs, walls, 30.0)
            ranges = ranges + rng.normal(0, 0.01, ranges.size)
            views.append(ScannerView(origin, yaw + beams, ranges, 30.0))
        t0, c0 = time.perf_counter(), time.process_time()
        result = compute_occlusion(views, backgrounds, params, cache=cache)
        times.append(1e3 * (time.perf_counter() - t0))
        cpu.append(1e3 * (time.process_time() - c0))
        flags.update(result.flags)
        nodes.append(result.num_nodes)
    warm = sorted(times[1:])
    return {
        "median_ms": statistics.median(warm),
        "p99_ms": warm[min(len(warm) - 1, math.ceil(0.99 * len(warm)) - 1)],
        "max_ms": warm[-1],
        "cold_ms": times[0],
        "cpu_median_ms": statistics.median(cpu[1:]),
        "median_nodes": statistics.median(nodes[1:]),
        "iterations": iterations,
        "flags": sorted(flags),
    }
