"""The robot SSM interface of NISTIR 7851 §6, with the robot's automatic motion task.

The robot is a 7-axis under-slung arm on a rail. Joint 0 is the prismatic rail (m) and joints 1-6
are the arm (rad). For the validation trials (§7, §9) the arm holds a fixed nominal posture and
only the rail moves, so the TCP speed equals the rail speed. The motion task
(systems/robot_interface_params.py, ``task``) is either §9's back-and-forth between ``rail_min``
and ``rail_max`` (about 2 m, ``!BackAndForth``) or a pick-and-place cycle between two stations on
the rail with a dwell at each (``!PickAndPlace``). Both are legs between two targets lo and hi:
the robot comes to rest at a target, counts an *arrival*, stays ``dwell`` seconds (0 for
back-and-forth) and sets off for the other target. A cycle (lo -> hi -> lo) is two arrivals.
:func:`no_human_cycle` gives the cycle of an unobstructed robot from the same motion code.

Two pieces live here:

* :class:`RobotInterfaceCore`, a plain Python class (no Drake) holding the motion task and the SSM
  control task. A hardware emulator can reuse it. Its whole state can be exported and imported as
  a flat float vector (:data:`CORE_STATE_FIELDS`).
* :class:`RobotInterface`, a Drake LeafSystem that keeps the core's state vector in discrete
  state and steps it with the core's compiled step (systems/robot_interface_kernel.py), which
  is tested equal to the core bit for bit.

Interpretation of §6
--------------------
*Command sources.* The SSM communications task writes the socket command
``[command, speed_limit, sequence, stamp, reason]`` (``formats.COMMAND``, with ``formats.Command``
RESUME=0 / SLOW=1 / STOP=2). §6 says there are "three pairs of digital input lines (six lines
total)". We read pair k (k = 1, 2, 3) as (stop_k, slow_k), so the digital-input vector is
ordered ``[stop_1, slow_1, stop_2, slow_2, stop_3, slow_3]``. A line is asserted when its value is
> 0.5. A non-finite value also counts as asserted: an unknown line fails safe.

*Mask.* ``input_mask`` follows §6's "binary mask that allows the system to ignore individual
signals". A set bit means the source is ignored. Bit 0 is the socket command and bits 1..6 are the
digital-input lines in the order above (bit i+1 is line i). Masking the socket means SSM is no
longer in control, so the core logs a warning once, when it is built.

*Arbitration at each poll* (the SSM control task polls every ``poll_period``):

1. STOP if any unmasked stop source is present:
   * a socket STOP;
   * a stale socket command, whose stamp differs from the poll time by more than
     ``command_deadman`` (0 disables this check; a stamp in the future beyond the deadman also
     counts);
   * an invalid socket command: a non-finite field, an unknown command code, or a SLOW with a
     negative limit;
   * any asserted stop line.
2. Otherwise SLOW if any unmasked slow source is present: a socket SLOW, with its speed_limit, or
   an asserted slow line, with ``di_slow_speed_limit``. A socket RESUME carries a speed cap too:
   the speed the SSM controller's S assumed (its ``speed_cap``); a cap in (0, programmed_speed)
   limits the speed like a SLOW limit (state SLOW, yellow lamp), 0 or a cap at or above
   programmed_speed means none, and a negative one makes the command invalid. The smallest limit
   wins and sets the general override to ``min(1, limit / programmed_speed)``. This follows §6, "override = speed
   limit/commanded speed": the commanded speed is the motion task's ``programmed_speed``.
3. Otherwise RUN, with an override of 1.0.

The override is recomputed at every poll. While the pause is latched it can only fall (a STOP
carries no speed limit, and the respond phase keeps the motion task running: a STOP must never
lift the limit the robot was held to), and the poll that releases the pause takes the override
the current slow sources allow.

*Latching.* A STOP pauses the motion task. This is a protective stop and it stays latched. The
core records the newest socket sequence number seen while any stop source was asserted. Only a
fresh, valid socket RESUME or SLOW whose sequence is strictly newer than that number releases
the pause, and only when no stop source is asserted at that poll and none was for
``stop_hold`` seconds before it (stop wins: a RESUME, spoofed or not, cannot override a STOP
that is still fresh). So a repeated, stale or out-of-date RESUME never releases it (compare
the motoman_driver bug in REFERENCES §5). If the socket is masked, the pause is released once
no unmasked stop line has been asserted for ``stop_hold``. A
controller whose sequence numbers restart from zero therefore keeps the robot stopped until
:meth:`RobotInterfaceCore.reset`. That is the fail-safe direction.

*Stop dynamics* (Fig. 2's respond and stop phases, Fig. 9, App. B). Let t_p be the poll at which
the pause is latched. During the respond phase [t_p, t_p + respond_delay) the motion task keeps
running as programmed, at the override it had (never a higher one), which at cruise means
constant speed. At t_p + respond_delay the speed
ramps linearly to zero at ``stop_deceleration`` (the stop phase, T_B = v / stop_deceleration).
On release the robot accelerates at ``acceleration`` back to programmed_speed x override, in the
same direction of travel. Reversals at the rail ends use ``acceleration`` on a trapezoidal (or
triangular) profile with an online braking-distance cap, so the rail never passes an end. Speed
changes caused by an override change also slew at ``acceleration``. Slow, run and release take
effect at the poll that sees them; only the pause has a respond phase. The motion task starts
paused (a latched start-up stop: it never moves before its first RESUME) at ``start_position``,
heading towards the task's upper target hi (``rail_max`` for back-and-forth), or towards lo if
it starts at or beyond hi. The dwell at a target runs on the clock from the arrival; the
sub-steps split exactly at its end.

Timing
------
The core integrates the motion in sub-steps of at most ``update_period``. It splits a sub-step
exactly at the start of the ramp, so the profile does not depend on the caller's step size. A poll
runs at the first ``step()`` call at or after each multiple of ``poll_period``. In
:class:`RobotInterface` there is a single periodic discrete update every ``update_period``. It
polls whenever a multiple of ``poll_period`` is due, which is every third tick with the defaults
(a tick counter in effect). The worst-case delay from a command change to the start of the ramp
is therefore ``poll_period + respond_delay``. If poll_period is not a multiple of update_period,
add up to one update_period. The robot state a tick computes is the robot at that tick's time. It
is held on the state output ports until the next tick, so outputs lag the continuous-time
profile by less than one update_period. :func:`timing_budget` returns these numbers.

Status vector (:data:`STATUS_FIELDS`)::

    [paused, override, rail_position, rail_velocity, arbitration_state,
     asserted_sources_bitmask, stop_issue_time, arrivals, dwelling]

(formats.ROBOT_INTERFACE_STATUS_FIELDS)

* ``paused``: 1 while the pause is latched, through the respond, stopping and stopped phases.
* ``override``: the general override set at the last poll, in [0, 1].
* ``rail_position`` and ``rail_velocity``: in m and m/s. The velocity is signed.
* ``arbitration_state``: an :class:`ArbitrationState` value.
* ``asserted_sources_bitmask``: the unmasked sources found asserted at the last poll, as
  :class:`Source` bits.
* ``stop_issue_time``: the poll time at which the current pause was latched, or NaN while not
  paused.
* ``arrivals``: the motion task's arrivals at its targets since start-up (a counter).
* ``dwelling``: 1 while the robot is at rest at a target for the task's dwell.
"""

