"""Cross-sections of a cell's static solids with a scanner's horizontal plane.

A solid is a tuple of convex *pieces*, each a polytope by its vertices (``("polytope", (N, 3)
array)``) or an ellipsoid (``("ellipsoid", centre (3,), Q (3, 3))``, the points centre + Q y
with |y| <= 1), in the world frame W, and the solid is contained in the convex hull of its
pieces. Every shape a cell is built of is given so (``box_pieces``, ``cylinder_pieces``,
``capsule_pieces``, ``sphere_pieces``, ``ellipsoid_pieces``; a convex mesh is its vertices): a
box, a convex mesh, a sphere and an ellipsoid exactly, a cylinder as the prism that
circumscribes it, a capsule as that prism and its two end spheres. ``section`` cuts the pieces
with the plane z = h and returns the convex polygon that contains the solid's cross-section,
with every curved edge replaced by tangent segments whose every point is at most ``TOLERANCE``
from the solid: the simulated scanners then see a cell object no smaller than it is, and never
through it. (For an upright shape that distance lies in the plane; a tilted cylinder's prism
stands up to TOLERANCE / cos(tilt) outside its section within the plane.)

All lengths are metres.
"""

import math

import numpy as np

from systems.occlusion.planar.polygon import convex_hull, polygon_area

TOLERANCE = 1e-3  # m, how far a tangent polygon may stand outside a curved edge
MIN_SIDES = 16
ON_PLANE = 1e-12  # m, a vertex this near the plane lies on it
FLAT = 1e-9  # m, a corner this near the line through its neighbours is on an edge


def sides_for(radius: float, tolerance: float = TOLERANCE) -> int:
    """The sides of a regular polygon circumscribing a circle of `radius` whose corners stand
    at most `tolerance` outside it."""
    if radius <= 0.0:
        return MIN_SIDES
    return max(MIN_SIDES, math.ceil(math.pi / math.acos(radius / (radius + tolerance))))


def circumscribed_polygon(centre, radius: float, sides: int) -> np.ndarray:
    """(sides, 2) the regular polygon whose edges touch the circle from outside, CCW."""
    angles = 2.0 * math.pi * (np.arange(sides) + 0.5) / sides
    outer = radius / math.cos(math.pi / sides)
    return np.asarray(centre, float)[:2] + outer * np.column_stack((np.cos(angles), np.sin(angles)))


def _transform(X_WG: np.ndarray, points_G: np.ndarray) -> np.ndarray:
    return points_G @ X_WG[:3, :3].T + X_WG[:3, 3]


def box_pieces(X_WG: np.ndarray, size) -> tuple:
    """A box of full extents `size` (x, y, z) at pose X_WG (4, 4)."""
    half = 0.5 * np.asarray(size, float)
    corners = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
    return (("polytope", _transform(X_WG, corners * half)),)


def _prism(X_WG: np.ndarray, radius: float, length: float) -> np.ndarray:
    ring = circumscribed_polygon((0.0, 0.0), radius, sides_for(radius))
    top = np.column_stack((ring, np.full(len(ring), 0.5 * length)))
    bottom = np.column_stack((ring, np.full(len(ring), -0.5 * length)))
    return _transform(X_WG, np.vstack((top, bottom)))


def cylinder_pieces(X_WG: np.ndarray, radius: float, length: float) -> tuple:
    """A cylinder along the geometry frame's z axis, centred at its origin."""
    return (("polytope", _prism(X_WG, radius, length)),)


def capsule_pieces(X_WG: np.ndarray, radius: float, length: float) -> tuple:
    """A capsule: a cylinder of `length` along z and a sphere of `radius` at each end."""
    ends = _transform(X_WG, np.array([[0.0, 0.0, 0.5 * length], [0.0, 0.0, -0.5 * length]]))
    ball = float(radius) * np.eye(3)
    return (
        ("polytope", _prism(X_WG, radius, length)),
        ("ellipsoid", ends[0], ball),
        ("ellipsoid", ends[1], ball),
    )


def sphere_pieces(X_WG: np.ndarray, radius: float) -> tuple:
    return (("ellipsoid", X_WG[:3, 3].copy(), float(radius) * np.eye(3)),)


