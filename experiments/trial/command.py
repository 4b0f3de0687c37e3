"""ssm-trial: run one SSM validation trial (NISTIR 7851 §7, §9) and judge it.

Writes into --out: summary.json, timeseries.csv and timeseries.parquet (100 Hz), trial.png
(Figs. 8-9 style) and recording.html (a replayable Meshcat recording).

The judgement uses simulation ground truth (the robot's true TCP and the
people's true positions). The IMS-based analysis of `ssm-validate` never does.

Exit status: 0 for a pass, 1 for a failed or an inconclusive trial, 2 for bad usage or a bad
scenario.
"""

import collections
import dataclasses as dc
import json
import logging
import math
from pathlib import Path
import time

import numpy as np
from pydrake.geometry import Meshcat, MeshcatParams

from experiments import cli
from experiments.formatting import jsonable, num
from experiments.trial.events import PASS, detect_events, trial_verdict
from experiments.trial.plots import distance_phrase, plot_trial
from experiments.trial.productivity import exposure, productivity, task_name
from experiments.trial.timeseries import write_timeseries
from hardware import command_line
from ssm_diagram.builder import SsmDiagram, make_ssm_diagram
from ssm_diagram.scenario import Scenario, dump_scenario
from ssm_diagram.timing import timing_budget
from systems.formats import LIMITING_PAIR, PERSON, ROBOT_INTERFACE_STATUS, Command, StopReason
from systems.robot.cycle import no_human_cycle
from systems.ssm.separation import separation_distance

LIMITING_S = LIMITING_PAIR["separation"]  # index of S in the controller's limiting_pair output
NO_PERSON_DISTANCE = 1000.0  # m
PROGRESS_STEP = 0.25  # simulated s between progress-bar updates
LOGGER = logging.getLogger("ssm-trial")


@dc.dataclass
class TrialResult:
    """What a trial produced."""

    summary: dict
    series: dict
    out_dir: Path | None = None


def pause_threshold_static(scenario: Scenario) -> float:
    """Eq. (1) with the static speeds K_H, K_R: the report's 2.15 m for the §9 trial.

    This is the pause threshold of a static-mode run only. A dynamic run's S changes with the
    measured speeds; its S(t) is the controller's (the limiting pair's S)."""
    ssm = scenario.ssm
    return float(separation_distance(ssm.human_speed, ssm.robot_speed, ssm))


def contact_threshold(scenario: Scenario) -> float:
    """C_R + C_H (1.15 m in §9)."""
    return scenario.ssm.human_margin + scenario.ssm.robot_margin


def log_arrays(ssm: SsmDiagram, context) -> dict:
    arrays = {}
    for key, logger in ssm.loggers.items():
        log = logger.FindLog(context)
        arrays[key] = (log.sample_times().copy(), log.data().T.copy())
    n = min(len(t) for t, _ in arrays.values())
    t = arrays["robot_state"][0][:n]
    return {"t": t, **{key: data[:n] for key, (_, data) in arrays.items()}}


