"""Tests of systems/ssm_controller.py: eq. (1), ISO/TS 15066, the latch, faults, App. D."""

import dataclasses
import logging
import math

import numpy as np
from pydrake.common.yaml import yaml_load_typed
from pydrake.systems.analysis import Simulator
import pytest

from systems import formats
from systems.formats import Command, StopReason
from systems.occlusion import (
    DYNAMIC,
    STATIC,
    occlusion_regions_size,
    pack_occlusion_regions,
    points_in_polygon,
)
from systems.ssm_controller import (
    SENTINEL,
    VIRTUAL_DYNAMIC_ID,
    VIRTUAL_STATIC_ID,
    LatchState,
    OcclusionLayout,
    SsmController,
    SsmControllerCore,
    SsmControllerParams,
    brake_terms,
    circle_radii,
    contact_quantities,
    from_port,
    region_circle_distances,
    separation_distance,
    to_port,
)

PERIOD = 0.02
S_STATIC = 2.40  # §9 static parameters with C = C_H + C_R (the report prints 2.15 with C = 0.9)


def tracks(t, humans=(), K=3, healthy=True):
    """humans: iterable of (id, x, y, vx, vy)."""
    rows = np.zeros((len(humans), formats.NUM_TRACK_FIELDS))
    for row, (ident, x, y, vx, vy) in zip(rows, humans, strict=True):
        F = formats.TRACK
        row[[F["id"], F["x"], F["y"], F["vx"], F["vy"], F["radius"], F["stamp"]]] = (
            ident,
            x,
            y,
            vx,
            vy,
            0.2,
            t,
        )
    return formats.pack_tracks(t, healthy, rows, K)


def robot(t, circles=None, valid=True):
    """circles: (4, 5) [x, y, vx, vy, radius]; default all at the origin, at rest."""
    if circles is None:
        circles = np.zeros((4, 5))
        circles[:, 4] = 0.1
    return formats.pack_robot_circles(t, valid, circles)


def human_at(distance, ident=1.0):
    return (ident, distance, 0.0, 0.0, 0.0)


def run_until_released(core, t0=0.0, humans=(), K=3):
    """Steps the core from startup with a clear scene until it resumes; returns the time."""
    for k in range(1000):
        t = t0 + k * PERIOD
        decision = core.step(t, tracks(t, humans, K), robot(t))
        if decision.command != Command.STOP:
            return t
    raise AssertionError("never released")


# ---------------------------------------------------------------------------------------------
# Equations


def test_section9_static_oracle():
    params = SsmControllerParams()
    T_B, B = brake_terms(0.5, params)
    assert T_B == pytest.approx(0.1)
    assert B == pytest.approx(0.025)
    # The report's printed arithmetic: 2.0(0.41 + 0.1) + 0.5(0.41) + 0.025 + 0.9 = 2.15 m,
    # i.e. C = 0.9 m. Eq. (1) and the §5 radii use C = C_H + C_R, which adds C_R = 0.25 m.
    printed = dataclasses.replace(params, robot_margin_in_separation=False)
    assert separation_distance(2.0, 0.5, printed) == pytest.approx(2.15)
    printed_radii = circle_radii(2.0, 0.5, printed)
    assert printed_radii.robot_inner == pytest.approx(0.25)  # C_R still drawn and in contact
    assert printed_radii.robot_outer + printed_radii.human_outer == pytest.approx(2.15)
    assert separation_distance(2.0, 0.5, params) == pytest.approx(2.15 + 0.25)
    radii = circle_radii(2.0, 0.5, params)
    assert radii.robot_inner == pytest.approx(0.25)
    assert radii.robot_outer == pytest.approx(0.205 + 0.025 + 0.25)
    assert radii.human_inner == pytest.approx(0.9)
    assert radii.human_outer == pytest.approx(1.02 + 0.9)
    assert radii.robot_outer + radii.human_outer == pytest.approx(S_STATIC)
    assert radii.robot_inner + radii.human_inner == pytest.approx(1.15)  # contact threshold


def test_iso_ts_15066_oracle():
    params = SsmControllerParams(
        reaction_time=0.1,
        stopping_model="linear",
        stopping_time=0.31,
        human_margin=0.16,
        robot_margin=0.0,
        sensor_uncertainty=0.16,
        robot_uncertainty=0.00004,
    )
    assert separation_distance(1.6, 0.4, params) == pytest.approx(1.14004, abs=1e-12)
    T_B, S_s = brake_terms(0.4, params)
    assert T_B == pytest.approx(0.31)
    assert S_s == pytest.approx(0.124)
    radii = circle_radii(1.6, 0.4, params)
    assert radii.robot_outer + radii.human_outer == pytest.approx(1.14004)


def test_separation_distance_is_vectorised():
    params = SsmControllerParams()
    S = separation_distance(np.array([[0.0], [2.0]]), np.array([0.0, 0.5, 1.0]), params)
    assert S.shape == (2, 3)
    assert S[1, 1] == pytest.approx(S_STATIC)
    assert S[0, 0] == pytest.approx(1.15)
    assert S[1, 2] == pytest.approx(2.0 * 0.61 + 0.41 + 0.1 + 1.15)


def test_dynamic_programmed_brake_speed_matches_section9_equation():
    measured = SsmControllerParams(mode="dynamic")
    programmed = dataclasses.replace(measured, brake_speed="programmed")
    # K_H = K_R = 1 m/s. Measured brake: T_B = 0.2, B = 0.1. Programmed (0.5 m/s): 0.1, 0.025.
    assert separation_distance(1.0, 1.0, measured) == pytest.approx(0.61 + 0.41 + 0.1 + 1.15)
    assert separation_distance(1.0, 1.0, programmed) == pytest.approx(0.51 + 0.41 + 0.025 + 1.15)
    # Static mode ignores brake_speed.
    static = SsmControllerParams(brake_speed="programmed")
    assert separation_distance(1.0, 1.0, static) == pytest.approx(0.61 + 0.41 + 0.1 + 1.15)


def dynamic_margins(params, humans, circles):
    core = SsmControllerCore(params, 3)
    return core.step(0.0, tracks(0.0, humans), robot(0.0, circles))


def test_dynamic_mode_uses_reachable_speeds_per_circle():
    params = SsmControllerParams(mode="dynamic")
    circles = np.zeros((4, 5))
    circles[:, 0] = [0.0, 0.0, 0.0, 0.0]
    circles[0, 2:4] = [0.6, 0.8]  # tcp at 1 m/s
    circles[1, 2:4] = [0.3, 0.4]  # forearm at 0.5 m/s
    humans = [(5.0, 4.0, 0.0, 0.0, -1.0)]  # 1 m/s
    decision = dynamic_margins(params, humans, circles)
    S_tcp = 1.0 * 0.61 + 1.0 * 0.41 + 0.1 + 1.15
    S_forearm = 1.0 * 0.51 + 0.5 * 0.41 + 0.025 + 1.15
    # A circle at rest can reach the 0.5 m/s cap (robot_speed) within T_R + T_B at 2 m/s².
    S_still = 1.0 * 0.51 + 0.5 * 0.41 + 0.025 + 1.15
    np.testing.assert_allclose(decision.separations[0], [S_tcp, S_forearm, S_still, S_still])
    np.testing.assert_allclose(decision.margins[0], 4.0 - decision.separations[0])
    assert decision.limiting.circle == 0

    programmed = dataclasses.replace(params, brake_speed="programmed")
    decision = dynamic_margins(programmed, humans, circles)
    S_tcp = 1.0 * 0.51 + 1.0 * 0.41 + 0.025 + 1.15
    # Brake terms at the programmed 0.5 m/s, like the reachable speed of a circle at rest.
    S_still = S_forearm
    np.testing.assert_allclose(decision.separations[0], [S_tcp, S_forearm, S_still, S_still])


