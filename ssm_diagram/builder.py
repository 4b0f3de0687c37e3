"""The one builder of the SSM diagram: ``make_ssm_diagram(scenario, meshcat)``.

Modelled on Drake's ``examples/hardware_sim`` and manipulation's
``MakeHardwareStation``: one scenario, one SSM core built once
(ssm_diagram.ssm_core), and the devices chosen per device by YAML tag:

* ``robot: !SimRobot`` → ssm_diagram.sim_devices (plant, servo, robot
  interface, position reports); ``!LcmRobot`` → ssm_diagram.lcm_devices;
* ``tracker: !OracleTracker`` → simulated people; ``!LaserTracker`` with
  ``scans: !SimScans`` → simulated people and scanners, ``!LcmScans`` → the
  scan receivers, ``!BagScans`` → the scans of a ROS recording
  (ssm_diagram.bag_devices) beside simulated people, if any.

Both sides hand the core the same named ports and take its command. The
built diagram exports its main signals under the names of ``EXPORTED_PORTS``
("system.port"), whichever devices it has; ``SsmDiagram.port(name)`` reads
them.
"""

import dataclasses as dc
import logging
import time

import numpy as np
from pydrake.geometry import Meshcat, MeshcatVisualizer, MeshcatVisualizerParams, Role
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import Diagram, DiagramBuilder, OutputPort

from hardware.lcm_clock import set_clock_offsets
from ssm_diagram.bag_devices import add_bag_scanners
from ssm_diagram.coverage import OcclusionCoverage, occlusion_coverage
from ssm_diagram.lcm_devices import (
    LcmBuses,
    add_lcm_outputs,
    add_lcm_robot,
    add_lcm_scanners,
    sequence_base_of,
)
from ssm_diagram.links import DelayLines
from ssm_diagram.models import cell_solids, make_robot_plant, scenario_models
from ssm_diagram.scenario import Scenario
from ssm_diagram.scenario_devices import BagScans, LaserTracker, LcmScans, SimRobot, uses_lcm
from ssm_diagram.sim_devices import (
    RobotDevice,
    SimRobotDevice,
    add_people,
    add_sim_robot,
    add_sim_scanners,
)
from ssm_diagram.ssm_core import CoreInputs, SsmCore, add_displays, add_loggers, add_ssm_core
from ssm_diagram.timing import timing_budget
from systems.robot.kinematics import RobotKinematics

LOGGER = logging.getLogger("ssm_diagram")

EXPORTED_PORTS = {
    # Core, on both sides.
    "tracker.tracked_objects": "tracked objects as the controller reads them",
    "robot_circles.robot_circles": "the four robot circles (§4)",
    "ssm_controller.command": "the SSM command (formats.COMMAND)",
    "ssm_controller.limiting_pair": "the limiting human-circle pair and its S",
    "ssm_controller.margins": "distance - S per human and circle",
    "ssm_controller.radii": "the §5 outer radii per circle",
    "occlusion_detector.occlusion_regions": "occluded regions as the controller reads them "
    "(laser tracker with occlusion)",
    "robot.robot_status": "the robot's position reports as the core reads them",
    "robot.lamps": "[red, yellow, green]",
    # Simulation only.
    "plant.robot_state": "the robot's true state [q, v]",
    "people.people": "the people ground truth in W",
    "people.legs": "the legs ground truth in W",
    "robot_interface.status": "the robot SSM interface's status (§6)",
    "robot_circles.robot_circles_exact": "the circles from the true state",
    # LCM robot only.
    "robot.controller_state": "the robot controller's [paused, override, lamp]",
    "robot.health": "the robot-status receiver's health",
}
"""Name → meaning of every port the diagram may export (present where its device is)."""

# What every trial logs, by logger key.
CORE_LOGGED = {"command": "command", "limiting_pair": "limiting_pair"}


