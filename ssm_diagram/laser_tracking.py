"""Scenario config and diagram wiring of the laser human-tracking pipeline (§3).

Two simulated scanners see the people's legs and the workcell; their scans
travel over a link with the scanner's transmission latency to the tracker,
whose output reaches the SSM controller after its processing latency. The
tracker maps scanner S's points into the robot frame with
X_RS = X_RT * X_TS: the scanner-to-scanner registration X_TS (into the tracker
frame T) and the tracker-to-robot calibration X_RT, both in the format that
``experiments/calibrate.py`` writes.

The occlusion detector (NISTIR 7851 Appendix A, systems/occlusion.py) runs
beside the tracker: it reads the same delayed scans and the tracker's recorded
background, ticks with the tracker, and its occluded regions reach the SSM
controller over a link with the same processing latency, so regions and tracks
of one tick arrive together (the controller's ownership rule compares them).
"""


import dataclasses as dc

import numpy as np
from pydrake.systems.primitives import ConstantVectorSource

import robot_models
from ssm_diagram.hardware import LcmScans, SimScans
from ssm_diagram.timing import TimingStage
from systems.geometry2d import Pose2d
from systems.human_tracker import HumanTracker, HumanTrackerParams
from systems.laser_scanner import LaserScanner, LaserScannerParams, beam_angles
from systems.occlusion import OcclusionDetector, OcclusionParams


def _default_scanners() -> dict[str, LaserScannerParams]:
    scanners = {}
    for name, frame in (("a", "scanner_a_mount"), ("b", "scanner_b_mount")):
        mount = robot_models.SCANNER_MOUNTS[frame]
        scanners[name] = LaserScannerParams(
            name=name, mount_x=mount.x, mount_y=mount.y, mount_z=mount.z, mount_yaw=mount.yaw,
            seed=1 if name == "a" else 2)
    return scanners


def _default_registration() -> dict[str, Pose2d]:
    # A perfect calibration: the tracker frame is the robot frame and each
    # scanner is where the workcell model puts it.
    return {name: Pose2d(p.mount_x, p.mount_y, p.mount_yaw)
            for name, p in _default_scanners().items()}


def _cell_tracker_params() -> HumanTrackerParams:
    # The monitored region must reach at least S beyond everything the robot
    # can reach, or a person is first seen already inside S (see
    # ssm_diagram.timing.coverage_warnings). The robot's circles span about
    # x in [-1.0, 1.0] (rail travel of the §9 trials) and y in [0, 1.0]; with
    # S = 2.15 m that is x in [-3.2, 3.2], y in [-2.2, 3.2].
    return HumanTrackerParams(monitored_region=[-4.5, 4.5, -4.0, 4.5],
                              protected_region=[-3.5, 3.5, -3.0, 3.5])


# The cell's protected polygon for occlusion detection, x_min, x_max, y_min, y_max in R.
CELL_OCCLUSION_BOX = (-2.25, 2.25, -1.25, 3.5)


def _box(x_min, x_max, y_min, y_max) -> list[list[float]]:
    return [[x_min, y_min], [x_max, y_min], [x_max, y_max], [x_min, y_max]]


def _cell_occlusion_params() -> OcclusionParams:
    return OcclusionParams(protected_polygon=_box(*CELL_OCCLUSION_BOX))