def test_dynamic_mode_human_speed_floor():
    params = SsmControllerParams(mode="dynamic", human_speed_floor=0.3)
    decision = dynamic_margins(params, [(1.0, 4.0, 0.0, 0.0, 0.0)], None)
    # The robot is at rest, and can reach 0.5 m/s within T_R + T_B.
    np.testing.assert_allclose(decision.separations[0], 0.3 * 0.51 + 0.23 + 1.15)
    decision = dynamic_margins(params, [(1.0, 4.0, 0.0, 1.2, 1.6)], None)
    np.testing.assert_allclose(decision.separations[0], 2.0 * 0.51 + 0.23 + 1.15)


def test_static_mode_ignores_measured_speeds():
    circles = np.zeros((4, 5))
    circles[:, 2] = 3.0
    decision = dynamic_margins(SsmControllerParams(), [(1.0, 4.0, 0.0, 5.0, 0.0)], circles)
    np.testing.assert_allclose(decision.separations[0], S_STATIC)


# ---------------------------------------------------------------------------------------------
# Appendix D


def test_contact_quantities_approaching_head_on():
    c = contact_quantities([2.0, 0.0], [-1.0, 0.0], [0.0, 0.0], [1.0, 0.0])
    assert c.closing_speed == pytest.approx(2.0)
    assert c.time_to_contact == pytest.approx(1.0)
    assert c.distance_to_contact == pytest.approx(2.0)
    np.testing.assert_allclose(c.robot_at_contact, [1.0, 0.0])


def test_contact_quantities_robot_approaching_still_human_obliquely():
    c = contact_quantities([3.0, 4.0], [0.0, 0.0], [0.0, 0.0], [0.6, 0.8])
    assert c.closing_speed == pytest.approx(1.0)
    assert c.time_to_contact == pytest.approx(5.0)
    assert c.distance_to_contact == pytest.approx(5.0)
    np.testing.assert_allclose(c.robot_at_contact, [3.0, 4.0])


@pytest.mark.parametrize(
    "v_h, expected_closing",
    [
        ([1.0, 0.0], -1.0),  # receding
        ([0.0, 0.0], 0.0),  # stationary
        ([0.0, 1.0], 0.0),
    ],  # tangential
)
def test_contact_quantities_no_contact(v_h, expected_closing):
    c = contact_quantities([2.0, 0.0], v_h, [0.0, 0.0], [0.0, 0.0])
    assert c.closing_speed == pytest.approx(expected_closing)
    assert math.isinf(c.time_to_contact) and c.time_to_contact > 0
    assert math.isinf(c.distance_to_contact)
    assert np.all(np.isnan(c.robot_at_contact))


def test_contact_quantities_coincident_and_broadcast():
    c = contact_quantities([1.0, 1.0], [0.0, 0.0], [1.0, 1.0], [1.0, 0.0])
    assert c.time_to_contact == 0.0
    np.testing.assert_allclose(c.robot_at_contact, [1.0, 1.0])
    p_h = np.array([[2.0, 0.0], [-2.0, 0.0]])[:, None, :]
    p_r = np.zeros((1, 4, 2))
    c = contact_quantities(p_h, [-1.0, 0.0], p_r, [0.0, 0.0])
    assert c.closing_speed.shape == (2, 4)
    assert c.robot_at_contact.shape == (2, 4, 2)
    np.testing.assert_allclose(c.closing_speed, [[1.0] * 4, [-1.0] * 4])


def test_contact_quantities_in_the_decision_and_port():
    circles = np.zeros((4, 5))
    circles[0, 2] = 1.0
    system = SsmController(SsmControllerParams(), 2)
    context = system.CreateDefaultContext()
    system.GetInputPort("tracked_objects").FixValue(
        context, tracks(0.0, [(1.0, 2.0, 0.0, -1.0, 0.0)], K=2)
    )
    system.GetInputPort("robot_circles").FixValue(context, robot(0.0, circles))
    context.SetDiscreteState(system.EvalUniquePeriodicDiscreteUpdate(context))
    contact = system.GetOutputPort("contact").Eval(context).reshape(2, 4, 5)
    np.testing.assert_allclose(contact[0, 0], [2.0, 1.0, 2.0, 1.0, 0.0])
    np.testing.assert_allclose(contact[0, 1], [1.0, 2.0, 2.0, 0.0, 0.0])
    np.testing.assert_array_equal(
        contact[1], np.tile([-SENTINEL, SENTINEL, SENTINEL, -SENTINEL, -SENTINEL], (4, 1))
    )
    assert np.all(np.isfinite(contact))


# ---------------------------------------------------------------------------------------------
# The latch


def test_startup_is_latched_and_empty_cell_resumes_after_dwell():
    core = SsmControllerCore(SsmControllerParams(), 3)
    assert core.latch.latched
    decision = core.step(0.0, None, None)
    assert (decision.command, decision.reason) == (Command.STOP, StopReason.STARTUP)
    assert decision.speed_limit == 0.0
    released = run_until_released(core, t0=0.1)
    assert released == pytest.approx(1.1)
    decision = core.step(released + PERIOD, tracks(released + PERIOD), robot(released + PERIOD))
    assert (decision.command, decision.reason) == (Command.RESUME, StopReason.NONE)
    assert decision.speed_limit == pytest.approx(0.5)  # static mode: the programmed speed
    assert decision.limiting.human_slot == -1
    assert np.all(np.isposinf(decision.margins))


def test_stop_latch_hysteresis_and_exact_dwell():
    params = SsmControllerParams()
    core = SsmControllerCore(params, 3)
    run_until_released(core, humans=[human_at(5.0)])

    def step(k, distance):
        t = 10.0 + k * PERIOD
        return core.step(t, tracks(t, [human_at(distance)]), robot(t))

    assert step(0, S_STATIC + 0.5).command == Command.RESUME
    assert step(1, S_STATIC + 0.01).command == Command.RESUME  # no hysteresis while running
    d = step(2, S_STATIC - 0.01)
    assert (d.command, d.reason) == (Command.STOP, StopReason.SEPARATION)
    assert d.margins[0, 0] == pytest.approx(-0.01)
    # Back above S but inside the hysteresis band: stays latched indefinitely.
    for k in range(3, 200):
        d = step(k, S_STATIC + 0.05)
        assert (d.command, d.reason) == (Command.STOP, StopReason.LATCHED)
    assert core.latch.latched and math.isnan(core.latch.clear_since)
    # Clear of the band from k = 200: released exactly resume_dwell (50 periods) later.
    dwell_steps = round(params.resume_dwell / PERIOD)
    for k in range(200, 200 + dwell_steps):
        d = step(k, S_STATIC + 0.2)
        assert (d.command, d.reason) == (Command.STOP, StopReason.LATCHED), k
    d = step(200 + dwell_steps, S_STATIC + 0.2)
    assert (d.command, d.reason) == (Command.RESUME, StopReason.NONE)


