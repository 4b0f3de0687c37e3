"""Tests of the calibration experiments (scanner and tube registration)."""

import json
import math

import numpy as np
import pytest

from experiments.calibration import cell as calibration_cell
from experiments.calibration import command as calibrate
from experiments.calibration.robot import calibration_yaml, detect_tube, register_tracker_to_robot
from experiments.calibration.scanners import CalibrationError, combine_frames, register_scanners
from ssm_diagram.scenario import load_scenario
from systems.geometry2d import Pose2d, wrap_angle
from systems.world.laser_scanner_params import LaserScannerParams


@pytest.mark.parametrize("seed, init_deg", [(0, 10.0), (1, -10.0), (2, 10.0)])
def test_scanner_registration_recovers_truth(seed, init_deg):
    run = calibration_cell.run_synthetic_scanners(
        frames=50, noise=0.01, targets=True, init_error_m=0.3, init_error_deg=init_deg, seed=seed
    )
    result = run["result"]
    assert run["initial_error"]["translation_m"] == pytest.approx(0.3)
    assert run["error"]["translation_m"] < 0.01
    assert run["error"]["yaw_deg"] < 0.2
    assert result.method == "targets"
    assert len(result.residuals) == 3  # the three poles
    assert result.rms_residual < 0.01 and max(result.residuals) < 0.015
    assert 0.0 < result.inlier_fraction <= 1.0
    # The registrations anchor T at a's configured mount; b = X_TA X_AB.
    X_TB = run["registrations"]["b"]
    X_TB_true = run["registrations"]["a"].compose(run["truth"])
    assert math.hypot(X_TB.x - X_TB_true.x, X_TB.y - X_TB_true.y) < 0.01


def test_scanner_registration_without_poles_warns():
    run = calibration_cell.run_synthetic_scanners(frames=20, targets=False)
    result = run["result"]
    assert result.method == "icp"
    assert any("ICP" in w for w in result.warnings)


def test_scanner_registration_rejects_empty_scans():
    params = LaserScannerParams()
    empty = np.full(params.num_beams(), np.inf)
    with pytest.raises(CalibrationError, match="fewer than 3"):
        register_scanners(empty, empty, params, params, Pose2d())
    with pytest.raises(ValueError, match="beam counts"):
        register_scanners(empty[:10], empty, params, params, Pose2d())


def test_combine_frames():
    frames = np.array(
        [
            [1.0, np.inf, np.nan, 2.0, np.inf],
            [1.2, np.inf, np.nan, np.nan, 3.0],
            [1.1, np.inf, 5.0, 2.2, np.inf],
            [1.1, 4.0, np.nan, 2.1, np.inf],
        ]
    )
    combined, sigma = combine_frames(frames)
    assert combined[0] == pytest.approx(1.1)
    assert combined[1] == math.inf  # mostly no return
    assert math.isnan(combined[2])  # mostly unknown
    assert combined[3] == pytest.approx(2.1)
    assert combined[4] == math.inf
    assert sigma is not None and sigma > 0
    single, sigma = combine_frames(frames[0])
    assert np.array_equal(single, frames[0], equal_nan=True) and sigma is None


def _tube_pairs(X_RT, count=4, noise=0.0, seed=0):
    rng = np.random.default_rng(seed)
    p_T = np.array([[-1.2, 1.3], [1.3, 1.1], [0.2, -0.8], [-0.5, 1.8]])[:count]
    p_R = X_RT.transform(p_T) + rng.normal(0.0, noise, p_T.shape)
    return p_T, p_R


def test_tube_calibration_exact_and_noisy():
    X_RT = Pose2d(-0.53, 0.11, -1.59)
    p_T, p_R = _tube_pairs(X_RT, count=3)
    result = register_tracker_to_robot(p_T, p_R)
    assert (result.X.x, result.X.y) == pytest.approx((X_RT.x, X_RT.y), abs=1e-12)
    assert wrap_angle(result.X.yaw - X_RT.yaw) == pytest.approx(0.0, abs=1e-12)
    assert len(result.residuals) == 3 and max(result.residuals) < 1e-9
    assert result.inlier_fraction == 1.0 and not result.warnings

    p_T, p_R = _tube_pairs(X_RT, count=4, noise=0.002, seed=1)
    result = register_tracker_to_robot(p_T, p_R)
    assert math.hypot(result.X.x - X_RT.x, result.X.y - X_RT.y) < 0.005
    assert abs(math.degrees(wrap_angle(result.X.yaw - X_RT.yaw))) < 0.3
    assert len(result.residuals) == 4
    assert 0.0 < result.rms_residual < 0.005
    assert result.rms_residual == pytest.approx(np.sqrt(np.mean(np.square(result.residuals))))

    # A swapped pair shows up as large residuals and a warning.
    p_R_bad = p_R[[1, 0, 2, 3]]
    result = register_tracker_to_robot(p_T, p_R_bad)
    assert result.warnings and max(result.residuals) > 0.03


