"""ssm-track-eval: CLEAR-MOT evaluation of the laser human tracker (NISTIR 7851 §3).

Builds the scenario's SSM diagram (``make_ssm_diagram``), simulates it one tracker period at
a time and, after every tracker tick, compares the ``tracker`` subsystem's ``tracked_objects``
output with the ``people`` ground truth at the stamp of the newest scan processed: CLEAR-MOT
(experiments.tracking.clear_mot, 0.75 m threshold) over the ground-truth people inside the
tracker's monitored region, each entry into the region a new object; MOTA, MOTP, identity
switches, misses, false positives, position and velocity RMSE (m, m/s) and the scans from a
person's first frame in the region to its first matched confirmed track.

``--all`` evaluates the five ``track_*`` scenarios and writes
track_eval_all.json and track_eval_table.md.

``--bag PATH`` runs the tracker on a ROS recording's scans instead
(experiments.tracking.bag_eval): tracks.parquet, summary.json and tracks.png
in ``--out``, with CLEAR-MOT against the recording's ground-truth topics where
it has any, and with ``--people CSV`` the confirmed-track count against a
labelled count of the people present (experiments.tracking.people_count; the
exit status is 1 if its targets are missed).

Design: docs/tracking.md (evaluation: what is compared with what, and why).
"""

import dataclasses as dc
import json
import math
from pathlib import Path
import time

import numpy as np
from scipy.optimize import linear_sum_assignment

from experiments import cli
from experiments.formatting import jsonable
from experiments.tracking.bag_eval import clear_mot, replay_recording, write_outputs
from experiments.tracking.clear_mot import ClearMot
from experiments.tracking.people_count import count_figures, read_people_count
from hardware import command_line
from hardware.rosbag import (
    LASER_SCAN,
    RecordingError,
    ground_truth_topics,
    read_poses,
    read_scans,
    topics,
)
from ssm_diagram.builder import make_ssm_diagram
from ssm_diagram.scenario import Scenario
from ssm_diagram.scenario_devices import LaserTracker
from systems import formats
from systems.formats import PERSON
from systems.geometry2d import Pose2d

ALL_SCENARIOS = (
    "track_walker_crossing",
    "track_two_crossing",
    "track_mannequin",
    "track_standing",
    "track_column_occlusion",
    "track_crowd",
)

TARGETS = {
    "mota": (">=", 0.95),
    "motp": ("<=", 0.05),
    "id_switches": ("<=", 0),
    "velocity_rmse": ("<=", 0.15),
    "max_scans_to_first_track": ("<=", 3),
}

_ENTRY_KEY = 100  # ground-truth key = person id * _ENTRY_KEY + entry number
_BIG = 1e9


def _inside(region, xy: np.ndarray) -> np.ndarray:
    xy = np.asarray(xy, float).reshape(-1, 2)
    return (
        (xy[:, 0] >= region[0])
        & (xy[:, 0] <= region[1])
        & (xy[:, 1] >= region[2])
        & (xy[:, 1] <= region[3])
    )


@dc.dataclass
class FrameRecord:
    """One evaluated frame (for track_eval_frames.csv)."""

    t: float
    stamp: float
    healthy: bool
    gt: list  # (key, x, y, vx, vy, matched hyp id or -1)
    hyps: list  # (id, x, y, vx, vy, status) status: match | fp | dont_care


