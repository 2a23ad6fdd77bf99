"""Closed-loop simulation: one episode of a plant under a controller, through the compiled engine."""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from typing import Any, NamedTuple

import numpy as np

from pidlab.core import engine
from pidlab.core.controllers import Controller, Gains
from pidlab.core.engine import EpisodeStatus
from pidlab.core.engine.display import display_samples, frame_block, single_precision
from pidlab.core.errors import ParameterError
from pidlab.core.plants.base import Plant
from pidlab.core.scenario import Scenario

_REASONS = {
    EpisodeStatus.NON_FINITE: "a value became infinite or NaN",
    EpisodeStatus.OUTPUT_LIMIT: "an output exceeded {limit:g} {unit}",
    EpisodeStatus.INPUT_LIMIT: "an input exceeded {limit:g} {unit}",
    EpisodeStatus.COST_LIMIT: "the episode cost exceeded {cost_limit:.3g}",
}

#: ``simulate(integral_start=...)``: e_I sums from control start (default) or from t₀.
INTEGRAL_STARTS = ("control_start", "t0")
#: ``simulate(derivative=...)``: e_d differentiates the error (default, the paper) or −y.
DERIVATIVES = ("error", "measurement")


#: Controller types whose state feedback regulates towards the steady state holding r.
STATE_FEEDBACK = ("lqr", "lqi")


@dataclass(frozen=True)
class LearningLaw:
    """What the learner needs inside the loop: Ĵ, the diagonal weights and η.

    Attributes
    ----------
    jacobian : (q, p) array, the estimated Jacobian Ĵ
    W_P, W_I, W_D : (q,) arrays, diagonals of the weight matrices (eqs. 23-25)
    eta : float, learning rate η
    taps : None for the paper's one-step law (eqs. 27, 29, 31 on ``jacobian``), or
        ``(lags, matrices)``: (m,) ints ≥ 1 and (m, q, p), the delayed-regressor law
        ΔK = η Σ_t matrices[t]ᵀ W e(t_n) ξᵀ(t_{n−lags[t]}) (docs/paper.md §3;
        :func:`pidlab.core.learning.horizon_taps`, :func:`~pidlab.core.learning.impulse_taps`)
    """

    jacobian: np.ndarray
    W_P: np.ndarray
    W_I: np.ndarray
    W_D: np.ndarray
    eta: float
    taps: tuple[np.ndarray, np.ndarray] | None = None


class FrameBlock(NamedTuple):
    """:meth:`Trajectory.to_dict` at display resolution and :meth:`Trajectory.gains_at`, as
    the bytes of their arrays, one after another (:meth:`Trajectory.frame_block`)."""

    data: np.ndarray  #: uint8: t (m,) float64; y (m, q), u (m, p), then gains float32
    m: int
    q: int
    p: int
    gains: bool  #: K_P, K_I, K_D (m, p, q) follow the inputs


_NO_GAINS = np.zeros((3, 0, 0))


