"""The emulated devices of a hardware scenario, as processes: the robot controller and the scanners.

``robot`` serves ``hardware.robot_emulator.RobotEmulator`` (SSM1 over TCP)
for the scenario's robot interface and model. ``scanner`` serves
``hardware.scanner_emulator.ScannerEmulator`` (SICK CoLa-A over TCP) for the
scenario's LaserTracker scanners, speaking the protocol of the scenario's
scan device tag (``!ColaADevice`` or ``!Lms2xxDevice``, the LMS 291's binary
LMS2xx telegrams) in its configured unit. Both print one JSON line of
counters at the end and stop on SIGINT/SIGTERM or after --duration.

    python -m experiments.live.device_emulators robot --scenario loopback --port-file ports.json
    python -m experiments.live.device_emulators scanner --scenario loopback --port-file ports.json \\
        --epoch-file epoch.txt
"""

import json
import logging
import math
import os
import signal
import sys

import lcm

from experiments import cli
from hardware import DEFAULT_LCM_URL, auth, command_line
from hardware.emulation import EmulatedRobot, EmulatedScene
from hardware.robot_emulator import LOCALHOST, RobotEmulator, parse_di_schedule
from hardware.scanner_emulator import ScannerEmulator
from ssm_diagram.models import cell_solids, make_robot_plant, scenario_models
from systems.robot.kinematics import RobotKinematics

LOGGER = logging.getLogger("device-emulators")


def _stop_flag() -> list:
    stopping: list = []
    for signum in (signal.SIGINT, signal.SIGTERM):
        signal.signal(signum, lambda *_: stopping.append(True))
    return stopping


def run_robot(args, scenario) -> int:
    sender = args.sender_id or getattr(scenario.robot, "sender_id", "ssm")
    kinematics = RobotKinematics(make_robot_plant(scenario_models(scenario), scenario.robot.model))
    if args.no_auth:
        key = None
        LOGGER.warning("the robot accepts CMD frames WITHOUT authentication (--no-auth)")
    else:
        try:
            key = auth.load_key(args.key_file or scenario.robot.key_file)
        except auth.KeyFileError as error:
            raise command_line.UsageError(f"--key-file: {error}") from error
    robot = EmulatedRobot(
        scenario.interface, kinematics, sender_id=sender, deadman=args.deadman, key=key
    )
    emulator = RobotEmulator(
        robot,
        rate_hz=args.rate,
        port=args.port,
        di_schedule=parse_di_schedule(args.di_schedule),
        max_clients=args.max_clients,
        idle_timeout=args.idle_timeout,
    )
    if args.port_file:
        with open(args.port_file, "w") as f:
            json.dump({"robot": emulator.port}, f)
    LOGGER.info("robot listening on %s:%d", LOCALHOST, emulator.port)
    stopping = _stop_flag()
    emulator.run(args.duration, stop=lambda: bool(stopping))
    print(json.dumps({"robot_emulator": emulator.stats}), flush=True)
    return 0


def run_scanner(args, scenario) -> int:
    tracker = scenario.tracker
    names = args.scanner or list(tracker.scanners)
    unknown = [n for n in names if n not in tracker.scanners]
    if unknown:
        raise ValueError(f"unknown scanner(s) {unknown}; the scenario has {list(tracker.scanners)}")
    scanners = {name: tracker.scanners[name] for name in names}
    ports = {}
    for item in args.port:
        name, _, port = item.partition("=")
        ports[name] = int(port)
    scene = EmulatedScene(
        scenario.people,
        solids=cell_solids(scenario_models(scenario)),
        room=None if args.no_walls else (-4.0, 4.0, -4.0, 4.0),
    )
    ims = (args.ims_channel, lcm.LCM(args.lcm_url)) if args.ims_channel else None
    emulator = ScannerEmulator(
        scene,
        scanners,
        ports=ports,
        epoch=args.epoch,
        epoch_file=args.epoch_file,
        ims=ims,
        ims_rate=args.ims_rate,
        protocol=args.protocol,
        unit_mm=args.unit_mm,
    )
    if args.port_file:
        with open(args.port_file, "w") as f:
            json.dump({name: s.port for name, s in emulator.scanners.items()}, f)
    for name, s in emulator.scanners.items():
        LOGGER.info("scanner %s (%s) on %s:%d", name, args.protocol, LOCALHOST, s.port)
    stopping = _stop_flag()
    emulator.run(args.duration, stop=lambda: bool(stopping))
    print(
        json.dumps({"scanner_emulator": {n: s.stats for n, s in emulator.scanners.items()}}),
        flush=True,
    )
    return 0


