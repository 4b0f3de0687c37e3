"""ssm-validate: one short IMS-measured trial, analysed from its logs alone."""

import copy
import dataclasses as dc
import inspect
import math

import numpy as np
import pytest

from experiments.validate import command as validate
from experiments.validate.analysis import (
    OVERSHOOT,
    RESTART,
    TrialLogs,
    analyse_trial,
    contact_margin,
)
from experiments.validate.campaign import (
    DEFAULT_TRIALS,
    OVERSHOOT_OUTCOME,
    SLOW_PUSH,
    STOP,
    Row,
    default_rows,
    eq1_terms,
    explain_agreement,
    judge,
    outcome,
    row_scenario,
)
from experiments.validate.config import AnalysisSettings, load_validate_config
from experiments.validate.plots import closeup_event, plot_validate_trial
from experiments.validate.recording import events_duration, record_trial, trial_scenario
from experiments.validate.report import campaign_markdown, comparison_table, summary_markdown
from experiments.validate.sources import NIST_SOURCES, SOURCES, apply_sources, remove_sources
import robot_models
from ssm_diagram.models import make_robot_plant
from ssm_diagram.scenario import SCENARIO_DIR, load_scenario
from ssm_diagram.timing import timing_budget
from systems.instruments.ims import ImsConfig
from systems.robot.kinematics import RobotKinematics

SECTION9 = {  # the validation scenarios and the §9 trials they are built on
    "nist_static": "static_iso13855",
    "nist_0p5": "dynamic_0p5",
    "nist_1p0": "dynamic_1p0",
    "nist_2p0": "dynamic_2p0",
}

EVENT_KEYS = {
    "t_cross_s",
    "reaction_interval_s",
    "deceleration_mps2",
    "t_rest_s",
    "min_distance_m",
    "stopped_before_contact",
    "speed_at_contact_mps",
    "verdict",
}


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    config = load_validate_config()
    # The campaign's nist_static row, with two approach events.
    scenario = trial_scenario("nist_static", events=2)
    trial = record_trial(scenario, config)
    path = tmp_path_factory.mktemp("validate") / "logs.npz"
    trial.logs.save(path)
    analysis = analyse_trial(TrialLogs.load(path), scenario, config.analysis)
    return scenario, config, trial, analysis, path


def test_analysis_reads_only_logs_scenario_and_settings():
    assert list(inspect.signature(analyse_trial).parameters) == ["logs", "scenario", "settings"]
    assert {f.name for f in dc.fields(TrialLogs)} == {
        "ims",
        "robot",
        "calibration_ims",
        "calibration_robot",
    }
    # The settings carry the hand-entered overlay, never the device model (true frame, epochs).
    types = {f.type for f in dc.fields(AnalysisSettings)}
    assert not any("ImsConfig" in str(t) or "RobotLogConfig" in str(t) for t in types)
    assert not {"ims_frame", "gripper_target", "clock_epoch"} & {
        f.name for f in dc.fields(AnalysisSettings)
    }


def test_short_trial_produces_the_table(recorded):
    scenario, _, trial, analysis, _ = recorded
    s = analysis["summary"]
    assert s["verdict"] == "pass" and s["n_events"] == 2
    event = closeup_event(s)
    assert EVENT_KEYS <= set(event)
    assert event["stopped_before_contact"] and event["verdict"] == "pass"
    # §9 static trial: S = 2.15 m, contact 1.15 m. The gripper is the robot point nearest the
    # mannequin, so its distance crosses S with the robot at its programmed speed, and Fig. 9's
    # shape follows: constant speed over the reaction interval, then a ramp.
    assert s["pause_threshold_static_m"] == pytest.approx(2.15)
    assert event["speed_at_cross_mps"] == pytest.approx(0.5, abs=0.03)
    assert 0.15 <= event["reaction_interval_s"] <= 0.45
    assert event["deceleration_mps2"] == pytest.approx(
        scenario.interface.stop_deceleration, rel=0.2
    )
    assert event["t_rest_s"] is not None and event["time_at_rest_s"] < 1.0
    assert event["min_distance_m"] < 2.15
    assert s["overshoots"] == 0
    assert s["max_tcp_speed_mps"] == pytest.approx(scenario.interface.programmed_speed, rel=0.1)
    # Registration residuals are reported and are IMS-sized (cm), the clocks were aligned.
    res = s["registration"]["residuals"]
    for key in ("hand_eye", "rigid_xy_track_fit", "manual_overlay"):
        assert {"mean", "max"} <= set(res[key])
    assert res["hand_eye"]["max"] < 0.06
    assert not s["registration"]["calibration"]["rank_deficient"]
    assert abs(s["registration"]["robot_log_lag_s"]) < 0.01
    # The IMS verdict agrees with the simulator's own ground truth (kept apart).
    # The IMS contact verdict agrees with the simulator's own ground truth (kept apart): no
    # contact. The ground truth also judges what the short run tested: it holds no task cycle,
    # so it is inconclusive rather than a pass.
    truth = trial.ground_truth_summary
    assert truth["verdict_detail"]["n_violation_samples"] == 0
    assert truth["verdict"] == "inconclusive"
    assert "the robot completed no task cycle" in truth["verdict_reasons"]
    check = trial.ground_truth_summary["check"]
    assert check["overshoots"] == 0 and check["tcp_overshoots"] == 0
    assert s["contact_margin_m"] > 0 and check["tcp_margin_m"] > 0
    # The gripper target and the TCP agree to within the IMS's error (App. C: 5.3 cm).
    assert abs(s["contact_margin_m"] - check["tcp_margin_m"]) < 0.06


