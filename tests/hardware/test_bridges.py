"""Emulators and bridges: the robot gate in simulated time, then TCP on 127.0.0.1 with memq LCM.

The TCP tests run an emulator and a bridge in threads for at most a few
seconds each (every loop has a duration); LCM is one in-process memq://
instance shared by the bridge and the test.
"""

import math
import socket
import threading
import time

import lcm
import numpy as np
import pytest

from hardware import auth, codecs, cola_a
from hardware import robot_protocol as rp
from hardware.clocks import ClockMapper, ControllerClock, Unwrapper
from hardware.emulation import CommandGate, EmulatedRobot, EmulatedScene
from hardware.lcmtypes.generated import ssm_lcm
from hardware.robot_bridge import RobotBridge, RobotBridgeConfig
from hardware.robot_emulator import RobotEmulator, parse_di_schedule
from hardware.robot_protocol import AckReason, RobotCommand, new_session
from hardware.scanner_bridge import ScannerBridge, ScannerLink
from hardware.scanner_emulator import ScannerEmulator
from ssm_diagram.lcm_devices import scan_metadata
from ssm_diagram.models import cell_solids, make_robot_plant
from ssm_diagram.scenario import load_scenario
from ssm_diagram.scenario_devices import LaserTracker, LcmScans
from systems.formats import Command, StopReason
from systems.robot.kinematics import RobotKinematics
from systems.world.laser_scanner_params import beam_angles
from tests.helpers.device_threads import DEADLINE, JOIN, Loop, Running, every, wait_for

KEY = bytes(range(32))
STATUS_KEY = bytes(range(32, 64))  # the robot bridge's own key (one per publisher)
SCAN_KEY = bytes(range(64, 96))  # the scanner bridge's


@pytest.fixture(scope="module")
def interface_params():
    return load_scenario("static_iso13855").interface


@pytest.fixture(scope="module")
def kinematics():
    return RobotKinematics(make_robot_plant())


def _cmd(
    sequence,
    command=Command.RESUME,
    sender="ssm",
    limit=math.inf,
    hold_us=200_000,
    *,
    at=0.0,
    session=None,
):
    """A CMD sent at controller time `at` [s] on the connection with nonce `session`
    (None: the in-process connection of _open)."""
    return RobotCommand(
        sequence=sequence,
        send_utime=round(at * 1e6),
        sender_id=sender,
        command=command,
        speed_limit=limit,
        reason=StopReason.NONE,
        hold_us=hold_us,
        session=SESSIONS[None] if session is None else session,
    )


SESSIONS = {}


def _open(gate_or_robot, now=0.0, stream=None) -> str:
    """Opens connection `stream` on a CommandGate or an EmulatedRobot; returns its nonce."""
    SESSIONS[stream] = gate_or_robot.open_session(stream, now).session
    return SESSIONS[stream]


# --------------------------------------------------------------------------
# The robot controller's rules, in simulated time.


def test_gate_rules():
    gate = CommandGate("ssm", deadman=0.25)
    _open(gate)
    assert gate.vector(0.0)[0] == Command.STOP  # nothing accepted yet
    assert gate.offer(_cmd(5), 0.0).accepted
    assert gate.vector(0.1)[0] == Command.RESUME
    assert gate.offer(_cmd(5, at=0.1), 0.1).reason == AckReason.REPLAY
    assert gate.offer(_cmd(4, at=0.1), 0.1).reason == AckReason.ORDER
    assert gate.offer(_cmd(6, sender="x", at=0.1), 0.1).reason == AckReason.SENDER
    assert gate.offer(_cmd(7, Command.SLOW, limit=50.0, at=0.1), 0.1).reason == AckReason.LIMIT
    assert gate.vector(0.15)[0] == Command.RESUME  # refusals change nothing
    assert gate.offer(_cmd(3, Command.STOP, sender="x", at=0.16), 0.16).reason == AckReason.SENDER
    assert gate.vector(0.17)[0] == Command.STOP  # a refused STOP stops
    assert gate.offer(_cmd(8, at=0.2), 0.2).reason == AckReason.HOLD  # ... and holds 0.2 s
    assert gate.offer(_cmd(9, at=0.37), 0.37).accepted
    assert gate.vector(0.56)[0] == Command.RESUME
    assert gate.vector(0.58)[0] == Command.STOP  # hold time (0.2 s) elapsed
    sequences = {gate.vector(0.1)[2], gate.vector(0.5)[2]}
    assert sequences == {2.0}  # accepted count, exact