def test_dip_into_band_restarts_dwell():
    core = SsmControllerCore(SsmControllerParams(), 3)
    assert core.step(0.0, tracks(0.0, [human_at(2.0)]), robot(0.0)).command == Command.STOP

    def step(k, distance):
        t = k * PERIOD
        return core.step(t, tracks(t, [human_at(distance)]), robot(t))

    for k in range(1, 40):
        assert step(k, 3.0).reason == StopReason.LATCHED
    assert step(40, S_STATIC + 0.05).reason == StopReason.LATCHED  # in the band: restart
    for k in range(41, 91):
        assert step(k, 3.0).command == Command.STOP, k
    assert step(91, 3.0).command == Command.RESUME


@pytest.mark.parametrize(
    "fault",
    [
        "stale_tracks",
        "unhealthy",
        "stale_robot",
        "robot_invalid",
        "nan",
        "size",
        "count",
        "startup",
    ],
)
def test_faults_stop_and_latch(fault):
    core = SsmControllerCore(SsmControllerParams(), 3)
    t_run = run_until_released(core, humans=[human_at(5.0)])
    t = t_run + PERIOD
    good_tracks, good_robot = tracks(t, [human_at(5.0)]), robot(t)
    bad_tracks, bad_robot = good_tracks.copy(), good_robot.copy()
    expected = {
        "stale_tracks": StopReason.STALE_TRACKS,
        "unhealthy": StopReason.TRACKER_UNHEALTHY,
        "stale_robot": StopReason.STALE_ROBOT,
        "robot_invalid": StopReason.STALE_ROBOT,
        "nan": StopReason.INVALID_INPUT,
        "size": StopReason.INVALID_INPUT,
        "count": StopReason.INVALID_INPUT,
        "startup": StopReason.STARTUP,
    }[fault]
    if fault == "stale_tracks":
        bad_tracks = tracks(t - 0.26, [human_at(5.0)])
    elif fault == "unhealthy":
        bad_tracks = tracks(t, [human_at(5.0)], healthy=False)
    elif fault == "stale_robot":
        bad_robot = robot(t - 0.26)
    elif fault == "robot_invalid":
        bad_robot = robot(t, valid=False)
    elif fault == "nan":
        bad_tracks[3 + formats.TRACK["x"]] = np.nan
    elif fault == "size":
        bad_tracks = bad_tracks[:-1]
    elif fault == "count":
        bad_tracks[2] = 2
    elif fault == "startup":
        bad_robot = None
    d = core.step(t, bad_tracks, bad_robot)
    assert (d.command, d.reason, d.speed_limit) == (Command.STOP, expected, 0.0)
    # Once the fault clears the stop stays latched for the dwell.
    t += PERIOD
    d = core.step(t, tracks(t, [human_at(5.0)]), robot(t))
    assert (d.command, d.reason) == (Command.STOP, StopReason.LATCHED)
    assert run_until_released(core, t0=t, humans=[human_at(5.0)]) == pytest.approx(t + 1.0)


def test_timeouts_are_inclusive_and_fresh_data_is_not_stale():
    core = SsmControllerCore(SsmControllerParams(), 3)
    d = core.step(1.0, tracks(0.75), robot(0.75))
    assert d.reason == StopReason.LATCHED  # exactly at the limit: still fresh
    d = core.step(1.0, tracks(0.74), robot(1.0))
    assert d.reason == StopReason.STALE_TRACKS


def test_nan_in_unused_slot_and_covariance_is_tolerated_but_nan_flag_is_not():
    core = SsmControllerCore(SsmControllerParams(), 3)
    vector = tracks(0.0, [human_at(5.0)])
    body = vector[3:].reshape(3, formats.NUM_TRACK_FIELDS)
    body[0, formats.TRACK["var_x"]] = np.nan
    body[2, formats.TRACK["x"]] = np.nan  # an empty slot
    assert core.step(0.0, vector, robot(0.0)).reason == StopReason.LATCHED
    body[2, formats.TRACK["valid"]] = np.nan
    assert core.step(0.0, vector, robot(0.0)).reason == StopReason.INVALID_INPUT
    circles = np.zeros((4, 5))
    circles[3, 0] = np.inf
    assert core.step(0.0, tracks(0.0), robot(0.0, circles)).reason == StopReason.INVALID_INPUT
    assert core.step(math.nan, tracks(0.0), robot(0.0)).reason == StopReason.INVALID_INPUT


def test_slow_zone():
    core = SsmControllerCore(SsmControllerParams(slow_margin=0.5, slow_speed_limit=0.2), 3)
    # While latched a slow-zone reading is still a stop.
    d = core.step(0.0, tracks(0.0, [human_at(S_STATIC + 0.3)]), robot(0.0))
    assert (d.command, d.reason) == (Command.STOP, StopReason.LATCHED)
    run_until_released(core, t0=0.02, humans=[human_at(S_STATIC + 0.3)])
    d = core.step(2.0, tracks(2.0, [human_at(S_STATIC + 0.3)]), robot(2.0))
    assert (d.command, d.reason, d.speed_limit) == (Command.SLOW, StopReason.SLOW_ZONE, 0.2)
    d = core.step(2.02, tracks(2.02, [human_at(S_STATIC + 0.6)]), robot(2.02))
    assert (d.command, d.reason) == (Command.RESUME, StopReason.NONE)
    d = core.step(2.04, tracks(2.04, [human_at(S_STATIC - 0.1)]), robot(2.04))
    assert (d.command, d.reason) == (Command.STOP, StopReason.SEPARATION)


def test_slow_zone_disabled_by_default():
    core = SsmControllerCore(SsmControllerParams(), 3)
    run_until_released(core, humans=[human_at(S_STATIC + 0.15)])
    d = core.step(2.0, tracks(2.0, [human_at(S_STATIC + 0.01)]), robot(2.0))
    assert d.command == Command.RESUME


def test_limiting_pair_picks_minimum_margin():
    circles = np.zeros((4, 5))
    circles[:, 0] = [1.0, 0.5, 0.2, 0.0]
    humans = [(11.0, 6.0, 0.0, 0.0, 0.0), (22.0, 0.0, 4.0, 0.0, 0.0), (33.0, -3.5, 0.0, 0.0, 0.0)]
    core = SsmControllerCore(SsmControllerParams(), 3)
    d = core.step(0.0, tracks(0.0, humans), robot(0.0, circles))
    expected_D = np.linalg.norm(
        np.array([[6, 0], [0, 4], [-3.5, 0]])[:, None, :] - circles[None, :, :2], axis=-1
    )
    np.testing.assert_allclose(d.distances, expected_D)
    np.testing.assert_allclose(d.margins, expected_D - S_STATIC)
    assert (d.limiting.human_slot, d.limiting.circle, d.limiting.human_id) == (2, 3, 33.0)
    assert d.limiting.margin == pytest.approx(3.5 - S_STATIC)
    assert d.limiting.distance == pytest.approx(3.5)
    assert d.limiting.separation == pytest.approx(S_STATIC)
    assert d.limiting.margin == pytest.approx(d.margins.min())