def analyse(scenario: Scenario, ssm: SsmDiagram, logs: dict) -> dict:
    """Ground-truth time series of the trial: TCP, people, distance, S, command."""
    t = logs["t"]
    kinematics = ssm.kinematics
    nq = kinematics.num_positions
    points = np.empty((t.size, 4, 3))
    velocities = np.empty((t.size, 4, 3))
    for i, x in enumerate(logs["robot_state"]):
        points[i] = kinematics.point_positions(x[:nq])
        velocities[i] = kinematics.point_velocities(x[:nq], x[nq:])
    people = logs["people"].reshape(t.size, -1, len(PERSON))
    valid = people[:, :, PERSON["valid"]] > 0.5
    p_people = people[:, :, [PERSON["x"], PERSON["y"]]]
    # Centre distances, every person against every robot point (XY).
    delta = p_people[:, :, None, :] - points[:, None, :, :2]
    distances = np.linalg.norm(delta, axis=-1)
    distances[~valid] = np.inf
    # An empty cell reads as a far-away person (1 km), not as missing data.
    distance = distances.min(axis=(1, 2)) if distances.size else np.full(t.size, np.inf)
    distance = np.minimum(distance, NO_PERSON_DISTANCE)
    tcp_distance = distances[:, :, 0].min(axis=1) if distances.size else np.full(t.size, np.inf)
    command = logs["command"][:, 0].astype(int)
    reason = logs["command"][:, 4].astype(int)
    # The controller's S(t): the S of its limiting pair (NaN with nobody in view or on a fault).
    controller_s = logs["limiting_pair"][:, LIMITING_S].copy()
    controller_s[(controller_s <= 0) | (controller_s > 1e6)] = np.nan
    if scenario.ssm.mode == "static":
        pause = np.full(t.size, pause_threshold_static(scenario))
    else:
        pause = controller_s
    # The fastest robot point: the verdict counts any robot circle moving, not only the TCP.
    robot_speed = np.linalg.norm(velocities[:, :, :2], axis=-1).max(axis=1)
    return {
        "t": t,
        "tcp_x": points[:, 0, 0],
        "tcp_y": points[:, 0, 1],
        "tcp_z": points[:, 0, 2],
        "tcp_vx": velocities[:, 0, 0],
        "tcp_vy": velocities[:, 0, 1],
        # Signed along the rail, as in Figs. 8-13.
        "tcp_velocity": velocities[:, 0, 0],
        "tcp_speed": np.linalg.norm(velocities[:, 0, :], axis=1),
        "robot_speed": np.maximum(robot_speed, np.abs(velocities[:, 0, 0])),
        # The first person's position; NaN while they are not in the cell.
        "human_x": (
            np.where(valid[:, 0], p_people[:, 0, 0], np.nan)
            if p_people.shape[1]
            else np.full(t.size, np.nan)
        ),
        "human_y": (
            np.where(valid[:, 0], p_people[:, 0, 1], np.nan)
            if p_people.shape[1]
            else np.full(t.size, np.nan)
        ),
        "distance": distance,
        "tcp_distance": tcp_distance,
        "pause_threshold": pause,
        "controller_separation": controller_s,
        "command": command,
        "reason": reason,
        "lamp_red": logs["lamps"][:, 0],
        "paused": logs["interface_status"][:, ROBOT_INTERFACE_STATUS["paused"]],
        "arrivals": logs["interface_status"][:, ROBOT_INTERFACE_STATUS["arrivals"]],
        "dwelling": logs["interface_status"][:, ROBOT_INTERFACE_STATUS["dwelling"]],
    }


def count_stops(command: np.ndarray, reason: np.ndarray) -> int:
    """Transitions into STOP, not counting the start-up stop."""
    stopped = command == int(Command.STOP)
    entries = np.flatnonzero(stopped[1:] & ~stopped[:-1]) + 1
    return int(sum(1 for i in entries if reason[i] != int(StopReason.STARTUP)))


def stop_reasons(t: np.ndarray, command: np.ndarray, reason: np.ndarray) -> dict[str, dict]:
    """Every reason a stop was issued for, by name: ``count``, the stretches of consecutive
    STOP samples with that reason (a stop whose reason changes while it holds, such as
    STARTUP, TRACKER_UNHEALTHY, then LATCHED, counts once for each), and ``duration_s``, the
    summed sample spans of its STOP samples; longest first."""
    t = np.asarray(t, float)
    stopped = np.asarray(command) == int(Command.STOP)
    reason = np.asarray(reason).astype(int)
    if not stopped.any():
        return {}
    span = np.diff(t, append=t[-1]) if t.size > 1 else np.zeros(t.size)
    key = np.where(stopped, reason, -1)
    starts = stopped & np.concatenate([[True], key[1:] != key[:-1]])
    count = collections.Counter(_reason_name(r) for r in reason[starts])
    duration = collections.Counter()
    for r in np.unique(reason[stopped]):
        duration[_reason_name(r)] = float(span[stopped & (reason == r)].sum())
    return {
        name: {"count": count[name], "duration_s": seconds}
        for name, seconds in sorted(duration.items(), key=lambda item: (-item[1], item[0]))
    }


