"""Tests of the occlusion detector (NISTIR 7851 Appendix A) on hand-built geometry."""

import math

import numpy as np
from occlusion_oracles import grid_occlusion
from pydrake.common.yaml import yaml_load_typed
from pydrake.systems.analysis import Simulator
import pytest
from scipy.integrate import quad

from experiments.bench import benchmark_occlusion
from systems import occlusion_compute
from systems.formats import (
    DYNAMIC,
    STATIC,
    occlusion_regions_size,
    pack_fitted_occlusion_regions,
    pack_scan,
    unpack_occlusion_regions,
)
from systems.occlusion import OcclusionDetector
from systems.occlusion_compute import compute_occlusion
from systems.occlusion_port import (
    fit_regions,
    pack_occlusion_regions,
    pack_occlusion_result,
    simplify_conservative,
)
from systems.occlusion_rings import OcclusionCache, RingContext, rings_for
from systems.occlusion_types import OcclusionParams, ScannerView
from systems.planar_graph import (
    GeometryError,
    find_polygons_by_walking,
    node_segments,
    normalize_polygon,
    planar_faces,
    unique_polygons,
)
from systems.polygon2d import (
    convex_hull,
    point_segment_distance,
    points_in_polygon,
    polygon_area,
)

BEAMS = np.radians(np.linspace(-90.0, 90.0, 361))  # SICK LMS 291, 0.5°
FINE_BEAMS = np.radians(np.linspace(-90.0, 90.0, 721))
RECT = [[0.5, -2.0], [5.5, -2.0], [5.5, 2.0], [0.5, 2.0]]


def cast(origin, angles, circles=(), walls=(), max_range=20.0):
    """An independent ray caster: nearest hit on circles (x, y, r) and segments."""
    origin = np.asarray(origin, float)
    out = np.full(len(angles), np.inf)
    for k, a in enumerate(angles):
        u = np.array([math.cos(a), math.sin(a)])
        best = np.inf
        for cx, cy, cr in circles:
            w = np.array([cx, cy]) - origin
            b = float(u @ w)
            disc = b * b - (float(w @ w) - cr * cr)
            if disc >= 0 and b - math.sqrt(disc) > 0:
                best = min(best, b - math.sqrt(disc))
        for (x1, y1), (x2, y2) in walls:
            d = np.array([x2 - x1, y2 - y1])
            a0 = np.array([x1, y1]) - origin
            den = u[0] * d[1] - u[1] * d[0]
            if abs(den) < 1e-12:
                continue
            t = (a0[0] * d[1] - a0[1] * d[0]) / den
            s = (a0[0] * u[1] - a0[1] * u[0]) / den
            if t > 0 and 0 <= s <= 1:
                best = min(best, t)
        out[k] = best if best <= max_range else np.inf
    return out


def view(origin, yaw, circles=(), walls=(), beams=BEAMS, max_range=20.0, ranges=None):
    angles = yaw + beams
    if ranges is None:
        ranges = cast(origin, angles, circles, walls, max_range)
    return ScannerView(np.asarray(origin, float), angles, ranges, max_range)


def in_any(polygons, points):
    points = np.asarray(points, float).reshape(-1, 2)
    out = np.zeros(points.shape[0], dtype=bool)
    for poly in polygons:
        out |= points_in_polygon(points, poly)
    return out


def ring(center, radius, n=24):
    a = np.linspace(0, 2 * math.pi, n, endpoint=False)
    return np.column_stack([center[0] + radius * np.cos(a), center[1] + radius * np.sin(a)])


def assert_matches_grid(result, views, backgrounds, params, rel=0.04, abs_tol=0.03):
    grid = grid_occlusion(views, backgrounds, params, resolution=0.01)
    assert not result.fallback, result.flags
    assert result.static_area == pytest.approx(grid.static_area, rel=rel, abs=abs_tol)
    assert result.dynamic_area == pytest.approx(grid.dynamic_area, rel=rel, abs=abs_tol)
    return grid


# --------------------------------------------------------------------------
# Geometry with a known answer.


def circle_shadow_area(origin, circle, rect):
    """The exact area, inside an axis-aligned rectangle the rays enter once, that the
    circle hides from the origin (its own disk included), by quadrature."""
    (_, y0), (x1, y1) = rect[0], rect[2]
    w = np.array(circle[:2]) - origin
    dist = math.hypot(*w)
    half = math.asin(circle[2] / dist)
    mid = math.atan2(w[1], w[0])

    def integrand(phi):
        u = np.array([math.cos(phi), math.sin(phi)])
        b = float(u @ w)
        near = b - math.sqrt(max(b * b - (w @ w - circle[2] ** 2), 0.0))
        exits = [(x1 - origin[0]) / u[0]]
        if u[1] > 0:
            exits.append((y1 - origin[1]) / u[1])
        elif u[1] < 0:
            exits.append((y0 - origin[1]) / u[1])
        far = min(exits)
        return 0.5 * (far * far - near * near)

    area, _ = quad(integrand, mid - half, mid + half, epsabs=1e-12, limit=200)
    return area, mid, half, dist


