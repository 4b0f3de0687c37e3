"""Robot bridge: SSM1 over TCP (the robot controller) ↔ LCM (the SSM).

* POS frames in → robot_status_t on ``--status-channel``. The controller's
  time stamp is mapped onto the host clock (hardware/clocks.py); the
  sequence is a session sequence (wall-clock ns at start + count), so it
  stays increasing across bridge restarts.
* ssm_command_t on ``--command-channel`` → CMD frames out. A command is
  accepted only from ``--sender-id``, in strictly increasing sequence
  (SequenceGuard), valid (codecs.validate_command) and not older than
  ``--max-command-age`` on the host clock. A refused message that claims to
  be a STOP is still forwarded as STOP (stopping is always safe).
* CMD is sent when the command changes and refreshed every
  ``--refresh`` while the SSM is heard. When no acceptable ssm_command_t has
  arrived for ``--command-timeout``, the bridge sends STOP (INTERNAL_ERROR)
  instead of repeating the last command: a silent SSM fails safe, and the
  robot's own deadman (hold time) covers a silent bridge.
* CMD sequences restart at 0 on each TCP connection (PROTOCOL.md:
  "After a reconnect both sides reset their sequence guards"), and the
  bridge reconnects every ``--reconnect`` seconds while the link is down.

The TCP connection goes to 127.0.0.1 unless --robot says otherwise (the
launcher and the tests use loopback only).

    python -m hardware.robot_bridge --robot 127.0.0.1:PORT --lcm-url 'udpm://239.255.76.67:7667?ttl=0'
"""

import argparse
import dataclasses as dc
import json
import logging
import math
import os
import selectors
import signal
import socket
import sys
import time

from hardware import codecs, robot_protocol
from hardware.clocks import ClockMapper, host_utime, session_base
from hardware.lcmtypes.generated import ssm_lcm
from systems.formats import Command, StopReason

LOGGER = logging.getLogger("robot-bridge")
DEFAULT_LCM_URL = "udpm://239.255.76.67:7667?ttl=0"


@dc.dataclass
class RobotBridgeConfig:
    robot_address: tuple[str, int] = ("127.0.0.1", 0)
    status_channel: str = "SSM_ROBOT_STATUS"
    command_channel: str = "SSM_COMMAND"
    sender_id: str = "ssm"
    hold_us: int = 200_000
    refresh: float = 0.05
    command_timeout: float = 0.1
    max_command_age: float = 0.1
    max_command_future: float = 0.05
    reconnect: float = 0.2


@dc.dataclass
class _Current:
    command: Command = Command.STOP
    speed_limit: float = 0.0
    reason: StopReason = StopReason.STARTUP

    def key(self):
        return (int(self.command), self.speed_limit, int(self.reason))


