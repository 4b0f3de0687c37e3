"""Planar polygon primitives shared by the occlusion computation.

Signed areas, inside tests, point-segment distances, touching segments, the
simplicity test and the convex hull, all vectorised over numpy arrays. A polygon
is a (K, 2) array of vertices, closed implicitly (the last vertex joins the first).
"""

import numpy as np

from systems import kernel_tools
from systems.occlusion.planar import ring_kernels


def cross2(ax, ay, bx, by):
    """The z component of (ax, ay) x (bx, by), broadcast."""
    return ax * by - ay * bx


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
    if kernel_tools.enabled():
        return ring_kernels.points_in_polygon(pts, poly)
    x, y = pts[:, :1], pts[:, 1:]
    ax, ay = poly[:, 0], poly[:, 1]
    bx, by = np.roll(ax, -1), np.roll(ay, -1)
    straddle = (ay > y) != (by > y)
    dy = by - ay
    xint = ax + (y - ay) * (bx - ax) / np.where(dy == 0, 1.0, dy)
    return (np.count_nonzero(straddle & (x < xint), axis=1) % 2) == 1


def point_segment_distance(p, a, b):
    """Distances from points p to segments a-b, all broadcast together."""
    d = b - a
    len2 = np.sum(d * d, axis=-1)
    t = np.sum((p - a) * d, axis=-1) / np.where(len2 > 0, len2, 1.0)
    t = np.clip(t, 0.0, 1.0)
    closest = a + t[..., None] * d
    return np.hypot(*np.moveaxis(p - closest, -1, 0))


def point_segment_distance_xy(px, py, ax, ay, bx, by):
    """point_segment_distance with the coordinates as separate arrays."""
    dx, dy = bx - ax, by - ay
    len2 = dx * dx + dy * dy
    t = ((px - ax) * dx + (py - ay) * dy) / np.where(len2 > 0, len2, 1.0)
    t = np.clip(t, 0.0, 1.0)
    return np.hypot(px - ax - t * dx, py - ay - t * dy)


def segments_touch(a1, a2, b1, b2, eps) -> np.ndarray:
    """(n, m) bool: segment a_i and segment b_j cross or come within eps."""
    ax1, ay1, ax2, ay2 = a1[:, None, 0], a1[:, None, 1], a2[:, None, 0], a2[:, None, 1]
    bx1, by1, bx2, by2 = b1[None, :, 0], b1[None, :, 1], b2[None, :, 0], b2[None, :, 1]
    dax, day = ax2 - ax1, ay2 - ay1
    dbx, dby = bx2 - bx1, by2 - by1
    o1 = cross2(dax, day, bx1 - ax1, by1 - ay1)
    o2 = cross2(dax, day, bx2 - ax1, by2 - ay1)
    o3 = cross2(dbx, dby, ax1 - bx1, ay1 - by1)
    o4 = cross2(dbx, dby, ax2 - bx1, ay2 - by1)
    proper = (o1 * o2 < 0) & (o3 * o4 < 0)
    near = (
        (point_segment_distance_xy(bx1, by1, ax1, ay1, ax2, ay2) <= eps)
        | (point_segment_distance_xy(bx2, by2, ax1, ay1, ax2, ay2) <= eps)
        | (point_segment_distance_xy(ax1, ay1, bx1, by1, bx2, by2) <= eps)
        | (point_segment_distance_xy(ax2, ay2, bx1, by1, bx2, by2) <= eps)
    )
    return proper | near


def is_simple_polygon(poly, eps) -> bool:
    """No edge shorter than eps and no two non-adjacent edges within eps."""
    n = poly.shape[0]
    a, b = poly, np.roll(poly, -1, axis=0)
    if np.any(np.hypot(*(b - a).T) <= eps):
        return False
    touch = segments_touch(a, b, a, b, eps)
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
            while (
                len(out) >= 2
                and cross2(
                    out[-1][0] - out[-2][0],
                    out[-1][1] - out[-2][1],
                    p[0] - out[-1][0],
                    p[1] - out[-1][1],
                )
                <= 0
            ):
                out.pop()
            out.append(p)
        return out

    rows = [tuple(p) for p in pts]
    lower, upper = half(rows), half(rows[::-1])
    return np.array(lower[:-1] + upper[:-1], dtype=float)


def clip_by_convex(polygon, convex) -> np.ndarray:
    """The part of `polygon` (K, 2) inside the counter-clockwise convex polygon `convex`
    (Sutherland-Hodgman). A polygon that the clip cuts into pieces comes out as one ring whose
    pieces are joined along the clip's boundary, so it contains the exact intersection. An
    empty intersection is a (0, 2) array."""
    out = np.asarray(polygon, dtype=float).reshape(-1, 2)
    clip = np.asarray(convex, dtype=float).reshape(-1, 2)
    m = clip.shape[0]
    for k in range(m):
        if out.shape[0] == 0:
            break
        a, b = clip[k], clip[(k + 1) % m]
        edge = b - a
        side = cross2(edge[0], edge[1], out[:, 0] - a[0], out[:, 1] - a[1])
        inside = side >= 0.0
        prev = np.roll(out, 1, axis=0)
        prev_side = np.roll(side, 1)
        prev_inside = np.roll(inside, 1)
        ring = []
        for i in range(out.shape[0]):
            if inside[i] != prev_inside[i]:
                t = prev_side[i] / (prev_side[i] - side[i])
                ring.append(prev[i] + t * (out[i] - prev[i]))
            if inside[i]:
                ring.append(out[i])
        out = np.array(ring, dtype=float).reshape(-1, 2)
    return out
