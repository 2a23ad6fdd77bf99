"""Episode-by-episode learning of matrix PID gains, with a divergence guard and eq. 21.

The gain updates themselves (eqs. 27, 29, 31, applied at every sample) run inside the
compiled engine, in ``pidlab.core.engine.equations.learn``; this module repeats the
episode (the paper's "iterations"), carries the learned gains from one episode to the
next, keeps the best ones, and decides when to stop.
"""

from __future__ import annotations

import threading
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

import numpy as np

from pidlab.core import engine
from pidlab.core.controllers import Controller, Gains
from pidlab.core.errors import ParameterError
from pidlab.core.plants.base import Plant
from pidlab.core.scenario import Scenario
from pidlab.core.simulate import Episode, LearningLaw, Trajectory
from pidlab.core.status import SessionStatus

#: What eq. 21 is, and what it does not promise (shown beside ρ and η_max).
EQ21_LABEL = ("eq. 21 is the paper's condition for correcting the output with unit weights "
              "(ρ(I − η J Ĵᵀ) < 1); it ignores W and the size of the signals, so it neither "
              "guarantees nor rules out convergence of the gain learning; the measured "
              "boundary does.")
#: An episode whose cost exceeds this multiple of the first episode's cost has diverged.
COST_BLOWUP = 1e4
FRAME_POINTS = 300
#: The key of a stored episode frame holding the gains at its samples (the last key; the
#: stream sends them in the ``step`` frames and cuts them off the ``episode`` frame).
SAMPLE_GAINS = "sample_gains"
#: Episodes whose gains are kept at their frame's samples (when a learner keeps any): the
#: first ones, which the Lab's pace shows step by step; later episodes bring their gains
#: once, in the episode frame. A bound on what a session keeps in memory and stores: the
#: gains are 12 numbers a sample on a 2 × 2 plant against the frame's 5, and at a class's
#: size (bench/lab_load.py, 100 sessions) keeping them for all 52 episodes took the
#: server's peak memory from idle + 168 MiB to idle + 368 MiB, over the goal of 300.
SAMPLE_GAIN_EPISODES = 10


@dataclass(frozen=True)
class StopRule:
    """Stop once the cost is flat: |Δcost| / cost < ``tolerance`` for ``patience`` episodes."""

    max_episodes: int = 52
    tolerance: float = 1e-3
    patience: int = 3


@dataclass
class EpisodeRecord:
    """One finished episode: its index (from 1), cost, the gains it ended with, its run."""

    index: int
    cost: float
    gains: Gains
    trajectory: Trajectory

    def to_dict(self) -> dict[str, Any]:
        return {"index": self.index, "cost": self.cost, "gains": self.gains.to_dict()}

    def to_frame(self, max_points: int = FRAME_POINTS) -> dict[str, Any]:
        """The WebSocket ``episode`` frame (trajectory decimated) as stored: when the
        episode recorded them, its last key :data:`SAMPLE_GAINS` holds the gains at the
        frame's samples (``{"Kp", "Ki", "Kd"}``, each (m, p, q)), for the step frames."""
        frame = {"type": "episode", **self.to_dict(), **self.trajectory.to_dict(max_points)}
        at = self.trajectory.gains_at(max_points)
        if at is not None:
            frame[SAMPLE_GAINS] = at
        return frame


def convergence(jacobian_true: np.ndarray, jacobian_est: np.ndarray, eta: float) -> dict[str, Any]:
    """Eq. 21: spectral radius of I − η J Ĵᵀ and the largest η that keeps it below 1.

    Parameters
    ----------
    jacobian_true : (q, p) array, J (the plant's exact one, or Ĵ when none is known)
    jacobian_est : (q, p) array, Ĵ used by the learner
    eta : float, learning rate η

    Returns
    -------
    dict
        ``spectral_radius``; ``eta_max`` = min over eigenvalues μ of J Ĵᵀ of 2 Re μ / |μ|²
        (0 when some μ has Re μ ≤ 0: no η converges); ``eigenvalues`` of J Ĵᵀ as
        ``[re, im]`` pairs; ``verdict`` in plain words.
    """
    with np.errstate(all="ignore"):
        m = jacobian_true @ jacobian_est.T
        mu = np.linalg.eigvals(m) if np.isfinite(m).all() else np.array([np.inf])
        rho = float(np.max(np.abs(1.0 - eta * mu)))
        scale = float(np.max(np.abs(mu))) if mu.size else 0.0
        tiny = np.abs(mu) <= 1e-12 * max(scale, 1e-300)
        live = mu[~tiny]
        if live.size == 0 or np.any(live.real <= 0):
            eta_max = 0.0
        else:
            eta_max = float(np.min(2.0 * live.real / np.abs(live) ** 2))
    if not (np.isfinite(mu).all() and np.isfinite(rho) and np.isfinite(eta_max)):
        raise ParameterError(
            "the Jacobian or η is so extreme that I − η J Ĵᵀ cannot be computed in floating "
            "point; check the Jacobian's units and η",
            ("jacobian",),
        )
    rho_text = f"1 − {1 - rho:.3g}" if 0.999 < rho < 1 else f"{rho:.4g}"
    if eta_max == 0.0 and live.size and np.any(live.real <= 0):
        verdict = ("J Ĵᵀ has an eigenvalue with a non-positive real part: the estimated Jacobian "
                   "points the wrong way for some output direction, and no learning rate "
                   "converges in eq. 21. Check the signs of Ĵ.")
    elif np.any(tiny):
        verdict = (f"ρ = {rho_text}: J Ĵᵀ is singular (fewer effective inputs than outputs, or a "
                   "degenerate Ĵ), so some output direction cannot be corrected.")
    elif rho < 1:
        verdict = (f"ρ = {rho_text} < 1: the output correction of eq. 21 converges for η = {eta:g} "
                   f"(any 0 < η < {eta_max:.4g} satisfies it). This is not a promise about the "
                   "gain learning, which the weights W and the signals also scale: see the "
                   "measured boundary.")
        if rho > 0.999:
            verdict += (" ρ this close to 1 means each correction of eq. 15 alone removes only a "
                        "sliver of the error.")
    else:
        verdict = (f"ρ = {rho_text} ≥ 1: η = {eta:g} is outside eq. 21's range 0 < η < "
                   f"{eta_max:.4g} for the output correction. This does not by itself mean the "
                   "gain learning diverges: see the measured boundary.")
    return {
        "spectral_radius": rho,
        "eta_max": eta_max,
        "eta": eta,
        "eigenvalues": [[float(z.real), float(z.imag)] for z in mu],
        "verdict": verdict,
        "label": EQ21_LABEL,
    }


