"""Tests of the laser-shadow finder (experiments.campaign.shadows) and the campaign's shadow
families (experiments.campaign.shadow_families): the finder's coverage test
(systems.occlusion.coverage.visible_points on ray-cast backgrounds) against the simulated
scanners' own ray caster (systems.world.laser_raycast), each family's people hidden, leg by leg
as the simulated people place them, where the family says, and every family on a floor with
walls.
"""

import math

from hypothesis import given, settings
from hypothesis import strategies as st
import numpy as np
import pytest

from experiments.campaign import shadows as sh
from experiments.campaign.scenario_generator import (
    A_H,
    FAMILIES,
    K_H,
    LASER_PROTECTED_REGION,
    OUTSIDE_ACCELERATION_MAX,
    background_recorded,
    generate,
)
from experiments.campaign.shadow_families import (
    HIDDEN_DT,
    LATEST_HIDING,
    MIN_WALK_HIDDEN,
    SHADOW_FAMILIES,
    FloorMismatchError,
)
from ssm_diagram.coverage import scanner_backgrounds
from ssm_diagram.models import cell_solids
from ssm_diagram.scenario import load_scenario
from systems.occlusion.floor import Floor
from systems.world.cell_obstacles import footprints
from systems.world.laser_raycast import cast_rays
from systems.world.people import People

SEEDS = range(4)
DURATION = 20.0
CELL = load_scenario(None).tracker
SOLIDS = cell_solids()
VIEWS = scanner_backgrounds(CELL, SOLIDS)
POLYGONS = [polygon for _, polygon in footprints(SOLIDS, CELL.scanners.values())]
BEAM_STEP = math.radians(0.5)  # rad, the random scenes' beam spacing
# A floor walled east and west, just beyond the columns: open toward the conveyor and the far
# side. The families whose people come in from the east or west cannot keep off its walls.
WALLED = Floor(
    vertices=[[-3.05, -1.25], [3.05, -1.25], [3.05, 4.5], [-3.05, 4.5]],
    edges=["entrance", "wall", "entrance", "wall"],
)
WALLED_UNFIT = {"passing_by", "pass_then_turn", "column_shadow", "shadow_from_outside"}


def _column(sign: float) -> int:
    """The index of column B (sign +1, at x = 2.5 m) or A (-1) among the cell's obstacles."""
    return next(k for k, p in enumerate(POLYGONS) if np.allclose(p.mean(axis=0), [sign * 2.5, 0.0]))


def _seen_by_ray(point, scanner, polygons) -> bool | None:
    """Whether the simulated scanners' ray caster sees the point from the scanner (x, y, yaw,
    field of view, range) along the exact ray to it; None where the answer sits on a boundary
    (a grazing ray, the edge of the field of view or of the range)."""
    x, y, yaw, fov, reach = scanner
    d = np.asarray(point, float) - (x, y)
    distance = float(np.hypot(*d))
    bearing = math.remainder(math.atan2(d[1], d[0]) - yaw, 2 * math.pi)
    if distance < 1e-6 or abs(distance - reach) < 1e-6:
        return None
    if fov >= 2 * math.pi:
        # A full circle's first and last beams face each other across bearing pi, a beam
        # apart: the coverage test takes that gap for the edge of the field of view.
        if bearing > math.pi - BEAM_STEP - 1e-6 or bearing < -math.pi + 1e-6:
            return None
    else:
        if abs(abs(bearing) - fov / 2) < 1e-6:
            return None
        if abs(bearing) > fov / 2:
            return False
    if distance > reach:
        return False
    hit = cast_rays([x, y], [math.atan2(d[1], d[0])], [], polygons, 1e6)[0]
    if abs(hit - distance) < 1e-6:
        return None
    return bool(hit > distance)


