"""ssm-bench: speed figures of the testbed, as JSON.

- the real-time factor of the static trial without Meshcat (oracle tracker),
  and of the same trial through the laser pipeline;
- the SSM controller's per-step cost for 1, 5 and 20 humans;
- the laser tracker's compute per scan (2 scanners x 361 beams) for 1, 5 and
  10 people, and for one 768-beam, 270 deg, 25 Hz scanner with the real-scan
  parameters (systems.tracking.scanner_models) against its 40 ms period;
  the scanner ray casting per scan;
- the occlusion computation per scan (2 scanners x 361 beams, 3 people);
- a campaign trial's CPU with the laser tracker against the oracle's, their
  ratio (experiments.bench.campaign_trial), 20 s trials (10 s with --quick);
- the floor (experiments.bench.floor): for the oracle and the laser
  trial, the CPU seconds per simulated second of the full diagram and of its
  all-C++ skeleton (same plant, servo, delay lines and loggers, constant
  sources instead of the Python systems), their ratio, and the thread CPU
  per callback of every Python system.

Targets are printed next to the figures; nothing here asserts: benchmarks
measure, tests check behaviour.
"""

import json
import math
from pathlib import Path
import platform
import statistics
import time

import numpy as np
from pydrake.systems.analysis import Simulator

from experiments import cli
from experiments.bench.campaign_trial import campaign_trial_cost
from experiments.bench.floor import per_system_cost, trial_cost, warm_up
from hardware import command_line
from ssm_diagram.builder import make_ssm_diagram
from ssm_diagram.scenario import load_scenario
from systems import formats
from systems.geometry2d import Pose2d
from systems.occlusion.compute import compute_occlusion
from systems.occlusion.planar.polygon import cross2
from systems.occlusion.rings import OcclusionCache
from systems.occlusion.types import OcclusionParams, ScannerView
from systems.ssm.controller import SsmController
from systems.ssm.core import SsmControllerCore
from systems.ssm.params import SsmControllerParams
from systems.ssm.strategies import Directional, SpeedScaling, StopOnly
from systems.tracking.params import HumanTrackerParams
from systems.tracking.pipeline import LaserPersonTracker
from systems.tracking.scanner_models import SCANNER_MODELS, tracker_params_for
from systems.tracking.tracker import HumanTracker
from systems.world.laser_raycast import benchmark_raycast


def realtime_factor(scenario_name: str, overrides: str | None, duration: float) -> dict:
    """Simulated seconds per wall second of a trial (build excluded, no Meshcat)."""
    scenario = load_scenario(scenario_name, overrides)
    warm_up(scenario)
    ssm = make_ssm_diagram(scenario)
    simulator = ssm.create_simulator()
    start = time.perf_counter()
    simulator.AdvanceTo(duration)
    wall = time.perf_counter() - start
    return {
        "scenario": scenario_name,
        "overrides": overrides,
        "sim_seconds": duration,
        "wall_seconds": wall,
        "realtime_factor": duration / wall,
    }


def _random_inputs(num_humans: int, rng: np.random.Generator, t: float):
    rows = np.zeros((num_humans, formats.NUM_TRACK_FIELDS))
    rows[:, formats.TRACK["id"]] = np.arange(num_humans) + 1
    rows[:, [formats.TRACK["x"], formats.TRACK["y"]]] = rng.uniform(-3, 3, (num_humans, 2))
    rows[:, [formats.TRACK["vx"], formats.TRACK["vy"]]] = rng.normal(0, 1, (num_humans, 2))
    rows[:, formats.TRACK["radius"]] = 0.36
    rows[:, formats.TRACK["stamp"]] = t
    tracks = formats.pack_tracks(t, True, rows, max(num_humans, 1))
    circles = np.column_stack(
        (rng.uniform(-1, 1, (4, 2)), rng.normal(0, 0.5, (4, 2)), np.full(4, 0.25))
    )
    return tracks, formats.pack_robot_circles(t, True, circles)