@dc.dataclass
class LaserTracker:
    """Scenario tag !LaserTracker: two scanners and the tracker of §3.

    registration: X_TS per scanner (tracker frame T), e.g. from
    ``ssm-calibrate scanners``; tracker_to_robot: X_RT from
    ``ssm-calibrate robot``. record_background_at: when the background is
    recorded (the cell must be empty then; people enter later).

    occlusion: the occluded-region detector of Appendix A (``enabled: false``
    leaves it out of the diagram and the SSM controller without an
    occlusion input). Its default protected polygon is the §9 cell between
    the columns and in front of the conveyor, x in [-2.25, 2.25], y in
    [-1.25, 3.5] (CELL_OCCLUSION_BOX): the conveyor side (y < -1.3) is a
    physical barrier, and the rail columns (inner faces at x = ±2.35) are
    the cell's guarded boundary; what lies beyond them is outside the SSM's
    protected area. With this polygon the cell has no static blind spot
    inside: each column hides a wedge south of it from its own scanner, but
    the other scanner sees that wedge, and the conveyor legs' shadows lie
    south of y = -1.3 (tests/test_occlusion_ssm.py checks it on the exact
    background and on recorded, noisy ones). The x limits stop 10 cm short
    of the column faces: in front of column B's west face only scanner A
    sees (column B hides it from scanner B), and there the recorded, noisy
    background, shortened by up to range_merge_tolerance by the detector's
    conservative node reduction, leaves static slivers of 20-30 cm² within
    ~3 cm of the face (likewise at column A). With the edge at the faces
    (x = ±2.35) they appear with every recorded background, and the SSM
    would keep every robot circle S away from them; at ±2.32 they are gone
    already. Nobody fits in the 10 cm strip between, which scanner A sees
    (a leg is 12 cm across).
    occlusion_latency: extra latency (s) of the occlusion output beyond the
    tracker's processing latency (0: the detector runs beside the tracker and
    finishes within it; see ssm-bench for its compute time).
    """

    tracker: HumanTrackerParams = dc.field(default_factory=_cell_tracker_params)
    scanners: dict[str, LaserScannerParams] = dc.field(default_factory=_default_scanners)
    registration: dict[str, Pose2d] = dc.field(default_factory=_default_registration)
    tracker_to_robot: Pose2d = dc.field(default_factory=Pose2d)
    record_background_at: float = 0.0
    scans: SimScans | LcmScans = dc.field(default_factory=SimScans)
    occlusion: OcclusionParams = dc.field(default_factory=_cell_occlusion_params)
    occlusion_latency: float = 0.0

    @property
    def max_objects(self) -> int:
        """Capacity of the tracked-objects port."""
        return self.tracker.max_objects

    def validate(self, where: str = "tracker") -> None:
        """Raises ValueError naming the offending field."""
        if not self.scanners:
            raise ValueError(f"{where}.scanners: at least one scanner is needed")
        for name, params in self.scanners.items():
            try:
                params.validate()
            except ValueError as error:
                raise ValueError(f"{where}.scanners.{name}: {error}") from None
            if name not in self.registration:
                raise ValueError(f"{where}.registration.{name}: missing for scanner {name}")
        extra = set(self.registration) - set(self.scanners)
        if extra:
            raise ValueError(f"{where}.registration: unknown scanners {sorted(extra)}")
        try:
            self.tracker.validate()
        except ValueError as error:
            raise ValueError(f"{where}.tracker: {error}") from None
        if self.record_background_at < 0:
            raise ValueError(f"{where}.record_background_at: must be >= 0")
        try:
            self.occlusion.validate()
        except ValueError as error:
            raise ValueError(f"{where}.occlusion: {error}") from None
        if not self.occlusion_latency >= 0:
            raise ValueError(f"{where}.occlusion_latency: must be >= 0")

    def X_RS(self, name: str) -> Pose2d:
        """Where the tracker believes scanner `name` is, in the robot frame."""
        return self.tracker_to_robot.compose(self.registration[name])

    def timing_stages(self) -> list[TimingStage]:
        """The human path of Fig. 2 for this tracker (worst case over the scanners)."""
        slowest = max(self.scanners.values(),
                      key=lambda p: 1.0 / p.rate_hz + p.transmission_latency)
        return [
            TimingStage("scan period", 1.0 / slowest.rate_hz, "human", "period"),
            TimingStage("scan transmission", slowest.transmission_latency, "human", "latency"),
            TimingStage("tracker tick", self.tracker.scan_period, "human", "period"),
            TimingStage("tracking processing", self.tracker.processing_latency, "human",
                        "latency"),
        ] + ([TimingStage("occlusion processing beyond tracking", self.occlusion_latency,
                          "human", "latency")]
             if self.occlusion.enabled and self.occlusion_latency > 0 else [])


def add_laser_tracking(builder, config: LaserTracker, legs_port, add_delay) -> dict:
    """Adds the scanners, the tracker and the occlusion detector; returns their ports.

    add_delay(port, latency, name) inserts a transport delay. The dict has
    "tracked_objects" (delayed), "scans" (name → the delayed scan the tracker
    reads), "tracker" (the HumanTracker) and, when config.occlusion.enabled,
    "occlusion_regions" (the detector's output after the tracker's
    processing latency plus occlusion_latency) and "occlusion_detector".
    """
    polygons = [np.asarray(o.vertices, float) for o in robot_models.WORKCELL_OBSTACLES_2D]
    max_legs = legs_port.size() // 4
    scanner_configs = {name: (config.X_RS(name), beam_angles(params))
                       for name, params in config.scanners.items()}
    tracker = builder.AddNamedSystem(
        "tracker", HumanTracker(scanner_configs, config.tracker,
                                update_period=config.tracker.scan_period))
    scans = {}
    for name, params in config.scanners.items():
        scanner = builder.AddNamedSystem(f"laser_scanner_{name}",
                                         LaserScanner(params, max_legs, polygons))
        builder.Connect(legs_port, scanner.GetInputPort("legs"))
        scan = add_delay(scanner.GetOutputPort("scan"), params.transmission_latency,
                         f"scan_link_{name}")
        builder.Connect(scan, tracker.GetInputPort(f"scan_{name}"))
        scans[name] = scan
    record = builder.AddNamedSystem("record_background", _StepSource(
        config.record_background_at))
    builder.Connect(record.get_output_port(), tracker.GetInputPort("record_background"))
    tracks = add_delay(tracker.GetOutputPort("tracked_objects"),
                       config.tracker.processing_latency, "tracker_link")
    ports = {"tracked_objects": tracks, "scans": scans, "tracker": tracker}
    if config.occlusion.enabled:
        detector = builder.AddNamedSystem("occlusion_detector", OcclusionDetector(
            {name: (config.X_RS(name), beam_angles(params), params.max_range)
             for name, params in config.scanners.items()},
            config.occlusion, period=config.tracker.scan_period))
        for name in config.scanners:
            builder.Connect(scans[name], detector.GetInputPort(f"scan_{name}"))
            builder.Connect(tracker.GetOutputPort(f"background_ranges_{name}"),
                            detector.GetInputPort(f"background_ranges_{name}"))
        ports["occlusion_detector"] = detector
        ports["occlusion_regions"] = add_delay(
            detector.GetOutputPort("occlusion_regions"),
            config.tracker.processing_latency + config.occlusion_latency, "occlusion_link")
    return ports


def _StepSource(at: float):
    """A counter that reads 0 before `at` and 1 from then on (one background recording)."""
    if at <= 0:
        return ConstantVectorSource(np.ones(1))
    from pydrake.systems.primitives import TrajectorySource
    from pydrake.trajectories import PiecewisePolynomial

    return TrajectorySource(PiecewisePolynomial.ZeroOrderHold(
        [0.0, at, at + 1.0], np.array([[0.0, 1.0, 1.0]])))
