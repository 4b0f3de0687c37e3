"""The one builder of the SSM diagram.

Modelled on Drake's ``examples/hardware_sim`` and manipulation's ``station.py``:
one scenario, one builder, devices chosen by YAML tag. The SSM core (robot
circles, controller) is wired identically whatever the devices are; only the
sources of tracked objects and robot status, and the sink of the command,
change. Transport latencies are explicit delay lines (see ssm_diagram/timing.py).
"""

import dataclasses as dc

import numpy as np
from pydrake.geometry import (
    CollisionFilterDeclaration,
    Meshcat,
    MeshcatVisualizer,
    MeshcatVisualizerParams,
    Role,
)
from pydrake.multibody.plant import AddMultibodyPlant, MultibodyPlantConfig
from pydrake.multibody.tree import ModelInstanceIndex
from pydrake.systems.analysis import Simulator
from pydrake.systems.controllers import InverseDynamics
from pydrake.systems.framework import Diagram, DiagramBuilder, OutputPort
from pydrake.systems.primitives import DiscreteTimeDelay, LogVectorOutput, MatrixGain, Multiplexer

from ssm_diagram.laser_tracking import LaserTracker, add_laser_tracking
from ssm_diagram.models import add_robot, add_workcell, make_robot_plant
from ssm_diagram.scenario import Scenario
from ssm_diagram.timing import coverage_warnings, timing_budget
from systems.occlusion_visualizer import add_occlusion_visualizer
from systems.oracle_tracker import OracleTracker, OracleTrackerSystem
from systems.people import People
from systems.robot_circles import RobotCircles
from systems.robot_interface import RobotInterface
from systems.robot_kinematics import RobotKinematics
from systems.robot_status import RobotStatusReporter
from systems.ssm_controller import SsmController
from systems.ssm_visualizer import SsmVisualizer
from systems.tracking_visualizer import add_tracking_visualizer

# The signals every trial logs, by port path "system.port".
LOGGED_PORTS = {
    "robot_state": ("plant", "testbed_robot_state"),
    "people": ("people", "people"),
    "command": ("ssm_controller", "command"),
    "limiting_pair": ("ssm_controller", "limiting_pair"),
    "interface_status": ("robot_interface", "status"),
    "lamps": ("robot_interface", "lamps"),
}


@dc.dataclass
class SsmDiagram:
    """The built diagram with the handles the experiments need."""

    diagram: Diagram
    scenario: Scenario
    loggers: dict
    delays: list
    kinematics: RobotKinematics
    visualizer: object | None = None
    meshcat: Meshcat | None = None
    meshcat_visualizer: MeshcatVisualizer | None = None
    extra: object = None
    # Systems that reference plants outside the diagram (the servo's inverse
    # dynamics) need those plants kept alive as long as the diagram.
    keep_alive: tuple = ()

    def robot_extent(self) -> tuple[float, float, float, float]:
        """(x_min, x_max, y_min, y_max) of the robot circle centres over the rail travel."""
        p = self.scenario.interface
        points = []
        for rail in (p.rail_min, p.rail_max):
            q = np.concatenate(([rail], p.nominal_arm_positions))
            points.append(self.kinematics.point_positions(q)[:, :2])
        xy = np.vstack(points)
        return (float(xy[:, 0].min()), float(xy[:, 0].max()), float(xy[:, 1].min()),
                float(xy[:, 1].max()))

    def warnings(self) -> list[str]:
        """Timing and coverage warnings for this diagram's scenario."""
        return (timing_budget(self.scenario)["warnings"]
                + coverage_warnings(self.scenario, self.robot_extent()))

    def create_simulator(self, *, record: bool = False) -> Simulator:
        """A simulator whose context has the delay lines primed and the robot at its start.

        With record=True (and Meshcat), the Meshcat recording starts before the
        simulator's initialization publish, so the recording has the t = 0 frame.
        """
        simulator = Simulator(self.diagram)
        context = simulator.get_mutable_context()
        prime_delays(self, context)
        set_initial_robot_state(self, context)
        if record and self.meshcat_visualizer is not None:
            self.meshcat_visualizer.StartRecording(set_transforms_while_recording=True)
            self.visualizer.forget_sent_values()
        simulator.Initialize()
        return simulator


def add_delay(builder: DiagramBuilder, port: OutputPort, latency: float, resolution: float,
              name: str, delays: list) -> OutputPort:
    """Adds a transport delay of `latency` seconds after `port` (none if it rounds to 0)."""
    steps = round(latency / resolution)
    if steps == 0:
        return port
    delay = builder.AddNamedSystem(name, DiscreteTimeDelay(resolution, steps, port.size()))
    builder.Connect(port, delay.get_input_port())
    delays.append((delay, port))
    return delay.get_output_port()


