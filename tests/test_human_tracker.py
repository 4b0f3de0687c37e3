"""Tests of the laser human tracker (systems/human_tracker*.py) in a small synthetic
2D laser world.

The world is the §3 cell in the robot frame R: two LMS291-like scanners
(180°, 0.5°, 361 beams, 37.5 Hz) about 5 m apart facing each other, with
slightly non-trivial registrations. It holds two 0.3 m columns, four thin
conveyor legs and a wall box. People are pairs of 0.06 m leg cylinders that
swing when walking. The ranges are computed here by exact ray–circle and
ray–segment intersection, independently of systems/laser_scanner.py.
"""

import copy
import dataclasses as dc
import logging
import math
import warnings

import numpy as np
from pydrake.common.yaml import yaml_load_typed
from pydrake.systems.analysis import Simulator
import pytest

from experiments.bench import benchmark_tracker
from experiments.clear_mot import ClearMot, scans_to_first_confirmed
from systems import formats
from systems.geometry2d import Pose2d
from systems.human_tracker import HumanTracker
from systems.human_tracker_background import BackgroundModel, nan_median, nan_quantile_nearest
from systems.human_tracker_legs import cluster_legs, pair_legs
from systems.human_tracker_management import associate
from systems.human_tracker_memory import Detections
from systems.human_tracker_params import HumanTrackerParams
from systems.human_tracker_pipeline import LaserPersonTracker
from systems.human_tracker_tracks import cv_predict

T = 1.0 / 37.5
ANGLES = np.deg2rad(-90.0 + 0.5 * np.arange(361))
X_RA = Pose2d(-2.45, 0.05, 0.03)
X_RB = Pose2d(2.5, -0.05, math.pi - 0.02)
SCANNERS = {"a": (X_RA, ANGLES), "b": (X_RB, ANGLES)}
PHASE = {"a": 0.0, "b": 0.4 * T}  # the scanners are not synchronised
LEG_RADIUS = 0.06
COLUMNS = np.array([[-1.2, 2.2, 0.15], [1.2, -2.2, 0.15]])
CONVEYOR_LEGS = np.array([[0.8, 1.6, 0.02], [1.6, 1.6, 0.02], [0.8, 2.0, 0.02], [1.6, 2.0, 0.02]])
STATIC = np.vstack((COLUMNS, CONVEYOR_LEGS))
BOX = (-4.5, 4.5, -3.5, 3.5)
NOISE = 0.01


# ---------------------------------------------------------------------------
# Synthetic world.


def render(X_RS: Pose2d, circles: np.ndarray, rng, noise=NOISE, walls=True) -> np.ndarray:
    """Ranges of one scanner against circles (n, 3) [x, y, r] and the wall box."""
    u = X_RS.rotate(np.column_stack((np.cos(ANGLES), np.sin(ANGLES))))
    o = X_RS.translation()
    ranges = np.full(ANGLES.size, np.inf)
    if len(circles):
        d = np.asarray(circles)[:, :2] - o
        along = u @ d.T
        disc = along**2 - (np.sum(d * d, axis=1) - np.asarray(circles)[:, 2] ** 2)
        t = np.where(disc >= 0, along - np.sqrt(np.abs(disc)), np.inf)
        t = np.where(t > 0, t, np.inf)
        ranges = t.min(axis=1)
    if walls:
        x0, x1, y0, y1 = BOX
        with np.errstate(divide="ignore", invalid="ignore"):
            tx = np.where(u[:, 0] > 0, (x1 - o[0]) / u[:, 0], (x0 - o[0]) / u[:, 0])
            ty = np.where(u[:, 1] > 0, (y1 - o[1]) / u[:, 1], (y0 - o[1]) / u[:, 1])
        wall = np.minimum(np.where(tx > 0, tx, np.inf), np.where(ty > 0, ty, np.inf))
        ranges = np.minimum(ranges, wall)
    return ranges + rng.normal(0.0, noise, ranges.shape)


def legs_of(p, v, t, stance=0.2, swing=0.15, facing=(1.0, 0.0)) -> np.ndarray:
    """Two leg circles of a person at p moving at v. The legs swing in
    anti-phase along the heading, so their midpoint is always p."""
    p = np.asarray(p, float)
    v = np.asarray(v, float)
    speed = float(np.hypot(*v))
    forward = v / speed if speed > 1e-6 else np.asarray(facing, float) / np.hypot(*facing)
    lateral = np.array([-forward[1], forward[0]])
    offset = swing * min(speed, 1.5) * math.sin(2 * math.pi * 0.9 * t) if speed > 1e-6 else 0.0
    return np.array(
        [
            [*(p + 0.5 * stance * lateral + offset * forward), LEG_RADIUS],
            [*(p - 0.5 * stance * lateral - offset * forward), LEG_RADIUS],
        ]
    )


@dc.dataclass
class Walker:
    """A person moving at constant velocity from `start` at time `t0`, visible
    during [appear, vanish)."""

    start: tuple
    velocity: tuple = (0.0, 0.0)
    t0: float = 0.0
    appear: float = -math.inf
    vanish: float = math.inf
    gt_id: int = 0

    def at(self, t):
        p = np.asarray(self.start, float) + np.asarray(self.velocity, float) * (t - self.t0)
        return p, np.asarray(self.velocity, float)

    def visible(self, t):
        return self.appear <= t < self.vanish


