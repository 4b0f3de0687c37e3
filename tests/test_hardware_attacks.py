"""Attacks on the hardware path: the robot stays stopped (or stops) in every one.

* spoofed RESUMEs on the command channel while the real SSM says STOP
  (with authentication, and without it: stop-wins alone must hold);
* the lock-out packet (sequence 2^63 - 1);
* a robot that stops reading (bounded bridge outbox);
* idle and flooding clients of the robot controller's server;
* unsigned CMD frames to a keyed robot controller;
* the speed cap of a RESUME reaches the robot.
"""

import dataclasses as dc
import math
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
from hardware.robot_protocol import AckReason, FrameParser, RobotCommand, encode, sign_command
import robot_models
from ssm_diagram.models import make_robot_plant
from ssm_diagram.scenario import load_scenario
from systems.formats import Command, StopReason
from systems.robot_kinematics import RobotKinematics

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

    def cmd(seq, command=Command.RESUME):
        return RobotCommand(
            sequence=seq,
            sender_utime=0,
            sender_id="ssm",
            command=command,
            speed_limit=math.inf if command == Command.RESUME else 0.0,
            reason=StopReason.NONE,
            hold_us=200_000,
        )

    assert gate.offer(cmd(0), 0.0, "bridge").accepted
    assert gate.offer(cmd(10**6), 0.02, "bridge").reason == AckReason.ORDER  # jump > max_gap
    assert gate.offer(cmd(1), 0.03, "bridge").accepted  # not locked out
    assert gate.offer(cmd(2, Command.STOP), 0.04, "bridge").accepted
    assert gate.offer(cmd(5), 0.05, "intruder").reason == AckReason.HOLD  # stop wins
    assert gate.vector(0.06)[0] == Command.STOP
    assert gate.offer(cmd(3), 0.07, "bridge").accepted  # the SSM's own


# --------------------------------------------------------------------------
# Over TCP.


@pytest.fixture(scope="module")
def robot_parts():
    interface = load_scenario("static_iso13855").interface
    return interface, RobotKinematics(make_robot_plant(robot_models.ROBOT_URL))


