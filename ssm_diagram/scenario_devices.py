"""Scenario data for the devices: which robot, which scan source, which tracker, which buses.

Data only: these dataclasses are loaded from YAML by ``yaml_load_typed``
(ssm_diagram.scenario) and read by the builders; they import no builder.
A device is chosen per device by YAML tag, as in Drake's hardware_sim:

* ``robot: !SimRobot`` (the MultibodyPlant robot) or ``!LcmRobot`` (a real
  robot controller behind hardware.robot_bridge);
* ``tracker: !OracleTracker`` (ground-truth people) or ``!LaserTracker``, whose
  ``scans`` are ``!SimScans`` (simulated scanners), ``!LcmScans`` (real
  scanners behind hardware.scanner_bridge) or ``!BagScans`` (the scans of a
  ROS recording, hardware.rosbag).
"""

import dataclasses as dc
import functools
import math
from pathlib import Path
import typing

import numpy as np
from pydrake.lcm import DrakeLcmParams
from pydrake.multibody.parsing import PackageMap

from hardware import DEFAULT_LCM_URL
from hardware.recorded_scanner import ReplaySchedule
from hardware.rosbag import RecordedScans, RecordingError, check_recording_path, read_scans
from hardware.scanner_devices import ColaADevice, Lms2xxDevice
import robot_models
from systems.config_checks import (
    Checks,
    Validation,
    boolean,
    fail,
    integer,
    non_empty,
    non_negative,
    one_of,
    positive,
    shape,
)
from systems.geometry2d import Pose2d
from systems.occlusion.types import OcclusionParams
from systems.tracking.oracle import OracleTracker
from systems.tracking.params import HumanTrackerParams
from systems.world.laser_scanner_params import LaserScannerParams, beam_angles

DEFAULT_BUS = "default"


def check_package_xml(paths, where: str) -> None:
    """Raises ValueError naming the field if a package.xml file does not exist."""
    for k, path in enumerate(paths):
        if not Path(path).is_file():
            fail(f"{where}[{k}]", "an existing package.xml file", path)


def _package_dirs(package_xml) -> dict[str, Path]:
    """name -> directory of our own package and of the package.xml files' packages."""
    package_map = PackageMap.MakeEmpty()
    for path in [robot_models.PACKAGE_XML, *package_xml]:
        if Path(path).is_file():
            package_map.AddPackageXml(str(path))
    return {name: Path(package_map.GetPath(name)) for name in package_map.GetPackageNames()}


def check_model_url(url: str, where: str, package_xml=()) -> Path:
    """The file a model URL names; raises ValueError naming the field if it does not exist.

    Only local models are accepted: package:// URLs of ssm_models and of the packages of
    `package_xml`, file:// URLs and plain paths. drake_models would be downloaded from the
    internet at run time.
    """
    if url.startswith("package://"):
        package, _, rest = url[len("package://") :].partition("/")
        dirs = _package_dirs(package_xml)
        if package not in dirs:
            fail(
                where,
                f"in package {' or '.join(sorted(dirs))}",
                url,
                why="only local models are allowed, nothing is downloaded; a package of your own "
                "needs its package.xml in scenario.package_xml",
            )
        path = dirs[package] / rest
    elif url.startswith("file://"):
        path = Path(url[len("file://") :])
    elif "://" in url:
        fail(where, "a package:// or file:// URL or a path", url, why="nothing is downloaded")
    else:
        path = Path(url)
    if not path.is_file():
        fail(where, "an existing model file", url, why=f"looked for {path}")
    return path


# ---------------------------------------------------------------------------
# LCM buses.