def test_analysis_is_independent_of_ground_truth_in_the_scenario(recorded):
    scenario, config, _, analysis, path = recorded
    # Scramble everything in the scenario that describes the truth (the people's motion and
    # the robot's program); only the SSM and verdict parameters may matter.
    fake = copy.deepcopy(scenario)
    fake.people[0].waypoints = [[3.0, 3.0], [2.0, 2.0], [3.0, 3.0]]
    fake.people[0].speeds = [0.3, 0.3]
    fake.interface.programmed_speed = 1.7
    fake.interface.stop_deceleration = 1.0
    fake.robot.status_latency = 0.3
    again = analyse_trial(TrialLogs.load(path), fake, config.analysis)
    a, b = analysis["summary"], again["summary"]
    assert a["events"] == b["events"] and a["verdict"] == b["verdict"]
    np.testing.assert_array_equal(analysis["series"]["distance"], again["series"]["distance"])


def _row(
    label,
    trial,
    summary,
    scenario,
    *,
    ims_outcome=STOP,
    margin=0.3,
    truth=None,
    expected=STOP,
    change="",
):
    truth = truth or {}
    check = {
        "verdict": "pass",
        "min_distance_m": 0.8,
        "events": summary["n_events"],
        "overshoots": 0,
        "restarts_inside_contact": 0,
        "margin_m": margin,
        "tcp_overshoots": 0,
        "tcp_restarts_inside_contact": 0,
        "tcp_margin_m": margin,
        "violations": [],
        "tcp_violations": [],
        "nearest_point": "gripper",
        "speeds_at_cross_mps": [e["speed_at_cross_mps"] for e in summary["events"]],
        **truth,
    }
    return {
        "row": dc.asdict(Row(label, trial, expected=expected, change=change)),
        "summary": summary,
        "timing_budget": timing_budget(scenario),
        "sources": {},
        "programmed_speed_mps": 0.5,
        "brake_speed": "measured",
        "T_R_used_s": 0.41,
        "stop_deceleration_mps2": 5.0,
        "mannequin_speeds": [1.0, 1.0],
        "ims_outcome": ims_outcome,
        "margin_m": margin,
        "ground_truth_check": check,
        "sim_wall_seconds": 1.0,
        "explain": None,
    }


def test_tables_and_plots(recorded, tmp_path):
    scenario, _, _, analysis, _ = recorded
    s = analysis["summary"]
    rows = judge([_row("nist_static", "nist_static", s, scenario)], events=2)
    campaign = {"rows": rows, "wall_seconds": 1.0, "jobs": 1}
    table = campaign_markdown(campaign)
    for header in (
        "report's outcome",
        "ours (IMS)",
        "margin (m)",
        "main cause",
        "IMS vs ground truth",
        "reaction interval (s)",
        "stopped before contact",
    ):
        assert header in table
    assert "| nist_static |" in comparison_table(campaign)
    assert "stop before contact (Figs. 8-9)" in table and rows[0]["ok"]
    assert "[trial](nist_static_trial.png)" in summary_markdown(campaign)
    plot_validate_trial(analysis["series"], s, tmp_path / "t.png", "static")
    assert (tmp_path / "t.png").stat().st_size > 10000