def test_tube_calibration_rejects_bad_inputs():
    X_RT = Pose2d(0.1, 0.2, 0.3)
    p_T, p_R = _tube_pairs(X_RT)
    with pytest.raises(CalibrationError, match="at least 3"):
        register_tracker_to_robot(p_T[:2], p_R[:2])
    with pytest.raises(CalibrationError, match="collinear"):
        line = np.array([[0.0, 0.0], [1.0, 0.01], [2.0, -0.01], [3.0, 0.0]])
        register_tracker_to_robot(line, X_RT.transform(line))
    with pytest.raises(CalibrationError, match="span"):
        register_tracker_to_robot(p_T * 0.01, X_RT.transform(p_T * 0.01))
    with pytest.raises(CalibrationError, match="robot points"):
        register_tracker_to_robot(p_T, p_R[:3])
    with pytest.raises(CalibrationError, match="NaN"):
        bad = p_R.copy()
        bad[0, 0] = np.nan
        register_tracker_to_robot(p_T, bad)


def _tube_scene():
    cell = calibration_cell.synthetic_scanners(0.01)
    true = cell["true"]
    polygons = calibration_cell.synthetic_cell()
    registrations = {name: p.X_WS() for name, p in true.items()}  # perfect: T = W
    backgrounds = {
        k: calibration_cell.simulate_frames(v, np.zeros((0, 3)), polygons, 20, 1000)
        for k, v in true.items()
    }
    return true, polygons, registrations, backgrounds


def test_detect_tube_finds_the_foreground_cluster():
    true, polygons, registrations, backgrounds = _tube_scene()
    tube = np.array([[0.7, 1.2, 0.05]])
    scans = {
        k: calibration_cell.simulate_frames(v, tube, polygons, 20, 5000) for k, v in true.items()
    }
    p_T, info = detect_tube(scans, true, registrations, backgrounds)
    assert np.linalg.norm(p_T - tube[0, :2]) < 0.005
    assert info["scanners"] == ["a", "b"] and info["clusters"] == 1

    # Two new objects: ambiguous without an expected position, fine with one.
    both = np.array([[0.7, 1.2, 0.05], [-0.8, -0.5, 0.05]])
    scans = {
        k: calibration_cell.simulate_frames(v, both, polygons, 20, 6000) for k, v in true.items()
    }
    with pytest.raises(CalibrationError, match="2 foreground clusters"):
        detect_tube(scans, true, registrations, backgrounds)
    p_T, _ = detect_tube(scans, true, registrations, backgrounds, expected_p_T=[-0.7, -0.4])
    assert np.linalg.norm(p_T - both[1, :2]) < 0.005
    with pytest.raises(CalibrationError, match="within"):
        detect_tube(scans, true, registrations, backgrounds, expected_p_T=[2.0, 2.0])
    # Nothing new in the cell.
    with pytest.raises(CalibrationError):
        detect_tube(backgrounds, true, registrations, backgrounds)


def test_synthetic_tube_calibration_end_to_end():
    run = calibration_cell.run_synthetic_robot(frames=20, noise=0.01, seed=0)
    result = run["result"]
    assert run["error"]["translation_m"] < 0.01
    assert run["error"]["yaw_deg"] < 0.2
    assert len(result.residuals) == 4 and max(result.residuals) < 0.01


# Appended to a calibration snippet (indented under its tracker: key).
WARN_ONLY = "  registration_check: warn\n"


