"""Pure conversions between the ssm_lcm messages and the port vectors.

The port vectors are the fixed-size layouts of :mod:`systems.formats`; the
messages are the lcm-gen bindings of ``hardware/lcmtypes/*.lcm``. Nothing here
touches a bus, a clock or a socket, so every function is testable on its own
and the Drake codec systems stay thin wrappers.

Conventions:

* **Clocks.** A message carries ``utime`` in integer µs on the clock of its
  producer (scanner, robot controller, tracker, SSM controller; App. C of
  NISTIR 7851: "relative time stamps from independent and unknown epochs").
  A port vector carries seconds on the diagram clock. Every conversion takes
  an explicit, keyword-only ``clock_offset`` [s] defined by::

      diagram_time = producer_time + clock_offset

  The offset is applied in integer µs (``round(clock_offset * 1e6)``) before
  the one conversion to float, so a round trip is exact to the µs while the
  diagram stamp is below 2**51 µs (~71 years; float64 resolution), even when
  the producer counts µs since the Unix epoch.
* **Encoding** (vector → message) is for data this process produced; a
  malformed vector is a programming error and raises ``ValueError``.
* **Validation** (``validate_*``) is for data that arrived from outside. It
  never raises for a malformed message: it returns a short reason string, or
  ``None`` when the message is acceptable. Decoding (message → vector)
  assumes a validated message.
* :class:`SequenceGuard` rejects replayed and out-of-order messages.
"""

import dataclasses as dc
import math
import numbers

import numpy as np

from hardware.lcmtypes.generated import ssm_lcm
from systems import formats

MICROS_PER_SECOND = 1_000_000

Reason = str | None
"""A validation result: None when acceptable, otherwise why not."""


# --------------------------------------------------------------------------
# Time stamps.


def _offset_us(clock_offset: float) -> int:
    if not math.isfinite(clock_offset):
        raise ValueError(f"clock_offset must be finite, not {clock_offset}")
    return round(clock_offset * MICROS_PER_SECOND)


def utime_to_seconds(utime: int, *, clock_offset: float) -> float:
    """Producer µs → diagram seconds (see the module docstring)."""
    return (int(utime) + _offset_us(clock_offset)) / MICROS_PER_SECOND


def seconds_to_utime(stamp: float, *, clock_offset: float) -> int:
    """Diagram seconds → producer µs; the inverse of utime_to_seconds()."""
    if not math.isfinite(stamp):
        raise ValueError(f"cannot convert the stamp {stamp} to utime")
    return round(stamp * MICROS_PER_SECOND) - _offset_us(clock_offset)


def _as_int(value: float, what: str) -> int:
    if not math.isfinite(value) or value != round(value):
        raise ValueError(f"{what} must be an integer, not {value}")
    return int(value)


# --------------------------------------------------------------------------
# Plausibility limits for incoming data.


@dc.dataclass(frozen=True)
class Limits:
    """What validation considers absurd. All SI units."""

    # Any position (TCP, tracked object, occlusion vertex) in the robot frame.
    max_abs_position: float = 100.0
    # Any joint: rail in m, arm joints in rad (multi-turn wrists allowed).
    max_abs_joint: float = 100.0
    max_abs_joint_velocity: float = 50.0
    # A tracked object's speed; humans do not exceed ~3 m/s, vehicles a few.
    max_object_speed: float = 10.0
    max_object_radius: float = 5.0
    max_ranges: int = 10_000
    max_objects: int = 1_000
    max_vertices: int = 10_000
    max_turns: int = 16
    max_abs_turns: int = 16
    max_name_length: int = 64
    # How far an object's own stamp may lie after the message stamp.
    max_object_future_us: int = 1_000


DEFAULT_LIMITS = Limits()


def _finite(values) -> bool:
    return bool(np.all(np.isfinite(np.asarray(values, dtype=float))))


def _is_int(value) -> bool:
    return isinstance(value, numbers.Integral) and not isinstance(value, bool)


def _check_header(msg, limits: Limits) -> Reason:
    if not _is_int(msg.utime) or msg.utime < 0:
        return f"bad utime {msg.utime!r}"
    if hasattr(msg, "sequence") and (not _is_int(msg.sequence) or msg.sequence < 0):
        return f"bad sequence {msg.sequence!r}"
    return None


def _check_array(values, count, name: str) -> Reason:
    if not _is_int(count) or count < 0:
        return f"bad {name} count {count!r}"
    try:
        length = len(values)
    except TypeError:
        return f"{name} is not a sequence"
    if length != count:
        return f"{name} has {length} entries but the count says {count}"
    return None


