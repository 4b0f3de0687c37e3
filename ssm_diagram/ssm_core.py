"""The SSM core: everything that is the same in simulation and on hardware, built once.

``add_ssm_core`` adds, from the scenario:

* the human tracker (§3): the laser tracker (``HumanTracker`` on the scans,
  with its background recording) or the oracle tracker (ground-truth people);
* the occlusion detector of Appendix A on the same scans, whenever the laser
  tracker has ``occlusion.enabled``, and its regions into the controller;
* the robot circles (§4) from the robot status reports;
* the SSM controller (§5, eq. 1).

Both device sides (ssm_diagram.sim_devices, ssm_diagram.lcm_devices)
hand the core the same named ports (``CoreInputs``) and take its
``command``. Where the sensors are simulated, the tracker's processing
latency is an explicit delay line (``tracker_link``, ``occlusion_link``);
where they are real, that latency is the real computation's and no line is
added. Loggers and displays of core signals are added here too.
"""

from collections.abc import Sequence
import dataclasses as dc

import numpy as np
from pydrake.geometry import Meshcat
from pydrake.systems.framework import DiagramBuilder, LeafSystem, OutputPort
from pydrake.systems.primitives import (
    ConstantVectorSource,
    LogVectorOutput,
    TrajectorySource,
    VectorLogSink,
)
from pydrake.trajectories import PiecewisePolynomial

from ssm_diagram.links import DelayLines
from ssm_diagram.scenario import Scenario
from ssm_diagram.scenario_devices import LaserTracker
from systems.display.occlusion import add_occlusion_visualizer
from systems.display.ssm import SsmVisualizer
from systems.display.tracking import add_tracking_visualizer
from systems.occlusion.detector import OcclusionDetector
from systems.occlusion.floor import Floor
from systems.robot.circles import RobotCircles
from systems.robot.kinematics import RobotKinematics
from systems.ssm.controller import SsmController
from systems.tracking.oracle import OracleTracker, OracleTrackerSystem
from systems.tracking.tracker import HumanTracker
from systems.world.cell_obstacles import Solid

CORE_SYSTEMS = (
    "tracker",
    "record_background",
    "occlusion_detector",
    "robot_circles",
    "ssm_controller",
)
"""The subsystem names of the core (record_background and occlusion_detector: laser only)."""

GROUND_TRUTH_PORTS = ("robot_state", "robot_circles_exact")
"""Core ports that exist only in simulation, where ground truth is known."""


@dc.dataclass
class CoreInputs:
    """What a device side hands the core, under the same names on both sides.

    robot_status: the robot's position reports (formats.ROBOT_STATUS) as they
    arrive. robot_state: the plant's true state (simulation only; it gives the
    exact circles the verdict uses). scans: scanner name → the scan as it
    reaches the tracker (laser tracker). beams: scanner name → (beam angles,
    max range) where the device side knows them better than the scenario
    (a scanner's own geometry, hardware.scan_geometry); others are
    ``LaserTracker.beams``. people: the people ground truth
    (oracle tracker). simulated_sensing: add delay lines for the tracker's
    processing latency (the sensors are simulated, so nothing else takes
    that time).
    """

    robot_status: OutputPort
    robot_state: OutputPort | None = None
    scans: dict[str, OutputPort] = dc.field(default_factory=dict)
    beams: dict[str, tuple] = dc.field(default_factory=dict)
    people: OutputPort | None = None
    max_people: int = 1
    simulated_sensing: bool = True
    # The occlusion detector's protected polygon (ssm_diagram.coverage); None: the scenario's.
    protected_polygon: list | None = None


@dc.dataclass
class SsmCore:
    """The core's systems and its named output ports."""

    tracker: LeafSystem
    robot_circles: RobotCircles
    ssm_controller: SsmController
    occlusion_detector: LeafSystem | None
    ports: dict[str, OutputPort]
    scans: dict[str, OutputPort]

    @property
    def command(self) -> OutputPort:
        return self.ports["command"]


def _step_source(at: float) -> LeafSystem:
    """A counter that reads 0 before `at` and 1 from then on (one background recording)."""
    if at <= 0:
        return ConstantVectorSource(np.ones(1))
    return TrajectorySource(
        PiecewisePolynomial.ZeroOrderHold([0.0, at, at + 1.0], np.array([[0.0, 1.0, 1.0]]))
    )


