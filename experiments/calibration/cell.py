"""The cells the calibration runs in, with a known truth: the built-in synthetic cell (W,
NISTIR 7851 §3 / Figure 3), or a scenario's own (its scanners and its solids), and the runs."""

import dataclasses as dc
import math

import numpy as np

from experiments.calibration.robot import (
    detect_tube,
    register_tracker_to_robot,
)
from experiments.calibration.scanners import (
    ScannerRegistrationOptions,
    pose_error,
    register_scanners,
)
from ssm_diagram.models import cell_solids, scenario_models
from systems.geometry2d import Pose2d
from systems.world.cell_obstacles import scanner_polygons
from systems.world.laser_scanner import scan_rng, simulate_scan
from systems.world.laser_scanner_params import LaserScannerParams

# ---------------------------------------------------------------------------
# The built-in synthetic cell (W), NISTIR 7851 §3 / Figure 3.


def square(center, side: float) -> np.ndarray:
    """The CCW corners of an axis-aligned square."""
    h = 0.5 * side
    cx, cy = center
    return np.array([[cx - h, cy - h], [cx + h, cy - h], [cx + h, cy + h], [cx - h, cy + h]])


CELL_POLES_W = np.array([[-0.9, 1.1, 0.05], [0.6, -0.7, 0.05], [1.0, 1.4, 0.05]])


def synthetic_cell() -> list[np.ndarray]:
    """Static polygons in W: two 0.3 m columns at (+-2.5, 0) and four 0.08 m
    conveyor legs at x in {-1.5, 1.5}, y in {-1.9, -1.3}."""
    polygons = [square((-2.5, 0.0), 0.3), square((2.5, 0.0), 0.3)]
    polygons += [square((x, y), 0.08) for x in (-1.5, 1.5) for y in (-1.9, -1.3)]
    return polygons


def synthetic_scanners(noise: float = 0.01) -> dict:
    """Configured (nominal) scanner params and the true mounts in the cell."""
    config = {
        "a": LaserScannerParams(
            name="a",
            mount_x=-2.5,
            mount_y=0.35,
            mount_z=0.40,
            mount_yaw=0.0,
            range_noise_sigma=noise,
            seed=1,
        ),
        "b": LaserScannerParams(
            name="b",
            mount_x=2.5,
            mount_y=0.35,
            mount_z=0.43,
            mount_yaw=math.pi,
            range_noise_sigma=noise,
            seed=2,
        ),
    }
    true = {
        "a": dc.replace(config["a"], mount_x=-2.48, mount_y=0.34, mount_yaw=0.012),
        "b": dc.replace(config["b"], mount_x=2.53, mount_y=0.37, mount_yaw=math.pi - 0.021),
    }
    return {"config": config, "true": true}


def simulate_frames(
    params: LaserScannerParams, circles, polygons, frames: int, first_index: int = 0
) -> np.ndarray:
    """(frames, N) scans with the per-scan rng of the LaserScanner system."""
    return np.array(
        [
            simulate_scan(params, circles, polygons, scan_rng(params.seed, first_index + k))
            for k in range(frames)
        ]
    )


@dc.dataclass
class CalibrationCell:
    """A cell to calibrate in: each scanner's configured mount, where it truly stands, and what
    it sees there. The first scanner is the reference the others are registered to."""

    config: dict[str, LaserScannerParams]
    true: dict[str, LaserScannerParams]
    polygons: dict[str, list[np.ndarray]]  # the static polygons each true scanner ray-casts

    @property
    def reference(self) -> str:
        return next(iter(self.config))


def synthetic_calibration_cell(noise: float = 0.01) -> CalibrationCell:
    """The built-in synthetic cell (synthetic_cell, synthetic_scanners)."""
    scanners = synthetic_scanners(noise)
    polygons = synthetic_cell()
    return CalibrationCell(
        scanners["config"], scanners["true"], {name: polygons for name in scanners["true"]}
    )


# How far each scanner of a scenario's cell truly stands from its configured mount (dx, dy in
# m, dyaw in rad), in turn: the synthetic cell's errors.
MOUNT_ERRORS = ((0.02, -0.01, 0.012), (0.03, 0.02, -0.021), (-0.025, 0.015, 0.018))


def scenario_calibration_cell(scenario, noise: float = 0.01) -> CalibrationCell:
    """The cell of a scenario's !LaserTracker: its scanners as configured, each truly standing
    MOUNT_ERRORS off its mount, seeing the cell's solids cut by its plane
    (ssm_diagram.models.cell_solids)."""
    solids = cell_solids(scenario_models(scenario))
    config, true, polygons = {}, {}, {}
    for k, (name, params) in enumerate(scenario.tracker.scanners.items()):
        config[name] = dc.replace(params, range_noise_sigma=noise)
        dx, dy, dyaw = MOUNT_ERRORS[k % len(MOUNT_ERRORS)]
        true[name] = dc.replace(
            config[name],
            mount_x=params.mount_x + dx,
            mount_y=params.mount_y + dy,
            mount_yaw=params.mount_yaw + dyaw,
        )
        polygons[name] = scanner_polygons(solids, true[name])
    if len(config) < 2:
        raise ValueError("the scenario's laser tracker needs at least two scanners to register")
    return CalibrationCell(config, true, polygons)


