"""The LCM hardware diagram on memq://, closed through emulated devices (experiments.live.loopback).

Each fault case runs the robot at speed, injects a fault on the bus at T_FAULT
for FAULT_DURATION, and asserts that

* the SSM commands STOP within the fault's watchdog limit plus the
  controller's sampling (tracker tick, controller period, receiver poll);
* the emulated robot is at rest within that plus the interface's poll and
  respond delay plus T_B = v / A (§2's respond and stop phases);
* nothing resumes while the fault lasts (command STOP, robot paused);
* the robot resumes after the fault clears (where the fault clears).
"""

import math

import numpy as np
from pydrake.lcm import DrakeLcm
import pytest

from experiments.live.loopback import Loopback, Outgoing
from experiments.live.replay import replay
from hardware import auth, codecs
from hardware.emulation import EmulatedScene
from hardware.lcm_receivers import HEALTH
from hardware.lcmtypes.generated import ssm_lcm
from ssm_diagram.builder import SsmDiagram, make_ssm_diagram
from ssm_diagram.models import cell_solids
from ssm_diagram.scenario import load_scenario
from ssm_diagram.scenario_devices import LaserTracker, LcmRobot, uses_lcm
from systems.formats import Command, StopReason
from systems.world.people import PersonConfig
from tests.helpers.lcm_keys import lcm_robot, lcm_scans

T_FAULT = 1.2
FAULT_DURATION = 0.9
T_END = 2.9
MOVING = 0.02


_KEY_FILES = []


@pytest.fixture(autouse=True)
def _key_files(lcm_key_files):
    _KEY_FILES[:] = [lcm_key_files]


def _scenario(people=()):
    scenario = load_scenario("static_iso13855")
    scenario.robot = lcm_robot(_KEY_FILES[0], sequence_base=0)
    scenario.tracker = LaserTracker()
    scenario.tracker.scans = lcm_scans(_KEY_FILES[0])
    scenario.ssm.resume_dwell = 0.3
    scenario.people = list(people)
    return scenario


def _loopback(scenario):
    lcm = DrakeLcm("memq://")
    ssm = make_ssm_diagram(scenario, lcm=lcm, with_loggers=False)
    simulator = ssm.create_simulator(realtime_rate=0.0, clock_offset=0.0)
    return ssm, Loopback(ssm, simulator, lcm)


def _during_fault(item: Outgoing) -> bool:
    return T_FAULT <= item.produced < T_FAULT + FAULT_DURATION


def _limits(scenario, kind: str) -> float:
    """The fault's watchdog limit plus the sampling before the controller acts."""
    tracker = scenario.tracker.tracker
    ssm = scenario.ssm
    sampling = ssm.period + 0.01  # controller tick + receiver poll and loop steps
    if kind == "scan":
        return tracker.scanner_timeout + tracker.scan_period + sampling
    if kind == "tracks":
        return min(ssm.track_timeout, tracker.scanner_timeout) + tracker.scan_period + sampling
    return ssm.robot_timeout + 1.0 / scenario.robot_tracking.poll_rate_hz + sampling


def _assert_stops(loopback: Loopback, scenario, limit: float, reasons, *, resumes=True):
    s = loopback.series()
    t, command, reason = s["t"], s["command"], s["reason"]
    before = (t > T_FAULT - 0.3) & (t < T_FAULT)
    assert np.all(command[before] == Command.RESUME), "not running before the fault"
    assert np.all(np.abs(s["rail_velocity"][before]) > MOVING), "robot not moving"
    stopped = (t >= T_FAULT) & (command == Command.STOP)
    assert stopped.any(), "no STOP after the fault"
    t_stop = t[np.argmax(stopped)]
    assert t_stop - T_FAULT <= limit, f"STOP {t_stop - T_FAULT:.3f} s after the fault"
    assert int(reason[np.argmax(stopped)]) in {int(r) for r in reasons}
    interface = scenario.interface
    t_b = interface.programmed_speed / interface.stop_deceleration
    rest_bound = T_FAULT + limit + interface.poll_period + interface.respond_delay + t_b + 0.01
    at_rest = (t >= t_stop) & (np.abs(s["rail_velocity"]) <= 1e-6) & (s["paused"] > 0.5)
    assert at_rest.any() and t[np.argmax(at_rest)] <= rest_bound
    hold = (t >= t_stop) & (t < T_FAULT + FAULT_DURATION)
    assert np.all(command[hold] == Command.STOP), "resumed while the fault lasts"
    assert np.all(s["paused"][(t >= t[np.argmax(at_rest)]) & hold] > 0.5)
    if resumes:
        after = t >= T_FAULT + FAULT_DURATION
        assert np.any(command[after] == Command.RESUME), "never resumed after the fault"
        assert np.any(np.abs(s["rail_velocity"][after]) > MOVING)