def test_radii_in_the_decision():
    core = SsmControllerCore(SsmControllerParams(), 3)
    d = core.step(0.0, tracks(0.0, [human_at(5.0)]), robot(0.0))
    np.testing.assert_allclose(d.radii.robot_inner, 0.25)
    np.testing.assert_allclose(d.radii.robot_outer + d.radii.human_outer[0], S_STATIC)
    np.testing.assert_allclose(d.radii.human_outer[1:], 0.0)  # empty slots


def test_latch_state_round_trip_and_reset():
    core = SsmControllerCore(SsmControllerParams(), 1)
    run_until_released(core, K=1)
    assert not core.latch.latched
    state = core.to_state()
    assert np.all(np.isfinite(state))
    other = SsmControllerCore(SsmControllerParams(), 1)
    other.from_state(state)
    assert other.latch == core.latch
    core.reset()
    assert core.latch.latched
    d = core.step(5.0, tracks(5.0, K=1), robot(5.0))
    assert d.reason == StopReason.LATCHED
    assert LatchState.from_vector([0.0, 1.0, 2.5]) == LatchState(False, 2.5)
    assert LatchState.from_vector([np.nan, 0, 0]).latched  # unreadable memory latches


def test_internal_error_stops_and_logs(monkeypatch, caplog):
    core = SsmControllerCore(SsmControllerParams(), 3)
    run_until_released(core)

    def explode(*args):
        raise RuntimeError("boom")

    monkeypatch.setattr(core, "_geometry", explode)
    with caplog.at_level(logging.ERROR, logger="systems.ssm_controller"):
        d = core.step(3.0, tracks(3.0, [human_at(5.0)]), robot(3.0))
        for k in range(10):
            core.step(3.0 + k * PERIOD, tracks(3.0, [human_at(5.0)]), robot(3.0))
    assert (d.command, d.reason) == (Command.STOP, StopReason.INTERNAL_ERROR)
    assert core.latch.latched
    assert 1 <= len(caplog.records) < 11  # rate limited
    assert "boom" in caplog.text


# ---------------------------------------------------------------------------------------------
# Parameters


@pytest.mark.parametrize(
    "field, value",
    [
        ("mode", "fast"),
        ("stopping_model", "teleport"),
        ("brake_speed", "guessed"),
        ("reaction_time", -0.1),
        ("deceleration", 0.0),
        ("deceleration", -5.0),
        ("human_speed", 0.0),
        ("human_speed", math.nan),
        ("robot_speed", -0.5),
        ("human_margin", -0.9),
        ("robot_margin", -0.1),
        ("sensor_uncertainty", -0.01),
        ("robot_uncertainty", math.inf),
        ("human_speed_floor", -1.0),
        ("resume_hysteresis", -0.1),
        ("resume_dwell", -1.0),
        ("slow_margin", -0.1),
        ("slow_speed_limit", -0.1),
        ("period", 0.0),
        ("track_timeout", 0.0),
        ("robot_timeout", -1.0),
        ("stopping_time", -1.0),
    ],
)
def test_validate_names_the_bad_field(field, value):
    params = dataclasses.replace(SsmControllerParams(), **{field: value})
    with pytest.raises(ValueError, match=field):
        params.validate()
    with pytest.raises(ValueError, match=field):
        SsmController(params, 2)


def test_validate_linear_model_needs_stopping_time():
    with pytest.raises(ValueError, match="stopping_time"):
        SsmControllerParams(stopping_model="linear").validate()
    SsmControllerParams(stopping_model="linear", stopping_time=0.3).validate()
    assert SsmControllerParams().validate() == SsmControllerParams()


def test_params_load_from_yaml():
    params = yaml_load_typed(
        schema=SsmControllerParams,
        data="mode: dynamic\nhuman_speed: 1.6\nbrake_speed: programmed\nresume_dwell: 0.5\n",
        defaults=SsmControllerParams(),
    )
    assert params.mode == "dynamic" and params.brake_speed == "programmed"
    assert params.human_speed == 1.6 and params.resume_dwell == 0.5
    assert params.deceleration == 5.0
    params.validate()


# ---------------------------------------------------------------------------------------------
# The LeafSystem


@pytest.mark.parametrize("K", [1, 5, 20])
def test_system_ports(K):
    system = SsmController(SsmControllerParams(), K)
    assert system.GetInputPort("tracked_objects").size() == formats.tracks_size(K)
    assert system.GetInputPort("robot_circles").size() == formats.ROBOT_CIRCLES_SIZE
    sizes = {
        name: system.GetOutputPort(name).size()
        for name in ("command", "margins", "limiting_pair", "radii", "contact")
    }
    assert sizes == {
        "command": formats.COMMAND_SIZE,
        "margins": 4 * K,
        "limiting_pair": 6,
        "radii": 8 + 2 * K,
        "contact": 20 * K,
    }
    assert not system.HasAnyDirectFeedthrough()
    context = system.CreateDefaultContext()
    command = system.GetOutputPort("command").Eval(context)
    assert command[formats.COMMAND["command"]] == Command.STOP
    assert command[formats.COMMAND["reason"]] == StopReason.STARTUP
    # Unconnected inputs read as "no data yet".
    context.SetDiscreteState(system.EvalUniquePeriodicDiscreteUpdate(context))
    command = system.GetOutputPort("command").Eval(context)
    assert command[formats.COMMAND["reason"]] == StopReason.STARTUP
    assert command[formats.COMMAND["sequence"]] == 1
    # A full cell is evaluated.
    humans = [(float(i), 3.0 + i, -1.0, 0.1, 0.0) for i in range(K)]
    system.GetInputPort("tracked_objects").FixValue(context, tracks(0.0, humans, K))
    system.GetInputPort("robot_circles").FixValue(context, robot(0.0))
    context.SetDiscreteState(system.EvalUniquePeriodicDiscreteUpdate(context))
    margins = system.GetOutputPort("margins").Eval(context).reshape(K, 4)
    np.testing.assert_allclose(margins[:, 0], np.hypot(3.0 + np.arange(K), 1.0) - S_STATIC)


