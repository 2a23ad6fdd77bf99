"""One episode, sample by sample: the engine's loop over the equations of ``equations.py``.

At every sample t_k the loop measures, forms the errors, adds the stage cost and learns
(once control is on), applies the control law and the actuator, and steps the plant:

    measure → e, e_I, e_d → cost (eqs. 23-25) → learn (eqs. 27/29/31) → u (eq. 22) → x⁺

At the samples ``record.keep`` names (a session's display samples) the loop also copies
the gains it used to ``record.G``; that reads the gains only, so no number changes. The
samples run in segments that end at the kept ones, so the per-sample loop carries no
check for it (with nothing kept it is one segment, the loop as it was).

The cost and the learning law act from the sample after control start (they compare
t_{n+1} with t_n); e_I is held while the command or the actuator is clipped
(conditional integration). One loop is compiled per kind of plant dynamics
(``engine.dynamics``), cached on disk by numba.
"""

from __future__ import annotations

import hashlib
import math
import threading
from pathlib import Path
from typing import Any

import numpy as np
from numba import njit

from pidlab.core.engine import arguments as kinds
from pidlab.core.engine.arguments import Conventions, DelayedLearning, EpisodeStatus
from pidlab.core.engine.dynamics import advance, step_source
from pidlab.core.engine.equations import (
    actuate,
    control_law,
    error_difference,
    integral,
    keep_gains,
    learn,
    learn_delayed,
    measure,
    measurement_difference,
    remember,
    stage_cost,
    tracking_error,
)

_ENGINE_DIR = Path(__file__).resolve().parent


