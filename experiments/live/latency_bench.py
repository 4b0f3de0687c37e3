"""Latency of the LCM hardware pipeline: scan telegram in → robot command out.

The benchmark process plays the devices: two SICK scanners (CoLa-A over TCP,
scans of the empty cell from ``hardware.emulation.EmulatedScene``) and the
robot controller (SSM1 over TCP, ``EmulatedRobot``). Between them run the
real ``hardware.scanner_bridge``, ``experiments.live.hardware`` (``ssm-hardware``)
and ``hardware.robot_bridge`` processes on one LCM bus, with the scenario's
authentication (HMAC-SHA256: the commands with ``robot.key_file``, the
robot reports with ``robot.status_key_file`` and the scans with
``tracker.scans.key_file``; ``authenticate: false`` per device turns it
off, e.g. ``--set '{tracker: !LaserTracker {scans: !LcmScans {authenticate:
false}}}'`` to measure unsigned sensing). A sample:

1. wait until the robot bridge sends RESUME;
2. at scanner a's next scan slot, send a telegram in which a person stands
   at ``PERSON_XY`` (1.85 m from the TCP: inside S, outside the tracker's
   protected region), and note the time just before the write;
3. note the time the robot bridge's CMD STOP arrives; the difference is the
   latency (both times are this process's monotonic clock);
4. send empty scans until the track is dropped and RESUME arrives, then wait
   a random fraction of a scan period (so that samples fall at every phase
   of the SSM's periodic ticks).

``mode="fault"`` uses a telegram with the device-error status instead (the
bridge publishes an invalid scan, the tracker turns unhealthy). The scenario
(hardware/scenarios/latency_bench.yaml) ticks the tracker and the controller
every 5 ms and confirms a track on its first hit, so each sample takes well
under a second. Nothing asserts on the figures: measure_latency() returns
them.

Multi-process LCM runs in a private network namespace (hardware.netns),
the bench and its processes ``--priority`` nice levels above the caller
where permitted (``priority`` in the figures says whether they were), as
the real-time part of a cell.

    python -m experiments.live.latency_bench --samples 200 --out results/latency.json
"""

import json
import math
import os
from pathlib import Path
import random
import selectors
import signal
import socket
import subprocess
import sys
import tempfile
import time

import numpy as np

from experiments import cli
from experiments.live.processes import RealTimePriority, signal_group
from experiments.live.run import joint_limit_args, robot_bridge_auth_args, scanner_bridge_args
from hardware import DEFAULT_LCM_URL, cola_a, command_line, netns, robot_protocol
from hardware.emulation import EmulatedRobot, EmulatedScene
from ssm_diagram.lcm_devices import command_key
from ssm_diagram.models import cell_solids, make_robot_plant, scenario_models
from ssm_diagram.scenario import load_scenario
from systems.formats import Command, StopReason
from systems.robot.kinematics import RobotKinematics
from systems.world.laser_scanner_params import beam_angles
from systems.world.people import PersonConfig

PERSON_XY = (0.0, 2.5)


class _Scanner:
    def __init__(self, name, params, empty, person):
        self.name = name
        self.params = params
        self.server = socket.create_server(("127.0.0.1", 0))
        self.port = self.server.getsockname()[1]
        self.client = None
        self.stream = cola_a.TelegramStream()
        self.streaming = False
        self.counter = 0
        self.ranges = {"empty": empty, "person": person}
        self.next_scan = 0.0