def test_system_latch_hysteresis_and_dwell_through_discrete_updates():
    params = SsmControllerParams()
    system = SsmController(params, 2)
    context = system.CreateDefaultContext()
    track_port = system.GetInputPort("tracked_objects")
    robot_port = system.GetInputPort("robot_circles")

    def step(k, distance):
        t = k * PERIOD
        context.SetTime(t)
        track_port.FixValue(context, tracks(t, [human_at(distance)], K=2))
        robot_port.FixValue(context, robot(t))
        context.SetDiscreteState(system.EvalUniquePeriodicDiscreteUpdate(context))
        command = system.GetOutputPort("command").Eval(context)
        assert command[formats.COMMAND["sequence"]] == k + 1
        assert command[formats.COMMAND["stamp"]] == pytest.approx(t)
        return Command(command[0]), StopReason(command[formats.COMMAND["reason"]])

    for k in range(50):
        assert step(k, 5.0) == (Command.STOP, StopReason.LATCHED), k
    assert step(50, 5.0) == (Command.RESUME, StopReason.NONE)
    assert not system.get_latch_state(context).latched
    assert step(51, S_STATIC - 0.05) == (Command.STOP, StopReason.SEPARATION)
    limiting = system.GetOutputPort("limiting_pair").Eval(context)
    np.testing.assert_allclose(limiting, [0, 0, S_STATIC - 0.05, S_STATIC, -0.05, 1.0])
    margins = system.GetOutputPort("margins").Eval(context)
    np.testing.assert_allclose(margins[4:], SENTINEL)  # empty slot
    np.testing.assert_allclose(from_port(margins)[:4], -0.05)
    for k in range(52, 100):
        assert step(k, S_STATIC + 0.05) == (Command.STOP, StopReason.LATCHED)
    for k in range(100, 150):
        assert step(k, S_STATIC + 0.5) == (Command.STOP, StopReason.LATCHED)
    assert step(150, S_STATIC + 0.5) == (Command.RESUME, StopReason.NONE)
    radii = system.GetOutputPort("radii").Eval(context)
    np.testing.assert_allclose(radii[:4], 0.25)
    np.testing.assert_allclose(radii[4:8] + radii[10], S_STATIC)
    np.testing.assert_allclose(radii[[8, 9, 11]], [0.9, 0.0, 0.0])


def test_system_latch_lives_in_the_context():
    system = SsmController(SsmControllerParams(resume_dwell=0.0), 1)
    released = system.CreateDefaultContext()
    fresh = system.CreateDefaultContext()
    for context in (released, fresh):
        system.GetInputPort("tracked_objects").FixValue(context, tracks(0.0, K=1))
        system.GetInputPort("robot_circles").FixValue(context, robot(0.0))
    released.SetDiscreteState(system.EvalUniquePeriodicDiscreteUpdate(released))
    assert system.GetOutputPort("command").Eval(released)[0] == Command.RESUME
    assert system.get_latch_state(fresh).latched
    assert system.GetOutputPort("command").Eval(fresh)[0] == Command.STOP


def test_simulator_fixed_inputs_go_stale_and_stop():
    system = SsmController(SsmControllerParams(), 2)
    simulator = Simulator(system)
    context = simulator.get_mutable_context()
    system.GetInputPort("tracked_objects").FixValue(context, tracks(0.0, [human_at(5.0)], K=2))
    system.GetInputPort("robot_circles").FixValue(context, robot(0.0))
    simulator.AdvanceTo(0.2)
    command = system.GetOutputPort("command").Eval(context)
    assert command[formats.COMMAND["reason"]] == StopReason.LATCHED
    simulator.AdvanceTo(0.5)
    command = system.GetOutputPort("command").Eval(context)
    assert command[0] == Command.STOP
    assert command[formats.COMMAND["reason"]] == StopReason.STALE_TRACKS


def test_simulator_resumes_after_dwell():
    params = SsmControllerParams(track_timeout=100.0, robot_timeout=100.0)
    system = SsmController(params, 2)
    simulator = Simulator(system)
    context = simulator.get_mutable_context()
    system.GetInputPort("tracked_objects").FixValue(context, tracks(0.0, [human_at(5.0)], K=2))
    system.GetInputPort("robot_circles").FixValue(context, robot(0.0))
    simulator.AdvanceTo(0.9)
    assert system.GetOutputPort("command").Eval(context)[0] == Command.STOP
    simulator.AdvanceTo(1.5)
    command = system.GetOutputPort("command").Eval(context)
    assert command[0] == Command.RESUME
    stamp = command[formats.COMMAND["stamp"]]
    assert 1.45 < stamp <= 1.5 + 1e-9
    assert command[formats.COMMAND["sequence"]] == round(stamp / PERIOD) + 1


def test_system_internal_error_stops_and_logs(monkeypatch, caplog):
    system = SsmController(SsmControllerParams(resume_dwell=0.0), 1)
    context = system.CreateDefaultContext()
    system.GetInputPort("tracked_objects").FixValue(context, tracks(0.0, K=1))
    system.GetInputPort("robot_circles").FixValue(context, robot(0.0))
    context.SetDiscreteState(system.EvalUniquePeriodicDiscreteUpdate(context))
    assert system.GetOutputPort("command").Eval(context)[0] == Command.RESUME

    def explode(*args):
        raise RuntimeError("kaput")

    monkeypatch.setattr(system._core, "evaluate", explode)  # escapes the core
    with caplog.at_level(logging.ERROR, logger="systems.ssm_controller"):
        context.SetDiscreteState(system.EvalUniquePeriodicDiscreteUpdate(context))
    command = system.GetOutputPort("command").Eval(context)
    assert command[0] == Command.STOP
    assert command[formats.COMMAND["reason"]] == StopReason.INTERNAL_ERROR
    assert system.get_latch_state(context).latched
    assert "kaput" in caplog.text


def test_port_sentinel_helpers():
    values = np.array([1.0, np.inf, -np.inf, np.nan])
    np.testing.assert_array_equal(to_port(values), [1.0, SENTINEL, -SENTINEL, -SENTINEL])
    back = from_port(to_port(values))
    assert back[0] == 1.0 and np.isposinf(back[1]) and np.isnan(back[2]) and np.isnan(back[3])


# ---------------------------------------------------------------------------------------------
# Occlusion-aware SSM: occluded regions as virtual humans

R_SLOTS, V_SLOTS = 4, 8
S_PRINTED = 2.15  # static §9 S with C = C_H (robot_margin_in_separation off)


def square(cx, cy, half):
    return np.array(
        [
            [cx - half, cy - half],
            [cx + half, cy - half],
            [cx + half, cy + half],
            [cx - half, cy + half],
        ]
    )


def occlusion(t, regions=(), valid=True):
    """regions: iterable of (kind, polygon)."""
    return pack_occlusion_regions(t, valid, list(regions), R_SLOTS, V_SLOTS)


def occlusion_core(**overrides):
    return SsmControllerCore(SsmControllerParams(**overrides), 3, (R_SLOTS, V_SLOTS))


def released_occlusion_core(**overrides):
    core = occlusion_core(**overrides)
    for k in range(1000):
        t = k * PERIOD
        if core.step(t, tracks(t), robot(t), occlusion(t)).command != Command.STOP:
            return core, t
    raise AssertionError("never released")


