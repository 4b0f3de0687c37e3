"""The occlusion detector (NISTIR 7851 Appendix A): the regions the scanners cannot see,
its planar graph (``planar``) and its compiled per-scan computation (``scan``); the floor
people can reach, where occlusion matters on it and its blind part (``coverage``), and the
hidden set of places an unseen person could be (``hidden``).
"""

from systems.occlusion.compute import compute_occlusion
from systems.occlusion.coverage import CellCoverage, cell_coverage, derived_polygon, visible_points
from systems.occlusion.detector import OcclusionDetector
from systems.occlusion.floor import EDGE_KINDS, ENTRANCE, FENCE, WALL, Floor, FloorGrid
from systems.occlusion.hidden import HiddenSpace
from systems.occlusion.planar.polygon import (
    convex_hull,
    cross2,
    point_segment_distance,
    points_in_polygon,
    polygon_area,
)
from systems.occlusion.rings import OcclusionCache
from systems.occlusion.types import OcclusionParams, ScannerView

__all__ = [
    "EDGE_KINDS",
    "ENTRANCE",
    "FENCE",
    "WALL",
    "CellCoverage",
    "Floor",
    "FloorGrid",
    "HiddenSpace",
    "OcclusionCache",
    "OcclusionDetector",
    "OcclusionParams",
    "ScannerView",
    "cell_coverage",
    "compute_occlusion",
    "convex_hull",
    "cross2",
    "derived_polygon",
    "point_segment_distance",
    "points_in_polygon",
    "polygon_area",
    "visible_points",
]
