"""A full local hardware run on loopback: emulators + bridges + SSM side + lcm-logger.

What it starts, each as its own process, all on 127.0.0.1 and one LCM bus:

1. ``lcm-logger`` recording every channel into ``OUT/run.lcmlog``;
2. ``experiments.device_emulators robot`` (the robot controller, SSM1 over
   TCP) and ``experiments.device_emulators scanner`` (the two SICK scanners,
   CoLa-A or LMS2xx over TCP as the scenario's scan device says, plus the
   emulated IMS truth on ``IMS_PEOPLE``);
3. ``hardware.robot_bridge`` and ``hardware.scanner_bridge`` (TCP ↔ LCM);
4. ``experiments.ssm_side`` (``ssm-hardware``: tracker, robot circles, SSM
   controller in real time).

Commands are authenticated: the scenario's ``robot.key_file`` is generated
(mode 0600) if it does not exist yet, and the SSM side and the robot bridge
both read it. A scenario with ``authenticate: false`` runs unauthenticated,
and every process says so.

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

    python -m experiments.hardware_run --scenario loopback --out results/hardware
"""

import json
import math
import os
from pathlib import Path
import shutil
import signal
import subprocess
import sys
import time

import lcm

from experiments import cli, ssm_side
from experiments.replay import replay
from hardware import DEFAULT_LCM_URL, auth, netns
from hardware.lcmtypes.generated import ssm_lcm
from ssm_diagram.scenario import load_scenario as load_hardware_scenario
from systems.formats import Command, StopReason
from systems.people import People


def command_auth_args(robot) -> list[str]:
    """The robot bridge's authentication arguments for a scenario's !LcmRobot.

    Generates the key file (mode 0600) if the scenario names one that does
    not exist yet (``hardware.auth.ensure_key``).
    """
    if not robot.authenticate:
        return ["--no-auth"]
    auth.ensure_key(robot.key_file)
    return ["--key-file", str(robot.key_file)]


def scanner_bridge_args(scenario) -> list[str]:
    """The scanner bridge's device arguments: range limits, protocol and unit."""
    params = next(iter(scenario.tracker.scanners.values()))
    device = scenario.tracker.scans.device
    return [
        "--range-min",
        str(params.min_range),
        "--range-max",
        str(params.max_range),
        "--protocol",
        device.protocol,
        "--unit-mm",
        repr(float(device.unit_mm)),
    ]


class RealTimePriority:
    """Raises this process's scheduling priority by `boost` nice levels, and restores it.

    The run's processes (devices, bridges, the SSM side, the logger) are
    started while it is raised and inherit it: they are the real-time part
    of a cell, and on a busy machine they get their share of the CPU before
    batch work at the default priority (a real SSM computer would run them at
    real-time priority). Where raising it is not permitted they run at the
    current priority, and ``summary()`` says so.
    """

    def __init__(self, boost: int):
        self.boost = int(boost)
        self.before = os.getpriority(os.PRIO_PROCESS, 0)
        self.granted = False
        self.why = None

    def raise_priority(self) -> None:
        if self.boost > 0:
            try:
                os.setpriority(os.PRIO_PROCESS, 0, max(-20, self.before - self.boost))
                self.granted = True
            except OSError as error:
                self.why = f"{type(error).__name__}: {error.strerror}"

    def restore(self) -> None:
        if self.granted:
            os.setpriority(os.PRIO_PROCESS, 0, self.before)

    def summary(self) -> dict:
        out = {"boost": self.boost, "granted": self.granted}
        out["nice"] = self.before - self.boost if self.granted else self.before
        if self.why:
            out["why_not"] = self.why
        return out


def signal_group(process: subprocess.Popen, signum: int) -> None:
    """Signals the process group a child of ours leads (by its id)."""
    try:
        os.killpg(process.pid, signum)
    except (ProcessLookupError, PermissionError):
        pass


def group_alive(process: subprocess.Popen) -> bool:
    try:
        os.killpg(process.pid, 0)
    except (ProcessLookupError, PermissionError):
        return False
    return True


