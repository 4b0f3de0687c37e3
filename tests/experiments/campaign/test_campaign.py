"""Tests of the randomised campaign: the seeded scenario families, the strategy table, a
2-worker Dask campaign with its Parquet rows, its resume after an interruption and its error
rows, the CLI's exit codes and the report.

The trials here are short (oracle tracker, 3 simulated s) to fit the suite's time budget;
`ssm-campaign --count 1000` is the real campaign (README).
"""

import json
import logging
import os
import signal
import threading
import time

from dask.distributed import Client, LocalCluster
import numpy as np
import pandas as pd
import pytest

from experiments.campaign import command as safety_campaign
from experiments.campaign.report import (
    group_stats,
    markdown,
    mean_interval,
    paired_table,
    wilson,
)
from experiments.campaign.run import CampaignSettings, run_campaign
from experiments.campaign.scenario_generator import (
    FAMILIES,
    K_H,
    NOISE_TO_Z_D,
    OUTSIDE_SPEED_MAX,
    ROBOT_SPEEDS,
    generate,
    trial_class,
)
from experiments.campaign.store import SCHEMA, CampaignStore
from experiments.campaign.trials import (
    STRATEGIES,
    TrialSpec,
    apply_overrides,
    check_strategy,
    run_row,
)
from systems.robot.interface_params import PickAndPlace

SEEDS = range(1000, 1004)
INVALID_SEED = 1002
DURATION = 3.0
TWO = {name: STRATEGIES[name] for name in ("stop_only", "slow_zone")}


# ------------------------------------------------------------------------------ generator
def test_the_same_seed_gives_the_same_scenario():
    for seed in (7, 123456):
        a, b = generate(seed), generate(seed)
        assert a.draws == b.draws and a.family == b.family
        assert a.scenario.people == b.scenario.people
        assert a.scenario.interface == b.scenario.interface
        assert a.scenario.tracker == b.scenario.tracker
        assert (a.family, a.outside_envelope) == trial_class(seed)
    assert generate(8).draws != generate(7).draws
    # A strategy changes the controller, never the cell: the same people under every one.
    scenarios = [apply_overrides(generate(11).scenario, o) for o in STRATEGIES.values()]
    assert all(s.people == scenarios[0].people for s in scenarios)
    assert all(s.interface == scenarios[0].interface for s in scenarios)


def test_generated_scenarios_cover_the_families_and_flag_the_envelope():
    generated = [generate(seed) for seed in range(150)]
    assert {g.family for g in generated} == set(FAMILIES)
    assert {len(g.scenario.people) for g in generated} == {1, 2, 3}
    assert {type(g.scenario.interface.task).__name__ for g in generated} == {
        "BackAndForth",
        "PickAndPlace",
    }
    assert {g.draws["tracker_noise_m"] > 0 for g in generated} == {True, False}
    outside = [g for g in generated if g.outside_envelope]
    assert 0 < len(outside) < 0.3 * len(generated)
    for g in generated:
        s = g.scenario
        fastest = max(max(p.speeds) for p in s.people)
        # Outside the envelope exactly when somebody is faster than K_H.
        assert (fastest > K_H) == g.outside_envelope
        assert fastest <= OUTSIDE_SPEED_MAX
        assert ROBOT_SPEEDS[0] <= s.interface.programmed_speed <= ROBOT_SPEEDS[1]
        # The controller's S covers the robot's real speed, acceleration and the noise.
        assert s.ssm.max_robot_speed == s.ssm.robot_speed == s.interface.programmed_speed
        assert s.ssm.robot_acceleration >= s.interface.acceleration
        assert s.ssm.sensor_uncertainty == pytest.approx(NOISE_TO_Z_D * s.tracker.position_noise)
        if isinstance(s.interface.task, PickAndPlace):
            assert s.interface.rail_min <= s.interface.task.station_a < 0
            assert 0 < s.interface.task.station_b <= s.interface.rail_max
        assert all(p.start_time < 0.5 * 12.0 + 1e-9 for p in s.people)
    assert type(generate(3, tracker="laser").scenario.tracker).__name__ == "LaserTracker"
    assert not any(generate(seed, outside_share=0.0).outside_envelope for seed in range(40))
    assert all(generate(seed, outside_share=1.0).outside_envelope for seed in range(10))