def test_static_region_is_a_virtual_human_at_its_nearest_point():
    core, t = released_occlusion_core()
    # A static region whose nearest point is 3.0 m from every circle (all at the origin).
    region = (STATIC, square(3.5, 0.0, 0.5))
    d = core.step(t, tracks(t), robot(t), occlusion(t, [region]))
    assert d.command == Command.RESUME
    np.testing.assert_allclose(d.occlusion_margins[0], 3.0 - S_STATIC)
    np.testing.assert_allclose(d.occlusion_margins[1:], np.inf)
    assert d.limiting.human_slot == 3 + 0 and d.limiting.human_id == VIRTUAL_STATIC_ID
    assert d.limiting.distance == pytest.approx(3.0)
    assert d.limiting.separation == pytest.approx(S_STATIC)
    # Closer than S: STOP with reason OCCLUSION, limiting pair = the virtual human.
    region = (STATIC, square(2.3, 0.0, 0.5))
    d = core.step(
        t + PERIOD, tracks(t + PERIOD), robot(t + PERIOD), occlusion(t + PERIOD, [region])
    )
    assert (d.command, d.reason, d.speed_limit) == (Command.STOP, StopReason.OCCLUSION, 0.0)
    np.testing.assert_allclose(d.occlusion_margins[0], 1.8 - S_STATIC)
    assert d.limiting.margin == pytest.approx(1.8 - S_STATIC)


def test_circle_centre_inside_a_region_is_at_distance_zero():
    circles = np.zeros((4, 5))
    circles[:, 0] = [0.0, 1.0, 2.0, 10.0]
    core = occlusion_core()
    region = (DYNAMIC, np.array([[-1.0, -1.0], [1.5, -1.0], [1.5, 1.0], [-1.0, 1.0]]))
    d = core.step(0.0, tracks(0.0), robot(0.0, circles), occlusion(0.0, [region]))
    np.testing.assert_allclose(d.occlusion.distances[0], [0.0, 0.0, 0.5, 8.5])
    assert d.reason == StopReason.OCCLUSION
    assert d.limiting.human_id == VIRTUAL_DYNAMIC_ID


def test_virtual_human_separation_uses_the_static_human_speed_and_the_mode_robot_speed():
    circles = np.zeros((4, 5))
    circles[0, 2] = 1.0  # tcp at 1 m/s, the rest at rest
    params = SsmControllerParams(mode="dynamic")
    core = SsmControllerCore(params, 3, (R_SLOTS, V_SLOTS))
    # A real human at rest 10 m away: its S uses its measured (zero) speed.
    d = core.step(
        0.0,
        tracks(0.0, [human_at(10.0)]),
        robot(0.0, circles),
        occlusion(0.0, [(STATIC, square(6.0, 0.0, 1.0))]),
    )
    # Circles at rest can reach the 0.5 m/s cap within T_R + T_B; the tcp is already faster.
    expected = separation_distance(params.human_speed, np.array([1.0, 0.5, 0.5, 0.5]), params)
    np.testing.assert_allclose(d.occlusion.separations, expected)
    np.testing.assert_allclose(d.occlusion_margins[0], 5.0 - expected)
    np.testing.assert_allclose(d.separations[0, 1], 0.0 * 0.51 + 0.5 * 0.41 + 0.025 + 1.15)


def test_separation_wins_over_occlusion_and_both_hold_the_latch():
    core, t = released_occlusion_core()
    near_region = [(STATIC, square(2.0, 0.0, 0.2))]  # 1.8 m: violated
    d = core.step(t, tracks(t, [human_at(1.0)]), robot(t), occlusion(t, near_region))
    assert d.reason == StopReason.SEPARATION
    assert d.limiting.human_slot == 0  # the real pair, the cause of the stop
    # Human gone, region still in reach: the stop is now an occlusion stop.
    t += PERIOD
    d = core.step(t, tracks(t), robot(t), occlusion(t, near_region))
    assert (d.command, d.reason) == (Command.STOP, StopReason.OCCLUSION)
    # Region just clear but inside the hysteresis band: latched indefinitely.
    band = [(STATIC, square(S_STATIC + 0.05 + 0.2, 0.0, 0.2))]
    for _ in range(100):
        t += PERIOD
        d = core.step(t, tracks(t), robot(t), occlusion(t, band))
        assert (d.command, d.reason) == (Command.STOP, StopReason.LATCHED)
    clear = [(STATIC, square(S_STATIC + 0.2 + 0.2, 0.0, 0.2))]
    for _ in range(50):
        t += PERIOD
        assert core.step(t, tracks(t), robot(t), occlusion(t, clear)).reason == StopReason.LATCHED
    t += PERIOD
    assert core.step(t, tracks(t), robot(t), occlusion(t, clear)).command == Command.RESUME


def person_tracks(t, radius=0.36):
    """One tracked person, id 7, at (1.5, 0), with the tracker's two-leg radius."""
    vector = tracks(t, [(7.0, 1.5, 0.0, 0.0, 0.0)])
    vector[len(formats.TRACK_HEADER) + formats.TRACK["radius"]] = radius
    return vector


def test_a_persons_own_leg_gap_is_not_a_second_person():
    # A tracked person at (1.5, 0) with radius 0.36: the dynamic region between their legs
    # lies within radius + owner margin of the centre, so it is theirs.
    gap = (DYNAMIC, np.array([[1.40, -0.05], [1.60, -0.05], [1.60, 0.30], [1.40, 0.30]]))
    core = occlusion_core(human_margin=0.1, robot_margin=0.0)  # S = 1.02 + 0.23 + 0.1
    d = core.step(0.0, person_tracks(0.0), robot(0.0), occlusion(0.0, [gap]))
    assert d.occlusion.owner[0] == 7.0
    np.testing.assert_allclose(d.occlusion_margins[0], np.inf)
    assert d.reason == StopReason.LATCHED  # the start-up latch, nothing violated
    # A hidden second person: the region reaches outside the first person's circle (here
    # towards the robot), so it counts, at its nearest point.
    shadow = (DYNAMIC, np.array([[1.0, -0.05], [1.6, -0.05], [1.6, 0.30], [1.0, 0.30]]))
    d = core.step(0.0, person_tracks(0.0), robot(0.0), occlusion(0.0, [shadow]))
    assert d.occlusion.owner[0] == -1
    assert d.reason == StopReason.OCCLUSION
    np.testing.assert_allclose(d.occlusion_margins[0], 1.0 - 1.35)
    np.testing.assert_allclose(d.margins[0], 1.5 - 1.35)  # the real person is clear
    # Without the owner margin a leg gap reaching 0.40 m from the centre is not inside the
    # 0.36 m circle: it counts (margin finite); with the default 0.06 m it is owned.
    strict = occlusion_core(human_margin=0.1, robot_margin=0.0, occlusion_owner_margin=0.0)
    wide_gap = (DYNAMIC, np.array([[1.40, -0.05], [1.60, -0.05], [1.60, 0.385], [1.40, 0.385]]))
    d = strict.step(0.0, person_tracks(0.0), robot(0.0), occlusion(0.0, [wide_gap]))
    assert d.occlusion.owner[0] == -1
    np.testing.assert_allclose(d.occlusion_margins[0], 1.40 - 1.35)
    d = core.step(0.0, person_tracks(0.0), robot(0.0), occlusion(0.0, [wide_gap]))
    assert d.occlusion.owner[0] == 7.0
    # A one-leg (0.66 m) or coasting track's grown radius owns no more than a two-leg
    # person's: otherwise a lost person's own track would hide the shadow they walk in.
    for radius in (0.66, 2.66):
        d = strict.step(
            0.0, person_tracks(0.0, radius=radius), robot(0.0), occlusion(0.0, [wide_gap])
        )
        assert d.occlusion.owner[0] == -1
        d = core.step(0.0, person_tracks(0.0, radius=radius), robot(0.0), occlusion(0.0, [shadow]))
        assert d.reason == StopReason.OCCLUSION
    # Static regions belong to nobody, even inside a person's circle.
    d = core.step(0.0, person_tracks(0.0), robot(0.0), occlusion(0.0, [(STATIC, gap[1])]))
    assert d.occlusion.owner[0] == -1
    np.testing.assert_allclose(d.occlusion_margins[0], 1.40 - 1.35)


