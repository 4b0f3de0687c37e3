"""Attacks on the hardware path: the robot stays stopped (or stops) in every one.

* spoofed RESUMEs on the command channel while the real SSM says STOP
  (with authentication, and without it: stop-wins alone must hold);
* the lock-out packet (sequence 2^63 - 1);
* a robot that stops reading (bounded bridge outbox);
* idle and flooding clients of the robot controller's server;
* unsigned CMD frames to a keyed robot controller;
* the speed cap of a RESUME reaches the robot.
"""

import math
import select
import socket
import threading
import time

from hypothesis import given, settings
from hypothesis import strategies as st
import lcm
import pytest

from hardware import auth
from hardware.command_filter import CommandFilter, FilterConfig
from hardware.emulation import CommandGate, EmulatedRobot
from hardware.lcmtypes.generated import ssm_lcm
from hardware.robot_bridge import RobotBridge, RobotBridgeConfig
from hardware.robot_emulator import RobotEmulator
from hardware.robot_protocol import (
    AckReason,
    FrameParser,
    Hello,
    RobotCommand,
    encode,
    new_session,
    sign_command,
)
from ssm_diagram.models import make_robot_plant
from ssm_diagram.scenario import load_scenario
from systems.formats import Command, StopReason
from systems.robot.kinematics import RobotKinematics
from tests.helpers.device_threads import DEADLINE, Loop, Running, every, wait_for

KEY = bytes(range(1, 33))
OTHER_KEY = bytes(32)


def _msg(
    sequence,
    command=Command.RESUME,
    *,
    utime=1_000_000,
    sender="ssm",
    key=KEY,
    limit=None,
    reason=StopReason.NONE,
):
    msg = ssm_lcm.ssm_command_t()
    msg.utime, msg.sequence, msg.sender_id, msg.command = utime, sequence, sender, int(command)
    msg.speed_limit = (math.inf if command == Command.RESUME else 0.0) if limit is None else limit
    msg.reason = int(reason)
    return auth.sign(key, msg)


def _filter(key=KEY, **kw):
    return CommandFilter(FilterConfig(key=key, **kw))


# --------------------------------------------------------------------------
# Authentication and stop-wins, in simulated time (the bridge's own filter).


@pytest.mark.parametrize("authenticated", [True, False])
def test_spoofed_resume_never_overrides_the_ssm_stop(authenticated):
    """The SSM says STOP at 50 Hz; a local process says RESUME, sender 'ssm',
    sequence 2^62 + k, at 200 Hz for 3 s. The robot side never resumes."""
    f = _filter(KEY if authenticated else None)
    real, forged = 1_000, 1 << 62
    t, resumed = 0.0, []
    for step in range(600):  # 3 s in 5 ms steps
        t = step * 0.005
        us = round(t * 1e6)
        if step % 4 == 0:
            f.offer(
                _msg(real, Command.STOP, utime=us, reason=StopReason.SEPARATION).encode(),
                now=t,
                host_us=us,
            )
            real += 1
        spoof = _msg(forged + step, utime=us, key=OTHER_KEY if authenticated else KEY)
        current = f.offer(spoof.encode(), now=t, host_us=us)
        resumed.append(current.command != Command.STOP)
        resumed.append(f.current_at(t).command != Command.STOP)
    assert not any(resumed)
    if authenticated:
        assert f.stats["unauthenticated"] == 600
    else:
        assert f.stats["held"] + f.rejections.get("sequence", 0) == 600


