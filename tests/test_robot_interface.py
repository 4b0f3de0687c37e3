"""Tests of the robot SSM interface (NISTIR 7851 §6) and the rail motion task."""

import dataclasses
import logging
import math

import numpy as np
from pydrake.common.yaml import yaml_load_typed
from pydrake.systems.analysis import Simulator
import pytest

from systems import formats
from systems.robot_interface import RobotInterface
from systems.robot_interface_core import (
    DESIRED_STATE_SIZE,
    NUM_DIGITAL_INPUTS,
    STATUS,
    STATUS_SIZE,
    ArbitrationState,
    RobotInterfaceCore,
    Source,
    digital_input_mask_bit,
)
from systems.robot_interface_params import RobotInterfaceParams, timing_budget

C = formats.Command
DT = RobotInterfaceParams().update_period


def command(code=C.RESUME, speed_limit=0.0, sequence=1, stamp=0.0, reason=0):
    out = np.zeros(formats.COMMAND_SIZE)
    out[formats.COMMAND["command"]] = code
    out[formats.COMMAND["speed_limit"]] = speed_limit
    out[formats.COMMAND["sequence"]] = sequence
    out[formats.COMMAND["stamp"]] = stamp
    out[formats.COMMAND["reason"]] = reason
    return out


def lines(*asserted):
    out = np.zeros(NUM_DIGITAL_INPUTS)
    out[list(asserted)] = 1.0
    return out


def run(core, t0, t1, cmd_of_t, di_of_t=None, dt=DT):
    """Steps the core on the grid k*dt for t0 <= t < t1; returns (t, pos, vel, state)."""
    rows = []
    for k in range(round(t0 / dt), round(t1 / dt)):
        t = k * dt
        pos, vel = core.step(t, cmd_of_t(t), None if di_of_t is None else di_of_t(t))
        rows.append((t, pos, vel, float(core.state)))
    return np.array(rows)


def fresh(code=C.RESUME, speed_limit=0.0, sequence=1):
    """A command source that re-stamps its command at every call (a live controller)."""
    return lambda t: command(code, speed_limit, sequence, stamp=t)


# --------------------------------------------------------------------------- motion task
@pytest.mark.parametrize("speed", [0.5, 1.0, 2.0])
def test_back_and_forth_within_rail_and_reaches_speed(speed):
    params = RobotInterfaceParams(programmed_speed=speed)
    core = RobotInterfaceCore(params)
    log = run(core, 0.0, 12.0, fresh())
    pos, vel = log[:, 1], log[:, 2]
    assert pos.min() >= params.rail_min - 1e-12
    assert pos.max() <= params.rail_max + 1e-12
    # Travels the whole rail both ways.
    assert pos.max() > params.rail_max - 1e-6
    assert pos.min() < params.rail_min + 1e-6
    assert np.any(vel > 0) and np.any(vel < 0)
    # Reaches the programmed speed and never exceeds it (at 2 m/s the profile is triangular and
    # only touches it).
    assert np.abs(vel).max() == pytest.approx(speed, abs=params.acceleration * DT)
    assert np.abs(vel).max() <= speed + 1e-12
    # Accelerations never exceed the normal acceleration (reversals are trapezoidal).
    accel = np.diff(vel) / DT
    assert np.abs(accel).max() <= params.acceleration * (1 + 1e-6)
    # The position is the integral of the velocity (exactly trapezoidal except in the ticks where
    # a speed target is reached or the robot comes to rest mid-tick).
    err = np.abs(np.diff(pos) - 0.5 * (vel[1:] + vel[:-1]) * DT)
    assert err.max() <= params.acceleration * DT**2 / 2
    assert np.count_nonzero(err > 1e-9) <= 0.01 * err.size


def test_arbitrary_step_sizes_never_overshoot():
    params = RobotInterfaceParams(programmed_speed=2.0)
    core = RobotInterfaceCore(params)
    t = 0.0
    rng = np.random.default_rng(3)
    while t < 8.0:
        pos, _ = core.step(t, command(stamp=t))
        assert params.rail_min - 1e-12 <= pos <= params.rail_max + 1e-12
        t += float(rng.uniform(0.0005, 0.05))