def _run(filters, kind, reasons, *, resumes=True, silence=None):
    scenario = _scenario()
    _, loopback = _loopback(scenario)
    for function in filters:
        loopback.add_filter(function)
    if silence is not None:
        loopback.run(T_FAULT)
        loopback.silence(silence, T_FAULT + FAULT_DURATION)
    loopback.run(T_END)
    _assert_stops(loopback, scenario, _limits(scenario, kind), reasons, resumes=resumes)
    return loopback


def test_builds_with_the_sim_subsystem_names():
    scenario = _scenario()
    assert uses_lcm(scenario)
    ssm = make_ssm_diagram(scenario, lcm=DrakeLcm("memq://"))
    assert isinstance(ssm, SsmDiagram)
    for name in (
        "tracker",
        "robot_circles",
        "ssm_controller",
        "robot_status_receiver",
        "scan_receiver_a",
        "scan_receiver_b",
        "command_sender",
        "command_publisher",
    ):
        assert ssm.diagram.HasSubsystemNamed(name), name
    assert not ssm.diagram.HasSubsystemNamed("plant")


def test_person_approach_pauses_and_clearing_resumes_and_replays(tmp_path):
    person = PersonConfig(
        id=1,
        start_time=1.0,
        waypoints=[[0.0, 3.4], [0.0, 1.7], [0.0, 3.4]],
        speeds=[2.0, 2.0],
        dwells=[0.2, 0.0],
        acceleration=3.0,
    )
    scenario = _scenario([person])
    lcm = DrakeLcm("memq://")
    ssm = make_ssm_diagram(scenario, lcm=lcm, with_loggers=False)
    loopback = Loopback(
        ssm, ssm.create_simulator(realtime_rate=0.0, clock_offset=0.0), lcm, ims_rate_hz=100.0
    )
    loopback.run(5.0)
    s = loopback.series()
    stops = np.flatnonzero((s["command"][1:] == Command.STOP) & (s["command"][:-1] != 2)) + 1
    assert [int(s["reason"][i]) for i in stops] == [StopReason.SEPARATION]
    assert s["paused"][-1] < 0.5 and s["command"][-1] == Command.RESUME
    status = loopback.statuses[-1]
    assert status.rejected_scans == status.rejected_robot_status == 0
    assert status.rejected_out_of_sequence == 0 and not status.scanner_stale
    # ssm-replay of what crossed the bus: the same stops, deterministically.

    log = tmp_path / "loopback.lcmlog"
    loopback.write_log(log)
    first = replay(log, scenario, live=True)
    second = replay(log, scenario)
    assert (
        first.summary["verdict"] == "pass" and first.summary["replay"]["distance_source"] == "ims"
    )
    assert first.comparison["same_verdict"] and first.comparison["replay_stops"] == 1
    assert first.comparison["command_agreement"] > 0.99
    for key, values in first.series.items():
        np.testing.assert_array_equal(values, second.series[key], err_msg=key)


def test_stale_scanner_stops():
    _run([], "scan", [StopReason.TRACKER_UNHEALTHY, StopReason.STALE_TRACKS], silence="scan_a")


def test_stale_robot_status_stops():
    _run([], "robot", [StopReason.STALE_ROBOT], silence="robot")


