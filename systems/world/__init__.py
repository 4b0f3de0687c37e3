"""The simulated world the sensors see: people and the mannequin, and the laser scanners
with their ray casting.
"""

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
    "beam_angles",
    "benchmark_raycast",
    "cast_rays",
    "cast_rays_static",
    "leg_positions",
    "pack_polygons",
    "prepare_static_scene",
    "scan_rng",
    "simulate_scan",
]