def test_yaml_snippet_round_trips_through_the_scenario_loader():
    X_TA, X_TB = Pose2d(-2.5, 0.35, 0.0), Pose2d(2.5, 0.3, 3.1)
    X_RT = Pose2d(0.1, -0.2, 4.0)
    text = calibration_yaml(scanners={"a": X_TA, "b": X_TB}, tracker_to_robot=X_RT)
    # These poses are made up, far from the simulated mounts: the check only warns.
    scenario = load_scenario("static_iso13855", text + WARN_ONLY)
    tracker = scenario.tracker
    for name, X in (("a", X_TA), ("b", X_TB)):
        got = tracker.registration[name]
        assert (got.x, got.y, got.yaw) == pytest.approx((X.x, X.y, X.yaw))
    got = tracker.tracker_to_robot
    assert (got.x, got.y) == pytest.approx((0.1, -0.2))
    assert got.yaw == pytest.approx(4.0 - 2 * math.pi)  # wrapped
    # Only the calibration changed: the rest of the tracker keeps the scenario's values.
    default = load_scenario("static_iso13855").tracker
    assert tracker.scanners == default.scanners and tracker.tracker == default.tracker
    # The robot calibration alone leaves the scanner registration as it was.
    only_robot = load_scenario(
        "static_iso13855", calibration_yaml(tracker_to_robot=X_RT) + WARN_ONLY
    )
    assert only_robot.tracker.registration == default.registration


@pytest.mark.parametrize("command", ["scanners", "robot"])
def test_main_writes_yaml_and_json(tmp_path, capsys, command):
    assert calibrate.main([command, "--out", str(tmp_path), "--frames", "20"]) == 0
    stem = f"calibration_{command}"
    # The calibration's built-in cell is not static_iso13855's: its poses only warn there.
    scenario = load_scenario("static_iso13855", (tmp_path / f"{stem}.yaml").read_text() + WARN_ONLY)
    report = json.loads((tmp_path / f"{stem}.json").read_text())
    assert set(scenario.tracker.registration) == {"a", "b"}
    assert "error" in report
    if command == "robot":
        X_RT = report["X_RT"]
        assert len(X_RT["residuals"]) == 4
        loaded = scenario.tracker.tracker_to_robot
        assert {"x": loaded.x, "y": loaded.y, "yaw": loaded.yaw} == pytest.approx(X_RT["X"])
    assert "truth" in capsys.readouterr().out


THIRD_SCANNER = (
    "tracker: !LaserTracker\n  scanners:\n"
    "    c: {name: c, mount_x: 3.2, mount_y: -0.05, mount_z: 0.40, mount_yaw: 3.1416, seed: 3}\n"
)


def test_a_scenarios_own_scanners_are_calibrated_in_its_own_cell(tmp_path, capsys):
    """--scenario: the scenario's three scanners, each standing off its mount, seeing the
    cell's solids; b and c are registered to a within a centimetre and half a degree, and the
    written registration loads back into that scenario. (Scanner a stands 12 mrad off its
    mount, so T is turned against W and c's registration lies 6 cm from c's mount in W until
    the robot calibration's X_RT puts it right: the check only warns.)"""
    path = tmp_path / "three_scanners.yaml"
    path.write_text(THIRD_SCANNER)
    out = tmp_path / "out"
    assert calibrate.main(["scanners", "--scenario", str(path), "--out", str(out)]) == 0
    report = json.loads((out / "calibration_scanners.json").read_text())
    assert set(report["pairs"]) == {"b", "c"}
    for pair in report["pairs"].values():
        assert pair["error"]["translation_m"] < 0.01 and pair["error"]["yaw_deg"] < 0.5
    written = (out / "calibration_scanners.yaml").read_text() + WARN_ONLY
    scenario = load_scenario(str(path), written)
    assert set(scenario.tracker.registration) == {"a", "b", "c"}
    assert "X_ac" in capsys.readouterr().out
    cell = calibration_cell.scenario_calibration_cell(scenario)
    # The scanners see the cell's own solids: the columns and the conveyor legs.
    assert all(len(polygons) == 6 for polygons in cell.polygons.values())


def test_the_robot_calibration_runs_in_a_scenarios_cell(tmp_path):
    run = calibration_cell.run_synthetic_robot(
        cell=calibration_cell.scenario_calibration_cell(load_scenario("static_iso13855"))
    )
    assert run["error"]["translation_m"] < 0.01 and run["error"]["yaw_deg"] < 0.5


@pytest.mark.parametrize("scenario", ["/nonexistent/cell.yaml", "static_iso13855_oracle"])
def test_a_scenario_without_scanners_is_one_error_line(scenario, capsys):
    assert calibrate.main(["scanners", "--scenario", scenario]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: --scenario:"), err
