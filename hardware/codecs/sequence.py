"""Sequence numbers: SequenceGuard rejects replayed and out-of-order messages."""

from hardware.codecs.common import (
    Reason,
    _is_int,
)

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
