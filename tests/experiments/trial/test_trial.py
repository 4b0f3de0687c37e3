"""End-to-end tests of experiments.trial.command: the §9 trials in the whole SSM diagram.

The full static ISO 13855 trial runs once per session (conftest.static_trial); every other
trial here is at most 3 simulated seconds.
"""

import json
from pathlib import Path

import numpy as np
import pandas as pd
from pydrake.geometry import Meshcat, MeshcatParams
import pytest

from experiments.trial import command as trial
from experiments.trial.plots import distance_phrase, trial_title
from ssm_diagram.scenario import load_scenario, shipped_scenarios
from systems.formats import Command, StopReason

SUMMARY_KEYS = {
    "scenario",
    "mode",
    "parameters",
    "pause_threshold_m",
    "contact_threshold_m",
    "stops",
    "min_distance_m",
    "min_distance_while_moving_m",
    "events",
    "verdict",
    "verdict_reasons",
    "sim_seconds",
    "wall_seconds",
    "timing_budget",
}
SECTION_9 = ("static_iso13855", "dynamic_0p5", "dynamic_1p0", "dynamic_2p0")
EVENT_KEYS = {
    "number",
    "t_cross_s",
    "t_stop_issued_s",
    "t_rest_s",
    "min_distance_m",
    "min_distance_while_moving_m",
    "verdict",
}


def _crossing_time(t, distance, level, start):
    """The interpolated time the distance first falls below `level` at or after index start."""
    i = start + int(np.argmax(distance[start:] < level))
    assert distance[i] < level <= distance[i - 1]
    return t[i - 1] + (distance[i - 1] - level) / (distance[i - 1] - distance[i]) * (
        t[i] - t[i - 1]
    )


def _event_slice(t, event):
    return (t >= event["t_start_s"] - 1e-9) & (t <= event["t_end_s"] + 1e-9)


# --- The full static trial ------------------------------------------------------------------


@pytest.mark.parametrize("trial_fixture", ["static_trial", "laser_static_trial"])
def test_static_trial_passes_with_four_stops(trial_fixture, request):
    static_trial = request.getfixturevalue(trial_fixture)
    summary = static_trial.summary
    assert SUMMARY_KEYS <= set(summary)
    assert summary["scenario"] == static_trial.scenario.name
    assert summary["mode"] == "static"
    assert summary["verdict"] == "pass", summary["verdict_detail"]
    assert summary["verdict_reasons"] == []
    # What the pass rests on: the robot moved with the mannequin within S, kept out of the
    # contact threshold, and ran its task.
    detail = summary["verdict_detail"]
    assert detail["n_moving_within_separation_samples"] > 0
    assert summary["productivity"]["cycles_completed"] >= 1
    assert summary["stop_issued_fraction"] <= summary["max_stop_issued_fraction"]
    assert summary["contact_threshold_m"] < summary["min_distance_while_moving_m"] < 2.15
    assert summary["pause_threshold_m"] == pytest.approx(2.15)
    assert summary["contact_threshold_m"] == pytest.approx(1.15)
    assert len(summary["events"]) == 4
    assert summary["stops"] == 4
    assert summary["sim_seconds"] == pytest.approx(static_trial.scenario.duration)
    assert summary["wall_seconds"] > 0
    for number, event in enumerate(summary["events"], start=1):
        assert EVENT_KEYS <= set(event) and "index" not in event
        assert event["number"] == number
        assert event["verdict"] == "pass"
        assert event["min_distance_while_moving_m"] > summary["contact_threshold_m"]
        assert event["min_distance_while_moving_m"] >= summary["min_distance_while_moving_m"]
    # The mannequin does come inside the contact threshold: the pass is not vacuous.
    assert summary["min_distance_m"] < summary["contact_threshold_m"]
    assert summary["parameters"]["K_H_mps"] == 2.0
    assert summary["parameters"]["T_R_s"] == 0.41
    assert summary["timing_budget"]["warnings"] == []
    assert summary["timing_budget"]["T_R_model_s"] < summary["parameters"]["T_R_s"]


