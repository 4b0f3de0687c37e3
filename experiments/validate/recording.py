"""The simulated side of ssm-validate: a calibration session and a §9 trial, recorded by the IMS.

Each trial is simulated with the independent measurement system (systems.instruments.ims) and the robot's
own position log added to the diagram, after a short calibration session in which the robot
shows the IMS a set of wrist orientations. What comes out is a :class:`TrialLogs` for the
analysis and, kept apart, the simulator's ground-truth summary for a cross-check column.
"""

import dataclasses as dc
import time

import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, TrajectorySource
from pydrake.trajectories import PiecewisePolynomial

from experiments.trial.command import analyse, log_arrays, summarise
from experiments.validate.analysis import (
    OVERSHOOT,
    RESTART,
    TrialLogs,
    classify_violations,
    contact_margin,
)
from experiments.validate.config import ValidateConfig
from ssm_diagram.builder import make_ssm_diagram
from ssm_diagram.models import make_robot_plant, scenario_models
from ssm_diagram.scenario import load_scenario
from systems.instruments.ims import add_ims, ims_callback
from systems.robot.kinematics import RobotKinematics
from systems.world.people import PathTrajectory


def record_calibration(config: ValidateConfig, scenario=None):
    """Simulates the calibration session: the robot of `scenario` (None: the NIST cell's)
    visits the poses (a kinematic trajectory) in front of the IMS. Returns (IMS rows,
    robot-log rows)."""
    cal = config.calibration
    if scenario is None:
        plant = make_robot_plant()
    else:
        plant = make_robot_plant(scenario_models(scenario), scenario.robot.model)
    kinematics = RobotKinematics(plant)
    times, knots = [], []
    t = 0.0
    for pose in cal.poses:
        for _ in range(2):
            times.append(t)
            knots.append(pose)
            t += cal.dwell if len(times) % 2 else cal.move
    times.append(t)
    knots.append(cal.poses[0])
    traj = PiecewisePolynomial.FirstOrderHold(np.array(times), np.array(knots).T)
    builder = DiagramBuilder()
    source = builder.AddSystem(TrajectorySource(traj, output_derivative_order=1))
    person = builder.AddSystem(
        ConstantVectorSource(
            [1.0, config.ims.person_id, cal.mannequin_xy[0], cal.mannequin_xy[1], 0.0, 0.0]
        )
    )
    handles = add_ims(
        builder,
        source.get_output_port(),
        person.get_output_port(),
        kinematics,
        1,
        config.ims,
        config.robot_log,
        session_start=cal.session_start,
    )
    diagram = builder.Build()
    simulator = Simulator(diagram)
    simulator.AdvanceTo(times[-1])
    return handles.records(simulator.get_context())


@dc.dataclass
class RecordedTrial:
    """A simulated trial: the logs for the analysis and, kept apart, the ground-truth summary
    of ssm-trial (for a cross-check column only; the analysis never sees it)."""

    logs: TrialLogs
    ground_truth_summary: dict
    wall_seconds: float


def events_duration(person) -> float:
    """Simulated seconds that hold a back-and-forth mannequin's approach events: up to the end
    of its last dwell near the robot (the last pull back and the last far dwell show nothing
    more), and one second more."""
    path = PathTrajectory(person)
    back = dc.replace(
        person,
        start_time=0.0,
        waypoints=person.waypoints[-2:],
        speeds=person.speeds[-1:],
        dwells=[0.0],
        repeat=1,
    )
    return path.end_time - PathTrajectory(back).end_time - person.dwells[-1] + 1.0


def trial_scenario(
    name: str,
    overrides: str | None = None,
    events: int | None = None,
    mannequin_speed: float | None = None,
):
    """Loads a campaign scenario as shipped (the nist_* files spell out the validation
    posture, the motion and NIST's error sources); optionally sets the number of approach
    events (the mannequin's repeat count) and the mannequin's approach speed, with the
    duration fitted to them (events_duration). The nist_* files' durations are fitted so."""
    scenario = load_scenario(name, overrides)
    person = scenario.people[0] if scenario.people else None
    events = None if person is None or events == person.repeat else events
    if person is not None and (events is not None or mannequin_speed is not None):
        if events is not None:
            person.repeat = int(events)
        if mannequin_speed is not None:
            person.speeds = [float(mannequin_speed), *person.speeds[1:]]
        scenario.duration = events_duration(person)
    scenario.validate()
    return scenario


def ground_truth_check(scenario, series: dict, truth: dict) -> dict:
    """The simulator's own judgement, for the cross-check column: over every robot point (the
    trial's distance) and over the gripper alone (what the IMS measures)."""
    contact = scenario.ssm.human_margin + scenario.ssm.robot_margin
    moving = scenario.verdict.moving_speed
    t = series["t"]
    speed = series["robot_speed"]
    check = {
        "verdict": truth["verdict"],
        "min_distance_m": truth["min_distance_m"],
        "events": len(truth["events"]),
        "speeds_at_cross_mps": [e.get("speed_at_cross_mps") for e in truth["events"]],
    }
    for prefix, v, d in (
        ("", speed, series["distance"]),
        ("tcp_", series["tcp_speed"], series["tcp_distance"]),
    ):
        kinds = classify_violations(t, v, d, contact, moving)
        check[f"{prefix}overshoots"] = sum(k["kind"] == OVERSHOOT for k in kinds)
        check[f"{prefix}restarts_inside_contact"] = sum(k["kind"] == RESTART for k in kinds)
        check[f"{prefix}margin_m"] = contact_margin(v, d, contact, moving)
        check[f"{prefix}violations"] = kinds
    # Which robot point was nearest the mannequin where the all-points margin is smallest.
    inside = np.isfinite(series["distance"]) & (np.abs(speed) > moving)
    nearest = "gripper"
    if inside.any():
        k = int(np.flatnonzero(inside)[np.argmin(series["distance"][inside])])
        if series["tcp_distance"][k] > series["distance"][k] + 1e-6:
            nearest = "arm (forearm, elbow or carriage point)"
    check["nearest_point"] = nearest
    return check


def record_trial(
    scenario, config: ValidateConfig, *, duration: float | None = None, calibration=None
) -> RecordedTrial:
    """Simulates one trial with the IMS and the robot log in the diagram."""
    if calibration is None:
        calibration = record_calibration(config, scenario)
    ssm = make_ssm_diagram(scenario, prebuild_callback=ims_callback(config.ims, config.robot_log))
    simulator = ssm.create_simulator()
    start = time.perf_counter()
    simulator.AdvanceTo(scenario.duration if duration is None else duration)
    wall = time.perf_counter() - start
    context = simulator.get_context()
    ims_rows, robot_rows = ssm.extra.records(context)
    # Ground truth, for the cross-check column only.
    series = analyse(scenario, ssm, log_arrays(ssm, context))
    truth = summarise(scenario, series, wall)
    truth["check"] = ground_truth_check(scenario, series, truth)
    logs = TrialLogs(
        ims=ims_rows,
        robot=robot_rows,
        calibration_ims=calibration[0],
        calibration_robot=calibration[1],
    )
    return RecordedTrial(logs=logs, ground_truth_summary=truth, wall_seconds=wall)