def _compile_loop(kind: type, source_key: int, conventions: Conventions, delayed: bool = False
                  ) -> Any:
    """The episode loop for one set of conventions, as a fresh numba dispatcher.

    ``delayed`` selects the delayed-regressor learning law (``learn_delayed`` with the ring
    of past regressors) instead of the paper's one-step ``learn``; it is a compile-time
    constant too, so the default loop is the one-step loop and nothing else.

    The conventions are compile-time constants of the loop (numba freezes closure
    values), so the default loop carries no branch for the options it does not use.
    numba invalidates a cached function only when its own file changes; this loop is
    compiled together with ``equations.py``, ``dynamics.py`` and a plant's dynamics
    module, so ``source_key``, a hash of all of them, is captured too (numba puts closure
    values in the disk-cache key): editing any of them recompiles, and an unchanged tree
    hits the cache.
    """
    integral_from_t0 = conventions.integral_from_t0
    derivative_on_measurement = conventions.derivative_on_measurement

    def run_episode(plant, signals, law, learning, limits, gains, record):  # pragma: no cover - compiled
        source_key  # noqa: B018 - referenced so that numba's cache key includes it
        N, q = signals.ref.shape
        n = signals.x0.shape[0]
        p = signals.u0.shape[0]
        dt = plant.dt
        k_on = signals.k_on
        k_first = 0 if integral_from_t0 else k_on  # e_I's first sample
        x = signals.x0.copy()
        x_next = np.empty(n)
        y = np.empty(q)
        y_prev = np.zeros(q)
        e = np.empty(q)
        e_prev = np.zeros(q)
        eI = np.zeros(q)
        eI_prev = np.zeros(q)
        ed = np.zeros(q)
        ed_prev = np.zeros(q)
        u = np.empty(p)
        step = np.empty((3, p))
        if delayed:  # a compile-time constant: the one-step loop has none of these lines
            lag_max = 1
            for t in range(learning.lags.shape[0]):
                lag_max = max(lag_max, learning.lags[t])
            ring = np.zeros((lag_max, 3, q))
        cost = 0.0
        # the arrays the equations read, unpacked once
        H, noise, ref, dist, Y, U = plant.H, signals.noise, signals.ref, signals.dist, record.Y, record.U
        keep, G = record.keep, record.G
        n_keep = keep.shape[0]
        # flat views of the working gains, for a cheap copy at the kept samples
        Kp_flat, Ki_flat, Kd_flat = (gains.Kp.reshape(p * q), gains.Ki.reshape(p * q),
                                     gains.Kd.reshape(p * q))
        u_lo, u_hi, u0 = plant.u_lo, plant.u_hi, signals.u0
        W_P, W_I, W_D = learning.W_P, learning.W_I, learning.W_D
        div, cost_limit = limits.divergence, limits.cost
        # The samples run in segments, each ending at a kept sample, whose gains are then
        # copied: the sample loop itself is the same with or without recording.
        start = 0
        for j in range(n_keep + 1):
            stop = keep[j] + 1 if j < n_keep else N
            for k in range(start, stop):
                status = measure(H, x, noise, k, div, y)
                if status != EpisodeStatus.OK:
                    return status, k, cost
                for i in range(q):
                    Y[k, i] = y[i]
                tracking_error(ref, k, y, e)
                if k == 0:  # no earlier sample: the first difference is zero
                    for i in range(q):
                        e_prev[i] = e[i]
                        if derivative_on_measurement:
                            y_prev[i] = y[i]
                if k >= k_first:
                    integral(e, eI_prev, dt, k == k_first, eI)
                hold = False
                if k >= k_on:
                    if derivative_on_measurement:
                        measurement_difference(y, y_prev, dt, ed)
                    else:
                        error_difference(e, e_prev, dt, ed)
                    if k > k_on:
                        cost += stage_cost(e, eI, ed, W_P, W_I, W_D)
                        if not math.isfinite(cost):
                            return EpisodeStatus.NON_FINITE, k, cost
                        if cost > cost_limit:
                            return EpisodeStatus.COST_LIMIT, k, cost
                        if learning.enabled:
                            if delayed:
                                learn_delayed(gains, learning, e, eI, ed, ring, k, k_on, step)
                            else:
                                learn(gains, learning, e, eI, ed, e_prev, eI_prev, ed_prev, step)
                    clipped = control_law(law, gains, e, eI, ed, x, u)
                    hold = clipped and law.anti_windup
                else:
                    for a in range(p):
                        u[a] = u0[a]
                status, at_range = actuate(u, dist, k, u_lo, u_hi, div, U)
                if status != EpisodeStatus.OK:
                    return status, k, cost
                if at_range and k >= k_on:
                    hold = True  # the actuator saturated: no windup either
                if hold:  # conditional integration: hold e_I while the input is clipped
                    for i in range(q):
                        eI[i] = 0.0 if k == k_first else eI_prev[i]
                if delayed:  # noqa: SIM102 - alone, so numba prunes it (and ring) from the one-step loop
                    if k >= k_on:
                        remember(ring, k, e, eI, ed)
                advance(plant.dynamics, x, u, dt, x_next)
                for i in range(n):
                    x[i] = x_next[i]
                for i in range(q):
                    if derivative_on_measurement:
                        y_prev[i] = y[i]
                    e_prev[i] = e[i]
                    eI_prev[i] = eI[i]
                    ed_prev[i] = ed[i]
            if j < n_keep:
                keep_gains(Kp_flat, Ki_flat, Kd_flat, G, j)
            start = stop
        return EpisodeStatus.OK, N, cost

    # One cache index per kind of dynamics: an index holds the signatures of every entry,
    # so a kind defined in a module another process cannot import must not share one.
    tag = "".join(ch if ch.isalnum() else "_" for ch in f"{kind.__module__}_{kind.__qualname__}")
    run_episode.__qualname__ = f"run_episode_for_{tag}{'_delayed' if delayed else ''}"
    return njit(cache=True, nogil=True)(run_episode)


def _source_key(kind: type) -> int:
    """Hash of every file compiled into the loop for dynamics ``kind``."""
    digest = hashlib.sha256()
    for path in sorted(_ENGINE_DIR.glob("*.py")) + [Path(step_source(kind))]:
        digest.update(path.name.encode())
        digest.update(path.read_bytes())
    return int(digest.hexdigest()[:15], 16)


_LOOPS: dict[tuple[type, Conventions, bool], Any] = {}
_LOOPS_LOCK = threading.Lock()


