"""The cell's static laser shadows: floor no scanner sees, and the obstacle that casts it.

Scan plane only, on the library's coverage test: the scanners are *views*, each (origin,
increasing bearings in R, background ranges, max range) as ssm_diagram.coverage.
scanner_backgrounds gives them for simulated scanners (their beams ray-cast against the cell's
solids cut by their planes, ssm_diagram.models.cell_solids); a point is *seen* by a view when
systems.occlusion.coverage.visible_points says so (in its field of view and nearer than the
returns of the two beams around its bearing), and *hidden* when no view sees it.
:func:`find_shadows` samples a floor region on a grid, keeps the hidden samples outside the
obstacles (and on the floor, if one is given), and groups them into connected shadows, each with
its samples, the samples on its edge, and the obstacle that hides most of it (None for floor
that is only out of every scanner's field of view or range).

A leg or a person is a disc: :func:`hidden_discs` asks whether every point of each disc is
hidden (tested on a polygon circumscribing the disc, and its centre), which is what it takes
for no beam to hit it.

Design: docs/campaign.md (the shadow families).
"""

import dataclasses as dc
import math

import numpy as np
from scipy import ndimage

from systems.occlusion.coverage import visible_points
from systems.occlusion.planar.polygon import point_segment_distance, points_in_polygon
from systems.world.laser_raycast import cast_rays

DISC_SIDES = 16  # sides of the polygon that stands for a disc in hidden_discs
ON_SURFACE = 1e-9  # m, how near an obstacle's edge a point lies on its surface


@dc.dataclass(frozen=True)
class Shadow:
    """One connected shadow: hidden floor samples (m, in R) and what hides them."""

    obstacle: int | None  # the index of the obstacle that hides most of it; None: out of view
    points: np.ndarray  # (N, 2) the grid samples inside it
    boundary: np.ndarray  # (M, 2) the samples of points with a neighbour outside it
    edge: np.ndarray  # (L, 2) the samples of points on the region's border (open to outside)
    spacing: float  # m, the grid spacing

    @property
    def area(self) -> float:
        """m², the samples' count times the grid cell."""
        return float(len(self.points) * self.spacing**2)

    @property
    def reaches_edge(self) -> bool:
        """Whether the shadow runs out of the sampled region (continues beyond it)."""
        return len(self.edge) > 0


def inside_obstacles(points, obstacles) -> np.ndarray:
    """(N,) whether each point lies inside or on one of the obstacle polygons (K, 2) (on: its
    surface, where a beam's return is the point itself and nobody stands)."""
    points = np.asarray(points, float).reshape(-1, 2)
    inside = np.zeros(len(points), bool)
    for polygon in obstacles:
        polygon = np.asarray(polygon, float)
        # Only a point within the polygon's bounding box (grown by ON_SURFACE) can be in or on it.
        near = np.flatnonzero(
            np.all(points >= polygon.min(axis=0) - ON_SURFACE, axis=1)
            & np.all(points <= polygon.max(axis=0) + ON_SURFACE, axis=1)
        )
        if near.size == 0:
            continue
        candidates = points[near]
        ends = np.roll(polygon, -1, axis=0)
        surface = point_segment_distance(candidates[:, None, :], polygon[None], ends[None])
        inside[near] |= points_in_polygon(candidates, polygon) | np.any(
            surface <= ON_SURFACE, axis=1
        )
    return inside


def hidden(points, views) -> np.ndarray:
    """(N,) whether no view (origin, bearings, ranges, max range) sees each point."""
    points = np.asarray(points, float).reshape(-1, 2)
    seen = np.zeros(len(points), bool)
    for view in views:
        seen |= visible_points(points, *view)
    return ~seen