# ---------------------------------------------------------------------------- stop profile
@pytest.mark.parametrize("t_cmd", [0.505, 0.516, 0.6301])
def test_stop_profile_matches_analytic(t_cmd):
    params = RobotInterfaceParams()
    core = RobotInterfaceCore(params)

    def cmd(t):
        return command(C.STOP, sequence=1, stamp=t) if t >= t_cmd else command(stamp=t)

    log = run(core, 0.0, 1.2, cmd)
    t, vel = log[:, 0], log[:, 2]
    v0 = params.programmed_speed
    assert vel[np.searchsorted(t, t_cmd) - 1] == pytest.approx(v0)  # cruising at the command

    # The command is seen at the next poll, then respond_delay of constant speed.
    t_poll = math.ceil(t_cmd / params.poll_period - 1e-9) * params.poll_period
    t_ramp = t_poll + params.respond_delay
    assert t_ramp - t_cmd <= timing_budget(params)["reaction_time"] + 1e-9
    after = t >= t_cmd
    analytic = np.where(
        t < t_ramp, v0, np.maximum(0.0, v0 - params.stop_deceleration * (t - t_ramp))
    )
    # To within one update period (in speed: stop_deceleration * update_period).
    assert np.abs(vel[after] - analytic[after]).max() <= params.stop_deceleration * DT + 1e-9
    # Constant until the ramp, then a linear ramp with slope -stop_deceleration.
    before = (t >= t_cmd) & (t <= t_ramp - DT / 2)
    assert np.allclose(vel[before], v0)
    ramp = (t > t_ramp + DT / 2) & (vel > 1e-9)
    slope = np.polyfit(t[ramp], vel[ramp], 1)[0]
    assert slope == pytest.approx(-params.stop_deceleration, rel=1e-6)
    assert ramp.sum() >= 0.8 * v0 / params.stop_deceleration / DT
    # At rest afterwards, after travelling v0 * (t_ramp - t_cmd) + v0² / 2A.
    assert np.all(vel[t > t_ramp + v0 / params.stop_deceleration + DT / 2] == 0.0)
    pos_cmd = np.interp(t_cmd, t, log[:, 1])
    expected = v0 * (t_ramp - t_cmd) + v0**2 / (2 * params.stop_deceleration)
    assert log[-1, 1] - pos_cmd == pytest.approx(expected, abs=1e-6)
    assert core.state == ArbitrationState.STOPPED
    assert core.stop_issue_time == pytest.approx(t_poll)


def test_stop_states_and_lamps_through_the_stop():
    core = RobotInterfaceCore(RobotInterfaceParams())
    run(core, 0.0, 0.5, fresh())
    assert core.state == ArbitrationState.RUN
    assert list(core.lamps()) == [0, 0, 1]
    core.step(0.504, command(C.STOP, sequence=1, stamp=0.504))  # 0.504 = 42 polls: seen now
    assert core.state == ArbitrationState.RESPONDING
    assert list(core.lamps()) == [1, 0, 0]
    run(core, 0.508, 0.64, fresh(C.STOP, sequence=1))
    assert core.state == ArbitrationState.STOPPING
    assert list(core.lamps()) == [1, 0, 0]
    run(core, 0.64, 1.0, fresh(C.STOP, sequence=1))
    assert core.state == ArbitrationState.STOPPED
    assert list(core.lamps()) == [1, 0, 0]


# -------------------------------------------------------------------------------- latching
def test_stop_latches_until_newer_resume():
    params = RobotInterfaceParams()
    core = RobotInterfaceCore(params)
    run(core, 0.0, 0.3, fresh(sequence=4))
    run(core, 0.3, 1.0, fresh(C.STOP, sequence=5))
    assert core.state == ArbitrationState.STOPPED
    stopped_at = core.position
    # A RESUME repeating the pausing sequence does not release.
    run(core, 1.0, 2.0, fresh(C.RESUME, sequence=5))
    # Nor does an older one, nor a stale newer one (older than the deadman).
    run(core, 2.0, 2.5, fresh(C.RESUME, sequence=3))
    run(core, 2.5, 3.0, lambda t: command(C.RESUME, sequence=6, stamp=t - 1.0))
    # Sequence 6 was seen while a stop source (staleness) was asserted: fresh, it is a repeat.
    run(core, 3.0, 3.5, fresh(C.RESUME, sequence=6))
    assert core.paused and core.velocity == 0.0 and core.position == stopped_at
    assert list(core.lamps()) == [1, 0, 0]
    # A fresh, newer RESUME releases; the robot accelerates at `acceleration`, same direction.
    log = run(core, 3.5, 4.5, fresh(C.RESUME, sequence=7))
    assert not core.paused
    assert core.state == ArbitrationState.RUN
    vel = log[:, 2]
    moving = vel > 0
    assert moving.any() and not (vel < 0).any()
    first = np.argmax(moving)
    assert log[first, 0] <= 3.5 + params.poll_period + DT
    rising = (vel > 0) & (vel < params.programmed_speed - 1e-9)
    assert np.polyfit(log[rising, 0], vel[rising], 1)[0] == pytest.approx(params.acceleration)
    assert vel[-1] == pytest.approx(params.programmed_speed)