def scans_at(tick, walkers, rng, static=STATIC, walls=True, nan_fraction=None):
    """Both scanners' scans at one tick: {name: (stamp, valid, ranges)}."""
    out = {}
    for name, (X_RS, _) in SCANNERS.items():
        t = tick * T + PHASE[name]
        circles = [static] if len(static) else []
        for w in walkers:
            if w.visible(t):
                p, v = w.at(t)
                circles.append(legs_of(p, v, t))
        circles = np.vstack(circles) if circles else np.empty((0, 3))
        ranges = render(X_RS, circles, rng, walls=walls)
        if nan_fraction and name in nan_fraction:
            n = round(nan_fraction[name] * ranges.size)
            ranges[rng.choice(ranges.size, n, replace=False)] = np.nan
        out[name] = (t, True, ranges)
    return out


def recorded_tracker(params=None, rng=None, static=STATIC, walls=True):
    """A tracker with a background of the empty cell; returns (tracker, next tick)."""
    rng = rng or np.random.default_rng(0)
    tracker = LaserPersonTracker(SCANNERS, params)
    tracker.start_background()
    tick = 0
    while any(bg.recording for bg in tracker.memory.backgrounds.values()):
        tracker.process(scans_at(tick, [], rng, static=static, walls=walls))
        tick += 1
    assert not tracker.health(), tracker.health()
    return tracker, tick


def confirmed_rows(tracker):
    return tracker.track_rows()


def healthy(tracker):
    return bool(tracker.tracked_objects()[1] > 0.5)


# ---------------------------------------------------------------------------
# Parameters.


def test_params_yaml_and_validate():
    params = yaml_load_typed(
        schema=HumanTrackerParams,
        data="max_objects: 4\nmonitored_region: [-1, 1, -1, 1]\n"
        "protected_region: [-0.5, 0.5, -0.5, 0.5]\npairing_distance: 0.7\n",
    )
    assert params.max_objects == 4
    assert params.monitored_region == [-1.0, 1.0, -1.0, 1.0]
    assert params.pairing_distance == 0.7
    assert params.validate() is params
    with pytest.raises(ValueError, match="pairing_distance") as error:
        HumanTrackerParams(pairing_distance=-1.0, background_frames=0).validate()
    assert "background_frames" in str(error.value)
    with pytest.raises(ValueError, match="protected_region"):
        HumanTrackerParams(protected_region=[-5.0, 5.0, -1.0, 1.0]).validate()
    with pytest.raises(ValueError, match="monitored_region"):
        HumanTrackerParams(monitored_region=[1.0, -1.0, 0.0, 1.0]).validate()


# ---------------------------------------------------------------------------
# (b) Background.


def test_background_model_statistics():
    params = HumanTrackerParams(background_frames=10, background_max_unknown_fraction=0.3)
    model = BackgroundModel(4, params)
    assert not model.ready and not model.recording
    model.start()
    rng = np.random.default_rng(1)
    for k in range(10):
        ranges = np.array(
            [
                2.0 + rng.normal(0, 0.01),
                np.inf if k < 8 else 3.0,  # mostly no return -> inf
                np.nan if k < 7 else 1.0,  # mostly dropout -> unknown -> inf
                1.5 if k else 0.5,
            ]
        )  # one outlier does not matter
        done = model.add(ranges)
    assert done and model.ready and not model.recording
    assert model.ranges[0] == pytest.approx(2.0, abs=0.03)
    assert model.ranges[1] == math.inf
    assert model.ranges[2] == math.inf
    assert model.ranges[3] == pytest.approx(1.5)
    assert model.unknown_fraction == pytest.approx(0.25)
    # Foreground: nearer by more than the margin only; NaN and inf never.
    fg = model.foreground(np.array([1.85, 5.0, 0.5, 1.45]))
    assert fg.tolist() == [True, True, True, False]
    assert not model.foreground(np.array([np.nan, np.inf, np.nan, np.inf])).any()
    assert not model.foreground(np.array([1.95, np.nan, np.inf, 1.5])).any()
    # More than 30 % unknown beams: the recording fails.
    model.start()
    for _ in range(10):
        model.add(np.array([1.0, np.nan, np.nan, 1.0]))
    assert model.failed and not model.ready


def test_stationary_person_stays_foreground_and_column_stays_background():
    rng = np.random.default_rng(2)
    tracker, tick = recorded_tracker(rng=rng)
    person = Walker(start=(0.4, -0.7))
    ids = set()
    ticks = round(30.0 / T)
    for k in range(ticks):
        tracker.process(scans_at(tick + k, [person], rng))
        # The static objects never produce a foreground point.
        for points in tracker.memory.foreground.values():
            if points.size:
                near_static = np.hypot(
                    points[:, None, 0] - STATIC[None, :, 0], points[:, None, 1] - STATIC[None, :, 1]
                )
                assert np.all(near_static > STATIC[None, :, 2] + 0.15)
        if k >= 3:
            rows = confirmed_rows(tracker)
            assert healthy(tracker)
            assert rows.shape[0] == 1, (k, rows)
            assert np.hypot(rows[0, 2] - 0.4, rows[0, 3] + 0.7) < 0.05
            ids.add(int(rows[0, 1]))
    assert len(ids) == 1
    # Still foreground after 30 s: the background never learns.
    background = tracker.memory.backgrounds["a"]
    ranges = scans_at(tick + ticks, [person], rng)["a"][2]
    assert np.count_nonzero(background.foreground(ranges)) >= 4