def test_resume_releases_only_after_the_hold_and_newer_than_the_stop():
    f = _filter(stop_hold=0.2)
    f.offer(_msg(1, Command.STOP, utime=0).encode(), now=0.0, host_us=0)
    assert (
        f.offer(_msg(2, utime=50_000).encode(), now=0.05, host_us=50_000).command == Command.STOP
    )  # inside the hold
    f.offer(_msg(3, utime=150_000).encode(), now=0.15, host_us=150_000)
    assert (
        f.offer(_msg(4, utime=210_000).encode(), now=0.21, host_us=210_000).command
        == Command.RESUME
    )
    # A RESUME stamped before the newest authenticated STOP never releases.
    f.offer(_msg(5, Command.STOP, utime=400_000).encode(), now=0.30, host_us=400_000)
    assert (
        f.offer(_msg(6, utime=399_000).encode(), now=0.55, host_us=420_000).command == Command.STOP
    )
    # An unauthenticated STOP still stops (stopping is always safe).
    f.offer(_msg(7, utime=600_000).encode(), now=0.8, host_us=600_000)
    assert f.current.command == Command.RESUME
    assert (
        f.offer(
            _msg(8, Command.STOP, key=OTHER_KEY, utime=610_000).encode(), now=0.81, host_us=610_000
        ).command
        == Command.STOP
    )
    assert f.stats["stop_from_rejected"] == 1


@settings(max_examples=300, deadline=None)
@given(
    st.lists(
        st.tuples(
            st.sampled_from(["stop", "resume", "spoof", "garbage", "silence"]),
            st.floats(0.001, 0.08),
        ),
        min_size=1,
        max_size=60,
    ),
    st.booleans(),
)
def test_stop_wins_property(events, authenticated):
    """Whatever arrives, the current command is STOP within stop_hold of any STOP claim."""
    f = _filter(KEY if authenticated else None, stop_hold=0.2)
    t, sequence, last_stop = 0.0, 10, -math.inf
    for kind, dt in events:
        t += dt
        us = round(t * 1e6)
        if kind == "stop":
            f.offer(_msg(sequence, Command.STOP, utime=us).encode(), now=t, host_us=us)
            last_stop = t
        elif kind == "resume":
            f.offer(_msg(sequence, utime=us).encode(), now=t, host_us=us)
        elif kind == "spoof":
            data = _msg(sequence + (1 << 40), utime=us, key=OTHER_KEY).encode()
            current = f.offer(data, now=t, host_us=us)
            assert authenticated or current is not None
        elif kind == "garbage":
            f.offer(b"\x00" * 5, now=t, host_us=us)
        sequence += 1
        current = f.current_at(t)
        if t - last_stop < 0.2:
            assert current.command == Command.STOP
        if authenticated and current.command != Command.STOP:
            assert f.stats["accepted"] > 0


# --------------------------------------------------------------------------
# The lock-out packet.


@pytest.mark.parametrize("authenticated", [True, False])
def test_lock_out_packet_is_rejected_and_counted(authenticated):
    f = _filter(KEY if authenticated else None)
    for k in range(5):
        f.offer(_msg(100 + k, utime=k * 20_000).encode(), now=k * 0.02, host_us=k * 20_000)
    bad = _msg((1 << 63) - 1, utime=100_000, key=OTHER_KEY if authenticated else KEY)
    f.offer(bad.encode(), now=0.1, host_us=100_000)
    assert f.current.command == Command.RESUME  # not adopted ...
    f.offer(_msg(105, utime=120_000).encode(), now=0.12, host_us=120_000)
    assert f.stats["accepted"] == 6  # ... the real SSM goes on
    if authenticated:
        assert f.rejections == {"unauthenticated": 1}
    else:
        assert f.rejections == {"sequence": 1} and f.guard.jumps == 1


def test_a_jump_by_a_key_holder_locks_out_for_the_stale_timeout_at_most():
    """Even an authentic jump (a restarted SSM, or a forger with the key) cannot lock
    the stream out: the sequence memory goes once the stream is stale."""
    f = _filter(stale_after=0.1)
    f.offer(_msg(5, utime=0).encode(), now=0.0, host_us=0)
    f.offer(_msg(5 + 20_000, utime=300_000).encode(), now=0.3, host_us=300_000)  # reset
    assert f.stats["sequence_resets"] == 1 and f.current.command == Command.RESUME
    t = 0.3
    while (
        f.offer(_msg(6, utime=round(t * 1e6)).encode(), now=t, host_us=round(t * 1e6)).command
        != Command.RESUME
        or t < 0.31
    ):
        t += 0.02
        assert t < 0.6, "locked out"