def test_slow_with_newer_sequence_releases_into_slow():
    params = RobotInterfaceParams()
    core = RobotInterfaceCore(params)
    run(core, 0.0, 0.3, fresh(sequence=1))
    run(core, 0.3, 1.0, fresh(C.STOP, sequence=2))
    run(core, 1.0, 3.0, fresh(C.SLOW, speed_limit=0.1, sequence=3))
    assert not core.paused
    assert core.velocity == pytest.approx(0.1)
    assert core.state == ArbitrationState.SLOW


@pytest.mark.parametrize("code, limit", [(C.RESUME, 0.1), (C.SLOW, 0.1), (C.RESUME, 0.3)])
def test_a_stop_never_speeds_up_a_robot_held_to_a_speed_limit(code, limit):
    # A STOP carries no speed limit; through its respond phase the task keeps running, but at
    # the limit the robot was held to, never back at the programmed speed.
    params = RobotInterfaceParams(programmed_speed=2.0, rail_min=-2.0, rail_max=2.0)
    core = RobotInterfaceCore(params)
    run(core, 0.0, 1.5, fresh(code, speed_limit=limit, sequence=1))
    assert abs(core.velocity) == pytest.approx(limit)
    rows = run(core, 1.5, 2.5, fresh(C.STOP, sequence=2))
    assert np.max(np.abs(rows[:, 2])) <= limit + 1e-9
    assert core.velocity == 0.0 and core.paused
    # Released by a newer RESUME without a limit: back to the programmed speed.
    run(core, 2.5, 5.0, fresh(C.RESUME, sequence=3))
    assert not core.paused and abs(core.velocity) > limit


def test_resume_sent_while_a_stop_line_is_asserted_does_not_release_later():
    core = RobotInterfaceCore(RobotInterfaceParams())
    run(core, 0.0, 0.3, fresh(sequence=1))
    # The DI stop line pauses; the controller sends RESUME seq 2 while the line is still on.
    run(core, 0.3, 1.0, fresh(sequence=2), lambda t: lines(0))
    assert core.paused
    # The line drops: seq 2 was seen during the stop, so it does not release...
    run(core, 1.0, 1.5, fresh(sequence=2), lambda t: lines())
    assert core.paused
    # ...a newer one does.
    run(core, 1.5, 1.6, fresh(sequence=3), lambda t: lines())
    assert not core.paused


def test_deadman_stale_command_stops_and_latches():
    params = RobotInterfaceParams()
    core = RobotInterfaceCore(params)
    frozen = command(C.RESUME, sequence=1, stamp=0.0)  # the controller stopped sending
    run(core, 0.0, 1.5, lambda t: frozen)
    assert core.paused
    assert core.asserted_sources & Source.SOCKET_STALE
    assert (
        params.command_deadman
        < core.stop_issue_time
        <= (params.command_deadman + params.poll_period + 1e-9)
    )
    # The same command re-stamped (same sequence) does not release; a newer one does.
    run(core, 1.5, 2.0, fresh(sequence=1))
    assert core.paused
    run(core, 2.0, 2.1, fresh(sequence=2))
    assert not core.paused


def test_deadman_zero_disables():
    core = RobotInterfaceCore(RobotInterfaceParams(command_deadman=0.0))
    frozen = command(C.RESUME, sequence=1, stamp=0.0)
    run(core, 0.0, 3.0, lambda t: frozen)
    assert not core.paused