def disc_samples(centres, radius: float, sides: int = DISC_SIDES) -> np.ndarray:
    """(N, sides + 1, 2): each disc's centre and the corners of a polygon circumscribing it."""
    centres = np.asarray(centres, float).reshape(-1, 2)
    angles = 2 * math.pi * np.arange(sides) / sides
    outer = radius / math.cos(math.pi / sides) if radius > 0 else 0.0
    ring = outer * np.stack((np.cos(angles), np.sin(angles)), axis=1)
    offsets = np.concatenate((np.zeros((1, 2)), ring))
    return centres[:, None, :] + offsets[None, :, :]


def hidden_discs(centres, radius: float, views, obstacles) -> np.ndarray:
    """(N,) whether no view sees any point of each disc (and none lies in an obstacle)."""
    samples = disc_samples(centres, radius)
    flat = samples.reshape(-1, 2)
    ok = hidden(flat, views)
    ok[ok] = ~inside_obstacles(flat[ok], obstacles)
    return np.all(ok.reshape(samples.shape[:2]), axis=1)


def _hiders(points, views, obstacles) -> np.ndarray:
    """(N, K) how many views have each point in their field of view and range but see it only
    without obstacle k in the scene."""
    counts = np.zeros((len(points), len(obstacles)), int)
    for origin, angles, _, max_range in views:
        open_floor = np.full(len(angles), np.inf)
        in_view = visible_points(points, origin, angles, open_floor, max_range)
        for k, polygon in enumerate(obstacles):
            alone = cast_rays(origin, angles, np.zeros((0, 3)), [polygon], max_range)
            counts[:, k] += in_view & ~visible_points(points, origin, angles, alone, max_range)
    return counts


def find_shadows(
    views,
    obstacles,
    region: tuple[float, float, float, float],
    spacing: float = 0.05,
    clearance: float = 0.0,
    floor=None,
) -> list[Shadow]:
    """The shadows of the floor region (x_min, x_max, y_min, y_max), largest first.

    Samples the region every `spacing`; a sample belongs to a shadow when the disc of radius
    `clearance` about it is hidden from every view and clear of the obstacles (clearance 0: the
    point itself), and, with a `floor` polygon (K, 2), when it lies on that floor. Samples
    joined through their 8 neighbours form one shadow.
    """
    x_min, x_max, y_min, y_max = region
    xs = np.arange(x_min, x_max + 0.5 * spacing, spacing)
    ys = np.arange(y_min, y_max + 0.5 * spacing, spacing)
    gx, gy = np.meshgrid(xs, ys, indexing="ij")
    grid = np.stack((gx.ravel(), gy.ravel()), axis=1)
    mask = hidden(grid, views) & ~inside_obstacles(grid, obstacles)
    if floor is not None:
        mask &= points_in_polygon(grid, np.asarray(floor, float))
    if clearance > 0:  # a disc is hidden only if its centre is: test the discs of those
        mask[mask] = hidden_discs(grid[mask], clearance, views, obstacles)
    hiders = np.zeros((len(grid), len(obstacles)), int)
    hiders[mask] = _hiders(grid[mask], views, obstacles)
    mask = mask.reshape(gx.shape)
    labels, count = ndimage.label(mask, structure=np.ones((3, 3), bool))
    interior = ndimage.binary_erosion(mask, structure=np.ones((3, 3), bool), border_value=1)
    border = np.zeros(gx.shape, bool)
    border[[0, -1], :] = border[:, [0, -1]] = True
    shadows = []
    for label in range(1, count + 1):
        member = labels == label
        votes = hiders[member.ravel()].sum(axis=0)
        obstacle = int(votes.argmax()) if votes.size and votes.max() > 0 else None
        rim = member & ~interior
        edge = member & border
        shadows.append(
            Shadow(
                obstacle=obstacle,
                points=np.stack((gx[member], gy[member]), axis=1),
                boundary=np.stack((gx[rim], gy[rim]), axis=1),
                edge=np.stack((gx[edge], gy[edge]), axis=1),
                spacing=float(spacing),
            )
        )
    shadows.sort(key=lambda s: -len(s.points))
    return shadows