def _reason_name(code) -> str:
    try:
        return StopReason(int(code)).name
    except ValueError:
        return f"UNKNOWN_{int(code)}"


def summarise(scenario: Scenario, series: dict, wall_seconds: float) -> dict:
    """The trial's summary.json content."""
    t = series["t"]
    contact = contact_threshold(scenario)
    speed = np.abs(series["tcp_velocity"])
    stop_issued = series["command"] == int(Command.STOP)
    # Moving = any robot point faster than moving_speed (the TCP's signed velocity included);
    # a series with the TCP alone (a replayed log) is judged on the TCP.
    robot_speed = series.get("robot_speed", series["tcp_velocity"])
    events = detect_events(
        t,
        series["tcp_velocity"],
        series["distance"],
        series["pause_threshold"],
        contact,
        stop_issued=stop_issued,
        robot_speed=robot_speed,
        moving_speed=scenario.verdict.moving_speed,
        merge_gap=scenario.verdict.merge_gap,
    )
    work = productivity_summary(scenario, series)
    verdict = trial_verdict(
        t,
        robot_speed,
        series["distance"],
        contact,
        scenario.verdict.moving_speed,
        pause_threshold=series["pause_threshold"],
        stop_issued=stop_issued,
        max_stop_issued_fraction=scenario.verdict.max_stop_issued_fraction,
        cycles_completed=None if work is None else work["cycles_completed"],
    )
    # The verdict's own figures; those summary.json has elsewhere are left out here.
    detail = verdict.as_dict()
    for key in (
        "verdict",
        "verdict_reasons",
        "min_distance_m",
        "min_distance_while_moving_m",
        "stop_issued_fraction",
        "cycles_completed",
    ):
        del detail[key]
    ssm = scenario.ssm
    budget = timing_budget(scenario)
    # Faults after the start-up phase (before the first RESUME, missing data is expected).
    resumed = np.flatnonzero(series["command"] == int(Command.RESUME))
    after = series["reason"][resumed[0] :] if resumed.size else series["reason"][:0]
    faults = sorted(
        {
            StopReason(r).name
            for r in np.unique(after)
            if r
            not in (
                StopReason.NONE,
                StopReason.SEPARATION,
                StopReason.LATCHED,
                StopReason.SLOW_ZONE,
                StopReason.STARTUP,
                StopReason.OCCLUSION,
            )
        }
    )
    return {
        "scenario": scenario.name,
        "description": scenario.description,
        "mode": ssm.mode,
        "parameters": {
            "K_H_mps": ssm.human_speed,
            "K_R_mps": ssm.robot_speed,
            "T_R_s": ssm.reaction_time,
            "A_mps2": ssm.deceleration,
            "C_H_m": ssm.human_margin,
            "C_R_m": ssm.robot_margin,
            "Z_d_m": ssm.sensor_uncertainty,
            "Z_r_m": ssm.robot_uncertainty,
            "stopping_model": ssm.stopping_model,
            "brake_speed": ssm.brake_speed,
            "programmed_speed_mps": scenario.interface.programmed_speed,
            "robot_stop_deceleration_mps2": scenario.interface.stop_deceleration,
        },
        **separation_summary(scenario, series),
        "contact_threshold_m": contact,
        "moving_speed_mps": scenario.verdict.moving_speed,
        "max_stop_issued_fraction": scenario.verdict.max_stop_issued_fraction,
        "stops": count_stops(series["command"], series["reason"]),
        "stop_reasons": stop_reasons(t, series["command"], series["reason"]),
        "min_distance_m": _finite_or_none(verdict.min_distance_m),
        "min_distance_while_moving_m": _finite_or_none(verdict.min_distance_while_moving_m),
        "max_tcp_speed_mps": float(speed.max()) if speed.size else 0.0,
        "events": [_event_dict(event, series) for event in events],
        "verdict": verdict.verdict,
        "verdict_reasons": verdict.verdict_reasons,
        "verdict_detail": detail,
        "fault_reasons_seen": faults,
        "stop_issued_fraction": float(stop_issued.mean()) if stop_issued.size else 0.0,
        "productivity": work,
        "timing_budget": budget,
        "sim_seconds": float(t[-1]) if t.size else 0.0,
        "wall_seconds": wall_seconds,
        "realtime_factor": (float(t[-1]) / wall_seconds) if t.size and wall_seconds > 0 else None,
    }


