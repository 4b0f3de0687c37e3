"""The simulated device side: the robot on a MultibodyPlant, the people, the scanners.

* ``add_sim_robot`` (``robot: !SimRobot``): the plant (robot and workcell),
  the computed-torque servo, the robot SSM interface of §6
  (``robot_interface``), the position reporter of §4
  (``robot_status_reporter``, 53 Hz) and its link, and the command link from
  the controller to the interface.
* ``add_people``: the mannequin and walkers (``people``), whenever the human
  sensing is simulated (the oracle tracker, or the laser tracker with
  ``!SimScans``).
* ``add_sim_scanners`` (``scans: !SimScans``): one ``LaserScanner`` per scanner,
  ray-casting the cell's solids cut by its plane, and its transmission link.

Each returns the same named ports as its LCM counterpart
(ssm_diagram.lcm_devices); see ``RobotDevice``.
"""

from collections.abc import Sequence
import dataclasses as dc

import numpy as np
from pydrake.geometry import CollisionFilterDeclaration, Role, SceneGraph
from pydrake.multibody.plant import (
    AddMultibodyPlant,
    ApplyMultibodyPlantConfig,
    MultibodyPlant,
    MultibodyPlantConfig,
)
from pydrake.multibody.tree import ModelInstanceIndex
from pydrake.systems.controllers import InverseDynamics
from pydrake.systems.framework import DiagramBuilder, InputPort, OutputPort
from pydrake.systems.primitives import MatrixGain, Multiplexer

import robot_models
from ssm_diagram.links import DelayLines
from ssm_diagram.models import add_cell, make_robot_plant, robot_instance, scenario_models
from ssm_diagram.scenario import Scenario
from ssm_diagram.scenario_devices import LaserTracker, SimRobot
from systems.formats import NUM_LEG_FIELDS
from systems.robot.interface import RobotInterface
from systems.robot.kinematics import RobotKinematics
from systems.robot.status import RobotStatusReporter
from systems.world.cell_obstacles import Solid, scanner_polygons
from systems.world.laser_scanner import LaserScanner
from systems.world.people import People


@dc.dataclass
class RobotDevice:
    """What either robot side gives the diagram, under the same names.

    robot_status: the position reports as they reach the robot-tracking task.
    command: the input that takes the SSM controller's command, after
    command_latency seconds of simulated link (0 for a real link). lamps:
    [red, yellow, green] of the robot's lamp. robot_state: the plant's true
    state (simulation only). logged: the side's own signals to log, by name.
    systems: the side's main systems, by name.
    """

    robot_status: OutputPort
    command: InputPort
    lamps: OutputPort
    command_latency: float = 0.0
    robot_state: OutputPort | None = None
    logged: dict[str, OutputPort] = dc.field(default_factory=dict)
    systems: dict[str, object] = dc.field(default_factory=dict)


@dc.dataclass
class SimRobotDevice(RobotDevice):
    """The simulated robot: RobotDevice plus the plant and what it needs kept alive."""

    plant: MultibodyPlant | None = None
    scene_graph: SceneGraph | None = None
    robot_instance: ModelInstanceIndex | None = None
    keep_alive: tuple = ()


def _exclude_all_collisions(plant: MultibodyPlant, scene_graph: SceneGraph) -> None:
    # Nothing in these trials touches; contact would only cost time.
    bodies = [
        plant.get_body(index)
        for instance in range(plant.num_model_instances())
        for index in plant.GetBodyIndices(ModelInstanceIndex(instance))
    ]
    geometries = plant.CollectRegisteredGeometries(bodies)
    scene_graph.collision_filter_manager().Apply(
        CollisionFilterDeclaration().ExcludeWithin(geometries)
    )