import copy
import dataclasses
import enum
import logging
import math

import numpy as np
from pydrake.systems.framework import BasicVector, Context, DiscreteValues, LeafSystem

from systems import formats
from systems.robot_interface_kernel import (
    MAX_FUTURE_STAMP,
    OK,
    POSITION_EPS,
    TIME_BEFORE_LAST_STEP,
    TIME_EPS,
    TIME_NOT_FINITE,
    param_vector,
    step_into,
)
from systems.robot_interface_params import (  # noqa: F401 - re-exported with the interface
    NUM_ARM_JOINTS,
    BackAndForth,
    PickAndPlace,
    RobotInterfaceParams,
    task_targets,
    timing_budget,
)

_logger = logging.getLogger(__name__)

NUM_DIGITAL_INPUTS = formats.NUM_DIGITAL_INPUTS
DIGITAL_INPUT_NAMES = formats.DIGITAL_INPUT_NAMES
DESIRED_STATE_SIZE = 2 * formats.NUM_ROBOT_JOINTS
LAMP_NAMES = ("red", "yellow", "green")
NUM_LAMPS = len(LAMP_NAMES)

STATUS_FIELDS = formats.ROBOT_INTERFACE_STATUS_FIELDS
STATUS = formats.ROBOT_INTERFACE_STATUS
STATUS_SIZE = formats.ROBOT_INTERFACE_STATUS_SIZE