class Bench:
    """The benchmark's devices and its sample loop (one thread, one selector)."""

    def __init__(self, scenario, *, mode: str = "person", seed: int = 0):

        if mode not in ("person", "fault"):
            raise ValueError("mode is 'person' or 'fault'")
        self.mode = mode
        self.rng = random.Random(seed)
        self.start = time.monotonic()
        solids = cell_solids(scenario_models(scenario))
        empty_scene = EmulatedScene([], solids=solids)
        person_scene = EmulatedScene(
            [PersonConfig(id=1, waypoints=[list(PERSON_XY)], speeds=[], dwells=[])], solids=solids
        )
        self.scanners = {}
        for name, params in scenario.tracker.scanners.items():
            self.scanners[name] = _Scanner(
                name, params, empty_scene.scan(params, 0.0, 0), person_scene.scan(params, 0.0, 0)
            )
        kinematics = RobotKinematics(
            make_robot_plant(scenario_models(scenario), scenario.robot.model)
        )
        self.robot = EmulatedRobot(
            scenario.interface,
            kinematics,
            sender_id=scenario.robot.sender_id,
            key=command_key(scenario.robot),
        )
        self.robot_server = socket.create_server(("127.0.0.1", 0))
        self.robot_port = self.robot_server.getsockname()[1]
        self.robot_client = None
        self.parser = robot_protocol.FrameParser()
        self.next_report = 0.0
        self.commands: list[tuple[float, int, int]] = []
        self.selector = selectors.DefaultSelector()
        for scanner in self.scanners.values():
            scanner.server.setblocking(False)
            self.selector.register(scanner.server, selectors.EVENT_READ, ("accept", scanner))
        self.robot_server.setblocking(False)
        self.selector.register(self.robot_server, selectors.EVENT_READ, ("accept", None))

    def now(self) -> float:
        return time.monotonic() - self.start

    def _telegram(self, scanner, kind: str) -> bytes:

        params = scanner.params
        ranges = scanner.ranges["person" if kind == "person" else "empty"]
        telegram = cola_a.scan_from_ranges(
            ranges,
            angle_min=float(beam_angles(params)[0]),
            angle_increment=math.radians(params.resolution_deg),
            scan_counter=scanner.counter,
            time_since_startup_us=round(self.now() * 1e6),
            scan_frequency_hz=params.rate_hz,
            device_error=kind == "fault",
        )
        scanner.counter += 1
        return cola_a.encode_scan(telegram)

    def _on_ready(self, key) -> None:
        what, scanner = key.data
        if what == "accept":
            server = scanner.server if scanner is not None else self.robot_server
            client, _ = server.accept()
            client.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            client.setblocking(False)
            if scanner is not None:
                scanner.client = client
                self.selector.register(client, selectors.EVENT_READ, ("scanner", scanner))
            else:
                self.robot_client = client
                self.robot.gate.reset()
                client.sendall(robot_protocol.encode(self.robot.open_session(None, self.now())))
                self.selector.register(client, selectors.EVENT_READ, ("robot", None))
            return
        sock = key.fileobj
        try:
            data = sock.recv(65536)
        except (BlockingIOError, InterruptedError):
            return
        if not data:
            raise RuntimeError(f"{what} bridge disconnected")
        if what == "scanner":
            for item in scanner.stream.feed(data):
                if isinstance(item, cola_a.Telegram) and item.command_type == "sEN":
                    scanner.streaming = item.arguments[:1] == ("1",)
                    sock.sendall(cola_a.answer_continuous(scanner.streaming))
            return
        received = time.monotonic()
        for message in self.parser.feed(data):
            if isinstance(message, robot_protocol.RobotCommand):
                self.commands.append((received, int(message.command), int(message.reason)))
                ack = self.robot.receive(message, self.now())
                sock.sendall(robot_protocol.encode(ack))

    def spin(self, until: float, *, trigger: str | None = None) -> float | None:
        """Runs the devices until monotonic `until`; sends one trigger telegram on
        scanner a's first slot if asked, returning the monotonic time of its write."""
        sent = None
        while time.monotonic() < until:
            now = self.now()
            if now >= self.next_report:
                self.robot.step(now)
                if self.robot_client is not None:
                    self.robot_client.sendall(robot_protocol.encode(self.robot.report(now)))
                self.next_report = max(self.next_report + 1 / 53.0, now)
            for name, scanner in self.scanners.items():
                if now >= scanner.next_scan:
                    kind = "empty"
                    if trigger is not None and name == "a" and sent is None:
                        kind = trigger
                    if scanner.client is not None and scanner.streaming:
                        data = self._telegram(scanner, kind)
                        stamp = time.monotonic()
                        scanner.client.sendall(data)
                        if kind != "empty":
                            sent = stamp
                    scanner.next_scan = max(scanner.next_scan + 1 / scanner.params.rate_hz, now)
            duties = [s.next_scan for s in self.scanners.values()] + [self.next_report]
            timeout = max(0.0, min(min(duties) - self.now(), until - time.monotonic(), 0.01))
            for key, _ in self.selector.select(timeout):
                self._on_ready(key)
            if trigger is not None and sent is not None:
                return sent
        return sent

    def wait_command(self, command: int, after: float, timeout: float) -> float | None:
        """Monotonic time of the first CMD `command` received after `after`."""
        deadline = time.monotonic() + timeout
        while True:
            for received, value, _ in self.commands:
                if received >= after and value == command:
                    return received
            if time.monotonic() >= deadline:
                return None
            self.spin(min(deadline, time.monotonic() + 0.005))