def test_single_circle_gives_one_dynamic_shadow_of_the_analytic_area():
    params = OcclusionParams(protected_polygon=[[0.5, -3.0], [6.0, -3.0], [6.0, 3.0], [0.5, 3.0]])
    circle = (2.5, 0.3, 0.3)
    scanner = view((0.0, 0.0), 0.0, [circle], beams=FINE_BEAMS)
    result = compute_occlusion([scanner], None, params)
    assert result.ok and result.static == []
    assert len(result.dynamic) == 1
    exact, mid, half, dist = circle_shadow_area(np.zeros(2), circle, params.protected_polygon)
    assert result.dynamic_area == pytest.approx(exact, rel=0.02)
    assert polygon_area(result.dynamic[0]) == pytest.approx(result.dynamic_area, rel=1e-9)
    # The shape, not just the area: well inside the shadow is occluded, beside it is not.
    phis = mid + np.linspace(-0.8, 0.8, 9) * half
    inside = [(r * math.cos(p), r * math.sin(p)) for p in phis for r in (dist + 0.3, 5.0)]
    assert in_any(result.dynamic, inside).all()
    beside = [
        (r * math.cos(p), r * math.sin(p))
        for p in (mid - 1.3 * half, mid + 1.3 * half)
        for r in (dist, 4.0, 5.5)
    ]
    assert not in_any(result.dynamic, beside).any()
    assert not in_any(result.dynamic, [(1.5, 0.18), (2.0, 0.24)]).any()  # in front
    # With the 0.5° scanner the beam sectors set the error; the grid agrees.
    coarse = view((0.0, 0.0), 0.0, [circle])
    result = compute_occlusion([coarse], None, params)
    assert result.dynamic_area == pytest.approx(exact, rel=0.05)
    assert_matches_grid(result, [coarse], None, params)


def test_two_scanners_facing_each_other_column_is_static_only_where_neither_sees():
    params = OcclusionParams(protected_polygon=RECT)
    column = [(3.0, 0.3, 0.3)]
    views = [view((0.0, 0.0), 0.0, column), view((6.0, 0.0), math.pi, column)]
    result = compute_occlusion(views, views, params)
    assert result.ok and result.dynamic == []
    assert len(result.static) == 1
    grid = assert_matches_grid(result, views, views, params, rel=0.03)
    assert grid.static_area > 0.2
    # The column itself and the lens between the two shadows are static...
    assert in_any(result.static, [(3.0, 0.3), (3.0, 0.58), (2.8, 0.3), (3.2, 0.3)]).all()
    # ...while behind the column from one scanner but seen by the other is not.
    assert not in_any(result.static, [(4.5, 0.3), (1.5, 0.3), (5.0, 0.45), (1.0, 0.2)]).any()
    assert_no_straight_vertices(result.static[0])


def test_person_behind_another_from_one_scanner_but_seen_by_the_other_is_not_occluded():
    params = OcclusionParams(protected_polygon=[[0.5, -2.5], [5.5, -2.5], [5.5, 2.5], [0.5, 2.5]])
    near, far = (2.0, 0.0, 0.2), (4.0, 0.0, 0.2)
    views = [view((0.0, 0.0), 0.0, [near, far]), view((3.0, -3.0), math.pi / 2, [near, far])]
    empty = [view((0.0, 0.0), 0.0), view((3.0, -3.0), math.pi / 2)]
    result = compute_occlusion(views, empty, params)
    assert result.ok and result.static == []
    assert_matches_grid(result, views, empty, params)
    # Scanner A alone cannot see the far person (its whole disk is in A's shadow).
    alone = compute_occlusion(views[:1], empty[:1], params)
    assert in_any(alone.dynamic, ring(far[:2], far[2] + 0.05)).all()
    # Both together: the far person's side facing B, and the gap between the two
    # people, are visible.
    facing_b = np.array(far[:2]) + (far[2] + 0.05) * np.array([-1.0, -3.0]) / math.sqrt(10)
    assert not in_any(result.dynamic, [facing_b, (3.0, 0.0), (3.0, 0.25), (2.5, 0.1)]).any()
    around = in_any(result.dynamic, ring(far[:2], far[2] + 0.05))
    assert around.mean() < 0.5


def test_person_hidden_from_both_scanners_is_occluded():
    params = OcclusionParams(protected_polygon=RECT)
    people = [(2.0, 0.0, 0.25), (3.0, 0.0, 0.15), (4.0, 0.0, 0.25)]  # middle one hidden
    views = [view((0.0, 0.0), 0.0, people), view((6.0, 0.0), math.pi, people)]
    seen_without = [view((0.0, 0.0), 0.0, people[::2]), view((6.0, 0.0), math.pi, people[::2])]
    for a, b in zip(views, seen_without, strict=True):
        assert np.array_equal(a.ranges, b.ranges)  # the scans cannot tell it is there
    empty = [view((0.0, 0.0), 0.0), view((6.0, 0.0), math.pi)]
    result = compute_occlusion(views, empty, params)
    assert result.ok and result.static == []
    hidden = people[1]
    assert in_any(result.dynamic, ring(hidden[:2], hidden[2] + 0.05)).all()
    assert in_any(result.dynamic, [hidden[:2]]).all()
    assert_matches_grid(result, views, empty, params)


