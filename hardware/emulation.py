"""Device models shared by the emulators, the in-process loopback and the tests.

No sockets and no clocks here: every function takes the time it should use.

* :class:`CommandGate`: the robot controller's acceptance rules for CMD
  frames (hardware/PROTOCOL.md): a valid MAC when the controller has a key,
  configured sender only, the session nonce of the connection the frame came
  on (:meth:`CommandGate.open_session` makes one per connection, sent in the
  HLO), a send time within the age limit on the controller's clock, strictly
  increasing sequences with a bounded gap per connection (SequenceGuard),
  plausible SLOW limits, a frame that claims STOP stops (accepted or not) and
  holds for its hold time, and a deadman: no accepted command within min(hold
  time, deadman) of the last one stops the robot.
* :class:`EmulatedRobot`: NISTIR 7851's robot SSM interface and motion task
  (``systems.robot.interface_core.RobotInterfaceCore``: pause/resume latch,
  speed override, lamps, digital inputs with a mask) plus the forward
  kinematics that turn its rail position into a §4 position report.
* :class:`EmulatedScene`: the scan plane of the workcell (the cell's solids that
  each scanner's plane cuts, ``systems.world.cell_obstacles``; the walls of the room) and the
  emulated people's legs (``systems.world.people``); the robot is above the scan
  plane and is not in it. :meth:`EmulatedScene.scan` is one noisy scan of a
  configured scanner (``systems.world.laser_scanner.simulate_scan``).
"""

import dataclasses as dc
import math

import numpy as np

from hardware import codecs
from hardware.lcmtypes.generated import ssm_lcm
from hardware.robot_protocol import (
    AckReason,
    CommandAck,
    Hello,
    PositionReport,
    RobotCommand,
    command_authentic,
    new_session,
)
from systems import formats
from systems.formats import Command, StopReason
from systems.robot.interface_core import ArbitrationState, RobotInterfaceCore
from systems.world.cell_obstacles import scanner_polygons
from systems.world.laser_raycast import pack_polygons
from systems.world.laser_scanner import scan_rng, simulate_scan
from systems.world.people import People

# The room around the cell: four wall segments (open polylines, so a scanner
# inside the room is not "inside an obstacle"). Every beam then returns, as in
# a real lab, and a raw 0 from the scanner can safely mean "unknown".
DEFAULT_ROOM = (-4.0, 4.0, -4.0, 4.0)


def room_walls(room=DEFAULT_ROOM) -> list[np.ndarray]:
    x0, x1, y0, y1 = room
    corners = [(x0, y0), (x1, y0), (x1, y1), (x0, y1)]
    return [np.array([corners[i], corners[(i + 1) % 4]], dtype=float) for i in range(4)]


# --------------------------------------------------------------------------
# The robot controller's command acceptance.


_EVERYONE = object()  # a stop hold that no connection owns


@dc.dataclass
class GateDecision:
    accepted: bool
    reason: AckReason