def test_gate_refuses_a_forged_jump_and_another_connections_resume():
    gate = CommandGate("ssm", deadman=0.25)
    sessions = {stream: gate.open_session(stream, 0.0).session for stream in ("bridge", "intruder")}

    def cmd(seq, now, stream, command=Command.RESUME):
        return RobotCommand(
            sequence=seq,
            send_utime=round(now * 1e6),
            sender_id="ssm",
            command=command,
            speed_limit=math.inf if command == Command.RESUME else 0.0,
            reason=StopReason.NONE,
            hold_us=200_000,
            session=sessions[stream],
        )

    def offer(seq, now, stream, command=Command.RESUME):
        return gate.offer(cmd(seq, now, stream, command), now, stream)

    assert offer(0, 0.0, "bridge").accepted
    assert offer(10**6, 0.02, "bridge").reason == AckReason.ORDER  # jump > max_gap
    assert offer(1, 0.03, "bridge").accepted  # not locked out
    assert offer(2, 0.04, "bridge", Command.STOP).accepted
    assert offer(5, 0.05, "intruder").reason == AckReason.HOLD  # stop wins
    assert gate.vector(0.06)[0] == Command.STOP
    assert offer(3, 0.07, "bridge").accepted  # the SSM's own


# --------------------------------------------------------------------------
# Over TCP. Every device loop runs in its own thread until the test has seen what it
# waits for (tests.helpers.device_threads): a busy machine makes these tests slower, and a
# late SSM message only stops the robot for a moment (which is right).


@pytest.fixture(scope="module")
def robot_parts():
    interface = load_scenario("static_iso13855").interface
    return interface, RobotKinematics(make_robot_plant())


class _Ssm:
    """The SSM publishing on the bus every `period` from its own thread (an every() Loop).

    ``command`` and ``kw`` may be changed while it runs; ``published`` counts messages."""

    def __init__(self, bus, sequence=100, command=Command.RESUME, period=0.02, **kw):
        self.bus, self.sequence, self.command, self.kw = bus, sequence, command, kw
        self.published = 0
        self.loop = every(period, self.publish, name="ssm")

    def publish(self):
        reason = StopReason.SEPARATION if self.command == Command.STOP else StopReason.NONE
        msg = _msg(
            self.sequence, self.command, utime=time.time_ns() // 1000, reason=reason, **self.kw
        )
        self.bus.publish("SSM_COMMAND", msg.encode())
        self.sequence += 1
        self.published += 1


def _moving(robot):
    return abs(robot.core.velocity) > 0.3


def test_stalled_robot_bounds_the_outbox_and_drops_the_link():
    server = socket.socket()
    server.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
    server.bind(("127.0.0.1", 0))
    server.listen(1)
    accepted = []

    def accept():
        # A controller that says HLO, then never reads.
        sock, _ = server.accept()
        accepted.append(sock)
        sock.sendall(encode(Hello(new_session(), 0)))

    threading.Thread(target=accept, daemon=True).start()
    bus = lcm.LCM("memq://")
    config = RobotBridgeConfig(
        robot_address=("127.0.0.1", server.getsockname()[1]),
        key=KEY,
        refresh=0.0005,
        max_outbox=16 * 1024,
        reconnect=10.0,
        send_buffer=4096,
    )
    bridge = RobotBridge(config, bus)
    ssm = _Ssm(bus, 10, period=0.001, limit=0.5)
    try:
        with Running(Loop(bridge.run), ssm.loop):
            # The robot never reads: the bridge's outbox fills up until it drops the link.
            overflowed = wait_for(lambda: bridge.stats["outbox_overflows"] >= 1)
    finally:
        server.close()
    assert overflowed and accepted
    assert bridge.stats["max_outbox_bytes"] <= config.max_outbox
    assert bridge.sock is None or bridge.outbox_bytes <= config.max_outbox