def _undraw_model_scanners(plant: MultibodyPlant, scene_graph: SceneGraph) -> None:
    """Takes the cell models' scanners (the bodies that carry the mount frames of
    robot_models.SCANNER_MOUNT_FRAMES) out of the illustration: the Meshcat display draws each
    scanner of the scenario where the scenario mounts it (systems.display.tracking), and a
    scenario without scanners (the oracle tracker) has none to draw."""
    for k in range(plant.num_model_instances()):
        instance = ModelInstanceIndex(k)
        for frame in robot_models.SCANNER_MOUNT_FRAMES:
            if plant.HasFrameNamed(frame, instance):
                body = plant.GetFrameByName(frame, instance).body()
                for geometry in plant.GetVisualGeometriesForBody(body):
                    scene_graph.RemoveRole(plant.get_source_id(), geometry, Role.kIllustration)


def add_servo(
    builder: DiagramBuilder,
    controller_plant: MultibodyPlant,
    robot: SimRobot,
    robot_state: OutputPort,
    generalized_force_input: InputPort,
) -> InputPort:
    """The robot's joint servo: computed-torque PD, stateless, all in C++.

    desired vdot = w^2 (q_d - q) + 2 zeta w (v_d - v), turned into joint forces by
    inverse dynamics of the robot-only plant. Unlike Drake's
    InverseDynamicsController it has no integral state, so the diagram has no
    continuous state and the simulator never integrates. Returns the
    desired-state input port ([q_d, v_d]).
    """
    n = controller_plant.num_positions()
    w, zeta = robot.servo_bandwidth, robot.servo_damping
    kp, kd = w * w * np.eye(n), 2.0 * zeta * w * np.eye(n)
    stack = builder.AddNamedSystem("servo_error_input", Multiplexer([2 * n, 2 * n]))
    # [x_d; x] -> Kp (q_d - q) + Kd (v_d - v)
    gain = builder.AddNamedSystem("servo_pd", MatrixGain(np.hstack((kp, kd, -kp, -kd))))
    dynamics = builder.AddNamedSystem(
        "servo_inverse_dynamics",
        InverseDynamics(controller_plant, InverseDynamics.InverseDynamicsMode.kInverseDynamics),
    )
    builder.Connect(robot_state, stack.get_input_port(1))
    builder.Connect(stack.get_output_port(), gain.get_input_port())
    builder.Connect(gain.get_output_port(), dynamics.get_input_port_desired_acceleration())
    builder.Connect(robot_state, dynamics.get_input_port_estimated_state())
    builder.Connect(dynamics.get_output_port_generalized_force(), generalized_force_input)
    return stack.get_input_port(0)


@dc.dataclass
class SimPlant:
    """The plant with its servo: what ``add_sim_plant`` adds.

    robot_state: the robot's true state [q, v]. desired_state: the servo's
    [q_d, v_d] input. controller_plant: the robot-only plant the servo's
    inverse dynamics references (keep it alive with the diagram).
    """

    plant: MultibodyPlant
    scene_graph: SceneGraph | None
    robot_instance: ModelInstanceIndex
    controller_plant: MultibodyPlant
    robot_state: OutputPort
    desired_state: InputPort


def add_sim_plant(
    builder: DiagramBuilder, scenario: Scenario, *, with_geometry: bool = True
) -> SimPlant:
    """The discrete plant (robot and workcell, collisions off) and its C++ servo.

    With geometry, the workcell model's scanners are not drawn (the display draws the
    scenario's). with_geometry=False (nothing displays the plant) gives the lean plant: no
    SceneGraph (nothing touches, so no geometry query could change the
    dynamics); the discrete solver's configuration is the same. The output
    ports stay sampled: with live ports the state output would read the state
    after the step at the step's own time, which moves the reported
    positions by one plant step against their stamps.
    """
    config = scenario.robot
    plant_config = MultibodyPlantConfig(time_step=scenario.plant_time_step)
    if with_geometry:
        plant, scene_graph = AddMultibodyPlant(plant_config, builder)
    else:
        plant = builder.AddNamedSystem("plant", MultibodyPlant(scenario.plant_time_step))
        ApplyMultibodyPlantConfig(plant_config, plant)
        scene_graph = None
    models = scenario_models(scenario)
    add_cell(plant, models)
    robot = robot_instance(plant, models, config.model)
    plant.Finalize()
    if scene_graph is not None:
        _exclude_all_collisions(plant, scene_graph)
        _undraw_model_scanners(plant, scene_graph)
    controller_plant = make_robot_plant(models, config.model)
    robot_state = plant.get_state_output_port(robot)
    desired_state = add_servo(
        builder,
        controller_plant,
        config,
        robot_state,
        plant.get_applied_generalized_force_input_port(),
    )
    return SimPlant(plant, scene_graph, robot, controller_plant, robot_state, desired_state)