def productivity_summary(scenario: Scenario, series: dict) -> dict | None:
    """The motion task's cycles and the no-human cycle rate kept (experiments.trial.productivity);
    None for a series without the interface's arrivals (a replayed log)."""
    if "arrivals" not in series:
        return None
    return {
        "task": task_name(scenario.interface),
        **productivity(
            series["t"],
            series["arrivals"],
            series["dwelling"],
            series["paused"],
            series.get("robot_speed", np.abs(series["tcp_velocity"])),
            scenario.verdict.moving_speed,
            no_human_cycle(scenario.interface),
        ),
        **exposure(
            series["t"],
            series["paused"],
            series["distance"],
            contact_threshold(scenario),
            NO_PERSON_DISTANCE,
        ),
    }


def _finite_or_none(value) -> float | None:
    return float(value) if value is not None and math.isfinite(value) else None


def separation_summary(scenario: Scenario, series: dict) -> dict:
    """What summary.json says about S.

    static_separation_m is eq. (1) with the static speeds (2.15 m in §9). It is the pause
    threshold of a static run (pause_threshold_m); a dynamic run has none (pause_threshold_m is
    null) and reports the controller's S(t) over the run instead."""
    S = np.asarray(series.get("controller_separation", series["pause_threshold"]), float)
    known = S[np.isfinite(S)]
    static = pause_threshold_static(scenario)
    return {
        "pause_threshold_m": static if scenario.ssm.mode == "static" else None,
        "static_separation_m": static,
        "separation_m": {
            "min_m": float(known.min()) if known.size else None,
            "max_m": float(known.max()) if known.size else None,
            "what": "the controller's S(t), the limiting pair's S (eq. (1) with the contact "
            "floor for the scenario's strategy, at the reachable robot speed in dynamic mode)",
        },
    }


def _event_dict(event, series: dict) -> dict:
    """An event's summary entry, with the controller's S at its stop (or its crossing)."""
    out = event.as_dict()
    t = series["t"]
    when = event.t_stop_issued_s if math.isfinite(event.t_stop_issued_s) else event.t_cross_s
    i = min(int(np.searchsorted(t, when - 1e-9)), t.size - 1) if t.size else 0
    S_t = series.get("controller_separation", series["pause_threshold"])
    S = float(np.asarray(S_t, float)[i]) if t.size else math.nan
    out["separation_at_stop_m"] = float(S) if math.isfinite(S) else None
    return out


def describe_separation(summary: dict) -> str:
    """The console's S line: the static pause threshold, or a dynamic run's S(t) range."""
    if summary["pause_threshold_m"] is not None:
        return f"pause threshold S = {summary['pause_threshold_m']:.3f} m"
    S = summary["separation_m"]
    if S["min_m"] is None:
        return (
            f"dynamic S(t): never evaluated (static eq. (1) would give "
            f"{summary['static_separation_m']:.3f} m)"
        )
    return (
        f"dynamic S(t) {S['min_m']:.3f}..{S['max_m']:.3f} m (static eq. (1) would give "
        f"{summary['static_separation_m']:.3f} m)"
    )