_DEFAULT = Conventions()


def compiled_loop(kind: type, conventions: Conventions = _DEFAULT, delayed: bool = False) -> Any:
    """The numba dispatcher of the loop for dynamics class ``kind`` (made once per process;
    numba compiles it on its first call, or loads it from the disk cache)."""
    key = (kind, conventions, delayed)
    loop = _LOOPS.get(key)
    if loop is None:
        with _LOOPS_LOCK:
            loop = _LOOPS.get(key)
            if loop is None:
                loop = _LOOPS[key] = _compile_loop(kind, _source_key(kind), conventions, delayed)
    return loop


def run_episode(
    plant: kinds.PlantArrays,
    signals: kinds.Signals,
    law: kinds.ControlLaw,
    learning: kinds.Learning | DelayedLearning,
    conventions: Conventions,
    limits: kinds.Limits,
    gains: kinds.WorkingGains,
    record: kinds.Record,
) -> tuple[EpisodeStatus, int, float]:
    """Run one episode; with ``learning.enabled`` update ``gains`` in place (eqs. 27-31, or
    the delayed-regressor law when ``learning`` is a :class:`DelayedLearning`).

    Fills ``record.Y``/``record.U`` with the measured outputs and applied inputs (the input
    includes the disturbance and is clipped to the actuator's range) and returns
    ``(status, k_end, cost)``: ``k_end`` valid rows (N when OK) and the episode cost
    Σ (C_P + C_I + C_D) over the control window (eqs. 23-25, at every t_{n+1} once control
    is on).
    """
    delayed = isinstance(learning, DelayedLearning)
    loop = compiled_loop(type(plant.dynamics), conventions, delayed)
    status, k_end, cost = loop(plant, signals, law, learning, limits, gains, record)
    return EpisodeStatus(status), int(k_end), float(cost)


class EpisodeLoop:
    """:func:`run_episode` for the episodes of one ``Episode``, without numba's per-call typing.

    numba's dispatcher types every argument on every call; for these named tuples of arrays
    that takes about 25 µs, a tenth of a paper-wave episode, paid 52 times per session and
    per sweep point. The first call here goes through the dispatcher; once it holds exactly
    one compiled version (the one it chose for these arguments), later calls go straight
    to that version's entry point. That is only sound for arguments typed exactly as the
    first call's were, which holds for ``Episode.run``: its plant, signals, law and
    conventions are the same objects every time, and it builds the limits, the working
    gains and the record the same way (float64 C arrays, Python floats and bools).
    """

    def __init__(self, kind: type, conventions: Conventions, delayed: bool) -> None:
        self._dispatcher = compiled_loop(kind, conventions, delayed)
        self._compiled: Any = None

    def __call__(self, plant: kinds.PlantArrays, signals: kinds.Signals, law: kinds.ControlLaw,
                 learning: kinds.Learning | DelayedLearning, limits: kinds.Limits,
                 gains: kinds.WorkingGains, record: kinds.Record
                 ) -> tuple[EpisodeStatus, int, float]:
        args = (plant, signals, law, learning, limits, gains, record)
        if self._compiled is not None:
            status, k_end, cost = self._compiled(*args)
        else:
            status, k_end, cost = self._dispatcher(*args)
            versions = list(self._dispatcher.overloads.values())
            if len(versions) == 1:
                self._compiled = versions[0].entry_point
        return EpisodeStatus(status), int(k_end), float(cost)


@njit(cache=True)
def all_finite(Kp: np.ndarray, Ki: np.ndarray, Kd: np.ndarray) -> bool:  # pragma: no cover
    """Whether every entry of the three gain matrices is finite (numpy's ``isfinite(..).all()``
    three times costs 13 µs, about 5 % of a paper-wave episode).

    It keeps the interpreter lock: it needs it for well under a microsecond, and a worker
    that lets go of it must wait to take it back from whichever thread took it meanwhile
    (see ``engine/display.py``)."""
    for m in (Kp, Ki, Kd):
        for v in m.flat:
            if not math.isfinite(v):
                return False
    return True
