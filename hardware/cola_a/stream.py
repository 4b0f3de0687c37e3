"""Splitting a byte stream into CoLa-A telegrams."""

from hardware.cola_a.parse import (
    parse_body,
)
from hardware.cola_a.telegrams import (
    ETX,
    STX,
    Rejected,
    ScanTelegram,
    Telegram,
)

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
