"""The timing model of NISTIR 7851 Fig. 2, computed from a scenario.

Every stage between a person moving and the robot starting to brake is a
configured rate or latency in the diagram. A periodic stage contributes its
full period in the worst case (the event happened just after a sample). The
human path and the robot-position path run in parallel into the controller,
and eq. (1) uses one T_R for both, so T_R must cover the slower of the two:

    T_R,model = max(human path, robot path) + controller period
                + command link + interface poll + respond delay
    T_B,model = K_R / (the robot's actual protective-stop deceleration)

The report subdivides its T_B into a respond phase and a stop phase (§2); in
eq. (1) the respond phase must be covered by T_R, because B and T_B = K_R/A
describe the ramp only. We therefore book the respond phase under T_R.
"""

import dataclasses as dc

from ssm_diagram.scenario_devices import LaserTracker
from systems.ssm.separation import speed_cap
from systems.tracking.oracle import OracleTracker


@dc.dataclass
class TimingStage:
    """One stage of the reaction chain."""

    name: str
    seconds: float
    path: str  # "human", "robot", or "common"
    kind: str  # "period" (worst-case sampling wait) or "latency"


def timing_stages(scenario) -> list[TimingStage]:
    """The stages of the scenario's reaction chain, in order."""
    stages = []
    tracker = scenario.tracker
    stages += tracker_stages(tracker)
    stages.append(
        TimingStage(
            "robot position reporting period",
            1.0 / scenario.robot.status_rate_hz,
            "robot",
            "period",
        )
    )
    stages.append(
        TimingStage("robot position link", scenario.robot.status_latency, "robot", "latency")
    )
    stages.append(
        TimingStage(
            "robot tracking poll", 1.0 / scenario.robot_tracking.poll_rate_hz, "robot", "period"
        )
    )
    stages.append(TimingStage("SSM controller period", scenario.ssm.period, "common", "period"))
    stages.append(TimingStage("command link", scenario.command_link_latency, "common", "latency"))
    stages.append(TimingStage("interface poll", scenario.interface.poll_period, "common", "period"))
    stages.append(
        TimingStage(
            "interface respond phase", scenario.interface.respond_delay, "common", "latency"
        )
    )
    # Each transport delay is a delay line sampled every delay_resolution,
    # which can add up to one sample to its latency.
    links = {
        "human": sum(1 for s in stages if s.path == "human" and s.kind == "latency"),
        "robot": 1,
        "common": 1,
    }
    for path, count in links.items():
        stages.append(
            TimingStage(
                f"delay-line sampling ({path} path)",
                count * scenario.delay_resolution,
                path,
                "period",
            )
        )
    return stages


CAP_COMMAND_STAGES = ("command link", "delay-line sampling (common path)", "interface poll")
"""The stages a speed cap passes before the robot interface enforces it (a cap has no respond
phase: only the pause does)."""


def cap_path_seconds(scenario) -> float:
    """How long a newly sent speed cap can take to be in force and seen in force: the command
    path to the robot interface (CAP_COMMAND_STAGES) plus the age of the robot's measured speed
    (the robot path). A scaled strategy's ``cap_window`` must cover it
    (systems.ssm.strategies)."""
    return sum(
        s.seconds
        for s in timing_stages(scenario)
        if s.name in CAP_COMMAND_STAGES or s.path == "robot"
    )


def tracker_stages(tracker: OracleTracker | LaserTracker) -> list[TimingStage]:
    """The human-path stages for a tracker config."""
    if isinstance(tracker, OracleTracker):
        return [
            TimingStage("scan period", 1.0 / tracker.rate_hz, "human", "period"),
            TimingStage("scan transmission and tracking", tracker.latency, "human", "latency"),
        ]
    # The laser tracker: the worst case over its scanners.
    scan_period, transmission = tracker.scan_timing()
    stages = [
        TimingStage("scan period", scan_period, "human", "period"),
        TimingStage("scan transmission", transmission, "human", "latency"),
        TimingStage("tracker tick", tracker.tracker.scan_period, "human", "period"),
        TimingStage("tracking processing", tracker.tracker.processing_latency, "human", "latency"),
    ]
    if tracker.occlusion.enabled:
        slower = tracker.occlusion_tick() - tracker.tracker.scan_period
        if slower > 0:
            stages.append(
                TimingStage("occlusion tick beyond tracker tick", slower, "human", "period")
            )
        if tracker.occlusion_latency > 0:
            stages.append(
                TimingStage(
                    "occlusion processing beyond tracking",
                    tracker.occlusion_latency,
                    "human",
                    "latency",
                )
            )
    return stages


def timing_budget(scenario) -> dict:
    """The modelled T_R and T_B against the values eq. (1) uses; JSON-ready."""
    stages = timing_stages(scenario)
    human = sum(s.seconds for s in stages if s.path == "human")
    robot = sum(s.seconds for s in stages if s.path == "robot")
    common = sum(s.seconds for s in stages if s.path == "common")
    t_r_model = max(human, robot) + common
    ssm = scenario.ssm
    speed = scenario.interface.programmed_speed
    t_b_model = speed / scenario.interface.stop_deceleration
    t_b_used = (
        ssm.robot_speed / ssm.deceleration if ssm.stopping_model == "brake" else (ssm.stopping_time)
    )
    warnings = []
    if ssm.reaction_time < t_r_model:
        warnings.append(
            f"T_R used in eq. (1) ({ssm.reaction_time:.3f} s) is smaller than the modelled "
            f"pipeline latency ({t_r_model:.3f} s)"
        )
    if ssm.deceleration > scenario.interface.stop_deceleration:
        warnings.append(
            f"A used in eq. (1) ({ssm.deceleration:.2f} m/s^2) exceeds the robot's protective-"
            f"stop deceleration ({scenario.interface.stop_deceleration:.2f} m/s^2)"
        )
    if ssm.mode == "dynamic" and speed_cap(ssm) < speed:
        warnings.append(
            f"the SSM's speed cap ({speed_cap(ssm):.2f} m/s: ssm.max_robot_speed, or "
            f"ssm.robot_speed when 0) is below the programmed speed ({speed:.2f} m/s); "
            "the robot is held to the cap"
        )
    if ssm.mode == "static" and ssm.robot_speed < speed:
        warnings.append(
            f"static K_R ({ssm.robot_speed:.2f} m/s) is below the programmed speed "
            f"({speed:.2f} m/s)"
        )
    return {
        "stages": [dc.asdict(s) for s in stages],
        "human_path_s": human,
        "robot_path_s": robot,
        "common_path_s": common,
        "T_R_model_s": t_r_model,
        "T_R_used_s": ssm.reaction_time,
        "T_R_margin_s": ssm.reaction_time - t_r_model,
        "T_B_model_s": t_b_model,
        "T_B_used_s": t_b_used,
        "warnings": warnings,
    }
