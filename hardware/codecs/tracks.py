"""Tracked objects (tracked_objects_t) and occlusion regions, and their validation."""

import dataclasses as dc
import math

import numpy as np

from hardware.codecs.common import (
    DEFAULT_LIMITS,
    Limits,
    Reason,
    _as_int,
    _check_array,
    _check_header,
    _finite,
    _is_int,
    seconds_to_utime,
    utime_to_seconds,
)
from hardware.lcmtypes.generated import ssm_lcm
from systems import formats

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