@pytest.mark.parametrize(
    "bad",
    [
        command(C.RESUME, sequence=math.nan),
        command(7),
        command(C.SLOW, speed_limit=-0.1),
        command(C.RESUME, speed_limit=math.inf),
    ],
)
def test_invalid_socket_command_stops(bad):
    core = RobotInterfaceCore(RobotInterfaceParams(command_deadman=0.0))
    run(core, 0.0, 0.3, fresh())
    core.step(0.3, bad)
    assert core.paused
    assert core.asserted_sources & Source.SOCKET_INVALID


# ---------------------------------------------------------------------------- digital inputs
@pytest.mark.parametrize("line", [0, 2, 4])
def test_digital_stop_line_stops(line):
    core = RobotInterfaceCore(RobotInterfaceParams())
    run(core, 0.0, 0.5, fresh())
    run(core, 0.5, 1.0, fresh(), lambda t: lines(line))
    assert core.state == ArbitrationState.STOPPED
    assert core.asserted_sources & (1 << (4 + line))


@pytest.mark.parametrize("line", [1, 3, 5])
def test_digital_slow_line_slows(line):
    params = RobotInterfaceParams()
    core = RobotInterfaceCore(params)
    run(core, 0.0, 0.5, fresh())
    run(core, 0.5, 1.0, fresh(), lambda t: lines(line))
    assert not core.paused
    assert core.state == ArbitrationState.SLOW
    assert core.override == pytest.approx(params.di_slow_speed_limit / params.programmed_speed)
    assert abs(core.velocity) == pytest.approx(params.di_slow_speed_limit)
    assert list(core.lamps()) == [0, 1, 0]
    # Dropping the line returns to full speed and green without any resume.
    run(core, 1.0, 1.5, fresh(), lambda t: lines())
    assert core.override == 1.0
    assert abs(core.velocity) == pytest.approx(params.programmed_speed)
    assert list(core.lamps()) == [0, 0, 1]


def test_nan_digital_input_fails_safe():
    core = RobotInterfaceCore(RobotInterfaceParams())
    di = lines()
    di[2] = math.nan
    core.step(0.0, command(), di)
    assert core.paused


def test_stop_released_by_line_when_socket_masked():
    core = RobotInterfaceCore(RobotInterfaceParams(input_mask=1))
    run(core, 0.0, 0.5, lambda t: None, lambda t: lines(0))
    assert core.paused
    run(core, 0.5, 0.6, lambda t: None, lambda t: lines())
    assert core.paused  # the stop holds for stop_hold after the line clears
    run(core, 0.6, 0.75, lambda t: None, lambda t: lines())
    assert not core.paused


# ---------------------------------------------------------------------------------- masking
def test_masking_socket_ignores_it_and_warns_once(caplog):
    with caplog.at_level(logging.WARNING, logger="systems.robot_interface_core"):
        core = RobotInterfaceCore(RobotInterfaceParams(input_mask=1))
        run(core, 0.0, 1.0, fresh(C.STOP, sequence=1))
        run(core, 1.0, 1.2, lambda t: command(C.STOP, sequence=2, stamp=-5.0))
    assert not core.paused
    assert core.asserted_sources == 0
    assert abs(core.velocity) == pytest.approx(0.5)
    warnings = [r for r in caplog.records if "masked" in r.getMessage()]
    assert len(warnings) == 1


def test_unmasked_socket_does_not_warn(caplog):
    with caplog.at_level(logging.WARNING, logger="systems.robot_interface_core"):
        RobotInterfaceCore(RobotInterfaceParams(input_mask=0b1111110))
    assert not caplog.records


@pytest.mark.parametrize("line", range(NUM_DIGITAL_INPUTS))
def test_masking_each_line_ignores_only_it(line):
    params = RobotInterfaceParams(input_mask=digital_input_mask_bit(line))
    core = RobotInterfaceCore(params)
    run(core, 0.0, 1.0, fresh(), lambda t: lines(line))
    assert not core.paused and core.state == ArbitrationState.RUN
    assert core.override == 1.0
    assert core.asserted_sources == 0
    # Another line of the same kind still works.
    other = (line + 2) % NUM_DIGITAL_INPUTS
    run(core, 1.0, 1.5, fresh(), lambda t: lines(line, other))
    expected = ArbitrationState.STOPPED if line % 2 == 0 else ArbitrationState.SLOW
    assert core.state == expected