@dc.dataclass
class LcmBusParams:
    """One LCM bus of ``scenario.lcm_buses`` (the fields of DrakeLcmParams).

    A dataclass rather than DrakeLcmParams itself, so that scenarios compare
    equal field by field (DrakeLcmParams has no ``==``).
    """

    # The LCM URL; ``memq://null`` opts the bus out of LCM (nothing is pumped: inputs go stale,
    # the robot stays stopped).
    lcm_url: str = DEFAULT_LCM_URL
    # Appended to every channel name on this bus.
    channel_suffix: str = ""
    # Whether DrakeLcm defers its initialisation until first used.
    defer_initialization: bool = False

    CHECKS: typing.ClassVar[Checks] = (non_empty("lcm_url"), boolean("defer_initialization"))

    def validate(self, where: str = "lcm_bus") -> None:
        """Raises ValueError naming the offending field."""
        Validation(self, where).finish()

    def to_drake(self) -> DrakeLcmParams:
        return DrakeLcmParams(
            lcm_url=self.lcm_url,
            channel_suffix=self.channel_suffix,
            defer_initialization=self.defer_initialization,
        )


def default_lcm_buses() -> dict[str, LcmBusParams]:
    """One bus, ``default``, on LCM's default multicast group with ttl=0."""
    return {DEFAULT_BUS: LcmBusParams()}


def drake_lcm_buses(buses: dict[str, LcmBusParams]) -> dict[str, DrakeLcmParams]:
    """scenario.lcm_buses as ApplyLcmBusConfig wants them."""
    return {name: params.to_drake() for name, params in buses.items()}


# ---------------------------------------------------------------------------
# The robot.


@dc.dataclass
class SimRobot:
    """Scenario tag !SimRobot: the MultibodyPlant robot with a simulated controller.

    The joint servo is computed-torque PD (inverse dynamics of the robot) on every joint.
    """

    # The model the scenario's directives add that is the robot (its add_model name).
    model: str = robot_models.ROBOT_MODEL_NAME
    # The rate of §4's position reports (Hz); 53 Hz in App. C.
    status_rate_hz: float = 53.0
    # The latency of the position reports' TCP/IP link (s).
    status_latency: float = 0.02
    # The joint servo's bandwidth (rad/s).
    servo_bandwidth: float = 80.0
    # The joint servo's damping ratio.
    servo_damping: float = 1.0

    CHECKS: typing.ClassVar[Checks] = (
        positive("status_rate_hz", "servo_bandwidth", "servo_damping"),
        non_negative("status_latency"),
    )

    def validate(self, where: str = "robot") -> None:
        """Raises ValueError naming the offending field."""
        v = Validation(self, where)
        v.require(bool(self.model), "model", "the name of the robot's model")
        v.finish()