class TrackEvaluator:
    """Region-aware CLEAR-MOT accumulator over frames (see docs/tracking.md, evaluation)."""

    def __init__(self, monitored_region, threshold: float = 0.75):
        self.region = [float(v) for v in monitored_region]
        self.threshold = float(threshold)
        self.metric = ClearMot(threshold)
        self._inside_before = {}  # person id -> inside the region last frame
        self._entries = {}  # person id -> entries so far
        self.dont_care = 0
        self.latency_sq_sum = 0.0
        self.latency_count = 0
        self.cruise_velocity_sq_sum = 0.0
        self.cruise_velocity_count = 0
        self.error_sum = np.zeros(2)
        self.along_sum = 0.0
        self.along_count = 0
        self.cross_sum = 0.0
        self.two_leg_dist = []

    def update(
        self,
        gt_rows: np.ndarray,
        hyp_rows: np.ndarray,
        gt_now: np.ndarray | None = None,
        gt_accel: np.ndarray | None = None,
    ):
        """One frame.

        gt_rows: people rows [valid, id, x, y, vx, vy] at the estimates' stamp
        (valid rows only); hyp_rows: tracked-object rows (formats.TRACK);
        gt_now: the same people at the output time (optional, same order);
        gt_accel: (n, 2) ground-truth accelerations (optional, same order).
        Returns (gt records, hyp records) for the frame log.
        """
        T = formats.TRACK
        P = PERSON
        ids = gt_rows[:, P["id"]].astype(int)
        gt_xy = gt_rows[:, [P["x"], P["y"]]]
        gt_v = gt_rows[:, [P["vx"], P["vy"]]]
        inside = _inside(self.region, gt_xy)
        keys = []
        for pid, ins in zip(ids, inside, strict=True):
            if ins and not self._inside_before.get(pid, False):
                self._entries[pid] = self._entries.get(pid, 0) + 1
            keys.append(pid * _ENTRY_KEY + self._entries.get(pid, 0))
        # Absent people are not in the dict, i.e. outside.
        self._inside_before = dict(zip(ids.tolist(), inside.tolist(), strict=True))
        hyp_ids = hyp_rows[:, T["id"]].astype(int)
        hyp_xy = hyp_rows[:, [T["x"], T["y"]]]
        hyp_v = hyp_rows[:, [T["vx"], T["vy"]]]
        # Don't-care hypotheses: assigned to a person outside the region.
        care = np.ones(hyp_ids.size, dtype=bool)
        if np.any(~inside) and hyp_ids.size:
            d = np.hypot(
                gt_xy[:, None, 0] - hyp_xy[None, :, 0], gt_xy[:, None, 1] - hyp_xy[None, :, 1]
            )
            ok = d <= self.threshold
            rows, cols = linear_sum_assignment(np.where(ok, d, _BIG))
            for r, c in zip(rows, cols, strict=True):
                if ok[r, c] and not inside[r]:
                    care[c] = False
        self.dont_care += int(np.count_nonzero(~care))
        gi = np.flatnonzero(inside)
        hi = np.flatnonzero(care)
        in_keys = [keys[i] for i in gi]
        matches = self.metric.update(
            in_keys, gt_xy[gi], hyp_ids[hi], hyp_xy[hi], gt_v[gi], hyp_v[hi]
        )
        hyp_of = {int(h): j for j, h in enumerate(hyp_ids)}
        for n, i in enumerate(gi):
            h = matches.get(in_keys[n])
            if h is None:
                continue
            j = hyp_of[h]
            error = hyp_xy[j] - gt_xy[i]
            self.error_sum += error
            speed = float(np.hypot(*gt_v[i]))
            if speed > 0.2:
                u = gt_v[i] / speed
                self.along_sum += float(error @ u)
                self.cross_sum += float(error[0] * -u[1] + error[1] * u[0])
                self.along_count += 1
            if gt_now is not None and gt_now[i, P["valid"]] > 0.5:
                e = hyp_xy[j] - gt_now[i, [P["x"], P["y"]]]
                self.latency_sq_sum += float(e @ e)
                self.latency_count += 1
            if gt_accel is not None and np.hypot(*gt_accel[i]) < 0.05:
                dv = hyp_v[j] - gt_v[i]
                self.cruise_velocity_sq_sum += float(dv @ dv)
                self.cruise_velocity_count += 1
        key_to_hyp = dict(matches)
        matched_hyps = set(key_to_hyp.values())
        gt_records = [
            (keys[i], *gt_xy[i], *gt_v[i], key_to_hyp.get(keys[i], -1) if inside[i] else -2)
            for i in range(ids.size)
        ]
        hyp_records = []
        for j in range(hyp_ids.size):
            status = "dont_care" if not care[j] else "match" if hyp_ids[j] in matched_hyps else "fp"
            hyp_records.append((int(hyp_ids[j]), *hyp_xy[j], *hyp_v[j], status))
        return gt_records, hyp_records

    def summary(self) -> dict:
        s = self.metric.summary()
        matches = s["matches"]
        first = {str(k): v for k, v in self.metric.scans_to_first_track().items()}
        s.update(
            {
                "threshold": self.threshold,
                "monitored_region": self.region,
                "dont_care_hypotheses": self.dont_care,
                "entries": int(sum(self._entries.values())),
                "scans_to_first_track": first,
                "position_rmse_at_output_time": (
                    math.sqrt(self.latency_sq_sum / self.latency_count)
                    if self.latency_count
                    else math.nan
                ),
                "velocity_rmse_cruise": (
                    math.sqrt(self.cruise_velocity_sq_sum / self.cruise_velocity_count)
                    if self.cruise_velocity_count
                    else math.nan
                ),
                "mean_position_error": (
                    (self.error_sum / matches).tolist() if matches else [math.nan, math.nan]
                ),
                "mean_along_track_error": (
                    self.along_sum / self.along_count if self.along_count else math.nan
                ),
                "mean_cross_track_error": (
                    self.cross_sum / self.along_count if self.along_count else math.nan
                ),
            }
        )
        return s


