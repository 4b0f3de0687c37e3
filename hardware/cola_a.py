"""SICK CoLa-A (ASCII) telegrams for LMDscandata: encoder and streaming parser.

What this models
----------------
The scanner side of the testbed's laser scanners (NISTIR 7851 §3): the two
request telegrams a host sends and the scan-data telegram a scanner returns.

* ``<STX>sRN LMDscandata<ETX>``: poll one scan; answered by ``sRA LMDscandata …``.
* ``<STX>sEN LMDscandata 1<ETX>`` (``0`` stops): start/stop continuous output;
  acknowledged by ``sEA LMDscandata 1``, then ``sSN LMDscandata …`` per scan.

A CoLa-A telegram is printable ASCII between STX (0x02) and ETX (0x03), its
fields separated by single spaces. CoLa-A has no checksum, so the parser is
strict about syntax: that is the only corruption check there is.

Sources read
------------
The field order and encodings below follow the public SICK telegram tables
read for this module: the LMS500 Product Family operating instructions
(8013796/UL20/2010-09-27, chapter 10, "Answer to the 'Read scan data'
request"), the LMS4000 and LMS4400/LMS4500 operating instructions (Annex 12,
"Telegram structure: Data stream from sRA LMDscandata/sSN LMDscandata", and
"LMDscandata - reserved values"), and the LMS1104C operating instructions
(tables "sRN LMDscandata" and "sEN LMDscandata"). The optional blocks at
the end of the answer (position, device name, comment, time stamp, event)
follow the layout of SICK's LMS1xx/LMS5xx telegram listing, as the open
SICK drivers read it; the factory trailer of an LMS1xx/TiM (``... 0 1 B not
defined 0 0 0``) is one such telegram. The values the encoder produces are
representative of those listings, not captured from a device. Whatever
does not parse exactly is rejected with a reason, never guessed at.

Fields implemented (in telegram order)
--------------------------------------
Numbers are upper-case hex without leading zeros ("Leading zeros are not
displayed in ASCII"); the parser also accepts CoLa-A's explicit-sign decimal
form (``+20``, ``-450000``).

====================================  =====================================
command type, command                 ``sSN``/``sRA``, ``LMDscandata``
version                               uint16, must be 1
device number                         uint16
serial number                         uint32
device status                         2 × uint8 (``0 0`` ok)
telegram counter, scan counter        uint16 each (wrap at 65536)
time since start-up                   uint32, µs (time of the zero index)
time of transmission                  uint32, µs
digital inputs, digital outputs       2 × uint8 each
reserved (layer angle)                uint16
scan frequency                        uint32, 1/100 Hz
measurement frequency                 uint32, 100 Hz (LMS4000 example 21C0h)
number of encoders, then per encoder  uint16; position uint32, speed uint16
number of 16-bit channels, then each  uint16; see "channel" below
number of 8-bit channels, then each   uint16; see "channel" below
position info                         flag 0, or 1 + X, Y, Z position and
                                      X, Y, Z rotation (6 × real), type of
                                      rotation (uint8, 0–3), "transmits the
                                      name" (uint8, 0/1)
device name                           flag 0, or 1 + string
comment                               flag 0, or 1 + string
time info                             flag 0, or 1 + year uint16, month,
                                      day, hour, minute, second uint8, µs
                                      uint32
event info                            flag 0, or 1 + type (string, e.g.
                                      ``FDIN``), encoder position uint32,
                                      time of the event uint32 µs, angle of
                                      the event int32 (1/10000°)
====================================  =====================================

A string is its length (uint, hex like every number) and then exactly that
many printable characters, which may include spaces: a real scanner's
default name block is ``1 B not defined``. Strings are limited to
``MAX_STRING`` characters.

A channel is: content (``DIST1``…``DIST5``, ``RSSI1``…``RSSI5``, ``REFL1``,
``ANGL1``; 16-bit channels and 8-bit channels may carry any of them),
scale factor and offset (IEEE-754 single precision as hex), start angle
(int32, 1/10000°, two's complement hex when negative), angular step (uint16,
1/10000°), number of data (uint16), then the data (uint16, or uint8 in an
8-bit channel). Distances are ``value × scale + offset`` in mm.

Reserved distance values (LMS4000/4400 table): 0 means an invalid
measurement, "caused by very low remission (extremely dark object), object
distance not within measurement range (too close or too far away) or selected
filter settings"; 1 means the device was dazzled; 2–15 are reserved; ≥ 16 are
valid. Because 0 cannot tell "nothing there" from "something too dark to
see", ScanTelegram.ranges_m() maps it to NaN ("unknown") unless the caller
opts into +inf; 1–15 are always NaN. The encoder writes +inf as 0 and NaN as 1.

Angles: SICK angles put straight ahead at 90° (the LMS500 range is −5° …
185°, the LMS4000 one 55° … 125°). With ``forward_angle_deg = 90`` the beam
angle in the scanner frame S (x forward, counter-clockwise) is the SICK angle
minus 90°. Angles are quantised to 1/10000°.
"""

