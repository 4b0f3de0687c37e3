"""A full local hardware run on loopback: emulators + bridges + SSM side + lcm-logger.

What it starts, each as its own process, all on 127.0.0.1 and one LCM bus:

1. ``lcm-logger`` recording every channel into ``OUT/run.lcmlog``;
2. ``experiments.live.device_emulators robot`` (the robot controller, SSM1 over
   TCP) and ``experiments.live.device_emulators scanner`` (the two SICK scanners,
   CoLa-A or LMS2xx over TCP as the scenario's scan device says, plus the
   emulated IMS truth on ``IMS_PEOPLE``);
3. ``hardware.robot_bridge`` and ``hardware.scanner_bridge`` (TCP ↔ LCM);
4. ``experiments.live.hardware`` (``ssm-hardware``: tracker, robot circles, SSM
   controller in real time).

Commands and sensing are authenticated: the scenario's key files
(``robot.key_file`` for the commands, ``robot.status_key_file`` for the robot
bridge's reports, ``tracker.scans.key_file`` for the scanner bridge's scans)
are generated (mode 0600) if they do not exist yet; each publisher signs with
its key and the SSM side, the robot bridge and the robot emulator verify. A
device with ``authenticate: false`` runs unauthenticated, and every process
concerned says so.

The cell stays empty until the SSM has recorded its background, released
the robot and kept up with the wall clock for ``--ready-hold`` seconds
(its status stamps within its receivers' ``max_future`` of the host
clock); then the launcher writes the scene epoch and the emulated person
starts walking (the scenario's people, times from the epoch). The launcher
listens on the bus and prints what happens: the robot pausing when the
person approaches and resuming when the cell is clear. Once the people's
paths have ended and ``--settle`` seconds have passed, it waits up to
``--resume-timeout`` more seconds for the robot to run again (a loaded
machine may have stopped it for stale input, and it resumes only once the
SSM side has caught up). It records how far the SSM's status stamps fell
behind the host clock during the scene (``ssm_lag`` in run.json). At the
end it stops everything (SIGTERM, by process id) and runs ``ssm-replay``
on the log:
``OUT/replay`` (the replayed SSM) and ``OUT/live`` (the live commands) hold
trial outputs (summary.json, timeseries.csv, trial.png), ``OUT/run.json``
the timeline, the processes' counters and the comparison.

The run's processes are the real-time part of a cell: the launcher starts
them ``--priority`` nice levels above its own (default 10, where the
operating system permits it; ``priority`` in run.json says whether it
did), so that on a busy machine they keep to the wall clock before batch
work does. The replay afterwards runs at the launcher's own priority.

LCM uses udpm with ttl=0. By default the launcher re-runs itself in a
private network namespace (``unshare -n``; root or user namespaces needed)
with only ``lo``, so no datagram can leave; ``--host-network`` runs on the
host's network instead (still ttl=0).

The children are started and stopped by experiments.live.processes,
and the bus is watched by experiments.live.monitor.

    python -m experiments.live.run --scenario loopback --out results/hardware
"""

import json
import math
import os
from pathlib import Path
import shutil
import sys
import time

from experiments import cli
from experiments.live import hardware as ssm_side
from experiments.live.monitor import Monitor
from experiments.live.processes import Processes, RealTimePriority, _wait_for_file
from experiments.live.replay import replay
from hardware import DEFAULT_LCM_URL, auth, command_line, netns
from hardware.robot_protocol import MAX_ABS_JOINT
from ssm_diagram.models import make_robot_plant, scenario_models
from ssm_diagram.scenario import load_scenario as load_hardware_scenario
from systems.formats import Command, StopReason
from systems.world.people import People


def _ensure_key(field: str, path) -> None:
    """hardware.auth.ensure_key(path); an unusable key file is a usage error naming `field`."""
    try:
        auth.ensure_key(path)
    except auth.KeyFileError as error:
        raise command_line.UsageError(f"{field}: {error}") from error