def main(argv=None) -> int:
    parser = command_line.Parser(prog="device-emulators", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="device", required=True, parser_class=command_line.Parser)
    for name in ("robot", "scanner"):
        p = sub.add_parser(name, help=f"emulate the scenario's {name}")
        cli.add_scenario_arguments(p, "loopback", hardware=True)
        p.add_argument("--port-file", default=None, help="write {name: port} here")
        p.add_argument(
            "--duration",
            type=float,
            default=math.inf,
            help="seconds to run (inf: until SIGINT/SIGTERM)",
        )
    robot = sub.choices["robot"]
    robot.add_argument("--port", type=int, default=0, help="TCP port on 127.0.0.1 (0: any)")
    robot.add_argument("--rate", type=float, default=53.0, help="POS rate [Hz]")
    robot.add_argument("--deadman", type=float, default=0.25, help="[s]")
    robot.add_argument("--sender-id", default=None, help="accepted CMD sender (scenario's)")
    robot.add_argument(
        "--key-file",
        default=None,
        help="CMD frames must carry its MAC (default: the scenario's key file)",
    )
    robot.add_argument(
        "--no-auth", action="store_true", help="accept unsigned CMD frames from any local process"
    )
    robot.add_argument("--max-clients", type=int, default=4, help="TCP clients served at once")
    robot.add_argument("--idle-timeout", type=float, default=2.0, help="[s]")
    robot.add_argument(
        "--di-schedule",
        default=None,
        help="digital inputs over time, e.g. '5.0=01,6.0=00' (hex, 6 bits)",
    )
    scanner = sub.choices["scanner"]
    cli.add_list_argument(
        scanner,
        "--scanner",
        default=None,
        metavar="NAME",
        help="scanner names from the scenario's tracker (default: all of them)",
    )
    cli.add_list_argument(
        scanner,
        "--port",
        default=[],
        metavar="NAME=PORT",
        help="a scanner's port on 127.0.0.1 (default: any free port)",
    )
    scanner.add_argument(
        "--protocol",
        choices=("cola_a", "lms2xx"),
        default=None,
        help="wire protocol (default: the scenario's scan source)",
    )
    scanner.add_argument("--epoch", type=float, default=None, help="scene epoch (Unix time)")
    scanner.add_argument("--epoch-file", default=None, help="file that will hold the epoch")
    scanner.add_argument("--no-walls", action="store_true", help="no room walls")
    scanner.add_argument("--ims-channel", default=None, help="publish true people here")
    scanner.add_argument(
        "--ims-rate", type=float, default=100.0, help="rate of the true people [Hz]"
    )
    scanner.add_argument(
        "--lcm-url",
        default=os.environ.get("LCM_DEFAULT_URL", DEFAULT_LCM_URL),
        help="LCM URL of the true people's channel",
    )
    return command_line.main_of(parser, _main, argv)


def _main(args) -> int:
    scenario = cli.scenario_arg(args.scenario, args.overrides)
    logging.basicConfig(level=logging.INFO, format="%(name)s %(levelname)s %(message)s")
    try:
        if args.device == "robot":
            return run_robot(args, scenario)
        device = getattr(getattr(scenario.tracker, "scans", None), "device", None)
        if args.protocol is None:
            args.protocol = device.protocol if device is not None else "cola_a"
        args.unit_mm = (
            device.unit_mm if device is not None and device.protocol == args.protocol else None
        )
        return run_scanner(args, scenario)
    except (OSError, ValueError, KeyError) as error:
        raise command_line.UsageError(str(error)) from error


if __name__ == "__main__":
    sys.exit(main())
