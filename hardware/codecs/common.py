"""Time-stamp conversions and plausibility limits shared by every codec."""

import dataclasses as dc
import math
import numbers

import numpy as np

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