def controller_step_cost(num_humans: int, steps: int = 2000, mode: str = "dynamic") -> dict:
    """Median and p99 cost of one SsmControllerCore.step, in microseconds."""
    core = SsmControllerCore(SsmControllerParams(mode=mode), max_objects=num_humans)
    rng = np.random.default_rng(0)
    samples = []
    for k in range(steps):
        t = 0.02 * k
        tracks, circles = _random_inputs(num_humans, rng, t)
        start = time.perf_counter()
        core.step(t, tracks, circles)
        samples.append((time.perf_counter() - start) * 1e6)
    return {
        "humans": num_humans,
        "mode": mode,
        "median_us": statistics.median(samples),
        "p99_us": float(np.percentile(samples, 99)),
    }


def controller_update_cost(
    num_humans: int, steps: int = 2000, strategy: str = "StopOnly", mode: str = "dynamic"
) -> dict:
    """Median and p99 cost of the SsmController LeafSystem's periodic update (reading its
    inputs, the core, writing every state vector), in microseconds."""
    strategies = {
        "StopOnly": StopOnly(),
        "SpeedScaling": SpeedScaling(),
        "Directional": Directional(),
    }
    params = SsmControllerParams(mode=mode, strategy=strategies[strategy])
    system = SsmController(params, max_objects=num_humans)
    context = system.CreateDefaultContext()
    rng = np.random.default_rng(0)
    samples = []
    for k in range(steps):
        t = 0.02 * (k + 1)
        tracks, circles = _random_inputs(num_humans, rng, t)
        system.get_input_port(0).FixValue(context, tracks)
        system.get_input_port(1).FixValue(context, circles)
        context.SetTime(t)
        start = time.perf_counter()
        system.EvalUniquePeriodicDiscreteUpdate(context)
        samples.append((time.perf_counter() - start) * 1e6)
    return {
        "humans": num_humans,
        "mode": mode,
        "strategy": strategy,
        "system_update": True,
        "median_us": statistics.median(samples),
        "p99_us": float(np.percentile(samples, 99)),
    }


# The laser tracker: one tick (LaserPersonTracker) and one HumanTracker step.


def _lms291_angles() -> np.ndarray:
    return np.deg2rad(-90.0 + 0.5 * np.arange(361))


def _render(
    X_RS: Pose2d,
    angles: np.ndarray,
    circles: np.ndarray,
    max_range: float,
    noise: float,
    rng: np.random.Generator,
) -> np.ndarray:
    """Ranges of a 2D scanner against circles (n, 3) [x, y, radius] in R."""
    u = X_RS.rotate(np.column_stack((np.cos(angles), np.sin(angles))))
    d = circles[None, :, :2] - X_RS.translation()
    along = u @ d[0].T  # (beams, circles)
    disc = along**2 - (np.sum(d[0] * d[0], axis=-1) - circles[:, 2] ** 2)[None, :]
    hit = np.where(disc >= 0, along - np.sqrt(np.maximum(disc, 0.0)), np.inf)
    hit = np.where(hit > 0, hit, np.inf)
    ranges = hit.min(axis=1)
    ranges = ranges + rng.normal(0.0, noise, ranges.shape)
    ranges[ranges > max_range] = np.inf
    return ranges