class CommandGate:
    """Which CMD the robot acts on, and when it must stop regardless.

    Times are controller seconds. ``vector(now)`` is the socket command for
    RobotInterfaceCore: the last accepted command stamped ``now`` while it is
    valid, otherwise a STOP carrying the last accepted sequence (so that the
    core's latch releases only on a newer accepted RESUME or SLOW). The
    sequence the core sees is the count of accepted commands.

    Each connection (``stream``) has its own session nonce, made when it opens
    (:meth:`open_session`, whose HLO the controller sends first), and its own
    sequence guard with a bounded gap. A CMD is accepted only with its
    connection's nonce and a send time (on the controller's clock) at most
    ``max_age`` old and at most ``max_future`` ahead, so a frame recorded on one
    connection is refused on any other (SESSION) and a frame held back is
    refused once it is older than the age limit (STALE), whatever its sequence;
    a second client can neither replay into nor lock out the bridge's stream.
    Stop wins: any frame that claims STOP, accepted or not,
    stops and holds for its hold time; inside that window a RESUME or SLOW is
    refused (HOLD) unless it comes, in sequence, from the one connection that
    sent the accepted STOPs of the window (the bridge applies the hold to the
    SSM's own stream before it forwards a RESUME).
    """

    def __init__(
        self,
        sender_id: str,
        *,
        deadman: float = 0.25,
        max_speed_limit: float = 10.0,
        max_gap: int = 1000,
        key: bytes | None = None,
        max_age: float = 0.1,
        max_future: float = 0.005,
    ):
        if deadman <= 0 or not max_age > 0 or not max_future >= 0:
            raise ValueError("deadman and max_age must be > 0, max_future >= 0")
        self.sender_id = sender_id
        self.deadman = float(deadman)
        self.max_speed_limit = float(max_speed_limit)
        self.max_gap = int(max_gap)
        self.key = key
        self.max_age = float(max_age)
        self.max_future = float(max_future)
        self.guards: dict[object, codecs.SequenceGuard] = {}
        self.sessions: dict[object, str] = {}
        self.command: RobotCommand | None = None
        self._stream = None
        self.reset()
        self.accepted = 0
        self.rejected: dict[str, int] = {}

    def reset(self, stream=None) -> None:
        """A connection ended (PROTOCOL.md, Transport): forget its sequence and stop.

        ``stream=None`` forgets every connection.
        """
        if stream is None:
            self.guards.clear()
            self.sessions.clear()
        else:
            self.guards.pop(stream, None)
            self.sessions.pop(stream, None)
            if self.command is not None and stream != self._stream:
                return  # not the connection the robot obeys: nothing changes
        self._stream = stream
        self.guard = self._guard(stream)
        self.command: RobotCommand | None = None
        self.accepted_at = -math.inf
        self.forced_stop = True
        self.stop_reason = StopReason.STARTUP
        self.stop_until = -math.inf
        self._stop_owner = _EVERYONE

    def _guard(self, stream) -> codecs.SequenceGuard:
        if stream not in self.guards:
            self.guards[stream] = codecs.SequenceGuard(max_gap=self.max_gap)
        return self.guards[stream]

    def open_session(self, stream, now: float) -> Hello:
        """Connection `stream` opened at controller time `now`: a fresh nonce and sequence
        guard for it; returns the HLO to send it first."""
        self.sessions[stream] = new_session()
        self.guards[stream] = codecs.SequenceGuard(max_gap=self.max_gap)
        return Hello(session=self.sessions[stream], controller_utime=max(0, round(now * 1e6)))

    @property
    def last_sequence(self) -> int:
        return -1 if self.command is None else self.command.sequence

    def offer(self, command: RobotCommand, now: float, stream=None) -> GateDecision:
        """Applies the acceptance rules to one well-formed CMD from connection `stream`."""
        reason = None
        guard = self._guard(stream)
        stop_until, stop_owner = self.stop_until, self._stop_owner
        age = now - command.send_utime / 1e6
        if command.command == Command.STOP:
            self.stop_until = max(self.stop_until, now + command.hold_us / 1e6)
        if self.key is not None and not command_authentic(self.key, command):
            reason = AckReason.AUTH
        elif command.sender_id != self.sender_id:
            reason = AckReason.SENDER
        elif stream not in self.sessions or command.session != self.sessions[stream]:
            reason = AckReason.SESSION  # recorded on another connection
        elif age > self.max_age:
            reason = AckReason.STALE  # held back, or read late
        elif age < -self.max_future:
            reason = AckReason.FUTURE
        else:
            before = guard.replayed
            if guard.check(command.sequence) is not None:
                reason = AckReason.REPLAY if guard.replayed > before else AckReason.ORDER
            elif command.command == Command.SLOW and not (
                0.0 <= command.speed_limit <= self.max_speed_limit
            ):
                reason = AckReason.LIMIT
            elif (
                command.command != Command.STOP
                and now < stop_until
                and (stop_owner is _EVERYONE or stop_owner != stream)
            ):
                # A STOP from another connection, or a refused STOP, still holds.
                # The connection that sent an accepted STOP may follow it with a
                # newer RESUME: its bridge has applied the hold already.
                reason = AckReason.HOLD
        if reason is not None:
            self.rejected[reason.value] = self.rejected.get(reason.value, 0) + 1
            if command.command == Command.STOP:
                # Stopping is always safe: a refused STOP still stops, and holds
                # against every connection.
                self.forced_stop = True
                self.stop_reason = StopReason.INVALID_INPUT
                self._stop_owner = _EVERYONE
            return GateDecision(False, reason)
        if command.command == Command.STOP and (stop_owner == stream or now >= stop_until):
            self._stop_owner = stream
        self.guard = guard
        self._stream = stream
        self.command = command
        self.accepted_at = now
        self.forced_stop = False
        self.accepted += 1
        return GateDecision(True, AckReason.OK)

    def expired(self, now: float) -> bool:
        if self.command is None:
            return True
        hold = min(self.command.hold_us / 1e6, self.deadman)
        return now - self.accepted_at > hold

    def vector(self, now: float) -> np.ndarray:
        out = np.zeros(formats.COMMAND_SIZE)
        C = formats.COMMAND
        out[C["stamp"]] = now
        # The core keeps sequences in float64: give it the (small, exact)
        # number of accepted commands, which grows exactly when a new one is
        # accepted, not the sender's 64-bit sequence.
        out[C["sequence"]] = float(self.accepted)
        if self.forced_stop or self.expired(now):
            out[C["command"]] = Command.STOP
            out[C["speed_limit"]] = 0.0
            out[C["reason"]] = self.stop_reason if self.forced_stop else StopReason.INTERNAL_ERROR
            return out
        command = self.command
        out[C["command"]] = int(command.command)
        limit = command.speed_limit
        out[C["speed_limit"]] = limit if math.isfinite(limit) else 1e9
        out[C["reason"]] = int(command.reason)
        return out