def test_bridge_forwards_the_speed_cap_of_a_resume(robot_parts):
    interface, kinematics = robot_parts
    robot = EmulatedRobot(interface, kinematics)
    emulator = RobotEmulator(robot, port=0)
    bus = lcm.LCM("memq://")
    frames, resumes_sent = [], []
    bridge = RobotBridge(
        RobotBridgeConfig(robot_address=("127.0.0.1", emulator.port), key=KEY),
        bus,
        on_cmd_sent=lambda current, frame: (
            frames.append(frame),
            resumes_sent.append(current.command == Command.RESUME),
        ),
    )

    def capped():
        command = robot.gate.command
        return command is not None and command.command == Command.RESUME and sum(resumes_sent) >= 5

    with Running(Loop(emulator.run), Loop(bridge.run), _Ssm(bus, limit=0.35).loop):
        reached = wait_for(capped)  # the robot acts on a capped RESUME
        acted_on = robot.gate.command
    parser = FrameParser()
    commands = [m for f in frames for m in parser.feed(f) if isinstance(m, RobotCommand)]
    resumes = [c for c in commands if c.command == Command.RESUME]
    assert reached and acted_on.speed_limit == 0.35
    assert len(resumes) >= 5 and all(c.speed_limit == 0.35 for c in resumes)
    assert robot.gate.command is None or robot.gate.command.speed_limit in (0.0, 0.35)


def _connect(port, timeout=1.0):
    return socket.create_connection(("127.0.0.1", port), timeout=timeout)


def _read_hello(sock) -> Hello:
    """The HLO a controller opens a connection with."""
    parser = FrameParser()
    sock.settimeout(DEADLINE)
    while True:
        data = sock.recv(4096)
        assert data, "the controller closed the connection before its HLO"
        for message in parser.feed(data):
            if isinstance(message, Hello):
                return message


class _Intruder:
    """A local process on the controller's port. It reads its own connection's HLO, so
    its frames carry that connection's nonce and a fresh send time on the controller's
    clock: all it lacks is the key."""

    def __init__(self, port):
        self.sock = _connect(port)
        self.hello = _read_hello(self.sock)
        self.read_at = time.monotonic()
        self.sequence = 0

    def frame(self, command=Command.RESUME, *, key=None) -> bytes:
        elapsed_us = round((time.monotonic() - self.read_at) * 1e6)
        unsigned = RobotCommand(
            sequence=self.sequence,
            send_utime=self.hello.controller_utime + elapsed_us,
            sender_id="ssm",
            command=command,
            speed_limit=math.inf if command == Command.RESUME else 0.0,
            reason=StopReason.NONE,
            hold_us=200_000,
            session=self.hello.session,
        )
        self.sequence += 1
        return encode(sign_command(key, unsigned))

    def send(self, command=Command.RESUME, *, key=None) -> None:
        self.sock.sendall(self.frame(command, key=key))

    def close(self) -> None:
        self.sock.close()