def prime_delays(ssm: SsmDiagram, context) -> None:
    """Fills each delay line with its source's initial value (not zeros).

    A zero vector would read as a fresh report at time 0; the sources' initial
    values carry stamps that every consumer treats as stale.
    """
    for delay, source in ssm.delays:
        source_context = source.get_system().GetMyContextFromRoot(context)
        initial = source.Eval(source_context)
        delay_context = delay.GetMyMutableContextFromRoot(context)
        state = delay_context.get_mutable_discrete_state_vector()
        state.SetFromVector(np.tile(initial, state.size() // initial.size))


def set_initial_robot_state(ssm: SsmDiagram, context) -> None:
    """Puts the plant at the interface's initial desired state."""
    diagram = ssm.diagram
    plant = diagram.GetSubsystemByName("plant")
    interface = diagram.GetSubsystemByName("robot_interface")
    x0 = interface.GetOutputPort("desired_state").Eval(interface.GetMyContextFromRoot(context))
    robot = plant.GetModelInstanceByName("testbed_robot")
    plant.SetPositionsAndVelocities(plant.GetMyMutableContextFromRoot(context), robot, x0)


def add_servo(builder: DiagramBuilder, controller_plant, scenario: Scenario,
              robot_state: OutputPort, generalized_force_input):
    """The robot's joint servo: computed-torque PD, stateless, all in C++.

    desired vdot = w^2 (q_d - q) + 2 zeta w (v_d - v), turned into joint forces by
    inverse dynamics of the robot-only plant. Unlike Drake's
    InverseDynamicsController it has no integral state, so the diagram has no
    continuous state and the simulator never integrates. Returns the
    desired-state input port ([q_d, v_d]).
    """
    n = controller_plant.num_positions()
    w, zeta = scenario.robot.servo_bandwidth, scenario.robot.servo_damping
    kp, kd = w * w * np.eye(n), 2.0 * zeta * w * np.eye(n)
    stack = builder.AddNamedSystem("servo_error_input", Multiplexer([2 * n, 2 * n]))
    # [x_d; x] -> Kp (q_d - q) + Kd (v_d - v)
    gain = builder.AddNamedSystem("servo_pd", MatrixGain(np.hstack((kp, kd, -kp, -kd))))
    dynamics = builder.AddNamedSystem("servo_inverse_dynamics", InverseDynamics(
        controller_plant, InverseDynamics.InverseDynamicsMode.kInverseDynamics))
    builder.Connect(robot_state, stack.get_input_port(1))
    builder.Connect(stack.get_output_port(), gain.get_input_port())
    builder.Connect(gain.get_output_port(), dynamics.get_input_port_desired_acceleration())
    builder.Connect(robot_state, dynamics.get_input_port_estimated_state())
    builder.Connect(dynamics.get_output_port_generalized_force(), generalized_force_input)
    return stack.get_input_port(0)


def _exclude_all_collisions(plant, scene_graph) -> None:
    # Nothing in these trials touches; contact would only cost time.
    bodies = [plant.get_body(index)
              for instance in range(plant.num_model_instances())
              for index in plant.GetBodyIndices(ModelInstanceIndex(instance))]
    geometries = plant.CollectRegisteredGeometries(bodies)
    scene_graph.collision_filter_manager().Apply(
        CollisionFilterDeclaration().ExcludeWithin(geometries))


def make_ssm_diagram(scenario: Scenario, meshcat: Meshcat | None = None, *,
                     prebuild_callback=None) -> SsmDiagram:
    """Builds the SSM diagram for a scenario (simulated devices).

    prebuild_callback(builder, ports) may add systems (an independent
    measurement system, a beam-break sensor, extra loggers) before the diagram
    is built; ``ports`` maps names to the main output ports and systems. What it
    returns is kept in SsmDiagram.extra.
    """
    scenario.validate()
    from ssm_diagram.hardware import make_ssm_hardware_diagram, uses_lcm

    if uses_lcm(scenario):  # !LcmRobot / !LcmScans: the devices are on LCM
        return make_ssm_hardware_diagram(scenario, meshcat, prebuild_callback=prebuild_callback)
    builder = DiagramBuilder()
    delays = []
    resolution = scenario.delay_resolution

    plant, scene_graph = AddMultibodyPlant(
        MultibodyPlantConfig(time_step=scenario.plant_time_step), builder)
    robot = add_robot(plant, scenario.robot.model_url)
    add_workcell(plant, scenario.workcell_url)
    plant.Finalize()
    _exclude_all_collisions(plant, scene_graph)

    controller_plant = make_robot_plant(scenario.robot.model_url)
    kinematics = RobotKinematics(make_robot_plant(scenario.robot.model_url))
    gains = scenario.robot
    robot_state = plant.get_state_output_port(robot)
    desired_state = add_servo(builder, controller_plant, scenario, robot_state,
                              plant.get_applied_generalized_force_input_port())

    interface = builder.AddNamedSystem("robot_interface", RobotInterface(scenario.interface))
    builder.Connect(interface.GetOutputPort("desired_state"), desired_state)

    # Robot position reporting (§4) and the robot-tracking task.
    reporter = builder.AddNamedSystem(
        "robot_status_reporter",
        RobotStatusReporter(kinematics, gains.status_rate_hz, scenario.plant_time_step))
    builder.Connect(robot_state, reporter.get_input_port())
    status = add_delay(builder, reporter.get_output_port(), gains.status_latency, resolution,
                       "robot_status_link", delays)
    circles = builder.AddNamedSystem(
        "robot_circles", RobotCircles(kinematics, scenario.robot_tracking, with_exact=True))
    builder.Connect(status, circles.GetInputPort("robot_status"))
    builder.Connect(robot_state, circles.GetInputPort("robot_state"))

    # People and the human tracker.
    people = builder.AddNamedSystem(
        "people", People(scenario.people, max_people=max(1, len(scenario.people))))
    tracker_config = scenario.tracker
    laser = None
    if isinstance(tracker_config, OracleTracker):
        tracker = builder.AddNamedSystem(
            "tracker", OracleTrackerSystem(tracker_config, people.max_people))
        builder.Connect(people.GetOutputPort("people"), tracker.get_input_port())
        tracks = add_delay(builder, tracker.GetOutputPort("tracked_objects"),
                           tracker_config.latency, resolution, "tracker_link", delays)
    elif isinstance(tracker_config, LaserTracker):
        laser = add_laser_tracking(
            builder, tracker_config, people.GetOutputPort("legs"),
            lambda port, latency, name: add_delay(builder, port, latency, resolution, name,
                                                  delays))
        tracks = laser["tracked_objects"]
    else:
        raise TypeError(f"scenario.tracker: unsupported tracker {type(tracker_config).__name__}")
    max_objects = tracker_config.max_objects

    # The SSM controller and the command link.
    # Occluded regions (App. A), when the tracker provides them (laser tracking).
    occlusion = laser.get("occlusion_regions") if laser is not None else None
    ssm = builder.AddNamedSystem("ssm_controller", SsmController(
        scenario.ssm, max_objects,
        occlusion_regions_size=occlusion.size() if occlusion is not None else 0,
        occlusion_max_vertices=(tracker_config.occlusion.max_vertices
                                if occlusion is not None else None)))
    builder.Connect(tracks, ssm.GetInputPort("tracked_objects"))
    if occlusion is not None:
        builder.Connect(occlusion, ssm.GetInputPort("occlusion_regions"))
    builder.Connect(circles.GetOutputPort("robot_circles"), ssm.GetInputPort("robot_circles"))
    command = add_delay(builder, ssm.GetOutputPort("command"), scenario.command_link_latency,
                        resolution, "command_link", delays)
    builder.Connect(command, interface.GetInputPort("ssm_command"))

    loggers = {}
    period = 1.0 / scenario.log_rate_hz
    for key, (system_name, port_name) in LOGGED_PORTS.items():
        system = plant if system_name == "plant" else builder.GetSubsystemByName(system_name)
        port = system.GetOutputPort(port_name)
        loggers[key] = LogVectorOutput(port, builder, period)
        loggers[key].set_name(f"log_{key}")

    visualizer = meshcat_visualizer = None
    if meshcat is not None:
        meshcat_visualizer = MeshcatVisualizer.AddToBuilder(
            builder, scene_graph, meshcat, MeshcatVisualizerParams(
                role=Role.kIllustration,
                publish_period=1.0 / scenario.visualization.publish_rate_hz))
        visualizer = builder.AddNamedSystem("ssm_visualizer", SsmVisualizer(
            meshcat, scenario, max_objects, people.max_people))
        builder.Connect(people.GetOutputPort("legs"), visualizer.GetInputPort("legs"))
        builder.Connect(tracks, visualizer.GetInputPort("tracked_objects"))
        builder.Connect(circles.GetOutputPort("robot_circles"),
                        visualizer.GetInputPort("robot_circles"))
        builder.Connect(ssm.GetOutputPort("command"), visualizer.GetInputPort("command"))
        builder.Connect(ssm.GetOutputPort("radii"), visualizer.GetInputPort("radii"))
        builder.Connect(interface.GetOutputPort("lamps"), visualizer.GetInputPort("lamps"))
        if laser is not None:
            add_tracking_visualizer(builder, meshcat, tracker_config, laser)
            add_occlusion_visualizer(builder, meshcat, tracker_config, laser)

    extra = None
    if prebuild_callback is not None:
        extra = prebuild_callback(builder, {
            "plant": plant, "robot_instance": robot, "kinematics": kinematics,
            "robot_state": robot_state, "people": people.GetOutputPort("people"),
            "legs": people.GetOutputPort("legs"), "tracked_objects": tracks,
            "robot_circles": circles.GetOutputPort("robot_circles"),
            "command": ssm.GetOutputPort("command"), "delivered_command": command,
            "interface": interface, "ssm_controller": ssm})

    diagram = builder.Build()
    diagram.set_name("ssm_diagram")
    return SsmDiagram(diagram=diagram, scenario=scenario, loggers=loggers, delays=delays,
                      kinematics=kinematics, visualizer=visualizer, meshcat=meshcat,
                      meshcat_visualizer=meshcat_visualizer, extra=extra,
                      keep_alive=(controller_plant,))