def _seen_clearly(point, scanner, polygons) -> bool | None:
    """_seen_by_ray's answer where it is the same for the point turned about the scanner by
    up to 1.5 beams either way (away from a shadow's edge, which a scan resolves only to a
    beam); None elsewhere."""
    x, y = scanner[:2]
    d = np.asarray(point, float) - (x, y)
    answers = set()
    for turn in (-1.5 * BEAM_STEP, 0.0, 1.5 * BEAM_STEP):
        c, s = math.cos(turn), math.sin(turn)
        turned = (x + c * d[0] - s * d[1], y + s * d[0] + c * d[1])
        answers.add(_seen_by_ray(turned, scanner, polygons))
    return answers.pop() if len(answers) == 1 else None


def _view(scanner, polygons):
    """The scanner's (origin, increasing bearings, background ranges, max range), its beams
    BEAM_STEP apart ray-cast by the simulated scanners' ray caster."""
    x, y, yaw, fov, reach = scanner
    count = round(fov / BEAM_STEP) + (0 if fov >= 2 * math.pi else 1)
    angles = yaw - fov / 2 + BEAM_STEP * np.arange(count)
    return np.array([x, y]), angles, cast_rays([x, y], angles, [], polygons, reach), reach


def _legs_unseen(people: People, t: float) -> bool:
    """Whether no beam of any of the cell's scanners hits a leg at time t: every beam reads
    what it reads without the legs."""
    rows = people.legs_at(t)
    legs = rows[rows[:, 0] > 0, 1:4]
    assert len(legs), f"nobody present at t = {t}"
    for params in CELL.scanners.values():
        angles = CELL.beams(params.name)[0] + params.mount_yaw
        origin = [params.mount_x, params.mount_y]
        empty = cast_rays(origin, angles, [], POLYGONS, params.max_range)
        with_legs = cast_rays(origin, angles, legs, POLYGONS, params.max_range)
        if not np.array_equal(empty, with_legs):
            return False
    return True


def _times(intervals) -> np.ndarray:
    return np.concatenate([np.arange(a, b + 1e-9, HIDDEN_DT) for a, b in intervals] or [[]])


# ------------------------------------------------------------------------------ the finder
def test_the_cell_has_a_wedge_behind_each_column():
    shadows = sh.find_shadows(VIEWS, POLYGONS, LASER_PROTECTED_REGION)
    by_obstacle = {}
    for shadow in shadows:  # largest first: each obstacle's main shadow
        by_obstacle.setdefault(shadow.obstacle, shadow)
    for sign in (1.0, -1.0):
        wedge = by_obstacle[_column(sign)]
        assert wedge.reaches_edge and wedge.area > 0.5
        # Behind the column, away from the scanner that faces it; the spot the trials found.
        assert np.all(sign * wedge.points[:, 0] > 2.35)
        spot = np.array([[sign * 2.85, -0.03]])
        assert sh.hidden(spot, VIEWS)[0]
        assert np.min(np.hypot(*(wedge.points - spot).T)) < wedge.spacing
        assert set(map(tuple, wedge.boundary)) <= set(map(tuple, wedge.points))
    # Every sample of every shadow is hidden; out in the open the scanners see.
    for shadow in shadows:
        assert sh.hidden(shadow.points, VIEWS).all()
    assert not sh.hidden([[0.0, 1.0], [2.85, 0.6], [-2.85, 0.6]], VIEWS).any()


def test_clearance_keeps_discs_that_fit():
    thin = sh.find_shadows(VIEWS, POLYGONS, LASER_PROTECTED_REGION, clearance=0.06)
    for shadow in thin:
        assert sh.hidden_discs(shadow.points, 0.06, VIEWS, POLYGONS).all()
    assert sum(s.area for s in thin) < sum(
        s.area for s in sh.find_shadows(VIEWS, POLYGONS, LASER_PROTECTED_REGION)
    )


