"""Closed-loop simulation: one episode of a plant under a controller, through the compiled engine."""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from typing import Any

import numpy as np

from pidlab.core import _kernel
from pidlab.core.controllers import Controller, Gains
from pidlab.core.plants.base import Plant
from pidlab.core.scenario import Scenario

_REASONS = {
    _kernel.NON_FINITE: "a value became infinite or NaN",
    _kernel.OUTPUT_LIMIT: "an output exceeded {limit:g} {unit}",
    _kernel.INPUT_LIMIT: "an input exceeded {limit:g} {unit}",
    _kernel.COST_LIMIT: "the episode cost exceeded {cost_limit:.3g}",
}


@dataclass(frozen=True)
class LearningLaw:
    """What the learner needs inside the loop: Ĵ, the diagonal weights and η.

    Attributes
    ----------
    jacobian : (q, p) array, the estimated Jacobian Ĵ
    W_P, W_I, W_D : (q,) arrays, diagonals of the weight matrices (eqs. 23-25)
    eta : float, learning rate η
    """

    jacobian: np.ndarray
    W_P: np.ndarray
    W_I: np.ndarray
    W_D: np.ndarray
    eta: float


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

    def to_dict(self, max_points: int | None = None) -> dict[str, Any]:
        """``{"t", "y", "u"}``: full resolution, or for display (``max_points`` given)
        decimated to at most that many samples and in single precision, which is plenty
        for a plot and halves what a WebSocket frame carries."""
        if max_points is None:
            return {"t": self.t, "y": self.y, "u": self.u}
        idx = decimation(self.t.shape[0], max_points)
        return {"t": self.t[idx], "y": self.y[idx].astype(np.float32),
                "u": self.u[idx].astype(np.float32)}


@lru_cache(maxsize=64)
def decimation(n: int, max_points: int) -> np.ndarray | slice:
    """Indices keeping at most ``max_points`` of ``n`` samples, first and last included."""
    if n <= max_points:
        return slice(None)
    return np.unique(np.linspace(0, n - 1, max_points).round().astype(int))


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
) -> Trajectory:
    """Run one episode.

    Parameters
    ----------
    law : LearningLaw, optional
        Its weights define the episode cost (zero without it); with ``learn`` its Ĵ and
        η also drive the learning law.
    gains : Gains, optional
        PID gains to start from (default: the controller's). With ``learn`` they are
        updated in place at every sample once control is on (eqs. 27, 29, 31), so the
        caller carries them over to the next episode.
    cost_limit : float
        The episode is cut as diverged once its cost exceeds this.
    """
    km = plant.kernel_model()
    ref, dist, noise = scenario.signals()
    N = ref.shape[0]
    p, q, n = plant.n_inputs, plant.n_outputs, plant.n_states
    g = controller.gains if gains is None else gains
    if controller.type == "lqr":
        x_target, u_base = lqr_target(plant, scenario)
    else:
        x_target, u_base = np.zeros(n), scenario.u0
    sat = controller.saturation
    u_min = sat.u_min if sat is not None else np.zeros(p)
    u_max = sat.u_max if sat is not None else np.zeros(p)
    if law is not None:
        jt = np.ascontiguousarray(law.jacobian.T)
        wp, wi, wd, eta = law.W_P, law.W_I, law.W_D, law.eta
    else:
        jt, wp, wi, wd, eta = np.zeros((p, q)), np.zeros(q), np.zeros(q), np.zeros(q), 0.0
    Y = np.zeros((N, q))
    U = np.zeros((N, p))
    limit = plant.divergence_limit
    u_lo = km.u_lo if km.u_lo is not None else np.full(p, -np.inf)
    u_hi = km.u_hi if km.u_hi is not None else np.full(p, np.inf)
    status, k_end, cost = _kernel.run_episode(
        km.kind, km.Phi, km.Gamma, km.H, km.params, u_lo, u_hi, plant.dt,
        scenario.x0, scenario.u0, u_base, x_target, ref, dist, noise, scenario.k_on,
        g.Kp, g.Ki, g.Kd, controller.K, u_min, u_max, sat is not None,
        sat.anti_windup if sat is not None else False,
        learn and law is not None, jt, wp, wi, wd, float(eta),
        float(limit), float(min(cost_limit, 1e300)),
        Y, U,
    )
    t = scenario.times()[:k_end]
    reason = ""
    if status != _kernel.OK:
        at = scenario.times()[min(k_end, N - 1)]
        what = _REASONS[status].format(limit=limit, unit=_unit_hint(plant, status),
                                       cost_limit=cost_limit)
        reason = f"{what} at t = {at:.2f} s"
    return Trajectory(
        t=t, y=Y[:k_end], u=U[:k_end], w=dist[:k_end], ref=ref[:k_end],
        cost=float(cost) if np.isfinite(cost) else float("nan"),
        diverged=status != _kernel.OK, reason=reason, k_on=scenario.k_on, u0=scenario.u0,
    )


def _unit_hint(plant: Plant, status: int) -> str:
    signals = plant.outputs if status == _kernel.OUTPUT_LIMIT else plant.inputs
    units = sorted({s.unit for s in signals if s.unit})
    return "/".join(units) if units else "units"