def test_all_inf_scans_leave_nothing_occluded_within_range():
    params = OcclusionParams(protected_polygon=RECT)
    for views in ([view((0.0, 0.0), 0.0)], [view((0.0, 0.0), 0.0), view((6.0, 0.0), math.pi)]):
        result = compute_occlusion(views, views, params)
        assert result.ok
        assert result.static == [] and result.dynamic == []
        assert result.protected_area == pytest.approx(20.0)
        result = compute_occlusion(views, None, params)
        assert result.static == [] and result.dynamic == []
    # Beyond max range nothing is known: that part is static occlusion.
    short = [view((0.0, 0.0), 0.0, max_range=3.0)]
    seen, _ = quad(lambda x: 2 * min(2.0, math.sqrt(9.0 - x * x)), 0.5, 3.0)
    exact = OcclusionParams(protected_polygon=RECT, range_merge_tolerance=0.0)
    result = compute_occlusion(short, short, exact)
    assert result.dynamic == []
    assert result.static_area == pytest.approx(20.0 - seen, rel=1e-3)
    assert_matches_grid(result, short, short, params, rel=0.01)
    # Merging the max-range arc into chords (sagitta <= 3 cm) only adds a little.
    result = compute_occlusion(short, short, params)
    assert 20.0 - seen - 1e-3 < result.static_area < 20.0 - seen + 0.1


def test_all_nan_scanner_counts_its_coverage_as_unknown():
    params = OcclusionParams(protected_polygon=RECT)
    column = [(3.0, 0.3, 0.3)]
    background = [view((0.0, 0.0), 0.0, column), view((6.0, 0.0), math.pi, column)]
    dead = view((6.0, 0.0), math.pi, ranges=np.full(BEAMS.size, np.nan))
    views = [background[0], dead]
    result = compute_occlusion(views, background, params)
    assert result.ok and "unknown_beams" in result.flags
    assert_matches_grid(result, views, background, params, rel=0.03)
    # Behind the column from A, only B could see: unknown now, so occluded.
    assert in_any(result.dynamic, [(4.5, 0.3), (5.0, 0.4)]).all()
    assert not in_any(result.dynamic + result.static, [(1.5, 1.0), (4.5, -1.5)]).any()
    # A lone all-NaN scanner: the whole protected area is unknown.
    lone = [view((0.0, 0.0), 0.0, ranges=np.full(BEAMS.size, np.nan))]
    result = compute_occlusion(lone, [view((0.0, 0.0), 0.0)], params)
    assert result.ok
    assert result.dynamic_area == pytest.approx(20.0, rel=1e-9)
    assert len(result.dynamic) == 1 and result.dynamic[0].shape == (4, 2)  # no straight vertices
    # A scanner inside the protected area: what it alone saw is now unknown, and the
    # merged regions carry no straight vertices (its sensor node lies on an edge).
    inner = [view((3.0, 0.0), 0.0, ranges=np.full(BEAMS.size, np.nan))]
    result = compute_occlusion(inner, [view((3.0, 0.0), 0.0)], params)
    assert result.ok and len(result.static) == len(result.dynamic) == 1
    assert result.static[0].shape == result.dynamic[0].shape == (4, 2)
    assert result.static_area == pytest.approx(10.0) and result.dynamic_area == pytest.approx(10.0)
    # A few dropped beams: the sectors next to them count as unknown, never visible.
    ranges = cast((0.0, 0.0), BEAMS)
    ranges[[100, 101, 250]] = np.nan
    result = compute_occlusion(
        [view((0.0, 0.0), 0.0, ranges=ranges)], [view((0.0, 0.0), 0.0)], params
    )
    assert 0 < result.dynamic_area < 1.0
    for k in (100.5, 250):
        bearing = np.interp(k, np.arange(BEAMS.size), BEAMS)
        assert in_any(result.dynamic, [(2.5 * math.cos(bearing), 2.5 * math.sin(bearing))]).all()


def test_static_objects_are_not_reported_as_dynamic():
    params = OcclusionParams(protected_polygon=RECT)
    column, person = (3.0, 0.3, 0.3), (2.0, -1.0, 0.2)
    background = [view((0.0, 0.0), 0.0, [column]), view((6.0, 0.0), math.pi, [column])]
    views = [view((0.0, 0.0), 0.0, [column, person]), view((6.0, 0.0), math.pi, [column, person])]
    result = compute_occlusion(views, background, params)
    assert result.ok
    assert len(result.static) == 1 and in_any(result.static, [column[:2]]).all()
    assert in_any(result.dynamic, [person[:2]]).all()
    assert not in_any(result.dynamic, [column[:2]]).any()
    assert_matches_grid(result, views, background, params)


def test_sensor_noise_on_the_background_is_not_occlusion():
    params = OcclusionParams(protected_polygon=RECT)
    walls = [((-1, -3), (7, -3)), ((7, -3), (7, 3)), ((7, 3), (-1, 3))]
    column = [(3.0, 0.8, 0.2)]
    background = [view((0.0, 0.0), 0.0, column, walls), view((6.0, -1.0), math.pi, column, walls)]
    rng = np.random.default_rng(3)
    for _ in range(5):
        noisy = [
            ScannerView(
                v.origin, v.angles, v.ranges + rng.normal(0, 0.01, v.ranges.size), v.max_range
            )
            for v in background
        ]
        result = compute_occlusion(noisy, background, params)
        assert result.ok
        assert result.dynamic_area < 0.005


