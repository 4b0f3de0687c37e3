"""Tests of the laser human tracker (systems/human_tracker*.py) in the synthetic laser world of
tests.helpers.laser_world: its health, the HumanTracker LeafSystem and its contexts, and the
benchmark."""

import copy
import logging
import math

import numpy as np
from pydrake.systems.analysis import Simulator
import pytest

from experiments.bench.command import benchmark_tracker
from systems import formats
from systems.tracking.params import HumanTrackerParams
from systems.tracking.pipeline import LaserPersonTracker
from systems.tracking.tracker import HumanTracker
from tests.helpers.laser_world import (
    PHASE,
    SCANNERS,
    STATIC,
    T,
    Walker,
    confirmed_rows,
    healthy,
    recorded_tracker,
    render,
    run,
    scans_at,
)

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
    assert any(r.startswith("3 confirmed tracks exceed max_objects=2") for r in tracker.health())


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
