"""Occluded space reasoned over time (systems.occlusion.hidden), on its own: the hidden set
always holds every person of a random scene whose motion stays within the speed it grows at, a
shadow watched since the background was recorded stays empty, a person who walks into a shadow
is held there, and a shadow open to an entrance is always occupied."""

import math

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
import numpy as np
import pytest
from scipy import ndimage

from systems.occlusion.floor import ENTRANCE, WALL, Floor, FloorGrid
from systems.occlusion.hidden import HiddenSpace, ScannerCells, dilate, dilation_footprint
from systems.occlusion.planar.polygon import clip_by_convex, polygon_area
from systems.world.laser_raycast import cast_rays
from tests.helpers.occlusion_views import BEAMS, cast

DT = 1.0 / 37.5
SPEED = 1.6
BOX = [[0.2, -2.0], [5.0, -2.0], [5.0, 2.0], [0.2, 2.0]]
COLUMN = (2.0, 0.0, 0.2)
LEG = 0.06


ORIGIN_SCANNER = ((np.zeros(2), 0.0),)


def space(edges, scanners=ORIGIN_SCANNER, box=BOX, speed=SPEED):
    floor = Floor(vertices=box, edges=edges).validate()
    views = [(origin, yaw + BEAMS, 20.0) for origin, yaw in scanners]
    return HiddenSpace(floor, views, speed)


def scans(scanners, circles):
    """The scans of a scene of circles, by the simulated scanners' ray caster."""
    circles = np.asarray(circles, dtype=float).reshape(-1, 3)
    return [cast_rays(origin, yaw + BEAMS, circles, [], 20.0) for origin, yaw in scanners]


def test_dilate_is_scipys_binary_dilation():
    rng = np.random.default_rng(4)
    for reach in (0.0, 0.04, 0.12):
        footprint = dilation_footprint(reach, 0.05)
        mask = rng.random((37, 23)) < 0.05
        assert np.array_equal(dilate(mask, footprint), ndimage.binary_dilation(mask, footprint))


def test_footprint_covers_every_motion_of_the_reach_from_anywhere_in_a_cell():
    cell = 0.05
    for reach in (0.0, 0.01, 0.049, 0.05, 0.12):
        footprint = dilation_footprint(reach, cell)
        n = footprint.shape[0] // 2
        rng = np.random.default_rng(1)
        start = rng.uniform(-0.5 * cell, 0.5 * cell, (2000, 2))
        angle = rng.uniform(0, 2 * math.pi, 2000)
        end = start + reach * np.stack((np.cos(angle), np.sin(angle)), axis=1)
        offset = np.floor(end / cell + 0.5).astype(int) + n
        assert footprint[offset[:, 1], offset[:, 0]].all(), reach


def test_floor_grid_marks_the_floor_and_the_band_outside_its_entrances():
    floor = Floor(vertices=BOX, edges=[WALL, WALL, WALL, ENTRANCE])
    grid = FloorGrid.of(floor, 0.05)
    centres = grid.centres()
    x, y = centres[..., 0], centres[..., 1]
    assert grid.floor[(x > 0.3) & (x < 4.9) & (np.abs(y) < 1.9)].all()
    assert not grid.floor[(x > 5.1) | (np.abs(y) > 2.1)].any()
    band = centres[grid.entrance_band]
    assert band.size and np.all(band[:, 0] < 0.3) and np.all(band[:, 0] > 0.05)
    assert not (grid.entrance_band & (x > 0.2) & (np.abs(y) < 2.0)).any()
    # Reversing the vertices keeps each edge's kind with its edge.
    # BOX[::-1] runs v3, v2, v1, v0: its edge 3 (v0 to v3) is the west one.
    reversed_floor = Floor(vertices=BOX[::-1], edges=[WALL, WALL, WALL, ENTRANCE])
    assert reversed_floor.edge_kinds() == floor.edge_kinds()
    assert np.array_equal(FloorGrid.of(reversed_floor, 0.05).entrance_band, grid.entrance_band)


