"""Shared pieces of the compiled kernels: the switch, the jit decorator and small sorts.

``jit`` is ``numba.njit(cache=True, nogil=True)`` that compiles a kernel once
per argument types when another kernel calls it. Numba types an integer
constant in a kernel as a literal (``Literal[int](0)``), and so does type
propagation for a counter that starts at 0 before the loop has typed it; a
plain njit callee then compiles, and caches, one more specialization for each
literal value it is passed. ``jit``'s kernels take their callers' arguments
as plain values, so each compiles once (the code is the same: the literal
was only a constant the callee could fold). It does so through the
dispatcher's ``get_call_template``, which a calling kernel's type inference
asks for the callee's signature: a numba internal, which
tests/test_kernel_tools.py checks on the numba in use.

``enabled()`` says whether the numpy reference functions hand their work to
their compiled kernels (the default); ``reference()`` is a context manager
that runs the numpy reference instead (tests compare the two).

Numba's own stable argsort compiles slowly (seconds per key type); this one is
a plain bottom-up merge sort, compiled once, with the same result as
``np.argsort(keys, kind="stable")`` for keys without NaN.
"""

import contextlib

import numba
from numba.core import types
import numpy as np


def jit(func):
    """numba.njit(cache=True, nogil=True), compiled once per argument types, not per literal."""
    kernel = numba.njit(cache=True, nogil=True)(func)
    literal_call_template = kernel.get_call_template

    def get_call_template(args, kws):
        args = tuple(types.unliteral(a) for a in args)
        kws = {name: types.unliteral(a) for name, a in kws.items()}
        return literal_call_template(args, kws)

    kernel.get_call_template = get_call_template
    return kernel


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
    """np.argsort(keys, kind="stable") for float64 keys without NaN.

    Insertion sort on short runs, then bottom-up merges; the keys travel with
    the indices, and equal keys keep index order.
    """
    n = keys.size
    idx = np.arange(n)
    k = keys.copy()
    run = 16
    for lo in range(0, n, run):
        hi = min(lo + run, n)
        for i in range(lo + 1, hi):
            kv, iv = k[i], idx[i]
            j = i - 1
            while j >= lo and kv < k[j]:
                k[j + 1] = k[j]
                idx[j + 1] = idx[j]
                j -= 1
            k[j + 1] = kv
            idx[j + 1] = iv
    tk = np.empty(n)
    ti = np.empty(n, np.int64)
    width = run
    while width < n:
        for lo in range(0, n, 2 * width):
            mid = min(lo + width, n)
            hi = min(lo + 2 * width, n)
            i, j, o = lo, mid, lo
            while i < mid and j < hi:
                if k[j] < k[i]:
                    tk[o], ti[o] = k[j], idx[j]
                    j += 1
                else:
                    tk[o], ti[o] = k[i], idx[i]
                    i += 1
                o += 1
            while i < mid:
                tk[o], ti[o] = k[i], idx[i]
                i += 1
                o += 1
            while j < hi:
                tk[o], ti[o] = k[j], idx[j]
                j += 1
                o += 1
        k, tk = tk, k
        idx, ti = ti, idx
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