def _summary(latencies: list[float], timeouts: int, mode: str, config: dict) -> dict:
    ms = np.array(latencies) * 1e3
    figures = {"samples": int(ms.size), "timeouts": timeouts, "mode": mode, **config}
    if ms.size:
        figures.update(
            {
                "median_ms": float(np.median(ms)),
                "p99_ms": float(np.percentile(ms, 99)),
                "p90_ms": float(np.percentile(ms, 90)),
                "min_ms": float(ms.min()),
                "max_ms": float(ms.max()),
                "mean_ms": float(ms.mean()),
            }
        )
    return figures


def _run_inside(
    samples: int,
    mode: str,
    scenario_name: str,
    overrides: str | None,
    lcm_url: str,
    log_dir: Path,
    startup_timeout: float,
    stop_timeout: float = 1.0,
    priority: int = 10,
) -> dict:
    scenario = load_scenario(scenario_name, overrides)
    bridge_auth = robot_bridge_auth_args(scenario.robot)
    bench = Bench(scenario, mode=mode)
    env = netns.child_environment(lcm_url)
    py = [sys.executable, "-m"]
    common = ["--scenario", scenario_name, *(["--set", overrides] if overrides else [])]
    params = next(iter(scenario.tracker.scanners.values()))
    if scenario.tracker.scans.device.protocol != "cola_a":
        raise ValueError("the latency bench plays CoLa-A scanners")
    scanners = [
        arg for n, s in bench.scanners.items() for arg in ("--scanner", f"{n}=127.0.0.1:{s.port}")
    ]
    argvs = {
        "scanner_bridge": [
            *py,
            "hardware.scanner_bridge",
            "--lcm-url",
            lcm_url,
            *scanner_bridge_args(scenario),
            *scanners,
        ],
        "robot_bridge": [
            *py,
            "hardware.robot_bridge",
            "--lcm-url",
            lcm_url,
            "--robot",
            f"127.0.0.1:{bench.robot_port}",
            "--sender-id",
            scenario.robot.sender_id,
            *bridge_auth,
            *joint_limit_args(scenario),
        ],
        "ssm_hardware": [*py, "experiments.live.hardware", *common],
    }
    children = {}
    # The devices (this process) and the pipeline's processes run at a raised
    # priority where permitted (experiments.live.processes.RealTimePriority).
    boost = RealTimePriority(priority)
    boost.raise_priority()
    try:
        for name, argv in argvs.items():
            out = open(log_dir / f"{name}.log", "w")  # noqa: SIM115 - closed with the process
            children[name] = (
                subprocess.Popen(
                    argv, stdout=out, stderr=subprocess.STDOUT, env=env, start_new_session=True
                ),
                out,
            )
        ready = bench.wait_command(int(Command.RESUME), 0.0, startup_timeout)
        if ready is None:
            raise TimeoutError(f"no RESUME within {startup_timeout} s; logs in {log_dir}")
        stop_code = int(Command.STOP)
        latencies, timeouts = [], 0
        bench.spin(time.monotonic() + 0.3)
        for _ in range(samples):
            for name, (process, _) in children.items():
                if process.poll() is not None:
                    raise RuntimeError(f"{name} exited with {process.returncode}")
            sent = bench.spin(time.monotonic() + 1.0, trigger=mode)
            if sent is None:
                raise RuntimeError("the scanner bridge is not streaming")
            received = bench.wait_command(stop_code, sent, stop_timeout)
            if received is None:
                timeouts += 1
            else:
                latencies.append(received - sent)
            if (
                bench.wait_command(int(Command.RESUME), time.monotonic(), max(3.0, stop_timeout))
                is None
            ):
                last = [(Command(c).name, StopReason(r).name) for _, c, r in bench.commands[-3:]]
                raise TimeoutError(f"the SSM did not resume after a sample (last CMD {last})")
            period = 1.0 / params.rate_hz
            bench.spin(time.monotonic() + period * (1.0 + bench.rng.random()))
    finally:
        for process, _ in children.values():
            signal_group(process, signal.SIGTERM)
        for process, out in children.values():
            try:
                process.wait(10.0)
            except subprocess.TimeoutExpired:
                signal_group(process, signal.SIGKILL)
                process.wait(5.0)
            out.close()
        boost.restore()
    config = {
        "scenario": scenario_name,
        "authenticated": scenario.robot.authenticate,
        "signed_scans": scenario.tracker.scans.authenticate,
        "tracker_tick_s": scenario.tracker.tracker.scan_period,
        "controller_period_s": scenario.ssm.period,
        "receiver_poll_s": scenario.tracker.scans.poll_period,
        "priority": boost.summary(),
    }
    return _summary(latencies, timeouts, mode, config)