def test_each_family_has_its_geometry():
    for seed in range(10):
        crossing = generate(seed, family="crossing").scenario.people[0].waypoints
        assert crossing[0][1] > 4 and crossing[-1][1] < -2  # through the robot's line
        passing = generate(seed, family="passing_by").scenario.people[0].waypoints
        assert passing[0][1] == passing[-1][1] > 0.5 and abs(passing[0][0]) > 4
        turn = generate(seed, family="pass_then_turn").scenario.people[0]
        assert turn.waypoints[2][1] < 0.81 < turn.waypoints[1][1]  # the turn toward the rail
        assert turn.acceleration >= 3.0
        stand = generate(seed, family="stop_and_stand").scenario.people[0]
        assert stand.dwells[0] >= 2.0
        shadow = generate(seed, family="column_shadow").scenario.people[0].waypoints
        assert abs(shadow[0][0]) > 4 and abs(shadow[0][1]) < 0.31
        step = generate(seed, family="stand_then_step").scenario.people[0]
        stand_point, step_point = step.waypoints[1], step.waypoints[2]
        assert 1.3 <= stand_point[1] <= 2.6 and step_point[1] <= 0.8  # a step toward the rail
        assert step.dwells[0] >= 1.0 and step.acceleration >= 3.0


def test_forcing_a_family_keeps_every_other_draw():
    a, b = generate(5), generate(5, family="crossing")
    assert a.outside_envelope == b.outside_envelope
    assert a.scenario.interface == b.scenario.interface
    assert len(a.scenario.people) == len(b.scenario.people)


def test_generator_rejects_bad_arguments():
    with pytest.raises(ValueError, match="tracker"):
        generate(1, tracker="sonar")
    with pytest.raises(ValueError, match="duration"):
        generate(1, duration=0.0)
    with pytest.raises(ValueError, match="outside_share"):
        generate(1, outside_share=1.5)
    with pytest.raises(ValueError, match="family"):
        generate(1, family="dancing")
    with pytest.raises(ValueError, match=r"^scenario\.people\[0\]\.speeds\[0\] must be in "):
        generate(1, invalid=True)


def test_every_strategy_applies_and_a_bad_one_is_named():
    for name, overrides in STRATEGIES.items():
        check_strategy(name, overrides)
    with pytest.raises(ValueError, match=r"strategy broken.*reaction_tme"):
        check_strategy("broken", "{ssm: {reaction_tme: 0.1}}")
    with pytest.raises(ValueError, match="strategy broken"):
        check_strategy("broken", "{ssm: {mode: fast}}")


# ------------------------------------------------------------------------------ statistics
def test_wilson_and_t_intervals_against_hand_computed_values():
    # Wilson, 0 of 10: [0, z²/(n + z²)] = [0, 0.2775].
    lo, hi = wilson(0, 10)
    assert lo == 0.0 and hi == pytest.approx(0.27753, abs=1e-4)
    lo, hi = wilson(5, 10)
    assert lo == pytest.approx(0.23659, abs=1e-4) and hi == pytest.approx(0.76341, abs=1e-4)
    # t interval of [1, 2, 3]: 2 ± t(0.975, 2) * 1 / sqrt(3) = 2 ± 2.4841.
    mean, lo, hi = mean_interval([1.0, 2.0, 3.0, np.nan], low_bound=-10)
    assert (
        mean == 2.0
        and hi == pytest.approx(4.48414, abs=1e-4)
        and lo == pytest.approx(-0.48414, abs=1e-4)
    )
    assert mean_interval([1.0, 2.0, 3.0])[1] == 0.0  # fractions: clipped at 0
    assert mean_interval([0.1, 0.9, 0.95], 0.0, 1.0)[2] == 1.0  # and the idle fraction at 1