@dataclass
class Trajectory:
    """One episode's result.

    Attributes
    ----------
    t : (N,) array; y : (N, q) measured outputs; u : (N, p) applied inputs (disturbance
    included); w : (N, p) disturbance; N is cut short when the loop blew up.
    """

    t: np.ndarray
    y: np.ndarray
    u: np.ndarray
    w: np.ndarray
    ref: np.ndarray
    cost: float
    diverged: bool
    reason: str
    k_on: int
    u0: np.ndarray
    #: The PID gains at the end of the episode (the learned ones when learning).
    gains: Gains | None = None
    #: (3, m, p, q): K_P, K_I, K_D at the samples ``decimation(N, sample_points)`` keeps
    #: (the display samples of :meth:`to_dict`), each after that sample's learning update;
    #: None when not asked for (:meth:`Episode.run`'s ``gain_points``).
    sample_gains: np.ndarray | None = None
    sample_points: int | None = None

    def gains_at(self, max_points: int) -> dict[str, np.ndarray] | None:
        """``{"Kp", "Ki", "Kd"}``, each (m, p, q): the gains at the samples
        ``to_dict(max_points)`` keeps, single precision like them (double where a gain is
        beyond single precision's range); None unless the episode recorded exactly those
        samples (it ran to its end, with ``gain_points`` = ``max_points``)."""
        g = self.sample_gains
        if g is None or self.sample_points != max_points or self.diverged:
            return None
        if g.shape[1] != kept_samples(self.t.shape[0], max_points).shape[0]:
            return None
        single, finite = single_precision(g)
        out = single if finite else g
        return {"Kp": out[0], "Ki": out[1], "Kd": out[2]}

    def frame_block(self, max_points: int) -> FrameBlock | None:
        """The arrays of ``to_dict(max_points)`` and ``gains_at(max_points)`` as one block of
        bytes, made by one compiled loop (``engine.display.frame_block``); ``None`` when that
        loop does not apply (signals not the engine's writable float64 ones) or its arrays
        are not all finite in single precision: ask those two methods then."""
        signals = (self.t, self.y, self.u)
        if not all(a.dtype == np.float64 and a.flags.writeable for a in signals):
            return None
        n = self.t.shape[0]
        idx = display_index(n, max_points)
        g = self.sample_gains
        with_gains = (g is not None and self.sample_points == max_points and not self.diverged
                      and g.shape[1] == idx.shape[0])
        gains = (np.ascontiguousarray(g).reshape(3, idx.shape[0], -1)
                 if g is not None and with_gains else _NO_GAINS)
        data, finite, single = frame_block(np.ascontiguousarray(self.t),
                                           np.ascontiguousarray(self.y),
                                           np.ascontiguousarray(self.u), idx, gains, with_gains)
        if not (finite and single):
            return None
        return FrameBlock(data, idx.shape[0], self.y.shape[1], self.u.shape[1], with_gains)

    def to_dict(self, max_points: int | None = None) -> dict[str, Any]:
        """``{"t", "y", "u"}``: full resolution, or for display (``max_points`` given)
        decimated to at most that many samples and in single precision, which is plenty
        for a plot and halves what a WebSocket frame carries."""
        if max_points is None:
            return {"t": self.t, "y": self.y, "u": self.u}
        idx = display_index(self.t.shape[0], max_points)
        signals = (self.t, self.y, self.u)
        if not all(a.dtype == np.float64 and a.flags.writeable for a in signals):
            # not the engine's (writable float64): numpy, rather than another compiled type
            return {"t": self.t[idx], "y": self.y[idx].astype(np.float32),
                    "u": self.u[idx].astype(np.float32)}
        t, y, u = display_samples(np.ascontiguousarray(self.t), np.ascontiguousarray(self.y),
                                  np.ascontiguousarray(self.u), idx)  # C order: one type
        return {"t": t, "y": y, "u": u}


@lru_cache(maxsize=64)
def decimation(n: int, max_points: int) -> np.ndarray | slice:
    """Indices keeping at most ``max_points`` of ``n`` samples, first and last included."""
    if n <= max_points:
        return slice(None)
    return np.unique(np.linspace(0, n - 1, max_points).round().astype(int))


@lru_cache(maxsize=64)
def display_index(n: int, max_points: int) -> np.ndarray:
    """:func:`kept_samples`, made once per (n, max_points) and read-only (it is shared).

    A copy: :func:`kept_samples` may hand out :func:`decimation`'s own cached array, which
    the engine is given as ``Record.keep``, and a read-only ``keep`` is another argument
    type to numba, so every episode went through its dispatcher again (and a second copy
    of the loop was compiled): the loop took 55 % longer.
    """
    kept = kept_samples(n, max_points).copy()
    kept.flags.writeable = False
    return kept


def kept_samples(n: int, max_points: int) -> np.ndarray:
    """The sample indices :func:`decimation` keeps, as an int64 array (the engine's ``keep``)."""
    idx = decimation(n, max_points)
    kept = np.arange(n) if isinstance(idx, slice) else idx
    return np.ascontiguousarray(kept, dtype=np.int64)


def lqr_target(plant: Plant, scenario: Scenario) -> tuple[np.ndarray, np.ndarray]:
    """Steady state (x*, u*) at which the plant holds the reference, from its (linearised) model.

    Solves Φ x* + Γ u* = x*, H x* = d around the operating point of ``u0`` in the least-
    squares sense, so an LQR regulates towards the reference instead of towards rest.
    """
    u0 = scenario.u0
    x_op = plant.steady_state(u0)
    phi, gamma = plant.discrete_model(u0)
    h = plant.kernel_model().H
    n, p = gamma.shape
    q = h.shape[0]
    lhs = np.block([[phi - np.eye(n), gamma], [h, np.zeros((q, p))]])
    rhs = np.concatenate([np.zeros(n), scenario.reference - h @ x_op])
    sol, *_ = np.linalg.lstsq(lhs, rhs, rcond=None)
    return x_op + sol[:n], u0 + sol[n:]