def test_a_row_fails_its_checks_when_the_outcome_or_the_events_differ(recorded):
    scenario, _, _, analysis, _ = recorded
    s = analysis["summary"]
    wrong = judge(
        [_row("nist_2p0", "nist_2p0", s, scenario, expected=OVERSHOOT_OUTCOME)], events=2
    )[0]
    assert not wrong["ok"]
    assert [c["name"] for c in wrong["checks"] if not c["ok"]] == ["outcome"]
    assert not judge([_row("nist_static", "nist_static", s, scenario)], events=4)[0]["ok"]


def test_ims_and_ground_truth_disagreements_are_explained_or_flagged():
    base = {
        "overshoots": 0,
        "restarts_inside_contact": 0,
        "tcp_overshoots": 0,
        "tcp_restarts_inside_contact": 0,
        "tcp_margin_m": 0.3,
        "nearest_point": "gripper",
    }
    assert explain_agreement(STOP, 0.3, base) == {"agree": True, "explained": True, "text": "agree"}
    arm = {**base, "overshoots": 1, "nearest_point": "arm (forearm, elbow or carriage point)"}
    result = explain_agreement(STOP, 0.3, arm)
    assert not result["agree"] and result["explained"] and "arm" in result["text"]
    near = {**base, "tcp_overshoots": 1, "overshoots": 1, "tcp_margin_m": -0.02}
    result = explain_agreement(STOP, 0.03, near)
    assert result["explained"] and "5.3 cm" in result["text"]
    far = {**base, "tcp_overshoots": 1, "overshoots": 1, "tcp_margin_m": -0.4}
    result = explain_agreement(STOP, 0.4, far)
    assert not result["explained"] and "UNEXPLAINED" in result["text"]


def test_contact_margin_and_outcome():
    d = np.array([3.0, 2.0, 1.3, 1.1, 1.0, 1.2])
    v = np.array([0.5, 0.5, 0.4, 0.0, 0.0, 0.0])
    assert contact_margin(v, d, 1.15, 0.02) == pytest.approx(0.15)
    v_over = np.array([0.5, 0.5, 0.4, 0.3, 0.0, 0.0])
    assert contact_margin(v_over, d, 1.15, 0.02) == pytest.approx(-0.05)
    assert math.isnan(contact_margin(np.zeros(6), d, 1.15, 0.02))
    assert outcome(1, 0) == OVERSHOOT_OUTCOME and outcome(0, 0) == STOP
    assert OVERSHOOT != RESTART and outcome(0, 2) not in (STOP, OVERSHOOT_OUTCOME)


def test_section9_posture_puts_the_gripper_nearest_the_approach():
    kinematics = RobotKinematics(make_robot_plant())
    arm = [robot_models.VALIDATION_ARM_POSITIONS[n] for n in robot_models.JOINT_NAMES[1:]]
    for name in SECTION9:
        assert load_scenario(name).interface.nominal_arm_positions == arm, name
    # The shipped §9 trials keep the default posture.
    default = [robot_models.NOMINAL_ARM_POSITIONS[n] for n in robot_models.JOINT_NAMES[1:]]
    for name in SECTION9.values():
        assert load_scenario(name).interface.nominal_arm_positions == default, name
    scenario = load_scenario("nist_static")
    approach = np.array(scenario.people[0].waypoints)
    assert np.ptp(approach[:, 0]) == 0.0  # the mannequin is pushed along y, at x = 0
    for rail in (-1.0, 0.0, 0.7):
        points = kinematics.point_positions(np.array([rail, *arm]))
        for y in np.linspace(approach[:, 1].min(), approach[:, 1].max(), 7):
            d = np.linalg.norm(points[:, :2] - [approach[0, 0], y], axis=1)
            assert np.argmin(d) == 0, (rail, y, d)  # 0: the TCP (formats.ROBOT_CIRCLE_NAMES)
    # The tool still points straight down, above the scan plane.
    pose = kinematics.tcp_pose(np.array([0.0, *arm]))
    assert pose[2] > 0.6 and abs(abs(pose[3]) - math.pi) < 1e-3


@pytest.mark.parametrize("name", ["nist_0p5", "nist_1p0", "nist_2p0"])
def test_section9_motion_cruises_at_its_programmed_speed(name):
    p = load_scenario(name).interface
    ramp = p.programmed_speed**2 / (2 * p.acceleration)
    cruise = (p.rail_max - p.rail_min) - 2 * ramp
    # At least 1.5 m of each leg at full speed (NIST: back and forth about 2 m); the campaign
    # checks and reports the speed at every S crossing.
    assert cruise >= 1.5, (name, cruise)
    assert p.programmed_speed == load_scenario(SECTION9[name]).interface.programmed_speed


