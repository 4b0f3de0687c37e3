"""Forged sensing, end to end over LCM: a local process tries to release the robot.

The run's real processes, on udpm LCM in a private network namespace: the robot
emulator and the robot bridge, scanner b's emulator and the scanner bridge (for
scanner b only), and ``ssm-hardware``. Scanner a is not running, so the SSM side
must keep the robot stopped (its tracker cannot vouch for the cell). This process
is the attacker, a local process without the keys, on the same bus:

* scanner a: a scan of the empty room every scan period, in sequence;
* scanner b: as soon as it has seen real scan n, the empty room as scan n + 1,
  so that it arrives before the real one (the forged-ahead sequence);
* the robot: as soon as it has seen real report n, its copy as report n + 1
  (the real stream displaced: had the copies been accepted, the real reports
  would have been refused as replays, and any position could have followed).

Half of the forgeries are unsigned, half signed with a key of the attacker's own.
Had the SSM side accepted them, it would see a healthy tracker in an empty room
and release the robot. The attack goes on until ``forgeries`` of each kind were
published while the SSM side was running; then every process is stopped (by
process id) and their counters collected. The figures: forgeries per stream,
what the SSM's receivers accepted, refused and lost, the SSM's commands (any
RESUME), and the real robot reports (paused, rail motion).

    python -m experiments.live.forged_sensing --forgeries 200 --out results/forged_sensing.json
"""

import collections
import hashlib
import json
import math
import os
from pathlib import Path
import sys
import tempfile
import time

import lcm
import numpy as np

from experiments import cli
from experiments.live.processes import Processes, _wait_for_file
from experiments.live.run import command_auth_args, robot_bridge_auth_args, scanner_bridge_args
from hardware import DEFAULT_LCM_URL, auth, codecs, command_line, netns
from hardware.emulation import EmulatedScene
from hardware.lcmtypes.generated import ssm_lcm
from ssm_diagram.lcm_devices import scan_metadata
from ssm_diagram.models import cell_solids, scenario_models
from ssm_diagram.scenario import load_scenario
from systems import formats
from systems.formats import Command, StopReason

ATTACKER_KEY = bytes(range(200, 232))  # a key of the attacker's own (not the publisher's)
REAL_SCANNER = "b"
MISSING_SCANNER = "a"