def benchmark_tracker(
    num_people: int,
    num_ticks: int = 400,
    seed: int = 0,
    params: HumanTrackerParams | None = None,
    model: str | None = None,
) -> dict:
    """Times one tracker tick (two scanners × 361 beams) with num_people walkers.

    model: a key of systems.tracking.scanner_models.SCANNER_MODELS instead: one
    scanner of that model at (-2.5, 0) facing the cell, with that model's
    real-scan parameters; the figures then add the scan period and whether the
    99th percentile keeps up with it ("keeps_up").

    The cell is the §3 layout: two LMS291-like scanners 5 m apart facing each
    other, two 0.3 m columns and four thin conveyor legs, with a wall box.
    Returns {"median_ms", "p99_ms", "max_ms", "num_people", "num_ticks",
    "mean_confirmed", "system_median_ms", "system_p99_ms"}. The tracker-only
    figures time LaserPersonTracker.process. The system figures time one
    periodic step of the HumanTracker LeafSystem in a Simulator (which
    includes the state copies).
    """
    cell = HumanTrackerParams(max_objects=max(10, num_people))
    rng = np.random.default_rng(seed)
    angles = _lms291_angles()
    scanners = {"a": (Pose2d(-2.5, 0.0, 0.0), angles), "b": (Pose2d(2.5, 0.0, math.pi), angles)}
    if model is not None:
        scanner = SCANNER_MODELS[model]
        fov = math.radians(scanner.fov_deg)
        angles = np.linspace(-0.5 * fov, 0.5 * fov, scanner.num_beams)
        scanners = {"a": (Pose2d(-2.5, 0.0, 0.0), angles)}
        cell = tracker_params_for(scanner, cell)
    params = params or cell
    static = np.array(
        [
            [-1.2, 2.2, 0.15],
            [1.2, -2.2, 0.15],
            [0.8, 1.6, 0.02],
            [1.6, 1.6, 0.02],
            [0.8, 2.0, 0.02],
            [1.6, 2.0, 0.02],
        ]
    )
    # Walls as big circles far away would distort nothing; a box of walls is
    # approximated by four large circles so every beam has a finite return.
    walls = np.array(
        [
            [0.0, 1e3 + 3.5, 1e3],
            [0.0, -1e3 - 3.5, 1e3],
            [1e3 + 4.5, 0.0, 1e3],
            [-1e3 - 4.5, 0.0, 1e3],
        ]
    )
    T = params.scan_period
    phase = {"a": 0.0, "b": 0.37 * T}
    # The walkers follow one another round an ellipse (perimeter ≈ 10 m), evenly
    # spaced so that they never overlap, at 1.2 m/s.
    offsets = np.arange(num_people) / max(num_people, 1)

    def people_at(t):
        phase_angle = 2 * math.pi * (offsets + 1.2 * t / 10.1)
        p = np.column_stack((1.8 * np.cos(phase_angle), 1.4 * np.sin(phase_angle)))
        forward = np.column_stack((-1.8 * np.sin(phase_angle), 1.4 * np.cos(phase_angle)))
        forward /= np.hypot(forward[:, 0], forward[:, 1])[:, None]
        lateral = np.column_stack((-forward[:, 1], forward[:, 0]))
        swing = 0.15 * np.sin(2 * math.pi * t + phase_angle)[:, None]
        legs = np.vstack((p + 0.1 * lateral + swing * forward, p - 0.1 * lateral - swing * forward))
        return np.column_stack((legs, np.full(legs.shape[0], 0.06)))

    def scans_at(tick, with_people):
        out = {}
        for name, (X_RS, beam_angles) in scanners.items():
            t = tick * T + phase[name]
            scene = np.vstack((static, walls) + ((people_at(t),) if with_people else ()))
            out[name] = (t, True, _render(X_RS, beam_angles, scene, params.max_range, 0.01, rng))
        return out

    tracker = LaserPersonTracker(scanners, params)
    tracker.start_background()
    tick = 0
    while any(bg.recording for bg in tracker.memory.backgrounds.values()):
        tracker.process(scans_at(tick, False))
        tick += 1
    inputs = [scans_at(tick + k, True) for k in range(num_ticks)]
    elapsed, confirmed = [], []
    for scans in inputs:
        t0 = time.perf_counter()
        tracker.process(scans)
        elapsed.append(time.perf_counter() - t0)
        confirmed.append(np.count_nonzero(tracker.memory.tracks.confirmed))

    system = HumanTracker(scanners, params)
    context = system.CreateDefaultContext()
    system.GetInputPort("record_background").FixValue(context, [1.0])
    simulator = Simulator(system, context)
    system_elapsed = []
    for k in range(params.background_frames + 2 + min(num_ticks, 200)):
        scans = scans_at(k, k > params.background_frames + 1)
        for name, (stamp, valid, ranges) in scans.items():
            system.GetInputPort(f"scan_{name}").FixValue(
                context, formats.pack_scan(stamp, valid, ranges)
            )
        t0 = time.perf_counter()
        simulator.AdvanceTo(k * T + 0.5 * T)
        system_elapsed.append(time.perf_counter() - t0)
    system_ms = 1e3 * np.array(system_elapsed[params.background_frames + 2 :])
    ms = 1e3 * np.array(elapsed)
    extra = {}
    if model is not None:
        extra = {
            "scanner": SCANNER_MODELS[model].description,
            "beams": int(angles.size),
            "scan_period_ms": 1e3 * params.scan_period,
            "keeps_up": bool(np.percentile(ms, 99) < 1e3 * params.scan_period),
        }
    return {
        **extra,
        "num_people": int(num_people),
        "num_ticks": int(num_ticks),
        "median_ms": float(np.median(ms)),
        "p99_ms": float(np.percentile(ms, 99)),
        "max_ms": float(ms.max()),
        "mean_confirmed": float(np.mean(confirmed)),
        "system_median_ms": float(np.median(system_ms)) if system_ms.size else math.nan,
        "system_p99_ms": float(np.percentile(system_ms, 99)) if system_ms.size else math.nan,
    }