def test_gate_session_and_age_rules():
    """A CMD counts only on its own connection and within the age limit on the
    controller's clock; a sequence restarted on a new connection replays nothing."""
    gate = CommandGate("ssm", deadman=0.25, max_age=0.1, max_future=0.005)
    first = _open(gate, 0.0, "first")
    assert gate.offer(_cmd(0, at=0.0, session=first), 0.01, "first").accepted
    assert gate.offer(_cmd(1, at=0.0, session=first), 0.1, "first").accepted  # 0.1 s old
    assert gate.offer(_cmd(2, at=0.2, session=first), 0.31, "first").reason == AckReason.STALE
    assert gate.offer(_cmd(3, at=0.4, session=first), 0.39, "first").reason == AckReason.FUTURE
    assert gate.offer(_cmd(4, at=0.4, session=first), 0.4, "first").accepted  # in sequence
    second = _open(gate, 0.41, "second")
    assert second != first
    # The first connection's frames, sequence restarted, on the second: refused.
    for sequence in range(3):
        decision = gate.offer(_cmd(sequence, at=0.41, session=first), 0.42, "second")
        assert decision.reason == AckReason.SESSION
    assert gate.offer(_cmd(0, at=0.42, session=second), 0.42, "unopened").reason == (
        AckReason.SESSION
    )
    gate.reset("first")  # a closed connection's nonce is forgotten
    assert gate.offer(_cmd(5, at=0.43, session=first), 0.43, "first").reason == AckReason.SESSION
    assert gate.vector(0.44)[0] == Command.STOP  # the commanding connection went: stop
    assert gate.rejected == {"STALE": 1, "FUTURE": 1, "SESSION": 5}


def test_a_refused_stop_still_stops_whatever_its_session_or_age():
    gate = CommandGate("ssm", deadman=0.25)
    session = _open(gate, 0.0, "bridge")
    assert gate.offer(_cmd(0, at=0.0, session=session), 0.0, "bridge").accepted
    other = _cmd(1, Command.STOP, limit=0.0, at=0.0, session=new_session())
    assert gate.offer(other, 0.01, "bridge").reason == AckReason.SESSION
    assert gate.vector(0.02)[0] == Command.STOP
    stale = _cmd(3, Command.STOP, limit=0.0, at=0.0, session=session)
    assert gate.offer(_cmd(2, at=0.3, session=session), 0.3, "bridge").accepted
    assert gate.offer(stale, 0.31, "bridge").reason == AckReason.STALE
    assert gate.vector(0.32)[0] == Command.STOP


def test_emulated_robot_deadman_stops_within_the_bound(interface_params, kinematics):
    robot = EmulatedRobot(interface_params, kinematics, deadman=0.25)
    _open(robot)
    t, sequence = 0.0, 0
    while t < 1.0:  # commanded RESUME at 50 Hz
        robot.receive(_cmd(sequence, at=t), t)
        sequence += 1
        for _ in range(5):
            robot.step(t)
            t += 0.004
    assert abs(robot.core.velocity) > 0.4
    silent_from = t
    rest = None
    while t < 2.0:
        robot.step(t)
        if rest is None and robot.core.velocity == 0.0:
            rest = t
        t += 0.004
    p = interface_params
    bound = 0.2 + p.poll_period + p.respond_delay + p.programmed_speed / p.stop_deceleration
    assert rest is not None and rest - silent_from <= bound + 0.01
    report = robot.report(t)
    assert report.paused and report.lamp == ssm_lcm.robot_status_t.LAMP_RED
    assert report.active_command == Command.STOP and report.input_mask == 0x3F
    robot.receive(_cmd(sequence, at=t), t)  # a fresh RESUME releases the latch
    for _ in range(10):
        t += 0.004
        robot.step(t)
    assert not robot.core.paused


def test_digital_inputs_and_mask(interface_params, kinematics):
    robot = EmulatedRobot(interface_params, kinematics)
    _open(robot)
    robot.receive(_cmd(0), 0.0)
    robot.digital_inputs[:] = [1, 0, 0, 0, 0, 0]  # stop_1
    robot.step(0.0)
    assert robot.core.paused and robot.report(0.0).digital_inputs == 0b000001
    assert parse_di_schedule("2.0=01,1.0=3F") == [(1.0, 0x3F), (2.0, 0x01)]