# ------------------------------------------------------------------------------- precedence
@pytest.mark.parametrize(
    ("cmd", "di", "expected", "override"),
    [
        (command(C.RESUME), lines(), ArbitrationState.RUN, 1.0),
        (command(C.SLOW, speed_limit=0.4), lines(), ArbitrationState.SLOW, 0.8),
        (command(C.SLOW, speed_limit=0.4), lines(1), ArbitrationState.SLOW, 0.5),
        (command(C.SLOW, speed_limit=0.1), lines(3), ArbitrationState.SLOW, 0.2),
        (command(C.SLOW, speed_limit=0.4, sequence=2), lines(0), ArbitrationState.RESPONDING, 0.8),
        (command(C.STOP, sequence=2), lines(5), ArbitrationState.RESPONDING, 0.5),
        (command(C.RESUME, sequence=2), lines(1, 4), ArbitrationState.RESPONDING, 0.5),
    ],
)
def test_precedence_stop_over_slow_over_run(cmd, di, expected, override):
    core = RobotInterfaceCore(RobotInterfaceParams(command_deadman=0.0))
    # Release the start-up stop first, then present the case at the next poll.
    core.step(0.0, command(C.RESUME, sequence=1), lines())
    core.step(0.012, cmd, di)
    assert core.state == expected
    assert core.override == pytest.approx(override)
    lamp = {ArbitrationState.RUN: [0, 0, 1], ArbitrationState.SLOW: [0, 1, 0]}.get(
        expected, [1, 0, 0]
    )
    assert list(core.lamps()) == lamp


@pytest.mark.parametrize(("limit", "override"), [(0.2, 0.4), (0.5, 1.0), (0.8, 1.0), (0.0, 0.0)])
def test_override_is_limit_over_commanded_speed(limit, override):
    params = RobotInterfaceParams()
    core = RobotInterfaceCore(params)
    run(core, 0.0, 0.5, fresh())
    log = run(core, 0.5, 1.5, fresh(C.SLOW, speed_limit=limit))
    assert core.override == pytest.approx(override)
    assert core.state == ArbitrationState.SLOW
    assert abs(core.velocity) == pytest.approx(min(limit, params.programmed_speed))
    # The speed change slews at `acceleration`.
    assert np.abs(np.diff(log[:, 2])).max() <= params.acceleration * DT + 1e-12


# ------------------------------------------------------------------ params, budget, export
@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("rail_max", -2.0),
        ("start_position", 3.0),
        ("programmed_speed", 0.0),
        ("acceleration", -1.0),
        ("stop_deceleration", math.nan),
        ("respond_delay", -0.1),
        ("poll_period", 0.001),
        ("update_period", 0.0),
        ("command_deadman", -1.0),
        ("di_slow_speed_limit", -0.5),
        ("input_mask", 128),
        ("input_mask", 1.5),
        ("nominal_arm_positions", [0.0] * 5),
        ("nominal_arm_positions", [0.0] * 5 + [math.inf]),
    ],
)
def test_validate_names_the_field(field, value):
    params = dataclasses.replace(RobotInterfaceParams(), **{field: value})
    with pytest.raises(ValueError, match=field):
        params.validate()
    with pytest.raises(ValueError, match=field):
        RobotInterfaceCore(params)


def test_defaults_validate_and_load_from_yaml():
    RobotInterfaceParams().validate()
    params = yaml_load_typed(
        schema=RobotInterfaceParams,
        data="{programmed_speed: 2.0, input_mask: 3, nominal_arm_positions: [0, 1, 2, 3, 4, 5]}",
    )
    params.validate()
    assert params.programmed_speed == 2.0 and params.input_mask == 3
    assert params.nominal_arm_positions == [0.0, 1.0, 2.0, 3.0, 4.0, 5.0]


def test_timing_budget():
    params = RobotInterfaceParams()
    budget = timing_budget(params)
    assert budget["poll_period"] == params.poll_period
    assert budget["respond_delay"] == params.respond_delay
    assert budget["reaction_time"] == pytest.approx(0.112)
    assert budget["stop_time"] == pytest.approx(0.5 / 5.0)  # T_B = K_R / A (§9)
    assert budget["stop_distance"] == pytest.approx(0.5**2 / 10.0)
    assert timing_budget(params, speed=2.0)["stop_time"] == pytest.approx(0.4)


