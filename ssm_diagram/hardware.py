"""The SSM diagram with LCM devices: scenario tags !LcmRobot and !LcmScans.

Drake's "sim or hardware" pattern (examples/hardware_sim, manipulation's
station.py): one scenario, one builder entry point, and a hardware branch
whose SSM core is built exactly like the simulated one. Here the core is the
laser tracker (``systems.human_tracker.HumanTracker`` from the scenario's
LaserTracker config, subsystem ``tracker``), the robot-tracking task
(``RobotCircles``, ``robot_circles``) and the SSM controller
(``SsmController``, ``ssm_controller``). Only their sources and sink change:

* robot status: ``LcmSubscriberSystem`` (robot_status_t, :class:`LcmRobot`
  status_channel) → ``RobotStatusReceiver`` → ``robot_circles``;
* scans: one ``LcmSubscriberSystem`` (laser_scan_t) → ``ScanReceiver`` per
  scanner → ``tracker`` (with :class:`LcmScans`; with :class:`SimScans` the
  scans are simulated in-process from the scenario's people, as in the sim
  branch, and so is the !OracleTracker);
* command: ``ssm_controller.command`` → ``CommandSender`` →
  ``LcmPublisherSystem`` (ssm_command_t), and ``StatusSender`` /
  ``TracksSender`` for ssm_status_t and tracked_objects_t.

The buses come from ``ApplyLcmBusConfig(scenario.lcm_buses)``, or from the
``lcm`` argument (one DrakeLcmInterface for every bus, e.g. ``memq://`` in
tests and replays). The codec systems are in :mod:`hardware.lcm_systems`;
their watchdogs and rejection rules are documented there.

Clocks: message stamps are µs on the host's real-time clock (the bridges map
each device's own clock onto it, see hardware/README.md). The diagram maps
them with one clock offset, set by :meth:`SsmHardwareDiagram.create_simulator`
to ``t0 - time.time()`` for a live run, or to ``-log_start`` by ssm-replay.
"""


import dataclasses as dc
import logging
import math
import time
import typing

import numpy as np
from pydrake.lcm import DrakeLcm, DrakeLcmParams
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import Diagram, DiagramBuilder
from pydrake.systems.lcm import (
    ApplyLcmBusConfig,
    LcmInterfaceSystem,
    LcmPublisherSystem,
    LcmSubscriberSystem,
    PySerializer,
)
from pydrake.systems.primitives import ConstantVectorSource, LogVectorOutput

from hardware import auth, codecs
from hardware.lcm_systems import (
    CommandSender,
    LampsFromController,
    RobotStatusReceiver,
    SafeSerializer,
    ScanReceiver,
    StatusSender,
    TracksSender,
    set_clock_offsets,
)
from hardware.lcmtypes.generated import ssm_lcm
from hardware.scanner_devices import ColaADevice, Lms2xxDevice
import robot_models

if typing.TYPE_CHECKING:
    from ssm_diagram.scenario import Scenario

LOGGER = logging.getLogger("ssm-hardware")
DEFAULT_LCM_URL = "udpm://239.255.76.67:7667?ttl=0"
"""LCM's own default, written out: ttl=0 keeps every datagram on this host."""

DEFAULT_BUS = "default"
# How long after a producer tick its message is published. Drake publishes a
# periodic event with the state from before the updates due at the same time,
# so publishing at the controller's own tick would send the previous command.
PUBLISH_DELAY = 1e-4

@dc.dataclass
class LcmBusParams:
    """One LCM bus of ``scenario.lcm_buses`` (the fields of DrakeLcmParams).

    A dataclass rather than DrakeLcmParams itself, so that scenarios compare
    equal field by field (DrakeLcmParams has no ``==``). ``memq://null``
    opts the bus out of LCM (nothing is pumped: inputs go stale, the robot
    stays stopped).
    """

    lcm_url: str = DEFAULT_LCM_URL
    channel_suffix: str = ""
    defer_initialization: bool = False

    def to_drake(self) -> DrakeLcmParams:
        return DrakeLcmParams(lcm_url=self.lcm_url, channel_suffix=self.channel_suffix,
                              defer_initialization=self.defer_initialization)