@dc.dataclass
class LcmRobot:
    """Scenario tag !LcmRobot: the robot is on the LCM bus (via hardware.robot_bridge)."""

    # The model the scenario's directives add that is the robot (its add_model name), for the
    # kinematics and the display.
    model: str = robot_models.ROBOT_MODEL_NAME
    # The name of the bus in ``scenario.lcm_buses`` that the robot and the SSM's outputs use.
    lcm_bus: str = DEFAULT_BUS
    # The channel of the robot's robot_status_t reports.
    status_channel: str = "SSM_ROBOT_STATUS"
    # The channel of the SSM's ssm_command_t commands.
    command_channel: str = "SSM_COMMAND"
    # The channel of the SSM's ssm_status_t (empty: not published).
    ssm_status_channel: str = "SSM_STATUS"
    # The channel of the tracked people, tracked_objects_t (empty: not published).
    tracks_channel: str = "SSM_TRACKS"
    # The channel of the occluded regions, occlusion_regions_t (empty: not published).
    occlusion_channel: str = "SSM_OCCLUSION"
    # The sender id the SSM's messages carry, and the robot bridge checks.
    sender_id: str = "ssm"
    # The rate the real link delivers reports at (Hz); only for the timing budget
    # (ssm_diagram.timing), as SimRobot's.
    status_rate_hz: float = 53.0
    # The real link's latency (s); only for the timing budget, as SimRobot's.
    status_latency: float = 0.005
    # The status receiver's watchdog (s); 0 means the SSM controller's robot_timeout.
    status_timeout: float = 0.0
    # A report stamped more than this after the diagram time is refused (s).
    max_future: float = 0.05
    # The SSM side's latency budget (s): while it is further behind the wall clock than this,
    # it sends only STOP (STALE_INPUT), never a RESUME or SLOW computed from inputs that old
    # (hardware.lcm_senders.StaleInputGuard).
    max_lag: float = 0.05
    # The status receiver's poll period (s).
    poll_period: float = 0.005
    # The displays (status, tracks, occlusion) publish at most this often, on their producers'
    # ticks (s).
    display_period: float = 0.05
    # The first command sequence; -1 means the wall clock in ns when the diagram is built, so a
    # restarted SSM keeps its command sequences increasing.
    sequence_base: int = -1
    # The file of the HMAC key that signs every ssm_command_t (hardware.auth;
    # ``python -m hardware.auth generate FILE``).
    key_file: str = ""
    # False sends unsigned commands and accepts unsigned robot reports instead (warned).
    authenticate: bool = True
    # The file of the robot bridge's HMAC key, which every robot_status_t must be signed with
    # (hardware.auth).
    status_key_file: str = ""
    # A report whose TCP lies further than this from the TCP its joints give (the robot model's
    # kinematics) is refused, and the reports are held for the receiver's timeout, a stop (m;
    # docs/lcm_receivers.md, "Faults").
    tcp_tolerance: float = 0.02

    CHECKS: typing.ClassVar[Checks] = (
        non_empty("lcm_bus", "status_channel", "command_channel", "sender_id"),
        positive("status_rate_hz", "poll_period", "max_lag", "tcp_tolerance"),
        non_negative("status_latency", "status_timeout", "max_future", "display_period"),
        integer("sequence_base", low=-1, why="-1 is the wall clock"),
        boolean("authenticate"),
    )

    def validate(self, where: str = "robot") -> None:
        """Raises ValueError naming the offending field."""
        v = Validation(self, where)
        v.require(bool(self.model), "model", "the name of the robot's model")
        if v.ok("authenticate") and self.authenticate:
            v.require(
                bool(self.key_file),
                "key_file",
                "the name of the command key file",
                why="python -m hardware.auth generate FILE makes one; "
                "authenticate: false sends unsigned commands",
            )
            v.require(
                bool(self.status_key_file),
                "status_key_file",
                "the name of the robot bridge's key file",
                why="python -m hardware.auth generate FILE makes one; "
                "authenticate: false accepts unsigned reports",
            )
        v.finish()


# ---------------------------------------------------------------------------
# Scan sources and the laser tracker.


def scan_channel(name: str) -> str:
    """The default LCM channel of scanner `name`."""
    return f"SSM_SCAN_{name.upper()}"


def scanner_id(name: str) -> str:
    """The default laser_scan_t.scanner of scanner `name`."""
    return f"scanner_{name}"


@dc.dataclass
class SimScans:
    """Scan source tag !SimScans: the LaserTracker's scanners are simulated in-process."""

    CHECKS: typing.ClassVar[Checks] = ()

    def validate(self, where: str = "scans") -> None:
        """Nothing to check: the scanners' own parameters are validated with the tracker."""
        Validation(self, where).finish()


@dc.dataclass
class ScanExpectation:
    """What a scanner's own geometry must be (LcmScans with ``geometry: device``); 0 checks
    nothing."""

    # The beam count.
    num_beams: int = 0
    # The angular step (deg).
    resolution_deg: float = 0.0
    # The field of view (deg).
    fov_deg: float = 0.0

    CHECKS: typing.ClassVar[Checks] = (
        integer("num_beams", low=0),
        non_negative("resolution_deg", "fov_deg"),
    )

    def validate(self, where: str = "expect") -> None:
        """Raises ValueError naming the offending field."""
        Validation(self, where).finish()


SCAN_GEOMETRY_SOURCES = ("scenario", "device")