def command_auth_args(robot) -> list[str]:
    """The command key arguments (the robot emulator's) for a scenario's !LcmRobot.

    Generates the key file (mode 0600) if the scenario names one that does
    not exist yet (``hardware.auth.ensure_key``).
    """
    if not robot.authenticate:
        return ["--no-auth"]
    _ensure_key("robot.key_file", robot.key_file)
    return ["--key-file", str(robot.key_file)]


def joint_limit_args(scenario) -> list[str]:
    """The robot bridge's --joint-limits for a scenario's !LcmRobot: its model's position
    limits, rail first (an unlimited joint gets the protocol's bound)."""
    plant = make_robot_plant(scenario_models(scenario), scenario.robot.model)
    pairs = zip(plant.GetPositionLowerLimits(), plant.GetPositionUpperLimits(), strict=True)
    limits = ",".join(
        f"{max(float(lo), -MAX_ABS_JOINT)!r}:{min(float(hi), MAX_ABS_JOINT)!r}" for lo, hi in pairs
    )
    return [f"--joint-limits={limits}"]  # one argument: the list starts with a minus sign


def robot_bridge_auth_args(robot) -> list[str]:
    """The robot bridge's authentication arguments: the command key and the key that
    signs its reports (both generated if missing)."""
    if not robot.authenticate:
        return ["--no-auth"]
    _ensure_key("robot.status_key_file", robot.status_key_file)
    return [*command_auth_args(robot), "--status-key-file", str(robot.status_key_file)]


def scanner_auth_args(scans) -> list[str]:
    """The scanner bridge's key arguments for a scenario's !LcmScans (generated if missing)."""
    if not scans.authenticate:
        return ["--no-auth"]
    _ensure_key("tracker.scans.key_file", scans.key_file)
    return ["--key-file", str(scans.key_file)]


def scanner_bridge_args(scenario) -> list[str]:
    """The scanner bridge's device arguments: range limits, protocol and unit, and its key."""
    params = next(iter(scenario.tracker.scanners.values()))
    device = scenario.tracker.scans.device
    return [
        *scanner_auth_args(scenario.tracker.scans),
        "--range-min",
        str(params.min_range),
        "--range-max",
        str(params.max_range),
        "--protocol",
        device.protocol,
        "--unit-mm",
        repr(float(device.unit_mm)),
    ]


def _common(args) -> list[str]:
    out = ["--scenario", args.scenario]
    if args.overrides:
        out += ["--set", args.overrides]
    return out