def test_a_floor_keeps_the_shadows_inside_it():
    inside = sh.find_shadows(VIEWS, POLYGONS, LASER_PROTECTED_REGION, floor=WALLED.polygon())
    assert inside
    for shadow in inside:
        assert np.all(np.abs(shadow.points[:, 0]) <= 3.05 + 1e-9)
        assert np.all(shadow.points[:, 1] >= -1.25 - 1e-9)


boxes = st.lists(
    st.tuples(
        st.floats(-3.0, 3.0),
        st.floats(-3.0, 3.0),
        st.floats(0.05, 1.0),
        st.floats(0.05, 1.0),
    ),
    min_size=0,
    max_size=4,
)
scanners = st.lists(
    st.tuples(
        st.floats(-4.0, 4.0),
        st.floats(-4.0, 4.0),
        st.floats(-math.pi, math.pi),
        st.sampled_from([90.0, 180.0, 270.0, 360.0]),
        st.floats(2.0, 10.0),
    ),
    min_size=1,
    max_size=3,
)


def _scene(box_draws, scanner_draws):
    """(obstacle polygons, scanners (x, y, yaw, field of view, range), their views)."""
    polygons = [
        np.array([(x - w, y - h), (x + w, y - h), (x + w, y + h), (x - w, y + h)])
        for x, y, w, h in box_draws
    ]
    placed = [(x, y, yaw, math.radians(fov), reach) for x, y, yaw, fov, reach in scanner_draws]
    # A scanner inside an obstacle sees nothing at all: keep them outside.
    points = np.array([s[:2] for s in placed])
    inside = sh.inside_obstacles(points, polygons)
    placed = [s for s, i in zip(placed, inside, strict=True) if not i]
    return polygons, placed, [_view(s, polygons) for s in placed]


@settings(max_examples=30, deadline=None)
@given(boxes, scanners, st.lists(st.tuples(st.floats(-5, 5), st.floats(-5, 5)), max_size=40))
def test_hidden_agrees_with_the_scanners_ray_caster(box_draws, scanner_draws, points):
    polygons, placed, views = _scene(box_draws, scanner_draws)
    points = np.array(points, float).reshape(-1, 2)
    hidden = sh.hidden(points, views)
    for point, claimed in zip(points, hidden, strict=True):
        seen = [_seen_clearly(point, s, polygons) for s in placed]
        if claimed:
            assert True not in seen, (point, seen)
        elif None not in seen:
            assert any(seen), (point, seen)


@settings(max_examples=12, deadline=None)
@given(boxes, scanners)
def test_shadow_points_are_hidden_and_the_rest_is_seen(box_draws, scanner_draws):
    polygons, placed, views = _scene(box_draws, scanner_draws)
    region = (-3.0, 3.0, -3.0, 3.0)
    found = sh.find_shadows(views, polygons, region, spacing=0.25)
    inside = np.concatenate([s.points for s in found] or [np.zeros((0, 2))])
    for point in inside:
        assert True not in [_seen_clearly(point, s, polygons) for s in placed], point
    xs = np.arange(-3.0, 3.0 + 0.125, 0.25)
    grid = np.stack(np.meshgrid(xs, xs, indexing="ij"), axis=-1).reshape(-1, 2)
    in_shadow = {tuple(np.round(p, 9)) for p in inside}
    free = ~sh.inside_obstacles(grid, polygons)
    for point in grid[free]:
        if tuple(np.round(point, 9)) in in_shadow:
            continue
        seen = [_seen_clearly(point, s, polygons) for s in placed]
        assert None in seen or any(seen), point


# ------------------------------------------------------------------------------ the families
def test_the_shadow_families_are_campaign_defaults():
    assert set(SHADOW_FAMILIES) <= set(FAMILIES)
    assert len(set(FAMILIES)) == len(FAMILIES)


@pytest.mark.parametrize("family", SHADOW_FAMILIES)
def test_a_shadow_family_is_the_same_for_the_same_seed(family):
    a, b = generate(3, family=family), generate(3, family=family)
    assert a.draws == b.draws and a.scenario.people == b.scenario.people
    assert generate(4, family=family).draws != a.draws


