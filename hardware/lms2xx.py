"""SICK LMS2xx binary telegrams (the LMS 291 of NISTIR 7851): encoder and streaming parser.

The LMS 200/211/221/291 family speaks a binary protocol over RS-232/RS-422,
here carried over TCP (a serial-to-Ethernet converter). Every telegram is::

    STX (0x02) | ADR | LEN (uint16 LE) | CMD | DATA ... | [STATUS] | CRC (uint16 LE)

* ADR is 0x00 (host → all devices) or 0x80 + device address (device → host);
* LEN counts CMD, DATA and, in a device's telegram, STATUS;
* CRC is SICK's CRC-16 (generator polynomial 0x8005, see :func:`crc16`) over
  every byte from STX to the end of the data, STATUS included;
* a device answers a request with one ACK (0x06) or NAK (0x15) byte first.

What this module implements:

* host requests: ``0x20 0x24`` (continuous output of all measured values),
  ``0x20 0x25`` (stop continuous output) and ``0x30 0x01`` (poll one scan);
* device answers: ``0xA0`` (mode change acknowledged: data byte 0 = success)
  and ``0xB0`` (measured values): a uint16 whose bits 0–9 are the number of
  values and bits 14–15 the unit (0 cm, 1 mm), then the values as uint16 LE.
  In mm mode bits 13–15 of a value are flags and bits 0–12 the distance; in
  cm mode the value is the distance. Values from 0x1FF7 up (mm, 13 bits) or
  8183 cm up are the device's reserved codes ("no return", dazzled, …) and
  are never ranges;
* the STATUS byte: bits 0–2 0 (ok), 1 (info), 2 (warning), 3 (error),
  4 (fatal); bit 6 implausible values; bit 7 pollution. Anything but "ok"
  or "info" in bits 0–2, and bits 6 or 7, count as a device error.

The B0 telegram carries no angles and no scan counter: the angles come from
the configured scanner (angular range and resolution), which the number of
values must match, and the stamp is the receipt time.
"""

import dataclasses as dc
import math
import struct

import numpy as np

STX = 0x02
ACK = 0x06
NAK = 0x15
HOST_ADDRESS = 0x00
DEVICE_ADDRESS = 0x80
CMD_MODE = 0x20
MODE_CONTINUOUS_ALL = 0x24
MODE_STOP_CONTINUOUS = 0x25
CMD_REQUEST_VALUES = 0x30
ANSWER_MODE = 0xA0
ANSWER_VALUES = 0xB0
UNITS_MM = {0: 10.0, 1: 1.0}  # unit bits → mm per count
MAX_VALUES = 1023  # 10 bits of count
MAX_TELEGRAM_BYTES = 4 + 1 + 2 + 2 * MAX_VALUES + 1 + 2
RESERVED_MM = 0x1FF7  # 13-bit mm mode: reserved codes from here
RESERVED_CM = 8183  # cm mode: reserved codes from here


def crc16(data: bytes) -> int:
    """SICK's LMS2xx CRC-16 (generator 0x8005) of `data`."""
    crc = 0
    previous = 0
    for byte in data:
        crc = (((crc & 0x7FFF) << 1) ^ 0x8005) if crc & 0x8000 else (crc << 1) & 0xFFFF
        crc ^= byte | (previous << 8)
        previous = byte
    return crc & 0xFFFF


def frame(
    command: int, data: bytes = b"", *, address: int = HOST_ADDRESS, status: int | None = None
) -> bytes:
    """One telegram. `status` (a device's telegrams) is appended after the data."""
    body = bytes([command]) + bytes(data) + (b"" if status is None else bytes([status]))
    if not 0 <= address <= 0xFF or len(body) > 0xFFFF:
        raise ValueError("address or length out of range")
    head = bytes([STX, address]) + struct.pack("<H", len(body)) + body
    return head + struct.pack("<H", crc16(head))


def request_continuous(start: bool = True) -> bytes:
    return frame(CMD_MODE, bytes([MODE_CONTINUOUS_ALL if start else MODE_STOP_CONTINUOUS]))


def request_scan() -> bytes:
    return frame(CMD_REQUEST_VALUES, bytes([0x01]))


def answer_mode(success: bool = True, *, address: int = DEVICE_ADDRESS) -> bytes:
    return frame(ANSWER_MODE, bytes([0x00 if success else 0x01]), address=address, status=0x00)


# --------------------------------------------------------------------------
# Contents.


@dc.dataclass(frozen=True)
class Telegram:
    """A well-formed telegram that is not a scan (e.g. a request or an A0 answer)."""

    address: int
    command: int
    data: bytes
    status: int | None = None


@dc.dataclass(frozen=True)
class ScanTelegram:
    """A B0 telegram: measured values of one scan."""

    values: tuple[int, ...]  # raw words
    unit_bits: int  # 0 cm, 1 mm
    status: int = 0
    address: int = DEVICE_ADDRESS
    partial: bool = False  # bit 13 of the count word (partial scan)

    @property
    def unit_mm(self) -> float | None:
        return UNITS_MM.get(self.unit_bits)

    @property
    def device_ok(self) -> bool:
        return (self.status & 0x07) <= 1 and not self.status & 0xC0

    def ranges_m(self) -> np.ndarray:
        """Distances in m; reserved codes (no return, dazzled, …) are NaN."""
        unit = self.unit_mm
        if unit is None:
            raise ValueError(f"unknown unit bits {self.unit_bits}")
        raw = np.asarray(self.values, dtype=np.int64)
        if self.unit_bits == 1:
            distance = raw & 0x1FFF
            reserved = distance >= RESERVED_MM
        else:
            distance = raw
            reserved = distance >= RESERVED_CM
        out = distance.astype(float) * unit / 1000.0
        out[reserved | (distance == 0)] = math.nan
        return out