import dataclasses as dc
import math
import re
import struct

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


# --------------------------------------------------------------------------
# Encoding.


def _hex(value: int, bits: int) -> str:
    value = int(value)
    if not 0 <= value < 1 << bits:
        raise ValueError(f"{value} does not fit in uint{bits}")
    return format(value, "X")


def _hex_int32(value: int) -> str:
    value = int(value)
    if not -(1 << 31) <= value < 1 << 31:
        raise ValueError(f"{value} does not fit in int32")
    return format(value & 0xFFFFFFFF, "X")


def _hex_float(value: float) -> str:
    if not math.isfinite(value):
        raise ValueError(f"{value} is not a finite float")
    return format(struct.unpack(">I", struct.pack(">f", value))[0], "X")


def frame(body: str) -> bytes:
    """Wraps a telegram body in STX … ETX (body must be printable ASCII)."""
    raw = body.encode("ascii")
    if any(not 0x20 <= byte <= 0x7E for byte in raw):
        raise ValueError("CoLa-A bodies are printable ASCII")
    return bytes([STX]) + raw + bytes([ETX])


def request_scan() -> bytes:
    """``sRN LMDscandata``: poll the last scan."""
    return frame(f"sRN {SCAN_COMMAND}")


def request_continuous(start: bool = True) -> bytes:
    """``sEN LMDscandata 1`` (or ``0``): start (or stop) continuous output."""
    return frame(f"sEN {SCAN_COMMAND} {1 if start else 0}")


def answer_continuous(start: bool = True) -> bytes:
    """``sEA LMDscandata 1``: the scanner's acknowledgement of sEN."""
    return frame(f"sEA {SCAN_COMMAND} {1 if start else 0}")


def _string_fields(text: str) -> list[str]:
    raw = text.encode("ascii")
    if not 0 < len(raw) <= MAX_STRING or any(not 0x20 <= b <= 0x7E for b in raw):
        raise ValueError(f"strings are 1 to {MAX_STRING} printable characters")
    if raw.startswith(b" ") or raw.endswith(b" "):
        raise ValueError("a string must not start or end with a space")
    return [format(len(raw), "X"), text]


def _channel_fields(channel: Channel, bits: int) -> list[str]:
    if not _CHANNEL_CONTENT.fullmatch(channel.content):
        raise ValueError(f"unknown channel content {channel.content!r}")
    return [
        channel.content,
        _hex_float(channel.scale),
        _hex_float(channel.offset),
        _hex_int32(channel.start_angle),
        _hex(channel.angular_step, 16),
        _hex(len(channel.data), 16),
        *(_hex(value, bits) for value in channel.data),
    ]