def measure_latency(
    samples: int = 50,
    *,
    mode: str = "person",
    scenario: str = "latency_bench",
    overrides: str | None = None,
    lcm_url: str = DEFAULT_LCM_URL,
    startup_timeout: float = 60.0,
    log_dir: str | None = None,
    stop_timeout: float = 1.0,
    priority: int = 10,
) -> dict:
    """Median and p99 (ms) from scan telegram into the scanner bridge to CMD out of the robot bridge.

    Runs inside a private network namespace (re-running itself there with
    ``unshare -n`` if needed). Returns a dict of figures; raises if the
    pipeline never starts. A trigger whose STOP takes longer than
    stop_timeout counts as a timeout.
    """
    log_dir = Path(log_dir or tempfile.mkdtemp(prefix="latency_bench_"))
    log_dir.mkdir(parents=True, exist_ok=True)
    if netns.in_private_netns():
        return _run_inside(
            samples,
            mode,
            scenario,
            overrides,
            lcm_url,
            log_dir,
            startup_timeout,
            stop_timeout,
            priority,
        )
    ok, why = netns.unshare_available()
    if not ok:
        raise RuntimeError(f"cannot enter a private network namespace: {why}")
    result = log_dir / "result.json"
    argv = [
        "-m",
        "experiments.live.latency_bench",
        "--samples",
        str(samples),
        "--mode",
        mode,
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
        "--stop-timeout",
        str(stop_timeout),
        "--priority",
        str(priority),
    ]
    if overrides:
        argv += ["--set", overrides]
    code = netns.reexec_in_private_netns(argv)
    if code != 0 or not result.exists():
        raise RuntimeError(f"latency bench failed ({code}); logs in {log_dir}")
    return json.loads(result.read_text())


def main(argv=None) -> int:
    parser = command_line.Parser(
        prog="python -m experiments.live.latency_bench",
        description=__doc__.splitlines()[0],
    )
    parser.add_argument("--samples", type=int, default=100, help="triggers measured")
    parser.add_argument(
        "--mode",
        choices=("person", "fault"),
        default="person",
        help="trigger: a person stepping in, or a scanner fault",
    )
    cli.add_scenario_arguments(parser, "latency_bench", hardware=True)
    parser.add_argument("--lcm-url", default=DEFAULT_LCM_URL, help="LCM URL (keep ttl=0)")
    parser.add_argument("--out", type=Path, default=None, help="write the figures (JSON) here")
    parser.add_argument("--log-dir", default=None, help="the processes' logs (default: a temp dir)")
    parser.add_argument(
        "--startup-timeout",
        type=float,
        default=60.0,
        help="seconds to wait for every process to come up",
    )
    parser.add_argument(
        "--stop-timeout",
        type=float,
        default=1.0,
        help="a STOP later than this after its trigger is a timeout [s]",
    )
    parser.add_argument(
        "--priority",
        type=int,
        default=10,
        help="nice levels above this process's for the devices and the pipeline (0: none)",
    )
    return command_line.main_of(parser, _main, argv)


def _main(args) -> int:
    if "ttl=0" not in args.lcm_url and args.lcm_url.startswith("udpm"):
        raise command_line.UsageError("--lcm-url: must keep ttl=0")
    if not 0 <= args.priority <= 39:
        raise command_line.UsageError(f"--priority: must be in [0, 39], not {args.priority}")
    if args.samples < 1:
        raise command_line.UsageError(f"--samples: must be >= 1, not {args.samples}")
    cli.scenario_arg(args.scenario, args.overrides)  # refused before any process starts
    figures = measure_latency(
        args.samples,
        mode=args.mode,
        scenario=args.scenario,
        overrides=args.overrides,
        lcm_url=args.lcm_url,
        startup_timeout=args.startup_timeout,
        log_dir=args.log_dir,
        stop_timeout=args.stop_timeout,
        priority=args.priority,
    )
    text = json.dumps(figures, indent=2)
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(text + "\n")
    if not os.environ.get(netns.MARKER):
        print(text)
    return command_line.EXIT_PASS


if __name__ == "__main__":
    raise SystemExit(main())