class Learner:
    """Repeats one scenario, learning the PID gains online, one :class:`EpisodeRecord` per step.

    Iterate it to run; :meth:`stop` (thread-safe) ends it before the next episode.
    Afterwards ``status`` is ``converged``, ``max_episodes``, ``stopped`` or ``diverged``
    and ``reason`` says why in plain words; :meth:`best_gains` are the gains that entered
    the lowest-cost episode (the ones that earned that cost).
    """

    def __init__(self, plant: Plant, scenario: Scenario, pid: Controller, law: LearningLaw,
                 rule: StopRule, *, integral_start: str = "control_start",
                 derivative: str = "error", gain_points: int | None = None) -> None:
        self.plant = plant
        #: keep each episode's gains at this many display samples (None: none kept)
        self.gain_points = gain_points
        #: the engine's conventions (see :func:`pidlab.core.simulate.simulate`)
        self.integral_start = integral_start
        self.derivative = derivative
        self._episode = Episode(plant, scenario, pid, law, integral_start=integral_start,
                                derivative=derivative)
        self.scenario = scenario
        self.pid = pid
        self.law = law
        self.rule = rule
        self.gains = pid.gains.copy()
        self.status = SessionStatus.RUNNING
        self.reason: str | None = None
        self.best_cost = float("inf")
        self.best_episode = 0
        self._best_gains = pid.gains.copy()
        self.best_trajectory: Trajectory | None = None
        #: (index, trajectory cut where the guard tripped) of the episode that diverged
        self.diverged: tuple[int, Trajectory] | None = None
        self._stop = threading.Event()

    def stop(self) -> None:
        self._stop.set()

    def best_gains(self) -> Gains:
        return self._best_gains

    def __iter__(self) -> Iterator[EpisodeRecord]:
        flat = 0
        first_cost: float | None = None
        previous: float | None = None
        for index in range(1, self.rule.max_episodes + 1):
            if self._stop.is_set():
                self._end(SessionStatus.STOPPED, f"stopped by the user after {index - 1} episodes")
                return
            entering = self.gains
            limit = COST_BLOWUP * first_cost if first_cost else np.inf
            traj = self._episode.run(entering, learn=True, cost_limit=limit,
                                     gain_points=(self.gain_points if index <= SAMPLE_GAIN_EPISODES
                                                  else None))
            learned = traj.gains if traj.gains is not None else entering
            gains_ok = engine.all_finite(learned.Kp, learned.Ki, learned.Kd)
            if traj.diverged or not gains_ok or not np.isfinite(traj.cost):
                what = traj.reason or "the gains became infinite"
                self.diverged = (index, traj)
                self._end(SessionStatus.DIVERGED, self._diverged_reason(index, what))
                return
            self.gains = learned
            if traj.cost < self.best_cost:
                self.best_cost, self.best_episode = traj.cost, index
                self._best_gains = entering
                self.best_trajectory = traj
            first_cost = first_cost if first_cost is not None else traj.cost
            yield EpisodeRecord(index, traj.cost, learned, traj)
            if previous is not None:
                change = abs(previous - traj.cost) / max(abs(previous), 1e-300)
                flat = flat + 1 if change < self.rule.tolerance else 0
                if flat >= self.rule.patience:
                    self._end(SessionStatus.CONVERGED, f"the episode cost stopped changing (less than "
                              f"{self.rule.tolerance:g} relative for {self.rule.patience} "
                              f"episodes) after {index} episodes")
                    return
            previous = traj.cost
        self._end(SessionStatus.MAX_EPISODES, f"reached the limit of {self.rule.max_episodes} episodes; the "
                  "cost was still changing")

    def _diverged_reason(self, index: int, what: str) -> str:
        if self.best_episode:
            kept = (f"kept the gains that entered episode {self.best_episode} "
                    f"(lowest cost {self.best_cost:.4g})")
        else:
            kept = "kept the initial gains"
        return (f"the loop went unstable in episode {index}: {what}; {kept}. "
                "Lower η or the weights, or use a smaller disturbance.")

    def _end(self, status: SessionStatus, reason: str) -> None:
        self.status = status
        self.reason = reason