def test_occlusion_input_faults():
    core, t = released_occlusion_core()
    region = [(DYNAMIC, square(6.0, 0.0, 0.5))]
    good = occlusion(t, region)
    cases = {
        "stale": (occlusion(t - 0.26, region), StopReason.STALE_TRACKS),
        "none": (None, StopReason.STARTUP),
        "zeros": (np.zeros_like(good), StopReason.STARTUP),
        "size": (good[:-1], StopReason.INVALID_INPUT),
        "nan": (np.where(np.arange(good.size) == 7, np.nan, good), StopReason.INVALID_INPUT),
        "count": (np.where(np.arange(good.size) == 2, 2.0, good), StopReason.INVALID_INPUT),
        "kind": (np.where(np.arange(good.size) == 4, 5.0, good), StopReason.INVALID_INPUT),
        "vertices": (
            np.where(np.arange(good.size) == 5, V_SLOTS + 1.0, good),
            StopReason.INVALID_INPUT,
        ),
        "untrusted_and_empty": (occlusion(t, [], valid=False), StopReason.OCCLUSION),
    }
    for name, (vector, reason) in cases.items():
        latch = core.latch
        d, _ = core.evaluate(t, tracks(t), robot(t), latch, vector)
        assert (d.command, d.reason) == (Command.STOP, reason), name
        assert np.all(np.isnan(d.occlusion_margins)), name
    # Exactly at the timeout: still fresh.
    d, _ = core.evaluate(t, tracks(t), robot(t), core.latch, occlusion(t - 0.25, region))
    assert d.command == Command.RESUME
    # The detector's fallback (valid = 0) still counts its regions: far away, the robot runs;
    # in reach, it stops for occlusion.
    d, _ = core.evaluate(t, tracks(t), robot(t), core.latch, occlusion(t, region, valid=False))
    assert d.command == Command.RESUME
    near = [(DYNAMIC, square(1.0, 0.0, 0.5))]
    d, _ = core.evaluate(t, tracks(t), robot(t), core.latch, occlusion(t, near, valid=False))
    assert d.reason == StopReason.OCCLUSION


def test_occlusion_unaware_ignores_the_input():
    core = occlusion_core(occlusion_aware=False)
    run = [(STATIC, square(0.0, 0.0, 1.0))]  # the whole robot inside a blind spot
    for k in range(60):
        t = k * PERIOD
        stale = occlusion(t - 10.0, run)
        d = core.step(t, tracks(t), robot(t), stale)
    assert d.command == Command.RESUME
    np.testing.assert_allclose(d.occlusion_margins, np.inf)
    aware = occlusion_core()
    assert (
        aware.step(0.0, tracks(0.0), robot(0.0), occlusion(0.0, run)).reason == StopReason.OCCLUSION
    )


def test_region_distances_match_a_brute_force_reference():
    rng = np.random.default_rng(4)
    polygons = np.zeros((5, 12, 2))
    counts = np.array([12, 3, 7, 0, 2])
    for r, n in enumerate(counts):
        angles = np.sort(rng.uniform(0, 2 * np.pi, n))
        radii = rng.uniform(0.3, 1.5, n)
        polygons[r, :n] = rng.uniform(-2, 2, 2) + np.column_stack(
            [radii * np.cos(angles), radii * np.sin(angles)]
        )  # star-shaped, counter-clockwise
    points = rng.uniform(-4, 4, (40, 2))
    got = region_circle_distances(polygons, counts, points)
    for r, n in enumerate(counts):
        for m, q in enumerate(points):
            if n == 0:
                assert np.isinf(got[r, m])
                continue
            ring = polygons[r, :n]
            a, b = ring, np.roll(ring, -1, axis=0)
            ab = b - a
            s = np.clip(
                np.einsum("ij,ij->i", q - a, ab)
                / np.maximum(np.einsum("ij,ij->i", ab, ab), 1e-300),
                0,
                1,
            )
            edge = np.min(np.linalg.norm(q - (a + s[:, None] * ab), axis=1))
            inside = n >= 3 and bool(points_in_polygon(q[None], ring)[0])
            assert got[r, m] == pytest.approx(0.0 if inside else edge, abs=1e-12), (r, m)


def test_occlusion_layout_from_size():
    size = occlusion_regions_size(16, 32)
    assert OcclusionLayout.from_size(size) == (16, 32)
    assert OcclusionLayout.from_size(size, 32).size == size
    ambiguous = occlusion_regions_size(15, 4)  # 3 + 15 * 11 = 168 = 3 + 5 * 33 too
    with pytest.raises(ValueError, match="max_vertices"):
        OcclusionLayout.from_size(ambiguous)
    assert OcclusionLayout.from_size(ambiguous, 4) == (15, 4)
    with pytest.raises(ValueError, match="does not fit"):
        OcclusionLayout.from_size(size, 31)