def test_idle_and_flooding_clients_do_not_close_out_the_bridge(robot_parts):
    """An idle connection that came first, then 200 connections at 4 slots: the bridge
    keeps commanding the robot, and the connections that never sent a CMD are closed
    to make room for the next.

    The SSM publishes from its own thread throughout, and every phase waits for an
    event instead of a fixed wall-clock budget, so a busy machine only makes the test
    slower: a late SSM message may stop the robot for a moment (which is right), and
    the robot must then be running again after the flood. The idle timeout is one only
    a broken bridge stays silent for (a bridge thread a busy machine delays would be
    closed after a short one); the starved-emulator test checks the idle timeout."""
    interface, kinematics = robot_parts
    robot = EmulatedRobot(interface, kinematics)
    emulator = RobotEmulator(robot, port=0, max_clients=4, idle_timeout=DEADLINE / 2)
    bus = lcm.LCM("memq://")
    bridge = RobotBridge(  # an emulator the flood delays still says HLO in time
        RobotBridgeConfig(
            robot_address=("127.0.0.1", emulator.port), key=KEY, handshake_timeout=DEADLINE / 2
        ),
        bus,
    )
    flood = []
    with Running(Loop(emulator.run)) as devices:
        idle = _connect(emulator.port)  # holds a slot, never talks
        wait_for(lambda: len(emulator.clients) == 1)
        for loop in (Loop(bridge.run), _Ssm(bus).loop):
            devices.loops.append(loop.start())
        try:
            moving = wait_for(lambda: _moving(robot))
            accepted_before = robot.gate.accepted
            for _ in range(200):
                try:
                    # A busy emulator accepts late: the connection waits for it.
                    flood.append(_connect(emulator.port, timeout=DEADLINE / 2))
                except OSError:
                    break
            accepted_during = robot.gate.accepted
            # The bridge keeps commanding it; the flood is evicted or times out (once the
            # emulator has taken every connection of the flood from its backlog).
            wait_for(lambda: emulator.stats["connections"] >= 2 + len(flood))
            wait_for(lambda: robot.gate.accepted > accepted_before + 10)
            moving_after = wait_for(lambda: _moving(robot))
            accepted_after = robot.gate.accepted
        finally:
            for sock in [*flood, idle]:
                sock.close()
    stats = emulator.stats
    assert moving and moving_after  # the robot kept running
    assert accepted_during >= accepted_before
    assert accepted_after > accepted_before + 10  # the bridge kept commanding it
    # Closed to make room or as idle, or dropped when the kernel had reset them in the
    # backlog (the emulator's HLO to them fails): none stays to close the bridge out.
    closed = stats["idle_closed"] + stats["evicted"] + stats["send_failures"]
    assert closed >= 150, stats
    assert len(flood) >= 150
    assert bridge.stats["connects"] == 1  # never closed out


def test_a_starved_emulator_reads_a_client_before_closing_it_as_idle(robot_parts):
    """The emulator's loop is late (a busy machine): a client whose CMD is waiting in the
    socket is not idle, one that sent nothing is closed."""
    interface, kinematics = robot_parts
    now = [0.0]
    emulator = RobotEmulator(
        EmulatedRobot(interface, kinematics), port=0, idle_timeout=0.3, clock=lambda: now[0]
    )
    talking, silent = _connect(emulator.port), _connect(emulator.port)
    try:
        assert wait_for(lambda: emulator.accept() or len(emulator.clients) == 2)
        hello = _read_hello(talking)
        talking.sendall(  # sent when the emulator's clock will read 1 s
            encode(
                RobotCommand(
                    sequence=0,
                    send_utime=1_000_000,
                    sender_id="ssm",
                    command=Command.RESUME,
                    speed_limit=math.inf,
                    session=hello.session,
                )
            )
        )
        (server_side,) = [s for s in emulator.clients if s.getpeername() == talking.getsockname()]
        assert wait_for(lambda: select.select([server_side], [], [], 0)[0])
        now[0] = 1.0  # more than idle_timeout since the emulator last looked
        emulator.tick()
        assert list(emulator.clients) == [server_side]
        assert emulator.stats["idle_closed"] == 1 and emulator.stats["cmd_accepted"] == 1
    finally:
        talking.close()
        silent.close()
        emulator.server.close()


