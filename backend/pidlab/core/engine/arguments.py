"""What one episode is given and what it returns: the engine's NamedTuples and status codes.

numba compiles NamedTuples of arrays and numbers as structs, so the loop takes a few named
groups instead of dozens of positional arrays. Shapes: n states, p inputs, q outputs,
N samples. Every array is float64 and C-contiguous.
"""

from __future__ import annotations

from enum import IntEnum
from typing import Any, NamedTuple

import numpy as np


class EpisodeStatus(IntEnum):
    """How an episode ended (numba sees the integer values)."""

    OK = 0
    #: y, u or the cost became infinite or NaN
    NON_FINITE = 1
    #: |y| exceeded the plant's divergence limit
    OUTPUT_LIMIT = 2
    #: |u| exceeded the plant's divergence limit
    INPUT_LIMIT = 3
    #: the episode cost exceeded the caller's cost limit
    COST_LIMIT = 4


class PlantArrays(NamedTuple):
    """The plant as the loop steps it: x⁺ = step(dynamics, x, u), y = H x.

    ``dynamics`` is the plant's own NamedTuple of parameters (``LinearDynamics`` for
    x⁺ = Φx + Γu); its class selects the compiled step (see ``engine.dynamics``).
    ``u_lo``/``u_hi`` (p,) are the actuator's physical range (±inf: unlimited).
    """

    dynamics: Any
    H: np.ndarray
    u_lo: np.ndarray
    u_hi: np.ndarray
    dt: float


class Signals(NamedTuple):
    """One episode's inputs: initial state and operating point, and the sampled signals.

    ``ref``/``noise`` (N, q), ``dist`` (N, p); the controller acts from sample ``k_on``
    (before it, the input is ``u0`` plus the disturbance).
    """

    x0: np.ndarray
    u0: np.ndarray
    ref: np.ndarray
    dist: np.ndarray
    noise: np.ndarray
    k_on: int


class ControlLaw(NamedTuple):
    """The fixed part of the control law (eq. 22 plus LQR state feedback) and its saturation.

    u = u_base + K_P e + K_I e_I + K_D e_d − K_x (x − x_target); with ``saturate`` the
    command is clipped to [u_min, u_max] and, with ``anti_windup``, the integral is held
    while it is clipped (conditional integration).
    """

    Kx: np.ndarray
    x_target: np.ndarray
    u_base: np.ndarray
    u_min: np.ndarray
    u_max: np.ndarray
    saturate: bool
    anti_windup: bool


class Learning(NamedTuple):
    """The cost weights (eqs. 23-25) and, when ``enabled``, the learning law (eqs. 27-31).

    ``Jt`` (p, q) is Ĵᵀ; ``W_P``/``W_I``/``W_D`` (q,) the diagonals of the weights.
    """

    Jt: np.ndarray
    W_P: np.ndarray
    W_I: np.ndarray
    W_D: np.ndarray
    eta: float
    enabled: bool


class DelayedLearning(NamedTuple):
    """:class:`Learning` with taps: the delayed-regressor law (docs/paper.md §3),
    ΔK = η Σ_t Mt[t] W e(t_n) ξᵀ(t_{n − lags[t]}).

    ``Mt`` (m, p, q) are the transposed tap matrices (a horizon Ĵ_h split by lag, or the
    Markov parameters M_j), ``lags`` (m,) int64 ≥ 1. Given this instead of a
    :class:`Learning`, the engine runs its delayed loop (a ring of past regressors); the
    paper's one-step loop never sees it.
    """

    Jt: np.ndarray
    W_P: np.ndarray
    W_I: np.ndarray
    W_D: np.ndarray
    eta: float
    enabled: bool
    lags: np.ndarray
    Mt: np.ndarray


class Limits(NamedTuple):
    """The episode guard: |y| or |u| above ``divergence``, or a cost above ``cost``, ends it."""

    divergence: float
    cost: float


class Conventions(NamedTuple):
    """Choices the paper leaves to the implementation (defaults: pidlab's historical ones).

    ``integral_from_t0``: e_I sums from the first sample t₀ as the paper writes
    (e_I = Σ_{k≤n} e(t_k) Δt), instead of from control start.
    ``derivative_on_measurement``: e_d = −(y(t_n) − y(t_{n−1}))/Δt instead of the paper's
    backward difference of the error; it is then this e_d in the law, the cost and the
    learning law alike.
    """

    integral_from_t0: bool = False
    derivative_on_measurement: bool = False


class WorkingGains(NamedTuple):
    """The PID gains (p, q) the loop uses and, when learning, updates in place every sample.

    Always fresh arrays of the engine's own (:meth:`copy_of`), so nothing the caller holds
    is mutated; read the learned gains back from it after the episode.
    """

    Kp: np.ndarray
    Ki: np.ndarray
    Kd: np.ndarray

    @classmethod
    def copy_of(cls, Kp: np.ndarray, Ki: np.ndarray, Kd: np.ndarray) -> WorkingGains:
        return cls(*(np.array(m, dtype=float, order="C", copy=True) for m in (Kp, Ki, Kd)))


#: No samples' gains kept (:class:`Record`'s defaults): nothing recorded, nothing allocated.
_KEEP_NONE = np.zeros(0, dtype=np.int64)
_GAINS_NONE = np.zeros((3, 0, 0))


class Record(NamedTuple):
    """Buffers the loop fills: measured outputs ``Y`` (N, q) and applied inputs ``U`` (N, p).

    ``keep`` (m,) int64, increasing sample indices, and ``G`` (3, m, p q): at sample
    ``keep[j]`` the loop copies the working gains K_P, K_I, K_D (after that sample's
    learning update, the gains its control law used), row by row, to ``G[0, j]``,
    ``G[1, j]``, ``G[2, j]`` (reshape ``G`` to (3, m, p, q) to read them as matrices).
    The defaults keep none. Recording only reads the gains: the episode's
    numbers are the same with or without it.
    """

    Y: np.ndarray
    U: np.ndarray
    keep: np.ndarray = _KEEP_NONE
    G: np.ndarray = _GAINS_NONE