# --------------------------------------------------------------------------
# Laser scans: laser_scan_t ↔ [stamp, valid, ranges...].


@dc.dataclass(frozen=True)
class ScanMetadata:
    """The fixed description of one scanner's beams (scanner frame S)."""

    scanner: str
    angle_min: float  # rad
    angle_increment: float  # rad
    num_beams: int
    range_min: float  # m
    range_max: float  # m
    scan_time: float = 0.0  # s

    def angles(self) -> np.ndarray:
        """Beam angles [rad] in S."""
        return self.angle_min + self.angle_increment * np.arange(self.num_beams)


def scan_vector_to_msg(
    vector: np.ndarray,
    metadata: ScanMetadata,
    *,
    sequence: int,
    clock_offset: float,
    intensities: np.ndarray | None = None,
) -> ssm_lcm.laser_scan_t:
    """A scan port vector → laser_scan_t (float32 ranges; inf and NaN kept)."""
    stamp, valid, ranges = formats.unpack_scan(vector)
    if ranges.size != metadata.num_beams:
        raise ValueError(f"scan has {ranges.size} beams, metadata says {metadata.num_beams}")
    msg = ssm_lcm.laser_scan_t()
    msg.utime = seconds_to_utime(stamp, clock_offset=clock_offset)
    msg.sequence = int(sequence)
    msg.scanner = metadata.scanner
    msg.valid = valid
    msg.angle_min = float(metadata.angle_min)
    msg.angle_increment = float(metadata.angle_increment)
    msg.scan_time = float(metadata.scan_time)
    msg.range_min = float(metadata.range_min)
    msg.range_max = float(metadata.range_max)
    msg.num_ranges = int(ranges.size)
    msg.ranges = ranges.astype(np.float32).tolist()
    if intensities is None:
        msg.num_intensities, msg.intensities = 0, []
    else:
        intensities = np.asarray(intensities, dtype=np.float32).ravel()
        if intensities.size != ranges.size:
            raise ValueError("intensities must have one entry per beam")
        msg.num_intensities, msg.intensities = int(intensities.size), intensities.tolist()
    return msg


def scan_msg_to_vector(msg: ssm_lcm.laser_scan_t, *, clock_offset: float) -> np.ndarray:
    """laser_scan_t → scan port vector. Validate first (validate_scan)."""
    ranges = np.asarray(msg.ranges, dtype=np.float32).astype(float)
    stamp = utime_to_seconds(msg.utime, clock_offset=clock_offset)
    return formats.pack_scan(stamp, bool(msg.valid), ranges)


def scan_metadata_of(msg: ssm_lcm.laser_scan_t) -> ScanMetadata:
    """The metadata a laser_scan_t declares."""
    return ScanMetadata(
        scanner=msg.scanner,
        angle_min=float(msg.angle_min),
        angle_increment=float(msg.angle_increment),
        num_beams=int(msg.num_ranges),
        range_min=float(msg.range_min),
        range_max=float(msg.range_max),
        scan_time=float(msg.scan_time),
    )