def test_an_intruder_connection_cannot_resume_a_stopped_robot(robot_parts):
    """The robot runs; then the SSM says STOP while another connection sends in-sequence
    RESUMEs at 50 Hz. Once the robot has paused it never resumes, and the intruder's
    RESUMEs are refused (HOLD: a STOP of another connection holds).

    The bridge's CMD hold is the protocol's longest (60 s), so that a bridge thread a
    busy machine delays for more than a hold cannot let the intruder in: the property
    under test is the robot's cross-connection stop hold, not the bridge's refresh rate."""
    interface, kinematics = robot_parts
    robot = EmulatedRobot(interface, kinematics)
    emulator = RobotEmulator(robot, port=0, idle_timeout=DEADLINE / 2)  # the intruder is never idle
    bus = lcm.LCM("memq://")
    bridge = RobotBridge(
        RobotBridgeConfig(
            robot_address=("127.0.0.1", emulator.port),
            key=KEY,
            hold_us=60_000_000,
        ),
        bus,
    )
    ssm = _Ssm(bus)
    resumed, sent = [], [0]

    def intrude():
        intruder.send()
        sent[0] += 1
        if paused_at:
            resumed.append(not robot.core.paused)

    paused_at = []
    with Running(Loop(emulator.run), Loop(bridge.run), ssm.loop):
        moving = wait_for(lambda: _moving(robot))
        ssm.command = Command.STOP  # the SSM stops, the intruder resumes
        intruder = _Intruder(emulator.port)
        with Running(every(0.02, intrude, name="intruder")):
            paused = wait_for(lambda: robot.core.paused)
            paused_at.append(sent[0])
            wait_for(  # a resume fails the test at once
                lambda: (
                    any(resumed) or (len(resumed) >= 30 and robot.gate.rejected.get("HOLD", 0) > 10)
                )
            )
        intruder.close()
    assert moving and paused
    assert len(resumed) >= 30 and not any(resumed)
    assert robot.gate.rejected.get("HOLD", 0) > 10


def test_a_keyed_robot_refuses_unsigned_cmds_even_with_no_bridge_connected(robot_parts):
    """The bridge signs its CMD frames; once it has gone, a local process connects and
    sends well-formed, in-sequence, fresh RESUMEs with its own connection's nonce
    (unsigned, or signed with another key)."""
    interface, kinematics = robot_parts
    robot = EmulatedRobot(interface, kinematics, key=KEY)
    emulator = RobotEmulator(robot, port=0, idle_timeout=DEADLINE / 2)  # the intruder is never idle
    bus = lcm.LCM("memq://")
    bridge = RobotBridge(
        RobotBridgeConfig(robot_address=("127.0.0.1", emulator.port), key=KEY), bus
    )
    forged_key = bytes(32)
    running = []
    watching = []

    def intrude():
        intruder.send()
        intruder.send(key=forged_key)
        if watching:
            running.append(not robot.core.paused)

    with Running(Loop(emulator.run)):
        bridge_loop, ssm = Loop(bridge.run).start(), _Ssm(bus).loop.start()
        moving = wait_for(lambda: _moving(robot))  # the bridge's signed CMDs work
        ssm.stop()
        bridge_loop.stop()
        intruder = _Intruder(emulator.port)
        with Running(every(0.02, intrude, name="intruder")):
            paused = wait_for(lambda: robot.core.paused)  # nothing releases it afterwards
            watching.append(True)
            wait_for(
                lambda: (
                    any(running)
                    or (len(running) >= 25 and robot.gate.rejected.get("AUTH", 0) >= 50)
                )
            )
        intruder.close()
    assert moving and paused
    assert len(running) >= 25 and not any(running)
    assert robot.gate.rejected.get("AUTH", 0) >= 50


# --------------------------------------------------------------------------
# Recorded CMD frames replayed over TCP: on a new connection, and late on the same one.

REPLAYED = 61  # RESUME frames in the recording
REPLAY_PERIOD = 0.025  # s between two replayed frames


class _Watch:
    """Samples the emulated robot every 5 ms from its own thread (an every() Loop)."""

    def __init__(self, robot):
        self.robot = robot
        self.samples: list[tuple[bool, float]] = []  # (paused, rail velocity)
        self.loop = every(0.005, self.sample, name="watch")

    def sample(self):
        self.samples.append((self.robot.core.paused, self.robot.core.velocity))

    def figures(self) -> tuple[float, float]:
        """(% of samples at rest, % of samples released)."""
        n = max(1, len(self.samples))
        at_rest = sum(1 for _, v in self.samples if v == 0.0)
        released = sum(1 for paused, _ in self.samples if not paused)
        return 100.0 * at_rest / n, 100.0 * released / n