def test_clock_helpers():
    unwrap = Unwrapper(32)
    assert [unwrap(v) for v in (10, 2**32 - 5, 3, 7)] == [10, 2**32 - 5, 2**32 + 3, 2**32 + 7]
    mapper = ClockMapper(window=3)
    assert mapper.map(100, 1_000_150) == 1_000_150
    assert mapper.map(200, 1_000_210) == 1_000_210  # a faster delivery lowers the offset
    assert mapper.map(300, 1_000_500) == 1_000_310  # a late one shows as late


def test_clock_mapper_stamps_reports_read_together_in_order():
    """The first reports of a link come late and are read in one go (a busy bridge):
    each lowers the offset, and each still gets a later stamp than the one before."""
    mapper = ClockMapper()
    receipt = 5_000_000
    stamps = [mapper.map(device, receipt) for device in (100, 19_100, 38_100)]
    assert stamps == [receipt, receipt + 1, receipt + 2]
    assert mapper.map(57_100, receipt + 19_001) == receipt + 19_000  # on time again
    assert mapper.map(76_100, receipt + 60_000) == receipt + 38_000  # late: shows as late
    mapper.reset()
    assert mapper.map(100, 10) == 10  # a new session: nothing carried over


# --------------------------------------------------------------------------
# Over TCP (127.0.0.1) with an in-process LCM.


def _command(
    sequence, *, sender="ssm", command=Command.RESUME, utime_offset_us=0, key=KEY, limit=None
):
    msg = ssm_lcm.ssm_command_t()
    msg.utime = time.time_ns() // 1000 + utime_offset_us
    msg.sequence, msg.sender_id, msg.command = sequence, sender, int(command)
    if limit is None:
        limit = math.inf if command == Command.RESUME else 0.0
    msg.speed_limit, msg.reason = limit, 0
    return auth.sign(key, msg)