def test_reduction_only_adds_occlusion():
    walls = [((-1, -3), (7, -3)), ((7, -3), (7, 3)), ((7, 3), (-1, 3)), ((4.0, -0.5), (5.0, 1.5))]
    circles = [(2.0, 1.0, 0.15), (3.0, -0.7, 0.25)]
    views = [view((0.0, 0.0), 0.0, circles, walls), view((6.0, -1.0), 2.8, circles, walls)]
    exact = compute_occlusion(
        views, views, OcclusionParams(protected_polygon=RECT, range_merge_tolerance=0.0)
    )
    reduced = compute_occlusion(
        views, views, OcclusionParams(protected_polygon=RECT, range_merge_tolerance=0.05)
    )
    assert exact.ok and reduced.ok
    assert reduced.num_nodes < exact.num_nodes
    assert exact.static_area <= reduced.static_area + 1e-9
    assert reduced.static_area <= exact.static_area + 0.05
    # Every exact static region lies inside the reduced ones (sampled).
    rng = np.random.default_rng(0)
    pts = rng.uniform([0.5, -2.0], [5.5, 2.0], (20000, 2))
    assert not np.any(in_any(exact.static, pts) & ~in_any(reduced.static, pts))


def test_current_scan_reduction_only_adds_occlusion():
    walls = [((-1, -3), (7, -3)), ((7, -3), (7, 3)), ((7, 3), (-1, 3))]
    people = [(2.0, 1.0, 0.06), (2.2, 0.75, 0.06), (3.5, -0.7, 0.25), (4.5, 0.5, 0.1)]
    background = [view((0.0, 0.0), 0.0, (), walls), view((6.0, -1.0), 2.8, (), walls)]
    views = [view((0.0, 0.0), 0.0, people, walls), view((6.0, -1.0), 2.8, people, walls)]
    results = [
        compute_occlusion(
            views, background, OcclusionParams(protected_polygon=RECT, range_merge_tolerance=tol)
        )
        for tol in (0.0, 0.05)
    ]
    exact, reduced = results
    assert exact.ok and reduced.ok
    assert reduced.num_nodes < exact.num_nodes
    rng = np.random.default_rng(1)
    pts = np.vstack(
        [np.array(c[:2]) + rng.uniform(-c[2] - 0.1, c[2] + 0.1, (20000, 2)) for c in people]
    )
    assert not np.any(in_any(exact.dynamic, pts) & ~in_any(reduced.dynamic, pts))
    assert exact.dynamic_area <= reduced.dynamic_area + 1e-9


def test_person_close_to_a_wall_is_still_dynamic():
    params = OcclusionParams(protected_polygon=RECT)
    wall = [((4.0, -3.0), (4.0, 3.0))]
    person = (3.75, 0.0, 0.15)  # 10 cm in front of the wall
    background = [view((0.0, 0.0), 0.0, (), wall)]
    views = [view((0.0, 0.0), 0.0, [person], wall)]
    result = compute_occlusion(views, background, params)
    assert result.ok and len(result.dynamic) == 1
    assert in_any(result.dynamic, [person[:2], (3.95, 0.0), (3.8, 0.1)]).all()
    assert_matches_grid(result, views, background, params, rel=0.1, abs_tol=0.01)


def assert_no_straight_vertices(polygon):
    prev, nxt = np.roll(polygon, 1, axis=0), np.roll(polygon, -1, axis=0)
    d1, d2 = polygon - prev, nxt - polygon
    turn = d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0]
    straight = (np.abs(turn) < 1e-9) & (np.sum(d1 * d2, axis=1) > 0)
    assert not np.any(straight)


def test_degenerate_inputs_do_not_raise_and_agree_with_the_grid():
    params = OcclusionParams(protected_polygon=RECT)
    person = [(3.0, 0.0, 0.2)]
    wall = [((4.0, -3.0), (4.0, 3.0))]
    cases = {
        # FOV edges along the protected polygon's edge, origin on that edge.
        "origin_on_edge": [view((0.5, 0.0), 0.0, person)],
        "origin_on_corner": [view((0.5, -2.0), math.pi / 4, person)],
        # Coincident rays: both scanners on one line, beams exactly opposite.
        "coincident_rays": [view((0.0, 0.0), 0.0, person), view((6.0, 0.0), math.pi, person)],
        # Two scanners at one place with the same scan: everything duplicated.
        "duplicate_scanners": [view((0.0, 0.0), 0.0, person), view((0.0, 0.0), 0.0, person)],
        # A flat wall: hundreds of collinear points.
        "collinear_wall": [view((0.0, 0.0), 0.0, person, wall)],
        # Rays exactly through the protected polygon's corners.
        "rays_through_corners": [
            view(
                (0.0, 0.0),
                0.0,
                person,
                wall,
                beams=np.unique(np.r_[BEAMS, [math.atan2(y, x) for x, y in RECT]]),
            )
        ],
        "single_beam": [view((0.0, 0.0), 0.0, beams=np.array([0.0]))],
        "no_beams": [view((0.0, 0.0), 0.0, beams=np.zeros(0))],
        "far_away_looking_away": [view((20.0, 20.0), math.pi / 4)],
    }
    for name, views in cases.items():
        result = compute_occlusion(views, None, params)
        assert not result.fallback, (name, result.flags)
        assert_matches_grid(result, views, None, params, rel=0.05, abs_tol=0.05)
    # Odd ranges: zeros, negatives, -inf, repeats, beyond max range.
    ranges = cast((0.0, 0.0), BEAMS, person)
    ranges[10:20] = 0.0
    ranges[30] = -1.0
    ranges[40] = -np.inf
    ranges[50:60] = 2.5
    ranges[60] = 50.0
    views = [view((0.0, 0.0), 0.0, ranges=ranges)]
    result = compute_occlusion(views, None, params)
    assert result.ok
    assert_matches_grid(result, views, None, params, rel=0.05)
    # No scanner at all: nothing is visible, all static.
    result = compute_occlusion([], None, params)
    assert result.ok and result.static_area == pytest.approx(20.0)
    # A non-convex protected polygon, scanner inside it.
    notch = OcclusionParams(protected_polygon=[[0, 0], [4, 0], [4, 3], [2, 1], [0, 3]])
    views = [view((2.0, 0.2), math.pi / 2, [(1.0, 1.5, 0.2)])]
    result = compute_occlusion(views, None, notch)
    assert result.ok
    assert_matches_grid(result, views, None, notch, rel=0.05)