# The core's exported state, one float per field.
CORE_STATE_FIELDS = (
    "time",  # time of the last step (NaN before the first)
    "position",  # rail position (m)
    "speed",  # rail speed magnitude (m/s), >= 0
    "direction",  # +1 towards the task's hi target, -1 towards lo
    "paused",  # 1 while the protective stop is latched
    "stop_issue_time",  # poll time at which the pause was latched (NaN if none)
    "pause_sequence",  # newest sequence seen while a stop source was asserted (-inf if none)
    "last_sequence",  # newest finite socket sequence ever seen (-inf if none)
    "override",  # general override set at the last poll
    "slow_active",  # 1 if a slow source was asserted at the last poll
    "next_poll_index",  # the next poll is due at next_poll_index * poll_period
    "asserted_sources",  # Source bitmask of the last poll
    "last_stop_time",  # poll time at which a stop source was last asserted (-inf if none)
    "arrivals",  # arrivals at the task's targets since start-up
    "dwell_end",  # when the dwell at the last target ends (-inf before the first arrival)
)
CORE_STATE = {name: i for i, name in enumerate(CORE_STATE_FIELDS)}
CORE_STATE_SIZE = len(CORE_STATE_FIELDS)


class ArbitrationState(enum.IntEnum):
    """What the SSM control task is doing."""

    RUN = 0  # no source asserted, override 1
    SLOW = 1  # a slow source is asserted, override = min(1, limit / programmed_speed)
    RESPONDING = 2  # pause latched, still processing the command (constant speed)
    STOPPING = 3  # pause latched, ramping down at stop_deceleration
    STOPPED = 4  # pause latched, at rest


class Source(enum.IntFlag):
    """Bits of asserted_sources_bitmask. Only unmasked sources are reported."""

    SOCKET_STOP = 1 << 0
    SOCKET_SLOW = 1 << 1
    SOCKET_STALE = 1 << 2
    SOCKET_INVALID = 1 << 3
    DI_STOP_1 = 1 << 4
    DI_SLOW_1 = 1 << 5
    DI_STOP_2 = 1 << 6
    DI_SLOW_2 = 1 << 7
    DI_STOP_3 = 1 << 8
    DI_SLOW_3 = 1 << 9


STOP_SOURCES = (
    Source.SOCKET_STOP
    | Source.SOCKET_STALE
    | Source.SOCKET_INVALID
    | Source.DI_STOP_1
    | Source.DI_STOP_2
    | Source.DI_STOP_3
)
SOCKET_MASK_BIT = 1 << 0


def digital_input_mask_bit(line: int) -> int:
    """The input_mask bit that ignores digital-input line `line` (0..5)."""
    return 1 << (line + 1)


def _digital_input_source(line: int) -> Source:
    return Source(1 << (4 + line))


def _approach(s: float, target: float, rate: float, dt: float) -> tuple[float, float]:
    """Slews speed s towards target at `rate` over dt; returns (new speed, distance)."""
    if s == target:
        return s, s * dt
    tau = min(dt, abs(target - s) / rate)
    s1 = target if tau < dt else s + math.copysign(rate * dt, target - s)
    return s1, 0.5 * (s + s1) * tau + s1 * (dt - tau)