def validate_scan(
    msg: ssm_lcm.laser_scan_t,
    expected: ScanMetadata | None = None,
    *,
    limits: Limits = DEFAULT_LIMITS,
    angle_tolerance: float = 1e-6,
) -> Reason:
    """Why a received laser_scan_t is unusable, or None.

    With ``expected``, the scanner name, beam count, angles and range limits
    must match the configured scanner (a scanner reconfigured behind the
    tracker's back must not be silently re-interpreted).
    """
    if (reason := _check_header(msg, limits)) is not None:
        return reason
    if not isinstance(msg.scanner, str) or not 0 < len(msg.scanner) <= limits.max_name_length:
        return "bad scanner name"
    if (reason := _check_array(msg.ranges, msg.num_ranges, "ranges")) is not None:
        return reason
    if msg.num_ranges == 0 or msg.num_ranges > limits.max_ranges:
        return f"implausible beam count {msg.num_ranges}"
    if msg.num_intensities not in (0, msg.num_ranges):
        return "intensities must be absent or one per beam"
    if (reason := _check_array(msg.intensities, msg.num_intensities, "intensities")) is not None:
        return reason
    geometry = (msg.angle_min, msg.angle_increment, msg.range_min, msg.range_max, msg.scan_time)
    if not _finite(geometry):
        return "non-finite scan geometry"
    if not msg.angle_increment > 0.0:
        return "angle_increment must be positive"
    if msg.angle_increment * (msg.num_ranges - 1) > 2.0 * math.pi + 1e-6:
        return "scan spans more than a full turn"
    if not 0.0 <= msg.range_min < msg.range_max <= 1000.0:
        return "implausible range limits"
    if msg.scan_time < 0.0:
        return "negative scan_time"
    ranges = np.asarray(msg.ranges, dtype=float)
    finite = ranges[np.isfinite(ranges)]
    if np.any(np.isneginf(ranges)):
        return "range of -inf"
    # A float32 round trip must not push a legal range over its limit.
    slack = 1e-6 * msg.range_max
    if np.any(finite < msg.range_min - slack) or np.any(finite > msg.range_max + slack):
        return "finite range outside [range_min, range_max] (use +inf or NaN)"
    if msg.num_intensities and not _finite(msg.intensities):
        return "non-finite intensity"
    if expected is not None:
        if msg.scanner != expected.scanner:
            return f"scanner {msg.scanner!r} where {expected.scanner!r} was expected"
        if msg.num_ranges != expected.num_beams:
            return f"{msg.num_ranges} beams where {expected.num_beams} were expected"
        if (
            abs(msg.angle_min - expected.angle_min) > angle_tolerance
            or abs(msg.angle_increment - expected.angle_increment) > angle_tolerance
        ):
            return "beam angles differ from the configured scanner"
        if (
            abs(msg.range_min - expected.range_min) > 1e-3
            or abs(msg.range_max - expected.range_max) > 1e-3
        ):
            return "range limits differ from the configured scanner"
    return None


# --------------------------------------------------------------------------
# Robot status: robot_status_t ↔ [stamp, x, y, z, roll, pitch, yaw, q0..q6].


@dc.dataclass(frozen=True)
class ArmConfiguration:
    """§4: shoulder left/right, elbow up/down, wrist flip and wrist turns."""

    shoulder: int = ssm_lcm.robot_status_t.SHOULDER_RIGHT
    elbow: int = ssm_lcm.robot_status_t.ELBOW_UP
    wrist: int = ssm_lcm.robot_status_t.WRIST_NOFLIP
    turns: tuple[int, ...] = (0, 0, 0)


@dc.dataclass(frozen=True)
class ControllerState:
    """§6: what the SSM control task on the controller is doing."""

    paused: bool = False
    speed_override: float = 1.0  # fraction
    lamp: int = ssm_lcm.robot_status_t.LAMP_GREEN


def robot_status_to_msg(
    vector: np.ndarray,
    *,
    sequence: int,
    clock_offset: float,
    configuration: ArmConfiguration = ArmConfiguration(),
    controller: ControllerState = ControllerState(),
    joint_velocity: np.ndarray | None = None,
) -> ssm_lcm.robot_status_t:
    """A robot status port vector (+ what it does not carry) → robot_status_t."""
    stamp, tcp_pose, q = formats.unpack_robot_status(vector)
    msg = ssm_lcm.robot_status_t()
    msg.utime = seconds_to_utime(stamp, clock_offset=clock_offset)
    msg.sequence = int(sequence)
    msg.tcp_xyz = tcp_pose[:3].tolist()
    msg.tcp_rpy = tcp_pose[3:].tolist()
    msg.shoulder = int(configuration.shoulder)
    msg.elbow = int(configuration.elbow)
    msg.wrist = int(configuration.wrist)
    msg.num_turns = len(configuration.turns)
    msg.turns = [int(t) for t in configuration.turns]
    msg.num_joints = int(q.size)
    msg.joint_position = q.tolist()
    if joint_velocity is None:
        msg.num_joint_velocities, msg.joint_velocity = 0, []
    else:
        joint_velocity = np.asarray(joint_velocity, dtype=float).ravel()
        if joint_velocity.size != q.size:
            raise ValueError("joint_velocity must have one entry per joint")
        msg.num_joint_velocities = int(joint_velocity.size)
        msg.joint_velocity = joint_velocity.tolist()
    msg.paused = bool(controller.paused)
    msg.speed_override = float(controller.speed_override)
    msg.lamp = int(controller.lamp)
    return msg


