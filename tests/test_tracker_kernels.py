"""The tracker's compiled leg clustering against its numpy reference: bit-identical."""

import numpy as np
from test_human_tracker import ANGLES, SCANNERS, Walker, recorded_tracker, scans_at

from systems import kernel_tools
from systems.human_tracker_legs import cluster_legs
from systems.human_tracker_params import HumanTrackerParams
from systems.human_tracker_pipeline import LaserPersonTracker


def test_compiled_clustering_is_bit_identical_to_the_reference():
    """cluster_legs' compiled kernel against its numpy reference: random foregrounds with
    gaps, NaN beams, wide clusters (split) and several gap settings; then whole tracker
    runs, tick by tick, compiled against reference."""
    rng = np.random.default_rng(5)
    tracker = LaserPersonTracker(SCANNERS)
    config = tracker.scanners["a"]
    for k in range(60):
        params = HumanTrackerParams(
            max_beam_gap=int(k % 3), max_leg_width=float(rng.choice([0.1, 0.35, 2.0]))
        )
        ranges = rng.uniform(0.5, 5.0, ANGLES.size)
        ranges[rng.random(ANGLES.size) < 0.05] = np.nan
        foreground = np.zeros(ANGLES.size, dtype=bool)
        for start in rng.integers(0, ANGLES.size - 40, int(rng.integers(0, 6))):
            length = int(rng.integers(1, 40))
            foreground[start : start + length] = True
            ranges[start : start + length] = rng.uniform(1.0, 4.0) + 0.002 * np.arange(length)
        foreground &= ~np.isnan(ranges)
        compiled = cluster_legs(config, ranges, foreground, params)
        with kernel_tools.reference():
            expected = cluster_legs(config, ranges, foreground, params)
        for a, b in zip(compiled, expected, strict=True):
            np.testing.assert_array_equal(a, b)
    walkers = [
        Walker((-1.0, 0.5), (0.8, 0.1)),
        Walker((1.5, -1.0), (-0.5, 0.6), appear=2.0),
        Walker((0.0, -1.5), (0.0, 0.0)),
    ]
    fast, tick = recorded_tracker(rng=np.random.default_rng(1))
    with kernel_tools.reference():
        slow, _ = recorded_tracker(rng=np.random.default_rng(1))
    for step in range(120):
        scans = scans_at(tick + step, walkers, rng, nan_fraction={"b": 0.02})
        fast.process(scans)
        with kernel_tools.reference():
            slow.process(scans)
        np.testing.assert_array_equal(fast.tracked_objects(), slow.tracked_objects())