def test_the_paired_comparison_uses_the_same_seeds_within_the_envelope():
    rows = pd.DataFrame(
        {
            "seed": [1, 1, 2, 2, 3, 3, 4],
            "strategy": ["stop_only", "directional"] * 3 + ["directional"],
            "outside_envelope": [False] * 4 + [True, True, False],
            "verdict": ["pass"] * 7,
            "work_done_s": [0.4, 0.6, 0.5, 0.6, 0.1, 0.9, 0.9],
            "time_taken_s": [1.0] * 7,
        }
    )
    (row,) = paired_table(rows).itertuples()
    # Seeds 1 and 2 only (3 is outside, 4 has no stop_only row): +0.2 and +0.1.
    assert row.strategy == "directional" and row.seeds == 2
    assert row.difference[0] == pytest.approx(0.15)
    half = 12.7062047 * 0.05  # t(0.975, 1) * s / sqrt(n), s = 0.0707, n = 2
    assert row.difference[1] == pytest.approx(0.15 - half, abs=1e-6)
    assert paired_table(rows[rows["strategy"] != "stop_only"]).empty


def test_the_report_shows_the_exposure_and_the_paired_comparison():
    base = {
        "family": "crossing",
        "outside_envelope": False,
        "verdict": "pass",
        "violation": False,
        "moved_within_separation": True,
        "min_distance_while_moving_m": 2.0,
        "margin_m": 0.85,
        "idle_fraction": 0.3,
        "time_taken_s": 10.0,
    }
    rows = pd.DataFrame(
        [
            base
            | {"seed": s, "strategy": k, "work_done_s": 10 * kept, "within_contact_fraction": w}
            for s, k, kept, w in (
                (1, "stop_only", 0.4, 0.2),
                (2, "stop_only", 0.5, 0.3),
                (1, "directional", 0.6, 0.2),
                (2, "directional", 0.6, 0.3),
            )
        ]
    )
    text = markdown(rows, "test")
    assert "within contact (95 % CI)" in text
    assert "| stop_only | within | 2 | 0 | 0 | 0 / 2" in text and "25.0 % [" in text
    assert "| directional | 2 | +15.0 [" in text


def test_the_report_counts_inconclusive_trials_apart_and_keeps_them_in_the_throughput():
    """An inconclusive trial is no violation; the violation rate is over the trials that
    tested the separation; a trial whose robot completed no cycle (throughput_kept null)
    enters the mean throughput with the legs it finished, not dropped (which would give
    60 % here instead of 30 %)."""
    base = {"family": "crossing", "outside_envelope": False, "margin_m": 0.5}
    base |= {"min_distance_while_moving_m": 1.65, "idle_fraction": 0.5}
    base |= {"within_contact_fraction": 0.1, "time_taken_s": 10.0}
    cells = [
        ("pass", True, 6.0, 0.6),  # verdict, moved within S, work done, throughput kept
        ("inconclusive", True, 0.0, None),  # held before its first arrival: no cycle
        ("inconclusive", False, 6.0, 0.6),  # nobody came within S
        ("fail", True, 6.0, 0.6),
    ]
    rows = pd.DataFrame(
        [
            base
            | {"seed": seed, "strategy": "stop_only", "verdict": verdict}
            | {"violation": verdict == "fail", "moved_within_separation": moved}
            | {"work_done_s": work, "throughput_kept": kept}
            for seed, (verdict, moved, work, kept) in enumerate(cells)
        ]
    )
    s = group_stats(rows)
    assert (s["trials"], s["inconclusive"], s["violations"], s["tested"]) == (4, 2, 1, 3)
    assert s["violation_rate_ci"] == wilson(1, 3)
    assert s["throughput_kept"][0] == pytest.approx((0.6 + 0.0 + 0.6 + 0.6) / 4)
    text = markdown(rows, "test")
    assert "| stop_only | within | 4 | 0 | 2 | 1 / 3 [" in text
    assert "not left out" in text
    # A table written before work_done_s and moved_within_separation (read through the
    # schema, they are null): each row's throughput_kept, then given for every trial and the
    # same ratio, and every row tested.
    older = rows.assign(work_done_s=None, time_taken_s=None, moved_within_separation=None)
    s = group_stats(older.assign(throughput_kept=[0.6, 0.0, 0.6, 0.6]))
    assert s["throughput_kept"][0] == pytest.approx(0.45) and s["tested"] == 4


