"""An episode's signals at the samples a plot keeps, in single precision (stream frames).

Every episode of a session is sent and stored at display resolution: times, outputs and
inputs at (at most) 300 of its samples. Three numpy steps per array (index, copy, cast)
took 11.8 µs per episode, most of it numpy's own per-call work; one compiled loop takes
3.8 µs.

It keeps the interpreter lock (no ``nogil``): it holds it for a few microseconds, and
taking the lock back after letting go of it waits for whichever thread took it meanwhile
(the server's event loop, a session's worker running Python), up to the interpreter's
switch interval of 5 ms.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

_COMPILED_FLOATS = (np.dtype(np.float32), np.dtype(np.float64))


@njit(cache=True)
def display_samples(t: np.ndarray, y: np.ndarray, u: np.ndarray, idx: np.ndarray
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:  # pragma: no cover
    """``(t[idx], y[idx] as float32, u[idx] as float32)``, as numpy's indexing and
    ``astype(np.float32)`` give them (the same rounding; a value past single precision's
    range becomes an infinity, as there)."""
    m = idx.shape[0]
    td = np.empty(m)
    yd = np.empty((m, y.shape[1]), np.float32)
    ud = np.empty((m, u.shape[1]), np.float32)
    for j in range(m):
        k = idx[j]
        td[j] = t[k]
        for i in range(y.shape[1]):
            yd[j, i] = y[k, i]
        for i in range(u.shape[1]):
            ud[j, i] = u[k, i]
    return td, yd, ud


@njit(cache=True)
def frame_block(t: np.ndarray, y: np.ndarray, u: np.ndarray, idx: np.ndarray,
                gains: np.ndarray, with_gains: bool
                ) -> tuple[np.ndarray, bool, bool]:  # pragma: no cover - compiled
    """An episode frame's arrays as one block of bytes, for the store (``store/frames.py``).

    ``(block, finite, single)``: ``block`` (uint8) holds, C order and one after another,
    :func:`display_samples`'s three arrays (float64 times, float32 outputs and inputs) and,
    ``with_gains``, ``gains`` (3, m, n) as float32: the bytes ``tobytes()`` of each gives.
    ``finite``: the times, outputs and inputs are all finite; ``single``: so are the gains
    in single precision. One compiled call, instead of numpy's per-array calls and a
    finiteness check of each: a frame packs in 10–17 µs instead of 26–63 µs.
    """
    m, q, p = idx.shape[0], y.shape[1], u.shape[1]
    n = gains.shape[2] if with_gains else 0
    block = np.empty(8 * m + 4 * m * (q + p + 3 * n), np.uint8)
    td = block[:8 * m].view(np.float64)
    rest = block[8 * m:].view(np.float32)
    finite = True
    for j in range(m):
        k = idx[j]
        td[j] = t[k]
        if not math.isfinite(td[j]):
            finite = False
        for i in range(q):
            rest[j * q + i] = y[k, i]
            if not math.isfinite(rest[j * q + i]):
                finite = False
        for i in range(p):
            rest[m * q + j * p + i] = u[k, i]
            if not math.isfinite(rest[m * q + j * p + i]):
                finite = False
    single = True
    at = m * (q + p)
    if with_gains:
        for a in range(3):
            for j in range(m):
                for i in range(n):
                    rest[at] = gains[a, j, i]
                    if not math.isfinite(rest[at]):
                        single = False
                    at += 1
    return block, finite, single


@njit(cache=True)
def _all_finite(a: np.ndarray) -> bool:  # pragma: no cover - compiled
    for v in a:  # noqa: SIM110 - a plain loop compiles to a plain loop
        if not math.isfinite(v):
            return False
    return True


def all_finite(a: np.ndarray) -> bool:
    """Whether every entry of ``a`` is finite (numpy's ``isfinite(a).all()``).

    numpy lets go of the interpreter lock in a ufunc over more than 500 entries (a
    frame's outputs hold 600, its sample gains 1200 each); on the server's writer thread
    taking the lock back waited for the session's worker or the event loop. A frame took
    62 µs to pack at the median but 266 µs on average. Writable C-ordered float32 and
    float64 arrays (every frame's) go through one compiled loop that keeps the lock;
    anything else asks numpy.
    """
    if a.dtype in _COMPILED_FLOATS and a.flags.c_contiguous and a.flags.writeable:
        return bool(_all_finite(a.reshape(-1)))
    return bool(np.isfinite(a).all())


@njit(cache=True)
def _single(g: np.ndarray) -> tuple[np.ndarray, bool]:  # pragma: no cover - compiled
    out = np.empty(g.shape[0], np.float32)
    finite = True
    for i in range(g.shape[0]):
        out[i] = g[i]
        if not math.isfinite(out[i]):
            finite = False
    return out, finite


def single_precision(g: np.ndarray) -> tuple[np.ndarray, bool]:
    """``(g.astype(np.float32), whether all of that is finite)``, as numpy gives them,
    holding the interpreter lock (see :func:`all_finite`) for C-ordered float64 ``g``."""
    if g.dtype == np.float64 and g.flags.c_contiguous and g.flags.writeable:
        out, finite = _single(g.reshape(-1))
        return out.reshape(g.shape), bool(finite)
    with np.errstate(over="ignore"):
        single = g.astype(np.float32)
    return single, bool(np.isfinite(single).all())


def warmup() -> None:
    """Load (or compile) this module's loops for the argument types frames give them."""
    for dtype in _COMPILED_FLOATS:
        all_finite(np.zeros(1, dtype))
    single_precision(np.zeros((3, 1, 1, 1)))
    index = np.zeros(1, np.int64)
    index.flags.writeable = False  # as the shared display index is
    display_samples(np.zeros(1), np.zeros((1, 1)), np.zeros((1, 1)), index)
    for with_gains in (False, True):
        frame_block(np.zeros(1), np.zeros((1, 1)), np.zeros((1, 1)), index,
                    np.zeros((3, 1, 1)), with_gains)
