"""The tracker's compiled kernels against their numpy reference (parity tests).

Leg clustering, the optimal assignment (against SciPy's), leg pairing, the
whole detection of a scan group and the dropout fraction do the reference's
arithmetic in its order, with hypot and sqrt from the C library on both sides:
bit-identical. The track step (prediction, association, Kalman update, track
management) and whole tracker runs through it use exp and log, which numpy
evaluates with its own code on some CPUs: their floats agree within the ulp
bounds below, their decisions exactly.
"""

import copy

from hypothesis import given, settings
from hypothesis import strategies as st
import numpy as np
from pydrake.systems.analysis import Simulator
import pytest
from scipy.optimize import linear_sum_assignment as scipy_assignment

from systems import formats, kernel_tools
from systems.tracking.kernels import leg_owners_kernel, linear_sum_assignment, pair_legs_kernel
from systems.tracking.legs import (
    BIG_COST,
    EXACT_COMPONENT_SIZE,
    NO_TRACKS,
    cluster_legs,
    leg_owners,
    pair_legs,
)
from systems.tracking.memory import Detections
from systems.tracking.params import HumanTrackerParams
from systems.tracking.pipeline import LaserPersonTracker
from systems.tracking.scanner_models import SCANNER_MODELS, tracker_params_for
from systems.tracking.tracker import HumanTracker
from systems.tracking.tracks import TrackTable, max_eigenvalue_2x2
from tests.helpers.laser_world import ANGLES, SCANNERS, T, Walker, recorded_tracker, scans_at
from tests.helpers.parity import assert_identical, assert_within_ulp

pytestmark = pytest.mark.parity

# The track step's floats (systems.tracking.track_kernels: track_step against
# systems.tracking.management: update_tracks). The prediction's e = exp(-t/tau) is numpy's
# exp in the reference and the C library's in the kernel, and on a CPU with AVX-512 numpy
# uses its own exp, which differs from the C library's by up to 1 ulp (on about 5 % of the
# arguments). Through g = cv + tau (1 - e), the covariance terms and the Kalman gain, which
# can carry a position difference into the velocity, that becomes a few ulp of the track's
# largest state or covariance entry: at most 6 ulp (state) and 4 ulp (covariance) in 80,000
# random steps on such a CPU. An entry that cancels to near zero is compared in ulp of that
# largest entry (tests.helpers.parity: ulp_distance). The association's ln det S differs the
# same way but only decides which measurement updates which track: the ids, hits,
# confirmations, stamps, next id and full flag are compared exactly.
STATE_ULP = 16
COVARIANCE_ULP = 8
# Over a run the differences add up while a track coasts: every tick without a hit predicts
# with a new exp, until the track is hit again, deleted (coast_timeout) or its velocity has
# decayed. In the run below (two tracks coast for 1-2 s) at most 16 ulp (state) and 11 ulp
# (covariance) of the row's largest entry over 130 noise seeds, and 32 ulp over 30 runs of
# 400 ticks with held tracks coasting for up to 9 s.
RUN_ULP = 64


