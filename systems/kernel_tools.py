"""Shared pieces of the compiled occlusion kernels: the jit decorator and small sorts.

Numba's own stable argsort compiles slowly (seconds per key type); this one is
a plain bottom-up merge sort, compiled once, with the same result as
``np.argsort(keys, kind="stable")`` for keys without NaN.
"""

import numba
import numpy as np

jit = numba.njit(cache=True, nogil=True)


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