def add_laser_tracker(
    builder: DiagramBuilder,
    config: LaserTracker,
    scans: dict[str, OutputPort],
    links: DelayLines,
    *,
    simulated_sensing: bool = True,
    beams: dict[str, tuple] | None = None,
    floor: Floor | None = None,
    person_speed: float | None = None,
    protected_polygon: list | None = None,
) -> tuple[LeafSystem, LeafSystem | None, dict[str, OutputPort]]:
    """The laser tracker, its background recording and the occlusion detector on `scans`.

    With a `floor` (and K_H = `person_speed`), the detector reasons over time about where an
    unseen person could be (systems.occlusion.hidden). `protected_polygon` replaces the
    occlusion parameters' (ssm_diagram.coverage derives it when the scenario gives none).

    Returns (tracker, detector or None, ports) with ports "tracked_objects"
    and, with occlusion enabled, "occlusion_regions", each after the
    tracker's processing latency when the sensing is simulated.
    """
    names = config.scanner_names()
    beams = {name: (beams or {}).get(name) or config.beams(name) for name in names}
    missing = set(names) - set(scans)
    if missing:
        raise ValueError(f"scenario.tracker.scanners: no scan source for {sorted(missing)}")
    latency = config.tracker.processing_latency if simulated_sensing else 0.0
    tracker = builder.AddNamedSystem(
        "tracker",
        HumanTracker(
            {name: (config.X_RS(name), beams[name][0]) for name in names},
            config.tracker,
            update_period=config.tracker.scan_period,
        ),
    )
    for name in names:
        builder.Connect(scans[name], tracker.GetInputPort(f"scan_{name}"))
    record = builder.AddNamedSystem("record_background", _step_source(config.record_background_at))
    builder.Connect(record.get_output_port(), tracker.GetInputPort("record_background"))
    ports = {
        "tracked_objects": links.add(
            tracker.GetOutputPort("tracked_objects"), latency, "tracker_link"
        )
    }
    detector = None
    occlusion = config.occlusion
    if protected_polygon is not None:
        occlusion = dc.replace(occlusion, protected_polygon=[list(p) for p in protected_polygon])
    if occlusion.enabled:
        detector = builder.AddNamedSystem(
            "occlusion_detector",
            OcclusionDetector(
                {name: (config.X_RS(name), *beams[name]) for name in names},
                occlusion,
                period=config.occlusion_tick(),
                floor=floor,
                person_speed=person_speed,
            ),
        )
        for name in names:
            builder.Connect(scans[name], detector.GetInputPort(f"scan_{name}"))
            builder.Connect(
                tracker.GetOutputPort(f"background_ranges_{name}"),
                detector.GetInputPort(f"background_ranges_{name}"),
            )
        # Regions and tracks of one tick arrive together (the controller's
        # ownership rule compares them).
        extra = config.occlusion_latency if simulated_sensing else 0.0
        ports["occlusion_regions"] = links.add(
            detector.GetOutputPort("occlusion_regions"), latency + extra, "occlusion_link"
        )
    return tracker, detector, ports


def add_ssm_core(
    builder: DiagramBuilder,
    scenario: Scenario,
    kinematics: RobotKinematics,
    inputs: CoreInputs,
    links: DelayLines,
) -> SsmCore:
    """Adds the tracker, occlusion detector, robot circles and SSM controller; returns them."""
    config = scenario.tracker
    if isinstance(config, LaserTracker):
        tracker, detector, ports = add_laser_tracker(
            builder,
            config,
            inputs.scans,
            links,
            simulated_sensing=inputs.simulated_sensing,
            beams=inputs.beams,
            floor=scenario.floor,
            person_speed=scenario.ssm.human_speed,
            protected_polygon=inputs.protected_polygon,
        )
    elif isinstance(config, OracleTracker):
        if inputs.people is None:
            raise ValueError("scenario.tracker: !OracleTracker needs simulated people")
        tracker = builder.AddNamedSystem("tracker", OracleTrackerSystem(config, inputs.max_people))
        builder.Connect(inputs.people, tracker.get_input_port())
        detector = None
        ports = {
            "tracked_objects": links.add(
                tracker.GetOutputPort("tracked_objects"), config.latency, "tracker_link"
            )
        }
    else:
        raise TypeError(f"scenario.tracker: unsupported tracker {type(config).__name__}")

    circles = builder.AddNamedSystem(
        "robot_circles",
        RobotCircles(
            kinematics, scenario.robot_tracking, with_exact=inputs.robot_state is not None
        ),
    )
    builder.Connect(inputs.robot_status, circles.GetInputPort("robot_status"))
    if inputs.robot_state is not None:
        builder.Connect(inputs.robot_state, circles.GetInputPort("robot_state"))
        ports["robot_circles_exact"] = circles.GetOutputPort("robot_circles_exact")

    occlusion = ports.get("occlusion_regions")
    controller = builder.AddNamedSystem(
        "ssm_controller",
        SsmController(
            scenario.ssm,
            config.max_objects,
            occlusion_regions_size=occlusion.size() if occlusion is not None else 0,
            occlusion_max_vertices=config.occlusion.max_vertices if occlusion is not None else None,
        ),
    )
    builder.Connect(ports["tracked_objects"], controller.GetInputPort("tracked_objects"))
    builder.Connect(
        circles.GetOutputPort("robot_circles"), controller.GetInputPort("robot_circles")
    )
    if occlusion is not None:
        builder.Connect(occlusion, controller.GetInputPort("occlusion_regions"))
    ports["robot_status"] = inputs.robot_status
    ports["robot_circles"] = circles.GetOutputPort("robot_circles")
    for name in ("command", "margins", "limiting_pair", "radii", "contact", "occlusion_margins"):
        if controller.HasOutputPort(name):
            ports[name] = controller.GetOutputPort(name)
    return SsmCore(
        tracker=tracker,
        robot_circles=circles,
        ssm_controller=controller,
        occlusion_detector=detector,
        ports=ports,
        scans=dict(inputs.scans),
    )


