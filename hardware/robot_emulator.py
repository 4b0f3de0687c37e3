"""A robot controller emulator speaking SSM1 (hardware/PROTOCOL.md) over TCP.

It stands in for the robot controller of NISTIR 7851 §4 and §6: the motion
task runs the rail back and forth, the SSM control task polls the socket
command and the digital inputs (``systems.robot_interface.RobotInterfaceCore``:
pause/resume latch, speed override, lamps, input mask), and a reporting
task sends POS frames at ``--rate`` Hz (53 Hz, App. C). Commands are
accepted by :class:`hardware.emulation.CommandGate`: configured sender only,
strictly increasing sequences, and a deadman (no accepted CMD within
min(hold time, --deadman) ⇒ STOP). Each CMD is answered with an ACK.

One bridge connection at a time, on 127.0.0.1 only. The controller clock is
this process's monotonic clock since start (its own epoch, App. C). A
disconnect resets the command gate: the robot stops until a new connection
sends a RESUME.

    python -m hardware.robot_emulator --scenario loopback --port 0 --port-file ports.json
"""

import argparse
import json
import logging
import math
import selectors
import signal
import socket
import sys
import time

from hardware import robot_protocol
from hardware.emulation import EmulatedRobot

LOGGER = logging.getLogger("robot-emulator")
LOCALHOST = "127.0.0.1"


def parse_di_schedule(text: str | None) -> list[tuple[float, int]]:
    """'2.0=01,3.5=00' → [(2.0, 0x01), (3.5, 0x00)]: seconds after start → 6 DI bits.

    Bit i is line i of systems.robot_interface.DIGITAL_INPUT_NAMES
    (stop_1, slow_1, stop_2, slow_2, stop_3, slow_3).
    """
    if not text:
        return []
    out = []
    for item in text.split(","):
        at, _, bits = item.partition("=")
        value = int(bits, 16)
        if not 0 <= value < 64:
            raise ValueError(f"digital inputs {bits!r} are not 6 bits")
        out.append((float(at), value))
    return sorted(out)