@dc.dataclass
class SsmDiagram:
    """The built diagram with the handles the experiments need.

    ports: the exported ports' names (EXPORTED_PORTS) that this diagram has.
    systems: the main systems by subsystem name (core, devices).
    """

    diagram: Diagram
    scenario: Scenario
    loggers: dict
    delays: DelayLines
    kinematics: RobotKinematics
    ports: tuple[str, ...] = ()
    systems: dict = dc.field(default_factory=dict)
    visualizer: object | None = None
    meshcat: Meshcat | None = None
    meshcat_visualizer: MeshcatVisualizer | None = None
    extra: object = None
    bus_interfaces: dict = dc.field(default_factory=dict)
    lcm: object = None
    lcm_buses: object = None
    scanners: list = dc.field(default_factory=list)
    sequence_base: int = 0
    # Where occlusion matters, its blind part and the detector's protected polygon.
    coverage: OcclusionCoverage | None = None
    # Systems that reference plants outside the diagram (the servo's inverse
    # dynamics) need those plants kept alive as long as the diagram.
    keep_alive: tuple = ()

    @property
    def on_lcm(self) -> bool:
        """Whether any device is on LCM (the diagram then runs against the wall clock)."""
        return uses_lcm(self.scenario)

    def port(self, name: str) -> OutputPort:
        """An exported output port by its EXPORTED_PORTS name."""
        return self.diagram.GetOutputPort(name)

    def system(self, name: str):
        """A main system (see ``systems``) by subsystem name."""
        return self.systems[name]

    def bus(self, name: str):
        """The DrakeLcmInterface of a bus the diagram uses (e.g. to publish into it)."""
        return self.bus_interfaces[name]

    def set_clock_offset(self, context, clock_offset: float) -> None:
        """diagram_time = host_utime / 1e6 + clock_offset, in every codec system."""
        set_clock_offsets(self.diagram, context, clock_offset)

    def robot_extent(self) -> tuple[float, float, float, float]:
        """(x_min, x_max, y_min, y_max) of the robot circle centres over the rail travel."""
        p = self.scenario.interface
        points = []
        for rail in (p.rail_min, p.rail_max):
            q = np.concatenate(([rail], p.nominal_arm_positions))
            points.append(self.kinematics.point_positions(q)[:, :2])
        xy = np.vstack(points)
        return (
            float(xy[:, 0].min()),
            float(xy[:, 0].max()),
            float(xy[:, 1].min()),
            float(xy[:, 1].max()),
        )

    def warnings(self) -> list[str]:
        """Timing and coverage warnings for this diagram's scenario."""
        coverage = self.coverage.warnings(self.scenario) if self.coverage is not None else []
        return timing_budget(self.scenario)["warnings"] + coverage

    def create_simulator(
        self,
        *,
        record: bool = False,
        realtime_rate: float | None = None,
        clock_offset: float | None = None,
    ) -> Simulator:
        """A simulator whose context has the delay lines primed and the robot at its start.

        realtime_rate: None paces a diagram with LCM devices to the wall clock
        (1.0) and runs a simulated one as fast as possible (0). A paced diagram
        with an LCM robot sends no RESUME or SLOW while it is more than the
        robot's max_lag behind the wall clock (StaleInputGuard). clock_offset
        (LCM devices): None maps the host clock so that now is the diagram's
        start time. With record=True (and Meshcat), the Meshcat recording
        starts before the simulator's initialization publish, so the
        recording has the t = 0 frame.
        """
        simulator = Simulator(self.diagram)
        if realtime_rate is None:
            realtime_rate = 1.0 if self.on_lcm else 0.0
        simulator.set_target_realtime_rate(realtime_rate)
        context = simulator.get_mutable_context()
        self.delays.prime(context)
        if "plant" in self.systems:
            set_initial_robot_state(self, context)
        if self.on_lcm:
            if clock_offset is None:
                clock_offset = context.get_time() - time.time()
            self.set_clock_offset(context, clock_offset)
            guard = self.systems.get("stale_input_guard")
            if guard is not None and realtime_rate > 0.0:
                guard.set_max_lag(
                    guard.GetMyMutableContextFromRoot(context), self.scenario.robot.max_lag
                )
        if record and self.meshcat_visualizer is not None:
            self.meshcat_visualizer.StartRecording(set_transforms_while_recording=True)
            self.visualizer.forget_sent_values()
        simulator.Initialize()
        return simulator