def add_loggers(
    builder: DiagramBuilder, ports: dict[str, OutputPort], period: float
) -> dict[str, VectorLogSink]:
    """One logger per named port, at `period`, named ``log_<name>``."""
    loggers = {}
    for key, port in ports.items():
        loggers[key] = LogVectorOutput(port, builder, period)
        loggers[key].set_name(f"log_{key}")
    return loggers


# A solid whose top is at most this high is the floor, not something standing on it (m).
FLOOR_LEVEL = 1e-6


def view_box(scenario: Scenario, solids: Sequence[Solid]) -> tuple[np.ndarray, np.ndarray]:
    """The (lower, upper) corners (m, in R) of what Meshcat's camera frames: the cell's solids
    that stand above the floor (ssm_diagram.models.cell_solids; from the floor up), the
    scenario's scanners and the people's waypoints with their inner circles (C_H)."""
    points = []
    for solid in solids:
        if solid.z_max <= FLOOR_LEVEL:
            continue
        lower, upper = solid.bounds()
        points += [(*lower[:2], max(lower[2], 0.0)), tuple(upper)]
    if isinstance(scenario.tracker, LaserTracker):
        points += [(p.mount_x, p.mount_y, p.mount_z) for p in scenario.tracker.scanners.values()]
    margin = scenario.ssm.human_margin
    for person in scenario.people:
        for x, y in person.waypoints:
            points += [(x - margin, y - margin, 0.0), (x + margin, y + margin, 0.0)]
    xyz = np.asarray(points, float)
    return xyz.min(axis=0), xyz.max(axis=0)


def add_displays(
    builder: DiagramBuilder,
    meshcat: Meshcat,
    scenario: Scenario,
    core: SsmCore,
    *,
    legs: OutputPort | None,
    lamps: OutputPort,
    max_people: int,
    solids: Sequence[Solid],
) -> SsmVisualizer:
    """The §5 circles, lamps and legs display with its legend, the camera framed on
    view_box(scenario, solids), and for the laser tracker its scanners, scans and regions."""
    visualizer = builder.AddNamedSystem(
        "ssm_visualizer",
        SsmVisualizer(
            meshcat, scenario, scenario.tracker.max_objects, max_people, view_box(scenario, solids)
        ),
    )
    if legs is None:
        legs = builder.AddNamedSystem(
            "no_legs", ConstantVectorSource(np.zeros(visualizer.GetInputPort("legs").size()))
        ).get_output_port()
    builder.Connect(legs, visualizer.GetInputPort("legs"))
    builder.Connect(core.ports["tracked_objects"], visualizer.GetInputPort("tracked_objects"))
    builder.Connect(core.ports["robot_circles"], visualizer.GetInputPort("robot_circles"))
    builder.Connect(core.ports["command"], visualizer.GetInputPort("command"))
    builder.Connect(core.ports["radii"], visualizer.GetInputPort("radii"))
    builder.Connect(lamps, visualizer.GetInputPort("lamps"))
    config = scenario.tracker
    if isinstance(config, LaserTracker):
        laser = {
            "tracker": core.tracker,
            "scans": core.scans,
            "tracked_objects": core.ports["tracked_objects"],
        }
        if core.occlusion_detector is not None:
            laser["occlusion_detector"] = core.occlusion_detector
            laser["occlusion_regions"] = core.ports["occlusion_regions"]
        add_tracking_visualizer(builder, meshcat, config, laser)
        add_occlusion_visualizer(builder, meshcat, config, laser)
    return visualizer
