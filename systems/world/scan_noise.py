"""The simulated scanners' noise generators, seeded per scan at a small fraction of the cost.

Scan k of a scanner seeded s draws its noise from ``numpy.random.default_rng([s, k])``
(systems.world.laser_scanner: ``scan_rng``, the reference). Building that generator costs
about 17 µs (a SeedSequence, its hashing, a PCG64), which at 75 scans per simulated second is
a visible share of a laser trial. ``ScanNoise`` keeps one Generator and puts it in the state
``default_rng([s, k])`` starts in: the SeedSequence hashing of numpy's
``bit_generator.pyx`` (``mix_entropy`` then ``generate_state(4, uint64)``) is compiled
(``_pcg64_words``), and the 128-bit PCG64 seeding (``pcg64_set_seed``: state 0, one step,
add the seed, one step) is done on Python integers. The generator then draws the same numbers,
bit for bit (tests.systems.world.test_scan_noise checks the states against numpy's).
"""

import numpy as np

from systems.kernel_tools import jit

# numpy's SeedSequence constants (numpy/random/bit_generator.pyx).
_POOL_SIZE = 4
_INIT_A = 0x43B0D7E5
_MULT_A = 0x931E8875
_INIT_B = 0x8B51F9DD
_MULT_B = 0x58F38DED
_MIX_MULT_L = 0xCA01F9DD
_MIX_MULT_R = 0x4973F715
_XSHIFT = 16
_MASK32 = 0xFFFFFFFF

# PCG64's 128-bit LCG multiplier (numpy/random/src/pcg64/pcg64.h).
_PCG_MULT = 0x2360ED051FC65DA44385DF649FCCF645
_MASK128 = (1 << 128) - 1


@jit
def _pcg64_words(entropy, out):
    """SeedSequence(entropy).generate_state(4, np.uint64) into out (4 uint64): entropy is the
    uint32 words (as int64) of the assembled entropy, out is (4,) uint64."""
    pool = np.empty(_POOL_SIZE, np.int64)
    hash_const = _INIT_A
    n = entropy.size

    def hashmix(value, h):
        value = (value ^ h) & _MASK32
        h = (h * _MULT_A) & _MASK32
        value = (value * h) & _MASK32
        value ^= value >> _XSHIFT
        return value, h

    for i in range(_POOL_SIZE):
        value = entropy[i] if i < n else 0
        pool[i], hash_const = hashmix(value, hash_const)
    for i_src in range(_POOL_SIZE):
        for i_dst in range(_POOL_SIZE):
            if i_src != i_dst:
                hashed, hash_const = hashmix(pool[i_src], hash_const)
                mixed = (_MIX_MULT_L * pool[i_dst] - _MIX_MULT_R * hashed) & _MASK32
                pool[i_dst] = mixed ^ (mixed >> _XSHIFT)
    for i_src in range(_POOL_SIZE, n):
        for i_dst in range(_POOL_SIZE):
            hashed, hash_const = hashmix(entropy[i_src], hash_const)
            mixed = (_MIX_MULT_L * pool[i_dst] - _MIX_MULT_R * hashed) & _MASK32
            pool[i_dst] = mixed ^ (mixed >> _XSHIFT)
    hash_const = _INIT_B
    for k in range(4):
        word = np.uint64(0)
        for half in range(2):
            value = pool[(2 * k + half) % _POOL_SIZE]
            value ^= hash_const
            hash_const = (hash_const * _MULT_B) & _MASK32
            value = (value * hash_const) & _MASK32
            value ^= value >> _XSHIFT
            # Little-endian pairs of uint32 words make one uint64.
            word |= np.uint64(value) << np.uint64(32 * half)
        out[k] = word


def _entropy_words(values) -> np.ndarray:
    """numpy's SeedSequence coercion of non-negative integers to uint32 words, as int64."""
    words = []
    for value in values:
        value = int(value)
        if value < 0:
            raise ValueError(f"expected non-negative integer, not {value}")
        if value == 0:
            words.append(0)
        while value > 0:
            words.append(value & _MASK32)
            value >>= 32
    return np.array(words, np.int64)


def _seeded(words: list[int]) -> tuple[int, int]:
    """PCG64's (state, inc) after pcg64_set_seed with the four generated words: state 0, a
    step (state = inc), add the seed, a step."""
    initstate = (words[0] << 64) | words[1]
    inc = ((((words[2] << 64) | words[3]) << 1) | 1) & _MASK128
    return ((inc + initstate) * _PCG_MULT + inc) & _MASK128, inc


def pcg64_state(seed: int, scan_index: int) -> tuple[int, int]:
    """The (state, inc) of ``default_rng([seed, scan_index])``'s PCG64."""
    words = np.empty(4, np.uint64)
    _pcg64_words(_entropy_words((seed, scan_index)), words)
    return _seeded(words.tolist())


class ScanNoise:
    """One scanner's noise generator: ``rng(k)`` is in the state of ``default_rng([seed, k])``.

    The Generator is shared between calls (each call resets it completely), so a caller must
    draw what it needs before the next call."""

    def __init__(self, seed: int):
        self.seed = int(seed)
        self._words = np.empty(4, np.uint64)
        self._entropy = _entropy_words((self.seed, 0))
        self._seed_words = self._entropy.size - 1  # the scan index is the last word
        self._bit_generator = np.random.PCG64(0)
        self._generator = np.random.Generator(self._bit_generator)

    def rng(self, scan_index: int) -> np.random.Generator:
        index = int(scan_index)
        if 0 <= index <= _MASK32:
            entropy = self._entropy
            entropy[self._seed_words] = index
        else:
            entropy = _entropy_words((self.seed, index))
        _pcg64_words(entropy, self._words)
        state, inc = _seeded(self._words.tolist())
        self._bit_generator.state = {
            "bit_generator": "PCG64",
            "state": {"state": state, "inc": inc},
            "has_uint32": 0,
            "uinteger": 0,
        }
        return self._generator