def test_system_occlusion_ports_and_limiting_pair():
    size = occlusion_regions_size(R_SLOTS, V_SLOTS)
    system = SsmController(
        SsmControllerParams(resume_dwell=0.0),
        2,
        occlusion_regions_size=size,
        occlusion_max_vertices=V_SLOTS,
    )
    assert system.occlusion_layout == (R_SLOTS, V_SLOTS)
    assert system.GetInputPort("occlusion_regions").size() == size
    assert system.GetOutputPort("occlusion_margins").size() == 4 * R_SLOTS
    assert not system.HasAnyDirectFeedthrough()
    context = system.CreateDefaultContext()
    system.GetInputPort("tracked_objects").FixValue(context, tracks(0.0, K=2))
    system.GetInputPort("robot_circles").FixValue(context, robot(0.0))
    # Unconnected occlusion input: no data yet, the robot does not run.
    context.SetDiscreteState(system.EvalUniquePeriodicDiscreteUpdate(context))
    command = system.GetOutputPort("command").Eval(context)
    assert command[formats.COMMAND["reason"]] == StopReason.STARTUP
    np.testing.assert_array_equal(
        system.GetOutputPort("occlusion_margins").Eval(context), -SENTINEL
    )
    regions = [(STATIC, square(6.0, 0.0, 0.5)), (DYNAMIC, square(0.0, 2.0, 0.2))]
    system.GetInputPort("occlusion_regions").FixValue(context, occlusion(0.0, regions))
    context.SetDiscreteState(system.EvalUniquePeriodicDiscreteUpdate(context))
    command = system.GetOutputPort("command").Eval(context)
    assert command[formats.COMMAND["reason"]] == StopReason.OCCLUSION
    margins = system.GetOutputPort("occlusion_margins").Eval(context).reshape(R_SLOTS, 4)
    np.testing.assert_allclose(margins[0], 5.5 - S_STATIC)
    np.testing.assert_allclose(margins[1], 1.8 - S_STATIC)
    np.testing.assert_array_equal(margins[2:], SENTINEL)
    limiting = system.GetOutputPort("limiting_pair").Eval(context)
    np.testing.assert_allclose(
        limiting, [2 + 1, 0, 1.8, S_STATIC, 1.8 - S_STATIC, VIRTUAL_DYNAMIC_ID]
    )
    # Without an occlusion input the port is empty and nothing changes.
    plain = SsmController(SsmControllerParams(), 2)
    assert plain.GetOutputPort("occlusion_margins").size() == 0
    with pytest.raises(ValueError, match="bool"):
        SsmControllerParams(occlusion_aware=1).validate()


def test_contact_floor_keeps_the_robot_stopped_inside_the_contact_threshold():
    # Dynamic mode with the §9 arithmetic (C = C_H): a person standing still 1.2 m from a
    # robot circle that can reach 0.5 m/s has eq. (1) S = K_R T_R + B + C_H = 1.13 m, so
    # without the floor the robot would move on and stop inside C_H + C_R = 1.15 m. The floor
    # is C_H + C_R + K_R T_R + B = 1.38 m.
    params = SsmControllerParams(
        mode="dynamic",
        robot_margin_in_separation=False,
        brake_speed="programmed",
        resume_dwell=0.0,
        resume_hysteresis=0.0,
    )
    rows = np.zeros((1, formats.NUM_TRACK_FIELDS))
    rows[0, formats.TRACK["id"]] = 1
    rows[0, formats.TRACK["y"]] = 1.2
    circles = np.zeros((4, 5))
    for floor, expected in ((True, formats.Command.STOP), (False, formats.Command.RESUME)):
        core = SsmControllerCore(dataclasses.replace(params, contact_floor=floor), 1)
        for k in range(3):
            t = 0.02 * k
            rows[0, formats.TRACK["stamp"]] = t
            decision = core.step(
                t,
                formats.pack_tracks(t, True, rows, 1),
                formats.pack_robot_circles(t, True, circles),
            )
        assert decision.command == expected


def test_future_stamps_are_refused():
    # Data stamped ahead of the controller's clock would never go stale.
    core = SsmControllerCore(SsmControllerParams(), 1)
    rows = np.zeros((0, formats.NUM_TRACK_FIELDS))
    circles = np.zeros((4, 5))
    for tracks_stamp, robot_stamp in ((100.0, 1.0), (1.0, 100.0)):
        d = core.step(
            1.0,
            formats.pack_tracks(tracks_stamp, True, rows, 1),
            formats.pack_robot_circles(robot_stamp, True, circles),
        )
        assert d.command == Command.STOP and d.reason == StopReason.INVALID_INPUT


def test_static_mode_stops_a_robot_faster_than_its_k_r():
    # Static S assumes the robot never exceeds robot_speed; a measured 3 m/s breaks that.
    core = SsmControllerCore(SsmControllerParams(resume_dwell=0.0), 1)
    rows = np.zeros((0, formats.NUM_TRACK_FIELDS))
    for speed, expected in ((0.5, StopReason.NONE), (3.0, StopReason.OVERSPEED)):
        circles = np.zeros((4, 5))
        circles[:, 2] = speed
        core.reset()
        for k in range(3):
            t = 0.02 * k
            d = core.step(
                t,
                formats.pack_tracks(t, True, rows, 1),
                formats.pack_robot_circles(t, True, circles),
            )
        assert d.reason == expected


@pytest.mark.parametrize(("mode", "cap"), [("static", 0.5), ("dynamic", 2.0)])
def test_every_command_carries_the_speed_cap_its_separation_assumed(mode, cap):
    params = SsmControllerParams(mode=mode, max_robot_speed=2.0, slow_margin=0.5, resume_dwell=0.0)
    core = SsmControllerCore(params, 1)
    rows = np.zeros((1, formats.NUM_TRACK_FIELDS))
    rows[0, formats.TRACK["id"]] = 1
    circles = np.zeros((4, 5))
    for y, expected, limit in ((20.0, Command.RESUME, cap), (1.0, Command.STOP, 0.0)):
        rows[0, formats.TRACK["y"]] = y
        for k in range(3):
            t = 0.02 * k
            rows[0, formats.TRACK["stamp"]] = t
            d = core.step(
                t,
                formats.pack_tracks(t, True, rows, 1),
                formats.pack_robot_circles(t, True, circles),
            )
        assert d.command == expected
        assert d.speed_limit == limit
    # SLOW carries the slow limit, never more than the cap.
    slow = dataclasses.replace(params, slow_margin=100.0, slow_speed_limit=3.0)
    d = SsmControllerCore(slow, 1).evaluate(
        0.0,
        formats.pack_tracks(0.0, True, _row_at(rows, 20.0), 1),
        formats.pack_robot_circles(0.0, True, circles),
        LatchState(False),
    )[0]
    assert d.command == Command.SLOW and d.speed_limit == cap


def _row_at(rows, y):
    out = rows.copy()
    out[0, formats.TRACK["y"]] = y
    out[0, formats.TRACK["stamp"]] = 0.0
    return out


def test_a_robot_at_rest_does_not_resume_toward_a_person_inside_its_reachable_speed_s():
    """The resume hole: at rest, the measured speed is 0, but within T_R + T_B the robot can be
    at 1.62 m/s (2 m/s² from rest, cap 2.0 m/s). S must cover that speed."""
    params = SsmControllerParams(
        mode="dynamic",
        robot_margin_in_separation=False,
        brake_speed="programmed",
        max_robot_speed=2.0,
        resume_dwell=0.0,
        resume_hysteresis=0.0,
    )
    reach = 2.0 * (0.41 + 2.0 / 5.0)
    floor = 1.15 + reach * 0.41 + reach**2 / 10.0
    core = SsmControllerCore(params, 1)
    circles = np.zeros((4, 5))
    for distance, expected in ((floor - 0.01, Command.STOP), (floor + 0.01, Command.RESUME)):
        rows = _row_at(np.zeros((1, formats.NUM_TRACK_FIELDS)), distance)
        rows[0, formats.TRACK["id"]] = 1
        d, _ = core.evaluate(
            0.0,
            formats.pack_tracks(0.0, True, rows, 1),
            formats.pack_robot_circles(0.0, True, circles),
            LatchState(True, 0.0),
        )
        assert d.command == expected, (distance, d.separations)
    assert float(d.separations[0, 0]) == pytest.approx(floor)