def robot_status_msg_to_vector(msg: ssm_lcm.robot_status_t, *, clock_offset: float) -> np.ndarray:
    """robot_status_t → robot status port vector. Validate first."""
    stamp = utime_to_seconds(msg.utime, clock_offset=clock_offset)
    pose = np.concatenate((np.asarray(msg.tcp_xyz, float), np.asarray(msg.tcp_rpy, float)))
    return formats.pack_robot_status(stamp, pose, np.asarray(msg.joint_position, float))


def configuration_of(msg: ssm_lcm.robot_status_t) -> ArmConfiguration:
    """The arm configuration a robot_status_t reports."""
    return ArmConfiguration(
        shoulder=int(msg.shoulder),
        elbow=int(msg.elbow),
        wrist=int(msg.wrist),
        turns=tuple(int(t) for t in msg.turns),
    )


def controller_state_of(msg: ssm_lcm.robot_status_t) -> ControllerState:
    """The controller state a robot_status_t reports."""
    return ControllerState(
        paused=bool(msg.paused), speed_override=float(msg.speed_override), lamp=int(msg.lamp)
    )


_LAMPS = {
    ssm_lcm.robot_status_t.LAMP_OFF,
    ssm_lcm.robot_status_t.LAMP_GREEN,
    ssm_lcm.robot_status_t.LAMP_YELLOW,
    ssm_lcm.robot_status_t.LAMP_RED,
}


def validate_robot_status(
    msg: ssm_lcm.robot_status_t,
    *,
    num_joints: int = formats.NUM_ROBOT_JOINTS,
    limits: Limits = DEFAULT_LIMITS,
) -> Reason:
    """Why a received robot_status_t is unusable, or None."""
    if (reason := _check_header(msg, limits)) is not None:
        return reason
    if len(msg.tcp_xyz) != 3 or len(msg.tcp_rpy) != 3:
        return "TCP pose must have 3 + 3 entries"
    if not _finite(msg.tcp_xyz) or not _finite(msg.tcp_rpy):
        return "non-finite TCP pose"
    if np.any(np.abs(msg.tcp_xyz) > limits.max_abs_position):
        return "absurd TCP position"
    if np.any(np.abs(msg.tcp_rpy) > 2.0 * math.pi + 1e-9):
        return "TCP angles outside [-2π, 2π]"
    if msg.shoulder not in (0, 1) or msg.elbow not in (0, 1) or msg.wrist not in (0, 1):
        return "unknown arm configuration value"
    if (reason := _check_array(msg.turns, msg.num_turns, "turns")) is not None:
        return reason
    if msg.num_turns > limits.max_turns or any(abs(t) > limits.max_abs_turns for t in msg.turns):
        return "absurd wrist turn counts"
    if (reason := _check_array(msg.joint_position, msg.num_joints, "joints")) is not None:
        return reason
    if msg.num_joints != num_joints:
        return f"{msg.num_joints} joints where {num_joints} were expected"
    if not _finite(msg.joint_position):
        return "non-finite joint position"
    if np.any(np.abs(msg.joint_position) > limits.max_abs_joint):
        return "absurd joint position"
    if msg.num_joint_velocities not in (0, msg.num_joints):
        return "joint velocities must be absent or one per joint"
    reason = _check_array(msg.joint_velocity, msg.num_joint_velocities, "joint velocities")
    if reason is not None:
        return reason
    if not _finite(msg.joint_velocity):
        return "non-finite joint velocity"
    if np.any(np.abs(msg.joint_velocity) > limits.max_abs_joint_velocity):
        return "absurd joint velocity"
    if not (math.isfinite(msg.speed_override) and 0.0 <= msg.speed_override <= 1.0):
        return "speed_override outside [0, 1]"
    if msg.lamp not in _LAMPS:
        return f"unknown lamp {msg.lamp}"
    return None


# --------------------------------------------------------------------------
# Tracked objects: tracked_objects_t ↔ [stamp, healthy, count, objects...].

_T = formats.TRACK