def evaluate(
    scenario: Scenario,
    duration: float | None = None,
    threshold: float = 0.75,
    meshcat=None,
    keep_frames: bool = False,
) -> dict:
    """Simulates the scenario and returns the evaluation summary (a JSON-able dict).

    With keep_frames the per-frame records are returned under "_frames" (a
    list of FrameRecord; not JSON-able).
    """
    if not isinstance(scenario.tracker, LaserTracker):
        raise TypeError("ssm-track-eval needs a scenario with tracker: !LaserTracker {...}")
    params = scenario.tracker.tracker
    period = params.scan_period
    end = scenario.duration if duration is None else float(duration)
    wall0 = time.perf_counter()
    ssm = make_ssm_diagram(scenario, meshcat)
    # The tracker's own output (before its processing-latency line) and the truth.
    tracker = ssm.system("tracker")
    people = ssm.system("people")
    simulator = ssm.create_simulator()
    context = simulator.get_context()
    tracker_context = tracker.GetMyContextFromRoot(context)
    tracks_port = tracker.GetOutputPort("tracked_objects")
    evaluator = TrackEvaluator(params.monitored_region, threshold)
    frames = []
    healthy_seen = False
    unhealthy = 0
    reasons = {}  # why the tracker was unhealthy (digits as #) -> frames
    last_stamp = -math.inf
    skipped = 0
    k = 0
    sim_wall = 0.0
    nrow = formats.NUM_TRACK_FIELDS
    while True:
        t = (k + 0.5) * period
        if t > end + 1e-9:
            break
        s0 = time.perf_counter()
        simulator.AdvanceTo(t)
        sim_wall += time.perf_counter() - s0
        k += 1
        stamp, healthy, rows = formats.unpack_tracks(tracks_port.Eval(tracker_context))
        rows = rows.reshape(-1, nrow)
        if not healthy_seen:
            if not healthy:
                continue
            healthy_seen = True
        if not healthy:
            unhealthy += 1
            for reason in tracker.tracker.health(tracker.get_memory(tracker_context)):
                # Counts and names vary; the reason's kind is its text without digits.
                kind = "".join("#" if c.isdigit() else c for c in reason)
                reasons[kind] = reasons.get(kind, 0) + 1
        if rows.shape[0]:
            stamp = float(rows[:, formats.TRACK["stamp"]].max())
        if not stamp > last_stamp:
            skipped += 1  # no new scan processed since the last frame
            continue
        last_stamp = stamp
        gt = people.people_at(stamp)
        present = gt[:, PERSON["valid"]] > 0.5
        gt = gt[present]
        # The truth when this output appeared (the tick), for the latency-inclusive error.
        now = people.people_at((k - 1) * period)[present]
        dt = 0.01
        ahead = people.people_at(stamp + dt)[present]
        behind = people.people_at(max(stamp - dt, 0.0))[present]
        vcols = [PERSON["vx"], PERSON["vy"]]
        accel = (ahead[:, vcols] - behind[:, vcols]) / (2 * dt)
        # A person who has just (dis)appeared has a jump in truth: no acceleration figure.
        accel[(ahead[:, PERSON["valid"]] < 0.5) | (behind[:, PERSON["valid"]] < 0.5)] = np.inf
        gt_records, hyp_records = evaluator.update(gt, rows, now, accel)
        if keep_frames:
            frames.append(FrameRecord(t, stamp, healthy, gt_records, hyp_records))
    wall = time.perf_counter() - wall0
    summary = evaluator.summary()
    result = {
        "scenario": scenario.name,
        "description": scenario.description,
        "sim_seconds": float(min(end, (k - 0.5) * period)) if k else 0.0,
        "scan_period": period,
        "frames_evaluated": summary.pop("frames"),
        "frames_without_new_scan": skipped,
        "unhealthy_frames": unhealthy,
        "unhealthy_reasons": reasons,
        "healthy_from_start": healthy_seen,
        **summary,
        "wall_seconds": wall,
        "simulation_wall_seconds": sim_wall,
    }
    result["targets"] = {name: {"op": op, "value": value} for name, (op, value) in TARGETS.items()}
    result["meets_targets"] = {
        name: _meets(result[name], op, value) for name, (op, value) in TARGETS.items()
    }
    result["all_targets_met"] = all(result["meets_targets"].values())
    if keep_frames:
        result["_frames"] = frames
    return result


