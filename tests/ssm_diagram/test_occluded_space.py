"""Occluded space with the laser tracker in the loop (docs/occluded_space.md): the protected
polygon is derived from the floor and cannot be configured short of it; a person standing in a
column's laser shadow, or dashing out of it, never has the robot move within the contact
threshold; a shadow closed by walls costs nothing; and the blind area is reported."""

import numpy as np
import pytest

from experiments.trial import command as trial
from hardware.command_line import BuildError
from ssm_diagram.builder import make_ssm_diagram
from ssm_diagram.coverage import occlusion_coverage
from ssm_diagram.models import cell_solids, make_robot_plant, scenario_models
from ssm_diagram.scenario import load_scenario, shipped_scenarios
from ssm_diagram.scenario_devices import LaserTracker
from systems.formats import Command, StopReason
from systems.robot.kinematics import RobotKinematics

# The old default protected polygon: it stopped 10 cm short of the columns' faces.
OLD_BOX = "[[-2.25, -1.25], [2.25, -1.25], [2.25, 3.5], [-2.25, 3.5]]"


def run(name: str, overrides: str | None = None):
    scenario = load_scenario(name, overrides)
    result = trial.run_trial(scenario)
    return scenario, result.summary, result.series


@pytest.fixture(scope="module")
def trials():
    return {name: run(name) for name in ("closed_cell", "closed_cell_shadow_stand", "shadow_dash")}


def test_a_protected_polygon_short_of_the_derived_region_is_refused():
    scenario = load_scenario(
        "hidden_approach", f"{{tracker: {{occlusion: {{protected_polygon: {OLD_BOX}}}}}}}"
    )
    with pytest.raises(BuildError, match=r"protected_polygon must contain .* not leave \d"):
        make_ssm_diagram(scenario)
    narrow = load_scenario(
        "hidden_approach",
        "{tracker: {tracker: {monitored_region: [-2.0, 2.0, -1.0, 3.0], "
        "protected_region: [-1.5, 1.5, -0.5, 2.5]}}}",
    )
    with pytest.raises(BuildError, match=r"monitored_region must contain"):
        make_ssm_diagram(narrow)


def test_the_derived_polygon_takes_in_the_column_shadows_and_the_blind_area_is_reported():
    ssm = make_ssm_diagram(load_scenario("static_iso13855"))
    coverage = ssm.coverage
    assert coverage.derived
    polygon = np.asarray(coverage.protected_polygon)
    assert polygon[:, 0].max() > 2.85 and polygon[:, 0].min() < -2.85
    # The wedges behind the columns, up to the walls behind them, are the blind area: 0.31 m²
    # within S = 2.15 m of +-1 m of rail; in the open cell they reach farther.
    assert coverage.blind_area_m2 == pytest.approx(0.31, abs=0.03)
    opened = make_ssm_diagram(load_scenario("static_iso13855", "{floor: {edges: []}}")).coverage
    assert opened.blind_area_m2 == pytest.approx(coverage.blind_area_m2)  # S ends at 3.15 m
    blind = coverage.cells.blind_points()
    assert np.all(np.abs(blind[:, 0]) > 2.45) and np.all(np.abs(blind[:, 1]) < 0.3)
    assert any("seen by no scanner" in w for w in ssm.warnings())


def test_walls_behind_the_columns_close_their_shadows_and_cost_nothing(trials):
    _, summary, _ = trials["closed_cell"]
    assert summary["blind_area_m2"] > 0.05  # the wedges between the columns and the walls
    reasons = summary["stop_reasons"]
    assert "OCCLUSION" not in reasons, reasons
    work = summary["productivity"]
    assert work["cycles_completed"] >= 1 and work["throughput_kept"] > 0.9


def test_a_person_standing_in_a_closed_wedge_is_held_and_never_approached(trials):
    _, summary, series = trials["closed_cell_shadow_stand"]
    assert summary["verdict"] != "fail", summary["verdict_reasons"]
    assert summary["verdict_detail"]["n_violation_samples"] == 0
    reason = series["reason"][series["command"] == Command.STOP]
    assert np.any(reason == StopReason.OCCLUSION)
    assert summary["min_distance_while_moving_m"] is None or (
        summary["min_distance_while_moving_m"] > summary["contact_threshold_m"]
    )


def test_a_person_dashing_out_of_an_open_wedge_is_never_reached(trials):
    _, summary, _ = trials["shadow_dash"]
    assert summary["verdict"] != "fail", summary["verdict_reasons"]
    assert summary["verdict_detail"]["n_violation_samples"] == 0
    moving = summary["min_distance_while_moving_m"]
    assert moving is None or moving > summary["contact_threshold_m"]


def test_no_shipped_scenario_has_an_unexplained_blind_area():
    kinematics = RobotKinematics(make_robot_plant())
    blind = {}
    for name in shipped_scenarios():
        scenario = load_scenario(name)
        if not isinstance(scenario.tracker, LaserTracker):
            continue
        solids = cell_solids(scenario_models(scenario))
        coverage = occlusion_coverage(scenario, kinematics, solids)
        if coverage.blind_area_m2:
            blind[name] = coverage.blind_area_m2
            assert scenario.floor.blind_area_reason, name
    assert blind  # the check has something to check: the columns' shadows
