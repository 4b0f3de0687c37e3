"""Calibration experiments for the laser tracker (NISTIR 7851 §3).

The report calibrated by hand on a display: the operator dragged one
scanner's view of an object over the other's, then aligned a 10 cm tube held
by the robot at three widely spaced positions with the robot's reported TCP.
These are the same two steps as experiments a user runs:

(a) ``scanners``: scanner-to-scanner registration X_AB (the pose of scanner B
    in scanner A's frame) from background scans of a static scene seen by
    both, by a coarse global search plus ICP, then refined on the centres of
    calibration poles (thin round targets of known radius placed in the
    overlap). Pole centres fitted with a known radius are the same physical
    point from both sides; the surfaces of the columns and conveyor legs are
    not (each scanner sees different faces), so without poles the result is
    only as good as ICP on those faces (a few cm).
(b) ``robot``: tracker-to-robot registration X_RT from pairs (tube centre
    measured by the tracker in its frame T, robot-reported TCP XY in R) at
    >= 3 widely spaced, non-collinear positions, by least squares.

Frames: A, B the scanner frames; T the tracker frame, anchored to scanner a's
configured mount (X_TA := the configured X_WA, so T = W if a is mounted as
configured); R the robot frame. Results go out as YAML in the scenario
config format (the LaserTracker's ``registration.<name>`` = X_TS and
``tracker_to_robot`` = X_RT, {x, y, yaw} in m and rad) plus a JSON report.

``main`` runs both on a built-in synthetic cell simulated by
systems.world.laser_scanner with a known truth, or with ``--scenario`` in that
scenario's own cell: its scanners, each standing a few cm and mrad off its
configured mount, seeing the cell's solids; every scanner is registered to the
first.
"""

import json
import math
import pathlib

from experiments import cli
from experiments.calibration.cell import (
    run_synthetic_robot,
    run_synthetic_scanners,
    scenario_calibration_cell,
)
from experiments.calibration.robot import (
    calibration_yaml,
)
from experiments.calibration.scanners import (
    pose_dict,
)
from hardware import command_line
from ssm_diagram.scenario import load_scenario
from ssm_diagram.scenario_devices import LaserTracker
from systems.geometry2d import Pose2d, wrap_angle


def _write(out: pathlib.Path | None, stem: str, yaml_text: str, report: dict):
    if out is None:
        return
    out.mkdir(parents=True, exist_ok=True)
    (out / f"{stem}.yaml").write_text(yaml_text)
    (out / f"{stem}.json").write_text(json.dumps(report, indent=2) + "\n")


def _fmt(X: Pose2d) -> str:
    return f"x={X.x:+.4f} m  y={X.y:+.4f} m  yaw={math.degrees(wrap_angle(X.yaw)):+.3f} deg"


def build_parser() -> command_line.Parser:
    parser = command_line.Parser(prog="ssm-calibrate", description=__doc__.split("\n\n")[0])
    sub = parser.add_subparsers(
        dest="command", required=True, metavar="{scanners,robot}", parser_class=command_line.Parser
    )
    scan_cmd = sub.add_parser(
        "scanners",
        help="register scanner b to scanner a (synthetic)",
        description="scanner-to-scanner registration by ICP on the "
        "background (plus calibration poles), on synthetic scans",
    )
    scan_cmd.add_argument("--frames", type=int, default=50, help="background scans averaged")
    scan_cmd.add_argument("--noise", type=float, default=0.01, help="range noise sigma (m)")
    scan_cmd.add_argument("--no-targets", action="store_true", help="no calibration poles")
    scan_cmd.add_argument(
        "--init-error-m", type=float, default=0.3, help="translation error of the initial guess (m)"
    )
    scan_cmd.add_argument(
        "--init-error-deg", type=float, default=10.0, help="yaw error of the initial guess (deg)"
    )
    robot_cmd = sub.add_parser(
        "robot",
        help="tracker-to-robot tube calibration (synthetic)",
        description="tracker-to-robot registration from the 10 cm tube "
        "at >= 3 positions, on synthetic scans",
    )
    robot_cmd.add_argument("--frames", type=int, default=20, help="scans per tube position")
    robot_cmd.add_argument("--noise", type=float, default=0.01, help="range noise sigma (m)")
    robot_cmd.add_argument("--robot-noise", type=float, default=0.0005, help="TCP noise (m)")
    for cmd in (scan_cmd, robot_cmd):
        cmd.add_argument("--seed", type=int, default=0, help="random seed of the synthetic scans")
        cmd.add_argument(
            "--scenario",
            default=None,
            metavar="NAME|FILE",
            help="calibrate the scanners of this scenario's laser tracker in its own cell "
            "(default: the built-in synthetic cell)",
        )
        cli.add_list_scenarios(cmd)
        cmd.add_argument(
            "--out",
            type=pathlib.Path,
            default=None,
            help="directory for <name>.yaml and <name>.json (default: print only)",
        )
    return parser