def test_compiled_clustering_is_bit_identical_to_the_reference():
    """cluster_legs' compiled kernel against its numpy reference, bit for bit: random
    foregrounds with gaps, NaN beams, wide clusters (split) and several gap settings. The
    points and centres are sums, quotients and hypot of the same terms in the same order;
    the projection that splits a wide cluster (an einsum in the reference) decides only the
    labels, which a difference would change by whole points."""
    rng = np.random.default_rng(5)
    tracker = LaserPersonTracker(SCANNERS)
    config = tracker.scanners["a"]
    for k in range(60):
        params = HumanTrackerParams(
            max_beam_gap=int(k % 3),
            max_leg_width=float(rng.choice([0.1, 0.35, 2.0])),
            leg_min_width=[0.0, 0.03, 0.1][k % 3],
            leg_min_points_width=[0.0, 0.04, 0.2][k // 3 % 3],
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
            assert_identical(a, b)


def _assert_tracked_objects_agree(got, want):
    """Two tracked_objects vectors (formats.pack_tracks) of a compiled and a reference-mode
    tracker: the header, and each row's valid flag, id (so the rows' order too) and stamp
    exactly; within RUN_ULP, the state in ulp of the row's largest state entry, the
    covariance in ulp of its largest covariance entry (a covariance is at most the geometric
    mean of its variances) and the radius (a constant, plus the position sigma of a coasting
    track)."""
    header = len(formats.TRACK_HEADER)
    assert_identical(got[:header], want[:header], "header")
    got = got[header:].reshape(-1, formats.NUM_TRACK_FIELDS)
    want = want[header:].reshape(-1, formats.NUM_TRACK_FIELDS)
    F = formats.TRACK
    exact = [F["valid"], F["id"], F["stamp"]]
    assert_identical(got[:, exact], want[:, exact], "valid, id, stamp")
    for columns, what in (
        ([F["x"], F["y"], F["vx"], F["vy"]], "state"),
        ([F["var_x"], F["cov_xy"], F["var_y"], F["var_vx"], F["var_vy"]], "P"),
        ([F["radius"]], "radius"),
    ):
        scale = np.abs(want[:, columns]).max(axis=1, keepdims=True)
        assert_within_ulp(got[:, columns], want[:, columns], RUN_ULP, scale, what)


def test_compiled_tracker_runs_agree_with_the_reference():
    """A whole tracker run, tick by tick, compiled against reference: five walkers (one
    appearing late, one standing, two vanishing, so that their tracks coast), NaN beams on
    one scanner; with the simulated cell's parameters and with a real scanner's. The tracked
    objects agree as _assert_tracked_objects_agree says (RUN_ULP)."""
    rng = np.random.default_rng(5)
    walkers = [
        Walker((-1.0, 0.5), (0.8, 0.1)),
        Walker((1.5, -1.0), (-0.5, 0.6), appear=2.0),
        Walker((0.0, -1.5), (0.0, 0.0)),
        Walker((0.5, 1.2), (0.4, -0.5), vanish=1.5),
        Walker((-2.0, -1.0), (0.0, 0.9), vanish=2.0),
    ]
    # The simulated cell's parameters, and a real scanner's (systems.tracking.scanner_models).
    real = tracker_params_for(
        SCANNER_MODELS["lms291"],
        HumanTrackerParams(
            monitored_region=[-4.5, 4.5, -4.0, 4.5], protected_region=[-3.5, 3.5, -3.0, 3.5]
        ),
    )
    for params in (None, real):
        fast, tick = recorded_tracker(params, rng=np.random.default_rng(1))
        with kernel_tools.reference():
            slow, _ = recorded_tracker(params, rng=np.random.default_rng(1))
        for step in range(120):
            scans = scans_at(tick + step, walkers, rng, nan_fraction={"b": 0.02})
            fast.process(scans)
            with kernel_tools.reference():
                slow.process(scans)
            _assert_tracked_objects_agree(fast.tracked_objects(), slow.tracked_objects())


# ---------------------------------------------------------------------------
# The compiled detection and track step against the numpy reference.


_COSTS = st.sampled_from([0.0, 1.0, 1.0, 2.5, -3.0, BIG_COST])


@settings(max_examples=300, deadline=None)
@given(
    shape=st.tuples(st.integers(0, 7), st.integers(0, 7)),
    data=st.data(),
)
def test_assignment_is_scipys_ties_included(shape, data):
    """The compiled assignment returns SciPy's rows and columns exactly, on matrices full of
    ties (few distinct values, forbidden BIG_COST entries), tall and wide, and on random
    reals: the same algorithm with the same operations and tie-breaking."""
    values = data.draw(
        st.lists(
            st.one_of(_COSTS, st.floats(-10.0, 10.0, allow_nan=False)),
            min_size=shape[0] * shape[1],
            max_size=shape[0] * shape[1],
        )
    )
    cost = np.array(values, dtype=float).reshape(shape)
    rows, cols = linear_sum_assignment(cost)
    expected_rows, expected_cols = scipy_assignment(cost)
    assert_identical(rows, expected_rows.astype(np.int64))
    assert_identical(cols, expected_cols.astype(np.int64))


def _random_legs(rng, n):
    """Legs in clumps: close pairs, dense crowds (components beyond the exact size),
    and points on a grid (equal distances)."""
    kind = rng.integers(3)
    if kind == 0:
        return rng.uniform(-3.0, 3.0, (n, 2))
    if kind == 1:
        return rng.uniform(-0.8, 0.8, (n, 2))  # one big component
    return 0.25 * rng.integers(-6, 7, (n, 2)).astype(float)  # ties


def test_pairing_kernel_equals_the_reference():
    """pair_legs_kernel against pair_legs: the same (i, j) list in the same order, for
    random, crowded (greedy) and grid (tied) legs."""
    rng = np.random.default_rng(11)
    greedy = 0
    for _ in range(400):
        legs = _random_legs(rng, int(rng.integers(0, 30)))
        distance = float(rng.choice([0.3, 0.6, 1.0]))
        expected = pair_legs(legs, distance)
        got = pair_legs_kernel(legs, distance, EXACT_COMPONENT_SIZE, NO_TRACKS, 0.0, 0.0)
        assert [tuple(map(int, row)) for row in got] == expected
        greedy += legs.shape[0] > EXACT_COMPONENT_SIZE and len(expected) < legs.shape[0]
    assert greedy > 20  # the greedy branch ran


def test_track_guided_pairing_kernel_equals_the_reference():
    """pair_legs_kernel against pair_legs with tracks guiding the pairing (leg_owners):
    random legs and tracks, on a grid too (tied owners), several gates and separations;
    the guide forbids some pair in many of the cases."""
    rng = np.random.default_rng(13)
    guided = 0
    for _ in range(400):
        legs = _random_legs(rng, int(rng.integers(0, 30)))
        tracks = np.ascontiguousarray(_random_legs(rng, int(rng.integers(0, 12))))
        distance = float(rng.choice([0.3, 0.6, 1.0]))
        gate = float(rng.choice([0.0, 0.36, 1.0]))
        separation = float(rng.choice([0.0, 0.3, 0.45]))
        expected = pair_legs(legs, distance, tracks, gate, separation)
        got = pair_legs_kernel(legs, distance, EXACT_COMPONENT_SIZE, tracks, gate, separation)
        assert [tuple(map(int, row)) for row in got] == expected
        assert np.array_equal(leg_owners_kernel(legs, tracks, gate), leg_owners(legs, tracks, gate))
        guided += expected != pair_legs(legs, distance)
    assert guided > 20  # the guide changed the pairing


def _reference(function, *args):
    with kernel_tools.reference():
        return function(*args)


def test_compiled_detection_equals_the_reference():
    """detect() compiled against the reference on random scans of one and two scanners
    (merged legs), with people, NaN beams, clutter and several parameter settings: the
    points, legs, people and pair flags bit for bit (registration on the same beam
    directions, clustering as above, weighted means and hypot in the same order)."""
    rng = np.random.default_rng(12)
    walkers = [Walker((-1.0, 0.5), (0.8, 0.1)), Walker((1.0, -0.4), (-0.3, 0.6))]
    for k in range(40):
        params = HumanTrackerParams(
            leg_merge_distance=float(rng.choice([0.05, 0.12, 0.5])),
            pairing_distance=float(rng.choice([0.3, 0.6, 1.2])),
            max_leg_width=float(rng.choice([0.1, 0.35])),
            region_margin=float(rng.choice([0.0, 0.5])),
            # The leg shape check of real scans (systems.tracking.legs: leg_shape_ok).
            leg_min_width=float(rng.choice([0.0, 0.03, 0.08])),
            leg_min_points_width=float(rng.choice([0.0, 0.04, 0.15])),
        )
        tracker, tick = recorded_tracker(params, rng=np.random.default_rng(k))
        crowd = [Walker(tuple(rng.uniform(-2.5, 2.5, 2))) for _ in range(int(rng.integers(0, 8)))]
        scans = scans_at(tick + k, walkers + crowd, rng, nan_fraction={"a": 0.03})
        groups = [[(scans[n][0], n, scans[n][2])] for n in scans]
        groups.append([(scans[n][0], n, scans[n][2]) for n in ("b", "a")])
        for group in groups:
            got = tracker.detect(group)
            expected = _reference(tracker.detect, group)
            assert got.stamp == expected.stamp
            assert got.points.keys() == expected.points.keys()
            for name in got.points:
                assert_identical(got.points[name], expected.points[name])
            assert_identical(got.legs, expected.legs)
            assert_identical(got.people, expected.people)
            assert_identical(got.pair, expected.pair)


def _random_memory(tracker, rng):
    """A TrackerMemory with a random track table: tentative, confirmed, coasting (long
    silent, large covariance), held and outside tracks."""
    memory = tracker.new_memory()
    n = int(rng.integers(0, tracker.params.max_tracks + 1))
    table = TrackTable()
    x = np.column_stack((rng.uniform(-3.5, 3.5, (n, 2)), rng.normal(0.0, 1.0, (n, 2))))
    A = rng.normal(0.0, 1.0, (n, 4, 4)) * rng.choice([0.01, 0.3, 2.0], (n, 1, 1))
    P = A @ np.swapaxes(A, 1, 2) + 1e-4 * np.eye(4)
    memory.time = float(rng.choice([-np.inf, 10.0]))
    last_hit = 10.0 - rng.choice([0.0, 0.05, 0.2, 0.5, 2.0], n)
    table.append(x, P, np.arange(1, n + 1, dtype=np.int64), 0.0, rng.random(n) < 0.5)
    table.hits[:] = rng.integers(1, 5, n)
    table.confirmed[:] = table.hits >= 2
    table.last_hit[:] = last_hit
    table.last_hit_xy[:] = x[:, :2] + rng.normal(0.0, 0.5, (n, 2))
    table.last_pair[:] = np.where(rng.random(n) < 0.5, last_hit, -np.inf)
    memory.tracks = table
    memory.next_id = n + 1
    return memory


def _track_scales(before: TrackTable, after: TrackTable):
    """Per track of `after`: the largest |state| and |covariance| entries of the track
    before and after the step (a new track has only its after)."""
    x_scale = np.abs(after.x).max(axis=1, initial=0.0)
    P_scale = np.abs(after.P).max(axis=(1, 2), initial=0.0)
    row = {int(track_id): k for k, track_id in enumerate(before.ids)}
    for k, track_id in enumerate(after.ids):
        if int(track_id) in row:
            old = row[int(track_id)]
            x_scale[k] = max(x_scale[k], np.abs(before.x[old]).max())
            P_scale[k] = max(P_scale[k], np.abs(before.P[old]).max())
    return x_scale, P_scale


def test_compiled_track_step_equals_the_reference():
    """_track compiled against the reference on random tables and measurements: measurements
    near tracks (gated, competing), far ones (new tracks), a full table, coasting tracks whose
    covariance is capped, and the first scan (no prediction). The ids, hits, confirmations,
    hit and pair stamps, the next id, the full flag and the time are identical; the states
    and covariances agree within STATE_ULP and COVARIANCE_ULP of the track's largest entry
    (the exp of the prediction, see there)."""
    rng = np.random.default_rng(13)
    seen = {"updated": 0, "full": 0, "capped": 0, "deleted": 0}
    for _ in range(300):
        params = HumanTrackerParams(max_tracks=int(rng.choice([4, 16, 64])), max_objects=4)
        tracker = LaserPersonTracker(SCANNERS, params)
        memory = _random_memory(tracker, rng)
        n = len(memory.tracks)
        near = memory.tracks.x[rng.integers(0, max(n, 1), int(rng.integers(0, 8)) if n else 0), :2]
        people = np.vstack(
            (near + rng.normal(0.0, 0.1, near.shape), rng.uniform(-3.5, 3.5, (rng.integers(6), 2)))
        )
        stamp = 10.0 + float(rng.choice([0.0, 0.01, 0.0267, 0.5, -0.01]))
        detections = Detections(stamp, {}, np.empty((0, 2)), people, rng.random(len(people)) < 0.5)
        fast, slow = copy.deepcopy(memory), copy.deepcopy(memory)
        tracker._track(fast, detections)
        _reference(tracker._track, slow, detections)
        for name in ("ids", "hits", "confirmed", "last_hit", "last_pair"):
            assert_identical(getattr(fast.tracks, name), getattr(slow.tracks, name), name)
        x_scale, P_scale = _track_scales(memory.tracks, slow.tracks)
        for name, bound, scale in (
            ("x", STATE_ULP, x_scale[:, None]),
            ("last_hit_xy", STATE_ULP, x_scale[:, None]),
            ("P", COVARIANCE_ULP, P_scale[:, None, None]),
        ):
            assert_within_ulp(
                getattr(fast.tracks, name), getattr(slow.tracks, name), bound, scale, name
            )
        assert (fast.next_id, fast.table_full, fast.time) == (
            slow.next_id,
            slow.table_full,
            slow.time,
        )
        seen["updated"] += np.any(fast.tracks.last_hit == stamp)
        seen["full"] += fast.table_full
        P = fast.tracks.P
        lam = max_eigenvalue_2x2(P[:, 0, 0], P[:, 0, 1], P[:, 1, 1])
        seen["capped"] += np.any(np.isclose(lam, params.max_position_std**2))
        seen["deleted"] += np.setdiff1d(memory.tracks.ids, fast.tracks.ids).size > 0
    assert min(seen.values()) >= 10, seen


def test_leaf_system_outputs_are_the_pipelines_and_the_references():
    """Every tick of a HumanTracker run (recording, people, a re-recording with a person
    standing in the cell, a scanner going silent): each output port holds what the
    pipeline computes from the context's memory (the backgrounds are written only when
    they may change), and tracked_objects agrees with a reference-mode system's as
    _assert_tracked_objects_agree says."""
    rng = np.random.default_rng(14)
    params = HumanTrackerParams(background_frames=4)
    fast, slow = HumanTracker(SCANNERS, params), HumanTracker(SCANNERS, params)
    runs = []
    for system in (fast, slow):
        context = system.CreateDefaultContext()
        system.GetInputPort("record_background").FixValue(context, [1.0])
        runs.append((system, context, Simulator(system, context)))
    walkers = [Walker((-1.5, 0.5), (0.9, 0.0)), Walker((0.5, -1.0), (0.0, 0.0))]
    for k in range(80):
        scans = scans_at(k, walkers if k > 6 else [], rng)
        for index, (system, context, simulator) in enumerate(runs):
            if k == 40:
                system.GetInputPort("record_background").FixValue(context, [2.0])
            for name, (stamp, valid, ranges) in scans.items():
                if not (40 < k < 50 and name == "b"):
                    system.GetInputPort(f"scan_{name}").FixValue(
                        context, formats.pack_scan(stamp, valid, ranges)
                    )
            if index == 0:
                simulator.AdvanceTo(k * T + 0.5 * T)
            else:
                with kernel_tools.reference():
                    simulator.AdvanceTo(k * T + 0.5 * T)
        system, context, _ = runs[0]
        memory, tracker = system.get_memory(context), system.tracker

        def port(name, system=system, context=context):
            return system.GetOutputPort(name).Eval(context)

        for name in SCANNERS:
            assert_identical(port(f"background_ranges_{name}"), memory.backgrounds[name].ranges)
        assert_identical(port("foreground_points"), tracker.foreground_rows(memory).ravel())
        assert_identical(port("leg_clusters"), tracker.leg_rows(memory).ravel())
        assert_identical(port("tracked_objects"), tracker.tracked_objects(memory))
        _assert_tracked_objects_agree(
            port("tracked_objects"), slow.GetOutputPort("tracked_objects").Eval(runs[1][1])
        )


def test_compiled_dropout_fraction_equals_the_reference():
    """The dropout fraction of a scan, compiled and reference, with NaN, ±inf, too-near
    returns, beams whose background is inf, and no background yet: equal (a count of
    beams over their number)."""
    rng = np.random.default_rng(15)
    tracker, _ = recorded_tracker(rng=np.random.default_rng(2))
    memory, fresh = tracker.memory, tracker.new_memory()
    for _ in range(200):
        ranges = rng.uniform(0.0, 6.0, ANGLES.size)
        for value in (np.nan, np.inf, -np.inf, 0.01):
            ranges[rng.random(ANGLES.size) < rng.uniform(0.0, 0.3)] = value
        for mem in (memory, fresh):
            got = tracker._dropout_fraction(mem, "a", ranges)
            assert got == _reference(tracker._dropout_fraction, mem, "a", ranges)