def encode_scan(telegram: ScanTelegram) -> bytes:
    """A ScanTelegram → its framed CoLa-A bytes. Raises ValueError if invalid."""
    if telegram.command_type not in SCAN_COMMAND_TYPES:
        raise ValueError(f"scan telegrams are {SCAN_COMMAND_TYPES}")
    if len(telegram.encoders) > MAX_ENCODERS:
        raise ValueError("too many encoders")
    if max(len(telegram.channels_16bit), len(telegram.channels_8bit)) > MAX_CHANNELS:
        raise ValueError("too many channels")
    fields = [
        telegram.command_type,
        SCAN_COMMAND,
        _hex(telegram.version, 16),
        _hex(telegram.device_number, 16),
        _hex(telegram.serial_number, 32),
        *(_hex(v, 8) for v in telegram.device_status),
        _hex(telegram.telegram_counter, 16),
        _hex(telegram.scan_counter, 16),
        _hex(telegram.time_since_startup_us, 32),
        _hex(telegram.time_of_transmission_us, 32),
        *(_hex(v, 8) for v in telegram.digital_inputs),
        *(_hex(v, 8) for v in telegram.digital_outputs),
        _hex(telegram.layer_angle, 16),
        _hex(telegram.scan_frequency, 32),
        _hex(telegram.measurement_frequency, 32),
        _hex(len(telegram.encoders), 16),
    ]
    for encoder in telegram.encoders:
        fields += [_hex(encoder.position, 32), _hex(encoder.speed, 16)]
    fields.append(_hex(len(telegram.channels_16bit), 16))
    for channel in telegram.channels_16bit:
        fields += _channel_fields(channel, 16)
    fields.append(_hex(len(telegram.channels_8bit), 16))
    for channel in telegram.channels_8bit:
        fields += _channel_fields(channel, 8)
    if telegram.position is None:
        fields.append("0")
    else:
        p = telegram.position
        if p.rotation_type not in range(4) or p.transmits_name not in (0, 1):
            raise ValueError("rotation type is 0..3 and transmits_name 0 or 1")
        fields += [
            "1",
            *(_hex_float(v) for v in (p.x, p.y, p.z, p.x_rotation, p.y_rotation, p.z_rotation)),
            _hex(p.rotation_type, 8),
            _hex(p.transmits_name, 8),
        ]
    for text in (telegram.device_name, telegram.comment):
        fields += ["0"] if text is None else ["1", *_string_fields(text)]
    if telegram.time_info is None:
        fields.append("0")
    else:
        t = telegram.time_info
        fields += [
            "1",
            _hex(t.year, 16),
            *(_hex(v, 8) for v in (t.month, t.day, t.hour, t.minute, t.second)),
            _hex(t.microsecond, 32),
        ]
    if telegram.event is None:
        fields.append("0")
    else:
        e = telegram.event
        fields += [
            "1",
            *_string_fields(e.event_type),
            _hex(e.encoder_position, 32),
            _hex(e.time_us, 32),
            _hex_int32(e.angle),
        ]
    return frame(" ".join(fields))


def ranges_to_raw(ranges_m: np.ndarray, *, scale: float = 1.0) -> tuple[int, ...]:
    """Metres → DIST values: +inf → 0, NaN → 1, unrepresentable → 0 or 1.

    A finite range too short to encode (below the first valid value 16)
    becomes 1 (invalid); one too long for uint16 becomes 0 (out of range).
    """
    out = []
    for r in np.asarray(ranges_m, dtype=float).ravel():
        if math.isnan(r) or r < 0.0:
            out.append(1)
        elif math.isinf(r):
            out.append(0)
        else:
            value = round(r * 1000.0 / scale)
            out.append(1 if value < 16 else 0 if value > 0xFFFF else value)
    return tuple(out)