def tracks_vector_to_msg(
    vector: np.ndarray, *, sequence: int, clock_offset: float, tracker: str = "tracker"
) -> ssm_lcm.tracked_objects_t:
    """A tracked-objects port vector → tracked_objects_t (valid rows only)."""
    stamp, healthy, rows = formats.unpack_tracks(vector)
    msg = ssm_lcm.tracked_objects_t()
    msg.utime = seconds_to_utime(stamp, clock_offset=clock_offset)
    msg.sequence = int(sequence)
    msg.tracker = tracker
    msg.healthy = healthy
    msg.objects = []
    for row in rows:
        obj = ssm_lcm.tracked_object_t()
        obj.id = _as_int(row[_T["id"]], "object id")
        obj.x, obj.y = float(row[_T["x"]]), float(row[_T["y"]])
        obj.vx, obj.vy = float(row[_T["vx"]]), float(row[_T["vy"]])
        obj.radius = float(row[_T["radius"]])
        obj.utime = seconds_to_utime(row[_T["stamp"]], clock_offset=clock_offset)
        covariance = np.zeros((4, 4))
        covariance[0, 0] = row[_T["var_x"]]
        covariance[0, 1] = covariance[1, 0] = row[_T["cov_xy"]]
        covariance[1, 1] = row[_T["var_y"]]
        covariance[2, 2] = row[_T["var_vx"]]
        covariance[3, 3] = row[_T["var_vy"]]
        obj.covariance = covariance.tolist()
        msg.objects.append(obj)
    msg.num_objects = len(msg.objects)
    return msg


def tracks_msg_to_vector(
    msg: ssm_lcm.tracked_objects_t, *, max_objects: int, clock_offset: float
) -> np.ndarray:
    """tracked_objects_t → tracked-objects port vector. Validate first.

    Raises ValueError (from formats.pack_tracks) if the message holds more
    objects than the port: validate_tracks(..., max_objects=) reports that
    case as a reason, and the caller must then treat the tracker as unhealthy.
    Covariance entries other than var_x, cov_xy, var_y, var_vx, var_vy are
    dropped.
    """
    rows = np.zeros((len(msg.objects), formats.NUM_TRACK_FIELDS))
    for row, obj in zip(rows, msg.objects, strict=True):
        covariance = np.asarray(obj.covariance, dtype=float)
        row[_T["valid"]] = 1.0
        row[_T["id"]] = float(obj.id)
        row[_T["x"]], row[_T["y"]] = obj.x, obj.y
        row[_T["vx"]], row[_T["vy"]] = obj.vx, obj.vy
        row[_T["radius"]] = obj.radius
        row[_T["stamp"]] = utime_to_seconds(obj.utime, clock_offset=clock_offset)
        row[_T["var_x"]] = covariance[0, 0]
        row[_T["cov_xy"]] = covariance[0, 1]
        row[_T["var_y"]] = covariance[1, 1]
        row[_T["var_vx"]] = covariance[2, 2]
        row[_T["var_vy"]] = covariance[3, 3]
    stamp = utime_to_seconds(msg.utime, clock_offset=clock_offset)
    return formats.pack_tracks(stamp, bool(msg.healthy), rows, max_objects)


def _validate_object(obj, msg_utime: int, limits: Limits) -> Reason:
    if not _is_int(obj.id) or obj.id < 0:
        return f"bad object id {obj.id!r}"
    if not _is_int(obj.utime) or obj.utime < 0:
        return f"object {obj.id}: bad utime"
    if obj.utime > msg_utime + limits.max_object_future_us:
        return f"object {obj.id}: stamped after the message"
    state = (obj.x, obj.y, obj.vx, obj.vy, obj.radius)
    if not _finite(state):
        return f"object {obj.id}: non-finite state"
    if max(abs(obj.x), abs(obj.y)) > limits.max_abs_position:
        return f"object {obj.id}: absurd position"
    if math.hypot(obj.vx, obj.vy) > limits.max_object_speed:
        return f"object {obj.id}: absurd speed"
    if not 0.0 < obj.radius <= limits.max_object_radius:
        return f"object {obj.id}: radius outside (0, {limits.max_object_radius}]"
    try:
        covariance = np.asarray(obj.covariance, dtype=float)
    except (TypeError, ValueError):
        return f"object {obj.id}: malformed covariance"
    if covariance.shape != (4, 4) or not _finite(covariance):
        return f"object {obj.id}: malformed covariance"
    if not np.allclose(covariance, covariance.T, rtol=1e-9, atol=1e-12):
        return f"object {obj.id}: asymmetric covariance"
    if np.any(np.diag(covariance) < 0.0):
        return f"object {obj.id}: negative variance"
    return None


