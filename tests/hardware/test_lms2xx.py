"""SICK LMS2xx binary telegrams (hardware.lms2xx), its bridge path and its emulator."""

import math
import time

import lcm
import numpy as np
import pytest

from hardware import codecs, lms2xx
from hardware.emulation import EmulatedScene
from hardware.lcmtypes.generated import ssm_lcm
from hardware.scanner_bridge import ScannerBridge, ScannerLink
from hardware.scanner_emulator import ScannerEmulator
from ssm_diagram.lcm_devices import scan_metadata
from ssm_diagram.models import cell_solids
from ssm_diagram.scenario_devices import LaserTracker, LcmScans
from tests.helpers.device_threads import DEADLINE, Loop, Running


def test_requests_match_the_published_telegrams():
    # The two telegrams every LMS2xx driver sends to start and stop continuous output
    # (SICK's LMS2xx telegram listing): 02 00 02 00 20 24 34 08 / ... 20 25 35 08.
    assert lms2xx.request_continuous(True) == bytes.fromhex("0200020020243408")
    assert lms2xx.request_continuous(False) == bytes.fromhex("0200020020253508")
    assert lms2xx.crc16(bytes.fromhex("020002002024")) == 0x0834


def _b0(values, unit_bits=0, status=0, address=0x80, extra=b""):
    """A B0 telegram assembled by hand from the listing's layout (not by encode_scan)."""
    count = len(values) | (unit_bits << 14)
    data = (
        bytes([0xB0])
        + count.to_bytes(2, "little")
        + b"".join(v.to_bytes(2, "little") for v in values)
        + extra
        + bytes([status])
    )
    head = bytes([0x02, address]) + len(data).to_bytes(2, "little") + data
    return head + lms2xx.crc16(head).to_bytes(2, "little")


def test_hand_built_b0_telegrams_decode():
    telegram = lms2xx.decode(_b0([100, 250, 8190, 0]))
    assert isinstance(telegram, lms2xx.ScanTelegram) and telegram.unit_mm == 10.0
    ranges = telegram.ranges_m()
    assert ranges[:2].tolist() == [1.0, 2.5] and np.isnan(ranges[2:]).all()
    mm = lms2xx.decode(_b0([1234 | 0x2000, 0x1FFF], unit_bits=1))
    assert mm.ranges_m()[0] == pytest.approx(1.234) and np.isnan(mm.ranges_m()[1])
    with_index = lms2xx.decode(_b0([100], extra=b"\x07"))  # real-time index byte
    assert isinstance(with_index, lms2xx.ScanTelegram)
    assert not lms2xx.decode(_b0([100], status=0x03)).device_ok  # error status
    assert not lms2xx.decode(_b0([100], status=0x80)).device_ok  # pollution


def test_round_trip_and_rejections():
    ranges = np.array([0.5, 1.0, math.inf, math.nan, 90.0])
    data = lms2xx.encode_scan(lms2xx.scan_from_ranges(ranges, unit_mm=10.0))
    telegram = lms2xx.decode(data)
    out = telegram.ranges_m()
    assert out[:2].tolist() == [0.5, 1.0] and np.isnan(out[2:]).all()
    corrupt = bytearray(data)
    corrupt[8] ^= 0x01
    assert lms2xx.decode(bytes(corrupt)).reason == "CRC mismatch"
    assert isinstance(lms2xx.decode(data[:-1]), lms2xx.Rejected)
    assert isinstance(lms2xx.decode(b""), lms2xx.Rejected)


def test_stream_resynchronises_and_stays_bounded():
    good = lms2xx.encode_scan(lms2xx.scan_from_ranges(np.ones(361)))
    stream = lms2xx.TelegramStream()
    bad = bytearray(good)
    bad[20] ^= 0xFF
    chunks = [b"\x06", b"\x15junk", bytes(bad), good[:5], good[5:], b"\x02\x80\xff\xff", good]
    out = [item for chunk in chunks for item in stream.feed(chunk)]
    scans = [o for o in out if isinstance(o, lms2xx.ScanTelegram)]
    assert len(scans) == 2 and stream.acks == 1 and stream.naks == 1
    assert stream.rejected >= 2
    stream.feed(b"\x02\x80" + b"\x10\x00" + b"\x00" * 10)  # waits for 16 + 6 bytes
    assert stream.buffered <= stream.max_telegram_bytes


def _bridge(unit_mm=10.0):
    link = ScannerLink("a", ("127.0.0.1", 1), protocol="lms2xx", unit_mm=unit_mm)
    bridge = ScannerBridge([link], lcm=None)
    return bridge, bridge.links["a"]


def test_bridge_checks_the_unit_and_the_value_count():
    bridge, link = _bridge(unit_mm=10.0)
    params = LaserTracker().scanners["a"]
    ranges = EmulatedScene([], solids=cell_solids()).scan(params, 0.0, 0)
    ok = lms2xx.decode(lms2xx.encode_scan(lms2xx.scan_from_ranges(ranges, unit_mm=10.0)))
    msg = bridge.message(link, ok, 1_000_000)
    metadata = scan_metadata("a", params, LcmScans())
    assert msg is not None and codecs.validate_scan(msg, metadata) is None
    in_mm = lms2xx.decode(lms2xx.encode_scan(lms2xx.scan_from_ranges(ranges, unit_mm=1.0)))
    assert bridge.message(link, in_mm, 1_000_100) is None  # wrong unit
    odd = lms2xx.decode(lms2xx.encode_scan(lms2xx.scan_from_ranges(ranges[:300])))
    assert bridge.message(link, odd, 1_000_200) is None  # no known geometry
    reserved = lms2xx.decode(_b0([3] * 361, unit_bits=2))
    assert bridge.message(link, reserved, 1_000_300) is None  # unknown unit bits
    assert link.stats["bad_unit"] == 2 and link.stats["rejected"] == 3


def test_lms2xx_emulator_and_bridge():
    tracker = LaserTracker()
    emulator = ScannerEmulator(
        EmulatedScene([], solids=cell_solids()),
        tracker.scanners,
        epoch=time.time(),
        protocol="lms2xx",
    )
    bus = lcm.LCM("memq://")
    scans = {name: [] for name in tracker.scanners}
    for name in tracker.scanners:
        bus.subscribe(
            f"SSM_SCAN_{name.upper()}",
            lambda _c, d, n=name: scans[n].append(ssm_lcm.laser_scan_t.decode(d)),
        )
    links = [
        ScannerLink(name, ("127.0.0.1", s.port), protocol="lms2xx", unit_mm=10.0)
        for name, s in emulator.scanners.items()
    ]
    bridge = ScannerBridge(links, bus)
    # Until 25 scans of each scanner have arrived; the deadline only bounds a broken
    # bridge, so a busy machine cannot fail the test.
    deadline = time.monotonic() + DEADLINE
    with Running(Loop(emulator.run), Loop(bridge.run)):
        while time.monotonic() < deadline and min(map(len, scans.values())) < 25:
            bus.handle_timeout(20)
    for name, messages in scans.items():
        assert len(messages) >= 25, name
        metadata = scan_metadata(name, tracker.scanners[name], LcmScans())
        assert all(codecs.validate_scan(m, metadata) is None for m in messages)
        assert np.isnan(np.array(messages[-1].ranges)).mean() < 0.05
    assert all(link.stats["bad_unit"] == 0 for link in bridge.links.values())