# The occlusion computation (NISTIR 7851 Appendix A).


def _cast(origin, angles, circles, walls, max_range):
    """Nearest hits of rays from origin against circles (x, y, r) and segments."""
    u = np.column_stack([np.cos(angles), np.sin(angles)])
    best = np.full(angles.size, np.inf)
    for cx, cy, cr in circles:
        w = np.array([cx, cy]) - origin
        b = u @ w
        disc = b * b - (w @ w - cr * cr)
        t = b - np.sqrt(np.maximum(disc, 0.0))
        best = np.where((disc >= 0) & (t > 0), np.minimum(best, t), best)
    for (x1, y1), (x2, y2) in walls:
        a, d = np.array([x1, y1]) - origin, np.array([x2 - x1, y2 - y1])
        den = cross2(u[:, 0], u[:, 1], d[0], d[1])
        with np.errstate(divide="ignore", invalid="ignore"):
            t = cross2(a[0], a[1], d[0], d[1]) / den
            s = cross2(a[0], a[1], u[:, 0], u[:, 1]) / den
        hit = (np.abs(den) > 1e-12) & (t > 0) & (s >= 0) & (s <= 1)
        best = np.where(hit, np.minimum(best, t), best)
    return np.where(best <= max_range, best, np.inf)


def benchmark_occlusion(iterations: int = 200, seed: int = 0, one_call: bool = True) -> dict:
    """Times compute_occlusion on two 361-beam scanners with three people.

    The scene is a 10 m x 8 m room with two columns (the background) around a
    6 m x 4 m protected area, scanners at two opposite corners, and three
    people (two legs each) walking at random, with 1 cm range noise. Returns
    wall-clock milliseconds per scan (median, p99, max, and the cold first
    call, before the background is cached) and the median CPU time, which is
    less disturbed by other processes. one_call=False times the step-by-step
    path (the same kernels, called one step at a time).
    """
    rng = np.random.default_rng(seed)
    params = OcclusionParams(protected_polygon=[[-3, -2], [3, -2], [3, 2], [-3, 2]])
    walls = [((-5, -4), (5, -4)), ((5, -4), (5, 4)), ((5, 4), (-5, 4)), ((-5, 4), (-5, -4))]
    columns = [(1.0, 0.5, 0.15), (-1.5, -0.8, 0.15)]
    scanners = [
        (np.array([-3.3, -2.3]), math.radians(45.0)),
        (np.array([3.3, 2.3]), math.radians(225.0)),
    ]
    beams = np.radians(np.linspace(-90.0, 90.0, 361))
    backgrounds = []
    for origin, yaw in scanners:
        ranges = _cast(origin, yaw + beams, columns, walls, 30.0)
        backgrounds.append(ScannerView(origin, yaw + beams, ranges, 30.0))
    people = rng.uniform([-2.5, -1.5], [2.5, 1.5], (3, 2))
    heading = rng.uniform(0, 2 * math.pi, 3)
    cache = OcclusionCache()
    times, cpu, nodes, flags = [], [], [], set()
    for _ in range(iterations + 1):
        people += 0.03 * np.column_stack([np.cos(heading), np.sin(heading)])
        heading += rng.normal(0, 0.2, 3)
        people = np.clip(people, [-2.8, -1.8], [2.8, 1.8])
        legs = []
        for (px, py), h in zip(people, heading, strict=True):
            side = 0.12 * np.array([-math.sin(h), math.cos(h)])
            legs += [(px + side[0], py + side[1], 0.06), (px - side[0], py - side[1], 0.06)]
        views = []
        for origin, yaw in scanners:
            ranges = _cast(origin, yaw + beams, columns + legs, walls, 30.0)
            ranges = ranges + rng.normal(0, 0.01, ranges.size)
            views.append(ScannerView(origin, yaw + beams, ranges, 30.0))
        t0, c0 = time.perf_counter(), time.process_time()
        result = compute_occlusion(views, backgrounds, params, cache=cache, one_call=one_call)
        times.append(1e3 * (time.perf_counter() - t0))
        cpu.append(1e3 * (time.process_time() - c0))
        flags.update(result.flags)
        nodes.append(result.num_nodes)
    warm = sorted(times[1:])
    return {
        "median_ms": statistics.median(warm),
        "p99_ms": warm[min(len(warm) - 1, math.ceil(0.99 * len(warm)) - 1)],
        "max_ms": warm[-1],
        "cold_ms": times[0],
        "cpu_median_ms": statistics.median(cpu[1:]),
        "median_nodes": statistics.median(nodes[1:]),
        "iterations": iterations,
        "flags": sorted(flags),
    }