class Processes:
    """The child processes, started and stopped by id (never by name)."""

    def __init__(self, log_dir: Path, env: dict):
        self.log_dir = log_dir
        self.env = env
        self.children: dict[str, subprocess.Popen] = {}
        self._files = {}

    def start(self, name: str, argv: list[str]) -> subprocess.Popen:
        out = open(self.log_dir / f"{name}.log", "w")  # noqa: SIM115 - closed in stop_all
        self._files[name] = out
        process = subprocess.Popen(
            argv, stdout=out, stderr=subprocess.STDOUT, env=self.env, start_new_session=True
        )
        self.children[name] = process
        return process

    def check(self) -> None:
        for name, process in self.children.items():
            if process.poll() is not None:
                raise RuntimeError(
                    f"{name} exited early with {process.returncode}; see "
                    f"{self.log_dir / (name + '.log')}"
                )

    def stop_all(self, timeout: float = 10.0) -> dict:
        # Each child leads its own process group (start_new_session); signal the
        # group, because some entry points (the venv's lcm-logger) are wrappers
        # that run the real program as a child of their own.
        for process in reversed(list(self.children.values())):
            signal_group(process, signal.SIGTERM)
        deadline = time.monotonic() + timeout
        for process in self.children.values():
            try:
                process.wait(max(0.1, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                signal_group(process, signal.SIGKILL)
                process.wait(5.0)
        for process in self.children.values():
            # Let what is left in a group we created finish (the logger flushes).
            for _ in range(40):
                if not group_alive(process):
                    break
                time.sleep(0.05)
            signal_group(process, signal.SIGKILL)
        for out in self._files.values():
            out.close()
        results = {}
        for name in self.children:
            text = (self.log_dir / f"{name}.log").read_text(errors="replace")
            for line in reversed(text.splitlines()):
                if line.startswith("{"):
                    try:
                        results[name] = json.loads(line)
                    except json.JSONDecodeError:
                        pass
                    break
        return results


def _wait_for_file(path: Path, processes: Processes, timeout: float) -> dict:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        processes.check()
        if path.exists():
            try:
                return json.loads(path.read_text())
            except json.JSONDecodeError:
                pass
        time.sleep(0.05)
    raise TimeoutError(f"{path} did not appear within {timeout} s")


class Monitor:
    """Listens to the bus: SSM status, robot reports and IMS people, for the timeline."""

    def __init__(self, lcm_url: str, scenario):

        self.lcm = lcm.LCM(lcm_url)
        self.types = ssm_lcm
        self.status = None
        self.robot = None
        self.people = None
        self.events: list[dict] = []
        self.epoch = None
        robot = scenario.robot
        self._sender = robot.sender_id
        self.lcm.subscribe(robot.ssm_status_channel, self._on_status)
        self.lcm.subscribe(robot.command_channel, self._on_command)
        self.lcm.subscribe(robot.status_channel, self._on_robot)
        self.lcm.subscribe("IMS_PEOPLE", self._on_people)
        self._paused = None
        self._command = None
        # How far the SSM's status stamps are behind the host clock (its lag plus
        # the bus's and this process's delays), during the scene.
        self.lag = None
        self.scene_lags: list[float] = []

    def scene_time(self):
        return None if self.epoch is None else round(time.time() - self.epoch, 3)

    def _distance(self):
        if self.robot is None or self.people is None or not self.people.objects:
            return None
        x, y = self.robot.tcp_xyz[0], self.robot.tcp_xyz[1]
        return round(min(math.hypot(o.x - x, o.y - y) for o in self.people.objects), 3)

    def _on_status(self, _channel, data):
        try:
            self.status = self.types.ssm_status_t.decode(data)
        except Exception:  # noqa: BLE001
            return
        self.lag = time.time() - self.status.utime / 1e6
        if self.epoch is not None:
            self.scene_lags.append(self.lag)

    def _on_command(self, _channel, data):
        # The commands themselves (every controller tick), not the 20 Hz status,
        # so that the timeline orders the SSM's decisions and the robot's reactions.
        try:
            command = self.types.ssm_command_t.decode(data)
        except Exception:  # noqa: BLE001
            return

        if command.sender_id != self._sender:
            return
        key = (command.command, command.reason)
        if key != self._command:
            self._command = key
            self.events.append(
                {
                    "scene_t": self.scene_time(),
                    "what": "ssm",
                    "command": Command(command.command).name,
                    "reason": StopReason(command.reason).name,
                    "tcp_distance_m": self._distance(),
                }
            )

    def _on_robot(self, _channel, data):
        try:
            self.robot = self.types.robot_status_t.decode(data)
        except Exception:  # noqa: BLE001
            return
        if self.robot.paused != self._paused:
            self._paused = self.robot.paused
            self.events.append(
                {
                    "scene_t": self.scene_time(),
                    "what": "robot",
                    "state": "PAUSED" if self.robot.paused else "RUNNING",
                    "rail_m": round(self.robot.joint_position[0], 3),
                    "tcp_distance_m": self._distance(),
                }
            )

    def _on_people(self, _channel, data):
        try:
            people = self.types.tracked_objects_t.decode(data)
        except Exception:  # noqa: BLE001 - garbage on the bus: keep the last good frame
            return
        self.people = people

    def lag_summary(self, limit: float) -> dict:
        """The SSM's status lag during the scene: max, and the share beyond `limit`."""
        lags = self.scene_lags
        return {
            "statuses": len(lags),
            "max_s": round(max(lags), 3) if lags else None,
            "limit_s": limit,
            "behind_fraction": round(sum(lag > limit for lag in lags) / len(lags), 3)
            if lags
            else None,
        }

    def spin(self, seconds: float, until=None) -> bool:
        """Handles messages for up to `seconds`; True as soon as until() holds."""
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            self.lcm.handle_timeout(20)
            if until is not None and until():
                return True
        return False


def _common(args) -> list[str]:
    out = ["--scenario", args.scenario]
    if args.overrides:
        out += ["--set", args.overrides]
    return out


def run(args) -> dict:

    scenario = load_hardware_scenario(args.scenario, args.overrides)
    bridge_auth = command_auth_args(scenario.robot)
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
                "experiments.device_emulators",
                "robot",
                *_common(args),
                *bridge_auth,
                "--port-file",
                str(out / "ports_robot.json"),
            ],
        )
        processes.start(
            "scanner_emulator",
            [
                *py,
                "experiments.device_emulators",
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
        processes.start("ssm_hardware", [*py, "experiments.ssm_side", *_common(args)])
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
        monitor.epoch = time.time()
        (out / "epoch.txt").write_text(f"{monitor.epoch:.6f}\n")
        scene = People(scenario.people, max_people=max(1, len(scenario.people))).end_time()
        length = min(
            args.duration or math.inf,
            scene + scenario.ssm.resume_dwell + args.settle,
            scenario.duration,
        )
        deadline = time.monotonic() + length
        while time.monotonic() < deadline:
            processes.check()
            monitor.spin(min(0.5, max(0.0, deadline - time.monotonic())))
        if args.duration is None:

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
            for k in ("verdict", "stops", "min_separation_m", "fault_reasons_seen")
        }
    (out / "run.json").write_text(json.dumps(result, indent=2, default=str) + "\n")
    return result


def main(argv=None) -> int:
    parser = cli.Parser(
        prog="hardware_run", description=__doc__.splitlines()[0], epilog=cli.scenarios_epilog()
    )
    cli.add_scenario_arguments(parser, "loopback")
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
    return cli.main_of(parser, lambda args: _main(parser, args, argv), argv)


def _main(parser, args, argv) -> int:
    if "ttl=0" not in args.lcm_url and args.lcm_url.startswith("udpm"):
        raise cli.UsageError("--lcm-url: must keep ttl=0")
    if not 0 <= args.priority <= 39:
        raise cli.UsageError(f"--priority: must be in [0, 39], not {args.priority}")
    for name in ("ready_hold", "resume_timeout", "settle"):
        value = getattr(args, name)
        if not (math.isfinite(value) and value >= 0):
            raise cli.UsageError(f"--{name.replace('_', '-')}: must be >= 0, not {value}")
    # Refused here, before any process starts (and before entering the namespace).
    cli.scenario_arg(args.scenario, args.overrides)
    if not args.host_network and not netns.in_private_netns():
        if os.environ.get(netns.MARKER):
            raise cli.UsageError("inside the namespace, but interfaces other than lo are visible")
        ok, why = netns.unshare_available()
        if not ok:
            raise cli.UsageError(
                f"cannot enter a private network namespace ({why}); "
                "use --host-network to run on the host (ttl=0)"
            )
        return netns.reexec_in_private_netns(
            ["-m", "experiments.hardware_run", *(argv if argv is not None else sys.argv[1:])]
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
    return cli.EXIT_PASS if ok else cli.EXIT_FAIL


if __name__ == "__main__":
    raise SystemExit(main())