def scan_from_ranges(
    ranges_m: np.ndarray,
    *,
    angle_min: float,
    angle_increment: float,
    scan_counter: int = 0,
    telegram_counter: int | None = None,
    time_since_startup_us: int = 0,
    time_of_transmission_us: int | None = None,
    serial_number: int = 0x1234567,
    device_number: int = 1,
    scan_frequency_hz: float = 25.0,
    scale: float = 1.0,
    remission: np.ndarray | None = None,
    remission_bits: int = 8,
    command_type: str = "sSN",
    device_error: bool = False,
    forward_angle_deg: float = 90.0,
    time_info: TimeInfo | None = None,
    device_name: str | None = DEFAULT_DEVICE_NAME,
    position: PositionInfo | None = None,
    comment: str | None = None,
    event: EventInfo | None = None,
) -> ScanTelegram:
    """Builds a ScanTelegram from ranges in metres and scanner metadata.

    angle_min/angle_increment [rad] are in the scanner frame S (see the
    module doc); counters wrap to uint16 and times to uint32 as on a device.
    By default the telegram carries the device-name block with a device's
    factory name, as LMS1xx and TiM scanners send it out of the box.
    """
    ranges_m = np.asarray(ranges_m, dtype=float).ravel()
    start = round((math.degrees(angle_min) + forward_angle_deg) * ANGLE_UNITS_PER_DEGREE)
    step = round(math.degrees(angle_increment) * ANGLE_UNITS_PER_DEGREE)
    if not 0 < step <= 0xFFFF:
        raise ValueError(f"angular step {angle_increment} rad cannot be encoded")
    if not 0 < scan_frequency_hz:
        raise ValueError("scan_frequency_hz must be positive")
    channels_16 = [Channel("DIST1", scale, 0.0, start, step, ranges_to_raw(ranges_m, scale=scale))]
    channels_8 = []
    if remission is not None:
        remission = np.asarray(remission, dtype=float).ravel()
        if remission.size != ranges_m.size:
            raise ValueError("remission must have one value per beam")
        limit = (1 << remission_bits) - 1
        values = tuple(int(v) for v in np.clip(np.round(remission), 0, limit))
        channel = Channel("RSSI1", 1.0, 0.0, start, step, values)
        if remission_bits == 8:
            channels_8.append(channel)
        elif remission_bits == 16:
            channels_16.append(channel)
        else:
            raise ValueError("remission_bits is 8 or 16")
    # One shot per angular step over a full revolution, in units of 100 Hz.
    shots_per_second = scan_frequency_hz * 360.0 * ANGLE_UNITS_PER_DEGREE / step
    return ScanTelegram(
        command_type=command_type,
        device_number=device_number,
        serial_number=serial_number,
        device_status=(0, 1) if device_error else (0, 0),
        telegram_counter=(scan_counter if telegram_counter is None else telegram_counter) & 0xFFFF,
        scan_counter=scan_counter & 0xFFFF,
        time_since_startup_us=time_since_startup_us & 0xFFFFFFFF,
        time_of_transmission_us=(
            time_since_startup_us if time_of_transmission_us is None else time_of_transmission_us
        )
        & 0xFFFFFFFF,
        scan_frequency=round(scan_frequency_hz * 100.0),
        measurement_frequency=round(shots_per_second / 100.0),
        channels_16bit=tuple(channels_16),
        channels_8bit=tuple(channels_8),
        position=position,
        device_name=device_name,
        comment=comment,
        time_info=time_info,
        event=event,
    )


# --------------------------------------------------------------------------
# Parsing one telegram body.


class _Tokens:
    """Space-separated fields of a telegram body, read left to right.

    Strings are length-prefixed and may contain spaces, so the body is read
    character by character rather than split once.
    """

    def __init__(self, text: str):
        self._text = text
        self._next = 0

    def done(self) -> bool:
        return self._next == len(self._text)

    def _end_field(self, end: int, what: str) -> None:
        if end < len(self._text):
            if self._text[end] != " ":
                raise _MalformedError(f"{what}: no space after the field")
            end += 1
            if end == len(self._text):
                raise _MalformedError("trailing space")
        self._next = end

    def take(self, what: str) -> str:
        if self._next >= len(self._text):
            raise _MalformedError(f"telegram ends before {what}")
        end = self._text.find(" ", self._next)
        end = len(self._text) if end < 0 else end
        token = self._text[self._next : end]
        if not token:
            raise _MalformedError(f"{what}: empty field (double space)")
        self._end_field(end, what)
        return token

    def string(self, what: str) -> str:
        length = self.uint(16, f"{what} length")
        if not 0 < length <= MAX_STRING:
            raise _MalformedError(f"{what}: length {length} outside 1..{MAX_STRING}")
        end = self._next + length
        if end > len(self._text):
            raise _MalformedError(f"telegram ends inside {what}")
        text = self._text[self._next : end]
        self._end_field(end, what)
        return text

    def uint(self, bits: int, what: str) -> int:
        token = self.take(what)
        if _HEX.fullmatch(token):
            value = int(token, 16)
        elif _SIGNED_DECIMAL.fullmatch(token):
            value = int(token, 10)
        else:
            raise _MalformedError(f"{what}: {token[:16]!r} is not a number")
        if not 0 <= value < 1 << bits:
            raise _MalformedError(f"{what}: {value} out of range for uint{bits}")
        return value

    def int32(self, what: str) -> int:
        token = self.take(what)
        if _HEX.fullmatch(token):
            value = int(token, 16)
            return value - (1 << 32) if value >= 1 << 31 else value
        if _SIGNED_DECIMAL.fullmatch(token):
            value = int(token, 10)
            if -(1 << 31) <= value < 1 << 31:
                return value
        raise _MalformedError(f"{what}: {token[:16]!r} is not an int32")

    def real(self, what: str) -> float:
        token = self.take(what)
        if not _HEX.fullmatch(token):
            raise _MalformedError(f"{what}: {token[:16]!r} is not an IEEE-754 hex float")
        value = struct.unpack(">f", struct.pack(">I", int(token, 16)))[0]
        if not math.isfinite(value):
            raise _MalformedError(f"{what}: non-finite float")
        return value

    def flag(self, what: str) -> int:
        value = self.uint(16, what)
        if value > 1:
            raise _MalformedError(f"{what}: flag {value} is neither 0 nor 1")
        return value


