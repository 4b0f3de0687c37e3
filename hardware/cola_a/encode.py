"""Encoding CoLa-A telegrams: framing, requests and LMDscandata scans."""

import math
import struct

import numpy as np

from hardware.cola_a.telegrams import (
    _CHANNEL_CONTENT,
    ANGLE_UNITS_PER_DEGREE,
    DEFAULT_DEVICE_NAME,
    ETX,
    MAX_CHANNELS,
    MAX_ENCODERS,
    MAX_STRING,
    SCAN_COMMAND,
    SCAN_COMMAND_TYPES,
    STX,
    Channel,
    EventInfo,
    PositionInfo,
    ScanTelegram,
    TimeInfo,
)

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