@pytest.mark.parametrize("name", list(SECTION9))
def test_validation_files_are_the_section9_trials_with_nists_sources(name):
    shipped = load_scenario(name)
    # Taking the sources off and applying them again gives the file back: the file spells out
    # exactly what experiments.validate.sources sets.
    again = copy.deepcopy(shipped)
    remove_sources(again, NIST_SOURCES)
    stripped = copy.deepcopy(again)
    apply_sources(again, NIST_SOURCES)
    assert again == shipped
    # Without its sources, a file is its §9 trial: the report's SSM configuration unchanged,
    # the motion as shipped but for the posture, the rail and the mannequin's timing.
    base = load_scenario(SECTION9[name])
    assert stripped.ssm == base.ssm
    for field in ("programmed_speed", "stop_deceleration", "respond_delay", "poll_period"):
        assert getattr(stripped.interface, field) == getattr(base.interface, field), field
    assert stripped.tracker == base.tracker
    person, section9 = stripped.people[0], base.people[0]
    assert person.waypoints == section9.waypoints and person.repeat == 4
    assert person.speeds == [1.6, section9.speeds[1]]  # ISO 13855's walking speed
    assert shipped.duration == pytest.approx(events_duration(person), abs=0.01)


@pytest.mark.parametrize("name", list(SECTION9))
def test_the_campaign_row_is_the_shipped_file(name):
    # ssm-trial --scenario nist_* runs the campaign's main row: one definition.
    row = next(r for r in default_rows(DEFAULT_TRIALS, True) if r.label == name)
    scenario, sources = row_scenario(row, events=4)
    assert scenario == load_scenario(name)
    assert all(sources.values())


def test_error_sources_are_named_and_switch_on_one_at_a_time():
    assert NIST_SOURCES == ("mannequin", "latency", "deceleration")
    plain = load_scenario("dynamic_2p0")
    for name in NIST_SOURCES:
        scenario = load_scenario("dynamic_2p0")
        applied = apply_sources(scenario, [name])
        assert set(applied) == {name} and SOURCES[name][0]
        changed = {
            "mannequin": scenario.people[0].leg_spacing != plain.people[0].leg_spacing,
            "latency": timing_budget(scenario)["T_R_model_s"]
            != timing_budget(plain)["T_R_model_s"],
            "deceleration": scenario.interface.stop_deceleration
            != plain.interface.stop_deceleration,
        }
        assert [k for k, v in changed.items() if v] == [name]
        remove_sources(scenario, [name])
        assert scenario == plain, name
    scenario = load_scenario("dynamic_2p0")
    applied = apply_sources(scenario, ["latency"])["latency"]
    # Table 2's t_d and t_r are means: a sampling period counts half.
    assert applied["mean_latency_s"] == pytest.approx(0.251 + 0.113, abs=1e-9)
    interface = scenario.interface
    assert interface.poll_period / 2 + interface.respond_delay == pytest.approx(0.113)
    budget = timing_budget(scenario)
    assert 0.364 < budget["T_R_model_s"] < 0.364 + 0.1  # the worst case of every period
    # The report's T_R still covers NIST's mean latencies; eq. (1)'s terms are unchanged.
    for field in (
        "reaction_time",
        "deceleration",
        "brake_speed",
        "human_margin",
        "robot_margin",
        "robot_margin_in_separation",
        "contact_floor",
    ):
        assert getattr(scenario.ssm, field) == getattr(plain.ssm, field), field
    with pytest.raises(ValueError, match="error source"):
        apply_sources(load_scenario("dynamic_2p0"), ["gremlins"])
    with pytest.raises(ValueError, match="error source"):
        remove_sources(load_scenario("dynamic_2p0"), ["gremlins"])


def test_default_rows_are_the_four_trials_and_single_changes():
    rows = default_rows(DEFAULT_TRIALS, True)
    main = rows[:4]
    assert [r.label for r in main] == list(SECTION9)
    assert [r.expected for r in main] == [STOP, STOP, STOP, OVERSHOOT_OUTCOME]
    assert all(not r.without and r.overrides is None and r.mannequin_speed is None for r in main)
    for r in rows[4:]:
        assert r.trial == "nist_2p0" and r.change
        changes = len(r.without) + (r.overrides is not None) + (r.mannequin_speed is not None)
        assert changes == 1, r.label
    assert {r.without for r in rows[4:] if r.without} == {(n,) for n in NIST_SOURCES}
    assert next(r for r in rows if r.label == "2p0_push_1p0").mannequin_speed == SLOW_PUSH
    safe = next(r for r in rows if r.label == "2p0_safe_default")
    assert not safe.without and safe.expected == STOP
    assert len(default_rows(("nist_2p0",), False)) == 1