def test_garbage_scans_stop_and_are_counted():
    # Random and truncated bytes from anyone, and invalid scans signed with the
    # scanner bridge's key (a faulty scanner behind an honest bridge).
    rng = np.random.default_rng(3)
    key = auth.load_key(_KEY_FILES[0].laser_scan)

    def garbage(item):
        if not (item.kind.startswith("scan_") and _during_fault(item)):
            return [(item.produced, item)]
        choice = item.message.sequence % 3
        if choice == 0:  # random bytes
            data = rng.integers(0, 256, int(rng.integers(1, 2000)), dtype=np.uint8).tobytes()
        elif choice == 1:  # truncated datagram
            data = item.data[: len(item.data) // 2]
        else:  # decodes, but negative ranges
            msg = ssm_lcm.laser_scan_t.decode(item.data)
            msg.ranges = [-1.0] * msg.num_ranges
            data = auth.sign(key, msg).encode()
        return [(item.produced, Outgoing(item.channel, data, item.produced, "garbage"))]

    loopback = _run([garbage], "scan", [StopReason.TRACKER_UNHEALTHY, StopReason.STALE_TRACKS])
    assert loopback.statuses[-1].rejected_scans >= 40


def test_garbage_robot_status_stops_and_is_counted():
    # A wrong fingerprint from anyone, and invalid or future reports signed with the
    # robot bridge's key (a faulty controller or clock behind an honest bridge).
    key = auth.load_key(_KEY_FILES[0].robot_status)

    def garbage(item):
        if not (item.kind == "robot" and _during_fault(item)):
            return [(item.produced, item)]
        msg = ssm_lcm.robot_status_t.decode(item.data)
        choice = msg.sequence % 3
        if choice == 0:
            data = b"\x00" * 8 + item.data[8:]  # wrong fingerprint
        elif choice == 1:
            msg.joint_position = [math.nan] * msg.num_joints
            data = auth.sign(key, msg).encode()
        else:
            msg.utime += 2_000_000  # stamped 2 s in the future
            data = auth.sign(key, msg).encode()
        return [(item.produced, Outgoing(item.channel, data, item.produced, "garbage"))]

    loopback = _run([garbage], "robot", [StopReason.STALE_ROBOT])
    assert loopback.statuses[-1].rejected_robot_status >= 30


def test_delayed_scans_stop():
    def delay(item):
        late = item.kind.startswith("scan_") and item.produced >= T_FAULT
        return [(item.produced + (0.5 if late else 0.0), item)]

    # The delay never ends, so the robot must stay stopped (no resume check).
    _run([delay], "tracks", [StopReason.TRACKER_UNHEALTHY, StopReason.STALE_TRACKS], resumes=False)


def test_replayed_robot_status_stops_and_is_counted():
    recorded = []

    def replay(item):
        if item.kind != "robot":
            return [(item.produced, item)]
        if item.produced < T_FAULT:
            recorded.append(item)
            return [(item.produced, item)]
        if _during_fault(item):  # the live stream is replaced by old messages
            old = recorded[len(recorded) // 2 + (item.message.sequence % 20)]
            return [(item.produced, Outgoing(old.channel, old.data, item.produced, "replay"))]
        return [(item.produced, item)]

    loopback = _run([replay], "robot", [StopReason.STALE_ROBOT])
    assert loopback.statuses[-1].rejected_out_of_sequence >= 40


def test_occasionally_reordered_robot_status_is_dropped_without_a_stop():
    held = []

    def swap(item):
        # One pair of reports in ten swapped: k+1, then k 12 ms later (more than a
        # receiver poll apart: a subscriber keeps only the newest message of a burst,
        # so a closer pair would simply lose k+1). A stream that reorders every pair
        # is one the receiver cannot tell from a second sender: it is marked lossy.
        if item.kind != "robot":
            return [(item.produced, item)]
        sequence = item.message.sequence
        if not _during_fault(item) or sequence % 10 not in (0, 1):
            return [(item.produced, item)] + [(item.produced, held.pop()) for _ in held[:1]]
        if sequence % 10 == 0:
            held.append(item)
            return []
        first = held.pop()
        return [(item.produced, item), (item.produced + 0.012, first)]

    scenario = _scenario()
    _, loopback = _loopback(scenario)
    loopback.add_filter(swap)
    loopback.run(T_FAULT + FAULT_DURATION)
    s = loopback.series()
    assert np.all(s["command"][s["t"] > T_FAULT - 0.3] == Command.RESUME)
    assert loopback.statuses[-1].rejected_out_of_sequence >= 4


def test_injected_commands_from_another_sender_are_ignored_by_the_robot():
    scenario = _scenario()
    _, loopback = _loopback(scenario)
    loopback.run(T_FAULT)
    forged = ssm_lcm.ssm_command_t()
    forged.utime, forged.sender_id, forged.command = 0, "intruder", int(Command.RESUME)
    forged.speed_limit, forged.reason, forged.mac = math.inf, 0, bytes(32)
    gate = loopback.robot.gate
    before = gate.accepted
    for k in range(5):
        forged.sequence = 10**15 + k
        loopback.inject(scenario.robot.command_channel, forged.encode(), T_FAULT + 0.01 * k)
    loopback.run(T_FAULT + 0.2)
    assert loopback.filter.stats["unauthenticated"] == 5
    assert gate.accepted > before  # the real SSM's commands still flow


@pytest.mark.parametrize("value", [-2, 0])
def test_lcm_robot_validation(value):
    LcmRobot(sequence_base=value + 2, key_file="k", status_key_file="s").validate()
    with pytest.raises(ValueError, match="poll_period"):
        LcmRobot(poll_period=value, key_file="k", status_key_file="s").validate()
    assert codecs.SequenceGuard().check(0) is None


@pytest.mark.parametrize("authenticated", [True, False])
def test_spoofed_resumes_never_release_a_stopped_robot(authenticated):
    """The scanners fall silent (the SSM stops); meanwhile a local process publishes
    RESUME as sender 'ssm' every 5 ms: once with a jump (2^62 + k), once with the real
    stream's next sequence. With authentication it is refused outright; without it,
    stop-wins and the bounded sequence gap still keep the robot stopped."""
    scenario = _scenario()
    if not authenticated:
        scenario.robot.authenticate, scenario.robot.key_file = False, ""
    _, loopback = _loopback(scenario)
    loopback.run(T_FAULT)
    for name in ("scan_a", "scan_b"):
        loopback.silence(name, T_FAULT + FAULT_DURATION)
    channel = scenario.robot.command_channel
    t, k = T_FAULT, 0
    while t < T_FAULT + FAULT_DURATION:
        t += 0.005
        loopback.run(t)
        real = loopback.commands[-1].sequence
        for sequence in ((1 << 62) + k, real + 1):
            forged = ssm_lcm.ssm_command_t()
            forged.utime, forged.sequence, forged.sender_id = round(t * 1e6), sequence, "ssm"
            forged.command, forged.speed_limit, forged.reason = int(Command.RESUME), math.inf, 0
            auth.sign(bytes(range(32)) if authenticated else None, forged)
            loopback.inject(channel, forged.encode(), t)
        k += 1
    loopback.run(T_END)
    s = loopback.series()
    limit = _limits(scenario, "scan") + 0.3  # + respond and stop phases
    held = (s["t"] > T_FAULT + limit) & (s["t"] < T_FAULT + FAULT_DURATION)
    assert held.sum() > 50
    assert np.all(s["paused"][held] > 0.5) and np.all(s["rail_velocity"][held] == 0.0)
    # (The loopback's tap reads the newest command of each instant, so it sees a
    # part of the 2 x 180 forgeries.)
    stats = loopback.filter.stats
    if authenticated:
        assert stats["unauthenticated"] >= 100
    else:
        assert stats["held"] + loopback.filter.rejections.get("sequence", 0) >= 100
    assert loopback.robot.gate.rejected.get("HOLD", 0) == 0  # the bridge held them back


def test_unauthenticated_runs_are_explicit_and_warned(caplog):
    scenario = _scenario()
    scenario.robot.key_file = ""
    with pytest.raises(ValueError, match="key_file"):
        make_ssm_diagram(scenario, lcm=DrakeLcm("memq://"), with_loggers=False)
    scenario.robot.authenticate = False
    with caplog.at_level("WARNING"):
        ssm = make_ssm_diagram(scenario, lcm=DrakeLcm("memq://"), with_loggers=False)
    assert "WITHOUT authentication" in caplog.text
    sender = ssm.system("command_sender")
    assert not sender.authenticated


def test_commands_on_the_bus_are_signed(tmp_path):
    scenario = _scenario()
    _, loopback = _loopback(scenario)
    loopback.run(0.5)
    key = auth.load_key(scenario.robot.key_file)
    assert loopback.commands and all(auth.verify(key, m) for m in loopback.commands)
    assert loopback.filter.stats["unauthenticated"] == 0


# --------------------------------------------------------------------------
# Forged sensing: a local process publishes the real stream's next sequence just ahead
# of each real message (as soon as it has seen message n, it sends its own n + 1).

T_ATTACK = 2.0
T_ATTACK_END = 4.0
# A person walks in and stands 1.85 m from the TCP's line: inside S, so the robot stops,
# but outside a protected region of [-2, 2] x [-2, 2], so that a track the scans no longer
# show is dropped (inside it, the tracker holds a track until an explicit clear).
STANDING = PersonConfig(
    id=1,
    start_time=0.5,
    waypoints=[[0.0, 3.4], [0.0, 2.5]],
    speeds=[2.0],
    dwells=[0.0],
    acceleration=3.0,
)
PROTECTED_REGION = [-2.0, 2.0, -2.0, 2.0]


def _attacking(item: Outgoing) -> bool:
    return T_ATTACK <= item.produced < T_ATTACK_END


def _forger(kind, forge, key):
    """A filter: after each real `kind` message of the attack, the forgery of its
    successor, 3 ms later (before the real successor), signed with `key` (None: unsigned)."""
    sent = []

    def forging(item):
        if not (item.kind == kind and _attacking(item)):
            return [(item.produced, item)]
        forged = forge(type(item.message).decode(item.data), item.produced)
        forged.sequence = item.message.sequence + 1
        forged.utime += 3_000
        data = auth.sign(key, forged).encode()
        sent.append(forged)
        return [
            (item.produced, item),
            (item.produced + 0.003, Outgoing(item.channel, data, item.produced, "forged")),
        ]

    return forging, sent


def _empty_room(params):
    scene = EmulatedScene([], solids=cell_solids())

    def forge(msg, t):
        msg.ranges = scene.scan(params, t, 0).astype(np.float32).tolist()
        return msg

    return forge


def _robot_far_away(ssm):
    def forge(msg, t):
        q = np.array(msg.joint_position)
        q[0] = 3.0  # the rail at 3.0 m instead of where it is
        msg.joint_position = q.tolist()
        pose = ssm.kinematics.tcp_pose(q)
        msg.tcp_xyz, msg.tcp_rpy = pose[:3].tolist(), pose[3:].tolist()
        return msg

    return forge


def _receiver_health(ssm, loopback, stream) -> list[dict]:
    """The health of the scan receivers ("scans") or of the robot status receiver."""
    names = ["robot_status_receiver"]
    if stream == "scans":
        names = [f"scan_receiver_{name}" for name in ssm.scanners]
    context = loopback.simulator.get_context()
    out = []
    for name in names:
        system = ssm.diagram.GetSubsystemByName(name)
        out.append(system.get_health(system.GetMyContextFromRoot(context)))
    return out


def _held_at_rest(loopback, t_from, t_to):
    s = loopback.series()
    window = (s["t"] >= t_from) & (s["t"] < t_to)
    assert window.sum() > 100
    assert np.all(s["command"][window] == Command.STOP), "the SSM released the robot"
    assert np.all(s["paused"][window] > 0.5) and np.all(s["rail_velocity"][window] == 0.0)


@pytest.mark.parametrize("forged_key", [None, bytes(range(32))], ids=["unsigned", "wrong key"])
@pytest.mark.parametrize("stream", ["scans", "robot"])
def test_forged_sensing_ahead_of_the_real_stream_never_releases_the_robot(stream, forged_key):
    """A person stands 1 m from the TCP and the robot has stopped for them. The forger
    then shows the SSM an empty room (both scanners) or the rail at 3.0 m, each forgery
    one sequence ahead of the real message: every forgery is refused, the robot stays
    at rest, and the streams are marked lossy (under attack)."""
    scenario = _scenario([STANDING])
    scenario.tracker.tracker.protected_region = PROTECTED_REGION
    ssm, loopback = _loopback(scenario)
    sent = []
    if stream == "scans":
        for name in ssm.scanners:
            params = scenario.tracker.scanners[name]
            forging, forged = _forger(f"scan_{name}", _empty_room(params), forged_key)
            loopback.add_filter(forging)
            sent.append(forged)
    else:
        forging, forged = _forger("robot", _robot_far_away(ssm), forged_key)
        loopback.add_filter(forging)
        sent.append(forged)
    loopback.run(T_ATTACK)
    _held_at_rest(loopback, T_ATTACK - 0.5, T_ATTACK)  # stopped for the person
    loopback.run(T_ATTACK_END)
    _held_at_rest(loopback, T_ATTACK, T_ATTACK_END)
    assert min(map(len, sent)) >= 70
    for h in _receiver_health(ssm, loopback, stream):
        assert h[HEALTH["unauthenticated"]] >= 60  # the forgeries the receiver saw
        assert h[HEALTH["lossy"]] == 1.0 and h[HEALTH["stale"]] == 1.0
    status = loopback.statuses[-1]
    assert status.scanner_stale if stream == "scans" else status.robot_stale
    assert (status.rejected_scans if stream == "scans" else status.rejected_robot_status) >= 60


@pytest.mark.parametrize("stream", ["scans", "robot"])
def test_forged_ahead_stream_without_authentication_is_lossy_and_stops(stream):
    """An unauthenticated run (explicit and warned) accepts forged messages; the real
    ones they displace are refused as replays and counted as lost, the stream is marked
    lossy and the robot stops: STALE_ROBOT for the robot's reports, TRACKER_UNHEALTHY
    (or STALE_TRACKS) for the scans, for as long as the forger goes on."""
    scenario = _scenario()
    if stream == "scans":
        scenario.tracker.scans.authenticate, scenario.tracker.scans.key_file = False, ""
    else:
        scenario.robot.authenticate = False
        scenario.robot.key_file = scenario.robot.status_key_file = ""
    ssm, loopback = _loopback(scenario)
    forged = []
    if stream == "scans":
        for name in ssm.scanners:
            forging, sent = _forger_during_fault(f"scan_{name}")
            loopback.add_filter(forging)
            forged.append(sent)
        kind, reasons = "scan", [StopReason.TRACKER_UNHEALTHY, StopReason.STALE_TRACKS]
    else:
        forging, sent = _forger_during_fault("robot")
        loopback.add_filter(forging)
        forged.append(sent)
        kind, reasons = "robot", [StopReason.STALE_ROBOT]
    loopback.run(T_END + 0.5)
    # The robot stops within the input's watchdog (the tracks' for the scans: neither
    # scanner's data is new), plus the time the loss window takes to tell a second
    # sender from the real one (up to the receiver's timeout, its time constant).
    params = scenario.ssm
    if stream == "scans":
        tracker = scenario.tracker.tracker
        limit = params.track_timeout + tracker.scan_period + tracker.scanner_timeout
    else:
        limit = _limits(scenario, kind) + params.robot_timeout
    limit += params.period + 0.01
    _assert_stops(loopback, scenario, limit, reasons)
    for health in _receiver_health(ssm, loopback, stream):
        assert health[HEALTH["lost"]] >= 20 and health[HEALTH["replayed"]] >= 20


def _forger_during_fault(kind):
    """The forger of the unauthenticated runs: copies of the real messages, one sequence
    ahead, unsigned, from T_FAULT for FAULT_DURATION."""
    sent = []

    def forging(item):
        if not (item.kind == kind and _during_fault(item)):
            return [(item.produced, item)]
        forged = type(item.message).decode(item.data)
        forged.sequence = item.message.sequence + 1
        forged.utime += 3_000
        sent.append(forged)
        data = forged.encode()
        return [
            (item.produced, item),
            (item.produced + 0.003, Outgoing(item.channel, data, item.produced, "forged")),
        ]

    return forging, sent


def test_a_tcp_far_from_the_reported_joints_stops_the_robot():
    """The robot bridge signs reports whose TCP is 5 m from where the joints put it (a
    faulty controller): the SSM side refuses them, the robot stops (STALE_ROBOT) and is
    not released while they last."""
    scenario = _scenario()
    key = auth.load_key(scenario.robot.status_key_file)

    def shifted(item):
        if not (item.kind == "robot" and _during_fault(item)):
            return [(item.produced, item)]
        msg = ssm_lcm.robot_status_t.decode(item.data)
        msg.tcp_xyz = [msg.tcp_xyz[0] + 5.0, *msg.tcp_xyz[1:]]
        data = auth.sign(key, msg).encode()
        return [(item.produced, Outgoing(item.channel, data, item.produced, "inconsistent"))]

    _, loopback = _loopback(scenario)
    loopback.add_filter(shifted)
    loopback.run(T_END + 0.5)  # held for the receiver's timeout after the last one
    _assert_stops(loopback, scenario, _limits(scenario, "robot"), [StopReason.STALE_ROBOT])
    status = loopback.statuses[-1]
    assert status.rejected_robot_status >= 40 and not status.robot_stale
