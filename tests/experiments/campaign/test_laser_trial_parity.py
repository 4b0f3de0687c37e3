"""A laser campaign trial gives the same outputs with the compiled kernels and fast paths as
on the numpy reference path (systems.kernel_tools.reference): every logged sample of the
robot's commands, state and limiting pair, the people, and the trial's summary figures.

The reference path runs every compiled kernel's numpy reference and seeds each scan's noise
with numpy's default_rng (systems.world.scan_noise). The kernels that follow the reference's
operations are bit-identical to it; the occlusion kernel's arctan2 may differ from numpy's in
the last bit, which only orders edges (systems.occlusion.scan.kernel), so the commands and
the logged floats are compared for identity.
"""

import numpy as np
import pytest

from experiments.campaign.scenario_generator import generate
from experiments.campaign.trials import STRATEGIES, apply_overrides
from experiments.trial.command import analyse, log_arrays
from ssm_diagram.builder import make_ssm_diagram
from systems import kernel_tools
from tests.helpers.parity import assert_identical

SEED = 0
FAMILY = "crossing"  # a person crosses the cell in view; the robot stops and resumes
DURATION = 4.5


def _laser_trial() -> tuple[dict, dict]:
    scenario = generate(SEED, duration=DURATION, tracker="laser", family=FAMILY).scenario
    scenario = apply_overrides(scenario, STRATEGIES["stop_only"])
    ssm = make_ssm_diagram(scenario)
    simulator = ssm.create_simulator(record=True)
    simulator.AdvanceTo(DURATION)
    logs = log_arrays(ssm, simulator.get_context())
    return logs, analyse(scenario, ssm, logs)


@pytest.mark.parity
def test_a_laser_trial_is_the_same_on_the_reference_path():
    logs, series = _laser_trial()
    with kernel_tools.reference():
        expected_logs, expected_series = _laser_trial()
    assert logs.keys() == expected_logs.keys()
    for key in logs:
        assert_identical(logs[key], expected_logs[key], err_msg=key)
    for key in ("command", "distance", "tcp_x", "robot_speed"):
        assert_identical(series[key], expected_series[key], err_msg=key)
    # The trial saw someone and stopped for them: the comparison covers the tracker's and
    # the controller's decisions, not an empty cell.
    assert np.isfinite(series["distance"]).any()
    assert (series["command"] != series["command"][0]).any()