TRIALS = ("static_iso13855_oracle", "static_iso13855")
REAL_TIME_SCANNER = "ust10lx_25hz"
"""The scanner whose real time the tracker figure checks: 768 beams over 270 deg at 25 Hz."""
SECTIONS = (
    "campaign_trial",
    "floor",
    "per_system_cpu",
    "realtime_factor",
    "ssm_controller_step",
    "tracker_per_scan",
    "raycast_per_scan",
    "occlusion_per_scan",
)


def run(quick: bool = False, sections=SECTIONS) -> dict:
    """The figures of the chosen sections (all by default)."""
    duration = 10.0 if quick else 50.0
    report = {
        "machine": {
            "python": platform.python_version(),
            "processor": platform.processor(),
            "machine": platform.machine(),
        },
        "targets": {
            "realtime_factor_static_oracle": 50,
            "realtime_factor_laser": 20,
            "oracle_ratio_to_skeleton": 2.0,
            "laser_ratio_to_skeleton": 5.0,
            "tracker_median_ms_10_people": 0.3,
            "tracker_p99_ms": 5.0,
            "occlusion_median_ms": 0.5,
            # 40 laser trials/min on 2 workers where the oracle's make about 80.
            "campaign_laser_to_oracle": 2.0,
        },
    }
    figures = {
        "campaign_trial": lambda: campaign_trial_cost(
            seeds=range(1, 4) if quick else range(1, 7), duration=10.0 if quick else 20.0
        ),
        "floor": lambda: [trial_cost(name, duration) for name in TRIALS],
        "per_system_cpu": lambda: [per_system_cost(name, duration) for name in TRIALS],
        "realtime_factor": lambda: [realtime_factor(name, None, duration) for name in TRIALS],
        "ssm_controller_step": lambda: (
            [controller_step_cost(n) for n in (1, 5, 20)]
            + [
                controller_update_cost(20, strategy=name)
                for name in ("StopOnly", "SpeedScaling", "Directional")
            ]
        ),
        "tracker_per_scan": lambda: (
            [{"people": n, **benchmark_tracker(n)} for n in (1, 5, 10)]
            + [{"people": n, **benchmark_tracker(n, model=REAL_TIME_SCANNER)} for n in (1, 5, 10)]
        ),
        "raycast_per_scan": benchmark_raycast,
        "occlusion_per_scan": lambda: {
            **benchmark_occlusion(),
            "step_by_step": benchmark_occlusion(one_call=False),
        },
    }
    for name in sections:
        report[name] = figures[name]()
    return report