def _replay(emulator, robot, frames, send) -> dict:
    """Sends `frames` one every REPLAY_PERIOD with send(frame), watching the robot until
    the emulator has read every one and then 0.3 s more of its own clock."""
    accepted_before = emulator.stats["cmd_accepted"]
    received_before = emulator.stats["cmd_received"]
    pending = list(frames)

    def next_frame():
        if pending:
            send(pending.pop(0))

    watch = _Watch(robot)
    with Running(watch.loop):
        with Running(every(REPLAY_PERIOD, next_frame, name="replay")):
            read = wait_for(
                lambda: (
                    not pending and emulator.stats["cmd_received"] >= received_before + len(frames)
                )
            )
        until = emulator.now() + 0.3
        wait_for(lambda: robot.time >= until)
    at_rest, released = watch.figures()
    return {
        "read": read,
        "replayed": len(frames),
        "accepted": emulator.stats["cmd_accepted"] - accepted_before,
        "at_rest_pct": at_rest,
        "released_pct": released,
        "samples": len(watch.samples),
    }


def _at_rest(robot):
    return robot.core.paused and robot.core.velocity == 0.0


def _is_resume(frame: bytes) -> bool:
    return b",CMD," in frame and b",RESUME," in frame


def test_recorded_resumes_replayed_on_a_new_connection_never_release_the_robot(robot_parts):
    """The bridge's signed RESUME frames are recorded; the bridge goes, the robot stops;
    a local process connects and replays the recording. The frames carry the bridge's
    session (its connection's nonce), so every one is refused and the robot stays at rest."""
    interface, kinematics = robot_parts
    robot = EmulatedRobot(interface, kinematics, key=KEY)
    emulator = RobotEmulator(robot, port=0, idle_timeout=DEADLINE / 2)
    bus = lcm.LCM("memq://")
    recorded = []
    bridge = RobotBridge(
        RobotBridgeConfig(robot_address=("127.0.0.1", emulator.port), key=KEY),
        bus,
        on_cmd_sent=lambda current, frame: recorded.append(frame) if _is_resume(frame) else None,
    )
    with Running(Loop(emulator.run)):
        bridge_loop, ssm = Loop(bridge.run).start(), _Ssm(bus).loop.start()
        moving = wait_for(lambda: _moving(robot) and len(recorded) >= REPLAYED)
        ssm.stop()
        bridge_loop.stop()
        stopped = wait_for(lambda: _at_rest(robot))
        attacker = _connect(emulator.port)
        try:
            figures = _replay(emulator, robot, recorded[:REPLAYED], attacker.sendall)
        finally:
            attacker.close()
    assert moving and stopped and figures["read"]
    summary = (
        f"{figures['accepted']} of {figures['replayed']} replayed frames accepted, robot at rest "
        f"in {figures['at_rest_pct']:.0f} % and released in {figures['released_pct']:.0f} % "
        f"of {figures['samples']} samples"
    )
    assert figures["accepted"] == 0, summary
    assert figures["at_rest_pct"] == 100.0 and figures["released_pct"] == 0.0, summary
    assert robot.gate.rejected.get("SESSION", 0) == REPLAYED, robot.gate.rejected


