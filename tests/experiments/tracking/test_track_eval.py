"""ssm-track-eval: the track_* scenarios, the region-aware CLEAR-MOT, a short run."""

import contextlib
import io
import json
import math

import numpy as np
import pytest

from experiments.tracking import command as track_eval
from experiments.tracking.command import ALL_SCENARIOS, TrackEvaluator, evaluate
from ssm_diagram.scenario import SCENARIO_DIR, load_scenario
from ssm_diagram.scenario_devices import LaserTracker
from systems import formats
from systems.world.people import People

REGION = [-3.0, 3.0, -3.0, 3.0]


def gt(*people):
    """People rows [valid, id, x, y, vx, vy] from (id, x, y) tuples."""
    return np.array([[1.0, pid, x, y, 0.0, 0.0] for pid, x, y in people]).reshape(-1, 6)


def hyp(*tracks):
    """Track rows (formats.TRACK) from (id, x, y) tuples."""
    rows = np.zeros((len(tracks), formats.NUM_TRACK_FIELDS))
    for row, (tid, x, y) in zip(rows, tracks, strict=True):
        row[formats.TRACK["valid"]] = 1.0
        row[formats.TRACK["id"]] = tid
        row[formats.TRACK["x"]], row[formats.TRACK["y"]] = x, y
    return rows


def test_shipped_track_scenarios_are_the_evaluated_ones():
    shipped = sorted(p.stem for p in SCENARIO_DIR.glob("track_*.yaml"))
    assert shipped == sorted(ALL_SCENARIOS)


@pytest.mark.parametrize("name", ALL_SCENARIOS)
def test_track_scenario_loads_with_an_empty_cell_while_recording(name):
    scenario = load_scenario(name)
    assert scenario.name == name
    assert isinstance(scenario.tracker, LaserTracker)
    config = scenario.tracker
    recording_ends = (
        config.record_background_at
        + (config.tracker.background_frames + 2) * config.tracker.scan_period
    )
    assert scenario.people
    for person in scenario.people:
        assert person.start_time >= 0.5 > recording_ends
    people = People(scenario.people)
    assert not np.any(people.people_at(recording_ends)[:, 0])
    # Someone is inside the monitored region at some time.
    ts = np.arange(0.0, scenario.duration, 0.1)
    inside = [
        track_eval._inside(
            config.tracker.monitored_region,
            people.people_at(t)[people.people_at(t)[:, 0] > 0.5][:, 2:4],
        )
        for t in ts
    ]
    assert any(np.any(i) for i in inside)


def test_evaluator_ignores_people_outside_the_region_and_reentries():
    e = TrackEvaluator(REGION)
    e.update(gt((1, -3.4, 1.0)), hyp())  # outside, untracked: fine
    e.update(gt((1, -3.2, 1.0)), hyp((7, -3.1, 1.0)))  # outside, tracked: don't care
    e.update(gt((1, -2.9, 1.0)), hyp())  # inside, untracked: a miss
    e.update(gt((1, -2.8, 1.0)), hyp((7, -2.8, 1.0)))
    e.update(gt((1, 3.2, 1.0)), hyp())  # left
    e.update(gt((1, 2.9, 1.0)), hyp((9, 2.9, 1.0)))  # back in, new id: no switch
    e.update(gt((1, 2.8, 1.0)), hyp((9, 2.8, 1.0), (10, 0.0, 0.0)))  # a false positive
    s = e.summary()
    assert s["num_gt"] == 4 and s["matches"] == 3 and s["misses"] == 1
    assert s["false_positives"] == 1 and s["id_switches"] == 0
    assert s["dont_care_hypotheses"] == 1 and s["entries"] == 2
    assert s["scans_to_first_track"] == {"101": 1, "102": 0}
    assert s["mota"] == pytest.approx(1 - 2 / 4)


def test_evaluator_counts_an_identity_switch_within_one_stay():
    e = TrackEvaluator(REGION)
    e.update(gt((1, 0.0, 0.0)), hyp((3, 0.02, 0.0)))
    e.update(gt((1, 0.1, 0.0)), hyp((4, 0.1, 0.03)))
    s = e.summary()
    assert s["id_switches"] == 1 and s["matches"] == 2
    assert s["motp"] == pytest.approx(0.025)


@pytest.fixture(scope="module")
def short_run(tmp_path_factory):
    """ssm-track-eval on the first 4 s of track_walker_crossing, as run from the CLI."""
    out = tmp_path_factory.mktemp("track_eval")
    stdout = io.StringIO()
    with contextlib.redirect_stdout(stdout):
        code = track_eval.main(
            ["--scenario", "track_walker_crossing", "--duration", "4", "--out", str(out), "--json"]
        )
    return code, json.loads(stdout.getvalue()), out