def test_scanner_cells_see_through_only_what_lies_before_every_return():
    grid = FloorGrid.of(Floor(vertices=BOX), 0.05)
    view = ScannerCells(grid, np.zeros(2), BEAMS, 20.0)
    ranges = cast([0, 0], BEAMS, [COLUMN], max_range=20.0)
    seen = view.seen_empty(ranges).reshape(grid.shape)
    centres = grid.centres()
    before = np.hypot(centres[..., 0], centres[..., 1]) < 1.7
    assert seen[before & (centres[..., 0] > 0.3)].all()
    behind = (centres[..., 0] > 2.3) & (np.abs(centres[..., 1]) < 0.05)
    assert not seen[behind].any()
    # Unknown beams see nothing; a blind scan sees nothing.
    assert not view.seen_empty(np.full(BEAMS.size, np.nan)).any()
    assert not view.seen_empty(np.zeros(BEAMS.size)).any()


def test_a_closed_shadow_holds_nobody_and_an_open_one_somebody():
    closed = space([WALL, WALL, WALL, WALL])
    opened = space([])
    ranges = [cast([0, 0], BEAMS, [COLUMN], max_range=20.0)]
    for hidden in (closed, opened):
        hidden.clear()
        for _ in range(300):
            hidden.update(ranges, DT)
    assert closed.occupied_area() == 0.0
    centres = opened.grid.centres()
    behind = (centres[..., 0] > 3.0) & (centres[..., 0] < 4.9) & (np.abs(centres[..., 1]) < 0.05)
    assert opened.occupied[behind].all()
    # Before the background is recorded every shadow is occupied.
    fresh = space([WALL, WALL, WALL, WALL])
    fresh.update(ranges, DT)
    assert fresh.occupied[behind].all()


def test_a_person_who_walks_into_a_closed_shadow_is_held_there_and_spreads():
    hidden = space([WALL, WALL, WALL, ENTRANCE])
    hidden.clear()
    centres = hidden.grid.centres()
    behind = (centres[..., 0] > 2.6) & (np.abs(centres[..., 1]) < 0.05)
    ranges = [cast([0, 0], BEAMS, [COLUMN], max_range=20.0)]
    for _ in range(60):
        hidden.update(ranges, DT)
    assert hidden.occupied_area() == 0.0  # the shadow is closed; the entrance is watched
    # The person comes in at the west entrance, walks to (3.0, 1.2) and then to (3.0, 0.0),
    # behind the column, at 1 m/s.
    path = np.vstack(
        (
            np.linspace([0.1, 1.2], [3.0, 1.2], int(2.9 / (1.0 * DT))),
            np.linspace([3.0, 1.2], [3.0, 0.0], int(1.2 / (1.0 * DT))),
        )
    )
    for p in path:
        hidden.update([cast([0, 0], BEAMS, [COLUMN, (*p, LEG)], max_range=20.0)], DT)
    i, j = hidden.grid.index_of(path[-1][None])
    assert hidden.occupied[i, j].all()
    held = hidden.occupied_area()
    # The person stands there: the hidden part grows (at most to the whole shadow), and it
    # stays in the shadow.
    ranges = [cast([0, 0], BEAMS, [COLUMN, (*path[-1], LEG)], max_range=20.0)]
    for _ in range(60):
        hidden.update(ranges, DT)
    assert hidden.occupied_area() > held
    assert hidden.occupied[behind].any()
    seen = hidden.seen_empty(ranges)
    assert not (hidden.occupied & ~hidden.band & seen).any()