class _Relay:
    """A TCP relay between the bridge and the robot controller (a process in the middle,
    or a backlog in a socket buffer): it forwards the bridge's frames, or holds them back
    while ``holding``; what the controller sends is forwarded while the bridge is there.
    Its connection to the controller outlives the bridge's."""

    def __init__(self, robot_port):
        self.server = socket.create_server(("127.0.0.1", 0))
        self.port = self.server.getsockname()[1]
        self.robot_port = robot_port
        self.holding = False
        self.held: list[bytes] = []
        self.forwarded: list[bytes] = []
        self.upstream: socket.socket | None = None
        self.bridge_gone = threading.Event()
        self.loop = Loop(self.run, name="relay")

    def run(self, stop):
        self.server.settimeout(0.05)
        bridge = None
        while bridge is None and not stop():
            try:
                bridge, _ = self.server.accept()
            except TimeoutError:
                continue
        if bridge is None:
            return
        self.upstream = _connect(self.robot_port)
        pending = b""
        sockets = [bridge, self.upstream]
        while not stop():
            ready, _, _ = select.select(sockets, [], [], 0.05)
            for sock in ready:
                try:
                    data = sock.recv(65536)
                except OSError:
                    data = b""
                if sock is self.upstream:
                    if not data:
                        return
                    if bridge is not None:
                        try:
                            bridge.sendall(data)
                        except OSError:
                            pass
                    continue
                if not data:  # the bridge has gone; the controller connection stays
                    sockets.remove(bridge)
                    bridge.close()
                    bridge = None
                    self.bridge_gone.set()
                    continue
                pending += data
                *frames, pending = pending.split(b"\n")
                for frame in frames:
                    frame += b"\n"
                    if self.holding:
                        self.held.append(frame)
                    else:
                        self.forwarded.append(frame)
                        self.upstream.sendall(frame)
        if bridge is not None:
            bridge.close()
        self.upstream.close()
        self.server.close()


def test_held_back_resumes_sent_late_on_the_same_connection_never_release_the_robot(robot_parts):
    """A relay holds the bridge's frames back, in sequence and never delivered, until the
    bridge has gone and the robot has stopped, then sends them on the bridge's own
    connection. They are older than the controller's age limit: every one is refused.
    The frames it did forward, sent again, are replays of their sequences."""
    interface, kinematics = robot_parts
    robot = EmulatedRobot(interface, kinematics, key=KEY)
    emulator = RobotEmulator(robot, port=0, idle_timeout=DEADLINE / 2)
    relay = _Relay(emulator.port)
    bus = lcm.LCM("memq://")
    bridge = RobotBridge(RobotBridgeConfig(robot_address=("127.0.0.1", relay.port), key=KEY), bus)
    with Running(Loop(emulator.run), relay.loop):
        bridge_loop, ssm = Loop(bridge.run).start(), _Ssm(bus).loop.start()
        moving = wait_for(lambda: _moving(robot) and sum(map(_is_resume, relay.forwarded)) >= 20)
        relay.holding = True
        held = wait_for(lambda: sum(map(_is_resume, relay.held)) >= REPLAYED)
        ssm.stop()
        bridge_loop.stop()
        gone = relay.bridge_gone.wait(DEADLINE)
        last_held = emulator.now()
        stopped = wait_for(lambda: _at_rest(robot) and emulator.now() > last_held + 0.1)
        late = [f for f in relay.held if _is_resume(f)][:REPLAYED]
        figures = _replay(emulator, robot, late, relay.upstream.sendall)
        replays = [f for f in relay.forwarded if _is_resume(f)][-REPLAYED:]
        again = _replay(emulator, robot, replays, relay.upstream.sendall)
    assert moving and held and gone and stopped and figures["read"] and again["read"]
    for name, f in (("held-back", figures), ("forwarded", again)):
        summary = (
            f"{f['accepted']} of {f['replayed']} {name} frames accepted late, robot at rest "
            f"in {f['at_rest_pct']:.0f} % and released in {f['released_pct']:.0f} % "
            f"of {f['samples']} samples"
        )
        assert f["accepted"] == 0, summary
        assert f["at_rest_pct"] == 100.0 and f["released_pct"] == 0.0, summary
    assert robot.gate.rejected.get("STALE", 0) >= REPLAYED, robot.gate.rejected