@dc.dataclass(frozen=True)
class Rejected:
    reason: str
    frame: bytes = b""


def encode_scan(telegram: ScanTelegram) -> bytes:
    if not 0 <= len(telegram.values) <= MAX_VALUES:
        raise ValueError("too many values")
    if telegram.unit_bits not in (0, 1, 2, 3):
        raise ValueError("unit bits are 2 bits")
    count = len(telegram.values) | (telegram.unit_bits << 14) | (0x2000 if telegram.partial else 0)
    data = struct.pack("<H", count) + struct.pack(f"<{len(telegram.values)}H", *telegram.values)
    return frame(ANSWER_VALUES, data, address=telegram.address, status=telegram.status)


def ranges_to_values(ranges_m, *, unit_mm: float = 10.0) -> tuple[int, ...]:
    """Metres → raw words: NaN, +inf and unrepresentable ranges become a reserved code."""
    limit, no_return = (RESERVED_MM, 0x1FFF) if unit_mm == 1.0 else (RESERVED_CM, 8190)
    out = []
    for r in np.asarray(ranges_m, dtype=float).ravel():
        if not math.isfinite(r) or r < 0.0:
            out.append(no_return)
            continue
        value = round(r * 1000.0 / unit_mm)
        out.append(no_return if value >= limit or value == 0 else value)
    return tuple(out)


def scan_from_ranges(ranges_m, *, unit_mm: float = 10.0, status: int = 0) -> ScanTelegram:
    bits = {10.0: 0, 1.0: 1}.get(float(unit_mm))
    if bits is None:
        raise ValueError("the LMS2xx units are 10 mm (cm) and 1 mm")
    return ScanTelegram(ranges_to_values(ranges_m, unit_mm=unit_mm), bits, status)


# --------------------------------------------------------------------------
# Parsing.


def decode(telegram: bytes) -> ScanTelegram | Telegram | Rejected:
    """Parses one complete telegram (STX … CRC). Never raises."""
    telegram = bytes(telegram)
    snippet = telegram[:32]
    if len(telegram) < 7 or telegram[0] != STX:
        return Rejected("not a telegram", snippet)
    length = struct.unpack_from("<H", telegram, 2)[0]
    if len(telegram) != 4 + length + 2 or length < 1:
        return Rejected("length field does not match the telegram", snippet)
    if crc16(telegram[:-2]) != struct.unpack_from("<H", telegram, len(telegram) - 2)[0]:
        return Rejected("CRC mismatch", snippet)
    address, command = telegram[1], telegram[4]
    body = telegram[5:-2]
    if not address & 0x80:
        return Telegram(address, command, body)  # a host's request
    if not body:
        return Rejected("device telegram without status", snippet)
    data, status = body[:-1], body[-1]
    if command != ANSWER_VALUES:
        return Telegram(address, command, data, status)
    if len(data) < 2:
        return Rejected("B0 without a value count", snippet)
    word = struct.unpack_from("<H", data, 0)[0]
    count, unit_bits = word & 0x3FF, word >> 14
    if len(data) not in (2 + 2 * count, 2 + 2 * count + 1):  # optional real-time index byte
        return Rejected(f"B0 announces {count} values but carries {len(data) - 2} bytes", snippet)
    values = struct.unpack_from(f"<{count}H", data, 2)
    return ScanTelegram(values, unit_bits, status, address, bool(word & 0x2000))


class TelegramStream:
    """Reassembles telegrams from a byte stream. Never raises; memory is bounded.

    Bytes before an STX (including the ACK/NAK bytes a device sends before an
    answer, counted in ``acks``/``naks``) are skipped. A telegram whose length
    field exceeds ``max_telegram_bytes`` or whose CRC does not match is
    rejected, and the search for the next STX resumes one byte after the
    rejected STX (a binary protocol has no other way to resynchronise).
    """

    def __init__(self, *, max_telegram_bytes: int = MAX_TELEGRAM_BYTES):
        self.max_telegram_bytes = int(max_telegram_bytes)
        self._buffer = bytearray()
        self.telegrams = 0
        self.scans = 0
        self.rejected = 0
        self.garbage_bytes = 0
        self.acks = 0
        self.naks = 0

    @property
    def buffered(self) -> int:
        return len(self._buffer)

    def feed(self, data: bytes) -> list[ScanTelegram | Telegram | Rejected]:
        buffer = self._buffer
        buffer += data
        out: list = []
        while buffer:
            if buffer[0] != STX:
                start = buffer.find(STX)
                skipped = buffer if start < 0 else buffer[:start]
                self.acks += skipped.count(ACK)
                self.naks += skipped.count(NAK)
                self.garbage_bytes += len(skipped) - skipped.count(ACK) - skipped.count(NAK)
                del buffer[: len(skipped)]
                continue
            if len(buffer) < 4:
                break
            total = 4 + struct.unpack_from("<H", buffer, 2)[0] + 2
            if total > self.max_telegram_bytes or total < 7:
                self.rejected += 1
                out.append(Rejected("implausible length field", bytes(buffer[:32])))
                del buffer[:1]
                continue
            if len(buffer) < total:
                break
            result = decode(bytes(buffer[:total]))
            if isinstance(result, Rejected):
                self.rejected += 1
                out.append(result)
                del buffer[:1]
                continue
            del buffer[:total]
            self.telegrams += 1
            self.scans += isinstance(result, ScanTelegram)
            out.append(result)
        return out