# --------------------------------------------------------------------------
# The robot.


def _lamp(lamps: np.ndarray) -> int:
    red, yellow, green = (bool(v > 0.5) for v in lamps)
    t = ssm_lcm.robot_status_t
    return (
        t.LAMP_RED if red else t.LAMP_YELLOW if yellow else t.LAMP_GREEN if green else (t.LAMP_OFF)
    )


class EmulatedRobot:
    """The robot controller: interface core, command gate and kinematics."""

    def __init__(
        self,
        interface_params,
        kinematics,
        *,
        sender_id: str = "ssm",
        deadman: float = 0.25,
        key: bytes | None = None,
        max_command_age: float = 0.1,
    ):
        """kinematics: a systems.robot.kinematics.RobotKinematics of the robot model;
        key: CMD frames must carry its MAC (None: unsigned frames are accepted);
        max_command_age: the age limit of a CMD on the controller's clock [s]."""
        # The command gate holds every STOP for its hold time (stop wins, across
        # connections), so the interface core behind it does not hold it again.
        self.core = RobotInterfaceCore(dc.replace(interface_params, stop_hold=0.0))
        self.params = self.core.params
        self.gate = CommandGate(sender_id, deadman=deadman, key=key, max_age=max_command_age)
        self.kinematics = kinematics
        self.digital_inputs = np.zeros(6)
        self.time = math.nan
        self.sequence = 0

    def open_session(self, stream, now: float) -> Hello:
        """Connection `stream` opened at controller time `now`; returns its HLO."""
        return self.gate.open_session(stream, now)

    def receive(self, command: RobotCommand, now: float, stream=None) -> CommandAck:
        """A CMD arrived at controller time `now` on connection `stream`; returns the ACK."""
        decision = self.gate.offer(command, now, stream)
        return CommandAck(
            sequence=command.sequence,
            controller_utime=round(now * 1e6),
            accepted=decision.accepted,
            reason=decision.reason,
            active_command=self.active_command(),
            speed_override=self.core.override,
        )

    def step(self, now: float) -> None:
        """Advances the motion and polls the commands (RobotInterfaceCore.step)."""
        self.core.step(now, self.gate.vector(now), self.digital_inputs)
        self.time = now

    def active_command(self) -> Command:
        if self.core.paused:
            return Command.STOP
        return Command.SLOW if self.core.state == ArbitrationState.SLOW else Command.RESUME

    def q(self) -> np.ndarray:
        return self.core.desired_state()[: formats.NUM_ROBOT_JOINTS]

    def report(self, now: float) -> PositionReport:
        """The §4 position report sampled at `now` (call step() first)."""
        q = self.q()
        pose = self.kinematics.tcp_pose(q)
        velocity = np.zeros(formats.NUM_ROBOT_JOINTS)
        velocity[0] = self.core.velocity
        active = self.active_command()
        override = float(min(1.0, max(0.0, self.core.override)))
        limit = (
            0.0
            if active == Command.STOP
            else (self.params.programmed_speed * override if active == Command.SLOW else math.inf)
        )
        # PROTOCOL.md field 21: 1 = the line is honoured (the core's mask: 1 = ignored).
        mask = (~(self.params.input_mask >> 1)) & 0x3F
        lines = sum(
            1 << i for i, v in enumerate(self.digital_inputs) if not math.isfinite(v) or v > 0.5
        )
        report = PositionReport(
            sequence=self.sequence,
            controller_utime=max(0, round(now * 1e6)),
            tcp_xyz=tuple(float(v) for v in pose[:3]),
            tcp_rpy=tuple(float(v) for v in pose[3:]),
            turns=(0, 0, 0),
            joint_position=tuple(float(v) for v in q),
            joint_velocity=tuple(float(v) for v in velocity),
            lamp=_lamp(self.core.lamps()),
            paused=self.core.paused,
            speed_override=override,
            active_command=active,
            applied_speed_limit=limit,
            digital_inputs=lines,
            input_mask=mask,
            last_command_sequence=self.gate.last_sequence,
        )
        self.sequence += 1
        return report