def test_static_trial_stops_are_issued_promptly(static_trial):
    """Each stop is issued within the human-path sampling and latency of the S crossing.

    Bound: controller period + tracker latency + scan period + 2 delay_resolution (the tracker
    link's sampling and the command-visible sample), plus one log period: the crossing is
    interpolated from the 100 Hz ground-truth log, but the issue time is the first logged
    sample with STOP, which is up to one log period after the controller tick that issued it.
    """
    scenario, series = static_trial.scenario, static_trial.series
    t, distance = series["t"], series["distance"]
    bound = (
        scenario.ssm.period
        + scenario.tracker.latency
        + 1.0 / scenario.tracker.rate_hz
        + 2 * scenario.delay_resolution
        + 1.0 / scenario.log_rate_hz
    )
    for event in static_trial.summary["events"]:
        start = int(np.searchsorted(t, event["t_start_s"] - 1e-9))
        t_cross = _crossing_time(t, distance, 2.15, start)
        assert t_cross <= event["t_cross_s"] + 1e-9
        issued = event["t_stop_issued_s"]
        assert issued is not None
        assert issued - t_cross <= bound, event
        # Not early either: the robot was cruising until the crossing, and the stop is for
        # separation (the controller sees the robot up to ~60 ms late, 3 cm at 0.5 m/s).
        assert issued >= t_cross - 0.05, event
        assert event["speed_at_cross_mps"] == pytest.approx(
            scenario.interface.programmed_speed, rel=0.02
        )
        i = int(np.searchsorted(t, issued - 1e-9))
        assert series["command"][i] == Command.STOP
        assert series["reason"][i] == StopReason.SEPARATION


@pytest.mark.parametrize("trial_fixture", ["static_trial", "laser_static_trial"])
def test_static_trial_robot_is_at_rest_before_contact(trial_fixture, request):
    static_trial = request.getfixturevalue(trial_fixture)
    scenario, series = static_trial.scenario, static_trial.series
    t, distance = series["t"], series["distance"]
    speed = np.abs(series["tcp_velocity"])
    moving = scenario.verdict.moving_speed
    for event in static_trial.summary["events"]:
        inside = _event_slice(t, event)
        below_contact = inside & (distance < 1.15)
        assert below_contact.any(), "the mannequin reaches the contact zone in every event"
        t_contact = t[below_contact][0]
        assert event["t_rest_s"] is not None
        assert event["t_rest_s"] < t_contact
        assert np.all(speed[below_contact] <= moving)
        assert event["min_distance_m"] < 1.15


def test_static_trial_stop_profile_is_fig9_shaped(static_trial):
    """Constant speed through the reaction interval, then a ramp at the stop deceleration."""
    scenario, series = static_trial.scenario, static_trial.series
    t = series["t"]
    speed = np.abs(series["tcp_velocity"])
    interface = scenario.interface
    v0 = interface.programmed_speed
    for event in static_trial.summary["events"]:
        issued = event["t_stop_issued_s"]
        # Until the command has crossed the link and the respond phase is over, the robot runs
        # as programmed (the speed ripples by < 1 % with the interface's 4 ms interpolation).
        ramp_start = issued + scenario.command_link_latency + interface.respond_delay
        cruise = (t >= event["t_cross_s"]) & (t <= ramp_start)
        assert cruise.sum() >= 10
        np.testing.assert_allclose(speed[cruise], v0, rtol=0.02)
        # Then, within a poll and an update tick, a linear ramp to rest.
        latest_start = ramp_start + interface.poll_period + interface.update_period + 0.02
        after = (t > ramp_start) & (t <= latest_start + v0 / interface.stop_deceleration + 0.1)
        ramp = after & (speed <= 0.9 * v0) & (speed >= 0.1 * v0)
        first_low = np.flatnonzero(after & (speed < 0.1 * v0))[0]
        ramp &= np.arange(t.size) < first_low
        assert ramp.sum() >= 5
        assert t[ramp][0] <= latest_start + 0.1 * v0 / interface.stop_deceleration
        slope, _ = np.polyfit(t[ramp], speed[ramp], 1)
        assert -slope == pytest.approx(interface.stop_deceleration, rel=0.15)
        assert event["deceleration_mps2"] == pytest.approx(interface.stop_deceleration, rel=0.15)
        # The fitted line explains the ramp: it is straight, not a curve.
        residual = speed[ramp] - np.polyval(np.polyfit(t[ramp], speed[ramp], 1), t[ramp])
        assert np.abs(residual).max() < 0.05 * v0
        # Reaction interval (to the knee of the ramp fit): at least the respond delay.
        assert (
            interface.respond_delay
            <= event["reaction_interval_knee_s"]
            <= (ramp_start - event["t_cross_s"] + interface.poll_period + 0.03)
        )