def test_unknown_background_beams_are_stop_safe():
    # Without walls most beams have no return: background inf, never foreground
    # unless something is there.
    rng = np.random.default_rng(3)
    tracker, tick = recorded_tracker(rng=rng, walls=False)
    assert np.isinf(tracker.memory.backgrounds["a"].ranges).mean() > 0.5
    tracker.process(scans_at(tick, [], rng, walls=False))
    assert all(p.shape[0] == 0 for p in tracker.memory.foreground.values())
    person = Walker(start=(-0.5, 1.0))
    for k in range(1, 4):
        tracker.process(scans_at(tick + k, [person], rng, walls=False))
    rows = confirmed_rows(tracker)
    assert rows.shape[0] == 1 and np.hypot(rows[0, 2] + 0.5, rows[0, 3] - 1.0) < 0.05


# ---------------------------------------------------------------------------
# (a), (c) Registration, clustering, legs and pairing.


def detect(tracker, walkers, rng, tick=100, names=("a", "b")):
    scans = scans_at(tick, walkers, rng)
    group = [(scans[n][0], n, scans[n][2]) for n in names]
    return tracker.detect(group)


def test_leg_centres_are_registered_and_corrected():
    rng = np.random.default_rng(4)
    tracker, _ = recorded_tracker(rng=rng)
    for leg in ([0.0, 0.0], [1.7, 1.0], [-1.9, -1.2], [0.5, -2.6], [2.2, 2.6], [-2.0, -2.7]):
        static = np.vstack((STATIC, [[*leg, LEG_RADIUS]]))
        for name in ("a", "b"):
            X_RS, _ = SCANNERS[name]
            ranges = render(X_RS, static, rng, noise=0.003)
            fg = tracker.memory.backgrounds[name].foreground(ranges)
            _, centres, counts = cluster_legs(tracker.scanners[name], ranges, fg, tracker.params)
            assert centres.shape[0] == 1, (leg, name, centres)
            assert counts[0] >= 2
            assert np.hypot(*(centres[0] - leg)) < 0.02, (leg, name, centres)


