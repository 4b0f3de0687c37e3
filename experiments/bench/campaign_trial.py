"""The cost of a campaign trial with the laser tracker, as a ratio to the oracle trial's (ssm-bench).

``campaign_trial_cost`` runs the campaign worker's own call (experiments.campaign.trials:
``run_row``: generate, build, simulate, judge) for the same seeds with ``--tracker laser`` and
with the oracle, alternating laser and oracle trial by trial, so that a change of the machine's
load falls on both alike. It reports the thread CPU seconds of each trial (the worker runs one
trial at a time on one thread), their means, and the ratio of the laser trial's mean to the
oracle trial's: the figure that carries over from one machine to another, where seconds and
trials per minute do not. One untimed trial of each kind comes first (loading the compiled
kernels is a worker's start-up, not a trial's cost).

A campaign's steady throughput on w workers is about w * 60 / (CPU seconds per trial) trials
per minute on an otherwise idle machine; ``projected_trials_per_minute_2_workers`` is that
figure for the laser trials.
"""

import statistics
import time

from experiments.campaign.trials import STRATEGIES, TrialSpec, run_row

TRACKERS = ("laser", "oracle")


def _spec(seed: int, tracker: str, duration: float, strategy: str) -> TrialSpec:
    return TrialSpec(
        seed=int(seed),
        strategy=strategy,
        overrides=STRATEGIES[strategy],
        duration=duration,
        tracker=tracker,
    )


def _timed(spec: TrialSpec) -> tuple[float, dict]:
    start = time.thread_time()
    row = run_row(spec)
    return time.thread_time() - start, row


def campaign_trial_cost(
    seeds=range(1, 7), duration: float = 20.0, strategy: str = "stop_only"
) -> dict:
    """CPU seconds per campaign trial with the laser tracker and with the oracle, and their
    ratio (see the module docstring)."""
    seeds = [int(s) for s in seeds]
    for tracker in TRACKERS:
        _timed(_spec(seeds[0] + 1000, tracker, duration, strategy))  # untimed warm-up
    cpu = {tracker: [] for tracker in TRACKERS}
    errors = dict.fromkeys(TRACKERS, 0)
    for seed in seeds:
        for tracker in TRACKERS:
            seconds, row = _timed(_spec(seed, tracker, duration, strategy))
            cpu[tracker].append(seconds)
            errors[tracker] += row["verdict"] == "error"
    mean = {tracker: statistics.fmean(values) for tracker, values in cpu.items()}
    return {
        "sim_seconds": duration,
        "strategy": strategy,
        "seeds": seeds,
        "cpu_s_per_trial": cpu,
        "laser_cpu_s_mean": mean["laser"],
        "oracle_cpu_s_mean": mean["oracle"],
        "laser_to_oracle": mean["laser"] / mean["oracle"],
        "projected_trials_per_minute_2_workers": 2 * 60.0 / mean["laser"],
        "errors": errors,
    }