@dc.dataclass
class LcmScans:
    """Scan source tag !LcmScans: scans arrive on LCM (via hardware.scanner_bridge).

    geometry: where each scanner's beams (count, start angle, step, range) come from.
    ``scenario`` (the default): its LaserScannerParams, and a scan that declares another
    geometry is refused. ``device``: the first valid laser_scan_t of the scanner, which the
    scanner bridge fills from the CoLa-A or LMS2xx telegrams, waited for up to
    geometry_timeout when the diagram is built (hardware.scan_geometry), then held to for every
    later scan; ``expect`` may name what it must be per scanner (ScanExpectation), checked then.
    With authentication, the geometry too comes only from a scan signed with the scanner bridge's
    key.
    """

    # The name of the bus in ``scenario.lcm_buses`` the scans arrive on.
    lcm_bus: str = DEFAULT_BUS
    # Scanner name -> channel; a missing name uses ``SSM_SCAN_<NAME>``.
    channels: dict[str, str] = dc.field(default_factory=dict)
    # Scanner name -> the laser_scan_t.scanner it must carry; a missing name uses
    # ``scanner_<name>``.
    scanner_ids: dict[str, str] = dc.field(default_factory=dict)
    # The scan receivers' watchdog (s); 0 means the tracker's scanner_timeout.
    timeout: float = 0.0
    # A scan stamped more than this after the diagram time is refused (s).
    max_future: float = 0.05
    # The scan receivers' poll period (s).
    poll_period: float = 0.002
    # The scanners' wire protocol and unit behind the scanner bridge (hardware.scanner_devices):
    # !ColaADevice (the default) or !Lms2xxDevice (the LMS 291).
    device: ColaADevice | Lms2xxDevice = dc.field(default_factory=ColaADevice)
    # Where each scanner's beams come from: ``scenario`` or ``device`` (the class docstring).
    geometry: str = "scenario"
    # With ``geometry: device``, how long the build waits for each scanner's first scan (s).
    geometry_timeout: float = 5.0
    # Scanner name -> what its device's geometry must be, checked with ``geometry: device``.
    expect: dict[str, ScanExpectation] = dc.field(default_factory=dict)
    # The file of the scanner bridge's HMAC key, which every laser_scan_t must be signed with
    # (hardware.auth).
    key_file: str = ""
    # False accepts unsigned scans instead (warned).
    authenticate: bool = True

    def channel(self, name: str) -> str:
        return self.channels.get(name, scan_channel(name))

    def scanner_id(self, name: str) -> str:
        return self.scanner_ids.get(name, scanner_id(name))

    CHECKS: typing.ClassVar[Checks] = (
        non_empty("lcm_bus"),
        non_negative("timeout", "max_future"),
        positive("poll_period", "geometry_timeout"),
        one_of("geometry", choices=SCAN_GEOMETRY_SOURCES),
        boolean("authenticate"),
    )

    def validate(self, where: str = "scans") -> None:
        """Raises ValueError naming the offending field."""
        v = Validation(self, where)
        v.include("device")
        for name, expectation in self.expect.items():
            v.include(f"expect.{name}", expectation)
        if v.ok("authenticate") and self.authenticate:
            v.require(
                bool(self.key_file),
                "key_file",
                "the name of the scanner bridge's key file",
                why="python -m hardware.auth generate FILE makes one; "
                "authenticate: false accepts unsigned scans",
            )
        v.finish()


@functools.lru_cache(maxsize=8)
def _recorded(path: str, modified_ns: int, size: int, topic: str) -> RecordedScans:
    recording = read_scans(path, topic)
    recording.stamps.flags.writeable = False
    recording.ranges.flags.writeable = False
    return recording


def recorded_scans(path, topic: str) -> RecordedScans:
    """read_scans (hardware.rosbag), read once per file version and topic (read-only arrays)."""
    path = check_recording_path(path).resolve()
    stat = path.stat()
    return _recorded(str(path), stat.st_mtime_ns, stat.st_size, topic)