@pytest.mark.parametrize(
    "argv, field",
    [
        (["--trials", "no_such_trial"], "--trials"),
        (["--events", "0"], "--events"),
        (["--set", "{ssm: {reaction_tme: 1}}"], "reaction_tme"),
    ],
)
def test_cli_bad_usage_is_one_error_line_and_exit_2(argv, field, capsys, tmp_path):
    assert validate.main([*argv, "--out", str(tmp_path), "--quiet"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error:") and field in err[0]


def test_cli_bad_config_file_is_exit_2(capsys, tmp_path):
    path = tmp_path / "v.yaml"
    path.write_text("analysis: {registration: magic}\n")
    assert validate.main(["--config", str(path), "--out", str(tmp_path), "--quiet"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "registration" in err[0]


def test_eq1_terms_reproduce_section9():
    ssm = load_scenario("static_iso13855").ssm
    terms = eq1_terms(ssm, 2.0, 0.5)
    assert terms["S"] == pytest.approx(2.15)
    dyn = load_scenario("dynamic_2p0").ssm
    assert eq1_terms(dyn, 1.0, 2.0)["T_R"] == 0.41
    programmed = eq1_terms(dyn, 1.0, 2.0)
    measured = eq1_terms(dyn, 1.0, 2.0, brake_speed="measured")
    assert programmed["B"] == pytest.approx(0.025) and measured["B"] == pytest.approx(0.4)
    assert measured["S"] - programmed["S"] == pytest.approx(0.375 + 1.0 * 0.3)


def test_config_yaml(tmp_path):
    path = tmp_path / "v.yaml"
    path.write_text("ims: {dropout_rate_hz: 0.5}\nanalysis: {registration: manual}\n")
    config = load_validate_config(path)
    assert config.ims.dropout_rate_hz == 0.5 and config.analysis.registration == "manual"
    assert isinstance(config.ims, ImsConfig) and math.isfinite(config.ims.ntp_epoch)
    path.write_text("analysis: {registration: magic}\n")
    with pytest.raises(ValueError, match="registration"):
        load_validate_config(path)


def test_violations_are_shaded_on_the_trial_plot(recorded, tmp_path):
    _, _, _, analysis, _ = recorded
    s = copy.deepcopy(analysis["summary"])
    t = analysis["series"]["t"]
    s["violations"] = [
        {
            "t_start_s": float(t[100]),
            "t_end_s": float(t[130]),
            "kind": OVERSHOOT,
            "max_speed_mps": 0.4,
            "min_distance_m": 1.0,
        },
        {
            "t_start_s": float(t[400]),
            "t_end_s": float(t[420]),
            "kind": RESTART,
            "max_speed_mps": 0.1,
            "min_distance_m": 0.9,
        },
    ]
    plain = plot_validate_trial(analysis["series"], analysis["summary"], tmp_path / "a.png", "x")
    marked = plot_validate_trial(analysis["series"], s, tmp_path / "b.png", "x")
    assert plain.read_bytes() != marked.read_bytes()


def test_the_mannequin_source_needs_the_laser_tracker():
    with pytest.raises(ValueError, match="laser tracker"):
        apply_sources(load_scenario("static_iso13855_oracle"), ["mannequin"])
    scenario = load_scenario("static_iso13855_oracle")
    applied = apply_sources(scenario, ["latency"])["latency"]
    assert applied["mean_latency_s"] == pytest.approx(0.364, abs=1e-9)
    remove_sources(scenario, ["latency"])
    assert scenario == load_scenario("static_iso13855_oracle")


def test_cli_takes_scenario_files_as_trials(capsys, tmp_path):
    """A scenario file is a trial as a shipped name is: its rows are built from it (here a
    bad --set is refused for it, before anything runs)."""
    path = tmp_path / "my_cell.yaml"
    path.write_text((SCENARIO_DIR / "nist_static.yaml").read_text())
    argv = ["--trials", str(path), "--no-extras", "--set", "{ssm: {reaction_tme: 1}}"]
    assert validate.main([*argv, "--out", str(tmp_path), "--quiet"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and str(path) in err[0] and "reaction_tme" in err[0], err
    missing = str(tmp_path / "none.yaml")
    assert validate.main(["--trials", missing, "--out", str(tmp_path), "--quiet"]) == 2
    assert "neither a shipped scenario nor a file" in capsys.readouterr().err