def test_a_campaign_directory_keeps_its_settings(tmp_path):
    store = CampaignStore(tmp_path)
    settings = {"duration": 3.0, "tracker": "oracle", "outside_share": 0.1, "strategies": TWO}
    store.check_settings(settings)
    store.check_settings(settings)
    store.check_settings(settings | {"strategies": {"stop_only": TWO["stop_only"]}})  # a subset
    more = TWO | {"stop_only_static": STRATEGIES["stop_only_static"]}
    store.check_settings(settings | {"strategies": more})  # one more strategy
    assert json.loads((tmp_path / "campaign.json").read_text())["strategies"] == more
    with pytest.raises(ValueError, match="duration"):
        store.check_settings(settings | {"duration": 4.0})
    with pytest.raises(ValueError, match="strategy slow_zone"):
        store.check_settings(
            settings | {"strategies": {"slow_zone": "{ssm: {strategy: !SlowZone {margin: 1}}}"}}
        )


def test_a_campaign_of_other_families_is_not_resumed(tmp_path):
    """The seeds map to cells through the family list: a directory written with another list
    (or none) is refused."""
    settings = CampaignSettings(duration=3.0, tracker="oracle", outside_share=0.1, strategies=TWO)
    assert settings.as_dict()["families"] == list(FAMILIES)
    store = CampaignStore(tmp_path)
    store.check_settings(settings.as_dict())
    with pytest.raises(ValueError, match="families"):
        store.check_settings(settings.as_dict() | {"families": list(FAMILIES[:-1])})
    older = {k: v for k, v in settings.as_dict().items() if k != "families"}
    (tmp_path / "campaign.json").write_text(json.dumps(older))
    with pytest.raises(ValueError, match="families"):
        store.check_settings(settings.as_dict())


# ------------------------------------------------------------------------------ campaign
@pytest.fixture(scope="module")
def cluster():
    with LocalCluster(
        n_workers=2,
        threads_per_worker=1,
        processes=True,
        dashboard_address=None,
        silence_logs=logging.ERROR,
    ) as local:
        yield local


class Interrupt(KeyboardInterrupt):
    """Ctrl-C from the progress hook after a number of rows."""


