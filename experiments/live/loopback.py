"""Emulated devices on an in-process LCM, in simulated time (tests, fault injection).

:class:`Loopback` plays the part of the bridges and their devices for a
hardware diagram built on a ``DrakeLcm("memq://")``: it publishes
robot_status_t at the robot's report rate from an :class:`EmulatedRobot`
driven by the ssm_command_t the diagram publishes (through the robot
bridge's own :class:`hardware.command_filter.CommandFilter`, with the
scenario's command key, so authentication, sequence rules and stop-wins
apply as on hardware), and laser_scan_t for each
scanner from an :class:`EmulatedScene`, with the diagram clock as the host
clock (clock offset 0). It signs the reports and the scans with the
scenario's robot bridge and scanner bridge keys, as the bridges do. Every message goes through a delivery queue, so a
test can drop, delay, reorder, replay or corrupt it (:meth:`Loopback.add_filter`)
and inject raw bytes (:meth:`Loopback.inject`). :meth:`Loopback.run` advances
the simulator and the devices together, event by event; nothing depends on
the wall clock.
"""

import dataclasses as dc
import heapq
import itertools
import math

import lcm
import numpy as np

from hardware import auth, codecs
from hardware.command_filter import CommandFilter, FilterConfig
from hardware.emulation import EmulatedRobot, EmulatedScene
from hardware.lcm_receivers import LcmTap
from hardware.lcmtypes.generated import ssm_lcm
from hardware.robot_protocol import RobotCommand, report_to_status_msg, sign_command
from ssm_diagram.lcm_devices import command_key, scan_key, scan_metadata, status_key
from ssm_diagram.models import cell_solids, scenario_models
from systems import formats
from systems.formats import PERSON, Command


@dc.dataclass
class Outgoing:
    """One message on its way to the bus."""

    channel: str
    data: bytes
    produced: float  # diagram time it was produced
    kind: str  # "robot_status", "scan_<name>" or "inject"
    message: object = None


@dc.dataclass
class Sample:
    """What the devices and the SSM were doing at one loop step."""

    t: float
    rail_position: float
    rail_velocity: float
    paused: bool
    command: int
    reason: int