def run(args, on_ready=None) -> dict:
    """Runs the cell (module doc). With on_ready(processes, monitor), that is called once the
    SSM keeps up, instead of the scene (its result is run.json's ``on_ready``)."""
    scenario = load_hardware_scenario(args.scenario, args.overrides)
    emulator_auth = command_auth_args(scenario.robot)
    bridge_auth = robot_bridge_auth_args(scenario.robot)
    out = Path(args.out).resolve()
    logs = out / "logs"
    logs.mkdir(parents=True, exist_ok=True)
    for stale in ("ports_robot.json", "ports_scanners.json", "epoch.txt"):
        (out / stale).unlink(missing_ok=True)
    url = args.lcm_url
    env = netns.child_environment(url)
    py = [sys.executable, "-m"]
    processes = Processes(logs, env)
    monitor = Monitor(url, scenario)
    log_path = out / "run.lcmlog"
    logger = shutil.which("lcm-logger", path=str(Path(sys.executable).parent)) or shutil.which(
        "lcm-logger"
    )
    if logger is None:
        raise RuntimeError("lcm-logger not found (pip install lcm)")
    result = {"scenario": scenario.name, "lcm_url": url, "private_netns": netns.in_private_netns()}
    priority = RealTimePriority(args.priority)
    priority.raise_priority()
    result["priority"] = priority.summary()
    try:
        processes.start("lcm_logger", [logger, "-q", "-f", "-l", url, str(log_path)])
        processes.start(
            "robot_emulator",
            [
                *py,
                "experiments.live.device_emulators",
                "robot",
                *_common(args),
                *emulator_auth,
                "--port-file",
                str(out / "ports_robot.json"),
            ],
        )
        processes.start(
            "scanner_emulator",
            [
                *py,
                "experiments.live.device_emulators",
                "scanner",
                *_common(args),
                "--port-file",
                str(out / "ports_scanners.json"),
                "--epoch-file",
                str(out / "epoch.txt"),
                "--ims-channel",
                "IMS_PEOPLE",
                "--lcm-url",
                url,
            ],
        )
        robot_port = _wait_for_file(out / "ports_robot.json", processes, args.startup_timeout)
        scanner_ports = _wait_for_file(out / "ports_scanners.json", processes, args.startup_timeout)
        robot = scenario.robot
        processes.start(
            "robot_bridge",
            [
                *py,
                "hardware.robot_bridge",
                "--robot",
                f"127.0.0.1:{robot_port['robot']}",
                "--lcm-url",
                url,
                "--status-channel",
                robot.status_channel,
                "--command-channel",
                robot.command_channel,
                "--sender-id",
                robot.sender_id,
                *bridge_auth,
                *joint_limit_args(scenario),
            ],
        )
        source = scenario.tracker.scans
        scanner_args = []
        for name, port in scanner_ports.items():
            scanner_args += ["--scanner", f"{name}=127.0.0.1:{port}"]
            if source.channel(name) != f"SSM_SCAN_{name.upper()}":
                raise ValueError("hardware_run uses the default scan channels")
        processes.start(
            "scanner_bridge",
            [
                *py,
                "hardware.scanner_bridge",
                *scanner_args,
                "--lcm-url",
                url,
                *scanner_bridge_args(scenario),
            ],
        )
        processes.start("ssm_hardware", [*py, "experiments.live.hardware", *_common(args)])
        started = time.monotonic()
        limit = ssm_side.max_lag(scenario)
        current_since = [None]

        def ready():
            # Released, healthy, and keeping up with the wall clock for ready_hold.
            processes.check()
            s = monitor.status
            ok = (
                s is not None
                and s.command == Command.RESUME
                and not s.tracker_unhealthy
                and monitor.lag <= limit
            )
            if not ok:
                current_since[0] = None
                return False
            if current_since[0] is None:
                current_since[0] = time.monotonic()
            return time.monotonic() - current_since[0] >= args.ready_hold

        if not monitor.spin(args.startup_timeout, until=ready):
            s = monitor.status
            raise TimeoutError(
                f"the SSM did not release the robot and keep up with the wall clock "
                f"within {args.startup_timeout} s (last status: "
                + (
                    "none"
                    if s is None
                    else f"{Command(s.command).name} {StopReason(s.reason).name}, "
                    f"{monitor.lag:.3f} s behind the host clock"
                )
                + f"; logs in {logs})"
            )
        result["ssm_ready_after_s"] = round(time.monotonic() - started, 3)
        if on_ready is not None:
            result["on_ready"] = on_ready(processes, monitor)
        monitor.epoch = time.time()
        (out / "epoch.txt").write_text(f"{monitor.epoch:.6f}\n")
        scene = People(scenario.people, max_people=max(1, len(scenario.people))).end_time()
        length = min(
            args.duration or math.inf,
            scene + scenario.ssm.resume_dwell + args.settle,
            scenario.duration,
        )
        length = 0.0 if on_ready is not None else length
        deadline = time.monotonic() + length
        while time.monotonic() < deadline:
            processes.check()
            monitor.spin(min(0.5, max(0.0, deadline - time.monotonic())))
        if args.duration is None and on_ready is None:

            def running_again():
                processes.check()
                s = monitor.status
                return (
                    monitor.robot is not None
                    and not monitor.robot.paused
                    and s is not None
                    and s.command == Command.RESUME
                )

            resumed = monitor.spin(args.resume_timeout, until=running_again)
            result["resumed_after_scene"] = resumed
        result["scene_seconds"] = round(monitor.scene_time(), 3)
        result["ssm_lag"] = monitor.lag_summary(limit)
    finally:
        result["processes"] = processes.stop_all()
        priority.restore()
    result["timeline"] = monitor.events
    if args.replay:
        replayed = replay(log_path, scenario, out_dir=out, live=True)
        result["comparison"] = replayed.comparison
        result["replay_summary"] = {
            k: replayed.summary[k]
            for k in ("verdict", "verdict_reasons", "stops", "min_distance_m", "fault_reasons_seen")
        }
    (out / "run.json").write_text(json.dumps(result, indent=2, default=str) + "\n")
    return result