def _braking_cap(s: float, d: float, a: float, dt: float) -> float:
    """The largest end-of-step speed that can still stop within d at deceleration a.

    Assumes the speed changes linearly from s over dt, then brakes at a:
    d - (s + s1) dt / 2 >= s1² / (2a).
    """
    slack = 2.0 * d - s * dt
    if slack <= 0.0:
        return 0.0
    return a * (math.sqrt(0.25 * dt * dt + slack / a) - 0.5 * dt)


class RobotInterfaceCore:
    """The motion task and the SSM control task, with no Drake dependency.

    Call :meth:`step` with a non-decreasing time. It advances the rail to that time using the
    mode in effect, then polls the commands if a poll is due. A poll's decision therefore
    affects the motion after t.
    """

    def __init__(self, params: RobotInterfaceParams):
        params.validate()
        self._params = copy.deepcopy(params)
        self._lo, self._hi, self._dwell = task_targets(self._params)
        self._arm = np.asarray(self._params.nominal_arm_positions, dtype=float).copy()
        if self._params.input_mask & SOCKET_MASK_BIT:
            _logger.warning(
                "robot SSM interface: the socket command is masked (input_mask=%d); the SSM "
                "controller is NOT in control of this robot",
                self._params.input_mask,
            )
        self.reset()

    # ----------------------------------------------------------------- state import/export
    def reset(self) -> None:
        """Returns to the initial state: paused (start-up stop), at rest at start_position.

        A robot that has not yet received a RESUME must not move (fail safe), so the
        pause is latched from power-up; its stop_issue_time is -inf.
        """
        p = self._params
        self._time = math.nan
        self._position = float(p.start_position)
        self._speed = 0.0
        self._direction = -1.0 if p.start_position >= self._hi else 1.0
        self._paused = True
        self._stop_issue_time = -math.inf
        self._pause_sequence = -math.inf
        self._last_sequence = -math.inf
        self._override = 1.0
        self._slow_active = False
        self._next_poll_index = 0.0
        self._asserted = 0
        self._last_stop_time = -math.inf
        self._arrivals = 0.0
        self._dwell_end = -math.inf

    def export_state(self) -> np.ndarray:
        """The whole state as a flat float vector laid out as CORE_STATE_FIELDS."""
        return np.array(
            [
                self._time,
                self._position,
                self._speed,
                self._direction,
                1.0 if self._paused else 0.0,
                self._stop_issue_time,
                self._pause_sequence,
                self._last_sequence,
                self._override,
                1.0 if self._slow_active else 0.0,
                self._next_poll_index,
                float(self._asserted),
                self._last_stop_time,
                self._arrivals,
                self._dwell_end,
            ]
        )

    def import_state(self, x: np.ndarray) -> None:
        """Restores a vector produced by export_state()."""
        x = np.asarray(x, dtype=float).ravel()
        if x.size != CORE_STATE_SIZE:
            raise ValueError(f"core state has size {x.size}, not {CORE_STATE_SIZE}")
        (
            self._time,
            self._position,
            self._speed,
            self._direction,
            paused,
            self._stop_issue_time,
            self._pause_sequence,
            self._last_sequence,
            self._override,
            slow,
            self._next_poll_index,
            asserted,
            self._last_stop_time,
            self._arrivals,
            self._dwell_end,
        ) = x.tolist()
        self._paused = paused > 0.5
        self._slow_active = slow > 0.5
        self._asserted = int(asserted)
        self._direction = 1.0 if self._direction >= 0.0 else -1.0

    # -------------------------------------------------------------------------- accessors
    @property
    def params(self) -> RobotInterfaceParams:
        return copy.deepcopy(self._params)

    @property
    def time(self) -> float:
        return self._time

    @property
    def position(self) -> float:
        return self._position

    @property
    def velocity(self) -> float:
        """Signed rail velocity (m/s)."""
        return self._direction * self._speed

    @property
    def override(self) -> float:
        return self._override

    @property
    def arrivals(self) -> int:
        """Arrivals at the task's targets (rail ends or stations) since start-up."""
        return int(self._arrivals)

    @property
    def dwelling(self) -> bool:
        """At rest at a station for the task's dwell."""
        return bool(self._time < self._dwell_end - TIME_EPS)

    @property
    def paused(self) -> bool:
        return self._paused

    @property
    def stop_issue_time(self) -> float:
        return self._stop_issue_time

    @property
    def asserted_sources(self) -> Source:
        return Source(self._asserted)

    @property
    def ramp_start_time(self) -> float:
        """When the stop ramp starts (or started), NaN while not paused."""
        if not self._paused:
            return math.nan
        return self._stop_issue_time + self._params.respond_delay

    @property
    def state(self) -> ArbitrationState:
        if self._paused:
            if not self._time >= self.ramp_start_time - TIME_EPS:
                return ArbitrationState.RESPONDING
            return ArbitrationState.STOPPING if self._speed > 0.0 else ArbitrationState.STOPPED
        return ArbitrationState.SLOW if self._slow_active else ArbitrationState.RUN

    def lamps(self) -> np.ndarray:
        """[red, yellow, green], exactly one lit: red while paused, yellow while slow."""
        if self._paused:
            return np.array([1.0, 0.0, 0.0])
        if self._slow_active:
            return np.array([0.0, 1.0, 0.0])
        return np.array([0.0, 0.0, 1.0])

    def status(self) -> np.ndarray:
        """The status vector laid out as STATUS_FIELDS."""
        return np.array(
            [
                1.0 if self._paused else 0.0,
                self._override,
                self._position,
                self.velocity,
                float(self.state),
                float(self._asserted),
                self._stop_issue_time,
                self._arrivals,
                1.0 if self.dwelling else 0.0,
            ]
        )

    def desired_state(self) -> np.ndarray:
        """[q(7), v(7)]: rail from the motion task, arm at the nominal posture, at rest."""
        out = np.zeros(DESIRED_STATE_SIZE)
        out[0] = self._position
        out[1 : formats.NUM_ROBOT_JOINTS] = self._arm
        out[formats.NUM_ROBOT_JOINTS] = self.velocity
        return out

    # ------------------------------------------------------------------------------ step
    def step(self, t: float, socket_command_vector, digital_inputs=None) -> tuple[float, float]:
        """Advances the robot to time t, then polls if due; returns (rail_position, velocity).

        socket_command_vector is a formats.COMMAND vector. It may be None only if the socket is
        masked. digital_inputs holds the six lines; None means all zero.
        """
        t = float(t)
        if not math.isfinite(t):
            raise ValueError(f"step time must be finite, got {t}")
        first = math.isnan(self._time)
        if first:
            self._time = t
        if t < self._time - TIME_EPS:
            raise ValueError(f"step time {t} is before the last step {self._time}")
        self._advance_to(t)
        if first or t >= self._next_poll_index * self._params.poll_period - TIME_EPS:
            self._poll(t, socket_command_vector, digital_inputs)
            self._next_poll_index = math.floor(t / self._params.poll_period + TIME_EPS) + 1.0
        return self._position, self.velocity

    def _advance_to(self, t: float) -> None:
        p = self._params
        t_cur = self._time
        while t - t_cur > TIME_EPS:
            seg_end = min(t, t_cur + p.update_period)
            ramp = False
            if self._paused:
                t_ramp = self.ramp_start_time
                if t_cur >= t_ramp - TIME_EPS:
                    ramp = True
                elif seg_end > t_ramp + TIME_EPS:
                    seg_end = t_ramp
            if t_cur < self._dwell_end - TIME_EPS:
                # At rest at a station until the dwell ends (split exactly there).
                if seg_end > self._dwell_end + TIME_EPS:
                    seg_end = self._dwell_end
            else:
                self._move(seg_end - t_cur, ramp, seg_end)
            t_cur = seg_end
        self._time = max(self._time, t)

    def _move(self, dt: float, ramp: bool, t_end: float) -> None:
        p = self._params
        end = self._hi if self._direction > 0.0 else self._lo
        d = max(0.0, (end - self._position) * self._direction)
        if ramp:
            target, rate = 0.0, p.stop_deceleration
        else:
            target, rate = p.programmed_speed * self._override, p.acceleration
        s0 = self._speed
        s1, dist = _approach(s0, target, rate, dt)
        cap = _braking_cap(s0, d, p.acceleration, dt)
        if s1 > cap:
            s1 = cap
            dist = 0.5 * (s0 + s1) * dt
        if d - dist <= POSITION_EPS:
            # At the task's target: the cap guarantees the robot arrives at rest. Count the
            # arrival, dwell, then reverse.
            self._position = end
            self._speed = 0.0
            self._direction = -self._direction
            self._arrivals += 1.0
            self._dwell_end = t_end + self._dwell
            return
        self._position += self._direction * dist
        self._speed = max(0.0, s1)

    def _poll(self, t: float, command, digital_inputs) -> None:
        p = self._params
        asserted = 0
        limits: list[float] = []
        socket_masked = bool(p.input_mask & SOCKET_MASK_BIT)
        release_ok = False  # a fresh, valid RESUME/SLOW is present
        sequence = math.nan

        if not socket_masked:
            if command is None:
                raise ValueError("the socket command is unmasked but no command was given")
            c = np.asarray(command, dtype=float).ravel()
            if c.size != formats.COMMAND_SIZE:
                raise ValueError(f"socket command has size {c.size}, not {formats.COMMAND_SIZE}")
            c = c.tolist()
            code = c[formats.COMMAND["command"]]
            limit = c[formats.COMMAND["speed_limit"]]
            seq = c[formats.COMMAND["sequence"]]
            stamp = c[formats.COMMAND["stamp"]]
            if math.isfinite(seq):
                sequence = seq
                self._last_sequence = max(self._last_sequence, sequence)
            if not all(map(math.isfinite, c)) or not any(c) or stamp - t > MAX_FUTURE_STAMP:
                # NaN, an all-zero vector (what a line holds before any message) or a
                # stamp from the future (it would never go stale) is no command.
                asserted |= Source.SOCKET_INVALID
            elif p.command_deadman > 0.0 and t - stamp > p.command_deadman:
                asserted |= Source.SOCKET_STALE
            elif code == formats.Command.STOP:
                asserted |= Source.SOCKET_STOP
            elif code == formats.Command.SLOW:
                if limit >= 0.0:
                    asserted |= Source.SOCKET_SLOW
                    limits.append(float(limit))
                    release_ok = True
                else:
                    asserted |= Source.SOCKET_INVALID
            elif code == formats.Command.RESUME:
                if limit < 0.0:
                    asserted |= Source.SOCKET_INVALID
                else:
                    release_ok = True
                    if 0.0 < limit < p.programmed_speed:
                        # RESUME carries the speed cap every S of the SSM assumed: keep to it.
                        limits.append(float(limit))
            else:
                asserted |= Source.SOCKET_INVALID

        if digital_inputs is None:
            lines = [0.0] * NUM_DIGITAL_INPUTS
        else:
            lines = np.asarray(digital_inputs, dtype=float).ravel()
            if lines.size != NUM_DIGITAL_INPUTS:
                raise ValueError(f"digital inputs have size {lines.size}, not {NUM_DIGITAL_INPUTS}")
            lines = lines.tolist()
        for line in range(NUM_DIGITAL_INPUTS):
            if p.input_mask & digital_input_mask_bit(line):
                continue
            value = lines[line]
            if not math.isfinite(value) or value > 0.5:
                asserted |= _digital_input_source(line)
                if line % 2 == 1:
                    limits.append(p.di_slow_speed_limit)

        stop = bool(asserted & STOP_SOURCES)
        self._asserted = int(asserted)
        self._slow_active = bool(limits)
        polled_override = min(1.0, min(limits) / p.programmed_speed) if limits else 1.0

        if stop:
            if not self._paused:
                self._paused = True
                self._stop_issue_time = t
            self._pause_sequence = max(self._pause_sequence, self._last_sequence)
            self._last_stop_time = t
        elif (
            self._paused
            and t - self._last_stop_time >= p.stop_hold - TIME_EPS
            and (socket_masked or (release_ok and sequence > self._pause_sequence))
        ):
            # Stop wins: a release needs no stop for stop_hold, and a RESUME newer than it.
            self._paused = False
            self._stop_issue_time = math.nan
        # A stop never speeds the robot up: while paused (the respond phase keeps the task
        # running), the override only falls; a release takes the polled one.
        self._override = min(polled_override, self._override) if self._paused else polled_override