class Loopback:
    """Emulated robot and scanners talking to a hardware diagram over memq."""

    def __init__(
        self,
        ssm,
        simulator,
        lcm,
        *,
        people=None,
        robot_rate_hz=None,
        robot_deadman: float = 0.25,
        scene: EmulatedScene | None = None,
        command_hold: float = 0.2,
        ims_rate_hz: float = 0.0,
        ims_channel: str = "IMS_PEOPLE",
        key: bytes | str | None = "scenario",
    ):
        """key: the command key the robot side verifies with; "scenario" reads the
        scenario's key file (None when the scenario runs unauthenticated). The reports
        and scans are signed with the scenario's status and scan keys."""
        scenario = ssm.scenario
        self.ssm = ssm
        self.simulator = simulator
        self.lcm = lcm
        self.robot_config = scenario.robot
        if isinstance(key, str):
            key = command_key(self.robot_config)
        self.status_key = status_key(self.robot_config)
        self.scan_key = scan_key(scenario.tracker.scans)
        self.robot = EmulatedRobot(
            scenario.interface,
            ssm.kinematics,
            sender_id=self.robot_config.sender_id,
            deadman=robot_deadman,
            key=key,
        )
        self.filter = CommandFilter(
            FilterConfig(sender_id=self.robot_config.sender_id, key=key, stop_hold=command_hold)
        )
        self._cmd_sequence = 0
        # One connection for the whole run, its controller clock the diagram's time.
        self._session = self.robot.open_session(None, 0.0).session
        self.scene = scene or EmulatedScene(
            scenario.people if people is None else people,
            solids=cell_solids(scenario_models(scenario)),
        )
        self.command_hold_us = round(command_hold * 1e6)
        rate = robot_rate_hz or self.robot_config.status_rate_hz
        self._robot_period = 1.0 / rate
        tracker = scenario.tracker
        source = tracker.scans
        self._scanners = {}
        for name in ssm.scanners:
            params = tracker.scanners[name]
            self._scanners[name] = (
                params,
                scan_metadata(name, params, source),
                source.channel(name),
            )
        self._queue: list = []
        self._tie = itertools.count()
        self._filters = []
        self._next = {"robot": 0.0, **{f"scan_{n}": 0.0 for n in self._scanners}, "robot_step": 0.0}
        self._ims_period = 1.0 / ims_rate_hz if ims_rate_hz > 0 else None
        self._ims_channel = ims_channel
        if self._ims_period is not None:
            self._next["ims"] = 0.0
        # Everything that crossed the bus, as (utime, channel, bytes): an lcm log.
        self.recorded: list[tuple[int, str, bytes]] = []
        self._counts = {key: 0 for key in self._next}
        self.commands: list[ssm_lcm.ssm_command_t] = []
        self.statuses: list[ssm_lcm.ssm_status_t] = []
        self.samples: list[Sample] = []
        self._command_tap = LcmTap(lcm, self.robot_config.command_channel, ssm_lcm.ssm_command_t)
        self._status_tap = (
            LcmTap(lcm, self.robot_config.ssm_status_channel, ssm_lcm.ssm_status_t)
            if self.robot_config.ssm_status_channel
            else None
        )

    # -------------------------------------------------------------- faults
    def add_filter(self, function) -> None:
        """function(outgoing) -> list of (delivery_time, Outgoing); [] drops it.

        Filters run in the order added; each sees what the previous ones let
        through, delivered at the production time unless a filter says otherwise.
        """
        self._filters.append(function)

    def clear_filters(self) -> None:
        self._filters.clear()

    def inject(self, channel: str, data: bytes, at: float) -> None:
        """Puts raw bytes on a channel at diagram time `at`."""
        self._push(at, Outgoing(channel, bytes(data), at, "inject"))

    def _push(self, when: float, outgoing: Outgoing) -> None:
        heapq.heappush(self._queue, (when, next(self._tie), outgoing))

    def _emit(self, outgoing: Outgoing) -> None:
        deliveries = [(outgoing.produced, outgoing)]
        for function in self._filters:
            passed = []
            for when, item in deliveries:
                result = function(item)
                for new_when, new_item in result:
                    passed.append((max(new_when, when), new_item))
            deliveries = passed
        for when, item in deliveries:
            self._push(when, item)

    # -------------------------------------------------------------- bus
    def _deliver_commands(self, t: float) -> None:
        if self._status_tap is not None:
            self.statuses.extend(self._status_tap.take())
        for msg in self._command_tap.take():
            self.commands.append(msg)
            data = msg.encode()
            self.recorded.append((round(t * 1e6), self.robot_config.command_channel, data))
            self.filter.offer(data, now=t, host_us=round(t * 1e6))
            self._forward(t)

    def _forward(self, t: float) -> None:
        """What the robot bridge sends: the filter's current command as a CMD."""
        current = self.filter.current_at(t)
        command = RobotCommand(
            sequence=self._cmd_sequence,
            send_utime=max(0, round(t * 1e6)),
            sender_id=self.robot_config.sender_id,
            command=current.command,
            speed_limit=current.speed_limit if current.command != Command.STOP else 0.0,
            reason=current.reason,
            hold_us=self.command_hold_us,
            session=self._session,
        )
        self._cmd_sequence += 1
        self.robot.receive(sign_command(self.filter.config.key, command), t)

    # -------------------------------------------------------------- devices
    def _produce(self, key: str, t: float) -> None:
        if key == "robot_step":
            return
        if key == "ims":
            self._publish_ims(t)
            return
        if key == "robot":
            report = self.robot.report(t)
            msg = report_to_status_msg(report)
            msg.sequence = self._counts[key]
            auth.sign(self.status_key, msg)
            self._emit(Outgoing(self.robot_config.status_channel, msg.encode(), t, key, msg))
            return
        name = key[len("scan_") :]
        params, metadata, channel = self._scanners[name]
        index = self._counts[key]
        ranges = self.scene.scan(params, t, index)
        msg = codecs.scan_vector_to_msg(
            formats.pack_scan(t, True, ranges), metadata, sequence=index, clock_offset=0.0
        )
        auth.sign(self.scan_key, msg)
        self._emit(Outgoing(channel, msg.encode(), t, key, msg))

    def _publish_ims(self, t: float) -> None:
        rows = []
        for person in self.scene.people_at(t):
            if person[PERSON["valid"]] > 0.5:
                row = np.zeros(formats.NUM_TRACK_FIELDS)
                row[[formats.TRACK[k] for k in ("id", "x", "y", "vx", "vy")]] = person[1:6]
                row[formats.TRACK["radius"]], row[formats.TRACK["stamp"]] = 0.3, t
                rows.append(row)
        vector = formats.pack_tracks(
            t, True, np.array(rows).reshape(-1, formats.NUM_TRACK_FIELDS), max(1, len(rows))
        )
        msg = codecs.tracks_vector_to_msg(
            vector, sequence=self._counts["ims"], clock_offset=0.0, tracker="ims_emulator"
        )
        self._emit(Outgoing(self._ims_channel, msg.encode(), t, "ims", msg))

    def _period(self, key: str) -> float:
        if key == "ims":
            return self._ims_period
        if key == "robot":
            return self._robot_period
        if key == "robot_step":
            return self.robot.params.update_period
        return 1.0 / self._scanners[key[len("scan_") :]][0].rate_hz

    def silence(self, key: str, until: float) -> None:
        """The device `key` ("robot" or "scan_<name>") sends nothing before `until`."""
        self._next[key] = max(self._next[key], until)

    def run(self, t_end: float, *, max_events: int = 2_000_000) -> None:
        """Advances devices and diagram together to t_end (bounded in events)."""
        context = self.simulator.get_context()
        command_port = self.ssm.port("ssm_controller.command")
        controller_context = command_port.get_system().GetMyContextFromRoot(context)
        for _ in range(max_events):
            t_device = min(self._next.values())
            t_queue = self._queue[0][0] if self._queue else math.inf
            t = min(t_device, t_queue)
            if t > t_end:
                if t_end > self.simulator.get_context().get_time():
                    self.simulator.AdvanceTo(t_end)
                self.lcm.HandleSubscriptions(0)
                self._deliver_commands(t_end)
                break
            if t > self.simulator.get_context().get_time():
                self.simulator.AdvanceTo(t)
            self.lcm.HandleSubscriptions(0)
            self._deliver_commands(t)
            while self._queue and self._queue[0][0] <= t:
                _, _, item = heapq.heappop(self._queue)
                self.lcm.Publish(channel=item.channel, buffer=item.data)
                self.recorded.append((round(t * 1e6), item.channel, item.data))
            for key, due in self._next.items():
                if due > t:
                    continue
                if key == "robot_step":
                    self.robot.step(t)
                    command = command_port.Eval(controller_context)
                    self.samples.append(
                        Sample(
                            t,
                            self.robot.core.position,
                            self.robot.core.velocity,
                            self.robot.core.paused,
                            int(command[0]),
                            int(command[4]),
                        )
                    )
                else:
                    self.robot.step(t)
                    self._produce(key, t)
                self._counts[key] += 1
                self._next[key] = due + self._period(key)
        else:
            raise RuntimeError("Loopback.run: event limit reached")

    # -------------------------------------------------------------- results
    def write_log(self, path) -> None:
        """Writes what crossed the bus as an lcm-logger file (for ssm-replay)."""
        log = lcm.EventLog(str(path), "w", overwrite=True)
        try:
            for utime, channel, data in sorted(self.recorded, key=lambda r: r[0]):
                log.write_event(utime, channel, data)
        finally:
            log.close()

    def series(self) -> dict:
        """The samples as arrays: t, rail_position, rail_velocity, paused, command, reason."""
        fields = [f.name for f in dc.fields(Sample)]
        return {
            name: np.array([getattr(s, name) for s in self.samples], dtype=float) for name in fields
        }