def test_robot_emulator_and_bridge(interface_params, kinematics):
    """The SSM's RESUMEs run the robot; replayed, forged and stale commands are refused by
    the bridge and never reach the robot; a silent SSM stops it.

    Behaviour, not timing: the SSM publishes from its own thread, each attack goes on until
    the bridge has refused enough of it, and the silence until the robot has paused (a
    deadline bounds only a broken bridge), so a busy machine only makes the test slower."""
    robot = EmulatedRobot(interface_params, kinematics)
    emulator = RobotEmulator(robot, port=0)
    bus = lcm.LCM("memq://")
    reports = []
    bus.subscribe(
        "SSM_ROBOT_STATUS", lambda _c, d: reports.append(ssm_lcm.robot_status_t.decode(d))
    )
    bridge = RobotBridge(
        RobotBridgeConfig(
            robot_address=("127.0.0.1", emulator.port), key=KEY, status_key=STATUS_KEY
        ),
        bus,
    )
    state = {"sequence": 100, "genuine": True, "attack": None, "published": 0}
    lock = threading.Lock()  # the test changes the state between two publications

    def ssm():
        # The real stream (while "genuine"), each message followed by the attack's, so
        # a replay meets a live stream: its sequence is remembered for command_timeout
        # after the last accepted command (captured bytes replayed later fail the age check).
        with lock:
            messages = [_command(state["sequence"])] if state["genuine"] else []
            state["sequence"] += 1
            if state["attack"] is not None:
                messages.append(state["attack"]())
            for msg in messages:
                bus.publish("SSM_COMMAND", msg.encode())
            state["published"] += len(messages)

    def switch(**changes):
        with lock:
            state.update(changes)

    def counter(start):
        count = [start - 1]

        def next_one():
            count[0] += 1
            return count[0]

        return next_one

    replayed, stale = counter(5), counter(10**9)
    attacks = [
        ("sequence", 5, lambda: _command(replayed())),  # replayed sequences
        ("invalid", 10, lambda: _command(state["sequence"], sender="intruder")),
        ("unauthenticated", 5, lambda: _command(state["sequence"], key=bytes(32))),
    ]
    wall_start = time.time()
    refused = {}
    with Running(Loop(emulator.run), Loop(bridge.run), every(0.02, ssm, name="ssm")):
        moving = wait_for(lambda: abs(robot.core.velocity) > 0.3)
        for reason, count, attack in attacks:
            switch(attack=attack)
            refused[reason] = wait_for(lambda r=reason, n=count: bridge.rejections.get(r, 0) >= n)
        # Stale commands (0.5 s old) alone: once the bridge has taken every earlier
        # message, each 'expired' it counts is one of them.
        switch(genuine=False, attack=None)
        taken = wait_for(lambda: bridge.filter.stats["received"] == state["published"])
        expired_before = bridge.rejections.get("expired", 0)
        switch(attack=lambda: _command(stale(), utime_offset_us=-500_000))
        refused["expired"] = wait_for(
            lambda: bridge.rejections.get("expired", 0) >= expired_before + 5
        )
        # Then the SSM falls silent: the bridge sends STOP and the robot pauses.
        switch(attack=None)
        silent_from = len(reports)
        paused = wait_for(lambda: any(r.paused for r in reports[silent_from:]))
        first = next((i for i in range(silent_from, len(reports)) if reports[i].paused), None)
        assert paused and first is not None
        wait_for(lambda: len(reports) >= first + 10)  # ... and stays paused
    assert moving and taken
    assert refused == dict.fromkeys(("sequence", "invalid", "unauthenticated", "expired"), True)
    assert bridge.rejections.get("invalid", 0) >= 10  # wrong sender
    assert bridge.rejections.get("sequence", 0) >= 5  # replayed sequence
    assert bridge.rejections.get("expired", 0) >= expired_before + 5  # 0.5 s old
    assert bridge.rejections.get("unauthenticated", 0) >= 5  # signed with another key
    assert emulator.stats["cmd_rejected"] == 0  # nothing bad was forwarded
    assert paused and all(r.paused for r in reports[first:])  # silent SSM ⇒ STOP, for good
    assert len(reports) >= first + 10
    assert all(r.num_joints == 7 for r in reports)
    # Every report is signed with the bridge's status key, and with no other.
    assert all(auth.verify(STATUS_KEY, r) for r in reports)
    assert not any(auth.verify(KEY, r) for r in reports)
    stamps = np.array([r.utime for r in reports])
    # Stamps are on the host clock (not from 0): inside the run's wall-clock interval.
    wall_end = time.time()
    assert np.all(np.diff(stamps) > 0)
    assert wall_start - 1e-3 <= stamps[0] / 1e6 and stamps[-1] / 1e6 <= wall_end + 1e-3


def test_scanner_emulator_and_bridge():
    tracker = LaserTracker()
    emulator = ScannerEmulator(
        EmulatedScene([], solids=cell_solids()), tracker.scanners, epoch=time.time()
    )
    bus = lcm.LCM("memq://")
    scans = {name: [] for name in tracker.scanners}
    for name in tracker.scanners:
        bus.subscribe(
            f"SSM_SCAN_{name.upper()}",
            lambda _c, d, n=name: scans[n].append(ssm_lcm.laser_scan_t.decode(d)),
        )
    links = [ScannerLink(name, ("127.0.0.1", s.port)) for name, s in emulator.scanners.items()]
    bridge = ScannerBridge(links, bus, key=SCAN_KEY)
    # Until 25 scans of each scanner have arrived (about 0.7 s of scanning at 37.5 Hz); the
    # deadline only bounds a broken bridge, so a busy machine cannot fail the test.
    deadline = time.monotonic() + DEADLINE
    with Running(Loop(emulator.run), Loop(bridge.run)):
        while time.monotonic() < deadline and min(map(len, scans.values())) < 25:
            bus.handle_timeout(20)

    for name, messages in scans.items():
        assert len(messages) >= 25, name
        metadata = scan_metadata(name, tracker.scanners[name], LcmScans())
        assert all(codecs.validate_scan(m, metadata) is None for m in messages)
        assert all(auth.verify(SCAN_KEY, m) for m in messages)  # signed by the bridge
        ranges = np.array(messages[-1].ranges)
        assert np.isnan(ranges).mean() < 0.05  # the room's walls answer every beam