def test_campaign_rows_resume_after_an_interruption_and_error_rows(cluster, tmp_path):
    settings = CampaignSettings(
        duration=DURATION, tracker="oracle", outside_share=0.1, strategies=TWO
    )
    seen = []

    def interrupt_after_three(row):
        seen.append(row)
        if len(seen) == 3:
            raise Interrupt

    address = cluster.scheduler_address
    with pytest.raises(Interrupt):
        run_campaign(
            tmp_path, SEEDS, settings, scheduler=address, flush_every=2,
            invalid_seeds={INVALID_SEED}, on_row=interrupt_after_three,
        )  # fmt: skip
    first = CampaignStore(tmp_path).read()
    assert len(first) == 3  # every finished row reached the disk, even the unflushed one
    run = run_campaign(tmp_path, SEEDS, settings, scheduler=address, invalid_seeds={INVALID_SEED})
    rows = run.rows
    assert run.skipped == 3 and run.ran == 8 - 3
    assert list(rows.columns) == SCHEMA.names
    assert len(rows) == 8 and not rows.duplicated(["seed", "strategy"]).any()
    assert set(zip(rows["seed"], rows["strategy"], strict=True)) == {
        (seed, name) for seed in SEEDS for name in TWO
    }
    # The rows of the first run were kept, not run again.
    kept = rows.merge(first, on=["seed", "strategy"], suffixes=("", "_first"))
    assert len(kept) == 3 and (kept["wall_seconds"] == kept["wall_seconds_first"]).all()
    assert not list((tmp_path / "parts").glob("*.parquet"))  # merged into trials.parquet
    assert pd.read_parquet(tmp_path / "trials.parquet").shape == rows.shape
    # The invalid scenario is an error row under each strategy, with the validation's text.
    errors = rows[rows["verdict"] == "error"]
    assert sorted(errors["seed"]) == [INVALID_SEED, INVALID_SEED]
    assert errors["error"].str.contains("speeds").all()
    assert errors["violation"].isna().all()
    for row in rows.itertuples():
        assert (row.family, row.outside_envelope) == trial_class(row.seed, 0.1)
    judged = rows[rows["verdict"] != "error"]
    # 3 s trials complete no task cycle: inconclusive, and no contact in any of them.
    assert (judged["verdict"] == "inconclusive").all(), judged["verdict_reasons"]
    assert judged["verdict_reasons"].str.contains("the robot completed no task cycle").all()
    assert not judged["violation"].astype(bool).any() and not judged["unresolved_gap"].any()
    assert judged["throughput_kept"].isna().all() and (judged["time_taken_s"] >= 0).all()
    assert np.allclose(
        judged["margin_m"], judged["min_distance_while_moving_m"] - judged["contact_threshold_m"]
    )
    assert (judged["contact_threshold_m"] == 1.15).all()
    assert (judged["sim_seconds"] == DURATION).all() and (judged["wall_seconds"] > 0).all()
    assert (judged["cycles"] >= 0).all() and judged["error"].isna().all()
    # Not vacuous: somebody came within S and the robot stopped for them.
    assert judged["stops"].sum() >= 1 and judged["margin_m"].min() < 2.0
    assert judged["idle_fraction"].between(0, 1).all()
    assert judged["within_contact_fraction"].between(0.0, 1.0).all()
    assert (judged["people_present_fraction"] >= judged["within_contact_fraction"]).all()
    for row in judged.itertuples():
        draws = json.loads(row.draws)
        assert draws["family"] == row.family and len(draws["people"]) == row.people

    # The CLI on the same directory: nothing left to run; the error rows fail it (exit 1).
    argv = ["--seed", str(SEEDS.start), "--count", str(len(SEEDS)), "--duration", str(DURATION)]
    argv += ["--strategy", "stop_only", "--strategy", "slow_zone", "--outside-share", "0.1"]
    argv += ["--scheduler", address, "--out", str(tmp_path), "--quiet"]
    assert safety_campaign.main(argv) == 1
    # A resume with other settings is refused (exit 2).
    assert safety_campaign.main([*argv[:5], "4", *argv[6:]]) == 2

    # The report: the table per strategy, both plots.
    assert safety_campaign.main(["report", str(tmp_path)]) == 0
    report = (tmp_path / "report.md").read_text()
    assert "| stop_only | within |" in report and "| slow_zone | within |" in report
    problem = "scenario.people[0].speeds[0] must be in (0, 3], not -1.0 (m/s)"
    assert f"seed {INVALID_SEED}, stop_only: ConfigError: {problem}" in report
    assert (tmp_path / "frontier.png").stat().st_size > 0
    assert (tmp_path / "margins.png").stat().st_size > 0