def test_visible_islands_make_keyhole_regions():
    params = OcclusionParams(
        protected_polygon=[[0, 0], [6, 0], [6, 4], [0, 4]], range_merge_tolerance=0.0
    )
    beams = np.linspace(-math.pi, math.pi, 721)[:-1]
    short = [
        ScannerView((3.0, 2.0), beams, np.full(beams.size, np.inf), 1.0),
        ScannerView((1.0, 1.0), beams, np.full(beams.size, np.inf), 0.5),
    ]
    result = compute_occlusion(short, short, params)
    assert result.ok and len(result.static) == 1
    assert result.static_area == pytest.approx(24.0 - 1.25 * math.pi, rel=1e-3)
    assert polygon_area(result.static[0]) == pytest.approx(result.static_area, rel=1e-9)
    assert in_any(result.static, [(0.1, 0.1), (5.9, 3.9), (3.0, 0.5), (1.0, 1.6)]).all()
    assert not in_any(result.static, [(3.5, 2.0), (3.0, 2.9), (1.0, 1.2)]).any()
    assert_matches_grid(result, short, short, params, rel=0.01)
    # A thin region around a large hole: the ring must be the region, not the hole.
    narrow = OcclusionParams(
        protected_polygon=[[1, 0], [5, 0], [5, 4], [1, 4]], range_merge_tolerance=0.0
    )
    wide = [ScannerView((3.0, 2.0), beams, np.full(beams.size, np.inf), 1.9)]
    result = compute_occlusion(wide, wide, narrow)
    assert len(result.static) == 1
    wedge = 0.5 * (2 * math.pi - (beams[-1] - beams[0])) * 1.9**2  # between last and first
    assert polygon_area(result.static[0]) == pytest.approx(
        16.0 - math.pi * 1.9**2 + wedge, rel=1e-4
    )
    assert not in_any(result.static, [(3.0, 2.0), (4.5, 2.0)]).any()
    assert in_any(result.static, [(1.1, 0.1), (4.9, 3.9)]).all()


def test_random_scenes_agree_with_the_grid():
    rng = np.random.default_rng(2024)
    for _ in range(25):
        center = rng.uniform(-1, 1, 2)
        angles = np.sort(rng.uniform(0, 2 * math.pi, int(rng.integers(3, 8))))
        radii = rng.uniform(1.5, 3.5, angles.size)
        poly = np.column_stack([radii * np.cos(angles), radii * np.sin(angles)]) + center
        params = OcclusionParams(protected_polygon=poly.tolist())
        static = [tuple(rng.uniform([-3, -3, 0.05], [3, 3, 0.4])) for _ in range(2)]
        people = [tuple(rng.uniform([-3, -3, 0.05], [3, 3, 0.3])) for _ in range(3)]
        walls = [((-6, -6), (6, -6)), ((6, -6), (6, 6)), ((6, 6), (-6, 6))]
        views, backgrounds = [], []
        for _ in range(int(rng.integers(1, 4))):
            origin, yaw = rng.uniform(-4, 4, 2), rng.uniform(-math.pi, math.pi)
            beams = np.radians(np.linspace(-135, 135, 541))
            backgrounds.append(view(origin, yaw, static, walls, beams=beams, max_range=8.0))
            views.append(view(origin, yaw, static + people, walls, beams=beams, max_range=8.0))
        result = compute_occlusion(views, backgrounds, params)
        assert result.ok, result.flags
        grid = grid_occlusion(views, backgrounds, params, resolution=0.02)
        assert result.static_area == pytest.approx(grid.static_area, rel=0.06, abs=0.1)
        assert result.dynamic_area == pytest.approx(grid.dynamic_area, rel=0.06, abs=0.1)


def test_geometry_failure_falls_back_to_everything_occluded(monkeypatch):
    params = OcclusionParams(protected_polygon=RECT)
    views = [view((0.0, 0.0), 0.0, [(3.0, 0.0, 0.2)])]

    def broken(*args, **kwargs):
        raise GeometryError("injected")

    monkeypatch.setattr(occlusion_compute, "planar_faces", broken)
    result = compute_occlusion(views, None, params)
    assert result.fallback and not result.ok
    assert "retried" in result.flags
    assert any(f.startswith("fallback:") and "injected" in f for f in result.flags)
    assert result.static == [] and len(result.dynamic) == 1
    assert result.dynamic_area == pytest.approx(20.0)
    monkeypatch.setattr(occlusion_compute, "planar_faces", lambda *a, **k: 1 / 0)
    result = compute_occlusion(views, None, params)
    assert result.fallback and "ZeroDivisionError" in result.flags[-1]
    vector = pack_occlusion_result(1.0, result, params)
    _, valid, regions = unpack_occlusion_regions(vector, params.max_vertices)
    assert not valid and len(regions) == 1 and regions[0][0] == DYNAMIC