LcmBuses = dict[str, LcmBusParams]
"""Scenario field ``lcm_buses``: bus name → LcmBusParams (as in hardware_sim)."""


def default_lcm_buses() -> LcmBuses:
    """One bus, ``default``, on LCM's default multicast group with ttl=0."""
    return {DEFAULT_BUS: LcmBusParams()}


def drake_lcm_buses(buses) -> dict[str, DrakeLcmParams]:
    """scenario.lcm_buses as ApplyLcmBusConfig wants them."""
    return {name: p.to_drake() if isinstance(p, LcmBusParams) else p
            for name, p in buses.items()}


def scan_channel(name: str) -> str:
    """The default LCM channel of scanner `name`."""
    return f"SSM_SCAN_{name.upper()}"


def scanner_id(name: str) -> str:
    """The default laser_scan_t.scanner of scanner `name`."""
    return f"scanner_{name}"


@dc.dataclass
class LcmRobot:
    """Scenario tag !LcmRobot: the robot is on the LCM bus (via hardware/robot_bridge.py).

    status_rate_hz and status_latency are what the real link delivers; they
    enter only the timing budget (ssm_diagram/timing.py), as SimRobot's do.
    status_timeout is the receiver's watchdog; 0 means the SSM controller's
    robot_timeout. A report stamped more than max_future after the diagram
    time is refused. sequence_base: -1 means the wall clock in ns when the
    diagram is built, so a restarted SSM keeps its command sequences
    increasing. key_file names the HMAC key that signs every ssm_command_t
    (hardware/auth.py; ``python -m hardware.auth generate FILE``);
    ``authenticate: false`` sends unsigned commands instead (warned).
    """

    model_url: str = robot_models.ROBOT_URL
    lcm_bus: str = DEFAULT_BUS
    status_channel: str = "SSM_ROBOT_STATUS"
    command_channel: str = "SSM_COMMAND"
    ssm_status_channel: str = "SSM_STATUS"
    tracks_channel: str = "SSM_TRACKS"
    sender_id: str = "ssm"
    status_rate_hz: float = 53.0
    status_latency: float = 0.005
    status_timeout: float = 0.0
    max_future: float = 0.05
    poll_period: float = 0.005
    display_period: float = 0.05
    sequence_base: int = -1
    key_file: str = ""
    authenticate: bool = True

    def command_key(self) -> bytes | None:
        """The command key (None when unauthenticated); raises ValueError if unusable."""
        if not self.authenticate:
            LOGGER.warning("ssm_command_t is sent WITHOUT authentication (authenticate: "
                           "false): any local process can command the robot")
            return None
        return auth.load_key(self.key_file)

    def validate(self, where: str = "robot") -> None:
        """Raises ValueError naming the offending field."""
        from ssm_diagram.scenario import check_model_url

        check_model_url(self.model_url, f"{where}.model_url")
        for name in ("lcm_bus", "status_channel", "command_channel", "sender_id"):
            if not getattr(self, name):
                raise ValueError(f"{where}.{name}: must not be empty")
        if self.status_rate_hz <= 0 or not math.isfinite(self.status_rate_hz):
            raise ValueError(f"{where}.status_rate_hz: must be finite and > 0")
        for name in ("status_latency", "status_timeout", "max_future", "display_period"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise ValueError(f"{where}.{name}: must be finite and >= 0")
        if not (math.isfinite(self.poll_period) and self.poll_period > 0):
            raise ValueError(f"{where}.poll_period: must be finite and > 0")
        if self.sequence_base < -1:
            raise ValueError(f"{where}.sequence_base: must be >= 0, or -1 for the wall clock")
        if self.authenticate and not self.key_file:
            raise ValueError(f"{where}.key_file: name the command key file (python -m "
                             "hardware.auth generate FILE), or set authenticate: false")


@dc.dataclass
class SimScans:
    """Scan source tag !SimScans: the LaserTracker's scanners are simulated in-process."""

    def validate(self, where: str = "scans") -> None:
        pass


@dc.dataclass
class LcmScans:
    """Scan source tag !LcmScans: scans arrive on LCM (via hardware/scanner_bridge.py).

    channels / scanner_ids map a scanner name to its channel and to the
    laser_scan_t.scanner it must carry; missing names use
    ``SSM_SCAN_<NAME>`` and ``scanner_<name>``. timeout is the receivers'
    watchdog; 0 means the tracker's scanner_timeout. device is the scanners'
    wire protocol and unit behind the scanner bridge (hardware/scanner_devices.py:
    !ColaADevice, the default, or !Lms2xxDevice for the LMS 291).
    """

    lcm_bus: str = DEFAULT_BUS
    channels: dict[str, str] = dc.field(default_factory=dict)
    scanner_ids: dict[str, str] = dc.field(default_factory=dict)
    timeout: float = 0.0
    max_future: float = 0.05
    poll_period: float = 0.002
    device: ColaADevice | Lms2xxDevice = dc.field(default_factory=ColaADevice)

    def channel(self, name: str) -> str:
        return self.channels.get(name, scan_channel(name))

    def scanner_id(self, name: str) -> str:
        return self.scanner_ids.get(name, scanner_id(name))

    def validate(self, where: str = "scans") -> None:
        if not self.lcm_bus:
            raise ValueError(f"{where}.lcm_bus: must not be empty")
        self.device.validate(f"{where}.device")
        for name in ("timeout", "max_future"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise ValueError(f"{where}.{name}: must be finite and >= 0")
        if not (math.isfinite(self.poll_period) and self.poll_period > 0):
            raise ValueError(f"{where}.poll_period: must be finite and > 0")


def scan_source_of(tracker) -> SimScans | LcmScans | None:
    """The scan source of a tracker config (None for trackers without scanners)."""
    if not hasattr(tracker, "scanners"):
        return None
    source = getattr(tracker, "scans", None)
    return SimScans() if source is None else source


def uses_lcm(scenario) -> bool:
    """Whether the scenario needs the LCM diagram (the builder's dispatch test)."""
    return isinstance(scenario.robot, LcmRobot) or isinstance(
        scan_source_of(scenario.tracker), LcmScans)


def scan_metadata(name: str, params, source: LcmScans) -> codecs.ScanMetadata:
    """What a laser_scan_t from scanner `name` (LaserScannerParams) must declare."""
    from systems.laser_scanner import beam_angles

    angles = beam_angles(params)
    return codecs.ScanMetadata(
        scanner=source.scanner_id(name), angle_min=float(angles[0]),
        angle_increment=math.radians(params.resolution_deg), num_beams=params.num_beams(),
        range_min=params.min_range, range_max=params.max_range,
        scan_time=1.0 / params.rate_hz)


_LampsFromController = LampsFromController  # moved to hardware.lcm_systems


# Signals a hardware run logs (system, port); the sim's LOGGED_PORTS need the plant.
HARDWARE_LOGGED_PORTS = {
    "robot_status": ("robot_status_receiver", "robot_status"),
    "controller_state": ("robot_status_receiver", "controller_state"),
    "robot_health": ("robot_status_receiver", "health"),
    "robot_circles": ("robot_circles", "robot_circles"),
    "tracked_objects": ("tracker", "tracked_objects"),
    "command": ("ssm_controller", "command"),
    "limiting_pair": ("ssm_controller", "limiting_pair"),
}


@dc.dataclass
class SsmHardwareDiagram:
    """The built LCM diagram, with the same handles as builder.SsmDiagram."""

    diagram: Diagram
    scenario: "Scenario"
    loggers: dict
    delays: list
    kinematics: object
    visualizer: object | None = None
    meshcat: object | None = None
    meshcat_visualizer: object | None = None
    extra: object = None
    lcm_buses: object = None
    lcm: object = None
    bus_interfaces: dict = dc.field(default_factory=dict)
    scanners: list = dc.field(default_factory=list)
    sequence_base: int = 0

    def bus(self, name: str):
        """The DrakeLcmInterface of a bus the diagram uses (e.g. to publish into it)."""
        return self.bus_interfaces[name]

    def set_clock_offset(self, context, clock_offset: float) -> None:
        """diagram_time = host_utime / 1e6 + clock_offset, in every codec system."""
        set_clock_offsets(self.diagram, context, clock_offset)

    def create_simulator(self, *, realtime_rate: float = 1.0,
                         clock_offset: float | None = None) -> Simulator:
        """A simulator ready to run.

        realtime_rate 1.0 paces the diagram to the wall clock (a live run);
        0 runs as fast as possible (replays and tests that inject messages).
        clock_offset None maps the host clock so that now is the diagram's
        start time.
        """
        simulator = Simulator(self.diagram)
        simulator.set_target_realtime_rate(realtime_rate)
        context = simulator.get_mutable_context()
        if self.delays:
            from ssm_diagram.builder import prime_delays

            prime_delays(self, context)
        if clock_offset is None:
            clock_offset = context.get_time() - time.time()
        self.set_clock_offset(context, clock_offset)
        simulator.Initialize()
        return simulator


def _resolve_sequence_base(value: int) -> int:
    return time.time_ns() if value < 0 else int(value)


def make_ssm_hardware_diagram(scenario: "Scenario", meshcat=None, lcm=None, *,
                              with_loggers: bool = True,
                              prebuild_callback=None) -> SsmHardwareDiagram:
    """Builds the SSM diagram whose robot (and scanners) are on LCM.

    Args:
        scenario: robot must be !LcmRobot; tracker a !LaserTracker (scans
            !LcmScans or !SimScans) or an !OracleTracker (simulated people).
        meshcat: optional; adds the SSM circles display.
        lcm: optional DrakeLcmInterface used for every bus instead of
            ApplyLcmBusConfig(scenario.lcm_buses).
        with_loggers: add the HARDWARE_LOGGED_PORTS loggers (memory grows
            with the run; a live run records the bus with lcm-logger instead).
        prebuild_callback: as in builder.make_ssm_diagram.
    """
    from ssm_diagram.laser_tracking import LaserTracker, _StepSource
    from ssm_diagram.models import make_robot_plant
    from systems.human_tracker import HumanTracker
    from systems.laser_scanner import beam_angles
    from systems.oracle_tracker import OracleTracker
    from systems.robot_circles import RobotCircles
    from systems.robot_kinematics import RobotKinematics
    from systems.ssm_controller import SsmController

    scenario.validate()
    robot = scenario.robot
    if not isinstance(robot, LcmRobot):
        raise TypeError("scenario.robot: make_ssm_hardware_diagram needs !LcmRobot, not "
                        f"!{type(robot).__name__}")
    robot.validate("scenario.robot")
    tracker_config = scenario.tracker
    source = scan_source_of(tracker_config)
    if source is not None:
        source.validate("scenario.tracker.scans")

    builder = DiagramBuilder()
    delays: list = []
    used_buses = {}
    if lcm is not None:
        interface = builder.AddNamedSystem("lcm", LcmInterfaceSystem(lcm))
        buses = None

        def bus(name):
            return used_buses.setdefault(name, interface)
    else:
        buses = ApplyLcmBusConfig(
            drake_lcm_buses(getattr(scenario, "lcm_buses", None) or default_lcm_buses()),
            builder)
        unpumped = {}

        def bus(name):
            # Not buses.Find(): in pydrake 1.58 it returns the DrakeLcmInterface
            # base pointer typed as the LcmInterfaceSystem that owns it, without
            # the multiple-inheritance adjustment, and the first use segfaults.
            system_name = f"LcmInterfaceSystem(bus_name={name})"
            if builder.HasSubsystemNamed(system_name):
                return used_buses.setdefault(name, builder.GetSubsystemByName(system_name))
            if name not in buses.GetAllBusNames():
                raise ValueError(f"scenario.lcm_buses: no bus named {name!r}")
            # An opted-out bus (memq://null) is never pumped: nothing arrives,
            # every input goes stale and the robot is kept stopped.
            return used_buses.setdefault(name, unpumped.setdefault(name, DrakeLcm("memq://")))

    sequence_base = _resolve_sequence_base(robot.sequence_base)
    ssm_params = scenario.ssm
    kinematics = RobotKinematics(make_robot_plant(robot.model_url))

    # Robot status (§4) → robot circles.
    robot_lcm = bus(robot.lcm_bus)
    status_sub = builder.AddNamedSystem("robot_status_subscriber", LcmSubscriberSystem(
        robot.status_channel, SafeSerializer(ssm_lcm.robot_status_t), robot_lcm))
    status_rx = builder.AddNamedSystem("robot_status_receiver", RobotStatusReceiver(
        timeout=robot.status_timeout or ssm_params.robot_timeout, max_future=robot.max_future,
        poll_period=robot.poll_period))
    builder.Connect(status_sub.get_output_port(), status_rx.GetInputPort("lcm_message"))
    circles = builder.AddNamedSystem("robot_circles", RobotCircles(
        kinematics, scenario.robot_tracking))
    builder.Connect(status_rx.GetOutputPort("robot_status"), circles.GetInputPort("robot_status"))

    # Tracked objects.
    scanners: list[str] = []
    people = legs = None
    if isinstance(tracker_config, LaserTracker) and isinstance(source, LcmScans):
        scanner_configs = {name: (tracker_config.X_RS(name), beam_angles(params))
                           for name, params in tracker_config.scanners.items()}
        tracker = builder.AddNamedSystem("tracker", HumanTracker(
            scanner_configs, tracker_config.tracker,
            update_period=tracker_config.tracker.scan_period))
        timeout = source.timeout or tracker_config.tracker.scanner_timeout
        scan_lcm = bus(source.lcm_bus)
        for name, params in tracker_config.scanners.items():
            sub = builder.AddNamedSystem(f"scan_subscriber_{name}", LcmSubscriberSystem(
                source.channel(name), SafeSerializer(ssm_lcm.laser_scan_t), scan_lcm))
            rx = builder.AddNamedSystem(f"scan_receiver_{name}", ScanReceiver(
                scan_metadata(name, params, source), timeout=timeout,
                max_future=source.max_future, poll_period=source.poll_period))
            builder.Connect(sub.get_output_port(), rx.GetInputPort("lcm_message"))
            builder.Connect(rx.GetOutputPort("scan"), tracker.GetInputPort(f"scan_{name}"))
            scanners.append(name)
        record = builder.AddNamedSystem("record_background",
                                        _StepSource(tracker_config.record_background_at))
        builder.Connect(record.get_output_port(), tracker.GetInputPort("record_background"))
        tracks = tracker.GetOutputPort("tracked_objects")
    else:
        from ssm_diagram.builder import add_delay
        from ssm_diagram.laser_tracking import add_laser_tracking
        from systems.oracle_tracker import OracleTrackerSystem
        from systems.people import People

        resolution = scenario.delay_resolution
        people = builder.AddNamedSystem(
            "people", People(scenario.people, max_people=max(1, len(scenario.people))))
        legs = people.GetOutputPort("legs")
        if isinstance(tracker_config, OracleTracker):
            tracker = builder.AddNamedSystem(
                "tracker", OracleTrackerSystem(tracker_config, people.max_people))
            builder.Connect(people.GetOutputPort("people"), tracker.get_input_port())
            tracks = add_delay(builder, tracker.GetOutputPort("tracked_objects"),
                               tracker_config.latency, resolution, "tracker_link", delays)
        elif isinstance(tracker_config, LaserTracker):
            laser = add_laser_tracking(
                builder, tracker_config, legs,
                lambda port, latency, name: add_delay(builder, port, latency, resolution,
                                                      name, delays))
            tracks = laser["tracked_objects"]
        else:
            raise TypeError(f"scenario.tracker: unsupported tracker "
                            f"{type(tracker_config).__name__}")
    max_objects = tracker_config.max_objects

    # The SSM controller (§5) and the command link (§6).
    ssm = builder.AddNamedSystem("ssm_controller", SsmController(ssm_params, max_objects))
    builder.Connect(tracks, ssm.GetInputPort("tracked_objects"))
    builder.Connect(circles.GetOutputPort("robot_circles"), ssm.GetInputPort("robot_circles"))
    period = ssm_params.period
    try:
        key = robot.command_key()
    except ValueError as error:
        raise ValueError(f"scenario.robot.key_file: {error}") from None
    sender = builder.AddNamedSystem("command_sender", CommandSender(
        robot.sender_id, sequence_base=sequence_base, key=key))
    builder.Connect(ssm.GetOutputPort("command"), sender.GetInputPort("command"))
    command_pub = builder.AddNamedSystem("command_publisher", LcmPublisherSystem(
        channel=robot.command_channel, serializer=PySerializer(ssm_lcm.ssm_command_t),
        lcm=robot_lcm, publish_period=period, publish_offset=PUBLISH_DELAY))
    builder.Connect(sender.get_output_port(), command_pub.get_input_port())

    status_tx = builder.AddNamedSystem("status_sender", StatusSender(
        ssm_params, max_objects, scanners, sender_id=robot.sender_id,
        sequence_base=sequence_base))
    builder.Connect(ssm.GetOutputPort("command"), status_tx.GetInputPort("command"))
    builder.Connect(ssm.GetOutputPort("limiting_pair"), status_tx.GetInputPort("limiting_pair"))
    builder.Connect(tracks, status_tx.GetInputPort("tracked_objects"))
    builder.Connect(circles.GetOutputPort("robot_circles"),
                    status_tx.GetInputPort("robot_circles"))
    builder.Connect(status_rx.GetOutputPort("health"), status_tx.GetInputPort("robot_health"))
    for name in scanners:
        builder.Connect(builder.GetSubsystemByName(f"scan_receiver_{name}").GetOutputPort(
            "health"), status_tx.GetInputPort(f"scan_health_{name}"))
    # Displays publish at most every display_period, on controller ticks.
    display_period = period * max(1, round(robot.display_period / period))
    if robot.ssm_status_channel:
        status_pub = builder.AddNamedSystem("ssm_status_publisher", LcmPublisherSystem(
            channel=robot.ssm_status_channel, serializer=PySerializer(ssm_lcm.ssm_status_t),
            lcm=robot_lcm, publish_period=display_period, publish_offset=PUBLISH_DELAY))
        builder.Connect(status_tx.get_output_port(), status_pub.get_input_port())
    if robot.tracks_channel:
        tick = getattr(getattr(tracker_config, "tracker", None), "scan_period", None) or (
            1.0 / getattr(tracker_config, "rate_hz", 1.0 / period))
        tracks_period = tick * max(1, round(robot.display_period / tick))
        tracks_tx = builder.AddNamedSystem("tracks_sender", TracksSender(
            max_objects, period=tracks_period, offset=PUBLISH_DELAY,
            sequence_base=sequence_base))
        builder.Connect(tracks, tracks_tx.GetInputPort("tracked_objects"))
        tracks_pub = builder.AddNamedSystem("tracks_publisher", LcmPublisherSystem(
            channel=robot.tracks_channel, serializer=PySerializer(ssm_lcm.tracked_objects_t),
            lcm=robot_lcm, publish_period=tracks_period, publish_offset=PUBLISH_DELAY))
        builder.Connect(tracks_tx.get_output_port(), tracks_pub.get_input_port())

    loggers = {}
    if with_loggers:
        log_period = 1.0 / scenario.log_rate_hz
        ports = dict(HARDWARE_LOGGED_PORTS)
        for name in scanners:
            ports[f"scan_health_{name}"] = (f"scan_receiver_{name}", "health")
        for key, (system_name, port_name) in ports.items():
            port = builder.GetSubsystemByName(system_name).GetOutputPort(port_name)
            loggers[key] = LogVectorOutput(port, builder, log_period)
            loggers[key].set_name(f"log_{key}")

    visualizer = None
    if meshcat is not None:
        from systems.ssm_visualizer import SsmVisualizer

        max_people = people.max_people if people is not None else 1
        visualizer = builder.AddNamedSystem("ssm_visualizer", SsmVisualizer(
            meshcat, scenario, max_objects, max_people))
        if legs is None:
            legs = builder.AddNamedSystem("no_legs", ConstantVectorSource(
                np.zeros(visualizer.GetInputPort("legs").size()))).get_output_port()
        lamps = builder.AddNamedSystem("lamps", LampsFromController())
        builder.Connect(status_rx.GetOutputPort("controller_state"), lamps.get_input_port())
        builder.Connect(legs, visualizer.GetInputPort("legs"))
        builder.Connect(tracks, visualizer.GetInputPort("tracked_objects"))
        builder.Connect(circles.GetOutputPort("robot_circles"),
                        visualizer.GetInputPort("robot_circles"))
        builder.Connect(ssm.GetOutputPort("command"), visualizer.GetInputPort("command"))
        builder.Connect(ssm.GetOutputPort("radii"), visualizer.GetInputPort("radii"))
        builder.Connect(lamps.get_output_port(), visualizer.GetInputPort("lamps"))

    extra = None
    if prebuild_callback is not None:
        extra = prebuild_callback(builder, {
            "kinematics": kinematics, "tracked_objects": tracks,
            "robot_status": status_rx.GetOutputPort("robot_status"),
            "robot_circles": circles.GetOutputPort("robot_circles"),
            "command": ssm.GetOutputPort("command"), "ssm_controller": ssm,
            "legs": legs, "people": people.GetOutputPort("people") if people else None})

    diagram = builder.Build()
    diagram.set_name("ssm_hardware_diagram")
    return SsmHardwareDiagram(
        diagram=diagram, scenario=scenario, loggers=loggers, delays=delays,
        kinematics=kinematics, visualizer=visualizer, meshcat=meshcat, extra=extra,
        lcm_buses=buses, lcm=lcm, bus_interfaces=used_buses, scanners=scanners,
        sequence_base=sequence_base)


# --------------------------------------------------------------------------
# Loading hardware scenarios.


def load_hardware_scenario(name_or_file: str | None = None, overrides: str | None = None):
    """load_scenario() that also finds the scenarios under hardware/scenarios/."""
    from ssm_diagram import scenario as scenario_module

    path = None if name_or_file is None else str(resolve_hardware_scenario(name_or_file))
    return scenario_module.load_scenario(path, overrides)


def resolve_hardware_scenario(name_or_file: str):
    """A scenario under hardware/scenarios/, a shipped one, or a path."""
    from pathlib import Path

    from ssm_diagram.scenario import resolve_scenario_path

    candidate = Path(__file__).resolve().parents[1] / "hardware" / "scenarios" / (
        f"{name_or_file}.yaml")
    if candidate.exists() and not Path(name_or_file).exists():
        return candidate
    return resolve_scenario_path(name_or_file)