def _parse_channel(tokens: _Tokens, bits: int, max_data: int) -> Channel:
    content = tokens.take("channel content")
    if not _CHANNEL_CONTENT.fullmatch(content):
        raise _MalformedError(f"unknown channel content {content[:16]!r}")
    scale = tokens.real(f"{content} scale factor")
    if not scale > 0.0:
        raise _MalformedError(f"{content}: scale factor {scale} is not positive")
    offset = tokens.real(f"{content} scale offset")
    start = tokens.int32(f"{content} start angle")
    if not -360 * ANGLE_UNITS_PER_DEGREE <= start <= 360 * ANGLE_UNITS_PER_DEGREE:
        raise _MalformedError(f"{content}: start angle {start} out of range")
    step = tokens.uint(16, f"{content} angular step")
    if step == 0:
        raise _MalformedError(f"{content}: zero angular step")
    count = tokens.uint(16, f"{content} number of data")
    if count > max_data:
        raise _MalformedError(f"{content}: {count} data exceed the limit {max_data}")
    data = tuple(tokens.uint(bits, f"{content} data") for _ in range(count))
    return Channel(content, scale, offset, start, step, data)


def _parse_scan(tokens: _Tokens, command_type: str, max_data: int) -> ScanTelegram:
    version = tokens.uint(16, "version")
    if version != 1:
        raise _MalformedError(f"unsupported telegram version {version}")
    device_number = tokens.uint(16, "device number")
    serial_number = tokens.uint(32, "serial number")
    device_status = (tokens.uint(8, "device status"), tokens.uint(8, "device status"))
    telegram_counter = tokens.uint(16, "telegram counter")
    scan_counter = tokens.uint(16, "scan counter")
    startup = tokens.uint(32, "time since start-up")
    transmission = tokens.uint(32, "time of transmission")
    inputs = (tokens.uint(8, "digital inputs"), tokens.uint(8, "digital inputs"))
    outputs = (tokens.uint(8, "digital outputs"), tokens.uint(8, "digital outputs"))
    layer_angle = tokens.uint(16, "layer angle")
    scan_frequency = tokens.uint(32, "scan frequency")
    measurement_frequency = tokens.uint(32, "measurement frequency")
    num_encoders = tokens.uint(16, "number of encoders")
    if num_encoders > MAX_ENCODERS:
        raise _MalformedError(f"{num_encoders} encoders")
    encoders = tuple(
        Encoder(tokens.uint(32, "encoder position"), tokens.uint(16, "encoder speed"))
        for _ in range(num_encoders)
    )
    channels = {}
    for bits in (16, 8):
        count = tokens.uint(16, f"number of {bits}-bit channels")
        if count > MAX_CHANNELS:
            raise _MalformedError(f"{count} {bits}-bit channels")
        channels[bits] = tuple(_parse_channel(tokens, bits, max_data) for _ in range(count))
    position = None
    if tokens.flag("position flag"):
        values = [
            tokens.real(f"position {name}")
            for name in ("x", "y", "z", "x rotation", "y rotation", "z rotation")
        ]
        rotation_type = tokens.uint(8, "type of rotation")
        transmits_name = tokens.uint(8, "transmits the name")
        if rotation_type > 3 or transmits_name > 1:
            raise _MalformedError("unknown rotation type or name flag in the position block")
        position = PositionInfo(*values, rotation_type, transmits_name)
    device_name = tokens.string("device name") if tokens.flag("name flag") else None
    comment = tokens.string("comment") if tokens.flag("comment flag") else None
    time_info = None
    if tokens.flag("time info flag"):
        time_info = TimeInfo(
            year=tokens.uint(16, "year"),
            month=tokens.uint(8, "month"),
            day=tokens.uint(8, "day"),
            hour=tokens.uint(8, "hour"),
            minute=tokens.uint(8, "minute"),
            second=tokens.uint(8, "second"),
            microsecond=tokens.uint(32, "microsecond"),
        )
        if not (
            1 <= time_info.month <= 12
            and 1 <= time_info.day <= 31
            and time_info.hour < 24
            and time_info.minute < 60
            and time_info.second < 60
            and time_info.microsecond < 1_000_000
        ):
            raise _MalformedError("impossible time info")
    event = None
    if tokens.flag("event info flag"):
        event = EventInfo(
            tokens.string("event type"),
            tokens.uint(32, "event encoder position"),
            tokens.uint(32, "event time"),
            tokens.int32("event angle"),
        )
    if not tokens.done():
        raise _MalformedError("unexpected fields after the event info")
    return ScanTelegram(
        command_type=command_type,
        version=version,
        device_number=device_number,
        serial_number=serial_number,
        device_status=device_status,
        telegram_counter=telegram_counter,
        scan_counter=scan_counter,
        time_since_startup_us=startup,
        time_of_transmission_us=transmission,
        digital_inputs=inputs,
        digital_outputs=outputs,
        layer_angle=layer_angle,
        scan_frequency=scan_frequency,
        measurement_frequency=measurement_frequency,
        encoders=encoders,
        channels_16bit=channels[16],
        channels_8bit=channels[8],
        position=position,
        device_name=device_name,
        comment=comment,
        time_info=time_info,
        event=event,
    )