def test_cluster_bridges_nan_and_splits_wide_objects():
    rng = np.random.default_rng(5)
    tracker, _ = recorded_tracker(rng=rng)
    params = tracker.params
    config = tracker.scanners["a"]
    background = tracker.memory.backgrounds["a"]
    leg = np.array([[-0.5, 0.0, LEG_RADIUS]])
    ranges = render(X_RA, np.vstack((STATIC, leg)), rng, noise=0.002)
    fg_beams = np.flatnonzero(background.foreground(ranges))
    assert fg_beams.size >= 5
    ranges[fg_beams[fg_beams.size // 2]] = np.nan  # a dropout inside the leg
    _, centres, _ = cluster_legs(config, ranges, background.foreground(ranges), params)
    assert centres.shape[0] == 1
    # A 0.9 m wide object (a cart side) becomes several pieces, none dropped.
    cart = np.column_stack((np.full(10, 0.0), np.linspace(-0.45, 0.45, 10), np.full(10, 0.06)))
    ranges = render(X_RA, np.vstack((STATIC, cart)), rng, noise=0.002)
    _, centres, _ = cluster_legs(config, ranges, background.foreground(ranges), params)
    assert centres.shape[0] >= 3
    assert centres[:, 1].min() < -0.25 and centres[:, 1].max() > 0.25


def test_leg_pairing():
    rng = np.random.default_rng(6)
    tracker, _ = recorded_tracker(rng=rng)
    # Two legs -> one person at their midpoint.
    d = detect(tracker, [Walker(start=(0.3, 0.5))], rng)
    assert d.legs.shape[0] == 2 and d.people.shape[0] == 1 and d.pair.tolist() == [True]
    assert np.hypot(*(d.people[0] - [0.3, 0.5])) < 0.03
    # One leg -> one person.
    one_leg = np.vstack((STATIC, [[0.3, 0.5, LEG_RADIUS]]))
    group = [(0.0, n, render(SCANNERS[n][0], one_leg, rng)) for n in ("a", "b")]
    d = tracker.detect(group)
    assert d.legs.shape[0] == 1 and d.people.shape[0] == 1 and d.pair.tolist() == [False]
    # Two people 1 m apart -> two people.
    d = detect(tracker, [Walker(start=(0.0, -0.5)), Walker(start=(0.0, 0.5))], rng)
    assert d.people.shape[0] == 2 and d.pair.all()
    assert sorted(np.round(d.people[:, 1], 1).tolist()) == [-0.5, 0.5]


def test_pairing_is_globally_optimal():
    # Greedy (shortest first) pairs the middle two legs and leaves two single
    # legs; the optimal matching makes two people.
    legs = np.array([[0.0, 0.0], [0.45, 0.0], [0.85, 0.0], [1.35, 0.0]])
    pairs = sorted(tuple(sorted(p)) for p in pair_legs(legs, 0.6))
    assert pairs == [(0, 1), (2, 3)]
    assert pair_legs(np.array([[0.0, 0.0], [1.0, 0.0]]), 0.6) == [(0, -1), (1, -1)]
    assert pair_legs(np.empty((0, 2)), 0.6) == []
    # A big component (> 12 legs) still pairs everyone within range.
    row = np.column_stack((0.3 * np.arange(14), np.zeros(14)))
    pairs = pair_legs(row, 0.35)
    assert sorted(i for p in pairs for i in p if i >= 0) == list(range(14))


# ---------------------------------------------------------------------------
# (d), (e) Association and Kalman filter.


def run(tracker, walkers, ticks, tick0, rng, metric=None, on_tick=None):
    for k in range(ticks):
        tick = tick0 + k
        tracker.process(scans_at(tick, walkers, rng))
        t = tracker.memory.time
        rows = confirmed_rows(tracker)
        if metric is not None:
            present = [w for w in walkers if w.visible(t)]
            gt_xy = np.array([w.at(t)[0] for w in present]).reshape(-1, 2)
            gt_v = np.array([w.at(t)[1] for w in present]).reshape(-1, 2)
            metric.update(
                [w.gt_id for w in present], gt_xy, rows[:, 1], rows[:, 2:4], gt_v, rows[:, 4:6]
            )
        if on_tick is not None:
            on_tick(k, t, rows)
    return tick0 + ticks


@pytest.mark.parametrize("lateral_gap", [0.5, 0.7])
def test_crossing_walkers_keep_their_ids(lateral_gap):
    rng = np.random.default_rng(7)
    tracker, tick = recorded_tracker(rng=rng)
    t0 = tick * T
    s = 1.2 / math.sqrt(2.0)
    # Perpendicular paths through the centre; the second walker is delayed so
    # that they pass lateral_gap apart (closest approach).
    delay = math.sqrt(2.0) * lateral_gap / 1.2  # closest approach = v·delay/√2
    w1 = Walker(start=(-1.5, -1.5), velocity=(s, s), t0=t0, gt_id=1)
    w2 = Walker(start=(-1.5, 1.5), velocity=(s, -s), t0=t0 + delay, gt_id=2)
    metric = ClearMot()
    closest = []
    run(
        tracker,
        [w1, w2],
        int(3.4 / T),
        tick,
        rng,
        metric,
        on_tick=lambda k, t, rows: closest.append(np.hypot(*(w1.at(t)[0] - w2.at(t)[0]))),
    )
    summary = metric.summary()
    assert min(closest) < lateral_gap + 0.05
    assert summary["id_switches"] == 0, summary
    assert summary["false_positives"] <= 2, summary
    assert summary["mota"] > 0.95, summary
    assert summary["motp"] < 0.08, summary


def test_kalman_converges_on_constant_velocity_walker():
    rng = np.random.default_rng(8)
    tracker, tick = recorded_tracker(rng=rng)
    t0 = tick * T
    velocity = np.array([1.1, 0.35])
    walker = Walker(start=(-2.0, -1.2), velocity=tuple(velocity), t0=t0, gt_id=1)
    errors = []

    def check(k, t, rows):
        if t - t0 >= 1.0:
            assert rows.shape[0] == 1
            errors.append(np.hypot(*(rows[0, 4:6] - velocity)))
            assert np.hypot(*(rows[0, 2:4] - walker.at(t)[0])) < 0.08

    run(tracker, [walker], int(2.8 / T), tick, rng, on_tick=check)
    assert len(errors) > 40
    assert max(errors) < 0.1, max(errors)


def test_association_is_gated_and_globally_optimal():
    params = HumanTrackerParams()
    tracker = LaserPersonTracker({"a": (Pose2d(), ANGLES)}, params)
    table = tracker.memory.tracks
    P = np.diag([0.01, 0.01, 0.1, 0.1])[None].repeat(3, axis=0)
    table.append(
        np.array([[0.0, 0.0, 0, 0], [0.5, 0.0, 0, 0], [3.0, 0.0, 0, 0]]),
        P,
        np.array([1, 2, 3]),
        0.0,
        np.ones(3, dtype=bool),
    )
    variance = np.full(4, params.measurement_std**2)
    # Both tracks' nearest measurement is m0; the optimal assignment gives
    # t0-m0 and t1-m1. m2 is 0.5 m from t2 (~4.5 sigma): outside the
    # Mahalanobis gate. m3 is far from everything.
    Z = np.array([[0.3, 0.0], [0.85, 0.0], [3.5, 0.0], [-2.0, 2.0]])
    rows, cols = associate(table, Z, variance, params)
    assert sorted(zip(rows.tolist(), cols.tolist(), strict=True)) == [(0, 0), (1, 1)]
    # A coasting track with a large covariance passes the Mahalanobis gate but
    # is still bounded by the Euclidean gate.
    table.P[2, :2, :2] = np.eye(2) * 4.0
    rows, cols = associate(table, np.array([[4.2, 0.0], [5.0, 0.0]]), variance[:2], params)
    assert rows.tolist() == [2] and cols.tolist() == [0]
    assert associate(table, np.array([[4.6, 0.0]]), variance[:1], params)[0].size == 0


def test_kalman_filter_is_consistent():
    """On targets that really follow the white-acceleration model, the filter's
    normalised estimation error squared averages the state dimension (4)."""
    params = HumanTrackerParams(
        measurement_std=0.03, acceleration_variance=1.0, monitored_region=[-50.0, 50.0, -50.0, 50.0]
    )
    q, sigma, dt = params.acceleration_variance, params.measurement_std, 1.0 / 75.0
    Q1 = q * np.array([[dt**3 / 3, dt**2 / 2], [dt**2 / 2, dt]])
    rng = np.random.default_rng(9)
    nees = []
    for _ in range(40):
        tracker = LaserPersonTracker({"a": (Pose2d(), ANGLES)}, params)
        memory = tracker.memory
        truth = np.array([0.2, -1.0, rng.normal(0, 1.0), rng.normal(0, 1.0)])
        for k in range(150):
            if k:
                truth[:2] += dt * truth[2:]
                for axis in (0, 1):
                    w = rng.multivariate_normal(np.zeros(2), Q1)
                    truth[axis] += w[0]
                    truth[2 + axis] += w[1]
            z = truth[None, :2] + rng.normal(0, sigma, (1, 2))
            tracker._track(memory, Detections(k * dt, {}, z, z, np.array([True])))
            assert len(memory.tracks) == 1
            if k * dt > 0.5:
                e = memory.tracks.x[0] - truth
                nees.append(e @ np.linalg.solve(memory.tracks.P[0], e))
    assert 3.5 < np.mean(nees) < 4.5, np.mean(nees)


def test_kalman_filter_alone_converges():
    params = HumanTrackerParams()
    tracker = LaserPersonTracker({"a": (Pose2d(), ANGLES)}, params)
    memory = tracker.memory
    v = np.array([-0.8, 1.2])
    for k in range(76):
        t = k / 75.0
        z = np.array([[0.2, -1.0]]) + v * t
        tracker._track(memory, Detections(t, {}, z, z, np.array([True])))
    assert np.hypot(*(memory.tracks.x[0, 2:] - v)) < 0.01
    assert memory.tracks.P[0, 2, 2] < 0.1 * params.initial_velocity_std**2


def test_prediction_decays_velocity_and_grows_covariance():
    params = HumanTrackerParams()
    tracker = LaserPersonTracker({"a": (Pose2d(), ANGLES)}, params)
    table = tracker.memory.tracks
    P0 = np.diag([0.01, 0.01, 0.04, 0.04])[None]
    table.append(np.array([[0.0, 0.0, 1.0, 0.0]]), P0.copy(), np.array([1]), 0.0, np.array([True]))
    # Within coast_cv_time: pure constant velocity.
    cv_predict(table, 0.0, 0.2, params)
    assert table.x[0, 0] == pytest.approx(0.2)
    assert table.x[0, 2] == pytest.approx(1.0)
    # Then the velocity decays and the position settles.
    variances = []
    for k in range(1, 400):
        cv_predict(table, 0.2 + 0.05 * (k - 1), 0.2 + 0.05 * k, params)
        variances.append(table.P[0, 0, 0])
    assert abs(table.x[0, 2]) < 1e-3
    total = 0.3 + params.velocity_decay_time
    assert table.x[0, 0] == pytest.approx(total, abs=1e-3)
    assert np.all(np.diff(variances) >= -1e-12)
    assert np.linalg.eigvalsh(table.P[0]).min() > 0
    assert math.sqrt(variances[-1]) == pytest.approx(params.max_position_std, rel=1e-6)


# ---------------------------------------------------------------------------
# (f) Track management.


def test_confirmed_within_three_scans_of_entering():
    rng = np.random.default_rng(10)
    tracker, tick = recorded_tracker(rng=rng)
    # A walker enters through the y = -3 boundary of the monitored region.
    t0 = tick * T
    walker = Walker(start=(0.3, -3.4), velocity=(0.0, 1.5), t0=t0, gt_id=1)
    present, confirmed = [], []
    for k in range(40):
        scans = scans_at(tick + k, [walker], rng)
        for name in ("a", "b"):  # scan by scan, in stamp order
            tracker.process({name: scans[name]})
            t = scans[name][0]
            p = walker.at(t)[0]
            present.append(p[1] > -3.0)
            rows = confirmed_rows(tracker)
            confirmed.append(rows.shape[0] == 1 and np.hypot(*(rows[0, 2:4] - p)) < 0.3)
    assert scans_to_first_confirmed(present, confirmed) <= 2


def test_lost_inside_protected_area_is_held_until_rerecorded():
    rng = np.random.default_rng(11)
    tracker, tick = recorded_tracker(rng=rng)
    params = tracker.params
    t0 = tick * T
    walker = Walker(start=(-1.0, -0.5), velocity=(1.0, 0.0), t0=t0, vanish=t0 + 1.0, gt_id=1)
    end = run(tracker, [walker], int(1.0 / T), tick, rng)
    rows = confirmed_rows(tracker)
    assert rows.shape[0] == 1
    track_id = rows[0, 1]
    lost_at = walker.at(t0 + 1.0)[0]
    history = []
    run(
        tracker,
        [walker],
        int(20.0 / T),
        end,
        rng,
        on_tick=lambda k, t, rows: history.append(rows.copy()),
    )
    assert all(r.shape[0] == 1 and r[0, 1] == track_id for r in history)
    assert healthy(tracker)  # a held track is not a fault ...
    last = history[-1][0]
    assert np.hypot(last[4], last[5]) < 0.01  # ... it stands still ...
    assert np.hypot(*(last[2:4] - lost_at)) < 1.0  # ... near where it was lost ...
    assert last[6] > params.person_radius + 1.0  # ... with a grown radius.
    radii = [r[0, 6] for r in history]
    assert radii[-1] >= radii[len(radii) // 2] >= radii[5]
    # Only the explicit command clears it.
    tracker.start_background()
    assert confirmed_rows(tracker).shape[0] == 0
    assert not healthy(tracker)
    tick = end + int(20.0 / T)
    for k in range(params.background_frames):
        tracker.process(scans_at(tick + k, [], rng))
    assert healthy(tracker) and confirmed_rows(tracker).shape[0] == 0


def test_lost_outside_protected_area_times_out():
    rng = np.random.default_rng(12)
    tracker, tick = recorded_tracker(rng=rng)
    params = tracker.params
    t0 = tick * T
    # Standing at y = 2.6: inside the monitored region, outside the protected one.
    walker = Walker(start=(0.3, 2.6), t0=t0, vanish=t0 + 0.5, gt_id=1)
    counts = []
    run(
        tracker,
        [walker],
        int(2.5 / T),
        tick,
        rng,
        on_tick=lambda k, t, rows: counts.append((t - t0, rows.shape[0])),
    )
    assert all(n == 1 for t, n in counts if 0.2 < t < 0.5 + params.coast_timeout - 0.05)
    assert all(n == 0 for t, n in counts if t > 0.5 + params.coast_timeout + 0.05)


def test_track_leaving_through_the_boundary_is_deleted():
    rng = np.random.default_rng(13)
    tracker, tick = recorded_tracker(rng=rng)
    t0 = tick * T
    walker = Walker(start=(0.5, 1.0), velocity=(0.0, 1.3), t0=t0, gt_id=1)
    log = []
    run(
        tracker,
        [walker],
        int(1.9 / T),
        tick,
        rng,
        on_tick=lambda k, t, rows: log.append((walker.at(t)[0][1], rows.shape[0])),
    )
    assert all(n == 1 for y, n in log if 1.1 < y < 2.9)
    assert all(n == 0 for y, n in log if y > 3.1)


# ---------------------------------------------------------------------------
# Health.


def test_unhealthy_without_background_and_while_recording():
    rng = np.random.default_rng(14)
    tracker = LaserPersonTracker(SCANNERS)
    assert not healthy(tracker)
    tracker.process(scans_at(0, [], rng))
    assert not healthy(tracker)
    assert any("no background" in r for r in tracker.health())
    tracker.start_background()
    for k in range(tracker.params.background_frames - 1):
        tracker.process(scans_at(1 + k, [], rng))
        assert not healthy(tracker)
        assert any("recording" in r for r in tracker.health())
    tracker.process(scans_at(tracker.params.background_frames, [], rng))
    assert healthy(tracker)


def test_unhealthy_on_dropouts_invalid_and_silent_scanners():
    rng = np.random.default_rng(15)
    tracker, tick = recorded_tracker(rng=rng)
    tracker.process(scans_at(tick, [], rng, nan_fraction={"a": 0.1}))
    assert healthy(tracker)
    tracker.process(scans_at(tick + 1, [], rng, nan_fraction={"b": 0.25}))
    assert not healthy(tracker)
    assert any("b: 25% dropouts" in r for r in tracker.health())
    tracker.process(scans_at(tick + 2, [], rng))
    assert healthy(tracker)
    scans = scans_at(tick + 3, [], rng)
    scans["a"] = (scans["a"][0], False, scans["a"][2])
    tracker.process(scans)
    assert not healthy(tracker)
    tracker.process(scans_at(tick + 4, [], rng))
    assert healthy(tracker)
    # Scanner b goes silent (or its stamp stops advancing).
    stale_b = scans_at(tick + 5, [], rng)["b"]
    for k in range(12):
        scans = scans_at(tick + 6 + k, [], rng)
        scans["b"] = stale_b
        tracker.process(scans)
    assert not healthy(tracker)
    assert any("b: silent" in r for r in tracker.health())
    # A failed background recording (too many dropouts) stays unhealthy.
    tracker.start_background()
    for k in range(tracker.params.background_frames):
        scans = scans_at(tick + 20 + k, [], rng)
        scans["a"][2][100:200] = np.nan  # 28 % of a's beams never return
        tracker.process(scans)
    assert any("recording failed" in r for r in tracker.health())
    tracker.process(scans_at(tick + 40, [], rng))
    assert not healthy(tracker)


def test_unhealthy_on_overflow_and_never_drops_people():
    rng = np.random.default_rng(16)
    params = HumanTrackerParams(max_objects=2)
    tracker, tick = recorded_tracker(params, rng=rng)
    people = [Walker(start=(-1.0, -1.0)), Walker(start=(0.0, 0.8)), Walker(start=(1.0, -0.6))]
    run(tracker, people[:2], 5, tick, rng)
    assert healthy(tracker) and confirmed_rows(tracker).shape[0] == 2
    run(tracker, people, 5, tick + 5, rng)
    assert confirmed_rows(tracker).shape[0] == 3
    vector = tracker.tracked_objects()
    assert vector.size == formats.tracks_size(2)
    _, ok, rows = formats.unpack_tracks(vector)
    assert not ok and rows.shape[0] == 2
    assert any("exceed max_objects" in r for r in tracker.health())


def test_scans_are_processed_in_stamp_order(monkeypatch):
    rng = np.random.default_rng(17)
    params = HumanTrackerParams(scan_fusion_window=0.0)
    tracker, tick = recorded_tracker(params, rng=rng)
    order = []
    original = tracker._process_group

    def spy(memory, group):
        order.append([(name, stamp) for stamp, name, _ in group])
        original(memory, group)

    monkeypatch.setattr(tracker, "_process_group", spy)
    scans = scans_at(tick, [], rng)
    scans["a"] = (scans["b"][0] + 0.005, True, scans["a"][2])  # a is newer than b
    tracker.process(scans)
    assert [g[0][0] for g in order] == ["b", "a"]
    assert tracker.memory.time == pytest.approx(scans["a"][0])
    # With the default window the two are fused into one group.
    tracker2, tick2 = recorded_tracker(rng=rng)
    monkeypatch.setattr(tracker2, "_process_group", spy)
    order.clear()
    tracker2.process(scans_at(tick2, [], rng))
    assert len(order) == 1 and len(order[0]) == 2


# ---------------------------------------------------------------------------
# The LeafSystem.


def fix_scans(system, context, scans):
    for name, (stamp, valid, ranges) in scans.items():
        system.GetInputPort(f"scan_{name}").FixValue(
            context, formats.pack_scan(stamp, valid, ranges)
        )


def test_leaf_system_in_simulator(caplog):
    rng = np.random.default_rng(18)
    params = HumanTrackerParams(max_objects=5)
    system = HumanTracker(SCANNERS, params)
    names = [system.get_input_port(i).get_name() for i in range(system.num_input_ports())]
    assert names == ["scan_a", "scan_b", "record_background"]
    sizes = {
        system.get_output_port(i).get_name(): system.get_output_port(i).size()
        for i in range(system.num_output_ports())
    }
    assert sizes == {
        "tracked_objects": formats.tracks_size(5),
        "background_ranges_a": 361,
        "background_ranges_b": 361,
        "foreground_points": 3 * 722,
        "leg_clusters": 3 * params.max_leg_clusters,
    }
    assert "pydrake_system" in HumanTracker.__doc__
    assert not system.HasAnyDirectFeedthrough()
    context = system.CreateDefaultContext()
    tracks_port = system.GetOutputPort("tracked_objects")
    simulator = Simulator(system, context)
    counter = system.GetInputPort("record_background")
    counter.FixValue(context, [1.0])
    person = Walker(start=(0.2, 0.4), gt_id=1)

    def step(k, walkers):
        fix_scans(system, context, scans_at(k, walkers, rng))
        simulator.AdvanceTo(k * T + 0.5 * T)
        return formats.unpack_tracks(tracks_port.Eval(context))

    for k in range(params.background_frames):
        _, ok, _ = step(k, [])
        assert ok == (k == params.background_frames - 1)  # recording, then done
    background = system.GetOutputPort("background_ranges_a").Eval(context)
    assert np.all(np.isfinite(background)) and background.min() > 0.5
    k0 = params.background_frames
    for k in range(k0, k0 + 4):
        stamp, ok, rows = step(k, [person])
    assert ok and rows.shape[0] == 1
    assert stamp == pytest.approx((k0 + 3) * T + PHASE["b"])
    assert np.hypot(rows[0, 2] - 0.2, rows[0, 3] - 0.4) < 0.05
    points = system.GetOutputPort("foreground_points").Eval(context).reshape(-1, 3)
    valid = points[points[:, 0] > 0.5]
    assert valid.shape[0] >= 6 and np.all(np.hypot(valid[:, 1] - 0.2, valid[:, 2] - 0.4) < 0.25)
    legs = system.GetOutputPort("leg_clusters").Eval(context).reshape(-1, 3)
    assert np.count_nonzero(legs[:, 0] > 0.5) == 2
    # Cloned contexts are independent copies of the tracker state.
    clone = context.Clone()
    frozen = copy.deepcopy(system.get_memory(clone).tracks.x)
    step(k0 + 4, [person])
    np.testing.assert_array_equal(system.get_memory(clone).tracks.x, frozen)
    assert system.get_memory(context).time > system.get_memory(clone).time
    # A stale (unchanged) scan input makes the tracker unhealthy.
    for k in range(k0 + 5, k0 + 15):
        simulator.AdvanceTo(k * T + 0.5 * T)
    assert not formats.unpack_tracks(tracks_port.Eval(context))[1]
    assert step(k0 + 15, [person])[1]
    # An exception inside the update is logged and latches unhealthy ...
    original = system.tracker.process

    def broken(scans, memory=None):
        raise RuntimeError("boom")

    system.tracker.process = broken
    with caplog.at_level(logging.ERROR):
        _, ok, _ = step(k0 + 16, [person])
    assert not ok and "boom" in caplog.text
    system.tracker.process = original
    _, ok, _ = step(k0 + 17, [person])
    assert not ok
    # ... until the background is re-recorded.
    counter.FixValue(context, [2.0])
    for k in range(params.background_frames):
        _, ok, rows = step(k0 + 18 + k, [])
        assert ok == (k == params.background_frames - 1) and rows.shape[0] == 0


def test_leaf_system_without_record_command_stays_unhealthy():
    rng = np.random.default_rng(19)
    system = HumanTracker(SCANNERS)
    context = system.CreateDefaultContext()
    simulator = Simulator(system, context)
    for k in range(15):
        fix_scans(system, context, scans_at(k, [], rng))
        simulator.AdvanceTo(k * T + 0.5 * T)
    vector = system.GetOutputPort("tracked_objects").Eval(context)
    assert vector[1] == 0.0
    assert np.all(np.isinf(system.GetOutputPort("background_ranges_b").Eval(context)))


def test_benchmark_tracker_reports_figures():
    result = benchmark_tracker(2, num_ticks=20)
    for key in ("median_ms", "p99_ms", "system_median_ms", "system_p99_ms"):
        assert math.isfinite(result[key]) and result[key] > 0
    assert result["num_people"] == 2
    assert result["mean_confirmed"] == pytest.approx(2.0, abs=0.2)


def test_a_scanner_that_returns_nothing_or_lags_is_unhealthy():
    # All-inf scans where the background has returns, and scans that keep arriving but
    # stamped far behind the other scanner's, both make the tracker unhealthy.
    tracker = LaserPersonTracker(SCANNERS, HumanTrackerParams(background_frames=2))
    rng = np.random.default_rng(0)
    room = {name: render(pose, STATIC, rng) for name, (pose, _) in SCANNERS.items()}
    tracker.start_background()
    t = 0.0
    for _ in range(4):
        t += T
        tracker.process({name: (t, True, r) for name, r in room.items()})
    assert tracker.health() == []
    t += T
    tracker.process({"a": (t, True, np.full_like(room["a"], np.inf)), "b": (t, True, room["b"])})
    assert any("dropouts" in reason for reason in tracker.health())
    lagging = t - 1.0
    for _ in range(20):
        t += T
        lagging += T
        tracker.process({"a": (t, True, room["a"]), "b": (lagging, True, room["b"])})
    assert any("behind" in reason for reason in tracker.health())


def _memory_snapshot(memory) -> dict:
    """Every value of a TrackerMemory, copied (for comparing contexts)."""
    out = {f"tracks.{k}": np.array(v) for k, v in vars(memory.tracks).items()}
    out.update({f"fg.{k}": np.array(v) for k, v in memory.foreground.items()})
    out["legs"] = np.array(memory.legs)
    for name, status in memory.status.items():
        out.update({f"status.{name}.{k}": v for k, v in vars(status).items()})
    for name, background in memory.backgrounds.items():
        for key in ("ranges", "sigma", "threshold"):
            out[f"bg.{name}.{key}"] = np.array(getattr(background, key))
        out[f"bg.{name}.state"] = (background.ready, background.recording, background._count)
    for key in ("next_id", "time", "record_counter", "table_full", "faulted", "fault_count"):
        out[key] = getattr(memory, key)
    return out


def _assert_snapshots_equal(a: dict, b: dict) -> None:
    assert a.keys() == b.keys()
    for key, value in a.items():
        np.testing.assert_array_equal(value, b[key], err_msg=key)


def test_cloned_context_is_independent_of_the_original():
    """A clone of a context shares no mutable state with it: advancing either
    leaves the other exactly as it was, and the clone then evolves as the
    original did from the same inputs."""
    rng = np.random.default_rng(21)
    params = HumanTrackerParams(max_objects=5)
    system = HumanTracker(SCANNERS, params)
    context = system.CreateDefaultContext()
    simulator = Simulator(system, context)
    system.GetInputPort("record_background").FixValue(context, [1.0])
    walkers = [
        Walker(start=(-1.0, -0.6), velocity=(0.8, 0.3), gt_id=1),
        Walker(start=(1.2, 0.8), velocity=(-0.5, -0.6), gt_id=2),
    ]
    inputs = [scans_at(k, walkers, rng) for k in range(params.background_frames + 12)]
    outputs = [system.get_output_port(i) for i in range(system.num_output_ports())]

    def advance(sim, ctx, k):
        fix_scans(system, ctx, inputs[k])
        sim.AdvanceTo(k * T + 0.5 * T)
        return [port.Eval(ctx).copy() for port in outputs]

    # Clone once while recording the background and once while tracking.
    for clone_at in (params.background_frames // 2, params.background_frames + 6):
        for k in range(int(context.get_time() / T + 0.5), clone_at):
            advance(simulator, context, k)
        clone = context.Clone()
        frozen = _memory_snapshot(system.get_memory(clone))
        frozen_outputs = [port.Eval(clone).copy() for port in outputs]
        _assert_snapshots_equal(frozen, _memory_snapshot(system.get_memory(context)))
        expected = [advance(simulator, context, k) for k in range(clone_at, clone_at + 4)]
        assert not np.array_equal(expected[-1][0], frozen_outputs[0])  # the original moved on
        _assert_snapshots_equal(frozen, _memory_snapshot(system.get_memory(clone)))
        for port, value in zip(outputs, frozen_outputs, strict=True):
            np.testing.assert_array_equal(port.Eval(clone), value)
        # Advancing the clone from the same inputs reproduces the original's
        # outputs exactly, and leaves the original untouched.
        after = _memory_snapshot(system.get_memory(context))
        clone_simulator = Simulator(system, clone)
        for k, want in zip(range(clone_at, clone_at + 4), expected, strict=True):
            got = advance(clone_simulator, clone, k)
            for a, b in zip(got, want, strict=True):
                np.testing.assert_array_equal(a, b)
        _assert_snapshots_equal(after, _memory_snapshot(system.get_memory(context)))
    memory = system.get_memory(context)
    assert np.count_nonzero(memory.tracks.confirmed) == 2
    # The arrays that copies share are read-only.
    for shared in (memory.legs, *memory.foreground.values()):
        with pytest.raises(ValueError):
            shared[...] = 0.0


@pytest.mark.parametrize("seed", range(4))
def test_background_statistics_match_numpy_bit_for_bit(seed):
    """The vectorised column statistics of the background build are numpy's
    nanquantile(method="nearest") and nanmedian exactly, including ties, even
    and odd sample counts, and columns with no sample."""
    rng = np.random.default_rng(seed)
    for case in range(300):
        frames, beams = int(rng.integers(1, 60)), int(rng.integers(1, 40))
        values = [
            rng.normal(3.0, 0.01, (frames, beams)),
            np.round(rng.normal(3.0, 0.5, (frames, beams)), 2),  # many ties
            rng.uniform(0.0, 80.0, (frames, beams)),
        ][case % 3]
        values[rng.random(values.shape) < rng.choice([0.0, 0.1, 0.5, 0.9, 1.0])] = np.nan
        q = float(rng.choice([0.0, 0.05, 0.1, 0.5, 0.9, 1.0, rng.random()]))
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN columns
            want_q = np.nanquantile(values, q, axis=0, method="nearest")
            want_m = np.nanmedian(values, axis=0)
        np.testing.assert_array_equal(nan_quantile_nearest(values, q), want_q)
        np.testing.assert_array_equal(nan_median(values), want_m)