def simulate(
    plant: Plant,
    scenario: Scenario,
    controller: Controller,
    law: LearningLaw | None = None,
    gains: Gains | None = None,
    learn: bool = False,
    cost_limit: float = np.inf,
    *,
    integral_start: str | None = None,
    derivative: str | None = None,
) -> Trajectory:
    """Run one episode.

    Parameters
    ----------
    law : LearningLaw, optional
        Its weights define the episode cost (zero without it); with ``learn`` its Ĵ and
        η also drive the learning law.
    gains : Gains, optional
        PID gains to start from (default: the controller's); never modified. With
        ``learn`` the engine updates a working copy at every sample once control is on
        (eqs. 27, 29, 31); the result's ``gains`` are the gains the episode ended with,
        which the caller carries over to the next episode.
    cost_limit : float
        The episode is cut as diverged once its cost exceeds this.
    integral_start : ``"control_start"`` or ``"t0"``
        Where e_I starts summing: at control start (pidlab's default) or at the first
        sample t₀, as the paper writes e_I = Σ_{k≤n} e(t_k) Δt (the integral then already
        holds the open-loop error when control starts).
    derivative : ``"error"`` or ``"measurement"``
        e_d as the backward difference of the error (the paper) or of −y (no derivative
        kick when the reference steps); the chosen e_d enters the law, the cost (eq. 25)
        and the learning law (eq. 31).

        Either left out (None): the controller's own (a ``pid`` spec may name them), else
        the defaults ``"control_start"`` and ``"error"``.
    """
    episode = Episode(plant, scenario, controller, law, integral_start=integral_start,
                      derivative=derivative)
    return episode.run(gains, learn=learn, cost_limit=cost_limit)