def parse_body(body: bytes, *, max_data: int = 10_000) -> ScanTelegram | Telegram | Rejected:
    """Parses one telegram body (the bytes between STX and ETX). Never raises."""
    snippet = bytes(body[:64])
    if any(not 0x20 <= byte <= 0x7E for byte in body):
        return Rejected("non-printable byte in telegram", snippet)
    if not body:
        return Rejected("empty telegram", snippet)
    text = body.decode("ascii")
    parts = text.split(" ", 2)
    if len(parts) >= 2 and parts[1] == SCAN_COMMAND and parts[0] in SCAN_COMMAND_TYPES:
        if len(parts) < 3 or not parts[2]:
            return Rejected("scan telegram without fields", snippet)
        try:
            return _parse_scan(_Tokens(parts[2]), parts[0], max_data)
        except _MalformedError as error:
            return Rejected(str(error), snippet)
    parts = text.split(" ")
    if any(not part for part in parts):
        return Rejected("empty field (leading, trailing or double space)", snippet)
    if len(parts) < 2:
        return Rejected("telegram without a command", snippet)
    command_type, command = parts[0], parts[1]
    if not re.fullmatch(r"s[A-Z]{2}", command_type):
        return Rejected(f"unknown command type {command_type[:8]!r}", snippet)
    return Telegram(command_type, command, tuple(parts[2:]))


def decode(telegram: bytes, *, max_data: int = 10_000) -> ScanTelegram | Telegram | Rejected:
    """Parses exactly one framed telegram (STX … ETX). Never raises."""
    if len(telegram) < 2 or telegram[0] != STX or telegram[-1] != ETX:
        return Rejected("not framed by STX … ETX", bytes(telegram[:64]))
    body = telegram[1:-1]
    if STX in body or ETX in body:
        return Rejected("STX or ETX inside the telegram", bytes(body[:64]))
    return parse_body(body, max_data=max_data)