class RobotBridge:
    """One controller connection and one LCM instance, driven by run()."""

    def __init__(self, config: RobotBridgeConfig, lcm, *, clock=time.monotonic,
                 on_cmd_sent=None):
        self.config = config
        self.lcm = lcm
        self._clock = clock
        self._on_cmd_sent = on_cmd_sent
        self.sock: socket.socket | None = None
        self.parser = robot_protocol.FrameParser()
        self.clock_map = ClockMapper()
        self._status_base = session_base()
        self._status_count = 0
        self._cmd_sequence = 0
        self.guard = codecs.SequenceGuard()
        self.current = _Current()
        self._heard_at = -math.inf           # last accepted ssm_command_t (monotonic s)
        self._sent_key = None
        self._sent_at = -math.inf
        self._next_connect = 0.0
        self._outbox = bytearray()
        self.stats = {"connects": 0, "pos_received": 0, "status_published": 0,
                      "frames_rejected": 0, "commands_received": 0, "commands_accepted": 0,
                      "commands_rejected": 0, "stop_forwarded_from_rejected": 0,
                      "cmd_sent": 0, "ack_accepted": 0, "ack_rejected": 0,
                      "ssm_silent_stops": 0}
        self.rejections: dict[str, int] = {}
        self._subscription = lcm.subscribe(config.command_channel, self._on_command)

    # ---------------------------------------------------------------- TCP
    def connect(self) -> None:
        now = self._clock()
        if self.sock is not None or now < self._next_connect:
            return
        self._next_connect = now + self.config.reconnect
        try:
            sock = socket.create_connection(self.config.robot_address, timeout=1.0)
        except OSError:
            return
        sock.setblocking(False)
        sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        self.sock = sock
        self.parser = robot_protocol.FrameParser()
        self.clock_map.reset()
        self._cmd_sequence = 0
        self._sent_key = None
        self._outbox.clear()
        self.stats["connects"] += 1
        LOGGER.info("connected to the robot at %s:%d", *self.config.robot_address)

    def disconnect(self) -> None:
        if self.sock is not None:
            self.sock.close()
        self.sock = None
        LOGGER.warning("robot link down")

    def receive(self) -> None:
        try:
            data = self.sock.recv(65536)
        except (BlockingIOError, InterruptedError):
            return
        except OSError:
            data = b""
        if not data:
            self.disconnect()
            return
        receipt = host_utime()
        for message in self.parser.feed(data):
            if isinstance(message, robot_protocol.PositionReport):
                self.stats["pos_received"] += 1
                self._publish_status(message, receipt)
            elif isinstance(message, robot_protocol.CommandAck):
                self.stats["ack_accepted" if message.accepted else "ack_rejected"] += 1
            else:
                self.stats["frames_rejected"] += 1

    def _publish_status(self, report: robot_protocol.PositionReport, receipt_us: int) -> None:
        msg = robot_protocol.report_to_status_msg(report)
        msg.utime = self.clock_map.map(report.controller_utime, receipt_us)
        msg.sequence = self._status_base + self._status_count
        self._status_count += 1
        if codecs.validate_robot_status(msg) is not None:
            self.stats["frames_rejected"] += 1
            return
        self.lcm.publish(self.config.status_channel, msg.encode())
        self.stats["status_published"] += 1

    def _send_cmd(self, current: _Current) -> None:
        if self.sock is None:
            return
        limit = (math.inf if current.command == Command.RESUME else
                 0.0 if current.command == Command.STOP else current.speed_limit)
        frame = robot_protocol.encode(robot_protocol.RobotCommand(
            sequence=self._cmd_sequence, sender_utime=host_utime(),
            sender_id=self.config.sender_id, command=current.command, speed_limit=limit,
            reason=current.reason, hold_us=self.config.hold_us))
        self._cmd_sequence += 1
        self._outbox += frame
        try:
            sent = self.sock.send(self._outbox)
            del self._outbox[:sent]
        except (BlockingIOError, InterruptedError):
            pass
        except OSError:
            self.disconnect()
            return
        self._sent_key = current.key()
        self._sent_at = self._clock()
        self.stats["cmd_sent"] += 1
        if self._on_cmd_sent is not None:
            self._on_cmd_sent(current, frame)

    # ---------------------------------------------------------------- LCM
    def _reject(self, why: str, msg) -> None:
        self.stats["commands_rejected"] += 1
        key = why.split(" ")[0]
        self.rejections[key] = self.rejections.get(key, 0) + 1
        if msg is not None and getattr(msg, "command", None) == Command.STOP:
            self.stats["stop_forwarded_from_rejected"] += 1
            self.current = _Current(Command.STOP, 0.0, StopReason.INVALID_INPUT)
            self._send_cmd(self.current)

    def _on_command(self, _channel, data) -> None:
        self.stats["commands_received"] += 1
        try:
            msg = ssm_lcm.ssm_command_t.decode(data)
        except Exception:  # noqa: BLE001 - garbage on the bus
            self._reject("undecodable", None)
            return
        reason = codecs.validate_command(msg, expected_sender=self.config.sender_id)
        if reason is not None:
            self._reject(f"invalid {reason}", msg)
            return
        age = (host_utime() - msg.utime) / 1e6
        if age > self.config.max_command_age:
            self._reject("expired", msg)
            return
        if age < -self.config.max_command_future:
            self._reject("future", msg)
            return
        if self.guard.check(msg.sequence) is not None:
            self._reject("sequence", msg)
            return
        self.stats["commands_accepted"] += 1
        self._heard_at = self._clock()
        self.current = _Current(Command(msg.command), float(msg.speed_limit),
                                StopReason(msg.reason))
        if self.current.key() != self._sent_key:
            self._send_cmd(self.current)

    # ---------------------------------------------------------------- loop
    def duty(self) -> float:
        """Refresh / silent-SSM handling; returns seconds until the next duty."""
        now = self._clock()
        if now - self._heard_at > self.config.command_timeout and (
                self.current.command != Command.STOP
                or self.current.reason != StopReason.INTERNAL_ERROR):
            if math.isfinite(self._heard_at):
                self.stats["ssm_silent_stops"] += 1
                LOGGER.warning("no SSM command for %.3f s: sending STOP", now - self._heard_at)
            self.current = _Current(Command.STOP, 0.0, StopReason.INTERNAL_ERROR)
        if self.sock is not None and (self.current.key() != self._sent_key
                                      or now - self._sent_at >= self.config.refresh):
            self._send_cmd(self.current)
        return max(0.0, self._sent_at + self.config.refresh - self._clock())

    def run(self, duration: float = math.inf, stop=lambda: False) -> None:
        selector = selectors.DefaultSelector()
        selector.register(self.lcm.fileno(), selectors.EVENT_READ, "lcm")
        end = self._clock() + duration
        registered = None
        while self._clock() < end and not stop():
            self.connect()
            if self.sock is not registered:
                if registered is not None:
                    try:
                        selector.unregister(registered)
                    except (KeyError, ValueError):
                        pass
                if self.sock is not None:
                    selector.register(self.sock, selectors.EVENT_READ, "robot")
                registered = self.sock
            timeout = min(self.duty(), 0.05, max(0.0, end - self._clock()))
            for key, _ in selector.select(timeout):
                if key.data == "lcm":
                    self.lcm.handle_timeout(0)
                elif self.sock is not None:
                    self.receive()
        selector.close()
        if self.sock is not None:
            self.current = _Current(Command.STOP, 0.0, StopReason.INTERNAL_ERROR)
            self._send_cmd(self.current)
            self.sock.close()