@dc.dataclass
class BagScans:
    """Scan source tag !BagScans: the scans of a ROS recording, replayed at their stamps.

    hardware.rosbag reads the recording, with no ROS installation. The names of ``topics`` are
    the tracker's scanners (other entries of ``scanners`` are not used), and each needs its pose
    in ``registration`` (X_TS: where the recorded scanner stood). Each scanner's beam layout,
    range and rate come from its messages; the replay is periodic at the recording's mean
    period (hardware.recorded_scanner). After its last scan a scanner falls silent, and the
    tracker reports unhealthy. The recorded people have no ground truth: a trial's verdict,
    which measures the simulated people's distance to the robot, sees nobody; the command and
    its reasons show what the SSM did.
    """

    # A ROS 1 ``.bag``, a ROS 2 ``.db3`` or ``.mcap`` file, or a ROS 2 recording folder; a
    # relative path is taken from the current directory.
    path: str = ""
    # Scanner name -> its ``sensor_msgs/LaserScan`` topic.
    topics: dict[str, str] = dc.field(default_factory=lambda: {"a": "/scan"})
    # The diagram time of the recording's first scan; every stamp keeps its offset from it (s).
    start_time: float = 0.0
    # The time from a scan's stamp to its arrival at the tracker (s).
    latency: float = 0.0

    CHECKS: typing.ClassVar[Checks] = (non_negative("start_time", "latency"),)

    def recording(self, name: str) -> RecordedScans:
        """The recorded scans of scanner `name` (read once per file version)."""
        return recorded_scans(self.path, self.topics[name])

    def validate(self, where: str = "scans") -> None:
        """Raises ValueError naming the offending field; reads every topic once."""
        v = Validation(self, where)
        readable = "a ROS recording (.bag, .db3, .mcap or a ROS 2 folder)"
        if v.require(bool(self.path), "path", readable):
            try:
                check_recording_path(self.path)
            except RecordingError as error:
                v.fail("path", readable, why=str(error))
        v.require(bool(self.topics), "topics", "at least one scanner topic")
        for name, topic in self.topics.items():
            if not v.require(bool(topic), f"topics.{name}", "a topic", value=topic):
                continue
            if not v.ok("path"):
                continue
            try:
                self.recording(name)
            except ValueError as error:
                v.fail(
                    f"topics.{name}",
                    "a sensor_msgs/LaserScan topic of the recording",
                    value=topic,
                    why=str(error),
                )
        v.finish()


def _default_scanners() -> dict[str, LaserScannerParams]:
    scanners = {}
    for name, frame in (("a", "scanner_a_mount"), ("b", "scanner_b_mount")):
        mount = robot_models.scanner_mounts()[frame]
        scanners[name] = LaserScannerParams(
            name=name,
            mount_x=mount.x,
            mount_y=mount.y,
            mount_z=mount.z,
            mount_yaw=mount.yaw,
            seed=1 if name == "a" else 2,
        )
    return scanners


def _cell_tracker_params() -> HumanTrackerParams:
    # The monitored region must contain the floor within S of everything the robot
    # can reach, or a person is first seen already inside S (ssm_diagram.coverage). The robot's circles span about
    # x in [-1.0, 1.0] (rail travel of the §9 trials) and y in [0, 1.0]; with
    # S = 2.15 m that is x in [-3.2, 3.2], y in [-2.2, 3.2].
    return HumanTrackerParams(
        monitored_region=[-4.5, 4.5, -4.0, 4.5], protected_region=[-3.5, 3.5, -3.0, 3.5]
    )


def _cell_occlusion_params() -> OcclusionParams:
    # The protected polygon is derived from the cell (ssm_diagram.coverage).
    return OcclusionParams(protected_polygon=[])


