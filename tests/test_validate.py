"""ssm-validate: one short IMS-measured trial, analysed from its logs alone."""

import copy
import dataclasses as dc
import inspect
import math

import numpy as np
import pytest

from experiments.plots import plot_trial_ims
from experiments.validate_analysis import TrialLogs, analyse_trial
from experiments.validate_campaign import Row, eq1_terms
from experiments.validate_config import AnalysisSettings, load_validate_config
from experiments.validate_recording import record_trial, trial_scenario
from experiments.validate_report import campaign_markdown, summary_markdown
from ssm_diagram.scenario import load_scenario
from ssm_diagram.timing import timing_budget
from systems.ims import ImsConfig

EVENT_KEYS = {"t_cross", "reaction_interval", "deceleration", "t_rest", "min_distance",
              "stopped_before_contact", "speed_at_contact", "verdict"}


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    config = load_validate_config()
    scenario = trial_scenario("static_iso13855", events=1)
    trial = record_trial(scenario, config)
    path = tmp_path_factory.mktemp("validate") / "logs.npz"
    trial.logs.save(path)
    analysis = analyse_trial(TrialLogs.load(path), scenario, config.analysis)
    return scenario, config, trial, analysis, path


def test_analysis_reads_only_logs_scenario_and_settings():
    assert list(inspect.signature(analyse_trial).parameters) == ["logs", "scenario", "settings"]
    assert {f.name for f in dc.fields(TrialLogs)} == {
        "ims", "robot", "calibration_ims", "calibration_robot"}
    # The settings carry the hand-entered overlay, never the device model (true frame, epochs).
    types = {f.type for f in dc.fields(AnalysisSettings)}
    assert not any("ImsConfig" in str(t) or "RobotLogConfig" in str(t) for t in types)
    assert not {"ims_frame", "gripper_target", "clock_epoch"} & {
        f.name for f in dc.fields(AnalysisSettings)}


def test_short_trial_produces_the_table(recorded):
    scenario, _, trial, analysis, _ = recorded
    s = analysis["summary"]
    assert s["verdict"] == "pass" and s["n_events"] == 1
    event = s["events"][0]
    assert EVENT_KEYS <= set(event)
    assert event["stopped_before_contact"] and event["verdict"] == "pass"
    # §9 static trial: S = 2.15 m, contact 1.15 m. The robot (0.5 m/s at most) may already be
    # slowing when the gripper-target distance crosses S: the controller stops on the closest
    # robot circle, which is not the gripper in our posture.
    assert s["pause_threshold_static_m"] == pytest.approx(2.15)
    assert event["speed_at_cross"] <= 0.55
    assert event["reaction_interval"] is None or 0.0 <= event["reaction_interval"] < 0.5
    assert event["t_rest"] is not None and event["time_at_rest"] < 1.0
    assert event["min_distance"] < 2.15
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
    assert trial.ground_truth_summary["verdict"] == s["verdict"]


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


def test_tables_and_plots(recorded, tmp_path):
    scenario, _, _, analysis, _ = recorded
    s = analysis["summary"]
    row = {"row": dc.asdict(Row("static_iso13855", "static_iso13855")), "summary": s,
           "timing_budget": timing_budget(scenario), "programmed_speed_mps": 0.5,
           "brake_speed": "measured", "T_R_used_s": 0.41, "mannequin_speeds": [1.0, 1.0],
           "ground_truth_check": {"verdict": "pass", "min_separation_m": 0.8, "events": 1},
           "sim_wall_seconds": 1.0, "explain": None}
    campaign = {"rows": [row], "wall_seconds": 1.0}
    table = campaign_markdown(campaign)
    for header in ("verdict", "min distance (m)", "reaction interval (s)",
                   "deceleration (m/s²)", "stopped before contact"):
        assert header in table
    assert "| static_iso13855 | static |" in table
    assert "[trial](static_iso13855_trial.png)" in summary_markdown(campaign)
    plot_trial_ims(analysis["series"], s, tmp_path / "t.png", "static")
    assert (tmp_path / "t.png").stat().st_size > 10000


def test_eq1_terms_reproduce_section9():
    ssm = load_scenario("static_iso13855").ssm
    terms = eq1_terms(ssm, 2.0, 0.5)
    assert terms["S"] == pytest.approx(2.15)
    dyn = load_scenario("dynamic_2p0").ssm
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
