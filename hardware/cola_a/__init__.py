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

# The package's modules: telegram contents, encoding, parsing, streaming; this namespace is
# the API.

from hardware.cola_a.encode import (
    answer_continuous,
    encode_scan,
    frame,
    ranges_to_raw,
    request_continuous,
    request_scan,
    scan_from_ranges,
)
from hardware.cola_a.parse import (
    decode,
    parse_body,
)
from hardware.cola_a.stream import (
    TelegramStream,
)
from hardware.cola_a.telegrams import (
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
    Encoder,
    EventInfo,
    PositionInfo,
    Rejected,
    ScanTelegram,
    Telegram,
    TimeInfo,
)

__all__ = [
    "ANGLE_UNITS_PER_DEGREE",
    "DEFAULT_DEVICE_NAME",
    "ETX",
    "MAX_CHANNELS",
    "MAX_ENCODERS",
    "MAX_STRING",
    "SCAN_COMMAND",
    "SCAN_COMMAND_TYPES",
    "STX",
    "Channel",
    "Encoder",
    "EventInfo",
    "PositionInfo",
    "Rejected",
    "ScanTelegram",
    "Telegram",
    "TelegramStream",
    "TimeInfo",
    "answer_continuous",
    "decode",
    "encode_scan",
    "frame",
    "parse_body",
    "ranges_to_raw",
    "request_continuous",
    "request_scan",
    "scan_from_ranges",
]