class RobotEmulator:
    """The emulator's state machine; run() drives it from sockets and the clock."""

    def __init__(self, robot: EmulatedRobot, *, rate_hz: float = 53.0, port: int = 0,
                 di_schedule=(), clock=time.monotonic):
        self.robot = robot
        self.period = 1.0 / rate_hz
        self._clock = clock
        self._start = clock()
        self._di_schedule = list(di_schedule)
        self.server = socket.create_server((LOCALHOST, port))
        self.server.setblocking(False)
        self.port = self.server.getsockname()[1]
        self.client: socket.socket | None = None
        self.parser = robot_protocol.FrameParser()
        self.stats = {"connections": 0, "pos_sent": 0, "cmd_received": 0, "cmd_accepted": 0,
                      "cmd_rejected": 0, "frames_rejected": 0}
        self._next_report = 0.0
        self._next_step = 0.0
        self._outbox = bytearray()

    def now(self) -> float:
        """Controller time [s]."""
        return self._clock() - self._start

    def _apply_di(self, now: float) -> None:
        while self._di_schedule and self._di_schedule[0][0] <= now:
            _, bits = self._di_schedule.pop(0)
            self.robot.digital_inputs[:] = [(bits >> i) & 1 for i in range(6)]

    def accept(self) -> None:
        try:
            client, _ = self.server.accept()
        except BlockingIOError:
            return
        if self.client is not None:
            client.close()   # one bridge at a time
            return
        client.setblocking(False)
        client.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        self.client = client
        self.parser = robot_protocol.FrameParser()
        self.robot.gate.reset()
        self._outbox.clear()
        self.stats["connections"] += 1
        LOGGER.info("bridge connected")

    def drop_client(self) -> None:
        if self.client is not None:
            self.client.close()
        self.client = None
        self.robot.gate.reset()   # a silent link fails safe
        LOGGER.info("bridge disconnected; robot stops")

    def receive(self) -> None:
        try:
            data = self.client.recv(65536)
        except (BlockingIOError, InterruptedError):
            return
        except OSError:
            data = b""
        if not data:
            self.drop_client()
            return
        now = self.now()
        for message in self.parser.feed(data):
            if isinstance(message, robot_protocol.RobotCommand):
                self.stats["cmd_received"] += 1
                ack = self.robot.receive(message, now)
                self.stats["cmd_accepted" if ack.accepted else "cmd_rejected"] += 1
                self._send(robot_protocol.encode(ack))
            else:
                self.stats["frames_rejected"] += 1

    def _send(self, data: bytes) -> None:
        if self.client is None:
            return
        self._outbox += data
        try:
            sent = self.client.send(self._outbox)
            del self._outbox[:sent]
        except (BlockingIOError, InterruptedError):
            pass
        except OSError:
            self.drop_client()
        if len(self._outbox) > 1 << 20:
            self.drop_client()   # the bridge stopped reading

    def tick(self) -> float:
        """Steps the robot and sends a report when due; returns seconds to the next duty."""
        now = self.now()
        self._apply_di(now)
        if now >= self._next_step:
            self.robot.step(now)
            self._next_step = now + self.robot.params.update_period
        if now >= self._next_report:
            self.robot.step(now)
            if self.client is not None:
                self._send(robot_protocol.encode(self.robot.report(now)))
                self.stats["pos_sent"] += 1
            self._next_report += self.period
            if self._next_report < now:
                self._next_report = now + self.period
        return max(0.0, min(self._next_step, self._next_report) - self.now())

    def run(self, duration: float = math.inf, stop=lambda: False) -> None:
        selector = selectors.DefaultSelector()
        selector.register(self.server, selectors.EVENT_READ, "server")
        end = self.now() + duration
        registered = None
        while self.now() < end and not stop():
            if self.client is not registered:
                if registered is not None:
                    selector.unregister(registered)
                if self.client is not None:
                    selector.register(self.client, selectors.EVENT_READ, "client")
                registered = self.client
            timeout = min(self.tick(), 0.05, max(0.0, end - self.now()))
            for key, _ in selector.select(timeout):
                if key.data == "server":
                    self.accept()
                elif self.client is not None:
                    self.receive()
        selector.close()
        if self.client is not None:
            self.client.close()
        self.server.close()


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="robot-emulator", description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default="loopback",
                        help="scenario name or YAML (its interface: section is the robot)")
    parser.add_argument("--set", dest="overrides", default=None, help="YAML overrides")
    parser.add_argument("--port", type=int, default=0, help="TCP port on 127.0.0.1 (0: any)")
    parser.add_argument("--port-file", default=None, help="write {\"robot\": port} here")
    parser.add_argument("--rate", type=float, default=53.0, help="POS rate [Hz]")
    parser.add_argument("--deadman", type=float, default=0.25, help="[s]")
    parser.add_argument("--sender-id", default=None, help="accepted CMD sender (scenario's)")
    parser.add_argument("--di-schedule", default=None,
                        help="digital inputs over time, e.g. '5.0=01,6.0=00' (hex, 6 bits)")
    parser.add_argument("--duration", type=float, default=math.inf)
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(name)s %(levelname)s %(message)s")
    from ssm_diagram.scenario import load_scenario as load_hardware_scenario

    scenario = load_hardware_scenario(args.scenario, args.overrides)
    sender = args.sender_id or getattr(scenario.robot, "sender_id", "ssm")
    robot = EmulatedRobot(scenario.interface, sender_id=sender, deadman=args.deadman,
                          model_url=scenario.robot.model_url)
    emulator = RobotEmulator(robot, rate_hz=args.rate, port=args.port,
                             di_schedule=parse_di_schedule(args.di_schedule))
    if args.port_file:
        with open(args.port_file, "w") as f:
            json.dump({"robot": emulator.port}, f)
    LOGGER.info("listening on %s:%d", LOCALHOST, emulator.port)
    stopping = []
    for signum in (signal.SIGINT, signal.SIGTERM):
        signal.signal(signum, lambda *_: stopping.append(True))
    emulator.run(args.duration, stop=lambda: bool(stopping))
    print(json.dumps({"robot_emulator": emulator.stats}), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