def test_regions_are_dropped_where_nobody_can_be_and_clipped_to_where_somebody_can():
    hidden = space([WALL, WALL, WALL, WALL])
    hidden.clear()
    ranges = [cast([0, 0], BEAMS, [COLUMN], max_range=20.0)]
    hidden.update(ranges, DT)
    shadow = np.array([[2.2, -0.3], [5.0, -0.8], [5.0, 0.8], [2.2, 0.3]])
    assert hidden.restrict([(1, shadow)]) == []
    # Somebody may be in one corner of it: the region shrinks to that corner's hull.
    i, j = hidden.grid.index_of(np.array([[4.8, 0.6]]))
    hidden.occupied[i, j] = True
    ((kind, kept),) = hidden.restrict([(1, shadow)])
    assert kind == 1 and 0 < abs(polygon_area(kept)) < 0.02
    assert np.all(kept[:, 0] > 4.7)
    # Occupied all over: the region is kept as it is.
    hidden.reset()
    ((_, whole),) = hidden.restrict([(2, shadow)])
    assert whole is shadow


def test_clip_by_convex_returns_the_intersection():
    square = np.array([[0, 0], [2, 0], [2, 2], [0, 2]], float)
    clip = np.array([[1, 1], [3, 1], [3, 3], [1, 3]], float)
    assert abs(polygon_area(clip_by_convex(square, clip))) == pytest.approx(1.0)
    far = clip + 10
    assert clip_by_convex(square, far).shape == (0, 2)


walk = st.tuples(
    st.floats(0.5, 4.8),
    st.floats(-1.8, 1.8),
    st.floats(0.0, 2 * math.pi),
    st.floats(0.2, 1.0),
)


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    people=st.lists(walk, min_size=1, max_size=3),
    columns=st.lists(
        st.tuples(st.floats(1.0, 4.5), st.floats(-1.5, 1.5), st.floats(0.1, 0.3)), max_size=3
    ),
    second=st.booleans(),
    seed=st.integers(0, 2**16),
)
def test_hidden_set_always_holds_every_person_of_a_random_scene(people, columns, second, seed):
    """People enter through the west entrance (x = 0.2) or stand on the floor from the start
    (then the set starts as the whole floor, the background not being recorded yet), and walk
    at up to SPEED in random directions, turning at random, staying on the floor; with random
    columns and one or two scanners. Every leg's centre cell is always in the set. A floor of
    walls with nobody in it keeps the set empty."""
    rng = np.random.default_rng(seed)
    scanners = [(np.zeros(2), 0.0)] + ([(np.array([5.2, 1.9]), math.pi)] if second else [])
    columns = [c for c in columns if all(np.hypot(c[0] - p[0], c[1] - p[1]) > 0.5 for p in people)]
    hidden = space([WALL, WALL, WALL, ENTRANCE], scanners=scanners)
    empty = space([WALL, WALL, WALL, WALL], scanners=scanners)
    empty.clear()
    start_inside = rng.random() < 0.5
    if not start_inside:
        hidden.clear()
        people = [(0.1, y, 0.0, s) for _, y, _, s in people]
    state = [np.array([x, y]) for x, y, _, _ in people]
    heading = [h for _, _, h, _ in people]
    for _ in range(40):
        circles = list(columns)
        legs = []
        for k, (_, _, _, speed) in enumerate(people):
            heading[k] += rng.normal(0, 0.5)
            step = speed * SPEED * DT * np.array([math.cos(heading[k]), math.sin(heading[k])])
            nxt = state[k] + step
            if not (0.3 < nxt[0] < 4.9 and -1.9 < nxt[1] < 1.9) and state[k][0] > 0.25:
                heading[k] += math.pi
                nxt = state[k]
            if any(np.hypot(nxt[0] - c[0], nxt[1] - c[1]) < c[2] + 0.2 for c in columns):
                nxt = state[k]
            state[k] = nxt
            for side in (-0.08, 0.08):
                leg = state[k] + side * np.array([-math.sin(heading[k]), math.cos(heading[k])])
                legs.append(leg)
                circles.append((leg[0], leg[1], LEG))
        occupied = hidden.update(scans(scanners, circles), DT)
        empty.update(scans(scanners, columns), DT)
        for leg in legs:
            i, j = hidden.grid.index_of(leg[None])
            if hidden.grid.floor[i, j].all():
                assert occupied[i, j].all(), leg
        assert empty.occupied_area() == 0.0
