"""CoLa-A constants and the contents of a telegram (scan, reply, rejection)."""

import dataclasses as dc
import math
import re

import numpy as np

STX = 0x02
ETX = 0x03
SCAN_COMMAND = "LMDscandata"
SCAN_COMMAND_TYPES = ("sSN", "sRA")
ANGLE_UNITS_PER_DEGREE = 10_000
MAX_CHANNELS = 8
MAX_ENCODERS = 3
MAX_STRING = 128
DEFAULT_DEVICE_NAME = "not defined"

_HEX = re.compile(r"[0-9A-Fa-f]{1,8}")
_SIGNED_DECIMAL = re.compile(r"[+-][0-9]{1,10}")
_CHANNEL_CONTENT = re.compile(r"(DIST|RSSI|REFL|ANGL)[1-5]")


class _MalformedError(Exception):
    """Internal: a telegram that does not parse; the message is the reason."""


# --------------------------------------------------------------------------
# Telegram contents.


@dc.dataclass(frozen=True)
class Channel:
    """One output channel of a scan telegram."""

    content: str  # "DIST1", "RSSI1", ...
    scale: float  # value × scale + offset (mm for DIST)
    offset: float
    start_angle: int  # 1/10000°, SICK convention (90° ahead)
    angular_step: int  # 1/10000°
    data: tuple[int, ...]


@dc.dataclass(frozen=True)
class Encoder:
    position: int  # ticks
    speed: int  # ticks/mm


@dc.dataclass(frozen=True)
class TimeInfo:
    year: int
    month: int
    day: int
    hour: int
    minute: int
    second: int
    microsecond: int


@dc.dataclass(frozen=True)
class PositionInfo:
    """The optional position block: the device's pose as configured on it."""

    x: float
    y: float
    z: float
    x_rotation: float
    y_rotation: float
    z_rotation: float
    rotation_type: int = 0  # 0 none, 1 pitch, 2 roll, 3 free
    transmits_name: int = 0


@dc.dataclass(frozen=True)
class EventInfo:
    """The optional event block (e.g. an encoder or digital-input event)."""

    event_type: str  # e.g. "FDIN"
    encoder_position: int
    time_us: int
    angle: int  # 1/10000°


@dc.dataclass(frozen=True)
class ScanTelegram:
    """A parsed ``sSN``/``sRA LMDscandata`` telegram."""

    command_type: str = "sSN"
    version: int = 1
    device_number: int = 1
    serial_number: int = 0
    device_status: tuple[int, int] = (0, 0)
    telegram_counter: int = 0
    scan_counter: int = 0
    time_since_startup_us: int = 0
    time_of_transmission_us: int = 0
    digital_inputs: tuple[int, int] = (0, 0)
    digital_outputs: tuple[int, int] = (0, 0)
    layer_angle: int = 0
    scan_frequency: int = 2500  # 1/100 Hz
    measurement_frequency: int = 0  # 100 Hz
    encoders: tuple[Encoder, ...] = ()
    channels_16bit: tuple[Channel, ...] = ()
    channels_8bit: tuple[Channel, ...] = ()
    position: PositionInfo | None = None
    device_name: str | None = None
    comment: str | None = None
    time_info: TimeInfo | None = None
    event: EventInfo | None = None

    @property
    def device_ok(self) -> bool:
        return self.device_status == (0, 0)

    @property
    def scan_frequency_hz(self) -> float:
        return self.scan_frequency / 100.0

    def channel(self, content: str) -> Channel | None:
        """The first channel with that content (16-bit channels first)."""
        for channel in (*self.channels_16bit, *self.channels_8bit):
            if channel.content == content:
                return channel
        return None

    def angles_rad(self, content: str = "DIST1", *, forward_angle_deg: float = 90.0) -> np.ndarray:
        """Beam angles of a channel in the scanner frame S [rad]."""
        channel = self._require(content)
        units = channel.start_angle + channel.angular_step * np.arange(len(channel.data))
        return np.deg2rad(units / ANGLE_UNITS_PER_DEGREE - forward_angle_deg)

    def ranges_m(self, content: str = "DIST1", *, zero_as: float = math.nan) -> np.ndarray:
        """A distance channel in metres, reserved values mapped (module doc).

        zero_as is what a raw 0 ("invalid; no return, too close, too far or
        too dark") becomes: NaN (the default, "unknown") or math.inf ("free").
        """
        if not (math.isnan(zero_as) or zero_as == math.inf):
            raise ValueError("zero_as must be NaN or +inf")
        channel = self._require(content)
        if not channel.content.startswith("DIST"):
            raise ValueError(f"{content} is not a distance channel")
        raw = np.asarray(channel.data, dtype=float)
        out = (raw * channel.scale + channel.offset) / 1000.0
        out[raw == 0] = zero_as
        out[(raw >= 1) & (raw < 16)] = math.nan
        return out

    def _require(self, content: str) -> Channel:
        channel = self.channel(content)
        if channel is None:
            raise ValueError(f"no {content} channel in this telegram")
        return channel


@dc.dataclass(frozen=True)
class Telegram:
    """Any other well-formed CoLa-A telegram, e.g. ``sEA LMDscandata 1``."""

    command_type: str
    command: str
    arguments: tuple[str, ...] = ()


@dc.dataclass(frozen=True)
class Rejected:
    """A telegram that was framed but could not be accepted."""

    reason: str
    frame: bytes = b""  # the start of the offending bytes, for logs