def validate_tracks(
    msg: ssm_lcm.tracked_objects_t,
    *,
    max_objects: int | None = None,
    limits: Limits = DEFAULT_LIMITS,
) -> Reason:
    """Why a received tracked_objects_t is unusable, or None."""
    if (reason := _check_header(msg, limits)) is not None:
        return reason
    if (reason := _check_array(msg.objects, msg.num_objects, "objects")) is not None:
        return reason
    if msg.num_objects > limits.max_objects:
        return f"implausible object count {msg.num_objects}"
    if max_objects is not None and msg.num_objects > max_objects:
        return f"{msg.num_objects} objects exceed the port capacity {max_objects}"
    ids = set()
    for obj in msg.objects:
        if (reason := _validate_object(obj, msg.utime, limits)) is not None:
            return reason
        if obj.id in ids:
            return f"duplicate object id {obj.id}"
        ids.add(obj.id)
    return None


# --------------------------------------------------------------------------
# Occlusion regions (no port vector yet: lists of polygons).


@dc.dataclass(frozen=True)
class OcclusionRegion:
    kind: int  # occlusion_region_t.KIND_*
    vertices: np.ndarray  # (N, 2), m, robot frame
    occluder_id: int = -1


def occlusions_to_msg(
    regions: list[OcclusionRegion], *, stamp: float, sequence: int, clock_offset: float
) -> ssm_lcm.occlusion_regions_t:
    msg = ssm_lcm.occlusion_regions_t()
    msg.utime = seconds_to_utime(stamp, clock_offset=clock_offset)
    msg.sequence = int(sequence)
    msg.regions = []
    for region in regions:
        vertices = np.asarray(region.vertices, dtype=float).reshape(-1, 2)
        out = ssm_lcm.occlusion_region_t()
        out.kind = int(region.kind)
        out.occluder_id = int(region.occluder_id)
        out.num_vertices = int(vertices.shape[0])
        out.vertices = vertices.tolist()
        msg.regions.append(out)
    msg.num_regions = len(msg.regions)
    return msg


def occlusions_from_msg(
    msg: ssm_lcm.occlusion_regions_t, *, clock_offset: float
) -> tuple[float, list[OcclusionRegion]]:
    """Returns (stamp, regions). Validate first."""
    regions = [
        OcclusionRegion(
            kind=int(r.kind),
            vertices=np.asarray(r.vertices, dtype=float).reshape(-1, 2),
            occluder_id=int(r.occluder_id),
        )
        for r in msg.regions
    ]
    return utime_to_seconds(msg.utime, clock_offset=clock_offset), regions


def validate_occlusions(
    msg: ssm_lcm.occlusion_regions_t, *, limits: Limits = DEFAULT_LIMITS
) -> Reason:
    if (reason := _check_header(msg, limits)) is not None:
        return reason
    if (reason := _check_array(msg.regions, msg.num_regions, "regions")) is not None:
        return reason
    kinds = (ssm_lcm.occlusion_region_t.KIND_STATIC, ssm_lcm.occlusion_region_t.KIND_DYNAMIC)
    for index, region in enumerate(msg.regions):
        if region.kind not in kinds:
            return f"region {index}: unknown kind {region.kind}"
        reason = _check_array(region.vertices, region.num_vertices, f"region {index} vertices")
        if reason is not None:
            return reason
        if not 3 <= region.num_vertices <= limits.max_vertices:
            return f"region {index}: {region.num_vertices} vertices"
        try:
            vertices = np.asarray(region.vertices, dtype=float)
        except (TypeError, ValueError):
            return f"region {index}: malformed vertices"
        if vertices.shape != (region.num_vertices, 2) or not _finite(vertices):
            return f"region {index}: malformed vertices"
        if np.any(np.abs(vertices) > limits.max_abs_position):
            return f"region {index}: absurd vertex"
    return None


# --------------------------------------------------------------------------
# SSM commands: ssm_command_t ↔ [command, speed_limit, sequence, stamp, reason].

_C = formats.COMMAND
_COMMANDS = {int(c) for c in formats.Command}
_REASONS = {int(r) for r in formats.StopReason}


def command_vector_to_msg(
    vector: np.ndarray, *, sender_id: str, clock_offset: float
) -> ssm_lcm.ssm_command_t:
    """A command port vector → ssm_command_t; the sequence comes from the vector."""
    vector = np.asarray(vector, dtype=float)
    if vector.size != formats.COMMAND_SIZE:
        raise ValueError(f"command vector has size {vector.size}, not {formats.COMMAND_SIZE}")
    command = _as_int(vector[_C["command"]], "command")
    reason = _as_int(vector[_C["reason"]], "reason")
    if command not in _COMMANDS or reason not in _REASONS:
        raise ValueError(f"unknown command {command} or reason {reason}")
    speed_limit = float(vector[_C["speed_limit"]])
    if math.isnan(speed_limit) or speed_limit < 0.0:
        raise ValueError(f"speed_limit {speed_limit} is not a speed")
    msg = ssm_lcm.ssm_command_t()
    msg.utime = seconds_to_utime(vector[_C["stamp"]], clock_offset=clock_offset)
    msg.sequence = _as_int(vector[_C["sequence"]], "sequence")
    msg.sender_id = sender_id
    msg.command = command
    msg.speed_limit = speed_limit
    msg.reason = reason
    msg.mac = bytes(32)  # unsigned; hardware.auth.sign() fills it
    return msg