# --------------------------------------------------------------------------
# The scan plane.


class EmulatedScene:
    """The cell's solids, walls and emulated people, in the world frame W = R.

    solids: the cell's static solids (systems.world.cell_obstacles.Solid, as
    ssm_diagram.models.cell_solids reads them from the scenario's models); each scanner sees
    those its plane cuts. room: (x_min, x_max, y_min, y_max) of the room's walls, or None.
    """

    def __init__(self, people=(), *, solids, room=DEFAULT_ROOM):
        self._solids = tuple(solids)
        self._walls = room_walls(room) if room is not None else []
        self._planes: dict[tuple, tuple] = {}
        self._people = People(list(people), max_people=max(1, len(people)))

    def polygons(self, params) -> tuple:
        """The packed polygons (systems.world.laser_raycast.pack_polygons) that scanner
        `params` ray-casts: the solids its plane cuts, and the walls."""
        key = (params.mount_x, params.mount_y, params.mount_z)
        if key not in self._planes:
            cut = scanner_polygons(self._solids, params)
            self._planes[key] = pack_polygons(cut + list(self._walls))
        return self._planes[key]

    @property
    def max_people(self) -> int:
        return self._people.max_people

    def people_at(self, t: float) -> np.ndarray:
        """Rows [valid, id, x, y, vx, vy] (systems.world.people layout); t is scene time."""
        return self._people.people_at(t)

    def legs_at(self, t: float) -> np.ndarray:
        """(M, 3) leg circles [x, y, radius] present at scene time t."""
        rows = self._people.legs_at(t)
        rows = rows[rows[:, 0] > 0.5]
        return rows[:, 1:4].copy()

    def scan(self, params, t: float, index: int) -> np.ndarray:
        """Scan number `index` of scanner `params` at scene time t (N ranges in S)."""
        polygons = self.polygons(params)
        return simulate_scan(params, self.legs_at(t), polygons, scan_rng(params.seed, index))