def test_short_walker_crossing_meets_the_targets(short_run):
    code, result, _ = short_run
    assert result["sim_seconds"] == pytest.approx(4.0, abs=0.03)
    assert result["entries"] == 1
    assert result["num_gt"] > 40  # the walker was inside for > 1 s
    assert result["mota"] >= 0.95, result
    assert result["id_switches"] == 0, result
    assert result["motp"] <= 0.05, result
    assert result["max_scans_to_first_track"] <= 3, result
    assert result["unhealthy_frames"] == 0
    assert code == (0 if result["all_targets_met"] else 1)


def test_json_has_the_keys(short_run):
    _, result, out = short_run
    written = json.loads((out / "track_eval.json").read_text())
    assert written == result
    for key in (
        "scenario",
        "mota",
        "motp",
        "id_switches",
        "misses",
        "false_positives",
        "num_gt",
        "matches",
        "position_rmse",
        "velocity_rmse",
        "max_scans_to_first_track",
        "scans_to_first_track",
        "monitored_region",
        "threshold",
        "frames_evaluated",
        "wall_seconds",
        "targets",
        "meets_targets",
        "all_targets_met",
    ):
        assert key in result, key
    assert result["threshold"] == 0.75
    assert (out / "track_eval_frames.csv").read_text().startswith("t,stamp,")


def test_a_miscalibrated_tracker_scores_badly():
    # The tracker believes R is 0.3 m off W: every estimate is 0.3 m off the truth.
    scenario = load_scenario(
        "track_walker_crossing",
        "{tracker: !LaserTracker {tracker_to_robot: {x: 0.3}, registration_check: warn}}",
    )
    result = evaluate(scenario, duration=3.0)
    assert result["motp"] == pytest.approx(0.3, abs=0.03)
    assert not result["meets_targets"]["motp"]
    assert math.isfinite(result["velocity_rmse"])


def test_markdown_table_lists_every_scenario():
    rows = [
        {
            "scenario": "s1",
            "mota": 1.0,
            "motp": 0.01,
            "id_switches": 0,
            "misses": 0,
            "false_positives": 0,
            "num_gt": 5,
            "position_rmse": 0.01,
            "velocity_rmse": 0.1,
            "velocity_rmse_cruise": float("nan"),
            "max_scans_to_first_track": 1,
            "all_targets_met": False,
            "meets_targets": {"mota": True, "motp": False},
            "wall_seconds": 1.0,
        }
    ]
    table = track_eval.markdown_table(rows)
    assert "| s1 | 1.000 | 0.010 |" in table and "missed: motp" in table


# track_crowd: ten walkers in lanes 0.6 m apart pass each other shoulder to shoulder.
CROWD_OLD_PAIRING = "{tracker: !LaserTracker {tracker: {pairing_track_separation: 0}}}"


def _crowd_bounds_met(result) -> bool:
    """The crowd's figures: every frame healthy, so never more confirmed tracks than
    max_objects = 10 = the people; MOTA >= 0.95; false positives below 1 % of the
    ground-truth objects; at most one identity switch."""
    return (
        result["unhealthy_frames"] == 0
        and result["mota"] >= 0.95
        and result["false_positives"] <= 0.01 * result["num_gt"]
        and result["id_switches"] <= 1
    )


@pytest.fixture(scope="module")
def crowd():
    scenario = load_scenario("track_crowd")
    assert len(scenario.people) == 10 == scenario.tracker.max_objects
    return evaluate(scenario, keep_frames=True)


def test_a_crowd_of_ten_gives_ten_tracks_and_stays_healthy(crowd):
    result = dict(crowd)
    frames = result.pop("_frames")
    assert result["healthy_from_start"] and result["unhealthy_reasons"] == {}, result
    assert _crowd_bounds_met(result), result
    # All ten inside the monitored region: ten tracks, one per person, in nearly every frame
    # (a walker may be missed for a scan while a neighbour hides its legs).
    all_in = [f for f in frames if sum(1 for g in f.gt if g[-1] != -2) == 10]
    assert len(all_in) > 150
    counts = np.array([len(f.hyps) for f in all_in])
    assert counts.max() <= 10
    assert np.mean(counts == 10) >= 0.95
    assert not any(h[-1] == "fp" for f in all_in for h in f.hyps)


def test_a_crowd_paired_by_leg_distance_alone_makes_phantoms_and_says_why():
    """Without the tracks guiding the leg pairing, legs of neighbours pair into phantom
    people between them: more confirmed tracks than max_objects, the tracker unhealthy,
    and the trial output says why."""
    result = evaluate(load_scenario("track_crowd", CROWD_OLD_PAIRING))
    assert not _crowd_bounds_met(result), result
    assert result["unhealthy_frames"] > 0
    assert any("exceed max_objects=##" in reason for reason in result["unhealthy_reasons"])