def run_trial(
    scenario: Scenario,
    *,
    duration: float | None = None,
    meshcat=None,
    out_dir: Path | None = None,
    quiet: bool = True,
) -> TrialResult:
    """Builds, simulates and judges one trial; writes the outputs if out_dir is given.

    quiet=False shows a progress bar of the simulated time on stderr."""
    ssm = make_ssm_diagram(scenario, meshcat)
    simulator = ssm.create_simulator(record=True)
    end = scenario.duration if duration is None else duration
    warnings = ssm.warnings()
    for warning in warnings:
        LOGGER.warning("%s", warning)
    start = time.perf_counter()
    with cli.progress(
        round(end, 3), f"{scenario.name} (simulated s)", quiet=quiet, unit="s"
    ) as bar:
        now = simulator.get_context().get_time()
        while now < end:
            step_end = min(end, now + PROGRESS_STEP)
            simulator.AdvanceTo(step_end)
            bar.update(round(step_end - now, 3))
            now = step_end
    wall = time.perf_counter() - start
    series = analyse(scenario, ssm, log_arrays(ssm, simulator.get_context()))
    summary = summarise(scenario, series, wall)
    summary.update(coverage_summary(ssm))
    summary["warnings"] = warnings
    result = TrialResult(summary=summary, series=series, out_dir=out_dir)
    if out_dir is not None:
        write_outputs(result, scenario, ssm)
    return result


def coverage_summary(ssm: SsmDiagram) -> dict:
    """The occlusion coverage of the trial's cell (ssm_diagram.coverage)."""
    coverage = ssm.coverage
    cells = coverage.cells if coverage is not None else None
    return {
        "occlusion_reach_m": None if coverage is None else coverage.reach,
        "occlusion_region_m2": None if cells is None else cells.region_area_m2,
        "blind_area_m2": None if cells is None else cells.blind_area_m2,
        "blind_parts": "" if cells is None else cells.blind_summary(),
        "unscanned_objects": [] if coverage is None else list(coverage.unscanned),
    }


def write_outputs(result: TrialResult, scenario: Scenario, ssm: SsmDiagram) -> None:
    """summary.json, timeseries.csv/.parquet, trial.png and (with Meshcat) recording.html."""
    out = Path(result.out_dir)
    out.mkdir(parents=True, exist_ok=True)
    (out / "summary.json").write_text(json.dumps(jsonable(result.summary), indent=2) + "\n")
    write_timeseries(result.series, out)

    plot_trial(result.series, result.summary, out / "trial.png")
    if ssm.meshcat_visualizer is not None:
        ssm.meshcat_visualizer.StopRecording()
        ssm.meshcat_visualizer.PublishRecording()
        (out / "recording.html").write_text(ssm.meshcat.StaticHtml())


def stop_reasons_phrase(reasons: dict) -> str:
    """``SEPARATION 4x 20.6 s, LATCHED 5x 5.4 s``: each stop reason's stretches and time."""
    return ", ".join(f"{name} {r['count']}x {r['duration_s']:.1f} s" for name, r in reasons.items())


def summary_lines(s: dict) -> list[str]:
    """The console summary of a trial (ssm-trial, ssm-replay)."""
    contact = s["contact_threshold_m"]
    lines = [f"scenario {s['scenario']} ({s['mode']}): verdict {s['verdict'].upper()}"]
    for reason in s.get("verdict_reasons") or []:
        lines.append(f"  {s['verdict']}: {reason}")
    lines.append(f"  {describe_separation(s)}, contact threshold {contact:.3f} m")
    lines.append(
        "  " + distance_phrase(s["min_distance_while_moving_m"], s["min_distance_m"], contact)
    )
    why = stop_reasons_phrase(s.get("stop_reasons") or {})
    lines.append(
        f"  {s['stops']} stops; stop issued in {s['stop_issued_fraction']:.1%} of the run"
        f"{f' ({why})' if why else ''}; {len(s['events'])} approach events; "
        f"{s['sim_seconds']:.1f} s simulated in {s['wall_seconds']:.1f} s"
    )
    work = s.get("productivity")
    if work is not None:
        kept = work["throughput_kept"]
        idle = work["idle_fraction"]
        lines.append(
            f"  task {work['task']}: {work['cycles_completed']} cycles "
            f"(mean {num(work['mean_cycle_time_s'])} s, no-human "
            f"{work['no_human_cycle_time_s']:.3f} s); throughput kept "
            f"{'n/a' if kept is None else f'{kept:.1%}'}, idle "
            f"{'n/a' if idle is None else f'{idle:.1%}'}"
        )
    if s.get("occlusion_region_m2") is not None:
        blind = s["blind_area_m2"]
        lines.append(
            f"  occlusion matters on {s['occlusion_region_m2']:.2f} m² of floor (within S = "
            f"{s['occlusion_reach_m']:.2f} m of the robot's travel); seen by no scanner: "
            f"{blind:.2f} m²" + (f" ({s['blind_parts']})" if blind else "")
        )
    for event in s["events"]:
        if event["stop_held_over"]:
            stop = f"stop held over since {_fmt(event['t_stop_held_since_s'])} s"
        else:
            stop = f"stop issued {_fmt(event['t_stop_issued_s'])} s"
        S = event["separation_at_stop_m"]
        note = f" ({event['note']})" if event["note"] else ""
        lines.append(
            f"  event {event['number']}: crossed S at {event['t_cross_s']:.2f} s, {stop}"
            f"{'' if S is None else f' (S = {S:.3f} m)'}, at rest {_fmt(event['t_rest_s'])} s; "
            + distance_phrase(
                event["min_distance_while_moving_m"], event["min_distance_m"], contact
            )
            + f": {event['verdict']}{note}"
        )
    for warning in s.get("warnings", []):
        lines.append(f"  WARNING: {warning}")
    return lines