def set_initial_robot_state(ssm: SsmDiagram, context) -> None:
    """Puts the plant at the interface's initial desired state."""
    plant = ssm.systems["plant"]
    interface = ssm.systems["robot_interface"]
    x0 = interface.GetOutputPort("desired_state").Eval(interface.GetMyContextFromRoot(context))
    robot = plant.GetModelInstanceByName("testbed_robot")
    plant.SetPositionsAndVelocities(plant.GetMyMutableContextFromRoot(context), robot, x0)


def _export(builder: DiagramBuilder, ports: dict[str, OutputPort]) -> tuple[str, ...]:
    for name, port in ports.items():
        assert name in EXPORTED_PORTS, name
        builder.ExportOutput(port, name)
    return tuple(ports)


def make_ssm_diagram(
    scenario: Scenario,
    meshcat: Meshcat | None = None,
    *,
    lcm=None,
    with_loggers: bool = True,
    prebuild_callback=None,
) -> SsmDiagram:
    """Builds the SSM diagram for a scenario, with its devices chosen by tag.

    Args:
        scenario: the validated scenario.
        meshcat: optional; adds the robot (simulated), the §5 circles, lamps,
            legs, scans and occluded regions.
        lcm: optional DrakeLcmInterface used for every LCM bus instead of
            ApplyLcmBusConfig(scenario.lcm_buses) (``memq://`` in tests, replays).
        with_loggers: add the loggers (memory grows with the run; a live
            hardware run records the bus with lcm-logger instead).
        prebuild_callback: callback(builder, ports) may add systems (an
            independent measurement system, a beam-break sensor, extra
            loggers) before the diagram is built; ``ports`` maps names to the
            main ports and systems (absent devices give None). What it returns
            is kept in SsmDiagram.extra.
    """
    scenario.validate()
    builder = DiagramBuilder()
    links = DelayLines(builder, scenario.delay_resolution)
    models = scenario_models(scenario)
    kinematics = RobotKinematics(make_robot_plant(models, scenario.robot.model))
    solids = cell_solids(models)
    coverage = occlusion_coverage(scenario, kinematics, solids)
    if coverage.unscanned:
        LOGGER.info(
            "cell objects that no scan plane cuts (no scanner sees them): %s",
            ", ".join(coverage.unscanned),
        )
    buses = LcmBuses(builder, scenario, lcm) if uses_lcm(scenario) else None
    sequence_base = 0

    # The robot device.
    if isinstance(scenario.robot, SimRobot):
        robot: RobotDevice = add_sim_robot(
            builder, scenario, kinematics, links, with_geometry=meshcat is not None
        )
    else:
        sequence_base = sequence_base_of(scenario.robot)
        robot = add_lcm_robot(builder, scenario, buses, sequence_base, kinematics)

    # The human sensing devices.
    tracker = scenario.tracker
    lcm_scans = isinstance(tracker, LaserTracker) and isinstance(tracker.scans, LcmScans)
    people = None if lcm_scans else add_people(builder, scenario)
    scans, scan_health, beams = {}, {}, {}
    if lcm_scans:
        scans, scan_health, beams = add_lcm_scanners(builder, tracker, buses)
    elif isinstance(tracker, LaserTracker) and isinstance(tracker.scans, BagScans):
        scans = add_bag_scanners(builder, tracker)
    elif isinstance(tracker, LaserTracker):
        scans = add_sim_scanners(builder, tracker, people.GetOutputPort("legs"), links, solids)

    # The SSM core, once, and its command into the robot.
    core: SsmCore = add_ssm_core(
        builder,
        scenario,
        kinematics,
        CoreInputs(
            robot_status=robot.robot_status,
            robot_state=robot.robot_state,
            scans=scans,
            beams=beams,
            people=people.GetOutputPort("people") if people is not None else None,
            max_people=people.max_people if people is not None else 1,
            simulated_sensing=not lcm_scans,
            protected_polygon=coverage.protected_polygon,
        ),
        links,
    )
    delivered = links.add(core.command, robot.command_latency, "command_link")
    builder.Connect(delivered, robot.command)
    if buses is not None and not isinstance(scenario.robot, SimRobot):
        add_lcm_outputs(builder, scenario, core, robot, scan_health, buses, sequence_base)

    # Named ports: exported, logged, displayed.
    named = {
        "tracker.tracked_objects": core.ports["tracked_objects"],
        "robot_circles.robot_circles": core.ports["robot_circles"],
        "ssm_controller.command": core.ports["command"],
        "ssm_controller.limiting_pair": core.ports["limiting_pair"],
        "ssm_controller.margins": core.ports["margins"],
        "ssm_controller.radii": core.ports["radii"],
        "robot.robot_status": robot.robot_status,
        "robot.lamps": robot.lamps,
    }
    if "occlusion_regions" in core.ports:
        named["occlusion_detector.occlusion_regions"] = core.ports["occlusion_regions"]
    logged = {
        "command": core.ports["command"],
        "limiting_pair": core.ports["limiting_pair"],
        **robot.logged,
    }
    if isinstance(robot, SimRobotDevice):
        named["plant.robot_state"] = robot.robot_state
        named["robot_interface.status"] = robot.logged["interface_status"]
        named["robot_circles.robot_circles_exact"] = core.ports["robot_circles_exact"]
    else:
        named["robot.controller_state"] = robot.logged["controller_state"]
        named["robot.health"] = robot.logged["robot_health"]
        logged.update(
            robot_status=robot.robot_status,
            robot_circles=core.ports["robot_circles"],
            tracked_objects=core.ports["tracked_objects"],
        )
        logged.update({f"scan_health_{name}": port for name, port in scan_health.items()})
    if people is not None:
        named["people.people"] = people.GetOutputPort("people")
        named["people.legs"] = people.GetOutputPort("legs")
        logged["people"] = people.GetOutputPort("people")
    loggers = add_loggers(builder, logged, 1.0 / scenario.log_rate_hz) if with_loggers else {}

    visualizer = meshcat_visualizer = None
    if meshcat is not None:
        if isinstance(robot, SimRobotDevice):
            meshcat_visualizer = MeshcatVisualizer.AddToBuilder(
                builder,
                robot.scene_graph,
                meshcat,
                MeshcatVisualizerParams(
                    role=Role.kIllustration,
                    publish_period=1.0 / scenario.visualization.publish_rate_hz,
                ),
            )
        visualizer = add_displays(
            builder,
            meshcat,
            scenario,
            core,
            legs=named.get("people.legs"),
            lamps=robot.lamps,
            max_people=people.max_people if people is not None else 1,
            solids=solids,
        )

    systems = {
        "tracker": core.tracker,
        "robot_circles": core.robot_circles,
        "ssm_controller": core.ssm_controller,
        **robot.systems,
    }
    if core.occlusion_detector is not None:
        systems["occlusion_detector"] = core.occlusion_detector
    if people is not None:
        systems["people"] = people
    extra = None
    if prebuild_callback is not None:
        sim = robot if isinstance(robot, SimRobotDevice) else None
        extra = prebuild_callback(
            builder,
            {
                "kinematics": kinematics,
                "tracked_objects": core.ports["tracked_objects"],
                "robot_status": robot.robot_status,
                "robot_circles": core.ports["robot_circles"],
                "command": core.ports["command"],
                "delivered_command": delivered,
                "ssm_controller": core.ssm_controller,
                "people": named.get("people.people"),
                "legs": named.get("people.legs"),
                "plant": sim.plant if sim else None,
                "robot_instance": sim.robot_instance if sim else None,
                "robot_state": robot.robot_state,
                "interface": robot.systems.get("robot_interface"),
            },
        )

    exported = _export(builder, named)
    diagram = builder.Build()
    diagram.set_name("ssm_diagram")
    return SsmDiagram(
        diagram=diagram,
        scenario=scenario,
        loggers=loggers,
        delays=links,
        kinematics=kinematics,
        ports=exported,
        systems=systems,
        visualizer=visualizer,
        meshcat=meshcat,
        meshcat_visualizer=meshcat_visualizer,
        extra=extra,
        bus_interfaces=buses.used if buses is not None else {},
        lcm=lcm,
        lcm_buses=buses.applied if buses is not None else None,
        scanners=list(scan_health),
        sequence_base=sequence_base,
        coverage=coverage,
        keep_alive=robot.keep_alive if isinstance(robot, SimRobotDevice) else (),
    )