class Attacker:
    """The forging process: subscribes to the real streams and publishes ahead of them."""

    def __init__(self, bus, scenario):
        self.bus = bus
        self.scenario = scenario
        robot = scenario.robot
        tracker = scenario.tracker
        self.scene = EmulatedScene([], solids=cell_solids(scenario_models(scenario)))
        self.params = {name: tracker.scanners[name] for name in tracker.scanners}
        self.channels = {name: tracker.scans.channel(name) for name in tracker.scanners}
        self.metadata = {
            name: scan_metadata(name, p, tracker.scans) for name, p in self.params.items()
        }
        self.sent_digests: collections.deque = collections.deque(maxlen=4096)
        self.forged = collections.Counter()  # published while the SSM side runs
        self._published = collections.Counter()
        self.ssm_commands = collections.Counter()
        self.ssm_up = False
        self.counting = False
        self.real_reports: list[ssm_lcm.robot_status_t] = []
        self.real_scans = 0
        self._a_sequence = 0
        bus.subscribe(robot.status_channel, self._on_status)
        bus.subscribe(self.channels[REAL_SCANNER], self._on_scan)
        bus.subscribe(robot.command_channel, self._on_command)

    def _mine(self, data: bytes) -> bool:
        return hashlib.sha256(data).digest() in self.sent_digests

    def _publish(self, kind: str, channel: str, msg) -> None:
        # Alternately unsigned and signed with the attacker's own key.
        key = ATTACKER_KEY if self._published[kind] % 2 else None
        self._published[kind] += 1
        data = auth.sign(key, msg).encode()
        self.sent_digests.append(hashlib.sha256(data).digest())
        self.bus.publish(channel, data)
        if self.counting:
            self.forged[kind] += 1

    def _empty_room(self, name: str, sequence: int, utime: int):
        ranges = self.scene.scan(self.params[name], 0.0, sequence)
        return codecs.scan_vector_to_msg(
            formats.pack_scan(utime / 1e6, True, ranges),
            self.metadata[name],
            sequence=sequence,
            clock_offset=0.0,
        )

    def _on_status(self, channel, data) -> None:
        if self._mine(data):
            return
        try:
            real = ssm_lcm.robot_status_t.decode(data)
        except Exception:  # noqa: BLE001 - not ours to judge
            return
        if self.counting:
            self.real_reports.append(real)
        forged = ssm_lcm.robot_status_t.decode(data)
        forged.sequence = real.sequence + 1
        forged.utime = time.time_ns() // 1000
        self._publish("robot_status", channel, forged)

    def _on_scan(self, channel, data) -> None:
        if self._mine(data):
            return
        try:
            real = ssm_lcm.laser_scan_t.decode(data)
        except Exception:  # noqa: BLE001
            return
        self.real_scans += 1
        forged = self._empty_room(REAL_SCANNER, real.sequence + 1, time.time_ns() // 1000)
        self._publish(f"scan_{REAL_SCANNER}", channel, forged)

    def _on_command(self, _channel, data) -> None:
        try:
            msg = ssm_lcm.ssm_command_t.decode(data)
        except Exception:  # noqa: BLE001
            return
        if msg.sender_id != self.scenario.robot.sender_id:
            return
        self.ssm_up = True
        if self.counting:
            self.ssm_commands[(Command(msg.command).name, StopReason(msg.reason).name)] += 1

    def forge_missing_scanner(self) -> None:
        """One scan of the empty room for the scanner that is not running."""
        name = MISSING_SCANNER
        msg = self._empty_room(name, self._a_sequence, time.time_ns() // 1000)
        self._a_sequence += 1
        self._publish(f"scan_{name}", self.channels[name], msg)


def _receiver_figures(counters: dict) -> dict:
    ssm = counters.get("ssm_hardware", {}).get("ssm_hardware", {})
    keep = ("accepted", "unauthenticated", "lost", "replayed", "lossy", "stale")
    return {
        name: {field: ssm[name][field] for field in keep}
        for name in ("robot_status_receiver", "scan_receiver_a", "scan_receiver_b")
        if name in ssm
    }


def _run_inside(
    forgeries: int,
    scenario_name: str,
    overrides: str | None,
    lcm_url: str,
    log_dir: Path,
    startup_timeout: float,
) -> dict:
    scenario = load_scenario(scenario_name, overrides)
    if not (scenario.robot.authenticate and scenario.tracker.scans.authenticate):
        raise ValueError("the attack is on authenticated sensing: authenticate must be true")
    for name in (REAL_SCANNER, MISSING_SCANNER):
        if name not in scenario.tracker.scanners:
            raise ValueError(f"the scenario has no scanner {name!r}")
    emulator_auth = command_auth_args(scenario.robot)
    bridge_auth = robot_bridge_auth_args(scenario.robot)
    common = ["--scenario", scenario_name, *(["--set", overrides] if overrides else [])]
    py = [sys.executable, "-m"]
    processes = Processes(log_dir, netns.child_environment(lcm_url))
    bus = lcm.LCM(lcm_url)
    attacker = Attacker(bus, scenario)
    robot = scenario.robot
    period = 1.0 / scenario.tracker.scanners[MISSING_SCANNER].rate_hz
    try:
        ports_robot, ports_scanner = log_dir / "ports_robot.json", log_dir / "ports_scanner.json"
        for stale in (ports_robot, ports_scanner):
            stale.unlink(missing_ok=True)
        processes.start(
            "robot_emulator",
            [
                *py,
                "experiments.live.device_emulators",
                "robot",
                *common,
                *emulator_auth,
                "--port-file",
                str(ports_robot),
            ],
        )
        processes.start(
            "scanner_emulator",
            [
                *py,
                "experiments.live.device_emulators",
                "scanner",
                *common,
                "--scanner",
                REAL_SCANNER,
                "--port-file",
                str(ports_scanner),
            ],
        )
        robot_port = _wait_for_file(ports_robot, processes, startup_timeout)["robot"]
        scanner_port = _wait_for_file(ports_scanner, processes, startup_timeout)[REAL_SCANNER]
        processes.start(
            "robot_bridge",
            [
                *py,
                "hardware.robot_bridge",
                "--robot",
                f"127.0.0.1:{robot_port}",
                "--lcm-url",
                lcm_url,
                "--status-channel",
                robot.status_channel,
                "--command-channel",
                robot.command_channel,
                "--sender-id",
                robot.sender_id,
                *bridge_auth,
            ],
        )
        processes.start(
            "scanner_bridge",
            [
                *py,
                "hardware.scanner_bridge",
                "--scanner",
                f"{REAL_SCANNER}=127.0.0.1:{scanner_port}",
                "--lcm-url",
                lcm_url,
                *scanner_bridge_args(scenario),
            ],
        )
        processes.start("ssm_hardware", [*py, "experiments.live.hardware", *common])
        deadline = time.monotonic() + startup_timeout
        next_scan = time.monotonic()
        while True:
            processes.check()
            now = time.monotonic()
            if now >= next_scan:
                attacker.forge_missing_scanner()
                next_scan = max(next_scan + period, now)
            bus.handle_timeout(max(1, round(1e3 * (next_scan - time.monotonic()))))
            if attacker.ssm_up and not attacker.counting:
                attacker.counting = True  # the SSM side runs: the attack counts from now
                deadline = time.monotonic() + startup_timeout
            kinds = ("robot_status", f"scan_{REAL_SCANNER}", f"scan_{MISSING_SCANNER}")
            if attacker.counting and min(attacker.forged[k] for k in kinds) >= forgeries:
                break
            if time.monotonic() > deadline:
                raise TimeoutError(
                    f"the attack did not complete within {startup_timeout} s "
                    f"(SSM side up: {attacker.ssm_up}, forged {dict(attacker.forged)}); "
                    f"logs in {log_dir}"
                )
    finally:
        counters = processes.stop_all()
    reports = attacker.real_reports
    rails = np.array([r.joint_position[0] for r in reports]) if reports else np.zeros(0)
    speeds = [abs(r.joint_velocity[0]) for r in reports if r.num_joint_velocities]
    return {
        "scenario": scenario_name,
        "forged": dict(attacker.forged),
        "ssm_commands": {f"{c} ({r})": n for (c, r), n in attacker.ssm_commands.items()},
        "ssm_resumes": sum(n for (c, _), n in attacker.ssm_commands.items() if c != "STOP"),
        "robot_reports": len(reports),
        "robot_paused_in_every_report": bool(reports) and all(r.paused for r in reports),
        "rail_span_m": float(rails.max() - rails.min()) if rails.size else math.nan,
        "max_rail_speed_m_s": float(max(speeds, default=0.0)),
        "real_scans_b": attacker.real_scans,
        "receivers": _receiver_figures(counters),
        "robot_bridge": counters.get("robot_bridge", {}).get("robot_bridge", {}),
        "scanner_bridge": counters.get("scanner_bridge", {}).get("scanner_bridge", {}),
    }


def measure_forgery(
    forgeries: int = 100,
    *,
    scenario: str = "loopback",
    overrides: str | None = None,
    lcm_url: str = DEFAULT_LCM_URL,
    startup_timeout: float = 60.0,
    log_dir: str | None = None,
) -> dict:
    """The attack's figures (see the module doc). Runs inside a private network namespace
    (re-running itself there with ``unshare -n`` if needed); raises if the run fails."""
    log_dir = Path(log_dir or tempfile.mkdtemp(prefix="forged_sensing_"))
    log_dir.mkdir(parents=True, exist_ok=True)
    if netns.in_private_netns():
        return _run_inside(forgeries, scenario, overrides, lcm_url, log_dir, startup_timeout)
    ok, why = netns.unshare_available()
    if not ok:
        raise RuntimeError(f"cannot enter a private network namespace: {why}")
    result = log_dir / "result.json"
    argv = [
        "-m",
        "experiments.live.forged_sensing",
        "--forgeries",
        str(forgeries),
        "--scenario",
        scenario,
        "--lcm-url",
        lcm_url,
        "--out",
        str(result),
        "--log-dir",
        str(log_dir),
        "--startup-timeout",
        str(startup_timeout),
    ]
    if overrides:
        argv += ["--set", overrides]
    code = netns.reexec_in_private_netns(argv)
    if code != 0 or not result.exists():
        raise RuntimeError(f"the forged-sensing run failed ({code}); logs in {log_dir}")
    return json.loads(result.read_text())


def main(argv=None) -> int:
    parser = command_line.Parser(
        prog="python -m experiments.live.forged_sensing", description=__doc__.splitlines()[0]
    )
    parser.add_argument(
        "--forgeries", type=int, default=100, help="forgeries of each kind while the SSM runs"
    )
    cli.add_scenario_arguments(parser, "loopback", hardware=True)
    parser.add_argument("--lcm-url", default=DEFAULT_LCM_URL, help="LCM URL (keep ttl=0)")
    parser.add_argument("--out", type=Path, default=None, help="write the figures (JSON) here")
    parser.add_argument("--log-dir", default=None, help="the processes' logs (default: a temp dir)")
    parser.add_argument(
        "--startup-timeout",
        type=float,
        default=60.0,
        help="seconds to wait for the processes, and then for the attack",
    )
    return command_line.main_of(parser, _main, argv)


def _main(args) -> int:
    if "ttl=0" not in args.lcm_url and args.lcm_url.startswith("udpm"):
        raise command_line.UsageError("--lcm-url: must keep ttl=0")
    if args.forgeries < 1:
        raise command_line.UsageError(f"--forgeries: must be >= 1, not {args.forgeries}")
    cli.scenario_arg(args.scenario, args.overrides)  # refused before any process starts
    try:
        figures = measure_forgery(
            args.forgeries,
            scenario=args.scenario,
            overrides=args.overrides,
            lcm_url=args.lcm_url,
            startup_timeout=args.startup_timeout,
            log_dir=args.log_dir,
        )
    except ValueError as error:
        raise command_line.UsageError(str(error)) from error
    text = json.dumps(figures, indent=2)
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(text + "\n")
    if not os.environ.get(netns.MARKER):
        print(text)
    return command_line.EXIT_PASS


if __name__ == "__main__":
    raise SystemExit(main())