def _meets(value, op, target) -> bool:
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return False
    return value >= target if op == ">=" else value <= target


def write_frames(frames: list[FrameRecord], path: Path) -> None:
    """One row per (frame, ground-truth person or hypothesis).

    For a ground-truth row, key is id * 100 + entry and match is the matched
    track id, -1 for a miss, -2 outside the monitored region (don't care). For
    a hypothesis row, key is the track id and match is match, fp or dont_care.
    """
    lines = ["t,stamp,healthy,kind,key,x,y,vx,vy,match"]
    for f in frames:
        for key, x, y, vx, vy, h in f.gt:
            lines.append(
                f"{f.t:.4f},{f.stamp:.4f},{int(f.healthy)},gt,{key},{x:.4f},{y:.4f},"
                f"{vx:.4f},{vy:.4f},{h}"
            )
        for hid, x, y, vx, vy, status in f.hyps:
            lines.append(
                f"{f.t:.4f},{f.stamp:.4f},{int(f.healthy)},hyp,{hid},{x:.4f},{y:.4f},"
                f"{vx:.4f},{vy:.4f},{status}"
            )
    path.write_text("\n".join(lines) + "\n")


TABLE_COLUMNS = (
    ("scenario", "scenario", "{}"),
    ("MOTA", "mota", "{:.3f}"),
    ("MOTP (m)", "motp", "{:.3f}"),
    ("IDSW", "id_switches", "{}"),
    ("misses", "misses", "{}"),
    ("FP", "false_positives", "{}"),
    ("GT", "num_gt", "{}"),
    ("pos RMSE (m)", "position_rmse", "{:.3f}"),
    ("vel RMSE (m/s)", "velocity_rmse", "{:.3f}"),
    ("vel RMSE cruise", "velocity_rmse_cruise", "{:.3f}"),
    ("scans to 1st track", "max_scans_to_first_track", "{}"),
    ("targets", "all_targets_met", "{}"),
    ("wall (s)", "wall_seconds", "{:.1f}"),
)