# --------------------------------------------------------------------------
# Streaming.


class TelegramStream:
    """Reassembles telegrams from a byte stream (e.g. a TCP socket).

    feed() accepts any split of the stream: telegrams may arrive in pieces or
    several per chunk. Bytes outside STX … ETX are skipped and counted in
    ``garbage_bytes``; a telegram interrupted by a new STX, longer than
    ``max_telegram_bytes`` or not parseable is returned as Rejected and
    counted. feed() never raises on any input bytes, and memory stays bounded
    by max_telegram_bytes.
    """

    def __init__(self, *, max_telegram_bytes: int = 128 * 1024, max_data: int = 10_000):
        if max_telegram_bytes < 1:
            raise ValueError("max_telegram_bytes must be positive")
        self.max_telegram_bytes = max_telegram_bytes
        self.max_data = max_data
        self._buffer = bytearray()
        self._scanned = 1  # bytes of the current telegram already searched
        self._discarding = False  # inside the rest of an oversized telegram
        self.telegrams = 0  # accepted telegrams (scans and others)
        self.scans = 0
        self.rejected = 0
        self.oversized = 0
        self.garbage_bytes = 0

    @property
    def buffered(self) -> int:
        """Bytes held while waiting for the rest of a telegram."""
        return len(self._buffer)

    def _reject(self, out: list, reason: str, snippet: bytes) -> None:
        self.rejected += 1
        out.append(Rejected(reason, bytes(snippet[:64])))

    def _emit(self, out: list, result) -> None:
        if isinstance(result, Rejected):
            self.rejected += 1
        else:
            self.telegrams += 1
            self.scans += isinstance(result, ScanTelegram)
        out.append(result)

    def feed(self, data: bytes) -> list[ScanTelegram | Telegram | Rejected]:
        """Adds bytes; returns the telegrams (or rejections) they complete."""
        buffer = self._buffer
        buffer += data
        out: list[ScanTelegram | Telegram | Rejected] = []
        while buffer:
            if self._discarding:
                # The tail of an oversized telegram runs to its ETX, unless a
                # new telegram starts first.
                end = next((i for i, b in enumerate(buffer) if b in (STX, ETX)), -1)
                if end < 0:
                    buffer.clear()
                    break
                if buffer[end] == ETX:
                    end += 1
                del buffer[:end]
                self._discarding = False
                continue
            if buffer[0] != STX:
                start = buffer.find(STX)
                skipped = len(buffer) if start < 0 else start
                self.garbage_bytes += skipped
                del buffer[:skipped]
                continue
            # The buffer holds the start of a telegram. Search only new bytes.
            end = self._find_delimiter(buffer)
            if end < 0:
                if len(buffer) - 1 > self.max_telegram_bytes:
                    self.oversized += 1
                    self._reject(out, "telegram exceeds the size limit", buffer)
                    buffer.clear()
                    self._discarding = True
                    self._scanned = 1
                break
            self._scanned = 1
            if buffer[end] == STX:
                if end == 1:
                    self.garbage_bytes += 1  # a lone STX
                else:
                    self._reject(out, "telegram interrupted by STX", buffer[:end])
                del buffer[:end]
                continue
            body = bytes(buffer[1:end])
            del buffer[: end + 1]
            if len(body) > self.max_telegram_bytes:
                self.oversized += 1
                self._reject(out, "telegram exceeds the size limit", body)
                continue
            self._emit(out, parse_body(body, max_data=self.max_data))
        return out

    def _find_delimiter(self, buffer: bytearray) -> int:
        """Index of the first STX or ETX after the leading STX, or -1."""
        start = self._scanned
        etx = buffer.find(ETX, start)
        stx = buffer.find(STX, start)
        candidates = [i for i in (etx, stx) if i >= 0]
        if not candidates:
            self._scanned = len(buffer)
            return -1
        return min(candidates)
