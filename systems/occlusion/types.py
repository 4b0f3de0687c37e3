"""Parameters, inputs and results of the occlusion computation.

OcclusionParams configures systems.occlusion.compute and the
OcclusionDetector (systems.occlusion.detector); ScannerView is one scan in the robot
frame R; OcclusionResult is what compute_occlusion returns. All positions are
metres in R, angles radians.
"""

import dataclasses as dc
import math
import typing

import numpy as np

from systems.config_checks import (
    Checks,
    Validation,
    boolean,
    in_range,
    integer,
    non_negative,
    positive,
)
from systems.formats import DYNAMIC, STATIC
from systems.occlusion.planar.polygon import is_simple_polygon, polygon_area


def _default_polygon() -> list[list[float]]:
    return [[-3.0, -2.0], [3.0, -2.0], [3.0, 2.0], [-3.0, 2.0]]


@dc.dataclass
class OcclusionParams:
    """Parameters of the occlusion detector; loadable with yaml_load_typed.

    Design: docs/occlusion.md.
    """

    # When false, nothing is computed and the port reads valid = 0.
    enabled: bool = True
    # The protected area, a simple polygon in R, as a list of [x, y] vertices (m), in either
    # orientation. In a scenario, empty means derived from the cell (ssm_diagram.coverage).
    protected_polygon: list[list[float]] = dc.field(default_factory=_default_polygon)
    # How much shorter a merged edge may make the visible region at any beam, and how close to
    # its background range a current range must be to count as background (m).
    range_merge_tolerance: float = 0.03
    # The capacity of the occlusion_regions port: regions.
    max_regions: int = 16
    # The capacity of the occlusion_regions port: vertices per region.
    max_vertices: int = 32
    # Merged regions smaller than this are not reported (m²).
    min_region_area: float = 1e-3
    # The geometric tolerance of node merging and touching tests (m).
    epsilon: float = 1e-8
    # How far beyond the protected polygon and the scanner origins rays are still traced (m).
    box_margin: float = 0.5
    # The widest beam sector one merged edge may span (degrees).
    max_merge_span_deg: float = 45.0
    # With the scenario's floor: report only the part of each region where an unseen person
    # could be, reasoned over time (systems.occlusion.hidden; docs/occluded_space.md).
    over_time: bool = True
    # The cell size of that reasoning's grid (m).
    hidden_cell: float = 0.05

    CHECKS: typing.ClassVar[Checks] = (
        boolean("enabled", "over_time"),
        positive("epsilon", "box_margin", "hidden_cell"),
        non_negative("range_merge_tolerance", "min_region_area"),
        integer("max_regions", low=1),
        integer("max_vertices", low=4),
        in_range("max_merge_span_deg", low=0.0, high=90.0, bounds="(]"),
    )

    def validate(self, where: str = "occlusion", derived_ok: bool = False) -> "OcclusionParams":
        """Raises ValueError naming every bad field under `where`; returns self. With
        `derived_ok`, an empty protected polygon (to be derived) is accepted."""
        v = Validation(self, where)
        polygon = self.protected_polygon
        if (not derived_ok or polygon) and v.ok("protected_polygon"):
            rows = np.asarray(polygon, dtype=float)
            v.require(
                rows.ndim == 2
                and rows.shape[0] >= 3
                and rows.shape[1] == 2
                and bool(np.all(np.isfinite(rows))),
                "protected_polygon",
                "at least 3 finite [x, y] vertices"
                + (" (or empty: derived)" if derived_ok else ""),
            )
        if polygon and v.ok("protected_polygon", "epsilon"):
            poly = np.asarray(self.protected_polygon, dtype=float)
            area = abs(polygon_area(poly)) > 100 * self.epsilon**2
            if v.require(area, "protected_polygon", "a polygon with an area"):
                v.require(
                    is_simple_polygon(poly, self.epsilon),
                    "protected_polygon",
                    "a simple polygon",
                    why="no repeated vertices, no crossing edges",
                )
        return v.finish()

    def polygon(self) -> np.ndarray:
        """The protected polygon as a counter-clockwise (K, 2) array."""
        poly = np.asarray(self.protected_polygon, dtype=float).reshape(-1, 2)
        return poly[::-1].copy() if polygon_area(poly) < 0 else poly.copy()


@dc.dataclass
class ScannerView:
    """One scan in the robot frame R."""

    # The sensor location (2,) in R (m).
    origin: np.ndarray
    # The beam bearings in R (N,) (rad), strictly monotonic and spanning less than 2π (a
    # clockwise scan is reversed on construction).
    angles: np.ndarray
    # The ranges (N,) (m): +inf for no return within max_range, NaN for unknown.
    ranges: np.ndarray
    # The scanner's maximum range (m).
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
    """What compute_occlusion found."""

    # The statically occluded regions: counter-clockwise (K, 2) polygons in R (m); holes are
    # joined by a doubled bridge edge.
    static: list[np.ndarray] = dc.field(default_factory=list)
    # The dynamically occluded regions, likewise.
    dynamic: list[np.ndarray] = dc.field(default_factory=list)
    # The static regions' areas (m²).
    static_areas: list[float] = dc.field(default_factory=list)
    # The dynamic regions' areas (m²).
    dynamic_areas: list[float] = dc.field(default_factory=list)
    # The total static area (m²).
    static_area: float = 0.0
    # The total dynamic area (m²).
    dynamic_area: float = 0.0
    # The protected polygon's area (m²).
    protected_area: float = 0.0
    # The computation failed and the whole protected polygon is reported as dynamic.
    fallback: bool = False
    # Short strings, e.g. "disabled", "fallback: ...", "unknown_beams", "retried",
    # "degenerate_faces", "small_regions_dropped".
    flags: tuple[str, ...] = ()
    # The number of nodes of the combined planar graph.
    num_nodes: int = 0
    # The number of faces of the combined planar graph.
    num_faces: int = 0

    @property
    def ok(self) -> bool:
        """True when the regions are the result of a successful computation."""
        return not self.fallback and "disabled" not in self.flags

    def regions(self) -> list[tuple[int, np.ndarray]]:
        """[(kind, polygon)] with the static regions first."""
        return [(STATIC, p) for p in self.static] + [(DYNAMIC, p) for p in self.dynamic]
