"""ssm-bench's campaign trial section: its figures' shape, never the machine's speed."""

import math

from experiments.bench.campaign_trial import campaign_trial_cost
from experiments.bench.command import summary


def test_the_laser_and_oracle_trials_are_timed_alike_and_compared():
    report = campaign_trial_cost(seeds=[5], duration=1.0)
    assert report["seeds"] == [5] and report["errors"] == {"laser": 0, "oracle": 0}
    assert [len(v) for v in report["cpu_s_per_trial"].values()] == [1, 1]
    assert report["laser_to_oracle"] > 0 and math.isfinite(report["laser_to_oracle"])
    assert math.isclose(
        report["laser_to_oracle"], report["laser_cpu_s_mean"] / report["oracle_cpu_s_mean"]
    )
    (line,) = summary({"campaign_trial": report})
    assert line.startswith("campaign trial (1 s, stop_only): laser ")
