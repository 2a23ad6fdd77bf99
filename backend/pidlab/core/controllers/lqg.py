"""LQG: dlqr state feedback on a stationary Kalman estimate from the measured, noisy outputs.

The design is :func:`pidlab.core.baselines.lqg` (K from ``control.dlqr``, L from
``control.dlqe(Φ, Γ, H, Qn, Rn)``), on the plant's zero-order-hold model at its sample time
(a nonlinear plant's linearisation at the scenario's u0). In deviations from the operating
point (x_op = the steady state of u0, y_op = H x_op), at every sample t_k:

    y(t_k)   = H x(t_k) + v(t_k)                      the measurement the PID also sees
    u(t_k)   = u0 + N_u δr − K (x̂(t_k) − N_x δr)      δr = r − y_op, once control is on
    x̂(t_{k+1}) = Φ x̂ + Γ (sat(u) − u0) + L (y(t_k) − y_op − H x̂)

(python-control's predictor form; x̂(t₀) = 0, the filter knows the model, not the initial
state; (N_x r, N_u r) is the steady state holding r, as for the LQR). Before control start
u = u0 and the filter already runs. The filter is fed the command it sent (clipped to the
controller's u_min/u_max and the actuator's range), never the disturbance or the true state.

The engine's compiled loop has no observer, so the episode runs here, in a Python loop with
the plant's own compiled step, the same measurement noise, disturbance, actuator range,
guard and episode cost (eqs. 23–25 with the session's conventions) as the engine's.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Literal

import numpy as np
from pydantic import Field

from pidlab.contract.types import InputMatrix, OutputMatrix, SignalMatrix, StateMatrix
from pidlab.core.controllers.base import Controller, ControllerSpec, Gains, saturation
from pidlab.core.plants.base import Plant

if TYPE_CHECKING:
    from pidlab.core.loop import LinearLaw, SampledPlant
    from pidlab.core.scenario import Scenario
    from pidlab.core.simulate import LearningLaw, Trajectory

TYPE = "lqg"


class Spec(ControllerSpec):
    type: Literal["lqg"]
    Q: StateMatrix | None = Field(default=None, description="state weight of dlqr, states × states")
    R: SignalMatrix | None = Field(default=None, description="input weight of dlqr, inputs × inputs")
    Qn: SignalMatrix | None = Field(default=None, description="covariance of the disturbance at "
                                    "the plant input, inputs × inputs (default I)")
    Rn: SignalMatrix | None = Field(default=None, description="covariance of the measurement "
                                    "noise, outputs × outputs (default diag(noise_std²), 10⁻⁴ "
                                    "where the scenario has no noise)")
    K: OutputMatrix | None = Field(default=None, description="inputs × states; with L, used as "
                                   "given instead of the designs")
    L: InputMatrix | None = Field(default=None, description="Kalman gain, states × outputs")


@dataclass(frozen=True)
class Lqg(Controller):
    """An LQG: ``K`` is its state-feedback gain (on the estimate), ``law`` its design as a
    :class:`~pidlab.core.loop.LinearLaw` on ``model`` (the sampled plant it was designed on);
    ``spec`` is what it was built from (redesigned for a scenario by :meth:`for_scenario`)."""

    law: Any = None
    model: Any = None
    spec: Spec | None = None
    info: dict[str, Any] = field(default_factory=dict)

    def design(self) -> dict[str, Any]:
        return {k: self.info[k] for k in ("Q", "R", "Qn", "Rn", "K", "L")}

    @property
    def L(self) -> np.ndarray:  # noqa: N802 (the paper's symbol)
        return np.asarray(self.info["L"], dtype=float)

    def linear_law(self, sp: SampledPlant | None = None) -> LinearLaw:
        """The law as analysed (``core.loop``): c = x̂, designed on its own model."""
        return self.law

    def for_scenario(self, plant: Plant, scenario: Scenario) -> Lqg:
        """The design for this scenario: Rn defaults to its noise, a nonlinear plant is
        linearised at its u0 (unchanged when the spec fixes both, or K and L are given)."""
        assert self.spec is not None
        return _design(plant, self.spec, scenario.u0, scenario.noise_std)

    def simulate(self, plant: Plant, scenario: Scenario, law: LearningLaw | None, *,
                 cost_limit: float, integral_start: str, derivative: str) -> Trajectory:
        """One episode of the plant under this LQG (see the module's equations); a loop that
        overflows is cut by the guard (non-finite), as the engine cuts it."""
        with np.errstate(all="ignore"):
            return _episode(self, plant, scenario, law, cost_limit, integral_start, derivative)


def build(plant: Plant, spec: Spec) -> Lqg:
    """K and L designed at the plant's default operating point (no noise known yet: Rn
    defaults to 10⁻⁴ I); :meth:`Lqg.for_scenario` redesigns for a scenario's noise and u0."""
    return _design(plant, spec, None, None)


def _design(plant: Plant, spec: Spec, u0: np.ndarray | None,
            noise_std: np.ndarray | None) -> Lqg:
    from pidlab.core import baselines  # baselines reads this package: import it when used
    from pidlab.core.loop import sampled_plant

    sp = sampled_plant(plant, u0)
    law = baselines.lqg(plant, sp, spec.model_dump(exclude_none=True), noise_std)
    info = {k: law.design[k] for k in ("Q", "R", "Qn", "Rn", "K", "L", "estimator_poles",
                                       "method")}
    K = np.asarray(info["K"], dtype=float)
    return Lqg(TYPE, Gains.zeros(plant.n_inputs, plant.n_outputs), K, saturation(plant, spec),
               law, sp, spec, info)