@dataclasses.dataclass(frozen=True)
class NoHumanCycle:
    """The motion task of an unobstructed robot (no stop, no slow), from its release."""

    first_arrival: float  # s from the release (the first RESUME) to the first arrival
    half_cycle: float  # s between the first and the second arrival (a leg and one dwell)
    cycle: float  # s between the first and the third arrival: lo -> hi -> lo with two dwells


def no_human_cycle(params: RobotInterfaceParams) -> NoHumanCycle:
    """The task's cycle with nobody in the cell, from the interface's own compiled step.

    The robot starts at rest at start_position, is released by a RESUME at t = 0 and is stepped
    on the update_period grid with a fresh RESUME (no speed cap) at every tick until its third
    arrival: the same arithmetic the diagram runs, so a trial's arrivals with nobody around are
    these to within one update_period. Every leg accelerates to programmed_speed at
    ``acceleration`` and brakes to rest at the target (a trapezoid, or a triangle on a short
    leg), so for a leg of length L at speed v and acceleration a the cycle is close to
    2 (L / v + v / a + dwell) for L >= v² / a and 2 (2 sqrt(L / a) + dwell) otherwise.
    """
    params.validate()
    lo, hi, dwell = task_targets(params)
    core = RobotInterfaceCore(params)
    x = core.export_state()
    p, arm = param_vector(params), np.asarray(params.nominal_arm_positions, dtype=float)
    desired, lamps = np.empty(DESIRED_STATE_SIZE), np.empty(NUM_LAMPS)
    status, lines = np.empty(STATUS_SIZE), np.zeros(NUM_DIGITAL_INPUTS)
    command = np.zeros(formats.COMMAND_SIZE)
    command[formats.COMMAND["command"]] = float(formats.Command.RESUME)
    command[formats.COMMAND["sequence"]] = 1.0
    v, a = params.programmed_speed, params.acceleration
    span = max(hi - lo, abs(params.start_position - lo), abs(params.start_position - hi))
    leg = span / v + v / a + 2.0 * math.sqrt(span / a) + dwell
    ticks = math.ceil(4.0 * leg / params.update_period) + 10
    arrivals: list[float] = []
    for k in range(ticks):
        t = k * params.update_period
        command[formats.COMMAND["stamp"]] = t
        step_into(x, t, command, lines, p, arm, x, desired, lamps, status)
        if status[STATUS["arrivals"]] > len(arrivals):
            arrivals.append(t)
            if len(arrivals) == 3:
                return NoHumanCycle(
                    first_arrival=arrivals[0],
                    half_cycle=arrivals[1] - arrivals[0],
                    cycle=arrivals[2] - arrivals[0],
                )
    raise RuntimeError(f"the motion task made {len(arrivals)} arrivals in {ticks} ticks")


