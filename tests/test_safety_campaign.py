"""Tests of the randomised safety campaign: the seeded scenario generator and a small batch.

The batch here is small and short (oracle tracker, a few seconds each) to fit the suite's
time budget; `python -m experiments.safety_campaign --count 200` is the full campaign.
"""

import json

import numpy as np
import pytest

from experiments import safety_campaign
from experiments.scenario_generator import K_H, PATH_KINDS, ROBOT_SPEEDS, generate

BATCH_SEEDS = range(1000, 1006)
BATCH_DURATION = 7.0


def test_the_same_seed_gives_the_same_scenario():
    a, b = generate(7), generate(7)
    assert a.draws == b.draws
    assert a.scenario.people == b.scenario.people
    assert generate(8).draws != a.draws


def test_generated_scenarios_cover_the_campaign_space():
    draws = [generate(seed).draws for seed in range(60)]
    assert {d["mode"] for d in draws} == {"static", "dynamic"}
    assert {p["path"] for d in draws for p in d["people"]} == set(PATH_KINDS)
    assert {len(d["people"]) for d in draws} == {1, 2, 3}
    assert {d["robot_margin_in_separation"] for d in draws} == {True, False}
    speeds = np.array([d["robot_speed_mps"] for d in draws])
    assert np.all((speeds >= ROBOT_SPEEDS[0]) & (speeds <= ROBOT_SPEEDS[1]))
    assert speeds.min() < 0.8 and speeds.max() > 1.7
    assert all(0.0 < p["speed_mps"] <= K_H for d in draws for p in d["people"])
    for seed in range(60):
        g = generate(seed)
        s = g.scenario
        # The controller's S covers the robot's real speed and acceleration.
        assert s.interface.programmed_speed == pytest.approx(g.draws["robot_speed_mps"])
        assert s.interface.rail_max >= 1.0 and s.ssm.robot_acceleration >= (
            s.interface.acceleration
        )
        if s.ssm.mode == "static":
            assert s.ssm.robot_speed == s.interface.programmed_speed
        else:
            assert s.ssm.max_robot_speed == s.interface.programmed_speed
        assert type(s.tracker).__name__ == "OracleTracker"
    assert type(generate(3, tracker="laser").scenario.tracker).__name__ == "LaserTracker"


def test_generator_rejects_bad_arguments():
    with pytest.raises(ValueError, match="tracker"):
        generate(1, tracker="sonar")
    with pytest.raises(ValueError, match="duration"):
        generate(1, duration=0.0)


def test_a_fixed_seed_batch_has_no_contact_violation():
    report = safety_campaign.run_campaign(BATCH_SEEDS.start, len(BATCH_SEEDS), BATCH_DURATION)
    assert report["count"] == len(BATCH_SEEDS)
    assert report["violations"] == 0, report["violating_seeds"]
    for trial in report["trials"]:
        assert trial["n_violation_samples"] == 0 and not trial["unresolved_gap"]
        d = trial["min_distance_while_moving_m"]
        assert d is None or d >= trial["contact_threshold_m"]
    # The batch is not vacuous: people come within S and the robot stops for them.
    assert sum(t["stops"] for t in report["trials"]) >= 2
    lowest = report["lowest_min_distance_while_moving_m"]
    assert lowest is not None and lowest >= 1.15


def test_campaign_cli_writes_its_report_and_refuses_bad_usage(tmp_path, capsys):
    assert safety_campaign.main(["--count", "0"]) == 2
    assert "error:" in capsys.readouterr().err
    assert safety_campaign.main(["--duration", "nan"]) == 2
    assert (
        safety_campaign.main(
            ["--count", "1", "--seed", "4", "--duration", "3", "--out", str(tmp_path)]
        )
        == 0
    )
    report = json.loads((tmp_path / "campaign.json").read_text())
    assert report["count"] == 1 and report["trials"][0]["seed"] == 4
    assert "0 contact violations" in capsys.readouterr().out