def test_export_import_round_trip_continues_identically():
    params = RobotInterfaceParams()
    a = RobotInterfaceCore(params)
    run(a, 0.0, 0.55, fresh(C.STOP, sequence=1))
    b = RobotInterfaceCore(params)
    b.import_state(a.export_state())
    np.testing.assert_array_equal(a.export_state(), b.export_state())
    log_a = run(a, 0.556, 2.0, fresh(C.RESUME, sequence=2))
    log_b = run(b, 0.556, 2.0, fresh(C.RESUME, sequence=2))
    np.testing.assert_array_equal(log_a, log_b)
    with pytest.raises(ValueError):
        b.import_state(np.zeros(3))


# ------------------------------------------------------------------------------ LeafSystem
def make_system(**kwargs):
    system = RobotInterface(RobotInterfaceParams(**kwargs))
    simulator = Simulator(system)
    context = simulator.get_mutable_context()
    return system, simulator, context


def test_leaf_system_ports():
    system, _, context = make_system(nominal_arm_positions=[0.1, 0.2, 0.3, 0.4, 0.5, 0.6])
    assert system.get_input_port(0).get_name() == "ssm_command"
    assert system.GetInputPort("ssm_command").size() == formats.COMMAND_SIZE
    assert system.GetInputPort("digital_inputs").size() == NUM_DIGITAL_INPUTS
    assert system.GetOutputPort("desired_state").size() == DESIRED_STATE_SIZE
    assert system.GetOutputPort("lamps").size() == 3
    assert system.GetOutputPort("status").size() == STATUS_SIZE
    assert not system.HasAnyDirectFeedthrough()
    x = system.GetOutputPort("desired_state").Eval(context)
    np.testing.assert_array_equal(x[:7], [0.0, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6])
    np.testing.assert_array_equal(x[7:], np.zeros(7))
    # Paused from power-up until the first RESUME: red.
    np.testing.assert_array_equal(system.GetOutputPort("lamps").Eval(context), [1, 0, 0])
    status = system.GetOutputPort("status").Eval(context)
    assert status[STATUS["override"]] == 1.0 and status[STATUS["stop_issue_time"]] == -math.inf
    assert status[STATUS["paused"]] == 1.0


def test_leaf_system_reproduces_core_profile():
    params = RobotInterfaceParams(
        command_deadman=0.0, nominal_arm_positions=[0.0, -0.5, 0.5, 0.0, 1.0, 0.0]
    )
    system, simulator, context = make_system(
        **{f.name: getattr(params, f.name) for f in dataclasses.fields(params)}
    )
    port = system.GetInputPort("ssm_command")
    core = RobotInterfaceCore(params)
    schedule = [
        (0.0, command(C.RESUME, sequence=1)),
        (1.003, command(C.STOP, sequence=2)),
        (1.8, command(C.RESUME, sequence=2)),
        (2.2, command(C.RESUME, sequence=3)),
        (3.0, command(C.SLOW, speed_limit=0.2, sequence=4)),
    ]

    def cmd_of_t(t):
        return [c for start, c in schedule if t >= start - 1e-12][-1]

    expected = run(core, 0.0, 4.0, cmd_of_t)
    simulator.Initialize()
    outputs = []
    for t, *_ in expected:
        # The command changes between ticks, as a real controller's would.
        port.FixValue(context, cmd_of_t(t))
        simulator.AdvanceTo(t + DT / 2)  # just after the tick at t
        outputs.append(
            (
                system.GetOutputPort("status").Eval(context).copy(),
                system.GetOutputPort("desired_state").Eval(context).copy(),
                system.GetOutputPort("lamps").Eval(context).copy(),
            )
        )
    status = np.array([o[0] for o in outputs])
    desired = np.array([o[1] for o in outputs])
    np.testing.assert_allclose(status[:, STATUS["rail_position"]], expected[:, 1], atol=1e-12)
    np.testing.assert_allclose(status[:, STATUS["rail_velocity"]], expected[:, 2], atol=1e-12)
    np.testing.assert_array_equal(status[:, STATUS["arbitration_state"]], expected[:, 3])
    np.testing.assert_allclose(desired[:, 0], expected[:, 1], atol=1e-12)
    np.testing.assert_allclose(desired[:, 7], expected[:, 2], atol=1e-12)
    np.testing.assert_array_equal(
        desired[:, 1:7], np.tile(params.nominal_arm_positions, (len(desired), 1))
    )
    assert np.all(desired[:, 8:] == 0.0)
    # The profile holds a stop, a rejected resume, a release and a slow.
    states = set(expected[:, 3].astype(int))
    assert states == {0, 1, 2, 3, 4}
    paused = status[:, STATUS["paused"]] > 0.5
    lamps = np.array([o[2] for o in outputs])
    np.testing.assert_array_equal(lamps[:, 0] > 0.5, paused)
    issue = status[paused, STATUS["stop_issue_time"]]
    assert np.all(issue == pytest.approx(1.008))
    assert np.all(np.isnan(status[~paused, STATUS["stop_issue_time"]]))
    assert status[-1, STATUS["override"]] == pytest.approx(0.4)
    assert status[-1, STATUS["asserted_sources_bitmask"]] == Source.SOCKET_SLOW


