"""The simulated world the sensors see: people and the mannequin, the laser scanners with
their ray casting, and the cell's static solids cut by the scan planes.
"""

from systems.world.cell_obstacles import (
    Solid,
    footprints,
    missed,
    scanner_polygons,
    sections,
    static_solids,
)
from systems.world.laser_raycast import (
    benchmark_raycast,
    cast_rays,
    cast_rays_static,
    pack_polygons,
    prepare_static_scene,
)
from systems.world.laser_scanner import LaserScanner, scan_rng, simulate_scan
from systems.world.laser_scanner_params import LaserScannerParams, beam_angles
from systems.world.people import PathTrajectory, People, PersonConfig, leg_positions

__all__ = [
    "LaserScanner",
    "LaserScannerParams",
    "PathTrajectory",
    "People",
    "PersonConfig",
    "Solid",
    "beam_angles",
    "benchmark_raycast",
    "cast_rays",
    "cast_rays_static",
    "footprints",
    "leg_positions",
    "missed",
    "pack_polygons",
    "prepare_static_scene",
    "scan_rng",
    "scanner_polygons",
    "sections",
    "simulate_scan",
    "static_solids",
]