def test_a_worker_killed_in_a_trial_has_its_trial_run_again(cluster, tmp_path):
    settings = CampaignSettings(
        duration=DURATION, tracker="oracle", outside_share=0.1, strategies=TWO
    )
    killed = []
    with Client(cluster.scheduler_address) as client:

        def kill_a_busy_worker():
            deadline = time.monotonic() + 120
            while time.monotonic() < deadline and not killed:
                busy = [w for w, keys in client.processing().items() if keys]
                if busy:
                    pid = client.run(os.getpid, workers=busy[:1])[busy[0]]
                    if client.processing().get(busy[0]):  # still in a trial: SIGKILL it
                        os.kill(pid, signal.SIGKILL)
                        killed.append(pid)
                time.sleep(0.2)

        killer = threading.Thread(target=kill_a_busy_worker, daemon=True)
        killer.start()
        run = run_campaign(
            tmp_path, range(2000, 2002), settings, scheduler=cluster.scheduler_address
        )
        killer.join()
        assert killed  # the trial's worker died under it
        client.wait_for_workers(2, timeout=120)  # the nanny restarts it for the next tests
    rows = run.rows
    assert len(rows) == 4 and rows["error"].isna().all()
    assert (rows["verdict"] == "inconclusive").all() and not rows["violation"].any()


def test_campaign_cli_passes_a_clean_campaign(cluster, tmp_path, capsys):
    argv = ["--seed", "1000", "--count", "1", "--duration", str(DURATION), "--quiet"]
    argv += ["--strategy", "stop_only", "--scheduler", cluster.scheduler_address]
    # Its one trial is inconclusive (3 s, no task cycle): neither a violation nor an error.
    assert safety_campaign.main([*argv, "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "stop_only: 1 trials, 0 contact violations, 1 inconclusive, 0 errors" in out
    assert len(pd.read_parquet(tmp_path / "trials.parquet")) == 1


THIRD_SCANNER = """tracker: !LaserTracker
  scanners:
    c: {name: c, mount_x: 3.2, mount_y: -0.05, mount_z: 0.40, mount_yaw: 3.1416, seed: 3}
"""


def test_a_campaign_starts_its_trials_from_the_scenario_it_is_given(cluster, tmp_path, capsys):
    """--scenario FILE: every trial inherits the file's cell (here a third scanner), the
    directory records it, and resuming it with another base scenario is refused."""
    cell = tmp_path / "three_scanners.yaml"
    cell.write_text(THIRD_SCANNER)
    assert sorted(generate(7, base=str(cell), tracker="laser").scenario.tracker.scanners) == [
        "a",
        "b",
        "c",
    ]
    argv = ["--seed", "1000", "--count", "1", "--duration", str(DURATION), "--quiet"]
    argv += ["--strategy", "stop_only", "--scheduler", cluster.scheduler_address]
    argv += ["--tracker", "laser", "--out", str(tmp_path / "run")]
    assert safety_campaign.main([*argv, "--scenario", str(cell)]) == 0
    settings = json.loads((tmp_path / "run" / "campaign.json").read_text())
    assert settings["scenario"] == str(cell.resolve())
    capsys.readouterr()
    assert safety_campaign.main(argv) == 2  # the embedded cell is another campaign
    assert "other settings (scenario)" in capsys.readouterr().err


@pytest.mark.parametrize(
    "argv",
    [
        ["--count", "0"],
        ["--duration", "nan"],
        ["--workers", "0"],
        ["--outside-share", "2"],
        ["--strategy", "teleport"],
        ["--scenario", "/nonexistent/cell.yaml"],
        ["report", "/nonexistent/campaign"],
    ],
)
def test_campaign_cli_refuses_bad_usage(argv, capsys):
    assert safety_campaign.main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error:")


@pytest.mark.parametrize("seed", [138, 986])
def test_speed_scaling_keeps_clear_of_the_campaign_seeds_that_once_made_contact(seed):
    """Two within-envelope pass-then-turn cells where measured-speed scaling went 6-8 cm inside
    the contact threshold (a person passing by who turns toward a robot creeping beside them):
    the head-on reachable set keeps them clear."""
    spec = TrialSpec(
        seed, "speed_scaling", STRATEGIES["speed_scaling"], 20.0, family="pass_then_turn"
    )
    row = run_row(spec)
    assert row["family"] == "pass_then_turn" and not row["outside_envelope"]
    assert row["verdict"] in ("pass", "inconclusive"), row
    assert not row["violation"] and not row["unresolved_gap"]
    assert row["moved_within_separation"]
    assert row["margin_m"] > 0.0
