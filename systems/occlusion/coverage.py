"""Where occlusion matters, and which part of it no scanner sees.

The region in which occlusions matter is derived from the cell, never typed: every point of the
floor (systems.occlusion.floor) within the largest protective separation S of any monitored
point of the robot, over the robot's whole range of motion (`swept`: the monitored points at
poses that cover it). A person anywhere else is more than S from the robot whatever it does,
so an occlusion there cannot delay a stop that eq. (1) needs.

`blind_cells` are the cells of that region whose centre no scanner sees in its background (the
static scene) and that no obstacle fills: a person can stand there unseen, before anybody moves.
All positions are metres in R, angles radians.
"""

import dataclasses as dc

import numpy as np
from scipy import ndimage
from scipy.spatial import cKDTree

from systems.occlusion.floor import Floor, FloorGrid
from systems.occlusion.planar.polygon import clip_by_convex, is_simple_polygon, points_in_polygon


def within_reach(points, swept, reach: float) -> np.ndarray:
    """(K,) whether each point lies within `reach` of any of the `swept` points (M, 2)."""
    tree = cKDTree(np.asarray(swept, dtype=float).reshape(-1, 2))
    distance, _ = tree.query(np.asarray(points, dtype=float).reshape(-1, 2), k=1)
    return distance <= reach


def visible_points(points, origin, angles, ranges, max_range: float) -> np.ndarray:
    """(K,) whether a scanner at `origin` with increasing beam bearings `angles` (rad, in R)
    and these ranges sees each point: inside its field of view and nearer than the returns of
    the two beams around its bearing. +inf is no return within max range; NaN, -inf, zero and
    negative are unknown (nothing behind them is seen)."""
    p = np.asarray(points, dtype=float).reshape(-1, 2) - np.asarray(origin, dtype=float)
    a = np.asarray(angles, dtype=float).reshape(-1)
    r = np.asarray(ranges, dtype=float).reshape(-1).copy()
    r[~(r > 0.0)] = 0.0
    r = np.minimum(r, max_range)
    middle = 0.5 * (a[0] + a[-1])
    bearing = (np.arctan2(p[:, 1], p[:, 0]) - middle + np.pi) % (2 * np.pi) - np.pi
    relative = a - middle
    after = np.searchsorted(relative, bearing, side="left")
    inside = (after >= 1) & (after <= a.size - 1) | (bearing == relative[0])
    after = np.clip(after, 1, a.size - 1)
    nearest = np.minimum(r[after - 1], r[after])
    return inside & (np.hypot(p[:, 0], p[:, 1]) < nearest)


@dc.dataclass
class CellCoverage:
    """The derived region and its blind part on a floor grid (cells of `grid`)."""

    grid: FloorGrid
    # Cells on the floor whose centre lies within the reach of the swept robot.
    region: np.ndarray
    # Cells of `region` that no scanner sees and no obstacle fills.
    blind: np.ndarray
    # The reach S (m).
    reach: float

    @property
    def cell_area(self) -> float:
        return self.grid.cell**2

    @property
    def region_area_m2(self) -> float:
        return float(self.region.sum()) * self.cell_area

    @property
    def blind_area_m2(self) -> float:
        return float(self.blind.sum()) * self.cell_area

    def blind_points(self) -> np.ndarray:
        """(K, 2) centres of the blind cells."""
        return self.grid.centres()[self.blind]

    def shortfall_m2(self, polygon) -> float:
        """The area of the region outside `polygon` (m²)."""
        centres = self.grid.centres()[self.region]
        return float((~points_in_polygon(centres, np.asarray(polygon, float))).sum()) * (
            self.cell_area
        )

    def shortfall_box_m2(self, box) -> float:
        """The area of the region outside the box (x_min, x_max, y_min, y_max) (m²)."""
        x0, x1, y0, y1 = box
        c = self.grid.centres()[self.region]
        out = (c[:, 0] < x0) | (c[:, 0] > x1) | (c[:, 1] < y0) | (c[:, 1] > y1)
        return float(out.sum()) * self.cell_area

    def blind_summary(self, limit: int = 4) -> str:
        """The blind cells as up to `limit` bounding boxes of their connected parts."""
        from_scipy = ndimage.label(self.blind, structure=np.ones((3, 3), dtype=bool))
        parts = []
        centres = self.grid.centres()
        h = 0.5 * self.grid.cell
        for label in range(1, from_scipy[1] + 1):
            cells = centres[from_scipy[0] == label]
            lo, hi = cells.min(axis=0) - h, cells.max(axis=0) + h
            area = cells.shape[0] * self.cell_area
            parts.append(
                (
                    area,
                    f"{area:.2f} m² in x [{lo[0]:.2f}, {hi[0]:.2f}], y [{lo[1]:.2f}, {hi[1]:.2f}]",
                )
            )
        parts.sort(reverse=True)
        text = "; ".join(p for _, p in parts[:limit])
        if len(parts) > limit:
            text += f"; and {len(parts) - limit} smaller"
        return text


def cell_coverage(
    floor: Floor,
    swept,
    reach: float,
    scanners,
    obstacles=(),
    cell: float = 0.05,
) -> CellCoverage:
    """The derived region and its blind part.

    Args:
        floor: the floor people can reach.
        swept: (M, 2) the monitored points over the robot's range of motion, in R.
        reach: the largest S of any monitored point (m).
        scanners: [(origin (2,), increasing bearings (N,), background ranges (N,), max range)].
        obstacles: polygons (K, 2) that fill their inside (nobody stands there).
        cell: the grid's cell size (m).
    """
    grid = FloorGrid.of(floor, cell)
    centres = grid.centres().reshape(-1, 2)
    on_floor = points_in_polygon(centres, floor.polygon())
    region = on_floor & within_reach(centres, swept, reach)
    seen = np.zeros(centres.shape[0], dtype=bool)
    for origin, angles, ranges, max_range in scanners:
        seen |= visible_points(centres, origin, angles, ranges, max_range)
    filled = np.zeros(centres.shape[0], dtype=bool)
    for polygon in obstacles:
        filled |= points_in_polygon(centres, np.asarray(polygon, dtype=float))
    blind = region & ~seen & ~filled
    return CellCoverage(grid, region.reshape(grid.shape), blind.reshape(grid.shape), reach)


def derived_polygon(floor: Floor, swept, reach: float) -> np.ndarray:
    """A polygon that contains the derived region: the floor clipped to the box of the swept
    points grown by `reach` (counter-clockwise (K, 2))."""
    swept = np.asarray(swept, dtype=float).reshape(-1, 2)
    lo, hi = swept.min(axis=0) - reach, swept.max(axis=0) + reach
    box = np.array([[lo[0], lo[1]], [hi[0], lo[1]], [hi[0], hi[1]], [lo[0], hi[1]]])
    clipped = clip_by_convex(floor.polygon(), box)
    # A concave floor may come out with its pieces joined along the box: then the floor.
    if clipped.shape[0] < 3 or not is_simple_polygon(clipped, 1e-9):
        return floor.polygon()
    return clipped