@dc.dataclass
class LaserTracker:
    """Scenario tag !LaserTracker: the scanners and the tracker of §3.

    The tracker maps scanner S's points into the robot frame with X_RS = X_RT * X_TS. With
    real, unsynchronised scanners the tracker ticks faster than the scans so that it misses
    none; the occlusion detector only needs a fresh picture each scan period, and a slower tick
    adds its difference to the human path of the timing budget. Design: docs/occlusion.md (the
    default protected polygon and why the cell has no static blind spot inside it).
    """

    # The tracker's tunables (systems.tracking.params).
    tracker: HumanTrackerParams = dc.field(default_factory=_cell_tracker_params)
    # The scanners by name (systems.world.laser_scanner_params): their true mounts and beams.
    scanners: dict[str, LaserScannerParams] = dc.field(default_factory=_default_scanners)
    # X_TS per scanner (tracker frame T), e.g. from ``ssm-calibrate scanners``. A scanner left
    # out is registered at its mount pose (a perfect calibration, as in simulation; with real
    # scanners, calibrate them and give their poses here).
    registration: dict[str, Pose2d] = dc.field(default_factory=dict)
    # X_RT, from ``ssm-calibrate robot``.
    tracker_to_robot: Pose2d = dc.field(default_factory=Pose2d)
    # When the background is recorded (s); the cell must be empty then, people enter later.
    record_background_at: float = 0.0
    # Where the scans come from, by YAML tag: !SimScans, !LcmScans or !BagScans (with !BagScans
    # the scanners are its topics' names, see scanner_names, and their beams, range and rate
    # are the recording's, see beams).
    scans: SimScans | LcmScans | BagScans = dc.field(default_factory=SimScans)
    # The occluded-region detector of Appendix A, the same with simulated and with real
    # scanners; ``enabled: false`` leaves it out of the diagram and the SSM controller without
    # an occlusion input. Its protected polygon, when empty (the default), is derived from the
    # floor and the robot's reach (ssm_diagram.coverage); a given one must contain that.
    occlusion: OcclusionParams = dc.field(default_factory=_cell_occlusion_params)
    # Extra latency of the occlusion output beyond the tracker's processing latency (s); 0: the
    # detector runs beside the tracker and finishes within it (ssm-bench gives its compute
    # time).
    occlusion_latency: float = 0.0
    # The detector's tick (s); 0 means the tracker's tick.
    occlusion_period: float = 0.0
    # With simulated scans, how far a scanner's registration (X_RT * X_TS) may be from its
    # mount pose (m, and rad of yaw) before it is refused ("error") or only warned about
    # ("warn"): the occluded-space reasoning trusts the registration (docs/occluded_space.md).
    registration_tolerance: list[float] = dc.field(default_factory=lambda: [0.05, 0.035])
    registration_check: str = "error"

    @property
    def max_objects(self) -> int:
        """Capacity of the tracked-objects port."""
        return self.tracker.max_objects

    CHECKS: typing.ClassVar[Checks] = (
        non_negative("record_background_at", "occlusion_latency", "occlusion_period"),
        shape("registration_tolerance", dims=(2,)),
        non_negative("registration_tolerance"),
        one_of("registration_check", choices=("error", "warn")),
    )

    def validate(self, where: str = "tracker") -> None:
        """Raises ValueError naming the offending field."""
        v = Validation(self, where)
        v.require(bool(self.scanners), "scanners", "at least one scanner")
        for name, params in self.scanners.items():
            v.include(f"scanners.{name}", params)
        registered = sorted(self.registration)
        for name in self.scanner_names():
            if name not in self.scanners:
                v.fail(
                    "scanners",
                    "a scanner per scanner the tracker reads",
                    value=sorted(self.scanners),
                    why=f"scanner {name!r} is missing",
                )
        for name in registered:
            if name not in self.scanners:
                v.fail(
                    "registration",
                    "a pose per scanner",
                    value=registered,
                    why=f"no scanner {name!r}",
                )
        if isinstance(self.scans, LcmScans):
            for name in sorted(set(self.scans.expect) - set(self.scanners)):
                v.fail(
                    "scans.expect",
                    "keyed by the names of scanners",
                    value=sorted(self.scans.expect),
                    why=f"no scanner {name!r}",
                )
        checkable = v.ok("registration_tolerance", "registration_check", "registration")
        if checkable and isinstance(self.scans, SimScans) and self.registration_check == "error":
            for name, off in self.registration_errors().items():
                v.fail(
                    f"registration.{name}",
                    f"within {self.registration_tolerance} (m, rad) of the scanner's mount pose",
                    value=[round(off[0], 3), round(off[1], 3)],
                    why="off by (m, rad); set registration_check: warn to run anyway",
                )
        v.include("tracker")
        v.include("scans")
        v.collect("occlusion", lambda where: self.occlusion.validate(where, derived_ok=True))
        v.finish()

    def scanner_names(self) -> tuple[str, ...]:
        """The scanners the tracker reads: the topics of !BagScans, else every scanner."""
        if isinstance(self.scans, BagScans):
            return tuple(self.scans.topics)
        return tuple(self.scanners)

    def beams(self, name: str) -> tuple[np.ndarray, float]:
        """(beam angles in S (rad), max range (m)) of scanner `name`: the recording's
        with !BagScans, else its LaserScannerParams'."""
        if isinstance(self.scans, BagScans):
            geometry = self.scans.recording(name).geometry
            return geometry.angles(), geometry.range_max
        params = self.scanners[name]
        return beam_angles(params), params.max_range

    def scan_timing(self) -> tuple[float, float]:
        """(scan period, transmission latency) (s) of the slowest scanner the tracker
        reads; a recording's period is its mean, its latency the longest from a
        stamp to the replay's output (hardware.recorded_scanner)."""
        if isinstance(self.scans, BagScans):
            timings = []
            for name in self.scanner_names():
                recording = self.scans.recording(name)
                schedule = ReplaySchedule(
                    recording.stamps, recording.period(), 0.0, self.scans.latency
                )
                timings.append((schedule.period, float(schedule.delays().max())))
            return max(timings, key=sum)
        slowest = max(
            (self.scanners[name] for name in self.scanner_names()),
            key=lambda p: 1.0 / p.rate_hz + p.transmission_latency,
        )
        return 1.0 / slowest.rate_hz, slowest.transmission_latency

    def background_recorded_at(self) -> float:
        """When the tracker's background has been recorded (s): record_background_at plus
        (background_frames + 2) scan periods, the background's frames and two scans more. The
        cell must be empty until then (the campaign's people and the browser check's mannequin
        enter later)."""
        params = self.tracker
        return self.record_background_at + (params.background_frames + 2) * params.scan_period

    def occlusion_tick(self) -> float:
        """The occlusion detector's update period (s)."""
        return self.occlusion_period or self.tracker.scan_period

    def X_TS(self, name: str) -> Pose2d:
        """Scanner `name`'s registration: the scenario's, or its mount pose."""
        if name in self.registration:
            return self.registration[name]
        mount = self.scanners[name]
        return Pose2d(mount.mount_x, mount.mount_y, mount.mount_yaw)

    def X_RS(self, name: str) -> Pose2d:
        """Where the tracker believes scanner `name` is, in the robot frame: X_RT * X_TS."""
        return self.tracker_to_robot.compose(self.X_TS(name))

    def registration_errors(self) -> dict[str, tuple[float, float]]:
        """name -> (distance (m), yaw difference (rad)) of each scanner whose registration is
        farther from its mount pose than registration_tolerance."""
        out = {}
        for name in self.scanner_names():
            if name not in self.scanners:
                continue
            mount, belief = self.scanners[name], self.X_RS(name)
            distance = math.hypot(belief.x - mount.mount_x, belief.y - mount.mount_y)
            yaw = abs(math.remainder(belief.yaw - mount.mount_yaw, 2 * math.pi))
            if distance > self.registration_tolerance[0] or yaw > self.registration_tolerance[1]:
                out[name] = (distance, yaw)
        return out


Tracker = OracleTracker | LaserTracker
Robot = SimRobot | LcmRobot


def uses_lcm(scenario) -> bool:
    """Whether any device of the scenario is on LCM (then the diagram runs in real time)."""
    return isinstance(scenario.robot, LcmRobot) or (
        isinstance(scenario.tracker, LaserTracker) and isinstance(scenario.tracker.scans, LcmScans)
    )