def _register_pair(cell, name, frames, circles, targets, init_error_m, init_error_deg, seed):
    reference = cell.reference
    true = {k: dc.replace(v, seed=v.seed + 100 * seed) for k, v in cell.true.items()}
    ranges_a = simulate_frames(true[reference], circles, cell.polygons[reference], frames)
    ranges_b = simulate_frames(true[name], circles, cell.polygons[name], frames)
    X_AB_true = true[reference].X_WS().inverse().compose(true[name].X_WS())
    direction = np.random.default_rng(seed).uniform(0.0, 2.0 * math.pi)
    offset = Pose2d(
        init_error_m * math.cos(direction),
        init_error_m * math.sin(direction),
        math.radians(init_error_deg),
    )
    initial = Pose2d(X_AB_true.x + offset.x, X_AB_true.y + offset.y, X_AB_true.yaw + offset.yaw)
    options = ScannerRegistrationOptions(target_radius=0.05 if targets else None)
    result = register_scanners(
        ranges_a, ranges_b, cell.config[reference], cell.config[name], initial, options
    )
    return {
        "result": result,
        "truth": X_AB_true,
        "initial": initial,
        "error": pose_error(result.X, X_AB_true),
        "initial_error": pose_error(initial, X_AB_true),
    }


def run_synthetic_scanners(
    frames: int = 50,
    noise: float = 0.01,
    targets: bool = True,
    init_error_m: float = 0.3,
    init_error_deg: float = 10.0,
    seed: int = 0,
    cell: CalibrationCell | None = None,
) -> dict:
    """Simulates background scans and registers every scanner to the reference (the first;
    the synthetic cell's a) of `cell` (default: the synthetic cell); returns the report: the
    first pair's at the top level, every pair's under "pairs"."""
    cell = synthetic_calibration_cell(noise) if cell is None else cell
    circles = CELL_POLES_W if targets else np.zeros((0, 3))
    X_TA = cell.config[cell.reference].X_WS()
    pairs, registrations = {}, {cell.reference: X_TA}
    for name in cell.config:
        if name == cell.reference:
            continue
        pairs[name] = _register_pair(
            cell, name, frames, circles, targets, init_error_m, init_error_deg, seed
        )
        registrations[name] = X_TA.compose(pairs[name]["result"].X)
    first = next(iter(pairs.values()))
    return {**first, "pairs": pairs, "registrations": registrations, "cell": cell}


def run_synthetic_robot(
    frames: int = 20,
    noise: float = 0.01,
    robot_noise: float = 0.0005,
    seed: int = 0,
    cell: CalibrationCell | None = None,
) -> dict:
    """Registers the scanners of `cell` (default: the synthetic cell), then runs the tube
    calibration; returns the report."""
    scanners = run_synthetic_scanners(frames=50, noise=noise, seed=seed, cell=cell)
    cell = scanners["cell"]
    true = cell.true
    registrations = scanners["registrations"]
    X_WR = Pose2d(0.12, 0.55, math.pi / 2 + 0.03)
    # T is anchored to the reference's configured mount: X_WT = X_WA(true) X_TA^-1.
    reference = cell.reference
    X_WT = true[reference].X_WS().compose(registrations[reference].inverse())
    X_RT_true = X_WR.inverse().compose(X_WT)
    tube_W = np.array([[-1.2, 1.3], [1.3, 1.1], [0.2, -0.8], [-0.5, 1.8]])
    rng = np.random.default_rng(seed)
    backgrounds = {
        k: simulate_frames(v, np.zeros((0, 3)), cell.polygons[k], frames, 1000)
        for k, v in true.items()
    }
    p_T_list, p_R_list, detections = [], [], []
    for i, p_W in enumerate(tube_W):
        circle = np.array([[p_W[0], p_W[1], 0.05]])
        scans = {
            k: simulate_frames(v, circle, cell.polygons[k], frames, 2000 + 100 * i)
            for k, v in true.items()
        }
        p_R = X_WR.inverse().transform(p_W) + rng.normal(0.0, robot_noise, 2)
        p_T, info = detect_tube(scans, cell.config, registrations, backgrounds)
        p_T_list.append(p_T)
        p_R_list.append(p_R)
        detections.append(info)
    result = register_tracker_to_robot(p_T_list, p_R_list)
    result.details["detections"] = detections
    return {
        "result": result,
        "truth": X_RT_true,
        "error": pose_error(result.X, X_RT_true),
        "scanners": scanners,
    }