def test_disabled_and_invalid_params():
    result = compute_occlusion([view((0.0, 0.0), 0.0)], None, OcclusionParams(enabled=False))
    assert not result.ok and result.static == [] and result.dynamic == []
    for bad in (
        {"protected_polygon": [[0, 0], [1, 0]]},
        {"protected_polygon": [[0, 0], [1, 1], [1, 0], [0, 1]]},  # self-crossing
        {"max_vertices": 3},
        {"max_regions": 0},
        {"epsilon": 0.0},
        {"range_merge_tolerance": -1.0},
    ):
        with pytest.raises(ValueError):
            OcclusionParams(**bad).validate()
    with pytest.raises(ValueError):
        ScannerView((0, 0), [0.0, 0.1, 0.1], [1.0, 1.0, 1.0], 10.0)
    reversed_view = ScannerView((0, 0), BEAMS[::-1], cast((0, 0), BEAMS[::-1]), 20.0)
    assert np.all(np.diff(reversed_view.angles) > 0)


def test_params_load_from_yaml():
    text = """
enabled: true
protected_polygon: [[0.0, 0.0], [2.0, 0.0], [2.0, 1.5], [0.0, 1.5]]
range_merge_tolerance: 0.02
max_regions: 4
max_vertices: 12
"""
    params = yaml_load_typed(schema=OcclusionParams, data=text, defaults=OcclusionParams())
    params.validate()
    assert params.protected_polygon[2] == [2.0, 1.5]
    assert (params.max_regions, params.max_vertices) == (4, 12)
    assert polygon_area(params.polygon()) == pytest.approx(3.0)
    clockwise = OcclusionParams(protected_polygon=[[0, 0], [0, 1], [1, 1], [1, 0]])
    assert polygon_area(clockwise.polygon()) == pytest.approx(1.0)


# --------------------------------------------------------------------------
# The appendix's walk, normalisation and duplicate removal.


def test_polygon_normalisation_and_duplicate_removal():
    # The appendix's example: 1,3,6,7,8 found again from 6 as 6,7,8,1,3.
    assert normalize_polygon([6, 7, 8, 1, 3]) == (1, 3, 6, 7, 8)
    assert normalize_polygon([1, 3, 6, 7, 8]) == (1, 3, 6, 7, 8)
    # A repeated minimum (a keyhole ring) still normalises uniquely.
    assert normalize_polygon([5, 1, 2, 1, 3]) == (1, 2, 1, 3, 5)
    assert normalize_polygon([1, 3, 5, 1, 2]) == (1, 2, 1, 3, 5)
    found = [[1, 3, 6, 7, 8], [6, 7, 8, 1, 3], [8, 1, 3, 6, 7], [1, 8, 7, 6, 3], [2, 4, 9]]
    assert unique_polygons(found) == [(1, 3, 6, 7, 8), (1, 8, 7, 6, 3), (2, 4, 9)]


def test_smallest_angle_walk_finds_each_face_once():
    # A unit square with one diagonal: two triangles and the clockwise outer polygon.
    nodes = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
    edges = np.array([[0, 1], [1, 2], [2, 3], [3, 0], [0, 2]])
    polygons = find_polygons_by_walking(nodes, edges)
    assert sorted(polygons) == sorted([(0, 1, 2), (0, 2, 3), (0, 3, 2, 1)])
    areas = {p: polygon_area(nodes[list(p)]) for p in polygons}
    assert areas[(0, 3, 2, 1)] == pytest.approx(-1.0)  # the outer artefact polygon
    assert areas[(0, 1, 2)] == pytest.approx(0.5)
    # On a real combined graph the fast walk finds the same polygons as the appendix's.
    params = OcclusionParams(protected_polygon=RECT)
    views = [view((0.0, 0.0), 0.0, [(3.0, 0.3, 0.3)]), view((6.0, 0.0), math.pi, [(2.0, 1.0, 0.2)])]
    ctx = RingContext(params, params.polygon(), [v.origin for v in views], params.epsilon)
    rings = [rings_for(v, v, ctx, OcclusionCache(), set())[0] for v in views]
    segments = np.vstack(
        [r.segments() for r in rings]
        + [np.hstack([params.polygon(), np.roll(params.polygon(), -1, 0)])]
    )
    nodes, edges = node_segments(segments, params.epsilon)
    fc = planar_faces(nodes, edges, params.epsilon)
    fast = {normalize_polygon(fc.org[fc.cycle(f)]) for f in range(fc.first.size)}
    slow = find_polygons_by_walking(fc.nodes, fc.edges)
    assert len(slow) == len(set(slow)) == fc.first.size
    assert set(slow) == fast
    # Exactly one clockwise (outer) polygon for this connected graph.
    assert np.count_nonzero(fc.area < 0) == 1


# --------------------------------------------------------------------------
# The port vector and conservative simplification.