def test_scanner_bridge_survives_a_hostile_scanner():
    """Garbage, a replayed counter, a device error and a malformed telegram, then good data."""

    params = LaserTracker().scanners["a"]
    server = socket.create_server(("127.0.0.1", 0))
    port = server.getsockname()[1]
    ranges = EmulatedScene([], solids=cell_solids()).scan(params, 0.0, 0)

    def telegram(counter, **kw):
        return cola_a.encode_scan(
            cola_a.scan_from_ranges(
                ranges,
                angle_min=float(beam_angles(params)[0]),
                angle_increment=math.radians(params.resolution_deg),
                scan_counter=counter,
                time_since_startup_us=1000 * counter,
                **kw,
            )
        )

    def hostile():
        server.settimeout(DEADLINE)
        client, _ = server.accept()
        client.recv(1024)  # sEN LMDscandata 1
        for data in (
            b"\x00\xff junk \x03",
            telegram(1),
            telegram(1),  # replay
            telegram(0),
            telegram(2, device_error=True),  # order, error
            b"\x02sSN LMDscandata 1 2 3\x03",
            b"\x02" + b"A" * 2000,  # malformed
            telegram(3),
            telegram(4),
        ):
            client.sendall(data)
            time.sleep(0.01)
        time.sleep(0.3)
        client.close()
        server.close()

    bus = lcm.LCM("memq://")
    got = []
    bus.subscribe("SSM_SCAN_A", lambda _c, d: got.append(ssm_lcm.laser_scan_t.decode(d)))
    bridge = ScannerBridge([ScannerLink("a", ("127.0.0.1", port))], bus, reconnect=5.0)
    thread = threading.Thread(target=hostile)
    thread.start()
    # Until the scanner has sent everything and closed, and the bridge has read it all
    # (it drops the link at the end of the data); the duration bounds a broken bridge.
    link = bridge.links["a"]
    bridge.run(DEADLINE, stop=lambda: not thread.is_alive() and link.sock is None)
    thread.join(JOIN)
    assert not thread.is_alive()
    bus.handle_timeout(10)
    while bus.handle_timeout(0) > 0:
        pass
    stats = bridge.stats()["a"]
    assert [m.valid for m in got] == [True, False, True, True]
    assert stats["out_of_sequence"] == 2 and stats["rejected"] >= 2
    assert stats["device_errors"] == 1


# --------------------------------------------------------------------------
# The robot bridge's side of the session handshake, against a scripted controller.


class _Controller:
    """A scripted controller on 127.0.0.1: accepts the bridge, sends what the test says,
    and collects the bridge's frames. Its clock reads `epoch_us` + its monotonic µs."""

    def __init__(self, epoch_us=7_000_000_000):
        self.server = socket.create_server(("127.0.0.1", 0))
        self.port = self.server.getsockname()[1]
        self.epoch_us = epoch_us
        self.sock = None
        self.parser = rp.FrameParser()
        self.commands: list[tuple[int, RobotCommand]] = []  # (controller µs at receipt, CMD)
        self.accepted = threading.Event()

    def now_us(self) -> int:
        return self.epoch_us + time.monotonic_ns() // 1000

    def run(self, stop):
        self.server.settimeout(0.05)
        while self.sock is None and not stop():
            try:
                self.sock, _ = self.server.accept()
            except TimeoutError:
                continue
            self.sock.settimeout(0.05)
            self.accepted.set()
        while not stop():
            try:
                data = self.sock.recv(65536)
            except TimeoutError:
                continue
            except OSError:
                break
            if not data:
                break
            received = self.now_us()
            for message in self.parser.feed(data):
                if isinstance(message, RobotCommand):
                    self.commands.append((received, message))
        self.server.close()
        if self.sock is not None:
            self.sock.close()

    def send(self, message) -> None:
        self.sock.sendall(rp.encode(message))


def _bridge_to(controller, bus, **config):
    return RobotBridge(
        RobotBridgeConfig(robot_address=("127.0.0.1", controller.port), key=KEY, **config), bus
    )