def markdown_table(results: list[dict]) -> str:
    head = "| " + " | ".join(c[0] for c in TABLE_COLUMNS) + " |"
    rule = "|" + "|".join("---" for _ in TABLE_COLUMNS) + "|"
    lines = [head, rule]
    for r in results:
        cells = []
        for _, key, fmt in TABLE_COLUMNS:
            value = r.get(key)
            if key == "all_targets_met":
                cells.append(
                    "met"
                    if value
                    else "missed: " + ", ".join(k for k, ok in r["meets_targets"].items() if not ok)
                )
            elif value is None or (isinstance(value, float) and not math.isfinite(value)):
                cells.append("n/a" if value is None or math.isnan(value) else "inf")
            else:
                cells.append(fmt.format(value))
        lines.append("| " + " | ".join(cells) + " |")
    targets = ", ".join(f"{k} {op} {v}" for k, (op, v) in TARGETS.items())
    lines.append("")
    lines.append(f"Targets: {targets}. CLEAR-MOT threshold 0.75 m, monitored region only.")
    return "\n".join(lines) + "\n"


def run_one(scenario: Scenario, duration: float | None, frames_dir: Path | None) -> dict:
    """Evaluates one scenario; writes its frame log into frames_dir."""
    result = evaluate(scenario, duration=duration, keep_frames=frames_dir is not None)
    frames = result.pop("_frames", None)
    if frames_dir is not None:
        frames_dir.mkdir(parents=True, exist_ok=True)
        write_frames(frames, frames_dir / "track_eval_frames.csv")
    return result


def build_parser() -> command_line.Parser:
    parser = command_line.Parser(prog="ssm-track-eval", description=__doc__.splitlines()[0])
    group = parser.add_mutually_exclusive_group(required=True)
    group.add_argument(
        "--scenario", metavar="NAME|FILE", help="a shipped scenario name or a YAML file"
    )
    group.add_argument("--all", action="store_true", help=f"evaluate {', '.join(ALL_SCENARIOS)}")
    group.add_argument(
        "--bag",
        type=Path,
        metavar="PATH",
        help="track the scans of a ROS recording (.bag, .db3, .mcap or a ROS 2 folder)",
    )
    parser.add_argument(
        "--topic", default=None, help="--bag: the LaserScan topic (default: the only one)"
    )
    parser.add_argument(
        "--mount",
        default="0,0,0",
        metavar="X,Y,YAW",
        help="--bag: the scanner's pose in the robot frame (m, m, rad)",
    )
    parser.add_argument(
        "--background-seconds",
        type=float,
        default=1.0,
        metavar="S",
        help="--bag: the first S seconds of scans are the background (the scene empty)",
    )
    parser.add_argument(
        "--people",
        type=Path,
        default=None,
        metavar="CSV",
        help="--bag: a labelled count of the people present (experiments.tracking.people_count)",
    )
    cli.add_overrides_argument(parser, "YAML overrides applied on top of the scenario(s)")
    cli.add_list_scenarios(parser)
    parser.add_argument(
        "--out",
        type=Path,
        default=None,
        help="directory for track_eval.json / track_eval_all.json, "
        "track_eval_table.md and per-frame CSVs (default: write nothing)",
    )
    parser.add_argument(
        "--duration",
        type=float,
        default=None,
        help="simulated seconds (default: each scenario's duration)",
    )
    parser.add_argument(
        "--json", action="store_true", help="print the results as JSON instead of the table"
    )
    return parser


def main(argv=None) -> int:
    """Console entry point."""
    return command_line.main_of(build_parser(), _main, argv)


def _mount(text: str) -> Pose2d:
    try:
        values = [float(v) for v in text.split(",")]
    except ValueError:
        values = []
    if len(values) != 3 or not all(math.isfinite(v) for v in values):
        raise command_line.UsageError(f"--mount: expected X,Y,YAW (three numbers), not {text!r}")
    return Pose2d(*values)


def _bag_topic(path: Path, topic: str | None) -> str:
    if topic is not None:
        return topic
    scans = sorted(t for t, kind in topics(path).items() if kind == LASER_SCAN)
    if len(scans) != 1:
        found = ", ".join(scans) if scans else "none"
        raise command_line.UsageError(
            f"--topic: {path} has {len(scans)} LaserScan topics ({found}); name one"
        )
    return scans[0]