def test_leaf_system_digital_inputs_and_deadman():
    system, simulator, context = make_system()
    system.GetInputPort("ssm_command").FixValue(context, command(C.RESUME, sequence=1))
    # digital_inputs left unconnected: read as zero. The fixed stamp goes stale after 0.5 s.
    simulator.AdvanceTo(0.45)
    status = system.GetOutputPort("status").Eval(context)
    assert status[STATUS["paused"]] == 0.0 and status[STATUS["rail_velocity"]] > 0
    simulator.AdvanceTo(1.5)
    status = system.GetOutputPort("status").Eval(context)
    assert status[STATUS["paused"]] == 1.0
    assert status[STATUS["arbitration_state"]] == ArbitrationState.STOPPED
    assert int(status[STATUS["asserted_sources_bitmask"]]) & Source.SOCKET_STALE

    system, simulator, context = make_system(command_deadman=0.0)
    system.GetInputPort("ssm_command").FixValue(context, command(C.RESUME, sequence=1))
    system.GetInputPort("digital_inputs").FixValue(context, lines(3))
    simulator.AdvanceTo(1.0)
    np.testing.assert_array_equal(system.GetOutputPort("lamps").Eval(context), [0, 1, 0])
    status = system.GetOutputPort("status").Eval(context)
    assert abs(status[STATUS["rail_velocity"]]) == pytest.approx(0.25)


def test_leaf_system_requires_command_unless_masked():
    _, simulator, _ = make_system()
    with pytest.raises(RuntimeError, match="ssm_command"):
        simulator.AdvanceTo(0.01)
    system, simulator, context = make_system(input_mask=1)
    simulator.AdvanceTo(1.0)
    assert system.GetOutputPort("status").Eval(context)[STATUS["paused"]] == 0.0


def test_never_moves_before_first_resume():
    # Fail safe from power-up: with the socket stream saying STOP (the SSM
    # controller's start-up state), the rail stays put; the first RESUME releases it.
    core = RobotInterfaceCore(RobotInterfaceParams())
    for k in range(50):
        core.step(0.004 * k, command(C.STOP, sequence=k, stamp=0.004 * k), lines())
    assert core.paused and core.velocity == 0.0 and core.position == 0.0
    for k in range(50, 150):  # the release waits stop_hold after the last STOP
        core.step(0.004 * k, command(C.RESUME, sequence=k, stamp=0.004 * k), lines())
    assert not core.paused and core.velocity > 0.0


def test_all_zero_and_future_commands_never_release():
    # An all-zero vector (a delay line before any message) and a command stamped in the
    # future (it would never age past the deadman) are not commands.
    for bad in (np.zeros(formats.COMMAND_SIZE), command(C.RESUME, sequence=5, stamp=10.0)):
        core = RobotInterfaceCore(RobotInterfaceParams())
        for k in range(100):
            core.step(0.004 * k, bad, lines())
        assert core.paused and core.position == 0.0


def test_resume_speed_limit_caps_the_speed():
    # In static mode the SSM sends RESUME with the K_R it assumed; the robot keeps to it.
    core = RobotInterfaceCore(RobotInterfaceParams(programmed_speed=1.0))
    run(core, 0.0, 1.5, fresh(C.RESUME, speed_limit=0.4))
    assert core.override == pytest.approx(0.4)
    assert abs(core.velocity) == pytest.approx(0.4, abs=1e-9)