def test_bridge_sends_no_cmd_before_the_hello_and_stamps_on_the_controller_clock():
    controller = _Controller()
    bus = lcm.LCM("memq://")
    bridge = _bridge_to(controller, bus, handshake_timeout=DEADLINE)
    with Running(Loop(controller.run), Loop(bridge.run)):
        assert controller.accepted.wait(DEADLINE)
        # Connected, no HLO yet: the bridge waits (it has refreshed nothing).
        wait_for(lambda: bridge.stats["connects"] == 1 and bridge.sock is not None)
        quiet = [bridge.stats["cmd_sent"], len(controller.commands)]
        session = new_session()
        controller.send(rp.Hello(session, controller.now_us()))
        got = wait_for(lambda: len(controller.commands) >= 5)
    assert quiet == [0, 0]
    assert got and bridge.stats["handshakes"] == 1
    for received_us, command in controller.commands:
        assert command.session == session
        assert rp.command_authentic(KEY, command)
        assert command.send_utime <= received_us  # never ahead of the controller's clock
    assert [c.sequence for _, c in controller.commands[:5]] == [0, 1, 2, 3, 4]


@pytest.mark.parametrize("script", ["no hello", "two hellos"])
def test_bridge_drops_a_link_without_a_proper_handshake(script):
    controller = _Controller()
    bus = lcm.LCM("memq://")
    bridge = _bridge_to(controller, bus, handshake_timeout=0.2, reconnect=DEADLINE)
    with Running(Loop(controller.run), Loop(bridge.run)):
        assert controller.accepted.wait(DEADLINE)
        if script == "two hellos":
            controller.send(rp.Hello(new_session(), controller.now_us()))
            controller.send(rp.Hello(new_session(), controller.now_us()))
        dropped = wait_for(lambda: bridge.stats["handshake_failures"] == 1)
    assert dropped and bridge.sock is None
    assert all(command.command == Command.STOP for _, command in controller.commands)


def _pos(sequence, controller_us, joints):
    return rp.PositionReport(
        sequence=sequence,
        controller_utime=controller_us,
        tcp_xyz=(0.1, 0.2, 1.0),
        tcp_rpy=(0.0, 0.0, 0.0),
        turns=(0, 0, 0),
        joint_position=joints,
    )


def test_bridge_refuses_a_report_beyond_the_joint_limits():
    """A POS whose joint 3 lies 0.5 rad beyond its limit is not published (counted);
    one within the margin is."""
    limits = ((-2.1, 2.1),) + ((-2.6, 2.6),) * 6
    controller = _Controller()
    bus = lcm.LCM("memq://")
    published = []
    bus.subscribe(
        "SSM_ROBOT_STATUS", lambda _c, d: published.append(ssm_lcm.robot_status_t.decode(d))
    )
    bridge = _bridge_to(
        controller, bus, joint_limits=limits, joint_margin=0.05, handshake_timeout=DEADLINE
    )
    within = (2.14, 0.0, 0.0, -2.64, 0.0, 0.0, 0.0)
    beyond = (0.0, 0.0, 0.0, 3.1, 0.0, 0.0, 0.0)
    with Running(Loop(controller.run), Loop(bridge.run)):
        assert controller.accepted.wait(DEADLINE)
        controller.send(rp.Hello(new_session(), controller.now_us()))
        for sequence, joints in enumerate((within, beyond, beyond, within)):
            controller.send(_pos(sequence, controller.now_us(), joints))
        read = wait_for(lambda: bridge.stats["pos_received"] == 4)
        wait_for(lambda: bus.handle_timeout(10) >= 0 and len(published) >= 2)
    assert read and bridge.stats["pos_refused"] == 2
    assert [tuple(m.joint_position) for m in published] == [within, within]


def test_controller_clock_is_a_lower_bound_that_follows_the_fastest_frame():
    clock = ControllerClock(window=1.0)
    assert clock.now_us(0.0) is None
    # The controller's clock reads 5 s + local time; frames arrive 3, 1 and 2 ms late.
    for local, delay in ((0.0, 0.003), (0.1, 0.001), (0.2, 0.002)):
        clock.observe(round((5.0 + local - delay) * 1e6), local)
    truth = round((5.0 + 0.25) * 1e6)
    assert clock.now_us(0.25) == truth - 1_000  # the 1 ms frame gives the tightest bound
    assert clock.now_us(0.25) <= truth
    # After the window, only frames of the last second count (the latest always does).
    assert clock.now_us(1.15) == round((5.0 + 1.15) * 1e6) - 2_000
    clock.reset()
    assert clock.now_us(2.0) is None