def command_msg_to_vector(msg: ssm_lcm.ssm_command_t, *, clock_offset: float) -> np.ndarray:
    """ssm_command_t → command port vector. Validate first."""
    out = np.zeros(formats.COMMAND_SIZE)
    out[_C["command"]] = msg.command
    out[_C["speed_limit"]] = msg.speed_limit
    out[_C["sequence"]] = msg.sequence
    out[_C["stamp"]] = utime_to_seconds(msg.utime, clock_offset=clock_offset)
    out[_C["reason"]] = msg.reason
    return out


def validate_command(
    msg: ssm_lcm.ssm_command_t,
    *,
    expected_sender: str,
    max_speed_limit: float = 10.0,
    limits: Limits = DEFAULT_LIMITS,
) -> Reason:
    """Why a received ssm_command_t must not be acted on, or None.

    A robot bridge should still stop the robot when it rejects a message
    that claims to be a STOP: stopping is always safe, resuming is not.
    """
    if (reason := _check_header(msg, limits)) is not None:
        return reason
    if msg.sender_id != expected_sender:
        return f"sender {msg.sender_id!r} is not {expected_sender!r}"
    if msg.command not in _COMMANDS:
        return f"unknown command {msg.command!r}"
    if msg.reason not in _REASONS:
        return f"unknown reason {msg.reason!r}"
    if not isinstance(msg.speed_limit, numbers.Real) or math.isnan(msg.speed_limit):
        return "speed_limit is NaN"
    if msg.speed_limit < 0.0:
        return "negative speed_limit"
    if msg.command == formats.Command.SLOW and not msg.speed_limit <= max_speed_limit:
        return f"SLOW with speed_limit {msg.speed_limit} above {max_speed_limit} m/s"
    if not isinstance(msg.mac, bytes | bytearray) or len(msg.mac) != 32:
        return "malformed mac"
    return None


# --------------------------------------------------------------------------
# SSM status.


@dc.dataclass
class SsmStatus:
    """The content of ssm_status_t, with the stamp in diagram seconds."""

    stamp: float
    command: int = int(formats.Command.STOP)
    reason: int = int(formats.StopReason.STARTUP)
    latched: bool = False
    limiting_object_id: int = -1
    limiting_robot_circle: int = -1
    min_margin: float = math.inf
    separation_distance: float = math.inf
    protective_distance: float = 0.0
    robot_speed: float = 0.0
    speed_limit: float = 0.0
    num_objects: int = 0
    rejected_scans: int = 0
    rejected_robot_status: int = 0
    rejected_tracks: int = 0
    rejected_out_of_sequence: int = 0
    tracks_stale: bool = False
    robot_stale: bool = False
    tracker_unhealthy: bool = False
    scanner_stale: bool = False

    @classmethod
    def from_command_vector(cls, vector: np.ndarray, **fields) -> "SsmStatus":
        """Fills stamp, command, reason and speed_limit from a command vector."""
        vector = np.asarray(vector, dtype=float)
        return cls(
            stamp=float(vector[_C["stamp"]]),
            command=_as_int(vector[_C["command"]], "command"),
            reason=_as_int(vector[_C["reason"]], "reason"),
            speed_limit=float(vector[_C["speed_limit"]]),
            **fields,
        )


_STATUS_FIELDS = tuple(f.name for f in dc.fields(SsmStatus) if f.name != "stamp")


def status_to_msg(
    status: SsmStatus, *, sender_id: str, sequence: int, clock_offset: float
) -> ssm_lcm.ssm_status_t:
    msg = ssm_lcm.ssm_status_t()
    msg.utime = seconds_to_utime(status.stamp, clock_offset=clock_offset)
    msg.sequence = int(sequence)
    msg.sender_id = sender_id
    for name in _STATUS_FIELDS:
        setattr(msg, name, getattr(status, name))
    return msg