def main(argv=None) -> int:
    return command_line.main_of(build_parser(), _main, argv)


def _main(args) -> int:
    if args.frames < 1:
        raise command_line.UsageError(f"--frames: must be >= 1, not {args.frames}")
    for name in ("noise", "robot_noise"):
        value = getattr(args, name, 0.0)
        if not (value >= 0 and math.isfinite(value)):
            raise command_line.UsageError(
                f"--{name.replace('_', '-')}: must be finite and >= 0, not {value}"
            )
    if args.out is not None and args.out.exists() and not args.out.is_dir():
        raise command_line.UsageError(f"--out: {args.out} exists and is not a directory")
    cell = None
    if args.scenario is not None:
        try:
            scenario = load_scenario(args.scenario)
        except (OSError, ValueError) as error:
            raise command_line.UsageError(f"--scenario: {error}") from error
        if not isinstance(scenario.tracker, LaserTracker):
            raise command_line.UsageError("--scenario: its tracker has no scanners")
        try:
            cell = scenario_calibration_cell(scenario, args.noise)
        except ValueError as error:
            raise command_line.UsageError(f"--scenario: {error}") from error
    if args.command == "scanners":
        run = run_synthetic_scanners(
            frames=args.frames,
            noise=args.noise,
            targets=not args.no_targets,
            init_error_m=args.init_error_m,
            init_error_deg=args.init_error_deg,
            seed=args.seed,
            cell=cell,
        )
        result = run["result"]
        text = calibration_yaml(scanners=run["registrations"])
        report = {
            "X_AB": result.to_dict(),
            "truth_X_AB": pose_dict(run["truth"]),
            "initial_X_AB": pose_dict(run["initial"]),
            "error": run["error"],
            "initial_error": run["initial_error"],
        }
        reference = run["cell"].reference
        for name, pair in run["pairs"].items():
            tag = "X_AB" if len(run["pairs"]) == 1 else f"X_{reference}{name}"
            found = pair["result"]
            print(f"initial  {tag}: {_fmt(pair['initial'])}")
            print(f"truth    {tag}: {_fmt(pair['truth'])}")
            print(f"estimate {tag}: {_fmt(found.X)}  ({found.method})")
            print(
                f"estimate minus truth: {pair['error']['translation_m'] * 1000:.2f} mm, "
                f"{pair['error']['yaw_deg']:.3f} deg; rms residual "
                f"{found.rms_residual * 1000:.2f} mm; inlier fraction "
                f"{found.inlier_fraction:.2f}"
            )
        report["pairs"] = {
            name: {
                "X": pair["result"].to_dict(),
                "truth": pose_dict(pair["truth"]),
                "error": pair["error"],
            }
            for name, pair in run["pairs"].items()
        }
        stem = "calibration_scanners"
    else:
        run = run_synthetic_robot(
            frames=args.frames,
            noise=args.noise,
            robot_noise=args.robot_noise,
            seed=args.seed,
            cell=cell,
        )
        result = run["result"]
        text = calibration_yaml(
            scanners=run["scanners"]["registrations"], tracker_to_robot=result.X
        )
        report = {
            "X_RT": result.to_dict(),
            "truth_X_RT": pose_dict(run["truth"]),
            "error": run["error"],
            "X_AB": run["scanners"]["result"].to_dict(),
            "X_AB_error": run["scanners"]["error"],
        }
        print(f"truth    X_RT: {_fmt(run['truth'])}")
        print(f"estimate X_RT: {_fmt(result.X)}")
        print("per-point residuals (mm): " + ", ".join(f"{r * 1000:.2f}" for r in result.residuals))
        print(
            f"estimate minus truth: {run['error']['translation_m'] * 1000:.2f} mm, "
            f"{run['error']['yaw_deg']:.3f} deg"
        )
        stem = "calibration_robot"
    warnings = list(result.warnings)
    if args.command == "scanners":
        warnings = [w for pair in run["pairs"].values() for w in pair["result"].warnings]
    for warning in dict.fromkeys(warnings):
        print(f"warning: {warning}")
    print(text, end="")
    _write(args.out, stem, text, report)
    return command_line.EXIT_PASS