def _main_bag(args) -> int:
    """ssm-track-eval --bag (module docstring)."""
    if args.out is None:
        raise command_line.UsageError("--bag needs --out DIR")
    mount = _mount(args.mount)
    if not (args.background_seconds > 0 and math.isfinite(args.background_seconds)):
        raise command_line.UsageError(
            f"--background-seconds: must be finite and > 0, not {args.background_seconds}"
        )
    try:
        people = read_people_count(args.people) if args.people is not None else None
        topic = _bag_topic(args.bag, args.topic)
        recording = read_scans(args.bag, topic)
        truths = [read_poses(args.bag, t) for t in ground_truth_topics(args.bag)]
    except (RecordingError, ValueError) as error:
        raise command_line.UsageError(str(error)) from None
    with cli.progress(
        recording.num_scans, f"track-eval {args.bag.name}", quiet=args.quiet, unit="scan"
    ) as bar:
        try:
            replay = replay_recording(recording, mount, args.background_seconds, progress=bar)
        except ValueError as error:
            raise command_line.UsageError(str(error)) from None
    extra = {"clear_mot": {truth.topic: clear_mot(replay, truth) for truth in truths}}
    met = True
    if people is not None:
        figures = count_figures(
            replay.stamps - recording.stamps[0], replay.counts, replay.rows, people
        )
        extra["people_count"] = {"file": str(args.people), **figures}
        met = all(figures["meets_targets"].values())
    summary = write_outputs(replay, args.out, extra)
    shown = {
        key: summary[key]
        for key in (
            "scans",
            "tracked_scans",
            "confirmed_per_scan_mean",
            "confirmed_per_scan_histogram",
            "distinct_ids",
            "held_ids",
            "lifetime_s",
            "seconds_per_scan",
        )
    }
    if people is not None:
        shown["people_count"] = {
            key: extra["people_count"][key]
            for key in (
                "count_agreement",
                "false_tracks_per_minute",
                "id_switches_per_person_minute",
                "meets_targets",
            )
        }
    for topic_name, figures in extra["clear_mot"].items():
        shown[f"clear_mot {topic_name}"] = {
            k: figures.get(k) for k in ("mota", "motp", "id_switches", "frames")
        }
    print(json.dumps(jsonable(shown), indent=2))
    return command_line.EXIT_PASS if met else command_line.EXIT_FAIL


def _main(args) -> int:
    if args.bag is not None:
        return _main_bag(args)
    names = ALL_SCENARIOS if args.all else (args.scenario,)
    if args.duration is not None and not (args.duration > 0 and math.isfinite(args.duration)):
        raise command_line.UsageError(f"--duration: must be finite and > 0, not {args.duration}")
    # Every scenario is loaded (and refused) before the first one runs.
    scenarios = [cli.scenario_arg(name, args.overrides) for name in names]
    for scenario in scenarios:
        if not isinstance(scenario.tracker, LaserTracker):
            raise command_line.UsageError(
                f"scenario {scenario.name}: tracker: ssm-track-eval evaluates "
                "the laser tracker (!LaserTracker), not "
                f"!{type(scenario.tracker).__name__}"
            )
    results = []
    with cli.progress(
        len(scenarios), "track-eval (scenarios)", quiet=args.quiet, unit="scenario"
    ) as bar:
        for scenario in scenarios:
            bar.set_postfix_str(scenario.name)
            frames = (
                None if args.out is None else (args.out / scenario.name if args.all else args.out)
            )
            results.append(run_one(scenario, args.duration, frames))
            bar.update(1)
    table = markdown_table(results)
    data = jsonable(results if args.all else results[0], drop_private=True)
    if args.out is not None:
        args.out.mkdir(parents=True, exist_ok=True)
        name = "track_eval_all.json" if args.all else "track_eval.json"
        (args.out / name).write_text(json.dumps(data, indent=2) + "\n")
        (args.out / "track_eval_table.md").write_text(table)
    print(json.dumps(data, indent=2) if args.json else table, end="\n" if args.json else "")
    met = all(r["all_targets_met"] for r in results)
    return command_line.EXIT_PASS if met else command_line.EXIT_FAIL