def status_from_msg(msg: ssm_lcm.ssm_status_t, *, clock_offset: float) -> SsmStatus:
    values = {name: getattr(msg, name) for name in _STATUS_FIELDS}
    return SsmStatus(stamp=utime_to_seconds(msg.utime, clock_offset=clock_offset), **values)


def validate_status(msg: ssm_lcm.ssm_status_t, *, limits: Limits = DEFAULT_LIMITS) -> Reason:
    if (reason := _check_header(msg, limits)) is not None:
        return reason
    if msg.command not in _COMMANDS or msg.reason not in _REASONS:
        return "unknown command or reason"
    if msg.limiting_robot_circle not in range(-1, formats.NUM_ROBOT_CIRCLES):
        return "unknown robot circle"
    for name in ("min_margin", "separation_distance", "protective_distance"):
        if math.isnan(getattr(msg, name)):
            return f"{name} is NaN"
    counts = (
        msg.num_objects,
        msg.rejected_scans,
        msg.rejected_robot_status,
        msg.rejected_tracks,
        msg.rejected_out_of_sequence,
    )
    if any(c < 0 for c in counts):
        return "negative count"
    return None


# --------------------------------------------------------------------------
# Sequence numbers.


class SequenceGuard:
    """Accepts a stream's messages only in strictly increasing sequence order.

    One guard per stream (one sender on one channel). check() returns None and
    remembers the sequence when it is accepted, otherwise it returns the reason
    and leaves the state unchanged, so a rejected message cannot poison the
    guard.

    Wrap-around policy:

    * ``modulus=None`` (the default, for the int64 sequences of ssm_lcm):
      sequences never wrap. At 1 kHz an int64 lasts ~2.9e8 years, so a
      sequence that goes backwards is a replay, reordering or a restarted
      sender, never a wrap. A restarted sender is rejected until reset() is
      called (e.g. by the bridge when the connection is re-established).
      Negative sequences are always rejected.
    * ``modulus=M`` (for bounded counters such as SICK's uint16 telegram and
      scan counters, M = 65536): serial-number arithmetic. With
      d = (sequence - last) mod M, the message is accepted iff
      0 < d < M/2 (so M-1 → 0 is a forward step), d == 0 is a replay, and
      d >= M/2 counts as out-of-order.

    ``max_gap`` (optional) rejects a forward jump of more than max_gap: without
    it, one forged message with a huge sequence would lock the real sender
    out. Skipped sequences of accepted messages are counted in ``missed``.
    """

    def __init__(self, *, modulus: int | None = None, max_gap: int | None = None):
        if modulus is not None and modulus < 2:
            raise ValueError("modulus must be at least 2")
        if max_gap is not None and max_gap < 1:
            raise ValueError("max_gap must be at least 1")
        self.modulus = modulus
        self.max_gap = max_gap
        self.last: int | None = None
        self.accepted = 0
        self.replayed = 0
        self.out_of_order = 0
        self.jumps = 0
        self.invalid = 0
        self.missed = 0

    @property
    def rejected(self) -> int:
        """Every rejection, whatever the reason."""
        return self.replayed + self.out_of_order + self.jumps + self.invalid

    def reset(self) -> None:
        """Forgets the last sequence (the counters are kept)."""
        self.last = None

    def _step(self, sequence: int) -> int:
        assert self.last is not None
        if self.modulus is None:
            return sequence - self.last
        step = (sequence - self.last) % self.modulus
        return step if step < (self.modulus + 1) // 2 else step - self.modulus

    def check(self, sequence) -> Reason:
        """None if accepted (and remembered); otherwise the reason."""
        if not _is_int(sequence) and not (isinstance(sequence, float) and sequence.is_integer()):
            self.invalid += 1
            return f"sequence {sequence!r} is not an integer"
        sequence = int(sequence)
        if sequence < 0 or (self.modulus is not None and sequence >= self.modulus):
            self.invalid += 1
            return f"sequence {sequence} out of range"
        if self.last is not None:
            step = self._step(sequence)
            if step == 0:
                self.replayed += 1
                return f"replayed sequence {sequence}"
            if step < 0:
                self.out_of_order += 1
                return f"sequence {sequence} after {self.last}"
            if self.max_gap is not None and step > self.max_gap:
                self.jumps += 1
                return f"sequence jumps by {step} (more than {self.max_gap})"
            self.missed += step - 1
        self.last = sequence
        self.accepted += 1
        return None