@pytest.mark.parametrize("trial_fixture", ["static_trial", "laser_static_trial"])
def test_static_trial_outputs(trial_fixture, request):
    static_trial = request.getfixturevalue(trial_fixture)
    out = static_trial.out_dir
    summary = json.loads((out / "summary.json").read_text())
    assert summary["verdict"] == "pass"
    assert summary["stops"] == 4
    assert len(summary["events"]) == 4
    table = pd.read_csv(out / "timeseries.csv")
    assert {
        "t_s",
        "tcp_velocity_mps",
        "distance_m",
        "pause_threshold_m",
        "command",
        "reason",
    } <= set(table.columns)
    times = table["t_s"].to_numpy()
    assert (len(times) - 1) / (times[-1] - times[0]) >= 100.0 - 1e-6
    assert np.all(np.diff(times) > 0)
    # Names, not codes; no sentinels (nobody in view is an empty cell, NaN here).
    assert set(table["command"]) <= {"RESUME", "SLOW", "STOP"}
    assert "SEPARATION" in set(table["reason"]) and table["reason"].iloc[0] == "STARTUP"
    distance = table["distance_m"].to_numpy()
    assert np.isnan(distance[0]) and np.nanmax(distance) < 100.0
    assert not np.isinf(table.select_dtypes("number").to_numpy()).any()
    parquet = pd.read_parquet(out / "timeseries.parquet")
    pd.testing.assert_frame_equal(parquet, table, check_exact=False, rtol=1e-5)
    assert summary["stop_reasons"]["SEPARATION"]["count"] == 4
    assert [e["number"] for e in summary["events"]] == [1, 2, 3, 4]
    assert (out / "trial.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert not (out / "recording.html").exists()  # no Meshcat in this run


def test_every_stop_reason_that_occurred_is_in_stop_reasons(laser_static_trial):
    """Reasons that change while a stop holds (start-up, then TRACKER_UNHEALTHY until the
    tracker is warm, then LATCHED) are there too, each with its stretches and its time."""
    summary, series = laser_static_trial.summary, laser_static_trial.series
    stopped = series["command"] == Command.STOP
    seen = {StopReason(int(r)).name for r in np.unique(series["reason"][stopped])}
    assert "TRACKER_UNHEALTHY" in seen
    assert set(summary["stop_reasons"]) == seen
    span = np.diff(series["t"], append=series["t"][-1])
    for name, entry in summary["stop_reasons"].items():
        here = stopped & (series["reason"] == StopReason[name])
        assert entry["duration_s"] == pytest.approx(span[here].sum())
        starts = here & ~np.concatenate([[False], here[:-1]])
        assert entry["count"] == int(starts.sum()) >= 1
    total = sum(entry["duration_s"] for entry in summary["stop_reasons"].values())
    assert total == pytest.approx(span[stopped].sum())
    durations = [entry["duration_s"] for entry in summary["stop_reasons"].values()]
    assert durations == sorted(durations, reverse=True)


def test_the_console_and_the_plot_lead_with_the_min_distance_while_moving(laser_static_trial):
    summary = laser_static_trial.summary
    moving, overall = summary["min_distance_while_moving_m"], summary["min_distance_m"]
    assert overall < summary["contact_threshold_m"] < moving  # closest with the robot at rest
    lines = trial.summary_lines(summary)
    assert lines[2] == (
        f"  min distance while moving {moving:.3f} m vs contact threshold 1.150 m; "
        f"overall min distance (robot at rest) {overall:.3f} m"
    )
    events = [line for line in lines if line.startswith("  event ")]
    for event, line in zip(summary["events"], events, strict=True):
        assert line.startswith(f"  event {event['number']}: crossed S at ")
        assert (
            f"min distance while moving {event['min_distance_while_moving_m']:.3f} m vs contact "
            f"threshold 1.150 m; overall min distance (robot at rest) "
            f"{event['min_distance_m']:.3f} m: pass"
        ) in line
    title = trial_title(summary).splitlines()
    assert title == [
        "static_iso13855 (static): verdict PASS",
        (
            f"min distance while moving {moving:.2f} m vs contact threshold 1.15 m; "
            f"overall min distance (robot at rest) {overall:.2f} m"
        ),
    ]


def test_overall_min_distance_is_not_called_at_rest_when_it_was_reached_moving():
    assert distance_phrase(0.9, 0.9, 1.15) == (
        "min distance while moving 0.900 m vs contact threshold 1.150 m; "
        "overall min distance 0.900 m"
    )
    assert distance_phrase(None, 0.6, 1.15, nd=2).startswith("min distance while moving n/a m")
    assert "(robot at rest) 0.60 m" in distance_phrase(None, 0.6, 1.15, nd=2)


# A scanner moved 1 m toward the robot with its registration left where it was: the tracker
# maps its points 1 m off, the background no longer matches and the robot is held all along.
MOVED_SCANNER = (
    "{tracker: !LaserTracker {registration: {a: {x: -2.5, y: 0.35, yaw: 0.0}}, "
    "scanners: {a: {mount_x: -1.5}}}}"
)


def test_a_scanner_moved_without_its_registration_is_refused(tmp_path, capsys):
    """The occluded-space reasoning trusts the registration: a simulated scanner 1 m from where
    the tracker believes it is, is a configuration error; with registration_check: warn the
    trial runs, and the robot never moves within the contact threshold."""
    code = trial.main(["--no-recording", "--duration", "8", "--out", str(tmp_path), "--set",
                       MOVED_SCANNER])  # fmt: skip
    assert code == 2
    error = capsys.readouterr().err.strip().splitlines()
    assert len(error) == 1 and "registration.a must be within" in error[0], error
    warned = MOVED_SCANNER.replace("{registration:", "{registration_check: warn, registration:")
    code = trial.main(
        ["--no-recording", "--duration", "8", "--out", str(tmp_path), "--set", warned]
    )
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["verdict"] in ("pass", "inconclusive")
    assert summary["verdict_detail"]["n_violation_samples"] == 0


OUTPUTS_DOC = Path(__file__).resolve().parents[3] / "docs" / "outputs.md"
JSON_TYPES = {
    "string": str,
    "number": (int, float),
    "integer": int,
    "boolean": bool,
    "list of strings": list,
}


def _documented(section: str) -> dict[str, str]:
    """The first column of docs/outputs.md's table under ``## `section` `` -> its second."""
    text = OUTPUTS_DOC.read_text().split(f"## `{section}`", 1)[1].split("\n## ", 1)[0]
    rows = [line.split("|")[1:-1] for line in text.splitlines() if line.startswith("| `")]
    return {cells[0].strip().strip("`"): cells[1].strip() for cells in rows}


def _fields(value, path: str = ""):
    """(path, leaf value) of every field of a summary: a.b for objects, a[].b for the
    elements of a list of objects, <REASON> for each stop reason."""
    if isinstance(value, dict):
        for key, item in value.items():
            name = "<REASON>" if path == "stop_reasons" else key
            yield from _fields(item, f"{path}.{name}" if path else name)
    elif isinstance(value, list) and value and isinstance(value[0], dict):
        for item in value:
            yield from _fields(item, f"{path}[]")
    else:
        yield path, value


def test_summary_json_and_the_csv_are_what_docs_outputs_md_says(laser_static_trial):
    summary = json.loads((laser_static_trial.out_dir / "summary.json").read_text())
    documented = _documented("summary.json")
    seen = {}
    for path, value in _fields(summary):
        seen.setdefault(path, []).append(value)
    assert sorted(set(seen) - set(documented)) == [], "undocumented fields"
    assert sorted(set(documented) - set(seen)) == [], "documented fields missing"
    for path, values in seen.items():
        kind = documented[path]
        nullable = kind.endswith(" or null")
        expected = JSON_TYPES[kind.removesuffix(" or null")]
        for value in values:
            assert (value is None and nullable) or (
                isinstance(value, expected) and isinstance(value, bool) == (expected is bool)
            ), (path, kind, value)
    header = (laser_static_trial.out_dir / "timeseries.csv").read_text().splitlines()[0]
    assert header.split(",") == list(_documented("timeseries.csv"))


# --- Short trials ---------------------------------------------------------------------------

# A mannequin approaching at the K_H of eq. (1) that reaches the contact zone within 3 s; the
# robot resumes at about 1.1 s (start-up dwell) and drives towards it.
FAST_APPROACH = (
    "people: [{id: 1, kind: mannequin, start_time: 1.2, waypoints: [[0.6, 4.0], "
    "[0.6, 1.6]], speeds: [2.0], dwells: [0.0], acceleration: 4.0}]"
)
# S tiny (T_R = 0, K_H ~ 0, C_H ~ 0), with C_R raised so that the contact threshold stays
# C_H + C_R = 1.15 m: the controller waits until the mannequin is almost on the robot.
NO_SSM = "ssm: {reaction_time: 0.0, human_speed: 0.01, human_margin: 0.01, robot_margin: 1.14}"


def _short_trial(overrides: str, duration: float = 3.0):
    scenario = load_scenario("static_iso13855", overrides)
    return scenario, trial.run_trial(scenario, duration=duration)


def test_positive_control_fast_approach_stops_in_time():
    _scenario, result = _short_trial("{" + FAST_APPROACH + "}")
    summary = result.summary
    # No contact: the robot moved with the mannequin within S and was at rest before it came
    # inside the contact threshold. In 3 s the robot completes no task cycle, so the trial
    # is inconclusive for that reason alone, not a pass.
    assert summary["verdict"] == "inconclusive", summary["verdict_detail"]
    assert summary["verdict_reasons"] == ["the robot completed no task cycle"]
    assert summary["verdict_detail"]["n_violation_samples"] == 0
    assert summary["verdict_detail"]["n_moving_within_separation_samples"] > 0
    assert summary["min_distance_while_moving_m"] > summary["contact_threshold_m"]
    assert summary["stops"] == 1
    assert summary["min_distance_m"] < 1.15  # it did get close, with the robot at rest
    assert summary["productivity"]["throughput_kept"] is None


def test_negative_control_without_ssm_fails():
    _scenario, result = _short_trial("{" + FAST_APPROACH + ", " + NO_SSM + "}")
    summary = result.summary
    assert summary["pause_threshold_m"] < 0.05
    assert summary["contact_threshold_m"] == pytest.approx(1.15)
    assert summary["verdict"] == "fail"
    detail = summary["verdict_detail"]
    # A contact fails, although the run is also short of a task cycle.
    assert summary["verdict_reasons"] == ["robot moving below the contact threshold"]
    assert summary["productivity"]["cycles_completed"] == 0
    assert detail["n_violation_samples"] > 10
    assert summary["min_distance_while_moving_m"] < 1.15
    series = result.series
    violation = (series["distance"] < 1.15) & (np.abs(series["tcp_velocity"]) > 0.1)
    assert violation.any()


@pytest.mark.parametrize("name", shipped_scenarios())
def test_every_shipped_scenario_runs(name):
    scenario = load_scenario(name)
    result = trial.run_trial(scenario, duration=2.0)
    summary = result.summary
    assert SUMMARY_KEYS <= set(summary)
    assert summary["scenario"] == name
    assert summary["mode"] == scenario.ssm.mode
    assert summary["sim_seconds"] == pytest.approx(2.0)
    # 2 s is no task cycle: never a pass, and no contact either.
    assert summary["verdict"] == "inconclusive"
    assert "the robot completed no task cycle" in summary["verdict_reasons"]
    assert summary["verdict_detail"]["n_violation_samples"] == 0
    assert not summary["verdict_detail"]["unresolved_gap"]
    assert len(result.series["t"]) == 201
    assert np.all(np.isfinite(result.series["tcp_x"]))
    # The robot starts under the start-up stop, and the SSM is past start-up within the 2 s
    # with inputs it can use (it may well be stopping for somebody by then).
    reason = result.series["reason"]
    assert result.series["command"][0] == Command.STOP
    assert reason[0] == StopReason.STARTUP
    assert reason[-1] not in (
        StopReason.STARTUP,
        StopReason.INVALID_INPUT,
        StopReason.INTERNAL_ERROR,
    )
    if name in SECTION_9:  # nobody is near the robot in the first 2 s of the §9 trials
        assert result.series["command"][-1] == Command.RESUME


def test_meshcat_recording(tmp_path):
    meshcat = Meshcat(MeshcatParams(host="localhost", port=0))
    scenario = load_scenario("static_iso13855")
    result = trial.run_trial(scenario, duration=0.3, meshcat=meshcat, out_dir=tmp_path)
    assert result.summary["sim_seconds"] == pytest.approx(0.3)
    html = (tmp_path / "recording.html").read_text()
    assert "data:application/octet-binary;base64" in html
    for name in ("summary.json", "timeseries.csv", "trial.png"):
        assert (tmp_path / name).stat().st_size > 0


def test_cli_smoke(tmp_path, capsys):
    code = trial.main(
        [
            "--no-recording",
            "--duration",
            "2",
            "--out",
            str(tmp_path),
            "--set",
            "{log_rate_hz: 200.0}",
        ]
    )
    assert code == 1  # 2 s hold no task cycle: inconclusive, which exits 1 like a fail
    printed = capsys.readouterr().out
    assert "verdict INCONCLUSIVE" in printed
    assert "  inconclusive: the robot completed no task cycle" in printed.splitlines()
    assert "S = 2.150 m" in printed
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["scenario"] == "static_iso13855"
    assert summary["sim_seconds"] == pytest.approx(2.0)
    rows = (tmp_path / "timeseries.csv").read_text().splitlines()
    assert len(rows) == 1 + 401  # header + 200 Hz for 2 s
    assert "Meshcat" not in printed and "http" not in printed
    assert "min distance while moving" in printed
    assert (tmp_path / "trial.png").exists()
    assert not (tmp_path / "recording.html").exists()


def test_cli_exit_code_follows_the_verdict(tmp_path):
    overrides = "{" + FAST_APPROACH + ", " + NO_SSM + "}"
    code = trial.main(
        ["--no-recording", "--duration", "3", "--out", str(tmp_path), "--set", overrides]
    )
    assert code == 1
    assert json.loads((tmp_path / "summary.json").read_text())["verdict"] == "fail"


def test_static_summary_reports_the_static_and_the_controller_separation(static_trial):
    summary = static_trial.summary
    assert summary["static_separation_m"] == pytest.approx(2.15)
    # The static S is above the contact floor (1.38 m), so the controller's S(t) is 2.15 m.
    assert summary["separation_m"]["min_m"] == pytest.approx(2.15)
    assert summary["separation_m"]["max_m"] == pytest.approx(2.15)
    for event in summary["events"]:
        assert event["separation_at_stop_m"] == pytest.approx(2.15)
        assert not event["stop_held_over"] and event["measurable"]
    # Any robot point moving counts: the series has the fastest point's speed.
    series = static_trial.series
    assert np.all(series["robot_speed"] >= np.abs(series["tcp_velocity"]) - 1e-12)


def test_dynamic_cli_reports_s_of_t_and_no_static_pause_threshold(tmp_path, capsys):
    code = trial.main(
        [
            "--no-recording",
            "--scenario",
            "dynamic_0p5",
            "--duration",
            "3",
            "--out",
            str(tmp_path),
            "--set",
            "{tracker: !OracleTracker {}}",
        ]
    )
    assert code == 1  # inconclusive: no task cycle in 3 s
    printed = capsys.readouterr().out
    assert "pause threshold" not in printed
    summary = json.loads((tmp_path / "summary.json").read_text())
    S = summary["separation_m"]
    assert (
        f"dynamic S(t) {S['min_m']:.3f}..{S['max_m']:.3f} m (static eq. (1) would give 2.150 m)"
    ) in printed
    assert summary["pause_threshold_m"] is None
    assert summary["static_separation_m"] == pytest.approx(2.15)
    # The mannequin walks in at 1 m/s from t = 2 s: S is at least the contact floor (1.38 m)
    # and at most eq. (1) for it, 1.64 m.
    assert 1.38 - 1e-9 <= S["min_m"] <= S["max_m"] <= 1.64 + 1e-6
    assert (tmp_path / "trial.png").stat().st_size > 0


def test_describe_separation():
    static = {
        "pause_threshold_m": 2.15,
        "static_separation_m": 2.15,
        "separation_m": {"min_m": 2.15, "max_m": 2.15},
    }
    assert trial.describe_separation(static) == "pause threshold S = 2.150 m"
    dynamic = {
        "pause_threshold_m": None,
        "static_separation_m": 2.15,
        "separation_m": {"min_m": 1.38, "max_m": 2.4},
    }
    assert trial.describe_separation(dynamic).startswith("dynamic S(t) 1.380..2.400 m")
    nobody = {
        "pause_threshold_m": None,
        "static_separation_m": 2.15,
        "separation_m": {"min_m": None, "max_m": None},
    }
    assert "never evaluated" in trial.describe_separation(nobody)


def test_print_config_shows_the_effective_scenario(capsys):
    assert trial.main(["--print-config", "--set", "{duration: 7.5, ssm: {mode: dynamic}}"]) == 0
    printed = capsys.readouterr().out
    assert "duration: 7.5" in printed and "mode: dynamic" in printed
    assert "name: static_iso13855" in printed
