"""The scenario's occlusion coverage: the derived region where occlusion matters, its blind
part, and the protected polygon the occlusion detector uses.

The region is every point of the scenario's floor within the largest S of any monitored point,
over the robot's whole range of motion (systems.occlusion.coverage). Here that motion is the
rail's travel, [interface.rail_min, interface.rail_max], with the arm at its nominal
configuration, sampled every `SWEEP_STEP` metres: the robot circles of §4 follow the rail and
their reach beyond the swept centres is already part of S. The blind part is computed for
simulated scanners from the cell's solids (ssm_diagram.models.cell_solids) cut by each
scanner's plane, ray-cast at its registered pose; the cell objects that no scan plane cuts are
listed (``OcclusionCoverage.unscanned``).

The detector's protected polygon defaults to a polygon that contains the region (the floor
clipped to the region's box); a scenario may give a larger one, never a smaller one: a
protected polygon, or a tracker region, that leaves part of the region out is a build error
naming the shortfall.
"""

from collections.abc import Sequence
import dataclasses as dc
import math

import numpy as np

from hardware.command_line import BuildError
from ssm_diagram.scenario import Scenario
from ssm_diagram.scenario_devices import LaserTracker, SimScans
from systems.occlusion.coverage import CellCoverage, cell_coverage, derived_polygon
from systems.robot.kinematics import RobotKinematics
from systems.ssm.separation import protective_separation
from systems.world.cell_obstacles import Solid, footprints, missed, scanner_polygons
from systems.world.laser_raycast import cast_rays

SWEEP_STEP = 0.02  # m of rail between swept poses
SHORTFALL_TOLERANCE = 1e-6  # m²


def occlusion_reach(scenario: Scenario) -> float:
    """The largest S of any monitored point: static eq. (1) at the larger of the SSM's K_R and
    the programmed speed (m)."""
    ssm = scenario.ssm
    speed = max(ssm.robot_speed, scenario.interface.programmed_speed)
    return float(protective_separation(ssm.human_speed, speed, ssm))


def swept_points(scenario: Scenario, kinematics: RobotKinematics) -> np.ndarray:
    """(M, 2) the robot circle centres over the rail's travel, in R."""
    p = scenario.interface
    steps = max(2, math.ceil((p.rail_max - p.rail_min) / SWEEP_STEP) + 1)
    points = []
    for rail in np.linspace(p.rail_min, p.rail_max, steps):
        q = np.concatenate(([rail], p.nominal_arm_positions))
        points.append(kinematics.point_positions(q)[:, :2])
    return np.vstack(points)


def scanner_backgrounds(config: LaserTracker, solids: Sequence[Solid]) -> list[tuple] | None:
    """[(origin, increasing bearings, background ranges, max range)] in R of simulated
    scanners, each ray-cast against the cell's solids cut by its plane
    (ssm_diagram.models.cell_solids), or None when the scans are not simulated (the background
    is then the recorded one, known only at run time)."""
    if not isinstance(config.scans, SimScans):
        return None
    views = []
    for name in config.scanner_names():
        polygons = scanner_polygons(solids, config.scanners[name])
        angles_S, max_range = config.beams(name)
        X_RS = config.X_RS(name)
        angles = X_RS.yaw + np.asarray(angles_S, dtype=float)
        if angles.size > 1 and angles[1] < angles[0]:
            angles = angles[::-1]
        origin = np.array([X_RS.x, X_RS.y])
        ranges = cast_rays(origin, angles, np.zeros((0, 3)), polygons, max_range)
        views.append((origin, angles, ranges, max_range))
    return views