def _publish(bus, until, sequence, *, period=0.02, **kw):
    while time.monotonic() < until:
        bus.publish("SSM_COMMAND", _msg(sequence, utime=time.time_ns() // 1000, **kw).encode())
        sequence += 1
        time.sleep(period)
    return sequence


def test_stalled_robot_bounds_the_outbox_and_drops_the_link():
    server = socket.socket()
    server.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
    server.bind(("127.0.0.1", 0))
    server.listen(1)
    accepted = []
    threading.Thread(target=lambda: accepted.append(server.accept()), daemon=True).start()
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
    thread = threading.Thread(target=bridge.run, args=(2.0,))
    thread.start()
    _publish(bus, time.monotonic() + 1.9, 10, period=0.001, limit=0.5)
    thread.join(5.0)
    server.close()
    assert bridge.stats["outbox_overflows"] >= 1
    assert bridge.stats["max_outbox_bytes"] <= config.max_outbox
    assert bridge.sock is None or bridge.outbox_bytes <= config.max_outbox


def test_bridge_forwards_the_speed_cap_of_a_resume(robot_parts):
    interface, kinematics = robot_parts
    robot = EmulatedRobot(interface, kinematics)
    emulator = RobotEmulator(robot, port=0)
    bus = lcm.LCM("memq://")
    frames = []
    bridge = RobotBridge(
        RobotBridgeConfig(robot_address=("127.0.0.1", emulator.port), key=KEY),
        bus,
        on_cmd_sent=lambda current, frame: frames.append(frame),
    )
    threads = [
        threading.Thread(target=emulator.run, args=(1.5,)),
        threading.Thread(target=bridge.run, args=(1.4,)),
    ]
    for thread in threads:
        thread.start()
    _publish(bus, time.monotonic() + 1.0, 100, limit=0.35)
    for thread in threads:
        thread.join(5.0)
    parser = FrameParser()
    commands = [m for f in frames for m in parser.feed(f) if isinstance(m, RobotCommand)]
    resumes = [c for c in commands if c.command == Command.RESUME]
    assert resumes and all(c.speed_limit == 0.35 for c in resumes)
    assert robot.gate.command is None or robot.gate.command.speed_limit in (0.0, 0.35)


def _connect(port):
    return socket.create_connection(("127.0.0.1", port), timeout=1.0)


def _cmd_frame(seq, command=Command.RESUME):
    return encode(
        RobotCommand(
            sequence=seq,
            sender_utime=0,
            sender_id="ssm",
            command=command,
            speed_limit=math.inf if command == Command.RESUME else 0.0,
            reason=StopReason.NONE,
            hold_us=200_000,
        )
    )


def test_idle_and_flooding_clients_do_not_close_out_the_bridge(robot_parts):
    """An idle connection that came first, then 200 connections: the bridge, which
    talks every 50 ms, keeps commanding the robot; idle ones are closed.

    The SSM publishes from its own thread throughout, and every phase waits for an
    event instead of a fixed wall-clock budget, so a busy machine only makes the test
    slower: a late SSM message may stop the robot for a moment (which is right), and
    the robot must then be running again within the window after the flood."""
    interface, kinematics = robot_parts
    robot = EmulatedRobot(interface, kinematics)
    emulator = RobotEmulator(robot, port=0, max_clients=4, idle_timeout=0.3)
    done = threading.Event()
    thread = threading.Thread(target=emulator.run, kwargs={"stop": done.is_set})
    thread.start()
    idle = _connect(emulator.port)  # holds a slot, never talks
    time.sleep(0.1)
    bus = lcm.LCM("memq://")
    bridge = RobotBridge(
        RobotBridgeConfig(robot_address=("127.0.0.1", emulator.port), key=KEY), bus
    )
    bridge_thread = threading.Thread(target=bridge.run, kwargs={"stop": done.is_set})
    bridge_thread.start()

    def ssm():
        sequence = 100
        while not done.is_set():
            msg = _msg(sequence, utime=time.time_ns() // 1000)
            bus.publish("SSM_COMMAND", msg.encode())
            sequence += 1
            time.sleep(0.02)

    publisher = threading.Thread(target=ssm)
    publisher.start()
    deadline = time.monotonic() + 60.0  # only a broken bridge gets here

    def speed_reached(level, within):
        end = min(time.monotonic() + within, deadline)
        while time.monotonic() < end:
            if abs(robot.core.velocity) > level:
                return True
            time.sleep(0.005)
        return False

    flood = []
    try:
        moving = speed_reached(0.3, 30.0)
        accepted_before = robot.gate.accepted
        for _ in range(200):
            try:
                flood.append(_connect(emulator.port))
            except OSError:
                break
        accepted_during = robot.gate.accepted
        while robot.gate.accepted <= accepted_before + 10 and time.monotonic() < deadline:
            time.sleep(0.01)  # the bridge keeps commanding it; the flood times out
        moving_after = speed_reached(0.3, 30.0)
        accepted_after = robot.gate.accepted
    finally:
        done.set()
        for sock in [*flood, idle]:
            sock.close()
        publisher.join(5.0)
        bridge_thread.join(5.0)
        thread.join(5.0)
    stats = emulator.stats
    assert moving and moving_after  # the robot kept running
    assert accepted_during >= accepted_before
    assert accepted_after > accepted_before + 10  # the bridge kept commanding it
    assert stats["idle_closed"] + stats["evicted"] >= 150
    assert len(flood) >= 150
    assert bridge.stats["connects"] == 1  # never closed out


def test_an_intruder_connection_cannot_resume_a_stopped_robot(robot_parts):
    interface, kinematics = robot_parts
    robot = EmulatedRobot(interface, kinematics)
    emulator = RobotEmulator(robot, port=0)
    thread = threading.Thread(target=emulator.run, args=(2.0,))
    thread.start()
    bus = lcm.LCM("memq://")
    bridge = RobotBridge(
        RobotBridgeConfig(robot_address=("127.0.0.1", emulator.port), key=KEY), bus
    )
    bridge_thread = threading.Thread(target=bridge.run, args=(1.8,))
    bridge_thread.start()
    start = time.monotonic()
    sequence = _publish(bus, start + 0.6, 100)
    intruder = _connect(emulator.port)
    resumed = []
    end = start + 1.6
    seq = 0
    while time.monotonic() < end:  # the SSM stops, the intruder resumes
        bus.publish(
            "SSM_COMMAND",
            _msg(
                sequence, Command.STOP, utime=time.time_ns() // 1000, reason=StopReason.SEPARATION
            ).encode(),
        )
        sequence += 1
        intruder.sendall(_cmd_frame(seq))
        seq += 1
        time.sleep(0.02)
        if time.monotonic() > start + 1.0:
            resumed.append(not robot.core.paused)
    intruder.close()
    bridge_thread.join(5.0)
    thread.join(5.0)
    assert resumed and not any(resumed)
    assert robot.gate.rejected.get("HOLD", 0) > 10


def test_a_keyed_robot_refuses_unsigned_cmds_even_with_no_bridge_connected(robot_parts):
    """The bridge signs its CMD frames; once it has gone, a local process connects and
    sends well-formed, in-sequence RESUMEs (unsigned, or signed with another key)."""
    interface, kinematics = robot_parts
    robot = EmulatedRobot(interface, kinematics, key=KEY)
    emulator = RobotEmulator(robot, port=0)
    thread = threading.Thread(target=emulator.run, args=(2.2,))
    thread.start()
    bus = lcm.LCM("memq://")
    bridge = RobotBridge(
        RobotBridgeConfig(robot_address=("127.0.0.1", emulator.port), key=KEY), bus
    )
    bridge_thread = threading.Thread(target=bridge.run, args=(0.8,))
    bridge_thread.start()
    _publish(bus, time.monotonic() + 0.7, 100)
    bridge_thread.join(5.0)
    moving = abs(robot.core.velocity)
    intruder = _connect(emulator.port)
    forged_key = bytes(32)
    end, seq, running = time.monotonic() + 1.0, 0, []
    while time.monotonic() < end:
        unsigned = RobotCommand(
            sequence=seq,
            sender_utime=0,
            sender_id="ssm",
            command=Command.RESUME,
            speed_limit=math.inf,
            reason=StopReason.NONE,
            hold_us=200_000,
        )
        intruder.sendall(encode(unsigned))
        intruder.sendall(encode(sign_command(forged_key, dc.replace(unsigned, sequence=seq + 1))))
        seq += 2
        time.sleep(0.02)
        if time.monotonic() > end - 0.5:
            running.append(not robot.core.paused)
    intruder.close()
    thread.join(5.0)
    assert moving > 0.3  # the bridge's signed CMDs worked
    assert running and not any(running)  # nothing released it afterwards
    assert robot.gate.rejected.get("AUTH", 0) >= 50