def add_sim_robot(
    builder: DiagramBuilder,
    scenario: Scenario,
    kinematics: RobotKinematics,
    links: DelayLines,
    *,
    with_geometry: bool = True,
) -> SimRobotDevice:
    """The plant, servo, robot interface, position reporter and the two robot links.

    with_geometry: see add_sim_plant (False when no Meshcat shows the plant).
    """
    config = scenario.robot
    sim = add_sim_plant(builder, scenario, with_geometry=with_geometry)
    plant, scene_graph, robot = sim.plant, sim.scene_graph, sim.robot_instance
    controller_plant, robot_state, desired_state = (
        sim.controller_plant,
        sim.robot_state,
        sim.desired_state,
    )
    interface = builder.AddNamedSystem("robot_interface", RobotInterface(scenario.interface))
    builder.Connect(interface.GetOutputPort("desired_state"), desired_state)

    # Robot position reporting (§4) over its link.
    reporter = builder.AddNamedSystem(
        "robot_status_reporter",
        RobotStatusReporter(kinematics, config.status_rate_hz, scenario.plant_time_step),
    )
    builder.Connect(robot_state, reporter.get_input_port())
    status = links.add(reporter.get_output_port(), config.status_latency, "robot_status_link")

    return SimRobotDevice(
        robot_status=status,
        command=interface.GetInputPort("ssm_command"),
        command_latency=scenario.command_link_latency,
        lamps=interface.GetOutputPort("lamps"),
        robot_state=robot_state,
        logged={
            "robot_state": robot_state,
            "interface_status": interface.GetOutputPort("status"),
            "lamps": interface.GetOutputPort("lamps"),
        },
        systems={"plant": plant, "robot_interface": interface, "robot_status_reporter": reporter},
        plant=plant,
        scene_graph=scene_graph,
        robot_instance=robot,
        keep_alive=(controller_plant,),
    )


def add_people(builder: DiagramBuilder, scenario: Scenario) -> People:
    """The simulated people (mannequin, walkers), ground truth in W."""
    return builder.AddNamedSystem(
        "people", People(scenario.people, max_people=max(1, len(scenario.people)))
    )


def add_sim_scanners(
    builder: DiagramBuilder,
    config: LaserTracker,
    legs: OutputPort,
    links: DelayLines,
    solids: Sequence[Solid],
) -> dict[str, OutputPort]:
    """One simulated LMS per scanner, seeing the legs and the cell's solids where its plane
    cuts them (ssm_diagram.models.cell_solids); returns the scans as they reach the tracker
    (after each scanner's transmission latency)."""
    max_legs = legs.size() // NUM_LEG_FIELDS
    scans = {}
    for name, params in config.scanners.items():
        polygons = scanner_polygons(solids, params)
        scanner = builder.AddNamedSystem(
            f"laser_scanner_{name}", LaserScanner(params, max_legs, polygons)
        )
        builder.Connect(legs, scanner.GetInputPort("legs"))
        scans[name] = links.add(
            scanner.GetOutputPort("scan"), params.transmission_latency, f"scan_link_{name}"
        )
    return scans