def summary(report: dict) -> list[str]:
    """A short table of the headline figures (ratios to the skeleton floor first)."""
    lines = []
    if "campaign_trial" in report:
        row = report["campaign_trial"]
        lines.append(
            f"campaign trial ({row['sim_seconds']:g} s, {row['strategy']}): laser "
            f"{row['laser_cpu_s_mean']:.3f} CPU s, oracle {row['oracle_cpu_s_mean']:.3f} CPU s, "
            f"ratio {row['laser_to_oracle']:.2f}; laser on 2 idle workers "
            f"~{row['projected_trials_per_minute_2_workers']:.0f} trials/min"
        )
    for row in report.get("floor", []):
        lines.append(
            f"{row['scenario']:<24} CPU/sim-s {row['cpu_per_sim_s']:.4f}  "
            f"skeleton {row['skeleton_cpu_per_sim_s']:.4f}  "
            f"ratio {row['ratio_to_skeleton']:.2f}  "
            f"(with SceneGraph {row['skeleton_with_scene_graph_cpu_per_sim_s']:.4f}, "
            f"ratio {row['ratio_to_skeleton_with_scene_graph']:.2f})  "
            f"RTF {row['realtime_factor']:.1f}"
        )
    floor = {r["scenario"]: r["skeleton_cpu_per_sim_s"] for r in report.get("floor", [])}
    for row in report.get("floor", []):
        lines.append(
            f"  {row['scenario']:<24} steps/sim-s {row['steps_per_sim_s']:.0f} "
            f"(skeleton {row['skeleton_steps_per_sim_s']:.0f}); with the event schedule: "
            f"skeleton {row['skeleton_with_event_schedule_cpu_per_sim_s']:.4f}, "
            f"ratio {row['ratio_to_skeleton_with_event_schedule']:.2f}"
        )
    for trial in report.get("per_system_cpu", []):
        base = floor.get(trial["scenario"])
        for name, row in trial["systems"].items():
            rel = f"  {row['cpu_per_sim_s'] / base:5.2f} x floor" if base else ""
            lines.append(
                f"  {trial['scenario']:<24} {name:<22} {row['cpu_us_per_call']:9.1f} us/call "
                f"x{row['calls'] / trial['sim_seconds']:6.1f}/s{rel}"
            )
        if base:
            for label, key in (
                ("(outside the callbacks)", "outside_callbacks_cpu_per_sim_s"),
                ("(the timing's clock)", "timing_cpu_per_sim_s"),
            ):
                lines.append(
                    f"  {trial['scenario']:<24} {label:<22} {trial[key] / base:35.2f} x floor"
                )
    for row in report.get("ssm_controller_step", []):
        what = f"LeafSystem update, {row['strategy']}" if "strategy" in row else "core step"
        lines.append(
            f"ssm controller {what}, {row['humans']:2d} humans: median "
            f"{row['median_us']:.1f} us, p99 {row['p99_us']:.1f} us"
        )
    for row in report.get("tracker_per_scan", []):
        if "scanner" in row:
            lines.append(
                f"tracker {row['people']:2d} people, one {row['beams']}-beam scanner "
                f"({row['scanner']}): median {row['median_ms']:.3f} ms, p99 "
                f"{row['p99_ms']:.3f} ms of {row['scan_period_ms']:.0f} ms"
                f"{'' if row['keeps_up'] else ' (does not keep up)'}"
            )
        else:
            lines.append(f"tracker {row['people']:2d} people: median {row['median_ms']:.3f} ms")
    if "occlusion_per_scan" in report:
        occ = report["occlusion_per_scan"]
        lines.append(
            f"occlusion per scan: median {occ['median_ms']:.3f} ms, "
            f"CPU median {occ['cpu_median_ms']:.3f} ms"
        )
        if "step_by_step" in occ:
            steps = occ["step_by_step"]
            lines.append(
                f"  step by step (same run): median {steps['median_ms']:.3f} ms, "
                f"{steps['median_ms'] / occ['median_ms']:.1f} x the one call"
            )
    if "raycast_per_scan" in report:
        lines.append(f"raycast per scan: {json.dumps(report['raycast_per_scan'], default=float)}")
    return lines


def build_parser() -> command_line.Parser:
    parser = command_line.Parser(prog="ssm-bench", description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=None, help="also write the JSON here")
    parser.add_argument("--quick", action="store_true", help="10 s trials instead of 50 s")
    cli.add_list_argument(
        parser,
        "--only",
        default=None,
        choices=SECTIONS,
        metavar="SECTION",
        help=f"only these sections, of {', '.join(SECTIONS)} (default: all)",
    )
    parser.add_argument(
        "--summary", action="store_true", help="print the headline table instead of the JSON"
    )
    return parser


def main(argv=None) -> int:
    """Console entry point."""
    return command_line.main_of(build_parser(), _main, argv)


def _main(args) -> int:
    sections = tuple(args.only) if args.only else SECTIONS
    report = run(quick=args.quick, sections=sections)
    text = json.dumps(report, indent=2, default=float)
    print("\n".join(summary(report)) if args.summary else text)
    if args.out is not None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(text + "\n")
    return 0