def build_parser() -> command_line.Parser:
    parser = command_line.Parser(prog="ssm-trial", description=__doc__.splitlines()[0])
    cli.add_scenario_arguments(parser, "static_iso13855")
    parser.add_argument("--out", type=Path, default=Path("results/trial"), help="output directory")
    parser.add_argument(
        "--duration",
        type=float,
        default=None,
        help="simulated seconds (default: the scenario's duration)",
    )
    parser.add_argument(
        "--meshcat",
        action="store_true",
        help="serve Meshcat on http://localhost:7000 and keep it open after the "
        "run (Ctrl-C to quit)",
    )
    parser.add_argument(
        "--no-recording", action="store_true", help="skip Meshcat and recording.html (fastest)"
    )
    parser.add_argument(
        "--print-config",
        action="store_true",
        help="print the effective scenario (after --set) as YAML and exit",
    )
    return parser


def main(argv=None) -> int:
    """Console entry point."""
    return command_line.main_of(build_parser(), _main, argv)


@cli.releases_meshcat
def _main(args) -> int:
    scenario = cli.scenario_arg(args.scenario, args.overrides)
    if args.duration is not None and not (args.duration > 0 and math.isfinite(args.duration)):
        raise command_line.UsageError(f"--duration: must be finite and > 0, not {args.duration}")
    if args.print_config:
        print(dump_scenario(scenario), end="")
        return command_line.EXIT_PASS
    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(message)s")
    # Drake announces every Meshcat server's URL; a recording-only server dies with the process,
    # so its URL is shown only with --meshcat.
    logging.getLogger("drake").setLevel(logging.INFO if args.meshcat else logging.WARNING)
    meshcat = None
    if not args.no_recording or args.meshcat:
        meshcat = Meshcat(MeshcatParams(host="localhost", port=7000 if args.meshcat else 0))
        if args.meshcat:
            print(f"Meshcat: open {meshcat.web_url()} in a browser", flush=True)
    result = run_trial(
        scenario, duration=args.duration, meshcat=meshcat, out_dir=args.out, quiet=args.quiet
    )
    for line in summary_lines(result.summary):
        print(line)
    print(f"outputs in {args.out.resolve()}")
    if args.meshcat:
        print(f"Meshcat is still serving at {meshcat.web_url()}; press Ctrl-C to quit.", flush=True)
        try:
            while True:
                time.sleep(1.0)
        except KeyboardInterrupt:
            pass
    # 0 only for a pass: a failed or an inconclusive trial exits 1.
    return command_line.EXIT_PASS if result.summary["verdict"] == PASS else command_line.EXIT_FAIL


def _fmt(value) -> str:
    return (
        "n/a"
        if value is None or (isinstance(value, float) and math.isnan(value))
        else (f"{value:.2f}")
    )
