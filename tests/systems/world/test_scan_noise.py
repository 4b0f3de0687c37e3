"""The scanners' per-scan noise generator (systems.world.scan_noise) against numpy's
``default_rng([seed, k])`` (systems.world.laser_scanner: scan_rng, the reference)."""

import numpy as np
import pytest

from systems.world.laser_scanner import scan_rng
from systems.world.scan_noise import ScanNoise, pcg64_state
from tests.helpers.parity import assert_identical

SEEDS = (0, 1, 7, 2**31 - 1, 2**32 - 1, 2**32, 2**40 + 5, 123456789)
INDICES = (0, 1, 2, 749, 2**32 - 1, 2**32, 10**12)


@pytest.mark.parity
def test_the_generator_starts_in_the_state_of_default_rng():
    for seed in SEEDS:
        noise = ScanNoise(seed)
        for index in INDICES:
            expected = scan_rng(seed, index).bit_generator.state
            assert noise.rng(index).bit_generator.state == expected, (seed, index)
            state = expected["state"]
            assert pcg64_state(seed, index) == (state["state"], state["inc"]), (seed, index)


@pytest.mark.parity
def test_the_draws_are_those_of_default_rng_whatever_came_before():
    noise = ScanNoise(4)
    rng = np.random.default_rng(0)
    for index in rng.integers(0, 100_000, 50):
        reference = scan_rng(4, index)
        expected = (reference.standard_normal(361), reference.random(361))
        generator = noise.rng(index)
        assert_identical(generator.standard_normal(361), expected[0])
        assert_identical(generator.random(361), expected[1])
        generator.standard_normal(int(rng.integers(1, 50)))  # left part-way through


def test_negative_seeds_are_refused_like_numpy():
    with pytest.raises(ValueError):
        ScanNoise(-1)
    with pytest.raises(ValueError):
        np.random.default_rng([-1, 0])