@dc.dataclass
class OcclusionCoverage:
    """What the coverage check found for one scenario."""

    # The largest S (m).
    reach: float
    # The derived region and its blind part (None without simulated scanners).
    cells: CellCoverage | None
    # The detector's protected polygon (the scenario's, or the derived one).
    protected_polygon: list[list[float]]
    # Whether the protected polygon was derived.
    derived: bool
    # Warnings found while checking (the tracker's protected region).
    notes: list[str] = dc.field(default_factory=list)
    # The cell objects that no scanner's plane cuts (above or below every scan plane): no
    # scanner can see them, and they shadow nothing.
    unscanned: list[str] = dc.field(default_factory=list)

    @property
    def blind_area_m2(self) -> float | None:
        return None if self.cells is None else self.cells.blind_area_m2

    def warnings(self, scenario: Scenario) -> list[str]:
        """A warning for a blind area inside the region that the scenario does not explain."""
        area = self.blind_area_m2
        if not area:
            return list(self.notes)
        reason = scenario.floor.blind_area_reason
        text = (
            f"{area:.2f} m² of floor within S = {self.reach:.2f} m of the robot is seen by no "
            f"scanner: {self.cells.blind_summary()}"
        )
        if reason:
            return [*self.notes, f"{text} (accepted: {reason})"]
        return [*self.notes, f"{text}; the floor's blind_area_reason does not say why"]


def occlusion_coverage(
    scenario: Scenario, kinematics: RobotKinematics, solids: Sequence[Solid]
) -> OcclusionCoverage:
    """The scenario's coverage in the cell of `solids` (ssm_diagram.models.cell_solids); raises
    BuildError when the protected polygon or a tracker region leaves part of the derived
    region out."""
    config = scenario.tracker
    reach = occlusion_reach(scenario)
    swept = swept_points(scenario, kinematics)
    laser = isinstance(config, LaserTracker)
    backgrounds = scanner_backgrounds(config, solids) if laser else None
    scanners = [] if backgrounds is None else backgrounds
    params = list(config.scanners.values()) if laser else []
    obstacles = [polygon for _, polygon in footprints(solids, params)]
    cells = cell_coverage(scenario.floor, swept, reach, scanners, obstacles)
    unscanned = [s.name for s in missed(solids, [p.mount_z for p in params])] if laser else []
    given = isinstance(config, LaserTracker) and bool(config.occlusion.protected_polygon)
    if given:
        polygon = config.occlusion.protected_polygon
    else:
        polygon = derived_polygon(scenario.floor, swept, reach).tolist()
    notes = []
    if isinstance(config, LaserTracker) and isinstance(config.scans, SimScans):
        for name, (distance, yaw) in config.registration_errors().items():
            notes.append(
                f"scanner {name}'s registration is {distance:.3f} m and {yaw:.3f} rad from its "
                "mount pose: the occluded-space reasoning trusts the registration"
            )
    if isinstance(config, LaserTracker):
        problems = []
        if given and config.occlusion.enabled:
            short = cells.shortfall_m2(polygon)
            if short > SHORTFALL_TOLERANCE:
                problems.append(
                    f"scenario.tracker.occlusion.protected_polygon must contain the floor within "
                    f"S = {reach:.2f} m of the robot's whole travel, not leave {short:.2f} m² "
                    "of it out (leave it empty to derive it)"
                )
        short = cells.shortfall_box_m2(config.tracker.monitored_region)
        if short > SHORTFALL_TOLERANCE:
            problems.append(
                "scenario.tracker.tracker.monitored_region must contain the floor within "
                f"S = {reach:.2f} m of the robot's whole travel, not leave {short:.2f} m² of it "
                "out (a person would first be tracked inside S)"
            )
        if problems:
            raise BuildError("; ".join(problems))
        short = cells.shortfall_box_m2(config.tracker.protected_region)
        if short > SHORTFALL_TOLERANCE:
            notes.append(
                f"tracker protected_region {config.tracker.protected_region} leaves {short:.2f} "
                f"m² of the floor within S = {reach:.2f} m of the robot out: a track that "
                "vanishes there is not held (the occluded-space reasoning still holds the place)"
            )
    return OcclusionCoverage(
        reach, cells if backgrounds is not None else None, polygon, not given, notes, unscanned
    )
