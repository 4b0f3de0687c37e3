"""Shared pieces of the compiled kernels: the switch, the jit decorator and small sorts.

``enabled()`` says whether the numpy reference functions hand their work to
their compiled kernels (the default); ``reference()`` is a context manager
that runs the numpy reference instead (tests compare the two).

Numba's own stable argsort compiles slowly (seconds per key type); this one is
a plain bottom-up merge sort, compiled once, with the same result as
``np.argsort(keys, kind="stable")`` for keys without NaN.
"""

import contextlib

import numba
import numpy as np

jit = numba.njit(cache=True, nogil=True)

_STATE = {"compiled": True}


def enabled() -> bool:
    """Whether the compiled kernels are in use."""
    return _STATE["compiled"]


@contextlib.contextmanager
def reference():
    """Runs the numpy reference code inside the block (for tests and benchmarks)."""
    previous = _STATE["compiled"]
    _STATE["compiled"] = False
    try:
        yield
    finally:
        _STATE["compiled"] = previous


@jit
def argsort_stable(keys):
    """Indices that sort keys (float64), equal keys in index order."""
    n = keys.size
    idx = np.arange(n)
    tmp = np.empty(n, np.int64)
    width = 1
    while width < n:
        for lo in range(0, n, 2 * width):
            mid = min(lo + width, n)
            hi = min(lo + 2 * width, n)
            i, j, k = lo, mid, lo
            while i < mid and j < hi:
                if keys[idx[j]] < keys[idx[i]]:
                    tmp[k] = idx[j]
                    j += 1
                else:
                    tmp[k] = idx[i]
                    i += 1
                k += 1
            while i < mid:
                tmp[k] = idx[i]
                i += 1
                k += 1
            while j < hi:
                tmp[k] = idx[j]
                j += 1
                k += 1
        idx, tmp = tmp, idx
        width *= 2
    return idx


@jit
def search_right(sorted_values, value):
    """np.searchsorted(sorted_values, value, side="right") for one value."""
    lo, hi = 0, sorted_values.size
    while lo < hi:
        mid = (lo + hi) // 2
        if value < sorted_values[mid]:
            hi = mid
        else:
            lo = mid + 1
    return lo
