"""The floor that people can reach, and its boundary: walls, fences and entrances.

`Floor` is a scenario's description of the cell's floor in the robot frame R: a simple polygon
whose every edge is a wall or fence (nobody passes) or an entrance (anybody may come in at any
time). Nobody appears anywhere else: a person is either on the floor, having come in through an
entrance, or outside it. The occluded-space reasoning (systems.occlusion.hidden) grows the set
of places an unseen person could be only from the entrances and from space that nobody has seen
empty; the coverage check (systems.occlusion.coverage) looks for blind floor.

`FloorGrid` rasterises a floor conservatively: a cell counts as floor when any part of its square
may lie on the floor, and the cells just outside an entrance are the *entrance band*, where a
person may always be. All positions are metres in R.
"""

import dataclasses as dc
import typing

import numpy as np

from systems.config_checks import Checks, Validation, finite, shape
from systems.occlusion.planar.polygon import (
    is_simple_polygon,
    points_in_polygon,
    polygon_area,
    segments_touch,
)

ENTRANCE = "entrance"
WALL = "wall"
FENCE = "fence"
EDGE_KINDS = (ENTRANCE, WALL, FENCE)


def _nist_floor() -> list[list[float]]:
    # The §9 cell as far as its scanners and tracker reach (the tracker's monitored region
    # in x, 4.5 m in front of the rail), bounded on the conveyor's side at y = -1.25.
    return [[-4.5, -1.25], [4.5, -1.25], [4.5, 4.5], [-4.5, 4.5]]


@dc.dataclass
class Floor:
    """Scenario ``floor``: where people can be; loadable with yaml_load_typed.

    Design: docs/occluded_space.md.
    """

    # The floor, a simple polygon in R as [x, y] vertices (m), in either orientation.
    vertices: list[list[float]] = dc.field(default_factory=_nist_floor)
    # Each edge's kind, edge i running from vertex i to vertex i + 1: "entrance", "wall" or
    # "fence". Empty: every edge is an entrance (an open cell).
    edges: list[str] = dc.field(default_factory=list)
    # Why the scenario accepts floor inside the region where occlusion matters that no scanner
    # sees (empty: it accepts none, and a trial warns about any).
    blind_area_reason: str = ""

    CHECKS: typing.ClassVar[Checks] = (
        shape("vertices", dims=(None, 2), min_rows=3),
        finite("vertices"),
    )

    def validate(self, where: str = "floor") -> "Floor":
        """Raises ValueError naming every bad field under `where`; returns self."""
        v = Validation(self, where)
        if v.ok("vertices"):
            poly = np.asarray(self.vertices, dtype=float)
            if v.require(abs(polygon_area(poly)) > 1e-6, "vertices", "a polygon with an area"):
                v.require(
                    is_simple_polygon(poly, 1e-9),
                    "vertices",
                    "a simple polygon",
                    why="no repeated vertices, no crossing edges",
                )
            if self.edges:
                v.require(
                    len(self.edges) == len(self.vertices),
                    "edges",
                    f"one kind per edge ({len(self.vertices)})",
                    value=len(self.edges),
                )
        for i, kind in enumerate(self.edges):
            v.require(kind in EDGE_KINDS, f"edges[{i}]", f"one of {list(EDGE_KINDS)}", value=kind)
        return v.finish()

    def polygon(self) -> np.ndarray:
        """The floor as a counter-clockwise (K, 2) array."""
        poly = np.asarray(self.vertices, dtype=float).reshape(-1, 2)
        return poly[::-1].copy() if polygon_area(poly) < 0 else poly.copy()

    def edge_kinds(self) -> list[str]:
        """The kind of each edge of `polygon()` (counter-clockwise order)."""
        n = len(self.vertices)
        kinds = list(self.edges) if self.edges else [ENTRANCE] * n
        if polygon_area(np.asarray(self.vertices, dtype=float)) < 0:
            # Reversing the vertices reverses the edges: edge i of the reversed ring runs
            # from vertex n-1-i to vertex n-2-i, which was edge n-2-i.
            kinds = [kinds[(n - 2 - i) % n] for i in range(n)]
        return kinds

    def entrances(self) -> list[tuple[np.ndarray, np.ndarray]]:
        """The entrance edges of `polygon()` as (start, end) pairs."""
        poly = self.polygon()
        n = poly.shape[0]
        return [
            (poly[i], poly[(i + 1) % n])
            for i, kind in enumerate(self.edge_kinds())
            if kind == ENTRANCE
        ]

    def barriers(self) -> list[tuple[np.ndarray, np.ndarray]]:
        """The wall and fence edges of `polygon()` as (start, end) pairs."""
        poly = self.polygon()
        n = poly.shape[0]
        return [
            (poly[i], poly[(i + 1) % n])
            for i, kind in enumerate(self.edge_kinds())
            if kind != ENTRANCE
        ]

    def crossing_segments(self, path) -> list[int]:
        """The indices of the segments of `path` ((K, 2) waypoints) that cross or touch a wall
        or a fence."""
        barriers = self.barriers()
        points = np.asarray(path, dtype=float).reshape(-1, 2)
        if not barriers or points.shape[0] < 2:
            return []
        a = np.array([b[0] for b in barriers])
        b = np.array([b[1] for b in barriers])
        touch = segments_touch(points[:-1], points[1:], a, b, 0.0)
        return [int(i) for i in np.flatnonzero(touch.any(axis=1))]

    def is_closed(self) -> bool:
        """Whether the floor has no entrance (nobody can come in while the robot runs)."""
        return ENTRANCE not in self.edge_kinds()