class Episode:
    """One scenario under one controller, set up once for the engine and run many times.

    A learning session repeats the same episode with new gains: the plant's arrays, the
    signals and the fixed part of the control law are built here once, and :meth:`run`
    only hands the engine the gains. The keyword options are those of :func:`simulate`.
    """

    def __init__(self, plant: Plant, scenario: Scenario, controller: Controller,
                 law: LearningLaw | None = None, *, integral_start: str | None = None,
                 derivative: str | None = None) -> None:
        integral_start = integral_start or getattr(controller, "integral_start", "control_start")
        derivative = derivative or getattr(controller, "derivative", "error")
        if integral_start not in INTEGRAL_STARTS:
            raise ParameterError(f"integral_start must be one of {', '.join(INTEGRAL_STARTS)}",
                                 ("integral_start",))
        if derivative not in DERIVATIVES:
            raise ParameterError(f"derivative must be one of {', '.join(DERIVATIVES)}",
                                 ("derivative",))
        self.plant, self.scenario, self.controller = plant, scenario, controller
        self._law_spec, self._integral_start, self._derivative = law, integral_start, derivative
        km = plant.kernel_model()
        self._ref, self._dist, noise = scenario.signals()
        p, q, n = plant.n_inputs, plant.n_outputs, plant.n_states
        if controller.type in STATE_FEEDBACK:
            x_target, u_base = lqr_target(plant, scenario)
        else:
            x_target, u_base = np.zeros(n), scenario.u0
        sat = controller.saturation
        self._learning: engine.Learning | engine.DelayedLearning
        if law is not None:
            self._learning = engine.Learning(_c(law.jacobian.T), _c(law.W_P), _c(law.W_I),
                                             _c(law.W_D), float(law.eta), False)
            if law.taps is not None:
                lags, mats = law.taps
                self._learning = engine.DelayedLearning(
                    *self._learning, np.ascontiguousarray(lags, dtype=np.int64),
                    _c(np.transpose(mats, (0, 2, 1))))
        else:
            self._learning = engine.Learning(np.zeros((p, q)), np.zeros(q), np.zeros(q),
                                             np.zeros(q), 0.0, False)
        self._plant = engine.PlantArrays(
            km.dynamics, _c(km.H),
            _c(km.u_lo) if km.u_lo is not None else np.full(p, -np.inf),
            _c(km.u_hi) if km.u_hi is not None else np.full(p, np.inf),
            float(plant.dt),
        )
        self._signals = engine.Signals(_c(scenario.x0), _c(scenario.u0), _c(self._ref),
                                       _c(self._dist), _c(noise), int(scenario.k_on))
        self._law = engine.ControlLaw(
            _c(controller.K), _c(x_target), _c(u_base),
            _c(sat.u_min) if sat is not None else np.zeros(p),
            _c(sat.u_max) if sat is not None else np.zeros(p),
            sat is not None, sat.anti_windup if sat is not None else False,
        )
        self._conventions = engine.Conventions(
            integral_from_t0=integral_start == "t0",
            derivative_on_measurement=derivative == "measurement",
        )
        self._times = scenario.times()
        self._loop = engine.EpisodeLoop(type(km.dynamics), self._conventions,
                                        isinstance(self._learning, engine.DelayedLearning))

    def run(self, gains: Gains | None = None, learn: bool = False,
            cost_limit: float = np.inf, gain_points: int | None = None) -> Trajectory:
        """One episode from ``gains`` (default: the controller's); see :func:`simulate`.

        ``gain_points``: also keep the gains at the samples a display of at most that many
        points keeps (:attr:`Trajectory.sample_gains`); the engine copies them at those
        samples only, so a long episode records no more than ``gain_points`` of them.

        A controller with a loop of its own (``simulate``, e.g. the LQG's observer) runs
        there, with the same scenario, cost weights, guard and conventions."""
        own = getattr(self.controller, "simulate", None)
        if own is not None:
            if learn or gains is not None:
                raise ParameterError(f"a {self.controller.type} controller has no PID gains to "
                                     "start from or learn", ("type",))
            return own(self.plant, self.scenario, self._law_spec, cost_limit=cost_limit,
                       integral_start=self._integral_start, derivative=self._derivative)
        g = self.controller.gains if gains is None else gains
        # the same argument types on every call (``engine.EpisodeLoop`` relies on it)
        learning = self._learning._replace(enabled=True) if learn else self._learning
        limit = self.plant.divergence_limit
        limits = engine.Limits(float(limit), float(min(cost_limit, 1e300)))
        working = engine.WorkingGains.copy_of(g.Kp, g.Ki, g.Kd)
        N = self._times.shape[0]
        p, q = self.plant.n_inputs, self.plant.n_outputs
        record = engine.Record(np.zeros((N, q)), np.zeros((N, p)))
        if gain_points is not None:
            keep = kept_samples(N, gain_points)
            record = record._replace(keep=keep, G=np.zeros((3, keep.shape[0], p * q)))
        status, k_end, cost = self._loop(self._plant, self._signals, self._law, learning, limits,
                                         working, record)
        reason = ""
        if status != EpisodeStatus.OK:
            reason = reason_text(self.plant, status, float(self._times[min(k_end, N - 1)]),
                                 cost_limit)
        scenario = self.scenario
        return Trajectory(
            t=self._times[:k_end], y=record.Y[:k_end], u=record.U[:k_end],
            w=self._dist[:k_end], ref=self._ref[:k_end],
            cost=cost if np.isfinite(cost) else float("nan"),
            diverged=status != EpisodeStatus.OK, reason=reason, k_on=scenario.k_on,
            u0=scenario.u0, gains=Gains(working.Kp, working.Ki, working.Kd),
            sample_gains=(record.G.reshape(3, -1, p, q) if gain_points is not None
                          else None),
            sample_points=gain_points,
        )


def time_unit(plant: Plant) -> str:
    """The plant's time unit ("s" unless the plant says otherwise, e.g. "min")."""
    unit = getattr(plant, "time_unit", "s")
    return unit if isinstance(unit, str) and unit else "s"


def reason_text(plant: Plant, status: int, at: float, cost_limit: float) -> str:
    """Why an episode was cut, in words, with the time in the plant's unit."""
    what = _REASONS[EpisodeStatus(status)].format(
        limit=plant.divergence_limit, unit=_unit_hint(plant, status), cost_limit=cost_limit)
    return f"{what} at t = {at:.2f} {time_unit(plant)}"


def _c(a: np.ndarray) -> np.ndarray:
    """A C-contiguous float64 array (no copy when it already is): one compiled signature."""
    return np.ascontiguousarray(a, dtype=float)


def _unit_hint(plant: Plant, status: int) -> str:
    signals = plant.outputs if status == EpisodeStatus.OUTPUT_LIMIT else plant.inputs
    units = sorted({s.unit for s in signals if s.unit})
    return "/".join(units) if units else "units"