def test_pack_unpack_round_trip():
    square = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
    triangle = np.array([[2.0, 0.0], [3.0, 0.0], [2.5, 1.0]])
    vector = pack_occlusion_regions(7.5, True, [(STATIC, square), (DYNAMIC, triangle)], 3, 6)
    assert vector.size == occlusion_regions_size(3, 6) == 3 + 3 * (3 + 12)
    assert vector[:3].tolist() == [7.5, 1.0, 2.0]
    stamp, valid, regions = unpack_occlusion_regions(vector, 6)
    assert (stamp, valid) == (7.5, True)
    assert [k for k, _ in regions] == [STATIC, DYNAMIC]
    np.testing.assert_array_equal(regions[0][1], square)
    np.testing.assert_array_equal(regions[1][1], triangle)
    stamp, valid, regions = unpack_occlusion_regions(pack_occlusion_regions(0, False, [], 2, 4), 4)
    assert not valid and regions == []
    with pytest.raises(ValueError):
        unpack_occlusion_regions(np.zeros(10), 6)


def test_layout_packer_refuses_what_does_not_fit_and_the_fitting_packer_fits_it():
    square = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
    regions = [(STATIC, square), (DYNAMIC, square + 2.0), (DYNAMIC, square + 4.0)]
    np.testing.assert_array_equal(
        pack_fitted_occlusion_regions(1.0, True, regions, 3, 4),
        pack_occlusion_regions(1.0, True, regions, 3, 4),
    )
    with pytest.raises(ValueError, match="capacity"):
        pack_fitted_occlusion_regions(1.0, True, regions, 2, 4)
    octagon = np.column_stack(
        [np.cos(np.arange(8) * math.pi / 4), np.sin(np.arange(8) * math.pi / 4)]
    )
    with pytest.raises(ValueError, match="max_vertices"):
        pack_fitted_occlusion_regions(1.0, True, [(STATIC, octagon)], 2, 6)
    # The fitting packer keeps every region, each containing its input.
    _, _, fitted = unpack_occlusion_regions(
        pack_occlusion_regions(1.0, True, [*regions, (STATIC, octagon)], 2, 6), 6
    )
    assert len(fitted) == 2 and all(p.shape[0] <= 6 for _, p in fitted)
    assert any(points_in_polygon(octagon * 0.999, p).all() for _, p in fitted)


def star_polygon(rng, n):
    a = np.sort(rng.uniform(0, 2 * math.pi, n))
    r = rng.uniform(0.3, 1.0, n)
    return np.column_stack([r * np.cos(a), r * np.sin(a)]) + rng.uniform(-3, 3, 2)


def contained(outer, inner_poly, rng, samples=4000):
    """All of inner's vertices and sampled interior points lie in (or on) outer."""
    lo, hi = inner_poly.min(axis=0), inner_poly.max(axis=0)
    pts = rng.uniform(lo, hi, (samples, 2))
    pts = np.vstack([pts[points_in_polygon(pts, inner_poly)], inner_poly])
    inside = points_in_polygon(pts, outer)
    a, b = outer, np.roll(outer, -1, axis=0)
    rest = pts[~inside]
    if rest.size == 0:
        return True
    d = np.min(point_segment_distance(rest[:, None, :], a[None], b[None]), axis=1)
    return bool(np.all(d < 1e-9))


def test_conservative_simplification_contains_the_original():
    rng = np.random.default_rng(7)
    for trial in range(40):
        poly = star_polygon(rng, int(rng.integers(20, 120)))
        for max_vertices in (4, 6, 12, 32):
            simple = simplify_conservative(poly, max_vertices)
            assert 3 <= simple.shape[0] <= max_vertices
            assert polygon_area(simple) > 0
            assert contained(simple, poly, rng), (trial, max_vertices)
            assert polygon_area(simple) >= polygon_area(poly) - 1e-12
    # Small enough polygons pass through unchanged (orientation made CCW).
    square = np.array([[0.0, 0.0], [0.0, 1.0], [1.0, 1.0], [1.0, 0.0]])
    np.testing.assert_array_equal(simplify_conservative(square, 4), square[::-1])
    # A thin L-shape keeps its notch better than its hull when it can.
    ell = np.array([[0, 0], [3, 0], [3, 0.2], [0.2, 0.2], [0.2, 3], [0, 3]], float)
    detailed = np.vstack([ell[:1], np.linspace(ell[0], ell[1], 30)[1:], ell[2:]])
    simple = simplify_conservative(detailed, 8)
    assert polygon_area(simple) == pytest.approx(polygon_area(ell))
    assert polygon_area(convex_hull(detailed)) > 4.0


def test_more_regions_than_slots_are_merged_never_dropped():
    rng = np.random.default_rng(11)
    squares = [
        (
            STATIC if k % 3 else DYNAMIC,
            np.array([[0, 0], [0.3, 0], [0.3, 0.3], [0, 0.3]]) + rng.uniform(-4, 4, 2),
        )
        for k in range(20)
    ]
    fitted = fit_regions(squares, 4, 8)
    assert len(fitted) == 4
    for kind, square in squares:
        holders = [(k, p) for k, p in fitted if contained(p, square, rng, samples=200)]
        assert holders, "a region was dropped"
        # Merging never turns a dynamic region into a static one.
        assert kind == STATIC or any(k == DYNAMIC for k, _ in holders)
    # Forced to mix kinds, the merged region is dynamic.
    mixed = [squares[1], squares[0]]
    assert [k for k, _ in mixed] == [STATIC, DYNAMIC]
    for pair in (mixed, mixed[::-1], squares[:3]):
        ((kind, merged),) = fit_regions(pair, 1, 8)
        assert kind == DYNAMIC
        assert all(contained(merged, s, rng, samples=200) for _, s in pair)
    vector = pack_occlusion_regions(1.0, True, squares, 4, 8)
    _, _, regions = unpack_occlusion_regions(vector, 8)
    assert len(regions) == 4 and all(p.shape[0] <= 8 for _, p in regions)