def parse_address(text: str) -> tuple[str, int]:
    host, _, port = text.rpartition(":")
    return (host or "127.0.0.1", int(port))


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="robot-bridge", description=__doc__.splitlines()[0])
    parser.add_argument("--robot", required=True, help="HOST:PORT of the robot controller")
    parser.add_argument("--lcm-url", default=os.environ.get("LCM_DEFAULT_URL", DEFAULT_LCM_URL))
    parser.add_argument("--status-channel", default="SSM_ROBOT_STATUS")
    parser.add_argument("--command-channel", default="SSM_COMMAND")
    parser.add_argument("--sender-id", default="ssm")
    parser.add_argument("--hold", type=float, default=0.2, help="CMD hold time [s]")
    parser.add_argument("--refresh", type=float, default=0.05, help="[s]")
    parser.add_argument("--command-timeout", type=float, default=0.1, help="[s]")
    parser.add_argument("--max-command-age", type=float, default=0.1, help="[s]")
    parser.add_argument("--duration", type=float, default=math.inf)
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(name)s %(levelname)s %(message)s")
    import lcm

    config = RobotBridgeConfig(
        robot_address=parse_address(args.robot), status_channel=args.status_channel,
        command_channel=args.command_channel, sender_id=args.sender_id,
        hold_us=round(args.hold * 1e6), refresh=args.refresh,
        command_timeout=args.command_timeout, max_command_age=args.max_command_age)
    bridge = RobotBridge(config, lcm.LCM(args.lcm_url))
    stopping = []
    for signum in (signal.SIGINT, signal.SIGTERM):
        signal.signal(signum, lambda *_: stopping.append(True))
    bridge.run(args.duration, stop=lambda: bool(stopping))
    print(json.dumps({"robot_bridge": bridge.stats, "rejections": bridge.rejections}),
          flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
