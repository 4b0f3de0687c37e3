"""The occluded-space set's compiled kernels (systems.occlusion.hidden_kernel) against the numpy
reference of systems.occlusion.hidden: the same set H after every update, and the same cells of
every polygon, bit for bit (boolean outputs of the same float64 arithmetic in the same order)."""

import math

import numpy as np
import pytest

from systems import kernel_tools
from systems.occlusion.floor import ENTRANCE, FENCE, WALL, Floor
from systems.occlusion.hidden import HiddenSpace
from systems.world.laser_raycast import cast_rays

pytestmark = pytest.mark.parity

BOX = [[0.2, -2.0], [5.0, -2.0], [5.0, 2.0], [0.2, 2.0]]


def _views(rng):
    """One to three scanners with different beam counts, spacings and ranges."""
    views = []
    for _ in range(rng.integers(1, 4)):
        origin = rng.uniform([-0.5, -2.5], [5.5, 2.5])
        yaw = rng.uniform(-math.pi, math.pi)
        count = int(rng.integers(2, 400))
        span = rng.uniform(0.3, 1.5) * math.pi
        views.append(
            (origin, yaw + np.linspace(-0.5 * span, 0.5 * span, count), rng.uniform(3, 20))
        )
    return views


def _scan(rng, view, circles):
    """The ray-cast scan of the circles, with some beams unknown (NaN, -inf, 0, negative) and
    some without a return."""
    origin, angles, max_range = view
    ranges = cast_rays(origin, angles, circles, [], max_range)
    odd = rng.random(angles.size)
    ranges[odd < 0.02] = np.nan
    ranges[(odd >= 0.02) & (odd < 0.03)] = -np.inf
    ranges[(odd >= 0.03) & (odd < 0.04)] = 0.0
    ranges[(odd >= 0.04) & (odd < 0.05)] = -1.0
    ranges[(odd >= 0.05) & (odd < 0.08)] = np.inf
    return ranges


def _pair(rng):
    edges = [rng.choice([WALL, FENCE, ENTRANCE]) for _ in range(4)]
    floor = Floor(vertices=BOX, edges=edges).validate()
    views = _views(rng)
    speed = rng.uniform(0.5, 3.0)
    cell = rng.choice([0.04, 0.05, 0.1])
    return views, [HiddenSpace(floor, views, speed, cell) for _ in range(2)]


@pytest.mark.parametrize("seed", range(10))
def test_compiled_update_is_bit_identical_to_the_reference(seed):
    """Random floors, scanners, people and time steps (zero, short and long), from the
    uncleared and the cleared set: H is the same after each of 25 updates."""
    rng = np.random.default_rng(seed)
    views, (compiled, reference) = _pair(rng)
    if rng.random() < 0.5:
        compiled.clear()
        reference.clear()
    for _ in range(25):
        circles = np.column_stack(
            (rng.uniform(0.2, 5.0, 4), rng.uniform(-2.0, 2.0, 4), rng.uniform(0.05, 0.4, 4))
        )
        scans = [_scan(rng, view, circles) for view in views]
        dt = float(rng.choice([0.0, 1.0 / 37.5, rng.uniform(0.0, 0.5)]))
        got = compiled.update(scans, dt)
        with kernel_tools.reference():
            expected = reference.update(scans, dt)
        assert got.dtype == expected.dtype == bool
        assert np.array_equal(got, expected)
        assert np.array_equal(compiled.occupied, reference.occupied)


def _polygon(rng):
    """A random star-shaped polygon, a sliver, or a polygon reaching off the grid."""
    kind = rng.integers(0, 3)
    centre = rng.uniform([-1.0, -3.0], [6.0, 3.0])
    if kind == 0:
        angles = np.sort(rng.uniform(0, 2 * math.pi, rng.integers(3, 12)))
        radii = rng.uniform(0.05, 1.5, angles.size)
        return centre + np.column_stack((radii * np.cos(angles), radii * np.sin(angles)))
    if kind == 1:
        direction = rng.normal(size=2)
        direction /= np.linalg.norm(direction)
        normal = np.array([-direction[1], direction[0]]) * rng.uniform(1e-4, 0.02)
        length = rng.uniform(0.1, 3.0)
        return np.array([centre, centre + length * direction, centre + length * direction + normal])
    return centre + rng.uniform(-4.0, 4.0, (int(rng.integers(3, 7)), 2))


@pytest.mark.parametrize("seed", range(10))
def test_compiled_cells_of_a_polygon_are_bit_identical_to_the_reference(seed):
    """cells_of on random polygons (star-shaped, slivers thinner than a cell, and ones that
    reach beyond the grid): the same window, inside cells and touched cells."""
    rng = np.random.default_rng(100 + seed)
    _, (compiled, reference) = _pair(rng)
    for _ in range(40):
        polygon = _polygon(rng)
        got = compiled._cells_of(np.ascontiguousarray(polygon, dtype=float))
        with kernel_tools.reference():
            expected = reference._cells_of(np.ascontiguousarray(polygon, dtype=float))
        assert got[:2] == expected[:2]
        assert np.array_equal(got[2], expected[2])
        assert np.array_equal(got[3], expected[3])