def test_real_result_packs_conservatively():
    params = OcclusionParams(protected_polygon=RECT, max_regions=2, max_vertices=6)
    people = [(2.0, -1.0, 0.2), (2.5, 1.0, 0.2), (4.0, 0.0, 0.2)]
    views = [view((0.0, 0.0), 0.0, people)]
    result = compute_occlusion(views, None, params)
    assert len(result.dynamic) == 3
    vector = pack_occlusion_result(3.0, result, params)
    stamp, valid, regions = unpack_occlusion_regions(vector, 6)
    assert stamp == 3.0 and valid and len(regions) == 2
    rng = np.random.default_rng(0)
    pts = rng.uniform([0.5, -2.0], [5.5, 2.0], (20000, 2))
    packed = in_any([p for _, p in regions], pts)
    assert not np.any(in_any(result.dynamic, pts) & ~packed)


# --------------------------------------------------------------------------
# The LeafSystem.


def test_occlusion_detector_system():
    assert ".. pydrake_system::" in OcclusionDetector.__doc__
    params = OcclusionParams(protected_polygon=RECT, max_regions=4, max_vertices=16)
    scanners = {"front": ((0.0, 0.0, 0.0), BEAMS, 20.0), "back": ((6.0, 0.0, math.pi), BEAMS, 20.0)}
    system = OcclusionDetector(scanners, params, period=0.05)
    names = {system.get_input_port(i).get_name() for i in range(system.num_input_ports())}
    assert names == {"scan_front", "background_ranges_front", "scan_back", "background_ranges_back"}
    out = system.GetOutputPort("occlusion_regions")
    assert out.size() == occlusion_regions_size(4, 16)
    context = system.CreateDefaultContext()
    _, valid, regions = unpack_occlusion_regions(out.Eval(context), 16)
    assert not valid and regions == []  # nothing computed yet
    column, person = (3.0, 0.3, 0.3), (1.5, -1.0, 0.2)
    ranges = {}
    for name, (pose, beams, max_range) in scanners.items():
        angles = pose[2] + beams
        ranges[name] = (
            cast(pose[:2], angles, [column], max_range=max_range),
            cast(pose[:2], angles, [column, person], max_range=max_range),
        )
    system.GetInputPort("scan_front").FixValue(context, pack_scan(1.25, True, ranges["front"][1]))
    system.GetInputPort("scan_back").FixValue(context, pack_scan(1.5, True, ranges["back"][1]))
    system.GetInputPort("background_ranges_front").FixValue(context, ranges["front"][0])
    system.GetInputPort("background_ranges_back").FixValue(context, ranges["back"][0])
    simulator = Simulator(system, context)
    simulator.AdvanceTo(0.06)
    stamp, valid, regions = unpack_occlusion_regions(out.Eval(context), 16)
    assert stamp == 1.5 and valid
    expected = compute_occlusion(
        [view((0.0, 0.0), 0.0, [column, person]), view((6.0, 0.0), math.pi, [column, person])],
        [view((0.0, 0.0), 0.0, [column]), view((6.0, 0.0), math.pi, [column])],
        params,
    )
    assert sorted(k for k, _ in regions) == sorted(k for k, _ in expected.regions())
    assert in_any([p for k, p in regions if k == STATIC], [column[:2]]).all()
    assert in_any([p for k, p in regions if k == DYNAMIC], [person[:2]]).all()
    # An invalid scan reads as all-unknown: what only that scanner saw is occluded.
    system.GetInputPort("scan_back").FixValue(context, pack_scan(1.6, False, ranges["back"][1]))
    simulator.AdvanceTo(0.11)
    stamp, valid, regions = unpack_occlusion_regions(out.Eval(context), 16)
    assert stamp == 1.6 and valid
    assert in_any([p for k, p in regions if k == DYNAMIC], [(4.5, 0.3)]).all()


def test_occlusion_detector_without_background_reports_dynamic():
    params = OcclusionParams(protected_polygon=RECT)
    system = OcclusionDetector({"s": ((0.0, 0.0, 0.0), BEAMS, 20.0)}, params, period=0.1)
    context = system.CreateDefaultContext()
    ranges = cast((0.0, 0.0), BEAMS, [(3.0, 0.0, 0.3)])
    system.GetInputPort("scan_s").FixValue(context, pack_scan(2.0, True, ranges))
    updated = system.EvalUniquePeriodicDiscreteUpdate(context)
    stamp, valid, regions = unpack_occlusion_regions(
        updated.get_vector(0).CopyToVector(), params.max_vertices
    )
    assert stamp == 2.0 and valid
    assert [k for k, _ in regions] == [DYNAMIC]
    assert in_any([regions[0][1]], [(4.5, 0.0)]).all()


def test_benchmark_reports_figures():
    figures = benchmark_occlusion(iterations=5)
    assert set(figures) >= {"median_ms", "p99_ms", "cold_ms", "cpu_median_ms"}
    assert figures["median_ms"] > 0 and figures["p99_ms"] >= figures["median_ms"]
    assert not any(f.startswith("fallback") for f in figures["flags"])