@pytest.mark.parametrize("family", SHADOW_FAMILIES)
def test_shadow_family_people_are_hidden_where_the_family_says(family):
    for seed in SEEDS:
        generated = generate(seed, family=family, tracker="laser", duration=DURATION)
        scenario = generated.scenario
        people = scenario.people
        drawn = generated.draws["people"]
        everyone = People(people, max_people=len(people))
        for k, (person, draws) in enumerate(zip(people, drawn, strict=True)):
            # Nobody is in the cell while the background is recorded.
            assert person.start_time >= background_recorded(scenario.tracker)
            # The design envelope, unless the trial is flagged outside it.
            outside = generated.outside_envelope and k == 0
            assert (max(person.speeds) > K_H) == outside
            assert person.acceleration <= (OUTSIDE_ACCELERATION_MAX if outside else A_H)
            must = draws["must_hide_s"]
            if family == "shadow_walk_through":
                assert not must
                hidden = sum(b - a + HIDDEN_DT for a, b in draws["hidden_s"])
                assert hidden >= MIN_WALK_HIDDEN - 1e-9
                times = _times(draws["hidden_s"])
            else:
                assert must, (seed, k)
                times = _times(must)
                assert must[0][0] <= LATEST_HIDING * DURATION
                # The generator's hidden times cover what the family requires.
                assert all(
                    any(a - 1e-6 <= t <= b + 1e-6 for a, b in draws["hidden_s"]) for t in times
                )
            alone = People([person], max_people=1)
            for t in times[:: max(1, len(times) // 25)]:
                assert _legs_unseen(alone, float(t)), (seed, k, t)
            if family == "shadow_stand":
                rail = generated.draws["rail_half_length_m"]
                speed = generated.draws["robot_speed_mps"]
                assert must[0][1] - must[0][0] >= 4 * rail / speed  # a whole round trip
            if family == "shadow_from_outside":
                # Hidden from the moment they enter, until they leave the shadow.
                assert must[0][0] <= person.start_time + 1.5 * HIDDEN_DT
        if family == "shadow_swap":
            assert len(people) == 2
            # Both hidden at once while they wait; then each ends where the other began.
            first, second = people
            assert first.waypoints[2] == second.waypoints[1]
            assert second.waypoints[3] == first.waypoints[1]
            both = _times(drawn[0]["must_hide_s"])
            assert _legs_unseen(everyone, float(both[len(both) // 2]))
        if family == "shadow_dash":
            for person in people:
                dash_to = np.array(person.waypoints[2])
                assert abs(dash_to[0]) <= generated.draws["rail_half_length_m"] + 1e-9


# ------------------------------------------------------------------------------ the floor
@pytest.mark.parametrize("family", FAMILIES)
def test_every_family_keeps_off_the_walls_of_the_floor(family):
    """On a floor walled east and west every family's people cross no wall and enter after the
    background; the families that come in from the east or west cannot, and say so."""
    for seed in range(2):
        if family in WALLED_UNFIT:
            with pytest.raises(FloorMismatchError, match=family):
                generate(seed, family=family, tracker="laser", floor=WALLED)
            continue
        generated = generate(seed, family=family, tracker="laser", floor=WALLED)
        scenario = generated.scenario
        assert scenario.floor == WALLED
        scenario.validate()
        for person in scenario.people:
            assert not WALLED.crossing_segments(person.waypoints), (seed, person.waypoints)
            assert person.start_time >= background_recorded(scenario.tracker)


@pytest.mark.parametrize("family", FAMILIES)
def test_everyone_enters_after_the_background_is_recorded(family):
    for seed in range(3):
        for tracker in ("oracle", "laser"):
            people = generate(seed, family=family, tracker=tracker).scenario.people
            recorded = background_recorded(load_scenario(None).tracker)
            assert all(p.start_time >= recorded for p in people), (seed, tracker)