class RobotInterface(LeafSystem):
    """The robot SSM interface (§6) and the rail motion task as a discrete-time system.

    .. pydrake_system::

        name: RobotInterface
        input_ports:
        - ssm_command
        - digital_inputs
        output_ports:
        - desired_state
        - lamps
        - status

    * ``ssm_command`` (formats.COMMAND_SIZE): the socket command ``[command, speed_limit,
      sequence, stamp, reason]``. It must be connected unless bit 0 of input_mask is set.
    * ``digital_inputs`` (6): ``[stop_1, slow_1, stop_2, slow_2, stop_3, slow_3]``. Optional;
      unconnected reads as all zero.
    * ``desired_state`` (14): ``[q(7), v(7)]``. The rail comes from the motion task; the arm is
      held at nominal_arm_positions with zero velocity.
    * ``lamps`` (3): ``[red, yellow, green]``, each 0 or 1.
    * ``status`` (9): STATUS_FIELDS, see the module docstring.

    Every output is a state output port over discrete state. One periodic discrete update every
    ``update_period`` (offset 0) steps the core state (the compiled :class:`RobotInterfaceCore`
    step, systems/robot_interface_kernel.py). The core polls the
    inputs on the ticks at which a multiple of ``poll_period`` is due. There is no direct
    feedthrough. The worst-case delay from a command to the start of the ramp is poll_period +
    respond_delay.
    """

    def __init__(self, params: RobotInterfaceParams | None = None):
        super().__init__()
        params = RobotInterfaceParams() if params is None else copy.deepcopy(params)
        params.validate()
        self._params = params
        self._core = RobotInterfaceCore(params)
        self._socket_masked = bool(params.input_mask & SOCKET_MASK_BIT)

        self._command_port = self.DeclareVectorInputPort("ssm_command", formats.COMMAND_SIZE)
        self._di_port = self.DeclareVectorInputPort("digital_inputs", NUM_DIGITAL_INPUTS)

        self._core_index = self.DeclareDiscreteState(BasicVector(self._core.export_state()))
        self._desired_index = self.DeclareDiscreteState(BasicVector(self._core.desired_state()))
        self._lamps_index = self.DeclareDiscreteState(BasicVector(self._core.lamps()))
        self._status_index = self.DeclareDiscreteState(BasicVector(self._core.status()))

        self.DeclareStateOutputPort("desired_state", self._desired_index)
        self.DeclareStateOutputPort("lamps", self._lamps_index)
        self.DeclareStateOutputPort("status", self._status_index)

        self._param_vector = param_vector(params)
        self._arm = np.asarray(params.nominal_arm_positions, dtype=float).copy()
        self._no_command = np.zeros(formats.COMMAND_SIZE)
        self._no_lines = np.zeros(NUM_DIGITAL_INPUTS)
        self.DeclarePeriodicDiscreteUpdateEvent(
            period_sec=params.update_period, offset_sec=0.0, update=self._update
        )

    def params(self) -> RobotInterfaceParams:
        return copy.deepcopy(self._params)

    def core_state_index(self):
        """The discrete state group holding the core's exported state."""
        return self._core_index

    def _update(self, context: Context, discrete_state: DiscreteValues) -> None:
        # The compiled step of the core (systems/robot_interface_kernel.py), straight from
        # the state vector in the context to the state vectors of the next tick.
        if self._command_port.HasValue(context):
            command = self._command_port.EvalBasicVector(context).get_value()
        elif self._socket_masked:
            command = self._no_command  # never read with the socket masked
        else:
            raise RuntimeError(
                "RobotInterface: the ssm_command input port is not connected "
                "(mask the socket command with input_mask bit 0 to run without SSM)"
            )
        lines = (
            self._di_port.EvalBasicVector(context).get_value()
            if self._di_port.HasValue(context)
            else self._no_lines
        )
        # discrete_state starts as a copy of the context's: the core state is stepped in place.
        state = discrete_state.get_mutable_value
        x = state(self._core_index)
        t = context.get_time()
        code = step_into(
            x,
            t,
            command,
            lines,
            self._param_vector,
            self._arm,
            x,
            state(self._desired_index),
            state(self._lamps_index),
            state(self._status_index),
        )
        if code != OK:
            if code == TIME_NOT_FINITE:
                raise ValueError(f"step time must be finite, got {t}")
            if code == TIME_BEFORE_LAST_STEP:
                raise ValueError(f"step time {t} is before the last step {x[0]}")
            raise ValueError(f"RobotInterface: unreadable core state {x}")
