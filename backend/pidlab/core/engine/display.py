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

import numpy as np
from numba import njit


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