def _episode(ctrl: Lqg, plant: Plant, scenario: Scenario, law: LearningLaw | None,
             cost_limit: float, integral_start: str, derivative: str) -> Trajectory:
    from pidlab.core.engine import EpisodeStatus
    from pidlab.core.engine.dynamics import advance
    from pidlab.core.loop import reference_feedforward
    from pidlab.core.simulate import Trajectory, reason_text

    sp = ctrl.model
    km = plant.kernel_model()
    H = np.asarray(km.H, dtype=float)
    n, p, q = plant.n_states, plant.n_inputs, plant.n_outputs
    ref, dist, noise = scenario.signals()
    t = scenario.times()
    N, dt, k_on = t.shape[0], float(plant.dt), scenario.k_on
    u0 = np.asarray(scenario.u0, dtype=float)
    x_op = np.asarray(plant.steady_state(u0), dtype=float)
    y_op = H @ x_op
    nx, nu = reference_feedforward(sp)
    K, L = ctrl.K, ctrl.L
    phi, gamma, h_model = sp.Phi, sp.Gamma, sp.H
    u_lo = np.full(p, -np.inf) if km.u_lo is None else np.asarray(km.u_lo, dtype=float)
    u_hi = np.full(p, np.inf) if km.u_hi is None else np.asarray(km.u_hi, dtype=float)
    sat = ctrl.saturation
    if law is not None:
        w_p, w_i, w_d = (np.asarray(w, dtype=float) for w in (law.W_P, law.W_I, law.W_D))
    else:
        w_p = w_i = w_d = np.zeros(q)
    limit = float(plant.divergence_limit)
    k_first = 0 if integral_start == "t0" else k_on
    on_measurement = derivative == "measurement"
    Y, U = np.zeros((N, q)), np.zeros((N, p))
    x = np.array(scenario.x0, dtype=float)
    x_next = np.empty(n)
    xh = np.zeros(n)
    e_prev, y_prev, ei_prev = np.zeros(q), np.zeros(q), np.zeros(q)
    ei, ed = np.zeros(q), np.zeros(q)
    cost = 0.0
    status, k_end = EpisodeStatus.OK, N
    for k in range(N):
        y = H @ x + noise[k]
        if not np.isfinite(y).all():
            status, k_end = EpisodeStatus.NON_FINITE, k
            break
        if np.any(np.abs(y) > limit):
            status, k_end = EpisodeStatus.OUTPUT_LIMIT, k
            break
        Y[k] = y
        e = ref[k] - y
        if k == 0:
            e_prev, y_prev = e.copy(), y.copy()
        if k >= k_first:
            ei = e * dt if k == k_first else ei_prev + e * dt
        hold = False
        if k >= k_on:
            ed = -(y - y_prev) / dt if on_measurement else (e - e_prev) / dt
            if k > k_on:
                cost += 0.5 * float(np.sum(w_p * e * e + w_i * ei * ei + w_d * ed * ed))
                if not math.isfinite(cost):
                    status, k_end = EpisodeStatus.NON_FINITE, k
                    break
                if cost > cost_limit:
                    status, k_end = EpisodeStatus.COST_LIMIT, k
                    break
            dr = ref[k] - y_op
            command = u0 + nu @ dr - K @ (xh - nx @ dr)
            if sat is not None:
                clipped_cmd = np.clip(command, sat.u_min, sat.u_max)
                hold = bool(np.any(clipped_cmd != command)) and sat.anti_windup
                command = clipped_cmd
        else:
            command = u0.copy()
        u = command + dist[k]
        if not np.isfinite(u).all():
            status, k_end = EpisodeStatus.NON_FINITE, k
            break
        if np.any(np.abs(u) > limit):
            status, k_end = EpisodeStatus.INPUT_LIMIT, k
            break
        applied = np.minimum(np.maximum(u, u_lo), u_hi)
        if k >= k_on and np.any(applied != u):
            hold = True
        U[k] = applied
        if hold:  # the cost's e_I is held as the engine holds it (conditional integration)
            ei = np.zeros(q) if k == k_first else ei_prev
        sent = np.minimum(np.maximum(command, u_lo), u_hi) - u0
        xh = phi @ xh + gamma @ sent + L @ (y - y_op - h_model @ xh)
        advance(km.dynamics, x, applied, dt, x_next)
        x = x_next.copy()
        e_prev, ei_prev = e, ei
        y_prev = y
    reason = "" if status == EpisodeStatus.OK else reason_text(
        plant, status, float(t[min(k_end, N - 1)]), cost_limit)
    return Trajectory(
        t=t[:k_end], y=Y[:k_end], u=U[:k_end], w=dist[:k_end], ref=ref[:k_end],
        cost=cost if math.isfinite(cost) else float("nan"),
        diverged=status != EpisodeStatus.OK, reason=reason, k_on=k_on, u0=u0,
        gains=Gains.zeros(p, q),
    )