def _segment_distances(points: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    d = b - a
    length2 = float(d @ d)
    t = np.zeros(points.shape[0]) if length2 == 0.0 else ((points - a) @ d) / length2
    t = np.clip(t, 0.0, 1.0)
    return np.hypot(*(points - (a + t[:, None] * d)).T)


@dc.dataclass
class FloorGrid:
    """A floor on a square grid: cell (i, j) covers [x0 + j s, x0 + (j+1) s] x
    [y0 + i s, y0 + (i+1) s]."""

    # The lower-left corner of cell (0, 0) (m).
    origin: np.ndarray
    # The cell size s (m).
    cell: float
    # (rows, columns).
    shape: tuple[int, int]
    # Cells any part of which may lie on the floor.
    floor: np.ndarray
    # Cells outside the floor within one cell of an entrance: a person may always be there.
    entrance_band: np.ndarray

    @classmethod
    def of(cls, floor: Floor, cell: float, margin_cells: int = 2) -> "FloorGrid":
        """Rasterises `floor` with cells of size `cell`, with `margin_cells` cells beyond it."""
        poly = floor.polygon()
        lo = poly.min(axis=0) - margin_cells * cell
        hi = poly.max(axis=0) + margin_cells * cell
        columns, rows = (int(np.ceil(v)) for v in (hi - lo) / cell)
        grid = cls(np.asarray(lo, dtype=float), float(cell), (rows, columns), None, None)
        centres = grid.centres().reshape(-1, 2)
        half_diagonal = cell * np.sqrt(0.5)
        n = poly.shape[0]
        edge_distance = np.min(
            [_segment_distances(centres, poly[i], poly[(i + 1) % n]) for i in range(n)], axis=0
        )
        inside = points_in_polygon(centres, poly)
        on_floor = inside | (edge_distance <= half_diagonal)
        band = np.zeros(centres.shape[0], dtype=bool)
        for a, b in floor.entrances():
            band |= _segment_distances(centres, a, b) <= cell + half_diagonal
        band &= ~inside
        grid.floor = on_floor.reshape(rows, columns)
        grid.entrance_band = band.reshape(rows, columns)
        return grid

    def centres(self) -> np.ndarray:
        """(rows, columns, 2) cell centres in R (m)."""
        rows, columns = self.shape
        xs = self.origin[0] + (np.arange(columns) + 0.5) * self.cell
        ys = self.origin[1] + (np.arange(rows) + 0.5) * self.cell
        return np.stack(np.meshgrid(xs, ys), axis=-1)

    def corners(self) -> np.ndarray:
        """(rows, columns, 4, 2) corners of every cell in R (m)."""
        c = self.centres()[:, :, None, :]
        h = 0.5 * self.cell
        offsets = np.array([[-h, -h], [h, -h], [h, h], [-h, h]])
        return c + offsets[None, None, :, :]

    def index_of(self, points) -> tuple[np.ndarray, np.ndarray]:
        """(rows, columns) of the cells holding `points` (K, 2), clipped to the grid."""
        p = (np.asarray(points, dtype=float).reshape(-1, 2) - self.origin) / self.cell
        j = np.clip(np.floor(p[:, 0]).astype(int), 0, self.shape[1] - 1)
        i = np.clip(np.floor(p[:, 1]).astype(int), 0, self.shape[0] - 1)
        return i, j