def ellipsoid_pieces(X_WG: np.ndarray, a: float, b: float, c: float) -> tuple:
    """An ellipsoid of half-axes a, b, c along the geometry frame's axes."""
    return (("ellipsoid", X_WG[:3, 3].copy(), X_WG[:3, :3] @ np.diag([a, b, c])),)


def bounds(pieces) -> tuple[np.ndarray, np.ndarray]:
    """(lower, upper) corners (3,) of the pieces' axis-aligned box."""
    lower, upper = [], []
    for piece in pieces:
        if piece[0] == "polytope":
            vertices = np.asarray(piece[1], float)
            lower.append(vertices.min(axis=0))
            upper.append(vertices.max(axis=0))
        else:
            centre, half = np.asarray(piece[1], float), np.linalg.norm(piece[2], axis=1)
            lower.append(centre - half)
            upper.append(centre + half)
    return np.min(lower, axis=0), np.max(upper, axis=0)


def z_range(pieces) -> tuple[float, float]:
    """(lowest, highest) z of the pieces."""
    lower, upper = bounds(pieces)
    return float(lower[2]), float(upper[2])


def _polytope_points(vertices: np.ndarray, height: float) -> np.ndarray:
    """The points where the segments between the vertices meet the plane, and the vertices on
    it: their convex hull is the polytope's section."""
    dz = vertices[:, 2] - height
    on = np.abs(dz) <= ON_PLANE
    above, below = np.flatnonzero(dz > ON_PLANE), np.flatnonzero(dz < -ON_PLANE)
    points = [vertices[on, :2]]
    if above.size and below.size:
        a, b = vertices[above][:, None, :], vertices[below][None, :, :]
        t = (height - a[..., 2]) / (b[..., 2] - a[..., 2])
        points.append((a[..., :2] + t[..., None] * (b[..., :2] - a[..., :2])).reshape(-1, 2))
    return np.vstack(points)


def _ellipse_points(centre: np.ndarray, Q: np.ndarray, height: float) -> np.ndarray | None:
    """The corners of a polygon whose edges touch the ellipsoid's section by z = height from
    outside, at most TOLERANCE outside it; None when the plane misses it."""
    M = np.linalg.inv(Q @ Q.T)  # the ellipsoid is (x - centre)^T M (x - centre) <= 1
    A, b, m = M[:2, :2], M[:2, 2], M[2, 2]
    dz = height - centre[2]
    A_inv_b = np.linalg.solve(A, b)
    k = 1.0 - dz * dz * (m - b @ A_inv_b)
    if k <= 0.0:
        return None
    # The section is the ellipse (w - w0)^T (A / k) (w - w0) <= 1 about w0 = centre - dz A^-1 b.
    values, vectors = np.linalg.eigh(A / k)
    semi = 1.0 / np.sqrt(values)
    L = vectors @ np.diag(semi) @ vectors.T
    ring = circumscribed_polygon((0.0, 0.0), 1.0, sides_for(float(semi.max())))
    return centre[:2] - dz * A_inv_b + ring @ L.T


def section(pieces, height: float) -> np.ndarray | None:
    """(K, 2) the convex polygon (CCW) that contains the solid's section by z = height, or
    None when the plane misses it or only touches it (no area)."""
    points = []
    for piece in pieces:
        if piece[0] == "polytope":
            points.append(_polytope_points(np.asarray(piece[1], float), height))
            continue
        ring = _ellipse_points(np.asarray(piece[1], float), np.asarray(piece[2], float), height)
        if ring is not None:
            points.append(ring)
    points = np.vstack(points) if points else np.zeros((0, 2))
    if len(points) < 3:
        return None
    hull = _without_flat_corners(convex_hull(points))
    if len(hull) < 3 or abs(polygon_area(hull)) <= 1e-12:
        return None
    return hull


def _without_flat_corners(polygon: np.ndarray) -> np.ndarray:
    """The polygon without the corners that stand less than FLAT from the line through their
    neighbours (the rounding left of points on an edge)."""
    points = list(polygon)
    k = 0
    while len(points) > 3 and k < len(points):
        a, b, c = points[k - 1], points[k], points[(k + 1) % len(points)]
        chord = c - a
        length = math.hypot(*chord)
        height = abs(chord[0] * (b[1] - a[1]) - chord[1] * (b[0] - a[0])) / max(length, 1e-300)
        if height <= FLAT:
            del points[k]
            k = max(k - 1, 0)
        else:
            k += 1
    return np.array(points)