def test_resume_cap_holds_until_a_larger_cap_then_speeds_up_at_the_acceleration_limit():
    # The SSM's S covers the speed reachable under the cap each RESUME carries; the robot
    # keeps to the cap, and a larger cap is reached no faster than `acceleration`.
    params = RobotInterfaceParams(programmed_speed=2.0, rail_min=-5.0, rail_max=5.0)
    core = RobotInterfaceCore(params)
    run(core, 0.0, 2.0, fresh(C.RESUME, speed_limit=0.5, sequence=1))
    assert abs(core.velocity) == pytest.approx(0.5, abs=1e-9)
    log = run(core, 2.0, 3.5, fresh(C.RESUME, speed_limit=2.0, sequence=2))
    speeds = np.abs(log[:, 2])
    times = log[:, 0]
    assert np.all(np.diff(speeds) <= params.acceleration * np.diff(times) + 1e-9)
    assert speeds.max() <= 2.0 + 1e-9
    assert speeds[-1] == pytest.approx(2.0, abs=1e-9)


@pytest.mark.parametrize("cap", [-0.1, -math.inf])
def test_resume_with_a_negative_cap_is_invalid_and_stops(cap):
    core = RobotInterfaceCore(RobotInterfaceParams())
    run(core, 0.0, 1.0, fresh(C.RESUME, sequence=1))
    assert not core.paused
    run(core, 1.0, 1.1, fresh(C.RESUME, speed_limit=cap, sequence=2))
    assert core.paused
    assert core.asserted_sources & Source.SOCKET_INVALID


# --- Stop wins ---------------------------------------------------------------------------------


def _alternating(stop_every: int, resume_sequence_offset: float = 0.0):
    """A socket stream of STOPs from the SSM with RESUMEs slipped in between (a spoofer)."""

    def source(t):
        k = round(t / DT)
        if k % stop_every == 0:
            return command(C.STOP, 0.0, sequence=k, stamp=t)
        return command(C.RESUME, 0.5, sequence=k + resume_sequence_offset, stamp=t)

    return source


@pytest.mark.parametrize("offset", [0.0, 1e6, 2.0**62])
def test_a_resume_never_overrides_a_stop_that_is_still_fresh(offset):
    # A STOP every 40 ms (the SSM at its rate) and newer RESUMEs in between: the robot
    # stays stopped for the whole run, whatever sequence the RESUMEs claim.
    core = RobotInterfaceCore(RobotInterfaceParams())
    run(core, 0.0, 0.5, fresh(C.RESUME))
    assert not core.paused
    rows = run(core, 0.5, 3.0, _alternating(10, offset))
    after_stop = rows[rows[:, 0] > 0.5 + 0.2]
    assert core.paused and np.all(after_stop[:, 3] != 0.0)
    assert np.abs(rows[rows[:, 0] > 1.0, 2]).max() == 0.0  # at rest, and stays at rest


def test_the_release_waits_stop_hold_after_the_last_stop():
    params = RobotInterfaceParams(stop_hold=0.2)
    core = RobotInterfaceCore(params)
    run(core, 0.0, 0.5, fresh(C.RESUME, sequence=1))
    run(core, 0.5, 1.0, fresh(C.STOP, sequence=2))
    assert core.paused
    rows = run(core, 1.0, 1.6, fresh(C.RESUME, sequence=3))
    assert not core.paused
    # Still paused until stop_hold after the last STOP poll (just before t = 1.0 s).
    paused = rows[rows[:, 3] == rows[0, 3], 0]
    assert paused.max() >= 1.0 + params.stop_hold - params.poll_period - DT


def test_stop_hold_zero_releases_on_the_first_newer_resume():
    core = RobotInterfaceCore(RobotInterfaceParams(stop_hold=0.0))
    run(core, 0.0, 0.5, fresh(C.RESUME, sequence=1))
    run(core, 0.5, 1.0, fresh(C.STOP, sequence=2))
    run(core, 1.0, 1.0 + 2 * RobotInterfaceParams().poll_period, fresh(C.RESUME, sequence=3))
    assert not core.paused