def main(argv=None) -> int:
    parser = command_line.Parser(
        prog="python -m experiments.live.run",
        description=__doc__.splitlines()[0],
    )
    cli.add_scenario_arguments(parser, "loopback", hardware=True)
    parser.add_argument(
        "--out", type=Path, default=Path("results/hardware"), help="output directory"
    )
    parser.add_argument(
        "--lcm-url",
        default=DEFAULT_LCM_URL,
        help="udpm URL (keep ttl=0); the default is LCM's, written out",
    )
    parser.add_argument(
        "--duration",
        type=float,
        default=None,
        help="scene seconds after the person starts (default: path + settle)",
    )
    parser.add_argument(
        "--settle",
        type=float,
        default=3.0,
        help="seconds after the people's paths end (track deletion, resume)",
    )
    parser.add_argument(
        "--priority",
        type=int,
        default=10,
        help="nice levels above the launcher's for the run's processes (0: none)",
    )
    parser.add_argument(
        "--ready-hold",
        type=float,
        default=1.0,
        help="seconds the released SSM must keep up with the wall clock before the scene",
    )
    parser.add_argument(
        "--resume-timeout",
        type=float,
        default=30.0,
        help="seconds after --settle to wait for the robot to run again",
    )
    parser.add_argument(
        "--startup-timeout",
        type=float,
        default=60.0,
        help="seconds to wait for every process to come up",
    )
    parser.add_argument(
        "--no-replay",
        dest="replay",
        action="store_false",
        help="do not replay the log after the run",
    )
    parser.add_argument(
        "--host-network", action="store_true", help="do not enter a private network namespace"
    )
    return command_line.main_of(parser, lambda args: _main(parser, args, argv), argv)


def _main(parser, args, argv) -> int:
    if "ttl=0" not in args.lcm_url and args.lcm_url.startswith("udpm"):
        raise command_line.UsageError("--lcm-url: must keep ttl=0")
    if not 0 <= args.priority <= 39:
        raise command_line.UsageError(f"--priority: must be in [0, 39], not {args.priority}")
    for name in ("ready_hold", "resume_timeout", "settle"):
        value = getattr(args, name)
        if not (math.isfinite(value) and value >= 0):
            raise command_line.UsageError(f"--{name.replace('_', '-')}: must be >= 0, not {value}")
    # Refused here, before any process starts (and before entering the namespace).
    cli.scenario_arg(args.scenario, args.overrides)
    if not args.host_network and not netns.in_private_netns():
        if os.environ.get(netns.MARKER):
            raise command_line.UsageError(
                "inside the namespace, but interfaces other than lo are visible"
            )
        ok, why = netns.unshare_available()
        if not ok:
            raise command_line.UsageError(
                f"cannot enter a private network namespace ({why}); "
                "use --host-network to run on the host (ttl=0)"
            )
        return netns.reexec_in_private_netns(
            ["-m", "experiments.live.run", *(argv if argv is not None else sys.argv[1:])]
        )
    result = run(args)
    print(
        f"hardware run of {result['scenario']} (private netns: {result['private_netns']}); "
        f"SSM ready after {result.get('ssm_ready_after_s')} s; priority {result['priority']}"
    )
    for event in result["timeline"]:
        if event["what"] == "robot":
            print(
                f"  scene t={event['scene_t']}: robot {event['state']} at rail "
                f"{event['rail_m']} m, person {event['tcp_distance_m']} m from the TCP"
            )
        else:
            print(f"  scene t={event['scene_t']}: SSM {event['command']} ({event['reason']})")
    print(f"  SSM status lag in the scene: {result.get('ssm_lag')}")
    if "comparison" in result:
        print(f"  live vs replay: {json.dumps(result['comparison'])}")
    print(f"outputs in {Path(args.out).resolve()}")
    ok = result.get("comparison", {}).get("same_verdict", True)
    return command_line.EXIT_PASS if ok else command_line.EXIT_FAIL


if __name__ == "__main__":
    raise SystemExit(main())
